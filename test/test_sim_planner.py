"""The Dijkstra planner against brute-force search, and its batched twin."""

import itertools

import numpy as np
import pytest

from gridnav_sim.layouts import LayoutSampler
from gridnav_core.gridworld import GridSpec
from gridnav_sim.planner import UnsolvableLayout, cost_to_goal, plan

SMALL = GridSpec.from_config(rows=4, cols=3, random_obstacles=(1, 4))


def brute_force(spec, start, obstacles):
    """Cheapest cost over every simple path from start to the goal line (exhaustive DFS), under
    the spec's diagonal rule (with ``collide``, a diagonal beside an obstacle is no path)."""
    best = [np.inf]
    blocked = set(obstacles)

    def walk(cell, cost, seen):
        if cost >= best[0]:
            return
        if spec.is_goal(cell):
            best[0] = cost
            return
        for a, (dr, dc) in enumerate(spec.deltas.tolist()):
            nxt = (cell[0] + dr, cell[1] + dc)
            if (spec.inside(nxt) and nxt not in blocked and nxt not in seen
                    and not any(c in blocked for c in spec.corner_cells(cell, a))):
                walk(nxt, cost + spec.move_cost(a), seen | {nxt})

    walk(start, 0.0, {start})
    return best[0]


def all_layouts(spec, n_obstacles):
    free = [(r, c) for r in range(1, spec.rows) for c in range(spec.cols)]
    for obstacles in itertools.combinations(free, n_obstacles):
        for start in free:
            if start not in obstacles:
                yield start, obstacles


@pytest.mark.parametrize("n_obstacles", [0, 1, 2, 3, 4])
def test_planner_matches_brute_force_on_every_small_layout(n_obstacles):
    checked = unsolvable = 0
    for start, obstacles in all_layouts(SMALL, n_obstacles):
        expected = brute_force(SMALL, start, obstacles)
        if np.isinf(expected):
            with pytest.raises(UnsolvableLayout):
                plan(SMALL, start, obstacles)
            unsolvable += 1
        else:
            result = plan(SMALL, start, obstacles)
            assert result.cost == pytest.approx(expected)
            # the path is legal and costs what it says
            assert result.path[0] == start and SMALL.is_goal(result.path[-1])
            assert not set(result.path) & set(obstacles)
            assert sum(SMALL.move_cost(a) for a in result.actions) == pytest.approx(result.cost)
            for a, (p, q) in zip(result.actions, zip(result.path, result.path[1:])):
                assert tuple(SMALL.deltas[a]) == (q[0] - p[0], q[1] - p[1])
        checked += 1
    assert checked > 0
    if n_obstacles >= 3:
        assert unsolvable > 0  # the small grid has walled-in starts; they must be caught


def test_planner_prefers_straight_over_diagonal_and_detours():
    spec = GridSpec.from_config()
    assert plan(spec, (5, 5), []).cost == pytest.approx(5.0)
    # a wall in front forces one diagonal sidestep: 1.41 + 4
    assert plan(spec, (5, 5), [(4, 5)]).cost == pytest.approx(1.41 + 4.0)


def test_batched_cost_to_goal_matches_dijkstra():
    spec = GridSpec.from_config()
    sampler = LayoutSampler(spec, "dynamic-dynamic", "random", episode_seed=3)
    agent, masks = sampler.sample(200)
    costs = cost_to_goal(spec, masks)
    for i in range(200):
        obstacles = [spec.cell(j) for j in np.flatnonzero(masks[i])]
        assert costs[i, agent[i]] == pytest.approx(plan(spec, spec.cell(agent[i]), obstacles).cost)
    assert np.isinf(costs[masks]).all()
    assert (costs[:, :spec.cols] == 0).all()


def test_unsolvable_corner_is_rejected():
    spec = GridSpec.from_config()
    with pytest.raises(UnsolvableLayout, match="no path"):
        plan(spec, (7, 0), [(6, 0), (6, 1), (7, 1)])
    mask = np.zeros((1, spec.n_cells), bool)
    mask[0, [60, 61, 71]] = True
    assert np.isinf(cost_to_goal(spec, mask)[0, 70])
