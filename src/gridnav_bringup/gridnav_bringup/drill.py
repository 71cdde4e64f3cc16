"""Fault drill: kill or freeze one process of a running graph mid-move, or press its stop key; time the robot's stop.

    ros2 run gridnav_bringup drill --policy runs/fast/policy.pt [--targets bringup firebird_bridge ...]
                                   [--faults kill freeze key release] [--repeat 3] [--out docs/bench/faults.md]

The whole graph runs under bringup as usual (sim, perception, agent, bridge),
except that the bridge's serial port is a firmware emulator held by this tool
(:class:`~gridnav_firebird.emulator.RecordingFirmware`), so the tool sees every
byte that reaches "the robot" and when. Once a move is under way (the last
command on the line is a motion), one process is killed with SIGKILL; the
drill records how long until a stop reached the robot, and which processes of
the graph are left after a while. The sim still draws the camera; its own
robot does not move, so the agent keeps choosing moves.

The faults: ``kill`` (SIGKILL of each target), ``freeze`` (SIGSTOP of the bridge in the
middle of a forward drive: bringup must see its heartbeat stop, send the stop byte in its
place, report the episode aborted and exit 1), ``key`` (Space on bringup's terminal, a
pseudo-terminal here: the latched emergency stop) and ``release`` (the stop engaged by the
key, then released: no motion byte may follow until the agent is resumed, however long
the camera keeps showing the robot, and motion comes back once it is).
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
FAULTS = ("kill", "freeze", "key", "release")
MOTION = ("forward", "back", "left", "right")
GRAPH = ("sim", "perception", "agent", "firebird_bridge")
RELEASE_MOVE_TIMEOUT = 2.0   # s: the agent's move_timeout in the release drill (the old restart came after it)


@dataclass
class DrillResult:
    target: str
    mid_move: bool                 # the last command before the fault was a motion
    stop_after_s: float | None     # from the fault to the first stop that reached the robot
    left_running: list[str] = field(default_factory=list)   # graph processes still alive at the end
    note: str = ""
    fault: str = "kill"
    exit_status: int | None = None   # bringup's
    aborted: bool = False            # freeze: bringup printed the episode under way as aborted
    moved_after_stop: int | None = None      # motion bytes after that stop (up to the release, or the end)
    moved_after_release: int | None = None   # release: motion bytes between the release and the resume
    resumed_after_s: float | None = None     # release: from the resume to the next motion byte


def drill_config(port: str, agent: dict | None, sim: dict | None, path: Path) -> Path:
    """config/bringup.yaml with the bridge on ``port`` (and the agent entry replaced, if given)."""
    data = yaml.safe_load(config.config_path("bringup.yaml").read_text())
    for entry in data["nodes"]:
        if entry["name"] == "firebird_bridge":
            entry["parameters"]["port"] = port
        if entry["name"] == "agent" and agent is not None:
            if "executable" in agent or "command" in agent:   # another agent: its entry as given
                for key in ("executable", "command"):
                    entry.pop(key, None)
                entry.update(agent)
            else:   # the agent of the file, with some parameters changed
                entry["parameters"] = {**entry.get("parameters", {}), **agent.get("parameters", {})}
        if entry["name"] == "sim" and sim:
            entry["parameters"].update(sim)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def run_drill(target: str, *, fault: str = "kill", policy: str | None = None, agent: dict | None = None,
              sim: dict | None = None, domain: int | None = None, time_scale: float = 4.0,
              start_timeout: float = 90.0, stop_timeout: float = 10.0, gone_timeout: float = 30.0,
              workdir: Path | None = None) -> DrillResult:
    """One drill: start the graph, wait for a move, inflict ``fault`` on ``target``, wait for the stop."""
    from gridnav_firebird.emulator import RecordingFirmware

    if target not in TARGETS:
        raise ValueError(f"unknown drill target {target!r}; expected one of {', '.join(TARGETS)}")
    if fault not in FAULTS:
        raise ValueError(f"unknown drill fault {fault!r}; expected one of {', '.join(FAULTS)}")
    if fault == "freeze" and target != "firebird_bridge":
        raise ValueError("the freeze drill freezes the bridge (the process that holds the robot's port)")
    workdir = Path(workdir or tempfile.mkdtemp(prefix="gridnav-drill-"))
    claim = supervise.claim_domain() if domain is None else None
    domain = claim.domain if claim else domain
    robot = RecordingFirmware()
    bringup = None
    terminal = None   # (master, slave) of the pseudo-terminal that is bringup's stdin: key and release
    label = f"{target}-{fault}"
    if fault == "release":
        agent = dict(agent or {})
        agent["parameters"] = {**agent.get("parameters", {}), "move_timeout": RELEASE_MOVE_TIMEOUT}
    try:
        cfg = drill_config(robot.device_path, agent, sim, workdir / f"bringup-{label}.yaml")
        argv = [supervise.find_executable("bringup"), "--config", str(cfg), "--time-scale", str(time_scale),
                "--domain-id", str(domain)] + (["--policy", str(policy)] if policy else [])
        stdin = None
        if fault in ("key", "release"):
            terminal = os.openpty()
            stdin = terminal[1]
        bringup = supervise.Process(argv, name="bringup", env=supervise.ros_env(domain), cwd=workdir,
                                    log_path=workdir / f"bringup-{label}.log",
                                    **({"stdin": stdin} if stdin is not None else {}))
        pids = _wait_for_pids(bringup, start_timeout)
        pids["bringup"] = bringup.pid
        if terminal is not None and not _wait_for_line(bringup, "press Space", start_timeout):
            return DrillResult(target, False, None, fault=fault, note="bringup offered no stop key")
        # A move under way: the newest command on the line is a motion (a drive, to freeze it).
        wanted = ("forward",) if fault == "freeze" else MOTION
        moving = robot.wait_for(lambda log: log and log[-1][1] in wanted and len(log) >= 3, start_timeout)
        if not moving:
            return DrillResult(target, False, None, fault=fault,
                               note=f"no move started within {start_timeout:g} s; see {bringup.log_path}")
        before = robot.snapshot()
        t_fault = time.monotonic()
        if fault == "kill":
            os.kill(pids[target], signal.SIGKILL)
        elif fault == "freeze":
            os.kill(pids[target], signal.SIGSTOP)
        else:
            os.write(terminal[0], b" ")
        mid_move = bool(before) and before[-1][1] in MOTION
        stop = robot.wait_for(lambda log: next((t for t, c in log if t >= t_fault and c == "stop"), None),
                              stop_timeout)
        result = DrillResult(target, mid_move, None if stop is None else stop - t_fault, fault=fault)
        if fault == "release" and stop is not None:
            _release_and_resume(result, robot, domain, bringup, stop)
        if fault == "key":
            # Latched: the graph runs on (the agent keeps choosing moves) and the robot stays still.
            _wait_for_line(bringup, "emergency stop (asked on", stop_timeout)
            time.sleep(1.0)   # a window for a motion byte that must not come
        if fault in ("key", "release"):
            bringup.interrupt()   # the stop key does not end the graph: Ctrl-C does
        deadline = time.monotonic() + gone_timeout
        while time.monotonic() < deadline and not all(supervise.gone(p) for p in pids.values()):
            time.sleep(0.05)
        result.left_running = sorted(name for name, pid in pids.items() if not supervise.gone(pid))
        if stop is not None and result.moved_after_stop is None:
            result.moved_after_stop = sum(1 for t, c in robot.snapshot() if t > stop and c in MOTION)
        result.exit_status = bringup.wait(max(deadline - time.monotonic(), 1.0))
        if fault == "freeze":
            result.aborted = bool(re.search(r"\[bringup\] episode \d+: aborted", bringup.output()))
        return result
    finally:
        if bringup is not None:
            bringup.kill()
            bringup.finish_output()
        robot.close()
        if terminal is not None:
            for fd in terminal:
                os.close(fd)
        if claim:
            claim.release()


def _wait_for_line(process: supervise.Process, text: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.alive():
        if text in process.output():
            return True
        time.sleep(0.05)
    return text in process.output()


def _release_and_resume(result: DrillResult, robot, domain: int, bringup: supervise.Process, stop: float) -> None:
    """The stop is engaged: release it, watch the line for three of the agent's move timeouts while the
    camera keeps showing the robot (no motion allowed), then resume the agent and time its next move."""
    import rclpy
    from std_srvs.srv import SetBool

    from gridnav_core import interfaces as ifc
    from gridnav_core.node import call_service, new_context, spin_in_background
    from rclpy.executors import SingleThreadedExecutor

    context = new_context(domain)
    node = rclpy.create_node("drill", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spin_in_background(executor, context)
    try:
        release = node.create_client(SetBool, ifc.ESTOP.absolute())
        call_service(release, SetBool.Request(data=False), 10.0)
        released = time.monotonic()
        time.sleep(3 * RELEASE_MOVE_TIMEOUT)   # the window is the measurement: motion in it would be the defect
        resume = node.create_client(SetBool, ifc.AGENT_PAUSE.absolute())
        resumed = time.monotonic()
        call_service(resume, SetBool.Request(data=False), 10.0)
        log = robot.snapshot()
        result.moved_after_stop = sum(1 for t, c in log if stop < t < released and c in MOTION)
        result.moved_after_release = sum(1 for t, c in log if released <= t < resumed and c in MOTION)
        after = robot.wait_for(lambda log: next((t for t, c in log if t >= resumed and c in MOTION), None), 30.0)
        result.resumed_after_s = None if after is None else after - resumed
    finally:
        rclpy.try_shutdown(context=context)
        node.destroy_node()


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
    ap.add_argument("--targets", nargs="+", default=list(TARGETS), choices=TARGETS, help="kill drill: whom to kill")
    ap.add_argument("--faults", nargs="+", default=list(FAULTS), choices=FAULTS,
                    help="kill (each target), freeze (the bridge), key (the stop key), release (key, release, resume)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", help="write a markdown table of the results here")
    args = ap.parse_args(argv)
    if not Path(args.policy).is_file():
        ap.error(f"no policy at {args.policy}")
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    plan = [(t, "kill") for t in args.targets] if "kill" in args.faults else []
    plan += [("firebird_bridge", f) for f in args.faults if f != "kill"]
    results = []
    try:
        for target, fault in plan:
            for i in range(args.repeat):
                r = run_drill(target, fault=fault, policy=str(Path(args.policy).resolve()))
                results.append(r)
                print(f"{fault} {target} #{i + 1}: {describe(r)}", flush=True)
    except KeyboardInterrupt:
        print("drill: stopped", file=sys.stderr)
        return 130
    if args.out:
        write_table(results, Path(args.out), " ".join(sys.argv[1:] if argv is None else argv))
    return 0 if all(passed(r) for r in results) else 1


def passed(r: DrillResult) -> bool:
    """What each fault must show: a stop, nothing left behind, and its own rule."""
    ok = r.stop_after_s is not None and not r.left_running and not r.moved_after_stop
    if r.fault == "freeze":
        ok = ok and r.exit_status == 1 and r.aborted
    if r.fault == "release":
        ok = ok and r.moved_after_release == 0 and r.resumed_after_s is not None
    return ok


def describe(r: DrillResult) -> str:
    text = (f"mid-move {r.mid_move}, stop after {'never' if r.stop_after_s is None else f'{r.stop_after_s:.3f} s'}, "
            f"motion bytes after it: {r.moved_after_stop}, left running: {', '.join(r.left_running) or 'none'}, "
            f"bringup exit {r.exit_status}")
    if r.fault == "freeze":
        text += f", episode reported aborted: {r.aborted}"
    if r.fault == "release":
        text += (f", motion bytes after the release: {r.moved_after_release}, next move "
                 f"{'never' if r.resumed_after_s is None else f'{r.resumed_after_s:.2f} s'} after the resume")
    return text + (f" {r.note}" if r.note else "")


FAULT_NAMES = {"kill": "SIGKILL of {target}", "freeze": "SIGSTOP of {target} mid-drive",
               "key": "Space on bringup's terminal", "release": "stop key, release, resume"}


def percentile(values: list[float], q: float) -> float:
    """The ``q`` quantile (0..1) by linear interpolation between the sorted values."""
    ordered = sorted(values)
    pos = (len(ordered) - 1) * q
    low = int(pos)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (pos - low)


def write_table(results: list[DrillResult], path: Path, command: str) -> None:
    import platform

    from gridnav_core import config as gconfig
    drive = float(gconfig.ros_parameters("firebird.yaml", "firebird_bridge")["drive_time_per_cell"])
    lines = ["# Fault drill: a process of the graph killed or frozen mid-move, and the stop key", "",
             f"Command: `ros2 run gridnav_bringup drill {command}`  ",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores; {time.strftime('%Y-%m-%d %H:%M')}.", "",
             "Stop times run from the fault (the kill, the SIGSTOP, the key written to bringup's terminal) to the "
             "first stop byte the robot's emulated firmware read. Cells driven: what a robot at the calibrated "
             f"speed (config/firebird.yaml, {drive:g} s per cell) drives in that time.", "",
             "| fault | drills | mid-move | stop after: median / p95 / max | cells driven (max) | motion bytes "
             "after the stop | bringup exit | what else | graph processes left |", "|---|---|---|---|---|---|---|---|---|"]
    for target, fault in dict.fromkeys((r.target, r.fault) for r in results):
        rs = [r for r in results if r.target == target and r.fault == fault]
        times = [r.stop_after_s for r in rs if r.stop_after_s is not None]
        shown = (f"{percentile(times, 0.5):.3f} / {percentile(times, 0.95):.3f} / {max(times):.3f} s"
                 if len(times) == len(rs) else f"{len(rs) - len(times)} of {len(rs)}: no stop")
        cells = f"{max(times) / drive:.2f}" if times and fault in ("freeze", "key") else ""
        exits = ", ".join(sorted({str(r.exit_status) for r in rs}))
        other = ""
        if fault == "freeze":
            other = f"episode reported aborted in {sum(r.aborted for r in rs)} of {len(rs)}"
        elif fault == "release":
            moved = sum(r.moved_after_release or 0 for r in rs)
            resumed = [r.resumed_after_s for r in rs if r.resumed_after_s is not None]
            other = (f"motion bytes between release and resume ({3 * RELEASE_MOVE_TIMEOUT:g} s, 3 move timeouts): "
                     f"{moved}; moving again after the resume in {len(resumed)} of {len(rs)}")
        left = sorted({n for r in rs for n in r.left_running})
        moved = sum(r.moved_after_stop or 0 for r in rs)
        lines.append(f"| {FAULT_NAMES[fault].format(target=target)} | {len(rs)} | {sum(r.mid_move for r in rs)} | "
                     f"{shown} | {cells} | {moved} | {exits} | {other} | {', '.join(left) or 'none'} |")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
