"""The learner's parts: networks, TD targets, replay, ε schedule, checkpoints, policies."""

import copy
import re

import numpy as np
import pytest
import torch

from gridnav_agent import checkpoint
from gridnav_agent.learner import DQNLearner, LearnerSettings, linear_schedule, td_target
from gridnav_agent.networks import EgoMLPQNet, MLPQNet, build_featurizer, build_network
from gridnav_agent.policy import load_policy
from gridnav_agent.replay import Batch, ReplayBuffer
from gridnav_agent.presets import NetworkSpec, Preset, from_checkpoint, load_preset, preset_mapping
from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core.gridworld import GridSpec

SPEC = GridSpec.from_config()
torch.set_num_threads(1)


def test_paper_preset_is_the_papers_network():
    p = load_preset("paper")
    net = build_network(p.network, SPEC)
    assert isinstance(net, MLPQNet)
    linears = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(240, 164), (164, 150), (150, 8)]
    assert [m.p for m in net.modules() if isinstance(m, torch.nn.Dropout)] == [0.2, 0.2]
    assert sum(isinstance(m, torch.nn.ReLU) for m in net.modules()) == 2
    assert (p.optimizer, p.loss) == ("rmsprop", "mse")
    assert net(torch.zeros(5, 240)).shape == (5, 8)


def test_fast_preset_takes_the_240_bit_state_and_gives_8_values():
    spec = load_preset("fast").network
    net, featurize = build_network(spec, SPEC), build_featurizer(spec, SPEC)
    states = torch.zeros(3, 240).index_fill_(1, torch.tensor([0]), 1.0)
    assert net(featurize(states)).shape == (3, 8)
    with pytest.raises(ValueError, match="type must be one of mlp, ego_mlp, grid_conv"):
        NetworkSpec.from_mapping({"type": "transformer"})
    with pytest.raises(ValueError, match="unknown network type"):
        build_network(NetworkSpec(type="transformer"), SPEC)


def test_agent_centred_view_is_translation_invariant():
    """An obstacle straight ahead looks the same to the net wherever the agent is."""
    net = EgoMLPQNet(SPEC, [16])
    states = torch.tensor(np.stack([SPEC.encode((5, 5), [(4, 5)]), SPEC.encode((3, 2), [(2, 2)])]))
    view = net.agent_view(states)
    assert view.shape == (2, 3, 15, 19)
    assert torch.equal(view[0, 0], view[1, 0])          # obstacle plane, agent-centred
    assert view[0, 0, 6, 9] == 1                        # one row up from the centre (7, 9)
    assert not torch.equal(view[0, 2], view[1, 2])      # the arena plane still tells where it is


def batch(rewards, terminal, next_q_rows=None):
    n = len(rewards)
    return Batch(torch.zeros(n, 240), torch.zeros(n, dtype=torch.long), torch.tensor(rewards),
                 torch.zeros(n, 240), torch.tensor(terminal))


class Fixed(torch.nn.Module):
    """A 'network' returning given Q-values, to check the TD target by hand."""

    def __init__(self, q):
        super().__init__()
        self.q = torch.tensor(q)

    def forward(self, x):
        return self.q[: x.shape[0]]


def test_td_target_plain_and_double_by_hand():
    b = batch([-1.0, 25.0, -1.41], [0.0, 1.0, 0.0])
    online = Fixed([[1.0, 5.0], [0.0, 0.0], [7.0, 2.0]])
    target = Fixed([[3.0, 2.0], [9.0, 9.0], [4.0, 6.0]])
    plain = td_target(b, 0.9, online, target, double=False)
    assert torch.allclose(plain, torch.tensor([-1 + 0.9 * 3.0, 25.0, -1.41 + 0.9 * 6.0]))
    double = td_target(b, 0.9, online, target, double=True)   # online picks, target values
    assert torch.allclose(double, torch.tensor([-1 + 0.9 * 2.0, 25.0, -1.41 + 0.9 * 4.0]))


