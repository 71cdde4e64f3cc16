"""gridnav_sim.scene: the pinhole scene renderer, its default view (the plan, pixel for pixel), its
geometry (projection, distortion, parallax, occlusion, a camera on the robot) and the webcam effects."""

import hashlib
import math

import cv2
import numpy as np
import pytest

from gridnav_core import config
from gridnav_core.config import ConfigError
from gridnav_core.gridworld import GridSpec, cell_size_m
from gridnav_perception.extractor import GridExtractor
from gridnav_perception.settings import PerceptionConfig
from gridnav_sim.physical.camera import CameraModel, CameraNoise, FrameEffects, marker_discs
from gridnav_sim.render import ArenaRenderer, RenderStyle
from gridnav_sim.scene import (Lens, OverheadView, PinholeCamera, Prism, SceneRenderer, SceneStyle, box_footprint,
                               overhead_renderer)

SPEC = GridSpec.from_config()
ARENA = config.load("arena.yaml")
CELL_M = cell_size_m()
STYLE = RenderStyle.from_config()
FLAT = SceneStyle.from_config()
RAISED = SceneStyle.from_config(obstacle_height_m=0.12, plate_height_m=0.10)


def view(**changes) -> OverheadView:
    return OverheadView.from_config(ARENA, **changes)


def digest(frame: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(frame).tobytes()).hexdigest()[:16]


def bgr(rgb):
    return np.ascontiguousarray(rgb[:, :, ::-1])


# ----------------------------------------------------------- today's picture stays
# sha256 (first 16 hex digits) of frames the plan renderer drew before the 3-D renderer
# existed (commit aed368e): today's tests and figures stand on these pictures.
PLAN_FRAMES = {
    (3.5, 4.5, 1.0, ((2, 2),)): "467ab1c56bdc4296",
    (0.4, 7.6, -2.3, ((1, 1), (7, 9), (4, 4))): "9e43d2498eb89baa",
    (9.62, 0.3, 0.0, ()): "772caa5a2a867919",
    (5.01, 3.99, math.pi, ((3, 5), (4, 5), (5, 5), (6, 2))): "8bc0cbe12839b5bb",
}


@pytest.mark.parametrize("pose", PLAN_FRAMES, ids=range(len(PLAN_FRAMES)))
def test_the_sims_default_frames_are_the_plan_pixel_for_pixel(pose):
    x, y, heading, obstacles = pose
    plan = ArenaRenderer(SPEC)
    sim = overhead_renderer(SPEC)          # what the sim node draws with
    assert isinstance(sim, SceneRenderer) and sim.is_plan
    assert digest(plan.render(x, y, heading, obstacles)) == PLAN_FRAMES[pose]
    assert np.array_equal(sim.render(x, y, heading, obstacles), plan.render(x, y, heading, obstacles))
    assert marker_discs(sim, x, y, heading) == marker_discs(plan, x, y, heading)
    assert np.array_equal(sim.arena_corners(), plan.arena_corners())


def test_an_arena_file_without_the_camera_sections_gets_the_plan():
    old = {k: v for k, v in ARENA.items() if k not in ("overhead_camera", "scene")}
    assert isinstance(overhead_renderer(SPEC, old), ArenaRenderer)


def test_the_3d_path_of_the_default_view_agrees_with_the_plan():
    camera = view().camera(SPEC, CELL_M, STYLE.width, STYLE.height, STYLE.margin_px)
    forced = SceneRenderer(SPEC, camera, CELL_M, STYLE, FLAT, plan_view=False)
    assert not forced.is_plan
    np.testing.assert_allclose(forced.arena_corners(), ArenaRenderer(SPEC).arena_corners(), atol=1e-9)
    rng = np.random.default_rng(0)
    extractor = GridExtractor()
    for _ in range(5):
        agent = (int(rng.integers(1, SPEC.rows)), int(rng.integers(SPEC.cols)))
        obstacles = [(r, c) for r, c in [(2, 2), (5, 7), (3, 4), (6, 1)] if (r, c) != agent]
        heading = float(rng.uniform(-math.pi, math.pi))
        a = forced.render_cell(agent, heading, obstacles)
        b = ArenaRenderer(SPEC).render_cell(agent, heading, obstacles)
        # the same picture up to the objects' anti-aliased rims
        assert np.abs(a.astype(int) - b).mean() < 1.0
        da, db = extractor.extract(bgr(a)), extractor.extract(bgr(b))
        assert np.array_equal(da.state, db.state)
        assert math.hypot(da.pose.x - db.pose.x, da.pose.y - db.pose.y) < 0.01


