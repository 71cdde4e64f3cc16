"""The lab console's HTTP and WebSocket server (``websockets``, asyncio, in a thread of its own; no ROS import).

One port serves the page, its assets (files of :data:`ASSETS`, shipped in this package: no
CDN, no build step) and one WebSocket, ``/ws``: the server pushes the page the model's
sections as JSON text messages and the camera as binary ones, and takes the page's controls.
Every request passes :class:`gridnav_viz.console_access.Access` first (Host, Origin, token or
session cookie); one that fails gets its status (401, 403) and reaches nothing.

The node lives in another thread: :meth:`ConsoleServer.publish` and
:meth:`ConsoleServer.publish_frame` hand data over thread-safely; a control from a page calls
``on_control(name, reply)`` in the server's thread, and ``reply(success, message)`` may be
called from any thread. A slow page never piles data up: per client only the newest value of
each section and the newest frame wait (a newer one replaces them).

Messages, server to page: ``{"type": "sections", "sections": {...}}``, ``{"type": "reply",
"id": n, "control": name, "success": bool, "message": text}``, ``{"type": "hello", ...}``;
binary: a camera frame (:func:`frame_message`). Page to server: ``{"type": "control",
"control": name, "id": n}``.
"""

from __future__ import annotations

import asyncio
import email.utils
import json
import struct
import threading
from http import HTTPStatus
from importlib import resources
from typing import Callable
from urllib.parse import urlsplit

from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Response

from .console_access import Access
from .scene import finite

#: What a page may ask for; the node says what each does (gridnav_viz.console_node).
CONTROLS = ("estop", "release", "pause", "resume", "next_episode")
ASSET_FOLDER = "console_assets"   # in this package (setup.py: package_data)
ASSETS = {"index.html": "text/html; charset=utf-8", "console.js": "text/javascript; charset=utf-8",
          "console.css": "text/css; charset=utf-8"}
SOCKET_PATH = "/ws"
#: A binary message: the frame's number and its camera stamp (s), then the JPEG.
FRAME_HEADER = struct.Struct("<Id")
#: The largest message a page may send (a control is a few dozen bytes).
MAX_INCOMING = 4096


class ServerError(RuntimeError):
    """The server cannot start (the port is taken, the address is not this machine's)."""


def frame_message(number: int, stamp: float, jpeg: bytes) -> bytes:
    return FRAME_HEADER.pack(number & 0xFFFFFFFF, stamp) + jpeg


def to_json(value) -> str:
    """JSON text of a section: NaN and infinity as null, NumPy numbers as numbers."""
    return json.dumps(finite(value), separators=(",", ":"), default=_plain)


def _plain(value):
    if hasattr(value, "tolist"):   # a NumPy array or scalar
        return finite(value.tolist())
    raise TypeError(f"a console section holds a {type(value).__name__}, which JSON cannot carry")


def read_asset(name: str) -> bytes:
    return resources.files("gridnav_viz").joinpath(ASSET_FOLDER, name).read_bytes()


def security_headers(host: str) -> list[tuple[str, str]]:
    """What the page is allowed to load and who may frame it: its own server only."""
    return [("Content-Security-Policy", f"default-src 'self'; connect-src 'self' ws://{host}; img-src 'self' blob: "
                                        "data:; style-src 'self'; script-src 'self'; frame-ancestors 'none'; "
                                        "base-uri 'none'; form-action 'none'"),
            ("X-Frame-Options", "DENY"), ("X-Content-Type-Options", "nosniff"), ("Referrer-Policy", "no-referrer"),
            ("Cache-Control", "no-store")]


def response(status: int, body: bytes | str, content_type: str = "text/plain; charset=utf-8",
             extra: list[tuple[str, str]] = ()) -> Response:
    body = body.encode() if isinstance(body, str) else body
    status = HTTPStatus(status)
    headers = Headers([("Date", email.utils.formatdate(usegmt=True)), ("Connection", "close"),
                       ("Content-Length", str(len(body))), ("Content-Type", content_type), *extra])
    return Response(status.value, status.phrase, headers, body)


class _Client:
    """One page's socket and what waits for it: the newest of each section and the newest frame."""

    def __init__(self, connection, number: int):
        self.connection = connection
        self.number = number
        self.sections: dict[str, str] = {}   # name -> JSON text
        self.frame: bytes | None = None
        self.replies: list[str] = []
        self.wake = asyncio.Event()
        self.frames_sent = 0


