"""gridnav_perception's core: rendered frames back to the simulator's exact state and pose."""

import math
import re
import subprocess
import sys

import cv2
import numpy as np
import pytest

from gridnav_perception.extractor import GridExtractor
from gridnav_perception.settings import DESCRIPTIONS, PerceptionConfig
from gridnav_core import config
from gridnav_core.config import ConfigError
from gridnav_sim.layouts import LayoutSampler
from gridnav_core.gridworld import GridSpec
from gridnav_sim.render import ArenaRenderer, RenderStyle

cv2.setNumThreads(1)

SPEC = GridSpec.from_config()
RENDERER = ArenaRenderer(SPEC)
STYLE = RENDERER.style
# The renderer draws each marker centre at a whole pixel, which tilts the drawn
# heading by up to about 3.4 degrees from the one asked for (the extractor's own
# error against the drawn markers is below 1 degree); 4 degrees covers both.
HEADING_TOLERANCE = math.radians(4.0)
EXTRACTOR = GridExtractor()


def layouts(n, seed):
    """``n`` solvable random layouts (agent cell, obstacle cells), as the sim draws them."""
    agents, masks = LayoutSampler(SPEC, "dynamic-dynamic", "random", episode_seed=seed).sample(n)
    return [(SPEC.cell(a), [SPEC.cell(i) for i in np.flatnonzero(m)]) for a, m in zip(agents, masks)]


def bgr(rgb):
    return np.ascontiguousarray(rgb[:, :, ::-1])


