"""What a job costs beyond its own compute on reproduce's two backends: Ray tasks and worker processes.

    .venv/bin/pip install -r requirements-ray.txt
    .venv/bin/python bench/ray_overhead.py [--jobs 24] [--parallel 2] [--episodes 20] [--rounds 3]

The same tiny jobs (Table IV, columns 2 and 4, a seed each, ``--episodes`` training episodes and
10 test episodes: overhead dominates) go through reproduce's job runners, ``run_locally``
(``--backend multiprocessing``: a pool of ``--parallel`` spawned workers) and ``run_on_ray``
(``--backend ray``: tasks of one CPU on a local Ray of ``--parallel`` CPUs), alternating, for
``--rounds`` rounds. Each job is timed inside its worker; the runner's side is timed here:

- start: Ray's ``ray.init`` (the pool has none: its workers start with the first jobs), and the
  time from the runner's call to the first job's start (worker processes, imports);
- per job: the gap a worker leaves between two of its jobs, the time from a job's end to its
  result here, and all of it: (parallel x the runner's wall - the jobs' compute) / jobs.

Writes docs/bench/ray_overhead.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import fragment

from gridnav_agent.reproduce import _run_or_error, import_ray, make_jobs, run_locally, run_on_ray, start_ray


def timed(job):
    """One job, as reproduce runs it, with when it ran in which process (in the worker's own clock,
    the machine's: time.time). The trainer's imports (torch) come before the clock starts: a
    worker's first job pays them, on either backend, and they count as the worker's start."""
    import gridnav_agent.trainer  # noqa: F401
    t0 = time.time()
    job, res, error = _run_or_error(job)
    t1 = time.time()
    return job, {"res": res, "pid": os.getpid(), "t0": t0, "t1": t1, "nice": os.nice(0),
                 "omp": os.environ.get("OMP_NUM_THREADS", "unset")}, error


def run(backend: str, jobs: list, parallel: int) -> dict:
    got, errors = [], []

    def on_result(job, rec, error):
        if error is not None:
            errors.append(f"{job.key}: {error}")
        else:
            got.append({**rec, "back": time.time()})

    init = shutdown = 0.0
    if backend == "ray":
        ray = import_ray()
        t = time.perf_counter()
        start_ray(None, parallel)
        init = time.perf_counter() - t
    start = time.time()
    if backend == "ray":
        run_on_ray(jobs, on_result, runner=timed)   # on the Ray started above: the runner leaves it up
    else:
        run_locally(jobs, on_result, parallel, runner=timed)
    wall = time.time() - start
    if backend == "ray":
        t = time.perf_counter()
        ray.shutdown()
        shutdown = time.perf_counter() - t
    if errors:
        raise SystemExit(f"{backend}: {len(errors)} job(s) failed: {errors[:3]}")
    compute = [r["t1"] - r["t0"] for r in got]
    gaps, first, later = [], [], []
    for pid in {r["pid"] for r in got}:
        mine = sorted((r for r in got if r["pid"] == pid), key=lambda r: r["t0"])
        gaps += [b["t0"] - a["t1"] for a, b in zip(mine, mine[1:])]
        first.append(mine[0]["t1"] - mine[0]["t0"])
        later += [r["t1"] - r["t0"] for r in mine[1:]]
    return {"backend": backend, "init": init, "shutdown": shutdown, "wall": wall,
            "first_start": min(r["t0"] for r in got) - start, "compute_mean": statistics.mean(compute),
            "first_job": statistics.mean(first), "later_jobs": statistics.mean(later) if later else float("nan"),
            "compute_sum": sum(compute), "workers": len({r["pid"] for r in got}),
            "gap_median": statistics.median(gaps) if gaps else float("nan"),
            "back_median": statistics.median(r["back"] - r["t1"] for r in got),
            "per_job": (parallel * wall - sum(compute)) / len(got),
            "nice": sorted({r["nice"] for r in got}), "omp": sorted({r["omp"] for r in got}),
            "per_job_all": (parallel * (init + wall + shutdown) - sum(compute)) / len(got), "n": len(got)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=24, help="tiny jobs per backend and round")
    parser.add_argument("--parallel", type=int, default=2, help="pool workers / local Ray CPUs")
    parser.add_argument("--episodes", type=int, default=20, help="training episodes per job")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    ray = import_ray()
    per_column = -(-args.jobs // 2)
    jobs = make_jobs(["IV"], "fast", per_column, False, 10, "cpu", columns=["2", "4"], rows=[args.episodes])
    jobs = jobs[:args.jobs]
    rows = []
    for i in range(args.rounds):
        for backend in ("multiprocessing", "ray"):
            r = run(backend, jobs, args.parallel)
            r["round"] = i + 1
            rows.append(r)
            print(f"round {i + 1} {backend:>15}: wall {r['wall']:.2f} s for {r['n']} jobs of {r['compute_mean']:.2f} s, "
                  f"(first per worker {r['first_job']:.2f} s, later {r['later_jobs']:.2f} s), "
                  f"init {r['init']:.2f} s, first job after {r['first_start']:.2f} s, gap {1e3 * r['gap_median']:.1f} ms, "
                  f"result back {1e3 * r['back_median']:.1f} ms, all overhead {1e3 * r['per_job']:.0f} ms/job",
                  flush=True)
    command = ".venv/bin/python bench/ray_overhead.py" + "".join(
        f" --{k} {v}" for k, v in (("jobs", args.jobs), ("parallel", args.parallel), ("episodes", args.episodes),
                                   ("rounds", args.rounds)))
    lines = ["# reproduce on Ray: the overhead per job", "",
             f"Command: `{command}`  ",
             fragment.machine(f"Ray {ray.__version__}", f"{args.parallel} workers / CPUs"), "",
             f"{args.jobs} tiny jobs (Table IV, columns 2 and 4, preset fast, {args.episodes} training and 10 test "
             "episodes each: overhead dominates) through reproduce's two job runners, alternating: `run_locally` "
             f"(`--backend multiprocessing`, a pool of {args.parallel} spawned workers) and `run_on_ray` (`--backend "
             f"ray`, tasks of one CPU on a local Ray of {args.parallel} CPUs). Compute is each job's time inside its "
             "worker; a worker's first job carries torch's first-use costs, so it is shown apart from the worker's "
             "later jobs. *First job after*: from the runner's call to the first job's start (worker processes, "
             "imports). *Gap*: the median time a worker leaves between two of its jobs. *Result back*: the median "
             "time from a job's end to its result in the driver. *Overhead per job*: "
             f"({args.parallel} x wall - the jobs' compute) / jobs, the run's tail (a worker idle while the other "
             "ends) included; *with start and stop*: the same with Ray's `ray.init` (a local head: GCS, raylet, "
             "workers started ahead) and `ray.shutdown` in the wall, which a reproduce run pays once.", "",
             "| round | backend | ray.init (s) | ray.shutdown (s) | first job after (s) | wall (s) | compute: a "
             "worker's first job (s) | later jobs (s) | gap (ms) | result back (ms) | overhead per job (ms) "
             "| with start and stop (ms) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        on_ray = r["backend"] == "ray"
        lines.append(f"| {r['round']} | {r['backend']} | "
                     + (f"{r['init']:.2f} | {r['shutdown']:.2f}" if on_ray else "- | -")
                     + f" | {r['first_start']:.2f} | {r['wall']:.2f} | {r['first_job']:.2f} | {r['later_jobs']:.3f} "
                     f"| {1e3 * r['gap_median']:.1f} | {1e3 * r['back_median']:.1f} | {1e3 * r['per_job']:.0f} | "
                     + (f"{1e3 * r['per_job_all']:.0f} |" if on_ray else "- |"))
    mp_rows = [r for r in rows if r["backend"] != "ray"]
    ray_rows = [r for r in rows if r["backend"] == "ray"]

    def mean(key, rs):
        return statistics.mean(r[key] for r in rs)
    start = statistics.mean(r["init"] + r["shutdown"] for r in ray_rows)
    whole_ray = statistics.mean(r["init"] + r["wall"] + r["shutdown"] for r in ray_rows)
    lines += ["", f"In short (means of the {args.rounds} rounds): Ray's start and shutdown cost {start:.1f} s once per "
              f"run. Then a worker leaves {1e3 * mean('gap_median', ray_rows):.1f} ms between two jobs on Ray against "
              f"{1e3 * mean('gap_median', mp_rows):.1f} ms in the pool, and a result is back in "
              f"{1e3 * mean('back_median', ray_rows):.1f} ms against {1e3 * mean('back_median', mp_rows):.1f} ms. "
              f"All in, the {args.jobs} jobs took {whole_ray:.1f} s on Ray, its start and shutdown included, and "
              f"{mean('wall', mp_rows):.1f} s in the pool: {1e3 * mean('per_job_all', ray_rows):.0f} against "
              f"{1e3 * mean('per_job', mp_rows):.0f} ms of overhead per job.", "",
              "The workers are not quite alike: in the pool they run at this script's niceness "
              f"({', '.join(map(str, sorted({n for r in mp_rows for n in r['nice']})))}) with OMP_NUM_THREADS "
              f"{', '.join(sorted({o for r in mp_rows for o in r['omp']}))}; Ray runs its workers at niceness "
              f"{', '.join(map(str, sorted({n for r in ray_rows for n in r['nice']})))} (its worker_niceness, +15, "
              "capped at 19) with OMP_NUM_THREADS "
              f"{', '.join(sorted({o for r in ray_rows for o in r['omp']}))}. A worker's later jobs computed in "
              f"{mean('later_jobs', ray_rows):.3f} s on Ray and {mean('later_jobs', mp_rows):.3f} s in the pool "
              "(means of the rounds); what makes the difference (these settings, the machine's other load) was "
              "not measured.", ""]
    fragment.write("ray_overhead.md", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
