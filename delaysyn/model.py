"""Plain data types shared along the data path (see README, "Design").

``Problem`` is what the YAML loader (:mod:`delaysyn.problem`) produces;
``Segment`` and ``Decomposition`` are what Proposition 1
(:mod:`delaysyn.decomposition`) produces.  They hold numbers and parsed
expressions only; no module here does I/O or mathematics.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from delaysyn.checks import written
from delaysyn.errors import DelaysynError

if TYPE_CHECKING:  # pragma: no cover
    from delaysyn.expr import Expr

#: The four kernel names of system (1), with the paper's symbols and the
#: (rows, cols) sizes they must have in terms of (n, p, q, m).
KERNEL_NAMES = ("A2", "B2", "C2", "B5")

ExprMatrix = tuple[tuple["Expr", ...], ...]


@dataclass(frozen=True)
class Kernel:
    """One distributed-delay kernel of (1), e.g. tilde-A2(tau).

    ``near`` holds the formula matrix on [-r1, 0] and ``far`` the one on
    [-r2, -r1].  When the user gave a single matrix, both are the same object
    and ``split`` is False.  ``name`` is the YAML key (``A2``, ``B2``, ``C2``, ``B5``).
    """

    name: str
    near: ExprMatrix
    far: ExprMatrix
    split: bool
    #: Piece by piece: ``((lo, hi, matrix), ...)`` from tau = 0 outwards, contiguous, the first
    #: ending at 0; empty for the one-matrix and the near/far forms.
    pieces: tuple[tuple[float, float, ExprMatrix], ...] = ()

    def field(self, segment: str, i: int, j: int, where: tuple[float, float] | None = None) -> str:
        """The YAML field path of entry (i, j) of this kernel on ``segment`` (on [a, b] = ``where``)."""
        if self.pieces:
            k = self.piece_index(*where) if where is not None else 0
            return f"system.{self.name}.pieces[{k}].value[{i}][{j}]"
        if self.split:
            return f"system.{self.name}.{segment}[{i}][{j}]"
        return f"system.{self.name}[{i}][{j}]"

    def piece_index(self, a: float, b: float) -> int:
        """The index of the piece that holds the segment [a, b] (which lies between two piece ends)."""
        mid = 0.5 * (a + b)
        for k, (lo, hi, _) in enumerate(self.pieces):
            if lo <= mid <= hi:
                return k
        return len(self.pieces) - 1

    def on(self, a: float, b: float, variable: bool) -> ExprMatrix:
        """The formula matrix on the segment [a, b]; ``variable`` for the segment [-r2, -r1]."""
        if self.pieces:
            return self.pieces[self.piece_index(a, b)][2]
        return self.far if variable else self.near

    def piece_ends(self) -> tuple[float, ...]:
        """The interior piece ends as delays ``-tau`` (positive), ascending."""
        return tuple(-lo for lo, _, _ in self.pieces[:-1])


@dataclass(frozen=True)
class PointDelay:
    """One point-delay term of the model: at a fixed delay ``h`` (``at``) or at r(t) (``at`` None).

    ``A x(t - h) + B u(t - h)`` is added to x'(t) and ``C x(t - h) + D u(t - h)`` to z(t);
    with state feedback, ``u(t - h) = K x(t - h)``.

    Attributes
    ----------
    at : float or None
        ``h`` with ``0 < h <= r1``, or None for ``r(t)``.
    A, B, C, D : the n x n, n x p, m x n and m x p matrices.
    index : the entry's position in ``system.point_delays`` (for messages).
    """

    at: float | None
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    index: int = 0

    @property
    def label(self) -> str:
        """``r(t)`` or the delay as written, e.g. ``0.5``."""
        return "r(t)" if self.at is None else written(self.at)


@dataclass(frozen=True)
class Supply:
    """The quadratic supply rate (32).

    ``kind`` is ``"l2_gain"``, ``"passivity"`` or ``"general"``.  For
    ``l2_gain``, ``gamma`` is None to minimise it, or a fixed level to check.
    For ``passivity`` and ``general`` the matrices J1 (m x m, negative
    definite), Jt (the paper's tilde-J, m x m), J2 (m x q) and J3 (q x q) are
    given (passivity: J1 = -epsilon I, Jt = 0, J2 = I, J3 = 0).
    """

    kind: str
    gamma: float | None = None
    J1: np.ndarray | None = None
    Jt: np.ndarray | None = None
    J2: np.ndarray | None = None
    J3: np.ndarray | None = None


@dataclass(frozen=True)
class BasisOptions:
    """The ``basis:`` section: user-given f and phi per segment, or enrichment."""

    user: dict[str, dict[str, tuple[Expr, ...]]] | None = (
        None  # {"near": {"f": (...), "phi": (...)}, "far": ...}
    )
    extra_f: tuple[Expr, ...] = ()
    degree: int = 0


@dataclass(frozen=True)
class Problem:
    """A validated problem: system (1), delay bounds, supply rate, gain.

    Made by :func:`delaysyn.load_problem` (a YAML file) or :meth:`from_matrices` (Python).

    Attributes
    ----------
    name
        The problem's name (results and file names).
    r1, r2
        The delay bounds, ``0 <= r1 <= r2``.
    n, p, q, m
        The sizes of the state x, the input u, the disturbance w and the output z.
    A1, B1, C1, B4, D1, D2
        The constant matrices of system (1).
    kernels
        ``A2, B2, C2, B5`` (and their split ``near``/``far`` forms), as kernels in ``tau``.
    supply
        The supply rate (32) (:class:`Supply`).
    K, K_given
        The gain (p x n; zeros when the problem gives none) and whether it was given.
    basis, synthesis, sweep
        The ``basis:``, ``synthesis:`` and ``sweep:`` sections.
    file
        The file it was read from (``<name>`` for :meth:`from_matrices`).
    """

    name: str
    r1: float
    r2: float
    n: int
    p: int
    q: int
    m: int
    A1: np.ndarray  # n x n
    B1: np.ndarray  # n x p
    C1: np.ndarray  # m x n
    B4: np.ndarray  # m x p
    D1: np.ndarray  # n x q
    D2: np.ndarray  # m x q
    kernels: dict[str, Kernel]  # every name in KERNEL_NAMES is present (zero kernels as Const(0))
    supply: Supply
    K: np.ndarray  # p x n (zeros when absent)
    K_given: bool = False
    basis: BasisOptions = field(default_factory=BasisOptions)
    synthesis: dict[str, Any] = field(default_factory=dict)
    sweep: dict[str, Any] = field(default_factory=dict)
    file: str | None = None
    point_delays: tuple[PointDelay, ...] = ()
    breakpoints: tuple[float, ...] = ()  # delay.breakpoints as given (fixed points in (0, r1])

    def fixed_breaks(self, r1: float | None = None) -> tuple[float, ...]:
        """The breakpoints ``0 < h_1 < ... < h_k = r1`` of the fixed segments for the lower bound r1.

        The union of ``delay.breakpoints``, the fixed point delays and the kernels' piece ends,
        with r1 last; empty when r1 = 0.  Points above r1 are left out: :func:`check_breaks`
        says whether they are allowed.
        """
        return fixed_breaks(self.all_breaks(), self.r1 if r1 is None else float(r1))

    def all_breaks(self) -> tuple[float, ...]:
        """Every fixed point the problem names (breakpoints, point delays, piece ends), ascending."""
        pts = set(self.breakpoints)
        pts.update(pd.at for pd in self.point_delays if pd.at is not None)
        for kernel in self.kernels.values():
            pts.update(kernel.piece_ends())
        return tuple(sorted(pts))

    def check_breaks(self, r1: float, r2: float) -> None:
        """Raise unless the fixed points lie in (0, r1], the pieces cover [-r2, 0] and no two fixed
        points are so close that the segment between them is too short (the field is named)."""
        from delaysyn.problem import check_breaks, check_gaps

        check_breaks(self.breakpoints, self.point_delays, self.kernels, r1, r2)
        check_gaps(self, r1)

    @property
    def has_points(self) -> bool:
        """Whether the model goes beyond (1): point delays, breakpoints or kernel pieces."""
        return bool(self.point_delays or self.all_breaks())

    @property
    def has_variable_point(self) -> bool:
        """Whether x(t - r(t)) or u(t - r(t)) enters x' or z."""
        return any(pd.at is None for pd in self.point_delays)

    @classmethod
    def from_matrices(
        cls,
        name: str = "problem",
        *,
        r1: float,
        r2: float,
        supply: str | Mapping[str, Any] = "l2_gain",
        K: Any = None,
        breakpoints: Any = None,
        **matrices: Any,
    ) -> Problem:
        """A problem from matrices given in Python, validated as a problem file is.

        Parameters
        ----------
        name
            The problem's name (used in results and file names).
        r1, r2
            The delay bounds, ``0 <= r1 <= r2``, ``r2 > 0``.
        supply
            ``"l2_gain"`` (the default: gamma minimised), ``"passivity"``, or a mapping as the
            ``supply:`` section of a problem file (32), e.g. ``{"type": "l2_gain", "gamma": 2}``.
        K
            An optional state-feedback gain (p x n).
        breakpoints
            Optional fixed points h in (0, r1] at which the kernels may jump (``delay.breakpoints``).
        **matrices
            ``A1`` (required) and any of ``A2, B1, B2, C1, C2, B4, B5, D1, D2`` of system (1):
            numpy arrays, nested lists, numbers, and for the kernels ``A2, B2, C2, B5`` formula
            strings in ``tau`` (e.g. ``A2=[["0.5*exp(tau)", 0], [0, -1]]``) or
            ``{"near": ..., "far": ...}`` for a kernel split at ``-r1`` or ``{"pieces": [...]}``;
            ``point_delays``: a list of ``{"at": h or "r", "A": ..., "B": ..., "C": ..., "D": ...}``
            (x(t - h), u(t - h) in x' and in z; ``"r"`` for r(t)).

        Returns
        -------
        Problem
            Its ``file`` is ``<name>``.

        Raises
        ------
        DelaysynError
            A missing or malformed matrix, a size mismatch, a non-finite entry or a bad delay
            (the message names the field, e.g. ``system.A1``).

        See Also
        --------
        delaysyn.load_problem : the same from a YAML file (docs/problem-format.md).

        Examples
        --------
        >>> import numpy as np, delaysyn
        >>> pb = delaysyn.Problem.from_matrices("p", A1=np.array([[-2.0]]), A2=[["0.5*exp(tau)"]],
        ...                                     D1=[[1]], C1=[[1]], r1=0.2, r2=0.6)
        >>> pb.n, pb.r2
        (1, 0.6)
        """
        from delaysyn.problem import problem_from_matrices

        return problem_from_matrices(
            name, r1=r1, r2=r2, supply=supply, K=K, breakpoints=breakpoints, **matrices
        )


@dataclass(frozen=True)
class Segment:
    """Proposition 1 on one segment: ``near`` = [-r1, 0] (index 1), ``far`` = [-r2, -r1] (index 2).

    Attributes
    ----------
    name : "near" or "far"
    a, b : the segment [a, b] (near: [-r1, 0]; far: [-r2, -r1])
    f : the d differentiable basis functions f_i(tau), as expressions
    phi : the delta functions phi_i(tau)
    M : (d, kappa) array with f'(tau) = M fhat(tau), fhat = [phi; f]  (7), (10)
    coeffs : {"A2": (n, kappa*n), "B2": (n, kappa*p), "C2": (m, kappa*n), "B5": (m, kappa*p)};
        on ``far`` these are the paper's A3, B3, C3, B6.  Kernel = coeff @ (fhat(tau) kron I)  (3)-(6)
    G : (kappa, kappa) Gram matrix of fhat on [a, b]  (8)-(9)
    F : (d, d) Gram matrix of f on [a, b]  (Theorem 1)
    f_a, f_b : f(a) and f(b), the values at the segment ends
    breaks : the panel edges on which every kernel entry and basis function is proven bounded
        and resolved (delaysyn.resolution); every quadrature on the segment uses them
    gram_error : the estimated error of G and F (the last change of the unit-diagonal Gram
        matrix when every panel was halved)
    reconstruction_error : a rigorous bound of the worst relative error of (3)-(7): the L2 norm
        of kernel - coeff @ (fhat kron I) over sup |kernel| sqrt(b - a) (0 when exact)
    root : (kappa, N) fhat at the N nodes of the Gram quadrature times the square roots of its
        weights, so that ``G = root @ root.T`` (to rounding); the factors of the LMI layer are
        taken from its SVD, which is accurate where G's eigen-decomposition is not
        (docs/derivation.md, "Gram factors"); None for a segment built by hand
    """

    name: str
    a: float
    b: float
    f: tuple[Expr, ...]
    phi: tuple[Expr, ...]
    M: np.ndarray
    coeffs: dict[str, np.ndarray]
    G: np.ndarray
    F: np.ndarray
    f_a: np.ndarray
    f_b: np.ndarray
    breaks: np.ndarray | None = None
    gram_error: float = 0.0
    reconstruction_error: float = 0.0
    root: np.ndarray | None = None

    @property
    def d(self) -> int:
        return len(self.f)

    @property
    def delta(self) -> int:
        return len(self.phi)

    @property
    def kappa(self) -> int:
        return self.d + self.delta


@dataclass(frozen=True)
class Decomposition:
    """Proposition 1 for an interval [r1, r2]: the segments that exist for the delay case.

    The fixed segments ``[-h_1, 0], [-h_2, -h_1], ..., [-r1, -h_(k-1)]`` from tau = 0 outwards are
    ``near`` (the first; None when r1 = 0) and ``inner`` (the others; empty for the paper's model,
    whose one fixed segment is ``near`` = [-r1, 0]); ``far`` is the variable segment [-r2, -r1] in
    which r(t) moves (None when r1 = r2).
    """

    r1: float
    r2: float
    n: int
    p: int
    q: int
    m: int
    near: Segment | None
    far: Segment | None
    inner: tuple[Segment, ...] = ()  # the fixed segments after the first, when there are several

    @property
    def fixed(self) -> tuple[Segment, ...]:
        """The fixed segments from tau = 0 outwards (``near`` first)."""
        return ((self.near,) if self.near is not None else ()) + self.inner

    @property
    def segments(self) -> tuple[Segment, ...]:
        """Every segment, from tau = 0 outwards: the fixed ones, then the variable one."""
        return self.fixed + ((self.far,) if self.far is not None else ())

    @property
    def breaks(self) -> tuple[float, ...]:
        """The breakpoints ``h_1 < ... < h_k = r1`` (the left ends of the fixed segments, as delays)."""
        return tuple(-seg.a for seg in self.fixed)


def fixed_breaks(points: Any, r1: float) -> tuple[float, ...]:
    """``h_1 < ... < h_k = r1``: the points in (0, r1) and r1 itself (empty when r1 = 0)."""
    if r1 <= 0:
        return ()
    return (*sorted({float(h) for h in points if 0 < h < r1}), float(r1))


def segment_spans(breaks: tuple[float, ...], r1: float, r2: float) -> list[tuple[str, float, float, bool]]:
    """``(name, a, b, variable)`` of every segment, from tau = 0 outwards.

    The fixed segments ``[-h_j, -h_(j-1)]`` are named ``near`` when there is one (the paper's
    [-r1, 0]) and ``fixed1``, ``fixed2``, ... when there are several; the variable segment
    [-r2, -r1] is ``far``.
    """
    out = []
    lo = 0.0
    for j, h in enumerate(breaks):
        name = "near" if len(breaks) == 1 else f"fixed{j + 1}"
        out.append((name, -h, lo, False))
        lo = -h
    if r2 > r1:
        out.append(("far", -r2, -r1, True))
    return out


def check_gain(problem: Problem, K: Any) -> np.ndarray:
    """The gain K as a finite (p x n) array; None means the problem's own ``controller.K``.

    A 0 x n gain (no input) may arrive as ``[]`` from JSON; it is accepted as such.
    """
    if K is None:
        return np.asarray(problem.K, dtype=float)
    K = np.atleast_2d(np.asarray(K, dtype=float))
    if K.size == 0 and problem.p == 0:
        K = np.zeros((0, problem.n))
    if K.shape != (problem.p, problem.n):
        raise DelaysynError(
            f"has shape {K.shape[0]} x {K.shape[1]}, expected {problem.p} x {problem.n} (p x n)",
            file=problem.file,
            field="controller.K",
        )
    if not np.all(np.isfinite(K)):
        raise DelaysynError("has entries that are not finite", file=problem.file, field="controller.K")
    return K


def check_delay_interval(
    r1: Any, r2: Any, *, field: str = "delay", keys: bool = False
) -> tuple[float, float]:
    """``(r1, r2)`` as floats if ``0 <= r1 <= r2`` and ``r2 > 0``, else a :class:`DelaysynError`.

    The one check of a delay interval: the problem file, Proposition 1, ``verify``.

    Parameters
    ----------
    r1, r2
        The bounds (numbers, or anything ``float`` accepts).
    field
        The field of the error: the section (``delay``) or the option that gave the interval.
    keys
        The bounds are keys of a problem file's section: an error on one bound names
        ``<field>.r1`` or ``<field>.r2`` (``delay.r1: must be >= 0, got -0.1``); otherwise the
        message names the bound (``delay: r1 must be >= 0 (got r1 = -0.1)``).

    Returns
    -------
    tuple of float
        ``(r1, r2)``.
    """
    try:
        r1, r2 = float(r1), float(r2)
    except (TypeError, ValueError):
        raise DelaysynError("r1 and r2 must be numbers", field=field) from None
    if not (math.isfinite(r1) and math.isfinite(r2)):
        if keys:
            bad = "r1" if not math.isfinite(r1) else "r2"
            value = r1 if bad == "r1" else r2
            raise DelaysynError(f"expected a finite number, got {value}", field=f"{field}.{bad}")
        raise DelaysynError(f"r1 and r2 must be finite (got r1 = {r1:g}, r2 = {r2:g})", field=field)
    if r1 < 0:
        raise _bound_error("r1", ">= 0", r1, field, keys)
    if r2 <= 0:
        raise _bound_error("r2", "> 0", r2, field, keys)
    if r1 > r2:
        if keys:
            raise DelaysynError(f"r1 = {written(r1)} is larger than r2 = {written(r2)}", field=field)
        raise DelaysynError(f"r1 must not exceed r2 (got r1 = {r1:g}, r2 = {r2:g})", field=field)
    return r1, r2


def _bound_error(name: str, rule: str, value: float, field: str, keys: bool) -> DelaysynError:
    """``<field>.r1: must be >= 0, got -0.1`` (a file key) or ``<field>: r1 must be >= 0 (got r1 = -0.1)``."""
    if keys:
        return DelaysynError(f"must be {rule}, got {written(value)}", field=f"{field}.{name}")
    return DelaysynError(f"{name} must be {rule} (got {name} = {value:g})", field=field)
