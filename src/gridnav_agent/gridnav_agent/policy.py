"""Loading a trained policy: ``load_policy(path).act(obs) -> actions``.

Used by the agent node and by anyone evaluating a checkpoint::

    from gridnav_agent.policy import load_policy
    policy = load_policy("runs/fast/policy.pt")
    actions = policy.act(obs)          # obs (N, 240) float32 -> (N,) int64
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import torch

from gridnav_core.gridworld import GridSpec

from . import checkpoint
from .networks import build_network
from .presets import NetworkSpec


class Policy:
    """The greedy policy of a Q-network."""

    def __init__(self, net: torch.nn.Module, metadata: dict[str, Any], device: str = "cpu"):
        self.net = net.to(device).eval()
        self.metadata = metadata
        self.device = torch.device(device)
        self.n_features = int(metadata["grid"]["n_features"])

    @torch.no_grad()
    def q_values(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim == 1:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != self.n_features:
            raise ValueError(f"observations must have shape (N, {self.n_features}), got {np.shape(obs)}")
        return self.net(torch.from_numpy(x).to(self.device)).cpu().numpy()

    def act(self, obs) -> np.ndarray:
        """Greedy integer actions, shape (N,)."""
        return self.q_values(obs).argmax(axis=1)


def network_for(metadata: dict[str, Any]) -> torch.nn.Module:
    """An untrained network of the shape a checkpoint's metadata describes."""
    grid = metadata["grid"]
    spec = GridSpec.from_config(rows=int(grid["rows"]), cols=int(grid["cols"]))
    return build_network(NetworkSpec.from_mapping(metadata["network"]), spec)


def load_policy(path: str | os.PathLike, device: str = "cpu") -> Policy:
    """The greedy policy stored in a checkpoint (``policy.pt`` of a run directory)."""
    payload = checkpoint.load(path, device)
    metadata = payload["metadata"]
    try:
        net = network_for(metadata)
        net.load_state_dict(payload["state_dict"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise checkpoint.CheckpointError(f"{path}: the weights do not fit the network its metadata describes: {exc}") from exc
    return Policy(net, metadata, device)
