"""Benchmark: Theorem 1 time against the number of states n and against the basis size kappa.

Run: `make bench-scaling` (or `python bench/scaling.py [--n 2,3,4,6,8] [--clarabel-max-n 4]`).
Writes bench/results/scaling.json and, when matplotlib is installed, docs/scaling.png; the README
quotes both ("Solvers").  One run of each point, this machine, BLAS threads left to OpenBLAS
(delaysyn.ipm pins one thread itself below ~2e7 coefficient entries, and uses both cores above).

* n: random systems (seeded) with Example 4.1's kernel family: A2(tau) and C2(tau) are random
  combinations of 1, exp(cos 5 tau), exp(sin 5 tau) and ln(2 - tau); A1 stable, delay [0.1, 0.3].
* kappa: Example 4.1 on [0.98, 1.25] with `basis.degree` 0..4 (Legendre terms added to f).
* Solvers: the default path (AUTO: delaysyn.ipm, Clarabel if not accepted) for every point;
  Clarabel (through cvxpy) up to --clarabel-max-n states with a --clarabel-limit time limit
  (its time grows like (LMI size)^6: measured 5 s at size 47).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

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


def point(pb, solver: str, limit: float | None) -> dict:
    import delaysyn

    t = time.perf_counter()
    try:
        res = delaysyn.analyse(pb, solver=solver, conservatism=False, time_limit=limit)
    except MemoryError:
        return {"solver": solver, "status": "out_of_memory", "time_s": time.perf_counter() - t}
    return {
        "solver": solver,
        "status": res.status,
        "gamma": res.gamma,
        "time_s": time.perf_counter() - t,
        "solver_time_s": res.solver.get("solver_time"),
        "used": res.solver.get("name"),
        "iterations": res.solver.get("iterations"),
        "n_vars": res.sdp["n_vars"],
        "lmi_35": res.sdp["lmi_sizes"].get("(35)"),
        "build_s": res.timing.get("build"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="2,3,4,6,8")
    ap.add_argument("--degrees", default="0,1,2,3,4")
    ap.add_argument("--clarabel-max-n", type=int, default=4)
    ap.add_argument("--clarabel-limit", type=float, default=300.0)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "scaling.json"))
    ap.add_argument("--plot-only", action="store_true", help="redraw docs/scaling.png from --out")
    args = ap.parse_args()
    if args.plot_only:
        plot(json.loads(Path(args.out).read_text())["rows"])
        return
    import delaysyn
    from delaysyn.problem import load_problem_text

    # warm-up (imports)
    ex41 = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    delaysyn.analyse(ex41, solver="IPM", conservatism=False)

    rows = []
    for n in [int(v) for v in args.n.split(",")]:
        pb = load_problem_text(random_problem_yaml(n), file=f"random_n{n}.yaml")
        solvers = ["AUTO"] + (["CLARABEL"] if n <= args.clarabel_max_n else [])
        for s in solvers:
            row = {"axis": "n", "n": n, **point(pb, s, args.clarabel_limit if s == "CLARABEL" else None)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    text = (ROOT / "problems" / "example_4_1.yaml").read_text()
    for deg in [int(v) for v in args.degrees.split(",")]:
        pb = load_problem_text(text + f"\nbasis: {{degree: {deg}}}\n", file=f"example_4_1_degree{deg}.yaml")
        from delaysyn.decomposition import decompose

        dec = decompose(pb, pb.r1, pb.r2)
        kappa = dec.near.d + dec.far.d
        for s in ("AUTO", "CLARABEL"):
            row = {"axis": "kappa", "degree": deg, "kappa": kappa, **point(pb, s, args.clarabel_limit)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    doc = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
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
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for ax, axis, key, label in (
        (axes[0], "n", "n", "states n"),
        (axes[1], "kappa", "kappa", "basis size kappa"),
    ):
        for solver, style in (("AUTO", "o-"), ("CLARABEL", "s--")):
            pts = [
                (r[key], r["time_s"])
                for r in rows
                if r["axis"] == axis
                and r["solver"] == solver
                and r["status"] in ("certified", "infeasible", "unverified")
            ]
            if pts:
                x, y = zip(*pts, strict=True)
                ax.semilogy(
                    x, y, style, label="default (delaysyn.ipm)" if solver == "AUTO" else "cvxpy + Clarabel"
                )
        ax.set_xlabel(label)
        ax.set_ylabel("Theorem 1 time [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "scaling.png", dpi=120)


if __name__ == "__main__":
    main()
