"""The sim's arenas: one interface for both of its modes, so the sim node does not branch.

Pure Python + numpy, no ROS. An arena holds one episode at a time:
``start()`` puts the robot on its start cell, the mode's input moves it
(:meth:`GridArena.act` an action; ``ContinuousArena.command`` a motor
command), ``advance(t)`` moves the world on to time ``t`` and says what
finished (:class:`Advance`: moves, and the :class:`EpisodeRecord` of an
episode that ended), and ``shown_pose()`` / ``shown_state()`` are what the
camera sees.

- :class:`GridArena` (the sim's ``direct`` mode) moves by the grid world's
  rules exactly (:meth:`GridSpec.transition`), drawn as an animation between
  cell centres.
- :class:`gridnav_sim.physical.arena.ContinuousArena` (``serial`` mode) is the
  robot model of :mod:`gridnav_sim.physical` moved by the motor bytes that
  reach it, in the ``grid`` world (ideal) or the ``physical`` one.

Coordinates: x along columns, y along rows, cell units; headings clockwise
from north (towards row 0) in radians.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Iterable, NamedTuple

import numpy as np

from gridnav_core.gridworld import Cell, GridSpec
from gridnav_core.interfaces import ABORTED

OUTCOMES = ("success", "collision", "timeout")
WORLDS = ("grid", "physical")   # config/arena.yaml's sets: the ideal robot and camera, and the real-world model


class Pose(NamedTuple):
    x: float        # cells, along the columns
    y: float        # cells, along the rows
    heading: float  # radians clockwise from north, in [0, 2 pi)


def normalize(heading: float) -> float:
    """A heading in [0, 2 pi)."""
    value = math.fmod(heading, 2.0 * math.pi)
    if value < 0:
        value += 2.0 * math.pi
    return 0.0 if value >= 2.0 * math.pi else value


def cell_of(x: float, y: float, eps: float = 0.0) -> Cell | None:
    """The cell whose interior holds (x, y) by more than ``eps``; None on a border (within eps)."""
    c, r = math.floor(x), math.floor(y)
    if min(x - c, c + 1 - x, y - r, r + 1 - y) <= eps:
        return None
    return r, c



class Advance(NamedTuple):
    """What one :meth:`Arena.advance` finished: moves (direct mode counts them) and an episode."""

    moves: int
    record: "EpisodeRecord | None"


NOTHING = Advance(0, None)


# ------------------------------------------------------------------- the record
@dataclass
class EpisodeRecord:
    """One finished episode, as the sim node publishes it on /sim/episode (JSON)."""

    episode: int                      # 1, 2, ... since the node started
    outcome: str                      # success | collision | timeout | aborted (a fault; never scored)
    moves: int                        # actions played (forward drives in serial mode)
    cost: float                       # eq. 6 length of the moves: 1 straight, 1.41 diagonal, bumps included
    optimal_cost: float               # the planner's cost from the start
    bumps: int                        # moves that met the wall
    path_length_cells: float          # distance the robot's centre travelled
    start: list[int]                  # [row, col]
    obstacles: list[list[int]]
    final_cell: list[int] | None      # the cell shown at the end (an obstacle's after a collision)
    final_pose: list[float]           # shown x, y (cells), heading (rad)
    contact: list[float] | None = None  # where the robot touched the obstacle (x, y cells), collisions only
    hit: list[int] | None = None      # the obstacle cell hit, collisions only
    duration_s: float = 0.0           # wall-clock seconds from the start to the end
    path: list[list[float]] = field(default_factory=list)   # [x, y] of the centre: the start, each stop, the end
    # Serial mode: the motor command in force when a collision touched (forward, back: driving;
    # left, right: turning; stop: braking), and every command as it reached the motors:
    # [name, model seconds since the start, x, y, heading].
    command_at_contact: str | None = None
    commands: list[list] = field(default_factory=list)
    world: str = ""
    mode: str = ""
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        out = asdict(self)
        out.update(out.pop("extra"))
        return out


class Arena:
    """Bookkeeping both arenas share, and the interface the sim node uses."""

    def __init__(self, spec: GridSpec):
        self.spec = spec
        self.episode = 0
        self.start_cell: Cell | None = None
        self.obstacles: frozenset[Cell] = frozenset()
        self.optimal_cost = math.nan
        self.moves = 0
        self.cost = 0.0
        self.bumps = 0
        self.started_at = 0.0
        self.done = True
        self.outcome: str | None = None
        self.record: EpisodeRecord | None = None

    def _begin(self, t: float, episode: int, start: Cell, obstacles: Iterable[Cell], optimal_cost: float) -> None:
        start, obs = self.spec.check_layout(start, obstacles)
        self.episode, self.start_cell, self.obstacles = episode, start, frozenset(obs)
        self.optimal_cost = float(optimal_cost)
        self.moves, self.cost, self.bumps = 0, 0.0, 0
        self.started_at, self.done, self.outcome, self.record = t, False, None, None
        self.trace: list[list[float]] = [[start[1] + 0.5, start[0] + 0.5]]

    def _trace(self, pose: Pose) -> None:
        """Keep a point of the path (a turn, a stop, the end), for the episode's picture."""
        point = [round(pose.x, 3), round(pose.y, 3)]
        if not self.trace or self.trace[-1] != point:
            self.trace.append(point)

    def _finish(self, t: float, outcome: str, pose: Pose, path_length: float, **more) -> EpisodeRecord:
        self.done, self.outcome = True, outcome
        self._trace(pose)
        cell = cell_of(pose.x, pose.y)
        self.record = EpisodeRecord(
            episode=self.episode, outcome=outcome, moves=self.moves, cost=round(self.cost, 6),
            optimal_cost=self.optimal_cost, bumps=self.bumps, path_length_cells=round(path_length, 6),
            start=list(self.start_cell), obstacles=sorted([list(o) for o in self.obstacles]),
            final_cell=list(cell) if cell else None,
            final_pose=[round(pose.x, 6), round(pose.y, 6), round(pose.heading, 6)],
            duration_s=round(t - self.started_at, 3), path=list(self.trace), **more)
        return self.record

    def state(self, pose: Pose, dtype=np.uint8) -> np.ndarray:
        """The 240-bit state of what is shown: agent bit in the cell holding the shown centre."""
        r = min(max(math.floor(pose.y), 0), self.spec.rows - 1)
        c = min(max(math.floor(pose.x), 0), self.spec.cols - 1)
        return self.spec.encode((r, c), self.obstacles, dtype)

    # ------------------------------------------------------------ the interface
    def start(self, t: float, episode: int, start: Cell, obstacles: Iterable[Cell], optimal_cost: float) -> None:
        raise NotImplementedError

    def advance(self, t: float) -> Advance:
        raise NotImplementedError

    def shown_pose(self) -> Pose:
        raise NotImplementedError

    def shown_state(self, dtype=np.uint8) -> np.ndarray:
        return self.state(self.shown_pose(), dtype)

    def path_so_far(self) -> float:
        """Cells the robot's centre has travelled in this episode."""
        raise NotImplementedError

    def abort(self, t: float, reason: str) -> EpisodeRecord | None:
        """End the episode under way as ``aborted`` (a fault cut it off; it is never scored).

        None when no episode is under way. The robot stays where it is; commands are ignored
        until the next :meth:`start`.
        """
        if self.done:
            return None
        return self._finish(t, ABORTED, self.shown_pose(), self.path_so_far(), world=self.label, mode=self.mode,
                            extra={"reason": reason})


