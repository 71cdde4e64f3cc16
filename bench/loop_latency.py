"""Loop latency: camera frame to serial motor command, at 30 Hz, with the nodes apart and composed.

    .venv/bin/python bench/loop_latency.py [--samples 300] [--sizes 640x512 320x256]
        [--modes separate composed]
    .venv/bin/python bench/loop_latency.py --console [--rounds 4]   (with and without the lab console, interleaved)

The real perception, agent and Firebird bridge run; this script is the camera and the
robot. It publishes /camera/image_raw at 30 Hz and holds the slave end of a
pseudo-terminal that the bridge writes its motor bytes to. While a move is under way its
frames show no robot (perception publishes nothing for them); once the bridge reports the
move done and the agent's state delay has passed, the robot appears. The first such frame
is the one the agent acts on, so each sample is unambiguous: from the moment that frame is
sent to the moment the move's first motor byte is read from the pseudo-terminal.
*separate*: perception and the agent are processes of their own; *composed*: they are
nodes of this process, in the camera's executor (what the container runs). Writes
docs/bench/loop_latency.md. Goal (issue 12): p95 at most 15 ms at 640x512.

``--console``: each size and mode runs ``--rounds`` times each without the lab console, with it
and a headless Chromium holding its page (the console reads, scales and encodes every camera
frame and the browser draws it), and with it and a page but no camera (``camera_width:=0``),
one after the other in turns, and the samples of each are pooled; writes
docs/bench/loop_latency_console.md. Goal (issue 25):
p95 at most 1 ms more with the console. Needs Chromium and Selenium (``make test-console``).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from pathlib import Path

import fragment
import numpy as np
import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import Image

from gridnav_bringup import supervise
from gridnav_core import composition, config, image as image_codec, interfaces as ifc
from gridnav_core.container import known_nodes
from gridnav_core.gridworld import GridSpec
from gridnav_core.node import new_context, spin_in_background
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


class BenchCamera:
    """The camera: a 30 Hz timer in the executor that holds every node of this process.

    While a move is under way its frames show no robot; once the move is done and the agent's
    state delay has passed, the robot appears, and the first such frame starts a sample, which
    ends at the move's first motor byte on the line. In the composed mode the frame goes to
    perception as an array (gridnav_core.composition), as the sim and the camera node hand it
    to a perception node of their own process.
    """

    def __init__(self, node, frames: dict, serial: SerialEnd, delay: float, composed: bool):
        self.node, self.frames, self.serial, self.delay = node, frames, serial, delay
        self.pub = node.create_publisher(Image, ifc.CAMERA_IMAGE.name, ifc.CAMERA_IMAGE.pub_qos())
        self.topic = self.pub.topic_name
        self.withdraw = composition.offer(self.topic) if composed else (lambda: None)
        self.msgs = {k: image_codec.fill(Image(), v, "bgr8") for k, v in frames.items()}
        self.done = {"count": None, "at": 0.0}
        self.arrivals: list[float] = []   # /grid_state, for the hop breakdown
        node.create_subscription(ifc.MOVE_DONE.msg_type, ifc.MOVE_DONE.name, self._on_done, ifc.MOVE_DONE.sub_qos())
        states = node.create_subscription(ifc.GRID_STATE.msg_type, ifc.GRID_STATE.name,
                                          lambda m: self.arrivals.append(time.perf_counter()),
                                          ifc.GRID_STATE.sub_qos())
        if composed:   # the state goes to the agent as an array too: time it there (the subscription keeps
            # perception publishing for readers outside the process, as it would for a viewer)
            self.detach = composition.attach(states.topic_name, lambda *v: self.arrivals.append(time.perf_counter()))
        else:
            self.detach = lambda: None
        self.lock = threading.Lock()
        self.latencies: list[float] = []
        self.hops: list[tuple[float, float]] = []
        self.late = self.move = self.pair = 0
        self.shown_at = None       # when the first robot frame of this move went out
        self.seen_count = None
        node.create_timer(1.0 / RATE, self._on_tick)

    def _on_done(self, msg) -> None:
        if msg.data != self.done["count"]:
            self.done["count"], self.done["at"] = msg.data, time.perf_counter()

    def _on_tick(self) -> None:
        now = time.perf_counter()
        if self.shown_at is not None:
            t_byte = self.serial.first_motion_byte_after(self.shown_at)
            if t_byte is not None:
                t_state = next((t for t in self.arrivals if t >= self.shown_at), t_byte)
                with self.lock:
                    self.latencies.append(t_byte - self.shown_at)
                    self.hops.append((t_state - self.shown_at, t_byte - t_state))
                self.arrivals.clear()
                self.shown_at = None
                self.move += 1
            elif now - self.shown_at > 1.0:       # the agent let that frame pass (an episode ended): reset
                self.late += 1
                self.shown_at, self.seen_count, self.pair = None, None, 1 - self.pair
        ready = (self.done["count"] is not None and self.done["count"] != self.seen_count
                 and now - self.done["at"] > self.delay + 0.04)
        key = (self.pair, self.move % 2) if (ready or self.shown_at is not None) else "none"
        starts = key != "none" and self.shown_at is None
        if starts:
            # The move this frame starts is done at the first /move_done count after this one
            # (read now: with a short move, it can come before this reads the byte).
            self.arrivals.clear()
            self.shown_at, self.seen_count = time.perf_counter(), self.done["count"]
        stamp = time.time_ns()
        if composition.deliver(self.topic, self.frames[key], stamp) == 0 or composition.readers_elsewhere(
                self.topic, self.pub.get_subscription_count()):
            msg = self.msgs[key]
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            self.pub.publish(msg)


class ConsolePage:
    """The lab console's node and a headless Chromium on its page, for as long as a run lasts."""

    def __init__(self, env: dict, log: Path, camera: bool = True):
        import sys

        sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test_console"))
        from console_session import URL_LINE, chromium

        self.process = supervise.Process([supervise.find_executable("console"), "--ros-args", "-p", "port:=-1",
                                          *([] if camera else ["-p", "camera_width:=0"])], env=env, log_path=log)
        deadline = time.monotonic() + 60
        while not (match := URL_LINE.search(self.process.output())):
            if time.monotonic() > deadline or not self.process.alive():
                raise SystemExit(f"loop_latency: the console did not start:\n{self.process.output()[-2000:]}")
            time.sleep(0.05)
        self.profile = tempfile.mkdtemp(prefix="gridnav-chromium-")
        self.driver = chromium(Path(self.profile))
        self.driver.get(match.group(1))
        deadline = time.monotonic() + 60   # the page connected (and drawing frames) before the samples count
        while not (self.frames() >= 5 if camera else self.driver.execute_script("return window.gridnavConsole.connected")):
            if time.monotonic() > deadline:
                raise SystemExit("loop_latency: the console's page did not connect (or draw a frame) within 60 s")
            time.sleep(0.1)

    def frames(self) -> int:
        return int(self.driver.execute_script("return window.gridnavConsole.frames"))

    def close(self) -> None:
        self.driver.quit()
        self.process.interrupt()
        self.process.stop(10.0)
        self.process.finish_output()


