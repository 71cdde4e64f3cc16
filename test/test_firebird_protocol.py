"""The Firebird V serial protocol core: motion plans, dead reckoning, bad input."""

import math

import numpy as np
import pytest

from gridnav_firebird.motion import (
    Calibration, DriveCheck, HeadingTracker, PlanRun, Segment, action_heading, aim_at_cell_centre, check_action,
    check_drive, normalize, plan_move, turn_angle)
from gridnav_firebird.protocol import ByteMap, EchoChecker, ProtocolError

N, NE, E, SE, S, SW, W, NW = range(8)
CAL = Calibration(turn_time_per_45deg=0.3, drive_time_per_cell=1.25, pause_after_turn=0.2, min_turn_time=0.05)
STOCK = ByteMap()
DEG = math.pi / 180


def expected_steps(heading: int, action: int) -> int:
    """Signed 45-degree steps of the shortest turn, clockwise positive, a half turn clockwise.

    Counted by walking round the compass both ways: the independent check of turn_angle.
    """
    clockwise = next(k for k in range(8) if (heading + k) % 8 == action)
    anticlockwise = next(k for k in range(8) if (heading - k) % 8 == action)
    return clockwise if clockwise <= anticlockwise else -anticlockwise


def test_stock_bytes_are_the_keypad_layout():
    assert (STOCK.forward, STOCK.back, STOCK.left, STOCK.right, STOCK.stop) == (b"8", b"2", b"4", b"6", b"5")
    assert STOCK.command(b"6") == "right" and STOCK.command(b"7") is None


def test_hand_worked_moves():
    # North to east: a quarter turn clockwise, settle, one cell, stop.
    assert plan_move(0.0, E, CAL).segments == (
        Segment(b"6", 0.6), Segment(b"5", 0.2), Segment(b"8", 1.25), Segment(b"5", 0.0))
    # North to north-west: 45 degrees anticlockwise, then a diagonal (1.41 cells).
    assert plan_move(0.0, NW, CAL).segments == (
        Segment(b"4", 0.3), Segment(b"5", 0.2), Segment(b"8", 1.76), Segment(b"5", 0.0))
    # Straight on: no turn and no settle.
    assert plan_move(math.pi, S, CAL).segments == (Segment(b"8", 1.25), Segment(b"5", 0.0))
    # East to north-west: three steps back anticlockwise, not five forward.
    plan = plan_move(action_heading(E), NW, CAL)
    assert plan.segments[0] == Segment(b"4", 0.9)
    assert plan.turn == pytest.approx(-3 * 45 * DEG)


def test_aiming_at_the_cell_centre_takes_out_sideways_drift():
    # On its cell's centre, aiming is the action's heading and one cell (sqrt 2 on a diagonal).
    assert aim_at_cell_centre((4.5, 3.5), N) == pytest.approx((0.0, 1.0))
    assert aim_at_cell_centre((4.5, 3.5), NE) == pytest.approx((45 * DEG, math.sqrt(2)))
    # 0.2 cells right of centre in cell (3, 4), going north: to (4.5, 2.5), a little left of north.
    heading, distance = aim_at_cell_centre((4.7, 3.5), N)
    assert heading == pytest.approx(normalize(math.atan2(-0.2, 1.0))) and distance == pytest.approx(math.hypot(0.2, 1))
    # behind the centre, going east: further to drive
    assert aim_at_cell_centre((4.2, 3.5), E) == pytest.approx((90 * DEG, 1.3))


def test_a_move_with_a_measured_position_drives_to_the_next_centre():
    plan = plan_move(0.0, N, CAL, position=(4.7, 3.5))
    assert plan.segments[0].byte == b"4"                      # a small turn left, back onto the column
    assert plan.distance == pytest.approx(math.hypot(0.2, 1.0))
    assert plan.segments[-2] == Segment(b"8", CAL.quantize(plan.distance * 1.25))
    # on the centre and facing the action: the plan without a position
    assert plan_move(0.0, E, CAL, position=(4.5, 3.5)).segments == plan_move(0.0, E, CAL).segments


@pytest.mark.parametrize("heading", range(8))
@pytest.mark.parametrize("action", range(8))
def test_every_action_from_every_heading(heading, action):
    plan = plan_move(heading * 45 * DEG, action, CAL)
    steps = expected_steps(heading, action)
    diagonal = action % 2 == 1
    drive = round(1.25 * (1.41 if diagonal else 1.0), 2)
    tail = [(b"8", drive), (b"5", 0.0)]
    if steps == 0:
        head = []
    else:
        head = [(b"6" if steps > 0 else b"4", round(abs(steps) * 0.3, 2)), (b"5", 0.2)]
    got = [(s.byte, s.duration) for s in plan.segments]
    assert [b for b, _ in got] == [b for b, _ in head + tail]
    assert [d for _, d in got] == pytest.approx([d for _, d in head + tail])
    assert plan.distance == (1.41 if diagonal else 1.0)
    assert plan.end_heading == pytest.approx(action * 45 * DEG)
    assert abs(steps) <= 4 and plan.bytes.endswith(b"5")


