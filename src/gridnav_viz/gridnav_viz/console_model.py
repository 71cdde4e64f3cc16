"""What the lab console's page shows, from what the graph says (no ROS, no I/O).

:class:`ConsoleModel` is fed the graph's messages as plain values, like the viz node's model
(:class:`gridnav_viz.scene.VizModel`, which it holds and feeds through
:func:`gridnav_viz.inputs.apply`: the grid, the robot's pose, the path, the action and the
Q-values), and keeps what the page needs besides: the episodes' outcomes and path-cost
ratios, a training run's progress (``trainer/progress``), each node's last ``/diagnostics``
report, and the controls' last answers. The page gets it as JSON *sections*
(:meth:`ConsoleModel.section`); :meth:`ConsoleModel.take_changes` says which changed, so only
those go out.
"""

from __future__ import annotations

import collections
import json
import math
import time
from typing import Callable, Iterable

from gridnav_core import interfaces as ifc
from gridnav_core.diagnostics import LEVELS, Status
from gridnav_core.gridworld import GridSpec

from . import inputs
from .geometry import ArenaFrame
from .scene import InputError, VizModel

SECTIONS = ("meta", "grid", "robot", "path", "episodes", "training", "nodes", "status", "controls")
#: The outcomes an episode record may have; anything else is counted under its own name.
OUTCOMES = ("success", "collision", "timeout", ifc.ABORTED)
#: The agent's diagnostics key that says whether it is paused.
AGENT_PAUSED_KEY = "paused"


