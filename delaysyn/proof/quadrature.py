"""Enclosures of Gram matrices: Gauss-Legendre with a proven remainder, on panels the proof chooses.

For functions ``v_1 .. v_k`` of ``tau`` on [a, b], :func:`gram` returns an ``arb_mat`` that
contains ``int_a^b v v' dtau``. On each panel ``[c - h, c + h]``:

* the n-point Gauss-Legendre sum ``h sum_k w_k v(c + h x_k) v(c + h x_k)'``, with the nodes and
  weights as balls (``arb.legendre_p_root``) and the functions as balls (:mod:`arb_expr`);
* plus, entry by entry, the remainder bound ``h (64 / 15) B_i B_j rho^(-2n) / (rho^2 - 1)``
  (Trefethen, "Is Gauss quadrature better than Clenshaw-Curtis?", SIAM Review 50 (2008), Thm 4.5):
  ``v_i v_j`` is analytic inside the Bernstein ellipse ``E_rho`` of the panel and bounded there
  by ``B_i B_j``. Analyticity and ``B_i`` come from one evaluation on a complex disk that
  contains ``E_rho`` (centre c, radius ``h (rho + 1/rho) / 2``) with analyticity checked.

A panel where no ``rho`` and n meet the tolerance is bisected. The panel ends are exact
rationals, so the panels partition [a, b] exactly however deep the bisection goes; the balls of
the ends only widen the enclosures. A panel narrower than ``2^-MAX_DEPTH (b - a)`` is enclosed
crudely, ``2 h v(P) v(P)'`` with ``v(P)`` the enclosure on the real interval P.

**Comparisons at a panel end.** The integral over P depends on v only almost everywhere, so a
comparison ``d >= 0`` (or ``>``, ``<``, ``<=``) that keeps one value on the *open* panel may be
replaced by that constant (:func:`decided`): when the enclosure of d on P excludes 0, or when
d is exactly 0 at an end of P that is an end of [a, b] and the enclosure of d' on P excludes 0
(then d has one strict sign on the rest of P). This is how a kernel that jumps at a segment end
(a breakpoint, a point delay) is integrated without bisecting towards the jump.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from fractions import Fraction

from flint import acb, arb, arb_mat, fmpq

from delaysyn.errors import DelaysynError
from delaysyn.expr import Cmp, Expr, children
from delaysyn.proof import arb_expr

#: Bernstein ellipse parameters tried on each panel, widest first.
RHOS = (32.0, 12.0, 5.0, 2.5, 1.6)
#: Numbers of Gauss-Legendre nodes tried, fewest first.
NODES = (8, 16, 24, 32, 48, 64, 96, 128)
#: Deepest bisection: panels below 2^-MAX_DEPTH of the segment are enclosed crudely.
MAX_DEPTH = 100
#: Most panels tried on one segment before the enclosure gives up (:class:`QuadratureBudget`).
MAX_PANELS = 1000


class QuadratureBudget(DelaysynError):
    """The Gram quadrature would need more than :data:`MAX_PANELS` panels: nothing is enclosed."""

Values = Callable[[acb, bool, dict[Cmp, int]], list[acb] | None]


@functools.cache
def _rule(n: int, prec: int) -> tuple[tuple[arb, arb], ...]:
    del prec  # part of the cache key: the nodes are computed at the working precision
    return tuple(arb.legendre_p_root(n, k, weight=True) for k in range(n))


def comparisons(exprs: Sequence[Expr]) -> list[Cmp]:
    """Every comparison in ``exprs``, inner ones before the ones that contain them."""
    seen: dict[Cmp, None] = {}

    def walk(e: Expr) -> None:
        for c in children(e):
            walk(c)
        if isinstance(e, Cmp):
            seen.setdefault(e, None)

    for e in exprs:
        walk(e)
    return list(seen)


def _arb(x: Fraction) -> arb:
    """A ball that contains the rational x (exact when x is a dyadic of at most prec bits)."""
    return arb(fmpq(x.numerator, x.denominator))


def _ball(lo: Fraction, hi: Fraction) -> arb:
    """A real ball that contains [lo, hi]."""
    return _arb(lo).union(_arb(hi))


def decided(
    cmps: Sequence[Cmp], lo: Fraction, hi: Fraction, ends: tuple[Fraction, Fraction]
) -> dict[Cmp, int]:
    """The comparisons that keep one value on the open panel (lo, hi), with that value."""
    out: dict[Cmp, int] = {}
    whole = acb(_ball(lo, hi))
    for c in cmps:
        d = _difference(c)
        s = arb_expr.evaluate(d, whole, override=out)
        sign = _strict_sign(s)
        if sign == 0:
            sign = _sign_from_end(d, lo, hi, ends, whole, out)
        if sign:
            true = sign > 0 if c.op in (">", ">=") else sign < 0
            out[c] = 1 if true else 0
    return out


def _difference(c: Cmp) -> Expr:
    from delaysyn.expr import add, neg

    return add(c.left, neg(c.right))


def _strict_sign(s: arb_expr.Series | None) -> int:
    if s is None:
        return 0
    v = arb_expr.head(s).real
    return 1 if v > 0 else -1 if v < 0 else 0


def _sign_from_end(
    d: Expr, lo: Fraction, hi: Fraction, ends: tuple[Fraction, Fraction], whole: acb, out: dict[Cmp, int]
) -> int:
    """The sign of d on the open panel from ``d(end) = 0`` and the sign of d' on the panel."""
    for end, direction in ((lo, 1), (hi, -1)):
        if end not in ends:
            continue
        at = arb_expr.evaluate(d, acb(_arb(end)), override=out)
        if at is None or not _exact_zero(arb_expr.head(at)):
            continue
        slope = arb_expr.evaluate(d, whole, length=2, override=out)
        s = _strict_sign_of(slope.coeffs()[1] if slope is not None and len(slope.coeffs()) > 1 else None)
        if s:
            return s * direction
    return 0


