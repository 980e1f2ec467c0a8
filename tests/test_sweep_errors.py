"""A bug in a worker is an ``error`` row with its message, never a ``solver_error``."""

from __future__ import annotations

from pathlib import Path

import pytest

import delaysyn
from delaysyn import sweeps as sw
from delaysyn.status import Status

R1_ZERO = Path(__file__).resolve().parents[1] / "problems" / "r1_zero.yaml"


def _tasks(intervals: list[tuple[float, float]]) -> list[sw.Task]:
    pb = delaysyn.load_problem(R1_ZERO)
    return sw.make_tasks(str(R1_ZERO), R1_ZERO.read_text(), pb.name, intervals, "analyse", {})


def test_an_exception_in_the_solve_is_an_error_row(monkeypatch: pytest.MonkeyPatch) -> None:
    import delaysyn.analysis

    def broken(*args: object, **kwargs: object) -> None:
        raise KeyError("lmi_sizes")

    monkeypatch.setattr(delaysyn.analysis, "analyse", broken)
    (rec,) = sw.SweepSession(sw.InProcess()).run(_tasks([(0, 0.3)]))
    assert rec["status"] == Status.ERROR == "error"
    assert rec["message"] == "KeyError: 'lmi_sizes'" and rec["gamma"] is None


def test_a_raising_runner_is_an_error_row() -> None:
    def runner(task: sw.Task, reuse: object) -> dict:
        raise ZeroDivisionError("division by zero")

    (rec,) = sw.SweepSession(sw.InProcess(runner)).run(_tasks([(0, 0.3)]))
    assert (rec["status"], rec["message"]) == ("error", "ZeroDivisionError: division by zero")


def test_a_row_not_yet_computed_is_not_a_solver_error() -> None:
    (task,) = _tasks([(0, 0.3)])
    assert sw.base_record(task)["status"] == "error"
    assert sw.SweepRow.for_task(task, Status.CERTIFIED).status is Status.CERTIFIED
