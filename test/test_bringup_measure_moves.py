"""measure_moves: the physical model in one process (the replica), the fit of the grid world's
robot moves from its moves, and the config entry it writes."""

import math
import shutil

import pytest
import yaml

from gridnav_core import config as gconfig
from gridnav_core.gridworld import GridSpec
from gridnav_bringup import measure_moves
from gridnav_bringup.replica import PhysicalReplica
from gridnav_sim.robot_moves import MoveModel

SPEC = GridSpec.from_config()


def test_moves_are_told_apart_by_how_they_ended():
    classify = measure_moves.classify
    blocks = {(4, 5)}
    # north from (5, 4): the block at (4, 5) is beside the destination
    assert classify(SPEC, (5, 4), 0, (4, 4), False, blocks) == ("intended cell", "straight beside a block")
    assert classify(SPEC, (5, 4), 0, (4, 5), True, blocks) == ("collision", "straight beside a block")
    assert classify(SPEC, (5, 4), 0, (5, 4), False, set()) == ("short: stayed in its cell", None)
    assert classify(SPEC, (5, 4), 0, (4, 3), False, set()) == ("one cell aside", None)
    # north-east from (5, 4) passes the corner of (4, 4) and of (5, 5)
    assert classify(SPEC, (5, 4), 1, (4, 5), True, {(5, 5)}) == ("collision", "diagonal past a corner")
    assert classify(SPEC, (5, 0), 6, (5, 0), False, set()) == ("bump", None)
    assert classify(SPEC, (1, 3), 1, (0, 3), False, set()) == ("intended cell", None)   # any cell of the end line


def test_the_replica_plays_episodes_and_keeps_every_move():
    replica = PhysicalReplica("cell_centre", seed=3)
    driver = measure_moves.PlannerDriver(SPEC, 0.0, 0)
    results = [replica.play(driver.one) for _ in range(4)]
    assert {r.outcome for r in results} <= {"success", "collision", "timeout"}
    moves = replica.moves
    assert len(moves) == sum(r.moves for r in results) and moves[0].index == 0
    for m in moves:
        # what perception read is within a few hundredths of a cell and a few degrees of the truth
        assert math.hypot(m.seen[0] - m.start[0], m.seen[1] - m.start[1]) < 0.05
        assert abs(math.remainder(m.seen[2] - m.start[2], 2 * math.pi)) < math.radians(6)
        assert m.outcome in ("move", "success", "collision", "timeout")
    ended = [m for m in moves if m.outcome == "success"]
    assert ended and all(m.end[1] < 1.0 for m in ended)   # the centre crossed the end line


def test_the_fit_and_the_entry_written_into_the_config(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "config"
    shutil.copytree(gconfig.config_dir(), folder)
    monkeypatch.setenv("GRIDNAV_CONFIG_DIR", str(folder))
    saved = tmp_path / "moves.json"
    args = ["--bridge-aim", "heading", "--episodes", "12", "--moves-file", str(saved)]
    assert measure_moves.main(args + ["--write"]) == 0
    entry = yaml.safe_load((folder / "robot_moves.yaml").read_text())["bridges"]["heading"]
    model = MoveModel.from_mapping(entry["model"])   # every field there, in range
    # (12 episodes: a rough fit, near the 2000-episode one of config/robot_moves.yaml)
    assert 0.8 < model.turn_gain < 1.1 and 0.9 < model.drive_gain < 1.05
    assert model.turn_step_deg == pytest.approx(6.14, abs=0.01)   # the bridge's 10 ms at time scale 4
    assert model.footprint_radius_cells == pytest.approx(0.32)
    assert "measure_moves --bridge-aim heading" in entry["measured_by"]
    for world in ("physical", "abstraction"):
        assert 0 < entry["moves"][world]["intended cell"] <= 1 and entry["moves"][world]["moves"] > 12
    # the other bridge's entry is kept
    assert "cell_centre" in yaml.safe_load((folder / "robot_moves.yaml").read_text())["bridges"]
    # refitting from the kept moves plays nothing and fits the same model
    (folder / "robot_moves.yaml").unlink()
    capsys.readouterr()
    assert measure_moves.main(args + ["--write"]) == 0
    assert f"moves of 12 episodes from {saved}" in capsys.readouterr().out
    again = yaml.safe_load((folder / "robot_moves.yaml").read_text())["bridges"]
    assert set(again) == {"heading"} and MoveModel.from_mapping(again["heading"]["model"]) == model
