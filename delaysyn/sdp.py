"""The solver layer: matrix conditions -> a solver -> numbers and a status.

Two paths, chained by :func:`solver_chain` (docs/solvers.md):

* the direct path, :func:`solve_affine`: conditions built on
  :class:`delaysyn.lmi.affine.Affine` unknowns, solved by :mod:`delaysyn.ipm`;
* the cvxpy path, :func:`solve`: the same conditions on cvxpy variables, solved by
  Clarabel (or any solver cvxpy has).

Strict inequalities ``sign * M > 0`` are imposed as ``sign * M >= margin * I``
on explicitly symmetric matrices (cvxpy's PSD constraint would otherwise use
the symmetric part of a non-symmetric expression silently).  The solver's
answer is never trusted by itself: :mod:`delaysyn.certificate` rebuilds
every condition from the returned numbers.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Default margin for strict LMIs (absolute, on the normalised problem: J1 = -I).
DEFAULT_MARGIN = 1e-7
#: ``AUTO``: delaysyn's own interior-point method (:mod:`delaysyn.ipm`) first, accepted
#: only when its certificate holds and its duality gap is small; otherwise the robust
#: path (MOSEK when cvxpy has it, then Clarabel).  See :func:`solver_chain`.
DEFAULT_SOLVER = "AUTO"
#: The solver of the robust path, and the one ``--solver`` names that are not ``AUTO`` or ``IPM`` go to.
ROBUST_SOLVER = "CLARABEL"
#: Our own solver's name (``--solver IPM``: the fast path alone, no fallback).
IPM = "IPM"
#: The fast path's gamma is accepted when its duality gap bounds it to this relative accuracy
#: (1 - sqrt(lower / upper) for mu = gamma^2): tighter than Clarabel's own error on these problems
#: (up to 1.5e-5 against SDPA-GMP, bench/solvers.py).
ACCEPT_GAP = 1e-5
#: For the steps of a synthesis (Theorem 2, Algorithm 1): the relative gap of the step's objective.
ACCEPT_GAP_STEP = 1e-4
#: Settings of delaysyn.ipm for the direct path (None: ``delaysyn.ipm.Options()``).
IPM_OPTIONS: Any = None


def gamma_gap(mu_gap: float) -> float:
    """The relative accuracy of gamma = sqrt(mu) proven by a relative gap ``mu_gap`` on mu."""
    return 1.0 - float(np.sqrt(max(0.0, 1.0 - mu_gap)))


def solver_chain(name: str | None) -> list[str]:
    """The solvers tried in turn for ``--solver name``.

    ``AUTO`` (the default) is ``[IPM, MOSEK, CLARABEL]``, MOSEK only when its
    Python package is installed (a MOSEK without a licence fails and the chain
    goes on).  Any other name forces that one solver.
    """
    name = (name or DEFAULT_SOLVER).upper()
    if name != "AUTO":
        return [name]
    import importlib.util

    chain = [IPM]
    if importlib.util.find_spec("mosek") is not None:  # without importing cvxpy (0.7 s)
        chain.append("MOSEK")
    return [*chain, ROBUST_SOLVER]


@dataclass
class SolveOutcome:
    """What the solver said, in the solver's own words, plus the numbers."""

    solver: str
    status: str  # "optimal", "optimal_inaccurate", "infeasible", "unbounded", "solver_error"
    values: dict[str, np.ndarray] = field(default_factory=dict)
    objective: float | None = None
    iterations: int | None = None
    solve_time: float = 0.0
    build_time: float = 0.0
    message: str = ""
    n_vars: int = 0
    lmi_sizes: dict[str, int] = field(default_factory=dict)
    attempts: int = 1
    solver_time: float | None = None  # the solver's own time (without cvxpy's compilation)
    gap: float | None = None  # estimated relative duality gap (our IPM only)
    farkas: dict[str, Any] | None = None  # the re-checked infeasibility certificate (check_infeasibility)
    farkas_duals: list[np.ndarray] = field(default_factory=list, repr=False)  # the cvxpy path's claimed
    # Farkas certificate: the dual value of each non-empty condition, in order (infeasible statuses)
    #: condition name -> its dual matrix Z >= 0 (Lagrangian ``c'x - sum <Z, sign M - margin I>``)
    duals: dict[str, np.ndarray] = field(default_factory=dict)


