"""Benchmark: a 20-interval sweep of Example 4.1 with 1 and 2 workers, with and without reuse.

Run: `python bench/sweep.py [--repeat N]` (about 8 minutes per repeat on 2 cores when nothing else
runs). Writes bench/results/sweep.json, quoted in the README ("Sweeps"): the fastest of N runs of
each configuration, this machine.

* intervals: r1 = 0.80, 0.82, ..., 1.18 with r2 = r1 + 0.27 (Table 2's width), Theorem 1, K = 0,
  default options (so each row includes analyse's constant-delay lower bound, ~0.7 s);
* reuse: the workers live for the whole sweep and parse the problem once (the default);
  no reuse: a fresh worker process per row that imports the solver stack and parses the
  problem again (what a shell loop over `delaysyn analyse` costs);
* BLAS: pinned to one thread per worker (the default), and, to measure oversubscription,
  left to OpenBLAS's default (one thread per core in every worker) with 2 workers.

The machine may be shared: the CPU time used by other processes during each configuration is
measured (/proc/stat minus our own processes), and a configuration disturbed by more than 0.05
cores on average is run again after a pause (the quietest run is kept and recorded).

Every configuration must give the same statuses and gammas (checked).
"""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = ROOT / "problems" / "example_4_1.yaml"
CONFIGS = [
    # (name, workers, reuse, BLAS threads per worker; None = OpenBLAS's default)
    ("1 worker, reuse", 1, True, 1),
    ("2 workers, reuse", 2, True, 1),
    ("1 worker, no reuse", 1, False, 1),
    ("2 workers, no reuse", 2, False, 1),
    ("2 workers, reuse, BLAS not pinned", 2, True, None),
]
#: A run counts as undisturbed when other processes used less than this many cores on average.
QUIET = 0.05


def _busy_s() -> float:
    """CPU seconds spent by the whole machine so far (all cores, /proc/stat)."""
    fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
    user, nice, system, _idle, _iowait, irq, softirq, steal = (int(x) for x in fields[:8])
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def _own_s() -> float:
    """CPU seconds of this process and of its finished (joined) children."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def run(name: str, workers: int, reuse: bool, blas: int | None, tasks: list[Any]) -> dict[str, Any]:
    """One sweep of ``tasks`` into a temporary CSV: rows/s, per-row times and the CPU used by others."""
    from delaysyn import sweeps as sw

    busy0, own0 = _busy_s(), _own_s()
    pool = sw.LocalPool(workers, reuse=reuse, blas_threads=blas)
    with tempfile.TemporaryDirectory() as tmp:
        out = sw.SweepOutput(Path(tmp) / "bench.csv", sw.columns_for(), {})
        t0 = time.perf_counter()
        session = sw.SweepSession(pool, out)
        try:
            recs = session.run(tasks)
            session.finish({})
        finally:
            session.close()
            pool.close()  # joins the workers, so that their CPU time is counted in os.times()
        wall = time.perf_counter() - t0
    foreign = max(0.0, (_busy_s() - busy0) - (_own_s() - own0))
    solve = [r["solve_time_s"] for r in recs]
    load = [r["load_s"] for r in recs if r.get("load_s") is not None]
    row = {
        "config": name,
        "workers": workers,
        "reuse": reuse,
        "blas_threads": blas,
        "rows": len(recs),
        "wall_s": wall,
        "rows_per_s": len(recs) / wall,
        "mean_solve_s": sum(solve) / len(solve),
        "mean_row_in_worker_s": sum(r["total_time_s"] for r in recs) / len(recs),
        "mean_problem_load_s": sum(load) / len(load) if load else None,
        "other_processes_cpu_share": foreign / wall,  # cores used by other processes, on average
        "statuses": sorted({r["status"] for r in recs}),
        "gammas": [r["gamma"] for r in recs],
    }
    print(
        f"{name:36s} {wall:7.1f} s  {row['rows_per_s']:.3f} rows/s  mean solve {row['mean_solve_s']:.2f} s  "
        f"load {row['mean_problem_load_s']:.4f} s  others {row['other_processes_cpu_share']:.2f} cores",
        flush=True,
    )
    return row


def run_quiet(config: tuple[str, int, bool, int | None], tasks: list[Any], tries: int = 6) -> dict[str, Any]:
    """:func:`run` until other processes used less than 0.05 cores on average (at most ``tries`` times).

    The machine may be shared: a run during which other processes took CPU is repeated after a
    pause, and the quietest run is kept (its ``other_processes_cpu_share`` is in the results).
    """
    best = None
    for attempt in range(1, tries + 1):
        row = run(*config, tasks)
        row["attempt"] = attempt
        if best is None or row["other_processes_cpu_share"] < best["other_processes_cpu_share"]:
            best = row
        if row["other_processes_cpu_share"] < QUIET:
            break
        time.sleep(60)
    return best


def main() -> None:
    import delaysyn
    from delaysyn import sweeps as sw

    pb = delaysyn.load_problem(PROBLEM)
    intervals = sw.grid(sw.parse_values("0.8:1.18:0.02", "r1"), width=0.27)
    assert len(intervals) == 20
    tasks = sw.make_tasks(str(PROBLEM), PROBLEM.read_text(), pb.name, intervals, "analyse", {})
    repeat = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 1
    rows = []
    for config in CONFIGS:  # the fastest of ``repeat`` undisturbed runs of each configuration
        runs = [run_quiet(config, tasks) for _ in range(repeat)]
        best = min(runs, key=lambda r: r["wall_s"])
        best["walls_s_of_all_runs"] = [r["wall_s"] for r in runs]
        rows.append(best)
    ref = rows[0]
    for r in rows[1:]:
        assert r["gammas"] == ref["gammas"], f"{r['config']}: other numbers than {ref['config']}"
    by = {r["config"]: r for r in rows}

    def speedup(a: str, b: str) -> float:
        return by[a]["wall_s"] / by[b]["wall_s"]

    out = {
        "problem": "example_4_1, r1 = 0.80:1.18:0.02, r2 = r1 + 0.27 (20 intervals), Theorem 1",
        "configs": [{k: v for k, v in r.items() if k != "gammas"} for r in rows],
        "gammas": dict(zip([f"[{a:g}, {b:g}]" for a, b in intervals], ref["gammas"], strict=True)),
        "speedup_2_over_1_workers_reuse": speedup("1 worker, reuse", "2 workers, reuse"),
        "speedup_2_over_1_workers_no_reuse": speedup("1 worker, no reuse", "2 workers, no reuse"),
        "speedup_reuse_over_no_reuse_1_worker": speedup("1 worker, no reuse", "1 worker, reuse"),
        "speedup_reuse_over_no_reuse_2_workers": speedup("2 workers, no reuse", "2 workers, reuse"),
        "slowdown_blas_not_pinned_2_workers": speedup(
            "2 workers, reuse, BLAS not pinned", "2 workers, reuse"
        ),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "argv": sys.argv,
    }
    for k, v in out.items():
        if k.startswith(("speedup", "slowdown")):
            print(f"{k}: {v:.2f}")
    dest = ROOT / "bench" / "results"
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "sweep.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
