"""Write an LMI problem in the SDPA sparse format (``.dat-s``), for solvers that read it themselves.

The problem is delaysyn's (:func:`delaysyn.ipm.solve_lmi`):

    minimise c'x  subject to  F0_b + sum_k x_k F_bk >= 0  for every block b.

SDPA's primal is ``min c'x`` subject to ``sum_k x_k F_k - F_0 >= 0``, so the file's constant
matrix is ``-F0`` and its k-th matrix is ``F_k``; the solvers that read the file into their
standard form (COPT's ``Model.readSdpa``, QICS's ``qics.io.read_sdpa``) solve SDPA's dual,
``max <F_0, Y>`` over ``<F_k, Y> = c_k``, ``Y >= 0``, whose optimum is the same c'x.  1 x 1
blocks are gathered into one diagonal block (a negative size in the block structure), the
format's own way for linear rows.  Entries are the upper triangles' nonzeros, written with 17
significant digits (a double read back is the double written).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Unknowns handled at once when the nonzeros of a block are gathered (bounds the memory of np.triu).
CHUNK = 256


def block_structure(F0: list[np.ndarray]) -> tuple[list[int], list[tuple[int, int]]]:
    """The file's block sizes and, per block of ``F0``, (file block, offset in it).

    Every block larger than 1 x 1 is a block of its own, in order; the 1 x 1 blocks share one
    diagonal block (size ``-count``) after them.
    """
    big = [f.shape[0] for f in F0 if f.shape[0] > 1]
    n_diag = sum(1 for f in F0 if f.shape[0] == 1)
    sizes = big + ([-n_diag] if n_diag else [])
    where, b, d = [], 0, 0
    for f in F0:
        if f.shape[0] > 1:
            where.append((b, 0))
            b += 1
        else:
            where.append((len(big), d))
            d += 1
    return sizes, where


def _entries(M: np.ndarray, first: int) -> tuple[np.ndarray, ...]:
    """(matrix number, row, column, value) of the upper-triangle nonzeros of the stack ``M`` (q, k, k)."""
    U = np.triu(M)
    k, i, j = np.nonzero(U)
    return k + first, i, j, U[k, i, j]


def sdpa_entries(F0: list[np.ndarray], F: list[np.ndarray]) -> np.ndarray:
    """The entry lines of the file as a (nnz, 5) array: matrix, block, row, column (1-based), value.

    Sorted by matrix, then block, row and column.
    """
    _, where = block_structure(F0)
    parts = []
    for f0, f, (blk, off) in zip(F0, F, where, strict=True):
        stacks = [(-f0[None], 0)] + [(f[s : s + CHUNK], s + 1) for s in range(0, f.shape[0], CHUNK)]
        for M, first in stacks:
            k, i, j, v = _entries(np.asarray(M, dtype=float), first)
            parts.append(np.column_stack([k, np.full(k.size, blk + 1), i + off + 1, j + off + 1, v]))
    out = np.vstack(parts) if parts else np.zeros((0, 5))
    order = np.lexsort((out[:, 3], out[:, 2], out[:, 1], out[:, 0]))
    return out[order]


def write_sdpa(
    path: str | Path, c: np.ndarray, F0: list[np.ndarray], F: list[np.ndarray], title: str = ""
) -> int:
    """Write ``min c'x : F0_b + sum_k x_k F_bk >= 0`` to ``path`` (``.dat-s``); the number of entries."""
    c = np.asarray(c, dtype=float).ravel()
    sizes, _ = block_structure(F0)
    E = sdpa_entries(F0, F)
    with open(path, "w") as fh:
        if title:
            fh.write(f'"{title[:70]}\n')
        fh.write(f"{c.size}\n{len(sizes)}\n{' '.join(str(s) for s in sizes)}\n")
        fh.write(" ".join(f"{v:.17g}" for v in c) + "\n")
        np.savetxt(fh, E, fmt=["%d", "%d", "%d", "%d", "%.17g"], delimiter=" ")
    return int(E.shape[0])
