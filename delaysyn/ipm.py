"""A primal-dual interior-point method for LMI problems with few unknowns.

Solves the block-diagonal LMI problem

    minimise    c' x
    subject to  S_b = F_b0 + sum_k x_k F_bk  >= 0   for every block b,

and its dual ``max -sum_b <F_b0, Z_b>`` s.t. ``sum_b <F_bk, Z_b> = c_k``, ``Z_b >= 0``,
with the Nesterov-Todd scaling and Mehrotra's predictor-corrector, from an
infeasible start (the textbook method of SDPT3 and CVXOPT's ``conelp``;
Todd, Toh and Tutuncu, SIAM J. Optim. 8 (1998); Vandenberghe, "The CVXOPT
linear and quadratic cone program solvers", 2010, sections 2-4), and Gondzio's
centrality correctors (:mod:`delaysyn.ipm_steps`).

Why delaysyn has its own: Theorem 1 has few scalar unknowns (188 for
Example 4.1) and one large LMI (47 x 47).  Clarabel factors a dense
(k(k+1)/2)^2 block for each such cone at every iteration (4-6 s here);
SDPA forms the small N x N Schur complement (0.4 s) but stops early with a
Cholesky breakdown and returns gammas up to 7e-4 too large (measured in
``bench/solvers.py``).  Here:

* the Schur complement ``M_ij = sum_b tr(F_bi W_b F_bj W_b)`` is formed from the
  structure of the data (:mod:`delaysyn.sdp_structure`: sparse coefficients, and the
  Kronecker form of a symmetric matrix variable such as P, from small Gram matrices)
  and factored by Cholesky, Jacobi-scaled and, at a degenerate optimum, regularised;
  each Newton direction is refined by conjugate gradients against the exact operators
  (:mod:`delaysyn.ipm_krylov`), and where it stays
  inaccurate (and the problem is small enough) it is solved again through a QR
  factorisation of the dense ``B'``, ``B_k = svec(R^-1 F_k R^-T)`` (cond(B) instead
  of cond(B)^2), or an SVD, and so is every later direction of the run;
* once ``F(x)`` is positive definite the slack is set to ``F(x)`` exactly, and
  the best primal point is returned (an upper bound the caller re-checks); from
  then on the primal and the dual step have lengths of their own (until then one
  length serves both, so that the primal residual falls with the dual one), and a
  primal ray (``c'd < 0``, ``A(d) >= 0``) ends the run as ``unbounded``;
* the duality gap is a real bound (:func:`_dual_bound`): dual guesses are made
  exactly dual feasible before weak duality is applied.

The result is never trusted by itself: the caller rebuilds every LMI from
``x`` (:mod:`delaysyn.certificate`) and, with ``--solver AUTO``, solves the
problem again with the next installed solver when the certificate fails or the
gap is too large (docs/solvers.md).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delaysyn.blas import numpy_single_thread, single_thread_blas
from delaysyn.ipm_dual import _dual_bound, _dual_polish, _weighted_correction
from delaysyn.ipm_krylov import SchurSolver
from delaysyn.ipm_linalg import (
    _dense_solver,
    _gram_factor,
    _gram_solve,
    _is_pd,
    _jacobi,
    _schur_solver,
    _single_solver,
    _sym,
)
from delaysyn.ipm_scaling import _nt_scaling
from delaysyn.ipm_steps import _is_ray, _Newton, _predictor_corrector, _scaled_adjoint, _step_in_cone
from delaysyn.ipm_steps import _lengths as _lengths  # (re-exported)
from delaysyn.ipm_steps import _split_fraction as _split_fraction  # (re-exported)
from delaysyn.sdp_structure import Structure


@dataclass
class IPMResult:
    """Outcome of :func:`solve_lmi`."""

    status: str  # "optimal", "optimal_inaccurate", "infeasible", "unbounded", "user_limit", "solver_error"
    x: np.ndarray
    primal: float  # c' x
    dual: float  # -sum <F0, Z>
    iterations: int
    gap: float  # relative duality gap |primal - dual| / max(1, |primal|)
    pres: float  # relative primal residual
    dres: float  # relative dual residual
    time: float
    message: str = ""
    feasible: bool = False  # x is primal feasible (F(x) >= 0 was met exactly at some iterate)
    history: list[tuple[float, float, float, float]] | None = None  # (c'x, gap, pres, dres) per iteration
    Z: list[np.ndarray] | None = None  # one per block: the dual matrices of the best bound (A*(Z) = c),
    # else the last dual iterate (a Farkas direction when infeasible; re-checked by certificate.farkas)
    phases: dict[str, float] = field(default_factory=dict)  # seconds in each part of the method (PHASES)
    Z_iterate: list[np.ndarray] | None = None  # the last dual iterate (positive definite)

    @property
    def candidates(self) -> list[list[np.ndarray]]:
        """The Farkas directions to re-check: the best bound's dual matrices and the last dual iterate.

        The first is exactly dual feasible but may keep a small negative part; the second is
        positive definite with a small residual.  Which makes the stronger certificate depends
        on the rounding of the last iterations, so the caller re-checks both.
        """
        return [z for z in (self.Z, self.Z_iterate) if z is not None]


#: The parts of the method timed in :attr:`IPMResult.phases`: setting up the structure of the
#: data, forming the Schur complement, factoring it, the dense fallback (B and its QR), the
#: dual bounds; what is left of ``time`` is the rest of the iterations (scaling, steps).
PHASES = ("setup", "schur", "factor", "dense", "bounds")


class _Clock(dict):
    """Seconds per phase, summed over the calls of :meth:`time`."""

    def time(self, phase: str, fn: Any, *args: Any) -> Any:
        t = time.perf_counter()
        try:
            return fn(*args)
        finally:
            self[phase] = self.get(phase, 0.0) + time.perf_counter() - t


@dataclass(frozen=True)
class Options:
    max_iter: int = 80
    tol_gap: float = 2e-7  # relative gap between the best feasible c'x and the best dual bound
    tol_feas: float = 1e-9
    tol_inaccurate: float = 1e-6  # below this gap the result is "optimal_inaccurate"
    tol_dual_bound: float = 1e-5  # dual iterates with a larger relative residual give no bound
    refine: int = 12  # at most this many conjugate-gradient steps refining each Newton direction
    exact_slack: bool = True  # S = F(x) as soon as F(x) is positive definite
    init_s: float = 3.0  # initial slack: least-squares S + (init_s + shift) I  (docs/solvers.md)
    init_z: float = 3.0  # initial dual: least-squares Z + (init_z + shift) I
    threads_from: float = 2e7  # one BLAS thread below this many entries in the F_k (threads cost more)
    polish_from: float = 1e-6  # polish the dual once an iteration gains less than this (relative) ...
    polish_every: int = 1  # ... and at most every this many iterations
    time_limit: float | None = None  # seconds; then the status is "user_limit"
    dense_limit: float = 5e9  # the dense QR of B' as the fallback of an inaccurate step up to N^2 m flops
    farkas: float = 1e-9  # infeasible when trace-normalised Z has |A*Z| <= farkas * (-<F0, Z>) ...
    farkas_trace: float = 1e12  # ... and tr Z has grown past this, with no feasible x found
    stall: int = 4  # stop when the best iterate has not improved for this many iterations
    step: float = 0.99  # fraction of the distance to the boundary, one length for both (x infeasible)
    split: bool = True  # once x is feasible: primal and dual lengths of their own (_split_fraction)
    correctors: int = 2  # at most this many centrality correctors per iteration (0: Mehrotra's alone)
    single_from: int = 1500  # M of this many unknowns or more is factored in single precision first


def _scale(v: float) -> float:
    """Denominator of the relative gaps: |v|, floored at 1e-10 (gamma^2 = 1.7e-5 occurs in Example 4.2)."""
    return max(abs(v), 1e-10)


def solve_lmi(
    c: np.ndarray,
    F0: list[np.ndarray],
    F: list[np.ndarray],
    options: Options | None = None,
    groups: Sequence[tuple[int, int]] = (),
) -> IPMResult:
    """Minimise ``c'x`` subject to ``F0[b] + sum_k x_k F[b][k] >= 0`` for every block ``b``.

    Parameters
    ----------
    c
        The objective, length N.
    F0
        The constant term of each block, ``(k_b, k_b)`` symmetric.
    F
        The coefficients of each block, ``(N, k_b, k_b)``, each slice symmetric.
    options
        The settings.
    groups
        ``(lo, p)`` of the symmetric p x p matrix variables among the unknowns (their upper
        triangles, row by row, from unknown ``lo``): the Schur complement uses their Kronecker
        structure where the data has it (:mod:`delaysyn.sdp_structure`).
    """
    opt = options or Options()
    size = sum(np.size(f) for f in F)
    if size < opt.threads_from:
        with single_thread_blas():
            return _solve(c, F0, F, opt, groups)
    with numpy_single_thread():  # the cores for scipy's factorisation of M, numpy's BLAS on one
        return _solve(c, F0, F, opt, groups)


@dataclass
class _Scaled:
    """The problem with every unknown's coefficient of unit Frobenius norm (``x = d * xs``)."""

    c: np.ndarray  # the scaled objective c * d
    F0: list[np.ndarray]  # the constant terms, symmetrised
    structure: Structure  # the scaled coefficients d_k F_k, sparse and by structure
    d: np.ndarray  # the column scaling
    nu: int  # the order of the cone (sum of the block sizes)
    nF0: float  # ||F0||_F
    nc: float  # ||c * d||
    R0: Any  # the factor of B0 B0' (ipm_linalg._gram_factor), B0 the stacked vec(F_k)
    clock: _Clock = field(default_factory=_Clock)  # the time of each phase
    regularised: list[float] = field(default_factory=lambda: [0.0])  # the Cholesky's last delta
    dense: bool = False  # the dense fallback was needed: every later direction is solved by it
    double: bool = False  # a single-precision factor of M was not accurate enough: double from then on

    def A(self, x: np.ndarray) -> list[np.ndarray]:
        """``sum_k x_k F_k``, per block."""
        return self.structure.A(x)

    def At(self, Z: list[np.ndarray]) -> np.ndarray:
        """The adjoint: ``(sum_b <F_bk, Z_b>)_k``."""
        return self.structure.At(Z)


