"""Seeded webcam views of the arena: the conditions of the perception benchmark.

Pure numpy + OpenCV, no ROS. ``WebcamScenes(spec, condition, seed).draw()``
gives one frame of a random layout as a webcam above the arena delivers it:
a 3-D scene (:mod:`gridnav_sim.scene`: boxes with heights, the robot with its
marker plate up, a camera of some height, tilt and lens) through the camera
model (:mod:`gridnav_sim.physical.camera` with :class:`FrameEffects`), with
what perception is told (the arena's four floor corners as a user clicks them
on the picture; the camera's K and D, as a lens calibration gives them) and the truth to hold its answer against: the robot's pose,
the cell that holds its centre (the sim's own rule, ``Arena.state``) and the
obstacle cells.

Every condition is the ``base`` webcam with one thing changed (``mixed``: each
change at random); the draws are in :data:`CONDITIONS` and in the functions
below, one place, so the benchmark, its tests and its results page say the
same. Where the issue that defined them left a number open, the choice is
named here: robots and stray objects never overlap an obstacle block (a real
one cannot), and every view keeps a margin of 24-48 pixels around the arena
(a webcam sees some of the room).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from gridnav_core import config as _config
from gridnav_core.gridworld import Cell, GridSpec

from ..layouts import LayoutSampler
from ..render import OBSTACLE_INSET_CELLS, RenderStyle
from ..scene import ARENA_FILE, OverheadView, Prism, SceneRenderer, SceneStyle, box_footprint, distance_to_polygon
from .arena import distance_to_square, obstacle_square
from .camera import CameraModel, CameraNoise, FrameEffects
from .robot import arena_cell_size_m

#: The conditions and what each changes from ``base``.
CONDITIONS: dict[str, str] = {
    "base": "camera 2.5-3.5 m up, tilt 0-4 deg, radial distortion k1 -0.01..-0.05 (barrel), boxes 0.06-0.18 m "
            "tall of varied green (hue 95-145 deg, saturation 0.45-0.85, value 0.40-0.80), marker plate 0.10 m up, light gradient and vignetting, noise 1.5-3 levels, JPEG quality 75-90; "
            "robot centre 0.2-0.8 of its cell, any heading",
    "tilt": "base, tilt 10-25 deg",
    "barrel": "base, k1 -0.15..-0.30 (a cheap wide-angle lens)",
    "low saturation": "base, saturation x0.55-0.75",
    "glare": "base, an additive white spot of 0.3-0.7 peak, 0.5-1 cell wide (at half peak), within 0.5 cell of "
             "the robot in half the frames, anywhere on the arena in the others",
    "robot anywhere": "base, robot centre uniform in its cell",
    "robot at the border": "base, robot centre 0.05-0.4 cell from the arena's border (along it 0.2-0.8 of a cell, "
                           "as in base)",
    "look-alikes": "base, a red or blue object (a shoe, 0.25-0.30 x 0.09-0.11 x 0.08-0.12 m) lying across the "
                   "border, reaching 0.02-0.35 cell into the arena",
    "mixed": "base, each of tilt, barrel, low saturation, glare and a look-alike with probability 1/2, the robot "
             "placed as in base, anywhere or at the border (1/3 each)",
}

_SHOE_RGB = {"red": (200, 35, 40), "blue": (35, 60, 195)}
_CLEARANCE_CELLS = 0.02   # a robot or a shoe keeps at least this far from an obstacle block


@dataclass(frozen=True)
class WebcamFrame:
    """One frame of a condition and its truth."""

    condition: str
    rgb: np.ndarray                       # H x W x 3 uint8, RGB (as the renderer draws)
    corners: np.ndarray                   # (4, 2) image pixels of the arena's floor corners: TL, TR, BR, BL
    pose: tuple[float, float, float]      # the robot's centre on the floor (x, y cells) and heading (rad)
    agent: Cell                           # the cell that holds that centre
    obstacles: tuple[Cell, ...]
    settings: dict = field(default_factory=dict)   # what was drawn (camera, lens, effects...)
    camera_info: dict = field(default_factory=dict)   # the camera's K and D, camera_info_manager's mapping
    plate_height_m: float = 0.0                       # the marker plate's height above the floor

    @property
    def bgr(self) -> np.ndarray:
        return np.ascontiguousarray(self.rgb[:, :, ::-1])


class WebcamScenes:
    """Frames of one condition, reproducible from ``seed``."""

    def __init__(self, spec: GridSpec, condition: str, seed: int, *, width: int = 640, height: int = 512,
                 cfg: Mapping | None = None):
        if condition not in CONDITIONS:
            raise ValueError(f"unknown condition {condition!r}; expected one of {', '.join(CONDITIONS)}")
        cfg = _config.load(ARENA_FILE) if cfg is None else cfg
        self.spec, self.condition = spec, condition
        self.cell_m = arena_cell_size_m(cfg)
        self.footprint_cells = float(cfg["robot"]["footprint_radius_m"]) / self.cell_m
        root = np.random.SeedSequence(seed)
        layout_seed, self._seed, camera_seed = root.spawn(3)
        self._rng = np.random.default_rng(self._seed)
        self._layouts = LayoutSampler(spec, "dynamic-dynamic", "random",
                                      episode_seed=int(layout_seed.generate_state(1)[0]))
        self.style = RenderStyle.from_config(width=width, height=height, margin_px=0)
        self.scene = SceneStyle.from_config(cfg, obstacle_height_m=0.0, plate_height_m=0.10)
        self._view = OverheadView.from_config(cfg)
        self._renderer: SceneRenderer | None = None
        # no noise of its own: the effects carry each frame's (a noise bank, a random window a frame)
        self._camera = CameraModel(CameraNoise(noise_sigma=0.0, blur_sigma_px=0.0, brightness_sd=0.0, contrast_sd=0.0,
                                               drift_time_s=1.0, marker_miss_prob=0.0), seed=camera_seed)
        self.frames = 0

    def draw(self) -> WebcamFrame:
        rng, spec = self._rng, self.spec
        changes = self._changes()
        agent_index, mask = self._layouts.sample(1)
        obstacles = tuple(spec.cell(i) for i in np.flatnonzero(mask[0]))
        x, y = self._place_robot(changes["placement"], spec.cell(int(agent_index[0])), obstacles)
        heading = float(rng.uniform(-math.pi, math.pi))
        tilt = rng.uniform(10.0, 25.0) if changes["tilt"] else rng.uniform(0.0, 4.0)
        k1 = -(rng.uniform(0.15, 0.30) if changes["barrel"] else rng.uniform(0.01, 0.05))
        view = OverheadView(height_m=float(rng.uniform(2.5, 3.5)), tilt_deg=float(tilt),
                            tilt_azimuth_deg=float(rng.uniform(0.0, 360.0)), roll_deg=0.0, k1=float(k1), k2=0.0,
                            square_pixels=True)
        margin = float(rng.uniform(24.0, 48.0))
        camera = view.camera(spec, self.cell_m, self.style.width, self.style.height, margin)
        if self._renderer is None:
            self._renderer = SceneRenderer(spec, camera, self.cell_m, self.style, self.scene, plan_view=False)
        renderer = self._renderer
        heights = {o: float(rng.uniform(0.06, 0.18)) for o in obstacles}
        colours = {o: _hsv_to_rgb(rng.uniform(95, 145), rng.uniform(0.45, 0.85), rng.uniform(0.40, 0.80))
                   for o in obstacles}
        strays = [self._shoe(x, y, obstacles)] if changes["look-alike"] else []
        clean = renderer.render(x, y, heading, obstacles, heights=heights, colours=colours, strays=strays,
                                camera=camera)
        effects = self._effects(changes, renderer, camera, x, y)
        rgb = self._camera.apply(clean, effects=effects)
        self.frames += 1
        agent = (min(max(math.floor(y), 0), spec.rows - 1), min(max(math.floor(x), 0), spec.cols - 1))
        settings = dict(changes, height_m=view.height_m, tilt_deg=view.tilt_deg, k1=view.k1, margin_px=margin,
                        effects=effects, strays=len(strays))
        return WebcamFrame(self.condition, rgb, renderer.arena_corners(camera), (x, y, heading), agent, obstacles,
                           settings, camera.camera_info(), self.scene.plate_height_m)

    # --------------------------------------------------------------- the draws
    def _changes(self) -> dict:
        rng, c = self._rng, self.condition
        if c == "mixed":
            flips = rng.random(5) < 0.5
            placement = ("base", "anywhere", "border")[int(rng.integers(3))]
            return dict(zip(("tilt", "barrel", "low saturation", "glare", "look-alike"), map(bool, flips)),
                        placement=placement)
        return {"tilt": c == "tilt", "barrel": c == "barrel", "low saturation": c == "low saturation",
                "glare": c == "glare", "look-alike": c == "look-alikes",
                "placement": {"robot anywhere": "anywhere", "robot at the border": "border"}.get(c, "base")}

    def _place_robot(self, placement: str, cell: Cell, obstacles) -> tuple[float, float]:
        """The robot's centre (cells): in ``cell`` (base, anywhere), or near the border; never touching a block."""
        rng, spec = self._rng, self.spec
        blocks = [obstacle_square(o, 1.0 - 2 * OBSTACLE_INSET_CELLS) for o in obstacles]
        for _ in range(1000):
            if placement == "border":
                # off the border by 0.05-0.4 cell; along it as in base (0.2-0.8 of a cell of that edge)
                edge = int(rng.integers(4))
                d = rng.uniform(0.05, 0.4)
                along = int(rng.integers(spec.cols if edge in (0, 2) else spec.rows)) + rng.uniform(0.2, 0.8)
                x, y = [(along, d), (spec.cols - d, along), (along, spec.rows - d), (d, along)][edge]
            else:
                lo, hi = (0.2, 0.8) if placement == "base" else (0.0, 1.0)
                x, y = cell[1] + rng.uniform(lo, hi), cell[0] + rng.uniform(lo, hi)
            if all(distance_to_square(x, y, b) > self.footprint_cells + _CLEARANCE_CELLS for b in blocks):
                return float(x), float(y)
        raise RuntimeError("no place for the robot in this layout")   # never seen: a layout has free cells

    def _shoe(self, rx: float, ry: float, obstacles) -> Prism:
        """A red or blue box lying across the border, reaching 0.02-0.35 cell in; clear of the robot and blocks."""
        rng, spec = self._rng, self.spec
        blocks = [obstacle_square(o, 1.0 - 2 * OBSTACLE_INSET_CELLS) for o in obstacles]
        colour = ("red", "blue")[int(rng.integers(2))]
        length = rng.uniform(0.25, 0.30) / self.cell_m
        width = rng.uniform(0.09, 0.11) / self.cell_m
        height = float(rng.uniform(0.08, 0.12))
        for _ in range(1000):
            edge = int(rng.integers(4))
            reach = rng.uniform(0.02, 0.35)
            angle = rng.uniform(0.0, math.pi)
            along = rng.uniform(0.0, spec.cols if edge in (0, 2) else spec.rows)
            foot = box_footprint(0.0, 0.0, length, width, angle)
            # put it so that its deepest corner is `reach` inside the edge
            if edge == 0:
                foot += [along, reach - foot[:, 1].max()]
            elif edge == 1:
                foot += [spec.cols - reach - foot[:, 0].min(), along]
            elif edge == 2:
                foot += [along, spec.rows - reach - foot[:, 1].min()]
            else:
                foot += [reach - foot[:, 0].max(), along]
            if _polygon_clear(foot, blocks, (rx, ry), self.footprint_cells + _CLEARANCE_CELLS):
                return Prism(foot, height, _SHOE_RGB[colour])
        raise RuntimeError("no place for a look-alike in this layout")

    def _effects(self, changes: dict, renderer: SceneRenderer, camera, x: float, y: float) -> FrameEffects:
        rng = self._rng
        glare = {}
        if changes["glare"]:
            u, v = renderer.to_pixels(x, y, 0.0, camera)
            u1, v1 = renderer.to_pixels(x + 1.0, y, 0.0, camera)
            cell_px = math.hypot(u1 - u, v1 - v)
            if rng.random() < 0.5:     # near the robot
                r, a = 0.5 * math.sqrt(rng.random()), rng.uniform(0, 2 * math.pi)
                gx, gy = x + r * math.cos(a), y + r * math.sin(a)
            else:
                gx, gy = rng.uniform(0, self.spec.cols), rng.uniform(0, self.spec.rows)
            glare = dict(glare_peak=float(rng.uniform(0.3, 0.7)), glare_uv=renderer.to_pixels(gx, gy, 0.0, camera),
                         glare_fwhm_px=float(rng.uniform(0.5, 1.0) * cell_px))
        return FrameEffects(gradient=float(rng.uniform(0.0, 0.25)), gradient_deg=float(rng.uniform(0.0, 360.0)),
                            vignetting=float(rng.uniform(0.1, 0.35)), noise_sigma=float(rng.uniform(1.5, 3.0)),
                            saturation=float(rng.uniform(0.55, 0.75)) if changes["low saturation"] else 1.0,
                            jpeg_quality=int(rng.integers(75, 91)), **glare)


