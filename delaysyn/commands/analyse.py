"""`delaysyn analyse`: Theorem 1 on one or many problem files."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from delaysyn.commands._common import (
    EXIT_BAD_INPUT,
    EXIT_NOT_CERTIFIED,
    EXIT_OK,
    EXIT_WRITE_FAILED,
    MARGIN_HELP,
    MARGIN_SHOWN,
    NON_NEGATIVE_NUMBER,
    OUT_OF_MEMORY,
    POSITIVE_NUMBER,
    TIME_LIMIT_HELP,
    _fail,
    _fmt,
    _load,
    _parse_gain,
    check_gain_option,
    check_interval_options,
    checked,
    coloured,
    console,
    degree_option,
    distinct,
    from_option,
    hidden_alias,
    interrupted,
    max_degree_option,
    max_memory_option,
    one_line,
    refine_budget_option,
    refine_option,
    refine_policy,
    result_of,
    shown,
    solver_option,
    write,
)
from delaysyn.errors import DelaysynError
from delaysyn.lmi.names import LMI_35

if TYPE_CHECKING:  # the writers and the rerun commands are imported where a run uses them
    from delaysyn.outputs import Target
    from delaysyn.rerun import Rerun


@click.command()
@click.argument("problems", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=str, help="JSON file (one problem) or folder (several).")
@click.option("--r1", type=NON_NEGATIVE_NUMBER, help="Override the lower delay bound.")
@click.option("--r2", type=POSITIVE_NUMBER, help="Override the upper delay bound.")
@click.option("--gain", help="State-feedback gain K as a matrix, e.g. '[[0.65, -2.6]]'.")
@click.option("--gamma", type=POSITIVE_NUMBER, help="Check this L2-gain level instead of minimising gamma.")
@solver_option
@click.option("--margin", type=POSITIVE_NUMBER, default=None, show_default=MARGIN_SHOWN, help=MARGIN_HELP)
@click.option("--certificate", type=str, help="Save the decision matrices (.npz).")
@click.option(
    "--gamma-max",
    type=NON_NEGATIVE_NUMBER,
    help="Exit 1 when a certified gamma exceeds this level (CI gate).",
)
@hidden_alias("--max-gamma", "gamma_max", type=NON_NEGATIVE_NUMBER)
@click.option("--time-limit", type=POSITIVE_NUMBER, help=TIME_LIMIT_HELP)
@degree_option
@refine_option
@max_degree_option
@refine_budget_option
@click.option(
    "--verify", "run_verify", is_flag=True, help="Check the result with `delaysyn verify` (exit 1 if not ok)."
)
@click.option(
    "--tv-bound",
    is_flag=True,
    help="Add tv_lower, a lower bound over r(t) (`delaysyn bound`); exit 1 if above gamma.",
)
@click.option("--no-conservatism", is_flag=True, help="Skip the constant-delay lower bound gamma_lower.")
@max_memory_option
@from_option
def analyse(
    problems: tuple[str, ...],
    output: str | None,
    r1: float | None,
    r2: float | None,
    gain: str | None,
    gamma: float | None,
    solver: str | None,
    margin: float | None,
    certificate: str | None,
    gamma_max: float | None,
    time_limit: float | None,
    degree: int | None,
    refine: str | None,
    max_degree: int,
    refine_budget: float,
    run_verify: bool,
    tv_bound: bool,
    no_conservatism: bool,
    max_memory: float | None,
    source: str | None,
) -> None:
    """Theorem 1: stability and dissipativity for every r(t) in [r1, r2]."""
    try:
        K = _parse_gain(gain)
        if gain is not None and source is not None:
            raise DelaysynError("give --gain or --from, not both", field="--gain")
    except DelaysynError as err:
        _fail(err)
    settings = Settings(
        r1=r1, r2=r2, K=K, gamma=gamma, solver=solver, margin=margin, time_limit=time_limit,
        degree=degree, refine=refine_policy(refine, degree), max_degree=max_degree,
        refine_budget=refine_budget, conservatism=not no_conservatism,
        max_memory=max_memory, run_verify=run_verify, tv_bound=tv_bound, source=source, refine_given=refine,
    )  # fmt: skip
    batch = Batch(problems, output, certificate)
    try:
        for path in problems:
            run_file(path, settings, batch)
    except KeyboardInterrupt:
        batch.finish()
        interrupted(batch.kept())
    batch.finish()
    sys.exit(batch.exit_code(gamma_max))


@dataclass(frozen=True)
class Settings:
    """The options applied to every problem file of an ``analyse`` run."""

    r1: float | None = None
    r2: float | None = None
    K: Any = None
    gamma: float | None = None
    solver: str | None = None
    margin: float | None = None
    time_limit: float | None = None
    degree: int | None = None
    refine: str = "auto"  # auto, on or off (delaysyn.refine.analyse_refined)
    max_degree: int = 8
    refine_budget: float = 60.0
    conservatism: bool = True
    max_memory: float | None = None
    run_verify: bool = False
    tv_bound: bool = False
    source: str | None = None  # --from: a result of this problem (its gain and interval)
    refine_given: str | None = None  # --refine as given (None: the default)


@dataclass(eq=False)  # (an item is itself: the same file twice is two items)
class Item:
    """One problem file of a run: its result and the checks on it, or the error that stopped it."""

    path: str
    result: Any = None  # AnalysisResult
    extra: dict[str, Any] = field(default_factory=dict)  # {"verify": ...}, {"tv_lower": ...}
    checks_ok: bool = True  # --verify and --tv-bound found nothing wrong
    error: str | None = None  # why there is no result (a bad file, or an internal error)
    internal: bool = False  # an unexpected exception (a bug), not a bad file
    faults: list[str] = field(default_factory=list)  # what failed after the result (it is kept)

    def json(self) -> dict[str, Any]:
        return {**self.result.to_dict(), **self.extra}

    def row(self) -> dict[str, Any]:
        """The summary.csv row (an error row: the file, status ``error`` and the message)."""
        if self.result is None:
            return {
                "problem": Path(self.path).stem,
                "status": "error",
                "file": self.path,
                "message": self.error,
            }
        return {**self.result.csv_row(), "file": self.path, "message": "; ".join(self.faults)}


def analyse_file(path: str, s: Settings) -> tuple[Any, Any]:
    """Load one problem file and run Theorem 1 (or the refinement) on it; (problem, result).

    Raises
    ------
    DelaysynError
        A bad file or option, or a program too large for the memory (``--max-memory``).
    """
    from delaysyn.refine import analyse_refined, with_degree

    t0 = time.perf_counter()
    pb = _load(path)
    t_load = time.perf_counter() - t0
    if s.degree is not None:
        pb = with_degree(pb, s.degree)
    r1, r2, K = s.r1, s.r2, s.K
    if s.source is not None:  # --from: that result's gain, and its interval unless given
        got = result_of(s.source, pb)
        check_interval_options(r1, r2, (got["r1"], got["r2"]), other="--from's")
        K, r1, r2 = got["K"], got["r1"] if r1 is None else r1, got["r2"] if r2 is None else r2
    check_interval_options(r1, r2, (pb.r1, pb.r2))
    K = check_gain_option(pb, K, "--from" if s.source is not None else "--gain")
    res = analyse_refined(
        pb, r1, r2, K, policy=s.refine, max_degree=s.max_degree, budget=s.refine_budget,
        run=rerun(path, s, r1, r2), solver=s.solver, margin=s.margin, gamma=s.gamma, time_limit=s.time_limit,
        conservatism=s.conservatism, max_memory=s.max_memory,
    )  # fmt: skip
    return pb, res.with_load_time(t_load)


def rerun(path: str, s: Settings, r1: float | None, r2: float | None) -> Rerun:
    """The options of this run on ``path`` as given, for the diagnosis' next command.

    ``r1``, ``r2`` are the interval analysed when given or taken from ``--from`` (so that a
    command without ``--from`` keeps it too).
    """
    from delaysyn.rerun import Rerun

    return Rerun(
        path, source=s.source, gain=s.K, r1=r1, r2=r2, degree=s.degree, refine=s.refine_given,
        solver=s.solver, gamma=s.gamma, margin=s.margin, time_limit=s.time_limit,
    )  # fmt: skip


def run_file(path: str, s: Settings, batch: Batch) -> Item:
    """One file: the analysis, its JSON, its table, ``--verify`` and ``--tv-bound``.

    The result is written (:meth:`Batch.add`) before anything is printed.  A bad file is exit 2
    when it is the only one; in a batch it is an error row (one line on stderr).  An unexpected
    exception is one line on stderr: before the result it is an error row, after it (a table
    that cannot be printed, a failed check) the result is kept and the row says what failed.
    """
    try:
        try:
            pb, res = analyse_file(path, s)
        except MemoryError:
            raise DelaysynError(OUT_OF_MEMORY) from None
    except DelaysynError as err:
        err = err.with_context(file=path)
        if batch.single:
            _fail(err)
        click.echo(f"error: {err}", err=True)
        return batch.add(Item(path, error=str(err)))
    except Exception as exc:  # a bug: this file is an error row, the batch goes on
        said = f"{path}: internal error ({one_line(exc)}); please report it"
        click.echo(f"error: {said}", err=True)
        return batch.add(Item(path, error=said, internal=True))
    item = batch.add(Item(path, res))
    _guarded(item, "the table could not be printed", _print_analysis, res)
    if s.run_verify or s.tv_bound:
        _guarded(item, "the checks failed", _checks, item, pb, s)
    if item.extra or item.faults:
        batch.update(item)
    return item


def _checks(item: Item, pb: Any, s: Settings) -> None:
    """``--verify`` and ``--tv-bound`` on the item's result (their tables and JSON entries)."""
    from delaysyn.commands.bound import tv_lower, tv_lower_ok
    from delaysyn.commands.verify import verify_json, verify_ok, verify_result

    if s.run_verify:
        report = verify_result(pb, item.result, item.path)
        item.extra.update(verify_json(report))
        item.checks_ok = verify_ok(report)
    if s.tv_bound:
        entry = tv_lower(pb, item.result, item.path)
        item.extra.update(entry)
        item.checks_ok = item.checks_ok and tv_lower_ok(entry)


