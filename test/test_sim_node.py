"""The sim node as ``ros2 run gridnav_sim sim`` starts it, against the test's probe node.

Direct mode: frames at the camera rate, ground truth that matches the frame,
actions moving the robot, episodes for collision, goal and timeout, /reset,
refused actions. Serial mode: the probe opens the published pseudo-terminal
with pyserial like the bridge would, writes '8' then '5', and the robot moves
about a cell. Every node is stopped with SIGINT and must exit 0.
"""

import json
import math
import os
import time

import numpy as np
import pytest
import serial
from geometry_msgs.msg import Pose2D
from sensor_msgs.msg import Image
from std_msgs.msg import String, UInt8, UInt8MultiArray, UInt32
from std_srvs.srv import Trigger

from gridnav_perception.extractor import GridExtractor
from gridnav_core import image as image_codec
from gridnav_sim.layouts import LayoutSampler
from gridnav_core.gridworld import GridSpec
from gridnav_sim.scene import overhead_renderer
from gridnav_sim.planner import plan
from gridnav_sim.physical.robot import RobotGeometry
from gridnav_core import interfaces as ifc
from launch_harness import NodeProcess

pytestmark = pytest.mark.ros

SPEC = GridSpec.from_config()
N, NE, E, SE, S, SW, W, NW = range(8)
DRIVE = RobotGeometry.from_config().drive_time_per_cell(0.25)


def find_layout(obstacles=4):
    """A fixed-fixed layout seed whose start has a free column up to the goal line (and free
    columns beside it), an obstacle next to it, and a free cell east or west of it."""
    for seed in range(2000):
        sampler = LayoutSampler(SPEC, "fixed-fixed", obstacles, layout_seed=seed)
        agents, masks = sampler.sample(1)
        (r, c), obs = SPEC.cell(agents[0]), {SPEC.cell(i) for i in np.flatnonzero(masks[0])}
        if r < 3 or any((rr, cc) in obs for rr in range(r) for cc in (c - 1, c, c + 1)):
            continue
        hits = [a for a in range(8) if SPEC.transition((r, c), obs, a).collision]
        side = [a for a in (E, W) if not SPEC.transition((r, c), obs, a).bumped
                and not SPEC.transition((r, c), obs, a).terminated]
        if hits and side:
            return seed, (r, c), sorted(obs), hits[0], side[0]
    raise AssertionError("no suitable layout seed")


LAYOUT_SEED, START, OBSTACLES, HIT, SIDE = find_layout()
BASE = dict(scenario="fixed-fixed", obstacles=4, layout_seed=LAYOUT_SEED, log_throttle_s=0.3)


def state_of(msg):
    return np.frombuffer(bytes(msg.data), dtype=np.uint8)


def centre(cell):
    return cell[1] + 0.5, cell[0] + 0.5


def episodes(probe):
    return [json.loads(m.data) for m in probe.messages("/sim/episode")]


def wait_episode(probe, number, timeout=10.0):
    return json.loads(probe.wait_for("/sim/episode", lambda m: json.loads(m.data)["episode"] == number,
                                     timeout=timeout).data)


def wait_pose(probe, x, y, tol=1e-6, timeout=5.0, since=None):
    return probe.wait_for("/sim/pose", lambda m: abs(m.x - x) <= tol and abs(m.y - y) <= tol,
                          timeout=timeout, since=since)


def play(probe, action, actions):
    """Publish each action once the previous move is done (/move_done counts up)."""
    count = probe.messages("/move_done")[-1].data
    for k, a in enumerate(actions):
        action.publish(UInt8(data=int(a)))
        probe.wait_for("/move_done", lambda m, n=count + k + 1: m.data == n)


@pytest.fixture
def direct(probe, domain_id):
    node = NodeProcess("sim", domain_id=domain_id,
                       params=dict(BASE, mode="direct", camera_rate=20.0, move_duration=0.1, auto_reset=False))
    try:
        probe.subscribe(ifc.CAMERA_IMAGE, keep=100)
        for topic, kind in (("/sim/pose", Pose2D), ("/sim/grid_state", UInt8MultiArray)):
            probe.subscribe(topic, kind)
        probe.subscribe(ifc.SIM_EPISODE)
        probe.subscribe(ifc.MOVE_DONE)
        action = probe.publisher(ifc.ACTION)
        probe.wait_for_subscriber(action, timeout=15)
        yield node, action
    finally:
        node.stop()   # SIGINT; asserts exit status 0