def test_effects_that_are_off_change_nothing_and_draw_no_random_numbers():
    frame = ArenaRenderer(SPEC).render(2.5, 5.5, 0.3, [(4, 4)])
    physical = CameraNoise.from_config("physical")
    a, b = CameraModel(physical, seed=4), CameraModel(physical, seed=4)
    for _ in range(3):   # the next frames too: the random stream is untouched
        assert np.array_equal(a.apply(frame, 0.1), b.apply(frame, 0.1, effects=FrameEffects()))


# ------------------------------------------------------------------------ geometry
def test_projection_is_what_opencv_computes_and_camera_info_undoes_the_lens():
    cam = view(tilt_deg=15.0, tilt_azimuth_deg=200.0, roll_deg=2.0, k1=-0.25, k2=0.02,
               square_pixels=True).camera(SPEC, CELL_M, 640, 512, 30)
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(0, 2.5, 50), rng.uniform(0, 2.0, 50), rng.uniform(0, 0.2, 50)])
    ours = cam.project(points)
    # OpenCV's frames are right-handed; the arena's world (x east, y south, z up) is not: z down for cv2
    flip = np.diag([1.0, 1.0, -1.0])
    rvec, _ = cv2.Rodrigues(cam.rotation @ flip)
    tvec = -cam.rotation @ np.array(cam.position)
    theirs, _ = cv2.projectPoints(points @ flip, rvec, tvec, cam.lens.camera_matrix, cam.lens.distortion)
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-6)
    # the camera_info's K and D are what undistorts the picture's points
    info = cam.camera_info()
    k = np.array(info["camera_matrix"]["data"]).reshape(3, 3)
    d = np.array(info["distortion_coefficients"]["data"])
    assert info["distortion_model"] == "plumb_bob" and (info["image_width"], info["image_height"]) == (640, 512)
    ideal = cv2.undistortPoints(ours.reshape(-1, 1, 2), k, d, None, None, k,
                                (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)).reshape(-1, 2)
    cam_pts = cam.to_camera(points)
    np.testing.assert_allclose(ideal, cam_pts[:, :2] / cam_pts[:, 2:] * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]],
                               atol=1e-3)


def test_a_fitted_camera_keeps_the_arena_inside_the_margin():
    for changes in (dict(), dict(tilt_deg=25.0, tilt_azimuth_deg=70.0), dict(k1=-0.3), dict(k1=0.1)):
        cam = view(square_pixels=True, **changes).camera(SPEC, CELL_M, 640, 512, 40)
        s = np.linspace(0, 1, 21)
        w, h = SPEC.cols * CELL_M, SPEC.rows * CELL_M
        rim = np.concatenate([np.column_stack([s * w, 0 * s]), np.column_stack([s * w, h + 0 * s]),
                              np.column_stack([0 * s, s * h]), np.column_stack([w + 0 * s, s * h])])
        uv = cam.project(np.column_stack([rim, np.zeros(len(rim))]))
        assert uv[:, 0].min() >= 40 - 1e-6 and uv[:, 0].max() <= 600 + 1e-6, changes
        assert uv[:, 1].min() >= 40 - 1e-6 and uv[:, 1].max() <= 472 + 1e-6, changes
        assert cam.lens.fx == cam.lens.fy
        assert min(uv[:, 0].min() - 40, 600 - uv[:, 0].max(), uv[:, 1].min() - 40, 472 - uv[:, 1].max()) < 1e-6


def test_the_marker_plate_is_seen_at_its_height():
    """Straight down from height H, a point h up at distance d from the nadir appears at d H / (H - h)."""
    height = 3.0
    cam = view(height_m=height).camera(SPEC, CELL_M, 640, 512, 0)
    nadir = np.array([1.25, 1.0])
    for h in (0.0, 0.1, 0.18):
        point = np.array([[2.2, 0.4, h]])
        seen = cam.project(point)[0]
        floor_equivalent = nadir + (point[0, :2] - nadir) * height / (height - h)
        expected = cam.project(np.array([[*floor_equivalent, 0.0]]))[0]
        np.testing.assert_allclose(seen, expected, atol=1e-9)
    # and in the rendered frame: the plate's markers lean outwards, the floor under them does not move
    renderer = SceneRenderer(SPEC, cam, CELL_M, STYLE, RAISED)
    extractor = GridExtractor()
    pose = extractor.extract(bgr(renderer.render(9.0, 0.9, 0.0, []))).pose
    lean = height / (height - 0.10)
    assert pose.x == pytest.approx(5.0 + (9.0 - 5.0) * lean, abs=0.03)
    assert pose.y == pytest.approx(4.0 + (0.9 - 4.0) * lean, abs=0.03)


