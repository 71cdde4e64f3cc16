"""Checkpoints: a state_dict plus JSON-able metadata, written atomically.

Loaded with ``torch.load(..., weights_only=True)`` only, so opening a
checkpoint never runs code from the file.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import torch

FORMAT = "gridnav-checkpoint"
# 2: networks may take a featurizer's inputs (ego_window: a window on the agent, any arena) and
# the metadata says which arenas it trained on. Version 1 files (networks on the whole state)
# load as they are.
VERSION = 2
READS = (1, 2)


class CheckpointError(ValueError):
    """A file that is not a readable gridnav checkpoint."""


class CheckpointWriteError(OSError):
    """A checkpoint could not be written (a full disk, a read-only folder); the old file is intact."""


def git_revision() -> str:
    """The repository's commit (with ``-dirty`` for local changes), or ``unknown``."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=12"], cwd=here,
                             capture_output=True, text=True, timeout=5)
        return rev.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def save(path: str | os.PathLike, state_dict: dict, metadata: dict[str, Any],
         extra: dict[str, Any] | None = None) -> Path:
    """Write a checkpoint atomically: a reader sees the old file or the new one, never half."""
    path = Path(path)
    json.dumps(metadata)  # fail now, not at load time, if metadata is not JSON-able
    payload = {"format": FORMAT, "version": VERSION, "metadata": metadata, "state_dict": state_dict}
    payload.update(extra or {})
    # Serialised in memory first: torch's zip writer reports a full disk as an opaque
    # RuntimeError, a plain write says "No space left on device".
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    data = buffer.getbuffer()
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.fchmod(fd, 0o666 & ~_umask())   # what open() would have given (mkstemp makes 0600)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None:
            try:
                Path(tmp).unlink(missing_ok=True)
            except OSError:
                pass
        if isinstance(exc, OSError):
            raise CheckpointWriteError(f"cannot write checkpoint {path}: {exc.strerror or exc}") from exc
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def load(path: str | os.PathLike, device: str = "cpu") -> dict[str, Any]:
    """Read a checkpoint; :class:`CheckpointError` names the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location=device, weights_only=True)
    except Exception as exc:  # torch raises many types for truncated or foreign files
        raise CheckpointError(f"{path} is not a readable checkpoint (truncated or corrupt?): "
                              f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is a torch file but not a gridnav checkpoint")
    if payload.get("version") not in READS:
        raise CheckpointError(f"{path} has checkpoint version {payload.get('version')}; this gridnav reads versions "
                              f"{', '.join(map(str, READS))} (a newer gridnav wrote it?)")
    for key in ("metadata", "state_dict"):
        if not isinstance(payload.get(key), dict):
            raise CheckpointError(f"{path} lacks its {key}")
    return payload
