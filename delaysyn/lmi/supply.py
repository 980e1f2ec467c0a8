"""The quadratic supply rate (32) as the matrices J1, Jt (tilde-J), J2, J3.

For the L2 gain the paper's J1 = -gamma I, Jt = I, J2 = 0, J3 = gamma I is
replaced by the equivalent J1 = -I, Jt = I, J2 = 0, J3 = mu I with
mu = gamma^2 (scale P, Q, R, Y of Theorem 1 by gamma; docs/derivation.md,
"Scaling"): it is linear in mu and solves the badly scaled entry
[1.32, 1.59] of Table 2, where gamma is about 26.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from delaysyn.model import Supply


@dataclass(frozen=True)
class SupplyMatrices:
    """J1 (m x m), Jt (m x m), J2 (m x q), J3 (q x q) of (32); J3 may hold the variable mu."""

    J1: np.ndarray
    Jt: np.ndarray
    J2: np.ndarray
    J3: Any
    m: int
    q: int


def supply_matrices(supply: Supply, m: int, q: int, mu: Any = None) -> SupplyMatrices:
    """The matrices of (32) for the supply rate ``supply`` with output size m and disturbance size q.

    ``mu`` is gamma^2 for the L2 gain: a cvxpy variable when gamma is minimised,
    a number when a given level is checked.  When there is no output or no
    disturbance (m = 0 or q = 0) the L2 gain is trivially 0 and only stability
    is analysed: m = q = 0 are returned.
    """
    if supply.kind == "l2_gain":
        if m == 0 or q == 0:
            return SupplyMatrices(
                np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)), 0, 0
            )
        J3 = mu * np.eye(q)
        return SupplyMatrices(-np.eye(m), np.eye(m), np.zeros((m, q)), J3, m, q)
    return SupplyMatrices(
        np.asarray(supply.J1, float),
        np.asarray(supply.Jt, float),
        np.asarray(supply.J2, float),
        np.asarray(supply.J3, float),
        m,
        q,
    )
