"""Shared helpers of the command modules: errors, loading, gain parsing, formatting.

No mathematics here.  Exit codes: 0 certified (or done), 1 a completed run that
is not certified (or above ``--max-gamma``), 2 bad input (one line on stderr,
no traceback).
"""

from __future__ import annotations

import sys
from typing import Any

import click

from delaysyn.errors import DelaysynError

EXIT_OK, EXIT_NOT_CERTIFIED, EXIT_BAD_INPUT = 0, 1, 2

#: ``--solver``, the same for analyse, synthesise and sweep (delaysyn.sdp.solver_chain).
solver_option = click.option(
    "--solver",
    default=None,
    help="AUTO (default: delaysyn's interior-point method, re-solved by Clarabel unless certified and "
    "accurate), IPM (that alone), or a solver installed for cvxpy (CLARABEL, MOSEK, ...).",
)


def _fail(err: DelaysynError) -> None:
    click.echo(f"error: {err}", err=True)
    sys.exit(EXIT_BAD_INPUT)


def _load(path: str):
    from delaysyn.problem import load_problem

    return load_problem(path)


def _parse_gain(text: str | None) -> Any:
    """``--gain '[[0.65, -2.6]]'``: a matrix as a YAML/JSON list (read with yaml.safe_load)."""
    if text is None:
        return None
    import numpy as np
    import yaml

    try:
        value = yaml.safe_load(text)
        K = np.atleast_2d(np.asarray(value, dtype=float))
    except (yaml.YAMLError, ValueError, TypeError):
        raise DelaysynError("is not a matrix of numbers, e.g. '[[0.65, -2.6]]'", field="--gain") from None
    if K.ndim != 2:
        raise DelaysynError("is not a matrix of numbers, e.g. '[[0.65, -2.6]]'", field="--gain")
    return K


def _fmt(x: Any, digits: int = 6) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)
