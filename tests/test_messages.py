"""Messages survive the terminal: bracketed text is printed as written, and no phrase repeats.

rich reads ``[word ...]`` as markup; every text that comes from a file, a result or a
message must be printed as it is.  Each command's printing is exercised with a problem
whose name is bracketed, and with the messages that carry brackets themselves.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from delaysyn.cli import main

ROOT = Path(__file__).resolve().parents[1]
NAME = "plant [x] [red]y[/red] [/]"

PLANT = f"""\
name: "{NAME}"
delay: {{r1: 0.2, r2: 0.6}}
system:
  A1: [[0, 1], [1, -0.5]]
  B2: [[0], ["exp(tau)"]]
  C1: [[1, 0]]
  D1: [[0], [1]]
"""

STABLE = f"""\
name: "{NAME}"
delay: {{r1: 0.5, r2: 1.0}}
system:
  A1: [[-2, 0], [0, -1]]
  A2: [[0.1, 0], [0, 0.1]]
  D1: [[1], [0]]
  C1: [[1, 0]]
"""


def _run(*args: str) -> str:
    res = CliRunner().invoke(main, list(args), env={"COLUMNS": "400"})
    assert res.exit_code in (0, 1), res.output
    return res.output


@pytest.fixture()
def plant(tmp_path: Path) -> Path:
    p = tmp_path / "plant.yaml"
    p.write_text(PLANT)
    return p


@pytest.fixture()
def stable(tmp_path: Path) -> Path:
    p = tmp_path / "stable.yaml"
    p.write_text(STABLE)
    return p


def test_analyse_prints_a_bracketed_name_and_the_diagnosis(plant: Path) -> None:
    out = _run("analyse", str(plant))
    assert f"{NAME}: Theorem 1" in out
    assert "unstable at every constant delay in [0.2, 0.6]" in out


def test_analyse_prints_messages_with_brackets(monkeypatch, capsys, stable: Path) -> None:
    import dataclasses

    import delaysyn
    from delaysyn.commands.analyse import _print_analysis
    from delaysyn.diagnosis import Diagnosis

    monkeypatch.setenv("COLUMNS", "400")
    res = delaysyn.analysis.analyse(delaysyn.load_problem(stable))
    solver = dataclasses.replace(res.solver, message="[b]said[/b]", hint="try [--margin 1e-6]")
    diag = Diagnosis("basis", "the basis [f] is poor", "delaysyn analyse [my].yaml --degree 1")
    _print_analysis(dataclasses.replace(res, solver=solver, diagnosis=diag,
                                        refinement=[], refinement_stop="stop [here]"))  # fmt: skip
    out = capsys.readouterr().out
    for text in ("[b]said[/b]", "try [--margin 1e-6]", "the basis [f] is poor",
                 "delaysyn analyse [my].yaml --degree 1", NAME):  # fmt: skip
        assert text in out


def test_verify_prints_the_unstable_interval_note_once(plant: Path) -> None:
    out = _run("verify", str(plant))
    assert "no stability interval contains [r1, r2]" in out
    assert out.count("no stability interval contains") == 1
    assert f"{NAME}: constant delays" in out


def test_verify_names_each_end_of_the_interval(stable: Path) -> None:
    out = _run("verify", str(stable), "--points", "3")
    assert "crossing located; crossing located" not in out
    assert f"{NAME}: constant delays" in out


def test_simulate_prints_outside_the_bounds(stable: Path) -> None:
    out = _run("simulate", str(stable), "--delay", "5", "--t-end", "0.05", "--h", "0.01")
    assert "(outside [r1, r2])" in out
    assert f"{NAME}: simulation" in out


def test_synthesise_prints_a_bracketed_name(plant: Path) -> None:
    out = _run("synthesise", str(plant), "--method", "algorithm1", "--iterations", "0")
    assert f"{NAME}: synthesis" in out


def test_bound_and_decompose_print_a_bracketed_name(stable: Path) -> None:
    out = _run("bound", str(stable), "--budget", "1", "--iterations", "1", "--horizon", "1")
    assert f"{NAME}: worst-case L2 gain" in out
    assert f"{NAME}: delay [0.5, 1]" in _run("decompose", str(stable))


def test_an_unverified_result_prints_why_it_is_not_certified(monkeypatch, capsys, stable: Path) -> None:
    """The status row says what failed: the proof's step, or the floating-point test's (``unproven``)."""
    import dataclasses

    import delaysyn
    from delaysyn.commands.analyse import _print_analysis
    from delaysyn.status import Status

    monkeypatch.setenv("COLUMNS", "400")
    res = delaysyn.analysis.analyse(delaysyn.load_problem(stable))
    why = "not proven in ball arithmetic: the kernels the LMIs leave out are not covered"
    _print_analysis(dataclasses.replace(res, status=Status.UNVERIFIED, gamma=None, unproven=why))
    out = capsys.readouterr().out
    assert f"unverified: {why}" in out
    assert "violates an LMI" not in out
    _print_analysis(dataclasses.replace(res, status=Status.UNVERIFIED, gamma=None, unproven=""))
    assert "unverified: the solver's answer violates an LMI when re-checked" in capsys.readouterr().out
