"""The solver defaults under the name ``delaysyn.sdp``: see :mod:`delaysyn.solvers`."""

from __future__ import annotations

from delaysyn.solvers.base import DEFAULT_MARGIN, DEFAULT_SOLVER

__all__ = ["DEFAULT_MARGIN", "DEFAULT_SOLVER"]
