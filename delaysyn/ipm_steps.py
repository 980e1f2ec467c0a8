"""The steps of :mod:`delaysyn.ipm`: the direction (Mehrotra's predictor-corrector, Gondzio's
centrality correctors) and its lengths.

The direction of an iteration is found in the Nesterov-Todd scaled space, from the Newton
system of the iteration (:class:`_Newton`: ``direction(rc)`` for a complementarity right-hand
side, ``steps(dS~, dZ~)`` for the distances to the boundary of the cone).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from delaysyn.ipm_krylov import SchurSolver, refine
from delaysyn.ipm_linalg import _is_pd, _sym
from delaysyn.sdp_structure import Structure


def _block_diag(D: list[np.ndarray]) -> np.ndarray:
    """The block-diagonal matrix of the symmetric parts of ``D``."""
    n = sum(d.shape[0] for d in D)
    out = np.zeros((n, n))
    o = 0
    for d in D:
        k = d.shape[0]
        out[o : o + k, o : o + k] = d
        o += k
    return _sym(out)


#: Blocks of this many rows or more have only their least eigenvalue computed (_max_step).
LEAST_FROM = 100


def _max_step(L: np.ndarray, D: np.ndarray) -> float:
    """Largest alpha with diag(L) + alpha D >= 0 (L a positive vector, D symmetric).

    From :data:`LEAST_FROM` rows, LAPACK's ``dsyevr`` for the least eigenvalue alone (measured:
    1.47 against 2.38 ms for all of them at 243 rows, 0.88 against 1.52 at 195).
    """
    s = 1 / np.sqrt(L)
    E = s[:, None] * D * s[None, :]
    lam = np.nan
    if L.size >= LEAST_FROM:
        w, _, m, _, info = sla.lapack.dsyevr(E, compute_v=0, range="I", il=1, iu=1)
        lam = float(w[0]) if info == 0 and m == 1 else np.nan
    if np.isnan(lam):
        lam = np.linalg.eigvalsh(E)[0]
    return np.inf if lam >= 0 else -1.0 / lam


#: The refinement of a direction ends once its error is below this fraction of the threshold.
TARGET = 1e-2


@dataclass
class _Newton:
    """The Newton system of one iteration in the scaled space (R^-1 . R^-T), for any right-hand side."""

    lam: list[np.ndarray]  # the scaled point diag(lam) = R^-1 S R^-T = R' Z R, per block
    Rinv: list[np.ndarray]  # R^-1, per block
    rpt: list[np.ndarray]  # R^-1 rp R^-T, per block
    structure: Structure  # the coefficients: A(x) = sum_k x_k F_k and its adjoint
    solve: SchurSolver  # (Y, v) -> M^-1 (<R^-1 F_k R^-T, Y>_k - v) and r -> M^-1 r, from a factor of M
    rd: np.ndarray  # the dual residual c - A*(Z)
    refine: int  # at most this many conjugate-gradient steps of a direction
    accurate: Any = None  # () -> the same from the dense B (QR of B'): for an ill-conditioned M
    floor: float = 0.0  # an error of the dual equation below this is accepted
    correctors: int = 0  # at most this many centrality correctors (ipm_steps._centrality_corrector)
    parts: tuple | None = None  # the blocks of more than 24 rows, the others and their lam (steps)

    def scaled_adjoint(self, Y: list[np.ndarray]) -> np.ndarray:
        return _scaled_adjoint(self.structure, self.Rinv, Y)

    def threshold(self) -> float:
        """The largest error of the dual equation a direction may have: 1% of ``rd``, or ``floor``."""
        return max(1e-2 * float(np.linalg.norm(self.rd)), self.floor)

    def scaled_op(self, dx: np.ndarray) -> list[np.ndarray]:
        """``R^-1 A(dx) R^-T``, per block."""
        return [ri @ ds @ ri.T for ri, ds in zip(self.Rinv, self.structure.A(dx), strict=True)]

    def direction(self, rc: list[np.ndarray], optional: bool = False) -> tuple[np.ndarray, list, list] | None:
        """(dx, dS~, dZ~) for the complementarity right-hand side ``lam o (dS~ + dZ~) = rc``.

        The direction is refined by conjugate gradients against the exact operators
        (:func:`ipm_krylov.refine`); when its dual equation ``<F~_k, dZ~> = rd_k`` is still off
        by more than 1% of ``rd`` and more than ``floor`` (an M too ill-conditioned for its
        factor), the direction is solved again through the fallback: the QR factorisation of
        the dense B' (from then on every direction is), or the double-precision factor of a
        single-precision one; an ``optional``
        direction (a centrality corrector) is then None instead: measured, its own inaccuracy
        would otherwise switch the whole run to the dense QR early (n = 3: from none to 0.05 s).
        """
        # Y = dS~ + dZ~ from lam o Y = rc; then  M dx = <F~, Y - rp~> - rd
        Y = [r * (2 / (lb[:, None] + lb[None, :])) for r, lb in zip(rc, self.lam, strict=True)]
        out, err = self._refined(Y)
        if self.accurate is not None and err > self.threshold():
            if optional:
                return None
            self.solve, self.accurate = self.accurate(), None
            out, err = self._refined(Y)
        return out

    def _refined(self, Y: list[np.ndarray]) -> tuple[tuple[np.ndarray, list, list], float]:
        """The direction for ``Y = dS~ + dZ~``, refined by conjugate gradients; its error."""
        dx = self.solve.first([y - r for y, r in zip(Y, self.rpt, strict=True)], self.rd)
        out = refine(
            self.scaled_op, self.scaled_adjoint, self.solve.precond, Y, self.rpt, self.rd, dx,
            self.refine, TARGET * self.threshold(),
        )
        return (out.dx, out.dSt, out.dZt), out.error

    def steps(self, dSt: list, dZt: list) -> tuple[float, float]:
        """The largest a with diag(lam) + a dS~ in the cone, and the same for dZ~ (inf: none).

        The small blocks share one eigenvalue problem (block diagonal: one call costs less than
        one per block); a block of more than 24 rows has its own (measured: blocks of 47 and 28
        rows take 130 us, one of 75 rows 222 us).
        """
        if self.parts is None:  # (the same for every step of the iteration)
            big = [i for i, lb in enumerate(self.lam) if lb.size > 24]
            small = [i for i in range(len(self.lam)) if i not in big]
            self.parts = (big, small, np.concatenate([self.lam[i] for i in small]) if small else None)
        big, small, lam = self.parts
        out = []
        for D in (dSt, dZt):
            steps = [_max_step(self.lam[i], _sym(D[i])) for i in big]
            if small:
                steps.append(_max_step(lam, _block_diag([D[i] for i in small])))
            out.append(min(steps))
        return out[0], out[1]


def _scaled_adjoint(structure: Structure, Rinv: list[np.ndarray], Y: list[np.ndarray]) -> np.ndarray:
    """``(<R^-1 F_k R^-T, Y>)_k = A*(R^-T Y R^-1)``."""
    return structure.At([ri.T @ y @ ri for ri, y in zip(Rinv, Y, strict=True)])


def _predictor_corrector(
    newton: Any, lam: list[np.ndarray], mu: float, nu: int, opt: Any, split: bool
) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray], tuple[float, float], float]:
    """Mehrotra's predictor-corrector direction, Gondzio's centrality correctors, and the step lengths.

    After Mehrotra's direction, at most ``newton.correctors`` centrality correctors
    (:func:`_centrality_corrector`) are tried; each is kept while it lengthens the steps.

    Parameters
    ----------
    newton
        The Newton system of the iteration (:class:`_Newton`).
    lam
        The scaled point, per block.
    mu
        The complementarity ``<S, Z> / nu``.
    nu
        The order of the cone.
    opt
        The settings (``ipm.Options``: ``step``).
    split
        Whether the primal and the dual step have lengths of their own (x is feasible).

    Returns
    -------
    dx, dSt, dZt, (alpha_p, alpha_d), reach_p
        The direction (dS~ and dZ~ in the scaled space), the step lengths, at most 1, and the
        primal one's distance to the boundary (inf when ``S + a dS`` stays in the cone for every a).
    """
    direction = newton.direction
    # Predictor (sigma = 0): lam o Y = -lam o lam
    rc_aff = [-np.diag(lb * lb) for lb in lam]
    dx_a, dSt_a, dZt_a = direction(rc_aff)
    ap, ad = _lengths(newton.steps(dSt_a, dZt_a), split)
    mu_aff = (
        sum(
            np.sum((np.diag(lb) + ap * ds) * (np.diag(lb) + ad * dz))
            for lb, ds, dz in zip(lam, dSt_a, dZt_a, strict=True)
        )
        / nu
    )
    sigma = min(1.0, max(0.0, mu_aff / mu)) ** 3
    # Corrector: lam o Y = sigma mu I - lam o lam - sym(dS~_a dZ~_a)
    rc = [
        sigma * mu * np.eye(lb.size) - np.diag(lb * lb) - _sym(ds @ dz)
        for lb, ds, dz in zip(lam, dSt_a, dZt_a, strict=True)
    ]
    d = direction(rc)
    reach = newton.steps(d[1], d[2])
    lengths = _lengths(reach, split, _split_fraction(*reach) if split else opt.step)
    for _ in range(newton.correctors):
        better = _centrality_corrector(newton, lam, rc, d, lengths, sigma * mu, split, opt.step)
        if better is None:
            break
        rc, d, reach, lengths = better
    return d[0], d[1], d[2], lengths, reach[0]


#: The band of the centrality correctors: the eigenvalues of the complementarity at the trial
#: point are brought into [BAND[0], BAND[1]] times the target ``sigma mu`` (Gondzio's LP values).
BAND = (0.1, 10.0)
#: A corrector is kept only when it lengthens the sum of the two steps by this factor.
GAIN = 1.01


def _centrality_corrector(
    newton: Any,
    lam: list[np.ndarray],
    rc: list[np.ndarray],
    d: tuple[np.ndarray, list[np.ndarray], list[np.ndarray]],
    lengths: tuple[float, float],
    target: float,
    split: bool,
    step: float,
) -> tuple[list[np.ndarray], tuple, tuple[float, float], tuple[float, float]] | None:
    """Gondzio's centrality corrector of the direction ``d`` (in the scaled space), or None.

    At the trial lengths ``min(1, 1.5 a + 0.1)`` the complementarity ``sym(S~ Z~)`` of the
    scaled point has eigenvalues far from the target ``sigma mu``: off-centre, which is what
    limits the steps.  Those outside ``BAND`` times the target are moved to the band (a large one
    by at most ``BAND[1]`` times the target), and the difference is added to the right-hand side
    ``rc``, solved with the same Newton system (Gondzio, Comput. Optim. Appl. 6 (1996); for SDP
    as in Toh, Todd and Tutuncu's SDPT3 and MOSEK).  Measured: the eight SDPs of Tables 1-2 take
    17-26 iterations instead of 23-35, the scaling family 11-19 instead of 13-23 (docs/solvers.md).

    Parameters
    ----------
    newton
        The Newton system of the iteration (:class:`_Newton`).
    lam
        The scaled point, per block.
    rc
        The complementarity right-hand side that gave ``d``.
    d
        The direction ``(dx, dS~, dZ~)``.
    lengths
        Its step lengths.
    target
        The centring target ``sigma mu``.
    split, step
        As for :func:`_lengths`: the primal and the dual lengths of their own; the fraction to
        the boundary of joint steps.

    Returns
    -------
    tuple or None
        ``(rc, d, reach, lengths)`` of the corrected direction; None when it does not lengthen
        the steps by ``GAIN`` (or cannot: both are 1 already), or is not accurate (the Newton
        system would need its dense fallback) or not finite.
    """
    if GAIN * sum(lengths) > 2.0:
        return None
    ap, ad = (min(1.0, 1.5 * a + 0.1) for a in lengths)
    trial = zip(lam, d[1], d[2], strict=True)
    V = [_sym((np.diag(lb) + ap * ds) @ (np.diag(lb) + ad * dz)) for lb, ds, dz in trial]
    rc_new = [r + t for r, t in zip(rc, _to_band(V, BAND[0] * target, BAND[1] * target), strict=True)]
    d_new = newton.direction(rc_new, optional=True)
    if d_new is None or not np.all(np.isfinite(d_new[0])):
        return None
    reach = newton.steps(d_new[1], d_new[2])
    new = _lengths(reach, split, _split_fraction(*reach) if split else step)
    if sum(new) < GAIN * sum(lengths):
        return None
    return rc_new, d_new, reach, new


def _lengths(reach: tuple[float, float], split: bool, fraction: float = 1.0) -> tuple[float, float]:
    """``fraction`` of the primal and the dual distance to the boundary, at most 1 (unless split, the
    lesser distance for both)."""
    if split:
        return min(1.0, fraction * reach[0]), min(1.0, fraction * reach[1])
    joint = min(1.0, fraction * min(reach))
    return joint, joint


def _split_fraction(reach_p: float, reach_d: float) -> float:
    """The fraction of the way to the boundary of split steps: 0.9, up to 0.99 as steps near 1.

    SDPT3's default rule (Toh, Todd and Tutuncu, SDPT3 guide, ``gam = 0``), here from this step's
    own distances rather than the previous step's lengths.  A long step while
    the iterate is off-centre costs the next ones; measured on the SDPs of ``bench/solvers.py``,
    the scaling family and 200 random LMIs (docs/solvers.md).
    """
    return 0.9 + 0.09 * min(reach_p, reach_d, 1.0)


def _step_in_cone(
    S: list[np.ndarray],
    Z: list[np.ndarray],
    dS: list[np.ndarray],
    dZ: list[np.ndarray],
    alpha: tuple[float, float],
) -> tuple[list[np.ndarray], list[np.ndarray], tuple[float, float]] | None:
    """``S + alpha_p dS`` and ``Z + alpha_d dZ``, both backed off while rounding leaves the cone.

    Parameters
    ----------
    S, Z
        The current point.
    dS, dZ
        The direction, unscaled.
    alpha
        The primal and dual step lengths to try first.

    Returns
    -------
    tuple or None
        ``(S_new, Z_new, (alpha_p, alpha_d))``, or None when 20 back-offs did not reach the cone.
    """
    ap, ad = alpha
    for _ in range(20):
        S_new = [_sym(s + ap * ds) for s, ds in zip(S, dS, strict=True)]
        Z_new = [_sym(zb + ad * dz) for zb, dz in zip(Z, dZ, strict=True)]
        if all(_is_pd(m) for m in S_new + Z_new):
            return S_new, Z_new, (ap, ad)
        ap, ad = 0.7 * ap, 0.7 * ad
    return None


def _to_band(V: list[np.ndarray], lo: float, hi: float) -> list[np.ndarray]:
    """``U diag(max(clip(w, lo, hi) - w, -hi)) U'`` of each symmetric ``V = U diag(w) U'``.

    The blocks of at most 24 rows share one eigenvalue problem (their block-diagonal matrix,
    whose function is block diagonal too), as in ``_Newton.steps``: Example 4.1's five
    small blocks in one call instead of five.
    """

    def move(v: np.ndarray) -> np.ndarray:
        w, U = np.linalg.eigh(v)
        return (U * np.maximum(np.clip(w, lo, hi) - w, -hi)) @ U.T

    out = [move(v) if v.shape[0] > 24 else None for v in V]
    small = [i for i, v in enumerate(V) if v.shape[0] <= 24]
    if small:
        T, o = move(_block_diag([V[i] for i in small])), 0
        for i in small:
            k = V[i].shape[0]
            out[i], o = T[o : o + k, o : o + k], o + k
    return out


def _is_ray(P: Any, dx: np.ndarray) -> bool:
    """Whether ``c'd < 0`` and ``A(d) >= 0``: from a feasible x, c'x falls without bound along d.

    ``P`` is the scaled problem of the run (``ipm._Scaled``: ``c`` and ``A``).

    A(d) is tested by its eigenvalues, to 1e-12 of its largest: a numerical judgement, which
    ends the run without a claim that the caller's certificate would rely on.
    """
    if not np.all(np.isfinite(dx)) or float(P.c @ dx) >= 0:
        return False
    lam = [np.linalg.eigvalsh(a) for a in P.A(dx)]
    top = max(float(np.max(np.abs(lb))) for lb in lam)
    return top > 0 and all(float(lb[0]) >= -1e-12 * top for lb in lam)
