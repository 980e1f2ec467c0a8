"""The solver chain: the one policy that turns backends' answers into a :class:`delaysyn.status.Status`.

With ``AUTO`` (:data:`AUTO_ORDER`), delaysyn's own IPM first (:mod:`delaysyn.solvers.ipm_backend`),
then QICS, Clarabel (:mod:`delaysyn.solvers.cvxpy_backend`), MOSEK and COPT, each external backend
(:mod:`delaysyn.solvers.raw`) only when its Python package is installed.
For each backend in turn:

* its answer is re-checked by the program's certificate (``program.certify``): a point whose
  certificate holds is ``certified``, otherwise ``unverified``;
* a backend whose gap bounds the objective (``proves_gap``) is accepted only when that gap
  is at most ``policy.accept_gap`` (on gamma = sqrt(mu) when ``policy.gap_on_gamma``); a
  certified but inaccurate answer is ``certified_inaccurate`` in the log and the next backend runs;
* an ``unverified`` point is solved again with the margin ``policy.margin_factor`` times
  larger, and at least :data:`TOLERANCE_FACTOR` times the rounding tolerance of the
  conditions it failed (:func:`next_margin`: a solver's point sits at the margin, so a
  margin below the certificate's tolerance, which grows with the size of the LMI's entries,
  could never be certified), ``policy.margin_retries`` times (not under a time limit);
* ``infeasible`` (a verified Farkas certificate) and ``timeout`` are final;
* with ``policy.keep_inaccurate``, a certified but inaccurate answer is the result when no
  later backend certifies;
* when every backend fails, an ``unverified`` answer (a point whose certificate fails) is
  the result rather than a later ``solver_error`` (a licence refusal, a crash).

Status translation (:func:`status_of`): a point -> certified / unverified; ``infeasible`` ->
infeasible; ``user_limit`` under a time limit -> timeout; anything else -> solver_error (an
unverified infeasibility claim too).  Every solve is one row of ``ChainResult.tried``:
``{name, status, verdict, margin, gap, iterations, solve_time, message}`` (the message says why
a backend refused: no licence, the licence's size limit).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delaysyn.errors import DelaysynError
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
from delaysyn.solvers.copt_backend import COPTBackend
from delaysyn.solvers.cvxpy_backend import CvxpyBackend
from delaysyn.solvers.ipm_backend import IPMBackend
from delaysyn.solvers.mosek_backend import MOSEKBackend
from delaysyn.solvers.qics_backend import QICSBackend
from delaysyn.status import SolverStatus, Status

#: What a backend may raise that is a failure to solve, not a bug: a ``solver_error`` row.
SOLVER_FAULTS = (SolverFailure, np.linalg.LinAlgError, FloatingPointError)
#: The backends over an external SDP solver, by ``--solver`` name (delaysyn.solvers.raw).
DIRECT: dict[str, type[Any]] = {"COPT": COPTBackend, "MOSEK": MOSEKBackend, "QICS": QICSBackend}
#: ``AUTO``: the order, by measurement (docs/solvers.md, "The chain").
AUTO_ORDER = (IPM, "QICS", ROBUST_SOLVER, "MOSEK", "COPT")
#: The log's word for a certified answer whose gap is too large.
CERTIFIED_INACCURATE = "certified_inaccurate"


@dataclass(frozen=True)
class Policy:
    """How the chain accepts an answer (module docstring)."""

    accept_gap: float = ACCEPT_GAP
    gap_on_gamma: bool = True  # the objective is mu = gamma^2 and the gap is judged on gamma
    margin_retries: int = 1
    margin_factor: float = 100.0
    keep_inaccurate: bool = True
    time_limit: float | None = None  # seconds for the whole chain; then the status is timeout


#: Theorem 1 (an analysis): gamma to ACCEPT_GAP, one retry with a 100x margin, the inaccurate kept.
ANALYSIS = Policy()
#: A step of a synthesis (Theorem 2, Algorithm 1): the objective to ACCEPT_GAP_STEP, no retry.
STEP = Policy(accept_gap=ACCEPT_GAP_STEP, gap_on_gamma=False, margin_retries=0, keep_inaccurate=False)


@dataclass(frozen=True)
class ChainResult:
    """The chain's answer: the status, the outcome and certificate behind it, the log."""

    status: Status
    outcome: SolveOutcome
    certificate: Any  # delaysyn.certificate.Certificate of the outcome's values, or None
    margin: float  # the margin of the solve behind the outcome
    accurate: bool
    tried: tuple[dict[str, Any], ...] = ()
    first: str = ""  # the first backend's name
    build_time: float | None = None  # totals over every solve (None: no solve ran)
    solve_time: float | None = None
    verify_time: float | None = None

    @property
    def accepted(self) -> bool:
        return self.status == Status.CERTIFIED and self.accurate

    @property
    def fallback_used(self) -> bool:
        return self.outcome.solver != self.first


