"""`delaysyn analyse`: Theorem 1 on one or many problem files."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import click

from delaysyn.commands._common import (
    EXIT_NOT_CERTIFIED,
    EXIT_OK,
    NON_NEGATIVE_NUMBER,
    POSITIVE_NUMBER,
    _fail,
    _fmt,
    _load,
    _parse_gain,
    coloured,
    console,
    hidden_alias,
    integer_range,
    solver_option,
)
from delaysyn.commands.bound import tv_lower, tv_lower_ok
from delaysyn.commands.verify import verify_json, verify_ok, verify_result
from delaysyn.errors import DelaysynError
from delaysyn.lmi.names import LMI_35


@click.command()
@click.argument("problems", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(), help="JSON file (one problem) or folder (several).")
@click.option("--r1", type=NON_NEGATIVE_NUMBER, help="Override the lower delay bound.")
@click.option("--r2", type=POSITIVE_NUMBER, help="Override the upper delay bound.")
@click.option("--gain", help="State-feedback gain K as a matrix, e.g. '[[0.65, -2.6]]'.")
@click.option("--gamma", type=POSITIVE_NUMBER, help="Check this L2-gain level instead of minimising gamma.")
@solver_option
@click.option(
    "--margin", type=POSITIVE_NUMBER, default=None, help="Margin of the strict LMIs (default 1e-7)."
)
@click.option("--certificate", type=click.Path(dir_okay=False), help="Save the decision matrices (.npz).")
@click.option(
    "--gamma-max",
    type=NON_NEGATIVE_NUMBER,
    help="Exit 1 when a certified gamma exceeds this level (CI gate).",
)
@hidden_alias("--max-gamma", "gamma_max", type=NON_NEGATIVE_NUMBER)
@click.option(
    "--time-limit", type=POSITIVE_NUMBER, help="Seconds for each SDP solve; then the status is 'timeout'."
)
@click.option(
    "--degree",
    type=integer_range(0, 20),
    help="Add Legendre polynomials of degree 1..N to f; given, the basis is kept as asked (0: the paper's).",
)
@click.option(
    "--refine",
    type=click.Choice(["auto", "on", "off"]),
    is_flag=False,
    flag_value="on",
    default=None,
    help="auto (default; off with --degree): when stable but not certified, raise the degree until "
    "certified; on (also --refine alone): raise it until gamma stops improving; off: the basis as given.",
)
@click.option(
    "--max-degree", type=integer_range(0, 20), default=8, show_default=True, help="Limit of --refine."
)
@click.option(
    "--refine-budget",
    type=NON_NEGATIVE_NUMBER,
    default=60.0,
    show_default=True,
    help="Seconds for --refine's extra degrees.",
)
@click.option(
    "--verify", "run_verify", is_flag=True, help="Check the result with `delaysyn verify` (exit 1 if not ok)."
)
@click.option(
    "--tv-bound",
    is_flag=True,
    help="Add tv_lower, a lower bound over r(t) (`delaysyn bound`); exit 1 if above gamma.",
)
@click.option("--no-conservatism", is_flag=True, help="Skip the constant-delay lower bound gamma_lower.")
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
) -> None:
    """Theorem 1: stability and dissipativity for every r(t) in [r1, r2]."""
    from delaysyn.results import write_csv, write_json

    try:
        K = _parse_gain(gain)
    except DelaysynError as err:
        _fail(err)
    results = []
    checks: dict[str, Any] = {}  # --verify: path -> VerifyReport
    bounds: dict[str, Any] = {}  # --tv-bound: path -> {"tv_lower": ...}
    for path in problems:
        try:
            t0 = time.perf_counter()
            pb = _load(path)
            t_load = time.perf_counter() - t0
            from delaysyn.refine import analyse_refined, with_degree

            if degree is not None:
                pb = with_degree(pb, degree)
            res = analyse_refined(
                pb, r1, r2, K, policy=refine or ("off" if degree is not None else "auto"),
                max_degree=max_degree, budget=refine_budget, file=path, solver=solver, margin=margin,
                gamma=gamma, time_limit=time_limit, conservatism=not no_conservatism,
            )  # fmt: skip
            res = res.with_load_time(t_load)
        except DelaysynError as err:
            _fail(err.with_context(file=path))
        results.append((path, res))
        _print_analysis(res)
        if run_verify:
            checks[path] = verify_result(pb, res, path)
        if tv_bound:
            bounds[path] = tv_lower(pb, res, path)
    if output:
        if len(results) == 1 and not Path(output).is_dir() and output.endswith(".json"):
            write_json(
                output,
                {
                    **results[0][1].to_dict(),
                    **verify_json(checks.get(results[0][0])),
                    **bounds.get(results[0][0], {}),
                },
            )
        else:
            out = Path(output)
            out.mkdir(parents=True, exist_ok=True)
            for path, res in results:
                write_json(
                    out / (Path(path).stem + ".json"),
                    {**res.to_dict(), **verify_json(checks.get(path)), **bounds.get(path, {})},
                )
            write_csv(out / "summary.csv", [r.csv_row() for _, r in results])
    if certificate:
        results[-1][1].save_certificate(certificate)
    code = EXIT_OK
    for path, res in results:
        if not res.certified or (gamma_max is not None and res.gamma is not None and res.gamma > gamma_max):
            code = EXIT_NOT_CERTIFIED
        if not verify_ok(checks.get(path)):
            code = EXIT_NOT_CERTIFIED
        if not tv_lower_ok(bounds.get(path)):
            code = EXIT_NOT_CERTIFIED
    sys.exit(code)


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
    t.add_row("status", coloured(*_VERDICTS[res.status]))
    t.add_row("gamma", _fmt(res.gamma))
    t.add_row("delay", f"[{res.r1:g}, {res.r2:g}] ({res.case})")
    b = res.basis
    degree = f" degree={b['degree']}" if "degree" in b else ""
    t.add_row("basis", f"d1={b['d1']} delta1={b['delta1']} d2={b['d2']} delta2={b['delta2']}{degree}")
    t.add_row("SDP", f"{res.sdp['n_vars']} variables, LMI (35) of size {res.sdp['lmi_sizes'].get(LMI_35)}")
    if res.conservatism:
        c = res.conservatism
        t.add_row(
            "conservatism",
            f"gamma_lower {_fmt(c['gamma_lower'])} (constant-delay H-inf at r = {c['at_r']:g}), "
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
    first, last = res.refinement[0]["degree"], res.refinement[-1]["degree"]
    if last > first:
        con.print(
            f"raised the basis degree from {first} to {last} by itself ({res.refinement_stop}); "
            "--refine off keeps the basis as given"
        )