def angle_error(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def check_exact(detection, agent, obstacles, heading):
    assert detection is not None, f"robot not found at {agent} (obstacles {obstacles})"
    expected = SPEC.encode(agent, obstacles, dtype=np.uint8)
    assert detection.state.dtype == np.uint8 and detection.state.shape == (SPEC.n_features,)
    assert np.array_equal(detection.state, expected), (
        f"state differs: seen agent {detection.cell} obstacles {detection.obstacles}, "
        f"true agent {agent} obstacles {sorted(obstacles)}")
    assert angle_error(detection.pose.heading, heading) <= HEADING_TOLERANCE, (
        f"heading {math.degrees(detection.pose.heading):.1f} deg, true {math.degrees(heading):.1f} deg")
    assert -math.pi < detection.pose.heading <= math.pi


# ---------------------------------------------------------------- clean frames
@pytest.mark.parametrize("action", range(8), ids=lambda a: SPEC.headings[a])
def test_state_is_exactly_the_simulators_for_every_action_heading(action):
    heading = SPEC.heading_radians(action)
    for agent, obstacles in layouts(25, seed=action):
        detection = EXTRACTOR.extract(bgr(RENDERER.render_cell(agent, heading, obstacles)))
        check_exact(detection, agent, obstacles, heading)
        assert math.hypot(detection.pose.x - agent[1] - 0.5, detection.pose.y - agent[0] - 0.5) < 0.03


def test_arbitrary_headings_and_off_centre_poses_are_measured_to_a_fraction_of_a_cell():
    rng = np.random.default_rng(3)
    position_errors, heading_errors = [], []
    for agent, obstacles in layouts(150, seed=11):
        heading = rng.uniform(-math.pi, math.pi)
        # anywhere in its cell, but with the body inside the frame
        x = np.clip(agent[1] + rng.uniform(0.1, 0.9), STYLE.robot_radius_cells, SPEC.cols - STYLE.robot_radius_cells)
        y = np.clip(agent[0] + rng.uniform(0.1, 0.9), 0, SPEC.rows - STYLE.robot_radius_cells)
        detection = EXTRACTOR.extract(bgr(RENDERER.render(x, y, heading, obstacles)))
        check_exact(detection, agent, obstacles, heading)
        position_errors.append(math.hypot(detection.pose.x - x, detection.pose.y - y))
        heading_errors.append(angle_error(detection.pose.heading, heading))
    assert max(position_errors) < 0.03, f"worst position error {max(position_errors):.3f} cells"
    mean_error = np.mean(heading_errors)
    assert mean_error < math.radians(1.5), f"mean heading error {math.degrees(mean_error):.2f} deg"


def test_heading_south_stays_in_the_half_open_interval():
    for heading in (math.pi, -math.pi, math.pi - 1e-3, -math.pi + 1e-3):
        detection = EXTRACTOR.extract(bgr(RENDERER.render_cell((4, 4), heading, [])))
        assert -math.pi < detection.pose.heading <= math.pi
        assert angle_error(detection.pose.heading, math.pi) <= HEADING_TOLERANCE


def test_robot_standing_on_or_straddling_an_obstacle_keeps_the_obstacle_bit():
    # After a collision the simulator's state has the agent on an obstacle; the
    # robot's body hides most of that block, so cells are judged by what shows.
    obstacles = [(4, 4), (2, 7)]
    detection = EXTRACTOR.extract(bgr(RENDERER.render_cell((4, 4), 0.3, obstacles)))
    check_exact(detection, (4, 4), obstacles, 0.3)
    # half-way between a free cell and an obstacle
    detection = EXTRACTOR.extract(bgr(RENDERER.render(3.9, 4.5, -1.2, obstacles)))
    check_exact(detection, (4, 3), obstacles, -1.2)


def test_a_channel_reversed_view_reads_like_a_contiguous_frame():
    rgb = RENDERER.render_cell((5, 2), 2.0, [(3, 3)])
    viewed = EXTRACTOR.extract(rgb[:, :, ::-1])  # what image_codec.to_bgr gives for rgb8
    copied = EXTRACTOR.extract(bgr(rgb))
    assert np.array_equal(viewed.state, copied.state) and viewed.pose == copied.pose
    padded = np.zeros((rgb.shape[0], rgb.shape[1] + 16, 3), np.uint8)  # rows with a longer step
    padded[:, :rgb.shape[1]] = bgr(rgb)
    assert EXTRACTOR.extract(padded[:, :rgb.shape[1]]).pose == copied.pose


# ------------------------------------------------------------ degraded frames
def degrade(frame, rng, noise_sigma=0.0, blur_sigma=0.0, contrast=(1.0, 1.0), brightness=(0.0, 0.0)):
    """A poorer camera: blur (pixels), contrast about mid-grey, brightness offset, Gaussian noise."""
    f = frame.astype(np.float32)
    if blur_sigma:
        f = cv2.GaussianBlur(f, (0, 0), blur_sigma)
    f = (f - 128.0) * rng.uniform(*contrast) + 128.0 + rng.uniform(*brightness)
    if noise_sigma:
        f += noise_sigma * rng.standard_normal(f.shape, dtype=np.float32)
    return np.clip(f + 0.5, 0, 255).astype(np.uint8)


DEGRADATIONS = {
    "noise-sigma-15": dict(noise_sigma=15),
    "blur-sigma-2": dict(blur_sigma=2.0),
    "dark": dict(contrast=(0.6, 0.8), brightness=(-60, -40)),
    "bright": dict(contrast=(1.2, 1.4), brightness=(30, 50)),
    "low-contrast": dict(contrast=(0.5, 0.6)),
    "all-moderate": dict(noise_sigma=10, blur_sigma=1.2, contrast=(0.7, 1.3), brightness=(-40, 40)),
}


@pytest.mark.parametrize("name", DEGRADATIONS)
def test_degraded_frames_give_the_exact_state_or_none_never_a_wrong_one(name):
    rng = np.random.default_rng(7)
    right = missed = 0
    wrong = []
    frames = layouts(60, seed=21)
    for agent, obstacles in frames:
        heading = rng.uniform(-math.pi, math.pi)
        frame = degrade(bgr(RENDERER.render_cell(agent, heading, obstacles)), rng, **DEGRADATIONS[name])
        detection = EXTRACTOR.extract(frame)
        if detection is None:
            missed += 1
        elif (np.array_equal(detection.state, SPEC.encode(agent, obstacles, dtype=np.uint8))
              and angle_error(detection.pose.heading, heading) <= HEADING_TOLERANCE):
            right += 1
        else:
            wrong.append((agent, detection.cell, sorted(obstacles), detection.obstacles))
    summary = f"{name}: {right} right, {missed} missed, {len(wrong)} wrong of {len(frames)}"
    assert not wrong, f"{summary}; wrong ones (true agent, seen, true obstacles, seen): {wrong[:3]}"
    assert right >= 0.95 * len(frames), summary


def test_heavy_degradation_costs_frames_but_reports_no_wrong_state():
    # Near where it breaks: at contrast 0.4 the markers' saturation nears its threshold.
    rng = np.random.default_rng(8)
    outcomes = {"right": 0, "missed": 0, "wrong": 0}
    frames = layouts(60, seed=22)
    for agent, obstacles in frames:
        heading = rng.uniform(-math.pi, math.pi)
        frame = degrade(bgr(RENDERER.render_cell(agent, heading, obstacles)), rng, noise_sigma=35,
                        blur_sigma=3.0, contrast=(0.4, 1.6), brightness=(-70, 70))
        detection = EXTRACTOR.extract(frame)
        if detection is None:
            outcomes["missed"] += 1
        elif (np.array_equal(detection.state, SPEC.encode(agent, obstacles, dtype=np.uint8))
              and angle_error(detection.pose.heading, heading) <= math.radians(10)):  # noise this strong costs degrees
            outcomes["right"] += 1
        else:
            outcomes["wrong"] += 1
    assert outcomes["wrong"] == 0 and outcomes["right"] >= 0.75 * len(frames), outcomes


# ----------------------------------------------------------- robot not found
def paint_disc(frame, x, y, radius_cells, rgb):
    """Draw a disc at cell coordinates into a BGR frame (colours given as RGB, like the style)."""
    cx, cy = RENDERER.to_pixels(x, y)
    cv2.circle(frame, (round(cx), round(cy)), round(radius_cells * RENDERER.cell_h), rgb[::-1], -1)
    return frame


def test_no_robot_gives_none():
    assert EXTRACTOR.extract(bgr(RENDERER.background([(2, 3), (5, 5)]))) is None


@pytest.mark.parametrize("hidden", ["front", "rear"])
def test_a_missing_marker_gives_none(hidden):
    frame = bgr(RENDERER.render_cell((4, 4), 0.0, [(3, 3)]))  # facing north: front above the centre
    dy = -STYLE.marker_offset_cells if hidden == "front" else STYLE.marker_offset_cells
    paint_disc(frame, 4.5, 4.5 + dy, STYLE.marker_radius_cells + 0.03, STYLE.robot_body_rgb)
    assert EXTRACTOR.extract(frame) is None


def test_markers_without_a_body_give_none():
    frame = bgr(RENDERER.background([]))
    paint_disc(frame, 4.5, 4.5 - STYLE.marker_offset_cells, STYLE.marker_radius_cells, STYLE.marker_front_rgb)
    paint_disc(frame, 4.5, 4.5 + STYLE.marker_offset_cells, STYLE.marker_radius_cells, STYLE.marker_rear_rgb)
    assert EXTRACTOR.extract(frame) is None


def test_markers_too_far_apart_give_none():
    frame = bgr(RENDERER.background([]))
    for x, rgb in ((2.5, STYLE.marker_front_rgb), (6.5, STYLE.marker_rear_rgb)):
        paint_disc(frame, x, 4.5, STYLE.robot_radius_cells, STYLE.robot_body_rgb)
        paint_disc(frame, x, 4.5, STYLE.marker_radius_cells, rgb)
    assert EXTRACTOR.extract(frame) is None


# ------------------------------------------------------------- tilted camera
def test_a_tilted_camera_with_its_corners_calibrated_reads_the_same_states():
    # A camera looking down at an angle: the arena is a general quadrilateral in
    # a 640x480 picture with a dark floor around it.
    corners = np.array([[95, 40], [585, 70], [620, 455], [30, 420]], np.float32)
    tilt = cv2.getPerspectiveTransform(RENDERER.arena_corners().astype(np.float32), corners)
    config = PerceptionConfig.from_yaml(image_width=640, image_height=480, arena_corners=corners.ravel().tolist())
    tilted = GridExtractor(config)
    rng = np.random.default_rng(5)
    for agent, obstacles in layouts(40, seed=31):
        heading = rng.uniform(-math.pi, math.pi)
        frame = cv2.warpPerspective(bgr(RENDERER.render_cell(agent, heading, obstacles)), tilt, (640, 480),
                                    flags=cv2.INTER_LINEAR, borderValue=(60, 70, 80))
        check_exact(tilted.extract(frame), agent, obstacles, heading)
    # the straight-down calibration does not fit this picture
    with pytest.raises(ValueError, match="640x480 but the calibration is for 640x512"):
        EXTRACTOR.extract(np.zeros((480, 640, 3), np.uint8))


# --------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("frame,error", [
    ([[0, 0, 0]], "must be a numpy array.*got list"),
    (np.zeros((512, 640, 3), np.float32), "dtype uint8, got float32"),
    (np.zeros((512, 640), np.uint8), "height x width x 3.*shape \\(512, 640\\)"),
    (np.zeros((512, 640, 4), np.uint8), "height x width x 3.*shape \\(512, 640, 4\\)"),
    (np.zeros((256, 320, 3), np.uint8), "frame is 320x256 but the calibration is for 640x512"),
])
def test_bad_frames_raise_value_errors_naming_the_problem(frame, error):
    with pytest.raises(ValueError, match=error):
        EXTRACTOR.extract(frame)


