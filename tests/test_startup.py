"""A fast start: each command imports only what it needs (counted in ``sys.modules``, never timed).

``delaysyn analyse`` on the default path (delaysyn's IPM) imports no cvxpy, no plotting, no Dask,
none of the sweep machinery and none of the other commands' modules; ``delaysyn --help`` imports
neither numpy nor scipy, rich, yaml or the IPM.  The times are measured by ``bench/startup.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "problems" / "example_4_1.yaml"

#: Never on the default analyse path: other solvers' libraries, plotting, Dask, the sweep and
#: synthesis machinery, the scipy submodules the path does not use, the other commands' modules,
#: Theorem 2 and Algorithm 1's LMIs, and the diagnosis of a result that is not certified.
NOT_FOR_ANALYSE = (
    "cvxpy", "clarabel", "scs", "qics", "coptpy", "mosek", "numba", "jsonschema",
    "matplotlib", "dask", "distributed",
    "scipy.optimize", "scipy.integrate", "scipy.interpolate", "scipy.special",
    "delaysyn.sweeps", "delaysyn.synthesis", "delaysyn.plots", "delaysyn.simulation", "delaysyn.tvbound",
    "delaysyn.commands.bound", "delaysyn.commands.check", "delaysyn.commands.decompose",
    "delaysyn.commands.schema", "delaysyn.commands.simulate", "delaysyn.commands.sweep",
    "delaysyn.commands.synthesise", "delaysyn.commands.verify", "delaysyn.options",
    "delaysyn.lmi.theorem2", "delaysyn.lmi.algorithm1", "delaysyn.diagnosis",
)  # fmt: skip
#: Never for ``--help``: the numerical stack, the output rendering, the problem loader, the IPM,
#: the writers of the output files and the rerun commands (a run needs them, a help text not).
NOT_FOR_HELP = (
    "numpy", "scipy", "cvxpy", "rich", "yaml", "matplotlib", "dask", "distributed",
    "delaysyn.ipm", "delaysyn.analysis", "delaysyn.problem", "delaysyn.sweeps", "delaysyn.results",
    "delaysyn.outputs", "delaysyn.rerun",
)  # fmt: skip


def _imported(code: str, names: tuple[str, ...]) -> tuple[list[str], str]:
    """Run ``code`` in a fresh interpreter; (the modules of ``names`` it imported, its stdout)."""
    probe = f"{code}\nimport sys\nprint('IMPORTED', *[n for n in {names!r} if n in sys.modules])\n"
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr[-2000:]
    last = run.stdout.strip().splitlines()[-1].split()
    assert last[0] == "IMPORTED", run.stdout[-2000:]
    return last[1:], run.stdout


def _cli(args: list[str]) -> str:
    """Python code that runs ``delaysyn ARGS`` in-process (the exit code kept in ``code``)."""
    return (
        "from delaysyn.cli import main\n"
        f"try:\n    main({args!r}, standalone_mode=False)\n    code = 0\n"
        "except SystemExit as e:\n    code = e.code\n"
        "assert code in (0, None), code\n"
    )


@pytest.mark.parametrize("refine", [[], ["--refine", "off"]])
def test_analyse_on_the_default_path_imports_no_cvxpy_plotting_or_dask(
    tmp_path: Path, refine: list[str]
) -> None:
    out = tmp_path / "r.json"
    imported, _ = _imported(_cli(["analyse", str(EXAMPLE), "-o", str(out), *refine]), NOT_FOR_ANALYSE)
    assert imported == []
    result = json.loads(out.read_text())
    assert result["status"] == "certified"
    assert result["solver"]["name"] == "IPM"


def test_analyse_from_python_imports_no_cvxpy_plotting_or_dask() -> None:
    code = (
        "import delaysyn\n"
        f"r = delaysyn.analyse(delaysyn.load_problem({str(EXAMPLE)!r}))\n"
        "print(r.status, r.solver.name)\n"
    )
    imported, stdout = _imported(code, NOT_FOR_ANALYSE)
    assert imported == []
    assert stdout.split()[:2] == ["certified", "IPM"]


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["analyse", "--help"], ["sweep", "--help"]])
def test_help_imports_no_numpy_scipy_rich_or_ipm(args: list[str]) -> None:
    imported, stdout = _imported(_cli(args), NOT_FOR_HELP)
    assert imported == []
    assert "delaysyn" in stdout


#: The commands' modules (``delaysyn.cli.COMMANDS``).
COMMAND_MODULES = tuple(
    f"delaysyn.commands.{c}"
    for c in ("analyse", "bound", "check", "decompose", "schema", "simulate", "sweep", "synthesise", "verify")
)


@pytest.mark.parametrize("command", ["analyse", "sweep", "bound"])
def test_a_command_imports_its_own_module_only(command: str) -> None:
    imported, stdout = _imported(_cli([command, "--help"]), COMMAND_MODULES)
    assert imported == [f"delaysyn.commands.{command}"]
    assert f"delaysyn {command}" in stdout  # (its examples)


def test_the_command_list_imports_every_command() -> None:
    imported, stdout = _imported(_cli(["--help"]), COMMAND_MODULES)
    assert imported == list(COMMAND_MODULES)
    assert all(c.rsplit(".", 1)[1] in stdout for c in COMMAND_MODULES)
