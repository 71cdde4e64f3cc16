"""The lab console's pure parts, and its server without ROS (gridnav_viz.console_*).

- the access rules (gridnav_viz.console_access): Host, Origin, token, session cookie;
- the model (gridnav_viz.console_model): what each section of the page holds;
- the parameters' checks;
- the server (gridnav_viz.console_server) in this process, with a plain HTTP client and a plain
  WebSocket client (``websockets``): 401 and 403 reach nothing, the token opens a session, the
  page's assets come with their security headers, sections and replies reach the page.

test_console_node.py runs the node against a graph; test_console/ runs the page in Chromium.
"""

import http.client
import json
import queue
import re
import threading
from types import SimpleNamespace

import numpy as np
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from gridnav_core import interfaces as ifc
from gridnav_core.diagnostics import Status
from gridnav_core.gridworld import GridSpec
from gridnav_viz import console_settings
from gridnav_viz.console_access import Access, host_names, split_host
from gridnav_viz.console_model import ConsoleModel, path_cost_ratio
from gridnav_viz.console_server import ASSETS, ConsoleServer, ServerError, read_asset, to_json
from gridnav_viz.geometry import ArenaFrame
from gridnav_viz.scene import InputError

SPEC = GridSpec.from_config()
FRAME = ArenaFrame.from_config(SPEC)
TOKEN = "t" * 32


# ------------------------------------------------------------------ access
def access(port=8766, names=None):
    return Access(TOKEN, port, names or host_names("127.0.0.1", resolve=False))


@pytest.mark.parametrize("host, ok", [
    ("127.0.0.1:8766", True), ("localhost:8766", True), ("LOCALHOST:8766", True), ("[::1]:8766", True),
    ("127.0.0.1:8767", False), ("127.0.0.1", False), ("evil.example:8766", False), ("", False), (None, False),
    ("127.0.0.1:8766/x", False), ("user@127.0.0.1:8766", False), ("127.0.0.1:notaport", False)])
def test_host_must_name_this_server(host, ok):
    assert access().host_ok(host) is ok


@pytest.mark.parametrize("origin, ok", [
    (None, True), ("http://127.0.0.1:8766", True), ("http://localhost:8766", True),
    ("http://127.0.0.1:9999", False), ("https://127.0.0.1:8766", False), ("null", False),
    ("http://evil.example:8766", False), ("http://127.0.0.1:8766/page", False), ("file://", False)])
def test_origin_must_be_one_of_its_own_pages(origin, ok):
    assert access().origin_ok(origin) is ok


def test_the_token_opens_a_session_once_and_the_cookie_keeps_it():
    a = access()
    host = {"Host": "127.0.0.1:8766"}
    assert a.decide("/", host).status == 401
    assert a.decide("/?token=wrong", host).status == 401
    signed = a.decide(f"/?token={TOKEN}&view=grid", host)
    assert signed.status == 303 and signed.redirect == "/?view=grid"   # the token leaves the address bar
    cookie = signed.set_cookie
    assert cookie.startswith("gridnav_console_8766=") and "HttpOnly" in cookie and "SameSite=Strict" in cookie
    session = cookie.split(";")[0]
    assert a.decide("/", {**host, "Cookie": f"other=1; {session}"}).allowed
    assert a.decide("/ws", {**host, "Cookie": session, "Origin": "http://127.0.0.1:8766"}, websocket=True).allowed
    assert not a.decide("/", {**host, "Cookie": "gridnav_console_8766=forged"}).allowed
    # another console on another port has a cookie of its own: this one's is not it
    assert Access(TOKEN, 9000).decide("/", {"Host": "127.0.0.1:9000", "Cookie": session}).status == 401
    # a program's socket may carry the token instead of the cookie; no redirect for a socket
    assert a.decide(f"/ws?token={TOKEN}", host, websocket=True).allowed


def test_host_and_origin_are_checked_before_the_token():
    a = access()
    session = a.cookie_for(a.new_session()).split(";")[0]
    rebound = a.decide(f"/?token={TOKEN}", {"Host": "evil.example:8766"})
    assert rebound.status == 403 and "Host" in rebound.reason
    # another port of this host: the browser sends the cookie (cookies ignore ports), the Origin gives it away
    other = a.decide("/ws", {"Host": "127.0.0.1:8766", "Origin": "http://127.0.0.1:9999", "Cookie": session},
                     websocket=True)
    assert other.status == 403 and "Origin" in other.reason
    assert a.decide("/ws", {"Host": "127.0.0.1:8766", "Cookie": session}, websocket=True).allowed   # a program


