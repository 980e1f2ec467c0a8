"""Why an analysis is not certified, and what to run next.

Theorem 1 is sufficient only: ``infeasible`` proves that *these* LMIs have no
solution with unknowns up to the Farkas certificate's ``x_bound``, not that the system
is unstable.  :func:`diagnose` tells the three usual
causes apart with a check that shares nothing with the LMIs, the spectrum of the
constant-delay closed loop at a few delays of [r1, r2] (a constant delay is one
admissible r(t)):

* ``unstable_delay``: the closed loop is unstable for some constant delay in
  [r1, r2], or not exponentially stable (a root on the imaginary axis, to rounding); no
  certificate can exist for this gain, whatever the basis.
* ``unstable_switching``: stable at every constant delay checked, but a periodic r(t)
  switching between r1 and r2 makes the loop grow (:mod:`delaysyn.tvbound.periodic`, a
  search of a few seconds run for every would-be ``basis`` diagnosis with r1 < r2): no
  method can certify this gain on [r1, r2]; ``proof`` holds the period and the
  monodromy spectral radius.
* ``basis``: stable at every constant delay checked, and no unstable switching found;
  the basis of f is too poor for Theorem 1 (raise ``basis.degree``;
  :func:`delaysyn.refine.auto_refine` does it by itself, and :func:`refined` then says
  which degree to try next).
* ``solver``: the solver failed or ran out of time; the LMIs were not decided.
* ``scaling``: stable, and the verified infeasibility comes from the size bound of the Farkas
  certificate: every solution would need ``mu = gamma^2`` above it (:func:`size_bound_cause`).
* ``unknown``: the constant-delay spectrum could not be computed (the message says why).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

from delaysyn.errors import DelaysynError
from delaysyn.model import Problem, check_gain
from delaysyn.rerun import Rerun
from delaysyn.results import Diagnosis
from delaysyn.status import UNPROVEN, Status

#: Constant delays checked across [r1, r2] (both ends included).
POINTS = 5
#: Seconds of the search for an unstable periodic switching (0: no search).
SWITCHING_SECONDS = 3.0

UNSTABLE_DELAY, BASIS, SOLVER, UNKNOWN, NONE = "unstable_delay", "basis", "solver", "unknown", "none"
UNSTABLE_SWITCHING = "unstable_switching"
SCALING = "scaling"
#: The kinds after which no basis (no degree) can give a certificate.
HOPELESS = (UNSTABLE_DELAY, UNSTABLE_SWITCHING, SCALING)


class Check(NamedTuple):
    """The constant-delay spectrum at one delay: its abscissa and verdict
    (:attr:`delaysyn.verification.spectrum.Spectrum.verdict`)."""

    r: float
    abscissa: float
    verdict: str


def spectral_abscissae(
    problem: Problem, K: np.ndarray, r1: float, r2: float, points: int = POINTS
) -> list[Check]:
    """The rightmost root and the verdict of the constant-delay closed loop at ``points`` delays
    of [r1, r2]."""
    from delaysyn.verification.report import delay_grid
    from delaysyn.verification.stability import spectral_verdict

    return [Check(float(r), *spectral_verdict(problem, K, float(r), r1)) for r in delay_grid(r1, r2, points)]


def diagnose(
    problem: Problem,
    status: str,
    r1: float,
    r2: float,
    K: Any = None,
    *,
    file: str | None = None,
    run: Rerun | None = None,
    points: int = POINTS,
    switching: float = SWITCHING_SECONDS,
) -> Diagnosis:
    """The cause of ``status`` for Theorem 1 on [r1, r2] with gain ``K``.

    Parameters
    ----------
    problem
        The problem analysed.
    status
        The analysis' status (:class:`delaysyn.status.Status`).
    r1, r2
        The delay interval analysed.
    K
        The gain analysed (default the problem's).
    file
        The problem file, for the suggested commands (when ``run`` is not given).
    run
        The options of the run, repeated in the suggested command (default: the file alone).
    points
        Constant delays checked across [r1, r2].
    switching
        Seconds of the search for an unstable periodic switching (:func:`switching_diagnosis`)
        when every constant delay checked is stable (0: none).
    """
    run = run if run is not None else Rerun.of(problem, file)
    if status == Status.CERTIFIED:
        return Diagnosis(NONE, "certified")
    if status in (Status.TIMEOUT, Status.SOLVER_ERROR, Status.UNVERIFIED):
        return _solver_failed(status, run)
    K = check_gain(problem, K)
    try:
        checked = tuple(spectral_abscissae(problem, K, r1, r2, points))
    except (DelaysynError, np.linalg.LinAlgError, ValueError, MemoryError, FloatingPointError) as err:
        msg = f"the constant-delay spectrum could not be computed: {err}; `delaysyn verify` checks it"
        return Diagnosis(UNKNOWN, msg, run.command("verify"))
    pairs = tuple((c.r, c.abscissa) for c in checked)
    worst = max(checked, key=lambda c: c.abscissa)
    if any(c.verdict != "stable" for c in checked):
        return _unstable(problem, checked, r1, r2, run)
    msg = (
        f"stable at the {len(checked)} constant delays checked in [{r1:g}, {r2:g}] (rightmost root "
        f"{worst.abscissa:.3g} at r = {worst.r:g}): the basis of f is too poor for Theorem 1"
    )
    from delaysyn.problem import MAX_DEGREE

    degree = problem.basis.degree
    if degree >= MAX_DEGREE:
        basis = Diagnosis(BASIS, msg + f"; {MAX_DEGREE} is the largest degree", "", pairs)
    else:
        basis = Diagnosis(BASIS, msg + f"; try degree {degree + 1}", run.command(degree=degree + 1), pairs)
    return switching_diagnosis(basis, problem, K, r1, r2, run=run, seconds=switching)


def _unstable(problem: Problem, checked: tuple[Check, ...], r1: float, r2: float, run: Rerun) -> Diagnosis:
    """``unstable_delay``: a constant delay of [r1, r2] with a root in the right half plane or on the axis."""
    bad = [c for c in checked if c.verdict != "stable"]
    worst = max(bad, key=lambda c: c.abscissa)
    where = "every" if len(bad) == len(checked) else "a"
    if all(c.verdict == "marginal" for c in bad):
        what = "not exponentially stable (a root on the axis)"
    else:
        what = "unstable"
    msg = (
        f"the closed loop is {what} at {where} constant delay in [{r1:g}, {r2:g}] "
        f"(rightmost root {worst.abscissa:.3g} at r = {worst.r:g}): no certificate can exist for this gain"
    )
    nxt = run.command("synthesise") if problem.p > 0 else ""
    msg += "; synthesise looks for a stabilising gain" if nxt else " (the system has no input to feed back)"
    return Diagnosis(UNSTABLE_DELAY, msg, nxt, tuple((c.r, c.abscissa) for c in checked))


def switching_diagnosis(
    diagnosis: Diagnosis,
    problem: Problem,
    K: np.ndarray,
    r1: float,
    r2: float,
    *,
    run: Rerun,
    seconds: float = SWITCHING_SECONDS,
) -> Diagnosis:
    """A ``basis`` diagnosis, or ``unstable_switching`` when a periodic r(t) is proven to make the loop grow.

    Parameters
    ----------
    diagnosis
        The ``basis`` diagnosis (any other kind is returned as it is).
    problem, K
        The problem and the gain (p x n).
    r1, r2
        The delay interval; nothing switches when ``r1 == r2``.
    run
        The options of the run, repeated in the suggested command.
    seconds
        Time for the search (:func:`delaysyn.tvbound.periodic.periodic_instability`); 0: no search.

    Returns
    -------
    Diagnosis
        ``unstable_switching`` with ``proof`` = the search's answer when it proves instability;
        otherwise ``diagnosis``.
    """
    from delaysyn.tvbound.periodic import periodic_instability

    if diagnosis.kind != BASIS or seconds <= 0 or not r2 > r1:
        return diagnosis
    try:
        found = periodic_instability(problem, K, r1, r2, seconds=seconds)
    except (DelaysynError, np.linalg.LinAlgError, ValueError, MemoryError, FloatingPointError):
        return diagnosis  # the search could not run: the basis diagnosis stands
    if not found or not found["proven"]:
        return diagnosis
    whom = " for this gain" if problem.p > 0 else ""
    if found.get("signal") == "accelerating":
        signal = (
            f"a periodic r(t) in [{r1:g}, {r2:g}] (period {found['period']:.4g}) taking the delay that "
            "speeds up the motion most"
        )
    else:
        signal = (
            f"r(t) switching periodically between {r1:g} and {r2:g} (period {found['period']:.4g}, "
            f"{found['duty']:.0%} of it at r2)"
        )
    msg = (
        f"not certifiable by any method{whom}: stable at every constant delay checked, but {signal} "
        f"makes the loop grow: monodromy spectral radius {found['rho_h']:.4g} > 1 "
        f"({found['rho_h2']:.4g} at the half step)"
    )
    nxt = run.command("synthesise") if problem.p > 0 else ""
    if not nxt:
        msg += " (the system has no input to feed back)"
    return Diagnosis(UNSTABLE_SWITCHING, msg, nxt, diagnosis.abscissae, found)


#: The solver tried next after a failure, and the factor of the margin or the time limit.
OTHER_SOLVER, MORE = "CLARABEL", 10


def _solver_failed(status: str, run: Rerun) -> Diagnosis:
    """A ``solver`` diagnosis: more time after a timeout, else another solver or a larger margin."""
    from delaysyn.solvers import DEFAULT_MARGIN

    if status == Status.TIMEOUT and run.time_limit is not None:
        more = MORE * run.time_limit
        msg = f"the solver ran out of time: try a {MORE}x longer --time-limit ({more:g} s)"
        return Diagnosis(SOLVER, msg, run.command(time_limit=more))
    what = "ran out of time" if status == Status.TIMEOUT else f"did not decide the LMIs ({status})"
    if (run.solver or "").upper() != OTHER_SOLVER:
        return Diagnosis(SOLVER, f"the solver {what}: try the solver {OTHER_SOLVER} (or a larger --margin)",
                         run.command(solver=OTHER_SOLVER))  # fmt: skip
    margin = MORE * (DEFAULT_MARGIN if run.margin is None else run.margin)
    return Diagnosis(SOLVER, f"the solver {what}: try a {MORE}x larger --margin ({margin:g})",
                     run.command(margin=margin))  # fmt: skip


def proof_refused(res: Any) -> bool:
    """Whether ``res`` is unverified by its proof alone (its floating-point certificate held)."""
    return res.status == Status.UNVERIFIED and str(getattr(res, "unproven", "")).startswith(UNPROVEN)


def proof_failed(run: Rerun) -> Diagnosis:
    """A ``solver`` diagnosis for a proof that failed where the floating-point certificate held.

    The solver's point passed the floating-point test, so another solver is not what is missing:
    the proof's last step compares what the LMIs leave out with their reserve, which a larger
    margin widens (``unproven`` in the result says which step failed).
    """
    from delaysyn.solvers import DEFAULT_MARGIN

    margin = MORE * (DEFAULT_MARGIN if run.margin is None else run.margin)
    msg = (
        "the floating-point certificate holds but its proof in ball arithmetic does not (the status "
        f"says which step): try a {MORE}x larger --margin ({margin:g}), which widens the reserve the "
        "proof needs"
    )
    return Diagnosis(SOLVER, msg, run.command(margin=margin))


def refined(
    diagnosis: Diagnosis,
    degrees: list[int],
    *,
    file: str | None = None,
    run: Rerun | None = None,
    limit: int,
    budget_spent: bool = False,
) -> Diagnosis:
    """A ``basis`` diagnosis after the degrees ``degrees`` were tried without a certificate.

    Parameters
    ----------
    diagnosis
        The diagnosis at the first degree (its kind is kept unless it is ``basis``).
    degrees
        The degrees tried, in order.
    file
        The problem file, for the suggested command (when ``run`` is not given).
    run
        The options of the run, repeated in the suggested command.
    limit
        The largest degree the basis takes (``basis.degree`` is at most this).
    budget_spent
        The time budget stopped the refinement before the max degree.

    Returns
    -------
    Diagnosis
        The same kind, the message ending with the degrees tried (and, when the time ran
        out, that a larger ``--refine-budget`` also goes on), and ``next`` the command with
        the next larger degree.
    """
    if diagnosis.kind != BASIS or not degrees:
        return diagnosis
    if run is None:
        run = Rerun(file or "problem.yaml")
    lo, hi = degrees[0], degrees[-1]
    tried = f"degree {lo}" if lo == hi else f"degrees {lo} to {hi}"
    base = diagnosis.message.rsplit("; try degree", 1)[0]
    if hi >= limit:
        msg = f"{base}; {tried} not enough, and {limit} is the largest degree"
        return dataclasses.replace(diagnosis, message=msg, next="")
    if budget_spent:
        msg = f"{base}; {tried} tried before the time budget ran out: try degree {hi + 1} "
        msg += "(or a larger --refine-budget)"
    else:
        msg = f"{base}; {tried} not enough: try degree {hi + 1} or more"
    return dataclasses.replace(diagnosis, message=msg, next=run.command(degree=hi + 1))


def diagnose_result(
    problem: Problem, res: Any, *, file: str | None = None, run: Rerun | None = None
) -> Diagnosis:
    """:func:`diagnose` for the result ``res``; :func:`size_bound_cause` comes before ``basis``.

    An ``unverified`` result whose floating-point certificate held and whose proof in ball
    arithmetic did not (:data:`UNPROVEN`) is :func:`proof_failed`'s: its solver did decide the LMIs.
    """
    if proof_refused(res):
        return proof_failed(run if run is not None else Rerun.of(problem, file))
    diag = diagnose(problem, res.status, res.r1, res.r2, res.K, file=file, run=run)
    return (size_bound_cause(problem, res, diag) or diag) if diag.kind == BASIS else diag


def size_bound_cause(problem: Problem, res: Any, diag: Diagnosis) -> Diagnosis | None:
    """``scaling`` when a verified infeasibility of a stable loop says nothing about the basis.

    A Farkas certificate proves only that no solution has all its unknowns within ``x_bound``
    (:class:`delaysyn.certificate.Farkas`, in the units of the program solved, whose output is
    divided by ``gamma_scale``).  Every solution has ``mu = gamma^2 / gamma_scale^2`` among its
    unknowns, and a certified gamma is at least the constant-delay gain at r2, hence at least
    :func:`delaysyn.normalise.gain_estimate` (the loop is stable there: ``diag`` is ``basis``).
    When that ``mu`` exceeds ``x_bound``, the certificate excludes no possible solution, at any
    degree: the limit is the output scale (at most ``SCALE_MAX``), not the basis.

    Returns None when the certificate is not of this kind, or gamma is not minimised.
    """
    from delaysyn.normalise import SCALE_MAX, gain_estimate

    fk = res.farkas or {}
    x_bound = fk.get("x_bound")
    if res.status != Status.INFEASIBLE or not fk.get("verified") or x_bound is None:
        return None
    if res.sdp.get("gamma_scale_source") != "estimate":  # (a checked level, or no L2 gain)
        return None
    s = float(res.sdp.get("gamma_scale") or 1.0)
    gamma_hat = gain_estimate(problem, check_gain(problem, res.K), res.r1, res.r2)
    if not (np.isfinite(gamma_hat) and (gamma_hat / s) ** 2 > x_bound):
        return None
    factor = 10.0 ** np.ceil(np.log10(gamma_hat))
    msg = (
        f"limited by the output scale, not the basis: every solution of Theorem 1 has mu = gamma^2 >= "
        f"{(gamma_hat / s) ** 2:.3g} (gamma >= {gamma_hat:.3g}, the constant-delay gain at r = {res.r2:g}; "
        f"the output scale is at most {SCALE_MAX:g}), above x_bound = {x_bound:.3g}, the size up to which "
        "the Farkas certificate excludes solutions; so this infeasibility says nothing about the basis, "
        "and a higher degree meets the same limit: divide the output (C1, B4, D2 and the kernels C2, B5) "
        f"by {factor:.0e} and multiply the gamma found by it"
    )
    return Diagnosis(SCALING, msg, "", diag.abscissae)
