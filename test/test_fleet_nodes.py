"""The fleet as processes: a learner and two agents in follow mode, each agent under its own
namespace with the test playing its robot (grid states and move counts, as the camera and the
bridge would send them). One robot's agent is killed mid-episode and comes back; the learner
goes away and comes back."""

import json
import re
import time

import numpy as np
import pytest
from std_msgs.msg import MultiArrayDimension, MultiArrayLayout, UInt8MultiArray, UInt32
from std_srvs.srv import SetBool

from gridnav_agent import weights as wmsg
from gridnav_agent.networks import build_network, describe
from gridnav_agent.presets import load_preset
from gridnav_core import interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_agent.policy import load_policy
from launch_harness import NodeProcess

pytestmark = pytest.mark.ros
SPEC = GridSpec.from_config()
ROBOTS = ("robot1", "robot2")


class Robot:
    """The probe's side of one robot's loop, under its namespace."""

    def __init__(self, probe, ns):
        self.probe, self.ns = probe, ns
        self.states = probe.publisher(ifc.GRID_STATE, namespace=ns)
        self.done = probe.publisher(ifc.MOVE_DONE, namespace=ns)
        self.action_topic, self.episode_topic = ifc.ACTION.absolute(ns), ifc.AGENT_EPISODE.absolute(ns)
        probe.subscribe(ifc.ACTION, namespace=ns)
        probe.subscribe(ifc.AGENT_EPISODE, namespace=ns)
        self.count = 0
        self.done.publish(UInt32(data=0))

    def show(self, agent):
        self.states.publish(ifc.state_message(SPEC.encode(agent, [(5, 7)], dtype=np.uint8), SPEC.rows, SPEC.cols,
                                              SPEC.bits_per_cell))

    def actions(self):
        return self.probe.messages(self.action_topic)

    def next_action(self, agent, timeout=20.0, finish=True):
        """Show a state, as a camera does, until the agent answers it with an action; then finish the move."""
        before = len(self.actions())
        deadline = time.monotonic() + timeout
        while len(self.actions()) == before:
            assert time.monotonic() < deadline, f"/{self.ns}: no action for {agent} within {timeout} s"
            self.show(agent)
            time.sleep(0.05)
        if finish:
            self.count += 1
            self.done.publish(UInt32(data=self.count))

    def finish_at(self, agent, timeout=20.0):
        """Keep showing the final picture until the agent reports the episode; its report."""
        before = len(self.probe.messages(self.episode_topic))
        deadline = time.monotonic() + timeout
        while len(self.probe.messages(self.episode_topic)) == before:
            assert time.monotonic() < deadline, f"/{self.ns}: no episode report for {agent} within {timeout} s"
            self.show(agent)
            time.sleep(0.05)
        return json.loads(self.probe.messages(self.episode_topic)[before].data)

    def episode_north(self, row=3, col=4):
        """Whatever the agent chooses, the pictures show the robot going north to the goal line."""
        for r in range(row, 0, -1):
            self.next_action((r, col))
        return self.finish_at((0, col))


def status(probe, predicate, timeout=30.0):
    try:
        msg = probe.wait_for("/learner/status", lambda m: predicate(json.loads(m.data)), timeout=timeout)
    except TimeoutError as e:
        seen = probe.messages("/learner/status")
        raise AssertionError(f"{e}; the last: {seen[-1].data if seen else None}") from None
    return json.loads(msg.data)


def learner(domain_id, tmp_path, **extra):
    return NodeProcess("learner", domain_id=domain_id, params={
        "robots": list(ROBOTS), "run_dir": str(tmp_path / "learner"), "learning_starts": 1,
        "updates_per_move": 2, "publish_period": 0.2, "robot_timeout": 4.0, **extra})


def agent(domain_id, ns, **extra):
    return NodeProcess("agent", "--ros-args", "-r", f"__ns:=/{ns}", domain_id=domain_id,
                       params={"mode": "follow", "epsilon_start": 0.5, **extra})


