"""Benchmark: the start of the command line, ``delaysyn --help`` and ``delaysyn analyse``.

Each command runs in a fresh interpreter as the installed ``delaysyn`` script runs it
(``from delaysyn.cli import main``), from this checkout, with bytecode caching on (as for an
installed package): one warm-up run (the disk cache and ``__pycache__`` warm), then
:data:`RUNS` timed runs; the median wall time is reported, and the median CPU time (user and
system) of the process, which a loaded machine inflates less.  The commands:

* ``delaysyn --help``;
* ``delaysyn analyse problems/example_4_1.yaml -o <tmp>.json`` (Theorem 1 on [0.98, 1.25] with
  the default solver chain, the default refinement and the constant-delay lower bound); the
  phases it reports itself (``timing`` of the JSON: load, scale, decompose, build, solve,
  verify) are kept; the rest of the wall time is the interpreter's start, the imports outside
  the load phase, the refinement's work outside those phases and the output;
* the same with ``--refine off``: Theorem 1 once, so that the rest is mostly the start;
* ``libraries``: ``python -c "import numpy, scipy.linalg, scipy.sparse, flint, yaml, rich.table,
  click"``, the third-party modules an analysis imports, without any of delaysyn's own code, and
  ``libraries_without_scipy``: the same without the two scipy modules.

Then each command but the default ``analyse`` (whose refinement imports what one solve does,
``--refine off``) :data:`RUNS` more times under ``python -X importtime``: per module the median
cumulative import time, the modules imported and the self time by top-level package.  The load
average is recorded before and after: on a loaded machine every number is larger.

For the two ``analyse`` commands, :data:`PROBE_RUNS` more runs of
``python bench/startup.py --probe ARGS`` give the phases of the run in-process, median per
phase (``phase_breakdown_s``): the imports (every import, at its outermost level, the lazy ones
inside functions too), the load, per basis degree the output scale, the decomposition, the
build (closed loop, program, affine blocks), the IPM's solve, the certificate, its proof in
ball arithmetic, the lower bound and the rest of Theorem 1, then the table printed, the JSON
written and what is left.

Run: ``python bench/startup.py``. Writes bench/results/startup.json, quoted in
docs/benchmarks.md ("The start of the command line").
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import platform
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RUNS = 5
#: Runs of the in-process phase breakdown (``--probe``) per analyse command, after the timed runs.
PROBE_RUNS = 3
#: What the installed ``delaysyn`` script does (``[project.scripts]`` of pyproject.toml).
SCRIPT = "import sys; from delaysyn.cli import main; sys.exit(main())"
#: The acceptance figures (seconds, median wall time from a warm disk cache), by command.
TARGETS = {"help": 0.15, "analyse": 0.5}
#: The third-party modules that ``delaysyn analyse`` imports, alone (see the module docstring).
LIBRARIES = "import numpy, scipy.linalg, scipy.sparse, flint, yaml, rich.table, click"
LIBRARIES_WITHOUT_SCIPY = "import numpy, flint, yaml, rich.table, click"
#: Modules whose cumulative import time is always reported (when imported).
WATCHED = (
    "numpy", "scipy", "scipy.linalg", "scipy.sparse", "flint", "click", "rich.console", "rich.table", "yaml",
    "cvxpy", "matplotlib", "dask", "distributed", "delaysyn.cli", "delaysyn.analysis", "delaysyn.ipm",
    "delaysyn.problem", "delaysyn.proof", "delaysyn.sweeps",
)  # fmt: skip
_LINE = re.compile(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # an installed package has its bytecode
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(args: list[str], importtime: bool = False) -> tuple[float, float, str]:
    """(wall seconds, CPU seconds, stderr) of one ``python -c ARGS`` in a fresh interpreter
    (``[SCRIPT, *argv]``: ``delaysyn ARGV``)."""
    cmd = [sys.executable, *(["-X", "importtime"] if importtime else []), "-c", *args]
    t, c = time.perf_counter(), _cpu()
    run = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t, _cpu() - c
    if run.returncode != 0:
        raise SystemExit(f"{' '.join(args)}: exit {run.returncode}\n{run.stderr[-2000:]}")
    return wall, cpu, run.stderr


def _parse(stderr: str) -> list[tuple[str, int, int, int]]:
    """(module, self us, cumulative us, depth) of each line of ``-X importtime``."""
    out = []
    for line in stderr.splitlines():
        m = _LINE.match(line)
        if m:
            out.append((m.group(4), int(m.group(1)), int(m.group(2)), (len(m.group(3)) - 1) // 2))
    return out


def import_breakdown(args: list[str], top: int = 15) -> dict:
    """Median over :data:`RUNS` runs: the modules, the top-level imports, self time by package."""
    runs = [_parse(_run(args, importtime=True)[2]) for _ in range(RUNS)]
    cumulative: dict[str, list[int]] = {}
    depth: dict[str, int] = {}
    by_package: list[dict[str, int]] = []
    for rows in runs:
        packages: dict[str, int] = {}
        for name, own, cum, d in rows:
            cumulative.setdefault(name, []).append(cum)
            depth.setdefault(name, d)
            packages[name.split(".")[0]] = packages.get(name.split(".")[0], 0) + own
        by_package.append(packages)

    def ms(values: list[int]) -> float:
        return round(statistics.median(values) / 1000, 1)

    roots = sorted((n for n in cumulative if depth[n] == 0), key=lambda n: -statistics.median(cumulative[n]))
    names = sorted({p for run in by_package for p in run})
    package_ms = {p: ms([run.get(p, 0) for run in by_package]) for p in names}
    return {
        "modules": statistics.median(len(rows) for rows in runs),
        "total_self_ms": ms([sum(own for _, own, _, _ in rows) for rows in runs]),
        "top_level_cumulative_ms": {n: ms(cumulative[n]) for n in roots[:top]},
        "self_ms_by_package": dict(sorted(package_ms.items(), key=lambda kv: -kv[1])[:top]),
        "watched_cumulative_ms": {n: ms(cumulative[n]) for n in WATCHED if n in cumulative},
        "not_imported": [n for n in WATCHED if n not in cumulative],
    }


def _phases(path: Path) -> dict[str, float]:
    """The phases an analysis reports itself (``timing`` of its JSON), seconds."""
    timing = json.loads(path.read_text())["timing"]
    return {k: v for k, v in timing.items() if isinstance(v, int | float)}


def wall_times(args: list[str], result: Path | None = None) -> tuple[list[float], list[float], list[dict]]:
    """The wall and CPU times of :data:`RUNS` runs after a warm-up, the phases of each (``result``)."""
    _run(args)  # warm-up: the disk cache, the bytecode
    walls, cpus, phases = [], [], []
    for _ in range(RUNS):
        wall, cpu, _ = _run(args)
        walls.append(wall)
        cpus.append(cpu)
        if result is not None:
            phases.append(_phases(result))
    return walls, cpus, phases


# --- The phases of one run, in-process (``python bench/startup.py --probe ARGS``) -----------------

#: The phases of one Theorem 1 solve (``delaysyn.analysis.analyse``), reported per basis degree.
DEGREE_PHASES = ("scale", "decompose", "build", "solve", "certificate", "proof", "lower_bound")


class _Probe:
    """Seconds per phase of one ``delaysyn ARGS`` run in this interpreter, imports kept apart.

    Every import (the first ``from delaysyn.cli import main`` and each one made inside a
    function during the run) is timed at its outermost level through the import system's
    ``_find_and_load``; a phase's own time excludes the imports made within it.
    """

    def __init__(self) -> None:
        self.imports = 0.0
        self.depth = 0
        self.seconds: dict[str, float] = {}
        self.degree: int | None = None

    def watch_imports(self) -> None:
        import importlib._bootstrap as bootstrap  # (the module the interpreter's import calls)

        find_and_load = bootstrap._find_and_load

        def timed(*args: Any, **kwargs: Any) -> Any:
            if self.depth:
                return find_and_load(*args, **kwargs)
            self.depth, t = 1, time.perf_counter()
            try:
                return find_and_load(*args, **kwargs)
            finally:
                self.depth, self.imports = 0, self.imports + time.perf_counter() - t

        bootstrap._find_and_load = timed

    def wrap(self, owner: Any, name: str, phase: str) -> None:
        """Time ``owner.name`` as ``phase`` (per degree when it is one of :data:`DEGREE_PHASES`)."""
        fn = getattr(owner, name)

        def timed(*args: Any, **kwargs: Any) -> Any:
            t, imports = time.perf_counter(), self.imports
            try:
                return fn(*args, **kwargs)
            finally:
                key = f"{phase}@{self.degree}" if phase in DEGREE_PHASES or phase == "theorem1" else phase
                spent = time.perf_counter() - t - (self.imports - imports)
                self.seconds[key] = self.seconds.get(key, 0.0) + spent

        setattr(owner, name, timed)

    def wrap_theorem1(self, analysis: Any) -> None:
        """Time each call of Theorem 1 under the degree of its problem's basis."""
        fn = analysis.analyse

        def degree_of(problem: Any, *args: Any, **kwargs: Any) -> Any:
            self.degree = problem.basis.degree
            return fn(problem, *args, **kwargs)

        analysis.analyse = degree_of
        self.wrap(analysis, "analyse", "theorem1")

    def install(self) -> None:
        import delaysyn.analysis as analysis
        import delaysyn.commands.analyse as command
        import delaysyn.ipm as ipm
        import delaysyn.programs as programs
        import delaysyn.solvers.ipm_backend as backend

        self.wrap(command, "_load", "load")
        phases = {"gamma_scale": "scale", "_decompose": "decompose", "_closed_loop": "build",
                  "_program": "build", "_proven": "proof", "_lower_bound": "lower_bound"}  # fmt: skip
        for name, phase in phases.items():
            self.wrap(analysis, name, phase)
        self.wrap(programs.Theorem1Program, "affine", "build")
        self.wrap(backend, "affine_blocks", "build")
        self.wrap(ipm, "solve_lmi", "solve")
        self.wrap(programs.Theorem1Program, "certify", "certificate")
        self.wrap_theorem1(analysis)
        self.wrap(command, "_print_analysis", "print")
        self.wrap(command.Batch, "update", "write")

    def report(self, total: float) -> dict[str, Any]:
        """The phases: imports, load, per degree, print, write, and the rest of ``total``."""
        s = self.seconds
        degrees: dict[str, dict[str, float]] = {}
        for key in sorted(k for k in s if k.startswith("theorem1@")):
            d = key.split("@")[1]
            row = {p: s.get(f"{p}@{d}", 0.0) for p in DEGREE_PHASES}
            row["other"] = s[key] - sum(row.values())
            degrees[d] = row
        run = {"imports": self.imports, "load": s.get("load", 0.0)}
        outside = {"print": s.get("print", 0.0), "write": s.get("write", 0.0)}
        theorem1 = sum(s[k] for k in s if k.startswith("theorem1@"))
        counted = sum(run.values()) + theorem1 + sum(outside.values())
        modules = len(sys.modules)  # (the probe's own modules among them)
        return {**run, "degrees": degrees, **outside, "rest": total - counted, "total": total,
                "modules_with_probe": modules}  # fmt: skip


