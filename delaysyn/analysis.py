"""Theorem 1 as an analysis: decide stability and dissipativity for every r(t) in [r1, r2].

``analyse`` is Theorem 1 once, at the basis given (no refinement, no diagnosis): the solve
under ``delaysyn analyse`` (whose default refinement and diagnosis are
:func:`delaysyn.refine.analyse`, the public ``delaysyn.analyse``): Problem ->
Decomposition -> closed loop -> :class:`delaysyn.programs.Theorem1Program` (33)-(35) ->
the solver chain (:mod:`delaysyn.solvers.chain`) -> certificate ->
:class:`delaysyn.results.AnalysisResult`.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from delaysyn import budget, ipm, solvers
from delaysyn.checks import POSITIVE, check_number
from delaysyn.conservatism import conservatism_report
from delaysyn.decomposition import decompose
from delaysyn.errors import DelaysynError
from delaysyn.lmi.closed_loop import closed_loop
from delaysyn.model import KERNEL_NAMES, Decomposition, Problem, check_gain
from delaysyn.normalise import GammaScale, gamma_scale, scale_output, unscale_values
from delaysyn.programs import Theorem1Program, supply_setup
from delaysyn.provenance import provenance, system_hash
from delaysyn.results import AnalysisResult, SolverReport, Timing
from delaysyn.solvers.base import NonFiniteData
from delaysyn.solvers.chain import ChainResult
from delaysyn.status import UNPROVEN, Status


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
    ipm_options: ipm.Options | None = None,
    max_memory: float | None = None,
    proof: bool = True,
    scale: GammaScale | None = None,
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
        only when certified with a duality gap of at most ``solvers.ACCEPT_GAP``, else
        Clarabel (:mod:`delaysyn.solvers.chain`); ``IPM`` or a cvxpy solver name forces one.
    gamma
        For an L2-gain supply: check this level instead of minimising gamma.
    decomposition
        A precomputed Proposition 1 decomposition for [r1, r2] (sweeps reuse it).
    time_limit
        Seconds for the whole analysis: the decomposition, the SDP solve (when they run out
        first the status is ``timeout``) and the lower bound (then reported as partial).
    conservatism
        For a certified L2 gain, also compute ``gamma_lower``, the largest constant-delay
        H-infinity norm on a grid of [r1, r2] (a constant delay is one admissible r(t), so
        gamma >= gamma_lower), and gamma / gamma_lower (near 1: the certificate is nearly tight).
    ipm_options
        Settings of delaysyn's interior-point method (None: :class:`delaysyn.ipm.Options`).
    max_memory
        GiB the SDP may take (None: 80% of the memory available; :mod:`delaysyn.budget`).
    proof
        Prove a certified result in ball arithmetic from its certificate and the problem
        (:func:`delaysyn.proof.theorem.prove`, what ``delaysyn check`` runs); a result whose proof
        fails is ``unverified``, with the step that failed in ``unproven``. Only the searches of
        the synthesis, which report no result of their own, leave it out.
    scale
        The output scale of this problem, gain, interval and ``gamma``
        (:func:`delaysyn.normalise.gamma_scale`) when already computed (None: computed here).
        It does not depend on the basis: the refinement's raised degrees take the first one's.

    Returns
    -------
    AnalysisResult
        ``status`` is ``certified`` only when the certificate rebuilt in numpy holds and,
        with ``proof``, Theorem 1 is proven from it in ball arithmetic.

    Examples
    --------
    >>> import delaysyn
    >>> pb = delaysyn.load_problem("problems/example_4_1.yaml")
    >>> res = delaysyn.analysis.analyse(pb)   # doctest: +SKIP
    >>> res.status, round(res.gamma, 4)       # doctest: +SKIP
    ('certified', 0.5511)
    """
    t_start = time.perf_counter()
    r1, r2, K, gamma = _arguments(problem, r1, r2, K, gamma)
    # the output z is divided by s (gamma's scale), so the margin is relative to it (delaysyn.normalise)
    margin = solvers.DEFAULT_MARGIN if margin is None else float(margin)
    chain = solvers.backends(solver, ipm_options)  # (an unknown solver: refused before any work)
    t = time.perf_counter()
    scale = gamma_scale(problem, K, r1, r2, gamma) if scale is None else scale
    t, t_scale = time.perf_counter(), time.perf_counter() - t
    dec = decomposition if decomposition is not None else _decompose(problem, r1, r2, max_memory)
    t_decompose = time.perf_counter() - t
    t = time.perf_counter()
    cl = _closed_loop(problem, dec, scale.value)
    program = _program(problem, cl, K, gamma, scale.value, max_memory)
    policy = solvers.Policy(time_limit=_left(time_limit, t_start))
    try:
        run = solvers.solve_chain(program, chain, margin=margin, policy=policy, build_start=t)
    except NonFiniteData:
        raise overflow_error(problem, K) from None
    gamma_out = program.gamma(run.outcome.values) if run.status == Status.CERTIFIED else None
    timing = Timing(scale=t_scale, decompose=t_decompose, build=run.build_time, solve=run.solve_time,
                    verify=run.verify_time)  # fmt: skip
    result = _result(problem, program, dec, scale, run, (r1, r2), gamma_out, None, timing)
    if proof:
        result = _proven(problem, result, dec)
    limit = _left(time_limit, t_start)
    report = _lower_bound(problem, (r1, r2), K, result.gamma, limit, conservatism, scale.loop)
    return result if report is None else dataclasses.replace(result, conservatism=report)


