"""`delaysyn sweep`: grids, search, executors, crash-safe resumable output, the paper's tables.

The solves here use the cheap problems (r1_zero, constant_delay: 0.05-1 s each); Example 4.1
(4-7 s a solve) is solved only for one entry of Table 1 and one of Table 2, through the sweep
path, and compared with `delaysyn.analyse` on the same interval.
"""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

import delaysyn
from delaysyn import sweeps as sw
from delaysyn.cli import main
from delaysyn.errors import DelaysynError

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
R1_ZERO = PROBLEMS / "r1_zero.yaml"
CONSTANT = PROBLEMS / "constant_delay.yaml"
TIMES = ("solve_time_s", "total_time_s")


def _tasks(path: Path, intervals: list[tuple[float, float]], mode: str = "analyse") -> list[sw.Task]:
    pb = delaysyn.load_problem(path)
    return sw.make_tasks(str(path), path.read_text(), pb.name, intervals, mode, {})


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _values(rows: list[dict[str, str]]) -> dict[tuple[str, str, str], dict[str, str]]:
    """Rows by (problem, r1, r2) without the timing columns; fails on a duplicate."""
    out = {}
    for r in rows:
        key = (r["problem"], r["r1"], r["r2"])
        assert key not in out, f"row {key} twice"
        out[key] = {k: v for k, v in r.items() if k not in TIMES}
    return out


# ---------------------------------------------------------------------------
# intervals (pure)


def test_ranges_lists_and_their_errors() -> None:
    r1 = sw.parse_values("0.8:1.32:0.04", "--r1")
    assert len(r1) == 14 and r1[0] == 0.8 and r1[-1] == 1.32
    assert {0.8, 1.0, 1.2, 1.32} <= set(r1)  # Table 2's r1 values, exactly
    assert sw.parse_values("1, 1.02,1", "--r1") == (1.0, 1.02)
    assert sw.parse_values(0.5, "sweep.r1") == (0.5,)
    assert sw.parse_values("1e-3", "--r1") == (0.001,)
    for bad, msg in [
        ("1:0:0.1", "STOP = 0 is below START = 1"),
        ("0:1:0", "the step must be > 0"),
        ("0:1", "is not START:STOP:STEP"),
        ("a,1", "'a' is not a number"),
        ("0:1e9:1e-9", "at most"),
    ]:
        with pytest.raises(DelaysynError, match=msg) as exc:
            sw.parse_values(bad, "--r1")
        assert exc.value.field == "--r1"


@settings(max_examples=200, deadline=None)
@given(
    start=st.decimals(min_value=0, max_value=5, places=3),
    step=st.decimals(min_value="0.001", max_value=1, places=3),
    count=st.integers(min_value=1, max_value=60),
)
def test_a_range_includes_its_stop_when_on_the_grid(start, step, count) -> None:
    stop = start + (count - 1) * step
    values = sw.parse_values(f"{start}:{stop}:{step}", "--r1")
    assert len(values) == count
    assert values[0] == float(start) and values[-1] == float(stop)
    assert all(abs(b - a - float(step)) < 1e-9 for a, b in zip(values, values[1:], strict=False))


def test_grids_and_explicit_intervals() -> None:
    table2 = sw.grid([0.8, 1.0, 1.2, 1.32], width=0.27)
    assert table2 == [(0.8, 1.07), (1.0, 1.27), (1.2, 1.47), (1.32, 1.59)]
    assert sw.grid([0.0, 0.5, 1.0], r2_values=[0.5, 0.75]) == [
        (0.0, 0.5),
        (0.0, 0.75),
        (0.5, 0.5),
        (0.5, 0.75),
    ]
    with pytest.raises(DelaysynError, match="no interval with r2 >= r1"):
        sw.grid([2.0], r2_values=[0.5, 1.0])
    table1 = sw.parse_intervals("0.98,1.25;1,1.23;1.02,1.21;1.04,1.19", "--intervals")
    assert table1 == [(0.98, 1.25), (1.0, 1.23), (1.02, 1.21), (1.04, 1.19)]
    with pytest.raises(DelaysynError, match="r1 = 1.3 is larger than r2 = 1.2") as exc:
        sw.parse_intervals("1,2;1.3,1.2", "--intervals")
    assert exc.value.field == "--intervals[1]"
    with pytest.raises(DelaysynError, match="is not a pair"):
        sw.parse_intervals([[1, 2, 3]], "sweep.intervals")


