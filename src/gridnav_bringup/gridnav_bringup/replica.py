"""The physical arena model, its camera, perception and the bridge's move planning in one process.

No ROS. :class:`PhysicalReplica` plays episodes the way ``transfer`` does through the whole
graph, with the same pieces: the sim's :class:`~gridnav_sim.physical.arena.ContinuousArena`
(robot model, footprint collisions, the wall, the end line) moved by motor commands, the
renderer and :class:`~gridnav_sim.physical.camera.CameraModel` for each frame the agent and the
bridge act on, perception's :class:`~gridnav_perception.extractor.GridExtractor` for the state
and the pose read from it, and the bridge's :func:`~gridnav_firebird.motion.plan_move` for the
timed bytes of each move. What the graph adds and this leaves out is replaced by a timing model
of the same size: each byte is written a little late (the bridge's timer) and takes effect at
the sim's next read of the serial line (``poll_rate``), and the agent acts on the first frame
taken ``state_delay`` after the move ended. A move is thus a few milliseconds of work instead
of a couple of seconds of the graph, so thousands of moves can be measured
(:mod:`gridnav_bringup.measure_moves`).

Every move is kept as a :class:`MoveRecord`: the true pose before, what perception read, the
plan, the heading after the turn, the pose at rest after it, and how it ended.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import cv2
import numpy as np

from gridnav_core import config as gconfig
from gridnav_core.gridworld import GridSpec
from gridnav_firebird import motion, protocol
from gridnav_perception.extractor import GridExtractor
from gridnav_sim.layouts import LayoutSampler
from gridnav_sim.physical.arena import ContinuousArena, WorldConfig
from gridnav_sim.physical.camera import CameraModel, CameraNoise, marker_discs
from gridnav_sim.planner import plan
from gridnav_sim.render import ArenaRenderer

AIMS = ("heading", "cell_centre")
LOST_FRAMES = 150   # frames in a row without the robot: the graph's agent would wait for ever


class RobotLost(RuntimeError):
    """Perception lost the robot for good (the graph would stall there)."""


@dataclass
class Timing:
    """How the graph's processes time a move (wall seconds)."""

    time_scale: float = 4.0          # transfer's --time-scale
    poll_rate: float = 100.0         # the sim's reads of the serial line (config/sim.yaml)
    camera_rate: float = 15.0        # frames per second (transfer's --camera-rate)
    state_delay: float = 0.1         # the agent's (config/agent_node.yaml)
    pipeline_s: float = 0.006        # frame to state: render, camera model, DDS, perception
    # Mean lateness (exponential) of a byte's write and its read by the sim. 4.4 ms makes the
    # spread of the drives' durations what the graph showed on this loaded 2-core machine: sd
    # 0.0305 s of model time over 284 straight drives (planned 1.24 s) in 100 zero-shot episodes
    # of `transfer --bridge-aim heading`, against 0.0303 s here (0.0178 s with 1 ms).
    timer_late_s: float = 0.0044


@dataclass
class MoveRecord:
    episode: int
    index: int                       # 0, 1, ... within the episode
    action: int
    start: tuple[float, float, float]       # true x, y, heading when the move was planned
    seen: tuple[float, float, float]        # what perception read (x, y, heading)
    seen_cell: tuple[int, int]
    commanded_turn: float            # radians the plan turns (0: skipped), clockwise positive
    commanded_distance: float        # cells the plan drives
    after_turn_heading: float        # true heading when the drive began
    end: tuple[float, float, float]  # true pose at rest after the move (or at its contact)
    outcome: str                     # move | success | collision | timeout
    command_at_contact: str = ""     # collisions: the command the motors followed (forward, left, right...)
    hit: tuple[int, int] | None = None
    contact: tuple[float, float] | None = None
    bumped: bool = False
    obstacles: frozenset = field(default_factory=frozenset)


@dataclass
class EpisodeResult:
    episode: int
    outcome: str
    moves: int
    cost: float
    optimal_cost: float
    record: dict


