"""On-board perception and the mapper, pure cores, on frames the sim's forward camera renders.

The truth is gridnav_sim.visibility (which cells a pose reveals) and the layout; perception
sees only pixels, camera_info's intrinsics and the mount of config/onboard.yaml.
"""

import math

import numpy as np
import pytest

from gridnav_core.gridworld import GridSpec
from gridnav_firebird import motion
from gridnav_perception.mapping import Mapper, MapperSettings, Move, Pose
from gridnav_perception.onboard import (FREE, OCCUPIED, UNSEEN, Intrinsics, Mount, OnboardInputError,
                                        OnboardPerception, Settings)
from gridnav_sim.layouts import LayoutSampler
from gridnav_sim.onboard_view import OnboardRenderer
from gridnav_sim.planner import plan
from gridnav_sim.visibility import visible_cells

SPEC = GridSpec.from_config()


@pytest.fixture(scope="module")
def view():
    return OnboardRenderer(SPEC)


def intrinsics_of(info: dict) -> Intrinsics:
    return Intrinsics.from_camera_info(info["image_width"], info["image_height"], info["camera_matrix"]["data"],
                                       info["distortion_coefficients"]["data"], info["distortion_model"])


@pytest.fixture(scope="module")
def perception(view):
    return OnboardPerception(intrinsics_of(view.camera_info()), Mount.from_config(), Settings.from_config())


def label_of(perception, cell, heading, target) -> int:
    """The label of the local sample nearest ``target``'s centre for a robot on ``cell`` facing ``heading``."""
    m = perception.settings.range_m / 3.0   # metres per cell (range_cells is 3)
    dx, dy = (target[1] - cell[1]) * m, (target[0] - cell[0]) * m
    ahead, left = dx * math.sin(heading) - dy * math.cos(heading), -(dx * math.cos(heading) + dy * math.sin(heading))
    return int(perception.grid.index(np.array([[ahead, left]]))[0])


@pytest.mark.parametrize("world", ["grid", "physical"])
def test_it_agrees_with_the_visibility_model_on_rendered_frames(view, perception, world):
    """On the sim's frames, and on the same frames through the physical camera model (per-channel
    sensor noise, blur, the light drifting: without the median before the pixel classes, 87% of
    the revealed cells agreed, the board's noise read as the room's warm floor)."""
    from gridnav_sim.physical.camera import CameraModel, CameraNoise

    model = CameraModel(CameraNoise.from_config(world), seed=7)
    agents, masks = LayoutSampler(SPEC, "dynamic-dynamic", "random", episode_seed=7).sample(90)
    rng = np.random.default_rng(7)
    revealed = agreed = obstacles_revealed = unseen_called_free = 0
    for i in range(90):
        cell = SPEC.cell(agents[i])
        blocks = [SPEC.cell(k) for k in np.flatnonzero(masks[i])]
        # 1-24 obstacles: the paper's hardest scenario and three times its density, half each
        blocks = blocks + [SPEC.cell(k) for k in rng.permutation(np.flatnonzero(~masks[i]))[:int(rng.integers(0, 17))]
                           if SPEC.cell(k) != cell and SPEC.cell(k)[0] != SPEC.goal_row] if i % 2 else blocks
        action = int(rng.integers(SPEC.n_actions))
        heading = SPEC.heading_radians(action)
        labels = perception.observe(model.apply(view.render(cell[1] + 0.5, cell[0] + 0.5, heading, blocks), 1.0))
        seen = visible_cells(SPEC, view.camera, cell, action, blocks)
        for r in range(SPEC.rows):
            for c in range(SPEC.cols):
                if (r, c) == cell:
                    continue
                j = label_of(perception, cell, heading, (r, c))
                label = UNSEEN if j < 0 else labels[j]
                if (r, c) in seen:
                    truth = OCCUPIED if (r, c) in blocks else FREE
                    revealed += 1
                    agreed += label == truth
                    obstacles_revealed += truth == OCCUPIED
                elif label == FREE:
                    unseen_called_free += 1
    assert revealed > 200 and obstacles_revealed > 25, (revealed, obstacles_revealed)
    assert agreed / revealed >= 0.99, (agreed, revealed)
    assert unseen_called_free == 0


def test_a_block_in_front_hides_the_cell_behind_it(view, perception):
    cell, blocks = (6, 4), [(4, 4)]          # facing north, a block two cells ahead
    labels = perception.observe(view.render(4.5, 6.5, 0.0, blocks))
    assert visible_cells(SPEC, view.camera, cell, 0, blocks) == {(5, 4), (4, 3), (4, 4), (4, 5)}
    for free in ((5, 4), (4, 3), (4, 5)):
        assert labels[label_of(perception, cell, 0.0, free)] == FREE
    assert labels[label_of(perception, cell, 0.0, (4, 4))] == OCCUPIED
    assert labels[label_of(perception, cell, 0.0, (3, 4))] == UNSEEN       # behind it: neither free nor a block


