"""bringup's own ways to stop the robot, without ROS: the stop byte in the bridge's place, and the stop key."""

import os
import termios
import threading

from gridnav_bringup import safety
from gridnav_firebird.emulator import RecordingFirmware
from gridnav_firebird.link import SerialLink


def test_the_stop_byte_goes_out_past_a_frozen_bridges_lock_and_a_missing_port_is_named(tmp_path):
    with RecordingFirmware() as robot, SerialLink(robot.device_path) as bridge_holds_it:
        port, error = safety.send_stop({"port": robot.device_path})
        assert (port, error) == (robot.device_path, None)
        assert robot.wait_for(lambda log: [c for _, c in log], 5.0) == ["stop"]
        assert bridge_holds_it.is_open
    port, error = safety.send_stop({"port": str(tmp_path / "ttyGone")})
    assert port.endswith("ttyGone") and "No such file or directory" in error


def test_space_on_the_terminal_calls_the_stop_and_the_terminal_gets_its_mode_back():
    master, slave = os.openpty()
    try:
        before = termios.tcgetattr(slave)
        pressed = threading.Event()
        with os.fdopen(os.dup(slave), "rb", buffering=0) as stream:
            key = safety.StopKey(pressed.set, stream=stream)
            assert key.active
            during = termios.tcgetattr(slave)
            assert not during[3] & termios.ICANON and not during[3] & termios.ECHO   # cbreak: keys one by one
            assert during[3] & termios.ISIG                                           # Ctrl-C still interrupts
            os.write(master, b"x")             # another key: nothing
            os.write(master, b" ")
            assert pressed.wait(10.0) and len(key.presses) == 1
            key.close()
            key.close()                        # twice is fine (bringup's finally and atexit)
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)


def test_no_terminal_no_stop_key(tmp_path):
    with open(tmp_path / "input", "w+b") as not_a_terminal:
        key = safety.StopKey(lambda: None, stream=not_a_terminal)
        assert not key.active
        key.close()
