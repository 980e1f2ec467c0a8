"""The summary of a sweep's rows (pure): certified/total, best and worst gamma, widest interval."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

from delaysyn.sweeps.grid import round_delay as _round


def _where(rec: Mapping[str, Any]) -> dict[str, Any]:
    return {"problem": rec["problem"], "r1": rec["r1"], "r2": rec["r2"]}


def _summary_of(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    cert = [r for r in records if r["status"] == "certified"]
    with_gamma = [r for r in cert if r.get("gamma") is not None]
    best = min(with_gamma, key=lambda r: r["gamma"], default=None)
    worst = max(with_gamma, key=lambda r: r["gamma"], default=None)
    widest = max(cert, key=lambda r: (r["r2"] - r["r1"], r["r2"]), default=None)
    return {
        "total": len(records),
        "certified": len(cert),
        "statuses": dict(Counter(r["status"] for r in records)),
        "best_gamma": None if best is None else {"gamma": best["gamma"], **_where(best)},
        "worst_gamma": None if worst is None else {"gamma": worst["gamma"], **_where(worst)},
        "largest_certified_interval": None
        if widest is None
        else {"width": _round(widest["r2"] - widest["r1"]), **_where(widest)},
    }


def summarise(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """certified/total, the best and worst certified gamma and the widest certified interval.

    Returns
    -------
    dict
        The overall summary, with ``problems``: the same per problem name.
    """
    by_problem: dict[str, list[Mapping[str, Any]]] = {}
    for r in records:
        by_problem.setdefault(r["problem"], []).append(r)
    return {**_summary_of(records), "problems": {k: _summary_of(v) for k, v in by_problem.items()}}
