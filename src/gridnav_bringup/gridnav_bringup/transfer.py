"""Sim-to-real transfer: simulator-trained weights in the physical arena (the paper's sections I, IV, V).

    ros2 run gridnav_bringup transfer [--policy runs/fast/policy.pt] [--episodes 500] [--time-scale 4]

Three conditions, each a whole graph started by bringup (sim in serial mode with the
physical arena model, perception, agent, Firebird bridge), so every real episode takes
the path a real robot's would: camera image, perception, agent, bridge, serial bytes,
motors:

- zero-shot: the simulator-trained policy acts greedily (agent ``infer`` mode);
- fine-tuned: the agent's ``train`` mode starts from the simulator's weights;
- from scratch: the same budget and schedule of real episodes from random weights.

This tool is the referee: it starts each episode with the sim's ``/reset``, switches the
learning agents between training blocks (ε-greedy, learning) and test blocks (greedy, not
learning) with ``/agent/set_learning``, and counts outcomes from ``/sim/episode``.
Accuracy is the paper's: the share of test episodes that reach the goal line without a
collision within the step limit. Results go to ``docs/results/transfer/`` (or ``--out``).

``--onboard`` runs the on-board graph instead (bringup --onboard: the robot's own camera
rendered from its true pose through the physical camera model, on-board perception, the
mapper, an onboard policy, turn, look, drive); the report adds each test episode's pose
error at its end (the mapper's estimate against the truth) and a cause for each collision.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from gridnav_core import config as gconfig, interfaces as ifc
from gridnav_core.node import call_service, new_context, spin_in_background

from . import supervise


@dataclass
class Condition:
    name: str
    agent: dict                       # the agent node's parameters
    schedule: list                    # [("train" | "test", episodes), ...]
    seed: int
    records: list = field(default_factory=list)
    log: str = ""
    cut_short: bool = False           # training stopped by --max-minutes before its schedule was done
    error: str = ""                   # why the condition could not finish (its graph failed)


def schedule_for(budget: int, test_every: int, test_episodes: int) -> list:
    plan = [("test", test_episodes)]
    done = 0
    while done < budget:
        n = min(test_every, budget - done)
        plan += [("train", n), ("test", test_episodes)]
        done += n
    return plan


def seen_report(reports: list[dict], start: int) -> dict | None:
    """The first of ``reports[start:]`` whose episode's end the agent saw (not "unseen"), or None."""
    return next((e for e in reports[start:] if e.get("outcome") != "unseen"), None)


