"""What every gridnav node shares: parameters from YAML, the discovery default, and its ``main``.

This module imports rclpy; the pure cores never import it.

- :func:`declare_parameters` declares a node's parameters with the defaults of
  its YAML file and refuses unknown, missing or mistyped ones by name.
- :func:`run` is every node's ``main``: it checks the command line, starts
  rclpy, builds one node or several (a composed process, one executor), spins
  until Ctrl-C, SIGTERM or shutdown, and tears down. A problem the user caused
  ends in one ``error:`` line and exit status 2, never a traceback.
- The graph is reachable from this host only unless the environment says
  otherwise (:func:`apply_discovery_default`; docs/security.md).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable, Mapping, Sequence

import yaml

from . import config

#: The discovery range a gridnav process uses unless ROS_AUTOMATIC_DISCOVERY_RANGE is set.
DEFAULT_DISCOVERY_RANGE = "LOCALHOST"
#: The file descriptor of a supervisor's lifeline pipe (gridnav_bringup.supervise): end-of-file
#: on it means the supervisor is gone, and the process shuts down as on Ctrl-C.
LIFELINE_ENV = "GRIDNAV_LIFELINE_FD"
#: ``FD:PERIOD`` of a supervisor's heartbeat pipe (gridnav_bringup.supervise): the node writes a
#: byte to FD every PERIOD seconds from its executor, so a frozen or hung process is noticed.
HEARTBEAT_ENV = "GRIDNAV_HEARTBEAT"
#: The lab console's token, when whoever starts the console must know it first (the quickstart
#: prints the console's URL before the graph starts); otherwise the console makes a random one.
#: An environment variable, not a parameter: `ros2 param get` would show a parameter to the graph.
CONSOLE_TOKEN_ENV = "GRIDNAV_CONSOLE_TOKEN"


#: Parameters every rclpy node declares itself; a `ros2 param dump` file lists them, and it
#: must load back.
RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")


class ParameterError(ValueError):
    """An unknown parameter, a value of the wrong type, or a malformed command line."""


#: The Fast DDS profile of a graph that is not opened: shared memory and loopback UDP only.
LOCALHOST_PROFILE = "fastdds_localhost.xml"
#: The environment variables Fast DDS reads a profile file from (2.x, and the newer name).
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def graph_opened(environ: Mapping[str, str]) -> bool:
    """Did the user open the graph to other hosts (static peers, or a range beyond this host)?"""
    return bool(environ.get("ROS_STATIC_PEERS", "").strip()) or \
        environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", DEFAULT_DISCOVERY_RANGE).strip().upper() != "LOCALHOST"


def apply_discovery_default(environ: dict | None = None) -> None:
    """Keep the graph on this host unless the user chose otherwise.

    The PyPI Fast DDS has no DDS-Security, so anyone who can reach the graph can publish
    ``/action``; by default only processes of this host can. ``ROS_AUTOMATIC_DISCOVERY_RANGE``
    (SUBNET, SYSTEM_DEFAULT, ...) and ``ROS_STATIC_PEERS`` opt in to a network.

    The LOCALHOST range alone is not enough: the sockets still listen on every interface, and
    a process elsewhere that names this host in its own ``ROS_STATIC_PEERS`` was heard. So a
    graph that is not opened also gets config/fastdds_localhost.xml (shared memory and
    loopback UDP only), unless the user named a Fast DDS profile of their own. An opened graph
    never inherits that default from the process that started it.
    """
    environ = os.environ if environ is None else environ
    environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", DEFAULT_DISCOVERY_RANGE)
    try:
        ours = str(config.config_path(LOCALHOST_PROFILE))
    except config.ConfigError:
        return   # an install without the file: the range alone, as before
    given = [name for name in PROFILE_VARIABLES if environ.get(name)]
    if graph_opened(environ):
        for name in given:
            if environ[name] == ours:
                del environ[name]   # set for a closed graph by whoever started this process
    elif not given:
        environ[PROFILE_VARIABLES[0]] = ours


def new_context(domain_id: int | None = None, args: Sequence[str] | None = None, signal_handlers: bool = False):
    """An initialised rclpy context of its own (tools, probes, bringup's watcher)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    apply_discovery_default()
    take_back_sigint()
    context = rclpy.Context()
    rclpy.init(args=list(args or []), context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.ALL if signal_handlers else SignalHandlerOptions.NO)
    return context


def call_service(client, request, timeout: float):
    """Call a service from a thread other than the one spinning the client's node.

    TimeoutError names the service when it is not there or does not answer in ``timeout`` s.
    """
    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"service {client.srv_name} not available within {timeout} s")
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"service {client.srv_name} did not answer within {timeout} s")
        time.sleep(0.01)
    return future.result()


