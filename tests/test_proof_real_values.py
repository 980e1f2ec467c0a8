"""The real-ball evaluator of the Gram nodes against the complex-series one, and against 40 digits."""

from __future__ import annotations

import mpmath as mp
import pytest
from flint import acb, arb

from delaysyn.expr import parse
from delaysyn.proof import arb_expr, arb_real, quadrature

FORMULAS = [
    "exp(-3*tau) * sin(2*tau) + tau^3 - 0.25",
    "cosh(tau) - sinh(tau/2) + tanh(3*tau)",
    "sqrt(tau + 2) * log(tau + 1.5)",
    "atan(4*tau - 1) / (1 + tau^2)",
    "abs(tau - 0.3) + (tau + 2)^0.5 + (tau + 3)^(-2)",
    "(tau + 1.5)^tau + tan(tau / 3)",
    "1 + (tau > 0.25) * tau - (tau <= -0.5)",
]
POINTS = [-1.0, -0.73, -0.5, -0.1, 0.0, 0.2, 0.25, 0.61, 0.99]


def _mp(text: str, t: float) -> mp.mpf:
    env = {"tau": mp.mpf(t), "exp": mp.exp, "sin": mp.sin, "cos": mp.cos, "sinh": mp.sinh, "cosh": mp.cosh,
           "tanh": mp.tanh, "tan": mp.tan, "atan": mp.atan, "sqrt": mp.sqrt, "log": mp.log, "abs": abs}
    return eval(text.replace("^", "**"), env)  # noqa: S307 (the test's own formulas)


@pytest.mark.parametrize("text", FORMULAS)
def test_real_values_enclose_the_40_digit_value_and_meet_the_complex_ones(text: str) -> None:
    e = parse(text, allow_comparisons=True)
    mp.mp.dps = 40
    for t in POINTS:
        if ">" in text or "<" in text:
            continue  # (mpmath has no comparisons in this form: checked below)
        x = arb(t)
        r = arb_real.real_value(e, x)
        c = arb_expr.value(e, acb(x))
        assert r is not None and c is not None and r.is_finite()
        assert r.overlaps(c.real)
        assert r.contains(arb(mp.nstr(_mp(text, t), 35))) or r.overlaps(arb(mp.nstr(_mp(text, t), 35)))
        assert r.rad() <= 1e-12 * max(1.0, abs(float(r.mid())))


def test_comparisons_are_decided_overridden_or_the_unit_ball() -> None:
    e = parse("1 + (tau > 0.25) * tau - (tau <= -0.5)", allow_comparisons=True)
    assert float(arb_real.real_value(e, arb(0.5)).mid()) == 1.5
    assert float(arb_real.real_value(e, arb(-0.75)).mid()) == 0.0
    assert float(arb_real.real_value(e, arb(0.1)).mid()) == 1.0
    undecided = arb_real.real_value(e, arb(0.25, 1e-6))
    assert undecided.contains(arb(1.0)) and undecided.contains(arb(1.25))
    cmp = next(c for c in quadrature.comparisons([e]) if c.op == ">")
    assert float(arb_real.real_value(e, arb(0.25, 1e-6), {cmp: 1}).mid()) == pytest.approx(1.25, abs=1e-5)


def test_undefined_real_values_are_not_finite_or_none() -> None:
    for text in ("sqrt(tau)", "log(tau)", "tau^(-1)", "tau^tau"):
        v = arb_real.real_value(parse(text), arb(0, 0.5))
        assert v is None or not v.is_finite()


def test_the_compiled_cache_stays_bounded(monkeypatch) -> None:
    monkeypatch.setattr(arb_real, "CACHE_LIMIT", 5)
    arb_real._COMPILED.clear()
    for k in range(12):
        assert float(arb_real.real_value(parse(f"tau + {k}"), arb(1)).mid()) == 1 + k
        assert len(arb_real._COMPILED) <= 5