class Referee:
    """A node on one condition's domain: resets episodes, switches learning, reads outcomes."""

    def __init__(self, domain: int, name: str, namespace: str = ""):
        """``namespace``: the graph's (a robot of a fleet: ``/robot1``); "" the root."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy, self.SetBool, self.Trigger = rclpy, ifc.SET_LEARNING.srv_type, ifc.RESET.srv_type
        self.context = new_context(domain)
        self.node = rclpy.create_node(f"transfer_referee_{name.replace('-', '_')}", context=self.context)
        self.episodes: list[dict] = []
        self.agent_episodes: list[dict] = []
        self.cond = threading.Condition()
        self._subscriptions = (
            self.node.create_subscription(ifc.SIM_EPISODE.msg_type, ifc.SIM_EPISODE.absolute(namespace),
                                          self._on_episode, ifc.SIM_EPISODE.sub_qos()),
            self.node.create_subscription(ifc.AGENT_EPISODE.msg_type, ifc.AGENT_EPISODE.absolute(namespace),
                                          self._on_agent_episode, ifc.AGENT_EPISODE.sub_qos()))
        self.reset_client = self.node.create_client(self.Trigger, ifc.RESET.absolute(namespace))
        self.learning_client = self.node.create_client(self.SetBool, ifc.SET_LEARNING.absolute(namespace))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        spin_in_background(self.executor, self.context)

    def _on_episode(self, msg) -> None:
        with self.cond:
            self.episodes.append(json.loads(msg.data))
            self.cond.notify_all()

    def _on_agent_episode(self, msg) -> None:
        with self.cond:
            self.agent_episodes.append(json.loads(msg.data))
            self.cond.notify_all()

    def call(self, client, request, timeout=30.0):
        return call_service(client, request, timeout)

    def listening(self) -> bool:
        """Both episode topics matched with their publishers (the sim's, the agent's). The records
        are volatile: one that ends before its topic has matched is lost, and its episode counts
        as stuck (a fleet's first episode, which the sim starts by itself, once did)."""
        return all(sub.get_publisher_count() > 0 for sub in self._subscriptions)

    def wait_listening(self, timeout: float, alive=lambda: True) -> None:
        """Until :meth:`listening`, or Ctrl-C (STOP: the caller stops); TimeoutError after ``timeout`` s,
        RuntimeError once ``alive()`` is false."""
        deadline = time.monotonic() + timeout
        while not self.listening() and not STOP.is_set():
            if not alive():
                raise RuntimeError("the graph exited before its episode topics matched")
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.node.get_name()}: sim/episode or agent/episode not matched within "
                                   f"{timeout:g} s")
            time.sleep(0.05)

    def set_learning(self, on: bool) -> None:
        self.call(self.learning_client, self.SetBool.Request(data=on))

    def play(self, timeout: float, see_end: float, reset: bool = True) -> tuple[dict | None, dict | None]:
        """Start one episode; its outcome (None if none came in time) and the agent's view of it.

        The next reset waits until the agent has seen the episode end (at most ``see_end``
        seconds): a learning agent must see the final picture to learn from the last move.
        ``reset`` false: the episode is the one under way (the sim's first, where the agent has
        not moved yet: a fleet's agents wait for the learner's first weights).
        """
        with self.cond:
            seen, agent_seen = len(self.episodes), len(self.agent_episodes)
        if reset:
            self.call(self.reset_client, self.Trigger.Request())
        deadline = time.monotonic() + timeout
        with self.cond:
            while len(self.episodes) == seen:
                left = deadline - time.monotonic()
                if left <= 0 or STOP.is_set():
                    return None, None
                self.cond.wait(min(left, 0.2))
            outcome = self.episodes[-1]
            # The agent's report of this episode: one since the reset that saw an end, else the next
            # one to come. The report of the episode before can come after the reset: "unseen", when
            # the reset came before the agent saw that end (the sim's first episode, started before
            # the referee, always); taking it for this one's would reset this one before its end
            # was seen too, and every episode after.
            # Two topics arrive in no set order, so the "unseen" one can come even after this
            # episode's outcome: it is skipped while waiting too.
            mine = seen_report(self.agent_episodes, agent_seen)
            after = len(self.agent_episodes)
            deadline = time.monotonic() + see_end
            while mine is None and time.monotonic() < deadline and not STOP.is_set():
                self.cond.wait(min(max(0.0, deadline - time.monotonic()), 0.2))
                mine = seen_report(self.agent_episodes, after)
            return outcome, mine

    def close(self):
        self.rclpy.try_shutdown(context=self.context)


