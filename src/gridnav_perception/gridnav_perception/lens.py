"""A lens's intrinsics from checkerboard pictures (as ROS's camera_calibration does it). Pure OpenCV + numpy.

``find_board`` finds a checkerboard's inner corners in one picture
(``cv2.findChessboardCorners``, refined to a fraction of a pixel by
``cv2.cornerSubPix``); :class:`ViewPicker` keeps the views that differ from
those kept (a board held still gives the same view many times over);
``calibrate`` fits K and D to the kept views (``cv2.calibrateCamera``) and
says how well they fit (the RMS reprojection error, per view) and how much of
the frame the views covered (a lens's distortion is learnt where the board's
corners were: near the frame's edges too, or not at all there).

The command is :mod:`gridnav_perception.calibrate_lens`; the result is a
:class:`gridnav_core.camera_info.CameraInfo`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from gridnav_core.camera_info import CameraInfo

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)
COVERAGE_GRID = 4          # the frame is judged in 4 x 4 regions: how many of them saw a corner
MIN_VIEWS = 6              # fewer views than this fit K and D poorly; refused
#: ``--k-coefficients`` as ROS's calibrator has it: how many radial terms are fitted.
K_COEFFICIENTS = {2: cv2.CALIB_FIX_K3, 3: 0, 6: cv2.CALIB_RATIONAL_MODEL}


def parse_board(text: str) -> tuple[int, int]:
    """``9x6`` -> (9, 6): a checkerboard's inner corners along and across (squares less one)."""
    try:
        cols, rows = (int(v) for v in text.lower().replace(" ", "").split("x"))
    except ValueError:
        raise ValueError(f"a board is COLSxROWS inner corners, e.g. 9x6 (a board of 10 x 7 squares), "
                         f"got {text!r}") from None
    if cols < 3 or rows < 3 or cols == rows:
        raise ValueError(f"a board needs at least 3 x 3 inner corners and a different number along and across "
                         f"(so its orientation is known), got {cols}x{rows}")
    return cols, rows


