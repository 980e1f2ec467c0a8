"""Synthesis: Theorem 2 (47)-(50), Algorithm 1 (64)-(71) and ``synthesise`` on Example 4.2.

The paper's Table 3 values (0.36657 ... 0.3498) are not reproducible from its
printed data (76)-(79): the feedthrough D2 = [0.1; 0.2] alone gives the floor
||D2|| = 0.223607, and Theorem 1 certifies about 0.22361 for each Table 3 gain.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from delaysyn import certificate
from delaysyn.analysis import analyse
from delaysyn.decomposition import decompose
from delaysyn.errors import DelaysynError
from delaysyn.lmi import algorithm1 as alg
from delaysyn.lmi import theorem1 as th1
from delaysyn.lmi import theorem2 as th2
from delaysyn.lmi.closed_loop import closed_loop
from delaysyn.lmi.supply import SupplyMatrices, supply_matrices
from delaysyn.model import Problem, Supply
from delaysyn.problem import load_problem
from delaysyn.programs import supply_setup
from delaysyn.solvers import SolverOptions
from delaysyn.synthesis import solve_theorem2, synthesise
from tests.handmade import decomposition_41

ROOT = Path(__file__).resolve().parents[1]
EX42 = ROOT / "problems" / "example_4_2.yaml"
EX42_NF = ROOT / "problems" / "example_4_2_no_feedthrough.yaml"
D2_FLOOR = float(np.hypot(0.1, 0.2))  # ||D2|| = 0.223607
PAPER_K = np.array([[0.6505, -2.6021]])


@pytest.fixture(scope="module")
def ex42():
    pb = load_problem(EX42)
    return pb, decompose(pb, pb.r1, pb.r2)


@pytest.fixture(scope="module")
def ex42_synthesis(ex42):
    pb, dec = ex42
    return synthesise(pb, method="algorithm1", alpha3=0.5, decomposition=dec)


# -- Theorem 2 implies Theorem 1 --------------------------------------------------------------
def random_problem(r1: float, r2: float, seed: int) -> tuple[Problem, object]:
    """A random stabilisable system with Example 4.1's basis on [r1, r2] (all three delay cases)."""
    rng = np.random.default_rng(seed)
    n, p, q, m = 2, 1, 1, 2
    coeffs = {
        "A2": rng.normal(size=(n, 7 * n)) * 0.1,
        "B2": rng.normal(size=(n, 7 * p)) * 0.1,
        "C2": rng.normal(size=(m, 7 * n)) * 0.1,
        "B5": rng.normal(size=(m, 7 * p)) * 0.1,
    }
    pb = Problem(
        name="random", r1=r1, r2=r2, n=n, p=p, q=q, m=m,
        A1=np.array([[0.3, 1.0], [0.0, -0.5]]) + 0.1 * rng.normal(size=(n, n)),
        B1=np.array([[0.0], [1.0]]), C1=rng.normal(size=(m, n)), B4=rng.normal(size=(m, p)) * 0.1,
        D1=rng.normal(size=(n, q)), D2=rng.normal(size=(m, q)) * 0.1, kernels={}, supply=Supply("l2_gain"),
        K=np.zeros((p, n)),
    )  # fmt: skip
    return pb, decomposition_41(r1, r2, coeffs)


@pytest.mark.parametrize("which", ["example_4_2", "r1_zero", "constant_delay"])
def test_theorem2_point_satisfies_theorem1(which: str, tmp_path: Path) -> None:
    """A random feasible point of (47)-(49) gives, with K = V X^-1, P = (I kron W) P' (I kron W), ...,
    a point of (33)-(35): Theorem 2 implies Theorem 1, checked by the numpy certificate.
    One problem per delay case: general, r1 = 0, r1 = r2."""
    import cvxpy as cp

    from delaysyn.solvers import cvxpy_backend as sdp

    if which == "r1_zero":
        path = tmp_path / "r1_zero.yaml"
        path.write_text(R1_ZERO)
    else:
        path = ROOT / "problems" / f"{which}.yaml"
    pb = load_problem(path)
    cl = closed_loop(pb, decompose(pb, pb.r1, pb.r2))
    rng = np.random.default_rng(7)
    a = th2.alpha_vector(cl.layout, {th2.hat3(cl.layout): 0.5, 1: 0.1 * rng.normal()})
    J = supply_matrices(pb.supply, pb.m, pb.q, 1.0)  # a fixed L2-gain level gamma = 1
    V = th2.make_cvx_variables(cl)
    conds = th2.conditions(cl, th1.variables_from(V), V["X"], V["V"], J, a)
    # a random linear objective over a bounded X and V: a "random" feasible point, not the optimum
    C = rng.normal(size=(pb.n, pb.n))
    obj = cp.trace((C + C.T) @ V["X"]) + rng.normal() * cp.sum(V["V"])
    extra = [V["X"] << 10 * np.eye(pb.n), cp.abs(V["V"]) <= 10]
    out = sdp.solve(V, conds, obj, margin=1e-4, extra_constraints=extra)
    assert out.values, out.status
    cert2 = certificate.check(
        lambda vals: th2.conditions(cl, th1.variables_from(vals), vals["X"], vals["V"], J, a), out.values
    )
    assert cert2.ok, cert2.margins
    K, vals = th2.theorem1_point(cl, out.values)
    cert1 = certificate.check(lambda v: th1.conditions(cl, K, th1.variables_from(v), J), vals)
    assert cert1.ok, cert1.margins
    assert cert1.margins["(35)"] > 0


