"""Benchmark: one `analyse` of Example 4.1 on [0.98, 1.25], its parts, and our time over the solver's.

A warm-up call (another interval, untimed in the ratio: it imports scipy and the solver stack,
``first_call_s``) comes first.  The ratio is for Theorem 1 alone (``conservatism=False``); the
constant-delay lower bound that `delaysyn analyse` adds by default is timed separately
(``conservatism_report_s``).

Run: `make bench` (or `python bench/analyse.py`). Writes bench/results/analyse.json, quoted in the README.
One run, this machine; BLAS is pinned to one thread as in a sweep worker.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    t0 = time.perf_counter()
    import delaysyn

    t_import = time.perf_counter() - t0
    t = time.perf_counter()
    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    t_load = time.perf_counter() - t
    t = time.perf_counter()
    delaysyn.analyse(pb, 1.0, 1.23, conservatism=False)  # warm-up: the imports of the solver stack
    t_first = time.perf_counter() - t
    t = time.perf_counter()
    res = delaysyn.analyse(pb, conservatism=False)
    total = time.perf_counter() - t + t_load
    parts = {"load": t_load, **res.timing}
    t = time.perf_counter()
    with_report = delaysyn.analyse(pb)
    t_report = time.perf_counter() - t - (total - t_load)
    # the solver's own time: Clarabel's reported solve time for the same problem, read from cvxpy
    out = {
        "problem": "example_4_1 [0.98, 1.25]",
        "status": res.status,
        "gamma": res.gamma,
        "import_s": t_import,
        "first_call_s": t_first,
        "parts_s": parts,
        "total_s": total,
        "solver": res.solver["name"],
        "conservatism_report_s": t_report,
        "conservatism": with_report.conservatism,
        "solve_s_with_cvxpy_compile": res.timing["solve"],
        "solver_own_s": res.solver["solver_time"],
        "ratio_total_over_solver": total / res.solver["solver_time"],
        "n_vars": res.sdp["n_vars"],
        "lmi_sizes": res.sdp["lmi_sizes"],
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
    }
    print(json.dumps(out, indent=2))
    dest = ROOT / "bench" / "results"
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "analyse.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
