"""The solver layer: a program -> backends -> one chain -> a status, the numbers and a log.

* :mod:`delaysyn.solvers.base`: the :class:`Program` and :class:`Backend` protocols, the
  :class:`SolveOutcome`, the defaults;
* :mod:`delaysyn.solvers.ipm_backend`: the direct path, conditions on Affine unknowns ->
  :func:`delaysyn.ipm.solve_lmi` (and the proof of an infeasibility);
* :mod:`delaysyn.solvers.cvxpy_backend`: the same conditions on cvxpy variables -> Clarabel
  (or any solver cvxpy has), an infeasibility re-checked from the dual values;
* :mod:`delaysyn.solvers.chain`: the one AUTO policy (docs/solvers.md).

Strict inequalities ``sign * M > 0`` are imposed as ``sign * M >= margin * I``; the
solver's answer is never trusted by itself: the program's certificate
(:mod:`delaysyn.certificate`) rebuilds every condition from the returned numbers.
"""

from __future__ import annotations

from delaysyn.solvers.base import (
    ACCEPT_GAP,
    ACCEPT_GAP_STEP,
    DEFAULT_MARGIN,
    DEFAULT_SOLVER,
    IPM,
    ROBUST_SOLVER,
    Backend,
    Program,
    SolveOutcome,
    SolverFailure,
    gamma_gap,
)
from delaysyn.solvers.chain import (
    ANALYSIS,
    STEP,
    ChainResult,
    Policy,
    SolverOptions,
    backends,
    solve_chain,
    solver_chain,
)
from delaysyn.solvers.cvxpy_backend import CvxpyBackend, solver_attempts
from delaysyn.solvers.ipm_backend import IPMBackend, affine_blocks, prove_infeasible

__all__ = [
    "ACCEPT_GAP",
    "ACCEPT_GAP_STEP",
    "ANALYSIS",
    "DEFAULT_MARGIN",
    "DEFAULT_SOLVER",
    "IPM",
    "ROBUST_SOLVER",
    "STEP",
    "Backend",
    "ChainResult",
    "CvxpyBackend",
    "IPMBackend",
    "Policy",
    "Program",
    "SolveOutcome",
    "SolverFailure",
    "SolverOptions",
    "affine_blocks",
    "backends",
    "gamma_gap",
    "prove_infeasible",
    "solve_chain",
    "solver_attempts",
    "solver_chain",
]
