"""The trainer node as a process: parameters, progress topic, run directory, Ctrl-C, errors."""

import csv
import json
import subprocess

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
    node.stop(timeout=30)
    assert "saved" in node.output() and (run_dir / "checkpoints" / "latest.pt").exists()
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
])
def test_bad_parameters_exit_with_a_clear_error(domain_id, params, message, tmp_path):
    argv = [executable("trainer"), "--ros-args"] + [x for k, v in params.items() for x in ("-p", f"{k}:={v}")]
    res = subprocess.run(argv, env=ros_env(domain_id), capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert message in res.stderr
