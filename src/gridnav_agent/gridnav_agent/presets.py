"""Learner presets: the learning algorithm's numbers, typed and checked once (``config/agent.yaml``).

No ROS, no torch. :func:`load_preset` reads a preset of ``config/agent.yaml``
into a :class:`Preset`; every module that learns (the trainer, the agent
node's online learner, the quickstart) takes its numbers from that object,
never from the YAML mapping. An unknown, missing or mistyped key is refused
with a :class:`~gridnav_core.config.ConfigError` that names it.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, fields
from typing import Any, Mapping

from gridnav_core import config
from gridnav_core.gridworld import DIAGONAL_RULES

PRESETS_FILE = "agent.yaml"
NETWORK_TYPES = ("mlp", "ego_mlp", "grid_conv", "ego_window", "onboard_window")
OPTIMIZERS = ("rmsprop", "adam")
LOSSES = ("mse", "huber")


@dataclass(frozen=True)
class NetworkSpec:
    """The Q-network's shape (``gridnav_agent.networks.build_network`` builds it)."""

    #: mlp (the paper's), ego_mlp (agent-centred view), grid_conv, ego_window, onboard_window (an
    #: ego_window over the on-board state: a fourth plane, unseen; gridnav_core.onboard)
    type: str
    hidden: tuple[int, ...] = ()       #: mlp, ego_mlp, ego_window: widths of the hidden layers
    dropout: float = 0.0               #: mlp: dropout after each hidden layer
    dueling: bool = False              #: mlp, ego_mlp: dueling value and advantage heads
    channels: int = 0                  #: grid_conv: channels per layer
    layers: int = 0                    #: grid_conv: convolution layers
    kernel: int = 3                    #: grid_conv: kernel size
    window: tuple[int, int] = (0, 0)   #: ego_window: rows and columns of the window on the agent (columns odd)
    rows_behind: int = -1              #: ego_window: window rows south of the agent (-1: centred, rows odd)
    known_costs: bool = False          #: ego_window: Q = learned - each move's own length (known, not learned)

    # The keys each type takes, in the YAML and in a checkpoint's metadata.
    KEYS = {"mlp": ("hidden", "dropout", "dueling"), "ego_mlp": ("hidden", "dueling"),
            "grid_conv": ("channels", "layers", "kernel"),
            "ego_window": ("window", "rows_behind", "hidden", "dueling", "known_costs"),
            "onboard_window": ("window", "rows_behind", "hidden", "dueling", "known_costs")}

    @property
    def any_arena(self) -> bool:
        """Its weights serve an arena of any size (only the featurizer depends on it)."""
        return self.type in ("ego_window", "onboard_window")

    @property
    def state(self) -> str:
        """The state layout it reads (gridnav_core.onboard.STATE_LAYOUTS): overhead (3 bits per cell) or
        onboard (4: the overhead bits of what was seen, and unseen)."""
        return "onboard" if self.type == "onboard_window" else "overhead"

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str = "network") -> "NetworkSpec":
        if not isinstance(data, Mapping) or data.get("type") not in NETWORK_TYPES:
            raise config.ConfigError(f"{where}: type must be one of {', '.join(NETWORK_TYPES)}, "
                                     f"got {data.get('type') if isinstance(data, Mapping) else data!r}")
        kind = data["type"]
        unknown = sorted(set(data) - {"type", *cls.KEYS[kind]})
        if unknown:
            raise config.ConfigError(f"{where}: a {kind} network has no {', '.join(unknown)}; "
                                     f"it takes {', '.join(cls.KEYS[kind])}")
        defaults = {"ego_mlp": {"dueling": True}, "ego_window": {"dueling": True},
                    "onboard_window": {"dueling": True}}.get(kind, {})
        values = {**defaults, **{k: v for k, v in data.items() if k != "type"}}
        try:
            spec = cls(type=kind, hidden=tuple(int(h) for h in values.get("hidden", ())),
                       dropout=float(values.get("dropout", 0.0)), dueling=_bool(values.get("dueling", False), where),
                       channels=int(values.get("channels", 0)), layers=int(values.get("layers", 0)),
                       kernel=int(values.get("kernel", 3)),
                       window=tuple(int(v) for v in values.get("window", (0, 0))),
                       rows_behind=int(values.get("rows_behind", -1)),
                       known_costs=_bool(values.get("known_costs", False), where))
        except (TypeError, ValueError) as exc:
            raise config.ConfigError(f"{where}: {exc}") from None
        spec.validate(where)
        return spec

    def validate(self, where: str = "network") -> None:
        if self.type in ("mlp", "ego_mlp") and (not self.hidden or min(self.hidden) < 1):
            raise config.ConfigError(f"{where}: hidden must list positive layer widths, got {list(self.hidden)}")
        if not 0.0 <= self.dropout < 1.0:
            raise config.ConfigError(f"{where}: dropout must be in [0, 1), got {self.dropout}")
        if self.type == "grid_conv" and (self.channels < 1 or self.layers < 1 or self.kernel < 1 or self.kernel % 2 == 0):
            raise config.ConfigError(f"{where}: grid_conv needs channels >= 1, layers >= 1 and an odd kernel")
        if self.type in ("ego_window", "onboard_window"):
            if len(self.window) != 2 or min(self.window) < 1 or max(self.window) > 99 or self.window[1] % 2 == 0:
                raise config.ConfigError(f"{where}: {self.type} needs window: [rows, cols] of 1..99, cols odd, "
                                         f"got {list(self.window)}")
            if self.rows_behind == -1 and self.window[0] % 2 == 0:
                raise config.ConfigError(f"{where}: a centred window needs an odd number of rows, got "
                                         f"{self.window[0]} (or set rows_behind)")
            if not -1 <= self.rows_behind < self.window[0]:
                raise config.ConfigError(f"{where}: rows_behind must be -1 (centred) or 0..{self.window[0] - 1}, "
                                         f"got {self.rows_behind}")

    def to_dict(self) -> dict[str, Any]:
        """The YAML form: the type and the keys it takes."""
        out: dict[str, Any] = {"type": self.type}
        for key in self.KEYS[self.type]:
            value = getattr(self, key)
            out[key] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class Epsilon:
    """ε-greedy exploration, linear in training episodes."""

    start: float                       #: ε at the first episode
    end: float                         #: ε from the end of the decay on
    decay_fraction: float = 0.0        #: share of the episode budget over which ε falls (the paper's way) ...
    decay_episodes: int = 0            #: ... or this many episodes, whatever the budget (one of the two)

    def decay_over(self, budget: int) -> float:
        """Episodes over which ε falls, for a training budget of ``budget`` episodes."""
        return float(self.decay_episodes) if self.decay_episodes else self.decay_fraction * budget


