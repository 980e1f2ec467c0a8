"""Proposition 1, done automatically: the decomposition (3)-(10) of the kernels.

For each segment of the delay interval (``near`` = [-r1, 0], index 1, and
``far`` = [-r2, -r1], index 2) this module builds

* the differentiable basis ``f`` (d functions) and the complement ``phi``
  (delta functions) such that ``f'(tau) = M fhat(tau)`` with
  ``fhat = [phi; f]`` (7), (10);
* the coefficient matrices with ``kernel(tau) = coeff @ (fhat(tau) kron I)``:
  A2, B2, C2, B5 on ``near`` (3), (5) and the paper's A3, B3, C3, B6 on
  ``far`` (4), (6), all stored under the kernel names;
* the Gram matrices ``G`` of fhat (8)-(9) and ``F`` of f (Theorem 1) by
  composite Gauss-Legendre quadrature.

The automatic basis is ``f = [1, kernel atoms, basis.extra_f, Legendre]``:
every differentiable atom of the expanded kernel entries
(:func:`delaysyn.expr.expand`), with ``phi`` made of the non-differentiable
kernel atoms and of the atoms of ``f'`` that are not already in fhat.
Numerically dependent functions are detected by an ordered rank-revealing
QR (Gram-Schmidt with re-orthogonalisation) of the quadrature-weighted
samples; a dependent kernel atom or f candidate is dropped and expressed
through the kept ones by least squares on the grid.  A non-polynomial atom of
``f'`` is kept in phi unless it is zero, however nearly dependent, so that
(7) ``f' = M fhat`` holds to rounding (the LMI layer's Gram factor drops the
numerically null directions it adds to G); a polynomial one is matched
exactly in the segment's mapped variable.
A user-given basis replaces the automatic one on its segment and is checked.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from dataclasses import field as dc_field
from fractions import Fraction
from typing import NamedTuple

import numpy as np
from numpy.polynomial.legendre import leg2poly
from scipy.linalg import solve_triangular

from delaysyn.blas import single_thread
from delaysyn.enclosure import (
    NEGLIGIBLE,
    Unbounded,
    enclose,
    polynomial_degree,
    polynomial_magnitude,
    residual_bound,
    slope,
)
from delaysyn.errors import DelaysynError, NumericalError
from delaysyn.expr import (
    Cmp,
    Const,
    Expr,
    Var,
    add,
    children,
    diff,
    evaluate,
    expand,
    is_differentiable,
    mul,
    power,
    rebuild,
    substitute,
    to_string,
)
from delaysyn.model import (
    KERNEL_NAMES,
    Decomposition,
    Kernel,
    Problem,
    Segment,
    check_delay_interval,
    segment_spans,
)
from delaysyn.resolution import composite_rule, partition_of, split_panels

__all__ = [
    "Quadrature",
    "decompose",
    "gram",
    "legendre_basis",
    "reconstruct",
    "segment_values",
    "DEPENDENCE_TOL",
    "RECONSTRUCTION_TOL",
]

TAU = "tau"
ONE = Const(1.0)
#: Relative residual (weighted L2) under which a function counts as dependent on the previous ones.
DEPENDENCE_TOL = 1e-10
#: Relative error allowed when a function is rebuilt from fhat: max-norm on the grid (the
#: screening test), rigorous L2 norm over sup * sqrt(length) on the segment (the final word).
RECONSTRUCTION_TOL = 1e-8
#: Shortest segment, relative to max(1, |a|, |b|).
_MIN_RELATIVE_LENGTH = 1e-8
#: Largest cancellation (sum of |terms| over |value|) for which the exact atom coefficients are used.
_MAX_CANCELLATION = 1e4
_EPS = float(np.finfo(float).eps)


# ---------------------------------------------------------------------------
# Quadrature
# ---------------------------------------------------------------------------


class Quadrature(NamedTuple):
    """A converged composite Gauss-Legendre rule on [a, b] and the Gram matrix it gives.

    Attributes
    ----------
    nodes, weights : the rule (``sum(weights * g(nodes))`` integrates g over [a, b])
    gram : the Gram matrix ``int_a^b g(tau) g(tau)^T dtau`` of the functions (8)-(9)
    samples : the function values at the nodes, one row per function
    error : the estimate of the accuracy: the largest change of an entry of the
        unit-diagonal Gram matrix between the last two refinements
    panels : the number of panels of the rule
    """

    nodes: np.ndarray
    weights: np.ndarray
    gram: np.ndarray
    samples: np.ndarray
    error: float
    panels: int


def _samples(functions: Sequence[Expr], tau: np.ndarray) -> np.ndarray:
    if not functions:
        return np.zeros((0, tau.size))
    return np.vstack([np.broadcast_to(evaluate(g, tau), tau.shape) for g in functions])


def _fmt(x: float) -> str:
    return "0" if x == 0 else f"{x:.12g}"


def _first_bad(values: np.ndarray, tau: np.ndarray) -> float | None:
    bad = ~np.isfinite(values)
    if not bad.any():
        return None
    return float(tau[np.argmax(bad)])


@single_thread
def gram(
    functions: Sequence[Expr],
    a: float,
    b: float,
    *,
    edges: np.ndarray | None = None,
    rtol: float = 1e-12,
    order: int = 16,
    max_panels: int = 4096,
) -> Quadrature:
    """Gram matrix of ``functions`` on [a, b] by composite Gauss-Legendre quadrature (8)-(9).

    The rule starts with one panel between consecutive ``edges`` (the
    breakpoints of :func:`delaysyn.resolution.partition_of`; default ``[a, b]``)
    and every panel is halved until two successive Gram matrices agree to
    ``rtol`` relative to their diagonal (``|dG_ij| <= rtol sqrt(G_ii G_jj)``) or
    ``max_panels`` panels are reached; ``error`` is the last change. The BLAS runs on one
    thread, so that G is the same to the last bit in a sweep worker and in the caller.

    Raises
    ------
    NumericalError
        If a function is not finite at a node.
    """
    a, b = float(a), float(b)
    base = np.array([a, b]) if edges is None else np.asarray(edges, dtype=float)
    funcs = list(functions)
    split = 1
    prev: np.ndarray | None = None
    error = math.inf
    while True:
        nodes, weights = composite_rule(split_panels(base, split), order)
        S = _samples(funcs, nodes)
        if not np.isfinite(S).all():
            k = int(np.argmax(~np.isfinite(S).all(axis=1)))
            where = _first_bad(S[k], nodes)
            raise NumericalError(f"'{to_string(funcs[k])}' is not finite at tau = {_fmt(where)}")
        with np.errstate(over="ignore", invalid="ignore"):
            G = (S * weights) @ S.T
        if not np.isfinite(G).all():
            k = int(np.argmax(~np.isfinite(np.diag(G)))) if not np.isfinite(np.diag(G)).all() else 0
            raise NumericalError(
                f"'{to_string(funcs[k])}' is too large on [{_fmt(a)}, {_fmt(b)}]: its square overflows "
                "double precision (rescale the kernel)"
            )
        if prev is not None:
            d = np.sqrt(np.maximum(np.diag(G), np.finfo(float).tiny))
            error = float(np.max(np.abs(G - prev) / np.outer(d, d))) if funcs else 0.0
            if error <= rtol or (base.size - 1) * split >= max_panels:
                return Quadrature(nodes, weights, G, S, error, (base.size - 1) * split)
        prev = G
        split *= 2


# ---------------------------------------------------------------------------
# Ordered rank-revealing test and least squares on the grid
# ---------------------------------------------------------------------------


class _Span:
    """An orthonormal basis (weighted L2 on the grid) grown function by function."""

    def __init__(self, sqrt_w: np.ndarray, tol: float = DEPENDENCE_TOL) -> None:
        self.sqrt_w = sqrt_w
        self.tol = tol
        self.Q = np.zeros((sqrt_w.size, 0))

    def _weighted(self, values: np.ndarray) -> np.ndarray:
        """The weighted samples, scaled to a largest entry of 1 (no underflow in the norms)."""
        v = values * self.sqrt_w
        peak = float(np.max(np.abs(v))) if v.size else 0.0
        return v / peak if peak > 0.0 else v

    def residual(self, values: np.ndarray) -> float:
        """Relative weighted-L2 distance of ``values`` to the span (0 for a zero function)."""
        v = self._weighted(values)
        norm = float(np.linalg.norm(v))
        if norm == 0.0:
            return 0.0
        r = v - self.Q @ (self.Q.T @ v)
        r = r - self.Q @ (self.Q.T @ r)
        return float(np.linalg.norm(r)) / norm

    def try_add(self, values: np.ndarray, tol: float | None = None) -> bool:
        """Add ``values`` if independent of the span (relative residual > ``tol``, default the span's);
        report whether added.

        A function below :data:`~delaysyn.enclosure.NEGLIGIBLE` on the whole segment is zero here.
        """
        if not values.size or float(np.max(np.abs(values))) <= NEGLIGIBLE:
            return False
        v = self._weighted(values)
        norm = float(np.linalg.norm(v))
        if norm == 0.0:
            return False
        r = v - self.Q @ (self.Q.T @ v)
        r = r - self.Q @ (self.Q.T @ r)
        rn = float(np.linalg.norm(r))
        if rn <= (self.tol if tol is None else tol) * norm:
            return False
        self.Q = np.column_stack([self.Q, r / rn])
        return True


@dataclass
class _Grid:
    """fhat sampled on the quadrature nodes (for least squares) and on nodes + end points (checks)."""

    a: float
    b: float
    nodes: np.ndarray
    weights: np.ndarray
    fhat: tuple[Expr, ...]
    values: np.ndarray  # (kappa, N + 2): nodes, then a, then b

    def __post_init__(self) -> None:
        self.points = np.concatenate([self.nodes, [self.a, self.b]])
        self.sqrt_w = np.sqrt(self.weights)
        A = (self.values[:, : self.nodes.size] * self.sqrt_w).T
        self.Qr, self.R = np.linalg.qr(A)
        self.index = {g: k for k, g in enumerate(self.fhat)}
        self.scale = np.max(np.abs(self.values), axis=1) if self.values.size else np.zeros(0)
        self._cache: dict[Expr, np.ndarray | None] = {}
        self._prop: dict[Expr, tuple[int, float] | None] = {}

    def lstsq(self, values: np.ndarray) -> np.ndarray:
        """Least-squares coefficients on fhat of a function given by its values at ``points``."""
        rhs = self.Qr.T @ (values[: self.nodes.size] * self.sqrt_w)
        return solve_triangular(self.R, rhs)

    def error(self, values: np.ndarray, coef: np.ndarray) -> tuple[float, float]:
        """(max error, scale) of the reconstruction ``coef @ fhat`` of ``values``."""
        err = float(np.max(np.abs(values - coef @ self.values)))
        scale = max(float(np.max(np.abs(values))), float(np.abs(coef) @ self.scale))
        return err, scale

    def ok(self, values: np.ndarray, coef: np.ndarray) -> bool:
        err, scale = self.error(values, coef)
        return err <= max(RECONSTRUCTION_TOL * scale, NEGLIGIBLE)

    def proportional(self, atom: Expr) -> tuple[int, float] | None:
        """(k, c) when ``atom = c * fhat_k`` on the grid (e.g. ``(tau - 2)^-1 = -(2 - tau)^-1``)."""
        if atom in self._prop:
            return self._prop[atom]
        v = np.broadcast_to(evaluate(atom, self.points), self.points.shape)
        result = None
        if np.isfinite(v).all() and np.any(v):
            vw = v[: self.nodes.size] * self.sqrt_w
            for k in range(len(self.fhat)):
                uw = self.values[k, : self.nodes.size] * self.sqrt_w
                uu = float(uw @ uw)
                if uu == 0.0:
                    continue
                c = float(uw @ vw) / uu
                if c != 0.0 and np.max(np.abs(v - c * self.values[k])) <= 1e-13 * np.max(np.abs(v)):
                    result = (k, c)
                    break
        self._prop[atom] = result
        return result

    def atom_coefficients(self, atom: Expr) -> np.ndarray | None:
        """Coefficients of ``atom`` on fhat (structural if it is in fhat), None if not spanned."""
        if atom in self._cache:
            return self._cache[atom]
        coef = np.zeros(len(self.fhat))
        if atom in self.index:
            coef[self.index[atom]] = 1.0
            self._cache[atom] = coef
            return coef
        vals = np.broadcast_to(evaluate(atom, self.points), self.points.shape)
        if not np.isfinite(vals).all():
            self._cache[atom] = None
            return None
        coef = self.lstsq(vals)
        result = coef if self.ok(vals, coef) else None
        self._cache[atom] = result
        return result

    def structural(self, g: Expr) -> bool:
        """Whether every atom of ``g`` is an entry of fhat or proportional to one."""
        _, atoms = expand(g, TAU)
        return all(atom in self.index or self.proportional(atom) is not None for atom in atoms)

    def represent(self, g: Expr) -> tuple[np.ndarray, Expr | None]:
        """Coefficients ``c`` with ``g = c @ fhat`` on the segment, and the first unspanned atom (or None).

        The atoms of ``g`` that are functions of fhat get their exact coefficients;
        the rest (atoms dropped as numerically dependent) is fitted by least squares
        on the grid; the reconstruction is verified on the nodes and the end points.
        """
        values = np.broadcast_to(evaluate(g, self.points), self.points.shape)
        c0, atoms = expand(g, TAU)
        terms = ([(ONE, c0)] if c0 != 0.0 else []) + list(atoms.items())
        coef = np.zeros(len(self.fhat))
        rest = []
        magnitude = 0.0
        for atom, k in terms:
            hit = (self.index[atom], 1.0) if atom in self.index else self.proportional(atom)
            if hit is not None:
                coef[hit[0]] += k * hit[1]
                magnitude += abs(k * hit[1]) * self.scale[hit[0]]
            else:
                rest.append((atom, k))
                magnitude += abs(k) * float(np.max(np.abs(evaluate(atom, self.points))))
        peak = float(np.max(np.abs(values))) if values.size else 0.0
        if rest and magnitude > _MAX_CANCELLATION * max(peak, np.finfo(float).tiny):
            coef = self.lstsq(values)  # heavy cancellation in the expansion: fit g as a whole
        elif rest:
            coef = coef + self.lstsq(values - coef @ self.values)
        if self.ok(values, coef):
            return coef, None
        for atom, _ in rest or terms:
            if self.atom_coefficients(atom) is None:
                return coef, atom
        return coef, g


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------


def legendre_basis(degree: int, a: float, b: float) -> tuple[Expr, ...]:
    """The Legendre polynomials of degree 1..degree shifted and scaled to [a, b], in tau.

    ``P_k((2 tau - a - b) / (b - a))`` written as ``sum_j c_j x^j`` with ``x`` the affine map.
    """
    if degree <= 0:
        return ()
    alpha = 2.0 / (b - a)
    beta = -(a + b) / (b - a)
    x = add(mul(Const(alpha), Var(TAU)), Const(beta))
    out = []
    for k in range(1, degree + 1):
        c = leg2poly([0.0] * k + [1.0])
        out.append(
            add(*(mul(Const(float(cj)), power(x, Const(float(j)))) for j, cj in enumerate(c) if cj != 0))
        )
    return tuple(out)


def _as_expr(e: Expr | float) -> Expr:
    if isinstance(e, Expr):
        return e
    if isinstance(e, int | float) and math.isfinite(float(e)):
        return Const(float(e))
    raise DelaysynError(f"not an expression: {e!r}")


def _kernel_sizes(problem: Problem) -> dict[str, tuple[int, int]]:
    n, p, m = problem.n, problem.p, problem.m
    return {"A2": (n, n), "B2": (n, p), "C2": (m, n), "B5": (m, p)}


def _matrix(
    kernel: Kernel, segment: str, rows: int, cols: int, where: tuple[float, float] = (0.0, 0.0)
) -> tuple[tuple[Expr, ...], ...]:
    """The kernel's formula matrix on ``segment`` (= [a, b] of ``where``), checked against (rows, cols)."""
    mat = kernel.on(*where, segment == "far")
    mat = tuple(tuple(row) for row in mat)
    if rows * cols == 0 and sum(len(r) for r in mat) == 0:
        return tuple(() for _ in range(rows))
    if len(mat) != rows or any(len(r) != cols for r in mat):
        shape = f"{len(mat)}x{len(mat[0]) if mat else 0}"
        where = f"system.{kernel.name}.{segment}" if kernel.split else f"system.{kernel.name}"
        raise DelaysynError(f"kernel {kernel.name} must be {rows}x{cols}, got {shape}", field=where)
    return tuple(tuple(_as_expr(e) for e in row) for row in mat)


@dataclass(frozen=True)
class _Entry:
    kernel: Kernel
    i: int
    j: int
    expr: Expr


def _entries(
    problem: Problem, segment: str, a: float | None = None, b: float | None = None
) -> tuple[dict[str, tuple[tuple[Expr, ...], ...]], list[_Entry]]:
    """The kernels' formula matrices on the segment [a, b] (:func:`_on_segment`; as written when no
    ends are given), and their entries."""
    sizes = _kernel_sizes(problem)
    mats: dict[str, tuple[tuple[Expr, ...], ...]] = {}
    entries: list[_Entry] = []
    for name in KERNEL_NAMES:
        kernel = problem.kernels.get(name)
        rows, cols = sizes[name]
        if kernel is None:
            mats[name] = tuple(tuple(Const(0.0) for _ in range(cols)) for _ in range(rows))
            continue
        mat = _matrix(kernel, segment, rows, cols, (a, b) if a is not None and b is not None else (0.0, 0.0))
        if a is not None and b is not None:
            mat = tuple(tuple(_on_segment(e, a, b) for e in row) for row in mat)
        mats[name] = mat
        for i, row in enumerate(mats[name]):
            for j, e in enumerate(row):
                entries.append(_Entry(kernel, i, j, e))
    return mats, entries


def _on_segment(e: Expr, a: float, b: float) -> Expr:
    """``e`` with every comparison that is constant on the open segment (a, b) replaced by that constant.

    The kernels enter Theorem 1 only through integrals over the segment, so a value taken at an
    end point alone does not count: ``3*(tau >= -0.5)`` is 0 on the far segment [-r2, -0.5]. A jump
    inside the segment stays, and the basis must follow it.
    """
    operands = children(e)
    if operands:
        new = [_on_segment(c, a, b) for c in operands]  # inner comparisons first
        if not all(x is y for x, y in zip(new, operands, strict=True)):
            e = rebuild(e, new)
    if isinstance(e, Cmp):
        truth = _constant_truth(e, a, b)
        return e if truth is None else Const(truth)
    return e


def _constant_truth(cmp: Cmp, a: float, b: float) -> float | None:
    """The value of the canonical comparison ``d > 0`` or ``d >= 0`` on all of (a, b), if it is one.

    For an affine ``d = c0 + c1 tau`` (c1 > 0, the canonical orientation) the root is compared with
    a and b in exact rational arithmetic; otherwise an enclosure of d on [a, b] must exclude 0.
    """
    d = cmp.left
    c0, atoms = expand(d, TAU)
    if set(atoms) == {Var(TAU)} and atoms[Var(TAU)] > 0:
        root = -Fraction(c0) / Fraction(atoms[Var(TAU)])
        if root <= Fraction(a):
            return 1.0
        if root >= Fraction(b):
            return 0.0
        return None
    lo, hi = enclose(d, a, b)
    if float(lo) > 0:
        return 1.0
    if float(hi) < 0:
        return 0.0
    sign = _open_sign(d, a, b)
    return None if sign is None else float(sign > 0)


#: Panels halved toward each end of the segment when the sign of a comparison is decided on it.
_SIGN_LEVELS = 110


def _open_sign(d: Expr, a: float, b: float) -> int | None:
    """+1 or -1 when ``d`` has that strict sign on the open segment (a, b), None if not proved.

    The enclosures of ``d`` on panels halved toward both ends must have the sign; an end panel
    where they do not (``d`` vanishes at the end, ``sin(tau)`` at 0) is decided by the slope of
    ``d`` on it (``d(t) = d(end) + slope (t - end)``). What stays unproved at the ends (a zero
    derivative there, ``tau^3`` at 0) may weigh at most ``eps^2 (b - a)`` in width: a relative L2
    error of eps, far below the reconstruction tolerance.
    """
    length = b - a
    steps = length * 2.0 ** -np.arange(1, _SIGN_LEVELS)
    inner = np.unique(np.concatenate([a + steps, b - steps]))
    edges = np.concatenate([[a], inner[(inner > a) & (inner < b)], [b]])
    lo, hi = enclose(d, edges[:-1], edges[1:])
    mid = edges.size // 2
    sign = 1 if lo[mid - 1] > 0 else -1 if hi[mid - 1] < 0 else 0
    if sign == 0:
        return None
    good = (lo > 0) if sign > 0 else (hi < 0)
    bad = np.flatnonzero(~good)
    left = bad[bad < mid - 1]
    right = bad[bad > mid - 1]
    first = int(left[-1]) + 1 if left.size else 0  # the unproved run at a: panels [0, first)
    last = int(right[0]) if right.size else edges.size - 1  # the one at b: panels [last, end)
    if left.size and left.size != first or right.size and right.size != edges.size - 1 - last:
        return None  # an unproved panel inside
    unproved = 0.0
    if first:
        unproved += _end_sliver(d, a, float(edges[first]), sign, +1)
    if last < edges.size - 1:
        unproved += _end_sliver(d, b, float(edges[last]), sign, -1)
    return sign if unproved <= _EPS**2 * length else None


def _end_sliver(d: Expr, end: float, other: float, sign: int, inward: int) -> float:
    """The width next to ``end`` on which ``sign * d > 0`` is not proved, on the panel between ``end``
    and ``other`` (``inward`` +1 at the left end, -1 at the right one), by the slope of d there."""
    width = abs(other - end)
    lo, hi = enclose(d, end, end)
    s_lo, s_hi = slope(d, min(end, other), max(end, other))
    grow = float(s_lo if sign * inward > 0 else -s_hi)  # the least growth of sign * d inward
    if not math.isfinite(grow) or grow <= 0.0:
        return width
    at_end = float(-lo if sign > 0 else hi)  # how far sign * d(end) may be below 0
    return min(width, max(at_end, 0.0) / grow * (1 + 4 * _EPS))


def _unbounded_near(g: Expr, a: float, b: float) -> float | None:
    """Where ``g`` is not provably bounded on [a, b] (by its enclosures), or None if it is."""
    if polynomial_magnitude(g, max(abs(a), abs(b))) < 1e300:  # a polynomial, far from overflow
        return None
    try:
        partition_of((g,), a, b, tight=False)
    except Unbounded as exc:
        return exc.where
    return None


def _bounded_all(functions: list[Expr], a: float, b: float) -> list[bool]:
    """Which of ``functions`` are provably bounded on [a, b] (one enclosure pass for all)."""
    ok = [True] * len(functions)
    while True:
        live = [k for k in range(len(functions)) if ok[k]]
        try:
            partition_of(tuple(functions[k] for k in live), a, b, tight=False)
            return ok
        except Unbounded as exc:
            ok[live[exc.index]] = False


def _check_kernels_bounded(entries: Sequence[_Entry], segment: str, a: float, b: float) -> None:
    """Prove every kernel entry bounded on [a, b] by its enclosures (one pass per kernel, as the
    loader's check: for the file's own delays the result is cached)."""
    by_kernel: dict[str, list[_Entry]] = {}
    for en in entries:
        if not isinstance(en.expr, Const):
            by_kernel.setdefault(en.kernel.name, []).append(en)
    for group in by_kernel.values():
        _check_group_bounded(group, segment, a, b)


def _check_group_bounded(entries: Sequence[_Entry], segment: str, a: float, b: float) -> None:
    try:
        partition_of(tuple(en.expr for en in entries), a, b, tight=False)
    except Unbounded as exc:
        en = entries[exc.index]
        raise DelaysynError(
            f"unbounded near tau = {_fmt(exc.where)} (a pole, log of 0, sqrt of a negative number or an "
            "overflow; a kernel must be bounded on [-r2, 0])",
            field=en.kernel.field(segment, en.i, en.j),
        ) from None


def _check_f(g: Expr, a: float, b: float, field: str) -> Expr:
    """Check that an f function is C1 with a provably bounded value and derivative; return g'."""
    if not is_differentiable(g, TAU):
        raise DelaysynError(
            f"f function '{to_string(g)}' is not differentiable (abs or a comparison)", field=field
        )
    where = _unbounded_near(g, a, b)
    if where is not None:
        raise DelaysynError(f"f function '{to_string(g)}' is unbounded near tau = {_fmt(where)}", field=field)
    dg = diff(g, TAU)
    where = _unbounded_near(dg, a, b)
    if where is not None:
        raise DelaysynError(
            f"the derivative of f function '{to_string(g)}' is unbounded near tau = {_fmt(where)} "
            "(f must be continuously differentiable on the segment)",
            field=field,
        )
    return dg


def _unique(items: Iterable[Expr]) -> list[Expr]:
    seen: set[Expr] = set()
    out = []
    for g in items:
        if g not in seen:
            seen.add(g)
            out.append(g)
    return out


# ---------------------------------------------------------------------------
# One segment
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Basis:
    f: tuple[Expr, ...]
    phi: tuple[Expr, ...]
    df: tuple[Expr, ...]  # f'
    quad: Quadrature
    functions: tuple[Expr, ...]  # the rows of quad.samples
    sups: np.ndarray  # rigorous bounds of sup |g| on the segment, one per function


def _auto_basis(problem: Problem, segment: str, a: float, b: float, entries: list[_Entry]) -> _Basis:
    """The automatic f and phi of Proposition 1 on [a, b] (see the module docstring)."""
    # 1. kernel atoms: differentiable ones (with a finite derivative) are f candidates
    f_cand: list[Expr] = [ONE]
    nondiff: list[Expr] = []
    derivs: dict[Expr, Expr] = {ONE: Const(0.0)}
    seen: set[Expr] = {ONE}
    atoms = [atom for en in entries for atom in expand(en.expr, TAU)[1]]
    atoms = [g for g in _unique(atoms) if g not in seen]
    d_atoms = {g: diff(g, TAU) for g in atoms if is_differentiable(g, TAU)}
    bounded = _bounded_all(list(d_atoms.values()), a, b)
    smooth = {g for g, ok in zip(d_atoms, bounded, strict=True) if ok}
    for atom in atoms:
        if atom in smooth:
            f_cand.append(atom)
            derivs[atom] = d_atoms[atom]
        else:
            nondiff.append(atom)
    # 2. enrichment: basis.extra_f and Legendre polynomials
    extra = [(g, f"basis.extra_f[{k}]") for k, g in enumerate(problem.basis.extra_f)]
    extra += [
        (g, f"basis.degree (P{k + 1})") for k, g in enumerate(legendre_basis(problem.basis.degree, a, b))
    ]
    for g, field in extra:
        g = _as_expr(g)
        dg = _check_f(g, a, b, field)
        if g not in seen:
            seen.add(g)
            f_cand.append(g)
            derivs[g] = dg
    # 3. derivative atoms (candidates for phi)
    d_atoms: dict[Expr, list[Expr]] = {}
    for g in f_cand:
        d_atoms[g] = [atom for atom in expand(derivs[g], TAU)[1]]
    functions = tuple(_unique([*f_cand, *nondiff, *(x for g in f_cand for x in d_atoms[g])]))
    quad, sups = _quadrature(functions, a, b)
    row = {g: k for k, g in enumerate(functions)}
    span = _Span(np.sqrt(quad.weights))
    f = [g for g in f_cand if span.try_add(quad.samples[row[g]])]
    phi: list[Expr] = []
    in_fhat = set(f)
    derivative_atoms = [x for g in f for x in d_atoms[g]]
    for atom in nondiff + derivative_atoms:
        if atom in in_fhat:
            continue
        in_fhat.add(atom)
        if span.try_add(quad.samples[row[atom]], _phi_tol(atom, atom in derivative_atoms)):
            phi.append(atom)
    return _Basis(tuple(f), tuple(phi), tuple(derivs[g] for g in f), quad, functions, sups)


def _phi_tol(atom: Expr, of_derivative: bool) -> float:
    """The dependence tolerance of a phi candidate: a non-polynomial atom of f' is kept unless it is
    zero to rounding, so that (7) f' = M fhat holds exactly; a polynomial atom is matched exactly in
    the mapped variable (``_Fit.matched``), and a kernel's own atom is fitted when dependent."""
    return DEPENDENCE_TOL if not of_derivative or polynomial_degree(atom) is not None else 0.0


def _user_basis(
    segment: str, a: float, b: float, spec: Mapping[str, Sequence[Expr]], entries: list[_Entry]
) -> _Basis:
    """A user-given f and phi on [a, b], checked for finiteness and independence."""
    unknown = set(spec) - {"f", "phi"}
    if unknown:
        raise DelaysynError(
            f"unknown key '{sorted(unknown)[0]}' (expected 'f' and 'phi')", field=f"basis.{segment}"
        )
    f = tuple(_as_expr(g) for g in spec.get("f", ()) or ())
    phi = tuple(_as_expr(g) for g in spec.get("phi", ()) or ())
    if not f and not phi:
        raise DelaysynError("a user basis needs at least one function", field=f"basis.{segment}")
    df = tuple(_check_f(g, a, b, f"basis.{segment}.f[{k}]") for k, g in enumerate(f))
    for k, g in enumerate(phi):
        where = _unbounded_near(g, a, b)
        if where is not None:
            raise DelaysynError(
                f"phi function '{to_string(g)}' is unbounded near tau = {_fmt(where)}",
                field=f"basis.{segment}.phi[{k}]",
            )
    kernel_atoms = [atom for en in entries for atom in expand(en.expr, TAU)[1]]
    functions = tuple(_unique([*f, *phi, *(x for d in df for x in expand(d, TAU)[1]), *kernel_atoms]))
    quad, sups = _quadrature(functions, a, b)
    row = {g: k for k, g in enumerate(functions)}
    span = _Span(np.sqrt(quad.weights))
    for kind, group in (("f", f), ("phi", phi)):
        for k, g in enumerate(group):
            if not span.try_add(quad.samples[row[g]]):
                raise DelaysynError(
                    f"basis function '{to_string(g)}' is linearly dependent on the ones before it "
                    f"on segment {segment} (f first, then phi)",
                    field=f"basis.{segment}.{kind}[{k}]",
                )
    return _Basis(f, phi, df, quad, functions, sups)


def _quadrature(functions: Sequence[Expr], a: float, b: float) -> tuple[Quadrature, np.ndarray]:
    """The Gram quadrature on the breakpoints that resolve ``functions``, and their sup bounds."""
    functions = tuple(functions)
    try:
        part = partition_of(functions, a, b)
        return gram(functions, a, b, edges=part.edges), part.sup
    except Unbounded as exc:
        raise NumericalError(
            f"on [{_fmt(a)}, {_fmt(b)}]: '{to_string(functions[exc.index])}' is unbounded near "
            f"tau = {_fmt(exc.where)}"
        ) from None
    except NumericalError as exc:
        raise NumericalError(f"on [{_fmt(a)}, {_fmt(b)}]: {exc.message}") from None


def _check_length(segment: str, a: float, b: float) -> None:
    length = b - a
    if length <= _MIN_RELATIVE_LENGTH * max(1.0, abs(a), abs(b)):
        raise NumericalError(
            f"the {segment} segment [{_fmt(a)}, {_fmt(b)}] is too short (length {length:.3g}): "
            "its Gram matrix F is singular to working precision; use r1 = 0 or r1 = r2 instead"
        )


@dataclass(frozen=True)
class _MappedVariable:
    """The segment [a, b] as ``tau = c + h y`` with y in [-1, 1] (up to rounding).

    A residual ``g - coef @ fhat`` is expanded and bounded in y: a polynomial such as a shifted
    Legendre polynomial is a sum of powers of y with coefficients of its own size, while its
    monomials in tau cancel by ``(|c| / h)^degree`` on a short segment far from tau = 0.
    """

    c: float
    h: float

    @classmethod
    def of(cls, a: float, b: float) -> _MappedVariable:
        return cls(0.5 * (a + b), 0.5 * (b - a))

    def __call__(self, e: Expr) -> Expr:
        """``e(c + h y)``, written with the variable named tau."""
        return substitute(e, TAU, add(Const(self.c), mul(Const(self.h), Var(TAU))))

    def edges(self, edges: np.ndarray) -> np.ndarray:
        """The breakpoints in y; the end points widened until ``c + h y`` covers [a, b] exactly."""
        y = (np.asarray(edges, dtype=float) - self.c) / self.h
        c, h = Fraction(self.c), Fraction(self.h)
        a, b = Fraction(float(edges[0])), Fraction(float(edges[-1]))
        while c + h * Fraction(float(y[0])) > a:
            y[0] = np.nextafter(y[0], -np.inf)
        while c + h * Fraction(float(y[-1])) < b:
            y[-1] = np.nextafter(y[-1], np.inf)
        return y


@dataclass
class _Fit:
    """fhat on a segment: the grid for least squares and the enclosure data for the error bounds."""

    grid: _Grid
    fhat: tuple[Expr, ...]
    sups: np.ndarray  # sup |fhat_k| (rigorous)
    edges: np.ndarray  # the breakpoints that resolve every function of the basis
    worst: float = 0.0  # the largest relative reconstruction error bound so far (L2 over sup * sqrt(length))
    _expanded: dict[int, tuple[float, dict[Expr, float]]] = dc_field(default_factory=dict)

    def __post_init__(self) -> None:
        self.mapped = _MappedVariable.of(self.grid.a, self.grid.b)
        self.mapped_edges = self.mapped.edges(self.edges)

    def certify(self, g: Expr, coef: np.ndarray, what: str, field: str | None) -> None:
        """Bound the L2 norm of ``g - coef @ fhat`` rigorously; refuse unless it is below
        RECONSTRUCTION_TOL of ``sup |g| sqrt(b - a)`` (the L2 norm is what enters the closed loop).

        The residual is bounded in the mapped variable y (:class:`_MappedVariable`); its L2 norm in
        tau is ``sqrt(h)`` times the one in y."""
        r = self.residual(g, coef)
        if isinstance(r, Const) and r.value == 0.0:
            return
        peak = float(np.max(np.abs(np.broadcast_to(evaluate(g, self.grid.points), self.grid.points.shape))))
        scale = max(peak, float(np.abs(coef) @ self.sups))
        tol = max(RECONSTRUCTION_TOL * scale, NEGLIGIBLE)
        root = math.sqrt(self.grid.b - self.grid.a)
        l2 = residual_bound(r, self.mapped_edges, tol).l2 * math.sqrt(self.mapped.h) * (1 + 4 * _EPS)
        if l2 > tol * root:
            raise DelaysynError(
                f"{what} is not represented by the basis: the L2 norm of |{what} - coefficients @ fhat| "
                f"on [{_fmt(self.grid.a)}, {_fmt(self.grid.b)}] may reach {l2:.3g}, more than "
                f"{RECONSTRUCTION_TOL:g} of its size {scale * root:.3g} (give basis functions that span it)",
                field=field,
            )
        if l2 > NEGLIGIBLE:
            self.worst = max(self.worst, l2 / (scale * root))

    def residual(self, g: Expr, coef: np.ndarray) -> Expr:
        """``g - coef @ fhat`` in the mapped variable, expanded into atoms so that like atoms cancel
        (polynomials down to their monomials in y); terms that cancel to rounding (4 eps of their sum
        of magnitudes) are dropped."""
        total: dict[Expr, float] = {}
        mags: dict[Expr, float] = {}
        parts = [(1.0, expand(self.mapped(g), TAU))]
        parts += [(-float(c), self.expanded(k)) for k, c in enumerate(coef) if c != 0.0]
        for w, (c0, atoms) in parts:
            for atom, k in ((ONE, c0), *atoms.items()):
                total[atom] = total.get(atom, 0.0) + w * k
                mags[atom] = mags.get(atom, 0.0) + abs(w * k)
        kept = [(atom, v) for atom, v in total.items() if abs(v) > 4 * _EPS * mags[atom]]
        return add(*(Const(v) if atom == ONE else mul(Const(v), atom) for atom, v in kept))

    def expanded(self, k: int) -> tuple[float, dict[Expr, float]]:
        """fhat_k in the mapped variable, expanded into atoms (cached)."""
        if k not in self._expanded:
            self._expanded[k] = expand(self.mapped(self.fhat[k]), TAU)
        return self._expanded[k]

    def represent(self, g: Expr) -> tuple[np.ndarray, Expr | None]:
        """Coefficients ``c`` with ``g = c @ fhat``, and the first unspanned atom (or None).

        When an atom of ``g`` is not an entry of fhat (the derivative of a polynomial of f, written
        in other monomials), the atoms of ``g`` and of fhat in the mapped variable are matched first
        (:meth:`matched`): the derivative of a shifted Legendre polynomial is then the sum of the
        lower ones with their exact coefficients, where a fit on the grid would mix in every
        near-dependent function of fhat with large cancelling coefficients."""
        if not self.grid.structural(g):
            coef = self.matched(g)
            if coef is not None:
                values = np.broadcast_to(evaluate(g, self.grid.points), self.grid.points.shape)
                if self.grid.ok(values, coef):
                    return coef, None
        return self.grid.represent(g)

    def matched(self, g: Expr) -> np.ndarray | None:
        """The coefficients that match the atoms of ``g`` with those of fhat in the mapped variable
        (least squares weighted by each atom's size on the segment), None unless they match to rounding."""
        c0, atoms = expand(self.mapped(g), TAU)
        columns = [self.expanded(k) for k in range(len(self.fhat))]
        rows = list(dict.fromkeys([ONE, *atoms, *(a for _, col in columns for a in col)]))
        index = {a: i for i, a in enumerate(rows)}
        E = np.zeros((len(rows), len(columns)))
        for k, (k0, col) in enumerate(columns):
            E[0, k] = k0
            for a, v in col.items():
                E[index[a], k] = v
        e = np.zeros(len(rows))
        e[0] = c0
        for a, v in atoms.items():
            e[index[a]] = v
        w = np.array([self._atom_size(a) for a in rows])
        if not np.all(np.isfinite(w)):
            return None
        Ew = E * w[:, None]
        norms = np.linalg.norm(Ew, axis=0)
        norms[norms == 0.0] = 1.0
        coef = np.linalg.lstsq(Ew / norms, e * w, rcond=None)[0] / norms  # columns equilibrated
        miss = np.abs(E @ coef - e) * w
        scale = np.abs(E) @ np.abs(coef) * w + np.abs(e) * w
        return coef if np.all(miss <= 1e-12 * max(float(np.max(scale, initial=0.0)), NEGLIGIBLE)) else None

    def _atom_size(self, atom: Expr) -> float:
        """max |atom| on the grid, in the mapped variable (a weight, not a bound)."""
        if atom == ONE:
            return 1.0
        y = (self.grid.points - self.mapped.c) / self.mapped.h
        v = np.broadcast_to(evaluate(atom, y), y.shape)
        return float(np.max(np.abs(v))) if v.size else 1.0


def _fit(basis: _Basis, a: float, b: float) -> _Fit:
    fhat = basis.phi + basis.f
    row = {g: k for k, g in enumerate(basis.functions)}
    idx = [row[g] for g in fhat]
    ends = _samples(fhat, np.array([a, b]))
    quad = basis.quad
    grid = _Grid(a, b, quad.nodes, quad.weights, fhat, np.hstack([quad.samples[idx], ends]))
    edges = partition_of(tuple(basis.functions), a, b).edges
    return _Fit(grid, fhat, basis.sups[idx], edges)


def _derivative_matrix(basis: _Basis, fit: _Fit, segment: str, user_given: bool) -> np.ndarray:
    """M with f' = M fhat (7), every row's error bounded by the enclosures."""
    M = np.zeros((len(basis.f), len(fit.fhat)))
    for i, (g, dg) in enumerate(zip(basis.f, basis.df, strict=True)):
        coef, missing = fit.represent(dg)
        field = f"basis.{segment}.f[{i}]" if user_given else f"basis ({segment} segment)"
        if missing is not None:
            if user_given:
                raise DelaysynError(
                    f"the derivative of f function '{to_string(g)}' is not in the span of fhat = [phi; f] "
                    f"on segment {segment} ('{to_string(missing)}' is not spanned)",
                    field=field,
                )
            raise NumericalError(_unrepresentable(f"the derivative of '{to_string(g)}'", dg, fit, segment))
        fit.certify(dg, coef, f"the derivative of '{to_string(g)}'", field)
        M[i] = coef
    return M


def _unrepresentable(what: str, g: Expr, fit: _Fit, segment: str) -> str:
    """Why an automatic basis does not reproduce ``g``: a jump too close to an end, or its range of
    magnitudes; not a bug."""
    jump = _first_comparison(g)
    if jump is not None:
        return (
            f"{what} '{to_string(g)}' cannot be represented to working precision on segment {segment} "
            f"[{fit.grid.a:g}, {fit.grid.b:g}]: its comparison '{to_string(jump)}' may change value "
            f"within rounding of a segment end (or on a sliver no quadrature node sees); put the jump "
            f"exactly on the end (e.g. tau >= -r1 written with the same number) or farther from it"
        )
    return (
        f"{what} '{to_string(g)}' cannot be represented to working precision on segment {segment} "
        f"[{fit.grid.a:g}, {fit.grid.b:g}]: its values span more orders of magnitude than a float "
        f"resolves (a very steep exponential, a very high power or a very long delay interval); "
        f"rescale the kernel or shorten the delay interval"
    )


def _first_comparison(e: Expr) -> Cmp | None:
    """The first comparison in ``e`` (depth first), or None."""
    if isinstance(e, Cmp):
        return e
    for c in children(e):
        found = _first_comparison(c)
        if found is not None:
            return found
    return None


def _coefficient_matrices(
    problem: Problem, mats: dict, fit: _Fit, segment: str, user_given: bool
) -> dict[str, np.ndarray]:
    """kernel = coeff @ (fhat kron I)  (3)-(6), every entry's error bounded by the enclosures."""
    sizes = _kernel_sizes(problem)
    kappa = len(fit.fhat)
    coeffs: dict[str, np.ndarray] = {}
    for name in KERNEL_NAMES:
        rows, cols = sizes[name]
        C = np.zeros((rows, kappa * cols))
        for i, r in enumerate(mats[name]):
            for j, e in enumerate(r):
                coef, missing = fit.represent(e)
                field = problem.kernels[name].field(segment, i, j) if name in problem.kernels else None
                if missing is not None:
                    if user_given:
                        raise DelaysynError(
                            f"'{to_string(missing)}' is not in the span of the user basis "
                            f"on segment {segment}",
                            field=field,
                        )
                    raise NumericalError(_unrepresentable("the kernel entry", e, fit, segment), field=field)
                fit.certify(e, coef, "the kernel entry", field)
                C[i, np.arange(kappa) * cols + j] = coef
        coeffs[name] = C
    return coeffs


def _segment(problem: Problem, segment: str, a: float, b: float) -> Segment:
    """Proposition 1 on one segment: f, phi, M (7), coefficient matrices (3)-(6), G (8)-(9), F."""
    _check_length(segment, a, b)
    mats, entries = _entries(problem, segment, a, b)
    _check_kernels_bounded(entries, segment, a, b)
    user = (problem.basis.user or {}).get(segment)
    basis = (
        _user_basis(segment, a, b, user, entries)
        if user is not None
        else _auto_basis(problem, segment, a, b, entries)
    )
    fit = _fit(basis, a, b)
    M = _derivative_matrix(basis, fit, segment, user is not None)
    coeffs = _coefficient_matrices(problem, mats, fit, segment, user is not None)
    row = {g: k for k, g in enumerate(basis.functions)}
    idx = [row[g] for g in fit.fhat]
    G = basis.quad.gram[np.ix_(idx, idx)]
    nf = len(basis.f)
    kappa = len(fit.fhat)
    F = G[kappa - nf :, kappa - nf :]
    ends = fit.grid.values[:, -2:]
    # F may be singular to working precision (a short segment, or Legendre polynomials on top of
    # smooth atoms): the LMI layer then uses an orthonormaliser T with T F T' = I of lower rank
    # (lmi/closed_loop.f_orthonormaliser), which is still a valid functional (C.1).
    # G itself may be ill-conditioned (cond 1e15-1e17 on short far segments with the paper's basis (74)):
    # the functions are independent (the residual test above), and the LMI layer uses a factor of G with
    # its numerically null directions dropped (lmi/closed_loop.gram_factor), never G^-1.
    return Segment(
        name=segment,
        a=a,
        b=b,
        f=basis.f,
        phi=basis.phi,
        M=M,
        coeffs=coeffs,
        G=0.5 * (G + G.T),
        F=0.5 * (F + F.T),
        f_a=ends[kappa - nf :, 0].copy(),
        f_b=ends[kappa - nf :, 1].copy(),
        breaks=fit.edges,
        gram_error=basis.quad.error,
        reconstruction_error=fit.worst,
        root=basis.quad.samples[idx] * np.sqrt(basis.quad.weights),
    )


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------


def decompose(problem: Problem, r1: float | None = None, r2: float | None = None) -> Decomposition:
    """Proposition 1 for the delay interval [r1, r2] (eqs (3)-(10)).

    Parameters
    ----------
    problem
        The system (1) with its kernels (2) and basis options.
    r1, r2
        The delay bounds; None takes the problem's own.

    Returns
    -------
    Decomposition
        ``near`` on [-r1, 0] if r1 > 0 (index 1 in the paper) and ``far`` on
        [-r2, -r1] if r2 > r1 (index 2), each a :class:`~delaysyn.model.Segment`.

    Raises
    ------
    DelaysynError
        Invalid delays (field ``delay``), a kernel that is not finite on its
        segment, an invalid user basis.
    NumericalError
        A segment too short for its Gram matrices to be nonsingular.
    """
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # results are checked finite
            r1, r2 = check_delay_interval(problem.r1 if r1 is None else r1, problem.r2 if r2 is None else r2)
            check_problem_breaks(problem, r1, r2)
            breaks = problem.fixed_breaks(r1)
            for key in problem.basis.user or {}:
                if key not in ("near", "far"):
                    raise DelaysynError(f"unknown segment '{key}' (expected 'near' or 'far')", field="basis")
                if key == "near" and len(breaks) > 1:
                    raise DelaysynError(
                        f"basis.near is given, but the fixed part [-r1, 0] has {len(breaks)} segments "
                        "(breakpoints); leave it out for the automatic basis on each",
                        field="basis.near",
                    )
            segs = [_segment(problem, name, a, b) for name, a, b, _ in segment_spans(breaks, r1, r2)]
    except NumericalError as err:  # a numerical failure on a segment is about the delay interval
        raise err.with_context(file=problem.file, field="delay") from None
    except DelaysynError as err:
        raise err.with_context(file=problem.file) from None
    far = segs.pop() if segs and segs[-1].name == "far" else None
    near = segs[0] if segs else None
    return Decomposition(
        r1=r1,
        r2=r2,
        n=problem.n,
        p=problem.p,
        q=problem.q,
        m=problem.m,
        near=near,
        far=far,
        inner=tuple(segs[1:]),
    )


def check_problem_breaks(problem: Problem, r1: float, r2: float) -> None:
    """The problem's fixed points lie in (0, r1] and its kernel pieces cover [-r2, 0] (for this interval)."""
    problem.check_breaks(r1, r2)


def segment_values(segment: Segment, tau: np.ndarray | float) -> np.ndarray:
    """fhat(tau) = [phi(tau); f(tau)] (10) as a (kappa, len(tau)) array."""
    t = np.atleast_1d(np.asarray(tau, dtype=float))
    return _samples(segment.phi + segment.f, t)


def reconstruct(segment: Segment, kernel_name: str, tau: np.ndarray | float) -> np.ndarray:
    """The kernel rebuilt as ``coeff @ (fhat(tau) kron I)`` (3)-(6): shape (len(tau), rows, cols)."""
    if kernel_name not in segment.coeffs:
        raise DelaysynError(f"unknown kernel '{kernel_name}' (expected one of {', '.join(KERNEL_NAMES)})")
    C = segment.coeffs[kernel_name]
    kappa = segment.kappa
    rows, cols = C.shape[0], C.shape[1] // kappa
    vals = segment_values(segment, tau)
    return np.einsum("rkc,kt->trc", C.reshape(rows, kappa, cols), vals)
