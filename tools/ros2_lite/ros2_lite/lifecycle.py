"""``ros2 lifecycle nodes | list | get | set``, over a managed node's lifecycle services
(``<node>/get_state``, ``get_available_transitions``, ``get_transition_graph``, ``change_state``)."""

from __future__ import annotations

import difflib
import sys

from ros2_lite.errors import CliError, Parser
from ros2_lite.graph import DEFAULT_SPIN_TIME, Session, domain_id, is_hidden
from ros2_lite.param import DEFAULT_TIMEOUT, node_name

SUBVERBS = ("nodes", "list", "get", "set")
GET_STATE_TYPE = "lifecycle_msgs/srv/GetState"


def lifecycle_nodes(session: Session) -> list[str]:
    """The nodes of the graph that serve ``<node>/get_state`` as a lifecycle GetState (ros2cli's test)."""
    services = dict(session.node.get_service_names_and_types())
    return [n for n in session.node_names() if GET_STATE_TYPE in services.get(f"{n}/get_state", [])]


class Managed:
    """The lifecycle services of one node, called with deadlines."""

    def __init__(self, session: Session, name: str, timeout: float):
        self.session, self.name, self.timeout = session, name, timeout

    def _call(self, service: str, srv_type, request):
        s = self.session
        client = s.node.create_client(srv_type, f"{self.name}/{service}")
        try:
            if not client.wait_for_service(timeout_sec=self.timeout):
                raise self._missing()
            future = client.call_async(request)
            s.executor.spin_until_future_complete(future, timeout_sec=self.timeout)
            if not future.done():
                raise CliError(f"node {self.name} did not answer {service} within {self.timeout:g} s")
            if future.exception() is not None:
                raise CliError(f"{service} of {self.name} failed: {future.exception()}")
            return future.result()
        finally:
            s.node.destroy_client(client)

    def _missing(self) -> CliError:
        nodes = self.session.node_names()
        if self.name in nodes:
            return CliError(f"node {self.name} is not a managed node (it has no lifecycle services)")
        close = difflib.get_close_matches(self.name, nodes, n=3, cutoff=0.6)
        hint = f"; did you mean {' or '.join(close)}?" if close else ""
        return CliError(f"node {self.name} not found within {self.timeout:g} s (ROS_DOMAIN_ID={domain_id()}){hint}")

    def state(self):
        from lifecycle_msgs.srv import GetState
        return self._call("get_state", GetState, GetState.Request()).current_state

    def transitions(self, every: bool = False) -> list:
        from lifecycle_msgs.srv import GetAvailableTransitions
        service = "get_transition_graph" if every else "get_available_transitions"
        return list(self._call(service, GetAvailableTransitions, GetAvailableTransitions.Request())
                    .available_transitions)

    def change(self, transition) -> bool:
        from lifecycle_msgs.srv import ChangeState
        return bool(self._call("change_state", ChangeState, ChangeState.Request(transition=transition)).success)


def _options(p: Parser, node: str = "required") -> None:
    if node == "required":
        p.add_argument("node_name", help="e.g. /firebird_bridge")
    elif node == "optional":
        p.add_argument("node_name", nargs="?", help="e.g. /firebird_bridge (default: every managed node)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="S",
                   help=f"wait up to S seconds for the node's lifecycle services (default {DEFAULT_TIMEOUT})")
    p.add_argument("--include-hidden-nodes", action="store_true", help="accepted; hidden nodes can be named")
    p.add_argument("--no-daemon", action="store_true", help="accepted; there is no daemon anyway")
    p.add_argument("--spin-time", type=float, default=DEFAULT_SPIN_TIME, metavar="SECONDS",
                   help=f"when every node is asked for: how long to let discovery run (default {DEFAULT_SPIN_TIME})")


# -- nodes -----------------------------------------------------------------------------------

def nodes_parser() -> Parser:
    p = Parser(prog="ros2 lifecycle nodes", description="Print the managed (lifecycle) nodes in the graph.")
    p.add_argument("-a", "--all", action="store_true", help="also hidden nodes (a name starting '_')")
    p.add_argument("-c", "--count-nodes", action="store_true", help="print only the number of nodes")
    _options(p, node="none")
    return p


