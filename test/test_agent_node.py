"""The agent node as a process: one action per step, episodes, train mode, bad input."""

import json
import re
import subprocess
import time

import numpy as np
import pytest
from std_msgs.msg import MultiArrayDimension, String, UInt8, UInt8MultiArray, UInt32
from std_srvs.srv import SetBool

from gridnav_agent.policy import load_policy
from gridnav_core import interfaces as ifc
from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core.gridworld import GridSpec
from launch_harness import NodeProcess, executable, ros_env

pytestmark = pytest.mark.ros
SPEC = GridSpec.from_config()
#: s an agent may take to come up: it loads torch, which on a loaded 2-core machine took over 10 s.
STARTUP = 60.0


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory):
    run = tmp_path_factory.mktemp("policy")
    t = Trainer(RunSettings(scenario="fixed-dynamic", obstacles=2, episodes=300, preset="paper", eval_every=0,
                            test_episodes=50, run_dir=str(run), tensorboard=False))
    while not t.done:
        t.train_for(5)
    return t.finish()


def grid_msg(agent, obstacles=()):
    msg = UInt8MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="rows", size=8, stride=240),
                      MultiArrayDimension(label="cols", size=10, stride=30),
                      MultiArrayDimension(label="bits", size=3, stride=3)]
    msg.data = SPEC.encode(agent, obstacles, dtype=np.uint8).tobytes()
    return msg


class Robot:
    """The probe's side of the loop: publishes states and the move count."""

    def __init__(self, probe):
        self.probe = probe
        self.states = probe.publisher(ifc.GRID_STATE)
        self.done = probe.publisher(ifc.MOVE_DONE)
        probe.subscribe(ifc.ACTION)
        probe.subscribe(ifc.AGENT_EPISODE)
        self.count = 0
        self.done.publish(UInt32(data=0))

    def show(self, agent, obstacles=()):
        self.states.publish(grid_msg(agent, obstacles))

    def finish_move(self):
        # The agent takes no state until this count has reached it and state_delay has passed; the
        # helpers below keep showing states, as a camera does, until it acts.
        self.count += 1
        self.done.publish(UInt32(data=self.count))

    def show_until_episode(self, agent, obstacles=(), timeout=10.0):
        """Keep showing a final picture, as a camera does, until the agent reports the episode."""
        before = len(self.probe.messages("/agent/episode"))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.show(agent, obstacles)
            time.sleep(0.05)
            episodes = self.probe.messages("/agent/episode")
            if len(episodes) > before:
                return json.loads(episodes[before].data)
        raise TimeoutError(f"no /agent/episode for the final state {agent} within {timeout}s")

    def actions(self):
        return [m.data for m in self.probe.messages("/action")]

    def next_action(self, agent, obstacles=(), timeout=10.0):
        """Show a state until the agent answers it with an action."""
        before = len(self.actions())
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.show(agent, obstacles)
            time.sleep(0.05)
            if len(self.actions()) > before:
                return self.actions()[before]
        raise TimeoutError(f"no action for state {agent} within {timeout}s")


def test_infer_mode_acts_once_per_move_like_the_policy(domain_id, probe, policy_file):
    node = NodeProcess("agent", domain_id=domain_id, params={"mode": "infer", "policy": str(policy_file)})
    robot = Robot(probe)
    probe.wait_for_subscriber(robot.states, timeout=STARTUP)
    policy = load_policy(policy_file)
    expected = int(policy.act(SPEC.encode((2, 5), [(3, 3), (6, 2)])[None])[0])
    assert robot.next_action((2, 5), [(3, 3), (6, 2)]) == expected
    for _ in range(10):                      # the robot is still moving: no stacked commands
        robot.show((2, 5), [(3, 3), (6, 2)])
        time.sleep(0.03)
    assert len(robot.actions()) == 1
    robot.finish_move()
    robot.next_action((1, 5), [(3, 3), (6, 2)])   # whatever it chose, the pictures show it going north
    assert len(robot.actions()) == 2
    robot.finish_move()
    episode = robot.show_until_episode((0, 5), [(3, 3), (6, 2)])   # the goal line: over, no action
    assert episode["outcome"] == "success" and episode["steps"] == 2
    robot.states.publish(UInt8MultiArray(data=bytes(10)))   # malformed: refused, node goes on
    robot.next_action((6, 1), [(3, 3)])
    # In order on one topic: had the agent acted on the final picture, that action would be here too.
    assert len(robot.actions()) == 3
    node.wait_for_output("must carry 240 bits")
    node.stop()


