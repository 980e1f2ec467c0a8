"""The certificate file: what `analyse --certificate` saves, its reader, and the checker on it."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pytest

from delaysyn.analysis import analyse
from delaysyn.decomposition import decompose
from delaysyn.errors import DelaysynError
from delaysyn.expr import parse
from delaysyn.problem import load_problem
from delaysyn.proof.certificate_file import read_certificate
from delaysyn.proof.conditions import conditions
from delaysyn.proof.definite import lower_bound

EX41 = "problems/example_4_1.yaml"


@pytest.fixture(scope="module")
def ex41(tmp_path_factory: pytest.TempPathFactory):
    pb = load_problem(EX41)
    res = analyse(pb, 0.98, 1.25, conservatism=False)
    assert res.certified
    path = tmp_path_factory.mktemp("cert") / "C.npz"
    path.write_bytes(res.certificate_bytes())
    return pb, res, path


def _bounds(pb, cert, weights=None) -> dict[str, float]:
    return {name: lower_bound(M, sign) for name, (M, sign) in conditions(pb, cert, weights).items()}


def test_example_4_1_is_proven_by_the_checker(ex41) -> None:
    pb, res, path = ex41
    cert = read_certificate(path)
    t = time.perf_counter()
    bounds = _bounds(pb, cert)
    seconds = time.perf_counter() - t  # (reported, not asserted)
    assert list(bounds) == list(res.verified_lower)
    for name, c in bounds.items():
        assert c > 0, name
        assert abs(c - res.verified_lower[name]) <= 0.03 * res.verified_lower[name], (name, c, seconds)


def test_the_saved_keys(ex41) -> None:
    pb, res, path = ex41
    z = np.load(path)
    for name, v in res.values.items():  # the keys other readers use, unchanged
        assert np.array_equal(z[name], np.asarray(v)), name
    assert np.array_equal(z["K"], res.K)
    meta = json.loads(str(z["meta"]))
    assert meta["format"] == "delaysyn-certificate-2" and (meta["r1"], meta["r2"]) == (0.98, 1.25)
    assert [s["kind"] for s in meta["segments"]] == ["fixed", "variable"]
    assert meta["supply"] == "l2_gain" and len(meta["problem_hash"]) == 16
    for i in range(2):
        for key in ("S", "T", "M", "f_a", "f_b", "A2", "B2", "C2", "B5"):
            assert f"seg{i}_{key}" in z.files


def test_the_basis_strings_parse_back(ex41) -> None:
    pb, _, path = ex41
    cert = read_certificate(path)
    dec = decompose(pb, 0.98, 1.25)
    for seg, mine in zip(dec.segments, cert.segments, strict=True):
        assert tuple(parse(s, variables=("tau",)) for s in mine.f) == seg.f
        assert tuple(parse(s, variables=("tau",)) for s in mine.phi) == seg.phi
        assert (mine.f_exprs, mine.phi_exprs) == (seg.f, seg.phi)


def test_a_tight_change_of_P_is_refused(ex41) -> None:
    """The LMIs are tight at the margin 1e-7: P scaled by 1 + 1e-6 breaks (33) (P is indefinite)."""
    pb, _, path = ex41
    cert = read_certificate(path)
    P = cert.values["P"]
    worse = dataclasses.replace(cert, values={**cert.values, "P": P * (1 + 1e-6)})
    bounds = _bounds(pb, worse)
    assert not (bounds["(33)"] > 0 and bounds["(35)"] > 0)
    same = dataclasses.replace(cert, values={**cert.values, "P": P * (1 - 1e-6)})
    assert all(c > 0 for c in _bounds(pb, same).values())


def test_a_change_of_P_along_the_tight_direction_of_35_is_refused(ex41) -> None:
    """P + 1e-6 ||P|| E, E = sym(h d') / ||.|| from the eigenvector v of (35) nearest 0: h = H_eta chi,
    d = D_eta chi at chi = T v, so that v'(35)v moves by about 1e-6 ||P|| |h| |d|; (33) stays proven."""
    from delaysyn.proof import balls as B
    from delaysyn.proof.closed_loop import build_loop

    pb, _, path = ex41
    cert = read_certificate(path)
    lam, vecs = np.linalg.eigh(-B.mid(conditions(pb, cert)["(35)"][0]))
    with B.precision():
        loop = build_loop(pb, cert)
        T, H = B.mid(loop.chi.merge()), B.mid(loop.H_eta)
        D = np.vstack([B.mid(loop.x_dot), B.mid(loop.F_hat)])
    chi = T @ vecs[: T.shape[1], 0]
    h, d = H @ chi, D @ chi
    E = (np.outer(h, d) + np.outer(d, h)) / 2
    P = cert.values["P"]
    P_new = P + 1e-6 * np.linalg.norm(P, 2) * E / np.linalg.norm(E, 2)
    bounds = _bounds(pb, dataclasses.replace(cert, values={**cert.values, "P": P_new}))
    assert bounds["(33)"] > 0 and not bounds["(35)"] > 0


def test_original_units_with_an_output_scale(tmp_path: Path) -> None:
    """Example 4.2 without D2 is solved for z / s (s = 1/32); the saved data rebuild the original LMIs."""
    pb = load_problem("problems/example_4_2_no_feedthrough.yaml")
    res = analyse(pb, K=[[0.6505, -2.6021]], conservatism=False)
    assert res.certified and res.sdp["gamma_scale"] < 1
    s2 = res.sdp["gamma_scale"] ** 2
    cert = read_certificate(_saved(res, tmp_path))
    bounds = _bounds(pb, cert)
    assert all(c > 0 for c in bounds.values()), bounds
    # (33) and (34) in the original units are s^2 times the normalised conditions
    for name, c in bounds.items():
        if name != "(35)":
            assert c == pytest.approx(s2 * res.verified_lower[name], rel=0.03), name


def test_a_checked_level_saves_mu(ex41, tmp_path: Path) -> None:
    pb = ex41[0]
    res = analyse(pb, 0.98, 1.25, gamma=0.6, conservatism=False)
    assert res.certified and "mu" not in res.values
    cert = read_certificate(_saved(res, tmp_path))
    assert cert.mu == pytest.approx(0.36)
    assert all(c > 0 for c in _bounds(pb, cert).values())


def _saved(res, folder: Path) -> Path:
    path = folder / "C.npz"
    path.write_bytes(res.certificate_bytes())
    return path


# ---- the reader's errors: one line, the file, the key, what is wrong ---------------------------------
def _rewrite(path: Path, out: Path, **changes) -> Path:
    z = dict(np.load(path))
    for k, v in changes.items():
        if v is None:
            z.pop(k)
        else:
            z[k] = v
    np.savez(out, **z)
    return out


@pytest.mark.parametrize(
    "change, expected",
    [
        ({"meta": None}, "meta: missing"),
        ({"meta": np.array("{not json")}, "meta: is not a JSON string"),
        ({"meta": np.array(json.dumps({"format": "x"}))}, "meta.format: expected 'delaysyn-certificate-2'"),
        ({"seg0_S": None}, "seg0_S: missing"),
        ({"seg1_T": np.full((4, 4), np.nan)}, "seg1_T: has entries that are not finite"),
        ({"seg0_M": np.zeros((3, 7))}, "seg0_M: has shape (3, 7), expected 4 x 7"),
        ({"seg0_f_a": np.array(["a", "b"])}, "seg0_f_a: expected numbers"),
        ({"P": None}, "P: missing"),
        ({"Q1": np.zeros((2, 3))}, "Q1: has shape (2, 3), expected a square matrix"),
    ],
)
def test_the_reader_names_the_key(ex41, tmp_path: Path, change: dict, expected: str) -> None:
    bad = _rewrite(ex41[2], tmp_path / "bad.npz", **change)
    with pytest.raises(DelaysynError) as err:
        read_certificate(bad)
    line = str(err.value)
    assert line.startswith(f"{bad}: ") and expected in line and "\n" not in line


def test_the_reader_refuses_what_is_not_a_certificate(tmp_path: Path) -> None:
    with pytest.raises(DelaysynError, match="no such file"):
        read_certificate(tmp_path / "none.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file at all")
    with pytest.raises(DelaysynError, match=r"junk.npz: is not a certificate \(.npz\) file"):
        read_certificate(junk)


def test_a_garbled_formula_is_named(ex41, tmp_path: Path) -> None:
    meta = json.loads(str(np.load(ex41[2])["meta"]))
    meta["segments"][1]["phi"][2] = "exp(tau"
    bad = _rewrite(ex41[2], tmp_path / "bad.npz", meta=np.array(json.dumps(meta)))
    with pytest.raises(DelaysynError, match=r"bad.npz: meta.segments\[1\].phi\[2\]: "):
        read_certificate(bad)


def test_the_segments_must_cover_the_interval(ex41, tmp_path: Path) -> None:
    meta = json.loads(str(np.load(ex41[2])["meta"]))
    meta["segments"][0]["a"] = -0.9
    bad = _rewrite(ex41[2], tmp_path / "bad.npz", meta=np.array(json.dumps(meta)))
    with pytest.raises(DelaysynError, match="meta.segments: the fixed segments end at -0.9"):
        read_certificate(bad)


SMALL = """delay: {r1: 0.5, r2: 1}
system:
  A1: [[-1, 0.5], [0, -2]]
  A2: [["0.1*exp(tau)", 0], [0, "-0.2*cos(tau)"]]
"""
GENERAL = "supply: {type: general, J1: [[-1]], Jt: [[1]], J2: [[0.1]], J3: [[4]]}\n"


@pytest.mark.parametrize(
    "source",
    [
        SMALL,  # no output, no disturbance
        SMALL + "  D1: [[1], [0]]\n",  # m = 0
        SMALL + "  C1: [[1, 0]]\n",  # q = 0
        SMALL + "  D1: [[1], [0]]\n  C1: [[1, 0]]\n  D2: [[1]]\nsupply: {type: passivity}\n",
        SMALL + "  D1: [[1], [0]]\n  C1: [[1, 0]]\n  D2: [[0.5]]\n" + GENERAL,
        "problems/r1_zero.yaml",
        "problems/constant_delay.yaml",  # r1 = r2
        "problems/point_delay_classic_tv.yaml",  # a point delay at r(t)
        "problems/gkc_piecewise_r1_5.yaml",  # kernels in pieces, a jump at a segment end
        "problems/input_delay_gain.yaml",
    ],
    ids=["m=q=0", "m=0", "q=0", "passivity", "general", "r1=0", "r1=r2", "point at r(t)", "pieces", "input"],
)
def test_analyse_then_check(source: str, tmp_path: Path) -> None:
    """Every certified analysis of these structures and supply rates is proven again by the checker."""
    from delaysyn.problem import load_problem_text

    pb = load_problem(source) if source.startswith("problems/") else load_problem_text(source, file="s.yaml")
    res = analyse(pb, conservatism=False)
    assert res.certified
    bounds = _bounds(pb, read_certificate(_saved(res, tmp_path)))
    assert list(bounds) == list(res.verified_lower)
    assert all(c > 0 for c in bounds.values()), bounds


def test_a_certificate_of_another_system_is_named(ex41) -> None:
    from delaysyn.proof.certificate_file import check_problem

    pb, _, path = ex41
    cert = read_certificate(path)
    check_problem(cert, pb)
    other = dataclasses.replace(pb, A1=pb.A1 * 1.01)
    with pytest.raises(DelaysynError, match=r"C.npz: meta.problem_hash: is '[0-9a-f]{16}', but problem"):
        check_problem(cert, other)
