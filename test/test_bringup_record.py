"""bringup's options beyond the sim graph: --record DIR, --foxglove [PORT], --camera SOURCE --port PORT.

- The real-robot graph (no sim): a video rendered by the simulator plays as the camera, a
  pseudo-terminal (the Firebird firmware emulator) is the robot's serial port; the motor bytes
  must arrive on it and the agent's episodes on /agent/episode end the run (--episodes).
- A session recorded with --record plays back with `ros2 bag play` (test_long/test_record_replay.py,
  a long check run by ``make test-long``):
  /camera/image_raw and /move_done replayed into perception and an agent in infer mode give
  the recorded /action sequence again, and the bag holds what was published, checked against
  what the publishers themselves say (the bridge's and sim's and agent's log lines, the agent's
  diagnostics, and the sim's pose, published once per camera frame right after it).
"""

import json
import os
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml

from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core import interfaces as ifc
from gridnav_core.gridworld import GridSpec
from launch_harness import NodeProcess

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parent.parent
SPEC = GridSpec.from_config()
SCALE = 4.0
SHIM = {"ROS2_LITE_NO_DEFER": "1"}   # the repository's ros2 bag, even where a real ROS 2 is sourced


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("policy")
    t = Trainer(RunSettings(scenario="dynamic-dynamic", obstacles=3, episodes=300, preset="fast", eval_every=0,
                            test_episodes=50, run_dir=str(run), tensorboard=False))
    while not t.done:
        t.train_for(5)
    return t.finish()


def bringup_file(tmp_path, **sim):
    data = yaml.safe_load((REPO / "config" / "bringup.yaml").read_text())
    for entry in data["nodes"]:
        if entry["name"] == "sim":
            entry["parameters"].update(sim)
    path = tmp_path / "bringup.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def plan(tmp_path, *argv):
    from gridnav_bringup.bringup import load_file, parse_args, plan_graph
    args = parse_args(["--config", str(bringup_file(tmp_path)), "--policy", str(tmp_path / "p.pt"), *argv])
    nodes, settings = plan_graph(args, load_file(args)[1], Path(args.config), tmp_path)
    return {n["name"]: n for n in nodes}, settings


# ------------------------------------------------------------------ planning, no processes
def test_the_options_plan_the_recorder_the_live_view_and_the_real_robot_graph(tmp_path):
    (tmp_path / "p.pt").write_bytes(b"")
    nodes, _ = plan(tmp_path)
    assert list(nodes) == ["sim", "perception", "agent", "firebird_bridge"]   # the default graph as before
    nodes, settings = plan(tmp_path, "--record", "bag", "--foxglove")
    assert list(nodes) == ["recorder", "sim", "perception", "agent", "firebird_bridge", "viz"]
    assert nodes["recorder"]["argv"][1:] == ["bag", "record", "-o", str(tmp_path / "bag"), "-a"]
    assert Path(nodes["recorder"]["argv"][0]).name == "ros2" and settings["record_dir"] == str(tmp_path / "bag")
    assert "foxglove_port" not in nodes["viz"]["parameters"]   # the viz node's own default
    nodes, _ = plan(tmp_path, "--foxglove", "9100", "--mode", "direct")
    assert nodes["viz"]["parameters"]["foxglove_port"] == 9100 and "firebird_bridge" not in nodes
    video = tmp_path / "arena.avi"
    video.write_bytes(b"")
    master, slave = os.openpty()
    port = os.ttyname(slave)
    try:
        nodes, settings = plan(tmp_path, "--camera", "arena.avi", "--port", port, "--time-scale", "2")
    finally:
        os.close(master)
        os.close(slave)
    assert list(nodes) == ["camera", "perception", "agent", "firebird_bridge"]   # no sim
    assert nodes["camera"]["parameters"]["source"] == str(video)
    assert nodes["firebird_bridge"]["parameters"]["port"] == port
    assert nodes["firebird_bridge"]["parameters"]["drive_time_per_cell"] == pytest.approx(1.248 / 2)


