"""The interface contract of the gridnav graph: every topic and service, its type and its QoS.

Every node, tool, test and benchmark takes names, types and QoS profiles from
here; docs/interfaces.md is this module's table (``python -m
gridnav_core.interfaces`` prints it, and a test holds the two together).

Names are relative, so a robot's whole graph runs under a namespace unchanged
(``--ros-args -r __ns:=/robot1`` gives ``/robot1/grid_state``); in the root
namespace ``grid_state`` is ``/grid_state``. Message and QoS classes are
imported only when asked for, so this module loads without a ROS graph.

The ``/grid_state`` wire format is the grid world's state encoding
(:mod:`gridnav_core.gridworld`): a ``std_msgs/UInt8MultiArray`` of
rows x cols x bits bytes of 0/1, laid out by :func:`state_layout`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Qos:
    """A QoS profile, described without rclpy (``profile()`` builds the real one)."""

    reliability: str      # reliable | best_effort
    durability: str       # volatile | transient_local
    depth: int            # keep last this many
    why: str = ""

    def profile(self):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                          reliability=getattr(ReliabilityPolicy, self.reliability.upper()),
                          durability=getattr(DurabilityPolicy, self.durability.upper()))

    def describe(self) -> str:
        durability = ", transient local" if self.durability == "transient_local" else ""
        return f"{self.reliability.replace('_', ' ')}{durability}, keep last {self.depth}"


def latched(depth: int = 1) -> Qos:
    """Reliable, transient local: a late subscriber still gets the last ``depth`` messages."""
    return Qos("reliable", "transient_local", depth, "a late subscriber still gets the last value(s)")


#: Camera frames: keep last 1, so a frame that arrives while one is being read replaces the
#: waiting one instead of queueing behind it. Reliable, not the usual sensor-data best effort:
#: a 640x512 bgr8 frame is about 1 MB, many UDP fragments, and with Fast DDS's default buffers
#: a best-effort reader on this machine got 22 of 150 frames sent 30 ms apart (reliable: 150 of
#: 150). A camera that publishes best effort needs perception's
#: ``qos_overrides./camera/image_raw.subscription.reliability:=best_effort``.
IMAGE = Qos("reliable", "volatile", 1, "the newest frame replaces a waiting one")
#: What a camera publishes with: its writer keeps the last 10 frames, so a reader that wants
#: every frame (a bag recorder, whose own queue is deep) gets each one even when it stalls for
#: a few frame periods; a reader with IMAGE's depth 1 (perception) still holds only the newest.
CAMERA_WRITER = Qos("reliable", "volatile", 10, "a recorder misses no frame; readers of depth 1 get the newest")
#: The newest state and pose: every reader gets the newest one, and a late reader gets none
#: rather than a stale one (the agent must not act on an old world).
NEWEST = Qos("reliable", "volatile", 1, "the newest value only; none that is stale")
#: What the bridge reads poses with: best effort accepts a reliable publisher too.
NEWEST_BEST_EFFORT = Qos("best_effort", "volatile", 1, "the newest pose, from any publisher")
#: Commands: none lost, in order.
COMMANDS = Qos("reliable", "volatile", 10, "none lost")
#: Events for people and tools (JSON per episode, progress).
EVENTS = Qos("reliable", "volatile", 100, "none lost while a reader is there")
#: Ground truth of each frame, for tests.
GROUND_TRUTH = Qos("reliable", "volatile", 10, "")


@dataclass(frozen=True)
class Topic:
    name: str                 # relative: resolved against the node's namespace
    type: str                 # package/msg/Type
    qos: Qos                  # what the publisher offers (and readers use, unless reader_qos)
    publishers: str
    readers: str
    meaning: str
    reader_qos: Qos | None = None

    @property
    def msg_type(self):
        return import_type(self.type)

    def pub_qos(self):
        return self.qos.profile()

    def sub_qos(self):
        return (self.reader_qos or self.qos).profile()

    def absolute(self, namespace: str = "") -> str:
        """The full name under ``namespace`` ("" or "/" is the root)."""
        return absolute_name(self.name, namespace)


@dataclass(frozen=True)
class Service:
    name: str
    type: str                 # package/srv/Type
    server: str
    meaning: str

    @property
    def srv_type(self):
        return import_type(self.type)

    def absolute(self, namespace: str = "") -> str:
        return absolute_name(self.name, namespace)


def absolute_name(name: str, namespace: str = "") -> str:
    namespace = namespace.strip("/")
    return f"/{namespace}/{name}" if namespace else f"/{name}"


def import_type(type_name: str):
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


# ------------------------------------------------------------------ the graph's topics
CAMERA_IMAGE = Topic("camera/image_raw", "sensor_msgs/msg/Image", CAMERA_WRITER, "sim or camera", "perception",
                     "the overhead camera: bgr8 (rgb8 accepted), 640x512 for the default calibration",
                     reader_qos=IMAGE)
GRID_STATE = Topic("grid_state", "std_msgs/msg/UInt8MultiArray", NEWEST, "perception", "agent",
                   "the grid state: layout dims rows, cols, bits; rows x cols x bits bytes of 0/1",
                   reader_qos=COMMANDS)
ROBOT_POSE = Topic("robot_pose", "geometry_msgs/msg/Pose2D", NEWEST, "perception (the mapper on board)",
                   "firebird_bridge",
                   "x column, y row (cells), theta clockwise from north (rad, in (-pi, pi])",
                   reader_qos=NEWEST_BEST_EFFORT)
ACTION = Topic("action", "std_msgs/msg/UInt8", COMMANDS, "agent", "firebird_bridge (sim in direct mode)",
               "the heading to move to: 0..7 = N, NE, E, SE, S, SW, W, NW")
MOVE_DONE = Topic("move_done", "std_msgs/msg/UInt32", latched(), "firebird_bridge (sim in direct mode)", "agent",
                  "moves finished so far; 0 at start-up")
FIREBIRD_STATUS = Topic("firebird/status", "std_msgs/msg/String", latched(), "firebird_bridge", "agent, people",
                        "idle, moving, disconnected, estop (latched until released) or inactive (not active: "
                        "unconfigured, inactive or finalized)")
AGENT_EPISODE = Topic("agent/episode", "std_msgs/msg/String", EVENTS, "agent", "people, tools",
                      "one JSON object per episode the agent saw end")
TRAINER_PROGRESS = Topic("trainer/progress", "std_msgs/msg/String", EVENTS, "trainer", "people, tools",
                         "one JSON object per progress report, test evaluation and the end")
SIM_EPISODE = Topic("sim/episode", "std_msgs/msg/String", latched(100), "sim", "bringup, tools, tests",
                    "one JSON object per finished episode (docs/sim.md)")
SIM_SERIAL_PORT = Topic("sim/serial_port", "std_msgs/msg/String", latched(), "sim (serial mode)", "bringup",
                        "the path of the emulated robot's pseudo-terminal")
SIM_POSE = Topic("sim/pose", "geometry_msgs/msg/Pose2D", GROUND_TRUTH, "sim", "tests",
                 "ground truth: the pose as drawn in each frame")
SIM_GRID_STATE = Topic("sim/grid_state", "std_msgs/msg/UInt8MultiArray", GROUND_TRUTH, "sim", "tests",
                       "ground truth: the grid state of each frame, laid out as /grid_state")

# ------------------------------------------------------------------ the on-board camera's graph (bringup --onboard)
ONBOARD_IMAGE = Topic("onboard/image_raw", "sensor_msgs/msg/Image", CAMERA_WRITER, "sim (camera: onboard) or the "
                      "robot's camera", "onboard_perception",
                      "the robot's own forward camera: bgr8 (rgb8 accepted), the size camera_info gives",
                      reader_qos=IMAGE)
ONBOARD_CAMERA_INFO = Topic("onboard/camera_info", "sensor_msgs/msg/CameraInfo", latched(), "sim (camera: onboard) "
                            "or the robot's camera", "onboard_perception",
                            "the forward camera's intrinsics (K, plumb_bob D) and frame size; latched")
ONBOARD_OBSERVATION = Topic("onboard/observation", "nav_msgs/msg/OccupancyGrid", NEWEST, "onboard_perception",
                            "mapper", "one frame's local observation in the robot's frame 'base_link' (x ahead, "
                            "y left, m): -1 unseen, 0 free floor, 50 free floor with the end line's tape on it, 100 a "
                            "block or off the board; stamped as its frame")
MAP = Topic("map", "nav_msgs/msg/OccupancyGrid", latched(), "mapper", "people, RViz, Foxglove",
            "what the robot knows so far: -1 unknown, 0 free, 100 obstacle; frame 'arena', 0.25 m cells, as "
            "viz/occupancy")
ONBOARD_GRID_STATE = Topic("onboard/grid_state", "std_msgs/msg/UInt8MultiArray", NEWEST, "mapper",
                           "agent (an onboard policy)",
                           "the on-board state after each look: layout dims rows, cols, bits (4: agent, goal, "
                           "obstacle, unseen; gridnav_core.onboard)", reader_qos=COMMANDS)
FIREBIRD_MOVE = Topic("firebird/move", "std_msgs/msg/String", COMMANDS, "firebird_bridge", "mapper",
                      "one JSON object per executed move: move, action, turn_rad (clockwise), drive_s, drive_cells, "
                      "started, ended (s, ROS clock), aborted")
INITIAL_POSE = Topic("initial_pose", "geometry_msgs/msg/Pose2D", latched(), "sim (camera: onboard), or a person",
                     "mapper", "where the robot was put down for an episode (x column, y row, cells; theta): the "
                     "mapper starts a new map from it")

# ------------------------------------------------------------------ watching and keeping
CAMERA_INFO = Topic("camera/camera_info", "sensor_msgs/msg/CameraInfo", IMAGE, "camera, sim (when read)",
                    "people, tools", "the camera's frame size and its camera_info_file's K and D (zeros: "
                    "uncalibrated), with each frame")
Q_VALUES = Topic("agent/q_values", "std_msgs/msg/Float32MultiArray", EVENTS, "agent", "live view, people",
                 "the Q-values of the 8 headings for the state the agent acted on (dim label: headings)")
DEBUG_IMAGE = Topic("perception/debug_image", "sensor_msgs/msg/Image", IMAGE, "perception (when read)", "people",
                    "the frame warped top-down with the grid, the obstacle cells read and the pose found")
DIAGNOSTICS = Topic("diagnostics", "diagnostic_msgs/msg/DiagnosticArray", GROUND_TRUTH, "every node", "people, tools",
                    "each node's health: a DiagnosticStatus with its key values, about once a second")
OCCUPANCY = Topic("viz/occupancy", "nav_msgs/msg/OccupancyGrid", latched(), "viz", "RViz, Foxglove",
                  "the obstacle cells as an occupancy grid in frame 'arena' (0.25 m cells)")
PATH = Topic("viz/path", "nav_msgs/msg/Path", latched(), "viz", "RViz, Foxglove",
             "the episode's path so far (cell centres, frame 'arena')")
MARKERS = Topic("viz/markers", "visualization_msgs/msg/MarkerArray", latched(), "viz", "RViz, Foxglove",
                "the goal line, the robot and the heading it is about to take (frame 'arena')")
TRANSITION = Topic("agent/transition", "std_msgs/msg/UInt8MultiArray", EVENTS, "agent", "recorders, the fleet learner",
                   "one real transition (state, action, reward, next state, done), gridnav_core.transitions' bytes")
WEIGHTS = Topic("learner/weights", "std_msgs/msg/UInt8MultiArray", latched(), "fleet learner", "agents",
                "the newest weights: run, version and network spec, then a gridnav checkpoint's bytes (gridnav_agent.weights)")
LEARNER_STATUS = Topic("learner/status", "std_msgs/msg/String", latched(), "fleet learner", "fleet, people, tests",
                       "one JSON object: weights version, updates, and per robot transitions and episodes")

ABORT_EPISODE = Service("sim/abort", "std_srvs/srv/Trigger", "sim", "end the episode under way as aborted (a "
                        "fault, never scored) on sim/episode; the next starts on reset")
AGENT_ABORT = Service("agent/abort", "std_srvs/srv/Trigger", "agent", "without a sim: end the episode under way as "
                      "aborted on agent/episode, and pause")
RESET = Service("reset", "std_srvs/srv/Trigger", "sim", "start the next episode now; the reply's message is its "
                "layout as JSON")
SET_LEARNING = Service("agent/set_learning", "std_srvs/srv/SetBool", "agent (train and follow modes)",
                       "true: learn with exploration; false: greedy, not learning")
AGENT_PAUSE = Service("agent/pause", "std_srvs/srv/SetBool", "agent",
                      "true: send no new action (the robot rests after its move) until false")
ESTOP = Service("firebird/estop", "std_srvs/srv/SetBool", "firebird_bridge",
                "true: stop the robot now and refuse every action until false; state on firebird/status")
LEARNER_SET_LEARNING = Service("learner/set_learning", "std_srvs/srv/SetBool", "fleet learner",
                               "false: pay the owed updates, broadcast, then freeze the weights (a test block); "
                               "true: learn again")

TOPICS = (CAMERA_IMAGE, GRID_STATE, ROBOT_POSE, ACTION, MOVE_DONE, FIREBIRD_STATUS, AGENT_EPISODE, TRAINER_PROGRESS,
          SIM_EPISODE, SIM_SERIAL_PORT, SIM_POSE, SIM_GRID_STATE, CAMERA_INFO, Q_VALUES, DEBUG_IMAGE, DIAGNOSTICS,
          OCCUPANCY, PATH, MARKERS, TRANSITION, WEIGHTS, LEARNER_STATUS, ONBOARD_IMAGE, ONBOARD_CAMERA_INFO,
          ONBOARD_OBSERVATION, MAP, ONBOARD_GRID_STATE, FIREBIRD_MOVE, INITIAL_POSE)
SERVICES = (RESET, ABORT_EPISODE, SET_LEARNING, AGENT_PAUSE, AGENT_ABORT, ESTOP, LEARNER_SET_LEARNING)

# ------------------------------------------------------------------ managed (lifecycle) nodes
#: The drivers that are lifecycle nodes (gridnav_core.managed): bringup drives their transitions.
MANAGED_NODES = ("firebird_bridge", "camera")
#: rclpy's lifecycle services of a managed node, each under the node's own name
#: (``/firebird_bridge/change_state``): :func:`lifecycle_service` gives the full name.
CHANGE_STATE = Service("change_state", "lifecycle_msgs/srv/ChangeState", "each managed node",
                       "a transition: configure, activate, deactivate, cleanup, shutdown (by label or id)")
GET_STATE = Service("get_state", "lifecycle_msgs/srv/GetState", "each managed node",
                    "the state: unconfigured, inactive, active or finalized")
GET_AVAILABLE_TRANSITIONS = Service("get_available_transitions", "lifecycle_msgs/srv/GetAvailableTransitions",
                                    "each managed node", "the transitions that can be made from the state it is in")
GET_AVAILABLE_STATES = Service("get_available_states", "lifecycle_msgs/srv/GetAvailableStates",
                               "each managed node", "every state of the state machine")
LIFECYCLE_SERVICES = (CHANGE_STATE, GET_STATE, GET_AVAILABLE_TRANSITIONS, GET_AVAILABLE_STATES)


def lifecycle_service(service: Service, node: str, namespace: str = "") -> str:
    """The full name of a managed node's lifecycle service: ``/robot1/firebird_bridge/change_state``."""
    return absolute_name(f"{node.strip('/')}/{service.name}", namespace)


