"""The grid world seen from the robot's own camera: N games at once, turn, look, drive. Pure numpy.

The arena, the moves and their rewards are the grid world's (:class:`GridSpec`, eq. 6); what
changes is what the robot knows and how it moves:

- **What it knows** is the on-board state (:mod:`gridnav_core.onboard`, rows x cols x 4): the
  overhead bits for what its camera has revealed so far (:mod:`gridnav_sim.visibility`), plus
  ``unseen`` for every cell it has not observed yet. It starts facing
  ``turn_look_drive.start_heading`` of ``config/onboard.yaml`` (north, towards the end line)
  and has seen what that first view shows. ``full_knowledge=True`` plays the same sequence
  with every cell seen from the start (the overhead camera's knowledge: the reference).
- **How it moves** (turn, look, drive): an action is a heading. If the robot already faces
  it, it drives one cell that way (the grid world's move: an obstacle ends the episode, the
  end line ends it, a move out of the arena bumps and stays put). Otherwise it only turns to
  that heading, which moves nothing and costs no path length, and looks from there. After a
  drive it looks again from its new cell. Every turn and every drive is one step of the
  step limit (``max_steps``); a drive's length is the path cost.

:meth:`OnboardWorld.committed` says what committing to a heading would bring from the
states now (turn there if needed, look, drive, look), without moving anything: the
simulator as its own model, which the on-board learner learns from. :func:`play` plays one
episode per environment with any chooser (a policy, D* Lite, a full-knowledge reference).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from gridnav_core.gridworld import Cell, GridSpec
from gridnav_core.onboard import OnboardLayout, start_heading

from .layouts import LayoutSampler
from .planner import cost_to_goal
from .visibility import OnboardCamera, VisibilityTable


@dataclass
class OnboardStep:
    """What one step of a batch returns (one row per environment unless noted)."""

    obs: np.ndarray             # (N, features) the on-board states to act on next
    reward: np.ndarray          # (N,) eq. 6's reward of a drive; 0 for a turn
    drove: np.ndarray           # (N,) bool: the step was a drive (else a turn, or nothing for a finished game)
    terminated: np.ndarray      # (N,) goal or obstacle
    truncated: np.ndarray       # (N,) step limit reached
    success: np.ndarray
    collision: np.ndarray
    done_index: np.ndarray      # (D,) environments that finished this step
    final_obs: np.ndarray       # (D, features) their last state, before any reset
    episode_length: np.ndarray  # (D,) steps: turns and drives
    episode_turns: np.ndarray   # (D,)
    episode_cost: np.ndarray    # (D,) length of the drives, bumps included
    episode_return: np.ndarray  # (D,)
    optimal_cost: np.ndarray    # (D,) the planner's full-knowledge cost (NaN unless track_optimal)


class OnboardWorld:
    """``n_envs`` on-board games of one scenario (the on-board twin of :class:`VectorGridWorld`)."""

    def __init__(self, spec: GridSpec, n_envs: int, scenario: str = "dynamic-dynamic",
                 obstacles: int | str = "random", layout_seed: int | None = 0, episode_seed: int | None = None,
                 autoreset: bool = True, track_optimal: bool = False, camera: OnboardCamera | None = None,
                 full_knowledge: bool = False, first_heading: int | None = None, dtype=np.float32,
                 visibility: VisibilityTable | None = None):
        if n_envs < 1:
            raise ValueError(f"n_envs must be at least 1, got {n_envs}")
        self.spec, self.n_envs, self.autoreset, self.track_optimal = spec, n_envs, autoreset, track_optimal
        self.full_knowledge = full_knowledge
        self.camera = camera or OnboardCamera.from_config()
        # (another rule's table may stand in: bench/onboard_rules.py compares readings of the rule)
        self.table = visibility or VisibilityTable(spec, self.camera)
        self.layout = OnboardLayout(spec)
        self.first_heading = start_heading(spec) if first_heading is None else int(first_heading)
        self.sampler = LayoutSampler(spec, scenario, obstacles, layout_seed, episode_seed)
        cells, acts = spec.n_cells, spec.n_actions

        # (cell, action) tables, as the batched grid world has them: the cell a drive ends on
        # (the same cell for a bump), and with diagonal_past_obstacle collide the two cells a
        # diagonal passes beside (elsewhere the destination again, so one lookup serves all).
        r, c = np.divmod(np.arange(cells), spec.cols)
        tr, tc = r[:, None] + spec.deltas[None, :, 0], c[:, None] + spec.deltas[None, :, 1]
        inside = (tr >= 0) & (tr < spec.rows) & (tc >= 0) & (tc < spec.cols)
        self._next = np.where(inside, tr * spec.cols + tc, np.arange(cells)[:, None])
        diagonal = inside & (spec.deltas[None, :, 0] != 0) & (spec.deltas[None, :, 1] != 0)
        corner = spec.diagonal_past_obstacle == "collide"
        self._side_a = np.where(diagonal & corner, tr * spec.cols + c[:, None], self._next)
        self._side_b = np.where(diagonal & corner, r[:, None] * spec.cols + tc, self._next)
        self._move_reward = np.where(inside, -spec.move_costs[None, :], spec.rewards.boundary).astype(np.float32)
        self._move_cost = spec.move_costs.astype(np.float64)
        self._is_goal = r == spec.goal_row

        self.dtype = dtype
        self.obs = np.zeros((n_envs, self.layout.n_features), dtype=dtype)
        self.cell = np.zeros(n_envs, dtype=np.int64)
        self.heading = np.full(n_envs, self.first_heading, dtype=np.int64)
        self.obstacle_mask = np.zeros((n_envs, cells), dtype=bool)
        self.seen = np.zeros((n_envs, cells), dtype=bool)
        self.steps = np.zeros(n_envs, dtype=np.int64)
        self.turns = np.zeros(n_envs, dtype=np.int64)
        self.ep_cost = np.zeros(n_envs)
        self.ep_return = np.zeros(n_envs)
        self.optimal_cost = np.full(n_envs, np.nan)
        self.active = np.ones(n_envs, dtype=bool)

    # ------------------------------------------------------------------ layout
    def reset(self) -> np.ndarray:
        self._set_rows(np.arange(self.n_envs), *self.sampler.sample(self.n_envs))
        self.active[:] = True
        return self.obs

    def pose(self, agent_cells, obstacle_masks, rows=None) -> np.ndarray:
        """Pose exact layouts (start cell indices, (len, cells) obstacle masks), robots facing the start heading."""
        rows = np.arange(self.n_envs) if rows is None else np.asarray(rows)
        self._set_rows(rows, np.asarray(agent_cells, dtype=np.int64), np.asarray(obstacle_masks, dtype=bool))
        self.active[rows] = True
        return self.obs

    def _set_rows(self, rows, agent, mask) -> None:
        self.obstacle_mask[rows] = mask
        self.cell[rows] = agent
        self.heading[rows] = self.first_heading
        self.seen[rows] = self.full_knowledge
        self.seen[rows, agent] = True
        self.seen[rows] |= self._reveal(agent, self.heading[rows], mask)
        self.steps[rows] = self.turns[rows] = 0
        self.ep_cost[rows] = self.ep_return[rows] = 0.0
        if self.track_optimal:
            self.optimal_cost[rows] = cost_to_goal(self.spec, mask)[np.arange(len(rows)), agent]
        self._write_obs(rows)

    def _reveal(self, cells, headings, masks) -> np.ndarray:
        return self.table.reveal(cells, headings, masks)[:, :-1]

    def _state(self, cells, masks, seen) -> np.ndarray:
        """On-board states (len, features) of robots on ``cells`` that have seen ``seen`` of layouts ``masks``."""
        n, lay = len(cells), self.layout
        out = np.zeros((n, self.spec.n_cells, lay.bits_per_cell), dtype=self.dtype)
        out[:, self._is_goal, lay.goal_bit] = 1
        out[:, :, lay.obstacle_bit] = masks & seen
        out[:, :, lay.unseen_bit] = ~seen
        out[np.arange(n), cells, lay.agent_bit] = 1
        return out.reshape(n, -1)

    def _write_obs(self, rows) -> None:
        self.obs[rows] = self._state(self.cell[rows], self.obstacle_mask[rows], self.seen[rows])

    # ------------------------------------------------------------------- moves
    def _drive(self, cells, actions, masks):
        """Where drives end, and what they bring: (next cell, reward, collision, success)."""
        nxt = self._next[cells, actions]
        side_a, side_b = self._side_a[cells, actions], self._side_b[cells, actions]
        rows = np.arange(len(cells))
        # a scraped corner (collide rule): the robot ends on that obstacle, as the grid world says
        nxt = np.where(masks[rows, side_a], side_a, np.where(masks[rows, side_b], side_b, nxt))
        collision = masks[rows, nxt]
        success = self._is_goal[nxt] & ~collision
        reward = self._move_reward[cells, actions].copy()
        reward[collision] = self.spec.rewards.obstacle
        reward[success] = self.spec.rewards.goal
        return nxt, reward, collision, success

    def committed(self, actions, envs=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What committing to ``actions`` would bring from the states now, moving nothing.

        For each (environment ``envs[j]``, heading ``actions[j]``): turn to the heading unless
        facing it, look, drive one cell, look from there. Returns ``(next_obs, reward,
        terminated)`` of shapes (M, features), (M,), (M,). ``envs`` defaults to every
        environment once; ``np.repeat(np.arange(N), 8)`` with ``np.tile(np.arange(8), N)``
        asks for all 8 headings of each.
        """
        envs = np.arange(self.n_envs) if envs is None else np.asarray(envs, dtype=np.int64)
        actions = np.asarray(actions, dtype=np.int64)
        cells, masks = self.cell[envs], self.obstacle_mask[envs]
        seen = self.seen[envs] | self._reveal(cells, actions, masks)
        nxt, reward, collision, success = self._drive(cells, actions, masks)
        seen |= self._reveal(nxt, actions, masks)
        seen[np.arange(len(envs)), nxt] = True
        return self._state(nxt, masks, seen), reward, collision | success

    def step(self, actions) -> OnboardStep:
        actions = np.asarray(actions)
        if actions.shape != (self.n_envs,):
            raise ValueError(f"actions must have shape ({self.n_envs},), got {actions.shape}")
        if actions.dtype.kind not in "iu" or actions.min() < 0 or actions.max() >= self.spec.n_actions:
            raise ValueError(f"actions must be integers in 0..{self.spec.n_actions - 1}")
        actions = actions.astype(np.int64)
        n = self.n_envs
        active = self.active if not self.autoreset else np.ones(n, dtype=bool)
        drive = (actions == self.heading) & active
        turn = ~drive & active
        reward = np.zeros(n, dtype=np.float32)
        collision = np.zeros(n, dtype=bool)
        success = np.zeros(n, dtype=bool)

        t = np.flatnonzero(turn)
        if len(t):
            self.heading[t] = actions[t]
            self.seen[t] |= self._reveal(self.cell[t], actions[t], self.obstacle_mask[t])
        d = np.flatnonzero(drive)
        if len(d):
            nxt, r, col, suc = self._drive(self.cell[d], actions[d], self.obstacle_mask[d])
            self.cell[d] = nxt
            reward[d], collision[d], success[d] = r, col, suc
            self.seen[d, nxt] = True
            self.seen[d] |= self._reveal(nxt, actions[d], self.obstacle_mask[d])
            self.ep_cost[d] += self._move_cost[actions[d]]
        touched = np.flatnonzero(active)
        self._write_obs(touched)
        self.steps += active
        self.turns += turn
        self.ep_return += reward
        terminated = collision | success
        truncated = (self.steps >= self.spec.max_steps) & ~terminated & active
        done_index = np.flatnonzero(terminated | truncated)
        result = OnboardStep(
            obs=self.obs, reward=reward, drove=drive, terminated=terminated, truncated=truncated,
            success=success, collision=collision, done_index=done_index, final_obs=self.obs[done_index],
            episode_length=self.steps[done_index].copy(), episode_turns=self.turns[done_index].copy(),
            episode_cost=self.ep_cost[done_index].copy(), episode_return=self.ep_return[done_index].copy(),
            optimal_cost=self.optimal_cost[done_index].copy())
        if len(done_index):
            if self.autoreset:
                self._set_rows(done_index, *self.sampler.sample(len(done_index)))
            else:
                self.active[done_index] = False
        return result