def test_sessions_are_capped_the_oldest_going_first():
    a = access()
    first = a.new_session()
    for _ in range(100):
        a.new_session()
    assert len(a.sessions) == 64 and first not in a.sessions


def test_the_names_it_answers_to():
    assert host_names("127.0.0.1", resolve=False) == {"127.0.0.1", "localhost", "::1"}
    assert "192.168.7.2" in host_names("192.168.7.2", resolve=False)
    assert host_names("0.0.0.0", extra=["Lab-PC.local", " "], resolve=False) == {"127.0.0.1", "localhost", "::1",
                                                                                 "lab-pc.local"}
    assert split_host("[::1]:80") == ("::1", 80) and split_host("a b") is None


# ------------------------------------------------------------------ the model
def state(agent, obstacles):
    return SPEC.encode(agent, obstacles, dtype=np.uint8)


def state_message(agent, obstacles):
    return ifc.state_message(state(agent, obstacles), SPEC.rows, SPEC.cols, SPEC.bits_per_cell)


def model(**kw):
    return ConsoleModel(SPEC, FRAME, clock=lambda: 1000.0, **kw)


def test_the_grid_section_is_the_states_cells():
    m = model()
    assert m.take_changes() == {"meta", "grid", "robot", "path", "episodes", "training", "nodes", "status",
                                "controls"}
    assert m.section("grid") == {"known": False, "obstacles": [], "goal": [], "agent": None}
    m.feed("state", state_message((6, 2), [(3, 3), (4, 5)]), 1.0)
    assert {"grid", "robot", "path"} <= m.take_changes()
    grid = m.section("grid")
    assert grid["obstacles"] == [[3, 3], [4, 5]] and grid["agent"] == [6, 2]
    assert grid["goal"] == [[0, c] for c in range(SPEC.cols)]
    m.feed("state", state_message((5, 2), [(3, 3), (4, 5)]), 2.0)   # the agent moved, the obstacles stayed
    assert "grid" in m.take_changes() and m.section("grid")["agent"] == [5, 2]
    assert m.section("path")["points"] == [[2.5, 6.5], [2.5, 5.5]]
    assert json.loads(to_json(m.sections()))["meta"]["states"] == list(ifc.FIREBIRD_STATES)


def test_the_robot_section_has_pose_action_and_q_values():
    m = model()
    m.feed("state", state_message((6, 2), []), 1.0)
    m.feed("pose", (2.5, 6.4, 0.1), 1.1)
    m.feed("action", 2, 1.2)
    m.feed("q_values", ([1.0, 2.0, 5.0, float("nan"), 0.0, 0.0, 0.0, 0.0], ["headings"]), 1.3)
    robot = m.section("robot")
    assert robot["position"] == {"x": 2.5, "y": 6.4, "theta": 0.1}
    assert robot["action"]["heading"] == "E" and robot["q"]["greedy"] == 2 and robot["q"]["q"][3] is None
    with pytest.raises(InputError):
        m.feed("action", 9, 1.4)


def test_episodes_count_once_each_and_the_sims_are_the_score():
    m = model()
    m.feed("agent_episode", json.dumps({"episode": 1, "outcome": "success", "steps": 4}), 1.0)
    assert m.section("episodes")["source"] == "agent" and m.section("episodes")["count"] == 1
    for n, outcome, cost in ((1, "success", 6.0), (2, "collision", 3.0), (3, "success", 5.0), (4, ifc.ABORTED, 1.0)):
        m.feed("sim_episode", json.dumps({"episode": n, "outcome": outcome, "moves": 4, "cost": cost,
                                          "optimal_cost": 5.0}), 2.0)
    m.feed("sim_episode", json.dumps({"episode": 1, "outcome": "success", "cost": 6.0, "optimal_cost": 5.0}), 3.0)
    e = m.section("episodes")
    assert e["source"] == "sim" and e["count"] == 4   # the latched history heard again is not counted twice
    assert e["outcomes"] == {"success": 2, "collision": 1, "timeout": 0, ifc.ABORTED: 1}
    assert e["success_rate"] == pytest.approx(2 / 3)   # an aborted episode is not scored
    assert e["mean_ratio"] == pytest.approx((1.2 + 1.0) / 2) and e["last"]["outcome"] == ifc.ABORTED
    assert path_cost_ratio({"outcome": "success", "cost": 1.0, "optimal_cost": 0}) is None


