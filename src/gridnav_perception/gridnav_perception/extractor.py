"""Overhead camera frame to the 240-bit grid state and the robot pose (section III.A/B).

Pure OpenCV + numpy; no ROS import. The arena is calibrated by its four
corners in the image (top-left, top-right, bottom-right, bottom-left), which
give a homography between image pixels and cell coordinates, so a tilted
camera works as well as the renderer's straight-down one.

One frame costs two small warps instead of any full-frame work:

1. the whole arena is warped to a canonical top-down image of a few pixels
   per cell (``grid_pixels_per_cell``); green obstacles are counted per cell
   there, and the red (front) and blue (rear) markers are found coarsely;
2. a patch of about one cell around the robot is warped at a finer scale
   (``pose_pixels_per_cell``); the markers' centroids there give the pose to
   a small fraction of a cell and the heading to about a degree, and the dark
   body around them confirms that it is the robot.

Its parameters are :class:`~gridnav_perception.settings.PerceptionConfig`.

Cell coordinates follow the simulator: x along columns, y along rows, both in
cell units from the arena's top-left corner; the heading is clockwise from
north (towards row 0) in radians, in (-pi, pi]. A frame where a marker or the
body is missing, or the markers are implausibly far apart, yields ``None``:
no state rather than a wrong one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from gridnav_core.gridworld import GridSpec

from .settings import HUE_MAX, PerceptionConfig

@dataclass(frozen=True)
class ColourRange:
    """An HSV range; ``hue[0] > hue[1]`` means the range wraps through hue 0 (red)."""

    hue: tuple[int, int]
    min_saturation: int
    min_value: int

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """255 where a pixel of an HSV image is in the range, else 0."""
        lo, hi = self.hue
        if lo <= hi:
            return cv2.inRange(hsv, (lo, self.min_saturation, self.min_value), (hi, 255, 255))
        upper = cv2.inRange(hsv, (lo, self.min_saturation, self.min_value), (HUE_MAX, 255, 255))
        lower = cv2.inRange(hsv, (0, self.min_saturation, self.min_value), (hi, 255, 255))
        return cv2.bitwise_or(upper, lower)


@dataclass(frozen=True)
class Pose:
    """The robot's pose in cell coordinates; ``heading`` clockwise from north, radians in (-pi, pi]."""

    x: float
    y: float
    heading: float

    @property
    def cell(self) -> tuple[int, int]:
        """The (row, column) of the cell holding the robot's centre."""
        return int(math.floor(self.y)), int(math.floor(self.x))


@dataclass(frozen=True)
class Detection:
    """What one frame shows: the state (240 uint8 bits), the pose and the obstacle cells."""

    state: np.ndarray
    pose: Pose
    obstacles: tuple[tuple[int, int], ...]

    @property
    def cell(self) -> tuple[int, int]:
        return self.pose.cell