class ConsoleModel:
    """Everything the console's page shows, fed one message at a time in the order they arrived.

    ``episode_history`` and ``training_history``: points kept for the charts (the oldest go);
    ``path_points``: the path's newest points sent to the page; ``clock``: wall-clock seconds,
    for the times the page shows (a report's age).
    """

    def __init__(self, spec: GridSpec, frame: ArenaFrame, *, episode_history: int = 500,
                 training_history: int = 500, path_points: int = 500, control_history: int = 20,
                 clock: Callable[[], float] = time.time, **viz):
        self.spec = spec
        self.view = VizModel(spec, frame, **viz)
        self.clock = clock
        self.path_points = path_points
        self.episodes: dict[str, collections.deque] = {k: collections.deque(maxlen=episode_history)
                                                       for k in inputs.EPISODE_KINDS}
        self.counts: dict[str, collections.Counter] = {k: collections.Counter() for k in inputs.EPISODE_KINDS}
        self.seen_numbers: dict[str, set] = {k: set() for k in inputs.EPISODE_KINDS}
        self.training: collections.deque = collections.deque(maxlen=training_history)
        self.progress: dict | None = None
        self.training_done: dict | None = None
        self.nodes: dict[str, dict] = {}
        self.controls: collections.deque = collections.deque(maxlen=control_history)
        self.reset_available = False
        self.changed: set[str] = set(SECTIONS)

    def take_changes(self) -> set[str]:
        """The sections that changed since the last call."""
        view = self.view.take_changes()
        if view & {"occupancy", "picture"}:
            self.changed.add("grid")
        if view & {"pose", "action", "q_values", "markers"}:
            self.changed.add("robot")
        if "path" in view:
            self.changed.add("path")
        if "status" in view:
            self.changed.add("status")
        changed, self.changed = self.changed, set()
        return changed

    # -------------------------------------------------------------- inputs
    def feed(self, kind: str, payload, t: float) -> None:
        """One stored message; ValueError (StateError, InputError) for one the page cannot show."""
        if kind == "progress":
            self.on_progress(payload)
        elif kind == "diagnostics":
            self.on_diagnostics(payload)
        else:
            record = inputs.apply(self.view, kind, payload, t)
            if record is not None:
                self.on_episode(kind, record)
            if kind == "state":
                self.changed.add("grid")   # the agent's cell, even when the obstacles stay

    def on_episode(self, kind: str, record: dict) -> None:
        number = record.get("episode")
        if isinstance(number, int) and number in self.seen_numbers[kind]:
            return   # a latched history heard again (sim/episode keeps the last 100)
        if isinstance(number, int):
            self.seen_numbers[kind].add(number)
        outcome = str(record.get("outcome"))
        self.counts[kind][outcome] += 1
        self.episodes[kind].append({"episode": number, "outcome": outcome, "ratio": path_cost_ratio(record),
                                    "moves": record.get("moves", record.get("steps"))})
        self.changed.add("episodes")

    def on_progress(self, text: str) -> None:
        try:
            record = json.loads(text)
        except ValueError as exc:
            raise InputError(f"is not JSON: {exc}", "progress json") from None
        if not isinstance(record, dict):
            raise InputError(f"must be a JSON object, got {type(record).__name__}", "progress json")
        event = record.get("event")
        if event == "eval":
            self.training.append({k: _number(record.get(k)) for k in
                                  ("episodes", "accuracy", "path_cost_ratio", "collision_rate", "timeout_rate",
                                   "epsilon", "wall_time")})
        elif event == "progress":
            self.progress = {k: _number(record.get(k)) for k in ("episodes", "steps", "epsilon", "loss", "wall_time")}
        elif event == "done":
            self.training_done = {k: _number(record.get(k)) for k in ("episodes", "accuracy", "path_cost_ratio")}
            self.training_done["policy"] = str(record.get("policy", ""))
        else:
            raise InputError(f"has an unknown event {event!r} (progress, eval or done)", "progress event")
        self.changed.add("training")

    def on_diagnostics(self, statuses: Iterable[Status]) -> None:
        now = self.clock()
        for s in statuses:
            self.nodes[s.name] = {"name": s.name, "level": s.level, "level_name": LEVELS.get(s.level, str(s.level)),
                                  "message": s.message, "values": dict(s.values), "at": now}
        self.changed.add("nodes")
        self.changed.add("status")   # the agent's pause is read from its report

    def on_control(self, control: str, success: bool, message: str) -> None:
        """A control's answer (the node's call to the service, or its refusal)."""
        self.controls.append({"control": control, "success": bool(success), "message": message, "at": self.clock()})
        self.changed.add("controls")

    def set_reset_available(self, available: bool) -> None:
        if available != self.reset_available:
            self.reset_available = available
            self.changed.add("meta")

    # -------------------------------------------------------------- views
    def referee(self) -> str:
        """Whose episodes count: the sim's when it reports any (it scores them), else the agent's."""
        return "sim_episode" if self.counts["sim_episode"] else "agent_episode"

    def agent_paused(self) -> bool | None:
        agent = self.nodes.get("agent")
        value = agent["values"].get(AGENT_PAUSED_KEY) if agent else None
        return None if value is None else value == "true"

    def section(self, name: str) -> dict:
        return getattr(self, f"_{name}")()

    def sections(self, names: Iterable[str] | None = None) -> dict:
        return {n: self.section(n) for n in (SECTIONS if names is None else names)}

    def _meta(self) -> dict:
        s = self.spec
        return {"rows": s.rows, "cols": s.cols, "headings": list(s.headings),
                "deltas": [[int(dr), int(dc)] for dr, dc in s.deltas], "states": list(ifc.FIREBIRD_STATES),
                "estop": ifc.FIREBIRD_ESTOP, "moving": ifc.FIREBIRD_MOVING, "idle": ifc.FIREBIRD_IDLE,
                "disconnected": ifc.FIREBIRD_DISCONNECTED, "reset_available": self.reset_available}

    def _grid(self) -> dict:
        v, s = self.view, self.spec
        if v.state is None:
            return {"known": False, "obstacles": [], "goal": [], "agent": None}
        bits = v.state.reshape(s.rows, s.cols, s.bits_per_cell)
        goal = [[int(r), int(c)] for r, c in zip(*bits[:, :, s.goal_bit].nonzero())]
        return {"known": True, "obstacles": [[int(r), int(c)] for r, c in v.obstacles or ()], "goal": goal,
                "agent": [int(v.agent[0]), int(v.agent[1])] if v.agent is not None else None}

    def _robot(self) -> dict:
        v = self.view
        robot = v.robot()
        return {"position": None if robot is None else {"x": robot[0], "y": robot[1], "theta": robot[2]},
                "pose": None if v.pose is None else {"x": v.pose[0], "y": v.pose[1], "theta": v.pose[2]},
                "action": v.action_record(), "q": v.q_record()}

    def _path(self) -> dict:
        points = self.view.path.points[-self.path_points:]
        return {"points": [[round(p.x, 3), round(p.y, 3)] for p in points], "paths": self.view.path.paths}

    def _episodes(self) -> dict:
        kind = self.referee()
        records = list(self.episodes[kind])
        ratios = [r["ratio"] for r in records if r["ratio"] is not None]
        counts = self.counts[kind]
        scored = sum(n for o, n in counts.items() if o != ifc.ABORTED)
        return {"source": kind.split("_")[0], "count": sum(counts.values()),
                "outcomes": {o: counts.get(o, 0) for o in [*OUTCOMES, *sorted(set(counts) - set(OUTCOMES))]},
                "success_rate": counts.get("success", 0) / scored if scored else None,
                "mean_ratio": sum(ratios) / len(ratios) if ratios else None,
                "last": records[-1] if records else None, "history": records}

    def _training(self) -> dict:
        return {"evals": list(self.training), "progress": self.progress, "done": self.training_done}

    def _nodes(self) -> dict:
        return {"nodes": [self.nodes[k] for k in sorted(self.nodes)], "now": self.clock()}

    def _status(self) -> dict:
        status = self.view.status
        return {"bridge": status, "estop": status == ifc.FIREBIRD_ESTOP, "agent_paused": self.agent_paused()}

    def _controls(self) -> dict:
        return {"log": list(self.controls)}


def path_cost_ratio(record: dict) -> float | None:
    """A successful episode's cost over the optimal cost (sim/episode's ``cost`` and ``optimal_cost``)."""
    if record.get("outcome") != "success":
        return None
    cost, optimal = _number(record.get("cost")), _number(record.get("optimal_cost"))
    if cost is None or optimal is None or optimal <= 0:
        return None
    return round(cost / optimal, 4)


def _number(value):
    """A JSON number as it may go to the page (JSON has no NaN), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return value if math.isfinite(value) else None
