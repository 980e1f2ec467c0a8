"""The structure of the SDP data (delaysyn.sdp_structure): sparse storage, Kronecker groups, Schur complement.

The structured Schur complement must equal the dense ``B B'`` (``B_k = svec(R^-1 F_k R^-T)``)
for any scaling R, whether or not a group's Kronecker form is found; a group is kept only when
its factors rebuild the data.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from delaysyn import ipm, sdp_structure
from delaysyn.lmi import affine
from delaysyn.problem import load_problem
from delaysyn.sdp_structure import Structure, kron_group

ROOT = Path(__file__).resolve().parents[1]


def _theorem1_data(name: str = "example_4_1.yaml", r: tuple[float, float] = (0.98, 1.25)):
    """(c, F0, F, groups) of Theorem 1 for a shipped problem, as the IPM receives them."""
    import delaysyn

    seen = []
    solve = ipm.solve_lmi

    def capture(c, F0, F, options=None, groups=()):
        seen.append((np.asarray(c), list(F0), list(F), list(groups)))
        return solve(c, F0, F, options, groups)

    ipm.solve_lmi = capture
    try:
        pb = load_problem(ROOT / "problems" / name)
        delaysyn.analysis.analyse(pb, *r, solver="IPM", conservatism=False)
    finally:
        ipm.solve_lmi = solve
    return seen[0]


def _dense_schur(F: list[np.ndarray], Rinv: list[np.ndarray]) -> np.ndarray:
    M = 0.0
    for f, ri in zip(F, Rinv, strict=True):
        fs = (f + np.swapaxes(f, 1, 2)) / 2
        B = (ri @ fs @ ri.T).reshape(f.shape[0], -1)
        M = M + B @ B.T
    return M


def _random_scalings(F: list[np.ndarray], seed: int, spread: float = 1.0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for f in F:
        k = f.shape[1]
        Q, _ = np.linalg.qr(rng.standard_normal((k, k)))
        out.append(Q * np.exp(spread * rng.standard_normal(k))[None, :])
    return out


@pytest.fixture(scope="module")
def ex41():
    return _theorem1_data()


def test_theorem1_P_has_its_kronecker_form_in_33_and_35(ex41) -> None:
    c, F0, F, groups = ex41
    S = Structure(F, c.size, groups)
    found = [(i, b.group.q) for i, b in enumerate(S.blocks) if b.group is not None]
    assert found == [(0, 1), (5, 2)]  # (33): P itself; (35): sym(H' P D), rows h and d
    g = S.blocks[5].group
    assert np.array_equal(g.psi, [[0.0, 1.0], [1.0, 0.0]])
    assert g.lo == 0 and g.p == 18


@pytest.mark.parametrize("whole", [True, False])
@pytest.mark.parametrize("spread", [0.0, 1.0, 3.0])
def test_structured_schur_equals_the_dense_one(ex41, spread, whole, monkeypatch) -> None:
    # P is 18 x 18: the whole-tensor gather, and (WHOLE_TENSOR_SIDE = 0) the panels of larger P
    monkeypatch.setattr(sdp_structure, "WHOLE_TENSOR_SIDE", 24 if whole else 0)
    c, F0, F, groups = ex41
    S = Structure(F, c.size, groups)
    d = np.random.default_rng(1).uniform(0.5, 2.0, c.size)
    S.rescale(d)
    Rinv = _random_scalings(F, 2, spread)
    M = S.schur(Rinv)
    Md = _dense_schur([f * d[:, None, None] for f in F], Rinv)
    assert np.abs(M - Md).max() <= 1e-11 * np.abs(Md).max()
    assert np.array_equal(M, M.T)
    # the IPM's: the lower triangle alone (the factorisations read no more), the same numbers
    L = S.schur(Rinv, lower=True)
    assert np.array_equal(np.tril(L), np.tril(M))


@pytest.mark.parametrize("spread", [0.0, 3.0])
def test_the_stacked_products_of_the_other_unknowns_give_the_same_schur(ex41, spread, monkeypatch) -> None:
    # Example 4.1's 47-row block has 17 unknowns outside P, formed one product each; with
    # FEW_UNKNOWNS = 0 they are stacked by the number of rows they touch (the path of n >= 4)
    c, F0, F, groups = ex41
    Rinv = _random_scalings(F, 6, spread)
    one = Structure(F, c.size, groups).schur(Rinv)
    monkeypatch.setattr(sdp_structure, "FEW_UNKNOWNS", 0)
    S = Structure(F, c.size, groups)
    assert len(S.blocks[5].batches()) > 1 and S.blocks[5].k > sdp_structure.SMALL_BLOCK
    stacked = S.schur(Rinv)
    assert np.array_equal(stacked, one)
    Md = _dense_schur(F, Rinv)
    assert np.abs(stacked - Md).max() <= 1e-11 * np.abs(Md).max()
    assert np.array_equal(S.schur(Rinv), stacked)  # (the block's work array, used again)


def test_the_sparse_products_are_scipys(ex41) -> None:
    c, F0, F, groups = ex41
    S = Structure(F, c.size, groups)
    x = np.random.default_rng(7).standard_normal(c.size)
    assert np.array_equal(sdp_structure._matvec(S.joined_t, x), S.joined_t @ x)
    X = np.stack([x, 2 * x], axis=1)  # (a matrix: scipy's own product)
    assert np.array_equal(sdp_structure._matvec(S.joined_t, X), S.joined_t @ X)


@pytest.mark.parametrize("spread", [0.0, 2.0])
def test_the_congruences_from_the_factors_are_the_dense_ones(ex41, spread) -> None:
    c, F0, F, groups = ex41
    S = Structure(F, c.size, groups)
    d = np.random.default_rng(2).uniform(0.5, 2.0, c.size)
    S.rescale(d)
    Rinv = _random_scalings(F, 8, spread)
    assert sum(b.group is not None for b in S.blocks) == 2
    for C, f, ri in zip(S.congruences(Rinv), F, Rinv, strict=True):
        fs = (f + np.swapaxes(f, 1, 2)) / 2 * d[:, None, None]
        Cd = ri @ fs @ ri.T
        assert np.abs(C - Cd).max() <= 1e-12 * np.abs(Cd).max()


def test_without_groups_the_schur_is_the_same(ex41) -> None:
    c, F0, F, groups = ex41
    Rinv = _random_scalings(F, 3)
    M1 = Structure(F, c.size, groups).schur(Rinv)
    M0 = Structure(F, c.size, []).schur(Rinv)
    assert all(b.group is None for b in Structure(F, c.size, []).blocks)
    assert np.abs(M1 - M0).max() <= 1e-11 * np.abs(M0).max()


def test_a_coefficient_off_the_form_is_refused_and_the_schur_stays_exact(ex41) -> None:
    c, F0, F, groups = ex41
    F = [f.copy() for f in F]
    F[5][7, 3, 40] += 1e-6  # one entry of one P coefficient: no longer sym(H' P D)
    F[5][7, 40, 3] += 1e-6
    assert kron_group(F[5], 0, 18) is None
    S = Structure(F, c.size, groups)
    assert S.blocks[5].group is None and S.blocks[0].group is not None
    Rinv = _random_scalings(F, 4)
    Md = _dense_schur(F, Rinv)
    assert np.abs(S.schur(Rinv) - Md).max() <= 1e-11 * np.abs(Md).max()


def test_random_symmetric_data_has_no_kronecker_form() -> None:
    rng = np.random.default_rng(5)
    p, k = 5, 9
    F = rng.standard_normal((p * (p + 1) // 2, k, k))
    assert kron_group(F + np.swapaxes(F, 1, 2), 0, p) is None


def test_a_synthetic_kronecker_variable_is_found_and_rebuilt() -> None:
    """X entering as H' X D + D' X H (q = 2), as L' X L (q = 1), and as their sum: a signature
    of size 3, diag(1, 1, -1); each is found, and the Schur complement is the dense one."""
    rng = np.random.default_rng(6)
    p, k = 6, 15
    H, D, L = (rng.standard_normal((p, k)) for _ in range(3))
    V, U = affine.variables({"X": ((p, p), True), "t": ((), False)})
    X = V["X"]
    for expr, q in (((H.T @ X @ D) + (H.T @ X @ D).T, 2), (L.T @ X @ L, 1)):
        g = kron_group(expr.coeffs[1:], 0, p)
        assert g is not None and g.q == q
    both = (H.T @ X @ D) + (H.T @ X @ D).T + L.T @ X @ L
    F = both.coeffs[1:]
    g = kron_group(F, 0, p)
    assert g is not None and g.q == 3 and np.array_equal(np.diag(g.psi), [1.0, 1.0, -1.0])
    S = Structure([F], U.count, sdp_structure.groups_of(U.shapes, U.offsets))
    Rinv = _random_scalings([F], 7)
    Md = _dense_schur([F], Rinv)
    assert np.abs(S.schur(Rinv) - Md).max() <= 1e-11 * np.abs(Md).max()


def test_the_maps_are_the_dense_ones(ex41) -> None:
    c, F0, F, groups = ex41
    S = Structure(F, c.size, groups)
    rng = np.random.default_rng(8)
    x = rng.standard_normal(c.size)
    Z = [rng.standard_normal(f.shape[1:]) for f in F]
    Z = [z + z.T for z in Z]
    for a, f in zip(S.A(x), F, strict=True):
        assert np.allclose(a, np.tensordot(x, f, 1), rtol=0, atol=1e-13)
    assert np.allclose(
        S.At(Z), sum(np.einsum("kij,ij->k", f, z) for f, z in zip(F, Z, strict=True)), atol=1e-12
    )
    U = [np.linalg.qr(rng.standard_normal((f.shape[1], 3)))[0] for f in F]
    for q, u, f in zip(S.quadratic(U), U, F, strict=True):
        assert np.allclose(q, np.swapaxes(u, 0, 1) @ f @ u, atol=1e-12)


def test_the_ipm_with_and_without_the_structure_agrees(ex41) -> None:
    c, F0, F, groups = ex41
    # both asked for a gap of 1e-7, so that they must agree to it (at the default 1e-6 two
    # correct answers may differ by up to 1e-6)
    opt = ipm.Options(tol_gap=1e-7)
    with_groups = ipm.solve_lmi(c, F0, F, opt, groups)
    without = ipm.solve_lmi(c, F0, F, opt, ())
    assert with_groups.status == without.status == "optimal"
    assert with_groups.primal == pytest.approx(without.primal, rel=1e-7)
    assert set(with_groups.phases) == set(ipm.PHASES)
    assert sum(with_groups.phases.values()) <= with_groups.time


def test_a_nonsymmetric_slice_is_stored_by_its_symmetric_part() -> None:
    rng = np.random.default_rng(9)
    F = rng.standard_normal((4, 5, 5))
    S = Structure([F], 4, [])
    x = rng.standard_normal(4)
    sym = (F + np.swapaxes(F, 1, 2)) / 2
    assert np.allclose(S.A(x)[0], np.tensordot(x, sym, 1), atol=1e-14)


def test_the_symmetric_rows_are_the_same_in_any_chunks(monkeypatch) -> None:
    rng = np.random.default_rng(11)
    F = rng.standard_normal((23, 6, 6)) * (rng.random((23, 6, 6)) < 0.2)
    F[4] = F[4] - F[4].T  # a slice with no symmetric part: an empty row
    sym = ((F + np.swapaxes(F, 1, 2)) / 2).reshape(23, -1)
    for chunk in (1 << 20, 36, 50, 1):  # one chunk, one slice at a time, chunks across slices
        monkeypatch.setattr(sdp_structure, "SYMMETRIC_CHUNK", chunk)
        rows = sdp_structure._symmetric_rows(F)
        assert rows.has_sorted_indices and np.array_equal(rows.toarray(), sym)
        assert np.array_equal(np.diff(rows.indptr), np.count_nonzero(sym, axis=1))
    assert sdp_structure._symmetric_rows(np.zeros((0, 3, 3))).shape == (0, 9)


def test_the_lower_schur_writes_the_group_and_the_others_products_once(ex41) -> None:
    # (35)'s unknowns outside P all come after it: their products with P's unknowns are rows of
    # M's lower triangle, and the mirror entries above the diagonal are never written
    c, F0, F, groups = ex41
    S = Structure(F, c.size, groups)
    g = S.blocks[5].group
    assert S.blocks[5].dense.min() >= g.lo + g.count
    Rinv = _random_scalings(F, 12)
    L = S.schur(Rinv, lower=True)
    assert not np.any(L[g.lo : g.lo + g.count, g.lo + g.count :])
    assert np.all(L[g.lo + g.count :, g.lo : g.lo + g.count].any(axis=1))
    assert np.array_equal(np.tril(S.schur(Rinv)), np.tril(L))


@pytest.mark.parametrize("stacked", [False, True])
def test_an_unknown_before_the_group_and_a_signature_of_three(stacked, monkeypatch) -> None:
    """t before X (its products with X's unknowns are columns of the lower triangle), and X with
    the signature diag(1, 1, -1): the Schur complement is the dense one, by the small blocks'
    path and by the stacked products (their cross terms from the pairs of rows of G)."""
    if stacked:
        monkeypatch.setattr(sdp_structure, "SMALL_BLOCK", 0)
        monkeypatch.setattr(sdp_structure, "FEW_UNKNOWNS", 0)
    rng = np.random.default_rng(13)
    p, k = 6, 15
    H, D, L, E = (rng.standard_normal((p, k)) for _ in range(4))
    V, U = affine.variables({"t": ((), False), "X": ((p, p), True), "s": ((), False)})
    X = V["X"]
    both = (H.T @ X @ D) + (H.T @ X @ D).T + L.T @ X @ L + V["t"] * (E.T @ E) + V["s"] * (D.T @ D)
    F = both.coeffs[1:]
    S = Structure([F], U.count, sdp_structure.groups_of(U.shapes, U.offsets))
    g = S.blocks[0].group
    assert g is not None and g.q == 3 and g.lo == 1 and list(S.blocks[0].dense) == [0, U.count - 1]
    Rinv = _random_scalings([F], 14, 1.0)
    Md = _dense_schur([F], Rinv)
    assert np.abs(S.schur(Rinv) - Md).max() <= 1e-11 * np.abs(Md).max()


def test_the_stacked_cross_terms_are_products_of_p_rows(ex41, monkeypatch) -> None:
    # psi = [[0, 1], [1, 0]]: the products of the rows h with the rows d of G W, p x p for each
    # unknown, instead of the whole 2p x 2p (G W) F_j (G W)'
    monkeypatch.setattr(sdp_structure, "FEW_UNKNOWNS", 0)
    c, F0, F, groups = ex41
    S = Structure(F, c.size, groups)
    b = S.blocks[5]
    shapes = []
    work = sdp_structure.Block.work
    monkeypatch.setattr(
        sdp_structure.Block, "work", lambda self, shape: shapes.append(shape) or work(self, shape)
    )
    S.schur(_random_scalings(F, 15))
    p = b.group.p
    assert {s[1:] for s in shapes} == {(b.k, b.k), (p, p)}


def test_A_sums_the_upper_triangles_and_is_the_whole_product_to_the_bit(ex41) -> None:
    c, F0, F, groups = ex41
    S = Structure(F, c.size, groups)
    S.rescale(np.random.default_rng(16).uniform(0.5, 2.0, c.size))
    assert S.joined_t.shape == (sum(f.shape[1] * (f.shape[1] + 1) // 2 for f in F), c.size)
    assert S.joined_t.nnz < 0.6 * S.joined.nnz  # (the symmetric entries once)
    x = np.random.default_rng(17).standard_normal(c.size)
    whole = S.joined.T @ x
    o = 0
    for a, f in zip(S.A(x), F, strict=True):
        k = f.shape[1]
        assert np.array_equal(a, whole[o : o + k * k].reshape(k, k))
        o += k * k


def test_a_groups_factors_are_zero_off_the_rows_its_coefficients_touch(ex41) -> None:
    # the diagonal coefficients of P are decomposed on the rows they touch: the rows (a, s) of G
    # are exactly zero elsewhere (an eigen-decomposition of the whole block leaves rounding
    # there, which makes every product with G dense)
    c, F0, F, groups = ex41
    for f, b in zip(F, Structure(F, c.size, groups).blocks, strict=True):
        g = b.group
        if g is None:
            continue
        ia, ib = g.triu()
        for a in range(g.p):
            fa = f[g.lo + np.flatnonzero((ia == a) & (ib == a))[0]]
            off = ~(np.abs(fa).max(0) > 0)
            assert off.any() or b.k == g.p
            assert not np.any(g.G.reshape(g.p, g.q, b.k)[a][:, off])


@pytest.mark.parametrize("few", [32, 0])
def test_a_large_blocks_products_of_the_other_unknowns_are_not_gathered(ex41, few, monkeypatch) -> None:
    # (35)'s block (51 rows): stacked, <F_i, W F_j W> from the sparse rows and vec(W F_j W) itself,
    # without the (n, used) matrix of W F_j W at the used entries; the same sums as S Y', to the bit
    monkeypatch.setattr(sdp_structure, "FEW_UNKNOWNS", few)
    c, F0, F, groups = ex41
    Rinv = _random_scalings(F, 18, 1.0)
    S = Structure(F, c.size, groups)
    b = S.blocks[5]
    assert b.k > sdp_structure.SMALL_BLOCK
    W = Rinv[5].T @ Rinv[5]
    Y = np.stack([(W @ f @ W).ravel()[b.used] for f in b.Fd])
    Md, _ = sdp_structure._touched_products(b, W, b.group.G @ W)
    assert np.array_equal(Md, b.sparse_dense @ Y.T)
    M = S.schur(Rinv)
    if few:
        return
    # (not needed by the stacked products of a block of more than SMALL_BLOCK rows)
    real = sdp_structure.Block.sparse_dense.fget
    monkeypatch.setattr(sdp_structure.Block, "sparse_dense", property(lambda s: 1 / 0 if s is b else real(s)))
    assert np.array_equal(S.schur(Rinv), M)


@pytest.mark.parametrize("triangles", [False, True])
def test_At_sums_the_upper_triangles_of_large_data(ex41, triangles, monkeypatch) -> None:
    monkeypatch.setattr(sdp_structure, "TRIANGLES_FROM", 0 if triangles else 10**12)
    c, F0, F, groups = ex41
    S = Structure(F, c.size, groups)
    halves = S._join()[3]
    assert (halves is not None) == triangles
    if triangles:
        assert halves[0].shape == (c.size, S.joined_t.shape[0]) and halves[0].nnz < 0.6 * S.joined.nnz
    rng = np.random.default_rng(19)
    Z = [rng.standard_normal(f.shape[1:]) for f in F]  # (not symmetric: Z_ij + Z_ji)
    whole = S.joined @ np.concatenate([z.ravel() for z in Z])
    assert np.allclose(S.At(Z), whole, rtol=0, atol=1e-13 * np.abs(whole).max())
