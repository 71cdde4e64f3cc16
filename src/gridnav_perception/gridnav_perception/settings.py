"""Perception's parameters: what each means, their types, and the checks a calibration must pass.

No ROS, no OpenCV: :class:`PerceptionConfig` is built from the node's
parameters (or ``config/perception.yaml``) and refuses a bad value with a
:class:`~gridnav_core.config.ConfigError` that names it. The algorithm that
uses them is :mod:`gridnav_perception.extractor`.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields
from typing import Mapping

import numpy as np

from gridnav_core import config as _config

PARAMETERS_FILE = "perception.yaml"
NODE_NAME = "perception"

#: Every parameter of the extractor and what it means (the node's descriptors).
DESCRIPTIONS = {
    "image_width": "width in pixels of the frames the calibration belongs to; other sizes are rejected",
    "image_height": "height in pixels of the frames the calibration belongs to; other sizes are rejected",
    "arena_corners": "image pixel coordinates x0,y0,...,x3,y3 of the arena's top-left, top-right, "
                     "bottom-right and bottom-left corners (row 0, the goal line, is the top edge)",
    "grid_pixels_per_cell": "pixels per cell of the canonical top-down image where obstacles are counted "
                            "and the robot is found",
    "pose_pixels_per_cell": "pixels per cell of the patch around the robot where its pose is measured",
    "obstacle_hue": "OpenCV hue range [low, high] (0..179, degrees / 2) of obstacle green; low > high wraps",
    "obstacle_min_saturation": "least HSV saturation (0..255) of an obstacle pixel",
    "obstacle_min_value": "least HSV value (0..255) of an obstacle pixel",
    "obstacle_min_fraction": "fraction (0..1) of a cell's visible pixels that must be obstacle green "
                             "for its obstacle bit",
    "front_marker_hue": "OpenCV hue range [low, high] of the front (red) marker; low > high wraps through 0",
    "front_marker_min_saturation": "least HSV saturation (0..255) of a front marker pixel",
    "front_marker_min_value": "least HSV value (0..255) of a front marker pixel",
    "rear_marker_hue": "OpenCV hue range [low, high] of the rear (blue) marker",
    "rear_marker_min_saturation": "least HSV saturation (0..255) of a rear marker pixel",
    "rear_marker_min_value": "least HSV value (0..255) of a rear marker pixel",
    "marker_min_area_cells": "least area of a marker blob, in square cells (smaller blobs are noise)",
    "marker_separation_cells": "range [min, max] of the distance between the two markers' centres, "
                               "in cells; outside it the robot counts as not found",
    "body_radius_cells": "radius of the robot's dark body, in cells (body check and obstacle occlusion)",
    "body_max_value_ratio": "a body pixel's HSV value is at most this fraction of the floor's brightness beside the "
                            "robot (the 90th percentile of the pose patch outside the body)",
    "body_min_fraction": "fraction (0..1) of the body disc that must be dark for the robot to count as found",
    "robot_search_margin_cells": "cells beyond the arena's four corners searched for the robot's markers (a robot at "
                                 "the border overhangs it, and its raised plate leans outwards in the picture); "
                                 "0: the arena only",
    "marker_candidates": "how many of the largest red and of the largest blue blobs are tried as the marker pair; "
                         "the pair kept passes the separation and body checks (1: the largest of each only)",
    # --- camera geometry (the lens's calibration and the marker's height) ---
    "camera_info_file": "camera_info YAML file (camera_info_manager format: K and D, from "
                        "`python -m gridnav_perception.calibrate_lens`) of the camera the corners were clicked in; "
                        "'': uncalibrated (lens distortion and the marker's height are not corrected)",
    "marker_height_m": "height of the robot's marker plate (the markers' plane) above the floor, metres; "
                       "used with a camera_info_file",
}

HUE_MAX = 179  # OpenCV stores hue as degrees / 2 in 8 bits


@dataclass(frozen=True)
class PerceptionConfig:
    """The extractor's thresholds and calibration (``config/perception.yaml``)."""

    image_width: int
    image_height: int
    arena_corners: tuple[float, ...]
    grid_pixels_per_cell: int
    pose_pixels_per_cell: int
    obstacle_hue: tuple[int, int]
    obstacle_min_saturation: int
    obstacle_min_value: int
    obstacle_min_fraction: float
    front_marker_hue: tuple[int, int]
    front_marker_min_saturation: int
    front_marker_min_value: int
    rear_marker_hue: tuple[int, int]
    rear_marker_min_saturation: int
    rear_marker_min_value: int
    marker_min_area_cells: float
    marker_separation_cells: tuple[float, float]
    body_radius_cells: float
    body_max_value_ratio: float
    body_min_fraction: float
    robot_search_margin_cells: float
    marker_candidates: int
    # camera geometry (gridnav_perception.geometry)
    camera_info_file: str = ""
    marker_height_m: float = 0.0

    @classmethod
    def from_parameters(cls, values: Mapping, **overrides) -> "PerceptionConfig":
        """Build from a parameter mapping (names of :data:`DESCRIPTIONS`); extra keys are ignored."""
        merged = {**values, **overrides}
        missing = sorted(f.name for f in fields(cls) if f.name not in merged and f.default is MISSING)
        if missing:
            raise _config.ConfigError(f"perception parameters missing: {', '.join(missing)}")
        kwargs = {}
        for f in fields(cls):
            if f.name in merged:   # one with a default may be left out (the geometry: uncalibrated)
                # f.type is the annotation's text (postponed annotations), which names the parser
                kwargs[f.name] = _PARSERS[f.type](f.name, merged[f.name])
        config = cls(**kwargs)
        config.validate()
        return config

    @classmethod
    def from_yaml(cls, **overrides) -> "PerceptionConfig":
        """The defaults of ``config/perception.yaml``, with single values replaced."""
        return cls.from_parameters(_config.ros_parameters(PARAMETERS_FILE, NODE_NAME), **overrides)

    def validate(self) -> None:
        """Raise :class:`gridnav_core.config.ConfigError` (a ValueError) naming a bad value."""
        bad = _config.ConfigError
        if self.image_width < 1 or self.image_height < 1:
            raise bad(f"image_width and image_height must be positive, got {self.image_width}x{self.image_height}")
        if not 4 <= self.grid_pixels_per_cell <= 64:
            raise bad(f"grid_pixels_per_cell must be in 4..64, got {self.grid_pixels_per_cell}")
        if not 8 <= self.pose_pixels_per_cell <= 128:
            raise bad(f"pose_pixels_per_cell must be in 8..128, got {self.pose_pixels_per_cell}")
        for name in ("obstacle_hue", "front_marker_hue", "rear_marker_hue"):
            lo, hi = getattr(self, name)
            if not (0 <= lo <= HUE_MAX and 0 <= hi <= HUE_MAX):
                raise bad(f"{name} must lie in 0..{HUE_MAX} (OpenCV hue, degrees / 2), got [{lo}, {hi}]")
        for name in ("obstacle_min_saturation", "obstacle_min_value", "front_marker_min_saturation",
                     "front_marker_min_value", "rear_marker_min_saturation", "rear_marker_min_value"):
            if not 0 <= getattr(self, name) <= 255:
                raise bad(f"{name} must lie in 0..255, got {getattr(self, name)}")
        for name in ("obstacle_min_fraction", "body_min_fraction"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise bad(f"{name} must lie in (0, 1], got {getattr(self, name)}")
        if not 0.0 < self.body_max_value_ratio <= 1.0:
            raise bad(f"body_max_value_ratio must lie in (0, 1], got {self.body_max_value_ratio}")
        if not 0.05 <= self.body_radius_cells <= 0.5:
            raise bad(f"body_radius_cells must lie in 0.05..0.5 (the robot fits in a cell), "
                      f"got {self.body_radius_cells}")
        if self.marker_min_area_cells <= 0:
            raise bad(f"marker_min_area_cells must be positive, got {self.marker_min_area_cells}")
        if not 0.0 <= self.robot_search_margin_cells <= 2.0:
            raise bad(f"robot_search_margin_cells must lie in 0..2, got {self.robot_search_margin_cells}")
        if not 1 <= self.marker_candidates <= 16:
            raise bad(f"marker_candidates must be in 1..16, got {self.marker_candidates}")
        lo, hi = self.marker_separation_cells
        if not 0 < lo < hi <= 2 * self.body_radius_cells:
            raise bad(f"marker_separation_cells must be 0 < min < max <= 2 * body_radius_cells "
                      f"({2 * self.body_radius_cells:g}), got [{lo:g}, {hi:g}]")
        _check_corners(self.corners_array(), self.image_width, self.image_height)
        _check_geometry(self)

    def corners_array(self) -> np.ndarray:
        """(4, 2) float: top-left, top-right, bottom-right, bottom-left, image pixels."""
        return np.array(self.arena_corners, dtype=np.float64).reshape(4, 2)


def _check_corners(corners: np.ndarray, width: int, height: int) -> None:
    """The corners must form a convex quadrilateral in the order TL, TR, BR, BL, inside the frame."""
    bad = _config.ConfigError
    if not np.all(np.isfinite(corners)):
        raise bad(f"arena_corners must be finite numbers, got {corners.ravel().tolist()}")
    slack = 1.0  # the renderer's arena ends exactly on the frame edge
    if (corners[:, 0].min() < -slack or corners[:, 0].max() > width + slack
            or corners[:, 1].min() < -slack or corners[:, 1].max() > height + slack):
        raise bad(f"arena_corners {corners.ravel().tolist()} lie outside the {width}x{height} frame")
    edges = np.roll(corners, -1, axis=0) - corners
    turns = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    # Image y grows downwards, so TL -> TR -> BR -> BL turns clockwise on screen: every cross product > 0.
    if not np.all(turns > 0):
        raise bad(f"arena_corners {corners.ravel().tolist()} are not a convex quadrilateral in the order "
                  f"top-left, top-right, bottom-right, bottom-left")
    x, y = corners[:, 0], corners[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))  # shoelace formula
    if area < 100.0:
        raise bad(f"arena_corners enclose only {area:.1f} square pixels; the arena must be visible")