def solver_attempts(name: str) -> list[dict[str, Any]]:
    """The settings tried in turn for solver ``name`` until one returns a solution.

    Clarabel with its default settings fails ("solver_error") on the badly
    scaled Table 2 entry [1.32, 1.59] of Example 4.1; a larger static
    regularisation (1e-7 instead of 1e-8) solves it; with the default
    tolerances its point then violates (35) by more than the margin (the
    certificate says ``unverified``), so the second attempt also tightens the
    feasibility and gap tolerances to 1e-10 and refines the linear solves
    (measured: certified, gamma 25.97451). Each attempt is a fresh cvxpy problem:
    re-solving the same one after a failure gave a different, unverifiable point.
    """
    if name == "CLARABEL":
        return [
            {"max_iter": 300},
            {
                "max_iter": 300,
                "static_regularization_constant": 1e-7,
                "tol_feas": 1e-10,
                "tol_gap_abs": 1e-10,
                "tol_gap_rel": 1e-10,
                "iterative_refinement_reltol": 1e-16,
                "iterative_refinement_abstol": 1e-16,
                "iterative_refinement_max_iter": 50,
            },
        ]
    return [{}]


def solve(
    variables: dict[str, Any],
    conditions: dict[str, tuple[Any, int]],
    objective: Any = None,
    *,
    margin: float = DEFAULT_MARGIN,
    solver: str = ROBUST_SOLVER,
    extra_constraints: list[Any] | None = None,
    build_start: float | None = None,
    time_limit: float | None = None,
) -> SolveOutcome:
    """Solve ``min objective`` subject to ``sign * M >= margin I`` for every condition.

    Parameters
    ----------
    variables
        Name -> cvxpy variable; their values are returned in ``SolveOutcome.values``.
    conditions
        Name -> (symmetric matrix expression, sign), sign +1 for > 0, -1 for < 0.
    objective
        A scalar cvxpy expression to minimise, or None for a feasibility problem.
    time_limit
        Seconds for all attempts together (Clarabel's ``time_limit``); the status
        is then ``"user_limit"`` when the time runs out.
    """
    import cvxpy as cp

    t0 = build_start if build_start is not None else time.perf_counter()
    cons = []
    sizes = {}
    named = {}
    for name, (M, sign) in conditions.items():
        k = M.shape[0]
        sizes[name] = k
        if k == 0:
            continue
        cons.append(sign * M >> margin * np.eye(k))
        named[name] = cons[-1]
    n_lmi = len(cons)
    cons += list(extra_constraints or [])
    goal = cp.Minimize(objective) if objective is not None else cp.Minimize(0)
    prob = cp.Problem(goal, cons)
    n_vars = int(sum(_free_entries(v) for v in variables.values()))
    build_time = time.perf_counter() - t0
    name = solver.upper()
    if name in ("AUTO", IPM):  # the cvxpy path: AUTO's robust solver
        name = ROBUST_SOLVER
    t1 = time.perf_counter()
    status, message, values, value, iterations, attempts = "solver_error", "", {}, None, None, 0
    own, duals = None, {}
    for options in solver_attempts(name):
        attempts += 1
        if attempts > 1:  # a fresh problem: no state carried over from the failed attempt
            prob = cp.Problem(goal, cons)
        if time_limit is not None:
            left = time_limit - (time.perf_counter() - t1)
            if left <= 0:
                status = "user_limit"
                break
            if name == "CLARABEL":
                options = {**options, "time_limit": left}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=name, **options)
        except cp.error.SolverError as exc:  # Clarabel raises on some infeasible instances
            message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            continue
        status, message = str(prob.status), ""
        iterations = getattr(prob.solver_stats, "num_iters", None)
        own = getattr(prob.solver_stats, "solve_time", None)
        if status in ("optimal", "optimal_inaccurate"):
            values = {k: np.array(v.value, dtype=float) for k, v in variables.items()}
            value = float(prob.value) if prob.value is not None and np.isfinite(prob.value) else None
            duals = {
                k: np.array(c.dual_value, dtype=float) for k, c in named.items() if c.dual_value is not None
            }
        if status in ("optimal", "infeasible", "unbounded", "user_limit"):
            break
    solve_time = time.perf_counter() - t1
    claimed = status in ("infeasible", "infeasible_inaccurate") and not extra_constraints
    return SolveOutcome(
        solver=name,
        status=status,
        values=values,
        objective=value,
        iterations=iterations,
        message=message,
        solve_time=solve_time,
        build_time=build_time,
        n_vars=n_vars,
        lmi_sizes=sizes,
        attempts=attempts,
        solver_time=own,
        farkas_duals=_lmi_duals(prob.constraints[:n_lmi]) if claimed else [],
        duals=duals,
    )


