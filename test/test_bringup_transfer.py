"""The sim-to-real transfer tool: a short run through the graph, and how it reads the records.

The smoke run is the real experiment in miniature: a simulator-trained policy, then bringup
with the physical arena model in serial mode for each condition, the tool as referee.
"""

import json
import math
import subprocess

import pytest
import torch

from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_bringup import transfer
from gridnav_bringup.transfer import failure_kind, schedule_for
from launch_harness import BIN, ros_env, unique_domain_id


def test_schedule_tests_before_and_after_every_training_block():
    assert schedule_for(250, 100, 20) == [("test", 20), ("train", 100), ("test", 20), ("train", 100), ("test", 20),
                                          ("train", 50), ("test", 20)]


def episode(outcome, contact=None, hit=None, heading=0.0):
    return {"outcome": outcome, "contact": contact, "hit": hit, "final_pose": [0.0, 0.0, heading]}


def test_failures_are_told_apart_by_where_the_contact_came():
    assert failure_kind(None) == "no record (stuck)"
    assert failure_kind(episode("timeout")) == "timeout"
    # the centre of the robot was in the obstacle's own cell (row 3, column 4)
    assert failure_kind(episode("collision", [4.5, 3.2], [3, 4])) == "centre entered the obstacle's cell"
    # contact from the next cell on a NE heading: the corner of a block beside a diagonal
    assert failure_kind(episode("collision", [3.9, 4.1], [3, 4], math.pi / 4)) == \
        "footprint scraped a corner on a diagonal move"
    assert failure_kind(episode("collision", [4.5, 4.1], [3, 5], 0.05)) == "footprint scraped a side on a straight move"


def record(outcome, cost=5.0, optimal=5.0, command=None, phase="test", trained=0):
    ep = {**episode(outcome, [4.5, 4.1], [3, 5], 0.05), "cost": cost, "optimal_cost": optimal,
          "command_at_contact": command}
    return {"phase": phase, "trained": trained, "outcome": outcome, "episode": ep}


def test_aborted_episodes_are_counted_apart_and_collisions_say_what_the_robot_was_doing():
    cond = transfer.Condition("zero-shot", {}, [], 1)
    cond.records = ([record("success", 5.0, 5.0), record("success", 6.0, 5.0), record("collision", command="forward"),
                     record("collision", command="right"), record("aborted")])
    [b] = transfer.blocks(cond)
    # 4 scored: 2 successes, 2 collisions; the aborted one is in neither count
    assert (b["episodes"], b["successes"], b["aborted"]) == (4, 2, 1)
    assert b["accuracy"] == 0.5 and b["collision"] == 0.5
    assert b["path_cost_ratio"] == pytest.approx((1.0 + 1.2) / 2)
    table = "\n".join(transfer.failure_table({"zero-shot": {"records": cond.records}}))
    assert "| footprint scraped a side on a straight move, driving | 1 (25.0%) |" in table
    assert "| footprint scraped a side on a straight move, turning | 1 (25.0%) |" in table
    assert "Aborted test episodes (a bridge fault ended them; counted apart, not scored): zero-shot 1." in table
    assert transfer.contact_command({"command_at_contact": None}) == "command not recorded"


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
