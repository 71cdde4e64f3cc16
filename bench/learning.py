"""Learning benchmark: gridnav's presets against Stable-Baselines3 DQN, side by side.

    .venv/bin/python bench/learning.py [--episodes 20000] [--eval-every 1000]

Every contender trains on GridNav-v0's hardest scenario (dynamic obstacles,
dynamic start, random obstacle count) for the same episode budget and is
tested the same way: the greedy policy on 1000 layouts from seeds never used in
training (gridnav_agent.evaluate). The clock counts training only; it stops
while the test episodes run. Contenders:

- gridnav ``fast`` and ``paper`` presets (config/agent.yaml), batched simulator;
- SB3 DQN with its own defaults (MLP 64-64, lr 1e-4, buffer 1e6, target sync 10k,
  exploration over 10% of the run), one environment, as its users start;
- SB3 DQN with one reasonable tuned setting (MLP 256-256, lr 5e-4, buffer 1e5,
  batch 128, target sync 500, exploration over 30%, gamma 0.95, 8 environments).

Writes docs/bench/learning.md and docs/bench/learning.png.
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
FIVE_TIMES = 5.0        # issue 3: `fast` reaches 90% at least 5x sooner than the peer

SB3_SETTINGS = {
    "sb3-defaults": dict(n_envs=1, kwargs={}),
    "sb3-tuned": dict(n_envs=8, kwargs=dict(learning_rate=5e-4, buffer_size=100_000, learning_starts=1000,
                                            batch_size=128, train_freq=4, gradient_steps=2, gamma=0.95,
                                            target_update_interval=500, exploration_fraction=0.3,
                                            exploration_final_eps=0.02, policy_kwargs=dict(net_arch=[256, 256]))),
}


def run_gridnav(preset: str, episodes: int, eval_every: int) -> list[dict]:
    t = Trainer(RunSettings(scenario=SCENARIO, obstacles=OBSTACLES, episodes=episodes, preset=preset, seed=SEED,
                            eval_every=eval_every, tensorboard=False))
    while not t.done:
        t.train_for(5.0, on_eval=lambda r: print(f"  {preset}: {r['milestone']} episodes, "
                                                 f"{100 * r['accuracy']:.1f}%, {r['wall_time']:.0f} s", flush=True))
    return [{"episodes": h["milestone"], "accuracy": h["accuracy"], "path_cost_ratio": h["path_cost_ratio"],
             "wall_time": h["wall_time"]} for h in t.history]


def run_sb3(name: str, episodes: int, eval_every: int, time_cap: float = 0.0) -> list[dict]:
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

    class Milestones(BaseCallback):
        def __init__(self):
            super().__init__()
            self.episodes, self.next, self.clock, self.spent = 0, eval_every, time.perf_counter(), 0.0

        def _on_step(self) -> bool:
            self.episodes += int(np.sum(self.locals["dones"]))
            if self.episodes >= self.next:
                self.spent += time.perf_counter() - self.clock
                res = evaluate(lambda obs: model.predict(obs, deterministic=True)[0], spec, SCENARIO, OBSTACLES,
                               0, SEED + TEST_SEED_OFFSET, 1000)
                history.append({"episodes": self.next, "accuracy": res.accuracy,
                                "path_cost_ratio": res.path_cost_ratio, "wall_time": self.spent})
                print(f"  {name}: {self.next} episodes, {100 * res.accuracy:.1f}%, {self.spent:.0f} s", flush=True)
                self.next += eval_every
                self.clock = time.perf_counter()
            if self.episodes < episodes:
                return True
            # Past the shared budget: go on only to see whether it gets to 90% in the time allowed.
            reached = any(h["accuracy"] >= 0.9 for h in history)
            return not reached and self.spent + (time.perf_counter() - self.clock) < time_cap

    model.learn(total_timesteps=nominal * ROOM, callback=Milestones())   # the callback ends it sooner
    return history


def first_time(history: list[dict], level: float) -> float | None:
    return next((h["wall_time"] for h in history if h["accuracy"] >= level), None)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20000)
    parser.add_argument("--eval-every", type=int, default=1000)
    parser.add_argument("--only", nargs="*", default=None, help="contenders to run (default: all)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    contenders = ["gridnav-fast", "gridnav-paper", "sb3-defaults", "sb3-tuned"]
    results = {}
    for name in args.only or contenders:
        print(f"== {name}", flush=True)
        if name.startswith("gridnav-"):
            results[name] = run_gridnav(name.split("-", 1)[1], args.episodes, args.eval_every)
        else:
            # The goal is 90% at least 5x sooner than the peer: if the peer has not got there within
            # the shared episode budget, it trains on until 5x `fast`'s time to 90% (or 90%).
            t90 = first_time(results.get("gridnav-fast", []), 0.9)
            results[name] = run_sb3(name, args.episodes, args.eval_every, FIVE_TIMES * t90 if t90 else 0.0)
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

    lines = ["# Learning benchmark", "",
             f"Command: `.venv/bin/python bench/learning.py --episodes {args.episodes} --eval-every {args.eval_every}`  ",
             fragment.machine(f"torch {torch.__version__} on 1 thread", "contenders ran one after another"),
             "", f"Scenario {SCENARIO}, obstacles {OBSTACLES}, {args.episodes} training episodes each; test accuracy on "
             "1000 layouts from unseen seeds every "
             f"{args.eval_every} episodes; training wall time only.", "",
             "| contender | final accuracy | final path-cost ratio | best accuracy | time to 90% | time to 99% | training time |",
             "|---|---|---|---|---|---|---|"]
    def at_budget(hist):  # the shared budget's milestone (SB3 may have trained on past it)
        return [h for h in hist if h["episodes"] <= args.episodes]

    for name, hist in results.items():
        last = at_budget(hist)[-1]
        lines.append(f"| {name} | {100 * last['accuracy']:.1f}% | {last['path_cost_ratio']:.3f} | "
                     f"{100 * max(h['accuracy'] for h in at_budget(hist)):.1f}% | "
                     f"{fmt(first_time(at_budget(hist), 0.9))} | "
                     f"{fmt(first_time(at_budget(hist), 0.99))} | {last['wall_time']:.0f} s |")
    longer = {n: h for n, h in results.items() if h[-1]["episodes"] > args.episodes}
    if longer:
        lines += ["", f"Below 90% at the shared budget, these trained on (past {args.episodes} episodes) until "
                  f"{FIVE_TIMES:g}x `fast`'s time to 90% or 90%, whichever came first:", "",
                  "| contender | episodes | training time | accuracy then | time to 90% |", "|---|---|---|---|---|"]
        for name, hist in longer.items():
            lines.append(f"| {name} | {hist[-1]['episodes']} | {hist[-1]['wall_time']:.0f} s | "
                         f"{100 * hist[-1]['accuracy']:.1f}% | {fmt(first_time(hist, 0.9))} |")
    fast = results.get("gridnav-fast")
    if fast:
        lines += ["", "Against the goals of issue 3:"]
        t99 = first_time(fast, 0.99)
        last = fast[-1]
        lines.append(f"- `fast` at least 99% within {args.episodes} episodes, path-cost ratio at most 1.02: final "
                     f"{100 * last['accuracy']:.1f}%, ratio {last['path_cost_ratio']:.3f}: "
                     f"{'met' if last['accuracy'] >= 0.99 and last['path_cost_ratio'] <= 1.02 else 'NOT met'}.")
        lines.append(f"- `fast` to 99% in at most 3 minutes: {fmt(t99)}: "
                     f"{'met' if t99 is not None and t99 <= 180 else 'NOT met'}.")
        t90 = first_time(fast, 0.9)
        for peer in ("sb3-defaults", "sb3-tuned"):
            if peer in results and t90:
                hist = results[peer]
                p90 = first_time(hist, 0.9)
                peer_last = at_budget(hist)[-1]
                higher = last["accuracy"] > peer_last["accuracy"]
                if p90 is None:
                    ratio = hist[-1]["wall_time"] / t90
                    verdict = (f"{peer} never reached 90% ({hist[-1]['episodes']} episodes, "
                               f"{hist[-1]['wall_time']:.0f} s of training), `fast` did after {fmt(t90)}: more "
                               f"than {ratio:.1f}x sooner, {'met' if ratio >= FIVE_TIMES else 'NOT shown'}")
                else:
                    verdict = (f"{peer} reached 90% after {p90:.0f} s, `fast` after {fmt(t90)}: {p90 / t90:.1f}x "
                               f"sooner, {'met' if p90 / t90 >= FIVE_TIMES else 'NOT met'}")
                lines.append(f"- 90% at least 5x sooner than {peer}, and ending higher: {verdict}; at "
                             f"{args.episodes} episodes {100 * last['accuracy']:.1f}% vs "
                             f"{100 * peer_last['accuracy']:.1f}% ({'higher' if higher else 'NOT higher'}).")
    lines += ["", "![accuracy against wall time](learning.png)"]
    fragment.write("learning.md", lines)


if __name__ == "__main__":
    raise SystemExit(main())