def probe(argv: list[str]) -> None:
    """Run ``delaysyn ARGV`` in this interpreter and print its phases (JSON) on stdout's last line."""
    t0 = time.perf_counter()
    p = _Probe()
    p.watch_imports()
    from delaysyn.cli import main as cli

    p.install()
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            cli(argv, standalone_mode=False)
        except SystemExit as exc:
            if exc.code not in (0, None):
                raise
    print(json.dumps(p.report(time.perf_counter() - t0)))


def phase_breakdown(argv: list[str]) -> dict[str, Any]:
    """The median over :data:`PROBE_RUNS` fresh interpreters of each phase of :func:`probe` (seconds)."""
    runs = []
    for _ in range(PROBE_RUNS):  # (after the timed runs: the disk cache and the bytecode are warm)
        cmd = [sys.executable, str(Path(__file__).resolve()), "--probe", *argv]
        run = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True)
        if run.returncode != 0:
            raise SystemExit(f"probe {' '.join(argv)}: exit {run.returncode}\n{run.stderr[-2000:]}")
        runs.append(json.loads(run.stdout.strip().splitlines()[-1]))

    def med(values: list[float]) -> float:
        return round(statistics.median(values), 4)

    out: dict[str, Any] = {k: med([r[k] for r in runs]) for k in runs[0] if k != "degrees"}
    out["modules_with_probe"] = int(out["modules_with_probe"])
    out["degrees"] = {
        d: {p: med([r["degrees"][d][p] for r in runs]) for p in runs[0]["degrees"][d]}
        for d in runs[0]["degrees"]
    }
    return out


