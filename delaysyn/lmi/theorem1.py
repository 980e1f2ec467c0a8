"""Theorem 1: the conditions (33)-(35), built in the full coordinates of chi (24).

All blocks are re-derived from the functional (C.1) and the proof in
Appendix C (docs/derivation.md); the printed formulas (36)-(41) are the
special case r2 > r1 > 0 of what is built here.  The degenerate delay cases
are obtained by the merge congruence of :class:`delaysyn.lmi.layout.Layout`.

The builders work on numpy arrays and on cvxpy expressions alike, so the
certificate rebuilds exactly these matrices from the solver's numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delaysyn.lmi.algebra import bmat, congruence, kron, sy, sym
from delaysyn.lmi.closed_loop import ClosedLoop
from delaysyn.lmi.layout import break_slot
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


#: The decision matrices of the paper's model; the others live in :attr:`Variables.extra`.
BASE_NAMES = ("P", "Q1", "R1", "Q2", "R2", "Y")


@dataclass
class Variables:
    """The decision matrices of Theorem 1 (None where the delay case has none).

    P : the (n + rho) square matrix [[P1, P2], [P2', P3]] of (33), rho = (r_1 + ... + r_v) n
    Q1, R1 : n x n, the one fixed segment [-r1, 0] (absent when r1 = 0 or when there are several)
    Q2, R2, Y : n x n, the variable segment (absent when r1 = r2)
    extra : the matrices beyond the paper's model, by name (:func:`fixed_names`,
        :func:`derivative_names`): ``Q1_j, R1_j`` of fixed segment j when there are several,
        and the x'(t) terms ``Z1`` (or ``Z1_j``), ``Z2``, ``U2`` of the point delays
    """

    P: Any
    Q1: Any = None
    R1: Any = None
    Q2: Any = None
    R2: Any = None
    Y: Any = None
    extra: dict[str, Any] = field(default_factory=dict)

    def get(self, name: str) -> Any:
        """The matrix called ``name`` (None when absent)."""
        return getattr(self, name) if name in BASE_NAMES else self.extra.get(name)

    def as_dict(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in BASE_NAMES if getattr(self, k) is not None}
        return {**out, **self.extra}


def fixed_names(j: int, k: int) -> tuple[str, str]:
    """The names of Q and R of fixed segment ``j`` (1-based) of ``k``."""
    return ("Q1", "R1") if k == 1 else (f"Q1_{j}", f"R1_{j}")


def derivative_names(cl: ClosedLoop) -> list[str]:
    """The names of the x'(t) terms' matrices (none without point delays)."""
    if not cl.derivative_terms:
        return []
    k = cl.layout.k
    out = ["Z1" if k == 1 else f"Z1_{j}" for j in range(1, k + 1)]
    if cl.far is not None:
        out += ["Z2", "U2"] if cl.layout.xr else ["Z2"]
    return out


def is_unknown_name(name: str) -> bool:
    """Whether ``name`` is a decision matrix of Theorem 1 (a base name or an extra one)."""
    return name in BASE_NAMES or name.startswith(("Q1_", "R1_", "Z1", "Z2", "U2"))


def R2_block(v: Variables) -> Any:
    """[[R2, Y], [Y', R2]] of (34)."""
    return bmat([[v.R2, v.Y], [v.Y.T, v.R2]])


def U2_block(v: Variables) -> Any:
    """[[Z2, U2], [U2', Z2]]: the reciprocally convex combination of the x'(t) term on [-r2, -r1]."""
    Z2, U2 = v.get("Z2"), v.get("U2")
    return bmat([[Z2, U2], [U2.T, Z2]])


def psi(cl: ClosedLoop, K: Any, v: Variables, J: SupplyMatrices, K0: Any = None) -> Any:
    """Psi of (36) in full coordinates: dV/dt - s(z, w) <= chi' (Psi - Sigma' Jt' J1^-1 Jt Sigma) chi.

    Built term by term from (C.3) with the bounds (C.8)-(C.9), summed over the segments:

    * ``Sy(H_eta' P D_eta)`` with ``D_eta = [x_dot(K); F_hat]``: the derivative of eta' P eta;
    * on each fixed segment [-h_j, -h_(j-1)] of width w_j:
      ``x(t-h_(j-1))'(Q_j + w_j R_j)x(t-h_(j-1)) - x(t-h_j)' Q_j x(t-h_j) - xi_j' (I kron R_j) xi_j`` (C.8);
    * on [-r2, -r1]: ``x(t-r1)'(Q2 + (r2-r1) R2)x(t-r1) - x(t-r2)' Q2 x(t-r2)`` and
      ``-[xi2; xi3]' R_hat [xi2; xi3]`` (C.9);
    * with point delays, the x'(t) terms (:func:`derivative_terms`);
    * ``-Sy(w' J2' Sigma)`` and ``-w' J3 w`` from the supply rate (32).

    ``K0`` is the point at which a symbolic K is linearised in the x'(t) term (quadratic in K):
    only the dual gradient of the direct synthesis builds (35) on a symbolic K with point delays.
    """
    lay, n = cl.layout, cl.n
    r1, r2 = cl.dec.r1, cl.dec.r2
    x_dot = cl.x_dot(K)
    D_eta = bmat([[x_dot], [cl.F_hat]]) if cl.rho else x_dot
    terms = []  # every term but P's, added in this order (and P's last: on affine unknowns, one pass)
    k = lay.k
    h = (0.0, *cl.dec.breaks)
    for j, (slot, sf) in enumerate(cl.fixed_slots(), start=1):
        Q, R = (v.get(name) for name in fixed_names(j, k))
        E_in, E_out = lay.E(break_slot(j - 1, k)), lay.E(break_slot(j, k))
        terms += [congruence(E_in, Q + (h[j] - h[j - 1]) * R), -congruence(E_out, Q)]
        terms.append(-congruence(_weighted(sf, lay.E(slot), n), kron(np.eye(sf.s), R)))
    if lay.has_far:
        terms += [congruence(lay.E("x1"), v.Q2 + (r2 - r1) * v.R2), -congruence(lay.E("x2"), v.Q2)]
        s2 = cl.far.s
        # (C.9) with Lemma 6: the inequality is stated for int (I_n kron g) x; xi = int (g kron I_n) x
        # = Kc int (I_n kron g) x with Kc = commutation(n, s2).  Hence
        # R_hat = (Kc + Kc) ([R2 Y; Y' R2] kron I_s2) (Kc + Kc)'.
        Kc = np.kron(np.eye(2), commutation(n, s2))
        E23 = np.vstack([lay.E("xi2"), lay.E("xi3")])
        terms.append(-congruence(_weighted_zeta(cl.far, Kc.T @ E23, 2 * n), kron_right(R2_block(v), s2)))
    if cl.derivative_terms:
        terms += derivative_terms(cl, K, v, x_dot, K0)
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


def _weighted(sf: Any, E: np.ndarray, n: int) -> np.ndarray:
    """``(L' kron I_n) E``: with it ``E' (I kron R) E`` becomes ``E' (W kron R) E``, W = L L' (Lemma 5)."""
    return E if sf.L is None else np.kron(sf.L.T, np.eye(n)) @ E


def _weighted_zeta(sf: Any, E: np.ndarray, m: int) -> np.ndarray:
    """``(I_m kron L') E`` in the zeta = int (I_n kron g) x ordering: ``R_hat kron W`` (Lemma 6)."""
    return E if sf.L is None else np.kron(np.eye(m), sf.L.T) @ E


def derivative_terms(cl: ClosedLoop, K: Any, v: Variables, x_dot: Any, K0: Any = None) -> list[Any]:
    """The x'(t) terms of the functional for point delays (docs/derivation.md, "Segments and point delays").

    ``V_Z = sum_j w_j int_{-h_j}^{-h_(j-1)} int_{t+theta}^t x'(s)' Z_j x'(s) ds dtheta
    + (r2 - r1) int_{-r2}^{-r1} int_{t+theta}^t x'(s)' Z2 x'(s) ds dtheta`` has the derivative
    ``x'(t)' (sum_j w_j^2 Z_j + (r2 - r1)^2 Z2) x'(t)`` minus the integrals, bounded by Jensen's
    inequality on each fixed segment, ``-(x(t-h_(j-1)) - x(t-h_j))' Z_j (...)``, and on the two
    halves of [-r2, -r1] split at r(t) by the reciprocally convex combination
    ``-[x(t-r1) - x(t-r(t)); x(t-r(t)) - x(t-r2)]' [[Z2, U2], [U2', Z2]] [...]``.
    """
    from delaysyn.errors import DelaysynError
    from delaysyn.lmi.algebra import is_affine, is_ball, is_cvxpy

    lay, k = cl.layout, cl.layout.k
    h = (0.0, *cl.dec.breaks)
    terms, weights = [], []
    for j, name in enumerate(derivative_names(cl)[:k], start=1):
        Z = v.get(name)
        E = lay.E(break_slot(j - 1, k)) - lay.E(break_slot(j, k))
        terms.append(-congruence(E, Z))
        weights.append((h[j] - h[j - 1]) ** 2 * Z)
    if lay.has_far:
        if lay.xr:
            E = np.vstack([lay.E("x1") - lay.E("xr"), lay.E("xr") - lay.E("x2")])
            terms.append(-congruence(E, U2_block(v)))
        else:
            terms.append(-congruence(lay.E("x1") - lay.E("x2"), v.get("Z2")))
        weights.append((cl.dec.r2 - cl.dec.r1) ** 2 * v.get("Z2"))
    Zsum = weights[0]
    for w in weights[1:]:
        Zsum = Zsum + w
    if is_ball(K) or is_ball(x_dot):  # the certificate's rebuild: every product a rounding ball
        terms.append(x_dot.T @ Zsum @ x_dot)
    elif not (is_affine(K) or is_cvxpy(K)):
        terms.append(congruence(x_dot, Zsum))
    elif K0 is not None:  # the tangent of x'Zx at K0: exact value and gradient there
        x0 = cl.x_dot(np.asarray(K0, dtype=float))
        terms.append(sy(x0.T @ Zsum @ x_dot) - congruence(x0, Zsum))
    else:
        raise DelaysynError(
            "Theorem 2 and Algorithm 1 need the closed loop affine in K, which the x'(t) terms of "
            "point delays are not; use synthesis method direct"
        )
    return terms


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
    """(33): P + (O_n + [I_r1 kron Q1] + ... + [I_r2 kron Q2]) > 0 (must be positive definite)."""
    n = cl.n
    blocks = [np.zeros((n, n))]
    k = cl.layout.k
    for j, sf in enumerate(cl.fixed, start=1):
        blocks.append(kron(np.eye(sf.r), v.get(fixed_names(j, k)[0])))
    if cl.far is not None:
        blocks.append(kron(np.eye(cl.d2), v.Q2))
    sizes = [b.shape[0] for b in blocks]
    rows = []
    for i, b in enumerate(blocks):
        rows.append([b if i == j else np.zeros((sizes[i], sizes[j])) for j in range(len(blocks))])
    return sym(v.P + bmat(rows))


def lmi_35(cl: ClosedLoop, K: Any, v: Variables, J: SupplyMatrices, K0: Any = None) -> Any:
    """(35): [[T' Psi T, T' Sigma' Jt'], [Jt Sigma T, J1]] < 0 (must be negative definite).

    ``T`` is the merge matrix of the layout (identity in the general case).
    """
    T = cl.layout.T
    Psi_r = congruence(T, psi(cl, K, v, J, K0))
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
    k = cl.layout.k
    for j in range(1, k + 1):
        for name in fixed_names(j, k):
            out[f"(34) {name}"] = (sym(v.get(name)), +1)
    if cl.far is not None:
        out["(34) Q2"] = (sym(v.Q2), +1)
        out["(34) [R2 Y; * R2]"] = (sym(R2_block(v)), +1)
    for name in derivative_names(cl):
        if name == "U2":
            out["(34) [Z2 U2; * Z2]"] = (sym(U2_block(v)), +1)
        elif not (name == "Z2" and cl.layout.xr):
            out[f"(34) {name}"] = (sym(v.get(name)), +1)
    out["(35)"] = (lmi_35(cl, K, v, J), -1)
    return out


def variable_shapes(cl: ClosedLoop) -> dict[str, tuple[int, int, bool]]:
    """Name -> (rows, cols, symmetric) of the decision matrices of Theorem 1 for this delay case."""
    n = cl.n
    out = {"P": (n + cl.rho, n + cl.rho, True)}
    k = cl.layout.k
    for j in range(1, k + 1):
        Q, R = fixed_names(j, k)
        out.update({Q: (n, n, True), R: (n, n, True)})
    if cl.far is not None:
        out.update(Q2=(n, n, True), R2=(n, n, True), Y=(n, n, False))
    for name in derivative_names(cl):
        out[name] = (n, n, name != "U2")
    return out


def variables_from(values: dict[str, Any]) -> Variables:
    """A :class:`Variables` from a name -> matrix mapping (numeric or symbolic)."""
    base = {k: values[k] for k in BASE_NAMES if k in values}
    extra = {k: v for k, v in values.items() if k not in BASE_NAMES and is_unknown_name(k)}
    return Variables(**base, extra=extra)


def make_cvx_variables(cl: ClosedLoop) -> dict[str, Any]:
    import cvxpy as cp

    out = {}
    for name, (r, c, symmetric) in variable_shapes(cl).items():
        out[name] = cp.Variable((r, c), symmetric=symmetric, name=name)
    return out
