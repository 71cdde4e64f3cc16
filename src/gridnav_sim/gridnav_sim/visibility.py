"""What the on-board camera sees: which cells a pose of the robot reveals. Pure numpy, no ROS.

One visibility model for everything that works from the robot's own view (training, the
baselines, the tests, a renderer's check). The camera's geometry is ``config/onboard.yaml``;
the height of the obstacle blocks it sees is there too (``scene``); the metric scale and the
blocks' side are ``config/gridnav.yaml``'s ``arena.cell_size_m`` and ``config/arena.yaml``'s ``obstacle_side_m``.

**The rule.** Coordinates are the physical model's: ``x`` along the columns, ``y`` along
the rows, in cell units, heading ``h`` clockwise from north (towards row 0), so "ahead" is
``f = (sin h, -cos h)`` and "right" is ``(cos h, sin h)``. A robot on cell ``(r, c)`` stands
at its centre ``(c + 0.5, r + 0.5)``; the lens is ``ahead_m`` ahead of that, ``height_m``
above the floor, its optical axis along the heading and ``tilt_deg`` below the horizontal;
a pinhole of ``width_px`` x ``height_px`` pixels with square pixels, the principal point at
the image's centre and ``hfov_deg`` across. Cell ``(r', c')`` is **visible** from that pose
when all three hold for ``Q``, the point of the floor at the cell's centre:

1. ``Q`` projects into the image: in front of the lens, and its pixel ``(u, v)`` within
   ``0 <= u <= width_px``, ``0 <= v <= height_px``;
2. ``Q`` is at most ``range_cells`` from the robot's centre (on the floor);
3. the straight segment from the lens to ``Q`` passes through no obstacle block other than
   the cell's own (a block: a box of ``obstacle_side_m`` square centred in its cell, from the
   floor up to ``obstacle_height_m``; the robot's own cell holds none; a segment that only
   grazes a block's surface is not cut).

So the pixel at ``Q``'s projection shows the cell itself: its floor, or its own block if it
holds one (the segment to ``Q`` enters the block before it reaches the floor). That is what
a renderer of this camera is checked against. What the rule leaves out: the robot's own
body (the lens is at its front), the arena's border (no cell lies behind it), anything but
a cell's centre (a cell half in view but with its centre out of view is not seen).

:func:`visible_cells` computes the rule for one pose; :class:`VisibilityTable` holds it,
computed once per arena and heading, for a whole batch of poses at once (what the batched
on-board world uses; the tests hold it against :func:`visible_cells`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

from gridnav_core import config as _config
from gridnav_core.gridworld import Cell, GridSpec
from gridnav_core.onboard import ONBOARD_FILE

from .physical.robot import arena_cell_size_m

ARENA_FILE = "arena.yaml"
_EPS = 1e-9


@dataclass(frozen=True)
class OnboardCamera:
    """The on-board camera and the scale of the arena it looks at (metres, degrees, pixels)."""

    height_m: float
    ahead_m: float
    tilt_deg: float
    hfov_deg: float
    width_px: int
    height_px: int
    range_cells: float
    cell_size_m: float          # config/gridnav.yaml arena.cell_size_m
    obstacle_side_m: float      # config/arena.yaml arena.obstacle_side_m
    obstacle_height_m: float    # config/onboard.yaml scene.obstacle_height_m

    CAMERA_KEYS = ("height_m", "ahead_m", "tilt_deg", "hfov_deg", "width_px", "height_px", "range_cells")

    def __post_init__(self):
        for name in ("height_m", "hfov_deg", "range_cells", "cell_size_m", "obstacle_side_m", "obstacle_height_m"):
            _positive(name, getattr(self, name))
        _number("ahead_m", self.ahead_m)
        _number("tilt_deg", self.tilt_deg)
        if not -90.0 < self.tilt_deg < 90.0:
            raise _config.ConfigError(f"{ONBOARD_FILE} camera.tilt_deg must be between -90 and 90, got {self.tilt_deg}")
        if not self.hfov_deg < 180.0:
            raise _config.ConfigError(f"{ONBOARD_FILE} camera.hfov_deg must be below 180, got {self.hfov_deg}")
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise _config.ConfigError(f"{ONBOARD_FILE} camera.{name} must be a positive integer, got {value!r}")
        if not self.obstacle_side_m <= self.cell_size_m:
            raise _config.ConfigError(f"{ARENA_FILE} arena.obstacle_side_m ({self.obstacle_side_m}) must fit in a "
                                      f"cell ({self.cell_size_m} m)")

    @classmethod
    def from_config(cls, onboard: Mapping | None = None, arena: Mapping | None = None, **overrides) -> "OnboardCamera":
        """Read ``config/onboard.yaml``'s camera and block height, ``config/arena.yaml``'s block side and
        ``config/gridnav.yaml``'s cell size;
        ``overrides`` replace fields."""
        onboard = _config.load(ONBOARD_FILE) if onboard is None else onboard
        arena = _config.load(ARENA_FILE) if arena is None else arena
        camera = onboard.get("camera") if isinstance(onboard, Mapping) else None
        if not isinstance(camera, Mapping):
            raise _config.ConfigError(f"{ONBOARD_FILE} must hold a camera mapping")
        unknown = sorted(set(camera) - set(cls.CAMERA_KEYS))
        missing = sorted(set(cls.CAMERA_KEYS) - set(camera) - set(overrides))
        if unknown or missing:
            raise _config.ConfigError(f"{ONBOARD_FILE} camera: unknown keys {unknown}, missing keys {missing}")
        try:
            scale = {"obstacle_side_m": arena["arena"]["obstacle_side_m"]}
        except (KeyError, TypeError):
            raise _config.ConfigError(f"{ARENA_FILE} has no arena.obstacle_side_m") from None
        # The one cell size the sim and perception share: config/gridnav.yaml's.
        scale["cell_size_m"] = arena_cell_size_m(arena)
        if "obstacle_height_m" not in overrides:
            try:
                scale["obstacle_height_m"] = onboard["scene"]["obstacle_height_m"]
            except (KeyError, TypeError):
                raise _config.ConfigError(f"{ONBOARD_FILE} has no scene.obstacle_height_m") from None
        return cls(**{**dict(camera), **scale, **overrides})

    # ------------------------------------------------------------ cell units
    @property
    def lens_height_cells(self) -> float:
        return self.height_m / self.cell_size_m

    @property
    def lens_ahead_cells(self) -> float:
        return self.ahead_m / self.cell_size_m

    @property
    def block_height_cells(self) -> float:
        return self.obstacle_height_m / self.cell_size_m

    @property
    def block_inset_cells(self) -> float:
        """How far a block's sides stand inside its cell's edges."""
        return (1.0 - self.obstacle_side_m / self.cell_size_m) / 2.0

    @property
    def focal_px(self) -> float:
        """The pinhole's focal length in pixels (the same across and down: square pixels)."""
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.height_px / 2.0) / self.focal_px))

    # -------------------------------------------------------------- geometry
    def lens(self, cell: Cell, heading: float) -> tuple[float, float, float]:
        """(x, y, z) of the lens of a robot on ``cell`` facing ``heading`` (radians), cell units."""
        x, y = cell[1] + 0.5, cell[0] + 0.5
        a = self.lens_ahead_cells
        return x + a * math.sin(heading), y - a * math.cos(heading), self.lens_height_cells

    def project(self, cell: Cell, heading: float, x: float, y: float, z: float = 0.0) -> tuple[float, float] | None:
        """Pixel ``(u, v)`` of the point ``(x, y, z)`` (cell units) seen from the pose, or None behind the lens."""
        lx, ly, lz = self.lens(cell, heading)
        dx, dy, below = x - lx, y - ly, lz - z
        ahead = dx * math.sin(heading) - dy * math.cos(heading)
        right = dx * math.cos(heading) + dy * math.sin(heading)
        tilt = math.radians(self.tilt_deg)
        depth = ahead * math.cos(tilt) + below * math.sin(tilt)    # along the optical axis
        down = below * math.cos(tilt) - ahead * math.sin(tilt)     # image y grows downwards
        if depth <= _EPS:
            return None
        f = self.focal_px
        return self.width_px / 2.0 + f * right / depth, self.height_px / 2.0 + f * down / depth

    def in_view(self, cell: Cell, heading: float, target: Cell) -> bool:
        """Conditions 1 and 2 of the rule: ``target``'s centre in the image and within range."""
        x, y = target[1] + 0.5, target[0] + 0.5
        if math.hypot(x - (cell[1] + 0.5), y - (cell[0] + 0.5)) > self.range_cells + _EPS:
            return False
        uv = self.project(cell, heading, x, y)
        return uv is not None and -_EPS <= uv[0] <= self.width_px + _EPS and -_EPS <= uv[1] <= self.height_px + _EPS

    def blocks_between(self, cell: Cell, heading: float, target: Cell) -> list[Cell]:
        """The cells whose block, were there one, would cut the segment from the lens to ``target``'s centre
        (``target`` itself and the robot's own cell, where no block can stand, excluded): condition 3 asks that
        none of them holds an obstacle."""
        lens = np.array(self.lens(cell, heading))
        goal = np.array([target[1] + 0.5, target[0] + 0.5, 0.0])
        x_lo, x_hi = sorted((lens[0], goal[0]))
        y_lo, y_hi = sorted((lens[1], goal[1]))
        found = []
        for r in range(int(math.floor(y_lo)), int(math.floor(y_hi)) + 1):
            for c in range(int(math.floor(x_lo)), int(math.floor(x_hi)) + 1):
                if (r, c) not in (tuple(target), tuple(cell)) and self._cuts_block(lens, goal, (r, c)):
                    found.append((r, c))
        return found

    def _cuts_block(self, p: np.ndarray, q: np.ndarray, block: Cell) -> bool:
        """Does the open segment p -> q pass through the inside of ``block``'s box (slab test)?"""
        r, c = block
        i = self.block_inset_cells
        lo = np.array([c + i, r + i, 0.0])
        hi = np.array([c + 1.0 - i, r + 1.0 - i, self.block_height_cells])
        t0, t1 = 0.0, 1.0
        d = q - p
        for axis in range(3):
            if abs(d[axis]) < 1e-12:
                if not lo[axis] + _EPS < p[axis] < hi[axis] - _EPS:
                    return False
                continue
            a, b = (lo[axis] - p[axis]) / d[axis], (hi[axis] - p[axis]) / d[axis]
            t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        return t1 - t0 > 1e-7


