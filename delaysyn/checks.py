"""Checks of single numbers: command-line options and the problem file's ``synthesis:`` values.

A :class:`Bound` says what a number may be (finite, above or at a lower bound,
below an upper bound, an integer); :func:`check_number` converts a value and
raises a :class:`~delaysyn.errors.DelaysynError` naming the field and what is
wrong, e.g. ``--gamma: must be a positive finite number (got -1)``.  The click
type built on it is :class:`delaysyn.commands._common.Number`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from delaysyn.errors import DelaysynError


@dataclass(frozen=True)
class Bound:
    """The allowed values of one number: finite, in [low, high] (``strict``: low excluded).

    Attributes
    ----------
    low, high
        The bounds (None: none).
    strict
        ``low`` itself is not allowed (``Bound(0, strict=True)``: positive).
    integer
        Only integers.
    """

    low: float | None = None
    high: float | None = None
    strict: bool = False
    integer: bool = False

    def describe(self) -> str:
        """``a positive finite number``, ``an integer from 0 to 20``, ``a finite number >= 0``, ..."""
        kind = "an integer" if self.integer else "a finite number"
        if self.low == 0 and self.strict and self.high is None:
            return "a positive integer" if self.integer else "a positive finite number"
        if self.low is not None and self.high is not None and not self.strict:
            return f"{kind} from {_fmt(self.low)} to {_fmt(self.high)}"
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.strict else '>='} {_fmt(self.low)}")
        if self.high is not None:
            parts.append(f"<= {_fmt(self.high)}")
        return " ".join([kind, " and ".join(parts)]).strip()

    def allows(self, x: float) -> bool:
        """Whether the (already finite) number ``x`` is within the bounds."""
        if self.low is not None and (x < self.low or (self.strict and x == self.low)):
            return False
        return self.high is None or x <= self.high


#: Common bounds.
FINITE = Bound()
POSITIVE = Bound(0.0, strict=True)
NON_NEGATIVE = Bound(0.0)
COUNT = Bound(0, integer=True)  # 0, 1, 2, ...
AT_LEAST_ONE = Bound(1, integer=True)

#: The numeric keys of the problem file's ``synthesis:`` section (docs/synthesis.md, "Defaults").
SYNTHESIS_BOUNDS: dict[str, Bound] = {
    "iterations": COUNT,
    "rho1": NON_NEGATIVE,
    "rho2": NON_NEGATIVE,
    "epsilon": POSITIVE,
    "gamma_tol": NON_NEGATIVE,
    "w_gamma": NON_NEGATIVE,
}


def _fmt(x: float) -> str:
    return f"{x:g}"


def _shown(value: Any) -> str:
    """The value as the user wrote it: the text of an option, the repr of anything else."""
    if isinstance(value, str):
        return value
    return f"{value:g}" if isinstance(value, float) else repr(value)


def check_number(value: Any, bound: Bound, field: str) -> float | int:
    """``value`` (a number, or its text) as a finite float (an int for an integer bound) within ``bound``.

    Raises
    ------
    DelaysynError
        ``must be <bound> (got <value>)`` with ``field``: not a number, NaN, infinite,
        out of bounds, or not an integer where one is needed.
    """
    wrong = DelaysynError(f"must be {bound.describe()} (got {_shown(value)})", field=field)
    if isinstance(value, bool) or value is None:
        raise wrong
    try:
        x = float(value.strip() if isinstance(value, str) else value)
    except (TypeError, ValueError, OverflowError):
        raise wrong from None
    if not math.isfinite(x) or not bound.allows(x):
        raise wrong
    if bound.integer:
        if not x.is_integer():
            raise wrong
        return int(x)
    return x


def check_synthesis(section: Mapping[str, Any], field: str = "synthesis") -> dict[str, Any]:
    """The ``synthesis:`` section with its numbers checked (and converted); other keys as they are.

    ``alpha`` is a mapping ``index (>= 1) -> finite number`` (Theorem 2's alpha_i, any real).
    """
    out = dict(section)
    for key, bound in SYNTHESIS_BOUNDS.items():
        if out.get(key) is not None:
            out[key] = check_number(out[key], bound, f"{field}.{key}")
    alpha = out.get("alpha")
    if alpha is not None:
        if not isinstance(alpha, Mapping):
            raise DelaysynError(
                f"must be a mapping index: value, e.g. {{3: 0.5}} (got {_shown(alpha)})",
                field=f"{field}.alpha",
            )
        out["alpha"] = {
            check_number(i, AT_LEAST_ONE, f"{field}.alpha"): check_number(v, FINITE, f"{field}.alpha.{i}")
            for i, v in alpha.items()
        }
    return out
