"""Faults of the running graph: SIGKILL of any one process mid-move, and the robot still stops.

The robot is a firmware emulator this test holds (``RecordingFirmware``): the bridge's port is
its pseudo-terminal, so every byte that reaches "the robot" is seen, and when. The drill
(gridnav_bringup.drill) runs bringup with the stand-in agent of test_bringup, waits until a
move is under way, kills one process and waits for the stop with a deadline. How fast the stop
comes on this machine is measured by `ros2 run gridnav_bringup drill` (docs/faults.md); here
the deadline is what a loaded machine still meets.
"""

import sys
from pathlib import Path

import pytest

from gridnav_bringup.drill import run_drill

pytestmark = [pytest.mark.ros, pytest.mark.slow]
STAND_IN = {"command": [sys.executable, str(Path(__file__).with_name("test_bringup.py")), "--stand-in-agent"],
            "parameters": {"mode": "infer"}}


@pytest.mark.parametrize("target", ["bringup", "firebird_bridge", "agent", "perception", "sim"])
def test_after_sigkill_of_any_process_the_robot_stops_and_nothing_is_left(target, domain_id, tmp_path):
    result = run_drill(target, agent=STAND_IN, sim={"camera_rate": 15.0}, domain=domain_id, workdir=tmp_path,
                       stop_timeout=10.0, gone_timeout=30.0)
    log = (tmp_path / f"bringup-{target}.log").read_text(errors="replace")[-3000:]
    assert result.mid_move, f"the kill did not come mid-move: {result}\n{log}"
    assert result.stop_after_s is not None, f"no stop reached the robot after {target} was killed\n{log}"
    assert result.left_running == [], f"left running after {target} was killed: {result.left_running}\n{log}"
