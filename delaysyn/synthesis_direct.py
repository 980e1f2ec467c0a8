"""The direct synthesis: starts, quasi-Newton descent on gamma*(K) from the best of them, the final analysis.

The starts (each certified by Theorem 1 at its gain before it counts):

* Theorem 2 (47)-(49) at the given alpha, and with ``alpha_search`` at every alpha_{3hat}
  of :data:`delaysyn.synthesis_stages.ALPHA_GRID` (the gain ``K = V X^-1``); with
  ``alpha_search`` None, the grid is tried when no other start is certified;
* the problem's ``controller.K`` (when the file gives one) and any ``start_gains`` (a sweep's
  gain of the neighbouring interval);
* :func:`delaysyn.hinf_start.hinf_gain`: the gain with the smallest worst constant-delay
  H-infinity norm on [r1, r2], from the best certified start so far.

:func:`delaysyn.direct.descend` then runs from the ``starts`` best of them (by gamma),
and the best certified gain of all runs gets the final, fresh analysis.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from delaysyn.direct import Descent, Objective, Point, descend
from delaysyn.options import SynthesisOptions
from delaysyn.synthesis_stages import (
    Context,
    SynthesisResult,
    final_result,
    grid_mode,
    infeasible_result,
    theorem2_stage,
)


def collect_starts(
    ctx: Context, f: Objective, good: list[dict[str, Any]], extra: list[np.ndarray],
    report: Callable[[dict[str, Any]], None],
) -> list[tuple[str, Point]]:  # fmt: skip
    """Every start as (source, point): Theorem 2's, the problem's K, the given gains, the H-inf gain."""
    from delaysyn.hinf_start import hinf_gain

    out = [(f"theorem2 alpha3={c['alpha3']:g}", f.point(c["res"]["K"], c["analysis"])) for c in good]
    gains = [("problem K", np.asarray(ctx.problem.K, float))] if ctx.problem.K_given or not good else []
    shape = (f.problem.p, f.problem.n)
    gains += [(f"given {i + 1}", np.asarray(K, float).reshape(shape)) for i, K in enumerate(extra)]
    for source, K in gains:
        out.append((source, f(K)))
        report({"phase": "start", "source": source, "gamma": out[-1][1].gamma, "K": K,
                "certified": out[-1][1].certified})  # fmt: skip
    certified = [p for _, p in out if p.certified]
    if certified and ctx.minimise:  # (an H-infinity norm says nothing about another supply rate)
        best = min(certified, key=lambda p: p.mu)
        t = time.perf_counter()
        K, _ = hinf_gain(ctx.problem, best.K, ctx.r1, ctx.r2)
        ctx.timing["hinf_start"] = time.perf_counter() - t
        out.append(("hinf", f(K)))
        report({"phase": "start", "source": "hinf", "gamma": out[-1][1].gamma, "K": K,
                "certified": out[-1][1].certified})  # fmt: skip
    return out


def _start_row(source: str, p: Point) -> dict[str, Any]:
    return {"source": source, "K": p.K, "gamma": p.gamma, "status": p.status}


def _distinct(points: list[tuple[str, Point]], count: int) -> list[tuple[str, Point]]:
    """The ``count`` best certified starts by gamma, without repeats of (nearly) the same gain.

    A certified start without a gamma (a supply rate other than a minimised L2 gain) ranks last.
    """
    ranked = sorted((sp for sp in points if sp[1].certified), key=lambda sp: sp[1].mu)
    out: list[tuple[str, Point]] = []
    for sp in ranked:
        if all(np.max(np.abs(sp[1].K - q.K)) > 1e-6 * (1 + np.max(np.abs(q.K))) for _, q in out):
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

    limit = options.time_limit
    deadline = None if limit is None else ctx.t0 + limit
    f = Objective(ctx.problem, ctx.dec, ctx.cl, ctx.J_of, ctx.solver, ctx.margin,
                  deadline=deadline, ipm_options=ctx.ipm_options)  # fmt: skip
    theorem2, good = theorem2_stage(ctx, options, alpha3, grid_mode(alpha_search, "direct"), report)
    settings = ctx.settings(options, alpha_search)
    t = time.perf_counter()
    points = collect_starts(ctx, f, good, start_gains, report)
    chosen = _distinct(points, max(1, options.starts))
    if not chosen and alpha_search is None:  # no certified start: the alpha grid before giving up
        theorem2, good = theorem2_stage(ctx, options, alpha3, "if_infeasible", report, theorem2["tried"])
        points = collect_starts(ctx, f, good, start_gains, report) if good else points
        chosen = _distinct(points, max(1, options.starts))
    ctx.timing["starts"] = time.perf_counter() - t
    starts = [_start_row(s, p) for s, p in points]
    if not chosen:
        return infeasible_result(ctx, theorem2, settings, method="direct", starts=starts)
    t = time.perf_counter()
    rows: list[dict[str, Any]] = []
    runs: list[tuple[str, Point, Descent]] = []
    for source, p in chosen:
        def step(row: dict[str, Any], source: str = source) -> None:
            report({"phase": "iteration", "start": source, **row})

        iters = options.iterations if ctx.minimise else 0
        run = descend(f, p, iterations=iters, callback=step)
        if not ctx.minimise:
            run.stop = "no gamma to minimise (not a minimised L2 gain): the best certified start"
        rows += [{"start": source, **r} for r in run.rows]
        runs.append((source, p, run))
    ctx.timing["descent"] = time.perf_counter() - t
    source, p, run = min(runs, key=lambda spr: spr[2].best.mu)
    for row in starts:
        mine = [r for s, _, r in runs if s == row["source"]]
        row.update(descended=bool(mine), best_gamma=mine[0].best.gamma if mine else None)
    return final_result(
        ctx, run.best.K, theorem2=theorem2, iterations=rows, settings=settings,
        start={"source": source, "K": p.K, "gamma": p.gamma}, stop=run.stop, method="direct", starts=starts,
        evaluations=f.evaluations,
    )  # fmt: skip
