"""Benchmark: Theorem 1 against the number of states n, every solver in one run, and the IPM's phases.

Run: `make bench-scaling` (or `python bench/scaling.py [--n 2,3,4,6,8,10] [--solvers IPM,QICS,...]`).
Writes bench/results/scaling.json and, when matplotlib is installed, docs/scaling.png;
docs/benchmarks.md quotes both.  One run of each point, this machine, both cores for BLAS.

* The family: random systems (seeded) with Example 4.1's kernel family: A2(tau) and C2(tau) are
  random combinations of 1, exp(cos 5 tau), exp(sin 5 tau) and ln(2 - tau); A1 stable, delay
  [0.1, 0.3].  At n states the program has about 27 n^2 unknowns and a (21 n + 3) LMI (35).
* Solvers: delaysyn's IPM and every installed backend (QICS, MOSEK, COPT), each alone
  (``--solver NAME``: no fallback), and cvxpy + Clarabel up to ``--clarabel-max-n`` states, each
  with a ``--limit`` time limit; a licence refusal (COPT's size-limited licence above 2000
  unknowns) is recorded as the status it gives.  Every gamma is certified by delaysyn itself.
* Phases of the IPM run (``delaysyn.ipm.IPMResult.phases``): build (the LMI coefficients),
  setup (their structure), Schur complement, factorisation, dense fallback, dual bounds, the
  rest of the iterations, the certificate; and the conservatism lower bound, from a second
  `analyse` with it on.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FAMILY = ["1", "exp(cos(5*tau))", "exp(sin(5*tau))", "ln(2 - tau)"]


def random_problem_yaml(n: int, seed: int = 0) -> str:
    """A random stable n-state system with Example 4.1's kernel family (YAML text)."""
    rng = np.random.default_rng(seed)
    A1 = -np.eye(n) + 0.3 * rng.standard_normal((n, n)) / np.sqrt(n)
    A1 -= max(0.0, np.linalg.eigvals(A1).real.max() + 0.5) * np.eye(n)

    def kernel(scale: float, rows: int) -> list[list[str]]:
        out = []
        for _ in range(rows):
            row = []
            for _ in range(n):
                w = scale * rng.standard_normal(len(FAMILY)) / len(FAMILY)
                row.append(" + ".join(f"({c:.4f})*{f}" for c, f in zip(w, FAMILY, strict=True)))
            out.append(row)
        return out

    m = 2
    doc = {
        "name": f"random_n{n}",
        "delay": {"r1": 0.1, "r2": 0.3},
        "system": {
            "A1": A1.round(4).tolist(),
            "A2": kernel(0.4 / np.sqrt(n), n),
            "D1": (0.3 * rng.standard_normal((n, 1))).round(4).tolist(),
            "C1": (0.3 * rng.standard_normal((m, n))).round(4).tolist(),
            "C2": kernel(0.2 / np.sqrt(n), m),
            "D2": [[0.1], [0.0]],
        },
        "supply": {"type": "l2_gain"},
    }
    return json.dumps(doc)  # JSON is YAML


class _Phases:
    """Wraps ``delaysyn.ipm.solve_lmi`` and keeps the phases of its last call."""

    def __init__(self) -> None:
        from delaysyn import ipm

        self.ipm, self.fn, self.last = ipm, ipm.solve_lmi, {}

    def __enter__(self) -> _Phases:
        def wrapped(*args: Any, **kwargs: Any) -> Any:
            res = self.fn(*args, **kwargs)
            self.last = {**res.phases, "ipm_total": res.time}
            return res

        self.ipm.solve_lmi = wrapped
        return self

    def __exit__(self, *exc: Any) -> None:
        self.ipm.solve_lmi = self.fn


def point(pb: Any, solver: str, limit: float | None, max_memory: float) -> dict[str, Any]:
    """One `analyse` of ``pb`` with ``solver`` alone, without the lower bound."""
    import delaysyn

    t = time.perf_counter()
    with _Phases() as ph:
        try:
            res = delaysyn.analyse(
                pb, solver=solver, conservatism=False, time_limit=limit, max_memory=max_memory
            )
        except MemoryError:
            return {"solver": solver, "status": "out_of_memory", "time_s": time.perf_counter() - t}
    tried = res.solver.get("tried") or [{}]
    row = {
        "solver": solver,
        "status": str(res.status),
        "gamma": res.gamma,
        "time_s": time.perf_counter() - t,
        "solve_s": res.timing.solve,
        "solver_time_s": res.solver.get("solver_time"),
        "iterations": res.solver.get("iterations"),
        "verdict": tried[0].get("verdict"),
        "message": (tried[0].get("message") or "")[:120],
        "n_vars": res.sdp["n_vars"],
        "lmi_35": res.sdp["lmi_sizes"].get("(35)"),
        "build_s": res.timing.build,
        "certificate_s": res.timing.verify,
    }
    if solver == "IPM":
        row["phases"] = ph.last
    return row


