"""Drawing the layouts of the paper's three scenarios (Tables II-IV).

A layout is a start cell and a set of obstacle cells in rows 1..rows-1, never
on each other. Every layout handed out is solvable: the start is connected to
the goal line (checked by a flood fill over the 8-connected free cells, which
the tests hold against the Dijkstra planner), or the layout is drawn again.

Layouts are drawn in numpy batches, ahead of use, so the batched simulator
resets thousands of environments per millisecond. Each episode of a dynamic
scenario still gets its own independently drawn layout; nothing is reused.
"""

from __future__ import annotations

import numpy as np

from gridnav_core.gridworld import GridSpec


class LayoutSampler:
    """Layouts of one scenario, reproducible from two seeds.

    ``layout_seed`` fixes whatever a scenario keeps fixed (the obstacles of
    ``fixed-*``, the start of ``fixed-fixed``); ``episode_seed`` drives what it
    draws anew every episode. Training and testing share the layout seed and
    use different episode seeds.
    """

    def __init__(self, spec: GridSpec, scenario: str, obstacles: int | str,
                 layout_seed: int | None = 0, episode_seed: int | None = None):
        self.spec = spec
        self.scenario = scenario
        self.obstacles = spec.check_scenario(scenario, obstacles)
        self._rng = np.random.default_rng(episode_seed)
        self._bits = np.left_shift(np.uint64(1), np.arange(spec.cols, dtype=np.uint64))
        self._full_row = np.uint64((1 << spec.cols) - 1)
        self._fixed_agent: np.ndarray | None = None
        self._fixed_mask: np.ndarray | None = None
        self._fixed_reach: np.ndarray | None = None
        if scenario != "dynamic-dynamic":
            agent, mask = self._draw(1, np.random.default_rng(layout_seed))
            self._fixed_agent, self._fixed_mask = agent, mask
            self._fixed_reach = self.reachable(mask)[0]
        self._queue_agent = np.empty(0, dtype=np.int64)
        self._queue_mask = np.empty((0, spec.n_cells), dtype=bool)

    # ----------------------------------------------------------------- public
    def sample(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` layouts: start cell indices (n,) int64 and obstacle masks (n, cells) bool."""
        if self.scenario == "fixed-fixed":
            return (np.repeat(self._fixed_agent, n),
                    np.repeat(self._fixed_mask, n, axis=0))
        while len(self._queue_agent) < n:
            agent, mask = self._draw_chunk(max(n, self.spec.layout_chunk))
            self._queue_agent = np.concatenate([self._queue_agent, agent])
            self._queue_mask = np.concatenate([self._queue_mask, mask])
        agent, mask = self._queue_agent[:n], self._queue_mask[:n]
        self._queue_agent, self._queue_mask = self._queue_agent[n:], self._queue_mask[n:]
        return agent, mask

    def reachable(self, masks: np.ndarray) -> np.ndarray:
        """(N, cells) bool: free cells connected to the goal line, for (N, cells) obstacle masks."""
        spec = self.spec
        masks = np.asarray(masks, dtype=bool).reshape(-1, spec.rows, spec.cols)
        free = self._full_row & ~(masks.astype(np.uint64) * self._bits).sum(axis=2, dtype=np.uint64)
        reach = np.zeros_like(free)
        reach[:, spec.goal_row] = free[:, spec.goal_row]
        one, full = np.uint64(1), self._full_row
        corners = spec.diagonal_past_obstacle == "collide"
        for _ in range(spec.n_cells):
            # Bit c of a row is column c: "<< 1" moves every cell one column east.
            across = (reach | (reach << one) | (reach >> one)) & full
            if not corners:   # any diagonal neighbour, as the simulator allows
                grown = across.copy()
                grown[:, 1:] |= across[:, :-1]
                grown[:, :-1] |= across[:, 1:]
            else:             # a diagonal only where both cells beside it are free
                grown = across.copy()
                grown[:, 1:] |= reach[:, :-1]      # straight down
                grown[:, :-1] |= reach[:, 1:]      # straight up
                for above, below in ((slice(None, -1), slice(1, None)), (slice(1, None), slice(None, -1))):
                    src, beside = reach[:, above], free[:, above]   # the row moved from, and its free cells
                    here = free[:, below]
                    grown[:, below] |= ((src << one) & beside & (here << one)) & full   # from column c-1
                    grown[:, below] |= ((src >> one) & beside & (here >> one)) & full   # from column c+1
            grown &= free
            if np.array_equal(grown, reach):
                break
            reach = grown
        return ((reach[:, :, None] & self._bits) != 0).reshape(-1, spec.n_cells)

    # -------------------------------------------------------------- internals
    def _count(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if self.obstacles == "random":
            lo, hi = self.spec.random_obstacles
            return rng.integers(lo, hi + 1, size=n)
        return np.full(n, self.obstacles, dtype=np.int64)

    def _draw(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Draw obstacles and start jointly, redrawing any layout whose start is cut off."""
        agent = np.empty(n, dtype=np.int64)
        mask = np.empty((n, self.spec.n_cells), dtype=bool)
        todo = np.arange(n)
        while len(todo):
            a, m = self._draw_unchecked(len(todo), rng)
            ok = self.reachable(m)[np.arange(len(todo)), a]
            agent[todo[ok]], mask[todo[ok]] = a[ok], m[ok]
            todo = todo[~ok]
        return agent, mask

    def _draw_unchecked(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        spec = self.spec
        counts = self._count(n, rng)
        k_max = int(counts.max())
        # A uniformly random ordered sample of k_max + 1 distinct free cells:
        # the k smallest random keys are obstacles, the next one is the start.
        keys = rng.random((n, spec.free_cells))
        pick = np.argpartition(keys, k_max, axis=1)[:, :k_max + 1]
        pick = np.take_along_axis(pick, np.argsort(np.take_along_axis(keys, pick, 1), axis=1), 1)
        pick += spec.cols  # free cells start at row 1
        mask = np.zeros((n, spec.n_cells), dtype=bool)
        rows = np.repeat(np.arange(n), k_max)
        is_obstacle = (np.arange(k_max) < counts[:, None]).ravel()
        mask[rows[is_obstacle], pick[:, :k_max].ravel()[is_obstacle]] = True
        agent = pick[np.arange(n), counts]
        return agent, mask

    def _draw_chunk(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        if self.scenario == "dynamic-dynamic":
            return self._draw(n, self._rng)
        # fixed-dynamic: a fresh start among the free cells connected to the goal line
        candidates = np.flatnonzero(self._fixed_reach[self.spec.cols:]) + self.spec.cols
        agent = candidates[self._rng.integers(0, len(candidates), size=n)]
        return agent, np.repeat(self._fixed_mask, n, axis=0)
