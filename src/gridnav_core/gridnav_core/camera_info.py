"""A camera's intrinsics, K and D, as one YAML file in camera_info_manager's format (no ROS, no OpenCV).

The one source of a camera's calibration in gridnav: the lens calibration
command (``python -m gridnav_perception.calibrate_lens``) writes the file; the
``camera`` node publishes it on ``camera/camera_info``; perception reads the
same file (its ``camera_info_file`` parameter); the sim publishes its own
camera's (:meth:`gridnav_sim.scene.PinholeCamera.camera_info`, the same
mapping). The format is ROS's (``camera_calibration``, ``camera_info_manager``)::

    image_width: 640
    image_height: 512
    camera_name: arena_camera
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
    projection_matrix: {rows: 3, cols: 4, data: [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0]}

so a file written by ROS's own calibrator works here and the other way round.
A monocular camera only: the rectification is the identity and the projection
is K with a zero fourth column. K all zeros means uncalibrated (REP 104).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import yaml

from .config import ConfigError, read_yaml

#: The distortion models OpenCV (and so gridnav) can undo, by their number of coefficients.
DISTORTION_MODELS = {5: "plumb_bob", 8: "rational_polynomial"}
IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class CameraInfo:
    """One camera's calibration: the frame size it belongs to, K (row-major) and D."""

    width: int
    height: int
    k: tuple[float, ...]                 # fx, 0, cx, 0, fy, cy, 0, 0, 1; all zeros: uncalibrated
    d: tuple[float, ...]                 # 5 (plumb_bob) or 8 (rational_polynomial)
    distortion_model: str = "plumb_bob"
    name: str = "arena_camera"

    def __post_init__(self):
        if isinstance(self.width, bool) or not isinstance(self.width, int) or self.width < 1 \
                or isinstance(self.height, bool) or not isinstance(self.height, int) or self.height < 1:
            raise ConfigError(f"camera info image_width and image_height must be positive integers, "
                              f"got {self.width!r} x {self.height!r}")
        if len(self.k) != 9 or not all(math.isfinite(v) for v in self.k):
            raise ConfigError(f"camera_matrix must be 9 finite numbers fx, 0, cx, 0, fy, cy, 0, 0, 1, got {list(self.k)}")
        if self.calibrated and not (self.k[0] > 0 and self.k[4] > 0 and self.k[8] == 1.0
                                    and self.k[1] == self.k[3] == self.k[6] == self.k[7] == 0.0):
            raise ConfigError(f"camera_matrix must read fx, 0, cx, 0, fy, cy, 0, 0, 1 with fx, fy > 0, got {list(self.k)}")
        if len(self.d) not in DISTORTION_MODELS or not all(math.isfinite(v) for v in self.d):
            raise ConfigError(f"distortion_coefficients must be 5 (plumb_bob: k1, k2, p1, p2, k3) or 8 "
                              f"(rational_polynomial) finite numbers, got {list(self.d)}")
        if self.distortion_model != DISTORTION_MODELS[len(self.d)]:
            raise ConfigError(f"distortion_model {self.distortion_model!r} does not fit {len(self.d)} coefficients "
                              f"(5: plumb_bob, 8: rational_polynomial)")

    @classmethod
    def uncalibrated(cls, width: int, height: int, name: str = "arena_camera") -> "CameraInfo":
        """The frame size alone: K all zeros (REP 104)."""
        return cls(width, height, (0.0,) * 9, (0.0,) * 5, "plumb_bob", name)

    @property
    def calibrated(self) -> bool:
        return any(self.k)

    @property
    def r(self) -> tuple[float, ...]:
        return IDENTITY if self.calibrated else (0.0,) * 9

    @property
    def p(self) -> tuple[float, ...]:
        """The projection matrix: K with a zero fourth column (a monocular camera)."""
        k = self.k
        return (k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0)

    # ----------------------------------------------------------------- the file
    @classmethod
    def from_mapping(cls, data: Mapping, source: str = "camera info") -> "CameraInfo":
        """From camera_info_manager's mapping (what :func:`read` parses); ConfigError names what is wrong."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source} must hold a mapping, not {type(data).__name__}")
        try:
            k = _matrix(data, "camera_matrix", 3, 3)
            d = _matrix(data, "distortion_coefficients", 1, None)
            width, height = data["image_width"], data["image_height"]
            model = data.get("distortion_model", DISTORTION_MODELS.get(len(d), "plumb_bob"))
            name = str(data.get("camera_name", "arena_camera"))
        except KeyError as exc:
            raise ConfigError(f"{source} has no {exc.args[0]} (camera_info_manager format: image_width, "
                              f"image_height, camera_matrix, distortion_model, distortion_coefficients)") from None
        try:
            return cls(width, height, k, d, str(model), name)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    def to_mapping(self) -> dict:
        """camera_info_manager's mapping of this calibration (what :func:`write` writes)."""
        return {
            "image_width": self.width, "image_height": self.height, "camera_name": self.name,
            "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in self.k]},
            "distortion_model": self.distortion_model,
            "distortion_coefficients": {"rows": 1, "cols": len(self.d), "data": [float(v) for v in self.d]},
            "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in self.r]},
            "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in self.p]},
        }


def file_path(text: str) -> Path:
    """A path from a parameter: a plain path or a ``file://`` URL (camera_info_manager's spelling);
    ``~`` and ``$VARS`` expanded."""
    text = text.strip()
    if text.startswith("file://"):
        text = text[len("file://"):]
    elif "://" in text:
        raise ConfigError(f"camera info {text!r}: only files are read (a path or file:///path), "
                          f"not {text.split('://')[0]}:// URLs")
    return Path(os.path.expandvars(os.path.expanduser(text)))


def read(path: str | os.PathLike) -> CameraInfo:
    """The calibration in a camera_info YAML file; ConfigError (one line naming the file) when it is not one."""
    path = file_path(str(path))
    return CameraInfo.from_mapping(read_yaml(path), str(path))


def write(path: str | os.PathLike, info: CameraInfo, comment: str = "") -> Path:
    """Write ``info`` as a camera_info YAML file (``comment``: lines put above it, e.g. how it was made)."""
    path = file_path(str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    head = "".join(f"# {line}\n" if line else "#\n" for line in comment.splitlines())
    path.write_text(head + yaml.safe_dump(info.to_mapping(), sort_keys=False, default_flow_style=None))
    return path


def _matrix(data: Mapping, key: str, rows: int, cols: int | None) -> tuple[float, ...]:
    entry = data[key]
    values = entry.get("data") if isinstance(entry, Mapping) else entry
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__"):
        raise ConfigError(f"{key} must hold a list of numbers (data: [...]), got {values!r}")
    if cols is not None and len(values) != rows * cols:
        raise ConfigError(f"{key} must hold {rows * cols} numbers, got {len(values)}")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{key} must hold numbers, got {v!r}")
        out.append(float(v))
    return tuple(out)
