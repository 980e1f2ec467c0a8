"""The Nesterov-Todd scaling of :mod:`delaysyn.ipm`: ``R^-1 S R^-T = R' Z R = diag(lam)``, per block."""

from __future__ import annotations

from typing import Any

import numpy as np


def _nt_scaling(
    S: list[np.ndarray], Z: list[np.ndarray]
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """The Nesterov-Todd scaling ``R^-1 S R^-T = R' Z R = diag(lam)`` (Vandenberghe 2010, 4.3).

    Parameters
    ----------
    S, Z
        The primal slack and dual matrices, positive definite, per block.

    Returns
    -------
    R, Rinv, lam
        Per block: the scaling matrix, its inverse and the scaled point.

    Raises
    ------
    numpy.linalg.LinAlgError
        When S or Z is not numerically positive definite.
    """
    n = len(S)
    Rs: list[Any] = [None] * n
    Rinv: list[Any] = [None] * n
    lam: list[Any] = [None] * n
    for ix in _same_size(S):  # blocks of one size in one stacked LAPACK call each
        Ls = np.linalg.cholesky(np.stack([S[i] for i in ix]))
        Lz = np.linalg.cholesky(np.stack([Z[i] for i in ix]))
        _, sv, Vt = np.linalg.svd(np.swapaxes(Lz, 1, 2) @ Ls)
        R = Ls @ np.swapaxes(Vt, 1, 2) / np.sqrt(sv)[:, None, :]
        Ri = np.sqrt(sv)[:, :, None] * (Vt @ np.linalg.inv(Ls))
        for j, i in enumerate(ix):
            Rs[i], Rinv[i], lam[i] = R[j], Ri[j], sv[j]
    return Rs, Rinv, lam


def _same_size(blocks: list[np.ndarray]) -> list[list[int]]:
    """The indices of the blocks, grouped by size (in order of first appearance)."""
    groups: dict[int, list[int]] = {}
    for i, b in enumerate(blocks):
        groups.setdefault(b.shape[0], []).append(i)
    return list(groups.values())
