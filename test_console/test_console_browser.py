"""The lab console in a real browser, against a running sim graph (``make test-console``).

    make test-console      (apt-get installs chromium and chromium-driver, pip requirements-console.txt)
    .venv/bin/python -m pytest test_console

Not collected by ``make test`` (pytest.ini's testpaths is ``test``): it needs Debian's Chromium
and Selenium. bringup runs the whole sim graph with ``--console`` (sim in serial mode,
perception, the real agent with a small policy trained here, the Firebird bridge, the
console) on a ROS domain of its own; the serial line between the bridge and the sim is tapped
(gridnav_firebird.emulator.LineTap), so every byte that reached "the robot" is known. A
headless Chromium opens the console's URL, and the test checks, each with a generous deadline
and no timed assertion:

- the grid on the page is the one on /grid_state, and the episode counter moves;
- a page of another origin (another port of 127.0.0.1, so the browser sends it the console's
  cookie) cannot stop the robot, and later cannot release it;
- a control without the token is refused (401) and changes nothing;
- a click on E-STOP puts the stop byte last on the line and the bridge reports ``estop``;
- resume while the stop is engaged is refused, and the page says so;
- the release (two clicks) leaves the robot still and the agent paused, until resume;
- resume moves the robot again; Space stops it again, even with the focus on a button;
- Ctrl-C then ends bringup cleanly.

How fast the click reaches the line, and the page's frame rate: bench/console.py.
"""

from __future__ import annotations

import http.server
import os
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from console_session import ConsoleGraph, chromium, chromium_available, last_command, train_policy, wait_for_motion

reason = chromium_available()
if reason:
    if os.environ.get("GRIDNAV_BROWSER_REQUIRED"):   # make test-console installed them: missing is a failure
        raise RuntimeError(f"the browser test needs Chromium and Selenium: {reason}")
    pytest.skip(f"the browser test needs Chromium and Selenium: {reason}", allow_module_level=True)

from gridnav_core import interfaces as ifc  # noqa: E402
from gridnav_core.gridworld import GridSpec  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
MOVE_TIMEOUT = 2.0   # s: the agent's move_timeout here; the release window is three of them


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return train_policy(tmp_path_factory.mktemp("policy"), episodes=300)


def page_grid(driver) -> tuple[set, tuple | None]:
    """The obstacle cells and the agent's cell as the page draws them."""
    cells = driver.execute_script(
        "return [...document.querySelectorAll('#cells rect')].map(r => [Number(r.dataset.r), Number(r.dataset.c),"
        " r.classList.contains('obstacle'), r.classList.contains('agent')])")
    obstacles = {(r, c) for r, c, o, _ in cells if o}
    agent = next(((r, c) for r, c, _, a in cells if a), None)
    return obstacles, agent


def state_grid(msg, spec: GridSpec) -> tuple[set, tuple | None]:
    agent, obstacles = spec.decode(np.frombuffer(bytes(msg.data), np.uint8))
    return {(int(r), int(c)) for r, c in obstacles}, None if agent is None else (int(agent[0]), int(agent[1]))


def wait_until(predicate, timeout: float, what: str, every: float = 0.1):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"{what} within {timeout:g} s")


def text_of(driver, element_id: str) -> str:
    return driver.find_element("id", element_id).text


def attribute(driver, element_id: str, name: str) -> str:
    return driver.find_element("id", element_id).get_attribute(name)


class OtherOrigin:
    """A web server of another origin (another port of 127.0.0.1) whose page tries one control."""

    PAGE = """<!doctype html><title>another site</title><script>
window.result = {opened: false, closed: null};
const ws = new WebSocket("ws://127.0.0.1:%(port)d/ws");
ws.onopen = () => { window.result.opened = true;
                    ws.send(JSON.stringify({type: "control", control: "%(control)s", id: 1})); };
ws.onclose = (e) => { window.result.closed = e.code; };
</script>"""

    def __init__(self, console_port: int):
        outer = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                control = self.path.strip("/") or "estop"
                body = (outer.PAGE % {"port": console_port, "control": control}).encode()
                self.send_response(200)
                self.send_header("Content-Type", "text/html")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.server.server_address[1]
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def attempt(self, driver, control: str) -> dict:
        """Open the page that tries ``control``; what its socket did (opened, close code)."""
        driver.get(f"http://127.0.0.1:{self.port}/{control}")
        return wait_until(lambda: driver.execute_script("return window.result.closed !== null ? window.result : null"),
                          30, f"the other origin's socket for {control} did not close")

    def close(self) -> None:
        self.server.shutdown()