def test_a_move_s_own_discount_by_hand():
    """discount_by_length: a diagonal (action 1) is discounted by γ^1.41, a straight one by γ."""
    b = batch([-1.0, -1.41], [0.0, 0.0])
    b = Batch(b.obs, torch.tensor([0, 1]), b.rewards, b.next_obs, b.terminal)
    target = Fixed([[10.0, 0.0], [10.0, 0.0]])
    gammas = torch.tensor([0.85, 0.85 ** 1.41])
    got = td_target(b, gammas, target, target, double=False)
    assert torch.allclose(got, torch.tensor([-1 + 0.85 * 10.0, -1.41 + 0.85 ** 1.41 * 10.0]))


def test_discount_by_length_gives_each_action_gamma_to_its_length():
    p = load_preset("fast").replace(gamma=0.85, discount_by_length=True)
    gammas = LearnerSettings.from_preset(p).move_gammas
    assert len(gammas) == SPEC.n_actions
    for action, g in enumerate(gammas):
        assert g == pytest.approx(0.85 ** SPEC.move_cost(action))
    assert gammas[0] > gammas[1]                                  # N, then NE (config/gridnav.yaml)
    assert LearnerSettings.from_preset(p.replace(discount_by_length=False)).move_gammas is None


def test_replay_wraps_around_and_keeps_the_newest():
    buf = ReplayBuffer(5, 240, seed=0)
    for i in range(7):
        obs = np.zeros((1, 240), np.uint8)
        obs[0, 0] = i
        buf.add(obs, np.array([i % 8]), np.array([float(i)]), obs, np.array([0.0]))
    assert len(buf) == 5 and buf.cursor == 2
    assert sorted(buf.rewards.tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0]
    assert buf.rewards[0] == 5.0 and buf.rewards[1] == 6.0   # overwrote the oldest two
    big = np.zeros((12, 240), np.uint8)
    buf.add(big, np.arange(12) % 8, np.arange(12, dtype=np.float32), big, np.zeros(12))
    assert sorted(buf.rewards.tolist()) == [7.0, 8.0, 9.0, 10.0, 11.0]
    s = buf.sample(64)
    assert s.obs.dtype == torch.float32 and s.obs.shape == (64, 240)
    assert set(s.rewards.tolist()) <= {7.0, 8.0, 9.0, 10.0, 11.0}
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(3, 240).sample(1)


def test_epsilon_decreases_linearly_then_stays():
    assert linear_schedule(1.0, 0.1, 100, 0) == 1.0
    assert linear_schedule(1.0, 0.1, 100, 50) == pytest.approx(0.55)
    assert linear_schedule(1.0, 0.1, 100, 100) == pytest.approx(0.1)
    assert linear_schedule(1.0, 0.1, 100, 1e6) == pytest.approx(0.1)
    t = Trainer(RunSettings(episodes=1000, preset="paper", eval_every=0, tensorboard=False))
    eps = load_preset("paper").epsilon
    start, end, frac = eps.start, eps.end, eps.decay_fraction
    t.episodes = int(500 * frac)
    assert t.epsilon == pytest.approx(start + (end - start) * 0.5)


def test_target_network_syncs_on_schedule():
    p = load_preset("paper")
    settings = LearnerSettings.from_preset(p.replace(target_update=3))
    learner = DQNLearner(build_network(p.network, SPEC), settings)
    buf = ReplayBuffer(100, 240, seed=0)
    o = np.zeros((50, 240), np.uint8)
    o[:, 0] = 1
    buf.add(o, np.arange(50) % 8, np.ones(50), o, np.zeros(50))
    before = copy.deepcopy(learner.target.state_dict())
    learner.update(buf.sample(8))
    learner.update(buf.sample(8))
    assert all(torch.equal(before[k], v) for k, v in learner.target.state_dict().items())
    learner.update(buf.sample(8))
    assert all(torch.equal(learner.online.state_dict()[k], v) for k, v in learner.target.state_dict().items())


