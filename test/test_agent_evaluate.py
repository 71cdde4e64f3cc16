"""Evaluation: its numbers against policies of known behaviour, and the evaluate command."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from gridnav_agent.evaluate import (TEST_SEED_OFFSET, EvalResult, by_obstacle_count, evaluate, play,
                                    summarize)
from gridnav_core.gridworld import GridSpec
from gridnav_sim.planner import cost_to_goal, plan
from gridnav_sim.robot_moves import load_moves
from gridnav_sim.world import GridWorld

SPEC = GridSpec.from_config()
NORTH, NORTH_EAST = 0, 1
BIN = Path(sys.executable).parent


def always(action):
    return lambda obs: np.full(len(obs), action)


def posed(spec, layouts):
    """(start cell indices, obstacle masks) of [(start, [obstacles])]."""
    starts = np.array([spec.index(s) for s, _ in layouts])
    masks = np.zeros((len(layouts), spec.n_cells), bool)
    for i, (_, obstacles) in enumerate(layouts):
        for o in obstacles:
            masks[i, spec.index(o)] = True
    return starts, masks


def planner_policy(spec):
    """The optimal planner's own moves: the action whose cost plus the cost-to-go is least."""
    def act(obs):
        bits = obs.reshape(len(obs), spec.n_cells, spec.bits_per_cell)
        masks = bits[:, :, spec.obstacle_bit] > 0
        agent = bits[:, :, spec.agent_bit].argmax(axis=1)
        to_go = cost_to_goal(spec, masks)
        r, c = np.divmod(agent, spec.cols)
        best = np.full((len(obs), spec.n_actions), np.inf)
        for a, (dr, dc) in enumerate(spec.deltas):
            tr, tc = r + dr, c + dc
            inside = (tr >= 0) & (tr < spec.rows) & (tc >= 0) & (tc < spec.cols)
            target = np.where(inside, tr * spec.cols + tc, agent)
            allowed = inside.copy()
            if dr and dc and spec.diagonal_past_obstacle == "collide":   # no diagonal past an obstacle's corner
                n = np.arange(len(obs))
                side_a = np.clip(tr, 0, spec.rows - 1) * spec.cols + c
                side_b = r * spec.cols + np.clip(tc, 0, spec.cols - 1)
                allowed &= ~masks[n, side_a] & ~masks[n, side_b]
            best[:, a] = np.where(allowed, spec.move_costs[a] + to_go[np.arange(len(obs)), target], np.inf)
        return best.argmin(axis=1)
    return act


# ----------------------------------------------------------------- the numbers
def test_heading_north_on_posed_layouts_gives_the_share_whose_column_is_clear():
    layouts = [((5, 3), []),                 # clear: 5 moves, optimal 5
               ((5, 3), [(2, 3)]),           # blocked 3 rows up: collision on the third move
               ((4, 0), [(3, 0)]),           # blocked at once
               ((6, 7), [(2, 8), (5, 6)])]   # obstacles beside the column only
    episodes = play(always(NORTH), SPEC, "dynamic-dynamic", "random", 0, 0, layouts=posed(SPEC, layouts))
    result = summarize(episodes)
    assert result == EvalResult(episodes=4, accuracy=0.5, collision_rate=0.5, timeout_rate=0.0, path_cost_ratio=1.0)
    assert episodes.outcomes() == ["success", "collision", "collision", "success"]
    assert list(episodes.moves) == [5, 3, 1, 6]
    assert episodes.path_cells(1) == [(5, 3), (4, 3), (3, 3), (2, 3)]   # ends on the obstacle it hit
    assert episodes.path_points(0)[0] == (3.5, 5.5) and episodes.path_points(0)[-1] == (3.5, 0.5)


