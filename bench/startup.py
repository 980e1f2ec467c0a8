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
* ``libraries``: ``python -c "import numpy, scipy.linalg, scipy.sparse, yaml, rich.table, click"``,
  the third-party modules an analysis imports, without any of delaysyn's own code, and
  ``libraries_without_scipy``: the same without the two scipy modules.

Then each command :data:`RUNS` more times under ``python -X importtime``: per module the median
cumulative import time, the modules imported and the self time by top-level package.  The load
average is recorded before and after: on a loaded machine every number is larger.

Run: ``python bench/startup.py``. Writes bench/results/startup.json, quoted in
docs/benchmarks.md ("The start of the command line").
"""

from __future__ import annotations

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

ROOT = Path(__file__).resolve().parents[1]
RUNS = 5
#: What the installed ``delaysyn`` script does (``[project.scripts]`` of pyproject.toml).
SCRIPT = "import sys; from delaysyn.cli import main; sys.exit(main())"
#: The acceptance figures (seconds, median wall time from a warm disk cache), by command.
TARGETS = {"help": 0.15, "analyse": 0.5}
#: The third-party modules that ``delaysyn analyse`` imports, alone (see the module docstring).
LIBRARIES = "import numpy, scipy.linalg, scipy.sparse, yaml, rich.table, click"
LIBRARIES_WITHOUT_SCIPY = "import numpy, yaml, rich.table, click"
#: Modules whose cumulative import time is always reported (when imported).
WATCHED = (
    "numpy", "scipy", "scipy.linalg", "scipy.sparse", "click", "rich.console", "rich.table", "yaml",
    "cvxpy", "matplotlib", "dask", "distributed", "delaysyn.cli", "delaysyn.analysis", "delaysyn.ipm",
    "delaysyn.problem", "delaysyn.sweeps",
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
        entry["imports"] = import_breakdown(args)
        report[key] = entry
        modules = entry["imports"]["modules"]
        target = f"target {TARGETS[key]} s" if key in TARGETS else "no target"
        print(f"{entry['command']}: median {entry['median_s']:.3f} s (CPU {entry['cpu_median_s']:.3f} s) "
              f"of {RUNS}, {target}; {modules:.0f} modules imported")  # fmt: skip
    report["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(f"load average before {report['load_average_before']}, after {report['load_average_after']}")
    path = ROOT / "bench" / "results" / "startup.json"
    path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
