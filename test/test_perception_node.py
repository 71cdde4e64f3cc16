"""The perception node as ``ros2 run gridnav_perception perception`` starts it, on its own domain.

Rendered frames go in as Image messages; /grid_state and /robot_pose must be
the simulator's exact state and the robot's pose. Malformed images are
refused with a rate-limited error and the node goes on working.
"""

import math
import re
import time

import numpy as np
import pytest
from geometry_msgs.msg import Pose2D
from rclpy.qos import ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import UInt8MultiArray

from gridnav_core import image as image_codec, interfaces as ifc
from gridnav_sim.layouts import LayoutSampler
from gridnav_core.gridworld import GridSpec
from gridnav_sim.render import ArenaRenderer, RenderStyle
from gridnav_core.node import read_diagnostics
from launch_harness import NodeProcess

SPEC = GridSpec.from_config()
RENDERER = ArenaRenderer(SPEC)
HEADING_TOLERANCE = math.radians(4.0)  # the renderer's whole-pixel markers, see test_perception_extractor


def layouts(n, seed):
    agents, masks = LayoutSampler(SPEC, "dynamic-dynamic", "random", episode_seed=seed).sample(n)
    return [(SPEC.cell(a), [SPEC.cell(i) for i in np.flatnonzero(m)]) for a, m in zip(agents, masks)]


def image(agent, heading, obstacles, encoding):
    rgb = RENDERER.render_cell(agent, heading, obstacles)
    return image_codec.fill(Image(), rgb if encoding == "rgb8" else rgb[:, :, ::-1], encoding)


def state_of(msg):
    return np.frombuffer(bytes(msg.data), dtype=np.uint8)


class Rig:
    """The node under test plus the probe's image publisher and topic recorders."""

    def __init__(self, probe, node):
        self.probe, self.node = probe, node
        self.probe.subscribe(ifc.GRID_STATE)
        self.probe.subscribe(ifc.ROBOT_POSE)
        self.images = probe.publisher(ifc.CAMERA_IMAGE)
        probe.wait_for_subscriber(self.images, timeout=15)

    def send_until_state(self, msg, expected, timeout=5.0):
        """Publish ``msg`` until a /grid_state equal to ``expected`` arrives (the first copies may
        come before the match is complete, or be dropped by a best-effort reader)."""
        deadline = time.monotonic() + timeout
        since = time.monotonic()
        while True:
            self.images.publish(msg)
            try:
                return self.probe.wait_for("/grid_state", lambda m: np.array_equal(state_of(m), expected),
                                           timeout=0.3, since=since)
            except TimeoutError:
                if time.monotonic() > deadline:
                    seen = [SPEC.decode(state_of(m)) for m in self.probe.messages("/grid_state")[-3:]]
                    raise AssertionError(f"no /grid_state equal to the expected within {timeout}s; "
                                         f"last seen (agent, obstacles): {seen}\n{self.node.output()[-2000:]}")


def reliability_of_the_image_subscription(probe):
    infos = [i for i in probe.node.get_subscriptions_info_by_topic("/camera/image_raw") if i.node_name == "perception"]
    assert len(infos) == 1, infos
    return infos[0].qos_profile.reliability


@pytest.fixture
def rig(probe, domain_id):
    node = NodeProcess("perception", domain_id=domain_id, params={"log_throttle_s": 0.3})
    try:
        probe.wait_for_node("perception", timeout=15)
        yield Rig(probe, node)
    finally:
        node.stop()  # SIGINT; asserts exit status 0


def test_frames_in_bgr8_and_rgb8_give_the_simulators_state_and_the_pose(rig):
    # big frames need reliable delivery (see perception_node.image_qos)
    assert reliability_of_the_image_subscription(rig.probe) == ReliabilityPolicy.RELIABLE
    rng = np.random.default_rng(0)
    for i, (agent, obstacles) in enumerate(layouts(6, seed=3)):
        encoding = ("bgr8", "rgb8")[i % 2]
        heading = SPEC.heading_radians(i % 8) if i < 4 else rng.uniform(-math.pi, math.pi)
        expected = SPEC.encode(agent, obstacles, dtype=np.uint8)
        sent = time.monotonic()
        state = rig.send_until_state(image(agent, heading, obstacles, encoding), expected)
        dims = [(d.label, d.size, d.stride) for d in state.layout.dim]
        assert dims == [("rows", 8, 240), ("cols", 10, 30), ("bits", 3, 3)] and len(state.data) == 240
        pose = rig.probe.wait_for("/robot_pose", lambda m: (math.floor(m.y), math.floor(m.x)) == agent, since=sent)
        assert math.hypot(pose.x - agent[1] - 0.5, pose.y - agent[0] - 0.5) < 0.03, (encoding, agent, pose)
        error = abs((pose.theta - heading + math.pi) % (2 * math.pi) - math.pi)
        assert error <= HEADING_TOLERANCE, (encoding, math.degrees(heading), math.degrees(pose.theta))
    # no camera_info_file: today's geometry, and one line that says what it does not correct
    rig.node.wait_for_output(r"perception: uncalibrated \(no camera_info_file\): .*lens distortion and the "
                             r"marker's height are not corrected", timeout=5)


