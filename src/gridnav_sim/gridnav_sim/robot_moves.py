"""Moves as the physical robot ends them, for N games at once: a cheap abstraction of the physical arena model.

Pure numpy, no ROS. The grid world moves the agent from cell centre to cell centre. The robot
of the physical arena model (:mod:`gridnav_sim.physical`) does not: the bridge turns it from the
heading perception reads, a turn over- or undershoots or is skipped when it is short, a drive
falls short and curves with the motors' mismatch, and the round footprint touches a block
beside its path. :class:`RobotMoves` keeps, for each game, the robot's true position and
heading in cell coordinates and moves it as one bridge (``aim`` of config/firebird.yaml) and
the robot would, by the numbers measured from the physical model for that bridge
(:class:`MoveModel`, config/robot_moves.yaml, ``ros2 run gridnav_bringup measure_moves``):

- **the bridge**: it reads the pose with perception's error; ``heading`` turns to the action's
  heading and drives the move's length (1, 1.41 cells), ``cell_centre`` turns and drives to
  the centre of the action's cell from the position read. Its turn is timed on its 10 ms grid
  (``turn_step_deg`` at the time scale measured) and skipped below ``min_turn_deg``; its drive
  on the same grid (``drive_step_cells``);
- **the robot**: a turn of ``turn_gain * angle - turn_loss_deg`` plus noise; a drive of
  ``drive_gain * distance - drive_loss_cells`` plus noise that curves at a rate drawn per
  episode (the motors' mismatch); a person's placement error at the start;
- **the rules** of the physical world (config/arena.yaml): a collision is the footprint
  touching a block along the drive (a diagonal past a corner, a side after drift), the goal
  is the centre crossing the end line, the wall stops the footprint.

What the agent sees is the cell that holds the robot's centre, so a move may end off-centre,
one cell aside, or short in the cell it started from, with the frequencies the physical model
shows (``measure_moves`` compares them). A move whose destination lies outside the arena is
the grid world's bump (its reward), the robot pressed against the wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Mapping, NamedTuple

import numpy as np

from gridnav_core import config as _config
from gridnav_core.gridworld import GridSpec

MOVES_FILE = "robot_moves.yaml"
AIMS = ("heading", "cell_centre")
GOAL_LINE = 1.0   # y of the end line: the lower edge of row 0
_TINY = 1e-12


@dataclass(frozen=True)
class MoveModel:
    """How one bridge's moves end on the physical robot (one ``bridges`` entry of config/robot_moves.yaml)."""

    aim: str                         #: heading | cell_centre: the bridge's aim
    seen_position_sd_cells: float    #: perception's error on the position the bridge reads
    seen_heading_sd_deg: float       #: perception's error on the heading
    turn_step_deg: float             #: the bridge's turn resolution (its 10 ms timer at the time scale measured)
    min_turn_deg: float              #: turns shorter than this are skipped (its min_turn_time)
    turn_gain: float                 #: a turn of a commanded A degrees turns turn_gain * A - turn_loss_deg ...
    turn_loss_deg: float             #: ... (slip, and the wheels' spin-up being slower than their braking)
    turn_sd_deg: float               #: ... plus noise of this sd (turn gain, timing jitter)
    drive_step_cells: float          #: the bridge's drive resolution
    drive_gain: float                #: a drive of D cells covers drive_gain * D - drive_loss_cells ...
    drive_loss_cells: float
    drive_sd_cells: float            #: ... plus noise of this sd
    curvature_sd_deg_per_cell: float  #: sd over episodes of the heading change per cell driven (motor mismatch)
    placement_sd_cells: float        #: a person putting the robot on its start: position ...
    placement_heading_sd_deg: float  #: ... and heading
    footprint_radius_cells: float    #: the robot's disc (config/arena.yaml)
    obstacle_side_cells: float       #: a block, centred in its cell (config/arena.yaml)

    def __post_init__(self):
        if self.aim not in AIMS:
            raise _config.ConfigError(f"{MOVES_FILE}: aim must be one of {', '.join(AIMS)}, got {self.aim!r}")
        for f in fields(self):
            if f.name == "aim":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise _config.ConfigError(f"{MOVES_FILE}: {f.name} must be a number >= 0, got {value!r}")
        if not 0 < self.footprint_radius_cells < 0.5 or not 0 < self.obstacle_side_cells <= 1:
            raise _config.ConfigError(f"{MOVES_FILE}: the footprint and the blocks must fit in a cell")
        if self.turn_step_deg <= 0 or self.drive_step_cells <= 0:
            raise _config.ConfigError(f"{MOVES_FILE}: turn_step_deg and drive_step_cells must be positive")

    @classmethod
    def from_mapping(cls, data: Mapping, where: str = MOVES_FILE) -> "MoveModel":
        names = [f.name for f in fields(cls)]
        if not isinstance(data, Mapping):
            raise _config.ConfigError(f"{where} must be a mapping")
        unknown, missing = sorted(set(data) - set(names)), sorted(set(names) - set(data))
        if unknown or missing:
            raise _config.ConfigError(f"{where}: unknown keys {unknown}, missing keys {missing}")
        return cls(**{n: data[n] for n in names})

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def bridges() -> list[str]:
    """The bridges config/robot_moves.yaml has measured moves for."""
    return sorted((_config.load(MOVES_FILE).get("bridges") or {}))