def physical_graph(name: str, agent: dict, seed: int, args, workdir: Path, domain: int | None, namespace: str = "",
                   sim: dict | None = None, perception: dict | None = None) -> tuple[supervise.Process, Path]:
    """One bringup graph of the experiments: the sim in serial mode with the physical arena model
    (scenario dynamic-dynamic, a random obstacle count, episodes started by the referee's /reset),
    perception, the agent with ``agent`` as its parameters, the Firebird bridge (``args.bridge_aim``),
    at ``args.time_scale``; under ``namespace`` when given. Returns the process and its log."""
    data = gconfig.load("bringup.yaml")
    data = json.loads(json.dumps(data))  # a private copy
    for entry in data["nodes"]:
        if entry["name"] == "sim":
            entry["parameters"].update(mode="serial", world="physical", scenario="dynamic-dynamic",
                                       obstacles="random", seed=seed, layout_seed=seed,
                                       auto_reset=False, camera_rate=args.camera_rate)
            entry["parameters"].update(sim or {})
        if entry["name"] == "perception" and perception:
            entry["parameters"] = {**(entry.get("parameters") or {}), **perception}
        if entry["name"] == "agent":
            entry["parameters"] = dict(agent)
        if entry["name"] == "firebird_bridge" and args.bridge_aim:
            entry["parameters"]["aim"] = args.bridge_aim
    cfg = workdir / f"bringup-{name}.yaml"
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    log_path = workdir / f"{name}.log"
    env = dict(os.environ)
    if getattr(args, "config_dir", None):   # a variant of the whole config folder (fleet: the frame size)
        env["GRIDNAV_CONFIG_DIR"] = str(args.config_dir)
    if args.arena:  # a variant of the physical arena model: the whole config folder, that one file replaced
        folder = workdir / "config"
        if not folder.exists():
            shutil.copytree(env.get("GRIDNAV_CONFIG_DIR") or gconfig.config_dir(), folder)
            shutil.copy(args.arena, folder / "arena.yaml")
        env["GRIDNAV_CONFIG_DIR"] = str(folder)
    argv = [supervise.find_executable("bringup"), "--config", str(cfg), "--time-scale", str(args.time_scale)]
    if getattr(args, "onboard", False):
        argv += ["--onboard"] + (["--policy", agent["policy"]] if agent.get("policy") else [])
    argv += (["--domain-id", str(domain)] if domain is not None else []) + (["--namespace", namespace] if namespace else [])
    proc = supervise.Process(argv, name=f"bringup-{name}", env=env, cwd=workdir, log_path=log_path)
    return proc, log_path


def run_condition(cond: Condition, args, domain: int, workdir: Path, deadline: float,
                  on_block=lambda: None) -> None:
    proc, log_path = physical_graph(cond.name, cond.agent, cond.seed, args, workdir, domain)
    referee = Referee(domain, cond.name)
    print(f"[{cond.name}] graph started (ROS domain {domain}); its log: {log_path}", flush=True)
    episode_timeout = 120.0 / args.time_scale + 60.0
    trained = 0
    try:
        try:
            referee.wait_listening(STARTUP_S, proc.alive)
        except RuntimeError:
            raise RuntimeError(f"bringup for {cond.name} exited with {proc.returncode}; see {log_path}") from None
        for phase, n in cond.schedule:
            if cond.cut_short and phase == "train":
                break   # the time is up: the test block after the last training has run
            if cond.agent["mode"] == "train":
                referee.set_learning(phase == "train")
            for _ in range(n):
                if STOP.is_set():
                    return
                if phase == "train" and time.monotonic() > deadline:
                    # Stop training, but still measure what was learned: the next test block runs.
                    cond.cut_short = True
                    print(f"[{cond.name}] --max-minutes: training stopped after {trained} real training "
                          "episodes; one last test block", flush=True)
                    break
                if not proc.alive():
                    raise RuntimeError(f"bringup for {cond.name} exited with {proc.returncode}; see {log_path}")
                rec, agent_view = referee.play(episode_timeout, see_end=10.0)
                if STOP.is_set():
                    return   # an episode cut off by Ctrl-C is not a result
                outcome = rec["outcome"] if rec else "stuck"
                trained += phase == "train"
                cond.records.append({"phase": phase, "trained": trained, "outcome": outcome, "episode": rec,
                                     "agent_saw": agent_view["outcome"] if agent_view else None})
            if phase == "test":
                b = summarize_block(trained, cond.records[-n:])
                print(f"[{cond.name}] after {trained} real training episodes: test accuracy {block_text(b)}",
                      flush=True)
                on_block()
    finally:
        referee.close()
        proc.stop(60.0)
        proc.finish_output()
        cond.log = str(log_path)


