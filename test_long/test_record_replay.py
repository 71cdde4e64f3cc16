"""A session recorded with ``bringup --record`` plays back with ``ros2 bag play``: /camera/image_raw
and /move_done replayed into perception and an agent in infer mode give the recorded /action
sequence again, and the bag holds what was published, checked against what the publishers
themselves say (the bridge's, sim's and agent's log lines, the agent's diagnostics, and the
sim's pose, published once per camera frame right after it). A long end-to-end check (about a
minute and a half): ``make test-long``."""

import json
import re

import pytest

from gridnav_core import interfaces as ifc
from launch_harness import NodeProcess, Probe, unique_domain_id
from test_bringup_record import (SCALE, SHIM, bag_messages, bringup_file, policy,  # noqa: F401 (policy: a fixture)
                                 seed_with_a_short_path)

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_a_recorded_session_replays_into_perception_and_the_agent(policy,  # noqa: F811
        tmp_path, domain_id, probe):
    bag = tmp_path / "session"
    config = bringup_file(tmp_path, scenario="dynamic-dynamic", obstacles=3, seed=seed_with_a_short_path(),
                          camera_rate=10.0, reset_pause=0.8)
    bringup = NodeProcess("bringup", "--config", str(config), "--policy", str(policy), "--episodes", "2",
                          "--time-scale", str(SCALE), "--record", str(bag), "--domain-id", str(domain_id),
                          domain_id=domain_id, cwd=tmp_path, env=SHIM)
    try:
        assert bringup.proc.wait(150) == 0, bringup.output()[-4000:]
    finally:
        bringup.kill()
    text = bringup.output()
    assert "exit statuses: recorder 0, sim 0, perception 0, agent 0, firebird_bridge 0" in text
    assert re.search(r"\[bringup\] recorder records /action, /move_done, /grid_state, /camera/image_raw: agent "
                     r"goes on", text)
    # The recorder stopped last: after the bridge's parting stop and the sim's last line.
    lines = text.splitlines()
    end = next(i for i, x in enumerate(lines) if re.search(r"\[recorder\] +recorded \d+ messages", x))
    assert end > max(i for i, x in enumerate(lines) if re.search(r"\[firebird_bridge\].*sent stop to", x))
    assert end > max(i for i, x in enumerate(lines) if re.search(r"\[sim\].*closed serial port", x))
    assert (bag / "metadata.yaml").is_file()
    recorded = bag_messages(bag)

    # What was published, by the publishers' own account, is what the bag holds.
    moves = [(int(n), int(a)) for n, a in re.findall(r"\[firebird_bridge\].*move (\d+): action (\d)", text)]
    actions = [m.data for _, m in recorded["/action"]]
    assert len(moves) >= 4 and [n for n, _ in moves] == list(range(1, len(moves) + 1))
    assert actions == [a for _, a in moves]       # every action the agent sent, which the bridge played
    # Each move finished is counted on /move_done; a move under way when bringup stopped the graph
    # is not (the bridge's last status then says "moving", or "moving" then "inactive": bringup
    # deactivates the bridge, which drops the move, before its SIGINT).
    statuses = [m.data for _, m in recorded["/firebird/status"]]
    cut_short = statuses[-1] == "moving" or statuses[-2:] == ["moving", "inactive"]
    assert [m.data for _, m in recorded["/move_done"]] == list(range(len(moves) + 1 - cut_short))
    sim_episodes = [(int(n), o, int(k)) for n, o, k in re.findall(r"\[sim\].*episode (\d+): (\w+) after (\d+) moves",
                                                                  text)]
    assert len(sim_episodes) >= 2
    assert [(r["episode"], r["outcome"], r["moves"]) for r in
            (json.loads(m.data) for _, m in recorded["/sim/episode"])] == sim_episodes
    agent_episodes = [(int(n), o, int(k)) for n, o, k in
                      re.findall(r"\[agent\].*episode (\d+): (\w+) after (\d+) moves", text)]
    assert len(agent_episodes) >= 1
    assert [(r["episode"], r["outcome"], r["steps"]) for r in
            (json.loads(m.data) for _, m in recorded["/agent/episode"])] == agent_episodes
    # The agent's own count of actions, in each of its diagnostics reports: the bag holds as many
    # actions published up to that report.
    from gridnav_core.node import read_diagnostics
    reports = [(t, s) for t, m in recorded["/diagnostics"] for s in read_diagnostics(m) if s.name == "agent"]
    assert reports
    for t, status in reports:
        assert sum(1 for ta, _ in recorded["/action"] if ta <= t) == int(status.value("actions")), status
    # The camera frames: the sim publishes its pose right after each frame, so from the first frame
    # that both were recorded for, frames and poses alternate to the end, and each pose without its
    # frame is a frame missing from the bag. The camera's writer keeps its last 10 frames
    # (docs/interfaces.md), so only a recorder stalled for longer than that on a loaded machine
    # can miss one; those are counted, and must be rare. Poses lost would show as two frames in
    # a row: none may be.
    merged = sorted([(t, "i") for t, _ in recorded["/camera/image_raw"]] + [(t, "p") for t, _ in recorded["/sim/pose"]])
    kinds = "".join(k for _, k in merged)
    first = kinds.index("i", kinds.index("p"))
    window = kinds[first:kinds.rindex("p") + 1]
    frames = window.count("p")
    missing = frames - window.count("ip")
    assert frames >= 50 and "ii" not in window and missing <= max(5, frames // 20), kinds
    print(f"camera frames: {frames - missing} of {frames} in the bag")

    # Replay the camera and the move counts into perception and an agent of their own.
    replay_domain = unique_domain_id()
    with Probe(replay_domain) as replay:
        replay.subscribe(ifc.ACTION)
        perception = NodeProcess("perception", domain_id=replay_domain)
        agent = NodeProcess("agent", domain_id=replay_domain, params={"mode": "infer", "policy": str(policy)})
        try:
            agent.wait_for_output(r"waiting for /grid_state", timeout=60)
            play = NodeProcess("ros2", "bag", "play", str(bag), "--topics", "/camera/image_raw", "/move_done",
                               "--rate", "0.5", "--wait-for-subscribers", "30", domain_id=replay_domain, env=SHIM)
            assert play.proc.wait(180) == 0, play.output()
            replayed = replay.wait_for_count("/action", len(actions), timeout=20)
            # (Once, in 8 runs here, the replay's first action was the recording's second, its
            # state a cell on: the logs below say which message the replayed agent missed.)
            assert [m.data for m in replayed] == actions, (agent.output()[-3000:], perception.output()[-2000:],
                                                           play.output()[-1000:])
        finally:
            agent.stop()
            perception.stop()
