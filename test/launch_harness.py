"""launch_test-style tools without ``launch``: nodes as subprocesses, a probe node.

Processes are started, claimed domains held and leftovers killed by the same
supervision module bringup uses (:mod:`gridnav_bringup.supervise`):

- :func:`unique_domain_id` claims a ``ROS_DOMAIN_ID`` of 1..90 with a file lock
  for the test, so parallel or leftover graphs never see each other
  (91..101 are left to gridnav's experiment tools, e.g. ``transfer``).
- :class:`NodeProcess` starts a node's installed executable (what ``ros2 run``
  would start), logs its output to a file, and on :meth:`NodeProcess.stop`
  sends SIGINT and asserts a clean exit within a deadline; ``heartbeat_period`` hands it
  a heartbeat pipe as bringup does (``supervise.HeartbeatWatch`` reads it).
- :class:`Probe` is a node of the test itself, in its own rclpy context, spun
  in a thread; it records topics and waits on them with deadlines.
"""

from __future__ import annotations

import collections
import os
import re
import signal
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile

from gridnav_bringup import supervise
from gridnav_core import interfaces as ifc
from gridnav_core.node import call_service, new_context, spin_in_background

BIN = supervise.BIN
_claims: list[supervise.DomainClaim] = []

# The tests send SIGINT as a user's Ctrl-C. A test run started in the background of a
# non-interactive shell (`make test &`) has SIGINT ignored, and an ignored signal stays ignored
# in every child: a command that relies on Python's own Ctrl-C (reproduce) would then never see
# it (a clean-clone run failed so). Children of a handled signal start with the default.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def unique_domain_id() -> int:
    """A ROS domain of 1..90 that no other process of this machine holds, held until the test ends."""
    start = 1 + (os.getpid() * 7 + len(_claims) * 13) % 90   # spread concurrent runs over the band
    claim = supervise.claim_domain(supervise.TEST_DOMAINS, start=start)
    _claims.append(claim)
    return claim.domain


def release_domains() -> None:
    while _claims:
        _claims.pop().release()


