"""Benchmark: what the proof in ball arithmetic costs against the analysis it proves, and `check` alone.

Run: `python bench/proof_cost.py [--reps 3]` (bench/results/proof_cost.json, quoted in
docs/benchmarks.md, "The proof's cost").

For Example 4.1 on the paper's intervals (degree 0) and at degree 3, median of ``--reps``: the wall
time of ``delaysyn.analyse(..., refine="off")``, its ``timing.proof`` (the enclosures, the checker's
conditions and their definiteness, the residual inequality) and the wall time of ``delaysyn check``
on the saved certificate (a fresh process: imports included); and the default analysis
(refinement on) with and without the proof (``proof=False``), whose difference is the proof's share
over every degree it tries. One thread for BLAS.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import delaysyn  # noqa: E402

CASES = [
    ("[0.98, 1.25], degree 0", 0.98, 1.25, 0),
    ("[1.32, 1.59], degree 0", 1.32, 1.59, 0),
    ("[0.98, 1.25], degree 3", 0.98, 1.25, 3),
]


def _proof_time(res) -> float:
    """The proof's seconds over every degree the analysis ran (the refinement's rows carry none)."""
    return float(res.timing.proof or 0.0)


def case(label: str, r1, r2, degree: int, reps: int) -> dict:
    from delaysyn.refine import with_degree

    pb = with_degree(delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml"), degree)
    walls, proofs, checks = [], [], []
    for _ in range(reps):
        t = time.perf_counter()
        res = delaysyn.analyse(pb, r1, r2, refine="off")
        walls.append(time.perf_counter() - t)
        proofs.append(_proof_time(res))
        with tempfile.TemporaryDirectory() as tmp:
            cert = Path(tmp) / "c.npz"
            cert.write_bytes(res.certificate_bytes())
            t = time.perf_counter()
            out = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "delaysyn.cli",
                    "check",
                    str(ROOT / "problems" / "example_4_1.yaml"),
                    str(cert),
                ],
                capture_output=True,
                text=True,
            )
            checks.append(time.perf_counter() - t)
            assert out.returncode == 0, out.stdout + out.stderr
    wall, proof = statistics.median(walls), statistics.median(proofs)
    return {
        "case": label,
        "status": str(res.status),
        "gamma": res.gamma,
        "degree": res.basis.get("degree"),
        "analyse_s": wall,
        "proof_s": proof,
        "proof_share": proof / wall,
        "check_s": statistics.median(checks),
    }


def _default(reps: int) -> dict:
    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    on, off = [], []
    for _ in range(reps):
        for proof, into in ((True, on), (False, off)):
            t = time.perf_counter()
            res = delaysyn.analyse(pb, proof=proof)
            into.append(time.perf_counter() - t)
            if proof:
                final = res
    w, wo = statistics.median(on), statistics.median(off)
    return {
        "with_s": w,
        "without_s": wo,
        "share": (w - wo) / w,
        "gamma": final.gamma,
        "degree": final.basis.get("degree"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    rows = [case(*c, args.reps) for c in CASES]
    default = _default(args.reps)
    for r in rows:
        print(
            f"{r['case']:34s} {r['status']:10s} gamma {r['gamma']:.7g} (degree {r['degree']}): analyse "
            f"{r['analyse_s']:.2f} s, the proof {r['proof_s']:.2f} s ({100 * r['proof_share']:.0f}%); "
            f"check {r['check_s']:.2f} s"
        )
    print(
        f"default analyse: {default['with_s']:.2f} s with the proof, {default['without_s']:.2f} s without "
        f"({100 * default['share']:.0f}%), gamma {default['gamma']:.7g} at degree {default['degree']}"
    )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out = {
        "python": platform.python_version(),
        "load": load,
        "reps": args.reps,
        "rows": rows,
        "default": default,
    }
    (ROOT / "bench" / "results" / "proof_cost.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