def test_a_best_effort_camera_is_served_through_the_standard_qos_override(probe, domain_id):
    # 320x256 frames: best effort drops a 1 MB frame's fragments on a loaded machine (the reason
    # the default is reliable); a quarter of that arrives, and the override is what is tested.
    w, h = 320, 256
    node = NodeProcess("perception", domain_id=domain_id,
                       params={"qos_overrides./camera/image_raw.subscription.reliability": "best_effort",
                               "image_width": w, "image_height": h,
                               "arena_corners": [0.0, 0.0, float(w), 0.0, float(w), float(h), 0.0, float(h)]})
    try:
        probe.wait_for_node("perception", timeout=15)
        rig = Rig(probe, node)
        assert reliability_of_the_image_subscription(probe) == ReliabilityPolicy.BEST_EFFORT
        rig.images = probe.publisher(ifc.CAMERA_IMAGE, qos=qos_profile_sensor_data)
        probe.wait_for_subscriber(rig.images)
        agent, obstacles = (2, 8), [(5, 5)]
        small = ArenaRenderer(SPEC, RenderStyle.from_config(width=w, height=h)).render_cell(agent, 1.0, obstacles)
        rig.send_until_state(image_codec.fill(Image(), small, "rgb8"), SPEC.encode(agent, obstacles, dtype=np.uint8),
                             timeout=30.0)
    finally:
        node.stop()


def test_a_frame_without_the_robot_publishes_nothing(rig):
    # Frames are read, and states published, in order: a state for a marker frame sent after the
    # empty ones says that every empty frame before it was read (or dropped) by then.
    obstacles = [(3, 3)]
    before, marker = (5, 5), (6, 6)
    before_state = SPEC.encode(before, obstacles, dtype=np.uint8)
    rig.send_until_state(image(before, 0.0, obstacles, "bgr8"), before_state)
    rig.probe.clear("/grid_state")
    rig.probe.clear("/robot_pose")
    empty = image_codec.fill(Image(), RENDERER.background(obstacles)[:, :, ::-1], "bgr8")
    for _ in range(5):
        rig.images.publish(empty)
    rig.node.wait_for_output(r"robot not found in the image; nothing published", timeout=5)
    marker_state = SPEC.encode(marker, obstacles, dtype=np.uint8)
    rig.send_until_state(image(marker, 0.0, obstacles, "bgr8"), marker_state)
    states = [state_of(m) for m in rig.probe.messages("/grid_state")]
    first_marker = next(i for i, s in enumerate(states) if np.array_equal(s, marker_state))
    # before the marker: nothing, or late repeats of the frame sent before the empty ones
    assert all(np.array_equal(s, before_state) for s in states[:first_marker]), \
        [SPEC.decode(s) for s in states[:first_marker]]


MALFORMED = {
    "mono8": (Image(height=512, width=640, encoding="mono8", step=640, data=bytes(640 * 512)),
              r"unsupported image encoding 'mono8'; expected one of bgr8, rgb8"),
    "short data": (Image(height=512, width=640, encoding="bgr8", step=1920, data=bytes(1000)),
                   r"image data has 1000 bytes but height x step = 512 x 1920 = 983040"),
    "zero size": (Image(encoding="bgr8"), r"empty image \(0x0\)"),
    "wrong size": (image_codec.fill(Image(), np.zeros((256, 320, 3), np.uint8), "bgr8"),
                   r"frame is 320x256 but the calibration is for 640x512"),
}
THROTTLE_S = 0.3


def rejected_count(probe) -> int | None:
    """Perception's count of rejected frames in its newest diagnostics (None before the first)."""
    for msg in reversed(probe.messages("/" + ifc.DIAGNOSTICS.name)):
        for status in read_diagnostics(msg):
            if status.name == "perception":
                return int(dict(status.values)["rejected"])
    return None


