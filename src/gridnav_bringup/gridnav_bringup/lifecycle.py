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


class Refused(Exception):
    """The node answered that the transition failed."""


def client(node, managed: str, namespace: str = ""):
    """A ChangeState client of ``node`` for the managed node ``managed``. bringup makes it once, before
    the first transition, and keeps it: by the deactivate on the way down discovery has long
    matched it, so the stop byte is not held up (a new client waits for discovery, up to seconds)."""
    return node.create_client(ifc.CHANGE_STATE.srv_type, ifc.lifecycle_service(ifc.CHANGE_STATE, managed, namespace))


def change_state(client, executor, transition: str, timeout: float,
                 interrupted: Callable[[], str | None]) -> str | None:
    """Ask for ``transition`` (a label: configure, activate, ...) over ``client``, spinning ``executor``;
    None once it is made.

    Raises :class:`Refused` when the node answered that it failed; else the text of why it
    could not be asked: no service or no answer within ``timeout`` s, or what ``interrupted()``
    said (a child gone, bringup stopping), which is asked between two waits.
    """
    from lifecycle_msgs.msg import Transition

    deadline = time.monotonic() + timeout
    while not client.service_is_ready():
        why = interrupted()
        if why is not None:
            return why
        if time.monotonic() > deadline:
            return f"offered no {client.srv_name} within {timeout:g} s"
        executor.spin_once(timeout_sec=0.05)
    future = client.call_async(ifc.CHANGE_STATE.srv_type.Request(transition=Transition(label=transition)))
    while not future.done():
        why = interrupted()
        if why is not None:
            return why
        if time.monotonic() > deadline:
            return f"did not answer {client.srv_name} within {timeout:g} s"
        executor.spin_once(timeout_sec=0.01)
    if future.exception() is not None:
        return f"{client.srv_name} failed: {future.exception()}"
    if not future.result().success:
        raise Refused(transition)
    return None
