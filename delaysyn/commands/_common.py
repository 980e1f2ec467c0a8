"""Shared helpers of the command modules: errors, loading, gain parsing, formatting.

No mathematics here.  Exit codes: 0 certified (or done), 1 a completed run that
is not certified (or above ``--gamma-max``), 2 bad input (one line on stderr,
no traceback).
"""

from __future__ import annotations

import sys
from typing import Any

import click

from delaysyn.checks import AT_LEAST_ONE, COUNT, FINITE, NON_NEGATIVE, POSITIVE, Bound, check_number
from delaysyn.errors import DelaysynError

EXIT_OK, EXIT_NOT_CERTIFIED, EXIT_BAD_INPUT = 0, 1, 2


class OptionError(click.UsageError):
    """A bad option value, shown as the one line ``error: --gamma: ...`` (exit 2, no usage text)."""

    def __init__(self, err: DelaysynError, ctx: click.Context | None = None) -> None:
        super().__init__(str(err), ctx)

    def show(self, file: Any = None) -> None:
        click.echo(f"error: {self.message}", err=True)


class Number(click.ParamType):
    """A click type for a number within a :class:`~delaysyn.checks.Bound`.

    NaN, infinities, values out of bounds and non-integers (for an integer bound)
    are :class:`OptionError`: ``error: --gamma: must be a positive finite number (got -1)``.

    Examples
    --------
    >>> Number(POSITIVE).convert("0.5", None, None)
    0.5
    """

    def __init__(self, bound: Bound) -> None:
        self.bound = bound
        self.name = "integer" if bound.integer else "number"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        name = max(param.opts, key=len) if param is not None and param.opts else "value"
        try:
            return check_number(value, self.bound, name)
        except DelaysynError as err:
            raise OptionError(err, ctx) from None


#: The click types of the numeric options (delaysyn.checks for the bounds).
FINITE_NUMBER = Number(FINITE)
POSITIVE_NUMBER = Number(POSITIVE)
NON_NEGATIVE_NUMBER = Number(NON_NEGATIVE)
COUNT_NUMBER = Number(COUNT)
AT_LEAST_ONE_NUMBER = Number(AT_LEAST_ONE)


def integer_range(low: int, high: int) -> Number:
    """An integer from ``low`` to ``high`` (inclusive)."""
    return Number(Bound(low, high, integer=True))


#: ``--solver``, the same for analyse, synthesise and sweep (delaysyn.solvers.chain.solver_chain).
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


def console(*, stderr: bool = False) -> Any:
    """A rich console that prints text as written: no markup, so brackets in names and messages survive.

    Colours are given as :func:`coloured` text, never as markup in a string.
    """
    from rich.console import Console

    return Console(markup=False, stderr=stderr)


def coloured(word: str, colour: str, rest: str = "") -> Any:
    """``word`` in ``colour`` followed by ``rest`` (plain), as a rich Text (not markup)."""
    from rich.text import Text

    return Text.assemble((word, colour), rest)


def hidden_alias(old: str, name: str, **kwargs: Any) -> Any:
    """A hidden option ``old``, the former spelling of the parameter ``name``.

    The decorated command receives ``name`` only: when ``old`` is given, its value replaces
    that of ``name``.  ``kwargs`` (e.g. ``type``) are those of the new option, without a default.
    """
    import functools

    dest = f"{name}__alias"

    def decorate(f: Any) -> Any:
        @functools.wraps(f)
        def wrapper(*args: Any, **params: Any) -> Any:
            value = params.pop(dest, None)
            if value is not None:
                params[name] = value
            return f(*args, **params)

        return click.option(old, dest, hidden=True, default=None, **kwargs)(wrapper)

    return decorate
