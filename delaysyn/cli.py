"""The command line: parse options, call the API, print with rich, write files.

No mathematics here; each subcommand lives in its own module under
:mod:`delaysyn.commands`.  Exit codes: 0 certified (or done), 1 a completed
run that is not certified (or above ``--gamma-max``), 2 bad input (one line
on stderr, no traceback), 130 interrupted by Ctrl-C (one line; what was finished is kept).
"""

from __future__ import annotations

import os
import signal
import sys
from typing import Any


def _interrupted_at_start(signum: int, frame: Any) -> None:  # pragma: no cover - a race with the import
    """Ctrl-C while the modules load: nothing has started, nothing to keep."""
    os.write(2, b"interrupted\n")
    os._exit(130)


if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # (not when a test harness owns it)
    signal.signal(signal.SIGINT, _interrupted_at_start)

import importlib  # noqa: E402
from collections.abc import Iterator, MutableMapping  # noqa: E402

import click  # noqa: E402

from delaysyn import __version__  # noqa: E402
from delaysyn.commands import _common  # noqa: E402

_NAMES = ("decompose", "analyse", "schema", "synthesise", "sweep", "verify", "simulate", "bound", "check")
#: The subcommands: name -> the module of :mod:`delaysyn.commands` that defines it (under that name).
COMMANDS = {name: f"delaysyn.commands.{name}" for name in _NAMES}


class _Commands(MutableMapping[str, click.Command]):
    """The group's commands by name, each module imported when its command is first looked up.

    A run imports its own command's module only; ``--help`` (which lists every command) imports
    them all.  Each command gets the house style (:func:`style`) as it is imported.
    """

    def __init__(self, modules: dict[str, str]) -> None:
        self._modules = dict(modules)
        self._loaded: dict[str, click.Command] = {}

    def __getitem__(self, name: str) -> click.Command:
        if name not in self._loaded:
            command = getattr(importlib.import_module(self._modules[name]), name)  # (KeyError: unknown)
            style(name, command)
            self._loaded[name] = command
        return self._loaded[name]

    def __setitem__(self, name: str, command: click.Command) -> None:
        self._modules.setdefault(name, "")
        self._loaded[name] = command

    def __delitem__(self, name: str) -> None:
        del self._modules[name]
        self._loaded.pop(name, None)

    def __iter__(self) -> Iterator[str]:
        return iter(self._modules)

    def __len__(self) -> int:
        return len(self._modules)


class _Group(click.Group):
    """The command group: Ctrl-C is exit 130 with one line, running out of memory one line too."""

    def invoke(self, ctx: click.Context) -> Any:
        import warnings

        # numpy's overflow and invalid-value warnings are not for a user: every number that is
        # reported is checked (the certificate, the enclosures), and a failure is one line
        warnings.filterwarnings("ignore", category=RuntimeWarning)
        _common._STDOUT_TAKEN[0] = False
        if signal.getsignal(signal.SIGINT) is _interrupted_at_start:
            signal.signal(signal.SIGINT, signal.default_int_handler)  # KeyboardInterrupt from now on
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            _common.interrupted()
        except MemoryError:
            click.echo(f"error: {_common.OUT_OF_MEMORY}", err=True)
            sys.exit(_common.EXIT_BAD_INPUT)


@click.group(
    cls=_Group, commands=_Commands(COMMANDS), context_settings={"help_option_names": ["-h", "--help"]}
)
@click.version_option(__version__, prog_name="delaysyn")
def main() -> None:
    """delaysyn: dissipative analysis and synthesis for linear systems with
    time-varying general distributed delays (Feng, Nguang, Perruquetti).

    A problem file (YAML) gives system (1), its kernels as formulas in tau, the
    delay bounds r1 <= r(t) <= r2 and a supply rate.  See README.md.
    """


