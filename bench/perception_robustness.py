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

Four perceptions read every frame with the default colour thresholds:
today's defaults (``config/perception.yaml``: uncalibrated, no
camera_info_file); the same with the camera geometry (``geometry``: the
camera's K and D, as a lens calibration gives them, here the renderer's own,
and ``marker_height_m`` the plate's 0.10 m: gridnav_perception.geometry);
the geometry with the corners clicked and the height measured a little off
(``clicked``: ``CLICK_SD_PX``, ``HEIGHT_SD_M``); and the one before the
margin search and the pair choice (``robot_search_margin_cells: 0``,
``marker_candidates: 1``), so the tables say what each changed. Frame times
are measured in the same run on the same frames, one perception after the
other for each frame (OpenCV on one thread; rendering is not timed), as
wall-clock time and as the thread's CPU time (which leaves out waiting for a
core on a shared machine). The agent cell is also counted over the frames
whose robot stands at least 0.15 cell inside its cell (its centre that far
from every edge of it).

Colour-calibrated perceptions read them with colour thresholds from
``calibrate`` (``python -m gridnav_perception.calibrate FRAME.png --corners
... --robot R,C --obstacles ... --write FILE``) run on one frame of another
layout of the same condition (its own seeds; the first frame drawn with at
least ``CALIBRATION_OBSTACLES`` obstacles, as a user asked to place a few
would): every frame of the condition is read with the file's thresholds and
its own corners (``calibrated``). For glare, another adds to that frame the
first one whose spot lies on the robot (within half a cell of it), as
docs/perception.md asks of a user whose arena has a bright spot: the
thresholds from both (``colour_calibration.estimate``). ``both``: the colour
thresholds from calibrate run with the calibration frame's camera_info
(``--set camera_info_file=... --set marker_height_m=...``), every frame read
with them and with the ``clicked`` geometry: a setup calibrated all through.

Writes docs/results/perception.md (or ``--out``; ``-`` for none): the table,
the command and the machine. Intervals are Wilson 95% score intervals; a goal
counts as met on the point estimate.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import io
import math
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from gridnav_core import camera_info as _camera_info, config as _config
from gridnav_core.camera_info import CameraInfo
from gridnav_core.gridworld import GridSpec
from gridnav_perception import calibrate, colour_calibration
from gridnav_perception.colour_margins import colour_margins, marginal
from gridnav_perception.extractor import GridExtractor
from gridnav_perception.settings import NODE_NAME, PARAMETERS_FILE, PerceptionConfig
from gridnav_sim.physical.webcam import CONDITIONS, WebcamScenes

ROOT = Path(__file__).resolve().parents[1]
BEFORE = {"robot_search_margin_cells": 0.0, "marker_candidates": 1}   # perception before this benchmark's issue
VARIANTS = {"now": {}, "before": BEFORE, "geometry": {}, "clicked": {}}   # the default colour thresholds
GEOMETRY = ("geometry", "clicked")       # the variants with the default colours given the frame's camera_info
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
    calibration: "Calibrated | None" = None          # the calibrated variants: where their thresholds came from
    warned: list = field(default_factory=list)       # per frame checked: the colour check (diagnostics) warned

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



# ---------------------------------------------- colour thresholds from calibrate (part 3)
CALIBRATION_OBSTACLES = 4     # the calibration frame shows at least this many obstacles
CALIBRATION_SEED = 7919       # calibration frames come from seeds of their own: other layouts than the frames read
CALIBRATED = "calibrated"
BOTH = "both"                         # colour thresholds calibrated through the camera geometry, read with "clicked"'s
CHECKED = ("now", CALIBRATED, BOTH)   # the variants whose frames the colour check (perception's diagnostics) looks at
CALIBRATED_LIT = "calibrated, + spot on robot"   # glare: the thresholds from that frame and one lit on the robot
COLOUR_KEYS = ("obstacle_hue", "obstacle_min_saturation", "obstacle_min_value", "obstacle_min_fraction",
               "front_marker_hue", "front_marker_min_saturation", "front_marker_min_value", "rear_marker_hue",
               "rear_marker_min_saturation", "rear_marker_min_value", "body_max_value_ratio", "body_min_fraction")


NODE_DEFAULTS = _config.ros_parameters(PARAMETERS_FILE, NODE_NAME)


