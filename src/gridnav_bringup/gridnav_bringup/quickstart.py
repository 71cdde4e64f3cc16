"""What `make run` does: train, then drive the emulated robot with what was learned.

1. Train the ``fast`` preset on the paper's hardest scenario (dynamic obstacles, dynamic
   start, a random obstacle count) with the trainer node, unless ``runs/quickstart`` already
   holds a policy trained with today's settings; print its test accuracy and path-cost ratio.
2. Start the whole graph (sim in serial mode, perception, agent, Firebird bridge) with that
   policy for a few episodes and print each one's outcome, with the lab console (bringup
   ``--console``): its URL, with the token, is printed before the graph starts.

    ros2 run gridnav_bringup quickstart [--episodes N] [--loop-episodes K] [--retrain]
"""

from __future__ import annotations

import argparse
import csv
import os
import secrets
import socket
import sys
from pathlib import Path

from gridnav_agent.checkpoint import CheckpointError, load
from gridnav_agent.presets import from_checkpoint, load_preset

from gridnav_core import config
from gridnav_core.node import CONSOLE_TOKEN_ENV

from . import supervise

RUN_DIR = Path("runs/quickstart")
SCENARIO, OBSTACLES, PRESET = "dynamic-dynamic", "random", "fast"


def fresh(policy: Path, episodes: int) -> bool:
    """A policy trained with the current preset, scenario and budget."""
    try:
        meta = load(policy)["metadata"]
        trained_with = from_checkpoint(meta)
    except (CheckpointError, ValueError):
        return False
    current = load_preset(PRESET)
    return (trained_with.replace(name=current.name) == current and meta.get("scenario") == SCENARIO
            and meta.get("obstacles") == OBSTACLES and meta.get("episodes_trained", 0) >= episodes)


def last_test(run_dir: Path) -> dict | None:
    try:
        rows = list(csv.DictReader((run_dir / "metrics.csv").open()))
    except OSError:
        return None
    return rows[-1] if rows else None


def console_port() -> int:
    """The console's own port (config/console.yaml) if it is free here, else one the system says is free."""
    wanted = int(config.ros_parameters("console.yaml", "console")["port"])
    for port in (wanted, 0):
        with socket.socket() as probe:
            try:
                probe.bind(("127.0.0.1", port if port > 0 else 0))
            except OSError:
                continue
            return probe.getsockname()[1]
    raise supervise.SuperviseError("no free TCP port on 127.0.0.1 for the lab console")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5000, help="training budget (default 5000, a few minutes)")
    parser.add_argument("--loop-episodes", type=int, default=5, help="episodes to play through the graph")
    parser.add_argument("--retrain", action="store_true", help="train even if a fresh policy exists")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.loop_episodes < 1:
        parser.error("--episodes and --loop-episodes must be at least 1")
    try:
        return quickstart(args)
    except supervise.SuperviseError as exc:
        print(f"quickstart: error: {exc}", file=sys.stderr)
        return 2


def quickstart(args) -> int:
    policy = RUN_DIR / "policy.pt"

    if args.retrain or not fresh(policy, args.episodes):
        print(f"== training preset {PRESET} on {SCENARIO}, obstacles {OBSTACLES}, {args.episodes} episodes", flush=True)
        status = supervise.run_to_end([supervise.find_executable("trainer"), "--ros-args",
                                       "-p", f"preset:={PRESET}", "-p", f"scenario:={SCENARIO}",
                                       "-p", f"obstacles:={OBSTACLES}", "-p", f"episodes:={args.episodes}",
                                       "-p", f"run_dir:={RUN_DIR}"])
        if status == 130:
            print("quickstart: stopped during training; the trainer saved runs/quickstart/checkpoints/latest.pt",
                  file=sys.stderr)
            return status
        if status != 0:
            print(f"quickstart: training failed (trainer exit status {status}); see its error above",
                  file=sys.stderr)
            return status
    else:
        print(f"== reusing {policy} (trained with today's settings; --retrain to train again)", flush=True)
    last = last_test(RUN_DIR)
    if last is None:
        print(f"quickstart: error: {RUN_DIR / 'metrics.csv'} holds no test result", file=sys.stderr)
        return 1
    print(f"== test accuracy {100 * float(last['accuracy']):.1f}% over 1000 unseen layouts "
          f"(collisions {100 * float(last['collision_rate']):.1f}%, timeouts {100 * float(last['timeout_rate']):.1f}%), "
          f"path-cost ratio {float(last['path_cost_ratio']):.3f} vs the optimal planner, "
          f"after {last['episodes']} episodes and {float(last['wall_time']):.0f} s; plot: {RUN_DIR / 'accuracy.png'}",
          flush=True)
    print(f"== closed loop: sim (serial mode) -> camera -> perception -> agent -> Firebird bridge -> serial bytes, "
          f"{args.loop_episodes} episodes. In another terminal: `. .venv/bin/activate; ros2 node list`", flush=True)
    # The console's token is made here, so its URL can be printed before the graph starts.
    port, token = console_port(), secrets.token_urlsafe(24)
    print(f"== lab console: open http://127.0.0.1:{port}/?token={token} in a browser on this machine to watch the "
          "loop and stop the robot (E-STOP); it serves while the loop runs (docs/console.md)", flush=True)
    return supervise.run_to_end([supervise.find_executable("bringup"), "--policy", str(policy),
                                 "--episodes", str(args.loop_episodes), "--console", str(port)],
                                env={**os.environ, CONSOLE_TOKEN_ENV: token})


if __name__ == "__main__":
    raise SystemExit(main())
