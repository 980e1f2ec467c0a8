"""The verified certificate: every LMI rebuilt in numpy from the solver's numbers.

A result is ``certified`` only if every strict condition holds with its
smallest (signed) eigenvalue above the tolerance below; a solver that says
"optimal" with a violated condition gives ``unverified``.

An infeasibility claim is re-checked the same way on the dual side (:func:`farkas`): a
claimed Farkas certificate is projected, corrected and evaluated with bounded rounding
errors, and ``infeasible`` is reported only when it proves that no x of size up to
``X_BOUND_MIN`` satisfies the LMIs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from delaysyn.blas import single_thread

#: Eigenvalues must clear this multiple of eps * size * ||M||_2 (the size of the
#: rounding errors in forming M and in its eigenvalues) to count as definite.
EIG_SAFETY = 64.0


@dataclass(frozen=True)
class Certificate:
    """Smallest signed eigenvalue of each condition (positive = satisfied) and the verdict."""

    margins: dict[str, float]
    tolerances: dict[str, float]

    @property
    def ok(self) -> bool:
        return all(self.margins[k] > self.tolerances[k] for k in self.margins)

    @property
    def worst(self) -> tuple[str, float] | None:
        if not self.margins:
            return None
        k = min(self.margins, key=lambda k: self.margins[k] - self.tolerances[k])
        return k, self.margins[k]


def definiteness(M: np.ndarray, sign: int) -> tuple[float, float]:
    """(smallest eigenvalue of sign*M, tolerance) for a numeric symmetric matrix M."""
    M = np.asarray(M, dtype=float)
    if M.size == 0:
        return np.inf, 0.0
    if not np.all(np.isfinite(M)):
        return -np.inf, 0.0
    S = sign * (M + M.T) / 2
    lam = np.linalg.eigvalsh(S)
    norm = max(abs(lam[0]), abs(lam[-1]))
    tol = EIG_SAFETY * np.finfo(float).eps * M.shape[0] * max(norm, 1e-300)
    return float(lam[0]), float(tol)


def check(
    build: Callable[[dict[str, Any]], dict[str, tuple[Any, int]]], values: dict[str, Any]
) -> Certificate:
    """Rebuild the conditions with ``build(values)`` (numpy) and check each one."""
    margins, tols = {}, {}
    for name, (M, sign) in build(values).items():
        lam, tol = definiteness(M, sign)
        margins[name], tols[name] = lam, tol
    return Certificate(margins=margins, tolerances=tols)


# -- infeasibility: a Farkas certificate ----------------------------------------------------

#: A Farkas certificate is accepted when it proves that no x with ``||x~||_inf <= X_BOUND_MIN``
#: satisfies the LMIs, x~ in the units of the normalised problem (:func:`farkas`; docs/solvers.md).
X_BOUND_MIN = 1e8
#: Rounds of (least-norm correction, projection onto the PSD cone) on a claimed certificate.
FARKAS_ROUNDS = 30


@dataclass(frozen=True)
class Farkas:
    """The re-checked Farkas certificate of "no x with F0 + sum_k x_k F_k >= margin I".

    ``Z = L L'`` (block diagonal, so positive semidefinite by construction, trace ~1);
    ``objective`` is an upper bound on ``<F0, Z> - margin tr Z`` and ``residual`` on
    ``sum_k |<F_k, Z>|`` in exact arithmetic, for the floating-point ``F``.  Every x with
    ``||x||_inf <= x_bound = -objective / residual`` then violates the LMIs:
    ``<F(x) - margin I, Z> <= objective + ||x||_inf residual < 0``, while a PSD
    ``F(x) - margin I`` would give ``>= 0``.  ``x_bound_normalised`` is the same statement
    in the units of the normalised problem: every ``F_k`` and the constant term
    ``F0 - margin I`` scaled to unit Frobenius norm (``x~_k = x_k ||F_k|| / ||F0 - margin I||``).
    """

    objective: float
    residual: float
    x_bound: float
    x_bound_normalised: float
    min_eig: float  # smallest eigenvalue of Z after the last equality correction, relative to ||Z||
    source: str = ""

    @property
    def verified(self) -> bool:
        return self.objective < 0 and self.x_bound_normalised >= X_BOUND_MIN

    def to_dict(self) -> dict[str, Any]:
        """The JSON view (``farkas`` in an analysis result)."""
        return {
            "objective": self.objective,
            "residual": self.residual,
            "x_bound": self.x_bound,
            "x_bound_normalised": self.x_bound_normalised,
            "min_eig": self.min_eig,
            "verified": self.verified,
            "source": self.source,
        }


def _psd_factor(Z: np.ndarray) -> np.ndarray:
    """``L`` with ``L L'`` the projection of the symmetric part of ``Z`` onto the PSD cone."""
    w, V = np.linalg.eigh((Z + Z.T) / 2)
    keep = w > 0
    return V[:, keep] * np.sqrt(w[keep])


def _corrector(F: list[np.ndarray]) -> Callable[[list[np.ndarray]], list[np.ndarray]]:
    """``Z -> Z - dZ`` with ``dZ`` of least Frobenius norm such that ``<F_k, Z - dZ> = 0`` for every k."""
    B = np.hstack([f.reshape(f.shape[0], -1) for f in F])  # row k: vec of F_k over all blocks
    Q = np.linalg.qr(B.T)[0] if B.size else np.zeros((0, 0))  # (on the range of B', dZ = Q Q' vec Z)
    sizes = [f.shape[1] for f in F]

    def correct(Z: list[np.ndarray]) -> list[np.ndarray]:
        z = np.concatenate([zb.ravel() for zb in Z])
        dz = Q @ (Q.T @ z) if Q.size else np.zeros_like(z)
        out, o = [], 0
        for zb, k in zip(Z, sizes, strict=True):
            d = dz[o : o + k * k].reshape(k, k)
            out.append(zb - (d + d.T) / 2)
            o += k * k
        return out

    return correct