@dataclass
class Calibrated:
    """Thresholds from calibrate for one condition, or why there are none."""

    overrides: dict
    frames: str                  # which frames they come from
    refused: str | None = None
    notes: list = field(default_factory=list)


def _glare_on_robot(frame, spec: GridSpec) -> bool:
    """The frame's glare spot lies within half a cell of the robot (the floor homography of its corners)."""
    effects = frame.settings["effects"]
    if not effects.glare_peak:
        return False
    cells = np.array([[0, 0], [spec.cols, 0], [spec.cols, spec.rows], [0, spec.rows]], np.float32)
    to_cells = cv2.getPerspectiveTransform(frame.corners.astype(np.float32), cells)
    gx, gy = cv2.perspectiveTransform(np.array([[effects.glare_uv]], np.float32), to_cells)[0, 0]
    return math.hypot(gx - frame.pose[0], gy - frame.pose[1]) <= 0.5


def _calibrate(png: Path, frame, what: str, settings: Path, extra: list[str]) -> Calibrated:
    """Run calibrate (its command line, as a user would) on one frame of a known layout: its colour thresholds."""
    argv = [str(png), "--corners", ",".join(f"{v:.2f}" for v in frame.corners.ravel()),
            "--robot", f"{frame.agent[0]},{frame.agent[1]}",
            "--obstacles", " ".join(f"{r},{c}" for r, c in frame.obstacles), "--write", str(settings), *extra]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = calibrate.main(argv)
    notes = [line[len("note: "):] for line in out.getvalue().splitlines() if line.startswith("note: ")]
    if status not in (0, 1):
        return Calibrated({}, what, refused=err.getvalue().strip().splitlines()[-1])
    if status == 1:
        notes.append("the calibration frame itself was not read as its layout with these thresholds")
    return Calibrated({k: v for k, v in calibrate.read_settings(settings).items() if k in COLOUR_KEYS}, what,
                      notes=notes)


def calibrations(spec: GridSpec, name: str, seed: int, workdir: Path) -> dict[str, Calibrated]:
    """The colour-calibrated variants of a condition: calibrate on one frame of another layout (and, for glare,
    that frame and one with the spot on the robot; and that frame again through its camera geometry)."""
    scenes = WebcamScenes(spec, name, seed=CALIBRATION_SEED + seed * 1000 + list(CONDITIONS).index(name))
    drawn = [scenes.draw()]
    while len(drawn[-1].obstacles) < CALIBRATION_OBSTACLES:
        drawn.append(scenes.draw())
    frame = drawn[-1]
    stem = workdir / name.replace(" ", "_")
    png = stem.with_suffix(".png")
    cv2.imwrite(str(png), frame.bgr)   # png: the frame exactly as the camera model gave it
    what = (f"frame {len(drawn)} of seed {CALIBRATION_SEED} + {seed * 1000 + list(CONDITIONS).index(name)}: "
            f"{len(frame.obstacles)} obstacles, robot in {frame.agent}")
    result = {CALIBRATED: _calibrate(png, frame, what, stem.with_suffix(".yaml"), [])}
    lens = _camera_info.write(workdir / f"{stem.name}_camera_info.yaml",
                              CameraInfo.from_mapping(frame.camera_info, "the calibration frame's camera"))
    result[BOTH] = _calibrate(png, frame, what, workdir / f"{stem.name}_both.yaml",
                              ["--set", f"camera_info_file={lens}", "--set", f"marker_height_m={frame.plate_height_m}"])
    if name == "glare":
        lit = scenes.draw()
        while not _glare_on_robot(lit, spec):
            lit = scenes.draw()
        views = [(GridExtractor(PerceptionConfig.from_yaml(arena_corners=f.corners.ravel().tolist()), spec), f.bgr,
                  f.agent, f.obstacles) for f in (frame, lit)]
        both = f"{what}; and a frame with the spot on the robot ({len(lit.obstacles)} obstacles)"
        try:
            estimate = colour_calibration.estimate(views)
            result[CALIBRATED_LIT] = Calibrated(estimate.parameters(), both, notes=estimate.notes)
        except colour_calibration.Refused as exc:
            result[CALIBRATED_LIT] = Calibrated({}, both, refused=str(exc))
    return result


