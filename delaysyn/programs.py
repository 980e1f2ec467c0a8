"""The semidefinite programs of the paper, each once: unknowns, conditions, objective, certificate, gamma.

A program is what :func:`delaysyn.solvers.chain.solve_chain` solves
(:class:`delaysyn.solvers.base.Program`): the same conditions built on
:class:`delaysyn.lmi.affine.Affine` unknowns (the IPM), on cvxpy variables (cvxpy's
solvers) and on numbers (the certificate, :func:`delaysyn.certificate.check`), from the
pure builders of :mod:`delaysyn.lmi`.

* :class:`Theorem1Program`: (33)-(35) at a gain K, minimising mu = gamma^2 for an L2 gain;
* :class:`Theorem2Program`: (47)-(49) at an alpha, the gain ``K = V X^-1``;
* :class:`Step71Program`: one convex step (71) of Algorithm 1 around a certified point.

:func:`supply_setup` is the one place that decides whether mu is minimised or fixed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from delaysyn import certificate
from delaysyn.lmi import affine
from delaysyn.lmi import theorem1 as th1
from delaysyn.lmi.algebra import bmat, is_affine
from delaysyn.lmi.ball import Ball
from delaysyn.lmi.closed_loop import ClosedLoop, SegmentFactors
from delaysyn.lmi.layout import Layout
from delaysyn.lmi.names import LMI_71
from delaysyn.lmi.supply import SupplyMatrices, supply_matrices
from delaysyn.model import Problem, Supply

Conditions = dict[str, tuple[Any, int]]
Shapes = dict[str, tuple[tuple[int, ...], bool]]
#: The names of the Theorem 1 decision matrices.
TH1_NAMES = ("P", "Q1", "R1", "Q2", "R2", "Y")


@dataclass(frozen=True)
class SupplySetup:
    """The supply rate (32) of a program: mu = gamma^2 minimised, or fixed at ``fixed_mu``.

    ``m_eff`` is the output size that counts (0 without a disturbance: the L2 gain is 0),
    ``q`` the disturbance size, ``gamma`` the given L2-gain level (None: minimised or no L2 gain).
    """

    supply: Supply
    m_eff: int
    q: int
    minimise: bool
    fixed_mu: float | None
    gamma: float | None = None

    def J(self, mu: Any = None) -> SupplyMatrices:
        """The supply matrices at ``mu`` (minimised) or at the fixed level."""
        return supply_matrices(self.supply, self.m_eff, self.q, mu if self.minimise else self.fixed_mu)

    def J_at(self, values: dict[str, Any]) -> SupplyMatrices:
        """The supply matrices at the numbers ``values`` (their ``mu`` when minimised)."""
        return self.J(float(values["mu"]) if self.minimise else None)

    def scaled(self, s: float) -> SupplySetup:
        """The same supply for the output divided by ``s`` (delaysyn.normalise): mu / s^2."""
        return replace(self, fixed_mu=None if self.fixed_mu is None else self.fixed_mu / s**2)


def supply_setup(
    problem: Problem, layout: Layout, gamma: float | None = None, scale: float = 1.0
) -> SupplySetup:
    """The supply of ``problem`` on ``layout``: an L2 gain at the level ``gamma`` (None: minimised).

    ``scale`` is the output scale of the closed loop (delaysyn.normalise): the fixed level
    of the normalised problem is ``(gamma / scale)^2``.
    """
    q = layout.dim("w")
    m_eff = problem.m if q else 0
    minimise = problem.supply.kind == "l2_gain" and gamma is None and m_eff > 0
    fixed_mu = None if gamma is None else (float(gamma) / scale) ** 2
    return SupplySetup(problem.supply, m_eff, q, minimise, fixed_mu, gamma)


def _tracked_segment(sf: SegmentFactors | None) -> SegmentFactors | None:
    if sf is None:
        return None
    coeffs = {k: Ball(v) for k, v in sf.seg.coeffs.items()}
    return replace(sf, seg=replace(sf.seg, coeffs=coeffs))


def tracked_loop(cl: ClosedLoop) -> ClosedLoop:
    """``cl`` with the data that enter rounded products as exact :class:`delaysyn.lmi.ball.Ball` s.

    The certificate's rebuild (:func:`delaysyn.certificate.check`) then bounds the rounding of
    every product of the builders: ``H_eta``, ``F_hat`` and the kernel coefficients
    (3)-(6) are balls; the other constants (the layout's 0/1 matrices, the problem's matrices,
    which meet only the ball K) enter exact products.
    """
    return replace(
        cl,
        H_eta=Ball(cl.H_eta),
        F_hat=Ball(cl.F_hat),
        fixed=tuple(_tracked_segment(sf) for sf in cl.fixed),
        far=_tracked_segment(cl.far),
    )


def _ball_gain(K: Any, p: int, n: int) -> Ball:
    """The gain K as an exact ball of shape (p, n) (from a number, an array or a ball)."""
    mid = K.mid if isinstance(K, Ball) else np.asarray(K, dtype=float)
    return Ball(np.atleast_2d(mid).reshape(p, n))


def cvx_variables(shapes: Shapes) -> dict[str, Any]:
    """cvxpy variables of the given shapes (``()``: a scalar)."""
    import cvxpy as cp

    return {
        k: cp.Variable(shape, symmetric=sym, name=k) if shape else cp.Variable(name=k)
        for k, (shape, sym) in shapes.items()
    }


@dataclass(frozen=True)
class Theorem1Program:
    """(33)-(35) of Theorem 1 at the gain K on the closed loop ``cl`` (output scaled by ``scale``)."""

    cl: ClosedLoop
    K: np.ndarray
    supply: SupplySetup
    scale: float = 1.0

    @property
    def has_objective(self) -> bool:
        return self.supply.minimise

    def shapes(self) -> Shapes:
        shapes: Shapes = {k: ((r, c), sym) for k, (r, c, sym) in th1.variable_shapes(self.cl).items()}
        if self.supply.minimise:
            shapes["mu"] = ((), False)
        return shapes

    def affine(self) -> tuple[Conditions, Any, Any]:
        V, U = affine.variables(self.shapes())
        J = self.supply.J(V["mu"] if self.supply.minimise else None)
        return (
            th1.conditions(self.cl, self.K, th1.variables_from(V), J),
            U,
            "mu" if self.supply.minimise else None,
        )

    def cvxpy(self) -> tuple[dict[str, Any], Conditions, Any, list[Any]]:
        import cvxpy as cp

        V = th1.make_cvx_variables(self.cl)
        mu = cp.Variable(name="mu") if self.supply.minimise else None
        conds = th1.conditions(self.cl, self.K, th1.variables_from(V), self.supply.J(mu))
        return ({**V, "mu": mu} if mu is not None else V), conds, mu, []

    def conditions(self, values: dict[str, Any]) -> Conditions:
        """(33)-(35) from plain numbers (:meth:`certify` rebuilds the same numbers on rounding balls)."""
        return th1.conditions(self.cl, self.K, th1.variables_from(values), self.supply.J_at(values))

    def certify(self, values: dict[str, Any]) -> certificate.Certificate:
        """The verified certificate of ``values``: (33)-(35) rebuilt on balls and proven definite."""
        cl = tracked_loop(self.cl)
        K = _ball_gain(self.K, self.cl.problem.p, self.cl.n)

        def tracked(vals: dict[str, Any]) -> Conditions:
            return th1.conditions(cl, K, th1.variables_from(vals), self.supply.J_at(vals))

        return certificate.check(tracked, values)

    def gamma(self, values: dict[str, Any]) -> float | None:
        """The certified L2 gain of ``values`` (0 without output or disturbance); None for another supply."""
        if self.supply.supply.kind != "l2_gain":
            return None
        if self.supply.m_eff == 0:
            return 0.0
        if self.supply.minimise:
            return self.scale * float(np.sqrt(values["mu"]))
        return float(self.supply.gamma)  # type: ignore[arg-type]


@dataclass(frozen=True)
class _Shaped:
    """A program given by the shapes of its unknowns and one builder over any kind of unknowns.

    ``make(V) -> (conditions, objective, extra)``: ``extra`` are cvxpy constraints, for the
    cvxpy path only (the Affine path gets them as conditions from ``make``).
    """

    shapes: Shapes
    make: Callable[[dict[str, Any]], tuple[Conditions, Any, list[Any]]]
    numbers: Callable[[dict[str, Any]], Conditions]
    has_objective: bool

    def affine(self) -> tuple[Conditions, Any, Any]:
        V, U = affine.variables(self.shapes)
        conds, objective, _ = self.make(V)
        return conds, U, objective

    def cvxpy(self) -> tuple[dict[str, Any], Conditions, Any, list[Any]]:
        V = cvx_variables(self.shapes)
        conds, objective, extra = self.make(V)
        return V, conds, objective, list(extra or [])

    def certify(self, values: dict[str, Any]) -> certificate.Certificate:
        return certificate.check(self.numbers, values)


def theorem2_program(cl: ClosedLoop, supply: SupplySetup, alpha: np.ndarray) -> _Shaped:
    """(47)-(49) of Theorem 2 at ``alpha`` (minimising mu for an L2 gain)."""
    from delaysyn.lmi import theorem2 as th2

    def make(V: dict[str, Any]) -> tuple[Conditions, Any, list[Any]]:
        mu = V.get("mu")
        return th2.conditions(cl, th1.variables_from(V), V["X"], V.get("V"), supply.J(mu), alpha), mu, []

    tracked = tracked_loop(cl)

    def numbers(vals: dict[str, Any]) -> Conditions:
        return th2.conditions(
            tracked, th1.variables_from(vals), vals["X"], vals.get("V"), supply.J_at(vals), alpha
        )

    return _Shaped(th2.variable_shapes(cl, supply.minimise), make, numbers, supply.minimise)


def theorem2_gamma(values: dict[str, Any], supply: SupplySetup) -> float | None:
    """Theorem 2's own bound on gamma (minimised L2 gain only)."""
    return float(np.sqrt(max(float(values["mu"]), 0.0))) if supply.minimise else None


