"""The trainer node as a process: parameters, progress topic, run directory, Ctrl-C, errors."""

import csv
import json
import subprocess
import time

import pytest
from std_msgs.msg import String

from gridnav_agent.policy import load_policy
from gridnav_core import interfaces as ifc
from launch_harness import NodeProcess, executable, ros_env

pytestmark = pytest.mark.ros


def test_trainer_runs_to_its_budget_and_fills_the_run_dir(domain_id, probe, tmp_path):
    probe.subscribe(ifc.TRAINER_PROGRESS)
    run_dir = tmp_path / "run"
    node = NodeProcess("trainer", domain_id=domain_id, params={
        "scenario": "fixed-dynamic", "obstacles": 2, "episodes": 600, "preset": "paper",
        "run_dir": str(run_dir), "eval_every": 300, "test_episodes": 100, "progress_interval": 0.2})
    done = probe.wait_for("/trainer/progress", lambda m: json.loads(m.data)["event"] == "done", timeout=120)
    assert node.proc.wait(30) == 0, node.output()
    events = [json.loads(m.data) for m in probe.messages("/trainer/progress")]
    # The run dir has every evaluation: before training, the early points of the curve, then
    # every eval_every; the topic has those published after the probe found the trainer.
    rows = list(csv.DictReader((run_dir / "metrics.csv").open()))
    assert [int(r["milestone"]) for r in rows] == [0, 100, 200, 300, 600]
    heard = [e["milestone"] for e in events if e["event"] == "eval"]
    assert heard and heard == [0, 100, 200, 300, 600][-len(heard):]
    assert any(e["event"] == "progress" for e in events)
    summary = json.loads(done.data)
    assert 0.0 <= summary["accuracy"] <= 1.0 and summary["policy"] == str(run_dir / "policy.pt")
    assert load_policy(run_dir / "policy.pt").metadata["scenario"] == "fixed-dynamic"
    assert [int(r["episodes"]) >= int(r["milestone"]) for r in rows] == [True] * 5
    assert {"episodes", "steps", "epsilon", "loss", "accuracy", "path_cost_ratio", "wall_time"} <= set(rows[0])
    assert list((run_dir / "tensorboard").glob("events.out.tfevents.*"))
    assert (run_dir / "accuracy.png").exists()
    assert (run_dir / "checkpoints" / "episode_0000300.pt").exists()
    assert "test accuracy" in node.output()


def test_ctrl_c_saves_a_checkpoint_that_resume_continues(domain_id, probe, tmp_path):
    probe.subscribe(ifc.TRAINER_PROGRESS)
    run_dir = tmp_path / "run"
    params = {"episodes": 100000, "preset": "paper", "run_dir": str(run_dir), "eval_every": 0,
              "progress_interval": 0.2, "tensorboard": False}
    node = NodeProcess("trainer", domain_id=domain_id, params=params)
    probe.wait_for("/trainer/progress", lambda m: json.loads(m.data).get("episodes", 0) > 200, timeout=120)
    node.stop(timeout=30)            # asserts exit status 0
    assert "saved" in node.output() and (run_dir / "checkpoints" / "latest.pt").exists()
    assert "Traceback" not in node.output()
    stopped_at = load_policy(run_dir / "checkpoints" / "latest.pt").metadata["episodes_trained"]
    assert stopped_at > 200

    probe.clear("/trainer/progress")
    again = NodeProcess("trainer", domain_id=domain_id, params={**params, "resume": "auto"})
    first = probe.wait_for("/trainer/progress", lambda m: json.loads(m.data)["event"] == "progress", timeout=120)
    assert json.loads(first.data)["episodes"] >= stopped_at
    again.stop(timeout=30)
    assert f"at episode {stopped_at}" in again.output()


