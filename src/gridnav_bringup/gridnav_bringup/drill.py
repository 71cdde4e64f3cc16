"""Fault drill: kill one process of a running graph mid-move, and time the robot's stop.

    ros2 run gridnav_bringup drill --policy runs/fast/policy.pt [--targets bringup firebird_bridge ...]
                                   [--repeat 3] [--out docs/bench/faults.md]

The whole graph runs under bringup as usual (sim, perception, agent, bridge),
except that the bridge's serial port is a firmware emulator held by this tool
(:class:`~gridnav_firebird.emulator.RecordingFirmware`), so the tool sees every
byte that reaches "the robot" and when. Once a move is under way (the last
command on the line is a motion), one process is killed with SIGKILL; the
drill records how long until a stop reached the robot, and which processes of
the graph are left after a while. The sim still draws the camera; its own
robot does not move, so the agent keeps choosing moves.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from gridnav_core import config

from . import supervise

TARGETS = ("bringup", "firebird_bridge", "agent", "perception", "sim")
MOTION = ("forward", "back", "left", "right")
GRAPH = ("sim", "perception", "agent", "firebird_bridge")


@dataclass
class DrillResult:
    target: str
    mid_move: bool                 # the last command before the kill was a motion
    stop_after_s: float | None     # from the kill to the first stop that reached the robot
    left_running: list[str] = field(default_factory=list)   # graph processes still alive at the end
    note: str = ""


def drill_config(port: str, agent: dict | None, sim: dict | None, path: Path) -> Path:
    """config/bringup.yaml with the bridge on ``port`` (and the agent entry replaced, if given)."""
    data = yaml.safe_load(config.config_path("bringup.yaml").read_text())
    for entry in data["nodes"]:
        if entry["name"] == "firebird_bridge":
            entry["parameters"]["port"] = port
        if entry["name"] == "agent" and agent is not None:
            for key in ("executable", "command"):
                entry.pop(key, None)
            entry.update(agent)
        if entry["name"] == "sim" and sim:
            entry["parameters"].update(sim)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def run_drill(target: str, *, policy: str | None = None, agent: dict | None = None, sim: dict | None = None,
              domain: int | None = None, time_scale: float = 4.0, start_timeout: float = 90.0,
              stop_timeout: float = 10.0, gone_timeout: float = 30.0, workdir: Path | None = None) -> DrillResult:
    """One drill: start the graph, wait for a move, SIGKILL ``target``, wait for the stop."""
    from gridnav_firebird.emulator import RecordingFirmware

    if target not in TARGETS:
        raise ValueError(f"unknown drill target {target!r}; expected one of {', '.join(TARGETS)}")
    workdir = Path(workdir or tempfile.mkdtemp(prefix="gridnav-drill-"))
    claim = supervise.claim_domain() if domain is None else None
    domain = claim.domain if claim else domain
    robot = RecordingFirmware()
    bringup = None
    try:
        cfg = drill_config(robot.device_path, agent, sim, workdir / f"bringup-{target}.yaml")
        argv = [supervise.find_executable("bringup"), "--config", str(cfg), "--time-scale", str(time_scale),
                "--domain-id", str(domain)] + (["--policy", str(policy)] if policy else [])
        bringup = supervise.Process(argv, name="bringup", env=supervise.ros_env(domain), cwd=workdir,
                                    log_path=workdir / f"bringup-{target}.log")
        pids = _wait_for_pids(bringup, start_timeout)
        pids["bringup"] = bringup.pid
        # A move under way: the newest command on the line is a motion, not yet followed by a stop.
        moving = robot.wait_for(lambda log: log and log[-1][1] in MOTION and len(log) >= 3, start_timeout)
        if not moving:
            return DrillResult(target, False, None, note=f"no move started within {start_timeout:g} s; see "
                                                         f"{bringup.log_path}")
        before = robot.snapshot()
        t_kill = time.monotonic()
        os.kill(pids[target], signal.SIGKILL)
        mid_move = bool(before) and before[-1][1] in MOTION
        stop = robot.wait_for(lambda log: next((t for t, c in log if t >= t_kill and c == "stop"), None),
                              stop_timeout)
        deadline = time.monotonic() + gone_timeout
        while time.monotonic() < deadline and not all(supervise.gone(p) for p in pids.values()):
            time.sleep(0.05)
        left = sorted(name for name, pid in pids.items() if not supervise.gone(pid))
        return DrillResult(target, mid_move, None if stop is None else stop - t_kill, left)
    finally:
        if bringup is not None:
            bringup.kill()
            bringup.finish_output()
        robot.close()
        if claim:
            claim.release()


def _wait_for_pids(bringup: supervise.Process, timeout: float) -> dict[str, int]:
    deadline = time.monotonic() + timeout
    pattern = re.compile(r"\[bringup\] started (\w+) \(pid (\d+)\)")
    while time.monotonic() < deadline:
        found = {m.group(1): int(m.group(2)) for m in pattern.finditer(bringup.output())}
        if set(GRAPH) <= set(found):
            return found
        if not bringup.alive():
            break
        time.sleep(0.05)
    raise RuntimeError(f"bringup did not start the whole graph within {timeout:g} s:\n{bringup.output()[-2000:]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="drill", description=__doc__.splitlines()[0])
    ap.add_argument("--policy", required=True, help="the agent's policy (the graph runs it in infer mode)")
    ap.add_argument("--targets", nargs="+", default=list(TARGETS), choices=TARGETS)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", help="write a markdown table of the results here")
    args = ap.parse_args(argv)
    if not Path(args.policy).is_file():
        ap.error(f"no policy at {args.policy}")
    results = []
    try:
        for target in args.targets:
            for i in range(args.repeat):
                r = run_drill(target, policy=str(Path(args.policy).resolve()))
                results.append(r)
                print(f"{target} #{i + 1}: mid-move {r.mid_move}, stop after "
                      f"{'never' if r.stop_after_s is None else f'{r.stop_after_s:.3f} s'}, "
                      f"left running: {', '.join(r.left_running) or 'none'} {r.note}", flush=True)
    except KeyboardInterrupt:
        print("drill: stopped", file=sys.stderr)
        return 130
    if args.out:
        write_table(results, Path(args.out), " ".join(sys.argv[1:] if argv is None else argv))
    return 0 if all(r.stop_after_s is not None and not r.left_running for r in results) else 1


def write_table(results: list[DrillResult], path: Path, command: str) -> None:
    import platform
    lines = ["# Fault drill: SIGKILL of one process of the graph, mid-move", "",
             f"Command: `ros2 run gridnav_bringup drill {command}`  ",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores; {time.strftime('%Y-%m-%d %H:%M')}.", "",
             "| process killed | drills | killed mid-move | stop reached the robot after: median / max | "
             "graph processes left |", "|---|---|---|---|---|"]
    for target in dict.fromkeys(r.target for r in results):
        rs = [r for r in results if r.target == target]
        times = sorted(r.stop_after_s for r in rs if r.stop_after_s is not None)
        shown = (f"{times[len(times) // 2]:.3f} s / {times[-1]:.3f} s" if len(times) == len(rs)
                 else f"{len(rs) - len(times)} of {len(rs)}: no stop")
        left = sorted({n for r in rs for n in r.left_running})
        lines.append(f"| {target} | {len(rs)} | {sum(r.mid_move for r in rs)} | {shown} | {', '.join(left) or 'none'} |")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
