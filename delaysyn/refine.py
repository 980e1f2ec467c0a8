"""Less conservative certificates: Legendre enrichment of f and automatic refinement.

Theorem 1 is only sufficient, and how much it certifies depends on f, which shapes
the functional (C.1) and the integral inequalities (B.2), (B.5) (Remark 5: f may
be any differentiable functions).  ``basis.degree = N`` adds the Legendre
polynomials of degree 1..N, shifted and scaled to each segment, to the automatic
f (see docs/basis.md for why Legendre rather than monomials).  A richer f
contains the poorer one, so in exact arithmetic gamma can only go down.

Three policies (``delaysyn analyse --refine``, :func:`analyse_refined`, :func:`analyse`):

* ``off``: :func:`delaysyn.analysis.analyse` at the basis asked for (the paper's with
  degree 0); a non-certified result gets its diagnosis (:mod:`delaysyn.diagnosis`).
* ``auto`` (the default): :func:`auto_refine`: the same, and the degree is raised by
  itself, within a max degree and a time budget, in two cases: the diagnosis is
  ``basis`` (stable at every constant delay checked, no unstable switching found, yet
  infeasible), until a step is certified; and a certified minimised gamma is above its
  constant-delay lower bound ``gamma_lower`` by more than :data:`TIGHT_RATIO`, while
  gamma improves by more than :data:`REFINE_TOL` and until it is within that ratio.
* ``on``: :func:`refine`: raise the degree until certified and gamma stops improving.

Both ``auto`` and ``on`` check the constant-delay spectrum (and the periodic switching)
after the first solve that is not certified: when the loop is unstable for an admissible
r(t) in [r1, r2], no degree can help, and the refinement ends at once with that diagnosis.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

from delaysyn.errors import DelaysynError
from delaysyn.lmi.names import LMI_35
from delaysyn.model import Problem
from delaysyn.rerun import Rerun
from delaysyn.results import AnalysisResult, Diagnosis
from delaysyn.status import Status

#: Defaults of :func:`refine`.
MAX_DEGREE = 4
#: A step whose gamma improves by at most this (relative) ends a refinement.
REFINE_TOL = 1e-3
#: Defaults of :func:`auto_refine` (``analyse --max-degree``, ``--refine-budget``).
AUTO_MAX_DEGREE = 8
AUTO_BUDGET = 60.0
#: A certified gamma within this ratio of gamma_lower is tight: ``auto`` raises the degree no
#: further.  Converged certificates on the shipped constant-delay problems end between
#: 1.0000004 and 1.0000093 above gamma_lower (the margin of the strict LMIs and the output
#: scale, not the basis), so 1e-4 is ten times above that floor; a ratio of 1.01 would stop
#: Gu's example at degree 3 with gamma 5.7e-4 above its H-inf norm (docs/basis.md).
TIGHT_RATIO = 1.0001
#: The largest ``basis.degree`` (the problem file's limit).
DEGREE_LIMIT = 20
#: The policies of :func:`analyse_refined`.
POLICIES = ("auto", "on", "off")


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
    budget: float | None = None,
    file: str | None = None,
    run: Rerun | None = None,
    clock: Callable[[], float] | None = None,
    **options: Any,
) -> AnalysisResult:
    """Theorem 1 with f enriched step by step until certified and gamma stops improving.

    Starting from the problem's own ``basis.degree`` N, solve; raise N while the
    result is not certified, or while a certified gamma improves by more than
    ``tol`` (relative); stop at ``max_degree``, or when ``budget`` seconds (None: no
    limit) are spent.  When the first step is not certified and the loop is unstable
    for an admissible r(t) (:data:`delaysyn.diagnosis.HOPELESS`), it stops there.

    Parameters
    ----------
    problem
        The problem, at the basis degree to start from.
    r1, r2, K
        As for :func:`delaysyn.analysis.analyse`.
    max_degree
        The largest degree tried.
    tol
        The relative improvement of gamma below which the refinement stops.
    budget
        Seconds for the whole refinement (None: no limit; the first solve always runs).
    file
        The problem file, for the diagnosis' suggested commands.
    run
        The options repeated in the suggested commands (default: ``file`` with these arguments).
    clock
        The clock of ``budget`` (None: :func:`time.perf_counter`, looked up at the call).
    **options
        Passed to :func:`delaysyn.analysis.analyse`; each degree after the first has at most what is
        left of ``budget`` as its ``time_limit``.

    Returns
    -------
    AnalysisResult
        The best certified step (smallest gamma), or the last step when none is
        certified, with ``refinement`` = one row per step
        ``{degree, status, gamma, n_vars, lmi_size, time_s}`` and ``refinement_stop``.  A result
        that is not certified carries the diagnosis of the first step (that of a hopeless first
        step ends the refinement there).
    """
    from delaysyn.analysis import analyse as theorem1

    clock = clock or time.perf_counter
    run = run if run is not None else Rerun.of(problem, file, r1=r1, r2=r2, gain=K, **options)
    start = problem.basis.degree
    if max_degree < start:
        max_degree = start
    steps: list[dict[str, Any]] = []
    best: AnalysisResult | None = None
    last: AnalysisResult | None = None
    first: Diagnosis | None = None  # the diagnosis of a first step that is not certified
    raised = _raised(options)
    stop = f"reached max degree {max_degree}"
    t0 = clock()
    for degree in range(start, max_degree + 1):
        if budget is not None and degree > start and clock() - t0 >= budget:
            stop = f"time budget of {budget:g} s spent at degree {degree - 1}"
            break
        t = clock()
        if degree == start:
            step = options
        else:
            step = raised if budget is None else _limited(options, budget - (t - t0))
        try:
            res = theorem1(with_degree(problem, degree), r1, r2, K, **step)
        except DelaysynError as err:
            if degree == start:
                raise
            stop = _failed(degree, err)
            break
        steps.append(_step(degree, res, clock() - t))
        last = res
        if not res.certified:
            if degree == start:
                first = _diagnose(problem, res, run)
                hopeless = _hopeless(problem, res, run, first)
                if hopeless is not None:
                    return _ended(res, steps, hopeless)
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
    if best is not None:
        return dataclasses.replace(best, refinement=steps, refinement_stop=stop)
    assert last is not None
    return dataclasses.replace(last, refinement=steps, refinement_stop=stop, diagnosis=first)


def _ended(res: AnalysisResult, steps: list[dict[str, Any]], hopeless: Diagnosis) -> AnalysisResult:
    """The first step, that no degree can improve on: the refinement ends with its diagnosis."""
    kind = hopeless.kind.replace("_", " ")
    stop = f"{kind} at degree {res.basis.get('degree', 0)}: no degree can give a certificate"
    return dataclasses.replace(res, refinement=steps, refinement_stop=stop, diagnosis=hopeless)


def _failed(degree: int, err: DelaysynError) -> str:
    """Why a refinement stopped at a degree whose analysis could not be built (its decomposition, say)."""
    return f"degree {degree} could not be analysed ({err.message})"


def _step(degree: int, res: AnalysisResult, seconds: float) -> dict[str, Any]:
    """One row of ``refinement``."""
    return {
        "degree": degree,
        "status": res.status,
        "gamma": res.gamma,
        "n_vars": res.sdp["n_vars"],
        "lmi_size": res.sdp["lmi_sizes"].get(LMI_35),
        "time_s": seconds,
    }


def _limited(options: dict[str, Any], left: float) -> dict[str, Any]:
    """``options`` for a raised degree: ``time_limit`` at most ``left`` seconds (the rest of the
    budget), and no precomputed ``decomposition`` (it holds the basis of the first degree)."""
    given = options.get("time_limit")
    out = {k: v for k, v in options.items() if k != "decomposition"}
    return {**out, "time_limit": max(left, 1e-3) if given is None else min(given, max(left, 1e-3))}


def _raised(options: dict[str, Any]) -> dict[str, Any]:
    """``options`` for a raised degree without a budget (no precomputed ``decomposition``)."""
    return {k: v for k, v in options.items() if k != "decomposition"}


def _diagnose(problem: Problem, res: AnalysisResult, run: Rerun) -> Diagnosis:
    """The diagnosis of a non-certified result (:func:`delaysyn.diagnosis.diagnose_result`)."""
    from delaysyn.diagnosis import diagnose_result

    return diagnose_result(problem, res, run=run)


def _hopeless(problem: Problem, res: AnalysisResult, run: Rerun, diag: Diagnosis) -> Diagnosis | None:
    """The diagnosis of a non-certified result when no basis can help (unstable for some r(t)), else None.

    ``diag`` is the result's diagnosis.  A solver failure says nothing of the system, so for it
    the spectrum is checked as for an infeasible result.
    """
    from delaysyn.diagnosis import HOPELESS, SOLVER

    if diag.kind == SOLVER:
        diag = _diagnose(problem, dataclasses.replace(res, status=Status.INFEASIBLE), run)
    return diag if diag.kind in HOPELESS else None


def _minimised(problem: Problem, options: dict[str, Any]) -> bool:
    """Whether the analysis minimises an L2 gain (no level given to check)."""
    return problem.supply.kind == "l2_gain" and problem.supply.gamma is None and options.get("gamma") is None


def _loose(res: AnalysisResult) -> bool:
    """A certified gamma above its consistent constant-delay lower bound by more than TIGHT_RATIO."""
    from delaysyn.verification.report import CONSISTENT

    c = res.conservatism or {}
    ratio = c.get("ratio")
    consistent = ratio is not None and c.get("verdict") == CONSISTENT
    return bool(res.certified and consistent and ratio > TIGHT_RATIO)


def _with_lower(res: AnalysisResult, report: dict[str, Any]) -> AnalysisResult:
    """``res`` with the lower bound ``report`` of an earlier degree (gamma_lower does not depend on f)."""
    from delaysyn.verification.report import check_gamma

    lower = report["gamma_lower"]
    verdict = check_gamma(res.gamma, lower, True)["verdict"]  # the report was consistent: all stable
    return dataclasses.replace(res, conservatism={**report, "ratio": res.gamma / lower, "verdict": verdict})


def _scale_of(res: AnalysisResult) -> Any:
    """The output scale ``res`` was solved with (:class:`delaysyn.normalise.GammaScale`, without the
    loop that only the lower bound reads)."""
    from delaysyn.normalise import GammaScale

    return GammaScale(res.sdp["gamma_scale"], res.sdp["gamma_scale_source"])


@dataclasses.dataclass
class _Climb:
    """The state of :func:`auto_refine`'s loop over degrees."""

    start: int
    tight: bool  # raise a certified, loose gamma further
    steps: list[dict[str, Any]]
    last: AnalysisResult
    best: AnalysisResult | None = None
    stop: str = ""
    spent: bool = False

    def take(self, degree: int, step: AnalysisResult, tol: float) -> bool:
        """Record a solved step; True when the climb ends here (``stop`` says why)."""
        if self.best is None:
            if not step.certified:
                self.last = step
                return False
            self.best = step
            if self.tight and _loose(step):
                return False
            self.stop = f"certified at degree {degree}: raised automatically from degree {self.start}"
            return True
        if not step.certified:
            self.stop = f"degree {degree} ended {step.status}; kept degree {self.best.basis['degree']}"
            return True
        step = _with_lower(step, self.best.conservatism)
        gain = (self.best.gamma - step.gamma) / self.best.gamma
        if step.gamma < self.best.gamma:
            self.best = step
        ratio = self.best.conservatism["ratio"]
        raised = f"raised automatically from degree {self.start} to {degree}"
        if ratio <= TIGHT_RATIO:
            self.stop = f"{raised}: gamma / gamma_lower = {ratio:.7g} <= {TIGHT_RATIO:g} (tight)"
        elif gain <= tol:
            self.stop = f"{raised}: gamma improved by {gain:.2e} <= {tol:g}, gamma / gamma_lower {ratio:.7g}"
        return bool(self.stop)


