"""The continuous Firebird V model (gridnav_sim.robot): ideal geometry, physical noise, time scale, seeds."""

import math

import numpy as np
import pytest

from gridnav_core import config
from gridnav_core.config import ConfigError
from gridnav_sim.physical.robot import DiffDriveRobot, MotionNoise, RobotGeometry, Verdict, normalize

GEOMETRY = RobotGeometry.from_config()
CELL = config.load("gridnav.yaml")["arena"]["cell_size_m"]
IDEAL = MotionNoise.from_config("grid")
PHYSICAL = MotionNoise.from_config("physical")
DRIVE = GEOMETRY.drive_time_per_cell(CELL)
TURN = GEOMETRY.turn_time_per_45deg()


def robot(noise=IDEAL, seed=None, **kw):
    kw.setdefault("x", 4.5)
    kw.setdefault("y", 6.5)
    return DiffDriveRobot(GEOMETRY, noise, CELL, seed=seed, **kw)


def play(r, script, t0=0.0, scale=1.0, until=None):
    """Send ``[(seconds, command), ...]`` (times at time_scale 1) and integrate past the end."""
    for t, name in script:
        r.command(t0 + t / scale, name)
    r.advance(t0 + (until if until is not None else script[-1][0] + 2.0) / scale)
    return r.pose


def angle_diff(a, b):
    return math.remainder(a - b, 2 * math.pi)


# --------------------------------------------------------------------------- ideal
def test_ideal_robot_from_the_data_sheet():
    # 75 RPM on 51 mm wheels is 0.2 m/s; the spin rate follows from the wheel base.
    assert GEOMETRY.wheel_speed_m_s == pytest.approx(75 / 60 * math.pi * 0.051)
    assert GEOMETRY.spin_rate_rad_s == pytest.approx(2 * GEOMETRY.wheel_speed_m_s / GEOMETRY.wheel_base_m)
    assert IDEAL.is_ideal and not PHYSICAL.is_ideal


@pytest.mark.parametrize("heading", [0.0, math.pi / 4, math.pi / 2, 3 * math.pi / 4, math.pi, 5.5])
def test_ideal_drive_of_drive_time_per_cell_moves_exactly_one_cell(heading):
    r = robot(heading=heading)
    pose = play(r, [(0.3, "forward"), (0.3 + DRIVE, "stop")])
    moved = math.hypot(pose.x - 4.5, pose.y - 6.5)
    assert moved == pytest.approx(1.0, abs=1e-9)
    # along the heading: (sin h, -cos h) in (x, y)
    assert pose.x - 4.5 == pytest.approx(math.sin(heading), abs=1e-9)
    assert pose.y - 6.5 == pytest.approx(-math.cos(heading), abs=1e-9)
    assert angle_diff(pose.heading, heading) == pytest.approx(0.0, abs=1e-12)
    assert r.odometer_m == pytest.approx(CELL, abs=1e-9)
    # back returns to the start
    pose = play(r, [(5.0, "back"), (5.0 + DRIVE, "stop")])
    assert (pose.x, pose.y) == pytest.approx((4.5, 6.5), abs=1e-9)


@pytest.mark.parametrize("command,sign", [("right", 1), ("left", -1)])
@pytest.mark.parametrize("eighths", [1, 2, 3, 4])
def test_ideal_spin_of_turn_time_per_45deg_turns_exactly_45_degrees(command, sign, eighths):
    r = robot()
    pose = play(r, [(0.1, command), (0.1 + eighths * TURN, "stop")])
    assert angle_diff(pose.heading, sign * eighths * math.pi / 4) == pytest.approx(0.0, abs=1e-9)
    assert (pose.x, pose.y) == pytest.approx((4.5, 6.5), abs=1e-12)  # a spin in place


def test_the_bridge_calibration_defaults_are_the_ideal_robots_numbers():
    bridge = config.ros_parameters("firebird.yaml", "firebird_bridge")
    # firebird.yaml writes them to the millisecond
    assert bridge["turn_time_per_45deg"] == pytest.approx(TURN, abs=5e-4)
    assert bridge["drive_time_per_cell"] == pytest.approx(DRIVE, abs=5e-4)


def test_the_pose_does_not_depend_on_how_often_advance_is_called():
    script = [(0.0, "right"), (0.21, "stop"), (0.4, "forward"), (1.9, "stop")]
    coarse, fine = robot(PHYSICAL, seed=3), robot(PHYSICAL, seed=3)
    for t, name in script:
        coarse.command(t, name)
        fine.command(t, name)
    for k in range(1, 40):
        coarse.advance(k * 0.1)
    for k in range(1, 4000):
        fine.advance(k * 0.001)
    assert coarse.pose == pytest.approx(fine.pose, abs=1e-12)


# ------------------------------------------------------------------------ physical
def expected_drive_m(noise, duration):
    """Mean distance of one drive from rest: slip shortens it, and the wheels spin up with
    spin_up_time_s but brake with brake_time_s, so (spin_up - brake) * v of it is lost."""
    v = GEOMETRY.wheel_speed_m_s
    return v * (1 - noise.slip_mean) * (duration - (noise.spin_up_time_s - noise.brake_time_s))


def test_physical_straight_drive_moves_the_expected_distance_on_average_and_curves_a_little():
    runs = 300
    dist, sideways = [], []
    for seed in range(runs):
        r = robot(PHYSICAL, seed=seed, heading=0.0)
        pose = play(r, [(0.0, "forward"), (DRIVE, "stop")])
        dist.append((6.5 - pose.y) * CELL)
        sideways.append((pose.x - 4.5) * CELL)
    dist, sideways = np.array(dist), np.array(sideways)
    want = expected_drive_m(PHYSICAL, DRIVE)
    # Within 4 standard errors of the model's mean; no two runs alike; not the ideal cell.
    assert abs(dist.mean() - want) < 4 * dist.std() / math.sqrt(runs) + 1e-4, (dist.mean(), want)
    assert dist.std() > 1e-3
    assert want < 0.985 * CELL
    # The per-run left/right mismatch bends drives both ways, by millimetres.
    assert sideways.min() < -1e-3 and sideways.max() > 1e-3
    assert np.abs(sideways).max() < 0.1 * CELL


