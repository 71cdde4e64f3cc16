"""bringup: the whole graph as separate processes, from one YAML file (config/bringup.yaml).

    ros2 run gridnav_bringup bringup [--episodes N] [--world grid|physical] [--mode serial|direct]
                                     [--policy PATH] [--time-scale K] [--domain-id D] [--config FILE]
                                     [--namespace /robot1] [--record DIR] [--foxglove [PORT]]
                                     [--camera SOURCE --port /dev/ttyUSB0] [--compose]

By default: the sim in serial mode, perception, the agent in infer mode with
the newest ``runs/*/policy.pt`` under the current folder, and the Firebird
bridge on the sim's pseudo-terminal (read from the sim's ``serial port:``
line). Every node gets its parameters in a temporary ROS parameter file;
every line it prints comes out prefixed with its name. ``--camera SOURCE
--port PORT``: the real-robot graph instead, the camera node on SOURCE and
the bridge on the robot's serial port, no sim. ``--foxglove [PORT]`` adds
the viz node (RViz topics, a Foxglove WebSocket server); ``--record DIR``
records the session as a rosbag2 bag (``ros2 bag record``), started first and
stopped last; ``--compose`` runs the frames' producer, perception and the agent in one
process. These four are modes, each declared once in :mod:`gridnav_bringup.modes`
(what it turns on, leaves out, sets, fills and refuses); :func:`plan_graph` applies them.

The children are :class:`gridnav_bringup.supervise.Process` es: Ctrl-C
(SIGINT) or SIGTERM is forwarded to them, they are awaited with a deadline and
killed if they hang, and they cannot outlive bringup. If a child exits by itself, bringup
says which and how, stops the rest and exits 1. The bridge beats a heartbeat to bringup; when
it stops (a frozen or hung bridge), bringup sends the robot's stop byte itself, reports the
episode under way as ``aborted``, kills the bridge, stops the rest and exits 1. In a terminal,
Space engages the bridge's latched emergency stop (docs/bringup.md, "Stopping the robot"). ``--episodes N`` stops the
graph after N episodes on /sim/episode (/agent/episode without the sim), printing each. Exit status: 0 after a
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

import yaml

from gridnav_core import config, interfaces as ifc
from gridnav_core.managed import FAILED_LINE, WAITING_LINE
from gridnav_core.node import new_context, watch_lifeline

from . import lifecycle
from . import modes
from . import safety
from . import supervise
from .modes import RECORDER, SIM, BringupError

BRINGUP_FILE = "bringup.yaml"
BRIDGE = "firebird_bridge"   # the node that holds the robot's serial port
DEACTIVATE_TIMEOUT = 3.0     # s a managed node gets to answer its deactivate on the way down
PORT_LINE = re.compile(r"serial port: (\S+)")
# What a recorder prints for each topic it subscribes to: ros2_lite, rosbag2.
RECORDING_LINE = re.compile(r"\brecording (/\S+) \(|Subscribed to topic '(/[^']+)'")
ENTRY_KEYS = {"name", "executable", "command", "arguments", "parameters", "modes", "enabled", "time_scaled",
              "defaults_file", "ros_args", "pause_service", "record_first", "heartbeat", "lifecycle"}
TRAIN_HINT = ("train one first, for example\n"
              "    ros2 run gridnav_agent trainer --ros-args -p preset:=fast -p episodes:=20000 -p run_dir:=runs/fast\n"
              "  then start bringup in the folder that holds runs/, or pass --policy PATH")
#: The same for the on-board graph (its agent reads the on-board state: an onboard policy).
ONBOARD_TRAIN_HINT = ("train an onboard policy first, for example\n"
                      "    ros2 run gridnav_agent trainer --ros-args -p preset:=onboard -p max_obstacles:=24 "
                      "-p run_dir:=runs/onboard\n  then pass --policy runs/onboard/policy.pt")


# --------------------------------------------------------------------- planning
def parser(declared=modes.MODES) -> argparse.ArgumentParser:
    """bringup's options: its own, then the modes' (``declared``: the modes there are)."""
    ap = argparse.ArgumentParser(prog="bringup", description="Start sim, perception, agent and Firebird bridge "
                                 "as separate processes from config/bringup.yaml.")
    ap.add_argument("--episodes", type=int, default=None,
                    help="stop after N episodes reported on /sim/episode (/agent/episode without the sim)")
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
    modes.add_options(ap, declared)
    return ap


def parse_args(argv=None, declared=modes.MODES) -> argparse.Namespace:
    ap = parser(declared)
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
    problem = modes.check_options(args, declared)
    if problem:
        ap.error(problem)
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


def read_entries(data: dict, path: Path) -> list[dict]:
    """The bringup file's node entries, checked, each with a copy of its parameters."""
    entries, names = [], set()
    for i, entry in enumerate(data["nodes"]):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise BringupError(f"{path}: node entry {i} must be a mapping with a name")
        unknown = set(entry) - ENTRY_KEYS
        if unknown:
            raise BringupError(f"{path}: node {entry['name']!r} has unknown keys {sorted(unknown)}")
        if entry["name"] in names:
            raise BringupError(f"{path}: two nodes are named {entry['name']!r}")
        names.add(entry["name"])
        if ("executable" in entry) == ("command" in entry):
            raise BringupError(f"{path}: node {entry['name']!r} needs exactly one of executable or command")
        for key in ("arguments", "record_first"):
            if not isinstance(entry.get(key, []), list):
                raise BringupError(f"{path}: node {entry['name']!r}: {key} must be a list")
        entries.append(dict(entry, parameters=dict(entry.get("parameters") or {})))
    return entries


