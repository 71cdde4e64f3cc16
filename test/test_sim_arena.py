"""Episode rules of the continuous arena (gridnav_sim.arena): footprint collisions, the end line,
the wall, the step limit, the visible collision; and the direct mode's animated grid moves.

Moves are played as the bridge plays them: the timed bytes of gridnav_firebird.protocol.plan_move.
"""

import math

import numpy as np
import pytest

from gridnav_core.gridworld import GridSpec
from gridnav_firebird.motion import Calibration, plan_move
from gridnav_perception.extractor import GridExtractor
from gridnav_sim.arena import ArenaBusy, GridArena, cell_of
from gridnav_sim.physical.arena import (ContinuousArena, WorldConfig, circle_hits, distance_to_square, move_cost,
                                        nudge_into, obstacle_square)
from gridnav_sim.render import ArenaRenderer

SPEC = GridSpec.from_config()
IDEAL = WorldConfig.from_config("grid")
PHYSICAL = WorldConfig.from_config("physical")
N, NE, E, SE, S, SW, W, NW = range(8)
RADIUS = PHYSICAL.footprint_radius_cells
BYTES = {b"8": "forward", b"2": "back", b"4": "left", b"6": "right", b"5": "stop"}
EXTRACTOR = GridExtractor()
RENDERER = ArenaRenderer(SPEC)


def calibration(world):
    # exact timings (no 10 ms rounding) so the ideal world is exact without snapping
    return Calibration(turn_time_per_45deg=world.robot.turn_time_per_45deg(),
                       drive_time_per_cell=world.robot.drive_time_per_cell(world.cell_size_m),
                       pause_after_turn=0.2, time_quantum=1e-6)


class Player:
    """Plays actions on an arena the way the bridge does, with time advancing in 10 ms ticks."""

    def __init__(self, world, start, obstacles, seed=0, **kw):
        self.arena = ContinuousArena(SPEC, world, seed=seed, **kw)
        self.cal = calibration(world)
        self.t = 0.0
        self.arena.start(self.t, 1, start, obstacles, optimal_cost=0.0)
        self.placed = self.arena.robot.pose
        self.record = None

    def act(self, action):
        plan = plan_move(self.arena.robot.pose.heading, action, self.cal)
        t = self.t
        for segment in plan.segments:
            self.arena.command(t, BYTES[segment.byte])
            t += segment.duration
        end = t + 0.5
        while self.t < end and self.record is None:
            self.t += 0.01
            self.record = self.arena.advance(self.t).record
        return self.record


def state_seen(arena):
    """What perception makes of a frame of the arena as shown."""
    pose = arena.shown_pose()
    frame = RENDERER.render(pose.x, pose.y, pose.heading, arena.obstacles)
    detection = EXTRACTOR.extract(np.ascontiguousarray(frame[:, :, ::-1]))
    assert detection is not None, pose
    return detection.state


# ------------------------------------------------------------------------ geometry
def test_disc_against_square_geometry():
    sq = obstacle_square((3, 4), 0.84)
    assert sq == pytest.approx((4.08, 3.08, 4.92, 3.92))
    assert distance_to_square(4.5, 3.5, sq) == 0.0                       # inside
    assert distance_to_square(4.5, 4.5, sq) == pytest.approx(0.58)        # below the block
    assert distance_to_square(5.5, 4.5, sq) == pytest.approx(math.hypot(0.58, 0.58))  # off its corner
    squares = {(3, 4): sq}
    assert circle_hits(4.5, 3.92 + RADIUS - 1e-3, RADIUS, squares) == (3, 4)   # overlapping by 1e-3
    assert circle_hits(4.5, 3.92 + RADIUS + 1e-3, RADIUS, squares) is None
    # the nearer of two blocks is the one hit
    squares[(3, 5)] = obstacle_square((3, 5), 0.84)
    assert circle_hits(5.0, 4.1, RADIUS, squares) in {(3, 4), (3, 5)}
    assert circle_hits(5.2, 4.1, RADIUS, squares) == (3, 5)
    assert cell_of(4.5, 3.5) == (3, 4) and cell_of(4.0, 3.5) is None and cell_of(4.0 + 1e-3, 3.5, 1e-6) == (3, 4)
    assert nudge_into((3, 4), 4.5, 4.2, 0.3) == pytest.approx((4.5, 3.7))
    assert move_cost(SPEC, 0.1) == 1.0 and move_cost(SPEC, math.pi / 4 + 0.1) == 1.41


