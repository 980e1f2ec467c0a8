"""The time-domain simulation (`delaysyn simulate`) and the plots.

Acceptance: Example 4.2 with the paper's data (Section 4.2) decays (|x(10)| < 1e-2),
agrees with itself within 1e-4 between h = 1e-3 and h = 5e-4, and agrees with the
frequency response for a constant delay and a sinusoidal w (steady-state amplitude
within 1e-3 relative).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import delaysyn
from delaysyn.cli import main
from delaysyn.simulation import history_quadrature, l2_gain_estimate, simulate
from delaysyn.verification import ConstantDelayLoop, frequency_response
from delaysyn.verification.loop import closed_loop_kernels

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
K_42 = np.array([[0.6505, -2.6021]])
PAPER = {"delay": "0.75 + 0.25*cos(100*t)", "disturbance": "50*sin(10*t)*(t < 5)", "x0": [50, 30]}


@pytest.fixture(scope="module")
def ex42():
    return delaysyn.load_problem(PROBLEMS / "example_4_2.yaml")


@pytest.fixture(scope="module")
def paper_runs(ex42):
    return {
        h: simulate(ex42, PAPER["delay"], PAPER["disturbance"], x0=PAPER["x0"], t_end=10, h=h, K=K_42)
        for h in (1e-3, 5e-4, 2.5e-4)
    }


def test_paper_simulation_decays(paper_runs) -> None:
    sim = paper_runs[1e-3]
    assert np.linalg.norm(sim.x[-1]) < 1e-2  # acceptance (we get 9.4e-4)
    assert np.linalg.norm(sim.x[0]) == pytest.approx(np.hypot(50, 30))
    assert sim.r.min() >= 0.5 - 1e-12 and sim.r.max() <= 1.0 + 1e-12
    np.testing.assert_allclose(sim.u, sim.x @ K_42.T)


def test_paper_simulation_agrees_with_itself_and_is_second_order(paper_runs) -> None:
    a, b, c = paper_runs[1e-3], paper_runs[5e-4], paper_runs[2.5e-4]
    d1 = np.abs(a.x - b.x[::2]).max()
    d2 = np.abs(b.x - c.x[::2]).max()
    assert d1 < 1e-4  # acceptance: absolute, on a state that starts at |x| = 58
    assert 3.0 < d1 / d2 < 5.0  # Heun + interpolated cut: order 2 (the mask (81) alone is order 1)
    assert np.abs(a.z - b.z[::2]).max() < 1e-4


def _steady_amplitude(sim, omega: float, periods: int = 2) -> np.ndarray:
    """Complex amplitude G with z ~ Re(G) sin(wt) + Im(G) cos(wt) over the last periods."""
    sel = sim.t >= sim.t[-1] - periods * 2 * np.pi / omega
    tt = sim.t[sel]
    basis = np.column_stack([np.sin(omega * tt), np.cos(omega * tt)])
    coef, *_ = np.linalg.lstsq(basis, sim.z[sel], rcond=None)
    return coef[0] + 1j * coef[1]


@pytest.mark.parametrize(
    "name, K, r, omega, t_end, h",
    [
        ("example_4_2", K_42, 0.6, 2.0, 25.0, 1e-3),  # r > r1: the kernel jumps at -0.5, on the grid
        ("example_4_2", K_42, 0.9, 10.0, 24.0, 3e-4),  # -r1 between grid points: the split cell
        ("example_4_1", None, 1.0, 1.0, 80.0, 1e-3),  # slow decay, larger dynamic part
    ],
)
def test_simulation_agrees_with_the_frequency_response(name, K, r, omega, t_end, h) -> None:
    pb = delaysyn.load_problem(PROBLEMS / f"{name}.yaml")
    K = np.zeros((pb.p, pb.n)) if K is None else K
    sim = simulate(pb, str(r), f"sin({omega}*t)", t_end=t_end, h=h, K=K)
    G = frequency_response(ConstantDelayLoop(pb, K, r, pb.r1), np.array([omega]))[0, :, 0]
    Gs = _steady_amplitude(sim, omega)
    assert np.max(np.abs(np.abs(Gs) / np.abs(G) - 1)) < 1e-3  # acceptance: amplitude within 1e-3
    dyn = np.abs(G - pb.D2[:, 0]).max()  # the part that goes through the delay loop
    assert np.abs(Gs - G).max() < 1e-4 * dyn


def test_history_quadrature_is_second_order_across_the_cut_and_the_jump(ex42) -> None:
    """The trapezoidal rule (80) with the interpolated partial cell, on x(t + tau) = [cos, sin](tau)."""
    from scipy.integrate import quad

    rs = np.array([0.5, 0.5003, 0.61234, 0.87777, 0.99999])
    errors = []
    for h in (1e-3, 5e-4):
        hq = history_quadrature(ex42, K_42, rs, h, ex42.r1)
        M_max = hq.P.shape[1] // 2
        nodes = -h * np.arange(M_max + 2)
        X = np.column_stack([np.cos(nodes), np.sin(nodes)])[::-1]  # ascending time, last row = tau 0
        err = 0.0
        for k, r in enumerate(rs):
            m = int(hq.M[k])
            i = X.shape[0] - 1
            s = hq.E[k] @ X[i - m - 1 : i - m + 1].ravel() + hq.Q[k] @ X[i]
            if m >= 2:
                s += hq.P[:, hq.P.shape[1] - (m - 1) * 2 :] @ X[i - m + 1 : i].ravel()
            base = np.concatenate([ex42.A1 + ex42.B1 @ K_42, ex42.C1 + ex42.B4 @ K_42]) @ X[i]
            exact = np.zeros(4)
            for row in range(4):

                def f(t, row=row):
                    Ak, Ck = closed_loop_kernels(ex42, K_42, np.array([t]), 0.5)
                    F = np.concatenate([Ak, Ck], axis=1)[0]
                    return float(F[row] @ np.array([np.cos(t), np.sin(t)]))

                pts = [-r, -0.5, 0.0] if r > 0.5 else [-r, 0.0]
                exact[row] = sum(
                    quad(f, a, b, epsabs=1e-13)[0] for a, b in zip(pts[:-1], pts[1:], strict=False)
                )
            err = max(err, np.abs(s - base - exact).max())
        errors.append(err)
    assert errors[0] < 1e-6
    assert 3.5 < errors[0] / errors[1] < 4.5


def test_zero_delay_is_the_ode() -> None:
    from scipy.linalg import expm

    pb = delaysyn.load_problem(PROBLEMS / "r1_zero.yaml")  # r1 = 0: r(t) = 0 is allowed
    sim = simulate(pb, "0", None, x0=[1.0, -2.0], t_end=2.0, h=1e-3)
    exact = expm(pb.A1 * 2.0) @ np.array([1.0, -2.0])
    assert np.abs(sim.x[-1] - exact).max() < 1e-6


def test_delay_through_zero_is_consistent_in_h() -> None:
    pb = delaysyn.load_problem(PROBLEMS / "r1_zero.yaml")
    runs = [simulate(pb, "0.25 + 0.25*sin(7*t)", "sin(3*t)", x0=[1, 1], t_end=3.0, h=h) for h in (1e-3, 5e-4)]
    assert np.abs(runs[0].x - runs[1].x[::2]).max() < 1e-5


def test_zero_state_l2_ratio_is_below_the_certified_gamma(ex42) -> None:
    ratio = l2_gain_estimate(ex42, PAPER["delay"], PAPER["disturbance"], t_end=10, h=1e-3, K=K_42)
    # a lower estimate of the L2 gain for this r(t); Table 3 certifies gamma = 0.3498 for all r(t)
    assert 0.2 < ratio < 0.3498


def test_signal_errors(ex42) -> None:
    with pytest.raises(delaysyn.DelaysynError, match="delay"):
        simulate(ex42, "0.5 - t", None, t_end=1.0, h=1e-2)  # negative delay
    with pytest.raises(delaysyn.DelaysynError, match="disturbance"):
        simulate(ex42, "0.7", ["sin(t)", "cos(t)"], t_end=1.0, h=1e-2)  # q = 1
    with pytest.raises(delaysyn.DelaysynError, match="unknown"):
        simulate(ex42, "0.7", "sinn(t)", t_end=1.0, h=1e-2)
    with pytest.raises(delaysyn.DelaysynError, match="x0"):
        simulate(ex42, "0.7", None, x0=[1, 2, 3], t_end=1.0, h=1e-2)


# --- the command line and the plots ----------------------------------------------------------


def test_cli_simulate_writes_csv_and_summary(tmp_path: Path) -> None:
    out = tmp_path / "traj.csv"
    args = ["simulate", str(PROBLEMS / "example_4_2.yaml"), "--delay", PAPER["delay"]]
    args += ["--disturbance", PAPER["disturbance"], "--x0", "[50, 30]", "--t-end", "2", "--h", "1e-3"]
    args += ["--gain", "[[0.6505, -2.6021]]", "-o", str(out), "--every", "10"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    lines = out.read_text().splitlines()
    assert lines[0] == "t,x1,x2,u1,z1,z2,r,w1"
    assert len(lines) == 1 + 201
    info = json.loads((tmp_path / "traj.json").read_text())
    assert info["steps"] == 2000 and info["delay_within_bounds"]
    assert 0 < info["l2_ratio_zero_state"] < info["ratio_z_w"]  # x0 = [50, 30] adds a free response


def test_cli_simulate_bad_formula_is_one_line_exit_2(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["simulate", str(PROBLEMS / "example_4_2.yaml"), "--delay", "0.7 +"])
    assert res.exit_code == 2
    assert res.output.count("\n") == 1 and "delay" in res.output


def test_plot_extra_is_optional() -> None:
    import subprocess
    import tomllib

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert not any("matplotlib" in d for d in meta["dependencies"])
    assert any("matplotlib" in d for d in meta["optional-dependencies"]["plot"])
    code = "import sys, delaysyn.cli, delaysyn.plots; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_plots_write_pngs(tmp_path: Path, ex42) -> None:
    pytest.importorskip("matplotlib")
    from delaysyn.plots import plot_sweep_gamma, plot_sweep_map, plot_trajectory, plot_verify
    from delaysyn.verification import verify

    sim = simulate(ex42, PAPER["delay"], PAPER["disturbance"], x0=PAPER["x0"], t_end=1.0, h=1e-3, K=K_42)
    plot_trajectory(sim, tmp_path / "traj.png")
    plot_verify(verify(ex42, K=K_42, gamma=0.3498, points=3, interval=False), tmp_path / "verify.png")
    rows = [
        {"r1": a, "r2": a + w, "status": "certified" if a + w < 1.5 else "infeasible", "gamma": 0.3 + a}
        for a in (0.8, 1.0, 1.2)
        for w in (0.15, 0.27)
    ]
    plot_sweep_gamma(rows, tmp_path / "gamma.png")
    plot_sweep_map(rows, tmp_path / "map.png")
    for name in ("traj", "verify", "gamma", "map"):
        data = (tmp_path / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
