"""Benchmark: Theorem 1's SDP in an SDPA file, read and solved by COPT and QICS, against the IPM, one thread.

Run: `python bench/native_sdpa.py [--cases tables,n2,n3,n4,n6,n8,n10] [--reps 3] [--qics-limit 120]`.
Writes bench/results/native_sdpa.json, quoted in docs/benchmarks.md ("Theorem 1 on native input").

* The SDP of each case is the one `delaysyn analyse --refine off` solves: the IPM's data
  ``(c, F0, F, options, groups)`` is taken from the call of :func:`delaysyn.ipm.solve_lmi` inside
  ``delaysyn.analyse(..., refine="off")`` (the normalised problem, its margin, the objective
  mu = (gamma / s)^2 of the output scale s), and written to an SDPA sparse file (bench/sdpa.py).
* Solvers, interleaved (the order rotates with the repetition), median of ``--reps``:
  COPT's own ``Model.readSdpa`` then ``solve`` (``Threads = BarThreads = 1``; its own time is
  the ``SolvingTime`` attribute, its iterations ``BarrierIter``, its wall time the read and the
  solve); QICS's ``qics.io.read_sdpa`` then ``qics.Solver(...).solve()`` (its own time
  ``solve_time``, its wall time the read, the set-up and the solve, with a ``--qics-limit``);
  delaysyn's IPM on its native data (its ``groups``: the Kronecker structure of P), its own time
  ``IPMResult.time``.  A solver whose first run takes over ``--once-above`` seconds runs once.
* Every BLAS on one thread: ``OMP/OPENBLAS/MKL_NUM_THREADS=1`` before numpy is imported, and
  threadpoolctl's limit around each solve; QICS's numba kernels (its sparse congruences, which
  the SDPA reader's sparse A uses) on one too (``NUMBA_NUM_THREADS=1``).
* Checks: each solver's objective as gamma = s sqrt(mu) against the IPM's, and the IPM's gamma
  against the one ``analyse`` certified.
* Cases: Example 4.1 (degree 0, the paper's basis) on the eight intervals of Tables 1-2 (the
  first and the last are the paper's [0.98, 1.25] and [1.32, 1.59]), and the scaling family of
  bench/scaling.py at n states, degree 0.  COPT's bundled licence refuses above 2000 unknowns.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cases import ROOT, TABLE_INTERVALS  # noqa: E402
from scaling import random_problem_yaml  # noqa: E402
from sdpa import write_sdpa  # noqa: E402

SOLVERS = ("IPM", "COPT", "QICS")
#: The statuses whose objective is kept: the IPM's "optimal_inaccurate" and QICS's "near_optimal"
#: (its tolerances not met, which the tables say) come with a point as well.
ANSWERS = ("optimal", "optimal_inaccurate", "near_optimal")
#: COPT's return code of a licence refusal (``COPT_RETCODE_LICENSE``).
RETCODE_LICENSE = 4


@contextlib.contextmanager
def captured_solves() -> Iterator[list[tuple[Any, ...]]]:
    """Inside the block every call of ``delaysyn.ipm.solve_lmi`` is kept: (c, F0, F, options, groups)."""
    from delaysyn import ipm

    calls: list[tuple[Any, ...]] = []
    original = ipm.solve_lmi

    def kept(c: Any, F0: Any, F: Any, options: Any = None, groups: Any = ()) -> Any:
        calls.append((c, F0, F, options, groups))
        return original(c, F0, F, options, groups)

    ipm.solve_lmi = kept
    try:
        yield calls
    finally:
        ipm.solve_lmi = original


def case_sdp(label: str, problem: Any, r1: float, r2: float) -> dict[str, Any]:
    """The SDP ``delaysyn.analyse(..., refine="off")`` solves for ``problem`` on [r1, r2], and its result."""
    import delaysyn

    with captured_solves() as calls:
        res = delaysyn.analyse(problem, r1, r2, refine="off", conservatism=False)
    c, F0, F, options, groups = calls[-1]
    return {
        "label": label, "data": (c, F0, F, options, groups),
        "analyse": {"status": str(res.status), "gamma": res.gamma, "solver": res.solver.get("name"),
                    "margin": res.sdp["margin"], "gamma_scale": res.sdp["gamma_scale"],
                    "ipm_calls": len(calls)},
        "n_vars": int(len(c)), "lmi_sizes": [int(f.shape[0]) for f in F0],
    }  # fmt: skip


def run_ipm(sdp: dict[str, Any], path: Path, limit: float) -> dict[str, Any]:
    """delaysyn's IPM on the native data (its own options and groups)."""
    from delaysyn import ipm

    c, F0, F, options, groups = sdp["data"]
    t = time.perf_counter()
    res = ipm.solve_lmi(c, F0, F, options, groups)
    wall = time.perf_counter() - t
    return {"status": res.status, "own_s": res.time, "wall_s": wall, "iterations": res.iterations,
            "mu": res.primal if res.feasible else None}  # fmt: skip