# ------------------------------------------------------------------------ obstacles
@pytest.mark.parametrize("action,start,obstacle", [
    (N, (5, 4), (4, 4)), (E, (5, 4), (5, 5)), (W, (2, 7), (2, 6)), (S, (3, 2), (4, 2)), (NE, (6, 3), (5, 4)),
])
def test_physical_collision_stops_at_the_contact_point_and_is_shown_in_the_obstacle_cell(action, start, obstacle):
    p = Player(PHYSICAL, start, [obstacle])
    record = p.act(action)
    assert record is not None and record.outcome == "collision"
    assert record.hit == list(obstacle) and record.moves == 1
    # stopped where the disc first touches the block: within one integration step of the radius
    x, y = record.contact
    gap = distance_to_square(x, y, obstacle_square(obstacle, PHYSICAL.obstacle_side_cells))
    assert RADIUS - 1e-9 <= gap < RADIUS + 0.01
    assert cell_of(x, y) == tuple(start)                      # the true centre never left its cell
    # shown pushed into the obstacle cell: perception sees the agent on the obstacle, as after a
    # collision in the grid world
    shown = p.arena.shown_pose()
    assert cell_of(shown.x, shown.y) == obstacle and record.final_cell == list(obstacle)
    seen = state_seen(p.arena)
    assert np.array_equal(seen, SPEC.encode(obstacle, [obstacle], np.uint8))
    assert np.array_equal(p.arena.shown_state(), seen)
    # after the end the robot is frozen: more bytes change nothing
    before = p.arena.robot.pose
    p.arena.command(p.t, "forward")
    assert p.arena.advance(p.t + 2.0).record is None and p.arena.robot.pose == before


def test_diagonal_corner_cutting_between_two_obstacles_collides_in_the_physical_world_only():
    # From (5, 4) to (4, 5) between blocks on (4, 4) and (5, 5): the grid world allows it (only
    # the destination matters), the robot's 16 cm disc does not fit through the corners' gap.
    start, obstacles = (5, 4), [(4, 4), (5, 5)]
    physical = Player(PHYSICAL, start, obstacles)
    record = physical.act(NE)
    assert record is not None and record.outcome == "collision" and record.hit in ([4, 4], [5, 5])
    ideal = Player(IDEAL, start, obstacles)
    assert ideal.act(NE) is None
    pose = ideal.arena.robot.pose
    assert (pose.x, pose.y) == pytest.approx((5.5, 4.5), abs=1e-9)
    assert cell_of(pose.x, pose.y) == (4, 5) and not ideal.arena.done


def test_a_diagonal_past_one_obstacle_corner_scrapes_it_a_straight_pass_beside_it_does_not():
    # The diagonal's centre line passes 0.11 cells from a block's corner, less than the 0.32-cell radius.
    assert Player(PHYSICAL, (5, 4), [(4, 4)]).act(NE).outcome == "collision"
    # Driving straight past a block in the next column leaves 0.5 - 0.42 + 0.5 - 0.32 = 0.26 cells.
    p = Player(PHYSICAL, (6, 4), [(5, 5)], seed=1)
    assert p.act(N) is None and not p.arena.done


# ----------------------------------------------------------------------------- goal
@pytest.mark.parametrize("world", [IDEAL, PHYSICAL], ids=["ideal", "physical"])
def test_goal_when_the_centre_crosses_the_end_line(world):
    p = Player(world, (2, 3), [(1, 5)])
    assert p.act(N) is None
    record = p.act(N)
    assert record is not None and record.outcome == "success" and record.moves == 2
    pose = p.arena.robot.pose
    assert 0.98 < pose.y < 1.0            # stopped just past the line (the lower edge of row 0)
    assert record.final_cell[0] == 0
    assert record.cost == 2.0 and record.path_length_cells == pytest.approx(p.placed.y - pose.y, abs=0.02)
    assert SPEC.decode(state_seen(p.arena))[0][0] == 0   # perception sees the agent on the goal row


