"""reproduce's own logic, fast: the jobs a sweep makes, a table with rows the paper has no value
for, and Ray loaded only by ``--backend ray`` (its run is test_ray/, ``make test-ray``)."""

import subprocess
import sys

from gridnav_agent.reproduce import aggregate, make_jobs, paper_tables, render_table


def test_the_tables_jobs_are_every_column_and_seed_at_the_tables_rows():
    jobs = make_jobs(["II"], "paper", None, False, 1000, "cpu")
    t = paper_tables()["II"]
    assert len(jobs) == len(t["columns"]) * int(t["seeds"])
    assert {j.rows for j in jobs} == {tuple(int(r) for r in t["rows"])}
    quick = make_jobs(["II"], "fast", None, True, 200, "cpu")
    assert {j.rows for j in quick} == {(1000, 2000, 5000)} and {j.seed for j in quick} == {0, 1}


def test_columns_and_rows_pick_a_small_sweep():
    jobs = make_jobs(["IV"], "fast", 2, False, 50, "cpu", columns=["2", "random"], rows=[200, 100, 200])
    assert [(j.column, j.seed, j.rows) for j in jobs] == [(2, 0, (100, 200)), (2, 1, (100, 200)),
                                                          ("random", 0, (100, 200)), ("random", 1, (100, 200))]
    assert jobs[0].key == "table_IV-col_2-seed_0"   # the column keeps the table's type: the same key


def test_a_row_the_paper_has_no_value_for_is_shown_with_a_dash():
    def run(seed, acc):
        return {"table": "IV", "column": 2, "seed": seed, "wall_time": 1.0,
                "history": [{"milestone": m, "episodes": m, "accuracy": acc, "path_cost_ratio": 1.0,
                             "collision_rate": 0.0, "timeout_rate": 1 - acc, "wall_time": 1.0} for m in (100, 5000)]}
    results = [run(0, 0.2), run(1, 0.4)]
    text = render_table("IV", aggregate(results), results, markdown=True)
    assert "| 100 | 30.0 ±10.0 (-) | - |" in text
    assert "| 5000 | 30.0 ±10.0 (58.5) ▼ |" in text
    assert "cells whose mean is below the paper: 1" in text


def test_importing_reproduce_loads_no_ray():
    code = "import sys, gridnav_agent.reproduce; print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr


def test_backend_ray_without_ray_says_how_to_get_it(tmp_path):
    code = ("import sys; sys.modules['ray'] = None; sys.argv[0] = 'reproduce'\n"   # Ray cannot be imported
            "from gridnav_agent.reproduce import main; raise SystemExit(main())")
    out = subprocess.run([sys.executable, "-c", code, "--table", "II", "--backend", "ray", "--out",
                          str(tmp_path / "out")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("reproduce: error:") and "requirements-ray.txt" in lines[0], lines
    assert not (tmp_path / "out").exists()   # refused before anything was written


def test_address_without_the_ray_backend_is_refused():
    code = "from gridnav_agent.reproduce import main; raise SystemExit(main())"
    out = subprocess.run([sys.executable, "-c", code, "--address", "auto"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and "--address is the Ray cluster's" in out.stderr