def test_conflicting_interval_options_are_refused() -> None:
    names = {k: f"--{k}" for k in ("intervals", "r1", "r2", "width")}
    cases = [
        ({"intervals": "1,2", "r1": "1"}, "give either --intervals or --r1"),
        ({"r1": "1"}, "needs --width or --r2"),
        ({"r2": "1"}, "needs --r1"),
        ({"r1": "1", "r2": "2", "width": 0.1}, "give either --width or --r2"),
        ({"r1": "0.5", "width": -1}, "the width must be >= 0"),
    ]
    for options, msg in cases:
        with pytest.raises(DelaysynError, match=msg):
            sw.intervals_from(options, names)
    assert sw.intervals_from({}, names) is None


def test_the_sweep_section_is_checked() -> None:
    with pytest.raises(DelaysynError, match="did you mean 'intervals'") as exc:
        sw.section_options({"intervls": [[0, 1]]})
    assert exc.value.field == "sweep.intervls"
    with pytest.raises(DelaysynError, match="'fast' is not one of analyse, synthesise"):
        sw.section_options({"mode": "fast"})
    with pytest.raises(DelaysynError, match="needs sweep.width or sweep.r2"):
        sw.section_options({"r1": "0:1:0.5"})
    assert sw.section_options({"r1": [0.5], "width": 0.2})["width"] == 0.2


def test_the_sweep_section_gives_the_intervals(tmp_path: Path) -> None:
    pb = tmp_path / "p.yaml"
    pb.write_text(R1_ZERO.read_text() + '\nsweep: {r1: [0], r2: "0.3:0.5:0.1"}\n')
    out = tmp_path / "s.csv"
    res = CliRunner().invoke(main, ["sweep", str(pb), "-o", str(out), "--workers", "0"])
    assert res.exit_code == 0, res.output
    rows = _rows(out)
    assert [(r["r1"], r["r2"]) for r in rows] == [("0.0", "0.3"), ("0.0", "0.4"), ("0.0", "0.5")]
    assert "[1/3] r1_zero [0, 0.3] certified gamma" in res.output  # plain progress lines off a terminal
    pb.write_text(R1_ZERO.read_text() + "\nsweep: {r1: [0], widht: 1}\n")
    res = CliRunner().invoke(main, ["sweep", str(pb)])
    assert res.exit_code == 2
    assert "p.yaml: sweep.widht: unknown key (did you mean 'width'?)" in res.output


# ---------------------------------------------------------------------------
# the search (pure)


@settings(max_examples=300, deadline=None)
@given(
    theta=st.floats(min_value=0.0, max_value=20.0),
    start=st.floats(min_value=0.0, max_value=5.0),
    step=st.floats(min_value=0.01, max_value=2.0),
    tol=st.sampled_from([1e-3, 1e-2, 0.1]),
    batch=st.integers(min_value=1, max_value=4),
)
def test_search_brackets_a_monotone_threshold(theta, start, step, tol, batch) -> None:
    calls: list[list[float]] = []

    def check(ts: list[float]) -> list[bool]:
        assert len(ts) <= batch
        calls.append(ts)
        return [t <= theta for t in ts]

    limit = 10.0
    res = sw.search_largest(check, floor=0.0, start=start, step=step, limit=limit, tol=tol, batch=batch)
    evaluated = dict(res.points)
    assert res.solves == len(evaluated) == sum(len(c) for c in calls) and res.rounds == len(calls)
    if theta >= limit:
        assert (res.reason, res.best, res.failed) == ("limit", limit, None)
    else:
        assert res.reason == "bracketed"
        assert evaluated[res.best] is True and evaluated[res.failed] is False
        assert res.best <= theta < res.failed
        assert res.failed - res.best <= tol
    if batch == 1:  # bisection: at most the bracketing steps plus log2(bracket / tol) + 1
        assert res.rounds <= 12 + 2 + 15


def test_search_reports_none_below_the_floor() -> None:
    res = sw.search_largest(lambda ts: [False] * len(ts), floor=1.0, start=1.5, step=0.1, limit=5, tol=1e-3)
    assert (res.best, res.failed, res.reason) == (None, 1.0, "floor")
    assert [t for t, _ in res.points] == [1.5, 1.0]


