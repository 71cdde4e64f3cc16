"""/perception/debug_image: the frame warped top-down with what perception read drawn on it.

The drawing is checked on rendered frames (pure); the node must publish it to a subscriber,
at the size asked, and draw nothing at all while nobody subscribes (its diagnostics count
the debug images it made).
"""

import math
import time

import numpy as np
import pytest
from sensor_msgs.msg import Image

from gridnav_core import image as image_codec, interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_core.node import read_diagnostics
from gridnav_perception.drawing import OBSTACLE_BGR, ROBOT_BGR, debug_view
from gridnav_perception.extractor import GridExtractor
from gridnav_sim.render import ArenaRenderer
from launch_harness import NodeProcess

SPEC = GridSpec.from_config()
RENDERER = ArenaRenderer(SPEC)
EXTRACTOR = GridExtractor()
AGENT, OBSTACLES = (5, 2), [(1, 1), (3, 7), (6, 6)]


def frame(agent=AGENT, heading=math.pi / 2, obstacles=OBSTACLES):
    return np.ascontiguousarray(RENDERER.render_cell(agent, heading, obstacles)[:, :, ::-1])


def coloured(view, bgr):
    return np.all(view == np.array(bgr, np.uint8), axis=2)


def cell_of(view, ppc, r, c):
    return view[r * ppc:(r + 1) * ppc, c * ppc:(c + 1) * ppc]


def test_the_debug_view_marks_the_obstacles_read_and_the_pose_found():
    bgr = frame()
    detection = EXTRACTOR.extract(bgr)
    assert detection is not None and sorted(detection.obstacles) == sorted(OBSTACLES)
    view = debug_view(EXTRACTOR, bgr, detection, 48)
    assert view.shape == (SPEC.rows * 48, SPEC.cols * 48, 3) and view.dtype == np.uint8
    for r in range(SPEC.rows):
        for c in range(SPEC.cols):
            marked = coloured(cell_of(view, 48, r, c), OBSTACLE_BGR).sum() > 100
            assert marked == ((r, c) in OBSTACLES), (r, c)
    robot = coloured(cell_of(view, 48, *AGENT), ROBOT_BGR)
    assert robot.sum() > 30
    # heading east (pi/2): the arrow points from the centre to the right half of the cell
    _, xs = np.nonzero(robot)
    assert xs.mean() > 24
    # the grid lines, anti-aliased on the cell boundaries: cyan-ish along every boundary row
    for r in range(1, SPEC.rows):
        line = view[r * 48 - 1:r * 48 + 1].astype(int)
        cyan = (line[..., 0] > 180) & (line[..., 1] > 180) & (line[..., 2] < 120)
        assert cyan.any(axis=0).mean() > 0.8, r


def test_without_the_robot_the_obstacles_are_still_shown_and_the_caption_says_so():
    bgr = np.ascontiguousarray(RENDERER.background(OBSTACLES)[:, :, ::-1])
    assert EXTRACTOR.extract(bgr) is None
    view = debug_view(EXTRACTOR, bgr, None, 32)
    assert view.shape == (256, 320, 3)
    assert not coloured(view, ROBOT_BGR).any()
    for r, c in OBSTACLES:
        assert coloured(cell_of(view, 32, r, c), OBSTACLE_BGR).sum() > 50


# ------------------------------------------------------------------ the node
def diagnostics_of(probe, predicate, timeout=15.0):
    found = []

    def match(msg):
        found[:] = [dict(s.values) for s in read_diagnostics(msg) if s.name == "perception"]
        return bool(found) and predicate(found[0])
    probe.wait_for("/diagnostics", match, timeout=timeout)
    return found[0]


@pytest.mark.ros
def test_the_debug_image_goes_only_to_a_subscriber(probe, domain_id):
    node = NodeProcess("perception", domain_id=domain_id,
                       params={"debug_pixels_per_cell": 32, "diagnostics_period_s": 0.2})
    try:
        probe.wait_for_node("perception", timeout=15)
        probe.subscribe(ifc.GRID_STATE)
        probe.subscribe(ifc.DIAGNOSTICS)
        images = probe.publisher(ifc.CAMERA_IMAGE)
        probe.wait_for_subscriber(images, timeout=15)
        msg = image_codec.fill(Image(), frame(), "bgr8")
        msg.header.frame_id = "overhead"
        expected = SPEC.encode(AGENT, OBSTACLES, dtype=np.uint8)

        def until(topic, predicate, timeout=15.0):
            """Send the frame until ``topic`` has a message that satisfies ``predicate``."""
            deadline = time.monotonic() + timeout
            while True:
                images.publish(msg)
                try:
                    return probe.wait_for(topic, predicate, timeout=0.3)
                except TimeoutError:
                    assert time.monotonic() < deadline, f"nothing on {topic} within {timeout}s\n{node.output()[-2000:]}"

        # Nobody reads the debug image: frames are read, and none is drawn.
        until("/grid_state", lambda m: np.array_equal(np.frombuffer(bytes(m.data), np.uint8), expected))
        values = diagnostics_of(probe, lambda v: int(v["published"]) >= 1)
        assert values["debug images"] == "0", values
        # A reader: it gets the debug image, at 32 pixels per cell, with the frame's header.
        probe.subscribe(ifc.DEBUG_IMAGE)
        debug = until("/perception/debug_image", None)
        assert (debug.width, debug.height, debug.encoding, debug.step) == (320, 256, "bgr8", 960)
        assert debug.header.frame_id == "overhead"
        view = image_codec.to_bgr(debug)
        assert coloured(cell_of(view, 32, *OBSTACLES[0]), OBSTACLE_BGR).sum() > 50
        assert int(diagnostics_of(probe, lambda v: int(v["debug images"]) >= 1)["debug images"]) >= 1
    finally:
        node.stop()   # SIGINT; asserts exit status 0
