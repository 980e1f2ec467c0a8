"""How tight a certified gamma is: the constant-delay lower bound gamma_lower.

A constant delay r in [r1, r2] is one admissible r(t), so the H-infinity norm of the
constant-delay system at any such r bounds the certified L2 gain from below:
gamma >= gamma_lower = max_r ||G_r||_inf.  The ratio gamma / gamma_lower near 1 says the
certificate is nearly tight.  This module sits above both the analysis and the
independent check (:mod:`delaysyn.verify`), which it uses.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from delaysyn.model import Problem
from delaysyn.verify import verify

#: Constant delays on [r1, r2] for the conservatism report (the H-inf maximum is usually at r2).
CONSERVATISM_POINTS = 11


def conservatism_report(
    problem: Problem, r1: float, r2: float, K: np.ndarray, gamma: float
) -> dict[str, Any]:
    """gamma_lower = max_r ||G_r||_inf over constant delays r in [r1, r2], and gamma / gamma_lower."""
    t = time.perf_counter()
    rep = verify(problem, r1, r2, K, gamma=gamma, points=CONSERVATISM_POINTS, interval=False)
    lower, r_at = rep.max_hinf
    return {
        "gamma_lower": lower,
        "at_r": r_at,
        "ratio": gamma / lower if lower > 0 else None,
        "verdict": rep.verdict,
        "points": CONSERVATISM_POINTS,
        "time_s": time.perf_counter() - t,
    }