def test_malformed_images_are_refused_with_clear_rate_limited_errors_and_the_node_keeps_working(rig):
    good_state = SPEC.encode((6, 2), [(4, 4)], dtype=np.uint8)
    good = image((6, 2), 0.0, [(4, 4)], "bgr8")
    for kind, (bad, error) in MALFORMED.items():
        rig.images.publish(bad)        # each kind is throttled apart: its first error comes at once
        rig.node.wait_for_output(r"rejected image on /camera/image_raw: " + error, timeout=5)
        assert rig.node.alive(), kind
        rig.send_until_state(good, good_state)  # still reading frames, and right
    # A flood of bad frames is logged now and then, not once per frame. The camera topic keeps
    # the newest frame only, so a burst may be read as a few: the flood goes on until the node's
    # own count (its diagnostics) says it rejected 30 more.
    rig.probe.subscribe(ifc.DIAGNOSTICS)
    rig.probe.wait_for("/" + ifc.DIAGNOSTICS.name,
                       lambda m: any(st.name == "perception" for st in read_diagnostics(m)), timeout=15)
    logged_before = rig.node.output().count("rejected image")
    bad = MALFORMED["mono8"][0]
    started = time.monotonic()
    rejected_before = rejected_count(rig.probe)
    deadline = started + 60
    while rejected_count(rig.probe) < rejected_before + 30:
        assert time.monotonic() < deadline, "perception did not count 30 more rejected frames within 60 s"
        for _ in range(10):
            rig.images.publish(bad)
            time.sleep(0.01)
    rig.send_until_state(good, good_state)   # read in order: the flood has been read once this is
    flood_s = time.monotonic() - started
    logged_in_flood = rig.node.output().count("rejected image") - logged_before
    # One more bad frame, after the window: its line counts the frames that went unlogged.
    deadline = time.monotonic() + 5
    while rig.node.output().count("rejected image") == logged_before + logged_in_flood:
        assert time.monotonic() < deadline, "a bad frame after the throttle window was not logged"
        rig.images.publish(bad)
        time.sleep(0.1)
    counts = [int(n) for n in re.findall(r"\((\d+) rejected so far\)", rig.node.output())]
    assert logged_in_flood <= 2 + flood_s / THROTTLE_S, f"{logged_in_flood} error lines in a {flood_s:.2f}s flood"
    assert counts[-1] > len(counts) + 5, f"{counts[-1]} frames rejected in {len(counts)} lines: not rate limited"
    assert re.search(r"\(\d+ more like it in the last", rig.node.output()), "the held-back lines were not counted"
    rig.send_until_state(good, good_state)


def test_mixed_kinds_of_bad_images_are_each_reported(probe, domain_id):
    # A throttle of 30 s: were the kinds to share one, only the first kind would be reported here.
    node = NodeProcess("perception", domain_id=domain_id, params={"log_throttle_s": 30.0})
    try:
        probe.wait_for_node("perception", timeout=15)
        rig = Rig(probe, node)
        for kind in ["mono8", "zero size", "wrong size"]:
            bad, error = MALFORMED[kind]
            deadline = time.monotonic() + 20
            pattern = re.compile(r"rejected image on /camera/image_raw: " + error)
            while not pattern.search(node.output()):   # the newest frame wins a keep-last-1 queue:
                assert time.monotonic() < deadline, f"{kind} never reported:\n{node.output()[-2000:]}"
                rig.images.publish(bad)                # send it until it is read
                time.sleep(0.05)
    finally:
        node.stop()


def test_a_colour_near_its_threshold_is_a_diagnostics_warning(probe, domain_id):
    # The renderer's obstacle green has saturation 210: a least saturation of 205 leaves every obstacle
    # pixel within colour_margin_distance (10) of it. The state is still right: a warning, not a failure.
    node = NodeProcess("perception", domain_id=domain_id,
                       params={"obstacle_min_saturation": 205, "diagnostics_period_s": 0.2})
    try:
        probe.wait_for_node("perception", timeout=15)
        rig = Rig(probe, node)
        rig.probe.subscribe(ifc.DIAGNOSTICS)
        good = image((6, 2), 0.0, [(4, 4)], "bgr8")
        rig.send_until_state(good, SPEC.encode((6, 2), [(4, 4)], dtype=np.uint8))
        deadline = time.monotonic() + 15
        while True:
            rig.images.publish(good)   # a frame with a state in every report period
            statuses = [st for m in rig.probe.messages("/" + ifc.DIAGNOSTICS.name) for st in read_diagnostics(m)
                        if st.name == "perception" and "near threshold: obstacle green" in dict(st.values)]
            if statuses and statuses[-1].level == 1:
                break
            assert time.monotonic() < deadline, f"no colour warning within 15 s: {statuses[-1:]}"
            time.sleep(0.05)
        status = statuses[-1]
        values = dict(status.values)
        assert re.search(r"obstacle green: 100% of its pixels within 10 of obstacle_min_saturation", status.message)
        assert values["near threshold: obstacle green"] == "100% (obstacle_min_saturation)", values
        assert "red marker" not in status.message and "blue marker" not in status.message, status.message
    finally:
        node.stop()
