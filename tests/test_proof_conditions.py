"""The independent checker's conditions against the solver's, entrywise, in every delay structure.

``delaysyn.proof.conditions`` is rebuilt from docs/derivation.md in ball arithmetic without the
solver's code; here it is compared with ``delaysyn.lmi.theorem1.conditions`` on random decision
matrices and a random gain: the same names in the same order, and the midpoints within 1e-12
(relative to the matrix's largest entry) of the solver's floating-point matrices.
"""

from __future__ import annotations

import dataclasses
import functools
import subprocess
import sys

import numpy as np
import pytest
from flint import arb, arb_mat

from delaysyn.decomposition import decompose
from delaysyn.lmi import theorem1 as th1
from delaysyn.lmi.closed_loop import closed_loop
from delaysyn.lmi.supply import supply_matrices
from delaysyn.model import Problem, Supply
from delaysyn.problem import load_problem, load_problem_text
from delaysyn.proof import balls as B
from delaysyn.proof import closed_loop as proof_loop
from delaysyn.proof.certificate_file import FORMAT, Certificate, CertSegment
from delaysyn.proof.conditions import conditions
from tests.test_theorem1_segments import CASES, problem_text, random_values

RTOL = 1e-12


def certificate_from(pb: Problem, cl, values: dict[str, np.ndarray], K: np.ndarray, mu: float | None):
    """The certificate of ``values`` and ``K`` on the closed loop ``cl`` (what analyse saves)."""
    factors = [*cl.fixed, *([cl.far] if cl.far is not None else [])]
    segs = []
    for sf in factors:
        seg = sf.seg
        kind = "variable" if sf is cl.far else "fixed"
        segs.append(CertSegment(kind, seg.a, seg.b, tuple(map(str, seg.f)), tuple(map(str, seg.phi)),
                                sf.S, sf.T, seg.M, seg.f_a, seg.f_b, dict(seg.coeffs)))  # fmt: skip
    meta = {"format": FORMAT, "r1": cl.dec.r1, "r2": cl.dec.r2, "supply": pb.supply.kind, "segments": []}
    return Certificate(values=dict(values), mu=mu, K=K, meta=meta, segments=tuple(segs))


def solver_weights(cl) -> dict:
    """The Lemma weights W = L L' that the solver's LMIs use (identity where L is None)."""
    factors = [*cl.fixed, *([cl.far] if cl.far is not None else [])]
    return {"W": [None if sf.L is None else sf.L @ sf.L.T for sf in factors]}


def solver_supply(pb: Problem, cl, mu: float):
    q = cl.layout.dim("w")
    return supply_matrices(pb.supply, pb.m if q else 0, q, mu)


def compare(pb: Problem, cl, seed: int, weights=None) -> None:
    """Random unknowns and gain: the checker's conditions equal the solver's."""
    rng = np.random.default_rng(seed)
    values = random_values(rng, cl)
    K = rng.normal(size=(pb.p, pb.n))
    mu = 2.3
    theirs = th1.conditions(cl, K, th1.variables_from(values), solver_supply(pb, cl, mu))
    ours = conditions(
        pb, certificate_from(pb, cl, values, K, mu), solver_weights(cl) if weights is None else weights
    )
    assert list(ours) == list(theirs)
    for name, (M, sign) in ours.items():
        S, s = theirs[name]
        assert sign == s, name
        S = np.asarray(S, dtype=float)
        mid = B.mid(M)
        assert mid.shape == S.shape, name
        err = np.abs(mid - S).max(initial=0.0)
        assert err <= RTOL * max(1.0, np.abs(S).max(initial=0.0)), f"{name}: {err:.3g}"
        assert B.rad(M).max(initial=0.0) <= 1e-20 * max(1.0, np.abs(S).max(initial=0.0)), name


@pytest.mark.parametrize("case", list(CASES))
def test_segments_and_point_delays(case: str) -> None:
    pb = load_problem_text(problem_text(case, 3))
    cl = closed_loop(pb, decompose(pb))
    compare(pb, cl, 11)


@functools.cache
def example_4_2(r1: float, r2: float):
    pb = load_problem("problems/example_4_2.yaml")
    return pb, decompose(pb, r1, r2)


