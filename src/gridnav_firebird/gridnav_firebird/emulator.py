"""The robot side of the Firebird V serial link, on a pseudo-terminal. No ROS.

What the stock NEX Robotics serial firmware does with the bytes it receives,
so that the bridge can drive a simulated robot through a real serial device:
:class:`FirmwareEmulator` opens a pty pair, exposes the slave path
(``/dev/pts/N``) for the bridge to open as its ``port``, echoes every byte
back like the firmware, and decodes the bytes into timestamped motor commands
(``forward``, ``back``, ``left``, ``right``, ``stop``). The sim node polls it
and integrates the motion; no kinematics here.

``command_timeout_s`` models a firmware change that the stock firmware lacks: the motors
stop by themselves once no byte has arrived for that long while they run (docs/firebird.md,
"Safety"). 0, the default, is the stock firmware: a motion byte stays in force until the next.

The byte map is the protocol's (:class:`gridnav_firebird.protocol.ByteMap`,
read from the bridge's own ``byte_*`` parameters in ``config/firebird.yaml``),
so the bridge and the robot it talks to can never disagree.
"""

from __future__ import annotations

import errno
import os
import termios
import time
import tty
from typing import Callable

from .protocol import COMMANDS, ByteMap


class CommandDecoder:
    """Bytes in, motor commands out, like the firmware's receive interrupt.

    Each byte is one command; a byte the map does not know is ignored by the
    firmware (the buzzer keys ``7``/``9`` included), and counted in ``unknown``.
    """

    def __init__(self, byte_map: ByteMap | None = None):
        self.byte_map = byte_map if byte_map is not None else ByteMap.from_parameters()
        self._lookup = {getattr(self.byte_map, name)[0]: name for name in COMMANDS}
        self.unknown = 0
        self.received = 0

    def feed(self, data: bytes) -> list[str]:
        commands = []
        for value in data:
            self.received += 1
            name = self._lookup.get(value)
            if name is None:
                self.unknown += 1
            else:
                commands.append(name)
        return commands


class FirmwareEmulator:
    """A pty whose far end behaves like the robot's serial firmware.

    ``device_path`` is what the bridge opens. ``poll(now)`` reads whatever
    arrived (never blocks), echoes it, and returns ``[(now, command), ...]``:
    all bytes of one poll share its timestamp, so poll at least as often as
    the timing resolution the simulation needs (the bridge's own resolution
    is 10 ms). The emulator keeps its own handle on the slave open, so the
    device stays up while the bridge closes and reopens it.
    """

    def __init__(self, byte_map: ByteMap | None = None, echo: bool = True,
                 clock: Callable[[], float] = time.monotonic, command_timeout_s: float = 0.0):
        self._master = self._slave = None
        if not (command_timeout_s >= 0):
            raise ValueError(f"command_timeout_s must be 0 (none) or positive, got {command_timeout_s}")
        self.decoder = CommandDecoder(byte_map)
        self.echo = echo
        self.clock = clock
        self.echo_dropped = 0
        self.command_timeout_s = float(command_timeout_s)
        self.timeouts = 0                  # stops the command timeout made
        self._running = False              # the last command was a motion
        self._last_byte_at: float | None = None
        master, slave = os.openpty()
        try:
            # Raw: no line editing, no CR/LF translation, no echo by the tty layer itself
            # (the echo is the firmware's, done by poll()).
            tty.setraw(slave)
            attrs = termios.tcgetattr(slave)
            attrs[4] = attrs[5] = termios.B9600  # ispeed, ospeed: the firmware's 9600 8N1
            attrs[2] = (attrs[2] & ~(termios.CSIZE | termios.PARENB | termios.CSTOPB)) | termios.CS8
            termios.tcsetattr(slave, termios.TCSANOW, attrs)
            os.set_blocking(master, False)
        except Exception:
            os.close(master)
            os.close(slave)
            raise
        self._master, self._slave = master, slave
        self.device_path = os.ttyname(slave)

    @property
    def closed(self) -> bool:
        return self._master is None

    def poll(self, now: float | None = None) -> list[tuple[float, str]]:
        """Motor commands received since the last poll, stamped ``now`` (default: the clock)."""
        if self._master is None:
            raise ValueError("FirmwareEmulator is closed")
        data = self._read_all()
        stamp = self.clock() if now is None else now
        out = []
        if (self.command_timeout_s and self._running and self._last_byte_at is not None
                and stamp - self._last_byte_at > self.command_timeout_s):
            # The firmware's timer ran out before this poll: the motors stopped (seen at this poll).
            self._running = False
            self.timeouts += 1
            out.append((stamp, "stop"))
        if not data:
            return out
        if self.echo:
            self._write(data)
        self._last_byte_at = stamp
        commands = self.decoder.feed(data)
        if commands:
            self._running = commands[-1] != "stop"
        return out + [(stamp, command) for command in commands]

    def _read_all(self) -> bytes:
        chunks = []
        while True:
            try:
                chunk = os.read(self._master, 4096)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno == errno.EIO:  # no slave open: nothing to read
                    break
                raise
            if not chunk:
                break
            chunks.append(chunk)
        return b"".join(chunks)

    def send(self, data: bytes) -> int:
        """Bytes from the robot's side of the line (line noise, another firmware's chatter); how many went out."""
        if self._master is None:
            raise ValueError("FirmwareEmulator is closed")
        sent = 0
        while sent < len(data):
            try:
                sent += os.write(self._master, data[sent:])
            except BlockingIOError:
                break   # the bridge is not reading fast enough: the rest is lost, as on a real line
        return sent

    def _write(self, data: bytes) -> None:
        try:
            sent = os.write(self._master, data)
        except (BlockingIOError, OSError):
            sent = 0  # the bridge is not reading; real firmware would lose these too
        self.echo_dropped += len(data) - sent

    def close(self) -> None:
        """Close both ends: the bridge sees the device hang up, as on an unplugged cable."""
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()


