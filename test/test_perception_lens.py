"""The lens calibration (gridnav_perception.lens, the calibrate_lens command): checkerboard pictures rendered by
gridnav_sim.scene through a known lens give back its K and D.

The board lies on the floor and the camera moves around it (the same as a board moved in front of a fixed
camera): 0.35-0.7 m away, tilted up to 40 degrees, the board in every part of the frame, the pictures a little
blurred and noisy. Stated tolerances: the focal lengths within 0.5%, the principal point within 2 px, k1
within 0.02 and k2 within 0.03 of the lens's; the lens as a whole (K and D together) within 1 px everywhere in
the frame (a pixel undistorted with the recovered calibration and distorted back with the true one lands
within 1 px of where it started; what is left is mostly the principal point's few tenths of a pixel); and what
perception makes of it: with the recovered camera_info and the corners of an arena seen through the true lens,
every point of the marker plate's plane within 0.01 cell of the truth (the corners' pose absorbs the rest).
"""

import math

import cv2
import numpy as np
import pytest
import yaml

from gridnav_core import camera_info
from gridnav_core.gridworld import GridSpec, cell_size_m
from gridnav_perception import calibrate_lens
from gridnav_perception.geometry import CameraGeometry
from gridnav_perception.lens import ViewPicker, calibrate, coverage, find_board, parse_board
from gridnav_sim.scene import Lens, OverheadView, PinholeCamera, checkerboard, floor_picture

cv2.setNumThreads(1)
LENS = Lens(640, 512, 520.0, 523.0, 324.5, 250.0, k1=-0.24, k2=0.05)   # a cheap wide-angle webcam
PATTERN, SQUARE_PX, SQUARE_M = (9, 6), 24, 0.03
BOARD = checkerboard(PATTERN, SQUARE_PX)
MPP = SQUARE_M / SQUARE_PX
VIEWS = 16


def board_views(n: int, seed: int) -> list[np.ndarray]:
    """``n`` BGR pictures of the whole board, its centre in turn near each of nine places of the frame (its
    corners and edges too: the lens bends most there), from 0.35-0.7 m, tilted up to 40 degrees."""
    rng = np.random.default_rng(seed)
    w, h = BOARD.shape[1] * MPP, BOARD.shape[0] * MPP
    centre = np.array([w / 2, h / 2, 0.0])
    outline = np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0]], float)
    places = [(sx, sy) for sy in (-1, 0, 1) for sx in (-1, 0, 1)]
    pictures = []
    while len(pictures) < n:
        distance, tilt, azimuth = rng.uniform(0.35, 0.7), math.radians(rng.uniform(0, 40)), rng.uniform(0, 2 * math.pi)
        position = centre + distance * np.array([math.sin(tilt) * math.cos(azimuth),
                                                 math.sin(tilt) * math.sin(azimuth), math.cos(tilt)])
        straight = PinholeCamera.looking_at(LENS, position, centre, roll_deg=rng.uniform(-30, 30))
        # turn the camera so that the board's centre is seen at the place's pixel
        sx, sy = places[len(pictures) % len(places)]
        pixel = np.array([[[320 + sx * 0.3 * 640 * rng.uniform(0.7, 1.0), 256 + sy * 0.3 * 512 * rng.uniform(0.7, 1.0)]]])
        ray = np.append(cv2.undistortPoints(pixel, LENS.camera_matrix, LENS.distortion).ravel(), 1.0)
        ray /= np.linalg.norm(ray)
        axis = np.cross([0.0, 0.0, 1.0], ray)
        turn = cv2.Rodrigues(axis / max(np.linalg.norm(axis), 1e-12) * math.acos(ray[2]))[0]
        camera = PinholeCamera(LENS, straight.position, tuple(map(tuple, turn @ straight.rotation)))
        uv = camera.project(outline)
        if not (np.all(np.isfinite(uv)) and uv[:, 0].min() > 8 and uv[:, 0].max() < 632 and uv[:, 1].min() > 8
                and uv[:, 1].max() < 504):
            continue        # a board cut by the frame's edge: a user would not keep that picture
        rgb = cv2.GaussianBlur(floor_picture(camera, BOARD, MPP), (0, 0), 0.6)
        noisy = np.clip(rgb + rng.normal(0.0, 2.0, rgb.shape), 0, 255).astype(np.uint8)
        pictures.append(np.ascontiguousarray(noisy[:, :, ::-1]))
    return pictures


def lens_error_px(k: np.ndarray, d: np.ndarray) -> float:
    """Largest distance over the frame between a pixel and its round trip: undistorted with (k, d), distorted
    back with the true lens."""
    u, v = np.meshgrid(np.linspace(0, 639, 33), np.linspace(0, 511, 27))
    pixels = np.column_stack([u.ravel(), v.ravel()]).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(pixels, k, d, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12))
    back, _ = cv2.projectPoints(np.column_stack([ideal.reshape(-1, 2), np.ones(len(pixels))]), np.zeros(3),
                                np.zeros(3), LENS.camera_matrix, LENS.distortion)
    return float(np.max(np.linalg.norm(back.reshape(-1, 2) - pixels.reshape(-1, 2), axis=1)))


