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
from delaysyn.proof import arb_expr, quadrature

#: Remainder allowed in each Gram integral, relative to ``(b - a) max |v|^2``.
GRAM_TOL = 1e-32


def to_arb(A: np.ndarray) -> arb_mat:
    """The float matrix ``A`` as an exact ``arb_mat`` (a vector becomes a column)."""
    A = np.asarray(A, dtype=float)
    A = A.reshape(-1, 1) if A.ndim == 1 else A
    return arb_mat(A.shape[0], A.shape[1], [float(x) for x in A.ravel()])


def upper(x: arb) -> float:
    """A float upper bound of the ball ``x`` (inf when it is not finite)."""
    return float(x.upper()) if x.is_finite() else float("inf")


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
class SegmentEnclosure:
    """The enclosed data of one segment (see the module docstring)."""

    G: arb_mat
    W: arb_mat
    Wt: arb_mat
    f_a: arb_mat
    f_b: arb_mat
    residuals: Residuals
    orthonormality: float  # an upper bound of ||S^+ G S^+' - I||_F (for the record)


def _values(exprs: Sequence[Expr], length: int = 1):
    def values(z: acb, analytic: bool, over: dict[Cmp, int]) -> list[acb] | None:
        out = []
        for e in exprs:
            s = arb_expr.evaluate(e, z, length=length, analytic=analytic, override=over)
            if s is None:
                return None
            c = s.coeffs()
            out.append((c[length - 1] if len(c) >= length else acb(0)) if length > 1 else arb_expr.head(s))
        return out

    return values


def gram_of(exprs: Sequence[Expr], a: float, b: float) -> arb_mat:
    """An enclosure of ``int_a^b v v'`` for the functions ``exprs``."""
    values = _values(exprs)
    mid = acb(arb((a + b) / 2))
    scale = max([abs(v).upper() for v in values(mid, False, {}) or []] + [arb(1)])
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


def _residual_values(kernel: Sequence[Sequence[Expr]], coef: np.ndarray, fhat: Sequence[Expr], width: int):
    """The entries of ``kernel(tau) - coef (fhat(tau) kron I_width)`` as one vector of values."""
    rows, kappa = len(kernel), len(fhat)
    C = [[float(x) for x in row] for row in np.asarray(coef, dtype=float).reshape(rows, kappa * width)]
    exprs = [kernel[i][j] for i in range(rows) for j in range(width)] + list(fhat)
    base = _values(exprs)

    def values(z: acb, analytic: bool, over: dict[Cmp, int]) -> list[acb] | None:
        v = base(z, analytic, over)
        if v is None:
            return None
        k, f = v[: rows * width], v[rows * width :]
        out = []
        for i in range(rows):
            for j in range(width):
                model = sum((C[i][m * width + j] * f[m] for m in range(kappa)), acb(0))
                out.append(k[i * width + j] - model)
        return out

    return values, exprs


def _m_residual_values(f: Sequence[Expr], M: np.ndarray, fhat: Sequence[Expr]):
    """The entries of ``f'(tau) - M fhat(tau)``."""
    df, vals = _values(f, length=2), _values(fhat)
    Mf = [[float(x) for x in row] for row in np.asarray(M, dtype=float)]

    def values(z: acb, analytic: bool, over: dict[Cmp, int]) -> list[acb] | None:
        d, v = df(z, analytic, over), vals(z, analytic, over)
        if d is None or v is None:
            return None
        return [d[i] - sum((Mf[i][k] * v[k] for k in range(len(v))), acb(0)) for i in range(len(d))]

    return values


def l2(values, exprs: Sequence[Expr], a: float, b: float, size: int, scale: float) -> arb:
    """An upper bound (as a ball) of the L2 norm of the vector ``values`` on [a, b]."""
    if size == 0:
        return arb(0)
    tol = GRAM_TOL * (b - a) * max(scale, 1.0) ** 2
    G = quadrature.gram(values, quadrature.comparisons(exprs), a, b, size, tol)
    tr = sum((G[i, i] for i in range(size)), arb(0))
    return arb(max(upper(tr), 0.0)).sqrt()


