"""The viz node as ``ros2 run gridnav_viz viz`` starts it, on its own domain.

The probe plays the graph (grid_state, robot_pose, action, agent/q_values, agent/episode,
sim/episode, firebird/status, camera/image_raw) and reads what the node shows: the latched
viz/occupancy, viz/path and viz/markers (under a namespace, as a robot's graph runs), and
with a plain WebSocket client every channel of its Foxglove server.
"""

import contextlib
import json
import math
import re
import socket
import struct
import time

import numpy as np
import pytest
from geometry_msgs.msg import Pose2D
from sensor_msgs.msg import Image
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, MultiArrayLayout, String, UInt8, UInt8MultiArray
from visualization_msgs.msg import Marker
from websockets.sync.client import connect

from gridnav_core import image as image_codec, interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_viz.channels import channel_specs
from gridnav_viz.geometry import ArenaFrame, yaw_of_quaternion
from launch_harness import NodeProcess

pytestmark = pytest.mark.ros

SPEC = GridSpec.from_config()
FRAME = ArenaFrame.from_config(SPEC)
NS = "/robot1"
OBSTACLES = [(3, 3), (4, 5)]
THROTTLE_S = 0.3
SUBPROTOCOL = "foxglove.sdk.v1"   # what foxglove-sdk 0.30 accepts (it refuses foxglove.websocket.v1)


def state_msg(agent, obstacles=OBSTACLES):
    return ifc.state_message(SPEC.encode(agent, obstacles, dtype=np.uint8), SPEC.rows, SPEC.cols, SPEC.bits_per_cell)


def q_msg(values):
    msg = Float32MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(label="headings", size=8, stride=8)]))
    msg.data = [float(v) for v in values]
    return msg


def expected_occupancy(obstacles):
    data = [0] * (SPEC.rows * SPEC.cols)
    for r, c in obstacles:
        data[(SPEC.rows - 1 - r) * SPEC.cols + c] = 100
    return data


def path_cells(msg):
    """The path's points as grid cells (row, col) where they are cell centres."""
    out = []
    for p in msg.poses:
        x, y = p.pose.position.x / FRAME.cell, p.pose.position.y / FRAME.cell
        out.append((round(FRAME.rows - y - 0.5, 6), round(x - 0.5, 6)))
    return out


def by_ns(msg):
    found = {}
    for m in msg.markers:
        if m.action == m.ADD:
            found.setdefault(m.ns, []).append(m)
    return found


class Graph:
    """The probe's publishers and recorders, under ``namespace``."""

    INPUTS = {"state": ifc.GRID_STATE, "pose": ifc.ROBOT_POSE, "action": ifc.ACTION, "q": ifc.Q_VALUES,
              "agent_episode": ifc.AGENT_EPISODE, "sim_episode": ifc.SIM_EPISODE, "status": ifc.FIREBIRD_STATUS,
              "camera": ifc.CAMERA_IMAGE}

    def __init__(self, probe, namespace=""):
        self.probe, self.ns = probe, namespace
        for t in (ifc.OCCUPANCY, ifc.PATH, ifc.MARKERS):
            probe.subscribe(t, namespace=namespace)
        self.pub = {k: probe.publisher(t, namespace=namespace) for k, t in self.INPUTS.items()}

        self.sent = None   # when the last input went out: what is waited for must come after it

    def ready(self, *kinds):
        for kind in kinds:
            self.probe.wait_for_subscriber(self.pub[kind], timeout=20)

    def send(self, kind, msg):
        self.sent = time.monotonic()
        self.pub[kind].publish(msg)

    def send_until(self, kind, msg, topic, predicate, timeout=10.0):
        """Send ``msg`` until ``topic`` shows it (robot_pose is read best effort: a copy may drop)."""
        deadline = time.monotonic() + timeout
        self.sent = time.monotonic()
        while True:
            self.pub[kind].publish(msg)
            try:
                return self.probe.wait_for(topic.absolute(self.ns), predicate, timeout=0.5, since=self.sent)
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise

    def wait(self, topic, predicate, timeout=10.0):
        """The first message of ``topic`` since the last :meth:`send` that satisfies ``predicate``."""
        return self.probe.wait_for(topic.absolute(self.ns), predicate, timeout=timeout, since=self.sent)


