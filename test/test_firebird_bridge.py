"""firebird_bridge as a process, driving the firmware emulator's pseudo-terminal.

The bridge is the installed executable (started like ``ros2 run``); the
robot is :class:`FirmwareEmulator`, read by a thread the way the sim node
polls it; the test's probe node plays the agent and the camera.
"""

import math
import re
import os
import signal
import threading
import time

import pytest
from geometry_msgs.msg import Pose2D
from std_msgs.msg import String, UInt8, UInt32
from std_srvs.srv import SetBool

from lifecycle_msgs.msg import Transition

from gridnav_bringup import safety, supervise
from gridnav_core import interfaces as ifc
from gridnav_core.managed import WAITING_LINE
from gridnav_firebird.emulator import FirmwareEmulator, RecordingFirmware
from launch_harness import NodeProcess

pytestmark = pytest.mark.ros

N, NE, E, SE, S, SW, W, NW = range(8)
TURN, DRIVE, SETTLE = 0.2, 0.3, 0.1     # fast calibration, so moves take well under a second
EARLY = 0.012     # s: the bridge may act up to its 1 ms early, read by two 2 ms polls
LATE = 1.0        # s: how late a loaded machine may be (timers fire late, never early)
# The watchdog is pushed out of the way (30 s) except in its own test, so every stop seen is the one
# the test expects: start-up, end of move, reconnect, shutdown.


def params(port, **extra):
    # Each byte of a plan once (resend_period 0): these tests read the plan off the line; the resend
    # for a firmware with a command timeout has its own test.
    base = dict(port=str(port), turn_time_per_45deg=TURN, drive_time_per_cell=DRIVE, pause_after_turn=SETTLE,
                min_turn_time=0.05, cmd_timeout=30.0, reconnect_period=0.3, pose_timeout=0.5, resend_period=0.0)
    base.update(extra)
    return base


class Robot(RecordingFirmware):
    """The emulator read by its own thread (every 2 ms), with the waits these tests need."""

    @property
    def path(self) -> str:
        return self.device_path

    def log(self, since: float = 0.0) -> list[tuple[float, str]]:
        return [(t, c) for t, c in self.snapshot() if t >= since]

    def wait(self, predicate, timeout: float = 10.0, since: float = 0.0) -> list[tuple[float, str]]:
        got = self.wait_for(lambda log: (lambda part: part if predicate(part) else None)(
            [(t, c) for t, c in log if t >= since]), timeout)
        if got is None:
            raise AssertionError(f"robot log did not match within {timeout}s: {self.log(since)}")
        return got

    def wait_move(self, since: float, timeout: float = 10.0) -> list[tuple[float, str]]:
        """The commands from ``since`` up to the stop that follows the first forward."""
        def complete(log):
            names = [c for _, c in log]
            return "forward" in names and "stop" in names[names.index("forward"):]
        log = self.wait(complete, timeout, since)
        names = [c for _, c in log]
        end = names.index("stop", names.index("forward")) + 1
        return log[:end]


@pytest.fixture
def robot():
    r = Robot()
    yield r
    r.close()


def durations(move):
    """Each command with the time until the next one (the last gets None)."""
    return [(c, (move[i + 1][0] - t) if i + 1 < len(move) else None) for i, (t, c) in enumerate(move)]


def assert_move(move, expected, bridge, number):
    """``expected``: [(command, seconds), ..., ("stop", None)].

    What the bridge guarantees is checked where it can be seen exactly: the commands reach the
    robot in this order, and the plan of move ``number`` in the bridge's log holds exactly these
    durations (to its 10 ms quantum). The robot's side stamps bytes when its polling thread reads
    them, which a loaded machine delays, so the time they take there is only held to what no
    scheduling can fake: the move is played out over time (at least half its planned length), not
    sent at once, and it ends (at most LATE past the plan).
    """
    got = durations(move)
    assert [c for c, _ in got] == [c for c, _ in expected], got
    line = bridge.wait_for_output(rf"move {number}: action \d from heading .*?: ((?:\w+ [\d.]+ s(?:, )?)+)\n")
    planned = [(name, float(d)) for name, d in re.findall(r"(\w+) ([\d.]+) s", line.group(1))]
    assert [c for c, _ in planned] == [c for c, _ in expected], (planned, expected)
    for (c, d), (_, want) in zip(planned, expected):
        if want is not None:
            assert d == pytest.approx(want, abs=0.0051), (c, d, want, planned)
    total, taken = sum(d for _, d in planned), move[-1][0] - move[0][0]
    assert total / 2 <= taken <= total + LATE, (taken, total, got)


