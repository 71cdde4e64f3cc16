"""Process supervision: the one way gridnav starts, watches and stops its processes.

Used by ``bringup`` (the graph), the quickstart (``make run``), ``transfer``
(several graphs) and the test harness (``test/launch_harness.py``):

- :func:`find_executable`: a gridnav executable next to this Python (what
  ``pip install`` writes) or on ``PATH``.
- :func:`claim_domain`: a ROS domain no other process of this machine holds,
  claimed with a file lock for as long as it is used (tests take 1..90,
  experiments 91..101, so neither hears the other).
- :class:`Process`: one child, started in its own process group (a Ctrl-C in
  the terminal reaches the supervisor only, which forwards one), its output to
  a file or to a line callback, stopped with SIGINT and killed after a
  deadline, and unable to outlive its supervisor: it inherits the read end of a
  *lifeline* pipe whose write end only the supervisor holds, so when the
  supervisor dies, even by SIGKILL, the child reads end-of-file and shuts down
  as on Ctrl-C (``gridnav_core.node`` watches it for every node).
- A child started with ``heartbeat_period`` writes a byte to a *heartbeat* pipe that often
  from its executor (``gridnav_core.node``); :class:`HeartbeatWatch` notices when the beats
  stop: a frozen (SIGSTOP) or hung process, which the lifeline and an exit status cannot show.
- A child reads no terminal: its stdin is ``/dev/null`` unless the caller hands one over.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable, Iterable, Mapping

import yaml

from gridnav_core.node import HEARTBEAT_ENV, LIFELINE_ENV

BIN = Path(sys.executable).parent
TEST_DOMAINS = range(1, 91)
TOOL_DOMAINS = range(91, 102)


class SuperviseError(Exception):
    """A process cannot be started as asked (no such executable, no free ROS domain)."""


def find_executable(name: str) -> str:
    here = BIN / name
    if here.is_file() and os.access(here, os.X_OK):
        return str(here)
    found = shutil.which(name)
    if found is None:
        raise SuperviseError(f"no executable {name!r} next to {sys.executable} or on PATH "
                             "(is its package installed? `make setup`)")
    return found


# ------------------------------------------------------------------ ROS domains
class DomainClaim:
    """A ROS domain held with an exclusive lock on a file in the temp folder until :meth:`release`."""

    def __init__(self, domain: int, handle):
        self.domain = domain
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()   # closing drops the lock
            self._handle = None

    def __int__(self) -> int:
        return self.domain


def _lock_path(domain: int) -> Path:
    return Path(tempfile.gettempdir()) / f"gridnav-ros-domain-{domain}.lock"


def claim_domain(band: Iterable[int] = TOOL_DOMAINS, start: int | None = None) -> DomainClaim:
    """The first free domain of ``band`` (from ``start`` on, wrapping round), locked for this process."""
    band = list(band)
    first = band.index(start) if start in band else 0
    for domain in band[first:] + band[:first]:
        handle = open(_lock_path(domain), "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainClaim(domain, handle)
    raise SuperviseError(f"all ROS domains {band[0]}..{band[-1]} are held by other gridnav processes of this "
                         "machine; wait for them to end or name a domain yourself")


def claim_domains(n: int, band: Iterable[int] = TOOL_DOMAINS) -> list[DomainClaim]:
    claims: list[DomainClaim] = []
    try:
        for _ in range(n):
            claims.append(claim_domain([d for d in band if d not in {c.domain for c in claims}]))
    except SuperviseError:
        for c in claims:
            c.release()
        raise SuperviseError(f"only {len(claims)} free ROS domains in {min(band)}..{max(band)}, and {n} are needed; "
                             "wait for the other experiments or pass --domain-id") from None
    return claims


def ros_env(domain_id: int | None = None, base: Mapping[str, str] | None = None, **extra: str) -> dict[str, str]:
    """The environment of a child: unbuffered output, and the domain when given."""
    env = dict(os.environ if base is None else base)
    env.update(PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0", RCUTILS_COLORIZED_OUTPUT="0")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env.update(extra)
    return env


def write_params_file(path: Path, params: Mapping, node: str = "/**") -> Path:
    """A ROS 2 parameter file giving ``params`` to ``node`` (all nodes by default)."""
    path.write_text(yaml.safe_dump({node: {"ros__parameters": dict(params)}}, sort_keys=False))
    return path


# ------------------------------------------------------------------ processes
class Lifeline:
    """A pipe whose read end every child inherits and whose write end only this process holds."""

    def __init__(self):
        self.read_fd, self.write_fd = os.pipe()
        os.set_inheritable(self.read_fd, True)
        os.set_inheritable(self.write_fd, False)

    def close(self) -> None:
        for fd in (self.read_fd, self.write_fd):
            try:
                os.close(fd)
            except OSError:
                pass


_lifeline: Lifeline | None = None


def lifeline() -> Lifeline:
    global _lifeline
    if _lifeline is None:
        _lifeline = Lifeline()
    return _lifeline


class Process:
    """One supervised child process (see the module's docstring)."""

    def __init__(self, argv: list[str], *, name: str | None = None, env: Mapping[str, str] | None = None,
                 cwd: str | os.PathLike | None = None, log_path: str | os.PathLike | None = None,
                 on_line: Callable[[str], None] | None = None, tie_to_supervisor: bool = True,
                 heartbeat_period: float | None = None, stdin=subprocess.DEVNULL,
                 on_exit: Callable[[], None] | None = None):
        self.argv = [str(a) for a in argv]
        self.name = name or Path(self.argv[0]).name
        env = dict(os.environ if env is None else env)
        pass_fds: tuple[int, ...] = ()
        if tie_to_supervisor:
            line = lifeline()
            env[LIFELINE_ENV] = str(line.read_fd)
            pass_fds = (line.read_fd,)
        #: The read end of the child's heartbeat pipe (None without one): see HeartbeatWatch.
        self.heartbeat_fd: int | None = None
        beat_write = None
        if heartbeat_period is not None:
            self.heartbeat_fd, beat_write = os.pipe()
            os.set_inheritable(beat_write, True)
            env[HEARTBEAT_ENV] = f"{beat_write}:{float(heartbeat_period):g}"
            pass_fds += (beat_write,)
        self.log_path = Path(log_path) if log_path else None
        self._log = open(self.log_path, "wb") if self.log_path else None
        stdout = self._log if self._log else (subprocess.PIPE if on_line else None)
        self.killed = False
        self.interrupted = False
        try:
            self.proc = subprocess.Popen(self.argv, stdin=stdin, stdout=stdout,
                                         stderr=subprocess.STDOUT if stdout else None,
                                         env=env, cwd=cwd, start_new_session=True, pass_fds=pass_fds,
                                         text=bool(on_line and not self._log), errors="replace" if on_line else None,
                                         bufsize=1 if on_line and not self._log else -1)
        finally:
            if beat_write is not None:
                os.close(beat_write)   # the child's alone: its exit is end-of-file here
        self._thread = None
        self._on_exit = on_exit
        if on_line and not self._log:
            self._thread = threading.Thread(target=self._copy, args=(on_line,), daemon=True)
            self._thread.start()
        _running.append(self)

    def _copy(self, on_line) -> None:
        for line in self.proc.stdout:
            on_line(line if line.endswith("\n") else line + "\n")
        # End of its output: the child is gone (or going). Tell the supervisor now, not at its next poll.
        if self._on_exit is not None:
            try:
                self.proc.wait(1.0)
            except subprocess.TimeoutExpired:
                pass
            self._on_exit()

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path else ""

    def signal(self, signum: int) -> None:
        if self.alive():
            try:
                self.proc.send_signal(signum)
            except ProcessLookupError:
                pass

    def interrupt(self) -> None:
        """SIGINT, as Ctrl-C in its terminal."""
        if self.alive():
            self.interrupted = True
            self.signal(signal.SIGINT)

    def wait(self, timeout: float | None = None) -> int | None:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float) -> int:
        """SIGINT, then SIGKILL of its whole tree if it has not exited within ``timeout``; its exit status."""
        self.interrupt()
        if self.wait(timeout) is None:
            self.kill()
        return self.proc.returncode

    def kill(self) -> None:
        """SIGKILL to the process and everything it started (whatever session they are in)."""
        if self.alive():
            self.killed = True
        for pid in [*descendants(self.proc.pid), self.proc.pid]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.proc.wait()

    def finish_output(self, timeout: float = 2.0) -> None:
        if self._thread is not None:
            self._thread.join(timeout)
        if self._log is not None:
            self._log.close()
            self._log = None
        if self.heartbeat_fd is not None:
            try:
                os.close(self.heartbeat_fd)
            except OSError:
                pass
            self.heartbeat_fd = None
        if self in _running:
            _running.remove(self)


