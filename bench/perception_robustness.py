"""Perception against webcam conditions: seeded 3-D views of random layouts, read back and held against the truth.

    .venv/bin/python bench/perception_robustness.py [--frames N] [--seed S] [--conditions A,B] [--out PATH]

For each condition of :data:`gridnav_sim.physical.webcam.CONDITIONS` (the
``base`` webcam and one change each), ``--frames`` random layouts are drawn
(seeded, ``dynamic-dynamic`` scenario, 1-8 obstacles), rendered by the pinhole
scene renderer at 640x512, passed through the camera model, and read by
``GridExtractor`` given the four floor corners as a user clicks them (their
projections in the picture, lens distortion included). A state is *exact* when
it equals ``GridSpec.encode(cell that holds the robot's centre, obstacle
cells)``: the sim's own truth (``Arena.state``, ``/sim/grid_state``), the rule
the tests hold perception to; *wrong* when it differs; *no state* when
perception finds no robot.

Four perceptions read every frame: today's defaults (``config/perception.yaml``:
uncalibrated, no camera_info_file), the same calibrated (the camera's K and
D, as a lens calibration gives them, and ``marker_height_m`` the plate's
0.10 m: the camera geometry of gridnav_perception.geometry), calibrated with
the corners clicked and the height measured a little off (``clicked``:
``CLICK_SD_PX``, ``HEIGHT_SD_M``), and the one
before the margin search and the pair choice (``robot_search_margin_cells: 0``,
``marker_candidates: 1``), so the tables say what each changed; their frame
times are measured in the same run on the same frames, one after the other
for each frame (OpenCV on one thread; rendering is not timed), as wall-clock
time and as the thread's CPU time (which leaves out waiting for a core on a
shared machine). The agent cell
is also counted over the frames whose robot stands at least 0.15 cell inside
its cell (its centre that far from every edge of it).

Writes docs/results/perception.md (or ``--out``; ``-`` for none): the table,
the command and the machine. Intervals are Wilson 95% score intervals; a goal
counts as met on the point estimate.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from gridnav_core.camera_info import CameraInfo
from gridnav_core.gridworld import GridSpec
from gridnav_perception.extractor import GridExtractor
from gridnav_perception.settings import PerceptionConfig
from gridnav_sim.physical.webcam import CONDITIONS, WebcamScenes

ROOT = Path(__file__).resolve().parents[1]
BEFORE = {"robot_search_margin_cells": 0.0, "marker_candidates": 1}   # perception before this benchmark's issue
VARIANTS = {"now": {}, "before": BEFORE, "calibrated": {}, "clicked": {}}
CALIBRATED = ("calibrated", "clicked")   # the variants given the frame's camera_info
CLICK_SD_PX, HEIGHT_SD_M = 1.0, 0.005    # "clicked": corners this far off (sd, each coordinate), the height too
INSIDE_CELLS = 0.15               # "a robot at least 0.15 cell inside its cell" (issue 20's figure)


@dataclass
class Tally:
    """What one perception made of one condition's frames."""

    outcomes: list = field(default_factory=list)      # "exact" | "wrong" | "none", per frame
    fp_frames: int = 0          # frames with a state that has an obstacle bit where there is none
    fn_frames: int = 0          # ... that misses an obstacle
    fp_cells: int = 0
    fn_cells: int = 0
    cell_right: int = 0         # frames with a state whose agent cell is the true one
    inside_found: int = 0       # frames with a state whose robot is at least INSIDE_CELLS inside its cell
    inside_right: int = 0       # ... and whose agent cell is the true one
    position: list = field(default_factory=list)     # cells, frames with a state
    heading: list = field(default_factory=list)      # degrees, frames with a state
    seconds: list = field(default_factory=list)      # extract() time, every frame
    cpu_seconds: list = field(default_factory=list)  # ... its thread's CPU time (no waiting for a core)

    def count(self, what: str) -> int:
        return sum(o == what for o in self.outcomes)

    @property
    def found(self) -> int:
        return len(self.outcomes) - self.count("none")


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{100 * k / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def angle_error(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def read(tally: Tally, extractor: GridExtractor, frame, spec: GridSpec, repeats: int) -> str:
    bgr = frame.bgr
    best = best_cpu = math.inf
    for _ in range(repeats):   # the machine is shared: a frame's least disturbed reading is its time
        start, start_cpu = time.perf_counter(), time.thread_time()
        detection = extractor.extract(bgr)
        best_cpu = min(best_cpu, time.thread_time() - start_cpu)
        best = min(best, time.perf_counter() - start)
    tally.seconds.append(best)
    tally.cpu_seconds.append(best_cpu)
    if detection is None:
        tally.outcomes.append("none")
        return "none"
    truth = spec.encode(frame.agent, frame.obstacles, np.uint8)
    outcome = "exact" if np.array_equal(detection.state, truth) else "wrong"
    tally.outcomes.append(outcome)
    fp = set(detection.obstacles) - set(frame.obstacles)
    fn = set(frame.obstacles) - set(detection.obstacles)
    tally.fp_frames += bool(fp)
    tally.fn_frames += bool(fn)
    tally.fp_cells += len(fp)
    tally.fn_cells += len(fn)
    right = tuple(detection.cell) == tuple(frame.agent)
    tally.cell_right += right
    x, y, heading = frame.pose
    if min(x - math.floor(x), math.ceil(x) - x, y - math.floor(y), math.ceil(y) - y) >= INSIDE_CELLS:
        tally.inside_found += 1
        tally.inside_right += right
    tally.position.append(math.hypot(detection.pose.x - x, detection.pose.y - y))
    tally.heading.append(math.degrees(angle_error(detection.pose.heading, heading)))
    return outcome


def run(conditions: list[str], frames: int, seed: int, repeats: int = 3) -> dict:
    spec = GridSpec.from_config()
    results = {}
    for index, name in enumerate(conditions):
        scenes = WebcamScenes(spec, name, seed=seed * 1000 + list(CONDITIONS).index(name))
        tallies = {v: Tally() for v in VARIANTS}
        new_wrong = 0     # frames wrong now that were not wrong before
        started = time.perf_counter()
        clicks = np.random.default_rng([seed, list(CONDITIONS).index(name)])   # the "clicked" variant's errors
        for _ in range(frames):
            frame = scenes.draw()
            corners = frame.corners.ravel().tolist()
            info = CameraInfo.from_mapping(frame.camera_info, "the frame's camera")
            clicked = (frame.corners.ravel() + clicks.normal(0.0, CLICK_SD_PX, 8)).tolist()
            measured = max(0.0, frame.plate_height_m + clicks.normal(0.0, HEIGHT_SD_M))
            outcome = {}
            for variant, overrides in VARIANTS.items():
                config = PerceptionConfig.from_yaml(image_width=frame.rgb.shape[1], image_height=frame.rgb.shape[0],
                                                    arena_corners=clicked if variant == "clicked" else corners,
                                                    marker_height_m=measured if variant == "clicked"
                                                    else frame.plate_height_m, **overrides)
                extractor = GridExtractor(config, spec, camera_info=info if variant in CALIBRATED else None)
                outcome[variant] = read(tallies[variant], extractor, frame, spec, repeats)
            new_wrong += outcome["now"] == "wrong" and outcome["before"] != "wrong"
        results[name] = (tallies, new_wrong)
        t = tallies["now"]
        c, k = tallies["calibrated"], tallies["clicked"]
        print(f"{name:20s} {frames} frames in {time.perf_counter() - started:.0f} s: exact {t.count('exact')}, "
              f"wrong {t.count('wrong')}, no state {t.count('none')} (before: exact {tallies['before'].count('exact')}"
              f", wrong {tallies['before'].count('wrong')}, no state {tallies['before'].count('none')}); "
              f"new wrong {new_wrong}; calibrated: exact {c.count('exact')}, wrong {c.count('wrong')}, no state "
              f"{c.count('none')}, position p95 {pct(c.position, 95):.3f}; clicked: exact {k.count('exact')}, wrong "
              f"{k.count('wrong')}, no state {k.count('none')}, position p95 {pct(k.position, 95):.3f}", flush=True)
    return results


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown processor"


def pct(values, q) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def report(results: dict, frames: int, command: str, load: float) -> str:
    machine = (f"{platform.machine()}, {cpu_name()}, {os.cpu_count()} logical CPUs, {platform.system()} "
               f"{platform.release()}, Python {platform.python_version()}, OpenCV {cv2.__version__}")
    lines = ["# Perception under webcam conditions", "",
             "What `GridExtractor` (gridnav_perception) reads from 3-D webcam views of the arena, held against the "
             "truth. Written by `bench/perception_robustness.py` (`make bench`); the method is in its docstring and "
             "docs/perception.md. Each condition's frames are seeded layouts of the hardest scenario (1-8 "
             "obstacles), rendered at 640x512 by `gridnav_sim.scene` and passed through the camera model "
             "(`gridnav_sim.physical.webcam`); perception is given the four floor corners as a user clicks them.",
             "",
             "| | |", "|---|---|",
             f"| command | `{command}` |",
             f"| machine | {machine} |",
             f"| load average (1 min) at start | {load:.2f} (a shared machine: frame times are noisy) |",
             f"| date | {datetime.datetime.now().astimezone().isoformat(timespec='seconds')} |",
             f"| frames | {frames} per condition |",
             "", "## Conditions", "", "| condition | settings |", "|---|---|"]
    lines += [f"| {name} | {CONDITIONS[name]} |" for name in results]
    lines += ["", "## Today's perception (config/perception.yaml)", "",
              "Exact, wrong and no state: % of frames [95% interval]. Obstacle FP/FN: % of frames with a state "
              "that have an obstacle bit too many / too few. Agent cell: % of frames with a state whose agent "
              "cell is the true one. Position (cells) and heading (degrees) errors over frames with a state. "
              "Frame time: `extract()` on one thread (best of the frame's readings), p95 over frames.", "",
              "| condition | exact % | wrong % | no state % | obstacle FP % | obstacle FN % | agent cell % | "
              "position median / p95 | heading median / p95 | frame ms p95 |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for name, (tallies, _) in results.items():
        t, n = tallies["now"], frames
        found = max(t.found, 1)
        lines.append(
            f"| {name} | {rate(t.count('exact'), n)} | {rate(t.count('wrong'), n)} | {rate(t.count('none'), n)} | "
            f"{100 * t.fp_frames / found:.1f} | {100 * t.fn_frames / found:.1f} | {100 * t.cell_right / found:.1f} | "
            f"{pct(t.position, 50):.3f} / {pct(t.position, 95):.3f} | {pct(t.heading, 50):.1f} / "
            f"{pct(t.heading, 95):.1f} | {1000 * pct(t.seconds, 95):.2f} |")
    lines += ["", "## Before and after the margin search and the pair choice", "",
              "`before`: the same perception with `robot_search_margin_cells: 0` and `marker_candidates: 1` (the "
              "arena only, the largest red and blue blobs), on the same frames in the same run. *New wrong*: frames "
              "wrong now that were not wrong before.", "",
              "| condition | exact % before → now | wrong % before → now | no state % before → now | new wrong | "
              "frame ms median before → now | frame ms p95 before → now |",
              "|---|---|---|---|---|---|---|"]
    for name, (tallies, new_wrong) in results.items():
        b, t, n = tallies["before"], tallies["now"], frames
        lines.append(
            f"| {name} | {100 * b.count('exact') / n:.1f} → {100 * t.count('exact') / n:.1f} | "
            f"{100 * b.count('wrong') / n:.1f} → {100 * t.count('wrong') / n:.1f} | "
            f"{100 * b.count('none') / n:.1f} → {100 * t.count('none') / n:.1f} | {new_wrong} | "
            f"{1000 * pct(b.seconds, 50):.2f} → {1000 * pct(t.seconds, 50):.2f} | "
            f"{1000 * pct(b.seconds, 95):.2f} → {1000 * pct(t.seconds, 95):.2f} |")
    lines += calibrated_section(results, frames)
    lines += ["", "## Goals", ""]
    goals = []
    if "robot at the border" in results:
        tallies, new_wrong = results["robot at the border"]
        k = tallies["now"].count("none")
        met = k / frames <= 0.01 and new_wrong == 0
        goals.append(f"- **The arena's edge** (robot at the border: no state at most 1%, no new wrong states): "
                     f"no state {rate(k, frames)}%, {new_wrong} new wrong states: **{'met' if met else 'not met'}**.")
    if "look-alikes" in results:
        tallies, _ = results["look-alikes"]
        k, w = tallies["now"].count("none"), tallies["now"].count("wrong")
        met = k / frames <= 0.01 and w == 0
        goals.append(f"- **Look-alike colours** (no state at most 1%, no wrong state): no state {rate(k, frames)}%, "
                     f"{w} wrong states: **{'met' if met else 'not met'}**.")
    goals += geometry_goals(results)
    lines += goals or ["(the goals' conditions were not run)"]
    return "\n".join(lines) + "\n"


def inside_rate(t: Tally) -> str:
    return f"{100 * t.inside_right / t.inside_found:.1f}" if t.inside_found else "-"


def calibrated_section(results: dict, frames: int) -> list[str]:
    """The calibrated perceptions' tables, and what calibration changed (issue 20: camera geometry)."""
    lines = ["", "## Calibrated: the lens and the marker's height", "",
             "`calibrated`: the same perception given the camera's camera_info (K and D, what "
             "`python -m gridnav_perception.calibrate_lens` gives for a lens; here the renderer's own) and "
             "`marker_height_m: 0.10` (the plate's height): the camera's pose solved from the four corners "
             "(`cv2.solvePnP`), the canonical images sampled through the lens, the markers' centroids undistorted "
             "(`cv2.undistortPoints`) onto the plate's plane and the pose put on the floor under it "
             "(docs/perception.md, \"Camera geometry\"). `clicked`: the same, with the corners as a user clicks "
             f"them, each coordinate off by a normal error of {CLICK_SD_PX:g} px sd, and the plate's height measured "
             f"{1000 * HEIGHT_SD_M:g} mm (sd) off, drawn anew for every frame. Columns as above; *agent cell >= "
             "0.15*: over the frames with a state whose robot stands at least 0.15 cell inside its cell (in every "
             "condition but robot anywhere and robot at the border that is all of them: the robot is placed 0.2-0.8 "
             "of its cell)."]
    for variant in CALIBRATED:
        lines += ["", f"`{variant}`:", "",
                  "| condition | exact % | wrong % | no state % | obstacle FP % | obstacle FN % | agent cell % | "
                  "agent cell >= 0.15 % | position median / p95 | heading median / p95 | frame ms p95 |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, (tallies, _) in results.items():
            t, n = tallies[variant], frames
            found = max(t.found, 1)
            lines.append(
                f"| {name} | {rate(t.count('exact'), n)} | {rate(t.count('wrong'), n)} | {rate(t.count('none'), n)} | "
                f"{100 * t.fp_frames / found:.1f} | {100 * t.fn_frames / found:.1f} | "
                f"{100 * t.cell_right / found:.1f} | {inside_rate(t)} | {pct(t.position, 50):.3f} / "
                f"{pct(t.position, 95):.3f} | {pct(t.heading, 50):.1f} / {pct(t.heading, 95):.1f} | "
                f"{1000 * pct(t.seconds, 95):.2f} |")
    lines += ["", "Uncalibrated (the first table) against calibrated, on the same frames in the same run: frame times "
              "are comparable within this table only (the machine is shared; the ratio is what to read). *Frame "
              "ms*: wall-clock time of `extract()`, best of the frame's readings, as above; *CPU ms*: the "
              "thread's CPU time of the same readings (best of them), which leaves out the time the reading "
              "waited for a core the machine's other work held.", "",
              "| condition | wrong % | agent cell % | agent cell >= 0.15 % | position median | position p95 | "
              "frame ms median | frame ms p95 | CPU ms median | CPU ms p95 | CPU p95 ratio |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, (tallies, _) in results.items():
        u, c, n = tallies["now"], tallies["calibrated"], frames
        lines.append(
            f"| {name} | {100 * u.count('wrong') / n:.1f} → {100 * c.count('wrong') / n:.1f} | "
            f"{100 * u.cell_right / max(u.found, 1):.1f} → {100 * c.cell_right / max(c.found, 1):.1f} | "
            f"{inside_rate(u)} → {inside_rate(c)} | {pct(u.position, 50):.3f} → {pct(c.position, 50):.3f} | "
            f"{pct(u.position, 95):.3f} → {pct(c.position, 95):.3f} | "
            f"{1000 * pct(u.seconds, 50):.2f} → {1000 * pct(c.seconds, 50):.2f} | "
            f"{1000 * pct(u.seconds, 95):.2f} → {1000 * pct(c.seconds, 95):.2f} | "
            f"{1000 * pct(u.cpu_seconds, 50):.2f} → {1000 * pct(c.cpu_seconds, 50):.2f} | "
            f"{1000 * pct(u.cpu_seconds, 95):.2f} → {1000 * pct(c.cpu_seconds, 95):.2f} | "
            f"{pct(c.cpu_seconds, 95) / pct(u.cpu_seconds, 95):.2f} |")
    return lines


def geometry_goals(results: dict) -> list[str]:
    """Issue 20's figures, on the calibrated perceptions' tilt and barrel rows (met: the point estimate)."""
    goals = []
    rows = [name for name in ("tilt", "barrel") if name in results]
    if not rows:
        return goals

    def verdict(ok: bool) -> str:
        return "**met**" if ok else "**not met**"

    for variant in CALIBRATED:
        parts, ok = [], True
        for name in rows:
            c = results[name][0][variant]
            median, p95 = pct(c.position, 50), pct(c.position, 95)
            ok &= median <= 0.03 and p95 <= 0.06
            parts.append(f"{name} {median:.3f} / {p95:.3f}")
        goals.append(f"- **Position, `{variant}`** (tilt and barrel: median at most 0.03 cell, p95 at most 0.06): "
                     f"{'; '.join(parts)}: {verdict(ok)}.")
        parts, ok = [], True
        for name in rows + [n for n in ("robot anywhere",) if n in results]:
            c = results[name][0][variant]
            share = 100 * c.inside_right / c.inside_found if c.inside_found else math.nan
            ok &= share >= 99.0
            parts.append(f"{name} {share:.1f}% of {c.inside_found} (every frame with a state, the robot anywhere "
                         f"in its cell: {100 * c.cell_right / max(c.found, 1):.1f}% of {c.found})")
        goals.append(f"- **Agent cell, `{variant}`** (right in at least 99% of the frames whose robot is at least "
                     f"0.15 cell inside its cell; the figure for a robot anywhere in its cell beside it): "
                     f"{'; '.join(parts)}: {verdict(ok)}.")
        if "barrel" in results:
            c = results["barrel"][0][variant]
            wrong = c.found - c.cell_right
            goals.append(f"- **No wrong agent cell under strong barrel distortion, `{variant}`**: {wrong} of "
                         f"{c.found} frames with a state: {verdict(wrong == 0)}.")
    parts, wall_ok, cpu_ok = [], True, True
    for name in rows:
        u, c = results[name][0]["now"], results[name][0]["calibrated"]
        wall_ok &= 1000 * pct(c.seconds, 95) <= 1.5
        cpu_ok &= 1000 * pct(c.cpu_seconds, 95) <= 1.5
        parts.append(f"{name} {1000 * pct(c.seconds, 95):.2f} ms wall, {1000 * pct(c.cpu_seconds, 95):.2f} ms CPU "
                     f"(uncalibrated {1000 * pct(u.seconds, 95):.2f} and {1000 * pct(u.cpu_seconds, 95):.2f} in the "
                     f"same run)")
    goals.append(f"- **Frame time, calibrated** (p95 at most 1.5 ms at 640x512, on this shared machine): "
                 f"{'; '.join(parts)}: {verdict(wall_ok)} on the wall clock, {verdict(cpu_ok)} in CPU time.")
    return goals


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=400, help="frames (layouts) per condition")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3, help="readings of each frame; the fastest is its time")
    parser.add_argument("--conditions", default=",".join(CONDITIONS),
                        help="comma-separated conditions (default: all): " + ", ".join(CONDITIONS))
    parser.add_argument("--out", default=str(ROOT / "docs" / "results" / "perception.md"),
                        help="markdown file to write ('-' for none)")
    args = parser.parse_args(argv)
    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown or args.frames < 1:
        parser.error(f"unknown conditions {unknown}; expected some of {', '.join(CONDITIONS)}" if unknown
                     else "--frames must be at least 1")
    cv2.setNumThreads(1)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    results = run(conditions, args.frames, args.seed, max(1, args.repeats))
    command = "python bench/perception_robustness.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = report(results, args.frames, command.strip(), load)
    if args.out != "-":
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
        print(f"wrote {out}")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
