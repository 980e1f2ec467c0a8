"""Less conservative certificates: Legendre enrichment of f and automatic refinement.

Theorem 1 is only sufficient, and how much it certifies depends on f, which shapes
the functional (C.1) and the integral inequalities (B.2), (B.5) (Remark 5: f may
be any differentiable functions).  ``basis.degree = N`` adds the Legendre
polynomials of degree 1..N, shifted and scaled to each segment, to the automatic
f (see docs/basis.md for why Legendre rather than monomials).  A richer f
contains the poorer one, so in exact arithmetic gamma can only go down.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

from delaysyn.lmi.names import LMI_35
from delaysyn.model import Problem
from delaysyn.results import AnalysisResult

#: Defaults of ``--refine``.
MAX_DEGREE = 4
REFINE_TOL = 1e-3


def with_degree(problem: Problem, degree: int) -> Problem:
    """The same problem with ``basis.degree = degree`` (Legendre polynomials 1..degree added to f)."""
    if degree < 0:
        raise ValueError("degree must be >= 0")
    return dataclasses.replace(problem, basis=dataclasses.replace(problem.basis, degree=int(degree)))


def refine(
    problem: Problem,
    r1: float | None = None,
    r2: float | None = None,
    K: Any = None,
    *,
    max_degree: int = MAX_DEGREE,
    tol: float = REFINE_TOL,
    **options: Any,
) -> AnalysisResult:
    """Theorem 1 with f enriched step by step until certified and gamma stops improving.

    Starting from the problem's own ``basis.degree`` N, solve; raise N while the
    result is not certified, or while a certified gamma improves by more than
    ``tol`` (relative); stop at ``max_degree``.

    Returns
    -------
    AnalysisResult
        The best certified step (smallest gamma), or the last step when none is
        certified, with ``refinement`` = one row per step
        ``{degree, status, gamma, n_vars, lmi_size, time_s}`` and ``refinement_stop``.
    """
    from delaysyn.analysis import analyse

    start = problem.basis.degree
    if max_degree < start:
        max_degree = start
    steps: list[dict[str, Any]] = []
    best: AnalysisResult | None = None
    last: AnalysisResult | None = None
    stop = f"reached max degree {max_degree}"
    for degree in range(start, max_degree + 1):
        t = time.perf_counter()
        res = analyse(with_degree(problem, degree), r1, r2, K, **options)
        steps.append(
            {
                "degree": degree,
                "status": res.status,
                "gamma": res.gamma,
                "n_vars": res.sdp["n_vars"],
                "lmi_size": res.sdp["lmi_sizes"].get(LMI_35),
                "time_s": time.perf_counter() - t,
            }
        )
        last = res
        if not res.certified:
            continue
        if res.gamma is None or res.gamma == 0.0:  # certified, and no gain to improve
            best, stop = res, f"certified at degree {degree}"
            break
        if best is None:
            best = res
            continue
        gain = (best.gamma - res.gamma) / best.gamma
        if res.gamma < best.gamma:
            best = res
        if gain <= tol:
            stop = f"gamma improved by {gain:.2e} <= {tol:g} at degree {degree}"
            break
    out = best if best is not None else last
    assert out is not None
    return dataclasses.replace(out, refinement=steps, refinement_stop=stop)
