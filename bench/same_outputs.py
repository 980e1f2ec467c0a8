"""The numbers a refactor must not move: gammas of Tables 1-2 and of every shipped problem.

    python bench/same_outputs.py --write before.json      # on the old code
    python bench/same_outputs.py --compare before.json    # on the new code: prints both, exit 1 on a change

``bench/results/same_outputs_before.json`` holds the numbers of the code before the redesign
into programs, one solver chain and typed results; the present code reproduces all of them.

Each entry is the analysis of one problem on one delay interval (the problem's own when
not given), the synthesis of the problems with an input, and the status, gamma and
gamma_lower of each; a change above 1e-9 relative (or of a status) is reported.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import delaysyn
from delaysyn.refine import with_degree

ROOT = Path(__file__).resolve().parent.parent
TABLES = [  # Tables 1-2 of the paper: Example 4.1, Theorem 1, K = 0
    (0.98, 1.25), (1.00, 1.23), (1.02, 1.21), (1.04, 1.19),
    (0.80, 1.07), (1.00, 1.27), (1.20, 1.47), (1.32, 1.59),
]
#: (problem, basis degree): the shipped problems that need a richer basis than the paper's
DEGREES = [("gu_constant_kernel", 1), ("pietools_constant_kernel", 2)]
#: (problem, method) of the syntheses
SYNTHESISE = [("example_4_2", "direct"), ("example_4_2", "algorithm1"), ("constant_delay", "direct")]
TOL = 1e-9


def _analysis(pb: delaysyn.Problem, r1: float | None = None, r2: float | None = None) -> dict:
    res = delaysyn.analyse(pb, r1, r2)
    lower = (res.conservatism or {}).get("gamma_lower")
    return {"status": str(res.status), "gamma": res.gamma, "gamma_lower": lower}


def run() -> dict[str, dict]:
    load = lambda name: delaysyn.load_problem(ROOT / "problems" / f"{name}.yaml")  # noqa: E731
    out: dict[str, dict] = {}
    for r1, r2 in TABLES:
        out[f"analyse example_4_1 [{r1}, {r2}]"] = _analysis(load("example_4_1"), r1, r2)
    for path in sorted((ROOT / "problems").glob("*.yaml")):
        out[f"analyse {path.stem}"] = _analysis(load(path.stem))
    for name, degree in DEGREES:
        out[f"analyse {name} degree {degree}"] = _analysis(with_degree(load(name), degree))
    for name, method in SYNTHESISE:
        res = delaysyn.synthesise(load(name), method=method)
        K = None if res.K is None else [float(v) for v in res.K.ravel()]
        out[f"synthesise {name} {method}"] = {"status": str(res.status), "gamma": res.gamma, "K": K}
    for key, value in out.items():
        print(key, value)
    return out


def _differs(a: object, b: object) -> bool:
    if isinstance(a, list) and isinstance(b, list):
        return len(a) != len(b) or any(_differs(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return not math.isclose(a, b, rel_tol=TOL, abs_tol=1e-12)
    return a != b


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", type=Path)
    ap.add_argument("--compare", type=Path)
    args = ap.parse_args()
    now = run()
    if args.write:
        args.write.write_text(json.dumps(now, indent=1) + "\n")
    if not args.compare:
        return 0
    before = json.loads(args.compare.read_text())
    changed = 0
    for key in sorted(set(before) | set(now)):
        a, b = before.get(key), now.get(key)
        bad = a is None or b is None or any(_differs(a.get(f), b.get(f)) for f in set(a) | set(b))
        changed += bad
        print(("CHANGED " if bad else "same    ") + key)
        print(f"   before {a}\n   after  {b}")
    print(f"{changed} of {len(set(before) | set(now))} entries changed (tolerance {TOL:g} relative)")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
