"""The linear algebra of :mod:`delaysyn.ipm`: the Schur complement's solvers and small helpers.

The Newton direction of an iteration solves ``M dx = r`` with the Schur complement ``M``: by
a Jacobi-scaled Cholesky factorisation, regularised where M is numerically singular
(:func:`_schur_solver`), or, where that is not accurate enough, through a QR factorisation
(or an SVD) of the dense ``B'`` (:func:`_dense_solver`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from delaysyn.ipm_krylov import SchurSolver
from delaysyn.sdp_structure import Structure


def _sym(X: np.ndarray) -> np.ndarray:
    return (X + X.swapaxes(-1, -2)) * 0.5  # (the same bits as / 2)


#: The Gram matrix ``B0 B0'`` of this many unknowns or more is factored as a sparse matrix ...
GRAM_SPARSE_FROM = 1000
#: ... when at most this fraction of its lower triangle is nonzero (14% at n = 8 states).
GRAM_SPARSE_DENSITY = 0.3


def _gram_factor(M0: np.ndarray) -> Any:
    """The factor of the Gram matrix ``M0 = B0 B0'`` of the coefficients, for :func:`_gram_solve`.

    Only M0's lower triangle is read.  Upper triangular ``R0`` with ``R0' R0 = M0`` (Cholesky);
    for a large sparse M0 (few unknowns share entries with each other) its sparse LU
    factorisation without pivoting, in a fill-reducing symmetric order (SuperLU: at n = 8, 2837
    unknowns, 0.14 s with the conversion against 0.24 s, and a quarter of the solve), kept only
    when every pivot is positive (then M0 is positive definite, as for the Cholesky factor).

    Raises
    ------
    numpy.linalg.LinAlgError
        When M0 is not numerically positive definite.
    """
    N = M0.shape[0]
    if N >= GRAM_SPARSE_FROM:
        L = sp.tril(sp.csr_matrix(M0), format="csc")  # (M0 by rows: C order)
        if L.nnz <= GRAM_SPARSE_DENSITY * N * (N + 1) / 2:
            import scipy.sparse.linalg as spl  # (large problems only: 40 ms to import)

            S = (L + sp.tril(L, -1, format="csc").T).tocsc()
            try:
                lu = spl.splu(S, "MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
            except RuntimeError:  # (exactly singular)
                lu = None
            if lu is not None and np.array_equal(lu.perm_r, lu.perm_c) and np.all(lu.U.diagonal() > 0):
                return lu
    return sla.cholesky(M0, lower=True, check_finite=False).T  # (the backend checked the data)


def _gram_solve(R0: Any, r: np.ndarray) -> np.ndarray:
    """``M0^-1 r`` from the factor :func:`_gram_factor` gave.

    A triangular R0 (finite, from its Cholesky factorisation) is not scanned at each call (156 MB
    at N = 4416), and a non-finite r gives a non-finite answer.
    """
    if not isinstance(R0, np.ndarray):
        return R0.solve(np.asarray(r, dtype=float))
    y = sla.solve_triangular(R0, r, trans="T", check_finite=False)
    return sla.solve_triangular(R0, y, check_finite=False)


def _is_pd(S: np.ndarray) -> bool:
    """Whether S has a Cholesky factor (LAPACK's directly: a quarter of numpy's call at k = 2)."""
    return sla.lapack.dpotrf(S, lower=1, clean=0)[1] == 0


def _eigen_solver(M: np.ndarray) -> Any:
    """``r -> M^+ r`` with the eigenvalues below ``1e-13`` of the largest dropped (M's lower triangle)."""
    lam, V = np.linalg.eigh(M, UPLO="L")
    keep = lam > 1e-13 * lam[-1]
    V, lam = V[:, keep], lam[keep]
    return lambda r: V @ ((V.T @ r) / lam)


#: The regularisations of a numerically singular Schur complement (relative: unit diagonal).
DELTAS = (0.0, 1e-14, 1e-12, 1e-10, 1e-8, 1e-6)


def _jacobi(M: np.ndarray) -> np.ndarray:
    """Scale M in place to a unit diagonal, ``M <- S M S``; the scaling ``s = diag(S)``."""
    diag = np.diag(M).copy()
    s = 1 / np.sqrt(np.where(diag > 0, diag, max(float(diag.max()), 1e-300)))
    M *= s[:, None]
    M *= s[None, :]
    return s


def _schur_solver(
    M: np.ndarray, regularised: list[float] | None = None, scaled: np.ndarray | None = None
) -> Any:
    """``r -> M^-1 r`` by a Cholesky factorisation of the Schur complement M (Jacobi-scaled).

    Where M is numerically singular (a degenerate optimum), of ``M + delta I`` with the least
    ``delta`` of :data:`DELTAS` that works; the caller's refinement against the exact operators
    corrects the step, and checks it.  ``regularised`` holds the delta that worked last: the
    search starts there (M only grows more singular towards the optimum) and it is updated.
    None when even the largest fails.  M is scaled in place (unless ``scaled``, the scaling
    :func:`_jacobi` gave it already) and only its lower triangle is read.
    """
    s = _jacobi(M) if scaled is None else scaled
    start = regularised[0] if regularised else 0.0
    base = M.diagonal().copy()
    work = np.empty_like(M)
    for delta in (d for d in DELTAS if d >= start):
        np.copyto(work, M)
        work[np.diag_indices_from(work)] = base + delta
        # scipy's LAPACK on the Fortran view (M' = M: its upper triangle is M's lower one), in
        # place: numpy's Cholesky copies M in and out, which doubles its cost at N = 2837
        U, info = sla.lapack.dpotrf(work.T, lower=0, clean=0, overwrite_a=1)
        if info == 0:
            break
    else:
        return None
    if regularised is not None:
        regularised[:] = [delta]

    def solve(r: np.ndarray) -> np.ndarray:
        y, _ = sla.lapack.dpotrs(U, s * r, lower=0)
        return s * y

    return solve


def _single_solver(M: np.ndarray, s: np.ndarray) -> Any:
    """``r -> M^-1 r`` from a single-precision Cholesky factor of ``M = S^-1 M~ S^-1``, or None.

    ``M~`` (the argument ``M``) is the Jacobi-scaled Schur complement (:func:`_jacobi` gave
    ``s``), of which only the lower triangle is read.  Its factor costs about two thirds of the
    double-precision one (LAPACK ``spotrf``, measured at N = 2837); each solve is accurate to
    about ``cond(M~) 6e-8``, which the caller's refinement against the exact operators in
    double precision corrects while ``cond(M~)`` is moderate, and checks.  None when the
    factorisation breaks down (M~ too ill-conditioned for single precision).
    """
    U, info = sla.lapack.spotrf(M.astype(np.float32).T, lower=0, clean=0, overwrite_a=1)
    if info != 0:
        return None

    def solve(r: np.ndarray) -> np.ndarray:
        y, _ = sla.lapack.spotrs(U, (s * r).astype(np.float32), lower=0)
        return s * y.astype(float)

    return solve


def _dense_solver(structure: Structure, Rinv: list[np.ndarray]) -> SchurSolver:
    """``(Y, v) -> M^-1 (B svec(Y) - v)`` and ``r -> M^-1 r``, ``M = B B'``, ``B_k = svec(R^-1 F_k R^-T)``.

    QR of ``B'`` (cond(B) instead of cond(B)^2), and where even that is singular the SVD of
    ``B'`` with the directions below ``1e-13 sigma_max`` dropped (the minimum-norm step): the
    accurate and expensive way, for the iterations where M is too ill-conditioned.
    """
    tri = [np.triu_indices(ri.shape[0]) for ri in Rinv]
    w = [np.where(iu == ju, 1.0, np.sqrt(2.0)) for iu, ju in tri]
    cols = [
        Ft[:, iu, ju] * wb for Ft, (iu, ju), wb in zip(structure.congruences(Rinv), tri, w, strict=True)
    ]
    Bt = np.hstack(cols)

    def svec(Y: list[np.ndarray]) -> np.ndarray:
        return np.concatenate([y[iu, ju] * wb for y, (iu, ju), wb in zip(Y, tri, w, strict=True)])

    N, m = Bt.shape
    # B' = Q R by Householder reflectors, Q never formed (LAPACK geqrf, ormqr: half of a QR
    # that forms Q); Bt' is Fortran-ordered, so it is factored in place, in LAPACK's blocks
    lwork = int(sla.lapack.dgeqrf_lwork(m, N)[0])
    qr, tau, _, _ = sla.lapack.dgeqrf(Bt.T, lwork=lwork, overwrite_a=True)
    R = np.triu(qr[:N])
    dR = np.abs(np.diag(R))
    if m >= N and np.min(dR) > 1e-12 * np.max(dR):

        def solve_qr(Y: list[np.ndarray], v: np.ndarray) -> np.ndarray:
            # R'R dx = R'Q' r - v  ->  dx = R^-1 (Q' r - R^-T v)
            qt, _, _ = sla.lapack.dormqr("L", "T", qr, tau, svec(Y)[:, None], lwork=64)
            return sla.solve_triangular(R, qt[:N, 0] - sla.solve_triangular(R, v, trans="T"))

        return SchurSolver(solve_qr, lambda r: _gram_solve(R, r))
    U, sv, Vt = np.linalg.svd(np.hstack(cols).T, full_matrices=False)  # (Bt was factored in place)
    keep = sv > 1e-13 * sv[0]
    U, sv, Vt = U[:, keep], sv[keep], Vt[keep]

    def solve_svd(Y: list[np.ndarray], v: np.ndarray) -> np.ndarray:
        # B' = U s V'  ->  M = V s^2 V',  B r = V s U' r
        return Vt.T @ ((U.T @ svec(Y)) / sv - (Vt @ v) / sv**2)

    return SchurSolver(solve_svd, lambda r: Vt.T @ ((Vt @ r) / sv**2))
