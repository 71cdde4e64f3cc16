"""The on-board world: the 4-bit state, turn-look-drive, drives by the grid world's own rules, the
committed-heading model the learner uses, and the step limit counting turns."""

import dataclasses

import numpy as np
import pytest

from gridnav_core.gridworld import GridSpec
from gridnav_core.onboard import OnboardLayout
from gridnav_sim.onboard import OnboardWorld, play, start_heading
from gridnav_sim.visibility import VisibilityTable

SPEC = GridSpec.from_config()
LAYOUT = OnboardLayout(SPEC)
N, NE, E = 0, 1, 2


def posed(spec, start, obstacles, **kw):
    world = OnboardWorld(spec, 1, autoreset=False, track_optimal=True, **kw)
    mask = np.zeros((1, spec.n_cells), bool)
    mask[0, [spec.index(o) for o in obstacles]] = True
    world.pose(np.array([spec.index(start)]), mask)
    return world


def test_the_state_layout_is_the_overhead_one_plus_unseen():
    assert LAYOUT.bits == ("agent", "goal", "obstacle", "unseen") and LAYOUT.n_features == 320
    state = LAYOUT.encode((5, 5), [(4, 5)], [(4, 5), (3, 5)])
    agent, obstacles, seen = LAYOUT.decode(state)
    assert agent == (5, 5) and obstacles == ((4, 5),)
    assert {SPEC.cell(k) for k in np.flatnonzero(seen)} == {(5, 5), (4, 5), (3, 5)}
    bits = state.reshape(SPEC.n_cells, 4)
    assert bits[:SPEC.cols, 1].all() and bits[SPEC.cols:, 1].sum() == 0          # the end line, seen or not
    # with every cell seen, the first three bits are the overhead encoding exactly
    every = [SPEC.cell(k) for k in range(SPEC.n_cells)]
    full = LAYOUT.encode((5, 5), [(4, 5), (2, 2)], every)
    assert np.array_equal(LAYOUT.overhead(full[None])[0], SPEC.encode((5, 5), [(4, 5), (2, 2)]))
    with pytest.raises(ValueError, match="320 features"):
        LAYOUT.decode(np.zeros(240))


def test_a_robot_starts_facing_north_and_knows_only_what_it_saw():
    assert start_heading(SPEC) == N
    world = posed(SPEC, (6, 5), [(4, 5), (1, 1)])
    assert world.heading[0] == N
    agent, known, seen = LAYOUT.decode(world.obs[0])
    assert agent == (6, 5) and known == ((4, 5),)            # (1, 1) is an obstacle it has not seen
    assert {SPEC.cell(k) for k in np.flatnonzero(seen)} == {(6, 5), (5, 5), (4, 4), (4, 5), (4, 6)}  # (3, 5): behind
    full = posed(SPEC, (6, 5), [(4, 5), (1, 1)], full_knowledge=True)
    assert LAYOUT.decode(full.obs[0])[1] == ((1, 1), (4, 5)) and LAYOUT.decode(full.obs[0])[2].all()


def test_a_new_heading_turns_and_looks_the_same_one_drives():
    world = posed(SPEC, (6, 5), [(5, 6)])
    res = world.step(np.array([NE]))                          # a turn: nothing moves, nothing is charged
    assert not res.drove[0] and world.cell[0] == SPEC.index((6, 5)) and world.heading[0] == NE
    assert res.reward[0] == 0 and world.ep_cost[0] == 0 and world.steps[0] == 1 and world.turns[0] == 1
    assert (5, 6) in LAYOUT.decode(world.obs[0])[1]           # ... and it saw the obstacle there
    res = world.step(np.array([N]))                           # another turn
    assert not res.drove[0] and world.turns[0] == 2
    res = world.step(np.array([N]))                           # the same heading: a drive
    assert res.drove[0] and world.cell[0] == SPEC.index((5, 5)) and res.reward[0] == -1.0
    assert world.ep_cost[0] == 1.0 and world.steps[0] == 3 and world.turns[0] == 2


@pytest.mark.parametrize("rule", ["pass", "collide"])
def test_drives_follow_the_grid_world_s_own_rules(rule):
    spec = dataclasses.replace(SPEC, random_obstacles=(1, 24), diagonal_past_obstacle=rule)
    world = OnboardWorld(spec, 400, episode_seed=4, autoreset=False, full_knowledge=True)
    world.reset()
    rng = np.random.default_rng(0)
    for _ in range(6):
        actions = rng.integers(0, 8, world.n_envs)
        world.heading[:] = actions                           # face the heading: every step drives
        before = world.cell.copy()
        was_active = world.active.copy()
        res = world.step(actions)
        for i in np.flatnonzero(was_active):
            obstacles = frozenset(spec.cell(k) for k in np.flatnonzero(world.obstacle_mask[i]))
            out = spec.transition(spec.cell(before[i]), obstacles, int(actions[i]))
            assert spec.cell(world.cell[i]) == out.agent and res.reward[i] == pytest.approx(out.reward)
            assert (res.collision[i], res.success[i]) == (out.collision, out.success)


