"""One grid world, stepped in plain Python: the reference semantics.

:class:`gridnav_sim.vector.VectorGridWorld` must behave exactly like N of
these; the tests hold the two against each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from gridnav_core.gridworld import Cell, GridSpec


@dataclass(frozen=True)
class StepResult:
    obs: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    success: bool
    collision: bool
    bumped: bool
    cost: float


class GridWorld:
    """An agent on the arena of ``spec``; posed with :meth:`reset`, moved with :meth:`step`."""

    def __init__(self, spec: GridSpec):
        self.spec = spec
        self.agent: Cell | None = None
        self.obstacles: frozenset[Cell] = frozenset()
        self.steps = 0
        self.done = True

    def reset(self, agent: Cell, obstacles: Iterable[Cell]) -> np.ndarray:
        self.agent, obs = self.spec.check_layout(agent, obstacles)
        self.obstacles = frozenset(obs)
        self.steps = 0
        self.done = False
        return self.observation()

    def observation(self, dtype=np.float32) -> np.ndarray:
        return self.spec.encode(self.agent, self.obstacles, dtype)

    def step(self, action: int) -> StepResult:
        if self.done:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        out = self.spec.transition(self.agent, self.obstacles, action)
        self.agent = out.agent
        self.steps += 1
        truncated = not out.terminated and self.steps >= self.spec.max_steps
        self.done = out.terminated or truncated
        return StepResult(self.observation(), out.reward, out.terminated, truncated,
                          out.success, out.collision, out.bumped, out.cost)
