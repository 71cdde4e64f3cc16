"""A differential-drive Firebird V 2560 in continuous coordinates. Pure Python + numpy, no ROS.

The robot has two geared DC motors (75 RPM at full PWM) driving two wheels
(section III.A of the paper), commanded like the stock serial firmware:
``forward``, ``back``, ``left`` (spin anticlockwise), ``right`` (spin
clockwise) and ``stop``, each held until the next. :class:`DiffDriveRobot`
takes such commands at time stamps and integrates the pose.

Coordinates are the renderer's and perception's: ``x`` along the columns and
``y`` along the rows, in cell units (``cell_size_m`` metres per cell), the
heading clockwise from north (towards row 0) in radians; "forward" at heading
``h`` is ``(sin h, -cos h)`` in (x, y).

Two kinds of parameters, both in ``config/arena.yaml``:

- :class:`RobotGeometry`: the robot's data sheet (wheel diameter, wheel base,
  motor speed, footprint). Alone, it is the *ideal* robot (the ``grid`` world): a forward command
  held for :meth:`RobotGeometry.drive_time_per_cell` moves exactly one cell,
  a spin held for :meth:`RobotGeometry.turn_time_per_45deg` turns exactly 45
  degrees (the bridge's calibration defaults come from these two numbers).
- :class:`MotionNoise`: how a real robot differs, drawn from a seeded
  generator: per run, a battery speed factor and a left/right motor speed
  mismatch (a "straight" drive curves); per command, wheel slip, a turn gain
  (a spin over- or undershoots), and a latency from the byte to the motors;
  and the motors' first-order spin-up and braking lag.

``time_scale`` k runs the same robot k times faster: internally everything
happens in *model time* ``(t - start_time) * k``, so speeds are multiplied by
k and latencies and time constants divided by k, as seen on the wall clock.
Commands stamped at ``t0 + T/k`` then give the trajectory that commands at
``t0 + T`` give with k = 1.

Integration is in fixed steps of model time (``step_s``) aligned to the
start, split at the instants commands take effect, so the trajectory depends
only on the commands and their times, not on how often :meth:`advance` is
called. Each step is exact for the wheels' exponential lag and moves the
pose along the arc of the step's mean speeds.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields
from enum import IntEnum
from typing import Callable, Mapping, NamedTuple

import numpy as np

from gridnav_core import config as _config
from gridnav_core.gridworld import cell_size_m

from ..arena import WORLDS, Pose, normalize

COMMANDS = ("forward", "back", "left", "right", "stop")
ARENA_FILE = "arena.yaml"

# Wheel directions (left, right) of each command: +1 forward. A clockwise spin ("right")
# runs the left wheel forward and the right one back, like the firmware's PORTA 0x0A.
_DIRECTIONS = {"forward": (1, 1), "back": (-1, -1), "left": (-1, 1), "right": (1, -1), "stop": (0, 0)}
_REST = 1e-4  # m/s (0.1 mm/s): a stopping wheel slower than this is at rest


class Verdict(IntEnum):
    """What an integration guard says about one step (see :meth:`DiffDriveRobot.advance`)."""

    ACCEPT = 0   # take the step
    BLOCK = 1    # keep the old position (e.g. against a wall) but take the new heading
    HALT = 2     # take the step, then stop the robot dead and stop integrating
    CONTACT = 3  # refuse the step (keep the old pose), then stop dead and stop integrating


# A guard may also answer with a Pose: take that pose instead of the step's (e.g. slid along a wall).
Guard = Callable[[Pose, Pose], "Verdict | Pose"]


def _number(section: str, name: str, value, minimum: float = 0.0, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _config.ConfigError(f"{section}.{name} must be a finite number, got {value!r}")
    value = float(value)
    if positive and value <= 0:
        raise _config.ConfigError(f"{section}.{name} must be positive, got {value}")
    if value < minimum:
        raise _config.ConfigError(f"{section}.{name} must be at least {minimum}, got {value}")
    return value


def arena_cell_size_m(cfg: Mapping | None = None) -> float:
    """Metres per cell: config/gridnav.yaml's ``arena.cell_size_m``, the one cell size the sim shares with
    perception. ``cfg`` is an arena file's mapping; one that still gives ``arena.cell_size_m`` (it lived
    there before) is refused with a ConfigError, so two cell sizes can never disagree."""
    if cfg is not None and isinstance(cfg.get("arena"), Mapping) and "cell_size_m" in cfg["arena"]:
        raise _config.ConfigError(f"arena.cell_size_m in {ARENA_FILE} has moved to {_config.MODEL_FILE} "
                                  f"(arena.cell_size_m), which perception reads too; remove it from {ARENA_FILE}")
    return cell_size_m()


def _section(cfg: Mapping, *keys: str) -> Mapping:
    node = cfg
    for key in keys:
        if not isinstance(node, Mapping) or key not in node:
            raise _config.ConfigError(f"{_config.config_path(ARENA_FILE)} has no section {'.'.join(keys)}")
        node = node[key]
    if not isinstance(node, Mapping):
        raise _config.ConfigError(f"{'.'.join(keys)} in {ARENA_FILE} must be a mapping")
    return node


def _fill(cls, section: str, values: Mapping, overrides: Mapping):
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(values) - set(names))
    missing = sorted(set(names) - set(values) - set(overrides))
    if unknown or missing:
        raise _config.ConfigError(f"{section} in {ARENA_FILE}: unknown {unknown}, missing {missing}")
    merged = {**values, **overrides}
    return cls(**{n: merged[n] for n in names})


@dataclass(frozen=True)
class RobotGeometry:
    """The Firebird V 2560 as its data sheet describes it (see config/arena.yaml for the sources)."""

    wheel_diameter_m: float
    wheel_base_m: float
    motor_rpm: float
    footprint_radius_m: float

    def __post_init__(self):
        for f in fields(self):
            _number("robot", f.name, getattr(self, f.name), positive=True)

    @classmethod
    def from_config(cls, cfg: Mapping | None = None, **overrides) -> "RobotGeometry":
        cfg = _config.load(ARENA_FILE) if cfg is None else cfg
        return _fill(cls, "robot", _section(cfg, "robot"), overrides)

    @property
    def wheel_speed_m_s(self) -> float:
        """Surface speed of a wheel at full PWM: rpm / 60 * pi * diameter."""
        return self.motor_rpm / 60.0 * math.pi * self.wheel_diameter_m

    @property
    def spin_rate_rad_s(self) -> float:
        """Turn rate of a spin in place (wheels at full speed in opposite directions)."""
        return 2.0 * self.wheel_speed_m_s / self.wheel_base_m

    def drive_time_per_cell(self, cell_size_m: float) -> float:
        """Seconds of ``forward`` that move the ideal robot exactly one cell."""
        return cell_size_m / self.wheel_speed_m_s

    def turn_time_per_45deg(self) -> float:
        """Seconds of a spin that turn the ideal robot exactly 45 degrees."""
        return (math.pi / 4.0) / self.spin_rate_rad_s


@dataclass(frozen=True)
class MotionNoise:
    """How the robot's motion departs from the ideal; all zero is the ideal robot."""

    battery_speed_sd: float      # 1: sd of a per-run common speed factor around 1 (charge, gearing)
    speed_mismatch_sd: float     # 1: sd of the per-run relative left-minus-right speed difference
    slip_mean: float             # 1: mean fraction of wheel travel lost to slip, per command
    slip_sd: float               # 1: its sd, per command
    turn_gain_sd: float          # 1: sd of a per-spin factor on the turn rate (over/undershoot)
    latency_mean_s: float        # s: mean delay from a byte's arrival to the motors
    latency_sd_s: float          # s: its sd (command timing jitter)
    spin_up_time_s: float        # s: time constant of a wheel reaching a commanded speed
    brake_time_s: float          # s: time constant of a wheel stopping on "stop" (motor braked)

    def __post_init__(self):
        for f in fields(self):
            _number("motion", f.name, getattr(self, f.name))
        if self.slip_mean >= 0.5:
            raise _config.ConfigError(f"motion.slip_mean must be below 0.5, got {self.slip_mean}")

    @classmethod
    def from_config(cls, world: str, cfg: Mapping | None = None, **overrides) -> "MotionNoise":
        if world not in WORLDS:
            raise ValueError(f"unknown world {world!r}; expected one of {', '.join(WORLDS)}")
        cfg = _config.load(ARENA_FILE) if cfg is None else cfg
        return _fill(cls, f"motion.{world}", _section(cfg, "motion", world), overrides)

    @classmethod
    def ideal(cls) -> "MotionNoise":
        return cls(**{f.name: 0.0 for f in fields(cls)})

    @property
    def is_ideal(self) -> bool:
        return all(getattr(self, f.name) == 0 for f in fields(self))


