"""fleet: one learner and N robots over DDS, and the measurement of what a fleet buys.

    ros2 run gridnav_bringup fleet --robots N [--policy P] [--time-scale K] [--frame 320x256]
    ros2 run gridnav_bringup fleet --role learner --robots N ...     # hosts: the learner's
    ros2 run gridnav_bringup fleet --role robots --robots 2 --first-robot 3 ...   # /robot3, /robot4
    ros2 run gridnav_bringup fleet --measure --robots 4 2 1 [--budget 500] [--test-every 50]
                                   [--test-episodes 100] [--target 0.95] [--out docs/results/fleet]

On one ROS domain: the fleet ``learner`` (gridnav_agent) and N robot graphs, each a bringup
under its own namespace ``/robotK`` (sim in serial mode with the physical arena model,
perception, the agent in ``follow`` mode, the Firebird bridge on the sim's serial line). The
agents act with the learner's newest weights and send it every real move; the learner learns
and broadcasts. Everything is started through :mod:`gridnav_bringup.supervise`; a robot graph
that dies is reported and the fleet goes on without it; the learner dying ends the fleet.

Without ``--measure`` the robots run episodes on their own (the sim's auto reset), all of them
training, until Ctrl-C or ``--episodes`` training episodes in all. With ``--measure`` this tool
is the referee, as ``transfer`` is for one robot: for each fleet size in turn it alternates
training blocks (``--test-every`` real training episodes in all, the robots sharing them) and
greedy test blocks (``--test-episodes`` in all, the learner's weights frozen, none of them
learned from), until a test block reaches ``--target`` accuracy or the budget is spent, and it
reports the wall-clock time and the real training episodes it took. docs/fleet.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from gridnav_core import config as gconfig, interfaces as ifc
from gridnav_core.node import call_service, new_context, spin_in_background

from . import supervise, transfer
from .transfer import STOP, Referee, ensure_sim_policy, physical_graph

DEFAULT_FRAME = "320x256"
#: how long a referee waits for the agent to report an episode's end before the next reset. An
#: end the agent never sees (reported "unseen" at the reset: about 1 in 100 episodes of the
#: physical model in docs/results/transfer, nearly all collisions) costs this much; one seen
#: later than this has its report taken for the next episode's.
SEE_END_S = 30.0


# ------------------------------------------------------------------ the graphs
def robot_names(n: int, first: int = 1) -> list[str]:
    return [f"robot{k}" for k in range(first, first + n)]


def config_folder(workdir: Path, frame: str, arena: str | None) -> Path | None:
    """A copy of the config folder with the camera's frame size (and arena model) changed; None: as it is."""
    width, height = parse_frame(frame)
    base = gconfig.config_dir()
    render = gconfig.load("gridnav.yaml")["render"]
    if (width, height) == (render["width"], render["height"]) and not arena:
        return None
    folder = workdir / "config"
    if not folder.exists():
        shutil.copytree(base, folder)
        data = gconfig.read_yaml(folder / "gridnav.yaml")
        data["render"].update(width=width, height=height)
        (folder / "gridnav.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
        if arena:
            shutil.copy(arena, folder / "arena.yaml")
    return folder


def parse_frame(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise SystemExit(f"error: --frame {text!r} is not WIDTHxHEIGHT (like 320x256)") from None
    if not (64 <= width <= 4096 and 64 <= height <= 4096):
        raise SystemExit(f"error: --frame {text}: width and height must be 64..4096 pixels")
    return width, height


def perception_params(frame: str) -> dict:
    """Perception's calibration for the rendered arena filling a frame of this size."""
    w, h = parse_frame(frame)
    return {"image_width": w, "image_height": h,
            "arena_corners": [0.0, 0.0, float(w), 0.0, float(w), float(h), 0.0, float(h)]}


def follow_agent(policy: str, args, n_robots: int, seed: int) -> dict:
    """A robot's agent in follow mode: the fine-tuning exploration of transfer (ε 0.1 to 0.02 over
    half the budget), the fleet's share of it on each robot."""
    return {"mode": "follow", "policy": policy, "learner_namespace": "/", "epsilon_start": 0.1,
            "epsilon_end": 0.02, "epsilon_decay_episodes": max(1, args.budget // 2 // n_robots), "seed": seed}


def start_learner(robots: list[str], policy: str, args, workdir: Path, domain: int | None, tag: str,
                  start_learning: bool = True) -> tuple[supervise.Process, Path]:
    params = {"robots": robots, "policy": policy, "run_dir": str(workdir / f"learner-{tag}"),
              "start_learning": start_learning,
              "lr": args.lr, "updates_per_move": args.updates_per_move,
              "publish_period": 1.0 / args.time_scale, "robot_timeout": 60.0 / args.time_scale + 10.0}
    params_file = supervise.write_params_file(workdir / f"learner-{tag}.yaml", params)
    log = workdir / f"learner-{tag}.log"
    env = supervise.ros_env(domain)
    if args.config_dir:
        env["GRIDNAV_CONFIG_DIR"] = str(args.config_dir)
    proc = supervise.Process([supervise.find_executable("learner"), "--ros-args", "--params-file", str(params_file)],
                             name=f"learner-{tag}", env=env, cwd=workdir, log_path=log)
    return proc, log


def start_robots(names: list[str], policy: str, args, workdir: Path, domain: int, n_in_fleet: int, tag: str,
                 auto_reset: bool) -> dict[str, tuple[supervise.Process, Path]]:
    graphs = {}
    for name in names:
        k = int(name.removeprefix("robot"))
        graphs[name] = physical_graph(f"{tag}-{name}", follow_agent(policy, args, n_in_fleet, seed=k), 300 + k,
                                      args, workdir, domain, namespace=f"/{name}",
                                      sim={"auto_reset": auto_reset}, perception=perception_params(args.frame))
    return graphs


class LearnerLink:
    """The tool's own node for the learner: its status, and freezing it for test blocks."""

    def __init__(self, domain: int | None, tag: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = new_context(domain)
        self.node = rclpy.create_node(f"fleet_{tag}", context=self.context)
        self.status: dict | None = None
        self.cond = threading.Condition()
        self.node.create_subscription(ifc.LEARNER_STATUS.msg_type, ifc.LEARNER_STATUS.name, self._on_status,
                                      ifc.LEARNER_STATUS.sub_qos())
        self.client = self.node.create_client(ifc.LEARNER_SET_LEARNING.srv_type, ifc.LEARNER_SET_LEARNING.name)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        spin_in_background(self.executor, self.context)

    def _on_status(self, msg) -> None:
        with self.cond:
            self.status = json.loads(msg.data)
            self.cond.notify_all()

    def wait_for(self, predicate, timeout: float) -> bool:
        """Wait until the learner's status satisfies ``predicate``; False if it did not in time."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while self.status is None or not predicate(self.status):
                left = deadline - time.monotonic()
                if left <= 0 or STOP.is_set():
                    return False
                self.cond.wait(min(left, 0.2))
            return True

    def set_learning(self, on: bool, timeout: float = 60.0) -> str:
        request = ifc.LEARNER_SET_LEARNING.srv_type.Request(data=on)
        return call_service(self.client, request, timeout).message

    def close(self):
        self.rclpy.try_shutdown(context=self.context)


def summary_line(status: dict | None) -> str:
    if not status:
        return "learner: no status yet"
    robots = ", ".join(f"{name} {r['training_episodes']} ep ({r['successes']} success)"
                       + ("" if r["present"] else " [absent]") for name, r in status["robots"].items())
    return (f"learner: weights version {status['version']}, {status['updates']} updates, "
            f"{status['training_episodes']} training episodes, {status['transitions']} transitions; {robots}")


# ------------------------------------------------------------------ run
def run_fleet(args, policy: Path | None) -> int:
    """The fleet (or one host's part of it) until Ctrl-C, a dead learner, or ``--episodes``."""
    workdir = Path(tempfile.mkdtemp(prefix="gridnav-fleet-"))
    args.config_dir = config_folder(workdir, args.frame, args.arena)
    args.arena = None
    claim = None
    domain = args.domain_id
    if domain is None and os.environ.get("ROS_DOMAIN_ID") is None and args.role == "all":
        claim = supervise.claim_domain()
        domain = claim.domain
    names_all = robot_names(args.robots[0], args.first_robot)
    learner = None
    graphs: dict[str, tuple[supervise.Process, Path]] = {}
    if args.role in ("all", "learner"):
        learner, learner_log = start_learner(names_all, str(policy), args, workdir, domain, "fleet")
        print(f"[fleet] learner started (pid {learner.pid}) for {', '.join(names_all)}; its log: {learner_log}",
              flush=True)
    if args.role in ("all", "robots"):
        agent_policy = str(policy) if policy else ""
        graphs = start_robots(names_all, agent_policy, args, workdir, domain, args.robots[0], "fleet", auto_reset=True)
        for name, (proc, log) in graphs.items():
            print(f"[fleet] /{name} graph started (pid {proc.pid}); its log: {log}", flush=True)
    link = LearnerLink(domain, "run") if args.role in ("all", "learner") else None
    print(f"[fleet] ROS domain {domain if domain is not None else os.environ.get('ROS_DOMAIN_ID', 0)}; "
          f"frame {args.frame}, time scale x{args.time_scale:g}; Ctrl-C stops everything", flush=True)
    status, last_line, last_print = 0, "", 0.0
    dead: set[str] = set()
    try:
        while not STOP.is_set():
            time.sleep(0.5)
            if learner is not None and not learner.alive():
                print(f"[fleet] the learner exited with status {learner.returncode}; stopping the robots "
                      f"(its log: {learner_log})", flush=True)
                status = 1
                break
            for name, (proc, glog) in graphs.items():
                if name not in dead and not proc.alive():
                    dead.add(name)
                    print(f"[fleet] /{name}'s graph exited with status {proc.returncode}; the fleet goes on "
                          f"without it (its log: {glog})", flush=True)
            if graphs and len(dead) == len(graphs):
                print("[fleet] every robot graph has exited", flush=True)
                status = 1
                break
            if link is not None:
                line = summary_line(link.status)
                if line != last_line and time.monotonic() - last_print >= 10.0:
                    print(f"[fleet] {line}", flush=True)
                    last_line, last_print = line, time.monotonic()
                if args.episodes and link.status and link.status["training_episodes"] >= args.episodes:
                    print(f"[fleet] {link.status['training_episodes']} training episodes: done", flush=True)
                    print(f"[fleet] {summary_line(link.status)}", flush=True)
                    break
    finally:
        if link is not None:
            link.close()
        stop_all(graphs, learner)
        if claim is not None:
            claim.release()
    print(f"[fleet] logs in {workdir}", flush=True)
    return 130 if STOP.is_set() else status


def stop_all(graphs: dict, learner) -> None:
    for proc, _ in graphs.values():   # robots first: the learner saves what they sent
        proc.interrupt()
    for proc, _ in graphs.values():
        if proc.wait(60.0) is None:
            proc.kill()
        proc.finish_output()
    if learner is not None:
        learner.stop(30.0)
        learner.finish_output()


# ------------------------------------------------------------------ measure
class Phase:
    """Episodes of one block shared out among the robots: each takes the next until ``total`` are taken."""

    def __init__(self, total: int):
        self.total, self.taken = total, 0
        self.lock = threading.Lock()

    def take(self) -> bool:
        with self.lock:
            if self.taken >= self.total or STOP.is_set():
                return False
            self.taken += 1
            return True

    def give_back(self) -> None:
        with self.lock:
            self.taken -= 1


def measure_one(n: int, policy: Path, args, workdir: Path, domain: int, initial_test: bool) -> dict:
    """One fleet size: blocks of training and test until the target or the budget; its record."""
    tag = f"n{n}"
    names = robot_names(n)
    # The learner is frozen until the first block, and the agents, without a policy of their
    # own, wait for its first weights (sent when a block sets it learning or frozen): so no
    # robot moves before the referees start, and each sim's first episode (begun by itself) is
    # the first one refereed.
    learner, llog = start_learner(names, str(policy), args, workdir, domain, tag, start_learning=False)
    graphs = start_robots(names, "", args, workdir, domain, n, tag, auto_reset=False)
    referees = {name: Referee(domain, f"{tag}_{name}", namespace=f"/{name}") for name in names}
    link = LearnerLink(domain, tag)
    result = {"robots": n, "blocks": [], "records": [], "reached": None, "error": "", "lost": [],
              "logs": {"learner": str(llog), **{k: str(v[1]) for k, v in graphs.items()}}}
    print(f"[{tag}] learner and {n} robot graph(s) started on ROS domain {domain}; logs in {workdir}", flush=True)
    episode_timeout = 120.0 / args.time_scale + 60.0
    alive = set(names)
    trained, train_wall, started = 0, 0.0, time.monotonic()

    unplayed = set(names)   # robots whose sim's first episode is still to play (not reset: it is fresh)

    def play(name: str, phase: Phase, kind: str) -> None:
        referee = referees[name]
        proc = graphs[name][0]
        while phase.take():
            if not proc.alive():
                phase.give_back()
                alive.discard(name)
                result["lost"].append({"robot": name, "phase": kind, "trained": trained, "status": proc.returncode})
                print(f"[{tag}] /{name}'s graph exited ({proc.returncode}); the others go on", flush=True)
                return
            try:
                rec, agent_view = referee.play(episode_timeout, see_end=SEE_END_S, reset=name not in unplayed)
                unplayed.discard(name)
            except TimeoutError as exc:
                phase.give_back()
                print(f"[{tag}] /{name}: {exc}", flush=True)
                time.sleep(1.0)
                continue
            if STOP.is_set():
                return
            with phase.lock:
                result["records"].append({"phase": kind, "robot": name, "trained_before": trained,
                                          "outcome": rec["outcome"] if rec else "stuck",
                                          "weights_version": (agent_view or {}).get("weights_version"),
                                          "agent_saw": (agent_view or {}).get("outcome"), "episode": rec})

    def block(kind: str, total: int) -> tuple[list, float, str]:
        learning = kind == "train"
        if not learning:
            # Every training episode's report is in the learner before the freeze, or it would be
            # ignored: on a loaded machine it can come after the referee has heard it. One agent's
            # reports arrive in order, so the learner has them all once it has the referee's last.
            # (An episode whose end the agent never saw is reported "unseen" only at the next reset.)
            if not link.wait_for(lambda status: heard_all(status, referees, alive), timeout=30.0):
                print(f"[{tag}] the learner has not heard every training episode's report within 30 s; "
                      "freezing it anyway", flush=True)
        # The agents first: the learner's first weights (on its first unfreeze or freeze) start
        # the agents moving, each in its sim's first episode, with the block's flag.
        for name in sorted(alive):
            referees[name].set_learning(learning)
        message = link.set_learning(learning)
        before = len(result["records"])
        phase = Phase(total)
        t0 = time.monotonic()
        threads = [threading.Thread(target=play, args=(name, phase, kind)) for name in sorted(alive)]
        for t in threads:
            t.start()
        for t in threads:
            while t.is_alive():
                t.join(0.5)
        return result["records"][before:], time.monotonic() - t0, message

    try:
        wait_until_ready(referees, graphs, learner, link, args.startup_timeout)
        if initial_test:
            test, secs, frozen = block("test", args.test_episodes)
            result["blocks"].append(block_row(test, 0, 0.0, secs, frozen))
            report_block(tag, result["blocks"][-1])
        while trained < args.budget and not STOP.is_set() and alive:
            train, secs, _ = block("train", min(args.test_every, args.budget - trained))
            trained += sum(r["phase"] == "train" for r in train)
            train_wall += secs
            if STOP.is_set() or not alive:
                break
            test, tsecs, frozen = block("test", args.test_episodes)
            row = block_row(test, trained, train_wall, tsecs, frozen)
            row["learner"] = link.status and {k: link.status[k] for k in ("version", "updates", "transitions",
                                                                           "training_episodes")}
            result["blocks"].append(row)
            report_block(tag, row)
            if row["accuracy"] >= args.target and row["episodes"] >= args.test_episodes and result["reached"] is None:
                result["reached"] = row
                if not args.keep_going:
                    break
        # the learner's last word: once it has heard every episode the agents reported
        link.wait_for(lambda status: heard_all(status, referees, alive), timeout=10.0)
        result["status"] = link.status
        # what each agent reported, as its referee heard it (a check of the learner's counts)
        result["reports"] = {name: list(r.agent_episodes) for name, r in referees.items()}
    except (RuntimeError, TimeoutError, supervise.SuperviseError) as exc:
        result["error"] = str(exc)
        print(f"[{tag}] error: {exc}", file=sys.stderr, flush=True)
    finally:
        result["wall_s"] = time.monotonic() - started
        for r in referees.values():
            r.close()
        link.close()
        stop_all(graphs, learner)
    return result


def heard_all(status: dict, referees: dict, robots) -> bool:
    """The learner's ``status`` shows every agent report that the referees of ``robots`` heard."""
    for name in robots:
        reports = referees[name].agent_episodes
        heard = status["robots"].get(name, {}).get("last_report")
        if reports and (heard is None or heard < int(reports[-1]["episode"])):
            return False
    return True


def wait_until_ready(referees: dict, graphs: dict, learner, link: "LearnerLink", timeout: float) -> None:
    """Every robot's sim and agent up, and the learner's status heard with every robot's agent in
    the graph, within ``timeout`` s. Without the last, the first training episode's report could
    go out before the learner's subscription had matched the agent (a volatile topic: lost, and
    never learned; a loaded clean-clone run showed it)."""
    deadline = time.monotonic() + timeout
    for name, referee in referees.items():
        for client in (referee.reset_client, referee.learning_client):
            while not client.wait_for_service(timeout_sec=0.5):
                if not graphs[name][0].alive():
                    raise RuntimeError(f"/{name}'s graph exited with {graphs[name][0].returncode}; see {graphs[name][1]}")
                if not learner.alive():
                    raise RuntimeError(f"the learner exited with {learner.returncode}")
                if time.monotonic() > deadline or STOP.is_set():
                    raise TimeoutError(f"/{name}'s {client.srv_name} not up within {timeout:g} s")
        # Each sim's first episode is refereed, not reset: its record must not end before the
        # referee's subscription has matched the sim (a loaded run lost one: "stuck").
        referee.wait_listening(max(0.0, deadline - time.monotonic()), graphs[name][0].alive)

    def all_present(status) -> bool:
        return sum(bool(r.get("present")) for r in status["robots"].values()) >= len(referees)
    while not link.wait_for(all_present, timeout=0.5):
        if not learner.alive():
            raise RuntimeError(f"the learner exited with {learner.returncode}")
        if time.monotonic() > deadline or STOP.is_set():
            raise TimeoutError(f"the learner did not find every robot's agent within {timeout:g} s "
                               f"({summary_line(link.status)})")


def block_row(test: list, trained: int, train_wall: float, secs: float, frozen: str) -> dict:
    # An aborted episode (a fault cut it off: a frozen or dead bridge) is counted apart, never scored.
    outcomes = [r["outcome"] for r in test if r["outcome"] != ifc.ABORTED]
    versions = sorted({r["weights_version"] for r in test if r["weights_version"] is not None})
    n = max(1, len(outcomes))
    return {"trained": trained, "train_wall_s": round(train_wall, 1), "test_wall_s": round(secs, 1),
            "episodes": len(outcomes), "accuracy": outcomes.count("success") / n,
            "collision": outcomes.count("collision") / n, "timeout": outcomes.count("timeout") / n,
            "stuck": outcomes.count("stuck"), "aborted": len(test) - len(outcomes),
            "weights_versions": versions, "learner_said": frozen}


def report_block(tag: str, row: dict) -> None:
    print(f"[{tag}] after {row['trained']} real training episodes ({row['train_wall_s'] / 60:.1f} min of training): "
          f"test accuracy {100 * row['accuracy']:.1f}% ({row['episodes']} episodes, weights "
          f"{row['weights_versions']})", flush=True)


def measure(args, policy: Path) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="gridnav-fleet-measure-"))
    args.config_dir = config_folder(workdir, args.frame, args.arena)
    arena, args.arena = args.arena, None
    claim = None
    if args.domain_id is not None:
        domain = args.domain_id
    else:
        try:
            claim = supervise.claim_domain()
        except supervise.SuperviseError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        domain = claim.domain
    command = "ros2 run gridnav_bringup fleet " + " ".join(args.argv)
    results = []
    start = time.time()
    try:
        for i, n in enumerate(args.robots):
            results.append(measure_one(n, policy, args, workdir, domain, initial_test=args.initial_test and i == 0))
            write_report(out, results, args, command, policy, time.time() - start, arena, final=False)
            if STOP.is_set():
                break
    finally:
        if claim is not None:
            claim.release()
    text = write_report(out, results, args, command, policy, time.time() - start, arena, final=not STOP.is_set())
    print(text)
    print(f"logs in {workdir}")
    if STOP.is_set():
        return 130
    return 1 if any(r["error"] for r in results) else 0


def write_report(out: Path, results: list, args, command: str, policy: Path, seconds: float, arena,
                 final: bool) -> str:
    (out / "fleet.json").write_text(json.dumps({"command": command, "policy": str(policy), "results": results},
                                               indent=1))
    base = next((r for r in results if r["robots"] == 1 and r["reached"]), None)
    lines = ["# A fleet over DDS: time and real episodes to the target accuracy", "",
             f"Command: `{command}`  ",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
             f"{seconds / 60:.0f} min in all; {'finished' if final else 'IN PROGRESS or stopped, written'} "
             f"{time.strftime('%Y-%m-%d %H:%M')}.  ",
             f"Start weights: `{policy}`. Physical arena model `{arena or 'config/arena.yaml'}`, camera "
             f"{args.frame}, serial mode, bridge aim {args.bridge_aim or 'config/firebird.yaml'}, robot speed "
             f"x{args.time_scale:g}. Learner: Adam at {args.lr:g}, {args.updates_per_move} updates per real "
             f"training move; agents ε 0.1 to 0.02 over {args.budget // 2} fleet training episodes. Blocks of "
             f"{args.test_every} real training episodes (shared by the robots), then {args.test_episodes} greedy "
             f"test episodes with the weights frozen (not learned from, not counted); target "
             f"{100 * args.target:.0f}%.", "",
             "| robots | real training episodes to target | training wall clock to target | robot time | "
             "speed-up (wall clock, vs 1 robot) | test blocks (trained: accuracy) |",
             "|---|---|---|---|---|---|"]
    for r in results:
        blocks = ", ".join(f"{b['trained']}: {100 * b['accuracy']:.0f}%" for b in r["blocks"]) or "-"
        hit = r["reached"]
        if hit:
            wall = hit["train_wall_s"]
            speed = f"{base['reached']['train_wall_s'] / wall:.2f}x" if base and wall > 0 else "-"
            lines.append(f"| {r['robots']} | {hit['trained']} | {wall / 60:.1f} min | {wall * args.time_scale / 60:.1f} "
                         f"min | {speed} | {blocks} |")
        else:
            why = r["error"] or ("stopped" if STOP.is_set() else f"not reached within {args.budget}")
            lines.append(f"| {r['robots']} | {why} | - | - | - | {blocks} |")
    lines += ["", "Every test block (training wall clock: the training blocks before it, in all):", "",
              "| robots | real training episodes | training wall clock | test accuracy | collisions / timeouts / stuck "
              "| test episodes | weights version |", "|---|---|---|---|---|---|---|"]
    for r in results:
        for b in r["blocks"]:
            lines.append(f"| {r['robots']} | {b['trained']} | {b['train_wall_s'] / 60:.1f} min | "
                         f"{100 * b['accuracy']:.1f}% | {100 * b['collision']:.0f}% / {100 * b['timeout']:.0f}% / "
                         f"{b['stuck']} | {b['episodes']} | {', '.join(map(str, b['weights_versions'])) or '-'} |")
    lost = [f"{r['robots']} robots: {x['robot']} during {x['phase']}" for r in results for x in r["lost"]]
    if lost:
        lines += ["", "Robot graphs that died: " + "; ".join(lost) + "."]
    lines.append("")
    text = "\n".join(lines)
    (out / "fleet.md").write_text(text)
    return text


# ------------------------------------------------------------------ main
def _stop(signum, frame):
    if STOP.is_set():   # a second one: no more waiting
        for proc in supervise.running():
            proc.kill()
        os._exit(128 + signum)
    STOP.set()
    print(f"fleet: {signal.Signals(signum).name}: stopping (Ctrl-C again to kill)", file=sys.stderr, flush=True)


def parse_args(argv=None) -> argparse.Namespace:
    argv = [a for a in (sys.argv[1:] if argv is None else argv) if a != "--ros-args"]
    ap = argparse.ArgumentParser(prog="fleet", description="One fleet learner and N robot graphs over DDS "
                                 "(docs/fleet.md); --measure: time and real episodes to the target accuracy.")
    ap.add_argument("--robots", type=int, nargs="+", default=[2],
                    help="robots in the fleet (with --measure: one fleet size after the other, e.g. 4 2 1)")
    ap.add_argument("--policy", help="the simulator's weights to start from (default: train one into "
                                     "runs/transfer-sim, as transfer does)")
    ap.add_argument("--sim-episodes", type=int, default=20000, help="simulator budget when training one")
    ap.add_argument("--role", choices=("all", "learner", "robots"), default="all",
                    help="this host's part: everything, the learner only, or the robot graphs only")
    ap.add_argument("--first-robot", type=int, default=1, help="number of the first robot (--role robots: /robotK)")
    ap.add_argument("--time-scale", type=float, default=1.0, help="robot speed-up (the data path stays real)")
    ap.add_argument("--frame", default=DEFAULT_FRAME, help="camera frame size WIDTHxHEIGHT")
    ap.add_argument("--camera-rate", type=float, default=15.0)
    ap.add_argument("--bridge-aim", choices=["heading", "cell_centre"], default="cell_centre",
                    help="the bridge's aim (default cell_centre, the bridge the fine-tuning was measured with)")
    ap.add_argument("--arena", help="a variant of config/arena.yaml to run the physical world with")
    ap.add_argument("--lr", type=float, default=1e-4, help="the learner's learning rate (fine-tuning: 1e-4)")
    ap.add_argument("--updates-per-move", type=int, default=4, help="the learner's gradient steps per real move")
    ap.add_argument("--episodes", type=int, default=0, help="without --measure: stop after this many training "
                                                            "episodes in all (0: at Ctrl-C)")
    ap.add_argument("--measure", action="store_true", help="referee blocks of training and test per fleet size")
    ap.add_argument("--budget", type=int, default=500, help="--measure: most real training episodes per fleet size")
    ap.add_argument("--test-every", type=int, default=50, help="--measure: real training episodes between tests")
    ap.add_argument("--test-episodes", type=int, default=100, help="--measure: greedy test episodes per block")
    ap.add_argument("--target", type=float, default=0.95, help="--measure: test accuracy to reach")
    ap.add_argument("--initial-test", action="store_true",
                    help="--measure: a test block before any training, in the first fleet size only")
    ap.add_argument("--keep-going", action="store_true", help="--measure: go on to the budget after the target")
    ap.add_argument("--startup-timeout", type=float, default=180.0, help="s for every graph to come up")
    ap.add_argument("--out", default="docs/results/fleet", help="--measure: where fleet.md and fleet.json go")
    ap.add_argument("--domain-id", type=int, default=None, help="ROS domain (default: a free one of 91..101; "
                                                                "--role learner/robots: the environment's)")
    args = ap.parse_args(argv)
    args.argv = argv
    if any(n < 1 for n in args.robots) or (not args.measure and len(args.robots) != 1):
        ap.error("--robots takes one count of at least 1 (several only with --measure)")
    if args.measure and args.role != "all":
        ap.error("--measure runs the learner and the robots here: --role all")
    if not args.time_scale > 0:
        ap.error("--time-scale must be positive")
    for key in ("budget", "test_every", "test_episodes"):
        if getattr(args, key) < 1:
            ap.error(f"--{key.replace('_', '-')} must be at least 1")
    if args.first_robot < 1:
        ap.error("--first-robot must be at least 1")
    if not 0 < args.target <= 1:
        ap.error("--target is a share of test episodes: 0 < target <= 1")
    parse_frame(args.frame)
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        if args.role == "robots":
            policy = Path(args.policy).resolve() if args.policy else None
            if policy is not None and not policy.is_file():
                print(f"error: no policy at {policy}", file=sys.stderr)
                return 2
        else:
            policy = ensure_sim_policy(args)
        if args.measure:
            return measure(args, policy)
        return run_fleet(args, policy)
    except supervise.SuperviseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
