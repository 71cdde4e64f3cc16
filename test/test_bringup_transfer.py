"""The sim-to-real transfer tool: how it schedules and reads the records. Its short run through
the whole graph is a long check: test_long/test_transfer_run.py (``make test-long``)."""

import math

import pytest

from gridnav_bringup import transfer
from gridnav_bringup.transfer import failure_kind, schedule_for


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


def test_on_board_collisions_are_told_apart_by_pose_map_and_motion_and_the_pose_error_is_reported():
    lost = {**episode("collision", [4.5, 3.2], [3, 4]), "pose_error_cells": 0.7}
    unknown_block = {**episode("collision", [4.5, 3.2], [3, 4]), "pose_error_cells": 0.1}
    scraped = {**episode("collision", [4.5, 4.1], [3, 5], 0.05), "pose_error_cells": 0.1}
    assert [transfer.collision_cause(e) for e in (lost, unknown_block, scraped, None)] == \
        ["pose", "map", "motion", "pose"]
    records = [{"phase": "test", "trained": 0, "outcome": "collision", "episode": e}
               for e in (lost, unknown_block, scraped)]
    records += [{"phase": "test", "trained": 0, "outcome": "success",
                 "episode": {**episode("success"), "pose_error_cells": v}} for v in (0.05, 0.1, 0.2)]
    records.append({"phase": "test", "trained": 0, "outcome": "aborted",
                    "episode": {**episode("aborted"), "pose_error_cells": 9.0}})     # not scored
    table = "\n".join(transfer.onboard_table({"zero-shot": {"records": records}}))
    assert "| zero-shot | 6 | 0.208 | 0.700 | 0.700 | 1 | 1 | 1 |" in table, table


def test_a_referee_takes_the_first_report_whose_end_the_agent_saw():
    unseen, seen = {"episode": 1, "outcome": "unseen"}, {"episode": 2, "outcome": "collision"}
    assert transfer.seen_report([], 0) is None
    # the episode before's "unseen" report, come after this episode's reset, is not this one's
    assert transfer.seen_report([unseen], 0) is None
    assert transfer.seen_report([unseen, seen], 0) is seen
    assert transfer.seen_report([seen, unseen], 1) is None


def test_a_fleet_freezes_its_learner_only_once_it_has_every_report_the_referees_heard():
    from types import SimpleNamespace

    from gridnav_bringup.fleet import heard_all
    referees = {"robot1": SimpleNamespace(agent_episodes=[{"episode": 1}, {"episode": 2}]),
                "robot2": SimpleNamespace(agent_episodes=[])}
    status = {"robots": {"robot1": {"last_report": 1}, "robot2": {"last_report": None}}}
    assert not heard_all(status, referees, ["robot1", "robot2"])
    status["robots"]["robot1"]["last_report"] = 2
    assert heard_all(status, referees, ["robot1", "robot2"])
    assert not heard_all({"robots": {}}, referees, ["robot1"])   # the learner has not heard of robot1 at all
    assert heard_all({"robots": {}}, referees, ["robot2"])       # nothing reported: nothing to wait for