def _exact_zero(z: acb) -> bool:
    return z.real.is_exact() and z.imag.is_exact() and z.real == 0 and z.imag == 0


def _strict_sign_of(z: acb | None) -> int:
    if z is None or not z.is_finite():
        return 0
    return 1 if z.real > 0 else -1 if z.real < 0 else 0


def gram(values: Values, cmps: Sequence[Cmp], a: float, b: float, size: int, tol: float) -> arb_mat:
    """An enclosure of ``int_a^b v v'`` for ``v = values(tau)`` of length ``size``.

    ``values(z, analytic, override)`` returns the list of the ``size`` values at the ball z
    (None where a value is not analytic, when ``analytic`` is set); ``override`` maps the
    comparisons decided on the panel to their values. ``tol`` is the absolute remainder
    allowed over the whole segment (each panel gets its share by width).
    """
    ends = (Fraction(a), Fraction(b))
    total = arb_mat(size, size)
    stack = [(ends[0], ends[1], 0)]
    width = ends[1] - ends[0]
    tried = 0
    while stack:
        lo, hi, depth = stack.pop()
        tried += 1
        if tried > MAX_PANELS:
            raise QuadratureBudget(
                f"the Gram quadrature on [{a:g}, {b:g}] needs more than {MAX_PANELS} panels "
                "(a kernel or basis function too narrow or too oscillatory to enclose)"
            )
        over = decided(cmps, lo, hi, ends)
        share = tol * float((hi - lo) / width)
        part = _panel(values, over, lo, hi, size, share)
        if part is None and depth < MAX_DEPTH:
            mid = (lo + hi) / 2
            stack += [(lo, mid, depth + 1), (mid, hi, depth + 1)]
            continue
        total += part if part is not None else _crude(values, over, lo, hi, size)
    return total


def _panel(
    values: Values, over: dict[Cmp, int], lo: Fraction, hi: Fraction, size: int, tol: float
) -> arb_mat | None:
    c, h = _arb((lo + hi) / 2), _arb((hi - lo) / 2)
    best = _remainder_choice(values, over, c, h, tol)
    if best is None:
        return None
    n, bound = best
    rows = [[arb(0)] * n for _ in range(size)]
    for k, (x, w) in enumerate(_rule(n, _prec())):
        v = values(acb(c + h * x), False, over)
        if v is None or not all(z.is_finite() for z in v):
            return None
        sw = w.sqrt()
        for i in range(size):
            rows[i][k] = v[i].real * sw
    V = arb_mat(rows)
    G = V * V.transpose() * h
    err = [[arb(0, (bound[i] * bound[j]).upper()) for j in range(size)] for i in range(size)]
    return G + arb_mat(err)


def _remainder_choice(
    values: Values, over: dict[Cmp, int], c: arb, h: arb, tol: float
) -> tuple[int, list[arb]] | None:
    """The fewest nodes n and the per-function factors of the remainder bound, or None."""
    for rho in RHOS:
        radius = h * (rho + 1 / rho) / 2
        disk = acb(arb(c.mid(), (c.rad() + radius).upper()), arb(0, radius.upper()))
        v = values(disk, True, over)
        if v is None or not all(z.is_finite() for z in v):
            continue
        B = [abs(z).upper() for z in v]
        scale = max((float(x.upper()) for x in B), default=0.0)
        for n in NODES:
            factor = h * arb(64) / 15 / (arb(rho) ** (2 * n)) / (arb(rho) ** 2 - 1)
            if float((factor * scale * scale).upper()) <= tol:
                return n, [(factor.sqrt() * x).upper() for x in B]
    return None


def _crude(values: Values, over: dict[Cmp, int], lo: Fraction, hi: Fraction, size: int) -> arb_mat:
    v = values(acb(_ball(lo, hi)), False, over)
    if v is None:
        v = [acb(arb("nan"))] * size
    w = _arb(hi - lo)
    return arb_mat([[v[i].real * v[j].real * w for j in range(size)] for i in range(size)])


def _prec() -> int:
    from flint import ctx

    return ctx.prec