def ros_setup(probe):
    done = probe.subscribe(ifc.MOVE_DONE)
    probe.subscribe(ifc.FIREBIRD_STATUS)
    action = probe.publisher(ifc.ACTION)
    pose = probe.publisher(ifc.ROBOT_POSE)
    probe.wait_for_subscriber(action, timeout=15)
    probe.wait_for_subscriber(pose, timeout=15)
    return done, action, pose


def send_pose(probe, pose_pub, theta):
    # Sent before the action by the same participant, it is received first; and should both wait
    # in the bridge's queues, the executor serves them both before the timer that plans the move.
    pose_pub.publish(Pose2D(x=4.5, y=6.5, theta=theta))


def test_moves_are_played_as_timed_bytes(robot, probe, domain_id):
    with NodeProcess("firebird_bridge", domain_id=domain_id, params=params(robot.path)) as bridge:
        # Start-up: a stop before anything else.
        assert robot.wait(lambda log: log, timeout=15)[0][1] == "stop"
        done, action, pose = ros_setup(probe)
        probe.wait_for("/firebird/status", lambda m: m.data == "idle")
        assert probe.wait_for("/move_done").data == 0     # latched baseline, though we subscribed late

        # A fresh pose facing east: an east action needs no turn (dead reckoning alone would say north).
        send_pose(probe, pose, math.pi / 2)
        t0 = time.monotonic()
        action.publish(UInt8(data=E))
        move = robot.wait_move(t0)
        assert_move(move, [("forward", DRIVE), ("stop", None)], bridge, 1)
        probe.wait_for("/firebird/status", lambda m: m.data == "moving", since=t0)
        first = probe.wait_for("/move_done", lambda m: m.data == 1, since=t0)
        assert first.data == 1
        done_at = next(t for t, m in done if m.data == 1)
        assert done_at >= move[-1][0] - 0.02          # counted once the stop is out

        # The pose is now stale: dead reckoning (east) gives three steps clockwise to south-west.
        # (Stale means older than pose_timeout, 0.5 s, since it arrived, which was before the last
        # move began: waiting that long is the behaviour under test, not a guess.)
        time.sleep(0.6)
        t0 = time.monotonic()
        action.publish(UInt8(data=SW))
        assert_move(robot.wait_move(t0), [("right", 3 * TURN), ("stop", SETTLE), ("forward", 1.41 * DRIVE),
                                          ("stop", None)], bridge, 2)
        probe.wait_for("/move_done", lambda m: m.data == 2, since=t0)

        # A drifted heading of 200 deg: north is 160 deg clockwise, turned as measured (0.71 s).
        send_pose(probe, pose, math.radians(200))
        t0 = time.monotonic()
        action.publish(UInt8(data=N))
        action.publish(UInt8(data=S))                  # behind N: N's move is under way, S is refused
        assert_move(robot.wait_move(t0), [("right", 160 / 45 * TURN), ("stop", SETTLE), ("forward", DRIVE),
                                          ("stop", None)], bridge, 3)
        probe.wait_for("/move_done", lambda m: m.data == 3, since=t0)
        bridge.wait_for_output(r"refused action 4: a move is in progress")   # refused: never played
        assert [c for _, c in robot.log(t0)] == ["right", "stop", "forward", "stop"]

        # Out of range (UInt8 carries 8..255): refused by name, nothing sent. A good action behind
        # them (actions are read in order) shows they were read: only its move reaches the robot.
        t0 = time.monotonic()
        action.publish(UInt8(data=200))
        bridge.wait_for_output(r"refused: action 200 out of range: headings are 0\.\.7 \(N, NE, E, SE, S, SW, W, NW\)")
        action.publish(UInt8(data=8))
        action.publish(UInt8(data=N))
        probe.wait_for("/move_done", lambda m: m.data == 4, since=t0)
        assert [c for _, c in robot.wait_move(t0)] == ["forward", "stop"]   # the first thing since t0

        # A late subscriber learns the count (transient local, depth 1): a new subscription
        # (the probe gives it a fresh queue) gets just the last value, though it came long ago;
        # the next move's count then follows it, and nothing older came in between.
        probe.subscribe(ifc.MOVE_DONE)
        assert [m.data for m in probe.wait_for_count("/move_done", 1, timeout=5)] == [4]
        t5 = time.monotonic()
        action.publish(UInt8(data=N))
        probe.wait_for("/move_done", lambda m: m.data == 5)
        assert [m.data for m in probe.messages("/move_done")] == [4, 5]
        robot.wait_move(t5)          # its last stop has reached the robot before the shutdown's

        # Ctrl-C: a stop byte on the way out, exit 0.
        t0 = time.monotonic()
        bridge.stop()
        assert [c for _, c in robot.wait(lambda log: log, timeout=3, since=t0)] == ["stop"]
        assert "sent stop to" in bridge.output()


