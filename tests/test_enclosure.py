"""Tests of the rigorous enclosures (delaysyn.enclosure) and of the breakpoints they give.

The reference is mpmath's interval arithmetic at 200 bits (the natural interval
extension computed almost exactly): delaysyn's enclosure, in double precision
with outward rounding, must contain it and be no wider than it by more than
rounding.  Point samples and slopes are checked on random intervals too.
"""

from __future__ import annotations

import math
import zlib

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from delaysyn.enclosure import Unbounded, enclose, residual_bound, resolve, slope
from delaysyn.expr import Add, Cmp, Const, Func, Mul, Pow, Var, evaluate, parse

IV = mpmath.iv
MP = mpmath.mp

FORMULAS = [
    "0.3*exp(cos(5*tau)) - 0.1*exp(sin(5*tau)) - 0.4",
    "log(2 - tau) - 1",
    "0.2*cos(exp(tau)) + 0.1*sin(exp(tau))",
    "log(2 - cos(tau)) - 1.2",
    "sqrt(1 - tau^2)",
    "tau^3 - 2*tau + tau^2",
    "(tau + 0.3003)^-2",
    "tan(tau) + tau^5",
    "atan(3*tau) + tanh(tau)",
    "cosh(tau) - sinh(2*tau)",
    "abs(tau + 0.5) * exp(tau)",
    "tau^1.5",
    "2^tau + tau^tau",
    "79788.45608*exp(-5000000000*(tau + 0.3003)^2)",
    "1/(tau + 0.3003)",
    "sqrt(-tau)",
]


def _monotone(fn, x, even: bool = False):
    """A 200-bit interval of a monotone (or even, increasing on |x|) function of an interval."""
    a, b = mpmath.mpf(x.a), mpmath.mpf(x.b)
    if even:
        lo = 0 if a <= 0 <= b else min(abs(a), abs(b))
        a, b = mpmath.mpf(lo), max(abs(a), abs(b))
    with MP.workprec(220):
        return IV.mpf([fn(a), fn(b)])


def _mp(e, x):
    """The natural interval extension of ``e`` in mpmath's interval context (None if undefined)."""
    if isinstance(e, Const):
        return IV.mpf(e.value)
    if isinstance(e, Var):
        return x
    if isinstance(e, Add | Mul):
        parts = [_mp(t, x) for t in (e.terms if isinstance(e, Add) else e.factors)]
        if any(p is None for p in parts):
            return None
        out = parts[0]
        for p in parts[1:]:
            out = out + p if isinstance(e, Add) else out * p
        return out
    if isinstance(e, Pow):
        b = _mp(e.base, x)
        if b is None:
            return None
        if isinstance(e.exponent, Const) and float(e.exponent.value).is_integer():
            n = int(e.exponent.value)
            if n < 0 and b.a <= 0 <= b.b:
                return None
            return b**n
        if b.a < 0 or (b.a == 0 and isinstance(e.exponent, Const) and e.exponent.value < 0):
            return None
        g = _mp(e.exponent, x)
        return None if g is None else IV.exp(g * IV.log(b)) if b.a > 0 else b ** IV.mpf(e.exponent.value)
    if isinstance(e, Func):
        u = _mp(e.arg, x)
        if u is None:
            return None
        if e.name in ("log", "sqrt") and u.a < 0 or (e.name == "log" and u.a == 0):
            return None
        if e.name == "tan":
            k_a, k_b = (math.floor(float(v) / math.pi + 0.5) for v in (u.a, u.b))
            if k_a != k_b:
                return None
        if e.name in ("exp", "log", "sqrt", "sin", "cos", "tan"):
            return getattr(IV, e.name)(u)
        if e.name == "abs":
            return IV.mpf([0 if u.a <= 0 <= u.b else min(abs(u.a), abs(u.b)), max(abs(u.a), abs(u.b))])
        fn = {"sinh": mpmath.sinh, "tanh": mpmath.tanh, "atan": mpmath.atan, "cosh": mpmath.cosh}[e.name]
        return _monotone(fn, u, even=e.name == "cosh")
    raise TypeError(e)


