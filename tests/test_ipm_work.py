"""The IPM's work outside the factorisation of M: set-up, dual bounds, scaling and steps.

Each test counts a quantity (calls, passes over the data), never a time.
"""

from __future__ import annotations

import numpy as np

from delaysyn import ipm_linalg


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
