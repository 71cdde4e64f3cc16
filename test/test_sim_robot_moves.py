"""Robot moves in the batched grid world (gridnav_sim.robot_moves): the footprint's geometry, an
ideal robot that is the corner-aware grid world, drift that ends moves aside, and the config."""

import dataclasses
import math

import numpy as np
import pytest

from gridnav_core import config as gconfig
from gridnav_core.gridworld import GridSpec
from gridnav_sim.robot_moves import MoveModel, RobotMoves, bridges, load_moves
from gridnav_sim.vector import VectorGridWorld

SPEC = GridSpec.from_config()
COLLIDE = GridSpec.from_config(diagonal_past_obstacle="collide")
IDEAL = MoveModel(aim="cell_centre", seen_position_sd_cells=0.0, seen_heading_sd_deg=0.0, turn_step_deg=1e-6,
                  min_turn_deg=0.0, turn_gain=1.0, turn_loss_deg=0.0, turn_sd_deg=0.0, drive_step_cells=1e-6,
                  drive_gain=1.0, drive_loss_cells=0.0, drive_sd_cells=0.0, curvature_sd_deg_per_cell=0.0,
                  placement_sd_cells=0.0, placement_heading_sd_deg=0.0, footprint_radius_cells=0.32,
                  obstacle_side_cells=0.84)


def robot_at(x, y, heading=0.0, model=IDEAL, obstacles=()):
    moves = RobotMoves(SPEC, model, 1, seed=0)
    moves.x[:], moves.y[:], moves.heading[:] = x, y, heading
    mask = np.zeros((1, SPEC.n_cells), bool)
    for o in obstacles:
        mask[0, SPEC.index(o)] = True
    return moves, mask


@pytest.mark.parametrize("x_offset,touches", [(0.0, False), (0.25, False), (0.27, True), (-0.27, False)])
def test_a_straight_drive_touches_a_side_block_only_past_its_clearance(x_offset, touches):
    # A block east of the path: a centred robot passes it with 0.26 cells to spare (0.58 - 0.32).
    moves, mask = robot_at(4.5 + x_offset, 5.5, model=dataclasses.replace(IDEAL, aim="heading"), obstacles=[(4, 5)])
    out = moves.move(np.array([0]), mask)
    assert bool(out.collision[0]) == touches
    assert SPEC.cell(int(out.cell[0])) == ((4, 5) if touches else (4, 4))


def test_a_diagonal_past_a_corner_touches_it_and_a_clear_one_does_not():
    moves, mask = robot_at(4.5, 5.5, heading=math.pi / 4, obstacles=[(5, 5)])   # beside NE's path
    assert moves.move(np.array([1]), mask).collision[0]
    moves, mask = robot_at(4.5, 5.5, heading=math.pi / 4, obstacles=[(3, 6)])   # two cells on
    out = moves.move(np.array([1]), mask)
    assert not out.collision[0] and SPEC.cell(int(out.cell[0])) == (4, 5)


def test_a_drive_right_through_a_block_is_caught_even_with_both_ends_clear():
    # 2.2 cells straight north through the block at (4, 4): both ends are more than the
    # radius from it, the segment is not.
    model = dataclasses.replace(IDEAL, aim="heading", drive_gain=2.2)
    moves, mask = robot_at(4.5, 5.6, obstacles=[(4, 4)])
    out = moves.move(np.array([0]), mask)
    assert out.collision[0] and SPEC.cell(int(out.cell[0])) == (4, 4)


def test_the_end_line_ends_a_move_before_a_block_beyond_it_and_the_wall_stops_the_footprint():
    moves, mask = robot_at(2.5, 1.5, obstacles=[(1, 3)])
    out = moves.move(np.array([0]), mask)
    assert out.success[0] and not out.collision[0] and SPEC.cell(int(out.cell[0])) == (0, 2)
    moves, mask = robot_at(0.5, 5.5, heading=-math.pi / 2)
    out = moves.move(np.array([6]), mask)   # west, out of the arena: the grid world's bump
    assert out.bumped[0] and not out.collision[0] and moves.x[0] == pytest.approx(0.32)


