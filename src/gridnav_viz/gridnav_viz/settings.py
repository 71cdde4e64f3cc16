"""The viz node's parameters: what each means, and the checks of their values (no ROS import)."""

from __future__ import annotations

import math
from types import SimpleNamespace

NODE_NAME = "viz"
PARAMETERS_FILE = "viz.yaml"

DESCRIPTIONS = {
    "rate_hz": "times per second the node publishes what changed (RViz topics and Foxglove channels)",
    "show_obstacles": "draw the obstacles as cubes in viz/markers too",
    "jump_cells": "a step longer than this (cells, in x or y) between two path points begins a new path",
    "min_step_cells": "path points closer than this (cells) to the last one are not added",
    "max_path_points": "the most points one path keeps; the oldest go first",
    "pose_timeout_s": "a grid state with no robot_pose this long before it is drawn at the agent cell's centre",
    "foxglove_port": "TCP port of the Foxglove WebSocket server; 0: none; -1: any free port (logged)",
    "foxglove_host": "address the Foxglove server listens on (127.0.0.1: this machine only)",
    "foxglove_image_hz": "camera frames sent to Foxglove per second at most; 0: no camera channel",
    "foxglove_jpeg_quality": "0: camera frames go raw; 1..100: as JPEG of this quality",
    "grid_pixels_per_cell": "pixels per cell of the grid state's picture",
    "log_throttle_s": "seconds between two log lines about the same kind of bad message",
    "onboard": "true: the on-board graph's view (onboard/grid_state, map, the sim's true pose beside the estimate, "
               "onboard/image_raw as the camera); bringup --onboard sets it",
}


def check(p: SimpleNamespace) -> list[str]:
    """What is wrong with the parameter values, one phrase each (empty: all good)."""
    problems = []

    def positive(name: str) -> None:
        value = getattr(p, name)
        if not (math.isfinite(value) and value > 0):
            problems.append(f"{name} must be a positive number, got {value}")

    for name in ("rate_hz", "jump_cells", "pose_timeout_s", "log_throttle_s"):
        positive(name)
    if not (math.isfinite(p.min_step_cells) and p.min_step_cells >= 0):
        problems.append(f"min_step_cells must be 0 or more, got {p.min_step_cells}")
    if not (math.isfinite(p.foxglove_image_hz) and p.foxglove_image_hz >= 0):
        problems.append(f"foxglove_image_hz must be 0 (no camera) or more, got {p.foxglove_image_hz}")
    if p.max_path_points < 2:
        problems.append(f"max_path_points must be at least 2, got {p.max_path_points}")
    if not -1 <= p.foxglove_port <= 65535:
        problems.append(f"foxglove_port must be a TCP port 1..65535, 0 (no server) or -1 (any free port), "
                        f"got {p.foxglove_port}")
    if p.foxglove_port != 0 and not p.foxglove_host.strip():
        problems.append("foxglove_host must name an address to listen on (127.0.0.1, 0.0.0.0, ...)")
    if not 0 <= p.foxglove_jpeg_quality <= 100:
        problems.append(f"foxglove_jpeg_quality must be 0 (raw) or a JPEG quality 1..100, got {p.foxglove_jpeg_quality}")
    if not 2 <= p.grid_pixels_per_cell <= 128:
        problems.append(f"grid_pixels_per_cell must be 2..128, got {p.grid_pixels_per_cell}")
    return problems
