"""Scenario generation: fixed stays fixed, dynamic varies, counts right, always solvable."""

import numpy as np
import pytest

from gridnav_sim.layouts import LayoutSampler
from gridnav_core.gridworld import GridSpec
from gridnav_sim.planner import plan

SPEC = GridSpec.from_config()


def layouts(sampler, n):
    agent, masks = sampler.sample(n)
    return [(int(a), tuple(np.flatnonzero(m))) for a, m in zip(agent, masks)]


@pytest.mark.parametrize("count", [2, 4, 6, 8])
def test_fixed_fixed_is_one_layout_per_seed(count):
    a = layouts(LayoutSampler(SPEC, "fixed-fixed", count, layout_seed=5, episode_seed=1), 50)
    b = layouts(LayoutSampler(SPEC, "fixed-fixed", count, layout_seed=5, episode_seed=2), 50)
    assert len(set(a)) == 1 and set(a) == set(b)
    c = layouts(LayoutSampler(SPEC, "fixed-fixed", count, layout_seed=6), 1)
    assert c[0] != a[0]
    assert len(a[0][1]) == count


def test_fixed_dynamic_keeps_obstacles_and_moves_the_start():
    s = LayoutSampler(SPEC, "fixed-dynamic", 6, layout_seed=9, episode_seed=0)
    drawn = layouts(s, 500)
    assert len({obs for _, obs in drawn}) == 1
    starts = {a for a, _ in drawn}
    assert len(starts) > 30
    other_seed = layouts(LayoutSampler(SPEC, "fixed-dynamic", 6, layout_seed=9, episode_seed=1), 1)
    assert other_seed[0][1] == drawn[0][1]


def test_dynamic_dynamic_draws_everything_anew():
    drawn = layouts(LayoutSampler(SPEC, "dynamic-dynamic", 4, episode_seed=0), 1000)
    assert len({obs for _, obs in drawn}) > 990
    again = layouts(LayoutSampler(SPEC, "dynamic-dynamic", 4, episode_seed=0), 1000)
    assert drawn == again  # reproducible from the seed


@pytest.mark.parametrize("scenario", ["fixed-fixed", "fixed-dynamic", "dynamic-dynamic"])
@pytest.mark.parametrize("count", [2, 8, "random"])
def test_layouts_obey_the_contract_and_are_solvable(scenario, count):
    for seed in range(3):
        s = LayoutSampler(SPEC, scenario, count, layout_seed=seed, episode_seed=seed)
        agent, masks = s.sample(300)
        n_obs = masks.sum(axis=1)
        if count == "random":
            lo, hi = SPEC.random_obstacles
            assert n_obs.min() >= lo and n_obs.max() <= hi
        else:
            assert (n_obs == count).all()
        assert not masks[:, :SPEC.cols].any()          # never on the goal line
        assert (agent >= SPEC.cols).all()              # starts in rows 1..7
        assert not masks[np.arange(300), agent].any()  # never on an obstacle
        for a, m in zip(agent[:60], masks[:60]):       # the planner proves a path
            plan(SPEC, SPEC.cell(a), [SPEC.cell(i) for i in np.flatnonzero(m)])


def test_random_count_is_uniform_over_its_range():
    _, masks = LayoutSampler(SPEC, "dynamic-dynamic", "random", episode_seed=0).sample(16000)
    counts = np.bincount(masks.sum(axis=1), minlength=9)[1:9]
    assert counts.min() > 1700 and counts.max() < 2300  # 2000 each expected


def test_reachability_agrees_with_the_planner_on_crowded_layouts():
    small = GridSpec.from_config(rows=4, cols=4, random_obstacles=(1, 6))
    s = LayoutSampler(small, "dynamic-dynamic", 6, episode_seed=0)
    rng = np.random.default_rng(0)
    disagreements, cut_off = 0, 0
    for _ in range(300):
        mask = np.zeros(small.n_cells, bool)
        mask[small.cols + rng.choice(small.free_cells, 6, replace=False)] = True
        reach = s.reachable(mask[None])[0]
        obstacles = [small.cell(i) for i in np.flatnonzero(mask)]
        for start in np.flatnonzero(~mask[small.cols:]) + small.cols:
            try:
                plan(small, small.cell(start), obstacles)
                solvable = True
            except ValueError:
                solvable = False
                cut_off += 1
            disagreements += solvable != reach[start]
    assert disagreements == 0 and cut_off > 0
