"""``ros2 param list | get | set | dump``, over a node's standard parameter services
(``<node>/list_parameters``, ``get_parameters``, ``set_parameters``, ``describe_parameters``)."""

from __future__ import annotations

import difflib
import re
import sys

from ros2_lite import values
from ros2_lite.errors import CliError, Parser
from ros2_lite.graph import DEFAULT_SPIN_TIME, Session, domain_id, is_hidden

SUBVERBS = ("list", "get", "set", "dump")
#: Seconds to wait for a node's parameter services: discovery without a daemon takes up to ~3 s.
DEFAULT_TIMEOUT = 5.0


def node_name(name: str) -> str:
    """``sim`` -> ``/sim``; ``/robot1/sim`` stays."""
    if not name or name == "/" or name.endswith("/"):
        raise CliError(f"'{name}' is not a node name (e.g. /sim)", usage=True)
    return name if name.startswith("/") else "/" + name


def _options(p: Parser, node_required: bool = True) -> None:
    if node_required:
        p.add_argument("node_name", help="e.g. /sim")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="S",
                   help=f"wait up to S seconds for the node's parameter services (default {DEFAULT_TIMEOUT})")
    p.add_argument("--include-hidden-nodes", action="store_true", help="accepted; hidden nodes can be named")
    p.add_argument("--no-daemon", action="store_true", help="accepted; there is no daemon anyway")


class Remote:
    """The parameter services of one node, called with deadlines."""

    def __init__(self, session: Session, name: str, timeout: float):
        from rclpy.parameter_client import AsyncParameterClient

        self.session, self.name, self.timeout = session, name, timeout
        self.client = AsyncParameterClient(session.node, name)

    def wait(self) -> None:
        if self.client.wait_for_services(timeout_sec=self.timeout):
            return
        nodes = self.session.node_names()
        if self.name in nodes:
            raise CliError(f"node {self.name} has no parameter services (it was started without them)")
        close = difflib.get_close_matches(self.name, nodes, n=3, cutoff=0.6)
        hint = f"; did you mean {' or '.join(close)}?" if close else ""
        raise CliError(f"node {self.name} not found within {self.timeout:g} s (ROS_DOMAIN_ID={domain_id()}){hint}")

    def _result(self, future, what: str):
        self.session.executor.spin_until_future_complete(future, timeout_sec=self.timeout)
        if not future.done():
            raise CliError(f"node {self.name} did not answer {what} within {self.timeout:g} s")
        if future.exception() is not None:
            raise CliError(f"{what} of {self.name} failed: {future.exception()}")
        return future.result()

    def names(self) -> list[str]:
        return sorted(self._result(self.client.list_parameters(), "list_parameters").result.names)

    def get(self, names: list[str]) -> list:
        return list(self._result(self.client.get_parameters(names), "get_parameters").values)

    def describe(self, names: list[str]) -> list:
        return list(self._result(self.client.describe_parameters(names), "describe_parameters").descriptors)

    def set(self, name: str, value) -> tuple[bool, str]:
        from rcl_interfaces.msg import Parameter

        result = self._result(self.client.set_parameters([Parameter(name=name, value=value)]),
                              "set_parameters").results[0]
        return result.successful, result.reason

    def missing(self, name: str) -> CliError:
        known = self.names()
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.6)
        hint = f"; did you mean {' or '.join(close)}?" if close else f"; its parameters: {', '.join(known)}"
        return CliError(f"node {self.name} has no parameter '{name}'{hint}")


# -- list ------------------------------------------------------------------------------------

def list_parser() -> Parser:
    p = Parser(prog="ros2 param list", description="Print the parameters of a node, or of every node.")
    p.add_argument("node_name", nargs="?", help="e.g. /sim (default: every node)")
    p.add_argument("--param-type", action="store_true", help="add each parameter's type")
    p.add_argument("--filter", metavar="REGEX", help="only names this regular expression matches (at the start)")
    p.add_argument("--param-prefixes", nargs="+", default=[], metavar="PREFIX", help="only names with these prefixes")
    p.add_argument("--spin-time", type=float, default=DEFAULT_SPIN_TIME, metavar="SECONDS",
                   help=f"without a node: how long to let discovery run (default {DEFAULT_SPIN_TIME})")
    _options(p, node_required=False)
    return p


