"""delaysyn: dissipative analysis and synthesis for linear systems with
time-varying general distributed delays (Feng, Nguang, Perruquetti).

The public API is imported lazily so that ``delaysyn --help`` stays fast. The
independent checks are ``delaysyn.verification.verify`` and ``delaysyn.simulation.simulate``
(``verify`` and ``simulate`` are the names of their modules).
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = [
    "load_problem",
    "Problem",
    "decompose",
    "analyse",
    "synthesise",
    "sweep",
    "verify",
    "simulate",
    "bound",
    "DelaysynError",
]

from delaysyn.errors import DelaysynError

#: name -> (module, attribute), imported on first use
_LAZY = {
    "load_problem": ("delaysyn.problem", "load_problem"),
    "Problem": ("delaysyn.model", "Problem"),
    "decompose": ("delaysyn.decomposition", "decompose"),
    "analyse": ("delaysyn.analysis", "analyse"),
    "synthesise": ("delaysyn.synthesis", "synthesise"),
    "sweep": ("delaysyn.sweeps.run", "sweep"),
    "verify": ("delaysyn.verification", "verify"),
    "simulate": ("delaysyn.simulation", "simulate"),
    "bound": ("delaysyn.tvbound", "tv_bound"),
}


def __getattr__(name: str):  # PEP 562 lazy attributes
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'delaysyn' has no attribute {name!r}")
