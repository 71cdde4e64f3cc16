"""Batched simulator throughput: environment-steps per second on one core.

    .venv/bin/python bench/sim_throughput.py [--steps 300]

Random actions, automatic resets (every finished episode draws a new layout,
as in training), float32 observations kept up to date. Prints the figures and
writes docs/bench/sim.md. Goal (issue 2): at least 5 million steps/s.
"""

from __future__ import annotations

import argparse
import time

import fragment
import numpy as np

from gridnav_core.gridworld import GridSpec
from gridnav_sim.vector import VectorGridWorld
from gridnav_sim.world import GridWorld

GOAL = 5e6


def measure(spec, scenario, n_envs, steps, repeats=3):
    best, resets = 0.0, 0
    for r in range(repeats):
        venv = VectorGridWorld(spec, n_envs, scenario, "random", layout_seed=r, episode_seed=r)
        venv.reset()
        actions = np.random.default_rng(r).integers(0, 8, size=(steps, n_envs))
        done = 0
        t = time.perf_counter()
        for a in actions:
            done += len(venv.step(a).done_index)
        rate = steps * n_envs / (time.perf_counter() - t)
        if rate > best:
            best, resets = rate, done
    return best, resets / steps


def single_env_rate(spec, steps=20000):
    world = GridWorld(spec)
    rng = np.random.default_rng(0)
    world.reset((7, 5), [(3, 3)])
    t = time.perf_counter()
    for a in rng.integers(0, 8, size=steps):
        if world.done:
            world.reset((7, 5), [(3, 3)])
        world.step(int(a))
    return steps / (time.perf_counter() - t)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="batched steps per measurement")
    args = parser.parse_args()
    spec = GridSpec.from_config()
    rows = []
    for scenario in ("fixed-fixed", "fixed-dynamic", "dynamic-dynamic"):
        for n in (256, 1024, 4096):
            rate, resets = measure(spec, scenario, n, args.steps)
            rows.append((scenario, n, rate, resets))
            print(f"{scenario:16} {n:5} envs: {rate / 1e6:6.2f} M steps/s ({resets:.0f} resets per batched step)")
    single = single_env_rate(spec)
    print(f"reference single GridWorld (pure Python): {single / 1e3:.0f} k steps/s")
    hardest = max(r[2] for r in rows if r[0] == "dynamic-dynamic")
    lines = ["# Simulator throughput", "",
             f"Command: `.venv/bin/python bench/sim_throughput.py --steps {args.steps}`  ",
             fragment.machine(f"numpy {np.__version__}", "one process (one core)"),
             "", "Random actions, automatic resets with freshly drawn layouts (obstacle count `random`), "
             "observations kept up to date; best of 3 runs.", "",
             "| scenario | environments | M env-steps/s | resets per batched step |", "|---|---|---|---|"]
    lines += [f"| {s} | {n} | {r / 1e6:.2f} | {x:.0f} |" for s, n, r, x in rows]
    lines += ["", f"The reference single `GridWorld` (plain Python, the semantics the batched one is tested "
              f"against): {single / 1e3:.0f} k steps/s.", "",
              f"Goal: at least {GOAL / 1e6:.0f} M steps/s batched on one core. Best dynamic-dynamic figure: "
              f"{hardest / 1e6:.2f} M steps/s: {'met' if hardest >= GOAL else 'NOT met'} "
              f"(drawing the new layouts is what limits this scenario).", ""]
    fragment.write("sim.md", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
