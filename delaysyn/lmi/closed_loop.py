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

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from delaysyn.errors import NumericalError
from delaysyn.lmi.algebra import kron
from delaysyn.lmi.layout import Layout, break_slot, fixed_slot
from delaysyn.model import Decomposition, Problem, Segment

#: Eigenvalues of G below this fraction of the largest are numerical null directions (singular values
#: of the samples below 1e-10 of the largest): the proof bounds the part of fhat they carry as a
#: residual, which the functional's T amplifies, so only what is numerically dependent is dropped
#: (docs/derivation.md, "Gram factors").
GRAM_RTOL = 1e-28
#: ``(segment, S) -> L`` with ``L L' = W = (S^+ G S^+')^-1``, or None for W = I (delaysyn.lemma_weight)
LemmaWeight = Callable[[Segment, np.ndarray], "np.ndarray | None"]

#: Eigenvalues of F below this fraction of the largest are dropped from T when F is ill conditioned
#: (any T with T F T' = I gives a valid functional; dropping shrinks the SDP).
F_RTOL = 1e-14


def _spectrum(G: np.ndarray, root: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors of ``G``, from the SVD of ``root`` when given.

    With ``G = root root'``, ``root = W diag(sigma) V'`` gives ``G = W diag(sigma^2) W'``. The
    singular values and vectors are computed to rounding of ``root`` itself, so that
    ``sigma_k^2`` is accurate to about ``eps sigma_max sigma_k`` where ``eigh(G)`` is accurate
    only to ``eps sigma_max^2``: the orthonormal functions built from them are orthonormal in
    exact arithmetic to about ``eps sqrt(cond G)`` instead of ``eps cond G``
    (docs/derivation.md, "Gram factors").
    """
    if root is None:
        return np.linalg.eigh((G + G.T) / 2)
    if root.shape[0] == 0:
        return np.zeros(0), np.zeros((0, 0))
    W, sigma, _ = np.linalg.svd(root, full_matrices=False)
    return sigma[::-1] ** 2, W[:, ::-1]


def gram_factor(G: np.ndarray, rtol: float = GRAM_RTOL, root: np.ndarray | None = None) -> np.ndarray:
    """A factor ``S`` (kappa x s) with ``S S' = G`` up to the dropped null directions.

    The LMIs contain only ``S`` (never its inverse) and are unchanged when
    ``S`` is replaced by ``S U`` with ``U`` orthogonal, so the eigenvector
    factor ``U_s diag(sqrt(lambda_s))`` of the ``s`` eigenvalues above
    ``rtol * lambda_max`` is used (docs/derivation.md, "Gram factors").  ``root``
    (``G = root root'``, the weighted samples of the Gram quadrature) gives the
    eigen-pairs by its SVD (:func:`_spectrum`).
    """
    lam, U = _spectrum(G, root)
    if lam.size == 0:
        return np.zeros((0, 0))
    keep = lam > rtol * lam[-1]
    return U[:, keep] * np.sqrt(lam[keep])


def f_orthonormaliser(
    F: np.ndarray, rtol: float = F_RTOL, cond_max: float = 1e12, root: np.ndarray | None = None
) -> np.ndarray:
    """A matrix ``T`` (r x d) with ``T F T' = I_r``, used in eta (C.2) in place of ``F^{-1/2}``.

    When F is well conditioned (cond <= ``cond_max``) this is the paper's symmetric
    ``F^{-1/2}`` (r = d).  The functional (C.1) may use any ``T`` for which Lemma 5
    applies to ``T f``, that is ``int (T f)(T f)' = I``; so when F is singular to
    working precision (a short segment, or Legendre polynomials on top of smooth
    kernel atoms), the eigen-directions below ``rtol * lambda_max`` are dropped: the
    functional then ignores combinations of f whose L2 norm on the segment is
    numerically zero (docs/derivation.md, "Gram factors").  ``root`` (``F = root
    root'``) gives the eigen-pairs by its SVD (:func:`_spectrum`).
    """
    lam, U = _spectrum(F, root)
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
    #: ``L L' = W``, the Lemma weight ``W = (S^+ G S^+')^-1`` of the functions g = S^+ fhat (None: I)
    L: np.ndarray | None = None

    @property
    def s(self) -> int:
        """Number of orthonormal functions g = S^+ fhat (the xi blocks)."""
        return self.S.shape[1]

    @property
    def r(self) -> int:
        """Number of orthonormal functions T f in eta (C.2): d, or fewer when F is singular."""
        return self.T.shape[0]


def segment_factors(seg: Segment, lemma_weight: LemmaWeight | None = None) -> SegmentFactors:
    """S, T and E of one segment; with ``lemma_weight``, the factor L of its Lemma weight W (else W = I)."""
    E = np.hstack([np.zeros((seg.d, seg.delta)), np.eye(seg.d)])
    root_f = None if seg.root is None else seg.root[seg.delta :]
    S = gram_factor(seg.G, root=seg.root)
    L = None if lemma_weight is None else lemma_weight(seg, S)
    return SegmentFactors(seg=seg, S=S, T=f_orthonormaliser(seg.F, root=root_f), E=E, L=L)


@dataclass(frozen=True)
class ClosedLoop:
    """The closed loop (19) of one problem on one delay interval, without K.

    Attributes
    ----------
    layout : the layout of chi (24)
    fixed : the factors of the fixed segments, from tau = 0 outwards (empty when r1 = 0)
    far : the factors of the variable segment [-r2, -r1] (None when r1 = r2)
    H_eta : (n + rho, size) with ``eta(t) = H_eta chi(t)``, eta of (C.2), via (C.7)
    F_hat : (rho, size) with ``d/dt [eta(t)]_{2,...} = F_hat chi(t)``: (39) kron I_n, from (C.4)-(C.5)
    rho : (sum of the r_i) n, the size of P2's columns
    """

    problem: Problem
    dec: Decomposition
    layout: Layout
    fixed: tuple[SegmentFactors, ...]
    far: SegmentFactors | None
    H_eta: np.ndarray
    F_hat: np.ndarray

    @property
    def n(self) -> int:
        return self.problem.n

    @property
    def near(self) -> SegmentFactors | None:
        """The first fixed segment (the paper's [-r1, 0] when there is one)."""
        return self.fixed[0] if self.fixed else None

    @property
    def d1(self) -> int:
        return sum(sf.r for sf in self.fixed)

    @property
    def d2(self) -> int:
        return self.far.r if self.far else 0

    @property
    def rho(self) -> int:
        return (self.d1 + self.d2) * self.n

    @property
    def derivative_terms(self) -> bool:
        """Whether the functional carries the x'(t) terms of the point delays (docs/derivation.md)."""
        return bool(self.problem.point_delays)

    def fixed_slots(self) -> list[tuple[str, SegmentFactors]]:
        """(integral slot, factors) of each fixed segment."""
        k = len(self.fixed)
        return [(fixed_slot(j + 1, k), sf) for j, sf in enumerate(self.fixed)]

    def point_slot(self, at: float | None) -> str:
        """The slot of x(t - h) for a point delay at ``h`` (None: at r(t))."""
        if at is None:
            return "xr"
        breaks = self.dec.breaks
        j = min(range(len(breaks)), key=lambda i: abs(breaks[i] - at))
        return break_slot(j + 1, len(breaks))

    def x_dot(self, K: Any) -> Any:
        """Row block of (19): ``x'(t) = (bold A + bold B1 [(I kron K) + O_q]) chi(t)``, (20)-(21)."""
        pb = self.problem
        return self._row(pb.A1, pb.B1, pb.D1, "A2", "B2", K, "A", "B")

    def z(self, K: Any) -> Any:
        """Row block Sigma of (35): ``z(t) = (bold C + bold B2 [(I kron K) + O_q]) chi(t)``, (22)-(23)."""
        pb = self.problem
        return self._row(pb.C1, pb.B4, pb.D2, "C2", "B5", K, "C", "D")

    def _row(
        self, X1: np.ndarray, U1: np.ndarray, W: np.ndarray, xk: str, uk: str, K: Any, xp: str, up: str
    ) -> Any:
        lay = self.layout
        rows = X1.shape[0]
        blocks: dict[str, Any] = {}
        blocks["x0"] = X1 + U1 @ K if U1.size else X1
        segments = [*self.fixed_slots(), ("xi2", self.far)]
        for slot, sf in segments:
            if sf is None:
                continue
            coef_x, coef_u = sf.seg.coeffs[xk], sf.seg.coeffs[uk]
            blk = coef_x @ np.kron(sf.S, np.eye(self.n))
            if coef_u.size:
                blk = blk + coef_u @ kron(sf.S, K)  # (S kron I_p)(I_s kron K) = S kron K, (27)
            blocks[slot] = blk
        for pd in self.problem.point_delays:  # x(t - h) and u(t - h) = K x(t - h)
            X, U = getattr(pd, xp), getattr(pd, up)
            blk = X + U @ K if U.size else X
            slot = self.point_slot(pd.at)
            blocks[slot] = blocks[slot] + blk if slot in blocks else blk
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
    return [s for s in lay.slots if lay.dim(s) > 0]


def closed_loop(problem: Problem, dec: Decomposition, lemma_weight: LemmaWeight | None = None) -> ClosedLoop:
    """Build the K-independent parts of (19)-(27), (37) and (39) for ``dec``.

    ``lemma_weight`` gives each segment's Lemma weight (:func:`delaysyn.lemma_weight.factor`, which
    the analyses use); without it the LMIs take the functions g as orthonormal (W = I).
    """
    fixed = tuple(segment_factors(seg, lemma_weight) for seg in dec.fixed)
    far = segment_factors(dec.far, lemma_weight) if dec.far is not None else None
    q = problem.q if (problem.q and problem.m) or problem.supply.kind != "l2_gain" else 0
    lay = Layout(
        n=problem.n,
        q=q,
        fixed=tuple(sf.s for sf in fixed),
        far=far.s if far else None,
        xr=problem.has_variable_point,
    )
    n = problem.n
    I_n = np.eye(n)
    k = len(fixed)
    rows_I, rows_F = [], []
    for j, sf in enumerate(fixed):
        T, S, E, seg = sf.T, sf.S, sf.E, sf.seg
        xi = lay.E(fixed_slot(j + 1, k))
        # (C.7): int (T_j f_j kron I) x = (T_j E_j S_j kron I) xi_j
        rows_I.append(np.kron(T @ E @ S, I_n) @ xi)
        # (C.4) on [-h_j, -h_(j-1)]: T f(-h_(j-1)) x(t - h_(j-1)) - T f(-h_j) x(t - h_j) - (T M S kron I) xi_j
        rows_F.append(
            np.kron((T @ seg.f_b)[:, None], I_n) @ lay.E(break_slot(j, k))
            - np.kron((T @ seg.f_a)[:, None], I_n) @ lay.E(break_slot(j + 1, k))
            - np.kron(T @ seg.M @ S, I_n) @ xi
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
    return ClosedLoop(problem=problem, dec=dec, layout=lay, fixed=fixed, far=far, H_eta=H_eta, F_hat=F_hat)