def heading_angles(spec: GridSpec) -> np.ndarray:
    """(8,) each action's heading in radians, clockwise from north."""
    return np.array([spec.heading_radians(a) for a in range(spec.n_actions)])


def visible_cells(spec: GridSpec, camera: OnboardCamera, cell: Cell, action: int,
                  obstacles: Iterable[Cell]) -> frozenset[Cell]:
    """The cells a robot on ``cell`` facing heading ``action`` sees, among ``obstacles`` (the rule above)."""
    heading = spec.heading_radians(action)
    blocked = set(map(tuple, obstacles))
    reach = int(math.ceil(camera.range_cells))
    seen = set()
    for r in range(cell[0] - reach, cell[0] + reach + 1):
        for c in range(cell[1] - reach, cell[1] + reach + 1):
            if not spec.inside((r, c)) or not camera.in_view(cell, heading, (r, c)):
                continue
            if not any(b in blocked for b in camera.blocks_between(cell, heading, (r, c))):
                seen.add((r, c))
    return frozenset(seen)


class VisibilityTable:
    """The rule, tabulated for every pose of one arena, applied to many layouts at once.

    The geometry is the same from every cell (only the arena's edge clips it), so the
    candidate cells of a heading and the cells whose blocks could hide each are worked out
    once per heading, relative to the robot's cell, and then placed on every cell: for pose
    ``p = cell * 8 + action``, ``targets[p]`` (K,) are the cells in view and range (``cells``
    where there is none, a spare column that is never an obstacle), ``blockers[p]`` (K, M)
    the cells whose obstacle would hide each (``cells`` likewise).
    """

    def __init__(self, spec: GridSpec, camera: OnboardCamera):
        self.spec, self.camera = spec, camera
        n_cells, n_actions = spec.n_cells, spec.n_actions
        reach = int(math.ceil(camera.range_cells)) + 1
        # Relative geometry, from a cell far from every edge.
        centre = (reach, reach)
        relative = []
        for a in range(n_actions):
            h = spec.heading_radians(a)
            rows = []
            for dr in range(-reach, reach + 1):
                for dc in range(-reach, reach + 1):
                    target = (centre[0] + dr, centre[1] + dc)
                    if target != centre and camera.in_view(centre, h, target):
                        hide = [(br - centre[0], bc - centre[1]) for br, bc in camera.blocks_between(centre, h, target)]
                        rows.append(((dr, dc), hide))
            relative.append(rows)
        self.relative = relative   # per action: [((dr, dc), [(dr, dc) of each blocker]), ...]
        k = max(1, max(len(rows) for rows in relative))
        m = max(1, max((len(h) for rows in relative for _, h in rows), default=1))
        targets = np.full((n_cells * n_actions, k), n_cells, dtype=np.int64)
        blockers = np.full((n_cells * n_actions, k, m), n_cells, dtype=np.int64)
        for cell in range(n_cells):
            r, c = divmod(cell, spec.cols)
            for a, rows in enumerate(relative):
                p = cell * n_actions + a
                j = 0
                for (dr, dc), hide in rows:
                    if not spec.inside((r + dr, c + dc)):
                        continue
                    targets[p, j] = (r + dr) * spec.cols + c + dc
                    inside = [(r + br) * spec.cols + c + bc for br, bc in hide if spec.inside((r + br, c + bc))]
                    blockers[p, j, :len(inside)] = inside
                    j += 1
        self.targets, self.blockers = targets, blockers

    def reveal(self, cells: np.ndarray, actions: np.ndarray, obstacle_masks: np.ndarray) -> np.ndarray:
        """(N, cells + 1) bool: the cells each pose sees on its layout (the last column is spare, always False).

        ``cells`` and ``actions`` (N,) are the poses, ``obstacle_masks`` (N, cells) their layouts.
        """
        n = len(cells)
        pose = np.asarray(cells, dtype=np.int64) * self.spec.n_actions + np.asarray(actions, dtype=np.int64)
        masks = np.zeros((n, self.spec.n_cells + 1), dtype=bool)
        masks[:, :-1] = obstacle_masks
        targets = self.targets[pose]                                            # (N, K)
        hidden = masks[np.arange(n)[:, None, None], self.blockers[pose]].any(axis=2)
        seen = np.zeros((n, self.spec.n_cells + 1), dtype=bool)
        rows = np.broadcast_to(np.arange(n)[:, None], targets.shape)
        keep = ~hidden
        seen[rows[keep], targets[keep]] = True
        seen[:, -1] = False
        return seen


def _number(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _config.ConfigError(f"{ONBOARD_FILE} camera.{name} must be a number, got {value!r}")


def _positive(name: str, value) -> None:
    _number(name, value)
    if not value > 0:
        where = (f"{ARENA_FILE} arena" if name in ("cell_size_m", "obstacle_side_m") else
                 f"{ONBOARD_FILE} scene" if name == "obstacle_height_m" else f"{ONBOARD_FILE} camera")
        raise _config.ConfigError(f"{where}.{name} must be positive, got {value!r}")
