"""The Krylov refinement of the Newton directions (delaysyn.ipm_krylov).

Each direction solves ``M dx = b`` with a factor of M (Cholesky in double or single precision,
perhaps regularised); conjugate gradients with that factor as the preconditioner, M applied
through the exact operators, make it accurate where the factor alone is not, so that neither
the double-precision factor nor the dense QR of B' is needed for it.
"""

from __future__ import annotations

import numpy as np
import pytest

from delaysyn import ipm, ipm_krylov, ipm_linalg
from tests.test_ipm_single import _random_lmi, counted_factors


def _operators(seed: int, N: int = 8, k: int = 6):
    """``x -> sum_j x_j F_j`` on one k x k block, its adjoint, and ``M = (<F_i, F_j>)``."""
    rng = np.random.default_rng(seed)
    F = rng.standard_normal((N, k, k))
    F = F + np.swapaxes(F, 1, 2)

    def op(x: np.ndarray) -> list[np.ndarray]:
        return [np.tensordot(x, F, 1)]

    def adjoint(W: list[np.ndarray]) -> np.ndarray:
        return np.einsum("kij,ij->k", F, W[0])

    return op, adjoint, np.einsum("kij,lij->kl", F, F), rng


def test_conjugate_gradients_take_out_the_outlying_eigenvalues_of_the_preconditioner() -> None:
    """A factor exact but for two directions (the preconditioned M has the eigenvalues 1, 0.01
    and 30): iterative refinement ``dx += P r`` diverges (|1 - 30| > 1), conjugate gradients end
    at the target within three steps (three distinct eigenvalues)."""
    op, adjoint, M, rng = _operators(0)
    lam, V = np.linalg.eigh(M)
    mu = np.ones(lam.size)
    mu[[1, 5]] = [0.01, 30.0]
    P = V @ np.diag(mu / lam) @ V.T  # P M = V diag(mu) V'

    def precond(r: np.ndarray) -> np.ndarray:
        return P @ r

    Y = [np.diag(rng.standard_normal(6))]
    zero = [np.zeros((6, 6))]
    rd = rng.standard_normal(8)
    b = adjoint(Y) - rd
    dx0 = precond(b)
    out = ipm_krylov.refine(op, adjoint, precond, Y, zero, rd, dx0, 12, 1e-10 * np.linalg.norm(b))
    assert out.error <= 1e-10 * np.linalg.norm(b)
    assert out.steps <= 3
    assert np.allclose(M @ out.dx, b, rtol=0, atol=1e-9 * np.linalg.norm(b))
    assert np.allclose(out.dSt[0], op(out.dx)[0]) and np.allclose(out.dZt[0], Y[0] - out.dSt[0])
    richardson = dx0 + precond(b - M @ dx0)
    assert np.linalg.norm(b - M @ richardson) > np.linalg.norm(b - M @ dx0)  # (diverges)


def test_the_refinement_keeps_the_first_solve_when_no_step_gains() -> None:
    op, adjoint, M, rng = _operators(1)
    Y, zero, rd = [np.eye(6)], [np.zeros((6, 6))], rng.standard_normal(8)
    dx = np.linalg.solve(M, adjoint(Y) - rd)
    out = ipm_krylov.refine(op, adjoint, lambda r: 0 * r, Y, zero, rd, dx, 12, 0.0)  # (no preconditioner)
    assert out.steps == 0 and np.array_equal(out.dx, dx)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_single_precision_factor_serves_to_the_end_where_the_refinement_converges(
    seed: int, monkeypatch
) -> None:
    c, F0, F = _random_lmi(seed)
    ref = ipm.solve_lmi(c, F0, F)  # N = 10: double precision throughout
    calls = counted_factors(monkeypatch)
    res = ipm.solve_lmi(c, F0, F, ipm.Options(single_from=0))
    assert res.status == ref.status == "optimal"
    assert res.primal == pytest.approx(ref.primal, rel=1e-9)
    assert res.iterations <= ref.iterations + 1
    assert calls and set(calls) == {"S"}  # no double-precision factor at all


@pytest.mark.parametrize("seed", [1, 2])
def test_a_regularised_factor_refined_needs_no_dense_fallback(seed: int, monkeypatch) -> None:
    """Every factor of M + 1e-3 I (relative): its solves are off by up to 1e-3; refined, the
    directions meet the threshold without the QR of the dense B' (``phases['dense']`` stays 0)."""
    c, F0, F = _random_lmi(seed)
    ref = ipm.solve_lmi(c, F0, F)
    monkeypatch.setattr(ipm_linalg, "DELTAS", (1e-3,))
    res = ipm.solve_lmi(c, F0, F)
    assert res.status == "optimal"
    assert res.primal == pytest.approx(ref.primal, rel=1e-6)
    assert res.phases["dense"] == 0.0