def test_alpha_indexing() -> None:
    """alpha is indexed 1-based over the reduced state-type n-blocks of (24); 3hat = 3 or 2."""
    for (r1, r2), h in (((0.3, 0.6), 3), ((0.0, 0.5), 2), ((0.5, 0.5), 2)):
        pb, dec = random_problem(r1, r2, seed=1)
        lay = closed_loop(pb, dec).layout
        assert th2.hat3(lay) == h
        a = th2.alpha_vector(lay, None)
        assert a[h - 1] == th2.DEFAULT_ALPHA3 and np.count_nonzero(a) == 1
        assert a.size * pb.n + lay.dim("w") == lay.reduced_size
        with pytest.raises(DelaysynError, match="out of range"):
            th2.alpha_vector(lay, {a.size + 1: 1.0})


def test_split_64_is_35() -> None:
    """(64): Sy(bold-P' Gamma(K)) + Phi_hat(K) equals (35) for numeric values."""
    pb, dec = random_problem(0.3, 0.6, seed=5)
    cl = closed_loop(pb, dec)
    rng = np.random.default_rng(2)
    vals = {}
    for name, (r, c, symmetric) in th1.variable_shapes(cl).items():
        X = rng.normal(size=(r, c))
        vals[name] = (X + X.T) / 2 if symmetric else X
    v = th1.variables_from(vals)
    K = rng.normal(size=(pb.p, pb.n))
    J = SupplyMatrices(-np.eye(2), np.eye(2), rng.normal(size=(2, 1)), np.eye(1) * 0.3, 2, 1)
    G = th2.bold_P(cl, vals["P"], J.m)
    split = alg.phi_hat(cl, K, v, J) + (lambda M: M + M.T)(G.T @ alg.gamma_row(cl, K, J.m))
    assert np.allclose(split, th1.lmi_35(cl, K, v, J), atol=1e-12)


# -- Example 4.2 ------------------------------------------------------------------------------
def test_paper_gain_is_at_the_feedthrough_floor(ex42) -> None:
    pb, dec = ex42
    res = analyse(pb, K=PAPER_K, decomposition=dec)
    assert res.status == "certified"
    assert abs(res.gamma - 0.22361) < 1e-4
    assert res.gamma >= D2_FLOOR - 1e-6


def test_example_4_2_synthesis(ex42, ex42_synthesis) -> None:
    pb, dec = ex42
    res = ex42_synthesis
    print("Theorem 2:", res.theorem2["gamma_theorem2"], "Theorem 1 at its K:", res.theorem2["gamma"])
    print("iterations:", [(r["iteration"], r["gamma"]) for r in res.iterations], "final:", res.gamma, res.K)
    assert res.status == "certified" and res.final is not None and res.final.certified
    assert res.gamma <= 0.2237
    assert res.gamma >= D2_FLOOR - 1e-6
    assert res.theorem2["status"] == "certified"
    assert res.theorem2["alpha"][3] == 0.5 and sum(abs(x) for x in res.theorem2["alpha"].values()) == 0.5
    assert abs(res.theorem2["gamma_theorem2"] - 0.22442) < 2e-4
    # the JSON and CSV views
    json.dumps(res.to_dict(), allow_nan=False)
    rows = res.iteration_rows()
    assert rows[0]["iteration"] == 0 and "K_0_1" in rows[0]


def test_zero_gain_fails_synthesised_gain_passes(ex42, ex42_synthesis) -> None:
    pb, dec = ex42
    assert analyse(pb, K=np.zeros((1, 2)), decomposition=dec).status != "certified"
    assert analyse(pb, K=ex42_synthesis.K, decomposition=dec).status == "certified"


