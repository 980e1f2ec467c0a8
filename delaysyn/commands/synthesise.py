"""`delaysyn synthesise`: the direct method (or Theorem 2, Algorithm 1), then a fresh verified analysis."""

from __future__ import annotations

import sys
import time
from typing import Any

import click

from delaysyn.commands._common import (
    AT_LEAST_ONE_NUMBER,
    COUNT_NUMBER,
    EXIT_NOT_CERTIFIED,
    EXIT_OK,
    FINITE_NUMBER,
    MARGIN_HELP,
    MARGIN_SHOWN,
    NON_NEGATIVE_NUMBER,
    POSITIVE_NUMBER,
    _fail,
    _fmt,
    _load,
    check_interval_options,
    checked,
    coloured,
    console,
    degree_option,
    distinct,
    from_option,
    interrupted,
    max_degree_option,
    max_memory_option,
    refine_budget_option,
    refine_option,
    render,
    result_of,
    shown,
    solver_option,
    write,
)
from delaysyn.commands.verify import verify_json, verify_ok, verify_result
from delaysyn.errors import DelaysynError
from delaysyn.options import DEFAULTS, ITERATIONS, SynthesisOptions


@click.command()
@click.argument("problem", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=str, help="Write the result as JSON.")
@click.option("--log", "log", type=str, help="Write the iterations as CSV.")
@click.option("--r1", type=NON_NEGATIVE_NUMBER, help="Override the lower delay bound.")
@click.option("--r2", type=POSITIVE_NUMBER, help="Override the upper delay bound.")
@click.option(
    "--method",
    type=click.Choice(["direct", "algorithm1"]),
    show_default="direct",
    help="direct: quasi-Newton descent on Theorem 1's gamma*(K); algorithm1: (64)-(71).",
)
@click.option(
    "--iterations",
    type=COUNT_NUMBER,
    show_default=", ".join(f"{k} {v}" for k, v in ITERATIONS.items()),
    help="Maximum number of steps (direct: per start; 0: the starts only).",
)
@click.option(
    "--starts",
    type=AT_LEAST_ONE_NUMBER,
    show_default=str(DEFAULTS["starts"]),
    help="Direct: descend from the N best starts.",
)
@click.option(
    "--time-limit",
    type=POSITIVE_NUMBER,
    show_default=f"{DEFAULTS['time_limit']:g}",
    help="Seconds for the search (starts and descents); the final analysis then has what is left and 30 s "
    "more.",
)
@click.option(
    "--alpha3", type=FINITE_NUMBER, show_default="0.5", help="alpha_{3hat} of Theorem 2 (Remark 7)."
)
@click.option(
    "--alpha-search/--no-alpha-search",
    default=None,
    help="Theorem 2 on the grid of alpha_{3hat}: without either flag, tried when the given alpha gives no "
    "certified start (direct: when no start at all is certified); --alpha-search: direct tries "
    "every alpha; --no-alpha-search: the given alpha only.",
)
@click.option("--rho1", type=NON_NEGATIVE_NUMBER, help="Weight of ||H - H~||_F^2 in Algorithm 1.")
@click.option("--rho2", type=NON_NEGATIVE_NUMBER, help="Weight of ||K - K~||_F^2 in Algorithm 1.")
@click.option("--epsilon", type=POSITIVE_NUMBER, help="Relative-step tolerance of Algorithm 1.")
@solver_option
@click.option("--margin", type=POSITIVE_NUMBER, default=None, show_default=MARGIN_SHOWN, help=MARGIN_HELP)
@click.option(
    "--verify", "run_verify", is_flag=True, help="Check the result with `delaysyn verify` (exit 1 if not ok)."
)
@click.option("--no-conservatism", is_flag=True, help="Skip the final gain's constant-delay lower bound.")
@degree_option
@refine_option
@max_degree_option
@refine_budget_option
@click.option(
    "--max-gain",
    type=POSITIVE_NUMBER,
    show_default="the file's synthesis.max_gain, else none",
    help="Bound on ||K||_2 that every gain satisfies.",
)
@max_memory_option
@from_option
def synthesise(
    problem: str,
    output: str | None,
    log: str | None,
    r1: float | None,
    r2: float | None,
    method: str | None,
    iterations: int | None,
    starts: int | None,
    time_limit: float | None,
    alpha3: float | None,
    alpha_search: bool | None,
    rho1: float | None,
    rho2: float | None,
    epsilon: float | None,
    solver: str | None,
    margin: float | None,
    run_verify: bool,
    no_conservatism: bool,
    degree: int | None,
    refine: str | None,
    max_degree: int,
    refine_budget: float,
    max_gain: float | None,
    max_memory: float | None,
    source: str | None,
) -> None:
    """A state-feedback gain K and its certified gamma (the direct method, or Theorem 2 and Algorithm 1)."""
    from delaysyn.outputs import write_csv, write_json
    from delaysyn.synthesis import synthesise as run

    out = checked(output, "--output", (problem,))
    log_out = checked(log, "--log", (problem,))
    distinct(out, log_out)
    con = console(stderr=True)
    record = _Record(problem, out, log_out)
    check = None
    try:
        t0 = time.perf_counter()
        pb = _load(problem)
        t_load = time.perf_counter() - t0
        check_interval_options(r1, r2, (pb.r1, pb.r2))
        start_gains, degree = _from(source, pb, degree)
        planned = SynthesisOptions.resolve(pb, method=method, iterations=iterations, starts=starts)
        record.context(pb, r1, r2)
        with _progress(con, planned.planned_steps()) as progress:
            record.progress = progress
            res = run(
                pb, r1, r2, method=method, alpha3=alpha3, alpha_search=alpha_search, iterations=iterations,
                starts=starts, time_limit=time_limit, rho1=rho1, rho2=rho2, epsilon=epsilon, solver=solver,
                margin=margin, callback=record, on_best=record, max_memory=max_memory,
                conservatism=not no_conservatism,
                start_gains=start_gains, degree=degree, refine=refine, max_degree=max_degree,
                refine_budget=refine_budget, max_gain=max_gain, file=problem,
            )  # fmt: skip
        res = res.with_load_time(t_load)
        if out is not None:  # kept before any table is printed
            write(write_json, out, res.to_dict())
        printed = render(_print, res, what=f"{problem}: the table could not be printed")
        if run_verify:
            check = _verified(pb, res, problem)
    except KeyboardInterrupt:
        interrupted(record.keep())
    except DelaysynError as err:
        if record.best is None:
            _fail(err.with_context(file=problem))
        click.echo(f"error: {err.with_context(file=problem)}", err=True)
        sys.exit(record.keep_failed(str(err.with_context(file=problem))))
    if out is not None:
        write(write_json, out, {**res.to_dict(), **verify_json(check)})
    if log_out is not None:
        write(write_csv, log_out, res.iteration_rows())
    sys.exit(EXIT_OK if res.certified and verify_ok(check) and printed else EXIT_NOT_CERTIFIED)