def _guarded(item: Item, what: str, fn: Any, *args: Any) -> None:
    """Run ``fn(*args)`` after the item's result was kept; a failure is one line on stderr and a fault."""
    try:
        fn(*args)
    except DelaysynError as err:
        item.faults.append(f"{what}: {err}")
        item.checks_ok = False
        click.echo(f"error: {err.with_context(file=item.path)}", err=True)
    except Exception as exc:  # a bug: said, counted in the exit code, and the result stays written
        said = f"{what} ({one_line(exc)}); please report it"
        item.faults.append(said)
        item.checks_ok = False
        click.echo(f"error: {item.path}: {said}; the result is kept", err=True)


class Batch:
    """The outputs of a run, checked before the work and written as each result is finished.

    One problem with ``-o x.json`` (or ``-o -``) writes that file; otherwise ``-o`` is a folder
    with one JSON per problem (:func:`delaysyn.outputs.unique_names`) and ``summary.csv``.
    """

    def __init__(self, problems: tuple[str, ...], output: str | None, certificate: str | None) -> None:
        from delaysyn.outputs import is_null_device, unique_names

        self.problems, self.items = problems, []  # type: list[Item]
        self.single = len(problems) == 1
        to_file = output == "-" or (
            self.single
            and output is not None
            and (output.endswith(".json") or is_null_device(output))
            and not Path(output).is_dir()
        )
        self.out = checked(output, "--output", problems, folder=not to_file)
        self.cert = checked(certificate, "--certificate", problems, stdout=False)
        distinct(self.out, self.cert)
        self.names = unique_names(problems, ".json")
        self.folder = None if to_file else self.out  # made when the first result is written

    def add(self, item: Item) -> Item:
        """Keep ``item`` and write its JSON (``-o x.json``, or in the folder) and the summary so far."""
        self.items.append(item)
        self.update(item)
        return item

    def update(self, item: Item) -> None:
        """Write ``item``'s JSON and the summary again (after ``--verify`` or ``--tv-bound``)."""
        from delaysyn.outputs import Target, write_csv, write_json

        if self.folder is None:
            if item.result is not None and self.out is not None and not self.out.is_stdout:  # -o x.json
                write(write_json, self.out, item.json())
            return
        folder = make_folder_or_exit(self.folder)
        if item.result is not None:
            name = self.names[self.items.index(item)]
            write(write_json, Target(f"{self.folder.shown}/{name}", folder / name, "--output"), item.json())
        summary = Target(f"{self.folder.shown}/summary.csv", folder / "summary.csv", "--output")
        write(write_csv, summary, [it.row() for it in self.items], SUMMARY_COLUMNS)

    def finish(self) -> None:
        """The outputs written at the end: ``-o -`` (standard output) and ``--certificate``."""
        from delaysyn.outputs import write_bytes, write_json

        done = [it for it in self.items if it.result is not None]
        if self.out is not None and self.out.is_stdout and done:  # (a file was written by update)
            data = done[0].json() if self.single else [it.json() for it in done]
            write(write_json, self.out, data)
        if self.cert is not None and done:
            write(write_bytes, self.cert, done[-1].result.certificate_bytes())

    def kept(self) -> str:
        where = f" in {shown(self.folder.shown)}" if self.folder is not None else ""
        done = sum(it.result is not None for it in self.items)
        return f"{done} of {len(self.problems)} results kept{where}"

    def exit_code(self, max_gamma: float | None) -> int:
        """2 if a file was bad, else 1 if one met an internal error, a result is not certified (or
        above ``--gamma-max``) or a table or check failed, else 0."""
        if any(it.error is not None and not it.internal for it in self.items):
            return EXIT_BAD_INPUT
        if any(it.internal for it in self.items):
            return EXIT_NOT_CERTIFIED
        for it in self.items:
            res = it.result
            above = max_gamma is not None and res.gamma is not None and res.gamma > max_gamma
            if not res.certified or above or not it.checks_ok:
                return EXIT_NOT_CERTIFIED
        return EXIT_OK