def _mp_point(e, t):
    """``e(t)`` at 200 bits (mpmath's real functions), None where undefined."""
    if isinstance(e, Const):
        return mpmath.mpf(e.value)
    if isinstance(e, Var):
        return t
    if isinstance(e, Add | Mul):
        parts = [_mp_point(u, t) for u in (e.terms if isinstance(e, Add) else e.factors)]
        if any(p is None for p in parts):
            return None
        return mpmath.fsum(parts) if isinstance(e, Add) else mpmath.fprod(parts)
    if isinstance(e, Pow):
        b, g = _mp_point(e.base, t), _mp_point(e.exponent, t)
        if b is None or g is None or (b < 0 and g != int(g)) or (b == 0 and g < 0):
            return None
        return b**g
    u = _mp_point(e.arg, t)
    if u is None or (e.name in ("log", "sqrt") and u < 0) or (e.name == "log" and u == 0):
        return None
    return getattr(mpmath, {"abs": "fabs"}.get(e.name, e.name))(u)


@pytest.mark.parametrize("formula", FORMULAS)
def test_enclosure_holds_the_range_and_is_as_tight_as_mpmath(formula: str) -> None:
    """Inner check: 200-bit values at 33 points lie inside; outer: no wider than mpmath's intervals."""
    e = parse(formula)
    rng = np.random.default_rng(zlib.crc32(formula.encode()))
    a = rng.uniform(-1.5, 0.2, 60)
    b = a + 10.0 ** rng.uniform(-9, 0, 60)
    lo, hi = enclose(e, a, b)
    IV.prec = 200
    for i in range(a.size):
        ref = _mp(e, IV.mpf([a[i], b[i]]))
        if ref is None or not (mpmath.isfinite(ref.a) and mpmath.isfinite(ref.b)) or abs(ref.b) > 1e300:
            continue  # undefined or overflowing somewhere: delaysyn may say unbounded (tested below)
        assert np.isfinite(lo[i]) and np.isfinite(hi[i]), (formula, a[i], b[i])
        with MP.workprec(200):
            for t in np.linspace(a[i], b[i], 33):
                v = _mp_point(e, mpmath.mpf(t))
                assert v is None or lo[i] <= v <= hi[i], (formula, t, lo[i], hi[i], v)
        slack = 1e-12 * max(1.0, abs(float(ref.a)), abs(float(ref.b)))  # cancellation: absolute
        assert lo[i] >= float(ref.a) - slack and hi[i] <= float(ref.b) + slack, (formula, a[i], b[i])


def test_unbounded_where_undefined_or_a_pole() -> None:
    cases = {
        "1/(tau + 0.3003)": (-0.31, -0.3),
        "log(tau + 0.5)": (-0.6, -0.4),
        "sqrt(tau)": (-0.1, 0.1),
        "tan(tau)": (1.5, 1.6),
        "exp(1000*tau)": (0.0, 1.0),
        "tau^-2": (-1e-9, 1e-9),
        "(tau > 0)/tau": (-1.0, 1.0),
    }
    for formula, (a, b) in cases.items():
        lo, hi = enclose(parse(formula, allow_comparisons=True), a, b)
        assert lo == -math.inf and hi == math.inf, formula


def test_exact_operations_stay_exact() -> None:
    # 1 - tau^2 at tau = -1 is exactly 0, so the square root stays defined on [-1, 0]
    lo, hi = enclose(parse("sqrt(1 - tau^2)"), -1.0, -1.0)
    assert lo == 0.0 and hi == 0.0
    lo, hi = enclose(parse("tau + 0.5"), -0.5, -0.5)
    assert lo == 0.0 and hi == 0.0
    lo, hi = enclose(parse("0.1*tau"), 3.0, 3.0)  # inexact: rounded outward
    assert lo < 0.1 * 3.0 < hi or lo <= 0.30000000000000004 <= hi
    assert hi - lo <= 2 * np.spacing(0.3)


_ATOMS = st.sampled_from(
    ["tau", "exp(tau)", "sin(3*tau)", "cos(tau)", "log(2 - tau)", "atan(tau)", "tau^2", "abs(tau + 0.3)"]
)


