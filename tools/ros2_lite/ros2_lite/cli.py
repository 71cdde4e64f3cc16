"""``ros2``: a few verbs of the ROS 2 command line, for machines without ros2cli.

Supported: ``ros2 run``, ``ros2 topic list|echo|hz``, ``ros2 node list``,
``ros2 bag record|play|info``, ``ros2 service call|list``, ``ros2 param list|get|set|dump``,
``ros2 lifecycle nodes|list|get|set``.

It never stands in front of a real ROS 2 install: before anything else,
:func:`find_real_ros2` looks for another ``ros2`` executable on ``PATH``
(one that is not this shim) and then for an importable ``ros2cli``; if it
finds one, this process is replaced by it, arguments unchanged.
``ROS2_LITE_NO_DEFER=1`` turns that off (the tests use it).
"""

from __future__ import annotations

import importlib.metadata as metadata
import importlib.util
import os
import signal
import sys

from ros2_lite.errors import CliError

VERBS = ("run", "topic", "node", "bag", "service", "param", "lifecycle")
MARKER = b"ros2_lite"          # in every wrapper script pip writes for this shim
_DEFERRED = "_ROS2_LITE_DEFERRED"  # set on the way to a real ros2, so two shims never bounce

USAGE = """usage: ros2 <verb> ...

A minimal ros2 (ros2_lite); the real ros2cli is not installed here.
  ros2 run [--prefix CMD] <package> <executable> [args...]
  ros2 topic list [-t] [-c] [--include-hidden-topics]
  ros2 topic echo <topic> [<type>] [--once] [--field F] [--no-arr] [--no-str]
                  [-l N | -f] [--qos-reliability R] [--qos-durability D] [--qos-depth N]
  ros2 topic hz <topic> [--window N]
  ros2 node list [-a] [-c]
  ros2 bag record [-o DIR] [-a | TOPIC...] [--max-bag-size BYTES] [--compression zstd|lz4|none]
  ros2 bag play DIR [--rate K] [--topics T...] [--loop]
  ros2 bag info DIR
  ros2 service call SERVICE TYPE [VALUES]      (VALUES as YAML, e.g. "{data: true}")
  ros2 service list [-t]
  ros2 param list [NODE]
  ros2 param get NODE NAME
  ros2 param set NODE NAME VALUE
  ros2 param dump NODE
  ros2 lifecycle nodes [-c]
  ros2 lifecycle list NODE [-a]
  ros2 lifecycle get [NODE]
  ros2 lifecycle set NODE TRANSITION          (configure, activate, deactivate, cleanup, shutdown)
Each takes -h. Install ros2cli (ROS 2 Jazzy) for everything else; this
command then defers to it.
"""


def _is_shim(path: str) -> bool:
    try:
        with open(path, "rb") as f:
            return MARKER in f.read(4096)
    except OSError:
        return False


def find_real_ros2(environ=None, argv0: str | None = None) -> list[str] | None:
    """The command line prefix of a real ros2 to exec, or None to handle the call here."""
    environ = os.environ if environ is None else environ
    if environ.get("ROS2_LITE_NO_DEFER") or environ.get(_DEFERRED):
        return None
    argv0 = sys.argv[0] if argv0 is None else argv0
    own = os.path.realpath(argv0) if argv0 and os.path.exists(argv0) else None
    for folder in environ.get("PATH", "").split(os.pathsep):
        candidate = os.path.join(folder or ".", "ros2")
        if not (os.path.isfile(candidate) and os.access(candidate, os.X_OK)):
            continue
        real = os.path.realpath(candidate)
        if real != own and not _is_shim(real):
            return [candidate]
    if importlib.util.find_spec("ros2cli") is not None:
        # ros2cli's own entry point, as its distribution declares it.
        target = ("ros2cli.cli", "main")
        for ep in metadata.entry_points(group="console_scripts", name="ros2"):
            if not ep.value.startswith("ros2_lite"):
                target = (ep.module, ep.attr)
                break
        code = (f"import sys\nfrom {target[0]} import {target[1]} as main\n"
                "sys.argv[0] = 'ros2'\nsys.exit(main())\n")
        return [sys.executable, "-c", code]
    return None


def dispatch(argv: list[str]) -> int:
    if not argv:
        print(USAGE, end="", file=sys.stderr)
        return 2
    verb, rest = argv[0], argv[1:]
    if verb in ("-h", "--help"):
        print(USAGE, end="")
        return 0
    if verb == "run":
        from ros2_lite import run
        return run.main(rest)
    if verb == "topic":
        from ros2_lite import topic
        return topic.main(rest)
    if verb == "node":
        from ros2_lite import node
        return node.main(rest)
    if verb == "bag":
        from ros2_lite import bag
        return bag.main(rest)
    if verb == "service":
        from ros2_lite import service
        return service.main(rest)
    if verb == "param":
        from ros2_lite import param
        return param.main(rest)
    if verb == "lifecycle":
        from ros2_lite import lifecycle
        return lifecycle.main(rest)
    kind = "option" if verb.startswith("-") else "verb"
    raise CliError(f"{kind} '{verb}' is not supported by this minimal ros2 (ros2_lite); supported verbs: "
                   f"{', '.join(VERBS)} (see ros2 -h). Install ros2cli for the others.", usage=True)


def _command_name(argv: list[str]) -> str:
    """What an error message is signed with: ``ros2 topic echo``, ``ros2 run``, or ``ros2``."""
    if not argv or argv[0] not in VERBS:
        return "ros2"
    if argv[0] != "run" and len(argv) > 1 and not argv[1].startswith("-"):
        return f"ros2 {argv[0]} {argv[1]}"
    return f"ros2 {argv[0]}"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    real = find_real_ros2()
    if real:
        os.environ[_DEFERRED] = "1"
        os.execv(real[0], real + argv)
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:   # a background job's: Ctrl-C and a
        signal.signal(signal.SIGINT, signal.default_int_handler)   # supervisor's SIGINT still end it
    try:
        return dispatch(argv)
    except CliError as exc:
        print(f"{_command_name(argv)}: error: {exc}", file=sys.stderr)
        return exc.status
    except KeyboardInterrupt:
        # Ctrl-C is how echo, hz and play are meant to end: no traceback, status 0.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        return 0
    except BrokenPipeError:
        # `ros2 topic echo ... | head`: the reader left; that is not an error.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
