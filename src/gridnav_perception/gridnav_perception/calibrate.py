"""Check a camera picture against the perception calibration and thresholds, or estimate the colour thresholds.

    python -m gridnav_perception.calibrate IMAGE [IMAGE ...] [--corners X0,Y0,X1,Y1,X2,Y2,X3,Y3]
                                                 [--out ANNOTATED.png] [--canonical TOPDOWN.png]
                                                 [--set NAME=VALUE ...]
                                                 [--robot ROW,COL [--obstacles "R,C R,C ..."] [--write PARAMS.yaml]]

Reads IMAGE (any format OpenCV reads) with the defaults of
``config/perception.yaml``, or with the arena corners given here (pixels,
top-left, top-right, bottom-right, bottom-left; the frame size is then taken
from the image). Prints the robot's pose and cell, the obstacle cells, each
cell's share of obstacle green (so a threshold can be set between the free and
the occupied cells), and the YAML lines of the calibration. ``--out`` writes
the picture with the grid as the calibration sees it, the obstacle cells and
the robot's heading drawn on it; ``--canonical`` writes the top-down image
the extractor segments. ``--set`` tries another value of any parameter.

With ``--robot`` (the cell the robot stands in) and ``--obstacles`` (the cells
that hold obstacles), the pictures show a known layout, and the command
estimates the colour thresholds from them
(:mod:`gridnav_perception.colour_calibration`): obstacle green, the red and the
blue marker and the body check, each between the classes, with the margin on
each side printed; then reads every picture with them and says whether it
reads the layout. ``--write`` puts them, with the image size and the corners,
into a parameter file perception reads (``--ros-args --params-file``); a file
that exists keeps its other values. Several pictures (the same layout, other
light) give thresholds that fit them all.

Exit status: 0 robot found (estimating: the thresholds read every picture as
the layout says), 1 robot not found (estimating: a picture read otherwise),
2 bad input, 3 thresholds refused (two classes overlap; the reason is printed).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import cv2
import numpy as np
import yaml

from gridnav_core import config as _config

from . import colour_calibration
from .drawing import annotate
from .extractor import GridExtractor
from .settings import DESCRIPTIONS, NODE_NAME, PARAMETERS_FILE, PerceptionConfig


def parse_corners(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(" ", "").split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"corners must be 8 comma-separated numbers, got {text!r}") from None
    if len(values) != 8:
        raise argparse.ArgumentTypeError(f"corners must be 8 numbers (4 x,y pairs), got {len(values)}")
    return values


def parse_setting(text: str) -> tuple[str, object]:
    name, sep, value = text.partition("=")
    if not sep or name not in DESCRIPTIONS:
        raise argparse.ArgumentTypeError(f"--set takes NAME=VALUE with NAME one of {', '.join(sorted(DESCRIPTIONS))}; "
                                         f"got {text!r}")
    return name, yaml.safe_load(value)  # YAML: 0.4, 12, [40, 85] as in the parameter file


def fraction_table(fractions: np.ndarray, obstacles: set[tuple[int, int]]) -> str:
    """Percent of obstacle green per cell; '*' marks the cells given the obstacle bit."""
    rows, cols = fractions.shape
    lines = ["      " + "".join(f"{c:>5} " for c in range(cols))]
    for r in range(rows):
        cells = "".join(f"{100 * fractions[r, c]:>5.0f}{'*' if (r, c) in obstacles else ' '}" for c in range(cols))
        lines.append(f"row {r:>2}{cells}")
    return "\n".join(lines)


def parse_cell(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*,\s*(\d+)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"a cell is ROW,COL (two whole numbers), got {text!r}")
    return int(match.group(1)), int(match.group(2))


def parse_cells(text: str) -> list[tuple[int, int]]:
    """'2,2 3,5' (or '2,2;3,5'): cells; 'none' or '': no cell."""
    if text.strip().lower() in ("", "none"):
        return []
    return [parse_cell(part) for part in re.split(r"[;\s]+(?=\d)", text.strip()) if part.strip()]


def write_settings(path: str | Path, values: dict, sources: list[str]) -> Path:
    """Put ``values`` into the ROS 2 parameter file ``path`` for perception (its other values stay)."""
    path = Path(path)
    data = {}
    if path.exists():
        data = yaml.safe_load(path.read_text()) or {}
        if not isinstance(data, dict):
            raise ValueError(f"{path} is not a ROS 2 parameter file (a mapping of node names)")
    key = next((k for k in (f"/{NODE_NAME}", NODE_NAME) if k in data), f"/{NODE_NAME}")
    section = data.setdefault(key, {})
    if not isinstance(section, dict):
        raise ValueError(f"{path}: {key} must hold a ros__parameters mapping")
    section.setdefault("ros__parameters", {}).update(values)
    header = (f"# perception's calibration, written by python -m gridnav_perception.calibrate from "
              f"{', '.join(sources)}\n# (use: perception --ros-args --params-file {path.name})\n")
    path.write_text(header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
    return path


def read_settings(path: str | Path) -> dict:
    """Perception's values in a ROS 2 parameter file (what :func:`write_settings` wrote)."""
    data = _config.read_yaml(path)
    for key in (f"/{NODE_NAME}", NODE_NAME):
        if isinstance(data.get(key), dict):
            return dict(data[key].get("ros__parameters") or {})
    raise _config.ConfigError(f"{path} holds no /{NODE_NAME} ros__parameters")