def calibration_for(time_scale: float) -> motion.Calibration:
    """The bridge's calibration (config/firebird.yaml) with its durations divided by the time
    scale, as bringup passes them, on the bridge's 10 ms grid."""
    from gridnav_firebird.bridge_node import PARAMETER_FILE, TIME_QUANTUM
    p = gconfig.ros_parameters(PARAMETER_FILE, "firebird_bridge")
    return motion.Calibration(turn_time_per_45deg=p["turn_time_per_45deg"] / time_scale,
                              drive_time_per_cell=p["drive_time_per_cell"] / time_scale,
                              pause_after_turn=p["pause_after_turn"] / time_scale,
                              min_turn_time=p["min_turn_time"] / time_scale, time_quantum=TIME_QUANTUM)


class PhysicalReplica:
    """Episodes of the physical arena model in one process; see the module's docstring."""

    def __init__(self, aim: str, seed: int = 0, timing: Timing | None = None, world: str = "physical",
                 spec: GridSpec | None = None, as_sim: bool = False):
        """``as_sim``: seeded as the sim node with ``seed`` is (one robot for the whole run, the
        layouts of its stream after the one it starts with), so it plays the layouts and the
        robot of a ``transfer`` condition of that seed; otherwise a fresh robot every episode."""
        if aim not in AIMS:
            raise ValueError(f"aim must be one of {', '.join(AIMS)}, got {aim!r}")
        self.aim = aim
        self.timing = timing or Timing()
        self.spec = spec or GridSpec.from_config()
        self.world = WorldConfig.from_config(world)
        self.calibration = calibration_for(self.timing.time_scale)
        self.byte_map = protocol.ByteMap()
        self.renderer = ArenaRenderer(self.spec)
        self.extractor = GridExtractor(spec=self.spec)
        root = np.random.SeedSequence(seed)
        camera_seed, self._robot_seeds, timing_seed, layout_seed = root.spawn(4)
        self.rng = np.random.default_rng(timing_seed)
        self.clock = 0.0
        self._effects: list[tuple[str, float, float]] = []
        self._arena: ContinuousArena | None = None
        if as_sim:   # gridnav_sim.sim_node's seeding
            robot_seed, camera_seed = np.random.SeedSequence(seed).spawn(2)
            self._arena = ContinuousArena(self.spec, self.world, seed=robot_seed, time_scale=self.timing.time_scale)
            self.sampler = LayoutSampler(self.spec, "dynamic-dynamic", "random", seed, seed)
            self.sampler.sample(1)   # the sim's first episode, before the referee's first reset
            self._watch(self._arena)
        else:
            self.sampler = LayoutSampler(self.spec, "dynamic-dynamic", "random", 0,
                                         int(layout_seed.generate_state(1)[0]))
        self.camera = CameraModel(CameraNoise.from_config(world), seed=camera_seed)
        self.episodes = 0
        self.moves: list[MoveRecord] = []

    def _watch(self, arena: ContinuousArena) -> None:
        """Keep (command, wall time, heading) as each command takes effect (the heading after a turn)."""
        arena.robot.on_command(lambda name, t: self._effects.append((name, t, arena.robot.pose.heading)))

    # ------------------------------------------------------------------ frames
    def _look(self, arena: ContinuousArena, t: float):
        """Perception of a frame taken at ``t`` (None: robot not found, e.g. a missed marker)."""
        arena.advance(t)
        pose = arena.shown_pose()
        frame = self.renderer.render(pose.x, pose.y, pose.heading, arena.obstacles)
        frame = self.camera.apply(frame, self.timing.time_scale / self.timing.camera_rate,
                                  marker_discs(self.renderer, *pose), self.renderer.style.robot_body_rgb)
        return self.extractor.extract(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))

    def _stamp(self, written: float, phase: float) -> float:
        """When the sim's read of the serial line finds a byte written at ``written``."""
        period = 1.0 / self.timing.poll_rate
        return phase + math.ceil((written - phase) / period - 1e-9) * period

    # ---------------------------------------------------------------- episodes
    def play(self, act: Callable[[np.ndarray], int], start=None, obstacles=None) -> EpisodeResult:
        """One episode from a drawn layout (or the given one), a fresh robot (its own per-run
        speed and motor mismatch, as a new robot or a new charge would have)."""
        spec, tm = self.spec, self.timing
        if start is None:
            agents, masks = self.sampler.sample(1)
            start = spec.cell(agents[0])
            obstacles = [spec.cell(i) for i in np.flatnonzero(masks[0])]
        self.episodes += 1
        optimal = plan(spec, start, obstacles).cost
        arena = self._arena
        if arena is None:
            robot_seed = np.random.SeedSequence([int(self._robot_seeds.generate_state(1)[0]), self.episodes])
            arena = ContinuousArena(spec, self.world, seed=robot_seed, time_scale=tm.time_scale, start_time=0.0)
            self.clock = 0.0
            self._watch(arena)
        effects = self._effects
        t = self.clock + 1.0
        arena.start(t, self.episodes, start, obstacles, optimal)
        phase = float(self.rng.uniform(0, 1.0 / tm.poll_rate))
        frame_phase = float(self.rng.uniform(0, 1.0 / tm.camera_rate))
        tracker = motion.HeadingTracker(0.0)
        move_done_at = t
        index = 0
        while not arena.done:
            # The first frame published state_delay after the move ended (its pose is the bridge's too).
            period = 1.0 / tm.camera_rate
            t_frame = frame_phase + math.ceil((move_done_at + tm.state_delay - tm.pipeline_s - frame_phase) / period) * period
            detection = self._look(arena, t_frame)
            unseen = 0
            while detection is None and not arena.done:
                unseen += 1
                if unseen > LOST_FRAMES:
                    raise RobotLost(f"episode {self.episodes}: perception found no robot in {LOST_FRAMES} frames "
                                    f"at {arena.robot.pose}")
                t_frame += period
                detection = self._look(arena, t_frame)
            if arena.done:
                break
            truth = arena.robot.pose
            action = int(act(detection.state))
            p = detection.pose
            position = (p.x, p.y) if self.aim == "cell_centre" else None
            move = motion.plan_move(p.heading, action, self.calibration, self.byte_map, position)
            tracker.reset(move.start_heading)
            t0 = t_frame + tm.pipeline_s
            effects.clear()
            bumps = arena.bumps
            written = t0
            elapsed = 0.0
            for segment in move.segments:
                written = t0 + elapsed + float(self.rng.exponential(tm.timer_late_s))
                stamp = self._stamp(written, phase)
                arena.advance(stamp)
                # After the end too: the bridge plays its move out (the arena ignores the bytes, and
                # the stop among them tells it the move is over before the next episode starts).
                arena.command(stamp, protocol_name(self.byte_map, segment.byte))
                elapsed += segment.duration
            move_done_at = written
            # At rest: the stop's latency and the braking, well within 0.2 s of model time.
            arena.advance(written + 0.2 / tm.time_scale + 2.0 / tm.poll_rate)
            after_turn = next((h for name, _, h in effects if name == "forward"), arena.robot.pose.heading)
            end = arena.robot.pose
            rec = arena.record if arena.done else None
            outcome = rec.outcome if rec is not None else "move"
            self.moves.append(MoveRecord(
                episode=self.episodes, index=index, action=action, start=tuple(truth), seen=(p.x, p.y, p.heading),
                seen_cell=detection.cell, commanded_turn=move.turn, commanded_distance=move.distance,
                after_turn_heading=after_turn, end=tuple(end), outcome=outcome,
                command_at_contact=(rec.command_at_contact or "") if rec is not None else "",
                hit=tuple(rec.hit) if rec is not None and rec.hit else None,
                contact=tuple(rec.contact) if rec is not None and rec.contact else None,
                bumped=arena.bumps > bumps, obstacles=frozenset(arena.obstacles)))
            index += 1
            if index > spec.max_steps + 2:   # the arena's own step limit ends it before this
                raise RuntimeError("episode did not end at the step limit")
        self.clock = max(self.clock, t_frame, move_done_at) + 1.0
        rec = arena.record
        return EpisodeResult(self.episodes, rec.outcome, rec.moves, rec.cost, rec.optimal_cost, rec.to_dict())


def protocol_name(byte_map: protocol.ByteMap, byte: bytes) -> str:
    name = byte_map.command(byte)
    if name is None:
        raise ValueError(f"{byte!r} is no motor command of the byte map")
    return name