def test_aim_cell_centre_drives_back_onto_the_grid(robot, probe, domain_id):
    with NodeProcess("firebird_bridge", domain_id=domain_id, params=params(robot.path, aim="cell_centre")) as bridge:
        robot.wait(lambda log: log, timeout=15)
        done, action, pose = ros_setup(probe)
        probe.wait_for("/firebird/status", lambda m: m.data == "idle")
        # 0.4 cells right of its cell's centre (column 4), facing north: it turns left onto the
        # line to the next cell's centre (22 degrees) and drives the hypotenuse.
        pose.publish(Pose2D(x=4.9, y=6.5, theta=0.0))
        time.sleep(0.1)
        t0 = time.monotonic()
        action.publish(UInt8(data=N))
        angle = math.degrees(math.atan2(0.4, 1.0))
        assert_move(robot.wait_move(t0), [("left", angle / 45 * TURN), ("stop", SETTLE),
                                          ("forward", math.hypot(0.4, 1.0) * DRIVE), ("stop", None)], bridge, 1)
        probe.wait_for("/move_done", lambda m: m.data == 1, since=t0)


def test_watchdog_stops_while_idle_and_lets_a_long_move_finish(robot, probe, domain_id):
    timeout = 0.4
    with NodeProcess("firebird_bridge", domain_id=domain_id,
                     params=params(robot.path, cmd_timeout=timeout, drive_time_per_cell=1.0)) as bridge:
        robot.wait(lambda log: log, timeout=15)
        _, action, _ = ros_setup(probe)
        # Idle: a stop every cmd_timeout (checked on a 0.1 s tick, so up to 0.1 s late).
        log = robot.wait(lambda log: len(log) >= 4, timeout=5)
        gaps = [b[0] - a[0] for a, b in zip(log, log[1:4])]
        assert all(c == "stop" for _, c in log)
        # At least cmd_timeout apart (the code's rule); late by up to a tick, and more on a loaded machine.
        assert all(timeout - EARLY <= g <= timeout + 0.1 + LATE for g in gaps), gaps

        # A move longer than cmd_timeout is not cut short: its own stop comes after 1.0 s. The action
        # goes right after a watchdog stop, so the next one (cmd_timeout away) cannot come before it:
        # the stops above may have piled up while the probe was set up, at any phase of the watchdog.
        since = time.monotonic()
        robot.wait(lambda log: log, timeout=3, since=since)
        t0 = time.monotonic()
        action.publish(UInt8(data=N))
        assert_move(robot.wait_move(t0), [("forward", 1.0), ("stop", None)], bridge, 1)
        end = robot.wait_move(t0)[-1][0]
        after = robot.wait(lambda log: len(log) >= 1, timeout=3, since=end + 0.01)
        assert after[0][1] == "stop" and timeout - EARLY <= after[0][0] - end <= timeout + 0.1 + LATE

        # Ctrl-C in the middle of a move stops the robot at once, not at the end of the plan.
        t0 = time.monotonic()
        action.publish(UInt8(data=N))
        robot.wait(lambda log: any(c == "forward" for _, c in log), timeout=5, since=t0)
        t_int = time.monotonic()
        bridge.stop()
        stop = robot.wait(lambda log: log, timeout=3, since=t_int)[0]
        assert stop[1] == "stop" and stop[0] - t_int < 0.9


