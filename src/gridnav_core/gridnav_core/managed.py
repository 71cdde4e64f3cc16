"""Managed (lifecycle) gridnav nodes: the drivers' states, as ROS 2 drivers have them.

A driver that holds hardware (the Firebird bridge's serial port, the camera) is a managed node:
rclpy's ``LifecycleNode``, brought up through ``configure`` (read the parameters, open the
device) and ``activate`` (act: take actions, publish frames), and down through ``deactivate``
(stop acting, keep the device) and ``cleanup`` (let the device go); ``shutdown`` ends it from
any state. Its lifecycle services (``<node>/change_state``, ``get_state``,
``get_available_transitions``, ``get_available_states``) are rclpy's; ``ros2 lifecycle``
drives them from a terminal, and bringup drives them for the graph.

:class:`ManagedNode` adds gridnav's rules to rclpy's:

- a subclass writes ``configure()``, ``activate()``, ``deactivate()``, ``cleanup()`` and
  ``shutdown()``, each returning nothing when it succeeded or raising :class:`TransitionError`
  with the reason, which is logged as one line ``<transition> failed: <reason>``
  (:data:`FAILED_LINE` reads it back) and kept in :attr:`ManagedNode.failure`; the node stays
  where it was (a failed configure leaves it unconfigured). Any other exception is a bug: one
  line with its type, then rclpy's error processing, which releases everything (``cleanup()``)
  and leaves the node unconfigured;
- ``autostart`` (a parameter of the node's own file): :func:`gridnav_core.node.run` configures
  and then activates it at start, so ``ros2 run`` still starts a driver that works; a failed
  configure then ends the process with one ``error:`` line, exit 2, as a bad parameter always
  did. bringup starts its drivers with ``autostart: false`` and drives the transitions itself;
- a configured driver whose device is not there yet says so in one line,
  ``configured; waiting for <what>`` (:data:`WAITING_LINE`), and keeps retrying in every state.

Timers, services and plain publishers work in every state (the heartbeat, the emergency stop,
the status); only what the subclass gates on ``ManagedNode.active``, and managed
publishers (``create_lifecycle_publisher``), stop while it is not active.
"""

from __future__ import annotations

import re

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

SUCCESS, FAILURE, ERROR = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE, TransitionCallbackReturn.ERROR
#: The primary states (lifecycle_msgs/msg/State labels).
UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = "unconfigured", "inactive", "active", "finalized"
TRANSITIONS = ("configure", "activate", "deactivate", "cleanup", "shutdown")
#: A node's log line saying a transition failed, and why (bringup reports it by node and transition).
FAILED_LINE = re.compile(r"\[(?P<node>[^\]\s]+)\]: (?P<transition>" + "|".join(TRANSITIONS) +
                         r") failed: (?P<reason>.*)$")
#: A node's log line saying it is configured but its device is not there yet.
WAITING_LINE = re.compile(r"\[(?P<node>[^\]\s]+)\]: configured; waiting for (?P<what>.*)$")


class TransitionError(Exception):
    """A transition that cannot be made, and why (a parameter, a permission): the node stays where it was."""