def _lmi_duals(constraints: list[Any]) -> list[np.ndarray]:
    """The dual values of cvxpy PSD constraints (a claimed Farkas certificate), or [] if any is missing."""
    duals = [np.asarray(c.dual_value, dtype=float) for c in constraints]
    return duals if all(d.ndim == 2 for d in duals) else []


def solve_affine(
    conditions: dict[str, tuple[Any, int]],
    unknowns: Any,
    objective: Any = None,
    *,
    margin: float = DEFAULT_MARGIN,
    build_start: float | None = None,
    time_limit: float | None = None,
    options: Any = None,
) -> SolveOutcome:
    """The direct path: conditions on :class:`delaysyn.lmi.affine.Affine` -> :func:`delaysyn.ipm.solve_lmi`.

    ``sign * M >= margin I`` becomes the block ``sign * M(x) - margin I >= 0`` of
    ``F0 + sum_k x_k F_k >= 0``; ``objective`` names the scalar unknown to minimise
    (``"mu"``), or is an affine scalar expression, or None for a feasibility problem.
    ``SolveOutcome.gap`` is the solver's relative duality gap, from an exactly dual-feasible
    guess (:func:`delaysyn.ipm._dual_bound`; ``inf`` when it has no dual bound).
    """
    from delaysyn import ipm

    t0 = build_start if build_start is not None else time.perf_counter()
    F0, F, sizes = affine_blocks(conditions, margin)
    blocks = [name for name, (M, _) in conditions.items() if M.shape[0] > 0]
    c = np.zeros(unknowns.count)
    if isinstance(objective, str):
        c[unknowns.offsets[objective]] = 1.0
    elif objective is not None:  # an affine scalar: its constant does not move the minimiser
        c = np.asarray(objective.coeffs[1:], dtype=float).reshape(unknowns.count)
    build_time = time.perf_counter() - t0
    t1 = time.perf_counter()
    opts = options or IPM_OPTIONS or ipm.Options()
    if time_limit is not None:
        opts = ipm.Options(**{**vars(opts), "time_limit": time_limit})
    try:
        res = ipm.solve_lmi(c, F0, F, opts)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:  # pragma: no cover
        return SolveOutcome(
            solver=IPM, status="solver_error", message=str(exc).splitlines()[0],
            build_time=build_time, solve_time=time.perf_counter() - t1,
            n_vars=unknowns.count, lmi_sizes=sizes,
        )
    values = unknowns.values(res.x) if res.feasible else {}  # no point to check otherwise
    status, message, farkas = res.status, res.message, None
    if not res.feasible and res.status != "user_limit":  # no point: prove infeasibility, or say why not
        left = None if time_limit is None else time_limit - (time.perf_counter() - t1)
        status, message, farkas = prove_infeasible(F0, F, res, opts, left)
    return SolveOutcome(
        solver=IPM,
        status=status,
        values=values,
        objective=res.primal if objective is not None and res.feasible else None,
        iterations=res.iterations,
        solve_time=time.perf_counter() - t1,
        build_time=build_time,
        message=message,
        n_vars=unknowns.count,
        lmi_sizes=sizes,
        attempts=1,
        solver_time=res.time,
        gap=res.gap,
        farkas=farkas,
        duals=dict(zip(blocks, res.Z, strict=True)) if res.feasible and res.Z is not None else {},
    )


