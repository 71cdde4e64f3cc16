"""Colour calibration from a picture of a known layout, and the check that tells a colour is near its threshold.

The webcam frames are fixed-seed frames of gridnav_sim.physical.webcam's conditions; the benchmark
(bench/perception_robustness.py, docs/results/perception.md) runs hundreds of them.
"""

import re

import cv2
import numpy as np
import pytest

from gridnav_core import camera_info
from gridnav_core.camera_info import CameraInfo
from gridnav_core.gridworld import GridSpec
from gridnav_perception import calibrate, colour_calibration
from gridnav_perception.colour_margins import colour_margins, marginal
from gridnav_perception.extractor import GridExtractor
from gridnav_perception.settings import PerceptionConfig
from gridnav_sim.physical.webcam import WebcamScenes
from gridnav_sim.render import ArenaRenderer, RenderStyle

cv2.setNumThreads(1)
SPEC = GridSpec.from_config()
PLAN = ArenaRenderer(SPEC)
OBSTACLES = [(2, 2), (3, 5), (5, 8), (1, 7)]


def bgr(rgb):
    return np.ascontiguousarray(rgb[:, :, ::-1])


def corners(frame):
    return ",".join(f"{v:.2f}" for v in frame.corners.ravel())


def outcome(extractor, frame):
    d = extractor.extract(frame.bgr)
    if d is None:
        return "none"
    return "exact" if np.array_equal(d.state, SPEC.encode(frame.agent, frame.obstacles, np.uint8)) else "wrong"


def test_calibrate_on_a_low_saturation_frame_gives_thresholds_that_read_other_layouts_right(tmp_path, capsys):
    scenes = WebcamScenes(SPEC, "low saturation", seed=21)
    frame = scenes.draw()
    while len(frame.obstacles) < 4:
        frame = scenes.draw()
    png, settings = tmp_path / "arena.png", tmp_path / "my_camera.yaml"
    cv2.imwrite(str(png), frame.bgr)
    status = calibrate.main([str(png), "--corners", corners(frame), "--robot", f"{frame.agent[0]},{frame.agent[1]}",
                             "--obstacles", " ".join(f"{r},{c}" for r, c in frame.obstacles),
                             "--write", str(settings)])
    text = capsys.readouterr().out
    assert status == 0, text
    # every threshold is printed with its margin on both sides (or why there is no other side)
    for name in ("obstacle_min_saturation", "front_marker_min_saturation", "rear_marker_hue low",
                 "body_max_value_ratio", "body_min_fraction"):
        assert re.search(rf"{name} [\d.]+: .*\(margin [\d.]+\)", text), (name, text)
    written = calibrate.read_settings(settings)
    assert written["arena_corners"] == [round(v, 1) for v in frame.corners.ravel().tolist()]
    thresholds = {k: v for k, v in written.items() if k not in ("image_width", "image_height", "arena_corners")}
    assert thresholds["obstacle_min_saturation"] < 90    # below today's default, which cuts pale boxes off
    # Other layouts of the same condition, read with the file's thresholds (and each frame's own corners)
    others = WebcamScenes(SPEC, "low saturation", seed=22)
    default, calibrated = [], []
    for _ in range(10):
        f = others.draw()
        default.append(outcome(GridExtractor(PerceptionConfig.from_yaml(arena_corners=f.corners.ravel().tolist())), f))
        calibrated.append(outcome(GridExtractor(PerceptionConfig.from_yaml(arena_corners=f.corners.ravel().tolist(),
                                                                           **thresholds)), f))
    assert default.count("wrong") >= 2, default          # the frames are hard for the defaults ...
    assert calibrated == ["exact"] * 10, calibrated       # ... and every one is read right when calibrated


