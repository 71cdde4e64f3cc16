"""Colour thresholds from pictures of a known layout: what ``calibrate --robot ... --obstacles ...`` does.

Pure OpenCV + numpy, no ROS. The user says which cells hold obstacles and
which cell the robot stands in; every pixel of the picture then belongs to a
known class: obstacle green (the middle of each obstacle cell), the red and
the blue marker (found around the robot's cell: the most saturated red and
blue blobs a marker's distance apart), the robot's body (the disc around the
markers, as the extractor's body check sees it) and the floor (the free cells
away from the obstacles and the robot; cells beside an obstacle are left out,
since a tall box seen at an angle spills green into them).

Each colour's HSV box (hue range, least saturation, least value) is then put
between its class and every other class:

- a class's *edge* on a threshold is the value that keeps all but
  :data:`CLASS_CUT` of its pixels (the 1st percentile of its saturation...);
- another class's edge is the value past which more than :data:`OTHER_LEAK`
  of its pixels (at least :data:`MIN_LEAK_PIXELS`) would get through, counting
  only pixels the colour's other thresholds let through (a dark floor line
  with a noisy hue is kept out by the least value, the bright floor by the
  least saturation);
- least saturation and least value are chosen together, at the point where
  the smallest of the four rooms (each threshold to its class's edge and to
  the nearest other class's edge, in HSV units) is largest: half way between
  the edges. Half way because blur, the lens and the warp to the top-down image
  mix neighbouring colours: the pixel half way between a box's green and the
  floor's grey is half of each, the box's outline. A threshold no other class
  needs (nothing of the colour's hue gets through below it) sits half way
  between its class's edge and 0;
- least saturation and value are chosen for the widest hue range the class
  may get (:data:`HUE_ROOM` beyond its hue edges); then each end of the range
  lies half way between the class's hue edge and the nearest other class's
  hue among the pixels that pass them (or :data:`HUE_ROOM` beyond the class's
  edge when no other class is nearer than twice that).

With the new colours, ``obstacle_min_fraction`` is put half way between the
least green share of an obstacle cell and the largest of a free cell (one
beside a box included: a tall box seen at an angle spills into it), as the
share table of ``calibrate`` always asked of a user.

The body check (:mod:`gridnav_perception.extractor`: at least
``body_min_fraction`` of the disc around the markers at most
``body_max_value_ratio`` times the floor's brightness beside it) gets its two
thresholds the same way, together: the robot's disc (as the extractor sees it
around the markers) against discs on the bare floor (at free cells' centres
and on the lines between two of them, the end line included); the point where
the smallest room is largest: the robot's dark share above the fraction, the
fraction above the largest dark share of a bare floor disc, and the ratio's
room to the least ratio at which the robot passes and to the largest at which
every bare floor disc fails.

Where no threshold lies between two classes (the saturation of the palest
obstacle below the floor's, the body as bright as the floor) the estimate is
refused with :class:`Refused`, whose message names the classes and the
values. A red or blue object on the floor that the layout does not explain (a
shoe) is named and left out of the markers' thresholds: it has the marker's
colour, so no threshold could keep it out; perception tells it from a marker
by the pair and body checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Iterable, Sequence

import cv2
import numpy as np

from gridnav_core.gridworld import GridSpec

from .extractor import ColourRange, GridExtractor, floor_level
from .settings import HUE_MAX

Cell = tuple[int, int]

CLASS_CUT = 0.01       # a threshold cuts at most this share of its own class's pixels (the class's edge)
OTHER_LEAK = 0.001     # ... and lets through at most this share of another class's pixels (that class's edge)
HUE_ROOM = 15          # hue units (30 degrees) beyond a class's edge when no other class is nearer
PRIOR_HUE_SLACK = 15   # markers are looked for within their configured hue ranges widened by this
WINDOW_CELLS = 0.75    # the markers are looked for within this far around the robot's cell
MIN_FLOOR_CELLS = 6    # free cells away from obstacles and the robot needed to see the floor
MIN_CLASS_PIXELS = 20
MIN_LEAK_PIXELS = 2    # a small class (the body) may let this many pixels through: strays join no blob
RIM_CELLS = 0.08       # the body's pixels this close to a marker are left out (a blend of both)
OBJECT_MIN_CELLS = 0.1  # an unlisted green object this large (square cells) on the bare floor: a wrong layout
HUE_MODULUS = HUE_MAX + 1

#: The colour classes the command estimates, with the prefix of their parameters.
COLOURS = {"obstacle green": "obstacle", "red marker": "front_marker", "blue marker": "rear_marker"}


class Refused(ValueError):
    """No threshold lies between two classes (or the picture does not show the layout): the reason."""


@dataclass(frozen=True)
class Threshold:
    """One estimated threshold, with its class's edge and the nearest other class's edge."""

    name: str                     # the parameter, e.g. obstacle_min_saturation, or obstacle_hue low
    value: float
    own_edge: float
    other_edge: float | None      # None: no other class on that side
    other: str | None             # the class that edge belongs to
    fmt: str = "{:.0f}"

    @property
    def room(self) -> tuple[float, float | None]:
        """(to the class's edge, to the other class's edge), in the threshold's units."""
        return abs(self.own_edge - self.value), None if self.other_edge is None else abs(self.value - self.other_edge)

    def describe(self, colour: str) -> str:
        f = self.fmt.format
        own, other = self.room
        text = f"{self.name} {f(self.value)}: {colour} {f(self.own_edge)} (margin {f(own)})"
        if self.other_edge is None:
            if self.name.endswith((" low", " high")):
                return text + f", no other class within {2 * HUE_ROOM} (the range ends {HUE_ROOM} beyond)"
            return text + ", nothing else of its hue gets through below it (at the other thresholds)"
        return text + f", {self.other} {f(self.other_edge)} (margin {f(other)})"


