"""Another arena size through the whole graph: the sim, perception and the agent follow config's rows and cols.

A 12x15 arena (bigger than any the policy here was trained on), from a copy of config/ with
gridnav.yaml's arena changed, as a user would change it; the state travels on /grid_state
with its layout dims, perception reads the bigger grid off the rendered frames, and the agent's
window network acts on it.
"""

import shutil

import numpy as np
import pytest
import torch
import yaml

from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core import interfaces as ifc
from gridnav_core.gridworld import GridSpec
from launch_harness import NodeProcess

pytestmark = [pytest.mark.ros]
ROWS, COLS = 12, 15


@pytest.fixture(scope="module")
def window_policy(tmp_path_factory):
    """A `fast` policy (its window network serves any arena) after a short training on 8x10."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("run")
    t = Trainer(RunSettings(episodes=100, preset="fast", eval_every=0, test_episodes=50, run_dir=str(run),
                            tensorboard=False))
    while not t.done:
        t.train_for(5)
    return t.finish()


@pytest.fixture
def bigger_arena(tmp_path):
    folder = tmp_path / "config"
    shutil.copytree("config", folder)
    path = folder / "gridnav.yaml"
    model = yaml.safe_load(path.read_text())
    resized = GridSpec.from_config().resized(ROWS, COLS)   # the paper's density and step share
    model["arena"].update(rows=ROWS, cols=COLS)
    model["episode"]["max_steps"] = resized.max_steps
    model["scenarios"]["random_obstacles"] = {"min": resized.random_obstacles[0], "max": resized.random_obstacles[1]}
    path.write_text(yaml.safe_dump(model, sort_keys=False))
    return folder


def test_sim_perception_and_agent_follow_the_arena_size(window_policy, bigger_arena, domain_id, probe):
    env = {"GRIDNAV_CONFIG_DIR": str(bigger_arena)}
    probe.subscribe(ifc.GRID_STATE)
    probe.subscribe(ifc.SIM_GRID_STATE)
    probe.subscribe(ifc.ACTION)
    nodes = [NodeProcess("sim", domain_id=domain_id, env=env,
                         params=dict(mode="direct", scenario="dynamic-dynamic", obstacles=6, seed=3, time_scale=4.0)),
             NodeProcess("perception", domain_id=domain_id, env=env),
             NodeProcess("agent", domain_id=domain_id, env=env, params=dict(policy=str(window_policy)))]
    try:
        msg = probe.wait_for("/" + ifc.GRID_STATE.name, timeout=60)
        assert [(d.label, d.size) for d in msg.layout.dim] == [("rows", ROWS), ("cols", COLS), ("bits", 3)]
        actions = probe.wait_for_count("/" + ifc.ACTION.name, 3, timeout=60)
        assert all(0 <= a.data < 8 for a in actions)
        # The probe may find the sim after perception (discovery under load): compare only the
        # states perception published once the probe was hearing the sim too.
        probe.wait_for("/" + ifc.SIM_GRID_STATE.name, timeout=60)
        probe.clear("/" + ifc.GRID_STATE.name)
        probe.wait_for_count("/" + ifc.GRID_STATE.name, 3, timeout=60)
        # What perception read off the frames is the sim's own state of the bigger arena: every
        # obstacle layout it published is one the sim had (the sim's comes first, from the same frame).
        obstacle = GridSpec.from_config().obstacle_bit

        def layouts(topic):
            return {ifc.read_state(m, ROWS, COLS, 3).reshape(ROWS, COLS, 3)[..., obstacle].tobytes()
                    for m in probe.messages(topic)}
        seen = layouts("/" + ifc.GRID_STATE.name)
        assert all(np.frombuffer(layout, np.uint8).sum() == 6 for layout in seen)
        assert seen <= layouts("/" + ifc.SIM_GRID_STATE.name)
    finally:
        for node in reversed(nodes):
            node.stop()
    assert "12x15" in nodes[1].output() or "(12x15x3)" in nodes[1].output(), nodes[1].output()[-2000:]