@dataclass
class _Residuals:
    """The residuals and objective values of one iterate."""

    rp: list[np.ndarray]  # F0 + A x - S, per block
    rd: np.ndarray  # c - A*(Z)
    mu: float  # <S, Z> / nu
    pobj: float
    dobj: float
    pres: float  # relative primal residual (0 when S = F(x) exactly)
    dres: float  # relative dual residual
    gap: float  # relative raw gap |pobj - dobj|


@dataclass
class _Best:
    """The best primal point and dual bound found so far."""

    p: float = np.inf  # the least c'x over primal-feasible iterates
    x: np.ndarray | None = None  # its point
    S: list[np.ndarray] = field(default_factory=list)  # F(x) at that point
    lower: float = -np.inf  # the best dual bound (_dual_bound)
    dres: float = np.inf  # the dual residual of the guess behind it
    Z: list[np.ndarray] | None = None  # its corrected dual matrices
    last_gain: int = 0  # the last iteration that improved p or lower
    last_polish: int = -10  # the last iteration that polished the dual
    fallback: tuple | None = None  # the best iterate by residuals, if no primal-feasible one is found

    def take_bound(self, bound: tuple[float, float, list[np.ndarray]]) -> bool:
        """Keep ``(lower, dres, Z)`` if it improves the bound; whether it did."""
        if bound[0] > self.lower:
            self.lower, self.dres, self.Z = bound
            return True
        return False


