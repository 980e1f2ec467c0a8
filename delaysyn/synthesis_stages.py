"""The stages a synthesis is made of: the shared context, Theorem 2 at each alpha, the results.

:func:`delaysyn.synthesis.synthesise` (Algorithm 1) and :mod:`delaysyn.synthesis_direct` (the
direct method) are built from these: :func:`make_context` (decomposition, closed loop, supply,
solver), :func:`theorem2_stage` (Theorem 2 (47)-(49), :func:`solve_theorem2`, each gain
analysed by Theorem 1), :func:`final_result` (the final, fresh analysis of the best gain) and
:func:`infeasible_result`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delaysyn import ipm, lemma_weight, solvers
from delaysyn.analysis import analyse
from delaysyn.decomposition import decompose
from delaysyn.errors import DelaysynError
from delaysyn.lmi import theorem2 as th2
from delaysyn.lmi.closed_loop import ClosedLoop, closed_loop
from delaysyn.lmi.supply import SupplyMatrices
from delaysyn.model import Decomposition, Problem
from delaysyn.options import SynthesisOptions
from delaysyn.programs import SupplySetup, supply_setup, theorem2_gamma, theorem2_program
from delaysyn.provenance import provenance
from delaysyn.results import AnalysisResult, Diagnosis, jsonable
from delaysyn.solvers import SolverOptions
from delaysyn.status import Status

#: alpha_{3hat} values tried by ``alpha_search`` (Remark 7), in this order after the given one.
ALPHA_GRID = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0)


@dataclass
class SynthesisResult:
    """The outcome of :func:`delaysyn.synthesis.synthesise`.

    Attributes
    ----------
    status
        The status of the final analysis (``certified``, ``infeasible``,
        ``unverified``, ``solver_error``); ``infeasible`` without a final
        analysis when no start gain was found.
    K
        The synthesised gain (the best certified iterate), or None.
    gamma
        The L2 gain of the final analysis of K (Theorem 1, verified), or None.
    theorem2
        {alpha, K, gamma_theorem2 (Theorem 2's own bound), gamma (Theorem 1 at its K),
        status, tried (one entry per alpha_{3hat} tried)}.
    iterations
        One row per step: of Algorithm 1 (see :func:`delaysyn.lmi.algorithm1.run`), or of
        the direct method's descent from each start (the row's ``start`` says which).
    final
        The final :class:`AnalysisResult` (with the constant-delay lower bound ``conservatism``).
    method
        ``direct`` or ``algorithm1``.
    start
        The start of the winning run: {source, K, gamma}.
    starts
        Direct method: every start tried, {source, K, gamma, status, degree, descended, best_gamma}.
    partial
        The independent checks that failed (a spectrum, a lower bound, a start), each with its
        message: the certified gain is kept, and these say what could not be computed.
    warnings
        A certified gain of doubtful use: gamma still falls as ||K|| grows, or a closed-loop
        mode far faster than the plant's (:mod:`delaysyn.synthesis_checks`).
    diagnosis, farkas
        When no gain is certified: the diagnosis of the best start and its Farkas certificate.
    """

    problem: str
    status: Status
    K: np.ndarray | None
    gamma: float | None
    r1: float
    r2: float
    case: str
    theorem2: dict[str, Any]
    iterations: list[dict[str, Any]]
    timing: dict[str, float]
    final: AnalysisResult | None
    settings: dict[str, Any] = field(default_factory=dict)
    start: dict[str, Any] = field(default_factory=dict)
    stop: str = ""
    method: str = "algorithm1"
    starts: list[dict[str, Any]] = field(default_factory=list)
    evaluations: int = 0  # direct method: Theorem 1 analyses of the descent and the starts
    provenance: dict[str, Any] | None = None  # the problem's name, file and system hash
    partial: list[str] = field(default_factory=list)  # checks that failed (the gain is kept)
    warnings: list[str] = field(default_factory=list)  # a gain that is certified but dubious
    diagnosis: Any = None  # no certified gain: the best start's delaysyn.diagnosis.Diagnosis
    farkas: dict[str, Any] | None = None  # ... and its Farkas certificate, when there is one

    @property
    def certified(self) -> bool:
        return self.status == Status.CERTIFIED

    def with_load_time(self, seconds: float) -> SynthesisResult:
        """A copy whose timing starts with the time spent reading the problem file."""
        return dataclasses.replace(self, timing={"load": seconds, **self.timing})

    def __repr__(self) -> str:
        gamma = "None" if self.gamma is None else f"{self.gamma:.6g}"
        K = None if self.K is None else np.round(np.asarray(self.K, float), 6).tolist()
        return f"SynthesisResult(problem={self.problem!r}, status={str(self.status)!r}, gamma={gamma}, K={K})"

    def summary(self) -> str:
        """A few lines for a person: the verdict, the gain, gamma and how it was found."""
        lines = [f"{self.problem}: synthesis ({self.method}) on [{self.r1:g}, {self.r2:g}]: {self.status}"]
        if self.K is not None:
            lines.append(f"  K = {np.round(np.asarray(self.K, float), 6).tolist()}")
        if self.gamma is not None:
            lines.append(f"  gamma = {self.gamma:.6g} (Theorem 1 at K, verified)")
        if self.start:
            lines.append(f"  start: {self.start.get('source')}, gamma {self.start.get('gamma')}")
        if self.stop:
            lines.append(f"  stopped: {self.stop}")
        lines += [f"  partial: {m}" for m in self.partial] + [f"  warning: {m}" for m in self.warnings]
        if self.diagnosis is not None:
            lines.append(f"  diagnosis: {self.diagnosis.message}")
            if self.diagnosis.next:
                lines.append(f"  next: {self.diagnosis.next}")
        return "\n".join(lines)

    @property
    def gammas(self) -> list[float]:
        """The certified gammas of the winning run: its start, then every accepted step."""
        src = self.start.get("source")
        rows = [r for r in self.iterations if r.get("certified") and r.get("start", src) == src]
        return [g for g in [self.start.get("gamma"), *(r.get("gamma") for r in rows)] if g is not None]

    def to_dict(self) -> dict[str, Any]:
        """The JSON view (numpy -> lists, NaN -> None)."""
        return jsonable(
            {
                "problem": self.problem,
                "status": self.status,
                "gamma": self.gamma,
                "K": self.K,
                "method": self.method,
                "gammas": self.gammas,
                "delay": {"r1": self.r1, "r2": self.r2, "case": self.case},
                "theorem2": self.theorem2,
                "start": self.start,
                "starts": self.starts,
                "evaluations": self.evaluations,
                "iterations": self.iterations,
                "stop": self.stop,
                "settings": self.settings,
                "timing": self.timing,
                "final": self.final.to_dict() if self.final is not None else None,
                "basis": self.final.basis if self.final is not None else None,
                "partial": self.partial,
                "warnings": self.warnings,
                "diagnosis": self.diagnosis.to_dict() if self.diagnosis is not None else None,
                "farkas": self.farkas,
                "provenance": self.provenance,
            }
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SynthesisResult:
        """The result of its JSON view (:meth:`to_dict`; ``delaysyn.load_result`` reads a file).

        Parameters
        ----------
        data
            The JSON object of a synthesis (``delaysyn synthesise -o``, :meth:`to_dict`).

        Returns
        -------
        SynthesisResult
            Equal to the synthesis in every field of the JSON (``gammas`` is derived from
            ``start`` and ``iterations``); ``final`` is an :class:`AnalysisResult` without its
            decision matrices.
        """
        delay, final, K = data["delay"], data.get("final"), data.get("K")
        return cls(
            problem=data["problem"],
            status=Status(data["status"]),
            K=None if K is None else np.asarray(K, dtype=float),
            gamma=data["gamma"],
            r1=delay["r1"],
            r2=delay["r2"],
            case=delay["case"],
            theorem2=dict(data["theorem2"]),
            iterations=list(data["iterations"]),
            timing=dict(data["timing"]),
            final=None if final is None else AnalysisResult.from_dict(final),
            settings=dict(data.get("settings") or {}),
            start=dict(data.get("start") or {}),
            stop=data.get("stop", ""),
            method=data.get("method", "algorithm1"),
            starts=list(data.get("starts") or []),
            evaluations=int(data.get("evaluations", 0)),
            provenance=data.get("provenance"),
            partial=list(data.get("partial") or []),
            warnings=list(data.get("warnings") or []),
            diagnosis=None if data.get("diagnosis") is None else Diagnosis.from_dict(data["diagnosis"]),
            farkas=data.get("farkas"),
        )

    def iteration_rows(self) -> list[dict[str, Any]]:
        """The CSV view: one flat row per iteration (iteration 0 = a start), K entries as K_i_j.

        ``start`` names the start a row descends from and ``won`` marks the winning start's rows.
        """
        rows = []
        won = self.start.get("source")
        src: list[dict[str, Any]] = []
        for st in self.starts or ([self.start] if self.start.get("K") is not None else []):
            src.append({"iteration": 0, "certified": True, "status": "start", **st, "start": st["source"]})
        src += [{"start": won, **r} for r in self.iterations]
        for r in src:
            row = {
                "iteration": r.get("iteration"),
                "gamma": r.get("gamma"),
                "step": r.get("step"),
                "relative_improvement": r.get("relative_improvement"),
                "certified": r.get("certified"),
                "status": r.get("status"),
                "solve_time_s": r.get("solve_time"),
                "start": r.get("start"),
                "won": r.get("start") == won,
            }
            K = r.get("K")
            if K is not None:
                K = np.atleast_2d(np.asarray(K, float))
                for (i, j), val in np.ndenumerate(K):
                    row[f"K_{i}_{j}"] = val
            rows.append(jsonable(row))
        return rows


def solve_theorem2(
    cl: ClosedLoop, supply: SupplySetup, alpha: np.ndarray, solver: SolverOptions
) -> dict[str, Any]:
    """Theorem 2 (47)-(49) at ``alpha``, verified; returns {status, K, gamma_theorem2, values, solve_time}."""
    t0 = time.perf_counter()
    run = solvers.solve_chain(
        theorem2_program(cl, supply, alpha), solver.backends(), margin=solver.margin, policy=solvers.STEP,
        build_start=t0,
    )  # fmt: skip
    values = run.outcome.values
    return {
        "status": run.status,
        "K": th2.gain(values, cl.problem.p) if values else None,
        "gamma_theorem2": theorem2_gamma(values, supply) if values else None,
        "values": values,
        "solve_time": sum(t["solve_time"] for t in run.tried),
        "solver_status": run.outcome.status,
        "solver": run.outcome.solver,
        "tried": list(run.tried),
    }


@dataclass
class Best:
    """The best certified gain of a synthesis so far, reported as soon as it is found.

    ``on_best`` (if any) is called with a row ``{"phase": "best", K, gamma, source, degree,
    certified}`` at every improvement: the command line writes it to ``-o`` and ``--log`` at once.
    """

    on_best: Callable[[dict[str, Any]], None] | None = None
    K: np.ndarray | None = None
    gamma: float | None = None
    source: str = ""
    degree: int = 0
    analysis: AnalysisResult | None = None

    def offer(self, K: Any, gamma: float | None, source: str, degree: int, analysis: Any = None) -> None:
        """Keep ``K`` (certified by Theorem 1 with ``gamma``) when it is the first or beats the best."""
        if self.K is not None and (gamma is None or (self.gamma is not None and gamma >= self.gamma)):
            return
        self.K, self.gamma, self.source, self.degree = np.asarray(K, float).copy(), gamma, source, degree
        self.analysis = analysis
        if self.on_best is not None:
            self.on_best(self.row())

    def row(self) -> dict[str, Any]:
        return {"phase": "best", "K": self.K, "gamma": self.gamma, "source": self.source,
                "degree": self.degree, "certified": True}  # fmt: skip


@dataclass
class Context:
    """What every synthesis stage shares: the problem on [r1, r2], its closed loop, supply and solver.

    ``problem``, ``dec``, ``cl`` and ``supply`` are at one basis degree (``problem.basis.degree``);
    :meth:`at_degree` gives the same context at another.  ``refine`` (``auto``, ``on``, ``off``),
    ``max_degree`` and ``refine_budget`` are the rule of :func:`delaysyn.refine.analyse_refined`
    that every start and the final analysis follow.  ``timing``, ``partial``, ``warnings``,
    ``best`` and the degree cache are shared by every degree's context.
    """

    problem: Problem
    r1: float
    r2: float
    dec: Decomposition
    cl: ClosedLoop
    supply: SupplySetup
    solvers: SolverOptions
    timing: dict[str, float]
    t0: float
    conservatism: bool = True  # the final analysis computes the constant-delay lower bound
    max_memory: float | None = None  # GiB a Theorem 1 program may take (delaysyn.budget)
    refine: str = "off"
    max_degree: int = 8
    refine_budget: float = 60.0
    file: str | None = None  # the problem file, for the commands a diagnosis suggests
    max_gain: float | None = None  # the bound on ||K||_2 of every gain reported
    deadline: float | None = None  # time.perf_counter() at which the synthesis' time is up
    partial: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    best: Best = field(default_factory=Best)
    degrees: dict[int, Context] = field(default_factory=dict, repr=False)

    @property
    def minimise(self) -> bool:
        return self.supply.minimise

    @property
    def solver(self) -> str:
        return self.solvers.solver

    @property
    def margin(self) -> float:
        return self.solvers.margin

    @property
    def ipm_options(self) -> ipm.Options | None:
        return self.solvers.ipm

    @property
    def degree(self) -> int:
        return self.problem.basis.degree

    def J_of(self, mu: Any) -> SupplyMatrices:
        """The supply matrices (32) at ``mu`` (minimised) or at the problem's level."""
        return self.supply.J(mu)

    def time_left(self) -> float | None:
        """Seconds left of the synthesis' time limit (None: no limit)."""
        return None if self.deadline is None else self.deadline - time.perf_counter()

    def analyse(
        self, K: np.ndarray, conservatism: bool = False, time_limit: float | None = None
    ) -> AnalysisResult:
        """Theorem 1 at K at this degree (the constant-delay lower bound only for the reported result)."""
        return analyse(
            self.problem, self.r1, self.r2, K, solver=self.solver, margin=self.margin,
            decomposition=self.dec, conservatism=conservatism, ipm_options=self.ipm_options,
            max_memory=self.max_memory, time_limit=time_limit,
        )  # fmt: skip

    def analyse_refined(
        self, K: np.ndarray, conservatism: bool = False, time_limit: float | None = None
    ) -> AnalysisResult:
        """Theorem 1 at K under the refinement rule (:func:`delaysyn.refine.analyse_refined`).

        At this degree first (with its decomposition); for ``auto`` a gain not certified there, and
        for ``on`` every gain, then goes through the refinement, whose time is at most
        ``refine_budget`` and what is left of the time limit (all of ``refine_budget`` until a
        first gain is certified).  Not certified after a refinement: with its diagnosis.
        """
        from delaysyn.refine import analyse_refined

        first = None
        if self.refine != "on":
            first = self.analyse(K, conservatism, time_limit)
            if first.certified:
                return first
        left = self.time_left()  # (the time limit does not stop the search for a first certified gain)
        budget = self.refine_budget
        if left is not None and self.best.K is not None:
            budget = max(0.0, min(budget, left))
        if first is not None and self.refine == "off":
            return first  # (diagnosed only if it ends up the best start of an uncertified synthesis)
        return analyse_refined(
            self.problem, self.r1, self.r2, K, policy=self.refine,
            max_degree=max(self.max_degree, self.degree), budget=budget, file=self.file,
            solver=self.solver, margin=self.margin, conservatism=conservatism,
            ipm_options=self.ipm_options, max_memory=self.max_memory, time_limit=time_limit,
        )  # fmt: skip

    def at_degree(self, degree: int) -> Context:
        """This context with ``basis.degree = degree`` (its decomposition, closed loop and supply)."""
        from delaysyn.refine import with_degree

        if degree == self.degree:
            return self
        if degree not in self.degrees:
            pb = with_degree(self.problem, degree)
            dec = decompose(pb, self.r1, self.r2)
            cl = closed_loop(pb, dec, lemma_weight=lemma_weight.factor)
            supply = supply_setup(pb, cl.layout, pb.supply.gamma if pb.supply.kind == "l2_gain" else None)
            self.degrees[degree] = dataclasses.replace(self, problem=pb, dec=dec, cl=cl, supply=supply)
        return self.degrees[degree]

    def offer(self, an: AnalysisResult, source: str) -> None:
        """Keep ``an``'s gain as the best so far when it is certified and better."""
        if an.certified:
            self.best.offer(an.K, an.gamma, source, int(an.basis.get("degree", self.degree)), an)

    def settings(self, options: SynthesisOptions, alpha_search: bool | None) -> dict[str, Any]:
        """The ``settings`` section of the result."""
        chain = {"solver": self.solver, "margin": self.margin, "alpha_search": alpha_search}
        refine = {"degree": self.degree, "refine": self.refine, "max_degree": self.max_degree,
                  "refine_budget": self.refine_budget}  # fmt: skip
        return {**options.settings(), **chain, **refine}


