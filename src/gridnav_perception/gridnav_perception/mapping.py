"""The mapper's core: the map and the pose of a robot that sees only through its own camera. Pure numpy.

No overhead view: the pose is **dead reckoning** from the moves the bridge executed
(``firebird/move``: the turn it made and the distance it drove), **corrected** after each look
from what the camera shows, then the look is **fused** into the map.

- **Pose**: ``x`` column, ``y`` row (cells), ``theta`` clockwise from north, as ``robot_pose``.
  A move turns by ``turn_rad`` and drives ``drive_cells`` along the new heading; the centre
  stays inside the arena (the border stops it ``wall_margin_cells`` from the edge).
- **Correction**: the look's labelled samples (free floor, a block or off the board, in the
  robot's frame) are laid on the arena from poses around the dead-reckoned one (config
  ``mapper.search_*``), and each pose is scored by how many samples contradict what is known
  there: off the arena is the border (occupied), a cell the map holds as free is floor, a
  known obstacle's footprint is a block, and a sample of the end line's tape (``TAPE``) lies
  on that line (the goal row's lower edge, within ``tape_tolerance_cells``): the tape fixes
  the distance to the goal and the heading, even on a map that knows nothing yet. The pose
  with the fewest contradictions (the
  smallest change among equals) is taken when it has ``min_gain`` fewer than the
  dead-reckoned one: the border, the tape, obstacles seen again and floor seen
  again pull the pose back; with nothing known in view, the pose stays as reckoned.
- **Map**: a cell is labelled by the sample nearest its centre (latest look wins); cells the
  robot stood on are free; the goal row holds no block (the arena's shape), so nothing seen there
  is taken for one. ``-1`` unknown, ``0`` free, ``100`` obstacle.

:meth:`Mapper.state` is the on-board state (gridnav_core.onboard, rows x cols x 4) that the
agent reads: the robot's cell, the goal row, the obstacles seen and ``unseen``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from gridnav_core import config as _config
from gridnav_core.gridworld import GridSpec, cell_size_m
from gridnav_core.onboard import OnboardLayout

from .onboard import FREE, OCCUPIED, TAPE, UNSEEN, LocalGrid

ONBOARD_FILE = "onboard.yaml"
ARENA_FILE = "arena.yaml"
UNKNOWN = -1


@dataclass(frozen=True)
class MapperSettings:
    search_cells: float
    search_step_cells: float
    search_deg: float
    search_step_deg: float
    min_gain: int
    tape_tolerance_cells: float
    tape_weight: int
    edge_margin_cells: float
    settle_s: float
    diagnostics_period_s: float
    log_throttle_s: float
    cell_size_m: float          # config/gridnav.yaml arena.cell_size_m
    obstacle_side_m: float      # config/arena.yaml
    wall_margin_cells: float = 0.5

    @classmethod
    def from_config(cls, cfg: Mapping | None = None, arena: Mapping | None = None, **overrides) -> "MapperSettings":
        cfg = _config.load(ONBOARD_FILE) if cfg is None else cfg
        arena = _config.load(ARENA_FILE) if arena is None else arena
        try:
            raw = dict(cfg["mapper"])
            scale = {"obstacle_side_m": float(arena["arena"]["obstacle_side_m"]), "cell_size_m": cell_size_m()}
        except (KeyError, TypeError, ValueError) as exc:
            raise _config.ConfigError(f"{ONBOARD_FILE} mapper or {ARENA_FILE} arena: bad or missing {exc}") from None
        raw.update(overrides)
        names = [f for f in cls.__dataclass_fields__ if f not in scale and f != "wall_margin_cells"]
        unknown = sorted(set(raw) - set(names) - {"wall_margin_cells"})
        missing = sorted(set(names) - set(raw))
        if unknown or missing:
            raise _config.ConfigError(f"{ONBOARD_FILE} mapper: unknown keys {unknown}, missing keys {missing}")
        for name in ("search_cells", "search_deg", "min_gain", "settle_s", "edge_margin_cells", "tape_tolerance_cells",
                     "tape_weight"):
            value = raw[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise _config.ConfigError(f"{ONBOARD_FILE} mapper.{name} must be a number >= 0, got {value!r}")
        for name in ("search_step_cells", "search_step_deg"):
            value = raw[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise _config.ConfigError(f"{ONBOARD_FILE} mapper.{name} must be a positive number, got {value!r}")
        return cls(**raw, **scale)


@dataclass
class Pose:
    x: float
    y: float
    theta: float    # clockwise from north, radians

    def error_to(self, truth: "Pose") -> tuple[float, float]:
        """(position error in cells, heading error in degrees) against ``truth``."""
        return (math.hypot(self.x - truth.x, self.y - truth.y),
                abs(math.degrees(math.remainder(self.theta - truth.theta, 2 * math.pi))))


@dataclass(frozen=True)
class Move:
    """One executed move as the bridge reports it on ``firebird/move``."""

    move: int
    action: int
    turn_rad: float       # clockwise
    drive_cells: float
    drive_s: float
    started: float        # s, ROS clock
    ended: float
    aborted: bool

    FIELDS = ("move", "action", "turn_rad", "drive_cells", "drive_s", "started", "ended", "aborted")

    @classmethod
    def from_json(cls, text: str) -> "Move":
        """A ``firebird/move`` message's data; ValueError with one sentence when it is not one."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError:
            raise ValueError("is not JSON") from None
        if not isinstance(data, dict):
            raise ValueError("is not a JSON object")
        missing = [k for k in cls.FIELDS if k not in data]
        if missing:
            raise ValueError(f"lacks {', '.join(missing)}")
        try:
            move = cls(int(data["move"]), int(data["action"]), float(data["turn_rad"]), float(data["drive_cells"]),
                       float(data["drive_s"]), float(data["started"]), float(data["ended"]), bool(data["aborted"]))
        except (TypeError, ValueError):
            raise ValueError("holds a field of the wrong type") from None
        if not all(math.isfinite(v) for v in (move.turn_rad, move.drive_cells, move.started, move.ended)):
            raise ValueError("holds a number that is not finite")
        return move

    def to_json(self) -> str:
        return json.dumps({k: getattr(self, k) for k in self.FIELDS})