def test_an_ideal_robot_with_the_centring_bridge_is_the_corner_aware_grid_world():
    n = 128
    ideal = VectorGridWorld(COLLIDE, n, episode_seed=3, robot_moves=IDEAL)
    grid = VectorGridWorld(COLLIDE, n, episode_seed=3)
    np.testing.assert_array_equal(ideal.reset(), grid.reset())
    rng = np.random.default_rng(0)
    collisions = 0
    for _ in range(200):
        r, c = np.divmod(grid.cell, SPEC.cols)
        # Random moves that stay in the arena (a bump leaves the robot against the wall, off-centre).
        ok = [(r + dr >= 0) & (r + dr < SPEC.rows) & (c + dc >= 0) & (c + dc < SPEC.cols) for dr, dc in SPEC.deltas]
        allowed = np.stack(ok, 1)
        actions = rng.integers(0, 8, n)
        while not allowed[np.arange(n), actions].all():
            redraw = ~allowed[np.arange(n), actions]
            actions[redraw] = rng.integers(0, 8, int(redraw.sum()))
        a, b = ideal.step(actions), grid.step(actions)
        np.testing.assert_array_equal(a.reward, b.reward)
        np.testing.assert_array_equal(a.collision, b.collision)
        np.testing.assert_array_equal(a.success, b.success)
        np.testing.assert_array_equal(a.obs, b.obs)
        collisions += int(b.collision.sum())
    assert collisions > 40   # the diagonals past corners among them


def test_a_curving_robot_on_the_paper_bridge_drifts_into_the_next_column_and_recentres_with_the_other():
    curve = dataclasses.replace(IDEAL, aim="heading", min_turn_deg=10.0)
    moves, mask = robot_at(4.5, 7.5, model=curve)
    moves.curvature[:] = math.radians(8.0)   # clockwise, east, 8 degrees per cell: below the shortest turn
    for _ in range(4):
        moves.move(np.array([0]), mask)
    assert moves.x[0] > 5.0   # four moves north ended one column east: a move one cell aside
    centring = dataclasses.replace(curve, aim="cell_centre")
    moves, mask = robot_at(4.5, 7.5, model=centring)
    moves.curvature[:] = math.radians(8.0)
    for _ in range(4):
        moves.move(np.array([0]), mask)
        assert abs(moves.x[0] - 4.5) < 0.25   # aimed at each cell's centre, it stays in its column


def test_noisy_moves_are_reproducible_from_the_seed():
    model = load_moves(bridges()[0])
    runs = []
    for _ in range(2):
        venv = VectorGridWorld(SPEC, 64, episode_seed=5, robot_moves=model)
        venv.reset()
        rng = np.random.default_rng(1)
        runs.append([venv.step(rng.integers(0, 8, 64)).reward.copy() for _ in range(50)])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))


def test_the_measured_bridges_load_and_bad_entries_are_refused_by_name():
    assert set(bridges()) == {"heading", "cell_centre"}
    for name in bridges():
        assert load_moves(name).aim == name
    with pytest.raises(gconfig.ConfigError, match="no moves of bridge 'sideways'"):
        load_moves("sideways")
    with pytest.raises(gconfig.ConfigError, match="turn_sd_deg must be a number >= 0"):
        dataclasses.replace(IDEAL, turn_sd_deg=-1.0)
    with pytest.raises(gconfig.ConfigError, match="missing keys \\['turn_gain'\\]"):
        MoveModel.from_mapping({k: v for k, v in IDEAL.to_dict().items() if k != "turn_gain"})
    with pytest.raises(ValueError, match="outcomes"):
        VectorGridWorld(SPEC, 2, robot_moves=IDEAL).outcomes()
