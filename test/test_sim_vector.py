"""The batched simulator behaves exactly like N single ones."""

import numpy as np
import pytest

from gridnav_core.gridworld import GridSpec
from gridnav_sim.vector import VectorGridWorld
from gridnav_sim.world import GridWorld

SPEC = GridSpec.from_config()


def layout_of(venv, i):
    return SPEC.cell(venv.cell[i]), [SPEC.cell(j) for j in np.flatnonzero(venv.obstacle_mask[i])]


@pytest.mark.parametrize("scenario,count", [("dynamic-dynamic", "random"), ("fixed-dynamic", 8),
                                            ("fixed-fixed", 4)])
def test_vector_equals_single_on_random_actions(scenario, count):
    n = 64
    venv = VectorGridWorld(SPEC, n, scenario, count, layout_seed=1, episode_seed=2)
    obs = venv.reset().copy()
    singles = [GridWorld(SPEC) for _ in range(n)]
    for i, w in enumerate(singles):
        np.testing.assert_array_equal(w.reset(*layout_of(venv, i)), obs[i])
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(400):
        actions = rng.integers(0, 8, size=n)
        res = venv.step(actions)
        done_rows = {int(i): k for k, i in enumerate(res.done_index)}
        for i, w in enumerate(singles):
            ref = w.step(int(actions[i]))
            assert res.reward[i] == pytest.approx(ref.reward)
            assert res.terminated[i] == ref.terminated and res.truncated[i] == ref.truncated
            assert res.success[i] == ref.success and res.collision[i] == ref.collision
            if i in done_rows:
                k = done_rows[i]
                np.testing.assert_array_equal(res.final_obs[k], ref.obs)
                assert res.episode_length[k] == w.steps
                np.testing.assert_array_equal(w.reset(*layout_of(venv, i)), res.obs[i])
                episodes += 1
            else:
                np.testing.assert_array_equal(res.obs[i], ref.obs)
    assert episodes > 500


def test_episode_statistics_and_optimal_cost():
    venv = VectorGridWorld(SPEC, 2, autoreset=False, track_optimal=True)
    mask = np.zeros((2, SPEC.n_cells), bool)
    mask[1, 4 * 10 + 5] = True
    venv.pose([5 * 10 + 5, 5 * 10 + 5], mask)
    np.testing.assert_allclose(venv.optimal_cost, [5.0, 1.41 + 4.0])
    rewards = []
    for _ in range(5):
        res = venv.step(np.array([0, 0]))
        rewards.append(res.reward.copy())
    # env 0 walks north 5 cells to the goal; env 1 hits the obstacle at once and idles
    assert res.done_index.tolist() == [0]
    assert res.episode_length.tolist() == [5] and res.episode_cost.tolist() == [5.0]
    assert res.episode_return[0] == pytest.approx(-4 + 25)
    assert [r[1] for r in rewards] == [-25.0, 0, 0, 0, 0]
    assert not venv.active.any()


def test_autoreset_draws_new_layouts_and_counts_episodes():
    venv = VectorGridWorld(SPEC, 256, episode_seed=0)
    venv.reset()
    rng = np.random.default_rng(1)
    finished = 0
    for _ in range(100):
        res = venv.step(rng.integers(0, 8, size=256))
        finished += len(res.done_index)
        assert (res.obs[:, 0::3].sum(axis=1) == 1).all()  # exactly one agent bit everywhere
        assert (res.episode_length >= 1).all()
    assert finished > 1000


def test_bad_actions_are_refused():
    venv = VectorGridWorld(SPEC, 4)
    venv.reset()
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros(3, int))
    with pytest.raises(ValueError, match="0..7"):
        venv.step(np.array([0, 1, 2, 8]))
    with pytest.raises(ValueError, match="integers"):
        venv.step(np.zeros(4))


def test_outcomes_of_every_action_are_what_a_step_would_do():
    from gridnav_core.gridworld import GridSpec
    for rule in ("pass", "collide"):
        spec = GridSpec.from_config(diagonal_past_obstacle=rule)
        probe = VectorGridWorld(spec, 64, "dynamic-dynamic", 8, episode_seed=3)
        probe.reset()
        next_obs, reward, terminated = probe.outcomes()
        for action in range(spec.n_actions):
            twin = VectorGridWorld(spec, 64, "dynamic-dynamic", 8, episode_seed=3, autoreset=False)
            twin.reset()
            res = twin.step(np.full(64, action))
            np.testing.assert_array_equal(reward[:, action], res.reward)
            np.testing.assert_array_equal(terminated[:, action], res.terminated)
            after = res.obs.copy()
            after[res.done_index] = res.final_obs
            np.testing.assert_array_equal(next_obs[:, action], after)
