"""The serial port to the robot: open, write, read what came back. Nothing else.

Every failure (port missing, permission denied, unplugged, hung up, a write
that would block) becomes a :class:`SerialLinkError` naming the port, so the
node can close the link and reconnect from a timer. This module never exits
the process and never blocks for longer than ``write_timeout``.
"""

from __future__ import annotations

import errno
import termios

import serial

#: Causes a retry does not mend: a person has to act (add the user to group dialout, name a tty).
LASTING_ERRNOS = (errno.EACCES, errno.EPERM, errno.ENOTTY)


class SerialLinkError(OSError):
    """The serial link to the robot failed; the message names the port and the cause.

    ``lasting``: a retry will not mend it (permission denied, not a serial device), unlike a port
    that is not there yet, busy, or unplugged.
    """

    def __init__(self, message: str, lasting: bool = False):
        super().__init__(message)
        self.lasting = lasting


class SerialLink:
    """One serial port at ``baud`` 8N1, opened non-blocking for reads.

    ``exclusive`` (the bridge's way) locks the port so no second program can interleave bytes;
    a stop sent in a frozen bridge's place opens it without the lock, which the frozen bridge
    still holds.
    """

    def __init__(self, port: str, baud: int = 9600, write_timeout: float = 0.2, exclusive: bool = True):
        self.port = port
        self.baud = baud
        self.write_timeout = write_timeout
        self.exclusive = exclusive
        self._serial: serial.Serial | None = None

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    def open(self) -> None:
        """Open the port; SerialLinkError if it cannot be opened."""
        self.close()
        try:
            # exclusive: a second program on the same port would steal echoes and interleave bytes.
            self._serial = serial.Serial(
                port=self.port, baudrate=self.baud, bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE, stopbits=serial.STOPBITS_ONE,
                timeout=0, write_timeout=self.write_timeout, exclusive=self.exclusive)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._serial = None
            raise SerialLinkError(f"cannot open serial port {self.port} at {self.baud} baud: "
                                  f"{_reason(exc)}", lasting=_errno(exc) in LASTING_ERRNOS) from exc
        try:
            self._serial.reset_input_buffer()  # echoes left from a previous session are not ours
        except (serial.SerialException, OSError) as exc:
            self._fail("cannot reset input buffer of", exc)

    def write(self, data: bytes) -> None:
        """Write all of ``data``; SerialLinkError (and the link closed) on any failure."""
        port = self._require()
        try:
            # No flush(): it is tcdrain(), which may wait on the hardware; the driver has the bytes.
            written = port.write(data)
        except (serial.SerialException, OSError) as exc:
            self._fail("write to", exc)
        if written != len(data):
            self.close()
            raise SerialLinkError(f"write to serial port {self.port} sent {written} of {len(data)} bytes")

    def read_available(self) -> bytes:
        """The bytes received so far (possibly none); never waits."""
        port = self._require()
        try:
            return port.read(port.in_waiting or 1)
        except (serial.SerialException, OSError) as exc:
            self._fail("read from", exc)

    def close(self) -> None:
        port, self._serial = self._serial, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass  # closing a port that already vanished is not an error worth raising

    def _require(self) -> serial.Serial:
        if self._serial is None:
            raise SerialLinkError(f"serial port {self.port} is not open")
        return self._serial

    def _fail(self, what: str, exc: BaseException):
        self.close()
        raise SerialLinkError(f"{what} serial port {self.port} failed: {_reason(exc)}") from exc

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()


def _errno(exc: BaseException) -> int | None:
    inner = exc.__context__ if isinstance(exc.__context__, (OSError, termios.error)) else exc
    if isinstance(inner, termios.error):   # pyserial's tcgetattr on a file that is no terminal
        return inner.args[0] if inner.args and isinstance(inner.args[0], int) else None
    return getattr(inner, "errno", None) if isinstance(inner, OSError) else None


def _reason(exc: BaseException) -> str:
    if _errno(exc) == errno.ENOTTY:
        return "not a serial device (Inappropriate ioctl for device)"
    # pyserial wraps the OSError it caught; its strerror is the plain cause ("No such file or directory").
    inner = exc.__context__ if isinstance(exc.__context__, OSError) else exc
    if isinstance(inner, OSError) and inner.strerror and not isinstance(inner, serial.SerialException):
        return f"{inner.strerror} (errno {inner.errno})" if inner.errno else inner.strerror
    return str(exc) or type(exc).__name__