def lower_bound_time(pb: Any, max_memory: float) -> dict[str, Any]:
    """The conservatism lower bound's time and the solve's, from one `analyse` with it on."""
    import delaysyn

    res = delaysyn.analyse(pb, solver="IPM", max_memory=max_memory)
    cons = res.conservatism or {}
    return {
        "lower_bound_s": cons.get("time_s"),
        "gamma_lower": cons.get("gamma_lower"),
        "solve_s": res.timing.solve,
    }


def solvers_available() -> list[str]:
    """IPM and every installed external backend."""
    from delaysyn.solvers.chain import DIRECT

    return ["IPM", *(name for name, backend in DIRECT.items() if backend().available())]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="2,3,4,6,8,10")
    ap.add_argument(
        "--solvers", default=None, help="comma-separated (default: IPM and every installed backend)"
    )
    ap.add_argument("--degrees", default="0,1,2,3,4", help="the kappa axis: Example 4.1 with basis.degree")
    ap.add_argument("--clarabel-max-n", type=int, default=4)
    ap.add_argument("--limit", type=float, default=600.0, help="time limit of each external solve [s]")
    ap.add_argument("--max-memory", type=float, default=20.0, help="GiB (the size guard)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "scaling.json"))
    ap.add_argument("--plot-only", action="store_true", help="redraw docs/scaling.png from --out")
    args = ap.parse_args()
    if args.plot_only:
        plot(json.loads(Path(args.out).read_text())["rows"])
        return
    import delaysyn
    from delaysyn.problem import load_problem_text

    names = args.solvers.upper().split(",") if args.solvers else solvers_available()
    ex41 = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    for name in names:  # warm-up: imports, licence checks
        delaysyn.analyse(ex41, solver=name, conservatism=False)
    rows = []
    for n in [int(v) for v in args.n.split(",") if v]:
        pb = load_problem_text(random_problem_yaml(n), file=f"random_n{n}.yaml")
        for s in [*names, *(["CLARABEL"] if n <= args.clarabel_max_n else [])]:
            row = {"axis": "n", "n": n, **point(pb, s, None if s == "IPM" else args.limit, args.max_memory)}
            if s == "IPM":
                row.update(lower_bound_time(pb, args.max_memory))
            rows.append(row)
            print(json.dumps(row), flush=True)
    text = (ROOT / "problems" / "example_4_1.yaml").read_text()
    for deg in [int(v) for v in args.degrees.split(",") if v]:
        pb = load_problem_text(text + f"\nbasis: {{degree: {deg}}}\n", file=f"example_4_1_degree{deg}.yaml")
        for s in ("IPM", "CLARABEL"):
            row = {"axis": "kappa", "degree": deg, **point(pb, s, args.limit, args.max_memory)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    doc = {
        "what": "Theorem 1 on the scaling family, each solver alone",
        "command": "python bench/scaling.py",
        "date": datetime.date.today().isoformat(),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "load_average_at_end": os.getloadavg()[0],
        "rows": rows,
    }
    Path(args.out).write_text(json.dumps(doc, indent=2) + "\n")
    plot(rows)


def plot(rows: list[dict]) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed: no docs/scaling.png", file=sys.stderr)
        return
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for solver in sorted({r["solver"] for r in rows}):
        pts = [
            (r["n"], r["time_s"])
            for r in rows
            if r.get("axis") == "n" and r["solver"] == solver and r["status"] == "certified"
        ]
        if pts:
            x, y = zip(*pts, strict=True)
            ax.semilogy(
                x, y, "o-" if solver == "IPM" else "s--", label=solver if solver != "IPM" else "delaysyn IPM"
            )
    ax.set_xlabel("states n")
    ax.set_ylabel("Theorem 1, analyse time [s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "scaling.png", dpi=120)


if __name__ == "__main__":
    main()
