"""bringup: the whole graph as separate processes, from one YAML file (config/bringup.yaml).

    ros2 run gridnav_bringup bringup [--episodes N] [--world grid|physical] [--mode serial|direct]
                                     [--policy PATH] [--time-scale K] [--domain-id D] [--config FILE]
                                     [--namespace /robot1]

By default: the sim in serial mode, perception, the agent in infer mode with
the newest ``runs/*/policy.pt`` under the current folder, and the Firebird
bridge on the sim's pseudo-terminal (read from the sim's ``serial port:``
line). Every node gets its parameters in a temporary ROS parameter file;
every line it prints comes out prefixed with its name.

The children are :class:`gridnav_bringup.supervise.Process` es: Ctrl-C
(SIGINT) or SIGTERM is forwarded to them, they are awaited with a deadline and
killed if they hang, and they cannot outlive bringup. If a child exits by itself, bringup
says which and how, stops the rest and exits 1. ``--episodes N`` stops the
graph after N episodes on /sim/episode, printing each. Exit status: 0 after a
clean stop, 1 after a failure, 2 for a configuration problem (no policy,
an unknown executable, a bad file).
"""

from __future__ import annotations

import argparse
import json
import re
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

from gridnav_core import config, interfaces as ifc
from gridnav_core.node import new_context, watch_lifeline

from . import supervise

BRINGUP_FILE = "bringup.yaml"
SIM = "sim"
BRIDGE = "firebird_bridge"   # the node that holds the robot's serial port
PORT_LINE = re.compile(r"serial port: (\S+)")
PLACEHOLDERS = ("{policy}", "{serial_port}")
TRAIN_HINT = ("train one first, for example\n"
              "    ros2 run gridnav_agent trainer --ros-args -p preset:=fast -p episodes:=20000 -p run_dir:=runs/fast\n"
              "  then start bringup in the folder that holds runs/, or pass --policy PATH")


class BringupError(Exception):
    """A configuration problem: bringup cannot start the graph (exit status 2)."""