def test_missing_port_is_retried_and_a_dropped_port_reconnected(probe, domain_id, tmp_path):
    port = tmp_path / "firebird"          # what a udev rule's symlink would be
    with NodeProcess("firebird_bridge", domain_id=domain_id, params=params(port)) as bridge:
        done, action, _ = ros_setup(probe)
        bridge.wait_for_output(rf"cannot open serial port {port} at 9600 baud: No such file or directory")
        # Configured all the same, waiting for it (what bringup reports: gridnav_core.managed.WAITING_LINE)
        line = bridge.wait_for_output(rf"\[firebird_bridge\]: configured; waiting for {port} \(.*\); retrying every 0\.3 s")
        assert WAITING_LINE.search(line.group(0)).group("node") == "firebird_bridge"
        probe.wait_for("/firebird/status", lambda m: m.data == "disconnected")
        action.publish(UInt8(data=N))
        bridge.wait_for_output(rf"refused action 0: not connected to {port}")
        # One line per attempt, and attempts reconnect_period (0.3 s) apart: not a flood. The lines'
        # own time stamps say when each attempt was made. The timer keeps its schedule, so an attempt
        # held up on a loaded machine is followed by one sooner: the rate is checked over the whole
        # run, allowing one period for the first attempt's own lateness.
        attempts = rf"\[ERROR\] \[([\d.]+)\] \[firebird_bridge\]: cannot open serial port {re.escape(str(port))}"
        bridge.wait_for_output(rf"(?s)({attempts}.*){{4}}", timeout=20)
        stamps = [float(t) for t in re.findall(attempts, bridge.output())][1:]   # the first is at start-up
        assert (len(stamps) - 1) * 0.3 <= stamps[-1] - stamps[0] + 0.3, stamps
        assert bridge.alive()

        first = Robot()
        try:
            t0 = time.monotonic()
            os.symlink(first.path, port)
            log = first.wait(lambda log: log, timeout=5)
            assert [c for _, c in log] == ["stop"] and log[0][0] - t0 < 0.3 + 0.5  # next attempt sends it
            bridge.wait_for_output(rf"connected to {port}")
            probe.wait_for("/firebird/status", lambda m: m.data == "idle", since=t0)
            t0 = time.monotonic()
            action.publish(UInt8(data=N))
            assert [c for _, c in first.wait_move(t0)] == ["forward", "stop"]
            probe.wait_for("/move_done", lambda m: m.data == 1)
        finally:
            t_drop = time.monotonic()
            first.close()               # the cable is pulled
        probe.wait_for("/firebird/status", lambda m: m.data == "disconnected", since=t_drop, timeout=5)
        bridge.wait_for_output(r"Input/output error.*disconnected, reconnecting every 0\.3 s")

        second = Robot()
        try:
            tmp_link = tmp_path / "firebird.new"
            os.symlink(second.path, tmp_link)
            t0 = time.monotonic()
            os.replace(tmp_link, port)   # plugged back in, maybe as another /dev/pts/N
            log = second.wait(lambda log: log, timeout=5)
            assert [c for _, c in log] == ["stop"] and log[0][0] - t0 < 0.3 + 0.5
            probe.wait_for("/firebird/status", lambda m: m.data == "idle", since=t0, timeout=5)
            t0 = time.monotonic()
            action.publish(UInt8(data=E))
            assert_move(second.wait_move(t0), [("right", 2 * TURN), ("stop", SETTLE), ("forward", DRIVE),
                                               ("stop", None)], bridge, 2)
            probe.wait_for("/move_done", lambda m: m.data == 2)
            t0 = time.monotonic()
            bridge.stop()
            assert [c for _, c in second.wait(lambda log: log, timeout=3, since=t0)] == ["stop"]
        finally:
            second.close()


