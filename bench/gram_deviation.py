"""Measurement: how far the functional's Gram matrices are from I, in 40-digit arithmetic.

Run: `python bench/gram_deviation.py` (bench/results/gram_deviation.json, quoted in
docs/derivation.md, "What the margin covers").

Theorem 1 uses Lemma 5 and Bessel's inequality with the orthonormal functions ``g = S^+ fhat`` and
``T f`` (docs/derivation.md, "Gram factors"): it needs ``int g g' = I`` and ``int (T f)(T f)' = I``.
``S`` and ``T`` are computed in double precision from the double-precision Gram matrices ``G``
and ``F``. This script recomputes ``G`` and ``F`` with mpmath at 40 digits (``mpmath.quad`` on
each resolved panel of the segment) and reports, for each segment:

* ``delta_S = ||S^+ G S^+' - I||_1`` and ``delta_T = ||T F T' - I||_1`` (``S^+`` the float
  pseudo-inverse, ``S`` and ``T`` as the SDP uses them, from the SVD of the weighted quadrature
  samples; the 1-norm bounds the 2-norm); ``delta_S_eigh``, ``delta_T_eigh``: the same for the
  factors taken from the eigen-decomposition of the double-precision G and F;
* ``dropped``: ``||(I - S S^+) G (I - S S^+)'||_1 / ||G||_1``, the relative squared L2 size of the
  part of fhat outside the kept directions (the dropped, numerically null, combinations);
* ``gram_error``: the decomposition's own estimate (the last change under panel halving).

These are measurements at 40 digits, not enclosures: mpmath's quadrature is accurate far beyond
double precision on these smooth panels, but it is not a proof.
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import mpmath as mp
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from delaysyn import load_problem  # noqa: E402
from delaysyn.decomposition import decompose  # noqa: E402
from delaysyn.expr import Add, Cmp, Const, Func, Mul, Pow, Var  # noqa: E402
from delaysyn.lmi.closed_loop import f_orthonormaliser, gram_factor, segment_factors  # noqa: E402
from delaysyn.refine import with_degree  # noqa: E402

#: The working precision of the measurement (decimal digits).
DIGITS = 40
#: The eight intervals of Tables 1-2 (Example 4.1).
TABLES = (
    (0.98, 1.25), (1.0, 1.23), (1.02, 1.21), (1.04, 1.19),
    (0.8, 1.07), (1.0, 1.27), (1.2, 1.47), (1.32, 1.59),
)  # fmt: skip
#: Shipped problems at their own delay interval: (name, degree).
PROBLEMS = (
    ("example_4_1", 3),
    ("example_4_2", 0),
    ("gu_io_r1_5", 4),
    ("jumps", 1),
    ("gkc_piecewise_r1_5", 0),
)
_FN = {"abs": mp.fabs, "ln": mp.log}
_CMP = {
    "<": lambda a, b: a < b,
    "<=": lambda a, b: a <= b,
    ">": lambda a, b: a > b,
    ">=": lambda a, b: a >= b,
}


def value(e, t):
    """``e(t)`` in mpmath."""
    if isinstance(e, Const):
        return mp.mpf(e.value)
    if isinstance(e, Var):
        return t
    if isinstance(e, Add):
        return mp.fsum(value(u, t) for u in e.terms)
    if isinstance(e, Mul):
        return mp.fprod(value(u, t) for u in e.factors)
    if isinstance(e, Pow):
        return value(e.base, t) ** value(e.exponent, t)
    if isinstance(e, Cmp):
        return mp.mpf(1) if _CMP[e.op](value(e.left, t), value(e.right, t)) else mp.mpf(0)
    if isinstance(e, Func):
        fn = _FN[e.name] if e.name in _FN else getattr(mp, e.name)
        return fn(value(e.arg, t))
    raise TypeError(type(e))


def gram(funcs, edges) -> mp.matrix:
    """``int f f'`` over the panels ``edges`` (40 digits)."""
    n = len(funcs)
    pts = [mp.mpf(float(x)) for x in edges]
    G = mp.matrix(n, n)
    for i in range(n):
        for j in range(i, n):
            G[i, j] = G[j, i] = mp.quad(lambda t, i=i, j=j: value(funcs[i], t) * value(funcs[j], t), pts)
    return G


def deviation(W: np.ndarray, G: mp.matrix) -> float:
    """``||W G W' - I||_1`` with the float W taken exactly."""
    Wm = mp.matrix(W.tolist())
    return float(mp.mnorm(Wm * G * Wm.T - mp.eye(W.shape[0]), 1))


def segment_row(seg) -> dict:
    with mp.workdps(DIGITS):
        return _segment_row(seg)


def _segment_row(seg) -> dict:
    edges = seg.breaks if seg.breaks is not None else np.array([seg.a, seg.b])
    fhat = [*seg.phi, *seg.f]
    G, F = gram(fhat, edges), gram(list(seg.f), edges)
    sf = segment_factors(seg)
    S, T = sf.S, sf.T
    Sp = np.linalg.pinv(S)
    S0, T0 = gram_factor(seg.G), f_orthonormaliser(seg.F)  # (from G's eigen-decomposition)
    Pi = mp.matrix((np.eye(len(fhat)) - S @ Sp).tolist())
    lam = sorted(float(x) for x in mp.eigsy(G)[0])
    return {
        "segment": seg.name, "a": seg.a, "b": seg.b, "kappa": len(fhat), "kept": S.shape[1],
        "d": len(seg.f), "r": T.shape[0], "cond_G": lam[-1] / max(lam[0], 1e-300),
        "delta_S": deviation(Sp, G), "delta_T": deviation(T, F),
        "delta_S_eigh": deviation(np.linalg.pinv(S0), G), "delta_T_eigh": deviation(T0, F),
        "dropped": float(mp.mnorm(Pi * G * Pi.T, 1) / mp.mnorm(G, 1)),
        "gram_error": seg.gram_error,
    }  # fmt: skip


def case(name: str, degree: int, r1: float | None = None, r2: float | None = None) -> dict:
    pb = with_degree(load_problem(ROOT / "problems" / f"{name}.yaml"), degree)
    dec = decompose(pb, r1, r2)
    segs = [s for s in (*dec.fixed, dec.far) if s is not None]
    return {"problem": name, "degree": degree, "r1": r1 or pb.r1, "r2": r2 or pb.r2,
            "segments": [segment_row(s) for s in segs]}  # fmt: skip


def main() -> None:
    rows = [case("example_4_1", 0, r1, r2) for r1, r2 in TABLES] + [case(n, d) for n, d in PROBLEMS]
    for row in rows:
        keys = ("delta_S", "delta_T", "delta_S_eigh", "delta_T_eigh", "dropped")
        worst = {k: max(s[k] for s in row["segments"]) for k in keys}
        print(row["problem"], row["degree"], row["r1"], row["r2"], {k: f"{v:.1e}" for k, v in worst.items()})
    out = {
        "command": "python bench/gram_deviation.py",
        "machine": f"{platform.machine()}, Python {platform.python_version()}, mpmath {mp.__version__}",
        "rows": rows,
    }
    path = ROOT / "bench" / "results" / "gram_deviation.json"
    path.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
