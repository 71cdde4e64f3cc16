"""Episodes on the arena in continuous space: collisions, the end line, the wall, the step limit.

Pure Python + numpy, no ROS. Two arenas share one episode record:

- :class:`ContinuousArena` (the sim node's ``serial`` mode): the robot of
  :mod:`gridnav_sim.robot` moved by motor commands; what happens is decided
  in continuous space, by the rules of a world (``config/arena.yaml``):

  * **obstacles**: ``footprint`` (physical world): the robot's disc touching
    an obstacle block (a square of ``obstacle_side_m`` centred in its cell),
    so a diagonal move that passes an obstacle's corner scrapes it; ``cell``
    (ideal world): the robot's centre entering an obstacle cell, the grid
    world's rule. The robot stops at the contact point (footprint: the last
    pose that did not overlap the block).
  * **goal**: the robot's *centre* crossing the end line (the lower edge of
    row 0, ``y = 1``). The centre, not the footprint, because perception
    puts the agent bit in the cell that holds the centre: the agent sees the
    goal reached exactly when the arena declares it.
  * **wall**: the arena's border stops the robot. ``footprint``: its disc
    touches it, and a robot driving at the wall at a slant slides along it
    (only the motion into the wall is stopped), as a real one scrapes along;
    without sliding, a robot placed against a wall and facing a hair outwards
    could never drive away. ``centre``: its centre reaches a border cell's
    centre and a move outwards does not happen at all, the grid world's "stay
    put"; its wheels spin, its heading may still turn. Each move that meets
    the wall counts one bump.
  * **step limit**: moves are counted as ``forward`` commands (the bridge
    sends one per action); once ``max_steps`` moves are done and the robot
    has come to rest, an episode that has not ended is a timeout.

  **Making the end visible.** A robot that reached the goal halted with its
  centre on the end line; it is shown ``contact_nudge_cells`` past it, so
  camera noise cannot put it back in row 1. **A collision, too.** The agent only sees camera frames. A robot
  stopped at the contact point still has its centre in a free cell, so a
  frame of it would show no collision. The arena therefore *shows* the robot
  pushed into the obstacle cell it hit (:meth:`ContinuousArena.shown_pose`:
  the contact point moved into that cell until it is ``contact_nudge_cells``
  inside its edges, heading kept), so the frame has the agent on an obstacle
  cell, as the grid world's state after a collision does. The true contact
  point is kept in the episode record (``contact``).

- :class:`GridArena` (``direct`` mode): moves by :meth:`GridSpec.transition`
  exactly, drawn as an animation between cell centres.

Coordinates: x along columns, y along rows, cell units; headings clockwise
from north (towards row 0) in radians.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Iterable, Mapping

import numpy as np

from . import config as _config
from .model import Cell, GridSpec
from .robot import ARENA_FILE, WORLDS, DiffDriveRobot, MotionNoise, Pose, RobotGeometry, Verdict, normalize

OUTCOMES = ("success", "collision", "timeout")
CONTACT_RULES = ("cell", "footprint")
WALL_RULES = ("centre", "footprint")
STEP = math.pi / 4  # one action heading, 45 degrees
_EPS = 1e-9


# ------------------------------------------------------------------ configuration
@dataclass(frozen=True)
class ArenaRules:
    """How one world decides collisions, the wall, and where the robot is put."""

    contact: str
    wall: str
    snap_to_grid: bool
    placement_sd_m: float
    placement_heading_sd_deg: float

    def __post_init__(self):
        if self.contact not in CONTACT_RULES:
            raise _config.ConfigError(f"arena contact must be one of {CONTACT_RULES}, got {self.contact!r}")
        if self.wall not in WALL_RULES:
            raise _config.ConfigError(f"arena wall must be one of {WALL_RULES}, got {self.wall!r}")
        if not isinstance(self.snap_to_grid, bool):
            raise _config.ConfigError(f"arena snap_to_grid must be true or false, got {self.snap_to_grid!r}")
        for name in ("placement_sd_m", "placement_heading_sd_deg"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise _config.ConfigError(f"arena {name} must be a number >= 0, got {value!r}")


@dataclass(frozen=True)
class WorldConfig:
    """Everything :class:`ContinuousArena` needs about one world of ``config/arena.yaml``."""

    name: str
    robot: RobotGeometry
    motion: MotionNoise
    rules: ArenaRules
    cell_size_m: float
    obstacle_side_m: float
    contact_nudge_cells: float

    def __post_init__(self):
        for name in ("cell_size_m", "obstacle_side_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise _config.ConfigError(f"arena {name} must be a positive number, got {value!r}")
        if not self.obstacle_side_m <= self.cell_size_m:
            raise _config.ConfigError(f"arena obstacle_side_m ({self.obstacle_side_m}) must fit in a cell "
                                      f"({self.cell_size_m} m)")
        if not 0 <= self.contact_nudge_cells <= 0.5:
            raise _config.ConfigError(f"arena contact_nudge_cells must be in 0..0.5, got {self.contact_nudge_cells!r}")
        if not 2 * self.robot.footprint_radius_m < self.cell_size_m:
            raise _config.ConfigError(f"the robot ({2 * self.robot.footprint_radius_m} m across) does not fit in "
                                      f"a {self.cell_size_m} m cell")

    @classmethod
    def from_config(cls, world: str, cfg: Mapping | None = None) -> "WorldConfig":
        if world not in WORLDS:
            raise ValueError(f"unknown world {world!r}; expected one of {', '.join(WORLDS)}")
        cfg = _config.load(ARENA_FILE) if cfg is None else cfg
        try:
            arena = cfg["arena"]
            rules = {f.name: arena[world][f.name] for f in fields(ArenaRules)}
            return cls(name=world, robot=RobotGeometry.from_config(cfg), motion=MotionNoise.from_config(world, cfg),
                       rules=ArenaRules(**rules), cell_size_m=arena["cell_size_m"],
                       obstacle_side_m=arena["obstacle_side_m"], contact_nudge_cells=arena["contact_nudge_cells"])
        except (KeyError, TypeError) as exc:
            raise _config.ConfigError(
                f"{_config.config_path(ARENA_FILE)}: missing or mistyped arena entry {exc}") from None

    @property
    def footprint_radius_cells(self) -> float:
        return self.robot.footprint_radius_m / self.cell_size_m

    @property
    def obstacle_side_cells(self) -> float:
        return self.obstacle_side_m / self.cell_size_m

    @property
    def wall_margin_cells(self) -> float:
        """How near the border the robot's centre may come."""
        return 0.5 if self.rules.wall == "centre" else self.footprint_radius_cells