def _from(source: str | None, pb: Any, degree: int | None) -> tuple[list[Any] | None, int | None]:
    """``--from``: that result's gain as a start, and its basis degree unless ``--degree`` is given."""
    if source is None:
        return None, degree
    got = result_of(source, pb)
    if degree is None:
        degree = _result_degree(source)
    return [got["K"]], degree


def _result_degree(source: str) -> int | None:
    """The basis degree of an analyse/synthesise JSON result (``basis.degree``, ``final.basis.degree``)."""
    import json
    from pathlib import Path

    try:
        data = json.loads(Path(source).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    for basis in (data.get("basis"), (data.get("final") or {}).get("basis")):
        if isinstance(basis, dict) and isinstance(basis.get("degree"), int) and 0 <= basis["degree"] <= 20:
            return int(basis["degree"])
    return None


def _verified(pb: Any, res: Any, problem: str) -> Any:
    """``--verify``: the report, or a failed report with the message when the check itself raises."""
    try:
        return verify_result(pb, res, problem)
    except DelaysynError as err:
        res.partial.append(f"verify failed: {err}")
        return _FailedCheck(str(err))


class _FailedCheck:
    """A ``--verify`` that could not be computed: not ok, its message in the JSON's ``verify``."""

    def __init__(self, message: str) -> None:
        self.message = message
        self.ok = False

    def to_dict(self) -> dict[str, Any]:
        return {"ok": False, "error": self.message}


class _Record:
    """The synthesis callback: the progress, the ``--log`` rows written as they come, the best gain.

    Every new best certified gain is written to ``-o`` at once (``"status": "running"``); on
    Ctrl-C :meth:`keep` writes it marked ``"status": "interrupted"``.  Either is a result that
    ``verify --from`` reads (its gain, delay, basis degree and provenance); neither is re-verified
    by a final analysis.
    """

    def __init__(self, problem: str, out: Any, log: Any) -> None:
        self.problem, self.out, self.log = problem, out, log
        self.rows: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None
        self.progress: Any = None
        self.header: dict[str, Any] = {"problem": problem}

    def context(self, pb: Any, r1: float | None, r2: float | None) -> None:
        """The problem's name, delay interval and provenance for the JSON written before the end."""
        from delaysyn.provenance import provenance

        delay = {"r1": pb.r1 if r1 is None else r1, "r2": pb.r2 if r2 is None else r2}
        self.header = {"problem": pb.name, "delay": delay, "provenance": provenance(pb)}

    def __call__(self, row: dict[str, Any]) -> None:
        phase = row.get("phase", "iteration")
        if phase == "best":
            self.best = {"gamma": row.get("gamma"), "K": row.get("K"), "phase": phase,
                         "source": row.get("source"), "degree": row.get("degree")}  # fmt: skip
            self._write_best("running", "the best certified gain so far; the synthesis is running")
            return
        if self.progress is not None:
            self.progress(row)
        if phase == "theorem2":
            row = {**row, "source": f"theorem2 alpha3={_fmt(row.get('alpha3'))}",
                   "certified": row.get("analysis_status") == "certified"}  # fmt: skip
        if phase in ("start", "iteration", "theorem2"):
            self.rows.append(_log_row(row, "iteration" if phase == "iteration" else "start"))
            if self.log is not None:
                from delaysyn.outputs import csv_text, write_text

                columns = list(dict.fromkeys(k for r in self.rows for k in r))
                write(write_text, self.log, csv_text(self.rows, columns))

    def _write_best(self, status: str, note: str, **extra: Any) -> None:
        from delaysyn.outputs import write_json

        if self.out is None or self.best is None or self.out.is_stdout:
            return
        best = {k: v for k, v in self.best.items() if k != "degree"}
        data = {**self.header, "status": status, **best, "basis": {"degree": self.best.get("degree")},
                "note": f"{note}; certified by Theorem 1 during the search, not re-verified by a final "
                "analysis",
                **extra}  # fmt: skip
        write(write_json, self.out, data)

    def keep(self) -> str:
        """Write what is kept after an interruption; the line that says so."""
        said = [f"{len(self.rows)} steps"]
        if self.log is not None and self.rows:
            said[0] += f" in {shown(self.log.shown)}"
        if self.out is not None and self.best is not None:
            self._write_best("interrupted", "the best certified gain when interrupted", interrupted=True)
            if self.out.is_stdout:
                from delaysyn.outputs import write_json

                data = {**self.header, "status": "interrupted", "interrupted": True, **self.best}
                write(write_json, self.out, data)
            said.append(f"best certified gamma {_fmt(self.best['gamma'])} in {shown(self.out.shown)}")
        elif self.out is not None:
            said.append(f"no certified gain yet ({shown(self.out.shown)} not written)")
        return "; ".join(said) + " kept"

    def keep_failed(self, message: str) -> int:
        """After an error that came once a gain was certified: write it with the message; exit 1."""
        self._write_best("partial", "the best certified gain when the synthesis failed", partial=[message])
        if self.out is not None:
            click.echo(f"the best certified gain is kept in {shown(self.out.shown)}", err=True)
        return EXIT_NOT_CERTIFIED


def _log_row(row: dict[str, Any], phase: str) -> dict[str, Any]:
    """A callback row in the columns of :meth:`SynthesisResult.iteration_rows` (``won`` unknown yet)."""
    import numpy as np

    from delaysyn.results import jsonable

    start = phase == "start"
    flat = {
        "iteration": 0 if start else row.get("iteration"),
        "gamma": row.get("gamma"),
        "step": row.get("step"),
        "relative_improvement": row.get("relative_improvement"),
        "certified": row.get("certified"),
        "status": "start" if start else row.get("status"),
        "solve_time_s": row.get("solve_time"),
        "start": row.get("source") if start else row.get("start"),
        "won": None,
    }
    if row.get("K") is not None:
        for (i, j), val in np.ndenumerate(np.atleast_2d(np.asarray(row["K"], float))):
            flat[f"K_{i}_{j}"] = val
    return jsonable(flat)


class _progress:
    """A progress bar over the steps, with the phase (Theorem 2, starts, iterations) and the best gamma.

    On a terminal a rich bar; otherwise one line per event on stderr.
    """

    def __init__(self, con: Any, total: int) -> None:
        self.con, self.total, self.best, self.bar, self.task = con, max(total, 1), None, None, None

    def __enter__(self) -> _progress:
        if self.con.is_terminal:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self.bar = Progress(
                TextColumn("{task.fields[phase]}"), BarColumn(), TextColumn("gamma {task.fields[gamma]}"),
                TimeElapsedColumn(), console=self.con,
            )  # fmt: skip
            self.bar.__enter__()
            self.task = self.bar.add_task("synthesis", total=self.total, phase="Theorem 2", gamma="-")
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)

    def __call__(self, row: dict[str, Any]) -> None:
        phase = row.get("phase", "iteration")
        g = row.get("gamma")
        if g is not None and (self.best is None or g < self.best):
            self.best = g
        what = {
            "theorem2": f"Theorem 2 (alpha3 {_fmt(row.get('alpha3'))})",
            "start": f"start {row.get('source')}",
        }.get(phase, f"iteration {row.get('iteration')} from {row.get('start')}")
        if self.bar is not None:
            step = 1 if phase == "iteration" else 0
            self.bar.update(self.task, advance=step, phase=what, gamma=_fmt(self.best))
        else:
            click.echo(f"{what}: gamma {_fmt(g)} (best {_fmt(self.best)})", err=True)