# ------------------------------------------------------------------ the bridge's status values
#: What ``firebird/status`` says, defined once: the bridge publishes them, the agent, the live
#: view and the tools read them.
FIREBIRD_IDLE = "idle"                  # connected, no move under way
FIREBIRD_MOVING = "moving"              # a move is being played
FIREBIRD_DISCONNECTED = "disconnected"  # the serial port is missing or lost
FIREBIRD_ESTOP = "estop"                # the emergency stop is engaged (latched until released)
FIREBIRD_INACTIVE = "inactive"          # not active (unconfigured, inactive, finalized): actions refused
FIREBIRD_STATES = (FIREBIRD_IDLE, FIREBIRD_MOVING, FIREBIRD_DISCONNECTED, FIREBIRD_ESTOP, FIREBIRD_INACTIVE)
#: The states in which the bridge takes actions: leaving them for disconnected or inactive holds
#: the agent until a person resumes it, as the emergency stop does.
FIREBIRD_DRIVING = (FIREBIRD_IDLE, FIREBIRD_MOVING)

#: An episode record's ``outcome`` (sim/episode, agent/episode) when a fault cut the episode off
#: (a frozen or dead bridge): it is reported, never scored.
ABORTED = "aborted"


# ------------------------------------------------------------------ the /grid_state layout
STATE_DIMS = ("rows", "cols", "bits")