def test_train_mode_learns_from_real_transitions_and_checkpoints(domain_id, probe, policy_file, tmp_path):
    run_dir = tmp_path / "real"
    node = NodeProcess("agent", domain_id=domain_id, params={
        "mode": "train", "policy": str(policy_file), "run_dir": str(run_dir), "checkpoint_every": 1,
        "learning_starts": 1, "updates_per_move": 2, "epsilon_start": 0.5})
    robot = Robot(probe)
    probe.wait_for_subscriber(robot.states, timeout=STARTUP)
    robot.next_action((2, 4))
    robot.finish_move()
    robot.next_action((1, 4))     # whatever the agent chose, the pictures show it moving north
    robot.finish_move()
    summary = robot.show_until_episode((0, 4))
    assert summary["learning"] is True and summary["training_episodes"] == 1
    deadline = time.monotonic() + 10
    while not (run_dir / "policy.pt").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    meta = load_policy(run_dir / "policy.pt").metadata
    assert meta["online"]["real_episodes"] == 1 and meta["online"]["started_from"] == str(policy_file)
    reply = probe.call(ifc.SET_LEARNING, request=SetBool.Request(data=False))
    assert reply.success and "greedy" in reply.message
    node.stop()


def test_infer_mode_without_a_policy_says_how_to_get_one(domain_id, tmp_path):
    res = subprocess.run([executable("agent")], env=ros_env(domain_id), capture_output=True, text=True,
                         timeout=60, cwd=tmp_path)
    assert res.returncode == 2 and "policy:=" in res.stderr and "trainer" in res.stderr
    res = subprocess.run([executable("agent"), "--ros-args", "-p", f"policy:={tmp_path}/none.pt"],
                         env=ros_env(domain_id), capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert res.returncode == 2 and "no checkpoint at" in res.stderr


def test_pause_holds_the_robot_between_moves(domain_id, probe, policy_file):
    node = NodeProcess("agent", domain_id=domain_id, params={"mode": "infer", "policy": str(policy_file)})
    robot = Robot(probe)
    probe.wait_for_subscriber(robot.states, timeout=STARTUP)
    robot.next_action((4, 5), [(2, 2)])
    reply = probe.call(ifc.AGENT_PAUSE, request=SetBool.Request(data=True))
    assert reply.success and "paused" in reply.message
    robot.finish_move()                                  # the move under way ends; no new one starts
    for _ in range(20):                                  # pictures keep coming, as from a camera
        robot.show((3, 5), [(2, 2)])
        time.sleep(0.05)
    released_at = time.monotonic()
    assert probe.call(ifc.AGENT_PAUSE, request=SetBool.Request(data=False)).message == "running"
    robot.next_action((3, 5), [(2, 2)])
    arrivals = [t for t, m in probe._messages["/action"]]
    assert len(arrivals) == 2 and arrivals[1] >= released_at, "an action came while paused"
    node.stop()


def test_an_emergency_stop_pauses_the_agent_and_its_release_never_moves_the_robot(domain_id, probe, policy_file):
    """The bridge's latched stop, as the agent sees it on firebird/status: paused at once; released, it
    stays paused however long fresh pictures come (the old agent acted again once move_timeout had
    passed); resuming is refused while the stop is engaged, and works once it is released."""
    move_timeout = 1.0
    node = NodeProcess("agent", domain_id=domain_id, params={"mode": "infer", "policy": str(policy_file),
                                                            "move_timeout": move_timeout})
    robot = Robot(probe)
    status = probe.publisher(ifc.FIREBIRD_STATUS)
    status.publish(String(data=ifc.FIREBIRD_IDLE))
    probe.wait_for_subscriber(robot.states, timeout=STARTUP)
    probe.wait_for_subscriber(status)
    robot.next_action((4, 5), [(2, 2)])                 # a move under way...
    status.publish(String(data=ifc.FIREBIRD_ESTOP))     # ...and the bridge drops it: no /move_done will come
    node.wait_for_output(r"emergency stop engaged on firebird/status: paused")
    refused = probe.call(ifc.AGENT_PAUSE, request=SetBool.Request(data=False))
    assert not refused.success and "release it first" in refused.message
    status.publish(String(data=ifc.FIREBIRD_IDLE))      # released
    node.wait_for_output(r"emergency stop released; still paused")
    released_at = time.monotonic()
    while time.monotonic() < released_at + 3 * move_timeout:   # long past the old restart
        robot.show((4, 5), [(2, 2)])
        time.sleep(0.05)
    assert len(robot.actions()) == 1, "the robot was moved after the release, with nobody resuming it"
    assert probe.call(ifc.AGENT_PAUSE, request=SetBool.Request(data=False)).message == "running"
    robot.next_action((4, 5), [(2, 2)])
    # A fault cuts the episode off (bringup's call without a sim): reported aborted, and paused.
    reply = probe.call(ifc.AGENT_ABORT)
    assert reply.success and "aborted" in reply.message, reply.message
    episode = json.loads(probe.wait_for("/agent/episode").data)
    assert episode["outcome"] == ifc.ABORTED
    node.stop()


def agent_report(probe, since, predicate=lambda s: True, timeout=15.0):
    """The agent's first /diagnostics report heard after ``since`` that satisfies ``predicate``."""
    from gridnav_core.node import read_diagnostics
    found = []

    def match(msg):
        found[:] = [s for s in read_diagnostics(msg) if s.name == "agent" and predicate(s)]
        return bool(found)
    probe.wait_for("/diagnostics", match, since=since, timeout=timeout)
    return found[0]


def show_until_report(robot, probe, since, predicate, timeout=15.0):
    """Fresh pictures, as a camera gives them, until the agent reports (after ``since``) what ``predicate`` wants."""
    deadline = time.monotonic() + timeout
    while True:
        robot.show((4, 5), [(2, 2)])
        try:
            return agent_report(probe, since, predicate, timeout=0.05)
        except TimeoutError:
            if time.monotonic() > deadline:
                raise


def test_a_bridge_that_stops_taking_moves_pauses_the_agent_and_never_moves_the_robot_again_by_itself(
        domain_id, probe, policy_file):
    """The bridge's lifecycle as the agent sees it on firebird/status. A graph starting (inactive, then
    idle once activated) holds the agent while it lasts and latches nothing: the start is the go. A
    driving bridge deactivated (inactive) or losing its port (disconnected) in the middle of a move
    pauses it; activated again or reconnected (idle), it stays paused however long fresh pictures come,
    until a person resumes it."""
    move_timeout = 0.5
    node = NodeProcess("agent", domain_id=domain_id, params={"mode": "infer", "policy": str(policy_file),
                                                            "move_timeout": move_timeout, "diagnostics_period_s": 0.1})
    probe.subscribe(ifc.DIAGNOSTICS)
    robot = Robot(probe)
    status = probe.publisher(ifc.FIREBIRD_STATUS)
    probe.wait_for_subscriber(robot.states)
    probe.wait_for_subscriber(status)
    status.publish(String(data=ifc.FIREBIRD_INACTIVE))             # configured, not active yet
    # Heard before the first picture (two topics: a loaded clean-clone run had a picture first, acted on)
    agent_report(probe, time.monotonic(), lambda s: s.value("bridge") == "inactive")
    t0 = time.monotonic()
    held = show_until_report(robot, probe, t0 + 2 * move_timeout, lambda s: s.value("bridge") == "inactive")
    assert held.value("actions") == "0" and held.value("paused") == "false"   # held, not paused
    status.publish(String(data=ifc.FIREBIRD_IDLE))                 # activated
    robot.next_action((4, 5), [(2, 2)])                             # nothing latched: it goes
    for lost, words in ((ifc.FIREBIRD_INACTIVE, "deactivated"), (ifc.FIREBIRD_DISCONNECTED, "lost its port")):
        acted = len(robot.actions())
        status.publish(String(data=lost))                           # the move under way is dropped
        node.wait_for_output(rf"the bridge {words} \(firebird/status {lost}\): paused")
        status.publish(String(data=ifc.FIREBIRD_IDLE))             # activated again, or reconnected
        node.wait_for_output(rf"(?s)the bridge {words}.*the bridge is idle again; still paused until agent/pause")
        back = time.monotonic()
        report = show_until_report(robot, probe, back + 3 * move_timeout,   # long past the old restart
                                   lambda s: s.value("bridge") == "idle")
        assert (report.value("paused"), report.message) == ("true", "paused"), report
        assert len(robot.actions()) == acted, f"after {lost}: the robot was moved with nobody resuming it"
        assert probe.call(ifc.AGENT_PAUSE, request=SetBool.Request(data=False)).message == "running"
        robot.next_action((4, 5), [(2, 2)])
    node.stop()


def test_each_kind_of_bad_grid_state_gets_its_own_line(domain_id, probe, policy_file):
    node = NodeProcess("agent", domain_id=domain_id, params={"mode": "infer", "policy": str(policy_file)})
    robot = Robot(probe)
    probe.wait_for_subscriber(robot.states, timeout=STARTUP)
    good = SPEC.encode((4, 5), [(2, 2)], dtype=np.uint8)
    k = SPEC.bits_per_cell

    def with_bits(changes):
        bits = good.copy()
        for cell, bit, value in changes:
            bits[k * SPEC.index(cell) + bit] = value
        msg = grid_msg((4, 5), [(2, 2)])
        msg.data = bits.tobytes()
        return msg

    def relabelled(labels, sizes):
        msg = grid_msg((4, 5), [(2, 2)])
        for dim, label, size in zip(msg.layout.dim, labels, sizes):
            dim.label, dim.size = label, size
        return msg

    bad = {
        "no robot cell": with_bits([((4, 5), SPEC.agent_bit, 0)]),
        "2 robot cells": with_bits([((6, 6), SPEC.agent_bit, 1)]),
        "not the goal line": with_bits([((5, 5), SPEC.goal_bit, 1)]),
        "obstacle on the goal line": with_bits([((0, 3), SPEC.obstacle_bit, 1)]),
        "values up to 7": UInt8MultiArray(data=bytes([7]) * SPEC.n_features),
        "got 10 values": UInt8MultiArray(data=bytes(10)),
        "got 0 values": UInt8MultiArray(data=b""),
        "got 300 values": UInt8MultiArray(data=bytes(300)),
        "got rows 9": relabelled(("rows", "cols", "bits"), (9, 10, 3)),
        "got rows 8 x cols 11": relabelled(("rows", "cols", "bits"), (8, 11, 3)),
        "got rows 8 x cols 10 x bits 4": relabelled(("rows", "cols", "bits"), (8, 10, 4)),
        "got height 8": relabelled(("height", "width", "bits"), (8, 10, 3)),
    }
    # One after the other (the state topic keeps only the newest message), each kind has its own line
    # though they come within a second or two: one throttle for all of them showed only the first.
    for text, msg in bad.items():
        robot.states.publish(msg)
        node.wait_for_output(re.escape(text))
    robot.next_action((4, 5), [(2, 2)])   # and the node goes on
    node.stop()


def policy_for(tmp_path, rows, cols):
    from gridnav_agent import checkpoint
    from gridnav_agent.networks import MLPQNet
    net = MLPQNet(3 * rows * cols, [4], 8)
    path = tmp_path / f"policy_{rows}x{cols}.pt"
    checkpoint.save(path, net.state_dict(), {"network": {"type": "mlp", "hidden": [4]}, "network_shape": "mlp",
                                             "grid": {"rows": rows, "cols": cols, "n_features": 3 * rows * cols,
                                                      "n_actions": 8}})
    return path


@pytest.mark.parametrize("mode", ["infer", "train"])
def test_a_policy_of_another_arena_is_refused_at_start(domain_id, tmp_path, mode):
    path = policy_for(tmp_path, 9, 10)
    res = subprocess.run([executable("agent"), "--ros-args", "-p", f"mode:={mode}", "-p", f"policy:={path}",
                          "-p", f"run_dir:={tmp_path / 'run'}"], env=ros_env(domain_id), capture_output=True,
                         text=True, timeout=60, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert "trained for a 9x10 arena and cannot serve this 8x10 one" in res.stderr and "Traceback" not in res.stderr


def test_a_checkpoint_without_metadata_is_refused_in_train_mode(domain_id, tmp_path):
    import torch
    path = policy_for(tmp_path, 8, 10)
    payload = torch.load(path, weights_only=True)
    payload["metadata"] = {}
    torch.save(payload, path)
    res = subprocess.run([executable("agent"), "--ros-args", "-p", "mode:=train", "-p", f"policy:={path}"],
                         env=ros_env(domain_id), capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert res.returncode == 2 and "metadata has no grid" in res.stderr and "Traceback" not in res.stderr, res.stderr


@pytest.mark.parametrize("param,message", [
    ("state_timeout:=-1.0", "state_timeout must be a positive number of seconds, got -1.0"),
    ("move_timeout:=0.0", "move_timeout must be a positive number of seconds, got 0.0"),
    ("state_delay:=-0.5", "state_delay must be a number of seconds >= 0"),
    ("mode:=drive", "mode must be infer, train or follow, got 'drive'"),
    # On this CPU-only machine: the missing CUDA is named, not "the checkpoint cannot be read".
    ("device:=cuda", "device 'cuda' asked for, but"),
])
def test_bad_agent_parameters_are_named(domain_id, tmp_path, param, message, policy_file):
    res = subprocess.run([executable("agent"), "--ros-args", "-p", f"policy:={policy_file}", "-p", param],
                         env=ros_env(domain_id), capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert res.returncode == 2 and message in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_a_state_of_another_arena_is_refused_per_message_and_the_node_goes_on(domain_id, probe, policy_file):
    node = NodeProcess("agent", domain_id=domain_id, params={"mode": "infer", "policy": str(policy_file)})
    robot = Robot(probe)
    probe.wait_for_subscriber(robot.states, timeout=STARTUP)
    other = UInt8MultiArray()
    other.layout.dim = [MultiArrayDimension(label="rows", size=9, stride=270),
                        MultiArrayDimension(label="cols", size=10, stride=30),
                        MultiArrayDimension(label="bits", size=3, stride=3)]
    other.data = bytes(270)
    robot.states.publish(other)
    node.wait_for_output(r"must carry a state of rows 8 x cols 10 x bits 3 \(this arena\), got rows 9 x cols 10")
    robot.next_action((4, 4), [(2, 2)])       # still acting on the states it can read
    assert node.alive()
    node.stop()


def test_every_move_goes_out_as_a_transition_record_with_its_q_values(domain_id, probe, policy_file):
    from gridnav_core import transitions
    node = NodeProcess("agent", domain_id=domain_id, params={"mode": "infer", "policy": str(policy_file)})
    robot = Robot(probe)
    probe.subscribe(ifc.Q_VALUES)
    probe.subscribe(ifc.TRANSITION)
    probe.wait_for_subscriber(robot.states, timeout=STARTUP)
    a = robot.next_action((1, 5), [(3, 3)])
    q = probe.wait_for("/agent/q_values")
    assert [d.label for d in q.layout.dim] == ["headings"] and len(q.data) == 8
    policy = load_policy(policy_file)
    expected = policy.q_values(SPEC.encode((1, 5), [(3, 3)])[None])[0]
    assert np.allclose(q.data, expected, atol=1e-5) and int(np.argmax(q.data)) == a
    robot.finish_move()
    robot.show_until_episode((0, 5), [(3, 3)])                 # it reached the goal line
    record = transitions.from_message(probe.wait_for("/agent/transition"))
    assert record.action == a and record.outcome == "success" and record.terminal and record.reward == 25.0
    assert np.array_equal(record.state, SPEC.encode((1, 5), [(3, 3)], dtype=np.uint8))
    assert np.array_equal(record.next_state, SPEC.encode((0, 5), [(3, 3)], dtype=np.uint8))
    assert (record.rows, record.cols, record.bits, record.episode) == (8, 10, 3, 1)
    node.stop()
