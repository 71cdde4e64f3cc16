"""Optimal planner: Dijkstra over the 8-connected grid (the yardstick of path optimality).

Moves cost what eq. 6 charges for them (1 straight, 1.41 diagonal); a path ends
on the first goal-line cell it enters; obstacle cells are never entered. As in
the simulator, only a move's destination matters, unless the spec's
``diagonal_past_obstacle`` is ``collide``: then no diagonal passes an obstacle.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from gridnav_core.gridworld import Cell, GridSpec, LayoutError


class UnsolvableLayout(LayoutError):
    """No path leads from the start to the goal line."""


@dataclass(frozen=True)
class Plan:
    cost: float
    path: tuple[Cell, ...]     # start first, the goal-line cell last
    actions: tuple[int, ...]   # one per move


def plan(spec: GridSpec, start: Cell, obstacles: Iterable[Cell]) -> Plan:
    """The cheapest path from ``start`` to the goal line, or :class:`UnsolvableLayout`."""
    start, obs = spec.check_layout(start, obstacles)
    blocked = set(obs)
    deltas = spec.deltas
    costs = spec.move_costs
    best = {start: 0.0}
    parent: dict[Cell, tuple[Cell, int]] = {}
    frontier = [(0.0, start)]
    while frontier:
        cost, cell = heapq.heappop(frontier)
        if cost > best[cell]:
            continue
        if spec.is_goal(cell):
            return _unwind(start, cell, cost, parent)
        for action, (dr, dc) in enumerate(deltas):
            nxt = (cell[0] + int(dr), cell[1] + int(dc))
            if not spec.inside(nxt) or nxt in blocked or any(c in blocked for c in spec.corner_cells(cell, action)):
                continue
            new = cost + float(costs[action])
            if new < best.get(nxt, float("inf")) - 1e-12:
                best[nxt] = new
                parent[nxt] = (cell, action)
                heapq.heappush(frontier, (new, nxt))
    raise UnsolvableLayout(f"no path from {start} to the goal line past obstacles {sorted(blocked)}")


def _unwind(start: Cell, end: Cell, cost: float, parent) -> Plan:
    path, actions = [end], []
    while path[-1] != start:
        prev, action = parent[path[-1]]
        path.append(prev)
        actions.append(action)
    return Plan(cost=cost, path=tuple(reversed(path)), actions=tuple(reversed(actions)))


def cost_to_goal(spec: GridSpec, obstacle_masks: np.ndarray) -> np.ndarray:
    """Optimal cost to the goal line from every cell of many layouts at once.

    ``obstacle_masks`` is (N, rows*cols) bool; the result is (N, rows*cols)
    float64 with 0 on the goal line and ``inf`` on obstacles and on cells with
    no path. Bellman-Ford sweeps until nothing changes (the batched twin of
    :func:`plan`, used to score many evaluation episodes).
    """
    masks = np.asarray(obstacle_masks, dtype=bool).reshape(-1, spec.rows, spec.cols)
    n = masks.shape[0]
    R, C = spec.rows, spec.cols
    cost = np.full((n, R, C), np.inf)
    cost[:, spec.goal_row, :] = 0.0
    moves = []
    for (dr, dc), w in zip(spec.deltas.tolist(), spec.move_costs.tolist()):
        rows, cols = slice(max(0, -dr), R - max(0, dr)), slice(max(0, -dc), C - max(0, dc))
        penalty = np.zeros((n, rows.stop - rows.start, cols.stop - cols.start))
        if dr and dc and spec.diagonal_past_obstacle == "collide":
            # the move from (r, c) passes beside (r + dr, c) and (r, c + dc): no move past an obstacle
            beside = (masks[:, max(0, dr):R - max(0, -dr), cols] | masks[:, rows, max(0, dc):C - max(0, -dc)])
            penalty[beside] = np.inf
        moves.append((rows, cols, slice(max(0, dr), R - max(0, -dr)), slice(max(0, dc), C - max(0, -dc)),
                      w + penalty))
    for _ in range(spec.n_cells):
        new = cost.copy()
        for rows, cols, src_rows, src_cols, w in moves:
            # new[r, c] = min(new[r, c], w + cost[r + dr, c + dc]) where the neighbour exists
            dst = new[:, rows, cols]
            np.minimum(dst, cost[:, src_rows, src_cols] + w, out=dst)
        new[masks] = np.inf
        new[:, spec.goal_row, :] = 0.0
        if np.array_equal(new, cost):
            break
        cost = new
    return cost.reshape(n, spec.n_cells)