def auto_refine(
    problem: Problem,
    r1: float | None = None,
    r2: float | None = None,
    K: Any = None,
    *,
    max_degree: int = AUTO_MAX_DEGREE,
    budget: float = AUTO_BUDGET,
    file: str | None = None,
    run: Rerun | None = None,
    tol: float = REFINE_TOL,
    clock: Callable[[], float] | None = None,
    **options: Any,
) -> AnalysisResult:
    """Theorem 1; the basis degree raised by itself when it is stable but not certified, or loose.

    Solve at the problem's own ``basis.degree`` N.  Then:

    * not certified: :func:`delaysyn.diagnosis.diagnose` checks the constant-delay spectrum
      and the periodic switching; for any kind but ``basis`` the result is returned with
      that diagnosis (no basis can help); for ``basis`` the degree is raised N + 1, N + 2,
      ... until a step is certified;
    * certified with a minimised gamma above ``TIGHT_RATIO`` times its constant-delay lower
      bound (a consistent ``conservatism`` report), or so certified after raising: the degree
      is raised while gamma improves by more than ``tol`` (relative) and until gamma is within
      :data:`TIGHT_RATIO` of gamma_lower; the best step is kept (the lower bound is computed
      once: it does not depend on f);
    * otherwise the result is returned as it is.

    The degree stops at ``max_degree`` or when ``budget`` seconds are spent (each step's
    ``time_limit`` is at most what is left).

    Parameters
    ----------
    problem
        The problem to analyse.
    r1, r2, K
        As for :func:`delaysyn.analysis.analyse`.
    max_degree
        The largest degree tried.
    budget
        Seconds for the whole refinement (the first solve always runs).
    file
        The problem file, for the diagnosis' suggested commands.
    run
        The options repeated in the suggested commands (default: ``file`` with these arguments).
    tol
        The relative improvement of gamma below which a certified climb stops.
    clock
        The clock of ``budget`` (None: :func:`time.perf_counter`, looked up at the call).
    **options
        Passed to :func:`delaysyn.analysis.analyse` (``solver``, ``margin``, ``gamma``, ...).

    Returns
    -------
    AnalysisResult
        The best certified step; else the last step solved, with ``diagnosis``.  When a
        degree was raised, ``refinement`` has one row per step and ``refinement_stop`` says
        why it stopped.
    """
    from delaysyn.analysis import analyse as theorem1

    clock = clock or time.perf_counter
    t0 = clock()
    res = theorem1(problem, r1, r2, K, **options)
    tight = _minimised(problem, options)
    if res.certified and not (tight and _loose(res)):
        return res
    run = run if run is not None else Rerun.of(problem, file, r1=r1, r2=r2, gain=K, **options)
    diag = None
    if not res.certified:
        from delaysyn.diagnosis import BASIS

        diag = _diagnose(problem, res, run)
        if diag.kind != BASIS:  # no basis can help: unstable for some r(t), or the solver failed
            return dataclasses.replace(res, diagnosis=_hopeless(problem, res, run, diag) or diag)
    start = problem.basis.degree
    climb = _Climb(start, tight, [_step(start, res, clock() - t0)], res, res if res.certified else None)
    for degree in range(start + 1, max_degree + 1):
        left = budget - (clock() - t0)
        if left <= 0:
            climb.spent, climb.stop = True, f"time budget of {budget:g} s spent at degree {degree - 1}"
            break
        opts = _limited(options, left)
        if climb.best is not None:
            opts["conservatism"] = False  # the best step's lower bound serves every degree
            opts["scale"] = _scale_of(climb.best)  # and its output scale (neither depends on f)
        t = clock()
        try:
            step = theorem1(with_degree(problem, degree), r1, r2, K, **opts)
        except DelaysynError as err:  # the input was fine at the degrees before: keep them
            climb.stop = _failed(degree, err)
            if climb.best is not None:
                climb.stop += f"; kept degree {climb.best.basis.get('degree', start)}"
            break
        climb.steps.append(_step(degree, step, clock() - t))
        if climb.take(degree, step, tol):
            break
        if climb.best is None and step.status == Status.TIMEOUT and clock() - t0 >= budget:
            climb.spent, climb.stop = True, f"time budget of {budget:g} s spent at degree {degree}"
            break
    if climb.best is not None:
        kept = climb.best.basis.get("degree", start)
        stop = climb.stop or f"reached max degree {max(start, max_degree)}"
        if climb.spent or not climb.stop:
            stop += f"; kept degree {kept}"
        return dataclasses.replace(climb.best, refinement=climb.steps, refinement_stop=stop)
    from delaysyn.diagnosis import refined

    stop = climb.stop or f"reached max degree {max(start, max_degree)} without a certificate"
    last = climb.last
    assert diag is not None
    degrees = [s["degree"] for s in climb.steps if s["degree"] <= last.basis.get("degree", start)]
    diag = refined(diag, degrees, run=run, limit=DEGREE_LIMIT, budget_spent=climb.spent)
    return dataclasses.replace(last, refinement=climb.steps, refinement_stop=stop, diagnosis=diag)


