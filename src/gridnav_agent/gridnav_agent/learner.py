"""ε-greedy Q-learning with a neural network (section II, eq. 4, Algorithm 1).

The TD target is the network form of eq. 4: r + γ max_a Q(s', a) where the
episode goes on, r where it ended. With a target network, Q(s', ·) comes
from a periodically synced copy; with Double DQN the online network picks
the action and the target network values it. With ``discount_by_length`` the
γ of a move is γ^length (a semi-MDP in which a diagonal takes 1.41 times as
long): with one γ per move, the goal's +25 is discounted once per move, so a
path of fewer moves beats a shorter one with more.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from gridnav_core.gridworld import GridSpec

from .presets import Preset
from .replay import Batch


def linear_schedule(start: float, end: float, duration: float, t: float) -> float:
    """Linear interpolation from ``start`` to ``end`` over ``duration``, then ``end``."""
    if duration <= 0:
        return end
    return start + (end - start) * min(1.0, max(0.0, t / duration))


@torch.no_grad()
def td_target(batch: Batch, gamma: "float | torch.Tensor", online: nn.Module, target: nn.Module,
              double: bool) -> torch.Tensor:
    """r + γ (1 - terminal) Q_target(s', a*), a* = argmax of the online (double) or target net.

    ``gamma`` is one number, or a tensor of one per action (each move's own discount)."""
    next_q = target(batch.next_obs)
    if double:
        best = online(batch.next_obs).argmax(dim=1, keepdim=True)
        next_value = next_q.gather(1, best).squeeze(1)
    else:
        next_value = next_q.max(dim=1).values
    if isinstance(gamma, torch.Tensor):
        gamma = gamma[batch.actions]
    return batch.rewards + gamma * (1.0 - batch.terminal) * next_value


@dataclass
class LearnerSettings:
    gamma: float
    lr: float
    optimizer: str          # rmsprop | adam
    loss: str               # mse | huber
    double: bool
    target_update: int      # gradient steps between target syncs; 0 = no target network
    grad_clip: float        # max gradient norm; 0 = none
    fused_adam: bool = False
    target_tau: float = 0.0  # > 0: the target follows the online net by this share every update (Polyak)
    move_gammas: tuple[float, ...] | None = None   # one discount per action instead of gamma (discount_by_length)

    @classmethod
    def from_preset(cls, preset: Preset, lr: float | None = None) -> "LearnerSettings":
        """The preset's learning numbers; ``lr`` (if given and not 0) replaces its learning rate."""
        # Move lengths are the rewards' (config/gridnav.yaml), the same in every arena.
        gammas = (tuple(float(preset.gamma ** c) for c in GridSpec.from_config().move_costs)
                  if preset.discount_by_length else None)
        return cls(gamma=preset.gamma, lr=lr or preset.lr, optimizer=preset.optimizer, loss=preset.loss,
                   double=preset.double, target_update=preset.target_update, grad_clip=preset.grad_clip,
                   fused_adam=preset.fused_adam, target_tau=preset.target_tau, move_gammas=gammas)


class DQNLearner:
    """Owns the online and target networks and their optimiser."""

    def __init__(self, net: nn.Module, settings: LearnerSettings, device: str = "cpu"):
        self.device = torch.device(device)
        self.settings = settings
        self.online = net.to(self.device)
        self.target = copy.deepcopy(net).to(self.device) if settings.target_update > 0 else self.online
        self.target.eval()
        params = self.online.parameters()
        if settings.optimizer == "rmsprop":
            self.optimizer = torch.optim.RMSprop(params, lr=settings.lr)
        elif settings.optimizer == "adam":
            # fused: one kernel for the whole step, the same maths (measured cheaper on a CPU here)
            fused = settings.fused_adam and self.device.type in ("cpu", "cuda")
            self.optimizer = torch.optim.Adam(params, lr=settings.lr, fused=fused or None)
        else:
            raise ValueError(f"unknown optimizer {settings.optimizer!r}; expected rmsprop or adam")
        if settings.loss not in ("mse", "huber"):
            raise ValueError(f"unknown loss {settings.loss!r}; expected mse or huber")
        self.loss_fn = nn.MSELoss() if settings.loss == "mse" else nn.SmoothL1Loss()
        self.updates = 0
        self._gamma = (settings.gamma if settings.move_gammas is None
                       else torch.tensor(settings.move_gammas, dtype=torch.float32, device=self.device))

    @torch.no_grad()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values of a (N, features) batch, with dropout off."""
        self.online.eval()
        return self.online(torch.as_tensor(obs, dtype=torch.float32, device=self.device)).cpu().numpy()

    @torch.no_grad()
    def greedy(self, obs: np.ndarray) -> np.ndarray:
        """Greedy actions for a (N, features) batch, with dropout off."""
        self.online.eval()
        q = self.online(torch.as_tensor(obs, dtype=torch.float32, device=self.device))
        return q.argmax(dim=1).cpu().numpy()

    def update(self, batch: Batch) -> float:
        """One gradient step on a batch; returns the loss."""
        s = self.settings
        self.online.eval()  # the target is computed without dropout
        target = td_target(batch, self._gamma, self.online, self.target, s.double)
        self.online.train()
        q = self.online(batch.obs).gather(1, batch.actions.unsqueeze(1)).squeeze(1)
        loss = self.loss_fn(q, target)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if s.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.online.parameters(), s.grad_clip)
        self.optimizer.step()
        self.updates += 1
        if s.target_tau > 0 and self.target is not self.online:
            with torch.no_grad():   # a slowly following target: smoother than a sync every N steps
                for t, o in zip(self.target.parameters(), self.online.parameters()):
                    t.lerp_(o, s.target_tau)
        elif s.target_update > 0 and self.updates % s.target_update == 0:
            self.target.load_state_dict(self.online.state_dict())
        return float(loss.detach())