def test_a_robot_killed_mid_episode_leaves_the_fleet_learning_and_catches_up_when_it_returns(domain_id, probe,
                                                                                            tmp_path):
    probe.subscribe(ifc.LEARNER_STATUS)
    lrn = learner(domain_id, tmp_path)
    agents = {ns: agent(domain_id, ns) for ns in ROBOTS}
    robots = {ns: Robot(probe, ns) for ns in ROBOTS}
    for a in agents.values():   # no policy of their own: the learner's first weights, at once (latched)
        a.wait_for_output(r"took weights version 1 of learner run", timeout=60)
    one = robots["robot1"].episode_north()
    assert one["learning"] is True and one["weights_version"] >= 1
    status(probe, lambda s: s["robots"]["robot1"]["learned"] == 3 and s["version"] >= 2)
    # robot2 makes two moves of an episode, and its agent is killed before the end
    r2 = robots["robot2"]
    for row in (3, 2):
        r2.next_action((row, 6))
    r2.next_action((1, 6), finish=False)   # the second move's transition is sent; a third move under way
    status(probe, lambda s: s["robots"]["robot2"]["transitions"] == 2 and s["robots"]["robot2"]["pending"] == 2)
    agents["robot2"].kill()
    # The learner goes on: the half episode is learned, and robot1 gets newer weights.
    after_kill = status(probe, lambda s: s["robots"]["robot2"]["half_episodes"] == 1)
    assert after_kill["robots"]["robot2"]["learned"] == 2 and lrn.alive()
    v_kill = after_kill["version"]
    status(probe, lambda s: s["version"] > v_kill)       # the half episode's updates, broadcast
    two = robots["robot1"].episode_north(row=2, col=2)
    assert two["weights_version"] > v_kill, two
    status(probe, lambda s: s["robots"]["robot1"]["training_episodes"] == 2 and s["robots"]["robot1"]["learned"] == 5)
    # Frozen for a test block, the learner broadcasts once more; robot2's agent comes back and takes exactly that.
    reply = probe.call(ifc.LEARNER_SET_LEARNING, request=SetBool.Request(data=False))
    frozen = int(re.search(r"frozen at weights version (\d+)", reply.message).group(1))
    assert reply.success and frozen > v_kill
    agents["robot2"] = agent(domain_id, "robot2")
    agents["robot2"].wait_for_output(rf"took weights version {frozen} of learner run", timeout=60)
    back = r2.episode_north(row=2, col=6)
    assert back["weights_version"] == frozen and back["episode"] == 1   # a new agent counts anew
    # a training episode played while the learner is frozen is not learned (nor counted): no new weights
    final = status(probe, lambda s: s["robots"]["robot2"]["ignored_episodes"] == 1 and s["robots"]["robot2"]["present"])
    assert final["version"] == frozen and not final["learning"] and final["robots"]["robot2"]["learned"] == 2
    for a in agents.values():
        a.stop()
    lrn.stop()
    meta = load_policy(tmp_path / "learner" / "policy.pt").metadata
    assert meta["fleet"]["version"] == frozen and meta["online"]["real_episodes"] == 2
    assert meta["fleet"]["robots"]["robot2"]["half_episodes"] == 1


def weights_message(preset, run, version, seed=0):
    import torch
    torch.manual_seed(seed)
    p = load_preset(preset)
    net = build_network(p.network, SPEC)
    meta = {"network": p.network.to_dict(), "network_shape": describe(p.network, SPEC),
            "grid": {"rows": SPEC.rows, "cols": SPEC.cols, "bits": list(SPEC.bits), "n_features": SPEC.n_features,
                     "n_actions": SPEC.n_actions}}
    data = wmsg.encode(net.state_dict(), meta, run, version)
    msg = UInt8MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(label=wmsg.LABEL, size=len(data),
                                                                             stride=len(data))]))
    msg.data = data
    return msg


def test_an_agent_drives_on_without_its_learner_refuses_weights_that_do_not_fit_and_takes_a_new_runs(
        domain_id, probe, tmp_path):
    lrn = learner(domain_id, tmp_path, robots=["robot1"])
    a = agent(domain_id, "robot1")
    robot = Robot(probe, "robot1")
    a.wait_for_output(r"took weights version 1 of learner run ([0-9a-f]+)", timeout=60)
    first_run = re.search(r"learner run ([0-9a-f]+)", a.output()).group(1)
    lrn.kill()                                     # the learner's host goes away
    robot.next_action((4, 4))                      # the agent drives on with the weights it has
    robot.next_action((3, 4))
    # Someone else's learner on the domain, with another network: refused, and the agent goes on.
    fake = probe.publisher(ifc.WEIGHTS)
    probe.wait_for_subscriber(fake)
    fake.publish(weights_message("paper", run=77, version=9))
    a.wait_for_output(r"refused weights from the learner: weights of a mlp", timeout=20)
    robot.next_action((2, 4))
    probe.node.destroy_publisher(fake)
    # The learner comes back (a new run, from random weights again): the agent takes its weights.
    lrn2 = learner(domain_id, tmp_path / "again", robots=["robot1"])
    a.wait_for_output(r"swapped in weights version \d+ of learner run (?!" + first_run + r")[0-9a-f]+", timeout=60)
    robot.next_action((1, 4))
    summary = robot.finish_at((0, 4))
    assert summary["weights_run"] != first_run and summary["outcome"] == "success"
    a.stop()
    lrn2.stop()
