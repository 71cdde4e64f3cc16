"""The agent node's pure logic: stepping gate, episodes read off states, online learning."""

import numpy as np
import pytest

from gridnav_agent.learner import DQNLearner, LearnerSettings
from gridnav_agent.networks import build_network
from gridnav_agent.online import EpisodeTracker, OnlineLearner, OnlineSettings, StepGate
from gridnav_agent.presets import load_preset
from gridnav_core.gridworld import GridSpec

SPEC = GridSpec.from_config()
N, NE, E = 0, 1, 2


def state(agent, obstacles=()):
    return SPEC.encode(agent, obstacles)


def test_gate_waits_for_the_move_and_a_fresh_state():
    gate = StepGate(state_timeout=0.5, move_timeout=5.0)
    assert not gate.may_act(state_time=1.0, now=1.0)        # no /move_done heard yet
    gate.on_move_done(0, now=0.5)
    assert gate.may_act(1.0, 1.0)
    gate.sent(now=1.0)
    assert not gate.may_act(1.1, 1.1)                       # the move is under way
    gate.on_move_done(0, now=1.2)                           # an old count again: still moving
    assert not gate.may_act(1.3, 1.3)
    gate.on_move_done(1, now=2.0)
    assert not gate.may_act(1.9, 2.0)                       # a state from before the move ended
    assert gate.may_act(2.05, 2.1)
    assert not gate.may_act(2.05, 2.6)                      # older than state_timeout


def test_gate_waits_for_a_picture_of_the_robot_at_rest():
    gate = StepGate(state_timeout=0.5, move_timeout=5.0, state_delay=0.1)
    gate.on_move_done(0, now=0.0)
    gate.sent(now=1.0)
    gate.on_move_done(1, now=2.0)
    assert not gate.may_act(state_time=2.05, now=2.06)   # could be a frame of the robot still moving
    assert gate.may_act(state_time=2.12, now=2.13)


def test_gate_gives_up_on_a_move_never_reported():
    gate = StepGate(state_timeout=0.5, move_timeout=2.0)
    gate.on_move_done(3, now=0.0)
    gate.sent(now=1.0)
    assert not gate.check_timeout(2.5)
    assert gate.check_timeout(3.5) and gate.timed_out_moves == 1
    assert gate.may_act(3.6, 3.6)


def test_tracker_rewards_moves_like_the_simulator_and_ends_episodes():
    t = EpisodeTracker(SPEC)
    _, _, act = t.observe(state((3, 4), [(2, 5)]))
    assert act
    t.acted(state((3, 4), [(2, 5)]), N)
    [tr], summary, act = t.observe(state((2, 4), [(2, 5)]))
    assert (tr.reward, tr.terminal, tr.outcome, summary, act) == (-1.0, False, "move", None, True)
    t.acted(state((2, 4), [(2, 5)]), E)
    [tr], summary, act = t.observe(state((2, 5), [(2, 5)]))   # the agent bit on the obstacle: collision
    assert (tr.reward, tr.terminal, tr.outcome) == (-25.0, True, "collision")
    assert (summary.outcome, summary.steps, act) == ("collision", 2, False)
    # the same picture again is still the old episode; a new layout starts the next one
    assert t.observe(state((2, 5), [(2, 5)]))[2] is False
    _, _, act = t.observe(state((1, 0)))
    assert act and t.in_episode
    t.acted(state((1, 0)), NE)
    [tr], summary, _ = t.observe(state((0, 1)))
    assert (tr.reward, summary.outcome) == (25.0, "success")


def test_tracker_handles_a_real_move_that_ends_elsewhere_and_bumps():
    t = EpisodeTracker(SPEC)
    t.observe(state((4, 0)))
    t.acted(state((4, 0)), 6)                       # west into the wall
    [tr], _, _ = t.observe(state((4, 0)))
    assert (tr.reward, tr.outcome) == (-5.0, "bump")
    t.acted(state((4, 0)), N)
    [tr], _, _ = t.observe(state((3, 1)))             # slipped one cell east on the way north
    assert tr.reward == -1.0 and tr.outcome == "move"