def _scaled_problem(
    c: np.ndarray, F0: list[np.ndarray], F: list[np.ndarray], groups: Sequence[tuple[int, int]] = ()
) -> _Scaled:
    """Symmetrise the data, scale the unknowns and store the coefficients by their structure.

    Parameters
    ----------
    c, F0, F, groups
        The problem, as for :func:`solve_lmi`.

    Returns
    -------
    _Scaled
        The scaled problem.
    """
    c = np.asarray(c, dtype=float)
    F0 = [_sym(np.asarray(f, dtype=float)) for f in F0]
    F = [np.asarray(f, dtype=float) for f in F]
    structure = Structure(F, c.size, list(groups))  # the symmetric parts of the slices
    norms = np.sqrt(sum(np.asarray(b.sparse.multiply(b.sparse).sum(1)).ravel() for b in structure.blocks))
    d = 1.0 / np.where(norms > 0, norms, 1.0)
    structure.rescale(d)
    cs = c * d
    # B0 B0' = R0' R0, B0 the stacked vec(F_k): full row rank (the unknowns are independent)
    R0 = _gram_factor(structure.schur([np.eye(f.shape[0]) for f in F0], lower=True))
    return _Scaled(
        c=cs,
        F0=F0,
        structure=structure,
        d=d,
        nu=sum(f.shape[0] for f in F0),
        nF0=np.sqrt(sum(np.sum(f * f) for f in F0)),
        nc=np.linalg.norm(cs),
        R0=R0,
    )


