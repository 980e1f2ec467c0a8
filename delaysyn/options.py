"""The typed options of a synthesis, with their defaults in one place.

:class:`SynthesisOptions` holds the constants of a synthesis (docs/synthesis.md, "Defaults");
:meth:`SynthesisOptions.resolve` layers them: the defaults < the problem file's ``synthesis:``
section < keyword arguments.  (The solver's options: :class:`delaysyn.solvers.SolverOptions`.)
Light to import: the command line reads its defaults from here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from delaysyn.errors import DelaysynError

if TYPE_CHECKING:
    from delaysyn.model import Problem

#: The synthesis methods (``--method``).
METHODS = ("direct", "algorithm1")
#: The default number of steps of each method (docs/synthesis.md, "Defaults").
ITERATIONS = MappingProxyType({"direct": 50, "algorithm1": 20})


@dataclass(frozen=True)
class SynthesisOptions:
    """The constants of a synthesis (chosen on Example 4.2, docs/synthesis.md "Defaults").

    Attributes
    ----------
    method
        ``direct`` (quasi-Newton descent on Theorem 1's gamma*(K) from several starts) or
        ``algorithm1`` (the paper's (64)-(71)).
    iterations
        The largest number of steps (of Algorithm 1; of the direct method, per start); 0 = the starts
        only; None: the method's default, :data:`ITERATIONS` (direct 50, algorithm1 20).
    starts
        Direct method: the number of starts (the best by gamma) the descent runs from.
    time_limit
        Seconds for the search (default 90): no start is analysed after them once a gain is certified,
        and the direct method's descents stop; the final analysis and its lower bound then have
        what is left and 30 s more (:data:`delaysyn.synthesis_stages.FINAL_SECONDS`).
    rho1, rho2, epsilon, gamma_tol, w_gamma
        Algorithm 1: the regularisation weights of ||H - H~||_F^2 and ||K - K~||_F^2, the
        relative-step tolerance, the relative gamma improvement below which the iteration
        stops, and the weight of mu / mu~ (L2 gain only).
    alpha
        1-based index -> alpha_i of (56) (None: every alpha_i = 0 except alpha_{3hat} = 0.5, Remark 7).
    max_gain
        A bound on ||K||_2 that every gain tried and reported satisfies (None: no bound).
    """

    method: str = "direct"
    iterations: int | None = None
    starts: int = 2
    time_limit: float | None = 90.0
    rho1: float = 1e-2
    rho2: float = 1e-2
    epsilon: float = 1e-4
    gamma_tol: float = 1e-4
    w_gamma: float = 1.0
    alpha: dict[int, float] | None = None
    max_gain: float | None = None

    @classmethod
    def resolve(cls, problem: Problem, **overrides: Any) -> SynthesisOptions:
        """The defaults < ``problem.synthesis`` < ``overrides`` (None: not given); validated by problem.py."""
        names = {f.name for f in dataclasses.fields(cls)}
        given = {k: v for k, v in (problem.synthesis or {}).items() if k in names and v is not None}
        given.update({k: v for k, v in overrides.items() if v is not None})
        unknown = set(given) - names
        if unknown:
            raise TypeError(f"unknown synthesis options: {', '.join(sorted(unknown))}")
        out = dataclasses.replace(cls(), **given)
        if out.method not in METHODS:
            raise DelaysynError(f"'{out.method}' is not one of {', '.join(METHODS)}", field="method")
        alpha = None if out.alpha is None else {int(k): float(v) for k, v in dict(out.alpha).items()}
        iterations = ITERATIONS[out.method] if out.iterations is None else int(out.iterations)
        return dataclasses.replace(
            out, iterations=iterations, starts=int(out.starts), alpha=alpha,
            time_limit=None if out.time_limit is None else float(out.time_limit),
            max_gain=None if out.max_gain is None else float(out.max_gain),
            **{k: float(getattr(out, k)) for k in ("rho1", "rho2", "epsilon", "gamma_tol", "w_gamma")},
        )  # fmt: skip

    def settings(self) -> dict[str, Any]:
        """The JSON view (without ``alpha``, which the ``theorem2`` section reports)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "alpha"}

    def planned_steps(self) -> int:
        """The largest number of steps of the whole synthesis (a progress bar's length)."""
        steps = ITERATIONS[self.method] if self.iterations is None else self.iterations
        return steps * (self.starts if self.method == "direct" else 1)


#: The defaults, read-only (every key but ``alpha``).
DEFAULTS = MappingProxyType(SynthesisOptions().settings())