def state_layout(rows: int, cols: int, bits: int):
    """The layout of ``/grid_state``: rows x cols x bits, row-major, feature ``bits * (r * cols + c) + b``."""
    from std_msgs.msg import MultiArrayDimension, MultiArrayLayout
    sizes = (rows, cols, bits)
    return MultiArrayLayout(dim=[
        MultiArrayDimension(label=label, size=size, stride=int(np.prod(sizes[i:])))
        for i, (label, size) in enumerate(zip(STATE_DIMS, sizes))], data_offset=0)


def state_message(state: np.ndarray, rows: int, cols: int, bits: int):
    """A ``/grid_state`` message of a state's bits."""
    import array

    from std_msgs.msg import UInt8MultiArray
    msg = UInt8MultiArray(layout=state_layout(rows, cols, bits))
    msg.data = array.array("B", np.asarray(state, dtype=np.uint8).tobytes())  # bytes, not a list: cheaper
    return msg


class StateError(ValueError):
    """A ``/grid_state`` message that does not carry a state of the expected arena.

    ``kind`` names what is wrong (``layout``, ``size``, ``values``), so a node can log each kind
    of bad state on its own throttle.
    """

    def __init__(self, message: str, kind: str = "state"):
        super().__init__(message)
        self.kind = kind


def read_state(msg, rows: int, cols: int, bits: int) -> np.ndarray:
    """The (rows * cols * bits,) uint8 bits of a ``/grid_state`` message; StateError says what is wrong."""
    dims = [(d.label, int(d.size)) for d in msg.layout.dim]
    if dims and dims != list(zip(STATE_DIMS, (rows, cols, bits))):
        shown = " x ".join(f"{label} {size}" for label, size in dims)
        expected = dict(zip(STATE_DIMS, (rows, cols, bits)))
        labels = [label for label, _ in dims]
        if labels != list(STATE_DIMS):
            kind = "layout labels"
        else:   # the labels are right: name the first size that is not
            kind = "layout " + next(label for label, size in dims if size != expected[label])
        raise StateError(f"must carry a state of rows {rows} x cols {cols} x bits {bits} (this arena), got {shown}",
                         kind)
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if data.size != rows * cols * bits:
        kind = "empty" if data.size == 0 else "too short" if data.size < rows * cols * bits else "too long"
        raise StateError(f"must carry {rows * cols * bits} bits of 0/1 (a {rows}x{cols} arena), got {data.size} values",
                         kind)
    if data.max(initial=0) > 1:
        raise StateError(f"must carry bits of 0/1, got values up to {data.max()}", "values")
    return data


