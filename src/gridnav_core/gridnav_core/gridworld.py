"""The grid world's contract: arena, state encoding, actions, rewards, episode outcome.

Pure Python + numpy; every node shares it, and its state encoding is the
``/grid_state`` wire format. The numbers come from ``config/gridnav.yaml``
through :class:`GridSpec`; this module fixes what the names mean (section III
of the paper): cell ``(r, c)`` has index ``i = r * cols + c``, feature
``bits_per_cell * i + b`` is bit ``b`` of that cell (the order of
``arena.bits``: agent, goal, obstacle), action ``k`` is the ``k``-th heading of
``actions.headings`` (N, NE, E, SE, S, SW, W, NW), and row 0 is the end line.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

from . import config as _config

# Compass headings, clockwise from north (towards row 0): (row step, column step).
_COMPASS = {
    "N": (-1, 0), "NE": (-1, 1), "E": (0, 1), "SE": (1, 1),
    "S": (1, 0), "SW": (1, -1), "W": (0, -1), "NW": (-1, -1),
}
# What a cell's bits may say; config/gridnav.yaml's arena.bits gives their order.
BIT_NAMES = ("agent", "goal", "obstacle")
GOAL_ROW = 0   # the end line of the arena (section III.A): every cell of row 0 carries the goal bit

# The scenarios of Tables II-IV, by what stays the same from one episode to the next
# (obstacles-start): gridnav_sim.layouts draws each.
SCENARIOS = ("fixed-fixed", "fixed-dynamic", "dynamic-dynamic")
DIAGONAL_RULES = ("pass", "collide")

Cell = tuple[int, int]


class LayoutError(ValueError):
    """A posed or generated layout breaks the simulator contract."""


@dataclass(frozen=True)
class Rewards:
    straight: float
    diagonal: float
    obstacle: float
    goal: float
    boundary: float


@dataclass(frozen=True)
class GridSpec:
    """The arena, actions, rewards and limits of the paper's grid world."""

    rows: int
    cols: int
    bits: tuple[str, ...]
    headings: tuple[str, ...]
    rewards: Rewards
    max_steps: int
    random_obstacles: tuple[int, int]
    layout_chunk: int
    diagonal_past_obstacle: str = "pass"   # pass | collide (config/gridnav.yaml, actions)

    # ------------------------------------------------------------------ build
    @classmethod
    def from_config(cls, cfg: Mapping | None = None, **overrides) -> "GridSpec":
        """Read the spec from ``config/gridnav.yaml`` (or a parsed mapping).

        ``overrides`` replace single fields, e.g. ``GridSpec.from_config(rows=4)``.
        """
        cfg = _config.load() if cfg is None else cfg
        try:
            arena, rewards, scen = cfg["arena"], cfg["rewards"], cfg["scenarios"]
            rnd = scen["random_obstacles"]
            fields = dict(
                rows=int(arena["rows"]),
                cols=int(arena["cols"]),
                bits=tuple(str(b) for b in arena["bits"]),
                headings=tuple(cfg["actions"]["headings"]),
                rewards=Rewards(**{k: float(rewards[k]) for k in Rewards.__dataclass_fields__}),
                max_steps=int(cfg["episode"]["max_steps"]),
                random_obstacles=(int(rnd["min"]), int(rnd["max"])),
                layout_chunk=int(scen["layout_chunk"]),
                diagonal_past_obstacle=str(cfg["actions"].get("diagonal_past_obstacle", "pass")),
            )
        except (KeyError, TypeError) as exc:
            raise _config.ConfigError(f"gridnav config is missing or mistypes {exc}") from exc
        fields.update(overrides)
        spec = cls(**fields)
        spec.validate()
        return spec

    def resized(self, rows: int, cols: int) -> "GridSpec":
        """The same world on an arena of ``rows`` x ``cols``, at the configured arena's density.

        The random column's obstacle range keeps its share of the cells (1 to 8 in the paper's 80:
        up to round(0.1 x rows x cols)) and the step limit its share of rows + cols (50 for 8 + 10).
        """
        def half_up(x: float) -> int:
            return int(math.floor(x + 0.5))
        lo, hi = self.random_obstacles
        top = max(lo, half_up(hi * rows * cols / (self.rows * self.cols)))
        return dataclasses.replace(self, rows=int(rows), cols=int(cols), random_obstacles=(lo, top),
                                   max_steps=max(1, half_up(self.max_steps * (rows + cols) / (self.rows + self.cols))))

    def validate(self) -> None:
        if self.rows < 2 or self.cols < 1:
            raise _config.ConfigError(f"arena must have at least 2 rows and 1 column, got {self.rows}x{self.cols}")
        if sorted(self.bits) != sorted(BIT_NAMES):
            raise _config.ConfigError(f"arena bits must list {', '.join(BIT_NAMES)} once each, got {list(self.bits)}")
        if set(self.headings) != set(_COMPASS) or len(self.headings) != 8:
            raise _config.ConfigError(f"headings must be the 8 compass names, got {self.headings}")
        lo, hi = self.random_obstacles
        if not 1 <= lo <= hi <= self.free_cells - 1:
            raise _config.ConfigError(f"random_obstacles range {lo}..{hi} does not fit the arena")
        if self.diagonal_past_obstacle not in DIAGONAL_RULES:
            raise _config.ConfigError(f"diagonal_past_obstacle must be one of {', '.join(DIAGONAL_RULES)}, "
                                      f"got {self.diagonal_past_obstacle!r}")
        if self.max_steps < 1:
            raise _config.ConfigError(f"max_steps must be positive, got {self.max_steps}")

    # -------------------------------------------------------------- geometry
    @property
    def goal_row(self) -> int:
        return GOAL_ROW

    @property
    def bits_per_cell(self) -> int:
        return len(self.bits)

    @property
    def agent_bit(self) -> int:
        return self.bits.index("agent")

    @property
    def goal_bit(self) -> int:
        return self.bits.index("goal")

    @property
    def obstacle_bit(self) -> int:
        return self.bits.index("obstacle")

    @property
    def n_cells(self) -> int:
        return self.rows * self.cols

    @property
    def n_features(self) -> int:
        return self.bits_per_cell * self.n_cells

    @property
    def n_actions(self) -> int:
        return len(self.headings)

    @property
    def free_cells(self) -> int:
        """Cells where obstacles and starts may lie (rows 1..rows-1)."""
        return (self.rows - 1) * self.cols

    @property
    def deltas(self) -> np.ndarray:
        """(8, 2) int array: the (row, column) step of each action."""
        return np.array([_COMPASS[h] for h in self.headings], dtype=np.int64)

    @property
    def move_costs(self) -> np.ndarray:
        """(8,) cost of each action's move: 1 straight, 1.41 diagonal (eq. 6)."""
        return np.array([self.move_cost(a) for a in range(self.n_actions)])

    def move_cost(self, action: int) -> float:
        """The length of a move (eq. 6): 1 straight, 1.41 diagonal."""
        return -(self.rewards.diagonal if self.is_diagonal(action) else self.rewards.straight)

    def is_diagonal(self, action: int) -> bool:
        dr, dc = _COMPASS[self.headings[int(action)]]
        return bool(dr and dc)

    @property
    def mirror_actions(self) -> np.ndarray:
        """(8,) the action that mirrors each action left to right (E and W swap, N stays)."""
        deltas = [tuple(d) for d in self.deltas.tolist()]
        return np.array([deltas.index((dr, -dc)) for dr, dc in deltas], dtype=np.int64)

    def mirror_states(self, states: np.ndarray) -> np.ndarray:
        """(N, features) states mirrored left to right (column c becomes cols - 1 - c).

        The grid world is symmetric that way (the end line is a whole row), so a mirrored
        transition, with :attr:`mirror_actions`, is as true as the one it came from.
        """
        n = states.shape[0]
        return states.reshape(n, self.rows, self.cols, self.bits_per_cell)[:, :, ::-1, :].reshape(n, -1)

    def heading_radians(self, action: int) -> float:
        """The heading of an action, clockwise from north (towards row 0), in radians in [0, 2 pi)."""
        dr, dc = _COMPASS[self.headings[int(action)]]
        return math.atan2(dc, -dr) % (2.0 * math.pi)

    def inside(self, cell: Cell) -> bool:
        r, c = cell
        return 0 <= r < self.rows and 0 <= c < self.cols

    def is_goal(self, cell: Cell) -> bool:
        return cell[0] == GOAL_ROW

    def index(self, cell: Cell) -> int:
        return cell[0] * self.cols + cell[1]

    def cell(self, index: int) -> Cell:
        return divmod(int(index), self.cols)

    # -------------------------------------------------------------- scenario
    def check_scenario(self, scenario: str, obstacles: int | str) -> int | str:
        """Validate a scenario name and obstacle count; returns the count (int or 'random')."""
        if scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {scenario!r}; expected one of {', '.join(SCENARIOS)}")
        if isinstance(obstacles, str):
            if obstacles == "random":
                return obstacles
            try:
                obstacles = int(obstacles)
            except ValueError:
                raise ValueError(f"obstacle count must be an integer or 'random', got {obstacles!r}") from None
        if isinstance(obstacles, bool) or not isinstance(obstacles, (int, np.integer)):
            raise ValueError(f"obstacle count must be an integer or 'random', got {obstacles!r}")
        if not 0 <= obstacles <= self.free_cells - 1:
            raise ValueError(
                f"obstacle count {obstacles} out of range: 0..{self.free_cells - 1} fit in rows 1..{self.rows - 1}"
            )
        return int(obstacles)

    def check_layout(self, agent: Cell, obstacles: Iterable[Cell]) -> tuple[Cell, tuple[Cell, ...]]:
        """Validate a posed layout; returns it normalised to tuples of ints."""
        agent = _as_cell(agent, "agent")
        obs = tuple(_as_cell(o, "obstacle") for o in obstacles)
        if not self.inside(agent):
            raise LayoutError(f"agent {agent} is outside the {self.rows}x{self.cols} arena")
        if self.is_goal(agent):
            raise LayoutError(f"agent {agent} starts on the goal line (row {self.goal_row}); starts lie in rows 1..{self.rows - 1}")
        for o in obs:
            if not self.inside(o):
                raise LayoutError(f"obstacle {o} is outside the {self.rows}x{self.cols} arena")
            if self.is_goal(o):
                raise LayoutError(f"obstacle {o} is on the goal line; obstacles lie in rows 1..{self.rows - 1}")
        if len(set(obs)) != len(obs):
            raise LayoutError(f"obstacles repeat a cell: {sorted(obs)}")
        if agent in obs:
            raise LayoutError(f"agent {agent} is on an obstacle")
        return agent, obs

    # -------------------------------------------------------------- encoding
    def encode(self, agent: Cell | None, obstacles: Iterable[Cell], dtype=np.float32) -> np.ndarray:
        """The 240 binary features of a layout (section III.B); ``agent`` None sets no agent bit."""
        k = self.bits_per_cell
        state = np.zeros(self.n_features, dtype=dtype)
        state[k * self.cols * GOAL_ROW + self.goal_bit:k * self.cols * (GOAL_ROW + 1):k] = 1  # the end line
        for o in obstacles:
            state[k * self.index(o) + self.obstacle_bit] = 1
        if agent is not None:
            state[k * self.index(agent) + self.agent_bit] = 1
        return state

    def decode(self, state: Sequence) -> tuple[Cell | None, tuple[Cell, ...]]:
        """Agent cell (None if no agent bit is set) and obstacle cells of a state."""
        state = np.asarray(state)
        if state.size != self.n_features:
            raise ValueError(f"state must have {self.n_features} features, got {state.size}")
        bits = state.reshape(self.n_cells, self.bits_per_cell)
        agents = np.flatnonzero(bits[:, self.agent_bit])
        agent = self.cell(agents[0]) if len(agents) == 1 else None
        obstacles = tuple(self.cell(i) for i in np.flatnonzero(bits[:, self.obstacle_bit]))
        return agent, obstacles

    # ------------------------------------------------------------ transition
    def transition(self, agent: Cell, obstacles: frozenset[Cell] | set[Cell], action: int) -> "Outcome":
        """One move of the agent: the reference semantics of eq. 6 and section III.D."""
        if not 0 <= int(action) < self.n_actions:
            raise ValueError(f"action {action!r} out of range 0..{self.n_actions - 1}")
        dr, dc = _COMPASS[self.headings[int(action)]]
        target = (agent[0] + dr, agent[1] + dc)
        if not self.inside(target):
            return self.outcome(agent, action, agent, obstacles)
        for side in self.corner_cells(agent, action):
            if side in obstacles:  # the diagonal scrapes this obstacle's corner
                return self.outcome(agent, action, side, obstacles)
        return self.outcome(agent, action, target, obstacles)

    def corner_cells(self, agent: Cell, action: int) -> tuple[Cell, ...]:
        """The cells a diagonal move passes beside, where ``diagonal_past_obstacle`` is collide."""
        dr, dc = _COMPASS[self.headings[int(action)]]
        if not (dr and dc) or self.diagonal_past_obstacle == "pass":
            return ()
        return (agent[0] + dr, agent[1]), (agent[0], agent[1] + dc)

    def outcome(self, agent: Cell, action: int, arrived: Cell, obstacles) -> "Outcome":
        """The reward of eq. 6 for a move of ``action`` from ``agent`` that ended in ``arrived``.

        The simulator calls it with the cell its rules give; the agent node calls it with the
        cells it saw before and after a real move (which may end elsewhere), so a robot is
        rewarded by the same function as the grid world.
        """
        cost = self.move_cost(int(action))
        dr, dc = _COMPASS[self.headings[int(action)]]
        if arrived in obstacles:
            return Outcome(arrived, self.rewards.obstacle, True, False, True, False, cost)
        if self.is_goal(arrived):
            return Outcome(arrived, self.rewards.goal, True, True, False, False, cost)
        if not self.inside((agent[0] + dr, agent[1] + dc)):
            return Outcome(arrived, self.rewards.boundary, False, False, False, True, cost)
        return Outcome(arrived, -cost, False, False, False, False, cost)


