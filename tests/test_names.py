"""One name for one thing across the commands; the old spellings still work, unlisted."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from delaysyn.cli import main

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"


def _run(*args: str):
    return CliRunner().invoke(main, list(args), env={"COLUMNS": "400"})


def _help(command: str) -> str:
    return _run(command, "--help").output


@pytest.mark.parametrize("flag", ["--collocation-degree", "--degree"])
def test_verify_collocation_degree_and_its_old_spelling(flag: str, tmp_path: Path) -> None:
    out = tmp_path / "v.json"
    res = _run("verify", str(PROBLEMS / "constant_delay.yaml"), flag, "8", "--points", "2",
               "--no-interval", "-o", str(out))  # fmt: skip
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())["settings"]["degree"] == 8


def test_verify_help_lists_the_new_name_only() -> None:
    text = _help("verify")
    assert "--collocation-degree" in text
    assert "--degree " not in text.replace("--collocation-degree", "")


def test_the_old_collocation_degree_is_still_checked() -> None:
    res = _run("verify", str(PROBLEMS / "constant_delay.yaml"), "--degree", "1")
    assert res.exit_code == 2
    assert "an integer from 2 to 1000" in res.output


def test_synthesise_has_no_conservatism(tmp_path: Path) -> None:
    assert "--no-conservatism" in _help("synthesise")
    out = tmp_path / "k.json"
    res = _run("synthesise", str(PROBLEMS / "constant_delay.yaml"), "--method", "algorithm1",
               "--iterations", "0", "--no-conservatism", "-o", str(out))  # fmt: skip
    assert res.exit_code in (0, 1), res.output
    assert json.loads(out.read_text())["final"].get("conservatism") is None


def test_analyse_refine_help_names_the_modes() -> None:
    text = _help("analyse")
    assert "--refine" in text and "auto" in text and "--refine-budget" in text


def test_simulate_help_uses_the_files_names() -> None:
    text = " ".join(_help("simulate").split())
    assert "A0" not in text and "Ak" not in text
    assert "A1 x" in text and "A2(tau)" in text


def test_problem_format_describes_the_legendre_degree() -> None:
    text = (ROOT / "docs" / "problem-format.md").read_text()
    assert "add the polynomials `tau, ..., tau^degree`" not in text
    assert "Legendre" in text


@pytest.mark.parametrize("flag", ["--gamma-max", "--max-gamma"])
def test_analyse_gamma_max_like_sweep_and_its_old_spelling(flag: str) -> None:
    res = _run("analyse", str(PROBLEMS / "constant_delay.yaml"), flag, "0.01")
    assert res.exit_code == 1, res.output
    assert "certified" in res.output


def test_analyse_and_sweep_list_the_same_gamma_bound() -> None:
    assert "--gamma-max" in _help("analyse") and "--gamma-max" in _help("sweep")
    assert "--max-gamma" not in _help("analyse")
