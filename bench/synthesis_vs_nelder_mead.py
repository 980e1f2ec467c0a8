"""Benchmark: the default synthesis against a plain Nelder-Mead from the LQR start.

Run: `python bench/synthesis_vs_nelder_mead.py [NAME ...]` (default: every shipped synthesis
problem of :data:`PROBLEMS`).  For each problem: the default ``delaysyn.synthesise`` (its
certified gamma, ||K||_2, time), and ``scipy.optimize.minimize(method="Nelder-Mead",
options={"maxfev": 80})`` on Theorem 1's certified gamma (an uncertified gain counts as +inf)
from the LQR gain of the delay-free plant (:func:`delaysyn.synthesis_lqr.lqr_gain`; with point
delays the delay-aware one, :func:`delaysyn.synthesis_lqr.delay_aware_gain`), at the basis
degree of the default's result (the degree its refinement reached).  Writes
bench/results/synthesis_vs_nelder_mead.json (quoted in docs/benchmarks.md).  BLAS on one thread.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: The shipped problems with an input (p >= 1) and an L2 gain to minimise.
PROBLEMS = (
    "example_4_2", "example_4_2_no_feedthrough", "constant_delay", "three_state_two_input",
    "jumps", "population", "wind_tunnel", "input_delay_gain", "input_delay_double_integrator",
)  # fmt: skip
#: Nelder-Mead's budget of Theorem 1 analyses.
MAXFEV = 80


def nelder_mead(pb) -> dict:
    """Nelder-Mead on the certified gamma from the LQR start (80 analyses at most)."""
    from scipy.optimize import minimize

    from delaysyn.analysis import analyse
    from delaysyn.decomposition import decompose
    from delaysyn.synthesis_lqr import delay_aware_gain, lqr_gain

    K0 = lqr_gain(pb, 0.5 * (pb.r1 + pb.r2))
    if pb.has_points:  # (the default's start there: an input delay may need a slower LQR gain)
        K0 = delay_aware_gain(pb, pb.r1, pb.r2)
    if K0 is None:
        return {"gamma": None, "note": "no LQR gain"}
    dec = decompose(pb, pb.r1, pb.r2)
    best = {"gamma": np.inf, "K": K0}

    def f(x: np.ndarray) -> float:
        res = analyse(pb, K=x.reshape(K0.shape), decomposition=dec, conservatism=False)
        g = res.gamma if res.certified and res.gamma is not None else np.inf
        if g < best["gamma"]:
            best.update(gamma=g, K=x.reshape(K0.shape).copy())
        return g

    t0 = time.perf_counter()
    minimize(f, K0.ravel(), method="Nelder-Mead", options={"maxfev": MAXFEV})
    g = best["gamma"]
    return {
        "gamma": g if np.isfinite(g) else None,
        "K": best["K"].tolist(),
        "norm_K": float(np.linalg.norm(best["K"], 2)),
        "time_s": time.perf_counter() - t0,
    }


def default(pb) -> dict:
    from delaysyn.synthesis import synthesise

    t0 = time.perf_counter()
    res = synthesise(pb)
    return {
        "status": str(res.status),
        "gamma": res.gamma,
        "K": None if res.K is None else res.K.tolist(),
        "norm_K": None if res.K is None else float(np.linalg.norm(res.K, 2)),
        "degree": (res.final.basis or {}).get("degree") if res.final is not None else None,
        "start": res.start.get("source"),
        "partial": res.partial,
        "warnings": res.warnings,
        "time_s": time.perf_counter() - t0,
    }


def main(names: list[str]) -> None:
    import delaysyn
    from delaysyn.refine import with_degree

    out: dict = {
        "command": "python bench/synthesis_vs_nelder_mead.py " + " ".join(names),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
        "problems": {},
    }
    path = ROOT / "bench" / "results" / "synthesis_vs_nelder_mead.json"
    if path.exists():  # (a run on some problems adds to the others' rows)
        out["problems"] = json.loads(path.read_text()).get("problems", {})
    for name in names:
        pb = delaysyn.load_problem(ROOT / "problems" / f"{name}.yaml")
        first = default(pb)
        row = {"default": first, "nelder_mead": nelder_mead(with_degree(pb, first["degree"] or 0))}
        out["problems"][name] = row
        said = {k: {x: v.get(x) for x in ("gamma", "norm_K", "time_s")} for k, v in row.items()}
        print(name, json.dumps(said), flush=True)
        path.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:] or list(PROBLEMS))
