"""/diagnostics: each node's health as a DiagnosticStatus with its key values.

The helper (gridnav_core.diagnostics, pure) and its message plumbing (gridnav_core.node) are
checked in-process; then every node as a process must report under its own name, with the
keys it promises and values that follow what it did (the bridge's moves after one action,
perception's rejected frames by kind, the sim's episode, the agent's time from state to
action). The camera's report is checked in test_camera_node.
"""

import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from sensor_msgs.msg import Image
from std_msgs.msg import UInt8, UInt32

from gridnav_core import diagnostics, image as image_codec, interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_core.node import ParameterError, diagnostics_message, publish_diagnostics, read_diagnostics
from gridnav_firebird.emulator import RecordingFirmware
from gridnav_sim.render import ArenaRenderer
from launch_harness import NodeProcess, unique_domain_id

SPEC = GridSpec.from_config()
FAST = 0.2   # s: the report period the process tests ask for


# ------------------------------------------------------------------ the helper
def test_a_status_carries_its_values_as_text_in_order():
    s = diagnostics.status("bridge", diagnostics.WARN, "estop",
                           {"connected": True, "moves": 3, "fps": 14.98765, "last": None, "ratio": 2.0},
                           hardware_id="/dev/ttyUSB0")
    assert s.values == (("connected", "true"), ("moves", "3"), ("fps", "14.988"), ("last", "none"), ("ratio", "2"))
    assert s.value("fps") == "14.988" and s.hardware_id == "/dev/ttyUSB0"
    with pytest.raises(KeyError, match="bridge reports no 'speed'; it has connected, moves"):
        s.value("speed")
    assert diagnostics.text(-0.0001) == "0" and diagnostics.text(float("nan")) == "nan"
    assert diagnostics.worst() == diagnostics.OK
    assert diagnostics.worst(diagnostics.OK, diagnostics.ERROR, diagnostics.WARN) == diagnostics.ERROR


def test_a_bad_status_is_refused_by_name():
    with pytest.raises(ValueError, match="needs a name"):
        diagnostics.status("", diagnostics.OK, "x")
    with pytest.raises(ValueError, match=r"level must be one of \[0, 1, 2, 3\] \(OK, WARN, ERROR, STALE\), got 7"):
        diagnostics.status("x", 7, "x")


def test_the_rate_meter_counts_per_second_between_reports():
    now = [10.0]
    meter = diagnostics.RateMeter(clock=lambda: now[0])
    now[0] = 12.0
    assert meter.rate(30) == 15.0
    now[0] = 12.5
    assert meter.rate(35) == 10.0
    assert meter.rate(35) == 0.0   # no time passed: no rate, and no division by zero


def test_statuses_round_trip_through_a_diagnostic_array():
    statuses = [diagnostics.status("a", diagnostics.ERROR, "down", {"k": 1}, "hw"),
                diagnostics.status("b", diagnostics.OK, "fine")]
    msg = diagnostics_message(statuses)
    assert msg.status[0].level == bytes([diagnostics.ERROR]) and msg.status[0].values[0].key == "k"
    assert read_diagnostics(msg) == statuses


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=unique_domain_id())
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_a_period_of_0_publishes_nothing_and_a_bad_one_is_named(context):
    node = rclpy.create_node("diag_check", context=context)
    try:
        assert publish_diagnostics(node, 0.0, lambda: None) is None
        assert not [p for p in node.publishers if p.topic_name == "/diagnostics"]
        with pytest.raises(ParameterError, match="diag_check: diagnostics_period_s must be 0 .off. or a positive"):
            publish_diagnostics(node, -1.0, lambda: None)
        publisher = publish_diagnostics(node, 1.0, lambda: diagnostics.status("diag_check", diagnostics.OK, "ok"))
        assert publisher.topic_name == "/diagnostics"
    finally:
        node.destroy_node()


