"""Offline fine-tuning from recordings: which moves are learned from, and the whole path
through a real rosbag2 recording (ros2 bag record) to a new policy file."""

import json
import subprocess

import numpy as np
import pytest
import torch
from rclpy.duration import Duration
from std_msgs.msg import String

from gridnav_agent.offline import Recording, RecordingError, mcap_files, select
from gridnav_agent.policy import load_policy
from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core import interfaces as ifc, transitions
from gridnav_core.gridworld import GridSpec
from launch_harness import NodeProcess, executable

SPEC = GridSpec.from_config()


def move(episode: int, cell=(3, 4), action=0, terminal=False, outcome="move", reward=-1.0):
    nxt = (cell[0] - 1, cell[1]) if not terminal else (0, cell[1])
    return transitions.Transition(SPEC.encode(cell, [(5, 5)]), action, reward, SPEC.encode(nxt, [(5, 5)]), terminal,
                                  outcome, episode, SPEC.rows, SPEC.cols, SPEC.bits_per_cell)


def recording(plan):
    """plan: [(episode number, learning, moves)] in recorded order."""
    rec = Recording()
    for number, learning, moves in plan:
        rec.transitions += [move(number) for _ in range(moves)]
        rec.episodes.append({"episode": number, "learning": learning, "updates": 8 * number})
    return rec


def test_the_first_training_episodes_are_taken_and_tests_only_when_asked():
    rec = recording([(0, False, 2), (1, True, 3), (2, True, 1), (3, False, 4), (4, True, 2)])
    two = select(rec, episodes=2)
    assert (two.episodes, two.tests, len(two.transitions), two.online_updates) == (2, 0, 4, 16)
    assert {t.episode for t in two.transitions} == {1, 2}
    everything = select(rec, include_tests=True)
    assert (everything.episodes, everything.tests, len(everything.transitions)) == (3, 2, 12)


def test_an_agent_restart_does_not_mix_up_episodes_of_the_same_number():
    # Two recordings of two agents: both count from 0; only the second's episode 0 learned.
    rec = recording([(0, False, 2), (1, False, 1), (0, True, 3)])
    picked = select(rec)
    assert picked.episodes == 1 and len(picked.transitions) == 3


def test_an_episode_without_its_record_is_left_out_and_shortfalls_are_named():
    rec = recording([(0, True, 2)])
    rec.transitions += [move(1), move(1)]   # the recording stopped in episode 1
    assert len(select(rec).transitions) == 2
    with pytest.raises(RecordingError, match="hold 1 training episodes, fewer than the 5 asked for"):
        select(rec, episodes=5)
    with pytest.raises(RecordingError, match="no transitions of training episodes"):
        select(recording([(0, False, 3)]))


def test_what_is_not_a_bag_is_named(tmp_path):
    with pytest.raises(RecordingError, match="no such bag folder"):
        mcap_files(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="holds no .mcap file"):
        mcap_files(tmp_path / "empty")
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(RecordingError, match="neither a bag folder nor an .mcap file"):
        mcap_files(tmp_path / "x.txt")


@pytest.fixture(scope="module")
def sim_policy(tmp_path_factory):
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("sim")
    t = Trainer(RunSettings(episodes=60, preset="fast", eval_every=0, test_episodes=20, run_dir=str(run),
                            tensorboard=False))
    while not t.done:
        t.train_for(5)
    return t.finish()


@pytest.mark.ros
def test_a_recorded_session_fine_tunes_a_policy(sim_policy, domain_id, probe, tmp_path):
    bag = tmp_path / "session"
    recorder = NodeProcess("ros2", "bag", "record", "-o", str(bag), "/" + ifc.TRANSITION.name,
                           "/" + ifc.AGENT_EPISODE.name, domain_id=domain_id, env={"ROS2_LITE_NO_DEFER": "1"})
    moves = probe.publisher(ifc.TRANSITION)
    episodes = probe.publisher(ifc.AGENT_EPISODE, String)
    recorder.wait_for_output(r"recording /agent/transition", timeout=30)
    recorder.wait_for_output(r"recording /agent/episode", timeout=30)
    # Two training episodes, each ending in the goal from (1, 4) straight north; a test episode between.
    win = move(0, cell=(1, 4), action=0, terminal=True, outcome="success", reward=25.0)
    plan = [(0, True), (1, False), (2, True)]
    for number, learning in plan:
        moves.publish(transitions.to_message(move(number)))
        moves.publish(transitions.to_message(transitions.Transition(**{**win.__dict__, "episode": number})))
        episodes.publish(String(data=json.dumps({"episode": number, "learning": learning, "outcome": "success"})))
    assert moves.wait_for_all_acked(Duration(seconds=30)) and episodes.wait_for_all_acked(Duration(seconds=30))
    recorder.stop()

    out = tmp_path / "offline"
    done = subprocess.run([executable("learn_offline"), str(bag), "--policy", str(sim_policy), "--out", str(out),
                           "--updates", "300", "--lr", "0.001"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "2 training episodes, 4 transitions; 300 gradient steps" in done.stdout
    # The one goal move it learned is worth its reward, less the straight move the preset charges.
    state = win.state[None]
    before = load_policy(sim_policy).q_values(state)[0, 0]
    after = load_policy(out / "policy.pt").q_values(state)[0, 0]
    target = 25.0 - 1.0
    assert abs(after - target) < abs(before - target) and abs(after - target) < 2.0, (before, after)

    missing = subprocess.run([executable("learn_offline"), str(bag), "--policy", str(sim_policy), "--out",
                              str(out)], capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2 and missing.stderr.strip().splitlines() == [
        "learn_offline: error: the episode records carry no update counts (an older agent): give --updates"]
