"""Shortcuts between nodes composed in one process: big messages handed over as arrays.

rclpy has no intra-process transport. Two nodes of one process that talk over a topic still
serialize, copy and deserialize each message through DDS: for a 640x512 camera frame that is
most of the loop's latency (docs/benchmarks.md). When nodes run in one process (``run(A, B)``
in :mod:`gridnav_core.node`, ``ros2 run gridnav_core container``), the producer of a topic
hands each value straight to the consumers of that process, as rclcpp's intra-process
communication does for component containers:

- a producer calls :func:`offer` once for its topic, then :func:`deliver` for each value,
  and publishes the ROS message only when :func:`readers_elsewhere` says someone outside
  the shortcut reads it (a viewer, a recorder, a node of another process);
- a consumer calls :func:`attach` with what to do with a value, and ignores the ROS messages
  of a topic that :func:`offered` says is delivered to it directly (they are the same values).

Topics are keyed by their absolute names (namespaces included), so two robots' graphs in one
process would not cross. Consumers run in the producer's thread, inside its callback: with
one executor per process that is the thread every callback runs in anyway. This module is
pure Python: no rclpy.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

_lock = threading.Lock()
_consumers: dict[str, list[Callable[..., Any]]] = {}
_producers: dict[str, int] = {}


def offer(topic: str) -> Callable[[], None]:
    """Say this process produces ``topic``; returns what withdraws the offer."""
    with _lock:
        _producers[topic] = _producers.get(topic, 0) + 1
    done = threading.Event()

    def withdraw() -> None:
        if done.is_set():
            return
        done.set()
        with _lock:
            _producers[topic] -= 1
            if not _producers[topic]:
                del _producers[topic]
    return withdraw


def offered(topic: str) -> bool:
    """True while a node of this process delivers ``topic`` directly."""
    with _lock:
        return topic in _producers


def attach(topic: str, consumer: Callable[..., Any]) -> Callable[[], None]:
    """Have ``consumer(*value)`` called for each value delivered on ``topic``; returns the detach."""
    with _lock:
        _consumers.setdefault(topic, []).append(consumer)

    def detach() -> None:
        with _lock:
            chain = _consumers.get(topic, [])
            if consumer in chain:
                chain.remove(consumer)
            if not chain:
                _consumers.pop(topic, None)
    return detach


def consumers(topic: str) -> int:
    """How many consumers of this process take ``topic`` directly."""
    with _lock:
        return len(_consumers.get(topic, ()))


def deliver(topic: str, *value: Any) -> int:
    """Call every consumer of ``topic`` with ``value``; how many there were.

    A consumer that raises does not keep the value from the others; the first error is
    raised once all have had it (the producer's node logs it as it would its own).
    """
    with _lock:
        chain = list(_consumers.get(topic, ()))
    error: BaseException | None = None
    for consumer in chain:
        try:
            consumer(*value)
        except Exception as exc:   # noqa: BLE001 - handed back to the producer below
            error = error or exc
    if error is not None:
        raise error
    return len(chain)


def readers_elsewhere(topic: str, subscription_count: int) -> bool:
    """Whether a topic with ``subscription_count`` matched readers (a publisher's
    ``get_subscription_count()``) has any beyond this process's direct consumers.

    Each direct consumer also holds a ROS subscription of the topic (it reads the messages
    when the producer is in another process), and those are counted in ``subscription_count``.
    """
    return subscription_count > consumers(topic)
