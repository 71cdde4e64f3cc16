"""D* Lite: against the optimal planner on fully known maps, against planning from scratch after every
look, and on hand-made layouts where the free-space assumption must replan."""

import dataclasses

import numpy as np
import pytest

from gridnav_core.gridworld import GridSpec
from gridnav_sim.dstar_lite import DStarLite, DStarLiteDriver
from gridnav_sim.layouts import LayoutSampler
from gridnav_sim.onboard import OnboardWorld, play
from gridnav_sim.planner import cost_to_goal, plan

SPEC = GridSpec.from_config()
DENSE = dataclasses.replace(SPEC, random_obstacles=(1, 24))
COLLIDE = dataclasses.replace(DENSE, diagonal_past_obstacle="collide")


def cells_of(spec, mask):
    return [spec.cell(k) for k in np.flatnonzero(mask)]


@pytest.mark.parametrize("spec", [SPEC, DENSE, COLLIDE], ids=["paper", "3x", "3x-collide"])
def test_on_a_known_map_it_is_the_optimal_planner(spec):
    agent, masks = LayoutSampler(spec, "dynamic-dynamic", "random", episode_seed=11).sample(150)
    for start, mask in zip(agent, masks):
        start, obstacles = spec.cell(start), cells_of(spec, mask)
        best = plan(spec, start, obstacles)
        dstar = DStarLite(spec, start, obstacles)
        assert dstar.cost_to_goal == pytest.approx(best.cost)
        # following its plan costs exactly that, and never enters an obstacle
        path = dstar.path()
        assert spec.is_goal(path[-1]) and not set(path) & set(obstacles)
        cost = sum(spec.move_cost(spec.deltas.tolist().index([b[0] - a[0], b[1] - a[1]])) for a, b in zip(path, path[1:]))
        assert cost == pytest.approx(best.cost)


def replanned_from_scratch(spec, states, headings):
    """Free-space replanning without D* Lite: the cost to go of the known map, from scratch (the batched
    Bellman-Ford of gridnav_sim.planner), and the same choice of move (cheapest; the heading on a tie,
    else the lowest action)."""
    n = len(states)
    bits = states.reshape(n, spec.n_cells, 4)
    go = cost_to_goal(spec, bits[:, :, 2] > 0)
    actions = np.zeros(n, dtype=np.int64)
    for i in range(n):
        cell = spec.cell(int(np.argmax(bits[i, :, 0])))
        known = set(cells_of(spec, bits[i, :, 2] > 0))
        options = []
        for a, (dr, dc) in enumerate(spec.deltas.tolist()):
            nxt = (cell[0] + dr, cell[1] + dc)
            if spec.inside(nxt) and nxt not in known and not any(s in known for s in spec.corner_cells(cell, a)):
                options.append((spec.move_cost(a) + go[i, spec.index(nxt)], a))
        if not options:
            continue
        best = min(v for v, _ in options)
        ties = [a for v, a in options if v <= best + 1e-9]
        actions[i] = headings[i] if headings[i] in ties else ties[0]
    return actions


@pytest.mark.parametrize("spec", [SPEC, DENSE, COLLIDE], ids=["paper", "3x", "3x-collide"])
def test_its_incremental_repairs_give_what_planning_from_scratch_gives(spec):
    """After every look D* Lite's cost to go is the known map's optimum, and the robot's whole sequence of
    turns and drives is the one a planner run from scratch at every step chooses."""
    driver = DStarLiteDriver(spec)
    world = OnboardWorld(spec, 100, episode_seed=21, autoreset=False, track_optimal=True)

    def checked(states, headings):
        actions = driver(states, headings)
        playing = np.flatnonzero(world.active)
        for i in playing:
            planner = driver.planners[i]
            agent = spec.cell(int(np.argmax(states[i].reshape(-1, 4)[:, 0])))
            assert planner.cost_to_goal == pytest.approx(plan(spec, agent, planner.blocked).cost)
        assert np.array_equal(actions[playing], replanned_from_scratch(spec, states, headings)[playing])
        return actions

    episodes = play(checked, world)
    if spec.diagonal_past_obstacle == "pass":
        assert episodes.success.all()
    else:   # a diagonal may scrape a corner the camera has not shown (the cells beside it are out of view)
        assert (episodes.success | episodes.collision).all() and episodes.success.mean() > 0.9
    assert sum(p.replans for p in driver.planners.values()) > 10   # the free-space assumption was wrong often


def posed_world(spec, start, obstacles):
    world = OnboardWorld(spec, 1, autoreset=False, track_optimal=True)
    mask = np.zeros((1, spec.n_cells), bool)
    mask[0, [spec.index(o) for o in obstacles]] = True
    return world, (np.array([spec.index(start)]), mask)


def test_a_wall_seen_late_makes_it_replan_and_go_round():
    # A wall across row 3 but for its last cell; the robot starts under its far end facing north and
    # sees the wall only 3 cells ahead: the free-space plan (straight north, 7 moves) fails.
    wall = [(3, c) for c in range(9)]
    world, layout = posed_world(SPEC, (7, 0), wall)
    driver = DStarLiteDriver(SPEC)
    ep = play(driver, world, layout)
    planner = driver.planners[0]
    assert ep.success[0] and not ep.collision[0]
    assert planner.replans >= 2                           # more of the wall comes into view as it goes
    assert ep.cost[0] > ep.optimal_cost[0]                # the price of not knowing
    assert (3, 9) in [p for p in ep.path_cells(0)] or (2, 9) in ep.path_cells(0)   # through the gap
    # every drive went into a free cell
    assert not set(ep.path_cells(0)) & set(wall)


def test_a_dead_end_is_left_again():
    # A cup open to the south around the start: the plan north hits its bottom, then both sides
    # must be seen before the robot backs out and goes round.
    cup = [(3, 3), (3, 4), (3, 5), (3, 6), (4, 3), (5, 3), (4, 6), (5, 6)]
    world, layout = posed_world(SPEC, (5, 4), cup)
    driver = DStarLiteDriver(SPEC)
    ep = play(driver, world, layout)
    assert ep.success[0] and driver.planners[0].replans >= 2
    cells = ep.path_cells(0)
    assert max(r for r, _ in cells) >= 5 and not set(cells) & set(cup)
    assert ep.cost[0] > ep.optimal_cost[0] and ep.turns[0] >= 2


def test_known_obstacles_again_change_nothing_and_keys_stay_ordered():
    planner = DStarLite(SPEC, (7, 4), [(6, 4)])
    before = dict(planner.g)
    assert planner.observe([(6, 4)]) is False and planner.g == before and planner.replans == 0
    assert planner.observe([(6, 4), (5, 4)]) is True and planner.replans == 1
    assert planner.heuristic((7, 4), (4, 7)) == pytest.approx(3 * 1.41)
    assert planner.heuristic((7, 4), (2, 4)) == pytest.approx(5)


@pytest.mark.parametrize("spec", [SPEC, DENSE], ids=["paper", "3x"])
def test_it_never_collides_and_never_times_out(spec):
    episodes = play(DStarLiteDriver(spec), OnboardWorld(spec, 300, episode_seed=31, autoreset=False,
                                                        track_optimal=True))
    assert episodes.success.all()
    assert (episodes.cost >= episodes.optimal_cost - 1e-9).all()
