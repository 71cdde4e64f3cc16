"""A fleet's learning, without ROS: one learner for the transitions of several robots, and the
robots' side, agents that act with the learner's newest weights.

- :class:`RobotBook`: what the learner knows of one robot. A robot's transitions are held
  until its agent reports the episode (``agent/episode``): a training episode's are learned,
  a test episode's (greedy, ``learning: false``) are not, so test episodes never become
  training data; nor is anything while the learner is frozen (a referee's test block, or
  before its first training block). A robot that goes away mid-episode (its agent killed, its host cut off), or
  whose report never comes (its agent restarted and counts episodes anew), leaves a half
  episode: those transitions are still valid ones and are learned if the robot was training.
- :class:`FleetLearner`: one replay buffer and one DQN (:class:`gridnav_agent.online.OnlineLearner`,
  the agent's own train-mode learner) fed by every robot's training transitions, and the
  version counter of the weights it broadcasts.
- :class:`Follower`: the agent's ``follow`` mode: ε-greedy with the weights it holds, swapping
  in newer ones (:mod:`gridnav_agent.weights`) and refusing ones that do not fit.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gridnav_core import transitions
from gridnav_core.gridworld import GridSpec

from . import weights as wmsg
from .learner import linear_schedule
from .online import OnlineLearner, Transition, learning_reward
from .policy import Policy


@dataclass
class RobotStats:
    transitions: int = 0          # records received
    learned: int = 0              # of them, put in the replay buffer
    dropped: int = 0              # of them, from test episodes (or refused)
    training_episodes: int = 0    # finished episodes (agent/episode reports) with learning true
    test_episodes: int = 0        # ... with learning false ("unseen" ones, whose end never showed, are
                                  # only in outcomes)
    ignored_episodes: int = 0     # training episodes reported while the learner was frozen (not learned)
    unseen_episodes: int = 0      # episodes whose end the agent never saw (the arena was set up anew
                                  # first; its moves are learned if it was training)
    half_episodes: int = 0        # episodes whose report never came (robot gone or restarted)
    last_report: int | None = None  # the agent's number of the last episode it reported
    successes: int = 0            # training episodes that reached the goal line
    last_heard: float | None = None
    present: bool = False         # its agent's transitions and episodes publishers are matched here
    outcomes: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "last_heard"}


class RobotBook:
    """One robot's transitions, held per episode until it is known whether the robot was learning."""

    def __init__(self, name: str):
        self.name = name
        self.stats = RobotStats()
        self._pending: list[transitions.Transition] = []
        self._pending_episode: int | None = None
        self._decided: tuple[int, bool] | None = None   # the last reported episode and its learning flag
        self._learning: bool | None = None              # the robot's learning flag, as last reported

    @property
    def pending(self) -> int:
        return len(self._pending)

    def transition(self, t: transitions.Transition, accepting: bool, now: float | None = None
                   ) -> list[transitions.Transition]:
        """A record came in: the records to learn now (often none: they wait for the episode's end).

        ``accepting``: the learner learns now (it does not while frozen for a test block)."""
        self.stats.transitions += 1
        self.stats.last_heard = now
        if self._decided is not None and t.episode == self._decided[0]:
            # a late record of an episode already reported (the report overtook it)
            return self._settle([t], self._decided[1])
        out: list[transitions.Transition] = []
        if self._pending_episode is not None and t.episode != self._pending_episode:
            out = self._flush(accepting)   # the report of that episode never came
        self._pending.append(t)
        self._pending_episode = t.episode
        return out

    def episode(self, summary: dict[str, Any], accepting: bool, now: float | None = None
                ) -> list[transitions.Transition]:
        """The agent reported an episode: the records to learn now (its training episode's, if the
        learner is ``accepting``)."""
        number = int(summary["episode"])
        robot_learning = bool(summary.get("learning", True))
        learning = robot_learning and accepting
        self.stats.last_heard = now
        outcome = str(summary.get("outcome"))
        self.stats.last_report = number
        if outcome == "unseen":
            self.stats.unseen_episodes += 1   # not a finished episode (its moves count)
        elif learning:
            self.stats.training_episodes += 1
            self.stats.successes += outcome == "success"
        elif robot_learning:
            self.stats.ignored_episodes += 1
        else:
            self.stats.test_episodes += 1
        self.stats.outcomes[outcome] = self.stats.outcomes.get(outcome, 0) + 1
        out: list[transitions.Transition] = []
        if self._pending_episode is not None and self._pending_episode != number:
            out = self._flush(accepting)
        if self._pending_episode == number:
            out += self._settle(self._pending, learning)
            self._pending, self._pending_episode = [], None
        self._decided = (number, learning)
        self._learning = robot_learning
        return out

    def lost(self, accepting: bool) -> list[transitions.Transition]:
        """The robot is gone: its half episode's records, if it was training."""
        out = self._flush(accepting)
        self._decided = None
        return out

    def _flush(self, accepting: bool) -> list[transitions.Transition]:
        if not self._pending:
            self._pending_episode = None
            return []
        self.stats.half_episodes += 1
        learning = (self._learning if self._learning is not None else True) and accepting
        out = self._settle(self._pending, learning)
        self._pending, self._pending_episode = [], None
        return out

    def _settle(self, records: list, learning: bool) -> list:
        if learning:
            self.stats.learned += len(records)
            return list(records)
        self.stats.dropped += len(records)
        return []


