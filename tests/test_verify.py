"""Constant-delay spectrum and H-infinity norm, the stability interval, `delaysyn verify`.

Acceptance: Example 4.1 (K = 0) is stable for constant r in [0.6083, 1.6448] (the
paper: [0.61, 1.64]), its H-inf norm is 0.5227 at r = 1.25 and 5.572 at r = 1.59,
every Table 1/2 gamma passes the consistency check; Example 4.2 with
K = [0.6505, -2.6021] is stable on [0.5, 1] with H-inf = ||D2|| = 0.22361 (at w -> inf).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import delaysyn
from delaysyn.cli import main
from delaysyn.problem import load_problem_text
from delaysyn.verification import (
    CONSISTENT,
    INCONSISTENT,
    NOT_CHECKED,
    ConstantDelayLoop,
    check_delay,
    check_gamma,
    frequency_response,
    hinf_norm,
    spectrum,
    stability_interval,
    verify,
)
from delaysyn.verification.hinf import sigma_max
from delaysyn.verification.spectrum import characteristic_matrix, generator_matrix

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
K_42 = np.array([[0.6505, -2.6021]])

# Tables 1-2: (r1, r2, gamma certified by delaysyn, see tests/test_paper_tables.py)
TABLES = [
    (0.98, 1.25, 0.551098),
    (1.00, 1.23, 0.513561),
    (1.02, 1.21, 0.482768),
    (1.04, 1.19, 0.456922),
    (0.80, 1.07, 0.355557),
    (1.00, 1.27, 0.591791),
    (1.20, 1.47, 1.793493),
    (1.32, 1.59, 25.97454),
]

# A lightly damped loop of our own: an interior H-inf peak near w = 2 (half-power width 0.015,
# narrower than the log grid's spacing) and a kernel jump at -r1.
RESONANT = """
name: resonant
delay: {r1: 0.3, r2: 0.6}
system:
  A1: [[0, 1], [-4, -0.02]]
  A2:
    near: [[0, 0], ["0.2*cos(3*tau)", 0]]
    far:  [[0, 0], ["-0.1", "0.05*exp(tau)"]]
  D1: [[0], [1]]
  C1: [[1, 0]]
  C2: [["0.1*sin(tau)", 0]]
  D2: [[0.05]]