def test_heading_north_east_gives_its_diagonal_cost_or_a_timeout_at_the_wall():
    # From (r, c) the NE diagonal reaches row 0 if c + r <= cols - 1; otherwise it meets the east
    # wall and bumps there until the step limit.
    layouts = [((5, 2), []), ((3, 6), []), ((2, 8), []), ((7, 7), [])]
    episodes = play(always(NORTH_EAST), SPEC, "dynamic-dynamic", "random", 0, 0, layouts=posed(SPEC, layouts))
    result = summarize(episodes)
    assert result.accuracy == 0.5 and result.timeout_rate == 0.5 and result.collision_rate == 0.0
    assert result.path_cost_ratio == pytest.approx(1.41, abs=1e-6)    # 1.41 a move against 1 straight up
    assert episodes.outcomes() == ["success", "success", "timeout", "timeout"]
    assert list(episodes.moves) == [5, 3, SPEC.max_steps, SPEC.max_steps]
    assert episodes.path_cells(2)[:3] == [(2, 8), (1, 9), (1, 9)]      # the bump repeats the cell


def test_heading_north_on_drawn_layouts_matches_the_reference_world_episode_by_episode():
    episodes = play(always(NORTH), SPEC, "dynamic-dynamic", "random", 0, 7 + TEST_SEED_OFFSET, 300)
    world = GridWorld(SPEC)
    for i in range(len(episodes)):
        start, obstacles = episodes.layout(i)
        world.reset(start, obstacles)
        cells, step = [start], None
        while not world.done:
            step = world.step(NORTH)
            cells.append(world.agent)
        assert episodes.path_cells(i) == cells
        assert episodes.outcome(i) == ("success" if step.success else "collision" if step.collision else "timeout")
        assert episodes.optimal_cost[i] == pytest.approx(plan(SPEC, start, obstacles).cost)
        clear = not any(c == start[1] and r < start[0] for r, c in obstacles)
        assert episodes.success[i] == clear
    result = summarize(episodes)
    assert result.timeout_rate == 0.0 and result.path_cost_ratio == pytest.approx(1.0)
    # Always north fails only where an obstacle stands in its column: most random layouts are clear.
    assert 0.7 < result.accuracy < 0.95


@pytest.mark.parametrize("rule", ["pass", "collide"])
def test_the_planners_own_moves_score_100_percent_at_ratio_1(rule):
    spec = GridSpec.from_config(diagonal_past_obstacle=rule)
    result = evaluate(planner_policy(spec), spec, "dynamic-dynamic", "random", 0, 3 + TEST_SEED_OFFSET, 400)
    assert result.accuracy == 1.0 and result.collision_rate == 0.0 and result.timeout_rate == 0.0
    assert result.path_cost_ratio == pytest.approx(1.0, abs=1e-6)


def test_the_breakdown_by_obstacle_count_adds_up_to_the_whole():
    episodes = play(always(NORTH), SPEC, "dynamic-dynamic", "random", 0, 11, 500)
    parts = by_obstacle_count(episodes)
    lo, hi = SPEC.random_obstacles
    assert set(parts) == set(range(lo, hi + 1))
    assert sum(p.episodes for p in parts.values()) == 500
    whole = summarize(episodes)
    assert sum(p.accuracy * p.episodes for p in parts.values()) / 500 == pytest.approx(whole.accuracy)
    # More obstacles, more columns blocked.
    assert parts[lo].accuracy > parts[hi].accuracy


def test_evaluate_is_play_then_summarize_with_the_trainers_fields():
    a = evaluate(always(NORTH), SPEC, "fixed-dynamic", 4, 5, 9, 200)
    b = summarize(play(always(NORTH), SPEC, "fixed-dynamic", 4, 5, 9, 200))
    assert a == b
    assert list(a.as_dict()) == ["episodes", "accuracy", "collision_rate", "timeout_rate", "path_cost_ratio"]


def test_no_success_gives_no_ratio():
    layouts = [((3, 3), [(2, 3)])]
    result = summarize(play(always(NORTH), SPEC, "dynamic-dynamic", "random", 0, 0, layouts=posed(SPEC, layouts)))
    assert result.accuracy == 0.0 and np.isnan(result.path_cost_ratio)


