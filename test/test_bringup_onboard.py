"""`bringup --onboard` end to end: the robot's own camera, no overhead view, a few grid-world episodes.

Every hop is the real one: the sim renders the forward camera (onboard/image_raw), the on-board
perception reads the floor through camera_info's homography, the mapper dead-reckons from the
bridge's executed moves (firebird/move) and fuses the looks into map and onboard/grid_state,
the agent (infer mode, an onboard policy trained here for a few seconds) chooses headings, the
bridge turns or drives (turn, look, drive) on the sim's serial line. The policy is small and
barely trained: what is checked is the graph, not how well it drives.
"""

import dataclasses
import json
import re

import pytest
import torch
import yaml

from gridnav_agent.presets import load_preset
from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_bringup.bringup import parse_args
from gridnav_core import interfaces as ifc
from launch_harness import NodeProcess

pytestmark = [pytest.mark.ros, pytest.mark.slow]
# Real time, and the camera at 5 Hz: the sim reads the bridge's bytes on a timer, and the
# grid world snaps each stop to a cell centre and a 45-degree heading, so a read held up by
# half a cell's drive or half a turn (at time scale 4 and 15 Hz of rendering on a loaded
# machine, 35 ms is enough for a turn) puts the emulated robot a cell or 45 degrees from where
# the bridge drove it: 2 of 7 runs under load. At time scale 1 it takes 140 ms.
TIME_SCALE = 1.0
EPISODES = 3


