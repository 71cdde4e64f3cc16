"""Shared fixtures: a fresh ROS domain and a probe node for integration tests (harness_fixtures)."""

from harness_fixtures import domain_id, no_leftover_processes, probe  # noqa: F401 (fixtures)
