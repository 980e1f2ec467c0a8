"""Benchmark: the constant-delay lower bound gamma_lower against a 41-point grid of H-infinity norms.

For Example 4.1 on the eight intervals of Tables 1-2 and for every shipped problem that
certifies a positive L2 gain, `analyse` runs as `delaysyn analyse` does (with the lower
bound), after an untimed warm-up; its SDP solve (``res.timing['solve']``) and the lower
bound's time (``res.conservatism['time_s']``) come from the same call.  The 41-point grid is
``delaysyn.verification.verify(points=41, interval=False)`` (full H-infinity norms, the reference).
Frequency evaluations (``G(j w)`` at one frequency) are counted in a separate, untimed run.

Run: `python bench/lower_bound.py`. Writes bench/results/lower_bound.json, quoted in
docs/benchmarks.md.  One run, this machine; BLAS is pinned to one thread as in a sweep worker.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import datetime  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TABLES = [
    (0.98, 1.25),
    (1.00, 1.23),
    (1.02, 1.21),
    (1.04, 1.19),
    (0.80, 1.07),
    (1.00, 1.27),
    (1.20, 1.47),
    (1.32, 1.59),
]
GRID_POINTS = 41


class _Counter:
    """Wraps ``sigma_max`` and counts the frequencies it is called on."""

    def __init__(self, fn: Any) -> None:
        self.fn, self.count = fn, 0

    def __call__(self, loop: Any, omega: Any) -> Any:
        out = self.fn(loop, omega)
        self.count += len(out)
        return out


def _counted(fn: Any) -> int:
    from delaysyn.verification import hinf

    counter = _Counter(hinf.sigma_max)
    hinf.sigma_max = counter
    try:
        fn()
    finally:
        hinf.sigma_max = counter.fn
    return counter.count


def _case(name: str, pb: Any, r1: float, r2: float) -> dict[str, Any]:
    import delaysyn
    from delaysyn.conservatism import conservatism_report
    from delaysyn.model import check_gain
    from delaysyn.verification import verify

    res = delaysyn.analyse(pb, r1, r2)
    c = res.conservatism
    solve = res.timing["solve"]
    K = check_gain(pb, res.K)
    t = time.perf_counter()
    rep = verify(pb, r1, r2, K, points=GRID_POINTS, interval=False)
    grid_time = time.perf_counter() - t
    grid_value, grid_r = rep.max_hinf
    new_evals = _counted(lambda: conservatism_report(pb, r1, r2, K, res.gamma))
    grid_evals = _counted(lambda: verify(pb, r1, r2, K, points=GRID_POINTS, interval=False))
    return {
        "case": name,
        "r1": r1,
        "r2": r2,
        "gamma": res.gamma,
        "solve_s": solve,
        "grid": {
            "value": grid_value,
            "at_r": grid_r,
            "delays": len(rep.points),  # one when r1 = r2
            "evaluations": grid_evals,
            "time_s": grid_time,
            "share_of_solve": grid_time / solve,
        },
        "new": {
            "value": c["gamma_lower"],
            "at_r": c["at_r"],
            "delays": c["points"],
            "full_delays": c["full_points"],
            "evaluations": new_evals,
            "time_s": c["time_s"],
            "share_of_solve": c["time_s"] / solve,
            "partial": c["partial"],
        },
        "relative_difference": (c["gamma_lower"] - grid_value) / grid_value,
    }


def main() -> None:
    import delaysyn

    ex41 = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    delaysyn.analyse(ex41, 0.9, 1.1)  # warm-up: imports, caches
    cases = [_case(f"example_4_1 [{r1}, {r2}]", ex41, r1, r2) for r1, r2 in TABLES]
    for path in sorted((ROOT / "problems").glob("*.yaml")):
        pb = delaysyn.load_problem(path)
        res = delaysyn.analyse(pb, conservatism=False)
        if path.stem == "example_4_1" or not res.certified or not res.gamma:
            continue  # no lower bound is computed for it
        cases.append(_case(path.stem, pb, pb.r1, pb.r2))
    out = {
        "machine": f"{platform.node()} {platform.machine()} {platform.processor() or ''}".strip(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "date": datetime.date.today().isoformat(),
        "command": "python bench/lower_bound.py",
        "cases": cases,
        "worst_share_of_solve": max(c["new"]["share_of_solve"] for c in cases),
        "largest_relative_difference": max(abs(c["relative_difference"]) for c in cases),
    }
    path = ROOT / "bench" / "results" / "lower_bound.json"
    path.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    for c in cases:
        g, n = c["grid"], c["new"]
        print(
            f"{c['case']:28s} grid {g['value']:.9g} ({g['evaluations']} ev, {g['time_s']:.3f}s)  "
            f"new {n['value']:.9g} ({n['delays']} delays, {n['evaluations']} ev, {n['time_s']:.3f}s, "
            f"{100 * n['share_of_solve']:.1f}% of the {c['solve_s']:.3f}s solve)"
        )
    print("wrote", path)


if __name__ == "__main__":
    main()