def cmd_nodes(argv: list[str]) -> int:
    args = nodes_parser().parse_args(argv)
    with Session() as s:
        names = s.settled(lambda: lifecycle_nodes(s), args.spin_time)
    names = [n for n in names if args.all or not is_hidden(n)]
    if args.count_nodes:
        print(len(names))
    elif names:
        print(*names, sep="\n")
    return 0


# -- list ------------------------------------------------------------------------------------

def list_parser() -> Parser:
    p = Parser(prog="ros2 lifecycle list", description="Print the transitions a managed node can make now.")
    _options(p)
    p.add_argument("-a", "--all", action="store_true", help="every transition of the state machine")
    return p


def cmd_list(argv: list[str]) -> int:
    args = list_parser().parse_intermixed_args(argv)
    with Session() as s:
        transitions = Managed(s, node_name(args.node_name), args.timeout).transitions(args.all)
    for t in transitions:
        print(f"- {t.transition.label} [{t.transition.id}]\n\tStart: {t.start_state.label}\n\tGoal: {t.goal_state.label}")
    return 0


# -- get -------------------------------------------------------------------------------------

def get_parser() -> Parser:
    p = Parser(prog="ros2 lifecycle get", description="Print the state of a managed node, or of every one.")
    _options(p, node="optional")
    return p


def cmd_get(argv: list[str]) -> int:
    args = get_parser().parse_intermixed_args(argv)
    with Session() as s:
        if args.node_name:
            state = Managed(s, node_name(args.node_name), args.timeout).state()
            print(f"{state.label} [{state.id}]")
            return 0
        for name in s.settled(lambda: lifecycle_nodes(s), args.spin_time):
            if is_hidden(name) and not args.include_hidden_nodes:
                continue
            try:
                state = Managed(s, name, args.timeout).state()
            except CliError as exc:   # gone meanwhile: said, and the others still shown
                print(f"warning: {exc}", file=sys.stderr)
                continue
            print(f"{name}: {state.label} [{state.id}]")
    return 0


# -- set -------------------------------------------------------------------------------------

def set_parser() -> Parser:
    p = Parser(prog="ros2 lifecycle set", description="Ask a managed node for a transition.")
    _options(p)
    p.add_argument("transition", help="a label (configure, activate, deactivate, cleanup, shutdown) or its id")
    return p


def cmd_set(argv: list[str]) -> int:
    args = set_parser().parse_intermixed_args(argv)
    with Session() as s:
        node = Managed(s, node_name(args.node_name), args.timeout)
        available = [t.transition for t in node.transitions()]
        chosen = next((t for t in available if t.label == args.transition), None) or \
            next((t for t in available if str(t.id) == args.transition), None)
        if chosen is None:
            labels = [t.label for t in available]
            close = difflib.get_close_matches(args.transition, labels, n=1, cutoff=0.6)
            hint = f"did you mean {close[0]}? " if close else ""
            state = node.state().label
            raise CliError(f"{node.name} is {state}: it has no transition '{args.transition}' from there ({hint}"
                           "available: " + (", ".join(f"{t.label} [{t.id}]" for t in available) or "none") + ")")
        if not node.change(chosen):
            # As ros2cli, on stderr; unlike it, exit status 1 (a script can tell).
            print("Transitioning failed (the node's log says why)", file=sys.stderr)
            return 1
    print("Transitioning successful")
    return 0


def main(argv: list[str]) -> int:
    commands = {"nodes": cmd_nodes, "list": cmd_list, "get": cmd_get, "set": cmd_set}
    if not argv or argv[0] in ("-h", "--help"):
        print(f"usage: ros2 lifecycle {{{','.join(SUBVERBS)}}} ...\n"
              "  nodes  the managed nodes in the graph          (ros2 lifecycle nodes -h)\n"
              "  list   the transitions a node can make now     (ros2 lifecycle list -h)\n"
              "  get    a node's state                          (ros2 lifecycle get -h)\n"
              "  set    ask a node for a transition             (ros2 lifecycle set -h)",
              file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    if argv[0] not in commands:
        raise CliError(f"'ros2 lifecycle {argv[0]}' is not supported by this minimal ros2 (ros2_lite); "
                       f"supported: {', '.join('ros2 lifecycle ' + v for v in SUBVERBS)}", usage=True)
    return commands[argv[0]](argv[1:])
