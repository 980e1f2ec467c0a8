"""The single-precision factor of the Schur complement (delaysyn.ipm, ``Options.single_from``).

From ``single_from`` unknowns on, M is first factored in single precision; the Newton
directions are refined against the exact operators in double precision (conjugate gradients),
and a direction that stays inaccurate is solved again with the double-precision factor, which
serves the rest of the run.  The answers must be those of the double-precision method to its tolerances.
"""

from __future__ import annotations

import numpy as np
import pytest

from delaysyn import ipm, ipm_linalg


def _random_lmi(seed: int, N: int = 10, sizes: tuple[int, ...] = (6, 5)):
    """A strictly feasible LMI with a strictly feasible dual (a bounded optimum)."""
    rng = np.random.default_rng(seed)
    x0 = rng.standard_normal(N)
    F0, F, Z0 = [], [], []
    for k in sizes:
        Fb = rng.standard_normal((N, k, k))
        Fb = Fb + np.swapaxes(Fb, 1, 2)
        A = rng.standard_normal((k, k))
        F0.append(A @ A.T + 0.1 * np.eye(k) - np.tensordot(x0, Fb, 1))
        F.append(Fb)
        B = rng.standard_normal((k, k))
        Z0.append(B @ B.T + 0.1 * np.eye(k))
    c = sum(np.einsum("kij,ij->k", Fb, Zb) for Fb, Zb in zip(F, Z0, strict=True))
    return c, F0, F


def test_the_single_precision_solver_solves_a_moderate_system_and_refuses_an_indefinite_one() -> None:
    rng = np.random.default_rng(3)
    A = rng.standard_normal((40, 60))
    M = A @ A.T
    s = ipm_linalg._jacobi(M)
    assert np.allclose(np.diag(M), 1.0)
    solve = ipm_linalg._single_solver(M, s)
    r = rng.standard_normal(40)
    M0 = (A @ A.T)
    x = solve(r)
    assert x.dtype == np.float64
    assert np.linalg.norm(M0 @ x - r) <= 1e-4 * np.linalg.norm(r)  # single precision, cond ~ 1e2
    bad = np.eye(3)
    bad[2, 2] = -1.0
    assert ipm_linalg._single_solver(bad, np.ones(3)) is None


def counted_factors(monkeypatch) -> list[str]:
    """The factorisations of M in the runs that follow, in order: "S" single precision, "D" double."""
    calls: list[str] = []
    single, double = ipm._single_solver, ipm._schur_solver
    monkeypatch.setattr(ipm, "_single_solver", lambda M, s: calls.append("S") or single(M, s))
    monkeypatch.setattr(ipm, "_schur_solver", lambda M, r=None, s=None: calls.append("D") or double(M, r, s))
    return calls


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_single_precision_first_gives_the_double_precision_answer(seed: int, monkeypatch) -> None:
    """Without the Krylov refinement (``refine=0``) the single-precision solves become too
    inaccurate before the optimum: the run goes on with the double-precision factor (with it,
    tests/test_ipm_krylov.py, the single-precision factor serves to the end)."""
    c, F0, F = _random_lmi(seed)
    ref = ipm.solve_lmi(c, F0, F)  # N = 10: double precision throughout
    calls = counted_factors(monkeypatch)
    res = ipm.solve_lmi(c, F0, F, ipm.Options(single_from=0, refine=0))
    assert res.status == ref.status == "optimal"
    assert res.primal == pytest.approx(ref.primal, rel=1e-6, abs=1e-9)
    assert res.iterations <= ref.iterations + 2
    assert calls[0] == "S" and "D" in calls  # single precision first, then double to the end
    assert "S" not in calls[calls.index("D") :]


def test_a_single_factor_that_breaks_down_leaves_the_double_precision_run(monkeypatch) -> None:
    c, F0, F = _random_lmi(4)
    ref = ipm.solve_lmi(c, F0, F)
    monkeypatch.setattr(ipm, "_single_solver", lambda M, s: None)
    res = ipm.solve_lmi(c, F0, F, ipm.Options(single_from=0))
    same = (res.status, res.iterations, res.primal, res.dual)
    assert same == (ref.status, ref.iterations, ref.primal, ref.dual)