def robot_frame(pose: Pose, wx: np.ndarray, wy: np.ndarray, cell_m: float) -> np.ndarray:
    """(N, 2) arena points (cells) in the robot's frame (x ahead, y left, metres)."""
    dx, dy = (np.asarray(wx) - pose.x) * cell_m, (np.asarray(wy) - pose.y) * cell_m
    s, c = math.sin(pose.theta), math.cos(pose.theta)
    return np.column_stack([dx * s - dy * c, -(dx * c + dy * s)])


def arena_points(x: float, y: float, theta, samples: np.ndarray, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame samples (K, 2 metres) laid on the arena from pose(s): ``theta`` a number or (T, 1) array."""
    a, l = samples[:, 0] / cell_m, samples[:, 1] / cell_m
    s, c = np.sin(theta), np.cos(theta)
    return x + a * s - l * c, y - a * c - l * s


class Mapper:
    """The map and pose of one robot; ``start`` for each episode, then moves and looks."""

    def __init__(self, spec: GridSpec, settings: MapperSettings, grid: LocalGrid):
        self.spec, self.s, self.grid = spec, settings, grid
        self.layout = OnboardLayout(spec)
        self.samples = grid.points()
        self.pose: Pose | None = None
        self.known = np.full((spec.rows, spec.cols), UNKNOWN, dtype=np.int8)
        self.seen = np.zeros((spec.rows, spec.cols), dtype=bool)
        self.looks = self.corrections = 0
        self.last_correction = (0.0, 0.0, 0.0)
        cols, rows = spec.cols, spec.rows
        self._centres = np.array([(c + 0.5, r + 0.5) for r in range(rows) for c in range(cols)])
        step, span = settings.search_step_cells, settings.search_cells
        n = int(round(span / step))
        offs = np.arange(-n, n + 1) * step
        dx, dy = np.meshgrid(offs, offs)
        self._offsets = np.column_stack([dx.ravel(), dy.ravel()])
        m = int(round(settings.search_deg / settings.search_step_deg))
        self._turns = np.radians(np.arange(-m, m + 1) * settings.search_step_deg)

    # ------------------------------------------------------------------ episodes and moves
    def start(self, pose: Pose) -> None:
        """A new episode: the robot put down at ``pose``; nothing known but where it stands."""
        self.pose = Pose(float(pose.x), float(pose.y), float(pose.theta))
        self.known[:] = UNKNOWN
        self.seen[:] = False
        self._stand()

    def apply_move(self, move: Move) -> None:
        """Dead reckoning: turn, then drive along the new heading (the border stops the centre)."""
        if self.pose is None:
            return
        theta = math.remainder(self.pose.theta + move.turn_rad, 2 * math.pi)
        x = self.pose.x + move.drive_cells * math.sin(theta)
        y = self.pose.y - move.drive_cells * math.cos(theta)
        self.pose = self._inside(Pose(x, y, theta))
        self._stand()

    def _inside(self, p: Pose) -> Pose:
        m = self.s.wall_margin_cells
        return Pose(min(max(p.x, m), self.spec.cols - m), min(max(p.y, m), self.spec.rows - m), p.theta)

    def cell(self) -> tuple[int, int] | None:
        if self.pose is None:
            return None
        return (min(max(int(math.floor(self.pose.y)), 0), self.spec.rows - 1),
                min(max(int(math.floor(self.pose.x)), 0), self.spec.cols - 1))

    def _stand(self) -> None:
        r, c = self.cell()
        if self.known[r, c] != OCCUPIED:   # driven onto an obstacle: the collision stays in view
            self.known[r, c] = FREE
        self.seen[r, c] = True

    # ------------------------------------------------------------------ looks
    def look(self, labels: np.ndarray, correct: bool = True) -> tuple[float, float, float]:
        """Correct the pose from one observation, then fuse it; the correction (dx, dy cells, dtheta rad)."""
        if self.pose is None:
            raise ValueError("no pose yet: the mapper starts from an initial pose")
        labels = np.asarray(labels)
        if labels.shape != (len(self.samples),):
            raise ValueError(f"an observation of {labels.shape[0] if labels.ndim else 0} samples; this grid has "
                             f"{len(self.samples)}")
        self.looks += 1
        dx = dy = dt = 0.0
        if correct:
            dx, dy, dt = self._best_offset(labels)
            if (dx, dy, dt) != (0.0, 0.0, 0.0):
                self.corrections += 1
                self.pose = self._inside(Pose(self.pose.x + dx, self.pose.y + dy,
                                              math.remainder(self.pose.theta + dt, 2 * math.pi)))
        self.last_correction = (dx, dy, dt)
        self._fuse(labels)
        self._stand()
        return dx, dy, dt

    def _expected(self, wx: np.ndarray, wy: np.ndarray) -> np.ndarray:
        """What the map says each arena point shows: OCCUPIED, FREE, or UNSEEN (nothing known there)."""
        rows, cols = self.spec.rows, self.spec.cols
        out = np.full(wx.shape, UNSEEN, dtype=np.int8)
        outside = (wx < 0) | (wx >= cols) | (wy < 0) | (wy >= rows)
        out[outside] = OCCUPIED
        inside = ~outside
        e = self.s.edge_margin_cells
        near_edge = (wx > -e) & (wx < e) | (wx > cols - e) & (wx < cols + e) | \
            (wy > -e) & (wy < e) | (wy > rows - e) & (wy < rows + e)
        r = np.clip(np.floor(wy).astype(np.int64), 0, rows - 1)
        c = np.clip(np.floor(wx).astype(np.int64), 0, cols - 1)
        k = self.known[r, c]
        out[inside & (k == FREE)] = FREE
        half = self.s.obstacle_side_m / self.s.cell_size_m / 2
        on_block = (np.abs(wx - c - 0.5) <= half) & (np.abs(wy - r - 0.5) <= half)
        out[inside & (k == OCCUPIED) & on_block] = OCCUPIED
        out[near_edge] = UNSEEN
        return out

    def _best_offset(self, labels: np.ndarray) -> tuple[float, float, float]:
        have = labels != UNSEEN
        if not have.any():
            return 0.0, 0.0, 0.0
        samples, lab = self.samples[have], labels[have]
        p, m = self.pose, self.s.cell_size_m
        thetas = p.theta + self._turns[:, None, None]                        # (T, 1, 1)
        wx, wy = arena_points(p.x, p.y, thetas, samples, m)                  # (T, 1, K)
        wx = wx + self._offsets[None, :, 0:1]                                # (T, O, K)
        wy = wy + self._offsets[None, :, 1:2]
        tape = lab == TAPE
        exp = self._expected(wx[:, :, ~tape], wy[:, :, ~tape])
        # Disagreements only: counting agreements would pull the pose towards whatever is known
        # (more samples on known cells), whether it fits or not.
        wrong = ((exp != UNSEEN) & (exp != lab[~tape])).sum(axis=2)          # (T, O)
        if tape.any():
            tx, ty = wx[:, :, tape], wy[:, :, tape]
            on_line = (np.abs(ty - (self.spec.goal_row + 1)) <= self.s.tape_tolerance_cells) & \
                (tx >= 0) & (tx <= self.spec.cols)
            wrong = wrong + self.s.tape_weight * (~on_line).sum(axis=2)
        t0 = int(np.flatnonzero(self._turns == 0)[0])
        o0 = int(np.flatnonzero((self._offsets == 0).all(axis=1))[0])
        base, best = wrong[t0, o0], wrong.min()
        if base - best < self.s.min_gain:
            return 0.0, 0.0, 0.0
        score = -wrong
        best = -best
        # among the best, the smallest change
        ti, oi = np.nonzero(score == best)
        size = np.hypot(*self._offsets[oi].T) + np.abs(self._turns[ti])
        j = int(np.argmin(size))
        return float(self._offsets[oi[j], 0]), float(self._offsets[oi[j], 1]), float(self._turns[ti[j]])

    def _fuse(self, labels: np.ndarray) -> None:
        local = robot_frame(self.pose, self._centres[:, 0], self._centres[:, 1], self.s.cell_size_m)
        idx = self.grid.index(local)
        lab = np.where(idx >= 0, labels[np.maximum(idx, 0)], UNSEEN)
        lab = np.where(lab == TAPE, FREE, lab)   # the tape lies on free floor
        # No block stands on the goal row (the arena's shape, as its border): something seen there is
        # a misplaced look (the border or the end line's tape under a pose that is off), not a block.
        goal = slice(self.spec.goal_row * self.spec.cols, (self.spec.goal_row + 1) * self.spec.cols)
        lab[goal] = np.where(lab[goal] == OCCUPIED, UNSEEN, lab[goal])
        flat_known, flat_seen = self.known.reshape(-1), self.seen.reshape(-1)
        have = lab != UNSEEN
        flat_known[have] = lab[have]
        flat_seen[have] = True

    # ------------------------------------------------------------------ what it tells
    def state(self) -> np.ndarray:
        """The on-board state (rows * cols * 4,) uint8."""
        obstacles = [(int(r), int(c)) for r, c in zip(*np.nonzero(self.known == OCCUPIED))]
        seen = [(int(r), int(c)) for r, c in zip(*np.nonzero(self.seen))]
        return self.layout.encode(self.cell(), obstacles, seen, dtype=np.uint8)

    def occupancy(self) -> list[int]:
        """nav_msgs/OccupancyGrid data in frame 'arena' (map row i = grid row rows - 1 - i, as viz/occupancy)."""
        return [int(v) for v in self.known[::-1].reshape(-1)]
