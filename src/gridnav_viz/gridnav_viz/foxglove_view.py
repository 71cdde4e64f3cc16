"""The Foxglove WebSocket server of the live view (foxglove-sdk; no ROS import).

:class:`FoxgloveView` starts a server (subprotocol ``foxglove.sdk.v1``, the one foxglove-sdk
0.30 speaks), makes the channels of :mod:`gridnav_viz.channels` and turns the model's views
into Foxglove messages: images as ``foxglove.RawImage`` (or ``CompressedImage``), the pose as
``PoseInFrame``, the path as ``PosesInFrame``, the markers as a ``SceneUpdate``, and the
rest as JSON. Foxglove has no latching: the node asks :meth:`FoxgloveView.take_subscribed`
which channels a client subscribed to since its last tick and sends them what they show now,
so a person who connects late still sees the status, the last episode and the scene; and it
builds a channel's messages only while a client watches it (:meth:`FoxgloveView.watched`).
"""

from __future__ import annotations

import threading
import time
from typing import Iterable, Sequence

import foxglove
import numpy as np
from foxglove.channels import (CompressedImageChannel, PoseInFrameChannel, PosesInFrameChannel, RawImageChannel,
                               SceneUpdateChannel)
from foxglove.messages import (ArrowPrimitive, Color, CompressedImage, CubePrimitive, CylinderPrimitive, Pose,
                               PoseInFrame, PosesInFrame, Quaternion, RawImage, SceneEntity, SceneUpdate, Timestamp,
                               Vector3)

from foxglove.websocket import ServerListener

from gridnav_core import image as image_codec

from .channels import ChannelSpec, channel_specs
from .geometry import quaternion
from .scene import Shape, finite

#: Data messages queued per client before the oldest are dropped (the SDK's default, 1024,
#: would hold a gigabyte of raw camera frames for a slow client).
BACKLOG = 64
#: Entities of the scene, each sent every time (an empty one clears what it drew).
SCENE_ENTITIES = ("goal", "obstacles", "robot", "facing", "action")

_TYPED = {"foxglove.RawImage": RawImageChannel, "foxglove.CompressedImage": CompressedImageChannel,
          "foxglove.PoseInFrame": PoseInFrameChannel, "foxglove.PosesInFrame": PosesInFrameChannel,
          "foxglove.SceneUpdate": SceneUpdateChannel}


class ViewError(RuntimeError):
    """The server cannot start (the port is taken, the address is not this machine's)."""


class _Listener(ServerListener):
    """Called by the server's own thread: notes which channel a client subscribed to (the
    protocol's other callbacks keep ServerListener's do-nothing defaults; the server calls each)."""

    def __init__(self, view: "FoxgloveView"):
        self.view = view

    def on_subscribe(self, client, channel) -> None:
        with self.view._lock:
            self.view._subscribed.add(channel.topic)


