"""The fleet measurement in miniature: for 2 robots and then 1, the learner and the robot
graphs (sim in serial mode with the physical arena model, perception, agent in follow mode,
bridge), training blocks shared by the robots and greedy test blocks with the weights frozen."""

import json
import subprocess

import pytest

from launch_harness import BIN, ros_env, unique_domain_id
from test_fleet_hosts import sim_policy  # noqa: F401 (a fixture: a simulator policy of 300 episodes)

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_a_short_fleet_measurement_through_the_graphs(tmp_path, sim_policy):  # noqa: F811
    out = tmp_path / "out"
    domain = unique_domain_id()
    proc = subprocess.run([str(BIN / "fleet"), "--measure", "--robots", "2", "1", "--policy", str(sim_policy),
                           "--budget", "2", "--test-every", "2", "--test-episodes", "2", "--time-scale", "4",
                           "--out", str(out), "--domain-id", str(domain)],
                          env=ros_env(domain), cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = json.loads((out / "fleet.json").read_text())
    assert [r["robots"] for r in data["results"]] == [2, 1]
    for r in data["results"]:
        assert not r["error"] and not r["lost"], r["error"]
        phases = [x["phase"] for x in r["records"]]
        assert phases.count("train") == 2 and phases.count("test") == 2
        assert {x["robot"] for x in r["records"]} <= {f"robot{k}" for k in range(1, r["robots"] + 1)}
        for x in r["records"]:   # every episode was refereed by its robot's sim
            assert x["outcome"] in ("success", "collision", "timeout"), x
            assert x["episode"]["world"] == "physical" and x["episode"]["mode"] == "serial"
        (test,) = r["blocks"]
        assert test["trained"] == 2 and test["episodes"] == 2
        assert len(test["weights_versions"]) == 1, test   # one frozen version for the whole test block
        learner = r["status"]
        # The learner counted what the agents reported (as their referees heard them): every
        # training episode learned, none ignored (the freeze waited for the last report), no test
        # episode learned, and no episode but the refereed ones (the sim's first is refereed, not
        # reset). An end the agent never saw is reported "unseen" at the next reset (about 1 in
        # 100 in the physical model), and counts as neither.
        reports = [e for rs in r["reports"].values() for e in rs]
        real = [e for e in reports if e["outcome"] != "unseen"]
        view = ([(x["phase"], x["robot"], x["outcome"], x["agent_saw"]) for x in r["records"]], reports, learner)
        for name, book in learner["robots"].items():
            assert book["last_report"] == (r["reports"][name][-1]["episode"] if r["reports"][name] else None), view
        robots = learner["robots"].values()
        assert sum(x["training_episodes"] for x in robots) == sum(e["learning"] for e in real), view
        assert sum(x["ignored_episodes"] for x in robots) == 0, view
        assert sum(x["test_episodes"] for x in robots) == sum(not e["learning"] for e in real), view
        assert sum(x["unseen_episodes"] for x in robots) == len(reports) - len(real), view
        assert len(reports) <= len(r["records"]), view   # no report of an episode nobody refereed
        seen_train = sum(x["phase"] == "train" and x["agent_saw"] is not None for x in r["records"])
        assert seen_train >= 1 and sum(e["learning"] for e in real) == seen_train, view
        assert not learner["learning"]
        assert sum(x["dropped"] for x in robots) >= 2
    text = (out / "fleet.md").read_text()
    assert "| robots | real training episodes to target |" in text and "finished" in text
