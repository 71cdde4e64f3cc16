"""The paper's testing accuracy, and how good the successful paths are.

Accuracy is the share of test episodes in which the greedy policy reaches
the goal line within the step limit without a collision. The path-cost ratio
is the policy's path cost (the length of every move it made, bumps into the
wall included) over the planner's optimal cost, averaged over the successful
episodes; 1.0 is optimal.

:func:`play` plays the test episodes and keeps every one (layout, outcome,
costs, the agent's cell after each move), :func:`summarize` turns them into an
:class:`EvalResult`, :func:`by_obstacle_count` splits them by obstacle count,
and :func:`evaluate` is the two in one (what the trainer calls at each
milestone). The command line is ``gridnav_agent.evaluate_cli``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from gridnav_core.gridworld import Cell, GridSpec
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


@dataclass(frozen=True)
class Episodes:
    """Every test episode of one evaluation, one row each (index ``i`` is episode ``i``)."""

    spec: GridSpec
    start: np.ndarray          # (N,) start cell index
    obstacle_mask: np.ndarray  # (N, cells) bool
    success: np.ndarray        # (N,) bool
    collision: np.ndarray      # (N,) bool (the rest timed out)
    moves: np.ndarray          # (N,) moves played
    cost: np.ndarray           # (N,) length of the moves, bumps included
    optimal_cost: np.ndarray   # (N,) the planner's cost from the start
    cells: np.ndarray          # (N, max_steps + 1) the agent's cell index at the start and after each move

    def __len__(self) -> int:
        return len(self.start)

    @property
    def obstacle_count(self) -> np.ndarray:
        return self.obstacle_mask.sum(axis=1)

    def outcome(self, i: int) -> str:
        return "success" if self.success[i] else "collision" if self.collision[i] else "timeout"

    def outcomes(self) -> list[str]:
        return [self.outcome(i) for i in range(len(self))]

    def layout(self, i: int) -> tuple[Cell, list[Cell]]:
        """Start cell and obstacle cells of episode ``i``."""
        return self.spec.cell(self.start[i]), [self.spec.cell(k) for k in np.flatnonzero(self.obstacle_mask[i])]

    def path_cells(self, i: int) -> list[Cell]:
        """The agent's cell at the start and after every move (a bump repeats a cell; a
        collision ends on the obstacle's cell)."""
        return [self.spec.cell(k) for k in self.cells[i, :self.moves[i] + 1]]

    def path_points(self, i: int) -> list[tuple[float, float]]:
        """The same path as (x, y) cell centres: x along the columns, y along the rows."""
        return [(c + 0.5, r + 0.5) for r, c in self.path_cells(i)]


def play(act: Callable[[np.ndarray], np.ndarray], spec: GridSpec, scenario: str, obstacles: int | str,
         layout_seed: int, episode_seed: int, n_episodes: int = 1000,
         layouts: tuple[np.ndarray, np.ndarray] | None = None, robot_moves=None) -> Episodes:
    """Play ``n_episodes`` test episodes at once with the greedy ``act``, keeping each one.

    ``layouts`` (start cell indices (N,), obstacle masks (N, cells)) poses exact layouts
    instead of drawing them; ``n_episodes`` is then their number. ``robot_moves`` (a
    :class:`gridnav_sim.robot_moves.MoveModel`): moves end as the physical robot's do.
    """
    if layouts is not None:
        n_episodes = len(layouts[0])
    venv = VectorGridWorld(spec, n_episodes, scenario, obstacles, layout_seed=layout_seed,
                           episode_seed=episode_seed, autoreset=False, track_optimal=True, robot_moves=robot_moves)
    obs = venv.reset() if layouts is None else venv.pose(*layouts)
    start, mask = venv.cell.copy(), venv.obstacle_mask.copy()
    optimal = venv.optimal_cost.copy()
    cells = np.empty((n_episodes, spec.max_steps + 1), dtype=np.int64)
    cells[:, 0] = start
    success = np.zeros(n_episodes, bool)
    collision = np.zeros(n_episodes, bool)
    moves = np.zeros(n_episodes, np.int64)
    cost = np.zeros(n_episodes)
    step = 0
    for step in range(1, spec.max_steps + 1):
        res = venv.step(np.asarray(act(obs), dtype=np.int64))
        cells[:, step] = venv.cell   # finished episodes stay where they ended
        d = res.done_index
        success[d] = res.success[d]
        collision[d] = res.collision[d]
        moves[d] = res.episode_length
        cost[d] = res.episode_cost
        if not venv.active.any():
            break
    cells[:, step + 1:] = cells[:, step:step + 1]
    return Episodes(spec, start, mask, success, collision, moves, cost, optimal, cells)


