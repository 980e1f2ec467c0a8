"""The IPM's work outside the factorisation of M: set-up, dual bounds, scaling and steps.

Each test counts a quantity (calls, passes over the data), never a time.
"""

from __future__ import annotations

import numpy as np
import pytest

from delaysyn import ipm, ipm_dual, ipm_linalg


def test_the_gram_solve_does_not_scan_its_factor(monkeypatch) -> None:
    # R0 is N x N (156 MB at N = 4416) and finite from its Cholesky factorisation: the two
    # triangular solves of every dual bound must not check it for infinities again
    rng = np.random.default_rng(0)
    A = rng.standard_normal((30, 30))
    R0 = np.linalg.cholesky(A @ A.T + 30 * np.eye(30)).T
    r = rng.standard_normal(30)
    scans = []
    check = np.asarray_chkfinite
    monkeypatch.setattr(
        np, "asarray_chkfinite", lambda a, *args, **kw: scans.append(np.shape(a)) or check(a, *args, **kw)
    )
    y = ipm_linalg._gram_solve(R0, r)
    assert scans == []
    assert np.allclose(R0.T @ (R0 @ y), r, rtol=0, atol=1e-12)
    assert not np.all(np.isfinite(ipm_linalg._gram_solve(R0, np.full(30, np.nan))))


def _banded(N: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    B = np.zeros((N, N))
    for d in range(4):
        B += np.diag(rng.standard_normal(N - d), -d)
    return B @ B.T + 0.1 * np.eye(N)


def test_a_large_sparse_gram_matrix_is_factored_sparse() -> None:
    N = ipm_linalg.GRAM_SPARSE_FROM
    M0 = _banded(N, 1)
    r = np.random.default_rng(2).standard_normal(N)
    R0 = ipm_linalg._gram_factor(np.tril(M0) + 7.0 * np.triu(np.ones((N, N)), 1))  # (the upper: not read)
    assert not isinstance(R0, np.ndarray)
    y = ipm_linalg._gram_solve(R0, r)
    assert np.linalg.norm(M0 @ y - r) <= 1e-10 * np.linalg.norm(r)
    # dense, or small: the Cholesky factor
    dense = M0 + 0.5
    assert isinstance(ipm_linalg._gram_factor(dense.copy()), np.ndarray)
    assert isinstance(ipm_linalg._gram_factor(_banded(N - 1, 3)), np.ndarray)


def test_a_gram_matrix_not_positive_definite_is_refused() -> None:
    N = ipm_linalg.GRAM_SPARSE_FROM
    M0 = _banded(N, 4)
    M0[N // 2, N // 2] = -1.0
    with pytest.raises(np.linalg.LinAlgError):
        ipm_linalg._gram_factor(M0)


def _polish_point():
    """The scaled problem of Example 4.1's Theorem 1 and the primal point its first polish starts from."""
    from tests.test_sdp_structure import _theorem1_data

    c, F0, F, groups = _theorem1_data()
    seen = []
    polish = ipm._dual_polish
    try:
        ipm._dual_polish = lambda P, x: seen.append((P, x.copy())) or polish(P, x)
        ipm.solve_lmi(c, F0, F, ipm.Options(), groups)
    finally:
        ipm._dual_polish = polish
    return seen[0]


def test_a_dual_guess_with_a_residual_above_c_is_not_tried(monkeypatch) -> None:
    P, x = _polish_point()
    every = ipm_dual._dual_polish(P, x)
    assert every and all(
        np.linalg.norm(P.c - P.At(Z)) <= ipm_dual.NO_GUESS * (1 + np.linalg.norm(P.c)) for Z in every
    )
    monkeypatch.setattr(ipm_dual, "NO_GUESS", 1e-12)  # (every guess of Example 4.1 is above that)
    assert ipm_dual._dual_polish(P, x) == []


def test_the_weighted_correction_solves_its_system_also_by_the_eigen_fallback(monkeypatch) -> None:
    # M is factored in place (no copy); where its Cholesky factor fails, M is formed again for
    # the eigen-decomposition, unscaled: both corrections have A*(dZ) = rd
    P, _ = _polish_point()
    rng = np.random.default_rng(5)
    S = [np.eye(f0.shape[0]) + 0.1 * np.diag(rng.random(f0.shape[0])) for f0 in P.F0]  # (well conditioned)
    rd = rng.standard_normal(P.c.size) * 1e-6
    for broken in (False, True):
        if broken:
            monkeypatch.setattr(ipm_dual, "_schur_solver", lambda M: None)
        dZ = ipm_dual._weighted_correction(S, P.structure)(rd)
        assert np.linalg.norm(P.At(dZ) - rd) <= 1e-6 * np.linalg.norm(rd)


def test_a_large_blocks_step_takes_its_least_eigenvalue_alone(monkeypatch) -> None:
    import scipy.linalg as sla

    from delaysyn import ipm_steps

    rng = np.random.default_rng(6)
    k = ipm_steps.LEAST_FROM + 20
    L = rng.uniform(0.5, 2.0, k)
    A = rng.standard_normal((k, k))
    D = (A + A.T) / 2
    calls = []
    evr = sla.lapack.dsyevr
    monkeypatch.setattr(sla.lapack, "dsyevr", lambda *a, **kw: calls.append(kw.get("range")) or evr(*a, **kw))
    s = 1 / np.sqrt(L)
    lam = np.linalg.eigvalsh(s[:, None] * D * s[None, :])[0]
    assert ipm_steps._max_step(L, D) == pytest.approx(-1 / lam, rel=1e-12)
    assert calls == ["I"]
    assert ipm_steps._max_step(L, D @ D.T) == np.inf  # (positive semidefinite: no boundary)
    assert ipm_steps._max_step(L[:20], D[:20, :20]) == pytest.approx(
        -1 / np.linalg.eigvalsh(s[:20, None] * D[:20, :20] * s[None, :20])[0], rel=1e-12
    )
    assert calls == ["I", "I"]  # (a small block: all its eigenvalues, as before)
