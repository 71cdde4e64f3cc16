"""Perception at the arena's edge and among look-alike colours: the margin search and the marker pair
that passes the separation and body checks (issue "Real webcam frames, part 1", goals 3-5).

Fixed seeds, so every run sees the same frames; the bounds are looser than the benchmark's
(bench/perception_robustness.py, docs/results/perception.md), which runs hundreds of layouts.
"""

import math

import cv2
import numpy as np
import pytest

from gridnav_core.gridworld import GridSpec
from gridnav_perception.extractor import GridExtractor
from gridnav_perception.settings import PerceptionConfig
from gridnav_sim.physical.webcam import WebcamScenes
from gridnav_sim.render import ArenaRenderer, RenderStyle

cv2.setNumThreads(1)
SPEC = GridSpec.from_config()
BEFORE = dict(robot_search_margin_cells=0.0, marker_candidates=1)   # the arena only, the largest blobs
FRAMES = 25


def bgr(rgb):
    return np.ascontiguousarray(rgb[:, :, ::-1])


def outcomes(condition, seed):
    """(outcome now, outcome with the search of before) per frame: exact | wrong | none."""
    scenes = WebcamScenes(SPEC, condition, seed=seed)
    result = []
    for _ in range(FRAMES):
        frame = scenes.draw()
        truth = SPEC.encode(frame.agent, frame.obstacles, np.uint8)
        pair = []
        for extra in ({}, BEFORE):
            config = PerceptionConfig.from_yaml(arena_corners=frame.corners.ravel().tolist(), **extra)
            d = GridExtractor(config, SPEC).extract(frame.bgr)
            pair.append("none" if d is None else "exact" if np.array_equal(d.state, truth) else "wrong")
        result.append(tuple(pair))
    return result


@pytest.mark.parametrize("condition", ["robot at the border", "look-alikes"])
def test_fixed_seed_webcam_frames_give_a_state_and_never_a_new_wrong_one(condition):
    frames = outcomes(condition, seed=11)
    now = [a for a, _ in frames]
    before = [b for _, b in frames]
    summary = (f"{condition}: now {[now.count(o) for o in ('exact', 'wrong', 'none')]}, before "
               f"{[before.count(o) for o in ('exact', 'wrong', 'none')]} (exact, wrong, none)")
    # the frames are hard for the old search (else this test would prove nothing) ...
    assert before.count("none") >= 0.2 * FRAMES, summary
    # ... and the new one finds the robot in nearly all of them, never wrongly
    assert now.count("none") <= 0.05 * FRAMES, summary
    assert not any(a == "wrong" and b != "wrong" for a, b in frames), summary
    if condition == "look-alikes":
        assert now.count("wrong") == 0, summary


# ----------------------------------------------------- the same, on the plan's frames
PLAN = ArenaRenderer(SPEC, RenderStyle.from_config(margin_px=48))   # a view with 48 pixels around the arena
PLAN_CONFIG = dict(arena_corners=PLAN.arena_corners().ravel().tolist())


def paint(frame, x, y, radius_cells, rgb):
    u, v = PLAN.to_pixels(x, y)
    cv2.circle(frame, (round(u), round(v)), round(radius_cells * PLAN.cell_h), tuple(int(c) for c in rgb[::-1]), -1)


@pytest.mark.parametrize("colour", ["marker_front_rgb", "marker_rear_rgb"])
def test_a_larger_red_or_blue_object_does_not_hide_the_robot(colour):
    obstacles = [(3, 3), (6, 8)]
    frame = bgr(PLAN.render_cell((5, 2), 0.6, obstacles))
    paint(frame, 8.0, 1.6, 0.35, getattr(PLAN.style, colour))       # a shoe, much larger than a marker
    paint(frame, 0.3, 7.4, 0.25, getattr(PLAN.style, colour))       # and another
    assert GridExtractor(PerceptionConfig.from_yaml(**PLAN_CONFIG, **BEFORE)).extract(frame) is None
    detection = GridExtractor(PerceptionConfig.from_yaml(**PLAN_CONFIG)).extract(frame)
    assert np.array_equal(detection.state, SPEC.encode((5, 2), obstacles, np.uint8))
    assert abs(math.remainder(detection.pose.heading - 0.6, 2 * math.pi)) < math.radians(4)


def test_a_look_alike_beside_the_robot_is_not_taken_for_its_marker():
    # a red object a marker's distance from the blue marker, on the floor: no dark body around that pair
    frame = bgr(PLAN.render(4.5, 4.5, 0.0, []))      # facing north: rear (blue) marker at y = 4.69
    paint(frame, 4.5 + 0.45, 4.69 + 0.1, 0.16, PLAN.style.marker_front_rgb)
    detection = GridExtractor(PerceptionConfig.from_yaml(**PLAN_CONFIG)).extract(frame)
    assert detection is not None and abs(detection.pose.heading) < math.radians(4)
    assert math.hypot(detection.pose.x - 4.5, detection.pose.y - 4.5) < 0.03


@pytest.mark.parametrize("x,y,cell", [(0.08, 3.5, (3, 0)), (9.92, 5.5, (5, 9)), (6.5, 0.06, (0, 6)),
                                      (0.04, 7.96, (7, 0))])
def test_a_robot_overhanging_the_border_is_found_in_the_margin(x, y, cell):
    heading = math.atan2(0.5 - x / SPEC.cols, 0.5 - y / SPEC.rows)   # any heading; here inwards-ish
    frame = bgr(PLAN.render(x, y, heading, [(2, 5)]))
    assert GridExtractor(PerceptionConfig.from_yaml(**PLAN_CONFIG, **BEFORE)).extract(frame) is None
    detection = GridExtractor(PerceptionConfig.from_yaml(**PLAN_CONFIG)).extract(frame)
    assert detection is not None and detection.cell == cell
    assert np.array_equal(detection.state, SPEC.encode(cell, [(2, 5)], np.uint8))
    assert math.hypot(detection.pose.x - x, detection.pose.y - y) < 0.03


def test_a_robot_wholly_beyond_the_search_margin_gives_no_state():
    frame = bgr(PLAN.render(4.3, -0.7, math.pi / 2, [(2, 5)]))    # its markers 0.57-0.83 cell beyond the border
    assert GridExtractor(PerceptionConfig.from_yaml(**PLAN_CONFIG, robot_search_margin_cells=0.5)).extract(frame) is None
    found = GridExtractor(PerceptionConfig.from_yaml(**PLAN_CONFIG, robot_search_margin_cells=0.85)).extract(frame)
    assert found is not None and found.cell == (0, 4)        # within a wider margin: the nearest border cell
