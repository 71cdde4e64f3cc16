"""The camera driver's logic: what the source is, when to (re)open it, which frames go out. No ROS.

The ``camera`` node (:mod:`gridnav_perception.camera_node`) is this module plus topics:

- :func:`parse_source` reads the ``source`` parameter: a V4L2 device (``/dev/video0``, or an
  index such as ``0``), a video file, or a stream URL (``rtsp://``, ``http://``...).
- :class:`Link` is the retry state machine: connecting (an attempt every ``retry_period_s``),
  streaming, or ended (a file that has played out). It writes the log lines: one when a
  source cannot be opened, one more only when the reason changes or ``remind_s`` has passed.
- :class:`FramePacer` lets frames out at ``rate_hz`` on average: a file is read at that
  rate; a live camera delivers at its own, and the frames between two slots are skipped.
- :func:`fit_frame` makes any picture OpenCV reads an 8-bit BGR frame of the asked size.
- :class:`CameraReader` runs all of it on a thread of its own, so a camera that blocks in
  ``read()`` (a V4L2 timeout is 10 s) or a stream that takes seconds to connect never stalls
  the node's executor, and each frame goes out the moment it is read: a timer would add up
  to a whole frame period of latency. ``opener`` is injectable, so tests drive it with fakes.
  It can be held (:meth:`CameraReader.hold`): the source open, no frame read (a camera node
  that is configured but not active).
"""

from __future__ import annotations

import collections
import math
import os
import re
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, NamedTuple

import cv2
import numpy as np

from gridnav_core.camera_info import CameraInfo

DEVICE, FILE, STREAM = "device", "file", "stream"
CONNECTING, STREAMING, ENDED = "connecting", "streaming", "ended"


class SourceError(ValueError):
    """A ``source`` that names nothing that could ever be opened (a user error: exit 2)."""


@dataclass(frozen=True)
class Source:
    kind: str            # device | file | stream
    target: int | str    # what cv2.VideoCapture opens: a device index or path, a file path, a URL
    label: str           # how log lines and diagnostics name it (a URL's password hidden)

    @property
    def retried(self) -> bool:
        """A device may be plugged in later and a stream come back; a file that is not there won't."""
        return self.kind != FILE


def parse_source(text: str) -> Source:
    """The :class:`Source` a ``source`` parameter names; SourceError when it names none."""
    text = text.strip()
    if not text:
        raise SourceError("source is empty; give a camera (/dev/video0, or an index such as 0), "
                          "a video file or a stream URL (rtsp://...)")
    if text.isdigit():
        return Source(DEVICE, int(text), f"/dev/video{text}" if sys.platform.startswith("linux") else
                      f"camera {text}")
    scheme, sep, rest = text.partition("://")
    if sep and re.fullmatch(r"[A-Za-z][A-Za-z0-9+.-]*", scheme):
        if scheme.lower() == "file":
            return _file(rest)
        return Source(STREAM, text, _hide_password(text))
    if text.startswith("/dev/"):
        return Source(DEVICE, text, text)
    return _file(text)


def _file(path: str) -> Source:
    if not path:
        raise SourceError("source file:// names no file")
    return Source(FILE, path, path)


def _hide_password(url: str) -> str:
    """rtsp://user:secret@host/x -> rtsp://user:***@host/x: log lines are read by many."""
    return re.sub(r"^([^:/]+://[^:/@]+):[^@/]*@", r"\1:***@", url)


def check_file(source: Source) -> None:
    """SourceError unless a file source names a readable file (a typo is not retried)."""
    if source.kind != FILE:
        return
    path = Path(source.target)
    if not path.exists():
        raise SourceError(f"source {source.label}: no such file (a camera is /dev/videoN or an index such as 0, "
                          f"a stream a URL such as rtsp://host/path)")
    if not path.is_file():
        raise SourceError(f"source {source.label} is not a file")
    if not os.access(path, os.R_OK):
        raise SourceError(f"source {source.label}: permission denied")


def check_device(source: Source) -> str | None:
    """For a V4L2 device: why it cannot be opened yet (it is not there: worth waiting for), or None.

    SourceError when it is there but may not be opened (a permission: waiting will not mend it).
    """
    if source.kind != DEVICE or not sys.platform.startswith("linux"):
        return None
    path = source.target if isinstance(source.target, str) else f"/dev/video{source.target}"
    if not os.path.exists(path):
        return why_not_opened(source)
    if not os.access(path, os.R_OK | os.W_OK):
        raise SourceError(f"cannot open camera {source.label}: {why_not_opened(source)}")
    return None


