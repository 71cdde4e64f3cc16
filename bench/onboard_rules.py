"""D* Lite's figures under readings of the visibility rule other than gridnav's (issue 22).

    .venv/bin/python bench/onboard_rules.py [--episodes 1000] [--seeds 8] [--json docs/results/onboard_rules.json]

The issue quotes an independent computation of free-space replanning under "this visibility":
100% success, path-cost ratio 1.0003 at the paper's density (1-8 obstacles) and 1.0076 at
three times it (1-24). gridnav's rule (gridnav_sim.visibility) reads the issue's words one way;
this plays D* Lite (gridnav_sim.dstar_lite) under turn, look, drive with the rule read other
ways, on ``--seeds`` independent sets of ``--episodes`` test layouts each, to see which
reading the quoted figures fit and how much one set of 1000 layouts varies:

- ``centre, euclidean``: gridnav's. A cell is seen when its centre is in the image, within
  ``range_cells`` of the robot's centre (straight-line distance), and the segment from the
  lens to the centre passes no other cell's block.
- ``centre, chebyshev``: the same, with "within 3 cells" read as at most 3 rows and 3 columns away.
- ``floor area, euclidean``: occlusion read on the cell's whole floor area: the cell is seen
  unless blocks hide every one of 5 x 5 points spread over it (the centre still decides the
  field of view and the range).
- ``floor area, chebyshev``: both.
- ``centre, euclidean, 6 cm blocks``: gridnav's rule with blocks lower than the lens (it sees over them).

Markdown on stdout (mean over the seeds, the seeds' spread, and the pooled mean with its
standard error); ``--json`` writes the numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from gridnav_agent.evaluate import TEST_SEED_OFFSET
from gridnav_core.gridworld import GridSpec
from gridnav_sim.dstar_lite import DStarLiteDriver
from gridnav_sim.layouts import LayoutSampler
from gridnav_sim.onboard import OnboardWorld, play
from gridnav_sim.visibility import OnboardCamera, VisibilityTable

SAMPLES = 5   # points per side of a cell's floor, for the floor-area reading


class ChebyshevCamera(OnboardCamera):
    """The range read as rows and columns (a square around the robot) instead of a distance."""

    def in_view(self, cell, heading, target):
        if max(abs(target[0] - cell[0]), abs(target[1] - cell[1])) > self.range_cells:
            return False
        x, y = target[1] + 0.5, target[0] + 0.5
        uv = self.project(cell, heading, x, y)
        return uv is not None and 0 <= uv[0] <= self.width_px and 0 <= uv[1] <= self.height_px


class FloorAreaTable(VisibilityTable):
    """Occlusion read on the whole floor area: a cell is hidden only if blocks hide all its sample points."""

    def __init__(self, spec, camera):
        super().__init__(spec, camera)
        n_cells, acts = spec.n_cells, spec.n_actions
        offsets = [(fx, fy) for fx in np.linspace(0.1, 0.9, SAMPLES) for fy in np.linspace(0.1, 0.9, SAMPLES)]
        k = self.targets.shape[1]
        lists = {}
        for p in range(n_cells * acts):
            cell, heading = spec.cell(p // acts), spec.heading_radians(p % acts)
            lens = np.array(camera.lens(cell, heading))
            for j in range(k):
                t = int(self.targets[p, j])
                if t == n_cells:
                    continue
                tr, tc = spec.cell(t)
                for s, (fx, fy) in enumerate(offsets):
                    goal = np.array([tc + fx, tr + fy, 0.0])
                    lists[p, j, s] = [r * spec.cols + c
                                      for r in range(min(cell[0], tr) - 1, max(cell[0], tr) + 2)
                                      for c in range(min(cell[1], tc) - 1, max(cell[1], tc) + 2)
                                      if spec.inside((r, c)) and (r, c) not in ((tr, tc), cell)
                                      and camera._cuts_block(lens, goal, (r, c))]
        m = max(1, max((len(v) for v in lists.values()), default=1))
        self.sample_blockers = np.full((n_cells * acts, k, len(offsets), m), n_cells, dtype=np.int64)
        for (p, j, s), cells in lists.items():
            self.sample_blockers[p, j, s, :len(cells)] = cells

    def reveal(self, cells, actions, obstacle_masks):
        n = len(cells)
        pose = np.asarray(cells, dtype=np.int64) * self.spec.n_actions + np.asarray(actions, dtype=np.int64)
        masks = np.zeros((n, self.spec.n_cells + 1), dtype=bool)
        masks[:, :-1] = obstacle_masks
        hidden = masks[np.arange(n)[:, None, None, None], self.sample_blockers[pose]].any(axis=3).all(axis=2)
        targets = self.targets[pose]
        seen = np.zeros((n, self.spec.n_cells + 1), dtype=bool)
        rows = np.broadcast_to(np.arange(n)[:, None], targets.shape)
        seen[rows[~hidden], targets[~hidden]] = True
        seen[:, -1] = False
        return seen


def readings(spec):
    camera = OnboardCamera.from_config()
    chebyshev = ChebyshevCamera(**dataclasses.asdict(camera))
    return {
        "centre, euclidean (gridnav's)": (camera, None),
        "centre, chebyshev": (chebyshev, None),
        "floor area, euclidean": (camera, FloorAreaTable(spec, camera)),
        "floor area, chebyshev": (chebyshev, FloorAreaTable(spec, chebyshev)),
        "centre, euclidean, 6 cm blocks": (dataclasses.replace(camera, obstacle_height_m=0.06), None),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    base = GridSpec.from_config()
    out = {"episodes": args.episodes, "seeds": args.seeds, "rows": []}
    print("| reading | obstacles | success | ratio (mean of the seeds) | seeds' range | pooled ratio +- s.e. |")
    print("|---|---|---|---|---|---|")
    tables = None
    for top in (8, 24):
        spec = dataclasses.replace(base, random_obstacles=(1, top))
        tables = tables or readings(spec)   # the tables do not depend on the obstacle range
        for name, (camera, table) in tables.items():
            per_seed, pooled, success = [], [], []
            for seed in range(args.seeds):
                layouts = LayoutSampler(spec, "dynamic-dynamic", "random",
                                        episode_seed=seed + TEST_SEED_OFFSET).sample(args.episodes)
                world = OnboardWorld(spec, args.episodes, autoreset=False, track_optimal=True, camera=camera,
                                     visibility=table)
                ep = play(DStarLiteDriver(spec), world, layouts)
                ratio = ep.cost[ep.success] / ep.optimal_cost[ep.success]
                per_seed.append(float(ratio.mean()))
                pooled.extend(ratio.tolist())
                success.append(float(ep.success.mean()))
            se = float(np.std(pooled) / math.sqrt(len(pooled)))
            row = {"reading": name, "max_obstacles": top, "success": float(np.mean(success)),
                   "ratio_seeds": per_seed, "ratio": float(np.mean(per_seed)), "pooled": float(np.mean(pooled)),
                   "pooled_se": se}
            out["rows"].append(row)
            print(f"| {name} | 1-{top} | {100 * row['success']:.2f}% | {row['ratio']:.4f} | "
                  f"{min(per_seed):.4f} to {max(per_seed):.4f} | {row['pooled']:.4f} +- {se:.4f} |", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