# ------------------------------------------------------------------ RViz topics
@pytest.fixture
def viz(probe, domain_id):
    node = NodeProcess("viz", "--ros-args", "-r", f"__ns:={NS}", domain_id=domain_id,
                       params={"foxglove_port": 0, "rate_hz": 20.0, "log_throttle_s": THROTTLE_S})
    try:
        probe.wait_for_node("viz", timeout=20)
        yield node
    finally:
        node.stop()   # SIGINT; asserts exit status 0


def test_occupancy_path_and_markers_follow_the_graph_under_a_namespace(probe, viz):
    g = Graph(probe, NS)
    g.ready("state", "pose", "action")
    viz.wait_for_output(r"-> /robot1/viz/occupancy, /robot1/viz/path, /robot1/viz/markers; no Foxglove server")
    # before anything: the goal row, and an empty path (latched, so this late reader has them)
    g.wait(ifc.MARKERS, lambda m: list(by_ns(m)) == ["goal"])
    g.wait(ifc.PATH, lambda m: m.header.frame_id == "arena" and not m.poses)

    g.send("state", state_msg((6, 2)))
    grid = g.wait(ifc.OCCUPANCY, lambda m: list(m.data) == expected_occupancy(OBSTACLES))
    assert (grid.header.frame_id, grid.info.width, grid.info.height) == ("arena", 10, 8)
    assert grid.info.resolution == pytest.approx(0.25) and grid.info.origin.position.x == 0.0
    markers = g.wait(ifc.MARKERS, lambda m: "robot" in by_ns(m))
    assert markers.markers[0].action == markers.markers[0].DELETEALL
    found = by_ns(markers)
    robot = found["robot"][0]
    assert (robot.pose.position.x, robot.pose.position.y) == pytest.approx(FRAME.cell_centre((6, 2)))
    assert robot.header.frame_id == "arena" and robot.type == robot.CYLINDER
    assert sorted((round(m.pose.position.x, 4), round(m.pose.position.y, 4)) for m in found["obstacles"]) == sorted(
        tuple(round(v, 4) for v in FRAME.cell_centre(o)) for o in OBSTACLES)
    goal = found["goal"][0]
    assert goal.pose.position.y == pytest.approx(FRAME.height_m - FRAME.cell / 2)

    # the heading it is about to take: an arrow per action
    for k in (1, 6):
        g.send("action", UInt8(data=k))
        arrow = g.wait(ifc.MARKERS, lambda m, k=k: "action" in by_ns(m) and abs(
            yaw_of_quaternion(*_q(by_ns(m)["action"][0])) - _yaw(k)) < 1e-6)
        assert by_ns(arrow)["action"][0].type == arrow.markers[0].ARROW

    # cell centres make the path while no pose comes
    for n, agent in enumerate([(5, 3), (4, 3)], start=2):
        g.send("state", state_msg(agent))
        g.wait(ifc.PATH, lambda m, n=n: len(m.poses) == n)
    path = g.wait(ifc.PATH, lambda m: len(m.poses) == 3)
    assert path_cells(path) == [(6, 2), (5, 3), (4, 3)]
    assert yaw_of_quaternion(*_q(path.poses[2].pose)) == pytest.approx(math.pi / 2)   # reached going north

    # a new layout: a new path
    g.send("state", state_msg((4, 3), [(2, 2)]))
    g.wait(ifc.OCCUPANCY, lambda m: list(m.data) == expected_occupancy([(2, 2)]))
    g.wait(ifc.PATH, lambda m: path_cells(m) == [(4, 3)])
    # a jump of two cells: a new path
    g.send("state", state_msg((2, 3), [(2, 2)]))
    g.wait(ifc.PATH, lambda m: path_cells(m) == [(2, 3)])

    # poses, when they come, are the path's points (x column, y row, theta clockwise from north)
    path = g.send_until("pose", Pose2D(x=3.5, y=2.0, theta=math.pi / 2), ifc.PATH, lambda m: len(m.poses) == 2)
    last = path.poses[-1].pose
    assert (last.position.x, last.position.y) == pytest.approx(FRAME.point(3.5, 2.0))
    assert yaw_of_quaternion(*_q(last)) == pytest.approx(0.0, abs=1e-9)                # facing east
    facing = g.wait(ifc.MARKERS, lambda m: "facing" in by_ns(m))
    assert by_ns(facing)["robot"][0].pose.position.y == pytest.approx(FRAME.point(3.5, 2.0)[1])


