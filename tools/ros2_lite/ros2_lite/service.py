"""``ros2 service call SERVICE TYPE [VALUES]`` (and ``ros2 service list``)."""

from __future__ import annotations

import sys
import time

from ros2_lite import values
from ros2_lite.errors import CliError, Parser
from ros2_lite.graph import (DEFAULT_SPIN_TIME, Session, domain_id, import_type, is_hidden, join_name,
                             resolve_topic)

SUBVERBS = ("call", "list")


def call_parser() -> Parser:
    p = Parser(prog="ros2 service call", description="Call a service and print its response.")
    p.add_argument("service_name", help="e.g. /reset")
    p.add_argument("service_type", help="e.g. std_srvs/srv/Trigger")
    p.add_argument("values", nargs="?", default="{}",
                   help="the request's fields as YAML, e.g. \"{data: true}\" (default: all defaults)")
    p.add_argument("-r", "--rate", type=float, metavar="N", help="call again N times a second, until Ctrl-C")
    return p


def service_class(type_name: str):
    cls = import_type(type_name, default_kind="srv")
    if not (hasattr(cls, "Request") and hasattr(cls, "Response")):
        raise CliError(f"{type_name} is not a service type (it has no Request and Response)", usage=True)
    return cls


def _type_name(cls) -> str:
    """``std_srvs.srv.SetBool`` -> ``std_srvs/srv/SetBool``, as the graph names it."""
    return f"{cls.__module__.split('.')[0]}/srv/{cls.__name__}"


def server_types(session: Session, name: str) -> set[str]:
    """The types other nodes serve ``name`` with. (The graph's plain service list also has the
    types of clients, this process's own among them.)"""
    own = session.node.get_fully_qualified_name()
    types: set[str] = set()
    for node, namespace in session.node.get_node_names_and_namespaces():
        if join_name(namespace, node) == own:
            continue
        try:
            served = session.node.get_service_names_and_types_by_node(node, namespace)
        except Exception:  # the node left meanwhile
            continue
        types.update(t for srv, ts in served if srv == name for t in ts)
    return types


def wait_for_service(session: Session, client, name: str, type_name: str) -> None:
    """Until the service is there (without limit, as ros2cli), saying once on stderr what it
    waits for; a service of that name but another type is an error at once."""
    start, told, next_check = time.monotonic(), False, 0.0
    while not client.service_is_ready():
        if time.monotonic() >= next_check:
            offered = server_types(session, name)
            if offered and type_name not in offered:
                raise CliError(f"service {name} has type {', '.join(sorted(offered))}, not {type_name}")
            next_check = time.monotonic() + 0.5
        if not told and time.monotonic() - start > 1.0:
            print(f"waiting for service {name} to become available (ROS_DOMAIN_ID={domain_id()}); Ctrl-C to stop",
                  file=sys.stderr, flush=True)
            told = True
        time.sleep(0.05)  # the graph fills in from DDS threads; nothing to spin


def cmd_call(argv: list[str]) -> int:
    args = call_parser().parse_args(argv)
    if args.rate is not None and not args.rate > 0:
        raise CliError(f"--rate must be positive, not {args.rate}", usage=True)
    name = resolve_topic(args.service_name, what="service")
    srv = service_class(args.service_type)
    request = srv.Request()
    try:
        values.fill_message(request, values.load_mapping(args.values), "")
    except values.BadValue as exc:
        raise CliError(f"request of {args.service_type}: {exc}", usage=True) from None
    with Session() as s:
        client = s.node.create_client(srv, name)
        wait_for_service(s, client, name, _type_name(srv))
        while True:
            started = time.monotonic()
            print(f"requester: making request: {request!r}\n", flush=True)
            future = client.call_async(request)
            while not future.done():
                s.executor.spin_once(timeout_sec=0.1)
            if future.exception() is not None:
                raise CliError(f"calling {name} failed: {future.exception()}")
            print(f"response:\n{future.result()!r}\n", flush=True)
            if args.rate is None:
                return 0
            time.sleep(max(0.0, started + 1.0 / args.rate - time.monotonic()))


def list_parser() -> Parser:
    p = Parser(prog="ros2 service list", description="Print the services in the ROS graph.")
    p.add_argument("-t", "--show-types", action="store_true", help="add each service's type(s)")
    p.add_argument("-c", "--count-services", action="store_true", help="print only the number of services")
    p.add_argument("--include-hidden-services", action="store_true", help="also services with a part starting '_'")
    p.add_argument("--spin-time", type=float, default=DEFAULT_SPIN_TIME, metavar="SECONDS",
                   help=f"how long to let discovery run (default {DEFAULT_SPIN_TIME})")
    p.add_argument("--no-daemon", action="store_true", help="accepted; there is no daemon anyway")
    return p


def cmd_list(argv: list[str]) -> int:
    args = list_parser().parse_args(argv)
    with Session() as s:
        services = s.settled(lambda: dict(s.node.get_service_names_and_types()), args.spin_time)
    names = sorted(n for n in services if args.include_hidden_services or not is_hidden(n))
    if args.count_services:
        print(len(names))
        return 0
    for n in names:
        print(f"{n} [{', '.join(services[n])}]" if args.show_types else n)
    return 0


def main(argv: list[str]) -> int:
    commands = {"call": cmd_call, "list": cmd_list}
    if not argv or argv[0] in ("-h", "--help"):
        print(f"usage: ros2 service {{{','.join(SUBVERBS)}}} ...\n"
              "  call   call a service and print its response (ros2 service call -h)\n"
              "  list   the services in the graph              (ros2 service list -h)",
              file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    if argv[0] not in commands:
        raise CliError(f"'ros2 service {argv[0]}' is not supported by this minimal ros2 (ros2_lite); "
                       f"supported: {', '.join('ros2 service ' + v for v in SUBVERBS)}", usage=True)
    return commands[argv[0]](argv[1:])