def make_context(
    problem: Problem, r1: float | None, r2: float | None, solver: str | None, margin: float | None,
    decomposition: Decomposition | None, ipm_options: ipm.Options | None = None,
    max_memory: float | None = None, conservatism: bool = True, **rule: Any,
) -> Context:  # fmt: skip
    """Decompose (unless given) and build the closed loop; refuse a problem without an input.

    ``rule``: the further fields of :class:`Context` (``refine``, ``max_degree``, ``refine_budget``,
    ``file``, ``max_gain``, ``deadline``, ``best``).

    A problem whose Theorem 1 program cannot fit in ``max_memory`` GiB (default: a share of the
    memory available) is refused before the decomposition or the closed loop (:mod:`delaysyn.budget`).
    """
    from delaysyn import budget

    t_all = time.perf_counter()
    r1 = problem.r1 if r1 is None else float(r1)
    r2 = problem.r2 if r2 is None else float(r2)
    if problem.p == 0:
        raise DelaysynError(
            "has no input (B1, B2, B4, B5 are zero, p = 0): use 'analyse' (Remark 6)",
            file=problem.file,
            field="system",
        )
    t = time.perf_counter()
    if decomposition is None:
        budget.check_problem(problem, max_memory)
    dec = decomposition if decomposition is not None else decompose(problem, r1, r2)
    timing = {"decompose": time.perf_counter() - t}
    try:
        cl = closed_loop(problem, dec, lemma_weight=lemma_weight.factor)
    except DelaysynError as err:
        raise err.with_context(file=problem.file) from None
    gamma = problem.supply.gamma if problem.supply.kind == "l2_gain" else None
    supply = supply_setup(problem, cl.layout, gamma)
    K0 = np.zeros((problem.p, problem.n))
    size = budget.theorem1_size(cl, K0, supply.J(1.0 if supply.minimise else None), supply.minimise)
    budget.check_memory(size, max_memory, file=problem.file)
    return Context(
        problem=problem, r1=r1, r2=r2, dec=dec, cl=cl, supply=supply,
        solvers=SolverOptions.of(solver, margin, ipm_options), timing=timing, t0=t_all, max_memory=max_memory,
        conservatism=conservatism, **rule,
    )  # fmt: skip