def test_training_progress_makes_the_accuracy_curve():
    m = model()
    m.feed("progress", json.dumps({"event": "progress", "episodes": 100, "epsilon": 0.5, "loss": float("nan")}), 1.0)
    m.feed("progress", json.dumps({"event": "eval", "episodes": 500, "accuracy": 0.9, "path_cost_ratio": 1.02}), 2.0)
    m.feed("progress", json.dumps({"event": "done", "episodes": 500, "accuracy": 0.9, "policy": "p.pt"}), 3.0)
    t = m.section("training")
    assert t["evals"][0]["accuracy"] == 0.9 and t["progress"]["episodes"] == 100 and t["progress"]["loss"] is None
    assert t["done"]["policy"] == "p.pt"
    for bad in ("[1]", "{not json", json.dumps({"event": "lunch"})):
        with pytest.raises(InputError):
            m.feed("progress", bad, 4.0)


def test_diagnostics_give_each_node_and_the_agents_pause():
    m = model()
    assert m.section("status") == {"bridge": None, "estop": False, "agent_paused": None}
    m.feed("diagnostics", [Status("agent", 1, "paused", (("paused", "true"),)), Status("sim", 0, "ok")], 1.0)
    m.feed("status", ifc.FIREBIRD_ESTOP, 1.0)
    assert [n["name"] for n in m.section("nodes")["nodes"]] == ["agent", "sim"]
    assert m.section("nodes")["nodes"][0]["level_name"] == "WARN"
    assert m.section("status") == {"bridge": ifc.FIREBIRD_ESTOP, "estop": True, "agent_paused": True}
    m.on_control("resume", False, "still paused")
    assert m.section("controls")["log"] == [{"control": "resume", "success": False, "message": "still paused",
                                             "at": 1000.0}]


# ------------------------------------------------------------------ parameters
def parameters(**changed):
    from gridnav_core import config
    return SimpleNamespace(**{**config.ros_parameters("console.yaml", "console"), **changed})


def test_the_shipped_parameters_pass_and_bad_ones_are_named():
    assert console_settings.check(parameters()) == []
    problems = console_settings.check(parameters(port=0, bind=" ", rate_hz=0.0, camera_check_hz=-1.0, camera_width=5, jpeg_quality=101,
                                                 path_points=1))
    assert [p.split()[0] for p in problems] == ["port", "bind", "rate_hz", "camera_check_hz", "camera_width", "jpeg_quality",
                                                "path_points"]
    assert console_settings.check_token("short") is not None and console_settings.check_token(TOKEN) is None
    assert console_settings.extra_hosts(" a.local, ,b ") == ["a.local", "b"]


def test_every_asset_ships_in_the_package_and_names_nothing_elsewhere():
    for name in ASSETS:
        text = read_asset(name).decode()
        assert not re.search(r"https?://(?!\$\{)|//cdn|@import|fonts\.", text.replace("http://www.w3.org/2000/svg", "")), \
            name
    html = read_asset("index.html").decode()
    assert re.findall(r'(?:src|href)="([^"]+)"', html) == ["/assets/console.css", "/assets/console.js"]


# ------------------------------------------------------------------ the server, no ROS
class Served:
    """A ConsoleServer on a free port, its controls answered by a function of the test."""

    def __init__(self, answer=lambda control: (True, f"{control} done")):
        self.controls = queue.Queue()
        self.answer = answer
        self.server = ConsoleServer("127.0.0.1", -1, TOKEN, host_names("127.0.0.1", resolve=False),
                                    on_control=self._control)
        self.port = self.server.port

    def _control(self, control, reply):
        self.controls.put(control)
        threading.Thread(target=lambda: reply(*self.answer(control))).start()   # from another thread, as the node

    def get(self, path, headers=None):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
        conn.request("GET", path, headers={"Host": f"127.0.0.1:{self.port}", **(headers or {})})
        r = conn.getresponse()
        body = r.read()
        conn.close()
        return r, body

    def session(self):
        r, _ = self.get(f"/?token={TOKEN}")
        assert r.status == 303
        return r.getheader("Set-Cookie").split(";")[0]