def ros_env(domain_id: int, **extra: str) -> dict[str, str]:
    return supervise.ros_env(domain_id, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", **extra)


def executable(name: str) -> str:
    path = BIN / name
    if not path.exists():
        raise FileNotFoundError(f"no executable {name!r} in {BIN}; is the package installed (make setup)?")
    return str(path)


def kill_leftovers() -> None:
    """Kill every process a test started and did not stop, and whatever those started."""
    for proc in supervise.running():
        proc.kill()
        proc.finish_output()


class NodeProcess:
    """One node (or any gridnav executable) as a subprocess on a test domain."""

    def __init__(self, exe: str, *args: str, domain_id: int, params: dict[str, Any] | None = None,
                 env: dict[str, str] | None = None, cwd: str | os.PathLike | None = None,
                 heartbeat_period: float | None = None):
        argv = [executable(exe), *args]
        if params:
            argv += ["--ros-args"] + [x for k, v in params.items() for x in ("-p", f"{k}:={_param(v)}")]
        self.argv = argv
        self.name = exe
        log = tempfile.NamedTemporaryFile(prefix=f"{exe}-", suffix=".log", delete=False)
        log.close()
        self.process = supervise.Process(argv, name=exe, env=ros_env(domain_id, **(env or {})), cwd=cwd,
                                         log_path=log.name, heartbeat_period=heartbeat_period)
        self.proc = self.process.proc

    def output(self) -> str:
        return self.process.output()

    def wait_for_output(self, pattern: str, timeout: float = 20.0) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            match = re.search(pattern, self.output())
            if match:
                return match
            if self.proc.poll() is not None:
                match = re.search(pattern, self.output())   # what it printed on its way out
                if match:
                    return match
                break
            time.sleep(0.05)
        raise AssertionError(f"{self.name} did not print /{pattern}/ within {timeout}s "
                             f"(exit {self.proc.poll()}); output:\n{self.output()[-3000:]}")

    def alive(self) -> bool:
        return self.process.alive()

    def stop(self, timeout: float = 15.0, expect: int | None = 0) -> int:
        """SIGINT, as Ctrl-C; asserts the exit status ``expect`` within ``timeout``."""
        if self.alive():
            self.process.interrupt()
            if self.process.wait(timeout) is None:
                self.process.kill()
                raise AssertionError(f"{self.name} ignored SIGINT for {timeout}s; output:\n{self.output()[-3000:]}")
        rc = self.proc.returncode
        self.process.finish_output()
        if expect is not None and rc != expect:
            raise AssertionError(f"{self.name} exited {rc}, expected {expect}; output:\n{self.output()[-3000:]}")
        return rc

    def kill(self) -> None:
        """Kill the process and everything it started."""
        self.process.kill()
        self.process.finish_output()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.kill()


def _param(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_param(v) for v in value) + "]"
    return str(value)


class Probe:
    """The test's own node: subscribe, publish, call services, all with deadlines."""

    def __init__(self, domain_id: int, name: str = "probe"):
        self.context = new_context(domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self._messages: dict[str, collections.deque] = {}
        self._new = threading.Condition(self._lock)
        self._thread = spin_in_background(self.executor, self.context)

    def subscribe(self, topic: "str | ifc.Topic", msg_type=None, qos: QoSProfile | int | None = None,
                  keep: int = 10000, namespace: str = ""):
        """Record every message of ``topic`` (with its arrival time).

        A topic of the gridnav contract (``ifc.GRID_STATE``) brings its type and reader QoS; it is
        recorded under its full name (``/grid_state``, or under ``namespace``).
        """
        if isinstance(topic, ifc.Topic):
            msg_type, qos, topic = msg_type or topic.msg_type, qos or topic.sub_qos(), topic.absolute(namespace)
        qos = 10 if qos is None else qos
        queue = collections.deque(maxlen=keep)
        with self._lock:
            self._messages[topic] = queue

        def store(msg):
            with self._new:
                queue.append((time.monotonic(), msg))
                self._new.notify_all()
        self.node.create_subscription(msg_type, topic, store, qos)
        return queue

    def unsubscribe(self, topic: str) -> None:
        """Stop receiving ``topic`` (what was recorded stays). A probe that keeps taking 1 MB camera
        frames it no longer reads fills its socket buffers, and small messages then wait for DDS's
        retransmission (seconds)."""
        for sub in list(self.node.subscriptions):
            if sub.topic_name == topic:
                self.node.destroy_subscription(sub)

    def messages(self, topic: str) -> list:
        with self._lock:
            return [m for _, m in self._messages[topic]]

    def clear(self, topic: str) -> None:
        with self._lock:
            self._messages[topic].clear()

    def wait_for(self, topic: str, predicate: Callable[[Any], bool] | None = None,
                 timeout: float = 10.0, since: float | None = None):
        """The first message of ``topic`` (arrived after ``since``) that satisfies ``predicate``."""
        deadline = time.monotonic() + timeout
        with self._new:
            while True:
                for t, msg in self._messages[topic]:
                    if (since is None or t >= since) and (predicate is None or predicate(msg)):
                        return msg
                left = deadline - time.monotonic()
                if left <= 0:
                    seen = len(self._messages[topic])
                    raise TimeoutError(f"no matching message on {topic} within {timeout}s ({seen} seen)")
                self._new.wait(left)

    def wait_for_count(self, topic: str, count: int, timeout: float = 10.0) -> list:
        deadline = time.monotonic() + timeout
        with self._new:
            while len(self._messages[topic]) < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"{len(self._messages[topic])} of {count} messages on {topic} within {timeout}s")
                self._new.wait(left)
            return [m for _, m in self._messages[topic]]

    def publisher(self, topic: "str | ifc.Topic", msg_type=None, qos: QoSProfile | int | None = None,
                  namespace: str = ""):
        """A publisher; a topic of the gridnav contract brings its type and QoS."""
        if isinstance(topic, ifc.Topic):
            msg_type, qos, topic = msg_type or topic.msg_type, qos or topic.pub_qos(), topic.absolute(namespace)
        return self.node.create_publisher(msg_type, topic, 10 if qos is None else qos)

    def wait_for_subscriber(self, publisher, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise TimeoutError(f"nobody subscribed to {publisher.topic_name} within {timeout}s")
            time.sleep(0.02)

    def wait_for_no_subscriber(self, publisher, timeout: float = 10.0) -> None:
        """Until every subscription of ``publisher``'s topic is gone (the reader let it go)."""
        deadline = time.monotonic() + timeout
        while publisher.get_subscription_count() > 0:
            if time.monotonic() > deadline:
                raise TimeoutError(f"{publisher.get_subscription_count()} still subscribed to {publisher.topic_name} "
                                   f"after {timeout}s")
            time.sleep(0.02)

    def call(self, srv_type, name: str | None = None, request=None, timeout: float = 10.0, namespace: str = ""):
        """Call a service; ``srv_type`` may be a service of the gridnav contract (``ifc.RESET``)."""
        if isinstance(srv_type, ifc.Service):
            srv_type, name = srv_type.srv_type, srv_type.absolute(namespace)
        client = self.node.create_client(srv_type, name)
        try:
            return call_service(client, request or srv_type.Request(), timeout)
        finally:
            self.node.destroy_client(client)

    def wait_for_node(self, name: str, timeout: float = 15.0) -> None:
        deadline = time.monotonic() + timeout
        while name not in self.node.get_node_names():
            if time.monotonic() > deadline:
                raise TimeoutError(f"node {name} not in the graph within {timeout}s: {self.node.get_node_names()}")
            time.sleep(0.05)

    def close(self) -> None:
        rclpy.try_shutdown(context=self.context)
        self._thread.join(5)
        self.node.destroy_node()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