# --------------------------------------------------------------------- planning
def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="bringup", description="Start sim, perception, agent and Firebird bridge "
                                 "as separate processes from config/bringup.yaml.")
    ap.add_argument("--episodes", type=int, default=None, help="stop after N episodes reported on /sim/episode")
    ap.add_argument("--world", choices=("grid", "physical"), help="the sim's world")
    ap.add_argument("--mode", choices=("serial", "direct"), help="the sim's mode (direct: no bridge)")
    ap.add_argument("--policy", help="the agent's policy file (default: newest runs/*/policy.pt here)")
    ap.add_argument("--time-scale", type=float, dest="time_scale",
                    help="run the world K times faster (the bridge's durations are divided by K)")
    ap.add_argument("--domain-id", type=int, dest="domain_id", help="ROS_DOMAIN_ID for every process")
    ap.add_argument("--config", help=f"the bringup file (default: config/{BRINGUP_FILE})")
    ap.add_argument("--namespace", default="",
                    help="run the whole graph under this namespace (/robot1: /robot1/grid_state, ...), "
                         "e.g. one robot of a fleet (docs/fleet.md)")
    args = ap.parse_args(argv)
    if args.episodes is not None and args.episodes < 1:
        ap.error("--episodes must be at least 1")
    if args.time_scale is not None and not args.time_scale > 0:
        ap.error("--time-scale must be positive")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        ap.error("--domain-id must be in 0..232")
    if args.namespace and not re.fullmatch(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*", args.namespace):
        ap.error(f"--namespace {args.namespace!r} is not a ROS namespace (like /robot1)")
    args.namespace = "/" + args.namespace.strip("/") if args.namespace else ""
    return args


def newest_policy(folder: Path) -> Path | None:
    found = [p for p in folder.glob("runs/*/policy.pt") if p.is_file()]
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


def load_file(args) -> tuple[Path, dict]:
    path = Path(args.config) if args.config else config.config_path(BRINGUP_FILE)
    try:
        data = config.read_yaml(path)
    except config.ConfigError as exc:
        raise BringupError(str(exc)) from None
    if not isinstance(data.get("nodes"), list) or not data["nodes"]:
        raise BringupError(f"{path}: 'nodes' must be a list of node entries")
    return path, data


def plan_graph(args, data: dict, path: Path, cwd: Path) -> tuple[list[dict], dict]:
    """The enabled node entries with their final parameters (placeholders for the port left in)."""
    entries, names = [], set()
    for i, entry in enumerate(data["nodes"]):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise BringupError(f"{path}: node entry {i} must be a mapping with a name")
        unknown = set(entry) - {"name", "executable", "command", "parameters", "modes", "enabled",
                                "time_scaled", "defaults_file"}
        if unknown:
            raise BringupError(f"{path}: node {entry['name']!r} has unknown keys {sorted(unknown)}")
        if entry["name"] in names:
            raise BringupError(f"{path}: two nodes are named {entry['name']!r}")
        names.add(entry["name"])
        if ("executable" in entry) == ("command" in entry):
            raise BringupError(f"{path}: node {entry['name']!r} needs exactly one of executable or command")
        entries.append(dict(entry, parameters=dict(entry.get("parameters") or {})))
    sim = next((e for e in entries if e["name"] == SIM), None)
    if sim is None:
        raise BringupError(f"{path}: no node named {SIM!r}; bringup needs the sim")
    for key, value in (("mode", args.mode), ("world", args.world), ("time_scale", args.time_scale)):
        if value is not None:
            sim["parameters"][key] = value
    sim_defaults = config.ros_parameters("sim.yaml", SIM)
    mode = sim["parameters"].get("mode", sim_defaults["mode"])
    scale = float(sim["parameters"].get("time_scale", sim_defaults["time_scale"]))
    if not scale > 0:
        raise BringupError(f"the sim's time_scale must be positive, got {scale}")
    settings = {"mode": mode, "time_scale": scale,
                "startup_timeout": float(data.get("startup_timeout", 30.0)),
                "shutdown_timeout": float(data.get("shutdown_timeout", 10.0)),
                "domain_id": args.domain_id if args.domain_id is not None else data.get("domain_id")}
    chosen = [e for e in entries if e.get("enabled", True) and mode in e.get("modes", (mode,))]
    if any(v == "{policy}" for e in chosen for v in e["parameters"].values()):
        settings["policy"] = resolve_policy(args.policy or data.get("policy"), cwd)
    for e in chosen:
        if e.get("time_scaled"):
            defaults = config.ros_parameters(e["defaults_file"], e["name"]) if e.get("defaults_file") else {}
            for key in e["time_scaled"]:
                value = e["parameters"].get(key, defaults.get(key))
                if not isinstance(value, (int, float)) or isinstance(value, bool):
                    raise BringupError(f"node {e['name']!r}: time-scaled parameter {key!r} has no number "
                                       f"(set it in {path} or its defaults_file)")
                e["parameters"][key] = float(value) / scale
        for key, value in e["parameters"].items():
            if value == "{policy}":
                e["parameters"][key] = str(settings["policy"])
        try:
            e["argv"] = ([supervise.find_executable(e["executable"])] if "executable" in e
                         else [str(a) for a in e["command"]])
        except supervise.SuperviseError as exc:
            raise BringupError(str(exc)) from None
    return chosen, settings


def resolve_policy(given, cwd: Path) -> Path:
    if given:
        policy = Path(given).expanduser()
        policy = policy if policy.is_absolute() else cwd / policy
        if not policy.is_file():
            raise BringupError(f"policy file {policy} does not exist; {TRAIN_HINT}")
        return policy
    policy = newest_policy(cwd)
    if policy is None:
        raise BringupError(f"no trained policy: no runs/*/policy.pt under {cwd} and no --policy given; {TRAIN_HINT}")
    return policy


# ------------------------------------------------------------------- processes
class Child:
    """One node's process; its output comes out prefixed with its name, and its serial port line is caught."""

    def __init__(self, spec: dict, params_file: Path, env: dict, out, lock: threading.Lock, width: int,
                 params: dict | None = None, namespace: str = ""):
        self.name = spec["name"]
        self.params = dict(params or {})
        self.port: str | None = None
        self.port_seen = threading.Event()
        self._out, self._lock, self._prefix = out, lock, f"[{self.name}]".ljust(width + 3)
        ns = ["-r", f"__ns:={namespace}"] if namespace else []
        self.process = supervise.Process(spec["argv"] + ["--ros-args", "--params-file", str(params_file), *ns],
                                         name=self.name, env=env, on_line=self._line)
        self.proc = self.process.proc

    def _line(self, line: str) -> None:
        if self.port is None:
            match = PORT_LINE.search(line)
            if match:
                self.port = match.group(1)
                self.port_seen.set()
        with self._lock:
            self._out.write(self._prefix + line)
            self._out.flush()

    def alive(self) -> bool:
        return self.process.alive()

    @property
    def expected_exit(self) -> bool:
        return self.process.interrupted

    @property
    def killed(self) -> bool:
        return self.process.killed

    def interrupt(self) -> None:
        self.process.interrupt()

    def finish_output(self) -> None:
        self.process.finish_output()


class Bringup:
    def __init__(self, args, out=sys.stdout):
        self.args = args
        self.out = out
        self.lock = threading.Lock()
        self.children: list[Child] = []
        self.stop_reason: str | None = None
        self.failed = False
        self.episodes: list[dict] = []
        self._signals = 0

    def say(self, text: str) -> None:
        with self.lock:
            self.out.write(f"[bringup] {text}\n")
            self.out.flush()

    # ------------------------------------------------------------------ run
    def run(self) -> int:
        cwd = Path.cwd()
        try:
            path, data = load_file(self.args)
            nodes, settings = plan_graph(self.args, data, path, cwd)
        except (BringupError, config.ConfigError) as exc:
            print(f"bringup: error: {exc}", file=sys.stderr)
            return 2
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)
        # Started by another supervisor (transfer, a test): stop cleanly when it is gone.
        watch_lifeline(on_lost=lambda: self._on_signal(signal.SIGTERM, None))
        env = supervise.ros_env(settings["domain_id"])
        width = max(len(n["name"]) for n in nodes)
        if "policy" in settings:
            self.say(f"policy {settings['policy']}")
        with tempfile.TemporaryDirectory(prefix="gridnav-bringup-") as tmp:
            try:
                self._start(nodes, settings, Path(tmp), env, width)
                if self.stop_reason is None:
                    self._watch(env)
            finally:
                self._shutdown(settings["shutdown_timeout"])
        self._summary()
        return 1 if self.failed else 0

    def _start(self, nodes, settings, tmp: Path, env, width) -> None:
        port = None
        for spec in nodes:
            if self.stop_reason is not None:
                return
            params = dict(spec["parameters"])
            if any(v == "{serial_port}" for v in params.values()):
                if port is None:
                    port = self._wait_for_port(settings["startup_timeout"])
                    if port is None:
                        return
                params = {k: (port if v == "{serial_port}" else v) for k, v in params.items()}
            params_file = supervise.write_params_file(tmp / f"{spec['name']}.yaml", params)
            child = Child(dict(spec), params_file, env, self.out, self.lock, width, params,
                          getattr(self.args, "namespace", ""))
            self.children.append(child)
            shown = " ".join(f"{k}:={v}" for k, v in params.items())
            self.say(f"started {spec['name']} (pid {child.proc.pid}): {Path(spec['argv'][0]).name}"
                     + (f" {shown}" if shown else ""))

    def _wait_for_port(self, timeout: float) -> str | None:
        sim = next(c for c in self.children if c.name == SIM)
        deadline = time.monotonic() + timeout
        while not sim.port_seen.wait(0.1):
            if self.stop_reason is not None:
                return None
            if not sim.alive():
                self._fail(f"{SIM} exited with status {sim.proc.returncode} before it opened its serial port")
                return None
            if time.monotonic() > deadline:
                self._fail(f"{SIM} printed no 'serial port:' line within {timeout:g} s")
                return None
        self.say(f"{SIM}'s serial port is {sim.port}")
        return sim.port

    def _watch(self, env) -> None:
        """Until Ctrl-C, a child's exit, or the episodes asked for."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        domain = env.get("ROS_DOMAIN_ID")
        context = new_context(int(domain) if domain else None)
        node = rclpy.create_node("bringup", context=context, namespace=getattr(self.args, "namespace", "") or None)
        node.create_subscription(ifc.SIM_EPISODE.msg_type, ifc.SIM_EPISODE.name, self._on_episode,
                                 ifc.SIM_EPISODE.sub_qos())
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            while self.stop_reason is None:
                for child in self.children:
                    if not child.alive():
                        if child.name == BRIDGE:
                            self._stop_robot(child)   # the bridge can no longer send its parting stop
                        self._fail(f"{child.name} exited unexpectedly with status {child.proc.returncode}; "
                                   "stopping the others")
                        break
                else:
                    executor.spin_once(timeout_sec=0.1)
                    if self.args.episodes is not None and len(self.episodes) >= self.args.episodes:
                        self.stop_reason = f"{len(self.episodes)} episodes done"
        finally:
            executor.shutdown(0.5)
            node.destroy_node()
            rclpy.try_shutdown(context=context)

    def _stop_robot(self, bridge: Child) -> None:
        """Send the stop byte down the robot's serial line, as the bridge would have on its way out.

        The stock firmware has no watchdog: a bridge killed mid-move leaves the last motion byte
        in force. bringup knows the port and the byte map, so it sends the stop itself.
        """
        from gridnav_firebird.link import SerialLink, SerialLinkError
        from gridnav_firebird.protocol import BRIDGE_FILE, ByteMap, ProtocolError

        params = {**config.ros_parameters(BRIDGE_FILE, BRIDGE), **bridge.params}
        try:
            link = SerialLink(str(params["port"]), int(params["baud"]))
            with link:
                link.write(ByteMap.from_parameters(params).stop)
        except (SerialLinkError, ProtocolError, KeyError, ValueError) as exc:
            self.say(f"{BRIDGE} is gone and the stop could not be sent: {exc}")
            return
        self.say(f"{BRIDGE} is gone: sent the stop byte to {params['port']} in its place")

    def _on_episode(self, msg) -> None:
        try:
            record = json.loads(msg.data)
            number = int(record["episode"])
        except (ValueError, KeyError, TypeError):
            self.say(f"unreadable /sim/episode message: {msg.data[:200]!r}")
            return
        if any(e["episode"] == number for e in self.episodes):
            return
        self.episodes.append(record)
        total = f"/{self.args.episodes}" if self.args.episodes else ""
        cost, optimal = record.get("cost", float("nan")), record.get("optimal_cost", float("nan"))
        self.say(f"episode {number}{total}: {record.get('outcome')} after {record.get('moves')} moves, "
                 f"cost {cost:.2f} (optimal {optimal:.2f})")

    def _on_signal(self, signum, frame) -> None:
        self._signals += 1
        if self._signals == 1:
            self.stop_reason = f"{signal.Signals(signum).name} received"
        else:  # a second Ctrl-C: no more waiting
            for child in self.children:
                child.process.kill()

    def _fail(self, text: str) -> None:
        self.say(text)
        self.failed = True
        if self.stop_reason is None:
            self.stop_reason = text

    # ------------------------------------------------------------- shutdown
    def _shutdown(self, timeout: float) -> None:
        if self.stop_reason:
            self.say(f"stopping ({self.stop_reason})")
        # Everything but the sim first: the bridge's parting stop byte needs the sim's serial line.
        first = [c for c in self.children if c.name != SIM]
        last = [c for c in self.children if c.name == SIM]
        for group in (first, last):
            for child in group:
                child.interrupt()
            deadline = time.monotonic() + timeout
            for child in group:
                if child.process.wait(max(deadline - time.monotonic(), 0.0)) is None:
                    self.say(f"{child.name} did not exit within {timeout:g} s of SIGINT; killing it")
                    child.process.kill()
                    self.failed = True
        for child in self.children:
            child.finish_output()
            rc = child.proc.returncode
            if rc != 0 and child.expected_exit and not child.killed:
                self.say(f"{child.name} exited with status {rc} on shutdown")
                self.failed = True

    def _summary(self) -> None:
        if self.episodes:
            outcomes = [e.get("outcome") for e in self.episodes]
            parts = ", ".join(f"{outcomes.count(o)} {o}" for o in ("success", "collision", "timeout"))
            self.say(f"{len(outcomes)} episodes: {parts}")
        statuses = ", ".join(f"{c.name} {c.proc.returncode}" for c in self.children)
        if statuses:
            self.say(f"exit statuses: {statuses}")


def main(argv=None) -> int:
    return Bringup(parse_args(argv)).run()


if __name__ == "__main__":
    raise SystemExit(main())