def _supplies(m: int, q: int) -> dict[str, Supply]:
    rng = np.random.default_rng(5)
    J1 = -(np.eye(m) + 0.1 * rng.normal(size=(m, m)) @ rng.normal(size=(m, m)).T)
    return {
        "l2_gain": Supply("l2_gain"),
        "passivity": Supply("passivity", J1=-0.1 * np.eye(m), Jt=np.zeros((m, m)), J2=np.eye(m, q),
                            J3=np.zeros((q, q))),
        "general": Supply("general", J1=J1, Jt=rng.normal(size=(m, m)), J2=rng.normal(size=(m, q)),
                          J3=rng.normal(size=(q, q)) + 2 * np.eye(q)),
    }  # fmt: skip


@pytest.mark.parametrize("interval", [(0.5, 1.0), (0.0, 1.0), (0.7, 0.7)], ids=["general", "r1=0", "r1=r2"])
@pytest.mark.parametrize("kind", ["l2_gain", "passivity", "general"])
def test_paper_model_every_case_and_supply(interval: tuple[float, float], kind: str) -> None:
    pb0, dec = example_4_2(*interval)
    pb = dataclasses.replace(pb0, supply=_supplies(pb0.m, pb0.q)[kind])
    compare(pb, closed_loop(pb, dec), 7)


KERNEL = [["0.5*exp(tau)", 0], [0.1, "sin(3*tau) - 0.2"]]


@pytest.mark.parametrize(
    "sizes",
    [
        {"D1": [[1], [0.5]]},  # m = 0: the L2 gain is 0, only stability
        {"C1": [[1, 0]], "B4": [[0.2]]},  # q = 0
        {"D1": [[1], [0.5]], "C1": [[1, 0]], "C2": [["exp(tau)", 0]], "D2": [[0.3]]},
    ],
    ids=["m=0", "q=0", "m=q=1"],
)
def test_without_output_or_disturbance(sizes: dict) -> None:
    pb = Problem.from_matrices("sizes", A1=[[-2, 0.3], [0.1, -1]], A2=KERNEL, B1=[[0], [1]],
                               B2=[["0.1*tau"], [0.2]], r1=0.2, r2=0.6, **sizes)  # fmt: skip
    compare(pb, closed_loop(pb, decompose(pb)), 2)


def test_no_input() -> None:
    pb = Problem.from_matrices("p0", A1=[[-2, 0.3], [0.1, -1]], A2=KERNEL, D1=[[1], [0]], C1=[[1, 1]],
                               r1=0.3, r2=0.5)  # fmt: skip
    assert pb.p == 0
    compare(pb, closed_loop(pb, decompose(pb)), 4)


def test_a_swapped_permutation_is_detected(monkeypatch: pytest.MonkeyPatch) -> None:
    """The comparison has the power to see the unsound ordering of Lemma 6 (derivation.md)."""
    pb, dec = example_4_2(0.5, 1.0)

    def xi_order(self, names, s):  # zeta taken in xi's own ordering: the Kc permutation left out
        return B.vstack([self.E(name) for name in names])

    monkeypatch.setattr(proof_loop.Chi, "zeta", xi_order)
    with pytest.raises(AssertionError, match=r"\(35\)"):
        compare(pb, closed_loop(pb, dec), 7)


def _balls(X: np.ndarray) -> arb_mat:
    return B.mat(X)


