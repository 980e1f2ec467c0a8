"""Every numeric option and synthesis value is checked: exit 2, one line naming it, no traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from delaysyn.checks import COUNT, NON_NEGATIVE, POSITIVE, Bound, check_number, check_synthesis
from delaysyn.cli import main
from delaysyn.errors import DelaysynError

ROOT = Path(__file__).resolve().parents[1]
EX42 = str(ROOT / "problems" / "example_4_2.yaml")

# (command, option, bad value, what the message says)
BAD = [
    ("analyse", "--r1", "-1", "a finite number >= 0"),
    ("analyse", "--r1", "nan", "a finite number >= 0"),
    ("analyse", "--r2", "0", "a positive finite number"),
    ("analyse", "--r2", "inf", "a positive finite number"),
    ("analyse", "--gamma", "-1", "a positive finite number"),
    ("analyse", "--gamma", "0", "a positive finite number"),
    ("analyse", "--gamma", "nan", "a positive finite number"),
    ("analyse", "--gamma", "inf", "a positive finite number"),
    ("analyse", "--margin", "0", "a positive finite number"),
    ("analyse", "--margin", "-1e-7", "a positive finite number"),
    ("analyse", "--margin", "nan", "a positive finite number"),
    ("analyse", "--max-gamma", "-1", "a finite number >= 0"),
    ("analyse", "--max-gamma", "nan", "a finite number >= 0"),
    ("analyse", "--time-limit", "0", "a positive finite number"),
    ("analyse", "--time-limit", "-5", "a positive finite number"),
    ("analyse", "--time-limit", "nan", "a positive finite number"),
    ("analyse", "--time-limit", "inf", "a positive finite number"),
    ("analyse", "--degree", "-1", "an integer from 0 to 20"),
    ("analyse", "--degree", "21", "an integer from 0 to 20"),
    ("analyse", "--degree", "1.5", "an integer from 0 to 20"),
    ("analyse", "--max-degree", "nan", "an integer from 0 to 20"),
    ("decompose", "--r1", "nan", "a finite number >= 0"),
    ("decompose", "--r2", "-1", "a positive finite number"),
    ("simulate", "--t-end", "0", "a positive finite number"),
    ("simulate", "--t-end", "nan", "a positive finite number"),
    ("simulate", "--h", "-1e-3", "a positive finite number"),
    ("simulate", "--h", "inf", "a positive finite number"),
    ("simulate", "--every", "0", "an integer >= 1"),
    ("sweep", "--width", "-0.1", "a finite number >= 0"),
    ("sweep", "--width", "nan", "a finite number >= 0"),
    ("sweep", "--tol", "0", "a finite number from 1e-09 to 10000"),
    ("sweep", "--step", "-1", "a finite number from 1e-09 to 10000"),
    ("sweep", "--start", "nan", "a finite number from 0 to 10000"),
    ("sweep", "--limit", "0", "a finite number from 1e-09 to 10000"),
    ("sweep", "--gamma-max", "nan", "a finite number >= 0"),
    ("sweep", "--batch", "0", "an integer >= 1"),
    ("sweep", "--workers", "-1", "an integer >= 0"),
    ("sweep", "--margin", "inf", "a positive finite number"),
    ("sweep", "--gamma", "-1", "a positive finite number"),
    ("sweep", "--time-limit", "nan", "a positive finite number"),
    ("synthesise", "--r1", "-1", "a finite number >= 0"),
    ("synthesise", "--r2", "nan", "a positive finite number"),
    ("synthesise", "--iterations", "-1", "an integer >= 0"),
    ("synthesise", "--iterations", "2.5", "an integer >= 0"),
    ("synthesise", "--alpha3", "nan", "a finite number"),
    ("synthesise", "--alpha3", "inf", "a finite number"),
    ("synthesise", "--rho1", "-1", "a finite number >= 0"),
    ("synthesise", "--rho2", "nan", "a finite number >= 0"),
    ("synthesise", "--epsilon", "0", "a positive finite number"),
    ("synthesise", "--margin", "nan", "a positive finite number"),
    ("verify", "--gamma", "-1", "a finite number >= 0"),
    ("verify", "--gamma", "nan", "a finite number >= 0"),
    ("verify", "--r1", "inf", "a finite number >= 0"),
    ("verify", "--r2", "0", "a positive finite number"),
    ("verify", "--points", "0", "an integer from 1 to 100000"),
    ("verify", "--degree", "1", "an integer from 2 to 1000"),
]


@pytest.mark.parametrize("command, option, value, what", BAD, ids=[f"{c} {o} {v}" for c, o, v, _ in BAD])
def test_a_bad_number_is_one_line_exit_2(command: str, option: str, value: str, what: str) -> None:
    res = CliRunner().invoke(main, [command, EX42, f"{option}={value}"])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert res.stderr == f"error: {option}: must be {what} (got {value})\n"


def test_the_example_with_a_negative_gamma_is_rejected() -> None:
    res = CliRunner().invoke(main, ["analyse", EX42, "--gain", "[[0.6505, -2.6021]]", "--gamma", "-1"])
    assert res.exit_code == 2
    assert res.stderr == "error: --gamma: must be a positive finite number (got -1)\n"


def test_a_good_number_passes() -> None:
    res = CliRunner().invoke(main, ["decompose", EX42, "--r1", "0.5", "--r2", "1e0"])
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize(
    "value, bound, expected",
    [
        ("0.5", POSITIVE, 0.5),
        (0, NON_NEGATIVE, 0.0),
        ("3", COUNT, 3),
        (4.0, COUNT, 4),
        (" 1e-2 ", POSITIVE, 0.01),
    ],
)
def test_check_number_converts(value, bound: Bound, expected) -> None:
    out = check_number(value, bound, "x")
    assert out == expected and type(out) is type(expected)


@pytest.mark.parametrize("value", [None, True, "abc", [1], float("nan"), "-inf", "1e400"])
def test_check_number_rejects(value) -> None:
    with pytest.raises(DelaysynError, match=r"^x: must be a positive finite number \(got "):
        check_number(value, POSITIVE, "x")


SYNTHESIS_BAD = [
    ("rho1: -1", "synthesis.rho1: must be a finite number >= 0 (got -1)"),
    ("rho2: .nan", "synthesis.rho2: must be a finite number >= 0 (got nan)"),
    ("epsilon: 0", "synthesis.epsilon: must be a positive finite number (got 0)"),
    ("iterations: -3", "synthesis.iterations: must be an integer >= 0 (got -3)"),
    ("iterations: 2.5", "synthesis.iterations: must be an integer >= 0 (got 2.5)"),
    ("gamma_tol: -1e-4", "synthesis.gamma_tol: must be a finite number >= 0 (got -1e-4)"),
    ("w_gamma: .inf", "synthesis.w_gamma: must be a finite number >= 0 (got inf)"),
    ("alpha: {3: .nan}", "synthesis.alpha.3: must be a finite number (got nan)"),
    ("alpha: {0: 0.5}", "synthesis.alpha: must be an integer >= 1 (got 0)"),
    ("alpha: 0.5", "synthesis.alpha: must be a mapping index: value, e.g. {3: 0.5} (got 0.5)"),
]


@pytest.mark.parametrize("line, message", SYNTHESIS_BAD, ids=[x for x, _ in SYNTHESIS_BAD])
def test_a_bad_synthesis_value_in_the_file_is_exit_2(tmp_path: Path, line: str, message: str) -> None:
    bad = tmp_path / "bad.yaml"
    text = Path(EX42).read_text().split("\nsynthesis:")[0]
    bad.write_text(text + f"\nsynthesis:\n  {line}\n")
    res = CliRunner().invoke(main, ["synthesise", str(bad)])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert res.stderr == f"error: {bad}: {message}\n"


def test_good_synthesis_values_are_converted() -> None:
    out = check_synthesis({"rho1": "1e-2", "iterations": 40, "alpha": {"3": 0.5}, "other": "kept"})
    assert out == {"rho1": 0.01, "iterations": 40, "alpha": {3: 0.5}, "other": "kept"}
