"""launch_test-style tools without ``launch``: nodes as subprocesses, a probe node.

- :func:`unique_domain_id` gives each test its own ``ROS_DOMAIN_ID``, so
  parallel or leftover graphs never see each other.
- :class:`NodeProcess` starts a node's installed executable (what ``ros2 run``
  would start), logs its output to a file, and on :meth:`NodeProcess.stop`
  sends SIGINT and asserts a clean exit within a deadline.
- :class:`Probe` is a node of the test itself, in its own rclpy context, spun
  in a thread; it records topics and waits on them with deadlines.
"""

from __future__ import annotations

import collections
import itertools
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile

from gridnav_sim.rosutil import call_service

BIN = Path(sys.executable).parent
_counter = itertools.count()


def unique_domain_id() -> int:
    """A ROS domain id in 1..90 unlikely to be in use by another test run on this machine
    (91..101 are left to gridnav's experiment tools, e.g. ``transfer``)."""
    return 1 + (os.getpid() * 7 + next(_counter) * 13) % 90


def ros_env(domain_id: int, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0",
               RCUTILS_COLORIZED_OUTPUT="0")
    env.update(extra)
    return env


def executable(name: str) -> str:
    path = BIN / name
    if not path.exists():
        raise FileNotFoundError(f"no executable {name!r} in {BIN}; is the package installed (make setup)?")
    return str(path)


_started: list["NodeProcess"] = []


def kill_leftovers() -> None:
    """Kill every NodeProcess still running (a test that failed before stopping its nodes)."""
    while _started:
        _started.pop().kill()


class NodeProcess:
    """One node (or any gridnav executable) as a subprocess on a test domain."""

    def __init__(self, exe: str, *args: str, domain_id: int, params: dict[str, Any] | None = None,
                 env: dict[str, str] | None = None, cwd: str | os.PathLike | None = None):
        argv = [executable(exe), *args]
        if params:
            argv += ["--ros-args"] + [x for k, v in params.items() for x in ("-p", f"{k}:={_param(v)}")]
        self.argv = argv
        self.name = exe
        self._log = tempfile.NamedTemporaryFile(prefix=f"{exe}-", suffix=".log", delete=False)
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=ros_env(domain_id, **(env or {})), cwd=cwd, start_new_session=True)
        _started.append(self)

    def output(self) -> str:
        return Path(self._log.name).read_text(errors="replace")

    def wait_for_output(self, pattern: str, timeout: float = 20.0) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            match = re.search(pattern, self.output())
            if match:
                return match
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{self.name} did not print /{pattern}/ within {timeout}s "
                             f"(exit {self.proc.poll()}); output:\n{self.output()[-3000:]}")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 15.0, expect: int | None = 0) -> int:
        """SIGINT, as Ctrl-C; asserts the exit status ``expect`` within ``timeout``."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                raise AssertionError(f"{self.name} ignored SIGINT for {timeout}s; output:\n{self.output()[-3000:]}")
        rc = self.proc.returncode
        if expect is not None and rc != expect:
            raise AssertionError(f"{self.name} exited {rc}, expected {expect}; output:\n{self.output()[-3000:]}")
        return rc

    def kill(self) -> None:
        """Kill the process and any it started (bringup's children share its process group)."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait()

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
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self._messages: dict[str, collections.deque] = {}
        self._new = threading.Condition(self._lock)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutting down
                if not self.context.ok():
                    return
                raise

    def subscribe(self, topic: str, msg_type, qos: QoSProfile | int = 10, keep: int = 10000):
        """Record every message of ``topic`` (with its arrival time)."""
        queue = collections.deque(maxlen=keep)
        with self._lock:
            self._messages[topic] = queue

        def store(msg):
            with self._new:
                queue.append((time.monotonic(), msg))
                self._new.notify_all()
        self.node.create_subscription(msg_type, topic, store, qos)
        return queue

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

    def publisher(self, topic: str, msg_type, qos: QoSProfile | int = 10):
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_subscriber(self, publisher, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise TimeoutError(f"nobody subscribed to {publisher.topic_name} within {timeout}s")
            time.sleep(0.02)

    def call(self, srv_type, name: str, request=None, timeout: float = 10.0):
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