def test_max_width_maps_widths_to_centred_intervals() -> None:
    seen = []

    def fake(task: sw.Task, reuse: bool) -> dict:
        seen.append((task.r1, task.r2))
        rec = sw.base_record(task)
        rec.update(status="certified" if task.r2 - task.r1 <= 0.37 + 1e-12 else "infeasible", gamma=1.0)
        return rec

    session = sw.SweepSession(sw.InProcess(fake))
    spec = sw.SearchSpec("max_width", at=1.0, tol=1e-3, step=0.1)
    res = sw.run_search(session, spec, lambda ivs: _tasks(R1_ZERO, ivs), (0.5, 1.5))
    assert res["best"] <= 0.37 < res["failed"] and res["failed"] - res["best"] <= 1e-3
    lo, hi = res["best_interval"]
    assert lo == pytest.approx(1.0 - res["best"] / 2) and hi == pytest.approx(1.0 + res["best"] / 2)
    assert seen[0] == (0.95, 1.05) and all(abs((a + b) / 2 - 1.0) < 1e-12 for a, b in seen)
    assert res["solves"] == len(seen) == len(session.done)


# ---------------------------------------------------------------------------
# rows, CSV cells, summary


def test_cells_round_trip_exactly() -> None:
    rec = sw.base_record(_tasks(R1_ZERO, [(0.1, 0.3)])[0])
    rec.update(status="certified", gamma=0.1 + 0.2, K=[[1 / 3, -2.0]], n_vars=47, message="a\nb,  c")
    cols = sw.columns_for([(1, 2)])
    assert cols[-2:] == ("K_0_0", "K_0_1")
    line = sw.csv_line(cols, rec)
    assert line.count("\n") == 1  # one line, whatever the message
    _, rows = sw.parse_csv_text(sw.csv_line(cols, {c: c for c in cols}) + line)
    back = sw.record_from_csv(rows[0])
    assert back["gamma"] == 0.1 + 0.2 and back["K"] == [[1 / 3, -2.0]] and back["message"] == "a b, c"
    assert sw.key_of(back) == sw.key_of(rec)
    assert sw.csv_line(cols, back) == line


def test_summary_counts_best_worst_and_widest() -> None:
    def rec(r1, r2, status, gamma):
        return {"problem": "p", "r1": r1, "r2": r2, "status": status, "gamma": gamma}

    s = sw.summarise(
        [rec(1, 1.2, "certified", 0.5), rec(0.8, 1.3, "certified", 0.9), rec(0, 2, "infeasible", None)]
    )
    assert (s["total"], s["certified"], s["statuses"]) == (3, 2, {"certified": 2, "infeasible": 1})
    assert s["best_gamma"] == {"gamma": 0.5, "problem": "p", "r1": 1, "r2": 1.2}
    assert s["worst_gamma"]["gamma"] == 0.9
    assert s["largest_certified_interval"] == {"width": 0.5, "problem": "p", "r1": 0.8, "r2": 1.3}
    assert s["problems"]["p"]["certified"] == 2


def test_rows_equal_analyse_and_files_are_written(tmp_path: Path) -> None:
    intervals = [(0.0, 0.3), (0.0, 0.5)]
    tasks = _tasks(R1_ZERO, intervals)
    out = sw.SweepOutput(tmp_path / "r.csv", sw.columns_for(), {})
    session = sw.SweepSession(sw.InProcess(), out)
    recs = session.run(tasks)
    session.finish({})
    session.close()
    pb = delaysyn.load_problem(R1_ZERO)
    for (r1, r2), rec in zip(intervals, recs, strict=True):
        direct = delaysyn.analysis.analyse(pb, r1, r2)
        assert (rec["status"], rec["gamma"]) == (direct.status, direct.gamma)
        assert rec["result"]["margins"] == direct.to_dict()["margins"]
    rows = _rows(tmp_path / "r.csv")
    assert list(rows[0])[:9] == list(sw.COLUMNS[:9])
    assert [float(r["gamma"]) for r in rows] == [r["gamma"] for r in recs]
    data = json.loads((tmp_path / "r.csv.json").read_text())
    assert data["summary"]["certified"] == 2 and len(data["rows"]) == 2
    assert data["rows"][1]["result"]["delay"] == {"r1": 0.0, "r2": 0.5, "case": "r1=0"}
    assert not (tmp_path / "r.csv.lock").exists()


