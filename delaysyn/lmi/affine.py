"""Affine matrix expressions in numpy: the LMI builders evaluated for all unknowns at once.

An :class:`Affine` holds the coefficient stack ``C`` of shape ``(N + 1, rows, cols)``
of the expression ``C[0] + sum_k x_k C[k]`` in ``N`` scalar unknowns ``x``.  The
builders of :mod:`delaysyn.lmi.theorem1` only add, transpose, scale, multiply by
constant matrices, stack blocks (``bmat``) and take Kronecker products with
constants (``kron``); each of these acts slice by slice on the stack, so one pass
of the builders with :class:`Affine` variables gives every ``F_k`` of the LMI
``F(x) = F_0 + sum_k x_k F_k`` directly, as batched numpy products.

This is the direct route from the builders to a solver's input (SDPA's
``F_0, F_k`` form) that bypasses cvxpy's compilation; it is the same builders,
so the solver's LMIs and the certificate's cannot drift apart.  A product of
two unknowns raises: every condition of Theorem 1 is affine for a fixed gain.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


class Affine:
    """``C[0] + sum_k x_k C[k]``: an affine (matrix or scalar) expression in numpy."""

    __array_ufunc__ = None  # numpy defers ``array @ Affine`` etc. to the reflected methods

    def __init__(self, coeffs: np.ndarray) -> None:
        self.coeffs = coeffs

    # -- shape -------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return self.coeffs.shape[1:]

    @property
    def ndim(self) -> int:
        return self.coeffs.ndim - 1

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def T(self) -> Affine:
        if self.ndim < 2:
            return self
        return Affine(np.swapaxes(self.coeffs, -1, -2))

    def reshape(self, *shape: int) -> Affine:
        """Row-major reshape of the expression (numpy's default order)."""
        return Affine(self.coeffs.reshape(self.coeffs.shape[0], *shape))

    def __getitem__(self, key: Any) -> Affine:
        key = key if isinstance(key, tuple) else (key,)
        return Affine(self.coeffs[(slice(None), *key)])

    # -- arithmetic --------------------------------------------------------------
    def __add__(self, other: Any) -> Affine:
        if isinstance(other, Affine):
            return Affine(self.coeffs + other.coeffs)
        out = self.coeffs.copy()
        out[0] = out[0] + other
        return Affine(out)

    __radd__ = __add__

    def __neg__(self) -> Affine:
        return Affine(-self.coeffs)

    def __sub__(self, other: Any) -> Affine:
        return self + (-other)

    def __rsub__(self, other: Any) -> Affine:
        return (-self) + other

    def __mul__(self, other: Any) -> Affine:
        if isinstance(other, Affine):
            raise TypeError("a product of two unknowns is not affine")
        other = np.asarray(other, dtype=float)
        if other.ndim == 0:
            return Affine(self.coeffs * float(other))
        if self.ndim == 0:  # scalar unknown times a constant matrix (e.g. mu * I)
            return Affine(self.coeffs.reshape(-1, *([1] * other.ndim)) * other)
        return Affine(self.coeffs * other)

    __rmul__ = __mul__

    def __truediv__(self, other: float) -> Affine:
        return Affine(self.coeffs / float(other))

    def __matmul__(self, other: Any) -> Affine:
        if isinstance(other, Affine):
            raise TypeError("a product of two unknowns is not affine")
        return Affine(self.coeffs @ np.asarray(other, dtype=float))

    def __rmatmul__(self, other: Any) -> Affine:
        return Affine(np.asarray(other, dtype=float) @ self.coeffs)

    def __repr__(self) -> str:
        return f"Affine(shape={self.shape}, unknowns={self.coeffs.shape[0] - 1})"


def is_affine(x: Any) -> bool:
    return isinstance(x, Affine)


def as_stack(x: Any, count: int) -> np.ndarray:
    """The coefficient stack of ``x`` (a constant becomes ``[x, 0, 0, ...]``)."""
    if isinstance(x, Affine):
        return x.coeffs
    a = np.asarray(x, dtype=float)
    out = np.zeros((count, *a.shape))
    out[0] = a
    return out


def bmat(rows: list[list[Any]]) -> Affine:
    """Block matrix of affine and constant blocks (``np.block`` on the stacks)."""
    count = next(b.coeffs.shape[0] for r in rows for b in r if isinstance(b, Affine))
    return Affine(np.block([[as_stack(b, count) for b in r] for r in rows]))


def kron(A: np.ndarray, X: Affine) -> Affine:
    """``A kron X`` for a constant ``A``, slice by slice."""
    A = np.asarray(A, dtype=float)
    C = X.coeffs
    out = np.einsum("ij,nkl->nikjl", A, C)
    return Affine(out.reshape(C.shape[0], A.shape[0] * C.shape[1], A.shape[1] * C.shape[2]))


@dataclass(frozen=True)
class Unknowns:
    """The scalar unknowns behind a set of matrix variables, and the way back to matrices.

    A symmetric k x k variable has k(k+1)/2 unknowns (its upper triangle), a
    full one k*l; unknown j has coefficient matrix ``E_j`` in its variable.
    """

    shapes: dict[str, tuple[tuple[int, ...], bool]]
    offsets: dict[str, int]
    count: int

    def values(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Matrix values of the variables for the unknowns ``x`` (length ``count``)."""
        out = {}
        for name, (shape, symmetric) in self.shapes.items():
            o = self.offsets[name]
            if symmetric:
                k = shape[0]
                iu = np.triu_indices(k)
                M = np.zeros((k, k))
                M[iu] = x[o : o + len(iu[0])]
                out[name] = M + np.triu(M, 1).T
            elif len(shape) == 0:
                out[name] = np.array(float(x[o]))
            else:
                out[name] = np.asarray(x[o : o + int(np.prod(shape))]).reshape(shape)
        return out


def variables(shapes: dict[str, tuple[tuple[int, ...], bool]]) -> tuple[dict[str, Affine], Unknowns]:
    """:class:`Affine` variables for ``name -> (shape, symmetric)``, sharing one set of unknowns."""
    offsets, count = {}, 0
    for name, (shape, symmetric) in shapes.items():
        offsets[name] = count
        count += shape[0] * (shape[0] + 1) // 2 if symmetric else int(np.prod(shape))
    N = count + 1
    out = {}
    for name, (shape, symmetric) in shapes.items():
        o = offsets[name] + 1
        C = np.zeros((N, *shape))
        if symmetric:
            k = shape[0]
            iu, ju = np.triu_indices(k)
            idx = o + np.arange(len(iu))
            C[idx, iu, ju] = 1.0
            C[idx, ju, iu] = 1.0
        elif len(shape) == 0:
            C[o] = 1.0
        else:
            flat = C.reshape(N, -1)
            m = int(np.prod(shape))
            flat[o + np.arange(m), np.arange(m)] = 1.0
        out[name] = Affine(C)
    return out, Unknowns(shapes=dict(shapes), offsets=offsets, count=count)