# ------------------------------------------------------------------ parameters
def declare_parameters(node, yaml_file: str | os.PathLike, descriptions: Mapping[str, str],
                       any_type: tuple[str, ...] = (), runtime: tuple[str, ...] = ()) -> SimpleNamespace:
    """Declare the node's parameters with defaults from a YAML parameter file.

    ``yaml_file`` is a file of the config folder (``"sim.yaml"``) or a path.
    ``descriptions`` names every parameter the node has (and says what it is);
    a default missing from the YAML, an override the node does not have, or
    an override of the wrong type raises :class:`ParameterError`. Parameters in
    ``any_type`` accept any type (e.g. ``obstacles``: 4 or ``random``). An
    integer given for a float parameter is accepted as a float. Parameters the
    node reads only at start are declared read-only, so ``ros2 param set`` on
    them fails with the reason; those in ``runtime`` may be set while it runs.
    Returns the values as attributes.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    defaults = config.ros_parameters(yaml_file, node.get_name())
    missing = sorted(set(descriptions) - set(defaults))
    extra = sorted(set(defaults) - set(descriptions))
    if missing or extra:
        raise ParameterError(f"{yaml_file} for node {node.get_name()!r}: "
                             f"missing defaults {missing}, undocumented {extra}")
    overrides = {name: p.value for name, p in node._parameter_overrides.items()  # rclpy keeps them here
                 if not name.startswith("qos_overrides.") and name not in RCLPY_PARAMETERS}
    unknown = sorted(set(overrides) - set(descriptions))
    if unknown:
        raise ParameterError(f"unknown parameter(s) {', '.join(unknown)} for node {node.get_name()!r}; "
                             f"known: {', '.join(sorted(descriptions))}")
    values = {}
    for name, default in defaults.items():
        value = overrides.get(name, default)
        if name not in any_type:
            value = _coerce(node.get_name(), name, default, value)
        descriptor = ParameterDescriptor(description=descriptions[name], dynamic_typing=name in any_type,
                                         read_only=name not in runtime)
        node.declare_parameter(name, value, descriptor, ignore_override=True)
        values[name] = value
    return SimpleNamespace(**values)


def _coerce(node: str, name: str, default: Any, value: Any) -> Any:
    if isinstance(default, bool) or isinstance(value, bool):
        if isinstance(default, bool) and isinstance(value, bool):
            return value
    elif isinstance(default, float) and isinstance(value, (int, float)):
        return float(value)
    elif isinstance(default, int) and isinstance(value, int):
        return value
    elif isinstance(default, str) and isinstance(value, str):
        return value
    elif isinstance(default, list) and isinstance(value, (list, tuple)):
        return list(value)
    raise ParameterError(f"parameter {name!r} of node {node!r} must be {type(default).__name__} "
                         f"(like its default {default!r}), got {type(value).__name__} {value!r}")


def require(condition: bool, node: str, message: str) -> None:
    """A parameter check: ParameterError ``"<node>: <message>"`` unless ``condition``."""
    if not condition:
        raise ParameterError(f"{node}: {message}")


def check_command_line(args: Sequence[str]) -> None:
    """Refuse what rcl would refuse with a traceback, or take silently: a malformed or repeated ``-p``.

    rcl reads ``-p name:=value`` with the value as YAML; a form it cannot read raises deep in
    ``rclpy.init``, and a parameter given twice silently takes one of the two.
    """
    seen: dict[str, str] = {}
    in_ros_args = False
    i = 0
    args = list(args)
    while i < len(args):
        arg = args[i]
        if arg == "--ros-args":
            in_ros_args = True
        elif arg == "--":
            in_ros_args = False
        elif in_ros_args and arg in ("-p", "--param"):
            if i + 1 >= len(args):
                raise ParameterError(f"{arg} needs NAME:=VALUE after it")
            _check_param(args[i + 1], seen)
            i += 1
        elif in_ros_args and arg in ("--params-file",) and i + 1 < len(args):
            path = Path(args[i + 1])
            if not path.is_file():
                raise ParameterError(f"--params-file {path}: no such file")
            try:
                config.read_yaml(path)
            except config.ConfigError as exc:
                raise ParameterError(str(exc)) from None
            i += 1
        i += 1


def _check_param(text: str, seen: dict[str, str]) -> None:
    name, sep, value = text.partition(":=")
    if not sep or not name:
        raise ParameterError(f"-p {text!r} is not NAME:=VALUE (for example -p episodes:=500)")
    if value == "":
        raise ParameterError(f"-p {text!r} gives {name} no value (for an empty string: -p \"{name}:=''\")")
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError:
        parsed = {}
    scalar = (bool, int, float, str)
    readable = (isinstance(parsed, scalar) or isinstance(parsed, list) and parsed
                and any(all(isinstance(v, t) and (t is not int or not isinstance(v, bool)) for v in parsed)
                        for t in scalar))
    if not readable:
        raise ParameterError(f"-p {text!r}: {value!r} is not a readable value: a number, true/false, a string, "
                             f"or a list of one of those (quote a string: -p \"{name}:='{value}'\")")
    if name in seen:
        raise ParameterError(f"parameter {name} is given twice (-p {seen[name]} and -p {text}); give it once")
    seen[name] = text


# ------------------------------------------------------------------ logging
MAX_LINE = 400   # characters of one log line; a flood of garbage must not become one huge line


class LogThrottle:
    """At most one log line per kind of problem per ``period`` seconds, each kind on its own clock.

    rclpy's own throttle keys on the call site, so one site logging several kinds would hide all
    but the first; this keys on the kind, counts what it held back, and caps the line length.
    """

    def __init__(self, period: float, clock: Callable[[], float] = time.monotonic):
        self.period = period
        self.clock = clock
        self._last: dict[str, float] = {}
        self.suppressed: dict[str, int] = {}

    def line(self, kind: str, text: str) -> str | None:
        """The line to log now for ``kind``, or None while its period has not passed."""
        now = self.clock()
        last = self._last.get(kind)
        if last is not None and now - last < self.period:
            self.suppressed[kind] = self.suppressed.get(kind, 0) + 1
            return None
        self._last[kind] = now
        held = self.suppressed.pop(kind, 0)
        if held:
            text = f"{text} ({held} more like it in the last {now - last:.0f} s)"
        if len(text) <= MAX_LINE:
            return text
        suffix = f"... [{len(text)} chars]"
        return text[:MAX_LINE - len(suffix)] + suffix


def throttled(node, throttle: LogThrottle, kind: str, text: str, error: bool = False) -> None:
    """Log ``text`` through ``throttle`` (warning, or error)."""
    line = throttle.line(kind, text)
    if line is not None:
        if error:
            node.get_logger().error(line)
        else:
            node.get_logger().warning(line)


# ------------------------------------------------------------------ diagnostics
def publish_diagnostics(node, period_s: float, report: Callable[[], Any]):
    """Publish ``report()`` (a :class:`gridnav_core.diagnostics.Status`) on ``diagnostics`` every
    ``period_s`` seconds of steady time; 0 turns it off. Returns the publisher, or None when off.

    ``period_s`` is the node's ``diagnostics_period_s``: a negative or non-finite one is a
    ParameterError that names it.
    """
    from rclpy.clock import Clock, ClockType

    from . import interfaces as ifc

    if not (math.isfinite(period_s) and period_s >= 0):
        raise ParameterError(f"{node.get_name()}: diagnostics_period_s must be 0 (off) or a positive number "
                             f"of seconds, got {period_s}")
    if period_s == 0:
        return None
    topic = ifc.DIAGNOSTICS
    publisher = node.create_publisher(topic.msg_type, topic.name, topic.pub_qos())

    def tick() -> None:
        publisher.publish(diagnostics_message([report()], node.get_clock().now().to_msg()))
    # Steady time: a node under use_sim_time still reports while its clock stands still.
    node.create_timer(period_s, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    return publisher


def diagnostics_message(statuses, stamp=None):
    """A ``diagnostic_msgs/DiagnosticArray`` of :class:`gridnav_core.diagnostics.Status` objects."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray(status=[
        DiagnosticStatus(level=bytes([s.level]), name=s.name, message=s.message, hardware_id=s.hardware_id,
                         values=[KeyValue(key=k, value=v) for k, v in s.values]) for s in statuses])
    if stamp is not None:
        msg.header.stamp = stamp
    return msg