@dataclass(frozen=True)
class ColourEstimate:
    """The HSV box of one colour class."""

    colour: str
    prefix: str
    hue: tuple[int, int]
    min_saturation: int
    min_value: int
    thresholds: tuple[Threshold, ...]
    pixels: int

    def parameters(self) -> dict:
        return {f"{self.prefix}_hue": [int(self.hue[0]), int(self.hue[1])],
                f"{self.prefix}_min_saturation": int(self.min_saturation),
                f"{self.prefix}_min_value": int(self.min_value)}


@dataclass(frozen=True)
class BodyEstimate:
    max_value_ratio: float
    min_fraction: float
    thresholds: tuple[Threshold, ...]

    def parameters(self) -> dict:
        return {"body_max_value_ratio": round(float(self.max_value_ratio), 3),
                "body_min_fraction": round(float(self.min_fraction), 3)}


@dataclass
class Calibration:
    colours: list[ColourEstimate]
    body: BodyEstimate
    notes: list[str] = field(default_factory=list)
    cell_share: Threshold | None = None     # obstacle_min_fraction (None: no obstacle in the pictures)

    def parameters(self) -> dict:
        out = {}
        for c in self.colours:
            out.update(c.parameters())
        out.update(self.body.parameters())
        if self.cell_share is not None:
            out["obstacle_min_fraction"] = self.cell_share.value
        return out

    def report(self) -> str:
        lines = []
        for c in self.colours:
            lines.append(f"{c.colour} ({c.pixels} pixels): hue [{c.hue[0]}, {c.hue[1]}], saturation >= "
                         f"{c.min_saturation}, value >= {c.min_value}")
            lines += [f"    {t.describe(c.colour)}" for t in c.thresholds]
            if c.colour == "obstacle green" and self.cell_share is not None:
                lines.append(f"    {self.cell_share.describe('obstacle cell')}")
        b = self.body
        lines.append(f"robot body: at least {b.min_fraction:.3f} of the disc at most {b.max_value_ratio:.3f} of "
                     f"the floor's brightness beside it")
        lines += [f"    {t.describe('robot body')}" for t in b.thresholds]
        return "\n".join(lines)


# ------------------------------------------------------------------ samples
@dataclass
class _Samples:
    """Labelled HSV pixels of the pictures: (n, 3) uint8 per class, and the body check's measures."""

    hsv: dict[str, list[np.ndarray]] = field(default_factory=dict)
    robot_discs: list[np.ndarray] = field(default_factory=list)     # the robot's disc pixels / floor level
    floor_discs: list[np.ndarray] = field(default_factory=list)     # discs on the bare floor, the same
    objects: dict[str, list[str]] = field(default_factory=dict)     # colour -> unexplained objects seen

    def add(self, name: str, pixels: np.ndarray) -> None:
        self.hsv.setdefault(name, []).append(pixels.reshape(-1, 3))

    def get(self, name: str) -> np.ndarray:
        parts = self.hsv.get(name, [])
        return np.concatenate(parts) if parts else np.zeros((0, 3), np.uint8)


#: One picture of a known layout: the extractor of its camera (its corners), the BGR frame, the robot's
#: cell and the obstacle cells.
View = tuple[GridExtractor, np.ndarray, Cell, Iterable[Cell]]