class ConsoleServer:
    """Serve the console on ``host:port`` (-1 or 0: any free port) with ``token``."""

    def __init__(self, host: str, port: int, token: str, names: set[str],
                 on_control: Callable[[str, Callable[[bool, str], None]], None],
                 on_clients: Callable[[int], None] | None = None):
        self.host = host
        self.token = token
        self.names = names
        self.on_control = on_control
        self.on_clients = on_clients or (lambda n: None)
        self.sections: dict[str, str] = {}      # the newest of each, as JSON: what a page that connects gets first
        self.clients: dict[int, _Client] = {}
        self.refused = 0                        # requests that failed the access checks
        self.frames_sent = 0
        self._numbers = 0
        self._loop = asyncio.new_event_loop()
        self._server = None
        self._stop: asyncio.Event | None = None
        self.access: Access | None = None
        started = threading.Event()
        failure: list[BaseException] = []
        self._thread = threading.Thread(target=self._run, args=(port, started, failure), name="console", daemon=True)
        self._thread.start()
        started.wait()
        if failure:
            raise ServerError(f"cannot serve the console on {host}:{port}: {failure[0]}") from None
        self.port = self.access.port

    # -------------------------------------------------------------- the server's thread
    def _run(self, port: int, started: threading.Event, failure: list) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._start(0 if port == -1 else port))
        except (OSError, OverflowError, ValueError) as exc:
            # asyncio says "error while attempting to bind on address (...): address already in use"
            failure.append(OSError(str(exc).rsplit("): ", 1)[-1]))
            started.set()
            return
        started.set()
        try:
            self._loop.run_until_complete(self._stop.wait())
        finally:
            self._server.close()
            self._loop.run_until_complete(self._server.wait_closed())
            self._loop.close()

    async def _start(self, port: int) -> None:
        from websockets.asyncio.server import serve

        self._stop = asyncio.Event()
        self._server = await serve(self._connected, self.host, port, process_request=self._request,
                                   compression=None, max_size=MAX_INCOMING, server_header=None)
        bound = self._server.sockets[0].getsockname()[1]
        self.access = Access(self.token, bound, set(self.names))

    def _request(self, connection, request) -> Response | None:
        """Every request, before anything else: the access checks, then a file or the socket."""
        path = urlsplit(request.path).path
        websocket = "websocket" in request.headers.get("Upgrade", "").lower()
        decision = self.access.decide(request.path, request.headers, websocket=websocket)
        if decision.status in (401, 403):
            self.refused += 1
            return response(decision.status, f"{decision.status}: {decision.reason}\n")
        if decision.status == 303:
            return response(303, "signed in\n", extra=[("Location", decision.redirect),
                                                        ("Set-Cookie", decision.set_cookie),
                                                        ("Cache-Control", "no-store")])
        if path == "/favicon.ico":
            return response(204, b"")
        if path == SOCKET_PATH:
            return None if websocket else response(426, "this is the console's WebSocket\n")
        name = "index.html" if path in ("/", "/index.html") else path.removeprefix("/assets/")
        if name not in ASSETS or (name != "index.html" and not path.startswith("/assets/")):
            return response(404, "no such page\n")
        return response(200, read_asset(name), ASSETS[name], security_headers(request.headers.get("Host", "")))

    async def _connected(self, connection) -> None:
        self._numbers += 1
        client = _Client(connection, self._numbers)
        self.clients[client.number] = client
        client.sections = dict(self.sections)
        client.replies.append(json.dumps({"type": "hello", "controls": list(CONTROLS)}))
        client.wake.set()
        self.on_clients(len(self.clients))
        sender = asyncio.ensure_future(self._send_loop(client))
        try:
            async for message in connection:
                self._on_message(client, message)
        except ConnectionClosed:
            pass
        finally:
            sender.cancel()
            self.clients.pop(client.number, None)
            self.on_clients(len(self.clients))

    async def _send_loop(self, client: _Client) -> None:
        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                replies, client.replies = client.replies, []
                for text in replies:
                    await client.connection.send(text)
                if client.sections:
                    sections, client.sections = client.sections, {}
                    body = ",".join(f"{json.dumps(name)}:{text}" for name, text in sections.items())
                    await client.connection.send(f'{{"type":"sections","sections":{{{body}}}}}')
                if client.frame is not None:
                    frame, client.frame = client.frame, None
                    await client.connection.send(frame)
                    client.frames_sent += 1
                    self.frames_sent += 1
        except ConnectionClosed:
            pass
        except Exception:   # noqa: BLE001: a bug here must not leave a page waiting on a silent socket
            await client.connection.close(1011, "the console failed to send")
            raise

    def _on_message(self, client: _Client, message) -> None:
        try:
            request = json.loads(message) if isinstance(message, str) else None
        except ValueError:
            request = None
        if not isinstance(request, dict) or request.get("type") != "control":
            self._queue_reply(client, {"type": "error", "message": "not a control message"})
            return
        control, ident = request.get("control"), request.get("id")
        if control not in CONTROLS:
            self._queue_reply(client, {"type": "reply", "id": ident, "control": str(control)[:40], "success": False,
                                       "message": f"unknown control; the controls are {', '.join(CONTROLS)}"})
            return

        def reply(success: bool, text: str) -> None:   # any thread
            payload = {"type": "reply", "id": ident, "control": control, "success": bool(success), "message": text}
            self._loop.call_soon_threadsafe(self._queue_reply, client, payload)
        self.on_control(control, reply)

    def _queue_reply(self, client: _Client, payload: dict) -> None:
        client.replies.append(json.dumps(payload))
        client.wake.set()

    # -------------------------------------------------------------- the node's side (any thread)
    def publish(self, sections: dict) -> None:
        """New values of some sections, to every page (JSON-able, NumPy numbers too; NaN is sent as null).
        Encoded here, in the caller's thread, so a value that cannot be sent fails where it was made."""
        encoded = {name: to_json(value) for name, value in sections.items()}
        self._loop.call_soon_threadsafe(self._publish, encoded)

    def _publish(self, sections: dict[str, str]) -> None:
        self.sections.update(sections)
        for client in self.clients.values():
            client.sections.update(sections)
            client.wake.set()

    def publish_frame(self, message: bytes) -> None:
        self._loop.call_soon_threadsafe(self._publish_frame, message)

    def _publish_frame(self, message: bytes) -> None:
        for client in self.clients.values():
            client.frame = message    # the newest replaces one the page has not taken yet
            client.wake.set()

    @property
    def url(self) -> str:
        host = self.host if self.host not in ("0.0.0.0", "::", "") else "127.0.0.1"
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/?token={self.token}"

    def close(self) -> None:
        if self._stop is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(self._stop.set)
            except RuntimeError:   # the loop closed meanwhile
                pass
        self._thread.join(5.0)

