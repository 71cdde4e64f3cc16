"""The on-board camera's visibility model: its config, its geometry by hand, its table against the
rule, and the rule's promise that a visible cell's centre pixel shows that cell (held against an
independent ray caster, the stand-in for the renderer until it lands)."""

import dataclasses
import math

import numpy as np
import pytest

from gridnav_core import config
from gridnav_core.gridworld import GridSpec
from gridnav_sim.layouts import LayoutSampler
from gridnav_sim.physical.arena import WorldConfig
from gridnav_sim.visibility import OnboardCamera, VisibilityTable, visible_cells

SPEC = GridSpec.from_config()
CAMERA = OnboardCamera.from_config()
N, NE = SPEC.headings.index("N"), SPEC.headings.index("NE")
ONBOARD = config.load("onboard.yaml")


def test_the_camera_is_the_issue_s_and_its_scale_is_the_physical_arena_s():
    assert (CAMERA.height_m, CAMERA.ahead_m, CAMERA.tilt_deg, CAMERA.hfov_deg) == (0.12, 0.05, 20.0, 60.0)
    assert (CAMERA.width_px, CAMERA.height_px, CAMERA.range_cells) == (640, 480, 3.0)
    world = WorldConfig.from_config("grid")
    assert (CAMERA.cell_size_m, CAMERA.obstacle_side_m) == (world.cell_size_m, world.obstacle_side_m)
    assert CAMERA.obstacle_height_m == config.load("onboard.yaml")["scene"]["obstacle_height_m"] == 0.15
    assert CAMERA.vfov_deg == pytest.approx(2 * math.degrees(math.atan(math.tan(math.radians(30)) * 480 / 640)))


def test_projection_geometry_by_hand():
    cell, heading = (5, 5), 0.0                               # facing north from (5.5, 5.5)
    assert CAMERA.lens(cell, heading) == pytest.approx((5.5, 5.5 - 0.2, 0.48))
    # the optical axis meets the floor h / tan(20 deg) ahead of the lens: the image's centre
    ahead = 0.48 / math.tan(math.radians(20))
    assert CAMERA.project(cell, heading, 5.5, 5.3 - ahead) == pytest.approx((320, 240))
    # a point to the east lands right of the centre; one behind the lens is not in front of it
    assert CAMERA.project(cell, heading, 6.0, 4.0)[0] > 320
    assert CAMERA.project(cell, heading, 5.5, 6.0) is None
    # facing east, the same geometry turned: straight ahead is the image's middle column
    assert CAMERA.project(cell, math.pi / 2, 8.5, 5.5)[0] == pytest.approx(320)


def test_an_empty_arena_shows_the_cells_worked_out_by_hand():
    # North: the cell ahead, the three two ahead, the one three ahead ((2, 4) and (2, 6) are
    # 3.16 cells away: out of range; (4, 4) and (4, 6) are outside the 60 degrees).
    assert visible_cells(SPEC, CAMERA, (5, 5), N, ()) == {(4, 5), (3, 4), (3, 5), (3, 6), (2, 5)}
    # North-east: along the diagonal and the two cells beside its second step
    assert visible_cells(SPEC, CAMERA, (5, 5), NE, ()) == {(4, 6), (3, 7), (3, 6), (4, 7)}
    # the robot's own cell and the cells beside it are never in view
    for action in range(8):
        seen = visible_cells(SPEC, CAMERA, (4, 4), action, ())
        assert (4, 4) not in seen and len(seen) >= 4
    # at the edge of the arena only the cells inside count
    assert visible_cells(SPEC, CAMERA, (1, 0), N, ()) == {(0, 0)}


def test_a_block_hides_what_stands_behind_it_unless_it_is_lower_than_the_lens():
    tall = visible_cells(SPEC, CAMERA, (5, 5), N, [(4, 5)])
    assert tall == {(4, 5)}                                   # the block itself is seen, the rest hidden
    low = OnboardCamera.from_config(obstacle_height_m=0.02)   # a 2 cm block: the lens sees over it
    assert visible_cells(SPEC, low, (5, 5), N, [(4, 5)]) == {(4, 5), (3, 4), (3, 5), (3, 6), (2, 5)}
    # a block beside the line of sight does not hide (3, 5) but hides (3, 4) behind it
    side = visible_cells(SPEC, CAMERA, (5, 5), N, [(4, 4)])
    assert (3, 5) in side and (3, 4) not in side and (4, 4) not in side   # (4, 4) is outside the view itself


