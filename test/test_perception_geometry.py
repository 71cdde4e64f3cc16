"""Perception's camera geometry (gridnav_perception.geometry): the camera's pose from the four clicked corners
and the lens's camera_info, the pose read on the marker plate's plane, and uncalibrated = the corners'
homography as before (issue "Real webcam frames, part 2").

The 3-D frames are the benchmark's (gridnav_sim.physical.webcam), a few fixed seeds each, with bounds looser
than the benchmark's figures (bench/perception_robustness.py, docs/results/perception.md).
"""

import math

import cv2
import numpy as np
import pytest

from gridnav_core import camera_info
from gridnav_core.camera_info import CameraInfo
from gridnav_core.config import ConfigError
from gridnav_core.gridworld import GridSpec, cell_size_m
from gridnav_perception import check_geometry
from gridnav_perception.extractor import GridExtractor
from gridnav_perception.geometry import CameraGeometry, FloorHomography
from gridnav_perception.settings import PerceptionConfig
from gridnav_sim.physical.webcam import WebcamScenes
from gridnav_sim.scene import OverheadView, SceneRenderer, SceneStyle, overhead_renderer

cv2.setNumThreads(1)
SPEC = GridSpec.from_config()
CELL_M = cell_size_m()


def tilted_camera(k1=-0.25):
    view = OverheadView(height_m=2.7, tilt_deg=20.0, tilt_azimuth_deg=230.0, roll_deg=3.0, k1=k1, k2=0.02,
                        square_pixels=True)
    return view.camera(SPEC, CELL_M, 640, 512, 36.0)


def corners_of(camera):
    w, h = SPEC.cols * CELL_M, SPEC.rows * CELL_M
    return camera.project(np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0]], float))


def test_the_camera_pose_from_four_corners_is_the_renderers_camera():
    camera = tilted_camera()
    info = CameraInfo.from_mapping(camera.camera_info())
    geometry = CameraGeometry(SPEC, corners_of(camera), info, CELL_M, 0.10)
    # where the camera is (cells; z up as the renderer has it) and how it is turned
    np.testing.assert_allclose(geometry.centre[:2], np.array(camera.position[:2]) / CELL_M, atol=1e-6)
    assert geometry.height_cells * CELL_M == pytest.approx(camera.position[2], abs=1e-6)
    assert geometry.tilt_deg == pytest.approx(20.0, abs=1e-4) and geometry.corner_residual_px < 1e-3
    # points at any height project as the renderer projects them, and come back to their plane
    rng = np.random.default_rng(2)
    xy = np.column_stack([rng.uniform(0, SPEC.cols, 40), rng.uniform(0, SPEC.rows, 40)])
    for z_m in (0.0, 0.10):
        ours = geometry.plane_to_image(xy, z_m / CELL_M)
        theirs = camera.project(np.column_stack([xy * CELL_M, np.full(len(xy), z_m)]))
        np.testing.assert_allclose(ours, theirs, atol=1e-6)
        np.testing.assert_allclose(geometry.project(np.column_stack([xy, np.full(len(xy), z_m / CELL_M)])), theirs,
                                   atol=1e-6)
        np.testing.assert_allclose(geometry.image_to_plane(ours, z_m / CELL_M), xy, atol=1e-6)
    # the per-frame projection (numpy) is OpenCV's for every term of both models it reads
    for d in ((-0.2, 0.03, 0.002, -0.001, 0.01), (-0.2, 0.03, 0.002, -0.001, 0.01, 0.05, 0.01, 0.002)):
        model = CameraInfo(640, 512, info.k, d, "plumb_bob" if len(d) == 5 else "rational_polynomial")
        other = CameraGeometry(SPEC, corners_of(camera), model, CELL_M, 0.10)
        np.testing.assert_allclose(other.plane_to_image(xy, other.h),
                                   other.project(np.column_stack([xy, np.full(len(xy), other.h)])), atol=1e-6)


def test_a_setup_that_cannot_be_is_refused_with_the_reason():
    camera = tilted_camera()
    info = CameraInfo.from_mapping(camera.camera_info())
    with pytest.raises(ConfigError, match="puts the marker plate at the camera"):
        CameraGeometry(SPEC, corners_of(camera), info, CELL_M, 2.6)
    with pytest.raises(ConfigError, match="uncalibrated"):
        CameraGeometry(SPEC, corners_of(camera), CameraInfo.uncalibrated(640, 512), CELL_M, 0.1)
    config = PerceptionConfig.from_yaml(image_width=800, image_height=600,
                                        arena_corners=corners_of(camera).ravel().tolist())
    with pytest.raises(ConfigError, match="is for 640x512 frames, but image_width x image_height is 800x600"):
        GridExtractor(config, SPEC, camera_info=info)
    with pytest.raises(ConfigError, match="marker_height_m must lie in 0..2"):
        PerceptionConfig.from_yaml(marker_height_m=-0.1)


