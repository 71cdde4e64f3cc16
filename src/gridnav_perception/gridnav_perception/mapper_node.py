"""mapper: the map and the robot's pose from its own camera and its executed moves (no overhead view).

Reads ``initial_pose`` (where the robot was put down: a new episode, a new map), ``firebird/move``
(each executed move: dead reckoning), ``onboard/observation`` (the on-board perception's local
observations) and ``firebird/status``; publishes ``map`` (nav_msgs/OccupancyGrid in frame
'arena', latched), ``onboard/grid_state`` (the on-board state, rows x cols x 4) and
``robot_pose`` (the estimate, which the bridge plans its turns from). The work is
:class:`gridnav_perception.mapping.Mapper`; this file moves messages.

**One look per move**: after the robot was put down, and after each move, the first
observation whose frame was taken ``settle_s`` after the move ended (the robot at rest) corrects
the pose and is fused; the state goes out then, and again with each later frame until the next
move (for an agent that was paused, or whose state went stale). Frames taken during a move are
not used. A move that began before the latest initial pose belongs to the episode before and
is dropped.
"""

from __future__ import annotations

import array
import math
import time

import numpy as np
from geometry_msgs.msg import Pose2D
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from std_msgs.msg import String

from gridnav_core import diagnostics, interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_core.node import LogThrottle, publish_diagnostics, run, throttled
from gridnav_core.onboard import OnboardLayout

from .mapping import Mapper, MapperSettings, Move, Pose
from .onboard import LocalGrid, Settings

