"""Frames per second of gridnav_perception's extractor on one core.

    .venv/bin/python bench/perception_fps.py [--frames N] [--repeats R] [--out docs/bench/perception.md]

Renders 640x512 frames of random layouts and headings with the simulator's
ArenaRenderer (rendering is not timed), then times ``GridExtractor.extract``
with OpenCV limited to one thread. The figure is the best of R passes over the
frames (the machine is shared; the best pass is the least disturbed one).
Also timed: the same frames as the channel-reversed views that the node gets
for ``rgb8`` images. Prints the result and writes a markdown fragment.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from gridnav_perception.extractor import GridExtractor
from gridnav_sim.layouts import LayoutSampler
from gridnav_core.gridworld import GridSpec
from gridnav_sim.render import ArenaRenderer

GOAL_FPS = 700.0
ROOT = Path(__file__).resolve().parents[1]


def frames(n: int, seed: int) -> list[np.ndarray]:
    """``n`` RGB frames of random dynamic-dynamic layouts, robots at cell centres, any heading."""
    spec = GridSpec.from_config()
    renderer = ArenaRenderer(spec)
    agents, masks = LayoutSampler(spec, "dynamic-dynamic", "random", episode_seed=seed).sample(n)
    rng = np.random.default_rng(seed)
    return [renderer.render_cell(spec.cell(a), rng.uniform(-math.pi, math.pi),
                                 [spec.cell(i) for i in np.flatnonzero(m)]) for a, m in zip(agents, masks)]


def timed_passes(extractor: GridExtractor, images: list[np.ndarray], repeats: int) -> tuple[list[float], int]:
    """Seconds per frame of each pass, and how many frames had no robot found."""
    per_frame, missed = [], 0
    for _ in range(repeats):
        start = time.perf_counter()
        results = [extractor.extract(img) for img in images]
        per_frame.append((time.perf_counter() - start) / len(images))
        missed = sum(r is None for r in results)
    return per_frame, missed


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown processor"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="distinct frames per pass")
    parser.add_argument("--repeats", type=int, default=10, help="passes; the fastest counts")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "bench" / "perception.md",
                        help="markdown fragment to write ('-' for none)")
    args = parser.parse_args(argv)

    cv2.setNumThreads(1)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    extractor = GridExtractor()
    rgb = frames(args.frames, args.seed)
    bgr = [np.ascontiguousarray(f[:, :, ::-1]) for f in rgb]
    views = [f[:, :, ::-1] for f in rgb]  # what image_codec.to_bgr hands the node for rgb8
    timed_passes(extractor, bgr[:20], 1)  # warm-up: caches, lazy OpenCV initialisation
    passes, missed = timed_passes(extractor, bgr, args.repeats)
    view_passes, _ = timed_passes(extractor, views, args.repeats)
    seconds, median_seconds, view_seconds = min(passes), float(np.median(passes)), min(view_passes)
    if missed:
        print(f"warning: robot not found in {missed} of {len(bgr)} frames", file=sys.stderr)

    fps, view_fps = 1.0 / seconds, 1.0 / view_seconds
    met = fps >= GOAL_FPS
    h, w = bgr[0].shape[:2]
    machine = f"{platform.machine()}, {cpu_name()}, {os.cpu_count()} logical CPUs, " \
              f"{platform.system()} {platform.release()}, Python {platform.python_version()}, OpenCV {cv2.__version__}"
    command = "python bench/perception_fps.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"perception extractor, {w}x{h} BGR, 1 thread: {fps:.0f} frames/s ({1000 * seconds:.3f} ms per frame); "
          f"median pass {1.0 / median_seconds:.0f} frames/s; rgb8 view: {view_fps:.0f} frames/s; "
          f"goal {GOAL_FPS:.0f}: {'met' if met else 'NOT met'}")

    if str(args.out) != "-":
        cfg = extractor.config
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(f"""# Perception benchmark

Frames per second of `GridExtractor.extract` (gridnav_perception) on {w}x{h}
frames rendered by `ArenaRenderer` ({len(bgr)} random layouts and headings;
rendering not timed), OpenCV limited to one thread, best of {args.repeats} passes.

| | |
|---|---|
| command | `{command.strip()}` |
| machine | {machine} |
| load average (1 min) at start | {load:.2f} (other jobs share the machine) |
| date | {datetime.datetime.now().astimezone().isoformat(timespec='seconds')} |
| sampling | canonical image {cfg.grid_pixels_per_cell} px/cell, pose patch {cfg.pose_pixels_per_cell} px/cell |
| frames per second (BGR frames) | **{fps:.0f}** |
| ms per frame | {1000 * seconds:.3f} |
| frames per second, median pass (shared machine) | {1.0 / median_seconds:.0f} |
| frames per second (rgb8, channel-reversed view) | {view_fps:.0f} |
| robot not found | {missed} of {len(bgr)} frames |
| goal | at least {GOAL_FPS:.0f} frames per second on one core: **{'met' if met else 'not met'}** |
""")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