#: What ``theorem2["grid"]`` says about the alpha_{3hat} grid.
GRID_NOT_TRIED = "not tried"
GRID_NOT_NEEDED = "not needed: the given alpha gave a certified start"
GRID_AFTER_FAILURE = "tried because the given alpha failed"
GRID_ALWAYS = "tried at every alpha (alpha_search)"


def _theorem2_at(ctx: Context, a: np.ndarray, alpha3: float) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Theorem 2 at ``a``, and Theorem 1 at its gain: (the ``tried`` entry, the start or None)."""
    from delaysyn.synthesis_checks import bounded

    res = solve_theorem2(ctx.cl, ctx.supply, a, ctx.solvers)
    if res["K"] is not None:
        res["K"] = bounded(res["K"], ctx.max_gain)
    entry = {
        "alpha3": alpha3, "status": res["status"], "gamma_theorem2": res["gamma_theorem2"],
        "K": res["K"], "gamma": None, "solve_time": res["solve_time"],
    }  # fmt: skip
    if res["status"] != "certified":
        return entry, None
    an = ctx.analyse_refined(res["K"])
    ctx.offer(an, f"theorem2 alpha3={alpha3:g}")
    entry.update(gamma=an.gamma, analysis_status=an.status, degree=an.basis.get("degree"))
    return entry, ({"alpha": a, "alpha3": alpha3, "res": res, "analysis": an} if an.certified else None)


def theorem2_stage(
    ctx: Context,
    options: SynthesisOptions,
    alpha3: float | None,
    grid: str,
    report: Callable[[dict[str, Any]], None] | None = None,
    tried: list[dict[str, Any]] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Theorem 2 at the given alpha, then (``grid``) at the other alpha_{3hat} of :data:`ALPHA_GRID`.

    ``grid`` is ``"never"``, ``"if_infeasible"`` (the grid when the given alpha gives no
    certified start) or ``"always"``.  ``tried``: the entries of an earlier call at the same
    alpha (none of them certified); their alpha_{3hat} are not solved again.
    Returns (the ``theorem2`` JSON section, the certified starts as {alpha, res, analysis}, best first);
    the section's ``tried`` has every alpha_{3hat} solved and its outcome, ``grid`` what was done.
    """
    if ctx.problem.point_delays:  # (49) needs x' affine in K; the point delays' x'(t) terms are quadratic
        return {"status": "skipped", "tried": list(tried or []), "grid": GRID_POINT_DELAYS}, []
    t = time.perf_counter()
    lay = ctx.cl.layout
    a_given = th2.alpha_vector(lay, options.alpha, alpha3)
    i3 = th2.hat3(lay)
    candidates = [float(a_given[i3 - 1])]
    grid_values = [g for g in ALPHA_GRID if not np.isclose(g, candidates[0])]
    if grid == "always":
        candidates += grid_values
    tried = list(tried or [])
    good: list[dict[str, Any]] = []
    k = 0
    while k < len(candidates):
        a = a_given.copy()
        a[i3 - 1] = candidates[k]
        if not any(np.isclose(e["alpha3"], candidates[k]) for e in tried):
            entry, start = _theorem2_at(ctx, a, candidates[k])
            good += [start] if start is not None else []
            tried.append(entry)
            if report:
                report({"phase": "theorem2", **entry})
        if k == 0 and not good and grid == "if_infeasible":
            candidates += grid_values
        k += 1
    ctx.timing["theorem2"] = ctx.timing.get("theorem2", 0.0) + time.perf_counter() - t
    good.sort(key=lambda c: np.inf if c["analysis"].gamma is None else c["analysis"].gamma)
    return _theorem2_section(a_given, i3, tried, good, _grid_note(grid, len(candidates) > 1)), good


