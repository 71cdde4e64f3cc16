"""The overhead-camera picture of the arena (section III.A, Fig. 1 and 3).

A board divided into cells, green obstacles, the goal end line along row 0,
and the robot: a dark disc with a red marker at its front and a blue one at
its rear, so the blue-to-red vector is its heading. The robot pose is
continuous (cell units: x along columns, y along rows, heading clockwise from
north in radians), so the same renderer serves the grid world (cell centres)
and the physical arena model. Frames are RGB, uint8, height x width x 3.

This is the arena's plan: the floor as seen from straight above, every object
flat on it. :mod:`gridnav_sim.scene` puts the same floor into 3-D and looks at
it through a pinhole camera; a straight-down camera on a flat scene is drawn
by this plan, pixel for pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, NamedTuple

import cv2
import numpy as np

from gridnav_core import config as _config
from gridnav_core.gridworld import Cell, GridSpec


#: An obstacle block is drawn this much (cells) inside each edge of its cell, like a block on a floor.
OBSTACLE_INSET_CELLS = 0.08


class Disc(NamedTuple):
    """A filled circle in pixels: where a marker is drawn."""

    u: float
    v: float
    radius: float


@dataclass(frozen=True)
class RenderStyle:
    width: int
    height: int
    margin_px: int
    board_rgb: tuple[int, int, int]
    grid_line_rgb: tuple[int, int, int]
    goal_rgb: tuple[int, int, int]
    goal_line_rgb: tuple[int, int, int]
    obstacle_rgb: tuple[int, int, int]
    robot_body_rgb: tuple[int, int, int]
    marker_front_rgb: tuple[int, int, int]
    marker_rear_rgb: tuple[int, int, int]
    robot_radius_cells: float
    marker_radius_cells: float
    marker_offset_cells: float

    @classmethod
    def from_config(cls, cfg: Mapping | None = None, **overrides) -> "RenderStyle":
        cfg = (_config.load() if cfg is None else cfg)["render"]
        try:
            fields = {}
            for name in cls.__dataclass_fields__:
                value = cfg[name]
                if name.endswith("_rgb"):
                    fields[name] = tuple(int(v) for v in value)
                elif name.endswith("_cells"):
                    fields[name] = float(value)
                else:
                    fields[name] = int(value)
        except (KeyError, TypeError, ValueError) as exc:
            raise _config.ConfigError(f"render section of the gridnav config: bad or missing {exc}") from exc
        fields.update(overrides)
        return cls(**fields)


class ArenaRenderer:
    """Draws frames of one arena; the board and obstacles are cached per layout."""

    def __init__(self, spec: GridSpec, style: RenderStyle | None = None):
        self.spec = spec
        self.style = style or RenderStyle.from_config()
        s = self.style
        self.cell_w = (s.width - 2 * s.margin_px) / spec.cols
        self.cell_h = (s.height - 2 * s.margin_px) / spec.rows
        if self.cell_w <= 0 or self.cell_h <= 0:
            raise ValueError(f"a {s.width}x{s.height} frame with margin {s.margin_px} leaves no room for the arena")
        self._cache_key: tuple | None = None
        self._background: np.ndarray | None = None

    def arena_corners(self) -> np.ndarray:
        """Image corners of the arena (top-left, top-right, bottom-right, bottom-left), pixels."""
        s = self.style
        x0, y0, x1, y1 = s.margin_px, s.margin_px, s.width - s.margin_px, s.height - s.margin_px
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)

    def to_pixels(self, x: float, y: float) -> tuple[float, float]:
        """Cell coordinates (x along columns, y along rows) to pixel coordinates."""
        m = self.style.margin_px
        return m + x * self.cell_w, m + y * self.cell_h

    def background(self, obstacles: Iterable[Cell]) -> np.ndarray:
        key = tuple(sorted(tuple(o) for o in obstacles))
        if key != self._cache_key:
            self._background = self._draw_background(key)
            self._cache_key = key
        return self._background

    def _draw_background(self, obstacles) -> np.ndarray:
        s, spec = self.style, self.spec
        img = np.empty((s.height, s.width, 3), dtype=np.uint8)
        img[:] = s.board_rgb
        x0, y0 = self.to_pixels(0, spec.goal_row)
        x1, y1 = self.to_pixels(spec.cols, spec.goal_row + 1)
        cv2.rectangle(img, _pt(x0, y0), _pt(x1, y1), s.goal_rgb, thickness=-1)
        for r in range(spec.rows + 1):
            _, y = self.to_pixels(0, r)
            cv2.line(img, _pt(x0, y), _pt(x1, y), s.grid_line_rgb, 1)
        for c in range(spec.cols + 1):
            x, _ = self.to_pixels(c, 0)
            cv2.line(img, _pt(x, y0), _pt(x, self.to_pixels(0, spec.rows)[1]), s.grid_line_rgb, 1)
        inset = OBSTACLE_INSET_CELLS
        for r, c in obstacles:
            a = self.to_pixels(c + inset, r + inset)
            b = self.to_pixels(c + 1 - inset, r + 1 - inset)
            cv2.rectangle(img, _pt(*a), _pt(*b), s.obstacle_rgb, thickness=-1)
        # The end line: a thick dark band along the lower edge of the goal row.
        thick = max(2, int(round(0.06 * self.cell_h)))
        cv2.line(img, _pt(x0, y1), _pt(x1, y1), s.goal_line_rgb, thick)
        return img

    def render(self, x: float, y: float, heading: float, obstacles: Iterable[Cell]) -> np.ndarray:
        """A frame with the robot centred at cell coordinates (x, y), facing ``heading``."""
        s = self.style
        img = self.background(obstacles).copy()
        scale = min(self.cell_w, self.cell_h)
        cx, cy = self.to_pixels(x, y)
        fx, fy = math.sin(heading), -math.cos(heading)  # image y grows downwards
        off = s.marker_offset_cells * scale
        cv2.circle(img, _pt(cx, cy), int(round(s.robot_radius_cells * scale)), s.robot_body_rgb, -1, cv2.LINE_AA)
        rad = int(round(s.marker_radius_cells * scale))
        cv2.circle(img, _pt(cx + fx * off, cy + fy * off), rad, s.marker_front_rgb, -1, cv2.LINE_AA)
        cv2.circle(img, _pt(cx - fx * off, cy - fy * off), rad, s.marker_rear_rgb, -1, cv2.LINE_AA)
        return img

    def render_cell(self, agent: Cell, heading: float, obstacles: Iterable[Cell]) -> np.ndarray:
        """A frame with the robot at the centre of a grid cell."""
        return self.render(agent[1] + 0.5, agent[0] + 0.5, heading, obstacles)

    def marker_discs(self, x: float, y: float, heading: float) -> tuple[Disc, Disc]:
        """The (front, rear) marker discs :meth:`render` draws for a robot at (x, y, heading)."""
        s = self.style
        scale = min(self.cell_w, self.cell_h)
        cx, cy = self.to_pixels(x, y)
        fx, fy = math.sin(heading), -math.cos(heading)
        off = s.marker_offset_cells * scale
        # One pixel more than drawn, so the anti-aliased rim goes too.
        rad = s.marker_radius_cells * scale + 1.5
        return Disc(cx + fx * off, cy + fy * off, rad), Disc(cx - fx * off, cy - fy * off, rad)


def _pt(x: float, y: float) -> tuple[int, int]:
    return int(round(x)), int(round(y))