def test_a_parameter_file_that_exists_keeps_its_other_values(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("/perception:\n  ros__parameters:\n    log_throttle_s: 5.0\n    obstacle_min_saturation: 90\n"
                    "/agent:\n  ros__parameters:\n    mode: train\n")
    calibrate.write_settings(path, {"obstacle_min_saturation": 40, "obstacle_hue": [35, 85]}, ["a.png"])
    assert calibrate.read_settings(path) == {"log_throttle_s": 5.0, "obstacle_min_saturation": 40,
                                             "obstacle_hue": [35, 85]}
    assert "mode: train" in path.read_text()


def plan_frame(robot=(5, 2), heading=0.7, obstacles=OBSTACLES, **style):
    renderer = ArenaRenderer(SPEC, RenderStyle.from_config(**style)) if style else PLAN
    return bgr(renderer.render_cell(robot, heading, obstacles))


def estimate(frame, robot=(5, 2), obstacles=OBSTACLES):
    return colour_calibration.estimate([(GridExtractor(PerceptionConfig.from_yaml(), SPEC), frame, robot, obstacles)])


def test_each_threshold_lies_between_its_class_and_the_others():
    calibration = estimate(plan_frame())
    for colour in calibration.colours:
        for t in colour.thresholds:
            own, other = t.room
            assert own > 0, (colour.colour, t)
            assert other is None or other > 0, (colour.colour, t)
    values = calibration.parameters()
    # the plan's green (saturation 210) and the grey floor (0): the least saturation well between
    assert 10 < values["obstacle_min_saturation"] < 200
    # an obstacle cell is about 0.56 green (a box 0.75 cell wide), a free one 0: the cell share half way
    share = calibration.cell_share
    assert share.name == "obstacle_min_fraction" and min(share.room) > 0.2, share
    assert values["obstacle_min_fraction"] == pytest.approx((share.own_edge + share.other_edge) / 2, abs=1e-3)
    detection = GridExtractor(PerceptionConfig.from_yaml(**values), SPEC).extract(plan_frame())
    assert np.array_equal(detection.state, SPEC.encode((5, 2), OBSTACLES, np.uint8))


def test_overlapping_classes_are_refused_with_the_reason(tmp_path, capsys):
    # greyish "obstacles" on a grey floor, through sensor noise: no saturation keeps them and leaves the floor out
    frame = plan_frame(obstacle_rgb=(190, 200, 190))
    grey = np.clip(frame + np.random.default_rng(0).normal(0.0, 6.0, frame.shape), 0, 255).astype(np.uint8)
    with pytest.raises(colour_calibration.Refused, match=r"obstacle green and floor overlap"):
        estimate(grey)
    png = tmp_path / "grey.png"
    cv2.imwrite(str(png), grey)
    assert calibrate.main([str(png), "--robot", "5,2", "--obstacles", "2,2 3,5 5,8 1,7"]) == 3
    assert "refused: obstacle green and floor overlap" in capsys.readouterr().err


def test_a_picture_that_is_not_the_layout_given_is_refused():
    frame = plan_frame()
    with pytest.raises(colour_calibration.Refused, match=r"cell \(5, 8\) is \d+% green but is not among the obstacles"):
        estimate(frame, obstacles=[(2, 2), (3, 5), (1, 7)])
    with pytest.raises(colour_calibration.Refused, match=r"no red marker found around the robot's cell \(0, 0\)"):
        estimate(frame, robot=(0, 0))
    with pytest.raises(ValueError, match=r"cell \(9, 0\) is outside the 8x10 grid"):
        estimate(frame, robot=(9, 0))


def test_calibrate_takes_cells_and_says_what_is_wrong_with_them(tmp_path, capsys):
    assert calibrate.parse_cells("2,2 3,5") == calibrate.parse_cells("2,2;3,5") == [(2, 2), (3, 5)]
    assert calibrate.parse_cells("none") == []
    with pytest.raises(SystemExit):
        calibrate.main(["x.png", "--robot", "5"])
    assert "a cell is ROW,COL" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        calibrate.main(["x.png", "--write", str(tmp_path / "w.yaml")])
    assert "--obstacles and --write go with --robot" in capsys.readouterr().err


# ------------------------------------------------------------------ colour margins
def margins_of(frame, **thresholds):
    extractor = GridExtractor(PerceptionConfig.from_yaml(**thresholds), SPEC)
    return {m.colour: m for m in colour_margins(extractor, frame, extractor.extract(frame), 10)}


def test_colours_well_inside_their_thresholds_give_no_warning():
    margins = margins_of(plan_frame())
    assert set(margins) == {"obstacle green", "red marker", "blue marker", "robot body"}
    assert all(m.pixels > 30 for m in margins.values()), margins
    assert marginal(list(margins.values()), 0.10) == []


@pytest.mark.parametrize("setting, colour, threshold", [
    ({"obstacle_min_saturation": 205}, "obstacle green", "obstacle_min_saturation"),   # green's saturation: 210
    ({"obstacle_hue": [58, 85]}, "obstacle green", "obstacle_hue (low end)"),          # green's hue: 62
    ({"front_marker_min_value": 215}, "red marker", "front_marker_min_value"),         # red's value: 220
    ({"rear_marker_hue": [100, 116]}, "blue marker", "rear_marker_hue (high end)"),    # blue's hue: 112
    ({"body_max_value_ratio": 0.32}, "robot body", "body_max_value_ratio"),            # body 60 on a 200 floor
])
def test_a_threshold_near_a_colour_is_named_with_the_share(setting, colour, threshold):
    margins = margins_of(plan_frame(), **setting)
    warned = marginal(list(margins.values()), 0.10)
    assert [m.colour for m in warned] == [colour], margins
    assert warned[0].threshold == threshold and warned[0].share > 0.5, warned[0]
    assert re.match(rf"{colour}: \d+% of its pixels within 10 of {re.escape(threshold)}", warned[0].describe(10))


def test_without_the_robot_only_obstacle_green_is_checked():
    frame = bgr(PLAN.background(OBSTACLES))
    extractor = GridExtractor(PerceptionConfig.from_yaml(obstacle_min_saturation=205), SPEC)
    margins = colour_margins(extractor, frame, extractor.extract(frame), 10)
    assert [m.colour for m in margins] == ["obstacle green"] and margins[0].share > 0.5


def test_a_few_pictures_of_the_layout_give_thresholds_that_fit_them_all(tmp_path, capsys):
    clear = plan_frame()
    hsv = cv2.cvtColor(clear, cv2.COLOR_BGR2HSV)
    hsv[:, :, 1] = (hsv[:, :, 1] * 0.45).astype(np.uint8)      # the same layout, the camera's colours paler
    pale = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
    alone = estimate(clear).parameters()
    both = colour_calibration.estimate([(GridExtractor(PerceptionConfig.from_yaml(), SPEC), f, (5, 2), OBSTACLES)
                                        for f in (clear, pale)]).parameters()
    assert both["obstacle_min_saturation"] < alone["obstacle_min_saturation"]
    truth = SPEC.encode((5, 2), OBSTACLES, np.uint8)
    assert GridExtractor(PerceptionConfig.from_yaml(**alone), SPEC).extract(pale) is None or not np.array_equal(
        GridExtractor(PerceptionConfig.from_yaml(**alone), SPEC).extract(pale).state, truth)
    for frame in (clear, pale):
        assert np.array_equal(GridExtractor(PerceptionConfig.from_yaml(**both), SPEC).extract(frame).state, truth)
    # the command takes them as several pictures of one layout
    paths = [tmp_path / "clear.png", tmp_path / "pale.png"]
    for path, frame in zip(paths, (clear, pale)):
        cv2.imwrite(str(path), frame)
    assert calibrate.main([*map(str, paths), "--robot", "5,2", "--obstacles", "2,2 3,5 5,8 1,7"]) == 0
    text = capsys.readouterr().out
    assert "from 2 picture(s)" in text and text.count("as the layout says") == 2, text
    assert f"obstacle_min_saturation: {both['obstacle_min_saturation']}" in text


def test_with_a_camera_info_the_colour_check_looks_at_the_markers_on_their_plane():
    # Tilted camera, plate 0.10 m up: on the floor's homography the plate appears up to a third of a cell
    # away from the floor point under it (the pose, calibrated); the colour check must look where perception
    # measured the markers (the plate's plane), or it misses a marker (it did, in 2 of these 8 frames).
    scenes = WebcamScenes(SPEC, "tilt", seed=21)
    for _ in range(8):
        frame = scenes.draw()
        config = PerceptionConfig.from_yaml(arena_corners=frame.corners.ravel().tolist(),
                                            marker_height_m=frame.plate_height_m)
        extractor = GridExtractor(config, SPEC, camera_info=CameraInfo.from_mapping(frame.camera_info))
        detection = extractor.extract(frame.bgr)
        assert detection is not None
        pixels = {m.colour: m.pixels for m in colour_margins(extractor, frame.bgr, detection, 10.0)}
        assert pixels["red marker"] >= 50 and pixels["blue marker"] >= 50, pixels


def test_calibrate_with_a_camera_info_writes_it_and_its_thresholds_read_calibrated_frames(tmp_path, capsys):
    scenes = WebcamScenes(SPEC, "barrel", seed=21)
    frame = scenes.draw()
    while len(frame.obstacles) < 4:
        frame = scenes.draw()
    png, settings = tmp_path / "arena.png", tmp_path / "my_camera.yaml"
    cv2.imwrite(str(png), frame.bgr)
    lens = camera_info.write(tmp_path / "camera_info.yaml", CameraInfo.from_mapping(frame.camera_info))
    status = calibrate.main([str(png), "--corners", corners(frame), "--robot", f"{frame.agent[0]},{frame.agent[1]}",
                             "--obstacles", " ".join(f"{r},{c}" for r, c in frame.obstacles),
                             "--set", f"camera_info_file={lens}", "--set", f"marker_height_m={frame.plate_height_m}",
                             "--write", str(settings)])
    text = capsys.readouterr().out
    assert status == 0, text
    assert "as the layout says" in text
    written = calibrate.read_settings(settings)
    assert written["camera_info_file"] == str(lens) and written["marker_height_m"] == frame.plate_height_m
    # other layouts, each with its own camera: read with the thresholds and that camera's geometry
    others = WebcamScenes(SPEC, "barrel", seed=22)
    thresholds = {k: v for k, v in written.items()
                  if k not in ("image_width", "image_height", "arena_corners", "camera_info_file")}
    read = []
    for _ in range(6):
        f = others.draw()
        config = PerceptionConfig.from_yaml(arena_corners=f.corners.ravel().tolist(), **thresholds)
        read.append(outcome(GridExtractor(config, SPEC, camera_info=CameraInfo.from_mapping(f.camera_info)), f))
    assert read == ["exact"] * 6, read