def markdown_table() -> str:
    """docs/interfaces.md's tables."""
    lines = ["| topic | type | QoS | from | to | what |", "|---|---|---|---|---|---|"]
    for t in TOPICS:
        qos = t.qos.describe() + (f" (read {t.reader_qos.describe()})" if t.reader_qos else "")
        lines.append(f"| `{t.name}` | {t.type} | {qos} | {t.publishers} | {t.readers} | {t.meaning} |")
    lines += ["", "| service | type | server | what |", "|---|---|---|---|"]
    for s in SERVICES:
        lines.append(f"| `{s.name}` | {s.type} | {s.server} | {s.meaning} |")
    lines += ["", f"| lifecycle service, under each managed node ({', '.join(MANAGED_NODES)}) | type | what |",
              "|---|---|---|"]
    for s in LIFECYCLE_SERVICES:
        lines.append(f"| `<node>/{s.name}` | {s.type} | {s.meaning} |")
    return "\n".join(lines)


BEGIN = "<!-- generated by `python -m gridnav_core.interfaces`; do not edit by hand -->\n"
END = "\n<!-- end of generated table -->"


def main(argv=None) -> int:
    """Print the tables, or with ``--update FILE`` rewrite them in place between FILE's markers."""
    import sys
    from pathlib import Path

    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--update"] and len(argv) == 2:
        path = Path(argv[1])
        text = path.read_text()
        head, rest = text.split(BEGIN, 1)
        path.write_text(head + BEGIN + markdown_table() + END + rest.split(END, 1)[1])
        return 0
    print(markdown_table())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
