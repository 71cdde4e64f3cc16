"""The Firebird V 2560 stock serial protocol: which byte means what, and the echo. No ROS, no serial.

The stock NEX Robotics serial firmware (9600 baud 8N1) takes single ASCII
bytes laid out like a numeric keypad: ``8`` forward, ``2`` back, ``4`` spin
left, ``6`` spin right, ``5`` stop. A byte sets the motor direction and holds
it until the next byte; the firmware echoes every byte it receives. The
bridge (:mod:`gridnav_firebird.bridge_node`) and the robot's emulator
(:mod:`gridnav_firebird.emulator`) both read the map from here; how a move
becomes timed bytes is :mod:`gridnav_firebird.motion`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

COMMANDS = ("forward", "back", "left", "right", "stop")
# The stock firmware's keypad bytes.
STOCK_BYTES = {"forward": "8", "back": "2", "left": "4", "right": "6", "stop": "5"}
BRIDGE_FILE = "firebird.yaml"       # the bridge's parameters hold the byte map (byte_forward, ...)
BRIDGE_NODE = "firebird_bridge"


class ProtocolError(ValueError):
    """A byte map, calibration, heading or action the protocol cannot use."""


def parse_byte(name: str, value) -> bytes:
    """One command byte from its configured spelling: a string of exactly one character.

    The character's code point (0..255) is the byte, so YAML ``"8"`` is 0x38 and
    ``"\\x05"`` (double-quoted YAML escape) is 0x05.
    """
    if not isinstance(value, str) or len(value) != 1 or ord(value) > 255:
        raise ProtocolError(f"byte for {name!r} must be a string of exactly one character "
                            f"(code 0..255), got {value!r}")
    return value.encode("latin-1")


@dataclass(frozen=True)
class ByteMap:
    """Which byte the firmware takes for each motor command."""

    forward: bytes = b"8"
    back: bytes = b"2"
    left: bytes = b"4"
    right: bytes = b"6"
    stop: bytes = b"5"

    def __post_init__(self):
        for name in COMMANDS:
            value = getattr(self, name)
            if not isinstance(value, bytes) or len(value) != 1:
                raise ProtocolError(f"byte for {name!r} must be a single byte, got {value!r}")
        seen: dict[bytes, str] = {}
        for name in COMMANDS:
            value = getattr(self, name)
            if value in seen:
                raise ProtocolError(f"commands {seen[value]!r} and {name!r} share the byte {value!r}")
            seen[value] = name

    @classmethod
    def from_strings(cls, strings: Mapping[str, str]) -> "ByteMap":
        """From ``{"forward": "8", ...}``; missing commands keep the stock byte."""
        unknown = sorted(set(strings) - set(COMMANDS))
        if unknown:
            raise ProtocolError(f"unknown motor command(s) {unknown}; known: {list(COMMANDS)}")
        return cls(**{name: parse_byte(name, value) for name, value in strings.items()})

    def command(self, byte: bytes) -> str | None:
        """The command name of a byte, or None if the firmware does not move on it."""
        for name in COMMANDS:
            if getattr(self, name) == byte:
                return name
        return None

    @classmethod
    def from_parameters(cls, params: Mapping | None = None) -> "ByteMap":
        """From the bridge's ``byte_*`` parameters (default: ``config/firebird.yaml``'s)."""
        if params is None:
            from gridnav_core import config
            params = config.ros_parameters(BRIDGE_FILE, BRIDGE_NODE)
        missing = [f"byte_{c}" for c in COMMANDS if f"byte_{c}" not in params]
        if missing:
            raise ProtocolError(f"the bridge's parameters lack {', '.join(missing)}")
        return cls.from_strings({c: params[f"byte_{c}"] for c in COMMANDS})


class EchoChecker:
    """Compares the firmware's echo with what was sent; never waits for it.

    ``sent`` queues bytes with their send time. ``received`` matches incoming
    bytes in order and returns those that echo nothing that was sent (line
    noise, a wrong baud rate, another program on the port). An echo that
    skips sent bytes (lost on a radio link) resynchronises and counts them in
    ``lost``. ``overdue(now, limit)`` counts sent bytes still without an echo
    ``limit`` seconds later.
    """

    def __init__(self, keep: int = 256):
        self._pending: list[tuple[bytes, float]] = []
        self._keep = keep
        self.matched = 0
        self.lost = 0

    def sent(self, data: bytes, now: float) -> None:
        self._pending.extend((data[i:i + 1], now) for i in range(len(data)))
        if len(self._pending) > self._keep:  # a silent firmware must not grow this forever
            self.lost += len(self._pending) - self._keep
            del self._pending[:-self._keep]

    def received(self, data: bytes) -> list[bytes]:
        unexpected = []
        for value in bytes(data):
            got = bytes([value])
            for i, (want, _) in enumerate(self._pending):
                if want == got:
                    self.lost += i
                    del self._pending[:i + 1]
                    self.matched += 1
                    break
            else:
                unexpected.append(got)
        return unexpected

    def overdue(self, now: float, limit: float) -> int:
        return sum(1 for _, t in self._pending if now - t > limit)

    def clear(self) -> None:
        self._pending.clear()
