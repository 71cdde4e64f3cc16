"""When the agent holds the robot, read from the bridge's ``firebird/status``. No ROS, no torch.

The rule (docs/firebird.md, "Safety" and "States"): nothing the bridge does moves the robot by
itself; a person says go (``agent/pause`` false).

- **Held at once** while the status says the bridge cannot take a move: ``estop``,
  ``inactive`` (not active: unconfigured, inactive, finalized) or ``disconnected``.
- **Paused, latched**, when the bridge was taking moves and stopped: ``estop`` from any status,
  or ``inactive`` (a deactivate) and ``disconnected`` (its port lost) after ``idle`` or ``moving``.
  The pause outlasts what caused it: after the release, the activate or the port's return the
  agent stays paused until resumed.
- **Not latched** while the bridge has not been taking moves yet (a graph starting: configured,
  then activated; a port not there yet): starting the graph is the go, so the robot goes once
  the bridge is active. An agent that starts while the bridge is inactive counts its own start
  as that go.
- Without a bridge (no status, as in the sim's direct mode) nothing is held.
"""

from __future__ import annotations

from gridnav_core import interfaces as ifc

#: Statuses in which the bridge refuses every action: the agent sends none.
HOLDING = (ifc.FIREBIRD_ESTOP, ifc.FIREBIRD_INACTIVE, ifc.FIREBIRD_DISCONNECTED)


class BridgeHold:
    """Fed each ``firebird/status`` in order (:meth:`observe`); says when to pause and when to hold."""

    def __init__(self):
        self.status: str | None = None
        self.latched: str | None = None   # the status that paused the agent, while it lasts

    def observe(self, status: str) -> str | None:
        """The next status; the reason to pause now (a line for the log), or None."""
        before, self.status = self.status, status
        if status == before:
            return None
        if status == ifc.FIREBIRD_ESTOP:
            self.latched = status
            return (f"emergency stop engaged on {ifc.FIREBIRD_STATUS.name}: paused; after its release the robot "
                    f"stays still until {ifc.AGENT_PAUSE.name} is set false")
        if status in (ifc.FIREBIRD_INACTIVE, ifc.FIREBIRD_DISCONNECTED) and before in ifc.FIREBIRD_DRIVING:
            self.latched = status
            what = "deactivated" if status == ifc.FIREBIRD_INACTIVE else "lost its port"
            again = "activated again" if status == ifc.FIREBIRD_INACTIVE else "reconnected"
            return (f"the bridge {what} ({ifc.FIREBIRD_STATUS.name} {status}): paused; once it is {again} the "
                    f"robot stays still until {ifc.AGENT_PAUSE.name} is set false")
        return None

    def released(self) -> str | None:
        """Once what latched the pause is over: the line to log (the agent stays paused), else None."""
        if self.latched is None or self.status == self.latched:
            return None
        what = "emergency stop released" if self.latched == ifc.FIREBIRD_ESTOP else \
            f"the bridge is {self.status} again"
        self.latched = None
        return f"{what}; still paused until {ifc.AGENT_PAUSE.name} is set false"

    @property
    def holds(self) -> bool:
        """The bridge takes no move now: send none (whatever the pause)."""
        return self.status in HOLDING
