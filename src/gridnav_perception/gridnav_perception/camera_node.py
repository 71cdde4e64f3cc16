"""camera: a real overhead camera, a video file or a stream on ``camera/image_raw``.

    ros2 run gridnav_perception camera --ros-args -p source:=/dev/video0 -p width:=640 -p height:=512
    ros2 run gridnav_perception camera --ros-args -p source:=arena.avi

Publishes ``camera/image_raw`` (``bgr8``, what perception reads) and
``camera/camera_info`` (the frame size and frame id; K and D from the
``camera_info_file`` that ``python -m gridnav_perception.calibrate_lens``
wrote, the one file perception reads too; zeros when uncalibrated) for every frame, at up to
``rate_hz``, and its health on ``diagnostics``. Types and QoS:
:mod:`gridnav_core.interfaces`. The logic (source, retries, pacing) is
:mod:`gridnav_perception.camera`, which reads the source on a thread of its
own and stores each frame; a guard condition wakes the executor, which
publishes it at once (a timer would add up to a frame period of latency), so
every publish and log line comes from the executor's thread.

A managed (lifecycle) node (:mod:`gridnav_core.managed`): configure checks the parameters and
opens the source (a file at once, one that will not play is a failed configure; a camera or
stream on the reader's thread, retried while it is not there), reading no frame; activate
publishes (managed publishers), deactivate holds the reader (nothing read or published, the
source open), cleanup closes it. ``autostart`` (the default) configures and activates it at
start; bringup starts it without and drives the transitions. Composed with
perception in one process (``ros2 run gridnav_core container camera
perception``), frames are handed over as arrays (:mod:`gridnav_core.composition`).
"""

from __future__ import annotations

import math
import os
import threading

import cv2
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import CameraInfo, Image

from gridnav_core import camera_info, composition, diagnostics, image, interfaces as ifc
from gridnav_core.managed import ManagedNode, TransitionError, require
from gridnav_core.node import declare_parameters, log, publish_diagnostics, run

from .camera import (ENDED, FILE, STREAMING, CameraReader, CaptureSettings, camera_info_fields, check_device,
                     check_file, open_capture, parse_source, why_not_opened)

NODE_NAME = "camera"
PARAMETERS_FILE = "camera.yaml"

DESCRIPTIONS = {
    "source": "a V4L2 camera (/dev/video0 or an index such as 0), a video file, or a stream URL (rtsp://...)",
    "rate_hz": "frames per second published, at most (a file is played at this rate)",
    "width": "width in pixels of the published frames; 0: as the source gives them",
    "height": "height in pixels of the published frames; 0: as the source gives them",
    "fourcc": "four-character pixel format asked of a camera (MJPG, YUYV); '': its default",
    "loop": "a file that ends plays again (true) or nothing more is published (false)",
    "frame_id": "frame_id of the images and the camera info",
    "retry_period_s": "seconds between attempts to open a missing or dropped camera or stream",
    "log_repeat_s": "seconds between two log lines about a source that still cannot be opened",
    "camera_info_file": "camera_info YAML file (K and D, camera_info_manager format) published on camera_info; "
                        "'': uncalibrated (zeros)",
    "diagnostics_period_s": "seconds between two /diagnostics reports; 0: none",
    "autostart": "configure and activate at start (a lifecycle node on its own); false: wait for a manager "
                 "(bringup, `ros2 lifecycle set`)",
}
EVENTS_PERIOD = 0.1   # s: how often the reader's lines are logged


