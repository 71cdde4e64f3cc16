"""The console node as ``ros2 run gridnav_viz console`` starts it, on its own domain.

The probe plays the graph: it publishes grid states, the bridge's status and camera frames,
and serves the services the console's controls call (firebird/estop, agent/pause, reset) as
the bridge, the agent and the sim would, with the agent's refusal to resume while the stop is
engaged. A plain WebSocket client (``websockets``) is the page. The page itself, in a real
browser against the real graph: test_console/ (``make test-console``).
"""

import json
import re
import socket
import threading
import time

import cv2
import numpy as np
import pytest
from sensor_msgs.msg import Image
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from websockets.sync.client import connect

from gridnav_core import image as image_codec, interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_core.node import CONSOLE_TOKEN_ENV
from launch_harness import NodeProcess

pytestmark = pytest.mark.ros

SPEC = GridSpec.from_config()
URL = re.compile(r"console: open (http://127\.0\.0\.1:(\d+)/\?token=(\S+))")


def start(domain_id, env=None, **params):
    return NodeProcess("console", domain_id=domain_id, env=env, params={"port": -1, "rate_hz": 20.0, **params})


def socket_of(node, timeout=30):
    """A WebSocket to the console, signed in with the token its log line gives."""
    match = node.wait_for_output(URL.pattern, timeout=timeout)
    return connect(f"ws://127.0.0.1:{match.group(2)}/ws?token={match.group(3)}", open_timeout=10, legacy=True)


class Page:
    """What a page holds: the newest of each section, and the replies, read from the socket in a thread."""

    def __init__(self, ws):
        self.ws = ws
        self.sections, self.replies, self.frames = {}, [], []
        self.changed = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        try:
            for message in self.ws:
                with self.changed:
                    if isinstance(message, bytes):
                        self.frames.append(message)
                    else:
                        m = json.loads(message)
                        if m["type"] == "sections":
                            self.sections.update(m["sections"])
                        elif m["type"] == "reply":
                            self.replies.append(m)
                    self.changed.notify_all()
        except Exception:   # noqa: BLE001: the socket closed
            pass

    def wait(self, predicate, timeout=20.0, what="the page"):
        deadline = time.monotonic() + timeout
        with self.changed:
            while True:
                found = predicate(self)
                if found:
                    return found
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"{what} within {timeout} s: sections {sorted(self.sections)}, "
                                         f"replies {self.replies}")
                self.changed.wait(left)

    def control(self, control, ident, timeout=20.0):
        self.ws.send(json.dumps({"type": "control", "control": control, "id": ident}))
        return self.wait(lambda p: next((r for r in p.replies if r["id"] == ident), None), timeout,
                         f"no reply to {control}")


class FakeGraph:
    """The services the controls call, served by the probe as the bridge, the agent and the sim do."""

    def __init__(self, probe, estop=True, pause=True, reset=True):
        self.calls, self.engaged = [], False
        node = probe.node
        if estop:
            node.create_service(SetBool, ifc.ESTOP.absolute(), self._estop)
        if pause:
            node.create_service(SetBool, ifc.AGENT_PAUSE.absolute(), self._pause)
        if reset:
            node.create_service(Trigger, ifc.RESET.absolute(), self._reset)

    def _estop(self, request, response):
        self.calls.append(("estop", request.data))
        self.engaged = request.data
        response.success, response.message = True, "stop sent" if request.data else "released"
        return response

    def _pause(self, request, response):
        self.calls.append(("pause", request.data))
        if not request.data and self.engaged:
            response.success, response.message = False, "still paused: the emergency stop is engaged"
        else:
            response.success, response.message = True, "paused" if request.data else "running"
        return response

    def _reset(self, request, response):
        self.calls.append(("reset", None))
        response.success, response.message = True, json.dumps({"episode": 2})
        return response


def test_the_page_sees_the_grid_and_its_controls_call_the_graphs_services(probe, domain_id):
    graph = FakeGraph(probe)
    node = start(domain_id)
    try:
        ws = socket_of(node)
        page = Page(ws)
        state = probe.publisher(ifc.GRID_STATE)
        status = probe.publisher(ifc.FIREBIRD_STATUS)
        probe.wait_for_subscriber(state, timeout=20)
        msg = ifc.state_message(SPEC.encode((6, 2), [(3, 3), (4, 5)], dtype=np.uint8), SPEC.rows, SPEC.cols,
                                SPEC.bits_per_cell)
        state.publish(msg)
        page.wait(lambda p: p.sections.get("grid", {}).get("agent") == [6, 2], what="the grid never came")
        assert page.sections["grid"]["obstacles"] == [[3, 3], [4, 5]]
        status.publish(String(data=ifc.FIREBIRD_MOVING))
        page.wait(lambda p: p.sections.get("status", {}).get("bridge") == ifc.FIREBIRD_MOVING, what="no status")
        page.wait(lambda p: p.sections.get("meta", {}).get("reset_available"), what="next episode not offered")

        assert page.control("estop", 1) == {"type": "reply", "id": 1, "control": "estop", "success": True,
                                            "message": "stop sent"}
        refused = page.control("resume", 2)
        assert refused["success"] is False and refused["message"] == "still paused: the emergency stop is engaged"
        assert page.control("release", 3)["success"] and page.control("resume", 4)["success"]
        assert page.control("pause", 5)["message"] == "paused"
        assert json.loads(page.control("next_episode", 6)["message"]) == {"episode": 2}
        assert graph.calls == [("estop", True), ("pause", False), ("estop", False), ("pause", False), ("pause", True),
                               ("reset", None)]
        page.wait(lambda p: len(p.sections.get("controls", {}).get("log", [])) == 6, what="the control log")
        node.wait_for_output(r"console: resume: refused: still paused: the emergency stop is engaged")
        page.ws.close()
    finally:
        node.stop()   # SIGINT; asserts exit status 0


