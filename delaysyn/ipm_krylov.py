"""The Krylov refinement of a Newton direction of :mod:`delaysyn.ipm`.

A direction solves the normal equations ``M dx = b`` of the Schur complement
``M = B B'``, ``B' dx = svec(R^-1 A(dx) R^-T)``.  The Cholesky (or QR) factor of M from an
iteration is only as accurate as M's condition allows (single precision: ``cond(M) 6e-8``);
the direction is refined by conjugate gradients on ``M dx = b`` with M applied exactly, through
the sparse operators (``dx -> R^-1 A(dx) R^-T`` and its adjoint), and that factor's solve as the
preconditioner (:func:`refine`).  Iterative refinement (``dx += P (b - M dx)``, the same cost
per step) converges only while the eigenvalues of the preconditioned ``P M`` lie in (0, 2);
conjugate gradients take out the few far from 1 (the directions the factor gets wrong) about
one per step, whatever their size.  Where M is numerically singular (its factor regularised by
``1e-8`` or more) neither reaches the dual equation's threshold, and the caller falls back to
the dense QR of ``B'``.  Measured on Example 4.1 near the optimum: the structured M is off by up
to ``1.5e-7`` of its diagonal (it is formed from ``W = R^-T R^-1``), the preconditioned M of
``delta = 1e-6`` has 80 eigenvalues below 0.5 on [1.32, 1.59] and 169 at degree 3 on
[0.98, 1.25], where 60 steps take the error from 1.2e-5 to 7e-6 against a threshold of 4e-8.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np


class SchurSolver(NamedTuple):
    """The factor of one Schur complement M, as the two solves the Newton directions need."""

    first: Callable[[list[np.ndarray], np.ndarray], np.ndarray]  # (Y, v) -> M^-1 (B svec(Y) - v)
    precond: Callable[[np.ndarray], np.ndarray]  # r -> M^-1 r: the refinement's preconditioner


class Refined(NamedTuple):
    """A refined direction: ``dx``, ``dS~ = R^-1 A(dx) R^-T + rp~``, ``dZ~ = Y - dS~`` and its error."""

    dx: np.ndarray
    dSt: list[np.ndarray]
    dZt: list[np.ndarray]
    error: float  # ||rd - <F~_k, dZ~>_k||: the error of the dual equation, ||b - M dx||
    steps: int  # the conjugate-gradient steps taken


#: Refinement ends after this many steps in a row that do not lower the least error so far.
PATIENCE = 6


def refine(
    op: Callable[[np.ndarray], list[np.ndarray]],
    adjoint: Callable[[list[np.ndarray]], np.ndarray],
    precond: Callable[[np.ndarray], np.ndarray],
    Y: list[np.ndarray],
    rpt: list[np.ndarray],
    rd: np.ndarray,
    dx: np.ndarray,
    steps: int,
    target: float,
) -> Refined:
    """Preconditioned conjugate gradients on ``M dx = b`` from ``dx``; the best iterate by its error.

    ``M = adjoint o op`` (symmetric positive definite), ``b = adjoint(Y - rpt) - rd``.  M is
    never applied as a matrix (CGLS's form of the method): ``dS~`` and ``dZ~`` follow ``dx`` by
    the same steps (``op`` is linear), the residual ``b - M dx = adjoint(dZ~) - rd`` is formed
    from ``dZ~`` at every step and ``p' M p = ||op(p)||_F^2``.  The best iterate's ``dS~``,
    ``dZ~`` and error are formed again from its ``dx`` (the sum of the steps drifts from
    ``op(dx)`` where dx cancels, and x and S take the same step), and it replaces the first
    solve only when that error is the lower: the error returned is the direction's own.

    Parameters
    ----------
    op
        ``dx -> R^-1 A(dx) R^-T``, per block.
    adjoint
        ``W -> (<R^-1 F_k R^-T, W>)_k``, its adjoint.
    precond
        ``r -> M^-1 r`` approximately (a factor of M): symmetric positive definite.
    Y
        ``dS~ + dZ~``, per block.
    rpt
        The scaled primal residual ``R^-1 rp R^-T``, per block.
    rd
        The dual residual ``c - A*(Z)``.
    dx
        The first approximation (the factor's solve).
    steps
        At most this many conjugate-gradient steps.
    target
        Stop once the error is below this.

    Returns
    -------
    Refined
        The iterate of least error.  The steps end at ``target``, after ``steps``, after
        :data:`PATIENCE` steps in a row that do not halve the least error (the rounding level,
        or a preconditioner too poor to gain), or at a breakdown (a non-positive curvature or
        inner product: rounding, or a preconditioner that is not positive definite).
    """
    best, res = _evaluate(op, adjoint, Y, rpt, rd, dx)
    first = best
    dSt, dZt = best.dSt, best.dZt
    p: np.ndarray | None = None
    rz, idle = 0.0, 0
    for k in range(1, steps + 1):
        if best.error <= target or idle >= PATIENCE:
            break
        z = precond(res)
        rz_new = float(res @ z)
        if not rz_new > 0:  # (also NaN)
            break
        p = z if p is None else z + (rz_new / rz) * p
        rz = rz_new
        q = op(p)
        curvature = float(sum(np.vdot(qb, qb) for qb in q))
        if not curvature > 0:
            break
        alpha = rz / curvature
        dx = dx + alpha * p
        dSt = [s + alpha * qb for s, qb in zip(dSt, q, strict=True)]
        dZt = [y - s for y, s in zip(Y, dSt, strict=True)]
        res = adjoint(dZt) - rd
        size = float(np.linalg.norm(res))
        idle = 0 if size < best.error else idle + 1
        if size < best.error:
            best = Refined(dx, dSt, dZt, size, k)
    if best.steps == 0:
        return best
    # dS~ again from dx itself: the steps' sum drifts from it where dx cancels (M ill-conditioned),
    # and x and S take the same step
    final, _ = _evaluate(op, adjoint, Y, rpt, rd, best.dx)
    return final._replace(steps=best.steps) if final.error < first.error else first


def _evaluate(
    op: Callable[[np.ndarray], list[np.ndarray]],
    adjoint: Callable[[list[np.ndarray]], np.ndarray],
    Y: list[np.ndarray],
    rpt: list[np.ndarray],
    rd: np.ndarray,
    dx: np.ndarray,
) -> tuple[Refined, np.ndarray]:
    """The direction of ``dx`` (no steps) and its residual ``b - M dx = adjoint(dZ~) - rd``."""
    dSt = [q + r for q, r in zip(op(dx), rpt, strict=True)]
    dZt = [y - s for y, s in zip(Y, dSt, strict=True)]
    res = adjoint(dZt) - rd
    return Refined(dx, dSt, dZt, float(np.linalg.norm(res)), 0), res
