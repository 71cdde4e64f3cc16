"""The on-board state: what a robot with its own camera knows of the arena. Pure numpy.

The overhead encoding of :mod:`gridnav_core.gridworld` plus a fourth bit per cell,
``unseen``: rows x cols x 4 features, cell ``i = r * cols + c`` at features ``4 i .. 4 i + 3``
in the order ``arena.bits`` + ``unseen`` (agent, goal, obstacle, unseen with today's
config). The 3-bit ``/grid_state`` contract is unchanged; this is a layout of its own.

What each bit says here, where the robot sees only part of the arena:

- ``agent``: the robot's own cell, always set (the robot knows where it stands, as the
  grid world's robot does: localisation is not part of this model);
- ``goal``: every cell of the end line (row 0), always set, seen or not (the end line's
  place is known, as the arena's shape is);
- ``obstacle``: an obstacle the robot has seen; an obstacle in a cell never seen is not set;
- ``unseen``: the cell has not been observed since the episode began. The robot's own cell
  and every cell it has stood on count as observed.

With every cell observed the first three bits are the overhead state exactly
(:meth:`OnboardLayout.overhead`), which is how a full-knowledge policy is run on the
same sequence of steps.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from . import config as _config
from .gridworld import GOAL_ROW, Cell, GridSpec

UNSEEN = "unseen"
ONBOARD_FILE = "onboard.yaml"
STATE_LAYOUTS = ("overhead", "onboard")   # what a policy reads (its checkpoint's metadata, ``state``)


class OnboardLayout:
    """Feature positions of the on-board state of ``spec``'s arena."""

    def __init__(self, spec: GridSpec):
        self.spec = spec
        self.bits = (*spec.bits, UNSEEN)
        self.bits_per_cell = len(self.bits)
        self.agent_bit, self.goal_bit, self.obstacle_bit = spec.agent_bit, spec.goal_bit, spec.obstacle_bit
        self.unseen_bit = self.bits.index(UNSEEN)
        self.n_features = self.bits_per_cell * spec.n_cells

    def encode(self, agent: Cell, known_obstacles: Iterable[Cell], seen: Iterable[Cell], dtype=np.float32) -> np.ndarray:
        """The state of a robot on ``agent`` that has observed the cells ``seen`` and found ``known_obstacles``."""
        spec, k = self.spec, self.bits_per_cell
        state = np.zeros((spec.n_cells, k), dtype=dtype)
        state[:, self.unseen_bit] = 1
        for cell in seen:
            state[spec.index(cell), self.unseen_bit] = 0
        state[spec.index(agent), self.unseen_bit] = 0
        state[GOAL_ROW * spec.cols:(GOAL_ROW + 1) * spec.cols, self.goal_bit] = 1
        for cell in known_obstacles:
            state[spec.index(cell), self.obstacle_bit] = 1
        state[spec.index(agent), self.agent_bit] = 1
        return state.reshape(-1)

    def decode(self, state) -> tuple[Cell | None, tuple[Cell, ...], np.ndarray]:
        """Agent cell (None unless exactly one), the known obstacles, and the (cells,) bool mask of cells seen."""
        state = np.asarray(state)
        if state.size != self.n_features:
            raise ValueError(f"an on-board state of this {self.spec.rows}x{self.spec.cols} arena has "
                             f"{self.n_features} features, got {state.size}")
        bits = state.reshape(self.spec.n_cells, self.bits_per_cell)
        agents = np.flatnonzero(bits[:, self.agent_bit])
        agent = self.spec.cell(agents[0]) if len(agents) == 1 else None
        obstacles = tuple(self.spec.cell(i) for i in np.flatnonzero(bits[:, self.obstacle_bit]))
        return agent, obstacles, bits[:, self.unseen_bit] == 0

    def overhead(self, states: np.ndarray) -> np.ndarray:
        """(N, cells * 3): the overhead bits of (N, cells * 4) on-board states (``unseen`` dropped)."""
        n = states.shape[0]
        keep = [self.bits.index(b) for b in self.spec.bits]
        return np.ascontiguousarray(states.reshape(n, self.spec.n_cells, self.bits_per_cell)[:, :, keep]).reshape(n, -1)

    def mirror(self, states: np.ndarray) -> np.ndarray:
        """(N, features) states mirrored left to right, as :meth:`GridSpec.mirror_states` does for 3 bits."""
        n, spec = states.shape[0], self.spec
        return states.reshape(n, spec.rows, spec.cols, self.bits_per_cell)[:, :, ::-1, :].reshape(n, -1)


def start_heading(spec: GridSpec, cfg=None) -> int:
    """The action index of ``config/onboard.yaml``'s ``turn_look_drive.start_heading``: what a robot
    faces when an episode starts (the sim puts it so, the agent counts its turns from it)."""
    cfg = _config.load(ONBOARD_FILE) if cfg is None else cfg
    try:
        name = cfg["turn_look_drive"]["start_heading"]
    except (KeyError, TypeError):
        raise _config.ConfigError(f"{ONBOARD_FILE} has no turn_look_drive.start_heading") from None
    if name not in spec.headings:
        raise _config.ConfigError(f"{ONBOARD_FILE} turn_look_drive.start_heading must be one of "
                                  f"{', '.join(spec.headings)}, got {name!r}")
    return spec.headings.index(name)
