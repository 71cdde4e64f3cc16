"""Reproduce Tables II-IV of the paper and its Fig. 4.

    ros2 run gridnav_agent reproduce --table IV --preset paper
    ros2 run gridnav_agent reproduce --table all --preset paper --jobs 2
    ros2 run gridnav_agent reproduce --table IV --seeds 5 --backend ray [--address ADDR]
    ros2 run gridnav_agent reproduce --table II --quick
    ros2 run gridnav_agent reproduce --table II --columns 2 --rows 100,200 --seeds 2 --preset fast


One training run (a job) per column and seed, with the table's last row as its
budget, evaluated at every row (``--columns`` and ``--rows`` pick others: a
small sweep, a test). Jobs run in worker processes (``--backend
multiprocessing``, ``--jobs`` at a time) or as Ray tasks of one CPU each
(``--backend ray``: a local Ray of ``--jobs`` CPUs, all of them by default, or
the cluster at ``--address``; ``pip install -r requirements-ray.txt``). Each
job's result is written to ``<out>/jobs/`` the moment it ends, and a rerun
skips every job whose result is there, so a long run can be stopped and
continued. The tables (mean over seeds, the spread, the paper's value beside
each), the raw JSON and the plots go to ``docs/results/<preset>/`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing as mp
import os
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
              device: str, columns: Iterable[str] | None = None, rows: Iterable[int] | None = None) -> list[Job]:
    """The jobs of ``tables``: every column (or those named in ``columns``), ``seeds`` each, tested at
    the table's rows (or at ``rows``, the last of them the budget)."""
    jobs = []
    wanted = None if columns is None else {str(c) for c in columns}
    for name in tables:
        t = paper_tables()[name]
        table_rows = tuple(int(r) for r in t["rows"])
        n_seeds = seeds or int(t["seeds"])
        if quick:
            table_rows, n_seeds = table_rows[:QUICK_ROWS], min(n_seeds, QUICK_SEEDS)
        if rows is not None:
            table_rows = tuple(sorted({int(r) for r in rows}))
        for column in t["columns"]:
            if wanted is not None and str(column) not in wanted:
                continue
            for seed in range(n_seeds):
                jobs.append(Job(name, column, seed, t["scenario"], table_rows, preset, test_episodes, device))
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
    paper_rows = {int(r): v for r, v in t["rows"].items()}
    own_rows = {k[2] for k in cells if k[0] == name} - set(paper_rows)   # --rows the paper has no value for
    for row in sorted(set(paper_rows) | own_rows):
        paper_row = paper_rows.get(row, [None] * len(columns))
        if not any((name, c, int(row)) in cells for c in columns):
            continue
        out = [str(row)]
        for c, paper in zip(columns, paper_row):
            cell = cells.get((name, c, int(row)))
            if cell is None:
                out.append("-")
                continue
            below = paper is not None and cell["accuracy"] + 1e-9 < paper
            missed += below
            mark = " ▼" if below else ""
            spread = f" ±{cell['std']:.1f}" if cell["seeds"] > 1 else ""
            out.append(f"{cell['accuracy']:.1f}{spread} ({'-' if paper is None else f'{paper:.1f}'}){mark}")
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
        xs = sorted(k[2] for k in cells if k[0] == name and k[1] == c)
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


def _names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError("name at least one column")
    return names