def _initial_point(P: _Scaled, opt: Options) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Least-squares x and Z, shifted into the cone (Vandenberghe 2010, section 4).

    Parameters
    ----------
    P
        The scaled problem.
    opt
        The settings (``init_s``, ``init_z``).

    Returns
    -------
    x, S, Z
        The starting point, with S and Z positive definite.
    """
    x = -_gram_solve(P.R0, P.At(P.F0))
    S = [f0b + ab for f0b, ab in zip(P.F0, P.A(x), strict=True)]
    Z = [_sym(z) for z in P.A(_gram_solve(P.R0, P.c))]
    shift_s = max(0.0, -min(np.linalg.eigvalsh(s)[0] for s in S))
    shift_z = max(0.0, -min(np.linalg.eigvalsh(s)[0] for s in Z))
    S = [s + (opt.init_s + shift_s) * np.eye(s.shape[0]) for s in S]
    Z = [s + (opt.init_z + shift_z) * np.eye(s.shape[0]) for s in Z]
    return x, S, Z


def _residuals(
    P: _Scaled, x: np.ndarray, S: list[np.ndarray], Z: list[np.ndarray], s_exact: bool
) -> _Residuals:
    """The residuals, complementarity and objective values of the iterate ``(x, S, Z)``.

    Parameters
    ----------
    P
        The scaled problem.
    x, S, Z
        The iterate.
    s_exact
        Whether ``S = F(x)`` exactly (then the primal residual is 0).

    Returns
    -------
    _Residuals
        Its residuals.
    """
    rp = [f0b + ab - s for f0b, ab, s in zip(P.F0, P.A(x), S, strict=True)]  # F0 + A x - S
    rd = P.c - P.At(Z)
    mu = sum(np.sum(s * z) for s, z in zip(S, Z, strict=True)) / P.nu
    pobj = float(P.c @ x)
    dobj = -float(sum(np.sum(f * z) for f, z in zip(P.F0, Z, strict=True)))
    pres = 0.0 if s_exact else np.sqrt(sum(np.sum(r * r) for r in rp)) / (1 + P.nF0)
    dres = np.linalg.norm(rd) / (1 + P.nc)
    gap = abs(pobj - dobj) / _scale(pobj)
    return _Residuals(rp, rd, mu, pobj, dobj, pres, dres, gap)


def _update_bounds(
    P: _Scaled,
    best: _Best,
    it: int,
    x: np.ndarray,
    S: list[np.ndarray],
    Z: list[np.ndarray],
    r: _Residuals,
    s_exact: bool,
    opt: Options,
) -> None:
    """Record a primal-feasible iterate as an upper bound and dual guesses as lower bounds.

    Any primal-feasible x is an upper bound (the caller's certificate re-checks it); a dual
    Z, corrected to ``A*(Z) = c`` exactly, gives a lower bound by weak duality
    (:func:`_dual_bound`).  Once the primal value has settled, guesses from complementarity
    (:func:`_dual_polish`) are tried too.

    Parameters
    ----------
    P
        The scaled problem.
    best
        The best bounds so far, updated in place.
    it
        The iteration number.
    x, S, Z
        The iterate.
    r
        Its residuals.
    s_exact
        Whether ``S = F(x)`` exactly.
    opt
        The settings.
    """
    # (the iterate's own bound is worth computing only once its raw gap is small)
    near = np.isfinite(best.p) and (best.p - r.dobj) <= 1e-3 * _scale(best.p)
    candidates = [Z] if r.dres <= opt.tol_dual_bound and near else []
    if s_exact and r.pobj < best.p:
        if r.pobj < best.p - 1e-12 * _scale(r.pobj):
            best.last_gain = it
        step_gain = (best.p - r.pobj) / _scale(r.pobj)
        best.p, best.x = r.pobj, x.copy()
        best.S = S  # = F(best.x) exactly (s_exact)
        if step_gain < opt.polish_from and it - best.last_polish >= opt.polish_every:
            # the primal value has settled: try to close the gap from complementarity
            weighted = _weighted_correction(best.S, P.structure)
            for cand in _dual_polish(P, best.x):
                if best.take_bound(_dual_bound(cand, P, best.S, weighted)):
                    best.last_gain = it
            if not candidates:
                candidates.append(Z)  # the iterate itself (plain correction, below)
            best.last_polish = it
    if best.x is not None:
        for cand in candidates:
            bound = _dual_bound(cand, P, best.S)
            gain = bound[0] > best.lower + 1e-12 * _scale(bound[0])
            if best.take_bound(bound) and gain:
                best.last_gain = it


def _stopping(
    P: _Scaled, best: _Best, it: int, Z: list[np.ndarray], r: _Residuals, opt: Options, t0: float
) -> tuple[str, str] | None:
    """``(status, message)`` if the method stops at this iterate, else None.

    It stops when the best bounds meet (``optimal``), on a Farkas certificate of primal
    infeasibility (``infeasible``), at the time limit (``user_limit``), or when the best
    iterate has not improved for ``opt.stall`` iterations.

    Parameters
    ----------
    P
        The scaled problem.
    best
        The best bounds so far.
    it
        The iteration number.
    Z
        The dual iterate.
    r
        The residuals of the iterate.
    opt
        The settings.
    t0
        The start time (``time.perf_counter``).

    Returns
    -------
    tuple of str or None
        The status and message of a stop.
    """
    if np.isfinite(best.p) and (best.p - best.lower) <= opt.tol_gap * _scale(best.p):
        return "optimal", ""
    # Primal infeasibility (Farkas): Z >= 0 with A*(Z) ~ 0 and <F0, Z> < 0 means no x has F(x) >= 0.
    tz = sum(np.trace(zb) for zb in Z)
    far_b = -r.dobj / tz
    eps_f = np.linalg.norm(P.c - r.rd) / tz
    # (any x with F(x) >= 0 then has ||x|| >= -far_b / eps_f.  A problem whose solution is merely
    # large also has a large Z: measured, eps_f / |far_b| = 1e-8 and tr Z = 5e8 at gamma = 1e4,
    # against 3e-11 and tr Z > 1e12 from iteration ~40 on an infeasible Table-2-like interval)
    if best.x is None and tz >= opt.farkas_trace and far_b < -1e-9 and eps_f <= opt.farkas * -far_b:
        return "infeasible", f"Farkas certificate: <F0, Z>/tr Z = {far_b:.2e}"
    if opt.time_limit is not None and time.perf_counter() - t0 > opt.time_limit:
        return "user_limit", "time limit"
    if np.isfinite(best.p) and it - best.last_gain > opt.stall:
        return "solver_error", f"no progress in {opt.stall} iterations"
    return None


#: No centrality correctors once x is feasible and the iterate's raw relative gap is below this.
CORRECTORS_UNTIL = 1e-4


def _newton_system(
    P: _Scaled, Rinv: list[np.ndarray], lam: list[np.ndarray], r: _Residuals, opt: Options
) -> _Newton:
    """The Newton system in the scaled space: the congruences ``R^-1 F_k R^-T`` and the Schur solver.

    Parameters
    ----------
    P
        The scaled problem.
    Rinv, lam
        The Nesterov-Todd scaling (:func:`_nt_scaling`).
    r
        The residuals of the iterate.
    opt
        The settings (``refine``, ``correctors``).

    Returns
    -------
    _Newton
        The system, for any complementarity right-hand side.  It allows ``opt.correctors``
        centrality correctors until the Schur complement needs a regularisation (or fails), or
        x is feasible with a raw gap below :data:`CORRECTORS_UNTIL`, and none from then on: near
        the optimum they add the error of more solves to steps that are long anyway (measured:
        with them phase 1 on Gu's example at [0.1999, 0.1999], degree 2, stalls at a gap of
        1.0e-6, and meets 1e-6 in 20 iterations without; on Example 4.2 without feedthrough
        their last iterates' mu, solved to the limit, are 1e-8 less accurate: the dual gradient
        in ``tests/test_direct.py`` agrees with central differences to 1.4e-4 instead of 3.3e-5).
    """
    rpt = [Ri @ rb @ Ri.T for Ri, rb in zip(Rinv, r.rp, strict=True)]
    floor = 0.1 * opt.tol_gap * (1 + P.nc)  # unit-norm coefficients: below the tolerances
    dense_ok = P.structure.dense_cost() <= opt.dense_limit

    def accurate() -> Any:
        P.dense = True  # from now on: M only grows more ill-conditioned towards the optimum
        return P.clock.time("dense", _dense_solver, P.structure, Rinv)

    def correctors() -> int:
        if P.regularised[0] > 0.0 or (r.pres == 0.0 and r.gap < CORRECTORS_UNTIL):
            return 0  # (the delta only grows in a run)
        return opt.correctors

    if dense_ok and P.dense:  # the structured step was not accurate enough at an earlier iterate
        return _Newton(lam, Rinv, rpt, P.structure, accurate(), r.rd, opt.refine, None, floor, correctors())
    M = P.clock.time("schur", P.structure.schur, Rinv, True)  # its lower triangle
    if P.structure.N >= opt.single_from and not (P.double or P.regularised[0] > 0.0):
        single = _single_newton(P, M, Rinv, lam, rpt, r, opt, floor, correctors())
        if isinstance(single, _Newton):
            return single
        schur = P.clock.time("factor", _schur_solver, M, P.regularised, single)  # (M scaled by it)
    else:
        schur = P.clock.time("factor", _schur_solver, M, P.regularised)
    if schur is None:  # not positive definite even regularised
        if not dense_ok:
            raise np.linalg.LinAlgError("the Schur complement is not positive definite")
        return _Newton(lam, Rinv, rpt, P.structure, accurate(), r.rd, opt.refine, None, floor, 0)
    fallback = accurate if dense_ok else None
    solve = _structured(P, Rinv, schur)
    return _Newton(lam, Rinv, rpt, P.structure, solve, r.rd, opt.refine, fallback, floor, correctors())


def _structured(P: _Scaled, Rinv: list[np.ndarray], schur: Any) -> SchurSolver:
    """``(Y, v) -> M^-1 (<R^-1 F_k R^-T, Y>_k - v)`` and ``r -> M^-1 r`` from the solver ``schur``."""

    def solve(Y: list[np.ndarray], v: np.ndarray) -> np.ndarray:
        return schur(_scaled_adjoint(P.structure, Rinv, Y) - v)

    return SchurSolver(solve, schur)


def _single_newton(
    P: _Scaled, M: np.ndarray, Rinv: list, lam: list, rpt: list, r: _Residuals, opt: Options, floor: float,
    correctors: int,
) -> _Newton | np.ndarray:
    """The Newton system from a single-precision factor of M, its double-precision one to fall back on.

    M is Jacobi-scaled in place (:func:`_jacobi`).  A direction whose refined error is above the
    threshold of :meth:`_Newton.direction` is solved again with the double-precision factor of
    the same M, and from then on the run factors M in double precision (``P.double``: M only
    grows more ill-conditioned towards the optimum); so it does once the single-precision factor
    breaks down, and then the scaling M got is returned instead, for the caller's factor.
    Measured, the directions refined by conjugate gradients: the first 7 of 11 iterations at
    n = 8 (2837 unknowns) and 6 of 12 at n = 10, until ``spotrf`` breaks down (without the
    refinement, ``refine = 0``: 6 and 5, the last with a double-precision factor too), gammas to 3e-9.
    """
    s = _jacobi(M)
    single = P.clock.time("factor", _single_solver, M, s)
    if single is None:
        P.double = True
        return s

    def double() -> Any:
        P.double = True
        schur = P.clock.time("factor", _schur_solver, M, P.regularised, s)
        return _structured(P, Rinv, schur if schur is not None else single)

    solve = _structured(P, Rinv, single)
    return _Newton(lam, Rinv, rpt, P.structure, solve, r.rd, opt.refine, double, floor, correctors)


def _final_bounds(P: _Scaled, best: _Best, Z: list[np.ndarray], status: str, message: str, opt: Options):
    """The last try at closing the gap, from complementarity and the last dual iterate.

    Parameters
    ----------
    P
        The scaled problem.
    best
        The best bounds, updated in place.
    Z
        The last dual iterate.
    status, message
        The status and message of the stop.
    opt
        The settings.

    Returns
    -------
    status, message
        Updated: ``optimal`` when the bounds now meet.
    """
    if best.x is not None and status not in ("optimal", "infeasible", "unbounded", "user_limit"):
        weighted = _weighted_correction(best.S, P.structure)
        for cand in [*_dual_polish(P, best.x), Z]:
            best.take_bound(_dual_bound(cand, P, best.S, weighted))
        if best.p - best.lower <= opt.tol_gap * _scale(best.p):
            status, message = "optimal", ""
    return status, message


def _result(
    P: _Scaled,
    best: _Best,
    Z: list[np.ndarray],
    status: str,
    message: str,
    it: int,
    history: list,
    t0: float,
    opt: Options,
) -> IPMResult:
    """The :class:`IPMResult` of the best point found (else of the best iterate by residuals).

    Parameters
    ----------
    P
        The scaled problem.
    best
        The best bounds.
    Z
        The last dual iterate (returned when no dual bound was found).
    status, message
        The status and message of the stop.
    it
        The number of iterations.
    history
        ``(c'x, gap, pres, dres)`` per iteration.
    t0
        The start time.
    opt
        The settings.

    Returns
    -------
    IPMResult
        The outcome, with x unscaled.
    """
    if best.x is not None:
        xb, pobj, dobj, pres, dres = best.x, best.p, best.lower, 0.0, best.dres
        gap = (best.p - best.lower) / _scale(best.p)
        if status == "solver_error" and gap <= opt.tol_inaccurate:
            status = "optimal_inaccurate"
    else:
        _, xb, pobj, dobj, gap, pres, dres = best.fallback
    return IPMResult(
        status=status,
        x=xb * P.d,
        primal=pobj,
        dual=dobj,
        iterations=it,
        gap=gap,
        pres=pres,
        dres=dres,
        time=time.perf_counter() - t0,
        message=message,
        feasible=best.x is not None,
        history=history,
        phases={k: P.clock.get(k, 0.0) for k in PHASES},
        Z=best.Z if best.Z is not None else Z,
        Z_iterate=Z,
    )


def _solve(
    c: np.ndarray, F0: list[np.ndarray], F: list[np.ndarray], opt: Options, groups: Sequence[tuple[int, int]]
) -> IPMResult:
    """The iterations of :func:`solve_lmi` (BLAS threads already set).

    Parameters
    ----------
    c, F0, F, groups
        The problem, as for :func:`solve_lmi`.
    opt
        The settings.

    Returns
    -------
    IPMResult
        The outcome.
    """
    t0 = time.perf_counter()
    P = _scaled_problem(c, F0, F, groups)
    x, S, Z = _initial_point(P, opt)
    P.clock["setup"] = time.perf_counter() - t0
    history: list[tuple[float, float, float, float]] = []
    status, message, it = "solver_error", "iteration limit", 0
    best = _Best()
    s_exact = False  # S = F(x) exactly: x is primal feasible
    for it in range(1, opt.max_iter + 1):
        r = _residuals(P, x, S, Z, s_exact)
        history.append((r.pobj, r.gap, r.pres, r.dres))
        score = max(r.gap, r.pres, r.dres)
        if best.fallback is None or score < best.fallback[0]:
            best.fallback = (score, x.copy(), r.pobj, r.dobj, r.gap, r.pres, r.dres)
        if s_exact and not np.any(P.c):  # a feasibility problem: any feasible point is the answer
            best.p, best.x, best.lower = 0.0, x.copy(), 0.0
            status, message = "optimal", ""
            break
        P.clock.time("bounds", _update_bounds, P, best, it, x, S, Z, r, s_exact, opt)
        stop = _stopping(P, best, it, Z, r, opt, t0)
        if stop is not None:
            status, message = stop
            break
        try:
            Rs, Rinv, lam = _nt_scaling(S, Z)
        except np.linalg.LinAlgError:
            message = "lost positive definiteness"
            break
        try:
            newton = _newton_system(P, Rinv, lam, r, opt)
        except np.linalg.LinAlgError as exc:  # M not positive definite even regularised: the best point
            message = str(exc)
            break
        split = opt.split and s_exact
        dx, dSt, dZt, alpha, reach = _predictor_corrector(newton, lam, r.mu, P.nu, opt, split)
        if split and np.isinf(reach) and _is_ray(P, dx):
            status, message = "unbounded", "a primal ray: c'd < 0 and A(d) >= 0 from a feasible x"
            break
        if not np.all(np.isfinite(dx)):
            message = "the Newton direction is not finite"
            break
        dS = [R @ ds @ R.T for R, ds in zip(Rs, dSt, strict=True)]
        dZ = [Ri.T @ dz @ Ri for Ri, dz in zip(Rinv, dZt, strict=True)]
        stepped = _step_in_cone(S, Z, dS, dZ, alpha)
        if stepped is None:
            message = "lost positive definiteness"
            break
        S, Z, (alpha, alpha_d) = stepped
        x = x + alpha * dx
        if opt.exact_slack or (1 - alpha) * r.pres <= opt.tol_feas:
            # S = F(x) exactly as soon as F(x) is in the cone, so rounding cannot drift it away
            exact = [f0b + ab for f0b, ab in zip(P.F0, P.A(x), strict=True)]
            s_exact = all(_is_pd(s) for s in exact)
            if s_exact:
                S = exact
        if min(alpha, alpha_d) < 1e-8:
            message = "step too short"
            break
    status, message = P.clock.time("bounds", _final_bounds, P, best, Z, status, message, opt)
    return _result(P, best, Z, status, message, it, history, t0, opt)


#: Phase 1's relative gap on t* (at least): its answers are the sign of t* and the dual direction.
PHASE1_GAP = 1e-6


@dataclass
class Phase1Result:
    """Outcome of :func:`phase1`: the largest margin ``t`` of the LMIs and its dual."""

    t: float  # max_x min_b lambda_min(F_b(x)) (capped at 1); -inf when the IPM found no point
    x: np.ndarray  # the point with that margin (strictly feasible for the LMIs when t > 0)
    Z: list[np.ndarray] | None  # the dual blocks of the LMIs (without the cap's): a Farkas direction if t < 0
    result: IPMResult
    Z_iterate: list[np.ndarray] | None = None  # the last dual iterate's blocks of the LMIs

    @property
    def candidates(self) -> list[list[np.ndarray]]:
        """The Farkas directions to re-check, as :attr:`IPMResult.candidates` (the LMIs' blocks)."""
        return [z for z in (self.Z, self.Z_iterate) if z is not None]


def phase1(
    F0: list[np.ndarray],
    F: list[np.ndarray],
    options: Options | None = None,
    groups: Sequence[tuple[int, int]] = (),
) -> Phase1Result:
    """The phase-1 problem of ``F0[b] + sum_k x_k F[b][k] >= 0``: maximise t s.t. ``F_b(x) >= t I``, t <= 1.

    It has a strictly feasible point (any x, t small enough) and a bounded optimum
    (t <= 1), whether the LMIs are feasible or not.  (Measured: it converges in 10-25
    iterations on Gu's example; on Example 4.1 it stalls at a gap of 2e-5, docs/solvers.md.)
    Its dual is ``min sum_b <F_b0, Z_b> + s`` s.t. ``sum_b <F_bk, Z_b> = 0``,
    ``sum_b tr Z_b + s = 1``, ``Z, s >= 0``: at an optimum with ``t* < 0`` the blocks ``Z_b``
    are a Farkas certificate of the LMIs' infeasibility (``<F0, Z> <= t* - s < 0``); with
    ``t* > 0`` the point ``x`` is strictly feasible.

    Parameters
    ----------
    F0, F
        The LMIs, as for :func:`solve_lmi`.
    options, groups
        As for :func:`solve_lmi`.
    """
    opt = options or Options()
    opt = Options(**{**vars(opt), "tol_gap": max(opt.tol_gap, PHASE1_GAP)})
    N = F[0].shape[0] if F else 0
    Fp = [np.concatenate([f, -np.eye(f.shape[1])[None]]) for f in F]  # F_b(x) - t I
    cap = np.zeros((N + 1, 1, 1))
    cap[N, 0, 0] = -1.0  # 1 - t >= 0
    c = np.zeros(N + 1)
    c[N] = -1.0  # maximise t
    res = solve_lmi(c, [*F0, np.ones((1, 1))], [*Fp, cap], opt, groups)
    t = float(res.x[N]) if res.feasible else -np.inf
    Z = res.Z[: len(F0)] if res.Z is not None else None
    last = res.Z_iterate[: len(F0)] if res.Z_iterate is not None else None
    return Phase1Result(t=t, x=res.x[:N], Z=Z, result=res, Z_iterate=last)
