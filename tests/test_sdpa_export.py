"""The SDPA exporter of the benchmarks (bench/sdpa.py): a toy SDP through the file, read by QICS and COPT.

The toy: minimise x1 + x2 + x3 subject to [[x1, 1 + x3], [1 + x3, x2]] >= 0, x1 >= 2 and
x3 >= -1/2 (a 2 x 2 block, two 1 x 1 blocks: one diagonal block in the file).  Its optimum is
x = (2, 1/8, -1/2), c'x = 13/8 (with x1 and x3 at their bounds, x2 = (1 + x3)^2 / x1 is the
smallest the 2 x 2 block allows; the objective grows with x3 above -2 and with x1 above 1/2).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from delaysyn import ipm

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from sdpa import sdpa_entries, write_sdpa  # noqa: E402

OPTIMUM = 13 / 8


def toy() -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """(c, F0, F) of the toy in delaysyn's form F0_b + sum_k x_k F_bk >= 0."""
    c = np.ones(3)
    F0 = [np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([[-2.0]]), np.array([[0.5]])]
    F = [
        np.array([[[1.0, 0.0], [0.0, 0.0]], [[0.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [1.0, 0.0]]]),
        np.array([[[1.0]], [[0.0]], [[0.0]]]),
        np.array([[[0.0]], [[0.0]], [[1.0]]]),
    ]
    return c, F0, F


@pytest.fixture
def toy_file(tmp_path: Path) -> Path:
    path = tmp_path / "toy.dat-s"
    write_sdpa(path, *toy(), title="toy")
    return path


def test_the_ipm_solves_the_toy_to_its_optimum() -> None:
    res = ipm.solve_lmi(*toy())
    assert res.primal == pytest.approx(OPTIMUM, rel=1e-6)


def test_the_file_holds_the_blocks_the_objective_and_minus_f0(toy_file: Path) -> None:
    lines = toy_file.read_text().splitlines()
    assert lines[1:5] == ["3", "2", "2 -2", "1 1 1"]
    E = sdpa_entries(*toy()[1:])
    # matrix 0 is -F0: the 2 x 2 block's off-diagonal -1, the diagonal block's 2 and -0.5
    assert E[E[:, 0] == 0].tolist() == [[0, 1, 1, 2, -1.0], [0, 2, 1, 1, 2.0], [0, 2, 2, 2, -0.5]]
    assert E[E[:, 0] == 3].tolist() == [[3, 1, 1, 2, 1.0], [3, 2, 2, 2, 1.0]]


def test_qics_reads_the_toy_and_finds_its_optimum(toy_file: Path) -> None:
    qics = pytest.importorskip("qics")
    info = qics.Solver(qics.io.read_sdpa(str(toy_file)), verbose=0).solve()
    assert info["sol_status"] == "optimal"
    assert -info["p_obj"] == pytest.approx(OPTIMUM, rel=1e-6)  # QICS states SDPA's dual as min -<F_0, Y>


def test_copt_reads_the_toy_and_finds_its_optimum(toy_file: Path) -> None:
    copt = pytest.importorskip("coptpy")
    config = copt.EnvrConfig()
    config.set("nobanner", "1")
    model = copt.Envr(config).createModel("toy")
    model.setParam("Logging", 0)
    model.readSdpa(str(toy_file))
    model.solve()
    assert model.status == copt.COPT.OPTIMAL
    assert model.getAttr("ObjSense") == copt.COPT.MAXIMIZE  # SDPA's dual: max <F_0, Y>
    assert model.getAttr("LpObjVal") == pytest.approx(OPTIMUM, rel=1e-6)
