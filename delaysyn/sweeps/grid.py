"""Delay intervals (pure): value lists, explicit intervals, grids and a problem file's ``sweep:``.

:func:`parse_values` reads ``"0.8:1.32:0.04"`` or ``"0.8,1,1.2"``, :func:`parse_intervals` reads
``"0.98,1.25;1,1.23"``, :func:`grid` makes ``r2 = r1 + width`` or a full ``r1 x r2`` grid with
``r2 >= r1``, :func:`intervals_from` chooses between them and :func:`section_options` checks the
problem file's ``sweep:`` section.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from typing import Any

from delaysyn.errors import DelaysynError

#: The two kinds of row.
MODES = ("analyse", "synthesise")
#: The keys of a problem file's ``sweep:`` section.
SECTION_KEYS = ("intervals", "r1", "r2", "width", "mode")
#: Delays are rounded to this many decimals so that grid points are exact (0.8 + 5 * 0.04 = 1.0).
DIGITS = 12
#: The largest number of intervals one sweep may generate.
MAX_INTERVALS = 100_000

Interval = tuple[float, float]


def round_delay(x: float) -> float:
    """``x`` rounded to :data:`DIGITS` decimals (so that grid points are exact), without -0.0."""
    return round(float(x), DIGITS) + 0.0


_round = round_delay


def _number(value: Any, field: str) -> float:
    """A finite number from a YAML/CLI value (numbers, or strings such as ``1e-3``)."""
    if isinstance(value, bool) or value is None:
        raise DelaysynError(f"{value!r} is not a number", field=field)
    try:
        x = float(value.strip() if isinstance(value, str) else value)
    except (TypeError, ValueError):
        raise DelaysynError(f"{value!r} is not a number", field=field) from None
    if not math.isfinite(x):
        raise DelaysynError(f"{value!r} is not a finite number", field=field)
    return _round(x)


def parse_values(spec: Any, field: str) -> tuple[float, ...]:
    """A list of delays: a number, a list, ``"a,b,c"`` or ``"START:STOP:STEP"``.

    Parameters
    ----------
    spec
        ``"START:STOP:STEP"`` gives ``START, START + STEP, ...`` up to ``STOP`` included
        when it lies on the grid (to 1e-9 of a step); ``"a,b,c"``, a list or a single
        number give those values.
    field
        The option or field name used in error messages (``--r1``, ``sweep.r1``).

    Returns
    -------
    tuple of float
        The values, rounded to :data:`DIGITS` decimals, duplicates removed, in order.

    Examples
    --------
    >>> parse_values("0.8:1.32:0.04", "--r1")[:6]
    (0.8, 0.84, 0.88, 0.92, 0.96, 1.0)
    >>> parse_values("1, 1.02", "--r1")
    (1.0, 1.02)
    """
    if isinstance(spec, list | tuple):
        if not spec:
            raise DelaysynError("is an empty list", field=field)
        values = [_number(v, f"{field}[{i}]") for i, v in enumerate(spec)]
    elif isinstance(spec, str) and ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise DelaysynError(f"'{spec}' is not START:STOP:STEP", field=field)
        start, stop, step = (_number(p, field) for p in parts)
        if step <= 0:
            raise DelaysynError(f"the step must be > 0 (got {step:g})", field=field)
        if stop < start:
            raise DelaysynError(f"STOP = {stop:g} is below START = {start:g}", field=field)
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_INTERVALS:
            raise DelaysynError(f"gives {count} values (at most {MAX_INTERVALS})", field=field)
        values = [_round(start + k * step) for k in range(count)]
    elif isinstance(spec, str):
        if not spec.strip():
            raise DelaysynError("is empty", field=field)
        values = [_number(p, field) for p in spec.split(",")]
    else:
        values = [_number(spec, field)]
    return tuple(dict.fromkeys(values))


def check_interval(r1: float, r2: float, field: str) -> Interval:
    """``(r1, r2)`` if ``0 <= r1 <= r2`` and ``r2 > 0``, else a :class:`DelaysynError`."""
    if r1 < 0:
        raise DelaysynError(f"r1 = {r1:g} is negative (0 <= r1 <= r2)", field=field)
    if r2 <= 0:
        raise DelaysynError(f"r2 = {r2:g} must be > 0", field=field)
    if r1 > r2:
        raise DelaysynError(f"r1 = {r1:g} is larger than r2 = {r2:g}", field=field)
    return (_round(r1), _round(r2))


def parse_intervals(spec: Any, field: str) -> list[Interval]:
    """An explicit list of intervals: ``"0.98,1.25;1,1.23"`` or ``[[0.98, 1.25], [1, 1.23]]``."""
    if isinstance(spec, str):
        pairs: list[Any] = [p.split(",") for p in spec.split(";") if p.strip()]
    elif isinstance(spec, list | tuple):
        pairs = list(spec)
    else:
        raise DelaysynError("must be a list of [r1, r2] pairs, e.g. '0.98,1.25;1,1.23'", field=field)
    if not pairs:
        raise DelaysynError("is empty", field=field)
    out = []
    for i, pair in enumerate(pairs):
        where = f"{field}[{i}]"
        if not isinstance(pair, list | tuple) or len(pair) != 2:
            raise DelaysynError(f"{pair!r} is not a pair r1,r2", field=where)
        out.append(check_interval(_number(pair[0], where), _number(pair[1], where), where))
    return list(dict.fromkeys(out))


def grid(
    r1_values: Sequence[float], *, width: float | None = None, r2_values: Sequence[float] | None = None
) -> list[Interval]:
    """Intervals from r1 values: ``[r1, r1 + width]`` (Table 2), or every ``r2 >= r1`` (a full grid).

    Examples
    --------
    >>> grid([0.8, 1.0], width=0.27)
    [(0.8, 1.07), (1.0, 1.27)]
    >>> grid([0.0, 0.5], r2_values=[0.5, 1.0])
    [(0.0, 0.5), (0.0, 1.0), (0.5, 0.5), (0.5, 1.0)]
    """
    if (width is None) == (r2_values is None):
        raise DelaysynError("give exactly one of width and r2", field="intervals")
    if width is not None:
        if width < 0:
            raise DelaysynError(f"the width must be >= 0 (got {width:g})", field="width")
        out = [check_interval(r1, _round(r1 + width), "r1") for r1 in r1_values]
    else:
        out = [(r1, r2) for r1 in r1_values for r2 in r2_values or () if r2 >= r1 and r2 > 0]
        for r1, r2 in out:
            check_interval(r1, r2, "r1")
        if not out:
            raise DelaysynError("no interval with r2 >= r1 (and r2 > 0) in the grid", field="r2")
    if len(out) > MAX_INTERVALS:
        raise DelaysynError(f"gives {len(out)} intervals (at most {MAX_INTERVALS})", field="intervals")
    return list(dict.fromkeys(out))


def intervals_from(options: Mapping[str, Any], names: Mapping[str, str]) -> list[Interval] | None:
    """The intervals given by ``intervals``, or ``r1`` with ``width`` or ``r2``; None if none is given.

    Parameters
    ----------
    options
        Values (or None) under the keys ``intervals``, ``r1``, ``r2``, ``width``.
    names
        The user-facing name of each key for messages (``--r1`` or ``sweep.r1``).
    """
    given = {k for k in ("intervals", "r1", "r2", "width") if options.get(k) is not None}
    if not given:
        return None
    if "intervals" in given:
        if given != {"intervals"}:
            other = sorted(given - {"intervals"})[0]
            both = f"give either {names['intervals']} or {names['r1']}, not both"
            raise DelaysynError(both, field=names[other])
        return parse_intervals(options["intervals"], names["intervals"])
    if "r1" not in given:
        raise DelaysynError(f"needs {names['r1']}", field=names[sorted(given)[0]])
    if given == {"r1"}:
        raise DelaysynError(f"needs {names['width']} or {names['r2']}", field=names["r1"])
    if {"r2", "width"} <= given:
        raise DelaysynError(f"give either {names['width']} or {names['r2']}, not both", field=names["r2"])
    r1 = parse_values(options["r1"], names["r1"])
    try:
        if "width" in given:
            return grid(r1, width=_number(options["width"], names["width"]))
        return grid(r1, r2_values=parse_values(options["r2"], names["r2"]))
    except DelaysynError as err:
        raise DelaysynError(err.message, field=names.get(err.field or "", err.field)) from None


def section_options(section: Mapping[str, Any]) -> dict[str, Any]:
    """Check a problem file's ``sweep:`` section; return its values under :data:`SECTION_KEYS`.

    The keys are ``intervals`` (a list of ``[r1, r2]`` pairs), ``r1`` with ``width`` or ``r2``
    (each a number, a list of numbers or ``"START:STOP:STEP"``) and ``mode``
    (``analyse`` or ``synthesise``).  Unknown keys are errors (with a suggestion).
    """
    for key in section:
        if key not in SECTION_KEYS:
            close = difflib.get_close_matches(str(key), SECTION_KEYS, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else f" (one of {', '.join(SECTION_KEYS)})"
            raise DelaysynError(f"unknown key{hint}", field=f"sweep.{key}")
    mode = section.get("mode")
    if mode is not None and mode not in MODES:
        raise DelaysynError(f"'{mode}' is not one of {', '.join(MODES)}", field="sweep.mode")
    out = {k: section.get(k) for k in SECTION_KEYS}
    intervals_from(out, {k: f"sweep.{k}" for k in SECTION_KEYS})  # validate now
    return out
