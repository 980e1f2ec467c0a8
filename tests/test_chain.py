"""The solver chain's policy, driven by fake backends: every backend status, raised exceptions,
the margin retry, the gap test, the kept fallback and the one log-row shape."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from delaysyn.solvers import ANALYSIS, STEP, Policy, SolveOutcome, SolverFailure, solve_chain
from delaysyn.solvers.chain import CERTIFIED_INACCURATE, status_of
from delaysyn.status import SolverStatus, Status

ROW_KEYS = ["name", "status", "verdict", "margin", "gap", "iterations", "solve_time", "message"]
POINT = {"x": np.ones(1)}


@dataclass
class FakeProgram:
    """A program whose certificate holds when ``ok(values, margin)`` says so."""

    has_objective: bool = True
    ok: Any = True
    tolerance: float = 0.0  # the rounding tolerance of its one condition

    def affine(self) -> Any:  # pragma: no cover - the fake backends do not build
        raise AssertionError

    def cvxpy(self) -> Any:  # pragma: no cover
        raise AssertionError

    def certify(self, values: dict[str, Any]) -> Any:
        ok = self.ok(values) if callable(self.ok) else self.ok
        margin = 1.0 if ok else self.tolerance / 2  # failing: below its tolerance
        return SimpleNamespace(ok=ok, margins={"x": margin}, tolerances={"x": self.tolerance})


@dataclass
class FakeBackend:
    """Answers with the scripted outcomes (or raises the scripted exceptions) in turn."""

    name: str
    script: list[Any]
    proves_gap: bool = False
    STATUS_MAP = {s.value: s for s in SolverStatus}
    margins: list[float] = field(default_factory=list)

    def solve(
        self, program: Any, *, margin: float, time_limit: float | None, build_start: float | None
    ) -> Any:
        self.margins.append(margin)
        item = self.script.pop(0)
        if isinstance(item, BaseException):
            raise item
        status, values, gap = item
        return SolveOutcome(solver=self.name, status=status, values=dict(values), gap=gap)


def answer(status: SolverStatus, gap: float | None = 0.0) -> tuple[SolverStatus, dict, float | None]:
    with_point = status in (SolverStatus.OPTIMAL, SolverStatus.OPTIMAL_INACCURATE)
    return status, POINT if with_point else {}, gap


#: backend status -> (the chain's status without, with a time limit)
EXPECTED = {
    SolverStatus.OPTIMAL: (Status.CERTIFIED, Status.CERTIFIED),
    SolverStatus.OPTIMAL_INACCURATE: (Status.CERTIFIED, Status.CERTIFIED),
    SolverStatus.INFEASIBLE: (Status.INFEASIBLE, Status.INFEASIBLE),
    SolverStatus.INFEASIBLE_INACCURATE: (Status.SOLVER_ERROR, Status.SOLVER_ERROR),
    SolverStatus.INFEASIBLE_UNVERIFIED: (Status.SOLVER_ERROR, Status.SOLVER_ERROR),
    SolverStatus.UNBOUNDED: (Status.SOLVER_ERROR, Status.SOLVER_ERROR),
    SolverStatus.USER_LIMIT: (Status.SOLVER_ERROR, Status.TIMEOUT),
    SolverStatus.SOLVER_ERROR: (Status.SOLVER_ERROR, Status.SOLVER_ERROR),
}


def test_every_solver_status_has_an_expectation() -> None:
    assert set(EXPECTED) == set(SolverStatus)


@pytest.mark.parametrize("limited", [False, True], ids=["no time limit", "time limit"])
@pytest.mark.parametrize("said", list(SolverStatus), ids=[s.value for s in SolverStatus])
def test_every_backend_status_through_the_chain(said: SolverStatus, limited: bool) -> None:
    first = FakeBackend("FAST", [answer(said)])
    second = FakeBackend("ROBUST", [answer(SolverStatus.OPTIMAL)])
    policy = Policy(time_limit=60.0 if limited else None)
    res = solve_chain(FakeProgram(), [first, second], margin=1e-7, policy=policy)
    expected = EXPECTED[said][limited]
    assert [list(row) for row in res.tried][0] == ROW_KEYS
    assert res.tried[0]["name"] == "FAST" and res.tried[0]["status"] == said
    assert res.tried[0]["verdict"] == expected
    assert status_of(SolveOutcome("FAST", said, values=dict(POINT) if expected == Status.CERTIFIED else {}),
                     SimpleNamespace(ok=True) if expected == Status.CERTIFIED else None,
                     policy.time_limit) == expected  # fmt: skip
    if expected in (Status.CERTIFIED, Status.INFEASIBLE, Status.TIMEOUT):  # accepted or final
        assert res.status == expected and len(res.tried) == 1 and not res.fallback_used
    else:  # the next backend runs and certifies
        assert res.status == Status.CERTIFIED and res.outcome.solver == "ROBUST" and res.fallback_used
        assert [row["name"] for row in res.tried] == ["FAST", "ROBUST"]


@pytest.mark.parametrize(
    "error", [SolverFailure("no factorisation"), np.linalg.LinAlgError("singular"), FloatingPointError("nan")]
)
def test_a_solver_fault_is_a_solver_error_and_the_chain_goes_on(error: Exception) -> None:
    first = FakeBackend("FAST", [error])
    second = FakeBackend("ROBUST", [answer(SolverStatus.OPTIMAL)])
    res = solve_chain(FakeProgram(), [first, second], margin=1e-7)
    assert [(row["name"], row["status"], row["verdict"]) for row in res.tried] == [
        ("FAST", SolverStatus.SOLVER_ERROR, Status.SOLVER_ERROR),
        ("ROBUST", SolverStatus.OPTIMAL, Status.CERTIFIED),
    ]
    only = solve_chain(FakeProgram(), [FakeBackend("FAST", [error])], margin=1e-7)
    assert only.status == Status.SOLVER_ERROR and only.outcome.message == str(error)


def test_a_bug_in_a_backend_is_not_a_solver_error() -> None:
    with pytest.raises(ZeroDivisionError):
        solve_chain(FakeProgram(), [FakeBackend("FAST", [ZeroDivisionError()])], margin=1e-7)


def test_an_unverified_point_is_solved_again_with_a_larger_margin() -> None:
    program = FakeProgram(ok=lambda v: v["x"][0] > 1)  # only the second answer certifies
    fast = FakeBackend(
        "FAST", [answer(SolverStatus.OPTIMAL), (SolverStatus.OPTIMAL, {"x": np.full(1, 2.0)}, 0.0)]
    )
    res = solve_chain(program, [fast], margin=1e-7, policy=ANALYSIS)
    assert fast.margins == [1e-7, pytest.approx(1e-5)]
    assert [row["verdict"] for row in res.tried] == [Status.UNVERIFIED, Status.CERTIFIED]
    assert res.status == Status.CERTIFIED and res.margin == pytest.approx(1e-5)
    # the step policy and a time limit do not retry
    for policy in (STEP, Policy(time_limit=60.0)):
        fast = FakeBackend("FAST", [answer(SolverStatus.OPTIMAL)])
        res = solve_chain(FakeProgram(ok=False), [fast], margin=1e-7, policy=policy)
        assert res.status == Status.UNVERIFIED and fast.margins == [1e-7]


def test_the_retry_margin_exceeds_the_tolerance_of_the_failed_condition() -> None:
    # an LMI with entries of 1e8 (gamma = 1e4) has a rounding tolerance of ~1e-5: a retry at
    # 100 x 1e-7 would sit at its margin, below that tolerance, and fail again
    program = FakeProgram(ok=lambda v: v["x"][0] > 1, tolerance=3e-5)
    fast = FakeBackend(
        "FAST", [answer(SolverStatus.OPTIMAL), (SolverStatus.OPTIMAL, {"x": np.full(1, 2.0)}, 0.0)]
    )
    res = solve_chain(program, [fast], margin=1e-7, policy=ANALYSIS)
    assert fast.margins == [1e-7, pytest.approx(6e-5)]  # 2 x the tolerance, not 1e-5
    assert res.status == Status.CERTIFIED and res.margin == pytest.approx(6e-5)
    # a tolerance no margin can mend (a garbage point) leaves the plain factor
    fast = FakeBackend("FAST", [answer(SolverStatus.OPTIMAL)] * 2)
    solve_chain(FakeProgram(ok=False, tolerance=1e280), [fast], margin=1e-7, policy=ANALYSIS)
    assert fast.margins == [1e-7, pytest.approx(1e-5)]


def test_the_gap_of_a_backend_that_proves_one_decides_acceptance() -> None:
    def chain(gap: float, policy: Policy, robust: Any) -> Any:
        fast = FakeBackend("IPM", [answer(SolverStatus.OPTIMAL, gap)], proves_gap=True)
        return solve_chain(FakeProgram(), [fast, FakeBackend("ROBUST", [robust])], margin=1e-7, policy=policy)

    # on gamma = sqrt(mu): a gap of 1.9e-5 on mu is 0.95e-5 on gamma, below ACCEPT_GAP = 1e-5
    assert chain(1.9e-5, ANALYSIS, answer(SolverStatus.OPTIMAL)).outcome.solver == "IPM"
    assert chain(2.1e-5, ANALYSIS, answer(SolverStatus.OPTIMAL)).outcome.solver == "ROBUST"
    assert chain(0.9e-4, STEP, answer(SolverStatus.OPTIMAL)).outcome.solver == "IPM"  # on the objective
    res = chain(1e-3, ANALYSIS, answer(SolverStatus.SOLVER_ERROR))
    assert [row["verdict"] for row in res.tried] == [CERTIFIED_INACCURATE, Status.SOLVER_ERROR]
    assert res.status == Status.CERTIFIED and res.outcome.solver == "IPM" and not res.accurate  # kept
    res = chain(1e-3, STEP, answer(SolverStatus.SOLVER_ERROR))
    assert res.status == Status.SOLVER_ERROR and res.outcome.solver == "ROBUST"  # steps keep nothing
    # a feasibility problem has no gap to prove
    fast = FakeBackend("IPM", [answer(SolverStatus.OPTIMAL, None)], proves_gap=True)
    res = solve_chain(FakeProgram(has_objective=False), [fast], margin=1e-7)
    assert res.accepted


def test_no_time_left_is_a_timeout_without_a_solve() -> None:
    fast = FakeBackend("FAST", [answer(SolverStatus.OPTIMAL)])
    res = solve_chain(FakeProgram(), [fast], margin=1e-7, policy=Policy(time_limit=-1.0))
    assert res.status == Status.TIMEOUT and res.tried == () and fast.margins == []
    assert res.outcome.status == SolverStatus.USER_LIMIT and res.solve_time is None


def test_an_unverified_point_is_reported_rather_than_a_later_refusal() -> None:
    first = FakeBackend("FAST", [answer(SolverStatus.OPTIMAL)] * 2)  # its point fails the certificate
    refusing = FakeBackend("LICENSED", [answer(SolverStatus.SOLVER_ERROR)])
    res = solve_chain(FakeProgram(ok=False), [first, refusing], margin=1e-7)
    assert [(row["name"], row["verdict"]) for row in res.tried] == [
        ("FAST", "unverified"), ("FAST", "unverified"), ("LICENSED", "solver_error")
    ]
    assert res.status == Status.UNVERIFIED and res.outcome.solver == "FAST"