def _part_norm(coef: np.ndarray, Gn: arb_mat, width: int) -> arb:
    """``sqrt(trace(coef (Gn kron I) coef'))``: the L2 norm of the part of a kernel on ``fhat - S g``."""
    if coef.size == 0 or width == 0:
        return arb(0)
    C = to_arb(coef)
    GI = arb_mat(Gn.nrows() * width, Gn.ncols() * width)
    for i in range(Gn.nrows()):
        for j in range(Gn.ncols()):
            for k in range(width):
                GI[i * width + k, j * width + k] = Gn[i, j]
    X = C * GI * C.transpose()
    tr = sum((X[i, i] for i in range(X.nrows())), arb(0))
    return arb(max(upper(tr), 0.0)).sqrt()


def segment_enclosure(seg, kernels: dict[str, Sequence[Sequence[Expr]]], K: np.ndarray) -> SegmentEnclosure:
    """The enclosed data of one segment of a certificate.

    ``seg`` has ``a, b, phi, f`` (expressions), ``S, T, M`` and ``coeffs`` (the float arrays the
    LMIs were built with); ``kernels`` maps A2, B2, C2, B5 to their formula matrices on the
    segment; ``K`` is the gain.
    """
    fhat = [*seg.phi, *seg.f]
    kappa, delta = len(fhat), len(seg.phi)
    G = gram_of(fhat, seg.a, seg.b)
    S = to_arb(seg.S)
    L = pinv(S)
    Gg = L * G * L.transpose()
    N = arb_mat(kappa, kappa, [1 if i == j else 0 for i in range(kappa) for j in range(kappa)]) - S * L
    Gn = N * G * N.transpose()
    F = arb_mat([[G[delta + i, delta + j] for j in range(len(seg.f))] for i in range(len(seg.f))])
    T = to_arb(seg.T)
    Ft = T * F * T.transpose()
    I_s = arb_mat(
        Gg.nrows(), Gg.ncols(), [1 if i == j else 0 for i in range(Gg.nrows()) for j in range(Gg.ncols())]
    )
    E = arb_mat(
        len(seg.f), kappa, [1 if j == delta + i else 0 for i in range(len(seg.f)) for j in range(kappa)]
    )
    return SegmentEnclosure(
        G=G,
        W=Gg.inv(),
        Wt=Ft.inv(),
        f_a=values_at(seg.f, seg.a),
        f_b=values_at(seg.f, seg.b),
        residuals=_residuals(seg, kernels, K, fhat, Gn, T, E),
        orthonormality=upper(frobenius2(Gg - I_s).sqrt()),
    )


def _residuals(seg, kernels, K: np.ndarray, fhat, Gn: arb_mat, T: arb_mat, E: arb_mat) -> Residuals:
    a, b = seg.a, seg.b
    n = len(kernels["A2"][0]) if kernels["A2"] else 0
    p = K.shape[0]
    knorm = float(np.linalg.norm(K)) * (1 + 1e-12) if K.size else 0.0

    def kernel_norm(name: str, width: int) -> float:
        coef = np.asarray(seg.coeffs[name], dtype=float)
        kernel = kernels[name]
        if coef.size == 0 or not kernel or width == 0:
            return 0.0
        values, exprs = _residual_values(kernel, coef, fhat, width)
        scale = float(np.abs(coef).max()) + 1.0
        total = l2(values, exprs, a, b, len(kernel) * width, scale) + _part_norm(coef, Gn, width)
        return upper(total)

    x = kernel_norm("A2", n) + kernel_norm("B2", p) * knorm
    z = kernel_norm("C2", n) + kernel_norm("B5", p) * knorm
    TE = T * E
    eta = _trace_sqrt(TE * Gn * TE.transpose())
    TM = T * to_arb(seg.M)
    m_res = l2(_m_residual_values(seg.f, seg.M, fhat), [*seg.f, *fhat], a, b, len(seg.f), 1.0)
    deta = upper(m_res) * _norm2_upper(T) + _trace_sqrt(TM * Gn * TM.transpose())
    return Residuals(x=x, z=z, eta=eta, deta=deta)


def _trace_sqrt(X: arb_mat) -> float:
    tr = sum((X[i, i] for i in range(X.nrows())), arb(0))
    return upper(arb(max(upper(tr), 0.0)).sqrt())


def _norm2_upper(A: arb_mat) -> float:
    """An upper bound of the spectral norm: the Frobenius norm."""
    return upper(frobenius2(A).sqrt())
