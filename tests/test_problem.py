"""Loading valid problem files: the paper's examples, defaults, kernels, supply rates."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from delaysyn.errors import DelaysynError
from delaysyn.expr import Expr, evaluate
from delaysyn.model import KERNEL_NAMES, BasisOptions, Problem
from delaysyn.problem import DEFAULT_PASSIVITY_EPSILON, load_problem, load_problem_text

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
TAU = -0.5


def value(entry: Expr, tau: float = TAU) -> float:
    """The value of a kernel entry at tau."""
    return float(evaluate(entry, tau))


def kernel_values(matrix, tau: float = TAU) -> np.ndarray:
    """A kernel matrix (tuple of tuples of Expr) evaluated at tau."""
    return np.array([[value(e, tau) for e in row] for row in matrix], dtype=float).reshape(
        len(matrix), len(matrix[0]) if matrix else 0
    )


def minimal(extra: str = "", system: str = "") -> Problem:
    text = "delay: {r1: 0.5, r2: 1}\nsystem:\n  A1: [[-1, 0], [0, -2]]\n" + system + extra
    return load_problem_text(text, file="test.yaml")


# ---------------------------------------------------------------------------
# the paper's examples


def test_example_4_1_sizes_and_constants() -> None:
    P = load_problem(PROBLEMS / "example_4_1.yaml")
    assert (P.name, P.r1, P.r2) == ("example_4_1", 0.98, 1.25)
    assert (P.n, P.p, P.q, P.m) == (2, 0, 1, 2)
    np.testing.assert_array_equal(P.A1, [[0.1, 0], [0, -1]])
    np.testing.assert_array_equal(P.D1, [[0.1], [0.2]])
    np.testing.assert_array_equal(P.C1, [[-0.1, 0.2], [0, 0.1]])
    np.testing.assert_array_equal(P.D2, [[0.12], [0.1]])
    assert P.B1.shape == (2, 0) and P.B4.shape == (2, 0) and P.K.shape == (0, 2)
    assert not P.K_given
    assert P.supply.kind == "l2_gain" and P.supply.gamma is None
    assert P.file == str(PROBLEMS / "example_4_1.yaml")
    for arr in (P.A1, P.B1, P.C1, P.B4, P.D1, P.D2, P.K):
        assert isinstance(arr, np.ndarray) and arr.dtype == float


def test_example_4_1_kernels_match_eq_72() -> None:
    P = load_problem(PROBLEMS / "example_4_1.yaml")
    t = TAU
    es, ec, ln = np.exp(np.sin(5 * t)), np.exp(np.cos(5 * t)), np.log(2 - t)
    A2 = [[0.3 * ec - 0.1 * es - 0.4, 0.01 * ec - 0.1 * es + 1], [ln - 1, 0.4 - 0.3 * ec]]
    C2 = [[0.2 * es - 0.11, 0.1 - 0.5 * ln], [0.1 * es, 0.14 * ec - 0.2 * es]]
    assert not P.kernels["A2"].split and P.kernels["A2"].near is P.kernels["A2"].far
    np.testing.assert_allclose(kernel_values(P.kernels["A2"].near), A2, rtol=1e-14)
    np.testing.assert_allclose(kernel_values(P.kernels["C2"].near), C2, rtol=1e-14)
    # no input: the input kernels are n x 0 and m x 0
    assert P.kernels["B2"].near == ((), ()) and P.kernels["B5"].near == ((), ())


def test_example_4_2_matches_eq_76() -> None:
    P = load_problem(PROBLEMS / "example_4_2.yaml")
    assert (P.r1, P.r2, P.n, P.p, P.q, P.m) == (0.5, 1.0, 2, 1, 1, 2)
    np.testing.assert_array_equal(P.A1, [[-1, -1.9], [0, 0.1]])
    np.testing.assert_array_equal(P.B1, [[0], [1]])
    np.testing.assert_array_equal(P.D1, [[0.01], [0.02]])
    np.testing.assert_array_equal(P.C1, [[0.1, 0.15], [0, -0.2]])
    np.testing.assert_array_equal(P.B4, [[0], [0.1]])
    np.testing.assert_array_equal(P.D2, [[0.1], [0.2]])
    assert P.synthesis == {"alpha": {3: 0.5}}
    t = TAU
    s, c = np.sin(np.exp(t)), np.cos(np.exp(t))
    A2 = P.kernels["A2"]
    assert A2.split
    near = [[0.2 * c + 0.1 * s, 0.01 * c - 0.1 * s], [0, -0.4 * c]]
    far = [[0.2 * c + 0.1 * s - 0.2, 0.01 * c - 0.1 * s + 1], [np.log(2 - np.cos(t)) - 1.2, 1 - 0.4 * c]]
    np.testing.assert_allclose(kernel_values(A2.near), near, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(kernel_values(A2.far), far, rtol=1e-14)
    np.testing.assert_allclose(kernel_values(P.kernels["B2"].near), [[0.1 * s - 0.1], [0.12 * c + 0.1]])
    np.testing.assert_allclose(
        kernel_values(P.kernels["C2"].near), [[0.2 * s + 0.1, 0.1], [-0.2 * s, 0.3 * s - 0.1 * c]]
    )
    np.testing.assert_allclose(kernel_values(P.kernels["B5"].near), [[0], [0.1 - 0.1 * s]], atol=1e-15)
    for name in ("B2", "C2", "B5"):
        assert not P.kernels[name].split


def test_example_4_2_no_feedthrough_differs_only_in_D2() -> None:
    P = load_problem(PROBLEMS / "example_4_2.yaml")
    Q = load_problem(PROBLEMS / "example_4_2_no_feedthrough.yaml")
    np.testing.assert_array_equal(Q.D2, np.zeros((2, 1)))
    assert Q.name == "example_4_2_no_feedthrough"
    for key in ("A1", "B1", "C1", "B4", "D1"):
        np.testing.assert_array_equal(getattr(P, key), getattr(Q, key))
    assert P.kernels == Q.kernels
    assert np.linalg.norm(P.D2) == pytest.approx(0.2236, abs=1e-4)


def test_r1_zero_and_constant_delay_files() -> None:
    P = load_problem(PROBLEMS / "r1_zero.yaml")
    assert P.r1 == 0.0 and P.r2 == 0.5 and (P.n, P.p, P.q, P.m) == (2, 0, 1, 2)
    Q = load_problem(PROBLEMS / "constant_delay.yaml")
    assert Q.r1 == Q.r2 == 0.8 and (Q.n, Q.p, Q.q, Q.m) == (2, 1, 1, 2)


@pytest.mark.parametrize("path", sorted(PROBLEMS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_problem_file_loads(path: Path) -> None:
    P = load_problem(path)
    assert P.name == path.stem
    assert set(P.kernels) == set(KERNEL_NAMES)


def test_docs_example_loads() -> None:
    doc = (ROOT / "docs" / "problem-format.md").read_text(encoding="utf-8")
    block = re.search(r"## A complete example\s+```yaml\n(.*?)```", doc, re.S)
    assert block is not None
    P = load_problem_text(block.group(1), file="doc.yaml")
    assert (P.n, P.p, P.q, P.m) == (2, 1, 1, 2) and P.K_given
    assert P.kernels["A2"].split and P.basis.degree == 1


# ---------------------------------------------------------------------------
# defaults and sizes


def test_only_A1_gives_p_q_m_zero() -> None:
    P = load_problem_text("delay: {r1: 0.5, r2: 1}\nsystem: {A1: [[-1]]}\n")
    assert (P.n, P.p, P.q, P.m) == (1, 0, 0, 0)
    shapes = {k: getattr(P, k).shape for k in ("A1", "B1", "C1", "B4", "D1", "D2", "K")}
    assert shapes == {
        "A1": (1, 1),
        "B1": (1, 0),
        "C1": (0, 1),
        "B4": (0, 0),
        "D1": (1, 0),
        "D2": (0, 0),
        "K": (0, 1),
    }
    assert P.kernels["A2"].near == P.kernels["A2"].far
    assert value(P.kernels["A2"].near[0][0]) == 0.0
    assert P.kernels["B2"].near == ((),)
    assert P.kernels["C2"].near == () and P.kernels["B5"].near == ()
    assert all(not k.split for k in P.kernels.values())
    assert P.name == "problem" and P.file is None
    assert P.supply.kind == "l2_gain" and P.basis == BasisOptions()
    assert P.synthesis == {} and P.sweep == {}


def test_absent_matrices_are_zero_of_the_right_size() -> None:
    P = minimal(system='  B2: [["tau", 0, 0], [0, 0, 1]]\n  D2: [[1, 2, 3, 4]]\n')
    assert (P.n, P.p, P.q, P.m) == (2, 3, 4, 1)
    np.testing.assert_array_equal(P.B1, np.zeros((2, 3)))
    np.testing.assert_array_equal(P.B4, np.zeros((1, 3)))
    np.testing.assert_array_equal(P.C1, np.zeros((1, 2)))
    np.testing.assert_array_equal(P.D1, np.zeros((2, 4)))
    np.testing.assert_array_equal(P.K, np.zeros((3, 2)))
    np.testing.assert_array_equal(kernel_values(P.kernels["C2"].near), np.zeros((1, 2)))
    np.testing.assert_array_equal(kernel_values(P.kernels["B5"].near), np.zeros((1, 3)))
    np.testing.assert_array_equal(kernel_values(P.kernels["B2"].near), [[TAU, 0, 0], [0, 0, 1]])


@pytest.mark.parametrize(
    ("system", "sizes"),
    [
        ("  D1: [[1], [2]]\n", (2, 0, 1, 0)),
        ('  C2: [["tau", 1]]\n', (2, 0, 0, 1)),
        ('  B5: [["tau", 1]]\n', (2, 2, 0, 1)),
        ("  B4: [[1], [2], [3]]\n", (2, 1, 0, 3)),
        ("  D2: [[1], [2], [3]]\n  C1: [[1, 0], [0, 1], [1, 1]]\n", (2, 0, 1, 3)),
    ],
)
def test_sizes_come_from_any_given_matrix(system: str, sizes: tuple[int, int, int, int]) -> None:
    P = minimal(system=system)
    assert (P.n, P.p, P.q, P.m) == sizes


def test_scalar_is_a_1x1_matrix_and_numeric_strings_are_numbers() -> None:
    P = load_problem_text(
        "delay: {r1: 1e-3, r2: '2.5E-1'}\nsystem: {A1: -1, A2: \"exp(tau)\", B1: 2, D1: [[1e-6]]}\n"
    )
    assert P.r1 == 1e-3 and P.r2 == 0.25
    np.testing.assert_array_equal(P.A1, [[-1.0]])
    np.testing.assert_array_equal(P.B1, [[2.0]])
    np.testing.assert_array_equal(P.D1, [[1e-6]])
    assert value(P.kernels["A2"].near[0][0]) == pytest.approx(np.exp(TAU))


def test_null_values_count_as_absent() -> None:
    P = minimal(system="  B1:\n", extra="supply:\ncontroller:\nbasis:\nsynthesis:\nsweep:\nname:\n")
    assert P.p == 0 and P.supply.kind == "l2_gain" and not P.K_given and P.name == "test"


def test_bytes_are_decoded() -> None:
    P = load_problem_text("name: café\ndelay: {r1: 0, r2: 1}\nsystem: {A1: [[-1]]}\n".encode())
    assert P.name == "café"


def test_name_defaults_to_the_file_stem(tmp_path: Path) -> None:
    path = tmp_path / "my_case.yaml"
    path.write_bytes(b"\xef\xbb\xbfdelay: {r1: 0, r2: 1}\nsystem: {A1: [[-1]]}\n")  # with a BOM
    P = load_problem(path)
    assert P.name == "my_case" and P.file == str(path) and P.r1 == 0.0
    named = load_problem_text("name: custom\ndelay: {r1: 0, r2: 1}\nsystem: {A1: [[-1]]}\n", file="x.yaml")
    assert named.name == "custom" and named.file == "x.yaml"


# ---------------------------------------------------------------------------
# kernels


def test_single_matrix_kernel_is_shared_by_both_segments() -> None:
    P = minimal(system='  A2: [["sin(tau)", 1], [0, "tau^2"]]\n')
    K = P.kernels["A2"]
    assert not K.split and K.near is K.far
    np.testing.assert_allclose(kernel_values(K.near), [[np.sin(TAU), 1], [0, TAU**2]])
    assert K.field("near", 1, 0) == "system.A2[1][0]"
    assert K.field("far", 0, 1) == "system.A2[0][1]"


def test_near_far_kernel() -> None:
    P = minimal(system='  A2:\n    near: [["tau", 0], [0, 1]]\n    far: [[2, 0], [0, "exp(tau)"]]\n')
    K = P.kernels["A2"]
    assert K.split and K.name == "A2"
    np.testing.assert_allclose(kernel_values(K.near), [[TAU, 0], [0, 1]])
    np.testing.assert_allclose(kernel_values(K.far), [[2, 0], [0, np.exp(TAU)]])
    assert K.field("near", 1, 0) == "system.A2.near[1][0]"
    assert K.field("far", 0, 1) == "system.A2.far[0][1]"


def test_numbers_in_kernels_become_constant_expressions() -> None:
    P = minimal(system="  A2: [[1, -0.25], [3, 0]]\n")
    for row in P.kernels["A2"].near:
        for entry in row:
            assert isinstance(entry, Expr)
    np.testing.assert_array_equal(kernel_values(P.kernels["A2"].near), [[1, -0.25], [3, 0]])


def test_kernel_only_needs_to_be_finite_on_its_segment() -> None:
    # ln(tau + 0.7) is finite on near = [-0.5, 0]; 1/tau is finite on far = [-1, -0.5]
    P = minimal(system='  A2:\n    near: [["ln(tau + 0.7)", 0], [0, 0]]\n    far: [["1/tau", 0], [0, 0]]\n')
    assert P.kernels["A2"].split
    # with r1 = 0 the near part is never used
    Q = load_problem_text('delay: {r1: 0, r2: 1}\nsystem: {A1: -1, A2: {near: "1/tau", far: 1}}\n')
    assert Q.kernels["A2"].split


# ---------------------------------------------------------------------------
# supply rates, controller, basis, plain sections


def test_l2_gain_with_given_gamma() -> None:
    P = minimal(extra="supply: {type: l2_gain, gamma: 0.6}\n")
    assert P.supply.kind == "l2_gain" and P.supply.gamma == 0.6 and P.supply.J1 is None


def test_passivity_defaults() -> None:
    P = minimal(system="  C1: [[1, 0]]\n  D1: [[1], [0]]\n", extra="supply: {type: passivity}\n")
    S = P.supply
    assert S.kind == "passivity" and (P.m, P.q) == (1, 1)
    np.testing.assert_array_equal(S.J1, -DEFAULT_PASSIVITY_EPSILON * np.eye(1))
    np.testing.assert_array_equal(S.Jt, np.zeros((1, 1)))
    np.testing.assert_array_equal(S.J2, np.eye(1))
    np.testing.assert_array_equal(S.J3, np.zeros((1, 1)))
    Q = minimal(
        system="  C1: [[1, 0], [0, 1]]\n  D1: [[1, 0], [0, 1]]\n",
        extra="supply: {type: passivity, epsilon: 0.01}\n",
    )
    np.testing.assert_array_equal(Q.supply.J1, -0.01 * np.eye(2))


def test_general_supply() -> None:
    P = minimal(
        system="  C1: [[1, 0], [0, 1]]\n  D1: [[1], [0]]\n",
        extra="supply:\n  type: general\n  J1: [[-2, 0.5], [0.5, -1]]\n  Jt: [[1, 0], [0, 2]]\n"
        "  J2: [[0.1], [0]]\n  J3: [[3]]\n",
    )
    S = P.supply
    assert S.kind == "general"
    np.testing.assert_array_equal(S.J1, [[-2, 0.5], [0.5, -1]])
    np.testing.assert_array_equal(S.Jt, [[1, 0], [0, 2]])
    np.testing.assert_array_equal(S.J2, [[0.1], [0]])
    np.testing.assert_array_equal(S.J3, [[3]])
    assert np.linalg.eigvalsh(S.Jt.T @ np.linalg.solve(S.J1, S.Jt)).max() <= 0


def test_general_supply_defaults_to_zero_Jt_J2_J3() -> None:
    P = minimal(system="  C1: [[1, 0]]\n  D1: [[1, 0], [0, 1]]\n", extra="supply: {type: general, J1: -1}\n")
    S = P.supply
    assert S.Jt.shape == (1, 1) and S.J2.shape == (1, 2) and S.J3.shape == (2, 2)
    assert not S.Jt.any() and not S.J2.any() and not S.J3.any()


def test_l2_gain_without_output_or_disturbance_is_pure_stability() -> None:
    P = minimal(extra="supply: {type: l2_gain}\n")
    assert (P.m, P.q) == (0, 0) and P.supply.kind == "l2_gain"


def test_controller_given() -> None:
    P = minimal(system="  B1: [[0], [1]]\n", extra="controller: {K: [[0.6505, -2.6021]]}\n")
    assert P.K_given
    np.testing.assert_array_equal(P.K, [[0.6505, -2.6021]])
    Q = minimal(system="  B1: [[0], [1]]\n", extra="controller: {}\n")
    assert not Q.K_given and Q.K.shape == (1, 2) and not Q.K.any()


def test_basis_options() -> None:
    P = minimal(
        extra='basis:\n  near: {f: ["1", "sin(tau)"], phi: ["cos(tau)"]}\n  far: {f: [1]}\n'
        '  extra_f: ["exp(tau)"]\n  degree: 2\n'
    )
    B = P.basis
    assert set(B.user) == {"near", "far"} and B.degree == 2
    assert [value(e) for e in B.user["near"]["f"]] == pytest.approx([1, np.sin(TAU)])
    assert [value(e) for e in B.user["near"]["phi"]] == pytest.approx([np.cos(TAU)])
    assert [value(e) for e in B.user["far"]["f"]] == [1.0] and B.user["far"]["phi"] == ()
    assert [value(e) for e in B.extra_f] == pytest.approx([np.exp(TAU)])
    only_degree = minimal(extra="basis: {degree: 3}\n").basis
    assert only_degree.user is None and only_degree.extra_f == () and only_degree.degree == 3


def test_synthesis_and_sweep_are_kept_as_dicts() -> None:
    P = minimal(extra="synthesis: {alpha: {3: 0.5}, iterations: 40}\nsweep: {r1: [0.8, 1.0]}\n")
    assert P.synthesis == {"alpha": {3: 0.5}, "iterations": 40}
    assert P.sweep == {"r1": [0.8, 1.0]}


# ---------------------------------------------------------------------------
# robustness: mutated examples give a Problem or a DelaysynError, nothing else

_BASE = yaml.safe_load((PROBLEMS / "example_4_2.yaml").read_text(encoding="utf-8"))
_BASE["controller"] = {"K": [[0.6505, -2.6021]]}
_BASE["basis"] = {"near": {"f": ["1", "sin(exp(tau))"], "phi": ["exp(tau)"]}, "extra_f": ["tau"], "degree": 1}
_BASE["supply"] = {
    "type": "general",
    "J1": [[-1, 0], [0, -1]],
    "Jt": [[1, 0], [0, 1]],
    "J2": [[0], [0]],
    "J3": [[1]],
}

_KEYS = st.sampled_from(
    ["name", "delay", "system", "supply", "r1", "r2", "A1", "A2", "B1", "near", "far", "type", "K", "f",
     "phi", "degree", "extra_f", "J1", "gamma", "epsilon", "sytem", "x", ""]
)  # fmt: skip
_FORMULAS = st.sampled_from(
    ["tau", "exp(tau)", "ln(tau)", "1/tau", "lg(tau)", "__import__('os')", "sin(", "tau^1000", "1e400", "",
     "passivity", "l2_gain", "general", "0.5", "-1", "nan", "inf", "1e-6"]
)  # fmt: skip
_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    _FORMULAS,
    st.text(max_size=8),
)
_VALUES = st.recursive(
    _SCALARS,
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(_KEYS, inner, max_size=3)),
    max_leaves=8,
)


def _paths(node, prefix=()):
    """Every path (tuple of keys/indices) to a node in nested dicts/lists."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _mutate(data, path, action: str, new_value, new_key):
    """Apply one mutation in place at ``path`` (the root is never deleted)."""
    if not path:
        return new_value if action == "replace" else data
    parent = data
    for step in path[:-1]:
        parent = parent[step]
    last = path[-1]
    if action == "delete":
        del parent[last]
    elif action == "rename" and isinstance(parent, dict):
        parent[new_key] = parent.pop(last)
    else:
        parent[last] = new_value
    return data


