"""One training run with a preset's numbers overridden, tested at chosen episode counts.

    .venv/bin/python bench/try_preset.py --preset paper --obstacles random --episodes 100000 \
        --eval 5000,20000,100000 --set gamma=0.9 --set epsilon.decay_fraction=0.1
    .venv/bin/python bench/try_preset.py --preset fast --episodes 500 --eval 300,400,500 --seeds 0,1,2 \
        --set gamma=0.95
    .venv/bin/python bench/try_preset.py --preset fast --episodes 5000 --eval 5000 --also pass,heading,cell_centre

How the numbers in config/agent.yaml were chosen (docs/results/tuning.md): each `--set
key=value` replaces one value of the preset (dots reach into nested keys; values are JSON).
Prints test accuracy, collision rate, path-cost ratio, ε, loss, updates and training time at
every milestone; with several ``--seeds``, one run per seed and then the mean (and the worst)
over seeds at every milestone.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

from gridnav_agent.evaluate import TEST_SEED_OFFSET, evaluate
from gridnav_agent.presets import Preset, preset_mapping
from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core.gridworld import GridSpec
from gridnav_sim.robot_moves import load_moves


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--scenario", default="dynamic-dynamic")
    ap.add_argument("--obstacles", default="random")
    ap.add_argument("--episodes", type=int, default=20000)
    ap.add_argument("--eval", default="1000,2000,5000,10000,20000", help="comma-separated milestones")
    ap.add_argument("--seeds", default="0", help="comma-separated seeds, one run each (each seeds the learner, "
                    "the layouts and the fixed layout)")
    ap.add_argument("--test", type=int, default=1000, help="test episodes per milestone")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=JSON")
    ap.add_argument("--also", default="", metavar="WORLD,...",
                    help="also test at every milestone in these worlds: pass, collide (the grid world with that "
                         "diagonal rule), or a bridge of config/robot_moves.yaml (moves as the physical robot's)")
    a = ap.parse_args()
    preset = preset_mapping(a.preset)
    for item in a.set:
        key, value = item.split("=", 1)
        *path, last = key.split(".")
        target = preset
        for k in path:
            target = target[k]
        known = {f.name for f in dataclasses.fields(Preset)} if not path else set(target)
        if last not in target and last not in known:
            ap.error(f"preset {a.preset!r} has no {key!r}")
        target[last] = json.loads(value)
    preset = Preset.from_mapping(a.preset, preset)
    obstacles = a.obstacles if a.obstacles == "random" else int(a.obstacles)
    milestones = tuple(int(x) for x in a.eval.split(",") if int(x) <= a.episodes)
    seeds = [int(x) for x in a.seeds.split(",")]
    worlds = [w for w in a.also.split(",") if w]
    runs = []
    for seed in seeds:
        t = Trainer(RunSettings(scenario=a.scenario, obstacles=obstacles, episodes=a.episodes, preset=a.preset,
                                seed=seed, layout_seed=seed, eval_every=0, eval_early=(), eval_at=milestones,
                                test_episodes=a.test, tensorboard=False), preset=preset)

        def show(r):
            for world in worlds:
                spec, moves = world_spec(world)
                e = evaluate(t.greedy, spec, a.scenario, obstacles, seed, seed + TEST_SEED_OFFSET, a.test,
                             robot_moves=moves)
                r[world] = e.accuracy
                r[f"{world} ratio"] = e.path_cost_ratio
                print(f"  seed {seed}, episodes {r['milestone']:>6}, in {world}: accuracy {100 * e.accuracy:5.1f}%, "
                      f"collisions {100 * e.collision_rate:4.1f}%, path-cost ratio {e.path_cost_ratio:.3f}", flush=True)
            print(f"  seed {seed}, episodes {r['milestone']:>6}: accuracy {100 * r['accuracy']:5.1f}%, collisions "
                  f"{100 * r['collision_rate']:4.1f}%, path-cost ratio {r['path_cost_ratio']:.3f}, epsilon "
                  f"{r['epsilon']:.2f}, loss {r['loss']:.3f}, updates {r['updates']}, {r['wall_time']:.0f} s",
                  flush=True)
        while not t.done:
            t.train_for(5.0, on_eval=show)
        runs.append({r["milestone"]: r for r in t.history})
    print(f"{a.preset} {a.scenario} obstacles={a.obstacles} {' '.join(a.set)}, seeds {a.seeds}:")
    for m in sorted(runs[0]):
        rows = [run[m] for run in runs if m in run]
        acc = [r["accuracy"] for r in rows]
        ratio = [r["path_cost_ratio"] for r in rows]
        print(f"  episodes {m:>6}: accuracy {100 * sum(acc) / len(acc):5.1f}% (lowest {100 * min(acc):.1f}%), "
              f"path-cost ratio {sum(ratio) / len(ratio):.3f} (highest {max(ratio):.3f}), "
              f"{sum(r['wall_time'] for r in rows) / len(rows):.0f} s of training")
        for world in worlds:
            acc, ratio = [r[world] for r in rows], [r[f"{world} ratio"] for r in rows]
            print(f"      in {world}: accuracy {100 * sum(acc) / len(acc):5.1f}% (lowest {100 * min(acc):.1f}%), "
                  f"path-cost ratio {sum(ratio) / len(ratio):.3f} (highest {max(ratio):.3f})")
    return 0


def world_spec(world: str):
    """The grid world to test in: (spec, robot moves or None)."""
    if world in ("pass", "collide"):
        return GridSpec.from_config(diagonal_past_obstacle=world), None
    return GridSpec.from_config(), load_moves(world)


if __name__ == "__main__":
    raise SystemExit(main())
