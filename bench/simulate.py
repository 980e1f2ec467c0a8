"""Benchmark: `simulate` of Example 4.2 with the paper's data (Section 4.2), 20 s at h = 1e-4.

K = [0.6505, -2.6021] (Table 3), r(t) = 0.75 + 0.25 cos(100 t), phi = [50, 30],
w(t) = 50 sin(10 t) on [0, 5).  200 000 Heun steps; the history slice of the
trapezoidal rule (80) holds up to r2 / h = 10 000 nodes.

Run: `python bench/simulate.py`.  Writes bench/results/simulate.json, quoted in the README.
One run, this machine; BLAS is pinned to one thread as in bench/analyse.py.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
K = [[0.6505, -2.6021]]
DELAY = "0.75 + 0.25*cos(100*t)"
DISTURBANCE = "50*sin(10*t)*(t < 5)"


def main() -> None:
    import numpy as np

    import delaysyn
    from delaysyn.simulation import simulate

    pb = delaysyn.load_problem(ROOT / "problems" / "example_4_2.yaml")
    t0 = time.perf_counter()
    sim = simulate(pb, DELAY, DISTURBANCE, x0=[50, 30], t_end=20.0, h=1e-4, K=K)
    wall = time.perf_counter() - t0
    steps = sim.t.size - 1
    out = {
        "problem": "example_4_2, K = [0.6505, -2.6021], r(t) = 0.75 + 0.25 cos(100 t), 20 s at h = 1e-4",
        "steps": steps,
        "history_nodes_max": int(round(pb.r2 / 1e-4)),
        "setup_s": sim.timing["setup"],
        "integrate_s": sim.timing["integrate"],
        "total_s": wall,
        "steps_per_second": steps / sim.timing["integrate"],
        "norm_x_10": float(np.linalg.norm(sim.x[100_000])),
        "norm_x_20": float(np.linalg.norm(sim.x[-1])),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
    }
    print(json.dumps(out, indent=2))
    dest = ROOT / "bench" / "results"
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "simulate.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
