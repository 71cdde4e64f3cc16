"""The camera node as ``ros2 run gridnav_perception camera`` starts it, on its own domain.

A short video rendered by the simulator (MJPG in AVI) is played into the perception node,
which must read the rendered layout from it, both nodes given one camera_info file (the
camera publishes it, perception reads it); a camera that is not there is named once,
retried, and the node stops cleanly; a file that is not there stops it at start-up.
"""

import re
import time

import cv2
import numpy as np
import pytest

from lifecycle_msgs.msg import Transition

from gridnav_core import camera_info, diagnostics, interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_core.node import read_diagnostics
from gridnav_sim.render import ArenaRenderer
from gridnav_sim.scene import overhead_renderer
from launch_harness import NodeProcess

pytestmark = pytest.mark.ros

SPEC = GridSpec.from_config()
AGENT, OBSTACLES = (6, 4), [(2, 3), (4, 6), (5, 1), (1, 8)]
FRAMES = 6


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    """FRAMES frames of one layout, the robot turning in its cell, as the sim's camera draws them."""
    path = tmp_path_factory.mktemp("camera") / "arena.avi"
    renderer = ArenaRenderer(SPEC)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (640, 512))
    assert writer.isOpened(), "OpenCV cannot write MJPG video here"
    for i in range(FRAMES):
        writer.write(np.ascontiguousarray(renderer.render_cell(AGENT, 0.4 * i, OBSTACLES)[:, :, ::-1]))
    writer.release()
    return path


def wait_status(probe, name, predicate=lambda s: True, timeout=20.0, since=None) -> diagnostics.Status:
    """The first status of node ``name`` on /diagnostics (arrived after ``since``) that satisfies ``predicate``."""
    return wait_status_stamped(probe, name, predicate, timeout, since)[0]


def wait_status_stamped(probe, name, predicate=lambda s: True, timeout=20.0, since=None):
    """:func:`wait_status` and its report's own stamp (seconds): when the node made it, however late it came."""
    found = []

    def match(msg):
        found[:] = [s for s in read_diagnostics(msg) if s.name == name and predicate(s)]
        return bool(found)
    msg = probe.wait_for("/diagnostics", match, timeout=timeout, since=since)
    return found[0], msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_a_video_file_is_published_and_perception_reads_its_layout(probe, domain_id, video, tmp_path):
    # the lens of the sim's default camera (straight down, no distortion; the plan's frames are flat)
    lens = camera_info.CameraInfo.from_mapping(overhead_renderer(SPEC).camera.camera_info())
    path = camera_info.write(tmp_path / "camera_info.yaml", lens)
    probe.subscribe(ifc.CAMERA_IMAGE, keep=5)
    probe.subscribe(ifc.CAMERA_INFO)
    probe.subscribe(ifc.GRID_STATE)
    probe.subscribe(ifc.DIAGNOSTICS)
    camera = NodeProcess("camera", domain_id=domain_id,
                         params={"source": str(video), "rate_hz": 15.0, "frame_id": "overhead",
                                 "diagnostics_period_s": 0.3, "camera_info_file": str(path)})
    perception = NodeProcess("perception", domain_id=domain_id,
                             params={"camera_info_file": str(path), "marker_height_m": 0.0})
    try:
        info = probe.wait_for("/camera/camera_info", timeout=30)
        assert (info.width, info.height, info.header.frame_id) == (640, 512, "overhead")
        # the file's K and D, as published
        assert info.distortion_model == "plumb_bob" and tuple(info.k) == lens.k and tuple(info.d) == lens.d
        assert tuple(info.p) == lens.p and tuple(info.r) == lens.r
        perception.wait_for_output(r"perception: calibrated \(arena_camera: fx [\d.]+, fy [\d.]+, plumb_bob")
        frame = probe.wait_for("/camera/image_raw", timeout=10)
        assert (frame.encoding, frame.width, frame.height, frame.step) == ("bgr8", 640, 512, 1920)
        assert frame.header.frame_id == "overhead"
        probe.unsubscribe("/camera/image_raw")   # 1 MB frames the probe no longer reads
        expected = SPEC.encode(AGENT, OBSTACLES, dtype=np.uint8)
        state = probe.wait_for("/grid_state", lambda m: np.array_equal(np.frombuffer(bytes(m.data), np.uint8),
                                                                       expected), timeout=30)
        assert len(state.data) == SPEC.n_features
        # It loops: more frames than the file has; and some in the last period, at about rate_hz.
        status = wait_status(probe, "camera", lambda s: int(s.value("frames")) > FRAMES and float(s.value("fps")) > 0)
        assert status.level == diagnostics.OK and status.message == "streaming"
        assert (status.value("kind"), status.value("connected"), status.value("state")) == ("file", "true",
                                                                                           "streaming")
        assert status.value("source") == str(video) and status.hardware_id == str(video)
        assert status.value("frame size") == "640x512" and int(status.value("loops")) >= 1
        # Paced at rate_hz, not as fast as the file decodes: over several seconds at most 15 frames a
        # second, with 2 s of slack for the reports' delivery. (A 0.3 s window's fps may show a burst
        # once a loaded machine lets a late timer catch up: 42 once.)
        # (Both reports as they arrive from now on: the probe's history holds older ones.)
        # Timed by the reports' own stamps, not their arrival, which can lag on a loaded machine (a
        # clean-clone run counted 45 frames in 0.59 s of arrival time). A real burst still fails it.
        t0 = time.monotonic()
        first, stamp0 = wait_status_stamped(probe, "camera", since=t0)
        n0 = int(first.value("frames"))
        later, stamp1 = wait_status_stamped(probe, "camera", lambda s: int(s.value("frames")) >= n0 + 45,
                                            timeout=60, since=t0)
        # One frame of slack each end: a frame can be published as its report is made.
        assert int(later.value("frames")) - n0 <= 15.0 * (stamp1 - stamp0) + 2, (n0, later, stamp1 - stamp0)
    finally:
        perception.stop()   # SIGINT; asserts exit status 0
        camera.stop()