# ------------------------------------------------------------------------ geometry
def obstacle_square(cell: Cell, side_cells: float) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of the block of ``side_cells`` centred in ``cell``."""
    r, c = cell
    inset = (1.0 - side_cells) / 2.0
    return c + inset, r + inset, c + 1.0 - inset, r + 1.0 - inset


def distance_to_square(x: float, y: float, square: tuple[float, float, float, float]) -> float:
    """Distance from a point to a filled axis-aligned square (0 inside it)."""
    x0, y0, x1, y1 = square
    dx = max(x0 - x, 0.0, x - x1)
    dy = max(y0 - y, 0.0, y - y1)
    return math.hypot(dx, dy)


def circle_hits(x: float, y: float, radius: float, squares: Mapping[Cell, tuple]) -> Cell | None:
    """The cell of the block a disc overlaps most deeply (nearest to its centre), or None."""
    best, best_d = None, radius
    for cell, square in squares.items():
        d = distance_to_square(x, y, square)
        if d < best_d - _EPS:
            best, best_d = cell, d
    return best


def cell_of(x: float, y: float, eps: float = 0.0) -> Cell | None:
    """The cell whose interior holds (x, y) by more than ``eps``; None on a border (within eps)."""
    c, r = math.floor(x), math.floor(y)
    if min(x - c, c + 1 - x, y - r, r + 1 - y) <= eps:
        return None
    return r, c


def nudge_into(cell: Cell, x: float, y: float, margin: float) -> tuple[float, float]:
    """The point of ``cell`` nearest to (x, y) that is at least ``margin`` inside its edges."""
    r, c = cell
    return min(max(x, c + margin), c + 1 - margin), min(max(y, r + margin), r + 1 - margin)


def move_cost(spec: GridSpec, heading: float) -> float:
    """Eq. 6's length of a move driven at ``heading``: 1 straight, 1.41 diagonal (nearest octant)."""
    return spec.move_cost(int(round(normalize(heading) / STEP)) % spec.n_actions)


# ------------------------------------------------------------------- the record
@dataclass
class EpisodeRecord:
    """One finished episode, as the sim node publishes it on /sim/episode (JSON)."""

    episode: int                      # 1, 2, ... since the node started
    outcome: str                      # success | collision | timeout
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
    world: str = ""
    mode: str = ""
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        out = asdict(self)
        out.update(out.pop("extra"))
        return out


