"""The Python API: one top-level function per command, results with a repr, a summary and to_dict."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import delaysyn

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "name", ["load_problem", "decompose", "analyse", "synthesise", "sweep", "verify", "simulate", "bound"]
)
def test_each_command_is_a_top_level_function(name: str) -> None:
    assert callable(getattr(delaysyn, name))


def test_the_functions_stay_functions_after_their_modules_are_imported() -> None:
    code = (
        "import delaysyn, delaysyn.verification.report, delaysyn.simulation, delaysyn.sweeps.rows; "
        "assert all(callable(getattr(delaysyn, n)) for n in ('verify', 'simulate', 'sweep'))"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_sweep_from_python_gives_the_rows_of_the_command() -> None:
    path = ROOT / "problems" / "example_4_1.yaml"
    rows = delaysyn.sweep(path, [(0.98, 1.25), (0.5, 0.7)], conservatism=False)
    assert [r.status for r in rows] == ["certified", "infeasible"]
    assert rows[0].gamma == pytest.approx(0.5511, rel=2e-4)
    assert (rows[0].r1, rows[0].r2) == (0.98, 1.25)


def test_verify_and_simulate_from_python() -> None:
    pb = delaysyn.load_problem(ROOT / "problems" / "constant_delay.yaml")
    rep = delaysyn.verify(pb, points=2, interval=False)
    assert rep.stable_on_grid
    sim = delaysyn.simulate(pb, f"{pb.r2}", t_end=0.1, h=0.01, x0=np.ones(pb.n))
    assert np.all(np.isfinite(sim.x)) and sim.x.shape[0] > 5