def test_a_near_box_hides_what_stands_behind_it():
    # a camera low at the south edge looks north over a tall box at the robot just behind it
    cam = PinholeCamera.looking_at(Lens.from_hfov(320, 240, 70.0), (1.375, 2.6, 0.25), (1.375, 0.6, 0.0))
    renderer = SceneRenderer(SPEC, cam, CELL_M, STYLE, RAISED)
    robot_only = renderer.render(5.5, 3.5, 0.0, [])
    both = renderer.render(5.5, 3.5, 0.0, [(5, 5)], heights={(5, 5): 0.3})
    u, v = (int(round(c)) for c in renderer.to_pixels(5.5, 3.5, 0.05))
    assert tuple(robot_only[v, u]) != tuple(both[v, u])
    green = both[v, u]
    assert green[1] > green[0] + 40 and green[1] > green[2] + 40, f"the box does not hide the robot: {green}"


def test_box_sides_are_shaded_and_its_top_keeps_its_colour():
    cam = view(tilt_deg=30.0).camera(SPEC, CELL_M, 640, 512, 20)
    renderer = SceneRenderer(SPEC, cam, CELL_M, STYLE, RAISED)
    frame = renderer.render(0.5, 7.5, 0.0, [(3, 4)], heights={(3, 4): 0.2})
    top = [int(round(c)) for c in renderer.to_pixels(4.5, 3.5, 0.2)]
    assert tuple(frame[top[1], top[0]]) == STYLE.obstacle_rgb
    hsv = cv2.cvtColor(bgr(frame), cv2.COLOR_BGR2HSV)
    greens = (hsv[:, :, 0] > 40) & (hsv[:, :, 0] < 85) & (hsv[:, :, 1] > 90)
    shades = {int(frame[v, u, 1]) for v, u in zip(*np.nonzero(greens))}
    assert min(shades) < 0.9 * STYLE.obstacle_rgb[1]   # a side face, darker than the top


def test_a_camera_on_the_robot_is_the_same_renderer():
    lens = Lens.from_hfov(640, 480, 60.0)
    x, y, heading = 4.5, 7.5, 0.0            # facing north, up the arena
    cam = PinholeCamera.on_robot(lens, x * CELL_M, y * CELL_M, heading, height_m=0.12, ahead_m=0.05, pitch_deg=20.0)
    renderer = SceneRenderer(SPEC, view().camera(SPEC, CELL_M, 640, 512), CELL_M, STYLE, RAISED)
    frame = renderer.render(x, y, heading, [(5, 4)], heights={(5, 4): 0.12}, camera=cam, draw_robot=False)
    assert frame.shape == (480, 640, 3)
    horizon = lens.cy - lens.fy * math.tan(math.radians(20.0))
    assert tuple(frame[int(horizon) - 5, 320]) == tuple(renderer.scene.wall_rgb)          # above: the wall
    assert tuple(frame[int(horizon) + 40, 40]) != tuple(renderer.scene.wall_rgb)         # below: the floor
    # the box two cells ahead stands in the middle of the picture
    u, v = (int(round(c)) for c in renderer.to_pixels(4.5, 5.92, 0.06, camera=cam))
    assert abs(u - 320) < 2 and frame[v, u, 1] > frame[v, u, 0] + 60
    # the camera points where the robot faces: turned east, the box is out of sight
    east = PinholeCamera.on_robot(lens, x * CELL_M, y * CELL_M, math.pi / 2, height_m=0.12, ahead_m=0.05,
                                  pitch_deg=20.0)
    turned = renderer.render(x, y, math.pi / 2, [(5, 4)], heights={(5, 4): 0.12}, camera=east, draw_robot=False)
    hsv = cv2.cvtColor(bgr(turned), cv2.COLOR_BGR2HSV)
    assert not np.any((hsv[:, :, 0] > 40) & (hsv[:, :, 0] < 85) & (hsv[:, :, 1] > 90))


def test_a_stray_object_is_drawn_and_a_hidden_marker_is_not():
    cam = view(square_pixels=True).camera(SPEC, CELL_M, 640, 512, 30)
    renderer = SceneRenderer(SPEC, cam, CELL_M, STYLE, RAISED)
    shoe = Prism(box_footprint(0.1, 4.0, 1.1, 0.4, 0.0), 0.1, (200, 35, 40))
    frame = renderer.render(5.5, 4.5, 0.0, [], strays=[shoe])
    u, v = (int(round(c)) for c in renderer.to_pixels(0.1, 4.0, 0.1))
    assert tuple(frame[v, u]) == (200, 35, 40)
    hidden = renderer.render(5.5, 4.5, 0.0, [], hide="front")
    front = renderer.marker_discs(5.5, 4.5, 0.0)[0]
    assert tuple(hidden[int(front.v), int(front.u)]) == STYLE.robot_body_rgb
    assert tuple(renderer.render(5.5, 4.5, 0.0, [])[int(front.v), int(front.u)]) == STYLE.marker_front_rgb