def run(size: tuple[int, int], samples: int, policy: Path, domain: int, composed: bool,
        console: str | None = None) -> dict:
    """One run; ``console``: None (no console), "camera" (the console and a page showing the camera) or
    "no camera" (the console with camera_width 0: the page shows everything but the camera)."""
    width, height = size
    spec = GridSpec.from_config()
    renderer = ArenaRenderer(spec, RenderStyle.from_config(width=width, height=height))
    # The robot steps between two cells, so every move looks like one. When an episode ends
    # (the agent's step limit) the agent waits for the arena to be set up again: the camera
    # then moves the robot to a pair of cells far away, as a person resetting the arena would.
    pairs = [((4, 4), (4, 5)), ((1, 7), (1, 8))]
    frames = {"none": renderer.background([(2, 2)])[:, :, ::-1].copy()}
    for p, pair in enumerate(pairs):
        for i, cell in enumerate(pair):
            frames[p, i] = renderer.render_cell(cell, 0.0, [(2, 2)])[:, :, ::-1].copy()
    serial = SerialEnd()
    env = supervise.ros_env(domain)
    delay = float(config.ros_parameters("agent_node.yaml", "agent")["state_delay"])
    mode = "composed" if composed else "separate"
    logdir = os.environ.get("LOOP_LATENCY_LOGS")   # a folder to keep the nodes' output in, for diagnosis
    logs = {name: (Path(logdir) if logdir else Path(tempfile.mkdtemp())) / f"{name}-{width}x{height}-{mode}.log"
            for name in ("perception", "agent", "firebird_bridge", "console")}
    perception_params = {"image_width": width, "image_height": height,
                         "arena_corners": [0.0, 0.0, float(width), 0.0, float(width), float(height), 0.0, float(height)]}
    agent_params = {"policy": str(policy)}
    bridge = ["-p", f"port:={serial.path}", "-p", "turn_time_per_45deg:=0.02", "-p", "drive_time_per_cell:=0.03",
              "-p", "pause_after_turn:=0.0", "-p", "min_turn_time:=0.0", "-p", "cmd_timeout:=30.0"]
    procs = [supervise.Process([supervise.find_executable("firebird_bridge"), "--ros-args", *bridge],
                               env=env, log_path=logs["firebird_bridge"])]
    args: list[str] = []
    if composed:
        # Perception and the agent in this process, one executor with the camera: what
        # `ros2 run gridnav_core container perception agent` runs.
        params = Path(tempfile.mkdtemp()) / "params.yaml"
        params.write_text(yaml.safe_dump({"perception": {"ros__parameters": perception_params},
                                          "agent": {"ros__parameters": agent_params}}))
        args = ["--ros-args", "--params-file", str(params)]
    else:
        def ros_args(values):
            return [x for k, v in values.items() for x in ("-p", f"{k}:={json.dumps(v)}")]
        procs += [supervise.Process([supervise.find_executable("perception"), "--ros-args", *ros_args(perception_params)],
                                    env=env, log_path=logs["perception"]),
                  supervise.Process([supervise.find_executable("agent"), "--ros-args", *ros_args(agent_params)],
                                    env=env, log_path=logs["agent"])]
    ctx = new_context(domain, args=args)
    node = rclpy.create_node("loop_latency_camera", context=ctx)
    nodes = [node]
    if composed:
        nodes += [known_nodes()[name].load()(context=ctx) for name in ("perception", "agent")]
    camera = BenchCamera(node, frames, serial, delay, composed)
    executor = SingleThreadedExecutor(context=ctx)
    for n in nodes:
        executor.add_node(n)

    spinner = spin_in_background(executor, ctx, period=0.01)
    page = ConsolePage(env, logs["console"], camera=console == "camera") if console else None
    deadline = time.perf_counter() + 60 + samples * 1.0
    try:
        while time.perf_counter() < deadline:
            with camera.lock:
                if len(camera.latencies) >= samples:
                    break
            time.sleep(0.05)
    finally:
        shown = page.frames() if page is not None else None
        if page is not None:
            page.close()
        for p in procs:
            p.interrupt()
        for p in procs:
            p.stop(10.0)
            p.finish_output()
        camera.withdraw()
        rclpy.try_shutdown(context=ctx)
        spinner.join(5.0)
        # The composition registry is process-wide: the composed nodes and the camera leave it,
        # or the next run's frames and states would also reach these dead nodes.
        for n in nodes[1:]:
            getattr(n, "close", lambda: None)()
            n.destroy_node()
        camera.detach()
    with camera.lock:
        latencies, hops = list(camera.latencies), list(camera.hops)
    if len(latencies) <= 5:
        raise SystemExit(f"loop_latency: only {len(latencies)} moves at {width}x{height} ({mode}) in the time "
                         "allowed; the agent stopped acting (is its policy or tracker waiting on something?)")
    ms = np.array(latencies[5:]) * 1e3   # the first few include discovery and warm-up
    hop_ms = np.median(np.array(hops[5:]) * 1e3, axis=0)
    return {"size": f"{width}x{height}", "mode": mode, "samples": len(ms), "late": camera.late, "ms": ms.tolist(),
            "console": console, "frames_shown": shown,
            "hops": hop_ms.tolist(), "median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)),
            "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


#: A default participant profile that sets nothing: Fast DDS's builtin transports.
BUILTIN_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="builtin" is_default_profile="true"><rtps/></participant>
  </profiles>
</dds>
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--sizes", nargs="+", default=["640x512", "320x256"])
    parser.add_argument("--modes", nargs="+", choices=("separate", "composed"), default=["separate", "composed"])
    parser.add_argument("--fastdds-profile", metavar="XML", default="",
                        help="every process reads this Fast DDS profile (config/fastdds.xml: frames through shared "
                             "memory); writes docs/bench/loop_latency_profile.md instead. 'builtin': Fast DDS's own "
                             "transports on every interface, as before gridnav's localhost profile "
                             "(docs/bench/loop_latency_builtin.md)")
    parser.add_argument("--console", action="store_true",
                        help="with and without the lab console and a page in Chromium, interleaved "
                             "(docs/bench/loop_latency_console.md)")
    parser.add_argument("--rounds", type=int, default=4, help="with --console: runs of each, taken in turns")
    parser.add_argument("--raw-json", metavar="FILE", help=argparse.SUPPRESS)   # bench/transport_profiles.py's chunks
    args = parser.parse_args()
    if args.console:
        return console_comparison(args)
    with tempfile.TemporaryDirectory() as tmp:
        if args.fastdds_profile == "builtin":   # a default profile that changes nothing: Fast DDS's own transports
            builtin = Path(tmp) / "builtin.xml"
            builtin.write_text(BUILTIN_PROFILE)
            os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(builtin)
        elif args.fastdds_profile:   # before any participant exists, here or in a child (they inherit it)
            os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(Path(args.fastdds_profile).resolve())
        policy = make_policy(Path(tmp))
        results = []
        domain = supervise.claim_domain().domain   # a tools' domain (not the tests'), held against other experiments
        for size in args.sizes:
            for mode in args.modes:
                w, h = (int(x) for x in size.split("x"))
                res = run((w, h), args.samples, policy, domain, composed=mode == "composed")
                results.append(res)
                print(f"{res['size']} {res['mode']}: {res['samples']} samples, median {res['median']:.1f} ms, "
                      f"p95 {res['p95']:.1f} ms, p99 {res['p99']:.1f} ms, max {res['max']:.1f} ms ({res['late']} arena resets); median hops "
                      + " / ".join(f"{h:.1f}" for h in res["hops"]) + " ms", flush=True)
    if args.raw_json:   # one chunk of an interleaved comparison: the samples, no document
        Path(args.raw_json).write_text(json.dumps(results))
        return 0
    modes = " ".join(args.modes)
    profile = f" --fastdds-profile {args.fastdds_profile}" if args.fastdds_profile else ""
    builtin = args.fastdds_profile == "builtin"
    title = ("Loop latency with Fast DDS's own transports (before gridnav's localhost profile)" if builtin
             else "Loop latency with gridnav's Fast DDS profile (opt-in)" if profile
             else "Loop latency: camera frame to serial command")
    lines = [f"# {title}", "",
             f"Command: `.venv/bin/python bench/loop_latency.py --samples {args.samples} --sizes {' '.join(args.sizes)}"
             f" --modes {modes}{profile}`  ",
             fragment.machine("Fast DDS (rmw_fastrtps_cpp)"), "",
             "Camera at 30 Hz (this script), perception, agent (infer mode) and the Firebird bridge writing to a "
             "pseudo-terminal; from a frame's publication to the first motor byte read from the line. "
             "*separate*: perception and the agent are processes of their own (bringup's default), the frame "
             "travels as a ROS message. *composed*: perception and the agent are nodes of the camera's process "
             "with one executor (`bringup --compose`, `ros2 run gridnav_core container perception agent`), the "
             "frame and the grid state go from node to node as arrays; the bridge is a process of its own in both. "
             "The agent's decision runs its network in NumPy (gridnav_agent.networks.NumpyForward). "
             + ("Fast DDS's own transports (shared memory with its 512 KiB segment, UDPv4 on every interface): "
                "what every gridnav process used before the localhost profile (docs/security.md)." if builtin else
                "Every process reads the Fast DDS profile named (config/fastdds.xml: a 4 MiB shared-memory segment, "
                "so a frame does not go over loopback UDP in fragments, and UDP on loopback only; not the default, "
                "docs/interfaces.md)." if profile else
                "gridnav's default Fast DDS profile (config/fastdds_localhost.xml: shared memory with Fast DDS's "
                "512 KiB segment, UDP on the loopback interface only, docs/security.md); a frame bigger than the "
                "segment goes over loopback UDP. `--fastdds-profile config/fastdds.xml` measures the opt-in profile "
                "(loop_latency_profile.md), `--fastdds-profile builtin` Fast DDS's own transports "
                "(loop_latency_builtin.md)."),
             "",
             "| frame size | mode | samples | median | p95 | p99 | max | median hops: frame to grid state, to byte |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['size']} | {r['mode']} | {r['samples']} | {r['median']:.1f} ms | {r['p95']:.1f} ms | "
              f"{r['p99']:.1f} ms | {r['max']:.1f} ms | {r['hops'][0]:.1f} / {r['hops'][1]:.1f} ms |" for r in results]
    lines += ["", f"Goal: p95 at most {GOAL_P95_MS:.0f} ms at 640x512 and 30 Hz."]
    for r in results:
        lines.append(f"- {r['size']}, {r['mode']}: p95 {r['p95']:.1f} ms, "
                     f"{'met' if r['p95'] <= GOAL_P95_MS else 'NOT met'}.")
    fragment.write("loop_latency_builtin.md" if builtin else "loop_latency_profile.md" if profile
                   else "loop_latency.md", lines)
    return 0


GOAL_CONSOLE_MS = 1.0


CONDITIONS = (None, "camera", "no camera")


def console_comparison(args) -> int:
    """Each size and mode without the console, with it and a page showing the camera, and with it and a page
    without the camera: ``--rounds`` runs of each, in turns, samples pooled."""
    per_run = max(20, args.samples // args.rounds)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        policy = make_policy(Path(tmp))
        domain = supervise.claim_domain().domain
        for size in args.sizes:
            w, h = (int(x) for x in size.split("x"))
            for mode in args.modes:
                pooled = {c: [] for c in CONDITIONS}
                shown = []
                for r in range(args.rounds):
                    for condition in CONDITIONS:
                        res = run((w, h), per_run, policy, domain, composed=mode == "composed", console=condition)
                        pooled[condition] += res["ms"]
                        if condition == "camera":
                            shown.append(res["frames_shown"])
                        print(f"{size} {mode} round {r + 1}, {name(condition)}: {res['samples']} samples, "
                              f"p95 {res['p95']:.1f} ms", flush=True)
                stats = {c: (np.median(v), np.percentile(v, 95), np.max(v), len(v)) for c, v in pooled.items()}
                rows.append((size, mode, stats, shown))
    lines = ["# Loop latency with and without the lab console", "",
             f"Command: `.venv/bin/python bench/loop_latency.py --console --rounds {args.rounds} --samples "
             f"{args.samples} --sizes {' '.join(args.sizes)} --modes {' '.join(args.modes)}`  ",
             fragment.machine("Fast DDS (rmw_fastrtps_cpp)", "headless Chromium (Debian) through Selenium"), "",
             "The loop of loop_latency.md (camera at 30 Hz, perception, agent, Firebird bridge; frame to first motor "
             f"byte), in turns without the console, with it and a page showing the camera, and with it and a page "
             f"without the camera (`camera_width:=0`): {args.rounds} runs of each of {per_run} samples (the first 5 "
             "of each run dropped), pooled. With the camera, the console node reads every camera frame (a second "
             "reader of 1 MB frames), scales it to 480 pixels wide, encodes it as JPEG and sends it to a headless "
             "Chromium that holds the page and draws it; without, it reads only the small topics. All on the same "
             "2 cores as the loop.", "",
             "| frame size | mode | console | samples | median | p95 | max | page frames drawn |",
             "|---|---|---|---|---|---|---|---|"]
    verdicts = []
    for size, mode, stats, shown in rows:
        for condition in CONDITIONS:
            med, p95, mx, n = stats[condition]
            lines.append(f"| {size} | {mode} | {name(condition)} | {n} | {med:.1f} ms | {p95:.1f} ms | {mx:.1f} ms | "
                         f"{sum(shown) if condition == 'camera' else ''} |")
        for condition in CONDITIONS[1:]:
            more = stats[condition][1] - stats[None][1]
            verdicts.append(f"- {size}, {mode}, {name(condition)}: p95 {more:+.1f} ms against without: "
                            f"{'met' if more <= GOAL_CONSOLE_MS else 'NOT met'}.")
    lines += ["", f"Goal: p95 at most {GOAL_CONSOLE_MS:g} ms more with the console.", *verdicts]
    fragment.write("loop_latency_console.md", lines)
    return 0


def name(condition: str | None) -> str:
    return "without" if condition is None else f"with, {condition}"


if __name__ == "__main__":
    raise SystemExit(main())