_running: list[Process] = []


class Waker:
    """A self-pipe: a thread waiting in ``select`` on :attr:`fd` besides its own file wakes when
    :meth:`wake` is called, so it never waits on a file that is closed under it."""

    def __init__(self):
        self.fd, self._write = os.pipe()

    def wake(self) -> None:
        try:
            os.write(self._write, b"x")
        except OSError:
            pass

    def close(self) -> None:
        for fd in (self.fd, self._write):
            try:
                os.close(fd)
            except OSError:
                pass


class HeartbeatWatch:
    """Watches a child's heartbeat on a thread of its own; ``on_stall(gap)`` once if it stops.

    Armed by the first beat (a node beats once it spins; before that it cannot act). Two kinds of
    stall, each with its own deadline:

    - *stopped*: ``timeout`` seconds without a beat and the process is stopped (SIGSTOP, a
      debugger: state ``T`` in /proc). Nothing it could do would come late; it will do nothing.
    - *not beating*: ``hang_timeout`` seconds without a beat while it runs or sleeps: a hang in a
      callback, or a starvation too long to wait out. A loaded machine can keep a healthy process
      off the CPU for a few tenths of a second; that alone must not kill the bridge.

    End-of-file (the child exited) ends the watch quietly: an exit is seen elsewhere.
    ``longest_gap`` is the longest wait between two beats so far (how close healthy runs come);
    ``stalled`` and ``stalled_reason`` say what tripped the watch.
    """

    def __init__(self, process: Process, timeout: float, on_stall: Callable[[float], None],
                 hang_timeout: float | None = None, clock: Callable[[], float] = time.monotonic):
        if process.heartbeat_fd is None:
            raise ValueError(f"{process.name} was started without a heartbeat")
        hang_timeout = timeout if hang_timeout is None else hang_timeout
        if not 0 < timeout <= hang_timeout:
            raise ValueError(f"heartbeat timeouts must be positive with the hang timeout at least the stop timeout, "
                             f"got {timeout} and {hang_timeout}")
        self.process, self.timeout, self.on_stall, self.clock = process, float(timeout), on_stall, clock
        self.hang_timeout = float(hang_timeout)
        self.beats = 0
        self.longest_gap = 0.0
        self.stalled: float | None = None   # the gap that tripped the watch
        self.stalled_reason = ""
        self._last: float | None = None
        self._waker: Waker | None = Waker()
        self._thread = threading.Thread(target=self._watch, name=f"heartbeat-{process.name}", daemon=True)
        self._thread.start()

    def _next_check(self, now: float) -> float:
        """Seconds to wait for a beat before looking again."""
        if self._last is None:
            return 0.5
        gap = now - self._last
        if gap < self.timeout:
            return self.timeout - gap
        # Past the stop deadline: look at the process's state often, up to the hang deadline.
        return max(min(self.timeout / 6, self._last + self.hang_timeout - now), 0.0)

    def _watch(self) -> None:
        import select

        fd, wake = self.process.heartbeat_fd, self._waker.fd
        try:
            while True:
                ready, _, _ = select.select([fd, wake], [], [], self._next_check(self.clock()))
                now = self.clock()
                if wake in ready:
                    return
                if ready:
                    data = os.read(fd, 4096)
                    if not data:
                        return   # the child exited: that is seen elsewhere
                    if self._last is not None:
                        self.longest_gap = max(self.longest_gap, now - self._last)
                    self._last = now
                    self.beats += len(data)
                    continue
                if self._last is None or not self.process.alive():
                    continue
                gap = now - self._last
                if gap >= self.timeout and process_state(self.process.pid) in ("T", "t"):
                    reason = "stopped"
                elif gap >= self.hang_timeout:
                    reason = "running but not beating"
                else:
                    continue
                self.stalled, self.stalled_reason = gap, reason
                self.on_stall(gap)
                return
        except OSError:
            return

    def close(self) -> None:
        """Stop watching (before the process's finish_output closes the pipe)."""
        if self._waker is not None:
            self._waker.wake()
            self._thread.join(2.0)
            self._waker.close()
            self._waker = None


