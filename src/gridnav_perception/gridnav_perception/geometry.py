"""Image pixels to cells: on the floor, or on the plane of the robot's marker plate. Pure OpenCV + numpy.

Two geometries, one interface, so :class:`~gridnav_perception.extractor.GridExtractor`
reads every frame the same way:

- :class:`FloorHomography` (uncalibrated, no camera_info): the homography of the
  four clicked floor corners. Right for the floor seen through a lens without
  distortion; the marker plate, which stands above the floor, is read as if it
  lay on it (parallax), and a lens that bends lines bends the grid too.
- :class:`CameraGeometry` (a camera_info file: K and D): the camera's pose from
  the four clicked corners (``cv2.solvePnP`` with K and D), so every point is
  known in 3-D. The canonical top-down images are sampled through the lens
  (``cv2.remap`` of maps computed once), the marker pair is measured on the
  marker plate's own plane ``marker_height_m`` above the floor, and the points
  measured there (the markers' centroids, in the raw picture) are undistorted
  (``cv2.undistortPoints``) and intersected with that plane: the robot's
  centre on the floor is the point under its plate's centre. No frame is ever
  undistorted as a whole.

World frame, in cells: x along the columns (east), y along the rows (south),
from the arena's top-left corner; OpenCV's pose functions want a right-handed
frame, so z points down into the floor and a plane ``h`` above the floor is
``z = -h``. Pixel coordinates put integer values on pixel centres (OpenCV's).
"""

from __future__ import annotations

import math
from typing import Callable

import cv2
import numpy as np

from gridnav_core.camera_info import CameraInfo
from gridnav_core.config import ConfigError
from gridnav_core.gridworld import GridSpec

_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-10)
_OUTSIDE = -1.0e5          # a map entry that reads nothing (beyond the frame, or where the lens folds back)
MAX_CORNER_RESIDUAL_PX = 3.0   # clicked corners further than this from the fitted pose: the setup is doubtful

#: Samples a canonical image of the frame: ``warp(frame) -> image``.
Warp = Callable[[np.ndarray], np.ndarray]


def pixels_to_cells(pixels_per_cell: float, x0: float, y0: float) -> np.ndarray:
    """Homography from a canonical image's pixel indices to cell coordinates (pixel centres)."""
    s = 1.0 / pixels_per_cell
    return np.array([[s, 0.0, x0 + 0.5 * s], [0.0, s, y0 + 0.5 * s], [0.0, 0.0, 1.0]])


def cell_corners(spec: GridSpec) -> np.ndarray:
    """The arena's four corners in cells: top-left, top-right, bottom-right, bottom-left."""
    return np.array([[0, 0], [spec.cols, 0], [spec.cols, spec.rows], [0, spec.rows]], np.float64)


