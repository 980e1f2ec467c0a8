"""The closed loop (17)-(27) in the coordinates of chi(t) (24), and eta(t) (C.2).

Everything here is a constant matrix for a given decomposition, except the
rows that contain the gain K, which are affine in K (numeric or symbolic).

Notation (see docs/derivation.md):

* ``S_i``: a factor of the Gram matrix, ``S_i S_i' = G_i`` (8)-(9), with the
  numerically null directions of G_i dropped (ill-conditioned Gram matrices);
  the paper's ``sqrt(G_i)`` is one such factor.
* ``T_i`` with ``T_i F_i T_i' = I`` (``F_i^{-1/2}`` when F_i is well conditioned),
  ``F_i`` the Gram matrix of ``f_i``.
* ``E_i = [0_{d_i, delta_i}  I_{d_i}]``: ``f_i = E_i fhat_i`` (C.6).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from delaysyn.errors import NumericalError
from delaysyn.lmi.algebra import kron
from delaysyn.lmi.layout import Layout
from delaysyn.model import Decomposition, Problem, Segment

#: Eigenvalues of G below this fraction of the largest are numerical null directions.
GRAM_RTOL = 1e-14


def gram_factor(G: np.ndarray, rtol: float = GRAM_RTOL) -> np.ndarray:
    """A factor ``S`` (kappa x s) with ``S S' = G`` up to the dropped null directions.

    The LMIs contain only ``S`` (never its inverse) and are unchanged when
    ``S`` is replaced by ``S U`` with ``U`` orthogonal, so the eigenvector
    factor ``U_s diag(sqrt(lambda_s))`` of the ``s`` eigenvalues above
    ``rtol * lambda_max`` is used (docs/derivation.md, "Gram factors").
    """
    G = (G + G.T) / 2
    lam, U = np.linalg.eigh(G)
    if lam.size == 0:
        return np.zeros((0, 0))
    keep = lam > rtol * lam[-1]
    return U[:, keep] * np.sqrt(lam[keep])


def f_orthonormaliser(F: np.ndarray, rtol: float = GRAM_RTOL, cond_max: float = 1e12) -> np.ndarray:
    """A matrix ``T`` (r x d) with ``T F T' = I_r``, used in eta (C.2) in place of ``F^{-1/2}``.

    When F is well conditioned (cond <= ``cond_max``) this is the paper's symmetric
    ``F^{-1/2}`` (r = d).  The functional (C.1) may use any ``T`` for which Lemma 5
    applies to ``T f``, that is ``int (T f)(T f)' = I``; so when F is singular to
    working precision (a short segment, or Legendre polynomials on top of smooth
    kernel atoms), the eigen-directions below ``rtol * lambda_max`` are dropped: the
    functional then ignores combinations of f whose L2 norm on the segment is
    numerically zero (docs/derivation.md, "Gram factors").
    """
    F = (F + F.T) / 2
    lam, U = np.linalg.eigh(F)
    if lam.size == 0 or lam[-1] <= 0:
        raise NumericalError("the Gram matrix F of f is zero: the segment has zero length", field="delay")
    if lam[0] > lam[-1] / cond_max:
        return (U / np.sqrt(lam)) @ U.T
    keep = lam > rtol * lam[-1]
    return (U[:, keep] / np.sqrt(lam[keep])).T


@dataclass(frozen=True)
class SegmentFactors:
    """The factors of one segment: S (S S' = G), T (T F T' = I, F^{-1/2} when F is well conditioned), E."""

    seg: Segment
    S: np.ndarray
    T: np.ndarray
    E: np.ndarray

    @property
    def s(self) -> int:
        """Number of orthonormal functions g = S^+ fhat (the xi blocks)."""
        return self.S.shape[1]

    @property
    def r(self) -> int:
        """Number of orthonormal functions T f in eta (C.2): d, or fewer when F is singular."""
        return self.T.shape[0]


def segment_factors(seg: Segment) -> SegmentFactors:
    E = np.hstack([np.zeros((seg.d, seg.delta)), np.eye(seg.d)])
    return SegmentFactors(seg=seg, S=gram_factor(seg.G), T=f_orthonormaliser(seg.F), E=E)


@dataclass(frozen=True)
class ClosedLoop:
    """The closed loop (19) of one problem on one delay interval, without K.

    Attributes
    ----------
    layout : the layout of chi (24)
    near, far : the segment factors (None for a missing segment)
    H_eta : (n + rho, size) with ``eta(t) = H_eta chi(t)``, eta of (C.2), via (C.7)
    F_hat : (rho, size) with ``d/dt [eta(t)]_{2,3} = F_hat chi(t)``: (39) kron I_n, from (C.4)-(C.5)
    rho : (d1 + d2) n, the size of P2's columns
    """

    problem: Problem
    dec: Decomposition
    layout: Layout
    near: SegmentFactors | None
    far: SegmentFactors | None
    H_eta: np.ndarray
    F_hat: np.ndarray

    @property
    def n(self) -> int:
        return self.problem.n

    @property
    def d1(self) -> int:
        return self.near.r if self.near else 0

    @property
    def d2(self) -> int:
        return self.far.r if self.far else 0

    @property
    def rho(self) -> int:
        return (self.d1 + self.d2) * self.n

    def x_dot(self, K: Any) -> Any:
        """Row block of (19): ``x'(t) = (bold A + bold B1 [(I kron K) + O_q]) chi(t)``, (20)-(21)."""
        pb = self.problem
        return self._row(pb.A1, pb.B1, pb.D1, "A2", "B2", K)

    def z(self, K: Any) -> Any:
        """Row block Sigma of (35): ``z(t) = (bold C + bold B2 [(I kron K) + O_q]) chi(t)``, (22)-(23)."""
        pb = self.problem
        return self._row(pb.C1, pb.B4, pb.D2, "C2", "B5", K)

    def _row(self, X1: np.ndarray, U1: np.ndarray, W: np.ndarray, xk: str, uk: str, K: Any) -> Any:
        lay = self.layout
        rows = X1.shape[0]
        blocks = {}
        blocks["x0"] = X1 + U1 @ K if U1.size else X1
        for slot, sf in (("xi1", self.near), ("xi2", self.far)):
            if sf is None:
                continue
            coef_x, coef_u = sf.seg.coeffs[xk], sf.seg.coeffs[uk]
            blk = coef_x @ np.kron(sf.S, np.eye(self.n))
            if coef_u.size:
                blk = blk + coef_u @ kron(sf.S, K)  # (S kron I_p)(I_s kron K) = S kron K, (27)
            blocks[slot] = blk
        if lay.dim("w"):
            blocks["w"] = W
        return _assemble_row(lay, rows, blocks)


