"""delaysyn: dissipative analysis and synthesis for linear systems with
time-varying general distributed delays (Feng, Nguang, Perruquetti).

The public API is imported lazily so that ``delaysyn --help`` stays fast.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["load_problem", "decompose", "analyse", "DelaysynError"]

from delaysyn.errors import DelaysynError


def __getattr__(name: str):  # PEP 562 lazy attributes
    if name == "load_problem":
        from delaysyn.problem import load_problem

        return load_problem
    if name == "decompose":
        from delaysyn.decomposition import decompose

        return decompose
    if name == "analyse":
        from delaysyn.analysis import analyse

        return analyse
    raise AttributeError(f"module 'delaysyn' has no attribute {name!r}")
