"""bringup as ``ros2 run gridnav_bringup bringup`` starts it: the real sim, perception and Firebird
bridge as processes, and an agent.

These tests are about bringup's own work (starting, wiring, output, shutdown), so the agent
entry of the bringup file is replaced by a stand-in that needs no trained policy: this file
run as a script (``--stand-in-agent``), a node named agent that plays the optimal planner's
next move on each fresh /grid_state, the way the agent uses /grid_state, /move_done and
/action. test_loop.py runs the same graph with the real agent and a trained policy.
"""

import os
import re
import signal
import sys
import time
from pathlib import Path

import pytest
import yaml

from launch_harness import NodeProcess

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve()
REPO = HERE.parent.parent
SCALE = 4.0


def seed_with_turns(obstacles=4):
    """An episode seed whose first layout's optimal path turns (so the bridge spins, not only drives)."""
    from gridnav_sim.layouts import LayoutSampler
    from gridnav_core.gridworld import GridSpec
    from gridnav_sim.planner import plan
    spec = GridSpec.from_config()
    for seed in range(100):
        agents, masks = LayoutSampler(spec, "dynamic-dynamic", obstacles, 0, seed).sample(1)
        obs = [spec.cell(i) for i in masks[0].nonzero()[0]]
        actions = plan(spec, spec.cell(agents[0]), obs).actions
        if len(set(actions)) >= 2 and 3 <= len(actions) <= 6:
            return seed
    raise AssertionError("no seed with a turning path")


SEED = seed_with_turns()


def bringup_file(tmp_path, stand_in_agent=True, **sim):
    """config/bringup.yaml with the stand-in agent and a few sim parameters for a short test."""
    data = yaml.safe_load((REPO / "config" / "bringup.yaml").read_text())
    for entry in data["nodes"]:
        if entry["name"] == "agent" and stand_in_agent:
            entry.pop("executable")
            entry["command"] = [sys.executable, str(HERE), "--stand-in-agent"]
            entry["parameters"] = {"mode": "infer"}
        if entry["name"] == "sim":
            entry["parameters"].update(dict(scenario="dynamic-dynamic", obstacles=4, camera_rate=15.0,
                                            reset_pause=0.8, seed=SEED), **sim)
    path = tmp_path / "bringup.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def start(tmp_path, domain_id, *args, **sim):
    return NodeProcess("bringup", "--config", str(bringup_file(tmp_path, **sim)), "--domain-id", str(domain_id),
                       "--time-scale", str(SCALE), *args, domain_id=domain_id, cwd=tmp_path)


def child_pids(bringup, names, timeout=30):
    pids = {}
    for name in names:
        match = bringup.wait_for_output(rf"\[bringup\] started {name} \(pid (\d+)\)", timeout=timeout)
        pids[name] = int(match.group(1))
    return pids


