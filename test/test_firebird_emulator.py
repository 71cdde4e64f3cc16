"""The robot-side firmware emulator, and the serial link, on real pseudo-terminals."""

import time

import pytest
import serial

from gridnav_core import config
from gridnav_firebird.emulator import CommandDecoder, FirmwareEmulator, LineTap
from gridnav_firebird.link import SerialLink, SerialLinkError
from gridnav_firebird.protocol import ByteMap, ProtocolError

STOCK = ByteMap(forward=b"8", back=b"2", left=b"4", right=b"6", stop=b"5")


def poll_until(emulator, count, timeout=2.0):
    """Poll like the sim node would until ``count`` commands came (the pty is asynchronous)."""
    got, deadline = [], time.monotonic() + timeout
    while len(got) < count and time.monotonic() < deadline:
        got += emulator.poll()
        time.sleep(0.005)
    return got


def read_until(port, count, timeout=2.0):
    data, deadline = b"", time.monotonic() + timeout
    while len(data) < count and time.monotonic() < deadline:
        data += port.read(count - len(data))
    return data


def test_decoder_maps_stock_bytes_and_counts_the_rest():
    decoder = CommandDecoder(STOCK)
    assert decoder.feed(b"8246 5") == ["forward", "back", "left", "right", "stop"]
    assert decoder.feed(b"79x\n") == [] and decoder.unknown == 5   # buzzer keys, letters, space, newline
    assert decoder.received == 10


def test_decoder_takes_another_firmwares_map():
    decoder = CommandDecoder(ByteMap.from_strings({"forward": "w", "back": "s", "left": "a", "right": "d",
                                                   "stop": "\x05"}))
    assert decoder.feed(b"wad\x058") == ["forward", "left", "right", "stop"] and decoder.unknown == 1


@pytest.mark.parametrize("byte_map,error", [
    ({"stop": "8"}, "share the byte"),
    ({"stop": "55"}, "exactly one character"),
    ({"jump": "j"}, "unknown motor command"),
])
def test_decoder_refuses_bad_maps(byte_map, error):
    with pytest.raises(ValueError, match=error):
        CommandDecoder(ByteMap.from_strings(byte_map))


def test_byte_map_comes_from_the_bridge_parameters_and_both_sides_agree():
    # One parser for both ends of the line: the emulator reads the bridge's own parameters.
    params = config.ros_parameters("firebird.yaml", "firebird_bridge")
    bridge = ByteMap.from_strings({c: params[f"byte_{c}"] for c in ("forward", "back", "left", "right", "stop")})
    assert CommandDecoder().byte_map == bridge == ByteMap.from_parameters(params)
    other = {**params, "byte_stop": "\x05", "byte_forward": "w"}   # a control byte, a letter
    assert CommandDecoder(ByteMap.from_parameters(other)).feed(b"w\x05") == ["forward", "stop"]
    with pytest.raises(ProtocolError, match="byte for 'left' must be a string of exactly one character"):
        ByteMap.from_parameters({**params, "byte_left": 4})
    with pytest.raises(ProtocolError, match="lack byte_back"):
        ByteMap.from_parameters({k: v for k, v in params.items() if k != "byte_back"})


def test_pty_is_a_serial_port_that_echoes_and_decodes():
    with FirmwareEmulator(STOCK) as emulator:
        assert emulator.device_path.startswith("/dev/pts/")
        with serial.Serial(emulator.device_path, 9600, timeout=0.5) as port:
            port.write(b"8x5")
            got = poll_until(emulator, 2)
            assert [c for _, c in got] == ["forward", "stop"]
            assert emulator.decoder.unknown == 1
            assert read_until(port, 3) == b"8x5"          # every byte echoed, unknown ones too
            assert emulator.poll() == []


def test_a_tapped_line_records_every_command_and_passes_it_on():
    """LineTap: the bridge's end echoes and records; the robot behind it (another emulator) gets every
    command in order, those sent before it was connected too."""
    with FirmwareEmulator(STOCK) as robot, LineTap() as tap:
        with serial.Serial(tap.device_path, 9600, timeout=0.5) as bridge:
            bridge.write(b"8")
            assert tap.wait_for(lambda log: len(log) == 1, 5)
            tap.connect(robot.device_path)
            bridge.write(b"45")
            assert read_until(bridge, 3) == b"845"   # the bridge's echo, from the tap
            assert [c for _, c in poll_until(robot, 3)] == ["forward", "left", "stop"]
        assert [c for _, c in tap.snapshot()] == ["forward", "left", "stop"]


def test_timestamps_are_the_poll_time_or_the_clock():
    with FirmwareEmulator(STOCK, clock=lambda: 42.0) as emulator:
        with serial.Serial(emulator.device_path, 9600, timeout=0.5) as port:
            port.write(b"4")
            assert poll_until(emulator, 1) == [(42.0, "left")]
            port.write(b"6")
            got, deadline = [], time.monotonic() + 2
            while not got and time.monotonic() < deadline:
                got = emulator.poll(now=7.5)      # the stamp given wins over the clock
            assert got == [(7.5, "right")]