def test_the_console_shows_the_run_and_its_controls_stop_release_and_resume_the_robot(policy, domain_id, probe,
                                                                                     tmp_path):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    spec = GridSpec.from_config()
    states = probe.subscribe(ifc.GRID_STATE)
    statuses = probe.subscribe(ifc.FIREBIRD_STATUS)
    graph = ConsoleGraph(policy, domain_id, tmp_path, agent={"move_timeout": MOVE_TIMEOUT})
    driver = chromium(tmp_path / "profile")
    other = OtherOrigin(graph.port)
    log = lambda: graph.output()[-4000:]   # noqa: E731
    try:
        # ---- the page, signed in by the token once
        driver.get(graph.url)
        wait_until(lambda: attribute(driver, "link", "data-link") == "open", 60, f"the page's socket did not open\n{log()}")
        assert "token" not in driver.current_url, "the token stayed in the address bar"

        # ---- the grid on the page is /grid_state's
        def grid_matches():
            if not states:
                return False
            return page_grid(driver) == state_grid(states[-1][1], spec)
        wait_until(grid_matches, 60, f"the page's grid never matched /grid_state: page {page_grid(driver)}\n{log()}")
        assert page_grid(driver)[0], "no obstacles drawn: the match above is of an empty grid"

        # ---- the episode counter moves
        first = int(text_of(driver, "episode-count"))
        wait_until(lambda: int(text_of(driver, "episode-count")) > first, 120,
                   f"the episode counter stayed at {first}\n{log()}")

        # ---- a page of another origin cannot stop the robot (it has the cookie: cookies ignore ports)
        tried = other.attempt(driver, "estop")
        assert not tried["opened"], f"another origin's page opened the console's socket: {tried}"
        assert statuses and statuses[-1][1].data != ifc.FIREBIRD_ESTOP

        # ---- a control without the token: 401, nothing changed
        for url in (f"ws://127.0.0.1:{graph.port}/ws", f"ws://127.0.0.1:{graph.port}/ws?token=wrong"):
            with pytest.raises(InvalidStatus) as refused:
                connect(url, open_timeout=10).close()
            assert refused.value.response.status_code == 401
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(f"http://127.0.0.1:{graph.port}/", timeout=10)
        assert refused.value.code == 401
        assert statuses[-1][1].data != ifc.FIREBIRD_ESTOP

        # ---- back on the console: the session cookie, not the token, lets it in
        driver.get(graph.origin + "/")
        wait_until(lambda: attribute(driver, "link", "data-link") == "open", 60, "the page did not reconnect")

        # ---- E-STOP: the stop byte last on the line, and the bridge reports estop
        wait_for_motion(graph.tap, 60)
        clicked = time.monotonic()
        driver.find_element("id", "estop").click()
        stop = graph.tap.wait_for(lambda log: next((t for t, c in log if t >= clicked and c == "stop"), None), 30)
        assert stop is not None, f"no stop byte reached the robot after the click\n{log()}"
        probe.wait_for(ifc.FIREBIRD_STATUS.absolute(), lambda m: m.data == ifc.FIREBIRD_ESTOP, timeout=30)
        wait_until(lambda: attribute(driver, "bridge-status", "data-status") == ifc.FIREBIRD_ESTOP, 30,
                   "the page did not show the bridge's estop")
        wait_until(lambda: text_of(driver, "agent-status") == "paused", 30, "the page did not show the agent paused")
        assert last_command(graph.tap) == "stop"

        # ---- resume while the stop is engaged: refused, and the page says why
        driver.find_element("id", "resume").click()
        wait_until(lambda: "refused" in text_of(driver, "reply") and "emergency stop" in text_of(driver, "reply"), 30,
                   f"the page did not show the agent's refusal: {text_of(driver, 'reply')!r}")

        # ---- a page of another origin cannot release it either
        tried = other.attempt(driver, "release")
        assert not tried["opened"], f"another origin's page opened the console's socket: {tried}"
        assert statuses[-1][1].data == ifc.FIREBIRD_ESTOP
        driver.get(graph.origin + "/")
        wait_until(lambda: attribute(driver, "release", "disabled") is None, 60, "release is not offered while stopped")

        # ---- release: two clicks; the robot stays still and the agent paused
        release = driver.find_element("id", "release")
        release.click()
        assert "again" in release.text, "one click released the stop"
        release.click()
        probe.wait_for(ifc.FIREBIRD_STATUS.absolute(), lambda m: m.data != ifc.FIREBIRD_ESTOP, timeout=30)
        released = time.monotonic()
        wait_until(lambda: attribute(driver, "bridge-status", "data-status") != ifc.FIREBIRD_ESTOP, 30,
                   "the page still shows estop after the release")
        # The window is the measurement: three of the agent's move timeouts (the old self-restart came after one).
        time.sleep(3 * MOVE_TIMEOUT)
        moved = [c for t, c in graph.tap.snapshot() if t > released and c in ("forward", "back", "left", "right")]
        assert moved == [], f"the robot moved after the release, before resume: {moved}"
        assert last_command(graph.tap) == "stop" and text_of(driver, "agent-status") == "paused"

        # ---- resume: the robot moves again
        resumed = time.monotonic()
        driver.find_element("id", "resume").click()
        assert wait_for_motion(graph.tap, 60, since=resumed) is not None, f"no move after resume\n{log()}"
        wait_until(lambda: text_of(driver, "agent-status") == "running", 30, "the page did not show the agent running")
        # ---- Space stops it wherever the focus is: here on Resume, which must not take the key
        from selenium.webdriver.common.keys import Keys
        pressed = time.monotonic()
        driver.switch_to.active_element.send_keys(Keys.SPACE)
        probe.wait_for(ifc.FIREBIRD_STATUS.absolute(), lambda m: m.data == ifc.FIREBIRD_ESTOP, timeout=30, since=pressed)
        assert graph.tap.wait_for(lambda log: next((t for t, c in log if t >= pressed and c == "stop"), None), 30)
        shot = tmp_path / "console.png"
        driver.save_screenshot(str(shot))
        assert shot.stat().st_size > 10_000
        status = graph.stop()
        assert status == 0, f"bringup exited {status}\n{log()}"
    finally:
        other.close()
        driver.quit()
        graph.close()
    text = graph.output()
    assert "Traceback" not in text, text[-4000:]
    for control in ("estop", "release", "resume"):
        assert f"console: {control}: done" in text, f"the console logged no {control}\n{text[-4000:]}"
    assert "console: resume: refused: still paused: the emergency stop is engaged" in text, text[-4000:]