#: ``theorem2["grid"]`` of a problem with point delays, for which Theorem 2 is not built.
GRID_POINT_DELAYS = "not used: Theorem 2 is not built for point delays (the direct method starts from LQR)"


def _grid_note(grid: str, searched: bool) -> str:
    """``theorem2["grid"]``: whether the alpha_{3hat} grid was tried, and why."""
    if grid == "always":
        return GRID_ALWAYS
    if searched:
        return GRID_AFTER_FAILURE
    return GRID_NOT_NEEDED if grid == "if_infeasible" else GRID_NOT_TRIED


def _theorem2_section(
    a_given: np.ndarray, i3: int, tried: list[dict[str, Any]], good: list[dict[str, Any]], note: str
) -> dict[str, Any]:
    """The ``theorem2`` JSON section: the best certified start's alpha, else the given alpha's outcome."""
    theorem2: dict[str, Any] = {
        "alpha": {i + 1: float(x) for i, x in enumerate(a_given)}, "hat3": i3,
        "status": tried[0]["status"], "K": tried[0]["K"], "gamma_theorem2": tried[0]["gamma_theorem2"],
        "gamma": tried[0]["gamma"], "tried": tried, "grid": note,
    }  # fmt: skip
    if good:
        best = good[0]
        theorem2.update(
            alpha={i + 1: float(x) for i, x in enumerate(best["alpha"])}, status=best["res"]["status"],
            K=best["res"]["K"], gamma_theorem2=best["res"]["gamma_theorem2"], gamma=best["analysis"].gamma,
        )  # fmt: skip
    return theorem2