def affine_blocks(
    conditions: dict[str, tuple[Any, int]], margin: float
) -> tuple[list[np.ndarray], list[np.ndarray], dict[str, int]]:
    """The blocks ``F0_b = sign C_0 - margin I``, ``F_bk = sign C_k`` of the non-empty conditions.

    ``sign * M(x) >= margin I`` for every condition is ``F0_b + sum_k x_k F_bk >= 0`` for every
    block; also returns the size of every condition (0 for an empty one).
    """
    F0, F, sizes = [], [], {}
    for name, (M, sign) in conditions.items():
        k = M.shape[0]
        sizes[name] = k
        if k == 0:
            continue
        C = sign * M.coeffs
        F0.append(C[0] - margin * np.eye(k))
        F.append(C[1:])
    return F0, F, sizes


def prove_infeasible(
    F0: list[np.ndarray], F: list[np.ndarray], res: Any, opts: Any, time_limit: float | None
) -> tuple[str, str, dict[str, Any] | None]:
    """(status, message, farkas) after an IPM run that found no feasible point.

    The IPM's last dual iterate is re-checked first as a Farkas certificate (it is one
    when the IPM stopped on a Farkas direction, and often when it stalled); if it does not
    verify, the phase-1 problem (:func:`delaysyn.ipm.phase1`) is solved and its dual
    re-checked.  The status is ``infeasible`` only with a verified certificate
    (:func:`delaysyn.certificate.farkas`); ``infeasible_unverified`` when the certificate
    is too weak; ``solver_error`` when phase 1 finds the LMIs strictly feasible or fails.
    """
    from delaysyn import certificate, ipm

    t0 = time.perf_counter()
    fk = certificate.farkas(F0, F, res.Z, source="IPM") if res.Z is not None else None
    if fk is not None and fk.verified:
        msg = f"Farkas certificate (IPM dual, X_bound = {fk.x_bound_normalised:.1e})"
        return "infeasible", msg, {**fk.to_dict(), "phase1": None, "time": time.perf_counter() - t0}
    if time_limit is not None and time_limit <= 0:
        return "user_limit", "time limit", None
    p1 = ipm.phase1(F0, F, ipm.Options(**{**vars(opts), "time_limit": time_limit}))
    info = {"t": p1.t, "status": p1.result.status, "iterations": p1.result.iterations, "time": p1.result.time}
    if p1.t > 0:
        msg = f"{res.message}; phase 1 finds the LMIs strictly feasible (t = {p1.t:.2e})"
        return "solver_error", msg, None
    if p1.result.status == "user_limit":
        return "user_limit", f"{res.message}; phase 1: time limit", None
    fk1 = certificate.farkas(F0, F, p1.Z, source="phase 1") if p1.Z is not None else None
    if fk1 is not None and (fk is None or fk1.x_bound_normalised >= fk.x_bound_normalised):
        fk = fk1
    if fk is None:
        return "solver_error", f"{res.message}; phase 1 failed ({p1.result.message})", None
    farkas = {**fk.to_dict(), "phase1": info, "time": time.perf_counter() - t0}
    if fk.verified:
        msg = f"Farkas certificate ({fk.source}: t = {p1.t:.2e}, X_bound = {fk.x_bound_normalised:.1e})"
        return "infeasible", msg, farkas
    msg = f"{res.message}; the Farkas certificate does not verify (X_bound = {fk.x_bound_normalised:.1e})"
    return "infeasible_unverified", msg, farkas


