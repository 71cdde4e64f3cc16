"""The `onboard` preset: it loads, its window reads the on-board state, it trains a little in the
on-board world, load_policy serves it on any arena, and evaluate plays it (and the overhead
reference) under turn, look, drive."""

import json
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from gridnav_agent.evaluate import evaluate_onboard, play_onboard, summarize
from gridnav_agent.networks import AgentWindow, NumpyForward, build_featurizer, build_network
from gridnav_agent.policy import load_policy
from gridnav_agent.presets import load_preset
from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core.gridworld import GridSpec
from gridnav_core.onboard import OnboardLayout

SPEC = GridSpec.from_config()
LAYOUT = OnboardLayout(SPEC)


def test_the_preset_loads_beside_fast_and_reads_the_on_board_state():
    onboard, fast = load_preset("onboard"), load_preset("fast")
    assert onboard.network.type == "onboard_window" and onboard.network.any_arena
    assert onboard.network.state == "onboard" and fast.network.state == "overhead"
    assert fast.network.type == "ego_window" and "unseen" not in json.dumps(fast.network.to_dict())
    assert onboard.network.window == fast.network.window
    net = build_network(onboard.network, SPEC)
    assert net.trunk[0].in_features == 4 * 19 * 11


def test_the_window_s_fourth_plane_is_unseen_inside_the_arena_and_wall_outside():
    window = AgentWindow(SPEC, 19, 11, rows_behind=3, unseen=True)
    state = LAYOUT.encode((5, 2), [(4, 2)], [(4, 2), (3, 2)])
    x = window(torch.from_numpy(state[None])).view(4, 19, 11)
    row, col = 15, 5                           # the window cell of the agent: 15 rows ahead, 5 columns each side
    assert x[3, row, col] == 0 and x[3, row - 1, col] == 0 and x[3, row - 2, col] == 0   # own cell, seen cells
    assert x[3, row - 1, col + 1] == 1 and x[2, row - 1, col + 1] == 1                   # unseen, inside
    assert x[3, row, col - 3] == 0 and x[2, row, col - 3] == 0                           # column -1: the wall
    assert x[0, row - 1, col] == 1 and x[0].sum() == 1                                   # the one obstacle seen
    assert x[1, row - 5].sum() == 8 and x[3, row - 5].sum() == 8    # the end line (columns 0..7 in the window), unseen
    assert np.allclose(window.numpy(state[None]), x.reshape(1, -1).numpy())


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A few dozen episodes of the onboard preset in the on-board world, as the trainer node runs it
    (with a tenth of its updates, to keep the test short: what is checked is the plumbing)."""
    folder = tmp_path_factory.mktemp("onboard")
    run = RunSettings(preset="onboard", episodes=40, eval_every=0, test_episodes=40, max_obstacles=24,
                      run_dir=str(folder), tensorboard=False)
    trainer = Trainer(run, preset=load_preset("onboard").replace(updates_per_step=0.05))
    while not trainer.done:
        trainer.train_for(1.0)
    path = trainer.finish()
    fast = Trainer(RunSettings(preset="fast", episodes=1, eval_every=0, test_episodes=10, tensorboard=False))
    return trainer, path, fast.save(folder / "fast.pt")


def test_it_trains_in_the_on_board_world_and_records_what_it_reads(trained):
    trainer, path, _ = trained
    assert trainer.episodes >= 40 and trainer.learner.updates > 0 and len(trainer.buffer) > 0
    assert trainer.buffer.obs.shape[1] == 4 * 19 * 11
    last = trainer.history[-1]
    assert last["episodes"] >= 40 and 0 <= last["accuracy"] <= 1
    meta = torch.load(path, weights_only=True)["metadata"]
    assert meta["state"] == "onboard" and meta["random_obstacles"] == [1, 24]
    assert meta["onboard_camera"]["tilt_deg"] == 20.0 and meta["onboard_camera"]["cell_size_m"] == 0.25


def test_load_policy_serves_it_on_any_arena(trained):
    _, path, _ = trained
    policy = load_policy(path)
    assert policy.state == "onboard" and policy.n_features == 320
    states = np.stack([LAYOUT.encode((7, c), [], [(7, c)]) for c in range(10)])
    actions = policy.act(states)
    assert actions.shape == (10,) and ((0 <= actions) & (actions < 8)).all()
    assert NumpyForward.of(policy.net, policy.featurize) is not None       # a robot's decision takes NumPy's pass
    assert np.allclose(policy.q_values(states[:2]), policy.net(policy.featurize(torch.from_numpy(states[:2]))).detach())
    with pytest.raises(ValueError, match=r"\(N, 320\).*onboard state"):
        policy.act(np.zeros((1, 240), np.float32))
    big = load_policy(path, rows=12, cols=15)
    big_layout = OnboardLayout(big.spec)
    assert big.act(big_layout.encode((11, 7), [], [(11, 7)])[None]).shape == (1,)


def test_evaluation_plays_turn_look_drive_for_the_policy_and_the_overhead_reference(trained):
    trainer, path, fast_path = trained
    policy, fast = load_policy(path), load_policy(fast_path)
    episodes = play_onboard(policy.act, SPEC, "dynamic-dynamic", "random", 0, 77, 60)
    result = summarize(episodes)
    assert result.episodes == 60 and result.accuracy + result.collision_rate + result.timeout_rate == pytest.approx(1)
    assert evaluate_onboard(policy.act, SPEC, "dynamic-dynamic", "random", 0, 77, 60) == result
    # the overhead policy gets the 3-bit state of a robot that knows every cell
    seen = []
    play_onboard(lambda s: seen.append(s.shape) or fast.act(s), SPEC, "dynamic-dynamic", "random", 0, 77, 20,
                 state="overhead")
    assert seen and all(shape == (20, 240) for shape in seen)


def run_cli(capsys, *args):
    """The evaluate command in this process (`ros2 run` finding it is test_agent_evaluate's)."""
    from gridnav_agent import evaluate_cli

    try:
        status = evaluate_cli.main(list(args))
    except SystemExit as exc:   # argparse's refusals
        status = exc.code
    out = capsys.readouterr()
    return status, out.out, out.err


def test_the_evaluate_command_plays_it_on_board_and_the_reference_with_every_cell_known(trained, capsys, tmp_path):
    _, path, fast_path = trained
    status, out, err = run_cli(capsys, "--policy", str(path), "--episodes", "50", "--json",
                               "--trajectories", str(tmp_path / "pictures"), "--pictures", "2")
    assert status == 0, err
    report = json.loads(out)
    assert report["state"] == "onboard" and report["onboard"] and report["random_obstacles"] == [1, 24]
    assert report["episodes"] == 50 and report["turns_per_episode"] >= 0
    assert len(report["trajectories"]["pictures"]) == 2 and Path(report["trajectories"]["contact_sheet"]).is_file()
    status, out, err = run_cli(capsys, "--policy", str(fast_path), "--episodes", "30", "--onboard",
                               "--max-obstacles", "24")
    assert status == 0, err
    assert "turn-look-drive (every cell known)" in out and "1..24" in out
    status, out, err = run_cli(capsys, "--policy", str(fast_path), "--episodes", "30", "--max-obstacles", "0")
    assert status == 2 and "--max-obstacles must be at least 1" in err


def test_a_bad_obstacle_range_is_refused_by_name():
    with pytest.raises(ValueError, match="max_obstacles"):
        Trainer(RunSettings(preset="onboard", episodes=1, max_obstacles=500, tensorboard=False))
    with pytest.raises(ValueError, match="max_obstacles must be 0"):
        RunSettings(preset="onboard", episodes=1, max_obstacles=-1).check()


@pytest.mark.slow
def test_what_acts_on_the_overhead_state_refuses_an_on_board_policy(trained, domain_id, tmp_path):
    from gridnav_agent.checkpoint import CheckpointError
    from gridnav_agent.policy import check_serves
    from launch_harness import executable, ros_env

    _, path, fast_path = trained
    meta = load_policy(path).metadata
    with pytest.raises(CheckpointError, match="reads the onboard state .* this takes the overhead one"):
        check_serves(meta, SPEC, path)
    check_serves(meta, SPEC, path, state="onboard")
    check_serves(load_policy(fast_path).metadata, SPEC, fast_path)
    # The agent node serves it on onboard/grid_state (the policy's metadata says so) unless the graph
    # says it gives the overhead state; a learner of one layout is not set to learn on the other.
    for args in (["-p", f"policy:={path}", "-p", "state:=overhead"],
                 ["-p", "mode:=train", "-p", f"policy:={path}", "-p", "state:=overhead"],
                 ["-p", "mode:=train", "-p", "preset:=onboard", "-p", "state:=overhead"],
                 ["-p", "mode:=train", "-p", f"policy:={fast_path}", "-p", "state:=onboard"]):
        res = subprocess.run([executable("agent"), "--ros-args", *args], env=ros_env(domain_id),
                             capture_output=True, text=True, timeout=60, cwd=tmp_path)
        assert res.returncode == 2 and re.search("reads the (on-?board|overhead) state", res.stderr), (args, res.stderr)
        assert "Traceback" not in res.stderr, res.stderr
    res = subprocess.run([executable("agent"), "--ros-args", "-p", f"policy:={path}", "-p", "mode:=follow",
                          "-p", "state:=onboard"], env=ros_env(domain_id), capture_output=True, text=True, timeout=60,
                         cwd=tmp_path)
    assert res.returncode == 2 and "mode follow on the on-board state is not built" in res.stderr, res.stderr
    from launch_harness import NodeProcess
    with NodeProcess("agent", domain_id=domain_id, params={"policy": str(path)}, cwd=tmp_path) as node:
        node.wait_for_output(r"infer mode with onboard_window .* waiting for /onboard/grid_state")


def onboard_msg(state):
    from std_msgs.msg import MultiArrayDimension, UInt8MultiArray
    msg = UInt8MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="rows", size=SPEC.rows, stride=SPEC.n_cells * 4),
                      MultiArrayDimension(label="cols", size=SPEC.cols, stride=SPEC.cols * 4),
                      MultiArrayDimension(label="bits", size=4, stride=4)]
    msg.data = np.asarray(state, dtype=np.uint8).tobytes()
    return msg


