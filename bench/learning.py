"""Learning benchmark: gridnav's presets against Stable-Baselines3 DQN, side by side.

    .venv/bin/python bench/learning.py [--episodes 20000]

Every contender trains on GridNav-v0's hardest scenario (dynamic obstacles,
dynamic start, random obstacle count) for the same episode budget and is
tested the same way: the greedy policy on 1000 layouts from seeds never used in
training (gridnav_agent.evaluate). The clock counts training only; it stops
while the test episodes run. One evaluation grid for all: every 50 episodes until
the contender first scores 95%, then every 1000 (and always at 500); time to a
level is the first of two consecutive evaluations at or above it. Contenders:

- gridnav ``fast`` and ``paper`` presets (config/agent.yaml), batched simulator;
- SB3 DQN with its own defaults (MLP 64-64, lr 1e-4, buffer 1e6, target sync 10k,
  exploration over 10% of the run), one environment, as its users start;
- SB3 DQN with one reasonable tuned setting (MLP 256-256, lr 5e-4, buffer 1e5,
  batch 128, target sync 500, exploration over 30%, gamma 0.95, 8 environments).

Writes docs/bench/learning.md, learning.json and learning.png.
"""

from __future__ import annotations

import argparse
import inspect
import json
import time

import fragment
import numpy as np
import torch

from gridnav_agent.evaluate import TEST_SEED_OFFSET, evaluate
from gridnav_agent.trainer import RunSettings, Trainer
from gridnav_core.gridworld import GridSpec

SCENARIO, OBSTACLES, SEED = "dynamic-dynamic", "random", 0
OUT = fragment.FOLDER
STEPS_PER_EPISODE = 6   # a rough mean, to turn the episode budget into SB3's nominal step budget
ROOM = 4                # steps allowed past the nominal budget, as a multiple of it (see run_sb3)
FIVE_TIMES = 5.0        # issue 12: `fast` reaches 90% at least 5x sooner than SB3 tuned
FINE, COARSE, SWITCH = 50, 1000, 0.95   # the evaluation grid: every FINE episodes until SWITCH, then every COARSE
ALWAYS = (500,)         # milestones every contender is tested at (the 500-episode goal)

SB3_SETTINGS = {
    "sb3-defaults": dict(n_envs=1, kwargs={}),
    "sb3-tuned": dict(n_envs=8, kwargs=dict(learning_rate=5e-4, buffer_size=100_000, learning_starts=1000,
                                            batch_size=128, train_freq=4, gradient_steps=2, gamma=0.95,
                                            target_update_interval=500, exploration_fraction=0.3,
                                            exploration_final_eps=0.02, policy_kwargs=dict(net_arch=[256, 256]))),
}


