"""Bad input to ``delaysyn sweep`` is one line and exit 2 before any work."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from delaysyn import sweeps as sw
from delaysyn.cli import main
from delaysyn.errors import DelaysynError

ROOT = Path(__file__).resolve().parents[1]
R1_ZERO = ROOT / "problems" / "r1_zero.yaml"
CONSTANT = ROOT / "problems" / "constant_delay.yaml"


def _sweep(*args: str, workers: str | None = "0") -> tuple[int, str]:
    extra = ["--workers", workers] if workers is not None else []
    res = CliRunner().invoke(main, ["sweep", *args, *extra, "--no-conservatism"])
    assert "Traceback" not in res.output, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.output
    return res.exit_code, res.output


def _errors(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith("error:")]


def test_synthesise_on_a_problem_without_input_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    code, text = _sweep(str(R1_ZERO), "--mode", "synthesise", "-o", str(out))
    (line,) = _errors(text)
    assert code == 2 and "p = 0" in line and "r1_zero" in line, text
    assert not out.exists()
    section = tmp_path / "s.yaml"
    section.write_text(R1_ZERO.read_text() + "\nsweep: {mode: synthesise}\n")
    code, text = _sweep(str(section))
    assert code == 2 and "p = 0" in text and "sweep.mode" in text, text


def test_workers_are_capped_at_the_cores_unless_oversubscribed(tmp_path: Path) -> None:
    cores = sw.default_workers()
    assert sw.cap_workers(cores + 5, oversubscribe=False) == (cores, f"note: --workers {cores + 5} is more "
        f"than the {cores} cores here: using {cores} (--oversubscribe to keep {cores + 5})")  # fmt: skip
    assert sw.cap_workers(cores + 5, oversubscribe=True) == (cores + 5, None)
    assert sw.cap_workers(cores, oversubscribe=False) == (cores, None)
    assert sw.cap_workers(0, oversubscribe=False) == (0, None)
    out = tmp_path / "r.csv"
    code, text = _sweep(str(R1_ZERO), "-o", str(out), workers=str(cores + 5))
    assert code == 0 and f"using {cores}" in text, text
    assert json.loads((tmp_path / "r.csv.json").read_text())["workers"] == cores
    code, text = _sweep(
        str(R1_ZERO), "-o", str(out), "--overwrite", "--oversubscribe", workers=str(cores + 1)
    )
    assert code == 0 and "note:" not in text, text
    assert json.loads((tmp_path / "r.csv.json").read_text())["workers"] == cores + 1


@pytest.mark.parametrize(
    "option, value",
    [("--tol", "1e-300"), ("--tol", "1e300"), ("--start", "1e300"), ("--step", "1e300"),
     ("--step", "1e-300"), ("--limit", "1e300"), ("--limit", "1e-300")],
)  # fmt: skip
def test_absurd_search_values_are_refused_with_the_range(option: str, value: str) -> None:
    code, text = _sweep(str(R1_ZERO), "--max-r2", option, value)
    (line,) = _errors(text)
    assert code == 2 and option in line and "from" in line and " to " in line and value in line, text


def test_a_bad_input_error_of_the_solver_layer_stops_the_sweep(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import delaysyn.analysis

    def refuse(*args: object, **kwargs: object) -> None:
        raise DelaysynError("unknown solver 'FOO' (one of AUTO, IPM, CLARABEL)", field="--solver")

    monkeypatch.setattr(delaysyn.analysis, "analyse", refuse)
    out = tmp_path / "r.csv"
    code, text = _sweep(str(R1_ZERO), "--r1", "0", "--r2", "0.3,0.4", "--solver", "IPM", "-o", str(out))
    (line,) = _errors(text)
    assert code == 2 and "--solver: unknown solver 'FOO'" in line, text
    assert "[1/2]" not in text  # not recorded as a row
    assert out.read_text().count("\n") == 1  # the header only


def test_an_unknown_solver_refused_by_the_solver_chain_is_one_line_before_the_work() -> None:
    code, text = _sweep(str(R1_ZERO), "--solver", "FOO")
    assert code == 2 and len(_errors(text)) == 1 and "[1/1]" not in text, text
    assert "unknown solver 'FOO'; available: AUTO, IPM" in text