@st.composite
def _formulas(draw) -> str:
    terms = draw(st.lists(_ATOMS, min_size=1, max_size=4))
    ops = draw(st.lists(st.sampled_from(["+", "-", "*"]), min_size=len(terms) - 1, max_size=len(terms) - 1))
    k = draw(st.floats(-5, 5, allow_nan=False))
    out = f"({k!r})*{terms[0]}"
    for op, t in zip(ops, terms[1:], strict=True):
        out += f" {op} {t}"
    wrap = draw(st.sampled_from(["", "exp", "sin", "tanh"]))
    return f"{wrap}({out})" if wrap else out


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_formulas(), st.floats(-1.5, 0.5), st.floats(1e-8, 1.0))
def test_samples_and_slopes_lie_in_the_enclosures(formula: str, a: float, w: float) -> None:
    e = parse(formula)
    b = a + w
    lo, hi = enclose(e, a, b)
    t = np.linspace(a, b, 41)
    v = evaluate(e, t)
    tol = 1e-12 * (1 + np.max(np.abs(v)))
    assert np.all(v >= lo - tol) and np.all(v <= hi + tol), formula
    s_lo, s_hi = slope(e, a, b)
    with np.errstate(all="ignore"):
        q = np.diff(v) / np.diff(t)
    good = np.isfinite(q) & (np.diff(t) > 1e-6 * max(1.0, abs(a)))
    stol = 1e-6 * (1 + np.max(np.abs(q[good]), initial=0.0))
    assert np.all(q[good] >= s_lo - stol) and np.all(q[good] <= s_hi + stol), formula


def test_slope_is_unbounded_across_a_jump_and_zero_beside_it() -> None:
    e = Cmp(">", Var("tau"), Const(-0.5))
    lo, hi = slope(e, np.array([-0.6, -0.4]), np.array([-0.4, -0.3]))
    assert lo[0] == -math.inf and hi[0] == math.inf and lo[1] == 0.0 and hi[1] == 0.0


@pytest.mark.parametrize("width", [1e-5, 1e-4, 1e-3])
def test_resolve_puts_panels_on_a_narrow_pulse(width: float) -> None:
    c = -0.3003
    g = parse(f"exp(-((tau - {c!r})/{width!r})^2)")
    part = resolve([Const(1.0), g], -0.5, 0.0)
    inside = (part.edges > c - width) & (part.edges < c + width)
    assert inside.sum() >= 2  # the pulse has panels of its own width
    assert part.edges.size < 400
    assert part.sup[1] >= 1.0 and part.sup[1] <= 1.0 + 1e-12


def test_resolve_reports_where_a_pole_is() -> None:
    with pytest.raises(Unbounded) as info:
        resolve([Const(1.0), parse("0.001/(tau + 0.3003)")], -0.5, 0.0)
    assert info.value.index == 1 and info.value.where == pytest.approx(-0.3003, abs=1e-9)


def test_residual_bound_of_an_identity_is_tiny() -> None:
    r = parse("sin(tau)^2 + cos(tau)^2 - 1")
    bound = residual_bound(r, np.linspace(-1.0, 0.0, 5), 1e-9)
    assert bound.sup <= 1e-9 and bound.l2 <= 1e-9
    bound = residual_bound(parse("1e-3*sin(40*tau)"), np.linspace(-1.0, 0.0, 5), 1e-12, max_panels=64)
    assert bound.sup >= 9e-4  # a real residual is never bounded below its size
    assert bound.l2 >= 1e-3 * math.sqrt(0.5) * 0.99  # its L2 norm on [-1, 0] is about 1e-3 / sqrt(2)


def test_residual_bound_of_a_jump_weighs_only_its_width() -> None:
    r = parse("(tau > -0.5) - (tau >= -0.5)", allow_comparisons=True)  # 0 but at tau = -0.5
    bound = residual_bound(r, np.array([-1.0, 0.0]), 1e-9)
    assert bound.l2 <= 1e-5 and bound.edges.size < 200


def test_panels_are_graded_toward_a_singular_end_and_split_at_a_kink() -> None:
    part = resolve([parse("sqrt(-tau)")], -1.0, 0.0)
    assert np.diff(part.edges)[-1] < 1e-9  # graded geometrically toward tau = 0
    assert part.edges.size < 100
    part = resolve([parse("abs(tau + 0.7)")], -1.0, 0.0)
    assert np.min(np.abs(part.edges + 0.7)) < 1e-15 and part.edges.size < 10  # a breakpoint, no grading
    part = resolve([parse("(tau > -0.3)*exp(tau)", allow_comparisons=True)], -1.0, 0.0)
    assert np.min(np.abs(part.edges + 0.3)) < 1e-15 and part.edges.size < 20
