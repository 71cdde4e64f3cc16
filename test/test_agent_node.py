"""The agent node as a process: one action per step, episodes, train mode, bad input."""

import json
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
        self.count += 1
        self.done.publish(UInt32(data=self.count))
        time.sleep(0.15)  # the count reaches the agent, and its settle time passes, before the next state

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
    probe.wait_for_subscriber(robot.states)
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
    time.sleep(0.3)
    assert len(robot.actions()) == 2
    robot.states.publish(UInt8MultiArray(data=bytes(10)))   # malformed: refused, node goes on
    robot.next_action((6, 1), [(3, 3)])
    node.wait_for_output("must carry 240 bits")
    node.stop()


def test_train_mode_learns_from_real_transitions_and_checkpoints(domain_id, probe, policy_file, tmp_path):
    run_dir = tmp_path / "real"
    node = NodeProcess("agent", domain_id=domain_id, params={
        "mode": "train", "policy": str(policy_file), "run_dir": str(run_dir), "checkpoint_every": 1,
        "learning_starts": 1, "updates_per_move": 2, "epsilon_start": 0.5})
    robot = Robot(probe)
    probe.wait_for_subscriber(robot.states)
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
