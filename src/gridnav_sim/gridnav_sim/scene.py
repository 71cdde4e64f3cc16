"""The arena as a camera sees it: a 3-D scene through a pinhole lens with radial distortion.

Pure numpy + OpenCV, no ROS. One renderer for every camera: the overhead
camera of the arena (:meth:`OverheadView.camera`, from ``config/arena.yaml``)
and a camera on the robot (:meth:`PinholeCamera.on_robot`) are the same
:class:`SceneRenderer` with another :class:`PinholeCamera`.

The scene, in metres (world frame: x along the columns, y along the rows, from
the arena's top-left corner, z up from the floor):

- **the floor**: the arena's plan as :class:`~gridnav_sim.render.ArenaRenderer`
  draws it (board, grid lines, goal row and end line), a border band around it
  and the room's floor beyond; what lies above the horizon (a forward camera)
  is a plain wall;
- **obstacles**: green boxes standing on their cells (the plan's blocks), each
  with a height;
- **the robot**: a dark cylinder up to its marker plate, the red (front) and
  blue (rear) markers on the plate, so they are seen at the plate's height;
- **stray objects** (:class:`Prism`): anything else standing in the scene, e.g.
  a red shoe at the arena's edge.

Each pixel of the floor is looked up through its ray (the lens's distortion
undone by a radius table), so the floor is one ``cv2.remap`` of a texture, cached
per camera. Objects are convex prisms: their visible faces are projected
(edges subdivided, so a distorted lens bends them) and painted far to near
(the painter's algorithm, ordered by the horizontal distance from the camera to
each footprint: nearer objects hide farther ones, never the other way for
objects standing apart on a floor). Faces are shaded by their direction to a
fixed light, so a box's sides are a darker green than its top.

A straight-down camera without distortion, fitted to fill the frame, looking at
a flat scene, sees exactly the arena's plan: that view is drawn by
:class:`~gridnav_sim.render.ArenaRenderer` itself, so the sim's default frames
are today's, pixel for pixel (``plan_view=False`` forces the 3-D path).

Lens model: OpenCV's ``plumb_bob`` with radial terms only, ``D = [k1, k2, 0, 0,
0]`` (``k1 < 0`` is barrel distortion), so a ``camera_info`` of this camera
(:meth:`PinholeCamera.camera_info`) is what ``cv2.undistortPoints`` needs to
undo it. Pixel coordinates put integer values on pixel centres, as OpenCV
draws; the principal point is the frame's centre ``(W/2, H/2)``, so a fitted
straight-down camera puts the arena's corners at ``(margin, margin)`` and
``(W - margin, H - margin)`` exactly as the plan does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Iterable, Mapping, NamedTuple, Sequence

import cv2
import numpy as np

from gridnav_core import config as _config
from gridnav_core.gridworld import Cell, GridSpec

from .physical.robot import arena_cell_size_m
from .render import OBSTACLE_INSET_CELLS, ArenaRenderer, Disc, RenderStyle

ARENA_FILE = "arena.yaml"
_NEAR_M = 0.005         # near clipping plane of every camera, metres
_SHIFT = 4              # fixed-point bits of the polygon vertices handed to cv2.fillPoly
_SEGMENT_PX = 6.0       # a distorted edge is drawn as pieces of about this many pixels
_CIRCLE_SIDES = 48      # sides of the polygon that stands for a circle (body, markers)
_LIGHT = np.array([-0.6, -0.8])   # horizontal direction the light comes from (north-west-ish), unit


# ----------------------------------------------------------------------- the lens
@dataclass(frozen=True)
class Lens:
    """Intrinsics of a pinhole camera with radial distortion (OpenCV's plumb_bob, ``p1 = p2 = k3 = 0``)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"lens {name} must be a positive number of pixels, got {value!r}")
        for name in ("fx", "fy", "cx", "cy", "k1", "k2"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(value):
                raise ValueError(f"lens {name} must be a finite number, got {value!r}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"lens focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float, k1: float = 0.0, k2: float = 0.0) -> "Lens":
        """Square pixels, the principal point at the frame's centre, ``hfov_deg`` across the width."""
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"horizontal field of view must be in (0, 180) degrees, got {hfov_deg!r}")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, width / 2.0, height / 2.0, k1, k2)

    @property
    def camera_matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV's five plumb_bob coefficients ``[k1, k2, p1, p2, k3]``."""
        return np.array([self.k1, self.k2, 0.0, 0.0, 0.0])

    @property
    def radius_limit(self) -> float:
        """Undistorted radius (normalized) up to which ``r (1 + k1 r^2 + k2 r^4)`` still grows.

        Beyond it the polynomial folds back (a strong barrel term would map far
        points into the picture again); projections hold the factor there.
        """
        # d/dr [r + k1 r^3 + k2 r^5] = 1 + 3 k1 s + 5 k2 s^2 with s = r^2: its first positive root
        roots = np.roots([5.0 * self.k2, 3.0 * self.k1, 1.0]) if self.k2 else \
            (np.array([-1.0 / (3.0 * self.k1)]) if self.k1 else np.array([]))
        real = [float(r.real) for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 and r.real > 0]
        return math.sqrt(0.98 * min(real)) if real else math.inf

    def distort(self, xn: np.ndarray, yn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalized ideal coordinates to normalized distorted ones."""
        if not (self.k1 or self.k2):
            return xn, yn
        s = np.minimum(xn * xn + yn * yn, self.radius_limit ** 2)
        factor = 1.0 + s * (self.k1 + self.k2 * s)
        return xn * factor, yn * factor

    def undistort_radius_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(distorted radius, ideal radius), increasing, for ``np.interp``."""
        limit = min(self.radius_limit, 4.0 * math.hypot(self.width / self.fx, self.height / self.fy))
        r = np.linspace(0.0, limit, 8192)
        s = r * r
        return r * (1.0 + s * (self.k1 + self.k2 * s)), r

    def normalized_pixels(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) normalized ideal coordinates of every pixel centre; NaN where the lens shows nothing."""
        key = (self.width, self.height, self.fx, self.fy, self.cx, self.cy, self.k1, self.k2)
        cached = _NORMALIZED.get(key)
        if cached is None:
            u = (np.arange(self.width, dtype=np.float64) - self.cx) / self.fx
            v = (np.arange(self.height, dtype=np.float64) - self.cy) / self.fy
            xd, yd = np.meshgrid(u, v)
            if self.k1 or self.k2:
                rd = np.hypot(xd, yd)
                table_d, table_r = self.undistort_radius_table()
                r = np.interp(rd, table_d, table_r, right=np.nan)
                scale = np.where(rd > 0, r / np.maximum(rd, 1e-12), 1.0)
                xd, yd = xd * scale, yd * scale
            cached = (xd, yd)
            if len(_NORMALIZED) >= 4:   # a few lenses (5 MB each at 640x512)
                _NORMALIZED.pop(next(iter(_NORMALIZED)))
            _NORMALIZED[key] = cached
        return cached


_NORMALIZED: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


# -------------------------------------------------------------------- the camera
@dataclass(frozen=True)
class PinholeCamera:
    """A :class:`Lens` at a place: ``position`` (metres, world frame) and ``axes``.

    ``axes`` are three unit vectors in world coordinates: the image's right, the
    image's down and the optical axis (the camera frame of OpenCV). The arena's
    world frame (x east, y south, z up) is left-handed, so for OpenCV's pose
    functions (``solvePnP``, ``projectPoints``) negate z: world ``(x, y, -z)``
    and rotation ``rotation @ diag(1, 1, -1)`` are a right-handed pair.
    """

    lens: Lens
    position: tuple[float, float, float]
    axes: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]

    @classmethod
    def looking_at(cls, lens: Lens, position, target, down=(0.0, 1.0, 0.0), roll_deg: float = 0.0) -> "PinholeCamera":
        """A camera at ``position`` whose optical axis passes through ``target``; the image's down is
        the direction ``down`` (world) as far as the axis allows, then turned by ``roll_deg``."""
        c = np.asarray(position, float)
        forward = np.asarray(target, float) - c
        if not np.linalg.norm(forward) > 0:
            raise ValueError("a camera cannot look at its own position")
        forward /= np.linalg.norm(forward)
        d = np.asarray(down, float)
        image_down = d - np.dot(d, forward) * forward
        if not np.linalg.norm(image_down) > 1e-9:
            raise ValueError("the image's down direction is along the optical axis")
        image_down /= np.linalg.norm(image_down)
        image_right = np.cross(forward, image_down)   # world axes x east, y south, z up
        if roll_deg:
            a = math.radians(roll_deg)
            image_right, image_down = (math.cos(a) * image_right + math.sin(a) * image_down,
                                       -math.sin(a) * image_right + math.cos(a) * image_down)
        return cls(lens, tuple(float(v) for v in c),
                   tuple(tuple(float(v) for v in row) for row in (image_right, image_down, forward)))

    @classmethod
    def on_robot(cls, lens: Lens, x_m: float, y_m: float, heading: float, *, height_m: float, ahead_m: float,
                 pitch_deg: float) -> "PinholeCamera":
        """A forward camera on a robot at (``x_m``, ``y_m``) metres facing ``heading`` (radians
        clockwise from north): ``height_m`` above the floor, ``ahead_m`` in front of the robot's
        centre, looking ``pitch_deg`` below the horizontal."""
        if not 0.0 <= pitch_deg < 90.0:
            raise ValueError(f"pitch must be in [0, 90) degrees below the horizontal, got {pitch_deg!r}")
        if not height_m > 0:
            raise ValueError(f"the camera must be above the floor, got height {height_m!r} m")
        ahead = np.array([math.sin(heading), -math.cos(heading), 0.0])
        position = np.array([x_m, y_m, height_m]) + ahead_m * ahead
        p = math.radians(pitch_deg)
        target = position + math.cos(p) * ahead + math.sin(p) * np.array([0.0, 0.0, -1.0])
        return cls.looking_at(lens, position, target, down=(0.0, 0.0, -1.0))

    @property
    def rotation(self) -> np.ndarray:
        """3x3 world-to-camera rotation (rows: image right, image down, optical axis)."""
        return np.array(self.axes, dtype=np.float64)

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) in the camera frame (z: depth along the optical axis)."""
        return (np.asarray(points, float) - np.array(self.position)) @ self.rotation.T

    def project_camera(self, points_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (N, 3), in front of the camera, to pixels (N, 2), distortion included."""
        z = points_cam[:, 2]
        xd, yd = self.lens.distort(points_cam[:, 0] / z, points_cam[:, 1] / z)
        return np.stack([self.lens.fx * xd + self.lens.cx, self.lens.fy * yd + self.lens.cy], axis=1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) to pixels (N, 2); NaN for points not in front of the camera."""
        cam = self.to_camera(np.atleast_2d(points))
        out = np.full((len(cam), 2), np.nan)
        front = cam[:, 2] > _NEAR_M
        if front.any():
            out[front] = self.project_camera(cam[front])
        return out

    def floor_points(self) -> np.ndarray:
        """(H, W, 2) floor point (x, y metres) each pixel sees; NaN above the horizon or outside the lens."""
        xn, yn = self.lens.normalized_pixels()
        r = self.rotation
        # world direction of each pixel's ray: R^T (xn, yn, 1)
        dx = r[0, 0] * xn + r[1, 0] * yn + r[2, 0]
        dy = r[0, 1] * xn + r[1, 1] * yn + r[2, 1]
        dz = r[0, 2] * xn + r[1, 2] * yn + r[2, 2]
        cx, cy, cz = self.position
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(dz < -1e-9, -cz / dz, np.nan)
        return np.stack([cx + t * dx, cy + t * dy], axis=-1)

    def camera_info(self, name: str = "arena_camera") -> dict:
        """This camera's intrinsics as camera_info_manager writes them (``plumb_bob``, no rectification)."""
        k = self.lens.camera_matrix
        p = np.hstack([k, np.zeros((3, 1))])
        return {
            "image_width": int(self.lens.width), "image_height": int(self.lens.height), "camera_name": name,
            "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in k.ravel()]},
            "distortion_model": "plumb_bob",
            "distortion_coefficients": {"rows": 1, "cols": 5, "data": [float(v) for v in self.lens.distortion]},
            "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in np.eye(3).ravel()]},
            "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in p.ravel()]},
        }


# --------------------------------------------------------- the overhead camera
@dataclass(frozen=True)
class OverheadView:
    """Where the arena's overhead camera is and what its lens does (``overhead_camera`` of arena.yaml)."""

    height_m: float
    tilt_deg: float
    tilt_azimuth_deg: float
    roll_deg: float
    k1: float
    k2: float
    square_pixels: bool

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "square_pixels":
                if not isinstance(value, bool):
                    raise _config.ConfigError(f"overhead_camera square_pixels must be true or false, got {value!r}")
            elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise _config.ConfigError(f"overhead_camera {f.name} must be a finite number, got {value!r}")
        if not self.height_m > 0:
            raise _config.ConfigError(f"overhead_camera height_m must be positive, got {self.height_m!r}")
        if not 0.0 <= self.tilt_deg < 60.0:
            raise _config.ConfigError(f"overhead_camera tilt_deg must be in [0, 60), got {self.tilt_deg!r}")

    @classmethod
    def from_config(cls, cfg: Mapping | None = None, **overrides) -> "OverheadView":
        cfg = _config.load(ARENA_FILE) if cfg is None else cfg
        try:
            values = dict(cfg["overhead_camera"])
        except (KeyError, TypeError):
            raise _config.ConfigError(f"{ARENA_FILE} has no overhead_camera section") from None
        names = {f.name for f in fields(cls)}
        if set(values) - names or names - set(values) - set(overrides):
            raise _config.ConfigError(f"overhead_camera in {ARENA_FILE}: unknown {sorted(set(values) - names)}, "
                                      f"missing {sorted(names - set(values) - set(overrides))}")
        values.update(overrides)
        return cls(**values)

    def camera(self, spec: GridSpec, cell_size_m: float, width: int, height: int,
               margin_px: float = 0.0) -> PinholeCamera:
        """The camera, its focal lengths fitted so the arena's image fills the frame less ``margin_px``.

        It stands ``tan(tilt) * height_m`` off the arena's centre towards
        ``tilt_azimuth_deg`` (clockwise from north) and looks at the centre;
        the image's top is the goal line's side.
        """
        w_m, h_m = spec.cols * cell_size_m, spec.rows * cell_size_m
        centre = np.array([w_m / 2, h_m / 2, 0.0])
        a, t = math.radians(self.tilt_azimuth_deg), math.radians(self.tilt_deg)
        off = self.height_m * math.tan(t) * np.array([math.sin(a), -math.cos(a), 0.0])
        position = centre + off + np.array([0.0, 0.0, self.height_m])
        unit = Lens(width, height, 1.0, 1.0, 0.0, 0.0, self.k1, self.k2)
        probe = PinholeCamera.looking_at(unit, position, centre, roll_deg=self.roll_deg)
        # the arena's outline, finely sampled: with distortion its edges bow out between the corners
        s = np.linspace(0.0, 1.0, 33)
        outline = np.concatenate([np.stack([s * w_m, 0 * s], 1), np.stack([w_m + 0 * s, s * h_m], 1),
                                  np.stack([s * w_m, h_m + 0 * s], 1), np.stack([0 * s, s * h_m], 1)])
        xy = probe.project(np.hstack([outline, np.zeros((len(outline), 1))]))
        half_w, half_h = width / 2.0 - margin_px, height / 2.0 - margin_px
        if half_w <= 0 or half_h <= 0:
            raise ValueError(f"a {width}x{height} frame with margin {margin_px} px leaves no room for the arena")
        fx, fy = half_w / np.max(np.abs(xy[:, 0])), half_h / np.max(np.abs(xy[:, 1]))
        if self.square_pixels:
            fx = fy = min(fx, fy)
        lens = Lens(width, height, float(fx), float(fy), width / 2.0, height / 2.0, self.k1, self.k2)
        return PinholeCamera(lens, probe.position, probe.axes)

    @property
    def is_plan(self) -> bool:
        """Straight down without distortion: the arena's plan, when the scene is flat."""
        return self.tilt_deg == 0 and self.roll_deg == 0 and self.k1 == 0 and self.k2 == 0


# ---------------------------------------------------------------------- the scene
@dataclass(frozen=True)
class SceneStyle:
    """How the 3-D scene looks beyond the plan's colours (``scene`` of arena.yaml)."""

    obstacle_height_m: float
    plate_height_m: float
    floor_pixels_per_cell: int
    surround_rgb: tuple[int, int, int]
    border_rgb: tuple[int, int, int]
    border_width_cells: float
    wall_rgb: tuple[int, int, int]
    side_shade: tuple[float, float]

    def __post_init__(self):
        for name in ("obstacle_height_m", "plate_height_m", "border_width_cells"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise _config.ConfigError(f"scene {name} must be a number >= 0, got {value!r}")
        if not 8 <= self.floor_pixels_per_cell <= 256:
            raise _config.ConfigError(f"scene floor_pixels_per_cell must be in 8..256, got {self.floor_pixels_per_cell!r}")
        lo, hi = self.side_shade
        if not 0 < lo <= hi <= 1:
            raise _config.ConfigError(f"scene side_shade must be 0 < low <= high <= 1, got {self.side_shade!r}")

    @classmethod
    def from_config(cls, cfg: Mapping | None = None, **overrides) -> "SceneStyle":
        cfg = _config.load(ARENA_FILE) if cfg is None else cfg
        try:
            raw = dict(cfg["scene"])
            values = {}
            for f in fields(cls):
                if f.name in overrides:
                    continue
                value = raw.pop(f.name)
                if f.name.endswith("_rgb"):
                    value = tuple(int(v) for v in value)
                elif f.name == "side_shade":
                    value = tuple(float(v) for v in value)
                elif f.name == "floor_pixels_per_cell":
                    value = int(value)
                values[f.name] = value
        except (KeyError, TypeError, ValueError) as exc:
            raise _config.ConfigError(f"scene section of {ARENA_FILE}: bad or missing {exc}") from None
        raw = {k: v for k, v in raw.items() if k not in overrides}
        if raw:
            raise _config.ConfigError(f"scene section of {ARENA_FILE}: unknown {sorted(raw)}")
        values.update(overrides)
        return cls(**values)


class Prism(NamedTuple):
    """A convex object standing on the floor: its footprint (N x 2, cells, in order around it), its height and colour."""

    footprint: np.ndarray
    height_m: float
    rgb: tuple[int, int, int]


def box_footprint(x: float, y: float, length_cells: float, width_cells: float, angle: float) -> np.ndarray:
    """The 4 corners (cells) of a rectangle centred at (x, y), ``angle`` radians from the x axis."""
    c, s = math.cos(angle), math.sin(angle)
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length_cells / 2, width_cells / 2]
    return np.array([x, y]) + half @ np.array([[c, s], [-s, c]])


def circle_footprint(x: float, y: float, radius_cells: float, sides: int = _CIRCLE_SIDES) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, sides, endpoint=False)
    return np.stack([x + radius_cells * np.cos(a), y + radius_cells * np.sin(a)], axis=1)


class _Face(NamedTuple):
    points: np.ndarray   # (N, 3) metres, world frame, in order around the face
    rgb: tuple[int, int, int]


class _Object(NamedTuple):
    faces: list          # _Face, drawn in order (an object's visible faces never overlap: convex)
    distance: float      # horizontal distance from the camera to the footprint: the painter's order


class SceneRenderer:
    """Frames of one arena through one :class:`PinholeCamera` (another may be given per frame).

    ``render(x, y, heading, obstacles)`` has the plan renderer's signature, so
    the sim node draws with either; ``heights`` (per obstacle cell, metres),
    ``strays`` and ``hide`` are the 3-D scene's extras.
    """

    def __init__(self, spec: GridSpec, camera: PinholeCamera, cell_size_m: float, style: RenderStyle | None = None,
                 scene: SceneStyle | None = None, *, plan_view: bool = True):
        if not cell_size_m > 0:
            raise ValueError(f"cell size must be positive, got {cell_size_m!r} m")
        self.spec = spec
        self.camera = camera
        self.cell_m = float(cell_size_m)
        self.style = style or RenderStyle.from_config()
        self.scene = scene or SceneStyle.from_config()
        self._plan = ArenaRenderer(spec, self.style)
        self.plan: ArenaRenderer | None = None
        self.plan = self._plan if plan_view and self._is_plan(camera) else None
        self._floor_key: PinholeCamera | None = None
        self._floor: np.ndarray | None = None
        self._texture: np.ndarray | None = None
        self._box_cache: tuple | None = None

    @classmethod
    def from_config(cls, spec: GridSpec, cfg: Mapping | None = None, style: RenderStyle | None = None,
                    **view) -> "SceneRenderer":
        """The sim's overhead camera: arena.yaml's ``overhead_camera`` (entries replaced by ``view``) and ``scene``."""
        cfg = _config.load(ARENA_FILE) if cfg is None else cfg
        style = style or RenderStyle.from_config()
        cell_m = arena_cell_size_m(cfg)
        camera = OverheadView.from_config(cfg, **view).camera(spec, cell_m, style.width, style.height,
                                                               style.margin_px)
        return cls(spec, camera, cell_m, style, SceneStyle.from_config(cfg))

    # ------------------------------------------------------------------ public
    @property
    def is_plan(self) -> bool:
        """True when frames are the plan renderer's, pixel for pixel."""
        return self.plan is not None

    def arena_corners(self, camera: PinholeCamera | None = None) -> np.ndarray:
        """The arena's four floor corners in the image (top-left, top-right, bottom-right, bottom-left),
        pixels, as a user clicks them: what perception's ``arena_corners`` should hold."""
        if self.plan is not None and camera is None:
            return self.plan.arena_corners()
        w, h = self.spec.cols * self.cell_m, self.spec.rows * self.cell_m
        return (camera or self.camera).project(np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0]], float))

    def to_pixels(self, x: float, y: float, z_m: float = 0.0, camera: PinholeCamera | None = None):
        """Cell coordinates (and a height in metres) to pixel coordinates; NaN behind the camera."""
        if self.plan is not None and camera is None and z_m == 0:
            return self.plan.to_pixels(x, y)
        u, v = (camera or self.camera).project(np.array([[x * self.cell_m, y * self.cell_m, z_m]]))[0]
        return float(u), float(v)

    def render(self, x: float, y: float, heading: float, obstacles: Iterable[Cell], *,
               heights: Mapping[Cell, float] | None = None, colours: Mapping[Cell, Sequence[int]] | None = None,
               strays: Sequence[Prism] = (),
               hide: str | None = None, camera: PinholeCamera | None = None, draw_robot: bool = True) -> np.ndarray:
        """An RGB frame with the robot centred at (x, y) cells facing ``heading``.

        ``heights``: metres per obstacle cell (default: the scene's
        ``obstacle_height_m``); ``colours``: RGB per obstacle cell (default:
        the style's ``obstacle_rgb``); ``strays``: other objects; ``hide``: ``"front"``
        or ``"rear"`` leaves that marker off the plate; ``camera``: another
        camera for this frame, e.g. one on the robot (then ``draw_robot=False``:
        a camera does not see the robot that carries it).
        """
        obstacles = tuple(sorted(tuple(o) for o in obstacles))
        if self.plan is not None and camera is None and not strays and hide is None and draw_robot and not colours \
                and (not heights or not any(heights.get(o, 0.0) for o in obstacles)):
            return self.plan.render(x, y, heading, obstacles)
        cam = camera or self.camera
        img = self._floor_image(cam).copy()
        objects = list(self._boxes(obstacles, heights, cam, colours))
        if draw_robot:
            objects.append(self._robot(x, y, heading, hide, cam))
        objects += [self._prism(p.footprint, p.height_m, p.rgb, cam) for p in strays]
        for obj in sorted(objects, key=lambda o: -o.distance):
            for face in obj.faces:
                self._fill(img, face, cam)
        return img

    def render_cell(self, agent: Cell, heading: float, obstacles: Iterable[Cell], **extras) -> np.ndarray:
        return self.render(agent[1] + 0.5, agent[0] + 0.5, heading, obstacles, **extras)

    def background(self, obstacles: Iterable[Cell]) -> np.ndarray:
        """The arena without the robot."""
        if self.plan is not None:
            return self.plan.background(obstacles)
        img = self._floor_image(self.camera).copy()
        for obj in sorted(self._boxes(tuple(sorted(tuple(o) for o in obstacles)), None, self.camera),
                          key=lambda o: -o.distance):
            for face in obj.faces:
                self._fill(img, face, self.camera)
        return img

    def marker_discs(self, x: float, y: float, heading: float) -> tuple[Disc, Disc]:
        """Discs (pixels) that cover the (front, rear) markers as drawn for a robot at (x, y, heading)."""
        if self.plan is not None:
            return self.plan.marker_discs(x, y, heading)
        s = self.style
        fx, fy = math.sin(heading), -math.cos(heading)
        z = self.scene.plate_height_m
        discs = []
        for sign in (1.0, -1.0):
            mx, my = x + sign * fx * s.marker_offset_cells, y + sign * fy * s.marker_offset_cells
            rim = circle_footprint(mx, my, s.marker_radius_cells, 16) * self.cell_m
            pts = self.camera.project(np.hstack([np.vstack([[mx * self.cell_m, my * self.cell_m], rim]),
                                                 np.full((17, 1), z)]))
            u, v = pts[0]
            discs.append(Disc(float(u), float(v), float(np.max(np.hypot(*(pts[1:] - pts[0]).T))) + 1.5))
        return discs[0], discs[1]

    # --------------------------------------------------------------- internals
    def _is_plan(self, camera: PinholeCamera) -> bool:
        s = self.scene
        if s.obstacle_height_m or s.plate_height_m or camera.lens.k1 or camera.lens.k2:
            return False
        if not np.allclose(camera.rotation, [[1, 0, 0], [0, 1, 0], [0, 0, -1]], atol=1e-12):
            return False
        return bool(np.allclose(self.arena_corners(camera), self._plan.arena_corners(), atol=1e-6))

    def _texture_image(self) -> np.ndarray:
        """The floor in cells: the plan's board inside, the border band and the room's floor around it."""
        if self._texture is None:
            ppc, margin = self.scene.floor_pixels_per_cell, 2
            spec = self.spec
            style = RenderStyle(**{**self.style.__dict__, "width": (spec.cols + 2 * margin) * ppc,
                                   "height": (spec.rows + 2 * margin) * ppc, "margin_px": margin * ppc})
            tex = ArenaRenderer(spec, style).background(()).copy()
            inside = np.zeros(tex.shape[:2], bool)
            inside[margin * ppc:(margin + spec.rows) * ppc + 1, margin * ppc:(margin + spec.cols) * ppc + 1] = True
            tex[~inside] = self.scene.surround_rgb
            b = int(round(self.scene.border_width_cells * ppc))
            if b > 0:
                x0, y0 = margin * ppc, margin * ppc
                x1, y1 = (margin + spec.cols) * ppc, (margin + spec.rows) * ppc
                band = np.zeros_like(inside)
                band[y0 - b:y1 + b + 1, x0 - b:x1 + b + 1] = True
                tex[band & ~inside] = self.scene.border_rgb
            self._texture = tex
        return self._texture

    def _floor_image(self, cam: PinholeCamera) -> np.ndarray:
        if self._floor_key != cam:
            ppc, margin = self.scene.floor_pixels_per_cell, 2
            tex = self._texture_image()
            floor = cam.floor_points()
            # texture pixel of a floor point: the plan's convention, (margin + x_cells) * ppc
            map_x = ((floor[..., 0] / self.cell_m + margin) * ppc).astype(np.float32)
            map_y = ((floor[..., 1] / self.cell_m + margin) * ppc).astype(np.float32)
            missed = ~np.isfinite(map_x)
            map_x[missed] = -1e6
            map_y[missed] = -1e6
            map_x = np.clip(map_x, -1e6, 1e6)
            map_y = np.clip(map_y, -1e6, 1e6)
            img = cv2.remap(tex, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=tuple(int(c) for c in self.scene.surround_rgb))
            xn, _ = cam.lens.normalized_pixels()
            img[missed] = self.scene.wall_rgb          # above the horizon
            img[~np.isfinite(xn)] = 0                  # beyond what the lens can show
            self._floor, self._floor_key = img, cam
        return self._floor

    def _boxes(self, obstacles: tuple, heights: Mapping[Cell, float] | None, cam: PinholeCamera,
               colours: Mapping[Cell, Sequence[int]] | None = None) -> list:
        key = (obstacles, None if heights is None else tuple(heights.get(o, 0.0) for o in obstacles),
               None if colours is None else tuple(tuple(colours.get(o, ())) for o in obstacles), cam)
        if self._box_cache is None or self._box_cache[0] != key:
            inset = OBSTACLE_INSET_CELLS
            boxes = []
            for r, c in obstacles:
                rgb = tuple(colours[(r, c)]) if colours and (r, c) in colours else self.style.obstacle_rgb
                h = self.scene.obstacle_height_m if heights is None else float(heights.get((r, c), 0.0))
                foot = np.array([[c + inset, r + inset], [c + 1 - inset, r + inset],
                                 [c + 1 - inset, r + 1 - inset], [c + inset, r + 1 - inset]])
                boxes.append(self._prism(foot, h, rgb, cam))
            self._box_cache = (key, boxes)
        return self._box_cache[1]

    def _robot(self, x: float, y: float, heading: float, hide: str | None, cam: PinholeCamera) -> _Object:
        s, z = self.style, self.scene.plate_height_m
        body = self._prism(circle_footprint(x, y, s.robot_radius_cells), z, s.robot_body_rgb, cam)
        fx, fy = math.sin(heading), -math.cos(heading)
        faces = list(body.faces)
        if cam.position[2] > z:    # the plate is seen from above
            for sign, rgb, name in ((1.0, s.marker_front_rgb, "front"), (-1.0, s.marker_rear_rgb, "rear")):
                if hide == name:
                    continue
                disc = circle_footprint(x + sign * fx * s.marker_offset_cells, y + sign * fy * s.marker_offset_cells,
                                        s.marker_radius_cells) * self.cell_m
                faces.append(_Face(np.hstack([disc, np.full((len(disc), 1), z)]), tuple(rgb)))
        return _Object(faces, body.distance)

    def _prism(self, footprint_cells: np.ndarray, height_m: float, rgb, cam: PinholeCamera) -> _Object:
        foot = np.asarray(footprint_cells, float) * self.cell_m
        if _signed_area(foot) < 0:
            foot = foot[::-1]
        c = np.array(cam.position)
        faces = []
        lo, hi = self.scene.side_shade
        if height_m > 0:
            nxt = np.roll(foot, -1, axis=0)
            for a, b in zip(foot, nxt):
                edge = b - a
                # outward normal of a counter-clockwise polygon (x right, y down: a clockwise turn on screen)
                normal = np.array([edge[1], -edge[0]]) / max(np.hypot(*edge), 1e-12)
                if np.dot(c[:2] - a, normal) <= 0:
                    continue       # faces away from the camera
                shade = lo + (hi - lo) * 0.5 * (1.0 + float(np.dot(normal, _LIGHT)))
                quad = np.array([[a[0], a[1], 0.0], [b[0], b[1], 0.0], [b[0], b[1], height_m], [a[0], a[1], height_m]])
                faces.append(_Face(quad, tuple(int(round(shade * v)) for v in rgb)))
        if c[2] > height_m:
            faces.append(_Face(np.hstack([foot, np.full((len(foot), 1), height_m)]), tuple(int(v) for v in rgb)))
        return _Object(faces, distance_to_polygon(c[:2], foot))

    def _fill(self, img: np.ndarray, face: _Face, cam: PinholeCamera) -> None:
        pts = _clip_near(cam.to_camera(face.points))
        if len(pts) < 3:
            return
        if cam.lens.k1 or cam.lens.k2:
            pts = self._subdivide(pts, cam)
        uv = cam.project_camera(pts)
        lim = 4.0 * max(img.shape)       # far outside the frame: cut before fixed-point conversion
        uv = np.clip(uv, -lim, lim)
        poly = np.round(uv * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(img, [poly], face.rgb, lineType=cv2.LINE_AA, shift=_SHIFT)

    @staticmethod
    def _subdivide(pts: np.ndarray, cam: PinholeCamera) -> np.ndarray:
        """Split each edge into pieces of about ``_SEGMENT_PX`` pixels, so distortion can bend it."""
        nxt = np.roll(pts, -1, axis=0)
        f = max(cam.lens.fx, cam.lens.fy)
        length = np.hypot(*(nxt[:, :2] / nxt[:, 2:3] - pts[:, :2] / pts[:, 2:3]).T) * f
        out = []
        for a, b, n in zip(pts, nxt, np.clip(np.ceil(length / _SEGMENT_PX), 1, 64).astype(int)):
            t = np.arange(n)[:, None] / n
            out.append(a + t * (b - a))
        return np.concatenate(out)


def floor_picture(camera: PinholeCamera, picture: np.ndarray, metres_per_pixel: float,
                  origin_m: tuple[float, float] = (0.0, 0.0),
                  outside_rgb: Sequence[int] = (165, 160, 150)) -> np.ndarray:
    """What ``camera`` sees of a flat picture lying on the floor (a printed checkerboard, a mat), lens included.

    ``picture`` (H x W x 3 uint8) lies with its top-left corner at ``origin_m``
    (world metres, x east, y south), its columns along x and its rows along y,
    ``metres_per_pixel`` per picture pixel; the floor around it is
    ``outside_rgb`` and what lies above the horizon the scene's wall colour is
    not drawn (black). Each frame pixel is looked up through its ray (bilinear
    in the picture: a picture pixel about a frame pixel wide gives edges about a
    pixel soft, as a lens draws them).
    """
    if not metres_per_pixel > 0:
        raise ValueError(f"metres_per_pixel must be positive, got {metres_per_pixel!r}")
    floor = camera.floor_points()
    map_x = ((floor[..., 0] - origin_m[0]) / metres_per_pixel - 0.5).astype(np.float32)
    map_y = ((floor[..., 1] - origin_m[1]) / metres_per_pixel - 0.5).astype(np.float32)
    missed = ~np.isfinite(map_x) | ~np.isfinite(map_y)
    map_x[missed] = -1e6
    map_y[missed] = -1e6
    img = cv2.remap(np.ascontiguousarray(picture), np.clip(map_x, -1e6, 1e6), np.clip(map_y, -1e6, 1e6),
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=tuple(int(c) for c in outside_rgb))
    img[missed] = 0
    return img


def checkerboard(inner: tuple[int, int], square_px: int, border_squares: float = 1.0) -> np.ndarray:
    """An RGB checkerboard of ``inner`` (columns, rows) inner corners, ``square_px`` pixels a square, on
    white paper ``border_squares`` squares wide around it (what OpenCV's findChessboardCorners looks for).
    The first square (top-left) is black."""
    cols, rows = inner[0] + 1, inner[1] + 1
    b = int(round(border_squares * square_px))
    board = np.full((rows * square_px + 2 * b, cols * square_px + 2 * b, 3), 255, np.uint8)
    for r in range(rows):
        for c in range(cols):
            if (r + c) % 2 == 0:
                board[b + r * square_px:b + (r + 1) * square_px, b + c * square_px:b + (c + 1) * square_px] = 20
    return board


def overhead_renderer(spec: GridSpec, cfg: Mapping | None = None, style: RenderStyle | None = None):
    """The sim's camera picture: a :class:`SceneRenderer` of arena.yaml's ``overhead_camera`` and
    ``scene``, or, for an arena file without those sections (a variant written before them), the plan
    (:class:`~gridnav_sim.render.ArenaRenderer`), which is what their defaults draw too."""
    cfg = _config.load(ARENA_FILE) if cfg is None else cfg
    if "overhead_camera" not in cfg and "scene" not in cfg:
        return ArenaRenderer(spec, style)
    return SceneRenderer.from_config(spec, cfg, style)


# ------------------------------------------------------------------- geometry
def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def distance_to_polygon(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance from a point to a convex polygon (0 inside it)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18), 0.0, 1.0)
    nearest = a + t[:, None] * ab
    d = float(np.min(np.hypot(*(nearest - p).T)))
    cross = ab[:, 0] * (p[1] - a[:, 1]) - ab[:, 1] * (p[0] - a[:, 0])
    return 0.0 if (np.all(cross >= 0) or np.all(cross <= 0)) else d


def _clip_near(pts: np.ndarray) -> np.ndarray:
    """A camera-frame polygon cut to the part in front of the near plane (Sutherland-Hodgman, one plane)."""
    inside = pts[:, 2] >= _NEAR_M
    if inside.all():
        return pts
    out = []
    for i in range(len(pts)):
        a, b = pts[i], pts[(i + 1) % len(pts)]
        ia, ib = a[2] >= _NEAR_M, b[2] >= _NEAR_M
        if ia:
            out.append(a)
        if ia != ib:
            t = (_NEAR_M - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out) if out else np.empty((0, 3))