def test_checkpoint_round_trip_and_policy_api(tmp_path):
    t = Trainer(RunSettings(episodes=200, preset="paper", eval_every=0, run_dir=str(tmp_path), tensorboard=False))
    while not t.done:
        t.train_for(5)
    path = t.finish()
    assert path == tmp_path / "policy.pt" and (tmp_path / "accuracy.png").stat().st_size > 1000
    policy = load_policy(path)
    obs = np.stack([SPEC.encode((r, 3), []) for r in range(1, 8)])
    np.testing.assert_array_equal(policy.act(obs), t.learner.greedy(obs))
    assert policy.act(obs).shape == (7,)
    meta = policy.metadata
    assert meta["preset"] == "paper" and meta["network_shape"] == "mlp 240-164-150-8"
    assert meta["episodes_trained"] >= 200 and meta["git_revision"]
    with pytest.raises(ValueError, match="shape"):
        policy.act(np.zeros((2, 10), np.float32))


def test_corrupt_and_foreign_files_give_clear_errors(tmp_path):
    good = tmp_path / "good.pt"
    net = MLPQNet(240, [4], 8)
    checkpoint.save(good, net.state_dict(), {"network": {"type": "mlp", "hidden": [4]},
                                             "grid": {"rows": 8, "cols": 10, "n_features": 240, "n_actions": 8}})
    data = good.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(checkpoint.CheckpointError, match="truncated or corrupt"):
        load_policy(tmp_path / "cut.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    with pytest.raises(checkpoint.CheckpointError, match="not a gridnav checkpoint"):
        load_policy(tmp_path / "foreign.pt")
    (tmp_path / "text.pt").write_text("hello")
    with pytest.raises(checkpoint.CheckpointError, match="not a readable checkpoint"):
        load_policy(tmp_path / "text.pt")
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint at"):
        load_policy(tmp_path / "missing.pt")
    payload = torch.load(good, weights_only=True)
    payload["metadata"]["network"]["hidden"] = [5]
    torch.save(payload, tmp_path / "mismatch.pt")
    with pytest.raises(checkpoint.CheckpointError, match="do not fit"):
        load_policy(tmp_path / "mismatch.pt")
    assert load_policy(good).act(np.zeros((1, 240), np.float32)).shape == (1,)


def test_resume_continues_the_episode_count(tmp_path):
    first = Trainer(RunSettings(episodes=300, preset="paper", eval_every=150, run_dir=str(tmp_path / "a"),
                                test_episodes=50, tensorboard=False))
    while not first.done:
        first.train_for(5)
    latest = tmp_path / "a" / "checkpoints" / "latest.pt"
    trained = first.episodes
    resumed = Trainer(RunSettings(episodes=600, preset="paper", eval_every=150, run_dir=str(tmp_path / "b"),
                                  test_episodes=50, resume=str(latest), tensorboard=False))
    assert resumed.episodes == trained >= 300 and resumed.learner.updates == first.learner.updates
    for k, v in first.learner.online.state_dict().items():
        assert torch.equal(resumed.learner.online.state_dict()[k], v)
    while not resumed.done:
        resumed.train_for(5)
    # The curve continues across the resume: the first run's evaluations (0 and the early ones
    # included) come back with the checkpoint, then the new ones follow.
    assert [h["milestone"] for h in resumed.history] == [0, 100, 150, 300, 450, 600]
    with pytest.raises(checkpoint.CheckpointError, match="holds a mlp 240-164-150-8"):
        Trainer(RunSettings(episodes=600, preset="fast", resume=str(latest), tensorboard=False))


def test_a_policy_from_the_target_network_is_what_is_tested_saved_and_resumed(tmp_path):
    fast = load_preset("fast").replace(policy_from_target=True, learning_starts=64, n_envs=8)
    t = Trainer(RunSettings(episodes=60, eval_every=0, run_dir=str(tmp_path / "a"), tensorboard=False), preset=fast)
    while not t.done:
        t.train_for(5)
    assert t.policy_net is t.learner.target and t.learner.updates > 0
    states = random_grid_states(200)
    with torch.no_grad():
        by_target = t.learner.target(t.featurize(torch.from_numpy(states))).argmax(dim=1).numpy()
        by_online = t.learner.online(t.featurize(torch.from_numpy(states))).argmax(dim=1).numpy()
    assert not np.array_equal(by_target, by_online)      # two policies, or this test would prove nothing
    np.testing.assert_array_equal(t.greedy(states), by_target)
    path = t.finish()
    np.testing.assert_array_equal(load_policy(path).act(states), by_target)
    resumed = Trainer(RunSettings(episodes=80, eval_every=0, resume=str(path), tensorboard=False), preset=fast)
    for mine, theirs in ((resumed.learner.online, t.learner.online), (resumed.learner.target, t.learner.target)):
        assert all(torch.equal(mine.state_dict()[k], v) for k, v in theirs.state_dict().items())


def random_grid_states(n, seed=0):
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        cells = rng.permutation(SPEC.rows * SPEC.cols)[:6]
        states.append(SPEC.encode(divmod(int(cells[0]), SPEC.cols), [divmod(int(c), SPEC.cols) for c in cells[1:]]))
    return np.stack(states).astype(np.float32)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="unknown preset 'quick'"):
        Trainer(RunSettings(preset="quick"))
    with pytest.raises(ValueError, match="unknown scenario"):
        Trainer(RunSettings(scenario="static"))
    with pytest.raises(ValueError, match="out of range"):
        Trainer(RunSettings(obstacles=99))


