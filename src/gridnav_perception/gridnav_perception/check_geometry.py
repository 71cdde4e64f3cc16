"""Print what a camera setup gives: the camera's pose, and the position error to expect with and without calibration.

    python -m gridnav_perception.check_geometry [--camera-info FILE] [--corners X0,Y0,...,X3,Y3]
                                                [--marker-height M] [--click-px 1.0] [--height-error-m 0.005]

Takes perception's parameters (``config/perception.yaml``; ``--params`` a
parameter file of yours) with any given here. From the lens's camera_info (K
and D) and the four clicked corners it solves the camera's pose
(``cv2.solvePnP``) and prints where the camera is (its height above the floor,
its tilt), how well the four corners fit one pose (a residual of more than a
few pixels: a corner clicked wrong, or a camera_info of another camera or
size), and the error of the robot's centre to expect (cells, median / p95 /
max over the arena):

- calibrated, as perception reads it with this camera_info and marker height,
  with the corners clicked ``--click-px`` off (sd) and the plate's height
  measured ``--height-error-m`` off (sd);
- uncalibrated (no camera_info_file): the marker plate read as if on the floor
  and the lens ignored, and of that the lens alone.

and the margin it implies: a robot that far inside its cell is given its own
cell. Exit status: 0, 1 when the corners do not fit one pose, 2 bad input.
"""

from __future__ import annotations

import argparse
import sys

from gridnav_core import camera_info, config as _config
from gridnav_core.gridworld import GridSpec, cell_size_m

from .calibrate import parse_corners
from .geometry import MAX_CORNER_RESIDUAL_PX, expected_error
from .settings import NODE_NAME, PARAMETERS_FILE, PerceptionConfig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gridnav_perception.check_geometry",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--params", help="a perception parameter file (default: config/perception.yaml)")
    parser.add_argument("--camera-info", help="the lens's camera_info YAML file (default: camera_info_file)")
    parser.add_argument("--corners", type=parse_corners, help="arena corners x0,y0,...,x3,y3 as clicked, pixels")
    parser.add_argument("--marker-height", type=float, help="the marker plate's height above the floor, metres")
    parser.add_argument("--click-px", type=float, default=1.0, help="sd of a clicked corner's error, pixels")
    parser.add_argument("--height-error-m", type=float, default=0.005,
                        help="sd of the plate height's measurement error, metres")
    args = parser.parse_args(argv)
    try:
        values = _config.ros_parameters(args.params or PARAMETERS_FILE, NODE_NAME)
        overrides = {}
        if args.corners is not None:
            overrides["arena_corners"] = args.corners
        if args.marker_height is not None:
            overrides["marker_height_m"] = args.marker_height
        path = args.camera_info or values.get("camera_info_file", "")
        if not path:
            print("error: no camera_info: give the lens's file with --camera-info (python -m "
                  "gridnav_perception.calibrate_lens writes it); without K and D the camera's pose, and so the "
                  "error, cannot be known", file=sys.stderr)
            return 2
        info = camera_info.read(path)
        overrides.update(image_width=info.width, image_height=info.height)
        cfg = PerceptionConfig.from_parameters(values, **overrides)
        if not (args.click_px >= 0 and args.height_error_m >= 0):
            raise ValueError("--click-px and --height-error-m must be at least 0")
        spec, cell = GridSpec.from_config(), cell_size_m()
        result = expected_error(spec, cfg.corners_array(), info, cell, cfg.marker_height_m, args.click_px,
                                args.height_error_m)
    except ValueError as exc:   # ConfigError too
        print(f"error: {exc}", file=sys.stderr)
        return 2
    g = result["geometry"]
    print(f"camera info {path}: {info.width}x{info.height}, fx {info.k[0]:.1f}, fy {info.k[4]:.1f}, "
          f"{info.distortion_model} k1 {info.d[0]:+.4f}")
    print(f"camera: {g.height_cells * cell:.2f} m above the floor over cell coordinates ({g.centre[0]:.2f}, "
          f"{g.centre[1]:.2f}) (the arena is 0..{spec.cols} x 0..{spec.rows}), tilted {g.tilt_deg:.1f} deg from "
          f"the vertical")
    print(f"corners: they fit one camera pose within {g.corner_residual_px:.2f} px")
    print(f"marker plate {cfg.marker_height_m:.3f} m up, cells {cell:g} m")
    print(f"\nexpected error of the robot's centre, cells (median / p95 / max over {result['points']} points of "
          f"the arena):")
    c, u, lens = result["calibrated"], result["uncorrected"], result["lens_only"]
    print(f"  calibrated (camera_info_file, marker_height_m {cfg.marker_height_m:g}; corners {args.click_px:g} px "
          f"off, height {args.height_error_m:g} m off, sd; {result['trials']} trials): "
          f"{c[0]:.3f} / {c[1]:.3f} / {c[2]:.3f}")
    print(f"  uncalibrated (camera_info_file ''): {u[0]:.3f} / {u[1]:.3f} / {u[2]:.3f}, of which the lens alone "
          f"{lens[0]:.3f} / {lens[1]:.3f} / {lens[2]:.3f}")
    print(f"so a robot at least {c[1]:.2f} cell inside its cell (p95; {c[2]:.2f} for every point) gets its own "
          f"cell calibrated, {u[1]:.2f} ({u[2]:.2f}) uncalibrated")
    if g.corner_residual_px > MAX_CORNER_RESIDUAL_PX:
        print(f"warning: the corners are {g.corner_residual_px:.1f} px from the best pose (more than "
              f"{MAX_CORNER_RESIDUAL_PX:g}): a corner clicked wrong, the corners in the wrong order, or a camera_info "
              f"of another camera or frame size")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
