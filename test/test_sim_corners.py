"""diagonal_past_obstacle: collide, the grid world that matches a round robot's footprint.

The same contracts as the paper's grid world, under the stricter rule: single and batched
worlds agree, the planner is optimal, and layouts are solvable under the rule they are
played with.
"""

import itertools

import numpy as np
import pytest

from gridnav_core import config
from gridnav_sim.layouts import LayoutSampler
from gridnav_core.gridworld import GridSpec
from gridnav_sim.planner import UnsolvableLayout, cost_to_goal, plan
from gridnav_sim.vector import VectorGridWorld
from gridnav_sim.world import GridWorld
from test_sim_planner import brute_force   # the same exhaustive search, under the spec's rule

STRICT = GridSpec.from_config(diagonal_past_obstacle="collide")
PAPER = GridSpec.from_config()
N, NE, E, SE, S, SW, W, NW = range(8)


def test_the_paper_grid_world_lets_diagonals_pass_corners_by_default():
    assert PAPER.diagonal_past_obstacle == "pass" == config.load()["actions"]["diagonal_past_obstacle"]
    world = GridWorld(PAPER)
    world.reset((4, 4), [(3, 4)])
    assert world.step(NE).reward == -1.41 and world.agent == (3, 5)


@pytest.mark.parametrize("action,beside", [(NE, (3, 4)), (NE, (4, 5)), (SW, (5, 4)), (NW, (4, 3)), (SE, (4, 5))])
def test_a_diagonal_past_an_obstacle_collides_with_it(action, beside):
    world = GridWorld(STRICT)
    world.reset((4, 4), [beside])
    res = world.step(action)
    assert (res.reward, res.terminated, res.collision) == (-25.0, True, True)
    assert world.agent == beside  # the agent bit lands on the obstacle it scraped, as perception would show


def test_straight_moves_and_free_diagonals_are_unchanged():
    world = GridWorld(STRICT)
    world.reset((4, 4), [(3, 3), (3, 5)])
    assert world.step(N).reward == -1.0          # between two obstacles, straight: fine
    world.reset((4, 4), [(2, 6)])
    assert world.step(NE).reward == -1.41        # nothing beside the path
    world.reset((4, 9), [(3, 9)])
    res = world.step(NE)                         # into the wall: a bump, not a corner collision
    assert res.reward == -5.0 and res.bumped


def test_bad_rule_is_named():
    with pytest.raises(config.ConfigError, match="diagonal_past_obstacle must be one of pass, collide"):
        GridSpec.from_config(diagonal_past_obstacle="slide")


def test_vector_equals_single_under_the_corner_rule():
    n = 64
    venv = VectorGridWorld(STRICT, n, "dynamic-dynamic", 8, episode_seed=5)
    obs = venv.reset().copy()
    singles = [GridWorld(STRICT) for _ in range(n)]

    def layout(i):
        return STRICT.cell(venv.cell[i]), [STRICT.cell(j) for j in np.flatnonzero(venv.obstacle_mask[i])]
    for i, w in enumerate(singles):
        w.reset(*layout(i))
    rng = np.random.default_rng(1)
    corner_hits = 0
    for _ in range(300):
        actions = rng.integers(0, 8, size=n)
        before = [w.agent for w in singles]
        res = venv.step(actions)
        done = {int(i): k for k, i in enumerate(res.done_index)}
        for i, w in enumerate(singles):
            ref = w.step(int(actions[i]))
            assert (res.reward[i], res.collision[i], res.terminated[i], res.truncated[i]) == \
                pytest.approx((ref.reward, ref.collision, ref.terminated, ref.truncated))
            corner_hits += ref.collision and w.agent != tuple(np.add(before[i], STRICT.deltas[actions[i]]))
            if i in done:
                np.testing.assert_array_equal(res.final_obs[done[i]], ref.obs)
                w.reset(*layout(i))
            else:
                np.testing.assert_array_equal(res.obs[i], ref.obs)
    assert corner_hits > 20   # the rule was exercised, not just the paper's collisions


def test_planner_is_optimal_under_the_rule_on_every_small_layout():
    small = GridSpec.from_config(rows=4, cols=3, random_obstacles=(1, 3), diagonal_past_obstacle="collide")
    free = [(r, c) for r in range(1, 4) for c in range(3)]
    differs = 0
    for k in (1, 2, 3):
        for obstacles in itertools.combinations(free, k):
            for start in (f for f in free if f not in obstacles):
                expected = brute_force(small, start, obstacles)
                if np.isinf(expected):
                    with pytest.raises(UnsolvableLayout):
                        plan(small, start, obstacles)
                else:
                    got = plan(small, start, obstacles)
                    assert got.cost == pytest.approx(expected)
                    loose = GridSpec.from_config(rows=4, cols=3, random_obstacles=(1, 3))
                    try:
                        differs += plan(loose, start, obstacles).cost < got.cost - 1e-9
                    except UnsolvableLayout:
                        pass
    assert differs > 0   # the rule changes some optimal paths


def test_batched_costs_and_reachability_follow_the_rule():
    sampler = LayoutSampler(STRICT, "dynamic-dynamic", 8, episode_seed=2)
    agent, masks = sampler.sample(300)
    costs = cost_to_goal(STRICT, masks)
    reach = sampler.reachable(masks)
    for i in range(300):
        obstacles = [STRICT.cell(j) for j in np.flatnonzero(masks[i])]
        assert costs[i, agent[i]] == pytest.approx(plan(STRICT, STRICT.cell(agent[i]), obstacles).cost)
        for cell in (np.flatnonzero(~masks[i][STRICT.cols:]) + STRICT.cols)[::7]:
            try:
                plan(STRICT, STRICT.cell(cell), obstacles)
                ok = True
            except UnsolvableLayout:
                ok = False
            assert reach[i, cell] == ok and np.isfinite(costs[i, cell]) == ok


def test_the_trainer_learns_and_tests_under_the_rule_it_was_given(tmp_path):
    from gridnav_agent.policy import load_policy
    from gridnav_agent.trainer import RunSettings, Trainer
    t = Trainer(RunSettings(episodes=100, preset="paper", eval_every=0, test_episodes=20, run_dir=str(tmp_path),
                            tensorboard=False, diagonal_past_obstacle="collide"))
    assert t.spec.diagonal_past_obstacle == "collide" and all(w.venv.spec is t.spec for w in t.worlds)
    while not t.done:
        t.train_for(5)
    assert load_policy(t.finish()).metadata["grid"]["diagonal_past_obstacle"] == "collide"