def test_bad_parameters_exit_with_a_clear_error(domain_id):
    with NodeProcess("firebird_bridge", domain_id=domain_id,
                     params={"byte_stop": "'55'", "port": "/dev/null"}) as bridge:
        assert bridge.proc.wait(15) == 2
        assert "byte for 'stop' must be a string of exactly one character" in bridge.output()
    with NodeProcess("firebird_bridge", domain_id=domain_id, params={"aim": "target", "port": "/dev/null"}) as bridge:
        assert bridge.proc.wait(15) == 2
        assert "aim must be one of ('heading', 'cell_centre'), got 'target'" in bridge.output()


def test_the_emergency_stop_stops_at_once_and_refuses_every_action_until_released(robot, probe, domain_id):
    with NodeProcess("firebird_bridge", domain_id=domain_id,
                     params=params(robot.path, drive_time_per_cell=3.0)) as bridge:
        robot.wait(lambda log: log, timeout=15)
        _, action, _ = ros_setup(probe)
        probe.wait_for("/firebird/status", lambda m: m.data == "idle")
        t0 = time.monotonic()
        action.publish(UInt8(data=N))                     # a 3 s drive
        robot.wait(lambda log: any(c == "forward" for _, c in log), timeout=5, since=t0)
        t_stop = time.monotonic()
        reply = probe.call(ifc.ESTOP, request=SetBool.Request(data=True))
        assert reply.success and "stop sent" in reply.message
        stop = robot.wait(lambda log: log, timeout=5, since=t_stop)[0]
        assert stop[1] == "stop" and stop[0] - t_stop < 1.5       # now, not at the end of the 3 s drive
        probe.wait_for("/firebird/status", lambda m: m.data == "estop", since=t_stop)
        action.publish(UInt8(data=E))
        bridge.wait_for_output(r"refused action 2: emergency stop engaged")
        assert not any(c in ("forward", "left", "right") for _, c in robot.log(t_stop)), robot.log(t_stop)
        t_release = time.monotonic()
        assert probe.call(ifc.ESTOP, request=SetBool.Request(data=False)).message.startswith("emergency stop released")
        probe.wait_for("/firebird/status", lambda m: m.data == "idle", since=t_release)
        action.publish(UInt8(data=N))
        robot.wait(lambda log: any(c == "forward" for _, c in log), timeout=5, since=t_release)


def test_an_action_flood_and_line_noise_are_logged_a_few_lines_at_a_time(robot, probe, domain_id):
    with NodeProcess("firebird_bridge", domain_id=domain_id,
                     params=params(robot.path, drive_time_per_cell=3.0)) as bridge:
        robot.wait(lambda log: log, timeout=15)
        _, action, _ = ros_setup(probe)
        probe.wait_for("/firebird/status", lambda m: m.data == "idle")
        t0 = time.monotonic()
        action.publish(UInt8(data=N))                     # a 3 s move; everything after it is refused
        robot.wait(lambda log: any(c == "forward" for _, c in log), timeout=5, since=t0)
        start = time.monotonic()
        for _ in range(1000):
            action.publish(UInt8(data=E))
        flood_s = time.monotonic() - start
        bridge.wait_for_output(r"refused action 2: a move is in progress")
        robot.emulator.send(b"\xff" * 32768)              # a wrong baud rate's worth of garbage
        noise = bridge.wait_for_output(r"(\d+) unexpected bytes from the robot on \S+, first b'\\xff")
        bridge.stop()
        out = bridge.output()
        refusals = out.count("refused action 2: a move is in progress")
        assert refusals <= 2 + flood_s, f"{refusals} lines for a flood of {flood_s:.2f} s"
        # One line for the burst, however the reads cut it (a loaded clean-clone run read 1 byte first).
        assert int(noise.group(1)) >= 1 and out.count("unexpected bytes from the robot") <= 2, out[-2000:]
        assert max(len(line) for line in out.splitlines()) <= 600, "a line longer than the cap"


