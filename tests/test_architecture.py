"""Who may import whom: every module imports alone, the import graph has no cycle, lmi/ stays pure.

The import graph has an edge ``a -> b`` for every ``import delaysyn.b`` / ``from delaysyn.b
import x`` in module ``a`` (``from delaysyn import b`` when ``b`` is a module; ``from
delaysyn.b import x`` is an edge to ``delaysyn.b.x`` when that is a module), wherever it
stands: at the top, inside a function or under ``if TYPE_CHECKING``.  A submodule's implicit
import of its package's ``__init__`` is not an edge.  The rules:

1. every module of delaysyn imports in a fresh interpreter, alone;
2. the graph has no cycle, except through the edges of :data:`ALLOWED_BACK_EDGES` (an import
   inside a function that points back up; each one listed with its reason);
3. a module of ``delaysyn.lmi`` (the pure builders of the paper's conditions) imports, from
   delaysyn, only ``delaysyn.lmi.*``, ``delaysyn.model``, ``delaysyn.errors``,
   ``delaysyn.status`` and ``delaysyn.expr``; outside delaysyn only the standard library,
   numpy and cvxpy (cvxpy inside functions: the builders on cvxpy variables).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import delaysyn

PACKAGE = Path(delaysyn.__file__).parent
#: (importer, imported): imports inside a function that close a cycle, and why they may.
ALLOWED_BACK_EDGES = {
    # Problem.from_matrices, a constructor of the model that delegates to the loader
    ("delaysyn.model", "delaysyn.problem"),
}
LMI_MAY_IMPORT = ("delaysyn.lmi", "delaysyn.model", "delaysyn.errors", "delaysyn.status", "delaysyn.expr")
LMI_THIRD_PARTY = {"numpy", "cvxpy"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> tuple[set[str], set[str]]:
    """(the delaysyn modules, the top-level names of the other packages) that ``path`` imports."""
    ours, others = set(), set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES else node.module
                     for a in node.names]  # fmt: skip
        else:
            continue
        for name in names:
            (ours if name.split(".")[0] == "delaysyn" else others).add(name)
    return {m for m in ours if m in MODULES}, {n.split(".")[0] for n in others}


GRAPH = {name: _imports(path)[0] - {name} for name, path in MODULES.items()}


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_imports_alone(module: str) -> None:
    run = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of ``graph`` as a list of modules, or None."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(v: str) -> list[str] | None:
        state[v] = 1
        path.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1:
                return path[path.index(w) :] + [w]
            if w not in state and (found := visit(w)):
                return found
        state[v] = 2
        path.pop()
        return None

    for v in sorted(graph):
        if v not in state and (found := visit(v)):
            return found
    return None


def test_the_import_graph_has_no_cycle() -> None:
    graph = {a: {b for b in bs if (a, b) not in ALLOWED_BACK_EDGES} for a, bs in GRAPH.items()}
    assert _cycle(graph) is None
    for a, b in ALLOWED_BACK_EDGES:  # each allowance is still needed (else: remove it)
        assert b in GRAPH[a]


def test_the_check_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith("delaysyn.lmi")))
def test_lmi_imports_only_the_model_and_itself(module: str) -> None:
    ours, others = _imports(MODULES[module])
    assert {m for m in ours if not m.startswith(LMI_MAY_IMPORT)} == set()
    assert others - LMI_THIRD_PARTY - set(sys.stdlib_module_names) == set()


#: The layers of docs/architecture.md, bottom up: a module imports from its own layer or below.
LAYERS = {
    0: ("errors", "status", "checks", "blas", "lmi.names", "outputs"),
    1: ("expr", "enclosure", "resolution"),
    2: ("model", "problem", "provenance", "options", "results", "schemas", "rerun"),
    3: ("decomposition",),
    4: ("lmi",),
    5: ("programs", "certificate", "budget"),
    6: ("ipm", "ipm_linalg", "ipm_krylov", "ipm_scaling", "ipm_dual", "ipm_steps", "sdp_structure",
        "solvers"),
    7: ("verification", "simulation", "tvbound", "proof"),
    8: ("normalise", "lemma_weight", "analysis", "conservatism", "diagnosis", "refine", "synthesis",
        "synthesis_stages", "synthesis_direct", "synthesis_checks", "synthesis_lqr", "direct", "hinf_start",
        "algorithm1"),
    9: ("sweeps", "loading"),
    10: ("plots", "tvbound.plot"),
    11: ("commands", "cli"),
}
#: (importer, imported) edges that point up a layer, and why they may.
ALLOWED_UP_EDGES = {
    ("delaysyn.model", "delaysyn.problem"): "same layer",
}


def _layer(module: str) -> int:
    rest = module.removeprefix("delaysyn.")
    best = None
    for layer, names in LAYERS.items():
        for name in names:
            if (rest == name or rest.startswith(name + ".")) and (best is None or len(name) > best[1]):
                best = (layer, len(name))
    assert best is not None, f"{module} is in no layer of docs/architecture.md"
    return best[0]


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m != "delaysyn"))
def test_every_module_imports_only_its_layer_or_below(module: str) -> None:
    mine = _layer(module)
    up = {b for b in GRAPH[module] if b != "delaysyn" and _layer(b) > mine}
    up -= {b for a, b in ALLOWED_UP_EDGES if a == module}
    assert up == set(), f"{module} (layer {mine}) imports {sorted(up)} from above"


def test_the_layer_rule_sees_an_upward_import() -> None:
    assert _layer("delaysyn.lmi.theorem1") < _layer("delaysyn.solvers.chain") < _layer("delaysyn.analysis")
    assert _layer("delaysyn.tvbound.plot") == _layer("delaysyn.plots") > _layer("delaysyn.tvbound.bound")
    assert _layer("delaysyn.outputs") < _layer("delaysyn.results")
