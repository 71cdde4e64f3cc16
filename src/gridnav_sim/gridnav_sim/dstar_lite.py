"""D* Lite (Koenig and Likhachev, AAAI 2002) on the grid world, with the free-space assumption.

The classical method for goal-directed navigation in unknown terrain: plan the cheapest path
to the goal as if every cell not known to hold an obstacle were free, follow it, and when
the robot sees an obstacle, repair the plan incrementally instead of planning anew. This is
the optimised version of the paper's Figure 4 (``km`` instead of re-keying the queue), in
the backward direction: the search starts at the goal and its ``g`` values are costs *to*
the goal, so the robot's moving start only enters the keys' heuristic.

On this grid: cells are vertices; a move to one of the 8 neighbours inside the arena costs
what eq. 6 charges (``GridSpec.move_costs``: 1 straight, 1.41 diagonal), and is impossible
(infinite cost) into or out of a known obstacle, or past one's corner where the spec's
``diagonal_past_obstacle`` is ``collide``; the goal is the whole end line (every cell of row
0 has ``rhs = 0``, as if joined to one goal vertex at no cost), so costs are the optimal
planner's (:mod:`gridnav_sim.planner`). The heuristic is the octile distance with the same
weights, ``1.41 min(|dr|, |dc|) + (max - min)``: consistent with those costs, as the
algorithm needs.

:class:`DStarLite` is the planner (``observe`` newly known obstacles, ``move_to`` the cell
reached, ``next_action``); :class:`DStarLiteDriver` plays it on a batch of on-board worlds
under turn-look-drive, reading only what the robot knows: the on-board state (its cell,
the obstacles it has seen) and its heading.
"""

from __future__ import annotations

import heapq
import math
from typing import Iterable

import numpy as np

from gridnav_core.gridworld import Cell, GridSpec
from gridnav_core.onboard import OnboardLayout

INF = math.inf