def estimate_thresholds(args, frames: list[np.ndarray], overrides: dict) -> int:
    """``--robot``: the colour thresholds from the pictures of a known layout, checked on them, written."""
    try:
        extractor = GridExtractor(PerceptionConfig.from_yaml(**overrides))
        calibration = colour_calibration.estimate([(extractor, frame, args.robot, args.obstacles)
                                                   for frame in frames])
    except colour_calibration.Refused as exc:
        print(f"refused: {exc}", file=sys.stderr)
        return 3
    except ValueError as exc:  # ConfigError too
        print(f"error: {exc}", file=sys.stderr)
        if args.corners is None:
            print("hint: give this camera's arena corners with --corners", file=sys.stderr)
        return 2
    print(f"colour thresholds from {len(frames)} picture(s), robot in cell {args.robot}, obstacles "
          f"{args.obstacles or 'none'} (each threshold between its class's edge, where it keeps "
          f"{100 * (1 - colour_calibration.CLASS_CUT):.0f}% of its pixels, and the nearest other class's, "
          f"where it lets {100 * colour_calibration.OTHER_LEAK:.1f}% of them through):")
    print(calibration.report())
    for note in calibration.notes:
        print(f"note: {note}")
    values = calibration.parameters()
    calibrated = GridExtractor(PerceptionConfig.from_yaml(**overrides, **values))
    misread = 0
    for path, frame in zip(args.image, frames):
        detection = calibrated.extract(frame)
        if detection is None:
            misread += 1
            print(f"{path}: with these thresholds the robot is NOT FOUND")
            continue
        as_given = detection.cell == tuple(args.robot) and sorted(detection.obstacles) == sorted(args.obstacles)
        misread += not as_given
        print(f"{path}: with these thresholds: robot in cell {detection.cell}, obstacles "
              f"{list(detection.obstacles) or 'none'}: {'as the layout says' if as_given else 'NOT as the layout says'}")
    cfg = calibrated.config
    settings = {"image_width": cfg.image_width, "image_height": cfg.image_height,
                "arena_corners": [round(v, 1) for v in cfg.arena_corners],
                **{name: value for name, value in args.settings}, **values}
    if args.write:
        try:
            write_settings(args.write, settings, [str(p) for p in args.image])
        except (OSError, ValueError, yaml.YAMLError) as exc:
            print(f"error: cannot write {args.write}: {exc}", file=sys.stderr)
            return 2
        print(f"wrote {args.write} (perception --ros-args --params-file {args.write})")
    else:
        print(f"\nfor {_config.config_path(PARAMETERS_FILE)} (/{NODE_NAME}: ros__parameters:), or --write FILE:")
        print("\n".join(f"    {line}" for line in
                        yaml.safe_dump(settings, sort_keys=False, default_flow_style=None).splitlines()))
    return 1 if misread else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gridnav_perception.calibrate",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("image", nargs="+", help="a camera picture of the arena (png, jpg, ...); with --robot, "
                                                 "one or more of the same layout")
    parser.add_argument("--corners", type=parse_corners,
                        help="arena corners in the picture: x0,y0,...,x3,y3 (top-left, top-right, "
                             "bottom-right, bottom-left), pixels")
    parser.add_argument("--out", help="write the annotated picture here")
    parser.add_argument("--canonical", help="write the top-down image the extractor segments here")
    parser.add_argument("--set", dest="settings", type=parse_setting, action="append", default=[],
                        metavar="NAME=VALUE", help="another value of a perception parameter (repeatable)")
    parser.add_argument("--robot", type=parse_cell, metavar="ROW,COL",
                        help="estimate the colour thresholds: the cell the robot stands in (row 0: the goal line)")
    parser.add_argument("--obstacles", type=parse_cells, default=[], metavar='"R,C R,C ..."',
                        help="with --robot: the cells that hold obstacles ('none': no obstacle in view)")
    parser.add_argument("--write", metavar="PARAMS.yaml",
                        help="with --robot: write the calibration and the thresholds to this parameter file")
    args = parser.parse_args(argv)
    if args.robot is None and (args.write or args.obstacles):
        parser.error("--obstacles and --write go with --robot (the layout the pictures show)")

    frames = []
    for path in args.image:
        frames.append(cv2.imread(path, cv2.IMREAD_COLOR))
        if frames[-1] is None:
            print(f"error: cannot read an image from {path}", file=sys.stderr)
            return 2
    frame = frames[0]
    if any(f.shape != frame.shape for f in frames):
        print(f"error: the pictures differ in size ({', '.join(f'{f.shape[1]}x{f.shape[0]}' for f in frames)}); "
              f"they must come from one camera", file=sys.stderr)
        return 2
    overrides = dict(args.settings)
    if args.corners is not None:
        overrides.update(arena_corners=args.corners, image_width=frame.shape[1], image_height=frame.shape[0])
    if args.robot is not None:
        return estimate_thresholds(args, frames, overrides)
    args.image = args.image[0]
    try:
        extractor = GridExtractor(PerceptionConfig.from_yaml(**overrides))
        detection = extractor.extract(frame)
        fractions = extractor.cell_fractions(frame, detection.pose if detection else None)
    except ValueError as exc:  # ConfigError too
        print(f"error: {exc}", file=sys.stderr)
        if args.corners is None:
            print("hint: give this camera's arena corners with --corners", file=sys.stderr)
        return 2

    cfg = extractor.config
    print(f"image {args.image}: {frame.shape[1]}x{frame.shape[0]}")
    print(f"geometry: {extractor.geometry.summary}")
    if detection is None:
        print("robot: NOT FOUND (a marker or the body is missing, or the markers are too far apart); "
              "no state would be published")
    else:
        p = detection.pose
        print(f"robot: cell (row {detection.cell[0]}, col {detection.cell[1]}), x {p.x:.3f}, y {p.y:.3f} cells, "
              f"heading {math.degrees(p.heading):.1f} deg clockwise from north")
        print(f"obstacles: {list(detection.obstacles) or 'none'}")
    print(f"\nobstacle green per cell, percent of what the robot leaves in view (obstacle bit, *, from "
          f"obstacle_min_fraction = {100 * cfg.obstacle_min_fraction:.0f}):")
    print(fraction_table(fractions, set(detection.obstacles) if detection else set()))
    print(f"\ncalibration for {_config.config_path(PARAMETERS_FILE)} (/{NODE_NAME}: ros__parameters:):")
    print(f"    image_width: {cfg.image_width}")
    print(f"    image_height: {cfg.image_height}")
    print(f"    arena_corners: [{', '.join(f'{v:.1f}' for v in cfg.arena_corners)}]")
    for name, value in args.settings:
        print(f"    {name}: {value}")
    if args.out:
        cv2.imwrite(args.out, annotate(frame, extractor, detection))
        print(f"wrote {args.out}")
    if args.canonical:
        cv2.imwrite(args.canonical, extractor.canonical_view(frame))
        print(f"wrote {args.canonical}")
    return 0 if detection is not None else 1


if __name__ == "__main__":
    raise SystemExit(main())
