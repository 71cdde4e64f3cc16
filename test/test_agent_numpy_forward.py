"""The NumPy forward pass of a robot's decision gives the Q-values torch gives."""

import numpy as np
import pytest
import torch
from torch import nn

from gridnav_agent import policy as policy_module
from gridnav_agent.networks import AgentWindow, GridConvQNet, MLPQNet, NumpyForward, build_featurizer, build_network
from gridnav_agent.policy import Policy
from gridnav_agent.presets import load_preset
from gridnav_core.gridworld import GridSpec

SPEC = GridSpec.from_config()
torch.set_num_threads(1)


def random_states(spec, n, seed):
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        cells = rng.permutation(spec.rows * spec.cols)[:1 + spec.rows * spec.cols // 10]
        agent = divmod(int(cells[0]), spec.cols)
        obstacles = [divmod(int(c), spec.cols) for c in cells[1:]]
        states.append(spec.encode(agent, obstacles).astype(np.float32))
    return np.stack(states)


def torch_q(net, featurizer, states):
    with torch.no_grad():
        return net(featurizer(torch.from_numpy(states))).numpy()


# The paper's 240 inputs serve its 8x10 arena only; fast's window serves any.
@pytest.mark.parametrize("preset, rows, cols", [("paper", 8, 10), ("fast", 8, 10), ("fast", 6, 8), ("fast", 16, 20)])
def test_each_preset_s_numpy_pass_matches_torch_on_every_arena(preset, rows, cols):
    net_spec = load_preset(preset).network
    spec = SPEC.resized(rows, cols)
    torch.manual_seed(rows * cols)
    net = build_network(net_spec, spec).eval()
    for p in net.parameters():     # weights as large as trained ones, so a slip shows in the values
        nn.init.normal_(p, std=0.3)
    featurizer = build_featurizer(net_spec, spec)
    forward = NumpyForward.of(net, featurizer)
    assert forward is not None
    states = random_states(spec, 64, seed=rows)
    expected = torch_q(net, featurizer, states)
    got = np.concatenate([forward(states[i:i + 1]) for i in range(len(states))])
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-4)
    assert (got.argmax(axis=1) == expected.argmax(axis=1)).mean() >= 0.98


def test_the_window_reads_as_torch_reads_it_at_the_corners():
    featurizer = AgentWindow(SPEC, 7, 5, rows_behind=2)
    corners = [(0, 0), (0, SPEC.cols - 1), (SPEC.rows - 1, 0), (SPEC.rows - 1, SPEC.cols - 1)]
    states = np.stack([SPEC.encode(c, [(3, 3), (0, 1)]).astype(np.float32) for c in corners])
    np.testing.assert_array_equal(featurizer.numpy(states), featurizer(torch.from_numpy(states)).numpy())


def test_weights_copied_into_the_network_in_place_are_seen():
    net_spec = load_preset("fast").network
    net = build_network(net_spec, SPEC).eval()
    featurizer = build_featurizer(net_spec, SPEC)
    forward = NumpyForward.of(net, featurizer)
    other = build_network(net_spec, SPEC).eval()
    net.load_state_dict(other.state_dict())
    states = random_states(SPEC, 4, seed=1)
    np.testing.assert_allclose(forward(states), torch_q(other, featurizer, states), rtol=1e-4, atol=1e-5)


def test_what_it_does_not_cover_stays_with_torch():
    conv = GridConvQNet(SPEC, channels=4, layers=1)
    assert NumpyForward.of(conv.eval(), build_featurizer(load_preset("paper").network, SPEC)) is None
    mlp = MLPQNet(SPEC.n_features, [8], SPEC.n_actions, dropout=0.2)
    assert NumpyForward.of(mlp.train(), build_featurizer(load_preset("paper").network, SPEC)) is None


def test_a_policy_takes_numpy_for_a_decision_and_torch_for_a_big_batch(monkeypatch):
    net_spec = load_preset("fast").network
    net = build_network(net_spec, SPEC)
    metadata = {"network": net_spec.to_dict()}
    policy = Policy(net, metadata, spec=SPEC)
    calls = []
    real = policy.small_batch
    monkeypatch.setattr(policy, "small_batch", lambda x: calls.append(len(x)) or real(x))
    states = random_states(SPEC, policy_module.SMALL_BATCH + 1, seed=2)
    small = policy.q_values(states[0])
    big = policy.q_values(states)
    assert calls == [1]
    np.testing.assert_allclose(small[0], big[0], rtol=1e-4, atol=1e-5)
