"""The proof's enclosures: Gram matrices, analyticity, residual kernels and the residual inequality.

Each enclosure is compared with an independent value (mpmath at 40 digits, or a closed form) that
it must contain, and each refusal with a case built to be refused.
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import mpmath as mp
import numpy as np
import pytest
from flint import acb, arb, ctx

import delaysyn
from delaysyn.decomposition import decompose
from delaysyn.expr import parse
from delaysyn.lmi.closed_loop import closed_loop
from delaysyn.proof import arb_expr, data, residual
from delaysyn.proof import balls as B

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from gram_deviation import gram as gram40  # noqa: E402


@pytest.fixture(autouse=True)
def _precision():
    old = ctx.prec
    ctx.prec = 128
    yield
    ctx.prec = old


def _e(text: str):
    return parse(text, variables=("tau",), allow_comparisons=True)


def _contains(ball: arb, x: mp.mpf) -> bool:
    lo, hi = mp.mpf(ball.lower().str(40, radius=False)), mp.mpf(ball.upper().str(40, radius=False))
    return lo - mp.mpf(10) ** -38 <= x <= hi + mp.mpf(10) ** -38


def test_analyticity_is_refused_where_the_function_is_not_analytic() -> None:
    disk = acb(arb(-0.5, 0.01), arb(0, 0.01))
    assert arb_expr.value(_e("abs(tau + 0.5)"), disk, analytic=True) is None
    assert arb_expr.value(_e("sqrt(tau + 0.5)"), disk, analytic=True) is None
    assert arb_expr.value(_e("heaviside(tau + 0.5)"), disk, analytic=True) is None
    assert arb_expr.value(_e("(tau + 0.5)^-1"), disk, analytic=True) is None
    assert arb_expr.value(_e("tau^0.3"), acb(-0.5)) is None  # a real power of a negative base
    ok = arb_expr.value(_e("abs(tau + 0.7) * exp(tau)"), disk, analytic=True)
    assert ok is not None and ok.is_finite()


def test_derivatives_are_enclosed() -> None:
    d = arb_expr.derivative(_e("exp(2*tau)*sin(tau)"), acb(-0.7))
    t = mp.mpf(-0.7)
    assert _contains(d.real, mp.diff(lambda s: mp.exp(2 * s) * mp.sin(s), t))


@pytest.mark.parametrize("a, b", [(-1.25, -0.5), (-1.25, 0.0)])
def test_gram_enclosure_contains_the_40_digit_gram(a: float, b: float) -> None:
    texts = ["1", "tau", "exp(2*tau)", "sin(3*tau)*(tau >= -0.5)", "(2 - tau)^-1", "abs(tau + 0.3)"]
    funcs = [_e(t) for t in texts]
    G = data.gram_of(funcs, a, b)
    mp.mp.dps = 40
    # the reference splits at the jump and the kink, where mpmath's quadrature needs it
    edges = sorted({a, b, *(x for x in (-0.5, -0.3) if a < x < b)})
    R = gram40(funcs, edges)
    for i in range(len(funcs)):
        for j in range(len(funcs)):
            assert _contains(G[i, j], R[i, j]), (i, j)
            assert G[i, j].rad() < 1e-25


def _example_segments(r1: float, r2: float, degree: int = 0):
    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    if degree:
        from delaysyn.refine import with_degree

        pb = with_degree(pb, degree)
    cl = closed_loop(pb, decompose(pb, r1, r2))
    out = []
    for sf, variable in [*((s, False) for s in cl.fixed), (cl.far, True)]:
        sg = sf.seg
        seg = SimpleNamespace(a=sg.a, b=sg.b, phi=sg.phi, f=sg.f, S=sf.S, T=sf.T, M=sg.M, coeffs=sg.coeffs)
        kernels = {X: pb.kernels[X].on(sg.a, sg.b, variable) for X in ("A2", "B2", "C2", "B5")}
        out.append((seg, kernels, sg))
    return pb, out


def test_example_4_1_data_is_enclosed_with_tiny_residuals() -> None:
    pb, segments = _example_segments(1.04, 1.19)
    K = np.zeros((pb.p, pb.n))
    for seg, kernels, sg in segments:
        enc = data.segment_enclosure(seg, kernels, K)
        assert enc.orthonormality < 1e-6  # the weak direction of the far segment is kept
        r = enc.residuals
        assert max(r.x, r.z, r.eta) < 1e-15 and r.deta < 1e-12
        for i, v in enumerate(sg.f_a):
            assert abs(float(enc.f_a[i, 0].mid()) - v) <= 1e-14 * max(1, abs(v))


def test_a_wrong_coefficient_moves_the_rows_by_its_size() -> None:
    """The proof's rows are the kernels' projections onto g, not the certificate's coefficients."""
    pb, segments = _example_segments(0.98, 1.25)
    seg, kernels, _ = segments[0]
    coeffs = dict(seg.coeffs)
    wrong = coeffs["A2"].copy()
    wrong[0, 0] += 1e-6  # the kernel's (0, 0) entry is off by 1e-6 * fhat_0 = 1e-6 * phi_0
    bad = SimpleNamespace(**{**vars(seg), "coeffs": {**coeffs, "A2": wrong}})
    K = np.zeros((pb.p, pb.n))
    good, moved = data.segment_enclosure(seg, kernels, K), data.segment_enclosure(bad, kernels, K)
    # the same projection (the kernel's), whatever the certificate's coefficients say
    diff = np.abs(B.mid(good.projection.kernels["A2"]) - B.mid(moved.projection.kernels["A2"])).max()
    assert diff < 1e-20
    model = np.asarray(wrong) @ np.kron(seg.S, np.eye(pb.n))
    assert np.abs(B.mid(moved.projection.kernels["A2"]) - model).max() > 1e-7  # the 1e-6 error shows
    assert moved.residuals.x < 1e-15  # and nothing is left outside span(g)


