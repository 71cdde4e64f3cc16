"""What every gridnav node shares: parameters from YAML, and its ``main``.

This module imports rclpy; the pure cores never import it.
"""

from __future__ import annotations

import sys
import time
from types import SimpleNamespace
from typing import Any, Callable, Mapping

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import MultiArrayDimension, MultiArrayLayout

from . import config
from .model import BITS_PER_CELL


def state_layout(rows: int, cols: int) -> MultiArrayLayout:
    """The layout of ``/grid_state``: rows x cols x bits, row-major, feature 3 * (r * cols + c) + b
    exactly as the simulator's state."""
    return MultiArrayLayout(dim=[
        MultiArrayDimension(label="rows", size=rows, stride=rows * cols * BITS_PER_CELL),
        MultiArrayDimension(label="cols", size=cols, stride=cols * BITS_PER_CELL),
        MultiArrayDimension(label="bits", size=BITS_PER_CELL, stride=BITS_PER_CELL),
    ], data_offset=0)


class ParameterError(ValueError):
    """An unknown parameter, or a value of the wrong type."""


def call_service(client, request, timeout: float):
    """Call a service from a thread other than the one spinning the client's node.

    TimeoutError names the service when it is not there or does not answer in ``timeout`` s.
    """
    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"service {client.srv_name} not available within {timeout} s")
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError(f"service {client.srv_name} did not answer within {timeout} s")
        time.sleep(0.01)
    return future.result()


def declare_parameters(node: Node, yaml_file: str, descriptions: Mapping[str, str],
                       dynamic: tuple[str, ...] = ()) -> SimpleNamespace:
    """Declare the node's parameters with defaults from ``config/<yaml_file>``.

    ``descriptions`` names every parameter the node has (and says what it is);
    a default missing from the YAML, an override the node does not have, or
    an override of the wrong type raises :class:`ParameterError`. Parameters in
    ``dynamic`` accept any type (e.g. ``obstacles``: 4 or ``random``). An
    integer given for a float parameter is accepted as a float.
    Returns the values as attributes.
    """
    defaults = config.ros_parameters(yaml_file, node.get_name())
    missing = sorted(set(descriptions) - set(defaults))
    extra = sorted(set(defaults) - set(descriptions))
    if missing or extra:
        raise ParameterError(f"{config.config_path(yaml_file)} for node {node.get_name()!r}: "
                             f"missing defaults {missing}, undocumented {extra}")
    overrides = {name: p.value for name, p in node._parameter_overrides.items()  # rclpy keeps them here
                 if not name.startswith("qos_overrides.") and name != "use_sim_time"}
    unknown = sorted(set(overrides) - set(descriptions))
    if unknown:
        raise ParameterError(f"unknown parameter(s) {', '.join(unknown)} for node {node.get_name()!r}; "
                             f"known: {', '.join(sorted(descriptions))}")
    values = {}
    for name, default in defaults.items():
        value = overrides.get(name, default)
        if name not in dynamic:
            value = _coerce(node.get_name(), name, default, value)
        descriptor = ParameterDescriptor(description=descriptions[name], dynamic_typing=name in dynamic)
        node.declare_parameter(name, value, descriptor, ignore_override=True)
        values[name] = value
    return SimpleNamespace(**values)


def _coerce(node: str, name: str, default: Any, value: Any) -> Any:
    if isinstance(default, bool) or isinstance(value, bool):
        if isinstance(default, bool) and isinstance(value, bool):
            return value
    elif isinstance(default, float) and isinstance(value, (int, float)):
        return float(value)
    elif isinstance(default, int) and isinstance(value, int):
        return value
    elif isinstance(default, str) and isinstance(value, str):
        return value
    elif isinstance(default, list) and isinstance(value, (list, tuple)):
        return list(value)
    raise ParameterError(f"parameter {name!r} of node {node!r} must be {type(default).__name__} "
                         f"(like its default {default!r}), got {type(value).__name__} {value!r}")


def run(make_node: Callable[[], Node], args=None) -> int:
    """Init rclpy, spin the node until Ctrl-C or shutdown, tear it down; the exit status.

    A node may define ``close()`` for what must happen on the way out (a
    robot's stop command); it runs before the node is destroyed. A node that
    does its own work between callbacks (the trainer) defines ``work()``: it
    is called in a loop, with callbacks served in between, until it returns
    False; its return value ``status`` (default 0) becomes the exit status.
    """
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = make_node()
        work = getattr(node, "work", None)
        if work is None:
            rclpy.spin(node)
        else:
            while rclpy.ok() and work():
                rclpy.spin_once(node, timeout_sec=0)
            status = getattr(node, "status", 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, config.ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return status