def floor_error_cells(info) -> float:
    """Largest error (cells) of marker-plane points of an arena seen through the true lens, read with ``info``."""
    spec, cell = GridSpec.from_config(), cell_size_m()
    fitted = OverheadView(height_m=2.3, tilt_deg=12.0, tilt_azimuth_deg=200.0, roll_deg=0.0, k1=0.0, k2=0.0,
                          square_pixels=True).camera(spec, cell, 640, 512, 30)
    camera = PinholeCamera(LENS, fitted.position, fitted.axes)     # the arena fits the frame at this lens too
    w, h = spec.cols * cell, spec.rows * cell
    corners = camera.project(np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0]], float))
    geometry = CameraGeometry(spec, corners, info, cell, 0.10)
    xy = np.column_stack([np.random.default_rng(0).uniform(0, spec.cols, 300),
                          np.random.default_rng(1).uniform(0, spec.rows, 300)])
    pixels = camera.project(np.column_stack([xy * cell, np.full(len(xy), 0.10)]))
    return float(np.max(np.linalg.norm(geometry.image_to_plane(pixels, geometry.h) - xy, axis=1)))


@pytest.fixture(scope="module")
def pictures():
    return board_views(VIEWS, seed=7)


def test_rendered_board_pictures_give_back_the_lens(pictures, tmp_path):
    for i, picture in enumerate(pictures):
        cv2.imwrite(str(tmp_path / f"board{i:02d}.png"), picture)
    cv2.imwrite(str(tmp_path / "empty.png"), np.full((512, 640, 3), 128, np.uint8))   # no board: skipped
    out = tmp_path / "camera_info.yaml"
    assert calibrate_lens.main([str(tmp_path), "--board", "9x6", "--square", str(SQUARE_M), "--out", str(out)]) == 0
    info = camera_info.read(out)
    assert (info.width, info.height, info.distortion_model, len(info.d)) == (640, 512, "plumb_bob", 5)
    k, d = np.array(info.k).reshape(3, 3), np.array(info.d)
    assert k[0, 0] == pytest.approx(LENS.fx, rel=0.005) and k[1, 1] == pytest.approx(LENS.fy, rel=0.005)
    assert abs(k[0, 2] - LENS.cx) < 2.0 and abs(k[1, 2] - LENS.cy) < 2.0
    assert d[0] == pytest.approx(LENS.k1, abs=0.02) and d[1] == pytest.approx(LENS.k2, abs=0.03)
    assert d[4] == 0.0     # k3 is not fitted (ROS's default)
    assert lens_error_px(k, d) < 1.0
    assert floor_error_cells(info) < 0.01
    # the file says how it was made, and is camera_info_manager's format
    text = out.read_text()
    assert text.startswith("# arena_camera: ") and "RMS reprojection error" in text
    assert set(yaml.safe_load(text)) == {"image_width", "image_height", "camera_name", "camera_matrix",
                                         "distortion_model", "distortion_coefficients", "rectification_matrix",
                                         "projection_matrix"}


def test_the_fit_reports_its_error_and_coverage_and_refuses_too_few_views(pictures):
    views = [find_board(p, PATTERN) for p in pictures]
    assert all(v is not None for v in views)
    result = calibrate(views, PATTERN, SQUARE_M, 640, 512)
    assert result.rms_px < 0.2 and result.views == VIEWS and result.coverage >= 0.75
    assert any(line.startswith("views: 16; RMS reprojection error") for line in result.report())
    # one corner of the frame only: the coverage says so
    assert coverage([np.array([[[10.0, 10.0]], [[100.0, 90.0]]])], 640, 512) == pytest.approx(1 / 16)
    with pytest.raises(ValueError, match="at least 6 are needed"):
        calibrate(views[:3], PATTERN, SQUARE_M, 640, 512)


def test_a_board_held_still_is_one_view_and_bad_input_is_named(pictures, tmp_path, capsys):
    picker = ViewPicker(640, 512)
    corners = find_board(pictures[0], PATTERN)
    assert picker.offer(corners) and not picker.offer(corners + 0.5) and picker.offer(find_board(pictures[1], PATTERN))
    for text in ("9", "9x9", "2x5", "axb"):
        with pytest.raises(ValueError):
            parse_board(text)
    assert find_board(pictures[0], (7, 5)) is None                # another board than the printed one
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"still{i}.png"), pictures[0])
    assert calibrate_lens.main([str(tmp_path), "--board", "9x6", "--square", "0.03",
                                "--out", str(tmp_path / "x.yaml")]) == 1
    assert "only 1 different views" in capsys.readouterr().err
    assert calibrate_lens.main([str(tmp_path / "nothing"), "--board", "9x6", "--square", "0.03"]) == 2
    assert "no such file or folder" in capsys.readouterr().err
    # the board to print: squares of 22 mm at 300 dpi, found as the board it says it is
    board = tmp_path / "board.png"
    assert calibrate_lens.main(["--make-board", str(board), "--board", "9x6", "--square", "0.022"]) == 0
    printed = cv2.imread(str(board))
    assert printed.shape[:2] == (9 * 260, 12 * 260)       # 22 mm = 260 dots; a square of white around
    assert find_board(cv2.resize(printed, (640, 480), interpolation=cv2.INTER_AREA), PATTERN) is not None