def step_gain(cl: ClosedLoop, values: dict[str, Any]) -> np.ndarray:
    """The gain K of a step's values (p x n)."""
    return np.atleast_2d(values["K"]).reshape(cl.problem.p, cl.n)


def theorem1_values(values: dict[str, Any]) -> dict[str, Any]:
    """The Theorem 1 decision matrices (and mu) of a step's values."""
    return {k: v for k, v in values.items() if k == "mu" or th1.is_unknown_name(k)}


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


@dataclass(frozen=True)
class StepWeights:
    """The objective of a step (71): ``w_gamma mu / mu~ + rho1 ||H - H~||^2 + rho2 ||K - K~||^2``."""

    rho1: float
    rho2: float
    w_gamma: float
    gamma_scale: float = 1.0  # the output scale s of the closed loop (delaysyn.normalise)


def step71_program(
    cl: ClosedLoop, supply: SupplySetup, K_prev: np.ndarray, values_prev: dict[str, Any], w: StepWeights
) -> _Shaped:
    """One convex step (71) of Algorithm 1 around the certified point (K_prev, values_prev).

    Its certificate is Theorem 1's (33)-(35) at the step's own K.
    """
    from delaysyn.lmi import algorithm1 as alg
    from delaysyn.lmi import theorem2 as th2

    p, n = cl.problem.p, cl.n
    shapes: Shapes = {k: ((r, c), sym_) for k, (r, c, sym_) in th1.variable_shapes(cl).items()}
    shapes.update(K=((p, n), False), Z=((n, n), True), tH=((), False), tK=((), False))
    if supply.minimise:
        shapes["mu"] = ((), False)
    P_prev = values_prev["P"]
    H_prev = P_prev[:n, :]

    def make(V: dict[str, Any]) -> tuple[Conditions, Any, list[Any]]:
        v = th1.variables_from(V)
        conds = th2.positivity_conditions(cl, v)
        J = supply.J(V.get("mu"))
        conds[LMI_71] = (alg.lmi_71(cl, v, V["K"], V["Z"], J, P_prev, K_prev, w.gamma_scale), -1)
        # ||D||_F^2 <= t as the cone ||[t - 1; 2 vec D]|| <= t + 1: better conditioned for Clarabel
        # than a quadratic objective (measured: 25 instead of 83 interior-point iterations).
        extra = []
        dH = w.gamma_scale**2 * (V["P"][:n, :] - H_prev)  # of the unscaled H (delaysyn.normalise)
        for name, t, D in (("tH", V["tH"], dH), ("tK", V["tK"], V["K"] - K_prev)):
            kind, c = _regulariser(t, D)
            if kind == "cone":
                conds[f"||{name[1:]} - {name[1:]}~||^2 <= {name}"] = (c, +1)
            else:
                extra.append(c)
        objective = w.rho1 * V["tH"] + w.rho2 * V["tK"]
        if supply.minimise:
            mu_prev = float(values_prev["mu"])
            objective = objective + w.w_gamma * V["mu"] / max(mu_prev, 1e-300)
        return conds, objective, extra

    tracked = tracked_loop(cl)

    def numbers(vals: dict[str, Any]) -> Conditions:
        K = _ball_gain(vals["K"], p, n)
        return th1.conditions(tracked, K, th1.variables_from(vals), supply.J_at(vals))

    return _Shaped(shapes, make, numbers, True)
