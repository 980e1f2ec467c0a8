"""The direct method: quasi-Newton descent on gamma*(K), Theorem 1's optimal gamma at a fixed gain.

For a fixed K the conditions (33)-(35) are LMIs in the decision matrices and
``mu = gamma^2``; their optimal value ``mu*(K)`` is what Theorem 1 certifies
for that gain.  Only (35) contains K, and it is affine in K for fixed decision
matrices (K enters through the rows (20)-(23) of the closed loop (19)).  With
the optimal primal-dual pair of the SDP, the envelope theorem gives

    d mu* / dK_ij = <Z_(35), d(35) / dK_ij>

(the Lagrangian is ``mu - sum_b <Z_b, F_b>`` with ``F_(35) = -(35) - margin I``),
where ``Z_(35) >= 0`` is the dual matrix of (35) returned by the solver and
``d(35)/dK_ij`` is the coefficient of K_ij in (35) built with the decision
matrices fixed at the optimum (one pass of the builders on an
:class:`~delaysyn.lmi.affine.Affine` K, exact since (35) is affine in K).

:func:`descend` minimises ``f(K) = log mu*(K)`` by BFGS with an Armijo
backtracking line search in which a trial gain counts only when its Theorem 1
certificate holds: every accepted iterate is certified and gamma never goes up.
``mu*`` is neither convex nor everywhere differentiable in K: where the dual
solution is not unique the dual gradient is only one element of the (Clarke)
subdifferential.  The line search then
fails along the BFGS direction; the method restarts once from steepest descent
and stops when that fails too, reporting why (docs/synthesis.md, "Direct method").
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delaysyn import lemma_weight
from delaysyn.lmi import affine
from delaysyn.lmi import theorem1 as th1
from delaysyn.lmi.closed_loop import ClosedLoop, closed_loop
from delaysyn.lmi.supply import SupplyMatrices
from delaysyn.model import Decomposition, Problem
from delaysyn.normalise import scale_output, scale_values

#: Armijo's sufficient-decrease constant.
ARMIJO = 1e-4
#: Backtracking: step factor and the largest number of halvings per line search.
BACKTRACK = 0.5
MAX_BACKTRACKS = 6
#: The first step (steepest descent) moves the gain by this fraction of (1 + ||K||_inf) at most.
FIRST_STEP = 0.25
#: No step moves the gain by more than this multiple of (1 + ||K||_inf).
MAX_STEP = 1.0
#: The descent stops after two consecutive steps that each lower gamma by less than this (relative).
GAMMA_TOL = 1e-5


def dual_gradient(
    cl: ClosedLoop, values: dict[str, Any], Z35: np.ndarray, J: SupplyMatrices, K: np.ndarray | None = None
) -> np.ndarray:
    """``d mu*/dK`` (p x n) = ``<Z_(35), d(35)/dK_ij>`` at the optimal pair (envelope theorem).

    Parameters
    ----------
    cl
        The closed loop (17)-(27).
    values
        The optimal decision matrices of Theorem 1 (P, Q1, ..., numbers).
    Z35
        The dual matrix of (35) (in the reduced coordinates of (35), as built).
    J
        The supply matrices (32) at the optimal mu (numbers).
    K
        The gain of the analysis: where the x'(t) terms of point delays, quadratic in K,
        are linearised (their tangent has the same value and gradient there).
    """
    p, n = cl.problem.p, cl.n
    V, _ = affine.variables({"K": ((p, n), False)})
    M = th1.lmi_35(cl, V["K"], th1.variables_from(values), J, K)  # affine in K: coefficients d(35)/dK_ij
    return np.einsum("kij,ij->k", M.coeffs[1:], np.asarray(Z35, float)).reshape(p, n)


@dataclass
class Point:
    """One evaluation of gamma*(K): the verified Theorem 1 analysis and the dual gradient."""

    K: np.ndarray
    gamma: float | None
    certified: bool
    status: str
    grad: np.ndarray | None = None  # d mu*/dK, p x n (None: no dual available)
    analysis: Any = None

    @property
    def mu(self) -> float:
        return float(self.gamma) ** 2 if self.gamma is not None else np.inf


@dataclass
class Objective:
    """``K -> Point``: Theorem 1 at K (the solver chain of :func:`delaysyn.analysis.analyse`, verified).

    Counts its evaluations and the time they took; ``deadline`` (a ``time.perf_counter`` value)
    makes a late evaluation return status ``timeout`` without solving.
    """

    problem: Problem
    dec: Decomposition
    cl: ClosedLoop
    J_of: Callable[[Any], SupplyMatrices]
    solver: str
    margin: float
    deadline: float | None = None
    evaluations: int = 0
    seconds: float = 0.0
    ipm_options: Any = None  # delaysyn.ipm.Options of the analyses (None: the defaults)
    max_gain: float | None = None  # every gain analysed is scaled into ||K||_2 <= max_gain

    def project(self, x: np.ndarray) -> np.ndarray:
        """The flat gain ``x`` scaled into the ball ``||K||_2 <= max_gain`` (unchanged without a bound)."""
        from delaysyn.synthesis_checks import project

        return project(x, (self.problem.p, self.problem.n), self.max_gain)

    def __call__(self, K: np.ndarray) -> Point:
        from delaysyn.analysis import analyse

        K = self.project(np.asarray(K, float).ravel()).reshape(self.problem.p, self.problem.n)
        if self.deadline is not None and time.perf_counter() > self.deadline:
            return Point(K=K, gamma=None, certified=False, status="timeout")
        t = time.perf_counter()
        an = analyse(
            self.problem, self.dec.r1, self.dec.r2, K, solver=self.solver, margin=self.margin,
            decomposition=self.dec, conservatism=False, ipm_options=self.ipm_options,
            proof=False,  # (a step of the search; the gain it returns is analysed and proven afresh)
        )  # fmt: skip
        self.evaluations += 1
        point = self.point(K, an)
        self.seconds += time.perf_counter() - t
        return point

    def point(self, K: np.ndarray, an: Any) -> Point:
        """The :class:`Point` of an analysis of K, with the dual gradient when it has a dual of (35).

        The dual is that of the problem solved, with the output scaled by ``s = an.sdp['gamma_scale']``
        (delaysyn.normalise): the gradient is taken there, at the normalised optimum, and
        ``mu* = s^2 mu'*`` gives ``d mu*/dK = s^2 d mu'*/dK``.
        """
        grad = None
        if an.certified and an.gamma is not None and "(35)" in an.duals and "mu" in an.values:
            s = float(an.sdp.get("gamma_scale", 1.0))
            if s == 1.0:
                cl = self.cl
            else:
                cl = closed_loop(*scale_output(self.problem, self.dec, s), lemma_weight=lemma_weight.factor)
            values = scale_values(an.values, s)
            J = self.J_of(float(values["mu"]))
            grad = s**2 * dual_gradient(cl, values, an.duals["(35)"], J, K)
        K = np.asarray(K, float)
        return Point(K=K, gamma=an.gamma, certified=an.certified, status=an.status, grad=grad, analysis=an)


@dataclass
class Descent:
    """The outcome of :func:`descend`: the best certified point and one row per accepted step."""

    best: Point
    rows: list[dict[str, Any]] = field(default_factory=list)
    stop: str = ""


def _direction(H: np.ndarray, g: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``-H g``, shortened to at most ``MAX_STEP (1 + ||x||_inf)``."""
    d = -H @ g
    cap = MAX_STEP * (1 + np.max(np.abs(x)))
    size = np.max(np.abs(d))
    return d * (cap / size) if size > cap else d