def test_committing_to_a_heading_is_what_turning_and_driving_there_brings():
    spec = dataclasses.replace(SPEC, random_obstacles=(1, 24))
    world = OnboardWorld(spec, 300, episode_seed=9, autoreset=False)
    world.reset()
    rng = np.random.default_rng(3)
    for _ in range(3):    # from a few states along the way, not only the start
        world.step(rng.integers(0, 8, world.n_envs))
    playing = np.flatnonzero(world.active)
    actions = rng.integers(0, 8, world.n_envs)
    next_obs, reward, terminated = world.committed(actions)
    # every heading of every robot at once gives the same answers
    all_obs, all_reward, _ = world.committed(np.tile(np.arange(8), world.n_envs), np.repeat(np.arange(world.n_envs), 8))
    pick = np.arange(world.n_envs) * 8 + actions
    assert np.array_equal(all_obs[pick], next_obs) and np.array_equal(all_reward[pick], reward)
    facing = world.heading == actions
    first = world.step(actions)                               # a drive where it faced the heading, else a turn
    after_first, ended_first = world.obs.copy(), first.terminated.copy()
    second = world.step(actions)                              # ... and the drive after that turn
    assert not first.drove[playing][~facing[playing]].any() and second.drove[playing][~facing[playing]].all()
    for i in playing:
        state, got, ended = ((after_first[i], first.reward[i], ended_first[i]) if facing[i]
                             else (world.obs[i], second.reward[i], second.terminated[i]))
        assert np.array_equal(state, next_obs[i]), i
        assert got == reward[i] and ended == terminated[i]
    assert terminated[playing].any() and (~terminated[playing]).any()


def test_the_step_limit_counts_turns():
    world = OnboardWorld(SPEC, 5, episode_seed=1, autoreset=False, track_optimal=True)
    spinning = lambda states, headings: np.where(headings == N, E, N)   # noqa: E731  never drives
    episodes = play(spinning, world)
    assert not episodes.success.any() and not episodes.collision.any()
    assert (episodes.moves == SPEC.max_steps).all() and (episodes.turns == SPEC.max_steps).all()
    assert (episodes.cost == 0).all()


def test_play_records_each_episode():
    world = OnboardWorld(SPEC, 50, episode_seed=2, autoreset=False, track_optimal=True)
    north = lambda states, headings: np.zeros(len(states), dtype=np.int64)   # noqa: E731  straight on
    episodes = play(north, world)
    assert episodes.success.sum() + episodes.collision.sum() == 50       # north always ends, one way or the other
    i = int(np.flatnonzero(episodes.success)[0])
    path = episodes.path_cells(i)
    start = SPEC.cell(episodes.start[i])
    assert path == [(r, start[1]) for r in range(start[0], -1, -1)]
    assert episodes.cost[i] == start[0] == episodes.optimal_cost[i] or episodes.cost[i] >= episodes.optimal_cost[i]
    assert episodes.turns[i] == 0 and episodes.outcomes()[i] == "success"
    with pytest.raises(ValueError, match="autoreset=False"):
        play(north, OnboardWorld(SPEC, 2, autoreset=True))


def test_a_reset_world_keeps_playing_with_fresh_knowledge():
    world = OnboardWorld(SPEC, 64, episode_seed=5, autoreset=True)
    world.reset()
    finished = 0
    for _ in range(60):
        res = world.step(np.zeros(64, dtype=np.int64))
        finished += len(res.done_index)
        restarted = res.done_index
        if len(restarted):
            assert (world.heading[restarted] == N).all() and (world.steps[restarted] == 0).all()
            table = VisibilityTable(SPEC, world.camera)
            fresh = table.reveal(world.cell[restarted], world.heading[restarted], world.obstacle_mask[restarted])[:, :-1]
            fresh[np.arange(len(restarted)), world.cell[restarted]] = True
            assert np.array_equal(world.seen[restarted], fresh)
    assert finished > 64


def test_the_sim_scores_each_rest_of_the_robot_by_the_mapper_s_last_estimate_in_it():
    from types import SimpleNamespace

    from gridnav_sim.onboard_view import RestingPoseError

    def at(x, y, heading=0.0):
        return SimpleNamespace(x=x, y=y, heading=heading)

    book = RestingPoseError()
    book.episode_started((2.5, 7.5, 0.0))
    book.tick((1.5, 3.5, 0.0), True, at(2.5, 7.5))   # the episode before's: not this one's yet
    assert book.episode_errors()["pose_error_max_cells"] is None
    book.tick((2.5, 7.5, 0.0), True, at(2.5, 7.5))   # the mapper took the initial pose
    book.tick(None, False, at(2.5, 7.0))              # moving: the rest at the start is scored, 0
    book.tick((2.5, 7.2, 0.0), False, at(2.5, 6.8))   # estimates while moving are not scored
    # At rest after the move: first an estimate from before the mapper heard of the move, then its own.
    book.tick((2.5, 7.5, 0.0), True, at(2.5, 6.5))
    book.tick((2.5, 6.5, 0.1), True, at(2.5, 6.5))
    book.tick(None, False, at(2.5, 6.0))
    errors = book.episode_errors()
    assert errors["pose_error_max_cells"] == 0.0 and errors["heading_error_max_deg"] == pytest.approx(5.73, abs=0.01)
    assert len(book.errors) == 2
    book.tick((3.5, 5.5, 0.0), True, at(2.5, 5.5))    # a rest the mapper got wrong by a cell
    book.tick(None, False, at(2.5, 5.0))
    assert book.episode_errors()["pose_error_cells"] == 1.0 and book.max_error_cells == 1.0
    book.episode_started((0.5, 7.5, 0.0))             # a new episode: its own errors, the run's maximum kept
    assert book.episode_errors()["pose_error_max_cells"] is None and book.max_error_cells == 1.0