@pytest.mark.parametrize("argv, line", [
    (["--camera", "missing.avi", "--port", "/dev/null"], r"--camera: source \S+missing.avi: no such file"),
    (["--camera", "/dev/video77", "--port", "/dev/null"], r"camera /dev/video77 does not exist \(unplugged\?"),
    (["--camera", "arena.avi", "--port", "/dev/ttyUSB77"], r"serial port /dev/ttyUSB77 does not exist \(is the "),
    (["--camera", "arena.avi"], r"--camera needs --port, the robot's serial port"),
    (["--port", "/dev/ttyUSB0"], r"--port is the real robot's serial port and goes with --camera"),
    (["--record", "full"], r"--record full: the folder is not empty; give a new one"),
    (["--foxglove", "70000"], r"--foxglove PORT must be a TCP port 1..65535 or -1"),
])
def test_a_user_mistake_is_one_line_and_exit_2(tmp_path, domain_id, argv, line):
    (tmp_path / "arena.avi").write_bytes(b"")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    (tmp_path / "p.pt").write_bytes(b"")
    bringup = NodeProcess("bringup", "--policy", "p.pt", *argv, domain_id=domain_id, cwd=tmp_path)
    assert bringup.proc.wait(60) == 2
    errors = [x for x in bringup.output().splitlines() if "error" in x]
    assert len(errors) == 1 and re.search(line, errors[0]), bringup.output()
    assert "Traceback" not in bringup.output() and "started" not in bringup.output()


# ------------------------------------------------------------------ the real-robot graph
START, GOAL, OBSTACLES = (1, 4), (0, 4), [(4, 6), (5, 1), (3, 2)]


def render_video(path: Path, rate: float) -> None:
    """The robot on START for 1.6 s, then on the end line for 0.6 s, as the sim's camera draws them:
    an episode every loop of the file, whatever the robot does."""
    from gridnav_sim.render import ArenaRenderer
    renderer = ArenaRenderer(SPEC)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), rate, (640, 512))
    assert writer.isOpened(), "OpenCV cannot write MJPG video here"
    start = np.ascontiguousarray(renderer.render_cell(START, 0.0, OBSTACLES)[:, :, ::-1])
    goal = np.ascontiguousarray(renderer.render_cell(GOAL, 0.0, OBSTACLES)[:, :, ::-1])
    for frame in [start] * int(1.6 * rate) + [goal] * int(0.6 * rate):
        writer.write(frame)
    writer.release()


def drive_real_robot_graph(policy, tmp_path, domain_id, *options):
    """bringup --camera on a rendered video and --port on an emulated robot, 2 episodes; it must
    exit 0. The video, the robot's port, bringup's output and the robot's commands."""
    from gridnav_firebird.emulator import RecordingFirmware
    video = tmp_path / "arena.avi"
    render_video(video, 15.0)
    with RecordingFirmware() as robot:
        bringup = NodeProcess("bringup", "--camera", str(video), "--port", robot.device_path, "--episodes", "2",
                              "--time-scale", str(SCALE), "--policy", str(policy), *options,
                              "--domain-id", str(domain_id), domain_id=domain_id, cwd=tmp_path)
        try:
            assert bringup.proc.wait(150) == 0, bringup.output()[-4000:]
        finally:
            bringup.kill()
        commands = [c for _, c in robot.snapshot()]
    return video, robot.device_path, bringup.output(), commands