def load_moves(bridge: str) -> MoveModel:
    """The measured :class:`MoveModel` of ``bridge`` (config/robot_moves.yaml), or a ConfigError naming it."""
    entries = _config.load(MOVES_FILE).get("bridges") or {}
    if bridge not in entries:
        raise _config.ConfigError(f"{MOVES_FILE} has no moves of bridge {bridge!r}; measured: "
                                  f"{', '.join(sorted(entries)) or 'none'} (ros2 run gridnav_bringup measure_moves)")
    entry = entries[bridge]
    if not isinstance(entry, Mapping) or "model" not in entry:
        raise _config.ConfigError(f"{MOVES_FILE}: bridges.{bridge} needs a model")
    return MoveModel.from_mapping(entry["model"], f"{MOVES_FILE} bridges.{bridge}.model")


class MoveResult(NamedTuple):
    """What one batch of moves did (one row per game)."""

    cell: np.ndarray        # (N,) the cell shown after the move: the one holding the centre (the block hit, after a collision)
    collision: np.ndarray   # (N,) bool: the footprint touched a block
    success: np.ndarray     # (N,) bool: the centre crossed the end line first
    bumped: np.ndarray      # (N,) bool: the action led outside the arena (the grid world's bump)


class RobotMoves:
    """The robot's true pose in each of ``n`` games, moved by :class:`MoveModel` (see the module)."""

    def __init__(self, spec: GridSpec, model: MoveModel, n: int, seed=None):
        self.spec, self.model, self.n = spec, model, n
        self.rng = np.random.default_rng(seed)
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.heading = np.zeros(n)
        self.curvature = np.zeros(n)     # rad per cell driven, this episode's robot
        m = model
        self._deltas = spec.deltas.astype(float)
        self._action_heading = np.array([spec.heading_radians(a) for a in range(spec.n_actions)])
        self._length = spec.move_costs.astype(float)
        self._turn_step, self._min_turn = math.radians(m.turn_step_deg), math.radians(m.min_turn_deg)
        self._turn_loss, self._turn_sd = math.radians(m.turn_loss_deg), math.radians(m.turn_sd_deg)
        self._radius = m.footprint_radius_cells
        inset = (1.0 - m.obstacle_side_cells) / 2.0
        # The 5x5 cells around the start cell hold every block a move's footprint can reach.
        near = np.arange(-2, 3)
        self._near_r, self._near_c = (a.ravel() for a in np.meshgrid(near, near, indexing="ij"))
        self._inset = inset

    # ----------------------------------------------------------------- episodes
    def place(self, rows: np.ndarray, cells: np.ndarray) -> None:
        """Put the robots of games ``rows`` on the centres of ``cells`` (indices), facing north."""
        rows = np.asarray(rows)
        k, m = len(rows), self.model
        r, c = np.divmod(np.asarray(cells), self.spec.cols)
        self.x[rows] = c + 0.5 + m.placement_sd_cells * self.rng.standard_normal(k)
        self.y[rows] = r + 0.5 + m.placement_sd_cells * self.rng.standard_normal(k)
        self.heading[rows] = math.radians(m.placement_heading_sd_deg) * self.rng.standard_normal(k)
        self.curvature[rows] = math.radians(m.curvature_sd_deg_per_cell) * self.rng.standard_normal(k)

    def cells(self) -> np.ndarray:
        """The cell index holding each robot's centre."""
        spec = self.spec
        r = np.clip(np.floor(self.y), 0, spec.rows - 1).astype(np.int64)
        c = np.clip(np.floor(self.x), 0, spec.cols - 1).astype(np.int64)
        return r * spec.cols + c

    # -------------------------------------------------------------------- moves
    def move(self, actions: np.ndarray, obstacle_mask: np.ndarray, active: np.ndarray | None = None) -> MoveResult:
        """Play one action in every game (``active``: only those; the others stay as they are)."""
        spec, m, rng, n = self.spec, self.model, self.rng, self.n
        actions = np.asarray(actions)
        active = np.ones(n, bool) if active is None else np.asarray(active, bool)
        start_cell = self.cells()
        r0, c0 = np.divmod(start_cell, spec.cols)
        dr, dc = self._deltas[actions, 0], self._deltas[actions, 1]
        bumped = ~((r0 + dr >= 0) & (r0 + dr < spec.rows) & (c0 + dc >= 0) & (c0 + dc < spec.cols))

        # The bridge: the pose perception reads, the turn and the drive it plans.
        sx = self.x + m.seen_position_sd_cells * rng.standard_normal(n)
        sy = self.y + m.seen_position_sd_cells * rng.standard_normal(n)
        sh = self.heading + math.radians(m.seen_heading_sd_deg) * rng.standard_normal(n)
        if m.aim == "heading":
            aim, distance = self._action_heading[actions], self._length[actions]
        else:
            tx = np.clip(np.floor(sx), 0, spec.cols - 1) + 0.5 + dc
            ty = np.clip(np.floor(sy), 0, spec.rows - 1) + 0.5 + dr
            aim, distance = np.arctan2(tx - sx, sy - ty), np.hypot(tx - sx, ty - sy)
        angle = np.remainder(aim - sh + math.pi, 2 * math.pi) - math.pi
        planned = np.round(np.abs(angle) / self._turn_step) * self._turn_step
        planned = np.where((planned > 0) & (planned >= self._min_turn - 1e-9), planned, 0.0)
        # The robot: the turn it makes, the drive, the curve.
        turn = np.where(planned > 0, np.sign(angle) * np.maximum(m.turn_gain * planned - self._turn_loss, 0.0)
                        + self._turn_sd * rng.standard_normal(n), 0.0)
        h1 = self.heading + turn
        planned_d = np.round(distance / m.drive_step_cells) * m.drive_step_cells
        drive = np.maximum(m.drive_gain * planned_d - m.drive_loss_cells + m.drive_sd_cells * rng.standard_normal(n),
                           0.0)
        bend = self.curvature * drive
        mid = h1 + bend / 2
        x0, y0 = self.x, self.y
        x1, y1 = x0 + drive * np.sin(mid), y0 - drive * np.cos(mid)
        # The wall stops the footprint; the robot slides along it.
        rad = self._radius
        x1 = np.clip(x1, rad, spec.cols - rad)
        y1 = np.minimum(y1, spec.rows - rad)
        # The end line ends the move where the centre crosses it.
        success = y1 < GOAL_LINE
        cut = np.where(success, (y0 - GOAL_LINE) / np.maximum(y0 - y1, _TINY), 1.0)
        ex, ey = x0 + cut * (x1 - x0), y0 + cut * (y1 - y0)
        collision, hit = self._touch(x0, y0, ex, ey, r0, c0, obstacle_mask)
        success &= ~collision
        collision &= active
        success &= active
        # Where the robots are now (a collided one stays where it is: its episode is over).
        moved = active & ~collision
        self.x = np.where(moved, np.where(success, ex, x1), self.x)
        self.y = np.where(moved, np.where(success, np.minimum(ey, GOAL_LINE - 1e-6), y1), self.y)
        self.heading = np.where(active, np.where(collision, h1, h1 + bend), self.heading)
        shown = np.where(collision, hit, self.cells())
        return MoveResult(shown, collision, success, bumped & active)

    def _touch(self, ax, ay, bx, by, r0, c0, obstacle_mask) -> tuple[np.ndarray, np.ndarray]:
        """Does the footprint, swept from (ax, ay) to (bx, by), touch a block? And which (cell index)."""
        spec, rad, inset = self.spec, self._radius, self._inset
        rows, cols = r0[:, None] + self._near_r[None, :], c0[:, None] + self._near_c[None, :]
        inside = (rows >= 0) & (rows < spec.rows) & (cols >= 0) & (cols < spec.cols)
        index = np.where(inside, rows * spec.cols + cols, 0)
        block = inside & np.take_along_axis(obstacle_mask, index, axis=1)
        game, near = np.nonzero(block)   # only the (game, block) pairs there are
        touched, hit = np.zeros(self.n, bool), np.zeros(self.n, np.int64)
        if not len(game):
            return touched, hit
        r, c = rows[game, near], cols[game, near]
        X0, Y0, X1, Y1 = c + inset, r + inset, c + 1 - inset, r + 1 - inset
        ax, ay, bx, by = ax[game], ay[game], bx[game], by[game]
        # The disc touches the block when the segment enters the block grown by the radius: its
        # two cross-shaped rectangles, or a disc around one of its corners.
        t = np.minimum(_enters(ax, ay, bx, by, X0 - rad, Y0, X1 + rad, Y1),
                       _enters(ax, ay, bx, by, X0, Y0 - rad, X1, Y1 + rad))
        for cx, cy in ((X0, Y0), (X1, Y0), (X0, Y1), (X1, Y1)):
            t = np.minimum(t, _enters_disc(ax, ay, bx, by, cx, cy, rad))
        first = np.full(self.n, np.inf)
        np.minimum.at(first, game, t)
        touched = np.isfinite(first)
        # The block touched first (ties: any of them).
        is_first = np.isfinite(t) & (t == first[game])
        hit[game[is_first]] = index[game[is_first], near[is_first]]
        return touched, hit