def analyse_refined(
    problem: Problem,
    r1: float | None = None,
    r2: float | None = None,
    K: Any = None,
    *,
    policy: str = "auto",
    max_degree: int | None = None,
    budget: float | None = None,
    file: str | None = None,
    run: Rerun | None = None,
    **options: Any,
) -> AnalysisResult:
    """Theorem 1 under a refinement policy (``delaysyn analyse --refine``), with a diagnosis.

    Parameters
    ----------
    problem
        The problem, at the basis degree to start from.
    r1, r2, K
        As for :func:`delaysyn.analysis.analyse`.
    policy
        ``auto`` (:func:`auto_refine`), ``on`` (:func:`refine`) or ``off`` (the basis as given).
    max_degree
        The largest degree tried (default :data:`AUTO_MAX_DEGREE`).
    budget
        Seconds for the refinement (default :data:`AUTO_BUDGET`), at most ``time_limit``.
    file
        The problem file, for the suggested commands (default the problem's own file).
    run
        The options repeated in the suggested commands (default: ``file`` with these arguments;
        the command line gives its own, :class:`delaysyn.rerun.Rerun`).
    **options
        Passed to :func:`delaysyn.analysis.analyse`.  ``time_limit`` is for the whole run: the
        first solve has it, and each further degree what is left of it (and of ``budget``).

    Returns
    -------
    AnalysisResult
        With ``diagnosis`` when it is not certified.
    """
    from delaysyn.analysis import analyse as theorem1

    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {', '.join(POLICIES)}")
    max_degree = AUTO_MAX_DEGREE if max_degree is None else max_degree
    budget = AUTO_BUDGET if budget is None else budget
    if options.get("time_limit") is not None:  # the time limit is the whole run's, refinement included
        budget = min(budget, float(options["time_limit"]))
    run = run if run is not None else Rerun.of(problem, file, r1=r1, r2=r2, gain=K, **options)
    if policy == "auto":
        return auto_refine(problem, r1, r2, K, max_degree=max_degree, budget=budget, file=file, run=run,
                           **options)  # fmt: skip
    if policy == "on":
        res = refine(problem, r1, r2, K, max_degree=max_degree, budget=budget, file=file, run=run, **options)
    else:
        res = theorem1(problem, r1, r2, K, **options)
    if res.certified:
        return res
    from delaysyn.diagnosis import refined

    diag = res.diagnosis
    if diag is None:
        diag = _diagnose(problem, res, run)
        diag = _hopeless(problem, res, run, diag) or diag
    if res.refinement:  # (a diagnosis that no degree can help is kept as it is)
        spent = "budget" in res.refinement_stop
        diag = refined(diag, [s["degree"] for s in res.refinement], run=run, limit=DEGREE_LIMIT,
                       budget_spent=spent)  # fmt: skip
    return dataclasses.replace(res, diagnosis=diag)