def board_points(pattern: tuple[int, int], square_m: float) -> np.ndarray:
    """(N, 3) the inner corners on the board, metres, row by row (findChessboardCorners' order)."""
    cols, rows = pattern
    grid = np.zeros((rows * cols, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    return grid


def find_board(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """The board's inner corners (N, 1, 2) float32, sub-pixel, or None when the whole board is not seen."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    found, corners = cv2.findChessboardCorners(gray, pattern, flags=flags)
    if not found:
        return None
    # the search window: about half the smallest distance between neighbouring corners (ROS's rule)
    grid = corners.reshape(pattern[1], pattern[0], 2)
    nearest = min(np.linalg.norm(np.diff(grid, axis=0), axis=2).min(), np.linalg.norm(np.diff(grid, axis=1), axis=2).min())
    radius = int(max(2, min(11, math.ceil(0.5 * nearest))))
    return cv2.cornerSubPix(gray, corners, (radius, radius), (-1, -1), _SUBPIX_CRITERIA)


class ViewPicker:
    """Keeps a view only when it differs from every view kept: its corners moved on average by at least
    ``min_move`` of the frame's diagonal (or it is seen at another size: the board nearer or tilted)."""

    def __init__(self, width: int, height: int, min_move: float = 0.04):
        self.diagonal = math.hypot(width, height)
        self.min_move = min_move
        self.kept: list[np.ndarray] = []

    def offer(self, corners: np.ndarray) -> bool:
        pts = corners.reshape(-1, 2)
        for other in self.kept:
            if np.mean(np.linalg.norm(pts - other, axis=1)) < self.min_move * self.diagonal:
                return False
        self.kept.append(pts.copy())
        return True


@dataclass(frozen=True)
class LensCalibration:
    """What :func:`calibrate` found: the camera info, how well it fits, and what the views covered."""

    info: CameraInfo
    rms_px: float                      # RMS reprojection error over every corner of every view
    view_rms_px: tuple[float, ...]     # per view
    coverage: float                    # share of the frame's COVERAGE_GRID x COVERAGE_GRID regions with a corner
    views: int

    def report(self) -> list[str]:
        k, d = self.info.k, self.info.d
        worst = int(np.argmax(self.view_rms_px))
        lines = [f"views: {self.views}; RMS reprojection error {self.rms_px:.3f} px (worst view {worst + 1}: "
                 f"{self.view_rms_px[worst]:.3f} px)",
                 f"K: fx {k[0]:.2f}, fy {k[4]:.2f}, cx {k[2]:.2f}, cy {k[5]:.2f} (pixels)",
                 f"D ({self.info.distortion_model}): [{', '.join(f'{v:.5f}' for v in d)}]",
                 f"coverage: corners seen in {round(self.coverage * COVERAGE_GRID ** 2)} of {COVERAGE_GRID ** 2} "
                 f"regions of the frame"]
        if self.rms_px > 1.0:
            lines.append("warning: the RMS error is above 1 px: a blurred or bent board, or a wrong --board; "
                         "retake the pictures with the board flat and still")
        if self.coverage < 0.75:
            lines.append("warning: the corners covered less than 3/4 of the frame; the distortion is not known "
                         "where they were not: take views with the board near each edge and corner of the picture")
        return lines


def coverage(views: list[np.ndarray], width: int, height: int) -> float:
    """Share of the frame's COVERAGE_GRID x COVERAGE_GRID regions in which some view had a corner."""
    seen = np.zeros((COVERAGE_GRID, COVERAGE_GRID), bool)
    for corners in views:
        pts = corners.reshape(-1, 2)
        i = np.clip((pts[:, 1] / height * COVERAGE_GRID).astype(int), 0, COVERAGE_GRID - 1)
        j = np.clip((pts[:, 0] / width * COVERAGE_GRID).astype(int), 0, COVERAGE_GRID - 1)
        seen[i, j] = True
    return float(seen.mean())


def calibrate(views: list[np.ndarray], pattern: tuple[int, int], square_m: float, width: int, height: int,
              k_coefficients: int = 2, name: str = "arena_camera") -> LensCalibration:
    """K and D from the corners of ``views`` (each as :func:`find_board` gives them) of a ``width`` x ``height``
    camera. ``k_coefficients``: 2 (k1, k2; ROS's default), 3 (k1..k3) or 6 (rational_polynomial)."""
    if k_coefficients not in K_COEFFICIENTS:
        raise ValueError(f"k_coefficients must be one of {sorted(K_COEFFICIENTS)}, got {k_coefficients}")
    if len(views) < MIN_VIEWS:
        raise ValueError(f"{len(views)} views of the board; at least {MIN_VIEWS} are needed (20 or more, the board "
                         f"tilted and in every part of the picture, fit far better)")
    if not square_m > 0:
        raise ValueError(f"the square size must be positive, got {square_m!r} m")
    obj = board_points(pattern, square_m)
    objects = [obj] * len(views)
    images = [np.asarray(v, np.float32).reshape(-1, 1, 2) for v in views]
    flags = K_COEFFICIENTS[k_coefficients]
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
    rms, k, d, rvecs, tvecs = cv2.calibrateCamera(objects, images, (width, height), None, None, flags=flags,
                                                  criteria=criteria)
    per_view = []
    for o, i, r, t in zip(objects, images, rvecs, tvecs):
        projected, _ = cv2.projectPoints(o, r, t, k, d)
        per_view.append(float(np.sqrt(np.mean(np.sum((projected - i) ** 2, axis=2)))))
    d = np.asarray(d, np.float64).ravel()
    n = 8 if k_coefficients == 6 else 5
    coefficients = tuple(float(v) for v in np.concatenate([d, np.zeros(max(0, n - len(d)))])[:n])
    info = CameraInfo(int(width), int(height), tuple(float(v) for v in np.asarray(k).ravel()), coefficients,
                      "rational_polynomial" if n == 8 else "plumb_bob", name)
    return LensCalibration(info, float(rms), tuple(per_view), coverage(images, width, height), len(views))
