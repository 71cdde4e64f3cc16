"""sim: the arena, its overhead camera and the robot in one node, standing in for the real arena.

Publishes ``camera/image_raw`` from a timer at ``camera_rate``: what an
overhead camera sees. The episodes' layouts come from
:class:`~gridnav_sim.layouts.LayoutSampler`. Topic types and QoS are those of
:mod:`gridnav_core.interfaces` (docs/interfaces.md).

- ``mode: direct``: takes ``action`` and moves the robot one grid step by
  :meth:`GridSpec.transition` (:class:`~gridnav_sim.arena.GridArena`,
  animated over ``move_duration``), then publishes ``move_done`` as the
  bridge does.
- ``mode: serial``: opens a :class:`~gridnav_firebird.emulator.FirmwareEmulator`
  pseudo-terminal (printed as ``serial port: /dev/pts/N`` on stdout and
  latched on ``sim/serial_port``), reads it from a timer at ``poll_rate`` and
  moves the robot model only by the motor bytes that arrive
  (:class:`~gridnav_sim.physical.arena.ContinuousArena`).

Both arenas have one interface (:class:`~gridnav_sim.arena.Arena`); the mode
only decides where the input comes from. Each finished episode goes out on
``sim/episode`` (one JSON object). ``reset`` (std_srvs/Trigger) starts a new
episode. ``sim/pose`` and ``sim/grid_state`` are the ground truth of each
frame, for tests only: the pose as drawn, and the state of the cell that holds
its centre.

With ``camera: onboard`` (serial mode) the frames are the robot's own forward camera instead, on
``onboard/image_raw`` with ``onboard/camera_info``; each episode's start goes out on
``initial_pose`` and the mapper's ``robot_pose`` is held against the truth
(:mod:`gridnav_sim.onboard_view`).

Callbacks only store (the action, a refusal); timers act. The reset service
acts at once, since it must answer with the new episode.
"""

from __future__ import annotations

import json
import math
import time

import cv2
import numpy as np
from geometry_msgs.msg import Pose2D
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String, UInt32

from gridnav_core import camera_info, composition, diagnostics, image, interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_core.node import (LogThrottle, ParameterError, declare_parameters, log, publish_diagnostics, require, run,
                               throttled)
from gridnav_firebird.emulator import FirmwareEmulator

from .arena import WORLDS, Arena, ArenaBusy, EpisodeRecord, GridArena
from .layouts import LayoutSampler
from .physical.arena import ContinuousArena, WorldConfig
from .physical.camera import CameraModel, CameraNoise, marker_discs
from .planner import plan
from .scene import overhead_renderer
from .onboard_view import OnboardView

NODE_NAME = "sim"
PARAMETER_FILE = "sim.yaml"
MODES = ("direct", "serial")
CAMERAS = ("overhead", "onboard")

DESCRIPTIONS = {
    "scenario": "scenario of Tables II-IV: fixed-fixed, fixed-dynamic or dynamic-dynamic",
    "obstacles": "obstacles per layout: an integer or 'random'",
    "layout_seed": "seed of what a fixed-* scenario keeps fixed",
    "seed": "seed of the episodes' layouts and of the physical robot's and camera's noise; -1: fresh",
    "mode": "direct: take /action and move one grid step; serial: move by the bytes on the pseudo-terminal",
    "world": "grid: ideal motion and camera; physical: the noisy robot, footprint collisions, noisy camera",
    "camera_rate": "camera frames per second (wall time) on /camera/image_raw (onboard/image_raw)",
    "camera": "overhead: the arena's camera on camera/image_raw; onboard: the robot's own forward camera on "
              "onboard/image_raw (serial mode only)",
    "time_scale": "speed-up of the world against the wall clock (the bridge's durations must be divided by it)",
    "auto_reset": "start the next episode by itself reset_pause after one ends",
    "reset_pause": "seconds (at time_scale 1) the end of an episode stays in view before the next starts",
    "max_episodes": "episodes after which auto_reset stops (0: no limit)",
    "move_duration": "direct mode: seconds (at time_scale 1) a move is animated over; 0 jumps",
    "poll_rate": "serial mode: reads of the pseudo-terminal per second (at least 100)",
    "firmware_command_timeout_s": "serial mode: the emulated firmware stops the motors after this many seconds "
                                  "without a byte while they run (wall clock); 0: never, as the stock firmware",
    "log_throttle_s": "seconds between two log lines about the same kind of refused input",
    "diagnostics_period_s": "seconds between two /diagnostics reports; 0: none",
}


