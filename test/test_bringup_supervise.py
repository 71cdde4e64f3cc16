"""The one process-supervision module (gridnav_bringup.supervise): domains, children, their end."""

import os
import signal
import sys
import time

import pytest

from gridnav_bringup import supervise


def test_concurrent_experiments_never_share_a_ros_domain():
    first = supervise.claim_domains(3)
    try:
        second = supervise.claim_domains(2)   # another run: its locks cannot be taken while the first holds them
        try:
            a, b = [c.domain for c in first], [c.domain for c in second]
            assert set(a).isdisjoint(b) and all(91 <= d <= 101 for d in a + b)
        finally:
            for c in second:
                c.release()
    finally:
        for c in first:
            c.release()


def test_a_released_domain_can_be_claimed_again():
    claim = supervise.claim_domain(range(95, 96))
    with pytest.raises(supervise.SuperviseError, match="all ROS domains 95..95 are held"):
        supervise.claim_domain(range(95, 96))
    claim.release()
    supervise.claim_domain(range(95, 96)).release()


def test_a_missing_executable_is_named():
    with pytest.raises(supervise.SuperviseError, match="no executable 'no-such-node'"):
        supervise.find_executable("no-such-node")


BEATER = """
import os, signal, sys, time
fd, period = os.environ["GRIDNAV_HEARTBEAT"].split(":")
for _ in range(int(sys.argv[1])):
    os.write(int(fd), b".")
    time.sleep(float(period))
if sys.argv[2] == "freeze":
    os.kill(os.getpid(), signal.SIGSTOP)
elif sys.argv[2] == "hang":
    time.sleep(60)   # alive and sleeping, no more beats: a hang in a callback looks like this
"""


@pytest.mark.parametrize("how, reason, at_least", [("freeze", "stopped", 0.3), ("hang", "running but not beating", 1.0)])
def test_a_heartbeat_that_stops_while_the_process_lives_is_a_stall(how, reason, at_least):
    """The watch trips on a frozen child (SIGSTOP after a few beats) after the stop timeout, on a child
    that lives on without beating only after the longer hang timeout; once, saying how long it waited."""
    stalls = []
    proc = supervise.Process([sys.executable, "-c", BEATER, "5", how], heartbeat_period=0.02)
    watch = supervise.HeartbeatWatch(proc, 0.3, stalls.append, hang_timeout=1.0)
    try:
        deadline = time.monotonic() + 30
        while not stalls:
            assert time.monotonic() < deadline, "no stall seen"
            time.sleep(0.02)
        assert watch.beats == 5 and stalls[0] >= at_least and watch.stalled == stalls[0]
        assert watch.stalled_reason == reason
        assert proc.alive()   # frozen or hung, not dead
    finally:
        watch.close()
        proc.kill()
        proc.finish_output()
    assert len(stalls) == 1


def test_a_child_that_exits_or_never_beats_is_no_stall():
    stalls = []
    done = supervise.Process([sys.executable, "-c", BEATER, "3", "exit"], heartbeat_period=0.02)
    silent = supervise.Process([sys.executable, "-c", "import time; time.sleep(1.5)"], heartbeat_period=0.02)
    watches = [supervise.HeartbeatWatch(p, 0.2, stalls.append) for p in (done, silent)]
    try:
        assert done.wait(30) == 0 and silent.wait(30) == 0   # an exit is seen elsewhere; no beat, not armed
        time.sleep(0.5)
        assert stalls == [] and watches[0].beats == 3 and watches[1].beats == 0
    finally:
        for w, p in zip(watches, (done, silent)):
            w.close()
            p.finish_output()
    with pytest.raises(ValueError, match="without a heartbeat"):
        supervise.HeartbeatWatch(supervise.Process([sys.executable, "-c", "pass"]), 0.3, stalls.append)