def plan_graph(args, data: dict, path: Path, cwd: Path, declared=modes.MODES) -> tuple[list[dict], dict]:
    """The enabled node entries with their final parameters (placeholders for the port left in).

    The plain graph of the bringup file, changed by the modes given (gridnav_bringup.modes):
    the entries they turn on and leave out, their parameters, their placeholders, their reshaping.
    ``declared``: the modes there are (a test adds one).
    """
    entries = read_entries(data, path)
    by_name = {e["name"]: e for e in entries}
    given = modes.combine(args, declared)
    for name, flag in given.needs.items():
        if name not in by_name:
            raise BringupError(f"{flag} needs a node named {name!r} in {path} (see config/{BRINGUP_FILE})")
    for name in given.enables:
        by_name[name]["enabled"] = True
    for name in given.replaced:
        if name in by_name:
            by_name[name]["enabled"] = False
    for name, parameters in given.sets.items():
        by_name[name]["parameters"].update(parameters)
    sim = by_name.get(SIM)
    if SIM in given.replaced:   # no sim: a real robot, on its serial line, in real time unless told otherwise
        mode = "serial"
        scale = float(args.time_scale) if args.time_scale is not None else 1.0
    else:
        if sim is None or not sim.get("enabled", True):
            instead = " or ".join(modes.leaving_out(SIM, declared))
            raise BringupError(f"{path}: no node named {SIM!r}; bringup needs the sim" +
                               (f" (or {instead})" if instead else ""))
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
                "heartbeat_period": float(data.get("heartbeat_period", 0.05)),
                "heartbeat_timeout": float(data.get("heartbeat_timeout", 0.3)),
                "heartbeat_hang_timeout": float(data.get("heartbeat_hang_timeout", 1.0)),
                "domain_id": args.domain_id if args.domain_id is not None else data.get("domain_id")}
    beat, timeout, hang = (settings[k] for k in ("heartbeat_period", "heartbeat_timeout", "heartbeat_hang_timeout"))
    if not (0 < beat < timeout <= hang):
        raise BringupError(f"{path}: heartbeat_period ({beat:g} s) must be positive and shorter than "
                           f"heartbeat_timeout ({timeout:g} s), and that at most heartbeat_hang_timeout ({hang:g} s)")
    chosen = [e for e in entries if e.get("enabled", True) and mode in e.get("modes", (mode,))]
    values = dict.fromkeys(given.fillers)   # a placeholder no given mode fills: None
    for fill, value in given.fills:
        values[fill.placeholder] = fill.check(value, cwd)
        if fill.setting:
            settings[fill.setting] = values[fill.placeholder]
    if any(v == "{policy}" for e in chosen for v in e["parameters"].values()):
        onboard = any(e["name"] == "agent" and e["parameters"].get("state") == "onboard" for e in chosen)
        settings["policy"] = resolve_policy(args.policy or data.get("policy"), cwd,
                                            ONBOARD_TRAIN_HINT if onboard else TRAIN_HINT)
    for e in chosen:
        if e.get("time_scaled"):
            defaults = config.ros_parameters(e["defaults_file"], e["name"]) if e.get("defaults_file") else {}
            for key in e["time_scaled"]:
                value = e["parameters"].get(key, defaults.get(key))
                if not isinstance(value, (int, float)) or isinstance(value, bool):
                    raise BringupError(f"node {e['name']!r}: time-scaled parameter {key!r} has no number "
                                       f"(set it in {path} or its defaults_file)")
                e["parameters"][key] = float(value) / scale
        if not e.get("ros_args", True) and e["parameters"]:
            raise BringupError(f"{path}: node {e['name']!r} has parameters but ros_args: false (no parameter file)")
        arguments = [str(a) for a in e.get("arguments", [])]
        for key, value in [*e["parameters"].items(), *enumerate(arguments)]:
            if value == "{policy}":
                value = str(settings["policy"])
            elif isinstance(value, str) and value in values:
                if values[value] is None:
                    if value in modes.AT_START:
                        continue   # the sim's pseudo-terminal, known once the sim has opened it
                    raise BringupError(f"node {e['name']!r}: {value} is filled in only with {given.fillers[value]}")
                value = values[value]
            else:
                continue
            if isinstance(key, int):
                arguments[key] = value
            else:
                e["parameters"][key] = value
        try:
            e["argv"] = ([supervise.find_executable(e["executable"])] if "executable" in e
                         else [str(a) for a in e["command"]]) + arguments
        except supervise.SuperviseError as exc:
            raise BringupError(str(exc)) from None
    managed = {e["name"] for e in chosen if e.get("lifecycle")}
    for name in managed:   # bringup drives their transitions (docs/bringup.md, "Managed nodes")
        next(e for e in chosen if e["name"] == name)["parameters"]["autostart"] = False
    for reshape in given.reshapes:   # --compose
        chosen = reshape(chosen, path)
    for e in chosen:   # the managed nodes each process holds (a container: its sections')
        e["managed"] = [n for n in e.get("sections", {e["name"]: None}) if n in managed]
    return chosen, settings


