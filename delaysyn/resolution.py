"""Resolving the kernels: breakpoints from the enclosures, and quadrature on them.

A sampling grid sees a function only at its points: a pulse narrower than the
spacing of the nodes, or a pole between two of them, is invisible to it.  The
enclosures of :mod:`delaysyn.enclosure` see every point, so they decide where
the panels of every quadrature rule go (:func:`kernel_partition`): the
decomposition's Gram matrices (8)-(9), its reconstruction checks and the
kernel integrals of :mod:`delaysyn.verification` are all computed on panels on which
each kernel entry is proven bounded and its enclosure is tight.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
from numpy.polynomial.legendre import leggauss

from delaysyn.enclosure import Partition, resolve
from delaysyn.expr import Expr, expand

__all__ = ["composite_rule", "kernel_partition", "partition_of", "split_panels"]

#: Gauss-Legendre nodes per panel.
ORDER = 16


@functools.lru_cache(maxsize=8)
def _legendre(order: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = leggauss(order)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def split_panels(edges: np.ndarray, k: int) -> np.ndarray:
    """The edges with every panel cut into ``k`` equal panels."""
    edges = np.asarray(edges, dtype=float)
    if k <= 1 or edges.size < 2:
        return edges
    t = np.arange(k) / k
    inner = edges[:-1, None] + np.diff(edges)[:, None] * t[None, :]
    return np.concatenate([inner.ravel(), edges[-1:]])


def composite_rule(edges: np.ndarray, order: int = ORDER) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre with ``order`` nodes on each panel ``[edges[i], edges[i+1]]``.

    Returns
    -------
    nodes, weights : numpy.ndarray
        Increasing interior nodes and their weights (``sum(weights * g(nodes))``
        integrates g over ``[edges[0], edges[-1]]``).
    """
    edges = np.asarray(edges, dtype=float)
    if edges.size < 2:
        return np.zeros(0), np.zeros(0)
    x, w = _legendre(order)
    half = 0.5 * np.diff(edges)[:, None]
    mid = 0.5 * (edges[:-1] + edges[1:])[:, None]
    return (mid + half * x).ravel(), (half * w).ravel()


@functools.lru_cache(maxsize=256)
def partition_of(functions: tuple[Expr, ...], a: float, b: float, tight: bool = True) -> Partition:
    """:func:`delaysyn.enclosure.resolve` of ``functions`` on [a, b] (cached).

    ``tight=False`` only proves them bounded (panels are split only where an
    enclosure is unbounded).
    """
    return resolve(functions, a, b, theta=0.5 if tight else math.inf)


def kernel_atoms(entries: Sequence[Expr]) -> tuple[Expr, ...]:
    """The distinct non-constant atoms of the expanded entries (3)-(6), in a stable order."""
    seen: dict[Expr, None] = {}
    for e in entries:
        for atom in expand(e)[1]:
            seen.setdefault(atom, None)
    return tuple(seen)


def kernel_partition(entries: Sequence[Expr], a: float, b: float) -> np.ndarray:
    """Panel edges on [a, b] on which every entry and every atom of it is resolved."""
    entries = tuple(entries)
    functions = entries + tuple(g for g in kernel_atoms(entries) if g not in entries)
    if not functions:
        return np.array([a, b], dtype=float)
    return partition_of(functions, float(a), float(b)).edges
