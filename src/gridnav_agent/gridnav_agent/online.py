"""The agent node's logic, without ROS: when to act, where episodes end, and
online ε-greedy Q-learning on live transitions (the paper's real-world phase).

One action per step: after an action the agent waits until the robot reports
the move done (the bridge's ``/move_done`` count grows) and then acts on the
first state published at least ``state_delay`` after that (time for a camera
picture of the robot at rest to come through), so it never stacks commands on
a moving robot nor acts on a picture of one.
A state older than ``state_timeout`` is never acted on.

Episodes are read off the states themselves, as a real robot's would be: the
agent bit on the goal line is a success, the agent bit on an obstacle a
collision, ``max_steps`` moves a timeout. After an episode ends the agent
waits for the arena to be set up again: a state that is not terminal and
shows other obstacles or the robot more than a cell away, or the same new
picture five times in a row (a robot resting on a cell boundary flickers
between two cells in a noisy picture). A state with other obstacles, or with the robot
more than a cell away, means the arena was set up anew before the end came
into view: that move is dropped, not learned from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gridnav_core import transitions
from gridnav_core.gridworld import Cell, GridSpec
from gridnav_core.interfaces import ABORTED
from gridnav_core.onboard import OnboardLayout

from .learner import DQNLearner, linear_schedule
from .networks import Featurizer, WholeState
from .replay import ReplayBuffer


def parse_state(spec: GridSpec, bits: np.ndarray) -> tuple[Cell | None, frozenset[Cell]]:
    """Agent cell (None unless exactly one agent bit) and obstacle cells of a 240-bit state."""
    agent, obstacles = spec.decode(bits)
    return agent, frozenset(obstacles)


def state_problem(spec: GridSpec, bits: np.ndarray) -> tuple[str, str] | None:
    """What makes a well-formed state no picture of this arena: ``(kind, sentence)``, or None.

    Perception publishes nothing when it does not find the robot, so a state without exactly
    one robot, or with the goal line or obstacles where they cannot be, is a bad message.
    """
    cells = np.asarray(bits).reshape(spec.n_cells, spec.bits_per_cell)
    robots = int(cells[:, spec.agent_bit].sum())
    if robots == 0:
        return "no robot", "a state with no robot cell (no agent bit set)"
    if robots > 1:
        return "several robots", f"a state with {robots} robot cells (agent bits set); one is expected"
    goal = spec.encode(None, (), np.uint8).reshape(spec.n_cells, spec.bits_per_cell)[:, spec.goal_bit].astype(bool)
    if not np.array_equal(cells[:, spec.goal_bit].astype(bool), goal):
        return "goal line", f"a state whose goal bits are not the goal line (row {spec.goal_row}) of this arena"
    on_goal = np.flatnonzero(cells[:, spec.obstacle_bit].astype(bool) & goal)
    if on_goal.size:
        return "obstacle on goal", f"a state with an obstacle on the goal line at {spec.cell(int(on_goal[0]))}"
    return None


@dataclass
class Transition:
    obs: np.ndarray
    action: int
    reward: float         # what the learner learns from (eq. 6, and the goal move charged if asked)
    next_obs: np.ndarray
    terminal: bool
    outcome: str          # "move" | "success" | "collision" | "timeout" | "bump"
    env_reward: float = 0.0   # eq. 6 alone: what a recording keeps (gridnav_core.transitions)
    episode: int = 0

    def record(self, spec: GridSpec, bits: int | None = None) -> transitions.Transition:
        """The one transition record of recordings and the fleet learner (``bits`` per cell: the
        arena's, or 4 for an on-board state)."""
        return transitions.Transition(self.obs.astype(np.uint8), self.action, self.env_reward,
                                      self.next_obs.astype(np.uint8), self.terminal, self.outcome, self.episode,
                                      spec.rows, spec.cols, bits or spec.bits_per_cell)


def learning_reward(spec: GridSpec, t: transitions.Transition, charge_goal_move: bool) -> float:
    """The reward a learner learns a record with: eq. 6, minus the goal move's length if it charges it."""
    return t.reward - (spec.move_cost(t.action) if t.outcome == "success" and charge_goal_move else 0.0)


@dataclass
class EpisodeSummary:
    index: int
    outcome: str          # success | collision | timeout | unseen (the arena was reset before the end showed)
    steps: int
    ret: float


class StepGate:
    """Decides when the agent may act: one move at a time, fresh states only."""

    def __init__(self, state_timeout: float, move_timeout: float, state_delay: float = 0.0):
        self.state_timeout = state_timeout
        self.move_timeout = move_timeout
        # /grid_state carries no camera time stamp: a state published this soon after the move
        # ended may come from a picture taken while the robot was still moving.
        self.state_delay = state_delay
        self.moves_done: int | None = None      # last count reported by the robot
        self.pending_since: float | None = None  # when the unanswered action was sent
        self._count_at_send: int | None = None
        self.move_done_at = -float("inf")       # when the last move finished
        self.timed_out_moves = 0

    def on_move_done(self, count: int, now: float) -> None:
        if self.pending_since is not None and self._count_at_send is not None and count > self._count_at_send:
            self.pending_since = None
            self.move_done_at = now
        self.moves_done = count

    def sent(self, now: float) -> None:
        self.pending_since = now
        self._count_at_send = self.moves_done if self.moves_done is not None else -1

    def abandon(self, now: float) -> None:
        """The move under way will never be reported (the bridge dropped it): stop waiting for it."""
        if self.pending_since is not None:
            self.pending_since = None
            self.move_done_at = now

    def check_timeout(self, now: float) -> bool:
        """Give up on a move the robot never reported (a dropped port, say); True if so."""
        if self.pending_since is not None and now - self.pending_since > self.move_timeout:
            self.pending_since = None
            self.move_done_at = now
            self.timed_out_moves += 1
            return True
        return False

    def may_act(self, state_time: float, now: float) -> bool:
        return (self.pending_since is None and self.moves_done is not None
                and state_time > self.move_done_at + self.state_delay and now - state_time <= self.state_timeout)


class EpisodeTracker:
    """Turns the stream of acted-on states into transitions and episodes."""

    def __init__(self, spec: GridSpec, charge_goal_move: bool = False, settle_states: int = 5):
        self.spec = spec
        self.charge_goal_move = charge_goal_move
        self.settle_states = settle_states
        self._candidate: np.ndarray | None = None
        self._candidate_seen = 0
        self.episode = 0
        self.steps = 0
        self.ret = 0.0
        self.in_episode = False
        self._prev: tuple[np.ndarray, Cell, int] | None = None  # obs, agent cell, action
        self._ended_on: np.ndarray | None = None

    def observe(self, obs: np.ndarray) -> tuple[list[Transition], EpisodeSummary | None, bool]:
        """A fresh state after the last move: (its transition, or none; finished episode; may act now).

        A list, as :meth:`OnboardEpisodeTracker.observe` gives, which can learn one drive from two states."""
        agent, obstacles = parse_state(self.spec, obs)
        if agent is None:
            return [], None, False
        terminal_now = agent in obstacles or self.spec.is_goal(agent)
        found: list[Transition] = []
        summary = None
        if self.in_episode and self._prev is not None and self._reset_unseen(agent, obstacles):
            # The arena was set up anew before the end of the episode came into view: the move
            # cannot be scored, so it is dropped rather than learned from.
            self._prev = None
            summary = self._finish("unseen", obs)
            self._ended_on = None
        if self.in_episode and self._prev is not None:
            prev_obs, prev_agent, action = self._prev
            out = self.spec.outcome(prev_agent, action, agent, obstacles)
            reward = out.reward - (out.cost if out.success and self.charge_goal_move else 0.0)
            self.steps += 1
            self.ret += out.reward
            timeout = not out.terminated and self.steps >= self.spec.max_steps
            kind = ("success" if out.success else "collision" if out.collision
                    else "timeout" if timeout else "bump" if out.bumped else "move")
            found = [Transition(prev_obs, action, reward, obs.copy(), out.terminated, kind, out.reward,
                                self.episode + 1)]
            self._prev = None
            if out.terminated or timeout:
                summary = self._finish("success" if out.success else "collision" if out.collision else "timeout", obs)
                return found, summary, False
        if not self.in_episode:
            if terminal_now:
                self._candidate, self._candidate_seen = None, 0   # the end in view again: start counting anew
                return found, summary, False
            if not self._arena_set_up_again(obs, agent, obstacles):
                return found, summary, False   # still the old episode's picture
            self.in_episode = True
            self.steps, self.ret = 0, 0.0
            self._ended_on, self._candidate, self._candidate_seen = None, None, 0
        return found, summary, True

    def _arena_set_up_again(self, obs: np.ndarray, agent: Cell, obstacles: frozenset[Cell]) -> bool:
        """After an episode: has the arena been set up for the next one?

        Other obstacles, or the robot more than a cell from where the episode ended, say so at
        once. A smaller change must hold for ``settle_states`` fresh states in a row: a robot
        resting on a cell boundary can flicker between two cells in a noisy picture.
        """
        if self._ended_on is None:
            return True
        if np.array_equal(obs, self._ended_on):
            self._candidate, self._candidate_seen = None, 0
            return False
        ended_agent, ended_obstacles = parse_state(self.spec, self._ended_on)
        if (obstacles != ended_obstacles or ended_agent is None
                or max(abs(agent[0] - ended_agent[0]), abs(agent[1] - ended_agent[1])) > 1):
            return True
        if self._candidate is not None and np.array_equal(obs, self._candidate):
            self._candidate_seen += 1
        else:
            self._candidate, self._candidate_seen = obs.copy(), 1
        return self._candidate_seen >= self.settle_states

    def _reset_unseen(self, agent: Cell, obstacles: frozenset[Cell]) -> bool:
        """Other obstacles, or the robot more than one cell from where it was: a new layout."""
        prev_obs, prev_agent, _ = self._prev
        _, prev_obstacles = parse_state(self.spec, prev_obs)
        return obstacles != prev_obstacles or max(abs(agent[0] - prev_agent[0]), abs(agent[1] - prev_agent[1])) > 1

    def acted(self, obs: np.ndarray, action: int) -> None:
        agent, _ = parse_state(self.spec, obs)
        self._prev = (obs.copy(), agent, int(action))

    def abandon_move(self) -> None:
        """The robot never reported the last move: forget it rather than learn from a guess."""
        self._prev = None

    def abort(self) -> EpisodeSummary | None:
        """A fault cut the episode under way off: its summary, outcome ``aborted`` (None if none was)."""
        if not self.in_episode:
            return None
        self._prev = None
        self.episode += 1
        self.in_episode = False
        self._ended_on = None   # the next picture starts the next episode
        return EpisodeSummary(self.episode, ABORTED, self.steps, self.ret)

    def _finish(self, outcome: str, obs: np.ndarray) -> EpisodeSummary:
        self.episode += 1
        self.in_episode = False
        self._ended_on = obs.copy()
        return EpisodeSummary(self.episode, outcome, self.steps, self.ret)


def onboard_state_problem(spec: GridSpec, bits: np.ndarray) -> tuple[str, str] | None:
    """:func:`state_problem` for an on-board state (rows x cols x 4): its overhead bits must be a picture."""
    layout = OnboardLayout(spec)
    return state_problem(spec, layout.overhead(np.asarray(bits).reshape(1, -1))[0])


class OnboardEpisodeTracker:
    """Episodes and transitions read off the on-board states (``onboard/grid_state``), one step per
    action: a turn or a drive.

    The mapper's state says where the robot believes it stands and what it has seen: the agent
    bit on the goal line is a success, on a known obstacle a collision, ``max_steps`` actions a
    timeout (turns count, as the on-board grid world and the sim count them). A new map (fewer
    cells seen than before, or the robot more than a cell away) is a new episode: after a
    timeout the agent waits for it; during an episode it ends that one as ``unseen``.

    Turn, look, drive, as the bridge plays it: an action the robot faces (the one it last
    turned or drove to; ``start_heading`` at an episode's start) drives, any other only turns.
    A turn is no transition. A drive is learned as the trainer learns it
    (gridnav_sim.onboard, ``committed``): what committing to its heading brought, eq. 6 of the
    drive, from each state that chose that heading on the way (the one before the turn there,
    if the robot turned first, and the one it drove from).
    """

    def __init__(self, spec: GridSpec, start_heading: int, charge_goal_move: bool = False):
        self.spec, self.layout = spec, OnboardLayout(spec)
        self.start_heading = int(start_heading)
        self.charge_goal_move = charge_goal_move
        self.episode = 0
        self.steps = 0
        self.ret = 0.0
        self.in_episode = False
        self.heading: int | None = self.start_heading   # what the robot faces (None: not known)
        self._acted: tuple[np.ndarray, Cell, int, int] | None = None   # obs, cell, seen count, action
        self._turned: tuple[np.ndarray, int] | None = None   # the state a turn was chosen on, and its heading
        self._ended: tuple[Cell, int] | None = None   # where the last episode ended without a terminal state

    def _read(self, obs):
        agent, obstacles, seen = self.layout.decode(obs)
        return agent, frozenset(obstacles), int(np.count_nonzero(seen))

    def _new_map(self, agent: Cell, seen: int, before: tuple[Cell, int]) -> bool:
        cell, count = before
        return seen < count or max(abs(agent[0] - cell[0]), abs(agent[1] - cell[1])) > 1

    def observe(self, obs: np.ndarray) -> tuple[list[Transition], EpisodeSummary | None, bool]:
        """A fresh state after the last action: (transitions learned, finished episode, may act now)."""
        agent, obstacles, seen = self._read(obs)
        if agent is None:
            return [], None, False
        terminal = agent in obstacles or self.spec.is_goal(agent)
        found: list[Transition] = []
        summary = None
        if self.in_episode and self._acted is not None:
            prev_obs, prev_agent, prev_seen, action = self._acted
            if self._new_map(agent, seen, (prev_agent, prev_seen)):
                summary = self._finish("unseen", None)
            else:
                self.steps += 1
                self._acted = None
                timeout = not terminal and self.steps >= self.spec.max_steps
                # Unknown after an abandoned action: a step that changed cells drove, as the bridge
                # drives only the way it faces; one that did not is taken for a turn (a bump is lost).
                drove = action == self.heading if self.heading is not None else agent != prev_agent
                if drove:
                    found = self._drove(prev_obs, prev_agent, action, agent, obstacles, obs, timeout)
                else:
                    self._turned = (prev_obs, action)
                self.heading = action
                if terminal or timeout:
                    outcome = "success" if self.spec.is_goal(agent) else "collision" if terminal else "timeout"
                    return found, self._finish(outcome, None if terminal else (agent, seen)), False
        if not self.in_episode:
            if terminal or (self._ended is not None and not self._new_map(agent, seen, self._ended)):
                return found, summary, False
            self.in_episode, self.steps, self.ret, self._ended = True, 0, 0.0, None
            self.heading, self._turned = self.start_heading, None
        return found, summary, True

    def _drove(self, prev_obs, prev_agent, action, agent, obstacles, obs, timeout) -> list[Transition]:
        out = self.spec.outcome(prev_agent, action, agent, obstacles)
        reward = out.reward - (out.cost if out.success and self.charge_goal_move else 0.0)
        self.ret += out.reward
        kind = ("success" if out.success else "collision" if out.collision
                else "timeout" if timeout else "bump" if out.bumped else "move")
        starts = [prev_obs]
        if self._turned is not None and self._turned[1] == action:
            starts.insert(0, self._turned[0])   # the commitment began before the turn there
        self._turned = None
        return [Transition(start, action, reward, obs.copy(), out.terminated, kind, out.reward, self.episode + 1)
                for start in starts]

    def acted(self, obs: np.ndarray, action: int) -> None:
        agent, _, seen = self._read(obs)
        self._acted = (obs.copy(), agent, seen, int(action))

    def abandon_move(self) -> None:
        """The bridge never reported the last action: forget it (and the turn before it) rather than guess.

        It may have turned part of the way, so what the robot faces is not known until it drives."""
        self._acted = self._turned = self.heading = None

    def abort(self) -> EpisodeSummary | None:
        if not self.in_episode:
            return None
        self._acted = self._turned = None
        self.episode += 1
        self.in_episode = False
        self._ended = None
        return EpisodeSummary(self.episode, ABORTED, self.steps, self.ret)

    def _finish(self, outcome: str, ended: tuple[Cell, int] | None) -> EpisodeSummary:
        self.episode += 1
        self.in_episode = False
        self._acted = self._turned = None
        self._ended = ended
        return EpisodeSummary(self.episode, outcome, self.steps, self.ret)


@dataclass
class OnlineSettings:
    epsilon_start: float
    epsilon_end: float
    epsilon_decay_episodes: int
    batch_size: int
    buffer_size: int
    learning_starts: int
    updates_per_move: int
    checkpoint_every: int
    seed: int


class OnlineLearner:
    """ε-greedy Q-learning on real transitions, starting from given weights."""

    def __init__(self, spec: GridSpec, learner: DQNLearner, settings: OnlineSettings,
                 featurize: Featurizer | None = None):
        self.spec = spec
        self.learner = learner
        self.s = settings
        self.featurize = featurize if featurize is not None else WholeState(spec)
        self.buffer = ReplayBuffer(settings.buffer_size, self.featurize.n_inputs, seed=settings.seed,
                                   device=str(learner.device))
        self.rng = np.random.default_rng(settings.seed)
        self.episodes = 0
        self.transitions = 0
        self.owed_updates = 0
        self.losses: list[float] = []
        self.explore = True

    @property
    def epsilon(self) -> float:
        if not self.explore:
            return 0.0
        return linear_schedule(self.s.epsilon_start, self.s.epsilon_end, self.s.epsilon_decay_episodes, self.episodes)

    def act(self, obs: np.ndarray) -> int:
        return self.act_with_values(obs)[0]

    def inputs(self, obs: np.ndarray) -> np.ndarray:
        """The network's inputs for (N, features) grid states."""
        with torch.no_grad():
            return self.featurize(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    def act_with_values(self, obs: np.ndarray) -> tuple[int, np.ndarray]:
        """ε-greedy action, and the Q-values of the state (whatever was chosen)."""
        q = self.learner.q_values(self.inputs(obs[None]))[0]
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.spec.n_actions)), q
        return int(q.argmax()), q

    def store(self, t: Transition) -> None:
        self.buffer.add(self.inputs(t.obs[None]), np.array([t.action]), np.array([t.reward], np.float32),
                        self.inputs(t.next_obs[None]), np.array([float(t.terminal)], np.float32))
        self.transitions += 1
        if len(self.buffer) >= self.s.learning_starts:
            self.owed_updates += self.s.updates_per_move

    def update_some(self, max_updates: int) -> int:
        """Pay off up to ``max_updates`` of the gradient steps owed; returns how many were taken."""
        n = min(max_updates, self.owed_updates)
        for _ in range(n):
            self.losses.append(self.learner.update(self.buffer.sample(self.s.batch_size)))
        self.owed_updates -= n
        return n

    def episode_ended(self) -> bool:
        """Count a training episode; True when a checkpoint is due."""
        if not self.explore:
            return False
        self.episodes += 1
        return self.s.checkpoint_every > 0 and self.episodes % self.s.checkpoint_every == 0
