"""Theorem 1's conditions (33)-(35) rebuilt from a certificate in ball arithmetic.

An implementation of docs/derivation.md ("Notation" .. "Segments and point delays") that shares
no code with the solver's builders: the derivative of the functional (C.1), summed over the
segments, with Lemma 5 on every fixed segment, Lemma 6 on the variable one, the x'(t) terms of
point delays (Jensen, and the reciprocally convex combination at r(t)), the supply rate (32) and
its Schur complement, and the merge of the degenerate delay cases.  Every matrix is an
``arb_mat`` that contains the condition evaluated in exact arithmetic on the certificate's
numbers (and on the balls of ``weights``).

``weights`` (optional; an object or a mapping with ``W``, ``Wt``, ``f_a``, ``f_b``, each a list
or a dict by segment index ``i`` of the certificate's segments, None or absent for the default):

* ``W[i]`` (s_i x s_i) replaces the identity of Lemma 5, ``-xi' (W kron R_j) xi`` on a fixed segment,
  and of Lemma 6 on the variable segment, ``[R2 Y; Y' R2] kron W`` in the ordering of
  ``zeta = int (I_n kron g) x``;
* ``Wt[i]`` (r_i x r_i) replaces the identity of (33)'s ``I_r kron Q`` block of segment i;
* ``f_a[i]``, ``f_b[i]`` replace the stored f(a), f(b) in F_hat.
"""

from __future__ import annotations

from typing import Any

from flint import arb, arb_mat

from delaysyn.errors import DelaysynError
from delaysyn.model import Problem
from delaysyn.proof import balls as B
from delaysyn.proof.certificate_file import Certificate
from delaysyn.proof.closed_loop import Loop, build_loop, check_sizes, weight_at, weight_field, x_slot, xi_slot


def fixed_names(j: int, k: int) -> tuple[str, str, str]:
    """Q, R and Z of fixed segment ``j`` (1-based) of ``k``."""
    return ("Q1", "R1", "Z1") if k == 1 else (f"Q1_{j}", f"R1_{j}", f"Z1_{j}")


def _matrix(cert: Certificate, name: str, size: int) -> arb_mat:
    """The decision matrix ``name`` (size x size) of the certificate as a ball."""
    if name not in cert.values:
        raise DelaysynError("missing", file=cert.file, field=name)
    X = cert.values[name]
    if X.shape != (size, size):
        raise DelaysynError(f"has shape {X.shape}, expected {size} x {size}", file=cert.file, field=name)
    return B.mat(X)


def _weight(weights: Any, key: str, i: int, size: int) -> arb_mat:
    """``weights.key[i]`` as a ball (size x size), the identity when not given."""
    given = weight_at(weight_field(weights, key), i)
    if given is None:
        return B.eye(size)
    W = B.mat(given)
    if B.shape(W) != (size, size):
        raise DelaysynError(f"weights {key}[{i}] has shape {B.shape(W)}, expected {size} x {size}")
    return W


def _supply(problem: Problem, cert: Certificate, q: int) -> dict[str, Any]:
    """J1, Jt, J2, J3 of (32) as balls, and m (0: no output in the supply rate)."""
    m = problem.m if q else 0
    sup = problem.supply
    if sup.kind == "l2_gain":
        if not (m and q):
            return {"m": 0}
        if cert.mu is None:
            raise DelaysynError("missing (gamma^2 of the L2 gain)", file=cert.file, field="mu")
        J3 = B.eye(q) * arb(cert.mu)
        return {"m": m, "J1": -B.eye(m), "Jt": B.eye(m), "J2": B.zeros(m, q), "J3": J3}
    return {"m": m, **{k: B.mat(getattr(sup, k)) for k in ("J1", "Jt", "J2", "J3")}}


def _width(seg: Any) -> arb:
    return arb(seg.cert.b) - arb(seg.cert.a)


def _segment_terms(loop: Loop, V: dict[str, arb_mat], weights: Any) -> list[arb_mat]:
    """The integral terms (C.3) with Lemma 5 (C.8) per fixed segment and Lemma 6 (C.9) on the variable one."""
    chi, k = loop.chi, loop.chi.k
    terms = []
    for j, sb in enumerate(loop.fixed, start=1):
        Qn, Rn, _ = fixed_names(j, k)
        Q, R = V[Qn], V[Rn]
        E_in, E_out = chi.E(x_slot(j - 1, k)), chi.E(x_slot(j, k))
        terms.append(B.congruence(E_in, Q + R * _width(sb)))
        terms.append(-B.congruence(E_out, Q))
        W = _weight(weights, "W", j - 1, sb.s)
        terms.append(-B.congruence(chi.E(xi_slot(j, k)), B.kron(W, R)))
    if loop.far is not None:
        far, i = loop.far, len(loop.fixed)
        terms.append(B.congruence(chi.E("x1"), V["Q2"] + V["R2"] * _width(far)))
        terms.append(-B.congruence(chi.E("x2"), V["Q2"]))
        R_hat = _pair(V["R2"], V["Y"])
        W = _weight(weights, "W", i, far.s)
        terms.append(-B.congruence(chi.zeta(("xi2", "xi3"), far.s), B.kron(R_hat, W)))
    return terms


