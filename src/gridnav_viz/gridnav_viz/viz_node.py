"""viz: eyes on the running graph, for RViz and Foxglove.

Reads ``grid_state``, ``robot_pose``, ``action``, ``agent/q_values``, ``agent/episode``,
``sim/episode``, ``firebird/status`` (and ``camera/image_raw`` while a Foxglove client
watches it); with ``onboard`` (the on-board graph) ``onboard/grid_state`` (what the robot
knows: its cells not seen yet are drawn darker), ``map`` (the occupancy shown, unknown cells
included), ``sim/pose`` (the true pose, drawn beside the mapper's estimate) and
``onboard/image_raw`` for the camera. It publishes, in the fixed frame 'arena' (gridnav_viz.geometry), the latched
``viz/occupancy`` (nav_msgs/OccupancyGrid), ``viz/path`` (nav_msgs/Path) and ``viz/markers``
(visualization_msgs/MarkerArray); with ``foxglove_port`` set it serves the same and more to
the Foxglove app (gridnav_viz.foxglove_view; docs/live_view.md). Types and QoS:
gridnav_core.interfaces.

Callbacks only store what came; a timer (``rate_hz``) feeds it, in order of arrival, to
:class:`gridnav_viz.scene.VizModel` and publishes what changed, on the topics someone reads and
the Foxglove channels a client watches (so a viz nobody looks at costs next to nothing). A bad
message is logged (throttled per kind) and skipped.
"""

from __future__ import annotations

import array
import collections
import time

from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.node import Node
from visualization_msgs.msg import Marker, MarkerArray

from gridnav_core import interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_core.image import ImageError
from gridnav_core.node import LogThrottle, ParameterError, declare_parameters, require, run, throttled

from . import inputs, scene, settings
from .channels import camera_topic
from .geometry import ArenaFrame, quaternion, yaw_of_heading
from .settings import DESCRIPTIONS, NODE_NAME, PARAMETERS_FILE

#: Messages stored between two ticks at most (the oldest go): far more than a 10 Hz tick sees.
EVENT_QUEUE = 1000
#: The Foxglove channels that show each kind of change of the model.
_FOXGLOVE_KEYS = {scene.PICTURE: ("grid_image",), scene.POSE: ("pose",), scene.ACTION: ("action", "q_values"),
                  scene.Q_VALUES: ("q_values",), scene.STATUS: ("status",), scene.PATH: ("path",),
                  scene.MARKERS: ("scene",), scene.TRUE_POSE: ("true_pose",)}
_MARKER_TYPES = {"cube": Marker.CUBE, "cylinder": Marker.CYLINDER, "arrow": Marker.ARROW}


class VizNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS_FILE, DESCRIPTIONS)
        problems = settings.check(p)
        require(not problems, NODE_NAME, "; ".join(problems))
        self.p = p
        self.spec = GridSpec.from_config()
        self.frame = ArenaFrame.from_config(self.spec)   # ConfigError: one line, exit 2
        self.model = scene.VizModel(self.spec, self.frame, jump_cells=p.jump_cells, min_step_cells=p.min_step_cells,
                                    max_path_points=p.max_path_points, pose_timeout_s=p.pose_timeout_s)
        self.throttle = LogThrottle(p.log_throttle_s)
        self.ignored: dict[str, int] = {}
        self._events: collections.deque = collections.deque(maxlen=EVENT_QUEUE)
        self._camera_frame = None
        self._camera_sub = None
        self.view = None

        self.pub_occupancy = self.create_publisher(OccupancyGrid, ifc.OCCUPANCY.name, ifc.OCCUPANCY.pub_qos())
        self.pub_path = self.create_publisher(Path, ifc.PATH.name, ifc.PATH.pub_qos())
        self.pub_markers = self.create_publisher(MarkerArray, ifc.MARKERS.name, ifc.MARKERS.pub_qos())
        self._ros = {scene.OCCUPANCY: (self.pub_occupancy, self._occupancy), scene.PATH: (self.pub_path, self._path),
                     scene.MARKERS: (self.pub_markers, self._markers)}
        self._ros_dirty: set[str] = set()
        self._path_cache: dict[int, tuple] = {}
        self.topics: dict[str, str] = {}
        for viewed in inputs.viewed(p.onboard):
            t = viewed.topic
            sub = self.create_subscription(t.msg_type, t.name, self._storer(viewed.kind, viewed.convert), t.sub_qos())
            self.topics[viewed.kind] = sub.topic_name
        self.timer = self.create_timer(1.0 / p.rate_hz, self._tick)

        if p.foxglove_port != 0:
            from .foxglove_view import FoxgloveView, ViewError
            try:
                self.view = FoxgloveView(p.foxglove_host, p.foxglove_port, self.get_namespace(),
                                         camera=p.foxglove_image_hz > 0, jpeg_quality=p.foxglove_jpeg_quality,
                                         frame_id=self.frame.frame_id, onboard=p.onboard)
            except ViewError as exc:
                raise ParameterError(f"{NODE_NAME}: {exc} (foxglove_port:=0 turns the server off, "
                                     f"-1 takes any free port)") from None
            if p.foxglove_image_hz > 0:
                self.camera_timer = self.create_timer(1.0 / p.foxglove_image_hz, self._send_camera_frame)
        foxglove = (f"Foxglove at {self.view.url} ({len(self.view.channels)} channels)" if self.view
                    else "no Foxglove server")
        f = self.frame
        self.get_logger().info(
            f"viz: frame '{f.frame_id}' ({f.rows}x{f.cols} cells of {f.cell} m) -> {self.pub_occupancy.topic_name}, "
            f"{self.pub_path.topic_name}, {self.pub_markers.topic_name}; {foxglove}")

    # ------------------------------------------------------------------ callbacks: store
    def _storer(self, kind, convert):
        def store(msg) -> None:
            self._events.append((kind, convert(msg), time.monotonic()))
        return store

    def _on_camera(self, msg) -> None:
        self._camera_frame = msg   # the newest only; the camera timer sends it

    # ------------------------------------------------------------------ the timer: act
    def _tick(self) -> None:
        while self._events:
            kind, payload, t = self._events.popleft()
            try:
                self._apply(kind, payload, t)
            except ValueError as exc:   # StateError, InputError: a message the view cannot show
                self._ignore(kind, exc)
        changed = self.model.take_changes()
        self._publish_ros(changed)
        if self.view is not None:
            self._foxglove(changed)

    def _apply(self, kind: str, payload, t: float) -> None:
        record = inputs.apply(self.model, kind, payload, t)
        if record is not None and self.view is not None and self.view.watched(kind):
            self.view.send_json(kind, record)   # every record, not only a tick's last

    def _ignore(self, kind: str, exc: Exception) -> None:
        problem = f"{kind} {getattr(exc, 'kind', '')}".strip()
        self.ignored[problem] = self.ignored.get(problem, 0) + 1
        throttled(self, self.throttle, problem, f"ignored a message on {self.topics[kind]}: {exc} "
                  f"[{self.ignored[problem]} so far]")

    # ------------------------------------------------------------------ ROS messages
    def _publish_ros(self, changed: set[str]) -> None:
        """Publish what changed, while someone reads it; a reader that comes later gets the newest
        at once (the topics are latched, and what changed unread is published when it comes)."""
        self._ros_dirty |= changed & set(self._ros)
        stamp = None
        for key, (pub, build) in self._ros.items():
            if key in self._ros_dirty and pub.get_subscription_count() > 0:
                self._ros_dirty.discard(key)
                stamp = stamp or self.get_clock().now().to_msg()
                msg = build(stamp)
                if msg is not None:
                    pub.publish(msg)

    def _occupancy(self, stamp) -> OccupancyGrid | None:
        data = self.model.occupancy()
        if data is None:   # no grid state seen yet
            return None
        f = self.frame
        grid = OccupancyGrid()
        grid.header.frame_id = f.frame_id
        grid.header.stamp = stamp
        grid.info.map_load_time = stamp
        grid.info.resolution = float(f.cell)
        grid.info.width, grid.info.height = f.cols, f.rows
        grid.info.origin.orientation.w = 1.0
        grid.data = array.array("b", data)
        return grid

    def _path(self, stamp) -> Path:
        """The path; each point's PoseStamped is built once (stamped when first published) and
        kept while the point is, so a long path costs little to publish again."""
        path = Path()
        path.header.frame_id = self.frame.frame_id
        path.header.stamp = stamp
        cache = {}
        for point, (x, y, yaw) in zip(self.model.path.points, self.model.path_poses()):
            cached = self._path_cache.get(id(point))
            if cached is None or cached[0] is not point:
                pose = PoseStamped(pose=_pose(x, y, 0.0, yaw))
                pose.header.frame_id, pose.header.stamp = path.header.frame_id, stamp
                cached = (point, pose)
            elif cached[1].pose.orientation != (q := _pose(x, y, 0.0, yaw).orientation):
                cached[1].pose.orientation = q   # a cell centre's heading follows the next step
            cache[id(point)] = cached
            path.poses.append(cached[1])
        self._path_cache = cache
        return path

    def _markers(self, stamp) -> MarkerArray:
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = self.frame.frame_id
        clear.header.stamp = stamp
        markers = [clear]
        for s in self.model.shapes(self.p.show_obstacles):
            m = Marker(ns=s.ns, id=s.id, type=_MARKER_TYPES[s.kind], action=Marker.ADD,
                       pose=_pose(s.x, s.y, s.z, s.yaw))
            m.header = clear.header
            if s.kind == "arrow":   # length, then the shaft's width and height
                m.scale.x, m.scale.y, m.scale.z = s.size[0], s.size[1], s.size[1]
            else:
                m.scale.x, m.scale.y, m.scale.z = s.size
            m.color.r, m.color.g, m.color.b, m.color.a = s.color
            markers.append(m)
        return MarkerArray(markers=markers)

    # ------------------------------------------------------------------ Foxglove
    def _foxglove(self, changed: set[str]) -> None:
        """Send what changed on the channels a client watches, and everything a channel shows to a
        client that just subscribed to it (Foxglove has no latching)."""
        view = self.view
        subscribed = view.take_subscribed()
        for key in sorted({k for c in changed for k in _FOXGLOVE_KEYS.get(c, ())} | subscribed):
            if key in subscribed or view.watched(key):
                self._send_foxglove(key)
        self._follow_camera_watchers()

    def _send_foxglove(self, key: str) -> None:
        view, m = self.view, self.model
        if key == "grid_image":
            view.send_picture(m.picture(self.p.grid_pixels_per_cell))
        elif key == "pose" and m.pose is not None:
            x, y = self.frame.point(m.pose[0], m.pose[1])
            view.send_pose(x, y, yaw_of_heading(m.pose[2]))
        elif key == "true_pose" and m.truth is not None:
            x, y = self.frame.point(m.truth[0], m.truth[1])
            view.send_pose(x, y, yaw_of_heading(m.truth[2]), key="true_pose")
        elif key == "action" and m.action is not None:
            view.send_json(key, m.action_record())
        elif key == "q_values" and m.q is not None:
            view.send_json(key, m.q_record())
        elif key == "status" and m.status is not None:
            view.send_json(key, {"status": m.status})
        elif key == "path":
            view.send_path(m.path_poses())
        elif key == "scene":
            view.send_scene(m.shapes(show_obstacles=True))   # Foxglove has no occupancy grid here
        elif key in m.episodes:   # a new subscriber to agent_episode or sim_episode: the last one
            view.send_json(key, m.episodes[key])

    def _follow_camera_watchers(self) -> None:
        """Read the camera only while a Foxglove client watches it (a 1 MB frame 30 times a second)."""
        watched = self.view.watched("camera")
        if watched and self._camera_sub is None:
            t = camera_topic(self.p.onboard)
            self._camera_sub = self.create_subscription(t.msg_type, t.name, self._on_camera, t.sub_qos())
            self.topics["camera"] = self._camera_sub.topic_name
        elif not watched and self._camera_sub is not None:
            self.destroy_subscription(self._camera_sub)
            self._camera_sub, self._camera_frame = None, None

    def _send_camera_frame(self) -> None:
        msg, self._camera_frame = self._camera_frame, None
        if msg is None:
            return
        try:
            self.view.send_camera(msg)
        except ImageError as exc:
            self._ignore("camera", exc)

    def close(self) -> None:
        if self.view is not None:
            self.view.close()


def _pose(x: float, y: float, z: float, yaw: float) -> Pose:
    qx, qy, qz, qw = quaternion(yaw)
    return Pose(position=Point(x=float(x), y=float(y), z=float(z)),
                orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


def main(args=None) -> int:
    return run(VizNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
