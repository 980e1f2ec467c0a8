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
    res = delaysyn.analysis.analyse(pb)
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


def test_a_failed_proof_is_not_called_a_solver_that_did_not_decide() -> None:
    """Unverified by the proof (the floating-point test passed): the margin, not another solver."""
    import dataclasses

    from delaysyn.diagnosis import diagnose_result
    from delaysyn.rerun import Rerun
    from delaysyn.status import Status

    pb = delaysyn.load_problem(ROOT / "problems" / "gu_constant_kernel.yaml")
    res = delaysyn.analysis.analyse(pb)
    why = "not proven in ball arithmetic: the kernels the LMIs leave out are not covered"
    res = dataclasses.replace(res, status=Status.UNVERIFIED, gamma=None, unproven=why)
    d = diagnose_result(pb, res, run=Rerun("gu.yaml"))
    assert d.kind == SOLVER
    assert "did not decide" not in d.message and "CLARABEL" not in d.message
    assert "floating-point certificate holds" in d.message and "--margin" in d.next
    plain = diagnose_result(pb, dataclasses.replace(res, unproven="(35) has a negative eigenvalue"),
                            run=Rerun("gu.yaml"))  # fmt: skip
    assert "did not decide" in plain.message


# --- the diagnosis in results and on the command line, the automatic refinement ---

NEWCOMER_YAML = """\
name: newcomer
delay: {r1: 0.2, r2: 0.6}
system:
  A1: [[0, 1], [1, -0.5]]
  B2: [[0], ["exp(tau)"]]
  C1: [[1, 0]]
  D1: [[0], [1]]
"""


def _cli(*args: str):
    from click.testing import CliRunner

    from delaysyn.cli import main

    return CliRunner().invoke(main, list(args), env={"COLUMNS": "400"})


def test_the_cli_certifies_gu_at_r_1_with_no_flag(tmp_path: Path) -> None:
    out = tmp_path / "gu.json"
    res = _cli("analyse", str(ROOT / "problems" / "gu_constant_kernel.yaml"), "--r1", "1", "--r2", "1",
               "-o", str(out))  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "certified" in res.output
    assert "raised the basis degree" in res.output  # the line saying so
    data = __import__("json").loads(out.read_text())
    assert data["status"] == "certified"
    assert data["basis"]["degree"] == 1
    assert [s["degree"] for s in data["refinement"]["steps"]] == [0, 1]
    assert "automatic" in data["refinement"]["stop"]


def test_the_open_loop_unstable_plant_gets_the_unstable_delay_diagnosis(tmp_path: Path) -> None:
    plant = tmp_path / "plant.yaml"
    plant.write_text(NEWCOMER_YAML)
    out = tmp_path / "plant.json"
    res = _cli("analyse", str(plant), "-o", str(out))
    assert res.exit_code == 1, res.output
    assert "unstable at every constant delay in [0.2, 0.6]" in res.output
    assert f"delaysyn synthesise {plant}" in res.output
    data = __import__("json").loads(out.read_text())
    assert data["diagnosis"]["kind"] == UNSTABLE_DELAY
    assert data["diagnosis"]["next"] == f"delaysyn synthesise {plant}"
    assert "refinement" not in data  # no basis can help: nothing was refined


@pytest.mark.parametrize("flags", [["--refine", "off"], ["--degree", "0"]])
def test_refine_off_and_an_explicit_degree_keep_the_basis(flags: list[str], tmp_path: Path) -> None:
    out = tmp_path / "gu.json"
    res = _cli("analyse", str(ROOT / "problems" / "gu_constant_kernel.yaml"), *flags, "-o", str(out))
    assert res.exit_code == 1, res.output
    data = __import__("json").loads(out.read_text())
    assert data["status"] == "infeasible" and data["basis"]["degree"] == 0
    assert "refinement" not in data
    assert data["diagnosis"]["kind"] == BASIS
    assert "--degree 1" in data["diagnosis"]["next"]
    assert "--degree 1" in res.output


def test_refine_alone_means_on() -> None:
    res = _cli("analyse", str(ROOT / "problems" / "pietools_constant_kernel.yaml"), "--refine")
    assert res.exit_code == 0, res.output
    assert "improved by" in res.output  # refine(): on until gamma stops improving


def test_the_raw_theorem1_keeps_the_papers_basis() -> None:
    res = delaysyn.analysis.analyse(delaysyn.load_problem(ROOT / "problems" / "gu_constant_kernel.yaml"))
    assert res.status == "infeasible" and res.refinement is None and res.diagnosis is None


