"""The H-infinity norm of the closed loop for a constant delay.

For a constant delay ``r`` the transfer matrix from ``w`` to ``z`` of (1) under
``u = K x`` is

    G(s) = C(s) (s I - A(s))^{-1} D1 + D2,
    A(s) = A0 + int_{-r}^0 Ak(tau) e^{s tau} dtau,   C(s) = C0 + int_{-r}^0 Ck(tau) e^{s tau} dtau

(notation of :mod:`delaysyn.verify.loop`), and for a stable loop its L2 gain is
``||G||_inf = sup_w sigma_max(G(j w))``.  A constant delay is one admissible
``r(.)``, so the gamma certified by Theorem 1 (the L2 supply (73), (77)) on
``[r1, r2]`` can never be below ``||G||_inf`` at any constant ``r`` in
``[r1, r2]``: this is an independent lower bound for it.

Method
------
* ``sigma_max(G(j w))`` on ``w = 0``, a log grid of ``GRID_PER_DECADE`` points
  per decade from ``1e-3`` to ``w_max``, and the imaginary parts of the
  rightmost characteristic roots (where the lightly damped peaks sit).
* The ``MAX_PEAKS`` largest local maxima of the grid (those above ``PEAK_FLOOR``
  times its maximum) are refined between their
  neighbours by successive zooms of a batched local grid (to ~1e-10 in ``w``).
* The limit ``w -> infinity`` is ``||D2||`` (the integrals vanish by
  Riemann-Lebesgue and ``(j w I - A)^{-1} -> 0``): it is always a candidate.
  For ``w > a = ||A0|| + int ||Ak||`` one has ``||(j w I - A(j w))^{-1}|| <= 1 / (w - a)``,
  hence ``sigma_max(G(j w)) <= ||D2|| + c ||D1|| / (w - a)`` with
  ``c = ||C0|| + int ||Ck||``; ``w_max`` is chosen so that this tail bound is
  within ``TAIL_RTOL`` of the norm, and the bound itself is reported.
* The integrals use composite Gauss-Legendre panels whose number grows with
  ``w`` (``|w| h <= 6`` per 16-node panel), split at ``-r1``; frequencies are
  processed in bands that share one rule
  (:meth:`~delaysyn.verify.loop.ConstantDelayLoop.rule`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from delaysyn.blas import single_thread
from delaysyn.verify.loop import ConstantDelayLoop
from delaysyn.verify.spectrum import Spectrum, spectrum

#: Log-grid density (points per decade).
GRID_PER_DECADE = 50
#: Lowest nonzero grid frequency (rad/s); w = 0 is always included.
OMEGA_MIN = 1e-3
#: Relative size of the rigorous tail bound above w_max.
TAIL_RTOL = 1e-4
#: Upper limit of w_max (the tail bound is reported when it is hit).
OMEGA_CAP = 1e5
#: Number of local maxima refined (the largest on the grid).
MAX_PEAKS = 3
#: Local maxima below this fraction of the grid's maximum are not refined (a sharp resonance
#: shows on the grid at the imaginary part of its root, which is always a grid point).
PEAK_FLOOR = 0.5
#: Points per zoom round and number of rounds of the peak refinement.
ZOOM_POINTS = 21
ZOOM_ROUNDS = 8
#: Relative frequency tolerance of the peak refinement.
PEAK_XRTOL = 1e-10


@dataclass(frozen=True)
class HinfResult:
    """The H-infinity norm for one constant delay.

    Attributes
    ----------
    r
        The constant delay.
    value
        ``sup_w sigma_max(G(j w))`` (``inf`` when the loop is not stable).
    peak_frequency
        Where the supremum is attained (``inf``: at ``w -> infinity``, i.e. ``||D2||``).
    feedthrough
        ``||D2||``, the limit at infinity.
    omega_max
        The largest grid frequency.
    tail_bound
        A rigorous bound on ``sup_{w >= omega_max} sigma_max(G(j w))``.
    omega, sigma
        The frequency grid and ``sigma_max(G(j w))`` on it (after refinement points are added).
    stable
        Whether the constant-delay loop is stable (the norm is finite).
    """

    r: float
    value: float
    peak_frequency: float
    feedthrough: float
    omega_max: float
    tail_bound: float
    omega: np.ndarray
    sigma: np.ndarray
    stable: bool


def frequency_response(loop: ConstantDelayLoop, omega: np.ndarray) -> np.ndarray:
    """``G(j w)`` at the frequencies ``omega``: a complex array ``(len(omega), m, q)``.

    Frequencies are grouped by the quadrature rule they need, so the kernels
    are sampled once per band; within a band everything is one batched product.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    n = loop.A0.shape[0]
    m, q = loop.D2.shape
    out = np.zeros((omega.size, m, q), dtype=complex)
    if m == 0 or q == 0:
        return out
    scales = loop.scales(omega)
    eye = np.eye(n)
    for scale in np.unique(scales):
        idx = np.flatnonzero(scales == scale)
        rule = loop.rule_at_scale(int(scale))
        w = omega[idx]
        A = loop.A0 + _laplace(rule.Ak, rule.tau, rule.weights, w)  # (f, n, n)
        C = loop.C0 + _laplace(rule.Ck, rule.tau, rule.weights, w)  # (f, m, n)
        X = np.linalg.solve(1j * w[:, None, None] * eye - A, np.broadcast_to(loop.D1, (w.size, n, q)))
        out[idx] = C @ X + loop.D2
    return out


