"""The words delaysyn answers with: one enumeration per question.

:class:`Status` is the verdict of an analysis or a synthesis (and of a sweep row);
only ``certified`` means "stable and dissipative for every r(t) in [r1, r2]", and it is
said only after the certificate rebuilt from the returned numbers holds.
:class:`SolverStatus` is what a backend said, translated into one vocabulary by the
backend's own status map.  :class:`Verdict` is the outcome of the independent check
(``delaysyn verify``).  All are ``StrEnum``: they compare equal to, and serialise as,
their values.
"""

from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """The outcome of Theorem 1 (or of a synthesis' final Theorem 1) on one interval."""

    CERTIFIED = "certified"  # the LMIs hold, re-checked by eigenvalues from the returned numbers
    INFEASIBLE = "infeasible"  # a Farkas certificate, re-checked: no solution of these LMIs exists
    UNVERIFIED = "unverified"  # the solver returned a point whose certificate does not hold
    SOLVER_ERROR = "solver_error"  # no usable answer from any solver (an unproven infeasibility too)
    TIMEOUT = "timeout"  # the time limit ran out first
    ERROR = "error"  # the input could not be analysed (a sweep row or a batch entry)


#: The start of ``unproven`` when the floating-point certificate held and its proof in ball
#: arithmetic did not (the rest names the step that failed).
UNPROVEN = "not proven in ball arithmetic"


class SolverStatus(StrEnum):
    """A backend's answer, in one vocabulary (each backend maps its own words onto these)."""

    OPTIMAL = "optimal"
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    INFEASIBLE = "infeasible"  # with a verified Farkas certificate
    INFEASIBLE_INACCURATE = "infeasible_inaccurate"  # claimed, to be re-checked
    INFEASIBLE_UNVERIFIED = "infeasible_unverified"  # claimed, and its certificate does not verify
    UNBOUNDED = "unbounded"
    USER_LIMIT = "user_limit"  # a time or iteration limit
    SOLVER_ERROR = "solver_error"


class Verdict(StrEnum):
    """The independent check of a certificate against constant delays (``delaysyn verify``)."""

    CONSISTENT = "consistent"
    INCONSISTENT = "inconsistent"  # a certificate contradicted: a bug, never a property of the input
    UNSTABLE = "unstable"
    NOT_CHECKED = "not_checked"