@pytest.mark.parametrize("rows,cols", [(8, 10), (6, 8), (12, 15)])
def test_the_table_is_the_rule_on_random_layouts(rows, cols):
    spec = SPEC if (rows, cols) == (8, 10) else SPEC.resized(rows, cols)
    spec = dataclasses.replace(spec, random_obstacles=(1, min(3 * spec.random_obstacles[1], spec.free_cells - 1)))
    table = VisibilityTable(spec, CAMERA)
    agent, masks = LayoutSampler(spec, "dynamic-dynamic", "random", episode_seed=3).sample(150)
    rng = np.random.default_rng(0)
    cells = rng.integers(0, spec.n_cells, 150)             # any pose, not only starts
    actions = rng.integers(0, 8, 150)
    got = table.reveal(cells, actions, masks)
    assert not got[:, -1].any()
    for i in range(150):
        obstacles = [spec.cell(k) for k in np.flatnonzero(masks[i])]
        expected = visible_cells(spec, CAMERA, spec.cell(cells[i]), int(actions[i]), obstacles)
        assert {spec.cell(k) for k in np.flatnonzero(got[i, :-1])} == expected


def test_the_rule_is_symmetric_left_to_right():
    mirror = SPEC.mirror_actions
    rng = np.random.default_rng(1)
    for _ in range(200):
        cell = (int(rng.integers(1, SPEC.rows)), int(rng.integers(0, SPEC.cols)))
        action = int(rng.integers(0, 8))
        obstacles = {(int(rng.integers(1, SPEC.rows)), int(rng.integers(0, SPEC.cols))) for _ in range(12)} - {cell}
        flip = lambda cells: {(r, SPEC.cols - 1 - c) for r, c in cells}   # noqa: E731
        assert flip(visible_cells(SPEC, CAMERA, cell, action, obstacles)) == visible_cells(
            SPEC, CAMERA, flip([cell]).pop(), int(mirror[action]), flip(obstacles))


def first_hit(camera, cell, heading, point, obstacles):
    """Ray casting, independent of the rule's segment test: the first thing the ray from the lens
    through ``point`` (on the floor) meets, as ('box', cell) or ('floor', cell)."""
    lens = np.array(camera.lens(cell, heading))
    d = np.array(point) - lens
    best, what = 1.0, ("floor", (int(math.floor(point[1])), int(math.floor(point[0]))))
    i = camera.block_inset_cells
    for r, c in obstacles:
        lo, hi = np.array([c + i, r + i, 0.0]), np.array([c + 1 - i, r + 1 - i, camera.block_height_cells])
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = (lo - lens) / d, (hi - lens) / d
        t0, t1 = np.nanmax(np.minimum(a, b)), np.nanmin(np.maximum(a, b))
        if t0 < t1 and 0 < t0 < best:
            best, what = t0, ("box", (r, c))
    return what


def test_a_visible_cell_s_centre_pixel_shows_that_cell_and_a_hidden_one_s_shows_a_block():
    """What a renderer of this camera will be held to: the pixel at a visible cell's centre shows its
    floor, or its own block; a cell in view and range but not visible shows another cell's block there."""
    agent, masks = LayoutSampler(dataclasses.replace(SPEC, random_obstacles=(6, 24)), "dynamic-dynamic", "random",
                                 episode_seed=5).sample(120)
    rng = np.random.default_rng(2)
    shown = hidden = 0
    for i in range(120):
        obstacles = [SPEC.cell(k) for k in np.flatnonzero(masks[i])]
        cell, action = SPEC.cell(agent[i]), int(rng.integers(0, 8))
        heading = SPEC.heading_radians(action)
        seen = visible_cells(SPEC, CAMERA, cell, action, obstacles)
        for r in range(SPEC.rows):
            for c in range(SPEC.cols):
                if (r, c) == cell or not CAMERA.in_view(cell, heading, (r, c)):
                    continue
                kind, where = first_hit(CAMERA, cell, heading, (c + 0.5, r + 0.5, 0.0), obstacles)
                if (r, c) in seen:
                    assert where == (r, c) and kind == ("box" if (r, c) in obstacles else "floor")
                    shown += 1
                else:
                    assert kind == "box" and where != (r, c)
                    hidden += 1
    assert shown > 300 and hidden > 30