def test_direct_mode(direct, probe):
    node, action = direct
    # --- frames at about the camera rate, ground truth that matches them
    probe.wait_for("/camera/image_raw", timeout=10)
    probe.clear("/camera/image_raw")
    frames = probe.wait_for_count("/camera/image_raw", 40, timeout=30)[:40]
    # The camera timer's rate, read off the frames' own stamps (not off when they arrived): never
    # faster than 20 Hz; late now and then on a loaded machine, not by a whole second.
    stamps = [f.header.stamp.sec + f.header.stamp.nanosec * 1e-9 for f in frames]
    gaps = np.diff(stamps)
    assert np.mean(gaps) >= 0.9 / 20 and np.median(gaps) <= 0.25, gaps
    frame = frames[-1]
    assert (frame.encoding, frame.width, frame.height) == ("bgr8", 640, 512)
    expected = SPEC.encode(START, OBSTACLES, np.uint8)
    truth = probe.wait_for("/sim/grid_state")
    assert np.array_equal(state_of(truth), expected)
    assert [(d.label, d.size) for d in truth.layout.dim] == [("rows", 8), ("cols", 10), ("bits", 3)]
    pose = probe.wait_for("/sim/pose")
    assert (pose.x, pose.y, pose.theta) == (*centre(START), 0.0)
    seen = GridExtractor().extract(image_codec.to_bgr(frame))
    assert seen is not None and np.array_equal(seen.state, expected)
    probe.unsubscribe("/camera/image_raw")            # the frames are checked; the rest is about moves
    # its own camera's K and D go out beside the frames once someone reads them
    probe.subscribe(ifc.CAMERA_INFO)
    info = probe.wait_for("/camera/camera_info", timeout=10)
    own = overhead_renderer(SPEC).camera.camera_info()
    assert (info.width, info.height, info.distortion_model) == (640, 512, "plumb_bob")
    assert list(info.k) == own["camera_matrix"]["data"] and list(info.d) == own["distortion_coefficients"]["data"]
    assert probe.wait_for("/move_done").data == 0         # latched baseline

    # --- an action moves the robot one cell, animated, then /move_done
    r, c = START
    t0 = time.monotonic()
    action.publish(UInt8(data=N))
    probe.wait_for("/sim/pose", lambda m: r - 0.5 < m.y < r + 0.5 and m.x == c + 0.5, since=t0)  # on its way
    assert probe.wait_for("/move_done", lambda m: m.data == 1, since=t0).data == 1
    wait_pose(probe, c + 0.5, r - 0.5, since=t0)
    probe.wait_for("/sim/grid_state", lambda m: np.array_equal(
        state_of(m), SPEC.encode((r - 1, c), OBSTACLES, np.uint8)), since=t0)

    # --- bad and untimely actions are refused; the node keeps going
    action.publish(UInt8(data=9))
    node.wait_for_output(r"refused action 9: out of range, headings are 0\.\.7 \(N, NE, E, SE, S, SW, W, NW\)")
    started = time.monotonic()
    for _ in range(30):                             # a flood is logged now and then, not 30 times
        action.publish(UInt8(data=200))
    flood_s = time.monotonic() - started
    action.publish(UInt8(data=N))                   # behind the flood in the same queue: when its move
    action.publish(UInt8(data=S))                   # is done, the flood has been read; S comes mid-move
    probe.wait_for("/move_done", lambda m: m.data == 2)
    node.wait_for_output(r"refused action 4: a move is in progress")    # refused, so never played
    # At most one "out of range" line per log_throttle_s (0.3 s) for the whole flood; which
    # lines a window lets through is the throttle's own test (test_core_node).
    logged = node.output().count("refused action 200") + node.output().count("refused action 9")
    assert 1 <= logged <= 2 + (time.monotonic() - started) / 0.3, (logged, flood_s)
    assert node.alive()

    # --- /reset: the same layout again (fixed-fixed), the robot back on its start
    t0 = time.monotonic()
    reply = probe.call(ifc.RESET)
    layout = json.loads(reply.message)
    assert reply.success and layout["episode"] == 2 and layout["start"] == list(START)
    assert layout["obstacles"] == [list(o) for o in OBSTACLES]
    wait_pose(probe, *centre(START), since=t0)

    # --- collision: the episode is published, the robot shown on the obstacle it hit
    t0 = time.monotonic()
    action.publish(UInt8(data=HIT))
    record = wait_episode(probe, 2)
    hit = SPEC.transition(START, set(OBSTACLES), HIT).agent
    assert record["outcome"] == "collision" and record["moves"] == 1 and record["hit"] == list(hit)
    assert record["start"] == list(START) and record["mode"] == "direct" and record["world"] == "grid"
    assert record["optimal_cost"] == pytest.approx(plan(SPEC, START, OBSTACLES).cost)
    probe.wait_for("/sim/grid_state", lambda m: np.array_equal(
        state_of(m), SPEC.encode(hit, OBSTACLES, np.uint8)), since=t0)
    action.publish(UInt8(data=N))
    node.wait_for_output(r"refused action 0: episode 2 is over")
    assert [e["episode"] for e in episodes(probe)] == [2]    # episode 1 was reset, not finished

    # --- goal: the planner's path succeeds at the optimal cost
    probe.call(ifc.RESET)
    best = plan(SPEC, START, OBSTACLES)
    play(probe, action, best.actions)
    record = wait_episode(probe, 3)
    assert record["outcome"] == "success" and record["moves"] == len(best.actions)
    assert record["cost"] == pytest.approx(best.cost) == pytest.approx(record["optimal_cost"])

    # --- timeout: back and forth for max_steps moves
    probe.call(ifc.RESET)
    play(probe, action, [SIDE if k % 2 == 0 else (SIDE + 4) % 8 for k in range(SPEC.max_steps)])
    record = wait_episode(probe, 4)
    assert record["outcome"] == "timeout" and record["moves"] == SPEC.max_steps
    assert record["path_length_cells"] == pytest.approx(SPEC.max_steps)


