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


#: No gridnav network comes near this (fast: ~0.4 M, paper: ~65 k parameters); a checkpoint
#: that declares more is refused before anything is allocated.
MAX_PARAMETERS = 20_000_000


def grid_of(metadata: dict[str, Any]) -> GridSpec:
    """The arena a checkpoint's network was built for (its ``grid`` metadata)."""
    grid = metadata.get("grid")
    if not isinstance(grid, dict):
        raise checkpoint.CheckpointError("its metadata has no grid (the arena its network was built for)")
    try:
        rows, cols = int(grid["rows"]), int(grid["cols"])
        extra = {"bits": tuple(grid["bits"])} if "bits" in grid else {}
        if not (2 <= rows <= 64 and 1 <= cols <= 64):
            raise ValueError(f"an arena of {rows}x{cols} cells")
        return GridSpec.from_config(rows=rows, cols=cols, **extra)
    except (KeyError, TypeError, ValueError) as exc:
        raise checkpoint.CheckpointError(f"its grid metadata is not an arena: {exc}") from None


def network_for(metadata: dict[str, Any], state_dict: dict | None = None) -> torch.nn.Module:
    """An untrained network of the shape a checkpoint's metadata describes.

    The shape is checked first on torch's ``meta`` device, where nothing is allocated: its
    size against :data:`MAX_PARAMETERS`, and, given the checkpoint's ``state_dict``, every
    tensor's name and shape against what the metadata declares.
    """
    spec = grid_of(metadata)
    try:
        net_spec = NetworkSpec.from_mapping(metadata.get("network") or {})
    except ValueError as exc:
        raise checkpoint.CheckpointError(f"its network metadata is not a gridnav network: {exc}") from None
    with torch.device("meta"):
        shape = build_network(net_spec, spec)
    n = sum(p.numel() for p in shape.parameters())
    if n > MAX_PARAMETERS:
        raise checkpoint.CheckpointError(f"its metadata declares a network of {n:,} parameters "
                                         f"(more than {MAX_PARAMETERS:,}); refused before loading")
    if state_dict is not None:
        expected = {k: tuple(v.shape) for k, v in shape.state_dict().items()}
        stored = {k: tuple(v.shape) for k, v in state_dict.items() if isinstance(v, torch.Tensor)}
        if set(stored) != set(state_dict):
            raise checkpoint.CheckpointError("its weights hold something that is not a tensor")
        missing, unexpected = sorted(set(expected) - set(stored)), sorted(set(stored) - set(expected))
        wrong = [f"{k} {stored[k]} (declared {expected[k]})" for k in sorted(set(expected) & set(stored))
                 if stored[k] != expected[k]]
        if missing or unexpected or wrong:
            raise checkpoint.CheckpointError(
                "its weights do not fit the network its metadata describes: "
                + "; ".join(x for x in (f"missing {missing[:3]}" if missing else "",
                                        f"unexpected {unexpected[:3]}" if unexpected else "",
                                        f"shapes {wrong[:3]}" if wrong else "") if x))
        bad = [k for k, v in state_dict.items() if v.is_floating_point() and not torch.isfinite(v).all()]
        if bad:
            raise checkpoint.CheckpointError(f"its weights hold NaN or infinite values ({', '.join(bad[:3])}): "
                                             "the training that wrote it diverged")
    return build_network(net_spec, spec)


def load_network(path: str | os.PathLike, device: str = "cpu") -> tuple[torch.nn.Module, dict[str, Any]]:
    """The network of a checkpoint with its weights, and the checkpoint; every problem a CheckpointError."""
    payload = checkpoint.load(path, device)
    try:
        net = network_for(payload["metadata"], payload["state_dict"])
        net.load_state_dict(payload["state_dict"])
    except checkpoint.CheckpointError as exc:
        raise checkpoint.CheckpointError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise checkpoint.CheckpointError(f"{path}: the weights do not fit the network its metadata describes: "
                                         f"{str(exc).splitlines()[0]}") from exc
    return net, payload


def check_serves(metadata: dict[str, Any], spec: GridSpec, path: str | os.PathLike = "the policy") -> None:
    """CheckpointError unless the checkpoint's network can act on states of ``spec``'s arena."""
    grid = grid_of(metadata)
    if (grid.rows, grid.cols, grid.bits) != (spec.rows, spec.cols, spec.bits):
        raise checkpoint.CheckpointError(
            f"{path} was trained for a {grid.rows}x{grid.cols} arena and cannot serve this "
            f"{spec.rows}x{spec.cols} one (config/gridnav.yaml, arena rows and cols)")


def load_policy(path: str | os.PathLike, device: str = "cpu") -> Policy:
    """The greedy policy stored in a checkpoint (``policy.pt`` of a run directory)."""
    net, payload = load_network(path, device)
    return Policy(net, payload["metadata"], device)