_COPT: dict[str, Any] = {}


def _copt_env() -> Any:
    """One COPT environment per process (its start checks the licence)."""
    import coptpy

    if "env" not in _COPT:
        config = coptpy.EnvrConfig()
        config.set("nobanner", "1")
        _COPT["env"] = coptpy.Envr(config)
    return _COPT["env"]


def run_copt(sdp: dict[str, Any], path: Path, limit: float) -> dict[str, Any]:
    """COPT's own SDPA reader and its solve, on one thread."""
    import coptpy

    env = _copt_env()
    t = time.perf_counter()
    model = env.createModel("native")
    for name, value in (("Logging", 0), ("Threads", 1), ("BarThreads", 1), ("TimeLimit", limit)):
        model.setParam(name, value)
    try:
        model.readSdpa(str(path))
        model.solve()
    except coptpy.CoptError as exc:
        word = "licence refused" if exc.retcode == RETCODE_LICENSE else f"error {exc.retcode}"
        return {"status": word, "message": exc.message[:160], "wall_s": time.perf_counter() - t}
    wall = time.perf_counter() - t
    words = {coptpy.COPT.OPTIMAL: "optimal", coptpy.COPT.TIMEOUT: "timeout"}
    status = words.get(model.status, f"status {model.status}")
    obj = float(model.getAttr("LpObjVal"))  # readSdpa states SDPA's dual, max <F_0, Y> = mu
    mu = obj if model.getAttr("ObjSense") == coptpy.COPT.MAXIMIZE else -obj
    return {"status": status, "own_s": float(model.getAttr("SolvingTime")), "wall_s": wall,
            "iterations": int(model.getAttr("BarrierIter")),
            "mu": mu if status == "optimal" else None}  # fmt: skip


def run_qics(sdp: dict[str, Any], path: Path, limit: float) -> dict[str, Any]:
    """QICS's own SDPA reader and its solve (numpy's BLAS on one thread)."""
    import qics

    t = time.perf_counter()
    model = qics.io.read_sdpa(str(path))
    info = qics.Solver(model, max_time=limit, verbose=0).solve()
    wall = time.perf_counter() - t
    status = "timeout" if info["exit_status"] == "max_time" else str(info["sol_status"])
    # read_sdpa states SDPA's dual as QICS's primal min -<F_0, Y>: its optimum is -mu
    mu = -float(info["p_obj"]) if status in ANSWERS else None
    return {"status": status, "own_s": float(info["solve_time"]), "wall_s": wall,
            "iterations": int(info["num_iter"]), "mu": mu}  # fmt: skip


RUNNERS: dict[str, Callable[[dict[str, Any], Path, float], dict[str, Any]]] = {
    "IPM": run_ipm, "COPT": run_copt, "QICS": run_qics,
}  # fmt: skip


def timed_case(sdp: dict[str, Any], path: Path, args: Any, skip: dict[str, str]) -> dict[str, dict[str, Any]]:
    """Every solver on one case, interleaved, ``args.reps`` times (fewer for a slow or refused one)."""
    from delaysyn.blas import single_thread_blas

    runs: dict[str, list[dict[str, Any]]] = {s: [] for s in SOLVERS}
    done: set[str] = set(skip)
    for rep in range(args.reps):
        order = SOLVERS[rep % 3 :] + SOLVERS[: rep % 3]
        for name in order:
            if name in done:
                continue
            with single_thread_blas():
                run = RUNNERS[name](sdp, path, args.qics_limit if name == "QICS" else args.limit)
            runs[name].append(run)
            if run["status"] not in ANSWERS or run["wall_s"] > args.once_above:
                done.add(name)
    return {name: summary(runs[name], skip.get(name)) for name in SOLVERS}


def summary(runs: list[dict[str, Any]], skipped: str | None) -> dict[str, Any]:
    """The median of the runs (their times, iterations and objective), or why there is none."""
    if not runs:
        return {"status": skipped or "not run", "runs": 0}
    ok = [r for r in runs if r.get("mu") is not None]
    if len(ok) < len(runs):
        return {**runs[-1], "runs": len(runs)}
    out: dict[str, Any] = {"status": "/".join(sorted({r["status"] for r in runs})), "runs": len(runs)}
    for key in ("own_s", "wall_s", "iterations", "mu"):
        out[key] = statistics.median(r[key] for r in runs)
    out["iterations_all"] = sorted({r["iterations"] for r in runs})
    out["mu_spread"] = max(r["mu"] for r in runs) - min(r["mu"] for r in runs)
    return out