def test_bad_messages_are_logged_throttled_and_the_node_goes_on(probe, viz):
    g = Graph(probe, NS)
    g.ready("state", "q", "agent_episode", "action")
    bad = [("state", UInt8MultiArray(data=bytes(10)), r"ignored a message on /robot1/grid_state: must carry 240 bits"),
           ("q", q_msg([1.0, 2.0]), r"ignored a message on /robot1/agent/q_values: must carry 8 values"),
           ("agent_episode", String(data="{not json"), r"ignored a message on /robot1/agent/episode: is not JSON"),
           ("action", UInt8(data=9), r"ignored a message on /robot1/action: action 9 is not a heading 0..7")]
    for kind, msg, pattern in bad:
        g.pub[kind].publish(msg)
        viz.wait_for_output(pattern, timeout=10)
        assert viz.alive(), kind
    # a flood of one kind is logged now and then, not once a message
    before = viz.output().count("grid_state: must carry")
    started = time.monotonic()
    for _ in range(30):
        g.send("state", UInt8MultiArray(data=bytes(10)))
    g.send("state", state_msg((6, 6)))   # read in order: the flood has been read once this shows
    g.wait(ifc.MARKERS, lambda m: "robot" in by_ns(m) and abs(
        by_ns(m)["robot"][0].pose.position.x - FRAME.cell_centre((6, 6))[0]) < 1e-6)
    flood_s = time.monotonic() - started
    logged = viz.output().count("grid_state: must carry") - before
    assert logged <= 2 + flood_s / THROTTLE_S, f"{logged} lines for a flood of 30 in {flood_s:.2f} s"
    assert "Traceback" not in viz.output()


def _q(obj):
    o = obj.pose.orientation if hasattr(obj, "pose") else obj.orientation
    return o.x, o.y, o.z, o.w


def _yaw(action):
    dr, dc = SPEC.deltas[action]
    return math.atan2(-dr, dc)


