"""The numbers a refactor must not move: gammas of Tables 1-2 and of every shipped problem.

    python bench/same_outputs.py --write before.json      # on the old code
    python bench/same_outputs.py --compare before.json    # on the new code: prints both, exit 1 on a change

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

ROOT = Path(__file__).resolve().parent.parent
TABLES = [
    ("example_4_1", 0.0, 0.2), ("example_4_1", 0.24, 0.51), ("example_4_1", 0.98, 1.25),
    ("example_4_1", 1.32, 1.59),
    ("example_4_2", 0.0, 0.2), ("example_4_2", 0.24, 0.51), ("example_4_2", 0.98, 1.25),
    ("example_4_2", 1.32, 1.59),
]
SYNTHESISE = ["example_4_2", "constant_delay"]
TOL = 1e-9


def _cases() -> list[tuple[str, str, float | None, float | None]]:
    cases = [("analyse", name, r1, r2) for name, r1, r2 in TABLES]
    cases += [("analyse", p.stem, None, None) for p in sorted((ROOT / "problems").glob("*.yaml"))]
    cases += [("synthesise", name, None, None) for name in SYNTHESISE]
    return cases


def run() -> dict[str, dict]:
    out: dict[str, dict] = {}
    for kind, name, r1, r2 in _cases():
        pb = delaysyn.load_problem(ROOT / "problems" / f"{name}.yaml")
        key = f"{kind} {name} [{r1}, {r2}]"
        if kind == "analyse":
            res = delaysyn.analyse(pb, r1, r2)
            lower = (res.conservatism or {}).get("gamma_lower")
            out[key] = {"status": str(res.status), "gamma": res.gamma, "gamma_lower": lower}
        else:
            res = delaysyn.synthesise(pb)
            K = None if res.K is None else [float(v) for v in res.K.ravel()]
            out[key] = {"status": str(res.status), "gamma": res.gamma, "K": K}
        print(key, out[key], flush=True)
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