# ----------------------------------------------------------------------------- wall
def test_ideal_wall_bump_stays_put_like_the_grid_world():
    p = Player(IDEAL, (4, 0), [])
    assert p.act(W) is None and p.act(NW) is None
    pose = p.arena.robot.pose
    assert (pose.x, pose.y) == pytest.approx((0.5, 4.5), abs=1e-9)
    assert p.arena.bumps == 2 and p.arena.moves == 2 and p.arena.cost == pytest.approx(1.0 + 1.41)
    assert p.act(E) is None and p.arena.robot.pose.x == pytest.approx(1.5, abs=1e-9) and p.arena.bumps == 2


def test_physical_wall_stops_the_footprint_at_the_border():
    p = Player(PHYSICAL, (7, 6), [])
    assert p.act(S) is None
    pose = p.arena.robot.pose
    assert SPEC.rows - RADIUS - 1e-6 <= pose.y <= SPEC.rows - RADIUS + 1e-6   # touching the bottom edge
    assert cell_of(pose.x, pose.y) == (7, 6) and p.arena.bumps == 1


def test_physical_robot_at_a_slant_into_the_wall_slides_along_it():
    # Placed against the west wall facing 4 degrees outwards (placement error), a forward
    # command must still carry it north along the wall, not pin it there for good.
    p = Player(PHYSICAL, (4, 0), [])
    p.arena.robot.set_pose(RADIUS, 4.5, -math.radians(4.0))
    p.arena.command(0.0, "forward")
    p.arena.command(p.cal.drive_time_per_cell, "stop")
    while p.t < p.cal.drive_time_per_cell + 0.5:
        p.t += 0.01
        assert p.arena.advance(p.t).record is None
    pose = p.arena.robot.pose
    assert pose.x == pytest.approx(RADIUS, abs=1e-6)            # held at the wall...
    assert 3.2 < pose.y < 3.8 and p.arena.bumps == 1            # ...but about one cell further north


def test_ideal_world_does_not_slide_along_the_wall():
    p = Player(IDEAL, (4, 0), [])
    p.arena.robot.set_pose(0.5, 4.5, -math.radians(4.0))
    p.arena.command(0.0, "forward")
    p.arena.command(p.cal.drive_time_per_cell, "stop")
    while p.t < p.cal.drive_time_per_cell + 0.5:
        p.t += 0.01
        p.arena.advance(p.t)
    assert (p.arena.robot.pose.x, p.arena.robot.pose.y) == pytest.approx((0.5, 4.5), abs=1e-9)


# ----------------------------------------------------------------------- step limit
def test_timeout_after_max_steps_moves():
    p = Player(IDEAL, (6, 2), [])
    record = None
    for k in range(SPEC.max_steps):
        assert record is None, k
        record = p.act(E if k % 2 == 0 else W)
    assert record is not None and record.outcome == "timeout" and record.moves == SPEC.max_steps
    assert record.cost == SPEC.max_steps * 1.0 and record.path_length_cells == pytest.approx(SPEC.max_steps, abs=1e-4)


def test_a_start_in_the_middle_of_a_move_ignores_that_move_until_its_stop():
    p = Player(IDEAL, (6, 2), [])
    p.arena.command(0.0, "forward")
    p.arena.advance(0.3)
    p.arena.start(0.3, 2, (5, 5), [], 0.0)          # reset while the bridge is still driving
    p.arena.advance(1.0)
    assert p.arena.robot.pose[:2] == (5.5, 5.5)     # still where it was put
    p.arena.command(1.2, "stop")                     # the old move's last byte
    p.arena.command(1.3, "forward")                  # a new move counts again
    p.arena.advance(1.5)
    assert p.arena.robot.pose.y < 5.5 and p.arena.moves == 1


def test_ideal_snapping_absorbs_the_bridges_10ms_timing():
    cal = Calibration(turn_time_per_45deg=0.293, drive_time_per_cell=1.248, pause_after_turn=0.2)  # the bridge's
    p = Player(IDEAL, (6, 2), [])
    p.cal = cal
    for action in (NE, NE, E, N):
        assert p.act(action) is None
    pose = p.arena.robot.pose
    assert (pose.x, pose.y, pose.heading) == (5.5, 3.5, 0.0)