def _enters(ax, ay, bx, by, x0, y0, x1, y1) -> np.ndarray:
    """Where (0..1) the segment first enters the rectangle; inf if it never does (slab clipping)."""
    dx, dy = bx - ax, by - ay
    dx = np.where(np.abs(dx) < _TINY, _TINY, dx)
    dy = np.where(np.abs(dy) < _TINY, _TINY, dy)
    tx0, tx1 = (x0 - ax) / dx, (x1 - ax) / dx
    ty0, ty1 = (y0 - ay) / dy, (y1 - ay) / dy
    lo = np.maximum.reduce([np.minimum(tx0, tx1), np.minimum(ty0, ty1), np.zeros_like(tx0)])
    hi = np.minimum.reduce([np.maximum(tx0, tx1), np.maximum(ty0, ty1), np.ones_like(tx0)])
    return np.where(lo <= hi, lo, np.inf)


def _enters_disc(ax, ay, bx, by, cx, cy, radius) -> np.ndarray:
    """Where (0..1) the segment first comes within ``radius`` of (cx, cy); inf if never."""
    dx, dy = bx - ax, by - ay
    fx, fy = ax - cx, ay - cy
    a = np.maximum(dx * dx + dy * dy, _TINY)
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - radius * radius
    disc = b * b - a * c
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    t = np.where(c <= 0, 0.0, t)   # starts inside
    return np.where((disc >= 0) & (t <= 1) & (t >= 0) | (c <= 0), t, np.inf)
