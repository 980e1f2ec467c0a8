"""High-precision reference gammas: Theorem 1 solved by SDPA-GMP (multiple precision).

An independent computation of the benchmark cases of bench/cases.py: the same
conditions (33)-(35) with the same margin, built by the same builders
(:mod:`delaysyn.lmi.affine`), solved by SDPA with 64-bit-mantissa GMP
arithmetic (``sdpa-multiprecision``), about 30 s a case.  bench/solvers.py
compares every solver's gamma with these.

``sdpa-multiprecision`` installs the same ``sdpap`` module as ``sdpa-python``,
so it lives in a virtual environment of its own: ``make reference`` makes
``.venv-gmp`` and runs this script there.  Writes bench/results/reference_gmp.json.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cases import ROOT, cases  # noqa: E402

PRECISION = 64  # bits of mantissa
EPSILON = 1e-9  # SDPA's epsilonStar / epsilonDash


def theorem1_data(path: Path, r1: float, r2: float, K, margin: float):
    """(c, A, b, block sizes, index of mu) of Theorem 1 in SDPAP's form ``A x - b in S+``."""
    import delaysyn
    from delaysyn.decomposition import decompose
    from delaysyn.lmi import affine
    from delaysyn.lmi import theorem1 as th1
    from delaysyn.lmi.closed_loop import closed_loop
    from delaysyn.lmi.supply import supply_matrices
    from delaysyn.model import check_gain

    pb = delaysyn.load_problem(path)
    cl = closed_loop(pb, decompose(pb, r1, r2))
    K = check_gain(pb, K)
    shapes = {k: ((r, c), s) for k, (r, c, s) in th1.variable_shapes(cl).items()}
    shapes["mu"] = ((), False)
    V, U = affine.variables(shapes)
    J = supply_matrices(pb.supply, pb.m, cl.layout.dim("w"), V["mu"])
    rows, rhs, sizes = [], [], []
    for M, sign in th1.conditions(cl, K, th1.variables_from(V), J).values():
        C = sign * M.coeffs
        k = C.shape[1]
        sizes.append(k)
        rows.append(C[1:].reshape(C.shape[0] - 1, -1).T)
        rhs.append(-(C[0] - margin * np.eye(k)).ravel())
    c = np.zeros(U.count)
    c[U.offsets["mu"]] = 1.0
    return c, np.vstack(rows), np.concatenate(rhs), sizes, U.offsets["mu"]


def main() -> None:
    import sdpap
    from scipy import sparse

    from delaysyn.solvers import DEFAULT_MARGIN

    if not sdpap.sdpacall.sdpacall.get_backend_info().get("gmp"):
        sys.exit("reference_gmp.py needs sdpa-multiprecision (make reference), not sdpa-python")
    out = []
    for label, path, r1, r2, K in cases():
        c, A, b, sizes, imu = theorem1_data(path, r1, r2, K, DEFAULT_MARGIN)
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            x, _, _, _, info = sdpap.solve(
                sparse.csc_matrix(A),
                b,
                c,
                sdpap.SymCone(f=c.size),
                sdpap.SymCone(s=tuple(sizes)),
                {"print": "no", "mpfPrecision": PRECISION, "epsilonStar": EPSILON, "epsilonDash": EPSILON},
            )
        x = np.asarray(x.todense()).ravel() if sparse.issparse(x) else np.ravel(x)
        row = {
            "case": label,
            "gamma": float(np.sqrt(x[imu])),
            "phase": info.get("phasevalue"),
            "primal": info.get("primalObj"),
            "dual": info.get("dualObj"),
            "iterations": info.get("iteration"),
            "time_s": time.perf_counter() - t,
        }
        print(json.dumps(row), flush=True)
        out.append(row)
    doc = {
        "what": f"Theorem 1 (mu = gamma^2 form, margin {DEFAULT_MARGIN:g}) solved by SDPA-GMP",
        "precision_bits": PRECISION,
        "epsilon": EPSILON,
        "cases": out,
    }
    dest = ROOT / "bench" / "results" / "reference_gmp.json"
    dest.write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
