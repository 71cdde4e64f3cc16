"""Reproduce Tables II-IV of the paper and its Fig. 4.

    ros2 run gridnav_agent reproduce --table IV --preset paper
    ros2 run gridnav_agent reproduce --table all --preset paper --jobs 2
    ros2 run gridnav_agent reproduce --table IV --seeds 5 --backend ray [--address ADDR]
    ros2 run gridnav_agent reproduce --table II --quick

One training run (a job) per column and seed, with the table's last row as its
budget, evaluated at every row. Jobs run in worker processes (``--backend
multiprocessing``, ``--jobs`` at a time) or as Ray tasks of one CPU each
(``--backend ray``, on a local Ray or on the cluster at ``--address``). Each
job's result is written to ``<out>/jobs/`` the moment it ends, and a rerun
skips every job whose result is there, so a long run can be stopped and
continued. The tables (mean over seeds, the spread, the paper's value beside
each), the raw JSON and the plots go to ``docs/results/<preset>/`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import sys
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from gridnav_core import config as gconfig

QUICK_ROWS = 3            # quick mode: the first rows of each table only
QUICK_SEEDS = 2
QUICK_TEST_EPISODES = 200


@dataclass(frozen=True)
class Job:
    table: str
    column: int | str
    seed: int
    scenario: str
    rows: tuple[int, ...]
    preset: str
    test_episodes: int
    device: str


    @property
    def key(self) -> str:
        return f"table_{self.table}-col_{self.column}-seed_{self.seed}"


def run_job(job: Job) -> dict:
    """One training run, evaluated at the table's rows (runs in a worker process or a Ray task)."""
    from .trainer import RunSettings, Trainer

    run = RunSettings(scenario=job.scenario, obstacles=job.column, episodes=max(job.rows), preset=job.preset,
                      seed=job.seed, layout_seed=job.seed, device=job.device, test_episodes=job.test_episodes,
                      eval_every=0, eval_at=job.rows, tensorboard=False)
    trainer = Trainer(run)
    while not trainer.done:
        trainer.train_for(5.0)
    return {"table": job.table, "column": job.column, "seed": job.seed,
            "history": [{k: row[k] for k in ("milestone", "episodes", "accuracy", "path_cost_ratio",
                                             "collision_rate", "timeout_rate", "wall_time")}
                        for row in trainer.history],
            "wall_time": trainer.progress().wall_time}


def paper_tables() -> dict:
    return gconfig.load("paper_tables.yaml")["tables"]


def make_jobs(tables: list[str], preset: str, seeds: int | None, quick: bool, test_episodes: int,
              device: str) -> list[Job]:
    jobs = []
    for name in tables:
        t = paper_tables()[name]
        rows = tuple(int(r) for r in t["rows"])
        n_seeds = seeds or int(t["seeds"])
        if quick:
            rows, n_seeds = rows[:QUICK_ROWS], min(n_seeds, QUICK_SEEDS)
        for column in t["columns"]:
            for seed in range(n_seeds):
                jobs.append(Job(name, column, seed, t["scenario"], rows, preset, test_episodes, device))
    return jobs


def aggregate(results: list[dict]) -> dict:
    """(table, column, row) -> mean accuracy (%) over seeds, with spread and path-cost ratio."""
    cells: dict = {}
    for res in results:
        for h in res["history"]:
            cells.setdefault((res["table"], str(res["column"]), h["milestone"]), []).append(h)
    out = {}
    for key, hs in cells.items():
        acc = np.array([100 * h["accuracy"] for h in hs])
        ratios = [h["path_cost_ratio"] for h in hs if h["path_cost_ratio"] == h["path_cost_ratio"]]
        out[key] = {"accuracy": float(acc.mean()), "std": float(acc.std()), "seeds": len(hs),
                    "path_cost_ratio": float(np.mean(ratios)) if ratios else float("nan"),
                    "collision_rate": float(np.mean([100 * h["collision_rate"] for h in hs])),
                    "timeout_rate": float(np.mean([100 * h["timeout_rate"] for h in hs]))}
    return out


