"""On-board perception: a frame of the robot's own forward camera to a local observation. Pure numpy + OpenCV.

The camera is a pinhole (camera_info's ``K`` and ``plumb_bob`` ``D``) on a mount in the robot's
frame: ``height_m`` above the floor, ``ahead_m`` in front of the robot's centre, its optical
axis ``tilt_deg`` below the heading, no roll (config/onboard.yaml ``camera``: the numbers the
sim's forward camera is rendered with, and the real robot's mount). The floor is a plane, so
the map between it and the image is a homography (:class:`GroundPlane`): a floor point in the
robot's frame to its pixel, a pixel to the floor point it shows.

**The local observation** is a grid of sample points on the floor in the robot's frame
(``base_link``: x ahead, y left, metres, from the robot's centre; config/onboard.yaml
``perception``), each labelled by the pixel it projects to:

- ``FREE`` (0): the pixel shows the board (its grey, the grid lines, the goal row).
  A floor pixel is seen floor: nothing stands between the lens and that point.
- ``TAPE`` (50): free floor on which the end line's dark tape lies: a sample whose square
  holds the floor point of a tape pixel (grey, no brighter than ``tape_grey_max``) within the
  visible range. The tape is a line of known place (the goal row's lower edge), so where the
  robot sees it the mapper can fix its distance to the goal and its heading.
- ``OCCUPIED`` (100): the pixel shows a block whose *foot* (the lowest block pixel of the same
  run in the image column, which lies on the floor where the block stands) is within
  ``foot_tolerance_m`` of the sample: the sample lies on that block's footprint. Or the
  pixel shows what is off the board (the border tape, the room's floor): the robot must not
  go there either.
- ``UNSEEN`` (-1): not in the image, beyond the visible range (``camera.range_cells``), or on a
  block whose foot is farther than the tolerance: a block in front hides the point.

So a point is called free only where its own floor is in the picture: an unseen cell is never
called free (a test holds this against the visibility model of gridnav_sim on rendered frames).
Bad input raises :class:`OnboardInputError` with one sentence (its ``kind`` names what is wrong).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import cv2
import numpy as np

from gridnav_core import config as _config
from gridnav_core.gridworld import cell_size_m

ONBOARD_FILE = "onboard.yaml"
FREE, OCCUPIED, UNSEEN = 0, 100, -1
TAPE = 50   # free floor with the end line's tape on it: the mapper's fix of the pose near the goal
#: Pixel classes of :func:`classify`.
BOARD, BLOCK, OFF_BOARD, DARK_TAPE = 0, 1, 2, 3


class OnboardInputError(ValueError):
    """A camera_info, a frame or a mount on-board perception cannot use; ``kind`` names which."""

    def __init__(self, message: str, kind: str):
        super().__init__(message)
        self.kind = kind


# ------------------------------------------------------------------ the camera
@dataclass(frozen=True)
class Intrinsics:
    """What camera_info gives: the frame size, ``K`` and radial-tangential ``D``."""

    width: int
    height: int
    k: tuple[float, ...]        # 3x3 row-major
    d: tuple[float, ...] = ()   # plumb_bob: k1, k2, p1, p2, k3

    @classmethod
    def from_camera_info(cls, width: int, height: int, k: Sequence[float], d: Sequence[float] = (),
                         distortion_model: str = "plumb_bob") -> "Intrinsics":
        """From a sensor_msgs/CameraInfo's fields; a missing or inconsistent one is an OnboardInputError."""
        width, height = int(width), int(height)
        if width <= 0 or height <= 0:
            raise OnboardInputError(f"camera_info gives no frame size (width {width}, height {height})", "camera_info")
        k = tuple(float(v) for v in k)
        if len(k) != 9 or not all(math.isfinite(v) for v in k):
            raise OnboardInputError(f"camera_info K must be 9 finite numbers, got {len(k)}", "camera_info")
        fx, fy, cx, cy = k[0], k[4], k[2], k[5]
        if not (fx > 0 and fy > 0) or k[1] != 0 or k[3] != 0 or k[6:] != (0.0, 0.0, 1.0):
            raise OnboardInputError(f"camera_info K is not a camera matrix (fx {fx:g}, fy {fy:g}, last row "
                                    f"{list(k[6:])}): is the camera calibrated?", "camera_info")
        if not (0 <= cx <= width and 0 <= cy <= height):
            raise OnboardInputError(f"camera_info's principal point ({cx:g}, {cy:g}) lies outside its "
                                    f"{width}x{height} frame", "camera_info")
        d = tuple(float(v) for v in d)
        if d and distortion_model not in ("plumb_bob", "rational_polynomial"):
            raise OnboardInputError(f"camera_info distortion model {distortion_model!r} is not plumb_bob", "camera_info")
        if not all(math.isfinite(v) for v in d):
            raise OnboardInputError("camera_info D holds a number that is not finite", "camera_info")
        return cls(width, height, k, d)

    @property
    def matrix(self) -> np.ndarray:
        return np.array(self.k, dtype=np.float64).reshape(3, 3)

    @property
    def distortion(self) -> np.ndarray:
        return np.array(self.d or (0.0,) * 5, dtype=np.float64)


