"""The agent's episodes and transitions read off the on-board states (turn, look, drive), as the
on-board grid world plays and scores them: a turn is a step and no transition, a drive is learned
from each state that chose its heading."""

import numpy as np

from gridnav_agent.online import OnboardEpisodeTracker
from gridnav_core.gridworld import GridSpec
from gridnav_core.interfaces import ABORTED
from gridnav_core.onboard import OnboardLayout
from gridnav_sim.onboard import OnboardWorld

SPEC = GridSpec.from_config()
LAYOUT = OnboardLayout(SPEC)
N, NE, E, S, W, NW = 0, 1, 2, 4, 6, 7


def seen_state(agent, obstacles=(), seen=()):
    """The mapper's state: the cells the robot stood on count as seen, so list them in ``seen``."""
    return LAYOUT.encode(agent, obstacles, [agent, *obstacles, *seen])


def step(tracker, before, action, after):
    """Act ``action`` on ``before`` (which must be actable), then observe ``after``."""
    assert tracker.observe(before)[2] is True
    tracker.acted(before, action)
    return tracker.observe(after)


def test_a_drive_the_robot_faces_is_one_transition_scored_like_the_grid_world():
    t = OnboardEpisodeTracker(SPEC, start_heading=N)
    s0, s1 = seen_state((5, 4), seen=[(4, 4)]), seen_state((4, 4), seen=[(3, 4)])
    found, summary, act = step(t, s0, N, s1)
    assert summary is None and act is True and len(found) == 1
    tr = found[0]
    assert (tr.action, tr.reward, tr.outcome, tr.terminal) == (N, -1.0, "move", False)
    assert np.array_equal(tr.obs, s0) and np.array_equal(tr.next_obs, s1) and t.steps == 1


def test_a_turn_is_a_step_without_a_transition_and_the_drive_after_it_is_learned_from_both_choices():
    t = OnboardEpisodeTracker(SPEC, start_heading=N)
    s0 = seen_state((5, 4))
    s1 = seen_state((5, 4), seen=[(5, 5), (5, 6)])          # turned east: the same cell, a new look
    s2 = seen_state((5, 5), seen=[(5, 6), (5, 7)])
    found, summary, act = step(t, s0, E, s1)
    assert found == [] and summary is None and act is True and t.steps == 1 and t.heading == E
    found, _, _ = step(t, s1, E, s2)                         # confirmed: it drives
    assert [tr.outcome for tr in found] == ["move", "move"] and t.steps == 2
    assert np.array_equal(found[0].obs, s0) and np.array_equal(found[1].obs, s1)   # before and after the turn
    assert all(np.array_equal(tr.next_obs, s2) and tr.action == E and tr.reward == -1.0 for tr in found)


def test_a_turn_chosen_again_learns_only_the_heading_driven():
    t = OnboardEpisodeTracker(SPEC, start_heading=N)
    s0, s1, s2 = seen_state((5, 4)), seen_state((5, 4), seen=[(5, 3)]), seen_state((5, 4), seen=[(5, 3), (6, 4)])
    s3 = seen_state((6, 4), seen=[(5, 4), (5, 3), (7, 4)])
    assert step(t, s0, W, s1)[0] == []                       # turned west, saw something, chose again
    assert step(t, s1, S, s2)[0] == []                       # turned south
    found, _, _ = step(t, s2, S, s3)
    assert len(found) == 2 and np.array_equal(found[0].obs, s1) and np.array_equal(found[1].obs, s2)


def test_collision_success_and_bump_end_or_score_as_the_on_board_world_does():
    t = OnboardEpisodeTracker(SPEC, start_heading=N, charge_goal_move=True)
    found, summary, act = step(t, seen_state((5, 4), [(4, 4)]), N, seen_state((4, 4), [(4, 4)], [(5, 4)]))
    assert (found[0].outcome, found[0].reward, found[0].terminal) == ("collision", -25.0, True)
    assert summary.outcome == "collision" and summary.steps == 1 and act is False
    found, summary, _ = step(t, seen_state((1, 2)), N, seen_state((0, 2)))       # the next episode
    assert (found[0].outcome, found[0].reward, found[0].env_reward) == ("success", 24.0, 25.0)   # goal move charged
    assert summary.outcome == "success" and summary.index == 2
    t = OnboardEpisodeTracker(SPEC, start_heading=W)
    found, _, _ = step(t, seen_state((5, 0)), W, seen_state((5, 0)))
    assert (found[0].outcome, found[0].reward) == ("bump", -5.0)


def test_turns_count_towards_the_step_limit():
    t = OnboardEpisodeTracker(SPEC, start_heading=N)
    here = seen_state((5, 4))
    for i in range(SPEC.max_steps):
        found, summary, act = step(t, here, E if i % 2 == 0 else W, here)   # turning to and fro
        assert found == []
    assert summary.outcome == "timeout" and summary.steps == SPEC.max_steps and act is False
    assert t.observe(here)[2] is False                      # the same map: waits for the next episode
    assert t.observe(seen_state((6, 7)))[2] is True


def test_after_an_abandoned_action_only_a_change_of_cell_is_taken_for_a_drive():
    t = OnboardEpisodeTracker(SPEC, start_heading=N)
    s0 = seen_state((5, 4))
    assert t.observe(s0)[2]
    t.acted(s0, E)
    t.abandon_move()                                         # e-stop mid-turn: the heading is not known
    assert t.heading is None
    assert step(t, s0, E, seen_state((5, 4), seen=[(5, 5)]))[0] == []   # no cell change: taken for a turn
    found, _, _ = step(t, seen_state((5, 4), seen=[(5, 5)]), E, seen_state((5, 5), seen=[(5, 4)]))
    assert len(found) == 2 and t.heading == E


def test_a_new_map_mid_episode_is_unseen_and_an_abort_is_reported():
    t = OnboardEpisodeTracker(SPEC, start_heading=N)
    s0 = seen_state((5, 4), seen=[(4, 4), (3, 4)])
    found, summary, act = step(t, s0, N, seen_state((7, 1)))    # the map was reset before the move showed
    assert found == [] and summary.outcome == "unseen" and act is True
    assert t.abort().outcome == ABORTED and t.abort() is None


def test_the_tracker_learns_what_the_on_board_world_would_have_it_learn():
    """Played through OnboardWorld, every drive's transition is what ``committed`` says it brings."""
    world = OnboardWorld(SPEC, 1, obstacles=4, layout_seed=7, episode_seed=7, autoreset=False)
    t = OnboardEpisodeTracker(SPEC, start_heading=int(world.heading[0]))
    rng = np.random.default_rng(0)
    obs = world.reset()[0].copy()
    drives = 0
    for _ in range(40):
        assert t.observe(obs)[2] is True
        action = int(rng.choice([N, NE, E, W, NW]) if rng.random() < 0.4 else world.heading[0])
        expected, reward, terminated = world.committed([action])
        t.acted(obs, action)
        res = world.step(np.array([action]))
        obs = (res.final_obs[0] if len(res.done_index) else res.obs[0]).copy()
        found, summary, _ = t.observe(obs)
        if bool(res.drove[0]):
            drives += 1
            last = found[-1]
            assert np.array_equal(last.next_obs, expected[0]) and last.reward == reward[0]
            assert last.terminal == bool(terminated[0])
        else:
            assert found == []
        if summary is not None:
            break
    assert drives >= 3