class CameraNode(ManagedNode):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        # Declared now (the parameter services answer in every state), read and checked by configure.
        self.params = declare_parameters(self, PARAMETERS_FILE, DESCRIPTIONS)
        self.autostart = self.params.autostart
        # Managed publishers: nothing goes out while the node is not active.
        self.pub_image = self.create_lifecycle_publisher(Image, ifc.CAMERA_IMAGE.name, ifc.CAMERA_IMAGE.pub_qos())
        self.pub_info = self.create_lifecycle_publisher(CameraInfo, ifc.CAMERA_INFO.name, ifc.CAMERA_INFO.pub_qos())
        self.image_topic = self.pub_image.topic_name
        self._withdraw = None                                 # the composition offer, from configure to cleanup
        self._lock = threading.Lock()
        self._newest = None                                   # the reader's newest frame, not yet published
        self._wake = self.create_guard_condition(self._on_frame)
        self.consumer_errors = 0
        self.published = 0
        self._size_warned = False
        self.calibration = None                               # the camera_info_file's, from configure
        self.source = None
        self.reader: CameraReader | None = None               # from configure to cleanup
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(EVENTS_PERIOD, self._log_events, clock=steady)
        self._fps = diagnostics.RateMeter()
        publish_diagnostics(self, self.params.diagnostics_period_s, self._report)
        self.say_unconfigured()

    # ------------------------------------------------------------ lifecycle
    def configure(self) -> None:
        """Check the parameters and open the source: a file now (one that will not play is an error),
        a camera or stream on the reader's thread, retried while it is not there; no frame is read yet."""
        p = self.params
        for name in ("rate_hz", "retry_period_s", "log_repeat_s"):
            value = getattr(p, name)
            require(math.isfinite(value) and value > 0, f"{name} must be a positive number, got {value}")
        require(p.width >= 0 and p.height >= 0,
                f"width and height must be 0 (as the source gives them) or positive, got {p.width}x{p.height}")
        require(len(p.fourcc) in (0, 4) and p.fourcc.isascii(),
                f"fourcc must be four characters (MJPG, YUYV) or '', got {p.fourcc!r}")
        require(bool(p.frame_id), "frame_id must not be empty")
        # OpenCV's and FFmpeg's own warnings would repeat each failed attempt in their words;
        # the node says what went wrong once, in its own.
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
        cv2.setNumThreads(1)
        try:
            source = parse_source(p.source)
            check_file(source)
            missing = check_device(source)
            calibration = camera_info.read(p.camera_info_file) if p.camera_info_file else None
        except ValueError as exc:   # SourceError, a malformed camera info file: the user's
            raise TransitionError(str(exc)) from None
        settings = CaptureSettings(rate_hz=p.rate_hz, width=p.width, height=p.height, loop=p.loop,
                                   retry_period_s=p.retry_period_s, remind_s=p.log_repeat_s, fourcc=p.fourcc)
        capture = None
        if source.kind == FILE:   # a file that is there but unreadable will not become readable
            capture = open_capture(source, settings)
            if capture is None:
                raise TransitionError(f"cannot open {source.label}: {why_not_opened(source)}")
        self.source, self.calibration, self._size_warned = source, calibration, False
        self._withdraw = composition.offer(self.image_topic)
        self.reader = CameraReader(source, settings, self._store, capture=capture)
        size = f"{p.width or '?'}x{p.height or '?'}" if p.width or p.height else "size as the source gives it"
        self.get_logger().info(
            f"camera: {source.kind} {source.label} -> {self.pub_image.topic_name}, "
            f"{self.pub_info.topic_name} (bgr8, {size}, up to {p.rate_hz:g} Hz, frame {p.frame_id!r}"
            f", {'calibration ' + p.camera_info_file if calibration else 'uncalibrated'})")
        self.reader.start(held=True)
        if missing:
            self.get_logger().info(f"configured; waiting for {source.label} ({missing}); retrying every "
                                   f"{p.retry_period_s:g} s")

    def activate(self) -> None:
        self.reader.hold(False)

    def deactivate(self) -> None:
        self.reader.hold(True)
        with self._lock:
            self._newest = None   # read before the deactivate: not published after it

    def cleanup(self) -> None:
        self._release()

    def shutdown(self) -> None:
        self._release()

    def _release(self) -> None:
        """Stop reading, close the source and withdraw the composition offer (back to unconfigured)."""
        if self.reader is not None:
            reader, self.reader = self.reader, None
            stopped = reader.stop(timeout=2.0)
            for event in reader.take_events():   # the context may be shut down: log() still prints
                log(self, event.text, error=event.level == "error")
            if not stopped:
                log(self, f"{self.source.label} did not return from a read within 2 s; leaving it", error=True)
        with self._lock:
            self._newest = None
        if self._withdraw is not None:
            self._withdraw()
            self._withdraw = None

    # ------------------------------------------------------------ frames
    def _store(self, frame) -> None:
        """The reader's thread: keep the newest frame and wake the executor (thread-safe)."""
        with self._lock:
            self._newest = frame
        self._wake.trigger()

    def _on_frame(self) -> None:
        with self._lock:
            frame, self._newest = self._newest, None
        if frame is None or not self.active:
            return
        p = self.params
        cal = camera_info_fields(self.calibration, frame.shape[1], frame.shape[0])
        if self.calibration is not None and cal is not self.calibration and not self._size_warned:
            self._size_warned = True   # a calibration of another size would be wrong: zeros go out instead
            self.get_logger().warning(
                f"frames are {frame.shape[1]}x{frame.shape[0]} but {p.camera_info_file} is for "
                f"{self.calibration.width}x{self.calibration.height}; camera_info goes out uncalibrated "
                f"(set width and height, or calibrate at this size)")
        now = self.get_clock().now()
        handed = 0
        try:
            handed = composition.deliver(self.image_topic, frame, now.nanoseconds)
        except Exception as exc:   # noqa: BLE001 - a node of this process failed on the frame; this one goes on
            self.consumer_errors += 1
            self.get_logger().error(f"a node of this process failed on {self.image_topic}: "
                                    f"{type(exc).__name__}: {exc}", throttle_duration_sec=5.0)
        msg = Image()
        msg.header.stamp = now.to_msg()
        msg.header.frame_id = p.frame_id
        if not handed or composition.readers_elsewhere(self.image_topic, self.pub_image.get_subscription_count()):
            self.pub_image.publish(image.fill(msg, frame, "bgr8"))
        self.pub_info.publish(CameraInfo(header=msg.header, height=frame.shape[0], width=frame.shape[1],
                                         distortion_model=cal.distortion_model, d=list(cal.d), k=list(cal.k),
                                         r=list(cal.r), p=list(cal.p)))
        self.published += 1

    # ------------------------------------------------------------ timers
    def _log_events(self) -> None:
        if self.reader is None:
            return
        logger = self.get_logger()
        for event in self.reader.take_events():
            # One call site per severity: rclpy refuses a site that changes its severity.
            if event.level == "error":
                logger.error(event.text)
            elif event.level == "warning":
                logger.warning(event.text)
            else:
                logger.info(event.text)

    def _report(self) -> diagnostics.Status:
        if self.reader is None:
            label = self.params.source
            message = f"{self.lifecycle_state}" + (f" (configure failed: {self.failure})" if self.failure else "")
            return diagnostics.status(self.get_name(), diagnostics.WARN, message,
                                      {"source": label, "lifecycle": self.lifecycle_state, "frames": self.published},
                                      hardware_id=label)
        r, link = self.reader, self.reader.link
        values = {"source": self.source.label, "kind": self.source.kind, "connected": r.connected,
                  "state": r.state, "fps": self._fps.rate(self.published), "frames": self.published,
                  "frames read": r.frames_read,
                  "frame size": "x".join(map(str, r.frame_size)) if r.frame_size else "none",
                  "rate_hz": self.params.rate_hz, "reconnects": link.reconnects, "lifecycle": self.lifecycle_state,
                  "failed attempts": link.failed_attempts}
        if self.source.kind == FILE:
            values["loops"] = r.loops
        if r.state == STREAMING and not self.active:
            level, message = diagnostics.WARN, f"{self.lifecycle_state}: the source is open, nothing is published"
        elif r.state == STREAMING:
            level, message = diagnostics.OK, "streaming"
        elif r.state == ENDED:
            level, message = diagnostics.WARN, "the file has ended; nothing more is published"
        elif link.failed_attempts:
            level = diagnostics.ERROR
            message = f"cannot open {self.source.label}: {why_not_opened(self.source)}"
        else:
            level, message = diagnostics.WARN, f"connecting to {self.source.label}"
        return diagnostics.status(self.get_name(), level, message, values, hardware_id=self.source.label)

    def close(self) -> None:
        """Stop reading, in whatever state (gridnav_core.node.run calls this before destroy_node)."""
        self._release()

    def destroy_node(self):
        self._release()
        return super().destroy_node()


def main(args=None) -> int:
    return run(CameraNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
