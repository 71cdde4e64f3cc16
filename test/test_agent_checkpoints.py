"""Hostile and broken checkpoints are refused before they cost anything; resumes keep the whole curve."""

import csv
import resource
import subprocess
import sys

import numpy as np
import pytest
import torch

from gridnav_agent import checkpoint
from gridnav_agent.networks import MLPQNet
from gridnav_agent.policy import MAX_PARAMETERS, check_serves, load_policy
from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core.gridworld import GridSpec

GRID = {"rows": 8, "cols": 10, "n_features": 240, "n_actions": 8}


def small(tmp_path, name="good.pt", **meta):
    net = MLPQNet(240, [4], 8)
    path = tmp_path / name
    checkpoint.save(path, net.state_dict(), {"network": {"type": "mlp", "hidden": [4]}, "grid": dict(GRID), **meta})
    return path, net.state_dict()


def test_a_file_declaring_huge_layers_is_refused_before_anything_is_allocated(tmp_path):
    # 4 tiny tensors, metadata declaring 200,000-wide layers: 40 billion parameters, were they built.
    path, state = small(tmp_path)
    payload = torch.load(path, weights_only=True)
    payload["metadata"]["network"]["hidden"] = [200_000, 200_000]
    torch.save(payload, tmp_path / "huge.pt")
    code = ("import resource, sys\n"
            "from gridnav_agent.policy import load_policy\n"
            "from gridnav_agent.checkpoint import CheckpointError\n"
            "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
            f"try:\n    load_policy({str(tmp_path / 'huge.pt')!r})\n"
            "except CheckpointError as exc:\n    print(exc)\n"
            "print((resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) // 1024)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    message, grown_mb = out.stdout.strip().splitlines()
    assert "declares a network of 40,050,000,008 parameters" in message and f"more than {MAX_PARAMETERS:,}" in message
    assert int(grown_mb) < 100, f"refusing it cost {grown_mb} MB"


def test_weights_that_do_not_match_the_declared_shapes_are_named(tmp_path):
    path, state = small(tmp_path)
    payload = torch.load(path, weights_only=True)
    payload["state_dict"]["trunk.0.weight"] = torch.zeros(4, 241)
    torch.save(payload, tmp_path / "shape.pt")
    with pytest.raises(checkpoint.CheckpointError, match=r"shapes \['trunk.0.weight \(4, 241\) \(declared \(4, 240\)\)'\]"):
        load_policy(tmp_path / "shape.pt")
    del payload["state_dict"]["head.bias"]
    torch.save(payload, tmp_path / "missing.pt")
    with pytest.raises(checkpoint.CheckpointError, match=r"missing \['head.bias'\]"):
        load_policy(tmp_path / "missing.pt")


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_nan_or_infinite_weights_are_refused(tmp_path, value):
    path, state = small(tmp_path)
    payload = torch.load(path, weights_only=True)
    payload["state_dict"]["head.weight"][0, 0] = value
    torch.save(payload, tmp_path / "bad.pt")
    with pytest.raises(checkpoint.CheckpointError, match="NaN or infinite values \\(head.weight\\)"):
        load_policy(tmp_path / "bad.pt")


@pytest.mark.parametrize("metadata,error", [
    ({}, "its metadata has no grid"),
    ({"grid": {"rows": "many", "cols": 10}}, "grid metadata is not an arena"),
    ({"grid": {"rows": 100000, "cols": 10}}, "grid metadata is not an arena"),
    ({"grid": dict(GRID), "network": {"type": "mlp", "hidden": [4], "layers": 99}}, "a mlp network has no layers"),
])
def test_missing_or_nonsense_metadata_is_named(tmp_path, metadata, error):
    path, state = small(tmp_path)
    payload = torch.load(path, weights_only=True)
    payload["metadata"] = {"network": {"type": "mlp", "hidden": [4]}, **metadata}
    torch.save(payload, tmp_path / "meta.pt")
    with pytest.raises(checkpoint.CheckpointError, match=error):
        load_policy(tmp_path / "meta.pt")


def test_a_policy_of_another_arena_is_refused_by_name(tmp_path):
    net = MLPQNet(270, [4], 8)
    path = tmp_path / "nine.pt"
    checkpoint.save(path, net.state_dict(), {"network": {"type": "mlp", "hidden": [4]},
                                             "grid": {"rows": 9, "cols": 10, "n_features": 270, "n_actions": 8}})
    policy = load_policy(path)          # a sound file in itself
    with pytest.raises(checkpoint.CheckpointError, match="trained for a 9x10 arena and cannot serve this 8x10 one"):
        check_serves(policy.metadata, GridSpec.from_config(), path)


def test_a_resume_continues_the_curve_and_the_tensorboard_events(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run_dir = tmp_path / "run"
    settings = dict(preset="paper", eval_every=100, eval_early=(0,), test_episodes=50, run_dir=str(run_dir))
    for budget in (200, 300, 400):       # two resumes, each continuing where the last one stopped
        t = Trainer(RunSettings(episodes=budget, resume=str(run_dir / "checkpoints" / "latest.pt")
                                if budget > 200 else "", **settings))
        while not t.done:
            t.train_for(5)
        t.finish()
    assert [h["milestone"] for h in t.history] == [0, 100, 200, 300, 400]
    rows = list(csv.DictReader((run_dir / "metrics.csv").open()))
    assert [int(r["milestone"]) for r in rows] == [0, 100, 200, 300, 400]
    events = EventAccumulator(str(run_dir / "tensorboard"))
    events.Reload()
    steps = [e.step for e in events.Scalars("test/accuracy")]
    assert steps == [int(r["episodes"]) for r in rows], steps
    assert (run_dir / "accuracy.png").stat().st_size > 1000


def test_a_version_1_checkpoint_loads_and_an_unknown_version_is_refused(tmp_path):
    path, state = small(tmp_path)
    payload = torch.load(path, weights_only=True)
    payload["version"] = 1                      # what gridnav wrote before the window networks
    torch.save(payload, tmp_path / "v1.pt")
    assert load_policy(tmp_path / "v1.pt").act(np.zeros((1, 240), np.float32)).shape == (1,)
    payload["version"] = 7
    torch.save(payload, tmp_path / "v7.pt")
    with pytest.raises(checkpoint.CheckpointError, match="checkpoint version 7; this gridnav reads versions 1, 2"):
        load_policy(tmp_path / "v7.pt")


def test_a_window_network_serves_any_arena_and_a_whole_state_one_only_its_own(tmp_path):
    from gridnav_agent.networks import build_network
    from gridnav_agent.presets import NetworkSpec
    window = NetworkSpec.from_mapping({"type": "ego_window", "window": [9, 9], "hidden": [16]})
    spec = GridSpec.from_config()
    path = tmp_path / "window.pt"
    checkpoint.save(path, build_network(window, spec).state_dict(),
                    {"network": window.to_dict(), "grid": {"rows": 8, "cols": 10, "n_features": 240, "n_actions": 8}})
    for rows, cols in ((6, 8), (8, 10), (16, 20)):
        big = GridSpec.from_config().resized(rows, cols)
        policy = load_policy(path, rows=rows, cols=cols)
        states = np.stack([big.encode((rows - 1, 1), []), big.encode((2, cols - 2), [(1, cols - 2)])])
        assert policy.act(states).shape == (2,)
        with pytest.raises(ValueError, match=f"for this {rows}x{cols} arena"):
            policy.act(np.zeros((1, 3), np.float32))
    paper, _ = small(tmp_path, "paper.pt")
    with pytest.raises(checkpoint.CheckpointError, match="trained for a 8x10 arena and cannot serve this 6x8 one"):
        load_policy(paper, rows=6, cols=8)
