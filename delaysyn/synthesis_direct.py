"""The direct synthesis: starts, quasi-Newton descent on gamma*(K) from the best of them, the final analysis.

The starts, in this order (each certified by Theorem 1 at its gain, under the refinement rule
of :meth:`delaysyn.synthesis_stages.Context.analyse_refined`, before it counts; each scaled into
``||K||_2 <= max_gain`` when there is a bound):

* :func:`delaysyn.synthesis_lqr.lqr_gain`: the LQR gain of the delay-free plant at the
  delay (r1 + r2) / 2, with weights from the output (first: it is the cheapest);
* Theorem 2 (47)-(49) at the given alpha, and with ``alpha_search`` at every alpha_{3hat}
  of :data:`delaysyn.synthesis_stages.ALPHA_GRID` (the gain ``K = V X^-1``); with
  ``alpha_search`` None, the grid is tried when no other start is certified;
* the problem's ``controller.K`` (when the file gives one) and any ``start_gains`` (a sweep's
  gain of the neighbouring interval);
* :func:`delaysyn.hinf_start.hinf_gain`: the gain with the smallest worst constant-delay
  H-infinity norm on [r1, r2], from the best certified start so far.

:func:`delaysyn.direct.descend` then runs from the ``starts`` best of them (by gamma), each at
the basis degree its start was certified at: :data:`PROBE_STEPS` steps from each, with an equal
share of half the time left, then the one that ended lowest continues with the rest of the steps
and of the time; the best certified gain of all runs gets the final, fresh analysis.  A start
or check that raises (e.g. a spectrum that cannot be computed) is a ``partial`` note.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from delaysyn.direct import Descent, Objective, Point, descend
from delaysyn.options import SynthesisOptions
from delaysyn.synthesis_checks import bounded
from delaysyn.synthesis_lqr import delay_aware_gain, lqr_gain
from delaysyn.synthesis_stages import (
    Context,
    SynthesisResult,
    final_result,
    grid_mode,
    guarded,
    infeasible_result,
    theorem2_stage,
)

#: A start: (source, point, basis degree).
Start = tuple[str, Point, int]


class Objectives:
    """One :class:`Objective` per basis degree (its decomposition and closed loop), and the starts' count."""

    def __init__(self, ctx: Context, deadline: float | None) -> None:
        self.ctx, self.deadline, self.by_degree, self.starts = ctx, deadline, {}, 0  # type: ignore[var-annotated]

    def __call__(self, degree: int) -> Objective:
        if degree not in self.by_degree:
            c = self.ctx.at_degree(degree)
            self.by_degree[degree] = Objective(
                c.problem, c.dec, c.cl, c.J_of, c.solver, c.margin, deadline=self.deadline,
                ipm_options=c.ipm_options, max_gain=c.max_gain,
            )  # fmt: skip
        return self.by_degree[degree]

    @property
    def evaluations(self) -> int:
        return self.starts + sum(f.evaluations for f in self.by_degree.values())


def start_point(
    ctx: Context, fs: Objectives, source: str, K: np.ndarray, report: Callable[[dict[str, Any]], None],
    tried: list[tuple[str, Any]],
) -> Start | None:  # fmt: skip
    """Theorem 1 (refinement rule) at the start gain K (scaled into max_gain); None when it raised.

    After the time limit, once some gain is certified, a start is not analysed (status ``timeout``).
    """
    K = bounded(np.asarray(K, float).reshape(ctx.problem.p, ctx.problem.n), ctx.max_gain)
    left = ctx.time_left()
    if left is not None and left <= 0 and ctx.best.K is not None:
        report({"phase": "start", "source": source, "gamma": None, "K": K, "certified": False,
                "status": "timeout"})  # fmt: skip
        return None
    an = guarded(ctx, f"the start {source}", lambda: ctx.analyse_refined(K))
    if an is None:
        return None
    fs.starts += 1
    tried.append((source, an))
    ctx.offer(an, source)
    degree = int(an.basis.get("degree", ctx.degree))
    point = fs(degree).point(K, an)
    report({"phase": "start", "source": source, "gamma": point.gamma, "K": K, "certified": point.certified,
            "status": point.status, "degree": degree})  # fmt: skip
    return source, point, degree