def test_the_library_analyse_refines_and_diagnoses_as_the_cli() -> None:
    gu = delaysyn.load_problem(ROOT / "problems" / "gu_constant_kernel.yaml")
    res = delaysyn.analyse(gu)  # as `delaysyn analyse` with no flag: --refine auto
    assert res.status == "certified" and res.basis["degree"] == 1
    assert [s["degree"] for s in res.refinement] == [0, 1] and "automatic" in res.refinement_stop
    off = delaysyn.analyse(gu, refine="off")
    assert off.status == "infeasible" and off.refinement is None
    assert off.diagnosis.kind == BASIS and "--degree 1" in off.diagnosis.next
    kept = delaysyn.analyse(gu, degree=0)  # an explicit degree keeps the basis, as --degree
    assert kept.basis["degree"] == 0 and kept.refinement is None and kept.diagnosis.kind == BASIS
    unstable = delaysyn.analyse(_newcomer_plant())
    assert unstable.diagnosis.kind == UNSTABLE_DELAY and unstable.refinement is None


def test_auto_refine_stops_at_the_max_degree_and_names_a_larger_one() -> None:
    from delaysyn.refine import auto_refine, with_degree

    pb = with_degree(delaysyn.load_problem(ROOT / "problems" / "gkc_piecewise_r1_5.yaml"), 0)
    res = auto_refine(pb, max_degree=2, file="gkc.yaml")
    assert res.status == "infeasible"
    assert [s["degree"] for s in res.refinement] == [0, 1, 2]
    assert "max degree 2" in res.refinement_stop
    assert res.diagnosis.kind == BASIS
    assert "--degree 3" in res.diagnosis.next
    assert "gkc.yaml" in res.diagnosis.next
    assert res.to_dict()["diagnosis"]["kind"] == BASIS


def test_auto_refine_respects_its_time_budget() -> None:
    from delaysyn.refine import auto_refine, with_degree

    pb = with_degree(delaysyn.load_problem(ROOT / "problems" / "gkc_piecewise_r1_5.yaml"), 0)
    res = auto_refine(pb, budget=0.0, file="gkc.yaml")
    assert [s["degree"] for s in res.refinement] == [0]
    assert "budget" in res.refinement_stop
    assert "--refine-budget" in res.diagnosis.message
    assert "--refine-budget" not in res.diagnosis.next  # next is a command only


def test_auto_refine_certifies_the_shipped_gkc_family_from_the_papers_basis() -> None:
    from delaysyn.refine import auto_refine, with_degree

    pb = with_degree(delaysyn.load_problem(ROOT / "problems" / "gkc_piecewise_r1_5.yaml"), 0)
    res = auto_refine(pb)
    assert res.certified and res.diagnosis is None
    assert res.refinement[-1]["status"] == "certified"


def test_a_failed_theorem2_tries_the_alpha_grid_and_reports_every_alpha(tmp_path: Path) -> None:
    from delaysyn.synthesis import ALPHA_GRID

    plant = tmp_path / "plant.yaml"
    plant.write_text(NEWCOMER_YAML)
    out = tmp_path / "k.json"
    # alpha_{3hat} = -1 is refused by Theorem 2: the grid is tried by itself
    res = _cli("synthesise", str(plant), "--method", "algorithm1", "--alpha3", "-1", "--iterations", "0",
               "-o", str(out))  # fmt: skip
    assert res.exit_code == 0, res.output
    data = __import__("json").loads(out.read_text())
    tried = [e["alpha3"] for e in data["theorem2"]["tried"]]
    assert tried[0] == -1 and set(tried[1:]) == set(ALPHA_GRID)
    assert data["theorem2"]["grid"] == "tried because the given alpha failed"
    for a in ALPHA_GRID:
        assert f"alpha3 = {a:g}:" in res.output
    assert "alpha3 = -1: unverified" in res.output


def test_no_alpha_search_keeps_the_given_alpha(tmp_path: Path) -> None:
    plant = tmp_path / "plant.yaml"
    plant.write_text(NEWCOMER_YAML)
    res = _cli("synthesise", str(plant), "--method", "algorithm1", "--alpha3", "-1", "--iterations", "0",
               "--no-alpha-search")  # fmt: skip
    assert res.exit_code == 1, res.output
    assert "alpha3 = -1: unverified" in res.output
    assert "--alpha-search" in res.output  # the hint


def test_a_synthesis_whose_proof_failed_suggests_the_margin() -> None:
    """The synthesis' best start, unverified by its proof: a margin, not another solver, in both words."""
    import dataclasses
    from types import SimpleNamespace

    from delaysyn.status import UNPROVEN, Status
    from delaysyn.synthesis_stages import _best_diagnosis

    pb = delaysyn.load_problem(ROOT / "problems" / "gu_constant_kernel.yaml")
    why = f"{UNPROVEN}: the kernels the LMIs leave out are not covered"
    res = delaysyn.analysis.analyse(pb)
    an = dataclasses.replace(res, status=Status.UNVERIFIED, gamma=None, unproven=why)
    ctx = SimpleNamespace(file="gu.yaml", problem=pb, r1=pb.r1, r2=pb.r2, degree=0, margin=1e-7,
                          max_gain=None)  # fmt: skip
    diag, _, said = _best_diagnosis(ctx, [("lqr", an)])
    assert "floating-point certificate holds" in diag.message and "CLARABEL" not in said
    assert diag.next == "delaysyn synthesise gu.yaml --margin 1e-06"