@pytest.mark.slow
def test_train_mode_learns_on_the_on_board_state_from_its_drives(trained, domain_id, probe, tmp_path):
    """The agent learns online from onboard/grid_state: a turn is no transition, a drive one or two
    (each state that chose its heading), recorded with 4 bits a cell; its checkpoint reads the
    on-board state still."""
    from std_msgs.msg import UInt32

    from gridnav_core import interfaces as ifc, transitions
    from launch_harness import NodeProcess

    _, path, _ = trained
    run_dir = tmp_path / "real"
    states, done = probe.publisher(ifc.ONBOARD_GRID_STATE), probe.publisher(ifc.MOVE_DONE)
    for topic in (ifc.ACTION, ifc.TRANSITION):
        probe.subscribe(topic)
    node = NodeProcess("agent", domain_id=domain_id, cwd=tmp_path, params={
        "mode": "train", "policy": str(path), "run_dir": str(run_dir), "learning_starts": 1000,
        "epsilon_start": 0.0, "epsilon_end": 0.0})   # transitions stored, no update yet: the choices stay greedy

    def answer(state, count):
        """Show ``state`` (as the mapper republishes it) until the agent answers with a heading."""
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            states.publish(onboard_msg(state))
            if len(probe.messages("/action")) >= count:
                return probe.messages("/action")[count - 1].data
            time.sleep(0.05)
        raise TimeoutError(f"no action {count} on the on-board state within 30 s: {node.output()[-2000:]}")

    try:
        probe.wait_for_subscriber(states, timeout=60)
        done.publish(UInt32(data=0))
        # The scripted robot plays turn, look, drive: a heading it does not face (north at the
        # start) turns it, and the look after a turn shows nothing new, so the greedy agent (its
        # weights unchanged) chooses the same heading again and drives; a drive shows the cell
        # it reached.
        here, seen, heading, drives = (5, 4), [(5, 4)], 0, 0
        for count in range(1, 9):
            action = answer(LAYOUT.encode(here, (), seen), count)
            if action == heading:
                dr, dc = (int(v) for v in SPEC.deltas[action])
                here = (min(max(here[0] + dr, 1), SPEC.rows - 1), min(max(here[1] + dc, 0), SPEC.cols - 1))
                seen.append(here)
                drives += 1
            heading = action
            done.publish(UInt32(data=count))
        answer(LAYOUT.encode(here, (), seen), 9)   # the last move's look taken, and acted on
        assert drives >= 4, f"{drives} drives in 8 actions"   # every turn is followed by its drive
        records = [transitions.decode(bytes(m.data)) for m in probe.messages("/agent/transition")]
        assert drives <= len(records) <= 2 * drives, (drives, len(records))
        assert all(r.bits == 4 and (r.rows, r.cols) == (SPEC.rows, SPEC.cols) for r in records)
        assert all(r.outcome in ("move", "bump") and not r.terminal for r in records)
    finally:
        node.stop()
    meta = load_policy(run_dir / "policy.pt").metadata           # saved as the node closed
    assert meta["state"] == "onboard" and meta["online"]["transitions"] == len(records)
    assert "Traceback" not in node.output()