def lqr_start(
    ctx: Context, fs: Objectives, report: Callable[[dict[str, Any]], None], tried: list[tuple[str, Any]]
) -> list[Start]:
    """The LQR gain of the delay-free plant at (r1 + r2) / 2 as a start (none when there is no LQR gain)."""
    K = guarded(ctx, "the LQR start", lambda: lqr_gain(ctx.problem, 0.5 * (ctx.r1 + ctx.r2)))
    got = start_point(ctx, fs, "lqr", K, report, tried) if K is not None else None
    out = [got] if got is not None else []
    if ctx.problem.point_delays and not (got and got[1].certified):  # a gain slow enough for the delays
        K = guarded(ctx, "the delay-aware LQR start", lambda: delay_aware_gain(ctx.problem, ctx.r1, ctx.r2))
        slow = start_point(ctx, fs, "lqr slow", K, report, tried) if K is not None else None
        out += [slow] if slow is not None else []
    return out


def collect_starts(
    ctx: Context, fs: Objectives, good: list[dict[str, Any]], extra: list[np.ndarray],
    report: Callable[[dict[str, Any]], None], tried: list[tuple[str, Any]], first: list[Start],
) -> list[Start]:  # fmt: skip
    """The starts after ``first`` (the LQR start): Theorem 2's, the problem's K, the given gains, H-inf."""
    from delaysyn.hinf_start import hinf_gain

    out: list[Start] = [*first, *(_theorem2_start(ctx, fs, c) for c in good)]
    gains: list[tuple[str, Any]] = []
    if ctx.problem.K_given or (not good and ctx.best.K is None):  # (zero when the file gives none)
        gains.append(("problem K", np.asarray(ctx.problem.K, float)))
    shape = (ctx.problem.p, ctx.problem.n)
    gains += [(f"given {i + 1}", np.asarray(K, float).reshape(shape)) for i, K in enumerate(extra)]
    for source, K in gains:
        got = start_point(ctx, fs, source, K, report, tried)
        out += [got] if got is not None else []
    certified = [sp for sp in out if sp[1].certified]
    if certified and ctx.minimise:  # (an H-infinity norm says nothing about another supply rate)
        _, best, _ = min(certified, key=lambda sp: sp[1].mu)
        t = time.perf_counter()

        def search() -> tuple[np.ndarray, float]:
            return hinf_gain(ctx.problem, best.K, ctx.r1, ctx.r2, max_gain=ctx.max_gain)

        found = guarded(ctx, "the H-infinity start", search)
        ctx.timing["hinf_start"] = time.perf_counter() - t
        if found is not None:
            got = start_point(ctx, fs, "hinf", found[0], report, tried)
            out += [got] if got is not None else []
    return out


def _start_row(source: str, p: Point, degree: int) -> dict[str, Any]:
    return {"source": source, "K": p.K, "gamma": p.gamma, "status": p.status, "degree": degree}


def _distinct(points: list[Start], count: int) -> list[Start]:
    """The ``count`` best certified starts by gamma, without repeats of (nearly) the same gain.

    A certified start without a gamma (a supply rate other than a minimised L2 gain) ranks last.
    """
    ranked = sorted((sp for sp in points if sp[1].certified), key=lambda sp: sp[1].mu)
    out: list[Start] = []
    for sp in ranked:
        if all(np.max(np.abs(sp[1].K - q.K)) > 1e-6 * (1 + np.max(np.abs(q.K))) for _, q, _ in out):
            out.append(sp)
        if len(out) == count:
            break
    return out


