"""Benchmark: delaysyn's IPM and every installed external backend (COPT, MOSEK, QICS) on Tables 1-2.

Run: `python bench/backends.py [--solvers IPM,COPT,QICS]`.  Writes bench/results/backends.json,
quoted in docs/benchmarks.md ("Backends").  One run, this machine, BLAS on one thread, each
backend forced alone (``--solver NAME``: no fallback, but the chain's margin retry), after an
untimed warm-up of each (imports, licence check).  For each backend and interval: the status,
gamma, its relative error against SDPA-GMP (bench/results/reference_gmp.json), the verdict of
every solve (``tried``: an ``unverified`` first row is a point whose certificate failed) and the
wall time of `analyse` without the conservatism report.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cases import ROOT, TABLE_INTERVALS  # noqa: E402


def available() -> list[str]:
    """IPM and every external backend whose package is installed."""
    from delaysyn.solvers.chain import DIRECT

    return ["IPM", *(name for name, backend in DIRECT.items() if backend().available())]


def run(name: str, r1: float, r2: float) -> dict[str, Any]:
    """One `analyse` of Example 4.1 on [r1, r2] with the backend ``name`` alone."""
    import delaysyn

    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    t = time.perf_counter()
    res = delaysyn.analyse(pb, r1, r2, solver=name, conservatism=False)
    tried = [{"verdict": r["verdict"], "message": r.get("message", "")[:100]} for r in res.solver["tried"]]
    return {
        "status": str(res.status), "gamma": res.gamma, "certified": res.status == "certified",
        "time_s": time.perf_counter() - t, "tried": tried,
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solvers", default=None, help="comma-separated (default: every installed backend)")
    args = ap.parse_args()
    names = args.solvers.upper().split(",") if args.solvers else available()
    ref_file = ROOT / "bench" / "results" / "reference_gmp.json"
    cases = json.loads(ref_file.read_text())["cases"] if ref_file.exists() else []
    ref = {c["case"]: c["gamma"] for c in cases}
    for name in names:  # warm-up: imports, the licence check
        run(name, *TABLE_INTERVALS[0])
    rows = []
    for name in names:
        for r1, r2 in TABLE_INTERVALS:
            case = f"4.1 [{r1:g}, {r2:g}]"
            row = {"solver": name, "case": case, **run(name, r1, r2)}
            g, g_ref = row["gamma"], ref.get(case)
            row["rel_error"] = None if g is None or g_ref is None else (g - g_ref) / g_ref
            rows.append(row)
            print(name, case, row["status"], g, row["rel_error"], f"{row['time_s']:.2f} s",
                  [t["verdict"] for t in row["tried"]], flush=True)  # fmt: skip
    out = {
        "what": "Example 4.1, Tables 1-2, Theorem 1 (K = 0), each backend alone",
        "command": "python bench/backends.py",
        "date": datetime.date.today().isoformat(),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}",
        "blas_threads": 1,
        "reference": "bench/results/reference_gmp.json" if ref else None,
        "rows": rows,
    }
    path = ROOT / "bench" / "results" / "backends.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