def test_a_raising_solve_is_a_row_and_the_sweep_goes_on(monkeypatch: pytest.MonkeyPatch) -> None:
    import delaysyn.analysis

    real = delaysyn.analysis.analyse

    def broken(pb, r1, r2, *args, **kwargs):
        if r2 == 0.4:
            raise RuntimeError("the solver exploded")
        return real(pb, r1, r2, *args, **kwargs)

    monkeypatch.setattr(delaysyn.analysis, "analyse", broken)
    recs = sw.SweepSession(sw.InProcess()).run(_tasks(R1_ZERO, [(0, 0.3), (0, 0.4), (0, 0.5)]))
    assert [r["status"] for r in recs] == ["certified", "error", "certified"]
    assert recs[1]["message"] == "RuntimeError: the solver exploded" and recs[1]["gamma"] is None


def test_synthesise_rows_carry_K(tmp_path: Path) -> None:
    pb = tmp_path / "c.yaml"
    pb.write_text(CONSTANT.read_text() + "\nsynthesis: {iterations: 2}\n")
    out = tmp_path / "k.csv"
    res = CliRunner().invoke(
        main, ["sweep", str(pb), "--mode", "synthesise", "-o", str(out), "--workers", "0"]
    )
    assert res.exit_code == 0, res.output
    (row,) = _rows(out)
    K = [[float(row["K_0_0"]), float(row["K_0_1"])]]
    assert row["status"] == "certified" and len(K) == 1 and len(K[0]) == 2
    # the row's gamma is Theorem 1's at K
    check = delaysyn.analysis.analyse(delaysyn.load_problem(pb), 0.8, 0.8, K)
    assert check.status == "certified" and float(row["gamma"]) == pytest.approx(check.gamma, rel=1e-9)


def test_synthesis_rows_chain_their_gains() -> None:
    """In a synthesis sweep the gain certified at one r2 is a start of the next r2 (same file and r1)."""
    text = CONSTANT.read_text()
    tasks = sw.make_tasks(
        str(CONSTANT), text, "constant_delay", [(0.8, 1.0), (0.8, 0.8)], "synthesise",
        {"iterations": 1, "starts": 1, "conservatism": False},
    )  # fmt: skip
    session = sw.SweepSession(sw.InProcess())
    recs = sw.run_chained(session, tasks)
    assert [(r["r1"], r["r2"]) for r in recs] == [(0.8, 1.0), (0.8, 0.8)]  # the sweep's order
    assert all(r["status"] == "certified" for r in recs)
    first = [s["source"] for s in recs[1]["result"]["starts"]]  # r2 = 0.8 ran first
    second = {s["source"]: s for s in recs[0]["result"]["starts"]}
    assert "given 1" not in first and "given 1" in second
    assert second["given 1"]["K"] == recs[1]["K"]