def run_direct(
    ctx: Context, options: SynthesisOptions, alpha3: float | None, alpha_search: bool | None,
    start_gains: list[np.ndarray], callback: Callable[[dict[str, Any]], None] | None,
) -> SynthesisResult:  # fmt: skip
    """The direct method (module docstring) with the options' iterations, starts and time_limit."""

    def report(row: dict[str, Any]) -> None:
        if callback:
            callback(row)

    fs = Objectives(ctx, ctx.deadline)
    t = time.perf_counter()
    tried: list[tuple[str, Any]] = []
    first = lqr_start(ctx, fs, report, tried)
    theorem2, good = theorem2_stage(ctx, options, alpha3, grid_mode(alpha_search, "direct"), report)
    settings = ctx.settings(options, alpha_search)
    points = collect_starts(ctx, fs, good, start_gains, report, tried, first)
    chosen = _distinct(points, max(1, options.starts))
    if not chosen and alpha_search is None:  # no certified start: the alpha grid before giving up
        theorem2, good = theorem2_stage(ctx, options, alpha3, "if_infeasible", report, theorem2["tried"])
        points += [_theorem2_start(ctx, fs, c) for c in good]
        chosen = _distinct(points, max(1, options.starts))
    ctx.timing["starts"] = time.perf_counter() - t
    starts = [_start_row(s, p, d) for s, p, d in points]
    if not chosen:
        return infeasible_result(ctx, theorem2, settings, tried, method="direct", starts=starts,
                                 evaluations=fs.evaluations)  # fmt: skip
    t = time.perf_counter()
    rows, runs = _descents(ctx, fs, chosen, options, report)
    ctx.timing["descent"] = time.perf_counter() - t
    source, p, degree, run = min(runs, key=lambda spr: spr[3].best.mu)
    for row in starts:
        mine = [r for s, _, _, r in runs if s == row["source"]]
        row.update(descended=bool(mine), best_gamma=mine[0].best.gamma if mine else None)
    return final_result(
        ctx.at_degree(degree), run.best.K, best=run.best.analysis, theorem2=theorem2, iterations=rows,
        settings=settings, start={"source": source, "K": p.K, "gamma": p.gamma, "degree": degree},
        stop=run.stop, method="direct", starts=starts, evaluations=fs.evaluations,
    )  # fmt: skip


def _theorem2_start(ctx: Context, fs: Objectives, c: dict[str, Any]) -> Start:
    degree = int(c["analysis"].basis.get("degree", ctx.degree))
    return f"theorem2 alpha3={c['alpha3']:g}", fs(degree).point(c["res"]["K"], c["analysis"]), degree


#: Accepted steps each start takes before the rest of the search goes to the best of them.
PROBE_STEPS = 3


def _deadline(seconds: float | None) -> float | None:
    return None if seconds is None else time.perf_counter() + max(seconds, 0.0)


def _descents(
    ctx: Context, fs: Objectives, chosen: list[Start], options: SynthesisOptions,
    report: Callable[[dict[str, Any]], None],
) -> tuple[list[dict[str, Any]], list[tuple[str, Point, int, Descent]]]:  # fmt: skip
    """The descents from the chosen starts: a probe from each, then the best one continued.

    Each start descends :data:`PROBE_STEPS` steps, with an equal share of half the time left; the
    start whose probe ends lowest then continues, from its last point, with the rest of the steps
    and all the time left (a start that looks worse at first may descend faster: the LQR start of
    ``problems/population.yaml``). A single start descends at once with everything.
    """
    iters = options.iterations if ctx.minimise else 0
    probe = iters if len(chosen) == 1 else min(iters, PROBE_STEPS)
    left = ctx.time_left()
    probe_end = _deadline(None if left is None else left / 2 if len(chosen) > 1 else left)
    rows: list[dict[str, Any]] = []
    runs: list[tuple[str, Point, int, Descent]] = []
    for k, (source, p, degree) in enumerate(chosen):
        f = fs(degree)
        f.deadline = None if probe_end is None else time.perf_counter() + max(
            probe_end - time.perf_counter(), 0.0) / (len(chosen) - k)  # fmt: skip
        run = descend(f, p, iterations=probe, callback=_step(ctx, report, source, degree, 0))
        runs.append((source, p, degree, run))
    k = min(range(len(runs)), key=lambda j: runs[j][3].best.mu)
    source, p, degree, run = runs[k]
    if iters > probe and run.stop == "maximum number of iterations":
        f = fs(degree)
        f.deadline = _deadline(ctx.time_left())
        step = _step(ctx, report, source, degree, probe)
        more = descend(f, run.best, iterations=iters - probe, callback=step)
        for row in more.rows:
            row["iteration"] += probe
        runs[k] = (source, p, degree, Descent(best=more.best, rows=run.rows + more.rows, stop=more.stop))
    for source, _, degree, run in runs:
        if not ctx.minimise:
            run.stop = "no gamma to minimise (not a minimised L2 gain): the best certified start"
        rows += [{"start": source, "degree": degree, **r} for r in run.rows]
    return rows, runs


def _step(
    ctx: Context, report: Callable[[dict[str, Any]], None], source: str, degree: int, offset: int
) -> Callable[[dict[str, Any]], None]:
    """The callback of one descent: offer the step's gain as the best so far, and report it."""

    def step(row: dict[str, Any]) -> None:
        ctx.best.offer(row["K"], row["gamma"], source, degree)
        report({"phase": "iteration", "start": source, "degree": degree, **row,
                "iteration": row["iteration"] + offset})  # fmt: skip

    return step
