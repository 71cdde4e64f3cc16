"""Moves as timed motor commands for the Firebird V's stock firmware. No ROS, no serial.

The firmware's motion is open loop (:mod:`gridnav_firebird.protocol`): the
bridge sends a byte, waits, and sends the next. An action is an absolute
heading of the grid world (:mod:`gridnav_core.gridworld`: ``k`` in 0..7 is N,
NE, E, SE, S, SW, W, NW, ``k * pi / 4`` radians clockwise from north). A move is:

1. spin the shortest way to the heading (``right`` is clockwise), for the
   time the angle takes at ``turn_time_per_45deg``;
2. stop for ``pause_after_turn`` (so the drive starts from rest, not mid-spin);
3. drive forward the move's length (eq. 6: 1 cell, 1.41 on a diagonal) at
   ``drive_time_per_cell``;
4. stop.

A robot drifts, so its heading is rarely exactly one of the 8 directions.
The turn is the *measured* angle to the target, not a multiple of 45 degrees:
its duration is proportional to the angle and rounded to ``time_quantum``
(the resolution of the timers that play the plan; 10 ms is under 1 degree at
typical spin rates). A turn shorter than ``min_turn_time`` is skipped: the
geared motors barely move on such a pulse, so it would only add noise. An
exact 180-degree turn goes clockwise (``right``), so the choice is repeatable.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

from gridnav_core.gridworld import GridSpec

from .protocol import ByteMap, ProtocolError

STEP = math.pi / 4   # 45 degrees: the unit of turn_time_per_45deg


@lru_cache(maxsize=1)
def grid() -> GridSpec:
    """The grid world's actions (config/gridnav.yaml): their headings and lengths."""
    return GridSpec.from_config()


