"""``ros2 lifecycle nodes | list | get | set`` of ros2_lite, the installed ``ros2``, against the
Firebird bridge (a managed node) on the firmware emulator: from the command line, a deactivate
stops a robot in the middle of a drive."""

import subprocess
import time

import pytest

from gridnav_firebird.emulator import RecordingFirmware
from launch_harness import NodeProcess, executable, ros_env
from test_ros2_lite import until_listed

pytestmark = pytest.mark.ros
pytest.importorskip("ros2_lite", reason="ros2_lite is not installed (a real ros2cli is, see docs/ros2_cli.md)")

ROS2 = executable("ros2")


def ros2(domain_id, *args, timeout=60.0):
    return subprocess.run([ROS2, *args], capture_output=True, text=True, timeout=timeout,
                          env=ros_env(domain_id, ROS2_LITE_NO_DEFER="1"))


def ok(out) -> str:
    assert out.returncode == 0 and "Traceback" not in out.stderr, (out.args, out.returncode, out.stdout, out.stderr)
    return out.stdout


def test_the_lifecycle_verbs_and_a_deactivate_from_the_command_line_stops_a_moving_robot(domain_id, probe):
    from std_msgs.msg import UInt8

    from gridnav_core import interfaces as ifc

    with RecordingFirmware() as robot, NodeProcess(
            "firebird_bridge", domain_id=domain_id,
            params={"port": robot.device_path, "drive_time_per_cell": 5.0, "cmd_timeout": 30.0,
                    "resend_period": 0.0}) as bridge:
        action = probe.publisher(ifc.ACTION)
        probe.subscribe(ifc.FIREBIRD_STATUS)
        probe.wait_for_subscriber(action, timeout=15)
        probe.wait_for("/firebird/status", lambda m: m.data == "idle", timeout=15)   # autostart: active
        # A snapshot after its discovery time, as ros2cli's: on a loaded machine the bridge's services
        # can come later (a clean-clone run listed none), so it is asked again until a deadline.
        assert until_listed(domain_id, ("lifecycle", "nodes"), {"/firebird_bridge"}) == ["/firebird_bridge"]
        assert ok(ros2(domain_id, "lifecycle", "get", "firebird_bridge")) == "active [3]\n"

        t0 = time.monotonic()
        action.publish(UInt8(data=0))                                   # a 5 s drive north
        robot.wait_for(lambda log: [t for t, c in log if t >= t0 and c == "forward"], timeout=5)
        t_cli = time.monotonic()
        assert ok(ros2(domain_id, "lifecycle", "set", "/firebird_bridge", "deactivate")) == "Transitioning successful\n"
        stop = robot.wait_for(lambda log: [t for t, c in log if t >= t_cli and c == "stop"], timeout=5)[0]
        assert stop - t0 < 5.0, "the robot drove on to the end of its move"   # the drive was 5 s long
        probe.wait_for("/firebird/status", lambda m: m.data == "inactive", since=t_cli)
        bridge.wait_for_output(r"deactivated: stop sent to \S+; move 1 aborted \(not counted\)")

        listed = ok(ros2(domain_id, "lifecycle", "list", "/firebird_bridge"))
        assert listed.splitlines()[:3] == ["- cleanup [2]", "\tStart: inactive", "\tGoal: cleaningup"], listed
        assert "- activate [3]" in listed and "- shutdown [6]" in listed
        wrong = ros2(domain_id, "lifecycle", "set", "/firebird_bridge", "activat")
        assert wrong.returncode == 1 and wrong.stderr.strip() == (
            "ros2 lifecycle set: error: /firebird_bridge is inactive: it has no transition 'activat' from there "
            "(did you mean activate? available: cleanup [2], activate [3], shutdown [6])"), wrong.stderr
        # By id, as ros2cli takes it too: activate again; the robot stays still (no action came).
        assert ok(ros2(domain_id, "lifecycle", "set", "/firebird_bridge", "3")) == "Transitioning successful\n"
        probe.wait_for("/firebird/status", lambda m: m.data == "idle", since=t_cli)
        assert not [c for t, c in robot.snapshot() if t >= t_cli and c != "stop"]
        bridge.stop()