def _hsv_to_rgb(hue_deg: float, saturation: float, value: float) -> tuple[int, int, int]:
    """An RGB colour (0..255) of hue (degrees), saturation and value (0..1)."""
    c = value * saturation
    h = (hue_deg % 360.0) / 60.0
    x = c * (1 - abs(h % 2 - 1))
    r, g, b = [(c, x, 0), (x, c, 0), (0, c, x), (0, x, c), (x, 0, c), (c, 0, x)][int(h) % 6]
    m = value - c
    return tuple(int(round(255 * (v + m))) for v in (r, g, b))


def _polygon_clear(poly: np.ndarray, blocks, robot_xy, robot_radius: float) -> bool:
    """A convex polygon (cells) clear of every block (squares) and of the robot's disc."""
    if distance_to_polygon(np.asarray(robot_xy, float), poly) <= robot_radius:
        return False
    for x0, y0, x1, y1 in blocks:
        square = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        if _convex_overlap(poly, square, _CLEARANCE_CELLS):
            return False
    return True


def _convex_overlap(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """True when two convex polygons come closer than ``gap`` (separating-axis test, axes of both)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([-e[1], e[0]]) / max(np.hypot(*e), 1e-12)
            pa, pb = a @ n, b @ n
            if pa.max() + gap <= pb.min() or pb.max() + gap <= pa.min():
                return False
    return True