def why_not_opened(source: Source) -> str:
    """The likeliest reason OpenCV could not open ``source``, in words."""
    if source.kind == STREAM:
        return "cannot connect (host down, wrong URL, or the stream is not running)"
    if source.kind == FILE:
        return "OpenCV cannot read a video from it (not a video, or a codec it lacks)"
    path = source.target if isinstance(source.target, str) else f"/dev/video{source.target}"
    if sys.platform.startswith("linux"):
        if not os.path.exists(path):
            return "no such device (unplugged? `ls /dev/video*` lists the cameras)"
        if not os.access(path, os.R_OK | os.W_OK):
            return f"permission denied on {path} (is this user in the 'video' group?)"
    return "the device is there but does not open (in use by another program, or not a camera)"


# ------------------------------------------------------------------ retrying
class Link:
    """Connecting, streaming or ended; when the next attempt is due, and what to log about it.

    Each method returns the line to log (or None): a failed attempt is logged once, then only
    when its reason changes or every ``remind_s`` seconds, so a camera that is unplugged for
    an hour leaves a few lines, not 3600.
    """

    def __init__(self, source: Source, retry_period_s: float, remind_s: float = 30.0):
        self.source = source
        self.retry_period_s = retry_period_s
        self.remind_s = remind_s
        self.state = CONNECTING
        self.next_attempt = 0.0        # the first attempt is due at once
        self.failed_attempts = 0       # in a row, since the source was last open
        self.reconnects = 0            # times it was opened again after having been open
        self.was_open = False
        self._reason: str | None = None
        self._said_at = -math.inf

    def due(self, now: float) -> bool:
        return self.state == CONNECTING and now >= self.next_attempt

    def wait(self, now: float) -> float:
        """Seconds until the next attempt is due (0: now)."""
        return max(0.0, self.next_attempt - now)

    def open_failed(self, now: float, reason: str) -> str | None:
        self.failed_attempts += 1
        self.next_attempt = now + self.retry_period_s
        if reason != self._reason:
            self._reason, self._said_at = reason, now
            return f"cannot open {self.source.label}: {reason}; retrying every {self.retry_period_s:g} s"
        if now - self._said_at >= self.remind_s:
            self._said_at = now
            return (f"still cannot open {self.source.label} ({reason}) after {self.failed_attempts} attempts; "
                    f"retrying every {self.retry_period_s:g} s")
        return None

    def opened(self, now: float) -> str:
        if self.was_open:
            self.reconnects += 1
        verb = "reopened" if self.was_open else "opened"
        tries = f" after {self.failed_attempts} failed attempt(s)" if self.failed_attempts else ""
        self.state, self.was_open, self.failed_attempts, self._reason = STREAMING, True, 0, None
        return f"{verb} {self.source.label}{tries}"

    def lost(self, now: float, reason: str) -> str:
        """The source stopped delivering (unplugged, the stream dropped): reopen it, first at once."""
        self.state = CONNECTING
        self.next_attempt = now
        self._reason, self._said_at = None, -math.inf
        return f"lost {self.source.label}: {reason}; reconnecting every {self.retry_period_s:g} s"

    def end(self) -> None:
        self.state = ENDED


class FramePacer:
    """Frames at ``rate_hz`` on average, in slots ``1 / rate_hz`` apart.

    A frame is due from a quarter period before its slot (a camera at exactly the rate, with
    jitter, keeps every frame); the slots follow the schedule, not the arrivals, so the rate
    does not drift, except that after a stall of more than a period the schedule restarts
    from now rather than letting a burst catch up.
    """

    SLACK = 0.25

    def __init__(self, rate_hz: float):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number of frames per second, got {rate_hz}")
        self.period = 1.0 / rate_hz
        self.next: float | None = None

    def due(self, now: float) -> bool:
        return self.next is None or now >= self.next - self.SLACK * self.period

    def wait(self, now: float) -> float:
        """Seconds until a frame is due (0: now)."""
        return 0.0 if self.next is None else max(0.0, self.next - self.SLACK * self.period - now)

    def take(self, now: float) -> None:
        """A frame went out at ``now``: book the next slot."""
        late = self.next is None or now - self.next >= self.period
        self.next = (now if late else self.next) + self.period


# ------------------------------------------------------------------ frames
class FrameError(ValueError):
    pass