class RecordingFirmware:
    """A firmware emulator read by a thread of its own, which keeps every command with its time.

    For tools and tests that stand in for the robot and must know what reached it, and when:
    :meth:`snapshot` is ``[(monotonic time, command), ...]``; :meth:`wait_for` waits on it with a deadline.
    """

    def __init__(self, byte_map: ByteMap | None = None, period: float = 0.002, command_timeout_s: float = 0.0):
        import threading

        self.emulator = FirmwareEmulator(byte_map, command_timeout_s=command_timeout_s)
        self.device_path = self.emulator.device_path
        self._commands: list[tuple[float, str]] = []
        self._changed = threading.Condition()
        self._period = period
        self._running = True
        self._thread = threading.Thread(target=self._read, name="firmware", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while self._running:
            try:
                got = self.emulator.poll()
            except (OSError, ValueError):
                return
            if got:
                with self._changed:
                    self._commands.extend(got)
                    self._changed.notify_all()
            time.sleep(self._period)

    def snapshot(self) -> list[tuple[float, str]]:
        with self._changed:
            return list(self._commands)

    def wait_for(self, predicate: Callable[[list], object], timeout: float):
        """The first truthy ``predicate(log)`` within ``timeout`` seconds, else None."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                found = predicate(self._commands)
                if found:
                    return found
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._changed.wait(left)

    def close(self) -> None:
        self._running = False
        self._thread.join(1.0)
        self.emulator.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class LineTap(RecordingFirmware):
    """A recording firmware that passes every command on to another robot's port: the line tapped.

    For tools and tests that must see every byte the bridge sends while a robot (the sim's emulated
    firmware) still moves by them: the bridge opens :attr:`device_path`; each command is recorded
    with its time, as :class:`RecordingFirmware` does, and written on to the port given to
    :meth:`connect` (commands that came before are passed on then, in order). The far end's echoes
    are read and dropped (the bridge has its echo from this end).
    """

    def __init__(self, byte_map: ByteMap | None = None, period: float = 0.002):
        import threading

        self._out: int | None = None
        self._queued: list[str] = []
        self._out_lock = threading.Lock()
        super().__init__(byte_map, period)
        self._bytes = {name: getattr(self.emulator.decoder.byte_map, name) for name in COMMANDS}

    def connect(self, port: str) -> None:
        """Pass the commands on to ``port`` (a serial device: the sim's pseudo-terminal)."""
        fd = os.open(port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(fd)
        with self._out_lock:
            self._out = fd
            queued, self._queued = self._queued, []
            self._forward(queued)

    def _forward(self, commands: list[str]) -> None:
        if self._out is None:
            self._queued.extend(commands)
            return
        data = b"".join(self._bytes[c] for c in commands)
        while data:
            try:
                data = data[os.write(self._out, data):]
            except BlockingIOError:
                time.sleep(0.001)
        try:
            while os.read(self._out, 4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def _read(self) -> None:
        while self._running:
            try:
                got = self.emulator.poll()
            except (OSError, ValueError):
                return
            if got:
                with self._out_lock:
                    try:
                        self._forward([command for _, command in got])
                    except OSError:   # the far end went away (the sim stopped): keep recording
                        self._out = None
                with self._changed:
                    self._commands.extend(got)
                    self._changed.notify_all()
            time.sleep(self._period)

    def close(self) -> None:
        super().close()
        with self._out_lock:
            if self._out is not None:
                os.close(self._out)
                self._out = None
