"""The training loop: ε-greedy Q-learning on the batched simulator (no ROS import).

:class:`Trainer` plays ``n_envs`` games side by side, stores every transition
in the replay buffer, takes gradient steps on sampled batches, and at each
evaluation milestone measures the test accuracy of the greedy policy. The
run directory receives the metrics CSV, TensorBoard events, checkpoints, the
accuracy-vs-episodes plot (the paper's Fig. 4), and ``policy.pt``.

The paper calls one game an "epoch"; here it is an episode.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from gridnav_core.gridworld import GridSpec
from gridnav_sim.robot_moves import load_moves
from gridnav_core.onboard import OnboardLayout
from gridnav_sim.vector import VectorGridWorld

from . import checkpoint
from .evaluate import TEST_SEED_OFFSET, EvalResult, evaluate, evaluate_onboard
from .learner import DQNLearner, LearnerSettings, linear_schedule
from .networks import WholeState, build_featurizer, build_network, describe
from .policy import check_serves, load_network
from .presets import NetworkSpec, Preset, load_preset
from .replay import ReplayBuffer
from .run_settings import RunSettings  # noqa: F401  (the trainer's settings; imported from here too)

METRIC_FIELDS = ["milestone", "episodes", "steps", "updates", "epsilon", "loss", "accuracy", "path_cost_ratio",
                 "collision_rate", "timeout_rate", "wall_time"]


class World:
    """One arena being trained on: its batched games, and what turns their states into inputs."""

    def __init__(self, spec: GridSpec, venv: VectorGridWorld, featurize):
        self.spec, self.venv, self.featurize = spec, venv, featurize
        self.obs = venv.reset()

    def inputs(self, obs: np.ndarray) -> np.ndarray:
        """The network's inputs for these states (0/1 values, kept as uint8 in the replay buffer)."""
        return featurized(self.featurize, obs)


def featurized(featurize, obs: np.ndarray) -> np.ndarray:
    """``featurize`` applied to a batch of grid states, as an array."""
    if isinstance(featurize, WholeState):
        return obs
    with torch.no_grad():
        return featurize(torch.from_numpy(obs)).numpy()


@dataclass
class Progress:
    episodes: int
    steps: int
    updates: int
    epsilon: float
    loss: float
    wall_time: float
    last_eval: dict | None = None
    history: list = field(default_factory=list)