def checks(sdp: dict[str, Any], solved: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """gamma = s sqrt(mu) of each solver, its relative difference to the IPM's, the IPM's to ``analyse``'s."""
    s = sdp["analyse"]["gamma_scale"]
    for row in solved.values():
        if row.get("mu") is not None:
            row["gamma"] = s * float(np.sqrt(max(row["mu"], 0.0)))
    g_ipm = solved["IPM"].get("gamma")
    out: dict[str, Any] = {}
    for name in ("COPT", "QICS"):
        g = solved[name].get("gamma")
        out[f"{name}_vs_IPM"] = None if g is None or g_ipm is None else (g - g_ipm) / g_ipm
    g_an = sdp["analyse"]["gamma"]
    out["IPM_vs_analyse"] = None if g_an is None or g_ipm is None else (g_ipm - g_an) / g_an
    an = sdp["analyse"]
    out["analyse_certified_by_IPM"] = an["status"] == "certified" and an["solver"] == "IPM"
    return out


def case_list(spec: str) -> list[tuple[str, str, Any]]:
    """(label, kind, argument): ``tables`` is the eight intervals, ``nK`` the scaling family at K states."""
    out: list[tuple[str, str, Any]] = []
    for item in (s.strip() for s in spec.split(",") if s.strip()):
        if item == "tables":
            out += [(f"4.1 [{a:g}, {b:g}]", "table", (a, b)) for a, b in TABLE_INTERVALS]
        elif item.startswith("n"):
            out.append((f"n = {int(item[1:])}", "scaling", int(item[1:])))
        else:
            raise SystemExit(f"--cases: unknown case '{item}' (tables or nK)")
    return out


def build(label: str, kind: str, arg: Any) -> dict[str, Any]:
    """The case's SDP (the analysis behind it runs here, untimed)."""
    import delaysyn
    from delaysyn.problem import load_problem_text

    if kind == "table":
        return case_sdp(label, delaysyn.load_problem(ROOT / "problems" / "example_4_1.yaml"), *arg)
    pb = load_problem_text(random_problem_yaml(arg), file=f"random_n{arg}.yaml")
    return case_sdp(label, pb, pb.r1, pb.r2)


def one_case(label: str, kind: str, arg: Any, args: Any, tmp: Path, skip: dict[str, str]) -> dict[str, Any]:
    """Build, export and time one case; its row."""
    t = time.perf_counter()
    sdp = build(label, kind, arg)
    t_build = time.perf_counter() - t
    path = tmp / "case.dat-s"
    t = time.perf_counter()
    nnz = write_sdpa(path, *sdp["data"][:3], title=label)
    t_export = time.perf_counter() - t
    solved = timed_case(sdp, path, args, skip)  # (a licence refusal is a first run's status)
    row = {"case": label, "kind": kind, "n_vars": sdp["n_vars"], "lmi_sizes": sdp["lmi_sizes"], "nnz": nnz,
           "file_MB": path.stat().st_size / 1e6, "analyse_s": t_build, "export_s": t_export,
           "analyse": sdp["analyse"], **solved, "checks": checks(sdp, solved)}  # fmt: skip
    path.unlink()
    return row


def print_row(row: dict[str, Any]) -> None:
    parts = [f"{row['case']} ({row['n_vars']})"]
    for name in SOLVERS:
        r = row[name]
        if r.get("mu") is None:
            parts.append(f"{name} {r['status']}")
        else:
            own, wall, it, g = r["own_s"], r["wall_s"], r["iterations"], r["gamma"]
            parts.append(f"{name} {own:.3f}/{wall:.3f} s {it} it gamma {g:.8g}")
    parts.append(json.dumps(row["checks"]))
    print(" | ".join(parts), flush=True)


def warm_up(args: Any, tmp: Path) -> None:
    """Each solver once on Example 4.1 (imports, the licence check), untimed."""
    sdp = build("warm-up", "table", TABLE_INTERVALS[0])
    path = tmp / "warm.dat-s"
    write_sdpa(path, *sdp["data"][:3])
    for name in SOLVERS:
        RUNNERS[name](sdp, path, args.limit)


def machine() -> str:
    info = Path("/proc/cpuinfo")
    lines = info.read_text().splitlines() if info.exists() else []
    cpu = next(
        (ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), platform.processor()
    )
    return f"{platform.machine()}, {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def versions() -> dict[str, str]:
    from importlib.metadata import version

    return {p: version(p) for p in ("numpy", "scipy", "coptpy", "qics")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="tables,n2,n3,n4,n6,n8,n10")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--limit", type=float, default=600.0, help="time limit of each IPM and COPT solve [s]")
    ap.add_argument("--qics-limit", type=float, default=120.0, help="QICS's time limit [s]")
    ap.add_argument("--once-above", type=float, default=60.0, help="a solver slower than this runs once [s]")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "native_sdpa.json"))
    ap.add_argument("--table", action="store_true", help="print the Markdown tables of --out and stop")
    args = ap.parse_args()
    if args.table:
        print(markdown(json.loads(Path(args.out).read_text())))
        return
    load_start = os.getloadavg()
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    skip: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        warm_up(args, tmp)
        for label, kind, arg in case_list(args.cases):
            row = one_case(label, kind, arg, args, tmp, skip)
            rows.append(row)
            print_row(row)
            if kind == "scaling" and row["QICS"]["status"] == "timeout":
                skip["QICS"] = f"not run (timeout at {label})"
    doc = {
        "what": "Theorem 1 (delaysyn analyse --refine off) as an SDPA file: COPT readSdpa, QICS read_sdpa, "
                "delaysyn's IPM on its native data; one thread each",
        "command": "python bench/native_sdpa.py " + " ".join(sys.argv[1:]),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine(), "versions": versions(), "threads": 1, "reps": args.reps,
        "qics_limit_s": args.qics_limit, "once_above_s": args.once_above,
        "load_average_start": load_start, "load_average_end": os.getloadavg(),
        "total_s": time.perf_counter() - t0,
        "tables_total": tables_total(rows), "rows": rows,
    }  # fmt: skip
    Path(args.out).write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps(doc["tables_total"]), f"wrote {args.out}", sep="\n")