class GridExtractor:
    """Reads frames of one calibrated camera: ``extract(bgr_frame) -> Detection | None``."""

    def __init__(self, config: PerceptionConfig | None = None, spec: GridSpec | None = None):
        self.config = config or PerceptionConfig.from_yaml()
        self.config.validate()
        self.spec = spec or GridSpec.from_config()
        cfg, spec = self.config, self.spec
        self._obstacle = ColourRange(cfg.obstacle_hue, cfg.obstacle_min_saturation, cfg.obstacle_min_value)
        self._front = ColourRange(cfg.front_marker_hue, cfg.front_marker_min_saturation, cfg.front_marker_min_value)
        self._rear = ColourRange(cfg.rear_marker_hue, cfg.rear_marker_min_saturation, cfg.rear_marker_min_value)
        # cell coordinates -> image pixels, from the four calibrated corners
        cell_corners = np.array([[0, 0], [spec.cols, 0], [spec.cols, spec.rows], [0, spec.rows]], np.float32)
        self.cell_to_image = cv2.getPerspectiveTransform(cell_corners, cfg.corners_array().astype(np.float32))
        self.image_to_cell = np.linalg.inv(self.cell_to_image)  # for tools that map pixels back to cells
        g = cfg.grid_pixels_per_cell
        self._grid_size = (spec.cols * g, spec.rows * g)  # (width, height), as OpenCV wants
        self._grid_map = self.cell_to_image @ _pixels_to_cells(g, 0.0, 0.0)
        p = cfg.pose_pixels_per_cell
        # The pose patch reaches past the body, so markers are whole even if the coarse centre is off.
        self._patch_half = 1.25 * cfg.body_radius_cells
        self._patch_px = int(math.ceil(2 * self._patch_half * p))
        disc = np.zeros((self._patch_px, self._patch_px), np.uint8)
        centre = (self._patch_px - 1) / 2.0
        # 0.9: the outer rim of the body blurs into the floor; judge the inside.
        _disc(disc, centre, centre, 0.9 * cfg.body_radius_cells * p)
        self._body_disc = disc.astype(bool)
        self._body_disc_px = int(self._body_disc.sum())
        self._min_marker_px_grid = cfg.marker_min_area_cells * g * g
        self._min_marker_px_patch = cfg.marker_min_area_cells * p * p
        self._base_state = spec.encode(None, (), np.uint8)   # the goal line's bits alone
        self._occlusion = np.zeros((self._grid_size[1], self._grid_size[0]), np.uint8)

    # ------------------------------------------------------------------ public
    def extract(self, frame: np.ndarray) -> Detection | None:
        """The state and pose a BGR uint8 frame shows, or ``None`` when the robot is not found."""
        frame, to_hsv = self._readable(frame)
        cfg, spec = self.config, self.spec
        g = cfg.grid_pixels_per_cell
        hsv = cv2.cvtColor(self._warp_grid(frame), to_hsv)
        front = _largest_blob(self._front.mask(hsv), self._min_marker_px_grid)
        rear = _largest_blob(self._rear.mask(hsv), self._min_marker_px_grid)
        if front is None or rear is None:
            return None
        # canonical pixel (u, v) has its centre at cell coordinates ((u + 0.5) / g, (v + 0.5) / g)
        cx = (front[0] + rear[0] + 1.0) / (2 * g)
        cy = (front[1] + rear[1] + 1.0) / (2 * g)
        arena_value = cv2.mean(hsv)[2]
        pose = self._measure_pose(frame, to_hsv, cx, cy, arena_value)
        if pose is None:
            return None
        row, col = pose.cell
        if not (0 <= row < spec.rows and 0 <= col < spec.cols):
            return None
        obstacles = self._obstacle_cells(hsv, pose)
        state = self._base_state.copy()
        bits = state.reshape(spec.n_cells, spec.bits_per_cell)
        bits[:, spec.obstacle_bit] = obstacles.ravel()
        bits[row * spec.cols + col, spec.agent_bit] = 1
        cells = tuple((int(r), int(c)) for r, c in zip(*np.nonzero(obstacles)))
        return Detection(state, pose, cells)

    def cell_fractions(self, frame: np.ndarray, pose: Pose | None = None) -> np.ndarray:
        """(rows, cols) share of obstacle green per cell, of the pixels a robot at ``pose`` leaves
        in view (all pixels without a pose): what ``obstacle_min_fraction`` is compared with."""
        frame, to_hsv = self._readable(frame)
        return self._green_fractions(cv2.cvtColor(self._warp_grid(frame), to_hsv), pose)

    def canonical_view(self, frame: np.ndarray, pixels_per_cell: int | None = None) -> np.ndarray:
        """The frame warped to the canonical top-down image the extractor segments (BGR), or to
        one of ``pixels_per_cell`` (a larger one to look at: the debug image)."""
        frame, to_hsv = self._readable(frame)
        g = pixels_per_cell or self.config.grid_pixels_per_cell
        if g == self.config.grid_pixels_per_cell:
            grid = self._warp_grid(frame)
        else:
            grid = cv2.warpPerspective(frame, self.cell_to_image @ _pixels_to_cells(g, 0.0, 0.0),
                                       (self.spec.cols * g, self.spec.rows * g),
                                       flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        return grid if to_hsv == cv2.COLOR_BGR2HSV else np.ascontiguousarray(grid[:, :, ::-1])

    # --------------------------------------------------------------- internals
    def _readable(self, frame) -> tuple[np.ndarray, int]:
        """Check a BGR frame; returns pixels OpenCV reads without a copy and the HSV conversion for them.

        An RGB picture seen as BGR through a channel-reversing view (what
        ``image_codec.to_bgr`` hands over for ``rgb8``) has a negative channel
        stride, which OpenCV would copy at several times the cost of a whole
        extraction; the warps do not care about channel order, so the
        underlying RGB pixels are warped and converted as RGB instead.
        """
        self._check_frame(frame)
        if frame.strides[2] < 0:
            return frame[:, :, ::-1], cv2.COLOR_RGB2HSV
        return frame, cv2.COLOR_BGR2HSV

    def _warp_grid(self, frame: np.ndarray) -> np.ndarray:
        return cv2.warpPerspective(frame, self._grid_map, self._grid_size,
                                   flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)

    def _check_frame(self, frame) -> None:
        cfg = self.config
        if not isinstance(frame, np.ndarray):
            raise ValueError(f"frame must be a numpy array (height x width x 3, BGR uint8), got {type(frame).__name__}")
        if frame.dtype != np.uint8:
            raise ValueError(f"frame must have dtype uint8, got {frame.dtype}")
        if frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"frame must be height x width x 3 (BGR), got shape {frame.shape}")
        if frame.shape[:2] != (cfg.image_height, cfg.image_width):
            raise ValueError(f"frame is {frame.shape[1]}x{frame.shape[0]} but the calibration is for "
                             f"{cfg.image_width}x{cfg.image_height} (image_width x image_height)")

    def _measure_pose(self, frame: np.ndarray, to_hsv: int, cx: float, cy: float,
                      arena_value: float) -> Pose | None:
        """Refine the pose in a fine patch around the coarse centre; ``None`` unless it is the robot."""
        cfg = self.config
        p = cfg.pose_pixels_per_cell
        x0, y0 = cx - self._patch_half, cy - self._patch_half
        patch_map = self.cell_to_image @ _pixels_to_cells(p, x0, y0)
        # Outside the frame is black, not a copy of the edge: a marker cut by the frame edge
        # must not be smeared outwards.
        patch = cv2.warpPerspective(frame, patch_map, (self._patch_px, self._patch_px),
                                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        hsv = cv2.cvtColor(patch, to_hsv)
        front = _largest_blob(self._front.mask(hsv), self._min_marker_px_patch)
        rear = _largest_blob(self._rear.mask(hsv), self._min_marker_px_patch)
        if front is None or rear is None:
            return None
        fx, fy = x0 + (front[0] + 0.5) / p, y0 + (front[1] + 0.5) / p
        rx, ry = x0 + (rear[0] + 0.5) / p, y0 + (rear[1] + 0.5) / p
        dx, dy = fx - rx, fy - ry
        lo, hi = cfg.marker_separation_cells
        if not lo <= math.hypot(dx, dy) <= hi:
            return None
        dark = hsv[:, :, 2] <= cfg.body_max_value_ratio * arena_value
        if np.count_nonzero(dark & self._body_disc) < cfg.body_min_fraction * self._body_disc_px:
            return None
        # image rows grow southwards, so north is -y; clockwise from north: atan2(east, north)
        heading = math.atan2(dx, -dy)
        if heading <= -math.pi:
            heading = math.pi
        return Pose((fx + rx) / 2, (fy + ry) / 2, heading)

    def _obstacle_cells(self, hsv: np.ndarray, pose: Pose) -> np.ndarray:
        return self._green_fractions(hsv, pose) >= self.config.obstacle_min_fraction

    def _green_fractions(self, hsv: np.ndarray, pose: Pose | None) -> np.ndarray:
        """Obstacle-green share of each cell's pixels that the robot does not cover."""
        spec, g = self.spec, self.config.grid_pixels_per_cell
        green = self._obstacle.mask(hsv)
        visible = np.full((spec.rows, spec.cols), float(g * g))
        if pose is not None:
            # The robot hides part of the floor (or of an obstacle it stands on or overlaps):
            # judge each cell by what is left in view.
            occlusion = self._occlusion
            occlusion[:] = 0
            _disc(occlusion, pose.x * g - 0.5, pose.y * g - 0.5, self.config.body_radius_cells * g)
            green[occlusion != 0] = 0
            visible -= _per_cell(occlusion, spec.rows, spec.cols, g) / 255.0
        counts = _per_cell(green, spec.rows, spec.cols, g) / 255.0
        return counts / np.maximum(visible, 1.0)


# ------------------------------------------------------------------- helpers
def _pixels_to_cells(pixels_per_cell: int, x0: float, y0: float) -> np.ndarray:
    """Homography from a canonical image's pixel indices to cell coordinates (pixel centres)."""
    s = 1.0 / pixels_per_cell
    return np.array([[s, 0.0, x0 + 0.5 * s], [0.0, s, y0 + 0.5 * s], [0.0, 0.0, 1.0]])


def _largest_blob(mask: np.ndarray, min_pixels: float) -> tuple[float, float] | None:
    """Centroid (u, v) of the largest 8-connected blob of a mask, if it has ``min_pixels``."""
    n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    best = int(np.argmax(areas))
    if areas[best] < min_pixels:
        return None
    return float(centroids[best + 1, 0]), float(centroids[best + 1, 1])


def _per_cell(mask: np.ndarray, rows: int, cols: int, g: int) -> np.ndarray:
    return mask.reshape(rows, g, cols, g).sum(axis=(1, 3), dtype=np.int64).astype(np.float64)


_SHIFT = 4  # cv2.circle takes fixed-point centres: 4 fractional bits


def _disc(img: np.ndarray, u: float, v: float, radius: float) -> None:
    scale = 1 << _SHIFT
    cv2.circle(img, (int(round(u * scale)), int(round(v * scale))), max(1, int(round(radius * scale))),
               255, thickness=-1, lineType=cv2.LINE_8, shift=_SHIFT)


