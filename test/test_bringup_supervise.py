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
