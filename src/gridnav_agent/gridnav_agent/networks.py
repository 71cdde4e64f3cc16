"""Q-networks: the paper's MLP and a convolutional alternative (no ROS import).

Both map a batch of 240-feature grid states to 8 Q-values. The convolutional
net reads the state as an 8x10 picture with 3 channels (agent, goal,
obstacle), computes Q-values for every cell with a fully convolutional trunk,
and returns those of the agent's cell: the same obstacle pattern around the
agent gets the same values wherever it is, so what is learned in one place
holds in all others.
"""

from __future__ import annotations

import torch
from torch import nn

from gridnav_core.gridworld import GridSpec

from .presets import NetworkSpec


class MLPQNet(nn.Module):
    """Section III.C: input, hidden layers with ReLU (and dropout), linear output."""

    def __init__(self, n_inputs: int, hidden: list[int], n_actions: int, dropout: float = 0.0,
                 dueling: bool = False):
        super().__init__()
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
        return q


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


def build_network(net: NetworkSpec, spec: GridSpec) -> nn.Module:
    """A Q-network of a preset's :class:`NetworkSpec` for the arena of ``spec``."""
    if net.type == "mlp":
        return MLPQNet(spec.n_features, list(net.hidden), spec.n_actions, net.dropout, net.dueling)
    if net.type == "ego_mlp":
        return EgoMLPQNet(spec, list(net.hidden), net.dueling)
    if net.type == "grid_conv":
        return GridConvQNet(spec, net.channels, net.layers, net.kernel)
    raise ValueError(f"unknown network type {net.type!r}; expected mlp, ego_mlp or grid_conv")


def describe(net: NetworkSpec, spec: GridSpec) -> str:
    """A short human-readable shape, e.g. ``mlp 240-164-150-8``."""
    if net.type == "mlp":
        return "mlp " + "-".join(str(w) for w in [spec.n_features, *net.hidden, spec.n_actions])
    if net.type == "ego_mlp":
        return ("ego_mlp " + "-".join(str(w) for w in [spec.n_features, *net.hidden, spec.n_actions])
                + " (agent-centred view)")
    return f"grid_conv {net.layers}x{net.channels}ch -> {spec.n_actions} at the agent's cell"