@dataclass(frozen=True)
class OnboardEpisodes:
    """Every episode of one on-board evaluation, one row each (the fields of the overhead
    evaluation's ``Episodes``, so its summaries apply, plus the turns)."""

    spec: GridSpec
    start: np.ndarray          # (N,) start cell index
    obstacle_mask: np.ndarray  # (N, cells)
    success: np.ndarray
    collision: np.ndarray
    moves: np.ndarray          # (N,) steps played: turns and drives
    turns: np.ndarray          # (N,)
    cost: np.ndarray           # (N,) length of the drives, bumps included
    optimal_cost: np.ndarray   # (N,) the planner's cost with full knowledge
    cells: np.ndarray          # (N, max_steps + 1) the robot's cell at the start and after each step
    seen_cells: np.ndarray     # (N,) cells observed by the end
    drove: np.ndarray          # (N, max_steps) bool: step k + 1 was a drive (else a turn)

    def __len__(self) -> int:
        return len(self.start)

    @property
    def obstacle_count(self) -> np.ndarray:
        return self.obstacle_mask.sum(axis=1)

    def outcome(self, i: int) -> str:
        return "success" if self.success[i] else "collision" if self.collision[i] else "timeout"

    def outcomes(self) -> list[str]:
        return [self.outcome(i) for i in range(len(self))]

    def layout(self, i: int) -> tuple[Cell, list[Cell]]:
        return self.spec.cell(self.start[i]), [self.spec.cell(k) for k in np.flatnonzero(self.obstacle_mask[i])]

    def path_cells(self, i: int) -> list[Cell]:
        """The robot's cell at the start and after every drive (turns left out)."""
        cells = [self.spec.cell(k) for k in self.cells[i, :self.moves[i] + 1]]
        return cells[:1] + [b for a, b, drove in zip(cells, cells[1:], self._drives(i)) if drove]

    def path_points(self, i: int) -> list[tuple[float, float]]:
        """The same path as (x, y) cell centres."""
        return [(c + 0.5, r + 0.5) for r, c in self.path_cells(i)]

    def _drives(self, i: int) -> list[bool]:
        return list(self.drove[i, :self.moves[i]])


