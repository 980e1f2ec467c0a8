"""The cvxpy path: conditions on cvxpy variables, solved by Clarabel (or any solver cvxpy has).

cvxpy's PSD constraint would use the symmetric part of a non-symmetric expression
silently, so the conditions are built explicitly symmetric.  An infeasibility answer is
re-checked from the solver's dual values as a Farkas certificate
(:func:`check_infeasibility`): the backend says ``infeasible`` only when it verifies.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from delaysyn import certificate
from delaysyn.solvers.base import (
    DEFAULT_MARGIN,
    IPM,
    ROBUST_SOLVER,
    Conditions,
    Program,
    SolveOutcome,
    translate,
)
from delaysyn.solvers.ipm_backend import affine_blocks
from delaysyn.status import SolverStatus

#: cvxpy's words in the one vocabulary.
STATUS_MAP = {
    "optimal": SolverStatus.OPTIMAL,
    "optimal_inaccurate": SolverStatus.OPTIMAL_INACCURATE,
    "infeasible": SolverStatus.INFEASIBLE_INACCURATE,  # claimed: re-checked by check_infeasibility
    "infeasible_inaccurate": SolverStatus.INFEASIBLE_INACCURATE,
    "unbounded": SolverStatus.UNBOUNDED,
    "unbounded_inaccurate": SolverStatus.UNBOUNDED,
    "user_limit": SolverStatus.USER_LIMIT,
    "solver_error": SolverStatus.SOLVER_ERROR,
}
#: cvxpy's words that end the attempts of :func:`solver_attempts`.
FINAL = ("optimal", "infeasible", "unbounded", "user_limit")


@dataclass(frozen=True)
class CvxpyBackend:
    """A solver cvxpy knows by ``name`` (``AUTO`` and ``IPM`` here mean the robust solver)."""

    name: str = ROBUST_SOLVER
    proves_gap: bool = False
    STATUS_MAP = STATUS_MAP

    def solve(
        self, program: Program, *, margin: float, time_limit: float | None, build_start: float | None
    ) -> SolveOutcome:
        t0 = build_start if build_start is not None else time.perf_counter()
        affine_blocks(program.affine()[0], margin)  # (NonFiniteData: no solver can decide it)
        variables, conditions, objective, extra = program.cvxpy()
        out = solve(
            variables, conditions, objective, margin=margin, solver=self.name, extra_constraints=extra,
            build_start=t0, time_limit=time_limit,
        )  # fmt: skip
        if out.status != SolverStatus.INFEASIBLE_INACCURATE:
            return out
        if extra:  # (the duals of extra cvxpy constraints are not LMI blocks: not re-checked)
            said = f"{out.solver}: {out.word}"
            return dataclasses.replace(
                out, status=SolverStatus.INFEASIBLE_UNVERIFIED, message=f"{said}; not re-checked"
            )
        return check_infeasibility(out, program.affine()[0], margin)


def solver_attempts(name: str) -> list[dict[str, Any]]:
    """The settings tried in turn for solver ``name`` until one returns a solution.

    Clarabel with its default settings fails ("solver_error") on the badly
    scaled Table 2 entry [1.32, 1.59] of Example 4.1; a larger static
    regularisation (1e-7 instead of 1e-8) solves it; with the default
    tolerances its point then violates (35) by more than the margin (the
    certificate says ``unverified``), so the second attempt also tightens the
    feasibility and gap tolerances to 1e-10 and refines the linear solves
    (measured: certified, gamma 25.97451). Where a segment's Gram factor keeps a weak
    direction (a singular value near 1e-8 of the largest, as on Table 1's [0.98, 1.25] and
    [1.04, 1.19]), both stop with a numerical error and Clarabel without its equilibration
    solves it (0.5510970 against the IPM's 0.5510963 on [0.98, 1.25]): that is the first attempt,
    the two above follow where it fails.
    Each attempt is a fresh cvxpy problem: re-solving the same one after a failure gave a
    different, unverifiable point.
    """
    if name == "CLARABEL":
        return [
            {"max_iter": 300, "equilibrate_enable": False},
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


def _constraints(conditions: Conditions, margin: float) -> tuple[list[Any], dict[str, Any], dict[str, int]]:
    """``sign * M >> margin I`` for every non-empty condition; (constraints, name -> constraint, sizes)."""
    cons, named, sizes = [], {}, {}
    for name, (M, sign) in conditions.items():
        k = M.shape[0]
        sizes[name] = k
        if k == 0:
            continue
        cons.append(sign * M >> margin * np.eye(k))
        named[name] = cons[-1]
    return cons, named, sizes


def _attempts(prob: Any, make: Any, name: str, time_limit: float | None) -> tuple[Any, dict[str, Any]]:
    """Run :func:`solver_attempts` on fresh problems ``make()``; (the last problem, its report)."""
    import cvxpy as cp

    t1 = time.perf_counter()
    said: dict[str, Any] = {"status": "solver_error", "message": "", "iterations": None, "own": None}
    for attempts, options in enumerate(solver_attempts(name), start=1):
        said["attempts"] = attempts
        if attempts > 1:  # a fresh problem: no state carried over from the failed attempt
            prob = make()
        if time_limit is not None:
            left = time_limit - (time.perf_counter() - t1)
            if left <= 0:
                said["status"] = "user_limit"
                break
            if name == "CLARABEL":
                options = {**options, "time_limit": left}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=name, **options)
        except cp.error.SolverError as exc:  # Clarabel raises on some infeasible instances
            said["message"] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            continue
        said.update(status=str(prob.status), message="")
        said["iterations"] = getattr(prob.solver_stats, "num_iters", None)
        said["own"] = getattr(prob.solver_stats, "solve_time", None)
        if said["status"] in FINAL:
            break
    return prob, said


def solve(
    variables: dict[str, Any],
    conditions: Conditions,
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
        is then ``user_limit`` when the time runs out.
    """
    import cvxpy as cp

    t0 = build_start if build_start is not None else time.perf_counter()
    lmis, named, sizes = _constraints(conditions, margin)
    cons = lmis + list(extra_constraints or [])
    goal = cp.Minimize(objective) if objective is not None else cp.Minimize(0)
    n_vars = int(sum(_free_entries(v) for v in variables.values()))
    prob = cp.Problem(goal, cons)
    build_time = time.perf_counter() - t0
    name = solver.upper()
    if name in ("AUTO", IPM):  # the cvxpy path: AUTO's robust solver
        name = ROBUST_SOLVER
    t1 = time.perf_counter()
    prob, said = _attempts(prob, lambda: cp.Problem(goal, cons), name, time_limit)
    values, value, duals = {}, None, {}
    if said["status"] in ("optimal", "optimal_inaccurate"):
        values = {k: np.array(v.value, dtype=float) for k, v in variables.items()}
        value = float(prob.value) if prob.value is not None and np.isfinite(prob.value) else None
        duals = {k: np.array(c.dual_value, dtype=float) for k, c in named.items() if c.dual_value is not None}
    claimed = said["status"] in ("infeasible", "infeasible_inaccurate") and not extra_constraints
    return SolveOutcome(
        solver=name,
        status=translate(STATUS_MAP, said["status"]),
        values=values,
        objective=value,
        iterations=said["iterations"],
        word=said["status"],
        message=said["message"],
        solve_time=time.perf_counter() - t1,
        build_time=build_time,
        n_vars=n_vars,
        lmi_sizes=sizes,
        attempts=said["attempts"],
        solver_time=said["own"],
        farkas_duals=_lmi_duals(prob.constraints[: len(lmis)]) if claimed else [],
        duals=duals,
    )


def _lmi_duals(constraints: list[Any]) -> list[np.ndarray]:
    """The dual values of cvxpy PSD constraints (a claimed Farkas certificate), or [] if any is missing."""
    duals = [np.asarray(c.dual_value, dtype=float) for c in constraints]
    return duals if all(d.ndim == 2 for d in duals) else []


def check_infeasibility(outcome: SolveOutcome, conditions: Conditions, margin: float) -> SolveOutcome:
    """A cvxpy solver's infeasibility claim re-checked with its dual values.

    ``conditions`` are the same conditions built on :class:`delaysyn.lmi.affine.Affine`
    unknowns; the solver's dual values of the LMIs are the claimed Farkas certificate
    (:func:`delaysyn.certificate.farkas`).  The status becomes ``infeasible`` when it
    verifies and ``infeasible_unverified`` when it does not (the solver's own word stays
    in the message).
    """
    said = f"{outcome.solver}: {outcome.word}"
    F0, F, _ = affine_blocks(conditions, margin)
    if [d.shape for d in outcome.farkas_duals] != [f.shape for f in F0]:
        return dataclasses.replace(
            outcome, status=SolverStatus.INFEASIBLE_UNVERIFIED, message=f"{said}; no dual values to check"
        )
    fk = certificate.farkas(F0, F, outcome.farkas_duals, source=outcome.solver)
    farkas = {**fk.to_dict(), "phase1": None}
    if fk.verified:
        status, message = SolverStatus.INFEASIBLE, f"{said}; Farkas certificate verified"
    else:
        bound = fk.x_bound_normalised
        status = SolverStatus.INFEASIBLE_UNVERIFIED
        message = f"{said}; its Farkas certificate does not verify (X_bound = {bound:.1e})"
    return dataclasses.replace(outcome, status=status, message=message, farkas=farkas)


def _free_entries(v: Any) -> int:
    """Number of scalar unknowns of a cvxpy variable (n(n+1)/2 for a symmetric one)."""
    if getattr(v, "is_symmetric", lambda: False)() and v.ndim == 2:
        k = v.shape[0]
        return k * (k + 1) // 2
    return int(v.size)