def test_without_a_bridge_estop_pauses_the_agent_and_without_either_it_says_so(probe, domain_id):
    node = start(domain_id)
    try:
        page = Page(socket_of(node))
        reply = page.control("estop", 1)
        assert reply["success"] is False and "/firebird/estop is not there" in reply["message"]
        assert "/reset is not there" in page.control("next_episode", 2)["message"]
        graph = FakeGraph(probe, estop=False, reset=False)
        deadline, ident = time.monotonic() + 20, 3
        while not graph.calls and time.monotonic() < deadline:   # until the console has discovered the service
            reply = page.control("estop", ident)
            ident += 1
        assert graph.calls == [("pause", True)]
        assert reply["success"] and reply["message"] == "no bridge answers /firebird/estop; paused the agent instead: paused"
    finally:
        node.stop()


def test_camera_frames_reach_a_connected_page_scaled_as_jpeg(probe, domain_id):
    node = start(domain_id, camera_width=320)
    try:
        page = Page(socket_of(node))
        camera = probe.publisher(ifc.CAMERA_IMAGE)
        probe.wait_for_subscriber(camera, timeout=20)   # the console reads the camera while a page is there
        pixels = np.zeros((512, 640, 3), np.uint8)
        pixels[:, :320] = (0, 0, 255)   # the left half red (bgr8)
        msg = image_codec.fill(Image(), pixels, "bgr8")
        msg.header.stamp.sec = 42
        deadline = time.monotonic() + 20
        while not page.frames and time.monotonic() < deadline:
            camera.publish(msg)
            time.sleep(0.1)
        frame = page.wait(lambda p: p.frames and p.frames[0], what="no camera frame")
        number, stamp = int.from_bytes(frame[:4], "little"), np.frombuffer(frame[4:12], "<f8")[0]
        picture = cv2.imdecode(np.frombuffer(frame[12:], np.uint8), cv2.IMREAD_COLOR)
        assert number >= 1 and stamp == 42.0 and picture.shape == (256, 320, 3)
        assert picture[128, 40, 2] > 200 and picture[128, 280, 2] < 50   # red on the left, as sent
        page.ws.close()
        # No page, no camera: the console lets the 1 MB frames go. (The check used to wait for a
        # subscriber here, which passed only while discovery had not yet reported the console gone.)
        probe.wait_for_no_subscriber(camera, timeout=30)
    finally:
        node.stop()


@pytest.mark.parametrize("params, env, line", [
    ({"port": 70000}, None, r"error: console: port must be a TCP port 1\.\.65535 or -1"),
    ({"jpeg_quality": 0, "bind": "''"}, None, r"error: console: bind must name an address.*; jpeg_quality must be"),
    ({}, {CONSOLE_TOKEN_ENV: "short"}, rf"error: console: {CONSOLE_TOKEN_ENV} must be at least 16 characters"),
])
def test_bad_parameters_are_one_line_and_exit_2(domain_id, params, env, line):
    node = NodeProcess("console", domain_id=domain_id, env=env, params={"port": -1, **params})
    node.wait_for_output(line, timeout=30)
    assert node.proc.wait(30) == 2
    assert "Traceback" not in node.output()


def test_a_port_that_is_taken_is_one_line_and_a_token_may_be_given(domain_id):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        node = NodeProcess("console", domain_id=domain_id, params={"port": port})
        node.wait_for_output(rf"error: console: cannot serve the console on 127\.0\.0\.1:{port}: address already in use "
                             r"\(-p port:=-1 takes any free port\)", 30)
        assert node.proc.wait(30) == 2 and "Traceback" not in node.output()
    token = "given-token-0123456789"
    node = start(domain_id, env={CONSOLE_TOKEN_ENV: token})
    try:
        assert node.wait_for_output(URL.pattern, timeout=30).group(3) == token
    finally:
        node.stop()