def test_tracker_times_out_at_the_step_limit():
    t = EpisodeTracker(SPEC)
    s = state((7, 0))
    t.observe(s)
    for i in range(SPEC.max_steps):
        t.acted(s, 4)                               # south into the wall, forever
        [tr], summary, act = t.observe(s)
    assert tr.outcome == "timeout" and not tr.terminal and summary.outcome == "timeout"
    assert t.observe(s)[2] is False                 # waits for the arena to be set up again


def test_charge_goal_move_matches_the_trainer():
    t = EpisodeTracker(SPEC, charge_goal_move=True)
    t.observe(state((1, 3)))
    t.acted(state((1, 3)), NE)
    [tr], _, _ = t.observe(state((0, 4)))
    assert tr.reward == pytest.approx(25.0 - 1.41)


def test_online_learner_explores_learns_and_can_be_switched_to_greedy():
    p = load_preset("paper")
    learner = DQNLearner(build_network(p.network, SPEC), LearnerSettings.from_preset(p))
    ol = OnlineLearner(SPEC, learner, OnlineSettings(1.0, 0.0, 10, 8, 100, 4, 3, 5, seed=0))
    t = EpisodeTracker(SPEC)
    s0, s1 = state((2, 2)), state((1, 2))
    t.observe(s0)
    actions = {ol.act(s0) for _ in range(200)}
    assert len(actions) == 8                        # ε = 1: uniform
    for _ in range(4):
        t.acted(s0, N)
        [tr], _, _ = t.observe(s1)
        ol.store(tr)
        t.observe(s0)
    assert ol.owed_updates == 3 and ol.update_some(10) == 3 and ol.owed_updates == 0
    assert learner.updates == 3
    ol.explore = False
    assert ol.epsilon == 0.0 and len({ol.act(s0) for _ in range(50)}) == 1
    assert not ol.episode_ended()                   # test episodes do not count as training


def test_a_reset_the_agent_did_not_see_coming_is_not_learned_from():
    t = EpisodeTracker(SPEC)
    t.observe(state((1, 4), [(3, 3)]))
    t.acted(state((1, 4), [(3, 3)]), N)
    found, summary, act = t.observe(state((6, 2), [(2, 2), (5, 5)]))   # a new layout, not the goal frame
    assert found == [] and summary.outcome == "unseen" and act and t.in_episode and t.steps == 0
    t.acted(state((6, 2), [(2, 2), (5, 5)]), N)
    [tr], _, _ = t.observe(state((5, 2), [(2, 2), (5, 5)]))
    assert tr.reward == -1.0


def test_a_robot_flickering_on_the_end_line_does_not_start_an_episode():
    t = EpisodeTracker(SPEC, settle_states=3)
    t.observe(state((1, 4), [(5, 5)]))
    t.acted(state((1, 4), [(5, 5)]), N)
    _, summary, _ = t.observe(state((0, 4), [(5, 5)]))
    assert summary.outcome == "success"
    # a noisy picture of the robot resting on the line: row 1, row 0, row 1, ... never three in a row
    for cell in [(1, 4), (0, 4), (1, 4), (1, 4), (0, 4), (1, 4)]:
        assert t.observe(state(cell, [(5, 5)]))[2] is False
    assert t.observe(state((1, 4), [(5, 5)]))[2] is False     # twice in a row
    assert t.observe(state((1, 4), [(5, 5)]))[2] is True      # three: the robot was put back there
    t2 = EpisodeTracker(SPEC, settle_states=3)
    t2.observe(state((1, 4), [(5, 5)]))
    t2.acted(state((1, 4), [(5, 5)]), N)
    t2.observe(state((0, 4), [(5, 5)]))
    assert t2.observe(state((6, 2), [(5, 5)]))[2] is True     # far away: a reset at once
