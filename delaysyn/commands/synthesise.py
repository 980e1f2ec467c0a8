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
    NON_NEGATIVE_NUMBER,
    POSITIVE_NUMBER,
    _fail,
    _fmt,
    _load,
    solver_option,
)
from delaysyn.commands.verify import verify_json, verify_ok, verify_result
from delaysyn.errors import DelaysynError
from delaysyn.options import DEFAULTS, SynthesisOptions


@click.command()
@click.argument("problem", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write the result as JSON.")
@click.option("--log", "log", type=click.Path(dir_okay=False), help="Write the iterations as CSV.")
@click.option("--r1", type=NON_NEGATIVE_NUMBER, help="Override the lower delay bound.")
@click.option("--r2", type=POSITIVE_NUMBER, help="Override the upper delay bound.")
@click.option(
    "--method",
    type=click.Choice(["direct", "algorithm1"]),
    help="direct (default): quasi-Newton descent on Theorem 1's gamma*(K); algorithm1: (64)-(71).",
)
@click.option(
    "--iterations",
    type=COUNT_NUMBER,
    help="Maximum number of steps (direct: per start; 0: the starts only). "
    f"Default {DEFAULTS['iterations']}.",
)
@click.option(
    "--starts",
    type=AT_LEAST_ONE_NUMBER,
    help=f"Direct: descend from the N best starts (def. {DEFAULTS['starts']}).",
)
@click.option("--time-limit", type=POSITIVE_NUMBER, help="Direct: seconds for the synthesis.")
@click.option("--alpha3", type=FINITE_NUMBER, help="alpha_{3hat} of Theorem 2 (Remark 7; default 0.5).")
@click.option(
    "--alpha-search",
    is_flag=True,
    help="Theorem 2 on a grid of alpha_{3hat} (algorithm1: only if the given alpha is infeasible).",
)
@click.option("--rho1", type=NON_NEGATIVE_NUMBER, help="Weight of ||H - H~||_F^2 in Algorithm 1.")
@click.option("--rho2", type=NON_NEGATIVE_NUMBER, help="Weight of ||K - K~||_F^2 in Algorithm 1.")
@click.option("--epsilon", type=POSITIVE_NUMBER, help="Relative-step tolerance of Algorithm 1.")
@solver_option
@click.option("--margin", type=POSITIVE_NUMBER, default=None, help="Margin of the strict LMIs.")
@click.option(
    "--verify", "run_verify", is_flag=True, help="Check the result with `delaysyn verify` (exit 1 if not ok)."
)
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
    alpha_search: bool,
    rho1: float | None,
    rho2: float | None,
    epsilon: float | None,
    solver: str | None,
    margin: float | None,
    run_verify: bool,
) -> None:
    """A state-feedback gain K and its certified gamma (the direct method, or Theorem 2 and Algorithm 1)."""
    from rich.console import Console

    from delaysyn.results import write_csv, write_json
    from delaysyn.synthesis import synthesise as run

    con = Console(stderr=True)
    try:
        t0 = time.perf_counter()
        pb = _load(problem)
        t_load = time.perf_counter() - t0
        planned = SynthesisOptions.resolve(pb, method=method, iterations=iterations, starts=starts)
        with _progress(con, planned.planned_steps()) as progress:
            res = run(
                pb,
                r1,
                r2,
                method=method,
                alpha3=alpha3,
                alpha_search=alpha_search,
                iterations=iterations,
                starts=starts,
                time_limit=time_limit,
                rho1=rho1,
                rho2=rho2,
                epsilon=epsilon,
                solver=solver,
                margin=margin,
                callback=progress,
            )
        res = res.with_load_time(t_load)
    except DelaysynError as err:
        _fail(err.with_context(file=problem))
    _print(res)
    check = verify_result(pb, res, problem) if run_verify else None
    if output:
        write_json(output, {**res.to_dict(), **verify_json(check)})
    if log:
        write_csv(log, res.iteration_rows())
    sys.exit(EXIT_OK if res.certified and verify_ok(check) else EXIT_NOT_CERTIFIED)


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


def _print(res: Any) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{res.problem}: synthesis", show_header=False)
    t.add_row("status", res.status)
    t.add_row("K", "-" if res.K is None else str(res.K.round(6).tolist()))
    t.add_row("gamma (Theorem 1, verified)", _fmt(res.gamma))
    cons = res.final.conservatism if res.final is not None else None
    if cons:
        t.add_row(
            "constant-delay lower bound",
            f"{_fmt(cons.get('gamma_lower'))} at r = {_fmt(cons.get('at_r'))}, "
            f"ratio {_fmt(cons.get('ratio'), 5)}",
        )
    th2 = res.theorem2
    alpha = {k: v for k, v in (th2.get("alpha") or {}).items() if v}
    t.add_row("Theorem 2", f"alpha {alpha} (others 0)  gamma at its K {_fmt(th2.get('gamma'))}")
    if res.method == "direct":
        t.add_row("starts", ", ".join(f"{s['source']} {_fmt(s.get('gamma'))}" for s in res.starts) or "-")
        seq = " > ".join(_fmt(g, 7) for g in res.gammas)
        t.add_row("won", f"{res.start.get('source', '-')}: gammas {seq}")
        t.add_row("direct", f"{len(res.iterations)} steps in all, stop: {res.stop}")
    else:
        t.add_row("Algorithm 1", f"{len(res.iterations)} iterations, stop: {res.stop}")
    t.add_row("delay", f"[{res.r1:g}, {res.r2:g}] ({res.case})")
    t.add_row("time", ", ".join(f"{k} {v:.2f}s" for k, v in res.timing.items() if isinstance(v, float)))
    Console().print(t)