def _episode_counts(text: str) -> list[int]:
    try:
        counts = sorted({int(n) for n in text.split(",") if n.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(f"episode counts separated by commas, got {text!r}") from None
    if not counts or counts[0] < 1:
        raise argparse.ArgumentTypeError(f"positive episode counts, got {text!r}")
    return counts


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Reproduce Tables II-IV of the paper (test accuracy vs episodes).")
    parser.add_argument("--table", default="all", choices=["II", "III", "IV", "all"])
    parser.add_argument("--preset", default="paper", help="learner preset of config/agent.yaml (paper | fast)")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per column (default: the table's, in paper_tables.yaml)")
    parser.add_argument("--quick", action="store_true", help=f"first {QUICK_ROWS} rows, at most {QUICK_SEEDS} seeds, "
                        f"{QUICK_TEST_EPISODES} test episodes: a smoke run")
    parser.add_argument("--test-episodes", type=int, default=1000)
    parser.add_argument("--columns", type=_names, default=None, metavar="C,C,...",
                        help="only these columns of the table(s) (e.g. 2,random; default: all)")
    parser.add_argument("--rows", type=_episode_counts, default=None, metavar="N,N,...",
                        help="test at these episode counts instead of the table's rows, the last being the "
                        "training budget (e.g. 100,200 for a test; the paper has no value beside them)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="training runs in parallel, one core each (default: 1; with --backend ray, the CPUs "
                        "of the local Ray, default all of this machine's)")
    parser.add_argument("--backend", choices=("multiprocessing", "ray"), default="multiprocessing",
                        help="where jobs run: worker processes here (default) or Ray tasks (one CPU each)")
    parser.add_argument("--address", default=None,
                        help="ray: the cluster to run on (head:6379, ray://head:10001, or auto: the one `ray start` "
                        "started on this machine); default: $RAY_ADDRESS, else a Ray of its own here")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", default=None, help="output folder (default docs/results/<preset>, or runs/quick-... in quick mode)")
    args = parser.parse_args([a for a in (sys.argv[1:] if argv is None else argv) if a != "--ros-args"])

    from .presets import load_preset
    try:
        load_preset(args.preset)
    except ValueError as exc:
        parser.error(str(exc))
    tables = ["II", "III", "IV"] if args.table == "all" else [args.table]
    if args.columns is not None:
        known = {str(c) for name in tables for c in paper_tables()[name]["columns"]}
        unknown = [c for c in args.columns if c not in known]
        if unknown:
            parser.error(f"--columns: no column {', '.join(unknown)} in table {', '.join(tables)} "
                         f"(its columns: {', '.join(sorted(known))})")
    if args.backend == "ray" and args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs: a local Ray needs at least 1 CPU, got {args.jobs}")
    if args.address and args.backend != "ray":
        parser.error("--address is the Ray cluster's: use it with --backend ray")
    if args.backend == "ray":
        try:
            import_ray()
        except RayMissing as exc:   # before anything is written
            print(f"{parser.prog}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:   # importing Ray takes a moment
            print("\nreproduce: stopped before any job started", file=sys.stderr)
            return 130
        cluster = args.address or os.environ.get("RAY_ADDRESS")
        where = (f"Ray tasks of one CPU on the cluster at {cluster}" if cluster else
                 f"Ray tasks of one CPU on a local Ray of {args.jobs or os.cpu_count()} CPU(s)")
    else:
        args.jobs = 1 if args.jobs is None else args.jobs
        where = f"{args.jobs} run(s) in parallel"
    test_episodes = QUICK_TEST_EPISODES if args.quick else args.test_episodes
    jobs = make_jobs(tables, args.preset, args.seeds, args.quick, test_episodes, args.device,
                     columns=args.columns, rows=args.rows)
    out = Path(args.out or (f"runs/quick-{args.preset}" if args.quick else f"docs/results/{args.preset}"))
    out.mkdir(parents=True, exist_ok=True)
    command = "ros2 run gridnav_agent reproduce " + " ".join(sys.argv[1:] if argv is None else argv)
    at_a_time = f"{args.jobs} at a time" if args.backend != "ray" else where
    print(f"{len(jobs)} training runs ({', '.join(tables)}), preset {args.preset}, {at_a_time}", flush=True)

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
            run_on_ray(todo, on_result, args.address, args.jobs)
        else:
            run_locally(todo, on_result, args.jobs)
    except RayStartError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 1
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
              f"Command: `{command}`  ", f"Machine: {machine}; {where}; "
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


def run_locally(jobs: Iterable[Job], on_result: Report, parallel: int,
                runner: Callable[[Job], tuple] = _run_or_error) -> None:
    """The default backend: ``parallel`` worker processes (spawned, one CPU each), or this one.
    (``runner``, a module-level function, stands in for a job's run: benchmarks time it.)"""
    jobs = list(jobs)
    if parallel > 1 and len(jobs) > 1:
        # Workers ignore Ctrl-C (the terminal sends it to the whole process group): this process
        # handles it, once, and the pool is terminated on the way out.
        with mp.get_context("spawn").Pool(min(parallel, len(jobs)), initializer=_ignore_sigint) as pool:
            for job, res, error in pool.imap_unordered(runner, jobs):
                on_result(job, res, error)
    else:
        for job in jobs:
            on_result(*runner(job))


def _ignore_sigint() -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class RayMissing(RuntimeError):
    """``--backend ray`` where Ray cannot be imported."""


class RayStartError(RuntimeError):
    """Ray is there but no Ray could be started or reached (a wrong ``--address``, no room)."""


def import_ray():
    """The ``ray`` module, imported here only: no other path of gridnav loads it."""
    try:
        import ray
    except ImportError as exc:
        raise RayMissing(f"--backend ray needs Ray, which this Python cannot import ({exc}): "
                         "pip install -r requirements-ray.txt (make test-ray installs it into .venv)") from None
    return ray


# A local Ray's object store holds only the jobs and their results (a few kB each): a small
# one leaves the machine's memory to training (Ray's own default takes 30% of it).
LOCAL_OBJECT_STORE_BYTES = 128 * 1024 * 1024


def start_ray(address: str | None = None, cpus: int | None = None):
    """Ray started quietly: a local one of ``cpus`` CPUs (default: all of this machine's), or a
    connection to the cluster at ``address`` (or at $RAY_ADDRESS). Returns the ``ray`` module."""
    ray = import_ray()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")   # no usage report from a training script
    kwargs = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING,
              "configure_logging": True}
    address = address or os.environ.get("RAY_ADDRESS") or None   # where `ray job submit` points a driver
    if address:
        _check_reachable(address)
        kwargs["address"] = address
    else:   # "local": a Ray of our own, never one some other Ray left in /tmp/ray/ray_current_cluster
        kwargs.update(address="local", num_cpus=cpus or os.cpu_count(), object_store_memory=LOCAL_OBJECT_STORE_BYTES)
    try:
        ray.init(**kwargs)
    except KeyboardInterrupt:
        raise
    except Exception as exc:   # ConnectionError, ValueError, RuntimeError: Ray's own wording says why
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise RayStartError(f"could not {'reach the Ray cluster at ' + address if address else 'start a local Ray'}"
                            f": {first}") from None
    return ray


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """A ``host:port`` (or ``ray://host:port``) where nothing answers is refused at once: Ray
    itself would retry for minutes. ``auto``, ``local`` and other forms are left to Ray."""
    import re
    import socket
    m = re.fullmatch(r"(?:ray://)?\[?([\w.:-]+?)\]?:(\d+)", address.strip())
    if not m:
        return
    try:
        socket.create_connection((m.group(1), int(m.group(2))), timeout=timeout).close()
    except OSError as exc:
        raise RayStartError(f"could not reach the Ray cluster at {address}: nothing answers there "
                            f"({exc.strerror or exc})") from None


def run_on_ray(jobs: Iterable[Job], on_result: Report, address: str | None = None, cpus: int | None = None,
               runner: Callable[[Job], tuple] = _run_or_error) -> None:
    """Every job as a Ray task of one CPU, on a local Ray of ``cpus`` CPUs (default) or the cluster
    at ``address``. ``on_result`` is called for each job the moment its task ends (any order). A
    Ray already started in this process (a benchmark, a notebook) is used and left running;
    one started here is shut down at the end, on Ctrl-C too, with the tasks still queued."""
    jobs = list(jobs)
    if not jobs:
        return
    ray = import_ray()
    owned = not ray.is_initialized()
    if owned:
        start_ray(address, cpus)
    pending: dict = {}
    try:
        task = ray.remote(num_cpus=1)(runner)
        pending = {task.remote(job): job for job in jobs}
        while pending:
            # A short timeout keeps this loop where Ctrl-C lands (a long wait blocks in Ray's core).
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                job = pending.pop(ref)
                try:
                    _, res, error = ray.get(ref)
                except ray.exceptions.RayError as exc:   # the worker died (out of memory, a lost node)
                    res, error = None, f"Ray: {(str(exc).strip().splitlines() or [type(exc).__name__])[0]}"
                on_result(job, res, error)
    finally:
        for ref in pending:   # stopped early: what is queued or running goes too (on a cluster as well)
            try:
                ray.cancel(ref, force=True)
            except Exception:
                pass
        if owned:
            ray.shutdown()


def _report(res: dict, done: int, total: int, start: float) -> None:
    last = res["history"][-1]
    print(f"[{done}/{total}] table {res['table']} column {res['column']} seed {res['seed']}: "
          f"{100 * last['accuracy']:.1f}% at {last['milestone']} episodes, run {res['wall_time']:.0f} s "
          f"({time.time() - start:.0f} s elapsed)", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
