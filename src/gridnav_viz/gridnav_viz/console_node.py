"""console: the lab console, one page in a browser that shows the running graph and stops it.

    ros2 run gridnav_viz console [--ros-args -p port:=8766 -p bind:=127.0.0.1]

Serves one page (gridnav_viz.console_server; its assets ship in this package) on ``bind``
(127.0.0.1 by default) and logs its URL with the token once at start. The page shows the
camera (scaled, JPEG), the grid with obstacles, the robot's pose and heading, the goal line,
the path so far and the agent's Q-values; the episodes' outcomes and path-cost ratios; a
training run's accuracy curve (``trainer/progress``); each node's ``/diagnostics``; the
bridge's status. Its controls call the graph's services (gridnav_core.interfaces):

- **E-STOP**: ``firebird/estop`` true, the bridge's latched stop (``agent/pause`` true
  when no bridge answers, as bringup's stop key does);
- **release**: ``firebird/estop`` false; the robot stays still, the agent stays paused;
- **pause** / **resume**: ``agent/pause`` true / false (the agent refuses to resume while the
  stop is engaged, and the page shows its answer);
- **next episode**: the sim's ``reset``, offered only while a sim serves it.

Callbacks store what came; a timer (``rate_hz``) feeds it to
:class:`gridnav_viz.console_model.ConsoleModel` and sends the sections that changed, another
(``camera_check_hz``) the newest camera frame. A control wakes the executor at once (a guard
condition), so a click reaches the bridge without waiting for a tick. The camera is read only
while a page is connected.
"""

from __future__ import annotations

import collections
import os
import threading
import time

from rclpy.node import Node

from gridnav_core import config, diagnostics, image as image_codec, interfaces as ifc
from gridnav_core.gridworld import GridSpec
from gridnav_core.image import ImageError
from gridnav_core.node import (LogThrottle, ParameterError, declare_parameters, publish_diagnostics, read_diagnostics,
                               require, run, throttled)

from . import console_settings as settings
from . import inputs
from .console_access import host_names, is_loopback, new_token
from .console_model import ConsoleModel
from .console_server import ConsoleServer, ServerError, frame_message
from .geometry import ArenaFrame
from .settings import NODE_NAME as VIZ_NODE, PARAMETERS_FILE as VIZ_FILE

EVENT_QUEUE = 1000

#: Per control: the service it calls and the request's value (None: a Trigger).
CONTROL_CALLS = {"estop": (ifc.ESTOP, True), "release": (ifc.ESTOP, False), "pause": (ifc.AGENT_PAUSE, True),
                 "resume": (ifc.AGENT_PAUSE, False), "next_episode": (ifc.RESET, None)}


