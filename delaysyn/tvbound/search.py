"""The search over delay signals: constant delays, periodic switching, then a greedy switching rule.

Every signal evaluated is admissible (values in ``[r1, r2]``), and the worst
disturbance found for it (:func:`~delaysyn.tvbound.power.worst_disturbance`) gives
``||z|| / ||w||``, a lower bound on the worst-case gain.  The order:

1. the constant delay where the frequency-domain H-infinity norm is largest;
2. periodic two-level signals ``r in {r1, r2}``: half and whole periods of the
   loop's oscillations (parametric resonance), then periods on a geometric grid
   from ``2 h`` to a quarter of the horizon; duties 1/4, 1/2, 3/4; each also gets the
   spectral radius of its monodromy operator (the instability check);
3. greedy rounds from the best signal so far: the switching sensitivity
   (:func:`~delaysyn.tvbound.operator.switching_gain`) picks, per dwell segment,
   the value that increases ``||z||^2`` most to first order; a round that does not
   improve is retried on fewer segments (the largest predicted gains only).  When
   the climb stops with budget left (e.g. a constant delay that no single switch
   improves), it restarts from the best switching signal.

Screening uses few power iterations warm-started from the best ``w``; the winner is
then iterated to convergence (:mod:`delaysyn.tvbound.bound`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from delaysyn.tvbound.operator import StepMatrices, spectral_radius, switching_gain
from delaysyn.tvbound.power import Response, start_vector, worst_disturbance
from delaysyn.tvbound.schedule import Schedule, constant, periodic

#: Duties (fraction of the period at r2) of the periodic candidates.
DUTIES = (0.25, 0.5, 0.75)
#: Longest period (in cells) whose monodromy operator is formed.
MAX_MONODROMY_CELLS = 4000


@dataclass(frozen=True)
class SearchSettings:
    """How much to search.

    Attributes
    ----------
    budget
        Delay signals evaluated (each by ``screen_iterations`` power iterations).
    screen_iterations
        Power iterations per screened signal.
    dwell
        Cells per segment of the greedy rule.
    seed
        Seed of the start vector.
    final_iterations
        Power iterations (at most) of the worst signal's final runs at ``h`` and ``h / 2``.
    """

    budget: int = 16
    screen_iterations: int = 8
    dwell: int = 5
    seed: int = 0
    final_iterations: int = 60


@dataclass
class Candidate:
    """One evaluated delay signal: its worst response found, and its monodromy radius if periodic."""

    schedule: Schedule
    response: Response
    rho: float | None = None


@dataclass
class SearchLog:
    """The best gain after each evaluation, the most unstable periodic and the best switching signal."""

    best: list[float] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    unstable: Candidate | None = None
    constant: Candidate | None = None
    constant_first_order: float | None = None
    switching: Candidate | None = None


def periodic_grid(
    cells: int, count: int, low: int, high: int, values: np.ndarray, h: float, resonant: list[int]
) -> list[Schedule]:
    """Two-level periodic signals: the ``resonant`` periods (cells) first, then a geometric grid.

    ``count`` signals in all (``len(DUTIES)`` per period), none longer than a quarter of the horizon.
    """
    n_periods = max(1, math.ceil(count / len(DUTIES)))
    top = max(2, cells // 4)
    chosen = [p for p in resonant if p <= top][:n_periods]
    rest = n_periods - len(chosen)
    if rest > 0:
        chosen += np.round(np.geomspace(2, top, rest)).astype(int).tolist()
    periods = np.unique(chosen)
    pairs = dict.fromkeys((p, min(max(1, round(d * p)), p - 1)) for p in periods.tolist() for d in DUTIES)
    return [periodic(values, low, high, p, hi, cells, h) for p, hi in list(pairs)[:count]]


def _evaluate(sm: StepMatrices, sched: Schedule, w0: np.ndarray, iters: int) -> Candidate:
    """Screen one signal: ``iters`` power iterations from ``w0``, and its monodromy radius if periodic."""
    resp = worst_disturbance(sm, sched.codes, w0, iterations=iters)
    rho = None
    if sched.period is not None and sched.period <= MAX_MONODROMY_CELLS:
        rho = spectral_radius(sm, sched.codes[: sched.period])
    return Candidate(sched, resp, rho)


def _per_segment(s: np.ndarray, dwell: int) -> np.ndarray:
    """Sums of ``s`` ``(N, V)`` over consecutive segments of ``dwell`` cells (the last one shorter)."""
    N, V = s.shape
    segs = math.ceil(N / dwell)
    return np.concatenate([s, np.zeros((segs * dwell - N, V))]).reshape(segs, dwell, V).sum(axis=1)


def segment_gains(sm: StepMatrices, cand: Candidate, dwell: int) -> tuple[np.ndarray, np.ndarray]:
    """Per segment of ``dwell`` cells: the best value and its predicted increase of ``||z||^2 / 2``."""
    r = cand.response
    seg = _per_segment(switching_gain(sm, cand.schedule.codes, r.X, r.z, r.lam), dwell)
    choice = seg.argmax(axis=1)
    return choice, seg[np.arange(seg.shape[0]), choice]


def first_order_increase(sm: StepMatrices, cand: Candidate, dwell: int) -> float | None:
    """For a constant signal: the relative increase of ``||z||^2`` predicted to first order when every
    segment whose switch to another value would increase it does switch (0: the constant is a local
    maximum over switching signals); None if there is no other value."""
    r, codes = cand.response, cand.schedule.codes
    s = np.delete(switching_gain(sm, codes, r.X, r.z, r.lam), codes[0], axis=1)
    if s.shape[1] == 0 or r.gain == 0:
        return None
    return float(np.maximum(_per_segment(s, dwell).max(axis=1), 0).sum() / (0.5 * r.gain**2))


def greedy_step(sm: StepMatrices, best: Candidate, dwell: int, fraction: float) -> Schedule | None:
    """The greedy rule: per segment of ``dwell`` cells, the value with the largest predicted increase.

    Only segments whose predicted increase is positive and among the top ``fraction`` change;
    None when no segment would.
    """
    sched = best.schedule
    N = sched.codes.size
    choice, gain = segment_gains(sm, best, dwell)
    segs = gain.size
    order = np.argsort(-gain)
    keep = order[: max(1, int(fraction * segs))]
    keep = keep[gain[keep] > 0]
    if keep.size == 0:
        return None
    codes = sched.codes.copy().reshape(-1)
    full = np.concatenate([codes, np.zeros(segs * dwell - N, dtype=np.int64)]).reshape(segs, dwell)
    full[keep] = choice[keep][:, None]
    return sched.with_codes(full.ravel()[:N], "greedy")


def search(
    sm: StepMatrices,
    cells: int,
    r_star: int,
    low: int,
    high: int,
    settings: SearchSettings,
    resonant: list[int] | None = None,
) -> tuple[Candidate, SearchLog]:
    """Run the search (module docstring) on ``cells`` cells of the grid of ``sm``.

    Parameters
    ----------
    sm
        Step matrices for the delay values used (``sm.values``).
    cells
        The horizon in cells.
    r_star, low, high
        Indices into ``sm.values`` of the worst constant delay, ``r1`` and ``r2``.
    settings
        The budget.
    resonant
        Periods (in cells) tried first: half and whole periods of the loop's oscillations.

    Returns
    -------
    best, log : Candidate, SearchLog
    """
    log = SearchLog()
    q = sm.B.shape[2]
    iters = settings.screen_iterations
    best = _evaluate(
        sm, constant(sm.values, r_star, cells, sm.h), start_vector(cells, q, settings.seed), iters
    )
    log.constant = best
    log.constant_first_order = first_order_increase(sm, best, settings.dwell)
    log.best.append(best.response.gain)
    log.kinds.append("constant")
    left = settings.budget - 1
    if high != low:
        n_periodic = left - left // 3
        for sched in periodic_grid(cells, n_periodic, low, high, sm.values, sm.h, resonant or []):
            cand = _evaluate(sm, sched, best.response.w, iters)
            best = _record(log, best, cand)
            left -= 1
        best, left = _greedy(sm, best, best, left, settings, log)
        if left > 0 and log.switching is not None and log.switching is not best:
            best, left = _greedy(sm, log.switching, best, left, settings, log)  # from a switching signal
    return best, log


def _record(log: SearchLog, best: Candidate, cand: Candidate) -> Candidate:
    """Log ``cand`` (the most unstable and the best switching signal so far); return the new best."""
    if cand.rho is not None and (log.unstable is None or cand.rho > (log.unstable.rho or 0.0)):
        log.unstable = cand
    sw = log.switching
    if cand.schedule.kind != "constant" and (sw is None or cand.response.gain > sw.response.gain):
        log.switching = cand
    if cand.response.gain > best.response.gain:
        best = cand
    log.best.append(best.response.gain)
    log.kinds.append(cand.schedule.kind)
    return best


def _greedy(
    sm: StepMatrices, current: Candidate, best: Candidate, left: int, settings: SearchSettings, log: SearchLog
) -> tuple[Candidate, int]:
    """Greedy rounds climbing from ``current``; returns the overall best and the budget left."""
    fraction = 1.0
    while left > 0 and fraction >= 1 / 64 and math.isfinite(current.response.gain):
        sched = greedy_step(sm, current, settings.dwell, fraction)
        if sched is None:
            break
        cand = _evaluate(sm, sched, current.response.w, settings.screen_iterations)
        left -= 1
        best = _record(log, best, cand)
        if cand.response.gain > current.response.gain:
            current = cand
        else:
            fraction /= 4
    return best, left
