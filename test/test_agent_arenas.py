"""One policy for every arena: the agent's window, training on several sizes, the update schedule."""

import numpy as np
import pytest
import torch

from gridnav_agent.networks import AgentWindow, build_featurizer
from gridnav_agent.policy import load_policy
from gridnav_agent.presets import NetworkSpec, Preset, from_checkpoint, load_preset, preset_mapping
from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_agent.trainer_node import parse_sizes
from gridnav_core.config import ConfigError
from gridnav_core.gridworld import GridSpec
from gridnav_core.node import ParameterError

SPEC = GridSpec.from_config()
torch.set_num_threads(1)


def window_of(spec, agent, obstacles, rows, cols, behind=-1):
    f = AgentWindow(spec, rows, cols, rows_behind=behind)
    state = torch.tensor(spec.encode(agent, obstacles)[None].astype(np.float32))
    return f(state).view(3, rows, cols)   # planes: obstacles, goal, inside the arena


def test_a_window_that_looks_ahead_puts_the_agent_rows_behind_from_its_bottom():
    # 7 rows, 2 behind: the agent sits on window row 4; 3 columns: on column 1.
    view = window_of(SPEC, (3, 4), [(1, 4), (5, 5), (3, 3)], rows=7, cols=3, behind=2)
    obstacles, goal, inside = view
    assert obstacles[2, 1] == 1       # two rows north of the agent
    assert obstacles[6, 2] == 1       # two rows south, one east
    assert obstacles[4, 0] == 1       # beside it, west
    assert obstacles.sum() == 3
    # window row 0 is arena row -1 (the wall, all zero); row 1 is the goal row 0
    assert inside[0].sum() == 0 and inside[1:].min() == 1 and goal[1].sum() == 3 and goal.sum() == 3


def test_a_centred_window_is_what_it_was_and_the_wall_reads_zero():
    view = window_of(SPEC, (0, 0), [], rows=5, cols=5)
    obstacles, goal, inside = view
    assert inside[:2].sum() == 0 and inside[:, :2].sum() == 0 and inside[2:, 2:].min() == 1
    assert goal[2, 2:].min() == 1 and goal.sum() == 3    # the goal row through the agent's own row


def test_the_same_surroundings_read_the_same_in_any_arena():
    small, big = SPEC.resized(6, 8), SPEC.resized(16, 20)
    a = window_of(small, (4, 3), [(3, 3), (4, 5)], rows=19, cols=11, behind=3)
    b = window_of(big, (4, 3), [(3, 3), (4, 5)], rows=19, cols=11, behind=3)
    assert torch.equal(a[0], b[0])                       # the obstacles agree
    assert torch.equal(a[1] * a[2], b[1] * a[2])         # so does the goal line inside the small arena
    assert not torch.equal(a[2], b[2])                   # where the arena ends does not


@pytest.mark.parametrize("window, behind, message", [
    ([18, 11], -1, "centred window needs an odd number of rows"),
    ([19, 10], 3, "cols odd"),
    ([19, 11], 19, "rows_behind must be -1"),
])
def test_bad_windows_are_refused_by_name(window, behind, message):
    with pytest.raises(ConfigError, match=message):
        NetworkSpec.from_mapping({"type": "ego_window", "window": window, "rows_behind": behind, "hidden": [8]})


def test_later_updates_switch_the_rate_and_survive_a_checkpoint():
    data = preset_mapping("fast")
    data["later_updates"] = {"after_episodes": 1000, "updates_per_step": 0.05}
    p = Preset.from_mapping("fast", data)
    assert p.updates_per_step_at(999) == p.updates_per_step and p.updates_per_step_at(1000) == 0.05
    again = from_checkpoint({"preset": "fast", "network": p.network.to_dict(), "config": p.config_dict()})
    assert again.later_updates == (1000, 0.05)
    data["later_updates"] = {"after": 10}
    with pytest.raises(ConfigError, match="later_updates takes after_episodes and updates_per_step"):
        Preset.from_mapping("fast", data)
    unset = load_preset("paper")
    assert unset.updates_per_step_at(10**6) == unset.updates_per_step and "later_updates" not in unset.config_dict()


def test_thinned_milestones_keep_the_last_one():
    t = Trainer(RunSettings(episodes=300, preset="paper", eval_every=0, eval_early=(), eval_at=(50, 100, 150, 200, 250),
                            tensorboard=False))
    t.thin_milestones(lambda m: m % 100 == 0)
    assert t.milestones == [100, 200, 300]


def test_sizes_parse_and_bad_ones_are_named():
    assert parse_sizes("6x8, 8x10,16X20") == ((6, 8), (8, 10), (16, 20))
    assert parse_sizes("") == ()
    with pytest.raises(ParameterError, match="'8-10' is not ROWSxCOLS"):
        parse_sizes("6x8,8-10")


def window_preset() -> Preset:
    data = preset_mapping("fast")
    data.update(network={"type": "ego_window", "window": [9, 7], "rows_behind": 2, "hidden": [32]},
                learning_starts=64, batch_size=32, n_envs=8)
    return Preset.from_mapping("fast", data)


def test_a_policy_trained_on_several_sizes_serves_a_size_it_never_saw(tmp_path):
    t = Trainer(RunSettings(episodes=40, eval_every=0, test_episodes=20, run_dir=str(tmp_path), tensorboard=False,
                            train_sizes=((6, 8), (10, 12))), preset=window_preset())
    # each size has its worlds (the fast preset's: one with the robot's moves, one with the grid world's)
    assert sorted({w.spec.rows for w in t.worlds}) == [6, 10]
    while not t.done:
        t.train_for(5)
    path = t.finish()
    assert t.metadata()["trained_on"] == [[6, 8], [10, 12]]
    for rows, cols in ((6, 8), (13, 17)):
        policy = load_policy(path, rows=rows, cols=cols)
        spec = SPEC.resized(rows, cols)
        states = np.stack([spec.encode((rows - 1, c), [(rows - 2, c)]) for c in range(cols)])
        actions = policy.act(states)
        # the saved weights, read through this arena's window, act as the trained network did
        inputs = build_featurizer(t.preset.network, spec)(torch.tensor(states, dtype=torch.float32)).numpy()
        with torch.no_grad():
            trained = t.policy_net(torch.from_numpy(inputs)).argmax(dim=1).numpy()
        assert actions.shape == (cols,) and np.array_equal(actions, trained)


def test_several_sizes_need_a_network_that_serves_any_arena():
    with pytest.raises(ValueError, match="need a network that serves any arena"):
        Trainer(RunSettings(episodes=10, preset="paper", train_sizes=((6, 8), (8, 10)), tensorboard=False))
