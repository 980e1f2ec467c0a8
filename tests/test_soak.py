"""A few cases of each kind of the soak campaign (tests/soak.py), and every command on hostile files.

The long campaign is ``make soak``; here a handful of its cases run in the default suite.
"""

from __future__ import annotations

import random
import shutil
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parent))
import soak  # noqa: E402

from delaysyn.cli import main  # noqa: E402


def test_a_few_cases_of_each_kind(tmp_path: Path) -> None:
    rng = random.Random(17)
    t = soak.Tally()
    cache: dict = {}
    for _ in range(4):
        soak.hostile_case(t, rng, tmp_path)
    soak.interrupted_sweep(t, rng, tmp_path, cache)
    for _ in range(2):
        soak.interrupted_batch(t, rng, tmp_path)
    assert sum(t.cases.values()) >= 9
    assert not t.failures, t.failures[:3]
    assert t.tracebacks == t.touched == t.lost_rows == t.duplicated_rows == t.changed_values == 0


COMMANDS = {
    "analyse": ["--no-conservatism", "--time-limit", "30"],
    "synthesise": ["--iterations", "0", "--starts", "1", "--time-limit", "30"],
    "verify": ["--points", "2", "--no-interval"],
    "simulate": ["--t-end", "0.05", "--h", "0.01"],
    "bound": ["--budget", "1", "--iterations", "1"],
    "decompose": [],
}


#: Known failures outside this test's modules: (command, file) -> where.
KNOWN: dict[tuple[str, str], str] = {}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_on_hostile_files_prints_no_traceback(tmp_path: Path, command: str) -> None:
    d = soak._case_dir(tmp_path)
    names = [n for n, _ in soak.HOSTILE_TEXTS + soak.HOSTILE_BYTES] + ["missing.yaml", "sys.json"]
    hostile = ["fifo", "ro/r.json", "missing/dir/r.json", "out", "sys.json", "outlink.json"]
    failed = []
    for i, name in enumerate(names * 2):
        out = hostile[i % len(hostile)] if i >= len(names) else f"out/r{i}.json"
        args = [command, str(d / name), *COMMANDS[command], "-o", str(d / out)]
        res = CliRunner().invoke(main, args)
        clean = res.exception is None or isinstance(res.exception, SystemExit)
        if "Traceback" in res.output or not clean or res.exit_code not in (0, 1, 2):
            if (command, name) not in KNOWN:
                failed.append(f"{name} -o {out}: exit {res.exit_code}, {res.exception!r}")
    shutil.rmtree(d, ignore_errors=True)
    assert not failed, failed
