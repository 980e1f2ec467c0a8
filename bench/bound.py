"""Benchmark: `delaysyn bound` on Example 4.1 over the eight Table 1-2 intervals, and the search budget.

For every interval: the constant-delay bound (max H-inf over 11 constant delays), the
time-varying lower bound with the default settings (h = 0.02, checked at h = 0.01; the
horizon from the slowest mode, at most 200; budget 16), the gamma Theorem 1 certifies
(delaysyn.analyse, K = 0) and the time per bound.  Then how the bound improves with the
budget (budgets 1, 4, 16, 48 on [0.98, 1.25]), and the instability proof on
problems/switching_unstable.yaml for the same budgets (h = 0.005, horizon 20), and the
time-varying bound on problems/switching_gain.yaml (h = 0.005, default budget).

Run: `python bench/bound.py`.  Writes bench/results/bound.json, quoted in docs/benchmarks.md.
One run, this machine; BLAS is pinned to one thread as in bench/analyse.py.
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
INTERVALS = [
    (0.98, 1.25),
    (1.00, 1.23),
    (1.02, 1.21),
    (1.04, 1.19),
    (0.80, 1.07),
    (1.00, 1.27),
    (1.20, 1.47),
    (1.32, 1.59),
]
BUDGET_INTERVAL = (0.98, 1.25)
BUDGETS = (1, 4, 16, 48)


def table_row(pb, r1: float, r2: float) -> dict:
    import delaysyn
    from delaysyn.tvbound import tv_bound

    res = delaysyn.analyse(pb, r1=r1, r2=r2)
    t0 = time.perf_counter()
    b = tv_bound(pb, r1, r2)
    wall = time.perf_counter() - t0
    tv = b.time_varying
    return {
        "r1": r1,
        "r2": r2,
        "constant_bound": b.constant["value"],
        "constant_at_r": b.constant["at_r"],
        "tv_lower": b.lower,
        "source": b.source,
        "tv_value": tv["value"],
        "tv_value_h": tv["value_h"],
        "tv_value_h2": tv["value_h2"],
        "constant_same_horizon": tv["constant_same_horizon"],
        "over_constant": tv["over_constant"],
        "constant_first_order": tv["constant_first_order"],
        "worst_signal": tv["schedule"]["kind"],
        "max_monodromy_radius": (b.instability or {}).get("rho_h"),
        "horizon": b.settings["horizon"],
        "gamma": res.gamma,
        "ratio": res.gamma / b.lower if res.gamma else None,
        "bound_s": wall,
        "bound_timing": b.timing,
    }


def budget_curve(pb) -> list[dict]:
    """The bound on BUDGET_INTERVAL for each budget: value, what switching adds, time."""
    from delaysyn.tvbound import SearchSettings, tv_bound

    r1, r2 = BUDGET_INTERVAL
    rows = []
    for budget in BUDGETS:
        t0 = time.perf_counter()
        b = tv_bound(pb, r1, r2, settings=SearchSettings(budget=budget))
        tv = b.time_varying
        rows.append(
            {
                "budget": budget,
                "evaluated": len(b.search["best"]),
                "lower": b.lower,
                "tv_value": tv["value"],
                "tv_value_h": tv["value_h"],
                "constant_same_horizon": tv["constant_same_horizon"],
                "over_constant": tv["over_constant"],
                "worst_signal": tv["schedule"]["kind"],
                "max_monodromy_radius": (b.instability or {}).get("rho_h"),
                "horizon": b.settings["horizon"],
                "total_s": time.perf_counter() - t0,
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def instability() -> list[dict]:
    """The instability proof on problems/switching_unstable.yaml for each budget (horizon 20)."""
    import delaysyn
    from delaysyn.tvbound import SearchSettings, tv_bound

    pb = delaysyn.load_problem(ROOT / "problems" / "switching_unstable.yaml")
    rows = []
    for budget in BUDGETS:
        t0 = time.perf_counter()
        b = tv_bound(pb, h=0.005, horizon=20.0, settings=SearchSettings(budget=budget))
        inst = b.instability or {}
        rows.append(
            {
                "budget": budget,
                "max_constant_abscissa": b.constant["max_abscissa"],
                "proven": bool(inst.get("proven")),
                "rho_h": inst.get("rho_h"),
                "rho_h2": inst.get("rho_h2"),
                "period": (inst.get("schedule") or {}).get("period"),
                "growth_rate": inst.get("growth_rate"),
                "h": b.settings["h"],
                "total_s": time.perf_counter() - t0,
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def switching_gain() -> dict:
    """problems/switching_gain.yaml, default budget, h = 0.005: a switching r(t) beats every constant."""
    import delaysyn
    from delaysyn.tvbound import tv_bound

    pb = delaysyn.load_problem(ROOT / "problems" / "switching_gain.yaml")
    t0 = time.perf_counter()
    b = tv_bound(pb, h=0.005)
    tv = b.time_varying
    return {
        "problem": "switching_gain",
        "constant_bound": b.constant["value"],
        "lower": b.lower,
        "source": b.source,
        "tv_value_h": tv["value_h"],
        "tv_value_h2": tv["value_h2"],
        "constant_same_horizon": tv["constant_same_horizon"],
        "worst_signal": tv["schedule"]["kind"],
        "switches": tv["schedule"]["switch_count"],
        "max_monodromy_radius": (b.instability or {}).get("rho_h"),
        "horizon": b.settings["horizon"],
        "total_s": time.perf_counter() - t0,
    }


def main() -> None:
    import delaysyn

    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    rows = []
    for r1, r2 in INTERVALS:
        rows.append(table_row(pb, r1, r2))
        print(json.dumps(rows[-1]), flush=True)
    out = {
        "problem": "example_4_1 (K = 0), default settings of delaysyn bound",
        "table": rows,
        "budget_curve": budget_curve(pb),
        "instability": instability(),
        "switching_gain": switching_gain(),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
    }
    dest = ROOT / "bench" / "results"
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "bound.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
