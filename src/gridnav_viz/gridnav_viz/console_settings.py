"""The console node's parameters: what each means, and the checks of their values (no ROS import)."""

from __future__ import annotations

import math
from types import SimpleNamespace

from gridnav_core.node import CONSOLE_TOKEN_ENV

NODE_NAME = "console"
PARAMETERS_FILE = "console.yaml"
#: The path's rules are the live view's (config/viz.yaml): one source for both views.
VIZ_PATH_PARAMETERS = ("jump_cells", "min_step_cells", "pose_timeout_s")
#: Gives the token instead of a fresh random one (gridnav_core.node.CONSOLE_TOKEN_ENV).
TOKEN_ENV = CONSOLE_TOKEN_ENV
MIN_TOKEN_LENGTH = 16

DESCRIPTIONS = {
    "port": "TCP port of the page and its WebSocket; -1: any free port (logged)",
    "bind": "address the server listens on (127.0.0.1: this machine only; 0.0.0.0: every interface)",
    "allowed_hosts": "further names the page may be opened by, comma-separated (the loopback names, the bind "
                     "address and with 0.0.0.0 this machine's names are always accepted)",
    "rate_hz": "times per second the node sends what changed (grid, robot, path, charts, reports)",
    "camera_check_hz": "times per second it looks for a new camera frame and sends it (above the camera's rate)",
    "camera_width": "width in pixels of the camera picture sent to the page; 0: no camera",
    "jpeg_quality": "JPEG quality 1..100 of the camera picture",
    "episode_history": "episodes kept for the charts",
    "training_history": "training evaluations kept for the accuracy chart",
    "path_points": "the path's newest points drawn",
    "service_timeout_s": "seconds a control waits for its service's answer",
    "log_throttle_s": "seconds between two log lines about the same kind of bad message",
    "diagnostics_period_s": "seconds between two /diagnostics reports of the console; 0: none",
}


def check(p: SimpleNamespace) -> list[str]:
    """What is wrong with the parameter values, one phrase each (empty: all good)."""
    problems = []
    if not (p.port == -1 or 1 <= p.port <= 65535):
        problems.append(f"port must be a TCP port 1..65535 or -1 (any free port), got {p.port}")
    if not p.bind.strip():
        problems.append("bind must name an address to listen on (127.0.0.1, 0.0.0.0, ...)")
    for name in ("rate_hz", "camera_check_hz", "service_timeout_s", "log_throttle_s"):
        value = getattr(p, name)
        if not (math.isfinite(value) and value > 0):
            problems.append(f"{name} must be a positive number, got {value}")
    if not (math.isfinite(p.diagnostics_period_s) and p.diagnostics_period_s >= 0):
        problems.append(f"diagnostics_period_s must be 0 (none) or positive, got {p.diagnostics_period_s}")
    if not (p.camera_width == 0 or 16 <= p.camera_width <= 4096):
        problems.append(f"camera_width must be 0 (no camera) or 16..4096 pixels, got {p.camera_width}")
    if not 1 <= p.jpeg_quality <= 100:
        problems.append(f"jpeg_quality must be 1..100, got {p.jpeg_quality}")
    for name in ("episode_history", "training_history", "path_points"):
        if getattr(p, name) < 2:
            problems.append(f"{name} must be at least 2, got {getattr(p, name)}")
    return problems


def check_token(token: str) -> str | None:
    """What is wrong with a token given in the environment (None: it will do)."""
    if len(token) < MIN_TOKEN_LENGTH or not all(c.isalnum() or c in "-_" for c in token):
        return (f"{TOKEN_ENV} must be at least {MIN_TOKEN_LENGTH} characters of letters, digits, '-' and '_' "
                "(unset it for a fresh random token)")
    return None


def extra_hosts(text: str) -> list[str]:
    return [name.strip() for name in text.split(",") if name.strip()]
