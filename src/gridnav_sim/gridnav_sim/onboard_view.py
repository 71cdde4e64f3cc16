"""The sim's on-board camera (``camera: onboard``): the robot's own view, its start poses, its pose error.

A part of the sim node, not a node: it renders the forward camera of config/onboard.yaml
(gridnav_sim.scene with the camera on the robot, the blocks as tall as the visibility model
has them) on ``onboard/image_raw``, latches its intrinsics on ``onboard/camera_info``,
publishes each episode's start on ``initial_pose`` (the mapper starts a new map from it, as a
person who puts a real robot down would tell it), and holds the mapper's estimate
(``robot_pose``) against the truth: the position and heading error of each rest of the robot
(:class:`RestingPoseError`), on the sim's /diagnostics and in each episode's record
(``pose_error_cells``, the last one; ``pose_error_max_cells`` and ``heading_error_max_deg``
over the episode). In world physical the frame is rendered from the robot's true continuous
pose and goes through the world's camera model (sensor noise, blur, the light drifting:
config/arena.yaml ``camera.physical``), so the drift, slip and turn errors of the physical
robot and a real camera's picture both reach on-board perception and the mapper.

A frame costs about 80 ms (docs/results/onboard.md): it is rendered on a thread of its own, one
at a time, so the sim's timers (the serial line's reads, which time the robot's moves) are not
held up by it; a frame asked for while one is being rendered is skipped.
"""

from __future__ import annotations

import math
import threading
import time

import cv2
import numpy as np
from geometry_msgs.msg import Pose2D
from sensor_msgs.msg import CameraInfo, Image

from gridnav_core import image, interfaces as ifc
from gridnav_core.gridworld import GridSpec

from .render import RenderStyle
from .scene import Lens, OverheadView, PinholeCamera, SceneRenderer, SceneStyle
from .physical.camera import CameraModel
from .visibility import OnboardCamera

FRAME_ID = "onboard_camera"


def camera_info_message(info: dict, frame_id: str = FRAME_ID) -> CameraInfo:
    """A sensor_msgs/CameraInfo of :meth:`PinholeCamera.camera_info`'s dict."""
    msg = CameraInfo()
    msg.header.frame_id = frame_id
    msg.width, msg.height = info["image_width"], info["image_height"]
    msg.distortion_model = info["distortion_model"]
    msg.d = [float(v) for v in info["distortion_coefficients"]["data"]]
    msg.k = [float(v) for v in info["camera_matrix"]["data"]]
    msg.r = [float(v) for v in info["rectification_matrix"]["data"]]
    msg.p = [float(v) for v in info["projection_matrix"]["data"]]
    return msg


class OnboardRenderer:
    """The robot's own view (no ROS): RGB frames of config/onboard.yaml's camera on a robot at a pose."""

    def __init__(self, spec: GridSpec, camera: OnboardCamera | None = None):
        self.spec = spec
        self.camera = camera or OnboardCamera.from_config()
        c, style = self.camera, RenderStyle.from_config()
        self.lens = Lens.from_hfov(c.width_px, c.height_px, c.hfov_deg)
        overhead = OverheadView.from_config().camera(spec, c.cell_size_m, style.width, style.height, style.margin_px)
        self.renderer = SceneRenderer(spec, overhead, c.cell_size_m, style,
                                      SceneStyle.from_config(obstacle_height_m=c.obstacle_height_m))

    def pinhole(self, x: float, y: float, heading: float) -> PinholeCamera:
        c, m = self.camera, self.camera.cell_size_m
        return PinholeCamera.on_robot(self.lens, x * m, y * m, heading, height_m=c.height_m, ahead_m=c.ahead_m,
                                      pitch_deg=c.tilt_deg)

    def camera_info(self) -> dict:
        """The intrinsics as camera_info_manager writes them (the same from every pose)."""
        return self.pinhole(0.5, 0.5, 0.0).camera_info(FRAME_ID)

    def render(self, x: float, y: float, heading: float, obstacles) -> np.ndarray:
        """(H, W, 3) RGB: what the camera of a robot centred at (x, y) cells facing ``heading`` sees."""
        return self.renderer.render(x, y, heading, obstacles, camera=self.pinhole(x, y, heading), draw_robot=False)


class RestingPoseError:
    """The mapper's estimate against the truth, once per rest of the robot (no ROS).

    While the robot stands still the truth does not change, but the estimates arriving can be
    older than the move just ended (the mapper has not heard of it yet); the last one before
    the robot moves again is the mapper's settled view of that rest, since the next move is
    chosen from the state the mapper published with it. So each rest's error is that of its
    last estimate, taken when the robot starts moving; the rest after the last move is not
    scored (the episode is over before the mapper can have heard of that move).
    """

    def __init__(self):
        self._initial: tuple[float, float, float] | None = None
        self._acknowledged = False   # the mapper took this episode's initial pose
        self._resting: tuple[float, float] | None = None   # this rest's error so far
        self.errors: list[tuple[float, float]] = []   # (cells, degrees) this episode, one per rest
        self.last_error: tuple[float, float] | None = None
        self.max_error_cells = 0.0   # over the run

    def episode_started(self, initial: tuple[float, float, float]) -> None:
        self._initial = initial
        self._acknowledged = False
        self._resting = None
        self.errors = []

    def tick(self, estimate: tuple[float, float, float] | None, stopped: bool, truth) -> None:
        """One sim tick: the estimate come since the last one (or None), and the robot's state."""
        if self._initial is None:
            return
        if estimate is not None and not self._acknowledged:
            # Estimates of the episode before may still be on their way: the mapper's first of this
            # episode is the initial pose itself.
            self._acknowledged = all(abs(a - b) < 1e-4 for a, b in zip(estimate, self._initial))
        if not self._acknowledged:
            return
        if stopped:
            if estimate is not None:
                cells = math.hypot(estimate[0] - truth.x, estimate[1] - truth.y)
                degrees = abs(math.degrees(math.remainder(estimate[2] - truth.heading, 2 * math.pi)))
                self._resting = (cells, degrees)
        elif self._resting is not None:   # the robot moves on: the rest's last estimate is its error
            self.last_error, self._resting = self._resting, None
            self.errors.append(self.last_error)
            self.max_error_cells = max(self.max_error_cells, self.last_error[0])

    def episode_errors(self) -> dict:
        if not self.errors:
            return {"pose_error_cells": None, "pose_error_max_cells": None, "heading_error_max_deg": None}
        return {"pose_error_cells": round(self.errors[-1][0], 4),
                "pose_error_max_cells": round(max(e[0] for e in self.errors), 4),
                "heading_error_max_deg": round(max(e[1] for e in self.errors), 2)}