@pytest.fixture(scope="module")
def onboard_policy(tmp_path_factory):
    """The onboard preset for 100 episodes on 2 obstacles, exploring for the first 30 only."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("onboard_run")
    preset = load_preset("onboard")
    preset = preset.replace(epsilon=dataclasses.replace(preset.epsilon, start=0.5, decay_episodes=30),
                            learning_starts=64)
    t = Trainer(RunSettings(scenario="dynamic-dynamic", obstacles=2, episodes=100, preset="onboard", eval_every=0,
                            test_episodes=10, run_dir=str(run), tensorboard=False), preset=preset)
    while not t.done:
        t.train_for(5)
    return t.finish()


def test_onboard_graph_runs_episodes_with_the_pose_kept_without_an_overhead_view(onboard_policy, tmp_path,
                                                                                  domain_id, probe):
    config = yaml.safe_load(open("config/bringup.yaml"))
    for entry in config["nodes"]:
        if entry["name"] == "sim":
            # seed 3: the first layout puts a block in the start's column, so the robot must turn
            entry["parameters"].update(obstacles=3, seed=3, camera_rate=5.0)
        if entry["name"] == "firebird_bridge":
            # A 45-degree turn of 0.28 s, a whole number of the bridge's 10 ms: the turn it reports
            # is then the 45 degrees the grid world turns. (With firebird.yaml's 0.293 s at time
            # scale 4 it plays 0.07 s of a 0.07325 s turn and reports 43 degrees: docs/bringup.md.)
            entry["parameters"]["turn_time_per_45deg"] = 0.28
    path = tmp_path / "bringup.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    for topic in (ifc.SIM_EPISODE, ifc.AGENT_EPISODE, ifc.MAP, ifc.FIREBIRD_MOVE):
        probe.subscribe(topic)
    bringup = NodeProcess("bringup", "--config", str(path), "--onboard", "--policy", str(onboard_policy),
                          "--episodes", str(EPISODES), "--time-scale", str(TIME_SCALE), "--domain-id", str(domain_id),
                          domain_id=domain_id, cwd=tmp_path)
    try:
        assert bringup.proc.wait(90) == 0, bringup.output()[-4000:]
    finally:
        bringup.kill()
    text = bringup.output()
    assert "started perception" not in text and "camera/image_raw" not in text   # no overhead view at all
    outcomes = re.findall(rf"\[bringup\] episode (\d)/{EPISODES}: (\w+) after (\d+) moves.*pose error ([\d.]+) cells",
                          text)
    assert len(outcomes) == EPISODES and all(o in ("success", "collision", "timeout") for _, o, _, _ in outcomes), \
        text[-3000:]
    assert re.search(r"\[bringup\] final pose error [\d.]+ cells", text)
    episodes = [json.loads(m.data) for m in probe.wait_for_count("/sim/episode", EPISODES, timeout=10)][:EPISODES]
    # The grid world moves exactly as planned: dead reckoning from firebird/move, with the camera's
    # corrections, keeps the estimate on the truth.
    errors = [(e["pose_error_max_cells"], e["heading_error_max_deg"]) for e in episodes]
    assert all(cells is not None and cells < 0.1 and degrees < 5 for cells, degrees in errors), errors
    # Turn, look, drive: each executed move is a turn or a drive, never both, and the robot turned.
    moves = [json.loads(m.data) for m in probe.messages("/firebird/move")]
    assert moves and all(m["drive_cells"] == 0 or abs(m["turn_rad"]) < 0.4 for m in moves)
    assert any(m["drive_cells"] == 0 and abs(m["turn_rad"]) > 0.7 for m in moves), moves
    # The agent counted turns and drives as the sim did (its view of the episodes agrees).
    agent = [json.loads(m.data) for m in probe.wait_for_count("/agent/episode", EPISODES - 1, timeout=10)]
    assert [a["steps"] for a in agent[:EPISODES - 1]] == [e["moves"] for e in episodes[:EPISODES - 1]]
    assert [a["outcome"] for a in agent[:EPISODES - 1]] == [e["outcome"] for e in episodes[:EPISODES - 1]]
    # What the robot knows so far, latched on /map: some free, some unknown.
    grid = probe.messages("/map")[-1]
    assert grid.header.frame_id == "arena" and (grid.info.width, grid.info.height) == (10, 8)
    assert 0 in grid.data and -1 in grid.data
    assert "exit statuses: sim 0, onboard_perception 0, mapper 0, agent 0, firebird_bridge 0" in text


def test_onboard_refuses_what_it_cannot_go_with_in_one_line(capsys):
    for option, words in ((["--compose"], "--compose composes the overhead graph"),
                          (["--camera", "0", "--port", "/dev/null"], "--camera is the overhead camera"),
                          (["--mode", "direct"], "--mode is the sim's; --onboard runs in serial mode")):
        with pytest.raises(SystemExit) as exc:
            parse_args(["--onboard", *option])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert words in err[-1], err


def test_onboard_plans_its_graph_and_says_how_to_train_its_policy(tmp_path):
    from gridnav_bringup.bringup import BringupError, load_file, plan_graph

    (tmp_path / "p.pt").write_bytes(b"")
    args = parse_args(["--onboard", "--policy", str(tmp_path / "p.pt")])
    nodes, settings = plan_graph(args, load_file(args)[1], load_file(args)[0], tmp_path)
    by_name = {n["name"]: n for n in nodes}
    assert list(by_name) == ["sim", "onboard_perception", "mapper", "agent", "firebird_bridge"]
    assert by_name["sim"]["parameters"]["camera"] == "onboard" and settings["mode"] == "serial"
    assert by_name["firebird_bridge"]["parameters"]["turn_look_drive"] is True
    assert by_name["agent"]["parameters"]["state"] == "onboard"
    assert by_name["agent"]["record_first"] == ["action", "move_done", "onboard/grid_state", "onboard/image_raw"]
    # With --foxglove (and --record, --namespace, as the overhead graph has them) the live view shows
    # the on-board graph.
    args = parse_args(["--onboard", "--policy", str(tmp_path / "p.pt"), "--foxglove", "--record",
                       str(tmp_path / "rec"), "--namespace", "r1"])
    nodes, _ = plan_graph(args, load_file(args)[1], load_file(args)[0], tmp_path)
    by_name = {n["name"]: n for n in nodes}
    assert list(by_name) == ["recorder", "sim", "onboard_perception", "mapper", "agent", "firebird_bridge", "viz"]
    assert by_name["viz"]["parameters"]["onboard"] is True
    args = parse_args(["--onboard"])
    with pytest.raises(BringupError, match=r"(?s)no trained policy.*train an onboard policy first.*preset:=onboard"):
        plan_graph(args, load_file(args)[1], load_file(args)[0], tmp_path)
