"""sensor_msgs/Image <-> numpy without cv_bridge (which PyPI does not carry).

No ROS import: the functions work on any object with the fields of
``sensor_msgs/Image`` (``height``, ``width``, ``encoding``, ``step``, ``data``),
so they are tested without a ROS graph. Only ``bgr8`` and ``rgb8`` exist here.
"""

from __future__ import annotations

import array

import numpy as np

ENCODINGS = ("bgr8", "rgb8")


class ImageError(ValueError):
    """An image message that cannot be read as an 8-bit colour picture; ``kind`` names the problem
    in a word (encoding, empty, step, size, shape), so a node can count and throttle each apart."""

    def __init__(self, message: str, kind: str = "image"):
        super().__init__(message)
        self.kind = kind


def to_bgr(msg) -> np.ndarray:
    """A (height, width, 3) uint8 BGR view of an image message; raises :class:`ImageError`."""
    encoding = str(msg.encoding)
    if encoding not in ENCODINGS:
        raise ImageError(f"unsupported image encoding {encoding[:40]!r}; expected one of {', '.join(ENCODINGS)}",
                         "encoding")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h == 0 or w == 0:
        raise ImageError(f"empty image ({w}x{h})", "empty")
    if step < 3 * w:
        raise ImageError(f"step {step} is shorter than a {w}-pixel {encoding} row ({3 * w} bytes)", "step")
    size = len(msg.data)
    if size != h * step:
        raise ImageError(f"image data has {size} bytes but height x step = {h} x {step} = {h * step}", "size")
    pixels = np.frombuffer(msg.data, dtype=np.uint8).reshape(h, step)[:, :3 * w].reshape(h, w, 3)
    return pixels[:, :, ::-1] if encoding == "rgb8" else pixels


def fill(msg, pixels: np.ndarray, encoding: str = "bgr8"):
    """Write a (height, width, 3) uint8 picture into an image message; returns ``msg``."""
    if encoding not in ENCODINGS:
        raise ImageError(f"unsupported image encoding {encoding!r}")
    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    if pixels.ndim != 3 or pixels.shape[2] != 3:
        raise ImageError(f"expected a height x width x 3 picture, got shape {pixels.shape}")
    msg.height, msg.width = pixels.shape[:2]
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = 3 * pixels.shape[1]
    data = array.array("B")
    data.frombytes(pixels.data)  # one copy; a bytes or list value would cost more in rclpy's setter
    msg.data = data
    return msg
