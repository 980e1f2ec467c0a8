"""Legendre enrichment of f, automatic refinement, monotonicity, soundness at every degree."""

from __future__ import annotations

from pathlib import Path

import pytest

import delaysyn
from delaysyn.refine import refine, with_degree

ROOT = Path(__file__).resolve().parents[1]


def load(name: str):
    return delaysyn.load_problem(ROOT / "problems" / f"{name}.yaml")


@pytest.fixture(scope="module")
def pie():
    return load("pietools_constant_kernel")


def test_default_basis_fails_degree_2_certifies(pie) -> None:
    assert delaysyn.analysis.analyse(pie).status == "infeasible"
    res = delaysyn.analysis.analyse(with_degree(pie, 2))
    assert res.status == "certified"
    assert res.gamma == pytest.approx(1.25097, abs=1e-3)
    assert res.gamma >= 1.2508  # the constant-delay H-inf norm at r = 1 is 1.25082
    assert res.basis["degree"] == 2 and res.basis["d1"] == 3


def test_refine_finds_it_by_itself(pie) -> None:
    res = refine(pie, max_degree=4)
    assert res.status == "certified"
    assert res.gamma == pytest.approx(1.25097, abs=1e-3)
    assert res.gamma >= 1.2508
    degrees = [s["degree"] for s in res.refinement]
    assert degrees[0] == 0 and res.refinement[0]["status"] == "infeasible"
    assert "improved by" in res.refinement_stop
    assert res.to_dict()["refinement"]["steps"][-1]["degree"] == degrees[-1]


CASES = [
    ("pietools_constant_kernel", (0.9, 1.1)),
    ("pietools_constant_kernel", (0.7, 1.3)),
    ("pietools_constant_kernel", (0.5, 1.5)),
    ("constant_delay", (0.8, 0.8)),
    ("constant_delay", (0.6, 1.0)),
    ("r1_zero", (0.0, 0.5)),
]


@pytest.mark.parametrize("name, interval", CASES, ids=[f"{n}{iv}" for n, iv in CASES])
def test_gamma_never_increases_with_the_degree(name: str, interval: tuple[float, float]) -> None:
    # a richer f contains the poorer one: gamma(N + 1) <= gamma(N), feasibility never lost
    pb = load(name)
    previous = None
    for degree in range(3):
        res = delaysyn.analysis.analyse(with_degree(pb, degree), *interval)
        if previous is not None and previous.certified:
            assert res.certified
            assert res.gamma <= previous.gamma * (1 + 1e-6)
        previous = res
    assert previous.certified


@pytest.mark.parametrize("interval", [(0.1, 0.5), (2.1, 2.1)])
def test_unstable_constant_delays_stay_uncertified_at_every_degree(pie, interval) -> None:
    # the constant-delay system is unstable for r < 0.2 and r > 2.0413
    for degree in range(4):
        assert delaysyn.analysis.analyse(with_degree(pie, degree), *interval).status != "certified"


def test_example_4_1_enriched_is_no_worse_than_table_1() -> None:
    pb = load("example_4_1")
    g1 = delaysyn.analysis.analyse(with_degree(pb, 1))
    g2 = delaysyn.analysis.analyse(with_degree(pb, 2))
    assert g1.certified and g2.certified
    # measured: 0.551097 (degree 0), 0.541241 (1), 0.531736 (2)
    assert g1.gamma <= 0.551096 and g2.gamma <= g1.gamma * (1 + 1e-6)
    assert g2.gamma >= 0.522714  # still above the constant-delay H-inf norm at r2 = 1.25


def test_conservatism_report_states_gamma_lower_and_the_ratio() -> None:
    pb = load("example_4_1")
    res = delaysyn.analysis.analyse(pb, 1.0, 1.23)
    c = res.conservatism
    assert c["gamma_lower"] == pytest.approx(0.491510, rel=1e-5)  # constant-delay H-inf at r = 1.23
    assert c["at_r"] == pytest.approx(1.23)
    assert c["ratio"] == pytest.approx(res.gamma / c["gamma_lower"])
    assert 1.0 < c["ratio"] < 1.1 and c["verdict"] == "consistent"
    assert res.to_dict()["conservatism"]["gamma_lower"] == c["gamma_lower"]


def test_a_richer_basis_brings_the_ratio_near_one(pie) -> None:
    res = delaysyn.analysis.analyse(with_degree(pie, 3))
    assert res.conservatism["ratio"] == pytest.approx(1.0, abs=1e-4)  # 1.250823 / 1.25082
    assert delaysyn.analysis.analyse(with_degree(pie, 1)).conservatism["ratio"] > 1.1


def _failing_at(monkeypatch: pytest.MonkeyPatch, degree: int) -> None:
    """Theorem 1 as it is, except that the analysis at ``degree`` cannot be built."""
    from delaysyn import analysis
    from delaysyn.errors import NumericalError

    real = analysis.analyse

    def analyse(problem, *args, **kwargs):  # type: ignore[no-untyped-def]
        if problem.basis.degree == degree:
            raise NumericalError("the derivative of 'P' is not represented by the basis", field="basis")
        return real(problem, *args, **kwargs)

    monkeypatch.setattr(analysis, "analyse", analyse)


def test_a_degree_that_cannot_be_analysed_keeps_the_certified_degrees_before(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from delaysyn.refine import analyse_refined

    _failing_at(monkeypatch, 2)
    pb = delaysyn.load_problem(ROOT / "problems" / "gu_io_r1_5.yaml")
    res = analyse_refined(pb, policy="on", conservatism=False)
    assert res.certified and res.basis["degree"] == 1
    assert [s["degree"] for s in res.refinement] == [0, 1]
    assert res.refinement_stop.startswith("degree 2 could not be analysed (the derivative of 'P'")


def test_a_degree_that_cannot_be_analysed_ends_auto_with_its_diagnosis(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from delaysyn.refine import analyse_refined

    _failing_at(monkeypatch, 1)
    pb = delaysyn.load_problem(ROOT / "problems" / "gu_constant_kernel.yaml")
    res = analyse_refined(pb, policy="auto", conservatism=False)
    assert res.status == "infeasible" and res.basis["degree"] == 0
    assert res.refinement_stop.startswith("degree 1 could not be analysed")
    assert res.diagnosis is not None and res.diagnosis.kind == "basis"


def test_a_certified_climb_estimates_the_output_scale_once(monkeypatch: pytest.MonkeyPatch) -> None:
    # the output scale does not depend on f: the raised degrees solve with the first one's, and
    # their results are those of their own analyses
    from delaysyn import analysis
    from delaysyn.refine import auto_refine

    pb = load("example_4_1")
    calls = []
    real = analysis.gamma_scale

    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(analysis, "gamma_scale", counted)
    res = auto_refine(pb, max_degree=1)
    assert [s["degree"] for s in res.refinement] == [0, 1]
    assert len(calls) == 1
    alone = analysis.analyse(with_degree(pb, 1), conservatism=False)
    assert len(calls) == 2
    assert res.gamma == alone.gamma and res.margins == alone.margins
    assert (res.sdp["gamma_scale"], res.sdp["gamma_scale_source"]) == (alone.sdp["gamma_scale"], "estimate")
