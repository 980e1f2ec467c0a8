"""Piecewise-constant delay signals ``r(t)`` on the grid ``t_k = k h``.

A :class:`Schedule` holds the distinct delay values and, per cell ``[t_k, t_{k+1})``,
the index of the value taken there.  Switching happens on grid points only, so the
same signal is exactly representable at the half step (:meth:`Schedule.refined`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Schedule:
    """A delay signal: ``r(t) = values[codes[k]]`` on ``[k h, (k + 1) h)``.

    Attributes
    ----------
    values
        The distinct delays.
    codes
        ``(N,)`` indices into ``values``.
    h
        The cell width.
    kind
        ``constant``, ``periodic`` or ``greedy`` (how it was found).
    period
        The period in cells (periodic schedules), else None.
    """

    values: np.ndarray
    codes: np.ndarray
    h: float
    kind: str
    period: int | None = None

    @property
    def r(self) -> np.ndarray:
        """The delay of every cell."""
        return self.values[self.codes]

    def refined(self, factor: int = 2) -> Schedule:
        """The same signal on cells ``h / factor``."""
        period = None if self.period is None else self.period * factor
        return Schedule(self.values, np.repeat(self.codes, factor), self.h / factor, self.kind, period)

    def with_codes(self, codes: np.ndarray, kind: str) -> Schedule:
        """Another signal on the same grid and values (kind ``constant`` if it does not switch)."""
        codes = np.asarray(codes, dtype=np.int64)
        if codes.size and np.all(codes == codes[0]):
            kind = "constant"
        return Schedule(self.values, codes, self.h, kind, None)

    def switches(self, limit: int = 200) -> list[list[float]]:
        """``[[t, r], ...]``: the times where ``r`` takes a new value (the first ``limit``)."""
        c = self.codes
        at = np.flatnonzero(np.concatenate([[True], c[1:] != c[:-1]]))[:limit]
        return [[float(k * self.h), float(self.values[c[k]])] for k in at]

    def describe(self) -> dict[str, Any]:
        """The JSON view: kind, values, period and duty (periodic), number of switches, first switches."""
        out: dict[str, Any] = {"kind": self.kind, "values": np.unique(self.r).tolist()}
        if self.period is not None:
            one = self.codes[: self.period]
            out["period"] = self.period * self.h
            out["duty"] = {
                f"{v:g}": float(np.mean(self.values[one] == v)) for v in np.unique(self.values[one])
            }
        out["switch_count"] = int(np.count_nonzero(self.codes[1:] != self.codes[:-1]))
        out["switches"] = self.switches()
        return out


def constant(values: np.ndarray, code: int, cells: int, h: float) -> Schedule:
    """``r(t) = values[code]``."""
    return Schedule(values, np.full(cells, code, dtype=np.int64), h, "constant")


def periodic(
    values: np.ndarray, low: int, high: int, period: int, high_cells: int, cells: int, h: float
) -> Schedule:
    """``r = values[high]`` on the first ``high_cells`` of every ``period`` cells, ``values[low]`` after."""
    one = np.where(np.arange(period) < high_cells, high, low)
    codes = np.resize(one, cells).astype(np.int64)
    return Schedule(values, codes, h, "periodic", period)