def running() -> list[Process]:
    """The processes started here that have not been finished with."""
    return list(_running)


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (children first found deepest last), from /proc."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        for task in Path(f"/proc/{parent}/task").glob("*"):
            try:
                children = [int(c) for c in (task / "children").read_text().split()]
            except (OSError, ValueError):
                continue
            for child in children:
                if child not in found:
                    found.append(child)
                    todo.append(child)
    return found


def process_state(pid: int) -> str | None:
    """The state letter of ``pid`` in /proc (R running, S sleeping, T stopped, Z zombie...), None if gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def gone(pid: int) -> bool:
    """True once ``pid`` no longer runs (a zombie counts as gone)."""
    state = process_state(pid)
    return state is None or state in ("Z", "X")


def run_to_end(argv: list[str], *, name: str | None = None, env: Mapping[str, str] | None = None,
               cwd: str | os.PathLike | None = None, stop_timeout: float = 30.0) -> int:
    """Run one command in the foreground until it ends; Ctrl-C or SIGTERM here stops it cleanly.

    Its output goes straight to this terminal. The exit status is the command's, or 130 when it
    was stopped by a signal to this process (it may have exited 0, having saved its work: the
    caller must still not go on as if it had finished).
    """
    proc = Process(argv, name=name, env=env, cwd=cwd, stdin=None)   # in the foreground: it keeps the terminal
    asked_at: list[float] = []

    def forward(signum, frame):
        if not asked_at:
            asked_at.append(time.monotonic())
        proc.interrupt()
    previous = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while proc.wait(0.2) is None:
            if asked_at and time.monotonic() > asked_at[0] + stop_timeout:
                proc.kill()
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        proc.finish_output()
    return 130 if asked_at else proc.returncode