def _laplace(F: np.ndarray, tau: np.ndarray, weights: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``sum_q weights_q e^{j w tau_q} F_q`` for every ``w``: ``(len(w), *F.shape[1:])``, complex.

    Done as two real products with cos and sin (a complex exponential and a complex-by-real
    tensordot are several times slower).
    """
    if F.shape[0] == 0:  # r = 0: no delay, no integral
        return np.zeros((w.size, *F.shape[1:]), dtype=complex)
    flat = F.reshape(F.shape[0], -1)
    phase = np.outer(w, tau)
    re = (np.cos(phase) * weights) @ flat
    im = (np.sin(phase) * weights) @ flat
    return (re + 1j * im).reshape(w.size, *F.shape[1:])


def sigma_max(loop: ConstantDelayLoop, omega: np.ndarray) -> np.ndarray:
    """``sigma_max(G(j w))`` at the frequencies ``omega``."""
    G = frequency_response(loop, omega)
    if G.shape[1] == 0 or G.shape[2] == 0:
        return np.zeros(G.shape[0])
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def tail_constants(loop: ConstantDelayLoop) -> tuple[float, float]:
    """``a = ||A0|| + int ||Ak||`` and ``b = (||C0|| + int ||Ck||) ||D1||`` of the tail bound."""
    ia, ic = loop.kernel_norm_integrals()
    a = _norm(loop.A0) + ia
    b = (_norm(loop.C0) + ic) * _norm(loop.D1)
    return a, b


def _norm(M: np.ndarray) -> float:
    return float(np.linalg.norm(M, 2)) if M.size else 0.0


def _grid(lo: float, hi: float) -> np.ndarray:
    decades = max(math.log10(hi / lo), 1e-9)
    return np.logspace(math.log10(lo), math.log10(hi), max(2, math.ceil(decades * GRID_PER_DECADE) + 1))


def _refine(loop: ConstantDelayLoop, a: float, b: float) -> tuple[float, float]:
    """Maximise sigma_max(G(j w)) on [a, b] by successive zooms of a batched local grid.

    Each round evaluates ``ZOOM_POINTS`` frequencies in one batched call and shrinks the
    bracket to the two cells around the best; ``ZOOM_ROUNDS`` rounds shrink it by
    ``(2 / (ZOOM_POINTS - 1))^ZOOM_ROUNDS`` (to ~1e-10 relative), more robust than a
    scalar search on a possibly non-unimodal curve and cheaper than many scalar calls.
    """
    best_w, best_s = a, -math.inf
    lo, hi = a, b
    for _ in range(ZOOM_ROUNDS):
        w = np.linspace(lo, hi, ZOOM_POINTS)
        s = sigma_max(loop, w)
        i = int(np.argmax(s))
        if s[i] > best_s:
            best_w, best_s = float(w[i]), float(s[i])
        lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
        if hi - lo <= PEAK_XRTOL * max(hi, 1e-12):
            break
    return best_w, best_s


@single_thread
def hinf_norm(loop: ConstantDelayLoop, spec: Spectrum | None = None) -> HinfResult:
    """``||G||_inf`` for the constant-delay loop (see the module docstring).

    Parameters
    ----------
    loop
        The closed loop for one constant delay.
    spec
        Its spectrum, if already computed (for stability and the resonance frequencies).

    Returns
    -------
    HinfResult
        ``value = inf`` when the loop is not exponentially stable.
    """
    spec = spec if spec is not None else spectrum(loop)
    d2 = _norm(loop.D2)
    m, q = loop.D2.shape
    empty = np.zeros(0)
    if not spec.stable:
        return HinfResult(loop.r, math.inf, math.nan, d2, math.nan, math.inf, empty, empty, False)
    if m == 0 or q == 0:
        return HinfResult(loop.r, 0.0, 0.0, 0.0, 0.0, 0.0, empty, empty, True)
    a, b = tail_constants(loop)
    res_w = np.abs(spec.roots.imag)
    w1 = 10 * (a + float(res_w.max(initial=0.0)) + 1)
    first = np.unique(np.concatenate([[0.0], _grid(OMEGA_MIN, w1), res_w]))
    s_first = sigma_max(loop, first)
    ref = max(float(s_first.max()), d2, 1e-300)
    w_max = min(max(w1, a + b / (TAIL_RTOL * ref)), OMEGA_CAP * max(1.0, a))
    omega = first
    sig = s_first
    if w_max > w1:
        extra = _grid(w1, w_max)[1:]
        omega = np.concatenate([first, extra])
        sig = np.concatenate([s_first, sigma_max(loop, extra)])
    order = np.argsort(omega)
    omega, sig = omega[order], sig[order]
    tail = d2 + b / (w_max - a) if w_max > a else math.inf
    # local maxima of the grid, the largest first
    peaks = [
        i
        for i in range(omega.size)
        if (i == 0 or sig[i] >= sig[i - 1]) and (i == omega.size - 1 or sig[i] >= sig[i + 1])
    ]
    top = float(sig.max())
    peaks = [i for i in sorted(peaks, key=lambda i: -sig[i])[:MAX_PEAKS] if sig[i] >= PEAK_FLOOR * top]
    best_w, best = (math.inf, d2)
    extra_w, extra_s = [], []
    for i in peaks:
        lo = omega[max(i - 1, 0)]
        hi = omega[min(i + 1, omega.size - 1)]
        w, s = (omega[i], sig[i]) if hi <= lo else _refine(loop, lo, hi)
        if s <= sig[i] * (1 + 1e-12):  # no better than the grid point (e.g. a peak at w = 0)
            w, s = omega[i], sig[i]
        extra_w.append(w)
        extra_s.append(s)
        if s > best:
            best_w, best = w, s
    if extra_w:
        omega = np.concatenate([omega, extra_w])
        sig = np.concatenate([sig, extra_s])
        order = np.argsort(omega, kind="stable")
        omega, sig = omega[order], sig[order]
    return HinfResult(loop.r, best, best_w, d2, w_max, tail, omega, sig, True)