def grid_mode(alpha_search: bool | None, method: str) -> str:
    """The ``grid`` of :func:`theorem2_stage` for ``alpha_search`` (None: automatic) and ``method``.

    Algorithm 1 starts from Theorem 2: unless ``alpha_search`` is False, the grid is tried
    when the given alpha fails.  The direct method has other starts: ``True`` tries every
    alpha of the grid, None the grid only when no start at all is certified (see
    :func:`delaysyn.synthesis_direct.run_direct`), False never.
    """
    if alpha_search is False:
        return "never"
    if method == "algorithm1":
        return "if_infeasible"
    return "always" if alpha_search else "never"


def infeasible_result(
    ctx: Context, theorem2: dict[str, Any], settings: dict[str, Any], tried: list[tuple[str, Any]] = (),
    **extra: Any,
) -> SynthesisResult:  # fmt: skip
    """The result when no start gain is certified (no exception), with the best start's diagnosis.

    ``tried``: (source, analysis) of every start analysed; the diagnosis is that of the first start
    whose closed loop is stable at every constant delay checked (``basis``), else of the first one.
    """
    ctx.timing["total"] = time.perf_counter() - ctx.t0
    diag, farkas, said = _best_diagnosis(ctx, tried)
    return SynthesisResult(
        problem=ctx.problem.name, status=Status.INFEASIBLE, K=None, gamma=None, r1=ctx.r1, r2=ctx.r2,
        case=ctx.cl.layout.case, theorem2=theorem2, iterations=[], timing=ctx.timing, final=None,
        settings=settings, stop=_no_start(ctx, theorem2, [s for s, _ in tried], said),
        provenance=provenance(ctx.problem), partial=ctx.partial, diagnosis=diag, farkas=farkas, **extra,
    )  # fmt: skip