def test_a_file_that_ends_without_loop_says_so_and_keeps_running(probe, domain_id, video):
    probe.subscribe(ifc.DIAGNOSTICS)
    camera = NodeProcess("camera", domain_id=domain_id, params={"source": str(video), "loop": False,
                                                                "rate_hz": 30.0, "diagnostics_period_s": 0.2})
    try:
        camera.wait_for_output(rf"ended after {FRAMES} frames; no more frames are published "
                               r"\(loop:=true plays it again\)")
        status = wait_status(probe, "camera", lambda s: s.value("state") == "ended")
        assert status.level == diagnostics.WARN and status.value("frames read") == str(FRAMES)
        assert 1 <= int(status.value("frames")) <= FRAMES   # published: a frame the next one overtook is not
        assert camera.alive()
    finally:
        camera.stop()


def test_a_missing_camera_is_named_once_and_retried_until_stopped(probe, domain_id):
    probe.subscribe(ifc.DIAGNOSTICS)
    camera = NodeProcess("camera", domain_id=domain_id,
                         params={"source": "/dev/video99", "retry_period_s": 0.2, "log_repeat_s": 1000.0,
                                 "diagnostics_period_s": 0.2})
    try:
        camera.wait_for_output(r"cannot open /dev/video99: no such device \(unplugged\? .*\); retrying every 0.2 s")
        # Attempts go on, and are counted, while the node keeps running.
        status = wait_status(probe, "camera", lambda s: int(s.value("failed attempts")) >= 5)
        assert status.level == diagnostics.ERROR and status.message.startswith("cannot open /dev/video99")
        assert (status.value("connected"), status.value("state"), status.value("frames")) == ("false",
                                                                                           "connecting", "0")
        assert camera.alive()
        out = camera.output()
        assert out.count("cannot open /dev/video99") == 1, out   # said once, not once per attempt
        assert "[ WARN:" not in out and "VIDEOIO" not in out   # none of OpenCV's own warnings
    finally:
        camera.stop()   # SIGINT; asserts exit status 0


@pytest.mark.parametrize("name, content, error", [
    ("missing.avi", None, r"error: camera: source \S+missing.avi: no such file \(a camera is /dev/videoN"),
    ("notes.avi", b"not a video", r"error: camera: cannot open \S+notes.avi: OpenCV cannot read a video from it"),
])
def test_a_file_that_cannot_be_played_stops_the_node_at_start(domain_id, tmp_path, name, content, error):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    camera = NodeProcess("camera", domain_id=domain_id, params={"source": str(path)})
    camera.proc.wait(30)
    assert camera.stop(expect=2) == 2
    assert re.search(error, camera.output()), camera.output()
    assert "Traceback" not in camera.output()


