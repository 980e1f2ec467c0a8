"""The data of the LMIs, enclosed: Gram matrices, Lemma weights, end values and residual kernels.

For one segment [a, b] with basis ``fhat = [phi; f]`` and the certificate's float matrices ``S``
(kappa x s), ``T`` (r x d), ``M`` (d x kappa) and the coefficient matrices of (3)-(6), the LMIs
assume four identities. None of them is taken on trust; each is replaced by an enclosure
(docs/derivation.md, "What a certificate proves"):

* ``int g g' = I`` for ``g = S^+ fhat``: the enclosure ``Gg`` of ``S^+ G S^+'`` and its inverse
  ``W``, the weight that makes Lemmas 5 and 6 exact (``int x' R x >= xi' (W kron R) xi``);
* ``int (T f)(T f)' = I``: the enclosure of ``(T F T')^-1``, the weight of (33);
* ``f(a)``, ``f(b)``: enclosures of the true values;
* ``kernel = coeff (fhat kron I)`` and ``f' = M fhat``, and ``fhat = S g``: what is left, the
  residual kernels of x', z, eta and d/dt eta that the LMIs do not see, bounded in L2
  (:class:`Residuals`).

``G`` is enclosed by :func:`delaysyn.proof.quadrature.gram`; every matrix product is in ball
arithmetic (python-flint's ``arb_mat``), so the enclosures hold for the exact real numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from flint import acb, arb, arb_mat

from delaysyn.expr import Cmp, Expr
from delaysyn.proof import arb_expr, arb_real, quadrature
from delaysyn.proof import balls as B

#: Remainder allowed in each Gram integral, relative to ``(b - a) max |v|^2``.
GRAM_TOL = 1e-60
#: The precision (bits) of the data's enclosures: G of a weak direction is needed to 1e-30 after
#: the factor's inverse (up to 1e14) has amplified its radius twice.
DATA_PREC = 256


#: The float matrix as an exact ``arb_mat`` (a vector becomes a column): :func:`delaysyn.proof.balls.mat`.
to_arb = B.mat
#: A float at or above every point of a ball: :func:`delaysyn.proof.balls.up`.
upper = B.up


def frobenius2(A: arb_mat) -> arb:
    """The squared Frobenius norm of ``A``, as a ball."""
    total = arb(0)
    for i in range(A.nrows()):
        for j in range(A.ncols()):
            total += A[i, j] ** 2
    return total


@dataclass(frozen=True)
class Residuals:
    """Upper bounds of the L2 norms (Frobenius, over the segment) of the kernels the LMIs leave out.

    ``x``: of x'(t) (the A2 kernel and the B2 kernel times K, less their models on ``S g``);
    ``z``: of z(t) (C2, B5); ``eta``: of the segment's block of eta, ``T E (fhat - S g)``;
    ``deta``: of its derivative, ``T (f' - M S g)``.
    """

    x: float
    z: float
    eta: float
    deta: float


@dataclass(frozen=True)
class Projection:
    """The L2 projections onto ``g = S^+ fhat`` that the rows of the conditions use, enclosed.

    ``f`` and ``df`` (d x s): ``f = f g + ...`` and ``f' = df g + ...``; ``kernels[X]`` (rows x s w):
    the block of kernel X on ``xi = int (g kron I_w) x``, entry ``(i, k w + j)`` the coefficient of
    g_k in entry (i, j). What is left of each function is orthogonal to g (:class:`Residuals`).
    """

    f: arb_mat
    df: arb_mat
    kernels: dict[str, arb_mat]


@dataclass(frozen=True)
class SegmentEnclosure:
    """The enclosed data of one segment (see the module docstring)."""

    G: arb_mat
    W: arb_mat
    Wt: arb_mat
    f_a: arb_mat
    f_b: arb_mat
    projection: Projection
    residuals: Residuals
    orthonormality: float  # an upper bound of ||S^+ G S^+' - I||_F (for the record)


def _values(exprs: Sequence[Expr], length: int = 1):
    real = [arb_real.compiled(e) for e in exprs] if length == 1 else None

    def values(z: acb, analytic: bool, over: dict[Cmp, int]) -> list[acb] | None:
        if real is not None and not analytic and z.imag.is_zero():  # a node: real ball arithmetic
            x = z.real
            vals = [f(x, over) for f in real]
            return None if any(v is None for v in vals) else vals
        out = []
        for e in exprs:
            s = arb_expr.evaluate(e, z, length=length, analytic=analytic, override=over)
            if s is None:
                return None
            c = s.coeffs()
            out.append((c[length - 1] if len(c) >= length else acb(0)) if length > 1 else arb_expr.head(s))
        return out

    return values


def _scale(values, a: float, b: float, count: int) -> arb:
    """The largest of the first ``count`` values at nine points of [a, b] (at least 1e-300): the size
    the remainder tolerance is relative to."""
    best = arb(1e-300)
    for k in range(9):
        v = values(acb(arb(a + (b - a) * k / 8)), False, {}) or []
        for z in v[:count]:
            if z.is_finite():
                best = max(best, abs(z).upper())
    return best


def gram_of(exprs: Sequence[Expr], a: float, b: float) -> arb_mat:
    """An enclosure of ``int_a^b v v'`` for the functions ``exprs``."""
    values = _values(exprs)
    scale = _scale(values, a, b, len(exprs))
    tol = GRAM_TOL * (b - a) * float(scale.upper()) ** 2
    return quadrature.gram(values, quadrature.comparisons(exprs), a, b, len(exprs), tol)


def pinv(S: arb_mat) -> arb_mat:
    """``S^+ = (S' S)^-1 S'`` for S of full column rank (the inverse when S is square)."""
    if S.nrows() == S.ncols():
        return S.inv()
    St = S.transpose()
    return (St * S).inv() * St


def values_at(exprs: Sequence[Expr], at: float) -> arb_mat:
    """The column of enclosures of ``exprs`` at the point ``at``."""
    out = []
    for e in exprs:
        v = arb_expr.value(e, acb(arb(at)))
        out.append(v.real if v is not None else arb("nan"))
    return arb_mat([[v] for v in out])


def _model_residuals(
    fhat: Sequence[Expr], f: Sequence[Expr], M: np.ndarray, ker: dict, coeffs: dict[str, np.ndarray]
):
    """The values of ``[fhat; f' - M fhat; kernel entries - coeff (fhat kron I)]`` at a ball.

    The residuals are formed at each point, so their enclosures are as narrow as the values: no
    cancellation of large integrals.
    """
    entries = [e for name in ker for e in ker[name][2]]
    base, deriv = _values([*fhat, *entries]), _values(f, length=2)
    kappa = len(fhat)
    Mf = np.asarray(M, dtype=float).reshape(len(f), kappa)
    models = []
    for name, (rows, width, _) in ker.items():
        C = np.asarray(coeffs.get(name, np.zeros((rows, kappa * width))), dtype=float)
        C = C.reshape(rows, kappa * width) if C.size else np.zeros((rows, kappa * width))
        models += [
            [float(C[i, m * width + j]) for m in range(kappa)] for i in range(rows) for j in range(width)
        ]
    Mrows = [[float(x) for x in row] for row in Mf]

    def combine(row: list[float], v: list[acb]) -> acb:
        return sum((c * v[m] for m, c in enumerate(row) if c != 0.0), acb(0))

    def values(z: acb, analytic: bool, over: dict[Cmp, int]) -> list[acb] | None:
        v, d = base(z, analytic, over), deriv(z, analytic, over)
        if v is None or d is None:
            return None
        fh = v[:kappa]
        out = list(fh)
        out += [d[i] - combine(Mrows[i], fh) for i in range(len(d))]
        out += [v[kappa + e] - combine(models[e], fh) for e in range(len(models))]
        return out

    return values, [*fhat, *entries, *f]


def _kernel_entries(
    kernels: dict[str, Sequence[Sequence[Expr]]], n: int, p: int
) -> dict[str, tuple[int, int, list[Expr]]]:
    """Kernel name -> (rows, width, entries row by row); the width is n (A2, C2) or p (B2, B5)."""
    out = {}
    for name in ("A2", "B2", "C2", "B5"):
        k = kernels.get(name) or ()
        rows, width = len(k), (n if name in ("A2", "C2") else p)
        out[name] = (rows, width, [k[i][j] for i in range(rows) for j in range(width)])
    return out


def _block(P: arb_mat, rows: int, width: int, s: int) -> arb_mat:
    """The (rows x s width) block on xi of a kernel whose entry (i, j) has the coefficients P[i w + j, :]."""
    out = arb_mat(rows, s * width)
    for i in range(rows):
        for j in range(width):
            for k in range(s):
                out[i, k * width + j] = P[i * width + j, k]
    return out


def _sub(A: arb_mat, r0: int, r1: int, c0: int, c1: int) -> arb_mat:
    if r1 <= r0 or c1 <= c0:
        return arb_mat(max(r1 - r0, 0), max(c1 - c0, 0))
    return arb_mat([[A[i, j] for j in range(c0, c1)] for i in range(r0, r1)])


def _trace_sqrt(X: arb_mat) -> float:
    """An upper bound of ``trace(X)^(1/2)`` (0 where the enclosure of the trace reaches below 0)."""
    if X.nrows() == 0:
        return 0.0
    tr = sum((X[i, i] for i in range(X.nrows())), arb(0))
    return upper(arb(max(upper(tr), 0.0)).sqrt())


def _left_over(Gvv: arb_mat, Y: arb_mat, W: arb_mat, T: arb_mat | None = None) -> float:
    """The L2 norm of what is left of functions v after their projection onto g: trace(Gvv - Y W Y')^(1/2).

    ``Y = int v g'``; with ``T``, of ``T v``.
    """
    if Gvv.nrows() == 0:
        return 0.0
    R = Gvv - Y * W * Y.transpose()
    return _trace_sqrt(R if T is None else T * R * T.transpose())


def _dropped_norm(C: arb_mat, Gn: arb_mat, width: int) -> float:
    """``sqrt(trace(C (Gn kron I_width) C'))``: the L2 norm of ``C ((fhat - S g) kron I)``."""
    if C.nrows() == 0 or width == 0 or Gn.nrows() == 0:
        return 0.0
    return _trace_sqrt(C * B.kron_eye(Gn, width) * C.transpose())


def segment_enclosure(seg, kernels: dict[str, Sequence[Sequence[Expr]]], K: np.ndarray) -> SegmentEnclosure:
    """The enclosed data of one segment of a certificate.

    ``seg`` has ``a, b, phi, f`` (expressions) and the float arrays the LMIs were built with: ``S``,
    ``T``, ``M`` and ``coeffs``; ``kernels`` maps A2, B2, C2, B5 to their formula matrices on the
    segment; ``K`` is the gain. One quadrature at :data:`DATA_PREC` bits encloses the Gram matrix of
    ``[fhat; f' - M fhat; kernel - coeff (fhat kron I)]``: ``G``, ``W``, and the model residuals'
    projections onto g (added to the rows as balls) and what is left of them (orthogonal to g).
    """
    with B.precision(DATA_PREC):
        return _segment_enclosure(seg, kernels, K)


def _segment_enclosure(seg, kernels, K: np.ndarray) -> SegmentEnclosure:
    fhat = [*seg.phi, *seg.f]
    kappa, delta, d = len(fhat), len(seg.phi), len(seg.f)
    ker = _kernel_entries(kernels, K.shape[1], K.shape[0])
    values, exprs = _model_residuals(fhat, seg.f, seg.M, ker, seg.coeffs)
    scale = _scale(values, seg.a, seg.b, kappa)
    nres = d + sum(len(v[2]) for v in ker.values())
    tol = GRAM_TOL * (seg.b - seg.a) * float(scale.upper()) ** 2
    full = quadrature.gram(values, quadrature.comparisons(exprs), seg.a, seg.b, kappa + nres, tol)
    G = _sub(full, 0, kappa, 0, kappa)
    S, T = to_arb(seg.S), to_arb(seg.T)
    L = pinv(S)
    Gg = L * G * L.transpose()
    W = Gg.inv()
    s = Gg.nrows()
    Y = _sub(full, kappa, kappa + nres, 0, kappa) * L.transpose()  # int rho g' for every residual rho
    I_k = B.eye(kappa)
    N = I_k - S * L
    Gn = N * G * N.transpose()  # the dropped part fhat - S g (zero when S is square)
    Ym, row = _sub(Y, 0, d, 0, s), d
    blocks, left = {}, {}
    for name, (rows, width, es) in ker.items():
        Yk = _sub(Y, row, row + len(es), 0, s)
        C = (
            to_arb(np.asarray(seg.coeffs.get(name, np.zeros((rows, 0))), dtype=float).reshape(rows, -1))
            if rows
            else arb_mat(0, 0)
        )
        model = C * B.kron_eye(S, width) if rows and C.ncols() else arb_mat(rows, s * width)
        blocks[name] = model + _block(Yk * W, rows, width, s)
        gram = _sub(full, kappa + row, kappa + row + len(es), kappa + row, kappa + row + len(es))
        left[name] = _left_over(gram, Yk, W) + _dropped_norm(C, Gn, width)
        row += len(es)
    knorm = float(np.linalg.norm(K)) * (1 + 1e-12) if K.size else 0.0
    E = _sub(I_k, delta, kappa, 0, kappa)
    Mb = to_arb(seg.M)
    residuals = Residuals(
        x=left["A2"] + left["B2"] * knorm,
        z=left["C2"] + left["B5"] * knorm,
        eta=_trace_sqrt(T * E * Gn * E.transpose() * T.transpose()),
        deta=_left_over(_sub(full, kappa, kappa + d, kappa, kappa + d), Ym, W, T)
        + _trace_sqrt(T * Mb * Gn * Mb.transpose() * T.transpose()),
    )
    F = E * G * E.transpose()
    Ft = T * F * T.transpose()
    return SegmentEnclosure(
        G=G,
        W=W,
        Wt=Ft.inv(),
        f_a=values_at(seg.f, seg.a),
        f_b=values_at(seg.f, seg.b),
        projection=Projection(f=E * S, df=Mb * S + Ym * W, kernels=blocks),
        residuals=residuals,
        orthonormality=upper(frobenius2(Gg - B.eye(s)).sqrt()),
    )
