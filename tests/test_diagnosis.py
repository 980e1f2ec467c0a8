"""Diagnoses of a non-certified analysis: unstable constant delay, poor basis, solver failure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import delaysyn
from delaysyn.diagnosis import BASIS, SOLVER, UNSTABLE_DELAY, diagnose

ROOT = Path(__file__).resolve().parents[1]


def _newcomer_plant() -> delaysyn.Problem:
    """Open-loop unstable, actuated only through the distributed kernel B2."""
    return delaysyn.Problem.from_matrices(
        "newcomer",
        A1=np.array([[0.0, 1.0], [1.0, -0.5]]),
        B2=[[0], ["exp(tau)"]],
        C1=np.array([[1.0, 0.0]]),
        D1=np.array([[0.0], [1.0]]),
        r1=0.2,
        r2=0.6,
    )


def test_an_open_loop_unstable_plant_is_unstable_at_every_constant_delay() -> None:
    pb = _newcomer_plant()
    d = diagnose(pb, "infeasible", 0.2, 0.6, file="plant.yaml")
    assert d.kind == UNSTABLE_DELAY
    assert "unstable at every constant delay" in d.message
    assert "no certificate can exist" in d.message
    assert d.next == "delaysyn synthesise plant.yaml"
    # K = 0: the rightmost root is that of A1 (the kernel acts through B2 only): 0.78
    assert max(a for _, a in d.abscissae) == pytest.approx((-0.5 + np.sqrt(0.25 + 4)) / 2, abs=1e-6)


def test_gu_at_r_1_is_stable_so_the_basis_is_too_poor() -> None:
    pb = delaysyn.load_problem(ROOT / "problems" / "gu_constant_kernel.yaml")
    res = delaysyn.analyse(pb)
    assert res.status == "infeasible"
    d = diagnose(pb, res.status, 1.0, 1.0, file="gu.yaml")
    assert d.kind == BASIS
    assert "--degree 1" in d.next
    assert all(a < 0 for _, a in d.abscissae)


def test_an_interval_reaching_an_unstable_delay_names_it() -> None:
    pb = delaysyn.load_problem(ROOT / "problems" / "gu_constant_kernel.yaml")
    d = diagnose(pb, "infeasible", 1.5, 2.5)  # stable exactly for r in (0.2, 2.0412847)
    assert d.kind == UNSTABLE_DELAY
    assert "unstable at a constant delay" in d.message
    assert "at r = 2.5" in d.message
    assert d.next == ""  # no input to feed back
    assert "no input" in d.message


@pytest.mark.parametrize("status", ["solver_error", "unverified", "timeout"])
def test_a_solver_failure_is_not_blamed_on_the_system(status: str) -> None:
    pb = delaysyn.load_problem(ROOT / "problems" / "gu_constant_kernel.yaml")
    d = diagnose(pb, status, 1.0, 1.0)
    assert d.kind == SOLVER
    assert d.abscissae == ()
