"""Evaluate a saved policy on held-out layouts, and draw its trajectories (the paper's Fig. 3).

    ros2 run gridnav_agent evaluate --policy runs/fast/policy.pt
        [--scenario dynamic-dynamic] [--obstacles random|N] [--episodes 1000] [--seed S]
        [--layout-seed L] [--rows R --cols C] [--rule pass|collide] [--robot-moves BRIDGE]
        [--device cpu] [--json] [--trajectories DIR [--pictures K]] [--onboard] [--max-obstacles M]

Prints the accuracy, collision and timeout rates and the path-cost ratio, and for the random
obstacle count the same per obstacle count. Scenario, obstacles and seeds default to what the
policy was trained on (its metadata). Test layouts come from episode seed
``seed + TEST_SEED_OFFSET`` (1 000 003), a stream training never draws from; with the default
``--seed`` (the policy's training seed) the first of them are the very test episodes the
trainer scored its evaluations on. ``--rule`` tests in the grid world with that diagonal rule
(default: the policy's); ``--robot-moves BRIDGE`` with moves that end as the physical robot's do
with that bridge (config/robot_moves.yaml, gridnav_sim.robot_moves), the path-cost ratio then
against the grid world's optimum. ``--trajectories DIR`` writes pictures of K episodes (the first failures,
up to half, and the first successes) and a contact sheet of them. A policy that reads the on-board state
(the ``onboard`` preset's) plays the on-board camera's turn, look, drive; ``--onboard`` plays an overhead
policy through the same sequence with every cell known (the full-knowledge reference). ``--max-obstacles M``
draws the random column's counts from 1..M (24: three times the paper's density; default: what the policy
was trained on). Exit status: 0, or 2 with
one line for a bad option, a missing or unreadable policy, or an arena the policy cannot serve.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import sys
from pathlib import Path

from gridnav_core import config as gconfig
from gridnav_core.gridworld import DIAGONAL_RULES, SCENARIOS, GridSpec

from .checkpoint import CheckpointError
from .evaluate import TEST_SEED_OFFSET, Episodes, by_obstacle_count, play, play_onboard, summarize

DEFAULT_PICTURES = 16
SHEET_COLUMNS = 4


class EvaluateError(Exception):
    """Something the user asked for that cannot be done: one line, exit status 2."""


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="evaluate", description="Test a saved policy on layouts never used in "
                                 "training; optionally draw its trajectories.")
    ap.add_argument("--policy", required=True, help="the checkpoint (a run directory's policy.pt)")
    ap.add_argument("--scenario", choices=SCENARIOS, help="default: the one the policy was trained on")
    ap.add_argument("--obstacles", help="an obstacle count or 'random' (default: the policy's training column)")
    ap.add_argument("--episodes", type=int, default=1000, help="test episodes (default 1000)")
    ap.add_argument("--seed", type=int, help="test layouts come from episode seed SEED + %d "
                    "(default: the policy's training seed)" % TEST_SEED_OFFSET)
    ap.add_argument("--layout-seed", type=int, dest="layout_seed",
                    help="what the fixed-* scenarios keep fixed (default: the policy's)")
    ap.add_argument("--rows", type=int, help="another arena: rows (with --cols), at the paper's obstacle density")
    ap.add_argument("--cols", type=int, help="another arena: columns (with --rows)")
    ap.add_argument("--rule", choices=DIAGONAL_RULES, help="the grid world's rule for a diagonal beside an "
                    "obstacle (default: the policy's)")
    ap.add_argument("--robot-moves", dest="robot_moves", metavar="BRIDGE",
                    help="moves end as the physical robot's do with this bridge (heading, cell_centre)")
    ap.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default cpu)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    ap.add_argument("--onboard", action="store_true", help="play turn, look, drive (an on-board policy always "
                    "does; an overhead one then plays it knowing every cell)")
    ap.add_argument("--max-obstacles", type=int, dest="max_obstacles", metavar="M",
                    help="the random column draws 1..M obstacles (default: the policy's training range)")
    ap.add_argument("--trajectories", metavar="DIR", help="write trajectory pictures and a contact sheet here")
    ap.add_argument("--pictures", type=int, metavar="K", help=f"episodes to draw (default {DEFAULT_PICTURES})")
    # ros2 run may hand over --ros-args; this command takes no ROS arguments.
    args = ap.parse_args([a for a in (sys.argv[1:] if argv is None else argv) if a != "--ros-args"])
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")
    if (args.rows is None) != (args.cols is None):
        ap.error("--rows and --cols go together")
    if args.pictures is not None and not args.trajectories:
        ap.error("--pictures needs --trajectories DIR")
    if args.pictures is not None and args.pictures < 1:
        ap.error("--pictures must be at least 1")
    if args.max_obstacles is not None and args.max_obstacles < 1:
        ap.error("--max-obstacles must be at least 1")
    if not (args.device == "cpu" or re.fullmatch(r"cuda(:\d+)?", args.device)):
        ap.error(f"--device must be cpu, cuda or cuda:N, got {args.device!r}")
    return args


def arena_for(args, metadata: dict) -> GridSpec:
    """The arena to test on: the policy's own (its size and diagonal rule), or --rows x --cols of it."""
    grid = metadata.get("grid") or {}
    rule = getattr(args, "rule", None) or grid.get("diagonal_past_obstacle")
    try:
        spec = GridSpec.from_config(**({"diagonal_past_obstacle": rule} if rule else {}))
        rows = args.rows if args.rows is not None else int(grid.get("rows", spec.rows))
        cols = args.cols if args.cols is not None else int(grid.get("cols", spec.cols))
        if (rows, cols) != (spec.rows, spec.cols):
            spec = spec.resized(rows, cols)   # at the configured arena's obstacle density and step share
            spec.validate()
    except gconfig.ConfigError as exc:
        raise EvaluateError(f"cannot test on a {args.rows}x{args.cols} arena: {exc}") from None
    top = args.max_obstacles
    trained = metadata.get("random_obstacles")
    if top is None and isinstance(trained, list) and len(trained) == 2 and (rows, cols) == (
            int(grid.get("rows", 0)), int(grid.get("cols", 0))):
        top = int(trained[1])
    if top is not None and top != spec.random_obstacles[1]:
        spec = dataclasses.replace(spec, random_obstacles=(spec.random_obstacles[0], top))
        try:
            spec.validate()
        except gconfig.ConfigError as exc:
            raise EvaluateError(f"--max-obstacles {top}: {exc}") from None
    return spec