class ConsoleNode(Node):
    def __init__(self, **kwargs):
        super().__init__(settings.NODE_NAME, **kwargs)
        p = declare_parameters(self, settings.PARAMETERS_FILE, settings.DESCRIPTIONS)
        problems = settings.check(p)
        require(not problems, settings.NODE_NAME, "; ".join(problems))
        self.p = p
        token = os.environ.pop(settings.TOKEN_ENV, "") or new_token()
        problem = settings.check_token(token)
        require(problem is None, settings.NODE_NAME, problem or "")
        self.spec = GridSpec.from_config()
        frame = ArenaFrame.from_config(self.spec)
        viz = config.ros_parameters(VIZ_FILE, VIZ_NODE)
        self.model = ConsoleModel(self.spec, frame, episode_history=p.episode_history,
                                  training_history=p.training_history, path_points=p.path_points,
                                  **{k: float(viz[k]) for k in settings.VIZ_PATH_PARAMETERS})
        self.throttle = LogThrottle(p.log_throttle_s)
        self.ignored: dict[str, int] = {}
        self._events: collections.deque = collections.deque(maxlen=EVENT_QUEUE)
        self._controls: collections.deque = collections.deque()
        self._pending: list[tuple[float, str, object, object]] = []   # (deadline, control, future, reply)
        self._lock = threading.Lock()
        self._pages = 0
        self._camera_sub = None
        self._camera_msg = None
        self._frames = 0
        self.frames_sent = 0
        self.frames_in = 0        # camera frames heard (a newer one may replace one before the tick sends it)
        self.controls_done = 0
        self._cv2 = None

        self.topics: dict[str, str] = {}
        for viewed in (*inputs.VIEWED,
                       inputs.Input("progress", ifc.TRAINER_PROGRESS, lambda m: m.data),
                       inputs.Input("diagnostics", ifc.DIAGNOSTICS, read_diagnostics)):
            t = viewed.topic
            sub = self.create_subscription(t.msg_type, t.name, self._storer(viewed.kind, viewed.convert), t.sub_qos())
            self.topics[viewed.kind] = sub.topic_name
        self._callers = {service.name: self.create_client(service.srv_type, service.name)
                        for service, _ in CONTROL_CALLS.values()}
        self._wake = self.create_guard_condition(self._serve_controls)

        try:
            self.server = ConsoleServer(p.bind, p.port, token, host_names(p.bind, settings.extra_hosts(p.allowed_hosts)),
                                        on_control=self._on_control, on_clients=self._on_clients)
        except ServerError as exc:
            raise ParameterError(f"{settings.NODE_NAME}: {exc} (-p port:=-1 takes any free port)") from None
        self.timer = self.create_timer(1.0 / p.rate_hz, self._tick)
        if p.camera_width > 0:
            self.camera_timer = self.create_timer(1.0 / p.camera_check_hz, self._send_camera)
        publish_diagnostics(self, p.diagnostics_period_s, self._report)
        self.get_logger().info(f"console: open {self.server.url}")
        if not is_loopback(p.bind):
            self.get_logger().warning(
                f"console: listening on {p.bind}, beyond this machine: anyone who has the URL (its token) can stop "
                "and start the robot; the page goes unencrypted over the network (docs/security.md)")

    # ------------------------------------------------------------------ callbacks: store
    def _storer(self, kind, convert):
        def store(msg) -> None:
            self._events.append((kind, convert(msg), time.monotonic()))
        return store

    def _on_camera(self, msg) -> None:
        self._camera_msg = msg   # the newest only; the tick sends it
        self.frames_in += 1

    def _on_clients(self, count: int) -> None:   # the server's thread
        self._pages = count

    def _on_control(self, control: str, reply) -> None:   # the server's thread: hand over, wake the executor
        with self._lock:
            self._controls.append((control, reply))
        self._wake.trigger()

    # ------------------------------------------------------------------ controls: act at once
    def _serve_controls(self) -> None:
        while True:
            with self._lock:
                if not self._controls:
                    break
                control, reply = self._controls.popleft()
            self._call(control, reply)

    def _call(self, control: str, reply) -> None:
        service, value = CONTROL_CALLS[control]
        client = self._callers[service.name]
        if control == "estop" and not client.service_is_ready() and self._callers[ifc.AGENT_PAUSE.name].service_is_ready():
            service, value = ifc.AGENT_PAUSE, True   # no bridge: hold the agent, as bringup's stop key does
            client = self._callers[service.name]
            note = f"no bridge answers {self._name(ifc.ESTOP)}; paused the agent instead: "
        else:
            note = ""
        if not client.service_is_ready():
            self._answer(control, reply, False, f"{self._name(service)} is not there (not in this graph, or not up yet)")
            return
        request = service.srv_type.Request() if value is None else service.srv_type.Request(data=value)
        future = client.call_async(request)
        deadline = time.monotonic() + self.p.service_timeout_s
        self._pending.append((deadline, control, future, reply))
        future.add_done_callback(lambda f: self._done(control, f, reply, note))

    def _done(self, control: str, future, reply, note: str) -> None:
        if future.cancelled():
            return   # the tick gave up on it and has answered already
        self._pending = [x for x in self._pending if x[2] is not future]
        result = future.result()
        if result is None:
            self._answer(control, reply, False, "the service failed to answer")
            return
        self._answer(control, reply, bool(result.success), note + (result.message or ""))

    def _answer(self, control: str, reply, success: bool, message: str) -> None:
        self.controls_done += 1
        reply(success, message)
        self.model.on_control(control, success, message)
        self.get_logger().info(f"console: {control}: {'done' if success else 'refused'}: {message}")

    def _name(self, service: ifc.Service) -> str:
        return self.resolve_service_name(service.name)   # /robot1/firebird/estop under a namespace

    # ------------------------------------------------------------------ the timer: act
    def _tick(self) -> None:
        while self._events:
            kind, payload, t = self._events.popleft()
            try:
                self.model.feed(kind, payload, t)
            except ValueError as exc:   # StateError, InputError: a message the page cannot show
                self._ignore(kind, exc)
        now = time.monotonic()
        for deadline, control, future, reply in [x for x in self._pending if x[0] < now]:
            self._pending = [x for x in self._pending if x[2] is not future]
            future.cancel()
            self._answer(control, reply, False, f"no answer within {self.p.service_timeout_s:g} s")
        self.model.set_reset_available(self._callers[ifc.RESET.name].service_is_ready())
        changed = self.model.take_changes()
        if changed:
            self.server.publish(self.model.sections(sorted(changed)))
        self._follow_clients()

    def _ignore(self, kind: str, exc: Exception) -> None:
        problem = f"{kind} {getattr(exc, 'kind', '')}".strip()
        self.ignored[problem] = self.ignored.get(problem, 0) + 1
        throttled(self, self.throttle, problem, f"ignored a message on {self.topics.get(kind, kind)}: {exc} "
                  f"[{self.ignored[problem]} so far]")

    def _follow_clients(self) -> None:
        """Read the camera only while a page is connected (a 1 MB frame 15-30 times a second)."""
        watched = self._pages > 0 and self.p.camera_width > 0
        if watched and self._camera_sub is None:
            t = ifc.CAMERA_IMAGE
            self._camera_sub = self.create_subscription(t.msg_type, t.name, self._on_camera, t.sub_qos())
            self.topics["camera"] = self._camera_sub.topic_name
        elif not watched and self._camera_sub is not None:
            self.destroy_subscription(self._camera_sub)
            self._camera_sub, self._camera_msg = None, None

    def _send_camera(self) -> None:
        msg, self._camera_msg = self._camera_msg, None
        if msg is None:
            return
        try:
            jpeg = self._jpeg(msg)
        except ImageError as exc:
            self._ignore("camera", exc)
            return
        self._frames += 1
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.server.publish_frame(frame_message(self._frames, stamp, jpeg))
        self.frames_sent += 1

    def _jpeg(self, msg) -> bytes:
        if self._cv2 is None:
            import cv2
            self._cv2 = cv2
        cv2 = self._cv2
        pixels = image_codec.to_bgr(msg)      # checks it: ImageError for one that is not 8-bit colour
        h, w = pixels.shape[:2]
        if w > self.p.camera_width:
            size = (self.p.camera_width, max(1, round(h * self.p.camera_width / w)))
            pixels = cv2.resize(pixels, size, interpolation=cv2.INTER_LINEAR)   # INTER_AREA: 5x the time at 3/4
        ok, data = cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, self.p.jpeg_quality])
        if not ok:
            raise ImageError(f"cannot encode a {w}x{h} frame as JPEG")
        return data.tobytes()

    def _report(self) -> diagnostics.Status:
        level = diagnostics.OK
        message = f"{self._pages} page(s) connected"
        return diagnostics.status(self.get_name(), level, message, {
            "pages": self._pages, "camera frames": self.frames_in, "frames sent": self.frames_sent,
            "frames to pages": self.server.frames_sent, "controls": self.controls_done,
            "refused requests": self.server.refused, "port": self.server.port})

    def close(self) -> None:
        self.server.close()


def main(args=None) -> int:
    return run(ConsoleNode, args=args)


if __name__ == "__main__":
    raise SystemExit(main())