def test_a_dropped_direction_is_a_residual_of_eta() -> None:
    pb, segments = _example_segments(0.98, 1.25)
    seg, kernels, _ = segments[1]  # the far segment, whose weakest direction is 2e-8 of the largest
    U, sig, _ = np.linalg.svd(seg.S, full_matrices=False)
    dropped = SimpleNamespace(**{**vars(seg), "S": U[:, :-1] * sig[:-1]})
    enc = data.segment_enclosure(dropped, kernels, np.zeros((pb.p, pb.n)))
    assert enc.residuals.eta > 1e-6 and enc.residuals.deta > 1e-6  # T amplifies the dropped part
    full = data.segment_enclosure(seg, kernels, np.zeros((pb.p, pb.n)))
    assert full.residuals.eta < 1e-25


def _norms(**kw) -> residual.Norms:
    base = {
        "P": 70.0,
        "H": 2.0,
        "D": 50.0,
        "X": 5.0,
        "Sigma": 3.0,
        "Zs": 0.0,
        "Jq": 1.0,
        "J2": 0.0,
        "Lam": 10.0,
    }
    return residual.Norms(**{**base, **kw})


def test_the_residual_inequality_holds_for_small_residuals_and_fails_for_large() -> None:
    small = [data.Residuals(1e-18, 1e-18, 1e-30, 1e-16)] * 2
    ok = residual.check(small, _norms(), lam=1e-7, lam_R=0.1)
    assert ok.holds and ok.reason == ""
    large = [data.Residuals(1e-8, 1e-9, 5e-5, 4e-5)]
    bad = residual.check(large, _norms(), lam=1e-7, lam_R=0.1)
    assert not bad.holds and "not covered" in bad.reason
    none = residual.check([data.Residuals(0.0, 0.0, 0.0, 0.0)], _norms(), lam=1e-7, lam_R=0.1)
    assert none.holds
    assert not residual.check(small, _norms(), lam=-1e-9, lam_R=0.1).holds
