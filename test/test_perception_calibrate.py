"""The calibration helper: reads a picture, reports what perception sees, draws it."""

import math
import re

import cv2
import numpy as np
import pytest

from gridnav_perception import calibrate
from gridnav_core.gridworld import GridSpec
from gridnav_sim.render import ArenaRenderer

RENDERER = ArenaRenderer(GridSpec.from_config())
OBSTACLES = [(2, 2), (3, 5)]


@pytest.fixture
def picture(tmp_path):
    path = tmp_path / "arena.png"
    cv2.imwrite(str(path), RENDERER.render_cell((6, 7), 1.2, OBSTACLES)[:, :, ::-1])
    return path


def test_a_straight_down_picture_is_read_and_annotated(picture, tmp_path, capsys):
    out = tmp_path / "annotated.png"
    assert calibrate.main([str(picture), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "robot: cell (row 6, col 7)" in text
    heading = float(re.search(r"heading (-?[\d.]+) deg clockwise from north", text).group(1))
    assert abs(heading - math.degrees(1.2)) < 4.0, text
    assert "obstacles: [(2, 2), (3, 5)]" in text
    assert "arena_corners: [0.0, 0.0, 640.0, 0.0, 640.0, 512.0, 0.0, 512.0]" in text
    annotated = cv2.imread(str(out))
    assert annotated.shape == (512, 640, 3)
    # the grid and the obstacle outlines are drawn: the picture changed
    assert np.count_nonzero(np.any(annotated != cv2.imread(str(picture)), axis=2)) > 1000


def test_a_tilted_picture_needs_its_corners(picture, tmp_path, capsys):
    corners = np.array([[95, 40], [585, 70], [620, 455], [30, 420]], np.float32)
    tilt = cv2.getPerspectiveTransform(RENDERER.arena_corners().astype(np.float32), corners)
    tilted = tmp_path / "tilted.png"
    cv2.imwrite(str(tilted), cv2.warpPerspective(cv2.imread(str(picture)), tilt, (640, 480)))
    assert calibrate.main([str(tilted)]) == 2
    assert "640x480 but the calibration is for 640x512" in capsys.readouterr().err
    canonical = tmp_path / "top.png"
    corner_text = ",".join(str(v) for v in corners.ravel())
    assert calibrate.main([str(tilted), "--corners", corner_text, "--canonical", str(canonical)]) == 0
    text = capsys.readouterr().out
    assert "robot: cell (row 6, col 7)" in text and "obstacles: [(2, 2), (3, 5)]" in text
    assert "image_height: 480" in text and "arena_corners: [95.0, 40.0, 585.0, 70.0" in text
    assert cv2.imread(str(canonical)).shape == (128, 160, 3)


def test_no_robot_and_bad_input_give_their_exit_status(tmp_path, capsys):
    empty = tmp_path / "empty.png"
    cv2.imwrite(str(empty), RENDERER.background(OBSTACLES)[:, :, ::-1])
    assert calibrate.main([str(empty)]) == 1
    assert "robot: NOT FOUND" in capsys.readouterr().out
    assert calibrate.main([str(tmp_path / "missing.png")]) == 2
    assert "cannot read an image" in capsys.readouterr().err
    assert calibrate.main([str(empty), "--set", "obstacle_hue=[40, 300]"]) == 2
    assert "obstacle_hue must lie in 0..179" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        calibrate.main([str(empty), "--corners", "1,2,3"])
    assert "corners must be 8 numbers" in capsys.readouterr().err