@dataclass(frozen=True)
class Calibration:
    """How long the robot takes to turn and to drive (seconds; see config/firebird.yaml)."""

    turn_time_per_45deg: float
    drive_time_per_cell: float
    pause_after_turn: float = 0.0
    min_turn_time: float = 0.0
    time_quantum: float = 0.01

    def __post_init__(self):
        for name in ("turn_time_per_45deg", "drive_time_per_cell", "time_quantum"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ProtocolError(f"calibration {name} must be a positive number of seconds, got {value!r}")
        for name in ("pause_after_turn", "min_turn_time"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ProtocolError(f"calibration {name} must be zero or more seconds, got {value!r}")

    def quantize(self, seconds: float) -> float:
        """``seconds`` rounded to the nearest multiple of ``time_quantum``."""
        q = self.time_quantum
        return round(round(seconds / q) * q, 9)


class Segment(NamedTuple):
    """Send ``byte``, then wait ``duration`` seconds before the next segment."""

    byte: bytes
    duration: float


@dataclass(frozen=True)
class Plan:
    """The timed bytes of one move, and what the move does."""

    action: int
    segments: tuple[Segment, ...]
    turn: float           # radians actually commanded, clockwise positive
    distance: float       # cells driven
    start_heading: float  # radians clockwise from north, in [0, 2 pi)
    end_heading: float    # dead-reckoned heading after the move

    @property
    def duration(self) -> float:
        return sum(s.duration for s in self.segments)

    @property
    def bytes(self) -> bytes:
        return b"".join(s.byte for s in self.segments)


def check_action(action) -> int:
    """``action`` as an int in 0..7, or a ProtocolError that says what is wrong."""
    spec = grid()
    last = spec.n_actions - 1
    if isinstance(action, bool):
        raise ProtocolError(f"action must be an integer heading 0..{last}, got the bool {action!r}")
    try:
        value = operator.index(action)
    except TypeError:
        raise ProtocolError(f"action must be an integer heading 0..{last}, "
                            f"got {type(action).__name__} {action!r}") from None
    if not 0 <= value <= last:
        raise ProtocolError(f"action {value} out of range: headings are 0..{last} ({', '.join(spec.headings)})")
    return value


def normalize(heading: float) -> float:
    """A heading in [0, 2 pi); ProtocolError if it is not a finite number."""
    if isinstance(heading, bool) or not isinstance(heading, (int, float)) or not math.isfinite(heading):
        raise ProtocolError(f"heading must be a finite number of radians, got {heading!r}")
    value = math.fmod(float(heading), 2.0 * math.pi)
    if value < 0:
        value += 2.0 * math.pi
    return 0.0 if value >= 2.0 * math.pi else value


def action_heading(action: int) -> float:
    """The heading of an action, radians clockwise from north."""
    return grid().heading_radians(check_action(action))


def turn_angle(heading: float, target: float) -> float:
    """The shortest signed turn from ``heading`` to ``target``, clockwise positive, in (-pi, pi].

    An exact half turn is +pi (clockwise).
    """
    delta = math.fmod(normalize(target) - normalize(heading), 2.0 * math.pi)
    if delta <= -math.pi:
        delta += 2.0 * math.pi
    elif delta > math.pi:
        delta -= 2.0 * math.pi
    # fmod leaves -pi for a half turn the other way round; make it repeatable.
    if math.isclose(abs(delta), math.pi, abs_tol=1e-9):
        delta = math.pi
    return delta


def aim_at_cell_centre(position: tuple[float, float], action: int) -> tuple[float, float]:
    """Heading and distance from ``position`` (x column, y row, in cells) to the centre of the
    cell that ``action`` leads to from the cell holding ``position``.

    Aiming at the next cell's centre, rather than driving along the action's heading, takes
    out the sideways drift that the previous moves left: the robot is back on the grid's
    lines after every move.
    """
    x, y = position
    d_row, d_col = grid().deltas[check_action(action)]
    target_x = math.floor(x) + 0.5 + int(d_col)
    target_y = math.floor(y) + 0.5 + int(d_row)
    dx, dy = target_x - x, target_y - y
    return normalize(math.atan2(dx, -dy)), math.hypot(dx, dy)


def plan_move(heading: float, action, calibration: Calibration, byte_map: ByteMap = ByteMap(),
              position: tuple[float, float] | None = None) -> Plan:
    """The timed bytes that turn the robot from ``heading`` to ``action``'s heading and drive one cell.

    With ``position`` (the robot's measured x column, y row in cells), the turn and the drive
    aim at the centre of the action's cell instead (:func:`aim_at_cell_centre`).
    """
    action = check_action(action)
    start = normalize(heading)
    if position is not None:
        target_heading, distance = aim_at_cell_centre(position, action)
    else:
        target_heading, distance = action_heading(action), grid().move_cost(action)
    angle = turn_angle(start, target_heading)
    turn_time = calibration.quantize(abs(angle) / STEP * calibration.turn_time_per_45deg)
    segments: list[Segment] = []
    turned = 0.0
    if turn_time > 0 and turn_time >= calibration.min_turn_time:
        segments.append(Segment(byte_map.right if angle > 0 else byte_map.left, turn_time))
        # What the robot turns in the rounded time: the dead-reckoned heading follows it.
        turned = math.copysign(turn_time / calibration.turn_time_per_45deg * STEP, angle)
        settle = calibration.quantize(calibration.pause_after_turn)
        if settle > 0:
            segments.append(Segment(byte_map.stop, settle))
    segments.append(Segment(byte_map.forward, calibration.quantize(distance * calibration.drive_time_per_cell)))
    segments.append(Segment(byte_map.stop, 0.0))
    return Plan(action, tuple(segments), turned, distance, start, normalize(start + turned))


def turn_or_drive(heading: float, action, calibration: Calibration, byte_map: ByteMap = ByteMap()) -> Plan:
    """Turn, look, drive (the on-board camera): a move is a turn or a drive, never both.

    Facing ``action``'s heading (within half a step, 22.5 degrees), the robot drives, as
    :func:`plan_move` plans it (a small turn first when the heading is off by more than
    ``min_turn_time`` allows); otherwise it only turns there and stops, so a camera on it
    can look before it commits (the agent then confirms the heading, or chooses again).
    """
    full = plan_move(heading, action, calibration, byte_map)
    if abs(full.turn) < STEP / 2:
        return full
    return Plan(full.action, (full.segments[0], Segment(byte_map.stop, 0.0)), full.turn, 0.0, full.start_heading,
                full.end_heading)


def executed(plan: Plan, elapsed: float, byte_map: ByteMap = ByteMap()) -> tuple[float, float]:
    """(turn in radians, cells driven) of ``plan`` after ``elapsed`` seconds of it (a move cut short)."""
    turn = distance = 0.0
    t = 0.0
    for seg in plan.segments:
        part = min(max(elapsed - t, 0.0), seg.duration)
        if seg.duration > 0 and seg.byte in (byte_map.left, byte_map.right):
            turn += plan.turn * part / seg.duration
        elif seg.duration > 0 and seg.byte == byte_map.forward:
            distance += plan.distance * part / seg.duration
        t += seg.duration
    return turn, distance


class HeadingTracker:
    """Dead reckoning of the heading when no pose is available: the plans' turns, added up."""

    def __init__(self, heading: float = 0.0):
        self._heading = normalize(heading)

    @property
    def heading(self) -> float:
        return self._heading

    def reset(self, heading: float) -> None:
        """A measured heading (e.g. a fresh pose) replaces the estimate."""
        self._heading = normalize(heading)

    def apply(self, plan: Plan) -> float:
        """The heading after ``plan`` was carried out from the current estimate."""
        self._heading = normalize(self._heading + plan.turn)
        return self._heading


class PlanRun:
    """Plays a plan against a clock: which bytes are due now, and when the next one is.

    ``due(now)`` returns every byte whose time has come (in order, so a late
    call still sends them all and never skips the final stop).
    """

    def __init__(self, plan: Plan, start: float):
        self.plan = plan
        self.start = start
        times, t = [], start
        for segment in plan.segments:
            times.append(t)
            t += segment.duration
        self._times = times
        self._next = 0
        self._in_force: bytes | None = None   # the byte played last, and when it was written
        self._written_at = start

    @property
    def done(self) -> bool:
        return self._next >= len(self._times)

    @property
    def next_time(self) -> float | None:
        return None if self.done else self._times[self._next]

    @property
    def end_time(self) -> float:
        return self._times[-1]

    def due(self, now: float) -> list[bytes]:
        out = []
        while not self.done and self._times[self._next] <= now + 1e-9:
            out.append(self.plan.segments[self._next].byte)
            self._next += 1
        if out:
            self._in_force, self._written_at = out[-1], now
        return out

    def resend_time(self, period: float, stop: bytes) -> float | None:
        """When the motion byte in force is to be written again, for a firmware whose command
        timeout stops the robot after a silence (None: period 0, nothing in force, or a stop)."""
        if period <= 0 or self.done or self._in_force is None or self._in_force == stop:
            return None
        return self._written_at + period

    def resend(self, now: float) -> bytes:
        """The byte in force, written again now (see :meth:`resend_time`)."""
        self._written_at = now
        return self._in_force




@dataclass(frozen=True)
class DriveCheck:
    """What the poses before and after a drive say about the heading the bridge drove on."""

    distance: float     # cells the measured position moved
    off_by_deg: float   # angle between that displacement and the believed heading, 0..180
    reversed: bool      # moved at least the minimum distance, more than 90 degrees off


def check_drive(start: tuple[float, float], end: tuple[float, float], heading: float,
                min_distance: float) -> DriveCheck:
    """Compare the measured displacement of a drive with the heading it was driven on.

    Positions are (x column, y row) in cells, ``heading`` radians clockwise from north (towards
    row 0). A displacement of at least ``min_distance`` cells more than 90 degrees from the
    heading means the heading the bridge believes is not the robot's: a camera whose red and
    blue are swapped (bgr8 labelled rgb8), a marker mounted backwards, or motors wired in
    reverse all look like this.
    """
    dx, dy = end[0] - start[0], end[1] - start[1]
    distance = math.hypot(dx, dy)
    if distance == 0.0:
        return DriveCheck(0.0, 0.0, False)
    hx, hy = math.sin(heading), -math.cos(heading)   # north is -y
    cos = max(-1.0, min(1.0, (dx * hx + dy * hy) / distance))
    off = math.degrees(math.acos(cos))
    return DriveCheck(distance, off, distance >= min_distance and off > 90.0)
