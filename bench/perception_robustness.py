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

Two perceptions read every frame: today's defaults (``config/perception.yaml``)
and the one before the margin search and the pair choice
(``robot_search_margin_cells: 0``, ``marker_candidates: 1``), so the table
says what they changed, and their frame times are measured in the same run on
the same frames (OpenCV on one thread; rendering is not timed).

A third reads them with colour thresholds from ``calibrate`` (``python -m
gridnav_perception.calibrate FRAME.png --corners ... --robot R,C --obstacles
... --write FILE``) run on one frame of another layout of the same condition
(its own seeds; the first frame drawn with at least ``CALIBRATION_OBSTACLES``
obstacles, as a user asked to place a few would): every frame of the condition
is read with the file's thresholds and its own corners. For glare, a fourth
adds to that frame the first one whose spot lies on the robot (within half a
cell of it), as docs/perception.md asks of a user whose arena has a bright
spot: the thresholds from both (``colour_calibration.estimate``).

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

from gridnav_core import config as _config
from gridnav_core.gridworld import GridSpec
from gridnav_perception import calibrate, colour_calibration
from gridnav_perception.colour_margins import colour_margins, marginal
from gridnav_perception.extractor import GridExtractor
from gridnav_perception.settings import NODE_NAME, PARAMETERS_FILE, PerceptionConfig
from gridnav_sim.physical.webcam import CONDITIONS, WebcamScenes

ROOT = Path(__file__).resolve().parents[1]
BEFORE = {"robot_search_margin_cells": 0.0, "marker_candidates": 1}   # perception before this benchmark's issue
VARIANTS = {"now": {}, "before": BEFORE}


@dataclass
class Tally:
    """What one perception made of one condition's frames."""

    outcomes: list = field(default_factory=list)      # "exact" | "wrong" | "none", per frame
    fp_frames: int = 0          # frames with a state that has an obstacle bit where there is none
    fn_frames: int = 0          # ... that misses an obstacle
    fp_cells: int = 0
    fn_cells: int = 0
    cell_right: int = 0         # frames with a state whose agent cell is the true one
    position: list = field(default_factory=list)     # cells, frames with a state
    heading: list = field(default_factory=list)      # degrees, frames with a state
    seconds: list = field(default_factory=list)      # extract() time, every frame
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
    best = math.inf
    for _ in range(repeats):   # the machine is shared: a frame's least disturbed reading is its time
        start = time.perf_counter()
        detection = extractor.extract(bgr)
        best = min(best, time.perf_counter() - start)
    tally.seconds.append(best)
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
    tally.cell_right += tuple(detection.cell) == tuple(frame.agent)
    x, y, heading = frame.pose
    tally.position.append(math.hypot(detection.pose.x - x, detection.pose.y - y))
    tally.heading.append(math.degrees(angle_error(detection.pose.heading, heading)))
    return outcome


# ---------------------------------------------- colour thresholds from calibrate (part 3)
CALIBRATION_OBSTACLES = 4     # the calibration frame shows at least this many obstacles
CALIBRATION_SEED = 7919       # calibration frames come from seeds of their own: other layouts than the frames read
CALIBRATED = "calibrated"
CHECKED = ("now", "calibrated")       # the variants whose frames the colour check (perception's diagnostics) looks at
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


