"""A node's health as a ``diagnostic_msgs/DiagnosticStatus``, described without ROS.

Every gridnav node reports one :class:`Status` about once a second on ``diagnostics``
(:data:`gridnav_core.interfaces.DIAGNOSTICS`): its name, a level (OK, WARN, ERROR), a
one-line message and key values (``moves: 12``, ``connected: true``). This module builds
and checks them; :func:`gridnav_core.node.publish_diagnostics` turns them into messages
on a timer. No rclpy and no message import here, so the cores and their tests use it freely.

``diagnostic_updater`` is not on PyPI; this is the small part of it gridnav needs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping

#: diagnostic_msgs/DiagnosticStatus levels.
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVELS = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


@dataclass(frozen=True)
class Status:
    """One DiagnosticStatus: ``values`` are (key, text) pairs, in the order given."""

    name: str
    level: int
    message: str
    values: tuple[tuple[str, str], ...] = ()
    hardware_id: str = ""

    def value(self, key: str) -> str:
        """The text of ``key``; KeyError names the keys there are."""
        for k, v in self.values:
            if k == key:
                return v
        raise KeyError(f"{self.name} reports no {key!r}; it has {', '.join(k for k, _ in self.values)}")


def status(name: str, level: int, message: str, values: Mapping[str, Any] | None = None,
           hardware_id: str = "") -> Status:
    """A :class:`Status`; values are written with :func:`text` (``True`` -> ``true``, 0.123456 -> ``0.123``)."""
    if not name:
        raise ValueError("a diagnostic status needs a name")
    if level not in LEVELS:
        raise ValueError(f"diagnostic level must be one of {sorted(LEVELS)} ({', '.join(LEVELS.values())}), "
                         f"got {level!r}")
    return Status(name, level, str(message), tuple((str(k), text(v)) for k, v in (values or {}).items()),
                  str(hardware_id))


def text(value: Any) -> str:
    """How a value reads in a KeyValue: booleans as true/false, floats to 3 decimals, None as 'none'."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        written = f"{value:.3f}".rstrip("0").rstrip(".")
        return "0" if written == "-0" else written
    return str(value)


def worst(*levels: int) -> int:
    """The most severe of some levels (OK when none)."""
    return max(levels, default=OK)


class RateMeter:
    """Events per second of a running count, between two reports (frames per second).

    ``rate(total)`` gives the count's growth since the previous call over the time between
    the two; the first call measures from the meter's creation.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self.clock = clock
        self._time = clock()
        self._total = 0

    def rate(self, total: int) -> float:
        now = self.clock()
        elapsed, self._time = now - self._time, now
        grown, self._total = total - self._total, total
        return grown / elapsed if elapsed > 0 else 0.0