def analyse(
    problem: Problem,
    r1: float | None = None,
    r2: float | None = None,
    K: Any = None,
    *,
    degree: int | None = None,
    refine: str | None = None,
    max_degree: int = AUTO_MAX_DEGREE,
    refine_budget: float = AUTO_BUDGET,
    file: str | None = None,
    **options: Any,
) -> AnalysisResult:
    """Theorem 1 as ``delaysyn analyse`` runs it, with its refinement and diagnosis (``delaysyn.analyse``).

    Parameters
    ----------
    problem
        A loaded problem (:func:`delaysyn.load_problem`, :meth:`delaysyn.Problem.from_matrices`).
    r1, r2
        The delay bounds; default the problem's ``delay``.
    K
        The state-feedback gain (p x n); default the problem's ``controller.K``, else zero.
    degree
        ``--degree``: add the Legendre polynomials of degree 1..N to f (None: the problem's
        ``basis.degree``).  Given, the refinement defaults to ``off``: the basis is kept as asked.
    refine
        ``--refine``: ``auto`` (the default without ``degree``), ``on`` or ``off``
        (:func:`analyse_refined`; module docstring).
    max_degree
        ``--max-degree``: the largest degree the refinement tries.
    refine_budget
        ``--refine-budget``: seconds for the refinement (the first solve always runs).
    file
        The problem file named in the diagnosis' suggested commands (default the problem's file).
    **options
        Passed to :func:`delaysyn.analysis.analyse`: ``solver``, ``margin``, ``gamma``,
        ``time_limit`` (seconds per solve), ``conservatism``, ``ipm_options``, ``max_memory``.

    Returns
    -------
    AnalysisResult
        ``status`` is ``certified`` only when the certificate rebuilt in numpy holds; a
        result that is not certified carries its ``diagnosis``; ``refinement`` lists the
        degrees tried when the degree was raised.

    See Also
    --------
    delaysyn.analysis.analyse : Theorem 1 once, at the basis given (no refinement, no diagnosis).

    Examples
    --------
    >>> import delaysyn
    >>> pb = delaysyn.load_problem("problems/example_4_1.yaml")
    >>> res = delaysyn.analyse(pb)                       # doctest: +SKIP
    >>> res.status, res.basis["degree"]                  # doctest: +SKIP
    ('certified', 3)
    >>> delaysyn.analyse(pb, refine="off").gamma         # doctest: +SKIP
    0.5510962...
    """
    if degree is not None:
        problem = with_degree(problem, degree)
    policy = refine if refine is not None else ("off" if degree is not None else "auto")
    name = file if file is not None else problem.file
    if name is not None and name.startswith("<"):  # Problem.from_matrices: no file to name
        name = None
    return analyse_refined(
        problem, r1, r2, K, policy=policy, max_degree=max_degree, budget=refine_budget, file=name, **options
    )