def test_algorithm1_lowers_gamma_monotonically() -> None:
    """Without feedthrough, Algorithm 1 lowers gamma strictly at every step, each iterate certified."""
    pb = load_problem(EX42_NF)
    seen = []
    res = synthesise(pb, method="algorithm1", iterations=3, gamma_tol=0.0, callback=seen.append)
    t2 = res.theorem2
    seq = [t2["gamma"]] + [r["gamma"] for r in res.iterations]
    print("Theorem 2 bound:", t2["gamma_theorem2"], "Theorem 1 at Theorem 2's K, then iterates:", seq)
    print("final analysis:", res.gamma, "K:", res.K)
    assert len(seen) == len(res.iterations) == 3
    assert all(r["certified"] for r in res.iterations)
    assert seq[0] < t2["gamma_theorem2"]
    assert all(b < a for a, b in zip(seq, seq[1:], strict=False))
    assert res.status == "certified" and res.gamma <= seq[-1] + 1e-9


# -- the degenerate delay cases and an infeasible problem -----------------------------------
R1_ZERO = """
name: r1_zero_input
delay: {r1: 0, r2: 0.5}
system:
  A1: [[0.2, 0.5], [0, -1]]
  A2:
    - ["0.2*exp(tau)", 0]
    - [0.1, "-0.3*cos(tau)"]
  B1: [[0], [1]]
  B2:
    - [0]
    - ["0.1*exp(tau)"]
  D1: [[0.1], [0.2]]
  C1: [[1, 0], [0, 0.5]]
  B4: [[0], [0.1]]
  D2: [[0.05], [0]]
supply: {type: l2_gain}
"""

UNREACHABLE = """
name: unreachable_unstable
delay: {r1: 0.2, r2: 0.5}
system:
  A1: [[1, 0], [0, -1]]
  A2:
    - [0, 0]
    - [0, "0.1*exp(tau)"]
  B1: [[0], [1]]
  D1: [[0.1], [0.2]]
  C1: [[1, 0], [0, 1]]
  D2: [[0], [0]]
supply: {type: l2_gain}
"""


def test_degenerate_delay_cases(tmp_path: Path) -> None:
    (tmp_path / "r1_zero.yaml").write_text(R1_ZERO)
    for path, case in (
        (tmp_path / "r1_zero.yaml", "r1=0"),
        (ROOT / "problems" / "constant_delay.yaml", "r1=r2"),
    ):
        pb = load_problem(path)
        res = synthesise(pb, iterations=2)
        assert res.case == case
        assert res.status == "certified", (path, res.stop)
        assert res.theorem2["hat3"] == 2
        assert res.gamma <= res.theorem2["gamma"] + 1e-9


def test_unreachable_unstable_mode_is_infeasible(tmp_path: Path) -> None:
    (tmp_path / "u.yaml").write_text(UNREACHABLE)
    pb = load_problem(tmp_path / "u.yaml")
    res = synthesise(pb, alpha_search=True, iterations=2)
    assert res.status == "infeasible"
    assert res.K is None and res.gamma is None and res.iterations == []
    assert len(res.theorem2["tried"]) == 6  # the given alpha_3 = 0.5, then the other five grid values
    json.dumps(res.to_dict(), allow_nan=False)


def test_settings_from_problem_and_keywords(ex42) -> None:
    from dataclasses import asdict

    from delaysyn.options import DEFAULTS, SynthesisOptions

    pb, _ = ex42
    s = asdict(SynthesisOptions.resolve(pb, rho1=0.5))
    assert s["alpha"] == {3: 0.5} and s["rho1"] == 0.5 and s["rho2"] == DEFAULTS["rho2"]


def test_solve_theorem2_reports_infeasible_without_exception(tmp_path: Path) -> None:
    (tmp_path / "u.yaml").write_text(UNREACHABLE)
    pb = load_problem(tmp_path / "u.yaml")
    cl = closed_loop(pb, decompose(pb, pb.r1, pb.r2))
    supply = supply_setup(pb, cl.layout)
    assert supply.minimise and (supply.m_eff, supply.q) == (pb.m, pb.q)  # the set-up of this test
    res = solve_theorem2(cl, supply, th2.alpha_vector(cl.layout), SolverOptions("CLARABEL", 1e-7))
    assert res["status"] != "certified"


def test_the_default_steps_depend_on_the_method() -> None:
    from delaysyn.options import ITERATIONS, SynthesisOptions

    pb = load_problem(EX42)
    assert SynthesisOptions.resolve(pb).iterations == ITERATIONS["direct"] == 50
    assert SynthesisOptions.resolve(pb, method="algorithm1").iterations == ITERATIONS["algorithm1"] == 20
    assert SynthesisOptions.resolve(pb, method="algorithm1", iterations=7).iterations == 7
    assert SynthesisOptions.resolve(pb, iterations=0).iterations == 0