def _check_geometry(config: PerceptionConfig) -> None:
    """The camera geometry's own parameters (the file itself is read by the extractor)."""
    if not math.isfinite(config.marker_height_m) or not 0.0 <= config.marker_height_m < 2.0:
        raise _config.ConfigError(f"marker_height_m must lie in 0..2 metres (the plate's height above the floor), "
                                  f"got {config.marker_height_m}")


def _text(name: str, value) -> str:
    if not isinstance(value, str):
        raise _config.ConfigError(f"{name} must be a string, got {value!r}")
    return value


def _sequence(name: str, value, length: int):
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != length:
        raise _config.ConfigError(f"{name} must be a list of {length} numbers, got {value!r}")
    return value


def _integer(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise _config.ConfigError(f"{name} must be an integer, got {value!r}")
    return int(value)


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _config.ConfigError(f"{name} must be a number, got {value!r}")
    return float(value)


_PARSERS = {
    "str": _text,
    "int": _integer,
    "float": _number,
    "tuple[int, int]": lambda name, v: tuple(_integer(name, x) for x in _sequence(name, v, 2)),
    "tuple[float, float]": lambda name, v: tuple(_number(name, x) for x in _sequence(name, v, 2)),
    "tuple[float, ...]": lambda name, v: tuple(_number(name, x) for x in _sequence(name, v, 8)),
}