def calibrations(spec: GridSpec, name: str, seed: int, workdir: Path) -> dict[str, Calibrated]:
    """The calibrated variants of a condition: calibrate on one frame of another layout (and, for glare, that
    frame and one with the spot on the robot)."""
    scenes = WebcamScenes(spec, name, seed=CALIBRATION_SEED + seed * 1000 + list(CONDITIONS).index(name))
    drawn = [scenes.draw()]
    while len(drawn[-1].obstacles) < CALIBRATION_OBSTACLES:
        drawn.append(scenes.draw())
    frame = drawn[-1]
    png, settings = workdir / f"{name.replace(' ', '_')}.png", workdir / f"{name.replace(' ', '_')}.yaml"
    cv2.imwrite(str(png), frame.bgr)   # png: the frame exactly as the camera model gave it
    argv = [str(png), "--corners", ",".join(f"{v:.2f}" for v in frame.corners.ravel()),
            "--robot", f"{frame.agent[0]},{frame.agent[1]}",
            "--obstacles", " ".join(f"{r},{c}" for r, c in frame.obstacles), "--write", str(settings)]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = calibrate.main(argv)
    what = (f"frame {len(drawn)} of seed {CALIBRATION_SEED} + {seed * 1000 + list(CONDITIONS).index(name)}: "
            f"{len(frame.obstacles)} obstacles, robot in {frame.agent}")
    notes = [line[len("note: "):] for line in out.getvalue().splitlines() if line.startswith("note: ")]
    if status not in (0, 1):
        return {CALIBRATED: Calibrated({}, what, refused=err.getvalue().strip().splitlines()[-1])}
    if status == 1:
        notes.append("the calibration frame itself was not read as its layout with these thresholds")
    result = {CALIBRATED: Calibrated({k: v for k, v in calibrate.read_settings(settings).items() if k in COLOUR_KEYS},
                                     what, notes=notes)}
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
        for _ in range(frames):
            frame = scenes.draw()
            corners = frame.corners.ravel().tolist()
            outcome = {}
            for variant, overrides in variants.items():
                config = PerceptionConfig.from_yaml(image_width=frame.rgb.shape[1], image_height=frame.rgb.shape[0],
                                                    arena_corners=corners, **overrides)
                extractor = GridExtractor(config, spec)
                outcome[variant] = read(tallies[variant], extractor, frame, spec,
                                        repeats if variant in VARIANTS else 1)   # only today's and before's are timed
                if variant in CHECKED:
                    colour_check(tallies[variant], extractor, frame)
            new_wrong += outcome["now"] == "wrong" and outcome["before"] != "wrong"
        results[name] = (tallies, new_wrong)
        t = tallies["now"]
        print(f"{name:20s} {frames} frames in {time.perf_counter() - started:.0f} s: exact {t.count('exact')}, "
              f"wrong {t.count('wrong')}, no state {t.count('none')} (before: exact {tallies['before'].count('exact')}"
              f", wrong {tallies['before'].count('wrong')}, no state {tallies['before'].count('none')}); "
              f"new wrong {new_wrong}", flush=True)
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
    lines += calibration_section(results, frames)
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
    goals += calibration_goals(results, frames)
    lines += goals or ["(the goals' conditions were not run)"]
    return "\n".join(lines) + "\n"


def calibration_section(results: dict, frames: int) -> list[str]:
    """The calibrated columns: each condition read with thresholds from calibrate, beside today's defaults."""
    rows = [(name, variant, tallies["now"], tallies[variant]) for name, (tallies, _) in results.items()
            for variant in (CALIBRATED, CALIBRATED_LIT) if variant in tallies]
    if not rows:
        return []
    lines = ["", "## Colour thresholds from calibrate", "",
             f"`calibrated`: every frame of the condition read with the colour thresholds (obstacle green, red and "
             f"blue marker, body check) that `python -m gridnav_perception.calibrate FRAME.png --corners ... --robot "
             f"R,C --obstacles ... --write FILE` wrote from one frame of another layout of the same condition (seeds "
             f"of their own; the first frame drawn with at least {CALIBRATION_OBSTACLES} obstacles); `default`: "
             f"config/perception.yaml, the table above. `{CALIBRATED_LIT}` (glare): the thresholds from that frame and "
             f"the first one whose glare spot lies within half a cell of the robot, together "
             f"(`colour_calibration.estimate`). Same frames, same run; % of frames [95% interval].", "",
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
    rows = [(name, tallies[CALIBRATED]) for name, (tallies, _) in results.items() if CALIBRATED in tallies]
    if not rows:
        return goals
    over = [f"{name} {100 * t.count('wrong') / frames:.1f}%" for name, t in rows
            if t.calibration.refused or t.count("wrong") / frames > 0.01]
    goals.append(f"- **Colour calibration, wrong states** (calibrated on one frame: at most 1% in every condition): "
                 f"**{'met' if not over else 'not met'}**" + (f"; over 1%: {', '.join(over)}" if over else "") + ".")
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