# -------------------------------------------------------------- the command line
@pytest.fixture(scope="module")
def policies(tmp_path_factory):
    """Untrained checkpoints written by the trainer: a `fast` one and a `paper` one (240 inputs)."""
    from gridnav_agent.trainer import RunSettings, Trainer

    folder = tmp_path_factory.mktemp("policies")
    out = {}
    for preset in ("fast", "paper"):
        trainer = Trainer(RunSettings(preset=preset, episodes=1, eval_every=0, test_episodes=10, tensorboard=False))
        out[preset] = trainer.save(folder / f"{preset}.pt")
        del trainer
    # A network whose weights serve any arena (only its agent-centred window is built per arena).
    from gridnav_agent.checkpoint import save
    from gridnav_agent.networks import build_network
    from gridnav_agent.presets import NetworkSpec
    window = NetworkSpec.from_mapping({"type": "ego_window", "window": [9, 9], "hidden": [16]})
    out["window"] = save(folder / "window.pt", build_network(window, SPEC).state_dict(),
                         {"network": window.to_dict(), "preset": "test",
                          "grid": {"rows": 8, "cols": 10, "n_features": 240, "n_actions": 8}})
    return out


def evaluate_command(*args, timeout=180):
    return subprocess.run([str(BIN / "evaluate"), *map(str, args)], capture_output=True, text=True, timeout=timeout)


def one_error_line(out, *words):
    assert out.returncode == 2, out.stdout + out.stderr
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("evaluate: error: "), out.stderr
    for word in words:
        assert word in lines[0], lines[0]