def _best_diagnosis(ctx: Context, tried: Any) -> tuple[Any, dict[str, Any] | None, str]:
    """The diagnosis of the best start (see :func:`infeasible_result`), with a ``next`` for synthesis."""
    from delaysyn.diagnosis import BASIS, diagnose, proof_failed, proof_refused
    from delaysyn.rerun import Rerun

    found = [(s, an) for s, an in tried if an is not None]
    if not found:
        return None, None, ""
    for _, an in found:
        if an.diagnosis is None:
            name = ctx.file or f"{ctx.problem.name}.yaml"
            if proof_refused(an):
                an.diagnosis = proof_failed(Rerun.of(ctx.problem, name, margin=ctx.margin))
            else:
                an.diagnosis = diagnose(ctx.problem, an.status, ctx.r1, ctx.r2, an.K, file=name)
    source, an = next(((s, a) for s, a in found if a.diagnosis.kind == BASIS), found[0])
    diag = dataclasses.replace(an.diagnosis, next=_synthesis_next(ctx, an))
    return diag, an.farkas, f"best start {source}: {diag.message}"


def _synthesis_next(ctx: Context, an: AnalysisResult) -> str:
    """A ``delaysyn synthesise`` command worth running after an uncertified synthesis."""
    from delaysyn.diagnosis import BASIS, SOLVER, proof_refused
    from delaysyn.refine import DEGREE_LIMIT

    name = ctx.file or f"{ctx.problem.name}.yaml"
    degree = max(int(an.basis.get("degree", ctx.degree)), ctx.degree)
    kind = an.diagnosis.kind
    if kind == BASIS and degree < DEGREE_LIMIT:
        return f"delaysyn synthesise {name} --degree {degree + 1}"
    if kind == SOLVER and proof_refused(an):
        from delaysyn.diagnosis import MORE

        return f"delaysyn synthesise {name} --margin {MORE * ctx.margin:g}"  # (the proof's reserve)
    if kind == SOLVER:
        return f"delaysyn synthesise {name} --solver CLARABEL"
    search = "" if ctx.problem.point_delays else " --alpha-search"  # (no Theorem 2 with point delays)
    if ctx.max_gain is not None:
        return f"delaysyn synthesise {name} --max-gain {10 * ctx.max_gain:g}{search}"
    return f"delaysyn synthesise {name}{search} --degree {min(degree + 1, DEGREE_LIMIT)}"


