"""The ``trainer`` node: trains a Q-network in-process on the batched simulator.

    ros2 run gridnav_agent trainer --ros-args -p preset:=fast -p episodes:=20000 -p run_dir:=runs/x

Progress goes to the node's logger, to ``/trainer/progress`` (std_msgs/String,
one JSON object per message) and, when attached to a terminal, to a progress
bar. Ctrl-C saves ``checkpoints/latest.pt`` first, so ``-p resume:=auto``
continues where it stopped.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String

from gridnav_core import interfaces as ifc
from gridnav_core import node as plumbing
from gridnav_core.gridworld import GridSpec

from .presets import load_preset
from .run_settings import RunSettings

DESCRIPTIONS = {
    "scenario": "fixed-fixed | fixed-dynamic | dynamic-dynamic (Tables II, III, IV)",
    "obstacles": "obstacle count (integer) or 'random'",
    "episodes": "training budget in episodes",
    "preset": "learner preset in config/agent.yaml: paper | fast | onboard",
    "run_dir": "run directory for policy.pt, checkpoints, metrics, TensorBoard events and the plot",
    "seed": "seed of the learner and the training layouts",
    "layout_seed": "seed of what the fixed-* scenarios keep fixed",
    "device": "torch device: cpu | cuda",
    "threads": "torch threads",
    "test_episodes": "test episodes per evaluation",
    "eval_every": "episodes between evaluations (each also saves a checkpoint); 0: at the end only",
    "checkpoint_every_s": "seconds between saves of checkpoints/latest.pt while training, besides evaluations",
    "resume": "checkpoint to continue from; 'auto' = run_dir/checkpoints/latest.pt; '' = fresh",
    "tensorboard": "write TensorBoard events",
    "progress_interval": "seconds between progress messages",
    "diagonal_past_obstacle": "grid-world rule for diagonals beside obstacles: pass | collide ('' = the preset's, "
                              "else gridnav.yaml's)",
    "robot_moves": "train with moves that end as the physical robot's do with this bridge of config/robot_moves.yaml "
                   "(heading | cell_centre); '' = the preset's; none = the grid world's moves",
    "train_sizes": "arenas to train on, as 'RxC,RxC,...' ('' = gridnav.yaml's arena only)",
    "max_obstacles": "obstacles=random draws 1..max_obstacles; 0 = gridnav.yaml's range",
}

#: Seconds the trainer waits, once done, for its last progress messages to be acknowledged.
DONE_ACK_WAIT_S = 2.0


def parse_sizes(text: str) -> tuple[tuple[int, int], ...]:
    """'6x8, 8x10' -> ((6, 8), (8, 10)); ParameterError naming what is wrong."""
    sizes = []
    for item in (t.strip() for t in text.split(",") if t.strip()):
        rows, sep, cols = item.lower().partition("x")
        if not (sep and rows.strip().isdigit() and cols.strip().isdigit()):
            raise plumbing.ParameterError(f"train_sizes: {item!r} is not ROWSxCOLS (like 8x10)")
        sizes.append((int(rows), int(cols)))
    return tuple(sizes)


class TrainerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("trainer", **kwargs)
        p = plumbing.declare_parameters(self, "trainer.yaml", DESCRIPTIONS, any_type=("obstacles",))
        resume = p.resume
        if resume == "auto":
            latest = Path(p.run_dir) / "checkpoints" / "latest.pt"
            resume = str(latest) if latest.exists() else ""
        if not (math.isfinite(p.progress_interval) and p.progress_interval > 0):
            raise plumbing.ParameterError(f"progress_interval must be a positive number of seconds, "
                                          f"got {p.progress_interval}")
        if not p.run_dir:
            raise plumbing.ParameterError("run_dir must name a folder for the policy and its checkpoints")
        run = RunSettings(scenario=p.scenario, obstacles=p.obstacles, episodes=p.episodes, preset=p.preset,
                          seed=p.seed, layout_seed=p.layout_seed, device=p.device, threads=p.threads,
                          test_episodes=p.test_episodes, eval_every=p.eval_every, run_dir=p.run_dir,
                          resume=resume, tensorboard=p.tensorboard, diagonal_past_obstacle=p.diagonal_past_obstacle,
                          robot_moves=p.robot_moves,
                          checkpoint_every_s=p.checkpoint_every_s, train_sizes=parse_sizes(p.train_sizes),
                          max_obstacles=p.max_obstacles)
        try:
            # The checks that need no torch first: a bad parameter is one line before torch loads (seconds).
            run.check()
            load_preset(run.preset)
            GridSpec.from_config().check_scenario(run.scenario, run.obstacles)
        except ValueError as exc:
            raise plumbing.ParameterError(str(exc)) from exc
        from .checkpoint import CheckpointError
        from .trainer import Trainer
        try:
            self.trainer = Trainer(run)
        except (ValueError, CheckpointError) as exc:
            raise plumbing.ParameterError(str(exc)) from exc
        except OSError as exc:   # a run dir that cannot be made or written
            raise plumbing.ParameterError(f"run_dir {p.run_dir}: {exc.strerror or exc}") from exc
        self.interval = p.progress_interval
        self.publisher = self.create_publisher(String, ifc.TRAINER_PROGRESS.name, ifc.TRAINER_PROGRESS.pub_qos())
        self.status = 0
        self._write_failed = False
        self._last_report = 0.0
        self._bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm
            self._bar = tqdm(total=run.episodes, initial=self.trainer.episodes, unit="ep", dynamic_ncols=True)
        how = f"resuming from {resume} at episode {self.trainer.episodes}" if resume else "from scratch"
        self.get_logger().info(f"training preset {p.preset} on {p.scenario} with obstacles={p.obstacles} "
                               f"for {p.episodes} episodes, {how}; run dir {p.run_dir}")

    def work(self) -> bool:
        """One slice of training; False once the budget is spent, or when the run dir cannot be written."""
        from .checkpoint import CheckpointWriteError
        try:
            return self._work()
        except CheckpointWriteError as exc:
            # One line, then stop: nothing recorded that was not saved, the last checkpoint intact.
            plumbing.log(self, f"{exc}; stopped at episode {self.trainer.episodes} (the last checkpoint saved "
                               "before is intact)", error=True)
            self.status = 1
            self._write_failed = True
            return False

    def _work(self) -> bool:
        progress = self.trainer.train_for(0.25, on_eval=self._on_eval)
        now = time.monotonic()
        if now - self._last_report >= self.interval or self.trainer.done:
            self._last_report = now
            self._publish({"event": "progress", "episodes": progress.episodes, "steps": progress.steps,
                           "updates": progress.updates, "epsilon": progress.epsilon,
                           "loss": _finite(progress.loss), "wall_time": progress.wall_time})
        if self._bar is not None:
            self._bar.update(progress.episodes - self._bar.n)
            self._bar.set_postfix(eps=f"{progress.epsilon:.2f}", loss=f"{progress.loss:.3f}")
        if self.trainer.done:
            path = self.trainer.finish()
            last = self.trainer.history[-1]
            self.get_logger().info(f"done: {self.trainer.episodes} episodes in {progress.wall_time:.0f} s; "
                                   f"test accuracy {100 * last['accuracy']:.1f}%, path-cost ratio "
                                   f"{last['path_cost_ratio']:.3f}; policy {path}")
            self._publish({"event": "done", "policy": str(path), **_json_row(last)})
            # The node is torn down right after this: let the readers acknowledge the last reports
            # first (a loaded machine lost the "done" of a finished run once).
            self.publisher.wait_for_all_acked(Duration(seconds=DONE_ACK_WAIT_S))
            return False
        return True

    def _on_eval(self, row: dict) -> None:
        if self._bar is not None:
            self._bar.clear()
        self.get_logger().info(
            f"episode {row['episodes']}: test accuracy {100 * row['accuracy']:.1f}% "
            f"(collisions {100 * row['collision_rate']:.1f}%, timeouts {100 * row['timeout_rate']:.1f}%), "
            f"path-cost ratio {row['path_cost_ratio']:.3f}, epsilon {row['epsilon']:.3f}, {row['wall_time']:.0f} s")
        self._publish({"event": "eval", **_json_row(row)})

    def _publish(self, payload: dict) -> None:
        self.publisher.publish(String(data=json.dumps(payload)))

    def close(self) -> None:
        from .checkpoint import CheckpointWriteError
        if self._bar is not None:
            self._bar.close()
        if not self.trainer.done and self.trainer.run_dir and not self._write_failed:
            try:
                path = self.trainer.save(self.trainer.run_dir / "checkpoints" / "latest.pt")
            except CheckpointWriteError as exc:
                plumbing.log(self, f"interrupted at episode {self.trainer.episodes}, and {exc}; the last checkpoint "
                                   "saved before is intact", error=True)
                self.status = 1
                return
            # After Ctrl-C the context is shut down: plumbing.log prints where the logger cannot reach.
            plumbing.log(self, f"interrupted at episode {self.trainer.episodes}; saved {path} "
                               "(continue with -p resume:=auto)")


def _finite(x: float):
    return x if isinstance(x, (int, float)) and math.isfinite(x) else None


def _json_row(row: dict) -> dict:
    return {k: _finite(v) if isinstance(v, float) else v for k, v in row.items()}


def main(args=None) -> int:
    return plumbing.run(TrainerNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
