"""When the agent holds the robot, from the bridge's firebird/status (gridnav_agent.bridge_hold, no ROS)."""

import pytest

from gridnav_agent.bridge_hold import BridgeHold
from gridnav_core import interfaces as ifc

IDLE, MOVING, DISCONNECTED, ESTOP, INACTIVE = (ifc.FIREBIRD_IDLE, ifc.FIREBIRD_MOVING, ifc.FIREBIRD_DISCONNECTED,
                                               ifc.FIREBIRD_ESTOP, ifc.FIREBIRD_INACTIVE)


def feed(hold, statuses):
    """The pauses each status asks for (None where none)."""
    return [hold.observe(s) for s in statuses]


def test_a_graph_starting_holds_while_the_bridge_takes_no_move_and_latches_nothing():
    hold = BridgeHold()
    assert not hold.holds                          # no bridge heard (the sim's direct mode): nothing held
    for status in (INACTIVE, DISCONNECTED):       # configured; activated while its port is not there yet
        assert hold.observe(status) is None and hold.holds
    assert hold.observe(IDLE) is None and not hold.holds and hold.latched is None
    assert hold.released() is None


@pytest.mark.parametrize("lost, words", [(INACTIVE, "deactivated"), (DISCONNECTED, "lost its port")])
@pytest.mark.parametrize("driving", [IDLE, MOVING])
def test_a_bridge_that_stops_taking_moves_latches_a_pause_until_it_is_over_and_beyond(lost, words, driving):
    hold = BridgeHold()
    feed(hold, [INACTIVE, IDLE, driving])
    reason = hold.observe(lost)
    assert reason is not None and words in reason and "agent/pause" in reason
    assert hold.holds and hold.latched == lost
    assert hold.released() is None                 # still inactive or disconnected
    assert hold.observe(lost) is None              # said once
    assert hold.observe(IDLE) is None and not hold.holds
    line = hold.released()
    assert line.startswith("the bridge is idle again; still paused") and hold.latched is None
    assert hold.released() is None


def test_the_emergency_stop_latches_from_any_status_and_its_release_is_said_once():
    for before in (None, INACTIVE, IDLE, DISCONNECTED):
        hold = BridgeHold()
        if before is not None:
            hold.observe(before)
        assert "emergency stop engaged" in hold.observe(ESTOP) and hold.holds
        assert hold.observe(INACTIVE) is None      # released while the bridge is inactive: held, not latched anew
        assert hold.released().startswith("emergency stop released; still paused")
        assert hold.holds and hold.released() is None


def test_a_deactivate_while_the_stop_is_engaged_keeps_the_stops_latch():
    hold = BridgeHold()
    feed(hold, [IDLE, ESTOP])
    assert hold.latched == ESTOP
    assert hold.observe(IDLE) is None and hold.released().startswith("emergency stop released")
    assert "deactivated" in hold.observe(INACTIVE)   # idle again, then deactivated: a pause of its own
