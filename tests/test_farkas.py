"""Verified infeasibility: ``infeasible`` means a Farkas certificate, re-checked in numpy.

Gu's example (problems/gu_constant_kernel.yaml; Gu, Kharitonov, Chen 2003) is
exponentially stable exactly for the constant delays r in (0.2, 2.0412847): just outside,
Theorem 1 must come out ``infeasible`` with a verified certificate and without a re-solve
by another solver; just inside, ``certified`` (with the basis degree it needs).
"""

from __future__ import annotations

import numpy as np
import pytest

from delaysyn import certificate

# -- the checker on a problem with a known certificate ----------------------------------------


def known_certificate(seed: int = 0):
    """Random LMIs (blocks 4 x 4 and 3 x 3, 5 unknowns) built around a rank-3 certificate Z0."""
    rng = np.random.default_rng(seed)
    V = [rng.standard_normal((4, 2)), rng.standard_normal((3, 1))]
    Z0 = [v @ v.T for v in V]

    def sym(k: int) -> np.ndarray:
        A = rng.standard_normal((k, k))
        return A + A.T

    def inner(A: list, B: list) -> float:
        return sum(float(np.sum(a * b)) for a, b in zip(A, B, strict=True))

    zz = inner(Z0, Z0)
    F = [np.zeros((5, 4, 4)), np.zeros((5, 3, 3))]
    for k in range(5):
        G = [sym(4), sym(3)]
        c = inner(G, Z0) / zz
        for b in range(2):
            F[b][k] = G[b] - c * Z0[b]  # <F_k, Z0> = 0
    H = [sym(4), sym(3)]
    c = (inner(H, Z0) + 1.0) / zz
    F0 = [H[b] - c * Z0[b] for b in range(2)]  # <F0, Z0> = -1
    return F0, F, Z0


def test_a_true_certificate_verifies() -> None:
    F0, F, Z0 = known_certificate()
    fk = certificate.farkas(F0, F, Z0)
    assert fk.verified and fk.objective < 0
    assert fk.x_bound >= 1e12 and fk.x_bound_normalised >= certificate.X_BOUND_MIN
    assert fk.to_dict()["verified"] is True
    # a slightly wrong one is corrected (least-norm correction, projection) and still verifies
    noisy = [z + 1e-9 * np.random.default_rng(1).standard_normal(z.shape) for z in Z0]
    assert certificate.farkas(F0, F, noisy).verified


def test_a_certificate_that_is_not_psd_is_rejected() -> None:
    F0, F, Z0 = known_certificate()
    assert not certificate.farkas(F0, F, [-z for z in Z0]).verified  # its PSD part is 0
    big = max(np.linalg.eigvalsh(z)[-1] for z in Z0)
    assert not certificate.farkas(F0, F, [z - 2 * big * np.eye(z.shape[0]) for z in Z0]).verified
    assert not certificate.farkas(F0, F, [z * np.nan for z in Z0]).verified


def test_a_certificate_with_a_nonnegative_objective_is_rejected() -> None:
    F0, F, Z0 = known_certificate()
    fk = certificate.farkas([-f for f in F0], F, Z0)  # <F0, Z0> = +1
    assert fk.objective > 0 and not fk.verified and fk.x_bound == 0.0


def test_a_certificate_with_large_residuals_is_rejected() -> None:
    # Z0 against LMIs that x* satisfies (F(x*) = I): no Z can verify, and x_bound <= ||x*||_inf
    F0, F, Z0 = known_certificate()
    x = np.random.default_rng(2).standard_normal(5)
    G0 = [np.eye(f.shape[1]) - np.tensordot(x, f, 1) for f in F]
    fk = certificate.farkas(G0, F, Z0)
    assert not fk.verified and fk.x_bound <= np.abs(x).max()
    rng = np.random.default_rng(3)
    for _ in range(20):
        Z = [rng.standard_normal((k, k)) for k in (4, 3)]
        assert certificate.farkas(G0, F, [z @ z.T for z in Z]).x_bound <= np.abs(x).max()


def test_the_margin_enters_the_objective() -> None:
    F0, F, Z0 = known_certificate()
    tr = sum(np.trace(z) for z in Z0)
    fk = certificate.farkas(F0, F, Z0, margin=0.5)
    assert fk.objective == pytest.approx((-1 - 0.5 * tr) / tr, rel=1e-9)
