"""Ball-arithmetic helpers on python-flint's ``arb_mat``: conversion, blocks, Kronecker products.

Every product and sum of ``arb_mat`` encloses the exact result of the exact inputs, so a
matrix built from these helpers contains the matrix that exact arithmetic gives from the
same floating-point data.  :func:`precision` sets the working precision (128 bits) for a
piece of work and restores the caller's.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from flint import arb, arb_mat, ctx

#: The working precision of the checker, in bits.
PREC = 128


@contextlib.contextmanager
def precision(bits: int = PREC) -> Iterator[None]:
    """Run the block at ``bits`` of precision and restore the previous setting."""
    old = ctx.prec
    ctx.prec = bits
    try:
        yield
    finally:
        ctx.prec = old


def mat(X: Any) -> arb_mat:
    """An ``arb_mat`` holding ``X`` exactly: a float array (2-d, or 1-d as a column) or an ``arb_mat``."""
    if isinstance(X, arb_mat):
        return X
    A = np.asarray(X, dtype=float)
    if A.ndim == 1:
        A = A[:, None]
    if A.ndim == 0:
        A = A.reshape(1, 1)
    r, c = A.shape
    return arb_mat(r, c, [float(v) for v in A.ravel()]) if A.size else arb_mat(r, c)


def column(v: Any) -> arb_mat:
    """A column ``arb_mat`` from a float vector, a sequence of ``arb`` or an ``arb_mat`` (either shape)."""
    if isinstance(v, arb_mat):
        return v if v.ncols() == 1 or v.nrows() == 0 else v.transpose()
    if isinstance(v, np.ndarray):
        return mat(v.ravel())
    items = [x if isinstance(x, arb) else arb(float(x)) for x in v]
    return arb_mat(len(items), 1, items) if items else arb_mat(0, 1)


def zeros(r: int, c: int) -> arb_mat:
    return arb_mat(r, c)


def eye(n: int) -> arb_mat:
    out = arb_mat(n, n)
    for i in range(n):
        out[i, i] = 1
    return out


def shape(X: arb_mat) -> tuple[int, int]:
    return X.nrows(), X.ncols()


def kron(A: arb_mat, B: arb_mat) -> arb_mat:
    """The Kronecker product ``A kron B``."""
    ra, ca = shape(A)
    rb, cb = shape(B)
    out = arb_mat(ra * rb, ca * cb)
    for i in range(ra):
        for j in range(ca):
            a = A[i, j]
            if a == 0:
                continue
            for k in range(rb):
                for m in range(cb):
                    out[i * rb + k, j * cb + m] = a * B[k, m]
    return out


def kron_eye(A: arb_mat, n: int) -> arb_mat:
    """``A kron I_n``."""
    return kron(A, eye(n))


def block(rows: Sequence[Sequence[arb_mat | None]]) -> arb_mat:
    """The block matrix of ``rows`` (None: a zero block, sized by its row and column)."""
    heights = [next((shape(b)[0] for b in row if b is not None), 0) for row in rows]
    widths = [next((shape(row[j])[1] for row in rows if row[j] is not None), 0) for j in range(len(rows[0]))]
    out = arb_mat(sum(heights), sum(widths))
    r0 = 0
    for row, h in zip(rows, heights, strict=True):
        c0 = 0
        for b, w in zip(row, widths, strict=True):
            if b is not None:
                if shape(b) != (h, w):
                    raise ValueError(f"block of shape {shape(b)} where {h} x {w} is needed")
                for i in range(h):
                    for j in range(w):
                        out[r0 + i, c0 + j] = b[i, j]
            c0 += w
        r0 += h
    return out


def vstack(parts: Sequence[arb_mat]) -> arb_mat:
    return block([[p] for p in parts])


def block_diag(parts: Sequence[arb_mat]) -> arb_mat:
    return block([[p if i == j else None for j in range(len(parts))] for i, p in enumerate(parts)])


def sym(X: arb_mat) -> arb_mat:
    """``(X + X') / 2``."""
    return (X + X.transpose()) * arb(0.5)


def sy(X: arb_mat) -> arb_mat:
    """``X + X'``."""
    return X + X.transpose()


def congruence(E: arb_mat, X: arb_mat) -> arb_mat:
    """``E' X E``."""
    return E.transpose() * X * E


def mid(X: arb_mat) -> np.ndarray:
    """The midpoints as a float array (rounded to nearest)."""
    r, c = shape(X)
    return np.array([float(v.mid()) for v in X.entries()], dtype=float).reshape(r, c)


def rad(X: arb_mat) -> np.ndarray:
    """The radii as a float array (rounded up)."""
    r, c = shape(X)
    return np.array([up(v.rad()) for v in X.entries()], dtype=float).reshape(r, c)


def down(x: arb) -> float:
    """A float at or below every point of the ball ``x`` (-inf when it has none)."""
    lo = x.lower()
    if not lo.is_finite():
        return -math.inf
    v = float(lo)
    return float(np.nextafter(v, -np.inf)) if arb(v) > lo else v


def up(x: arb) -> float:
    """A float at or above every point of the ball ``x`` (inf when it has none)."""
    hi = x.upper()
    if not hi.is_finite():
        return math.inf
    v = float(hi)
    return float(np.nextafter(v, np.inf)) if arb(v) < hi else v