@pytest.mark.parametrize("override,error", [
    (dict(arena_corners=[0.0, 0.0, 640.0, 0.0, 640.0, 512.0]), "arena_corners must be a list of 8 numbers"),
    (dict(arena_corners=[640.0, 0.0, 0.0, 0.0, 0.0, 512.0, 640.0, 512.0]), "not a convex quadrilateral in the order"),
    (dict(arena_corners=[0.0, 0.0, 900.0, 0.0, 900.0, 512.0, 0.0, 512.0]), "outside the 640x512 frame"),
    (dict(obstacle_hue=[40, 200]), "obstacle_hue must lie in 0..179"),
    (dict(front_marker_min_value=300), "front_marker_min_value must lie in 0..255"),
    (dict(marker_separation_cells=[0.5, 0.2]), "marker_separation_cells must be 0 < min < max"),
    (dict(grid_pixels_per_cell=2), "grid_pixels_per_cell must be in 4..64"),
    (dict(body_min_fraction=0.0), "body_min_fraction must lie in \\(0, 1\\]"),
    (dict(image_width="640"), "image_width must be an integer, got '640'"),
    (dict(robot_search_margin_cells=3.0), "robot_search_margin_cells must lie in 0..2"),
    (dict(marker_candidates=0), "marker_candidates must be in 1..16"),
    (dict(marker_candidates=2.5), "marker_candidates must be an integer"),
])
def test_bad_configuration_is_refused_by_name(override, error):
    with pytest.raises(ConfigError, match=error):
        PerceptionConfig.from_yaml(**override)


def test_missing_parameters_are_named():
    values = dict(config.ros_parameters("perception.yaml", "perception"))
    del values["obstacle_hue"]
    with pytest.raises(ConfigError, match="missing: obstacle_hue"):
        PerceptionConfig.from_parameters(values)


# ----------------------------------------------------------- the YAML itself
def test_every_yaml_parameter_is_described_and_commented():
    text = config.config_path("perception.yaml").read_text().splitlines()
    names = set(config.ros_parameters("perception.yaml", "perception"))
    assert set(DESCRIPTIONS) <= names, f"extractor parameters without a default: {set(DESCRIPTIONS) - names}"
    for i, line in enumerate(text):
        match = re.match(r"^ {4}(\w+):", line)
        if match:
            assert text[i - 1].strip().startswith("#"), f"perception.yaml: {match.group(1)} has no comment above it"


def test_the_core_does_not_import_rclpy():
    code = "import sys, gridnav_perception.extractor; sys.exit('rclpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
