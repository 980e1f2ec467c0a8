"""Theorem 1 as an analysis: decide stability and dissipativity for every r(t) in [r1, r2].

``analyse`` is the library entry point under ``delaysyn analyse``: Problem ->
Decomposition -> closed loop -> conditions (33)-(35) -> SDP -> certificate ->
:class:`delaysyn.results.AnalysisResult`.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from delaysyn.errors import DelaysynError
from delaysyn.model import Decomposition, Problem, check_gain
from delaysyn.results import AnalysisResult


def analyse(
    problem: Problem,
    r1: float | None = None,
    r2: float | None = None,
    K: Any = None,
    *,
    solver: str | None = None,
    margin: float | None = None,
    gamma: float | None = None,
    decomposition: Decomposition | None = None,
    time_limit: float | None = None,
    conservatism: bool = True,
) -> AnalysisResult:
    """Theorem 1 for the gain ``K`` (default: the problem's, else zero) on [r1, r2].

    Parameters
    ----------
    problem
        A loaded problem (:func:`delaysyn.load_problem`).
    r1, r2
        The delay bounds; default the problem's ``delay``.
    K
        The state-feedback gain (p x n); default the problem's ``controller.K``.
    solver, margin
        The SDP solver and the margin of the strict LMIs.  The default ``AUTO`` is
        delaysyn's interior-point method (:mod:`delaysyn.ipm`), its result accepted
        only when certified with a duality gap of at most ``sdp.ACCEPT_GAP``, else
        Clarabel (:func:`delaysyn.sdp.solver_chain`); ``IPM`` or a cvxpy solver
        name forces one.
    gamma
        For an L2-gain supply: check this level instead of minimising gamma.
    decomposition
        A precomputed Proposition 1 decomposition for [r1, r2] (sweeps reuse it).
    time_limit
        Seconds for the SDP solve; when they run out the status is ``timeout``.
    conservatism
        For a certified L2 gain, also compute ``gamma_lower``, the largest
        constant-delay H-infinity norm on a grid of [r1, r2] (a constant delay is
        one admissible r(t), so gamma >= gamma_lower), and the ratio
        gamma / gamma_lower (near 1: the certificate is nearly tight).

    Returns
    -------
    AnalysisResult
        ``status`` is ``certified`` only when the certificate rebuilt in numpy holds.

    Examples
    --------
    >>> import delaysyn
    >>> pb = delaysyn.load_problem("problems/example_4_1.yaml")
    >>> res = delaysyn.analyse(pb)            # doctest: +SKIP
    >>> res.status, round(res.gamma, 4)       # doctest: +SKIP
    ('certified', 0.5511)
    """
    from delaysyn import certificate, ipm, sdp  # noqa: F401  (ipm: imported before the timing starts)
    from delaysyn.checks import POSITIVE, check_number
    from delaysyn.conservatism import conservatism_report
    from delaysyn.decomposition import decompose
    from delaysyn.lmi import affine
    from delaysyn.lmi import theorem1 as th1
    from delaysyn.lmi.closed_loop import closed_loop
    from delaysyn.lmi.supply import supply_matrices
    from delaysyn.normalise import gamma_scale, scale_output, unscale_values

    timing: dict[str, float] = {}
    r1 = problem.r1 if r1 is None else float(r1)
    r2 = problem.r2 if r2 is None else float(r2)
    K = check_gain(problem, K)
    solver = (solver or sdp.DEFAULT_SOLVER).upper()
    margin = sdp.DEFAULT_MARGIN if margin is None else float(margin)
    if gamma is None and problem.supply.kind == "l2_gain":
        gamma = problem.supply.gamma
    if gamma is not None:
        gamma = check_number(gamma, POSITIVE, "gamma")
    # the output z is divided by s (gamma's scale), so the margin is relative to it (delaysyn.normalise)
    t = time.perf_counter()
    scale = gamma_scale(problem, K, r1, r2, gamma)
    s = scale.value
    timing["scale"] = time.perf_counter() - t

    t = time.perf_counter()
    dec = decomposition if decomposition is not None else decompose(problem, r1, r2)
    timing["decompose"] = time.perf_counter() - t

    t = time.perf_counter()
    try:
        cl = closed_loop(*scale_output(problem, dec, s))
    except DelaysynError as err:
        raise err.with_context(file=problem.file) from None
    lay = cl.layout
    m_eff = problem.m if lay.dim("w") else 0

    minimise = problem.supply.kind == "l2_gain" and gamma is None and m_eff > 0
    fixed_mu = None if gamma is None else (float(gamma) / s) ** 2  # of the normalised problem

    def build(vals: dict[str, Any]) -> dict[str, tuple[Any, int]]:
        """The conditions (33)-(35) from numbers: the certificate's rebuild."""
        mu_v = float(vals["mu"]) if minimise else fixed_mu
        Jn = supply_matrices(problem.supply, m_eff, lay.dim("w"), mu_v)
        return th1.conditions(cl, K, th1.variables_from(vals), Jn)

    def affine_conditions() -> tuple[dict[str, tuple[Any, int]], Any]:
        """The conditions (33)-(35) on Affine unknowns (the direct path's build), and the unknowns."""
        shapes = {k: ((r, c), sym) for k, (r, c, sym) in th1.variable_shapes(cl).items()}
        if minimise:
            shapes["mu"] = ((), False)
        V, U = affine.variables(shapes)
        J = supply_matrices(problem.supply, m_eff, lay.dim("w"), V["mu"] if minimise else fixed_mu)
        return th1.conditions(cl, K, th1.variables_from(V), J), U

    def solve_with(name: str, used_margin: float, t_build: float, limit: float | None) -> sdp.SolveOutcome:
        if name == sdp.IPM:  # the direct path: builders on Affine unknowns -> delaysyn.ipm
            conds, U = affine_conditions()
            return sdp.solve_affine(
                conds,
                U,
                "mu" if minimise else None,
                margin=used_margin,
                build_start=t_build,
                time_limit=limit,
            )
        import cvxpy as cp

        V = th1.make_cvx_variables(cl)
        mu = cp.Variable(name="mu") if minimise else fixed_mu
        J = supply_matrices(problem.supply, m_eff, lay.dim("w"), mu)
        conds = th1.conditions(cl, K, th1.variables_from(V), J)
        variables = {**V, "mu": mu} if minimise else V
        out = sdp.solve(
            variables, conds, mu if minimise else None, margin=used_margin, solver=name,
            build_start=t_build, time_limit=limit,
        )
        if out.status in ("infeasible", "infeasible_inaccurate"):  # re-check its Farkas certificate
            sdp.check_infeasibility(out, affine_conditions()[0], used_margin)
        return out

    # The solver chain (sdp.solver_chain): with AUTO, delaysyn's own IPM first; its result is
    # accepted only when certified and (for a minimised gamma) its duality gap is at most
    # sdp.ACCEPT_GAP, otherwise the robust path solves it again.  For each solver, a point that
    # violates a constraint by more than the margin (certificate fails) is solved again with a
    # margin 100 times larger (gamma can then move by up to ~1e-3: the result says which was used).
    # "infeasible" always comes with a verified Farkas certificate (sdp.prove_infeasible,
    # sdp.check_infeasibility) and is final: no other solver is asked.
    chain = sdp.solver_chain(solver)
    tried: list[dict[str, Any]] = []
    kept = None  # a certified but possibly inaccurate fast-path result, used if nothing better comes
    t_start = time.perf_counter()
    for i_solver, name in enumerate(chain):
        last = i_solver == len(chain) - 1
        status, cert, accurate, used_margin = "timeout", None, False, margin
        outcome = sdp.SolveOutcome(solver=name, status="user_limit", message="no time left")
        for used_margin in (margin, 100 * margin):
            limit = None if time_limit is None else time_limit - (time.perf_counter() - t_start)
            if limit is not None and limit <= 0:
                break
            outcome = solve_with(name, used_margin, t, limit)
            timing["build"] = timing.get("build", 0.0) + outcome.build_time
            timing["solve"] = timing.get("solve", 0.0) + outcome.solve_time
            t = time.perf_counter()
            status = {  # (an unverified infeasibility claim is a solver_error: docs/solvers.md)
                "infeasible": "infeasible",
                "user_limit": "timeout" if time_limit is not None else "solver_error",
            }.get(outcome.status, "solver_error")
            cert = None
            if outcome.values:
                cert = certificate.check(build, outcome.values)
                status = "certified" if cert.ok else "unverified"
            timing["verify"] = timing.get("verify", 0.0) + time.perf_counter() - t
            gap_ok = outcome.gap is not None and sdp.gamma_gap(outcome.gap) <= sdp.ACCEPT_GAP
            accurate = not (minimise and name == sdp.IPM) or gap_ok
            verdict = status if (status != "certified" or accurate) else "certified_inaccurate"
            tried.append({
                "name": name, "status": outcome.status, "verdict": verdict, "margin": used_margin,
                "gap": outcome.gap, "iterations": outcome.iterations, "solve_time": outcome.solve_time,
            })
            t = time.perf_counter()
            if status != "unverified" or time_limit is not None:
                break
        if status == "certified" and not accurate and kept is None:
            kept = (status, outcome, cert, used_margin)
        if (status == "certified" and accurate) or status in ("infeasible", "timeout") or last:
            break  # this solver's (status, outcome, cert, used_margin) is the answer
    if status != "certified" and kept is not None:
        status, outcome, cert, used_margin = kept  # a valid certificate beats a failed robust solve
    fallback_used = outcome.solver != chain[0]

    hint = _hint(problem, r1, r2) if status in ("solver_error", "unverified") else ""

    gamma_out: float | None = None
    if status == "certified" and problem.supply.kind == "l2_gain":
        if m_eff == 0:
            gamma_out = 0.0  # no output or no disturbance: the L2 gain is 0
        else:
            gamma_out = s * float(np.sqrt(outcome.values["mu"])) if minimise else float(gamma)

    report = None
    from delaysyn.model import KERNEL_NAMES

    has_kernels = all(k in problem.kernels for k in KERNEL_NAMES)  # (not for hand-built decompositions)
    if conservatism and has_kernels and gamma_out is not None and gamma_out > 0:
        report = conservatism_report(problem, r1, r2, K, gamma_out)

    return AnalysisResult(
        problem=problem.name,
        status=status,
        gamma=gamma_out,
        r1=r1,
        r2=r2,
        K=K,
        supply=problem.supply.kind,
        case=lay.case,
        basis={
            "d1": dec.near.d if dec.near else 0,
            "delta1": dec.near.delta if dec.near else 0,
            "d2": dec.far.d if dec.far else 0,
            "delta2": dec.far.delta if dec.far else 0,
            "degree": problem.basis.degree,
        },
        decomposition=_decomposition_quality(dec),
        sdp={
            "n_vars": outcome.n_vars,
            "lmi_sizes": outcome.lmi_sizes,
            "margin": used_margin,  # of the normalised problem, as are ``margins``
            "gamma_scale": s,  # z / s was solved; gamma and ``values`` are unscaled
            "gamma_scale_source": scale.source,
            # numerical ranks actually used: eta (C.2) has r_i n rows per segment, xi (24) s_i n
            "ranks": {
                "r1": cl.d1,
                "r2": cl.d2,
                "s1": cl.near.s if cl.near else 0,
                "s2": cl.far.s if cl.far else 0,
            },
        },
        margins=dict(cert.margins) if cert else {},
        solver={
            "name": outcome.solver,
            "status": outcome.status,
            "iterations": outcome.iterations,
            "solve_time": outcome.solve_time,
            "attempts": outcome.attempts,
            "solver_time": outcome.solver_time,
            "message": outcome.message,
            "hint": hint,
            "gap": outcome.gap,  # the solver's relative duality gap on its objective (IPM only)
            "accept_gap": sdp.ACCEPT_GAP,  # the fast path's gamma must be proven to this
            "fallback_used": fallback_used,
            "tried": tried,
        },
        timing=timing,
        values=unscale_values(outcome.values, s),
        duals=outcome.duals if status == "certified" else {},  # of the problem solved (z / s)
        conservatism=report,
        farkas=outcome.farkas,
    )


def _decomposition_quality(dec: Any) -> dict[str, float | int]:
    """The decomposition's error figures (docs/derivation.md, "The data of the LMIs")."""
    segs = [seg for seg in (dec.near, dec.far) if seg is not None]
    return {
        "panels": sum(len(seg.breaks) - 1 if seg.breaks is not None else 1 for seg in segs),
        "gram_error": max((seg.gram_error for seg in segs), default=0.0),
        "reconstruction_error": max((seg.reconstruction_error for seg in segs), default=0.0),
    }


def _hint(problem: Problem, r1: float, r2: float) -> str:
    """What to do when the solver fails: the usual causes are a badly scaled SDP."""
    import numpy as np

    hints = []
    if r2 > r1 > 0 and (r2 - r1) < 1e-4 * r2:
        hints.append(
            f"the far segment is very short (r2 - r1 = {r2 - r1:.1e}): analyse the constant delay "
            f"r1 = r2 = {r2:g} and a wider interval instead"
        )
    if r2 < 1e-3:
        hints.append(f"r2 = {r2:.1e} is tiny: the delay terms are negligible against the delay-free part")
    data = [problem.A1, problem.B1, problem.C1, problem.B4, problem.D1, problem.D2]
    entries = np.abs(np.concatenate([m.ravel() for m in data if m.size]))
    entries = entries[entries > 0]
    if entries.size and entries.max() / entries.min() > 1e8:
        hints.append("the matrices span more than 8 orders of magnitude: rescale states, inputs or outputs")
    if not hints:
        hints.append("try --solver with another installed SDP solver, or a larger --margin")
    return "; ".join(hints)
