"""The commands around the nodes end cleanly: Ctrl-C or a failing child is a line, not a traceback."""

import signal

import pytest

from launch_harness import NodeProcess

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_reproduce_stops_on_ctrl_c_and_keeps_the_finished_jobs(domain_id, tmp_path):
    out = tmp_path / "out"
    proc = NodeProcess("reproduce", "--table", "II", "--quick", "--seeds", "1", "--jobs", "2", "--out", str(out),
                       domain_id=domain_id, cwd=tmp_path)
    proc.wait_for_output(r"\[1/4\] table II column", timeout=240)
    proc.process.signal(signal.SIGINT)
    assert proc.process.wait(60) == 130, proc.output()[-2000:]
    text = proc.output()
    assert "Traceback" not in text and "reproduce: stopped;" in text and "a rerun continues from there" in text
    assert list((out / "jobs").glob("table_II-col_*-seed_0.json"))


def test_quickstart_stops_on_ctrl_c_during_training_and_does_not_go_on(domain_id, tmp_path):
    proc = NodeProcess("quickstart", "--episodes", "100000", domain_id=domain_id, cwd=tmp_path)
    proc.wait_for_output(r"episode 0: test accuracy", timeout=240)   # the trainer is training
    proc.process.signal(signal.SIGINT)
    assert proc.process.wait(60) == 130, proc.output()[-2000:]
    text = proc.output()
    assert "Traceback" not in text and "stopped during training" in text, text[-2000:]
    assert "closed loop" not in text                     # it did not start the graph afterwards
    assert (tmp_path / "runs" / "quickstart" / "checkpoints" / "latest.pt").is_file()


def test_transfer_stops_on_ctrl_c_and_reports_what_finished(domain_id, tmp_path):
    from gridnav_agent.trainer import RunSettings, Trainer
    t = Trainer(RunSettings(episodes=100, preset="fast", eval_every=0, test_episodes=20,
                            run_dir=str(tmp_path / "sim"), tensorboard=False))
    while not t.done:
        t.train_for(5)
    policy = t.finish()
    proc = NodeProcess("transfer", "--policy", str(policy), "--conditions", "zero-shot", "--zero-shot-episodes",
                       "500", "--out", str(tmp_path / "out"), "--domain-id", str(domain_id), domain_id=domain_id,
                       cwd=tmp_path)
    proc.wait_for_output(r"\[zero-shot\] graph started", timeout=120)
    proc.process.signal(signal.SIGINT)
    assert proc.process.wait(120) == 130, proc.output()[-2000:]
    text = proc.output()
    assert "Traceback" not in text and "stopping the graphs" in text, text[-2000:]
    assert (tmp_path / "out" / "transfer.md").is_file()