class _Episode:
    """Bookkeeping both arenas share."""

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

    def _finish(self, t: float, outcome: str, pose: Pose, path_length: float, **more) -> EpisodeRecord:
        self.done, self.outcome = True, outcome
        cell = cell_of(pose.x, pose.y)
        self.record = EpisodeRecord(
            episode=self.episode, outcome=outcome, moves=self.moves, cost=round(self.cost, 6),
            optimal_cost=self.optimal_cost, bumps=self.bumps, path_length_cells=round(path_length, 6),
            start=list(self.start_cell), obstacles=sorted([list(o) for o in self.obstacles]),
            final_cell=list(cell) if cell else None,
            final_pose=[round(pose.x, 6), round(pose.y, 6), round(pose.heading, 6)],
            duration_s=round(t - self.started_at, 3), **more)
        return self.record

    def state(self, pose: Pose, dtype=np.uint8) -> np.ndarray:
        """The 240-bit state of what is shown: agent bit in the cell holding the shown centre."""
        r = min(max(math.floor(pose.y), 0), self.spec.rows - 1)
        c = min(max(math.floor(pose.x), 0), self.spec.cols - 1)
        return self.spec.encode((r, c), self.obstacles, dtype)


# ------------------------------------------------------------- serial: continuous
class ContinuousArena(_Episode):
    """The robot model on the arena, moved by motor commands (the sim's ``serial`` mode).

    ``command(t, name)`` hands a motor command to the robot; ``advance(t)``
    integrates and returns the :class:`EpisodeRecord` when an episode ends.
    After the end the robot stands still (picked up) and commands are
    ignored until :meth:`start`. A start while the previous move is still
    being played (the last command was not ``stop``) ignores commands up to
    and including the next ``stop``, so the rest of that move does not push
    the freshly placed robot.
    """

    def __init__(self, spec: GridSpec, world: WorldConfig, *, seed=None, time_scale: float = 1.0,
                 start_time: float = 0.0):
        super().__init__(spec)
        self.world = world
        self.label = "grid" if world.name == "ideal" else world.name  # the sim node's name of the world
        root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        robot_seed, place_seed = root.spawn(2)
        self.robot = DiffDriveRobot(world.robot, world.motion, world.cell_size_m, seed=robot_seed,
                                    time_scale=time_scale, start_time=start_time)
        self.robot.on_command(self._on_motor)
        self._place_rng = np.random.default_rng(place_seed)
        self._squares: dict[Cell, tuple] = {}
        self._radius = world.footprint_radius_cells
        margin = world.wall_margin_cells
        self._limits = (margin, spec.cols - margin, margin, spec.rows - margin)
        self._goal_line = spec.goal_row + 1.0
        self._last_received = "stop"
        self._hold = False
        self._timeout_pending = False
        self._bumped_this_move = False
        self._odometer0 = 0.0
        self._shown: Pose | None = None
        self._hit: Cell | None = None
        self._contact: tuple[float, float] | None = None

    def start(self, t: float, episode: int, start: Cell, obstacles: Iterable[Cell], optimal_cost: float) -> None:
        """Place the robot on ``start``'s centre facing north (plus the world's placement error)."""
        self.robot.advance(t)
        self._begin(t, episode, start, obstacles, optimal_cost)
        side = self.world.obstacle_side_cells
        self._squares = {o: obstacle_square(o, side) for o in self.obstacles}
        rules = self.world.rules
        dx, dy = self._place_rng.normal(0.0, 1.0, 2) * rules.placement_sd_m / self.world.cell_size_m
        dh = math.radians(rules.placement_heading_sd_deg) * float(self._place_rng.normal())
        self.robot.place(t, start[1] + 0.5 + float(dx), start[0] + 0.5 + float(dy), dh)
        self._hold = self._last_received != "stop"
        self._timeout_pending = False
        self._bumped_this_move = False
        self._odometer0 = self.robot.odometer_m
        self._shown = self._hit = self._contact = None

    def command(self, t: float, name: str) -> None:
        """A motor command that arrived at wall time ``t``."""
        self._last_received = name
        if self.done:
            return
        if self._hold:
            self._hold = name != "stop"
            return
        self.robot.command(t, name)

    def advance(self, t: float) -> EpisodeRecord | None:
        if self.done:
            return None
        verdict = self.robot.advance(t, self._guard)
        if verdict is not None:
            pose = self.robot.pose
            if self.outcome == "collision":
                x, y = nudge_into(self._hit, pose.x, pose.y, self.world.contact_nudge_cells)
                self._shown = Pose(x, y, pose.heading)
                return self._finish(t, "collision", self._shown, self._path(), contact=self._contact_list(),
                                    hit=list(self._hit), world=self.label, mode="serial")
            if self.outcome == "success":
                # Halted the instant its centre crossed the line, the robot sits on the row boundary,
                # where camera noise would flip perception between row 0 and row 1; shown a nudge
                # past the line (as a real robot, driving on, would be), the end is unambiguous.
                self._shown = Pose(pose.x, min(pose.y, self._goal_line - self.world.contact_nudge_cells),
                                   pose.heading)
                return self._finish(t, "success", self._shown, self._path(), world=self.label, mode="serial")
            return self._finish(t, self.outcome, pose, self._path(), world=self.label, mode="serial")
        if self._timeout_pending and self.robot.stopped:
            return self._finish(t, "timeout", self.robot.pose, self._path(), world=self.label, mode="serial")
        return None

    def shown_pose(self) -> Pose:
        """The pose to draw: the robot's, or after a goal or a collision the pose nudged past the line or into the hit cell."""
        return self._shown if self._shown is not None else self.robot.pose

    def shown_state(self, dtype=np.uint8) -> np.ndarray:
        return self.state(self.shown_pose(), dtype)

    # ----------------------------------------------------------------- inner
    def _path(self) -> float:
        return (self.robot.odometer_m - self._odometer0) / self.world.cell_size_m

    def _contact_list(self):
        return [round(v, 6) for v in self._contact] if self._contact else None

    def _on_motor(self, name: str, t: float) -> None:
        if self.done:
            return
        if self._timeout_pending:
            return
        if name == "forward":
            self.moves += 1
            self.cost += move_cost(self.spec, self.robot.pose.heading)
            self._bumped_this_move = False
        elif name == "stop":
            # The step limit counts finished moves: the stop after the last one ends the episode
            # once the robot is still, unless the goal or an obstacle ends it first.
            self._timeout_pending = self.moves >= self.spec.max_steps
            if self.world.rules.snap_to_grid:
                # The grid world's abstraction: every stop ends on a cell centre and an action heading.
                p = self.robot.pose
                self.robot.set_pose(math.floor(p.x) + 0.5, math.floor(p.y) + 0.5, round(p.heading / STEP) * STEP)

    def _guard(self, old: Pose, new: Pose) -> Verdict:
        if new.y < self._goal_line - _EPS:
            self.outcome = "success"
            return Verdict.HALT
        if self.world.rules.contact == "cell":
            cell = cell_of(new.x, new.y, 1e-6)
            if cell in self.obstacles:
                self.outcome, self._hit, self._contact = "collision", cell, (new.x, new.y)
                return Verdict.HALT
        elif self._squares:
            hit = circle_hits(new.x, new.y, self._radius, self._squares)
            if hit is not None:
                self.outcome, self._hit, self._contact = "collision", hit, (old.x, old.y)
                return Verdict.CONTACT
        x0, x1, y0, y1 = self._limits
        if not (x0 - _EPS <= new.x <= x1 + _EPS and y0 - _EPS <= new.y <= y1 + _EPS):
            if not self._bumped_this_move:
                self.bumps += 1
                self._bumped_this_move = True
            if self.world.rules.wall == "footprint":
                slid = Pose(min(max(new.x, x0), x1), min(max(new.y, y0), y1), new.heading)
                if self._squares and circle_hits(slid.x, slid.y, self._radius, self._squares) is not None:
                    return Verdict.BLOCK   # sliding along the wall would push it into a block
                return slid
            return Verdict.BLOCK
        return Verdict.ACCEPT


