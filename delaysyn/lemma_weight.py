"""The Lemma weight of a segment's functions g = S^+ fhat, from G enclosed at 256 bits.

Lemmas 5 and 6 hold with ``W = (S^+ G S^+')^-1`` for any factor S (``int x' R x >= xi' (W kron R) xi``),
so the LMIs of an analysis use W rather than the I of exactly orthonormal functions: in the weak
directions of G that the factor keeps, g is orthonormal only to about ``eps sigma_max / sigma_k``
(docs/derivation.md, "Gram factors"). G is enclosed by the proof's quadrature
(:func:`delaysyn.proof.data.gram_of`); the LMIs take the Cholesky factor of the midpoint of W, and
the proof checks them with its own enclosure of W, so the soundness rests on the proof alone.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from delaysyn.errors import NumericalError
from delaysyn.model import Segment

#: W is left out (I) where it is the identity to this much.
IDENTITY_TOL = 1e-13
#: Weights kept for reuse (a synthesis analyses many gains on the same segments).
CACHE_SIZE = 64
_CACHE: OrderedDict[tuple, np.ndarray | None] = OrderedDict()


def factor(seg: Segment, S: np.ndarray) -> np.ndarray | None:
    """``L`` with ``L L' = W = (S^+ G S^+')^-1`` (None: W is I to :data:`IDENTITY_TOL`, or no formulas).

    Raises
    ------
    NumericalError
        When W is not positive definite to working precision (numerically dependent functions).
    """
    if seg.root is None or S.size == 0 or not (seg.phi or seg.f):
        return None
    key = (seg.a, seg.b, seg.phi, seg.f, S.shape, S.tobytes())
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    L = _factor(seg, S)
    _CACHE[key] = L
    if len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return L


def _factor(seg: Segment, S: np.ndarray) -> np.ndarray | None:
    from delaysyn.proof.balls import mid, precision
    from delaysyn.proof.data import DATA_PREC, gram_of, pinv, to_arb
    from delaysyn.proof.quadrature import QuadratureBudget

    with precision(DATA_PREC):
        Sp = pinv(to_arb(S))
        try:
            G = gram_of([*seg.phi, *seg.f], seg.a, seg.b)
        except QuadratureBudget:
            return None  # (W = I: the proof, which needs the same enclosure, will say why it fails)
        Gg = mid(Sp * G * Sp.transpose())
    if not np.all(np.isfinite(Gg)):
        return None
    Gg = (Gg + Gg.T) / 2
    if np.max(np.abs(Gg - np.eye(S.shape[1]))) <= IDENTITY_TOL:
        return None
    W = np.linalg.inv(Gg)
    try:
        return np.linalg.cholesky((W + W.T) / 2)
    except np.linalg.LinAlgError:
        raise NumericalError(
            "the basis functions are numerically dependent on a segment: the Gram matrix of the "
            "functional's functions is not positive definite to working precision",
            field="basis",
        ) from None