def estimate(views: Sequence[View]) -> Calibration:
    """Thresholds from pictures of known layouts: one, or a few (other light, another layout), the
    thresholds then fitting them all. Where a marker is looked for comes from each view's extractor
    (its configured hue ranges, marker_separation_cells, the body's radius).

    Raises :class:`Refused` with the reason when a class is not where the layout says or two
    classes overlap; ValueError for cells outside the grid or a frame that does not fit its extractor.
    """
    if not views:
        raise ValueError("no picture to calibrate from")
    samples = _Samples()
    any_obstacles = False
    for extractor, frame, robot, obstacles in views:
        obstacles = sorted({(int(r), int(c)) for r, c in obstacles})
        robot = (int(robot[0]), int(robot[1]))
        _check_layout(extractor.spec, robot, obstacles)
        any_obstacles |= bool(obstacles)
        _sample(extractor, frame, robot, obstacles, samples)
    colours = []
    for colour, prefix in COLOURS.items():
        if colour == "obstacle green" and not any_obstacles:
            continue   # nothing green to see: obstacle green keeps its thresholds
        positives = samples.get(colour)
        # The robot's disc is left out of the obstacle count (extractor), so the body is no class for green.
        others = {k: samples.get(k) for k in ("floor", "robot body", *COLOURS)
                  if k != colour and not (colour == "obstacle green" and k == "robot body")}
        if colour != "obstacle green":   # green spill beside a box is no red or blue: every free cell counts
            others["floor"] = samples.get("floor all")
        colours.append(_colour_box(colour, prefix, positives, {k: v for k, v in others.items() if len(v)}))
    body = _body_thresholds(samples)
    notes = [note for objects in samples.objects.values() for note in objects]
    calibration = Calibration(colours, body, notes)
    if any_obstacles:
        calibration.cell_share = _cell_share_threshold(views, calibration.parameters())
    return calibration


def _cell_share_threshold(views: Sequence[View], values: dict) -> Threshold:
    """``obstacle_min_fraction`` half way between the least green share of an obstacle cell and the largest of a
    free cell (beside an obstacle too: a tall box seen at an angle spills into it), with the new colours."""
    occupied, free = (1.0, None), (0.0, None)
    for extractor, frame, robot, obstacles in views:
        reading = GridExtractor(replace(extractor.config, **{k: _as_setting(v) for k, v in values.items()}),
                                extractor.spec)
        detection = reading.extract(frame)
        shares = reading.cell_fractions(frame, detection.pose if detection else None)
        cells = {(int(r), int(c)) for r, c in obstacles}
        for r in range(shares.shape[0]):
            for c in range(shares.shape[1]):
                if (r, c) in cells and shares[r, c] < occupied[0]:
                    occupied = (float(shares[r, c]), (r, c))
                elif (r, c) not in cells and shares[r, c] > free[0]:
                    free = (float(shares[r, c]), (r, c))
    if not free[0] < occupied[0]:
        raise Refused(f"free cell {free[1]} is {100 * free[0]:.0f}% obstacle green, as much as obstacle cell "
                      f"{occupied[1]} ({100 * occupied[0]:.0f}%): no obstacle_min_fraction tells them apart (a tall "
                      f"box seen at a steep angle covers the cell behind it: lower the camera's tilt)")
    value = round((occupied[0] + free[0]) / 2, 3)
    return Threshold("obstacle_min_fraction", value, occupied[0], free[0], f"free cell {free[1]}", "{:.2f}")


def _as_setting(value):
    return tuple(value) if isinstance(value, list) else value


def _check_layout(spec: GridSpec, robot: Cell, obstacles: list[Cell]) -> None:
    for r, c in [tuple(robot), *obstacles]:
        if not (0 <= r < spec.rows and 0 <= c < spec.cols):
            raise ValueError(f"cell ({r}, {c}) is outside the {spec.rows}x{spec.cols} grid")
    if tuple(robot) in obstacles:
        raise ValueError(f"the robot's cell {tuple(robot)} is also given as an obstacle")


