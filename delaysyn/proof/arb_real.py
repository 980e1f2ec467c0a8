"""Expressions of the problem language evaluated at a real ball, in real ball arithmetic.

The Gram quadrature of :mod:`delaysyn.proof.quadrature` needs each kernel and basis function at
every Gauss-Legendre node of every panel: real points, values only, no analyticity check. This
module gives that case its own evaluator: each expression is compiled once into nested closures
over python-flint's ``arb`` (real balls), which costs a fraction of interpreting the tree in
complex power series (:mod:`delaysyn.proof.arb_expr`).

The enclosures are Arb's, so each value is rigorous; it may be narrower than the complex one,
never wrong. Where the complex evaluation has a real part but the real function is undefined
(``sqrt`` or ``log`` of a ball reaching below 0, a pole), the real ball is not finite, and the
callers reject it as they reject any non-finite value. A comparison whose sign is undecided is
the ball [0, 1], as in :func:`delaysyn.proof.arb_expr.evaluate` without ``analytic``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from flint import arb

from delaysyn.expr import Add, Cmp, Const, Expr, Func, Mul, Pow, Var

#: A compiled expression: (the point, the decided comparisons) -> its enclosure, or None.
Compiled = Callable[[arb, Mapping[Cmp, int]], "arb | None"]

_COMPILED: dict[Expr, Compiled] = {}
#: The cache is emptied when it reaches this many expressions (a long batch run of many problems).
CACHE_LIMIT = 20000


def real_value(e: Expr, x: arb, override: Mapping[Cmp, int] | None = None) -> arb | None:
    """The enclosure of ``e`` at the real ball ``x``; None where a power is not defined there."""
    return compiled(e)(x, override or {})


def compiled(e: Expr) -> Compiled:
    """``e`` compiled, once per process while the cache holds it (expressions are immutable and
    compare by value; the cache is bounded by :data:`CACHE_LIMIT`)."""
    fn = _COMPILED.get(e)
    if fn is None:
        if len(_COMPILED) >= CACHE_LIMIT:
            _COMPILED.clear()
        fn = _COMPILED[e] = _compile(e)
    return fn


def _compile(e: Expr) -> Compiled:
    if isinstance(e, Const):
        c = arb(e.value)
        return lambda x, over: c
    if isinstance(e, Var):
        return lambda x, over: x
    if isinstance(e, Add | Mul):
        return _fold(e)
    if isinstance(e, Pow):
        return _pow(e)
    if isinstance(e, Func):
        return _func(e.name, compiled(e.arg))
    if isinstance(e, Cmp):
        return _cmp(e)
    raise TypeError(f"not an expression: {e!r}")


def _fold(e: Add | Mul) -> Compiled:
    parts = [compiled(p) for p in (e.terms if isinstance(e, Add) else e.factors)]
    add = isinstance(e, Add)

    def fold(x: arb, over: Mapping[Cmp, int]) -> arb | None:
        out = parts[0](x, over)
        for p in parts[1:]:
            v = p(x, over)
            if out is None or v is None:
                return None
            out = out + v if add else out * v
        return out

    return fold


def _pow(e: Pow) -> Compiled:
    base = compiled(e.base)
    y = e.exponent
    if isinstance(y, Const) and float(y.value).is_integer() and abs(y.value) <= 2.0**62:
        k = int(y.value)

        def integer(x: arb, over: Mapping[Cmp, int]) -> arb | None:
            b = base(x, over)
            if b is None:
                return None
            if k >= 0:
                return b**k
            return None if b.contains(0) else (1 / b) ** (-k)

        return integer
    if isinstance(y, Const) and y.value == 0.5:
        return _func("sqrt", base)
    exponent = compiled(y)

    def real(x: arb, over: Mapping[Cmp, int]) -> arb | None:
        b, p = base(x, over), exponent(x, over)
        if b is None or p is None or not b > 0:  # a real power of a base not proven positive
            return None
        return (p * b.log()).exp()

    return real


_FUNCS: dict[str, Callable[[arb], arb]] = {
    "exp": arb.exp,
    "sin": arb.sin,
    "cos": arb.cos,
    "sinh": arb.sinh,
    "cosh": arb.cosh,
    "tanh": arb.tanh,
    "tan": arb.tan,
    "atan": arb.atan,
    "sqrt": arb.sqrt,
    "log": arb.log,
    "abs": abs,
}


def _func(name: str, arg: Compiled) -> Compiled:
    if name not in _FUNCS:
        raise TypeError(f"unknown function {name!r}")
    f = _FUNCS[name]

    def func(x: arb, over: Mapping[Cmp, int]) -> arb | None:
        u = arg(x, over)
        return None if u is None else f(u)

    return func


_UNIT = arb(0.5, 0.5)


def _cmp(e: Cmp) -> Compiled:
    left, right = compiled(e.left), compiled(e.right)
    greater = e.op in (">", ">=")

    def cmp(x: arb, over: Mapping[Cmp, int]) -> arb | None:
        if over and e in over:
            return arb(over[e])
        lv, rv = left(x, over), right(x, over)
        if lv is None or rv is None:
            return None
        d = lv - rv
        true, false = (d > 0, d < 0) if greater else (d < 0, d > 0)
        if true or false:
            return arb(1 if true else 0)
        return _UNIT

    return cmp
