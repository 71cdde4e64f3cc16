"""firebird_bridge: absolute-heading actions in, Firebird V motor bytes out.

Reads ``action`` (heading 0..7) and ``robot_pose``; publishes ``move_done``
(moves completed) and ``firebird/status`` (idle, moving, disconnected, estop, inactive):
types and QoS in :mod:`gridnav_core.interfaces`, the table in docs/interfaces.md.

A managed (lifecycle) node (:mod:`gridnav_core.managed`, docs/firebird.md "States"):
configure checks the parameters and opens the port (a port that is not there yet is retried
every ``reconnect_period``; a permission denied fails the configure, with the reason); activate
takes actions from then on and sends nothing itself; deactivate drops the move under way, sends
the stop byte and holds it (the watchdog repeats it); cleanup stops and closes the port. While
it is not active the status says ``inactive`` and every action is refused. With ``autostart``
(the default) it configures and activates itself at start; bringup starts it without and drives
the transitions. The emergency stop, the status and the watchdog's stop work in every state.

The emergency stop (``firebird/estop``) is latched: a stop byte at once, every action
refused until released, and a release never moves the robot (the agent stays paused
until a person resumes it). The bridge engages it itself when a drive went the wrong way:
the poses before and after it, more than 90 degrees from the heading it drove on.
During a move the motion byte in force is written again every ``resend_period``, so a
firmware with a command timeout keeps a healthy move going and stops a stalled one.

Each executed move (and the played part of one cut short) goes out on ``firebird/move`` (JSON:
the turn, the cells driven, when), for a mapper's dead reckoning. With ``turn_look_drive`` (the
on-board graph) an action the robot does not face only turns it; one it faces drives.

Callbacks only store. One motion timer plays the plan of the current move
(:class:`~gridnav_firebird.motion.PlanRun`) byte by byte at its times; a
tick timer runs the watchdog and reads the firmware's echo; a reconnect
timer reopens the port. All timers run on the steady clock, so the motion
timing is wall time even under ``use_sim_time``.
"""

from __future__ import annotations

import math
import time

import json

from geometry_msgs.msg import Pose2D
from rclpy.clock import Clock, ClockType
from std_msgs.msg import String, UInt32

from gridnav_core import diagnostics, interfaces as ifc
from gridnav_core.managed import ManagedNode, TransitionError
from gridnav_core.node import LogThrottle, declare_parameters, log, publish_diagnostics, run, throttled

from . import motion, protocol
from .link import SerialLink, SerialLinkError

NODE_NAME = "firebird_bridge"
PARAMETER_FILE = "firebird.yaml"
TIME_QUANTUM = 0.01   # s: resolution of the plan's durations (and about that of the timers)
ECHO_TIMEOUT = 1.0    # s: sent bytes without an echo after this long get one warning

DESCRIPTIONS = {
    "port": "serial device of the robot (USB or XBee adapter), e.g. /dev/ttyUSB0",
    "baud": "baud rate of the firmware's UART (8N1), bit/s",
    "byte_forward": "one-character string: the firmware's drive-forward byte",
    "byte_back": "one-character string: the firmware's drive-back byte",
    "byte_left": "one-character string: the firmware's spin-left (anticlockwise) byte",
    "byte_right": "one-character string: the firmware's spin-right (clockwise) byte",
    "byte_stop": "one-character string: the firmware's stop byte",
    "turn_time_per_45deg": "seconds of spinning that turn the robot 45 degrees",
    "drive_time_per_cell": "seconds of driving forward that cover one cell",
    "pause_after_turn": "seconds stopped between the turn and the drive (0: none)",
    "min_turn_time": "turns shorter than this many seconds are skipped",
    "initial_heading": "heading at start-up, radians clockwise from north, for dead reckoning",
    "cmd_timeout": "watchdog: seconds without an action after which stop is sent (and repeated while idle)",
    "reconnect_period": "seconds between attempts to open a missing or dropped port",
    "pose_timeout": "seconds a /robot_pose stays fresh enough to give the heading",
    "aim": "heading: turn to the action's heading and drive 1 (1.41) cells; cell_centre: turn and drive to the "
           "centre of the action's cell from the measured position (needs /robot_pose)",
    "resend_period": "seconds between two writes of the motion byte in force during a move, for a firmware with a "
                     "command timeout (keep it at most half that timeout); 0: each byte once",
    "heading_check_min_cells": "after a drive that moved the measured position at least this many cells, a "
                               "displacement more than 90 deg from the heading driven on engages the emergency stop; "
                               "0: no check",
    "turn_look_drive": "true: an action the robot does not face only turns it (the on-board camera looks, the agent "
                       "confirms), one it faces drives; false: turn and drive",
    "diagnostics_period_s": "seconds between two /diagnostics reports; 0: none",
    "autostart": "configure and activate at start (a lifecycle node on its own); false: wait for a manager "
                 "(bringup, `ros2 lifecycle set`)",
}
AIMS = ("heading", "cell_centre")
#: Cells between two consecutive poses during one move beyond which the robot was picked up (or
#: an episode set up anew): such a move's displacement says nothing about its heading.
POSE_JUMP = 1.0

