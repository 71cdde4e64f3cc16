"""The browser test's fixtures: test/launch_harness.py's domains, probe and clean-up, and a trained policy."""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "test")]

from harness_fixtures import domain_id, no_leftover_processes, probe  # noqa: E402,F401 (fixtures)
