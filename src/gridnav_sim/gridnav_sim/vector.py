"""N grid worlds stepped at once in numpy (no Python loop over environments).

Same semantics as :class:`gridnav_sim.world.GridWorld`. Each step is a few
table lookups: the next cell and the move's reward for every (cell, action)
pair are precomputed, and only the agent bit of the observation is rewritten.
Finished environments are reset in the same call (``autoreset=True``), with
their last observation handed back in ``final_obs``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gridnav_core.gridworld import GridSpec

from .layouts import LayoutSampler
from .planner import cost_to_goal
from .robot_moves import MoveModel, RobotMoves


@dataclass
class VectorStep:
    """What one batched step returns. Arrays have one row per environment
    unless noted; ``done_index`` lists the environments that finished."""

    obs: np.ndarray            # (N, features) the observation to act on next (reset rows already reset)
    reward: np.ndarray         # (N,) float32
    terminated: np.ndarray     # (N,) bool: goal or obstacle
    truncated: np.ndarray      # (N,) bool: step limit reached
    success: np.ndarray        # (N,) bool
    collision: np.ndarray      # (N,) bool
    done_index: np.ndarray     # (D,) environments that finished this step
    final_obs: np.ndarray      # (D, features) their last observation, before any reset
    episode_length: np.ndarray  # (D,)
    episode_cost: np.ndarray   # (D,) sum of move lengths, bumps included
    episode_return: np.ndarray  # (D,)
    optimal_cost: np.ndarray   # (D,) planner cost from their start (NaN unless track_optimal)


class VectorGridWorld:
    """``n_envs`` environments of one scenario.

    With ``autoreset=False`` an environment plays one episode and then stays
    finished (``active`` is False; its rewards are 0): the shape of a test run.
    """

    def __init__(self, spec: GridSpec, n_envs: int, scenario: str = "dynamic-dynamic",
                 obstacles: int | str = "random", layout_seed: int | None = 0,
                 episode_seed: int | None = None, autoreset: bool = True,
                 track_optimal: bool = False, dtype=np.float32, robot_moves: MoveModel | None = None):
        if n_envs < 1:
            raise ValueError(f"n_envs must be at least 1, got {n_envs}")
        self.spec = spec
        self.n_envs = n_envs
        self.autoreset = autoreset
        self.track_optimal = track_optimal
        self.sampler = LayoutSampler(spec, scenario, obstacles, layout_seed, episode_seed)
        # With robot_moves, moves end as the physical robot's do (gridnav_sim.robot_moves): the
        # robot's true pose is kept in continuous coordinates and the cell holding it is shown.
        self.robot = None
        if robot_moves is not None:
            base = list(episode_seed) if isinstance(episode_seed, (tuple, list)) else [episode_seed or 0]
            self.robot = RobotMoves(spec, robot_moves, n_envs, seed=[*base, 104729])
        n, cells, acts = n_envs, spec.n_cells, spec.n_actions

        # (cell, action) tables: next cell (the same cell for a bump) and the move's reward.
        r, c = np.divmod(np.arange(cells), spec.cols)
        tr = r[:, None] + spec.deltas[None, :, 0]
        tc = c[:, None] + spec.deltas[None, :, 1]
        inside = (tr >= 0) & (tr < spec.rows) & (tc >= 0) & (tc < spec.cols)
        self._next = np.where(inside, tr * spec.cols + tc, np.arange(cells)[:, None]).ravel()
        # With diagonal_past_obstacle: collide, the two cells a diagonal passes beside; elsewhere
        # the destination itself, so the same lookup serves every move.
        self._corner = spec.diagonal_past_obstacle == "collide"
        diagonal = inside & (spec.deltas[None, :, 0] != 0) & (spec.deltas[None, :, 1] != 0)
        self._side_a = np.where(diagonal, tr * spec.cols + c[:, None], self._next.reshape(cells, -1)).ravel()
        self._side_b = np.where(diagonal, r[:, None] * spec.cols + tc, self._next.reshape(cells, -1)).ravel()
        self._move_reward = np.where(inside, -spec.move_costs[None, :], spec.rewards.boundary)
        self._move_reward = self._move_reward.astype(np.float32).ravel()
        self._move_cost = spec.move_costs.astype(np.float32)
        self._is_goal = (r == spec.goal_row)
        self._n_actions = acts

        self.obs = np.zeros((n, spec.n_features), dtype=dtype)
        self._bits = k = spec.bits_per_cell
        self._agent_bit, self._obstacle_bit = spec.agent_bit, spec.obstacle_bit
        self._obs3 = self.obs.reshape(n, cells, k)
        self._obs3[:, self._is_goal, spec.goal_bit] = 1
        self._obs_flat = self.obs.reshape(-1)
        self._obs_base = np.arange(n) * spec.n_features + spec.agent_bit
        self.cell = np.zeros(n, dtype=np.int64)
        self.obstacle_mask = np.zeros((n, cells), dtype=bool)
        self._mask_flat = self.obstacle_mask.reshape(-1)
        self._mask_base = np.arange(n) * cells
        self.steps = np.zeros(n, dtype=np.int64)
        self.ep_cost = np.zeros(n, dtype=np.float64)
        self.ep_return = np.zeros(n, dtype=np.float64)
        self.optimal_cost = np.full(n, np.nan)
        self.active = np.ones(n, dtype=bool)

    # ----------------------------------------------------------------- layout
    def reset(self) -> np.ndarray:
        """Draw a fresh layout for every environment; returns the observations."""
        self._reset_rows(np.arange(self.n_envs))
        self.active[:] = True
        return self.obs

    def pose(self, agent_cells, obstacle_masks, rows=None) -> np.ndarray:
        """Pose exact layouts: start cell indices and (len, cells) obstacle masks."""
        rows = np.arange(self.n_envs) if rows is None else np.asarray(rows)
        self._set_rows(rows, np.asarray(agent_cells, dtype=np.int64),
                       np.asarray(obstacle_masks, dtype=bool))
        self.active[rows] = True
        return self.obs

    def _reset_rows(self, rows: np.ndarray) -> None:
        agent, mask = self.sampler.sample(len(rows))
        self._set_rows(rows, agent, mask)

    def _set_rows(self, rows, agent, mask) -> None:
        self.obstacle_mask[rows] = mask
        self.cell[rows] = agent
        self._obs3[rows, :, self._obstacle_bit] = mask
        self._obs3[rows, :, self._agent_bit] = 0
        self._obs3[rows, agent, self._agent_bit] = 1
        if self.robot is not None:
            self.robot.place(rows, agent)
        self.steps[rows] = 0
        self.ep_cost[rows] = 0.0
        self.ep_return[rows] = 0.0
        if self.track_optimal:
            self.optimal_cost[rows] = cost_to_goal(self.spec, mask)[np.arange(len(rows)), agent]

    # ------------------------------------------------------------------- model
    def outcomes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What every action would do from every environment's state now, without moving.

        The grid world's own rules (the tables :meth:`step` uses): ``(next_obs, reward,
        terminated)`` of shapes (N, 8, features), (N, 8), (N, 8). A learner that knows the
        simulator is its model can learn from all eight moves of each state it visits.
        """
        if self.robot is not None:
            raise ValueError("outcomes() are the grid world's rules; with robot_moves a move's outcome is drawn")
        n, acts = self.n_envs, self._n_actions
        key = self.cell[:, None] * acts + np.arange(acts)[None, :]            # (N, 8)
        nxt = self._next[key]
        if self._corner:
            base = self._mask_base[:, None]
            side_a, side_b = self._side_a[key], self._side_b[key]
            nxt = np.where(self._mask_flat[base + side_a], side_a,
                           np.where(self._mask_flat[base + side_b], side_b, nxt))
        collision = self.obstacle_mask[np.arange(n)[:, None], nxt]
        success = self._is_goal[nxt]
        reward = self._move_reward[key].copy()
        reward[collision] = self.spec.rewards.obstacle
        reward[success] = self.spec.rewards.goal
        next_obs = np.repeat(self.obs[:, None, :], acts, axis=1)             # (N, 8, features)
        k, agent = self._bits, self.spec.agent_bit
        rows, cols = np.arange(n)[:, None], np.arange(acts)[None, :]
        next_obs[rows, cols, k * self.cell[:, None] + agent] = 0
        next_obs[rows, cols, k * nxt + agent] = 1
        return next_obs, reward, collision | success

    # ------------------------------------------------------------------- step
    def step(self, actions) -> VectorStep:
        actions = np.asarray(actions)
        if actions.shape != (self.n_envs,):
            raise ValueError(f"actions must have shape ({self.n_envs},), got {actions.shape}")
        if actions.dtype.kind not in "iu" or actions.min() < 0 or actions.max() >= self._n_actions:
            raise ValueError(f"actions must be integers in 0..{self._n_actions - 1}")
        key = self.cell * self._n_actions + actions
        if self.robot is not None:   # the robot's move: drawn, shown as the cell that holds its centre
            moved = self.robot.move(actions, self.obstacle_mask, None if self.autoreset else self.active)
            nxt, collision, success = moved.cell, moved.collision, moved.success
            reward = np.where(moved.bumped, self.spec.rewards.boundary, -self._move_cost[actions]).astype(np.float32)
        else:
            nxt = self._next[key]
            if self._corner:  # a scraped corner: the agent ends on that obstacle, as the single world says
                side_a, side_b = self._side_a[key], self._side_b[key]
                nxt = np.where(self._mask_flat[self._mask_base + side_a], side_a,
                               np.where(self._mask_flat[self._mask_base + side_b], side_b, nxt))
            collision = self._mask_flat[self._mask_base + nxt]
            success = self._is_goal[nxt]
            reward = self._move_reward[key]
        reward[collision] = self.spec.rewards.obstacle
        reward[success] = self.spec.rewards.goal

        if not self.autoreset:  # finished environments stay where they are
            idle = ~self.active
            nxt[idle] = self.cell[idle]
            reward[idle] = 0.0
            collision &= self.active
            success &= self.active

        self._obs_flat[self._obs_base + self._bits * self.cell] = 0
        self._obs_flat[self._obs_base + self._bits * nxt] = 1
        self.cell = nxt
        self.steps += self.active
        self.ep_cost += self._move_cost[actions] * self.active
        self.ep_return += reward
        terminated = collision | success
        truncated = (self.steps >= self.spec.max_steps) & ~terminated & self.active
        done = terminated | truncated
        done_index = np.flatnonzero(done)
        final_obs = self.obs[done_index]  # fancy indexing copies
        result = VectorStep(
            obs=self.obs, reward=reward, terminated=terminated, truncated=truncated,
            success=success, collision=collision, done_index=done_index, final_obs=final_obs,
            episode_length=self.steps[done_index].copy(), episode_cost=self.ep_cost[done_index].copy(),
            episode_return=self.ep_return[done_index].copy(),
            optimal_cost=self.optimal_cost[done_index].copy())
        if len(done_index):
            if self.autoreset:
                self._reset_rows(done_index)
            else:
                self.active[done_index] = False
        return result