@pytest.mark.parametrize("params,message", [
    ({"episods": 5}, "unknown parameter(s) episods"),
    ({"preset": "quick"}, "unknown preset 'quick'"),
    ({"scenario": "static"}, "unknown scenario 'static'"),
    ({"episodes": "many"}, "'episodes' of node 'trainer' must be int"),
    ({"device": "tpu"}, "device must be cpu, cuda or cuda:N, got 'tpu'"),
    ({"test_episodes": 0}, "test_episodes must be at least 1, got 0"),
    ({"threads": -3}, "threads must be at least 1, got -3"),
    ({"eval_every": -1}, "eval_every must be 0 (evaluate at the end only) or more, got -1"),
    ({"progress_interval": -1.0}, "progress_interval must be a positive number of seconds, got -1.0"),
    ({"checkpoint_every_s": 0.0}, "checkpoint_every_s must be a positive number of seconds"),
])
def test_bad_parameters_exit_with_a_clear_error(domain_id, params, message, tmp_path):
    argv = [executable("trainer"), "--ros-args"] + [x for k, v in params.items() for x in ("-p", f"{k}:={v}")]
    res = subprocess.run(argv, env=ros_env(domain_id), capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert message in res.stderr and "Traceback" not in res.stderr, res.stderr


@pytest.mark.parametrize("args,message", [
    (["-p", "seed"], "'seed' is not NAME:=VALUE"),
    (["-p", "seed:=1:"], "is not a readable value"),
    (["-p", "resume:="], "gives resume no value"),
    (["-p", "episodes:=50", "-p", "episodes:=abc"], "parameter episodes is given twice"),
])
def test_a_malformed_command_line_is_one_line_and_exit_2(domain_id, args, message, tmp_path):
    res = subprocess.run([executable("trainer"), "--ros-args", *args], env=ros_env(domain_id), capture_output=True,
                         text=True, timeout=60, cwd=tmp_path)
    assert res.returncode == 2 and message in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_resuming_a_checkpoint_of_another_network_is_refused(domain_id, tmp_path):
    from gridnav_agent.trainer import RunSettings, Trainer
    t = Trainer(RunSettings(episodes=20, preset="paper", eval_every=0, test_episodes=10,
                            run_dir=str(tmp_path / "paper"), tensorboard=False))
    t.finish()
    res = subprocess.run([executable("trainer"), "--ros-args", "-p", "preset:=fast", "-p",
                          f"resume:={tmp_path / 'paper' / 'policy.pt'}", "-p", f"run_dir:={tmp_path / 'fast'}"],
                         env=ros_env(domain_id), capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 2 and "holds a mlp 240-164-150-8 network; preset 'fast' builds" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr


def test_a_kill_before_the_first_evaluation_loses_at_most_the_checkpoint_interval(domain_id, tmp_path):
    run_dir = tmp_path / "run"
    latest = run_dir / "checkpoints" / "latest.pt"
    node = NodeProcess("trainer", domain_id=domain_id, params={
        "episodes": 100000, "preset": "paper", "run_dir": str(run_dir), "eval_every": 0, "test_episodes": 10,
        "checkpoint_every_s": 1.0, "tensorboard": False})
    saved = None
    deadline = time.monotonic() + 120
    while saved is None or saved < 100:     # a timed checkpoint with training in it (no evaluation ran)
        assert time.monotonic() < deadline and node.alive(), node.output()[-2000:]
        try:
            saved = load_policy(latest).metadata["episodes_trained"]
        except Exception:   # not written yet
            saved = None
        time.sleep(0.1)
    node.process.kill()                     # SIGKILL: no chance to save on the way out
    meta = load_policy(latest).metadata
    assert meta["episodes_trained"] >= 100 and meta["last_eval"] is None
    again = NodeProcess("trainer", domain_id=domain_id, params={
        "episodes": meta["episodes_trained"] + 50, "preset": "paper", "run_dir": str(run_dir), "eval_every": 0,
        "test_episodes": 10, "resume": "auto", "tensorboard": False})
    assert again.proc.wait(120) == 0, again.output()
    assert f"resuming from {latest} at episode {meta['episodes_trained']}" in again.output()


def tmpfs(path, size: str):
    path.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {res.stderr.decode().strip()}")
    return path


@pytest.fixture
def small_disk(tmp_path):
    disk = tmpfs(tmp_path / "disk", "700k")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def every_row_has_its_checkpoint(run_dir):
    rows = list(csv.DictReader((run_dir / "metrics.csv").open())) if (run_dir / "metrics.csv").exists() else []
    for row in rows:
        path = run_dir / "checkpoints" / f"episode_{int(row['milestone']):07d}.pt"
        assert load_policy(path).metadata["episodes_trained"] == int(row["episodes"]), row
    return rows


def rows_so_far(run_dir):
    try:
        return every_row_has_its_checkpoint(run_dir)
    except (ValueError, KeyError):   # a row being written as we read
        return []


def test_a_full_disk_is_one_error_line_and_nothing_recorded_unsaved(domain_id, small_disk):
    run_dir = small_disk / "run"
    res = subprocess.run([executable("trainer"), "--ros-args", "-p", "preset:=paper", "-p", "episodes:=5000",
                          "-p", "eval_every:=500", "-p", "test_episodes:=50", "-p", f"run_dir:={run_dir}"],
                         env=ros_env(domain_id), capture_output=True, text=True, timeout=300)
    out = res.stdout + res.stderr
    assert res.returncode == 1 and "Traceback" not in out, out[-3000:]
    errors = [line for line in out.splitlines() if "ERROR" in line or line.startswith("error")]
    assert len(errors) == 1 and "No space left on device" in errors[0], errors
    every_row_has_its_checkpoint(run_dir)
    assert not list((run_dir / "checkpoints").glob(".*.tmp")), "a half-written checkpoint was left"


def test_a_run_dir_on_a_read_only_disk_is_refused_at_start(domain_id, small_disk):
    subprocess.run(["mount", "-o", "remount,ro", str(small_disk)], check=True)
    res = subprocess.run([executable("trainer"), "--ros-args", "-p", f"run_dir:={small_disk / 'run'}"],
                         env=ros_env(domain_id), capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "Read-only file system" in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_a_disk_made_read_only_mid_run_keeps_the_last_checkpoint(domain_id, tmp_path):
    disk = tmpfs(tmp_path / "disk", "50m")
    try:
        run_dir = disk / "run"
        node = NodeProcess("trainer", domain_id=domain_id, params={
            "preset": "paper", "episodes": 100000, "eval_every": 200, "test_episodes": 50, "run_dir": str(run_dir)})
        deadline = time.monotonic() + 120
        while len(rows_so_far(run_dir)) < 3:   # a few evaluations saved
            assert time.monotonic() < deadline and node.alive(), node.output()[-2000:]
            time.sleep(0.1)
        subprocess.run(["mount", "-o", "remount,ro", str(disk)], check=True)
        assert node.proc.wait(120) == 1, node.output()[-2000:]
        out = node.output()
        assert "Read-only file system" in out and "Traceback" not in out, out[-3000:]
        rows = every_row_has_its_checkpoint(run_dir)
        assert load_policy(run_dir / "checkpoints" / "latest.pt").metadata["episodes_trained"] >= int(
            rows[-1]["episodes"])
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)