def test_a_half_turn_goes_clockwise_both_ways_round():
    for start in range(8):
        plan = plan_move(start * 45 * DEG, (start + 4) % 8, CAL)
        assert plan.segments[0] == Segment(b"6", 1.2)
    assert turn_angle(math.pi, 0.0) == pytest.approx(math.pi)
    assert turn_angle(0.0, math.pi) == pytest.approx(math.pi)


@pytest.mark.parametrize("heading_deg,action,byte,duration", [
    (10.0, N, b"4", 0.07),     # 10 deg left: 10/45 * 0.3 = 0.0667 s, to the nearest 10 ms
    (350.0, N, b"6", 0.07),    # across north the short way, clockwise
    (200.0, N, b"6", 1.07),    # 160 deg clockwise beats 200 deg anticlockwise
    (181.0, N, b"6", 1.19),    # just past south: clockwise is shorter
    (179.0, N, b"4", 1.19),    # just short of south: anticlockwise
    (160.0, NE, b"4", 0.77),   # 115 deg left: 0.7667 s
    (100.0, SE, b"6", 0.23),   # 35 deg right: 0.2333 s
    (-80.0, W, b"4", 0.07),    # negative headings are the same angles (280 deg)
    (720.0 + 45.0, E, b"6", 0.3),
])
def test_in_between_headings_turn_the_measured_angle(heading_deg, action, byte, duration):
    plan = plan_move(heading_deg * DEG, action, CAL)
    assert plan.segments[0].byte == byte
    assert plan.segments[0].duration == pytest.approx(duration)
    # Dead reckoning follows the rounded turn, so it lands within half a quantum of the target.
    error = turn_angle(plan.end_heading, action * 45 * DEG)
    assert abs(error) <= 0.5 * 0.01 / 0.3 * 45 * DEG + 1e-9


def test_tiny_heading_errors_are_not_turned():
    plan = plan_move(3.0 * DEG, N, CAL)            # 0.02 s < min_turn_time 0.05
    assert [s.byte for s in plan.segments] == [b"8", b"5"]
    assert plan.turn == 0.0 and plan.end_heading == pytest.approx(3.0 * DEG)
    no_minimum = Calibration(0.3, 1.25, min_turn_time=0.0)
    assert plan_move(3.0 * DEG, N, no_minimum).segments[0] == Segment(b"4", 0.02)
    assert [s.byte for s in plan_move(0.5 * DEG, N, no_minimum).segments] == [b"8", b"5"]  # rounds to 0 s


def test_pause_after_turn_zero_drives_straight_on_after_the_turn():
    cal = Calibration(0.3, 1.0, pause_after_turn=0.0)
    assert plan_move(0.0, SE, cal).segments == (Segment(b"6", 0.9), Segment(b"8", 1.41), Segment(b"5", 0.0))


def test_custom_byte_map_is_used():
    custom = ByteMap.from_strings({"forward": "w", "back": "s", "left": "a", "right": "d", "stop": " "})
    assert plan_move(0.0, W, CAL, custom).bytes == b"a w "
    control = ByteMap.from_strings({"stop": "\x05"})
    assert control.stop == b"\x05" and control.forward == b"8"


@pytest.mark.parametrize("strings,error", [
    ({"forward": "88"}, "exactly one character"),
    ({"forward": ""}, "exactly one character"),
    ({"forward": 8}, "exactly one character"),
    ({"forward": "\u0394"}, "code 0..255"),
    ({"forward": "5"}, "'forward' and 'stop' share the byte"),
    ({"jump": "j"}, "unknown motor command"),
])
def test_bad_byte_maps_are_named(strings, error):
    with pytest.raises(ProtocolError, match=error):
        ByteMap.from_strings(strings)


@pytest.mark.parametrize("action", [-1, 8, 255, 3.0, 2.5, "3", None, True, [1]])
def test_bad_actions_raise_value_error(action):
    with pytest.raises(ValueError, match="action"):
        plan_move(0.0, action, CAL)
    with pytest.raises(ProtocolError):
        check_action(action)


def test_integer_like_actions_are_accepted():
    assert check_action(np.uint8(7)) == 7 and check_action(np.int64(0)) == 0


@pytest.mark.parametrize("heading", [math.nan, math.inf, None, "north"])
def test_bad_headings_are_refused(heading):
    with pytest.raises(ProtocolError, match="heading"):
        plan_move(heading, N, CAL)


@pytest.mark.parametrize("fields,error", [
    (dict(turn_time_per_45deg=0.0), "turn_time_per_45deg must be a positive"),
    (dict(drive_time_per_cell=-1.0), "drive_time_per_cell must be a positive"),
    (dict(drive_time_per_cell=math.nan), "drive_time_per_cell"),
    (dict(pause_after_turn=-0.1), "pause_after_turn must be zero or more"),
])
def test_bad_calibration_is_named(fields, error):
    args = dict(turn_time_per_45deg=0.3, drive_time_per_cell=1.0)
    args.update(fields)
    with pytest.raises(ProtocolError, match=error):
        Calibration(**args)