class _ActionInput:
    """Direct mode: ``action`` messages, stored by the callback and played by the tick."""

    def __init__(self, node: "SimNode"):
        self.node = node
        self.pending: int | None = None
        node.create_subscription(ifc.ACTION.msg_type, ifc.ACTION.name, self._on_action, ifc.ACTION.sub_qos())

    def _on_action(self, msg) -> None:
        node, action = self.node, int(msg.data)
        if not 0 <= action < node.spec.n_actions:
            node.refuse("range", f"refused action {action}: out of range, headings are 0..{node.spec.n_actions - 1} "
                        f"({', '.join(node.spec.headings)})", error=True)
        elif node.arena.done:
            node.refuse("over", f"refused action {action}: episode {node.arena.episode} is over; "
                        "the next starts on /reset or by auto_reset")
        elif node.arena.busy or self.pending is not None:
            node.refuse("busy", f"refused action {action}: a move is in progress; wait for /move_done")
        else:
            self.pending = action

    def feed(self, now: float, arena: GridArena) -> None:
        if self.pending is not None:
            action, self.pending = self.pending, None
            try:
                arena.act(now, action)
            except ArenaBusy as exc:  # the episode ended or was reset since the callback
                self.node.refuse("busy", f"refused action {action}: {exc}")

    def clear(self) -> None:
        self.pending = None

    def close(self) -> None:
        pass


class _SerialInput:
    """Serial mode: motor bytes on the emulated firmware's pseudo-terminal, stamped by the read."""

    def __init__(self, node: "SimNode"):
        self.emulator = FirmwareEmulator(command_timeout_s=node.params.firmware_command_timeout_s)
        self.device_path = self.emulator.device_path
        pub = node.create_publisher(String, ifc.SIM_SERIAL_PORT.name, ifc.SIM_SERIAL_PORT.pub_qos())
        pub.publish(String(data=self.device_path))
        print(f"serial port: {self.device_path}", flush=True)

    def feed(self, now: float, arena: ContinuousArena) -> None:
        for stamp, command in self.emulator.poll(now):
            arena.command(stamp, command)

    def clear(self) -> None:
        pass

    def close(self) -> None:
        self.emulator.close()


class SimNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETER_FILE, DESCRIPTIONS, any_type=("obstacles",))
        self.params = p
        self._check(p)
        self.throttle = LogThrottle(p.log_throttle_s)
        cv2.setNumThreads(1)  # small images; worker threads only add jitter on shared cores
        self.spec = GridSpec.from_config()
        try:
            obstacles = self.spec.check_scenario(p.scenario, p.obstacles)
        except ValueError as exc:
            raise ParameterError(f"{NODE_NAME}: {exc}") from None
        seed = None if p.seed < 0 else p.seed
        self.sampler = LayoutSampler(self.spec, p.scenario, obstacles, p.layout_seed, seed)
        robot_seed, camera_seed = np.random.SeedSequence(seed).spawn(2)
        self.camera = CameraModel(CameraNoise.from_config(p.world), seed=camera_seed)
        self.renderer = overhead_renderer(self.spec)   # arena.yaml's camera geometry; by default the plan
        self.scale = p.time_scale
        self.pause_s = max(p.reset_pause / self.scale, 3.0 / p.camera_rate)
        now = time.monotonic()
        if p.mode == "serial":
            self.arena: Arena = ContinuousArena(self.spec, WorldConfig.from_config(p.world), seed=robot_seed,
                                                time_scale=self.scale, start_time=now,
                                                count_turns=p.camera == "onboard")
        else:
            self.arena = GridArena(self.spec, p.move_duration / self.scale, label=p.world)
        self.episodes = 0              # episodes started
        self.finished = 0              # episodes ended
        self.moves_done = 0            # direct mode: the /move_done count
        self.frames = 0                # camera frames rendered
        self._reset_at: float | None = None
        self._last_frame = now
        self._closed = False
        # The sim is the robot here: when its supervisor dies, it stays this long (seconds) so the
        # bridge's parting stop byte still reaches its serial line, as it would a real robot's.
        self.orphan_grace_s = 1.0 if p.mode == "serial" else 0.0

        # The on-board camera (camera: onboard): the robot's view, the initial poses, the pose error.
        self.onboard = OnboardView(self, self.spec, self.camera) if p.camera == "onboard" else None
        image_topic = ifc.ONBOARD_IMAGE if self.onboard is not None else ifc.CAMERA_IMAGE
        self.pub_image = self.create_publisher(Image, image_topic.name, image_topic.pub_qos())
        # A perception node of this process (a container) takes the frame as an array, not a message.
        self.image_topic = self.pub_image.topic_name
        self._withdraw_frames = composition.offer(self.image_topic)
        # The sim's own camera's K and D (config/arena.yaml's overhead_camera), as a camera node publishes its file's
        self.pub_info = self.create_publisher(CameraInfo, ifc.CAMERA_INFO.name, ifc.CAMERA_INFO.pub_qos())
        self.camera_info = _camera_info(self.renderer)
        self.pub_pose = self.create_publisher(Pose2D, ifc.SIM_POSE.name, ifc.SIM_POSE.pub_qos())
        self.pub_state = self.create_publisher(ifc.SIM_GRID_STATE.msg_type, ifc.SIM_GRID_STATE.name,
                                               ifc.SIM_GRID_STATE.pub_qos())
        self.pub_episode = self.create_publisher(String, ifc.SIM_EPISODE.name, ifc.SIM_EPISODE.pub_qos())
        self.pub_done = None
        self.create_service(ifc.RESET.srv_type, ifc.RESET.name, self._on_reset)
        self.create_service(ifc.ABORT_EPISODE.srv_type, ifc.ABORT_EPISODE.name, self._on_abort)
        if p.mode == "direct":
            self.pub_done = self.create_publisher(UInt32, ifc.MOVE_DONE.name, ifc.MOVE_DONE.pub_qos())
            self.pub_done.publish(UInt32(data=0))  # latched baseline, as the bridge's
            self.input = _ActionInput(self)
        else:
            self.input = _SerialInput(self)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / p.poll_rate, self._on_tick, clock=steady)
        self.create_timer(1.0 / p.camera_rate, self._on_frame, clock=steady)
        self._fps = diagnostics.RateMeter()
        publish_diagnostics(self, p.diagnostics_period_s, self._report)
        source = (f"serial port {self.input.device_path}" if p.mode == "serial" else "actions on /action")
        self.get_logger().info(
            f"sim: mode {p.mode}, world {p.world}, scenario {p.scenario} with {obstacles} obstacles, "
            f"camera {p.camera_rate:g} Hz, time scale {self.scale:g}; {source}")
        self._start_episode(now)

    @staticmethod
    def _check(p) -> None:
        require(p.mode in MODES, NODE_NAME, f"mode must be one of {', '.join(MODES)}, got {p.mode!r}")
        require(p.world in WORLDS, NODE_NAME, f"world must be one of {', '.join(WORLDS)}, got {p.world!r}")
        require(p.camera in CAMERAS, NODE_NAME, f"camera must be one of {', '.join(CAMERAS)}, got {p.camera!r}")
        require(p.camera != "onboard" or p.mode == "serial", NODE_NAME,
                "camera onboard needs mode serial (the bridge plays turn, look, drive)")
        for name in ("camera_rate", "time_scale", "poll_rate", "log_throttle_s"):
            value = getattr(p, name)
            require(math.isfinite(value) and value > 0, NODE_NAME, f"{name} must be a positive number, got {value}")
        for name in ("reset_pause", "move_duration", "firmware_command_timeout_s"):
            value = getattr(p, name)
            require(math.isfinite(value) and value >= 0, NODE_NAME,
                    f"{name} must be a number of seconds >= 0, got {value}")
        require(p.poll_rate >= 100, NODE_NAME,
                f"poll_rate must be at least 100 Hz (the bridge times bytes to 10 ms), got {p.poll_rate:g}")
        require(p.max_episodes >= 0, NODE_NAME, f"max_episodes must be 0 (no limit) or more, got {p.max_episodes}")

    def refuse(self, kind: str, text: str, error: bool = False) -> None:
        """A refused input: at most one line per kind and log_throttle_s."""
        throttled(self, self.throttle, kind, text, error)

    # ------------------------------------------------------------ episodes
    def _start_episode(self, now: float) -> dict:
        agents, masks = self.sampler.sample(1)
        start = self.spec.cell(agents[0])
        obstacles = [self.spec.cell(i) for i in np.flatnonzero(masks[0])]
        optimal = plan(self.spec, start, obstacles).cost
        self.episodes += 1
        self.arena.start(now, self.episodes, start, obstacles, optimal)
        self.input.clear()
        self._reset_at = None
        layout = {"episode": self.episodes, "start": list(start), "obstacles": sorted(map(list, obstacles)),
                  "optimal_cost": optimal}
        self.get_logger().info(f"episode {self.episodes}: start {start}, obstacles {sorted(obstacles)}, "
                               f"optimal cost {optimal:.2f}")
        if self.onboard is not None:
            self.onboard.episode_started(self.arena.shown_pose())
        return layout

    def _finish_episode(self, record: EpisodeRecord, now: float) -> None:
        self.finished += 1
        if self.onboard is not None:
            record.extra.update(self.onboard.episode_errors())
        self.pub_episode.publish(String(data=json.dumps(record.to_dict())))
        self.get_logger().info(f"episode {record.episode}: {record.outcome} after {record.moves} moves, "
                               f"cost {record.cost:.2f} (optimal {record.optimal_cost:.2f})")
        limit = self.params.max_episodes
        if not self.params.auto_reset:
            return
        if limit and self.finished >= limit:
            self.get_logger().info(f"max_episodes ({limit}) reached: no more episodes start by themselves")
            return
        self._reset_at = now + self.pause_s

    def _on_abort(self, request, response):
        """A fault cut the episode off (bringup's call when the bridge fails): reported, never scored."""
        now = time.monotonic()
        self._advance(now)   # whatever ended on its own before the fault is scored as it ended
        record = self.arena.abort(now, "stopped by bringup: a fault of the graph (see its log)")
        self._reset_at = None   # the graph is going down; the next episode starts on reset
        response.success = True
        if record is None:
            response.message = f"episode {self.arena.episode} had already ended"
        else:
            self.finished += 1
            self.pub_episode.publish(String(data=json.dumps(record.to_dict())))
            self.get_logger().warning(f"episode {record.episode}: aborted after {record.moves} moves (not scored)")
            response.message = json.dumps(record.to_dict())
        return response

    def _on_reset(self, request, response):
        layout = self._start_episode(time.monotonic())
        response.success = True
        response.message = json.dumps(layout)
        return response

    # -------------------------------------------------------------- timers
    def _on_tick(self) -> None:
        now = time.monotonic()
        self.input.feed(now, self.arena)
        self._advance(now)
        if self.onboard is not None and not self.arena.done:
            self.onboard.compare(self.arena)
        if self._reset_at is not None and now >= self._reset_at:
            self._start_episode(now)

    def _advance(self, now: float) -> None:
        """Move the world on to ``now``; publish finished moves (direct mode) and a finished episode."""
        step = self.arena.advance(now)
        if step.moves:
            self.moves_done += step.moves
            self.pub_done.publish(UInt32(data=self.moves_done))
        if step.record is not None:
            self._finish_episode(step.record, now)

    def _on_frame(self) -> None:
        now = time.monotonic()
        self._advance(now)   # the frame shows the world as it is now
        pose = self.arena.shown_pose()
        if self.onboard is not None:
            if self.onboard.render(pose, self.arena.obstacles, self.get_clock().now(), self.pub_image):
                self.frames += 1
            self.pub_pose.publish(Pose2D(x=float(pose.x), y=float(pose.y),
                                         theta=float(math.remainder(pose.heading, 2 * math.pi))))
            return
        frame = self.renderer.render(pose.x, pose.y, pose.heading, self.arena.obstacles)
        self.frames += 1
        dt = (now - self._last_frame) * self.scale
        self._last_frame = now
        frame = self.camera.apply(frame, dt, marker_discs(self.renderer, *pose), self.renderer.style.robot_body_rgb)
        bgr = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
        stamp = self.get_clock().now()
        try:
            handed = composition.deliver(self.image_topic, bgr, stamp.nanoseconds)
        except Exception as exc:   # noqa: BLE001 - a node of this process failed on the frame; the sim goes on
            handed = 1
            self.get_logger().error(f"a node of this process failed on {self.image_topic}: {type(exc).__name__}: "
                                    f"{exc}", throttle_duration_sec=5.0)
        if not handed or composition.readers_elsewhere(self.image_topic, self.pub_image.get_subscription_count()):
            msg = Image()
            msg.header.stamp = stamp.to_msg()
            msg.header.frame_id = "arena_camera"
            image.fill(msg, bgr, "bgr8")
            self.pub_image.publish(msg)
        if self.pub_info.get_subscription_count():
            info = self.camera_info
            header = Image().header
            header.stamp, header.frame_id = stamp.to_msg(), "arena_camera"
            self.pub_info.publish(CameraInfo(header=header, height=bgr.shape[0], width=bgr.shape[1],
                                             distortion_model=info.distortion_model, d=list(info.d), k=list(info.k),
                                             r=list(info.r), p=list(info.p)))
        theta = math.remainder(pose.heading, 2 * math.pi)   # (-pi, pi], like perception's
        self.pub_pose.publish(Pose2D(x=float(pose.x), y=float(pose.y), theta=float(theta)))
        spec = self.spec
        self.pub_state.publish(ifc.state_message(self.arena.shown_state(), spec.rows, spec.cols, spec.bits_per_cell))

    def _report(self) -> diagnostics.Status:
        p, arena = self.params, self.arena
        values = {"mode": p.mode, "world": p.world, "scenario": p.scenario, "episode": arena.episode,
                  "moves": arena.moves, "episode over": arena.done, "episodes finished": self.finished,
                  "fps": self._fps.rate(self.frames), "time_scale": self.scale}
        if self.onboard is not None:
            values.update(self.onboard.report())
        if p.mode == "serial":
            values["serial port"] = self.input.device_path
        else:
            values["moves done"] = self.moves_done   # the /move_done count
        message = f"episode {arena.episode}: " + ("over" if arena.done else f"{arena.moves} moves")
        return diagnostics.status(self.get_name(), diagnostics.OK, message, values)

    # ------------------------------------------------------------ shutdown
    def close(self) -> None:
        """Close the pseudo-terminal (the bridge sees the cable pulled); gridnav_core.node.run calls this."""
        self._withdraw_frames()
        if self.onboard is not None:
            self.onboard.close()
        if self._closed:
            return
        self._closed = True
        path = getattr(self.input, "device_path", None)
        self.input.close()
        if path:
            log(self, f"closed serial port {path}")


def _camera_info(renderer) -> camera_info.CameraInfo:
    """The K and D of the sim's overhead camera; the plan renderer of an arena file without a camera has none."""
    camera = getattr(renderer, "camera", None)
    if camera is None:
        return camera_info.CameraInfo.uncalibrated(renderer.style.width, renderer.style.height)
    return camera_info.CameraInfo.from_mapping(camera.camera_info(), "the sim's overhead camera")


def main(args=None) -> int:
    return run(SimNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