def read_diagnostics(msg) -> list:
    """The :class:`gridnav_core.diagnostics.Status` objects of a DiagnosticArray (tools, tests)."""
    from .diagnostics import Status

    return [Status(s.name, s.level[0] if isinstance(s.level, bytes) else int(s.level), s.message,
                   tuple((kv.key, kv.value) for kv in s.values), s.hardware_id) for s in msg.status]


# ------------------------------------------------------------------ running
def watch_lifeline(on_lost: Callable[[], None] | None = None, grace: Callable[[], float] = lambda: 0.0) -> bool:
    """Shut this process down when its supervisor dies; True if it has one.

    A thread waits on the lifeline pipe named by ``GRIDNAV_LIFELINE_FD``; at end-of-file it
    waits ``grace()`` seconds and then calls ``on_lost`` (default: SIGTERM to itself, which
    :func:`run` turns into a clean shutdown).
    """
    text = os.environ.pop(LIFELINE_ENV, "")
    try:
        fd = int(text)
        os.fstat(fd)
    except (ValueError, OSError):
        return False
    os.set_inheritable(fd, False)   # the lifeline is this process's, not its own children's

    def wait() -> None:
        try:
            while os.read(fd, 1):
                pass
        except OSError:
            pass
        time.sleep(max(0.0, grace()))
        (on_lost or (lambda: os.kill(os.getpid(), signal.SIGTERM)))()
    threading.Thread(target=wait, name="lifeline", daemon=True).start()
    return True