def test_the_fast_preset_trains_half_its_games_with_the_robot_s_moves_and_tests_corner_aware():
    t = Trainer(RunSettings(episodes=10, eval_every=0, test_episodes=10, tensorboard=False))
    assert t.spec.diagonal_past_obstacle == "collide" and t.robot_moves == "heading"
    robot = [w.venv for w in t.worlds if w.venv.robot is not None]
    grid = [w.venv for w in t.worlds if w.venv.robot is None]
    assert [v.n_envs for v in robot] == [16] and [v.n_envs for v in grid] == [16]
    assert robot[0].robot.model.aim == "heading"
    meta = t.metadata()
    assert meta["robot_moves"] == "heading" and meta["grid"]["diagonal_past_obstacle"] == "collide"
    assert from_checkpoint(meta).robot_moves == "heading"   # a checkpoint's preset keeps them
    # The run's settings override the preset's.
    t = Trainer(RunSettings(episodes=10, eval_every=0, tensorboard=False, robot_moves="none",
                            diagonal_past_obstacle="pass"))
    assert t.spec.diagonal_past_obstacle == "pass" and t.robot_moves == ""
    assert [w.venv.robot for w in t.worlds] == [None] and t.worlds[0].venv.n_envs == 32
    with pytest.raises(ValueError, match="no moves of bridge 'sideways'"):
        Trainer(RunSettings(episodes=10, robot_moves="sideways", tensorboard=False))


@pytest.mark.parametrize("key, value, words", [("robot_moves_share", 0.0, "robot_moves_share must be in (0, 1]"),
                                               ("diagonal_past_obstacle", "slide", "diagonal_past_obstacle must be"),
                                               ("robot_moves", 3, "expected a string")])
def test_bad_robot_settings_of_a_preset_are_named(key, value, words):
    data = preset_mapping("fast")
    data[key] = value
    with pytest.raises(ValueError, match=re.escape(words)):
        Preset.from_mapping("fast", data)


def test_a_cuda_device_without_cuda_is_named_as_such():
    import torch
    from gridnav_agent.devices import device_problem

    assert device_problem("cpu") is None
    assert "must be cpu, cuda or cuda:N" in device_problem("gpu")
    if not torch.cuda.is_available():
        problem = device_problem("cuda")
        assert "CUDA" in problem and "use device cpu" in problem and "checkpoint" not in problem