"""


@pytest.fixture(scope="module")
def ex41():
    return delaysyn.load_problem(PROBLEMS / "example_4_1.yaml")


@pytest.fixture(scope="module")
def ex42():
    return delaysyn.load_problem(PROBLEMS / "example_4_2.yaml")


def _loop(pb, r, K=None):
    K = np.zeros((pb.p, pb.n)) if K is None else K
    return ConstantDelayLoop(pb, K, r, pb.r1)


# --- spectrum -----------------------------------------------------------------------------


def test_discretised_spectrum_converges_geometrically_with_the_degree(ex41) -> None:
    loop = _loop(ex41, 1.25)
    root = spectrum(loop).roots[0]
    errs = {}
    for N in (2, 4, 6, 8, 16, 32, 48):
        eig = np.linalg.eigvals(generator_matrix(loop, N))
        errs[N] = np.min(np.abs(eig - root))
    assert errs[2] > 1e-5  # a coarse discretisation is visibly off ...
    assert errs[4] < 1e-3 * errs[2] and errs[6] < 1e-3 * errs[4]  # ... and converges geometrically
    assert max(errs[N] for N in (8, 16, 32, 48)) < 1e-12
    # the discretisation's rightmost eigenvalue is the refined root
    assert root == pytest.approx(-0.1969926026755864, abs=1e-12)


def test_newton_roots_solve_the_characteristic_equation_and_do_not_depend_on_the_degree(ex41) -> None:
    loop = _loop(ex41, 1.59)
    specs = [spectrum(loop, degree=N) for N in (16, 32, 64)]
    for sp in specs:
        assert sp.refined.all()
        assert (sp.residuals < 1e-13).all()
        rule = loop.rule(40.0)
        for s in sp.roots:
            Delta, _ = characteristic_matrix(loop, rule, s)
            assert abs(np.linalg.det(Delta)) < 1e-12 * (1 + abs(s)) ** 2
    for sp in specs[1:]:
        n = min(len(sp.roots), len(specs[0].roots), 3)
        assert np.max(np.abs(sp.roots[:n] - specs[0].roots[:n])) < 1e-12
    # the rightmost pair of 4.1 at r = 1.59 is real and close to the axis (instability at 1.6448)
    assert specs[0].abscissa == pytest.approx(-0.011440352273831, abs=1e-11)


def test_split_quadrature_of_the_characteristic_matrix_matches_adaptive_quadrature(ex42) -> None:
    from scipy.integrate import quad

    loop = _loop(ex42, 0.8, K_42)  # near on [-0.5, 0], far on [-0.8, -0.5]: a jump at -0.5
    s = -0.3 + 7.0j
    Delta, _ = characteristic_matrix(loop, loop.rule(abs(s)), s)
    A = loop.A0.astype(complex)
    from delaysyn.verification.loop import closed_loop_kernels

    for i in range(2):
        for j in range(2):
            for part in (np.real, np.imag):

                def f(t, i=i, j=j, part=part):
                    Ak, _ = closed_loop_kernels(ex42, K_42, np.array([t]), 0.5)
                    return float(part(Ak[0, i, j] * np.exp(s * t)))

                val = quad(f, -0.8, -0.5, epsabs=1e-14)[0] + quad(f, -0.5, 0, epsabs=1e-14)[0]
                A[i, j] += val if part is np.real else 1j * val
    assert np.max(np.abs(Delta - (s * np.eye(2) - A))) < 1e-12


def test_zero_delay_is_the_ode() -> None:
    pb = delaysyn.load_problem(PROBLEMS / "r1_zero.yaml")
    sp = spectrum(ConstantDelayLoop(pb, pb.K, 0.0, 0.0))
    assert sorted(sp.roots.real) == pytest.approx(sorted(np.linalg.eigvals(pb.A1).real), abs=1e-12)


def test_r1_zero_grid_includes_the_undelayed_loop() -> None:
    pb = delaysyn.load_problem(PROBLEMS / "r1_zero.yaml")
    rep = verify(pb, points=3, interval=False)
    assert [p.r for p in rep.points] == [0.0, 0.25, 0.5] and rep.stable_on_grid
    w = np.linspace(0, 50, 2001)  # r = 0: G(jw) = C1 (jw I - A1)^-1 D1 + D2, by brute force
    G = np.array([pb.C1 @ np.linalg.solve(1j * x * np.eye(2) - pb.A1, pb.D1) + pb.D2 for x in w])
    ode = np.linalg.svd(G, compute_uv=False)[:, 0].max()
    assert rep.points[0].hinf.value == pytest.approx(ode, rel=1e-6)


def test_agrees_with_the_pietools_example() -> None:
    # problems/pietools_constant_kernel.yaml documents PIETOOLS' figures: stable for constant
    # delays in (0.2000, 2.0413), H-inf norm 1.25082 at r = 1
    pb = delaysyn.load_problem(PROBLEMS / "pietools_constant_kernel.yaml")
    rep = verify(pb, points=1)
    assert rep.points[0].hinf.value == pytest.approx(1.25082, abs=5e-6)
    assert rep.interval.lower == pytest.approx(0.2000, abs=5e-5)
    assert rep.interval.upper == pytest.approx(2.0413, abs=5e-5)


# --- stability interval --------------------------------------------------------------------


def test_example_4_1_constant_delay_stability_interval_to_4_digits(ex41) -> None:
    iv = stability_interval(ex41, np.zeros((0, 2)), 0.98, 1.25)
    assert iv.lower_found and iv.upper_found
    assert round(iv.lower, 4) == 0.6083 and round(iv.upper, 4) == 1.6448  # paper: [0.61, 1.64]
    K = np.zeros((0, 2))
    loop = lambda r: spectrum(ConstantDelayLoop(ex41, K, r, 0.98)).abscissa  # noqa: E731
    assert loop(iv.lower - 1e-7) > 0 > loop(iv.lower + 1e-7)
    assert loop(iv.upper + 1e-7) > 0 > loop(iv.upper - 1e-7)


def test_unstable_end_gives_no_interval(ex41) -> None:
    iv = stability_interval(ex41, np.zeros((0, 2)), 1.5, 1.7)
    assert iv.lower is None and iv.upper is None


# --- H-infinity ----------------------------------------------------------------------------


@pytest.mark.parametrize("r, expected", [(1.25, 0.522714), (1.59, 5.571968)])
def test_example_4_1_hinf(ex41, r: float, expected: float) -> None:
    h = hinf_norm(_loop(ex41, r))
    assert h.stable
    assert h.value == pytest.approx(expected, abs=1e-6)  # acceptance: 0.5227 and 5.572
    assert h.peak_frequency == 0.0  # the supremum of 4.1 is the static gain


def test_hinf_peak_refinement_against_a_dense_grid() -> None:
    pb = load_problem_text(RESONANT)
    loop = ConstantDelayLoop(pb, pb.K, 0.5, pb.r1)
    h = hinf_norm(loop)
    assert 1.9 < h.peak_frequency < 2.1 and h.value > 30  # an interior, sharp resonance
    dense = np.linspace(h.peak_frequency - 0.05, h.peak_frequency + 0.05, 20001)
    s = sigma_max(loop, dense)
    assert s.max() <= h.value * (1 + 1e-9)  # nothing above the reported norm ...
    assert s.max() >= h.value * (1 - 1e-8)  # ... and the dense maximum agrees with it
    wide = sigma_max(loop, np.linspace(0, 200, 40001))
    assert wide.max() <= h.value * (1 + 1e-9)


def test_hinf_tail_bound_holds_beyond_omega_max(ex41) -> None:
    loop = _loop(ex41, 1.25)
    h = hinf_norm(loop)
    w = h.omega_max * np.array([1.0, 1.7, 3.1, 10.0])
    assert (sigma_max(loop, w) <= h.tail_bound).all()
    assert h.tail_bound - h.feedthrough <= 1.01e-4 * h.value  # TAIL_RTOL


def test_frequency_response_quadrature_is_converged(ex42) -> None:
    loop = _loop(ex42, 0.9, K_42)
    w = np.array([0.0, 3.0, 50.0, 400.0])
    G = frequency_response(loop, w)
    # the same integrals on rules with 4x the panels
    from delaysyn.verification.hinf import _laplace

    for k, wk in enumerate(w):
        rule = loop.rule_at_scale(int(loop.scales(wk)[0]) * 4)
        LA, LC = _laplace((rule.Ak, rule.Ck), rule.tau, rule.weights, np.array([wk]))
        A, C = loop.A0 + LA[0], loop.C0 + LC[0]
        G4 = C @ np.linalg.solve(1j * wk * np.eye(2) - A, loop.D1) + loop.D2
        assert np.max(np.abs(G4 - G[k])) < 1e-13


def test_example_4_2_is_stable_on_its_interval_with_hinf_equal_to_d2(ex42) -> None:
    rep = verify(ex42, 0.5, 1.0, K_42, gamma=0.3498, points=11)
    assert rep.stable_on_grid
    d2 = np.linalg.norm(ex42.D2, 2)
    assert d2 == pytest.approx(0.22361, abs=5e-6)
    for p in rep.points:
        assert p.spectrum.abscissa < -0.8
        assert p.hinf.value == pytest.approx(d2, rel=1e-12)  # the supremum is at w -> infinity
        assert p.hinf.peak_frequency == np.inf
        assert p.hinf.sigma.max() <= d2 * (1 + 1e-12)
    iv = rep.interval
    assert iv.lower <= 0.5 and (iv.upper is None or iv.upper >= 1.0)
    assert rep.verdict == CONSISTENT and rep.ok


# --- the consistency check -----------------------------------------------------------------


def test_every_table_gamma_is_consistent(ex41) -> None:
    for r1, r2, gamma in TABLES:
        rep = verify(ex41, r1, r2, gamma=gamma, points=4, interval=False)
        assert rep.verdict == CONSISTENT, (r1, r2, rep.check)
        assert rep.max_hinf[1] == pytest.approx(r2)  # the norm grows with r on these intervals
        assert 1 < rep.check["ratio"] < 5


def test_too_small_gamma_is_inconsistent(ex41) -> None:
    value = check_delay(ex41, np.zeros((0, 2)), 1.25, 0.98).hinf.value
    rep = verify(ex41, 0.98, 1.25, gamma=0.999 * value, points=3, interval=False)
    assert rep.verdict == INCONSISTENT and not rep.ok
    assert rep.check["ratio"] == pytest.approx(0.999, rel=1e-6)


def test_check_gamma_unit() -> None:
    assert check_gamma(None, 1.0, True)["verdict"] == NOT_CHECKED
    assert check_gamma(1.0, 1.0, True)["verdict"] == CONSISTENT
    assert check_gamma(0.99, 1.0, True)["verdict"] == INCONSISTENT
    assert check_gamma(5.0, np.inf, False)["verdict"] == INCONSISTENT  # an unstable constant delay
    assert check_gamma(0.0, 0.0, True)["verdict"] == CONSISTENT  # no output or no disturbance


# --- the command line ----------------------------------------------------------------------


def _fake_result(path: Path, gamma: float, status: str = "certified") -> Path:
    data = {
        "problem": "example_4_1",
        "status": status,
        "gamma": gamma,
        "supply": "l2_gain",
        "delay": {"r1": 0.98, "r2": 1.25, "case": "general"},
        "K": [],  # p = 0: a 0 x 2 gain
    }
    path.write_text(json.dumps(data))
    return path


def test_cli_verify_from_result_consistent_and_inconsistent(tmp_path: Path) -> None:
    pb = str(PROBLEMS / "example_4_1.yaml")
    good = _fake_result(tmp_path / "good.json", 0.5511)
    out = tmp_path / "v.json"
    res = CliRunner().invoke(main, ["verify", pb, "--from", str(good), "--points", "3", "-o", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert data["check"]["verdict"] == "consistent"
    assert data["stability_interval"]["lower"] == pytest.approx(0.60833, abs=1e-5)
    assert data["max_hinf"]["value"] == pytest.approx(0.522714, abs=1e-6)
    assert data["grid"][0]["rightmost_roots"][0]["refined"] is True
    bad = _fake_result(tmp_path / "bad.json", 0.5)
    res = CliRunner().invoke(main, ["verify", pb, "--from", str(bad), "--points", "3", "--no-interval"])
    assert res.exit_code == 1
    assert "inconsistent" in res.output


def test_cli_verify_bad_input_exits_2(tmp_path: Path) -> None:
    pb = str(PROBLEMS / "example_4_1.yaml")
    res = CliRunner().invoke(main, ["verify", pb, "--gain", "[[1]]", "--from", "x.json"])
    assert res.exit_code == 2
    (tmp_path / "junk.json").write_text("{not json")
    res = CliRunner().invoke(main, ["verify", pb, "--from", str(tmp_path / "junk.json")])
    assert res.exit_code == 2 and "junk.json" in res.output


def test_analyse_verify_flag(tmp_path: Path) -> None:
    out = tmp_path / "a.json"
    res = CliRunner().invoke(
        main, ["analyse", str(PROBLEMS / "constant_delay.yaml"), "--verify", "-o", str(out)]
    )
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    check = data["verify"]["check"]
    assert check["verdict"] == "consistent"
    # for a constant delay Theorem 1 is nearly tight: gamma within 1e-4 of the H-inf norm
    assert 1 <= check["ratio"] < 1 + 1e-4


def test_single_thread_blas_restores_the_thread_count() -> None:
    from threadpoolctl import threadpool_info, threadpool_limits

    from delaysyn.blas import single_thread_blas

    if not [p for p in threadpool_info() if p["user_api"] == "blas"]:
        pytest.skip("no BLAS thread pool found here")

    def blas_threads() -> list[int]:
        return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]

    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        with single_thread_blas():
            assert set(blas_threads()) == {1}
        assert blas_threads() == before


def test_the_blas_view_is_made_once_and_again_after_an_import() -> None:
    import importlib
    import sys

    import delaysyn.blas as blas

    with blas.single_thread_blas():
        pass
    first = blas._controller()
    assert blas._controller() is first  # nothing imported since: the same scan of the libraries
    name = next(m for m in ("colorsys", "netrc", "tabnanny", "wave", "sched") if m not in sys.modules)
    importlib.import_module(name)  # (how a further BLAS library would be loaded)
    assert blas._controller() is not first


def test_numpy_single_thread_leaves_scipys_lapack_its_threads() -> None:
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS, where its wheel ships one)
    from threadpoolctl import threadpool_info, threadpool_limits

    from delaysyn.blas import numpy_single_thread

    def threads() -> dict[str, int]:
        return {p["filepath"]: p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}

    here = str(Path(np.__file__).resolve().parent)
    with threadpool_limits(limits=2, user_api="blas"):
        before = threads()
        mine = [f for f in before if f.startswith((here + "/", here + ".libs/"))]
        with numpy_single_thread():
            inside = threads()
        assert threads() == before
    if len(before) < 2 or not mine:  # one library for both: nothing to split
        assert inside == before
        return
    assert all(inside[f] == 1 for f in mine)
    assert all(inside[f] == before[f] for f in before if f not in mine)