def fit_frame(frame: np.ndarray, width: int = 0, height: int = 0) -> np.ndarray:
    """An 8-bit BGR frame of ``width`` x ``height`` (0: as it is; one 0 keeps the aspect ratio).

    Grey and BGRA pictures are converted, 16-bit ones scaled to 8 bits.
    """
    if not isinstance(frame, np.ndarray) or frame.ndim not in (2, 3) or frame.size == 0:
        raise FrameError(f"the source gave no picture (got {getattr(frame, 'shape', type(frame).__name__)})")
    if frame.dtype == np.uint16:
        frame = (frame >> 8).astype(np.uint8)
    elif frame.dtype != np.uint8:
        raise FrameError(f"the source gives {frame.dtype} pixels; only 8 and 16 bits are read")
    channels = 1 if frame.ndim == 2 else frame.shape[2]
    if channels == 1:
        frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    elif channels == 4:
        frame = cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
    elif channels != 3:
        raise FrameError(f"the source gives {channels}-channel pixels; expected 1, 3 or 4")
    size = target_size(frame.shape[1], frame.shape[0], width, height)
    if size != (frame.shape[1], frame.shape[0]):
        frame = cv2.resize(frame, size, interpolation=cv2.INTER_AREA)
    return frame


def target_size(width: int, height: int, want_width: int, want_height: int) -> tuple[int, int]:
    """(width, height) of a ``width`` x ``height`` frame scaled to the wanted size (0: as is / keep aspect)."""
    if want_width and want_height:
        return want_width, want_height
    if want_width:
        return want_width, max(1, round(height * want_width / width))
    if want_height:
        return max(1, round(width * want_height / height)), want_height
    return width, height


def camera_info_fields(calibration: CameraInfo | None, width: int, height: int) -> CameraInfo:
    """What ``camera/camera_info`` says for a ``width`` x ``height`` frame: the calibration (its camera_info
    file) when it belongs to frames of that size, else the size alone (K zeros: uncalibrated, REP 104)."""
    if calibration is not None and (calibration.width, calibration.height) == (width, height):
        return calibration
    return CameraInfo.uncalibrated(width, height)


# ------------------------------------------------------------------ the reader
@dataclass(frozen=True)
class CaptureSettings:
    rate_hz: float
    width: int = 0
    height: int = 0
    loop: bool = True
    retry_period_s: float = 1.0
    remind_s: float = 30.0
    fourcc: str = ""


def open_capture(source: Source, settings: CaptureSettings):
    """An opened ``cv2.VideoCapture`` of ``source`` (a device asked for the settings' size,
    rate and format), or None."""
    if source.kind == DEVICE:
        api = cv2.CAP_V4L2 if sys.platform.startswith("linux") else cv2.CAP_ANY
        cap = cv2.VideoCapture(source.target, api)
        if cap.isOpened():
            if settings.fourcc:
                cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*settings.fourcc))
            if settings.width:
                cap.set(cv2.CAP_PROP_FRAME_WIDTH, settings.width)
            if settings.height:
                cap.set(cv2.CAP_PROP_FRAME_HEIGHT, settings.height)
            cap.set(cv2.CAP_PROP_FPS, settings.rate_hz)
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)   # the newest frame, not one queued behind others
    else:
        cap = cv2.VideoCapture(source.target)
    if not cap.isOpened():
        cap.release()
        return None
    return cap


class Event(NamedTuple):
    level: str    # info | warning | error
    text: str