def test_placement_error_is_drawn_from_the_seed():
    a = ContinuousArena(SPEC, PHYSICAL, seed=5)
    b = ContinuousArena(SPEC, PHYSICAL, seed=5)
    a.start(0.0, 1, (4, 4), [], 0.0)
    b.start(0.0, 1, (4, 4), [], 0.0)
    assert a.robot.pose == b.robot.pose and a.robot.pose != (4.5, 4.5, 0.0)
    assert cell_of(a.robot.pose.x, a.robot.pose.y) == (4, 4)


# ------------------------------------------------------------------ direct mode
def test_grid_arena_moves_by_the_grid_worlds_transition_animated():
    g = GridArena(SPEC, move_duration=1.0)
    g.start(0.0, 1, (3, 3), [(2, 4)], optimal_cost=2.0)
    out = g.act(0.0, N)
    assert out.agent == (2, 3) and g.busy
    with pytest.raises(ArenaBusy, match="a move is in progress"):
        g.act(0.1, E)
    assert g.advance(0.65) == (False, None)
    mid = g.shown_pose()
    assert mid.x == 3.5 and 2.5 < mid.y < 3.5            # half way between the cell centres
    assert g.advance(1.0) == (True, None)
    assert g.shown_pose()[:2] == (3.5, 2.5) and not g.busy
    g.act(1.0, E)                                         # into the obstacle
    done, record = g.advance(2.0)
    assert done and record.outcome == "collision" and record.hit == [2, 4] and record.final_cell == [2, 4]
    assert record.moves == 2 and record.cost == 2.0 and record.path_length_cells == pytest.approx(2.0)
    with pytest.raises(ArenaBusy, match="episode 1 is over"):
        g.act(2.0, N)
    with pytest.raises(ValueError, match="out of range"):
        g.start(3.0, 2, (3, 3), [], 2.0) or g.act(3.0, 9)


def test_grid_arena_goal_and_bump():
    g = GridArena(SPEC)
    g.start(0.0, 1, (1, 0), [], optimal_cost=1.0)
    g.act(0.0, W)
    assert g.advance(0.0) == (True, None) and g.agent == (1, 0) and g.bumps == 1
    g.act(0.0, NE)
    done, record = g.advance(0.0)
    assert record.outcome == "success" and record.moves == 2 and record.cost == pytest.approx(2.41)


def test_an_aborted_episode_ends_where_the_robot_is_and_ignores_the_rest_of_the_move():
    p = Player(IDEAL, (6, 2), [])
    p.arena.command(0.0, "forward")                 # a drive the bridge never finished (frozen, say)
    p.arena.advance(0.3)
    at = p.arena.robot.pose
    record = p.arena.abort(0.3, "a fault")
    assert record.outcome == "aborted" and record.to_dict()["reason"] == "a fault"
    assert record.final_pose[:2] == [round(at.x, 6), round(at.y, 6)] and record.moves == 1
    assert p.arena.abort(0.4, "again") is None          # nothing under way any more
    p.arena.command(0.5, "forward")
    p.arena.advance(1.5)
    assert p.arena.robot.pose[:2] == at[:2], "the robot went on after the abort"
    g = GridArena(SPEC, move_duration=1.0)
    g.start(0.0, 1, (3, 3), [], optimal_cost=3.0)
    g.act(0.0, N)
    g.advance(0.65)
    assert g.abort(0.65, "a fault").outcome == "aborted" and g.done


def test_the_byte_in_force_written_again_is_the_same_move():
    """The bridge's resend (for a firmware with a command timeout): one move, one cell, however often
    its forward byte is written, the same as when it is written once."""
    once, resent = Player(IDEAL, (6, 2), []), Player(IDEAL, (6, 2), [])
    drive = calibration(IDEAL).drive_time_per_cell
    for p, times in ((once, [0.0]), (resent, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2])):
        for t in times:
            if t < drive:
                p.arena.command(t, "forward")
        p.arena.command(drive, "stop")
        p.arena.advance(drive + 0.5)
    assert resent.arena.moves == once.arena.moves == 1 and resent.arena.cost == once.arena.cost
    assert resent.arena.robot.pose == once.arena.robot.pose
    assert resent.arena.robot.pose[:2] == pytest.approx((2.5, 5.5), abs=1e-6)