Chooser = Callable[[np.ndarray, np.ndarray], np.ndarray]


def play(choose: Chooser, world: OnboardWorld, layouts: tuple[np.ndarray, np.ndarray] | None = None) -> OnboardEpisodes:
    """One episode in every environment of ``world`` (which must not reset itself), chosen by
    ``choose(states, headings) -> actions``: the on-board states (N, features) and the robots'
    headings (N,), what a robot knows. ``layouts`` poses exact ones; else they are drawn."""
    if world.autoreset:
        raise ValueError("play needs a world that does not reset itself (autoreset=False)")
    spec, n = world.spec, world.n_envs
    obs = world.reset() if layouts is None else world.pose(*layouts)
    start, mask, optimal = world.cell.copy(), world.obstacle_mask.copy(), world.optimal_cost.copy()
    cells = np.empty((n, spec.max_steps + 1), dtype=np.int64)
    cells[:, 0] = start
    drove = np.zeros((n, spec.max_steps), dtype=bool)
    success, collision = np.zeros(n, bool), np.zeros(n, bool)
    moves, turns, cost = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)
    step = 0
    for step in range(1, spec.max_steps + 1):
        actions = np.asarray(choose(obs, world.heading.copy()), dtype=np.int64)
        res = world.step(actions)
        cells[:, step] = world.cell
        drove[:, step - 1] = res.drove
        d = res.done_index
        success[d], collision[d] = res.success[d], res.collision[d]
        moves[d], turns[d], cost[d] = res.episode_length, res.episode_turns, res.episode_cost
        obs = res.obs
        if not world.active.any():
            break
    cells[:, step + 1:] = cells[:, step:step + 1]
    return OnboardEpisodes(spec, start, mask, success, collision, moves, turns, cost, optimal, cells,
                           world.seen.sum(axis=1), drove)
