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

These are the pure builders; the solve loop is :mod:`delaysyn.algorithm1`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from delaysyn.lmi import theorem1 as th1
from delaysyn.lmi.algebra import bmat, sy, sym
from delaysyn.lmi.closed_loop import ClosedLoop
from delaysyn.lmi.supply import SupplyMatrices
from delaysyn.lmi.theorem2 import bold_P, fixed_rows, pad_output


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