# ------------------------------------------------------------------ the nodes
def report(probe, name, predicate=lambda values: True, timeout=20.0):
    """The first status of node ``name`` on /diagnostics whose values (a dict) satisfy ``predicate``."""
    found = []

    def match(msg):
        found[:] = [s for s in read_diagnostics(msg) if s.name == name and predicate(dict(s.values))]
        return bool(found)
    probe.wait_for("/diagnostics", match, timeout=timeout)
    return found[0]


def has(status, *keys):
    missing = set(keys) - {k for k, _ in status.values}
    assert not missing, f"{status.name} reports no {sorted(missing)}: {status.values}"


@pytest.mark.ros
def test_the_bridge_reports_its_port_moves_and_last_byte(probe, domain_id):
    robot = RecordingFirmware()
    probe.subscribe(ifc.DIAGNOSTICS)
    probe.subscribe(ifc.MOVE_DONE)
    params = dict(port=robot.device_path, turn_time_per_45deg=0.05, drive_time_per_cell=0.1, pause_after_turn=0.0,
                  cmd_timeout=30.0, diagnostics_period_s=FAST)
    bridge = NodeProcess("firebird_bridge", domain_id=domain_id, params=params)
    try:
        first = report(probe, "firebird_bridge", lambda v: v["connected"] == "true")
        has(first, "port", "baud", "connected", "status", "moves", "errors", "last byte", "estop")
        assert first.level == diagnostics.OK and first.hardware_id == robot.device_path
        assert (first.value("port"), first.value("moves"), first.value("estop")) == (robot.device_path, "0", "false")
        assert first.value("last byte") == "stop b'5'"   # sent at start-up
        action = probe.publisher(ifc.ACTION)
        probe.wait_for_subscriber(action, timeout=15)
        action.publish(UInt8(data=2))   # east
        probe.wait_for("/move_done", lambda m: m.data == 1, timeout=15)
        after = report(probe, "firebird_bridge", lambda v: v["moves"] == "1")
        assert after.value("last byte") == "stop b'5'" and after.value("errors") == "0"
        assert after.value("status") == "idle" and after.message == "idle"
    finally:
        bridge.stop()
        robot.close()


@pytest.mark.ros
def test_the_bridge_without_its_port_reports_an_error(probe, domain_id, tmp_path):
    probe.subscribe(ifc.DIAGNOSTICS)
    bridge = NodeProcess("firebird_bridge", domain_id=domain_id,
                         params=dict(port=str(tmp_path / "ttyUSB9"), reconnect_period=0.2, diagnostics_period_s=FAST))
    try:
        status = report(probe, "firebird_bridge", lambda v: int(v["errors"]) >= 2)
        assert status.level == diagnostics.ERROR and status.message == f"not connected to {tmp_path / 'ttyUSB9'}"
        assert status.value("connected") == "false" and status.value("status") == "disconnected"
    finally:
        bridge.stop()


@pytest.mark.ros
def test_the_sim_reports_its_mode_world_episode_and_moves(probe, domain_id):
    probe.subscribe(ifc.DIAGNOSTICS)
    probe.subscribe(ifc.MOVE_DONE)
    sim = NodeProcess("sim", domain_id=domain_id,
                      params=dict(mode="direct", scenario="fixed-fixed", obstacles=0, move_duration=0.0,
                                  camera_rate=5.0, auto_reset=False, diagnostics_period_s=FAST))
    try:
        first = report(probe, "sim", lambda v: float(v["fps"]) > 0)
        has(first, "mode", "world", "scenario", "episode", "moves", "episodes finished", "fps", "moves done")
        assert (first.value("mode"), first.value("world"), first.value("episode"), first.value("moves")) == \
            ("direct", "grid", "1", "0")
        assert first.level == diagnostics.OK
        action = probe.publisher(ifc.ACTION)
        probe.wait_for_subscriber(action, timeout=15)
        probe.wait_for("/move_done", lambda m: m.data == 0, timeout=15)
        action.publish(UInt8(data=6))   # west: with no obstacles a free cell, or the wall (a bump is a move too)
        probe.wait_for("/move_done", lambda m: m.data == 1, timeout=15)
        after = report(probe, "sim", lambda v: v["moves done"] == "1")
        assert after.value("moves") == "1" and after.value("episode") == "1"
    finally:
        sim.stop()


