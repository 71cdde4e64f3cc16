"""bringup's side of the managed (lifecycle) nodes: asking for a transition over a node's service.

bringup starts the bridge and the camera with ``autostart: false`` and drives them: each is
configured once everything is started, all are then activated, and on the way down each is
deactivated (the bridge's stop byte) before it gets its SIGINT (docs/bringup.md, "Managed
nodes"). A refused transition is reported by node and transition, with the reason the node
logged (:data:`gridnav_core.managed.FAILED_LINE`).
"""

from __future__ import annotations

import time
from typing import Callable

from gridnav_core import interfaces as ifc

#: Seconds to wait for the node's own reason line once it refused a transition (its output
#: comes through a pipe and a reader thread; the reply may overtake it).
REASON_WAIT = 1.0
#: What the node says when it refused without a line of its own.
NO_REASON = "the node gave no reason (see its lines above)"


#: Seconds to wait for a transition's answer before asking the node where it stands. Fast DDS may
#: drop the very first answer of a service: its reply can be sent before the server has matched
#: the client's reply reader ("failed to send response (timeout)" in the node's output, once in a
#: CI run), and the transition is made with nobody told.
ANSWER_WAIT = 2.0
#: The state each transition ends in (lifecycle_msgs/msg/State labels).
GOAL_STATE = {"configure": "inactive", "activate": "active", "deactivate": "inactive",
              "cleanup": "unconfigured", "shutdown": "finalized"}
#: lifecycle_msgs/msg/State: the ids of the states in the middle of a transition start here.
TRANSITIONING = 10


class Refused(Exception):
    """The node answered that the transition failed."""


class Clients:
    """The ChangeState and GetState clients of one managed node. bringup makes them once, before the
    first transition, and keeps them: by the deactivate on the way down discovery has long matched
    them, so the stop byte is not held up (a new client waits for discovery, up to seconds)."""

    def __init__(self, node, managed: str, namespace: str = ""):
        self.change = node.create_client(ifc.CHANGE_STATE.srv_type,
                                         ifc.lifecycle_service(ifc.CHANGE_STATE, managed, namespace))
        self.get = node.create_client(ifc.GET_STATE.srv_type, ifc.lifecycle_service(ifc.GET_STATE, managed, namespace))


def client(node, managed: str, namespace: str = "") -> Clients:
    """The lifecycle clients of ``node`` for the managed node ``managed``."""
    return Clients(node, managed, namespace)


def _answer(client, request, executor, until: float, interrupted) -> tuple[object, str | None]:
    """(the answer or None if none came by ``until``, what interrupted the wait or None)."""
    future = client.call_async(request)
    while not future.done():
        why = interrupted()
        if why is not None:
            return None, why
        if time.monotonic() > until:
            client.remove_pending_request(future)
            return None, None
        executor.spin_once(timeout_sec=0.01)
    if future.exception() is not None:
        return None, f"{client.srv_name} failed: {future.exception()}"
    return future.result(), None


def change_state(clients: Clients, executor, transition: str, timeout: float,
                 interrupted: Callable[[], str | None]) -> str | None:
    """Ask for ``transition`` (a label: configure, activate, ...) over ``clients``, spinning ``executor``;
    None once it is made.

    An answer that does not come within :data:`ANSWER_WAIT` is looked for in the node's state
    (GetState): at the transition's goal, it was made; still where it was, the request is sent
    again. Raises :class:`Refused` when the node answered that it failed (and is not at the goal);
    else the text of why it could not be asked: no service or no answer within ``timeout`` s, or
    what ``interrupted()`` said (a child gone, bringup stopping), which is asked between two waits.
    """
    from lifecycle_msgs.msg import Transition

    deadline = time.monotonic() + timeout
    for c in (clients.change, clients.get):
        while not c.service_is_ready():
            why = interrupted()
            if why is not None:
                return why
            if time.monotonic() > deadline:
                return f"offered no {c.srv_name} within {timeout:g} s"
            executor.spin_once(timeout_sec=0.05)
    request = ifc.CHANGE_STATE.srv_type.Request(transition=Transition(label=transition))
    goal = GOAL_STATE.get(transition)
    sent_again, send = False, True
    while True:
        answer = None
        if send:
            answer, why = _answer(clients.change, request, executor,
                                  min(deadline, time.monotonic() + ANSWER_WAIT), interrupted)
            if why is not None:
                return why
            if answer is not None and answer.success:
                return None
            if answer is not None and not sent_again:
                raise Refused(transition)
        # No answer, or a refusal of a request sent again (the first may have been made): where is it now?
        state, why = _answer(clients.get, ifc.GET_STATE.srv_type.Request(), executor,
                             min(deadline, time.monotonic() + ANSWER_WAIT), interrupted)
        if why is not None:
            return why
        label = state.current_state.label if state is not None else None
        if label == goal:
            return None
        if answer is not None:
            raise Refused(transition)
        if time.monotonic() > deadline:
            return f"did not answer {clients.change.srv_name} within {timeout:g} s"
        # A node in the middle of a transition (state ids from 10) is asked again, not sent it again.
        send = state is None or state.current_state.id < TRANSITIONING
        sent_again = sent_again or send