# ------------------------------------------------------------------------- effects
def test_webcam_effects_do_what_they_say():
    frame = ArenaRenderer(SPEC).render(2.5, 5.5, 0.3, [(4, 4)])
    model = CameraModel(CameraNoise.from_config("grid"), seed=0)
    chroma = lambda f: f.max(axis=2).astype(float) - f.min(axis=2)  # noqa: E731
    pale = model.apply(frame, effects=FrameEffects(saturation=0.6))
    coloured = chroma(frame) > 100
    assert chroma(pale)[coloured].mean() == pytest.approx(0.6 * chroma(frame)[coloured].mean(), rel=0.03)
    glare = model.apply(frame, effects=FrameEffects(glare_peak=0.2, glare_uv=(100.0, 400.0), glare_fwhm_px=60.0))
    assert tuple(frame[400, 100]) == (200, 200, 200) and tuple(glare[400, 100]) == (251, 251, 251)   # + 0.2 * 255
    assert tuple(glare[400, 130]) == (226, 226, 226)       # half of it at half the width at half peak
    assert np.array_equal(glare[50, 600], frame[50, 600])
    dim = model.apply(frame, effects=FrameEffects(vignetting=0.3))
    assert dim[0, 0].mean() < 0.8 * frame[0, 0].mean() and abs(int(dim[256, 320, 0]) - int(frame[256, 320, 0])) <= 1
    noisy = model.apply(frame, effects=FrameEffects(noise_sigma=3.0, jpeg_quality=80))
    assert 1.0 < np.abs(noisy.astype(int) - frame).mean() < 6.0


def test_bad_cameras_and_effects_are_refused_by_name():
    with pytest.raises(ValueError, match="lens focal lengths must be positive"):
        Lens(640, 480, 0.0, 500.0, 320.0, 240.0)
    with pytest.raises(ValueError, match="horizontal field of view"):
        Lens.from_hfov(640, 480, 190.0)
    with pytest.raises(ConfigError, match="tilt_deg must be in"):
        view(tilt_deg=75.0)
    with pytest.raises(ConfigError, match="height_m must be positive"):
        view(height_m=0.0)
    with pytest.raises(ConfigError, match="unknown \\['zoom'\\]"):
        OverheadView.from_config({"overhead_camera": {**ARENA["overhead_camera"], "zoom": 2}})
    with pytest.raises(ConfigError, match="scene floor_pixels_per_cell"):
        SceneStyle.from_config(floor_pixels_per_cell=2)
    with pytest.raises(ValueError, match="saturation must be a finite number >= 0"):
        FrameEffects(saturation=-1.0)
    with pytest.raises(ValueError, match="jpeg_quality must be an integer"):
        FrameEffects(jpeg_quality=101)
    with pytest.raises(ValueError, match="pitch must be in"):
        PinholeCamera.on_robot(Lens.from_hfov(64, 48, 60), 0, 0, 0, height_m=0.1, ahead_m=0, pitch_deg=95)


def test_perception_reads_a_webcam_view_given_its_corners():
    cam = view(tilt_deg=3.0, tilt_azimuth_deg=120.0, k1=-0.02, square_pixels=True).camera(SPEC, CELL_M, 640, 512, 32)
    renderer = SceneRenderer(SPEC, cam, CELL_M, STYLE, RAISED)
    extractor = GridExtractor(PerceptionConfig.from_yaml(arena_corners=renderer.arena_corners().ravel().tolist()))
    obstacles = [(2, 2), (5, 7), (3, 4)]
    detection = extractor.extract(bgr(renderer.render(4.5, 6.5, 0.7, obstacles)))
    assert np.array_equal(detection.state, SPEC.encode((6, 4), obstacles, np.uint8))


def test_the_cell_size_is_the_model_files_and_an_arena_file_that_repeats_it_is_refused():
    assert CELL_M == config.load("gridnav.yaml")["arena"]["cell_size_m"] == 0.25
    assert "cell_size_m" not in ARENA["arena"]
    old = {**ARENA, "arena": {**ARENA["arena"], "cell_size_m": 0.3}}   # an arena file of before
    with pytest.raises(ConfigError, match="arena.cell_size_m in arena.yaml has moved to gridnav.yaml"):
        SceneRenderer.from_config(SPEC, old)
    with pytest.raises(ConfigError, match="must be a positive number of metres"):
        cell_size_m({"arena": {"cell_size_m": 0}})