def test_a_bad_camera_info_file_stops_camera_and_perception_with_one_line(domain_id, tmp_path):
    path = tmp_path / "camera_info.yaml"
    path.write_text("image_width: 640\nimage_height: 512\n")
    for name, params in (("camera", {"source": "/dev/video99"}), ("perception", {})):
        node = NodeProcess(name, domain_id=domain_id, params={**params, "camera_info_file": str(path)})
        node.proc.wait(30)
        assert node.stop(expect=2) == 2
        assert re.search(rf"error: .*{path}\S* has no camera_matrix", node.output()), node.output()
        assert "Traceback" not in node.output()


def test_bad_camera_parameters_are_named(domain_id):
    camera = NodeProcess("camera", domain_id=domain_id, params={"source": "/dev/video99", "rate_hz": 0.0})
    camera.proc.wait(30)
    assert camera.stop(expect=2) == 2
    assert "error: camera: rate_hz must be a positive number, got 0.0" in camera.output()


def change(probe, transition):
    request = ifc.CHANGE_STATE.srv_type.Request(transition=Transition(label=transition))
    return probe.call(ifc.CHANGE_STATE.srv_type, ifc.lifecycle_service(ifc.CHANGE_STATE, "camera"), request,
                      timeout=15).success


def report_after(probe, since, predicate=lambda s: True, timeout=20.0) -> diagnostics.Status:
    """The camera's first /diagnostics report heard after ``since`` that satisfies ``predicate``."""
    found = []

    def match(msg):
        found[:] = [s for s in read_diagnostics(msg) if s.name == "camera" and predicate(s)]
        return bool(found)
    probe.wait_for("/diagnostics", match, since=since, timeout=timeout)
    return found[0]


def test_each_transition_of_the_camera(probe, domain_id, video):
    """autostart false, as bringup starts it: unconfigured (nothing open), configure (the file open, no
    frame read or published), activate (published), deactivate (nothing read or published: the count
    stays put over later reports), activate again, deactivate and cleanup (closed), configure, shutdown."""
    probe.subscribe(ifc.CAMERA_INFO)
    probe.subscribe(ifc.DIAGNOSTICS)
    camera = NodeProcess("camera", domain_id=domain_id,
                         params={"source": str(video), "rate_hz": 30.0, "autostart": False,
                                 "diagnostics_period_s": 0.1})
    try:
        first = report_after(probe, 0.0, lambda s: s.value("lifecycle") == "unconfigured", timeout=30)
        assert first.level == diagnostics.WARN and first.value("frames") == "0"
        assert change(probe, "configure")
        t0 = time.monotonic()
        idle = report_after(probe, t0 + 0.3, lambda s: s.value("lifecycle") == "inactive")
        assert (idle.value("state"), idle.value("frames read"), idle.value("frames")) == ("streaming", "0", "0")
        assert idle.message == "inactive: the source is open, nothing is published"
        assert probe.messages("/camera/camera_info") == []

        t0 = time.monotonic()
        assert change(probe, "activate")
        probe.wait_for("/camera/camera_info", since=t0)
        live = report_after(probe, t0, lambda s: int(s.value("frames")) >= 3)
        assert live.level == diagnostics.OK and live.value("lifecycle") == "active"

        assert change(probe, "deactivate")
        t0 = time.monotonic()
        held = report_after(probe, t0, lambda s: s.value("lifecycle") == "inactive")
        later = report_after(probe, t0 + 0.5, lambda s: s.value("lifecycle") == "inactive")
        for key in ("frames", "frames read"):
            assert later.value(key) == held.value(key), (held, later)   # nothing read, nothing published
        infos = len(probe.messages("/camera/camera_info"))
        assert infos <= int(held.value("frames"))

        t0 = time.monotonic()
        assert change(probe, "activate")
        report_after(probe, t0, lambda s: int(s.value("frames")) >= int(held.value("frames")) + 3)
        assert change(probe, "deactivate") and change(probe, "cleanup")
        closed = report_after(probe, time.monotonic(), lambda s: s.value("lifecycle") == "unconfigured")
        assert closed.message == "unconfigured"
        assert change(probe, "configure") and change(probe, "shutdown")
        report_after(probe, time.monotonic(), lambda s: s.value("lifecycle") == "finalized")
    finally:
        camera.stop()   # SIGINT; asserts exit status 0
    assert "Traceback" not in camera.output()
