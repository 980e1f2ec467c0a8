"""The command line: exit codes, one-line errors, JSON that is valid JSON."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from click.testing import CliRunner

from delaysyn.cli import main

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"


def test_help_is_fast_and_imports_no_solver() -> None:
    code = "import sys, delaysyn.cli; print('cvxpy' in sys.modules, 'scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_analyse_writes_json_and_exits_0(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    cert = tmp_path / "c.npz"
    res = CliRunner().invoke(
        main, ["analyse", str(PROBLEMS / "constant_delay.yaml"), "-o", str(out), "--certificate", str(cert)]
    )
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["status"] == "certified"
    assert data["delay"]["case"] == "r1=r2"
    assert data["gamma"] > 0
    for key in ("K", "supply", "basis", "sdp", "margins", "solver", "timing"):
        assert key in data
    assert set(data["timing"]) >= {"load", "decompose", "build", "solve", "verify"}
    import numpy as np

    assert "P" in np.load(cert).files


def test_max_gamma_gate_exits_1(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["analyse", str(PROBLEMS / "constant_delay.yaml"), "--max-gamma", "0.01"])
    assert res.exit_code == 1


def test_batch_writes_one_json_each_and_a_summary(tmp_path: Path) -> None:
    files = [str(PROBLEMS / "constant_delay.yaml"), str(PROBLEMS / "r1_zero.yaml")]
    res = CliRunner().invoke(main, ["analyse", *files, "-o", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "out" / "constant_delay.json").exists()
    lines = (tmp_path / "out" / "summary.csv").read_text().splitlines()
    assert lines[0].startswith("problem,r1,r2,status,gamma")
    assert len(lines) == 3


def test_bad_input_is_one_line_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("delay: {r1: 0.5, r2: 1}\nsystem:\n  A1: [[-1]]\n  A2: [['lg(tau)']]\n")
    res = subprocess.run(
        [sys.executable, "-m", "delaysyn.cli", "analyse", str(bad)], capture_output=True, text=True
    )
    assert res.returncode == 2
    assert res.stderr.strip() == f"error: {bad}: system.A2[0][0]: unknown function 'lg' at column 1"
    assert "Traceback" not in res.stderr


def test_r1_larger_than_r2_on_the_command_line(tmp_path: Path) -> None:
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "delaysyn.cli",
            "analyse",
            str(PROBLEMS / "constant_delay.yaml"),
            "--r1",
            "1.2",
            "--r2",
            "1.0",
        ],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1
    assert "r1" in res.stderr and "Traceback" not in res.stderr


def test_decompose_command(tmp_path: Path) -> None:
    out = tmp_path / "d.json"
    res = CliRunner().invoke(main, ["decompose", str(PROBLEMS / "example_4_2.yaml"), "-o", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert [(s["name"], s["d"], s["delta"]) for s in data["segments"]] == [("near", 3, 2), ("far", 4, 3)]


def test_synthesise_command_writes_json_and_iteration_csv(tmp_path: Path) -> None:
    out, log = tmp_path / "s.json", tmp_path / "s.csv"
    res = CliRunner().invoke(
        main,
        [
            "synthesise",
            str(PROBLEMS / "constant_delay.yaml"),
            "-o",
            str(out),
            "--log",
            str(log),
            "--iterations",
            "1",
        ],
    )
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["status"] == "certified" and data["gamma"] > 0
    assert data["final"]["status"] == "certified"
    assert set(data) >= {"K", "theorem2", "iterations", "timing"}
    header = log.read_text().splitlines()[0].split(",")
    assert header[:2] == ["iteration", "gamma"] and "K_0_0" in header
