"""Several gridnav nodes in one process, with one executor (a composed mode).

    ros2 run gridnav_core container perception agent [--ros-args --params-file FILE ...]
    ros2 run gridnav_core container --list

Each package names its nodes in the ``gridnav.nodes`` entry-point group of its setup.py, so
this ground package starts them without importing any of them by name. Nodes in one process
hand big messages to each other as arrays (:mod:`gridnav_core.composition`): the camera frame
goes to perception, and the grid state to the agent, without a trip through DDS. Every topic
is still published for readers in other processes. Parameters and remappings go after
``--ros-args`` as for a single node; a parameter file's sections are named by node.
"""

from __future__ import annotations

import sys
from importlib.metadata import entry_points

from .node import run

GROUP = "gridnav.nodes"


def known_nodes() -> dict:
    """The installed nodes by name: {name: entry point}."""
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def main(argv=None) -> int:
    argv = list(sys.argv if argv is None else argv)
    ours = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    rest = argv[len(ours) + 1:]
    known = known_nodes()
    names = ", ".join(sorted(known)) or "none installed"
    if not ours or ours[0] in ("-h", "--help"):
        print(__doc__.strip().splitlines()[0] + f"\n\nusage: container NODE [NODE ...] [--ros-args ...]\n"
              f"nodes: {names}", file=sys.stderr if not ours else sys.stdout)
        return 2 if not ours else 0
    if ours == ["--list"]:
        print("\n".join(sorted(known)))
        return 0
    unknown = [n for n in ours if n not in known]
    if unknown:
        print(f"error: no node named {', '.join(unknown)} (installed: {names})", file=sys.stderr)
        return 2
    if len(set(ours)) != len(ours):
        print(f"error: a node named twice in {' '.join(ours)} (two nodes of one name would share "
              "parameters and topics)", file=sys.stderr)
        return 2
    try:
        factories = [known[n].load() for n in ours]
    except ImportError as exc:   # a package whose node is named but whose code is broken or absent
        print(f"error: cannot load a node: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:    # Ctrl-C while torch and OpenCV load
        return 130
    return run(*factories, args=[argv[0], *rest])


if __name__ == "__main__":
    raise SystemExit(main())