def _derivative_terms(loop: Loop, V: dict[str, arb_mat], has_xr: bool) -> list[arb_mat]:
    """The x'(t) terms of point delays: Jensen per fixed segment, the reciprocal combination at r(t)."""
    chi, k = loop.chi, loop.chi.k
    terms, Zsum = [], None
    for j, sb in enumerate(loop.fixed, start=1):
        Z = V[fixed_names(j, k)[2]]
        D = chi.E(x_slot(j - 1, k)) - chi.E(x_slot(j, k))
        terms.append(-B.congruence(D, Z))
        w = _width(sb)
        Zsum = Z * (w * w) if Zsum is None else Zsum + Z * (w * w)
    if loop.far is not None:
        Z2 = V["Z2"]
        if has_xr:
            D = B.vstack([chi.E("x1") - chi.E("xr"), chi.E("xr") - chi.E("x2")])
            terms.append(-B.congruence(D, _pair(Z2, V["U2"])))
        else:
            terms.append(-B.congruence(chi.E("x1") - chi.E("x2"), Z2))
        w = _width(loop.far)
        Zsum = Z2 * (w * w) if Zsum is None else Zsum + Z2 * (w * w)
    terms.append(B.congruence(loop.x_dot, Zsum))
    return terms


def _psi(problem: Problem, loop: Loop, V: dict[str, arb_mat], J: dict[str, Any], weights: Any) -> arb_mat:
    """Psi in full coordinates: dV/dt - s(z, w) <= chi' (Psi - Sigma' Jt' J1^-1 Jt Sigma) chi."""
    chi = loop.chi
    D_eta = B.vstack([loop.x_dot, loop.F_hat]) if loop.rho else loop.x_dot
    psi = B.sy(loop.H_eta.transpose() * V["P"] * D_eta)  # d/dt eta' P eta
    for term in _segment_terms(loop, V, weights):
        psi = psi + term
    if problem.point_delays:
        for term in _derivative_terms(loop, V, chi.xr):
            psi = psi + term
    if chi.dim("w"):
        Ew = chi.E("w")
        if J["m"]:
            psi = psi - B.sy(Ew.transpose() * J["J2"].transpose() * loop.z)
        psi = psi - B.congruence(Ew, J["J3"])
    return psi


def _names(loop: Loop, has_points: bool) -> list[str]:
    """The decision matrices of this delay structure (n x n ones; P apart)."""
    k, out = loop.chi.k, []
    for j in range(1, k + 1):
        Q, R, Z = fixed_names(j, k)
        out += [Q, R] + ([Z] if has_points else [])
    if loop.far is not None:
        out += ["Q2", "R2", "Y"] + (["Z2"] if has_points else [])
        out += ["U2"] if has_points and loop.chi.xr else []
    return out


def conditions(problem: Problem, cert: Certificate, weights: Any = None) -> dict[str, tuple[arb_mat, int]]:
    """Every condition of Theorem 1 as ``{name: (ball matrix, sign)}``, in the solver's names and order.

    ``sign`` +1: must be positive definite, -1: negative definite.  The names are ``(33)``,
    ``(34) Q1``, ``(34) R1`` (``Q1_j``, ``R1_j`` per fixed segment when there are several),
    ``(34) Q2``, ``(34) [R2 Y; * R2]``, with point delays ``(34) Z1`` (``Z1_j``), ``(34) Z2`` or
    ``(34) [Z2 U2; * Z2]``, and ``(35)``.  (35) is in the reduced coordinates of chi.

    Raises
    ------
    DelaysynError
        A decision matrix, mu or an array of the certificate missing or of the wrong size.
    """
    with B.precision():
        check_sizes(problem, cert)
        loop = build_loop(problem, cert, weights)
        return _conditions(problem, cert, loop, weights)


def _pair(X: arb_mat, Y: arb_mat) -> arb_mat:
    """``[X Y; Y' X]``."""
    return B.block([[X, Y], [Y.transpose(), X]])


def _conditions(
    problem: Problem, cert: Certificate, loop: Loop, weights: Any
) -> dict[str, tuple[arb_mat, int]]:
    n, k, chi = problem.n, loop.chi.k, loop.chi
    has_points = bool(problem.point_delays)
    V = {name: _matrix(cert, name, n) for name in _names(loop, has_points)}
    V["P"] = _matrix(cert, "P", n + loop.rho)
    J = _supply(problem, cert, chi.dim("w"))
    # (33): P + diag(0_n, Wt_1 kron Q_1, ..., Wt_v kron Q2)
    diag = [B.zeros(n, n)]
    for j, sb in enumerate(loop.fixed, start=1):
        diag.append(B.kron(_weight(weights, "Wt", j - 1, sb.r), V[fixed_names(j, k)[0]]))
    if loop.far is not None:
        diag.append(B.kron(_weight(weights, "Wt", len(loop.fixed), loop.far.r), V["Q2"]))
    out = {"(33)": (B.sym(V["P"] + B.block_diag(diag)), +1)}
    for j in range(1, k + 1):
        for name in fixed_names(j, k)[:2]:
            out[f"(34) {name}"] = (B.sym(V[name]), +1)
    if loop.far is not None:
        out["(34) Q2"] = (B.sym(V["Q2"]), +1)
        out["(34) [R2 Y; * R2]"] = (B.sym(_pair(V["R2"], V["Y"])), +1)
    if has_points:
        for j in range(1, k + 1):
            name = fixed_names(j, k)[2]
            out[f"(34) {name}"] = (B.sym(V[name]), +1)
        if loop.far is not None and chi.xr:
            out["(34) [Z2 U2; * Z2]"] = (B.sym(_pair(V["Z2"], V["U2"])), +1)
        elif loop.far is not None:
            out["(34) Z2"] = (B.sym(V["Z2"]), +1)
    T = chi.merge()
    psi_r = B.congruence(T, _psi(problem, loop, V, J, weights))
    if J["m"]:
        off = J["Jt"] * loop.z * T
        psi_r = B.block([[psi_r, off.transpose()], [off, J["J1"]]])
    out["(35)"] = (B.sym(psi_r), -1)
    return out