def cmd_list(argv: list[str]) -> int:
    args = list_parser().parse_args(argv)
    try:
        pattern = re.compile(args.filter) if args.filter else None
    except re.error as exc:
        raise CliError(f"--filter {args.filter!r} is not a regular expression ({exc})", usage=True) from None
    with Session() as s:
        if args.node_name:
            nodes = [node_name(args.node_name)]
        else:
            nodes = [n for n in s.settled(s.node_names, args.spin_time)
                     if args.include_hidden_nodes or not is_hidden(n)]
        for name in nodes:
            remote = Remote(s, name, args.timeout)
            try:
                remote.wait()
            except CliError as exc:
                if args.node_name:
                    raise
                print(f"warning: {exc}", file=sys.stderr)
                continue
            names = [n for n in remote.names()
                     if (not pattern or pattern.match(n))
                     and (not args.param_prefixes or any(n.startswith(p) for p in args.param_prefixes))]
            if not args.node_name and names:
                print(f"{name}:")
            types = {}
            if args.param_type and names:
                types = {d.name: values.TYPE_NAMES.get(d.type, str(d.type)) for d in remote.describe(names)}
            for n in names:
                print(f"  {n} (type: {types.get(n, 'unknown')})" if args.param_type else f"  {n}")
    return 0


# -- get / set / dump --------------------------------------------------------------------------

def get_parser() -> Parser:
    p = Parser(prog="ros2 param get", description="Print the value of a node's parameter.")
    _options(p)
    p.add_argument("parameter_name", help="e.g. camera_rate")
    p.add_argument("--hide-type", action="store_true", help="print the value only")
    return p


def cmd_get(argv: list[str]) -> int:
    args = get_parser().parse_intermixed_args(argv)
    with Session() as s:
        remote = Remote(s, node_name(args.node_name), args.timeout)
        remote.wait()
        found = remote.get([args.parameter_name])
        if not found:  # rclpy answers an unknown name with no values at all
            raise remote.missing(args.parameter_name)
        print(values.get_text(found[0], args.hide_type))
    return 0


def set_parser() -> Parser:
    p = Parser(prog="ros2 param set", description="Set a node's parameter.")
    _options(p)
    p.add_argument("parameter_name", help="e.g. camera_rate")
    p.add_argument("value", help="read as YAML: 15 (integer), 15.0 (double), true, [1, 2], text")
    return p


def cmd_set(argv: list[str]) -> int:
    args = set_parser().parse_intermixed_args(argv)
    with Session() as s:
        remote = Remote(s, node_name(args.node_name), args.timeout)
        remote.wait()
        described = remote.describe([args.parameter_name])
        declared = described[0].type if described else None
        try:
            kind, value = values.parse_parameter(args.value, declared)
        except values.BadValue as exc:
            raise CliError(f"value {exc}", usage=True) from None
        ok, reason = remote.set(args.parameter_name, values.parameter_value(kind, value))
    if not ok:
        # One line with the node's own reason (read-only, out of range, wrong type...).
        raise CliError(f"setting parameter {args.parameter_name} of {remote.name} failed: "
                       f"{reason or 'the node gave no reason'}")
    print("Set parameter successful" + (f": {reason}" if reason else ""))
    return 0


def dump_parser() -> Parser:
    p = Parser(prog="ros2 param dump",
               description="Print a node's parameters as a parameter file (for --ros-args --params-file).")
    _options(p)
    return p


def cmd_dump(argv: list[str]) -> int:
    args = dump_parser().parse_args(argv)
    with Session() as s:
        remote = Remote(s, node_name(args.node_name), args.timeout)
        remote.wait()
        names = remote.names()
        got = remote.get(names) if names else []
    if len(got) != len(names):
        raise CliError(f"node {remote.name} listed {len(names)} parameters but gave {len(got)} values")
    print(values.dump_text(remote.name, {n: values.python_value(v) for n, v in zip(names, got)}))
    return 0


def main(argv: list[str]) -> int:
    commands = {"list": cmd_list, "get": cmd_get, "set": cmd_set, "dump": cmd_dump}
    if not argv or argv[0] in ("-h", "--help"):
        print(f"usage: ros2 param {{{','.join(SUBVERBS)}}} ...\n"
              "  list   a node's parameters         (ros2 param list -h)\n"
              "  get    a parameter's value         (ros2 param get -h)\n"
              "  set    set a parameter             (ros2 param set -h)\n"
              "  dump   all of them as a params file (ros2 param dump -h)",
              file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    if argv[0] not in commands:
        raise CliError(f"'ros2 param {argv[0]}' is not supported by this minimal ros2 (ros2_lite); "
                       f"supported: {', '.join('ros2 param ' + v for v in SUBVERBS)}", usage=True)
    return commands[argv[0]](argv[1:])