class ManagedNode(LifecycleNode):
    """rclpy's LifecycleNode with gridnav's transitions (see the module's docstring)."""

    #: Set by the subclass from its ``autostart`` parameter: run() configures and activates it.
    autostart = False

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self.failure = ""        # why the last transition failed ("" if it did not)
        self.quiet = False       # run()'s autostart says a failure itself, as an error: line
        self.active = False      # acting: from a successful activate to the next deactivate or shutdown

    # ------------------------------------------------------------ what a subclass writes
    def configure(self) -> None:
        """Read the parameters, open the device (or start waiting for it)."""

    def activate(self) -> None:
        """Start acting; never move anything by itself."""

    def deactivate(self) -> None:
        """Stop acting; the device stays open."""

    def cleanup(self) -> None:
        """Let the device go (back to unconfigured)."""

    def shutdown(self) -> None:
        """From any state: stop and let everything go."""
        self.cleanup()

    def say_unconfigured(self) -> None:
        """The node's first line, from its constructor: what it waits for. (Also, rclpy's first log line
        of a process costs tens of milliseconds, inspecting the caller's source: paid here, before the
        executor and a heartbeat run, not in the first transition.)"""
        self.get_logger().info(
            "unconfigured; " + ("configuring and activating itself (autostart)" if self.autostart else
                                f"waiting to be configured (`ros2 lifecycle set {self.get_fully_qualified_name()} "
                                "configure`, or bringup)"))

    def transitioned(self) -> None:
        """After every transition, made or failed (a subclass updates what it shows, e.g. a status)."""

    # ------------------------------------------------------------ the state
    @property
    def lifecycle_state(self) -> str:
        """The current state's label: unconfigured, inactive, active, finalized (or a transition's)."""
        return self._state_machine.current_state[1]

    # ------------------------------------------------------------ rclpy's callbacks
    # rclpy moves to the new state once the callback has returned, so ``active`` is the node's own
    # flag, true from a successful activate to the start of the next deactivate (or shutdown).
    def _transition(self, name: str, step) -> TransitionCallbackReturn:
        try:
            step()
        except TransitionError as exc:
            self.failure = str(exc)
            if not self.quiet:
                self.get_logger().error(f"{name} failed: {exc}")
            return FAILURE
        except Exception as exc:   # noqa: BLE001 - a bug: said in one line, then rclpy's error processing
            self.failure = f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"{name} failed: {self.failure} (a bug; the node releases everything and "
                                    "stays unconfigured)")
            return ERROR
        self.failure = ""
        return SUCCESS

    def _after(self, result: TransitionCallbackReturn) -> TransitionCallbackReturn:
        self.transitioned()
        return result

    def on_configure(self, state) -> TransitionCallbackReturn:
        return self._after(self._transition("configure", self.configure))

    def on_activate(self, state) -> TransitionCallbackReturn:
        result = self._transition("activate", self.activate)
        if result == SUCCESS:
            super().on_activate(state)   # managed publishers on
            self.active = True
        return self._after(result)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.active = False              # nothing more is acted on from here
        super().on_deactivate(state)     # managed publishers off: nothing more goes out
        result = self._transition("deactivate", self.deactivate)
        if result == FAILURE:            # rclpy: still active
            self.active = True
            super().on_activate(state)
        return self._after(result)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        return self._after(self._transition("cleanup", self.cleanup))

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self.active = False
        super().on_deactivate(state)
        return self._after(self._transition("shutdown", self.shutdown))

    def on_error(self, state) -> TransitionCallbackReturn:
        self.active = False
        super().on_deactivate(state)
        try:
            self.cleanup()
        except Exception as exc:   # noqa: BLE001 - nothing more to do than say it
            self.get_logger().error(f"releasing after a failed transition failed too: {type(exc).__name__}: {exc}")
            return self._after(FAILURE)   # rclpy: finalized
        return self._after(SUCCESS)       # rclpy: unconfigured


def require(condition: bool, message: str) -> None:
    """A check of configure: TransitionError ``message`` unless ``condition``."""
    if not condition:
        raise TransitionError(message)


def is_managed(node) -> bool:
    return isinstance(node, ManagedNode)


def start(nodes) -> None:
    """Autostart: configure every managed node that asks for it, then activate them (run() calls this).

    A failed configure is the user's problem (a parameter, a permission): ParameterError, with
    the node's reason, which run() prints as its one ``error:`` line (exit 2).
    """
    from .node import ParameterError

    chosen = [n for n in nodes if is_managed(n) and n.autostart]
    for step in ("configure", "activate"):
        for node in chosen:
            node.quiet = True
            try:
                result = getattr(node, f"trigger_{step}")()
            finally:
                node.quiet = False
            if result != SUCCESS:
                reason = node.failure or "no reason given"
                raise ParameterError(f"{node.get_name()}: {reason}" if step == "configure"
                                     else f"{node.get_name()}: {step} failed: {reason}")