@pytest.mark.slow
def test_the_command_prints_the_numbers_and_json_repeats_them_in_process(policies):
    out = evaluate_command("--policy", policies["fast"], "--episodes", 200)
    assert out.returncode == 0, out.stderr
    for words in ("accuracy", "collision rate", "timeout rate", "path-cost ratio", "by obstacle count",
                  f"episode seed {TEST_SEED_OFFSET} = 0 + {TEST_SEED_OFFSET}"):
        assert words in out.stdout, out.stdout
    out = evaluate_command("--policy", policies["fast"], "--episodes", 200, "--obstacles", 3, "--seed", 5, "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert (report["episodes"], report["obstacles"], report["episode_seed"]) == (200, 3, 5 + TEST_SEED_OFFSET)
    assert report["by_obstacles"] is None   # only the random column is broken down

    from gridnav_agent.policy import load_policy
    policy = load_policy(policies["fast"])
    torch.set_num_threads(1)
    own = GridSpec.from_config(diagonal_past_obstacle=report["diagonal_past_obstacle"])   # the policy's rule
    expected = evaluate(policy.act, own, "dynamic-dynamic", 3, 0, 5 + TEST_SEED_OFFSET, 200)
    for key, value in expected.as_dict().items():
        assert report[key] == (None if value != value else pytest.approx(value)), key
    # The paper's grid world, and moves as the robot makes them with a bridge, on request.
    out = evaluate_command("--policy", policies["fast"], "--episodes", 200, "--obstacles", 3, "--seed", 5, "--json",
                           "--rule", "pass", "--robot-moves", "heading")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert (report["diagonal_past_obstacle"], report["robot_moves"]) == ("pass", "heading")
    expected = evaluate(policy.act, GridSpec.from_config(diagonal_past_obstacle="pass"), "dynamic-dynamic", 3, 0,
                        5 + TEST_SEED_OFFSET, 200, robot_moves=load_moves("heading"))
    assert report["accuracy"] == pytest.approx(expected.accuracy)


@pytest.mark.slow
def test_a_missing_or_foreign_policy_file_is_one_line_and_exit_2(policies, tmp_path):
    one_error_line(evaluate_command("--policy", tmp_path / "nope.pt"), "no checkpoint at", "nope.pt")
    (tmp_path / "notes.pt").write_text("not a checkpoint\n")
    one_error_line(evaluate_command("--policy", tmp_path / "notes.pt"), "notes.pt", "not a readable checkpoint")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    one_error_line(evaluate_command("--policy", tmp_path / "other.pt"), "other.pt", "not a gridnav checkpoint")


@pytest.mark.slow
def test_an_arena_the_network_cannot_take_is_one_line_and_exit_2(policies):
    # The paper's MLP takes exactly the 240 inputs of 8x10; 10x8 has 240 too, and is refused all the same.
    for rows, cols in ((6, 6), (10, 8)):
        one_error_line(evaluate_command("--policy", policies["paper"], "--rows", rows, "--cols", cols, "--episodes", 20),
                       "paper.pt", "8x10", f"{rows}x{cols}")


@pytest.mark.slow
def test_a_network_that_serves_any_arena_is_tested_on_the_one_asked_for(policies, tmp_path):
    out = evaluate_command("--policy", policies["window"], "--rows", 6, "--cols", 8, "--episodes", 50, "--json",
                           "--trajectories", tmp_path, "--pictures", 2)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    small = SPEC.resized(6, 8)
    assert (report["rows"], report["cols"], report["episodes"]) == (6, 8, 50)
    assert (report["max_steps"], report["random_obstacles"]) == (small.max_steps, list(small.random_obstacles))
    assert set(map(int, report["by_obstacles"])) <= set(range(small.random_obstacles[0], small.random_obstacles[1] + 1))
    assert len(report["trajectories"]["pictures"]) == 2


@pytest.mark.parametrize("args, words", [
    (["--episodes", "0"], "--episodes must be at least 1"),
    (["--rows", "6"], "--rows and --cols go together"),
    (["--pictures", "3"], "--pictures needs --trajectories"),
    (["--scenario", "sideways"], "invalid choice"),
    (["--device", "gpu"], "--device must be cpu"),
])
def test_a_bad_option_is_refused_by_argparse_with_exit_2(args, words, capsys):
    from gridnav_agent import evaluate_cli

    with pytest.raises(SystemExit) as stop:
        evaluate_cli.parse_args(["--policy", "p.pt", *args])
    assert stop.value.code == 2
    assert words in capsys.readouterr().err.strip().splitlines()[-1]


@pytest.mark.slow
def test_bad_values_found_after_loading_are_one_line_and_exit_2(policies):
    one_error_line(evaluate_command("--policy", policies["fast"], "--obstacles", 99), "obstacles 99", "out of range")
    one_error_line(evaluate_command("--policy", policies["fast"], "--obstacles", "many"), "obstacles many",
                   "an integer or 'random'")
    one_error_line(evaluate_command("--policy", policies["fast"], "--rows", 1, "--cols", 5), "1x5")
    one_error_line(evaluate_command("--policy", policies["fast"], "--robot-moves", "sideways"),
                   "no moves of bridge 'sideways'")


@pytest.mark.slow
def test_trajectories_are_written_with_a_contact_sheet(policies, tmp_path):
    from matplotlib.image import imread

    folder = tmp_path / "pictures"
    out = evaluate_command("--policy", policies["fast"], "--episodes", 50, "--trajectories", folder, "--pictures", 5,
                           "--json")
    assert out.returncode == 0, out.stderr
    written = json.loads(out.stdout)["trajectories"]
    assert len(written["pictures"]) == len(written["episodes"]) == 5
    names = sorted(p.name for p in folder.glob("episode_*.png"))
    assert names == sorted(Path(p).name for p in written["pictures"])
    assert all(n.endswith(("_success.png", "_collision.png", "_timeout.png")) for n in names)
    one = imread(folder / names[0])
    sheet = imread(folder / "contact_sheet.png")
    assert one.shape[2] in (3, 4) and sheet.shape[1] > 4 * 400 and sheet.shape[0] > 400   # 4 across, 2 rows
    (tmp_path / "file").write_text("")
    one_error_line(evaluate_command("--policy", policies["fast"], "--episodes", 10, "--trajectories",
                                    tmp_path / "file" / "sub"), "cannot write trajectory pictures")


@pytest.mark.slow
def test_ros2_run_finds_the_command(policies):
    env = {"ROS2_LITE_NO_DEFER": "1", "PATH": str(BIN)}
    out = subprocess.run([str(BIN / "ros2"), "run", "gridnav_agent", "evaluate", "--policy", str(policies["fast"]),
                          "--episodes", "20", "--json"], capture_output=True, text=True, timeout=180, env=env)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["episodes"] == 20