class FoxgloveView:
    def __init__(self, host: str, port: int, namespace: str = "", *, name: str = "gridnav viz",
                 camera: bool = True, jpeg_quality: int = 0, frame_id: str = "arena", onboard: bool = False):
        self.frame_id = frame_id
        self.jpeg_quality = int(jpeg_quality)
        self.specs: dict[str, ChannelSpec] = channel_specs(namespace, camera=camera, jpeg=self.jpeg_quality > 0,
                                                           onboard=onboard)
        self.context = foxglove.Context()
        self._lock = threading.Lock()
        self._subscribed: set[str] = set()          # topics a client subscribed to, since the last take
        try:
            self.server = foxglove.start_server(name=name, host=host, port=max(0, int(port)), context=self.context,
                                                server_listener=_Listener(self), message_backlog_size=BACKLOG)
        except (RuntimeError, ValueError, OverflowError) as exc:
            reason = str(exc).removeprefix("FoxgloveError: ")
            raise ViewError(f"cannot serve Foxglove on {host}:{port}: {reason}") from None
        self.host, self.port = host, self.server.port
        self.channels = {key: self._channel(spec) for key, spec in self.specs.items()}
        self._by_topic = {spec.topic: key for key, spec in self.specs.items()}
        self._cv2 = None

    def _channel(self, spec: ChannelSpec):
        if spec.schema == "json":
            return foxglove.Channel(spec.topic, schema=spec.json_schema or {"type": "object"}, context=self.context)
        return _TYPED[spec.schema](spec.topic, context=self.context)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def watched(self, key: str) -> bool:
        """Whether a client subscribes to channel ``key`` now."""
        channel = self.channels.get(key)
        return channel is not None and channel.has_sinks()

    def take_subscribed(self) -> set[str]:
        """The keys of the channels a client subscribed to since the last call."""
        with self._lock:
            topics, self._subscribed = self._subscribed, set()
        return {self._by_topic[t] for t in topics if t in self._by_topic}

    # -------------------------------------------------------------- sending
    def _log(self, key: str, message) -> None:
        channel = self.channels.get(key)
        if channel is not None:
            channel.log(message)

    def send_json(self, key: str, record: dict) -> None:
        self._log(key, finite(record))

    def send_camera(self, msg) -> int:
        """A camera frame (any object with sensor_msgs/Image's fields); its size in bytes as sent.
        Raises gridnav_core.image.ImageError for a frame that is not an 8-bit colour picture."""
        pixels = image_codec.to_bgr(msg)      # checks it
        stamp = _now()
        if self.jpeg_quality > 0:
            if self._cv2 is None:
                import cv2
                self._cv2 = cv2
            ok, jpeg = self._cv2.imencode(".jpg", np.ascontiguousarray(pixels),
                                          [self._cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            data = jpeg.tobytes()
            self._log("camera", CompressedImage(timestamp=stamp, frame_id="camera", data=data, format="jpeg"))
            return len(data)
        data = bytes(msg.data)
        self._log("camera", RawImage(timestamp=stamp, frame_id="camera", width=int(msg.width), height=int(msg.height),
                                     encoding=str(msg.encoding), step=int(msg.step), data=data))
        return len(data)

    def send_picture(self, rgb: np.ndarray) -> None:
        h, w = rgb.shape[:2]
        self._log("grid_image", RawImage(timestamp=_now(), frame_id="grid", width=w, height=h, encoding="rgb8",
                                         step=3 * w, data=np.ascontiguousarray(rgb).tobytes()))

    def send_pose(self, x: float, y: float, yaw: float, key: str = "pose") -> None:
        """A pose in the frame: the robot's (``pose``) or, on board, the sim's true one (``true_pose``)."""
        self._log(key, PoseInFrame(timestamp=_now(), frame_id=self.frame_id, pose=_pose(x, y, 0.0, yaw)))

    def send_path(self, poses: Iterable[tuple[float, float, float]]) -> None:
        self._log("path", PosesInFrame(timestamp=_now(), frame_id=self.frame_id,
                                       poses=[_pose(x, y, 0.0, yaw) for x, y, yaw in poses]))

    def send_scene(self, shapes: Sequence[Shape]) -> None:
        self._log("scene", scene_update(shapes, self.frame_id, _now()))

    def close(self) -> None:
        self.server.stop()


# ------------------------------------------------------------------ conversions
def _now() -> Timestamp:
    return Timestamp.from_epoch_secs(time.time())


def _pose(x: float, y: float, z: float, yaw: float) -> Pose:
    qx, qy, qz, qw = quaternion(yaw)
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


def scene_entities(shapes: Sequence[Shape]) -> dict[str, dict[str, list[Shape]]]:
    """The shapes by entity (every one of SCENE_ENTITIES, empty or not) and by primitive list."""
    lists = {"cube": "cubes", "cylinder": "cylinders", "arrow": "arrows"}
    out = {ns: {"cubes": [], "cylinders": [], "arrows": []} for ns in SCENE_ENTITIES}
    for s in shapes:
        out.setdefault(s.ns, {"cubes": [], "cylinders": [], "arrows": []})[lists[s.kind]].append(s)
    return out


def scene_update(shapes: Sequence[Shape], frame_id: str, stamp: Timestamp | None = None) -> SceneUpdate:
    """A SceneUpdate of the markers: one entity per namespace, every namespace every time (an
    empty entity replaces, so clears, what the last one of its id drew)."""
    def primitive(s: Shape):
        color = Color(r=s.color[0], g=s.color[1], b=s.color[2], a=s.color[3])
        pose = _pose(s.x, s.y, s.z, s.yaw)
        if s.kind == "cube":
            return CubePrimitive(pose=pose, size=Vector3(x=s.size[0], y=s.size[1], z=s.size[2]), color=color)
        if s.kind == "cylinder":
            return CylinderPrimitive(pose=pose, size=Vector3(x=s.size[0], y=s.size[1], z=s.size[2]),
                                     bottom_scale=1.0, top_scale=1.0, color=color)
        length, shaft, head = s.size
        return ArrowPrimitive(pose=pose, shaft_length=0.7 * length, shaft_diameter=shaft,
                              head_length=0.3 * length, head_diameter=head, color=color)
    return SceneUpdate(entities=[
        SceneEntity(timestamp=stamp, frame_id=frame_id, id=ns,
                    **{name: [primitive(s) for s in items] for name, items in parts.items()})
        for ns, parts in scene_entities(shapes).items()])