def _later_updates(value, where: str) -> tuple[int, float]:
    if value is None:
        return (0, -1.0)
    if not isinstance(value, Mapping) or set(value) != {"after_episodes", "updates_per_step"}:
        raise config.ConfigError(f"{where}: later_updates takes after_episodes and updates_per_step, got {value!r}")
    return (_int(value["after_episodes"], where), float(value["updates_per_step"]))


@dataclass(frozen=True)
class Preset:
    """One learner preset of ``config/agent.yaml`` (``paper`` or ``fast``), in the spirit of CleanRL's ``Args``."""

    name: str
    network: NetworkSpec               #: the Q-network
    optimizer: str                     #: rmsprop | adam
    loss: str                          #: mse | huber
    double: bool                       #: Double DQN: the online network picks a*, the target values it
    lr: float                          #: learning rate
    gamma: float                       #: discount of eq. 4
    target_update: int                 #: gradient steps between target-network syncs; 0: no target network
    batch_size: int                    #: transitions per gradient step (Algorithm 1, line 9)
    buffer_size: int                   #: replay capacity in transitions
    learning_starts: int               #: transitions stored before the first gradient step
    n_envs: int                        #: games played side by side in the batched simulator
    updates_per_step: float            #: gradient steps per transition collected
    grad_clip: float                   #: maximum gradient norm; 0: none
    epsilon: Epsilon                   #: exploration
    charge_goal_move: bool = False     #: the learner also charges the goal move its length (tie-break to shortest)
    fused_adam: bool = False           #: torch's fused Adam step (same maths, one kernel)
    target_tau: float = 0.0            #: > 0: Polyak-averaged target network (replaces the sync every target_update)
    mirror: bool = False               #: also learn each transition mirrored left to right (the world's symmetry)
    all_actions: bool = False          #: learn all 8 moves of each visited state, from the simulator's rules (its model)
    #: a move's discount is γ to the power of its length (1 or 1.41) instead of γ per move: a diagonal
    #: takes 1.41 times as long, so the discounted return falls with the path's length, not its moves
    discount_by_length: bool = False
    #: the trainer's policy (tested, saved) is its Polyak-averaged target network, not the online one
    policy_from_target: bool = False
    #: (episodes, gradient steps per transition): from that many training episodes on, learn at
    #: that rate instead (a policy that is already good needs fewer updates); (0, -1): never
    later_updates: tuple[int, float] = (0, -1.0)
    #: the grid world's rule for a diagonal beside an obstacle that this preset trains and tests
    #: with (pass | collide); "" = config/gridnav.yaml's
    diagonal_past_obstacle: str = ""
    #: train in the batched grid world with moves that end as the physical robot's do with this
    #: bridge (a bridge of config/robot_moves.yaml: gridnav_sim.robot_moves); "" = the grid world's moves
    robot_moves: str = ""
    #: with robot_moves: the share of the training games that move so (the others: the grid world's moves)
    robot_moves_share: float = 1.0

    @classmethod
    def from_mapping(cls, name: str, data: Mapping[str, Any]) -> "Preset":
        where = f"{PRESETS_FILE} preset {name!r}"
        if not isinstance(data, Mapping):
            raise config.ConfigError(f"{where} must be a mapping")
        names = {f.name for f in fields(cls)} - {"name"}
        required = {f.name for f in fields(cls) if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING} - {"name"}
        unknown, missing = sorted(set(data) - names), sorted(required - set(data))
        if unknown or missing:
            raise config.ConfigError(f"{where}: unknown keys {unknown}, missing keys {missing}")
        try:
            eps = data["epsilon"]
            preset = cls(
                name=name, network=NetworkSpec.from_mapping(data["network"], f"{where}, network"),
                optimizer=str(data["optimizer"]), loss=str(data["loss"]), double=_bool(data["double"], where),
                lr=float(data["lr"]), gamma=float(data["gamma"]), target_update=_int(data["target_update"], where),
                batch_size=_int(data["batch_size"], where), buffer_size=_int(data["buffer_size"], where),
                learning_starts=_int(data["learning_starts"], where), n_envs=_int(data["n_envs"], where),
                updates_per_step=float(data["updates_per_step"]), grad_clip=float(data["grad_clip"]),
                epsilon=Epsilon(float(eps["start"]), float(eps["end"]), float(eps.get("decay_fraction", 0.0)),
                                _int(eps.get("decay_episodes", 0), where)),
                charge_goal_move=_bool(data.get("charge_goal_move", False), where),
                fused_adam=_bool(data.get("fused_adam", False), where),
                target_tau=float(data.get("target_tau", 0.0)),
                mirror=_bool(data.get("mirror", False), where),
                all_actions=_bool(data.get("all_actions", False), where),
                discount_by_length=_bool(data.get("discount_by_length", False), where),
                policy_from_target=_bool(data.get("policy_from_target", False), where),
                later_updates=_later_updates(data.get("later_updates"), where),
                diagonal_past_obstacle=_text(data.get("diagonal_past_obstacle", ""), where),
                robot_moves=_text(data.get("robot_moves", ""), where),
                robot_moves_share=float(data.get("robot_moves_share", 1.0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise config.ConfigError(f"{where}: bad or missing {exc}") from None
        preset.validate()
        return preset

    def validate(self) -> None:
        where = f"{PRESETS_FILE} preset {self.name!r}"
        checks = [
            (self.optimizer in OPTIMIZERS, f"optimizer must be one of {', '.join(OPTIMIZERS)}, got {self.optimizer!r}"),
            (self.loss in LOSSES, f"loss must be one of {', '.join(LOSSES)}, got {self.loss!r}"),
            (self.lr > 0, f"lr must be positive, got {self.lr}"),
            (0 <= self.gamma <= 1, f"gamma must be in [0, 1], got {self.gamma}"),
            (self.target_update >= 0, f"target_update must be 0 or more, got {self.target_update}"),
            (self.batch_size >= 1, f"batch_size must be at least 1, got {self.batch_size}"),
            (self.buffer_size >= self.batch_size, f"buffer_size must hold a batch, got {self.buffer_size}"),
            (self.learning_starts >= 0, f"learning_starts must be 0 or more, got {self.learning_starts}"),
            (self.n_envs >= 1, f"n_envs must be at least 1, got {self.n_envs}"),
            (self.updates_per_step >= 0, f"updates_per_step must be 0 or more, got {self.updates_per_step}"),
            (self.grad_clip >= 0, f"grad_clip must be 0 or more, got {self.grad_clip}"),
            (self.later_updates[0] >= 0 and (self.later_updates[1] >= 0 or self.later_updates == (0, -1.0)),
             f"later_updates needs after_episodes and updates_per_step of 0 or more, got {self.later_updates}"),
            (0 <= self.target_tau <= 1, f"target_tau must be in [0, 1], got {self.target_tau}"),
            (0 < self.robot_moves_share <= 1, f"robot_moves_share must be in (0, 1], got {self.robot_moves_share}"),
            (self.diagonal_past_obstacle in ("", *DIAGONAL_RULES),
             f"diagonal_past_obstacle must be one of {', '.join(DIAGONAL_RULES)} (or left out), got "
             f"{self.diagonal_past_obstacle!r}"),
            (0 <= self.epsilon.end <= self.epsilon.start <= 1, f"epsilon needs 0 <= end <= start <= 1, got {self.epsilon}"),
            (0 <= self.epsilon.decay_fraction <= 1, f"epsilon decay_fraction must be in [0, 1], got "
                                                    f"{self.epsilon.decay_fraction}"),
            (self.epsilon.decay_episodes >= 0 and (self.epsilon.decay_fraction > 0) != (self.epsilon.decay_episodes > 0),
             "epsilon needs one of decay_fraction (of the budget) or decay_episodes"),
        ]
        for ok, message in checks:
            if not ok:
                raise config.ConfigError(f"{where}: {message}")

    def replace(self, **changes) -> "Preset":
        """A copy with some numbers changed (checked again)."""
        preset = dataclasses.replace(self, **changes)
        preset.validate()
        return preset

    def config_dict(self) -> dict[str, Any]:
        """Everything but the network, in the YAML form (a checkpoint's ``config`` metadata)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("name", "network")}
        out["epsilon"] = {k: v for k, v in dataclasses.asdict(self.epsilon).items() if v or k in ("start", "end")}
        after, rate = out.pop("later_updates")
        if rate >= 0:
            out["later_updates"] = {"after_episodes": after, "updates_per_step": rate}
        for key in ("diagonal_past_obstacle", "robot_moves"):
            if not out[key]:
                del out[key]
        if out["robot_moves_share"] == 1.0 or not self.robot_moves:
            del out["robot_moves_share"]
        return out

    def updates_per_step_at(self, episodes: int) -> float:
        """Gradient steps per transition once ``episodes`` training episodes are behind."""
        after, rate = self.later_updates
        return rate if rate >= 0 and episodes >= after else self.updates_per_step


def preset_names() -> list[str]:
    return list(_presets())


def load_preset(name: str) -> Preset:
    """The preset ``name`` of ``config/agent.yaml``; ValueError (a ConfigError) for an unknown name."""
    return Preset.from_mapping(name, preset_mapping(name))


def preset_mapping(name: str) -> dict[str, Any]:
    """A private copy of the preset's YAML mapping (for tools that try variants of it)."""
    presets = _presets()
    if name not in presets:
        raise config.ConfigError(f"unknown preset {name!r}; expected one of {', '.join(presets)}")
    return copy.deepcopy(presets[name])


def from_checkpoint(metadata: Mapping[str, Any]) -> Preset:
    """The preset a checkpoint was trained with (its ``network`` and ``config`` metadata)."""
    return Preset.from_mapping(str(metadata.get("preset", "checkpoint")),
                               {**metadata.get("config", {}), "network": metadata.get("network")})


def _presets() -> dict[str, Any]:
    presets = config.load(PRESETS_FILE).get("presets")
    if not isinstance(presets, dict) or not presets:
        raise config.ConfigError(f"{PRESETS_FILE} must hold a 'presets' mapping")
    return presets


def _int(value, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise config.ConfigError(f"{where}: expected an integer, got {value!r}")
    return value


def _text(value, where: str) -> str:
    if not isinstance(value, str):
        raise config.ConfigError(f"{where}: expected a string, got {value!r}")
    return value


def _bool(value, where: str) -> bool:
    if not isinstance(value, bool):
        raise config.ConfigError(f"{where}: expected true or false, got {value!r}")
    return value
