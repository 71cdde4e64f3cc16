"""``reproduce --backend ray`` on a local Ray of one CPU, against the multiprocessing backend.

    make test-ray          (installs requirements-ray.txt into .venv, then runs this folder)
    .venv/bin/python -m pytest test_ray

Not collected by ``make test`` (pytest.ini's testpaths is ``test``): it needs Ray, which is
optional. A tiny table (Table IV, column 2, two seeds, 200 episodes each, 50 test episodes)
runs through both backends; training is deterministic per seed, so the two tables must hold
the same numbers.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="Ray is optional: make test-ray installs requirements-ray.txt")

from gridnav_agent.reproduce import aggregate  # noqa: E402
from gridnav_bringup import supervise  # noqa: E402

BIN = Path(sys.executable).parent
TINY = ["--table", "IV", "--columns", "2", "--rows", "100,200", "--seeds", "2", "--preset", "fast",
        "--test-episodes", "50"]
KEYS = ["table_IV-col_2-seed_0", "table_IV-col_2-seed_1"]
RAY_CPUS = ["--backend", "ray", "--jobs", "1"]   # a local Ray of one CPU: the jobs run one after the other


def reproduce(*args: str, cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    out = subprocess.run([str(BIN / "reproduce"), *args], cwd=cwd, capture_output=True, text=True,
                         timeout=timeout, env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})
    assert "Traceback" not in out.stdout + out.stderr, out.stdout[-3000:] + out.stderr[-3000:]
    return out


def numbers(results: list[dict]) -> str:
    """A table's numbers, comparable across runs: the cells and each run's history, wall clocks left out."""
    cells = {"|".join(map(str, k)): v for k, v in aggregate(results).items()}
    runs = sorted(([r["table"], str(r["column"]), r["seed"],
                    [{k: v for k, v in h.items() if k != "wall_time"} for h in r["history"]]] for r in results),
                  key=lambda r: r[2])
    return json.dumps({"cells": cells, "runs": runs}, sort_keys=True)   # NaN is written NaN: equal to itself


def table(out: Path) -> list[dict]:
    return json.loads((out / "table_IV.json").read_text())["runs"]


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """The tiny table, once by multiprocessing (two spawned workers) and once on a local Ray of one CPU."""
    tmp = tmp_path_factory.mktemp("reproduce")
    mp = reproduce(*TINY, "--jobs", "2", "--out", str(tmp / "mp"), cwd=tmp)
    assert mp.returncode == 0, mp.stderr[-3000:]
    started = time.time()
    on_ray = reproduce(*TINY, *RAY_CPUS, "--out", str(tmp / "ray"), cwd=tmp)
    assert on_ray.returncode == 0, on_ray.stderr[-3000:]
    return tmp, mp, on_ray, started


def test_ray_gives_the_table_multiprocessing_gives(both):
    tmp, mp, on_ray, _ = both
    assert "Ray tasks of one CPU on a local Ray of 1 CPU(s)" in on_ray.stdout
    assert len(table(tmp / "ray")) == len(table(tmp / "mp")) == 2
    assert numbers(table(tmp / "ray")) == numbers(table(tmp / "mp"))
    # and so the printed tables, but for the wall clocks in their summary line
    printed = [o.stdout.split("TABLE IV")[1].split("Training wall time")[0] for o in (mp, on_ray)]
    assert printed[0] == printed[1] and "(-)" in printed[0]
    for h in table(tmp / "ray")[0]["history"]:   # a real evaluation, not an empty or failed one
        assert 0.0 <= h["accuracy"] <= 1.0 and h["episodes"] >= h["milestone"]
        assert math.isclose(h["accuracy"] + h["collision_rate"] + h["timeout_rate"], 1.0, abs_tol=1e-6)


def test_each_jobs_file_is_written_when_its_task_ends(both):
    tmp, _, on_ray, started = both
    files = [tmp / "ray" / "jobs" / f"{k}.json" for k in KEYS]
    assert all(f.is_file() for f in files), on_ray.stdout
    saved = [json.loads(f.read_text()) for f in files]
    assert [s["job"]["seed"] for s in saved] == [0, 1] and all(s["result"]["history"] for s in saved)
    # One CPU: the second job ran after the first had ended and been saved, not both saved at the end.
    first, second = sorted(files, key=lambda f: f.stat().st_mtime)
    second_run = json.loads(second.read_text())["result"]["wall_time"]
    assert second.stat().st_mtime - first.stat().st_mtime >= 0.5 * second_run > 0
    assert first.stat().st_mtime >= started
    assert on_ray.stdout.index("[1/2]") < on_ray.stdout.index("[2/2]")


def test_a_rerun_on_ray_skips_the_finished_jobs(both):
    tmp, _, _, _ = both
    out = tmp / "ray"
    kept = out / "jobs" / f"{KEYS[0]}.json"
    dropped = out / "jobs" / f"{KEYS[1]}.json"
    kept_before = kept.read_bytes(), kept.stat().st_mtime_ns
    before = numbers(table(out))
    dropped.unlink()
    rerun = reproduce(*TINY, *RAY_CPUS, "--out", str(out), cwd=tmp)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert "1 of 2 jobs already done" in rerun.stdout and "running the other 1" in rerun.stdout
    assert rerun.stdout.count("] table IV column") == 1     # only the missing job ran
    assert (kept.read_bytes(), kept.stat().st_mtime_ns) == kept_before
    assert dropped.is_file() and numbers(table(out)) == before
    again = reproduce(*TINY, *RAY_CPUS, "--out", str(out), cwd=tmp)   # all done: no Ray started at all
    assert again.returncode == 0 and "2 of 2 jobs already done" in again.stdout
    assert "] table IV column" not in again.stdout and numbers(table(out)) == before


def test_ctrl_c_on_ray_stops_cleanly_and_leaves_no_ray_process(tmp_path):
    out = tmp_path / "out"
    log = tmp_path / "reproduce.log"
    proc = supervise.Process([str(BIN / "reproduce"), "--table", "IV", "--columns", "2", "--rows", "100000",
                              "--seeds", "1", "--preset", "fast", *RAY_CPUS, "--out", str(out)],
                             cwd=tmp_path, log_path=log, env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})
    try:
        deadline = time.monotonic() + 120
        tree: list[int] = []
        while time.monotonic() < deadline:   # until the job's task runs in a Ray worker
            tree = supervise.descendants(proc.pid)
            if any(_name(p).startswith("ray::_run_or_error") for p in tree):
                break
            assert proc.alive(), log.read_text()[-3000:]
            time.sleep(0.5)
        else:
            pytest.fail("the job's Ray task did not start: " + log.read_text()[-3000:])
        time.sleep(2.0)
        proc.signal(signal.SIGINT)
        assert proc.wait(60) == 130, log.read_text()[-3000:]
        text = log.read_text()
        assert "Traceback" not in text and "reproduce: stopped; 0 of 1 jobs are saved" in text, text[-3000:]
        deadline = time.monotonic() + 30   # Ray's processes (the raylet, the GCS, the worker) go with it
        while time.monotonic() < deadline and not all(supervise.gone(p) for p in tree):
            time.sleep(0.5)
        assert all(supervise.gone(p) for p in tree), [(p, _name(p)) for p in tree if not supervise.gone(p)]
    finally:
        proc.kill()
        proc.finish_output()


def _name(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode(errors="replace").strip()
    except OSError:
        return ""