class _NoAliasDumper(yaml.SafeDumper):
    def ignore_aliases(self, data) -> bool:
        return True


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_example_gives_problem_or_delaysyn_error(data) -> None:
    doc = copy.deepcopy(_BASE)
    for _ in range(data.draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        path = data.draw(st.sampled_from(paths))
        action = data.draw(st.sampled_from(["delete", "rename", "replace"]))
        doc = _mutate(doc, path, action, data.draw(_VALUES), data.draw(_KEYS))
        if not isinstance(doc, dict | list):
            break
    text = yaml.dump(doc, Dumper=_NoAliasDumper)
    try:
        result = load_problem_text(text, file="mutated.yaml")
    except DelaysynError as err:
        assert "\n" not in str(err) and str(err).startswith("mutated.yaml: ")
    else:
        assert isinstance(result, Problem)


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_edited_text_gives_problem_or_delaysyn_error(data) -> None:
    text = (PROBLEMS / "example_4_1.yaml").read_text(encoding="utf-8")
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(text)))
        j = data.draw(st.integers(i, min(len(text), i + 20)))
        text = (
            text[:i]
            + data.draw(st.sampled_from(["", "[", "]", ":", "-", " ", "\n", "&a", "*a", "x", "'", "{"]))
            + text[j:]
        )
    try:
        result = load_problem_text(text, file="edited.yaml")
    except DelaysynError as err:
        assert "\n" not in str(err)
    else:
        assert isinstance(result, Problem)