def line_search(
    f: Objective, x: np.ndarray, fx: float, g: np.ndarray, d: np.ndarray
) -> tuple[Point | None, int]:
    """Armijo backtracking on certified values: the first certified trial with sufficient decrease.

    Returns (the accepted point or None, the number of trials).  ``f`` is ``log mu*``.  With a
    ``max_gain`` the trial is projected into the ball and the decrease asked for is that of the
    projected step ``g'(P(x + t d) - x)``.
    """
    if not float(g @ d) < 0:
        return None, 0
    t = 1.0
    for k in range(MAX_BACKTRACKS + 1):
        x_t = f.project(x + t * d)
        slope = float(g @ (x_t - x))
        if not slope < 0:
            t *= BACKTRACK
            continue
        trial = f(x_t)
        if trial.status == "timeout":
            return None, k + 1
        if trial.certified and trial.gamma and trial.grad is not None:
            if np.log(trial.mu) <= fx + ARMIJO * slope:
                return trial, k + 1
        t *= BACKTRACK
    return None, MAX_BACKTRACKS + 1


def _row(it: int, p: Point, prev: Point, trials: int, evals: int, elapsed: float) -> dict[str, Any]:
    assert p.gamma is not None and prev.gamma is not None
    return {
        "iteration": it,
        "gamma": p.gamma,
        "K": p.K,
        "step": float(np.max(np.abs(p.K - prev.K)) / (1 + np.max(np.abs(prev.K)))),
        "relative_improvement": (prev.gamma - p.gamma) / prev.gamma,
        "certified": True,
        "status": p.status,
        "trials": trials,
        "evaluations": evals,
        "solve_time": p.analysis.timing.get("solve") if p.analysis is not None else None,
        "time_s": elapsed,
    }


