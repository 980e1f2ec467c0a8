"""`delaysyn synthesise`: Theorem 2, then Algorithm 1, then a fresh verified Theorem 1 analysis."""

from __future__ import annotations

import sys
import time
from typing import Any

import click

from delaysyn.commands._common import (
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


@click.command()
@click.argument("problem", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write the result as JSON.")
@click.option("--log", "log", type=click.Path(dir_okay=False), help="Write the iterations as CSV.")
@click.option("--r1", type=NON_NEGATIVE_NUMBER, help="Override the lower delay bound.")
@click.option("--r2", type=POSITIVE_NUMBER, help="Override the upper delay bound.")
@click.option(
    "--iterations", type=COUNT_NUMBER, help="Maximum number of Algorithm 1 steps (0: Theorem 2 only)."
)
@click.option("--alpha3", type=FINITE_NUMBER, help="alpha_{3hat} of Theorem 2 (Remark 7; default 0.5).")
@click.option("--alpha-search", is_flag=True, help="Scan a grid of alpha_{3hat} if Theorem 2 is infeasible.")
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
    iterations: int | None,
    alpha3: float | None,
    alpha_search: bool,
    rho1: float | None,
    rho2: float | None,
    epsilon: float | None,
    solver: str | None,
    margin: float | None,
    run_verify: bool,
) -> None:
    """Theorem 2 and Algorithm 1: a state-feedback gain K and its certified gamma."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from delaysyn.results import write_csv, write_json
    from delaysyn.synthesis import synthesise as run

    con = Console(stderr=True)
    try:
        t0 = time.perf_counter()
        pb = _load(problem)
        t_load = time.perf_counter() - t0
        n_max = iterations if iterations is not None else int(pb.synthesis.get("iterations", 20))
        with Progress(
            TextColumn("Algorithm 1"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total}  gamma {task.fields[gamma]}  step {task.fields[step]}"),
            TimeElapsedColumn(),
            console=con,
            transient=False,
            disable=not con.is_terminal,
        ) as bar:
            task = bar.add_task("iterations", total=max(n_max, 1), gamma="-", step="-")

            def progress(row: dict[str, Any]) -> None:
                bar.update(task, advance=1, gamma=_fmt(row.get("gamma")), step=_fmt(row.get("step"), 3))
                if not con.is_terminal:
                    click.echo(
                        f"iteration {row.get('iteration')}: gamma {_fmt(row.get('gamma'))} "
                        f"step {_fmt(row.get('step'), 3)} certified {row.get('certified')}",
                        err=True,
                    )

            res = run(
                pb,
                r1,
                r2,
                alpha3=alpha3,
                alpha_search=alpha_search,
                iterations=iterations,
                rho1=rho1,
                rho2=rho2,
                epsilon=epsilon,
                solver=solver,
                margin=margin,
                callback=progress,
            )
        res.timing = {"load": t_load, **res.timing}
    except DelaysynError as err:
        _fail(err.with_context(file=problem))
    _print(res)
    check = verify_result(pb, res, problem) if run_verify else None
    if output:
        write_json(output, {**res.to_dict(), **verify_json(check)})
    if log:
        write_csv(log, res.iteration_rows())
    sys.exit(EXIT_OK if res.certified and verify_ok(check) else EXIT_NOT_CERTIFIED)


def _print(res: Any) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"{res.problem}: synthesis", show_header=False)
    t.add_row("status", res.status)
    t.add_row("K", "-" if res.K is None else str(res.K.round(6).tolist()))
    t.add_row("gamma (Theorem 1, verified)", _fmt(res.gamma))
    th2 = res.theorem2
    alpha = {k: v for k, v in (th2.get("alpha") or {}).items() if v}
    t.add_row("Theorem 2", f"alpha {alpha} (others 0)  gamma at its K {_fmt(th2.get('gamma'))}")
    t.add_row("Algorithm 1", f"{len(res.iterations)} iterations, stop: {res.stop}")
    t.add_row("delay", f"[{res.r1:g}, {res.r2:g}] ({res.case})")
    t.add_row("time", ", ".join(f"{k} {v:.2f}s" for k, v in res.timing.items() if isinstance(v, float)))
    Console().print(t)
