"""One transition record for every place a real move is learned from: the agent's
``agent/transition`` topic, rosbag2 recordings of it, and the fleet learner.

A record is what Q-learning needs (state, action, reward, next state, whether the episode
ended there) plus where it came from (the arena's shape, the episode, the outcome of the move).
On the wire it is a ``std_msgs/UInt8MultiArray`` whose bytes are :func:`encode`'s: a small
fixed header, then the two states as bytes of 0/1. No ROS, no torch.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

MAGIC = b"GNT1"
# magic, rows, cols, bits, action, terminal, outcome code, episode, reward
_HEADER = struct.Struct("<4sBBBBBBIf")
OUTCOMES = ("move", "bump", "success", "collision", "timeout")
LABEL = "gridnav-transition-v1"   # the message layout's one dim label, so a reader knows what it holds


class TransitionError(ValueError):
    """Bytes that are not a transition record (or not of this arena)."""


@dataclass(frozen=True)
class Transition:
    state: np.ndarray        # (rows * cols * bits,) uint8 bits
    action: int
    reward: float
    next_state: np.ndarray
    terminal: bool           # the episode ended for real (goal or obstacle), not a truncation
    outcome: str = "move"    # move | bump | success | collision | timeout
    episode: int = 0         # the agent's episode count it belongs to
    rows: int = 0
    cols: int = 0
    bits: int = 3


def encode(t: Transition) -> bytes:
    state = np.asarray(t.state, dtype=np.uint8).ravel()
    nxt = np.asarray(t.next_state, dtype=np.uint8).ravel()
    n = t.rows * t.cols * t.bits
    if state.size != n or nxt.size != n:
        raise TransitionError(f"states must have {n} bits for a {t.rows}x{t.cols}x{t.bits} arena, "
                              f"got {state.size} and {nxt.size}")
    if t.outcome not in OUTCOMES:
        raise TransitionError(f"outcome must be one of {', '.join(OUTCOMES)}, got {t.outcome!r}")
    head = _HEADER.pack(MAGIC, t.rows, t.cols, t.bits, int(t.action), int(bool(t.terminal)),
                        OUTCOMES.index(t.outcome), int(t.episode), float(t.reward))
    return head + state.tobytes() + nxt.tobytes()


def decode(data: bytes | bytearray | memoryview) -> Transition:
    data = bytes(data)
    if len(data) < _HEADER.size or data[:4] != MAGIC:
        raise TransitionError("not a gridnav transition record (no GNT1 header)")
    _, rows, cols, bits, action, terminal, outcome, episode, reward = _HEADER.unpack_from(data)
    n = rows * cols * bits
    if len(data) != _HEADER.size + 2 * n:
        raise TransitionError(f"a {rows}x{cols}x{bits} record has {_HEADER.size + 2 * n} bytes, got {len(data)}")
    if outcome >= len(OUTCOMES) or not np.isfinite(reward):
        raise TransitionError("a transition record with a bad outcome code or reward")
    body = np.frombuffer(data, dtype=np.uint8, offset=_HEADER.size)
    state, nxt = body[:n].copy(), body[n:].copy()
    if state.max(initial=0) > 1 or nxt.max(initial=0) > 1:
        raise TransitionError("a transition record whose states are not bits of 0/1")
    return Transition(state, action, float(reward), nxt, bool(terminal), OUTCOMES[outcome], episode, rows, cols, bits)


def to_message(t: Transition):
    """The ``agent/transition`` message of a record."""
    import array

    from std_msgs.msg import MultiArrayDimension, MultiArrayLayout, UInt8MultiArray
    data = encode(t)
    msg = UInt8MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(label=LABEL, size=len(data), stride=len(data))]))
    msg.data = array.array("B", data)
    return msg


def from_message(msg) -> Transition:
    labels = [d.label for d in msg.layout.dim]
    if labels and labels != [LABEL]:
        raise TransitionError(f"a message laid out as {labels}, not {LABEL}")
    return decode(bytes(msg.data))
