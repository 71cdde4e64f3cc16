"""Nodes composed in one process: the shortcut registry, and the container as a process.

In a container the sim hands its frames to perception as arrays and perception hands the
grid state to the agent; the frame is published as a message only when someone outside the
process reads it.
"""

import json

import numpy as np
import pytest
import yaml

from gridnav_core import composition, interfaces as ifc
from launch_harness import NodeProcess


# ------------------------------------------------------------------ the registry (pure)
def test_a_value_reaches_every_consumer_of_its_topic_and_no_other():
    got_a, got_b, got_other = [], [], []
    detach_a = composition.attach("/t", lambda *v: got_a.append(v))
    detach_b = composition.attach("/t", lambda *v: got_b.append(v))
    detach_other = composition.attach("/robot2/t", lambda *v: got_other.append(v))
    try:
        assert composition.consumers("/t") == 2
        assert composition.deliver("/t", 1, "x") == 2
        assert got_a == got_b == [(1, "x")] and got_other == []
        detach_a()
        detach_a()   # twice is harmless
        assert composition.deliver("/t", 2) == 1 and got_a == [(1, "x")] and got_b[-1] == (2,)
    finally:
        detach_b()
        detach_other()
    assert composition.consumers("/t") == 0 and composition.deliver("/t", 3) == 0


def test_a_failing_consumer_does_not_keep_the_value_from_the_others():
    got = []

    def broken(*_):
        raise RuntimeError("consumer bug")
    detach = [composition.attach("/f", broken), composition.attach("/f", lambda v: got.append(v))]
    try:
        with pytest.raises(RuntimeError, match="consumer bug"):
            composition.deliver("/f", 7)
        assert got == [7]
    finally:
        for d in detach:
            d()


def test_offers_count_until_withdrawn():
    first, second = composition.offer("/o"), composition.offer("/o")
    assert composition.offered("/o")
    first()
    first()   # withdrawing twice withdraws once
    assert composition.offered("/o")
    second()
    assert not composition.offered("/o")


def test_readers_elsewhere_are_the_subscriptions_beyond_this_process_consumers():
    detach = composition.attach("/r", lambda *v: None)
    try:
        assert not composition.readers_elsewhere("/r", 1)   # only the consumer's own subscription
        assert composition.readers_elsewhere("/r", 2)       # and one more reader
    finally:
        detach()
    assert composition.readers_elsewhere("/r", 1) and not composition.readers_elsewhere("/r", 0)


# ------------------------------------------------------------------ the container
def test_the_container_refuses_an_unknown_node_in_one_line(domain_id):
    proc = NodeProcess("container", "sim", "nosuch", domain_id=domain_id)
    assert proc.proc.wait(30) == 2
    proc.process.finish_output()
    lines = [l for l in proc.output().splitlines() if l.strip()]
    assert lines == [lines[0]] and "error: no node named nosuch" in lines[0] and "perception" in lines[0], lines


@pytest.mark.ros
def test_sim_perception_and_agent_in_one_process_close_the_loop(tmp_path, domain_id, probe):
    params = {"sim": {"ros__parameters": {"mode": "direct", "scenario": "dynamic-dynamic", "obstacles": 3,
                                          "seed": 5, "time_scale": 8.0, "camera_rate": 30.0}},
              "agent": {"ros__parameters": {"mode": "train", "run_dir": str(tmp_path / "run"), "seed": 1}}}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params))
    probe.subscribe(ifc.GRID_STATE)
    probe.subscribe(ifc.ACTION)
    probe.subscribe(ifc.SIM_EPISODE)
    container = NodeProcess("container", "sim", "perception", "agent", "--ros-args", "--params-file", str(path),
                            domain_id=domain_id, cwd=tmp_path)
    try:
        # Nobody outside reads the camera: the frames go to perception as arrays only, so the
        # grid states (which perception always publishes) prove the shortcut works.
        states = probe.wait_for_count('/' + ifc.GRID_STATE.name, 5, timeout=60)
        assert len(states[-1].data) == 8 * 10 * 3
        probe.wait_for_count('/' + ifc.ACTION.name, 3, timeout=60)
        episode = json.loads(probe.wait_for('/' + ifc.SIM_EPISODE.name, timeout=120).data)
        assert episode["outcome"] in ("success", "collision", "timeout")
        # A reader outside the process gets the frames as messages, and the loop goes on.
        probe.subscribe(ifc.CAMERA_IMAGE)
        frame = probe.wait_for('/' + ifc.CAMERA_IMAGE.name, timeout=30)
        assert (frame.width, frame.height, frame.encoding) == (640, 512, "bgr8")
        probe.unsubscribe('/' + ifc.CAMERA_IMAGE.name)
        seen = len(probe.messages('/' + ifc.ACTION.name))
        probe.wait_for_count('/' + ifc.ACTION.name, seen + 2, timeout=60)
    finally:
        container.stop(timeout=20)
    out = container.output()
    assert "Traceback" not in out, out[-3000:]
    assert np.frombuffer(bytes(states[-1].data), np.uint8).max() == 1