class OnboardView:
    """The sim node's on-board camera: frames on a thread of their own, the initial poses, the pose error.

    ``camera`` is the sim world's camera model (config/arena.yaml ``camera``): in world physical
    each frame goes through it (sensor noise, blur, the light drifting), as a real camera's would;
    the grid world's is ideal and leaves the frame as rendered."""

    def __init__(self, node, spec: GridSpec, camera: CameraModel | None = None):
        self.node, self.spec = node, spec
        self.view = OnboardRenderer(spec)
        self.camera = None if camera is None or camera.noise.is_ideal else camera
        self._last_frame_at: float | None = None   # monotonic, of the frame before (the light's drift)
        info = self.view.camera_info()
        pub_info = node.create_publisher(CameraInfo, ifc.ONBOARD_CAMERA_INFO.name, ifc.ONBOARD_CAMERA_INFO.pub_qos())
        pub_info.publish(camera_info_message(info))
        self.pub_initial = node.create_publisher(Pose2D, ifc.INITIAL_POSE.name, ifc.INITIAL_POSE.pub_qos())
        node.create_subscription(Pose2D, ifc.ROBOT_POSE.name, self._on_estimate, ifc.ROBOT_POSE.sub_qos())
        self._busy = threading.Lock()
        self._estimate: tuple[float, float, float] | None = None   # stored by the callback
        self.pose_error = RestingPoseError()
        self._closed = False

    # ------------------------------------------------------------------ frames
    def render(self, pose, obstacles, stamp, pub) -> bool:
        """Start rendering the view from ``pose`` on the frame thread; False when one is still under way."""
        if self._closed or not self._busy.acquire(blocking=False):
            return False
        job = (float(pose.x), float(pose.y), float(pose.heading), tuple(obstacles), stamp, pub)
        threading.Thread(target=self._render, args=job, name="onboard-frame", daemon=True).start()
        return True

    def _render(self, x, y, heading, obstacles, stamp, pub) -> None:
        try:
            rgb = self.view.render(x, y, heading, obstacles)
            if self.camera is not None:   # (only this thread, one frame at a time, touches it)
                now = time.monotonic()
                dt = 0.0 if self._last_frame_at is None else now - self._last_frame_at
                self._last_frame_at = now
                rgb = self.camera.apply(rgb, dt * self.node.scale)
            msg = Image()
            msg.header.stamp = stamp.to_msg()
            msg.header.frame_id = FRAME_ID
            image.fill(msg, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), "bgr8")
            if not self._closed:
                pub.publish(msg)
        except Exception as exc:   # noqa: BLE001 - a frame lost is logged; the sim goes on
            self.node.get_logger().error(f"on-board frame failed: {type(exc).__name__}: {exc}",
                                         throttle_duration_sec=5.0)
        finally:
            self._busy.release()

    # ------------------------------------------------------------------ episodes and the pose error
    def episode_started(self, pose) -> None:
        theta = math.remainder(pose.heading, 2 * math.pi)
        initial = (float(pose.x), float(pose.y), float(theta))
        self.pose_error.episode_started(initial)
        self.pub_initial.publish(Pose2D(x=initial[0], y=initial[1], theta=initial[2]))

    def _on_estimate(self, msg: Pose2D) -> None:
        if math.isfinite(msg.x) and math.isfinite(msg.y) and math.isfinite(msg.theta):
            self._estimate = (msg.x, msg.y, msg.theta)

    def compare(self, arena) -> None:
        """The sim's tick, while an episode is under way: the newest estimate and the robot's state."""
        estimate, self._estimate = self._estimate, None
        robot = getattr(arena, "robot", None)
        if robot is not None:
            self.pose_error.tick(estimate, robot.stopped, robot.pose)

    def episode_errors(self) -> dict:
        return self.pose_error.episode_errors()

    def report(self) -> dict:
        last = self.pose_error.last_error
        return {"camera": "onboard", "pose error cells": None if last is None else round(last[0], 4),
                "heading error deg": None if last is None else round(last[1], 2),
                "pose error max cells": round(self.pose_error.max_error_cells, 4)}

    def close(self) -> None:
        self._closed = True
        if self._busy.acquire(timeout=2.0):   # a frame under way finishes first
            self._busy.release()
