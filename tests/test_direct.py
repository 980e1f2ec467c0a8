"""The direct method: the dual gradient of gamma*(K), the descent, its starts and its reports.

gamma*(K) is the optimal value of Theorem 1's SDP (33)-(35) at a fixed gain; its gradient
comes from the dual matrix of (35) (envelope theorem, :mod:`delaysyn.direct`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from delaysyn import ipm
from delaysyn.decomposition import decompose
from delaysyn.direct import Objective
from delaysyn.problem import load_problem
from delaysyn.synthesis import make_context, synthesise
from tests.test_synthesis import UNREACHABLE as _UNREACHABLE

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
EX42 = PROBLEMS / "example_4_2.yaml"
EX42_NF = PROBLEMS / "example_4_2_no_feedthrough.yaml"
THREE = PROBLEMS / "three_state_two_input.yaml"
D2_FLOOR = float(np.hypot(0.1, 0.2))  # ||D2|| = 0.2236068 of Example 4.2 as printed


def _objective(path: Path, ipm_options: ipm.Options | None = None) -> Objective:
    pb = load_problem(path)
    ctx = make_context(pb, None, None, None, None, decompose(pb, pb.r1, pb.r2))
    return Objective(pb, ctx.dec, ctx.cl, ctx.J_of, ctx.solver, ctx.margin, ipm_options=ipm_options)


@pytest.mark.parametrize(
    ("path", "K"),
    [(EX42_NF, [[0.6505, -2.6021]]), (THREE, [[-2.0, -1.0, 0.0], [0.0, -1.0, -2.0]])],
    ids=["example_4_2_no_feedthrough", "three_state_two_input"],
)
def test_dual_gradient_matches_central_differences(path: Path, K: list, monkeypatch) -> None:
    """d mu*/dK = <Z_(35), d(35)/dK> agrees with central differences of mu*(K) = gamma*(K)^2.

    The solves are tightened (tol_gap 1e-10) so that the differences are not
    dominated by the solver's accuracy; the relative error is ||fd - grad|| / ||grad||.  The
    step h = 5e-4 keeps the differences' own truncation error below the test's 1e-4: measured on
    Example 4.2 without feedthrough, their distance to the gradient is 4.1e-4, 1.8e-4, 1.0e-4 and
    1.9e-5 at h = 4e-3, 2e-3, 1e-3 and 5e-4 (it falls with h: the gradient is what they converge to).
    """
    f = _objective(path, ipm.Options(tol_gap=1e-10, stall=10, max_iter=120))
    K0 = np.array(K)
    p0 = f(K0)
    assert p0.certified and p0.grad is not None
    h = 5e-4
    fd = np.zeros_like(K0)
    for idx in np.ndindex(K0.shape):
        E = np.zeros_like(K0)
        E[idx] = h
        up, down = f(K0 + E), f(K0 - E)
        assert up.certified and down.certified
        fd[idx] = (up.mu - down.mu) / (2 * h)
    err = np.linalg.norm(fd - p0.grad) / np.linalg.norm(p0.grad)
    print(path.name, "gradient", p0.grad.tolist(), "differences", fd.tolist(), "relative error", err)
    assert err <= 1e-4


def _check_descent(res) -> None:
    """Every accepted step is certified and no step raises gamma (per start)."""
    assert res.method == "direct" and res.status == "certified"
    assert all(r["certified"] for r in res.iterations)
    for s in {r["start"] for r in res.iterations}:
        seq = [st["gamma"] for st in res.starts if st["source"] == s]
        seq += [r["gamma"] for r in res.iterations if r["start"] == s]
        assert all(b <= a for a, b in zip(seq, seq[1:], strict=False)), (s, seq)
    assert res.gammas == sorted(res.gammas, reverse=True)
    assert abs(res.gamma - res.gammas[-1]) <= 1e-5 * res.gamma  # the final fresh analysis agrees


def test_direct_example_4_2_no_feedthrough() -> None:
    """Example 4.2 with D2 = 0: gamma <= 0.00389 (Algorithm 1's default: 0.0040574), each step certified."""
    pb = load_problem(EX42_NF)
    seen = []
    res = synthesise(pb, conservatism=False, callback=seen.append)
    print("gamma", res.gamma, "K", res.K, "gammas", res.gammas, "stop", res.stop, "timing", res.timing)
    _check_descent(res)
    assert res.gamma <= 0.00389
    assert {r["phase"] for r in seen} == {"theorem2", "start", "iteration"}
    assert res.start["source"] in {s["source"] for s in res.starts}


def test_direct_example_4_2_as_printed() -> None:
    """Example 4.2 with its feedthrough D2: gamma <= 0.223610, just above the floor ||D2|| = 0.2236068."""
    pb = load_problem(EX42)
    res = synthesise(pb, iterations=8)
    print("gamma", res.gamma, "K", res.K, "stop", res.stop, "lower bound", res.final.conservatism)
    _check_descent(res)
    assert D2_FLOOR - 1e-7 <= res.gamma <= 0.223610
    cons = res.final.conservatism
    assert cons["gamma_lower"] <= res.gamma and cons["ratio"] >= 1.0


def test_direct_beats_algorithm1_on_three_states_two_inputs() -> None:
    """On a 3-state, 2-input problem of our own the direct method beats Algorithm 1 by >= 2%."""
    pb = load_problem(THREE)
    dec = decompose(pb, pb.r1, pb.r2)
    alg1 = synthesise(pb, method="algorithm1", decomposition=dec, conservatism=False)
    direct = synthesise(pb, decomposition=dec, conservatism=False)
    print("Algorithm 1", alg1.gamma, alg1.K, "direct", direct.gamma, direct.K)
    assert alg1.status == "certified"
    _check_descent(direct)
    assert direct.gamma <= 0.98 * alg1.gamma


# x1' = x1 is reached by neither B1 nor B2 (tests/test_synthesis.py's system, with a B2 added)
UNREACHABLE = _UNREACHABLE.replace(
    "  B1: [[0], [1]]\n", '  B1: [[0], [1]]\n  B2:\n    - [0]\n    - ["0.1*exp(tau)"]\n'
)


def test_direct_unstabilisable_is_infeasible_quickly(tmp_path: Path, monkeypatch) -> None:
    """x1' = x1 is reached by neither B1 nor B2: `synthesise` ends infeasible (exit 1), no traceback.

    "Quickly" is counted in SDP solves, not seconds: Theorem 2 at the given alpha and on its grid,
    the analysis of the zero gain, and no iteration (measured: 7 programs, 33 solves along the chain
    of backends).
    """
    from click.testing import CliRunner

    from delaysyn.cli import main
    from delaysyn.solvers import chain

    solves = []
    real = chain._solve_once
    monkeypatch.setattr(chain, "_solve_once", lambda *a, **k: solves.append(a[0].name) or real(*a, **k))
    path, out, log = tmp_path / "u.yaml", tmp_path / "u.json", tmp_path / "u.csv"
    path.write_text(UNREACHABLE)
    res = CliRunner().invoke(main, ["synthesise", str(path), "-o", str(out), "--log", str(log)])
    assert res.exit_code == 1, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    data = json.loads(out.read_text())
    assert data["status"] == "infeasible" and data["K"] is None and data["method"] == "direct"
    assert data["theorem2"]["status"] != "certified" and data["iterations"] == []
    assert 0 < len(solves) <= 50, solves


def test_json_and_log_say_which_start_won(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from delaysyn.cli import main

    out, log = tmp_path / "s.json", tmp_path / "s.csv"
    args = ["synthesise", str(PROBLEMS / "constant_delay.yaml"), "-o", str(out), "--log", str(log)]
    res = CliRunner().invoke(main, [*args, "--iterations", "2"])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    won = data["start"]["source"]
    assert won in [s["source"] for s in data["starts"]] and data["gammas"][0] == data["start"]["gamma"]
    assert data["final"]["conservatism"]["ratio"] >= 1.0
    lines = log.read_text().splitlines()
    header = lines[0].split(",")
    assert {"start", "won"} <= set(header)
    rows = [dict(zip(header, line.split(","), strict=True)) for line in lines[1:]]
    assert {r["start"] for r in rows if r["won"] == "True"} == {won}
    assert "lower bound" in res.output and "won" in res.output


@pytest.mark.parametrize(
    ("section", "field"),
    [("{rho1: abc}", "synthesis.rho1"), ("{iteratons: 3}", "synthesis.iteratons"),
     ("{method: fast}", "synthesis.method"), ("{starts: 0}", "synthesis.starts")],
)  # fmt: skip
def test_synthesis_section_is_validated(tmp_path: Path, section: str, field: str) -> None:
    from click.testing import CliRunner

    from delaysyn.cli import main

    text = (PROBLEMS / "constant_delay.yaml").read_text() + f"\nsynthesis: {section}\n"
    path = tmp_path / "p.yaml"
    path.write_text(text)
    res = CliRunner().invoke(main, ["synthesise", str(path)])
    assert res.exit_code == 2
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and field in lines[0], res.output


def test_time_limit_keeps_the_best_certified_start() -> None:
    pb = load_problem(PROBLEMS / "constant_delay.yaml")
    res = synthesise(pb, time_limit=1e-3, conservatism=False)
    assert res.status == "certified" and res.stop == "time limit" and res.iterations == []
    assert res.gamma == pytest.approx(res.start["gamma"], rel=1e-6)


def test_the_descents_probe_every_start_then_continue_the_best(monkeypatch) -> None:
    """Two starts, 10 steps: 3 from each, then the one that ended lowest continues for 7 more."""
    from types import SimpleNamespace

    from delaysyn import synthesis_direct as sd
    from delaysyn.direct import Descent

    calls: list[tuple[float, int]] = []

    def fake_descend(f, start, *, iterations, callback=None):
        calls.append((start.mu, iterations))
        rows = [{"iteration": i + 1, "K": start.K, "gamma": start.gamma} for i in range(iterations)]
        for row in rows:
            callback(row)
        end = SimpleNamespace(mu=start.mu / (2.0 if start.mu == 4.0 else 1.1), K=start.K, gamma=start.gamma)
        return Descent(best=end, rows=rows, stop="maximum number of iterations")

    monkeypatch.setattr(sd, "descend", fake_descend)
    offered: list = []
    reported: list = []
    ctx = SimpleNamespace(minimise=True, time_left=lambda: None,
                          best=SimpleNamespace(offer=lambda *a: offered.append(a)))  # fmt: skip
    fs = lambda degree: SimpleNamespace(deadline=None)  # noqa: E731
    a = SimpleNamespace(mu=3.0, K=np.zeros((1, 1)), gamma=1.7)  # the better start
    b = SimpleNamespace(mu=4.0, K=np.ones((1, 1)), gamma=2.0)  # the faster descent
    options = SimpleNamespace(iterations=10)
    rows, runs = sd._descents(ctx, fs, [("a", a, 0), ("b", b, 0)], options, reported.append)
    assert calls == [(3.0, 3), (4.0, 3), (2.0, 7)]
    assert [r["iteration"] for r in rows if r["start"] == "b"] == list(range(1, 11))
    assert [r["iteration"] for r in reported if r["start"] == "b"][-1] == 10
    assert runs[1][3].best.mu < runs[0][3].best.mu and len(offered) == 13
