"""The fleet ``learner`` node: the real transitions of several robots, one learner, weights for all.

    ros2 run gridnav_agent learner --ros-args -p robots:=[robot1,robot2] -p policy:=runs/transfer-sim/policy.pt

Each robot's graph runs under its own namespace on one ROS domain (``/robot1/agent/...``),
its agent in ``follow`` mode. The learner is told the robots' namespaces (``robots``) rather
than discovering them: it learns from exactly the robots it was given, says which of them it
has not heard, and a graph that happens to share the domain (a bag replay, a test bench)
does not feed it. It reads each robot's ``agent/transition`` and ``agent/episode``, keeps
one replay buffer (:class:`gridnav_agent.fleet.FleetLearner`: a training episode's
transitions are learned, a test episode's are not, a robot's half episode when it goes away
is), runs the agent's own online DQN updates, and broadcasts its newest weights on
``learner/weights`` (latched: an agent that starts or comes back gets the newest at once) with
a version counter and the network spec. ``learner/status`` says what it holds, per robot;
``learner/set_learning`` false freezes the weights for a test block. Types and QoS:
:mod:`gridnav_core.interfaces`.
"""

from __future__ import annotations

import array
import json
import math
import re
import time
from pathlib import Path

from rclpy.node import Node
from std_msgs.msg import MultiArrayDimension, MultiArrayLayout, String

from gridnav_core import diagnostics, interfaces as ifc, transitions
from gridnav_core import node as plumbing
from gridnav_core.gridworld import GridSpec

from . import checkpoint, weights as wmsg
from .devices import device_problem
from .fleet import FleetLearner
from .learner import DQNLearner, LearnerSettings
from .networks import build_featurizer, build_network, describe
from .online import OnlineLearner, OnlineSettings
from .policy import check_serves, load_network
from .presets import NetworkSpec, load_preset

DESCRIPTIONS = {
    "robots": "namespaces of the robots' graphs whose transitions are learned ('/' = the root namespace)",
    "policy": "start weights ('' = random weights of the preset); a learner's own policy.pt continues its run",
    "preset": "learner preset of config/agent.yaml: the network for random weights and the learning numbers",
    "run_dir": "where policy.pt and checkpoints/ go",
    "lr": "learning rate (0 = the preset's)",
    "batch_size": "batch size",
    "buffer_size": "replay capacity in transitions, shared by every robot",
    "learning_starts": "transitions before the first update",
    "updates_per_move": "gradient steps per real training transition",
    "checkpoint_every": "training episodes (all robots) between checkpoints; 0 = on exit only",
    "publish_period": "s: at most one weights broadcast per period, when there were updates",
    "robot_timeout": "s: a silent robot's held half episode is learned after this long",
    "start_learning": "learn from the start (false: frozen until learner/set_learning true, as a referee wants)",
    "seed": "seed of replay sampling",
    "device": "torch device",
    "threads": "torch threads",
    "diagnostics_period_s": "seconds between two /diagnostics reports; 0: none",
}
UPDATES_PER_TICK = 8      # gradient steps per 20 ms tick: learning never starves the callbacks
NAMESPACE = re.compile(r"^/?([A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*)?$")


def robot_names(given: list[str]) -> list[str]:
    """The robots' namespaces as labels: ``robot1``, ``fleet/robot2``, or ``/`` for the root."""
    names = []
    for raw in given:
        text = str(raw).strip()
        if not NAMESPACE.match(text):
            raise plumbing.ParameterError(f"learner: robots: {raw!r} is not a ROS namespace (like robot1 or /lab/robot2)")
        name = text.strip("/") or "/"
        if name in names:
            raise plumbing.ParameterError(f"learner: robots names {name!r} twice")
        names.append(name)
    if not names:
        raise plumbing.ParameterError("learner: robots must name at least one robot's namespace")
    return names


class LearnerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("learner", **kwargs)
        p = plumbing.declare_parameters(self, "learner.yaml", DESCRIPTIONS)
        self.p = p
        self._check(p)
        import torch
        torch.set_num_threads(p.threads)
        self.spec = GridSpec.from_config()
        robots = robot_names(p.robots)
        try:
            self.fleet = self._setup(p, robots)
        except (checkpoint.CheckpointError, ValueError) as exc:
            raise plumbing.ParameterError(str(exc)) from exc
        self.run_dir = Path(p.run_dir)
        self.throttle = plumbing.LogThrottle(5.0)
        self.weights_pub = self.create_publisher(ifc.WEIGHTS.msg_type, ifc.WEIGHTS.name, ifc.WEIGHTS.pub_qos())
        self.status_pub = self.create_publisher(ifc.LEARNER_STATUS.msg_type, ifc.LEARNER_STATUS.name,
                                                ifc.LEARNER_STATUS.pub_qos())
        self.topics = {}
        self._robot_subs = {}   # per robot: its transitions' and episodes' subscriptions
        for robot in robots:
            ns = "" if robot == "/" else robot
            topic = ifc.TRANSITION.absolute(ns)
            self.topics[robot] = topic
            self._robot_subs[robot] = (
                self.create_subscription(ifc.TRANSITION.msg_type, topic, lambda m, r=robot: self._on_transition(r, m),
                                         ifc.TRANSITION.sub_qos()),
                self.create_subscription(ifc.AGENT_EPISODE.msg_type, ifc.AGENT_EPISODE.absolute(ns),
                                         lambda m, r=robot: self._on_episode(r, m), ifc.AGENT_EPISODE.sub_qos()))
        self.create_service(ifc.LEARNER_SET_LEARNING.srv_type, ifc.LEARNER_SET_LEARNING.name, self._on_set_learning)
        self._last_publish = -math.inf
        self._last_status = None
        self._next_checkpoint = p.checkpoint_every
        self._publish_weights()                  # version 1 (or the run's next): the start weights, at once
        self.create_timer(0.02, self._on_tick)
        self.create_timer(1.0, self._on_second)
        self._on_second()
        plumbing.publish_diagnostics(self, p.diagnostics_period_s, self._report)
        f = self.fleet
        self.get_logger().info(
            f"learning for {len(robots)} robot(s) {', '.join(robots)} from {p.policy or 'random weights'} "
            f"({self.metadata.get('network_shape')}); weights run {f.run:x} version {f.version} on "
            f"{self.resolve_topic_name(ifc.WEIGHTS.name)}")

    @staticmethod
    def _check(p) -> None:
        name = "learner"
        plumbing.require(p.lr >= 0 and math.isfinite(p.lr), name, f"lr must be 0 (the preset's) or positive, got {p.lr}")
        for key in ("batch_size", "buffer_size", "threads"):
            plumbing.require(getattr(p, key) >= 1, name, f"{key} must be at least 1, got {getattr(p, key)}")
        for key in ("learning_starts", "updates_per_move", "checkpoint_every"):
            plumbing.require(getattr(p, key) >= 0, name, f"{key} must be 0 or more, got {getattr(p, key)}")
        for key in ("publish_period", "robot_timeout"):
            value = getattr(p, key)
            plumbing.require(math.isfinite(value) and value > 0, name,
                             f"{key} must be a positive number of seconds, got {value}")
        plumbing.require(bool(p.run_dir), name, "run_dir must name a folder for policy.pt and its checkpoints")
        problem = device_problem(p.device)
        plumbing.require(problem is None, name, problem or "")

    def _setup(self, p, robots) -> FleetLearner:
        self.preset = load_preset(p.preset)
        run = version = None
        if p.policy:
            net, payload = load_network(p.policy, p.device)   # every shape and value checked
            self.metadata = {k: v for k, v in payload["metadata"].items() if k not in ("online", "fleet")}
            check_serves(self.metadata, self.spec, p.policy)
            own = payload["metadata"].get("fleet") or {}
            if isinstance(own.get("run"), int) and isinstance(own.get("version"), int):
                run, version = own["run"], own["version"]    # a learner's own policy.pt: the same run goes on
        else:
            net = build_network(self.preset.network, self.spec)
            self.metadata = {"network": self.preset.network.to_dict(),
                             "network_shape": describe(self.preset.network, self.spec),
                             "grid": {"rows": self.spec.rows, "cols": self.spec.cols, "bits": list(self.spec.bits),
                                      "n_features": self.spec.n_features, "n_actions": self.spec.n_actions}}
        learner = DQNLearner(net, LearnerSettings.from_preset(self.preset, p.lr), p.device)
        featurize = build_featurizer(NetworkSpec.from_mapping(self.metadata["network"]), self.spec)
        online = OnlineLearner(self.spec, learner, OnlineSettings(
            0.0, 0.0, 0, p.batch_size, p.buffer_size, p.learning_starts, p.updates_per_move, 0, p.seed), featurize)
        return FleetLearner(self.spec, online, robots, self.preset.charge_goal_move, run=run, version=version or 0,
                            learning=p.start_learning)

    # -------------------------------------------------------------- callbacks
    def _on_transition(self, robot: str, msg) -> None:
        try:
            record = transitions.from_message(msg)
            self.fleet.receive(robot, record, time.monotonic())
        except transitions.TransitionError as exc:
            plumbing.throttled(self, self.throttle, f"bad-{robot}", f"{self.topics[robot]}: {exc}; ignored", error=True)

    def _on_episode(self, robot: str, msg) -> None:
        try:
            summary = json.loads(msg.data)
            int(summary["episode"])
        except (ValueError, KeyError, TypeError):
            plumbing.throttled(self, self.throttle, f"episode-{robot}",
                               f"{robot}: unreadable agent/episode message {msg.data[:200]!r}; ignored", error=True)
            return
        self.fleet.episode(robot, summary, time.monotonic())
        if self.p.checkpoint_every and self.fleet.training_episodes >= self._next_checkpoint:
            self._next_checkpoint = self.fleet.training_episodes + self.p.checkpoint_every
            n = self.fleet.training_episodes
            self._save(self.run_dir / "checkpoints" / f"fleet_episode_{n:05d}.pt")
            self._save(self.run_dir / "policy.pt")

    def _on_set_learning(self, request, response):
        f = self.fleet
        if request.data:
            f.learning = True
            response.message = f"learning; weights version {f.version}"
        else:
            paid = f.settle()              # the last training moves are learned before the freeze
            f.learning = False
            self._publish_weights()
            response.message = f"frozen at weights version {f.version} ({paid} owed updates paid first)"
        response.success = True
        self.get_logger().info(response.message)
        self._publish_status()
        return response

    def _on_tick(self) -> None:
        f = self.fleet
        f.update_some(UPDATES_PER_TICK)
        now = time.monotonic()
        if f.learning and now - self._last_publish >= self.p.publish_period and f.weights_due():
            self._publish_weights()

    def _on_second(self) -> None:
        now = time.monotonic()
        for robot, book in self.fleet.books.items():
            # Present once both of its agent's topics are matched here: an episode reported before
            # the episodes' subscription matched would be lost (a volatile topic).
            present = all(sub.get_publisher_count() > 0 for sub in self._robot_subs[robot])
            was = book.stats.present
            book.stats.present = present
            if was and not present:
                n = self.fleet.robot_lost(robot)
                self.get_logger().warning(f"{robot} left the graph" + (f"; learned its last {n} transitions" if n else ""))
            elif present and not was:
                self.get_logger().info(f"{robot} joined: its transitions come on {self.topics[robot]}")
            elif book.pending and book.stats.last_heard is not None and now - book.stats.last_heard > self.p.robot_timeout:
                n = self.fleet.robot_lost(robot)
                self.get_logger().warning(f"{robot} silent for {self.p.robot_timeout:g} s; "
                                          f"learned its held {n} transitions")
        self._publish_status()

    def _report(self) -> diagnostics.Status:
        s = self.fleet.status()
        absent = [name for name, r in s["robots"].items() if not r["present"]]
        values = {"weights version": s["version"], "learning": s["learning"], "updates": s["updates"],
                  "transitions": s["transitions"], "training episodes": s["training_episodes"],
                  "owed updates": s["owed_updates"], "robots absent": ", ".join(absent) or "none"}
        if absent:
            level, message = diagnostics.WARN, f"{len(absent)} of {len(s['robots'])} robots not in the graph"
        else:
            level, message = diagnostics.OK, f"weights version {s['version']}, {len(s['robots'])} robots"
        return diagnostics.status(self.get_name(), level, message, values)

    # ------------------------------------------------------------------ output
    def _publish_weights(self) -> None:
        data = self.fleet.next_weights(self.metadata)
        msg = ifc.WEIGHTS.msg_type(layout=MultiArrayLayout(dim=[
            MultiArrayDimension(label=wmsg.LABEL, size=len(data), stride=len(data))]))
        msg.data = array.array("B", data)
        self.weights_pub.publish(msg)
        self._last_publish = time.monotonic()

    def _publish_status(self) -> None:
        status = self.fleet.status()
        text = json.dumps(status, sort_keys=True)
        if text != self._last_status:
            self._last_status = text
            self.status_pub.publish(String(data=text))

    def _save(self, path: Path) -> None:
        f = self.fleet
        o = f.online
        meta = {**self.metadata,
                "online": {"real_episodes": f.training_episodes, "transitions": o.transitions,
                           "updates": o.learner.updates, "started_from": self.p.policy or None},
                "fleet": {"run": f.run, "version": f.version,
                          "robots": {n: b.stats.to_dict() for n, b in f.books.items()}},
                "git_revision": checkpoint.git_revision(), "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        checkpoint.save(path, o.learner.online.state_dict(), meta)

    def close(self) -> None:
        if self.fleet.online.transitions:
            self._save(self.run_dir / "policy.pt")
            plumbing.log(self, f"saved {self.run_dir / 'policy.pt'} (weights version {self.fleet.version}, "
                               f"{self.fleet.training_episodes} training episodes)")


def main(args=None) -> int:
    return plumbing.run(LearnerNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