def tables_total(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Each solver's total over the intervals of Tables 1-2 (own and wall time, iterations), if all solved."""
    table = [r for r in rows if r["kind"] == "table"]
    out: dict[str, Any] = {"cases": len(table)}
    for name in SOLVERS:
        if not table or any(r[name].get("mu") is None for r in table):
            out[name] = None
            continue
        out[name] = {k: sum(r[name][k] for r in table) for k in ("own_s", "wall_s", "iterations")}
        out[name]["status"] = "/".join(sorted({r[name]["status"] for r in table}))
    return out


def _cell(r: dict[str, Any]) -> str:
    """``own s, iterations (wall s)``, or the status of a solver without an answer."""
    if r.get("mu") is None:
        return r["status"]
    once = "" if r["runs"] > 1 else ", one run"
    word = "" if r["status"] == "optimal" else f", {r['status']}"
    return f"{r['own_s']:.3f} s, {r['iterations']:g} it. ({r['wall_s']:.3f} s{once}){word}"


def _rel(v: float | None) -> str:
    return "" if v is None else f"{v:+.1e}"


def markdown(doc: dict[str, Any]) -> str:
    """The tables docs/benchmarks.md quotes: times and iterations, then the gammas."""
    head = "| case (unknowns) | delaysyn IPM | COPT `readSdpa` | QICS `read_sdpa` | IPM / COPT | IPM / QICS |"
    out = [head, "|---|---|---|---|---|---|"]
    for row in doc["rows"]:
        ipm, copt, qics = (row[s] for s in SOLVERS)
        ratios = [
            f"{ipm['own_s'] / o['own_s']:.2f}" if ipm.get("mu") and o.get("mu") else "" for o in (copt, qics)
        ]
        out.append(f"| {row['case']} ({row['n_vars']}) | {_cell(ipm)} | {_cell(copt)} | {_cell(qics)} | "
                   f"{ratios[0]} | {ratios[1]} |")  # fmt: skip
    tot = doc["tables_total"]
    if all(tot.get(s) for s in SOLVERS):
        cells = [_cell({**tot[s], "mu": 1.0, "runs": doc["reps"]}) for s in SOLVERS]
        r = [f"{tot['IPM']['own_s'] / tot[s]['own_s']:.2f}" for s in ("COPT", "QICS")]
        out.append(f"| Tables 1-2, {tot['cases']} intervals | {' | '.join(cells)} | {r[0]} | {r[1]} |")
    out += ["", "| case | IPM gamma (= analyse's) | COPT - IPM | QICS - IPM |", "|---|---|---|---|"]
    for row in doc["rows"]:
        ch, g = row["checks"], row["IPM"].get("gamma")
        same = "" if ch["IPM_vs_analyse"] == 0.0 else f" ({_rel(ch['IPM_vs_analyse'])})"
        gs = "" if g is None else f"{g:.8g}{same}"
        out.append(f"| {row['case']} | {gs} | {_rel(ch['COPT_vs_IPM'])} | {_rel(ch['QICS_vs_IPM'])} |")
    return "\n".join(out)


if __name__ == "__main__":
    main()