NODE_NAME = "mapper"
MAP_FRAME = "arena"


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class MapperNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.spec = GridSpec.from_config()
        self.settings = MapperSettings.from_config()
        self.grid = LocalGrid.from_settings(Settings.from_config())
        self.mapper = Mapper(self.spec, self.settings, self.grid)
        self.bits = OnboardLayout(self.spec).bits_per_cell
        self.throttle = LogThrottle(self.settings.log_throttle_s)
        # Stored by the callbacks, taken by the timer in arrival order.
        self._initial: tuple[Pose, float] | None = None
        self._moves: list[tuple[str, float]] = []
        self._observation: OccupancyGrid | None = None
        self.bridge_status: str | None = None
        self.started_at: float | None = None     # ROS seconds of the latest initial pose
        self.moved_at: float | None = None       # ROS seconds the latest applied move ended
        self.look_due = False
        self.moves = self.looks = self.dropped_moves = 0
        self.pub_map = self.create_publisher(OccupancyGrid, ifc.MAP.name, ifc.MAP.pub_qos())
        self.pub_state = self.create_publisher(ifc.ONBOARD_GRID_STATE.msg_type, ifc.ONBOARD_GRID_STATE.name,
                                               ifc.ONBOARD_GRID_STATE.pub_qos())
        self.pub_pose = self.create_publisher(Pose2D, ifc.ROBOT_POSE.name, ifc.ROBOT_POSE.pub_qos())
        self.create_subscription(Pose2D, ifc.INITIAL_POSE.name, self._on_initial, ifc.INITIAL_POSE.sub_qos())
        self.create_subscription(String, ifc.FIREBIRD_MOVE.name, self._on_move, ifc.FIREBIRD_MOVE.sub_qos())
        self.create_subscription(OccupancyGrid, ifc.ONBOARD_OBSERVATION.name, self._on_observation,
                                 ifc.ONBOARD_OBSERVATION.sub_qos())
        self.create_subscription(String, ifc.FIREBIRD_STATUS.name, self._on_status, ifc.FIREBIRD_STATUS.sub_qos())
        self.create_timer(0.01, self._on_tick)
        publish_diagnostics(self, self.settings.diagnostics_period_s, self._report)
        self.get_logger().info(f"mapper: {self.spec.rows}x{self.spec.cols} arena; waiting for {ifc.INITIAL_POSE.name}")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # -------------------------------------------------------------- callbacks: store
    def _on_initial(self, msg: Pose2D) -> None:
        if not all(math.isfinite(v) for v in (msg.x, msg.y, msg.theta)):
            throttled(self, self.throttle, "initial", "initial_pose with a number that is not finite; ignored", True)
            return
        self._initial = (Pose(msg.x, msg.y, msg.theta), self._now())
        self._moves = []

    def _on_move(self, msg: String) -> None:
        self._moves.append((msg.data, self._now()))

    def _on_observation(self, msg: OccupancyGrid) -> None:
        self._observation = msg

    def _on_status(self, msg: String) -> None:
        self.bridge_status = msg.data

    # -------------------------------------------------------------- the timer: act
    def _on_tick(self) -> None:
        initial, self._initial = self._initial, None
        if initial is not None:
            pose, self.started_at = initial
            self.mapper.start(pose)
            self.moved_at, self.look_due = self.started_at, True
            self._publish_pose()
            self._publish_map()
        moves, self._moves = self._moves, []
        for text, _ in moves:
            self._take_move(text)
        obs, self._observation = self._observation, None
        if obs is not None and self.mapper.pose is not None:
            self._take_observation(obs)

    def _take_move(self, text: str) -> None:
        try:
            move = Move.from_json(text)
        except ValueError as exc:
            throttled(self, self.throttle, "move", f"{ifc.FIREBIRD_MOVE.name}: a message that {exc}; ignored", True)
            return
        if self.mapper.pose is None or (self.started_at is not None and move.started < self.started_at):
            self.dropped_moves += 1   # a move of the episode before (or before any initial pose)
            return
        self.mapper.apply_move(move)
        self.moves += 1
        self.moved_at, self.look_due = move.ended, True
        self._publish_pose()

    def _take_observation(self, msg: OccupancyGrid) -> None:
        g = self.grid
        if (msg.info.width, msg.info.height) != (g.cols, g.rows) or len(msg.data) != g.rows * g.cols:
            throttled(self, self.throttle, "observation", f"{ifc.ONBOARD_OBSERVATION.name}: a {msg.info.width}x"
                      f"{msg.info.height} grid, this mapper's is {g.cols}x{g.rows} (config/onboard.yaml perception); "
                      "ignored", True)
            return
        stamp = _seconds(msg.header.stamp)
        moving = self.bridge_status == ifc.FIREBIRD_MOVING
        if moving or self.moved_at is None or stamp < self.moved_at + self.settings.settle_s:
            return   # a frame of the robot in motion, or from before the last move ended
        if self.look_due:
            labels = np.frombuffer(bytes(msg.data), dtype=np.int8)
            self.mapper.look(labels)
            self.looks += 1
            self.look_due = False
            self._publish_map()
        self._publish_pose()
        self.pub_state.publish(ifc.state_message(self.mapper.state(), self.spec.rows, self.spec.cols, self.bits))

    # -------------------------------------------------------------- out
    def _publish_pose(self) -> None:
        p = self.mapper.pose
        self.pub_pose.publish(Pose2D(x=float(p.x), y=float(p.y), theta=float(math.remainder(p.theta, 2 * math.pi))))

    def _publish_map(self) -> None:
        msg = OccupancyGrid()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = MAP_FRAME
        msg.info.map_load_time = msg.header.stamp
        msg.info.resolution = float(self.settings.cell_size_m)
        msg.info.width, msg.info.height = self.spec.cols, self.spec.rows
        msg.info.origin.orientation.w = 1.0
        msg.data = array.array("b", self.mapper.occupancy())
        self.pub_map.publish(msg)

    def _report(self) -> diagnostics.Status:
        p, m = self.mapper.pose, self.mapper
        values = {"moves": self.moves, "looks": self.looks, "corrections": m.corrections,
                  "dropped moves": self.dropped_moves, "cells seen": int(m.seen.sum()),
                  "pose": None if p is None else f"{p.x:.3f}, {p.y:.3f}, {math.degrees(p.theta):.1f} deg",
                  "last correction": "dx {:.2f}, dy {:.2f} cells, {:.1f} deg".format(
                      m.last_correction[0], m.last_correction[1], math.degrees(m.last_correction[2]))}
        if p is None:
            return diagnostics.status(self.get_name(), diagnostics.WARN, f"no {ifc.INITIAL_POSE.name} yet", values)
        return diagnostics.status(self.get_name(), diagnostics.OK, f"{self.looks} looks, {self.moves} moves", values)


def main(args=None) -> int:
    return run(MapperNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