def _no_start(ctx: Context, theorem2: dict[str, Any], sources: list[str], said: str) -> str:
    """Why there is no start gain: every alpha_{3hat} tried and its outcome, the other starts tried."""
    alphas = ", ".join(f"{e['alpha3']:g} {e['status']}" for e in theorem2.get("tried", []))
    others = [s for s in sources if not s.startswith("theorem2")]
    if theorem2.get("status") == "skipped":
        text = "Theorem 2 is not built for point delays"
    else:
        text = f"Theorem 2 gave no certified start (alpha3 {alphas})"
    if others:
        text += f"; no other start is certified ({', '.join(others)})"
    return f"{text}; {said}" if said else text


def final_result(ctx: Context, K: np.ndarray, best: Any = None, **fields: Any) -> SynthesisResult:
    """The final, fresh analysis of the best gain (with the constant-delay lower bound) as the result.

    The final analysis follows the refinement rule at the gain's degree.  When it, or its lower
    bound, raises (an independent check that cannot be computed), the analysis of the same gain
    made during the search (``best``, certified) is the result's, and the failure a ``partial``
    note; a gain is never lost.  The warnings of :mod:`delaysyn.synthesis_checks` are added.
    """
    from delaysyn.synthesis_checks import gain_warnings

    t = time.perf_counter()
    left = ctx.time_left()
    limit = None if left is None else max(FINAL_SECONDS, left + FINAL_SECONDS)
    final = guarded(ctx, "the final analysis", lambda: ctx.analyse_refined(K, ctx.conservatism, limit))
    if final is None and ctx.conservatism:
        final = guarded(ctx, "the final analysis without the lower bound", lambda: ctx.analyse_refined(K))
    if final is None or (not final.certified and best is not None and best.certified):
        if final is not None:
            ctx.partial.append(f"the final analysis of K is {final.status}; the search's certified analysis "
                               "of the same K is reported")  # fmt: skip
        final = best
    elif _smaller_certificate(best, final):  # (two valid bounds of the same K: the smaller is reported)
        ctx.partial.append(f"the final analysis of K certifies gamma {final.gamma:.7g}; the search's "
                           f"certificate of the same K, gamma {best.gamma:.7g}, is reported")  # fmt: skip
        final = dataclasses.replace(best, conservatism=final.conservatism or best.conservatism)
    ctx.timing["final"] = time.perf_counter() - t
    if final is not None:
        ctx.offer(final, "final")
        ctx.warnings.extend(guarded(ctx, "the gain's warnings", lambda: gain_warnings(ctx, final)) or [])
    ctx.timing["total"] = time.perf_counter() - ctx.t0
    status = final.status if final is not None else Status.INFEASIBLE
    return SynthesisResult(
        problem=ctx.problem.name, status=status, K=K, gamma=final.gamma if final is not None else None,
        r1=ctx.r1, r2=ctx.r2, case=ctx.cl.layout.case, timing=ctx.timing, final=final,
        provenance=provenance(ctx.problem), partial=ctx.partial, warnings=ctx.warnings, **fields,
    )  # fmt: skip


def _smaller_certificate(best: Any, final: Any) -> bool:
    """Whether the search's certified analysis of K has a smaller gamma than the final one of the same K."""
    if best is None or final is None or not (best.certified and final.certified):
        return False
    if best.gamma is None or final.gamma is None:
        return False
    return best.gamma < final.gamma * (1 - 1e-9)


#: With a time limit, the final analysis (and its lower bound) may take this many seconds beyond it.
FINAL_SECONDS = 30.0

#: What an independent check may raise; it becomes a ``partial`` note, never an error.
CHECK_ERRORS = (DelaysynError, np.linalg.LinAlgError, ArithmeticError, MemoryError)


def guarded(ctx: Context, what: str, fn: Callable[[], Any]) -> Any:
    """``fn()``, or None with ``"what: message"`` in ``ctx.partial`` when it raises a check's error."""
    try:
        return fn()
    except CHECK_ERRORS as err:
        ctx.partial.append(f"{what} failed: {err}")
        return None