def colour_check(tally: Tally, extractor: GridExtractor, frame) -> None:
    """Would perception's /diagnostics warn of a colour near its threshold on this frame (config/perception.yaml's
    colour_margin_distance and colour_margin_share)?"""
    margins = colour_margins(extractor, frame.bgr, extractor.extract(frame.bgr), NODE_DEFAULTS["colour_margin_distance"])
    tally.warned.append(bool(marginal(margins, NODE_DEFAULTS["colour_margin_share"])))


def run(conditions: list[str], frames: int, seed: int, repeats: int = 3) -> dict:
    spec = GridSpec.from_config()
    results = {}
    workdir = Path(tempfile.mkdtemp(prefix="perception_calibrate_"))
    for index, name in enumerate(conditions):
        scenes = WebcamScenes(spec, name, seed=seed * 1000 + list(CONDITIONS).index(name))
        calibrated = calibrations(spec, name, seed, workdir)
        variants = dict(VARIANTS, **{k: c.overrides for k, c in calibrated.items() if c.refused is None})
        tallies = {v: Tally() for v in variants}
        for k, c in calibrated.items():
            tallies.setdefault(k, Tally()).calibration = c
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
            for variant, overrides in variants.items():
                as_clicked = variant in ("clicked", BOTH)
                config = PerceptionConfig.from_yaml(image_width=frame.rgb.shape[1], image_height=frame.rgb.shape[0],
                                                    arena_corners=clicked if as_clicked else corners,
                                                    marker_height_m=measured if as_clicked else frame.plate_height_m,
                                                    **overrides)
                extractor = GridExtractor(config, spec, camera_info=info if variant in GEOMETRY + (BOTH,) else None)
                outcome[variant] = read(tallies[variant], extractor, frame, spec,
                                        repeats if variant in VARIANTS else 1)   # the colour variants are not timed
                if variant in CHECKED:
                    colour_check(tallies[variant], extractor, frame)
            new_wrong += outcome["now"] == "wrong" and outcome["before"] != "wrong"
        results[name] = (tallies, new_wrong)
        t = tallies["now"]
        print(f"{name:20s} {frames} frames in {time.perf_counter() - started:.0f} s: exact {t.count('exact')}, "
              f"wrong {t.count('wrong')}, no state {t.count('none')} (before: exact {tallies['before'].count('exact')}"
              f", wrong {tallies['before'].count('wrong')}, no state {tallies['before'].count('none')}); "
              f"new wrong {new_wrong}", flush=True)
        for k in GEOMETRY:
            t = tallies[k]
            print(f"{'':20s} {k}: exact {t.count('exact')}, wrong {t.count('wrong')}, no state {t.count('none')}, "
                  f"position p95 {pct(t.position, 95):.3f}", flush=True)
        for k, c in calibrated.items():
            t = tallies[k]
            print(f"{'':20s} {k}: " + (f"refused: {c.refused}" if c.refused else
                                        f"exact {t.count('exact')}, wrong {t.count('wrong')}, no state "
                                        f"{t.count('none')}"), flush=True)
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
    lines += geometry_section(results, frames)
    lines += calibration_section(results, frames)
    lines += together_section(results, frames)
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
    goals += calibration_goals(results, frames)
    lines += goals or ["(the goals' conditions were not run)"]
    return "\n".join(lines) + "\n"


def inside_rate(t: Tally) -> str:
    return f"{100 * t.inside_right / t.inside_found:.1f}" if t.inside_found else "-"


