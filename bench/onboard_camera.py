"""The on-board camera's cost: one 640x480 frame of the robot's own view, rendered by gridnav_sim.scene.

    .venv/bin/python bench/onboard_camera.py [--frames 200] [--picture docs/results/figures/onboard_view.png]

The camera of config/onboard.yaml (0.12 m up, 0.05 m ahead of the centre, 20 degrees down,
60 degrees across, 640x480) on a robot at a random cell and heading of a random layout (1-8
obstacles, the blocks 0.15 m tall as config/onboard.yaml's scene says), every frame a new
pose, as on a moving robot: the floor's map is made anew each frame. One thread. Writes
docs/bench/onboard_camera.md, and one frame as a picture when asked.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import fragment
import numpy as np

from gridnav_core.gridworld import GridSpec
from gridnav_sim.layouts import LayoutSampler
from gridnav_sim.render import RenderStyle
from gridnav_sim.scene import Lens, OverheadView, PinholeCamera, SceneRenderer, SceneStyle
from gridnav_sim.visibility import OnboardCamera


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--picture", help="also save one frame (RGB) as this PNG")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    spec, cam_cfg, style = GridSpec.from_config(), OnboardCamera.from_config(), RenderStyle.from_config()
    m = cam_cfg.cell_size_m
    lens = Lens.from_hfov(cam_cfg.width_px, cam_cfg.height_px, cam_cfg.hfov_deg)
    renderer = SceneRenderer(spec, OverheadView.from_config().camera(spec, m, style.width, style.height,
                                                                      style.margin_px),
                             m, style, SceneStyle.from_config(obstacle_height_m=cam_cfg.obstacle_height_m))
    agents, masks = LayoutSampler(spec, "dynamic-dynamic", "random", episode_seed=3).sample(args.frames)
    rng = np.random.default_rng(3)
    times = []
    for i in range(args.frames):
        cell = spec.cell(agents[i])
        obstacles = [spec.cell(k) for k in np.flatnonzero(masks[i])]
        heading = spec.heading_radians(int(rng.integers(0, spec.n_actions)))
        start = time.perf_counter()
        cam = PinholeCamera.on_robot(lens, (cell[1] + 0.5) * m, (cell[0] + 0.5) * m, heading,
                                     height_m=cam_cfg.height_m, ahead_m=cam_cfg.ahead_m, pitch_deg=cam_cfg.tilt_deg)
        frame = renderer.render_cell(cell, heading, obstacles, camera=cam, draw_robot=False)
        times.append(time.perf_counter() - start)
        if args.picture and i == 0:
            Path(args.picture).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(args.picture, np.ascontiguousarray(frame[:, :, ::-1]))
    ms = np.array(times[3:]) * 1e3   # the first ones build the floor texture and warm the caches
    assert frame.shape == (cam_cfg.height_px, cam_cfg.width_px, 3), frame.shape
    lines = ["# The on-board camera: cost of one frame", "",
             f"Command: `.venv/bin/python bench/onboard_camera.py --frames {args.frames}"
             + (f" --picture {args.picture}`" if args.picture else "`") + "  ", fragment.machine("one thread"), "",
             f"A {cam_cfg.width_px}x{cam_cfg.height_px} frame of the robot's own view (config/onboard.yaml's camera), "
             "a new pose every frame, rendered by gridnav_sim.scene (the floor's map made anew for each pose, the "
             "blocks as prisms, the border and the goal tape on the floor).", "",
             "| frames | median | p95 | max | frames per second at the median |", "|---|---|---|---|---|",
             f"| {len(ms)} | {np.median(ms):.1f} ms | {np.percentile(ms, 95):.1f} ms | {ms.max():.1f} ms | "
             f"{1000 / np.median(ms):.0f} |"]
    fragment.write("onboard_camera.md", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
