"""The ``agent`` node: grid states in, one absolute-heading action per step out.

    ros2 run gridnav_agent agent --ros-args -p policy:=runs/fast/policy.pt
    ros2 run gridnav_agent agent --ros-args -p mode:=train -p policy:=runs/fast/policy.pt -p run_dir:=runs/real
    ros2 run gridnav_agent agent --ros-args -r __ns:=/robot1 -p mode:=follow -p policy:=runs/fast/policy.pt

Reads ``grid_state``, ``move_done`` (the robot's count of finished moves) and
``firebird/status``; publishes ``action`` (0..7) and ``agent/episode`` (one JSON
object per episode the agent saw end). The emergency stop is latched here too: when
the bridge says ``estop`` the agent pauses itself, and after the release it stays
paused until a person resumes it (``agent/pause`` false), so a release never moves
the robot by itself; a bridge that was taking moves and is deactivated (``inactive``) or
loses its port (``disconnected``) pauses it the same way (:mod:`gridnav_agent.bridge_hold`).
In train mode, ``agent/set_learning`` switches between learning with exploration (true)
and greedy testing without learning (false).
In follow mode (a fleet, docs/fleet.md) the agent explores the same way but does not learn:
it swaps in the newest weights of the fleet learner (``learner/weights`` in the namespace
``learner_namespace``), refuses weights that do not fit its network, and keeps driving on
the weights it has while the learner is away.
Types and QoS: :mod:`gridnav_core.interfaces`. The node never imports the
simulator: its logic is :mod:`gridnav_agent.online`.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
from rclpy.node import Node
from std_msgs.msg import String, UInt8

from gridnav_core import composition, diagnostics, interfaces as ifc, transitions
from gridnav_core import node as plumbing
from gridnav_core.gridworld import GridSpec
from gridnav_core.onboard import OnboardLayout, start_heading

from . import checkpoint, weights as wmsg
from .fleet import Follower
from .learner import DQNLearner, LearnerSettings
from .networks import build_featurizer, build_network, describe
from .bridge_hold import HOLDING, BridgeHold
from .devices import device_problem
from .online import (EpisodeTracker, OnboardEpisodeTracker, OnlineLearner, OnlineSettings, StepGate,
                     onboard_state_problem, state_problem)
from .policy import check_serves, load_network, load_policy, state_read
from .presets import NetworkSpec, load_preset

DESCRIPTIONS = {
    "mode": "infer (greedy with the policy) | train (online ε-greedy Q-learning) | follow (a fleet learner's weights)",
    "policy": "checkpoint to act with, or to start learning from ('' in train mode: random weights; "
              "in follow mode: wait for the learner's)",
    "state": "the state layout this graph gives (overhead: grid_state; onboard: onboard/grid_state); '': the one "
             "the policy's metadata says it reads",
    "preset": "learner preset of config/agent.yaml for random weights and the learning numbers",
    "run_dir": "train mode: where checkpoints and policy.pt go",
    "state_timeout": "s; a grid state older than this is never acted on",
    "move_timeout": "s; stop waiting for /move_done after this long",
    "state_delay": "s after /move_done before a grid state counts as a picture of the robot at rest",
    "epsilon_start": "train mode: exploration at the first real episode",
    "epsilon_end": "train mode: final exploration",
    "epsilon_decay_episodes": "train mode: episodes over which exploration falls linearly",
    "lr": "train mode: learning rate (0 = the preset's)",
    "batch_size": "train mode: batch size",
    "buffer_size": "train mode: replay capacity in transitions",
    "learning_starts": "train mode: transitions before the first update",
    "updates_per_move": "train mode: gradient steps per real transition",
    "checkpoint_every": "train mode: training episodes between checkpoints",
    "seed": "train mode: seed of exploration and replay",
    "device": "torch device",
    "threads": "torch threads (the network is small, and the cores are shared with the other nodes)",
    "learner_namespace": "follow mode: the namespace of the fleet learner whose learner/weights the agent takes",
    "diagnostics_period_s": "seconds between two /diagnostics reports; 0: none",
}
UPDATES_PER_TICK = 4   # gradient steps per 20 ms tick: learning never starves the callbacks


class AgentNode(Node):
    def __init__(self, **kwargs):
        super().__init__("agent", **kwargs)
        p = plumbing.declare_parameters(self, "agent_node.yaml", DESCRIPTIONS)
        self.p = p
        self._check(p)
        import torch
        # One thread, as the trainer and the learner use: a decision on this small network needs
        # no more, and the cores are shared with the other nodes of the graph.
        torch.set_num_threads(p.threads)
        self.spec = GridSpec.from_config()
        self.gate = StepGate(p.state_timeout, p.move_timeout, p.state_delay)
        self.online: OnlineLearner | None = None
        self.follower: Follower | None = None
        try:
            if p.mode == "infer":
                if not p.policy:
                    raise plumbing.ParameterError("infer mode needs -p policy:=<checkpoint> (train one with "
                                                 "`ros2 run gridnav_agent trainer`)")
                self.policy = load_policy(p.policy, p.device, rows=self.spec.rows, cols=self.spec.cols)
                self.metadata = self.policy.metadata
                # What it reads decides the topic: /grid_state (overhead) or onboard/grid_state.
                self.reads = p.state or self.policy.state
                check_serves(self.metadata, self.spec, p.policy, state=self.reads)
                charge = False
            elif p.mode == "follow":
                self._setup_follow(p)
                charge = False
            else:
                self._setup_training(p)
                charge = self.preset.charge_goal_move
        except (checkpoint.CheckpointError, ValueError) as exc:
            raise plumbing.ParameterError(str(exc)) from exc
        onboard = getattr(self, "reads", "overhead") == "onboard"
        self.reads = "onboard" if onboard else "overhead"
        self.bits = OnboardLayout(self.spec).bits_per_cell if onboard else self.spec.bits_per_cell
        self.state_problem = onboard_state_problem if onboard else state_problem
        self.tracker = (OnboardEpisodeTracker(self.spec, start_heading(self.spec), charge_goal_move=charge)
                        if onboard else EpisodeTracker(self.spec, charge_goal_move=charge))
        state_topic = ifc.ONBOARD_GRID_STATE if onboard else ifc.GRID_STATE
        self._bad_states = plumbing.LogThrottle(5.0)   # one line per kind of bad state per 5 s
        self._bridge_status: str | None = None          # the latest firebird/status, stored by its callback
        self._new_statuses: list[str] = []              # every one since the last tick, in order
        self.hold = BridgeHold()                        # what the tick made of them (gridnav_agent.bridge_hold)
        self._state: np.ndarray | None = None
        self._state_time = -float("inf")
        self.action_pub = self.create_publisher(UInt8, ifc.ACTION.name, ifc.ACTION.pub_qos())
        self.episode_pub = self.create_publisher(String, ifc.AGENT_EPISODE.name, ifc.AGENT_EPISODE.pub_qos())
        self.q_pub = self.create_publisher(ifc.Q_VALUES.msg_type, ifc.Q_VALUES.name, ifc.Q_VALUES.pub_qos())
        self.transition_pub = self.create_publisher(ifc.TRANSITION.msg_type, ifc.TRANSITION.name,
                                                    ifc.TRANSITION.pub_qos())
        states = self.create_subscription(state_topic.msg_type, state_topic.name, self._on_state,
                                          state_topic.sub_qos())
        self.state_topic = states.topic_name
        # In a composed process (a container with perception) the state comes as an array.
        self._detach = composition.attach(self.state_topic, self._on_state_array)
        self.create_subscription(ifc.MOVE_DONE.msg_type, ifc.MOVE_DONE.name, self._on_move_done,
                                 ifc.MOVE_DONE.sub_qos())
        self.create_subscription(ifc.FIREBIRD_STATUS.msg_type, ifc.FIREBIRD_STATUS.name, self._on_bridge_status,
                                 ifc.FIREBIRD_STATUS.sub_qos())
        if self.follower is not None:
            self._weights_data: bytes | None = None
            self.create_subscription(ifc.WEIGHTS.msg_type, ifc.WEIGHTS.absolute(p.learner_namespace),
                                     self._on_weights, ifc.WEIGHTS.sub_qos())
        self.create_timer(0.02, self._on_tick)
        if self.online is not None or self.follower is not None:
            self.create_service(ifc.SET_LEARNING.srv_type, ifc.SET_LEARNING.name, self._on_set_learning)
        self.paused = False
        self.create_service(ifc.AGENT_PAUSE.srv_type, ifc.AGENT_PAUSE.name, self._on_pause)
        self.create_service(ifc.AGENT_ABORT.srv_type, ifc.AGENT_ABORT.name, self._on_abort)
        self.actions = 0
        self._latencies: list[float] = []   # s from each state's publication to its action, since the last report
        plumbing.publish_diagnostics(self, p.diagnostics_period_s, self._report)
        if self.follower is not None and not self.follower.ready:
            self.get_logger().info(f"follow mode: waiting for weights on {ifc.WEIGHTS.absolute(p.learner_namespace)}")
        else:
            self.get_logger().info(f"{p.mode} mode with {self.metadata.get('network_shape')} "
                                   f"({p.policy or 'random weights'}); waiting for {self.state_topic} and /move_done")

    @staticmethod
    def _check(p) -> None:
        name = "agent"
        plumbing.require(p.mode in ("infer", "train", "follow"), name,
                         f"mode must be infer, train or follow, got {p.mode!r}")
        plumbing.require(p.state in ("", "overhead", "onboard"), name,
                         f"state must be overhead, onboard or '' (the policy's), got {p.state!r}")
        plumbing.require(p.state != "onboard" or p.mode != "follow", name,
                         "mode follow on the on-board state is not built: a fleet learner learns overhead states "
                         "(run mode infer or train)")
        for key in ("state_timeout", "move_timeout"):
            value = getattr(p, key)
            plumbing.require(math.isfinite(value) and value > 0, name,
                             f"{key} must be a positive number of seconds, got {value}")
        plumbing.require(math.isfinite(p.state_delay) and p.state_delay >= 0, name,
                         f"state_delay must be a number of seconds >= 0, got {p.state_delay}")
        plumbing.require(0 <= p.epsilon_end <= p.epsilon_start <= 1, name,
                         f"exploration needs 0 <= epsilon_end <= epsilon_start <= 1, got {p.epsilon_start} "
                         f"and {p.epsilon_end}")
        plumbing.require(p.lr >= 0, name, f"lr must be 0 (the preset's) or positive, got {p.lr}")
        for key in ("batch_size", "buffer_size", "threads"):
            plumbing.require(getattr(p, key) >= 1, name, f"{key} must be at least 1, got {getattr(p, key)}")
        for key in ("epsilon_decay_episodes", "learning_starts", "updates_per_move", "checkpoint_every"):
            plumbing.require(getattr(p, key) >= 0, name, f"{key} must be 0 or more, got {getattr(p, key)}")
        problem = device_problem(p.device)
        plumbing.require(problem is None, name, problem or "")

    def _setup_training(self, p) -> None:
        self.preset = load_preset(p.preset)
        if p.policy:
            net, payload = load_network(p.policy, p.device)   # every shape and value checked
            self.metadata = payload["metadata"]
            self.reads = p.state or state_read(self.metadata)
            check_serves(self.metadata, self.spec, p.policy, state=self.reads)
        else:
            net = build_network(self.preset.network, self.spec)
            self.metadata = {"network": self.preset.network.to_dict(),
                             "network_shape": describe(self.preset.network, self.spec),
                             "grid": {"rows": self.spec.rows, "cols": self.spec.cols, "bits": list(self.spec.bits),
                                      "n_features": self.spec.n_features, "n_actions": self.spec.n_actions}}
            self.reads = p.state or self.preset.network.state
            if self.reads != self.preset.network.state:
                raise plumbing.ParameterError(f"preset {p.preset!r} reads the {self.preset.network.state} state, "
                                              f"not the {self.reads} one given by -p state:={p.state}")
        learner = DQNLearner(net, LearnerSettings.from_preset(self.preset, p.lr), p.device)
        featurize = build_featurizer(NetworkSpec.from_mapping(self.metadata["network"]), self.spec)
        self.online = OnlineLearner(self.spec, learner, OnlineSettings(
            p.epsilon_start, p.epsilon_end, p.epsilon_decay_episodes, p.batch_size, p.buffer_size,
            p.learning_starts, p.updates_per_move, p.checkpoint_every, p.seed), featurize)
        self.run_dir = Path(p.run_dir)

    def _setup_follow(self, p) -> None:
        policy = load_policy(p.policy, p.device, rows=self.spec.rows, cols=self.spec.cols) if p.policy else None
        self.metadata = policy.metadata if policy is not None else {}
        if policy is not None:
            check_serves(self.metadata, self.spec, p.policy)
        self.follower = Follower(self.spec, p.epsilon_start, p.epsilon_end, p.epsilon_decay_episodes, p.seed,
                                 policy, p.device)
        self.weights_throttle = plumbing.LogThrottle(10.0)

    # -------------------------------------------------------------- callbacks
    def _on_weights(self, msg) -> None:
        self._weights_data = bytes(msg.data)   # read at the next tick, between moves' decisions

    def _swap_weights(self) -> None:
        data, self._weights_data = self._weights_data, None
        f = self.follower
        before = f.version
        try:
            if f.offer(data):
                self.metadata = f.policy.metadata
                text = f"weights version {f.version} of learner run {f.run:x}"
                if before == 0:
                    self.get_logger().info(f"took {text} ({self.metadata.get('network_shape')})")
                else:
                    plumbing.throttled(self, self.weights_throttle, "swap", f"swapped in {text}")
        except wmsg.WeightsError as exc:
            plumbing.throttled(self, self.weights_throttle, "refused",
                               f"refused weights from the learner: {exc}; driving on the weights it has", error=True)

    def _on_move_done(self, msg) -> None:
        self.gate.on_move_done(int(msg.data), time.monotonic())

    def _on_state(self, msg, info=None) -> None:
        if composition.offered(self.state_topic):
            return   # a node of this process hands the same states over as arrays (_on_state_array)
        spec = self.spec
        try:
            bits = ifc.read_state(msg, spec.rows, spec.cols, self.bits)
        except ifc.StateError as exc:
            plumbing.throttled(self, self._bad_states, exc.kind, f"{self.state_topic} {exc}; ignored", error=True)
            return
        # The state's age counts from when it was published, not from when this callback ran.
        self._take_state(bits, info.get("source_timestamp") if isinstance(info, dict) else None)

    def _on_state_array(self, bits: np.ndarray, sent_ns: int) -> None:
        if bits.shape != (self.spec.n_cells * self.bits,):
            raise ValueError(f"a state of {bits.shape} for a {self.spec.rows}x{self.spec.cols} arena")
        self._take_state(np.array(bits, dtype=np.uint8), sent_ns)   # its own copy: it outlives the call

    def _take_state(self, bits: np.ndarray, sent_ns: int | None) -> None:
        problem = self.state_problem(self.spec, bits)
        if problem is not None:
            kind, text = problem
            plumbing.throttled(self, self._bad_states, kind, f"{self.state_topic}: {text}; ignored", error=True)
            return
        now = time.monotonic()
        age = max(0.0, time.time() - sent_ns * 1e-9) if sent_ns else 0.0
        self._state, self._state_time = bits, now - age
        # Act the moment the awaited state arrives: this is the latency-critical path of the loop
        # (camera frame to motor command), and the decision itself takes well under a millisecond.
        self._maybe_act()

    def _on_bridge_status(self, msg) -> None:
        self._bridge_status = msg.data
        self._new_statuses.append(msg.data)

    def _on_tick(self) -> None:
        now = time.monotonic()
        statuses, self._new_statuses = self._new_statuses, []
        for status in statuses:
            # Latched here too: the stop's release, an activate or a port coming back must not let
            # the robot go by itself.
            reason = self.hold.observe(status)
            if reason is not None:
                self.paused = True
                self.tracker.abandon_move()   # the bridge dropped the move under way; it will not report it
                self.gate.abandon(now)
                self.get_logger().warning(reason)
        released = self.hold.released()
        if released is not None:
            self.get_logger().info(released)
        if self.gate.check_timeout(now):
            self.tracker.abandon_move()
            self.get_logger().warning(f"no /move_done within {self.p.move_timeout} s of the last action; "
                                      "acting on the next fresh state", throttle_duration_sec=5.0)
        if self.follower is not None and self._weights_data is not None:
            self._swap_weights()
        if self.online is not None:
            self.online.update_some(UPDATES_PER_TICK)

    def _on_pause(self, request, response):
        """Hold the robot between moves (true) or go on (false): a move under way is finished.

        Going on is refused while the bridge's emergency stop is engaged: release it first.
        """
        if not request.data and self._bridge_status == ifc.FIREBIRD_ESTOP:
            response.success = False
            response.message = (f"still paused: the emergency stop is engaged; release it first "
                                f"({ifc.ESTOP.name} false), then resume")
            self.get_logger().warning(response.message)
            return response
        self.paused = bool(request.data)
        response.success = True
        response.message = "paused: no new action until released" if self.paused else "running"
        self.get_logger().info(f"agent {response.message}")
        return response

    def _on_abort(self, request, response):
        """A fault cut the episode off (bringup's call, without a sim): report it aborted, and pause."""
        self.paused = True
        self.tracker.abandon_move()
        self.gate.abandon(time.monotonic())
        summary = self.tracker.abort()
        if summary is not None:
            self._episode_over(summary)
        response.success = True
        response.message = (f"episode {summary.index} aborted; paused" if summary is not None
                            else "no episode under way; paused")
        return response

    def _on_set_learning(self, request, response):
        (self.online or self.follower).explore = bool(request.data)
        response.success = True
        response.message = "learning with exploration" if request.data else "greedy, not learning"
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------ logic
    def _maybe_act(self) -> None:
        now = time.monotonic()
        # Paused: pictures are left unread, so the first one after the release is scored and acted on.
        # A bridge that takes no move (an engaged stop, inactive, no port) holds at once, before the
        # tick has turned it into a pause.
        if (self.paused or self._bridge_status in HOLDING or self._state is None
                or not self.gate.may_act(self._state_time, now)):
            return
        if self.follower is not None and not self.follower.ready:
            return   # no weights yet: the learner's come on learner/weights
        obs = self._state.astype(np.float32)
        self._state = None  # each state is used once
        found, summary, may_act = self.tracker.observe(obs)
        for transition in found:
            # Every real move is kept (recorded, or learned by a fleet learner), learning or not.
            self.transition_pub.publish(transitions.to_message(transition.record(self.spec, self.bits)))
            if self.online is not None and self.online.explore:
                self.online.store(transition)
        if summary is not None:
            self._episode_over(summary)
        if not may_act:
            return
        if self.online is not None:
            action, q = self.online.act_with_values(obs)
        elif self.follower is not None:
            action, q = self.follower.act_with_values(obs)
        else:
            q = self.policy.q_values(obs[None])[0]
            action = int(q.argmax())
        self.action_pub.publish(UInt8(data=action))   # first: the robot waits for it; the rest is for viewers
        self.q_pub.publish(self._q_message(q))
        self.tracker.acted(obs, action)
        self.gate.sent(now)
        self.actions += 1
        self._latencies.append(time.monotonic() - self._state_time)

    def _q_message(self, q):
        from std_msgs.msg import MultiArrayDimension, MultiArrayLayout
        msg = ifc.Q_VALUES.msg_type(layout=MultiArrayLayout(
            dim=[MultiArrayDimension(label="headings", size=len(q), stride=len(q))]))
        msg.data = [float(v) for v in q]
        return msg

    def _episode_over(self, summary) -> None:
        info = {"episode": summary.index, "outcome": summary.outcome, "steps": summary.steps,
                "return": round(summary.ret, 3)}
        if self.online is not None:
            learning, epsilon = self.online.explore, self.online.epsilon  # what this episode ran with
            checkpoint_due = self.online.episode_ended()
            info.update(learning=learning, epsilon=round(epsilon, 4), training_episodes=self.online.episodes,
                        transitions=self.online.transitions, updates=self.online.learner.updates)
            if checkpoint_due:
                self._save(self.run_dir / "checkpoints" / f"real_episode_{self.online.episodes:05d}.pt")
                self._save(self.run_dir / "policy.pt")
        elif self.follower is not None:
            f = self.follower
            info.update(learning=f.explore, epsilon=round(f.epsilon, 4), weights_version=f.version,
                        weights_run=f"{f.run:x}" if f.run is not None else None)
            f.episode_ended()
            info["training_episodes"] = f.episodes
        # Logged first: whoever hears the report (bringup counting episodes) finds the line before it.
        self.get_logger().info(f"episode {summary.index}: {summary.outcome} after {summary.steps} moves")
        self.episode_pub.publish(String(data=json.dumps(info)))

    def _report(self) -> diagnostics.Status:
        latencies, self._latencies = self._latencies, []
        values = {"mode": self.p.mode, "episode": self.tracker.episode, "steps": self.tracker.steps,
                  "actions": self.actions, "paused": self.paused, "bridge": self._bridge_status,
                  "state to action ms": round(1000 * latencies[-1], 3) if latencies else None,
                  "state to action max ms": round(1000 * max(latencies), 3) if latencies else None}
        learner = self.online or self.follower
        if learner is not None:
            values.update(learning=learner.explore, epsilon=learner.epsilon)
        if self.follower is not None:
            values["weights version"] = self.follower.version
        level, message = diagnostics.OK, f"episode {self.tracker.episode}, {self.actions} actions"
        if self.follower is not None and not self.follower.ready:
            level, message = diagnostics.WARN, "waiting for the fleet learner's weights"
        elif self.hold.latched == ifc.FIREBIRD_ESTOP:
            level, message = diagnostics.WARN, "paused: the emergency stop is engaged"
        elif self.hold.latched is not None:
            level, message = diagnostics.WARN, f"paused: the bridge is {self.hold.latched}"
        elif self.paused:
            level, message = diagnostics.WARN, "paused"
        return diagnostics.status(self.get_name(), level, message, values)

    def _save(self, path: Path) -> None:
        o = self.online
        meta = {**self.metadata, "online": {"real_episodes": o.episodes, "transitions": o.transitions,
                                            "updates": o.learner.updates, "started_from": self.p.policy or None},
                "git_revision": checkpoint.git_revision(), "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        checkpoint.save(path, o.learner.online.state_dict(), meta)

    def close(self) -> None:
        self._detach()
        if self.online is not None and self.online.transitions:
            self._save(self.run_dir / "policy.pt")


def main(args=None) -> int:
    return plumbing.run(AgentNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