#: The columns of summary.csv: AnalysisResult.csv_row, the file and an error's message.
SUMMARY_COLUMNS = (
    "problem", "r1", "r2", "status", "gamma", "solve_time_s", "total_time_s", "n_vars", "lmi_size",
    "gamma_lower", "file", "message",
)  # fmt: skip


def make_folder_or_exit(out: Target) -> Path:
    """The output folder, created on first use; a failure is one line and exit 1."""
    from delaysyn.outputs import OutputError, make_folder

    try:
        return make_folder(out)
    except OutputError as err:
        click.echo(f"error: {err}", err=True)
        sys.exit(EXIT_WRITE_FAILED)


_VERDICTS = {
    "certified": ("certified", "green", ": stable and dissipative for every r(t) in the interval"),
    "infeasible": ("infeasible", "red", ": Theorem 1 finds no certificate (proves nothing either way)"),
    "unverified": ("unverified", "yellow", ": the solver's answer violates an LMI when re-checked"),
    "solver_error": ("solver_error", "red", ": the solver failed"),
    "timeout": ("timeout", "red", ": the solver ran out of time (--time-limit)"),
}


def _print_analysis(res: Any) -> None:
    """The result as a rich table (text printed as written), the refinement and the diagnosis."""
    from rich.table import Table

    t = Table(title=f"{res.problem}: Theorem 1", show_header=False)
    word, colour, rest = _VERDICTS[res.status]
    if res.status == "unverified" and res.unproven:  # what failed: the proof's step or the float test
        rest = f": {res.unproven}"
    t.add_row("status", coloured(word, colour, rest))
    t.add_row("gamma", _fmt(res.gamma))
    t.add_row("delay", f"[{res.r1:g}, {res.r2:g}] ({res.case})")
    b = res.basis
    degree = f" degree={b['degree']}" if "degree" in b else ""
    t.add_row("basis", f"d1={b['d1']} delta1={b['delta1']} d2={b['d2']} delta2={b['delta2']}{degree}")
    t.add_row("SDP", f"{res.sdp['n_vars']} variables, LMI (35) of size {res.sdp['lmi_sizes'].get(LMI_35)}")
    if res.conservatism:
        c = res.conservatism
        if c["gamma_lower"] is None:  # (partial: nothing proven; the reason says why)
            t.add_row("conservatism", f"gamma_lower not computed: {c.get('reason') or '-'}")
        else:
            t.add_row(
                "conservatism",
                f"gamma_lower {_fmt(c['gamma_lower'])} (constant-delay H-inf at r = {_fmt(c['at_r'])}), "
                f"ratio {_fmt(c['ratio'], 4)}: {c['verdict']}",
            )
    if res.margins:
        name = min(res.margins, key=res.margins.get)
        t.add_row("smallest margin", f"{res.margins[name]:.3e} in {name}")
    t.add_row("solver", f"{res.solver['name']} {res.solver['status']} {res.solver['message'] or ''}".strip())
    tried = res.solver.get("tried") or []
    if len(tried) > 1:  # the fast path was not accepted: say what each solver gave
        said = ", ".join(f"{x['name']} {x['verdict']}" for x in tried)
        t.add_row("tried", f"{said}; used {res.solver['name']}")
    if res.solver.get("hint"):
        t.add_row("hint", res.solver["hint"])
    diag = getattr(res, "diagnosis", None)
    if diag is not None:
        t.add_row("diagnosis", coloured(diag.kind.replace("_", " "), "yellow", f": {diag.message}"))
        if diag.next:
            t.add_row("next", diag.next)
    t.add_row("time", ", ".join(f"{k} {v:.2f}s" for k, v in res.timing.items()))
    con = console()
    con.print(t)
    if res.refinement:
        _print_refinement(con, res)


def _print_refinement(con: Any, res: Any) -> None:
    """The refinement table, and one line saying that the degree was raised."""
    from rich.table import Table

    r = Table(title=f"refinement ({res.refinement_stop})")
    for col in ("degree", "status", "gamma", "scalar unknowns", "LMI (35)", "time"):
        r.add_column(col)
    for st in res.refinement:
        r.add_row(
            str(st["degree"]),
            str(st["status"]),
            _fmt(st["gamma"]),
            str(st["n_vars"]),
            str(st["lmi_size"]),
            f"{st['time_s']:.2f}s",
        )
    con.print(r)
    first, last = res.refinement[0]["degree"], res.basis.get("degree", res.refinement[-1]["degree"])
    if last > first:
        con.print(
            f"raised the basis degree from {first} to {last} by itself ({res.refinement_stop}); "
            "--refine off keeps the basis as given"
        )