# ------------------------------------------------------------------ direct: grid
class ArenaBusy(RuntimeError):
    """An action arrived while a move is still being shown, or after the episode ended."""


class GridArena(_Episode):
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

    def advance(self, t: float) -> tuple[bool, EpisodeRecord | None]:
        """(a move finished now, the record if the episode ended with it)."""
        if self._move is None:
            return False, None
        t0, a, b, turn, out = self._move
        d = self.move_duration
        s = 1.0 if d <= 0 else (t - t0) / d
        if s < 1.0:
            f = self.turn_fraction
            heading = normalize(a.heading + turn * min(s / f, 1.0)) if f > 0 else b.heading
            u = 0.0 if s <= f else (s - f) / (1.0 - f)
            self._pose = Pose(a.x + (b.x - a.x) * u, a.y + (b.y - a.y) * u, heading)
            return False, None
        self._pose = b
        self._move = None
        self.path_length += math.hypot(b.x - a.x, b.y - a.y)
        self.agent, self.heading = out.agent, b.heading
        if out.terminated or self.moves >= self.spec.max_steps:
            outcome = "success" if out.success else "collision" if out.collision else "timeout"
            more = {"hit": list(out.agent)} if out.collision else {}
            return True, self._finish(t, outcome, b, self.path_length, world=self.label, mode="direct", **more)
        return True, None

    def shown_pose(self) -> Pose:
        return self._pose

    def shown_state(self, dtype=np.uint8) -> np.ndarray:
        return self.state(self._pose, dtype)