def descend(
    f: Objective,
    start: Point,
    *,
    iterations: int,
    gamma_tol: float = GAMMA_TOL,
    callback: Callable[[dict[str, Any]], None] | None = None,
) -> Descent:
    """BFGS on ``log mu*(K)`` from the certified ``start``, with the Armijo line search on certified values.

    Parameters
    ----------
    f
        The objective (its ``deadline`` bounds the time).
    start
        A certified point with a gradient.
    iterations
        The largest number of accepted steps.
    gamma_tol
        Stop after two consecutive steps that each lower gamma by less than this (relative).
    callback
        Called with each accepted step's row.

    Returns
    -------
    Descent
        ``best`` is the last accepted (hence best) point; ``rows`` has {iteration, gamma, K,
        step, relative_improvement, certified, trials, evaluations, solve_time, time_s}.
    """
    t0 = time.perf_counter()
    out = Descent(best=start)
    if not (start.certified and start.gamma and start.grad is not None):
        out.stop = "start not certified or without a dual"
        return out
    x = start.K.ravel().copy()
    g = start.grad.ravel() / start.mu
    fx = float(np.log(start.mu))
    scale = FIRST_STEP * (1 + np.max(np.abs(x))) / max(np.max(np.abs(g)), 1e-300)
    H = scale * np.eye(x.size)
    fresh, small = True, 0  # fresh: H is the scaled identity (steepest descent)
    it = 0
    while it < iterations:
        trial, trials = line_search(f, x, fx, g, _direction(H, g, x))
        if trial is None:
            if f.deadline is not None and time.perf_counter() > f.deadline:
                out.stop = "time limit"
                break
            if fresh:
                out.stop = "line search failed along steepest descent (a local minimum or a kink)"
                break
            H, fresh = scale * np.eye(x.size), True  # restart from steepest descent
            continue
        it += 1
        x_new, g_new = trial.K.ravel(), trial.grad.ravel() / trial.mu
        s, y = x_new - x, g_new - g
        sy = float(s @ y)
        if sy > 1e-12 * np.linalg.norm(s) * np.linalg.norm(y):
            if fresh:  # Shanno-Phua scaling of the first update
                H = (sy / float(y @ y)) * np.eye(x.size)
            rho = 1.0 / sy
            V = np.eye(x.size) - rho * np.outer(s, y)
            H = V @ H @ V.T + rho * np.outer(s, s)
            scale = sy / float(y @ y)
            fresh = False
        row = _row(it, trial, out.best, trials, f.evaluations, time.perf_counter() - t0)
        out.rows.append(row)
        if callback:
            callback(row)
        out.best = trial
        x, g, fx = x_new, g_new, float(np.log(trial.mu))
        small = small + 1 if row["relative_improvement"] < gamma_tol else 0
        if small >= 2:
            out.stop = f"gamma improved by less than {gamma_tol:g} in two steps"
            break
    else:
        out.stop = "maximum number of iterations"
    return out