def _theorem2_lines(th2: dict[str, Any]) -> list[tuple[str, str]]:
    """The rows for Theorem 2: every alpha_{3hat} tried and its outcome, the one used, a hint."""
    from delaysyn.synthesis_stages import GRID_NOT_TRIED

    rows = []
    hat3 = th2.get("hat3")
    alpha = th2.get("alpha") or {}
    others = {k: v for k, v in alpha.items() if v and str(k) != str(hat3)}
    for e in th2.get("tried") or []:
        said = str(e["status"])
        if e.get("gamma_theorem2") is not None:
            said += f", its bound {_fmt(e['gamma_theorem2'])}"
        if e.get("analysis_status") is not None:
            said += f"; Theorem 1 at its K {e['analysis_status']} gamma {_fmt(e.get('gamma'))}"
        rows.append(("Theorem 2", f"alpha3 = {e['alpha3']:g}: {said}"))
    used = alpha.get(hat3, alpha.get(str(hat3)))
    fixed = f"; other alphas {others}" if others else "; other alphas 0"
    rows.append(("alpha grid", f"{th2.get('grid', '-')}; used alpha3 = {_fmt(used)}{fixed}"))
    if th2.get("grid") == GRID_NOT_TRIED and all(e["status"] != "certified" for e in th2.get("tried") or []):
        rows.append(("hint", "Theorem 2 failed at the given alpha: try the alpha grid (--alpha-search)"))
    return rows