def test_a_drive_is_written_again_for_a_firmware_with_a_command_timeout(probe, domain_id):
    """resend_period: the forward byte goes out again during a long drive, so a firmware that stops
    after a silence keeps a healthy move going; and when the bridge freezes mid-drive, such a
    firmware (emulated: command_timeout_s) stops the robot by itself, with nothing more on the line."""
    with Robot(command_timeout_s=0.5) as robot, NodeProcess(
            "firebird_bridge", domain_id=domain_id,
            params=params(robot.path, drive_time_per_cell=2.0, resend_period=0.1)) as bridge:
        robot.wait(lambda log: log, timeout=15)
        _, action, pose = ros_setup(probe)
        probe.wait_for("/firebird/status", lambda m: m.data == "idle")
        send_pose(probe, pose, 0.0)                       # facing north: a drive, no turn
        t0 = time.monotonic()
        action.publish(UInt8(data=N))
        move = robot.wait_move(t0)
        names = [c for _, c in move]
        assert names[-1] == "stop" and set(names[:-1]) == {"forward"} and len(names) >= 3, names
        probe.wait_for("/move_done", lambda m: m.data == 1, since=t0)
        # Frozen mid-drive: the emulated firmware's timeout stops the robot, the bridge sends nothing.
        t1 = time.monotonic()
        action.publish(UInt8(data=N))
        robot.wait(lambda log: any(c == "forward" for _, c in log), timeout=5, since=t1)
        os.kill(bridge.proc.pid, signal.SIGSTOP)
        try:
            frozen = time.monotonic()
            robot.wait(lambda log: any(c == "stop" for _, c in log), timeout=10, since=frozen)
            assert robot.emulator.timeouts == 1, robot.log(t1)
        finally:
            os.kill(bridge.proc.pid, signal.SIGCONT)


def drive_with_poses(probe, pose, action, heading, step):
    """Publish a pose stream (20 Hz) that moves ``step`` cells per frame along y while the bridge drives."""
    stop = threading.Event()

    def stream():
        y = 6.5
        while not stop.is_set():
            pose.publish(Pose2D(x=4.5, y=y, theta=heading))
            y += step
            time.sleep(0.05)
    thread = threading.Thread(target=stream, daemon=True)
    thread.start()
    return stop, thread


@pytest.mark.parametrize("way", ["as believed", "backwards"])
def test_a_drive_that_went_the_other_way_engages_the_emergency_stop(robot, probe, domain_id, way):
    """The bridge believes the robot faces north (the pose says so) and drives it; the camera then shows
    it going north (fine) or south (a reversed heading: bgr8 frames labelled rgb8, a marker turned
    round, motors wired backwards): the latched stop, with what to check."""
    with NodeProcess("firebird_bridge", domain_id=domain_id, params=params(robot.path, drive_time_per_cell=1.0)) \
            as bridge:
        robot.wait(lambda log: log, timeout=15)
        _, action, pose = ros_setup(probe)
        probe.wait_for("/firebird/status", lambda m: m.data == "idle")
        stop, thread = drive_with_poses(probe, pose, action, 0.0, -0.06 if way == "as believed" else 0.06)
        try:
            time.sleep(0.2)   # a few poses in before the action, so the move starts from a fresh one
            t0 = time.monotonic()
            action.publish(UInt8(data=N))
            probe.wait_for("/move_done", lambda m: m.data == 1, since=t0, timeout=10)
            if way == "backwards":
                probe.wait_for("/firebird/status", lambda m: m.data == "estop", since=t0)
                line = bridge.wait_for_output(r"emergency stop \(move 1 went ([\d.]+) cells (\d+) deg away.*"
                                              r"check the camera's encoding")
                assert float(line.group(1)) >= 0.3 and int(line.group(2)) > 90
                action.publish(UInt8(data=N))
                bridge.wait_for_output(r"refused action 0: emergency stop engaged")
            else:
                t1 = time.monotonic()
                action.publish(UInt8(data=N))                 # moves on: no stop engaged
                probe.wait_for("/move_done", lambda m: m.data == 2, since=t1, timeout=10)
                assert "emergency stop" not in bridge.output()
        finally:
            stop.set()
            thread.join(2)