def _assemble_row(lay: Layout, rows: int, blocks: dict[str, Any]) -> Any:
    """A (rows x size) row block from the given slot blocks (zeros elsewhere)."""
    from delaysyn.lmi.algebra import bmat, is_symbolic

    if not any(is_symbolic(b) for b in blocks.values()):
        out = np.zeros((rows, lay.size))
        for s, b in blocks.items():
            out[:, lay.slot(s)] = b
        return out
    parts = [blocks.get(s, np.zeros((rows, lay.dim(s)))) for s in lay_slots(lay)]
    return bmat([parts])


def lay_slots(lay: Layout) -> list[str]:
    from delaysyn.lmi.layout import SLOTS

    return [s for s in SLOTS if lay.dim(s) > 0]


def closed_loop(problem: Problem, dec: Decomposition) -> ClosedLoop:
    """Build the K-independent parts of (19)-(27), (37) and (39) for ``dec``."""
    near = segment_factors(dec.near) if dec.near is not None else None
    far = segment_factors(dec.far) if dec.far is not None else None
    q = problem.q if (problem.q and problem.m) or problem.supply.kind != "l2_gain" else 0
    lay = Layout(
        n=problem.n,
        q=q,
        s1=near.s if near else 0,
        s2=far.s if far else 0,
        has_near=near is not None,
        has_far=far is not None,
    )
    n = problem.n
    I_n = np.eye(n)
    rows_I, rows_F = [], []
    if near is not None:
        T, S, E, seg = near.T, near.S, near.E, near.seg
        # (C.7): int (T1 f1 kron I) x = (T1 E1 S1 kron I) xi1
        rows_I.append(np.kron(T @ E @ S, I_n) @ lay.E("xi1"))
        # (C.4): d/dt int (T1 f1 kron I) x = T1 f1(0) x(t) - T1 f1(-r1) x(t-r1) - (T1 M1 S1 kron I) xi1
        rows_F.append(
            np.kron((T @ seg.f_b)[:, None], I_n) @ lay.E("x0")
            - np.kron((T @ seg.f_a)[:, None], I_n) @ lay.E("x1")
            - np.kron(T @ seg.M @ S, I_n) @ lay.E("xi1")
        )
    if far is not None:
        T, S, E, seg = far.T, far.S, far.E, far.seg
        both = lay.E("xi2") + lay.E("xi3")
        rows_I.append(np.kron(T @ E @ S, I_n) @ both)
        # (C.5): T2 f2(-r1) x(t-r1) - T2 f2(-r2) x(t-r2) - (T2 M2 S2 kron I)(xi2 + xi3)
        rows_F.append(
            np.kron((T @ seg.f_b)[:, None], I_n) @ lay.E("x1")
            - np.kron((T @ seg.f_a)[:, None], I_n) @ lay.E("x2")
            - np.kron(T @ seg.M @ S, I_n) @ both
        )
    H_eta = np.vstack([lay.E("x0"), *rows_I])
    F_hat = np.vstack(rows_F)
    return ClosedLoop(problem=problem, dec=dec, layout=lay, near=near, far=far, H_eta=H_eta, F_hat=F_hat)