def test_bad_camera_info_frames_and_mounts_are_one_sentence_each(view, perception):
    info = view.camera_info()
    with pytest.raises(OnboardInputError, match="no frame size") as exc:
        Intrinsics.from_camera_info(0, 0, info["camera_matrix"]["data"])
    assert exc.value.kind == "camera_info"
    with pytest.raises(OnboardInputError, match="is not a camera matrix"):
        Intrinsics.from_camera_info(640, 480, [0.0] * 9)
    with pytest.raises(OnboardInputError, match="9 finite numbers"):
        Intrinsics.from_camera_info(640, 480, [1.0, 2.0])
    with pytest.raises(OnboardInputError, match="principal point") as exc:
        k = list(info["camera_matrix"]["data"])
        k[2] = 2000.0
        Intrinsics.from_camera_info(640, 480, k)
    with pytest.raises(OnboardInputError, match="a 320x240 frame, but camera_info says 640x480") as exc:
        perception.observe(np.zeros((240, 320, 3), np.uint8))
    assert exc.value.kind == "size"
    with pytest.raises(OnboardInputError, match="sees no floor") as exc:
        OnboardPerception(intrinsics_of(info), Mount(0.12, 0.05, -40.0), Settings.from_config())
    assert exc.value.kind == "mount"


def scripted_run(view, perception, layout_seed: int, turn_error_deg: float, drive_gain: float, correct: bool):
    """Episodes along the optimal plan by turn, look, drive; the mapper gets the moves with the given
    odometry errors. Returns the pose errors (cells, degrees) after each look but the last (at the
    goal the border clamps the estimate) and the map's seen cells against the truth."""
    agents, masks = LayoutSampler(SPEC, "dynamic-dynamic", 6, episode_seed=layout_seed).sample(6)
    errors, wrong, seen, unseen_free = [], 0, 0, 0
    for ep in range(6):
        start, blocks = SPEC.cell(agents[ep]), [SPEC.cell(k) for k in np.flatnonzero(masks[ep])]
        mapper = Mapper(SPEC, MapperSettings.from_config(), perception.grid)
        x, y, heading = start[1] + 0.5, start[0] + 0.5, 0.0
        mapper.start(Pose(x, y, heading))
        mapper.look(perception.observe(view.render(x, y, heading, blocks)), correct)
        looks = []
        for action in plan(SPEC, start, blocks).actions:
            target = SPEC.heading_radians(action)
            turn = math.remainder(target - heading, 2 * math.pi)
            if abs(turn) > 1e-9:                                   # turn, look
                heading = target
                mapper.apply_move(Move(0, action, turn + math.radians(turn_error_deg), 0.0, 0.0, 0, 0, False))
                mapper.look(perception.observe(view.render(x, y, heading, blocks)), correct)
                looks.append(mapper.pose.error_to(Pose(x, y, heading)))
            dr, dc = SPEC.deltas[action]                           # drive, look
            x, y = x + dc, y + dr
            mapper.apply_move(Move(0, action, 0.0, math.hypot(dr, dc) * drive_gain, 0.0, 0, 0, False))
            mapper.look(perception.observe(view.render(x, y, heading, blocks)), correct)
            looks.append(mapper.pose.error_to(Pose(x, y, heading)))
        errors += looks[:-1]
        truth = np.zeros((SPEC.rows, SPEC.cols), bool)
        for b in blocks:
            truth[b] = True
        known = mapper.known
        seen += int(mapper.seen.sum())
        wrong += int(((known == OCCUPIED) != truth)[mapper.seen].sum())
        unseen_free += int(((known == FREE) & ~mapper.seen).sum())
    return np.array(errors), wrong, seen, unseen_free


def test_the_mapper_keeps_pose_and_map_on_a_scripted_run(view, perception):
    errors, wrong, seen, unseen_free = scripted_run(view, perception, 11, 0.0, 1.0, correct=True)
    assert len(errors) >= 15
    assert errors[:, 0].max() < 1e-6 and errors[:, 1].max() < 1e-6   # exact odometry: the correction keeps it
    assert seen > 40 and wrong <= 0.01 * seen and unseen_free == 0


def test_the_camera_corrects_odometry_that_drifts(view, perception):
    """Drives 8% long and turns 5 degrees over: the border and what was seen before pull the pose back."""
    reckoned, *_ = scripted_run(view, perception, 11, 5.0, 1.08, correct=False)
    corrected, wrong, seen, _ = scripted_run(view, perception, 11, 5.0, 1.08, correct=True)
    assert reckoned[:, 0].max() > 0.4                                # dead reckoning alone drifts
    assert corrected[:, 0].max() < 0.75 * reckoned[:, 0].max()
    assert corrected[:, 0].mean() < 0.8 * reckoned[:, 0].mean()
    assert corrected[:, 1].max() <= reckoned[:, 1].max()