def summarize(episodes: Episodes, rows: np.ndarray | None = None) -> EvalResult:
    """Accuracy, collision and timeout rates and path-cost ratio of ``episodes`` (or of
    the episodes ``rows`` selects)."""
    rows = np.arange(len(episodes)) if rows is None else np.asarray(rows)
    n = len(rows)
    success, collision = episodes.success[rows], episodes.collision[rows]
    n_success, n_collision = int(success.sum()), int(collision.sum())
    ratio = episodes.cost[rows][success] / episodes.optimal_cost[rows][success]
    return EvalResult(
        episodes=n,
        accuracy=n_success / n if n else math.nan,
        collision_rate=n_collision / n if n else math.nan,
        timeout_rate=(n - n_success - n_collision) / n if n else math.nan,
        path_cost_ratio=float(np.mean(ratio)) if n_success else math.nan)


def by_obstacle_count(episodes: Episodes) -> dict[int, EvalResult]:
    """One :class:`EvalResult` per obstacle count present (the random column, broken down)."""
    counts = episodes.obstacle_count
    return {int(k): summarize(episodes, np.flatnonzero(counts == k)) for k in np.unique(counts)}


def evaluate(act: Callable[[np.ndarray], np.ndarray], spec: GridSpec, scenario: str,
             obstacles: int | str, layout_seed: int, episode_seed: int, n_episodes: int = 1000,
             robot_moves=None) -> EvalResult:
    """Play ``n_episodes`` test episodes at once with the greedy ``act``."""
    return summarize(play(act, spec, scenario, obstacles, layout_seed, episode_seed, n_episodes,
                          robot_moves=robot_moves))



# ------------------------------------------------------------------------- on-board
def play_onboard(act: Callable[[np.ndarray], np.ndarray], spec: GridSpec, scenario: str, obstacles: int | str,
                 layout_seed: int, episode_seed: int, n_episodes: int = 1000, state: str = "onboard",
                 layouts: tuple[np.ndarray, np.ndarray] | None = None, camera=None):
    """:func:`play` with the on-board camera, under turn, look, drive (:mod:`gridnav_sim.onboard`).

    ``act`` takes the states its policy reads: ``state`` ``onboard`` (rows x cols x 4, what the
    camera revealed), or ``overhead`` (the 3 bits of a full-knowledge robot, the overhead
    camera's: the same sequence of turns and drives with every cell known). Returns the
    :class:`gridnav_sim.onboard.OnboardEpisodes`, which :func:`summarize` and
    :func:`by_obstacle_count` take as they take :class:`Episodes`.
    """
    from gridnav_sim.onboard import OnboardWorld, play as play_world

    if state not in ("onboard", "overhead"):
        raise ValueError(f"state must be onboard or overhead, got {state!r}")
    if layouts is not None:
        n_episodes = len(layouts[0])
    world = OnboardWorld(spec, n_episodes, scenario, obstacles, layout_seed=layout_seed, episode_seed=episode_seed,
                         autoreset=False, track_optimal=True, camera=camera, full_knowledge=state == "overhead")
    if state == "overhead":
        return play_world(lambda states, headings: act(world.layout.overhead(states)), world, layouts)
    return play_world(lambda states, headings: act(states), world, layouts)


def evaluate_onboard(act: Callable[[np.ndarray], np.ndarray], spec: GridSpec, scenario: str, obstacles: int | str,
                     layout_seed: int, episode_seed: int, n_episodes: int = 1000, state: str = "onboard") -> EvalResult:
    """:func:`evaluate` with the on-board camera (:func:`play_onboard`)."""
    return summarize(play_onboard(act, spec, scenario, obstacles, layout_seed, episode_seed, n_episodes, state))