class CameraReader:
    """Opens ``source``, reads it on a thread and hands each frame due to ``deliver(frame)``.

    What happened is queued as :class:`Event` lines (:meth:`take_events`), for the node to
    log from its own thread. A device or stream that cannot be opened, or stops delivering,
    is retried every ``retry_period_s``; a file that ends plays again (``loop``) or ends the
    reading: "ended", with a line saying so.
    """

    def __init__(self, source: Source, settings: CaptureSettings, deliver: Callable[[np.ndarray], None],
                 opener: Callable = open_capture, clock: Callable[[], float] = time.monotonic, capture=None):
        self.source = source
        self.settings = settings
        self.deliver = deliver
        self.opener = opener
        self.clock = clock
        self.link = Link(source, settings.retry_period_s, settings.remind_s)
        self.pacer = FramePacer(settings.rate_hz)
        self.frames = 0            # frames delivered
        self.frames_read = 0       # frames read (delivered, or skipped between two slots)
        self.loops = 0             # times a file was played again from its start
        self.frame_size: tuple[int, int] | None = None   # (width, height) as delivered
        self._since_open = 0
        self._cap = capture        # opened beforehand (a file, checked at start-up)
        self._events: collections.deque[Event] = collections.deque(maxlen=100)
        self._stop = threading.Event()
        self._held = False
        self._changed = threading.Event()   # hold() and stop() wake a reader that waits held
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        if capture is not None:
            self._say("info", self.link.opened(clock()))

    @property
    def state(self) -> str:
        return self.link.state

    @property
    def connected(self) -> bool:
        return self.link.state == STREAMING

    def start(self, held: bool = False) -> None:
        """Start the thread; ``held``: open the source, but read no frame until :meth:`hold` (False)."""
        self._held = held
        self._thread.start()

    def hold(self, held: bool) -> None:
        """Stop reading frames (True: the source stays open, or keeps being opened) or read again."""
        self._held = held
        self._changed.set()

    @property
    def held(self) -> bool:
        return self._held

    def stop(self, timeout: float = 2.0) -> bool:
        """Stop the thread; True if it ended within ``timeout`` (a read stuck in a driver may not)."""
        self._stop.set()
        self._changed.set()
        if self._thread.is_alive():
            self._thread.join(timeout)
        if self._thread.is_alive():
            return False
        self._release()
        return True

    def take_events(self) -> list[Event]:
        out = []
        while self._events:
            out.append(self._events.popleft())
        return out

    # ------------------------------------------------------------ the thread
    def _run(self) -> None:
        while not self._stop.is_set():
            self.step()

    def step(self) -> None:
        """One turn of the reader: an attempt to open, a wait, or one frame read."""
        now = self.clock()
        link = self.link
        if link.state == ENDED:
            self._stop.wait(1.0)
            return
        if link.state == CONNECTING:
            if not link.due(now):
                self._stop.wait(link.wait(now))
                return
            cap = self.opener(self.source, self.settings)
            if cap is None:
                line = link.open_failed(self.clock(), why_not_opened(self.source))
                if line:
                    self._say("error", line)
                return
            self._cap, self._since_open = cap, 0
            self._say("info", link.opened(self.clock()))
            return
        if self._held:
            # Held (a camera node that is not active): open, but nothing read. A file does not
            # play on meanwhile, and the pacer starts its slots anew from the first frame after.
            self._changed.wait()
            self._changed.clear()
            return
        if self.source.kind == FILE and not self.pacer.due(now):
            self._stop.wait(self.pacer.wait(now))   # a file is read no faster than it is published
            return
        ok, frame = self._cap.read()
        if self._stop.is_set():
            return
        if ok and frame is not None:
            self._frame(frame)
        else:
            self._no_frame()

    def _frame(self, frame) -> None:
        self.frames_read += 1
        self._since_open += 1
        now = self.clock()
        if not self.pacer.due(now):
            return      # a camera faster than rate_hz: this one falls between two slots
        try:
            frame = fit_frame(frame, self.settings.width, self.settings.height)
        except FrameError as exc:
            self._say("error", f"{self.source.label}: {exc}")
            return
        self.pacer.take(now)
        size = (frame.shape[1], frame.shape[0])
        if size != self.frame_size:
            self.frame_size = size
            self._say("info", f"{self.source.label}: {size[0]}x{size[1]} frames, published at up to "
                              f"{self.settings.rate_hz:g} per second")
        self.frames += 1
        self.deliver(frame)

    def _no_frame(self) -> None:
        now = self.clock()
        if self.source.kind != FILE:
            self._release()
            self._say("error", self.link.lost(now, "no frame could be read (unplugged, or the stream stopped)"))
            return
        if self._since_open == 0:
            self._say("error", f"{self.source.label}: no frame could be read from the file; nothing is published")
            self.link.end()
            return
        if not self.settings.loop:
            self._say("warning", f"{self.source.label} ended after {self._since_open} frames; no more frames "
                                 "are published (loop:=true plays it again)")
            self.link.end()
            return
        self.loops += 1
        self._since_open = 0
        if not self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0):   # a format that cannot seek: open it again
            self._release()
            self._cap = self.opener(self.source, self.settings)
            if self._cap is None:
                self._say("error", f"{self.source.label}: cannot open the file again at its end; "
                                   "nothing more is published")
                self.link.end()
                return
        if self.loops == 1:
            self._say("info", f"{self.source.label}: end of the file, playing it again from the start (loop)")

    def _release(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def _say(self, level: str, text: str) -> None:
        self._events.append(Event(level, text))
