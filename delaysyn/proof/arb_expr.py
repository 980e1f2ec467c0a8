"""Expressions of the problem language evaluated in complex ball arithmetic, with analyticity checked.

The proof needs the kernels and the basis functions as *enclosures*: their values at a point,
their values and first derivatives on a complex disk, and whether they are analytic there (the
Gauss-Legendre remainder of :mod:`delaysyn.proof.quadrature` holds only for a function analytic
on the disk). Everything is evaluated as truncated power series in python-flint's ``acb_series``
at the working precision (128 bits), so one evaluation gives ``f`` and, with two terms, ``f'``.

The constants of an expression are the binary64 numbers it was parsed into (``pi`` is
``math.pi``): the proof is about the expressions as delaysyn reads them.

A node that is not analytic on the disk returns None when ``analytic`` is set:

* ``abs(u)``, ``sqrt(u)``, ``log(u)`` and a non-integer power ``u^y``: analytic where the real part of
  ``u`` keeps one sign (``abs``) or is positive (the principal branches of the others);
* ``atan(u)``: where ``|Im u| < 1`` or ``Re u`` keeps one sign (off its branch cuts);
* a comparison: where the sign of ``left - right`` is decided on the whole disk (it is a constant
  there, 0 or 1).

Without ``analytic`` (a point, or a real interval whose enclosure is all that is needed) an
undecided comparison is the ball [0, 1] and ``abs`` the enclosure of the modulus. Poles (``tan``,
``tanh``, a division by a ball that contains 0) give non-finite balls, which the callers reject.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from flint import acb, acb_series, arb

from delaysyn.expr import Add, Cmp, Const, Expr, Func, Mul, Pow, Var

Series = acb_series


def constant(value: acb | arb | float, length: int) -> Series:
    """The constant series ``value + 0 x + ...`` of ``length`` terms."""
    return acb_series([acb(value)], prec=length)


def variable(at: acb, length: int) -> Series:
    """The series of the variable at ``at``: ``at + x`` (``at`` when ``length`` is 1)."""
    return acb_series([at, 1] if length > 1 else [at], prec=length)


def head(u: Series) -> acb:
    """The constant term of a series (0 for the zero series, whose coefficient list is empty)."""
    c = u.coeffs()
    return c[0] if c else acb(0)


def _sign(u: Series) -> int:
    """+1 or -1 when the real part of u's value keeps that sign on the ball, else 0."""
    re = head(u).real
    if re > 0:
        return 1
    if re < 0:
        return -1
    return 0


def _unit_ball() -> acb:
    return acb(arb(0.5, 0.5))


def evaluate(
    e: Expr, at: acb, *, length: int = 1, analytic: bool = False, override: Mapping[Cmp, int] | None = None
) -> Series | None:
    """``e`` (of the variable ``tau``) as a series at the ball ``at``; None where not analytic.

    Parameters
    ----------
    e : the expression
    at : a complex ball (a point, or a disk)
    length : 1 for the value, 2 for the value and the first derivative
    analytic : check that ``e`` is analytic on ``at`` (return None where it is not)
    override : comparisons whose value (0 or 1) is known where it matters
        (:func:`delaysyn.proof.quadrature.decided`)
    """
    return _Evaluator(variable(at, length), length, analytic, override or {}).run(e)


class _Evaluator:
    def __init__(self, x: Series, length: int, analytic: bool, override: Mapping[Cmp, int]) -> None:
        self.x, self.length, self.analytic, self.override = x, length, analytic, override

    def run(self, e: Expr) -> Series | None:
        if isinstance(e, Const):
            return constant(e.value, self.length)
        if isinstance(e, Var):
            return self.x
        if isinstance(e, Add | Mul):
            return self._fold(e)
        if isinstance(e, Pow):
            return self._pow(e)
        if isinstance(e, Func):
            u = self.run(e.arg)
            return None if u is None else self._func(e.name, u)
        if isinstance(e, Cmp):
            return self._cmp(e)
        raise TypeError(f"not an expression: {e!r}")

    def _fold(self, e: Add | Mul) -> Series | None:
        parts = e.terms if isinstance(e, Add) else e.factors
        out = self.run(parts[0])
        for p in parts[1:]:
            v = self.run(p)
            if out is None or v is None:
                return None
            out = out + v if isinstance(e, Add) else out * v
        return out

    def _pow(self, e: Pow) -> Series | None:
        base = self.run(e.base)
        if base is None:
            return None
        y = e.exponent
        if isinstance(y, Const) and float(y.value).is_integer() and abs(y.value) <= 2.0**62:
            k = int(y.value)
            if k >= 0:
                return base**k
            return None if head(base).contains(0) else (constant(1, self.length) / base) ** (-k)
        if isinstance(y, Const) and y.value == 0.5:
            return self._func("sqrt", base)
        exponent = self.run(y)
        if exponent is None or _sign(base) <= 0:  # a real power of a base not proven positive
            return None
        return (exponent * base.log()).exp()

    def _func(self, name: str, u: Series) -> Series | None:
        if name in _ENTIRE:
            return _ENTIRE[name](u)
        if name == "abs":
            return self._abs(u)
        if name in ("sqrt", "log"):
            if self.analytic and _sign(u) <= 0:
                return None
            return u.sqrt() if name == "sqrt" else u.log()
        if name == "atan":
            u0 = head(u)
            if self.analytic and not (abs(u0.imag) < 1 or _sign(u) != 0):
                return None
            return u.atan()
        if name == "tan":
            return u.tan()
        if name == "tanh":
            two = (2 * u).exp()
            return None if head(two + 1).contains(0) else (two - 1) / (two + 1)
        raise TypeError(f"unknown function {name!r}")

    def _abs(self, u: Series) -> Series | None:
        s = _sign(u)
        if s:
            return u if s > 0 else -u
        if self.analytic or self.length > 1:
            return None
        return constant(abs(head(u).real), 1)

    def _cmp(self, e: Cmp) -> Series | None:
        if e in self.override:
            return constant(self.override[e], self.length)
        left, right = self.run(e.left), self.run(e.right)
        if left is None or right is None:
            return None
        d = head(left - right).real
        if e.op in (">", ">="):
            true, false = d > 0, d < 0
        else:
            true, false = d < 0, d > 0
        if true or false:
            return constant(1 if true else 0, self.length)
        if self.analytic or self.length > 1:
            return None
        return constant(_unit_ball(), 1)


_ENTIRE: dict[str, Callable[[Series], Series]] = {
    "exp": lambda u: u.exp(),
    "sin": lambda u: u.sin(),
    "cos": lambda u: u.cos(),
    "sinh": lambda u: (u.exp() - (-u).exp()) / 2,
    "cosh": lambda u: (u.exp() + (-u).exp()) / 2,
}


def value(
    e: Expr, at: acb, *, analytic: bool = False, override: Mapping[Cmp, int] | None = None
) -> acb | None:
    """The enclosure of ``e`` at ``at`` (None where not analytic, when ``analytic`` is set)."""
    s = evaluate(e, at, length=1, analytic=analytic, override=override)
    return None if s is None else head(s)


def derivative(
    e: Expr, at: acb, *, analytic: bool = False, override: Mapping[Cmp, int] | None = None
) -> acb | None:
    """The enclosure of ``e'`` at ``at`` (None where ``e`` is not analytic or not differentiable)."""
    s = evaluate(e, at, length=2, analytic=analytic, override=override)
    if s is None:
        return None
    c = s.coeffs()
    return c[1] if len(c) > 1 else acb(0)