def check_infeasibility(outcome: SolveOutcome, conditions: dict[str, tuple[Any, int]], margin: float) -> None:
    """Re-check a cvxpy solver's infeasibility answer with its dual values (in place).

    ``conditions`` are the same conditions built on :class:`delaysyn.lmi.affine.Affine`
    unknowns; the solver's dual values of the LMIs are the claimed Farkas certificate
    (:func:`delaysyn.certificate.farkas`).  The status becomes ``infeasible`` when it
    verifies and ``infeasible_unverified`` when it does not (the solver's own word stays
    in the message).
    """
    from delaysyn import certificate

    if outcome.status not in ("infeasible", "infeasible_inaccurate"):
        return
    said = f"{outcome.solver}: {outcome.status}"
    F0, F, _ = affine_blocks(conditions, margin)
    shapes = [d.shape for d in outcome.farkas_duals]
    if shapes != [f.shape for f in F0]:
        outcome.status, outcome.message = "infeasible_unverified", f"{said}; no dual values to check"
        return
    fk = certificate.farkas(F0, F, outcome.farkas_duals, source=outcome.solver)
    outcome.farkas = {**fk.to_dict(), "phase1": None}
    if fk.verified:
        outcome.status, outcome.message = "infeasible", f"{said}; Farkas certificate verified"
    else:
        outcome.status = "infeasible_unverified"
        bound = fk.x_bound_normalised
        outcome.message = f"{said}; its Farkas certificate does not verify (X_bound = {bound:.1e})"


def solve_chain(
    shapes: dict[str, tuple[tuple[int, ...], bool]],
    make: Any,
    *,
    check: Any,
    solver: str | None = None,
    margin: float = DEFAULT_MARGIN,
    build_start: float | None = None,
    accept_gap: float = ACCEPT_GAP_STEP,
) -> tuple[SolveOutcome, list[dict[str, Any]]]:
    """Solve ``make(variables)`` along :func:`solver_chain` and return the first accepted outcome.

    Parameters
    ----------
    shapes
        Variable name -> (shape, symmetric); ``()`` is a scalar.
    make
        ``variables -> (conditions, objective, extra)``: the conditions ``{name: (M, sign)}``,
        an objective expression or None, and, for the cvxpy path only, extra cvxpy
        constraints (the direct path gets them as conditions from ``make``; ``make``
        is told which path it builds for by the type of the variables,
        :func:`delaysyn.lmi.algebra.is_affine`).
    check
        ``values -> bool``: the caller's certificate.  The direct path's result is accepted
        when ``check`` holds and (with an objective) its relative duality gap is at most
        ``accept_gap``; otherwise the next solver of the chain runs.

    Returns
    -------
    (outcome, tried)
        The accepted (or last) outcome, and one row per solver tried.
    """
    from delaysyn.lmi import affine

    tried: list[dict[str, Any]] = []
    chain = solver_chain(solver)
    out = SolveOutcome(solver=chain[0], status="solver_error")
    for name in chain:
        t0 = time.perf_counter() if build_start is None else build_start
        build_start = None
        if name == IPM:
            V, U = affine.variables(shapes)
            conds, objective, _ = make(V)
            out = solve_affine(conds, U, objective, margin=margin, build_start=t0)
        else:
            import cvxpy as cp

            V = {
                k: cp.Variable(shape, symmetric=sym, name=k) if shape else cp.Variable(name=k)
                for k, (shape, sym) in shapes.items()
            }
            conds, objective, extra = make(V)
            out = solve(
                V, conds, objective, margin=margin, solver=name, build_start=t0, extra_constraints=extra
            )
            if out.status in ("infeasible", "infeasible_inaccurate"):
                if extra:  # (the duals of extra cvxpy constraints are not LMI blocks: not re-checked)
                    out.status, out.message = "infeasible_unverified", f"{name}: {out.status}; not re-checked"
                else:
                    check_infeasibility(out, make(affine.variables(shapes)[0])[0], margin)
        ok = bool(out.values) and bool(check(out.values))
        if ok and name == IPM and objective is not None:
            ok = out.gap is not None and out.gap <= accept_gap
        tried.append({"name": name, "status": out.status, "accepted": ok, "solve_time": out.solve_time})
        if ok or out.status == "infeasible":  # (infeasible: a verified Farkas certificate, final)
            break
    return out, tried


def _free_entries(v: Any) -> int:
    """Number of scalar unknowns of a cvxpy variable (n(n+1)/2 for a symmetric one)."""
    if getattr(v, "is_symmetric", lambda: False)() and v.ndim == 2:
        k = v.shape[0]
        return k * (k + 1) // 2
    return int(v.size)
