"""Pictures of what perception read: the grid, the obstacle cells, the robot's pose. No ROS.

One drawing, two uses: :func:`annotate` draws on the camera's own picture through the
calibration's geometry (the corners' homography, or with a camera_info the lens, whose grid
lines bend as the picture's do: ``python -m gridnav_perception.calibrate --out``), and
:func:`debug_view` on the frame warped top-down (the node's ``perception/debug_image``).
"""

from __future__ import annotations

import math
from typing import Callable, Iterable

import cv2
import numpy as np

from .extractor import Detection, GridExtractor, Pose

GRID_BGR = (255, 255, 0)       # cyan: the calibrated grid
OBSTACLE_BGR = (0, 255, 255)   # yellow: cells with the obstacle bit
ROBOT_BGR = (255, 0, 255)      # magenta: robot centre and heading

#: Maps an (N, 2) array of cell coordinates (x along columns, y along rows) to image pixels.
ToPixels = Callable[[np.ndarray], np.ndarray]


def draw_reading(out: np.ndarray, to_pixels: ToPixels, rows: int, cols: int,
                 obstacles: Iterable[tuple[int, int]], pose: Pose | None, thickness: int = 1) -> np.ndarray:
    """Draw the grid, the obstacle cells (an outline inside each) and the pose on ``out`` (BGR), in place."""
    def pixels(points):
        return to_pixels(np.asarray(points, np.float64).reshape(-1, 2))

    def line(a, b, pieces):   # in pieces, so that a lens's bend shows
        t = np.linspace(0.0, 1.0, pieces + 1)[:, None]
        return np.round(pixels(np.asarray(a, float) + t * (np.asarray(b, float) - a))).astype(np.int32)

    for r in range(rows + 1):
        cv2.polylines(out, [line((0, r), (cols, r), 4 * cols)], False, GRID_BGR, thickness, cv2.LINE_AA)
    for c in range(cols + 1):
        cv2.polylines(out, [line((c, 0), (c, rows), 4 * rows)], False, GRID_BGR, thickness, cv2.LINE_AA)
    for r, c in obstacles:
        quad = np.concatenate([line((c + 0.15, r + 0.15), (c + 0.85, r + 0.15), 4),
                               line((c + 0.85, r + 0.15), (c + 0.85, r + 0.85), 4),
                               line((c + 0.85, r + 0.85), (c + 0.15, r + 0.85), 4),
                               line((c + 0.15, r + 0.85), (c + 0.15, r + 0.15), 4)])
        cv2.polylines(out, [quad], True, OBSTACLE_BGR, 2 * thickness, cv2.LINE_AA)
    if pose is not None:
        tip = (pose.x + 0.45 * math.sin(pose.heading), pose.y - 0.45 * math.cos(pose.heading))
        centre, tip = pixels([(pose.x, pose.y), tip])
        cv2.circle(out, _pt(centre), 3 * thickness, ROBOT_BGR, -1, cv2.LINE_AA)
        cv2.arrowedLine(out, _pt(centre), _pt(tip), ROBOT_BGR, 2 * thickness, cv2.LINE_AA, tipLength=0.3)
    return out


def annotate(frame: np.ndarray, extractor: GridExtractor, detection: Detection | None) -> np.ndarray:
    """A copy of the camera's frame with the calibrated grid, the obstacle cells and the pose (on the floor)
    drawn on it."""
    spec = extractor.spec
    return draw_reading(frame.copy(), extractor.geometry.floor_to_image, spec.rows, spec.cols,
                        detection.obstacles if detection else (), detection.pose if detection else None)


def debug_view(extractor: GridExtractor, frame: np.ndarray, detection: Detection | None,
               pixels_per_cell: int) -> np.ndarray:
    """The frame warped top-down at ``pixels_per_cell`` (cols x rows cells), with the grid, the
    cells read as obstacles and the pose found drawn, and a caption.

    Without a robot the obstacle cells are still read (with no body to discount), so a
    picture that fails only on the markers still shows what the obstacles look like.
    """
    spec = extractor.spec
    view = extractor.canonical_view(frame, pixels_per_cell)
    if detection is not None:
        obstacles, pose = detection.obstacles, detection.pose
        row, col = detection.cell
        caption = f"robot ({row}, {col}) {math.degrees(pose.heading):.0f} deg"
    else:
        found = extractor.cell_fractions(frame) >= extractor.config.obstacle_min_fraction
        obstacles, pose = tuple(zip(*map(np.ndarray.tolist, np.nonzero(found)))), None
        caption = "robot not found"
    # Canonical pixel u has its centre at cell coordinate (u + 0.5) / pixels_per_cell.
    draw_reading(view, lambda p: p * pixels_per_cell - 0.5, spec.rows, spec.cols, obstacles, pose,
                 thickness=max(1, pixels_per_cell // 32))
    scale = max(0.35, pixels_per_cell / 96)
    cv2.putText(view, caption, (4, int(4 + 22 * scale)), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(view, caption, (4, int(4 + 22 * scale)), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1,
                cv2.LINE_AA)
    return view


def _pt(p) -> tuple[int, int]:
    return int(round(float(p[0]))), int(round(float(p[1])))