def _sample(extractor: GridExtractor, frame: np.ndarray, robot: Cell, obstacles: list[Cell],
            samples: _Samples) -> None:
    """Sort one frame's pixels into the classes."""
    cfg, spec = extractor.config, extractor.spec
    g, p = cfg.grid_pixels_per_cell, cfg.pose_pixels_per_cell
    grid = cv2.cvtColor(extractor.canonical_view(frame), cv2.COLOR_BGR2HSV)
    cells = grid.reshape(spec.rows, g, spec.cols, g, 3)
    obstacle_set = set(obstacles)
    near_obstacle = {(r + dr, c + dc) for r, c in obstacles for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
    near_robot = {(robot[0] + dr, robot[1] + dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
    free = [(r, c) for r in range(spec.rows) for c in range(spec.cols)
            if (r, c) not in obstacle_set and (r, c) not in near_robot]
    bare = [cell for cell in free if cell not in near_obstacle]
    if len(bare) < MIN_FLOOR_CELLS:
        raise Refused(f"only {len(bare)} free cells lie away from the obstacles and the robot (not beside either); "
                      f"at least {MIN_FLOOR_CELLS} are needed to see the floor: use fewer or closer obstacles")
    lo, hi = g // 4, g - g // 4      # the middle of a cell: a box's top or sides, whatever the camera's angle
    for r, c in obstacles:
        samples.add("obstacle green", cells[r, lo:hi, c, lo:hi])
    for r, c in bare:
        samples.add("floor", cells[r, :, c, :])
    _check_bare_floor(extractor, cells, bare)
    # The markers' floor: every free cell away from the robot (green spill is no red or blue),
    # less any red or blue object the layout does not explain.
    floor_all = np.concatenate([cells[r, :, c, :].reshape(-1, 3) for r, c in free])
    markers = _find_markers(extractor, frame, robot)
    for colour, (pixels, _) in markers.items():
        samples.add(colour, pixels)
    marked = _objects(extractor, grid, free, markers, samples)
    samples.add("floor all", floor_all[~marked] if marked is not None else floor_all)
    _sample_body(extractor, frame, markers, samples)
    _sample_floor_discs(extractor, frame, bare, samples)


def _check_bare_floor(extractor: GridExtractor, cells: np.ndarray, bare: list[Cell]) -> None:
    """A large green thing on the bare floor means the layout given is not the one in the picture."""
    cfg = extractor.config
    g = cfg.grid_pixels_per_cell
    green = ColourRange(cfg.obstacle_hue, max(cfg.obstacle_min_saturation // 2, 1), cfg.obstacle_min_value)
    for r, c in bare:
        share = np.count_nonzero(green.mask(np.ascontiguousarray(cells[r, :, c, :]))) / (g * g)
        if share >= max(OBJECT_MIN_CELLS, cfg.obstacle_min_fraction / 2):
            raise Refused(f"cell ({r}, {c}) is {100 * share:.0f}% green but is not among the obstacles given: "
                          f"give every obstacle cell (or clear that cell)")


def _window(extractor: GridExtractor, frame: np.ndarray, x0: float, y0: float, size_cells: float):
    """A square ``size_cells`` wide from cell coordinates (x0, y0), at the pose patch's scale, as the extractor's
    pose patch sees it (calibrated: on the marker plate's plane), in HSV; black beyond the frame."""
    p = extractor.config.pose_pixels_per_cell
    n = int(math.ceil(size_cells * p))
    bgr = cv2.warpPerspective(frame, extractor.geometry.patch_map(x0, y0, p, n), (n, n),
                              flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
                              borderValue=0)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)


def _prior(extractor: GridExtractor, colour: str) -> ColourRange:
    """The configured hue range of a marker, widened: where its pixels are looked for."""
    cfg = extractor.config
    lo, hi = getattr(cfg, f"{COLOURS[colour]}_hue")
    return ColourRange(((lo - PRIOR_HUE_SLACK) % HUE_MODULUS, (hi + PRIOR_HUE_SLACK) % HUE_MODULUS), 0, 0)


def _find_markers(extractor: GridExtractor, frame: np.ndarray, robot: Cell) -> dict:
    """The robot's red and blue markers near its cell: {colour: (HSV pixels, centre in cells)}.

    The markers are the saturated red and blue blobs (saturation above Otsu's split of the
    window: the grey floor and body below, colours above) a marker's distance apart, the pair
    nearest the cell's centre. Their pixels one in from the blob's edge are the class (the rim
    blends into the body)."""
    cfg = extractor.config
    p = cfg.pose_pixels_per_cell
    r, c = robot
    x0, y0 = c - WINDOW_CELLS, r - WINDOW_CELLS
    hsv = _window(extractor, frame, x0, y0, 1 + 2 * WINDOW_CELLS)
    split, _ = cv2.threshold(np.ascontiguousarray(hsv[:, :, 1]), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    min_px = cfg.marker_min_area_cells * p * p
    blobs = {}
    for colour in ("red marker", "blue marker"):
        mask = _prior(extractor, colour).mask(hsv) & (hsv[:, :, 1] > split).astype(np.uint8) * 255
        n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        found = [(i, (x0 + (centroids[i, 0] + 0.5) / p, y0 + (centroids[i, 1] + 0.5) / p))
                 for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_px]
        if not found:
            raise Refused(f"no {colour} found around the robot's cell ({r}, {c}) (no saturated blob of "
                          f"{COLOURS[colour]}_hue's colour, widened by {PRIOR_HUE_SLACK}, of at least "
                          f"marker_min_area_cells): is the robot in that cell, its markers in view?")
        blobs[colour] = (labels, found)
    lo, hi = cfg.marker_separation_cells
    best = None
    for i, front in blobs["red marker"][1]:
        for j, rear in blobs["blue marker"][1]:
            d = math.hypot(front[0] - rear[0], front[1] - rear[1])
            off = math.hypot((front[0] + rear[0]) / 2 - (c + 0.5), (front[1] + rear[1]) / 2 - (r + 0.5))
            if lo <= d <= hi and (best is None or off < best[0]):
                best = (off, i, front, j, rear)
    if best is None:
        raise Refused(f"no red and blue blob pair around the robot's cell ({r}, {c}) is marker_separation_cells "
                      f"[{lo:g}, {hi:g}] apart: is the robot in that cell, its markers in view?")
    _, i, front, j, rear = best
    kernel = np.ones((3, 3), np.uint8)
    out = {}
    for colour, k, centre in (("red marker", i, front), ("blue marker", j, rear)):
        blob = (blobs[colour][0] == k).astype(np.uint8)
        inner = cv2.erode(blob, kernel)
        out[colour] = (hsv[(inner if inner.any() else blob).astype(bool)], centre)
    return out


def _objects(extractor: GridExtractor, grid: np.ndarray, free: list[Cell], markers: dict,
             samples: _Samples) -> np.ndarray | None:
    """Red or blue objects on the free floor (a shoe): named, and their pixels marked so that the
    markers' floor leaves them out. Returns the mask over the free cells' pixels (in their order)."""
    cfg, spec = extractor.config, extractor.spec
    g = cfg.grid_pixels_per_cell
    cells_of = np.zeros((spec.rows * g, spec.cols * g), bool)
    for r, c in free:
        cells_of[r * g:(r + 1) * g, c * g:(c + 1) * g] = True
    marked = np.zeros(cells_of.shape, bool)
    for colour, (pixels, _) in markers.items():
        hue_lo, hue_hi = _hue_span(pixels[:, 0])
        s_edge = np.percentile(pixels[:, 1], 100 * CLASS_CUT)
        v_edge = np.percentile(pixels[:, 2], 100 * CLASS_CUT)
        like = ColourRange((hue_lo % HUE_MODULUS, hue_hi % HUE_MODULUS), int(s_edge // 2), int(v_edge // 2))
        mask = like.mask(grid) & (cells_of.astype(np.uint8) * 255)
        n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for k in range(1, n):
            area = stats[k, cv2.CC_STAT_AREA]
            if area < cfg.marker_min_area_cells * g * g:
                continue
            blob = cv2.dilate((labels == k).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            marked |= blob
            u, v = centroids[k]
            samples.objects.setdefault(colour, []).append(
                f"a {colour.split()[0]} object in cell ({int(v // g)}, {int(u // g)}) ({area / (g * g):.2f} square "
                f"cells) that the layout does not explain: left out of the {colour}'s thresholds (no threshold "
                f"keeps out what has the marker's colour; perception tells them apart by the pair and body checks)")
    if not marked.any():
        return None
    parts = [marked.reshape(spec.rows, g, spec.cols, g)[r, :, c, :].ravel() for r, c in free]
    return np.concatenate(parts)


def _sample_body(extractor: GridExtractor, frame: np.ndarray, markers: dict, samples: _Samples) -> None:
    """The robot's disc as the extractor's body check sees it, around the markers' midpoint."""
    cfg = extractor.config
    p = cfg.pose_pixels_per_cell
    (fx, fy), (rx, ry) = markers["red marker"][1], markers["blue marker"][1]
    cx, cy = (fx + rx) / 2, (fy + ry) / 2
    half = extractor._patch_half
    hsv = _window(extractor, frame, cx - half, cy - half, extractor._patch_px / p)
    hsv = hsv[:extractor._patch_px, :extractor._patch_px]
    values = hsv[:, :, 2].astype(np.float64)
    level = floor_level(hsv[:, :, 2], extractor._around_body, float(values.mean()))
    coloured = np.zeros(values.shape, np.uint8)
    for colour in ("red marker", "blue marker"):
        coloured |= _prior(extractor, colour).mask(hsv) & (hsv[:, :, 1] > 60).astype(np.uint8) * 255
    # The body's pixels a little away from the markers: the rim between them is a blend of both.
    rim = max(1, int(round(RIM_CELLS * p)))
    coloured = cv2.dilate(coloured, np.ones((2 * rim + 1, 2 * rim + 1), np.uint8)).astype(bool)
    disc = extractor._body_disc
    samples.add("robot body", hsv[disc & ~coloured])
    samples.robot_discs.append(values[disc] / level)


def _sample_floor_discs(extractor: GridExtractor, frame: np.ndarray, bare: list[Cell], samples: _Samples) -> None:
    """Body-check discs on the bare floor (free cells' centres and the middles of edges between two of
    them, so that the lines are in some): what the body check must not take for a body."""
    cfg = extractor.config
    p = cfg.pose_pixels_per_cell
    half = extractor._patch_half
    size = extractor._patch_px
    disc, around = extractor._body_disc, extractor._around_body
    bare_set = set(bare)
    centres = [(c + 0.5, r + 0.5) for r, c in bare]
    centres += [(c + 1.0, r + 0.5) for r, c in bare if (r, c + 1) in bare_set]
    centres += [(c + 0.5, r + 1.0) for r, c in bare if (r + 1, c) in bare_set]
    for x, y in centres:
        hsv = _window(extractor, frame, x - half, y - half, size / p)[:size, :size]
        values = hsv[:, :, 2].astype(np.float64)
        level = floor_level(hsv[:, :, 2], around, float(values.mean()))
        samples.floor_discs.append(values[disc] / level)


# ------------------------------------------------------------- the boxes
def _hue_span(hues: np.ndarray) -> tuple[int, int]:
    """A class's hue edges as (low, high) around its centre, high - low < 180; low may be negative."""
    centre = _hue_centre(hues)
    offsets = _offsets(hues, centre)
    lo = int(math.floor(np.percentile(offsets, 50 * CLASS_CUT)))
    hi = int(math.ceil(np.percentile(offsets, 100 - 50 * CLASS_CUT)))
    return centre + lo, centre + hi


def _hue_centre(hues: np.ndarray) -> int:
    """The hue a class centres on (circular): the peak of its smoothed histogram, refined by the median."""
    hist = np.bincount(hues.astype(np.int64) % HUE_MODULUS, minlength=HUE_MODULUS).astype(np.float64)
    smooth = sum(np.roll(hist, k) for k in range(-5, 6))
    peak = int(np.argmax(smooth))
    return int(round(peak + np.median(_offsets(hues, peak)))) % HUE_MODULUS


def _offsets(hues: np.ndarray, centre: int) -> np.ndarray:
    """Hues as signed distances from ``centre``, in [-90, 90)."""
    half = HUE_MODULUS // 2
    return (hues.astype(np.int64) - centre + half) % HUE_MODULUS - half


def _colour_box(colour: str, prefix: str, positives: np.ndarray, others: dict[str, np.ndarray]) -> ColourEstimate:
    if len(positives) < MIN_CLASS_PIXELS:
        raise Refused(f"only {len(positives)} pixels of {colour}: too few to estimate its thresholds")
    centre = _hue_centre(positives[:, 0])
    pos_off = _offsets(positives[:, 0], centre)
    own_lo = int(math.floor(np.percentile(pos_off, 100 * CLASS_CUT)))
    own_hi = int(math.ceil(np.percentile(pos_off, 100 * (1 - CLASS_CUT))))
    other_off = {k: _offsets(v[:, 0], centre) for k, v in others.items()}
    # Saturation and value first, for the widest hue range the class may get; then the hue range
    # between the classes that pass them (never wider, so what the first step kept out stays out).
    s, v, sv_thresholds = _saturation_value(colour, positives, others, other_off,
                                            (own_lo - HUE_ROOM, own_hi + HUE_ROOM))
    hue, hue_thresholds = _hue_bounds(colour, others, other_off, s, v, own_lo, own_hi)
    lo, hi = (centre + hue[0]) % HUE_MODULUS, (centre + hue[1]) % HUE_MODULUS
    hue_thresholds = tuple(
        Threshold(t.name, (centre + t.value) % HUE_MODULUS, (centre + t.own_edge) % HUE_MODULUS,
                  None if t.other_edge is None else (centre + t.other_edge) % HUE_MODULUS, t.other)
        for t in hue_thresholds)
    return ColourEstimate(colour, prefix, (int(lo), int(hi)), int(s), int(v), hue_thresholds + sv_thresholds,
                          len(positives))


def _in_hue(offsets: np.ndarray, hue: tuple[int, int]) -> np.ndarray:
    return (offsets >= hue[0]) & (offsets <= hue[1])


def _saturation_value(colour, positives, others, other_off, hue) -> tuple[int, int, tuple[Threshold, ...]]:
    """Least saturation and value together: the point where the smallest room factor is largest."""
    levels = np.arange(256)
    pos_count = _at_least(positives[:, 1], positives[:, 2])          # [s, v]: pixels with S >= s and V >= v
    n_pos = len(positives)
    s_edge = (pos_count >= (1 - CLASS_CUT) * n_pos).sum(axis=0) - 1   # per v: highest s keeping the class
    v_edge = (pos_count >= (1 - CLASS_CUT) * n_pos).sum(axis=1) - 1   # per s: highest v keeping the class
    leaks = {}
    for k, pixels in others.items():
        inside = _in_hue(other_off[k], hue)
        # as a share of the allowance: > 1 lets too many of this class through
        leaks[k] = _at_least(pixels[inside, 1], pixels[inside, 2]) / _allowance(len(pixels))
    worst = np.max(np.stack(list(leaks.values())), axis=0) if leaks else np.zeros((256, 256))
    let_in = worst > 1.0
    s_other = let_in.sum(axis=0)                     # per v: lowest s keeping the others out
    v_other = let_in.sum(axis=1)                     # per s: lowest v keeping the others out
    # Room in HSV units on each side of each threshold, at every (s, v); none of another class's
    # edge: room down to 0 (a threshold nothing else needs is put half way to 0).
    with np.errstate(invalid="ignore"):
        s_up = np.where(s_edge[None, :] >= 0, s_edge[None, :] - levels[:, None], -np.inf)
        v_up = np.where(v_edge[:, None] >= 0, v_edge[:, None] - levels[None, :], -np.inf)
    s_down = levels[:, None] - np.maximum(s_other - 1, 0)[None, :]
    v_down = levels[None, :] - np.maximum(v_other - 1, 0)[:, None]
    s_room, v_room = np.minimum(s_up, s_down), np.minimum(v_up, v_down)
    room = np.minimum(s_room, v_room)
    # The point with the most room on its tightest side; of those, the one with the most on each axis
    # (a threshold no other class needs then sits half way between its class's edge and 0).
    score = np.where(np.isfinite(room), room + 1e-3 * (s_room + v_room), -np.inf)
    s, v = np.unravel_index(int(np.argmax(score)), room.shape)
    if not room[s, v] > 0:
        raise Refused(_overlap(colour, positives, leaks))
    nearest_s = _nearest(leaks, int(s_other[v]) - 1, v)
    nearest_v = _nearest(leaks, s, int(v_other[s]) - 1)
    thresholds = (
        Threshold(f"{COLOURS[colour]}_min_saturation", int(s), int(s_edge[v]),
                  None if s_other[v] == 0 else int(s_other[v]) - 1, nearest_s),
        Threshold(f"{COLOURS[colour]}_min_value", int(v), int(v_edge[s]),
                  None if v_other[s] == 0 else int(v_other[s]) - 1, nearest_v),
    )
    return int(s), int(v), thresholds


def _allowance(n: int) -> float:
    """How many of another class's ``n`` pixels a threshold may let through."""
    return max(OTHER_LEAK * n, MIN_LEAK_PIXELS)


def _at_least(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """[a, b] = how many pixels have saturation >= a and value >= b."""
    hist = np.zeros((256, 256), np.float64)
    np.add.at(hist, (s.astype(np.int64), v.astype(np.int64)), 1.0)
    return hist[::-1, ::-1].cumsum(axis=0).cumsum(axis=1)[::-1, ::-1]


def _nearest(leaks: dict, s: int, v: int) -> str | None:
    """The class that lets the most through at (s, v): the one whose edge that is."""
    if s < 0 or v < 0 or not leaks:
        return None
    return max(leaks, key=lambda k: leaks[k][max(s, 0), max(v, 0)])


def _overlap(colour, positives, leaks) -> str:
    s_own = int(np.percentile(positives[:, 1], 100 * CLASS_CUT))
    v_own = int(np.percentile(positives[:, 2], 100 * CLASS_CUT))
    worst = max(leaks, key=lambda k: leaks[k][max(s_own, 1), max(v_own, 1)])
    return (f"{colour} and {worst} overlap: no least saturation and value keep {100 * (1 - CLASS_CUT):.0f}% of the "
            f"{colour}'s pixels and keep out all but {100 * OTHER_LEAK:.1f}% of the {worst}'s (the {colour}'s "
            f"pixels reach down to saturation {s_own} and value {v_own}, and {worst} pixels of its hue are as "
            f"saturated and as bright)")


def _hue_bounds(colour, others, other_off, s, v, own_lo, own_hi):
    """Each end of the hue range half way between the class's hue edge and the nearest other class's
    (of the pixels that pass least saturation ``s`` and value ``v``), at most HUE_ROOM beyond the class."""
    name = f"{COLOURS[colour]}_hue"
    bounds, thresholds = [], []
    for side, own in ((-1, own_lo), (1, own_hi)):
        nearest, edge = None, None
        for k, pixels in others.items():
            off = other_off[k][(pixels[:, 1] >= s) & (pixels[:, 2] >= v)]
            budget = _allowance(len(pixels)) - np.count_nonzero((off >= own_lo) & (off <= own_hi))
            beyond = np.sort(off[off * side > own * side] * side)   # distances past the class's edge, ascending
            if len(beyond) > budget:
                # the first hue from which the range would let too many of this class in
                at = int(beyond[max(int(math.floor(budget)), 0)]) * side
                if edge is None or at * side < edge * side:
                    nearest, edge = k, at
        if edge is not None and abs(edge - own) > 2 * HUE_ROOM:
            nearest, edge = None, None
        if edge is None:
            bound = own + side * HUE_ROOM
        else:
            bound = own + side * ((abs(edge - own) - 1) // 2)
        bounds.append(bound)
        thresholds.append(Threshold(f"{name} {'low' if side < 0 else 'high'}", bound, own, edge, nearest))
    return (bounds[0], bounds[1]), tuple(thresholds)


# ------------------------------------------------------------------ the body
RATIOS = np.round(np.arange(0.05, 1.0001, 0.005), 3)        # body_max_value_ratio candidates (0, 1]
FRACTIONS = np.round(np.arange(0.01, 1.0001, 0.005), 3)      # body_min_fraction candidates (0, 1]


def _body_thresholds(samples: _Samples) -> BodyEstimate:
    """``body_max_value_ratio`` and ``body_min_fraction`` together, as saturation and value are: the point
    where the smallest of four room factors is largest (the robot's dark share over the fraction, the
    fraction over the bare floor's, and how much brighter the body or darker the floor may get)."""
    robot = np.array([[np.mean(d <= r) for r in RATIOS] for d in samples.robot_discs]).min(axis=0)  # B(r)
    floor = np.array([[np.mean(d <= r) for r in RATIOS] for d in samples.floor_discs]).max(axis=0)  # F(r)
    body_room = robot[:, None] - FRACTIONS[None, :]                 # [r, f]: the robot's dark share above f
    floor_room = FRACTIONS[None, :] - floor[:, None]                # f above a bare floor disc's dark share
    dark_enough = robot[:, None] >= FRACTIONS[None, :]            # the robot passes at (r, f)
    floor_out = floor[:, None] < FRACTIONS[None, :]               # a bare floor disc fails at (r, f)
    # per f: the least ratio at which the robot still passes, the largest at which the floor still fails
    r_lo = np.where(dark_enough.any(axis=0), RATIOS[np.argmax(dark_enough, axis=0)], np.inf)
    r_hi = np.where(floor_out.any(axis=0), RATIOS[len(RATIOS) - 1 - np.argmax(floor_out[::-1], axis=0)], -np.inf)
    up = RATIOS[:, None] - r_lo[None, :]        # how much brighter the body may get
    down = r_hi[None, :] - RATIOS[:, None]      # how much darker the floor may get
    fraction_room, ratio_room = np.minimum(body_room, floor_room), np.minimum(up, down)
    room = np.where(dark_enough & floor_out, np.minimum(fraction_room, ratio_room), -np.inf)
    # of the points with the most room on their tightest side, the one with the most on each
    score = np.where(np.isfinite(room), room + 1e-3 * (fraction_room + ratio_room), -np.inf)
    i, j = np.unravel_index(int(np.argmax(score)), room.shape)
    if not room[i, j] > 0:
        best = int(np.argmax(robot - floor))
        raise Refused(f"the robot's body and the floor overlap: at no brightness ratio is the robot's disc darker than "
                      f"a disc on the bare floor by a margin (best at {RATIOS[best]:.2f} of the floor's brightness "
                      f"beside it: the robot's disc {100 * robot[best]:.0f}% dark, a bare floor disc "
                      f"{100 * floor[best]:.0f}%)")
    ratio, fraction = float(RATIOS[i]), float(FRACTIONS[j])
    return BodyEstimate(ratio, fraction, (
        Threshold("body_max_value_ratio", ratio, float(r_lo[j]), float(r_hi[j]), "bare floor", "{:.3f}"),
        Threshold("body_min_fraction", fraction, float(robot[i]), float(floor[i]), "bare floor disc", "{:.3f}"),
    ))
