"""One style in every ``--help``: defaults as ``[default: X]``, one set of metavars, examples that parse."""

from __future__ import annotations

import re
import shlex

import click
import pytest
from click.testing import CliRunner

from delaysyn.cli import EXAMPLES, main

COMMANDS = sorted(main.commands)
#: The metavars: what the value is (numbers, seconds, files written or read, a matrix, a formula, ...).
METAVARS = {"NUMBER", "INTEGER", "SECONDS", "GIB", "FILE", "PATH", "MATRIX", "FORMULA", "LIST", "NAME",
            "TEXT", "VALUES", "URL"}  # fmt: skip


def _help(command: str) -> str:
    res = CliRunner().invoke(main, [command, "--help"], env={"COLUMNS": "2000"})
    assert res.exit_code == 0
    return res.output


def _options(command: str) -> list[click.Option]:
    return [p for p in main.commands[command].params if isinstance(p, click.Option) and not p.hidden]


@pytest.mark.parametrize("command", COMMANDS)
def test_defaults_are_written_one_way(command: str) -> None:
    for opt in _options(command):
        text = opt.help or ""
        assert not re.search(r"\(def\.|(?<!\[)\bdefault[ :]|Default[ :]", text), (command, opt.name, text)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_default_is_shown(command: str) -> None:
    for opt in _options(command):
        if opt.is_flag or opt.default is None:
            continue
        assert opt.show_default or "[default: " in (opt.help or ""), (command, opt.name)


def test_synthesise_shows_its_margin_iterations_and_starts() -> None:
    text = " ".join(_help("synthesise").split())
    shown_defaults = ("Margin of the strict LMIs. [default: 1e-07]", "[default: direct 50, algorithm1 20]",
                      "[default: 2]")  # fmt: skip
    for shown in shown_defaults:
        assert shown in text


@pytest.mark.parametrize("command", COMMANDS)
def test_metavars_are_one_convention(command: str) -> None:
    ctx = click.Context(main.commands[command])
    for opt in _options(command):
        if opt.is_flag:
            continue
        metavar = opt.make_metavar(ctx) if hasattr(opt, "make_metavar") else opt.metavar
        assert metavar in METAVARS or metavar.startswith("["), (command, opt.name, metavar)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_an_example_that_parses(command: str) -> None:
    assert EXAMPLES[command], command
    text = _help(command)
    assert "Examples:" in text
    for line in EXAMPLES[command]:
        assert line in text
        words = shlex.split(line)
        assert words[:2] == ["delaysyn", command]
        main.commands[command].make_context(command, words[2:])  # options and types accepted


def test_the_same_option_has_the_same_help_everywhere() -> None:
    seen: dict[str, tuple[str, str]] = {}
    for command in COMMANDS:
        for opt in _options(command):
            name = max(opt.opts, key=len)
            if name in ("--solver", "--max-memory", "--degree", "--refine", "--margin"):
                if name in seen:
                    assert opt.help == seen[name][1], (name, command, seen[name][0])
                seen.setdefault(name, (command, opt.help or ""))
