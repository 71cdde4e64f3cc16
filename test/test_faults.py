"""Faults of the running graph: SIGKILL of any one process mid-move, a frozen bridge, the stop key; the robot stops.

The robot is a firmware emulator this test holds (``RecordingFirmware``): the bridge's port is
its pseudo-terminal, so every byte that reaches "the robot" is seen, and when. The drill
(gridnav_bringup.drill) runs bringup with the stand-in agent of test_bringup, waits until a
move is under way, kills one process and waits for the stop with a deadline. How fast the stop
comes on this machine is measured by `ros2 run gridnav_bringup drill` (docs/faults.md); here
the deadline is what a loaded machine still meets.
"""

import re
import sys
from pathlib import Path

import pytest

from gridnav_bringup.drill import run_drill
from gridnav_core import interfaces as ifc

pytestmark = [pytest.mark.ros, pytest.mark.slow]
STAND_IN = {"command": [sys.executable, str(Path(__file__).with_name("test_bringup.py")), "--stand-in-agent"],
            "parameters": {"mode": "infer"}}


@pytest.mark.parametrize("target", ["bringup", "firebird_bridge", "agent", "perception", "sim"])
def test_after_sigkill_of_any_process_the_robot_stops_and_nothing_is_left(target, domain_id, tmp_path):
    result = run_drill(target, agent=STAND_IN, sim={"camera_rate": 15.0}, domain=domain_id, workdir=tmp_path,
                       stop_timeout=10.0, gone_timeout=30.0)
    log = (tmp_path / f"bringup-{target}-kill.log").read_text(errors="replace")[-3000:]
    assert result.mid_move, f"the kill did not come mid-move: {result}\n{log}"
    assert result.stop_after_s is not None, f"no stop reached the robot after {target} was killed\n{log}"
    assert result.left_running == [], f"left running after {target} was killed: {result.left_running}\n{log}"


def test_a_frozen_bridge_is_stopped_in_its_place_and_its_episode_aborted(domain_id, tmp_path):
    """SIGSTOP of the bridge mid-drive: its heartbeat stops, bringup writes the stop byte itself (the
    frozen bridge still holds the port's lock), reports the episode aborted, kills it, exits 1."""
    result = run_drill("firebird_bridge", fault="freeze", agent=STAND_IN, sim={"camera_rate": 15.0},
                       domain=domain_id, workdir=tmp_path, stop_timeout=10.0, gone_timeout=30.0)
    log = (tmp_path / "bringup-firebird_bridge-freeze.log").read_text(errors="replace")
    assert result.mid_move, f"the freeze did not come mid-drive: {result}\n{log[-3000:]}"
    assert result.stop_after_s is not None, f"no stop reached the robot after the freeze\n{log[-3000:]}"
    assert result.moved_after_stop == 0, f"the robot was driven after the stop: {result}\n{log[-3000:]}"
    assert "firebird_bridge stopped answering (no heartbeat for" in log, log[-3000:]
    assert result.aborted, f"the episode under way was not reported aborted\n{log[-3000:]}"
    assert result.exit_status == 1, f"bringup exited {result.exit_status}\n{log[-3000:]}"
    assert result.left_running == [], f"left running: {result.left_running}\n{log[-3000:]}"


def test_the_stop_key_engages_the_latched_emergency_stop(domain_id, tmp_path):
    """Space on bringup's terminal (a pseudo-terminal here): the stop byte, status estop, and the robot
    stays still while the graph goes on; Ctrl-C then ends it cleanly, the terminal given back."""
    result = run_drill("firebird_bridge", fault="key", agent=STAND_IN, sim={"camera_rate": 15.0},
                       domain=domain_id, workdir=tmp_path, stop_timeout=10.0, gone_timeout=30.0)
    log = (tmp_path / "bringup-firebird_bridge-key.log").read_text(errors="replace")
    assert result.stop_after_s is not None, f"no stop reached the robot after the key\n{log[-3000:]}"
    assert "emergency stop (asked on firebird/estop): stop sent" in log, log[-3000:]
    assert result.moved_after_stop == 0, f"the robot was driven after the stop: {result}\n{log[-3000:]}"
    assert result.exit_status == 0, f"bringup exited {result.exit_status}\n{log[-3000:]}"
    assert result.left_running == [], f"left running: {result.left_running}\n{log[-3000:]}"


def test_frames_labelled_rgb8_that_are_bgr8_stop_the_robot_after_its_first_wrong_drive(domain_id, tmp_path):
    """A camera that labels bgr8 frames rgb8 swaps the marker's red and blue: perception reads every
    heading about 180 degrees off, and the bridge turns the robot the wrong way round. A relay
    node of this test (the sim's frames relabelled) stands in for that camera; the bridge's drive
    check must engage the latched stop after the first drive that goes the wrong way."""
    import yaml
    from test_bringup import bringup_file

    cfg = bringup_file(tmp_path)
    data = yaml.safe_load(cfg.read_text())
    nodes = data["nodes"]
    sim = next(e for e in nodes if e["name"] == "sim")
    sim["arguments"] = ["--ros-args", "-r", f"{ifc.CAMERA_IMAGE.name}:={UNLABELLED}"]
    nodes.insert(nodes.index(sim) + 1, {"name": "relay", "command": [sys.executable, __file__, "--relay-as-rgb8"]})
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    from launch_harness import NodeProcess
    bringup = NodeProcess("bringup", "--config", str(cfg), "--domain-id", str(domain_id), "--time-scale", "4",
                          domain_id=domain_id, cwd=tmp_path)
    try:
        bringup.wait_for_output(r"\[relay\].*relaying", timeout=60)
        line = bringup.wait_for_output(r"emergency stop \(move (\d+) went ([\d.]+) cells (\d+) deg away from the "
                                       r"heading.*check the camera's encoding", timeout=90)
        assert int(line.group(3)) > 90
        stopped_at = int(line.group(1))
        # Only a drive that starts from a pose can be checked: before perception's first pose the bridge
        # plans by dead reckoning (a loaded clean-clone run drove 3 moves so before the first pose).
        sources = dict(re.findall(r"\[firebird_bridge\]: move (\d+): action \d+ from heading \S+ deg \((\w+)",
                                  bringup.output()))
        checkable = [n for n in range(1, stopped_at + 1) if sources.get(str(n)) == "pose"]
        assert checkable and len(checkable) <= 3, \
            f"the wrong way was driven {len(checkable)} times from a known pose before the stop: {sources}"
        assert bringup.stop(30) == 0
    finally:
        bringup.kill()


#: Where the sim's frames go in the relabelling test (a topic of this test, not of the graph's contract).
UNLABELLED = "camera/unlabelled"


def relay_as_rgb8() -> int:
    """A node that republishes the sim's frames on camera/image_raw with the encoding rgb8, bytes unchanged."""
    from gridnav_core.node import run
    from rclpy.node import Node

    class Relay(Node):
        def __init__(self, **kwargs):
            super().__init__("relay", **kwargs)
            topic = ifc.CAMERA_IMAGE
            self.pub = self.create_publisher(topic.msg_type, topic.name, topic.pub_qos())
            self.create_subscription(topic.msg_type, UNLABELLED, self.on_frame, topic.sub_qos())
            self.get_logger().info("relaying camera/unlabelled to camera/image_raw as rgb8")

        def on_frame(self, msg):
            msg.encoding = "rgb8"
            self.pub.publish(msg)
    return run(Relay)


if __name__ == "__main__" and "--relay-as-rgb8" in sys.argv:
    raise SystemExit(relay_as_rgb8())
