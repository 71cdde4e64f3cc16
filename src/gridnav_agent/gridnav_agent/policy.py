"""Loading a trained policy: ``load_policy(path).act(obs) -> actions``.

Used by the agent node and by anyone evaluating a checkpoint::

    from gridnav_agent.policy import load_policy
    policy = load_policy("runs/fast/policy.pt")
    actions = policy.act(obs)          # obs (N, 240) float32 -> (N,) int64
    policy.state                       # "overhead", or "onboard": then obs is (N, rows * cols * 4)
    big = load_policy("runs/fast/policy.pt", rows=16, cols=20)
    big.act(states)                    # (N, 16*20*3): a network that serves any arena (ego_window)

A checkpoint's network serves the arena it was built for; an ``ego_window`` network serves
any (only its featurizer is built for the arena asked for). A network that cannot serve the
arena asked for is refused with the reason (the ``paper`` preset's 240 inputs serve 8x10 only).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import torch

from gridnav_core.gridworld import GridSpec
from gridnav_core.onboard import OnboardLayout

from . import checkpoint
from .networks import NumpyForward, build_featurizer, build_network
from .presets import NetworkSpec


#: Batches up to this size take the NumPy forward pass (one decision of a robot, a fleet's
#: few); bigger ones (an evaluation's 1000 layouts) take torch's.
SMALL_BATCH = 16


class Policy:
    """The greedy policy of a Q-network, on the arena of ``spec``."""

    def __init__(self, net: torch.nn.Module, metadata: dict[str, Any], device: str = "cpu",
                 spec: GridSpec | None = None):
        self.device = torch.device(device)
        self.net = net.to(self.device).eval()
        self.metadata = metadata
        self.spec = spec or grid_of(metadata)
        net_spec = NetworkSpec.from_mapping(metadata["network"])
        self.featurize = build_featurizer(net_spec, self.spec).to(self.device)
        #: the state layout it reads: overhead (rows x cols x 3) or onboard (x 4, gridnav_core.onboard)
        self.state = net_spec.state
        self.n_features = OnboardLayout(self.spec).n_features if self.state == "onboard" else self.spec.n_features
        # A robot's decision (one state) runs in NumPy where it can: see NumpyForward.
        self.small_batch = NumpyForward.of(self.net, self.featurize)

    @torch.no_grad()
    def q_values(self, obs) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim == 1:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != self.n_features:
            raise ValueError(f"observations must have shape (N, {self.n_features}) for this "
                             f"{self.spec.rows}x{self.spec.cols} arena ({self.state} state), got {np.shape(obs)}")
        if self.small_batch is not None and len(x) <= SMALL_BATCH:
            return self.small_batch(x)
        return self.net(self.featurize(torch.from_numpy(x).to(self.device))).cpu().numpy()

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
        return GridSpec.from_config(**extra).resized(rows, cols)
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


def state_read(metadata: dict[str, Any]) -> str:
    """The state layout a checkpoint's network reads (``overhead`` where its metadata does not say)."""
    try:
        return NetworkSpec.from_mapping(metadata.get("network") or {}).state
    except ValueError:
        return "overhead"


def check_serves(metadata: dict[str, Any], spec: GridSpec, path: str | os.PathLike = "the policy",
                 state: str | None = "overhead") -> None:
    """CheckpointError unless the checkpoint's network can act on states of ``spec``'s arena, in the
    layout ``state`` (overhead, what /grid_state carries; onboard; None: either)."""
    grid = grid_of(metadata)
    try:
        any_arena = NetworkSpec.from_mapping(metadata.get("network") or {}).any_arena
    except ValueError:
        any_arena = False
    reads = state_read(metadata)
    if state is not None and reads != state:
        raise checkpoint.CheckpointError(
            f"{path} reads the {reads} state (rows x cols x {4 if reads == 'onboard' else 3} bits: "
            f"{'what its own camera has seen' if reads == 'onboard' else 'what the overhead camera shows'}); "
            f"this takes the {state} one")
    if grid.bits != spec.bits:
        raise checkpoint.CheckpointError(f"{path} reads the cell bits in the order {list(grid.bits)}; this arena's "
                                         f"are {list(spec.bits)} (config/gridnav.yaml, arena bits)")
    if not any_arena and (grid.rows, grid.cols) != (spec.rows, spec.cols):
        raise checkpoint.CheckpointError(
            f"{path} was trained for a {grid.rows}x{grid.cols} arena and cannot serve this "
            f"{spec.rows}x{spec.cols} one: its {metadata.get('network_shape') or 'network'} takes exactly "
            f"{grid.n_features} inputs (an ego_window network, the fast preset's, serves any arena)")


def load_policy(path: str | os.PathLike, device: str = "cpu", rows: int | None = None,
                cols: int | None = None) -> Policy:
    """The greedy policy stored in a checkpoint (``policy.pt`` of a run directory).

    ``rows`` and ``cols`` ask for another arena than the one it was trained on (at the
    configured density: ``GridSpec.resized``); a network that cannot serve it is refused.
    """
    net, payload = load_network(path, device)
    metadata = payload["metadata"]
    spec = grid_of(metadata)
    if rows is not None or cols is not None:
        spec = GridSpec.from_config(bits=spec.bits).resized(rows or spec.rows, cols or spec.cols)
        check_serves(metadata, spec, path, state=None)
    return Policy(net, metadata, device, spec)
