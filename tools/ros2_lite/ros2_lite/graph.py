"""The rclpy side shared by the topic and node verbs: a hidden node, graph
discovery with a settle time, message type import, and QoS matching."""

from __future__ import annotations

import importlib
import os
import re
import signal
import sys
import time
from typing import Any, Callable

from ros2_lite.errors import CliError

# A fresh process can take seconds to discover a running one: on localhost,
# Fast DDS measured 0.2 s usually but 1 to 2.8 s a third of the time (never
# more, as if a missed first exchange waited for the peer's next 3 s announcement).
# Each process is found on its own, so nothing seen so far tells whether
# another is still to come: without a daemon holding a warm graph, a
# one-shot query has to give discovery the whole period.
DEFAULT_SPIN_TIME = 3.5


class Session:
    """One rclpy context with one hidden node (its name starts with ``_``, so
    ``ros2 node list`` leaves it out, as it does the real tool's own node)."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        # No rclpy signal handlers: Ctrl-C stays a plain KeyboardInterrupt,
        # which cli.main turns into a quiet exit 0.
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(f"_ros2_lite_{os.getpid()}", context=self.context,
                         enable_rosout=False, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def close(self) -> None:
        import rclpy
        # A second Ctrl-C while shutting down should not print a traceback.
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)
        finally:
            signal.signal(signal.SIGINT, previous)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- the graph ---------------------------------------------------------

    def settled(self, snapshot: Callable[[], Any], spin_time: float = DEFAULT_SPIN_TIME) -> Any:
        """``snapshot()`` once discovery has run for ``spin_time`` seconds."""
        time.sleep(max(0.0, spin_time))  # the graph fills in from DDS threads; nothing to spin
        return snapshot()

    def topic_types(self) -> dict[str, list[str]]:
        return {name: list(types) for name, types in self.node.get_topic_names_and_types()}

    def node_names(self) -> list[str]:
        """Fully qualified names of the other nodes in the graph."""
        own = self.node.get_fully_qualified_name()
        names = [join_name(ns, name) for name, ns in self.node.get_node_names_and_namespaces()]
        return sorted(n for n in names if n != own)

    def wait_for_topic(self, topic: str, need_publisher: bool) -> list[str]:
        """The type names of ``topic`` once it is in the graph (and published, if asked).

        Waits without limit, as the real tool does, telling the user once on
        stderr what it is waiting for.
        """
        start, told = time.monotonic(), False
        while True:
            types = self.topic_types().get(topic)
            if types and (not need_publisher or self.node.count_publishers(topic) > 0):
                return types
            if not told and time.monotonic() - start > 1.0:
                what = "a publisher on" if types else "topic"
                print(f"waiting for {what} {topic} (ROS_DOMAIN_ID={domain_id()}); "
                      f"Ctrl-C to stop", file=sys.stderr, flush=True)
                told = True
            time.sleep(0.05)  # the graph fills in from DDS threads; nothing to spin


def domain_id() -> str:
    """The ROS domain this process is on, for messages about waiting."""
    return os.environ.get("ROS_DOMAIN_ID", "0")


def join_name(namespace: str, name: str) -> str:
    return ("" if namespace == "/" else namespace.rstrip("/")) + "/" + name


def resolve_topic(name: str, what: str = "topic") -> str:
    """Relative names resolve against the root namespace, as for a node in ``/``."""
    if not name or name == "/":
        raise CliError(f"'{name}' is not a {what} name", usage=True)
    name = name.rstrip("/")
    return name if name.startswith("/") else "/" + name


def is_hidden(name: str) -> bool:
    return any(part.startswith("_") for part in name.split("/") if part)


# -- message types ------------------------------------------------------------

_TYPE_NAME = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)/(?:(msg|srv|action)/)?([A-Za-z_][A-Za-z0-9_]*)")


def import_type(type_name: str, default_kind: str = "msg"):
    """The Python class of ``pkg/msg/Type`` (``pkg/Type`` is accepted too, as ``pkg/<default_kind>/Type``)."""
    match = _TYPE_NAME.fullmatch(type_name)
    if not match:
        example = "std_srvs/srv/SetBool" if default_kind == "srv" else "std_msgs/msg/String"
        what = "service" if default_kind == "srv" else "message"
        raise CliError(f"'{type_name}' is not a {what} type name (expected package/{default_kind}/Type, "
                       f"e.g. {example})", usage=True)
    package, kind, name = match.group(1), match.group(2) or default_kind, match.group(3)
    what = {"msg": "message", "srv": "service", "action": "action"}[kind]
    try:
        module = importlib.import_module(f"{package}.{kind}")
    except ImportError as exc:
        raise CliError(f"{what} type {type_name}: cannot import {package}.{kind} in {sys.executable} "
                       f"({exc}); is the interface package installed?") from None
    try:
        return getattr(module, name)
    except AttributeError:
        known = sorted(n for n in dir(module) if n[:1].isupper())
        raise CliError(f"{what} type {type_name}: {package}.{kind} has no {name!r}; "
                       f"it has: {', '.join(known)}") from None


def pick_type(topic: str, types: list[str]) -> str:
    if len(types) > 1:
        raise CliError(f"{topic} carries several types ({', '.join(types)}); name the one to use, "
                       f"e.g. ros2 topic echo {topic} {types[0]}", usage=True)
    return types[0]


# -- QoS ------------------------------------------------------------------------

RELIABILITY = ("system_default", "reliable", "best_effort")
DURABILITY = ("system_default", "transient_local", "volatile")


def matching_qos(publishers, reliability: str | None = None, durability: str | None = None,
                 depth: int = 10):
    """A subscription profile that hears every publisher in ``publishers``.

    A best-effort subscription matches reliable and best-effort publishers
    alike, but a reliable one hears only reliable publishers; likewise a
    transient-local subscription only matches transient-local publishers,
    while a volatile one matches both (and misses the latched history). So:
    reliable / transient-local only when every publisher offers it. Explicit
    choices win.
    """
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                           ReliabilityPolicy)

    offered = [info.qos_profile for info in publishers]
    if reliability is None:
        every = offered and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        reliability = "reliable" if every or not offered else "best_effort"
    if durability is None:
        every = offered and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        durability = "transient_local" if every else "volatile"
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=getattr(ReliabilityPolicy, reliability.upper()),
                      durability=getattr(DurabilityPolicy, durability.upper()))
