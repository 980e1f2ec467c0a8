"""The structure of LMI data: sparse coefficients, Kronecker groups and the Schur complement.

The interior-point method of :mod:`delaysyn.ipm` solves ``F_b0 + sum_k x_k F_bk >= 0``.  Its
cost is the Schur complement ``M_ij = sum_b tr(F_bi W_b F_bj W_b)`` of every iteration
(``W_b = R_b^-T R_b^-1``, the Nesterov-Todd scaling).  Formed densely, as
``M = B B'`` with ``B_k = svec(R^-1 F_k R^-T)``, it costs ``N^2 k(k+1)/2`` per block plus the
congruences ``N k^3``; at n = 6 states (1606 unknowns, a 129 x 129 LMI) that is most of a
4-minute run.  Two facts of the data make it cheap:

* the ``F_bk`` are sparse (2.5% nonzeros in Theorem 1's (35)): the products ``sum_k x_k F_k``
  and ``(<F_k, Z>)_k`` are sparse matrix-vector products;
* most unknowns (92% at n = 6) are the entries of one symmetric matrix variable ``X`` that
  enters a block as ``G' (Psi kron X) G`` with a small signature ``Psi`` (``sym(H' P D)`` in
  (35): ``Psi = [[0, 1], [1, 0]]``, the rows h_a and d_a of G per row of P; ``P`` itself in
  (33): ``Psi = 1``).
  Then its part of M comes from the small Gram matrix ``K = G W G'`` (size 2p for p x p X) by
  one product with inner dimension ``q^2``, instead of from the big congruences: the
  technique of the KYP-lemma SDP solvers (Vandenberghe, Balakrishnan, Wallin, Hansson and
  Roh, "Interior-point algorithms for semidefinite programming problems derived from the
  KYP lemma", 2005).

Nothing here is trusted: ``G`` and ``Psi`` are found numerically from the data
(:func:`kron_group`) and kept only when they rebuild random combinations of the group's
coefficients to ``1e-12`` of their largest entry; the Schur complement only steers the Newton
step (each step is refined against the exact sparse operators), and the method's answer is
re-checked from the data by :mod:`delaysyn.certificate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

#: A group's factors must rebuild its coefficients to this, relative to their largest entry.
REBUILD_TOL = 1e-12
#: Smallest side of a symmetric variable worth a Kronecker group.
MIN_GROUP_SIDE = 4
#: Random combinations of a group's coefficients it must rebuild.
REBUILD_SAMPLES = 4
#: Groups up to this side form their part of M from the whole p^4 tensor (2.6 MB at 24).
WHOLE_TENSOR_SIDE = 24
#: Blocks up to this size are congruenced densely (no per-coefficient loop).
SMALL_BLOCK = 32
#: Blocks with at most this many unknowns outside the group form their products one at a time.
FEW_UNKNOWNS = 32
#: ``At`` sums the upper triangles from this many nonzeros of the coefficients (n = 4 states has 0.5M;
#: below, the gathers cost about what the halved product saves: 0.067 against 0.079 ms at n = 2).
TRIANGLES_FROM = 500_000
#: Entries of the coefficients symmetrised at a time when they are stored (8 MB of doubles).
SYMMETRIC_CHUNK = 1 << 20


@dataclass
class KronGroup:
    """The unknowns ``lo .. lo + p(p+1)/2 - 1``: the upper triangle of a symmetric p x p ``X``.

    In one block, unknown j (entry ``(a_j, b_j)``) has the coefficient
    ``c_j G' (Psi kron (E_ab + E_ba)) G``, ``c_j = 1/2`` on the diagonal, else 1; the rows of
    ``G`` are ordered ``(a, s)``, ``a < p``, ``s < q``.
    """

    lo: int
    p: int
    psi: np.ndarray  # (q, q) the signature: +-1, or [[0, 1], [1, 0]]
    G: np.ndarray  # (p * q, k)
    weight: np.ndarray  # (p(p+1)/2,) c_j, times the IPM's column scaling once scaled
    _panels: list = field(default_factory=list, repr=False)
    _whole: tuple = field(default=(), repr=False)
    _triu: tuple = field(default=(), repr=False)

    @property
    def count(self) -> int:
        return self.p * (self.p + 1) // 2

    @property
    def q(self) -> int:
        return self.psi.shape[0]

    def triu(self) -> tuple[np.ndarray, np.ndarray]:
        """``(a_j, b_j)`` of the unknowns, ``np.triu_indices(p)`` (made once)."""
        if not self._triu:
            self._triu = np.triu_indices(self.p)
        return self._triu

    def panels(self) -> list[tuple[int, int, int, np.ndarray, np.ndarray]]:
        """Per row a of X: ``(a, first, end, idx1, idx2)`` for :func:`_gather` (made once).

        The unknowns ``(a, b)``, ``b >= a``, are ``first .. end - 1``; the columns ``(c, d)`` with
        ``c <= a`` are ``0 .. end - 1`` (the lower triangle of M and a corner of the upper); the
        indices pick them out of the panels' products, ``c p + d`` and ``d (a + 1) + c``.
        """
        if not self._panels:
            p = self.p
            ia, ib = self.triu()
            ends = np.cumsum(np.arange(p, 0, -1))
            for a in range(p):
                end = int(ends[a])
                first = end - (p - a)
                c, d = ia[:end], ib[:end]
                self._panels.append((a, first, end, c * p + d, d * (a + 1) + c))
        return self._panels

    def whole(self) -> tuple[np.ndarray, np.ndarray]:
        """The offsets of ``T4[a,b,c,d]``, ``T4[b,a,c,d]`` in ``T = K4 Kt'`` for all (a,b), (c,d) (once)."""
        if not self._whole:
            p = self.p
            ia, ib = self.triu()
            cols = ia * p * p + ib  # (c, d)
            self._whole = (
                (ib * p**3 + ia * p)[:, None] + cols[None, :],
                (ia * p**3 + ib * p)[:, None] + cols[None, :],
            )
        return self._whole


