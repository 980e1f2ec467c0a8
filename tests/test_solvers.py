"""The solver layer (delaysyn.ipm, the direct affine build, the AUTO chain and its fallback).

The reference gammas are the SDPA-GMP solutions of bench/results/reference_gmp.json (an
independent multiple-precision solver on the same conditions; `make reference`).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import delaysyn
from delaysyn import ipm
from delaysyn import solvers as sdp
from delaysyn.decomposition import decompose
from delaysyn.lmi import affine
from delaysyn.lmi import theorem1 as th1
from delaysyn.lmi.closed_loop import closed_loop
from delaysyn.lmi.supply import supply_matrices
from delaysyn.solvers import chain, ipm_backend

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = {
    c["case"]: c["gamma"]
    for c in json.loads((ROOT / "bench/results/reference_gmp.json").read_text())["cases"]
}
sys.path.insert(0, str(ROOT / "bench"))
from cases import TABLE_INTERVALS as TABLE  # noqa: E402  (the benchmark's cases, one list for both)


@pytest.fixture(scope="module")
def ex41():
    return delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml")


# -- the affine build -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, r1, r2", [("example_4_1", 0.98, 1.25), ("r1_zero", None, None), ("constant_delay", None, None)]
)
def test_affine_build_equals_the_numeric_builders(name, r1, r2) -> None:
    pb = delaysyn.load_problem(ROOT / "problems" / f"{name}.yaml")
    r1 = pb.r1 if r1 is None else r1
    r2 = pb.r2 if r2 is None else r2
    cl = closed_loop(pb, decompose(pb, r1, r2))
    K = np.random.default_rng(1).standard_normal((pb.p, pb.n))
    shapes = {k: ((r, c), s) for k, (r, c, s) in th1.variable_shapes(cl).items()}
    shapes["mu"] = ((), False)
    V, U = affine.variables(shapes)
    q = cl.layout.dim("w")
    conds = th1.conditions(cl, K, th1.variables_from(V), supply_matrices(pb.supply, pb.m, q, V["mu"]))
    for seed in range(3):
        x = np.random.default_rng(seed).standard_normal(U.count)
        vals = U.values(x)
        num = th1.conditions(
            cl, K, th1.variables_from(vals), supply_matrices(pb.supply, pb.m, q, float(vals["mu"]))
        )
        assert conds.keys() == num.keys()
        for k, (M, sign) in conds.items():
            F = M.coeffs[0] + np.tensordot(x, M.coeffs[1:], 1)
            assert sign == num[k][1]
            assert np.abs(F - num[k][0]).max() <= 1e-12 * max(1.0, np.abs(num[k][0]).max())


def test_affine_refuses_a_product_of_unknowns() -> None:
    V, _ = affine.variables({"X": ((2, 2), True), "Y": ((2, 2), False)})
    with pytest.raises(TypeError, match="not affine"):
        V["X"] @ V["Y"]
    with pytest.raises(TypeError, match="not affine"):
        V["X"] * V["Y"]


def test_unknowns_round_trip() -> None:
    V, U = affine.variables({"S": ((3, 3), True), "G": ((2, 3), False), "t": ((), False)})
    assert U.count == 6 + 6 + 1
    x = np.arange(1.0, U.count + 1)
    vals = U.values(x)
    assert np.array_equal(vals["S"], vals["S"].T)
    for name in ("S", "G"):
        assert np.array_equal(V[name].coeffs[0] + np.tensordot(x, V[name].coeffs[1:], 1), vals[name])
    assert float(vals["t"]) == 13.0


# -- the interior-point method on problems with known answers ---------------------------------


def _bounded_real_lemma() -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """G(s) = 2 / (s + 3), ||G||_inf = 2/3: min mu s.t. [[2aP + c^2, P b], [b P, -mu]] < 0, P > 0."""
    a, b, c = -3.0, 2.0, 1.0
    F0 = [np.zeros((1, 1)), -np.array([[c * c, 0.0], [0.0, 0.0]])]
    F = [
        np.array([[[1.0]], [[0.0]]]),
        -np.array([[[2 * a, b], [b, 0.0]], [[0.0, 0.0], [0.0, -1.0]]]),
    ]
    return np.array([0.0, 1.0]), F0, F


def test_ipm_bounded_real_lemma_gives_the_hinf_norm() -> None:
    c, F0, F = _bounded_real_lemma()
    res = ipm.solve_lmi(c, F0, F)
    assert res.status == "optimal"
    assert np.sqrt(res.x[1]) == pytest.approx(2 / 3, rel=1e-7)
    assert -1e-12 <= res.gap <= ipm.Options().tol_gap  # the dual bound is a lower bound
    assert res.dual <= (2 / 3) ** 2 + 1e-12 <= res.primal + 1e-12


def test_ipm_detects_infeasibility_with_a_farkas_certificate() -> None:
    # x >= 1 and x <= -1
    F0 = [np.array([[-1.0]]), np.array([[-1.0]])]
    F = [np.array([[[1.0]]]), np.array([[[-1.0]]])]
    res = ipm.solve_lmi(np.array([1.0]), F0, F)
    assert res.status == "infeasible"
    assert "Farkas" in res.message


def test_ipm_feasibility_problem_stops_at_a_feasible_point() -> None:
    F0 = [np.array([[1.0, 0.0], [0.0, -2.0]])]
    F = [np.array([[[0.0, 1.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 1.0]]])]
    res = ipm.solve_lmi(np.zeros(2), F0, F)
    assert res.status == "optimal"
    S = F0[0] + np.tensordot(res.x, F[0], 1)
    assert np.linalg.eigvalsh(S)[0] > 0


def test_ipm_reports_an_unbounded_lmi_with_its_feasible_point() -> None:
    # min -x s.t. (1 + x) I >= 0: x grows without bound along the ray d = 1 (A(d) = I >= 0)
    F0 = [np.eye(2)]
    F = [np.eye(2)[None]]
    res = ipm.solve_lmi(np.array([-1.0]), F0, F)
    assert res.status == "unbounded" and res.feasible
    assert "ray" in res.message
    assert np.linalg.eigvalsh(F0[0] + res.x[0] * F[0][0])[0] > 0
    assert ipm_backend.STATUS_MAP[res.status] == "unbounded"


def test_ipm_unboundedness_needs_a_positive_semidefinite_ray() -> None:
    """``_is_ray``: c'd < 0 and A(d) >= 0; an indefinite A(d), or c'd >= 0, is no ray."""
    P = ipm._scaled_problem(np.array([-1.0, 0.0]), [np.eye(2)], [np.stack([np.eye(2), np.diag([1.0, -1.0])])])
    assert ipm._is_ray(P, np.array([1.0, 0.0]))
    assert not ipm._is_ray(P, np.array([1.0, 1.5]))  # A(d) = diag(2.5, -0.5)
    assert not ipm._is_ray(P, np.array([-1.0, 0.0]))  # c'd > 0
    assert not ipm._is_ray(P, np.array([np.nan, 0.0]))


def test_ipm_bounded_lmi_with_a_recession_direction_is_not_called_unbounded() -> None:
    # min x s.t. (1 + x) I >= 0: the ray d = 1 (A(d) >= 0) goes uphill; the optimum is x = -1
    res = ipm.solve_lmi(np.array([1.0]), [np.eye(2)], [np.eye(2)[None]])
    assert res.status == "optimal" and res.x[0] == pytest.approx(-1.0, abs=1e-6)


def test_an_lmi_whose_point_runs_off_to_infinity_ends_without_an_exception() -> None:
    """A random unbounded LMI (ray A(d) >= 0 singular): with one step length throughout, x grows
    until its dual bounds overflow; that ends the run (no bound from non-finite data), and the
    default rule finds the ray."""
    c = np.array([-1.0, -0.359521065335165, 1.8016464007600275])
    F0 = [np.array([[2.3609057985940582]]), np.array([[3.3349381658039254]]),
          np.array([[-1.0516335273001405, -1.7367554333850006],
                    [-1.7367554333850006, 4.448932945947286]])]  # fmt: skip
    F = [np.array([[[0.01233393742245235]], [[0.26422513067312847]], [[-1.1319326790230988]]]),
         np.array([[[0.22048793730629015]], [[-0.02867830165208063]], [[-0.658637703746437]]]),
         np.array([[[0.9134722926675796, 0.16813643539006798], [0.16813643539006798, 0.12774397537258864]],
                   [[-0.14073931488330965, -1.0087359663155337], [-1.0087359663155337, 1.0600501079244398]],
                   [[1.6180535016910722, 1.0995625172530246],
                    [1.0995625172530246, 0.6631481210650124]]])]  # fmt: skip
    with np.errstate(all="ignore"):
        one = ipm.solve_lmi(c, F0, F, ipm.Options(split=False))
    assert one.status == "solver_error" and one.feasible
    assert ipm.solve_lmi(c, F0, F).status == "unbounded"


def test_a_schur_complement_that_breaks_down_ends_the_run_with_the_best_point(monkeypatch) -> None:
    """Where M is not positive definite even regularised and the dense fallback is not allowed,
    the run stops with the best feasible point so far instead of raising."""
    real, calls = ipm._schur_solver, []

    def failing_late(M, regularised=None):
        calls.append(1)
        return None if len(calls) > 6 else real(M, regularised)

    monkeypatch.setattr(ipm, "_schur_solver", failing_late)
    c, F0, F = _bounded_real_lemma()
    res = ipm.solve_lmi(c, F0, F, ipm.Options(dense_limit=0.0))
    assert res.feasible and "Schur complement" in res.message
    assert np.linalg.eigvalsh(F0[1] + np.tensordot(res.x, F[1], 1))[0] >= 0


def test_split_steps_give_each_side_its_own_length() -> None:
    assert ipm._lengths((2.0, 0.5), True, 0.945) == (1.0, 0.4725)
    assert ipm._lengths((2.0, 0.5), False, 0.99) == (0.495, 0.495)
    assert ipm._lengths((np.inf, np.inf), True, 0.99) == (1.0, 1.0)
    assert ipm._split_fraction(0.5, 2.0) == pytest.approx(0.945)
    assert ipm._split_fraction(3.0, 2.0) == pytest.approx(0.99)


def test_steps_are_joint_until_x_is_feasible_and_split_after(monkeypatch) -> None:
    """From an infeasible start one length serves both sides; once F(x) >= 0 (the splits start),
    the primal and the dual lengths differ; with ``split=False`` they never do."""
    real, seen = ipm._predictor_corrector, []

    def spy(newton, lam, mu, nu, opt, split):
        out = real(newton, lam, mu, nu, opt, split)
        seen.append((split, out[3]))
        return out

    monkeypatch.setattr(ipm, "_predictor_corrector", spy)
    c, F0, F = _bounded_real_lemma()
    assert ipm.solve_lmi(c, F0, F).status == "optimal"
    assert seen[0][0] is False and any(split for split, _ in seen)
    assert all(ap == ad for split, (ap, ad) in seen if not split)
    assert any(ap != ad for split, (ap, ad) in seen if split)
    seen.clear()
    assert ipm.solve_lmi(c, F0, F, ipm.Options(split=False)).status == "optimal"
    assert all(not split and ap == ad for split, (ap, ad) in seen)


def test_the_ipm_stops_cleanly_on_a_direction_that_is_not_finite(monkeypatch) -> None:
    real = ipm._predictor_corrector

    def poisoned(*args, **kwargs):
        dx, dSt, dZt, alpha, reach = real(*args, **kwargs)
        return np.full_like(dx, np.nan), dSt, dZt, alpha, reach

    monkeypatch.setattr(ipm, "_predictor_corrector", poisoned)
    c, F0, F = _bounded_real_lemma()
    res = ipm.solve_lmi(c, F0, F)
    assert res.status == "solver_error" and "not finite" in res.message


# -- the default path on the paper's tables ---------------------------------------------------


@pytest.mark.parametrize("r1, r2", TABLE, ids=[f"[{a:g},{b:g}]" for a, b in TABLE])
def test_default_path_matches_the_multiple_precision_reference(ex41, r1, r2) -> None:
    res = delaysyn.analysis.analyse(ex41, r1, r2, conservatism=False)
    assert res.status == "certified"
    assert res.solver["name"] == "IPM" and res.solver["fallback_used"] is False
    assert sdp.gamma_gap(res.solver["gap"]) <= sdp.ACCEPT_GAP == res.solver["accept_gap"]
    ref = REFERENCE[f"4.1 [{r1:g}, {r2:g}]"]
    assert res.gamma == pytest.approx(ref, rel=1e-6)
    # the duality gap is honest: upper and lower bound bracket the multiple-precision optimum
    mu, lower = res.gamma**2, res.gamma**2 * (1 - res.solver["gap"])
    assert lower <= ref**2 * (1 + 1e-9) and mu >= ref**2 * (1 - 1e-9)


def test_default_path_on_example_4_2_with_the_paper_gain() -> None:
    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_2.yaml")
    res = delaysyn.analysis.analyse(pb, 0.5, 1.0, [[0.6505, -2.6021]], conservatism=False)
    assert res.status == "certified" and res.solver["name"] == "IPM"
    assert res.gamma == pytest.approx(REFERENCE["4.2 [0.5, 1] paper K"], rel=1e-6)


def test_clarabel_agrees_with_the_default_path_where_it_is_accurate(ex41) -> None:
    fast = delaysyn.analysis.analyse(ex41, 0.98, 1.25, conservatism=False)
    slow = delaysyn.analysis.analyse(ex41, 0.98, 1.25, solver="CLARABEL", conservatism=False)
    assert slow.solver["name"] == "CLARABEL" and slow.status == "certified"
    assert fast.gamma == pytest.approx(slow.gamma, rel=1e-5)
    assert fast.gamma <= slow.gamma * (1 + 1e-9)  # the IPM's point is at least as good here


@pytest.mark.parametrize("r1, r2", [(0.5, 0.7), (1.5, 1.7)])
def test_infeasibility_is_a_verified_farkas_certificate_and_final(ex41, r1, r2) -> None:
    # the IPM stops on a Farkas direction; the certificate module re-checks it, and AUTO asks no one else
    res = delaysyn.analysis.analyse(ex41, r1, r2, solver="IPM", conservatism=False)
    assert res.status == "infeasible" and "Farkas" in res.solver["message"]
    assert res.solver["iterations"] < 40
    assert res.farkas["verified"] and res.farkas["source"] == "IPM" and res.farkas["phase1"] is None
    res = delaysyn.analysis.analyse(ex41, r1, r2, conservatism=False)
    assert res.status == "infeasible" and res.gamma is None and res.farkas["verified"]
    assert [(t["name"], t["verdict"]) for t in res.solver["tried"]] == [("IPM", "infeasible")]
    assert res.solver["name"] == "IPM"


# -- fallback: a fast path that fails or lies is re-solved by the robust path ------------------

#: Clarabel's answer on Example 4.1's [1, 1.23] at each margin, shared by the fallback tests below:
#: each of them asks it for the same program (about 10 s of CPU a solve); what they test is the chain.
_CLARABEL_1_123: dict = {}


@pytest.fixture
def clarabel_once(monkeypatch):
    """Clarabel (the robust path's cvxpy solve) answers Example 4.1 on [1, 1.23] once per margin."""
    from delaysyn.solvers import cvxpy_backend

    real = cvxpy_backend.solve

    def solve(*args, **kwargs):
        key = (kwargs["margin"], kwargs["solver"], len(args[1]))
        if key not in _CLARABEL_1_123:
            _CLARABEL_1_123[key] = real(*args, **kwargs)
        out = _CLARABEL_1_123[key]
        return dataclasses.replace(out, values=dict(out.values), duals=dict(out.duals))

    monkeypatch.setattr(cvxpy_backend, "solve", solve)
    return real


def test_mistuned_fast_solver_falls_back_to_clarabel(ex41, monkeypatch, clarabel_once) -> None:
    monkeypatch.setattr(chain, "AUTO_ORDER", ("IPM", "CLARABEL"))  # the robust path alone
    res = delaysyn.analysis.analyse(ex41, 1.0, 1.23, conservatism=False, ipm_options=ipm.Options(max_iter=3))
    assert res.status == "certified" and res.solver["name"] == "CLARABEL"
    assert res.solver["fallback_used"] is True
    assert res.solver["tried"][0]["name"] == "IPM" and res.solver["tried"][0]["verdict"] != "certified"
    assert res.gamma == pytest.approx(REFERENCE["4.1 [1, 1.23]"], rel=1e-5)


def _lying(transform):
    real = ipm_backend.solve_affine

    def fake(*args, **kwargs):
        out = real(*args, **kwargs)
        out.values = transform(out.values)
        out.gap = 0.0
        return out

    return fake


def test_a_fast_solve_with_a_violated_lmi_is_re_solved(ex41, monkeypatch, clarabel_once) -> None:
    monkeypatch.setattr(ipm_backend, "solve_affine", _lying(lambda v: {**v, "mu": v["mu"] * 0.9}))
    monkeypatch.setattr(chain, "AUTO_ORDER", ("IPM", "CLARABEL"))  # the robust path alone
    res = delaysyn.analysis.analyse(ex41, 1.0, 1.23, conservatism=False)
    assert [t["verdict"] for t in res.solver["tried"]][:2] == ["unverified", "unverified"]
    assert res.status == "certified" and res.solver["name"] == "CLARABEL"
    # forced, with no fallback, the same lie is reported as such
    res = delaysyn.analysis.analyse(ex41, 1.0, 1.23, solver="IPM", conservatism=False)
    assert res.status == "unverified" and res.gamma is None


def test_an_inaccurate_fast_result_is_replaced_but_kept_if_the_robust_path_fails(
    ex41, monkeypatch, clarabel_once
) -> None:
    from delaysyn.solvers import cvxpy_backend

    real = ipm_backend.solve_affine

    def inaccurate(*args, **kwargs):
        out = real(*args, **kwargs)
        out.gap = 1e-3
        return out

    monkeypatch.setattr(ipm_backend, "solve_affine", inaccurate)
    monkeypatch.setattr(chain, "AUTO_ORDER", ("IPM", "CLARABEL"))  # the robust path alone
    res = delaysyn.analysis.analyse(ex41, 1.0, 1.23, conservatism=False)
    assert res.solver["name"] == "CLARABEL" and res.solver["tried"][0]["verdict"] == "certified_inaccurate"

    import cvxpy as cp

    def broken(self, *args, **kwargs):
        raise cp.error.SolverError("deliberately broken solver")

    monkeypatch.setattr(cvxpy_backend, "solve", clarabel_once)  # (not the shared answer: the real solve)
    monkeypatch.setattr(cp.Problem, "solve", broken)
    res = delaysyn.analysis.analyse(ex41, 1.0, 1.23, conservatism=False)
    assert res.status == "certified" and res.solver["name"] == "IPM"  # still a valid certificate
    assert res.solver["gap"] == 1e-3


def test_solver_chain() -> None:
    assert sdp.solver_chain("clarabel") == ["CLARABEL"]
    assert sdp.solver_chain("IPM") == ["IPM"]
    chain = sdp.solver_chain(None)
    assert chain[0] == "IPM" and "CLARABEL" in chain


def test_direct_path_has_no_auxiliary_unknowns(ex41) -> None:
    res = delaysyn.analysis.analyse(ex41, 0.98, 1.25, conservatism=False)
    # P (18 x 18), Q1, R1, Q2, R2 (2 x 2 symmetric), Y (2 x 2) and mu
    assert res.sdp["n_vars"] == 171 + 4 * 3 + 4 + 1
    assert res.sdp["lmi_sizes"]["(35)"] == 51  # every direction of G kept: 3 x 2 + (7 + 7 + 7) x 2 + 1 + 2


def test_gamma_check_with_the_fast_path(ex41) -> None:
    res = delaysyn.analysis.analyse(ex41, 0.98, 1.25, gamma=0.552, conservatism=False)
    assert res.status == "certified" and res.solver["name"] == "IPM"
    res = delaysyn.analysis.analyse(ex41, 0.98, 1.25, gamma=0.55, conservatism=False)
    assert res.status != "certified"


def test_the_ipm_finds_a_feasible_point_where_the_optimal_slack_is_singular() -> None:
    """A 3 x 3 LMI in 2 unknowns whose F(x*) is singular: the method must still record a point
    with F(x) >= 0 exactly (a step rule that leaves a primal residual above the slack's smallest
    eigenvalue never does, and ends without a feasible point)."""
    c = np.array([-12.874000000000002, 5.162])
    F0 = [np.array([[5.910000000000001, 3.19, 2.5199999999999996], [3.19, 7.6899999999999995, -1.44],
                    [2.5199999999999996, -1.44, 7.21]])]  # fmt: skip
    F = [np.array([[[0.2, -0.1, -0.3], [-0.1, -2.0, 0.6], [-0.3, 0.6, -0.8]],
                   [[1.2, 0.2, 0.0], [0.2, -0.4, -0.7], [0.0, -0.7, 0.6]]])]  # fmt: skip
    res = ipm.solve_lmi(c, F0, F)
    assert res.status == "optimal" and res.feasible
    assert np.linalg.eigvalsh(F0[0] + np.tensordot(res.x, F[0], 1))[0] >= 0
    import cvxpy as cp

    x = cp.Variable(2)
    lmi = F0[0] + x[0] * F[0][0] + x[1] * F[0][1]
    ref = cp.Problem(cp.Minimize(c @ x), [(lmi + lmi.T) / 2 >> 0]).solve(solver="CLARABEL")
    assert res.primal == pytest.approx(ref, rel=1e-6)