class FloorHomography:
    """Uncalibrated: pixels to cells by the homography of the four floor corners (what perception always did)."""

    calibrated = False

    def __init__(self, spec: GridSpec, corners: np.ndarray):
        self.spec = spec
        self.cell_to_image = cv2.getPerspectiveTransform(cell_corners(spec).astype(np.float32),
                                                         np.asarray(corners, np.float32))
        self.image_to_cell = np.linalg.inv(self.cell_to_image)

    @property
    def summary(self) -> str:
        return ("uncalibrated (no camera_info_file): pixels map to cells by the four floor corners; "
                "lens distortion and the marker's height are not corrected")

    def warp(self, pixels_per_cell: int, x0: float, y0: float, size: tuple[int, int], black_outside: bool) -> Warp:
        """The canonical floor image of ``size`` (w, h) whose pixel (0, 0) is centred at cell (x0, y0) + half a pixel."""
        matrix = self.cell_to_image @ pixels_to_cells(pixels_per_cell, x0, y0)
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        if black_outside:
            return lambda frame: cv2.warpPerspective(frame, matrix, size, flags=flags,
                                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return lambda frame: cv2.warpPerspective(frame, matrix, size, flags=flags, borderMode=cv2.BORDER_REPLICATE)

    def to_marker_plane(self, points: list[tuple[float, float]]) -> list[tuple[float, float]]:
        """Points read on the canonical floor image, as points of the marker's plane (here: the same)."""
        return points

    def patch_map(self, x0: float, y0: float, pixels_per_cell: float, size: int) -> np.ndarray:
        """3x3 map from a marker-plane patch's pixel indices to the frame's pixels (for WARP_INVERSE_MAP)."""
        return self.cell_to_image @ pixels_to_cells(pixels_per_cell, x0, y0)

    def patch_points(self, patch_map: np.ndarray, x0: float, y0: float, pixels_per_cell: float,
                     uv: np.ndarray) -> np.ndarray:
        """(N, 2) patch pixel coordinates to cells of the marker's plane (here: the floor's)."""
        return (np.asarray(uv, np.float64).reshape(-1, 2) + 0.5) / pixels_per_cell + [x0, y0]

    def body_on_floor(self, x: float, y: float) -> list[tuple[float, float]]:
        """Where the robot's body (foot and top) appears on the canonical floor image, for a centre at (x, y)."""
        return [(x, y)]

    def floor_to_image(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) floor points (cells) to frame pixels."""
        pts = np.asarray(points, np.float64).reshape(-1, 1, 2)
        return cv2.perspectiveTransform(pts, self.cell_to_image).reshape(-1, 2)

    def image_to_floor(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) frame pixels to floor points (cells)."""
        pts = np.asarray(pixels, np.float64).reshape(-1, 1, 2)
        return cv2.perspectiveTransform(pts, self.image_to_cell).reshape(-1, 2)


class CameraGeometry:
    """Calibrated: K and D from a camera_info, the camera's pose from the four clicked corners.

    ``marker_height_m`` is the marker plate's height above the floor and
    ``cell_size_m`` the metric scale (config/gridnav.yaml); inside, everything
    is in cells.
    """

    calibrated = True

    def __init__(self, spec: GridSpec, corners: np.ndarray, info: CameraInfo, cell_size_m: float,
                 marker_height_m: float):
        if not info.calibrated:
            raise ConfigError("the camera info is uncalibrated (its camera_matrix is all zeros)")
        if not cell_size_m > 0:
            raise ConfigError(f"the cell size must be positive, got {cell_size_m!r} m")
        self.spec, self.info = spec, info
        self.cell_m = float(cell_size_m)
        self.marker_height_m = float(marker_height_m)
        self.k = np.array(info.k, np.float64).reshape(3, 3)
        self.d = np.array(info.d, np.float64)
        self.corners = np.asarray(corners, np.float64).reshape(4, 2)
        self.rvec, self.tvec = solve_pose(spec, self.corners, self.k, self.d)
        self.rotation = cv2.Rodrigues(self.rvec)[0]
        t = self.tvec.ravel()
        self.centre = -self.rotation.T @ t                 # the camera's centre, cells (z down)
        self.height_cells = float(-self.centre[2])         # above the floor
        self.h = self.marker_height_m / self.cell_m        # the marker plane, cells above the floor
        if self.height_cells <= 0:
            raise ConfigError("the arena corners and the camera info put the camera below the floor; check the "
                              "corners' order (top-left, top-right, bottom-right, bottom-left)")
        if self.h >= 0.9 * self.height_cells:
            raise ConfigError(f"marker_height_m {self.marker_height_m:g} puts the marker plate at the camera "
                              f"({self.height_cells * self.cell_m:.2f} m up)")
        self._floor_h, self._marker_h = self._plane(0.0), self._plane(self.h)
        self._floor_inv, self._marker_inv = np.linalg.inv(self._floor_h), np.linalg.inv(self._marker_h)
        self._floor_to_marker = self._marker_inv @ self._floor_h
        self._marker_to_floor = np.linalg.inv(self._floor_to_marker)
        self._radius_limit = radius_limit(self.d)
        d8 = np.zeros(8)
        d8[:min(len(self.d), 8)] = self.d[:8]
        self._d8 = tuple(float(v) for v in d8)
        # the per-frame few points are done in plain Python: numpy's per-call cost is most of the work there
        self._marker_list = self._marker_h.tolist()
        self._marker_inv_list = self._marker_inv.tolist()
        self._fx, self._fy, self._cx, self._cy = (float(self.k[0, 0]), float(self.k[1, 1]), float(self.k[0, 2]),
                                                  float(self.k[1, 2]))
        self._patch_corners: dict[tuple[float, int], np.ndarray] = {}
        self.corner_residual_px = float(np.max(np.linalg.norm(
            self.project(np.column_stack([cell_corners(spec), np.zeros(4)])) - self.corners, axis=1)))

    # ----------------------------------------------------------------- about it
    @property
    def tilt_deg(self) -> float:
        """Angle between the optical axis and the vertical."""
        return math.degrees(math.acos(min(1.0, max(-1.0, float(self.rotation[2, 2])))))

    @property
    def summary(self) -> str:
        x, y = self.centre[0], self.centre[1]
        return (f"calibrated ({self.info.name}: fx {self.k[0, 0]:.1f}, fy {self.k[1, 1]:.1f}, "
                f"{self.info.distortion_model} k1 {self.d[0]:+.3f}): camera {self.height_cells * self.cell_m:.2f} m "
                f"above the floor over cell coordinates ({x:.2f}, {y:.2f}), tilted {self.tilt_deg:.1f} deg; "
                f"marker plate {self.marker_height_m:.3f} m up; corners fit the pose within "
                f"{self.corner_residual_px:.2f} px")

    # ------------------------------------------------------------- projection
    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points (x, y cells, height above the floor in cells) to frame pixels, the lens included."""
        pts = np.asarray(points, np.float64).reshape(-1, 3) * [1.0, 1.0, -1.0]
        uv, _ = cv2.projectPoints(pts, self.rvec, self.tvec, self.k, self.d)
        return uv.reshape(-1, 2)

    def _plane(self, height: float) -> np.ndarray:
        """3x3 map from (x, y, 1) on the plane ``height`` cells above the floor to normalized image coordinates
        (homogeneous): R (x, y, -height) + t."""
        r = self.rotation
        return np.column_stack([r[:, 0], r[:, 1], self.tvec.ravel() - height * r[:, 2]])

    def _sample_map(self, cells: np.ndarray, height: float) -> tuple[np.ndarray, np.ndarray]:
        """Frame pixel of each (x, y) cell point of the plane ``height`` cells up; _OUTSIDE where the lens shows nothing."""
        flat = cells.reshape(-1, 2)
        homogeneous = np.column_stack([flat, np.ones(len(flat))]) @ self._plane(height).T
        w = homogeneous[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            r2 = (homogeneous[:, 0] ** 2 + homogeneous[:, 1] ** 2) / (w * w)
        good = (w > 1e-9) & (r2 < self._radius_limit ** 2)
        uv = np.full((len(flat), 2), _OUTSIDE)
        if good.any():
            uv[good] = self.project(np.column_stack([flat[good], np.full(int(good.sum()), height)]))
        shape = cells.shape[:-1]
        return uv[:, 0].reshape(shape).astype(np.float32), uv[:, 1].reshape(shape).astype(np.float32)

    def warp(self, pixels_per_cell: int, x0: float, y0: float, size: tuple[int, int], black_outside: bool) -> Warp:
        """The canonical floor image of ``size`` (w, h), sampled through the lens by a map made once."""
        w, h = size
        u, v = np.meshgrid(np.arange(w), np.arange(h))
        cells = np.stack([x0 + (u + 0.5) / pixels_per_cell, y0 + (v + 0.5) / pixels_per_cell], axis=-1)
        map_x, map_y = self._sample_map(cells, 0.0)
        if not black_outside:     # the arena is in the frame; nothing should fall outside, but replicate if so
            map_x[map_x == _OUTSIDE] = 0.0
            map_y[map_y == _OUTSIDE] = 0.0
        fixed, fraction = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)   # fixed point: the cheaper remap
        border = cv2.BORDER_CONSTANT if black_outside else cv2.BORDER_REPLICATE
        return lambda frame: cv2.remap(frame, fixed, fraction, cv2.INTER_LINEAR, borderMode=border, borderValue=0)

    def to_marker_plane(self, points: list[tuple[float, float]]) -> list[tuple[float, float]]:
        """Points read on the canonical floor image (where the plate appears) as points of the marker's plane."""
        if not points:
            return points
        m = self._floor_to_marker
        out = []
        for x, y in points:
            w = m[2, 0] * x + m[2, 1] * y + m[2, 2]
            out.append(((m[0, 0] * x + m[0, 1] * y + m[0, 2]) / w, (m[1, 0] * x + m[1, 1] * y + m[1, 2]) / w))
        return out

    def patch_map(self, x0: float, y0: float, pixels_per_cell: float, size: int) -> np.ndarray:
        """3x3 map from a marker-plane patch's pixel indices to the frame's pixels: exact at the patch's corners
        (through the lens), a homography between them (a cell's patch is too small for the lens to bend it)."""
        n = size - 1
        key = (pixels_per_cell, size)
        if key not in self._patch_corners:
            self._patch_corners[key] = np.array([[0, 0], [n, 0], [n, n], [0, n]], np.float32)
        s = 1.0 / pixels_per_cell
        image = np.array([self._plate_pixel(x0 + (i + 0.5) * s, y0 + (j + 0.5) * s)
                          for i, j in ((0, 0), (n, 0), (n, n), (0, n))], np.float32)
        return cv2.getPerspectiveTransform(self._patch_corners[key], image)

    def _plate_pixel(self, x: float, y: float) -> tuple[float, float]:
        """A point of the marker's plane (cells) to its pixel, the lens included (as :meth:`_lens_pixels`)."""
        m = self._marker_list
        w = m[2][0] * x + m[2][1] * y + m[2][2]
        xn, yn = (m[0][0] * x + m[0][1] * y + m[0][2]) / w, (m[1][0] * x + m[1][1] * y + m[1][2]) / w
        k1, k2, p1, p2, k3, k4, k5, k6 = self._d8
        r2 = xn * xn + yn * yn
        radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
        yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
        return self._fx * xd + self._cx, self._fy * yd + self._cy

    def patch_points(self, patch_map: np.ndarray, x0: float, y0: float, pixels_per_cell: float,
                     uv: np.ndarray) -> np.ndarray:
        """(N, 2) patch pixel coordinates to cells of the marker's plane: to the frame's pixels by the patch's map,
        then undistorted (``cv2.undistortPoints``) and intersected with the plane."""
        h = patch_map.tolist()
        pixels = []
        for u, v in np.asarray(uv, np.float64).reshape(-1, 2).tolist():
            w = h[2][0] * u + h[2][1] * v + h[2][2]
            pixels.append(((h[0][0] * u + h[0][1] * v + h[0][2]) / w, (h[1][0] * u + h[1][1] * v + h[1][2]) / w))
        normalized = cv2.undistortPoints(np.array(pixels, np.float64).reshape(-1, 1, 2), self.k, self.d,
                                         criteria=_UNDISTORT_CRITERIA).reshape(-1, 2).tolist()
        m = self._marker_inv_list
        out = []
        for xn, yn in normalized:
            w = m[2][0] * xn + m[2][1] * yn + m[2][2]
            out.append(((m[0][0] * xn + m[0][1] * yn + m[0][2]) / w, (m[1][0] * xn + m[1][1] * yn + m[1][2]) / w))
        return np.array(out)

    def _lens_pixels(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Normalized ideal coordinates to pixels through the lens (OpenCV's model, as ``cv2.projectPoints``; in
        numpy, as a call into OpenCV costs more than these few points)."""
        k1, k2, p1, p2, k3, k4, k5, k6 = self._d8
        r2 = x * x + y * y
        radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        k = self.k
        return np.column_stack([k[0, 0] * xd + k[0, 2], k[1, 1] * yd + k[1, 2]])

    def image_to_plane(self, pixels: np.ndarray, height: float) -> np.ndarray:
        """(N, 2) frame pixels to (x, y) cells on the plane ``height`` cells above the floor."""
        pts = np.asarray(pixels, np.float64).reshape(-1, 1, 2)
        normalized = cv2.undistortPoints(pts, self.k, self.d, criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
        inverse = self._marker_inv if height == self.h else self._floor_inv if height == 0 else \
            np.linalg.inv(self._plane(height))
        plane = np.column_stack([normalized, np.ones(len(normalized))]) @ inverse.T
        return plane[:, :2] / plane[:, 2:3]

    def plane_to_image(self, points: np.ndarray, height: float) -> np.ndarray:
        """(N, 2) cells on the plane ``height`` cells above the floor to frame pixels (the lens included)."""
        pts = np.asarray(points, np.float64).reshape(-1, 2)
        ray = np.column_stack([pts, np.ones(len(pts))]) @ self._plane(height).T
        return self._lens_pixels(ray[:, 0] / ray[:, 2], ray[:, 1] / ray[:, 2])

    def body_on_floor(self, x: float, y: float) -> list[tuple[float, float]]:
        """Where the robot's body appears on the canonical floor image: its foot at (x, y), its top (the plate,
        seen at an angle) where the camera's ray through the plate meets the floor."""
        m = self._marker_to_floor
        w = m[2, 0] * x + m[2, 1] * y + m[2, 2]
        return [(x, y), ((m[0, 0] * x + m[0, 1] * y + m[0, 2]) / w, (m[1, 0] * x + m[1, 1] * y + m[1, 2]) / w)]

    def floor_to_image(self, points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, np.float64).reshape(-1, 2)
        return self.project(np.column_stack([pts, np.zeros(len(pts))]))

    def image_to_floor(self, pixels: np.ndarray) -> np.ndarray:
        return self.image_to_plane(pixels, 0.0)


def solve_pose(spec: GridSpec, corners: np.ndarray, k: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The camera's pose (rvec, tvec: world cells to camera, OpenCV's convention) from the four floor corners."""
    obj = np.column_stack([cell_corners(spec), np.zeros(4)])
    img = np.asarray(corners, np.float64).reshape(4, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, d, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise ConfigError("cv2.solvePnP found no camera pose for the arena corners and the camera info")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, d, rvec, tvec)
    return rvec.reshape(3, 1), tvec.reshape(3, 1)


def radius_limit(d: np.ndarray) -> float:
    """Ideal normalized radius up to which the lens model's radial part still grows (beyond, it folds back)."""
    k = np.zeros(8)
    k[:min(len(d), 8)] = d[:8]
    k1, k2, _, _, k3, k4, k5, k6 = k
    r = np.linspace(0.0, 4.0, 4001)
    s = r * r
    radial = r * (1 + s * (k1 + s * (k2 + s * k3))) / (1 + s * (k4 + s * (k5 + s * k6)))
    falling = np.nonzero(np.diff(radial) <= 0)[0]
    return float(r[falling[0]]) * 0.98 if len(falling) else math.inf


def geometry_for(spec: GridSpec, corners: np.ndarray, info: CameraInfo | None, cell_size_m: float,
                 marker_height_m: float) -> "FloorHomography | CameraGeometry":
    """The geometry a camera info (or none) gives: CameraGeometry when calibrated, else FloorHomography."""
    if info is None or not info.calibrated:
        return FloorHomography(spec, corners)
    return CameraGeometry(spec, corners, info, cell_size_m, marker_height_m)


# --------------------------------------------------------------- what a setup gives
def _quantiles(values: np.ndarray) -> tuple[float, float, float]:
    return float(np.median(values)), float(np.percentile(values, 95)), float(np.max(values))


def expected_error(spec: GridSpec, corners: np.ndarray, info: CameraInfo, cell_size_m: float,
                   marker_height_m: float, click_px: float = 1.0, height_error_m: float = 0.005,
                   trials: int = 200, points: int = 300, seed: int = 0) -> dict:
    """The error (cells) of the robot's centre a setup should give, taking the setup as the truth.

    Points of the marker plate are drawn across the arena and projected through
    the calibrated camera; they are read back (a) by the calibrated geometry
    built from corners each clicked ``click_px`` (sd) off and a plate height
    ``height_error_m`` (sd) off, ``trials`` times, and (b) uncalibrated, by
    the corners' homography (parallax and lens), and (c) by that homography for
    points on the floor (the lens alone). Returns medians, p95 and maxima.
    The lens is taken as calibrated exactly (a good calibration's RMS error is
    a fraction of a pixel) and the markers as measured exactly (perception
    measures them to about 0.005 cell on the benchmark's frames).
    """
    rng = np.random.default_rng(seed)
    truth = CameraGeometry(spec, corners, info, cell_size_m, marker_height_m)
    xy = np.column_stack([rng.uniform(0, spec.cols, points), rng.uniform(0, spec.rows, points)])
    on_plate = truth.plane_to_image(xy, truth.h)
    on_floor = truth.plane_to_image(xy, 0.0)
    errors = []
    for _ in range(trials):
        clicked = np.asarray(corners, np.float64).reshape(4, 2) + rng.normal(0.0, click_px, (4, 2))
        height = max(0.0, marker_height_m + rng.normal(0.0, height_error_m))
        try:
            believed = CameraGeometry(spec, clicked, info, cell_size_m, height)
        except ConfigError:
            continue
        errors.append(np.linalg.norm(believed.image_to_plane(on_plate, believed.h) - xy, axis=1))
    homography = FloorHomography(spec, corners)
    uncorrected = np.linalg.norm(homography.image_to_floor(on_plate) - xy, axis=1)
    lens_only = np.linalg.norm(homography.image_to_floor(on_floor) - xy, axis=1)
    calibrated = np.concatenate(errors) if errors else np.array([math.nan])
    return {"geometry": truth, "calibrated": _quantiles(calibrated), "uncorrected": _quantiles(uncorrected),
            "lens_only": _quantiles(lens_only), "points": points, "trials": len(errors)}
