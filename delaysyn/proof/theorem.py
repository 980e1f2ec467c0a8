"""Theorem 1 proven for a certificate: enclosed data, every condition in ball arithmetic, the residuals.

:func:`prove` is what ``delaysyn check PROBLEM CERT.npz`` runs. From the problem file and the
certificate's numbers alone (docs/derivation.md, "What a certificate proves"):

1. each segment's data is enclosed (:func:`delaysyn.proof.data.segment_enclosure`): the Lemma
   weights ``W = (S^+ G S^+')^-1`` and ``Wt = (T F T')^-1``, the end values f(a), f(b), and the L2
   bounds of the residual kernels;
2. every condition (33)-(35) is rebuilt with these weights as balls
   (:func:`delaysyn.proof.conditions.conditions`) and its definiteness proven with a lower bound
   on its smallest eigenvalue (:func:`delaysyn.proof.definite.lower_bound`);
3. the residual signals are covered by the reserves that the bounds of (35) and of R leave
   (:func:`delaysyn.proof.residual.check`).

The result is a :class:`Proof`: ``proven`` and, when not, the first step that fails.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
from flint import arb, arb_mat

from delaysyn.model import Problem
from delaysyn.proof import balls as B
from delaysyn.proof.certificate_file import Certificate, CertSegment, check_problem
from delaysyn.proof.closed_loop import build_loop
from delaysyn.proof.conditions import conditions
from delaysyn.proof.data import Residuals, SegmentEnclosure, frobenius2, segment_enclosure
from delaysyn.proof.definite import lower_bound
from delaysyn.proof.quadrature import QuadratureBudget
from delaysyn.proof.residual import Norms, ResidualCheck, check

#: The merge of chi (a 0/1 matrix whose columns hold at most three ones) has norm at most sqrt(3).
MERGE_NORM = math.sqrt(3.0)


@dataclass(frozen=True)
class Proof:
    """The outcome of :func:`prove`.

    ``lower``: per condition, the proven lower bound of the smallest eigenvalue of ``sign * M``
    with the enclosed data; ``orthonormality``: per segment, the bound of ``||S^+ G S^+' - I||_F``;
    ``residuals``: per segment, the L2 bounds of the kernels the LMIs leave out; ``residual``:
    the last inequality; ``reason``: why it is not proven (empty when it is).
    """

    proven: bool
    reason: str
    lower: dict[str, float] = field(default_factory=dict)
    orthonormality: list[float] = field(default_factory=list)
    residuals: list[Residuals] = field(default_factory=list)
    residual: ResidualCheck | None = None
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "proven": self.proven,
            "reason": self.reason,
            "lower": self.lower,
            "orthonormality": self.orthonormality,
            "residuals": [vars(r) for r in self.residuals],
            "residual_check": None if self.residual is None else vars(self.residual),
            "seconds": self.seconds,
        }


def _kernels(problem: Problem, seg: CertSegment) -> dict[str, Any]:
    variable = seg.kind == "variable"
    return {X: problem.kernels[X].on(seg.a, seg.b, variable) for X in ("A2", "B2", "C2", "B5")}


def enclosures(problem: Problem, cert: Certificate) -> list[SegmentEnclosure]:
    """The enclosed data of every segment of the certificate, in its order."""
    out = []
    K = np.asarray(cert.K, dtype=float).reshape(problem.p, problem.n)
    for seg in cert.segments:
        view = SimpleNamespace(
            a=seg.a, b=seg.b, phi=seg.phi_exprs, f=seg.f_exprs, S=seg.S, T=seg.T, M=seg.M, coeffs=seg.coeffs
        )
        out.append(segment_enclosure(view, _kernels(problem, seg), K))
    return out


def prove(problem: Problem, cert: Certificate) -> Proof:
    """Prove Theorem 1's conclusion for ``problem`` from the certificate ``cert`` (module docstring)."""
    start = time.perf_counter()
    check_problem(cert, problem)
    with B.precision():
        try:
            enc = enclosures(problem, cert)
        except QuadratureBudget as err:
            return Proof(False, str(err), seconds=time.perf_counter() - start)
        weights = SimpleNamespace(
            W=[e.W for e in enc],
            Wt=[e.Wt for e in enc],
            f_a=[e.f_a for e in enc],
            f_b=[e.f_b for e in enc],
            projection=[e.projection for e in enc],
        )
        conds = conditions(problem, cert, weights)
        lower = {name: lower_bound(M, sign) for name, (M, sign) in conds.items()}
        common = {
            "lower": lower,
            "orthonormality": [e.orthonormality for e in enc],
            "residuals": [e.residuals for e in enc],
        }
        failed = [name for name, v in lower.items() if not v > 0]
        if failed:
            reason = f"{failed[0]} not proven definite with the enclosed data"
            return Proof(False, reason, **common, seconds=time.perf_counter() - start)
        res = check(
            [e.residuals for e in enc], _norms(problem, cert, enc, weights), lower["(35)"], _lam_R(lower)
        )
    return Proof(res.holds, res.reason, **common, residual=res, seconds=time.perf_counter() - start)