def geometry_section(results: dict, frames: int) -> list[str]:
    """The calibrated perceptions' tables, and what calibration changed (issue 20: camera geometry)."""
    lines = ["", "## Camera geometry: the lens and the marker's height", "",
             "`geometry`: the same perception given the camera's camera_info (K and D, what "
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
    for variant in GEOMETRY:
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
    lines += ["", "Uncalibrated (the first table) against `geometry`, on the same frames in the same run: frame times "
              "are comparable within this table only (the machine is shared; the ratio is what to read). *Frame "
              "ms*: wall-clock time of `extract()`, best of the frame's readings, as above; *CPU ms*: the "
              "thread's CPU time of the same readings (best of them), which leaves out the time the reading "
              "waited for a core the machine's other work held.", "",
              "| condition | wrong % | agent cell % | agent cell >= 0.15 % | position median | position p95 | "
              "frame ms median | frame ms p95 | CPU ms median | CPU ms p95 | CPU p95 ratio |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, (tallies, _) in results.items():
        u, c, n = tallies["now"], tallies["geometry"], frames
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

    for variant in GEOMETRY:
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
        u, c = results[name][0]["now"], results[name][0]["geometry"]
        wall_ok &= 1000 * pct(c.seconds, 95) <= 1.5
        cpu_ok &= 1000 * pct(c.cpu_seconds, 95) <= 1.5
        parts.append(f"{name} {1000 * pct(c.seconds, 95):.2f} ms wall, {1000 * pct(c.cpu_seconds, 95):.2f} ms CPU "
                     f"(uncalibrated {1000 * pct(u.seconds, 95):.2f} and {1000 * pct(u.cpu_seconds, 95):.2f} in the "
                     f"same run)")
    goals.append(f"- **Frame time, `geometry`** (p95 at most 1.5 ms at 640x512, on this shared machine): "
                 f"{'; '.join(parts)}: {verdict(wall_ok)} on the wall clock, {verdict(cpu_ok)} in CPU time.")
    return goals


def together_section(results: dict, frames: int) -> list[str]:
    """Default and calibrated geometry and colour side by side: what a setup gets from each calibration."""
    names = (("now", "default"), (CALIBRATED, "colour"), ("clicked", "geometry (clicked)"), (BOTH, "both"))
    lines = ["", "## Geometry and colour, default and calibrated", "",
             "The same frames read four ways: `default` (config/perception.yaml, uncalibrated), `colour` (the colour "
             "thresholds from calibrate, `calibrated` above), `geometry (clicked)` (the camera geometry, corners "
             f"clicked {CLICK_SD_PX:g} px and the height {1000 * HEIGHT_SD_M:g} mm off, `clicked` above) and `both` "
             "(colour thresholds from calibrate run through the calibration frame's camera geometry, read with the "
             "clicked geometry). % of frames; position in cells over the frames with a state.", "",
             "| condition | " + " | ".join(f"wrong % {label}" for _, label in names) + " | "
             + " | ".join(f"no state % {label}" for _, label in names) + " | agent cell >= 0.15 % default → both | "
             "position p95 default → both |",
             "|---|" + "---|" * (2 * len(names) + 2)]
    for name, (tallies, _) in results.items():
        cells = []
        for what in ("wrong", "none"):
            for variant, _ in names:
                t = tallies.get(variant)
                refused = t is None or (t.calibration is not None and t.calibration.refused)
                cells.append("refused" if refused else f"{100 * t.count(what) / frames:.1f}")
        d, b = tallies["now"], tallies.get(BOTH)
        ok = b is not None and b.outcomes
        cells.append(f"{inside_rate(d)} → {inside_rate(b) if ok else '-'}")
        cells.append(f"{pct(d.position, 95):.3f} → {pct(b.position, 95) if ok else math.nan:.3f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def calibration_section(results: dict, frames: int) -> list[str]:
    """The calibrated columns: each condition read with thresholds from calibrate, beside today's defaults."""
    rows = [(name, variant, tallies["now"], tallies[variant]) for name, (tallies, _) in results.items()
            for variant in (CALIBRATED, CALIBRATED_LIT, BOTH) if variant in tallies]
    if not rows:
        return []
    lines = ["", "## Colour thresholds from calibrate", "",
             f"`calibrated`: every frame of the condition read with the colour thresholds (obstacle green, red and "
             f"blue marker, body check) that `python -m gridnav_perception.calibrate FRAME.png --corners ... --robot "
             f"R,C --obstacles ... --write FILE` wrote from one frame of another layout of the same condition (seeds "
             f"of their own; the first frame drawn with at least {CALIBRATION_OBSTACLES} obstacles); `default`: "
             f"config/perception.yaml, the table above. `{CALIBRATED_LIT}` (glare): the thresholds from that frame and "
             f"the first one whose glare spot lies within half a cell of the robot, together "
             f"(`colour_calibration.estimate`). `{BOTH}`: the thresholds from calibrate run with that frame's camera_info "
             f"and marker height, every frame read with them and the `clicked` camera geometry. Same frames, same run; "
             f"% of frames [95% interval].", "",
             "*Colour warns*: % of frames on which perception's colour check (its /diagnostics, with "
             f"colour_margin_distance {NODE_DEFAULTS['colour_margin_distance']:g} and colour_margin_share "
             f"{NODE_DEFAULTS['colour_margin_share']:g}) warns; *wrong warned*: of the wrong states, how many came with "
             "that warning (a wrong state no longer silent).", "",
             "| condition | thresholds | exact % default → calibrated | wrong % default → calibrated | "
             "no state % default → calibrated | obstacle FN % default → calibrated | obstacle FP % default → "
             "calibrated | colour warns % default → calibrated | wrong warned default, calibrated |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, variant, d, c in rows:
        if c.calibration and c.calibration.refused:
            lines.append(f"| {name} | {variant} | refused: {c.calibration.refused} | | | | | | |")
            continue
        fd, fc = max(d.found, 1), max(c.found, 1)
        lines.append(
            f"| {name} | {variant} | {100 * d.count('exact') / frames:.1f} → {rate(c.count('exact'), frames)} | "
            f"{100 * d.count('wrong') / frames:.1f} → {rate(c.count('wrong'), frames)} | "
            f"{100 * d.count('none') / frames:.1f} → {rate(c.count('none'), frames)} | "
            f"{100 * d.fn_frames / fd:.1f} → {100 * c.fn_frames / fc:.1f} | "
            f"{100 * d.fp_frames / fd:.1f} → {100 * c.fp_frames / fc:.1f} | "
            f"{warn_rate(d)} → {warn_rate(c)} | {wrong_warned(d)}, {wrong_warned(c)} |")
    lines += ["", "The thresholds calibrate estimated (hue range, least saturation, least value; obstacles: "
              "`obstacle_min_fraction` too; body: `body_max_value_ratio` / `body_min_fraction`), and the frames "
              "they come from:", "",
              "| condition | thresholds | obstacle green | red marker | blue marker | body | from | notes |",
              "|---|---|---|---|---|---|---|---|"]
    for name, variant, _, c in rows:
        info = c.calibration
        if info is None or info.refused:
            continue
        o = info.overrides

        def box(prefix):
            if f"{prefix}_hue" not in o:
                return "(kept)"
            text = f"{o[f'{prefix}_hue']}, {o[f'{prefix}_min_saturation']}, {o[f'{prefix}_min_value']}"
            return text + (f"; cell {o['obstacle_min_fraction']}" if prefix == "obstacle" else "")
        lines.append(f"| {name} | {variant} | {box('obstacle')} | {box('front_marker')} | {box('rear_marker')} | "
                     f"{o['body_max_value_ratio']} / {o['body_min_fraction']} | {info.frames} | "
                     f"{'; '.join(info.notes) or ''} |")
    return lines


def warn_rate(t: Tally) -> str:
    return f"{100 * sum(t.warned) / len(t.warned):.1f}" if t.warned else "-"


def wrong_warned(t: Tally) -> str:
    if not t.warned:
        return "-"
    wrong = [w for o, w in zip(t.outcomes, t.warned) if o == "wrong"]
    return f"{sum(wrong)} of {len(wrong)}"


def calibration_goals(results: dict, frames: int) -> list[str]:
    """Part 3's goals on the calibrated thresholds: wrong states at most 1% in every condition, no state at most
    5% of the glare frames."""
    goals = []
    for variant in (CALIBRATED, BOTH):
        rows = [(name, tallies[variant]) for name, (tallies, _) in results.items() if variant in tallies]
        if not rows:
            continue
        over = [f"{name} {100 * t.count('wrong') / frames:.1f}%" if not t.calibration.refused else f"{name} refused"
                for name, t in rows if t.calibration.refused or t.count("wrong") / frames > 0.01]
        goals.append(f"- **Colour calibration, wrong states, `{variant}`** (calibrated on one frame: at most 1% in "
                     f"every condition): **{'met' if not over else 'not met'}**"
                     + (f"; over 1%: {', '.join(over)}" if over else "") + ".")
    for name, (tallies, _) in results.items():
        if name != "glare":
            continue
        for variant in (CALIBRATED, CALIBRATED_LIT):
            if variant in tallies and not tallies[variant].calibration.refused:
                k = tallies[variant].count("none")
                goals.append(f"- **Glare, no state** ({variant}: at most 5%): {rate(k, frames)}%: "
                             f"**{'met' if k / frames <= 0.05 else 'not met'}**.")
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