class Grid:
    """The evaluation grid: every FINE episodes until the first score of SWITCH or more, then every COARSE."""

    def __init__(self):
        self.coarse = False

    def keep(self, milestone: int) -> bool:
        return milestone in ALWAYS or milestone % (COARSE if self.coarse else FINE) == 0

    def seen(self, accuracy: float) -> None:
        self.coarse = self.coarse or accuracy >= SWITCH

    def after(self, milestone: int) -> int:
        step = COARSE if self.coarse else FINE
        following = (milestone // step + 1) * step
        return min([following] + [m for m in ALWAYS if milestone < m < following])


def run_gridnav(preset: str, episodes: int) -> list[dict]:
    grid = Grid()
    t = Trainer(RunSettings(scenario=SCENARIO, obstacles=OBSTACLES, episodes=episodes, preset=preset, seed=SEED,
                            eval_every=0, eval_early=(), eval_at=tuple(range(FINE, episodes + 1, FINE)) + ALWAYS,
                            tensorboard=False))

    def on_eval(r):
        grid.seen(r["accuracy"])
        t.thin_milestones(grid.keep)
        if r["milestone"] % COARSE == 0 or r["milestone"] in ALWAYS:
            print(f"  {preset}: {r['milestone']} episodes, {100 * r['accuracy']:.1f}%, {r['wall_time']:.0f} s", flush=True)
    while not t.done:
        t.train_for(5.0, on_eval=on_eval)
    return [{"episodes": h["milestone"], "accuracy": h["accuracy"], "path_cost_ratio": h["path_cost_ratio"],
             "wall_time": h["wall_time"]} for h in t.history if h["milestone"] > 0]


def run_sb3(name: str, episodes: int, time_cap: float = 0.0) -> list[dict]:
    """SB3 DQN for ``episodes``; then on, while it is below 90% and under ``time_cap`` s of training."""
    import gymnasium as gym
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    import gridnav_sim  # noqa: F401  (registers GridNav-v0)

    spec = GridSpec.from_config()
    setting = SB3_SETTINGS[name]
    env = make_vec_env("GridNav-v0", n_envs=setting["n_envs"], seed=SEED,
                       env_kwargs=dict(scenario=SCENARIO, obstacles=OBSTACLES))
    # SB3 spreads exploration over a fraction of total_timesteps. The nominal run is the episode
    # budget in steps; room is left past it (for the 5x check) by a larger total with the fraction
    # divided alike, so ε falls over exactly the same steps as in a run of the nominal length.
    nominal = episodes * STEPS_PER_EPISODE * 4
    kwargs = dict(setting["kwargs"])
    default = inspect.signature(DQN.__init__).parameters["exploration_fraction"].default
    kwargs["exploration_fraction"] = kwargs.get("exploration_fraction", default) / ROOM
    model = DQN("MlpPolicy", env, seed=SEED, device="cpu", verbose=0, **kwargs)
    history: list[dict] = []
    grid = Grid()

    class Milestones(BaseCallback):
        def __init__(self):
            super().__init__()
            self.episodes, self.next, self.clock, self.spent = 0, FINE, time.perf_counter(), 0.0

        def _on_step(self) -> bool:
            self.episodes += int(np.sum(self.locals["dones"]))
            if self.episodes >= self.next:
                self.spent += time.perf_counter() - self.clock
                res = evaluate(lambda obs: model.predict(obs, deterministic=True)[0], spec, SCENARIO, OBSTACLES,
                               0, SEED + TEST_SEED_OFFSET, 1000)
                history.append({"episodes": self.next, "accuracy": res.accuracy,
                                "path_cost_ratio": res.path_cost_ratio, "wall_time": self.spent})
                if self.next % COARSE == 0 or self.next in ALWAYS:
                    print(f"  {name}: {self.next} episodes, {100 * res.accuracy:.1f}%, {self.spent:.0f} s", flush=True)
                grid.seen(res.accuracy)
                self.next = grid.after(self.next)
                self.clock = time.perf_counter()
            if self.episodes < episodes:
                return True
            # Past the shared budget: go on only to see whether it gets to 90% in the time allowed.
            return first_time(history, 0.9) is None and self.spent + (time.perf_counter() - self.clock) < time_cap

    model.learn(total_timesteps=nominal * ROOM, callback=Milestones())   # the callback ends it sooner
    return history


def first_time(history: list[dict], level: float, key: str = "wall_time") -> float | None:
    """When the first of two consecutive evaluations at or above ``level`` came (None: never)."""
    return next((a[key] for a, b in zip(history, history[1:]) if a["accuracy"] >= level and b["accuracy"] >= level),
                None)


def at(history: list[dict], episodes: int) -> dict | None:
    return next((h for h in history if h["episodes"] == episodes), None)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20000)
    parser.add_argument("--only", nargs="*", default=None, help="contenders to run (default: all)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    contenders = ["gridnav-fast", "gridnav-paper", "sb3-defaults", "sb3-tuned"]
    results = {}
    for name in args.only or contenders:
        print(f"== {name}", flush=True)
        if name.startswith("gridnav-"):
            results[name] = run_gridnav(name.split("-", 1)[1], args.episodes)
        else:
            # The goal is 90% at least 5x sooner than the peer: if the peer has not got there within
            # the shared episode budget, it trains on until 5x `fast`'s time to 90% (or 90%).
            t90 = first_time(results.get("gridnav-fast", []), 0.9)
            results[name] = run_sb3(name, args.episodes, FIVE_TIMES * t90 if t90 else 0.0)
    write_report(results, args)
    return 0


def write_report(results: dict, args) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "learning.json").write_text(json.dumps(results, indent=1))
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=100)
    for name, hist in results.items():
        ax.plot([h["wall_time"] for h in hist], [100 * h["accuracy"] for h in hist], marker="o", ms=3, label=name)
    ax.set_xscale("log")
    ax.set_xlabel("training wall time (s, log scale)")
    ax.set_ylabel("test accuracy (%)")
    ax.set_title(f"{SCENARIO}, obstacles {OBSTACLES}: {args.episodes} episodes each", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "learning.png")
    plt.close(fig)

    def fmt(x, unit=" s"):
        return "never" if x is None else f"{x:.0f}{unit}"

    def at_budget(hist):  # up to the shared budget (SB3 may have trained on past it)
        return [h for h in hist if h["episodes"] <= args.episodes]

    lines = ["# Learning benchmark", "",
             f"Command: `.venv/bin/python bench/learning.py --episodes {args.episodes}`  ",
             fragment.machine(f"torch {torch.__version__} on 1 thread", "contenders ran one after another"),
             "", f"Scenario {SCENARIO}, obstacles {OBSTACLES}, {args.episodes} training episodes each; test accuracy on "
             f"1000 layouts from unseen seeds, every {FINE} episodes until a contender first scores "
             f"{100 * SWITCH:.0f}%, then every {COARSE} (and at {', '.join(map(str, ALWAYS))}); the time to a level is "
             "the first of two consecutive evaluations at or above it; training wall time only. Each gridnav preset "
             "is tested in its own grid world: `fast` with its corner-aware rule (a diagonal beside an obstacle is a "
             "collision; it also trains half its games with the physical robot's moves, config/agent.yaml), `paper` "
             "and SB3 in the paper's.", "",
             "| contender | at 500 episodes | ratio at 500 | final accuracy | final ratio | time to 90% (episodes) | "
             "time to 99% (episodes) | training time |",
             "|---|---|---|---|---|---|---|---|"]
    for name, hist in results.items():
        within = at_budget(hist)
        last, mid = within[-1], at(hist, 500)
        lines.append(f"| {name} | {100 * mid['accuracy']:.1f}% | {mid['path_cost_ratio']:.3f} | "
                     f"{100 * last['accuracy']:.1f}% | {last['path_cost_ratio']:.3f} | "
                     f"{fmt(first_time(within, 0.9))} ({fmt(first_time(within, 0.9, 'episodes'), '')}) | "
                     f"{fmt(first_time(within, 0.99))} ({fmt(first_time(within, 0.99, 'episodes'), '')}) | "
                     f"{last['wall_time']:.0f} s |")
    longer = {n: h for n, h in results.items() if h[-1]["episodes"] > args.episodes}
    if longer:
        lines += ["", f"Not at 90% by the shared budget, these trained on (past {args.episodes} episodes) until "
                  f"{FIVE_TIMES:g}x `fast`'s time to 90% or 90%, whichever came first:", "",
                  "| contender | episodes | training time | accuracy then | time to 90% (episodes) |",
                  "|---|---|---|---|---|"]
        for name, hist in longer.items():
            lines.append(f"| {name} | {hist[-1]['episodes']} | {hist[-1]['wall_time']:.0f} s | "
                         f"{100 * hist[-1]['accuracy']:.1f}% | {fmt(first_time(hist, 0.9))} "
                         f"({fmt(first_time(hist, 0.9, 'episodes'), '')}) |")
    fast = results.get("gridnav-fast")
    if fast:
        def verdict(ok):
            return "met" if ok else "NOT met"
        lines += ["", "Against the goals of issue 12:"]
        mid, last = at(fast, 500), at_budget(fast)[-1]
        lines.append(f"- `fast` at 99% or more within 500 episodes and 15 s, path-cost ratio at most 1.02 there: "
                     f"{100 * mid['accuracy']:.1f}% after {mid['wall_time']:.1f} s, ratio {mid['path_cost_ratio']:.3f}: "
                     f"accuracy and time {verdict(mid['accuracy'] >= 0.99 and mid['wall_time'] <= 15)}, ratio "
                     f"{verdict(mid['path_cost_ratio'] <= 1.02)}.")
        lines.append(f"- ratio at most 1.01 at {last['episodes']} episodes: {last['path_cost_ratio']:.3f}: "
                     f"{verdict(last['path_cost_ratio'] <= 1.01)}.")
        t90 = first_time(fast, 0.9)
        peer = results.get("sb3-tuned")
        if peer and t90:
            p90 = first_time(peer, 0.9)
            if p90 is None:
                ratio = peer[-1]["wall_time"] / t90
                lines.append(f"- 90% at least {FIVE_TIMES:g}x sooner than sb3-tuned: sb3-tuned never got there "
                             f"({peer[-1]['episodes']} episodes, {peer[-1]['wall_time']:.0f} s), `fast` after "
                             f"{t90:.1f} s: more than {ratio:.1f}x sooner, {verdict(ratio >= FIVE_TIMES)}.")
            else:
                lines.append(f"- 90% at least {FIVE_TIMES:g}x sooner than sb3-tuned: sb3-tuned after {p90:.1f} s, "
                             f"`fast` after {t90:.1f} s: {p90 / t90:.1f}x sooner, {verdict(p90 / t90 >= FIVE_TIMES)}.")
            own, theirs = last["wall_time"], at_budget(peer)[-1]["wall_time"]
            lines.append(f"- per-episode training cost no higher than sb3-tuned's ({args.episodes} episodes): "
                         f"`fast` {own:.0f} s, sb3-tuned {theirs:.0f} s: {verdict(own <= theirs)}.")
        lines.append(f"- issue 18: {last['episodes']} episodes of `fast` in at most 2 minutes of one thread: "
                     f"{last['wall_time']:.0f} s: {verdict(last['wall_time'] <= 120)}; at least 99.5% with a "
                     f"path-cost ratio of at most 1.03 in its grid world: {100 * last['accuracy']:.1f}%, "
                     f"{last['path_cost_ratio']:.3f}: {verdict(last['accuracy'] >= 0.995 and last['path_cost_ratio'] <= 1.03)}.")
    lines += ["", "![accuracy against wall time](learning.png)"]
    fragment.write("learning.md", lines)


if __name__ == "__main__":
    raise SystemExit(main())
