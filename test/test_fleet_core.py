"""The fleet's pure parts: the weights message (version, run, network spec), the learner's
per-robot bookkeeping, the shared learner, and the follower's weight swaps."""

import json

import numpy as np
import pytest
import torch

from gridnav_agent import weights as wmsg
from gridnav_agent.fleet import FleetLearner, Follower, RobotBook
from gridnav_agent.learner import DQNLearner, LearnerSettings
from gridnav_agent.networks import build_featurizer, build_network, describe
from gridnav_agent.online import OnlineLearner, OnlineSettings
from gridnav_agent.policy import Policy
from gridnav_agent.presets import load_preset
from gridnav_core import transitions
from gridnav_core.gridworld import GridSpec

SPEC = GridSpec.from_config()
FAST = load_preset("fast")


def metadata(preset=FAST, spec=SPEC):
    return {"network": preset.network.to_dict(), "network_shape": describe(preset.network, spec),
            "grid": {"rows": spec.rows, "cols": spec.cols, "bits": list(spec.bits),
                     "n_features": spec.n_features, "n_actions": spec.n_actions}}


def net(preset=FAST, spec=SPEC, seed=0):
    torch.manual_seed(seed)
    return build_network(preset.network, spec)


def record(episode, agent=(3, 4), nxt=(2, 4), action=0, outcome="move", terminal=False, reward=-1.0):
    return transitions.Transition(SPEC.encode(agent, [(5, 5)], dtype=np.uint8), action, reward,
                                  SPEC.encode(nxt, [(5, 5)], dtype=np.uint8), terminal, outcome, episode,
                                  SPEC.rows, SPEC.cols, SPEC.bits_per_cell)


# ------------------------------------------------------------------ the weights message
def test_weights_round_trip_with_run_version_and_spec():
    a = net()
    data = wmsg.encode(a.state_dict(), metadata(), run=0xABC, version=7, learner={"updates": 12})
    head = wmsg.peek(data)
    assert (head.run, head.version) == (0xABC, 7)
    assert head.info["network"] == FAST.network.to_dict() and head.info["learner"] == {"updates": 12}
    w = wmsg.decode(data)
    assert w.version == 7 and w.run == 0xABC
    for k, v in a.state_dict().items():
        assert torch.equal(w.net.state_dict()[k], v)


def test_a_newer_version_of_the_run_or_another_run_is_taken_an_older_one_not():
    head = wmsg.peek(wmsg.encode(net().state_dict(), metadata(), run=5, version=3))
    assert head.newer_than(None, 0)            # an agent with no learner weights yet
    assert head.newer_than(5, 2) and not head.newer_than(5, 3) and not head.newer_than(5, 9)
    assert head.newer_than(6, 9)               # another learner run (started anew)


def test_weights_that_do_not_fit_are_refused_before_they_are_read():
    paper = load_preset("paper")
    head = wmsg.peek(wmsg.encode(net(paper).state_dict(), metadata(paper), run=1, version=1))
    with pytest.raises(wmsg.WeightsError, match="this agent's is"):
        wmsg.check_fits(head, SPEC, FAST.network.to_dict())
    wmsg.check_fits(head, SPEC, None)          # no network yet: any that serves this arena
    small = SPEC.resized(6, 6)
    with pytest.raises(wmsg.WeightsError, match="8x10 arena and cannot serve this 6x6"):
        wmsg.check_fits(head, small, None)


def test_broken_weights_messages_are_refused():
    data = wmsg.encode(net().state_dict(), metadata(), run=1, version=2)
    with pytest.raises(wmsg.WeightsError, match="GNW1"):
        wmsg.peek(b"GNT1" + data[4:])
    with pytest.raises(wmsg.WeightsError, match="not readable"):
        wmsg.decode(data[:-100])
    bad = net().state_dict()
    bad[next(iter(bad))].fill_(float("nan"))
    with pytest.raises(wmsg.WeightsError, match="NaN"):
        wmsg.decode(wmsg.encode(bad, metadata(), run=1, version=2))
    with pytest.raises(wmsg.WeightsError, match="version at least 1"):
        wmsg.encode(net().state_dict(), metadata(), run=1, version=0)


# ------------------------------------------------------------------ per-robot bookkeeping
def test_a_training_episodes_transitions_are_learned_when_it_is_reported_a_tests_never():
    book = RobotBook("robot1")
    assert book.transition(record(1), True) == [] and book.transition(record(1), True) == []
    assert len(book.episode({"episode": 1, "outcome": "success", "learning": True}, True)) == 2
    book.transition(record(2), True)
    assert book.episode({"episode": 2, "outcome": "collision", "learning": False}, True) == []
    s = book.stats
    assert (s.transitions, s.learned, s.dropped, s.training_episodes, s.test_episodes, s.successes) == (3, 2, 1, 1, 1, 1)


def test_a_record_the_report_overtook_follows_the_report():
    book = RobotBook("robot1")
    book.transition(record(4), True)
    assert len(book.episode({"episode": 4, "outcome": "success", "learning": True}, True)) == 1
    assert len(book.transition(record(4, outcome="success", terminal=True), True)) == 1
    book.episode({"episode": 5, "outcome": "timeout", "learning": False}, True)
    assert book.transition(record(5), True) == [] and book.stats.dropped == 1


def test_a_robot_gone_mid_episode_leaves_a_half_episode_that_is_learned_if_it_was_training():
    book = RobotBook("robot2")
    book.transition(record(1), True)
    book.episode({"episode": 1, "outcome": "success", "learning": True}, True)
    book.transition(record(2), True)
    book.transition(record(2), True)
    assert len(book.lost(True)) == 2 and book.stats.half_episodes == 1    # it was training: kept
    # It comes back and counts its episodes anew: episode 1 is not the old episode 1.
    book.transition(record(1), True)
    assert book.pending == 1
    testing = RobotBook("robot3")
    testing.episode({"episode": 1, "outcome": "success", "learning": False}, True)
    testing.transition(record(2), True)
    assert testing.lost(True) == []                                          # it was testing: dropped


