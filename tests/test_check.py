"""`delaysyn check` and the per-result proof: every certified result proven, tampering and gaps refused.

The proof (delaysyn.proof.theorem.prove) is the last word on `certified`. Here it is run on the
floating-point certified results of every shipped problem and of Tables 1-2 (none may be lost),
on a certificate with one decision matrix changed by 1e-9 relative where the LMI is tight (it must
be refused), and on a result that the floating-point certificate passes but that leaves part of the
basis out of the LMIs (it must be refused with the reason).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import delaysyn
from delaysyn.analysis import analyse
from delaysyn.proof.certificate_file import certificate_from_bytes, read_certificate
from delaysyn.proof.theorem import prove

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = sorted((ROOT / "problems").glob("*.yaml"))
sys.path.insert(0, str(ROOT / "bench"))
from cases import TABLE_INTERVALS as TABLES  # noqa: E402  (the eight intervals of Tables 1-2)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "delaysyn.cli", *args], capture_output=True, text=True, cwd=ROOT
    )


@pytest.mark.parametrize("path", PROBLEMS, ids=[p.stem for p in PROBLEMS])
def test_every_certified_result_of_a_shipped_problem_is_proven(path: Path) -> None:
    pb = delaysyn.load_problem(path)
    res = analyse(pb, conservatism=False, proof=False)  # the floating-point certificate alone
    if not res.certified:
        pytest.skip(f"{res.status} at the problem's own basis and gain")
    proof = prove(pb, certificate_from_bytes(res.certificate_bytes()))
    assert proof.proven, proof.reason
    for name, lower in proof.lower.items():  # the bounds agree with the floating-point test's
        assert lower >= 0.5 * res.verified_lower[name], name


@pytest.mark.parametrize("r1, r2", TABLES)
def test_every_interval_of_tables_1_2_is_proven(r1: float, r2: float) -> None:
    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    res = analyse(pb, r1, r2, conservatism=False)
    assert res.certified and res.proof["proven"], res.unproven
    assert res.timing.proof is not None


def test_check_proves_a_saved_certificate_and_refuses_one_changed_by_1e_9(tmp_path: Path) -> None:
    """Table 2's [1.32, 1.59]: (33) is tight at the margin 1e-7 and ||P|| is 5e3."""
    from delaysyn.proof import balls as B
    from delaysyn.proof.conditions import conditions

    cert = tmp_path / "c.npz"
    args = ("problems/example_4_1.yaml", "--r1", "1.32", "--r2", "1.59", "--refine", "off")
    out = _cli("analyse", *args, "--certificate", str(cert), "-o", "/dev/null")
    assert out.returncode == 0, out.stderr
    ok = _cli("check", "problems/example_4_1.yaml", str(cert), "-o", str(tmp_path / "proof.json"))
    assert ok.returncode == 0 and "proof" in ok.stdout, ok.stdout + ok.stderr
    assert json.loads((tmp_path / "proof.json").read_text())["proven"] is True
    # P changed by 1e-9 of its norm along (33)'s tightest direction: refused
    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    M33 = B.mid(conditions(pb, read_certificate(cert))["(33)"][0])
    v = np.linalg.eigh(M33)[1][:, 0]
    z = dict(np.load(cert, allow_pickle=False))
    z["P"] = z["P"] - 1e-9 * np.linalg.norm(z["P"], 2) * np.outer(v, v)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **z)
    refused = _cli("check", "problems/example_4_1.yaml", str(bad))
    assert refused.returncode == 1 and "(33) not proven" in refused.stdout, refused.stdout + refused.stderr


def test_a_dropped_direction_passes_the_float_certificate_and_is_refused_by_the_proof(monkeypatch) -> None:
    """With the factor's weakest direction dropped (2e-8 of the largest), what it carries is left out.

    The floating-point certificate proves the LMIs for the data as stored and passes; the proof
    bounds the left-out part of eta (T amplifies it to 5e-5) and refuses, naming it.
    """
    from delaysyn import lemma_weight
    from delaysyn.lmi import closed_loop as clm

    original = clm.gram_factor
    monkeypatch.setattr(clm, "gram_factor", lambda G, rtol=None, root=None: original(G, 1e-14, root))
    monkeypatch.setattr(lemma_weight, "factor", lambda seg, S: None)
    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")
    res = analyse(pb, 0.98, 1.25, conservatism=False, proof=False)
    assert res.certified and all(v > 0 for v in res.verified_lower.values())
    proof = prove(pb, certificate_from_bytes(res.certificate_bytes()))
    assert not proof.proven and "leave out" in proof.reason
    assert max(r.eta for r in proof.residuals) > 1e-6
    full = analyse(pb, 0.98, 1.25, conservatism=False)
    assert full.status == "unverified" and "ball arithmetic" in full.unproven and full.gamma is None


def test_check_refuses_bad_input_in_one_line(tmp_path: Path) -> None:
    garbage = tmp_path / "x.npz"
    garbage.write_bytes(b"not a zip")
    for args in (
        ("problems/example_4_1.yaml", str(garbage)),
        ("problems/example_4_1.yaml", str(tmp_path / "none.npz")),
    ):
        out = _cli("check", *args)
        assert out.returncode == 2 and out.stderr.count("\n") == 1 and "Traceback" not in out.stderr
