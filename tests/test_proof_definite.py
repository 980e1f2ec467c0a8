"""The checker's verified definiteness test: a ball Cholesky of sign * M - c I."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flint import arb, arb_mat

from delaysyn.proof import balls as B
from delaysyn.proof.definite import cholesky_positive, lower_bound


def _spectrum(rng: np.random.Generator, eigs: np.ndarray) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(eigs.size, eigs.size)))
    A = (Q * eigs) @ Q.T
    return (A + A.T) / 2


def _ball(X: np.ndarray, radius: float) -> arb_mat:
    r, c = X.shape
    return arb_mat(r, c, [arb(float(v), radius) for v in X.ravel()])


@pytest.mark.parametrize("sign", [1, -1])
def test_a_positive_definite_matrix_is_proven(sign: int) -> None:
    rng = np.random.default_rng(0)
    eigs = np.linspace(1.0, 50.0, 30)
    A = _spectrum(rng, eigs)
    c = lower_bound(B.mat(sign * A), sign)
    assert 0.98 <= c < 1.0  # the first shift, lambda (1 - 1/64), below the exact 1


def test_an_indefinite_matrix_is_refused() -> None:
    rng = np.random.default_rng(1)
    A = _spectrum(rng, np.array([-1e-3, *np.linspace(1, 5, 19)]))
    assert lower_bound(B.mat(A), 1) == -math.inf
    assert lower_bound(B.mat(A), -1) == -math.inf


def test_a_ball_that_holds_an_indefinite_matrix_is_refused() -> None:
    """The midpoint is positive definite (lambda_min 1e-10), the ball holds mid - 1e-8 I."""
    rng = np.random.default_rng(2)
    A = _spectrum(rng, np.array([1e-10, *np.linspace(1, 3, 15)]))
    assert np.linalg.eigvalsh(A)[0] > 0
    assert lower_bound(_ball(A, 1e-8), 1) == -math.inf


def test_the_bound_holds_for_every_matrix_sampled_from_the_ball() -> None:
    rng = np.random.default_rng(3)
    A = _spectrum(rng, np.linspace(0.01, 2.0, 12))
    radius = 1e-4
    c = lower_bound(_ball(A, radius), 1)
    assert 0 < c
    for _ in range(50):
        E = rng.uniform(-radius, radius, size=A.shape)
        E = (E + E.T) / 2
        assert np.linalg.eigvalsh(A + E)[0] > c


def test_an_asymmetric_ball_is_symmetrised() -> None:
    A = np.array([[2.0, 1.0], [-1.0, 2.0]])  # symmetric part 2 I
    c = lower_bound(B.mat(A), 1)
    assert 1.9 < c < 2.0


def test_non_finite_and_degenerate_inputs() -> None:
    M = B.mat(np.eye(3))
    M[1, 1] = arb(0, math.inf)
    assert lower_bound(M, 1) == -math.inf
    assert lower_bound(arb_mat(0, 0), 1) == math.inf
    with pytest.raises(ValueError):
        lower_bound(B.mat(np.eye(2)), 0)


def test_cholesky_decides_on_pivot_balls() -> None:
    assert cholesky_positive(B.mat(np.array([[4.0, 2.0], [2.0, 3.0]])))
    assert not cholesky_positive(B.mat(np.array([[1.0, 1.0], [1.0, 1.0]])))  # singular: pivot 0
    assert not cholesky_positive(_ball(np.array([[1.0, 0.0], [0.0, 1e-9]]), 1e-8))