def for_arena(policy, path: str, device: str, spec: GridSpec):
    """The policy, made to act on ``spec``'s arena; a CheckpointError (one line) if its network cannot."""
    from .policy import grid_of, load_policy

    grid = grid_of(policy.metadata)
    if (grid.rows, grid.cols) == (spec.rows, spec.cols):
        return policy
    return load_policy(path, device, rows=spec.rows, cols=spec.cols)


def metadata_int(meta: dict, key: str, default: int, option: str) -> int:
    try:
        return int(meta.get(key, default))
    except (TypeError, ValueError):
        raise EvaluateError(f"the policy's metadata has no usable {key} ({meta.get(key)!r}); pass {option}") from None


def run(args) -> dict:
    import torch

    from .policy import load_policy

    from .devices import device_problem

    problem = device_problem(args.device)
    if problem:
        raise EvaluateError(f"--{problem}")
    torch.set_num_threads(1)   # as the trainer: batches of 1000 states need no more, and the cores are shared
    policy = load_policy(args.policy, args.device)
    meta = policy.metadata
    spec = arena_for(args, meta)
    policy = for_arena(policy, args.policy, args.device, spec)
    scenario = args.scenario or meta.get("scenario") or "dynamic-dynamic"
    column = args.obstacles if args.obstacles is not None else meta.get("obstacles", "random")
    try:
        obstacles = spec.check_scenario(scenario, column)
    except ValueError as exc:
        raise EvaluateError(f"scenario {scenario}, obstacles {column}: {exc}") from None
    seed = args.seed if args.seed is not None else metadata_int(meta, "seed", 0, "--seed")
    layout_seed = (args.layout_seed if args.layout_seed is not None
                   else metadata_int(meta, "layout_seed", seed, "--layout-seed"))
    trained = meta.get("grid") or {}

    def act(obs):
        try:
            return policy.act(obs)
        except (ValueError, RuntimeError) as exc:   # a network that cannot take this arena's states after all
            raise EvaluateError(f"{args.policy} (trained on a {trained.get('rows')}x{trained.get('cols')} arena) "
                                f"cannot act on this {spec.rows}x{spec.cols} one: {str(exc).splitlines()[0]}") from None

    moves = None
    if args.robot_moves:
        from gridnav_sim.robot_moves import load_moves
        try:
            moves = load_moves(args.robot_moves)
        except gconfig.ConfigError as exc:
            raise EvaluateError(str(exc)) from None
    onboard = args.onboard or policy.state == "onboard"
    if onboard and moves is not None:
        raise EvaluateError("--robot-moves plays the overhead grid world; it cannot be combined with turn, look, drive")
    if onboard:
        episodes = play_onboard(act, spec, scenario, obstacles, layout_seed, seed + TEST_SEED_OFFSET, args.episodes,
                                state=policy.state)
    else:
        episodes = play(act, spec, scenario, obstacles, layout_seed, seed + TEST_SEED_OFFSET, args.episodes,
                        robot_moves=moves)
    result = summarize(episodes)
    report = {
        "policy": str(args.policy),
        "preset": meta.get("preset"), "episodes_trained": meta.get("episodes_trained"),
        "trained_on": {"scenario": meta.get("scenario"), "obstacles": meta.get("obstacles"),
                       "rows": trained.get("rows"), "cols": trained.get("cols"), "seed": meta.get("seed")},
        "scenario": scenario, "obstacles": obstacles, "rows": spec.rows, "cols": spec.cols,
        "max_steps": spec.max_steps, "random_obstacles": list(spec.random_obstacles),
        "diagonal_past_obstacle": spec.diagonal_past_obstacle, "robot_moves": args.robot_moves,
        "trained_with_robot_moves": meta.get("robot_moves"),
        "state": policy.state, "onboard": onboard,
        "turns_per_episode": float(episodes.turns.mean()) if onboard else None,
        "seed": seed, "episode_seed": seed + TEST_SEED_OFFSET, "layout_seed": layout_seed,
        **result.as_dict(),
        "successes": int(episodes.success.sum()),
        "by_obstacles": ({str(k): r.as_dict() for k, r in by_obstacle_count(episodes).items()}
                         if obstacles == "random" else None),
        "trajectories": None,
    }
    if args.trajectories:
        report["trajectories"] = write_trajectories(episodes, Path(args.trajectories),
                                                    args.pictures or DEFAULT_PICTURES, title_of(report))
    return report