class _Pending(NamedTuple):
    at: float          # model time the command reaches the motors
    name: str
    left: float        # target wheel surface speeds, m/s (model time)
    right: float


class DiffDriveRobot:
    """The robot: commands in at wall-clock stamps, pose out.

    ``seed`` draws the per-run factors at construction and one slip, turn
    gain and latency per command, in command order, so a run is reproducible
    from its seed and its command times.
    """

    def __init__(self, geometry: RobotGeometry, noise: MotionNoise, cell_size_m: float,
                 x: float = 0.5, y: float = 0.5, heading: float = 0.0, *, seed=None,
                 time_scale: float = 1.0, start_time: float = 0.0, step_s: float = 0.002):
        _number("arena", "cell_size_m", cell_size_m, positive=True)
        _number("robot", "time_scale", time_scale, positive=True)
        _number("robot", "step_s", step_s, positive=True)
        self.geometry, self.noise = geometry, noise
        self.cell_size_m = float(cell_size_m)
        self.time_scale = float(time_scale)
        self.start_time = float(start_time)
        self.step_s = float(step_s)
        self._rng = np.random.default_rng(seed)
        battery = 1.0 + noise.battery_speed_sd * float(self._rng.standard_normal())
        mismatch = noise.speed_mismatch_sd * float(self._rng.standard_normal())
        battery, mismatch = min(max(battery, 0.5), 1.5), min(max(mismatch, -0.5), 0.5)
        #: Per-run factors on the left and right wheel speed (1, 1 for the ideal robot).
        self.wheel_gains = (battery * (1 + mismatch / 2), battery * (1 - mismatch / 2))
        self._v = geometry.wheel_speed_m_s
        self._half_base = geometry.wheel_base_m / 2.0
        self._m = 0.0                       # model time of the integrated state
        self._x, self._y, self._h = float(x), float(y), normalize(float(heading))
        self._vl = self._vr = 0.0           # wheel surface speeds now, m/s
        self._tl = self._tr = 0.0           # their targets
        self._braking = True                # the current target came from "stop"
        self._queue: deque[_Pending] = deque()
        self._last_effect = 0.0
        #: The command the motors follow now, and the last one received.
        self.current = "stop"
        self.last_received = "stop"
        self.odometer_m = 0.0               # distance travelled by the centre, metres
        self._listeners: list[Callable[[str, float], None]] = []

    # ----------------------------------------------------------------- clock
    def model_time(self, t: float) -> float:
        """Model seconds since the start of wall-clock time ``t``."""
        return (t - self.start_time) * self.time_scale

    def wall_time(self, m: float) -> float:
        return self.start_time + m / self.time_scale

    @property
    def pose(self) -> Pose:
        return Pose(self._x, self._y, self._h)

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """Left and right wheel surface speeds now, m/s of model time."""
        return self._vl, self._vr

    @property
    def at_rest(self) -> bool:
        """Stopped, with nothing more to come from the commands received so far."""
        return (not self._queue and self._tl == 0.0 and self._tr == 0.0
                and abs(self._vl) < _REST and abs(self._vr) < _REST)

    @property
    def stopped(self) -> bool:
        """Motors off and wheels still (commands may still be on their way)."""
        return self._tl == 0.0 and self._tr == 0.0 and abs(self._vl) < _REST and abs(self._vr) < _REST

    def on_command(self, listener: Callable[[str, float], None]) -> None:
        """Call ``listener(name, wall_time)`` each time a command reaches the motors."""
        self._listeners.append(listener)

    # -------------------------------------------------------------- commands
    def command(self, t: float, name: str) -> float:
        """A motor command received at wall time ``t``; returns the wall time it takes effect."""
        if name not in _DIRECTIONS:
            raise ValueError(f"unknown motor command {name!r}; expected one of {', '.join(COMMANDS)}")
        n = self.noise
        # Three draws per command whatever it is, so the stream stays aligned across command mixes.
        slip_z, gain_z, lat_z = (float(z) for z in self._rng.standard_normal(3))
        slip = min(max(n.slip_mean + n.slip_sd * slip_z, 0.0), 0.5)
        gain = max(1.0 + n.turn_gain_sd * gain_z, 0.1) if name in ("left", "right") else 1.0
        latency = max(n.latency_mean_s + n.latency_sd_s * lat_z, 0.0)
        # Commands reach the motors in order: a late byte cannot overtake an earlier one.
        at = max(self.model_time(t) + latency, self._m, self._last_effect)
        self._last_effect = at
        dl, dr = _DIRECTIONS[name]
        speed = self._v * (1.0 - slip) * gain
        gl, gr = self.wheel_gains
        self._queue.append(_Pending(at, name, dl * gl * speed, dr * gr * speed))
        self.last_received = name
        return self.wall_time(at)

    def place(self, t: float, x: float, y: float, heading: float) -> None:
        """Put the robot down at rest (a person placing it); pending commands are dropped."""
        self._m = max(self._m, self.model_time(t))
        self._x, self._y, self._h = float(x), float(y), normalize(float(heading))
        self.halt()

    def set_pose(self, x: float, y: float, heading: float) -> None:
        """Move the robot without touching its motors or pending commands (a correction)."""
        self._x, self._y, self._h = float(x), float(y), normalize(float(heading))

    def halt(self) -> None:
        """Stop dead now, dropping commands not yet applied (the robot is picked up)."""
        self._queue.clear()
        self._vl = self._vr = self._tl = self._tr = 0.0
        self._braking = True
        self.current = "stop"
        self._last_effect = self._m

    # ----------------------------------------------------------- integration
    def advance(self, t: float, guard: Guard | None = None) -> Verdict | None:
        """Integrate up to wall time ``t``; the pose is then :attr:`pose`.

        The pose lags ``t`` by less than one step (``step_s`` of model time):
        a step that would end after ``t`` is left for a later call, so calls
        at other times give the same path. ``guard(old, new)`` is asked about
        every step; a ``HALT`` or ``CONTACT`` stops the robot dead there and
        is returned. ``None``: integrated up to ``t``.
        """
        target = self.model_time(t)
        h = self.step_s
        while True:
            while self._queue and self._queue[0].at <= self._m + 1e-12:
                self._apply(self._queue.popleft())
            if self._m >= target - 1e-12:
                return None
            next_event = self._queue[0].at if self._queue else math.inf
            if self._tl == 0.0 and self._tr == 0.0 and abs(self._vl) < _REST and abs(self._vr) < _REST:
                # Nothing moves until the next command: jump instead of integrating.
                self._vl = self._vr = 0.0
                self._m = max(self._m, min(target, next_event))
                continue
            grid = (math.floor(self._m / h + 1e-9) + 1) * h
            end = min(grid, next_event)
            if end > target + 1e-12:
                return None
            verdict = self._step(end - self._m, guard)
            self._m = end
            if verdict in (Verdict.HALT, Verdict.CONTACT):
                self.halt()
                return verdict

    def _apply(self, cmd: _Pending) -> None:
        self._tl, self._tr = cmd.left, cmd.right
        self._braking = cmd.name == "stop"
        self.current = cmd.name
        for listener in self._listeners:
            listener(cmd.name, self.wall_time(cmd.at))

    def _wheel(self, v0: float, target: float, dt: float) -> tuple[float, float]:
        """(speed at the end, mean speed) of a wheel after ``dt`` of first-order lag."""
        tau = self.noise.brake_time_s if self._braking else self.noise.spin_up_time_s
        if tau <= 0.0:
            return target, target
        a = math.exp(-dt / tau)
        end = target + (v0 - target) * a
        return (0.0 if target == 0.0 and abs(end) < _REST else end), target + (v0 - target) * tau * (1.0 - a) / dt

    def _step(self, dt: float, guard: Guard | None) -> Verdict:
        vl1, ml = self._wheel(self._vl, self._tl, dt)
        vr1, mr = self._wheel(self._vr, self._tr, dt)
        dist = 0.5 * (ml + mr) * dt / self.cell_size_m          # cells along the arc
        turn = (ml - mr) * dt / (2.0 * self._half_base)          # radians, clockwise
        mid = self._h + 0.5 * turn
        chord = dist if abs(turn) < 1e-9 else dist * math.sin(0.5 * turn) / (0.5 * turn)
        old = Pose(self._x, self._y, self._h)
        new = Pose(self._x + chord * math.sin(mid), self._y - chord * math.cos(mid), normalize(self._h + turn))
        verdict = guard(old, new) if guard is not None else Verdict.ACCEPT
        if verdict == Verdict.CONTACT:
            return verdict
        if isinstance(verdict, Pose):
            new, verdict = verdict, Verdict.BLOCK   # the guard's own pose, e.g. slid along a wall
        elif verdict == Verdict.BLOCK:
            new = Pose(old.x, old.y, new.heading)   # wheels turn, the body stays against the wall
        self.odometer_m += math.hypot(new.x - old.x, new.y - old.y) * self.cell_size_m
        self._x, self._y, self._h = new
        self._vl, self._vr = vl1, vr1
        return verdict