#: Examples at the end of each command's ``--help`` (the tests parse each one).
EXAMPLES: dict[str, list[str]] = {
    "analyse": [
        "delaysyn analyse problems/example_4_1.yaml",
        "delaysyn analyse problems/gu_constant_kernel.yaml --r1 0.5 --r2 1.5 --refine on",
        "delaysyn analyse problems/example_4_2.yaml --gain '[[0.65, -2.6]]' --verify -o result.json",
    ],
    "synthesise": [
        "delaysyn synthesise problems/example_4_2.yaml -o k.json",
        "delaysyn synthesise problems/example_4_2.yaml --method algorithm1 --iterations 50 -o k.json",
    ],
    "sweep": [
        'delaysyn sweep problems/example_4_1.yaml --intervals "0.98,1.25;1,1.23" -o table1.csv',
        "delaysyn sweep problems/example_4_1.yaml --r1 0.8:1.32:0.04 --width 0.27 -o table2.csv",
        "delaysyn sweep problems/example_4_1.yaml --max-r2 --r1 1.0",
    ],
    "verify": [
        "delaysyn verify problems/example_4_2.yaml --from k.json",
        "delaysyn verify problems/example_4_1.yaml --points 41 --plot verify.png",
    ],
    "simulate": [
        "delaysyn simulate problems/example_4_2.yaml --from k.json --delay '0.75 + 0.25*cos(100*t)' "
        "--plot sim.png",
    ],
    "bound": [
        "delaysyn bound problems/switching_unstable.yaml",
        "delaysyn bound problems/example_4_2.yaml --from k.json -o bound.json",
    ],
    "check": [
        "delaysyn check problems/example_4_1.yaml c.npz",
        "delaysyn check problems/example_4_1.yaml c.npz -o proof.json",
    ],
    "decompose": ["delaysyn decompose problems/example_4_1.yaml -o decomposition.json"],
    "schema": ["delaysyn schema analysis"],
}

#: The metavar of an option by what its value is (numbers are NUMBER or INTEGER by their type).
METAVARS = {
    "--output": "PATH", "--log": "PATH", "--plot": "PATH", "--certificate": "PATH", "--summary": "PATH",
    "--from": "FILE", "--gain": "MATRIX", "--delay": "FORMULA", "--disturbance": "FORMULA", "--x0": "LIST",
    "--solver": "NAME", "--intervals": "VALUES", "--r1": "VALUES", "--r2": "VALUES", "--centre": "VALUES",
    "--scheduler": "URL", "--time-limit": "SECONDS", "--refine-budget": "SECONDS", "--max-memory": "GIB",
}  # fmt: skip


def _metavar(opt: click.Option) -> str | None:
    """The metavar of ``opt`` by :data:`METAVARS`, else by its type (None: click's, e.g. a choice)."""
    name = max(opt.opts, key=len)
    kind = opt.type
    if name in ("--time-limit", "--refine-budget", "--max-memory"):
        return METAVARS[name]
    if isinstance(kind, _common.Number):
        return "INTEGER" if kind.bound.integer else "NUMBER"
    if isinstance(kind, click.types.IntParamType | click.IntRange):
        return "INTEGER"
    if isinstance(kind, click.types.FloatParamType | click.FloatRange):
        return "NUMBER"
    if isinstance(kind, click.Choice):
        return None
    return METAVARS.get(name, "TEXT")


def style(name: str, command: click.Command) -> None:
    """One style in every command's ``--help``: metavars (:func:`_metavar`), every default shown as
    ``[default: X]``, and the examples of :data:`EXAMPLES` as the epilog."""
    for opt in command.params:
        if not isinstance(opt, click.Option) or opt.is_flag:
            continue
        if opt.metavar is None:
            opt.metavar = _metavar(opt)
        if isinstance(opt.show_default, str):  # a default in words: as click writes a value
            opt.help = f"{opt.help or ''}  [default: {opt.show_default}]".strip()
            opt.show_default = False
        elif opt.default is not None and not opt.show_default:
            opt.show_default = True
    if name in EXAMPLES and not command.epilog:
        command.epilog = "\b\nExamples:\n" + "\n".join(f"  {line}" for line in EXAMPLES[name])


if __name__ == "__main__":  # python -m delaysyn.cli
    main()