def start_heartbeat(node) -> bool:
    """Beat on the supervisor's heartbeat pipe (``GRIDNAV_HEARTBEAT``) from ``node``'s executor; True if asked.

    The beat is a steady-clock timer of the executor that runs the node's own callbacks, so it
    stops when they stop: a frozen process, or an executor stuck in a callback.
    """
    from rclpy.clock import Clock, ClockType

    text = os.environ.pop(HEARTBEAT_ENV, "")
    fd_text, _, period_text = text.partition(":")
    try:
        fd, period = int(fd_text), float(period_text)
        os.fstat(fd)
    except (ValueError, OSError):
        return False
    if not (math.isfinite(period) and period > 0):
        return False
    os.set_inheritable(fd, False)   # this process's, not its own children's
    os.set_blocking(fd, False)

    def beat() -> None:
        try:
            os.write(fd, b".")
        except BlockingIOError:
            pass   # the watcher is behind and the pipe is full: it has beats enough to read
        except OSError:
            timer.cancel()   # the supervisor is gone; the lifeline ends this process
    timer = node.create_timer(period, beat, clock=Clock(clock_type=ClockType.STEADY_TIME))
    return True


def log(node, text: str, error: bool = False) -> None:
    """A log line that still comes out after Ctrl-C, when the context is shut down and the
    logger cannot reach ``/rosout``."""
    try:
        if node.context.ok():
            (node.get_logger().error if error else node.get_logger().info)(text)
            return
    except Exception:   # a logger of a context that is going away
        pass
    try:
        print(f"[{'ERROR' if error else 'INFO'}] [{node.get_name()}]: {text}", file=sys.stderr, flush=True)
    except OSError:   # nobody reads our output any more (the supervisor died with the pipe)
        pass


