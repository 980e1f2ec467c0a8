"""The scripts in examples/ run as a user would run them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "examples").glob("*.py")))
def test_example_runs(script: str) -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script)], capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    assert "certified" in out.stdout and "Traceback" not in out.stderr


def test_from_matrices_takes_numpy_arrays_and_refuses_nan() -> None:
    import numpy as np

    import delaysyn

    pb = delaysyn.Problem.from_matrices(
        "p", A1=np.array([[-2.0]]), A2=[["0.5*exp(tau)"]], D1=np.array([[np.float64(1.0)]]), C1=[[1]],
        r1=0.2, r2=np.float64(0.6),
    )  # fmt: skip
    assert (pb.name, pb.n, pb.q, pb.m, pb.r2) == ("p", 1, 1, 1, 0.6)
    res = delaysyn.analyse(pb, conservatism=False)
    assert repr(res).startswith("AnalysisResult(problem='p', status='certified', gamma=")
    assert "certified L2 gain" in res.summary()
    with pytest.raises(delaysyn.DelaysynError, match=r"system.A1: expected a finite number, got nan"):
        delaysyn.Problem.from_matrices(A1=np.array([[np.nan]]), r1=0.0, r2=1.0)