def test_the_real_robot_graph_drives_the_serial_port_and_counts_the_agents_episodes(policy, tmp_path, domain_id,
                                                                                   probe):
    probe.subscribe(ifc.AGENT_EPISODE)
    video, port, text, commands = drive_real_robot_graph(policy, tmp_path, domain_id, "--foxglove", "-1")
    assert "started sim" not in text and re.search(rf"started camera .*source:={re.escape(str(video))}", text)
    assert re.search(rf"started firebird_bridge .*port:={re.escape(port)}", text)
    # The motor bytes reached the robot's port: drives, each move ended by a stop, the parting stop last.
    moves = re.findall(r"\[firebird_bridge\].*move (\d+): action (\d)", text)
    assert len(moves) >= 2 and commands.count("forward") >= len(moves) - 1, (moves, commands)
    assert commands[-1] == "stop"
    # The episodes came from the agent: bringup printed them, and they are on /agent/episode.
    outcomes = re.findall(r"\[bringup\] episode (\d+)/2: (\w+) after (\d+) moves", text)
    assert len(outcomes) == 2 and all(o == "success" for _, o, _ in outcomes), outcomes
    said = re.findall(r"\[agent\] .*episode (\d+): (\w+) after (\d+) moves", text)
    assert said[:2] == outcomes, (said, outcomes)
    # The probe, a reader of its own, may have found the agent after its first episode ended
    # (a volatile topic, discovery takes up to a few seconds): what it got is what bringup printed.
    records = [json.loads(m.data) for m in probe.wait_for_count("/agent/episode", 1, timeout=10)]
    assert all((str(r["episode"]), r["outcome"], str(r["steps"])) in said for r in records), (records, said)
    assert "[bringup] 2 episodes: 2 success, 0 collision, 0 timeout" in text
    assert re.search(r"\[viz\] .*Foxglove at ws://127.0.0.1:\d+", text)
    assert "exit statuses: camera 0, perception 0, agent 0, firebird_bridge 0, viz 0" in text
    # Both drivers are managed nodes: configured, then activated by bringup, and deactivated on the way out.
    assert "[bringup] configured, then activated: camera, firebird_bridge" in text
    assert re.search(r"\[firebird_bridge\].*deactivated: stop sent", text)


def test_the_real_robot_graph_composed_drives_the_serial_port(policy, tmp_path, domain_id):
    """--camera --compose: camera, perception and the agent in one container process."""
    video, _, text, commands = drive_real_robot_graph(policy, tmp_path, domain_id, "--compose")
    assert re.search(r"started camera \(pid \d+\): container camera perception agent ", text)
    assert re.search(rf"camera\.source:={re.escape(str(video))}", text)
    assert "camera.autostart:=False" in text   # the lifecycle camera in the container, driven by bringup
    assert "[bringup] configured, then activated: camera, firebird_bridge" in text
    assert not re.search(r"started (perception|agent) ", text)
    moves = re.findall(r"\[firebird_bridge\].*move (\d+): action (\d)", text)
    assert len(moves) >= 2 and commands[-1] == "stop", (moves, commands)
    outcomes = re.findall(r"\[bringup\] episode (\d+)/2: (\w+) after (\d+) moves", text)
    assert len(outcomes) == 2 and all(o == "success" for _, o, _ in outcomes), outcomes
    assert "exit statuses: camera 0, firebird_bridge 0" in text


# ------------------------------------------------------------------ record and replay
def bag_messages(folder: Path) -> dict[str, list[tuple[int, object]]]:
    import importlib

    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    types = {}
    out: dict[str, list] = {}
    for path in sorted(folder.glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1])):
        with open(path, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
                if channel.topic not in types:
                    pkg, _, name = schema.name.split("/")
                    types[channel.topic] = getattr(importlib.import_module(f"{pkg}.msg"), name)
                out.setdefault(channel.topic, []).append(
                    (message.publish_time, deserialize_message(message.data, types[channel.topic])))
    return out


def seed_with_a_short_path():
    from gridnav_sim.layouts import LayoutSampler
    from gridnav_sim.planner import plan as plan_path
    for seed in range(100):
        agents, masks = LayoutSampler(SPEC, "dynamic-dynamic", 3, 0, seed).sample(1)
        obs = [SPEC.cell(i) for i in masks[0].nonzero()[0]]
        if 3 <= len(plan_path(SPEC, SPEC.cell(agents[0]), obs).actions) <= 5:
            return seed
    raise AssertionError("no seed with a short path")
