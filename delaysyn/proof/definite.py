"""A verified lower bound on the smallest eigenvalue of every symmetric matrix in a ball matrix.

``sign * M - c I`` is proven positive definite by a Cholesky factorisation in ball arithmetic:
when every pivot's ball is strictly positive, the exact factorisation of every symmetric matrix
in the ball runs through with positive pivots (each exact intermediate lies in its ball), so
each such matrix minus ``c I`` is positive definite, i.e. its smallest eigenvalue exceeds ``c``.
The shift ``c`` is chosen from the midpoint's ``eigvalsh`` estimate, which proves nothing itself.
"""

from __future__ import annotations

import math

import numpy as np
from flint import arb, arb_mat

from delaysyn.proof import balls as B

#: The shifts tried, as fractions of the midpoint's estimated smallest eigenvalue.
SHIFTS = (1.0 - 1.0 / 64.0, 0.5)


def cholesky_positive(A: arb_mat) -> bool:
    """Whether the Cholesky factorisation of the symmetric ball ``A`` has every pivot proven positive.

    Only the lower triangle of ``A`` is read.
    """
    n = A.nrows()
    L: list[list[arb]] = [[] for _ in range(n)]
    for j in range(n):
        Lj = L[j]
        d = A[j, j]
        for x in Lj:
            d -= x * x
        if not d > 0:
            return False
        r = d.sqrt()
        Lj.append(r)
        for i in range(j + 1, n):
            Li = L[i]
            v = A[i, j]
            for a, b in zip(Li, Lj[:j], strict=False):
                v -= a * b
            Li.append(v / r)
    return True


def lower_bound(M: arb_mat, sign: int) -> float:
    """A float ``c`` with ``lambda_min(sign * X) > c`` for every symmetric X in the ball ``M``.

    ``-inf`` when nothing is proven (a non-finite ball, a midpoint that is not positive definite,
    or Cholesky factorisations of ``sign * M - c I`` that do not prove positive pivots at
    ``c = lambda (1 - 1/64)`` nor at ``c = lambda / 2``, ``lambda`` the midpoint's estimated smallest
    eigenvalue).  The matrix is symmetrised, ``(M + M') / 2``, in ball arithmetic first.
    """
    if sign not in (1, -1):
        raise ValueError("sign must be +1 or -1")
    n = M.nrows()
    if n != M.ncols():
        raise ValueError("lower_bound needs a square matrix")
    if n == 0:
        return math.inf
    with B.precision():
        A = B.sym(M) * arb(sign)
        mid = B.mid(A)
        if not np.all(np.isfinite(mid)) or not all(x.is_finite() for x in A.entries()):
            return -math.inf
        lam = float(np.linalg.eigvalsh(mid)[0])
        if not lam > 0:
            return -math.inf
        for frac in SHIFTS:
            c = lam * frac
            if c > 0 and cholesky_positive(A - B.eye(n) * arb(c)):
                return c
    return -math.inf
