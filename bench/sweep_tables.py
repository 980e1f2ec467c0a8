"""Benchmark: `delaysyn sweep` of the paper's Tables 1-2 with 2 workers and the lower bound on.

Run: `python bench/sweep_tables.py [--repeat 3]`.  Writes bench/results/sweep_tables.json, quoted
in docs/benchmarks.md ("Sweeps").  The wall time of the whole command, as a user runs it (process
start, imports, workers, eight analyses each with its constant-delay lower bound, the CSV and
JSON), the fastest of ``--repeat`` runs, this machine; the load average beside it.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from cases import TABLE_INTERVALS  # noqa: E402


def one_run(workers: int) -> tuple[float, list[dict]]:
    """Wall time of one sweep of Tables 1-2, and its rows."""
    intervals = ";".join(f"{a:g},{b:g}" for a, b in TABLE_INTERVALS)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "tables.csv"
        exe = Path(sys.executable).with_name("delaysyn")  # the console script of this environment
        cmd = [str(exe), "sweep", str(ROOT / "problems" / "example_4_1.yaml"),
               "--intervals", intervals, "--workers", str(workers), "-o", str(out)]  # fmt: skip
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        wall = time.perf_counter() - t
        with out.open() as fh:
            rows = list(csv.DictReader(fh))
    return wall, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    runs = []
    rows: list[dict] = []
    for _ in range(args.repeat):
        load = os.getloadavg()[0]
        wall, rows = one_run(args.workers)
        runs.append({"wall_s": wall, "load_average_before": load})
        print(f"{wall:.2f} s (load {load:.2f})", flush=True)
    best = min(runs, key=lambda r: r["wall_s"])
    doc = {
        "what": "delaysyn sweep of Tables 1-2 (8 intervals), lower bound on, the fastest run",
        "command": f"python bench/sweep_tables.py --repeat {args.repeat} --workers {args.workers}",
        "date": datetime.date.today().isoformat(),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "workers": args.workers,
        "wall_s": best["wall_s"],
        "runs": runs,
        "rows": [{k: r.get(k) for k in ("r1", "r2", "status", "gamma", "gamma_lower")} for r in rows],
    }
    (ROOT / "bench" / "results" / "sweep_tables.json").write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