def test_nothing_is_learned_while_the_learner_is_frozen():
    book = RobotBook("robot1")
    book.transition(record(1), False)
    assert book.episode({"episode": 1, "outcome": "success", "learning": True}, False) == []
    book.transition(record(2), False)
    assert book.lost(False) == []
    s = book.stats
    assert (s.training_episodes, s.ignored_episodes, s.learned, s.dropped) == (0, 1, 0, 2)


def test_an_episode_whose_end_never_showed_is_not_counted_but_its_moves_are_learned():
    book = RobotBook("robot1")
    book.transition(record(1), True)
    assert len(book.episode({"episode": 1, "outcome": "unseen", "learning": True}, True)) == 1
    assert (book.stats.training_episodes, book.stats.test_episodes, book.stats.outcomes) == (0, 0, {"unseen": 1})
    assert (book.stats.unseen_episodes, book.stats.last_report) == (1, 1)


def test_an_episode_whose_report_never_came_is_settled_when_the_next_begins():
    book = RobotBook("robot1")
    book.transition(record(3), True)            # no report yet: the learner's own phase decides
    assert len(book.transition(record(4), True)) == 1 and book.stats.half_episodes == 1


# ------------------------------------------------------------------ the shared learner
def fleet(robots=("robot1", "robot2"), learning_starts=2, updates=2):
    learner = DQNLearner(net(), LearnerSettings.from_preset(FAST, 1e-4))
    online = OnlineLearner(SPEC, learner, OnlineSettings(0, 0, 0, 4, 100, learning_starts, updates, 0, 0),
                           build_featurizer(FAST.network, SPEC))
    return FleetLearner(SPEC, online, list(robots), FAST.charge_goal_move, run=42)


def test_the_fleet_learns_every_robots_training_moves_in_one_buffer_and_versions_its_weights():
    f = fleet()
    assert f.weights_due() and f.next_weights(metadata()) and f.version == 1 and not f.weights_due()
    for robot in ("robot1", "robot2"):
        f.receive(robot, record(1))
        f.receive(robot, record(1, agent=(1, 4), nxt=(0, 4), outcome="success", terminal=True, reward=25.0))
        assert f.episode(robot, {"episode": 1, "outcome": "success", "learning": True}) == 2
    assert f.online.transitions == 4 and len(f.online.buffer) == 4 and f.training_episodes == 2
    assert f.update_some(3) == 3 and f.weights_due()
    data = f.next_weights(metadata())
    assert wmsg.peek(data).version == 2 and wmsg.peek(data).info["learner"]["training_episodes"] == 2
    f.learning = False                           # a test block: nothing moves
    assert f.update_some(10) == 0
    assert f.settle() == f.online.s.updates_per_move * 3 - 3 and f.online.owed_updates == 0
    status = json.loads(json.dumps(f.status()))
    assert status["robots"]["robot2"]["learned"] == 2 and status["version"] == 2 and not status["learning"]


def test_the_goal_move_is_charged_as_the_agents_train_mode_charges_it():
    f = fleet(learning_starts=100)
    goal = record(1, agent=(1, 4), nxt=(0, 3), action=7, outcome="success", terminal=True, reward=25.0)
    f.receive("robot1", goal)
    f.episode("robot1", {"episode": 1, "outcome": "success", "learning": True})
    assert f.online.buffer.rewards[0].item() == pytest.approx(25.0 - SPEC.move_cost(7))


def test_a_record_of_another_arena_is_refused():
    f = fleet()
    small = SPEC.resized(6, 6)
    t = transitions.Transition(small.encode((3, 3), [], dtype=np.uint8), 0, -1.0, small.encode((2, 3), [], dtype=np.uint8),
                               False, "move", 1, 6, 6, 3)
    with pytest.raises(transitions.TransitionError, match="6x6x3 arena"):
        f.receive("robot1", t)
    assert f.refused == 1


# ------------------------------------------------------------------ the follower
def test_the_follower_swaps_in_newer_weights_and_keeps_its_own_when_refused():
    start = Policy(net(seed=1), metadata(), spec=SPEC)
    f = Follower(SPEC, 0.0, 0.0, 0, seed=0, policy=start)
    obs = SPEC.encode((4, 4), [(3, 4)])
    newer = net(seed=2)
    assert f.offer(wmsg.encode(newer.state_dict(), metadata(), run=9, version=3))
    assert np.allclose(f.act_with_values(obs)[1], Policy(newer, metadata(), spec=SPEC).q_values(obs[None])[0])
    assert not f.offer(wmsg.encode(net(seed=3).state_dict(), metadata(), run=9, version=2))   # older
    paper = load_preset("paper")
    with pytest.raises(wmsg.WeightsError):
        f.offer(wmsg.encode(net(paper).state_dict(), metadata(paper), run=9, version=4))
    assert (f.run, f.version, f.swaps) == (9, 3, 1)


def test_the_follower_explores_while_learning_and_not_while_testing():
    f = Follower(SPEC, 1.0, 0.0, 10, seed=0)
    assert not f.ready
    f.offer(wmsg.encode(net().state_dict(), metadata(), run=1, version=1))
    assert f.ready and f.epsilon == 1.0
    for _ in range(5):
        f.episode_ended()
    assert f.epsilon == pytest.approx(0.5)
    f.explore = False
    assert f.epsilon == 0.0
    f.episode_ended()
    assert f.episodes == 5
