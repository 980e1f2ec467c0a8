"""Theorem 1: the conditions (33)-(35), built in the full coordinates of chi (24).

All blocks are re-derived from the functional (C.1) and the proof in
Appendix C (docs/derivation.md); the printed formulas (36)-(41) are the
special case r2 > r1 > 0 of what is built here.  The degenerate delay cases
are obtained by the merge congruence of :class:`delaysyn.lmi.layout.Layout`.

The builders work on numpy arrays and on cvxpy expressions alike, so the
certificate rebuilds exactly these matrices from the solver's numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from delaysyn.lmi.algebra import bmat, congruence, kron, sy, sym
from delaysyn.lmi.closed_loop import ClosedLoop
from delaysyn.lmi.supply import SupplyMatrices


def commutation(a: int, b: int) -> np.ndarray:
    """The permutation ``K`` with ``K (x kron g) = g kron x`` for x in R^a, g in R^b.

    In the paper's notation this is ``K_(b,a)`` (``K_(b,a) vec(B) = vec(B')`` for B of size b x a,
    since ``vec(g x') = x kron g``).
    """
    K = np.zeros((a * b, a * b))
    for i in range(a):
        for j in range(b):
            K[j * a + i, i * b + j] = 1.0
    return K


@dataclass
class Variables:
    """The decision matrices of Theorem 1 (None where the delay case has none).

    P : the (n + rho) square matrix [[P1, P2], [P2', P3]] of (33), rho = (d1 + d2) n
    Q1, R1 : n x n, near segment (absent when r1 = 0)
    Q2, R2, Y : n x n, far segment (absent when r1 = r2)
    """

    P: Any
    Q1: Any = None
    R1: Any = None
    Q2: Any = None
    R2: Any = None
    Y: Any = None

    def as_dict(self) -> dict[str, Any]:
        return {k: v for k, v in vars(self).items() if v is not None}


def R2_block(v: Variables) -> Any:
    """[[R2, Y], [Y', R2]] of (34)."""
    return bmat([[v.R2, v.Y], [v.Y.T, v.R2]])


def psi(cl: ClosedLoop, K: Any, v: Variables, J: SupplyMatrices) -> Any:
    """Psi of (36) in full coordinates: dV/dt - s(z, w) <= chi' (Psi - Sigma' Jt' J1^-1 Jt Sigma) chi.

    Built term by term from (C.3) with the bounds (C.8)-(C.9):

    * ``Sy(H_eta' P D_eta)`` with ``D_eta = [x_dot(K); F_hat]``: the derivative of eta' P eta;
    * ``x(t)'(Q1 + r1 R1)x(t) - x(t-r1)'(Q1 - Q2 - r3 R2)x(t-r1) - x(t-r2)' Q2 x(t-r2)``;
    * ``-xi1' (I kron R1) xi1`` (C.8) and ``-[xi2; xi3]' R_hat [xi2; xi3]`` (C.9);
    * ``-Sy(w' J2' Sigma)`` and ``-w' J3 w`` from the supply rate (32).
    """
    lay, n = cl.layout, cl.n
    r1, r2 = cl.dec.r1, cl.dec.r2
    D_eta = bmat([[cl.x_dot(K)], [cl.F_hat]]) if cl.rho else cl.x_dot(K)
    Ex0, Ex1, Ex2 = lay.E("x0"), lay.E("x1"), lay.E("x2")
    terms = []  # every term but P's, added in this order (and P's last: on affine unknowns, one pass)
    if lay.has_near:
        terms += [congruence(Ex0, v.Q1 + r1 * v.R1), -congruence(Ex1, v.Q1)]
        terms.append(-congruence(lay.E("xi1"), kron(np.eye(cl.near.s), v.R1)))
    if lay.has_far:
        terms += [congruence(Ex1, v.Q2 + (r2 - r1) * v.R2), -congruence(Ex2, v.Q2)]
        s2 = cl.far.s
        # (C.9) with Lemma 6: the inequality is stated for int (I_n kron g) x; xi = int (g kron I_n) x
        # = Kc int (I_n kron g) x with Kc = commutation(n, s2).  Hence
        # R_hat = (Kc + Kc) ([R2 Y; Y' R2] kron I_s2) (Kc + Kc)'.
        Kc = np.kron(np.eye(2), commutation(n, s2))
        E23 = np.vstack([lay.E("xi2"), lay.E("xi3")])
        terms.append(-congruence(Kc.T @ E23, kron_right(R2_block(v), s2)))
    if lay.dim("w"):
        Ew = lay.E("w")
        if J.m:
            terms.append(-sy(Ew.T @ J.J2.T @ cl.z(K)))
        terms.append(-congruence(Ew, J.J3))
    out = sy(cl.H_eta.T @ v.P @ D_eta)  # P has no constant part: adding it last changes no number
    if not terms:
        return out
    rest = terms[0]
    for t in terms[1:]:
        rest = rest + t
    return out + rest


def kron_right(X: Any, k: int) -> Any:
    """``X kron I_k`` for a numeric or symbolic ``X``."""
    from delaysyn.lmi.algebra import is_symbolic

    if not is_symbolic(X):
        return np.kron(X, np.eye(k))
    # X kron I_k = Kperm (I_k kron X) Kperm' with the commutation permutation
    a = X.shape[0]
    Kp = commutation(a, k)  # Kp (x kron g) = g kron x
    return Kp.T @ kron(np.eye(k), X) @ Kp


def lmi_33(cl: ClosedLoop, v: Variables) -> Any:
    """(33): P + (O_n + [I_d1 kron Q1] + [I_d2 kron Q2]) > 0 (must be positive definite)."""
    n = cl.n
    blocks = [np.zeros((n, n))]
    if cl.near is not None:
        blocks.append(kron(np.eye(cl.d1), v.Q1))
    if cl.far is not None:
        blocks.append(kron(np.eye(cl.d2), v.Q2))
    sizes = [b.shape[0] for b in blocks]
    rows = []
    for i, b in enumerate(blocks):
        rows.append([b if i == j else np.zeros((sizes[i], sizes[j])) for j in range(len(blocks))])
    return sym(v.P + bmat(rows))


def lmi_35(cl: ClosedLoop, K: Any, v: Variables, J: SupplyMatrices) -> Any:
    """(35): [[T' Psi T, T' Sigma' Jt'], [Jt Sigma T, J1]] < 0 (must be negative definite).

    ``T`` is the merge matrix of the layout (identity in the general case).
    """
    T = cl.layout.T
    Psi_r = congruence(T, psi(cl, K, v, J))
    if J.m == 0:
        return sym(Psi_r)
    off = J.Jt @ cl.z(K) @ T
    return sym(bmat([[Psi_r, off.T], [off, J.J1]]))


def conditions(cl: ClosedLoop, K: Any, v: Variables, J: SupplyMatrices) -> dict[str, tuple[Any, int]]:
    """All matrix conditions of Theorem 1 as ``{name: (matrix, sign)}``.

    ``sign = +1`` means the matrix must be positive definite, ``-1`` negative
    definite.  The non-strict conditions (34) are imposed and checked as
    strict ones with the same margin (a slightly smaller feasible set, and a
    certificate that does not depend on the sign of a round-off).
    """
    out: dict[str, tuple[Any, int]] = {"(33)": (lmi_33(cl, v), +1)}
    if cl.near is not None:
        out["(34) Q1"] = (sym(v.Q1), +1)
        out["(34) R1"] = (sym(v.R1), +1)
    if cl.far is not None:
        out["(34) Q2"] = (sym(v.Q2), +1)
        out["(34) [R2 Y; * R2]"] = (sym(R2_block(v)), +1)
    out["(35)"] = (lmi_35(cl, K, v, J), -1)
    return out


def variable_shapes(cl: ClosedLoop) -> dict[str, tuple[int, int, bool]]:
    """Name -> (rows, cols, symmetric) of the decision matrices of Theorem 1 for this delay case."""
    n = cl.n
    out = {"P": (n + cl.rho, n + cl.rho, True)}
    if cl.near is not None:
        out.update(Q1=(n, n, True), R1=(n, n, True))
    if cl.far is not None:
        out.update(Q2=(n, n, True), R2=(n, n, True), Y=(n, n, False))
    return out


def variables_from(values: dict[str, Any]) -> Variables:
    """A :class:`Variables` from a name -> matrix mapping (numeric or symbolic)."""
    return Variables(**{k: values[k] for k in ("P", "Q1", "R1", "Q2", "R2", "Y") if k in values})


def make_cvx_variables(cl: ClosedLoop) -> dict[str, Any]:
    import cvxpy as cp

    out = {}
    for name, (r, c, symmetric) in variable_shapes(cl).items():
        out[name] = cp.Variable((r, c), symmetric=symmetric, name=name)
    return out
