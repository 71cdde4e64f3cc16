"""Check a camera picture against the perception calibration and thresholds.

    python -m gridnav_perception.calibrate IMAGE [--corners X0,Y0,X1,Y1,X2,Y2,X3,Y3] [--out ANNOTATED.png]
                                                 [--canonical TOPDOWN.png] [--set NAME=VALUE ...]

Reads IMAGE (any format OpenCV reads) with the defaults of
``config/perception.yaml``, or with the arena corners given here (pixels,
top-left, top-right, bottom-right, bottom-left; the frame size is then taken
from the image). Prints the robot's pose and cell, the obstacle cells, each
cell's share of obstacle green (so a threshold can be set between the free and
the occupied cells), and the YAML lines of the calibration. ``--out`` writes
the picture with the grid as the calibration sees it, the obstacle cells and
the robot's heading drawn on it; ``--canonical`` writes the top-down image
the extractor segments. ``--set`` tries another value of any parameter.

Exit status: 0 robot found, 1 robot not found, 2 bad input.
"""

from __future__ import annotations

import argparse
import math
import sys

import cv2
import numpy as np
import yaml

from gridnav_core import config as _config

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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gridnav_perception.calibrate",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("image", help="a camera picture of the arena (png, jpg, ...)")
    parser.add_argument("--corners", type=parse_corners,
                        help="arena corners in the picture: x0,y0,...,x3,y3 (top-left, top-right, "
                             "bottom-right, bottom-left), pixels")
    parser.add_argument("--out", help="write the annotated picture here")
    parser.add_argument("--canonical", help="write the top-down image the extractor segments here")
    parser.add_argument("--set", dest="settings", type=parse_setting, action="append", default=[],
                        metavar="NAME=VALUE", help="another value of a perception parameter (repeatable)")
    args = parser.parse_args(argv)

    frame = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if frame is None:
        print(f"error: cannot read an image from {args.image}", file=sys.stderr)
        return 2
    overrides = dict(args.settings)
    if args.corners is not None:
        overrides.update(arena_corners=args.corners, image_width=frame.shape[1], image_height=frame.shape[0])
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