def _inner_bound(A: np.ndarray, L: np.ndarray, LL: np.ndarray, Labs: np.ndarray) -> tuple[float, float]:
    """``<A, L L'>`` from the rounded product ``LL = fl(L L')``, and a bound on its error.

    ``|fl(L L') - L L'| <= g_r |L| |L|'`` elementwise (``g_r = r u / (1 - r u)``, r the
    columns of L); each product ``a_ij (LL)_ij`` is rounded once and ``math.fsum`` adds them
    exactly before the last rounding.  So ``|<A, L L'> - value| <= err``.
    """
    u = np.finfo(float).eps / 2
    g = L.shape[1] * u / (1 - L.shape[1] * u)
    p = (A * LL).ravel()
    value = math.fsum(p)
    err = g * math.fsum(np.abs(A * Labs).ravel()) + u * (math.fsum(np.abs(p)) + abs(value))
    return value, err * (1 + 8 * u)


@single_thread
def farkas(
    F0: list[np.ndarray], F: list[np.ndarray], Z: list[np.ndarray], margin: float = 0.0, source: str = ""
) -> Farkas:
    """Re-check a claimed Farkas certificate ``Z`` of "no x with F0 + sum_k x_k F_k >= margin I".

    The same steps as for a primal point, on the dual side: the blocks of ``Z`` are
    symmetrised, projected onto the PSD cone and scaled to trace 1; then, up to
    ``FARKAS_ROUNDS`` times, corrected to ``<F_k, Z> = 0`` by the least-norm correction and,
    if that leaves a negative eigenvalue, projected onto the cone again.  The certificate is
    the last projection ``Z = L L'`` (PSD by construction); its objective
    ``<F0, Z> - margin tr Z`` and residuals ``<F_k, Z>`` are evaluated with their rounding
    errors bounded (:class:`Farkas`).

    Parameters
    ----------
    F0
        The constant term of each block, ``(k_b, k_b)``.
    F
        The coefficients of each block, ``(N, k_b, k_b)``.
    Z
        The claimed certificate, one ``(k_b, k_b)`` block per block of ``F0``.
    margin
        The margin ``eps`` of the strict LMIs ``F(x) >= eps I``.

    The BLAS runs on one thread (:mod:`delaysyn.blas`: many small eigenvalue problems).
    """
    bad = Farkas(np.inf, np.inf, 0.0, 0.0, -np.inf, source)
    if not all(np.all(np.isfinite(f)) for f in [*F0, *F, *Z]):
        return bad
    Ls = [_psd_factor(np.asarray(zb, dtype=float)) for zb in Z]
    tr = sum(float(np.sum(L * L)) for L in Ls)
    if tr <= 0:
        return bad
    correct, min_eig = _corrector(F), -np.inf
    Ls = [L / np.sqrt(tr) for L in Ls]
    for _ in range(FARKAS_ROUNDS):
        Zc = correct([L @ L.T for L in Ls])
        lam = [np.linalg.eigvalsh(zb) for zb in Zc]
        min_eig = min(w[0] for w in lam) / max(max(abs(w[0]), abs(w[-1])) for w in lam)
        Ls = [_psd_factor(zb) for zb in Zc]
        if min_eig >= 0:
            break
    return _evaluate(F0, F, Ls, margin, float(min_eig), source)


def _evaluate(
    F0: list[np.ndarray], F: list[np.ndarray], Ls: list[np.ndarray], margin: float, min_eig: float, src: str
) -> Farkas:
    """Bounds on the objective and the residuals of the certificate ``Z = L L'`` (:class:`Farkas`)."""
    LL = [L @ L.T for L in Ls]
    La = [np.abs(L) @ np.abs(L).T for L in Ls]
    G0 = [f0 - margin * np.eye(f0.shape[0]) for f0 in F0]
    obj = [_inner_bound(g, L, p, a) for g, L, p, a in zip(G0, Ls, LL, La, strict=True)]
    objective = math.fsum(v for v, _ in obj) + math.fsum(e for _, e in obj)
    objective += 4 * np.finfo(float).eps * abs(objective)  # (the two roundings of the sums)
    res, res_n = 0.0, 0.0
    for k in range(F[0].shape[0] if F else 0):
        terms = [_inner_bound(f[k], L, p, a) for f, L, p, a in zip(F, Ls, LL, La, strict=True)]
        r = abs(math.fsum(v for v, _ in terms)) + math.fsum(e for _, e in terms)
        res += r
        res_n += r / max(math.sqrt(math.fsum(float(np.sum(f[k] * f[k])) for f in F)), 1e-300)
    res *= 1 + 4 * np.finfo(float).eps * max(F[0].shape[0] if F else 0, 1)
    scale0 = math.sqrt(math.fsum(float(np.sum(g * g)) for g in G0))
    x_bound, x_norm = 0.0, 0.0
    if objective < 0:
        x_bound = np.inf if res == 0 else -objective / res
        x_norm = np.inf if res_n == 0 else -objective / scale0 / res_n
    tr = math.fsum(float(np.sum(L * L)) for L in Ls)  # the report is per unit trace
    return Farkas(objective / tr, res / tr, float(x_bound), float(x_norm), min_eig, src)
