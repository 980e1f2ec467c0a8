"""The layout of chi(t) (24): the one place that knows where each block sits.

In the general case r2 > r1 > 0 the vector chi(t) of (24) is::

    chi = [ x(t - r1) ; x(t - r2) ; x(t) ; xi1 ; xi2 ; xi3 ; w(t) ]

with ``xi1 = int_{-r1}^0 (S1^+ fhat1(tau) kron I_n) x(t + tau) dtau``,
``xi2 = int_{-r(t)}^{-r1} (S2^+ fhat2 kron I_n) x``, ``xi3 = int_{-r2}^{-r(t)} (S2^+ fhat2 kron I_n) x``,
where ``S_i`` is a factor of the Gram matrix, ``S_i S_i' = G_i`` (the paper uses
``S_i = sqrt(G_i)``; any factor gives the same LMIs, see docs/derivation.md).

Every builder writes its blocks in these *full* coordinates.  The two
degenerate delay cases are then obtained by the congruence
``chi_full = T chi_reduced`` with the 0/1 merge matrix :attr:`Layout.T`:

* ``r1 = 0 < r2``: x(t - r1) *is* x(t); the x(t - r1) slot is merged onto
  x(t) (its terms are added, not deleted), and xi1 is empty (d1 = delta1 = 0).
* ``r1 = r2 > 0``: x(t - r2) *is* x(t - r1); the x(t - r2) slot is merged onto
  x(t - r1), and xi2, xi3 are empty (d2 = delta2 = 0).

This replaces the deletion convention (24)-(25) of the paper, which is right
for r1 = r2 but wrong for r1 = 0 (docs/derivation.md, section "r1 = 0").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Slot names in the order of (24).
SLOTS = ("x1", "x2", "x0", "xi1", "xi2", "xi3", "w")


@dataclass(frozen=True)
class Layout:
    """Block positions of chi(t) (24) for one delay case.

    Parameters
    ----------
    n, q
        Numbers of states and disturbances.
    s1, s2
        Number of columns of the near and far Gram factors (0 for a missing segment).
    has_near, has_far
        Whether the segments [-r1, 0] (r1 > 0) and [-r2, -r1] (r2 > r1) exist.
    """

    n: int
    q: int
    s1: int
    s2: int
    has_near: bool
    has_far: bool
    _offsets: dict[str, tuple[int, int]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (self.has_near or self.has_far):
            raise ValueError("a delay interval needs r2 > 0")
        n = self.n
        sizes = {
            "x1": n,
            "x2": n,
            "x0": n,
            "xi1": self.s1 * n if self.has_near else 0,
            "xi2": self.s2 * n if self.has_far else 0,
            "xi3": self.s2 * n if self.has_far else 0,
            "w": self.q,
        }
        offsets, pos = {}, 0
        for name in SLOTS:
            offsets[name] = (pos, sizes[name])
            pos += sizes[name]
        object.__setattr__(self, "_offsets", offsets)

    # -- full coordinates -------------------------------------------------
    @property
    def size(self) -> int:
        """Length of chi in full coordinates."""
        start, size = self._offsets["w"]
        return start + size

    def slot(self, name: str) -> slice:
        """The index range of slot ``name`` in full coordinates."""
        start, size = self._offsets[name]
        return slice(start, start + size)

    def dim(self, name: str) -> int:
        """The length of slot ``name``."""
        return self._offsets[name][1]

    def E(self, name: str) -> np.ndarray:
        """The selection matrix ``E`` with ``E @ chi_full`` = slot ``name`` (dim x size)."""
        out = np.zeros((self.dim(name), self.size))
        out[:, self.slot(name)] = np.eye(self.dim(name))
        return out

    # -- the delay case ------------------------------------------------------
    @property
    def case(self) -> str:
        """``"general"`` (r2 > r1 > 0), ``"r1=0"`` or ``"r1=r2"``."""
        if not self.has_near:
            return "r1=0"
        if not self.has_far:
            return "r1=r2"
        return "general"

    @property
    def merged(self) -> dict[str, str]:
        """Slots that are the same signal as another slot: {merged slot: kept slot}."""
        if self.case == "r1=0":
            return {"x1": "x0"}
        if self.case == "r1=r2":
            return {"x2": "x1"}
        return {}

    @property
    def reduced_slots(self) -> tuple[str, ...]:
        """Non-empty slots that remain after the merge, in the order of (24)."""
        return tuple(s for s in SLOTS if s not in self.merged and self.dim(s) > 0)

    @property
    def T(self) -> np.ndarray:
        """The merge matrix: ``chi_full = T @ chi_reduced`` (size x reduced_size)."""
        cols = []
        for s in self.reduced_slots:
            block = np.zeros((self.size, self.dim(s)))
            block[self.slot(s), :] = np.eye(self.dim(s))
            for merged, kept in self.merged.items():
                if kept == s:
                    block[self.slot(merged), :] = np.eye(self.dim(s))
            cols.append(block)
        return np.hstack(cols)

    @property
    def reduced_size(self) -> int:
        return sum(self.dim(s) for s in self.reduced_slots)
