"""Loop latency between processes: camera frame to serial motor command, at 30 Hz.

    .venv/bin/python bench/loop_latency.py [--samples 300] [--sizes 640x512 320x256]

The real perception, agent and Firebird bridge run as processes; this script is the
camera and the robot. It publishes /camera/image_raw at 30 Hz and holds the slave end
of a pseudo-terminal that the bridge writes its motor bytes to. While a move is under
way its frames show no robot (perception publishes nothing for them); once the bridge
reports the move done and the agent's state delay has passed, the robot appears. The
first such frame is the one the agent acts on, so each sample is unambiguous: from
the moment that frame is published to the moment the move's first motor byte is read
from the pseudo-terminal. Writes docs/bench/loop_latency.md.
Goal (issue 4): p95 at most 15 ms.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import fragment
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import Image

from gridnav_bringup import supervise
from gridnav_core import config, image as image_codec, interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_core.node import new_context
from gridnav_sim.render import ArenaRenderer, RenderStyle

GOAL_P95_MS = 15.0
RATE = 30.0
MOTION_BYTES = {b"8", b"2", b"4", b"6"}


def make_policy(folder: Path) -> Path:
    from gridnav_agent.trainer import RunSettings, Trainer
    t = Trainer(RunSettings(scenario="fixed-dynamic", obstacles=2, episodes=100, preset="paper", eval_every=0,
                            test_episodes=10, run_dir=str(folder), tensorboard=False))
    while not t.done:
        t.train_for(5)
    return t.finish()


class SerialEnd:
    """The robot's end of the line: timestamps every byte the bridge writes, echoes it back."""

    def __init__(self):
        self.master, self.slave = os.openpty()
        self.path = os.ttyname(self.slave)
        self.bytes: list[tuple[float, bytes]] = []
        self.lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        while True:
            try:
                data = os.read(self.master, 64)
            except OSError:
                return
            now = time.perf_counter()
            with self.lock:
                self.bytes.extend((now, bytes([b])) for b in data)
            os.write(self.master, data)

    def first_motion_byte_after(self, t0: float):
        with self.lock:
            return next((t for t, b in self.bytes if t >= t0 and b in MOTION_BYTES), None)