# ------------------------------------------------------------------ direct: grid
class ArenaBusy(RuntimeError):
    """An action arrived while a move is still being shown, or after the episode ended."""


class GridArena(Arena):
    """Moves by :meth:`GridSpec.transition` exactly (the sim's ``direct`` mode), animated.

    A move takes ``move_duration`` seconds of wall time: the first
    ``turn_fraction`` of it turns to the action's heading, the rest drives to
    the target cell's centre (a bump only turns). With duration 0 the robot
    jumps at the next :meth:`advance`.
    """

    def __init__(self, spec: GridSpec, move_duration: float = 0.0, turn_fraction: float = 0.3,
                 label: str = "grid"):
        super().__init__(spec)
        self.label = label
        self.mode = "direct"
        if not (math.isfinite(move_duration) and move_duration >= 0):
            raise ValueError(f"move_duration must be a number of seconds >= 0, got {move_duration!r}")
        self.move_duration = float(move_duration)
        self.turn_fraction = float(turn_fraction)
        self.agent: Cell | None = None
        self.heading = 0.0
        self.path_length = 0.0
        self._move: tuple | None = None   # (t0, from pose, to pose, turn, outcome)
        self._pose = Pose(0.5, 0.5, 0.0)

    def start(self, t: float, episode: int, start: Cell, obstacles: Iterable[Cell], optimal_cost: float) -> None:
        self._begin(t, episode, start, obstacles, optimal_cost)
        self.agent, self.heading, self.path_length, self._move = self.start_cell, 0.0, 0.0, None
        self._pose = Pose(start[1] + 0.5, start[0] + 0.5, 0.0)

    @property
    def busy(self) -> bool:
        return self._move is not None

    def act(self, t: float, action: int):
        """Start the move of ``action`` (0..7); returns the grid world's :class:`Outcome`."""
        if self.done:
            raise ArenaBusy(f"episode {self.episode} is over; waiting for a reset")
        if self._move is not None:
            raise ArenaBusy("a move is in progress; wait for /move_done")
        out = self.spec.transition(self.agent, self.obstacles, action)  # raises ValueError for a bad action
        target = self.spec.heading_radians(action)
        turn = math.remainder(target - self.heading, 2 * math.pi)
        dest = Pose(out.agent[1] + 0.5, out.agent[0] + 0.5, normalize(target))
        self._move = (t, self._pose, dest, turn, out)
        self.moves += 1
        self.cost += out.cost
        self.bumps += int(out.bumped)
        return out

    def advance(self, t: float) -> Advance:
        """The move finished now (if it did), and the record if the episode ended with it."""
        if self._move is None:
            return NOTHING
        t0, a, b, turn, out = self._move
        d = self.move_duration
        s = 1.0 if d <= 0 else (t - t0) / d
        if s < 1.0:
            f = self.turn_fraction
            heading = normalize(a.heading + turn * min(s / f, 1.0)) if f > 0 else b.heading
            u = 0.0 if s <= f else (s - f) / (1.0 - f)
            self._pose = Pose(a.x + (b.x - a.x) * u, a.y + (b.y - a.y) * u, heading)
            return NOTHING
        self._pose = b
        self._move = None
        self.path_length += math.hypot(b.x - a.x, b.y - a.y)
        self._trace(b)
        self.agent, self.heading = out.agent, b.heading
        if out.terminated or self.moves >= self.spec.max_steps:
            outcome = "success" if out.success else "collision" if out.collision else "timeout"
            more = {"hit": list(out.agent)} if out.collision else {}
            return Advance(1, self._finish(t, outcome, b, self.path_length, world=self.label, mode="direct", **more))
        return Advance(1, None)

    def shown_pose(self) -> Pose:
        return self._pose

    def path_so_far(self) -> float:
        return self.path_length