STOP = threading.Event()   # Ctrl-C or SIGTERM: every condition stops after its current episode
STARTUP_S = 120.0          # for a graph to come up (torch and a camera in each of its processes)


def _stop(signum, frame):
    """Ctrl-C or SIGTERM: the conditions stop, their graphs are stopped, the report says so."""
    if STOP.is_set():   # a second one: no more waiting
        for proc in supervise.running():
            proc.kill()
        os._exit(128 + signum)
    STOP.set()
    print(f"transfer: {signal.Signals(signum).name}: stopping the graphs; the report keeps what finished "
          "(Ctrl-C again to kill them)", file=sys.stderr, flush=True)


def ensure_sim_policy(args) -> Path:
    if args.policy:
        path = Path(args.policy)
        if not path.is_file():
            sys.exit(f"error: no policy at {path}")
        return path.resolve()
    run_dir = Path("runs/transfer-sim")
    if not (run_dir / "policy.pt").is_file():
        print(f"== training the simulator policy ({args.sim_episodes} episodes, preset fast) into {run_dir}", flush=True)
        status = supervise.run_to_end([supervise.find_executable("trainer"), "--ros-args", "-p", "preset:=fast",
                                       "-p", "scenario:=dynamic-dynamic", "-p", "obstacles:=random",
                                       "-p", f"episodes:={args.sim_episodes}", "-p", f"run_dir:={run_dir}",
                                       "-p", "tensorboard:=false"])
        if status != 0:
            sys.exit(f"error: training the simulator policy failed (trainer exit status {status})")
    return (run_dir / "policy.pt").resolve()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Sim-to-real transfer in the physical arena model.")
    ap.add_argument("--policy", help="simulator-trained checkpoint (default: train one into runs/transfer-sim)")
    ap.add_argument("--sim-episodes", type=int, default=20000, help="simulator budget when training one")
    ap.add_argument("--episodes", type=int, default=500, help="real training episodes per learning condition")
    ap.add_argument("--test-every", type=int, default=100, help="real training episodes between test blocks")
    ap.add_argument("--scratch-test-every", type=int, default=250,
                    help="the same for from-scratch, whose test blocks are slow (an untrained policy times out)")
    ap.add_argument("--test-episodes", type=int, default=50, help="greedy test episodes per block")
    ap.add_argument("--zero-shot-episodes", type=int, default=200)
    ap.add_argument("--time-scale", type=float, default=4.0, help="robot speed-up (the data path stays real)")
    ap.add_argument("--camera-rate", type=float, default=15.0)
    ap.add_argument("--fine-tune-lr", type=float, default=1e-4,
                    help="learning rate when fine-tuning the simulator's weights (from scratch: the preset's)")
    ap.add_argument("--updates-per-move", type=int, default=4, help="gradient steps per real move")
    ap.add_argument("--conditions", nargs="+", default=["zero-shot", "fine-tuned", "from-scratch"])
    ap.add_argument("--arena", help="a variant of config/arena.yaml to run the physical world with")
    ap.add_argument("--bridge-aim", choices=["heading", "cell_centre"],
                    help="the bridge's aim parameter (default: config/firebird.yaml's)")
    ap.add_argument("--onboard", action="store_true",
                    help="the on-board graph (bringup --onboard) with an onboard policy; the report adds the pose "
                         "error at each episode's end and each collision's cause")
    ap.add_argument("--max-minutes", type=float, default=0.0,
                    help="stop training after this long, then run one last test block (0: no limit)")
    ap.add_argument("--out", default="docs/results/transfer")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="ROS domain of the first condition, the next ones counting up (default: free ones of 91..101)")
    args = ap.parse_args([a for a in (sys.argv[1:] if argv is None else argv) if a != "--ros-args"])

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    policy = ensure_sim_policy(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="gridnav-transfer-"))
    learn = dict(mode="train", run_dir=str(workdir), checkpoint_every=args.test_every,
                 updates_per_move=args.updates_per_move, learning_starts=100, batch_size=64,
                 **({"preset": "onboard"} if args.onboard else {}))
    conditions = {
        "zero-shot": Condition("zero-shot", dict(mode="infer", policy=str(policy)),
                               [("test", args.zero_shot_episodes)], seed=101),
        "fine-tuned": Condition("fine-tuned", dict(learn, policy=str(policy), run_dir=str(workdir / "fine-tuned"),
                                                   lr=args.fine_tune_lr,
                                                   epsilon_start=0.1, epsilon_end=0.02,
                                                   epsilon_decay_episodes=args.episodes // 2),
                                schedule_for(args.episodes, args.test_every, args.test_episodes), seed=202),
        "from-scratch": Condition("from-scratch", dict(learn, policy="", run_dir=str(workdir / "from-scratch"),
                                                       epsilon_start=1.0, epsilon_end=0.05,
                                                       epsilon_decay_episodes=args.episodes // 2),
                                  schedule_for(args.episodes, args.scratch_test_every, args.test_episodes),
                                  seed=202),
    }
    chosen = [conditions[c] for c in args.conditions]
    start = time.time()
    deadline = time.monotonic() + (args.max_minutes * 60 if args.max_minutes > 0 else float("inf"))
    lock = threading.Lock()

    def write_report(final=False):  # after every test block, so a long run shows its progress
        with lock:
            report(chosen, args, policy, out, time.time() - start, argv, final)
    if args.domain_id is not None:
        domains = [args.domain_id + i for i in range(len(chosen))]
    else:
        try:
            claims = supervise.claim_domains(len(chosen))
        except supervise.SuperviseError as exc:
            sys.exit(f"error: {exc}")
        domains = [c.domain for c in claims]
    def run_safely(cond, domain):
        try:
            run_condition(cond, args, domain, workdir, deadline, write_report)
        except (RuntimeError, TimeoutError, supervise.SuperviseError) as exc:
            cond.error = str(exc)
            print(f"[{cond.name}] error: {exc}", file=sys.stderr, flush=True)
    threads = [threading.Thread(target=run_safely, args=(c, d)) for c, d in zip(chosen, domains)]
    for t in threads:
        t.start()
    for t in threads:
        while t.is_alive():
            t.join(0.5)   # short joins, so the signal handler runs at once
    write_report(final=True)
    print(f"logs in {workdir}")
    if STOP.is_set():
        print(f"transfer: stopped before the end; {out / 'transfer.md'} holds the blocks that finished",
              file=sys.stderr)
        return 130
    return 1 if any(c.error for c in chosen) else 0


# An episode the bridge's fault cut short (the graph's heartbeat watchdog): not the policy's doing,
# so it is counted apart and scored neither way.
UNSCORED = ("aborted",)


def summarize_block(trained: int, records: list[dict]) -> dict:
    """One test block: accuracy over its scored episodes, the path-cost ratio of its successes
    against the grid world's optimum, and the episodes left unscored."""
    outcomes = [r["outcome"] for r in records]
    scored = [o for o in outcomes if o not in UNSCORED]
    n = len(scored)
    ratios = [r["episode"]["cost"] / r["episode"]["optimal_cost"] for r in records
              if r["outcome"] == "success" and r.get("episode") and r["episode"].get("optimal_cost")]
    share = (lambda k: scored.count(k) / n) if n else (lambda k: math.nan)
    return {"trained": trained, "episodes": n, "successes": scored.count("success"), "accuracy": share("success"),
            "collision": share("collision"), "timeout": share("timeout"), "stuck": scored.count("stuck"),
            "aborted": outcomes.count("aborted"),
            "path_cost_ratio": sum(ratios) / len(ratios) if ratios else math.nan}


def block_text(b: dict) -> str:
    text = (f"{100 * b['accuracy']:.1f}% ({b['successes']} of {b['episodes']}), path-cost ratio "
            f"{b['path_cost_ratio']:.3f}")
    return text + (f"; {b['aborted']} aborted (bridge fault, not scored)" if b["aborted"] else "")


def blocks(cond: Condition) -> list[dict]:
    """Consecutive test episodes grouped by how many training episodes preceded them."""
    out: dict[int, list] = {}
    for r in cond.records:
        if r["phase"] == "test":
            out.setdefault(r["trained"], []).append(r)
    return [summarize_block(k, v) for k, v in sorted(out.items())]


def contact_command(episode: dict | None) -> str:
    """What the robot was doing when a collision touched: the motor command in force then."""
    command = (episode or {}).get("command_at_contact")
    return {"forward": "driving", "back": "driving back", "left": "turning", "right": "turning",
            "stop": "braking"}.get(command, "command not recorded")


def failure_kind(episode: dict | None) -> str:
    """Why a test episode failed, from the sim's record of it.

    A collision whose contact came with the robot's centre still outside the obstacle's cell
    is a scrape by the round footprint, which the grid world (deciding by the centre's cell)
    would not have counted: on a diagonal heading, the corner of an obstacle beside the path;
    on a straight one, a side, after drift. Otherwise the centre itself entered the cell.
    """
    if episode is None:
        return "no record (stuck)"
    if episode["outcome"] == "timeout":
        return "timeout"
    if episode["outcome"] != "collision":
        return episode["outcome"]
    contact, hit = episode.get("contact"), episode.get("hit")
    if not contact or not hit:
        return "collision"
    if (math.floor(contact[1]), math.floor(contact[0])) == tuple(hit):
        return "centre entered the obstacle's cell"
    octant = round(episode["final_pose"][2] / (math.pi / 4)) % 8
    return ("footprint scraped a corner on a diagonal move" if octant % 2
            else "footprint scraped a side on a straight move")


def failure_table(results: dict) -> list[str]:
    kinds: dict[str, dict[str, int]] = {}
    totals, aborted = {}, {}
    for name, res in results.items():
        tests = [r for r in res["records"] if r["phase"] == "test"]
        totals[name] = sum(r["outcome"] not in UNSCORED for r in tests)
        aborted[name] = sum(r["outcome"] in UNSCORED for r in tests)
        for r in tests:
            if r["outcome"] not in ("success", *UNSCORED):
                kind = failure_kind(r["episode"])
                if r["outcome"] == "collision":
                    kind += f", {contact_command(r['episode'])}"
                kinds.setdefault(kind, {}).setdefault(name, 0)
                kinds[kind][name] += 1
    names = list(results)
    lines = []
    if kinds:
        lines = ["", "Why test episodes failed (all test blocks pooled; failed episodes, and their share of that "
                 "condition's scored test episodes; a collision also says what the robot was doing when it touched: "
                 "the motor command in force):", "",
                 "| failure | " + " | ".join(f"{n} ({totals[n]})" for n in names) + " |",
                 "|---|" + "---|" * len(names)]
        for kind, counts in sorted(kinds.items(), key=lambda kv: -sum(kv[1].values())):
            lines.append(f"| {kind} | " + " | ".join(f"{counts.get(n, 0)} ({100 * counts.get(n, 0) / max(1, totals[n]):.1f}%)"
                                                    for n in names) + " |")
    if any(aborted.values()):
        lines += ["", "Aborted test episodes (a bridge fault ended them; counted apart, not scored): "
                  + ", ".join(f"{n} {aborted[n]}" for n in names) + "."]
    return lines


POSE_LOST_CELLS = 0.5   # an estimate this far from the truth no longer names the robot's cell


def collision_cause(episode: dict | None) -> str:
    """Why an on-board episode collided: ``pose`` (the estimate at the end was half a cell or more
    from the truth: the robot believed itself elsewhere), ``map`` (the pose was right and the
    robot's centre drove into the obstacle's cell: the map did not hold that block where the
    robot went), ``motion`` (pose right, but the round footprint scraped a block beside the
    path: drift or a turn error the grid world does not have)."""
    episode = episode or {}
    error = episode.get("pose_error_cells")
    if error is None or error >= POSE_LOST_CELLS:
        return "pose"
    return "map" if failure_kind(episode) == "centre entered the obstacle's cell" else "motion"


def onboard_table(results: dict) -> list[str]:
    """The on-board figures: the pose error at each scored test episode's end, collisions by cause."""
    lines = ["", "On board: the mapper's pose error at the end of each scored test episode (its last estimate "
             "at rest against the sim's truth, cells), and the collisions by cause (pose: the estimate half a cell "
             "or more off; map: the pose right and the centre drove into the block's cell; motion: the footprint "
             "scraped a block beside the path):", "",
             "| condition | episodes with an error | mean | p95 | max | collisions: pose | map | motion |",
             "|---|---|---|---|---|---|---|---|"]
    for name, res in results.items():
        tests = [r for r in res["records"] if r["phase"] == "test" and r["outcome"] not in UNSCORED]
        errors = sorted(e["pose_error_cells"] for r in tests if (e := r.get("episode"))
                        and e.get("pose_error_cells") is not None)
        causes = [collision_cause(r.get("episode")) for r in tests if r["outcome"] == "collision"]
        if errors:
            p95 = errors[min(len(errors) - 1, math.ceil(0.95 * len(errors)) - 1)]
            figures = f"{sum(errors) / len(errors):.3f} | {p95:.3f} | {errors[-1]:.3f}"
        else:
            figures = "- | - | -"
        lines.append(f"| {name} | {len(errors)} | {figures} | " + " | ".join(str(causes.count(k)) for k in
                                                                              ("pose", "map", "motion")) + " |")
    return lines


def robot_text(results: dict) -> str:
    """The robot each condition's sim drew from its seed (one for the whole run): its wheels' speed factors."""
    parts = []
    for name, res in results.items():
        gains = next((r["episode"].get("wheel_gains") for r in res["records"] if r.get("episode")), None)
        if gains:
            left, right = gains
            parts.append(f"{name}: wheel speed factors {left:.3f} left, {right:.3f} right "
                         f"({100 * (left - right) / ((left + right) / 2):+.1f}% left minus right)")
    return ("  \nThe sim's robot, one per condition for the whole run: " + "; ".join(parts) + ".") if parts else ""


TRAJECTORY_PICTURES = 12   # test episodes drawn in trajectories.png, shared among the conditions


def report(conds: list[Condition], args, policy: Path, out: Path, seconds: float, argv, final: bool = True) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    command = "ros2 run gridnav_bringup transfer " + " ".join(sys.argv[1:] if argv is None else argv)
    results = {c.name: {"blocks": blocks(c), "agent": c.agent, "records": c.records, "cut_short": c.cut_short}
               for c in conds}
    (out / "transfer.json").write_text(json.dumps({"command": command, "policy": str(policy), "results": results},
                                                  indent=1))
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    for name, res in results.items():
        b = res["blocks"]
        if not b:  # a condition that has not reached its first test block yet
            continue
        if name == "zero-shot":
            ax.axhline(100 * b[0]["accuracy"], ls="--", color="gray", label=f"zero-shot ({b[0]['episodes']} episodes)")
        else:
            ax.plot([x["trained"] for x in b], [100 * x["accuracy"] for x in b], marker="o", label=name)
    ax.set_xlabel("real training episodes")
    ax.set_ylabel("test accuracy in the physical arena (%)")
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:   # nothing to label before a condition's first test block
        ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "transfer.png")
    plt.close(fig)
    rows = sorted({b["trained"] for r in results.values() for b in r["blocks"]})
    names = list(results)
    onboard = getattr(args, "onboard", False)
    lines = ["# Sim-to-real transfer in the physical arena model" + (": the on-board graph" if onboard else ""), "",
             f"Command: `{command}`  ",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; conditions ran side by "
             f"side; {seconds / 60:.0f} min in all; {'finished' if final else 'IN PROGRESS, written'} "
             f"{time.strftime('%Y-%m-%d %H:%M')}.  ",
             f"Simulator-trained policy: `{policy}`. Arena model: `{args.arena or 'config/arena.yaml'}`; "
             f"bridge aim: {args.bridge_aim or 'config/firebird.yaml'}. "
             + ("The on-board graph (bringup --onboard): the robot's own camera, on-board perception, the "
                "mapper, turn, look, drive. " if onboard else "") +
             f"Scenario dynamic-dynamic, random obstacle count; physical world, "
             f"serial mode, robot speed x{args.time_scale:g}; test blocks of {args.test_episodes} greedy episodes "
             f"(zero-shot: {args.zero_shot_episodes}).{robot_text(results)}", "",
             "Test accuracy against real training episodes: successes of the scored test episodes, collisions / "
             "timeouts, and the path-cost ratio of the successes (the robot's cost, eq. 6 by the heading of each "
             "drive, over the grid world's optimum). An aborted episode (a bridge fault) is counted apart and not "
             "scored.", "",
             "| real training episodes | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for row in rows:
        cells = []
        for name in names:
            b = next((x for x in results[name]["blocks"] if x["trained"] == row), None)
            if b is None and name == "zero-shot" and row == 0 and results[name]["blocks"]:
                b = results[name]["blocks"][0]
            cells.append("-" if b is None else
                         f"{100 * b['accuracy']:.1f}% ({b['successes']}/{b['episodes']}; {100 * b['collision']:.1f}% / "
                         f"{100 * b['timeout']:.1f}%), ratio {b['path_cost_ratio']:.3f}"
                         + (f", {b['aborted']} aborted" if b["aborted"] else ""))
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    lines += failure_table(results)
    if getattr(args, "onboard", False):
        lines += onboard_table(results)
    short = [c.name for c in conds if c.cut_short]
    if short:
        lines += ["", f"Training stopped by `--max-minutes` before the end of the schedule: {', '.join(short)} "
                  "(the last row is the test block run after the last training episode)."]
    lines += ["", "![transfer](transfer.png)", ""]
    # Trajectories of the last test block of each condition (its latest policy), failures first
    # (up to half), each beside the planner's optimal path: what the robot's centre really did.
    from gridnav_core.gridworld import GridSpec
    from gridnav_sim.trajectories import contact_sheet, draw_record, pick_episodes, save_png

    latest = {}
    for name, res in results.items():
        tests = [r for r in res["records"] if r["phase"] == "test" and r["episode"]]
        if tests:
            latest[name] = [r for r in tests if r["trained"] == tests[-1]["trained"]]
    if latest:
        spec = GridSpec.from_config()
        tiles = []
        for name, block in latest.items():   # as many of each condition's as fit
            for i in pick_episodes([r["outcome"] for r in block], max(2, TRAJECTORY_PICTURES // len(latest))):
                r = block[i]
                trained = f" ({r['trained']} trained)" if r["trained"] else ""
                tiles.append(draw_record(spec, r["episode"], title=f"{name}{trained}, ep. {r['episode']['episode']}",
                                         legend=False))
        save_png(out / "trajectories.png", contact_sheet(tiles, 4, title="Test episodes in the physical arena model",
                                                          path_label="robot's centre", footprint=True))
        lines += [f"Trajectories of {len(tiles)} test episodes, from the last test block of each condition (failures "
                  "first, up to half; in brackets, the real training episodes before that block): the robot's centre "
                  "at its start, at every motor command and at its end, beside the planner's optimal path.", "",
                  "![trajectories](trajectories.png)", ""]
    (out / "transfer.md").write_text("\n".join(lines))
    if final:
        print("\n".join(lines))


if __name__ == "__main__":
    raise SystemExit(main())