def title_of(report: dict) -> str:
    return (f"{report['preset']} policy ({report['episodes_trained']} training episodes), {report['scenario']}, "
            f"obstacles {report['obstacles']}, {report['rows']}x{report['cols']} arena")


def write_trajectories(episodes: Episodes, folder: Path, k: int, title: str) -> dict:
    """Pictures of ``k`` episodes and their contact sheet; what was written."""
    from gridnav_sim.trajectories import contact_sheet, draw_trajectory, optimal_cells, pick_episodes, save_png

    chosen = pick_episodes(episodes.outcomes(), k)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        files, tiles = [], []
        for i in chosen:
            start, obstacles = episodes.layout(i)
            outcome = episodes.outcome(i)
            cells = episodes.path_cells(i)
            bumps = sum(here == there for here, there in zip(cells, cells[1:]))   # a move into the wall stays put
            visited = len(set(cells))
            turns = getattr(episodes, "turns", None)   # on-board episodes: steps are turns and drives
            steps = (plural(episodes.moves[i], "step") + f" ({plural(turns[i], 'turn')})" if turns is not None
                     else plural(episodes.moves[i], "move"))
            subtitle = (steps + (f" ({bumps} into the wall)" if bumps else "")
                        + (f" over {visited} cells" if visited < len(cells) - bumps else "")
                        + f", cost {episodes.cost[i]:.2f} (optimal {episodes.optimal_cost[i]:.2f}), "
                        + plural(len(obstacles), "obstacle"))
            optimal = optimal_cells(episodes.spec, start, obstacles)
            args = (episodes.spec, start, obstacles, episodes.path_points(i), optimal, outcome)
            name = folder / f"episode_{i:04d}_{outcome}.png"
            save_png(name, draw_trajectory(*args, title=f"episode {i}", subtitle=subtitle))
            files.append(str(name))
            tiles.append(draw_trajectory(*args, title=f"episode {i}", subtitle=subtitle, legend=False))
        sheet = save_png(folder / "contact_sheet.png", contact_sheet(tiles, SHEET_COLUMNS, title=title))
    except OSError as exc:
        raise EvaluateError(f"cannot write trajectory pictures to {folder}: {exc.strerror or exc}") from None
    return {"folder": str(folder), "episodes": chosen, "pictures": files, "contact_sheet": str(sheet)}


def plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def percent(x: float) -> str:
    return "-" if x != x else f"{100 * x:.1f}%"


def ratio(x: float) -> str:
    return "-" if x != x else f"{x:.3f}"


def text_report(r: dict) -> str:
    t = r["trained_on"]
    lines = [f"policy {r['policy']}: preset {r['preset']}, {r['episodes_trained']} training episodes on "
             f"{t['scenario']}, obstacles {t['obstacles']}, {t['rows']}x{t['cols']} arena",
             f"test: {r['episodes']} episodes of {r['scenario']}, obstacles {r['obstacles']}, {r['rows']}x{r['cols']} "
             f"arena (step limit {r['max_steps']}), episode seed {r['episode_seed']} = {r['seed']} + "
             f"{TEST_SEED_OFFSET} (never used in training), layout seed {r['layout_seed']}, obstacles drawn from "
             f"{r['random_obstacles'][0]}..{r['random_obstacles'][1]} where random; diagonal rule "
             f"{r['diagonal_past_obstacle']}; moves "
             + (f"as the physical robot's with bridge {r['robot_moves']}" if r["robot_moves"] else "of the grid world")
             + (f"; on-board camera, turn-look-drive ({'what the camera revealed' if r['state'] == 'onboard' else 'every cell known'}), "
                f"{r['turns_per_episode']:.2f} turns per episode" if r["onboard"] else ""),
             f"  accuracy         {percent(r['accuracy'])}",
             f"  collision rate   {percent(r['collision_rate'])}",
             f"  timeout rate     {percent(r['timeout_rate'])}",
             f"  path-cost ratio  {ratio(r['path_cost_ratio'])}  (policy's cost / optimal, mean over "
             f"{r['successes']} successes)"]
    if r["by_obstacles"]:
        lines += ["by obstacle count:",
                  "  obstacles  episodes  accuracy  collision  timeout  path-cost ratio"]
        for k, b in r["by_obstacles"].items():
            lines.append(f"  {k:>9}  {b['episodes']:>8}  {percent(b['accuracy']):>8}  "
                         f"{percent(b['collision_rate']):>9}  {percent(b['timeout_rate']):>7}  "
                         f"{ratio(b['path_cost_ratio']):>15}")
    if r["trajectories"]:
        tr = r["trajectories"]
        lines.append(f"trajectories: {len(tr['pictures'])} pictures and {tr['contact_sheet']} "
                     f"(episodes {', '.join(map(str, tr['episodes']))})")
    return "\n".join(lines)


def json_safe(value):
    """NaN (no successes: no path-cost ratio) as null, so the output is strict JSON."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [json_safe(v) for v in value]
    return value


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        report = run(args)
    except (EvaluateError, CheckpointError) as exc:
        print(f"evaluate: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("evaluate: interrupted", file=sys.stderr)
        return 130
    try:
        print(json.dumps(json_safe(report)) if args.json else text_report(report), flush=True)
    except BrokenPipeError:   # read by `head` or the like, which stopped reading
        sys.stdout = None
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