def cell_size_m(cfg: Mapping | None = None) -> float:
    """Metres per cell on the floor: ``arena.cell_size_m`` of ``config/gridnav.yaml`` (or a parsed mapping).

    Not a number of the paper's model (the grid world is in cells); the one
    metric scale the physical arena model, perception's camera geometry and
    the live view share. ConfigError when it is missing or not a positive number.
    """
    cfg = _config.load() if cfg is None else cfg
    try:
        value = cfg["arena"]["cell_size_m"]
    except (KeyError, TypeError):
        raise _config.ConfigError(f"{_config.MODEL_FILE} must give arena.cell_size_m (metres per cell)") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise _config.ConfigError(f"arena.cell_size_m in {_config.MODEL_FILE} must be a positive number of metres, "
                                  f"got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Outcome:
    """The result of one move. ``cost`` is the move's length (1 or 1.41), bumps included."""

    agent: Cell
    reward: float
    terminated: bool
    success: bool
    collision: bool
    bumped: bool
    cost: float


def _as_cell(value, what: str) -> Cell:
    try:
        r, c = value
        if isinstance(r, bool) or isinstance(c, bool):
            raise TypeError
        return int(r), int(c)
    except (TypeError, ValueError):
        raise LayoutError(f"{what} must be a (row, col) pair of integers, got {value!r}") from None


@dataclass(frozen=True)
class Layout:
    """Obstacles and a start: what one episode is played on."""

    agent: Cell
    obstacles: tuple[Cell, ...]
