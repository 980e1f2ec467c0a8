"""The functional's orthonormal functions g = S^+ fhat and T f are orthonormal in exact arithmetic.

Lemma 5 and Bessel's inequality need ``int g g' = I`` and ``int (T f)(T f)' = I`` for the S and T
the SDP uses (docs/derivation.md, "Gram factors"). Here the Gram matrices are recomputed at 40
digits (mpmath) and the deviation is measured with S and T taken exactly as floats. Factors from
the eigen-decomposition of the double-precision G were off by up to 6.5e-5 on Table 1's
[1.04, 1.19] (cond G 1.6e17); from the SVD of the weighted quadrature samples they are off by
about eps sqrt(cond G).
"""

from __future__ import annotations

import sys
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest

import delaysyn
from delaysyn.decomposition import decompose
from delaysyn.lmi.closed_loop import gram_factor, segment_factors

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from gram_deviation import deviation as _deviation  # noqa: E402  (40-digit Gram matrices)
from gram_deviation import gram as _gram  # noqa: E402


@pytest.mark.parametrize(
    ("name", "r1", "r2", "segment"),
    [
        ("example_4_1", 1.04, 1.19, "far"),
        ("example_4_2", None, None, "far"),
        ("example_4_2", None, None, "near"),
    ],
)
def test_the_orthonormal_functions_are_orthonormal_at_40_digits(name, r1, r2, segment) -> None:
    """Orthonormal to about eps sigma_max / sigma_k in direction k: 1e-8 where sigma_k >= 1e-7 sigma_max.

    The weakest kept direction (6e-10 of the largest on [1.04, 1.19]) is off by about 3e-7: the
    proof's weight W = (S^+ G S^+')^-1 takes that into the LMIs exactly, and its enclosure of the
    deviation agrees with the 40-digit measurement.
    """
    from flint import ctx

    from delaysyn.proof.data import gram_of, pinv, to_arb

    dec = decompose(delaysyn.load_problem(PROBLEMS / f"{name}.yaml"), r1, r2)
    seg = dec.far if segment == "far" else dec.fixed[0]
    sf = segment_factors(seg)
    sigma = np.linalg.norm(sf.S, axis=0)
    strong = sigma >= 1e-7 * sigma.max()
    Sp = np.linalg.pinv(sf.S)
    with mp.workdps(40):
        G, F = _gram([*seg.phi, *seg.f], seg.breaks), _gram(list(seg.f), seg.breaks)
        assert _deviation(Sp[strong], G) < 1e-8
        assert _deviation(Sp, G) < 100 * np.finfo(float).eps * sigma.max() / sigma.min()
        assert _deviation(sf.T, F) < 1e-8
        if name == "example_4_1":  # (the factor of the double-precision G is far less accurate)
            assert _deviation(np.linalg.pinv(gram_factor(seg.G)), G) > 1e-6
        old, ctx.prec = ctx.prec, 128
        try:
            L = pinv(to_arb(sf.S))
            Gg = L * gram_of([*seg.phi, *seg.f], seg.a, seg.b) * L.transpose()
        finally:
            ctx.prec = old
        Si = mp.inverse(mp.matrix(sf.S.tolist()))  # S is square here: every direction is kept
        E = Si * G * Si.T - mp.eye(Sp.shape[0])
        for i in range(Sp.shape[0]):
            for j in range(Sp.shape[0]):
                ball = Gg[i, j] - (1 if i == j else 0)
                assert abs(float(ball.mid()) - float(E[i, j])) <= 1e-9 * abs(float(E[i, j])) + 1e-28


def test_the_factors_from_samples_agree_with_those_from_g_where_g_is_well_conditioned() -> None:
    rng = np.random.default_rng(0)
    root = rng.standard_normal((4, 50))
    G = root @ root.T
    S1, S2 = gram_factor(G), gram_factor(G, root=root)
    assert np.allclose(S1 @ S1.T, G, rtol=1e-12) and np.allclose(S2 @ S2.T, G, rtol=1e-12)
    assert np.allclose(np.abs(S1), np.abs(S2), rtol=1e-10)  # (the same eigenvectors, up to sign)