IDLE, MOVING, DISCONNECTED, ESTOP, INACTIVE = (ifc.FIREBIRD_IDLE, ifc.FIREBIRD_MOVING, ifc.FIREBIRD_DISCONNECTED,
                                               ifc.FIREBIRD_ESTOP, ifc.FIREBIRD_INACTIVE)


class FirebirdBridge(ManagedNode):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        # Declared now (the parameter services answer in every state), read and checked by configure.
        self.params = declare_parameters(self, PARAMETER_FILE, DESCRIPTIONS)
        self.autostart = self.params.autostart
        self.link: SerialLink | None = None      # from configure to cleanup
        self.echo = protocol.EchoChecker()
        self.byte_map: protocol.ByteMap | None = None

        self._pending: tuple[int, float] | None = None   # (action, arrival), stored by the callback
        self._pose: tuple[float, float, float, float] | None = None   # (theta, x, y, arrival)
        self._run: motion.PlanRun | None = None
        # The drive check: the pose a move started from and the heading it drives on, and the
        # positions the camera reported while it was played (stored by the pose callback).
        self._drive_from: tuple[float, float, float] | None = None
        self._move_poses: list[tuple[float, float]] = []
        self.estop_reason = ""
        self._last_activity = time.monotonic()            # last action or last stop sent
        self.moves_done = 0
        self._baseline_sent = False
        self._status = None
        self._closed = False
        self.estopped = False
        self._device_timers: list = []
        self._refusals = LogThrottle(1.0)        # one line per kind of refused action per second
        self._line_noise = LogThrottle(5.0)
        self.errors = 0            # serial errors: failed opens and lost links (diagnostics)
        self.last_byte: bytes | None = None

        # Plain publishers and the stop's service: the status and the emergency stop work in every state.
        self.pub_done = self.create_publisher(UInt32, ifc.MOVE_DONE.name, ifc.MOVE_DONE.pub_qos())
        self.pub_status = self.create_publisher(String, ifc.FIREBIRD_STATUS.name, ifc.FIREBIRD_STATUS.pub_qos())
        self.pub_move = self.create_publisher(String, ifc.FIREBIRD_MOVE.name, ifc.FIREBIRD_MOVE.pub_qos())
        self._move_started = 0.0   # ROS clock seconds when the move under way began
        self.create_subscription(ifc.ACTION.msg_type, ifc.ACTION.name, self._on_action, ifc.ACTION.sub_qos())
        self.create_subscription(Pose2D, ifc.ROBOT_POSE.name, self._on_pose, ifc.ROBOT_POSE.sub_qos())
        self.create_service(ifc.ESTOP.srv_type, ifc.ESTOP.name, self._on_estop)
        publish_diagnostics(self, self.params.diagnostics_period_s, self._report)
        self._update_status()
        # Said now, before the executor and its heartbeat run: rclpy's first log line of a process
        # costs tens of milliseconds (it inspects the caller's source), which configure must not add.
        self.say_unconfigured()

    # ------------------------------------------------------------ lifecycle
    def configure(self) -> None:
        """Check the parameters, open the port (or wait for it: retried every reconnect_period)."""
        p = self.params
        try:
            byte_map = protocol.ByteMap.from_parameters(vars(p))
            self.calibration = motion.Calibration(
                turn_time_per_45deg=p.turn_time_per_45deg, drive_time_per_cell=p.drive_time_per_cell,
                pause_after_turn=p.pause_after_turn, min_turn_time=p.min_turn_time, time_quantum=TIME_QUANTUM)
            self.tracker = motion.HeadingTracker(p.initial_heading)
        except protocol.ProtocolError as exc:
            raise TransitionError(str(exc)) from None
        for name in ("cmd_timeout", "reconnect_period", "pose_timeout"):
            if not (math.isfinite(getattr(p, name)) and getattr(p, name) > 0):
                raise TransitionError(f"{name} must be a positive number of seconds, got {getattr(p, name)}")
        for name in ("resend_period", "heading_check_min_cells"):
            if not (math.isfinite(getattr(p, name)) and getattr(p, name) >= 0):
                raise TransitionError(f"{name} must be 0 (off) or a positive number, got {getattr(p, name)}")
        if p.aim not in AIMS:
            raise TransitionError(f"aim must be one of {AIMS}, got {p.aim!r}")
        if p.baud <= 0:
            raise TransitionError(f"baud must be positive, got {p.baud}")
        if not p.port:
            raise TransitionError("port must name a serial device, e.g. /dev/ttyUSB0")
        self.byte_map = byte_map
        self.link = SerialLink(p.port, p.baud)
        self.echo = protocol.EchoChecker()
        self._closed = False
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._motion_timer = self.create_timer(1.0, self._on_motion_timer, clock=steady, autostart=False)
        tick = min(0.1, max(0.01, p.cmd_timeout / 4))
        self._device_timers = [self._motion_timer, self.create_timer(tick, self._on_tick, clock=steady),
                        self.create_timer(p.reconnect_period, self._try_connect, clock=steady)]
        self.get_logger().info(
            f"Firebird V bridge on {p.port} at {p.baud} baud; bytes {self._bytes_text()}; "
            f"{p.turn_time_per_45deg:g} s per 45 deg, {p.drive_time_per_cell:g} s per cell")
        problem = self._try_connect(configuring=True)
        if problem is not None and problem.lasting:
            self._release()
            raise TransitionError(str(problem))
        if problem is not None:
            self.get_logger().info(f"configured; waiting for {p.port} ({problem}); retrying every "
                                   f"{p.reconnect_period:g} s")
        else:
            self.get_logger().info(f"configured: connected to {p.port}; actions are refused until activated")
        self._update_status()

    def activate(self) -> None:
        """Take actions from now on. Nothing is sent: the robot moves only when an action comes."""
        self._pending = None
        self._last_activity = time.monotonic()
        if not self._baseline_sent:
            # The count starts at 0 and is latched, so an agent that starts later knows the baseline;
            # it comes once the bridge takes actions, so an agent acts no sooner.
            self._baseline_sent = True
            self.pub_done.publish(UInt32(data=self.moves_done))
        self.get_logger().info("active: actions are taken" + (
            "" if self.link.is_open else f" once {self.params.port} is there"))

    def deactivate(self) -> None:
        """Stop the robot and hold it stopped (the watchdog repeats the stop); actions are refused."""
        aborted = self._abort_move()
        sent = self.link.is_open and self._write(self.byte_map.stop)
        self._last_activity = time.monotonic()
        self.get_logger().info(
            ("deactivated: stop sent to " + self.params.port if sent else
             f"deactivated; not connected to {self.params.port}, no stop could be sent") +
            (f"; move {self.moves_done + 1} aborted (not counted)" if aborted else "") +
            "; actions refused until activated")

    def cleanup(self) -> None:
        self._release()
        self.get_logger().info("cleaned up: port closed")

    def shutdown(self) -> None:
        self._release()
        self.get_logger().info("shut down: port closed")

    def transitioned(self) -> None:
        self._update_status()

    def _release(self) -> None:
        """Stop the robot, close the port and drop the timers: back to what __init__ left."""
        self._abort_move()
        if self.link is not None and self.link.is_open:
            self._write(self.byte_map.stop)
        if self.link is not None:
            self.link.close()
        self.link = None
        for timer in self._device_timers:
            self.destroy_timer(timer)
        self._device_timers = []

    def _abort_move(self) -> bool:
        """Drop the move under way or waiting (not counted); True if there was one."""
        aborted = self._run is not None or self._pending is not None
        if self._run is not None and self.byte_map is not None:
            turn, distance = motion.executed(self._run.plan, time.monotonic() - self._run.start, self.byte_map)
            self._publish_move(self._run.plan, turn, distance, aborted=True)
        self._run = None
        self._pending = None
        self._drive_from = None
        if self._device_timers:
            self._motion_timer.cancel()
        return aborted

    # ------------------------------------------------------------ callbacks
    def _on_action(self, msg) -> None:
        now = time.monotonic()
        try:
            action = motion.check_action(msg.data)
        except protocol.ProtocolError as exc:
            throttled(self, self._refusals, "range", f"refused: {exc}", error=True)
            return
        if self.estopped:
            throttled(self, self._refusals, "estop", f"refused action {action}: emergency stop engaged "
                      f"(release it with {ifc.ESTOP.name} false)", error=True)
            return
        if not self.active:
            throttled(self, self._refusals, self.lifecycle_state, f"refused action {action}: the bridge is not active "
                      f"({self.lifecycle_state}; `ros2 lifecycle set {self.get_fully_qualified_name()} activate`)",
                      error=True)
            return
        if self._run is not None or self._pending is not None:
            left = (self._run.end_time - now) if self._run is not None else 0.0
            throttled(self, self._refusals, "busy", f"refused action {action}: a move is in progress "
                      f"({max(left, 0.0):.2f} s left); wait for /move_done")
            return
        if not self.link.is_open:
            throttled(self, self._refusals, "disconnected",
                      f"refused action {action}: not connected to {self.params.port}", error=True)
            return
        self._pending = (action, now)
        self._last_activity = now
        self._schedule(0.0)

    def _on_estop(self, request, response):
        """The emergency stop acts at once, not from a timer: a stop byte now, every action refused until released."""
        if request.data:
            response.message = self._engage_estop("asked on " + ifc.ESTOP.name)
        else:
            self.estopped = False
            self.estop_reason = ""
            self._update_status()
            response.message = "emergency stop released; the robot stays still until the agent is resumed"
            self.get_logger().info(response.message)
        response.success = True
        return response

    def _engage_estop(self, reason: str) -> str:
        """Stop now and refuse every action until released; the line logged (and answered)."""
        self.estopped = True
        self.estop_reason = reason
        self._abort_move()
        sent = self._connected() and self._write(self.byte_map.stop)
        self._update_status()
        unsent = (f"not connected to {self.params.port}" if self.link is not None else
                  f"{self.lifecycle_state}: no port is open")
        message = (f"emergency stop ({reason}): stop sent; actions refused until released" if sent else
                   f"emergency stop ({reason}) engaged; {unsent}, no stop could be sent")
        self.get_logger().error(message)
        return message

    def _on_pose(self, msg: Pose2D) -> None:
        if math.isfinite(msg.theta) and math.isfinite(msg.x) and math.isfinite(msg.y):
            self._pose = (msg.theta, msg.x, msg.y, time.monotonic())
            if self._drive_from is not None:
                self._move_poses.append((msg.x, msg.y))

    # --------------------------------------------------------------- timers
    def _on_motion_timer(self) -> None:
        self._motion_timer.cancel()
        now = time.monotonic()
        if self._run is None and self._pending is not None:
            self._start_move(now)
        if self._run is None:
            return
        # Within a millisecond counts as due: timers may fire a hair early.
        for byte in self._run.due(now + 0.001):
            if not self._write(byte):
                return
        resend_at = self._run.resend_time(self.params.resend_period, self.byte_map.stop)
        if resend_at is not None and resend_at <= now + 0.001 and not self._write(self._run.resend(now)):
            return
        if self._run.done:
            self._finish_move(time.monotonic())
        else:
            resend_at = self._run.resend_time(self.params.resend_period, self.byte_map.stop)
            wake = self._run.next_time if resend_at is None else min(self._run.next_time, resend_at)
            self._schedule(wake - time.monotonic())

    def _start_move(self, now: float) -> None:
        action, _ = self._pending
        self._pending = None
        heading, source = self._heading(now)
        position = None
        if self.params.aim == "cell_centre" and source == "pose":
            position = self._pose[1], self._pose[2]
            source = f"pose at ({position[0]:.2f}, {position[1]:.2f})"
        if self.params.turn_look_drive:
            plan = motion.turn_or_drive(heading, action, self.calibration, self.byte_map)
        else:
            plan = motion.plan_move(heading, action, self.calibration, self.byte_map, position)
        self._move_started = self._ros_seconds()
        self.tracker.reset(plan.start_heading)
        self.tracker.apply(plan)
        self._run = motion.PlanRun(plan, now)
        fresh = source != "dead reckoning"
        self._drive_from = ((self._pose[1], self._pose[2], plan.end_heading)
                            if fresh and plan.distance > 0 and self.params.heading_check_min_cells > 0 else None)
        self._move_poses = []
        self._update_status()
        self.get_logger().info(
            f"move {self.moves_done + 1}: action {action} from heading {math.degrees(heading):.1f} deg ({source}): "
            + ", ".join(f"{self._name(s.byte)} {s.duration:.2f} s" for s in plan.segments))

    def _finish_move(self, now: float) -> None:
        self._publish_move(self._run.plan, self._run.plan.turn, self._run.plan.distance, aborted=False)
        self._run = None
        self._last_activity = now
        self.moves_done += 1
        self.pub_done.publish(UInt32(data=self.moves_done))
        self._update_status()
        self._check_drive()

    def _ros_seconds(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _publish_move(self, plan: motion.Plan, turn: float, distance: float, aborted: bool) -> None:
        """firebird/move: what this move did, for dead reckoning (the mapper); before move_done."""
        drive_s = sum(s.duration for s in plan.segments if s.byte == self.byte_map.forward)
        self.pub_move.publish(String(data=json.dumps({
            "move": self.moves_done + 1, "action": plan.action, "turn_rad": round(turn, 6),
            "drive_cells": round(distance, 6), "drive_s": round(drive_s, 4), "started": self._move_started,
            "ended": self._ros_seconds(), "aborted": aborted})))

    def _check_drive(self) -> None:
        """Did the drive go where the bridge believed it headed? If not, the latched stop, with what to check."""
        start, poses = self._drive_from, self._move_poses
        self._drive_from, self._move_poses = None, []
        if start is None or not poses:
            return
        track = [start[:2], *poses]
        if any(math.dist(a, b) > POSE_JUMP for a, b in zip(track, track[1:])):
            return   # picked up and set down (or a new episode): nothing to learn from this move
        check = motion.check_drive(start[:2], poses[-1], start[2], self.params.heading_check_min_cells)
        if check.reversed:
            self._engage_estop(
                f"move {self.moves_done} went {check.distance:.2f} cells {check.off_by_deg:.0f} deg away from the "
                f"heading it was driven on ({math.degrees(start[2]):.0f} deg): check the camera's encoding (bgr8 "
                "frames labelled rgb8 swap the marker's red and blue), the marker's mounting (red at the front) and "
                "the motor wiring (does byte_forward drive forward?)")

    def _heading(self, now: float) -> tuple[float, str]:
        if self._pose is not None and now - self._pose[3] <= self.params.pose_timeout:
            return self._pose[0], "pose"
        return self.tracker.heading, "dead reckoning"

    def _on_tick(self) -> None:
        """The echo and the watchdog, in every configured state: deactivated, the stop is held."""
        if not self._connected():
            return
        now = time.monotonic()
        try:
            data = self.link.read_available()
        except SerialLinkError as exc:
            self._lost(exc)
            return
        if data:
            unexpected = b"".join(self.echo.received(data))
            if unexpected:
                throttled(self, self._line_noise, "unexpected",
                          f"{len(unexpected)} unexpected bytes from the robot on {self.params.port}, first "
                          f"{unexpected[:16]!r} (line noise, wrong baud rate, or another program on the port?)")
        if self.echo.overdue(now, ECHO_TIMEOUT):
            self.get_logger().warning(f"no echo from the firmware on {self.params.port} for {ECHO_TIMEOUT:g} s: "
                                      "is the robot on, running the serial firmware, at "
                                      f"{self.params.baud} baud? (carrying on without it)",
                                      throttle_duration_sec=30.0)
            self.echo.clear()
        if self._run is not None:
            if now > self._run.end_time + self.params.cmd_timeout:
                self.get_logger().error("watchdog: move overran its plan; stopping")
                self._run = None
                self._write(self.byte_map.stop)
                self._update_status()
        elif self._pending is None and now - self._last_activity >= self.params.cmd_timeout:
            self._write(self.byte_map.stop)

    def _try_connect(self, configuring: bool = False) -> SerialLinkError | None:
        """Open the port if it is not (the reconnect timer, in every configured state); why it failed.

        Configuring, a cause that a retry will not mend (a permission) fails the configure instead.
        """
        if self.link is None or self.link.is_open or self._closed:
            return None
        try:
            self.link.open()
        except SerialLinkError as exc:
            self.errors += 1
            if not (configuring and exc.lasting):
                self.get_logger().error(f"{exc}; retrying every {self.params.reconnect_period:g} s")
            return exc
        self.echo.clear()
        self.get_logger().info(f"connected to {self.params.port} at {self.params.baud} baud")
        self._write(self.byte_map.stop)  # whatever the robot was doing, it starts from rest
        self._update_status()
        return None

    # ------------------------------------------------------------- helpers
    def _schedule(self, delay: float) -> None:
        self._motion_timer.timer_period_ns = max(int(delay * 1e9), 100_000)
        self._motion_timer.reset()

    def _write(self, byte: bytes) -> bool:
        try:
            self.link.write(byte)
        except SerialLinkError as exc:
            self._lost(exc)
            return False
        now = time.monotonic()
        self.last_byte = byte
        self.echo.sent(byte, now)
        if byte == self.byte_map.stop:
            self._last_activity = now
        return True

    def _lost(self, exc: SerialLinkError) -> None:
        self.errors += 1
        self.link.close()
        aborted = f"; move {self.moves_done + 1} aborted (not counted)" if self._run is not None else ""
        self._abort_move()
        self._update_status()
        self.get_logger().error(f"{exc}{aborted}; disconnected, reconnecting every "
                                f"{self.params.reconnect_period:g} s")

    def _connected(self) -> bool:
        return self.link is not None and self.link.is_open

    def _update_status(self) -> None:
        """Publish firebird/status when it changed. The emergency stop's state stays shown until it is
        released; then a bridge that is not active says so, whatever its port does."""
        status = (ESTOP if self.estopped else INACTIVE if not self.active else
                  DISCONNECTED if not self._connected() else MOVING if self._run is not None else IDLE)
        if status != self._status:
            self._status = status
            self.pub_status.publish(String(data=status))

    def _report(self) -> diagnostics.Status:
        p = self.params
        values = {"port": p.port, "baud": p.baud, "connected": self._connected(), "status": self._status,
                  "lifecycle": self.lifecycle_state, "moves": self.moves_done, "errors": self.errors,
                  "last byte": "none" if self.last_byte is None else f"{self._name(self.last_byte)} {self.last_byte!r}",
                  "estop": self.estopped, "estop reason": self.estop_reason or "none"}
        if self.estopped:
            level, message = diagnostics.WARN, f"emergency stop engaged ({self.estop_reason}); actions refused"
        elif self.link is None:
            level, message = diagnostics.WARN, f"{self.lifecycle_state}: no port open" + (
                f" (configure failed: {self.failure})" if self.failure else "")
        elif not self.link.is_open:
            level, message = diagnostics.ERROR, f"not connected to {p.port}"
        elif not self.active:
            level, message = diagnostics.WARN, f"{self.lifecycle_state}: actions refused"
        else:
            level, message = diagnostics.OK, self._status
        return diagnostics.status(self.get_name(), level, message, values, hardware_id=p.port)

    def _name(self, byte: bytes) -> str:
        return self.byte_map.command(byte) or repr(byte)

    def _bytes_text(self) -> str:
        return ", ".join(f"{c} {getattr(self.byte_map, c)!r}" for c in protocol.COMMANDS)

    def close(self) -> None:
        """Stop the robot on the way out (gridnav_core.node.run calls this before destroy_node)."""
        self._closed = True
        self._run = None
        self._pending = None
        if self.link is None:
            return
        if self.link.is_open:
            try:
                self.link.write(self.byte_map.stop)
                self._say(f"sent stop to {self.params.port}; closing")
            except SerialLinkError as exc:
                self._say(f"could not send stop at shutdown: {exc}", error=True)
        self.link.close()

    def _say(self, text: str, error: bool = False) -> None:
        log(self, text, error)


def main(args=None) -> int:
    return run(FirebirdBridge, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