def gone(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_the_whole_graph_plays_episodes_and_stops_by_itself(tmp_path, domain_id):
    bringup = start(tmp_path, domain_id, "--episodes", "2")
    try:
        pids = child_pids(bringup, ["sim", "perception", "agent", "firebird_bridge"])
        out = bringup.wait_for_output(r"\[bringup\] sim's serial port is (/dev/pts/\d+)")
        port = out.group(1)
        assert bringup.proc.wait(90) == 0, bringup.output()[-4000:]
        text = bringup.output()
        # the bridge got the pty and the durations divided by the time scale
        assert re.search(rf"started firebird_bridge .*port:={port}", text)
        assert re.search(rf"drive_time_per_cell:={1.248 / SCALE}", text)
        # each child's lines are prefixed with its name; the bridge played timed bytes
        assert re.search(r"\[firebird_bridge\] +\[INFO\].*move 1: action \d", text)
        assert re.search(r"\[firebird_bridge\] .*move \d: action \d from heading .*: (left|right) ", text)  # turns
        assert re.search(r"\[perception\] +\[INFO\]", text)
        outcomes = re.findall(r"\[bringup\] episode (\d)/2: (\w+) after (\d+) moves", text)
        assert [n for n, _, _ in outcomes] == ["1", "2"]
        assert all(o == "success" for _, o, _ in outcomes), outcomes   # grid world, optimal planner
        assert "[bringup] 2 episodes: 2 success, 0 collision, 0 timeout" in text
        # the bridge, a managed node, was configured and activated by bringup once everything was
        # started, and deactivated (its stop byte) before the SIGINTs
        assert "autostart:=False" in text and "[bringup] configured, then activated: firebird_bridge" in text
        lines = text.splitlines()
        activated = next(i for i, x in enumerate(lines) if "configured, then activated" in x)
        assert activated < next(i for i, x in enumerate(lines) if re.search(r"move 1: action", x))
        deactivated = next(i for i, x in enumerate(lines) if re.search(r"\[firebird_bridge\].*deactivated: stop sent", x))
        # everyone stopped cleanly: the bridge's parting stop byte went down the sim's line
        assert deactivated < next(i for i, x in enumerate(lines) if re.search(r"\[firebird_bridge\].*sent stop to", x))
        assert re.search(r"\[firebird_bridge\].*sent stop to /dev/pts/\d+", text)
        assert re.search(r"\[sim\].*closed serial port", text)
        assert "exit statuses: sim 0, perception 0, agent 0, firebird_bridge 0" in text
        assert all(gone(p) for p in pids.values())
    finally:
        bringup.kill()


def test_compose_runs_sim_perception_and_agent_in_one_process(tmp_path, domain_id):
    from gridnav_agent.trainer import RunSettings, Trainer
    t = Trainer(RunSettings(scenario="fixed-dynamic", obstacles=2, episodes=100, preset="paper", eval_every=0,
                            test_episodes=10, run_dir=str(tmp_path / "run"), tensorboard=False))
    while not t.done:
        t.train_for(5)
    policy = t.finish()
    bringup = NodeProcess("bringup", "--config", str(bringup_file(tmp_path, stand_in_agent=False)), "--compose",
                          "--policy", str(policy), "--domain-id", str(domain_id), "--time-scale", str(SCALE),
                          "--episodes", "2", domain_id=domain_id, cwd=tmp_path)
    try:
        pids = child_pids(bringup, ["sim", "firebird_bridge"])
        assert bringup.proc.wait(120) == 0, bringup.output()[-4000:]
        text = bringup.output()
        assert re.search(r"started sim \(pid \d+\): container sim perception agent ", text)
        assert not re.search(r"started (perception|agent) ", text)            # no processes of their own
        assert re.search(r"\[sim\] +\[INFO\].*\[perception\]", text)          # ... they log from the container
        assert re.search(r"\[sim\] +\[INFO\].*\[agent\]: infer mode", text)
        assert re.search(r"\[firebird_bridge\] +\[INFO\].*move 1: action \d", text)
        assert len(re.findall(r"\[bringup\] episode \d/2: \w+ after \d+ moves", text)) == 2
        assert "exit statuses: sim 0, firebird_bridge 0" in text
        assert all(gone(p) for p in pids.values())
    finally:
        bringup.kill()


def test_compose_needs_installed_nodes(tmp_path, domain_id):
    proc = NodeProcess("bringup", "--config", str(bringup_file(tmp_path)), "--compose", "--policy", "x.pt",
                       "--domain-id", str(domain_id), domain_id=domain_id, cwd=tmp_path)
    try:
        assert proc.proc.wait(60) == 2, proc.output()
        assert "--compose: node 'agent'" in proc.output() and "Traceback" not in proc.output()
    finally:
        proc.kill()


def test_ctrl_c_shuts_everything_down_cleanly(tmp_path, domain_id):
    bringup = start(tmp_path, domain_id)
    try:
        pids = child_pids(bringup, ["sim", "perception", "agent", "firebird_bridge"])
        bringup.wait_for_output(r"\[firebird_bridge\].*move 1: action", timeout=40)   # the loop is running
        t0 = time.monotonic()
        bringup.stop(timeout=25)      # SIGINT; asserts exit status 0
        assert time.monotonic() - t0 < 25
        text = bringup.output()
        assert "[bringup] stopping (SIGINT received)" in text
        assert "exit statuses: sim 0, perception 0, agent 0, firebird_bridge 0" in text
        assert all(gone(p) for p in pids.values())
    finally:
        bringup.kill()


def test_a_transition_that_fails_is_reported_by_node_and_transition(tmp_path, domain_id):
    """A bridge whose configure is refused (a bad parameter) stops the graph with one line naming the
    node, the transition and the node's reason; the sim and the bridge alone, for a light graph."""
    config = bringup_file(tmp_path)
    data = yaml.safe_load(config.read_text())
    data["nodes"] = [e for e in data["nodes"] if e["name"] not in ("perception", "agent")]
    next(e for e in data["nodes"] if e["name"] == "firebird_bridge")["parameters"]["aim"] = "target"
    config.write_text(yaml.safe_dump(data, sort_keys=False))
    bringup = NodeProcess("bringup", "--config", str(config), "--domain-id", str(domain_id),
                          domain_id=domain_id, cwd=tmp_path)
    try:
        assert bringup.proc.wait(60) == 1, bringup.output()[-3000:]
        text = bringup.output()
        assert ("[bringup] firebird_bridge: configure failed: aim must be one of ('heading', 'cell_centre'), got "
                "'target'; stopping the graph") in text, text[-3000:]
        assert "activated" not in text and "exit statuses: sim 0, firebird_bridge 0" in text
        assert "Traceback" not in text
    finally:
        bringup.kill()


def test_a_child_that_dies_brings_the_rest_down(tmp_path, domain_id):
    bringup = start(tmp_path, domain_id, mode="direct")   # direct: no bridge, a lighter graph
    try:
        pids = child_pids(bringup, ["sim", "perception", "agent"])
        assert "started firebird_bridge" not in bringup.output()
        bringup.wait_for_output(r"\[agent\].*stand-in agent", timeout=30)
        os.kill(pids["perception"], signal.SIGKILL)
        assert bringup.proc.wait(30) == 1
        text = bringup.output()
        assert "[bringup] perception exited unexpectedly with status -9; stopping the others" in text
        assert all(gone(p) for p in pids.values())
        assert re.search(r"exit statuses: sim 0, perception -9, agent 0", text)
    finally:
        bringup.kill()


def test_without_a_policy_it_says_how_to_train_one(tmp_path, domain_id):
    bringup = NodeProcess("bringup", "--domain-id", str(domain_id), domain_id=domain_id, cwd=tmp_path)
    assert bringup.proc.wait(20) == 2
    text = bringup.output()
    assert f"no trained policy: no runs/*/policy.pt under {tmp_path}" in text
    assert "ros2 run gridnav_agent trainer" in text and "--policy PATH" in text
    missing = NodeProcess("bringup", "--policy", "nope.pt", domain_id=domain_id, cwd=tmp_path)
    assert missing.proc.wait(20) == 2 and f"policy file {tmp_path / 'nope.pt'} does not exist" in missing.output()


def test_the_newest_policy_is_found_and_options_reach_the_sim(tmp_path):
    from gridnav_bringup.bringup import load_file, parse_args, plan_graph
    for name, age in (("old", 100), ("new", 10), ("middle", 50)):
        path = tmp_path / "runs" / name / "policy.pt"
        path.parent.mkdir(parents=True)
        path.write_bytes(b"")
        os.utime(path, (time.time() - age, time.time() - age))
    config_path = bringup_file(tmp_path)
    data = yaml.safe_load(config_path.read_text())
    next(e for e in data["nodes"] if e["name"] == "agent")["parameters"]["policy"] = "{policy}"
    config_path.write_text(yaml.safe_dump(data))
    args = parse_args(["--config", str(config_path), "--world", "physical", "--time-scale", "2", "--mode", "serial"])
    nodes, settings = plan_graph(args, load_file(args)[1], config_path, tmp_path)
    assert settings["policy"] == tmp_path / "runs" / "new" / "policy.pt"
    by_name = {n["name"]: n for n in nodes}
    assert by_name["agent"]["parameters"]["policy"] == str(tmp_path / "runs" / "new" / "policy.pt")
    assert by_name["sim"]["parameters"]["world"] == "physical" and by_name["sim"]["parameters"]["time_scale"] == 2.0
    assert by_name["firebird_bridge"]["parameters"]["turn_time_per_45deg"] == pytest.approx(0.293 / 2)
    assert by_name["firebird_bridge"]["parameters"]["port"] == "{serial_port}"


# ---------------------------------------------------------------------- stand-in agent
def stand_in_agent() -> int:
    """A node named ``agent``: on each fresh /grid_state after its last move is done, the
    planner's next action on /action. It waits out a finished episode (agent on the goal row
    or on an obstacle) until the next one starts."""
    import numpy as np
    from rclpy.node import Node
    from std_msgs.msg import UInt8

    from gridnav_core import interfaces as ifc
    from gridnav_core.gridworld import GridSpec, LayoutError
    from gridnav_core.node import run
    from gridnav_sim.planner import plan

    spec = GridSpec.from_config()

    class StandIn(Node):
        def __init__(self, **kwargs):
            super().__init__("agent", **kwargs)
            self.declare_parameter("mode", "infer")
            self.pub = self.create_publisher(UInt8, ifc.ACTION.name, ifc.ACTION.pub_qos())
            self.create_subscription(ifc.GRID_STATE.msg_type, ifc.GRID_STATE.name, self.on_state,
                                     ifc.GRID_STATE.sub_qos())
            self.create_subscription(ifc.MOVE_DONE.msg_type, ifc.MOVE_DONE.name, self.on_done, ifc.MOVE_DONE.sub_qos())
            self.state, self.states, self.done = None, 0, None
            self.waiting = None        # (move count when sent, time sent, states seen when done)
            self.create_timer(0.02, self.tick)
            self.get_logger().info("stand-in agent: the planner's moves")

        def on_state(self, msg):
            self.state, self.states = np.frombuffer(bytes(msg.data), np.uint8), self.states + 1

        def on_done(self, msg):
            self.done = msg.data

        def tick(self):
            if self.state is None or self.done is None:
                return
            if self.waiting is not None:
                count, sent, seen = self.waiting
                if self.done > count:
                    if seen is None:
                        self.waiting = (count, sent, self.states)
                    elif self.states >= seen + 2:   # a frame taken after the robot stopped
                        self.waiting = None
                elif time.monotonic() - sent > 10.0:
                    self.waiting = None             # the move was refused: try again
                return
            agent, obstacles = spec.decode(self.state)
            if agent is None or spec.is_goal(agent) or agent in obstacles:
                return
            try:
                action = plan(spec, agent, obstacles).actions[0]
            except LayoutError:
                return
            self.pub.publish(UInt8(data=int(action)))
            self.waiting = (self.done, time.monotonic(), None)

    return run(StandIn)


if __name__ == "__main__" and "--stand-in-agent" in sys.argv:
    raise SystemExit(stand_in_agent())