def _proven(problem: Problem, result: AnalysisResult, dec: Decomposition) -> AnalysisResult:
    """``result`` with Theorem 1 proven from its certificate (:mod:`delaysyn.proof`), else ``unverified``.

    A decomposition built by hand (numbers without formulas, ``Segment.root`` None) has nothing the
    proof could enclose: its data are the caller's, the result is what the floating-point
    certificate says, and ``proof`` says why it did not run.
    """
    if not result.certified or result.certificate_data is None:
        return result
    if any(seg.root is None for seg in dec.segments):
        why = "not run: a decomposition built by hand (its data are the caller's)"
        note = {"proven": False, "reason": why, "lower": {}}
        return dataclasses.replace(result, proof=note)
    from delaysyn.proof.certificate_file import certificate_from_bytes
    from delaysyn.proof.theorem import Proof, prove

    t = time.perf_counter()
    try:
        p = prove(problem, certificate_from_bytes(result.certificate_bytes()))
    except DelaysynError as err:  # (a certificate the checker cannot read: it proves nothing)
        p = Proof(False, f"the proof could not run: {err}")
    timing = dataclasses.replace(result.timing, proof=time.perf_counter() - t)
    if p.proven:
        return dataclasses.replace(result, proof=p.to_dict(), timing=timing)
    return dataclasses.replace(
        result, status=Status.UNVERIFIED, gamma=None, unproven=f"{UNPROVEN}: {p.reason}",
        proof=p.to_dict(), timing=timing,
    )  # fmt: skip


def _decompose(problem: Problem, r1: float, r2: float, max_memory: float | None) -> Decomposition:
    """Proposition 1, after the size guard's estimate from the kernels' terms (delaysyn.budget)."""
    budget.check_problem(problem, max_memory)
    return decompose(problem, r1, r2)


def _program(
    problem: Problem, cl: Any, K: Any, gamma: float | None, s: float, max_memory: float | None
) -> Theorem1Program:
    """Theorem 1's program, refused before it is built when it cannot fit (delaysyn.budget)."""
    setup = supply_setup(problem, cl.layout, gamma, s)
    size = budget.theorem1_size(cl, K, setup.J(1.0 if setup.minimise else None), setup.minimise)
    budget.check_memory(size, max_memory, file=problem.file)
    return Theorem1Program(cl, K, setup, s)


def _lower_bound(
    problem: Problem, interval: tuple[float, float], K: Any, gamma: float | None, limit: float | None,
    wanted: bool, loop: Any = None,
) -> dict[str, Any] | None:  # fmt: skip
    """The constant-delay lower bound of a certified positive gamma (not for hand-built decompositions).

    ``loop`` is the gain estimate's loop at r2 (:class:`delaysyn.normalise.GammaScale`), if any.
    """
    if not wanted or gamma is None or gamma <= 0 or not all(k in problem.kernels for k in KERNEL_NAMES):
        return None
    return conservatism_report(
        problem, *interval, K, gamma, loop=loop, **({} if limit is None else {"time_limit": limit})
    )


def _left(time_limit: float | None, t_start: float) -> float | None:
    """The seconds left of ``time_limit`` since ``t_start`` (None: no limit)."""
    return None if time_limit is None else max(0.0, time_limit - (time.perf_counter() - t_start))


