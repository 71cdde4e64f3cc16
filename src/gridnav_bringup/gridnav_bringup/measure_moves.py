"""Measure how moves end on the physical robot, per bridge, for the grid world's abstraction of it.

    ros2 run gridnav_bringup measure_moves --bridge-aim heading [--episodes 2000] [--write]

Plays ``--episodes`` episodes of the physical arena model in one process
(:class:`~gridnav_bringup.replica.PhysicalReplica`: robot model, footprint collisions, camera,
perception, the bridge's move planning at ``--time-scale``), driven by the optimal planner (no
diagonal past a corner) with a share of random moves, keeps every move, and fits from them the
numbers of :class:`gridnav_sim.robot_moves.MoveModel`: perception's error, the turn (gain, loss,
noise) and the drive (gain, loss, noise), the curve of a drive over episodes (motor mismatch),
the placement at the start; the bridge's turn and drive resolution come from its calibration
(config/firebird.yaml) at the time scale. Then it plays the same driver in the batched grid
world with that model and prints, for both, how moves ended (intended cell, one cell aside,
short, collisions by kind) and the episodes' success. ``--write`` puts the model, both tables
and this command into config/robot_moves.yaml under the bridge's name (the other bridges'
entries are kept).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import yaml

from gridnav_core import config as gconfig
from gridnav_core.gridworld import GridSpec
from gridnav_sim.physical.arena import WorldConfig
from gridnav_sim.planner import cost_to_goal
from gridnav_sim.robot_moves import MOVES_FILE, MoveModel
from gridnav_sim.vector import VectorGridWorld

from .replica import AIMS, MoveRecord, PhysicalReplica, Timing, calibration_for

HEADER = """\
# How moves end on the physical robot, per Firebird bridge (config/firebird.yaml's aim), as the
# physical arena model (config/arena.yaml) shows them: the numbers of the grid world's cheap
# abstraction of that model (gridnav_sim.robot_moves.MoveModel, docs/sim.md "Robot moves in the
# grid world"), which the `fast` preset trains in (config/agent.yaml's robot_moves).
#
# Written by `ros2 run gridnav_bringup measure_moves --bridge-aim AIM --write` (the command and
# its date are in each entry): it plays episodes of the physical model in one process (robot,
# footprint collisions, camera, perception, the bridge's move planning, at the time scale of the
# transfer experiment), fits the model from every move, and compares how moves ended there and in
# the abstraction with the same driver (share of moves; `episodes_success`: share of episodes).
#
# model: perception's error on the pose the bridge reads (seen_*); the bridge's turn and drive
# resolution (its 10 ms timer at that time scale: turn_step_deg, drive_step_cells) and its
# shortest turn (min_turn_deg); a commanded turn of A degrees turns turn_gain * A - turn_loss_deg
# plus noise of turn_sd_deg, a drive of D cells covers drive_gain * D - drive_loss_cells plus
# noise of drive_sd_cells and curves at a rate drawn per episode with sd
# curvature_sd_deg_per_cell (the motors' mismatch); a person's placement error at the start;
# the footprint and the blocks of config/arena.yaml.
"""
DRIVER_RANDOM = 0.1   # share of the driver's moves that are random: every kind of move gets measured


# ------------------------------------------------------------------ fitting
def _wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


def fit_model(aim: str, moves, time_scale: float, world: WorldConfig) -> MoveModel:
    """The :class:`MoveModel` of these moves (records of :class:`PhysicalReplica`)."""
    cal = calibration_for(time_scale)
    seen = np.array([[m.seen[0] - m.start[0], m.seen[1] - m.start[1], _wrap(m.seen[2] - m.start[2])] for m in moves])
    # (a collision during the turn leaves no heading at the start of the drive)
    turned = [m for m in moves if m.commanded_turn != 0 and m.command_at_contact not in ("left", "right")]
    size = np.array([abs(m.commanded_turn) for m in turned])
    # The turn made, taken the way it was commanded (a half turn may end a hair past 180 degrees).
    made = np.array([math.copysign(1, m.commanded_turn) * (m.commanded_turn + _wrap(
        _wrap(m.after_turn_heading - m.start[2]) - m.commanded_turn)) for m in turned])
    gain, offset = np.polyfit(size, made, 1)
    turn_sd = float(np.std(made - (gain * size + offset)))
    step = cal.time_quantum / cal.drive_time_per_cell
    drives = [m for m in moves if m.outcome == "move" and not m.bumped]
    planned, along, bend = [], [], []
    for m in drives:
        dh = _wrap(m.end[2] - m.after_turn_heading)
        mid = m.after_turn_heading + dh / 2
        dx, dy = m.end[0] - m.start[0], m.end[1] - m.start[1]
        planned.append(round(m.commanded_distance / step) * step)
        along.append(dx * math.sin(mid) - dy * math.cos(mid))
        bend.append(dh)
    planned, along, bend = np.array(planned), np.array(along), np.array(bend)
    d_gain, d_offset = np.polyfit(planned, along, 1)
    d_sd = float(np.std(along - (d_gain * planned + d_offset)))
    per_episode = defaultdict(list)
    for m, b, a in zip(drives, bend, along):
        if a > 0.5:
            per_episode[m.episode].append(b / a)
    rates = [np.mean(v) for v in per_episode.values() if len(v) >= 2]
    starts = [m for m in moves if m.index == 0]
    place = np.array([[m.start[0] - (math.floor(m.start[0]) + 0.5), m.start[1] - (math.floor(m.start[1]) + 0.5)]
                      for m in starts])
    place_h = np.array([_wrap(m.start[2]) for m in starts])
    return MoveModel(
        aim=aim, seen_position_sd_cells=_r(np.std(seen[:, :2])), seen_heading_sd_deg=_r(math.degrees(np.std(seen[:, 2]))),
        turn_step_deg=_r(math.degrees(cal.time_quantum / cal.turn_time_per_45deg * math.pi / 4)),
        min_turn_deg=_r(math.degrees(cal.min_turn_time / cal.turn_time_per_45deg * math.pi / 4)),
        turn_gain=_r(gain), turn_loss_deg=_r(max(0.0, -math.degrees(offset))), turn_sd_deg=_r(math.degrees(turn_sd)),
        drive_step_cells=_r(step), drive_gain=_r(d_gain), drive_loss_cells=_r(max(0.0, -d_offset)),
        drive_sd_cells=_r(d_sd), curvature_sd_deg_per_cell=_r(math.degrees(np.std(rates))),
        placement_sd_cells=_r(np.std(place)), placement_heading_sd_deg=_r(math.degrees(np.std(place_h))),
        footprint_radius_cells=_r(world.footprint_radius_cells), obstacle_side_cells=_r(world.obstacle_side_cells))


def _r(x: float) -> float:
    return float(f"{float(x):.4g}")


# ------------------------------------------------------------------ how moves ended
def beside_cells(spec: GridSpec, cell, action) -> list:
    """The cells a move passes beside: a straight move's side cells at its start and its end; a
    diagonal's two corner cells (the grid world's ``corner_cells``)."""
    (r, c), (dr, dc) = cell, spec.deltas[action]
    if dr and dc:
        return [(r + dr, c), (r, c + dc)]
    return [(r + dc, c + dr), (r - dc, c - dr), (r + dr + dc, c + dc + dr), (r + dr - dc, c + dc - dr)]


def classify(spec: GridSpec, start, action, end, collided: bool, obstacles) -> tuple[str, str | None]:
    """(how the move ended, the kind of move it was: 'straight beside a block', 'diagonal past a
    corner' or None)."""
    r, c = start
    dr, dc = (int(v) for v in spec.deltas[action])
    target = (r + dr, c + dc)
    near = [b for b in beside_cells(spec, start, action) if b in obstacles]
    kind = None
    if near:
        kind = "diagonal past a corner" if dr and dc else "straight beside a block"
    if collided:
        return "collision", kind
    if not (0 <= target[0] < spec.rows and 0 <= target[1] < spec.cols):
        return "bump", kind
    if end == target or (target[0] == spec.goal_row and end[0] == spec.goal_row):
        return "intended cell", kind
    if end == start:
        return "short: stayed in its cell", kind
    if max(abs(end[0] - target[0]), abs(end[1] - target[1])) == 1:
        return "one cell aside", kind
    return "elsewhere", kind


def move_table(rows) -> dict:
    """Shares of moves per ending, and collision rates of the two risky kinds of move."""
    n = len(rows)
    ends = Counter(e for e, _ in rows)
    out = {k: round(v / n, 5) for k, v in sorted(ends.items())}
    for kind in ("straight beside a block", "diagonal past a corner"):
        sel = [e for e, k in rows if k == kind]
        if sel:
            out[f"collision given {kind}"] = round(sum(e == "collision" for e in sel) / len(sel), 5)
    plain = [e for e, k in rows if k is None]
    if plain:
        out["collision given neither"] = round(sum(e == "collision" for e in plain) / len(plain), 5)
    out["moves"] = n
    return out


def physical_rows(spec: GridSpec, moves) -> list:
    rows = []
    for m in moves:
        end = (min(max(math.floor(m.end[1]), 0), spec.rows - 1), min(max(math.floor(m.end[0]), 0), spec.cols - 1))
        rows.append(classify(spec, m.seen_cell, m.action, end, m.outcome == "collision", m.obstacles))
    return rows


class PlannerDriver:
    """The optimal planner (no diagonal past a corner) with a share of random moves, for N games at once."""

    def __init__(self, spec: GridSpec, random_share: float, seed: int):
        self.spec = spec
        self.collide = GridSpec.from_config(diagonal_past_obstacle="collide")
        self.random_share = random_share
        self.rng = np.random.default_rng(seed)

    def batch(self, cells: np.ndarray, masks: np.ndarray) -> np.ndarray:
        spec, n = self.spec, len(cells)
        togo = cost_to_goal(self.collide, masks)
        r, c = np.divmod(cells, spec.cols)
        best, action = np.full(n, np.inf), np.zeros(n, np.int64)
        for k, (dr, dc) in enumerate(spec.deltas):
            rr, cc = r + dr, c + dc
            ok = (rr >= 0) & (rr < spec.rows) & (cc >= 0) & (cc < spec.cols)
            value = np.where(ok, spec.move_cost(k) + togo[np.arange(n), np.where(ok, rr * spec.cols + cc, 0)], np.inf)
            if dr and dc:
                side = masks[np.arange(n), np.where(ok, rr * spec.cols + c, 0)] | masks[np.arange(n),
                                                                                        np.where(ok, r * spec.cols + cc, 0)]
                value = np.where(side, np.inf, value)
            better = value < best - 1e-9
            best, action = np.where(better, value, best), np.where(better, k, action)
        explore = self.rng.random(n) < self.random_share
        return np.where(explore, self.rng.integers(0, spec.n_actions, n), action)

    def one(self, state: np.ndarray) -> int:
        spec = self.spec
        agent, obstacles = spec.decode(state)
        mask = np.zeros((1, spec.n_cells), bool)
        for o in obstacles:
            mask[0, spec.index(o)] = True
        return int(self.batch(np.array([spec.index(agent)]), mask)[0])


def abstraction_rows(spec: GridSpec, model: MoveModel, episodes: int, seed: int) -> tuple[list, float]:
    """How moves ended in the batched grid world with ``model``, the same driver; and the success rate."""
    venv = VectorGridWorld(spec, episodes, autoreset=False, episode_seed=seed, robot_moves=model)
    venv.reset()
    driver = PlannerDriver(spec, DRIVER_RANDOM, seed + 1)
    rows, success = [], np.zeros(episodes, bool)
    for _ in range(spec.max_steps):
        active = venv.active.copy()
        before = venv.cell.copy()
        actions = driver.batch(venv.cell, venv.obstacle_mask)
        res = venv.step(actions)
        success[res.done_index] = res.success[res.done_index]
        for i in np.flatnonzero(active):
            obstacles = {spec.cell(k) for k in np.flatnonzero(venv.obstacle_mask[i])}
            rows.append(classify(spec, spec.cell(before[i]), int(actions[i]), spec.cell(venv.cell[i]),
                                 bool(res.collision[i]), obstacles))
        if not venv.active.any():
            break
    return rows, float(success.mean())


# ------------------------------------------------------------------ the command
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="measure_moves", description=__doc__.splitlines()[0])
    ap.add_argument("--bridge-aim", required=True, choices=AIMS, help="the bridge whose moves to measure")
    ap.add_argument("--episodes", type=int, default=2000, help="episodes of the physical model")
    ap.add_argument("--time-scale", type=float, default=4.0, help="as transfer runs the graph (its --time-scale)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write", action="store_true", help=f"write the result into config/{MOVES_FILE}")
    ap.add_argument("--moves-file", help="keep every move measured in this JSON file; if it exists, fit from its "
                    "moves instead of playing episodes")
    args = ap.parse_args([a for a in (sys.argv[1:] if argv is None else argv) if a != "--ros-args"])
    if args.episodes < 10:
        ap.error("--episodes must be at least 10")
    spec = GridSpec.from_config()
    world = WorldConfig.from_config("physical")
    replica = PhysicalReplica(args.bridge_aim, seed=args.seed, timing=Timing(time_scale=args.time_scale))
    driver = PlannerDriver(spec, DRIVER_RANDOM, args.seed)
    started = time.monotonic()
    outcomes = Counter()
    saved = Path(args.moves_file) if args.moves_file else None
    if saved is not None and saved.is_file():
        data = json.loads(saved.read_text())
        moves = [MoveRecord(**{**m, **{k: tuple(m[k]) for k in ("start", "seen", "seen_cell", "end", "hit", "contact")
                                       if m[k] is not None}, "obstacles": frozenset(map(tuple, m["obstacles"]))})
                 for m in data["moves"]]
        outcomes = Counter(data["outcomes"])
        print(f"{len(moves)} moves of {sum(outcomes.values())} episodes from {saved}")
    else:
        for i in range(args.episodes):
            outcomes[replica.play(driver.one).outcome] += 1
            if (i + 1) % 200 == 0:
                print(f"{i + 1} episodes, {len(replica.moves)} moves, {time.monotonic() - started:.0f} s", flush=True)
        moves = replica.moves
        if saved is not None:
            saved.write_text(json.dumps({"outcomes": outcomes, "moves": [
                {**dataclasses.asdict(m), "obstacles": sorted(m.obstacles)} for m in moves]}))
    model = fit_model(args.bridge_aim, moves, args.time_scale, world)
    physical = move_table(physical_rows(spec, moves))
    physical["episodes_success"] = round(outcomes["success"] / sum(outcomes.values()), 5)
    rows, success = abstraction_rows(spec, model, args.episodes, args.seed + 7)
    abstraction = move_table(rows)
    abstraction["episodes_success"] = round(success, 5)
    command = "ros2 run gridnav_bringup measure_moves " + " ".join(sys.argv[1:] if argv is None else argv)
    entry = {"measured_by": command,
             "measured_on": f"{time.strftime('%Y-%m-%d')}: {sum(outcomes.values())} episodes, {len(moves)} moves of the "
                            f"physical model at time scale {args.time_scale:g}, {time.monotonic() - started:.0f} s",
             "model": model.to_dict(),
             "moves": {"driver": f"the optimal planner (no diagonal past a corner), {DRIVER_RANDOM:.0%} random moves",
                       "physical": physical, "abstraction": abstraction}}
    print(yaml.safe_dump({args.bridge_aim: entry}, sort_keys=False, width=110))
    print(f"{'ending':<46} {'physical':>9} {'abstraction':>12}")
    for key in sorted(set(physical) | set(abstraction), key=lambda k: (k in ("moves", "episodes_success"), k)):
        print(f"{key:<46} {physical.get(key, 0):>9} {abstraction.get(key, 0):>12}")
    if args.write:
        path = gconfig.config_dir() / MOVES_FILE
        data = gconfig.read_yaml(path) if path.is_file() else {}
        bridges = dict(data.get("bridges") or {})
        bridges[args.bridge_aim] = entry
        path.write_text(HEADER + "\n" + yaml.safe_dump({"bridges": dict(sorted(bridges.items()))}, sort_keys=False,
                                                       width=110))
        print(f"wrote bridges.{args.bridge_aim} of {path}")
    return 0



if __name__ == "__main__":
    raise SystemExit(main())
