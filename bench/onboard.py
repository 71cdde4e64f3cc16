"""The on-board camera's figures: a policy for partial knowledge against D* Lite and the overhead reference.

    .venv/bin/python bench/onboard.py --policy runs/onboard/policy.pt --reference runs/fast/policy.pt \
        [--episodes 1000] [--seed 0] [--densities 8,24] [--json docs/results/onboard.json]

For each obstacle range (1..8, the paper's hardest scenario, and 1..24, three times its
density) it draws ``--episodes`` layouts of the dynamic-dynamic scenario from the test stream
(episode seed ``seed + TEST_SEED_OFFSET``, never drawn by training) and plays the same layouts,
under the on-board camera's turn, look, drive (gridnav_sim.onboard), with:

- the on-board policy (``--policy``, a checkpoint of the ``onboard`` preset): it sees what the
  camera has revealed (gridnav_sim.visibility);
- D* Lite with the free-space assumption (gridnav_sim.dstar_lite) on the same visibility;
- the overhead policy (``--reference``, a ``fast`` checkpoint) knowing every cell: the
  full-knowledge reference, through the same sequence of turns and drives.

It prints, per method: success, collision and timeout rates, turns and steps per episode, the
path-cost ratio over its own successes, and the **paired** ratio: over the layouts every method
solved, each method's path cost over the full-knowledge optimum (gridnav_sim.planner), averaged.
The on-board policy's training time is its checkpoint's (``last_eval.wall_time``: the trainer's
clock, training only). Markdown on stdout; ``--json`` also writes every number.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from gridnav_agent.evaluate import TEST_SEED_OFFSET, play_onboard
from gridnav_agent.policy import load_policy
from gridnav_core.gridworld import GridSpec
from gridnav_sim.dstar_lite import DStarLiteDriver
from gridnav_sim.layouts import LayoutSampler
from gridnav_sim.onboard import OnboardWorld, play

GOAL_SUCCESS, GOAL_MARGIN = 0.995, 0.01   # issue 22: >= 99.5% and a paired ratio <= D* Lite's + 0.01


def methods(policy, reference):
    """name -> play(spec, layouts) for every method compared."""
    def onboard(spec, layouts):
        return play_onboard(policy.act, spec, "dynamic-dynamic", "random", 0, 0, state="onboard", layouts=layouts)

    def dstar(spec, layouts):
        world = OnboardWorld(spec, len(layouts[0]), autoreset=False, track_optimal=True)
        return play(DStarLiteDriver(spec), world, layouts)

    def overhead(spec, layouts):
        return play_onboard(reference.act, spec, "dynamic-dynamic", "random", 0, 0, state="overhead", layouts=layouts)

    out = {}
    if policy is not None:
        out["on-board policy"] = onboard
    out["D* Lite"] = dstar
    if reference is not None:
        out["overhead fast (full knowledge)"] = overhead
    return out


def measure(spec: GridSpec, n: int, seed: int, contenders) -> dict:
    layouts = LayoutSampler(spec, "dynamic-dynamic", "random", episode_seed=seed + TEST_SEED_OFFSET).sample(n)
    runs, rows = {}, {}
    for name, run in contenders.items():
        start = time.perf_counter()
        runs[name] = run(spec, layouts)
        rows[name] = {"seconds_per_episode": (time.perf_counter() - start) / n}
    solved = np.logical_and.reduce([ep.success for ep in runs.values()])
    for name, ep in runs.items():
        ratio = ep.cost / ep.optimal_cost
        rows[name].update(
            episodes=n, success=float(ep.success.mean()), collision=float(ep.collision.mean()),
            timeout=float(1 - ep.success.mean() - ep.collision.mean()),
            turns=float(ep.turns.mean()), steps=float(ep.moves.mean()),
            ratio=float(ratio[ep.success].mean()) if ep.success.any() else None,
            paired_ratio=float(ratio[solved].mean()) if solved.any() else None,
            paired_optimal_share=float((ep.cost[solved] <= ep.optimal_cost[solved] + 1e-9).mean()))
    return {"max_obstacles": spec.random_obstacles[1], "episodes": n, "paired_layouts": int(solved.sum()),
            "methods": rows}


def markdown(report: dict) -> str:
    lines = []
    for block in report["densities"]:
        lines += [f"**1-{block['max_obstacles']} obstacles**, {block['episodes']} layouts, "
                  f"{block['paired_layouts']} solved by every method (the paired set)", "",
                  "| method | success | collisions | timeouts | turns / episode | ratio (own successes) "
                  "| paired ratio | paired: optimal paths |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, r in block["methods"].items():
            lines.append(f"| {name} | {100 * r['success']:.1f}% | {100 * r['collision']:.1f}% | "
                         f"{100 * r['timeout']:.1f}% | {r['turns']:.2f} | {fmt(r['ratio'])} | "
                         f"{fmt(r['paired_ratio'])} | {100 * r['paired_optimal_share']:.1f}% |")
        lines.append("")
    goal = report.get("goal")
    if goal:
        lines.append("Goal (on-board policy at least 99.5% successful, paired ratio at most D* Lite's + 0.01): "
                     + "; ".join(f"1-{g['max_obstacles']}: success {'met' if g['success_met'] else 'NOT met'}, "
                                 f"ratio {fmt(g['ratio'])} against a bar of {fmt(g['bar'])} "
                                 f"({'met' if g['ratio_met'] else 'NOT met'})" for g in goal))
    if report.get("training"):
        t = report["training"]
        lines.append(f"Training: {t['episodes']} episodes, {t['wall_time_s']:.0f} s of the trainer's clock "
                     f"(training only), preset {t['preset']}, obstacles 1-{t['max_obstacles']}.")
    return "\n".join(lines)


def fmt(x) -> str:
    return "-" if x is None else f"{x:.4f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", help="an onboard-preset checkpoint")
    ap.add_argument("--reference", help="an overhead (fast) checkpoint: the full-knowledge reference")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0, help="test layouts from episode seed SEED + TEST_SEED_OFFSET")
    ap.add_argument("--densities", default="8,24", help="largest obstacle counts of the random column")
    ap.add_argument("--json", help="write every number here")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    policy = load_policy(args.policy) if args.policy else None
    reference = load_policy(args.reference) if args.reference else None
    if policy is not None and policy.state != "onboard":
        print(f"onboard: {args.policy} reads the {policy.state} state; --policy takes an onboard-preset policy",
              file=sys.stderr)
        return 2
    base = GridSpec.from_config()
    contenders = methods(policy, reference)
    report = {"command": "bench/onboard.py " + " ".join(sys.argv[1:] if argv is None else argv),
              "seed": args.seed, "episode_seed": args.seed + TEST_SEED_OFFSET, "densities": []}
    for top in (int(t) for t in args.densities.split(",")):
        spec = dataclasses.replace(base, random_obstacles=(base.random_obstacles[0], top))
        report["densities"].append(measure(spec, args.episodes, args.seed, contenders))
    if policy is not None:
        meta = policy.metadata
        last = meta.get("last_eval") or {}
        report["training"] = {"preset": meta.get("preset"), "episodes": meta.get("episodes_trained"),
                              "wall_time_s": last.get("wall_time"), "seed": meta.get("seed"),
                              "max_obstacles": (meta.get("random_obstacles") or [None, None])[1]}
        report["goal"] = []
        for block in report["densities"]:
            mine, dstar = block["methods"]["on-board policy"], block["methods"]["D* Lite"]
            bar = dstar["paired_ratio"] + GOAL_MARGIN
            report["goal"].append({"max_obstacles": block["max_obstacles"], "success_met": mine["success"] >= GOAL_SUCCESS,
                                   "ratio": mine["paired_ratio"], "bar": bar,
                                   "ratio_met": mine["paired_ratio"] is not None and mine["paired_ratio"] <= bar})
    print(markdown(report))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
