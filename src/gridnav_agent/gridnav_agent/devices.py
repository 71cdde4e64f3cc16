"""Which torch device a command or node may use: one check, one message, for every entry point.

A ``cuda`` device on a machine without CUDA must be refused up front with that reason, not
later as a checkpoint that "cannot be read" (torch's error when it maps the weights).
"""

from __future__ import annotations

import re

DEVICE_FORM = re.compile(r"cpu|cuda(:\d+)?")


def device_problem(device: str) -> str | None:
    """Why ``device`` cannot be used here (one sentence), or None when it can."""
    if not isinstance(device, str) or not DEVICE_FORM.fullmatch(device):
        return f"device must be cpu, cuda or cuda:N, got {device!r}"
    if device == "cpu":
        return None
    import torch

    if torch.version.cuda is None:
        return (f"device {device!r} asked for, but this torch ({torch.__version__}) is a CPU build without CUDA; "
                "use device cpu")
    if not torch.cuda.is_available():
        return f"device {device!r} asked for, but no CUDA GPU is visible on this machine; use device cpu"
    index = int(device.partition(":")[2] or 0)
    if index >= torch.cuda.device_count():
        return (f"device {device!r} asked for, but this machine has {torch.cuda.device_count()} CUDA GPU(s) "
                f"(cuda:0..cuda:{torch.cuda.device_count() - 1})")
    return None