def render_table(name: str, cells: dict, results: list[dict], markdown: bool) -> str:
    t = paper_tables()[name]
    columns = [str(c) for c in t["columns"]]
    lines = []
    head = ["Episodes"] + [f"{c} (paper)" for c in columns]
    if markdown:
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    else:
        lines.append(f"TABLE {name}: {t['title']} ({t['scenario']})")
        lines.append("  ".join(f"{h:>19}" for h in head))
    missed = 0
    for row, paper_row in t["rows"].items():
        if not any((name, c, int(row)) in cells for c in columns):
            continue
        out = [str(row)]
        for c, paper in zip(columns, paper_row):
            cell = cells.get((name, c, int(row)))
            if cell is None:
                out.append("-")
                continue
            below = cell["accuracy"] + 1e-9 < paper
            missed += below
            mark = " ▼" if below else ""
            spread = f" ±{cell['std']:.1f}" if cell["seeds"] > 1 else ""
            out.append(f"{cell['accuracy']:.1f}{spread} ({paper:.1f}){mark}")
        lines.append(("| " + " | ".join(out) + " |") if markdown else "  ".join(f"{x:>19}" for x in out))
    walls = {}
    for res in results:
        if res["table"] == name:
            walls.setdefault(str(res["column"]), []).append(res["wall_time"])
    seeds = max((cells[k]["seeds"] for k in cells if k[0] == name), default=0)
    ratio_row = [f"{c}: {np.nanmean([cells[k]['path_cost_ratio'] for k in cells if k[0] == name and k[1] == c]):.3f}"
                 for c in columns if any(k[0] == name and k[1] == c for k in cells)]
    summary = (f"{seeds} seed(s) per cell" + (" (mean ±standard deviation over seeds)" if seeds > 1 else "")
               + f"; cells whose mean is below the paper: {missed} (marked ▼). "
               f"Training wall time per run (s), by column: "
               + ", ".join(f"{c}: {np.mean(w):.0f}" for c, w in walls.items())
               + ". Mean path-cost ratio over the rows, by column: " + ", ".join(ratio_row) + ".")
    lines.append("" if markdown else "")
    lines.append(summary)
    return "\n".join(lines)


