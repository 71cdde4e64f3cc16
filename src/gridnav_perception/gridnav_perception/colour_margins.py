"""How close the colours perception reads lie to its thresholds: the warning of drifting light.

Pure OpenCV + numpy, no ROS. :func:`colour_margins` looks at one frame and
what was read from it, and says for each colour class what share of its
pixels lies within ``distance`` of one of the class's thresholds (HSV units:
hue, saturation, value; the body: value), and which threshold most of them are
near. The perception node reports it on ``/diagnostics`` and warns when a share
passes ``colour_margin_share``: light that drifts (the sun moving, a lamp
switched on) moves the colours towards a threshold before the states go wrong.

A class's pixels are the ones perception read as that class, with its
thresholds widened by ``distance``, so that pixels just cut off count too:

- obstacle green: the pixels of obstacle colour (widened) in the cells read as
  obstacles and in the cells the widened thresholds would read as obstacles;
- the red (front) and the blue (rear) marker: the blob of the widened colour in
  the pose patch nearest to where each marker is (the pose and its heading);

each without its outline (a pixel at the canonical image's scale, two at the
pose patch's): the outline blends the colour with what surrounds it, so some
of it lies near every threshold whatever the light;
- the robot's body: the pixels of the body disc (markers aside) that the
  widened ratio calls dark (within ``distance`` in value of
  ``body_max_value_ratio`` times the floor's brightness beside the robot).

A pixel is near a threshold when it lies inside its class's range by at most
``distance`` or outside it by at most that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .extractor import Detection, GridExtractor, floor_level
from .settings import HUE_MAX

HUE_MODULUS = HUE_MAX + 1
_NEAR_MARKER_CELLS = 0.25   # the marker's blob is the one within this distance of where the pose puts it
MARKER_RIM_PX = 2           # the pose patch's pixels of a marker's outline left out (about 0.04 cell)


@dataclass(frozen=True)
class Margin:
    """One class in one frame: the share of its pixels near a threshold, and the threshold most are near."""

    colour: str
    share: float
    pixels: int
    threshold: str | None      # the parameter most of the near pixels are near (None: no pixel near)

    def describe(self, distance: float) -> str:
        if self.threshold is None:
            return f"{self.colour}: no pixel within {distance:g} of a threshold ({self.pixels} pixels)"
        return (f"{self.colour}: {100 * self.share:.0f}% of its pixels within {distance:g} of {self.threshold} "
                f"({self.pixels} pixels)")


def colour_margins(extractor: GridExtractor, frame: np.ndarray, detection: Detection | None,
                   distance: float) -> list[Margin]:
    """The margins of each class ``frame`` shows (the markers and the body only with a detection)."""
    cfg = extractor.config
    hsv = cv2.cvtColor(extractor.canonical_view(frame), cv2.COLOR_BGR2HSV)
    margins = [_obstacle_margin(extractor, hsv, detection, distance)]
    if detection is not None:
        patch, x0, y0 = _pose_patch(extractor, frame, detection)
        p = cfg.pose_pixels_per_cell
        half = sum(cfg.marker_separation_cells) / 4.0      # about half the markers' distance
        heading = detection.pose.heading
        dx, dy = half * math.sin(heading), -half * math.cos(heading)
        markers = np.zeros(patch.shape[:2], bool)
        for colour, prefix, (mx, my) in (("red marker", "front_marker", (detection.pose.x + dx, detection.pose.y + dy)),
                                         ("blue marker", "rear_marker", (detection.pose.x - dx, detection.pose.y - dy))):
            margin, blob = _marker_margin(cfg, patch, colour, prefix, ((mx - x0) * p - 0.5, (my - y0) * p - 0.5),
                                          _NEAR_MARKER_CELLS * p, distance)
            margins.append(margin)
            markers |= blob
        margins.append(_body_margin(extractor, patch, markers, distance))
    return margins


def marginal(margins: list[Margin], share: float) -> list[Margin]:
    """The classes with more than ``share`` of their pixels near a threshold."""
    return [m for m in margins if m.pixels and m.share > share]


# --------------------------------------------------------------- internals
def _depth(hsv: np.ndarray, hue: tuple[int, int], min_saturation: int, min_value: int, prefix: str):
    """How far inside its range each pixel lies, signed (negative: outside), and which bound is nearest:
    (depth, index into names)."""
    h = hsv[..., 0].astype(np.int32)
    lo, hi = hue
    width = (hi - lo) % HUE_MODULUS                     # the range, going up from lo (wrapping through 0)
    from_lo = (h - lo) % HUE_MODULUS
    inside = from_lo <= width
    to_hi = width - from_lo
    outside_by = np.minimum((lo - h) % HUE_MODULUS, (h - hi) % HUE_MODULUS)
    hue_depth = np.where(inside, np.minimum(from_lo, to_hi), -outside_by)
    hue_bound = np.where(inside, np.where(from_lo <= to_hi, 0, 1),
                         np.where((lo - h) % HUE_MODULUS <= (h - hi) % HUE_MODULUS, 0, 1))
    depths = np.stack([hue_depth, hsv[..., 1].astype(np.int32) - min_saturation,
                       hsv[..., 2].astype(np.int32) - min_value])
    which = np.argmin(depths, axis=0)
    depth = np.min(depths, axis=0)
    names = [f"{prefix}_hue (low end)", f"{prefix}_hue (high end)", f"{prefix}_min_saturation",
             f"{prefix}_min_value"]
    index = np.where(which == 0, hue_bound, which + 1)
    return depth, index, names


def _share(depth: np.ndarray, index: np.ndarray, names: list[str], member: np.ndarray, colour: str,
           distance: float) -> Margin:
    near = member & (depth <= distance)
    n = int(np.count_nonzero(member))
    if not n:
        return Margin(colour, 0.0, 0, None)
    k = int(np.count_nonzero(near))
    threshold = names[int(np.bincount(index[near], minlength=len(names)).argmax())] if k else None
    return Margin(colour, k / n, n, threshold)


def _obstacle_margin(extractor: GridExtractor, hsv: np.ndarray, detection: Detection | None,
                     distance: float) -> Margin:
    cfg, spec = extractor.config, extractor.spec
    g = cfg.grid_pixels_per_cell
    depth, index, names = _depth(hsv, cfg.obstacle_hue, cfg.obstacle_min_saturation, cfg.obstacle_min_value,
                                 "obstacle")
    widened = depth >= -distance
    shares = widened.reshape(spec.rows, g, spec.cols, g).mean(axis=(1, 3))
    cells = shares >= cfg.obstacle_min_fraction
    if detection is not None:
        for r, c in detection.obstacles:
            cells[r, c] = True
    region = np.repeat(np.repeat(cells, g, axis=0), g, axis=1)
    return _share(depth, index, names, _inner(widened, 1) & region, "obstacle green", distance)


def _pose_patch(extractor: GridExtractor, frame: np.ndarray, detection: Detection):
    """The pose patch around the detected pose, as the extractor warps it (HSV), and its origin in cells."""
    cfg = extractor.config
    p = cfg.pose_pixels_per_cell
    half = extractor._patch_half
    x0, y0 = detection.pose.x - half, detection.pose.y - half
    frame, to_hsv = extractor._readable(frame)
    bgr = cv2.warpPerspective(frame, extractor.geometry.patch_map(x0, y0, p, extractor._patch_px),
                              (extractor._patch_px, extractor._patch_px), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return cv2.cvtColor(bgr, to_hsv), x0, y0


def _marker_margin(cfg, patch: np.ndarray, colour: str, prefix: str, at, reach: float, distance: float):
    depth, index, names = _depth(patch, getattr(cfg, f"{prefix}_hue"), getattr(cfg, f"{prefix}_min_saturation"),
                                 getattr(cfg, f"{prefix}_min_value"), prefix)
    widened = (depth >= -distance).astype(np.uint8)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(widened, connectivity=8)
    best, best_area = 0, 0
    for i in range(1, n):
        if math.hypot(centroids[i, 0] - at[0], centroids[i, 1] - at[1]) <= reach and stats[i, cv2.CC_STAT_AREA] > best_area:
            best, best_area = i, stats[i, cv2.CC_STAT_AREA]
    blob = labels == best if best else np.zeros(labels.shape, bool)
    return _share(depth, index, names, _inner(blob, MARKER_RIM_PX), colour, distance), blob


def _inner(mask: np.ndarray, pixels: int) -> np.ndarray:
    """A mask without its outer ``pixels``: the outline blends a colour with its surroundings, so it lies
    near every threshold whatever the light; the check looks inside it."""
    return cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=pixels).astype(bool)


def _body_margin(extractor: GridExtractor, patch: np.ndarray, markers: np.ndarray, distance: float) -> Margin:
    cfg = extractor.config
    values = patch[:, :, 2].astype(np.float64)
    level = floor_level(patch[:, :, 2], extractor._around_body, float(values.mean()))
    depth = cfg.body_max_value_ratio * level - values          # inside (dark) by, in value units
    rim = cv2.dilate(markers.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    member = extractor._body_disc & ~rim & (depth >= -distance)
    index = np.zeros(depth.shape, np.int64)
    return _share(depth, index, ["body_max_value_ratio"], member, "robot body", distance)