def _result(
    problem: Problem, program: Theorem1Program, dec: Decomposition, scale: Any, run: ChainResult,
    delay: tuple[float, float], gamma: float | None, report: dict[str, Any] | None, timing: Timing,
) -> AnalysisResult:  # fmt: skip
    """The :class:`AnalysisResult` of the chain's answer (values unscaled: ``delaysyn.normalise``)."""
    certified = run.status == Status.CERTIFIED
    return AnalysisResult(
        problem=problem.name,
        status=run.status,
        gamma=gamma,
        r1=delay[0],
        r2=delay[1],
        K=program.K,
        supply=problem.supply.kind,
        case=program.cl.layout.case,
        basis=_basis(problem, dec),
        decomposition=_decomposition_quality(dec),
        sdp=_sdp_section(run, program.cl, scale),
        margins=dict(run.certificate.margins) if run.certificate else {},
        verified_lower=dict(run.certificate.verified_lower) if run.certificate else {},
        unproven=run.certificate.reason if run.certificate else "",
        solver=_solver_report(run, _hint(problem, *delay) if run.status in _HINTED else ""),
        timing=timing,
        values=unscale_values(run.outcome.values, scale.value),
        duals=run.outcome.duals if certified else {},  # of the problem solved (z / s)
        conservatism=report,
        farkas=run.outcome.farkas,
        provenance=provenance(problem),
        certificate_data=_certificate_data(problem, program, dec),
    )


#: The format of the certificate file's ``meta`` (delaysyn.proof.certificate_file reads it).
CERTIFICATE_FORMAT = "delaysyn-certificate-2"


def _certificate_data(problem: Problem, program: Theorem1Program, dec: Decomposition) -> dict[str, Any]:
    """What an independent check needs beyond the decision matrices: the segments' data, original units.

    ``S`` and ``T`` are the closed loop's factors (the output scale leaves them alone); ``M``,
    ``f(a)``, ``f(b)`` and the coefficient matrices are the decomposition's, before the output is
    divided by the scale, so that the conditions are rebuilt in the units of the saved matrices.
    """
    cl = program.cl
    factors = [*cl.fixed, *([cl.far] if cl.far is not None else [])]
    segments, arrays = [], {}
    for i, (sf, seg) in enumerate(zip(factors, dec.segments, strict=True)):
        segments.append({
            "kind": "variable" if seg is dec.far else "fixed", "a": float(seg.a), "b": float(seg.b),
            "f": [str(e) for e in seg.f], "phi": [str(e) for e in seg.phi],
        })  # fmt: skip
        arrays.update({f"seg{i}_S": sf.S, f"seg{i}_T": sf.T, f"seg{i}_M": seg.M,
                       f"seg{i}_f_a": seg.f_a, f"seg{i}_f_b": seg.f_b})  # fmt: skip
        arrays.update({f"seg{i}_{name}": seg.coeffs[name] for name in KERNEL_NAMES})
    setup = program.supply
    if setup.supply.kind == "l2_gain" and setup.m_eff and not setup.minimise:
        arrays["mu"] = np.asarray(float(setup.gamma) ** 2)  # the level checked, gamma^2
    meta = {
        "format": CERTIFICATE_FORMAT,
        "r1": float(dec.r1),
        "r2": float(dec.r2),
        "supply": problem.supply.kind,
        "segments": segments,
        "problem_hash": system_hash(problem),
    }
    return {"meta": meta, "arrays": arrays}


#: The matrices of a problem (and its gain) that Theorem 1's coefficients are built from.
DATA_FIELDS = ("A1", "B1", "D1", "C1", "B4", "D2")
#: An entry above this is named as the cause of an overflow (far beyond any solver's reach).
HUGE_ENTRY = 1e100


def overflow_error(problem: Problem, K: Any) -> DelaysynError:
    """The one-line error for a problem whose LMIs' coefficients are not finite, naming its largest matrix.

    The field is that of the largest entry among ``DATA_FIELDS`` and the gain (``controller.K``);
    with the message of :class:`~delaysyn.solvers.base.NonFiniteData`.
    """
    mats = {f"system: {k}": getattr(problem, k) for k in DATA_FIELDS}
    mats["controller.K"] = np.asarray(K, dtype=float)
    sizes = {k: float(np.max(np.abs(m), initial=0.0)) for k, m in mats.items()}
    field = max(sizes, key=lambda k: sizes[k])
    what = f"entries up to {sizes[field]:.3g}"
    if not sizes[field] > HUGE_ENTRY:  # (then the kernels' coefficients are the large ones)
        field, what = "system", "the kernels' coefficients"
    return NonFiniteData(
        f"{what} make the LMIs' coefficients overflow (not finite in double precision); "
        "rescale the states, inputs or outputs",
        file=problem.file, field=field,
    )  # fmt: skip


