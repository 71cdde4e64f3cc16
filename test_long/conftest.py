"""The long end-to-end checks (``make test-long``, which ``.ci/run`` calls after ``make test``):
the fixtures of test/ (harness_fixtures), whose helpers are importable from here."""

import sys
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parent.parent / "test")]

from harness_fixtures import domain_id, no_leftover_processes, probe  # noqa: E402,F401 (fixtures)
