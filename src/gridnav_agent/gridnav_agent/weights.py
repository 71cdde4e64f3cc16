"""The ``learner/weights`` message: a fleet learner's newest weights, with their version and network.

No ROS here (the nodes turn the bytes into a ``std_msgs/UInt8MultiArray``). The bytes are::

    b"GNW1" | run (u64) | version (u64) | length of the JSON (u32) | JSON | checkpoint

- ``run`` names one learner run (drawn at random when a learner starts from weights that
  are not its own); ``version`` counts the broadcasts of that run, from 1 (the start
  weights). An agent takes weights of a newer version of its run, or of another run (a
  learner started anew), and ignores older ones (a reader that reconnects may see an old
  sample again).
- The JSON is the network spec and arena (``network``, ``grid``, ``network_shape``) and the
  learner's counts, readable without unpickling anything, so an agent refuses weights that
  do not fit its network (:func:`check_fits`) before it reads them.
- The rest is a gridnav checkpoint's bytes (:mod:`gridnav_agent.checkpoint`), read with
  ``torch.load(weights_only=True)``: written to a file, it is a ``policy.pt``.
"""

from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass
from typing import Any

import torch

from gridnav_core.gridworld import GridSpec

from . import checkpoint
from .policy import check_serves, network_for
from .presets import NetworkSpec

MAGIC = b"GNW1"
_HEAD = struct.Struct("<4sQQI")
MAX_JSON = 1 << 20
LABEL = "gridnav-weights-v1"   # the message layout's one dim label


class WeightsError(ValueError):
    """Bytes that are not a weights message, or weights that do not fit this agent."""


@dataclass(frozen=True)
class Header:
    run: int
    version: int
    info: dict[str, Any]          # network, grid, network_shape, learner counts

    def newer_than(self, run: int | None, version: int) -> bool:
        """Whether an agent holding ``(run, version)`` should take these weights."""
        return run is None or self.run != run or self.version > version


@dataclass(frozen=True)
class Weights:
    header: Header
    metadata: dict[str, Any]
    net: torch.nn.Module            # the network, built from the metadata, with the weights loaded

    @property
    def version(self) -> int:
        return self.header.version

    @property
    def run(self) -> int:
        return self.header.run


def encode(state_dict: dict, metadata: dict[str, Any], run: int, version: int,
           learner: dict[str, Any] | None = None) -> bytes:
    """The message bytes of a network's weights (``metadata`` as a checkpoint's: network, grid, ...)."""
    if not (0 <= run < 1 << 64 and 1 <= version < 1 << 64):
        raise WeightsError(f"run must be a 64-bit number and version at least 1, got {run} and {version}")
    info = {"network": metadata["network"], "grid": metadata["grid"],
            "network_shape": metadata.get("network_shape"), "learner": learner or {}}
    text = json.dumps(info).encode()
    buffer = io.BytesIO()
    torch.save({"format": checkpoint.FORMAT, "version": checkpoint.VERSION, "metadata": metadata,
                "state_dict": {k: v.detach().cpu() for k, v in state_dict.items()}}, buffer)
    return _HEAD.pack(MAGIC, run, version, len(text)) + text + buffer.getvalue()


def peek(data: bytes | bytearray | memoryview) -> Header:
    """The run, version and network of a weights message, without reading the weights."""
    data = memoryview(data)
    if len(data) < _HEAD.size or bytes(data[:4]) != MAGIC:
        raise WeightsError("not a gridnav weights message (no GNW1 header)")
    _, run, version, length = _HEAD.unpack_from(data)
    if length > MAX_JSON or len(data) < _HEAD.size + length:
        raise WeightsError(f"a weights message whose header says {length} bytes of JSON, of {len(data)} in all")
    try:
        info = json.loads(bytes(data[_HEAD.size:_HEAD.size + length]))
    except ValueError as exc:
        raise WeightsError(f"a weights message whose header is not JSON: {exc}") from None
    if not isinstance(info, dict) or not isinstance(info.get("network"), dict) or not isinstance(info.get("grid"), dict):
        raise WeightsError("a weights message whose header names no network and grid")
    if version < 1:
        raise WeightsError(f"a weights message of version {version}; versions count from 1")
    return Header(run, version, info)


def check_fits(header: Header, spec: GridSpec, network: dict[str, Any] | None) -> None:
    """WeightsError unless the weights can replace this agent's: the same network (``network``, its
    metadata's ``network``; None: any), serving this arena."""
    try:
        theirs = NetworkSpec.from_mapping(header.info["network"])
    except ValueError as exc:
        raise WeightsError(f"weights of an unknown network: {exc}") from None
    if network is not None and theirs != NetworkSpec.from_mapping(network):
        raise WeightsError(f"weights of a {header.info.get('network_shape') or theirs.type} network "
                           f"({theirs.to_dict()}); this agent's is {NetworkSpec.from_mapping(network).to_dict()}")
    try:
        check_serves({"network": header.info["network"], "grid": header.info["grid"],
                      "network_shape": header.info.get("network_shape")}, spec, "the weights")
    except checkpoint.CheckpointError as exc:
        raise WeightsError(str(exc)) from None


def decode(data: bytes | bytearray | memoryview) -> Weights:
    """The whole message: header, metadata and the network with its weights, every shape and value checked."""
    header = peek(data)
    start = _HEAD.size + _HEAD.unpack_from(data)[3]
    try:
        payload = torch.load(io.BytesIO(bytes(memoryview(data)[start:])), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated or foreign bytes
        raise WeightsError(f"a weights message whose weights are not readable: {type(exc).__name__}") from None
    if (not isinstance(payload, dict) or payload.get("format") != checkpoint.FORMAT
            or payload.get("version") not in checkpoint.READS
            or not isinstance(payload.get("metadata"), dict) or not isinstance(payload.get("state_dict"), dict)):
        raise WeightsError("a weights message whose weights are not a gridnav checkpoint this gridnav reads")
    metadata, state_dict = payload["metadata"], payload["state_dict"]
    if metadata.get("network") != header.info["network"] or metadata.get("grid") != header.info["grid"]:
        raise WeightsError("a weights message whose header and weights name different networks")
    try:
        net = network_for(metadata, state_dict)   # names, shapes and finite values checked first
        net.load_state_dict(state_dict)
    except checkpoint.CheckpointError as exc:
        raise WeightsError(f"weights that do not fit their network: {exc}") from None
    except (RuntimeError, ValueError, TypeError) as exc:
        raise WeightsError(f"weights that do not fit their network: {str(exc).splitlines()[0]}") from None
    return Weights(header, metadata, net)
