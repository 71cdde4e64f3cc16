"""``transfer`` through the whole graph, briefly: both conditions (zero-shot, fine-tuned) of a
300-episode policy, every episode refereed by the physical arena model's sim over serial bytes.
A long end-to-end check (about a minute): ``make test-long``."""

import json
import subprocess

import pytest
import torch

from gridnav_agent.trainer import RunSettings, Trainer
from launch_harness import BIN, ros_env, unique_domain_id


@pytest.mark.ros
@pytest.mark.slow
def test_a_short_transfer_run_through_the_graph(tmp_path):
    torch.set_num_threads(1)
    t = Trainer(RunSettings(scenario="dynamic-dynamic", obstacles="random", episodes=300, preset="fast",
                            eval_every=0, test_episodes=100, run_dir=str(tmp_path / "sim"), tensorboard=False))
    while not t.done:
        t.train_for(5)
    policy = t.finish()
    out = tmp_path / "out"
    domain = min(unique_domain_id(), 89)   # the two conditions take this domain and the next
    proc = subprocess.run([str(BIN / "transfer"), "--policy", str(policy), "--conditions", "zero-shot", "fine-tuned",
                           "--zero-shot-episodes", "2", "--episodes", "1", "--test-every", "1", "--test-episodes", "1",
                           "--out", str(out), "--domain-id", str(domain)],
                          env=ros_env(domain), cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = json.loads((out / "transfer.json").read_text())
    zero, fine = data["results"]["zero-shot"], data["results"]["fine-tuned"]
    assert [r["phase"] for r in zero["records"]] == ["test", "test"]
    assert [r["phase"] for r in fine["records"]] == ["test", "train", "test"]
    for r in zero["records"] + fine["records"]:
        # every episode was refereed by the sim and came back with an outcome and its path
        assert r["outcome"] in ("success", "collision", "timeout"), r
        assert r["episode"]["world"] == "physical" and r["episode"]["mode"] == "serial"
        # the motor commands as they reached the robot, each with its time and the pose then
        names = [c[0] for c in r["episode"]["commands"]]
        assert "forward" in names and set(names) <= {"forward", "left", "right", "stop"}
        assert (r["episode"]["command_at_contact"] in ("forward", "left", "right", "stop")) == (r["outcome"] == "collision")
    assert [b["trained"] for b in fine["blocks"]] == [0, 1] and not fine["cut_short"]
    text = (out / "transfer.md").read_text()
    assert "| real training episodes | zero-shot | fine-tuned |" in text and "finished" in text
    assert (out / "transfer.png").stat().st_size > 1000