# ------------------------------------------------------------------ Foxglove
class FoxgloveClient:
    """A plain client of the Foxglove WebSocket protocol: channels from ``advertise``, then
    ``subscribe``, then binary message frames (opcode 1, subscription id u32, time u64, payload)."""

    def __init__(self, port, timeout=15.0):
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                                                    open_timeout=timeout, proxy=None, max_size=None, compression=None))
        assert self.ws.subprotocol == SUBPROTOCOL
        self.channels: dict[str, dict] = {}       # topic -> advertised channel
        self.info = None
        self.subscriptions: dict[int, str] = {}   # subscription id -> topic
        self.received: dict[str, list[bytes]] = {}

    def wait_for_channels(self, topics, timeout=15.0):
        deadline = time.monotonic() + timeout
        while not set(topics) <= set(self.channels):
            left = deadline - time.monotonic()
            assert left > 0, f"advertised {sorted(self.channels)}, expected {sorted(topics)}"
            self._read(min(left, 1.0))

    def subscribe(self, topics):
        subs = []
        for topic in topics:
            sid = len(self.subscriptions) + 1
            self.subscriptions[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def _read(self, timeout):
        try:
            frame = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                self.info = msg
            elif msg["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in msg["channels"]})
            return
        opcode, sid, _stamp = struct.unpack_from("<BIQ", frame)
        if opcode == 1 and sid in self.subscriptions:
            self.received.setdefault(self.subscriptions[sid], []).append(frame[13:])

    def pump(self, until, act=lambda: None, every=0.3, timeout=30.0):
        """Read frames until ``until()``, calling ``act()`` every ``every`` seconds meanwhile."""
        deadline = time.monotonic() + timeout
        next_act = 0.0
        while not until():
            now = time.monotonic()
            assert now < deadline, f"received {sorted((t, len(v)) for t, v in self.received.items())}"
            if now >= next_act:
                act()
                next_act = now + every
            self._read(0.05)

    def json(self, topic):
        return [json.loads(p) for p in self.received.get(topic, [])]

    def close(self):
        self._stack.close()


def test_a_foxglove_client_gets_every_channel_and_a_late_one_the_last_values(probe, domain_id):
    node = NodeProcess("viz", domain_id=domain_id,
                       params={"foxglove_port": -1, "rate_hz": 20.0, "foxglove_image_hz": 20.0})
    clients = []
    try:
        port = int(node.wait_for_output(r"Foxglove at ws://127\.0\.0\.1:(\d+) \(10 channels\)").group(1))
        g = Graph(probe)
        g.ready("state", "pose", "action", "q", "agent_episode", "sim_episode", "status")
        specs = channel_specs()
        topics = {key: spec.topic for key, spec in specs.items()}
        client = FoxgloveClient(port)
        clients.append(client)
        client.wait_for_channels(topics.values())
        assert client.info["op"] == "serverInfo"
        schemas = {t: c["schemaName"] for t, c in client.channels.items()}
        assert schemas[topics["camera"]] == "foxglove.RawImage" and schemas[topics["scene"]] == "foxglove.SceneUpdate"
        assert schemas[topics["path"]] == "foxglove.PosesInFrame" and schemas[topics["pose"]] == "foxglove.PoseInFrame"
        assert all(client.channels[t]["encoding"] == "json" for k, t in topics.items()
                   if specs[k].schema == "json")
        client.subscribe(topics.values())

        q = [0.5, 1.5, -0.25, 0.0, 2.0, -1.0, 0.75, 0.125]
        camera = image_codec.fill(Image(), np.full((48, 64, 3), 90, np.uint8), "bgr8")
        agents = iter([(6, 2), (5, 3)] * 1000)

        def publish_everything():
            g.send("state", state_msg(next(agents)))
            g.send("pose", Pose2D(x=2.5, y=6.5, theta=0.3))
            g.send("action", UInt8(data=4))
            g.send("q", q_msg(q))
            g.send("agent_episode", String(data=json.dumps({"episode": 1, "outcome": "success", "steps": 5})))
            g.send("sim_episode", String(data=json.dumps({"episode": 1, "outcome": "collision",
                                                                 "final_cell": [4, 4]})))
            g.send("status", String(data="moving"))
            g.send("camera", camera)   # read only once the client watches the camera channel

        client.pump(lambda: set(topics.values()) <= set(client.received), publish_everything)

        record = client.json(topics["q_values"])[-1]
        assert record["q"] == pytest.approx(q) and record["greedy"] == 4 and record["headings"][0] == "N"
        assert client.json(topics["action"])[-1] == {"action": 4, "heading": "S", "heading_deg": 180.0}
        assert client.json(topics["status"])[-1] == {"status": "moving"}
        assert client.json(topics["agent_episode"])[-1]["outcome"] == "success"
        assert client.json(topics["sim_episode"])[-1]["outcome"] == "collision"
        frame = client.received[topics["camera"]][-1]
        assert b"bgr8" in frame and len(frame) >= 48 * 64 * 3
        picture = client.received[topics["grid_image"]][-1]
        assert b"rgb8" in picture and len(picture) >= 8 * 10 * 24 * 24 * 3
        for key in ("pose", "path", "scene"):
            assert b"arena" in client.received[topics[key]][-1], key

        # An episode's end, once the viz has read it (its Foxglove echo), makes the next start a
        # new path, even one cell away from where the last path ended.
        g.send_until("pose", Pose2D(x=5.5, y=5.5, theta=0.0), ifc.PATH, lambda m: path_cells(m)[-1:] == [(5, 5)])
        seen = len(client.json(topics["agent_episode"]))
        g.send("agent_episode", String(data=json.dumps({"episode": 2, "outcome": "timeout", "steps": 50})))
        client.pump(lambda: any(r["episode"] == 2 for r in client.json(topics["agent_episode"])[seen:]))
        g.send_until("pose", Pose2D(x=6.5, y=6.5, theta=0.0), ifc.PATH, lambda m: path_cells(m) == [(6, 6)])

        # A client that comes later gets the last status, episode and scene at once (Foxglove has
        # no latching; the node sends each channel's last message to a new subscriber).
        late = FoxgloveClient(port)
        clients.append(late)
        wanted = [topics["status"], topics["agent_episode"], topics["scene"], topics["q_values"]]
        late.wait_for_channels(wanted)
        late.subscribe(wanted)
        late.pump(lambda: set(wanted) <= set(late.received))
        assert late.json(topics["status"])[-1] == {"status": "moving"}
        assert late.json(topics["agent_episode"])[-1]["episode"] == 2

        # Nobody watches the camera any more: the node stops reading it (1 MB frames).
        clients.remove(client)
        client.close()
        deadline = time.monotonic() + 15
        while any(i.node_name == "viz" for i in probe.node.get_subscriptions_info_by_topic("/camera/image_raw")):
            assert time.monotonic() < deadline, "viz still reads the camera with no one watching it"
            time.sleep(0.05)
    finally:
        node.stop()   # with the clients still connected: Ctrl-C exits 0
        for c in clients:
            c.close()
    for problem in ("Traceback", "Callback failed"):   # e.g. a server callback the node lacks
        assert problem not in node.output(), node.output()[-3000:]


# ------------------------------------------------------------------ the on-board graph
def onboard_msg(agent, obstacles=(), seen=()):
    from gridnav_core.onboard import OnboardLayout
    layout = OnboardLayout(SPEC)
    return ifc.state_message(layout.encode(agent, obstacles, [agent, *obstacles, *seen], dtype=np.uint8),
                             SPEC.rows, SPEC.cols, layout.bits_per_cell)


def map_msg(data):
    from nav_msgs.msg import OccupancyGrid
    grid = OccupancyGrid()
    grid.header.frame_id = "arena"
    grid.info.width, grid.info.height, grid.info.resolution = SPEC.cols, SPEC.rows, FRAME.cell
    grid.data = [int(v) for v in data]
    return grid


def test_the_on_board_view_shows_the_map_the_robot_s_knowledge_and_the_true_pose_beside_the_estimate(
        probe, domain_id):
    """onboard:=true (bringup --onboard --foxglove): viz/occupancy is the mapper's map with its unknown
    cells, the known obstacles grow without starting a new path, the sim's true pose is a marker
    beside the estimate and a Foxglove channel, and the camera channel is the robot's own."""
    node = NodeProcess("viz", domain_id=domain_id, params={"foxglove_port": -1, "rate_hz": 20.0, "onboard": True,
                                                           "foxglove_image_hz": 20.0})
    client = None
    try:
        port = int(node.wait_for_output(r"Foxglove at ws://127\.0\.0\.1:(\d+) \(11 channels\)").group(1))
        for t in (ifc.OCCUPANCY, ifc.PATH, ifc.MARKERS):
            probe.subscribe(t)
        pub = {k: probe.publisher(t) for k, t in (("state", ifc.ONBOARD_GRID_STATE), ("map", ifc.MAP),
                                                   ("pose", ifc.ROBOT_POSE), ("truth", ifc.SIM_POSE),
                                                   ("camera", ifc.ONBOARD_IMAGE))}
        for k in ("state", "map", "truth"):
            probe.wait_for_subscriber(pub[k], timeout=20)
        known = [-1] * (SPEC.rows * SPEC.cols)
        known[(SPEC.rows - 1 - 6) * SPEC.cols + 2] = 0        # the start cell, free
        known[(SPEC.rows - 1 - 5) * SPEC.cols + 2] = 100      # a block seen ahead
        sent = time.monotonic()
        pub["map"].publish(map_msg(known))
        probe.wait_for("/viz/occupancy", lambda m: list(m.data) == known, timeout=10, since=sent)
        pub["state"].publish(onboard_msg((6, 2), [(5, 2)], [(5, 1)]))
        probe.wait_for("/viz/path", lambda m: path_cells(m) == [(6, 2)], timeout=10, since=sent)
        pub["state"].publish(onboard_msg((6, 2), [(5, 2), (4, 1)], [(5, 1)]))     # one more block seen
        markers = probe.wait_for("/viz/markers", lambda m: len(by_ns(m).get("obstacles", [])) == 2, timeout=10,
                                 since=sent)
        assert "truth" not in by_ns(markers)
        pub["state"].publish(onboard_msg((5, 1), [(5, 2), (4, 1)], [(6, 2)]))      # drove north-west
        probe.wait_for("/viz/path", lambda m: path_cells(m) == [(6, 2), (5, 1)], timeout=10, since=sent)

        def truth_at(m, x=1.6, y=5.4):
            found = by_ns(m).get("truth", [])
            return any(abs(t.pose.position.x - FRAME.point(x, y)[0]) < 1e-6 and
                       abs(t.pose.position.y - FRAME.point(x, y)[1]) < 1e-6 for t in found)

        deadline = time.monotonic() + 10
        while True:   # the sim's pose is best effort: sent until it shows
            pub["truth"].publish(Pose2D(x=1.6, y=5.4, theta=-0.7))
            try:
                markers = probe.wait_for("/viz/markers", truth_at, timeout=0.5, since=sent)
                break
            except TimeoutError:
                assert time.monotonic() < deadline, "no true pose marker"
        assert {m.type for m in by_ns(markers)["truth"]} == {Marker.CYLINDER, Marker.ARROW}

        specs = channel_specs(onboard=True)
        assert specs["camera"].topic == "/onboard/image_raw" and specs["true_pose"].topic == "/sim/pose"
        assert specs["grid_image"].topic == "/onboard/grid_state/image"
        client = FoxgloveClient(port)
        wanted = [specs[k].topic for k in ("true_pose", "grid_image", "camera")]
        client.wait_for_channels(wanted)
        client.subscribe(wanted)
        frame = image_codec.fill(Image(), np.full((48, 64, 3), 90, np.uint8), "bgr8")

        def publish():
            pub["truth"].publish(Pose2D(x=1.6, y=5.4, theta=-0.7))
            pub["state"].publish(onboard_msg((5, 1), [(5, 2), (4, 1)], [(6, 2)]))
            pub["camera"].publish(frame)

        client.pump(lambda: set(wanted) <= set(client.received), publish)
        assert b"arena" in client.received[specs["true_pose"].topic][-1]
        assert b"bgr8" in client.received[specs["camera"].topic][-1]
    finally:
        node.stop()
        if client is not None:
            client.close()
    assert "Traceback" not in node.output()


# ------------------------------------------------------------------ refusals
def _refused(domain_id, params):
    node = NodeProcess("viz", domain_id=domain_id, params=params)
    node.proc.wait(20)
    assert node.stop(expect=2) == 2
    out = node.output()
    assert "Traceback" not in out, out
    return out


def test_bad_parameters_stop_the_node_with_a_named_error(domain_id):
    out = _refused(domain_id, {"foxglove_port": 70000})
    assert "error: viz: foxglove_port must be a TCP port 1..65535, 0 (no server) or -1 (any free port), got 70000" in out


def test_a_taken_port_stops_the_node_with_a_named_error(domain_id):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        out = _refused(domain_id, {"foxglove_port": port})
    assert re.search(rf"error: viz: cannot serve Foxglove on 127\.0\.0\.1:{port}: .*[Aa]ddress already in use", out), out


def test_camera_frames_go_as_jpeg_when_asked_and_bad_frames_are_refused():
    from gridnav_viz.foxglove_view import FoxgloveView
    view = FoxgloveView("127.0.0.1", -1, jpeg_quality=80)
    client = None
    try:
        client = FoxgloveClient(view.port)
        topic = view.specs["camera"].topic
        client.wait_for_channels([topic])
        assert client.channels[topic]["schemaName"] == "foxglove.CompressedImage"
        client.subscribe([topic])
        client.pump(lambda: view.watched("camera"))
        rgb = np.zeros((48, 64, 3), np.uint8)
        rgb[:, :32] = (255, 0, 0)
        assert view.send_camera(image_codec.fill(Image(), rgb, "rgb8")) < rgb.nbytes
        client.pump(lambda: topic in client.received)
        payload = client.received[topic][0]
        assert b"jpeg" in payload and b"\xff\xd8\xff" in payload     # a JPEG's start-of-image marker
        with pytest.raises(image_codec.ImageError, match="unsupported image encoding 'mono8'"):
            view.send_camera(Image(height=2, width=2, encoding="mono8", step=2, data=bytes(4)))
    finally:
        if client is not None:
            client.close()
        view.close()
