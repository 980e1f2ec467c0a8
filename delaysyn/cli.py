"""The command line: parse options, call the API, print with rich, write files.

No mathematics here; each subcommand lives in its own module under
:mod:`delaysyn.commands`.  Exit codes: 0 certified (or done), 1 a completed
run that is not certified (or above ``--gamma-max``), 2 bad input (one line
on stderr, no traceback).
"""

from __future__ import annotations

import click

from delaysyn import __version__
from delaysyn.commands.analyse import analyse
from delaysyn.commands.bound import bound
from delaysyn.commands.decompose import decompose
from delaysyn.commands.schema import schema
from delaysyn.commands.simulate import simulate
from delaysyn.commands.sweep import sweep
from delaysyn.commands.synthesise import synthesise
from delaysyn.commands.verify import verify


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="delaysyn")
def main() -> None:
    """delaysyn: dissipative analysis and synthesis for linear systems with
    time-varying general distributed delays (Feng, Nguang, Perruquetti).

    A problem file (YAML) gives system (1), its kernels as formulas in tau, the
    delay bounds r1 <= r(t) <= r2 and a supply rate.  See README.md.
    """


main.add_command(decompose)
main.add_command(analyse)
main.add_command(schema)
main.add_command(synthesise)
main.add_command(sweep)
main.add_command(verify)
main.add_command(simulate)
main.add_command(bound)


if __name__ == "__main__":  # python -m delaysyn.cli
    main()