@pytest.fixture
def served():
    s = Served()
    yield s
    s.server.close()


def receive(ws, wanted, timeout=10):
    """Messages until one of type ``wanted`` (JSON) comes; that one."""
    while True:
        message = json.loads(ws.recv(timeout=timeout))
        if message["type"] == wanted:
            return message


def test_the_page_needs_the_token_then_the_cookie(served):
    r, body = served.get("/")
    assert r.status == 401 and b"token" in body
    cookie = served.session()
    r, body = served.get("/", {"Cookie": cookie})
    assert r.status == 200 and b"E-STOP" in body and r.getheader("Content-Type").startswith("text/html")
    csp = r.getheader("Content-Security-Policy")
    assert "default-src 'self'" in csp and "frame-ancestors 'none'" in csp and r.getheader("X-Frame-Options") == "DENY"
    for name in ("console.js", "console.css"):
        r, body = served.get(f"/assets/{name}", {"Cookie": cookie})
        assert r.status == 200 and body == read_asset(name)
    for path in ("/assets/../console_node.py", "/assets/index.htm", "/etc/passwd", "/console.js"):
        assert served.get(path, {"Cookie": cookie})[0].status == 404, path
    r, _ = served.get("/", {"Cookie": cookie, "Host": f"evil.example:{served.port}"})
    assert r.status == 403
    assert served.server.refused == 2


def test_a_socket_without_the_token_or_from_another_origin_is_refused(served):
    url = f"ws://127.0.0.1:{served.port}/ws"
    cookie = served.session()
    for headers, status in (({}, 401), ({"Cookie": "gridnav_console_1=x"}, 401),
                            ({"Cookie": cookie, "Origin": "http://127.0.0.1:1"}, 403)):
        with pytest.raises(InvalidStatus) as refused:
            connect(url, additional_headers=headers, open_timeout=10).close()
        assert refused.value.response.status_code == status, headers
    assert served.controls.empty()   # nothing reached a control


def test_sections_and_replies_reach_the_page(served):
    served.server.publish({"grid": {"agent": np.array([6, 2]), "n": np.int64(3)}, "status": {"x": float("nan")}})
    cookie = served.session()
    with connect(f"ws://127.0.0.1:{served.port}/ws", open_timeout=10,
                 additional_headers={"Cookie": cookie, "Origin": f"http://127.0.0.1:{served.port}"}) as ws:
        assert receive(ws, "hello")["controls"] == ["estop", "release", "pause", "resume", "next_episode"]
        first = receive(ws, "sections")["sections"]   # what was published before it came: the newest of each
        assert first == {"grid": {"agent": [6, 2], "n": 3}, "status": {"x": None}}
        served.server.publish({"status": {"bridge": "estop"}})
        assert receive(ws, "sections")["sections"] == {"status": {"bridge": "estop"}}
        served.server.publish_frame(b"\x01\x00\x00\x00" + bytes(8) + b"jpeg")
        assert ws.recv(timeout=10).endswith(b"jpeg")
        ws.send(json.dumps({"type": "control", "control": "estop", "id": 7}))
        assert receive(ws, "reply") == {"type": "reply", "id": 7, "control": "estop", "success": True,
                                        "message": "estop done"}
        ws.send(json.dumps({"type": "control", "control": "self_destruct", "id": 8}))
        reply = receive(ws, "reply")
        assert reply["success"] is False and "unknown control" in reply["message"]
        ws.send("not json")
        assert receive(ws, "error")["message"] == "not a control message"
    assert served.controls.get_nowait() == "estop" and served.controls.empty()


def test_a_port_that_is_taken_is_one_line(served):
    with pytest.raises(ServerError, match=rf"cannot serve the console on 127.0.0.1:{served.port}: "):
        ConsoleServer("127.0.0.1", served.port, TOKEN, {"127.0.0.1"}, on_control=lambda c, r: None)