@dataclass
class Block:
    """One block's coefficients: all of them sparse, and the split used by the Schur complement."""

    k: int
    sparse: sp.csr_matrix  # (N, k*k): row j is vec(F_bj)
    group: KronGroup | None  # the Kronecker group in this block, if one was found
    dense: np.ndarray  # the other unknowns with a nonzero coefficient in this block
    touched: list[np.ndarray]  # the rows each of them touches
    _derived: dict = field(default_factory=dict, repr=False)  # the matrices made from ``sparse`` (once)
    _stack: np.ndarray | None = field(default=None, repr=False)  # sparse as a dense stack, once made
    _pieces: list | None = field(default=None, repr=False)  # (T, F_j[T, T]) per unknown of ``dense``
    _batches: list | None = field(default=None, repr=False)  # the pieces stacked by the size of T
    _work: np.ndarray | None = field(default=None, repr=False)  # (Block.work)

    def refresh(self) -> None:
        """Forget the matrices made from :attr:`sparse` (after it changed): they are made again when used."""
        self._derived = {}
        self._stack = None
        self._pieces = None
        self._batches = None

    def _derive(self) -> dict:
        """The matrices of :attr:`dense`'s coefficients (made once, when first used: per-call set-up is
        not free, and the IPM scales the coefficients before it uses them)."""
        if not self._derived:
            rows = self.sparse[self.dense].tocsr()
            used = np.unique(rows.indices)
            S = rows[:, used].tocsr()
            self._derived = {
                "used": used,
                "sparse_dense": S,
                "rows_dense": sp.csr_matrix(
                    (S.data, used[S.indices], S.indptr), shape=rows.shape
                ),  # S's order
                "Fd": rows.toarray().reshape(-1, self.k, self.k),
                "dense_ix": np.ix_(self.dense, self.dense),
            }
        return self._derived

    @property
    def Fd(self) -> np.ndarray:
        """``(len(dense), k, k)``: the coefficients of :attr:`dense`."""
        return self._derive()["Fd"]

    @property
    def used(self) -> np.ndarray:
        """The entries (columns of ``sparse``) where any of :attr:`dense` is nonzero."""
        return self._derive()["used"]

    @property
    def sparse_dense(self) -> sp.csr_matrix:
        """The rows of :attr:`dense`, at the columns :attr:`used`."""
        return self._derive()["sparse_dense"]

    @property
    def rows_dense(self) -> sp.csr_matrix:
        """The same entries at their columns of :attr:`sparse`."""
        return self._derive()["rows_dense"]

    @property
    def dense_ix(self) -> tuple:
        """``np.ix_(dense, dense)``."""
        return self._derive()["dense_ix"]

    def pieces(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """``(T, F_j[T, T])`` for each unknown j of :attr:`dense`, T the rows it touches (made once)."""
        if self._pieces is None:
            self._pieces = [(T, fj[np.ix_(T, T)]) for T, fj in zip(self.touched, self.Fd, strict=True)]
        return self._pieces

    def batches(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The pieces of the unknowns that touch t rows, for each t: ``(j, T, F_j[T, T])`` stacked (once)."""
        if self._batches is None:
            sizes = np.array([len(T) for T in self.touched], dtype=int)
            self._batches = []
            for t in np.unique(sizes):
                j = np.flatnonzero(sizes == t)
                pieces = [self.pieces()[i] for i in j]
                T = np.stack([T for T, _ in pieces]).reshape(j.size, t)
                self._batches.append((j, T, np.stack([f for _, f in pieces])))
        return self._batches

    def work(self, shape: tuple[int, ...]) -> np.ndarray:
        """A work array of ``shape`` (C order), kept between calls (a fresh one's pages cost to touch)."""
        size = math.prod(shape)
        if self._work is None or self._work.size < size:
            self._work = np.empty(size)
        return self._work[:size].reshape(shape)

    def stack(self) -> np.ndarray:
        """Every coefficient as a dense ``(N, k, k)`` stack (made once, for the IPM's dense fallback)."""
        if self._stack is None:
            self._stack = self.sparse.toarray().reshape(-1, self.k, self.k)
        return self._stack


def _signature_factors(Fdiag: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``(psi, Gh)`` with ``Fdiag[a] = Gh[a]' diag(psi) Gh[a]`` for every a, one signature for all.

    Each ``Fdiag[a]`` is decomposed on the rows it touches (121 of 195 at most at n = 8: a quarter
    of the eigenvalue problem of the whole block), those that touch as many in one stacked call;
    the rest of its eigenvalues are zero.
    """
    p, k, _ = Fdiag.shape
    touched = [np.flatnonzero(np.abs(f).max(0) + np.abs(f).max(1)) for f in Fdiag]
    sizes = np.array([T.size for T in touched])
    if np.any(sizes == 0):
        return None
    wq, Vq, q = np.zeros((p, 4)), np.zeros((p, k, 4)), None
    for t in np.unique(sizes):
        a = np.flatnonzero(sizes == t)
        T = np.stack([touched[i] for i in a])  # (na, t)
        w, V = np.linalg.eigh(Fdiag[a[:, None, None], T[:, :, None], T[:, None, :]])
        keep = np.abs(w) > 1e-12 * np.abs(w).max(1, keepdims=True)
        q = int(keep[0].sum()) if q is None else q
        if q == 0 or q > 4 or np.any(keep.sum(1) != q):
            return None
        key = np.where(keep, (w < 0).astype(int), 2)  # positives, then negatives, then the null space
        order = np.argsort(key, axis=1, kind="stable")[:, :q]
        wq[a, :q] = np.take_along_axis(w, order, 1)
        Vq[a[:, None], T, :q] = np.take_along_axis(V, order[:, None, :], 2)
    wq = wq[:, :q]
    psi = np.sign(wq[0])
    if np.any(np.sign(wq) != psi):
        return None
    Gh = np.sqrt(np.abs(wq))[:, :, None] * np.swapaxes(Vq[:, :, :q], 1, 2)  # (p, q, k)
    return psi, Gh


def _gauge(Fg: np.ndarray, psi: np.ndarray, Gh: np.ndarray, pos: np.ndarray) -> np.ndarray | None:
    """The rows ``G_a = T_a Gh_a`` that make the off-diagonal coefficients consistent (``T_0 = I``).

    ``F_(0,b) = G_0' Psi G_b + G_b' Psi G_0``; with ``Gamma = [Gh_0; Gh_b]`` of full row rank,
    ``Gamma^+' F_(0,b) Gamma^+ = [[0, Psi T_b], [T_b' Psi, 0]]``.
    """
    p, q, _ = Gh.shape
    if p == 1:
        return Gh
    Gam = np.concatenate([np.broadcast_to(Gh[0], (p - 1, *Gh[0].shape)), Gh[1:]], axis=1)  # (p-1, 2q, k)
    if np.linalg.matrix_rank(Gam, tol=1e-9 * np.abs(Gam).max()).min() < 2 * q:
        return None
    Gp = np.linalg.pinv(Gam)  # (p-1, k, 2q)
    F0b = Fg[pos[0, 1:]]
    Phi = np.swapaxes(Gp, 1, 2) @ F0b @ Gp
    T = psi[None, :, None] * Phi[:, :q, q:]
    return np.concatenate([Gh[:1], T @ Gh[1:]], axis=0)


def _without_cancellation(psi: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The signature as a matrix; ``diag(1, -1)`` turned into ``[[0, 1], [1, 0]]`` (rows h, d).

    ``(h + d)(h + d)' - (h - d)(h - d)' = 2 (h d' + d h')``: with the rows ``h_a``, ``d_a`` of
    ``sym(H' P D)`` themselves, the Schur complement is a sum of products of inner products
    ``h.h``, ``h.d``, ``d.d`` without cancellation between terms, so its rounding is relative
    to the coefficients' own size, as for the dense ``B B'``.  The two rows are balanced to
    one norm (``(s h, d / s)`` has the same ``h d'``).
    """
    if psi.size == 2 and psi[0] != psi[1]:
        O = np.array([[1.0, 1.0], [1.0, -1.0]]) / np.sqrt(2.0)
        GJ = O @ G  # (p, 2, k): rows h_a, d_a up to a common scale
        s = np.sqrt(np.linalg.norm(GJ[:, 1]) / max(np.linalg.norm(GJ[:, 0]), 1e-300))
        GJ[:, 0] *= s
        GJ[:, 1] /= s
        return np.array([[0.0, 1.0], [1.0, 0.0]]), GJ
    return np.diag(psi), G


def _rebuilds(
    Fg: np.ndarray | sp.csr_matrix, G: np.ndarray, psi: np.ndarray, ia: np.ndarray, ib: np.ndarray
) -> bool:
    """Whether ``G' (Psi kron X) G = sum_j x_j Fg[j]`` (``X = sum_j x_j c_j (E_ab + E_ba)``).

    Checked on random combinations x (Gaussian, seeded): a coefficient that does not fit moves
    every combination, so the check costs one pass over the data instead of one per coefficient.
    ``Fg`` is the coefficients ``(count, k, k)``, or their rows ``vec(Fg[j])`` as a sparse matrix.
    """
    p, q = ia.max() + 1, psi.shape[0]
    Gq = G.reshape(p, q, -1)
    k = Gq.shape[2]
    x = np.random.default_rng(0).standard_normal((REBUILD_SAMPLES, Fg.shape[0]))
    if sp.issparse(Fg):
        combined = (Fg.T @ x.T).T  # (samples, k*k)
        top = float(np.abs(Fg.data).max()) if Fg.nnz else 0.0
    else:
        flat = Fg.reshape(Fg.shape[0], -1)
        combined = x @ flat
        top = max(float(flat.max()), -float(flat.min()))
    tol = REBUILD_TOL * top * np.abs(x).sum(1)
    Gp = np.einsum("st,btj->bsj", psi, Gq).reshape(p, q * k)
    for i in range(REBUILD_SAMPLES):
        X = np.zeros((p, p))
        X[ia, ib] = x[i] * np.where(ia == ib, 0.5, 1.0)
        X = X + X.T
        rebuilt = Gq.reshape(p * q, k).T @ (X @ Gp).reshape(p * q, k)
        if np.abs(rebuilt.ravel() - combined[i]).max() > tol[i]:
            return False
    return True


def kron_group(F: np.ndarray, lo: int, p: int, rows: sp.csr_matrix | None = None) -> KronGroup | None:
    """The Kronecker form of the symmetric p x p variable at unknowns ``lo ..`` in one block, if it has one.

    Parameters
    ----------
    F
        The block's coefficients, ``(N, k, k)``, symmetric slices.
    lo, p
        The variable's first unknown and side.
    rows
        ``vec`` of the symmetric parts of ``F``'s slices, ``(N, k*k)`` sparse (:func:`_symmetric_rows`),
        if made: then the presence of the variable and the rebuild are checked on them (no pass
        over the dense ``F``).

    Returns
    -------
    KronGroup or None
        None when the variable is absent from the block or its coefficients are not of the form
        ``G' (Psi kron X) G`` (:func:`_rebuilds`).
    """
    ia, ib = np.triu_indices(p)
    Fg = F[lo : lo + ia.size]
    rows_g = None if rows is None else rows[lo : lo + ia.size]
    if not (np.any(Fg) if rows_g is None else rows_g.nnz):
        return None
    pos = np.full((p, p), -1)
    pos[ia, ib] = np.arange(ia.size)
    factors = _signature_factors(Fg[pos[np.arange(p), np.arange(p)]])
    if factors is None:
        return None
    psi, Gh = factors
    G = _gauge(Fg, psi, Gh, pos)
    if G is None:
        return None
    psi, G = _without_cancellation(psi, G)
    G = G.reshape(p * psi.shape[0], -1)
    if not _rebuilds(Fg if rows_g is None else rows_g, G, psi, ia, ib):
        return None
    return KronGroup(lo=lo, p=p, psi=psi, G=G, weight=np.where(ia == ib, 0.5, 1.0))


class Structure:
    """The coefficients of every block, stored for the products and the Schur complement.

    Parameters
    ----------
    F
        Per block, the coefficients ``(N, k_b, k_b)``; their symmetric parts are stored.
    N
        The number of unknowns.
    groups
        ``(lo, p)`` of the symmetric p x p variables whose unknowns are ``lo .. lo + p(p+1)/2 - 1``;
        each is tried as a :class:`KronGroup` in every block.
    """

    def __init__(self, F: list[np.ndarray], N: int, groups: list[tuple[int, int]] = ()) -> None:
        self.N = N
        self.blocks = [self._block(f, groups) for f in F]
        self._joined: tuple = ()

    @property
    def joined(self) -> sp.csr_matrix:
        """``(N, sum_b k_b^2)``: row k the ``vec(F_bk)`` side by side (made once, for ``At``)."""
        return self._join()[0]

    @property
    def joined_t(self) -> sp.csr_matrix:
        """``(sum_b k_b (k_b + 1) / 2, N)``: the upper triangles of the ``F_bk``, in CSR order (for ``A``)."""
        return self._join()[1]

    def _join(self) -> tuple:
        """:attr:`joined`, :attr:`joined_t` and the places of every block's entries in the triangles.

        The coefficients are symmetric: ``A(x)`` is formed on the upper triangles and copied to the
        lower ones (the same sums, in the same order: half the nonzeros of the sparse product).
        With :data:`TRIANGLES_FROM` nonzeros or more, so is ``At``: ``<F_k, Z> = sum_(i <= j)
        F_k,ij (Z_ij + Z_ji)`` (``Z_ii`` once).
        """
        if not self._joined:
            parts, full, upper_at, lower_at, diag = [], [], [], [], []
            o_full = o_up = 0
            for b in self.blocks:
                k = b.k
                iu, ju = np.triu_indices(k)
                tri = np.zeros((k, k), dtype=np.intp)
                tri[iu, ju] = np.arange(iu.size)
                tri[ju, iu] = tri[iu, ju]  # entry (i, j) of the block -> its place in the triangle
                parts.append(_upper_rows(b.sparse, tri))
                full.append(o_up + tri.ravel())
                upper_at.append(o_full + iu * k + ju)
                lower_at.append(o_full + ju * k + iu)
                diag.append(o_up + np.flatnonzero(iu == ju))
                o_full, o_up = o_full + k * k, o_up + iu.size
            joined = sp.hstack([b.sparse for b in self.blocks], format="csr")
            upper = sp.hstack(parts, format="csr")
            halves = None
            if joined.nnz >= TRIANGLES_FROM:
                halves = (upper, *(np.concatenate(v).astype(np.intp) for v in (upper_at, lower_at, diag)))
            self._joined = (joined, upper.T.tocsr(), np.concatenate(full), halves)
            sizes = [b.k * b.k for b in self.blocks]
            self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        return self._joined

    def rescale(self, d: np.ndarray) -> None:
        """Store ``d_k F_k`` instead of ``F_k`` (the IPM's column scaling)."""
        for b in self.blocks:
            b.sparse = sp.csr_matrix(sp.diags(d) @ b.sparse)  # (its order of the entries: At's sums)
            b.refresh()
            if b.group is not None:
                b.group.weight = b.group.weight * d[b.group.lo : b.group.lo + b.group.count]
        self._joined = ()

    def _block(self, f: np.ndarray, groups: list[tuple[int, int]]) -> Block:
        k = f.shape[1]
        scaled = _symmetric_rows(f)
        touched = np.diff(scaled.indptr) > 0
        tried = (kron_group(f, lo, p, scaled) for lo, p in groups if p >= MIN_GROUP_SIDE)
        group = next((g for g in tried if g is not None), None)  # one group per block: the first that fits
        if group is not None:
            touched[group.lo : group.lo + group.count] = False
        dense = np.nonzero(touched)[0]
        rows = scaled[dense]  # their symmetric parts, from the sparse rows: no pass over the dense f
        cols = np.split(rows.indices % k, rows.indptr[1:-1])  # (symmetric: the rows an unknown touches)
        touched_rows = [np.unique(c) for c in cols]
        return Block(k=k, sparse=scaled, group=group, dense=dense, touched=touched_rows)

    def dense_cost(self) -> float:
        """``N^2 m``, ``m = sum_b k_b (k_b + 1) / 2``: the flops of a QR of the dense ``B'``."""
        return float(self.N) ** 2 * sum(b.k * (b.k + 1) / 2 for b in self.blocks)

    # -- the linear maps ---------------------------------------------------------------------
    def A(self, x: np.ndarray) -> list[np.ndarray]:
        """``sum_k x_k F_bk`` for every block b."""
        _, joined_t, full, _ = self._join()
        v = _matvec(joined_t, x)[full]
        o = self.offsets
        return [v[o[i] : o[i + 1]].reshape(b.k, b.k) for i, b in enumerate(self.blocks)]

    def At(self, Z: list[np.ndarray]) -> np.ndarray:
        """The adjoint: ``(sum_b <F_bk, Z_b>)_k``."""
        joined, _, _, halves = self._join()
        z = np.concatenate([z.ravel() for z in Z])
        if halves is None:
            return _matvec(joined, z)
        upper, upper_at, lower_at, diag = halves
        zu = np.take(z, upper_at)
        zu += np.take(z, lower_at)
        zu[diag] *= 0.5  # ((Z_ii + Z_ii) / 2: exact)
        return _matvec(upper, zu)

    def quadratic(self, U: list[np.ndarray]) -> list[np.ndarray]:
        """``U_b' F_bk U_b`` for every unknown k and block b, as ``(N, r_b, r_b)`` stacks."""
        out = []
        for b, u in zip(self.blocks, U, strict=True):
            r = u.shape[1]
            Q = np.zeros((self.N, r, r))
            if r:
                Q[b.dense] = np.swapaxes(u, 0, 1) @ b.Fd @ u
                g = b.group
                if g is not None:
                    Gu = (g.G @ u).reshape(g.p, g.q, r)
                    ia, ib = g.triu()
                    half = np.swapaxes(Gu[ia], 1, 2) @ (g.psi @ Gu[ib])
                    Q[g.lo : g.lo + g.count] = (half + np.swapaxes(half, 1, 2)) * g.weight[:, None, None]
            out.append(Q)
        return out

    def congruences(self, Rinv: list[np.ndarray]) -> list[np.ndarray]:
        """``R_b^-1 F_bk R_b^-T`` for every unknown k, per block ``(N, k_b, k_b)`` (the dense fallback's B).

        A group's coefficients come from its factors, ``c_j (V_a' Psi V_b + V_b' Psi V_a)`` with
        ``V = G R^-T`` (``p k^2 q^2`` flops for all of them, against ``2 p^2 k^3`` for the
        congruences); the other unknowns' by two products each.
        """
        out = []
        for b, ri in zip(self.blocks, Rinv, strict=True):
            g = b.group
            if g is None:
                out.append(_congruence(ri, b.stack()))
                continue
            C = np.zeros((self.N, b.k, b.k))
            C[b.dense] = _congruence(ri, b.Fd)
            V = (g.G @ ri.T).reshape(g.p, g.q, b.k)
            PV = np.einsum("st,btj->bsj", g.psi, V)
            ia, ib = g.triu()
            Xab = np.swapaxes(V, 1, 2)[ia] @ PV[ib]  # (count, k, k): V_a' Psi V_b
            Cg = C[g.lo : g.lo + g.count]
            np.add(Xab, np.swapaxes(Xab, 1, 2), out=Cg)
            Cg *= g.weight[:, None, None]
            out.append(C)
        return out

    # -- the Schur complement ----------------------------------------------------------------
    def schur(self, Rinv: list[np.ndarray], lower: bool = False) -> np.ndarray:
        """``M_ij = sum_b <R_b^-1 F_bi R_b^-T, R_b^-1 F_bj R_b^-T> = sum_b tr(F_bi W_b F_bj W_b)``.

        ``W_b = R_b^-T R_b^-1``; the coefficients are the scaled ones.  A group's part of every
        block is summed in the small factors first and gathered into M once (:func:`_gather`).
        With ``lower`` only the lower triangle of M is formed (the factorisations read no
        more); the strict upper triangle then holds some of its entries and zeros elsewhere.
        """
        M = np.zeros((self.N, self.N))
        factors: dict[int, list] = {}
        for b, ri in zip(self.blocks, Rinv, strict=True):
            W = ri.T @ ri
            g = b.group
            GW = None if g is None else g.G @ W
            Md, cross = _touched_products(b, W, GW)
            if b.dense.size:
                M[b.dense_ix] += Md
            if g is not None:
                factors.setdefault(g.lo, [g]).append(_gram_factors(g, GW @ g.G.T))
                if b.dense.size:
                    _add_cross(M, g, b.dense, cross)
        for g, *pairs in factors.values():
            _gather(M, g, pairs)
        if lower:
            return M
        L = np.tril(M)
        L += np.tril(L, -1).T  # symmetric to the last bit
        return L


def _matvec(A: sp.csr_matrix, x: np.ndarray) -> np.ndarray:
    """``A @ x`` by scipy's own CSR kernel, without the dispatch of ``@`` (two of them a solve)."""
    x = np.ascontiguousarray(x, dtype=float)
    if x.shape != (A.shape[1],):
        return A @ x
    out = np.zeros(A.shape[0])
    sp._sparsetools.csr_matvec(A.shape[0], A.shape[1], A.indptr, A.indices, A.data, x, out)
    return out


def _upper_rows(rows: sp.csr_matrix, tri: np.ndarray) -> sp.csr_matrix:
    """The entries ``(i, j)``, ``i <= j``, of the rows ``vec(F_j)`` (k x k), at their places ``tri[i, j]``.

    ``rows`` is in CSR order, so the kept entries are in the same order within each row.
    """
    k = tri.shape[0]
    keep = rows.indices // k <= rows.indices % k
    row = np.repeat(np.arange(rows.shape[0]), np.diff(rows.indptr))
    indptr = np.concatenate([[0], np.cumsum(np.bincount(row[keep], minlength=rows.shape[0]))])
    out = sp.csr_matrix(
        (rows.data[keep], tri.ravel()[rows.indices[keep]], indptr), shape=(rows.shape[0], k * (k + 1) // 2)
    )
    out.sort_indices()
    return out


def _symmetric_rows(f: np.ndarray) -> sp.csr_matrix:
    """Row j: ``vec((f_j + f_j') / 2)``, in CSR order (a few slices at a time: no copy of ``f``).

    A chunk of exactly symmetric slices is its own symmetric part: its nonzeros are found in one
    pass (and their mirror entries compared), without forming ``f_j + f_j'``.
    """
    N, k, _ = f.shape
    step = max(1, SYMMETRIC_CHUNK // (k * k))
    data, cols, counts = [np.zeros(0)], [np.zeros(0, int)], [np.zeros(0, int)]
    for lo in range(0, N, step):
        part = f[lo : lo + step]
        flat = part.reshape(part.shape[0], -1)
        nz = np.flatnonzero(flat != 0)  # row by row: the CSR order (nonzero of a bool array is faster)
        rows, c = np.divmod(nz, k * k)
        values = flat.ravel()[nz]
        mirror = rows * (k * k) + (c % k) * k + c // k
        if not np.array_equal(flat.ravel()[mirror], values):  # not symmetric: its symmetric part
            flat = (part + np.swapaxes(part, 1, 2)).reshape(part.shape[0], -1)  # twice that
            nz = np.flatnonzero(flat != 0)
            rows, c = np.divmod(nz, k * k)
            values = flat.ravel()[nz] * 0.5
        data.append(values)
        cols.append(c)
        counts.append(np.bincount(rows, minlength=part.shape[0]))
    indptr = np.concatenate([[0], np.cumsum(np.concatenate(counts))])
    return sp.csr_matrix((np.concatenate(data), np.concatenate(cols), indptr), shape=(N, k * k))


def _cross(g: KronGroup, Z: np.ndarray) -> np.ndarray:
    """``sum_st Z[j, a s, b t] psi_st`` at the unknowns (a, b) of the group, from ``Z`` ``(n, pq, pq)``."""
    ia, ib = g.triu()
    Z5 = Z.reshape(-1, g.p, g.q, g.p, g.q)
    out = 0.0
    for s, t in zip(*np.nonzero(g.psi), strict=True):
        out = out + g.psi[s, t] * Z5[:, ia, s, ib, t]
    return out


def _add_cross(M: np.ndarray, g: KronGroup, dense: np.ndarray, cross: np.ndarray) -> None:
    """Add the products of the group's unknowns with the block's others ``dense`` to M's lower triangle.

    ``cross`` is :func:`_cross` of ``(G W) F_j (G W)'`` for the unknowns j of ``dense``.  An
    unknown after the group adds a row, one before it a column (the mirror entries, in the
    upper triangle, are never read: writing them cost as much again, in strided columns).
    """
    C = 2 * g.weight[None, :] * cross  # (len(dense), count)
    sl = slice(g.lo, g.lo + g.count)
    after = dense > g.lo
    if after.all():
        M[dense, sl] += C
        return
    M[dense[after], sl] += C[after]
    M[sl, dense[~after]] += C[~after].T


def _congruence(Ri: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``Ri @ F[j] @ Ri.T`` for every slice j, as two large matrix products."""
    N, k, _ = F.shape
    T = (Ri @ F.transpose(1, 0, 2).reshape(k, N * k)).reshape(k, N, k).transpose(1, 0, 2)
    return (T.reshape(N * k, k) @ Ri.T).reshape(N, k, k)


def _touched_products(b: Block, W: np.ndarray, GW: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """``<F_i, W F_j W>`` for the unknowns i, j of :attr:`Block.dense`, ``(n, n)``, and :func:`_cross`
    of ``(G W) F_j (G W)'``, ``(n, count)`` (None without a group).

    The ``F_j`` are the block's unknowns outside its group.  Each touches few rows T:
    ``W F_j W = W[:, T] F_j[T, T] W[T, :]``, formed for all the unknowns that touch as many rows
    at once (:meth:`Block.batches`: one stacked product instead of one per unknown), in a work
    array kept by the block; row j of the result is the sparse product of the coefficients with
    ``vec(W F_j W)`` where it lies, so that no ``(n, used)`` matrix is gathered and transposed
    (at n = 10, 321 x 24801: a copy of 64 MB per Schur complement).  The sums are those of
    ``S Y'``, ``S`` the coefficients at their entries, ``Y_j = vec(W F_j W)`` there, to the bit,
    which is how up to :data:`FEW_UNKNOWNS` of them (one product each) are summed.
    """
    Fd, g = b.Fd, b.group
    n, k, _ = Fd.shape
    if k <= SMALL_BLOCK or n == 0:
        Y = (W @ Fd @ W).reshape(n, k * k)[:, b.used]
        return b.sparse_dense @ Y.T, (_cross(g, GW @ Fd @ GW.T) if GW is not None else None)
    if n <= FEW_UNKNOWNS:  # (one product each costs less than the batches' indexing)
        used = b.used
        Y = np.empty((n, used.size))
        Z = np.empty((n, *((GW.shape[0],) * 2))) if GW is not None else None
        for j, (T, f) in enumerate(b.pieces()):
            WT = W[:, T]
            Y[j] = (WT @ f @ WT.T).ravel()[used]
            if GW is not None:
                GT = GW[:, T]
                Z[j] = GT @ f @ GT.T
        if GW is None:
            return b.sparse_dense @ Y.T, None
        pairs = _pairs(g)
        Z5 = Z.reshape(n, g.p, g.q, g.p, g.q)
        return b.sparse_dense @ Y.T, _pair_cross(g, pairs, [Z5[:, :, s, :, u] for s, u in pairs])
    R = np.zeros((n, n))  # R[j, i] = <F_i, W F_j W>
    rows = b.rows_dense
    cross = np.empty((n, g.count)) if GW is not None else None
    for j, T, f in b.batches():
        WT = np.ascontiguousarray(np.swapaxes(W[:, T], 0, 1))  # (count, k, t): W[:, T_j]
        WFW = np.matmul(WT @ f, np.swapaxes(WT, 1, 2), out=b.work((j.size, k, k))).reshape(j.size, -1)
        for i, v in zip(j, WFW, strict=True):
            _csr_matvec(rows, v, R[i])
        if GW is not None:
            cross[j] = _stacked_cross(g, GW, T, f, b)
    return R.T, cross


def _csr_matvec(A: sp.csr_matrix, x: np.ndarray, out: np.ndarray) -> None:
    """``out = A @ x`` by scipy's CSR kernel, ``x`` and ``out`` contiguous (out zero on entry)."""
    sp._sparsetools.csr_matvec(A.shape[0], A.shape[1], A.indptr, A.indices, A.data, x, out)


def _pairs(g: KronGroup) -> list[tuple[int, int]]:
    """The rows ``(s, u)``, ``s <= u``, of G with ``psi_su != 0``."""
    return [(int(s), int(u)) for s, u in zip(*np.nonzero(np.triu(g.psi)), strict=True)]


def _pair_cross(g: KronGroup, pairs: list[tuple[int, int]], Zs: list[np.ndarray]) -> np.ndarray:
    """:func:`_cross` from the products ``Z_su = (G_s W)_T F_j (G_u W)_T'`` of the :func:`_pairs` alone.

    ``Z_us = Z_su'`` (F_j symmetric): for ``[[0, 1], [1, 0]]`` the p x p product of the rows h
    with the rows d, a quarter of the whole ``(G W) F_j (G W)'``.
    """
    ia, ib = g.triu()
    out = np.zeros((Zs[0].shape[0] if Zs else 0, ia.size))
    for Z, (s, u) in zip(Zs, pairs, strict=True):
        out += g.psi[s, u] * Z[:, ia, ib]
        if s != u:
            out += g.psi[u, s] * Z[:, ib, ia]
    return out


def _stacked_cross(g: KronGroup, GW: np.ndarray, T: np.ndarray, f: np.ndarray, b: Block) -> np.ndarray:
    """:func:`_pair_cross` of a stack of unknowns j that touch as many rows, ``(n, count)``."""
    n, t = T.shape
    p, q = g.p, g.q
    ia, ib = g.triu()
    rows = GW.reshape(p, q, -1)
    side = [np.ascontiguousarray(np.swapaxes(rows[:, s][:, T], 0, 1)) for s in range(q)]  # (n, p, t)
    out = np.zeros((n, ia.size))
    for s, u in _pairs(g):
        Z = np.matmul(side[s] @ f, np.swapaxes(side[u], 1, 2), out=b.work((n, p, p)))
        out += g.psi[s, u] * Z[:, ia, ib]
        if s != u:
            out += g.psi[u, s] * Z[:, ib, ia]
    return out


def _gram_factors(g: KronGroup, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(K4, Kt)``, ``(p^2, q^2)``: ``K[(a,s),(d,u)]`` at ``[(a,d),(s,u)]``, and ``Psi' K_ad Psi`` there."""
    p, q = g.p, g.q
    K4 = K.reshape(p, q, p, q).transpose(0, 2, 1, 3)
    Kt = g.psi.T @ K4 @ g.psi
    return K4.reshape(p * p, q * q), Kt.reshape(p * p, q * q)


def _gather(M: np.ndarray, g: KronGroup, pairs: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Add the group's part of M, ``c_j c_l 2 (T4[a,b,c,d] + T4[b,a,c,d])``, to its lower triangle.

    ``T4[a,b,c,d] = sum_blocks tr((Psi kron E_ab) K (Psi kron E_cd) K) = sum_m K4[(b,c),m]
    Kt[(a,d),m]`` (``K = G W G'``, :func:`_gram_factors`; m runs over every block's ``q^2``), for
    row j = (a, b) and column l = (c, d).  One panel per row a of X: the rows (a, b), b >= a,
    and the columns (c, d), c <= a, from two products with the small inner dimension m whose
    outputs stay in cache (the whole ``p^4`` tensor at once is 215 MB at p = 72).  A group of
    side at most :data:`WHOLE_TENSOR_SIDE` uses the whole tensor, both triangles.
    """
    p = g.p
    K4 = np.hstack([k for k, _ in pairs]).reshape(p, p, -1)
    Kt = np.hstack([t for _, t in pairs]).reshape(p, p, -1)
    m = K4.shape[2]
    w = g.weight
    block = M[g.lo : g.lo + g.count, g.lo : g.lo + g.count]
    if p <= WHOLE_TENSOR_SIDE:  # T = K4 Kt' in one product: fewer calls than p panels
        T = (K4.reshape(p * p, m) @ Kt.reshape(p * p, m).T).ravel()
        i1, i2 = g.whole()
        part = np.take(T, i1)
        part += np.take(T, i2)
        part *= 2 * w[:, None]
        part *= w[None, :]
        block += part
        return
    for a, first, end, idx1, idx2 in g.panels():
        X = (K4[a:, : a + 1].reshape(-1, m) @ Kt[a].T).reshape(p - a, -1)  # [b, (c, d)]: T4[a,b,c,d]
        Y = (Kt[a:].reshape(-1, m) @ K4[a, : a + 1].T).reshape(p - a, -1)  # [b, (d, c)]: T4[b,a,c,d]
        panel = np.take(X, idx1, axis=1)
        panel += np.take(Y, idx2, axis=1)
        panel *= 2 * w[first:end, None]
        panel *= w[None, :end]
        block[first:end, :end] += panel


def groups_of(
    shapes: dict[str, tuple[tuple[int, ...], bool]], offsets: dict[str, int]
) -> list[tuple[int, int]]:
    """``(lo, p)`` of every symmetric matrix variable, largest first (for :class:`Structure`)."""
    out = [
        (offsets[n], s[0]) for n, (s, sym) in shapes.items() if sym and len(s) == 2 and s[0] >= MIN_GROUP_SIDE
    ]
    return sorted(out, key=lambda g: -g[1])