# ---------------------------------------------------------------------- the lifecycle
MOTION = ("forward", "back", "left", "right")


def change(probe, transition, node="firebird_bridge"):
    """Ask ``node`` for a lifecycle transition over its change_state service; whether it was made."""
    request = ifc.CHANGE_STATE.srv_type.Request(transition=Transition(label=transition))
    return probe.call(ifc.CHANGE_STATE.srv_type, ifc.lifecycle_service(ifc.CHANGE_STATE, node), request,
                      timeout=15).success


def lifecycle_state(probe, node="firebird_bridge"):
    return probe.call(ifc.GET_STATE.srv_type, ifc.lifecycle_service(ifc.GET_STATE, node)).current_state.label


def stops(log):
    return sum(1 for _, c in log if c == "stop")


def beating(watch, timeout=10.0):
    """The heartbeat goes on: a few more beats come (the process is alive, whatever its state)."""
    start, deadline = watch.beats, time.monotonic() + timeout
    while watch.beats < start + 3:
        assert watch.stalled is None and time.monotonic() < deadline, f"no heartbeat: {watch.beats - start} beats"
        time.sleep(0.02)


def test_each_transition_of_the_bridge_with_its_stops_and_heartbeat_in_every_state(robot, probe, domain_id):
    """autostart false, as bringup starts it: unconfigured (no port open), configure (port open, the
    robot stopped and held), activate (actions taken, nothing sent by itself), deactivate in the middle
    of a drive (the stop byte at once, held), activate again, cleanup, configure, shutdown. In every
    state the status says what it is, the emergency stop and bringup's outside stop (the stop byte
    written to the port without the bridge) work, and the heartbeat beats."""
    with NodeProcess("firebird_bridge", domain_id=domain_id, heartbeat_period=0.05,
                     params=params(robot.path, autostart=False, drive_time_per_cell=3.0, cmd_timeout=0.4)) as bridge:
        # A generous timeout: this test checks the beats go on, not how regular they are on a loaded machine.
        watch = supervise.HeartbeatWatch(bridge.process, 5.0, lambda gap: None)
        try:
            done, action, _ = ros_setup(probe)

            def outside_stop():
                t = time.monotonic()
                assert safety.send_stop({"port": robot.path}) == (robot.path, None)
                robot.wait(lambda log: stops(log) >= 1, timeout=5, since=t)

            # Unconfigured: no port open, every action refused; the emergency stop still latches.
            probe.wait_for("/firebird/status", lambda m: m.data == "inactive", timeout=15)
            assert lifecycle_state(probe) == "unconfigured"
            action.publish(UInt8(data=N))
            bridge.wait_for_output(r"refused action 0: the bridge is not active \(unconfigured; `ros2 lifecycle set "
                                   r"/firebird_bridge activate`\)")
            reply = probe.call(ifc.ESTOP, request=SetBool.Request(data=True))
            assert reply.success and "engaged; unconfigured: no port is open" in reply.message, reply.message
            probe.wait_for("/firebird/status", lambda m: m.data == "estop")
            t0 = time.monotonic()
            probe.call(ifc.ESTOP, request=SetBool.Request(data=False))
            probe.wait_for("/firebird/status", lambda m: m.data == "inactive", since=t0)
            assert robot.log() == []           # nothing has opened the port
            outside_stop()
            beating(watch)

            # Configure: the port opens with a stop; still inactive, and the watchdog holds the robot stopped.
            t0 = time.monotonic()
            assert change(probe, "configure") and lifecycle_state(probe) == "inactive"
            robot.wait(lambda log: stops(log) >= 2, timeout=5, since=t0)    # the opening stop, then the watchdog's
            action.publish(UInt8(data=N))
            bridge.wait_for_output(r"refused action 0: the bridge is not active \(inactive")
            bridge.wait_for_output(r"configured: connected to \S+; actions are refused until activated")
            outside_stop()                     # the bridge holds the port with its lock; bringup's stop gets through
            assert not motions(robot.log(t0))
            beating(watch)

            # Activate: the move count's baseline; nothing is sent but the watchdog's stops until an action comes.
            t0 = time.monotonic()
            assert change(probe, "activate") and lifecycle_state(probe) == "active"
            probe.wait_for("/firebird/status", lambda m: m.data == "idle", since=t0)
            assert probe.wait_for("/move_done").data == 0
            robot.wait(lambda log: stops(log) >= 2, timeout=5, since=t0)
            assert not motions(robot.log(t0))
            outside_stop()
            beating(watch)

            # Deactivate in the middle of a 3 s drive: the stop byte at once, and held.
            t0 = time.monotonic()
            action.publish(UInt8(data=N))
            robot.wait(lambda log: "forward" in [c for _, c in log], timeout=5, since=t0)
            probe.wait_for("/firebird/status", lambda m: m.data == "moving", since=t0)
            t_stop = time.monotonic()
            assert change(probe, "deactivate")
            first = robot.wait(lambda log: stops(log) >= 1, timeout=5, since=t_stop)[0]
            assert first[1] == "stop" and first[0] - t_stop < 1.5, first   # now, not at the drive's end
            probe.wait_for("/firebird/status", lambda m: m.data == "inactive", since=t_stop)
            bridge.wait_for_output(r"deactivated: stop sent to \S+; move 1 aborted \(not counted\); actions refused")
            robot.wait(lambda log: stops(log) >= 3, timeout=5, since=t_stop)   # the watchdog repeats it
            assert not motions(robot.log(t_stop + 0.01))
            beating(watch)

            # Activate again: still nothing moves by itself (the agent's side of it: test_agent_node).
            t0 = time.monotonic()
            assert change(probe, "activate")
            probe.wait_for("/firebird/status", lambda m: m.data == "idle", since=t0)
            robot.wait(lambda log: stops(log) >= 2, timeout=5, since=t0)
            assert not motions(robot.log(t0))
            assert [m.data for m in probe.messages("/move_done")] == [0]   # the move cut short is not counted

            # Deactivate, cleanup: the port is closed (and back to unconfigured); configure opens it again.
            assert change(probe, "deactivate") and change(probe, "cleanup")
            assert lifecycle_state(probe) == "unconfigured"
            bridge.wait_for_output(r"cleaned up: port closed")
            outside_stop()
            beating(watch)
            t0 = time.monotonic()
            assert change(probe, "configure")
            robot.wait(lambda log: stops(log) >= 1, timeout=5, since=t0)
            assert not change(probe, "configure")           # not a transition of inactive: refused

            # Shutdown: finalized, the port closed; the process lives on (and beats) until it is stopped.
            assert change(probe, "shutdown") and lifecycle_state(probe) == "finalized"
            bridge.wait_for_output(r"shut down: port closed")
            beating(watch)
            statuses = [m.data for m in probe.messages("/firebird/status")]
            assert statuses == ["inactive", "estop", "inactive", "idle", "moving", "inactive", "idle", "inactive"], \
                statuses
            assert watch.stalled is None
        finally:
            watch.close()
        bridge.stop()


def motions(log):
    return [c for _, c in log if c in MOTION]


def test_a_configure_that_cannot_succeed_leaves_the_bridge_unconfigured_with_the_reason(probe, domain_id, tmp_path):
    """A port that is no serial device (a retry will not mend it, as a permission denied would not;
    the tests run as root, where no permission is denied) fails the configure with the reason: the
    managed bridge stays unconfigured and says why; one that starts itself exits 2 with one line."""
    port = tmp_path / "not-a-tty"
    port.write_bytes(b"")
    with NodeProcess("firebird_bridge", domain_id=domain_id, params=params(port, autostart=False)) as bridge:
        assert not change(probe, "configure")
        assert lifecycle_state(probe) == "unconfigured"
        bridge.wait_for_output(rf"configure failed: cannot open serial port {port} at 9600 baud: not a serial device")
        bridge.stop()
    with NodeProcess("firebird_bridge", domain_id=domain_id, params=params(port)) as bridge:
        assert bridge.proc.wait(15) == 2
        assert f"error: firebird_bridge: cannot open serial port {port} at 9600 baud: not a serial device" \
            in bridge.output()
        assert "Traceback" not in bridge.output()
