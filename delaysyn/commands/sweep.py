"""`delaysyn sweep`: many delay intervals (or the largest certified one), in parallel, resumable.

No mathematics here: the grids, executors, output files and the search are in
:mod:`delaysyn.sweeps`.  Exit codes: 0 every row certified (every search found a certified
value), 1 otherwise, 2 bad input or an output in use; 130 interrupted (rows kept, resume with
``--resume``).
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Any

import click

from delaysyn.checks import SEARCH_BOUNDS
from delaysyn.commands._common import (
    AT_LEAST_ONE_NUMBER,
    COUNT_NUMBER,
    EXIT_BAD_INPUT,
    EXIT_NOT_CERTIFIED,
    EXIT_OK,
    EXIT_WRITE_FAILED,
    MARGIN_HELP,
    MARGIN_SHOWN,
    NON_NEGATIVE_NUMBER,
    POSITIVE_NUMBER,
    TIME_LIMIT_HELP,
    Number,
    _fail,
    _fmt,
    _parse_gain,
    degree_option,
    max_degree_option,
    refine_budget_option,
    refine_option,
    refine_policy,
    solver_option,
)
from delaysyn.errors import DelaysynError

EXIT_INTERRUPTED = 130
CLI_NAMES = {"intervals": "--intervals", "r1": "--r1", "r2": "--r2", "width": "--width"}
#: Options passed to the synthesis of a row (--mode synthesise only).
SYNTHESIS_OPTIONS = ("method", "alpha_search", "starts", "iterations")


@click.command()
@click.argument("problems", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False),
    help="CSV of the rows (NAME.json, NAME.journal and NAME.lock beside it).",
)
@click.option("--intervals", help="Explicit intervals 'r1,r2;r1,r2' (e.g. Table 1: '0.98,1.25;1,1.23').")
@click.option("--r1", help="r1 values: START:STOP:STEP or a list 'a,b,c' (with --width or --r2).")
@click.option("--r2", help="r2 values: START:STOP:STEP or a list (full grid, r2 >= r1 only).")
@click.option("--width", type=NON_NEGATIVE_NUMBER, help="r2 = r1 + WIDTH for every r1 (as in Table 2).")
@click.option(
    "--mode", type=click.Choice(["analyse", "synthesise"]), show_default="the file's sweep.mode, or analyse",
    help="analyse: Theorem 1; synthesise: a gain per interval.",
)  # fmt: skip
@click.option("--max-r2", "max_r2", is_flag=True, help="Search the largest certified r2 at each --r1.")
@click.option(
    "--max-width", "max_width", is_flag=True, help="Search the widest certified interval around --centre."
)
@click.option(
    "--centre", "--center", "centre", show_default="the file's midpoint", help="Centre(s) of --max-width."
)
@click.option(
    "--tol",
    type=Number(SEARCH_BOUNDS["tol"]),
    default=1e-3,
    show_default=True,
    help="Width of the final bracket of a search (1e-9 to 1e4).",
)
@click.option(
    "--step",
    type=Number(SEARCH_BOUNDS["step"]),
    default=0.1,
    show_default=True,
    help="First bracketing step of a search (1e-9 to 1e4).",
)
@click.option(
    "--start",
    type=Number(SEARCH_BOUNDS["start"]),
    show_default="the file's r2, or r1 + step",
    help="First point of a search, 0 to 1e4.",
)
@click.option(
    "--limit",
    type=Number(SEARCH_BOUNDS["limit"]),
    show_default="max(100, 2 start)",
    help="Largest r2 (or width) a search tries, up to 1e4.",
)
@click.option(
    "--gamma-max",
    type=NON_NEGATIVE_NUMBER,
    help="A search counts a point only if certified with gamma <= this.",
)
@click.option(
    "--batch",
    type=AT_LEAST_ONE_NUMBER,
    default=1,
    show_default=True,
    help="Points per search round: 1 is bisection, k > 1 k-section (fewer rounds with k workers).",
)
@click.option("--resume", is_flag=True, help="Keep the rows already in the CSV and compute only the others.")
@click.option("--overwrite", is_flag=True, help="Start again even if the CSV exists.")
@click.option(
    "--workers", type=COUNT_NUMBER, show_default="the cores",
    help="Worker processes, at most the cores (0: in this process).",
)  # fmt: skip
@click.option("--oversubscribe", is_flag=True, help="Allow more --workers than cores.")
@click.option("--scheduler", help="A Dask distributed scheduler, tcp://HOST:PORT, instead of local workers.")
@click.option(
    "--no-reuse", is_flag=True, help="A fresh process and problem parse per row (for measurements)."
)
@solver_option
@click.option("--margin", type=POSITIVE_NUMBER, default=None, show_default=MARGIN_SHOWN, help=MARGIN_HELP)
@click.option("--gamma", type=POSITIVE_NUMBER, help="Check this L2-gain level instead of minimising gamma.")
@degree_option
@refine_option
@max_degree_option
@refine_budget_option
@click.option("--time-limit", type=POSITIVE_NUMBER, help=TIME_LIMIT_HELP)
@click.option(
    "--method", type=click.Choice(["direct", "algorithm1"]), help="Synthesis method (--mode synthesise)."
)
@click.option("--alpha-search", is_flag=True, help="Theorem 2 on a grid of alpha_{3hat} (--mode synthesise).")
@click.option("--starts", type=AT_LEAST_ONE_NUMBER, help="Direct method: starts to descend from.")
@click.option("--iterations", type=COUNT_NUMBER, help="Synthesis steps (direct: per start).")
@click.option("--gain", help="The gain K, e.g. '[[0.65, -2.6]]': analysed, or a start of the synthesis.")
@click.option(
    "--from",
    "source",
    type=click.Path(dir_okay=False),
    help="An analyse/synthesise JSON result of the same problem: its K, as --gain.",
)
@click.option(
    "--plot",
    type=click.Path(dir_okay=False),
    help="A PNG: gamma against r2 and the certified map over (r1, r2) (needs delaysyn[plot]).",
)
@click.option(
    "--no-conservatism",
    is_flag=True,
    help="Skip analyse's constant-delay lower bound gamma_lower (about 0.7 s a row on Example 4.1).",
)
def sweep(problems: tuple[str, ...], output: str | None, **opts: Any) -> None:
    """Many delay intervals: one row per (file, [r1, r2]); or the largest certified r2 / width."""
    from delaysyn import sweeps as sw

    opts["output"] = output
    try:
        plan = _plan(problems, opts)
        output_obj = _output(output, plan, opts) if output else None
        workers = opts["workers"]
        if workers is not None and not opts["scheduler"]:
            workers, note = sw.cap_workers(workers, oversubscribe=opts["oversubscribe"])
            if note:
                click.echo(note, err=True)
        executor = sw.make_executor(workers, opts["scheduler"], reuse=not opts["no_reuse"])
    except DelaysynError as err:
        _fail(err)
    code = _run(plan, output_obj, executor, opts)
    sys.exit(code)


# ---------------------------------------------------------------------------
# the plan: problems, tasks, searches


def _plan(problems: tuple[str, ...], opts: dict[str, Any]) -> dict[str, Any]:
    """Load every file and make its tasks (or its search points); check the options on the way."""
    from delaysyn import sweeps as sw
    from delaysyn.provenance import provenance
    from delaysyn.solvers.chain import solver_chain

    search = _check_options(opts)
    if opts["plot"] is not None:
        _check_plot(opts["plot"], problems, opts)
    cli_intervals = None if search else sw.intervals_from({k: opts[k] for k in CLI_NAMES}, CLI_NAMES)
    settings = _settings(opts)
    solver_chain(settings["solver"])  # an unknown solver is bad input, before any work
    gain, source = _given_gain(opts)
    if gain is not None:
        settings["gain"] = gain.tolist()
    items = [_item(path, opts, search, cli_intervals, settings) for path in problems]
    for it in items:
        _check_gain(it, gain, source, opts)
    modes = sorted({it["mode"] for it in items})
    return {
        "items": items,
        "search": search,
        "settings": {**settings, "mode": ",".join(modes)},
        "columns": sw.columns_for((it["problem"].p, it["problem"].n) for it in items),
        "provenance": [provenance(it["problem"]) for it in items],
    }


def _check_plot(path: str, problems: tuple[str, ...], opts: dict[str, Any]) -> None:
    """``--plot``: a .png in an existing directory, not an input nor the CSV; matplotlib installed."""
    from delaysyn.plots import require_matplotlib

    target = Path(path)
    if target.suffix.lower() != ".png":
        raise DelaysynError(f"{path} must be a .png file", field="--plot")
    if not target.parent.is_dir():
        raise DelaysynError(f"there is no directory {target.parent} for {target.name}", field="--plot")
    for other in (*problems, opts.get("output"), opts.get("source")):
        if other is not None and Path(other).resolve() == target.resolve():
            raise DelaysynError(f"{path} is also an input or the CSV: choose another name", field="--plot")
    require_matplotlib()


def _given_gain(opts: dict[str, Any]) -> tuple[Any, dict[str, Any] | None]:
    """The gain of ``--gain`` or ``--from`` (None: the problem's), and the ``--from`` result."""
    from delaysyn.verification import read_result

    if opts["gain"] is not None and opts["source"] is not None:
        raise DelaysynError("give --gain or --from, not both", field="--gain")
    if opts["source"] is None:
        return _parse_gain(opts["gain"]), None
    try:
        data = read_result(opts["source"])
    except DelaysynError as err:
        raise err.with_context(field="--from") from None
    return data["K"], data


def _check_gain(item: dict[str, Any], gain: Any, source: dict[str, Any] | None, opts: dict[str, Any]) -> None:
    """The given gain fits the problem (p x n), and a ``--from`` result is one of this problem."""
    from delaysyn.model import check_gain
    from delaysyn.provenance import check_same_problem

    if gain is None:
        return
    pb, name = item["problem"], "--from" if source is not None else "--gain"
    if source is not None:
        check_same_problem(pb, source, f"--from {opts['source']}")
    try:
        check_gain(pb, gain)
    except DelaysynError as err:
        raise DelaysynError(f"{err.message} for problem {pb.name!r}", file=item["path"], field=name) from None


def _check_options(opts: dict[str, Any]) -> str | None:
    """The search asked for (``max_r2``, ``max_width`` or None), after checking the combinations."""
    if opts["max_r2"] and opts["max_width"]:
        raise DelaysynError("give either --max-r2 or --max-width", field="--max-width")
    if opts["resume"] and opts["overwrite"]:
        raise DelaysynError("give either --resume or --overwrite", field="--overwrite")
    search = "max_r2" if opts["max_r2"] else "max_width" if opts["max_width"] else None
    if search:
        refused = ("intervals", "r2", "width") + (("r1",) if search == "max_width" else ())
        for k in refused:
            if opts[k] is not None:
                raise DelaysynError(f"does not go with --{search.replace('_', '-')}", field=CLI_NAMES[k])
        return search
    if opts["centre"] is not None:
        raise DelaysynError("goes with --max-width only", field="--centre")
    for k in ("start", "limit", "gamma_max"):
        if opts[k] is not None:
            raise DelaysynError("goes with --max-r2 or --max-width", field="--" + k.replace("_", "-"))
    if opts["batch"] != 1:
        raise DelaysynError("goes with --max-r2 or --max-width", field="--batch")
    return None


def _settings(opts: dict[str, Any]) -> dict[str, Any]:
    """The options that change the numbers (a resumed sweep must have the same)."""
    from delaysyn.solvers import DEFAULT_MARGIN, DEFAULT_SOLVER

    return {
        "solver": (opts["solver"] or DEFAULT_SOLVER).upper(),
        "margin": DEFAULT_MARGIN if opts["margin"] is None else opts["margin"],
        "gamma": opts["gamma"],
        "time_limit": opts["time_limit"],
        "conservatism": not opts["no_conservatism"],
        **_refine_settings(opts),
        **{k: opts[k] for k in SYNTHESIS_OPTIONS if opts[k] not in (None, False)},
    }


def _refine_settings(opts: dict[str, Any]) -> dict[str, Any]:
    """``--degree``, ``--refine`` and their limits (as for analyse), where they apply."""
    policy = refine_policy(opts["refine"], opts["degree"])
    out: dict[str, Any] = {"refine": policy} if opts["degree"] is None else {"degree": opts["degree"]}
    if opts["degree"] is not None and policy != "off":
        out["refine"] = policy
    if policy != "off":
        out.update(max_degree=opts["max_degree"], refine_budget=opts["refine_budget"])
    return out


def _item(
    path: str,
    opts: dict[str, Any],
    search: str | None,
    cli_intervals: list[tuple[float, float]] | None,
    settings: dict[str, Any],
) -> dict[str, Any]:
    """One problem file: its mode and its tasks (a sweep) or its search points ``at``."""
    from delaysyn import sweeps as sw
    from delaysyn.problem import load_problem

    try:
        pb = load_problem(path)
        text = Path(path).read_bytes().decode("utf-8-sig")
        section = sw.section_options(pb.sweep)
    except DelaysynError as err:
        raise err.with_context(file=path) from None
    mode = opts["mode"] or section.get("mode") or "analyse"
    if mode == "synthesise" and pb.p == 0:
        raise DelaysynError(
            f"problem {pb.name!r} has no input u (p = 0): there is no gain to synthesise; use --mode analyse",
            file=path,
            field="--mode" if opts["mode"] else "sweep.mode",
        )
    for key in ("gamma", "time_limit", "degree", "refine"):
        if mode == "synthesise" and opts[key] is not None:
            raise DelaysynError("goes with --mode analyse only", field="--" + key.replace("_", "-"))
    for key in SYNTHESIS_OPTIONS:
        if mode == "analyse" and opts[key] not in (None, False):
            raise DelaysynError("goes with --mode synthesise only", field="--" + key.replace("_", "-"))
    item = {"path": path, "problem": pb, "text": text, "mode": mode}
    if search == "max_r2":
        item["at"] = sw.parse_values(opts["r1"], "--r1") if opts["r1"] is not None else (pb.r1,)
    elif search == "max_width":
        centre = sw.round_delay((pb.r1 + pb.r2) / 2)
        item["at"] = sw.parse_values(opts["centre"], "--centre") if opts["centre"] is not None else (centre,)
    else:
        try:
            names = {k: f"sweep.{k}" for k in CLI_NAMES}
            intervals = cli_intervals or sw.intervals_from(section, names) or [(pb.r1, pb.r2)]
        except DelaysynError as err:
            raise err.with_context(file=path) from None
        item["tasks"] = sw.make_tasks(path, text, pb.name, intervals, mode, settings)
    return item


def _output(path: str, plan: dict[str, Any], opts: dict[str, Any]) -> Any:
    from delaysyn.sweeps import SweepOutput

    return SweepOutput(
        path,
        plan["columns"],
        plan["settings"],
        resume=opts["resume"],
        overwrite=opts["overwrite"],
        inputs=[it["path"] for it in plan["items"]],
    )


# ---------------------------------------------------------------------------
# running


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _run(plan: dict[str, Any], output: Any, executor: Any, opts: dict[str, Any]) -> int:
    from rich.console import Console

    from delaysyn import sweeps as sw
    from delaysyn.outputs import OutputError

    err_con = Console(stderr=True)
    progress = _Progress(err_con)
    try:
        session = sw.SweepSession(executor, output, progress)
    except DelaysynError as err:
        executor.close()
        _fail(err)
    _report_damaged(output)
    previous = signal.signal(signal.SIGTERM, _interrupt)  # a CI timeout keeps the rows too
    searches: list[dict[str, Any]] = []
    complete = True
    try:
        with progress:
            tasks = [t for it in plan["items"] for t in it.get("tasks", [])]
            if plan["search"]:
                searches = _searches(session, plan, opts)
            elif any(t.mode == "synthesise" for t in tasks):
                sw.run_chained(session, tasks)  # a gain found at one r2 starts the next
            else:
                session.run(tasks)
    except KeyboardInterrupt:
        complete = False
    except DelaysynError as err:
        session.close()
        executor.close()
        if isinstance(err, OutputError):
            _failed_write(err)
        _fail(err)
    finally:
        signal.signal(signal.SIGTERM, previous)
    try:
        report = session.finish(
            plan["settings"], complete=complete, searches=searches, provenance=plan["provenance"]
        )
        records = session.records()
    except OutputError as err:
        _failed_write(err)
    finally:
        session.close()
        executor.close()
    Console().print(_summary_table(report))
    for s in searches:
        click.echo(_search_line(s))
    if output is not None:
        click.echo(f"written: {output.csv}, {output.json}")
    if opts["plot"] is not None and not _plot(records, opts["plot"]):
        return EXIT_BAD_INPUT
    if not complete:
        click.echo(
            f"interrupted after {report['rows_computed']} new rows: run the same command with --resume "
            "to finish",
            err=True,
        )
        return EXIT_INTERRUPTED
    if plan["search"]:
        ok = all(s["best"] is not None for s in searches)
    else:
        asked = {t.key for it in plan["items"] for t in it["tasks"]}
        ok = all(r["status"] == "certified" for k, r in session.done.items() if k in asked)
    return EXIT_OK if ok else EXIT_NOT_CERTIFIED


def _failed_write(err: DelaysynError) -> None:
    """A write that failed during or after the work (a full disk): one line and exit 1."""
    click.echo(f"error: {err}", err=True)
    sys.exit(EXIT_WRITE_FAILED)


def _plot(records: list[dict[str, Any]], path: str) -> bool:
    """Draw the rows into ``path``; False (after one error line) if that failed."""
    from delaysyn.plots import plot_sweep

    try:
        plot_sweep(records, path)
    except DelaysynError as err:
        click.echo(f"error: {err}", err=True)
        return False
    click.echo(f"plot: {path}")
    return True


def _report_damaged(output: Any, most: int = 10) -> None:
    """One stderr line per damaged line of the resumed files (their rows are computed again)."""
    damaged = output.damaged if output is not None else []
    for line in damaged[:most]:
        click.echo(f"resume: skipped a damaged line (its row is computed again): {line}", err=True)
    if len(damaged) > most:
        click.echo(f"resume: ... and {len(damaged) - most} more damaged lines", err=True)


def _searches(session: Any, plan: dict[str, Any], opts: dict[str, Any]) -> list[dict[str, Any]]:
    from delaysyn import sweeps as sw

    out = []
    for it in plan["items"]:
        for at in it["at"]:
            spec = sw.SearchSpec(
                kind=plan["search"],
                at=at,
                tol=opts["tol"],
                step=opts["step"],
                start=opts["start"],
                limit=opts["limit"],
                gamma_max=opts["gamma_max"],
            )

            def make(intervals: list[tuple[float, float]], it: dict[str, Any] = it) -> list[Any]:
                pb = it["problem"]
                return sw.make_tasks(it["path"], it["text"], pb.name, intervals, it["mode"], plan["settings"])

            pb = it["problem"]
            res = sw.run_search(session, spec, make, (pb.r1, pb.r2), batch=opts["batch"])
            res["problem"] = pb.name
            out.append(res)
    return out


# ---------------------------------------------------------------------------
# printing


def _row_text(rec: dict[str, Any]) -> str:
    gamma = f" gamma {_fmt(rec.get('gamma'))}" if rec.get("gamma") is not None else ""
    secs = rec.get("total_time_s")
    took = f" ({secs:.2f} s)" if isinstance(secs, float) else ""
    failed = rec.get("status") in ("solver_error", "timeout", "error")
    msg = f": {rec['message'][:80]}" if failed and rec.get("message") else ""
    return f"{rec['problem']} [{rec['r1']:g}, {rec['r2']:g}] {rec['status']}{gamma}{took}{msg}"


class _Progress:
    """A rich progress bar on a terminal (done/total, ETA, the last row); plain lines otherwise."""

    def __init__(self, console: Any) -> None:
        self.con = console
        self.bar: Any = None
        self.task: Any = None

    def __enter__(self) -> _Progress:
        if self.con.is_terminal:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.bar = Progress(
                TextColumn("sweep"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                TextColumn("{task.fields[last]}"),
                console=self.con,
            )
            self.bar.__enter__()
            self.task = self.bar.add_task("rows", total=None, last="")
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)

    def __call__(self, event: str, rec: Any, done: int, total: int | None) -> None:
        if self.bar is not None:
            from rich.markup import escape

            fields = {"last": escape(_row_text(rec))} if rec is not None else {}
            self.bar.update(self.task, completed=done, total=total, **fields)
        elif rec is not None:
            click.echo(f"[{done}/{total if total is not None else '?'}] {_row_text(rec)}", err=True)


def _at(where: dict[str, Any] | None, key: str) -> str:
    if not where:
        return "-"
    return f"{_fmt(where[key])} [{where['r1']:g}, {where['r2']:g}]"


def _summary_table(report: dict[str, Any]) -> Any:
    from rich.markup import escape
    from rich.table import Table

    summary = report["summary"]
    t = Table(title=f"sweep: {summary['certified']}/{summary['total']} certified")  # digits only
    for col in ("problem", "certified", "best gamma", "worst gamma", "widest certified"):
        t.add_column(col)
    for name, s in summary["problems"].items():
        cells = (
            name,
            f"{s['certified']}/{s['total']}",
            _at(s["best_gamma"], "gamma"),
            _at(s["worst_gamma"], "gamma"),
            _at(s["largest_certified_interval"], "width"),
        )
        t.add_row(*(escape(c) for c in cells))
    rate = report.get("rows_per_s")
    t.caption = (
        f"{report['rows_computed']} rows computed, {report['rows_resumed']} resumed, "
        f"{report['wall_s']:.1f} s" + (f", {rate:.3g} rows/s" if rate else "")
    )
    return t


def _search_line(s: dict[str, Any]) -> str:
    what = "r2 at r1" if s["kind"] == "max_r2" else "width around"
    bound = f" with gamma <= {s['gamma_max']:g}" if s.get("gamma_max") is not None else ""
    head = f"{s['problem']}: largest certified {what} = {s['at']:g}{bound}: "
    tail = f"; {s['solves']} solves in {s['rounds']} rounds, {s['wall_s']:.1f} s"
    if s["best"] is None:
        return head + f"none (not certified at {_interval(s['failed_interval'])})" + tail
    gain = f", K {s['K']}" if s.get("K") is not None else ""
    value = f"{s['best']:g} {_interval(s['best_interval'])}, gamma {_fmt(s['gamma'])}{gain}"
    if s["failed"] is None:
        return head + f"{value}, certified up to the search limit" + tail
    why = f"; there: {s['failed_error']}" if s.get("failed_error") else ""
    return head + f"{value}; not certified at {s['failed']:g} (tolerance {s['tol']:g}){why}" + tail


def _interval(iv: list[float] | None) -> str:
    return "-" if not iv else f"[{iv[0]:g}, {iv[1]:g}]"
