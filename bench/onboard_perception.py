"""On-board perception against the visibility model, and the mapper's pose with drifting odometry.

    .venv/bin/python bench/onboard_perception.py [--frames 300] [--episodes 20] [--world grid|physical]

1. Perception: ``--frames`` frames of the sim's forward camera (config/onboard.yaml), each a
   random layout (half of them 1-8 obstacles, half up to 24), cell and heading; every cell the
   visibility model (gridnav_sim.visibility) says is revealed is compared with perception's
   label at the local sample nearest its centre, and every cell it says is not revealed must not
   be called free. Also the cost of one observation (one thread).
2. The mapper: ``--episodes`` episodes along the optimal plan by turn, look, drive (6 obstacles),
   the moves reported with odometry errors (drives 8% long, turns 5 degrees over); the pose
   error after each look (the last look of each episode left out: at the goal the arena's edge
   clamps the estimate), dead reckoning alone against dead reckoning corrected by the camera.

``--world physical`` puts every frame through the physical camera model of config/arena.yaml
(``camera.physical``: sensor noise, blur, the light's brightness and contrast drifting), as the
sim's on-board camera renders it in that world: what a real camera's picture does to the
pixel classes and the mapper.

Writes docs/bench/onboard_perception.md (``--world physical``: onboard_perception_physical.md).
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import fragment
import numpy as np

from gridnav_core.gridworld import GridSpec
from gridnav_perception.mapping import Mapper, MapperSettings, Move, Pose
from gridnav_perception.onboard import FREE, OCCUPIED, UNSEEN, Intrinsics, Mount, OnboardPerception, Settings
from gridnav_sim.layouts import LayoutSampler
from gridnav_sim.onboard_view import OnboardRenderer
from gridnav_sim.physical.camera import CameraModel, CameraNoise
from gridnav_sim.planner import plan
from gridnav_sim.visibility import visible_cells


def local(cell, heading, target, m):
    dx, dy = (target[1] - cell[1]) * m, (target[0] - cell[0]) * m
    return [[dx * math.sin(heading) - dy * math.cos(heading), -(dx * math.cos(heading) + dy * math.sin(heading))]]


class Camera:
    """The frames a camera in ``world`` delivers: the rendered ones, through its camera model."""

    def __init__(self, view, world: str, seed: int, dt: float):
        self.view, self.dt = view, dt
        noise = CameraNoise.from_config(world)
        self.model = None if noise.is_ideal else CameraModel(noise, seed=seed)

    def render(self, x, y, heading, blocks):
        frame = self.view.render(x, y, heading, blocks)
        return frame if self.model is None else self.model.apply(frame, self.dt)


def perception_figures(spec, view, per, frames):
    m = view.view.camera.cell_size_m
    agents, masks = LayoutSampler(spec, "dynamic-dynamic", "random", episode_seed=21).sample(frames)
    dense_a, dense_m = LayoutSampler(spec, "dynamic-dynamic", 24, episode_seed=22).sample(frames)
    rng = np.random.default_rng(21)
    revealed = agreed = unseen_free = obstacles = 0
    times = []
    for i in range(frames):
        a, mask = (agents[i], masks[i]) if i % 2 == 0 else (dense_a[i], dense_m[i])
        cell, blocks = spec.cell(a), [spec.cell(k) for k in np.flatnonzero(mask)]
        action = int(rng.integers(spec.n_actions))
        heading = spec.heading_radians(action)
        frame = view.render(cell[1] + 0.5, cell[0] + 0.5, heading, blocks)
        start = time.perf_counter()
        labels = per.observe(frame)
        times.append(time.perf_counter() - start)
        seen = visible_cells(spec, view.view.camera, cell, action, blocks)
        for r in range(spec.rows):
            for c in range(spec.cols):
                if (r, c) == cell:
                    continue
                j = per.grid.index(np.array(local(cell, heading, (r, c), m)))[0]
                label = UNSEEN if j < 0 else labels[j]
                if (r, c) in seen:
                    truth = OCCUPIED if (r, c) in blocks else FREE
                    revealed += 1
                    obstacles += truth == OCCUPIED
                    agreed += label == truth
                elif label == FREE:
                    unseen_free += 1
    return revealed, agreed, obstacles, unseen_free, np.array(times[3:]) * 1e3


def mapper_errors(spec, view, per, episodes, correct):
    agents, masks = LayoutSampler(spec, "dynamic-dynamic", 6, episode_seed=31).sample(episodes)
    errors = []
    for ep in range(episodes):
        start, blocks = spec.cell(agents[ep]), [spec.cell(k) for k in np.flatnonzero(masks[ep])]
        mapper = Mapper(spec, MapperSettings.from_config(), per.grid)
        x, y, heading = start[1] + 0.5, start[0] + 0.5, 0.0
        mapper.start(Pose(x, y, heading))
        mapper.look(per.observe(view.render(x, y, heading, blocks)), correct)
        looks = []
        for action in plan(spec, start, blocks).actions:
            target = spec.heading_radians(action)
            turn = math.remainder(target - heading, 2 * math.pi)
            if abs(turn) > 1e-9:
                heading = target
                mapper.apply_move(Move(0, action, turn + math.radians(5.0), 0.0, 0.0, 0, 0, False))
                mapper.look(per.observe(view.render(x, y, heading, blocks)), correct)
                looks.append(mapper.pose.error_to(Pose(x, y, heading)))
            dr, dc = spec.deltas[action]
            x, y = x + dc, y + dr
            mapper.apply_move(Move(0, action, 0.0, math.hypot(dr, dc) * 1.08, 0.0, 0, 0, False))
            mapper.look(per.observe(view.render(x, y, heading, blocks)), correct)
            looks.append(mapper.pose.error_to(Pose(x, y, heading)))
        errors += looks[:-1]
    return np.array(errors)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--world", choices=("grid", "physical"), default="grid")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    spec = GridSpec.from_config()
    renderer = OnboardRenderer(spec)
    info = renderer.camera_info()
    per = OnboardPerception(Intrinsics.from_camera_info(info["image_width"], info["image_height"],
                                                        info["camera_matrix"]["data"],
                                                        info["distortion_coefficients"]["data"]),
                            Mount.from_config(), Settings.from_config())
    # independent frames 1 s apart (the light drifts across them); a run's frames at 15 Hz
    revealed, agreed, obstacles, unseen_free, ms = perception_figures(spec, Camera(renderer, args.world, 21, 1.0), per,
                                                                      args.frames)
    reckoned = mapper_errors(spec, Camera(renderer, args.world, 31, 1 / 15), per, args.episodes, correct=False)
    corrected = mapper_errors(spec, Camera(renderer, args.world, 31, 1 / 15), per, args.episodes, correct=True)
    physical = args.world == "physical"
    world = " --world physical" if physical else ""
    frames = ("640x480 frames of the forward camera through the physical camera model (config/arena.yaml "
              "camera.physical: noise, blur, the light drifting)" if physical
              else "rendered 640x480 frames of the forward camera")
    lines = ["# On-board perception and the mapper" + (": the physical camera model" if physical else ""), "",
             f"Command: `.venv/bin/python bench/onboard_perception.py --frames {args.frames} --episodes "
             f"{args.episodes}{world}`  ", fragment.machine("one thread"), "",
             f"Perception on {args.frames} {frames} (half 1-8 obstacles, half 24), "
             "against the visibility model:", "",
             "| revealed cells | of them obstacles | labelled as the model says | unseen cells called free | "
             "observation: median | p95 |", "|---|---|---|---|---|---|",
             f"| {revealed} | {obstacles} | {agreed} ({100 * agreed / revealed:.2f}%) | {unseen_free} | "
             f"{np.median(ms):.1f} ms | {np.percentile(ms, 95):.1f} ms |", "",
             f"The mapper over {args.episodes} episodes of 6 obstacles along the optimal plan, odometry drives 8% long "
             "and turns 5 degrees over; pose error after each look (cells, degrees):", "",
             "| pose from | looks | position: mean | max | heading: mean | max |", "|---|---|---|---|---|---|"]
    for name, e in (("dead reckoning", reckoned), ("dead reckoning + the camera's correction", corrected)):
        lines.append(f"| {name} | {len(e)} | {e[:, 0].mean():.3f} | {e[:, 0].max():.3f} | {e[:, 1].mean():.2f} | "
                     f"{e[:, 1].max():.2f} |")
    fragment.write("onboard_perception_physical.md" if physical else "onboard_perception.md", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