class DStarLite:
    """The D* Lite planner of one episode, from ``start``, knowing ``obstacles`` to begin with."""

    def __init__(self, spec: GridSpec, start: Cell, obstacles: Iterable[Cell] = ()):
        self.spec = spec
        self.start = self._last = tuple(start)
        self.blocked: set[Cell] = set()
        self._deltas = [tuple(int(v) for v in d) for d in spec.deltas]
        self._costs = [float(c) for c in spec.move_costs]
        self._diag = min(self._costs[a] for a in range(spec.n_actions) if spec.is_diagonal(a))
        self._straight = min(self._costs[a] for a in range(spec.n_actions) if not spec.is_diagonal(a))
        self.g: dict[Cell, float] = {}
        self.rhs: dict[Cell, float] = {}
        self.km = 0.0
        self._queue: list[tuple[float, float, Cell]] = []
        self._open: dict[Cell, tuple[float, float]] = {}   # the key each cell is queued with now
        self.expanded = 0           # vertices taken off the queue, over the whole episode
        self.replans = 0            # observations that changed an edge cost
        for c in range(spec.cols):
            goal = (spec.goal_row, c)
            self.rhs[goal] = 0.0
            self._push(goal)
        self.blocked |= {tuple(o) for o in obstacles}
        self.compute_shortest_path()

    # ------------------------------------------------------------- costs
    def heuristic(self, a: Cell, b: Cell) -> float:
        dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
        return self._diag * min(dr, dc) + self._straight * (max(dr, dc) - min(dr, dc))

    def neighbours(self, cell: Cell) -> list[tuple[int, Cell, float]]:
        """(action, neighbour, cost) of every move from ``cell`` inside the arena (cost INF where impossible)."""
        out = []
        for action, (dr, dc) in enumerate(self._deltas):
            nxt = (cell[0] + dr, cell[1] + dc)
            if self.spec.inside(nxt):
                out.append((action, nxt, self.cost(cell, action, nxt)))
        return out

    def cost(self, cell: Cell, action: int, nxt: Cell) -> float:
        if cell in self.blocked or nxt in self.blocked:
            return INF
        if any(side in self.blocked for side in self.spec.corner_cells(cell, action)):
            return INF
        return self._costs[action]

    def is_goal(self, cell: Cell) -> bool:
        return self.spec.is_goal(cell)

    # --------------------------------------------------------- the queue
    def key(self, cell: Cell) -> tuple[float, float]:
        best = min(self.g.get(cell, INF), self.rhs.get(cell, INF))
        return best + self.heuristic(self.start, cell) + self.km, best

    def _push(self, cell: Cell) -> None:
        key = self.key(cell)
        self._open[cell] = key
        heapq.heappush(self._queue, (key[0], key[1], cell))

    def _top(self) -> tuple[tuple[float, float], Cell | None]:
        while self._queue:
            k1, k2, cell = self._queue[0]
            if self._open.get(cell) == (k1, k2):
                return (k1, k2), cell
            heapq.heappop(self._queue)   # a stale entry: the cell was re-queued or taken off since
        return (INF, INF), None

    def update_vertex(self, cell: Cell) -> None:
        if not self.is_goal(cell):
            self.rhs[cell] = min((c + self.g.get(n, INF) for _, n, c in self.neighbours(cell)), default=INF)
        self._open.pop(cell, None)
        if self.g.get(cell, INF) != self.rhs.get(cell, INF):
            self._push(cell)

    def compute_shortest_path(self) -> None:
        start = self.start
        while True:
            top, cell = self._top()
            if cell is None or not (_less(top, self.key(start)) or self.rhs.get(start, INF) > self.g.get(start, INF)):
                return
            heapq.heappop(self._queue)
            del self._open[cell]
            self.expanded += 1
            new = self.key(cell)
            g, rhs = self.g.get(cell, INF), self.rhs.get(cell, INF)
            if _less(top, new):
                self._push(cell)
            elif g > rhs:
                self.g[cell] = rhs
                for _, n, _c in self.neighbours(cell):
                    self.update_vertex(n)
            else:
                self.g[cell] = INF
                for _, n, _c in self.neighbours(cell):
                    self.update_vertex(n)
                self.update_vertex(cell)

    # ----------------------------------------------------------- the robot
    def observe(self, obstacles: Iterable[Cell]) -> bool:
        """Cells now known to hold obstacles (known ones may repeat); True if any edge cost changed."""
        new = {tuple(o) for o in obstacles} - self.blocked
        if not new:
            return False
        self.km += self.heuristic(self._last, self.start)
        self._last = self.start
        self.blocked |= new
        touched = set()
        for cell in new:   # every edge into, out of or past a new obstacle joins two of its neighbours (or it)
            touched.add(cell)
            touched.update(n for _, n, _c in self.neighbours(cell))
        for cell in touched:
            self.update_vertex(cell)
        self.replans += 1
        self.compute_shortest_path()
        return True

    def move_to(self, cell: Cell) -> None:
        """The robot is now on ``cell`` (the plan is repaired from there at the next change)."""
        self.start = tuple(cell)

    @property
    def cost_to_goal(self) -> float:
        """The cheapest cost from the robot's cell to the end line on what is known (free space elsewhere).

        The best move's cost plus its cell's ``g``: the optimised search may stop with the start's own
        ``g`` not yet lowered to its ``rhs`` (Figure 4 loops only while ``rhs(start) > g(start)``).
        """
        if self.is_goal(self.start):
            return 0.0
        return min((c + self.g.get(n, INF) for _, n, c in self.neighbours(self.start)), default=INF)

    def best_actions(self) -> list[int]:
        """The moves that start a cheapest path from the robot's cell (ties all listed, by action)."""
        options = [(c + self.g.get(n, INF), a) for a, n, c in self.neighbours(self.start)]
        best = min(v for v, _ in options)
        if best == INF:
            return []
        return [a for v, a in options if v <= best + 1e-9]

    def next_action(self, heading: int | None = None) -> int:
        """The first move of a cheapest path; among equal ones the current ``heading`` (no turn), else the lowest.

        With no path at all (never on a solvable layout: free space only adds paths) it heads north.
        """
        best = self.best_actions()
        if not best:
            return 0
        return heading if heading in best else best[0]

    def path(self, limit: int | None = None) -> list[Cell]:
        """The planned path from the robot's cell to the end line on what is known (ties by lowest action)."""
        cell, out = self.start, [self.start]
        for _ in range(limit or self.spec.n_cells):
            if self.is_goal(cell):
                break
            options = [(c + self.g.get(n, INF), a, n) for a, n, c in self.neighbours(cell)]
            value, _, nxt = min(options)
            if value == INF:
                break
            out.append(nxt)
            cell = nxt
        return out


def _less(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Key order (lexicographic), with a tolerance for float sums: 1.41 + 1 + ... in different orders."""
    if a[0] < b[0] - 1e-9:
        return True
    return abs(a[0] - b[0]) <= 1e-9 and a[1] < b[1] - 1e-9


class DStarLiteDriver:
    """D* Lite for every environment of a batch of on-board worlds, under turn-look-drive.

    ``driver(states, headings) -> actions``: each call reads a robot's on-board state (its
    cell and the obstacles seen so far) and heading, tells that environment's planner what is
    new, and answers the heading of its plan's first move (the current heading where it ties:
    a drive, not a turn). Each environment plays one episode (the worlds of an evaluation do
    not reset themselves); a planner is made at its first call. :meth:`reset` forgets them all.
    """

    def __init__(self, spec: GridSpec):
        self.spec = spec
        self.layout = OnboardLayout(spec)
        self.planners: dict[int, DStarLite] = {}

    def __call__(self, states: np.ndarray, headings: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        n = states.shape[0]
        actions = np.zeros(n, dtype=np.int64)
        bits = states.reshape(n, self.spec.n_cells, self.layout.bits_per_cell)
        for i in range(n):
            if active is not None and not active[i]:
                continue
            agent = self.spec.cell(int(np.argmax(bits[i, :, self.layout.agent_bit])))
            known = [self.spec.cell(k) for k in np.flatnonzero(bits[i, :, self.layout.obstacle_bit])]
            planner = self.planners.get(i)
            if planner is None:
                planner = self.planners[i] = DStarLite(self.spec, agent, known)
            else:
                planner.move_to(agent)
                planner.observe(known)
            actions[i] = planner.next_action(int(headings[i]))
        return actions

    def reset(self) -> None:
        self.planners.clear()