def test_echo_can_be_switched_off():
    with FirmwareEmulator(STOCK, echo=False) as emulator:
        with serial.Serial(emulator.device_path, 9600, timeout=0.2) as port:
            port.write(b"8")
            assert [c for _, c in poll_until(emulator, 1)] == ["forward"]
            assert port.read(1) == b""


def test_the_device_survives_the_bridge_closing_and_reopening_it():
    with FirmwareEmulator(STOCK) as emulator:
        for byte, command in ((b"8", "forward"), (b"2", "back")):
            with SerialLink(emulator.device_path, 9600) as link:
                link.write(byte)
                assert [c for _, c in poll_until(emulator, 1)] == [command]
            assert emulator.poll() == []   # nobody on the slave: no data, no error


def test_link_reads_the_echo_without_waiting():
    with FirmwareEmulator(STOCK) as emulator, SerialLink(emulator.device_path, 9600) as link:
        start = time.monotonic()
        assert link.read_available() == b""
        assert time.monotonic() - start < 0.1
        link.write(b"5")
        poll_until(emulator, 1)
        data, deadline = b"", time.monotonic() + 2
        while not data and time.monotonic() < deadline:
            data = link.read_available()
        assert data == b"5"


def test_link_names_a_missing_port(tmp_path):
    link = SerialLink(str(tmp_path / "ttyNothing"), 9600)
    with pytest.raises(SerialLinkError, match=f"cannot open serial port {tmp_path}/ttyNothing at 9600 baud: "
                                              "No such file or directory"):
        link.open()
    assert not link.is_open
    with pytest.raises(SerialLinkError, match="is not open"):
        link.write(b"5")


def test_link_refuses_a_port_already_in_use():
    with FirmwareEmulator(STOCK) as emulator, SerialLink(emulator.device_path) as first:
        with pytest.raises(SerialLinkError, match=f"cannot open serial port {emulator.device_path}"):
            SerialLink(emulator.device_path).open()
        assert first.is_open


def test_link_raises_when_the_robot_side_hangs_up():
    emulator = FirmwareEmulator(STOCK)
    link = SerialLink(emulator.device_path)
    link.open()
    emulator.close()
    with pytest.raises(SerialLinkError, match=f"read from serial port {emulator.device_path} failed"):
        link.read_available()
    assert not link.is_open                      # closed on failure, ready to be reopened
    emulator = FirmwareEmulator(STOCK)
    link = SerialLink(emulator.device_path)
    link.open()
    emulator.close()
    with pytest.raises(SerialLinkError, match=f"write to serial port {emulator.device_path} failed"):
        link.write(b"5")


def test_closed_emulator_is_refused():
    emulator = FirmwareEmulator(STOCK)
    path = emulator.device_path
    emulator.close()
    assert emulator.closed
    with pytest.raises(ValueError, match="closed"):
        emulator.poll()
    emulator.close()                             # twice is harmless


def test_a_stop_can_be_written_past_the_exclusive_lock_of_a_frozen_holder():
    """What bringup does for a frozen bridge: the bridge still holds the port's lock; a second link
    opened without it gets the stop byte through."""
    with FirmwareEmulator(STOCK) as emulator, SerialLink(emulator.device_path) as frozen:
        with SerialLink(emulator.device_path, exclusive=False) as stand_in:
            stand_in.write(b"5")
        assert [c for _, c in poll_until(emulator, 1)] == ["stop"]
        assert frozen.is_open


def test_the_command_timeout_stops_running_motors_after_a_silence_and_only_then():
    with FirmwareEmulator(STOCK, command_timeout_s=0.5) as emulator:
        with serial.Serial(emulator.device_path, 9600, timeout=0.5) as port:
            port.write(b"8")
            assert wait_poll(emulator, 10.0) == [(10.0, "forward")]
            assert emulator.poll(now=10.4) == []            # within the timeout: still driving
            port.write(b"8")                                 # the bridge's resend
            assert wait_poll(emulator, 10.45) == [(10.45, "forward")]
            assert emulator.poll(now=10.9) == []             # 0.45 s after the resend
            assert emulator.poll(now=10.96) == [(10.96, "stop")] and emulator.timeouts == 1
            assert emulator.poll(now=20.0) == []             # stopped: nothing more to time out
            port.write(b"5")
            assert wait_poll(emulator, 21.0) == [(21.0, "stop")]
            assert emulator.poll(now=30.0) == [] and emulator.timeouts == 1   # stopped robots never time out
    with FirmwareEmulator(STOCK) as stock:                   # the stock firmware: no timeout at all
        with serial.Serial(stock.device_path, 9600, timeout=0.5) as port:
            port.write(b"8")
            assert wait_poll(stock, 0.0) == [(0.0, "forward")]
            assert stock.poll(now=100.0) == [] and stock.timeouts == 0
    with pytest.raises(ValueError, match="command_timeout_s"):
        FirmwareEmulator(STOCK, command_timeout_s=-1)


def wait_poll(emulator, now, timeout=2.0):
    """Poll at the fixed time ``now`` until what was written arrives."""
    got, deadline = [], time.monotonic() + timeout
    while not got and time.monotonic() < deadline:
        got = emulator.poll(now=now)
    return got