def solver_chain(name: str | None) -> list[str]:
    """The solvers tried in turn for ``--solver name``.

    ``AUTO`` (the default) is :data:`AUTO_ORDER` (docs/solvers.md, "The chain"), each of COPT,
    MOSEK and QICS only when its Python package is installed (one without a licence refuses,
    and the chain goes on).  Any other name forces that one solver: delaysyn's ``IPM``, a
    direct backend (:data:`DIRECT`) or a solver cvxpy has; an unknown name is a
    :class:`delaysyn.errors.DelaysynError` that lists the available ones.
    """
    name = (name or DEFAULT_SOLVER).upper()
    if name == IPM:
        return [name]
    if name != "AUTO":
        known = available_solvers()
        if name not in known:
            raise DelaysynError(
                f"unknown solver '{name}'; available: {', '.join(['AUTO', *known])}", field="--solver"
            )
        return [name]
    return [n for n in AUTO_ORDER if n not in DIRECT or DIRECT[n]().available()]


def available_solvers() -> list[str]:
    """The names ``--solver`` accepts besides AUTO: IPM, the direct backends, the SDP solvers of cvxpy."""
    import cvxpy as cp
    from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC

    def sdp(name: str) -> bool:
        cones = getattr(SOLVER_MAP_CONIC.get(name), "SUPPORTED_CONSTRAINTS", ())
        return any("PSD" in c.__name__ for c in cones)

    cvx = sorted(s for s in cp.installed_solvers() if sdp(s))
    return list(dict.fromkeys([IPM, *DIRECT, ROBUST_SOLVER, *cvx]))


def backends(name: str | None, ipm_options: Any = None) -> list[Backend]:
    """The backends of :func:`solver_chain` (``ipm_options``: :class:`delaysyn.ipm.Options` of the IPM)."""
    out: list[Backend] = []
    for n in solver_chain(name):
        out.append(IPMBackend(ipm_options) if n == IPM else DIRECT[n]() if n in DIRECT else CvxpyBackend(n))
    return out


def status_of(outcome: SolveOutcome, certificate: Any, time_limit: float | None) -> Status:
    """The one status translation (module docstring)."""
    if certificate is not None:
        return Status.CERTIFIED if certificate.ok else Status.UNVERIFIED
    if outcome.status == SolverStatus.INFEASIBLE:
        return Status.INFEASIBLE
    if outcome.status == SolverStatus.USER_LIMIT and time_limit is not None:
        return Status.TIMEOUT
    return Status.SOLVER_ERROR


def _gap_ok(outcome: SolveOutcome, policy: Policy) -> bool:
    if outcome.gap is None:
        return False
    gap = gamma_gap(outcome.gap) if policy.gap_on_gamma else outcome.gap
    return gap <= policy.accept_gap


