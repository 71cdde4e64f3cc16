"""The paper's testing accuracy, and how good the successful paths are.

Accuracy is the share of test episodes in which the greedy policy reaches
the goal line within the step limit without a collision. The path-cost ratio
is the policy's path cost (the length of every move it made, bumps into the
wall included) over the planner's optimal cost, averaged over the successful
episodes; 1.0 is optimal.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from gridnav_core.gridworld import GridSpec
from gridnav_sim.vector import VectorGridWorld

# Test episodes draw their layouts from episode seeds this far above the
# training seed, so they never meet a training stream.
TEST_SEED_OFFSET = 1_000_003


@dataclass(frozen=True)
class EvalResult:
    episodes: int
    accuracy: float          # share of successes, 0..1
    collision_rate: float
    timeout_rate: float
    path_cost_ratio: float   # mean over successes; NaN if none succeeded

    def as_dict(self) -> dict:
        return asdict(self)


def evaluate(act: Callable[[np.ndarray], np.ndarray], spec: GridSpec, scenario: str,
             obstacles: int | str, layout_seed: int, episode_seed: int, n_episodes: int = 1000) -> EvalResult:
    """Play ``n_episodes`` test episodes at once with the greedy ``act``."""
    venv = VectorGridWorld(spec, n_episodes, scenario, obstacles, layout_seed=layout_seed,
                           episode_seed=episode_seed, autoreset=False, track_optimal=True)
    obs = venv.reset()
    success = np.zeros(n_episodes, bool)
    collision = np.zeros(n_episodes, bool)
    ratio = np.full(n_episodes, np.nan)
    for _ in range(spec.max_steps):
        res = venv.step(np.asarray(act(obs), dtype=np.int64))
        d = res.done_index
        success[d] = res.success[d]
        collision[d] = res.collision[d]
        ratio[d] = res.episode_cost / res.optimal_cost
        if not venv.active.any():
            break
    n_success = int(success.sum())
    return EvalResult(
        episodes=n_episodes,
        accuracy=n_success / n_episodes,
        collision_rate=float(collision.mean()),
        timeout_rate=1.0 - n_success / n_episodes - float(collision.mean()),
        path_cost_ratio=float(np.mean(ratio[success])) if n_success else float("nan"))
