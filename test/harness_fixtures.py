"""The fixtures every test folder shares (test/, test_long/, test_console/): a fresh ROS domain,
a probe node in it, and nothing left running after a test. Each folder's conftest imports them."""

import pytest

from launch_harness import Probe, kill_leftovers, release_domains, unique_domain_id


@pytest.fixture(autouse=True)
def no_leftover_processes():
    """Whatever a test started as a NodeProcess is gone after it, passed or failed, and the
    ROS domains it claimed are free again."""
    yield
    kill_leftovers()
    release_domains()


@pytest.fixture
def domain_id():
    return unique_domain_id()


@pytest.fixture
def probe(domain_id):
    with Probe(domain_id) as p:
        yield p