@dataclass
class _Log:
    """The rows and the time totals of a run of the chain."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    build: float | None = None
    solve: float | None = None
    verify: float | None = None

    def add(self, outcome: SolveOutcome, verdict: str, margin: float, verify: float) -> None:
        self.build = (self.build or 0.0) + outcome.build_time
        self.solve = (self.solve or 0.0) + outcome.solve_time
        self.verify = (self.verify or 0.0) + verify
        self.rows.append({
            "name": outcome.solver, "status": outcome.status, "verdict": verdict, "margin": margin,
            "gap": outcome.gap, "iterations": outcome.iterations, "solve_time": outcome.solve_time,
            "message": outcome.message,
        })  # fmt: skip


def _solve_once(
    backend: Backend, program: Program, margin: float, limit: float | None, build_start: float | None
) -> SolveOutcome:
    """One solve; a solver fault (:data:`SOLVER_FAULTS`) becomes a ``solver_error`` outcome."""
    t = time.perf_counter()
    try:
        return backend.solve(program, margin=margin, time_limit=limit, build_start=build_start)
    except SOLVER_FAULTS as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return SolveOutcome(
            solver=backend.name, status=SolverStatus.SOLVER_ERROR, message=message,
            solve_time=time.perf_counter() - t,
        )  # fmt: skip


def _run_backend(
    program: Program, backend: Backend, policy: Policy, margin: float, deadline: float | None,
    build_start: float | None, log: _Log,
) -> ChainResult:  # fmt: skip
    """One backend with its margin retries (module docstring)."""
    outcome = SolveOutcome(solver=backend.name, status=SolverStatus.USER_LIMIT, message="no time left")
    result = ChainResult(Status.TIMEOUT, outcome, None, margin, False)
    used = margin
    for _ in range(policy.margin_retries + 1):
        limit = None if deadline is None else deadline - time.perf_counter()
        if limit is not None and limit <= 0:
            break
        outcome = _solve_once(backend, program, used, limit, build_start)
        build_start = None
        t = time.perf_counter()
        cert = program.certify(outcome.values) if outcome.values else None
        status = status_of(outcome, cert, policy.time_limit)
        accurate = not (program.has_objective and backend.proves_gap) or _gap_ok(outcome, policy)
        verdict = CERTIFIED_INACCURATE if status == Status.CERTIFIED and not accurate else str(status)
        log.add(outcome, verdict, used, time.perf_counter() - t)
        result = ChainResult(status, outcome, cert, used, accurate)
        if status != Status.UNVERIFIED or policy.time_limit is not None:
            break
        used = next_margin(used, cert, policy)
    return result


#: A retry's margin is at least this many times the tolerance of the conditions that failed ...
TOLERANCE_FACTOR = 2.0
#: ... up to this: a larger tolerance means entries of 1e10 and more (or a garbage point), which
#: a margin cannot mend and which would only make the problem infeasible.
MAX_RETRY_MARGIN = 1e-3


def next_margin(used: float, cert: Any, policy: Policy) -> float:
    """The margin of the retry after an ``unverified`` point with the certificate ``cert``.

    ``policy.margin_factor`` times ``used``, raised to :data:`TOLERANCE_FACTOR` times the
    largest rounding tolerance among the conditions whose margin did not exceed it, as long as
    that is at most :data:`MAX_RETRY_MARGIN`.
    """
    tols = {} if cert is None else cert.tolerances
    failed = [TOLERANCE_FACTOR * t for k, t in tols.items() if not cert.margins[k] > t]
    needed = max(failed, default=0.0)
    return max(used * policy.margin_factor, needed if needed <= MAX_RETRY_MARGIN else 0.0)


def solve_chain(
    program: Program,
    chain: Sequence[Backend],
    *,
    margin: float,
    policy: Policy = ANALYSIS,
    build_start: float | None = None,
) -> ChainResult:
    """Solve ``program`` along ``chain`` under ``policy``: the accepted answer, or the best there is.

    ``build_start`` (a ``time.perf_counter`` value) is when the first build began.
    """
    t_start = time.perf_counter()
    deadline = None if policy.time_limit is None else t_start + policy.time_limit
    log = _Log()
    result: ChainResult | None = None
    kept: ChainResult | None = None
    unverified: ChainResult | None = None
    for backend in chain:
        result = _run_backend(program, backend, policy, margin, deadline, build_start, log)
        build_start = None
        if (
            policy.keep_inaccurate
            and kept is None
            and result.status == Status.CERTIFIED
            and not result.accurate
        ):
            kept = result
        if unverified is None and result.status == Status.UNVERIFIED:
            unverified = result
        if result.accepted or result.status in (Status.INFEASIBLE, Status.TIMEOUT):
            break
    assert result is not None, "an empty solver chain"
    if result.status != Status.CERTIFIED and kept is not None:
        result = kept  # a valid certificate beats a failed robust solve
    elif result.status == Status.SOLVER_ERROR and unverified is not None:
        result = unverified  # a point that fails its certificate says more than a refusal
    return ChainResult(
        result.status, result.outcome, result.certificate, result.margin, result.accurate, tuple(log.rows),
        first=chain[0].name, build_time=log.build, solve_time=log.solve, verify_time=log.verify,
    )  # fmt: skip


@dataclass(frozen=True)
class SolverOptions:
    """The solver chain (``AUTO`` or one solver's name), the margin of the strict LMIs, the IPM's settings."""

    solver: str = DEFAULT_SOLVER
    margin: float = DEFAULT_MARGIN
    ipm: Any = None  # delaysyn.ipm.Options (None: the defaults)

    @classmethod
    def of(cls, solver: str | None, margin: float | None, ipm_options: Any = None) -> SolverOptions:
        """From keyword arguments where None means the default."""
        return cls(
            solver=(solver or DEFAULT_SOLVER).upper(),
            margin=DEFAULT_MARGIN if margin is None else float(margin),
            ipm=ipm_options,
        )

    def backends(self) -> list[Backend]:
        """The backends of the chain."""
        return backends(self.solver, self.ipm)