def resolve_policy(given, cwd: Path, hint: str = TRAIN_HINT) -> Path:
    if given:
        policy = Path(given).expanduser()
        policy = policy if policy.is_absolute() else cwd / policy
        if not policy.is_file():
            raise BringupError(f"policy file {policy} does not exist; {hint}")
        return policy
    policy = newest_policy(cwd)
    if policy is None:
        raise BringupError(f"no trained policy: no runs/*/policy.pt under {cwd} and no --policy given; {hint}")
    return policy


# ------------------------------------------------------------------- processes
class Child:
    """One node's process; its output comes out prefixed with its name, and its serial port line is caught."""

    def __init__(self, spec: dict, params_file: Path | None, env: dict, out, lock: threading.Lock, width: int,
                 params: dict | None = None, namespace: str = "", heartbeat_period: float | None = None,
                 on_exit=None):
        self.name = spec["name"]
        self.params = dict(params or {})
        self.port: str | None = None
        self.port_seen = threading.Event()
        self.recorded: set[str] = set()   # a recorder's topics, from its output
        self.managed: list[str] = list(spec.get("managed", []))   # its lifecycle nodes, driven by bringup
        self.refusals: dict[tuple[str, str], str] = {}   # (node, transition) -> the reason it logged
        self.waiting: dict[str, str] = {}                # node -> the device it waits for, once configured
        self.said = threading.Condition()
        self._out, self._lock, self._prefix = out, lock, f"[{self.name}]".ljust(width + 3)
        ns = ["-r", f"__ns:={namespace}"] if namespace else []
        ros_args = ["--ros-args", "--params-file", str(params_file), *ns] if params_file is not None else []
        self.process = supervise.Process(spec["argv"] + ros_args, name=self.name, env=env, on_line=self._line,
                                         heartbeat_period=heartbeat_period, on_exit=on_exit)
        self.proc = self.process.proc
        self.heartbeat: supervise.HeartbeatWatch | None = None

    def _line(self, line: str) -> None:
        if self.port is None:
            match = PORT_LINE.search(line)
            if match:
                self.port = match.group(1)
                self.port_seen.set()
        if self.name == RECORDER:
            match = RECORDING_LINE.search(line)
            if match:
                self.recorded.add(match.group(1) or match.group(2))
        if self.managed:
            failed, waiting = FAILED_LINE.search(line.rstrip("\n")), WAITING_LINE.search(line.rstrip("\n"))
            with self.said:
                if failed and failed.group("node") in self.managed:
                    self.refusals[(failed.group("node"), failed.group("transition"))] = failed.group("reason")
                if waiting and waiting.group("node") in self.managed:
                    self.waiting[waiting.group("node")] = waiting.group("what")
                self.said.notify_all()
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

    def reason(self, node: str, transition: str, timeout: float) -> str | None:
        """The reason ``node`` logged for refusing ``transition``, waited for up to ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self.said:
            while (node, transition) not in self.refusals and time.monotonic() < deadline:
                self.said.wait(max(deadline - time.monotonic(), 0.0))
            return self.refusals.get((node, transition))

    def finish_output(self) -> None:
        if self.heartbeat is not None:
            self.heartbeat.close()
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
        self.episode_topic = ifc.SIM_EPISODE
        self._signals = 0
        self._ros = None   # (context, node, executor): bringup's own node, which hears the episodes
        self._stall: tuple | None = None   # (child, gap, port, error): set by a heartbeat watch's thread
        self._stall_handled = False
        self._abort_wanted = False   # a fault cut the episode off: the referee reports it on the way out
        self.stop_key: safety.StopKey | None = None
        self._key_pressed = None   # a guard condition of bringup's node: the stop key was pressed
        self._child_gone = None    # another: a child's output ended (it exited)
        self._estop_client = None
        self._lifecycle_clients: dict = {}   # node -> its ChangeState client, made before the first transition
        self._activated: list[tuple[Child, str]] = []   # the managed nodes bringup activated, in order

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
        # Ctrl-Z would stop bringup with the graph running and nobody watching the bridge.
        signal.signal(signal.SIGTSTP, lambda *_: self.say("Ctrl-Z ignored: a stopped bringup could not watch the "
                                                           "robot (Ctrl-C stops the graph)"))
        # Started by another supervisor (transfer, a test): stop cleanly when it is gone.
        watch_lifeline(on_lost=lambda: self._on_signal(signal.SIGTERM, None))
        env = supervise.ros_env(settings["domain_id"])
        width = max(len(n["name"]) for n in nodes)
        if "policy" in settings:
            self.say(f"policy {settings['policy']}")
        if "record_dir" in settings:
            record_dir = Path(settings["record_dir"])
            if record_dir.is_dir():
                record_dir.rmdir()   # empty (plan_graph checked): the recorder makes the bag folder itself
            self.say(f"recording the session into {record_dir}")
        # Without the sim, the agent says when an episode ends.
        self.episode_topic = ifc.SIM_EPISODE if any(n["name"] == SIM for n in nodes) else ifc.AGENT_EPISODE
        with tempfile.TemporaryDirectory(prefix="gridnav-bringup-") as tmp:
            try:
                self._open_node(env)   # before the children: it hears their first episodes too
                self._open_stop_key(nodes)
                self._start(nodes, settings, Path(tmp), env, width)
                if self.stop_reason is None:
                    self._watch()
            finally:
                if self.stop_key is not None:
                    self.stop_key.close()   # the terminal's own mode back, on every way out
                self._shutdown(settings["shutdown_timeout"])
                self._close_node()
        self._summary()
        return 1 if self.failed else 0

    def _start(self, nodes, settings, tmp: Path, env, width) -> None:
        port = None
        held: list[dict] = []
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
            if "sections" in spec:   # a container (--compose): one section per node
                params = {f"{node}.{k}": v for node, section in spec["sections"].items() for k, v in section.items()}
                params_file = tmp / f"{spec['name']}.yaml"
                params_file.write_text(yaml.safe_dump({f"/**/{node}": {"ros__parameters": section}
                                                       for node, section in spec["sections"].items()},
                                                      sort_keys=False))
            else:
                params_file = (supervise.write_params_file(tmp / f"{spec['name']}.yaml", params)
                               if spec.get("ros_args", True) else None)
            child = Child(dict(spec), params_file, env, self.out, self.lock, width, params,
                          getattr(self.args, "namespace", ""),
                          settings["heartbeat_period"] if spec.get("heartbeat") else None,
                          on_exit=self._wake)
            self.children.append(child)
            if spec.get("heartbeat"):
                child.heartbeat = supervise.HeartbeatWatch(
                    child.process, settings["heartbeat_timeout"], lambda gap, child=child: self._on_stall(child, gap),
                    hang_timeout=settings["heartbeat_hang_timeout"])
            shown = " ".join(f"{k}:={v}" for k, v in params.items())
            program = " ".join([Path(spec["argv"][0]).name, *spec["argv"][1:]]) if "sections" in spec \
                else Path(spec["argv"][0]).name   # a container: which nodes it holds
            self.say(f"started {spec['name']} (pid {child.proc.pid}): {program}" + (f" {shown}" if shown else ""))
            recording = any(c.name == RECORDER for c in self.children)
            counting = self.episode_topic is ifc.AGENT_EPISODE   # the held node (the agent) publishes them
            if spec.get("pause_service") and (recording or counting):
                # Held until the recorder records what it must keep and this node hears the agent's
                # episodes (below): the first episode can be over before discovery has matched them.
                if not self._pause(spec, True, settings["startup_timeout"]):
                    return
                held.append(spec)
        if not self._bring_up_managed(settings["startup_timeout"]):
            return
        for spec in held:
            recording = any(c.name == RECORDER for c in self.children)
            if recording and not self._wait_for_recording(spec, settings["startup_timeout"]):
                return
            if self.episode_topic is ifc.AGENT_EPISODE and not self._wait_for_episode_publisher(
                    settings["startup_timeout"]):
                return
            if not self._pause(spec, False, settings["startup_timeout"]):
                return
            self.say(f"{RECORDER} records {', '.join(self._record_first(spec))}: {spec['name']} goes on" if recording
                     else f"{spec['name']} goes on: its episodes are heard here")

    # ------------------------------------------------------------- managed nodes
    def _change_state(self, child: Child, node: str, transition: str, timeout: float) -> str | None:
        """Ask ``node`` (in ``child``) for ``transition``; None once made, else what went wrong, in words."""
        starting = transition in ("configure", "activate")

        def interrupted() -> str | None:
            if self.stop_reason is not None and starting:
                return "bringup is stopping"
            if not child.alive():
                return f"{child.name} exited with status {child.proc.returncode}"
            if self._stall is not None:
                return f"{self._stall[0].name} stopped answering"
            return None
        try:
            return lifecycle.change_state(self._lifecycle_clients[node], self._ros[2], transition, timeout, interrupted)
        except lifecycle.Refused:
            if not starting:
                return "refused (not active: a person deactivated it already?)"
            return child.reason(node, transition, lifecycle.REASON_WAIT) or lifecycle.NO_REASON

    def _bring_up_managed(self, timeout: float) -> bool:
        """Configure every managed node, then activate them all (False: one failed, said by node and transition)."""
        managed = [(child, node) for child in self.children for node in child.managed]
        if not managed:
            return True
        for _, node in managed:
            self._lifecycle_clients[node] = lifecycle.client(self._ros[1], node, getattr(self.args, "namespace", ""))
        for transition in ("configure", "activate"):
            for child, node in managed:
                problem = self._change_state(child, node, transition, timeout)
                if problem is not None:
                    if self.stop_reason is None:
                        self._fail(f"{node}: {transition} failed: {problem}; stopping the graph")
                    return False
                if transition == "configure" and node in child.waiting:
                    self.say(f"{node} is configured and waits for {child.waiting[node]}; it is activated all the "
                             "same, and acts once that is there")
                if transition == "activate":
                    self._activated.append((child, node))
        self.say(f"configured, then activated: {', '.join(node for _, node in managed)}")
        return True

    def _deactivate_managed(self, timeout: float) -> None:
        """Before the SIGINTs: each node bringup activated is deactivated, the last started first (the
        bridge: its stop byte)."""
        for child, node in reversed(self._activated):
            if not child.alive() or child.process.interrupted:
                continue
            problem = self._change_state(child, node, "deactivate", timeout)
            if problem is not None:
                self.say(f"{node}: deactivate failed: {problem}; going on with the shutdown")

    def _wait_for_episode_publisher(self, timeout: float) -> bool:
        """This node's episode subscription has matched the agent's publisher (False: said why)."""
        deadline = time.monotonic() + timeout
        while self._episodes_sub.get_publisher_count() < 1:
            if self.stop_reason is not None:
                return False
            if time.monotonic() > deadline:
                self._fail(f"no publisher of /{self.episode_topic.name} matched within {timeout:g} s of the start")
                return False
            self._ros[2].spin_once(timeout_sec=0.05)
        return True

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

    def _record_first(self, spec: dict) -> list[str]:
        ns = getattr(self.args, "namespace", "")
        return [t if t.startswith("/") else f"{ns}/{t}" for t in map(str, spec.get("record_first", []))]

    def _wait_for_recording(self, spec: dict, timeout: float) -> bool:
        """The recorder records ``spec``'s ``record_first`` topics (False: it failed, said why)."""
        topics = self._record_first(spec)
        recorder = next(c for c in self.children if c.name == RECORDER)
        deadline = time.monotonic() + timeout
        while not set(topics) <= recorder.recorded:
            if self.stop_reason is not None:
                return False
            dead = next((c for c in self.children if not c.alive()), None)
            if dead is not None:
                self._fail(f"{dead.name} exited unexpectedly with status {dead.proc.returncode}; stopping the others")
                return False
            if time.monotonic() > deadline:
                missing = ", ".join(sorted(set(topics) - recorder.recorded))
                self._fail(f"{RECORDER} did not record {missing} within {timeout:g} s of the start")
                return False
            self._ros[2].spin_once(timeout_sec=0.05)
        return True

    def _pause(self, spec: dict, hold: bool, timeout: float) -> bool:
        """Call ``spec``'s ``pause_service`` (std_srvs/SetBool) with ``hold`` (False: it failed, said why)."""
        from std_srvs.srv import SetBool

        ns = getattr(self.args, "namespace", "")
        name = spec["pause_service"] if spec["pause_service"].startswith("/") else f"{ns}/{spec['pause_service']}"
        _, node, executor = self._ros
        client = node.create_client(SetBool, name)
        deadline = time.monotonic() + timeout
        try:
            while not client.service_is_ready():
                if self.stop_reason is not None:
                    return False
                child = next(c for c in self.children if c.name == spec["name"])
                if not child.alive():
                    self._fail(f"{child.name} exited unexpectedly with status {child.proc.returncode}; "
                               "stopping the others")
                    return False
                if time.monotonic() > deadline:
                    self._fail(f"{spec['name']} offered no {name} service within {timeout:g} s (needed to hold it "
                               "until the recorder and bringup hear it)")
                    return False
                executor.spin_once(timeout_sec=0.05)
            future = client.call_async(SetBool.Request(data=hold))
            executor.spin_until_future_complete(future, timeout_sec=max(deadline - time.monotonic(), 1.0))
            if not future.done() or not future.result().success:
                self._fail(f"{spec['name']} did not answer {name} within {timeout:g} s")
                return False
            return True
        finally:
            node.destroy_client(client)

    def _open_node(self, env) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        domain = env.get("ROS_DOMAIN_ID")
        context = new_context(int(domain) if domain else None)
        node = rclpy.create_node("bringup", context=context, namespace=getattr(self.args, "namespace", "") or None)
        topic = self.episode_topic
        self._episodes_sub = node.create_subscription(topic.msg_type, topic.name, self._on_episode, topic.sub_qos())
        self._key_pressed = node.create_guard_condition(self._on_stop_key)
        # A child's exit wakes the watch loop at once (its reader thread triggers this), rather than at
        # its next turn: a dead node's parting stop for the robot must not wait.
        self._child_gone = node.create_guard_condition(lambda: None)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        self._ros = (context, node, executor)

    def _close_node(self) -> None:
        import rclpy

        if self._ros is None:
            return
        context, node, executor = self._ros
        self._ros = None
        executor.shutdown(0.5)
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    def _watch(self) -> None:
        """Until Ctrl-C, a child's exit or stall, or the episodes asked for."""
        executor = self._ros[2]
        while self.stop_reason is None:
            if self._stall is not None:
                self._handle_stall()
                break
            for child in self.children:
                if not child.alive():
                    if child.name == BRIDGE:
                        self._stop_robot(child)   # the bridge can no longer send its parting stop
                    self._abort_wanted = True     # reported by _shutdown, once the robot is stopped
                    self._fail(f"{child.name} exited unexpectedly with status {child.proc.returncode}; "
                               "stopping the others")
                    break
            else:
                executor.spin_once(timeout_sec=0.1)
                if self.args.episodes is not None and len(self.episodes) >= self.args.episodes:
                    self.stop_reason = f"{len(self.episodes)} episodes done"

    def _stop_robot(self, bridge: Child) -> None:
        """Send the stop byte down the robot's serial line, as the bridge would have on its way out.

        The stock firmware has no watchdog: a bridge killed mid-move leaves the last motion byte
        in force. bringup knows the port and the byte map, so it sends the stop itself.
        """
        port, error = safety.send_stop(bridge.params)
        if error is not None:
            self.say(f"{BRIDGE} is gone and the stop could not be sent: {error}")
        else:
            self.say(f"{BRIDGE} is gone: sent the stop byte to {port} in its place")

    # ------------------------------------------------------------- stalls
    def _on_stall(self, child: Child, gap: float) -> None:
        """A heartbeat watch's thread: the child stopped beating. The stop byte goes out from here,
        at once; the main loop does the rest (_handle_stall)."""
        port, error = safety.send_stop(child.params) if child.name == BRIDGE else (None, None)
        self._stall = (child, gap, port, error)
        self._wake()

    def _wake(self) -> None:
        """Wake the watch loop now (from another thread: a child's reader, a heartbeat watch)."""
        try:
            self._child_gone.trigger()
        except Exception:   # noqa: BLE001 - bringup's node is already gone: nothing left to wake
            pass

    def _handle_stall(self) -> None:
        """A frozen or hung child: report the episode aborted, kill it, and stop the graph (exit 1)."""
        if self._stall is None or self._stall_handled:
            return
        self._stall_handled = True
        child, gap, port, error = self._stall
        how = "frozen" if child.heartbeat.stalled_reason == "stopped" else "hung or starved"
        text = f"{child.name} stopped answering (no heartbeat for {gap:.2f} s: {how})"
        if child.name == BRIDGE:
            text += (f"; sent the stop byte to {port} in its place" if error is None
                     else f"; the stop byte could not be sent in its place: {error}")
        child.process.kill()
        self._abort_wanted = True
        self._fail(f"{text}; killed it, stopping the graph")

    def _abort_episode(self) -> None:
        """Have the referee (the sim, else the agent) report the episode under way as aborted, and hear it."""
        from std_srvs.srv import Trigger

        if self._ros is None:
            return
        service = ifc.ABORT_EPISODE if self.episode_topic is ifc.SIM_EPISODE else ifc.AGENT_ABORT
        referee = SIM if service is ifc.ABORT_EPISODE else "agent"
        holder = next((c for c in self.children if c.name == referee or
                       referee in c.process.argv[1:]), None)   # a container (--compose) holds them by name
        if holder is None or not holder.alive():
            return
        _, node, executor = self._ros
        name = service.absolute(getattr(self.args, "namespace", ""))
        client = node.create_client(service.srv_type, name)
        deadline = time.monotonic() + 3.0
        try:
            while not client.service_is_ready() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            if not client.service_is_ready():
                self.say(f"{referee} offered no {name}: the episode under way is not reported as aborted")
                return
            before = len(self.episodes)
            future = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=max(deadline - time.monotonic(), 0.5))
            result = future.result() if future.done() else None
            if result is None:
                self.say(f"{referee} did not answer {name}: the episode under way is not reported as aborted")
                return
            if result.message.startswith("{"):   # a record: wait until it is heard on the episode topic
                while len(self.episodes) == before and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.05)
        finally:
            node.destroy_client(client)

    # ------------------------------------------------------------ stop key
    def _open_stop_key(self, nodes) -> None:
        """Space in this terminal engages the bridge's latched emergency stop (the agent's pause without a bridge)."""
        self.stop_key = safety.StopKey(self._key_pressed.trigger)
        if not self.stop_key.active:
            return
        ns = getattr(self.args, "namespace", "")
        bridge = any(n["name"] == BRIDGE for n in nodes)
        service = ifc.ESTOP if bridge else ifc.AGENT_PAUSE
        # Made now, not at the first press: by then discovery has matched it with the server, and
        # the request goes out at once (a client made at the press waited up to 0.1 s for that).
        self._estop_client = self._ros[1].create_client(service.srv_type, service.absolute(ns))
        if bridge:
            self.say(f"press {safety.STOP_KEY_NAME} to stop the robot (the emergency stop, latched); release it with "
                     f"`ros2 service call {ifc.ESTOP.absolute(ns)} std_srvs/srv/SetBool \"{{data: false}}\"`, then "
                     f"resume with `ros2 service call {ifc.AGENT_PAUSE.absolute(ns)} std_srvs/srv/SetBool "
                     f"\"{{data: false}}\"`")
        else:
            self.say(f"press {safety.STOP_KEY_NAME} to pause the agent; resume with `ros2 service call "
                     f"{ifc.AGENT_PAUSE.absolute(ns)} std_srvs/srv/SetBool \"{{data: false}}\"`")

    def _on_stop_key(self) -> None:
        """bringup's executor, woken by the stop key: ask for the stop now (the reply is only logged)."""
        from std_srvs.srv import SetBool

        bridge = any(c.name == BRIDGE for c in self.children)
        client = self._estop_client
        if not client.service_is_ready():
            self.say(f"{safety.STOP_KEY_NAME}: {client.srv_name} is not there" +
                     ("; sending the stop byte directly" if bridge else ""))
            if bridge:
                self._stop_robot(next(c for c in self.children if c.name == BRIDGE))
            return
        future = client.call_async(SetBool.Request(data=True))
        self.say(f"{safety.STOP_KEY_NAME}: " + ("emergency stop asked of the bridge" if bridge
                                                 else "pause asked of the agent"))
        future.add_done_callback(lambda f: self.say(f"{client.srv_name}: {f.result().message}")
                                 if f.result() is not None else None)

    def _on_episode(self, msg) -> None:
        try:
            record = json.loads(msg.data)
            number = int(record["episode"])
        except (ValueError, KeyError, TypeError):
            self.say(f"unreadable /{self.episode_topic.name} message: {msg.data[:200]!r}")
            return
        if any(e["episode"] == number for e in self.episodes):
            return
        self.episodes.append(record)
        total = f"/{self.args.episodes}" if self.args.episodes else ""
        moves = record.get("moves", record.get("steps"))   # the sim's record, or the agent's
        text = f"episode {number}{total}: {record.get('outcome')} after {moves} moves"
        if record.get("outcome") == ifc.ABORTED:
            text += " (cut off by a fault: not scored)"
        elif "cost" in record:
            cost, optimal = record.get("cost", float("nan")), record.get("optimal_cost", float("nan"))
            text += f", cost {cost:.2f} (optimal {optimal:.2f})"
        if record.get("pose_error_cells") is not None:   # the on-board graph: the mapper's estimate against the truth
            text += (f"; pose error {record['pose_error_cells']:.2f} cells at the last rest (max "
                     f"{record['pose_error_max_cells']:.2f}, heading max {record['heading_error_max_deg']:.1f} deg)")
        self.say(text)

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
        if self._stall is not None:
            self._handle_stall()   # a stall while the graph was still starting
        if self.stop_reason:
            self.say(f"stopping ({self.stop_reason})")
        if not self._abort_wanted and self._ros is not None and self._signals < 2:
            self._deactivate_managed(min(timeout, DEACTIVATE_TIMEOUT))
        if self._abort_wanted:
            # The robot first: the bridge's parting stop, at once; then the referee (the sim, or the
            # agent), still running, reports the episode the fault cut off as aborted.
            for child in self.children:
                if child.name == BRIDGE:
                    child.interrupt()
            self._abort_episode()
        # Everything but the sim first: the bridge's parting stop byte needs the sim's serial line.
        # The recorder last of all, so the bag holds everything the others said on their way out.
        first = [c for c in self.children if c.name not in (SIM, RECORDER)]
        sim = [c for c in self.children if c.name == SIM]
        recorder = [c for c in self.children if c.name == RECORDER]
        for group in (first, sim, recorder):
            for child in group:
                if not child.process.interrupted:   # once: a second SIGINT could cut a parting stop short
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
            outcomes = [str(e.get("outcome")) for e in self.episodes]
            kinds = ["success", "collision", "timeout"] + sorted(set(outcomes) -
                                                                 {"success", "collision", "timeout"})
            parts = ", ".join(f"{outcomes.count(o)} {o}" for o in kinds)
            self.say(f"{len(outcomes)} episodes: {parts}")
            errors = [e for e in self.episodes if e.get("pose_error_cells") is not None]
            if errors:
                self.say(f"final pose error {errors[-1]['pose_error_cells']:.2f} cells (the mapper's estimate at the "
                         f"last rest against the sim's truth; max over the episodes "
                         f"{max(e['pose_error_max_cells'] for e in errors):.2f} cells, heading "
                         f"{max(e['heading_error_max_deg'] for e in errors):.1f} deg)")
        for child in self.children:
            beat = child.heartbeat
            if beat is not None and beat.beats:
                self.say(f"{child.name}'s heartbeat: {beat.beats} beats, longest gap {beat.longest_gap:.3f} s "
                         f"(timeouts {beat.timeout:g} s stopped, {beat.hang_timeout:g} s running)")
        statuses = ", ".join(f"{c.name} {c.proc.returncode}" for c in self.children)
        if statuses:
            self.say(f"exit statuses: {statuses}")


def main(argv=None) -> int:
    return Bringup(parse_args(argv)).run()


if __name__ == "__main__":
    raise SystemExit(main())
