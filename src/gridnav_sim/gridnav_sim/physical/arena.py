"""Episodes on the arena in continuous space: collisions, the end line, the wall, the step limit.

Pure Python + numpy, no ROS. :class:`ContinuousArena` (the sim node's
``serial`` mode) is an :class:`gridnav_sim.arena.Arena`: the robot of
:mod:`gridnav_sim.physical.robot` moved by motor commands; what happens is
decided in continuous space, by the rules of a world (``config/arena.yaml``:
``grid``, the ideal robot, or ``physical``):

  * **obstacles**: ``footprint`` (`physical` world): the robot's disc touching
    an obstacle block (a square of ``obstacle_side_m`` centred in its cell),
    so a diagonal move that passes an obstacle's corner scrapes it; ``cell``
    (`grid` world): the robot's centre entering an obstacle cell, the grid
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

Coordinates: x along columns, y along rows, cell units; headings clockwise
from north (towards row 0) in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Iterable, Mapping

import numpy as np

from gridnav_core import config as _config
from gridnav_core.gridworld import Cell, GridSpec

from ..arena import NOTHING, WORLDS, Advance, Arena, Pose, cell_of, normalize
from .robot import ARENA_FILE, DiffDriveRobot, MotionNoise, RobotGeometry, Verdict, arena_cell_size_m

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
                       rules=ArenaRules(**rules), cell_size_m=arena_cell_size_m(cfg),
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


def nudge_into(cell: Cell, x: float, y: float, margin: float) -> tuple[float, float]:
    """The point of ``cell`` nearest to (x, y) that is at least ``margin`` inside its edges."""
    r, c = cell
    return min(max(x, c + margin), c + 1 - margin), min(max(y, r + margin), r + 1 - margin)


def move_cost(spec: GridSpec, heading: float) -> float:
    """Eq. 6's length of a move driven at ``heading``: 1 straight, 1.41 diagonal (nearest octant)."""
    return spec.move_cost(int(round(normalize(heading) / STEP)) % spec.n_actions)


# ------------------------------------------------------------- serial: continuous
class ContinuousArena(Arena):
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
                 start_time: float = 0.0, count_turns: bool = False):
        super().__init__(spec)
        # Turn, look, drive (the on-board camera): a move is a turn or a drive, and the step
        # limit counts both, as the on-board grid world does (gridnav_sim.onboard).
        self.count_turns = count_turns
        self.world = world
        self.label = world.name
        self.mode = "serial"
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
        self._commands: list[list] = []
        self._model_start = 0.0
        self._contact_command: str | None = None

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
        placed = self.robot.pose
        self.trace = [[round(placed.x, 3), round(placed.y, 3)]]
        self._hold = self._last_received != "stop"
        self._timeout_pending = False
        self._bumped_this_move = False
        self._odometer0 = self.robot.odometer_m
        self._shown = self._hit = self._contact = None
        self._commands: list[list] = []
        self._model_start = self.robot.model_time(t)
        self._contact_command: str | None = None

    def command(self, t: float, name: str) -> None:
        """A motor command that arrived at wall time ``t``.

        The byte already in force, again (the bridge's resend for a firmware with a command
        timeout), changes nothing: the firmware sets the same motor outputs, and the move is
        the same move.
        """
        repeat = name == self._last_received and name != "stop"
        self._last_received = name
        if self.done:
            return
        if self._hold:
            self._hold = name != "stop"
            return
        if repeat:
            return
        self.robot.command(t, name)

    def advance(self, t: float) -> Advance:
        """Integrate the robot up to ``t``; the record of the episode if it ended (moves are the bridge's to count)."""
        if self.done:
            return NOTHING
        verdict = self.robot.advance(t, self._guard)
        if verdict is not None:
            pose = self.robot.pose
            if self.outcome == "collision":
                x, y = nudge_into(self._hit, pose.x, pose.y, self.world.contact_nudge_cells)
                self._shown = Pose(x, y, pose.heading)
                return Advance(0, self._finish(t, "collision", self._shown, self._path(), contact=self._contact_list(),
                                               hit=list(self._hit), command_at_contact=self._contact_command,
                                               **self._more()))
            if self.outcome == "success":
                # Halted the instant its centre crossed the line, the robot sits on the row boundary,
                # where camera noise would flip perception between row 0 and row 1; shown a nudge
                # past the line (as a real robot, driving on, would be), the end is unambiguous.
                self._shown = Pose(pose.x, min(pose.y, self._goal_line - self.world.contact_nudge_cells),
                                   pose.heading)
                return Advance(0, self._finish(t, "success", self._shown, self._path(), **self._more()))
            return Advance(0, self._finish(t, self.outcome, pose, self._path(), **self._more()))
        if self._timeout_pending and self.robot.stopped:
            return Advance(0, self._finish(t, "timeout", self.robot.pose, self._path(), **self._more()))
        return NOTHING

    def shown_pose(self) -> Pose:
        """The pose to draw: the robot's, or after a goal or a collision the pose nudged past the line or into the hit cell."""
        return self._shown if self._shown is not None else self.robot.pose

    def path_so_far(self) -> float:
        return self._path()

    # ----------------------------------------------------------------- inner
    def _path(self) -> float:
        return (self.robot.odometer_m - self._odometer0) / self.world.cell_size_m

    def _more(self) -> dict:
        # The robot's per-run factors on its wheel speeds (battery and motor mismatch): one robot's
        # run differs from another's by them.
        return {"world": self.label, "mode": "serial", "commands": self._commands,
                "extra": {"wheel_gains": [round(g, 5) for g in self.robot.wheel_gains]}}

    def _contact_list(self):
        return [round(v, 6) for v in self._contact] if self._contact else None

    def _on_motor(self, name: str, t: float) -> None:
        if self.done:
            return
        pose = self.robot.pose
        self._trace(pose)   # where each command found the robot: turns and stops
        self._commands.append([name, round(self.robot.model_time(t) - self._model_start, 4), round(pose.x, 4),
                               round(pose.y, 4), round(pose.heading, 4)])
        if self._timeout_pending:
            return
        if name == "forward":
            self.moves += 1
            self.cost += move_cost(self.spec, self.robot.pose.heading)
            self._bumped_this_move = False
        elif name in ("left", "right") and self.count_turns:
            self.moves += 1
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
                self._contact_command = self.robot.current
                return Verdict.HALT
        elif self._squares:
            hit = circle_hits(new.x, new.y, self._radius, self._squares)
            if hit is not None:
                self.outcome, self._hit, self._contact = "collision", hit, (old.x, old.y)
                self._contact_command = self.robot.current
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