def _print(res: Any) -> None:
    from rich.table import Table

    from delaysyn.synthesis_checks import gain_norm

    t = Table(title=f"{res.problem}: synthesis", show_header=False)
    t.add_row("status", res.status)
    t.add_row("K", "-" if res.K is None else str(res.K.round(6).tolist()))
    t.add_row("gamma (Theorem 1, verified)", _fmt(res.gamma))
    cons = res.final.conservatism if res.final is not None else None
    if cons and cons.get("gamma_lower") is None:
        t.add_row("constant-delay lower bound", f"not computed: {cons.get('reason') or '-'}")
    elif cons:
        t.add_row(
            "constant-delay lower bound",
            f"{_fmt(cons.get('gamma_lower'))} at r = {_fmt(cons.get('at_r'))}, "
            f"ratio {_fmt(cons.get('ratio'), 5)}",
        )
    for name, text in _theorem2_lines(res.theorem2):
        t.add_row(name, text)
    if res.method == "direct":
        t.add_row("starts", ", ".join(f"{s['source']} {_fmt(s.get('gamma'))}" for s in res.starts) or "-")
        seq = " > ".join(_fmt(g, 7) for g in res.gammas)
        t.add_row("won", f"{res.start.get('source', '-')}: gammas {seq}")
        t.add_row("direct", f"{len(res.iterations)} steps in all, stop: {res.stop}")
    else:
        t.add_row("Algorithm 1", f"{len(res.iterations)} iterations, stop: {res.stop}")
    t.add_row("delay", f"[{res.r1:g}, {res.r2:g}] ({res.case})")
    if res.final is not None and res.final.basis.get("degree"):
        t.add_row("basis", f"degree {res.final.basis['degree']}")
    if res.K is not None:
        bound = res.settings.get("max_gain")
        t.add_row("||K||_2", _fmt(gain_norm(res.K)) + (f" (max_gain {bound:g})" if bound else ""))
    for message in res.partial:
        t.add_row("partial", message)
    for message in res.warnings:
        t.add_row("warning", coloured("warning", "yellow", f": {message}"))
    if res.diagnosis is not None:
        kind = res.diagnosis.kind.replace("_", " ")
        t.add_row("diagnosis", coloured(kind, "yellow", f": {res.diagnosis.message}"))
        if res.diagnosis.next:
            t.add_row("next", res.diagnosis.next)
    t.add_row("time", ", ".join(f"{k} {v:.2f}s" for k, v in res.timing.items() if isinstance(v, float)))
    console().print(t)
