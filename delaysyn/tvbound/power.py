"""The worst disturbance for one delay signal: power iteration on ``T^T T``.

``T`` is the discretised map ``w -> z`` of :mod:`delaysyn.tvbound.operator`; its
transpose is computed exactly (backward run), so every iterate's ratio
``||T w|| / ||w||`` is a lower bound on the norm of that discrete operator, and
the iteration increases it monotonically to the largest singular value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from delaysyn.tvbound.operator import StepMatrices, adjoint, forward


@dataclass
class Response:
    """One delay signal's worst disturbance found and its response.

    Attributes
    ----------
    gain
        ``||z|| / ||w||`` of the final ``w``.
    w, X, z
        Disturbance ``(N, q)`` (unit Euclidean norm), state buffer, scaled outputs ``(N, 2 m)``.
    lam
        Adjoint multipliers ``(N, n)`` for ``y = z`` (the gradient of ``||z||^2 / 2``).
    iterations
        Power iterations done.
    converged
        Whether the relative change of the gain fell below the tolerance.

    A run that overflows (an unstable signal on a long horizon) stops with ``gain = inf``.
    """

    gain: float
    w: np.ndarray
    X: np.ndarray
    z: np.ndarray
    lam: np.ndarray
    iterations: int
    converged: bool


def start_vector(cells: int, q: int, seed: int = 0) -> np.ndarray:
    """A start with a large DC part and every frequency present: ``1 + 0.3 * noise``, unit norm."""
    rng = np.random.default_rng(seed)
    w = 1.0 + 0.3 * rng.standard_normal((cells, q))
    return w / np.linalg.norm(w)


def worst_disturbance(
    sm: StepMatrices, codes: np.ndarray, w0: np.ndarray, *, iterations: int = 30, rtol: float = 1e-6
) -> Response:
    """Power iteration ``w <- T^T T w / ||T^T T w||`` from ``w0``.

    Parameters
    ----------
    sm, codes
        The step matrices and the delay of every cell.
    w0
        The start ``(N, q)`` (nonzero).
    iterations
        Maximum number of iterations (each one forward and one backward run).
    rtol
        Stop when the gain changes by less than this, relatively.

    Returns
    -------
    Response
        With the adjoint of the final iterate (for switching sensitivities).
    """
    w = w0 / np.linalg.norm(w0)
    gain, prev = 0.0, -1.0
    done = 0
    converged = False
    while True:
        with np.errstate(over="ignore", invalid="ignore"):
            X, z = forward(sm, codes, w)
            gain = float(np.linalg.norm(z))
            if gain == 0:
                return Response(0.0, w, X, z, np.zeros_like(X[: codes.size]), done + 1, True)
            if math.isfinite(gain):
                wbar, lam = adjoint(sm, codes, z / gain)  # scaled: T^T z may overflow when T z does not
                lam = lam * gain
            if not (math.isfinite(gain) and np.isfinite(lam).all()):  # an unstable signal, long horizon
                return Response(math.inf, w, X, z, np.zeros_like(X[: codes.size]), done + 1, False)
        done += 1
        converged = abs(gain - prev) <= rtol * max(gain, 1e-300)
        size = float(np.linalg.norm(wbar))
        if converged or done >= iterations or size == 0.0:
            return Response(gain, w, X, z, lam, done, converged)
        prev = gain
        w = wbar / size