@dataclass(frozen=True)
class Mount:
    """Where the camera sits on the robot (config/onboard.yaml ``camera``)."""

    height_m: float
    ahead_m: float
    tilt_deg: float

    @classmethod
    def from_config(cls, cfg: Mapping | None = None, **overrides) -> "Mount":
        cfg = _config.load(ONBOARD_FILE) if cfg is None else cfg
        try:
            cam = cfg["camera"]
            values = {k: float(overrides.get(k, cam[k])) for k in ("height_m", "ahead_m", "tilt_deg")}
        except (KeyError, TypeError, ValueError) as exc:
            raise _config.ConfigError(f"{ONBOARD_FILE} camera: bad or missing {exc}") from None
        return cls(**values)

    def axes(self) -> np.ndarray:
        """Rows: the image's right, the image's down and the optical axis, in the robot's frame (x ahead,
        y left, z up)."""
        t = math.radians(self.tilt_deg)
        return np.array([[0.0, -1.0, 0.0], [-math.sin(t), 0.0, -math.cos(t)], [math.cos(t), 0.0, -math.sin(t)]])

    @property
    def lens(self) -> np.ndarray:
        return np.array([self.ahead_m, 0.0, self.height_m])


class GroundPlane:
    """The floor and the image of one camera on one mount: points (robot frame, metres) <-> pixels."""

    def __init__(self, intrinsics: Intrinsics, mount: Mount):
        self.intrinsics, self.mount = intrinsics, mount
        if not mount.height_m > 0:
            raise OnboardInputError(f"the mount puts the lens at {mount.height_m:g} m: it must be above the floor",
                                    "mount")
        self._axes = mount.axes()
        self._lens = mount.lens

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) floor points (x ahead, y left, metres) to (N, 2) pixels; NaN behind the lens."""
        pts = np.column_stack([np.asarray(points, float), np.zeros(len(points))])
        cam = (pts - self._lens) @ self._axes.T
        out = np.full((len(pts), 2), np.nan)
        front = cam[:, 2] > 1e-6
        if front.any():
            px, _ = cv2.projectPoints(cam[front].reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                      self.intrinsics.matrix, self.intrinsics.distortion)
            out[front] = px.reshape(-1, 2)
        return out

    def floor(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) pixels (u, v) to the (N, 2) floor points they show (robot frame, metres); NaN above the horizon."""
        pixels = np.asarray(pixels, float).reshape(-1, 1, 2)
        norm = cv2.undistortPoints(pixels, self.intrinsics.matrix, self.intrinsics.distortion).reshape(-1, 2)
        rays = np.column_stack([norm, np.ones(len(norm))]) @ self._axes   # camera frame -> robot frame
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(rays[:, 2] < -1e-9, -self._lens[2] / rays[:, 2], np.nan)
        return self._lens[:2] + t[:, None] * rays[:, :2]