@pytest.mark.parametrize("bad,message", [
    ({"camera": {"height_m": 0.12}}, "missing keys"),
    ({**ONBOARD, "camera": {**ONBOARD["camera"], "zoom": 2}}, "unknown keys ['zoom']"),
    ({**ONBOARD, "camera": {**ONBOARD["camera"], "hfov_deg": -5}}, "hfov_deg must be positive"),
    ({**ONBOARD, "camera": {**ONBOARD["camera"], "width_px": 64.5}}, "width_px must be a positive integer"),
    ({**ONBOARD, "camera": {**ONBOARD["camera"], "tilt_deg": 95}}, "tilt_deg must be between"),
    ({}, "must hold a camera mapping"),
    ({"camera": ONBOARD["camera"]}, "no scene.obstacle_height_m"),
])
def test_a_bad_camera_config_is_refused_by_name(bad, message):
    with pytest.raises(config.ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        OnboardCamera.from_config(onboard=bad)


def test_the_renderer_shows_what_the_rule_says():
    """The rule against gridnav_sim.scene, the pinhole renderer, with this camera on the robot: the
    renderer projects a cell's centre where the rule does; the pixel there shows a block (green)
    exactly where the rule says the cell holds a visible obstacle or is hidden, floor where it
    says the cell is visible and free."""
    cv2 = pytest.importorskip("cv2")
    from gridnav_sim.render import RenderStyle
    from gridnav_sim.scene import Lens, OverheadView, PinholeCamera, SceneRenderer, SceneStyle

    style, m = RenderStyle.from_config(), CAMERA.cell_size_m
    lens = Lens.from_hfov(CAMERA.width_px, CAMERA.height_px, CAMERA.hfov_deg)
    renderer = SceneRenderer(SPEC, OverheadView.from_config().camera(SPEC, m, style.width, style.height,
                                                                      style.margin_px),
                             m, style, SceneStyle.from_config(obstacle_height_m=CAMERA.obstacle_height_m))
    agent, masks = LayoutSampler(dataclasses.replace(SPEC, random_obstacles=(6, 24)), "dynamic-dynamic", "random",
                                 episode_seed=8).sample(40)
    rng = np.random.default_rng(4)
    counts = {"floor": 0, "own block": 0, "hidden": 0}
    for i in range(40):
        obstacles = [SPEC.cell(k) for k in np.flatnonzero(masks[i])]
        cell, action = SPEC.cell(agent[i]), int(rng.integers(0, 8))
        heading = SPEC.heading_radians(action)
        cam = PinholeCamera.on_robot(lens, (cell[1] + 0.5) * m, (cell[0] + 0.5) * m, heading, height_m=CAMERA.height_m,
                                     ahead_m=CAMERA.ahead_m, pitch_deg=CAMERA.tilt_deg)
        frame = renderer.render_cell(cell, heading, obstacles, camera=cam, draw_robot=False)
        hsv = cv2.cvtColor(np.ascontiguousarray(frame[:, :, ::-1]), cv2.COLOR_BGR2HSV)
        green = (hsv[:, :, 0] > 40) & (hsv[:, :, 0] < 85) & (hsv[:, :, 1] > 90)
        seen = visible_cells(SPEC, CAMERA, cell, action, obstacles)
        for r in range(SPEC.rows):
            for c in range(SPEC.cols):
                if not CAMERA.in_view(cell, heading, (r, c)):
                    continue
                u, v = renderer.to_pixels(c + 0.5, r + 0.5, 0.0, camera=cam)
                assert (u, v) == pytest.approx(CAMERA.project(cell, heading, c + 0.5, r + 0.5), abs=1e-6)
                block = bool(green[int(round(v)), int(round(u))])
                kind = ("own block" if (r, c) in obstacles else "floor") if (r, c) in seen else "hidden"
                assert block == (kind != "floor"), (cell, action, (r, c), kind)
                counts[kind] += 1
    assert min(counts.values()) > 10, counts
