"""The IPM's directions and steps (delaysyn.ipm_steps): iterations counted, not timed.

COPT reads the same SDPs natively (an SDPA export) and needs 21 iterations on Example 4.1's
[0.98, 1.25] and 24 on [1.32, 1.59]; delaysyn's IPM must stay within two of it, with the
gamma certified and at the SDPA-GMP optimum (bench/results/reference_gmp.json).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import delaysyn
from delaysyn import ipm_steps

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = {
    c["case"]: c["gamma"]
    for c in json.loads((ROOT / "bench/results/reference_gmp.json").read_text())["cases"]
}
#: (r1, r2, COPT's iterations on the same SDP)
COPT = [(0.98, 1.25, 21), (1.32, 1.59, 24)]


@pytest.fixture(scope="module")
def ex41():
    return delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")


@pytest.mark.parametrize("r1, r2, copt", COPT, ids=[f"[{a:g},{b:g}]" for a, b, _ in COPT])
def test_example_4_1_takes_at_most_two_iterations_more_than_copt(ex41, r1, r2, copt) -> None:
    res = delaysyn.analyse(ex41, r1, r2, solver="IPM", conservatism=False)
    assert res.status == "certified"
    assert res.solver["iterations"] <= copt + 2
    assert res.gamma == pytest.approx(REFERENCE[f"4.1 [{r1:g}, {r2:g}]"], rel=1e-6)


def test_the_band_moves_each_blocks_eigenvalues_into_it() -> None:
    """``_to_band`` of the small blocks (one eigenvalue problem for all) and of a large one: an
    eigenvalue below the band is raised to it, one above lowered by at most the band's top."""
    rng = np.random.default_rng(3)
    V = []
    for k in (3, 30, 2, 5):
        A = rng.standard_normal((k, k))
        V.append(3 * (A + A.T))
    lo, hi = 0.5, 5.0
    for v, t in zip(V, ipm_steps._to_band(V, lo, hi), strict=True):
        w = np.linalg.eigvalsh(v)
        assert np.allclose(t, t.T, atol=1e-12)
        moved = np.sort(np.maximum(np.clip(w, lo, hi), w - hi))
        assert np.allclose(np.linalg.eigvalsh(v + t), moved, atol=1e-10)