def serial_node(probe, domain_id, **params):
    node = NodeProcess("sim", domain_id=domain_id, params=dict(BASE, mode="serial", camera_rate=15.0, **params))
    path = node.wait_for_output(r"serial port: (/dev/pts/\d+)").group(1)
    probe.subscribe(ifc.SIM_SERIAL_PORT)
    probe.subscribe(ifc.SIM_POSE)
    probe.subscribe(ifc.SIM_EPISODE)
    assert probe.wait_for("/sim/serial_port", timeout=15).data == path
    return node, path


def drive(port, seconds):
    """'8', wait, '5', as the bridge plays a drive; the firmware's echo of both, and how long the
    drive really was between the two writes (a loaded machine may sleep longer than asked)."""
    port.write(b"8")
    t8 = time.monotonic()
    time.sleep(seconds)
    port.write(b"5")
    held = time.monotonic() - t8
    return port.read(2), held          # read(2) waits for both echoes (up to the port's timeout)


def at_rest(probe, since, timeout=10.0):
    """The first /sim/pose after ``since`` that repeats the one before it: the robot has stopped."""
    deadline = time.monotonic() + timeout
    previous = None
    while True:
        pose = probe.wait_for("/sim/pose", since=since, timeout=max(0.1, deadline - time.monotonic()))
        if previous is not None and (pose.x, pose.y, pose.theta) == (previous.x, previous.y, previous.theta):
            return pose
        previous, since = pose, time.monotonic()


def test_serial_mode_a_forward_byte_moves_the_robot_one_cell(probe, domain_id):
    node, path = serial_node(probe, domain_id, world="grid", auto_reset=False)
    try:
        wait_pose(probe, *centre(START), timeout=10)
        with serial.Serial(path, 9600, timeout=0.5) as port:
            t0 = time.monotonic()
            echo, _ = drive(port, DRIVE)
            assert echo == b"85"                                # the firmware echoes every byte
            r, c = START
            # the ideal robot snaps to the cell centre at the stop; the byte timing itself is within 10 ms
            wait_pose(probe, c + 0.5, r - 0.5, since=t0)
            # an unknown byte (the buzzer) is ignored by the firmware, and moves nothing: its echo says
            # the sim has read it, and the frames after that still show the robot where it was
            port.write(b"7")
            assert port.read(1) == b"7"
            echoed = time.monotonic()
            for _ in range(3):
                last = probe.wait_for("/sim/pose", since=echoed, timeout=5)
                assert (last.x, last.y) == (c + 0.5, r - 0.5)
                echoed = time.monotonic()
        node.stop()
        assert f"closed serial port {path}" in node.output()
        assert not os.path.exists(path)          # both ends closed: the pseudo-terminal is gone
    finally:
        node.kill()


def test_serial_mode_physical_world_faster_than_real_time(probe, domain_id):
    scale = 2.0
    node, path = serial_node(probe, domain_id, world="physical", time_scale=scale, auto_reset=True,
                             reset_pause=0.6, seed=3)
    try:
        first = probe.wait_for("/sim/pose", timeout=10)
        assert math.floor(first.x) == START[1] and math.floor(first.y) == START[0]   # placed, not exactly
        with serial.Serial(path, 9600, timeout=0.5) as port:
            t0 = time.monotonic()
            _, held = drive(port, DRIVE / scale)
            moved = at_rest(probe, since=t0 + held)                   # the wheels have braked
            # About a cell for a drive of one cell's time (noise, slip and spin-up make it not exactly
            # one), scaled by how long the drive really was.
            distance = math.hypot(moved.x - first.x, moved.y - first.y) / (held * scale / DRIVE)
            assert 0.8 < distance < 1.1, (distance, held)
            assert moved.y < first.y - 0.8                            # northwards
            # drive on until the centre crosses the end line: success, then a new episode by itself
            port.write(b"8")
            record = wait_episode(probe, 1, timeout=START[0] * DRIVE / scale + 5)
            port.write(b"5")
            assert record["outcome"] == "success" and record["world"] == "physical" and record["mode"] == "serial"
            assert record["moves"] == 2 and record["final_cell"][0] == 0
            assert record["path_length_cells"] == pytest.approx(first.y - 1.0, abs=0.1)
            t_end = time.monotonic()
            back = probe.wait_for("/sim/pose", lambda m: m.y > START[0], since=t_end, timeout=5)
            assert math.floor(back.x) == START[1] and math.floor(back.y) == START[0]
            node.wait_for_output(r"episode 2: start")
    finally:
        node.stop()


def test_bad_parameters_stop_the_node_with_a_named_error(domain_id):
    node = NodeProcess("sim", domain_id=domain_id, params={"mode": "wireless"})
    node.proc.wait(15)
    assert node.stop(expect=2) == 2
    assert "error: sim: mode must be one of direct, serial, got 'wireless'" in node.output()