def test_physical_turn_turns_the_expected_angle_within_its_noise():
    runs = 300
    turned = []
    for seed in range(runs):
        r = robot(PHYSICAL, seed=seed)
        pose = play(r, [(0.0, "right"), (2 * TURN, "stop")])
        turned.append(angle_diff(pose.heading, 0.0))
    turned = np.degrees(turned)
    n = PHYSICAL
    rate = math.degrees(GEOMETRY.spin_rate_rad_s) * (1 - n.slip_mean)
    want = rate * (2 * TURN - (n.spin_up_time_s - n.brake_time_s))
    # noise of one turn: the turn gain, slip and the battery and mismatch factors
    sd = want * math.hypot(n.turn_gain_sd, n.slip_sd, n.battery_speed_sd)
    assert abs(turned.mean() - want) < 4 * sd / math.sqrt(runs), (turned.mean(), want)
    assert 0.5 * sd < turned.std() < 2 * sd, (turned.std(), sd)
    assert np.all(np.abs(turned - want) < 5 * sd)
    assert abs(want - 90.0) > 1.0   # the physical robot is off the grid world's 90 degrees


def test_latency_delays_every_command_in_order():
    noise = MotionNoise.from_config("grid", latency_mean_s=0.05, latency_sd_s=0.02)
    r = robot(noise, seed=1)
    effects = [r.command(t, name) for t, name in [(0.0, "forward"), (0.001, "stop"), (0.5, "right")]]
    assert effects[0] > 0.0 and effects[1] >= effects[0] and effects[2] > 0.5
    applied = []
    r.on_command(lambda name, t: applied.append((name, t)))
    r.advance(2.0)
    assert [n for n, _ in applied] == ["forward", "stop", "right"]
    assert [t for _, t in applied] == pytest.approx(effects)


def test_spin_up_lag_gives_a_smooth_start():
    noise = MotionNoise.from_config("grid", spin_up_time_s=0.1)
    r = robot(noise)
    r.command(0.0, "forward")
    r.advance(0.1)
    # after one time constant: 1 - 1/e of full speed
    assert r.wheel_speeds[0] == pytest.approx(GEOMETRY.wheel_speed_m_s * (1 - math.exp(-1)), rel=1e-3)


# ------------------------------------------------------------------ time scale, seed
@pytest.mark.parametrize("scale", [2.0, 5.0])
def test_time_scale_gives_the_same_trajectory_k_times_faster(scale):
    script = [(0.0, "right"), (3 * TURN, "stop"), (3 * TURN + 0.2, "forward"), (3 * TURN + 0.2 + DRIVE, "stop"),
              (2.5, "left"), (2.5 + TURN, "stop"), (2.9, "forward"), (2.9 + 1.41 * DRIVE, "stop")]
    slow = robot(PHYSICAL, seed=7)
    fast = robot(PHYSICAL, seed=7, time_scale=scale, start_time=100.0)
    for t, name in script:
        slow.command(t, name)
        fast.command(100.0 + t / scale, name)
    for k in range(1, 60):
        t = k * 0.1
        slow.advance(t)
        fast.advance(100.0 + t / scale)
        assert fast.pose == pytest.approx(slow.pose, abs=1e-9), t
    assert math.hypot(slow.pose.x - 4.5, slow.pose.y - 6.5) > 1.5  # it did go somewhere


def test_a_seed_makes_a_run_reproducible():
    script = [(0.0, "forward"), (DRIVE, "stop"), (1.5, "left"), (1.5 + TURN, "stop")]
    a = play(robot(PHYSICAL, seed=11), script)
    b = play(robot(PHYSICAL, seed=11), script)
    c = play(robot(PHYSICAL, seed=12), script)
    assert a == b
    assert a != c


def test_guard_blocks_and_halts():
    r = robot(heading=0.0)
    # a wall at y = 6.0: the body stops there, the wheels keep turning
    r.command(0.0, "forward")
    r.advance(3.0, lambda old, new: Verdict.BLOCK if new.y < 6.0 else Verdict.ACCEPT)
    assert 6.0 <= r.pose.y < 6.01 and r.current == "forward"
    # a halt stops the robot dead and drops what is queued
    r.command(3.0, "back")
    assert r.advance(4.0, lambda old, new: Verdict.HALT if new.y > 6.2 else Verdict.ACCEPT) == Verdict.HALT
    assert r.stopped and r.at_rest and 6.2 < r.pose.y < 6.21


def test_bad_commands_and_parameters_are_refused_by_name():
    r = robot()
    with pytest.raises(ValueError, match="unknown motor command 'jump'"):
        r.command(0.0, "jump")
    with pytest.raises(ConfigError, match="robot.wheel_base_m must be positive"):
        RobotGeometry.from_config(wheel_base_m=0.0)
    with pytest.raises(ConfigError, match="motion.slip_mean must be below 0.5"):
        MotionNoise.from_config("physical", slip_mean=0.7)
    with pytest.raises(ConfigError, match="time_scale must be positive"):
        robot(time_scale=0.0)
    with pytest.raises(ValueError, match="unknown world 'mars'"):
        MotionNoise.from_config("mars")


def test_normalize():
    assert normalize(-math.pi / 2) == pytest.approx(3 * math.pi / 2)
    assert normalize(2 * math.pi) == 0.0