def test_the_end_line_s_tape_fixes_distance_and_heading_on_a_map_that_knows_nothing(view, perception):
    """Near the goal, with nothing known yet and the border out of view, only the tape can say the
    dead-reckoned pose is off: with its samples the mapper finds the pose, without them it cannot."""
    from gridnav_perception.mapping import arena_points
    from gridnav_perception.onboard import TAPE

    fixed = []
    for x, y, theta in ((4.5, 3.3, 0.0), (2.5, 2.5, 0.2), (6.5, 2.0, -0.3)):
        labels = perception.observe(view.render(x, y, theta, []))
        tape = labels == TAPE
        assert tape.sum() >= 15                                  # the tape is in view, and only on its line
        tx, ty = arena_points(x, y, theta, perception.points[tape], 0.25)
        assert np.abs(ty - (SPEC.goal_row + 1)).max() <= 0.1 and tx.min() >= 0 and tx.max() <= SPEC.cols
        for dy, ddeg in ((0.2, 4.0), (-0.2, -4.0)):
            errors = []
            for shown in (labels, np.where(tape, FREE, labels)):        # with the tape, and painted over
                mapper = Mapper(SPEC, MapperSettings.from_config(), perception.grid)
                mapper.start(Pose(x, y + dy, theta + math.radians(ddeg)))
                mapper.look(shown)
                errors.append(mapper.pose.error_to(Pose(x, y, theta)))
            (with_cells, with_deg), (without_cells, without_deg) = errors
            assert with_cells <= 0.1 + 1e-6 and with_deg <= 2.0 + 1e-6, errors
            assert without_cells > with_cells, errors
            fixed.append(without_deg - with_deg)
    assert max(fixed) >= 2.0                                     # the heading too


def test_the_on_board_state_is_what_the_mapper_knows(perception):
    mapper = Mapper(SPEC, MapperSettings.from_config(), perception.grid)
    mapper.start(Pose(4.5, 6.5, 0.0))
    mapper.known[5, 4], mapper.seen[5, 4] = OCCUPIED, True
    mapper.known[5, 3], mapper.seen[5, 3] = FREE, True
    from gridnav_core.onboard import OnboardLayout
    agent, obstacles, seen = OnboardLayout(SPEC).decode(mapper.state())
    assert agent == (6, 4) and obstacles == ((5, 4),)
    assert {SPEC.cell(i) for i in np.flatnonzero(seen)} == {(6, 4), (5, 4), (5, 3)}
    data = mapper.occupancy()                            # frame 'arena': map row 0 is the start side
    assert data[(SPEC.rows - 1 - 5) * SPEC.cols + 4] == OCCUPIED and data[0] == -1
    # whatever a look says is there, no block stands on the goal row (the arena's shape)
    mapper.start(Pose(4.5, 2.5, 0.0))
    mapper.look(np.full(len(mapper.samples), OCCUPIED, np.int8), correct=False)
    assert mapper.known[1, 4] == OCCUPIED and not (mapper.known[0] == OCCUPIED).any()


def test_moves_are_read_from_the_bridge_s_json_or_refused_in_a_sentence():
    move = Move(3, 2, math.pi / 2, 0.0, 0.0, 10.0, 10.5, False)
    assert Move.from_json(move.to_json()) == move
    for text, message in (("{", "is not JSON"), ("[1]", "is not a JSON object"), ('{"move": 1}', "lacks action"),
                          (move.to_json().replace('"turn_rad": 1.5707963267948966', '"turn_rad": "x"'),
                           "wrong type")):
        with pytest.raises(ValueError, match=message):
            Move.from_json(text)


def test_the_bridge_turns_or_drives_never_both():
    cal = motion.Calibration(turn_time_per_45deg=0.293, drive_time_per_cell=1.248, pause_after_turn=0.2,
                             min_turn_time=0.05, time_quantum=0.01)
    turn = motion.turn_or_drive(0.0, 2, cal)             # facing north, asked east: turn only
    assert turn.distance == 0 and turn.turn == pytest.approx(math.pi / 2, abs=0.02)
    assert motion.executed(turn, 10.0) == (pytest.approx(turn.turn), 0.0)
    drive = motion.turn_or_drive(math.pi / 2, 2, cal)    # facing east: drive
    assert drive.turn == 0 and drive.distance == 1.0
    half = motion.executed(drive, drive.segments[0].duration / 2)
    assert half == (0.0, pytest.approx(0.5))