def main() -> None:
    load_before = os.getloadavg()
    out_json = Path(tempfile.mkdtemp()) / "startup_analyse.json"
    analyse = [SCRIPT, "analyse", "problems/example_4_1.yaml", "-o", str(out_json)]
    commands = {
        "help": [SCRIPT, "--help"],
        "analyse": analyse,
        "analyse_refine_off": [*analyse, "--refine", "off"],
        "libraries": [LIBRARIES],
        "libraries_without_scipy": [LIBRARIES_WITHOUT_SCIPY],
    }
    report: dict = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "python": platform.python_version()},
        "runs": RUNS,
        "targets_s": TARGETS,
        "load_average_before": [round(x, 2) for x in load_before],
    }  # fmt: skip
    for key, args in commands.items():
        walls, cpus, phases = wall_times(args, out_json if key.startswith("analyse") else None)
        shown = "delaysyn " + " ".join(args[1:]) if args[0] == SCRIPT else f"python -c '{args[0]}'"
        entry = {
            "command": shown.replace(str(out_json), "tmp.json"),
            "wall_s": [round(w, 4) for w in walls],
            "median_s": round(statistics.median(walls), 4),
            "cpu_median_s": round(statistics.median(cpus), 4),  # user + system: less hit by the load
        }
        if phases:  # per phase the median over the runs; the rest: start, imports, output
            result = json.loads(out_json.read_text())
            entry["status"], entry["gamma"] = result["status"], result["gamma"]
            median = {k: statistics.median(p[k] for p in phases) for k in phases[0]}
            entry["phases_median_s"] = {k: round(v, 4) for k, v in median.items()}
            rest = [w - sum(p.values()) for w, p in zip(walls, phases, strict=True)]
            entry["outside_phases_median_s"] = round(statistics.median(rest), 4)
        if key != "analyse":  # (the refinement imports what one solve does: see --refine off)
            entry["imports"] = import_breakdown(args)
        if key.startswith("analyse"):  # in-process: imports, load, each degree's phases, output
            entry["phase_breakdown_s"] = phase_breakdown(args[1:])
        report[key] = entry
        imports = entry.get("imports")
        modules = f"{imports['modules']:.0f} modules imported" if imports else "imports as --refine off"
        target = f"target {TARGETS[key]} s" if key in TARGETS else "no target"
        print(f"{entry['command']}: median {entry['median_s']:.3f} s (CPU {entry['cpu_median_s']:.3f} s) "
              f"of {RUNS}, {target}; {modules}")  # fmt: skip
    report["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(f"load average before {report['load_average_before']}, after {report['load_average_after']}")
    path = ROOT / "bench" / "results" / "startup.json"
    path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--probe"]:
        probe(sys.argv[2:])
    else:
        main()