def run(*factories: Callable[..., Any], args=None) -> int:
    """Init rclpy, build the node(s), spin until Ctrl-C, SIGTERM or shutdown, tear down; the exit status.

    Several factories build several nodes in this one process with one executor (a composed
    mode); each is called with ``context=``. A node may define ``close()`` for what must
    happen on the way out (a robot's stop command); it runs before the node is destroyed, in
    whatever lifecycle state a managed node is in. A managed node with ``autostart`` is configured
    and then activated before the spinning starts (:func:`gridnav_core.managed.start`). A
    node that does its own work between callbacks (the trainer) defines ``work()``: it is
    called in a loop, with callbacks served in between, until it returns False; its
    ``status`` (default 0) becomes the exit status.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from . import managed

    argv = list(sys.argv if args is None else args)
    try:
        check_command_line(argv)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    apply_discovery_default()
    take_back_sigint()   # until the handler below is in place
    context = rclpy.Context()
    try:
        rclpy.init(args=argv, context=context)
    except Exception as exc:   # rcl's argument parser: whatever check_command_line did not foresee
        print(f"error: cannot read the command line: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    # SIGTERM (a supervisor, `kill`) ends the node as Ctrl-C does, with its close(); by
    # default it would end the process on the spot, and a bridge would send no stop. Both
    # also raise a flag that the loop reads: a KeyboardInterrupt raised while rclpy's bindings
    # convert a message comes out as their RuntimeError, and the stop would be lost.
    _STOP_REQUESTED.clear()
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    # A node whose supervisor dies (bringup killed) shuts down the same way. A node may ask to
    # stay ``orphan_grace_s`` longer (the sim, which is the robot here, waits for the bridge's stop).
    nodes: list = []
    watch_lifeline(grace=lambda: max((getattr(n, "orphan_grace_s", 0.0) for n in nodes), default=0.0))
    status = 0
    executor = SingleThreadedExecutor(context=context)
    try:
        for make in factories:
            nodes.append(make(context=context))
            executor.add_node(nodes[-1])
        start_heartbeat(nodes[0])   # beats in every lifecycle state: it shows the process is alive
        if any(managed.is_managed(n) for n in nodes):
            managed.start(nodes)    # autostart: configure all, then activate all
        workers = [n for n in nodes if getattr(n, "work", None) is not None]
        if not workers:
            while context.ok() and not _STOP_REQUESTED.is_set():
                # A bounded wait, so a Python signal handler (SIGTERM) runs within 0.1 s
                # even in a node with no timer.
                _spin_once(executor, context, nodes[0], 0.1)
        else:
            while context.ok() and not _STOP_REQUESTED.is_set() and all(n.work() for n in workers):
                _spin_once(executor, context, nodes[0], 0)
            status = max(getattr(n, "status", 0) for n in workers)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, config.ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        status = 2
    except OSError as exc:   # the disk is full, a folder went read-only: a user's problem, one line
        print(f"error: {exc}", file=sys.stderr)
        status = 1
    finally:
        for node in reversed(nodes):
            close = getattr(node, "close", None)
            if close is not None:
                try:
                    close()
                except KeyboardInterrupt:   # a second Ctrl-C during close: finish tearing down
                    pass
                except OSError as exc:      # a full disk or a vanished folder while saving
                    log(node, f"{exc}", error=True)
                    status = status or 1
            status = max(status, getattr(node, "status", 0))
        executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return status


_SPIN_ERRORS = LogThrottle(2.0)


def _spin_once(executor, context, node, timeout: float) -> None:
    """One turn of the executor. rclpy itself can fail to take a message (a RuntimeError from
    its bindings, seen on a loaded machine while the context shut down): on the way out that
    ends the loop quietly; otherwise it is logged, throttled, and the node goes on."""
    from rclpy.executors import ExternalShutdownException
    try:
        executor.spin_once(timeout_sec=timeout)
    except ExternalShutdownException:
        raise
    except RuntimeError as exc:   # rclpy's bindings and RCLError; a callback's own bugs still end the node
        if _STOP_REQUESTED.is_set():
            raise KeyboardInterrupt from exc   # the signal's own exception, swallowed by the bindings
        if not context.ok():
            return
        throttled(node, _SPIN_ERRORS, "spin", f"the executor failed: {type(exc).__name__}: {exc}; going on",
                  error=True)


def spin_in_background(executor, context, period: float = 0.05):
    """Spin ``executor`` on a daemon thread until ``context`` shuts down: the node of a tool or a
    test that waits on events from its main thread. The started thread."""

    def spin() -> None:
        while context.ok():
            try:
                executor.spin_once(timeout_sec=period)
            except Exception:  # noqa: BLE001: shutting down under the spin; anything else is a bug
                if not context.ok():
                    return
                raise
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    return thread


def take_back_sigint() -> None:
    """A background job of a script starts with SIGINT ignored, and its children inherit that;
    but SIGINT is how a supervisor (bringup, a test) asks a node to stop cleanly: take it back."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


# Set by SIGINT and SIGTERM in a node process (run()); see there.
_STOP_REQUESTED = threading.Event()


def _interrupt(signum=None, frame=None):
    _STOP_REQUESTED.set()
    raise KeyboardInterrupt
