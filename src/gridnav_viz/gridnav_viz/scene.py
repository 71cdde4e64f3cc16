"""What the live view shows, from what the graph says (no ROS, no Foxglove import).

:class:`VizModel` is fed the graph's messages as plain values (a grid state's bits, a pose
in cells, an action, Q-values, episode records, the bridge's status) and keeps what the
views need: the obstacle cells as an occupancy grid (:func:`occupancy`), the episode's path
(:class:`PathTracker`), the shapes of the markers (:func:`shapes`) and a small picture of the
grid state (:func:`grid_picture`). The node converts these to ROS messages and Foxglove
messages; the rules live here, where they are tested without a graph.

The frame is gridnav_viz.geometry's 'arena' (x east along the columns, y north towards the end
line, z up, metres). Poses are kept in the graph's units (x column, y row, in cells; theta
clockwise from north) and converted when drawn.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from gridnav_core.gridworld import Cell, GridSpec
from gridnav_core.onboard import OnboardLayout

from .geometry import ArenaFrame, yaw_of_heading

OCCUPIED = 100
FREE = 0


# ------------------------------------------------------------------ occupancy
def occupancy(frame: ArenaFrame, obstacles: Iterable[Cell]) -> list[int]:
    """nav_msgs/OccupancyGrid data of the obstacle cells: 100 occupied, 0 free.

    The map's origin is the frame's origin and its rows run along +y, so map row i is grid row
    rows - 1 - i (map row 0 is the start side, the last map row the goal row).
    """
    data = [FREE] * (frame.rows * frame.cols)
    for r, c in obstacles:
        data[(frame.rows - 1 - r) * frame.cols + c] = OCCUPIED
    return data


# ------------------------------------------------------------------ the path
@dataclass(frozen=True)
class PathPoint:
    x: float                    # cells, as robot_pose: column
    y: float                    # cells: row
    theta: float | None = None  # clockwise from north; None for a cell centre (no pose known)

    @property
    def cell(self) -> Cell:
        return math.floor(self.y), math.floor(self.x)


class PathTracker:
    """The path of the episode so far, and when a new one starts.

    A new path starts (the old one is dropped) when

    - an episode ended (``agent/episode`` or ``sim/episode``) and the robot is then seen in
      another cell than where it was last and where the record says it ended: the next
      episode's start;
    - the layout changes (the caller calls :meth:`reset`: the obstacles differ);
    - the robot jumps: a step of more than ``jump_cells`` (in x or in y) from the last point,
      more than a move (one cell) can make.

    Points closer than ``min_step_cells`` to the last one are not added (a robot at rest sends
    a pose per camera frame); at most ``max_points`` are kept (the oldest go).
    """

    def __init__(self, jump_cells: float = 1.5, min_step_cells: float = 0.05, max_points: int = 2000):
        self.jump_cells = jump_cells
        self.min_step_cells = min_step_cells
        self.max_points = max_points
        self.points: list[PathPoint] = []
        self.paths = 1               # paths begun so far, this one included
        self.added = 0               # points added so far, all paths together
        self.last_reset: str | None = None
        self._ended = False
        self._end_cell: Cell | None = None

    @property
    def ended(self) -> bool:
        """An episode ended and the next has not been seen yet."""
        return self._ended

    def reset(self, reason: str) -> bool:
        """Start a new path; False (nothing changed) when the path is empty and no episode ended."""
        if not self.points and not self._ended:
            return False
        self.points = []
        self.paths += 1
        self.last_reset = reason
        self._ended, self._end_cell = False, None
        return True

    def episode_ended(self, final_cell: Cell | None = None) -> None:
        """An episode ended: the next point in another cell begins a new path. An end heard
        while no path is drawn (the history a latched topic replays at start-up) is ignored."""
        if self.points:
            self._ended, self._end_cell = True, final_cell

    def add(self, x: float, y: float, theta: float | None = None) -> bool:
        """Add a point (cells); True when the path changed."""
        point = PathPoint(float(x), float(y), None if theta is None else float(theta))
        if self.points:
            last = self.points[-1]
            if self._ended and point.cell != last.cell and point.cell != self._end_cell:
                self.reset("new episode")
            elif max(abs(point.x - last.x), abs(point.y - last.y)) > self.jump_cells:
                self.reset("jump")
            elif math.hypot(point.x - last.x, point.y - last.y) < self.min_step_cells:
                if point.theta is not None and point.theta != last.theta:   # turning on the spot
                    self.points[-1] = PathPoint(last.x, last.y, point.theta)
                    return True
                return False
        self.points.append(point)
        self.added += 1
        if len(self.points) > self.max_points:
            del self.points[: len(self.points) - self.max_points]
        return True

    def poses(self, frame: ArenaFrame) -> list[tuple[float, float, float]]:
        """(x, y, yaw) in the frame, metres and radians: a pose's own heading, or for a cell centre
        the direction of the step that reached it (the first: the next step's, or 0)."""
        out = []
        for i, p in enumerate(self.points):
            x, y = frame.point(p.x, p.y)
            if p.theta is not None:
                yaw = yaw_of_heading(p.theta)
            else:
                a, b = (self.points[i - 1], p) if i else (p, self.points[1] if len(self.points) > 1 else p)
                yaw = math.atan2(a.y - b.y, b.x - a.x) if (a.x, a.y) != (b.x, b.y) else 0.0
            out.append((x, y, yaw))
        return out


# ------------------------------------------------------------------ markers
@dataclass(frozen=True)
class Shape:
    """One marker, in the frame's metres. ``cube`` and ``cylinder``: centre (x, y, z) and extents
    ``size``; ``arrow``: tail (x, y, z), pointing along ``yaw``, ``size`` = (length, shaft
    diameter, head diameter)."""

    ns: str
    kind: str                                   # cube | cylinder | arrow
    x: float
    y: float
    z: float
    yaw: float
    size: tuple[float, float, float]
    color: tuple[float, float, float, float]    # r, g, b, a in 0..1
    id: int = 0


GOAL_COLOR = (1.0, 0.78, 0.2, 0.55)
OBSTACLE_COLOR = (0.2, 0.63, 0.27, 1.0)
ROBOT_COLOR = (0.15, 0.15, 0.2, 1.0)
ACTION_COLOR = (0.9, 0.2, 0.1, 1.0)       # the heading it is about to take
FACING_COLOR = (0.2, 0.45, 0.95, 1.0)     # the way it faces (from the pose)
TRUTH_COLOR = (0.95, 0.55, 0.1, 0.6)      # the sim's true pose, beside the on-board estimate
ROBOT_HEIGHT_M = 0.06


def shapes(spec: GridSpec, frame: ArenaFrame, robot: tuple[float, float, float | None] | None,
           action: int | None, obstacles: Sequence[Cell] = (), show_obstacles: bool = True,
           truth: tuple[float, float, float] | None = None) -> list[Shape]:
    """The markers: the goal row along the end line, the obstacles (``show_obstacles``), the robot
    at ``robot`` (x, y in cells, theta or None) as a cylinder, the way it faces (when theta is
    known) and an arrow for the heading of ``action``, the move it is about to make. ``truth``
    (on board, in the sim): where the robot really is, a flat disc and an arrow beside the
    estimate."""
    cell = frame.cell
    out = [Shape("goal", "cube", frame.width_m / 2, frame.height_m - cell / 2, 0.005,
                 0.0, (frame.width_m, cell, 0.01), GOAL_COLOR)]
    if truth is not None:
        tx, ty = frame.point(truth[0], truth[1])
        d = 2 * min(frame.robot_radius_m, cell / 2)
        out.append(Shape("truth", "cylinder", tx, ty, 0.004, 0.0, (d, d, 0.008), TRUTH_COLOR))
        out.append(Shape("truth", "arrow", tx, ty, 0.01, yaw_of_heading(truth[2]),
                         (0.5 * cell, 0.04 * cell, 0.1 * cell), TRUTH_COLOR, id=1))
    if show_obstacles:
        side = min(frame.obstacle_side_m, cell)
        for i, o in enumerate(sorted(obstacles)):
            x, y = frame.cell_centre(o)
            out.append(Shape("obstacles", "cube", x, y, side / 2, 0.0, (side, side, side), OBSTACLE_COLOR, id=i))
    if robot is None:
        return out
    rx, ry, theta = robot
    x, y = frame.point(rx, ry)
    d = 2 * min(frame.robot_radius_m, cell / 2)
    out.append(Shape("robot", "cylinder", x, y, ROBOT_HEIGHT_M / 2, 0.0, (d, d, ROBOT_HEIGHT_M), ROBOT_COLOR))
    z = ROBOT_HEIGHT_M + 0.01
    if theta is not None:
        out.append(Shape("facing", "arrow", x, y, z, yaw_of_heading(theta), (0.5 * cell, 0.04 * cell, 0.1 * cell),
                         FACING_COLOR))
    if action is not None:
        out.append(Shape("action", "arrow", x, y, z + 0.01, action_yaw(spec, action),
                         (0.9 * cell, 0.08 * cell, 0.2 * cell), ACTION_COLOR))
    return out


def action_yaw(spec: GridSpec, action: int) -> float:
    """The yaw in the frame of action ``action``'s heading (N: pi/2, E: 0, S: -pi/2, W: pi)."""
    return yaw_of_heading(spec.heading_radians(action))


# ------------------------------------------------------------------ the picture
FREE_RGB = (235, 235, 235)
GOAL_RGB = (250, 205, 80)
OBSTACLE_RGB = (50, 160, 70)
GRID_RGB = (160, 160, 160)
AGENT_RGB = (35, 35, 45)
UNSEEN_RGB = (150, 150, 160)   # a cell the robot's own camera has not shown it yet (on board)
ACTION_RGB = (220, 40, 30)
AGENT_RADIUS_CELLS = 0.3
ACTION_LENGTH_CELLS = 0.48


def grid_picture(spec: GridSpec, state: np.ndarray | None, action: int | None = None,
                 pixels_per_cell: int = 24, unseen: np.ndarray | None = None) -> np.ndarray:
    """An RGB picture (rows * px, cols * px, 3) of a grid state as the camera would see it from
    above, row 0 at the top: free cells light grey, the goal row yellow, obstacles green, the
    agent a dark disc with a red stroke towards ``action``'s heading; 1-pixel grid lines.
    ``unseen`` (rows * cols bools, on board): the cells the robot has not seen yet, darker."""
    px = int(pixels_per_cell)
    rows, cols = spec.rows, spec.cols
    img = np.empty((rows * px, cols * px, 3), dtype=np.uint8)
    img[:] = FREE_RGB
    img[: px] = GOAL_RGB
    agent = None
    if state is not None:
        bits = np.asarray(state).reshape(rows, cols, spec.bits_per_cell).astype(bool)
        cells = img.reshape(rows, px, cols, px, 3).transpose(0, 2, 1, 3, 4)   # a view: (rows, cols, px, px, 3)
        # the goal bits say where the goal is (row 0 by contract; drawn as the state says)
        cells[~bits[:, :, spec.goal_bit]] = FREE_RGB
        cells[bits[:, :, spec.goal_bit]] = GOAL_RGB
        cells[bits[:, :, spec.obstacle_bit]] = OBSTACLE_RGB
        if unseen is not None:
            cells[np.asarray(unseen, bool).reshape(rows, cols)] = UNSEEN_RGB
        agent, _ = spec.decode(np.asarray(state).ravel())
    img[::px, :] = GRID_RGB
    img[:, ::px] = GRID_RGB
    img[-1, :] = GRID_RGB
    img[:, -1] = GRID_RGB
    if agent is not None:
        r, c = agent
        cy, cx = (r + 0.5) * px, (c + 0.5) * px
        yy, xx = np.mgrid[r * px:(r + 1) * px, c * px:(c + 1) * px]
        disc = (yy + 0.5 - cy) ** 2 + (xx + 0.5 - cx) ** 2 <= (AGENT_RADIUS_CELLS * px) ** 2
        img[r * px:(r + 1) * px, c * px:(c + 1) * px][disc] = AGENT_RGB
        if action is not None:
            dr, dc = spec.deltas[int(action)]
            norm = math.hypot(dr, dc)
            half = max(1, px // 16)
            for t in np.arange(0.0, ACTION_LENGTH_CELLS * px, 0.5):
                y = int(cy + dr / norm * t)
                x = int(cx + dc / norm * t)
                img[max(0, y - half + 1):y + half, max(0, x - half + 1):x + half] = ACTION_RGB
    return img


def pixel_of(cell: Cell, pixels_per_cell: int, dx_cells: float = 0.5, dy_cells: float = 0.5) -> tuple[int, int]:
    """(row, column) of the picture's pixel at (dx, dy) cells into ``cell`` (0.5, 0.5: its centre)."""
    r, c = cell
    return int((r + dy_cells) * pixels_per_cell), int((c + dx_cells) * pixels_per_cell)


# ------------------------------------------------------------------ the inputs
class InputError(ValueError):
    """A message the view cannot show; ``kind`` names the problem for throttled logging."""

    def __init__(self, message: str, kind: str):
        super().__init__(message)
        self.kind = kind


def parse_episode(text: str) -> dict:
    """An episode record (``agent/episode``, ``sim/episode``): one JSON object."""
    try:
        record = json.loads(text)
    except ValueError as exc:
        raise InputError(f"is not JSON: {exc}", "episode json") from None
    if not isinstance(record, dict):
        raise InputError(f"must be a JSON object, got {type(record).__name__}", "episode json")
    return record


def final_cell(record: dict) -> Cell | None:
    """Where an episode record says the robot ended ([row, col], sim/episode's ``final_cell``)."""
    value = record.get("final_cell")
    if (isinstance(value, list) and len(value) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        return int(value[0]), int(value[1])
    return None


def parse_q_values(values: Sequence[float], labels: Sequence[str], n_actions: int) -> list[float | None]:
    """The Q-values of ``agent/q_values`` (one per heading, dim label ``headings``); a value that is
    not finite becomes None (JSON has no NaN)."""
    if labels and list(labels) != ["headings"]:
        raise InputError(f"must have one dimension labelled 'headings', got {list(labels)}", "q_values layout")
    if len(values) != n_actions:
        raise InputError(f"must carry {n_actions} values (one per heading), got {len(values)}", "q_values size")
    return [float(v) if math.isfinite(v) else None for v in values]


def finite(value):
    """A JSON-able value with NaN and infinity as None (JSON has neither), in dicts and lists too."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


def check_action(spec: GridSpec, action: int) -> int:
    if not 0 <= int(action) < spec.n_actions:
        raise InputError(f"action {action} is not a heading 0..{spec.n_actions - 1}", "action")
    return int(action)


def check_pose(x: float, y: float, theta: float) -> None:
    if not all(math.isfinite(v) for v in (x, y, theta)):
        raise InputError(f"pose ({x}, {y}, {theta}) is not finite", "pose")


# ------------------------------------------------------------------ the model
#: What a change of the model asks to be shown again (the node maps each to its outputs).
OCCUPANCY, PATH, MARKERS, PICTURE, POSE, ACTION, Q_VALUES, STATUS, EPISODE, TRUE_POSE = (
    "occupancy", "path", "markers", "picture", "pose", "action", "q_values", "status", "episode", "true_pose")


class VizModel:
    """Everything the views show, fed one message at a time in the order they arrived.

    Times (``t``, seconds, any monotonic clock) only compare a state with the pose before it:
    a pose no older than ``pose_timeout_s`` than a state is the robot's position (and the
    path's points); otherwise the agent cell's centre is.
    """

    def __init__(self, spec: GridSpec, frame: ArenaFrame, *, jump_cells: float = 1.5,
                 min_step_cells: float = 0.05, max_path_points: int = 2000, pose_timeout_s: float = 1.0):
        self.spec, self.frame = spec, frame
        self.onboard = OnboardLayout(spec)      # the on-board state's layout (on_onboard_state)
        self.pose_timeout_s = pose_timeout_s
        self.path = PathTracker(jump_cells, min_step_cells, max_path_points)
        self.state: np.ndarray | None = None
        self.state_time: float | None = None
        self.agent: Cell | None = None
        self.obstacles: tuple[Cell, ...] | None = None
        self.pose: tuple[float, float, float] | None = None
        self.pose_time = -math.inf
        self.action: int | None = None
        self.q: list[float | None] | None = None
        self.status: str | None = None
        self.episodes: dict[str, dict] = {}     # the last record of each source
        self.map: list[int] | None = None       # on board: the mapper's map (frame 'arena'), -1 unknown
        self.unseen: np.ndarray | None = None   # on board: the cells the robot has not seen yet
        self.truth: tuple[float, float, float] | None = None   # on board in the sim: the true pose
        self._paths_at_state, self._added_at_state = self.path.paths, 0   # as the last state found them
        self.changed: set[str] = {MARKERS, PATH}

    def take_changes(self) -> set[str]:
        changed, self.changed = self.changed, set()
        return changed

    # -------------------------------------------------------------- inputs
    def on_state(self, state: np.ndarray, t: float, new_layout: bool | None = None) -> None:
        """A grid state; ``new_layout`` (None: other obstacles than the last state's) begins a new path."""
        agent, obstacles = self.spec.decode(state)
        obstacles = tuple(sorted(obstacles))
        if new_layout is None:
            new_layout = self.obstacles is not None and obstacles != self.obstacles
        if new_layout:
            self._new_layout()
        if obstacles != self.obstacles:
            self.changed.add(OCCUPANCY)
        self.state, self.state_time, self.agent, self.obstacles = np.asarray(state), t, agent, obstacles
        self.changed |= {MARKERS, PICTURE}
        if agent is not None and not self._pose_live(t) and self.path.add(agent[1] + 0.5, agent[0] + 0.5):
            self.changed.add(PATH)
        self._paths_at_state, self._added_at_state = self.path.paths, self.path.added

    def _new_layout(self) -> None:
        """A state with other obstacles: a new path, unless one began since the last state (the
        new frame's pose, which perception sends before its state, may have begun it already).
        The poses since the last state are the new frame's: they stay, the new path's first."""
        if self.path.paths != self._paths_at_state:
            return
        added = self.path.added - self._added_at_state
        fresh = self.path.points[-added:] if added > 0 else []
        if self.path.reset("new layout"):
            self.changed.add(PATH)
        for p in fresh:
            self.path.add(p.x, p.y, p.theta)

    def on_onboard_state(self, state: np.ndarray, t: float) -> None:
        """An on-board state (rows x cols x 4): what the robot knows, drawn as a grid state with its
        unseen cells darker."""
        layout = self.onboard
        bits = np.asarray(state).reshape(1, -1)
        unseen = bits.reshape(self.spec.n_cells, layout.bits_per_cell)[:, layout.unseen_bit].astype(bool)
        # The known obstacles grow as the robot looks around; a new map (more unseen, or an
        # obstacle gone) is a new episode.
        overhead = layout.overhead(bits)[0]
        _, obstacles = self.spec.decode(overhead)
        new = self.unseen is not None and (unseen.sum() > self.unseen.sum()
                                           or not set(self.obstacles or ()) <= set(obstacles))
        self.unseen = unseen
        self.on_state(overhead, t, new_layout=new)

    def on_map(self, width: int, height: int, data: Sequence[int]) -> None:
        """The mapper's map: it is the occupancy grid shown (unknown cells included)."""
        if (width, height) != (self.frame.cols, self.frame.rows) or len(data) != width * height:
            raise InputError(f"a map of {width}x{height} cells ({len(data)} values); this arena is "
                             f"{self.frame.cols}x{self.frame.rows}", "map size")
        self.map = [int(v) for v in data]
        self.changed.add(OCCUPANCY)

    def on_true_pose(self, x: float, y: float, theta: float) -> None:
        check_pose(x, y, theta)
        self.truth = (float(x), float(y), float(theta))
        self.changed |= {MARKERS, TRUE_POSE}

    def on_pose(self, x: float, y: float, theta: float, t: float) -> None:
        check_pose(x, y, theta)
        self.pose, self.pose_time = (float(x), float(y), float(theta)), t
        if self.path.add(x, y, theta):
            self.changed.add(PATH)
        self.changed |= {MARKERS, POSE}

    def on_action(self, action: int) -> None:
        self.action = check_action(self.spec, action)
        self.changed |= {MARKERS, PICTURE, ACTION}

    def on_q_values(self, values: Sequence[float], labels: Sequence[str] = ()) -> None:
        self.q = parse_q_values(values, labels, self.spec.n_actions)
        self.changed.add(Q_VALUES)

    def on_episode(self, source: str, text: str) -> dict:
        record = parse_episode(text)
        self.episodes[source] = record
        self.path.episode_ended(final_cell(record))
        self.changed.add(EPISODE)
        return record

    def on_status(self, status: str) -> None:
        self.status = status
        self.changed.add(STATUS)

    def _pose_live(self, t: float) -> bool:
        return self.pose is not None and t - self.pose_time <= self.pose_timeout_s

    # -------------------------------------------------------------- views
    def robot(self) -> tuple[float, float, float | None] | None:
        """Where the robot is (x, y in cells, theta or None): the pose when one is live, else the
        agent cell's centre, else None."""
        if self.pose is not None and (self.state_time is None or self._pose_live(self.state_time)):
            return self.pose
        if self.agent is not None:
            return self.agent[1] + 0.5, self.agent[0] + 0.5, None
        return None

    def occupancy(self) -> list[int] | None:
        if self.map is not None:
            return self.map
        return None if self.obstacles is None else occupancy(self.frame, self.obstacles)

    def shapes(self, show_obstacles: bool = True) -> list[Shape]:
        return shapes(self.spec, self.frame, self.robot(), self.action, self.obstacles or (), show_obstacles,
                      self.truth)

    def path_poses(self) -> list[tuple[float, float, float]]:
        return self.path.poses(self.frame)

    def picture(self, pixels_per_cell: int = 24) -> np.ndarray:
        return grid_picture(self.spec, self.state, self.action, pixels_per_cell, self.unseen)

    def q_record(self) -> dict | None:
        """The Q-values as the live view shows them: ``q`` (one per heading, in heading order),
        ``greedy`` (the best heading), ``action`` (the last action sent, None before one)."""
        if self.q is None:
            return None
        known = [(v, k) for k, v in enumerate(self.q) if v is not None]
        return {"q": self.q, "headings": list(self.spec.headings),
                "greedy": max(known, key=lambda vk: (vk[0], -vk[1]))[1] if known else None, "action": self.action}

    def action_record(self) -> dict | None:
        if self.action is None:
            return None
        return {"action": self.action, "heading": self.spec.headings[self.action],
                "heading_deg": round(math.degrees(self.spec.heading_radians(self.action)), 1)}