def _arguments(
    problem: Problem, r1: float | None, r2: float | None, K: Any, gamma: float | None
) -> tuple[float, float, Any, float | None]:
    """The delay bounds, the gain and the L2-gain level to check, from the problem where not given."""
    r1 = problem.r1 if r1 is None else float(r1)
    r2 = problem.r2 if r2 is None else float(r2)
    if gamma is None and problem.supply.kind == "l2_gain":
        gamma = problem.supply.gamma
    if gamma is not None:
        gamma = check_number(gamma, POSITIVE, "gamma")
    return r1, r2, check_gain(problem, K), gamma


def _closed_loop(problem: Problem, dec: Decomposition, s: float) -> Any:
    """The closed loop of ``problem`` with its output divided by ``s``."""
    try:
        from delaysyn import lemma_weight

        return closed_loop(*scale_output(problem, dec, s), lemma_weight=lemma_weight.factor)
    except DelaysynError as err:
        raise err.with_context(file=problem.file) from None


#: The statuses that come with a hint of what to try.
_HINTED = (Status.SOLVER_ERROR, Status.UNVERIFIED)


def _basis(problem: Problem, dec: Decomposition) -> dict[str, Any]:
    """The sizes of the decomposition's bases (d_i functions, delta_i derivatives) and the Legendre degree."""
    out: dict[str, Any] = {
        "d1": sum(seg.d for seg in dec.fixed),
        "delta1": sum(seg.delta for seg in dec.fixed),
        "d2": dec.far.d if dec.far else 0,
        "delta2": dec.far.delta if dec.far else 0,
        "degree": problem.basis.degree,
    }
    if len(dec.fixed) > 1:  # (d1, delta1 are the sums over the fixed segments)
        out["segments"] = [
            {"name": seg.name, "a": seg.a, "b": seg.b, "d": seg.d, "delta": seg.delta} for seg in dec.segments
        ]
    return out


def _sdp_section(run: ChainResult, cl: Any, scale: Any) -> dict[str, Any]:
    """The size of the SDP solved, its margin and output scale, the numerical ranks used."""
    return {
        "n_vars": run.outcome.n_vars,
        "lmi_sizes": run.outcome.lmi_sizes,
        "margin": run.margin,  # of the normalised problem, as are ``margins``
        "gamma_scale": scale.value,  # z / s was solved; gamma and ``values`` are unscaled
        "gamma_scale_source": scale.source,
        # numerical ranks actually used: eta (C.2) has r_i n rows per segment, xi (24) s_i n
        "ranks": {
            "r1": cl.d1,
            "r2": cl.d2,
            "s1": sum(sf.s for sf in cl.fixed),
            "s2": cl.far.s if cl.far else 0,
        },
    }


def _solver_report(run: ChainResult, hint: str) -> SolverReport:
    out = run.outcome
    return SolverReport(
        name=out.solver, status=out.status, iterations=out.iterations, solve_time=out.solve_time,
        attempts=out.attempts, solver_time=out.solver_time, message=out.message, hint=hint, gap=out.gap,
        accept_gap=solvers.ACCEPT_GAP, fallback_used=run.fallback_used, tried=run.tried,
    )  # fmt: skip


def _decomposition_quality(dec: Any) -> dict[str, float | int]:
    """The decomposition's error figures (docs/derivation.md, "The data of the LMIs")."""
    segs = list(dec.segments)
    return {
        "panels": sum(len(seg.breaks) - 1 if seg.breaks is not None else 1 for seg in segs),
        "gram_error": max((seg.gram_error for seg in segs), default=0.0),
        "reconstruction_error": max((seg.reconstruction_error for seg in segs), default=0.0),
    }


def _hint(problem: Problem, r1: float, r2: float) -> str:
    """What to do when the solver fails: the usual causes are a badly scaled SDP."""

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