def run(size: tuple[int, int], samples: int, policy: Path, domain: int) -> dict:
    width, height = size
    spec = GridSpec.from_config()
    renderer = ArenaRenderer(spec, RenderStyle.from_config(width=width, height=height))
    # The robot steps between two cells, so every move looks like one. When an episode ends
    # (the agent's step limit) the agent waits for the arena to be set up again: the script
    # then moves the robot to a pair of cells far away, as a person resetting the arena would.
    pairs = [((4, 4), (4, 5)), ((1, 7), (1, 8))]
    frames = {"none": renderer.background([(2, 2)])[:, :, ::-1].copy()}
    for p, pair in enumerate(pairs):
        for i, cell in enumerate(pair):
            frames[p, i] = renderer.render_cell(cell, 0.0, [(2, 2)])[:, :, ::-1].copy()
    msgs = {k: image_codec.fill(Image(), v, "bgr8") for k, v in frames.items()}
    serial = SerialEnd()
    env = supervise.ros_env(domain)
    delay = float(config.ros_parameters("agent_node.yaml", "agent")["state_delay"])
    logdir = os.environ.get("LOOP_LATENCY_LOGS")   # a folder to keep the nodes' output in, for diagnosis
    logs = {name: (Path(logdir) if logdir else Path(tempfile.mkdtemp())) / f"{name}-{width}x{height}.log"
            for name in ("perception", "agent", "firebird_bridge")}
    procs = [
        supervise.Process([supervise.find_executable("perception"), "--ros-args", "-p", f"image_width:={width}",
                           "-p", f"image_height:={height}",
                           "-p", f"arena_corners:=[0.0,0.0,{width}.0,0.0,{width}.0,{height}.0,0.0,{height}.0]"],
                          env=env, log_path=logs["perception"]),
        supervise.Process([supervise.find_executable("agent"), "--ros-args", "-p", f"policy:={policy}"],
                          env=env, log_path=logs["agent"]),
        supervise.Process([supervise.find_executable("firebird_bridge"), "--ros-args", "-p", f"port:={serial.path}",
                           "-p", "turn_time_per_45deg:=0.02", "-p", "drive_time_per_cell:=0.03",
                           "-p", "pause_after_turn:=0.0", "-p", "min_turn_time:=0.0", "-p", "cmd_timeout:=30.0"],
                          env=env, log_path=logs["firebird_bridge"]),
    ]
    ctx = new_context(domain)
    node = rclpy.create_node("loop_latency_camera", context=ctx)
    pub = node.create_publisher(Image, ifc.CAMERA_IMAGE.name, ifc.CAMERA_IMAGE.pub_qos())
    done = {"count": None, "at": 0.0}

    def on_done(msg):
        if msg.data != done["count"]:
            done["count"], done["at"] = msg.data, time.perf_counter()
    node.create_subscription(ifc.MOVE_DONE.msg_type, ifc.MOVE_DONE.name, on_done, ifc.MOVE_DONE.sub_qos())
    arrivals = {"grid_state": [], "action": []}   # when this process heard each hop, for the breakdown
    node.create_subscription(ifc.GRID_STATE.msg_type, ifc.GRID_STATE.name,
                             lambda m: arrivals["grid_state"].append(time.perf_counter()), ifc.GRID_STATE.sub_qos())
    node.create_subscription(ifc.ACTION.msg_type, ifc.ACTION.name,
                             lambda m: arrivals["action"].append(time.perf_counter()), ifc.ACTION.sub_qos())
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    def spin():
        try:
            while ctx.ok():
                executor.spin_once(0.01)
        except Exception:  # the context shut down under us at the end
            pass
    threading.Thread(target=spin, daemon=True).start()

    latencies, hops, late, move, pair = [], [], 0, 0, 0
    shown_at = None           # when the first robot frame of this move was published
    seen_count = None
    next_tick = time.perf_counter()
    deadline = time.perf_counter() + 60 + samples * 1.0
    try:
        while len(latencies) < samples and time.perf_counter() < deadline:
            now = time.perf_counter()
            if shown_at is not None:
                t_byte = serial.first_motion_byte_after(shown_at)
                if t_byte is not None:
                    latencies.append(t_byte - shown_at)
                    t_state = next((t for t in arrivals["grid_state"] if t >= shown_at), t_byte)
                    t_action = next((t for t in arrivals["action"] if t >= shown_at), t_byte)
                    hops.append((t_state - shown_at, t_action - t_state, t_byte - t_action))
                    shown_at = None
                    move += 1
                elif now - shown_at > 1.0:       # the agent let that frame pass (an episode ended): reset
                    late += 1
                    shown_at, seen_count, pair = None, None, 1 - pair
            ready = (done["count"] is not None and done["count"] != seen_count
                     and now - done["at"] > delay + 0.04)
            key = (pair, move % 2) if (ready or shown_at is not None) else "none"
            msg = msgs[key]
            stamp = time.time()
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp), int((stamp % 1) * 1e9)
            t_pub = time.perf_counter()
            pub.publish(msg)
            if key != "none" and shown_at is None:
                # The move this frame starts is done at the first /move_done count after this one
                # (read now: with a short move, it can come before the script reads the byte).
                shown_at, seen_count = t_pub, done["count"]
            next_tick += 1.0 / RATE
            time.sleep(max(0.0, next_tick - time.perf_counter()))
    finally:
        for p in procs:
            p.interrupt()
        for p in procs:
            p.stop(10.0)
            p.finish_output()
        rclpy.try_shutdown(context=ctx)
    if len(latencies) <= 5:
        raise SystemExit(f"loop_latency: only {len(latencies)} moves at {width}x{height} in the time allowed; "
                         "the agent stopped acting (is its policy or tracker waiting on something?)")
    ms = np.array(latencies[5:]) * 1e3   # the first few include discovery and warm-up
    hop_ms = np.median(np.array(hops[5:]) * 1e3, axis=0)
    return {"size": f"{width}x{height}", "samples": len(ms), "late": late, "hops": hop_ms.tolist(),
            "median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)),
            "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--sizes", nargs="+", default=["640x512", "320x256"])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        policy = make_policy(Path(tmp))
        results = []
        domain = supervise.claim_domain().domain   # a tools' domain (not the tests'), held against other experiments
        for size in args.sizes:
            w, h = (int(x) for x in size.split("x"))
            res = run((w, h), args.samples, policy, domain)
            results.append(res)
            print(f"{res['size']}: {res['samples']} samples, median {res['median']:.1f} ms, p95 {res['p95']:.1f} ms, "
                  f"p99 {res['p99']:.1f} ms, max {res['max']:.1f} ms ({res['late']} arena resets); median hops "
                  + " / ".join(f"{h:.1f}" for h in res["hops"]) + " ms", flush=True)
    lines = ["# Loop latency: camera frame to serial command", "",
             f"Command: `.venv/bin/python bench/loop_latency.py --samples {args.samples} --sizes {' '.join(args.sizes)}`  ",
             fragment.machine("Fast DDS (rmw_fastrtps_cpp)"), "",
             "Camera at 30 Hz (this script), perception, agent (infer mode) and Firebird bridge as separate "
             "processes, the bridge writing to a pseudo-terminal; from a frame's publication to the first motor "
             "byte read from the line.", "",
             "| frame size | samples | median | p95 | p99 | max | median hops: frame to /grid_state, to /action, to byte |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {r['size']} | {r['samples']} | {r['median']:.1f} ms | {r['p95']:.1f} ms | {r['p99']:.1f} ms | "
              f"{r['max']:.1f} ms | {r['hops'][0]:.1f} / {r['hops'][1]:.1f} / {r['hops'][2]:.1f} ms |" for r in results]
    first = results[0]
    lines += ["", f"Goal: p95 at most {GOAL_P95_MS:.0f} ms. At {first['size']}: p95 {first['p95']:.1f} ms, "
              f"{'met' if first['p95'] <= GOAL_P95_MS else 'NOT met'}."]
    for r in results[1:]:
        lines.append(f"At {r['size']}: p95 {r['p95']:.1f} ms, {'met' if r['p95'] <= GOAL_P95_MS else 'not met'}.")
    fragment.write("loop_latency.md", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