@pytest.mark.ros
def test_perception_reports_frames_and_rejected_frames_by_kind(probe, domain_id):
    probe.subscribe(ifc.DIAGNOSTICS)
    probe.subscribe(ifc.GRID_STATE)
    perception = NodeProcess("perception", domain_id=domain_id, params={"diagnostics_period_s": FAST})
    try:
        idle = report(probe, "perception")
        has(idle, "fps", "frames", "published", "robot not found", "rejected", "debug images")
        assert idle.level == diagnostics.WARN and idle.message == "no frames on /camera/image_raw"
        images = probe.publisher(ifc.CAMERA_IMAGE)
        probe.wait_for_subscriber(images, timeout=15)
        mono = Image(height=512, width=640, encoding="mono8", step=640, data=bytes(640 * 512))
        good = image_codec.fill(Image(), ArenaRenderer(SPEC).render_cell((4, 4), 0.0, [(2, 2)]), "rgb8")
        # Perception reads keep-last-1: a frame sent right behind another can replace it unread. So one
        # kind at a time, each sent until perception has reported it: the bad frame, then the good one.
        deadline = time.monotonic() + 30
        while True:
            images.publish(mono)
            try:
                report(probe, "perception", lambda v: int(v.get("rejected encoding", 0)) >= 1, timeout=0.5)
                break
            except TimeoutError:
                assert time.monotonic() < deadline, perception.output()[-2000:]
        since = time.monotonic()
        while True:
            images.publish(good)
            try:
                probe.wait_for("/grid_state", timeout=0.5, since=since)
                break
            except TimeoutError:
                assert time.monotonic() < deadline, perception.output()[-2000:]
        status = report(probe, "perception", lambda v: int(v.get("published", 0)) >= 1, timeout=10.0)
        assert int(status.value("frames")) >= 2
        assert int(status.value("rejected")) == int(status.value("rejected encoding")) >= 1
    finally:
        perception.stop()


@pytest.mark.ros
def test_the_agent_reports_its_mode_episode_and_time_from_state_to_action(probe, domain_id, tmp_path):
    probe.subscribe(ifc.DIAGNOSTICS)
    probe.subscribe(ifc.ACTION)
    agent = NodeProcess("agent", domain_id=domain_id,
                        params={"mode": "train", "run_dir": str(tmp_path), "diagnostics_period_s": FAST})
    try:
        first = report(probe, "agent", timeout=60)   # torch loads slowly on a busy machine
        has(first, "mode", "episode", "actions", "state to action ms", "learning", "epsilon")
        assert (first.value("mode"), first.value("actions"), first.value("state to action ms")) == ("train", "0",
                                                                                                    "none")
        states, done = probe.publisher(ifc.GRID_STATE), probe.publisher(ifc.MOVE_DONE)
        probe.wait_for_subscriber(states, timeout=15)
        probe.wait_for_subscriber(done, timeout=15)
        done.publish(UInt32(data=0))
        deadline = time.monotonic() + 20
        while not probe.messages("/action"):   # states, as a camera sends them, until the agent acts
            assert time.monotonic() < deadline, agent.output()[-2000:]
            states.publish(ifc.state_message(SPEC.encode((5, 5), [(2, 2)], dtype=np.uint8), SPEC.rows, SPEC.cols,
                                             SPEC.bits_per_cell))
            time.sleep(0.05)
        status = report(probe, "agent", lambda v: v["actions"] == "1" and v["state to action ms"] != "none")
        assert 0 <= float(status.value("state to action ms")) < 1000
        assert status.level == diagnostics.OK and status.value("learning") == "true"
    finally:
        agent.stop()
