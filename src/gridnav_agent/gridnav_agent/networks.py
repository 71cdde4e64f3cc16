"""Q-networks: the paper's MLP and the faster, size-independent alternatives (no ROS import).

A network maps a batch of *inputs* to 8 Q-values; a :class:`Featurizer` makes the inputs out
of grid states of one arena (``rows * cols * bits`` features). For the paper's MLP and the
other networks over the whole state, the inputs are the state itself (:class:`WholeState`);
for ``ego_window`` they are a fixed-size window of the grid centred on the agent
(:class:`AgentWindow`), the same size for every arena, so one trained network serves every
arena: only the featurizer is built for the arena at hand. The replay buffer keeps inputs,
so a learner can mix arenas of several sizes.

The convolutional net reads the state as a picture with 3 channels (agent, goal, obstacle),
computes Q-values for every cell with a fully convolutional trunk, and returns those of the
agent's cell: the same obstacle pattern around the agent gets the same values wherever it is.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gridnav_core.gridworld import GridSpec
from gridnav_core.onboard import OnboardLayout

from .presets import NetworkSpec


class MLPQNet(nn.Module):
    """Section III.C: input, hidden layers with ReLU (and dropout), linear output."""

    def __init__(self, n_inputs: int, hidden: list[int], n_actions: int, dropout: float = 0.0,
                 dueling: bool = False, move_costs: torch.Tensor | None = None):
        super().__init__()
        # With move_costs, Q(s, a) = F(s, a) - cost(a): each move's own length (eq. 6: 1 or 1.41)
        # is known, not learned, and the network learns only what follows the move. Two moves
        # with the same future (a straight and a diagonal finish) then differ by their cost at
        # once, instead of by a 0.41 the net must resolve against values of 25.
        self.register_buffer("move_costs", move_costs if move_costs is not None else torch.zeros(n_actions),
                             persistent=False)
        layers: list[nn.Module] = []
        width = n_inputs
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            if dropout > 0:
                layers.append(nn.Dropout(dropout))
            width = h
        self.trunk = nn.Sequential(*layers)
        self.dueling = dueling
        self.head = nn.Linear(width, n_actions)
        self.value = nn.Linear(width, 1) if dueling else None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        z = self.trunk(obs)
        q = self.head(z)
        if self.dueling:
            q = self.value(z) + q - q.mean(dim=1, keepdim=True)
        return q - self.move_costs


class GridConvQNet(nn.Module):
    """A fully convolutional Q-map over the grid, read out at the agent's cell.

    Two constant planes are appended to the 3 bit planes: ones (so the zero
    padding marks the arena's border) and the row index scaled to [0, 1] (how
    far the goal line is).
    """

    def __init__(self, spec: GridSpec, channels: int = 32, layers: int = 5, kernel: int = 3):
        super().__init__()
        rows, cols, n_actions = spec.rows, spec.cols, spec.n_actions
        self.rows, self.cols = rows, cols
        self.bits, self.agent_bit = spec.bits_per_cell, spec.agent_bit
        coords = torch.stack([torch.ones(rows, cols),
                              torch.arange(rows, dtype=torch.float32)[:, None].expand(rows, cols) / max(rows - 1, 1)])
        self.register_buffer("coords", coords, persistent=False)
        convs: list[nn.Module] = []
        width = self.bits + 2
        for _ in range(layers):
            convs += [nn.Conv2d(width, channels, kernel, padding=kernel // 2), nn.ReLU()]
            width = channels
        self.trunk = nn.Sequential(*convs)
        self.head = nn.Conv2d(width, n_actions, 1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        n = obs.shape[0]
        grid = obs.view(n, self.rows, self.cols, self.bits).permute(0, 3, 1, 2)
        x = torch.cat([grid, self.coords.expand(n, -1, -1, -1)], dim=1)
        qmap = self.head(self.trunk(x)).flatten(2)                       # (n, actions, cells)
        agent_cell = grid[:, self.agent_bit].flatten(1).argmax(dim=1)    # (n,)
        return qmap.gather(2, agent_cell.view(n, 1, 1).expand(n, qmap.shape[1], 1)).squeeze(2)


class EgoMLPQNet(nn.Module):
    """An MLP over the grid re-centred on the agent (the same 240 bits, seen from the robot).

    The obstacle and goal planes, plus a plane of ones marking the arena, are
    shifted so the agent sits at the centre of a (2*rows-1) x (2*cols-1)
    window; cells outside the arena read 0. Nothing is lost (the ones plane
    still tells where the agent is), but an obstacle one cell ahead is the
    same input wherever the agent stands, so what is learned in one place
    holds everywhere. Optionally dueling heads (Wang et al. 2016).
    """

    def __init__(self, spec: GridSpec, hidden: list[int], dueling: bool = True):
        super().__init__()
        rows, cols, n_actions = spec.rows, spec.cols, spec.n_actions
        self.rows, self.cols = rows, cols
        self.bits = spec.bits_per_cell
        self.agent_bit, self.goal_bit, self.obstacle_bit = spec.agent_bit, spec.goal_bit, spec.obstacle_bit
        self.win_r, self.win_c = 2 * rows - 1, 2 * cols - 1
        # Window cell (i, j) of an agent at (r, c) is padded-grid cell (r + i, c + j),
        # the padded grid having rows - 1 and cols - 1 zero cells on each side.
        self.pad_c = cols + 2 * (cols - 1)
        self.register_buffer("window", (torch.arange(self.win_r)[:, None] * self.pad_c + torch.arange(self.win_c)).flatten(),
                             persistent=False)
        self.mlp = MLPQNet(3 * self.win_r * self.win_c, hidden, n_actions, dueling=dueling)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.agent_view(obs).flatten(1))

    def agent_view(self, obs: torch.Tensor) -> torch.Tensor:
        """(N, 3, 2*rows-1, 2*cols-1): obstacle, goal and arena planes centred on the agent."""
        n, R, C = obs.shape[0], self.rows, self.cols
        grid = obs.view(n, R, C, self.bits)
        planes = torch.stack([grid[..., self.obstacle_bit], grid[..., self.goal_bit], torch.ones_like(grid[..., 0])],
                             dim=1)
        padded = nn.functional.pad(planes, (C - 1, C - 1, R - 1, R - 1)).flatten(2)   # (n, 3, padded cells)
        agent = grid[..., self.agent_bit].flatten(1).argmax(dim=1)
        r, c = agent // C, agent % C
        index = (r * self.pad_c + c)[:, None] + self.window[None, :]
        return padded.gather(2, index[:, None, :].expand(n, 3, -1)).view(n, 3, self.win_r, self.win_c)


class Featurizer(nn.Module):
    """Grid states of one arena in, a network's inputs out (no parameters)."""

    n_inputs: int

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError


class WholeState(Featurizer):
    """The state itself: for networks built for one arena's size."""

    def __init__(self, spec: GridSpec):
        super().__init__()
        self.n_inputs = spec.n_features

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return obs

    def numpy(self, obs: np.ndarray) -> np.ndarray:
        return obs


class AgentWindow(Featurizer):
    """A ``win_rows`` x ``win_cols`` window of the grid on the agent, whatever the arena: centred,
    or ``rows_behind`` rows south of it and the rest ahead.

    Three planes: obstacles, the goal line, and ones where the window lies inside the arena
    (cells outside it read 0 in all three: the wall). An obstacle one cell ahead is the same
    input wherever the agent stands and however big the arena is; beyond the window the arena
    is unseen, so a big arena's far end is learned as "goal not in view yet".

    With ``unseen`` it reads the on-board state (:mod:`gridnav_core.onboard`, 4 bits per cell)
    and adds a fourth plane: ones where a cell inside the arena has not been observed yet
    (0 beyond the arena: the wall is known). The obstacle plane then holds the obstacles seen.
    """

    def __init__(self, spec: GridSpec, win_rows: int, win_cols: int, rows_behind: int = -1, unseen: bool = False):
        super().__init__()
        self.rows, self.cols, self.bits = spec.rows, spec.cols, spec.bits_per_cell
        self.goal_bit, self.obstacle_bit, self.agent_bit = spec.goal_bit, spec.obstacle_bit, spec.agent_bit
        self.unseen_bit = None
        if unseen:
            layout = OnboardLayout(spec)
            self.bits, self.unseen_bit = layout.bits_per_cell, layout.unseen_bit
        self.planes = 3 if self.unseen_bit is None else 4
        self.n_features = self.bits * spec.n_cells   # the state's length it takes
        self.win_rows, self.win_cols = win_rows, win_cols
        # The goal is always north: a window may look further ahead than behind.
        self.behind = win_rows // 2 if rows_behind < 0 else rows_behind
        self.ahead = win_rows - 1 - self.behind
        self.half_c = win_cols // 2
        self.n_inputs = self.planes * win_rows * win_cols
        # The grid padded by the window's reach on every side; window cell (i, j) of an agent
        # at (r, c) is padded cell (r + i, c + j).
        self.pad_cols = self.cols + 2 * self.half_c
        window = torch.arange(win_rows)[:, None] * self.pad_cols + torch.arange(win_cols)
        self.register_buffer("window", window.flatten(), persistent=False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        n, R, C = obs.shape[0], self.rows, self.cols
        grid = obs.view(n, R, C, self.bits)
        planes = [grid[..., self.obstacle_bit], grid[..., self.goal_bit], torch.ones_like(grid[..., 0])]
        if self.unseen_bit is not None:
            planes.append(grid[..., self.unseen_bit])
        planes = torch.stack(planes, dim=1)
        padded = nn.functional.pad(planes, (self.half_c, self.half_c, self.ahead, self.behind)).flatten(2)
        agent = grid[..., self.agent_bit].flatten(1).argmax(dim=1)
        index = ((agent // C) * self.pad_cols + agent % C)[:, None] + self.window[None, :]
        return padded.gather(2, index[:, None, :].expand(n, self.planes, -1)).flatten(1)

    def numpy(self, obs: np.ndarray) -> np.ndarray:
        """:meth:`forward` in NumPy, for :class:`NumpyForward`."""
        n, R, C = obs.shape[0], self.rows, self.cols
        grid = obs.reshape(n, R, C, self.bits)
        k = self.planes
        padded = np.zeros((n, k, self.ahead + R + self.behind, self.pad_cols), dtype=np.float32)
        inside = padded[:, :, self.ahead:self.ahead + R, self.half_c:self.half_c + C]
        inside[:, 0], inside[:, 1], inside[:, 2] = grid[..., self.obstacle_bit], grid[..., self.goal_bit], 1.0
        if self.unseen_bit is not None:
            inside[:, 3] = grid[..., self.unseen_bit]
        agent = grid[..., self.agent_bit].reshape(n, -1).argmax(axis=1)
        index = ((agent // C) * self.pad_cols + agent % C)[:, None] + self.window.numpy()[None, :]
        flat = padded.reshape(n, k, -1)
        return flat[np.arange(n)[:, None, None], np.arange(k)[None, :, None], index[:, None, :]].reshape(n, -1)


def build_featurizer(net: NetworkSpec, spec: GridSpec) -> Featurizer:
    """What turns ``spec``'s grid states into the inputs of a :class:`NetworkSpec`'s network."""
    if net.type in ("ego_window", "onboard_window"):
        return AgentWindow(spec, *net.window, rows_behind=net.rows_behind, unseen=net.type == "onboard_window")
    return WholeState(spec)


def build_network(net: NetworkSpec, spec: GridSpec) -> nn.Module:
    """A Q-network of a preset's :class:`NetworkSpec` for the arena of ``spec`` (its inputs:
    :func:`build_featurizer`'s)."""
    if net.type == "mlp":
        return MLPQNet(spec.n_features, list(net.hidden), spec.n_actions, net.dropout, net.dueling)
    if net.type == "ego_mlp":
        return EgoMLPQNet(spec, list(net.hidden), net.dueling)
    if net.type == "grid_conv":
        return GridConvQNet(spec, net.channels, net.layers, net.kernel)
    if net.type in ("ego_window", "onboard_window"):
        costs = torch.tensor(spec.move_costs, dtype=torch.float32) if net.known_costs else None
        planes = 4 if net.type == "onboard_window" else 3
        return MLPQNet(planes * net.window[0] * net.window[1], list(net.hidden), spec.n_actions, dueling=net.dueling,
                       move_costs=costs)
    raise ValueError(f"unknown network type {net.type!r}; expected mlp, ego_mlp, grid_conv, ego_window or "
                     "onboard_window")


def describe(net: NetworkSpec, spec: GridSpec) -> str:
    """A short human-readable shape, e.g. ``mlp 240-164-150-8``."""
    if net.type == "mlp":
        return "mlp " + "-".join(str(w) for w in [spec.n_features, *net.hidden, spec.n_actions])
    if net.type == "ego_mlp":
        return ("ego_mlp " + "-".join(str(w) for w in [spec.n_features, *net.hidden, spec.n_actions])
                + " (agent-centred view)")
    if net.type in ("ego_window", "onboard_window"):
        rows, cols = net.window
        planes = 4 if net.type == "onboard_window" else 3
        return (f"{net.type} " + "-".join(str(w) for w in [planes * rows * cols, *net.hidden, spec.n_actions])
                + f" ({rows}x{cols} window on the agent, "
                + (f"{net.rows_behind} rows behind it, " if net.rows_behind >= 0 else "centred, ") + "any arena"
                + (", on-board state" if planes == 4 else "") + ")")
    return f"grid_conv {net.layers}x{net.channels}ch -> {spec.n_actions} at the agent's cell"


class NumpyForward:
    """The forward pass of an :class:`MLPQNet` and its featurizer in NumPy, for a few states at a time.

    The robot's loop asks for one state's Q-values per move. In a process shared with other
    nodes (a composed container), torch's pass took 4-8 ms per layer on 1 decision in 8, most
    likely in getting the GIL back after each operation (torch lets go of it around each);
    the NumPy pass keeps the GIL, had no such outlier in the same benchmark (at most 0.3 ms;
    docs/bench/loop_latency.md), and takes a tenth of torch's time for a single state. The
    arrays are views of the network's parameters, so weights copied into the network in place
    are seen at once. :meth:`of` gives None for what it does not cover (convolutional and
    ego_mlp networks, a GPU, a network in training mode).
    """

    def __init__(self, layers, value, move_costs, featurize):
        self.layers, self.value, self.move_costs, self.featurize = layers, value, move_costs, featurize

    @classmethod
    def of(cls, net: nn.Module, featurizer: "Featurizer") -> "NumpyForward | None":
        if not isinstance(net, MLPQNet) or net.training or not isinstance(featurizer, (WholeState, AgentWindow)):
            return None
        linears = [m for m in net.trunk if isinstance(m, nn.Linear)] + [net.head]
        if any(p.device.type != "cpu" or p.dtype != torch.float32 for p in net.parameters()):
            return None
        if any(not isinstance(m, (nn.Linear, nn.ReLU, nn.Dropout)) for m in net.trunk):
            return None

        def arrays(m: nn.Linear):
            return m.weight.detach().numpy().T, m.bias.detach().numpy()
        value = arrays(net.value) if net.dueling else None
        return cls([arrays(m) for m in linears], value, net.move_costs.detach().numpy(), featurizer.numpy)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = self.featurize(obs)
        *trunk, (w_head, b_head) = self.layers
        for w, b in trunk:
            x = x @ w + b
            np.maximum(x, 0.0, out=x)
        q = x @ w_head + b_head
        if self.value is not None:
            w_value, b_value = self.value
            q = (x @ w_value + b_value) + q - q.mean(axis=1, keepdims=True)
        return q - self.move_costs
