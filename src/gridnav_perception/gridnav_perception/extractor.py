"""Overhead camera frame to the 240-bit grid state and the robot pose (section III.A/B).

Pure OpenCV + numpy; no ROS import. The arena is calibrated by its four
corners in the image (top-left, top-right, bottom-right, bottom-left), which
give a homography between image pixels and cell coordinates, so a tilted
camera works as well as the renderer's straight-down one.

One frame costs two small warps instead of any full-frame work:

1. the whole arena is warped to a canonical top-down image of a few pixels
   per cell (``grid_pixels_per_cell``); green obstacles are counted per cell
   there, and the red (front) and blue (rear) markers are found coarsely. If
   no robot is found there, the search is repeated on the arena and
   ``robot_search_margin_cells`` around it (a robot at the border overhangs
   it; its raised plate, seen at an angle, leans outwards), so only such
   frames pay for the larger image;
2. for each plausible pair of a red and a blue blob (up to
   ``marker_candidates`` of each colour, their distance about the markers'),
   a patch of about one cell around the pair is warped at a finer scale
   (``pose_pixels_per_cell``); the markers' centroids there give the pose to
   a small fraction of a cell and the heading to about a degree, and the dark
   body around them confirms that it is the robot. The pair kept is the one
   that passes these checks (with the darkest body if several do), not the
   largest blobs: a red or blue object in view does not hide the robot.

Its parameters are :class:`~gridnav_perception.settings.PerceptionConfig`.

How pixels become cells is :mod:`gridnav_perception.geometry`: uncalibrated,
the four corners' homography (both warps above are perspective warps);
with a camera_info (K and D: ``camera_info_file``), the canonical image is
sampled through the lens, the pose patch lies on the marker plate's plane
(``marker_height_m`` up) and the markers' centroids are undistorted and put
on that plane, so the pose is the point of the floor under the plate's centre.

Cell coordinates follow the simulator: x along columns, y along rows, both in
cell units from the arena's top-left corner; the heading is clockwise from
north (towards row 0) in radians, in (-pi, pi]. A pose measured in the margin,
outside the arena, gets the nearest border cell as its cell (the robot's
centre cannot leave the arena; its plate seen at an angle can). A frame where a
marker or the body is missing, or no red and blue pair is the markers' distance
apart around a dark body, yields ``None``: no state rather than a wrong one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from gridnav_core import camera_info as _camera_info
from gridnav_core.config import ConfigError
from gridnav_core.gridworld import GridSpec, cell_size_m

from .geometry import CameraGeometry, FloorHomography, geometry_for
from .settings import HUE_MAX, PerceptionConfig

_NEAR_CELLS = 0.25   # a marker in the fine patch is the blob within this distance of the coarse one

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
        """The (row, column) of the cell holding the robot's centre (a centre outside the arena:
        of the cell holding it on the grid extended; :attr:`Detection.cell` is the border cell)."""
        return int(math.floor(self.y)), int(math.floor(self.x))


@dataclass(frozen=True)
class Detection:
    """What one frame shows: the state (240 uint8 bits), the pose and the obstacle cells."""

    state: np.ndarray
    pose: Pose
    obstacles: tuple[tuple[int, int], ...]
    cell: tuple[int, int]       # the agent's cell of the state: the pose's, or the nearest border cell


class GridExtractor:
    """Reads frames of one calibrated camera: ``extract(bgr_frame) -> Detection | None``.

    ``camera_info``: the camera's K and D (a :class:`gridnav_core.camera_info.CameraInfo`), instead of
    the config's ``camera_info_file``; without either, the geometry is uncalibrated.
    """

    def __init__(self, config: PerceptionConfig | None = None, spec: GridSpec | None = None,
                 camera_info: _camera_info.CameraInfo | None = None):
        self.config = config or PerceptionConfig.from_yaml()
        self.config.validate()
        self.spec = spec or GridSpec.from_config()
        cfg, spec = self.config, self.spec
        self.geometry: FloorHomography | CameraGeometry = _geometry(cfg, spec, camera_info)
        self._corners = self.geometry if not self.geometry.calibrated else FloorHomography(spec, cfg.corners_array())
        self._obstacle = ColourRange(cfg.obstacle_hue, cfg.obstacle_min_saturation, cfg.obstacle_min_value)
        self._front = ColourRange(cfg.front_marker_hue, cfg.front_marker_min_saturation, cfg.front_marker_min_value)
        self._rear = ColourRange(cfg.rear_marker_hue, cfg.rear_marker_min_saturation, cfg.rear_marker_min_value)
        g = cfg.grid_pixels_per_cell
        self._grid_size = (spec.cols * g, spec.rows * g)  # (width, height), as OpenCV wants
        self._grid_warp = self.geometry.warp(g, 0.0, 0.0, self._grid_size, black_outside=False)
        self._views = {g: self._grid_warp}               # canonical views by pixels per cell (the debug image's)
        # The search image: the arena and a margin of m canonical pixels around it. What lies beyond the
        # frame is black, not copies of its edge: a marker cut by the frame's edge must not be smeared out.
        m = self._margin_px = int(round(cfg.robot_search_margin_cells * g))
        self._search_size = (spec.cols * g + 2 * m, spec.rows * g + 2 * m)
        self._search_warp = self.geometry.warp(g, -m / g, -m / g, self._search_size, black_outside=True)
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
        self._around_body = _outside_disc(self._patch_px, cfg.body_radius_cells * p)
        self._min_marker_px_grid = cfg.marker_min_area_cells * g * g
        self._min_marker_px_patch = cfg.marker_min_area_cells * p * p
        self._base_state = spec.encode(None, (), np.uint8)   # the goal line's bits alone
        self._occlusion = np.zeros((self._grid_size[1], self._grid_size[0]), np.uint8)

    # ------------------------------------------------------------------ public
    @property
    def calibrated(self) -> bool:
        """True with a camera_info: the lens and the marker's height are corrected."""
        return self.geometry.calibrated

    @property
    def cell_to_image(self) -> np.ndarray:
        """The four floor corners' homography, cells to pixels (the uncalibrated mapping)."""
        return self._corners.cell_to_image

    @property
    def image_to_cell(self) -> np.ndarray:
        return self._corners.image_to_cell

    def extract(self, frame: np.ndarray) -> Detection | None:
        """The state and pose a BGR uint8 frame shows, or ``None`` when the robot is not found."""
        frame, to_hsv = self._readable(frame)
        spec = self.spec
        hsv = cv2.cvtColor(self._warp_grid(frame), to_hsv)
        arena_value = cv2.mean(hsv)[2]
        pose = self._find_robot(frame, to_hsv, hsv, 0, arena_value)
        if pose is None and self._margin_px:
            # Not in the arena: search the margin too (the arena once more, and around it). Only
            # frames without a robot inside pay for the larger image.
            search = cv2.cvtColor(self._warp_search(frame), to_hsv)
            pose = self._find_robot(frame, to_hsv, search, self._margin_px, arena_value)
        if pose is None:
            return None
        row, col = pose.cell
        if not (0 <= row < spec.rows and 0 <= col < spec.cols):
            margin = self._margin_px / self.config.grid_pixels_per_cell
            if not (-margin <= pose.x < spec.cols + margin and -margin <= pose.y < spec.rows + margin):
                return None
            row, col = min(max(row, 0), spec.rows - 1), min(max(col, 0), spec.cols - 1)
        obstacles = self._obstacle_cells(hsv, pose)
        state = self._base_state.copy()
        bits = state.reshape(spec.n_cells, spec.bits_per_cell)
        bits[:, spec.obstacle_bit] = obstacles.ravel()
        bits[row * spec.cols + col, spec.agent_bit] = 1
        cells = tuple((int(r), int(c)) for r, c in zip(*np.nonzero(obstacles)))
        return Detection(state, pose, cells, (row, col))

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
        if g not in self._views:
            if len(self._views) > 3:   # a few sizes at most (the calibrated maps cost memory)
                self._views = {self.config.grid_pixels_per_cell: self._grid_warp}
            self._views[g] = self.geometry.warp(g, 0.0, 0.0, (self.spec.cols * g, self.spec.rows * g),
                                                black_outside=False)
        grid = self._views[g](frame)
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
        """The canonical top-down image of the arena (the floor)."""
        return self._grid_warp(frame)

    def _warp_search(self, frame: np.ndarray) -> np.ndarray:
        """The canonical top-down image of the arena and the search margin around it."""
        return self._search_warp(frame)

    def _find_robot(self, frame: np.ndarray, to_hsv: int, search: np.ndarray, m: int,
                    arena_value: float) -> Pose | None:
        """The marker pair that is the robot: coarse candidates in a canonical HSV image whose arena
        starts ``m`` pixels in, each pair checked in a fine patch."""
        cfg = self.config
        g, k = cfg.grid_pixels_per_cell, cfg.marker_candidates
        fronts = _blobs(self._front.mask(search), self._min_marker_px_grid, k)
        rears = _blobs(self._rear.mask(search), self._min_marker_px_grid, k)
        if not fronts or not rears:
            return None
        # canonical pixel (u, v) has its centre at cell coordinates ((u - m + 0.5) / g, (v - m + 0.5) / g) of the
        # floor; the plate is seen there, and is measured on its own plane (calibrated: where the rays meet it)
        fronts = self.geometry.to_marker_plane([((u - m + 0.5) / g, (v - m + 0.5) / g) for u, v in fronts])
        rears = self.geometry.to_marker_plane([((u - m + 0.5) / g, (v - m + 0.5) / g) for u, v in rears])
        if k == 1:   # the largest of each colour, whatever their distance: the fine check decides
            return self._measure_pose(frame, to_hsv, fronts[0], rears[0], arena_value, near=False)[0]
        lo, hi = cfg.marker_separation_cells
        slack = 2.0 / g          # coarse centroids are good to a pixel or so of the canonical image
        best, best_score = None, -1.0
        for f in fronts:
            for r in rears:
                if not lo - slack <= math.hypot(f[0] - r[0], f[1] - r[1]) <= hi + slack:
                    continue
                pose, score = self._measure_pose(frame, to_hsv, f, r, arena_value, near=True)
                if pose is not None and score > best_score:
                    best, best_score = pose, score
        return best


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

    def _measure_pose(self, frame: np.ndarray, to_hsv: int, front_xy, rear_xy,
                      arena_value: float, near: bool) -> tuple[Pose | None, float]:
        """Refine a coarse marker pair in a fine patch around it: the pose and the share of the body
        disc that is dark, or ``(None, 0)`` unless it is the robot.

        ``near``: in the patch, take each colour's largest blob within
        ``_NEAR_CELLS`` of where the coarse search saw it (so a look-alike in the
        patch is not taken instead); otherwise its largest blob.
        """
        cfg = self.config
        p = cfg.pose_pixels_per_cell
        cx, cy = (front_xy[0] + rear_xy[0]) / 2.0, (front_xy[1] + rear_xy[1]) / 2.0
        x0, y0 = cx - self._patch_half, cy - self._patch_half
        patch_map = self.geometry.patch_map(x0, y0, p, self._patch_px)   # on the marker plate's plane
        # Outside the frame is black, not a copy of the edge: a marker cut by the frame edge
        # must not be smeared outwards.
        patch = cv2.warpPerspective(frame, patch_map, (self._patch_px, self._patch_px),
                                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        hsv = cv2.cvtColor(patch, to_hsv)
        if near:
            reach = _NEAR_CELLS * p
            front = _largest_blob_near(self._front.mask(hsv), self._min_marker_px_patch,
                                       ((front_xy[0] - x0) * p - 0.5, (front_xy[1] - y0) * p - 0.5), reach)
            rear = _largest_blob_near(self._rear.mask(hsv), self._min_marker_px_patch,
                                      ((rear_xy[0] - x0) * p - 0.5, (rear_xy[1] - y0) * p - 0.5), reach)
        else:
            front = _largest_blob(self._front.mask(hsv), self._min_marker_px_patch)
            rear = _largest_blob(self._rear.mask(hsv), self._min_marker_px_patch)
        if front is None or rear is None:
            return None, 0.0
        (fx, fy), (rx, ry) = self.geometry.patch_points(patch_map, x0, y0, p, np.array([front, rear]))
        dx, dy = fx - rx, fy - ry
        lo, hi = cfg.marker_separation_cells
        if not lo <= math.hypot(dx, dy) <= hi:
            return None, 0.0
        dark = hsv[:, :, 2] <= cfg.body_max_value_ratio * floor_level(hsv[:, :, 2], self._around_body, arena_value)
        body = np.count_nonzero(dark & self._body_disc) / self._body_disc_px
        if body < cfg.body_min_fraction:
            return None, 0.0
        # image rows grow southwards, so north is -y; clockwise from north: atan2(east, north)
        heading = math.atan2(dx, -dy)
        if heading <= -math.pi:
            heading = math.pi
        return Pose((fx + rx) / 2, (fy + ry) / 2, heading), body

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
            for x, y in self.geometry.body_on_floor(pose.x, pose.y):   # its foot, and its top seen at an angle
                _disc(occlusion, x * g - 0.5, y * g - 0.5, self.config.body_radius_cells * g)
            green[occlusion != 0] = 0
            visible -= _per_cell(occlusion, spec.rows, spec.cols, g) / 255.0
        counts = _per_cell(green, spec.rows, spec.cols, g) / 255.0
        return counts / np.maximum(visible, 1.0)


# ------------------------------------------------------------------- helpers
FLOOR_LEVEL_PERCENTILE = 90   # the floor's brightness around the robot: lines, blocks and shadows lie below it


def floor_level(values: np.ndarray, around: np.ndarray, fallback: float) -> float:
    """The brightness (HSV value) of the floor around the robot: a high percentile of a pose patch's
    values outside the body (``around``), what ``body_max_value_ratio`` is a fraction of.

    Local, not the arena's mean: a glare spot or a light gradient lights the body and the floor
    beside it alike. Pixels beyond the frame (exactly 0) do not count; with none left, ``fallback``.
    """
    floor = values[around]
    floor = floor[floor > 0]
    if not floor.size:
        return fallback
    k = (floor.size - 1) * FLOOR_LEVEL_PERCENTILE // 100
    return float(np.partition(floor, k)[k])


def _outside_disc(size: int, radius_px: float) -> np.ndarray:
    """Pixels of a size x size patch farther than ``radius_px`` from its centre (the floor around the body)."""
    centre = (size - 1) / 2.0
    v, u = np.mgrid[:size, :size]
    return np.hypot(u - centre, v - centre) > radius_px


def _geometry(cfg: PerceptionConfig, spec: GridSpec,
              info: _camera_info.CameraInfo | None) -> FloorHomography | CameraGeometry:
    """The geometry of a config: calibrated by ``info``, or by its camera_info_file, or not at all."""
    if info is None and cfg.camera_info_file:
        info = _camera_info.read(cfg.camera_info_file)
    if info is not None and info.calibrated and (info.width, info.height) != (cfg.image_width, cfg.image_height):
        raise ConfigError(f"the camera info ({info.name}) is for {info.width}x{info.height} frames, but image_width x "
                          f"image_height is {cfg.image_width}x{cfg.image_height}: calibrate the lens at the size the "
                          f"camera streams")
    return geometry_for(spec, cfg.corners_array(), info, cell_size_m(), cfg.marker_height_m)


def _components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """``cv2.connectedComponentsWithStats`` (8-connected) of a mask: (labels incl. background, stats, centroids).

    Labelled on the bounding box of the mask's pixels only, the same components
    at a fraction of the cost (a marker covers a few dozen of the canonical
    image's 20 000 pixels; labelling all of them took most of a frame's time).
    """
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0 or h == 0:
        return 1, np.zeros((1, 5), np.int32), np.zeros((1, 2))
    n, _, stats, centroids = cv2.connectedComponentsWithStats(mask[y:y + h, x:x + w], connectivity=8)
    centroids[:, 0] += x
    centroids[:, 1] += y
    return n, stats, centroids


def _blobs(mask: np.ndarray, min_pixels: float, most: int) -> list[tuple[float, float]]:
    """Centroids (u, v) of the ``most`` largest 8-connected blobs of a mask with ``min_pixels`` or more."""
    n, stats, centroids = _components(mask)
    if n < 2:
        return []
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = np.argsort(-areas, kind="stable")[:most]
    return [(float(centroids[i + 1, 0]), float(centroids[i + 1, 1])) for i in order if areas[i] >= min_pixels]


def _largest_blob_near(mask: np.ndarray, min_pixels: float, at: tuple[float, float],
                       reach: float) -> tuple[float, float] | None:
    """Centroid of the largest blob (``min_pixels`` or more) whose centroid lies within ``reach`` of ``at``."""
    n, stats, centroids = _components(mask)
    best, best_area = None, min_pixels - 1
    for i in range(1, n):
        area = stats[i, cv2.CC_STAT_AREA]
        u, v = centroids[i]
        if area > best_area and math.hypot(u - at[0], v - at[1]) <= reach:
            best, best_area = (float(u), float(v)), area
    return best


def _largest_blob(mask: np.ndarray, min_pixels: float) -> tuple[float, float] | None:
    """Centroid (u, v) of the largest 8-connected blob of a mask, if it has ``min_pixels``."""
    n, stats, centroids = _components(mask)
    if n < 2:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    best = int(np.argmax(areas))
    if areas[best] < min_pixels:
        return None
    return float(centroids[best + 1, 0]), float(centroids[best + 1, 1])


def _per_cell(mask: np.ndarray, rows: int, cols: int, g: int) -> np.ndarray:
    """Sum of a (rows * g, cols * g) mask over each cell's g x g pixels (exact: an integral image, a third of
    numpy's reshape-and-sum time)."""
    s = cv2.integral(mask)
    return (s[g::g, g::g] - s[:-g:g, g::g] - s[g::g, :-g:g] + s[:-g:g, :-g:g]).astype(np.float64)


_SHIFT = 4  # cv2.circle takes fixed-point centres: 4 fractional bits


def _disc(img: np.ndarray, u: float, v: float, radius: float) -> None:
    scale = 1 << _SHIFT
    cv2.circle(img, (int(round(u * scale)), int(round(v * scale))), max(1, int(round(radius * scale))),
               255, thickness=-1, lineType=cv2.LINE_8, shift=_SHIFT)


