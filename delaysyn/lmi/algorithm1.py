"""Algorithm 1: the inner convex approximation (64)-(71) of the BMI (35) of Theorem 1.

(35) is split as (64): ``Sy(bold-P' Gamma(K)) + Phi_hat``, with, in the
reduced coordinates of chi (after the merge ``T``) and padded with ``O_m``,

* ``bold-P = [P1 P2] H_eta`` (40), linear in ``H = [P1 P2]``;
* ``Gamma(K) = x_dot(K) - x_dot(0)``, the K-part ``bold-B1 [(I kron K) + O_q]`` of
  the row of (19), linear in K;
* ``Phi_hat`` everything else of (35): ``Sy(bold-P' bold-A) + Phi``, affine in all
  the variables (the output row ``Sigma`` is affine in K, never multiplied by one).

Around a previous iterate (H~, K~) the product is over-estimated (65)-(69) and
the step (71) is an LMI in (P, Q, R, Y, mu, K, Z).  Each step minimises
``w_gamma mu / mu~ + rho1 ||H - H~||_F^2 + rho2 ||K - K~||_F^2`` (the paper's
objective plus the L2-gain term of Remark 8 / Dinh et al. 2012, normalised by
the previous ``mu~`` so that ``w_gamma`` does not depend on the problem's
scale); the previous iterate is feasible for (71) (with ``Z = I/2``), hence
gamma never increases (up to the solver's accuracy, which the driver checks).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delaysyn.lmi import theorem1 as th1
from delaysyn.lmi.algebra import bmat, is_affine, sy, sym
from delaysyn.lmi.closed_loop import ClosedLoop
from delaysyn.lmi.supply import SupplyMatrices
from delaysyn.lmi.theorem2 import bold_P, fixed_rows, pad_output, positivity_conditions

#: The names of the Theorem 1 decision matrices.
TH1_NAMES = ("P", "Q1", "R1", "Q2", "R2", "Y")


def gamma_row(cl: ClosedLoop, K: Any, m: int) -> Any:
    """``Gamma = bold-B [(I kron K) + O]`` of (68): the K-part of ``x_dot(K)``, reduced, padded with O_m."""
    K0 = np.zeros((cl.problem.p, cl.n))
    return pad_output((cl.x_dot(K) - cl.x_dot(K0)) @ cl.layout.T, m)


def phi_hat(cl: ClosedLoop, K: Any, v: th1.Variables, J: SupplyMatrices) -> Any:
    """``Phi_hat`` of (64): (35) without the term ``Sy(bold-P' Gamma(K))`` (affine in all variables)."""
    K0 = np.zeros((cl.problem.p, cl.n))
    z = cl.z(K) if J.m else np.zeros((0, cl.layout.size))
    return th1.lmi_35(fixed_rows(cl, cl.x_dot(K0), z), None, v, J)


def lmi_71(
    cl: ClosedLoop,
    v: th1.Variables,
    K: Any,
    Z: Any,
    J: SupplyMatrices,
    P_prev: np.ndarray,
    K_prev: np.ndarray,
    scale: float = 1.0,
) -> Any:
    """(71) around (H~, K~) = (the first n rows of ``P_prev``, ``K_prev``) (must be < 0).

    ``[[Phi_hat + Sy(G~' Gamma + G' Gamma~ - G~' Gamma~), G' - G~', Gamma' - Gamma~'],
    [*, -Z / s^2, O], [*, *, s^2 (Z - I)]]`` with ``G = bold-P`` and ``Gamma`` of (68).
    ``s`` is the output scale of ``cl`` (delaysyn.normalise; P is the unscaled one over s^2):
    the congruence ``diag(I / s, I / s, s I)`` of the unscaled (71), whose ``[*, -Z, O],
    [*, *, Z - I]`` is the case s = 1, so the over-estimate of ``Sy(G' Gamma)`` is the same.
    """
    n, m = cl.n, J.m
    G = bold_P(cl, v.P, m)
    Gt = bold_P(cl, np.asarray(P_prev, float), m)
    Gam = gamma_row(cl, K, m)
    Gamt = gamma_row(cl, np.asarray(K_prev, float), m)
    M11 = phi_hat(cl, K, v, J) + sy(Gt.T @ Gam + G.T @ Gamt - Gt.T @ Gamt)
    dG, dGam = G - Gt, Gam - Gamt
    I = np.eye(n)
    Z11, Z22 = (-Z, Z - I) if scale == 1.0 else (-Z / scale**2, scale**2 * (Z - I))
    return sym(bmat([[M11, dG.T, dGam.T], [dG, Z11, np.zeros((n, n))], [dGam, np.zeros((n, n)), Z22]]))


def relative_step(P: np.ndarray, K: np.ndarray, P_prev: np.ndarray, K_prev: np.ndarray, n: int) -> float:
    """The stopping quantity of Algorithm 1.

    ``||[vec H; vec K] - [vec H~; vec K~]||_inf / (||[vec H~; vec K~]||_inf + 1)``.
    """
    x = np.concatenate([np.ravel(P[:n, :]), np.ravel(K)])
    x0 = np.concatenate([np.ravel(P_prev[:n, :]), np.ravel(K_prev)])
    return float(np.max(np.abs(x - x0), initial=0.0) / (np.max(np.abs(x0), initial=0.0) + 1.0))


@dataclass
class Point:
    """A certified point of Theorem 1: the gain and the decision matrices (with ``mu`` for an L2 gain)."""

    K: np.ndarray
    values: dict[str, np.ndarray]
    gamma: float | None


@dataclass
class Settings:
    """The constants of Algorithm 1 (docs/synthesis.md, "Defaults")."""

    iterations: int = 20
    rho1: float = 1e-2
    rho2: float = 1e-2
    epsilon: float = 1e-4
    gamma_tol: float = 1e-4
    w_gamma: float = 1.0
    margin: float = 1e-7
    solver: str = "AUTO"
    #: The output scale s of ``cl`` (delaysyn.normalise): the points hold the normalised
    #: P, ..., mu (the unscaled ones over s^2); gamma, the step and ||H - H~|| are unscaled.
    gamma_scale: float = 1.0


@dataclass
class Run:
    """The outcome of :func:`run`: every iterate and the best certified point."""

    best: Point
    rows: list[dict[str, Any]] = field(default_factory=list)
    stop: str = ""


def _square_cone(t: Any, D: Any) -> Any:
    """The cone constraint ``||D||_F^2 <= t``."""
    import cvxpy as cp

    return cp.SOC(t + 1, cp.hstack([cp.reshape(t - 1, (1,), order="F"), 2 * cp.vec(D, order="F")]))


def _regulariser(t: Any, D: Any) -> tuple[str, Any]:
    """``||D||_F^2 <= t``: a second-order cone for cvxpy, else the LMI ``[[I, vec D], [vec D', t]] >= 0``."""
    if is_affine(D):
        d = D.reshape(-1, 1)
        k = d.shape[0]
        return "cone", bmat([[np.eye(k), d], [d.T, t.reshape(1, 1)]])
    return "soc", _square_cone(t, D)


def _one_step(
    cl: ClosedLoop,
    J_of: Callable[[Any], SupplyMatrices],
    prev: Point,
    minimise: bool,
    s: Settings,
    check: Callable[[dict[str, Any]], bool],
) -> tuple[Any, dict[str, Any]]:
    """Solve one convex step (71) around ``prev``; returns (outcome, Theorem-1 values incl. K).

    Solved along :func:`delaysyn.sdp.solve_chain` (delaysyn.ipm first with the default
    ``AUTO``); a step is accepted when ``check`` (the Theorem 1 certificate at the
    step's own K) holds.
    """
    from delaysyn import sdp

    t0 = time.perf_counter()
    p, n = cl.problem.p, cl.n
    shapes: dict[str, tuple[tuple[int, ...], bool]] = {
        k: ((r, c), sym_) for k, (r, c, sym_) in th1.variable_shapes(cl).items()
    }
    shapes.update(K=((p, n), False), Z=((n, n), True), tH=((), False), tK=((), False))
    if minimise:
        shapes["mu"] = ((), False)
    H_prev = prev.values["P"][:n, :]

    def make(V: dict[str, Any]) -> tuple[dict[str, tuple[Any, int]], Any, list[Any]]:
        v = th1.variables_from(V)
        conds = positivity_conditions(cl, v)
        J = J_of(V.get("mu"))
        conds["(71)"] = (lmi_71(cl, v, V["K"], V["Z"], J, prev.values["P"], prev.K, s.gamma_scale), -1)
        # ||D||_F^2 <= t as the cone ||[t - 1; 2 vec D]|| <= t + 1: better conditioned for Clarabel
        # than a quadratic objective (measured: 25 instead of 83 interior-point iterations).
        extra = []
        dH = s.gamma_scale**2 * (V["P"][:n, :] - H_prev)  # of the unscaled H (delaysyn.normalise)
        for name, t, D in (("tH", V["tH"], dH), ("tK", V["tK"], V["K"] - prev.K)):
            kind, c = _regulariser(t, D)
            if kind == "cone":
                conds[f"||{name[1:]} - {name[1:]}~||^2 <= {name}"] = (c, +1)
            else:
                extra.append(c)
        objective = s.rho1 * V["tH"] + s.rho2 * V["tK"]
        if minimise:
            mu_prev = float(prev.values["mu"])
            objective = objective + s.w_gamma * V["mu"] / max(mu_prev, 1e-300)
        return conds, objective, extra

    out, _ = sdp.solve_chain(shapes, make, check=check, solver=s.solver, margin=s.margin, build_start=t0)
    return out, out.values


def run(
    cl: ClosedLoop,
    J_of: Callable[[Any], SupplyMatrices],
    start: Point,
    settings: Settings,
    *,
    minimise: bool,
    callback: Callable[[dict[str, Any]], None] | None = None,
) -> Run:
    """Algorithm 1 from the certified Theorem 1 point ``start``.

    Parameters
    ----------
    cl
        The closed loop.
    J_of
        ``mu -> SupplyMatrices`` (a cvxpy variable while solving, a number when checking).
    start
        A point that satisfies (33)-(35) (e.g. Theorem 1 at Theorem 2's gain).
    settings
        rho1, rho2, epsilon, iterations, ... (:class:`Settings`).
    minimise
        Whether ``mu = gamma^2`` is a variable (L2 gain minimised).
    callback
        Called with each iteration's row.

    Returns
    -------
    Run
        ``rows``: {iteration, gamma, K, step, certified, relative_improvement, status, solve_time};
        ``best``: the certified iterate with the smallest gamma (``start`` if none is better).
        Every iterate is re-checked in numpy against (33)-(35) with its own (H, K).
    """
    from delaysyn import certificate

    best, prev = start, start
    result = Run(best=start)
    def step_certified(vals: dict[str, Any]) -> bool:
        K = np.atleast_2d(vals["K"]).reshape(cl.problem.p, cl.n)

        def build(values: dict[str, Any]) -> dict[str, tuple[Any, int]]:
            mu_v = float(values["mu"]) if minimise else None
            return th1.conditions(cl, K, th1.variables_from(values), J_of(mu_v))

        return certificate.check(build, {k: vals[k] for k in (*TH1_NAMES, "mu") if k in vals}).ok

    for it in range(1, settings.iterations + 1):
        out, vals = _one_step(cl, J_of, prev, minimise, settings, step_certified)
        row: dict[str, Any] = {
            "iteration": it,
            "gamma": None,
            "K": None,
            "step": None,
            "certified": False,
            "relative_improvement": None,
            "status": out.status,
            "solve_time": out.solve_time,
        }
        if not vals:
            result.rows.append(row)
            if callback:
                callback(row)
            result.stop = f"solver: {out.status}"
            break
        K = np.atleast_2d(vals["K"]).reshape(cl.problem.p, cl.n)
        th1_vals = {k: vals[k] for k in (*TH1_NAMES, "mu") if k in vals}

        def build(values: dict[str, Any], K: np.ndarray = K) -> dict[str, tuple[Any, int]]:
            mu_v = float(values["mu"]) if minimise else None
            return th1.conditions(cl, K, th1.variables_from(values), J_of(mu_v))

        cert = certificate.check(build, th1_vals)
        g2 = settings.gamma_scale**2  # the unscaled P is g2 times the normalised one
        gamma = settings.gamma_scale * float(np.sqrt(max(float(vals["mu"]), 0.0))) if minimise else prev.gamma
        step = relative_step(g2 * vals["P"], K, g2 * prev.values["P"], prev.K, cl.n)
        improvement = None
        if minimise and prev.gamma:
            improvement = (prev.gamma - gamma) / prev.gamma
        row.update(gamma=gamma, K=K, step=step, certified=cert.ok, relative_improvement=improvement)
        result.rows.append(row)
        if callback:
            callback(row)
        if not cert.ok:
            result.stop = "iterate not certified"
            break
        point = Point(K=K, values=th1_vals, gamma=gamma)
        if not minimise or best.gamma is None or gamma <= best.gamma:
            best = point
        prev = point
        if step < settings.epsilon:
            result.stop = f"step {step:.2e} < epsilon"
            break
        if improvement is not None and improvement < settings.gamma_tol:
            result.stop = f"gamma improved by {improvement:.2e} < {settings.gamma_tol:g}"
            break
    else:
        result.stop = "maximum number of iterations"
    result.best = best
    return result
