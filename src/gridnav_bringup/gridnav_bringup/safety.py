"""What bringup does to stop the robot from outside the bridge: the stop byte in its place, and a stop key.

No ROS here: bringup wires these to its node and its children.

- :func:`send_stop` writes the firmware's stop byte to the robot's serial port itself, for a
  bridge that can no longer do it (dead, or frozen: no heartbeat). It opens the port without
  the exclusive lock, which a frozen bridge still holds, and opens it anew each time, which
  also works after the adapter was replugged.
- :class:`StopKey` reads bringup's own terminal: one key (Space) engages the latched
  emergency stop. The terminal is put in cbreak mode (keys arrive one by one, not echoed;
  Ctrl-C still interrupts) and given back as it was on every way out.
"""

from __future__ import annotations

import atexit
import os
import select
import sys
import termios
import threading
import time
import tty
from typing import Callable, Mapping

from gridnav_core import config

from .supervise import Waker

BRIDGE_NODE = "firebird_bridge"
STOP_KEY = b" "
STOP_KEY_NAME = "Space"


def send_stop(bridge_params: Mapping) -> tuple[str, str | None]:
    """Write the stop byte to the bridge's port: ``(port, None)``, or ``(port, why it could not)``.

    ``bridge_params`` are the bridge's own parameters as bringup gave them (its port, baud and
    byte map), over the defaults of config/firebird.yaml.
    """
    from gridnav_firebird.link import SerialLink, SerialLinkError
    from gridnav_firebird.protocol import BRIDGE_FILE, ByteMap, ProtocolError

    params = {**config.ros_parameters(BRIDGE_FILE, BRIDGE_NODE), **bridge_params}
    port = str(params.get("port"))
    try:
        link = SerialLink(port, int(params["baud"]), exclusive=False)
        with link:
            link.write(ByteMap.from_parameters(params).stop)
    except (SerialLinkError, ProtocolError, KeyError, ValueError) as exc:
        return port, str(exc)
    return port, None


class StopKey:
    """Space on this terminal calls ``on_stop()`` (from a thread of its own); the terminal is restored on close.

    Active only when stdin is a terminal; :attr:`active` says whether it is. ``on_stop`` must
    return quickly (it hands the stop to bringup's own loop).
    """

    def __init__(self, on_stop: Callable[[], None], stream=None):
        self.on_stop = on_stop
        self.presses: list[float] = []   # when each stop key was read (monotonic), for the drill
        self._stream = sys.stdin if stream is None else stream
        self._fd: int | None = None
        self._saved = None
        self._thread: threading.Thread | None = None
        self._waker: Waker | None = None
        try:
            fd = self._stream.fileno()
        except (AttributeError, OSError, ValueError):
            return
        if not os.isatty(fd):
            return
        try:
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd, termios.TCSANOW)
        except termios.error:
            self._saved = None
            return
        self._fd = fd
        atexit.register(self.close)   # a way out that skips bringup's own finally still gives it back
        self._waker = Waker()
        self._thread = threading.Thread(target=self._read, name="stop-key", daemon=True)
        self._thread.start()

    @property
    def active(self) -> bool:
        return self._fd is not None

    def _read(self) -> None:
        fd, wake = self._fd, self._waker.fd
        try:
            while True:
                ready, _, _ = select.select([fd, wake], [], [])
                if wake in ready:
                    return
                data = os.read(fd, 64)
                if not data:
                    return   # the terminal went away
                if STOP_KEY in data:
                    self.presses.append(time.monotonic())
                    self.on_stop()
        except OSError:
            return

    def suspend(self) -> None:
        """Give the terminal its own mode back for a while (the process is about to stop, say)."""
        if self._fd is not None and self._saved is not None:
            try:
                termios.tcsetattr(self._fd, termios.TCSANOW, self._saved)
            except termios.error:
                pass

    def close(self) -> None:
        """Stop reading and give the terminal back its mode; safe to call twice."""
        if self._waker is not None:
            self._waker.wake()
            if self._thread is not None:
                self._thread.join(1.0)
            self._waker.close()
            self._waker = None
        self.suspend()
        self._fd = None