def test_dead_reckoning_adds_up_the_turns():
    tracker = HeadingTracker()
    assert tracker.heading == 0.0
    for action in (E, SW, SW, N, NW, SE):
        plan = plan_move(tracker.heading, action, CAL)
        assert tracker.apply(plan) == pytest.approx(action * 45 * DEG)
    # A measured heading replaces the estimate; the next plan starts from it.
    tracker.reset(-10 * DEG)
    assert tracker.heading == pytest.approx(350 * DEG)
    plan = plan_move(tracker.heading, N, CAL)
    tracker.apply(plan)
    assert turn_angle(tracker.heading, 0.0) == pytest.approx(-(0.07 / 0.3 * 45 - 10) * DEG)
    # A skipped turn leaves the error where it was.
    tracker.reset(2 * DEG)
    tracker.apply(plan_move(tracker.heading, N, CAL))
    assert tracker.heading == pytest.approx(2 * DEG)


def test_normalize_wraps_into_one_turn():
    assert normalize(-math.pi / 2) == pytest.approx(3 * math.pi / 2)
    assert normalize(2 * math.pi) == 0.0
    assert 0.0 <= normalize(-1e-18) < 2 * math.pi


def test_plan_run_releases_bytes_at_their_times():
    plan = plan_move(0.0, E, CAL)      # right 0.6, stop 0.2, forward 1.25, stop
    run = PlanRun(plan, start=100.0)
    assert run.due(100.0) == [b"6"] and run.next_time == pytest.approx(100.6)
    assert run.due(100.5) == []
    assert run.due(100.6) == [b"5"] and run.next_time == pytest.approx(100.8)
    # Late: everything that is due comes out in order, the final stop included.
    assert run.due(110.0) == [b"8", b"5"]
    assert run.done and run.next_time is None and run.end_time == pytest.approx(102.05)


def test_echo_checker_matches_resyncs_and_flags_silence():
    echo = EchoChecker()
    echo.sent(b"65", now=0.0)
    echo.sent(b"8", now=0.1)
    assert echo.received(b"6") == [] and echo.matched == 1
    assert echo.received(b"8") == [] and echo.lost == 1        # the echo of '5' never came
    assert echo.received(b"x") == [b"x"]                     # echoes nothing that was sent
    echo.sent(b"5", now=1.0)
    assert echo.overdue(now=1.5, limit=1.0) == 0
    assert echo.overdue(now=2.5, limit=1.0) == 1
    echo.clear()
    assert echo.overdue(now=9.0, limit=1.0) == 0
    small = EchoChecker(keep=4)
    small.sent(b"5" * 10, now=0.0)
    assert small.lost == 6 and small.overdue(1.0, 0.5) == 4


def test_the_motion_byte_in_force_is_due_again_every_resend_period():
    cal = Calibration(turn_time_per_45deg=0.3, drive_time_per_cell=1.0, pause_after_turn=0.2)
    run = PlanRun(plan_move(0.0, 2, cal), start=10.0)     # east from north: right, stop, forward, stop
    stop = ByteMap().stop
    assert run.resend_time(0.1, stop) is None             # nothing played yet
    assert run.due(10.0) == [b"6"]
    assert run.resend_time(0.1, stop) == pytest.approx(10.1) and run.resend_time(0.0, stop) is None
    assert run.resend(10.12) == b"6" and run.resend_time(0.1, stop) == pytest.approx(10.22)
    assert run.due(10.6) == [b"5"]                         # the pause after the turn: a stop is not resent
    assert run.resend_time(0.1, stop) is None
    assert run.due(10.8) == [b"8"] and run.resend_time(0.25, stop) == pytest.approx(11.05)
    assert run.due(11.8) == [b"5"] and run.done and run.resend_time(0.1, stop) is None


@pytest.mark.parametrize("end, reversed_, off", [
    ((4.5, 5.6), False, 0.0),      # north, as believed
    ((4.5, 7.4), True, 180.0),     # south: the other way
    ((5.4, 6.5), False, 90.0),     # east: at right angles, not beyond
    ((5.2, 7.2), True, 135.0),     # south-east: more than 90 degrees off
    ((4.5, 6.7), False, 180.0),    # backwards but only 0.2 cells: too little to judge
])
def test_a_drive_is_judged_by_its_displacement_against_the_heading(end, reversed_, off):
    check = check_drive((4.5, 6.5), end, 0.0, min_distance=0.3)
    assert check.reversed == reversed_ and check.off_by_deg == pytest.approx(off, abs=0.5)
    east = check_drive((4.5, 6.5), (5.5, 6.5), math.pi / 2, min_distance=0.3)   # headings are clockwise from north
    assert not east.reversed and east.off_by_deg == pytest.approx(0.0, abs=1e-6)
    assert check_drive((4.5, 6.5), (4.5, 6.5), 0.0, 0.3) == DriveCheck(0.0, 0.0, False)
