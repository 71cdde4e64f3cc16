"""onboard_perception: the robot's own camera in, a local observation in the robot's frame out.

Reads ``onboard/camera_info`` (latched: the intrinsics) and ``onboard/image_raw`` (bgr8 or
rgb8); publishes ``onboard/observation`` (nav_msgs/OccupancyGrid in frame ``base_link``: -1
unseen, 0 free floor, 100 a block or off the board; stamped as its frame) for the mapper.
The work is :class:`gridnav_perception.onboard.OnboardPerception`, with the mount and settings
of config/onboard.yaml; this file moves messages.

Bad input is one line per kind (throttled) and no observation, so the mapper publishes no
new state and the agent sends no action: the robot stays stopped. A missing camera_info
(frames but no intrinsics), an inconsistent one, a frame of another size, a mount that sees no
floor, a camera that stops (no frame for ``frame_timeout_s``): each says what is wrong, on
the log and on /diagnostics.
"""

from __future__ import annotations

import array
import time

from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from gridnav_core import diagnostics, image, interfaces as ifc
from gridnav_core.node import LogThrottle, publish_diagnostics, run, throttled

from .onboard import Intrinsics, Mount, OnboardInputError, OnboardPerception, Settings

NODE_NAME = "onboard_perception"
LOCAL_FRAME = "base_link"


class OnboardPerceptionNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.settings = Settings.from_config()
        self.mount = Mount.from_config()
        self.throttle = LogThrottle(self.settings.log_throttle_s)
        self.core: OnboardPerception | None = None
        self.problem: tuple[str, str] | None = None   # (kind, sentence) of what stops observations now
        self._info: CameraInfo | None = None           # stored by the callbacks, read by the timer
        self._frame: Image | None = None
        self._last_frame_at: float | None = None
        self.frames = self.observations = 0
        self.rejected: dict[str, int] = {}
        self.pub = self.create_publisher(OccupancyGrid, ifc.ONBOARD_OBSERVATION.name, ifc.ONBOARD_OBSERVATION.pub_qos())
        self.create_subscription(CameraInfo, ifc.ONBOARD_CAMERA_INFO.name, self._on_info,
                                 ifc.ONBOARD_CAMERA_INFO.sub_qos())
        sub = self.create_subscription(Image, ifc.ONBOARD_IMAGE.name, self._on_frame, ifc.ONBOARD_IMAGE.sub_qos())
        self.image_topic = sub.topic_name
        self.create_timer(0.01, self._on_tick)
        self._fps = diagnostics.RateMeter()
        publish_diagnostics(self, self.settings.diagnostics_period_s, self._report)
        self.get_logger().info(f"on-board perception: mount {self.mount.height_m:g} m up, {self.mount.ahead_m:g} m "
                               f"ahead, {self.mount.tilt_deg:g} deg down; waiting for {self.image_topic} and its "
                               "camera_info")

    # -------------------------------------------------------------- callbacks: store
    def _on_info(self, msg: CameraInfo) -> None:
        self._info = msg

    def _on_frame(self, msg: Image) -> None:
        self._frame = msg
        self._last_frame_at = time.monotonic()

    # -------------------------------------------------------------- the timer: act
    def _refuse(self, kind: str, text: str) -> None:
        self.problem = (kind, text)
        self.rejected[kind] = self.rejected.get(kind, 0) + 1
        throttled(self, self.throttle, kind, f"{text}; no observation (the robot stays stopped)", error=True)

    def _on_tick(self) -> None:
        info, self._info = self._info, None
        if info is not None:
            self._take_info(info)
        frame, self._frame = self._frame, None
        now = time.monotonic()
        if frame is None:
            if self._last_frame_at is not None and now - self._last_frame_at > self.settings.frame_timeout_s:
                self._refuse("stopped", f"no frame on {self.image_topic} for {now - self._last_frame_at:.1f} s: "
                             "has the camera stopped?")
            return
        self.frames += 1
        if self.problem is not None and self.problem[0] == "stopped":
            self.get_logger().info(f"frames on {self.image_topic} again")
            self.problem = None
        if self.core is None:
            if self.problem is None or self.problem[0] not in ("camera_info", "mount"):
                self._refuse("no camera_info", f"a frame but no camera_info on {ifc.ONBOARD_CAMERA_INFO.name}: the "
                             "intrinsics are needed to read the floor")
            else:
                self._refuse(*self.problem)
            return
        try:
            bgr = image.to_bgr(frame)
            labels = self.core.observe(bgr[:, :, ::-1])
        except image.ImageError as exc:
            self._refuse(exc.kind, f"{self.image_topic}: {exc}")
            return
        except OnboardInputError as exc:
            self._refuse(exc.kind, f"{self.image_topic}: {exc}")
            return
        if self.problem is not None and self.problem[0] not in ("camera_info", "mount"):
            self.problem = None
        self.pub.publish(self._grid_message(labels, frame.header.stamp))
        self.observations += 1

    def _take_info(self, msg: CameraInfo) -> None:
        try:
            intrinsics = Intrinsics.from_camera_info(msg.width, msg.height, list(msg.k), list(msg.d),
                                                     msg.distortion_model)
            core = OnboardPerception(intrinsics, self.mount, self.settings)
        except OnboardInputError as exc:
            self.core = None
            self._refuse(exc.kind, str(exc))
            return
        first = self.core is None
        self.core, self.problem = core, None
        if first:
            self.get_logger().info(f"camera_info: {intrinsics.width}x{intrinsics.height}, fx {intrinsics.k[0]:.1f}; "
                                   f"{int(core.usable.sum())} of {len(core.points)} floor samples in view")

    def _grid_message(self, labels, stamp) -> OccupancyGrid:
        g = self.core.grid
        msg = OccupancyGrid()
        msg.header.stamp = stamp
        msg.header.frame_id = LOCAL_FRAME
        msg.info.map_load_time = stamp
        msg.info.resolution = float(g.resolution)
        msg.info.width, msg.info.height = g.cols, g.rows
        msg.info.origin.position.x, msg.info.origin.position.y = g.origin
        msg.info.origin.orientation.w = 1.0
        msg.data = array.array("b", labels.tobytes())
        return msg

    def _report(self) -> diagnostics.Status:
        values = {"frames": self.frames, "observations": self.observations,
                  "fps": self._fps.rate(self.frames), "camera_info": self.core is not None,
                  **{f"rejected {k}": v for k, v in sorted(self.rejected.items())}}
        if self.problem is not None:
            return diagnostics.status(self.get_name(), diagnostics.ERROR, self.problem[1], values)
        return diagnostics.status(self.get_name(), diagnostics.OK, f"{self.observations} observations", values)


def main(args=None) -> int:
    return run(OnboardPerceptionNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