# ------------------------------------------------------------------ settings
@dataclass(frozen=True)
class Settings:
    """config/onboard.yaml ``perception`` and the visible range (``camera.range_cells`` x config/gridnav.yaml's
    ``arena.cell_size_m``)."""

    resolution_m: float
    ahead_m: float
    side_m: float
    block_green_margin: int
    border_grey_min: int
    border_grey_max: int
    surround_warm_margin: int
    tape_grey_max: int
    foot_tolerance_m: float
    frame_timeout_s: float
    diagnostics_period_s: float
    log_throttle_s: float
    range_m: float

    @classmethod
    def from_config(cls, cfg: Mapping | None = None, **overrides) -> "Settings":
        cfg = _config.load(ONBOARD_FILE) if cfg is None else cfg
        try:
            raw = dict(cfg["perception"])
            range_m = float(cfg["camera"]["range_cells"]) * cell_size_m()
        except (KeyError, TypeError, ValueError) as exc:
            raise _config.ConfigError(f"{ONBOARD_FILE}: no perception section or camera.range_cells ({exc})") from None
        raw.update(overrides)
        names = [f for f in cls.__dataclass_fields__ if f != "range_m"]
        unknown, missing = sorted(set(raw) - set(names)), sorted(set(names) - set(raw))
        if unknown or missing:
            raise _config.ConfigError(f"{ONBOARD_FILE} perception: unknown keys {unknown}, missing keys {missing}")
        for name in ("resolution_m", "ahead_m", "side_m", "foot_tolerance_m", "frame_timeout_s", "log_throttle_s"):
            value = raw[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise _config.ConfigError(f"{ONBOARD_FILE} perception.{name} must be a positive number, got {value!r}")
        return cls(**raw, range_m=range_m)


# ------------------------------------------------------------------ the local grid
@dataclass(frozen=True)
class LocalGrid:
    """The sample points: ``rows`` across (y, from -side to +side) by ``cols`` ahead (x, from 0), at the centres
    of an OccupancyGrid whose origin is ``origin`` (x, y of its first cell's corner) in ``base_link``.

    Sample (i, j) (OccupancyGrid row i, column j) is at x = (j + 0.5) r + origin_x, y = (i + 0.5) r + origin_y;
    the origin is chosen so the samples fall on multiples of r from the robot's centre (a cell centre straight
    ahead, or to a side, is a sample)."""

    resolution: float
    rows: int
    cols: int

    @classmethod
    def from_settings(cls, s: Settings) -> "LocalGrid":
        r = s.resolution_m
        return cls(r, 2 * int(round(s.side_m / r)) + 1, int(round(s.ahead_m / r)) + 1)

    @property
    def origin(self) -> tuple[float, float]:
        return -0.5 * self.resolution, -(self.rows // 2 + 0.5) * self.resolution

    def points(self) -> np.ndarray:
        """(rows * cols, 2) x, y of every sample, row-major (OccupancyGrid order)."""
        ox, oy = self.origin
        j, i = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        return np.column_stack([(j.ravel() + 0.5) * self.resolution + ox, (i.ravel() + 0.5) * self.resolution + oy])

    def index(self, points: np.ndarray) -> np.ndarray:
        """(N,) the flat index of the sample nearest each (N, 2) point; -1 outside the grid."""
        ox, oy = self.origin
        p = np.asarray(points, float)
        j = np.floor((p[:, 0] - ox) / self.resolution).astype(np.int64)
        i = np.floor((p[:, 1] - oy) / self.resolution).astype(np.int64)
        inside = (j >= 0) & (j < self.cols) & (i >= 0) & (i < self.rows)
        return np.where(inside, i * self.cols + j, -1)


# ------------------------------------------------------------------ pixels and labels
def classify(rgb: np.ndarray, s: Settings, hue: np.ndarray | None = None) -> np.ndarray:
    """(H, W) pixel classes of an RGB frame: BOARD, BLOCK, OFF_BOARD or DARK_TAPE.

    ``hue``: the frame the colour tests (grey, warm, green) read, if not ``rgb`` itself: a
    smoother copy, since they compare channels whose noise adds up (:meth:`OnboardPerception.observe`)."""
    img = rgb.astype(np.int16)
    level = (img[..., 0] + img[..., 1] + img[..., 2]) // 3
    if hue is not None:
        img = hue.astype(np.int16)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    out = np.full(rgb.shape[:2], BOARD, dtype=np.uint8)
    grey = np.maximum(np.abs(r - g), np.abs(g - b)) < s.surround_warm_margin
    out[grey & (level >= s.border_grey_min) & (level <= s.border_grey_max)] = OFF_BOARD
    out[grey & (level <= s.tape_grey_max)] = DARK_TAPE
    out[(r - b) >= s.surround_warm_margin] = OFF_BOARD
    out[(g - np.maximum(r, b)) >= s.block_green_margin] = BLOCK
    return out


def feet(classes: np.ndarray) -> np.ndarray:
    """(H, W) for every BLOCK pixel the row of the lowest BLOCK pixel of its run down its column (the block's
    foot on the floor); -1 elsewhere."""
    h = classes.shape[0]
    block = classes == BLOCK
    out = np.full(classes.shape, -1, dtype=np.int32)
    below = np.full(classes.shape[1], -1, dtype=np.int32)
    for v in range(h - 1, -1, -1):
        row = block[v]
        below = np.where(row, np.where(below >= 0, below, v), -1)
        out[v] = below
    return out


class OnboardPerception:
    """One camera on one mount: frames to local observations (the node's core)."""

    def __init__(self, intrinsics: Intrinsics, mount: Mount, settings: Settings):
        self.ground = GroundPlane(intrinsics, mount)
        self.settings = settings
        self.grid = LocalGrid.from_settings(settings)
        pts = self.grid.points()
        px = self.ground.project(pts)
        w, h = intrinsics.width, intrinsics.height
        in_range = np.hypot(pts[:, 0], pts[:, 1]) <= settings.range_m + 1e-9
        in_image = np.isfinite(px).all(axis=1) & (px[:, 0] >= -0.5) & (px[:, 0] < w - 0.5) & \
            (px[:, 1] >= -0.5) & (px[:, 1] < h - 0.5)
        self.usable = in_range & in_image
        if not self.usable.any():
            raise OnboardInputError(
                f"the mount (height {mount.height_m:g} m, tilt {mount.tilt_deg:g} deg down) sees no floor within "
                f"{settings.range_m:g} m in this {w}x{h} camera: check config/onboard.yaml camera.tilt_deg and "
                "height_m", "mount")
        pix = np.zeros((len(pts), 2), dtype=np.int64)
        pix[self.usable] = np.rint(px[self.usable]).astype(np.int64)
        self.pixels = pix
        self.points = pts

    @property
    def size(self) -> tuple[int, int]:
        return self.ground.intrinsics.width, self.ground.intrinsics.height

    def check_frame(self, rgb: np.ndarray) -> None:
        w, h = self.size
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise OnboardInputError(f"a frame of shape {rgb.shape}: a colour frame (3 channels) is needed", "channels")
        if rgb.shape[:2] != (h, w):
            raise OnboardInputError(f"a {rgb.shape[1]}x{rgb.shape[0]} frame, but camera_info says {w}x{h}", "size")

    def observe(self, rgb: np.ndarray) -> np.ndarray:
        """(rows * cols,) int8 labels of the local grid's samples (FREE, TAPE, OCCUPIED, UNSEEN) for an RGB frame."""
        self.check_frame(rgb)
        # A real sensor's noise is per pixel and channel: on the board's grey it makes red stand
        # out over blue often enough to read as the room's warm floor. The colour tests read a
        # 5x5 mean (the difference of two channels' noise is cut fivefold); the brightness
        # tests a 3x3 median, which keeps the tape's line (2 pixels and more) where it is.
        rgb = np.ascontiguousarray(rgb)
        classes = classify(cv2.medianBlur(rgb, 3), self.settings, hue=cv2.blur(rgb, (5, 5)))
        foot_rows = feet(classes)
        labels = np.full(len(self.points), UNSEEN, dtype=np.int8)
        idx = np.flatnonzero(self.usable)
        u, v = self.pixels[idx, 0], self.pixels[idx, 1]
        cls = classes[v, u]
        labels[idx[(cls == BOARD) | (cls == DARK_TAPE)]] = FREE
        labels[self._tape_samples(classes)] = TAPE
        labels[idx[cls == OFF_BOARD]] = OCCUPIED
        on_block = idx[cls == BLOCK]
        if len(on_block):
            bu, bv = self.pixels[on_block, 0], self.pixels[on_block, 1]
            foot = self.ground.floor(np.column_stack([bu, foot_rows[bv, bu]]).astype(float))
            near = np.hypot(*(foot - self.points[on_block]).T) <= self.settings.foot_tolerance_m
            labels[on_block[near]] = OCCUPIED
        return labels

    def _tape_samples(self, classes: np.ndarray) -> np.ndarray:
        """The samples whose squares hold the floor point of a tape pixel within the visible range.

        Every tape pixel counts, not only the one a sample's centre falls on: the tape is
        narrower than a sample's square, so most centres miss it."""
        vs, us = np.nonzero(classes == DARK_TAPE)
        if not len(vs):
            return np.zeros(0, dtype=np.int64)
        floor = self.ground.floor(np.column_stack([us, vs]).astype(float))
        ok = np.isfinite(floor).all(axis=1)
        floor = floor[ok]
        floor = floor[np.hypot(floor[:, 0], floor[:, 1]) <= self.settings.range_m]
        hit = np.unique(self.grid.index(floor))
        hit = hit[hit >= 0]
        return hit[self.usable[hit]]