def plot_figure(name: str, cells: dict, path: Path, preset: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = paper_tables()[name]
    fig, ax = plt.subplots(figsize=(7.0, 4.4), dpi=100)
    rows = [int(r) for r in t["rows"]]
    for i, c in enumerate(str(c) for c in t["columns"]):
        xs = [r for r in rows if (name, c, r) in cells]
        if not xs:
            continue
        line, = ax.plot(xs, [cells[(name, c, r)]["accuracy"] for r in xs], marker="o", ms=3, label=f"{c} ours")
        ax.plot(rows, [t["rows"][r][i] for r in rows], ls="--", color=line.get_color(), alpha=0.7,
                label=f"{c} paper")
    ax.set_xlabel("training episodes (the paper's epochs)")
    ax.set_ylabel("test accuracy (%)")
    ax.set_title(f"Table {name} ({t['scenario']}), preset {preset}: ours (solid) vs paper (dashed)", fontsize=9)
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Reproduce Tables II-IV of the paper (test accuracy vs episodes).")
    parser.add_argument("--table", default="all", choices=["II", "III", "IV", "all"])
    parser.add_argument("--preset", default="paper", help="learner preset of config/agent.yaml (paper | fast)")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per column (default: the table's, in paper_tables.yaml)")
    parser.add_argument("--quick", action="store_true", help=f"first {QUICK_ROWS} rows, at most {QUICK_SEEDS} seeds, "
                        f"{QUICK_TEST_EPISODES} test episodes: a smoke run")
    parser.add_argument("--test-episodes", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=1, help="multiprocessing: training runs in parallel (one core each)")
    parser.add_argument("--backend", choices=("multiprocessing", "ray"), default="multiprocessing",
                        help="where jobs run: worker processes here (default) or Ray tasks (one CPU each)")
    parser.add_argument("--address", default=None,
                        help="ray: the cluster to run on (e.g. ray://head:10001 or auto); default: a local Ray")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", default=None, help="output folder (default docs/results/<preset>, or runs/quick-... in quick mode)")
    args = parser.parse_args([a for a in (sys.argv[1:] if argv is None else argv) if a != "--ros-args"])

    from .presets import load_preset
    try:
        load_preset(args.preset)
    except ValueError as exc:
        parser.error(str(exc))
    tables = ["II", "III", "IV"] if args.table == "all" else [args.table]
    test_episodes = QUICK_TEST_EPISODES if args.quick else args.test_episodes
    jobs = make_jobs(tables, args.preset, args.seeds, args.quick, test_episodes, args.device)
    out = Path(args.out or (f"runs/quick-{args.preset}" if args.quick else f"docs/results/{args.preset}"))
    out.mkdir(parents=True, exist_ok=True)
    command = "ros2 run gridnav_agent reproduce " + " ".join(sys.argv[1:] if argv is None else argv)
    print(f"{len(jobs)} training runs ({', '.join(tables)}), preset {args.preset}, {args.jobs} at a time", flush=True)

    start = time.time()
    results, todo = finished_results(jobs, out)
    if results:
        print(f"{len(results)} of {len(jobs)} jobs already done in {out / 'jobs'}; running the other {len(todo)}",
              flush=True)
    failures: list[str] = []

    def on_result(job: Job, res: dict | None, error: str | None) -> None:
        if error is not None:
            failures.append(f"{job.key}: {error}")
            print(f"[failed] {job.key}: {error}", flush=True)
            return
        save_result(out, job, res)
        results.append(res)
        _report(res, len(results), len(jobs), start)

    try:
        if args.backend == "ray":
            run_on_ray(todo, on_result, args.address)
        else:
            run_locally(todo, on_result, args.jobs)
    except KeyboardInterrupt:
        print(f"\nreproduce: stopped; {len(results)} of {len(jobs)} jobs are saved in {out / 'jobs'} and a rerun "
              "continues from there", file=sys.stderr)
        return 130
    cells = aggregate(results)
    machine = f"{platform.processor() or platform.machine()}, {mp.cpu_count()} cores, Python {platform.python_version()}"
    for name in tables:
        print()
        print(render_table(name, cells, results, markdown=False))
        md = [f"# Table {name}: {paper_tables()[name]['title']}", "",
              f"Test accuracy (%) of preset `{args.preset}`, with the paper's value in brackets; ▼ marks a cell "
              f"below the paper. Test episodes per evaluation: {test_episodes}, on seeds never used in training.", "",
              render_table(name, cells, results, markdown=True), "",
              f"Command: `{command}`  ", f"Machine: {machine}; {args.jobs} run(s) in parallel; "
              f"finished {time.strftime('%Y-%m-%d %H:%M')} after {time.time() - start:.0f} s in all.", "",
              f"![Table {name}](table_{name}.png)", ""]
        (out / f"table_{name}.md").write_text("\n".join(md))
        plot_figure(name, cells, out / f"table_{name}.png", args.preset)
        (out / f"table_{name}.json").write_text(json.dumps(
            {"command": command, "machine": machine, "preset": args.preset,
             "runs": [r for r in results if r["table"] == name]}, indent=1))
    print(f"\nwrote {out}/table_*.md, .png, .json")
    if failures:
        print(f"reproduce: {len(failures)} job(s) failed:\n  " + "\n  ".join(failures), file=sys.stderr)
        return 1
    return 0


# ------------------------------------------------------------------ running jobs
def finished_results(jobs: list[Job], out: Path) -> tuple[list[dict], list[Job]]:
    """The results already in ``out/jobs`` for exactly these jobs, and the jobs still to run."""
    done, todo = [], []
    for job in jobs:
        path = out / "jobs" / f"{job.key}.json"
        try:
            saved = json.loads(path.read_text())
            same = saved["job"] == json.loads(json.dumps(asdict(job)))
        except (OSError, ValueError, KeyError, TypeError):
            same = False
        (done.append(saved["result"]) if same else todo.append(job))
    return done, todo


def save_result(out: Path, job: Job, result: dict) -> None:
    """One job's result, written atomically the moment the job ends."""
    folder = out / "jobs"
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{job.key}.json.tmp"
    from .checkpoint import git_revision
    tmp.write_text(json.dumps({"job": asdict(job), "result": result, "revision": git_revision(),
                               "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")}, indent=1))
    tmp.replace(folder / f"{job.key}.json")


Report = Callable[[Job, "dict | None", "str | None"], None]


def _run_or_error(job: Job) -> tuple[Job, dict | None, str | None]:
    try:
        return job, run_job(job), None
    except Exception as exc:   # one bad job must not take the others down
        return job, None, f"{type(exc).__name__}: {exc} ({traceback.extract_tb(exc.__traceback__)[-1].name})"


def run_locally(jobs: Iterable[Job], on_result: Report, parallel: int) -> None:
    """The default backend: ``parallel`` worker processes (spawned, one CPU each), or this one."""
    jobs = list(jobs)
    if parallel > 1 and len(jobs) > 1:
        # Workers ignore Ctrl-C (the terminal sends it to the whole process group): this process
        # handles it, once, and the pool is terminated on the way out.
        with mp.get_context("spawn").Pool(min(parallel, len(jobs)), initializer=_ignore_sigint) as pool:
            for job, res, error in pool.imap_unordered(_run_or_error, jobs):
                on_result(job, res, error)
    else:
        for job in jobs:
            on_result(*_run_or_error(job))


def _ignore_sigint() -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_on_ray(jobs: Iterable[Job], on_result: Report, address: str | None = None) -> None:
    """Every job as a Ray task of one CPU, on a local Ray (default) or the cluster at ``address``."""
    try:
        import ray
    except ImportError:
        raise SystemExit("reproduce: error: --backend ray needs Ray: pip install -r requirements-ray.txt "
                         "(make test-ray installs it)") from None
    jobs = list(jobs)
    ray.init(address=address or None, include_dashboard=False, log_to_driver=False,
             ignore_reinit_error=True)
    try:
        task = ray.remote(num_cpus=1)(_run_or_error)
        pending = {task.remote(job): job for job in jobs}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(ready[0])
            try:
                _, res, error = ray.get(ready[0])
            except ray.exceptions.RayError as exc:   # the worker died (out of memory, a lost node)
                res, error = None, f"Ray: {str(exc).splitlines()[0]}"
            on_result(job, res, error)
    finally:
        ray.shutdown()


def _report(res: dict, done: int, total: int, start: float) -> None:
    last = res["history"][-1]
    print(f"[{done}/{total}] table {res['table']} column {res['column']} seed {res['seed']}: "
          f"{100 * last['accuracy']:.1f}% at {last['milestone']} episodes, run {res['wall_time']:.0f} s "
          f"({time.time() - start:.0f} s elapsed)", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
