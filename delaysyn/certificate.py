"""The verified certificate: every LMI rebuilt in numpy from the solver's numbers.

A result is ``certified`` only if every strict condition holds with its
smallest (signed) eigenvalue above the tolerance below; a solver that says
"optimal" with a violated condition gives ``unverified``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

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
