"""The closed loop, as `make run` ends: a trained policy drives the emulated robot to the goal line.

Every hop is the real one: the sim renders camera frames, perception turns them into grid
states, the agent (infer mode, a freshly trained `fast` policy) picks headings, the Firebird
bridge writes motor bytes to the sim's pseudo-terminal, and the emulated robot moves by them.
"""

import json
import re

import pytest
import torch
import yaml
from std_msgs.msg import String

from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core import interfaces as ifc
from launch_harness import NodeProcess

pytestmark = [pytest.mark.ros, pytest.mark.slow]
TIME_SCALE = 4.0


@pytest.fixture(scope="module")
def trained_policy(tmp_path_factory):
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("run")
    t = Trainer(RunSettings(scenario="dynamic-dynamic", obstacles="random", episodes=1500, preset="fast",
                            eval_every=0, test_episodes=500, run_dir=str(run), tensorboard=False))
    while not t.done:
        t.train_for(5)
    path = t.finish()
    assert t.history[-1]["accuracy"] >= 0.95, t.history[-1]
    return path


def test_trained_policy_reaches_the_goal_line_through_the_whole_graph(trained_policy, tmp_path, domain_id, probe):
    config = yaml.safe_load(open("config/bringup.yaml"))
    for entry in config["nodes"]:
        if entry["name"] == "sim":
            entry["parameters"].update(scenario="dynamic-dynamic", obstacles=4, seed=11, camera_rate=15.0)
    path = tmp_path / "bringup.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    probe.subscribe(ifc.SIM_EPISODE)
    probe.subscribe(ifc.AGENT_EPISODE)
    bringup = NodeProcess("bringup", "--config", str(path), "--policy", str(trained_policy), "--episodes", "4",
                          "--time-scale", str(TIME_SCALE), "--domain-id", str(domain_id), domain_id=domain_id,
                          cwd=tmp_path)
    try:
        assert bringup.proc.wait(150) == 0, bringup.output()[-4000:]
    finally:
        bringup.kill()
    text = bringup.output()
    outcomes = re.findall(r"\[bringup\] episode (\d)/4: (\w+) after (\d+) moves", text)
    assert [o for _, o, _ in outcomes] == ["success"] * 4, outcomes
    # the referee (sim) and the agent's own view of the episodes agree (bringup may stop the
    # graph before the agent has seen the last one end)
    sim_episodes = [json.loads(m.data) for m in probe.wait_for_count("/sim/episode", 3, timeout=10)][:3]
    agent_episodes = [json.loads(m.data) for m in probe.wait_for_count("/agent/episode", 3, timeout=10)][:3]
    assert [e["outcome"] for e in sim_episodes] == ["success"] * 3
    assert [e["outcome"] for e in agent_episodes] == ["success"] * 3
    assert [e["steps"] for e in agent_episodes] == [e["moves"] for e in sim_episodes]
    assert all(e["cost"] <= 1.5 * e["optimal_cost"] for e in sim_episodes)
    assert re.search(r"\[agent\] .*infer mode with ego_window", text)
    assert "exit statuses: sim 0, perception 0, agent 0, firebird_bridge 0" in text
