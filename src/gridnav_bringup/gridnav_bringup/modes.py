"""bringup's modes: each a declared variant of the graph in config/bringup.yaml, checked and combined here.

A mode is one option of bringup (``--camera``, ``--record``, ...) and what it does to the plain
graph (the sim, perception, the agent and the bridge):

- ``enables``: entries of the bringup file it turns on (``enabled: false`` there);
- ``replaces``: entries it leaves out (the camera takes the sim's place);
- ``sets``: parameters it gives entries (a constant, or an option's value);
- ``fills``: placeholders it fills in entries' parameters or arguments, each from an option's
  value through a check (a camera or a port that is not there is one line, exit 2);
- ``refuses``: options it cannot go with, one line each (also shown in ``--help``);
- ``companions``: options that belong to it (``--port`` to ``--camera``): needed with it, or
  refused without it;
- ``reshape``: a change of the whole entry list once it is planned (``--compose`` merges the
  frames' producer, perception and the agent into one container).

Adding a mode is adding one :class:`Mode` to :data:`MODES`. :func:`check_declarations` holds
the rules that make any set of modes that the user may give together combine without conflict
(run when this module is imported, so a bad declaration fails every test at once);
:func:`check_options` refuses what the user may not combine, and :func:`combine` sums what
the given modes do. Pure: no rclpy (bringup.py plans and starts the graph with it).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from . import supervise

SIM, CAMERA, VIZ, RECORDER, CONSOLE = "sim", "camera", "viz", "recorder", "console"
#: The sim's own options: a mode that leaves the sim out must refuse them (nothing would read them).
SIM_OPTIONS = ("--world", "--mode")
#: Filled when the graph starts, where no mode fills it: the sim's pseudo-terminal, once it has opened it.
AT_START = ("{serial_port}",)
FOXGLOVE_DEFAULT = object()   # --foxglove without a port: the viz node's own
CONSOLE_DEFAULT = object()    # --console without a port: the console node's own


class BringupError(Exception):
    """A configuration problem: bringup cannot start the graph (exit status 2)."""


# ------------------------------------------------------------------ the declarations' parts
@dataclass(frozen=True)
class Option:
    """A command-line option: its flag, help and argparse settings (``metavar``, ``nargs``, ...)."""
    flag: str
    help: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    needed: str | None = None   # a companion its mode cannot go without: the error line's end
    alone: str | None = None    # a companion given without its mode: the error line's end

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")


@dataclass(frozen=True)
class Refusal:
    """An option a mode cannot go with, and why (the rest of the one error line)."""
    flag: str
    why: str

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")


@dataclass(frozen=True)
class OptionValue:
    """A parameter a mode sets from an option's value (its own if ``dest`` is None); not set when
    the option is absent or given without a value (the node keeps its own default)."""
    dest: str | None = None


@dataclass(frozen=True)
class Fill:
    """A placeholder a mode fills with an option's value, through ``check(value, cwd)``, which
    gives the value to use or raises :class:`BringupError`; ``setting``: also kept in the settings."""
    placeholder: str
    dest: str
    check: Callable[[Any, Path], str]
    setting: str | None = None


@dataclass(frozen=True)
class Mode:
    option: Option
    companions: tuple[Option, ...] = ()
    check_value: Callable[[Any], str | None] | None = None   # the value's own check: an error line, or None
    refuses: tuple[Refusal, ...] = ()
    enables: tuple[str, ...] = ()
    replaces: tuple[str, ...] = ()
    sets: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)   # {entry: {parameter: value}}
    fills: tuple[Fill, ...] = ()
    reshape: Callable[[list, Path], list] | None = None   # (entries, bringup file) -> entries

    @property
    def flag(self) -> str:
        return self.option.flag

    @property
    def dest(self) -> str:
        return self.option.dest

    def value(self, args):
        return getattr(args, self.dest, None)

    def given(self, args) -> bool:
        return given(getattr(args, self.dest, None))

    def entries(self) -> tuple[str, ...]:
        """The entries it needs in the bringup file (the ones it turns on or gives parameters)."""
        return tuple(dict.fromkeys([*self.enables, *self.sets]))


def given(value) -> bool:
    """An option was given (argparse's defaults: None, False for a flag, "" for --namespace)."""
    return value is not None and value is not False and value != ""


# ------------------------------------------------------------------ the checks the modes use
def check_port(port: str) -> str:
    """The robot's serial port, if it is there and may be opened (a user mistake otherwise)."""
    path = Path(port)
    if not path.exists():
        raise BringupError(f"serial port {port} does not exist (is the robot's adapter plugged in? "
                           "`ls /dev/serial/by-id/` lists them)")
    if not os.access(path, os.R_OK | os.W_OK):
        raise BringupError(f"no permission to open serial port {port} (is this user in group 'dialout'?)")
    return port


def check_camera(source: str, cwd: Path) -> str:
    """The camera node's ``source`` for SOURCE, if it names a camera or file that is there (a URL is not checked)."""
    from gridnav_perception.camera import DEVICE, FILE, SourceError, check_file, parse_source

    try:
        parsed = parse_source(source)
        if parsed.kind == FILE and not Path(str(parsed.target)).expanduser().is_absolute():
            source = str(cwd / Path(str(parsed.target)).expanduser())
            parsed = parse_source(source)
        check_file(parsed)
    except SourceError as exc:
        raise BringupError(f"--camera: {exc}") from None
    if parsed.kind == DEVICE and sys.platform.startswith("linux"):
        device = parsed.target if isinstance(parsed.target, str) else f"/dev/video{parsed.target}"
        if not os.path.exists(device):
            raise BringupError(f"camera {device} does not exist (unplugged? `ls /dev/video*` lists the cameras)")
        if not os.access(device, os.R_OK | os.W_OK):
            raise BringupError(f"no permission to open camera {device} (is this user in group 'video'?)")
    return source


def check_record_dir(folder: str, cwd: Path) -> Path:
    """Where --record writes: a new folder (an existing empty one is taken, it is removed for the recorder)."""
    path = Path(folder).expanduser()
    path = path if path.is_absolute() else cwd / path
    if path.exists() and not path.is_dir():
        raise BringupError(f"--record {folder}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()):
        raise BringupError(f"--record {folder}: the folder is not empty; give a new one (a bag is never "
                           "recorded over another)")
    return path


#: What --compose puts in one process: the frames' producer, their reader and the agent.
COMPOSED = (SIM, CAMERA, "perception", "agent")


def compose(chosen: list[dict], path) -> list[dict]:
    """``chosen`` with the producer, perception and the agent merged into one container entry.

    The entry keeps the producer's name (sim or camera), so what bringup does with that node
    (the sim's serial port line, its episodes, stopping it after the bridge) holds for the
    container; it takes over the agent's hold (``pause_service``, ``record_first``).
    """
    from gridnav_core.container import known_nodes

    inside = [e for e in chosen if e["name"] in COMPOSED]
    names = [e["name"] for e in inside]
    if "perception" not in names or "agent" not in names or len(names) < 3:
        raise BringupError(f"--compose needs the sim or the camera, perception and the agent; {path} starts "
                           f"{', '.join(names) or 'none of them'}")
    known = known_nodes()
    for e in inside:
        if e.get("executable") != e["name"] or e["name"] not in known or e.get("arguments"):
            raise BringupError(f"--compose: node {e['name']!r} of {path} is not the installed {e['name']} node "
                               "(a container starts installed nodes by name)")
    try:
        container = supervise.find_executable("container")
    except supervise.SuperviseError as exc:
        raise BringupError(str(exc)) from None
    agent = next(e for e in inside if e["name"] == "agent")
    merged = {"name": names[0], "argv": [container, *names], "parameters": {},
              "sections": {e["name"]: dict(e["parameters"]) for e in inside},
              **{k: agent[k] for k in ("pause_service", "record_first") if k in agent}}
    first = chosen.index(inside[0])
    return [*chosen[:first], merged, *(e for e in chosen[first:] if e["name"] not in COMPOSED)]


#: The on-board graph's nodes (config/bringup.yaml): they take perception's place.
ONBOARD_NODES = ("onboard_perception", "mapper")
#: What the agent's hold under --record waits for, in the on-board graph instead of the overhead one's.
ONBOARD_TOPICS = {"grid_state": "onboard/grid_state", "camera/image_raw": "onboard/image_raw"}


def onboard_topics(chosen: list[dict], path) -> list[dict]:
    """``chosen`` with the agent's ``record_first`` topics those of the on-board graph (--record --onboard),
    and the live view, where one runs (--foxglove), showing the on-board graph."""
    for e in chosen:
        if "record_first" in e:
            e["record_first"] = [ONBOARD_TOPICS.get(str(t), t) for t in e["record_first"]]
        if e["name"] == VIZ:
            e["parameters"]["onboard"] = True
    return chosen


def _camera_source(source: str) -> str | None:
    if not source.strip():
        return "--camera needs a SOURCE: /dev/video0, an index such as 0, a video file or a stream URL"
    return None


def _tcp_port(flag: str, default: object = FOXGLOVE_DEFAULT):
    def check(port) -> str | None:
        if port is default or port == -1 or 1 <= port <= 65535:
            return None
        return f"{flag} PORT must be a TCP port 1..65535 or -1 (any free port), got {port}"
    return check


# ------------------------------------------------------------------ the modes
#: In this order their option checks run, their entries are looked for and their placeholders filled.
MODES: tuple[Mode, ...] = (
    Mode(option=Option("--camera", "the real-robot graph, no sim: the camera node on SOURCE (/dev/video0, an index "
                       "such as 0, a video file or a stream URL) and the bridge on --port",
                       {"metavar": "SOURCE"}),
         companions=(Option("--port", "with --camera: the robot's serial port (/dev/ttyUSB0)", {"metavar": "PORT"},
                            needed="the robot's serial port (e.g. /dev/ttyUSB0)",
                            alone="is the real robot's serial port and goes with --camera; the sim makes its own"),),
         check_value=_camera_source,
         refuses=tuple(Refusal(flag, "is the sim's option; with --camera there is no sim") for flag in SIM_OPTIONS),
         enables=(CAMERA,), replaces=(SIM,),
         fills=(Fill("{camera}", "camera", check_camera),
                Fill("{serial_port}", "port", lambda port, cwd: check_port(port)))),
    Mode(option=Option("--foxglove", "also start the viz node: RViz topics and a Foxglove WebSocket server on PORT "
                       "(default: the viz node's, 8765; -1: any free port)",
                       {"nargs": "?", "type": int, "const": FOXGLOVE_DEFAULT, "metavar": "PORT"}),
         check_value=_tcp_port("--foxglove"),
         enables=(VIZ,), sets={VIZ: {"foxglove_port": OptionValue()}}),
    Mode(option=Option("--record", "record the whole session into the new rosbag2 bag folder DIR "
                       "(ros2 bag record -a, MCAP)", {"metavar": "DIR"}),
         enables=(RECORDER,),
         fills=(Fill("{record_dir}", "record", lambda folder, cwd: str(check_record_dir(folder, cwd)),
                     setting="record_dir"),)),
    Mode(option=Option("--console", "also start the lab console: one page in a browser on PORT (default: the "
                       "console's, 8766; -1: any free port) that shows the graph and stops it; its URL, with the "
                       "token, is printed at start (docs/console.md)",
                       {"nargs": "?", "type": int, "const": CONSOLE_DEFAULT, "metavar": "PORT"}),
         companions=(Option("--console-bind", "with --console: the address it listens on (default 127.0.0.1, this "
                            "machine only; 0.0.0.0: every interface, docs/security.md)", {"metavar": "ADDRESS"},
                            alone="is the console's address and goes with --console"),),
         check_value=_tcp_port("--console", CONSOLE_DEFAULT),
         enables=(CONSOLE,), sets={CONSOLE: {"port": OptionValue(), "bind": OptionValue("console_bind")}}),
    Mode(option=Option("--onboard", "the robot's own forward camera instead of the overhead one (the sim, "
                       "either world, serial mode): the sim renders onboard/image_raw, onboard_perception and the "
                       "mapper take perception's place (map, onboard/grid_state, robot_pose), the agent runs an "
                       "onboard policy (--policy) and the bridge turns, looks, drives", {"action": "store_true"}),
         refuses=(Refusal("--camera", "is the overhead camera's real-robot graph; --onboard renders the robot's own "
                          "camera in the sim"),
                  Refusal("--mode", "is the sim's; --onboard runs in serial mode (the bridge plays turn, look, drive)"),
                  Refusal("--compose", "composes the overhead graph's nodes; --onboard runs its nodes as processes"),
                  Refusal("--console", "shows the overhead graph; the on-board graph has no console view yet")),
         enables=ONBOARD_NODES, replaces=("perception",),
         sets={SIM: {"camera": "onboard"}, "firebird_bridge": {"turn_look_drive": True},
               "agent": {"state": "onboard"}},
         reshape=onboard_topics),
    Mode(option=Option("--compose", "run the frames' producer (sim or camera), perception and the agent as nodes "
                       "of one process (gridnav_core's container): frames and states go between them as arrays, "
                       "not through DDS (loop latency: docs/interfaces.md)", {"action": "store_true"}),
         reshape=compose),
)


# ------------------------------------------------------------------ checking and combining
def refused_together(modes=MODES) -> dict[str, list[str]]:
    """Per mode's flag: the options it cannot go with, its own refusals and the modes that refuse it."""
    out = {m.flag: [r.flag for r in m.refuses] for m in modes}
    for m in modes:
        for r in m.refuses:
            if r.flag in out and m.flag not in out[r.flag]:
                out[r.flag].append(m.flag)
    return out


def check_declarations(modes=MODES) -> list[str]:
    """What is wrong with these declarations (nothing: []).

    Two modes the user may give together must not pull the graph two ways: leave out an entry
    the other turns on or gives parameters, fill the same placeholder, set the same parameter.
    A mode that leaves the sim out refuses the sim's options.
    """
    problems = []
    flags = [m.flag for m in modes] + [c.flag for m in modes for c in m.companions]
    for flag in sorted({f for f in flags if flags.count(f) > 1}):
        problems.append(f"{flag} is declared twice")
    together = refused_together(modes)
    for m in modes:
        if SIM in m.replaces:
            missing = [f for f in SIM_OPTIONS if f not in together[m.flag]]
            if missing:
                problems.append(f"{m.flag} leaves the sim out but does not refuse {', '.join(missing)}")
        if set(m.replaces) & set(m.entries()):
            problems.append(f"{m.flag} both leaves out and uses {sorted(set(m.replaces) & set(m.entries()))}")
        for c in m.companions:
            if c.alone is None:
                problems.append(f"{m.flag}'s companion {c.flag} says nothing for when it comes without {m.flag}")
    for i, a in enumerate(modes):
        for b in modes[i + 1:]:
            if b.flag in together[a.flag]:
                continue   # never given together
            pair = f"{a.flag} and {b.flag}"
            for one, other in ((a, b), (b, a)):
                clash = set(one.replaces) & set(other.entries())
                if clash:
                    problems.append(f"{pair}: {one.flag} leaves out {sorted(clash)}, which {other.flag} uses")
            same = {f.placeholder for f in a.fills} & {f.placeholder for f in b.fills}
            if same:
                problems.append(f"{pair} both fill {sorted(same)}")
            for entry in set(a.sets) & set(b.sets):
                same = set(a.sets[entry]) & set(b.sets[entry])
                if same:
                    problems.append(f"{pair} both set {entry}'s {sorted(same)}")
    return problems


def check_options(args, modes=MODES) -> str | None:
    """The one error line for options that do not go together (None: they do), the modes in order."""
    for m in modes:
        if m.given(args):
            problem = m.check_value(m.value(args)) if m.check_value else None
            if problem:
                return problem
            for c in m.companions:
                if c.needed and not given(getattr(args, c.dest, None)):
                    return f"{m.flag} needs {c.flag}, {c.needed}"
            for r in m.refuses:
                if given(getattr(args, r.dest, None)):
                    return f"{r.flag} {r.why}"
        else:
            for c in m.companions:
                if given(getattr(args, c.dest, None)):
                    return f"{c.flag} {c.alone}"
    return None


@dataclass
class Combined:
    """What the given modes do together (check_options and check_declarations: without conflict)."""
    modes: list[Mode]
    needs: dict[str, str]                 # entry -> the flag of the first mode that needs it in the file
    enables: list[str]                    # entries to turn on
    replaced: dict[str, str]              # entry -> the flag of the mode that leaves it out
    sets: dict[str, dict[str, Any]]       # entry -> {parameter: value}
    fills: list[tuple[Fill, Any]]         # with the option's value
    fillers: dict[str, str]               # every declared placeholder -> the flag that fills it
    reshapes: list[Callable]


def combine(args, modes=MODES) -> Combined:
    """The sum of what the modes given in ``args`` do, in their declared order."""
    chosen = [m for m in modes if m.given(args)]
    needs, enables, replaced, sets, fills, reshapes = {}, [], {}, {}, [], []
    for m in chosen:
        for entry in m.entries():
            needs.setdefault(entry, m.flag)
        enables += [e for e in m.enables if e not in enables]
        for entry in m.replaces:
            replaced.setdefault(entry, m.flag)
        for entry, parameters in m.sets.items():
            for key, value in parameters.items():
                if isinstance(value, OptionValue):
                    own = value.dest is None
                    value = getattr(args, value.dest or m.dest, None)
                    if not given(value) or (own and value is m.option.settings.get("const")):
                        continue   # no value given: the node's own default
                sets.setdefault(entry, {})[key] = value
        fills += [(f, getattr(args, f.dest, None)) for f in m.fills]
        if m.reshape is not None:
            reshapes.append(m.reshape)
    fillers = {f.placeholder: m.flag for m in modes for f in m.fills}
    return Combined(chosen, needs, enables, replaced, sets, fills, fillers, reshapes)


def leaving_out(entry: str, modes=MODES) -> list[str]:
    """The flags of the modes that leave ``entry`` out (what a graph without it needs one of)."""
    return [m.flag for m in modes if entry in m.replaces]


def add_options(parser, modes=MODES) -> None:
    """The modes' options in a group of their own; each says what it cannot go with."""
    group = parser.add_argument_group(
        "modes", "variants of the graph (gridnav_bringup/modes.py); any of them may be combined except where "
                 "one says it refuses an option")
    together = refused_together(modes)
    for m in modes:
        refused = together[m.flag]
        text = m.option.help + (f". Refuses {', '.join(refused)}" if refused else "")
        group.add_argument(m.flag, help=text, **m.option.settings)
        for c in m.companions:
            group.add_argument(c.flag, help=c.help, **c.settings)


_problems = check_declarations(MODES)
if _problems:   # a programming mistake in the declarations above, not a user's
    raise RuntimeError("gridnav_bringup.modes: " + "; ".join(_problems))