def _lam_R(lower: dict[str, float]) -> float:
    """A lower bound of every segment's lambda_min(R): (34) R1.., and (34) [R2 Y; * R2] (interlacing)."""
    keys = [k for k in lower if k.startswith("(34) R1") or k == "(34) [R2 Y; * R2]"]
    return min((lower[k] for k in keys), default=math.inf)


def _fro(X: arb_mat) -> float:
    """An upper bound of the Frobenius norm (and so of the spectral norm)."""
    return B.up(frobenius2(X).sqrt())


def _norms(problem: Problem, cert: Certificate, enc: list[SegmentEnclosure], weights: Any) -> Norms:
    """Upper bounds of the couplings of the residual signals (Frobenius norms in ball arithmetic)."""
    loop = build_loop(problem, cert, weights)
    V = {k: B.mat(v) for k, v in cert.values.items() if np.ndim(v) == 2}
    D_eta = B.vstack([loop.x_dot, loop.F_hat]) if loop.rho else loop.x_dot
    Zs = _point_weight(cert, V)
    Jq, J2 = _supply_norms(problem)
    lam = 0.0
    for i, e in enumerate(enc):
        R = _lemma_matrix(cert, V, i)
        lam = max(lam, _fro(e.W) * _fro(R))
    return Norms(
        P=_fro(V["P"]),
        H=_fro(loop.H_eta) * MERGE_NORM,
        D=_fro(D_eta) * MERGE_NORM,
        X=_fro(loop.x_dot) * MERGE_NORM,
        Sigma=_fro(loop.z) * MERGE_NORM,
        Zs=Zs,
        Jq=Jq,
        J2=J2,
        Lam=lam,
    )


def _lemma_matrix(cert: Certificate, V: dict[str, arb_mat], i: int) -> arb_mat:
    """R of segment i's Lemma term: R1 (R1_j) on a fixed segment, [R2 Y; Y' R2] on the variable one."""
    k = len(cert.fixed)
    if i < k:
        return V["R1" if k == 1 else f"R1_{i + 1}"]
    R2, Y = V["R2"], V["Y"]
    return B.block([[R2, Y], [Y.transpose(), R2]])


def _point_weight(cert: Certificate, V: dict[str, arb_mat]) -> float:
    """||sum_j w_j^2 Z_j + (r2 - r1)^2 Z2||: the weight of x'(t)' (.) x'(t) of point delays (0 without)."""
    total = 0.0
    k = len(cert.fixed)
    for i, seg in enumerate(cert.segments):
        name = ("Z1" if k == 1 else f"Z1_{i + 1}") if i < k else "Z2"
        if name in V:
            w = arb(seg.b) - arb(seg.a)
            total += _fro(V[name] * (w * w))
    return total * (1 + 1e-12)


def _supply_norms(problem: Problem) -> tuple[float, float]:
    """||Jq|| = ||Jt' J1^-1 Jt|| and ||J2|| of the supply rate (1 and 0 for the L2 gain)."""
    sup = problem.supply
    if sup.kind == "l2_gain":
        return 1.0, 0.0
    J1, Jt, J2 = (B.mat(np.asarray(getattr(sup, k), dtype=float)) for k in ("J1", "Jt", "J2"))
    if J1.nrows() == 0:
        return 0.0, 0.0
    return _fro(Jt.transpose() * J1.inv() * Jt), _fro(J2)
