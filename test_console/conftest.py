"""The browser test's fixtures: test/launch_harness.py's domains, probe and clean-up, and a trained policy."""

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "test")]

from launch_harness import Probe, kill_leftovers, release_domains, unique_domain_id  # noqa: E402


@pytest.fixture(autouse=True)
def no_leftover_processes():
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
