"""The dual bounds of :mod:`delaysyn.ipm`: lower bounds on the optimum from dual guesses.

A dual guess is made exactly dual feasible before weak duality is applied
(:func:`_dual_bound`); the guesses are the dual iterates and those found from
complementarity at the best primal point (:func:`_dual_polish`).  ``P`` is always the scaled
problem of the run (``ipm._Scaled``: ``c``, ``F0``, ``A``, ``At``, ``R0``, ``structure``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from delaysyn.ipm_linalg import _eigen_solver, _gram_solve, _schur_solver, _sym
from delaysyn.sdp_structure import Structure

#: A dual guess from complementarity with a relative residual above this is not tried (_dual_polish).
NO_GUESS = 1.0


def _dual_polish(P: Any, x: np.ndarray) -> list[list]:
    """Dual guesses from complementarity at the primal point ``x`` (for :func:`_dual_bound`).

    At an optimum ``S Z = 0``, so ``Z = U W U'`` with ``U`` the near-null eigenvectors of
    ``S = F(x)``.  ``W`` is found by least squares from ``<F_k, U W U'> = c_k`` and projected
    onto the PSD cone; one guess for each threshold of "near-null" (1e-6 ... 1e-3 of the
    block's largest eigenvalue) that selects another subspace (near the optimum most select the
    same one: it is tried once).  A guess whose dual residual ``||c - A*(Z)||`` is larger than
    ``NO_GUESS (1 + ||c||)`` is left out: its correction would be the bound (measured: the widest
    subspace's, at n = 8 and 10, residuals of 3e3-1e4 and bounds of -1e3 against 0.05, each
    correction 36-80 ms).
    """
    out, seen = [], set()
    S = [f0 + ax for f0, ax in zip(P.F0, P.A(x), strict=True)]
    eig = [np.linalg.eigh(s) for s in S]
    for rel in (1e-6, 1e-5, 1e-4, 1e-3):
        Us = [V[:, w <= rel * max(abs(w[-1]), 1e-300)] for w, V in eig]
        ranks = tuple(U.shape[1] for U in Us)  # (the same leading eigenvectors: the same guess)
        if not any(ranks) or ranks in seen:
            continue
        seen.add(ranks)
        cols, tris = [], []
        for U, G in zip(Us, P.structure.quadratic(Us), strict=True):  # G = U' F_k U, (N, r, r)
            iu, ju = np.triu_indices(U.shape[1])
            cols.append(G[:, iu, ju] * np.where(iu == ju, 1.0, 2.0))
            tris.append((iu, ju))
        w_vec = np.linalg.lstsq(np.hstack(cols), P.c, rcond=None)[0]
        Z, o = [], 0
        for U, t in zip(Us, tris, strict=True):
            r = U.shape[1]
            W = np.zeros((r, r))
            W[t] = w_vec[o : o + len(t[0])]
            o += len(t[0])
            W = W + np.triu(W, 1).T
            lam, V = np.linalg.eigh(W)
            Z.append(U @ ((V * np.maximum(lam, 0)) @ V.T) @ U.T)
        if np.linalg.norm(P.c - P.At(Z)) <= NO_GUESS * (1 + np.linalg.norm(P.c)):
            out.append(Z)
    return out


def _dual_bound(
    Z: list[np.ndarray], P: Any, S_ref: list[np.ndarray], weighted: Any = None
) -> tuple[float, float, list[np.ndarray]]:
    """A lower bound on the optimum from a dual guess ``Z``: (bound, relative residual, corrected guess).

    ``Z`` is first made exactly dual feasible by the least-norm correction
    ``Z' = Z + sum_k y_k F_k`` with ``(B0 B0') y = c - A*(Z)`` (``B0 B0' = R0' R0``), so that
    ``A*(Z') = c``.  Then for every feasible x, with ``S = F(x) >= 0``:
    ``c'x = <S, Z'> - <F0, Z'> >= -<F0, Z'> - <S, Z'_->`` with ``Z'_-`` the negative part of
    ``Z'``.  ``<S*, Z'_->`` at the optimum is estimated by its value at ``S_ref`` (the best
    primal point); ``Z'_-`` is small and lives where ``S_ref`` is nearly singular, so this
    estimate is what limits the bound (it is exact when ``Z' >= 0``).

    With ``weighted`` (:func:`_weighted_correction`) most of the residual is first removed by
    a correction weighted by ``S_ref``, which keeps ``Z'_-`` in the near-null space of ``S_ref``
    (measured: on Table 2's [1.32, 1.59] the gap at the solution goes from 1e-4 to 5.5e-8, and
    every bound stays below the SDPA-GMP optimum, tests/test_solvers.py).
    """
    rd = P.c - P.At(Z)
    if weighted is not None:  # first the S-weighted correction: it lands where S is small
        Z = [z + dz for z, dz in zip(Z, weighted(rd), strict=True)]
    if not all(np.all(np.isfinite(m)) for m in (*Z, *S_ref)):  # (a point run off to infinity)
        return -np.inf, np.inf, Z
    y = _gram_solve(P.R0, P.c - P.At(Z))
    Zc = [z + ay for z, ay in zip(Z, P.A(y), strict=True)]
    neg = 0.0
    for z, s in zip(Zc, S_ref, strict=True):
        lam, V = np.linalg.eigh(_sym(z))
        if lam[0] < 0:
            Vn = V[:, lam < 0]
            neg += float(np.sum(-lam[lam < 0] * np.einsum("ij,ik,kj->j", Vn, s, Vn)))  # <S, Z'_->
    lower = -float(sum(np.sum(f0 * z) for f0, z in zip(P.F0, Zc, strict=True))) - neg
    return lower, float(np.linalg.norm(rd) / (1 + np.linalg.norm(P.c))), Zc


def _weighted_correction(S_ref: list[np.ndarray], structure: Structure, delta: float = 1e-10) -> Any:
    """``rd -> dZ`` with ``A*(dZ) = rd`` and dZ of least ``||W^1/2 dZ W^1/2||``, ``W = S_ref + delta I``.

    ``dZ = W^-1 (sum_k y_k F_k) W^-1`` with ``M y = rd``, ``M_ij = tr(F_i W^-1 F_j W^-1)``: the
    Schur complement of the scaling ``R^-1 = W^-1/2``, at the best primal point.
    """
    Wih, Winv = [], []
    for s in S_ref:
        w, V = np.linalg.eigh(_sym(s))
        w = np.maximum(w, 0.0) + delta * max(abs(w[-1]), 1e-300)
        Wih.append((V / np.sqrt(w)) @ V.T)
        Winv.append((V / w) @ V.T)
    solve = _schur_solver(structure.schur(Wih, lower=True))  # (it scales M in place: no copy of 156 MB)
    if solve is None:  # singular at the optimum: the least-squares solution, from M formed again
        solve = _eigen_solver(structure.schur(Wih, lower=True))

    def correct(rd: np.ndarray) -> list[np.ndarray]:
        y = solve(rd)
        return [W @ ay @ W for W, ay in zip(Winv, structure.A(y), strict=True)]

    return correct
