"""Affine matrix expressions in numpy: the LMI builders evaluated for all unknowns at once.

An :class:`Affine` holds the coefficient stack ``C`` of the expression
``C[0] + sum_k x_k C[k]`` in ``N`` scalar unknowns ``x``, for the unknowns it has.  The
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

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np


class Affine:
    """``C[0] + sum_k x_k C[k]``: an affine (matrix or scalar) expression in numpy.

    Only the unknowns of ``support`` are stored: ``stack[0]`` is the constant and
    ``stack[1 + i]`` the coefficient of unknown ``support[i]`` (the others are 0), so that a
    term in a few unknowns costs as much as those few (Theorem 1's Q, R and Y terms, next to
    the many unknowns of P).  :attr:`coeffs` is the full stack, of shape ``(count, ...)``.
    """

    __array_ufunc__ = None  # numpy defers ``array @ Affine`` etc. to the reflected methods

    def __init__(self, stack: np.ndarray, support: np.ndarray, count: int) -> None:
        self.stack = stack
        self.support = support
        self.count = count

    def _new(self, stack: np.ndarray) -> Affine:
        return Affine(stack, self.support, self.count)

    @property
    def coeffs(self) -> np.ndarray:
        """The full coefficient stack ``(count, ...)``: constant, then every unknown."""
        out = np.zeros((self.count, *self.shape))
        out[0] = self.stack[0]
        out[1 + self.support] = self.stack[1:]
        return out

    # -- shape -------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return self.stack.shape[1:]

    @property
    def ndim(self) -> int:
        return self.stack.ndim - 1

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def T(self) -> Affine:
        if self.ndim < 2:
            return self
        return self._new(np.swapaxes(self.stack, -1, -2))

    def is_symmetric(self) -> bool:
        """Whether every coefficient is exactly symmetric."""
        return bool(np.array_equal(self.stack, np.swapaxes(self.stack, -1, -2)))

    def reshape(self, *shape: int) -> Affine:
        """Row-major reshape of the expression (numpy's default order)."""
        return self._new(self.stack.reshape(self.stack.shape[0], *shape))

    def __getitem__(self, key: Any) -> Affine:
        key = key if isinstance(key, tuple) else (key,)
        return self._new(self.stack[(slice(None), *key)])

    # -- arithmetic --------------------------------------------------------------
    def __add__(self, other: Any) -> Affine:
        if isinstance(other, Affine):
            if self.support is other.support or np.array_equal(self.support, other.support):
                return self._new(self.stack + other.stack)
            big, small = (self, other) if self.support.size >= other.support.size else (other, self)
            support = np.union1d(big.support, small.support)
            out = on_support(big, support, copy=True)  # then the few rows of the other term
            out[0] += small.stack[0]
            out[1 + np.searchsorted(support, small.support)] += small.stack[1:]
            return Affine(out, support, self.count)
        out = self.stack.copy()
        out[0] = out[0] + other
        return self._new(out)

    __radd__ = __add__

    def __neg__(self) -> Affine:
        return self._new(-self.stack)

    def __sub__(self, other: Any) -> Affine:
        return self + (-other)

    def __rsub__(self, other: Any) -> Affine:
        return (-self) + other

    def __mul__(self, other: Any) -> Affine:
        if isinstance(other, Affine):
            raise TypeError("a product of two unknowns is not affine")
        other = np.asarray(other, dtype=float)
        if other.ndim == 0:
            return self._new(self.stack * float(other))
        if self.ndim == 0:  # scalar unknown times a constant matrix (e.g. mu * I)
            return self._new(self.stack.reshape(-1, *([1] * other.ndim)) * other)
        return self._new(self.stack * other)

    __rmul__ = __mul__

    def __truediv__(self, other: float) -> Affine:
        return self._new(self.stack / float(other))

    def __matmul__(self, other: Any) -> Affine:
        if isinstance(other, Affine):
            raise TypeError("a product of two unknowns is not affine")
        A = np.asarray(other, dtype=float)
        if self.ndim == 2 and A.ndim == 2:  # one matrix product for all slices
            S, r, c = self.stack.shape
            return self._new((self.stack.reshape(S * r, c) @ A).reshape(S, r, A.shape[1]))
        return self._new(self.stack @ A)

    def __rmatmul__(self, other: Any) -> Affine:
        A = np.asarray(other, dtype=float)
        if self.ndim == 2 and A.ndim == 2:  # (A X_j')' = X_j A' for all slices at once
            return self.T.__matmul__(A.T).T
        return self._new(A @ self.stack)

    def __repr__(self) -> str:
        return f"Affine(shape={self.shape}, unknowns={self.support.size} of {self.count - 1})"


def is_affine(x: Any) -> bool:
    return isinstance(x, Affine)


def on_support(x: Any, support: np.ndarray, copy: bool = False) -> np.ndarray:
    """The stack of ``x`` on ``support`` (a superset of its own; a constant has none); new if ``copy``."""
    if isinstance(x, Affine):
        if np.array_equal(x.support, support):
            return x.stack.copy() if copy else x.stack
        out = np.zeros((1 + support.size, *x.shape))
        out[0] = x.stack[0]
        out[1 + np.searchsorted(support, x.support)] = x.stack[1:]
        return out
    a = np.asarray(x, dtype=float)
    out = np.zeros((1 + support.size, *a.shape))
    out[0] = a
    return out


def bmat(rows: list[list[Any]]) -> Affine:
    """Block matrix of affine and constant blocks (``np.block`` on the stacks)."""
    terms = [b for r in rows for b in r if isinstance(b, Affine)]
    support = functools.reduce(np.union1d, [t.support for t in terms[1:]], terms[0].support)
    stack = np.block([[on_support(b, support) for b in r] for r in rows])
    return Affine(stack, support, terms[0].count)


def kron(A: np.ndarray, X: Affine) -> Affine:
    """``A kron X`` for a constant ``A``, slice by slice."""
    A = np.asarray(A, dtype=float)
    C = X.stack
    out = np.einsum("ij,nkl->nikjl", A, C)
    return X._new(out.reshape(C.shape[0], A.shape[0] * C.shape[1], A.shape[1] * C.shape[2]))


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
    out = {}
    for name, (shape, symmetric) in shapes.items():
        if symmetric:
            k = shape[0]
            iu, ju = np.triu_indices(k)
            m = len(iu)
            C = np.zeros((m + 1, *shape))
            C[1 + np.arange(m), iu, ju] = 1.0
            C[1 + np.arange(m), ju, iu] = 1.0
        elif len(shape) == 0:
            m = 1
            C = np.zeros((2,))
            C[1] = 1.0
        else:
            m = int(np.prod(shape))
            C = np.zeros((m + 1, m))
            C[1 + np.arange(m), np.arange(m)] = 1.0
            C = C.reshape(m + 1, *shape)
        out[name] = Affine(C, offsets[name] + np.arange(m), count + 1)
    return out, Unknowns(shapes=dict(shapes), offsets=offsets, count=count)
