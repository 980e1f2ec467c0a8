"""State-feedback synthesis: Theorem 2 (convex start) then Algorithm 1 (inner convex approximation).

``synthesise`` is the library entry point under ``delaysyn synthesise``:
Problem -> Decomposition -> closed loop -> Theorem 2 (47)-(49) for the given
alpha (or a small alpha_{3hat} grid) -> gain K = V X^-1 -> Theorem 1 at K
(the start of Algorithm 1) -> the convex steps (71) -> the best certified
gain -> a final, fresh :func:`delaysyn.analysis.analyse` of that gain, whose
verified certificate gives the reported status and gamma.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delaysyn.model import Decomposition, Problem
from delaysyn.results import AnalysisResult, jsonable

#: alpha_{3hat} values tried by ``alpha_search`` (Remark 7), in this order after the given one.
ALPHA_GRID = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0)

#: Defaults of Algorithm 1 (chosen on Example 4.2, docs/synthesis.md "Defaults").
DEFAULTS: dict[str, Any] = {
    "iterations": 20,
    "rho1": 1e-2,
    "rho2": 1e-2,
    "epsilon": 1e-4,
    "gamma_tol": 1e-4,
    "w_gamma": 1.0,
}


@dataclass
class SynthesisResult:
    """The outcome of :func:`synthesise`.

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
        One row per step of Algorithm 1 (see :func:`delaysyn.lmi.algorithm1.run`).
    final
        The final :class:`AnalysisResult`.
    """

    problem: str
    status: str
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

    @property
    def certified(self) -> bool:
        return self.status == "certified"

    def to_dict(self) -> dict[str, Any]:
        """The JSON view (numpy -> lists, NaN -> None)."""
        return jsonable(
            {
                "problem": self.problem,
                "status": self.status,
                "gamma": self.gamma,
                "K": self.K,
                "delay": {"r1": self.r1, "r2": self.r2, "case": self.case},
                "theorem2": self.theorem2,
                "start": self.start,
                "iterations": self.iterations,
                "stop": self.stop,
                "settings": self.settings,
                "timing": self.timing,
                "final": self.final.to_dict() if self.final is not None else None,
            }
        )

    def iteration_rows(self) -> list[dict[str, Any]]:
        """The CSV view: one flat row per iteration (iteration 0 = the start), K entries as K_i_j."""
        rows = []
        src = []
        if self.start.get("K") is not None:
            src.append({"iteration": 0, "certified": True, "status": "start", **self.start})
        src += self.iterations
        for r in src:
            row = {
                "iteration": r.get("iteration"),
                "gamma": r.get("gamma"),
                "step": r.get("step"),
                "relative_improvement": r.get("relative_improvement"),
                "certified": r.get("certified"),
                "status": r.get("status"),
                "solve_time_s": r.get("solve_time"),
            }
            K = r.get("K")
            if K is not None:
                K = np.atleast_2d(np.asarray(K, float))
                for (i, j), val in np.ndenumerate(K):
                    row[f"K_{i}_{j}"] = val
            rows.append(jsonable(row))
        return rows


def _settings(problem: Problem, overrides: dict[str, Any]) -> dict[str, Any]:
    """DEFAULTS < problem.synthesis < keyword arguments (None = not given)."""
    out = dict(DEFAULTS)
    out["alpha"] = None
    for key, val in (problem.synthesis or {}).items():
        if key in out and val is not None:
            out[key] = val
    for key, val in overrides.items():
        if val is not None:
            out[key] = val
    if out["alpha"] is not None:
        out["alpha"] = {int(k): float(v) for k, v in dict(out["alpha"]).items()}
    out["iterations"] = int(out["iterations"])
    for key in ("rho1", "rho2", "epsilon", "gamma_tol", "w_gamma"):
        out[key] = float(out[key])
    return out


def solve_theorem2(
    cl: Any, J_of: Callable[[Any], Any], alpha: np.ndarray, minimise: bool, *, solver: str, margin: float
) -> dict[str, Any]:
    """Theorem 2 (47)-(49) at ``alpha``, verified; returns {status, K, gamma_theorem2, values, solve_time}."""
    from delaysyn import certificate, sdp
    from delaysyn.lmi import theorem1 as th1
    from delaysyn.lmi import theorem2 as th2

    t0 = time.perf_counter()

    def build(vals: dict[str, Any]) -> dict[str, tuple[Any, int]]:
        mu_v = float(vals["mu"]) if minimise else None
        return th2.conditions(cl, th1.variables_from(vals), vals["X"], vals.get("V"), J_of(mu_v), alpha)

    def make(V: dict[str, Any]) -> tuple[dict[str, tuple[Any, int]], Any, None]:
        mu = V.get("mu")
        conds = th2.conditions(cl, th1.variables_from(V), V["X"], V.get("V"), J_of(mu), alpha)
        return conds, mu, None

    out, tried = sdp.solve_chain(
        th2.variable_shapes(cl, minimise),
        make,
        check=lambda vals: certificate.check(build, vals).ok,
        solver=solver,
        margin=margin,
        build_start=t0,
    )
    res: dict[str, Any] = {
        "status": {"infeasible": "infeasible"}.get(out.status, "solver_error"),
        "K": None,
        "gamma_theorem2": None,
        "values": {},
        "solve_time": sum(t["solve_time"] for t in tried),
        "solver_status": out.status,
    }
    res["solver"] = out.solver
    res["tried"] = tried
    if not out.values:
        return res
    cert = certificate.check(build, out.values)
    res["status"] = "certified" if cert.ok else "unverified"
    res["values"] = out.values
    res["K"] = th2.gain(out.values, cl.problem.p)
    if minimise:
        res["gamma_theorem2"] = float(np.sqrt(max(float(out.values["mu"]), 0.0)))
    return res


def synthesise(
    problem: Problem,
    r1: float | None = None,
    r2: float | None = None,
    *,
    alpha: dict[int, float] | None = None,
    alpha3: float | None = None,
    alpha_search: bool = False,
    iterations: int | None = None,
    rho1: float | None = None,
    rho2: float | None = None,
    epsilon: float | None = None,
    gamma_tol: float | None = None,
    w_gamma: float | None = None,
    solver: str | None = None,
    margin: float | None = None,
    callback: Callable[[dict[str, Any]], None] | None = None,
    decomposition: Decomposition | None = None,
) -> SynthesisResult:
    """Synthesise a state-feedback gain K for [r1, r2]: Theorem 2, then Algorithm 1.

    Parameters
    ----------
    problem
        A loaded problem with an input (p > 0).
    r1, r2
        The delay bounds; default the problem's ``delay``.
    alpha
        1-based index -> alpha_i of (56) (default ``problem.synthesis["alpha"]``,
        else every alpha_i = 0 except alpha_{3hat} = 0.5, Remark 7).
    alpha3
        alpha_{3hat} (the x(t) block), overriding ``alpha`` at that index.
    alpha_search
        When Theorem 2 is infeasible at the given alpha, try alpha_{3hat} in
        :data:`ALPHA_GRID` and keep the one with the smallest Theorem 1 gamma.
    iterations, rho1, rho2, epsilon, gamma_tol, w_gamma
        Algorithm 1: maximum number of steps (0 = Theorem 2 only), the
        regularisation weights of ||H - H~||_F^2 and ||K - K~||_F^2, the
        relative-step tolerance, the relative gamma improvement below which
        the iteration stops, and the weight of mu / mu~ (L2 gain only).
        Defaults: ``problem.synthesis``, then :data:`DEFAULTS`.
    solver, margin
        The SDP solver (default Clarabel) and the margin of the strict LMIs.
    callback
        Called with each iteration's row (dict) after it is certified.
    decomposition
        A precomputed Proposition 1 decomposition for [r1, r2].

    Returns
    -------
    SynthesisResult
        ``status`` and ``gamma`` come from a final, fresh Theorem 1 analysis of
        the returned K with its own numpy certificate.  A problem for which no
        start gain is found ends with status ``infeasible`` (no exception).
    """
    from delaysyn import sdp
    from delaysyn.analysis import analyse
    from delaysyn.decomposition import decompose
    from delaysyn.errors import DelaysynError
    from delaysyn.lmi import algorithm1 as alg
    from delaysyn.lmi import theorem2 as th2
    from delaysyn.lmi.closed_loop import closed_loop
    from delaysyn.lmi.supply import supply_matrices
    from delaysyn.normalise import scale_output, scale_values

    t_all = time.perf_counter()
    timing: dict[str, float] = {}
    r1 = problem.r1 if r1 is None else float(r1)
    r2 = problem.r2 if r2 is None else float(r2)
    cfg = _settings(
        problem,
        {
            "alpha": alpha,
            "iterations": iterations,
            "rho1": rho1,
            "rho2": rho2,
            "epsilon": epsilon,
            "gamma_tol": gamma_tol,
            "w_gamma": w_gamma,
        },
    )
    solver = (solver or sdp.DEFAULT_SOLVER).upper()
    margin = sdp.DEFAULT_MARGIN if margin is None else float(margin)

    t = time.perf_counter()
    dec = decomposition if decomposition is not None else decompose(problem, r1, r2)
    timing["decompose"] = time.perf_counter() - t
    try:
        cl = closed_loop(problem, dec)
    except DelaysynError as err:
        raise err.with_context(file=problem.file) from None
    lay = cl.layout
    m_eff = problem.m if lay.dim("w") else 0
    fixed_gamma = problem.supply.gamma if problem.supply.kind == "l2_gain" else None
    minimise = problem.supply.kind == "l2_gain" and fixed_gamma is None and m_eff > 0
    fixed_mu = None if fixed_gamma is None else float(fixed_gamma) ** 2

    def J_of(mu: Any, fixed: float | None = fixed_mu) -> Any:
        return supply_matrices(problem.supply, m_eff, lay.dim("w"), mu if minimise else fixed)

    def final_analysis(K: np.ndarray, conservatism: bool = False) -> AnalysisResult:
        # the constant-delay lower bound (seconds) only for the reported result, not for start points
        return analyse(
            problem, r1, r2, K, solver=solver, margin=margin, decomposition=dec, conservatism=conservatism
        )

    # -- Theorem 2 ------------------------------------------------------------------------
    t = time.perf_counter()
    a_given = th2.alpha_vector(lay, cfg["alpha"], alpha3)
    i3 = th2.hat3(lay)
    candidates = [float(a_given[i3 - 1])]
    tried: list[dict[str, Any]] = []
    best_t2: dict[str, Any] | None = None
    if problem.p == 0:
        raise DelaysynError(
            "has no input (B1, B2, B4, B5 are zero, p = 0): use 'analyse' (Remark 6)",
            file=problem.file,
            field="system",
        )
    k = 0
    while k < len(candidates):
        a3 = candidates[k]
        a = a_given.copy()
        a[i3 - 1] = a3
        res = solve_theorem2(cl, J_of, a, minimise, solver=solver, margin=margin)
        entry = {
            "alpha3": a3,
            "status": res["status"],
            "gamma_theorem2": res["gamma_theorem2"],
            "K": res["K"],
            "gamma": None,
            "solve_time": res["solve_time"],
        }
        if res["status"] == "certified":
            an = final_analysis(res["K"])
            entry.update(gamma=an.gamma, analysis_status=an.status)
            if an.certified and (best_t2 is None or _better(an.gamma, best_t2["analysis"].gamma)):
                best_t2 = {"alpha": a, "res": res, "analysis": an}
        tried.append(entry)
        if k == 0 and best_t2 is None and alpha_search:
            candidates += [g for g in ALPHA_GRID if not np.isclose(g, a3)]
        k += 1
    timing["theorem2"] = time.perf_counter() - t

    theorem2: dict[str, Any] = {
        "alpha": {i + 1: float(x) for i, x in enumerate(a_given)},
        "hat3": i3,
        "status": tried[0]["status"],
        "K": tried[0]["K"],
        "gamma_theorem2": tried[0]["gamma_theorem2"],
        "gamma": tried[0]["gamma"],
        "tried": tried,
    }
    settings = {
        **{k2: v for k2, v in cfg.items() if k2 != "alpha"},
        "solver": solver,
        "margin": margin,
        "alpha_search": alpha_search,
    }

    # -- the start of Algorithm 1: Theorem 1 at Theorem 2's gain, else at the problem's gain -----------
    start_an: AnalysisResult | None = None
    source = ""
    if best_t2 is not None:
        start_an, source = best_t2["analysis"], "theorem2"
        a_used = best_t2["alpha"]
        theorem2.update(
            alpha={i + 1: float(x) for i, x in enumerate(a_used)},
            status=best_t2["res"]["status"],
            K=best_t2["res"]["K"],
            gamma_theorem2=best_t2["res"]["gamma_theorem2"],
            gamma=best_t2["analysis"].gamma,
        )
    else:
        an = final_analysis(np.asarray(problem.K, float))
        if an.certified:
            start_an, source = an, "problem K"

    if start_an is None:
        timing["total"] = time.perf_counter() - t_all
        return SynthesisResult(
            problem=problem.name,
            status="infeasible",
            K=None,
            gamma=None,
            r1=r1,
            r2=r2,
            case=lay.case,
            theorem2=theorem2,
            iterations=[],
            timing=timing,
            final=None,
            settings=settings,
            stop="Theorem 2 infeasible and the problem's K is not certified",
        )

    # -- Algorithm 1 ----------------------------------------------------------------------------------
    t = time.perf_counter()
    # on the start analysis's normalised problem (output z / g_s, delaysyn.normalise)
    g_s = float(start_an.sdp.get("gamma_scale", 1.0))
    cl_s = closed_loop(*scale_output(problem, dec, g_s))
    values = scale_values(start_an.values, g_s)
    start = alg.Point(K=np.asarray(start_an.K, float), values=values, gamma=start_an.gamma)
    s = alg.Settings(
        iterations=cfg["iterations"],
        rho1=cfg["rho1"],
        rho2=cfg["rho2"],
        epsilon=cfg["epsilon"],
        gamma_tol=cfg["gamma_tol"],
        w_gamma=cfg["w_gamma"],
        margin=margin,
        solver=solver,
        gamma_scale=g_s,
    )
    if cfg["iterations"] > 0:
        J_s = J_of if minimise or fixed_mu is None else lambda mu: J_of(None, fixed_mu / g_s**2)
        run = alg.run(cl_s, J_s, start, s, minimise=minimise, callback=callback)
    else:
        run = alg.Run(best=start, stop="no iterations requested")
    timing["algorithm1"] = time.perf_counter() - t

    # -- the final, fresh analysis of the best gain --------------------------------------------
    t = time.perf_counter()
    final = final_analysis(run.best.K, conservatism=True)
    timing["final"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - t_all
    return SynthesisResult(
        problem=problem.name,
        status=final.status,
        K=run.best.K,
        gamma=final.gamma,
        r1=r1,
        r2=r2,
        case=lay.case,
        theorem2=theorem2,
        iterations=run.rows,
        timing=timing,
        final=final,
        settings=settings,
        start={"source": source, "K": start.K, "gamma": start.gamma},
        stop=run.stop,
    )


def _better(g: float | None, ref: float | None) -> bool:
    """Is gamma ``g`` strictly better than ``ref`` (None = no gamma, e.g. a passivity supply)?"""
    if g is None or ref is None:
        return False
    return g < ref
