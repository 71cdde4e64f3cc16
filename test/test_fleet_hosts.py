"""A fleet across hosts: the learner on host A, a robot's whole graph on host B, reaching each
other with ROS_STATIC_PEERS under gridnav's localhost-only discovery (docs/fleet.md).

Two network namespaces joined by a veth pair stand in for the two hosts (test_security.py's;
root is needed, the traffic stays inside them). Each side is started with the command
docs/fleet.md gives for it: ``fleet --role learner`` on A, ``fleet --role robots`` on B. The
robot's agent has no weights of its own: it drives only once the learner's have crossed to B,
and the learner counts transitions only once they have crossed to A.
"""

import re
import time

import pytest
import torch

from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_bringup import supervise
from test_security import clean_env, in_host, two_hosts  # noqa: F401 (two_hosts is a fixture)

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def sim_policy(tmp_path_factory):
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("sim")
    t = Trainer(RunSettings(scenario="dynamic-dynamic", obstacles="random", episodes=300, preset="fast",
                            eval_every=0, test_episodes=100, run_dir=str(run), tensorboard=False))
    while not t.done:
        t.train_for(5)
    return t.finish()


def wait_for(proc, pattern, timeout, what):
    deadline = time.monotonic() + timeout
    while True:
        match = re.search(pattern, proc.output())
        if match:
            return match
        assert time.monotonic() < deadline and proc.alive(), f"{what}: no /{pattern}/:\n{proc.output()[-3000:]}"
        time.sleep(0.2)


def test_a_robot_on_another_host_reaches_the_learner_through_static_peers(two_hosts, tmp_path, sim_policy):
    a, b, ips = two_hosts
    fleet = supervise.find_executable("fleet")
    common = ["--robots", "1", "--time-scale", "4", "--policy", str(sim_policy)]
    host_a = in_host(a, [fleet, "--role", "learner", "--episodes", "1", *common],
                     clean_env(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=ips[b]),
                     tmp_path / "host_a.log")
    # The robot's host has no policy file: its agent waits for the learner's weights.
    robot_common = [c for c in common if c not in ("--policy", str(sim_policy))]
    host_b = in_host(b, [fleet, "--role", "robots", *robot_common],
                     clean_env(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=ips[a]),
                     tmp_path / "host_b.log")
    try:
        graph_log = wait_for(host_b, r"/robot1 graph started \(pid \d+\); its log: (\S+)", 60, "host B").group(1)
        learner_log = wait_for(host_a, r"learner started \(pid \d+\) for robot1; its log: (\S+)", 60, "host A").group(1)
        # weights from A to B: the agent on B takes the learner's first version
        deadline = time.monotonic() + 120
        while not re.search(r"took weights version 1 of learner run", open(graph_log).read()):
            assert time.monotonic() < deadline and host_b.alive(), open(graph_log).read()[-3000:]
            time.sleep(0.2)
        # transitions from B to A: the learner hears robot1 and counts its training episode
        wait_for(host_a, r"1 training episodes: done", 240, "host A")
        assert host_a.wait(60) == 0, host_a.output()[-3000:]
        text = open(learner_log).read()
        assert "robot1 joined: its transitions come on /robot1/agent/transition" in text, text
        learned = re.findall(r"learner: weights version \d+, \d+ updates, (\d+) training episodes, (\d+) transitions",
                             host_a.output())
        assert learned and int(learned[-1][0]) >= 1 and int(learned[-1][1]) >= 1, host_a.output()[-2000:]
    finally:
        for proc in (host_b, host_a):
            proc.stop(60.0)
            proc.finish_output()
    assert host_b.returncode == 130, host_b.output()[-3000:]   # stopped by SIGINT, everything stopped cleanly
    assert "exit statuses: sim 0, perception 0, agent 0, firebird_bridge 0" in open(graph_log).read()