class Trainer:
    def __init__(self, run: RunSettings, preset: Preset | None = None, spec: GridSpec | None = None):
        self.run = run
        self.preset = p = preset if preset is not None else load_preset(run.preset)
        rule = run.diagonal_past_obstacle or p.diagonal_past_obstacle
        self.spec = spec or GridSpec.from_config(**({"diagonal_past_obstacle": rule} if rule else {}))
        if run.max_obstacles:
            self.spec = dataclasses.replace(self.spec, random_obstacles=(self.spec.random_obstacles[0],
                                                                         run.max_obstacles))
            try:
                self.spec.validate()
            except ValueError as exc:
                raise ValueError(f"max_obstacles {run.max_obstacles}: {exc}") from None
        self.spec.check_scenario(run.scenario, run.obstacles)
        run.check()
        # The training games' moves: the grid world's, or as the physical robot ends them (tests stay
        # in the grid world of self.spec).
        self.robot_moves = run.robot_moves or p.robot_moves
        self.robot_moves = "" if self.robot_moves == "none" else self.robot_moves
        self._move_model = load_moves(self.robot_moves) if self.robot_moves else None
        if self._move_model is not None and p.all_actions:
            raise ValueError("all_actions learns the grid world's own outcomes; it cannot train with robot_moves")
        torch.set_num_threads(run.threads)
        torch.manual_seed(run.seed)
        self.rng = np.random.default_rng(run.seed)
        self.learner = DQNLearner(build_network(p.network, self.spec), LearnerSettings.from_preset(p), run.device)
        self.featurize = build_featurizer(p.network, self.spec)
        # An on-board network learns where it acts: in the on-board world (turn, look, drive).
        self.onboard = p.network.state == "onboard"
        self.camera = None
        if self.onboard and self._move_model is not None:
            raise ValueError("robot_moves plays the overhead grid world; an on-board preset trains in turn, look, drive")
        if self.onboard:
            from gridnav_sim.visibility import OnboardCamera
            self.camera = OnboardCamera.from_config()
        self.buffer = ReplayBuffer(p.buffer_size, self.featurize.n_inputs, seed=run.seed, device=run.device)
        self.n_envs = p.n_envs
        self._charge_goal_move = p.charge_goal_move
        self._mirror = self.spec.mirror_actions if p.mirror else None
        self._move_costs = self.spec.move_costs.astype(np.float32)
        self.sizes = [tuple(s) for s in run.train_sizes] or [(self.spec.rows, self.spec.cols)]
        if self.sizes != [(self.spec.rows, self.spec.cols)] and not p.network.any_arena:
            raise ValueError(f"train_sizes {self.sizes} need a network that serves any arena (ego_window); "
                             f"preset {p.name!r} builds {describe(p.network, self.spec)}")
        self._make_worlds(run.seed)
        self._eps = (p.epsilon.start, p.epsilon.end, p.epsilon.decay_over(run.episodes))
        self.episodes = self.steps = 0
        self.history: list[dict] = []
        self.losses: list[float] = []
        self._update_credit = 0.0
        self._wall = 0.0
        milestones = set(run.eval_at)
        if run.eval_every > 0:
            milestones |= set(range(run.eval_every, run.episodes + 1, run.eval_every))
            milestones |= {m for m in run.eval_early if m < run.eval_every}
        self.milestones = sorted(m for m in milestones | {run.episodes} if 0 <= m <= run.episodes)
        if run.resume:
            self._resume(run.resume)
        # A milestone is due once the episode count reaches it; on resume, those reached are behind us.
        self._milestone_index = sum(1 for m in self.milestones if m <= self.episodes and (m > 0 or self.episodes > 0))
        self._last_save = time.perf_counter()
        self.run_dir = Path(run.run_dir) if run.run_dir else None
        self._writer = None
        if self.run_dir:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            (self.run_dir / "checkpoints").mkdir(exist_ok=True)
            if run.tensorboard:
                from torch.utils.tensorboard import SummaryWriter  # slow import; only when asked
                # On resume, events written after the checkpoint (by a run that was then killed) are
                # dropped; those up to it, the checkpoint's own evaluation included, are kept.
                self._writer = SummaryWriter(str(self.run_dir / "tensorboard"),
                                             purge_step=self.episodes + 1 if self.episodes else None)

    # ------------------------------------------------------------------ loop
    @property
    def done(self) -> bool:
        return self.episodes >= self.run.episodes

    @property
    def epsilon(self) -> float:
        start, end, duration = self._eps
        return linear_schedule(start, end, duration, self.episodes)

    def _make_worlds(self, episode_seed) -> None:
        """The batched games of every training arena (the first on ``episode_seed`` itself)."""
        self.worlds = []
        for i, (rows, cols) in enumerate(self.sizes):
            spec = self.spec if (rows, cols) == (self.spec.rows, self.spec.cols) else self.spec.resized(rows, cols)
            base = list(episode_seed) if isinstance(episode_seed, (tuple, list)) else [episode_seed]
            seed = episode_seed if i == 0 else [*base, 7919, rows, cols]   # a stream of its own per arena
            if self.onboard:
                from gridnav_sim.onboard import OnboardWorld
                venv = OnboardWorld(spec, self.n_envs, self.run.scenario, self.run.obstacles,
                                    layout_seed=self.run.layout_seed, episode_seed=seed, camera=self.camera)
                self.worlds.append(World(spec, venv, build_featurizer(self.preset.network, spec)))
                continue
            # With robot moves, robot_moves_share of the games move as the robot does, the rest as the
            # grid world does (a stream of their own).
            robot = round(self.preset.robot_moves_share * self.n_envs) if self._move_model is not None else 0
            for n, moves, stream in ((robot, self._move_model, seed), (self.n_envs - robot, None, [*base, 6007, i])):
                if n == 0:
                    continue
                venv = VectorGridWorld(spec, n, self.run.scenario, self.run.obstacles, layout_seed=self.run.layout_seed,
                                       episode_seed=stream, robot_moves=moves)
                self.worlds.append(World(spec, venv, build_featurizer(self.preset.network, spec)))

    def act(self, inputs: np.ndarray, epsilon: float) -> np.ndarray:
        actions = self.learner.greedy(inputs)
        explore = self.rng.random(len(actions)) < epsilon
        actions[explore] = self.rng.integers(0, self.spec.n_actions, size=int(explore.sum()))
        return actions

    def _store(self, world: World, obs, x, actions, reward, next_obs, terminated) -> None:
        self.buffer.add(x, actions, reward, world.inputs(next_obs), terminated)
        if self._mirror is not None:   # the same moves seen in a mirror: as true, and free
            mirror = OnboardLayout(world.spec).mirror if self.onboard else world.spec.mirror_states
            self.buffer.add(world.inputs(mirror(obs)), self._mirror[actions], reward,
                            world.inputs(mirror(next_obs)), terminated)

    def _onboard_step(self, world: World, obs: np.ndarray, x: np.ndarray, actions: np.ndarray):
        """One step of the on-board games, learning what committing to each chosen heading brings.

        A step turns the robots that do not face their chosen heading and drives the others; the
        learner stores, for every robot, the transition of committing to its choice (turn there,
        look, drive, look: the simulator as its own model), so Q(s, a) is the worth of heading
        ``a`` from what is known in ``s``, and a turn's fresh look is acted on at the next step.
        With ``all_actions``, all 8 headings of every state.
        """
        n, acts = obs.shape[0], self.spec.n_actions
        if self.preset.all_actions:
            envs, chosen = np.repeat(np.arange(n), acts), np.tile(np.arange(acts), n)
        else:
            envs, chosen = np.arange(n), actions
        next_obs, reward, terminated = world.venv.committed(chosen, envs)
        if self._charge_goal_move:
            reward = reward - (reward == self.spec.rewards.goal) * self._move_costs[chosen]
        self._store(world, obs[envs], x[envs], chosen, reward, next_obs, terminated)
        return world.venv.step(actions)

    def _learn_every_move(self, world: World, obs: np.ndarray, x: np.ndarray) -> None:
        """All 8 moves of each state now, by the simulator's rules: the grid world is its own model."""
        n, acts = obs.shape[0], self.spec.n_actions
        next_obs, reward, terminated = world.venv.outcomes()
        actions = np.tile(np.arange(acts), n)
        reward = reward.reshape(-1)
        if self._charge_goal_move:
            reward = reward - (reward == self.spec.rewards.goal) * self._move_costs[actions]
        self._store(world, np.repeat(obs, acts, axis=0), np.repeat(x, acts, axis=0), actions, reward,
                    next_obs.reshape(n * acts, -1), terminated.reshape(-1))

    def greedy(self, obs: np.ndarray, world: "World | None" = None) -> np.ndarray:
        """The policy's actions for grid states of the main arena, the one tested (or of ``world``'s)."""
        x = world.inputs(obs) if world else featurized(self.featurize, obs)
        if self.policy_net is not self.learner.online:
            with torch.no_grad():
                q = self.policy_net(torch.as_tensor(x, dtype=torch.float32, device=self.learner.device))
            return q.argmax(dim=1).cpu().numpy()
        return self.learner.greedy(x)

    @property
    def policy_net(self) -> torch.nn.Module:
        """The network whose greedy moves are the policy (tested and saved): the online one, or with
        ``policy_from_target`` the Polyak average of its recent weights, which moves less from one
        update to the next (the online net's greedy paths still flip between near-equal moves)."""
        learner = self.learner
        if self.preset.policy_from_target and learner.target is not learner.online:
            return learner.target
        return learner.online

    def train_for(self, seconds: float = 0.25, on_eval: Callable[[dict], None] | None = None) -> Progress:
        """Play and learn for about ``seconds`` (or until the budget is spent)."""
        start = tick = time.perf_counter()  # tick: since when training time is being counted
        p = self.preset
        batch, starts = p.batch_size, p.learning_starts
        if self._milestone_due():   # the evaluation before any training (episode 0)
            self._wall += time.perf_counter() - tick
            self._run_milestone(on_eval)
            tick = time.perf_counter()
        while not self.done and time.perf_counter() - start < seconds:
            for world in self.worlds:
                obs = world.obs.copy()   # the simulator rewrites its observation buffer in place
                x = world.inputs(obs)
                actions = self.act(x, self.epsilon)
                if self.onboard:
                    res = self._onboard_step(world, obs, x, actions)
                    world.obs = res.obs
                    self.steps += self.n_envs
                    self.episodes += len(res.done_index)
                    continue
                if self.preset.all_actions:
                    self._learn_every_move(world, obs, x)
                res = world.venv.step(actions)
                next_obs = res.obs.copy()
                next_obs[res.done_index] = res.final_obs
                reward = res.reward
                if self._charge_goal_move:
                    # Eq. 6 pays +25 flat for entering the goal, so the last move's length is free and
                    # a diagonal finish ties a straight one; charging it makes the shortest path win.
                    reward = reward - res.success * self._move_costs[actions]
                if not self.preset.all_actions:   # (with all_actions, this move is among those stored)
                    self._store(world, obs, x, actions, reward, next_obs, res.terminated)
                world.obs = res.obs
                self.steps += world.venv.n_envs
                self.episodes += len(res.done_index)
            if len(self.buffer) >= starts:
                self._update_credit += p.updates_per_step_at(self.episodes) * sum(w.venv.n_envs for w in self.worlds)
                while self._update_credit >= 1.0:
                    self.losses.append(self.learner.update(self.buffer.sample(batch)))
                    self._update_credit -= 1.0
            if self._milestone_due():
                # wall_time counts training only: the clock stops while the test episodes run
                self._wall += time.perf_counter() - tick
                self._run_milestone(on_eval)
                tick = time.perf_counter()
            elif self.run_dir and time.perf_counter() - self._last_save >= self.run.checkpoint_every_s:
                # A kill loses at most this much training, whatever the evaluation cadence.
                self._wall += time.perf_counter() - tick
                self.save(self.run_dir / "checkpoints" / "latest.pt")
                tick = time.perf_counter()
        self._wall += time.perf_counter() - tick
        return self.progress()

    def thin_milestones(self, keep: Callable[[int], bool]) -> None:
        """Drop the evaluations still ahead that ``keep`` refuses (the run's last one stays): a
        benchmark's evaluation grid coarsens once a level is reached."""
        done, ahead = self.milestones[:self._milestone_index], self.milestones[self._milestone_index:]
        self.milestones = done + [m for m in ahead if keep(m) or m == self.run.episodes]

    def _milestone_due(self) -> bool:
        return self._milestone_index < len(self.milestones) and self.episodes >= self.milestones[self._milestone_index]

    def _run_milestone(self, on_eval) -> None:
        row = self._evaluate(self.milestones[self._milestone_index])
        self._milestone_index += 1
        if on_eval:
            on_eval(row)

    def progress(self) -> Progress:
        return Progress(self.episodes, self.steps, self.learner.updates, self.epsilon, self._recent_loss(),
                        self._wall, self.history[-1] if self.history else None, self.history)

    def _recent_loss(self) -> float:
        return float(np.mean(self.losses[-200:])) if self.losses else float("nan")

    # ------------------------------------------------------------ evaluation
    def test(self, n_episodes: int | None = None) -> EvalResult:
        """Test accuracy of the greedy policy on episode seeds never used in training."""
        score = evaluate_onboard if self.onboard else evaluate
        return score(self.greedy, self.spec, self.run.scenario, self.run.obstacles,
                     self.run.layout_seed, self.run.seed + TEST_SEED_OFFSET,
                     n_episodes or self.run.test_episodes)

    def _evaluate(self, milestone: int) -> dict:
        result = self.test()
        row = {"milestone": milestone, "episodes": self.episodes, "steps": self.steps,
               "updates": self.learner.updates, "epsilon": self.epsilon, "loss": self._recent_loss(),
               **{k: v for k, v in result.as_dict().items() if k != "episodes"},
               "wall_time": self._wall}
        if self.run_dir:
            # Saved first, recorded after: a row in metrics.csv always has its checkpoint behind it.
            self.history.append(row)
            try:
                self.save(self.run_dir / "checkpoints" / f"episode_{milestone:07d}.pt")
                self.save(self.run_dir / "checkpoints" / "latest.pt")
            except BaseException:
                self.history.pop()
                raise
            self._write_metrics(row)
        else:
            self.history.append(row)
        if self._writer:
            for key in ("accuracy", "path_cost_ratio", "collision_rate", "timeout_rate", "epsilon", "loss"):
                if not math.isnan(row[key]):
                    self._writer.add_scalar(f"test/{key}" if key not in ("epsilon", "loss") else f"train/{key}",
                                            row[key], self.episodes)
            self._writer.flush()
        return row

    def _write_metrics(self, row: dict) -> None:
        path = self.run_dir / "metrics.csv"
        try:
            new = not path.exists()
            with path.open("a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=METRIC_FIELDS, extrasaction="ignore")
                if new:
                    w.writeheader()
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        except OSError as exc:
            raise checkpoint.CheckpointWriteError(f"cannot write {path}: {exc.strerror or exc}") from exc

    # ----------------------------------------------------------- checkpoints
    def metadata(self) -> dict[str, Any]:
        r = self.run
        return {
            "preset": self.preset.name, "network": self.preset.network.to_dict(),
            "network_shape": describe(self.preset.network, self.spec),
            "grid": grid_metadata(self.spec), "trained_on": [list(size) for size in self.sizes],
            "robot_moves": self.robot_moves or None,
            "state": self.preset.network.state, "random_obstacles": list(self.spec.random_obstacles),
            **({"onboard_camera": dataclasses.asdict(self.camera)} if self.camera else {}),
            "config": self.preset.config_dict(),
            "scenario": r.scenario, "obstacles": r.obstacles, "seed": r.seed, "layout_seed": r.layout_seed,
            "episodes_trained": self.episodes, "steps_trained": self.steps, "updates": self.learner.updates,
            "episode_budget": r.episodes, "last_eval": self.history[-1] if self.history else None,
            "git_revision": checkpoint.git_revision(), "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }

    def save(self, path) -> Path:
        extra = {"optimizer": self.learner.optimizer.state_dict(),
                 "target_state_dict": self.learner.target.state_dict(),
                 "counters": {"episodes": self.episodes, "steps": self.steps, "updates": self.learner.updates,
                              "wall_time": self._wall},
                 "history": [{k: v for k, v in row.items()} for row in self.history]}
        if self.policy_net is not self.learner.online:   # the policy is what a checkpoint's reader loads
            extra["online_state_dict"] = self.learner.online.state_dict()
        saved = checkpoint.save(path, self.policy_net.state_dict(), self.metadata(), extra)
        self._last_save = time.perf_counter()
        return saved

    def _resume(self, path: str) -> None:
        net, payload = load_network(path, self.run.device)   # every shape and value checked
        meta = payload["metadata"]
        try:
            same = NetworkSpec.from_mapping(meta.get("network") or {}) == self.preset.network
        except ValueError:
            same = False
        if not same or meta.get("grid", {}).get("n_features") != self.spec.n_features:
            raise checkpoint.CheckpointError(f"{path} holds a {meta.get('network_shape')} network; "
                                             f"preset {self.preset.name!r} builds {describe(self.preset.network, self.spec)}")
        check_serves(meta, self.spec, path, state=self.preset.network.state)
        self.learner.online.load_state_dict(net.state_dict())
        try:
            if "online_state_dict" in payload:   # the policy was the target network (policy_from_target)
                self.learner.online.load_state_dict(payload["online_state_dict"])
            if "target_state_dict" in payload and self.learner.target is not self.learner.online:
                self.learner.target.load_state_dict(payload["target_state_dict"])
            if "optimizer" in payload:
                self.learner.optimizer.load_state_dict(payload["optimizer"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise checkpoint.CheckpointError(f"{path}: its target network or optimiser state does not fit: "
                                             f"{str(exc).splitlines()[0]}") from None
        counters = payload.get("counters", {})
        self.episodes = int(counters.get("episodes", meta.get("episodes_trained", 0)))
        self.steps = int(counters.get("steps", 0))
        self.learner.updates = int(counters.get("updates", 0))
        self._wall = float(counters.get("wall_time", 0.0))
        self.history = [dict(row) for row in payload.get("history", []) if isinstance(row, dict)]
        # A new stream of layouts, so resumed training does not replay the first run's episodes.
        self._make_worlds((self.run.seed, self.episodes))

    def finish(self) -> Path | None:
        """Write ``policy.pt`` and the accuracy plot into the run directory."""
        if not self.run_dir:
            return None
        path = self.save(self.run_dir / "policy.pt")
        if self.history:
            plot_accuracy(self.history, self.run_dir / "accuracy.png",
                          title=f"{self.run.preset} preset, {self.run.scenario}, obstacles {self.run.obstacles}")
        if self._writer:
            self._writer.close()
        return path


def grid_metadata(spec: GridSpec) -> dict[str, Any]:
    """What a checkpoint records about the arena its network was built for."""
    return {"rows": spec.rows, "cols": spec.cols, "n_features": spec.n_features, "n_actions": spec.n_actions,
            "bits": list(spec.bits), "diagonal_past_obstacle": spec.diagonal_past_obstacle}


def plot_accuracy(history: list[dict], path: Path, title: str = "", paper: dict[int, float] | None = None) -> None:
    """Test accuracy against training episodes (the paper's Fig. 4)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    ax.plot([h["episodes"] for h in history], [100 * h["accuracy"] for h in history], marker="o", ms=3, label="gridnav")
    if paper:
        ax.plot(list(paper), list(paper.values()), marker="s", ms=3, ls="--", label="paper")
    ax.set_xlabel("training episodes (the paper's epochs)")
    ax.set_ylabel("test accuracy (%)")
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