def test_max_r2_synthesise_reports_the_gain_and_synthesise_agrees(tmp_path: Path) -> None:
    """``--max-r2 --mode synthesise`` on Example 4.2 with D2 = 0: the largest r2 with a certified gain
    (here with gamma <= 0.005 and a start at 1.2, to keep the search short: 4 syntheses, at 1.2, 1.4,
    1.3 and 1.25), with that gain; ``synthesise --r2`` agrees.
    Each point starts (also) from the gain of the largest certified r2 before it."""
    pb = PROBLEMS / "example_4_2_no_feedthrough.yaml"
    out = tmp_path / "m.csv"
    fast = ["--starts", "1", "--iterations", "2"]
    res = CliRunner().invoke(
        main,
        ["sweep", str(pb), "--max-r2", "--mode", "synthesise", *fast, "--no-conservatism", "--gamma-max",
         "0.005", "--start", "1.2", "--step", "0.2", "--tol", "0.1", "--workers", "0", "-o", str(out)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    (search,) = json.loads(out.with_name(out.name + ".json").read_text())["searches"]
    assert search["reason"] == "bracketed" and search["failed"] - search["best"] <= 0.1
    best, K = search["best"], search["K"]
    assert K is not None and search["gamma"] <= 0.005
    assert f"K {K}" in res.output
    single = tmp_path / "s.json"
    res = CliRunner().invoke(main, ["synthesise", str(pb), "--r2", str(best), *fast, "-o", str(single)])
    assert res.exit_code == 0, res.output
    data = json.loads(single.read_text())
    assert data["status"] == "certified" and data["delay"]["r2"] == best
    assert data["gamma"] == pytest.approx(search["gamma"], rel=0.05)
    check = delaysyn.analysis.analyse(delaysyn.load_problem(pb), 0.5, best, K, conservatism=False)
    assert check.status == "certified" and check.gamma == pytest.approx(search["gamma"], rel=1e-6)


# ---------------------------------------------------------------------------
# executors


def crashing_runner(task: sw.Task, reuse: bool) -> dict:
    """r2 = 0.3 kills its worker every time; r2 = 0.4 the first time only (a marker file)."""
    if task.r2 == 0.3:
        os._exit(7)
    marker = Path(os.environ["DELAYSYN_TEST_MARKERS"]) / "0.4"
    if task.r2 == 0.4 and not marker.exists():
        marker.touch()
        os._exit(9)
    return sw.run_task(task, reuse)


def env_runner(task: sw.Task, reuse: bool) -> dict:
    rec = sw.base_record(task)
    rec.update(status="certified", message=os.environ.get("OPENBLAS_NUM_THREADS", "unset"), pid=os.getpid())
    return rec


def test_a_dying_worker_is_retried_once_then_recorded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("DELAYSYN_TEST_MARKERS", str(tmp_path))
    pool = sw.LocalPool(2, runner=crashing_runner)
    try:
        recs = sw.SweepSession(pool).run(_tasks(R1_ZERO, [(0, 0.2), (0, 0.3), (0, 0.4), (0, 0.5)]))
    finally:
        pool.close()
    assert [r["status"] for r in recs] == ["certified", "solver_error", "certified", "certified"]
    assert [r["attempts"] for r in recs] == [1, 2, 2, 1]
    assert recs[1]["message"] == "the worker process died (exit code 7) on each of 2 attempts"


def test_workers_pin_blas_and_reuse_their_process(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "7")
    tasks = _tasks(R1_ZERO, [(0, 0.2), (0, 0.3), (0, 0.4)])
    for reuse, blas, env in [(True, 1, "1"), (False, None, "7")]:
        pool = sw.LocalPool(1, runner=env_runner, reuse=reuse, blas_threads=blas)
        try:
            recs = sw.SweepSession(pool).run(tasks)
        finally:
            pool.close()
        assert {r["message"] for r in recs} == {env}
        assert len({r["pid"] for r in recs}) == (1 if reuse else 3)
    assert os.environ["OPENBLAS_NUM_THREADS"] == "7"  # the parent's environment is restored


def test_dask_local_cluster_gives_the_local_results() -> None:
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    tasks = _tasks(R1_ZERO, [(0, 0.3), (0, 0.5), (0.1, 0.4)])
    local = sw.SweepSession(sw.InProcess()).run(tasks)
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        ex = sw.DaskExecutor(cluster.scheduler_address)
        try:
            remote = sw.SweepSession(ex).run(tasks)
        finally:
            ex.close()
    assert [(r["status"], r["gamma"], r["n_vars"]) for r in remote] == [
        (r["status"], r["gamma"], r["n_vars"]) for r in local
    ]
    assert len({r["pid"] for r in remote} | {os.getpid()}) > 1  # computed elsewhere


def test_a_missing_scheduler_is_an_error_naming_it() -> None:
    pytest.importorskip("distributed")
    with pytest.raises(DelaysynError, match="cannot connect to tcp://127.0.0.1:9") as exc:
        sw.DaskExecutor("tcp://127.0.0.1:9", timeout=1)
    assert exc.value.field == "--scheduler"


# ---------------------------------------------------------------------------
# crash-safe output: lock, refusal, partial lines, kill -9


def test_a_second_sweep_on_the_same_output_refuses(tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    holder = sw.SweepOutput(out, sw.COLUMNS, {})
    holder.open()
    try:
        res = CliRunner().invoke(main, ["sweep", str(R1_ZERO), "-o", str(out), "--resume", "--workers", "0"])
        assert res.exit_code == 2
        assert f"error: {out}: is in use by another sweep (pid {os.getpid()}" in res.output
    finally:
        holder.close()
    assert not (tmp_path / "r.csv.lock").exists()
    res = CliRunner().invoke(main, ["sweep", str(R1_ZERO), "-o", str(out), "--workers", "0"])
    assert res.exit_code == 2 and "exists: use --resume to continue that sweep or --overwrite" in res.output
    res = CliRunner().invoke(main, ["sweep", str(R1_ZERO), "-o", str(out), "--overwrite", "--workers", "0"])
    assert res.exit_code == 0 and len(_rows(out)) == 1


def test_resume_refuses_other_columns_or_settings(tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    args = ["sweep", str(R1_ZERO), "--r1", "0", "--r2", "0.3", "-o", str(out), "--workers", "0"]
    assert CliRunner().invoke(main, args).exit_code == 0
    res = CliRunner().invoke(main, [*args, "--resume", "--margin", "1e-6"])
    assert res.exit_code == 2 and "was written with margin = 1e-07, this sweep has 1e-06" in res.output
    args = ["sweep", str(CONSTANT), "-o", str(tmp_path / "c.csv"), "--workers", "0", "--no-conservatism"]
    assert CliRunner().invoke(main, args).exit_code == 0
    res = CliRunner().invoke(main, [*args, "--resume", "--mode", "synthesise"])
    assert res.exit_code == 2 and "written with mode = 'analyse', this sweep has 'synthesise'" in res.output


def test_resume_after_a_cut_line_repeats_nothing_and_loses_nothing(tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    args = ["sweep", str(R1_ZERO), "--r1", "0", "--r2", "0.2:0.5:0.1", "-o", str(out), "--workers", "0"]
    assert CliRunner().invoke(main, args).exit_code == 0
    full = _values(_rows(out))
    text = out.read_bytes()
    out.write_bytes(text[: len(text) - 25])  # a kill in the middle of writing the last row
    res = CliRunner().invoke(main, [*args, "--resume"])
    assert res.exit_code == 0, res.output
    assert "1 rows computed, 3 resumed" in res.output
    assert _values(_rows(out)) == full
    data = json.loads(out.with_name(out.name + ".json").read_text())
    assert len(data["rows"]) == 4 and all(r["result"] is not None for r in data["rows"])
    res = CliRunner().invoke(main, [*args, "--resume"])
    assert "0 rows computed, 4 resumed" in res.output and _values(_rows(out)) == full


def _children(pid: int) -> set[int]:
    try:
        return {int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()}
    except OSError:
        return set()


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_kill_9_at_random_points_then_resume_five_times(tmp_path: Path) -> None:
    cmd = [
        sys.executable,
        "-m",
        "delaysyn.cli",
        "sweep",
        str(R1_ZERO),
        "--r1",
        "0",
        "--r2",
        "0.2:1.1:0.1",
        "--workers",
        "2",
        "--no-conservatism",
    ]
    t0 = time.perf_counter()
    ref = tmp_path / "ref.csv"
    subprocess.run([*cmd, "-o", str(ref)], check=True, capture_output=True)
    t_ref = time.perf_counter() - t0
    expected = _values(_rows(ref))
    assert len(expected) == 10
    rng = random.Random(20261212)
    killed_with_rows = []
    for run in range(5):
        out = tmp_path / f"run{run}.csv"
        proc = subprocess.Popen([*cmd, "-o", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if run % 2:  # a random time
            time.sleep(rng.uniform(0.0, t_ref))
        else:  # after a random number of rows, plus a random fraction of a row
            want = rng.randrange(1, 9)
            while proc.poll() is None and (not out.exists() or out.read_text().count("\n") < 1 + want):
                time.sleep(0.01)
            time.sleep(rng.uniform(0.0, 0.2))
        workers = _children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)  # the sweep only: its workers must go by themselves
        proc.wait()
        killed_with_rows.append(max(out.read_text().count("\n") - 1, 0) if out.exists() else 0)
        deadline = time.monotonic() + 120  # (the watchdog checks every 0.5 s; generous under load)
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(_alive(p) for p in workers), "orphaned workers"
        done = subprocess.run([*cmd, "-o", str(out), "--resume"], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        assert _values(_rows(out)) == expected, f"run {run} (killed with {killed_with_rows[-1]} rows)"
        assert len(json.loads(out.with_name(out.name + ".json").read_text())["rows"]) == 10
    print("rows written when killed:", killed_with_rows)
    assert any(0 < k < 10 for k in killed_with_rows), killed_with_rows  # some kills were mid-sweep


# ---------------------------------------------------------------------------
# the paper's tables and the largest r2, through the command line


def test_tables_1_and_2_entries_through_the_sweep(tmp_path: Path) -> None:
    ex = str(PROBLEMS / "example_4_1.yaml")
    base = [sys.executable, "-m", "delaysyn.cli", "sweep", ex, "--workers", "1", "--no-conservatism"]
    runs = {
        "t1": ([*base, "--intervals", "1,1.23", "-o", str(tmp_path / "t1.csv")], (1.0, 1.23), 0.51356),
        "t2": (
            [*base, "--r1", "0.8", "--width", "0.27", "-o", str(tmp_path / "t2.csv")],
            (0.8, 1.07),
            0.35556,
        ),
    }
    procs = {
        k: subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for k, (c, _, _) in runs.items()
    }
    pb = delaysyn.load_problem(ex)
    direct = {k: delaysyn.analysis.analyse(pb, *iv, conservatism=False) for k, (_, iv, _) in runs.items()}
    for k, (_, (r1, r2), paper) in runs.items():
        assert procs[k].wait() == 0, procs[k].stderr.read()
        (row,) = _rows(tmp_path / f"{k}.csv")
        assert (float(row["r1"]), float(row["r2"]), row["status"]) == (r1, r2, "certified")
        assert float(row["gamma"]) == direct[k].gamma  # the same number as delaysyn.analyse
        assert float(row["gamma"]) == pytest.approx(paper, rel=2e-4)  # and as the paper
        # (35): x(t - r1), x(t - r2), x(t), xi1, xi2, xi3 with every direction of G (7 + 7 + 7), w, z
        assert (int(row["n_vars"]), int(row["lmi_size"])) == (direct[k].sdp["n_vars"], 51)


def test_max_r2_on_a_cheap_problem_and_its_resume(tmp_path: Path) -> None:
    out = tmp_path / "m.csv"
    # gamma <= 1 keeps the search away from r2 ~ 6.16, where the SDP is ill-conditioned and slow
    args = ["sweep", str(R1_ZERO), "--max-r2", "--r1", "0", "--gamma-max", "1", "--tol", "0.01"]
    args += ["-o", str(out), "--workers", "0", "--no-conservatism"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    (s,) = json.loads(out.with_name(out.name + ".json").read_text())["searches"]
    assert s["reason"] == "bracketed" and 0 < s["failed"] - s["best"] <= 0.01
    rows = {float(r["r2"]): r for r in _rows(out)}
    best, failed = rows[s["best"]], rows[s["failed"]]
    assert best["status"] == "certified" and float(best["gamma"]) <= 1 == s["gamma_max"]
    assert failed["status"] != "certified" or float(failed["gamma"]) > 1
    assert len(rows) == s["solves"] and 5.2 < s["best"] < 5.8  # gamma 0.74 at 5.2, 1.2 at 5.73 (measured)
    assert f"largest certified r2 at r1 = 0 with gamma <= 1: {s['best']:g} [0, {s['best']:g}]" in res.output
    assert f"{s['solves']} solves in {s['rounds']} rounds" in res.output
    again = CliRunner().invoke(main, [*args, "--resume"])
    assert again.exit_code == 0 and f"0 rows computed, {s['solves']} resumed" in again.output
    assert json.loads(out.with_name(out.name + ".json").read_text())["searches"][0]["best"] == s["best"]


def test_search_options_are_checked() -> None:
    cases = [
        (["--max-r2", "--intervals", "0,1"], "--intervals: does not go with --max-r2"),
        (["--max-r2", "--max-width"], "give either --max-r2 or --max-width"),
        (["--r1", "0", "--width", "1", "--gamma-max", "2"], "--gamma-max: goes with --max-r2 or --max-width"),
        (["--max-r2", "--r1", "1", "--start", "0.5", "--limit", "0.2"], "floor <= start <= limit"),
    ]
    for extra, msg in cases:
        res = CliRunner().invoke(main, ["sweep", str(R1_ZERO), "--workers", "0", *extra])
        assert res.exit_code == 2, (extra, res.output)
        assert msg in res.output