class FleetLearner:
    """The transitions of several robots, one replay buffer, one learner, versioned weights."""

    def __init__(self, spec: GridSpec, online: OnlineLearner, robots: list[str], charge_goal_move: bool,
                 run: int | None = None, version: int = 0, learning: bool = True):
        self.spec = spec
        self.online = online
        self.charge_goal_move = charge_goal_move
        self.books = {name: RobotBook(name) for name in robots}
        self.run = run if run is not None else random.SystemRandom().getrandbits(63)
        self.version = version            # of the last weights broadcast (0: none yet)
        self.updates_at_version = -1      # the learner's update count when that version was taken
        self.learning = learning          # false: frozen (test blocks): nothing learned, no updates, no new weights
        self.refused = 0                  # records not of this arena

    @property
    def training_episodes(self) -> int:
        return sum(b.stats.training_episodes for b in self.books.values())

    def receive(self, robot: str, record: transitions.Transition, now: float | None = None) -> int:
        """A robot's record: how many records were learned (put in the replay buffer) now."""
        book = self.books[robot]
        if (record.rows, record.cols, record.bits) != (self.spec.rows, self.spec.cols, self.spec.bits_per_cell):
            self.refused += 1
            book.stats.transitions += 1
            book.stats.dropped += 1
            raise transitions.TransitionError(f"a record of a {record.rows}x{record.cols}x{record.bits} arena; this "
                                              f"learner's is {self.spec.rows}x{self.spec.cols}x{self.spec.bits_per_cell}")
        return self._learn(book.transition(record, self.learning, now))

    def episode(self, robot: str, summary: dict[str, Any], now: float | None = None) -> int:
        return self._learn(self.books[robot].episode(summary, self.learning, now))

    def robot_lost(self, robot: str) -> int:
        return self._learn(self.books[robot].lost(self.learning))

    def _learn(self, records: list[transitions.Transition]) -> int:
        for r in records:
            obs = r.state.astype(np.float32)
            self.online.store(Transition(obs, r.action, learning_reward(self.spec, r, self.charge_goal_move),
                                         r.next_state.astype(np.float32), r.terminal, r.outcome, r.reward, r.episode))
        return len(records)

    def update_some(self, max_updates: int) -> int:
        """Pay off up to ``max_updates`` owed gradient steps (none while not learning)."""
        return self.online.update_some(max_updates) if self.learning else 0

    def settle(self) -> int:
        """Pay off every owed gradient step now (before a test block freezes the weights)."""
        return self.online.update_some(self.online.owed_updates)

    def weights_due(self) -> bool:
        """New weights to broadcast: none yet, or updates since the last broadcast."""
        return self.version == 0 or self.online.learner.updates != self.updates_at_version

    def next_weights(self, metadata: dict[str, Any]) -> bytes:
        """The next version's message (the version counter grows by one)."""
        self.version += 1
        self.updates_at_version = self.online.learner.updates
        return wmsg.encode(self.online.learner.online.state_dict(), metadata, self.run, self.version,
                           learner=self.counts())

    def counts(self) -> dict[str, Any]:
        o = self.online
        return {"transitions": o.transitions, "updates": o.learner.updates, "training_episodes": self.training_episodes,
                "buffer": len(o.buffer)}

    def status(self) -> dict[str, Any]:
        """What the learner's status topic says (JSON-able)."""
        return {"run": self.run, "version": self.version, "learning": self.learning, **self.counts(),
                "owed_updates": self.online.owed_updates, "refused": self.refused,
                "robots": {name: {**b.stats.to_dict(), "pending": b.pending} for name, b in self.books.items()}}


class Follower:
    """An agent acting with weights it is sent: ε-greedy while learning, greedy while testing."""

    def __init__(self, spec: GridSpec, epsilon_start: float, epsilon_end: float, decay_episodes: int, seed: int,
                 policy: Policy | None = None, device: str = "cpu"):
        self.spec = spec
        self.eps = (epsilon_start, epsilon_end, decay_episodes)
        self.rng = np.random.default_rng(seed)
        self.device = device
        self.policy = policy
        self.run: int | None = None
        self.version = 0                # 0: the start weights (the policy file), not the learner's
        self.episodes = 0               # training episodes this agent has played
        self.explore = True
        self.swaps = 0

    @property
    def ready(self) -> bool:
        return self.policy is not None

    @property
    def epsilon(self) -> float:
        return linear_schedule(*self.eps, self.episodes) if self.explore else 0.0

    def offer(self, data: bytes) -> bool:
        """A weights message: True if swapped in, False if not newer; WeightsError if refused."""
        header = wmsg.peek(data)
        if not header.newer_than(self.run, self.version):
            return False
        wmsg.check_fits(header, self.spec, self.policy.metadata["network"] if self.policy is not None else None)
        w = wmsg.decode(data)
        self.policy = Policy(w.net, w.metadata, self.device, self.spec)
        self.run, self.version = header.run, header.version
        self.swaps += 1
        return True

    def act_with_values(self, obs: np.ndarray) -> tuple[int, np.ndarray]:
        q = self.policy.q_values(obs[None])[0]
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.spec.n_actions)), q
        return int(q.argmax()), q

    def episode_ended(self) -> None:
        if self.explore:
            self.episodes += 1
