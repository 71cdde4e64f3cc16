"""perception: overhead camera images in, the grid state and the robot pose out.

Reads ``camera/image_raw`` (``bgr8`` or ``rgb8``; its reliability can be
overridden with the standard
``qos_overrides./camera/image_raw.subscription.reliability`` parameter) and
publishes ``grid_state`` (rows x cols x bits bytes of 0/1) and ``robot_pose``
(x, y in cell units, theta clockwise from north in radians): types and QoS in
:mod:`gridnav_core.interfaces`. A frame in which the robot is not found
publishes nothing. While someone reads ``perception/debug_image``, each frame
also goes out warped top-down with what was read drawn on it
(:func:`gridnav_perception.drawing.debug_view`); with no reader it costs
nothing. Its health (frames per second, rejected frames by kind) goes out on
``diagnostics``. The work is done by
:class:`gridnav_perception.extractor.GridExtractor`; this file only moves
messages.
"""

from __future__ import annotations

import math
import time

import cv2
from geometry_msgs.msg import Pose2D
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import Image

import numpy as np

from gridnav_core import composition, diagnostics, image, interfaces as ifc
from gridnav_core.image import ImageError
from gridnav_core.node import LogThrottle, declare_parameters, publish_diagnostics, require, run, throttled

from .colour_margins import colour_margins, marginal
from .drawing import debug_view
from .extractor import GridExtractor
from .settings import DESCRIPTIONS, NODE_NAME, PARAMETERS_FILE, PerceptionConfig

NODE_DESCRIPTIONS = {
    "log_throttle_s": "seconds between two log lines about rejected images (or about a robot not found)",
    "debug_pixels_per_cell": "pixels per cell of /perception/debug_image (drawn only while it has a reader)",
    "diagnostics_period_s": "seconds between two /diagnostics reports; 0: none",
    "colour_margin_distance": "HSV units (hue, saturation, value): a colour pixel this close to one of its "
                              "class's thresholds counts as near it (the /diagnostics colour check)",
    "colour_margin_share": "share (0..1) of a colour class's pixels near a threshold above which /diagnostics "
                           "warns (obstacle green, the red and the blue marker, the robot's body); 1: never",
}


class PerceptionNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS_FILE, {**DESCRIPTIONS, **NODE_DESCRIPTIONS})
        require(math.isfinite(p.log_throttle_s) and p.log_throttle_s > 0, NODE_NAME,
                f"log_throttle_s must be a positive number of seconds, got {p.log_throttle_s}")
        require(8 <= p.debug_pixels_per_cell <= 128, NODE_NAME,
                f"debug_pixels_per_cell must be in 8..128, got {p.debug_pixels_per_cell}")
        self.debug_pixels_per_cell = p.debug_pixels_per_cell
        require(math.isfinite(p.colour_margin_distance) and 0 <= p.colour_margin_distance <= 100, NODE_NAME,
                f"colour_margin_distance must be in 0..100 HSV units, got {p.colour_margin_distance}")
        require(0 <= p.colour_margin_share <= 1, NODE_NAME,
                f"colour_margin_share must be in 0..1, got {p.colour_margin_share}")
        self.colour_margin_distance, self.colour_margin_share = p.colour_margin_distance, p.colour_margin_share
        self._last_read = None   # (frame, detection): the newest frame with a state, for the colour check
        self.throttle = LogThrottle(p.log_throttle_s)   # each kind of bad image on its own clock
        self.rejected_by_kind: dict[str, int] = {}
        # The images OpenCV works on here are tiny: worker threads cost more than they save,
        # and on shared cores they made the slowest reads slower (p99 8.9 ms with 2, 5.3 with 1).
        cv2.setNumThreads(1)
        # A bad calibration or threshold raises ConfigError here; gridnav_core.node.run prints it and exits 2.
        self.extractor = GridExtractor(PerceptionConfig.from_parameters(vars(p)))
        spec = self.extractor.spec
        self.frames = self.published = self.rejected = self.not_found = 0
        self.debug_images = 0

        self.pub_state = self.create_publisher(ifc.GRID_STATE.msg_type, ifc.GRID_STATE.name, ifc.GRID_STATE.pub_qos())
        self.pub_pose = self.create_publisher(Pose2D, ifc.ROBOT_POSE.name, ifc.ROBOT_POSE.pub_qos())
        self.pub_debug = self.create_publisher(Image, ifc.DEBUG_IMAGE.name, ifc.DEBUG_IMAGE.pub_qos())
        # Each frame is read inside the image callback rather than stored for a timer: a
        # read takes about a millisecond, far below the frame period, and a timer would add
        # up to its whole period to the camera-to-command latency (goal: p95 <= 15 ms).
        # With keep-last-1 delivery a slow read drops old frames, never queues them.
        images = self.create_subscription(Image, ifc.CAMERA_IMAGE.name, self._on_image, ifc.CAMERA_IMAGE.sub_qos(),
                                          qos_overriding_options=QoSOverridingOptions.with_default_policies())
        self.image_topic = images.topic_name
        self._fps = diagnostics.RateMeter()
        self._last_report = (0, 0, 0, 0)   # frames, published, rejected, not found at the last report
        publish_diagnostics(self, p.diagnostics_period_s, self._report)
        # In a composed process (a container with the camera or the sim), the frame comes as an
        # array and the grid state goes to the agent as one: no trip through DDS for either.
        self._detach = composition.attach(self.image_topic, self._on_frame)
        self.state_topic = self.pub_state.topic_name
        self._withdraw = composition.offer(self.state_topic)
        cfg = self.extractor.config
        self.get_logger().info(
            f"perception: {self.image_topic} ({cfg.image_width}x{cfg.image_height}, arena corners "
            f"{[round(v, 1) for v in cfg.arena_corners]}) -> {self.pub_state.topic_name} ({spec.rows}x{spec.cols}x"
            f"{spec.bits_per_cell}), {self.pub_pose.topic_name}")
        # One line on the camera geometry: calibrated (K and D from camera_info_file) or not, and so what is
        # corrected; the notice is the only word an uncalibrated setup gets.
        self.get_logger().info(f"perception: {self.extractor.geometry.summary}")

    def destroy_node(self):
        self._detach()
        self._withdraw()
        return super().destroy_node()

    def _on_image(self, msg: Image) -> None:
        if composition.offered(self.image_topic):
            return   # a node of this process hands the same frames over as arrays (_on_frame)
        self._read(msg)

    def _on_frame(self, bgr: np.ndarray, stamp_ns: int) -> None:
        self._read(bgr)

    def _read(self, frame: "Image | np.ndarray") -> None:
        self.frames += 1
        try:
            bgr = frame if isinstance(frame, np.ndarray) else image.to_bgr(frame)
            detection = self.extractor.extract(bgr)
        except ValueError as exc:  # ImageError (malformed message) or a frame that does not fit the calibration
            kind = exc.kind if isinstance(exc, ImageError) else "calibration"
            self.rejected += 1
            self.rejected_by_kind[kind] = self.rejected_by_kind.get(kind, 0) + 1
            throttled(self, self.throttle, kind, f"rejected image on {self.image_topic}: {exc} "
                      f"[{kind}: {self.rejected_by_kind[kind]}] ({self.rejected} rejected so far)", error=True)
            return
        if detection is None:
            self.not_found += 1
            throttled(self, self.throttle, "not found", f"robot not found in the image; nothing published "
                      f"({self.not_found} of {self.frames} frames so far)")
            self._debug(bgr, detection, frame)
            return
        pose = detection.pose
        self.pub_pose.publish(Pose2D(x=pose.x, y=pose.y, theta=pose.heading))
        spec = self.extractor.spec
        try:
            composition.deliver(self.state_topic, detection.state, time.time_ns())
        except Exception as exc:   # noqa: BLE001 - a node of this process failed on the state; this one goes on
            throttled(self, self.throttle, "consumer", f"a node of this process failed on {self.state_topic}: "
                      f"{type(exc).__name__}: {exc}", error=True)
        # Published in every case (it is small): readers in other processes, and viewers.
        self.pub_state.publish(ifc.state_message(detection.state, spec.rows, spec.cols, spec.bits_per_cell))
        self.published += 1
        self._last_read = (bgr, detection)   # checked against the colour thresholds by the report's timer
        self._debug(bgr, detection, frame)

    def _debug(self, bgr: np.ndarray, detection, frame) -> None:
        """The debug image, after the state (off the latency path), drawn only while someone
        reads it: asking costs about a microsecond."""
        if not self.pub_debug.get_subscription_count():
            return
        out = image.fill(Image(), debug_view(self.extractor, bgr, detection, self.debug_pixels_per_cell), "bgr8")
        if isinstance(frame, Image):
            out.header = frame.header    # the camera frame's stamp: the two can be lined up
        else:
            out.header.stamp = self.get_clock().now().to_msg()
        self.pub_debug.publish(out)
        self.debug_images += 1

    def _report(self) -> diagnostics.Status:
        totals = (self.frames, self.published, self.rejected, self.not_found)
        frames, published, rejected, not_found = (a - b for a, b in zip(totals, self._last_report))
        self._last_report = totals
        values = {"fps": self._fps.rate(self.frames), "frames": self.frames, "published": self.published,
                  "robot not found": self.not_found, "rejected": self.rejected}
        values.update({f"rejected {kind}": n for kind, n in sorted(self.rejected_by_kind.items())})
        values["debug images"] = self.debug_images
        values["geometry"] = "calibrated" if self.extractor.calibrated else "uncalibrated"
        if frames == 0:
            level, message = diagnostics.WARN, f"no frames on {self.image_topic}"
        elif rejected == frames:
            level, message = diagnostics.ERROR, f"every frame rejected ({', '.join(sorted(self.rejected_by_kind))})"
        elif published == 0:
            level, message = diagnostics.WARN, "robot not found in any frame"
        elif rejected or not_found:
            level, message = diagnostics.WARN, f"{published} of {frames} frames read"
        else:
            level, message = diagnostics.OK, "reading frames"
        warnings = self._colour_check(values)
        if warnings:
            message = "; ".join(([message] if level != diagnostics.OK else []) + warnings)
            level = diagnostics.worst(level, diagnostics.WARN)
        return diagnostics.status(self.get_name(), level, message, values)

    def _colour_check(self, values: dict) -> list[str]:
        """How near its thresholds each colour of the newest frame with a state lies (colour_margins): the
        shares go into ``values``; the classes past colour_margin_share come back as warnings."""
        if self._last_read is None:
            return []
        frame, detection = self._last_read
        self._last_read = None     # each frame is checked once; with no new one the next report says nothing
        d = self.colour_margin_distance
        try:
            margins = colour_margins(self.extractor, frame, detection, d)
        except Exception as exc:   # noqa: BLE001 - a check must not take the report down with it
            throttled(self, self.throttle, "colour check", f"colour check failed: {type(exc).__name__}: {exc}",
                      error=True)
            return []
        for m in margins:
            values[f"near threshold: {m.colour}"] = (f"{100 * m.share:.0f}%" + (f" ({m.threshold})" if m.threshold
                                                                                 else ""))
        return [f"{m.colour}: {100 * m.share:.0f}% of its pixels within {d:g} of {m.threshold} (calibrate the "
                f"colours again: docs/perception.md)" for m in marginal(margins, self.colour_margin_share)]


def main(args=None) -> int:
    return run(PerceptionNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