def test_weights_enter_where_the_lemmas_use_them() -> None:
    """W on Lemma 5 and 6, Wt on (33), f(a), f(b) in F_hat, each against the solver's own pieces."""
    pb, dec = example_4_2(0.5, 1.0)
    cl = closed_loop(pb, dec)
    rng = np.random.default_rng(9)
    values = random_values(rng, cl)
    K = rng.normal(size=(pb.p, pb.n))
    cert = certificate_from(pb, cl, values, K, 1.7)
    base = conditions(pb, cert)
    near, far = cl.fixed[0], cl.far
    W0 = np.eye(near.s) + 0.01 * np.diag(rng.uniform(size=near.s))
    X = rng.normal(size=(far.s, far.s))
    W1 = np.eye(far.s) + 0.01 * (X @ X.T)
    Wt = np.eye(near.r) * 1.5
    fa = near.seg.f_a + 1e-3
    weights = {"W": [_balls(W0), _balls(W1)], "Wt": {0: _balls(Wt)}, "f_a": [[arb(v) for v in fa], None]}
    got = conditions(pb, cert, weights)
    # the solver's pieces: the Lemma terms' change, (33)'s block, and F_hat at the new f(a)
    lay, n = cl.layout, pb.n
    v = th1.variables_from(values)
    E1 = lay.E("xi1")
    d_lemma = -E1.T @ np.kron(W0 - np.eye(near.s), v.R1) @ E1
    Kc = np.kron(np.eye(2), th1.commutation(n, far.s))
    E23 = Kc.T @ np.vstack([lay.E("xi2"), lay.E("xi3")])
    d_lemma -= E23.T @ np.kron(th1.R2_block(v), W1 - np.eye(far.s)) @ E23
    seg_a = dataclasses.replace(near.seg, f_a=fa)
    cl_a = closed_loop(pb, dataclasses.replace(dec, near=seg_a))
    J = solver_supply(pb, cl, 1.7)
    d_fa = th1.lmi_35(cl_a, K, v, J) - th1.lmi_35(cl, K, v, J)
    T = lay.T
    d35 = np.zeros_like(d_fa)
    d35[: T.shape[1], : T.shape[1]] = T.T @ d_lemma @ T
    want = B.mid(base["(35)"][0]) + d35 + d_fa
    assert np.abs(B.mid(got["(35)"][0]) - want).max() <= RTOL * np.abs(want).max()
    d33 = np.zeros((n + cl.rho, n + cl.rho))
    d33[n : n + near.r * n, n : n + near.r * n] = np.kron(Wt - np.eye(near.r), v.Q1)
    want33 = B.mid(base["(33)"][0]) + d33
    assert np.abs(B.mid(got["(33)"][0]) - want33).max() <= RTOL * np.abs(want33).max()
    for name in base:
        if name not in ("(33)", "(35)"):
            assert np.array_equal(B.mid(got[name][0]), B.mid(base[name][0])), name


def test_precision_is_restored() -> None:
    from flint import ctx

    pb, dec = example_4_2(0.7, 0.7)
    cl = closed_loop(pb, dec)
    rng = np.random.default_rng(1)
    before = ctx.prec
    conditions(pb, certificate_from(pb, cl, random_values(rng, cl), np.zeros((1, 2)), 1.0))
    assert ctx.prec == before


def test_a_missing_matrix_is_named() -> None:
    from delaysyn.errors import DelaysynError

    pb, dec = example_4_2(0.5, 1.0)
    cl = closed_loop(pb, dec)
    values = random_values(np.random.default_rng(1), cl)
    del values["Y"]
    cert = dataclasses.replace(certificate_from(pb, cl, values, np.zeros((1, 2)), 1.0), file="c.npz")
    with pytest.raises(DelaysynError, match="c.npz: Y: missing"):
        conditions(pb, cert)
    values = random_values(np.random.default_rng(1), cl)
    values["P"] = values["P"][:-1, :-1]
    cert = dataclasses.replace(certificate_from(pb, cl, values, np.zeros((1, 2)), 1.0), file="c.npz")
    with pytest.raises(DelaysynError, match="c.npz: P: has shape"):
        conditions(pb, cert)


FORBIDDEN = ("delaysyn.lmi", "delaysyn.decomposition", "delaysyn.certificate", "delaysyn.ipm",
             "delaysyn.analysis", "delaysyn.solvers", "delaysyn.normalise", "delaysyn.programs")  # fmt: skip


def test_the_checker_imports_nothing_of_the_solver_path() -> None:
    code = (
        "import sys, delaysyn.proof, delaysyn.proof.conditions, delaysyn.proof.definite, "
        "delaysyn.proof.certificate_file, delaysyn.problem\n"
        "print('\\n'.join(m for m in sys.modules if m.startswith('delaysyn')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    loaded = out.split()
    assert "delaysyn.proof.conditions" in loaded
    bad = [m for m in loaded if m.startswith(FORBIDDEN)]
    assert not bad, bad


def test_a_point_delay_off_the_segment_ends_is_refused() -> None:
    from delaysyn.errors import DelaysynError

    pb = load_problem_text(problem_text("three fixed segments", 3))
    cl = closed_loop(pb, decompose(pb))
    rng = np.random.default_rng(1)
    cert = certificate_from(pb, cl, random_values(rng, cl), rng.normal(size=(1, 2)), 1.0)
    points = tuple(dataclasses.replace(pd, at=0.4) if pd.at is not None else pd for pd in pb.point_delays)
    with pytest.raises(DelaysynError, match="system.point_delays: the point delay at 0.4 is not the end"):
        conditions(dataclasses.replace(pb, point_delays=points), cert)