def test_uncalibrated_is_the_corners_homography_and_says_what_it_does_not_correct():
    extractor = GridExtractor()
    assert not extractor.calibrated and isinstance(extractor.geometry, FloorHomography)
    assert "lens distortion and the marker's height are not corrected" in extractor.geometry.summary
    # a calibrated geometry of the sim's own flat, straight-down picture reads what the homography reads
    plan = overhead_renderer(SPEC)
    calibrated = GridExtractor(PerceptionConfig.from_yaml(marker_height_m=0.0), SPEC,
                               camera_info=CameraInfo.from_mapping(plan.camera.camera_info()))
    assert calibrated.calibrated
    rng = np.random.default_rng(4)
    for _ in range(6):
        agent = (int(rng.integers(1, SPEC.rows)), int(rng.integers(SPEC.cols)))
        obstacles = [o for o in [(2, 2), (5, 7), (3, 4), (6, 1)] if o != agent]
        frame = np.ascontiguousarray(plan.render(agent[1] + rng.uniform(0.2, 0.8), agent[0] + rng.uniform(0.2, 0.8),
                                                 rng.uniform(-math.pi, math.pi), obstacles)[:, :, ::-1])
        a, b = extractor.extract(frame), calibrated.extract(frame)
        assert np.array_equal(a.state, b.state) and np.array_equal(a.state, SPEC.encode(agent, obstacles, np.uint8))
        assert math.hypot(a.pose.x - b.pose.x, a.pose.y - b.pose.y) < 0.005
        assert abs(math.remainder(a.pose.heading - b.pose.heading, 2 * math.pi)) < math.radians(0.5)


@pytest.mark.parametrize("condition", ["tilt", "barrel", "robot anywhere"])
def test_calibrated_perception_reads_the_robots_floor_position_under_its_plate(condition):
    scenes = WebcamScenes(SPEC, condition, seed=21)
    errors = {"uncalibrated": [], "calibrated": []}
    cells_wrong = 0
    for _ in range(6):
        frame = scenes.draw()
        config = PerceptionConfig.from_yaml(arena_corners=frame.corners.ravel().tolist(),
                                            marker_height_m=frame.plate_height_m)
        info = CameraInfo.from_mapping(frame.camera_info)
        for name, extractor in (("uncalibrated", GridExtractor(config, SPEC)),
                                ("calibrated", GridExtractor(config, SPEC, camera_info=info))):
            detection = extractor.extract(frame.bgr)
            assert detection is not None, (condition, name, frame.settings)
            errors[name].append(math.hypot(detection.pose.x - frame.pose[0], detection.pose.y - frame.pose[1]))
            if name == "calibrated":
                cells_wrong += detection.cell != frame.agent
    # the frames carry the parallax and the lens (else this would prove nothing) ...
    assert np.median(errors["uncalibrated"]) > 0.08, errors
    # ... and calibrated perception removes them: the benchmark's figure is 0.03 median, 0.06 p95
    assert np.median(errors["calibrated"]) < 0.02 and max(errors["calibrated"]) < 0.04, errors
    assert cells_wrong == 0


def test_check_geometry_prints_the_setup_and_the_error_to_expect(tmp_path, capsys):
    camera = tilted_camera()
    path = camera_info.write(tmp_path / "camera_info.yaml", CameraInfo.from_mapping(camera.camera_info()))
    corners = ",".join(f"{v:.2f}" for v in corners_of(camera).ravel())
    assert check_geometry.main(["--camera-info", str(path), "--corners", corners, "--marker-height", "0.10"]) == 0
    out = capsys.readouterr().out
    assert "camera: 2.70 m above the floor" in out and "tilted 20.0 deg" in out
    calibrated = [float(v) for v in out.split("calibrated (camera_info_file")[1].split(":")[1].split("\n")[0]
                  .split("/")]
    uncalibrated = [float(v) for v in out.split("uncalibrated (camera_info_file ''):")[1].split(",")[0].split("/")]
    assert calibrated[1] < 0.08 and uncalibrated[0] > 0.15, out      # p95 with 1 px clicks; parallax + lens
    # a corner clicked 25 px off does not fit one pose: said, exit 1
    off = corners_of(camera)
    off[2] += [25.0, -10.0]
    assert check_geometry.main(["--camera-info", str(path), "--corners",
                                ",".join(f"{v:.2f}" for v in off.ravel())]) == 1
    assert "warning: the corners are" in capsys.readouterr().out
    # without a camera_info there is no pose to speak of
    assert check_geometry.main(["--corners", corners]) == 2
    assert "no camera_info" in capsys.readouterr().err


def test_the_renderers_plate_and_perceptions_default_height_are_the_same_robot():
    # the benchmark's frames draw the plate where perception's default marker_height_m says it is
    assert PerceptionConfig.from_yaml().marker_height_m == pytest.approx(
        WebcamScenes(SPEC, "base", seed=0).scene.plate_height_m)
    assert SceneStyle.from_config().plate_height_m == 0.0   # the sim's own picture stays flat
    assert isinstance(overhead_renderer(SPEC), SceneRenderer)
