"""The closed loop of a certificate in ball arithmetic: the layout of chi, and the rows of x', z, eta, F_hat.

Rebuilt from docs/derivation.md ("Notation" .. "Segments and point delays"), in *full*
coordinates of

    chi = [x(t-r1); x(t-r2); x(t); x(t-h_1) .. x(t-h_(k-1)); x(t-r(t)); xi_1 .. xi_k; xi2; xi3; w]

(x(t-r(t)) only with a point delay at r(t); ``xi_j = int (g_j kron I_n) x`` over fixed segment j,
``xi2``, ``xi3`` the variable segment split at r(t)), followed by the merge ``chi_full = T chi``:
with r1 = 0, x(t-r1) is x(t); with r1 = r2, x(t-r2) and x(t-r(t)) are x(t-r1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from flint import arb_mat

from delaysyn.errors import DelaysynError
from delaysyn.model import Problem
from delaysyn.proof import balls as B
from delaysyn.proof.certificate_file import Certificate, CertSegment


def xi_slot(j: int, k: int) -> str:
    """The integral slot of fixed segment ``j`` (1-based) of ``k``."""
    return "xi1" if k == 1 else f"xi1_{j}"


def x_slot(j: int, k: int) -> str:
    """The slot of ``x(t - h_j)`` (``h_0 = 0``, ``h_k = r1``)."""
    return "x0" if j == 0 else ("x1" if j == k else f"xh{j}")


@dataclass(frozen=True)
class Chi:
    """The slots of chi in full coordinates: ``{name: (offset, size)}`` in order, and the merge."""

    n: int
    q: int
    fixed: tuple[int, ...]  # s_j of each fixed segment
    far: int | None  # s of the variable segment (None: r1 = r2)
    xr: bool

    @property
    def k(self) -> int:
        return len(self.fixed)

    @property
    def slots(self) -> dict[str, tuple[int, int]]:
        n, k = self.n, self.k
        sizes = [("x1", n), ("x2", n), ("x0", n)] + [(x_slot(j, k), n) for j in range(1, k)]
        if self.xr:
            sizes.append(("xr", n))
        sizes += [(xi_slot(j + 1, k), s * n) for j, s in enumerate(self.fixed)]
        s2 = 0 if self.far is None else self.far * n
        sizes += [("xi2", s2), ("xi3", s2), ("w", self.q)]
        out, pos = {}, 0
        for name, size in sizes:
            out[name] = (pos, size)
            pos += size
        return out

    @property
    def size(self) -> int:
        return sum(size for _, size in self.slots.values())

    def dim(self, name: str) -> int:
        return self.slots.get(name, (0, 0))[1]

    def E(self, name: str) -> arb_mat:
        """The selection ``E`` with ``E chi = slot name``."""
        off, size = self.slots.get(name, (0, 0))
        out = arb_mat(size, self.size)
        for i in range(size):
            out[i, off + i] = 1
        return out

    def zeta(self, names: tuple[str, ...], s: int) -> arb_mat:
        """``[zeta_a; zeta_b; ...] = Z chi``, ``zeta = int (I_n kron g) x`` of ``xi = int (g kron I_n) x``.

        Entry ``i s + j`` of zeta (x_i g_j) is entry ``j n + i`` of xi.
        """
        n = self.n
        out = arb_mat(len(names) * n * s, self.size)
        for b, name in enumerate(names):
            off = self.slots[name][0]
            for i in range(n):
                for j in range(s):
                    out[b * n * s + i * s + j, off + j * n + i] = 1
        return out

    @property
    def merged(self) -> dict[str, str]:
        if not self.fixed:
            return {"x1": "x0"}  # r1 = 0: x(t - r1) is x(t)
        if self.far is None:
            return {"x2": "x1", "xr": "x1"} if self.xr else {"x2": "x1"}  # r1 = r2
        return {}

    @property
    def case(self) -> str:
        return "r1=0" if not self.fixed else ("r1=r2" if self.far is None else "general")

    def merge(self) -> arb_mat:
        """``T`` with ``chi_full = T chi_reduced``: a merged slot gets the columns of the slot it is."""
        slots, merged = self.slots, self.merged
        kept = [s for s, (_, size) in slots.items() if s not in merged and size > 0]
        width = sum(slots[s][1] for s in kept)
        out, col = arb_mat(self.size, width), 0
        for s in kept:
            size = slots[s][1]
            targets = [s] + [m for m, to in merged.items() if to == s and m in slots]
            for t in targets:
                off = slots[t][0]
                for i in range(size):
                    out[off + i, col + i] = 1
            col += size
        return out


@dataclass(frozen=True)
class SegmentBalls:
    """One segment's data as balls: S, T, M, f(a), f(b) (columns), the coefficient matrices, [a, b]."""

    cert: CertSegment
    S: arb_mat
    T: arb_mat
    M: arb_mat
    f_a: arb_mat
    f_b: arb_mat
    coeffs: dict[str, arb_mat]
    #: the enclosed L2 projections onto g = S^+ fhat that replace E S, M S and coeff (S kron I)
    #: (``delaysyn.proof.data.Projection``; None: the certificate's products)
    projection: Any = None

    @property
    def s(self) -> int:
        return self.S.ncols()

    def ES(self) -> arb_mat:
        """The coefficients of f on g: ``E S``, or the enclosed projection of f onto g."""
        return self.S_f() if self.projection is None else self.projection.f

    def MS(self) -> arb_mat:
        """The coefficients of f' on g: ``M S``, or the enclosed projection of f' onto g."""
        return self.M * self.S if self.projection is None else self.projection.df

    def kernel(self, name: str, width: int) -> arb_mat:
        """The kernel's block on xi: ``coeff (S kron I_width)``, or the enclosed projection onto g."""
        if self.projection is not None:
            return self.projection.kernels[name]
        return self.coeffs[name] * B.kron_eye(self.S, width)

    @property
    def r(self) -> int:
        return self.T.nrows()

    def S_f(self) -> arb_mat:
        """``E S``: the rows of S that belong to f (``fhat = [phi; f]``)."""
        S, delta = self.S, self.cert.delta
        out = arb_mat(self.cert.d, self.s)
        for i in range(self.cert.d):
            for j in range(self.s):
                out[i, j] = S[delta + i, j]
        return out


def weight_at(seq: Any, i: int) -> Any:
    """Entry ``i`` of a per-segment list or dict of weights (None when not given)."""
    if seq is None:
        return None
    if isinstance(seq, dict):
        return seq.get(i)
    return seq[i] if i < len(seq) else None


def segment_balls(cert: Certificate, i: int, weights: Any = None) -> SegmentBalls:
    """Segment ``i``'s data; ``f(a)``, ``f(b)`` from ``weights`` (``.f_a[i]``, ``.f_b[i]``) when given."""
    seg = cert.segments[i]
    ends = {}
    for end in ("f_a", "f_b"):
        given = weight_at(weight_field(weights, end), i)
        ends[end] = B.column(getattr(seg, end) if given is None else given)
        if ends[end].nrows() != seg.d:
            raise DelaysynError(f"weights {end}[{i}] has {ends[end].nrows()} entries, expected {seg.d}")
    coeffs = {name: B.mat(v) for name, v in seg.coeffs.items()}
    projection = weight_at(weight_field(weights, "projection"), i)
    return SegmentBalls(
        seg, B.mat(seg.S), B.mat(seg.T), B.mat(seg.M), ends["f_a"], ends["f_b"], coeffs, projection
    )


def weight_field(weights: Any, name: str) -> Any:
    """``weights.name`` or ``weights[name]`` (None when not given)."""
    if weights is None:
        return None
    if isinstance(weights, dict):
        return weights.get(name)
    return getattr(weights, name, None)


@dataclass(frozen=True)
class Loop:
    """The closed loop in chi: the layout, the segments, the breakpoints and the rows as balls.

    ``H_eta`` gives eta = [x(t); int (T_j f_j kron I) x ...; int (T_v f_v kron I) x] (C.2),
    ``F_hat`` the derivative of eta's integral part (C.4)-(C.5); ``x_dot``, ``z`` the rows of x'(t)
    and z(t) at the certificate's gain.
    """

    chi: Chi
    fixed: tuple[SegmentBalls, ...]
    far: SegmentBalls | None
    H_eta: arb_mat
    F_hat: arb_mat
    x_dot: arb_mat
    z: arb_mat

    @property
    def rho(self) -> int:
        return self.F_hat.nrows()


def disturbance_size(problem: Problem) -> int:
    """The size of w in chi: none for an L2 gain without output (its gain is 0, only stability counts)."""
    q, m = problem.q, problem.m
    return q if (q and m) or problem.supply.kind != "l2_gain" else 0


def point_slot(problem: Problem, at: float | None, breaks: tuple[float, ...]) -> str:
    """The slot of x(t - h) for a point delay at ``h`` (None: r(t)): the breakpoint h_j = h.

    Raises
    ------
    DelaysynError
        When h is not the end of a fixed segment of the certificate (a certificate of another
        problem or interval).
    """
    if at is None:
        return "xr"
    if at not in breaks:
        raise DelaysynError(
            f"the point delay at {at!r} is not the end of a fixed segment of the certificate "
            f"(segments end at {', '.join(repr(-h) for h in breaks) or 'none'})",
            file=problem.file, field="system.point_delays",
        )  # fmt: skip
    return x_slot(breaks.index(at) + 1, len(breaks))


def _row(problem: Problem, loop: dict[str, Any], K: arb_mat, which: str) -> arb_mat:
    """The row block of x'(t) (``which = "x"``) or z(t) (``"z"``) in chi, (17)-(23) with u = K x."""
    chi, n = loop["chi"], problem.n
    if which == "x":
        X1, U1, W, kx, ku, px, pu = problem.A1, problem.B1, problem.D1, "A2", "B2", "A", "B"
    else:
        X1, U1, W, kx, ku, px, pu = problem.C1, problem.B4, problem.D2, "C2", "B5", "C", "D"
    rows = X1.shape[0]
    out = arb_mat(rows, chi.size)

    def add(slot: str, blk: arb_mat) -> None:
        nonlocal out
        E = chi.E(slot)
        out = out + blk * E

    add("x0", B.mat(X1) + B.mat(U1) * K)
    segs = [(xi_slot(j + 1, chi.k), sb) for j, sb in enumerate(loop["fixed"])]
    if loop["far"] is not None:
        segs.append(("xi2", loop["far"]))
    for slot, sb in segs:
        # the kernel (coeff (fhat kron I)) on x and on u = K x: coeff_x (S kron I_n) + coeff_u (S kron K)
        # (S kron K) = (S kron I_p)(I_s kron K)
        add(slot, sb.kernel(kx, n) + sb.kernel(ku, problem.p) * B.kron(B.eye(sb.s), K))
    for pd in problem.point_delays:
        add(point_slot(problem, pd.at, loop["breaks"]), B.mat(getattr(pd, px)) + B.mat(getattr(pd, pu)) * K)
    if chi.dim("w"):
        add("w", B.mat(W))
    return out


def build_loop(problem: Problem, cert: Certificate, weights: Any = None) -> Loop:
    """The closed loop of ``problem`` with the certificate's segments and gain, in balls."""
    n = problem.n
    fixed = tuple(segment_balls(cert, i, weights) for i in range(len(cert.fixed)))
    far = segment_balls(cert, len(fixed), weights) if cert.variable is not None else None
    chi = Chi(n, disturbance_size(problem), tuple(sb.s for sb in fixed), far.s if far else None,
              problem.has_variable_point)  # fmt: skip
    k = chi.k
    rows_I, rows_F = [], []
    for j, sb in enumerate(fixed, start=1):
        E_xi = chi.E(xi_slot(j, k))
        TES, TMS = sb.T * sb.ES(), sb.T * sb.MS()
        rows_I.append(B.kron_eye(TES, n) * E_xi)  # int (T f kron I) x = (T E S kron I) xi (C.7)
        # (C.4): T f(-h_(j-1)) x(t - h_(j-1)) - T f(-h_j) x(t - h_j) - (T M S kron I) xi_j
        rows_F.append(B.kron_eye(sb.T * sb.f_b, n) * chi.E(x_slot(j - 1, k))
                      - B.kron_eye(sb.T * sb.f_a, n) * chi.E(x_slot(j, k))
                      - B.kron_eye(TMS, n) * E_xi)  # fmt: skip
    if far is not None:
        both = chi.E("xi2") + chi.E("xi3")
        rows_I.append(B.kron_eye(far.T * far.ES(), n) * both)
        # (C.5): T f(-r1) x(t - r1) - T f(-r2) x(t - r2) - (T M S kron I)(xi2 + xi3)
        rows_F.append(B.kron_eye(far.T * far.f_b, n) * chi.E("x1")
                      - B.kron_eye(far.T * far.f_a, n) * chi.E("x2")
                      - B.kron_eye(far.T * far.MS(), n) * both)  # fmt: skip
    H_eta = B.vstack([chi.E("x0"), *rows_I])
    F_hat = B.vstack(rows_F) if rows_F else arb_mat(0, chi.size)
    breaks = tuple(-sb.cert.a for sb in fixed)
    K = B.mat(cert.K)
    parts = {"chi": chi, "fixed": fixed, "far": far, "breaks": breaks}
    return Loop(chi, fixed, far, H_eta, F_hat, _row(problem, parts, K, "x"), _row(problem, parts, K, "z"))


def check_sizes(problem: Problem, cert: Certificate) -> None:
    """The certificate's gain and segment arrays have the problem's sizes (one-line error otherwise)."""
    n, p, m = problem.n, problem.p, problem.m
    if cert.K.shape != (p, n) and not (cert.K.size == 0 and p == 0):
        what = f"has shape {cert.K.shape}, expected {p} x {n} (p x n)"
        raise DelaysynError(what, file=cert.file, field="K")
    for i, seg in enumerate(cert.segments):
        kappa = seg.kappa
        want = {"A2": (n, kappa * n), "B2": (n, kappa * p), "C2": (m, kappa * n), "B5": (m, kappa * p)}
        for name, shp in want.items():
            got = seg.coeffs[name].shape
            if got != shp and not (np.prod(got) == 0 and np.prod(shp) == 0):
                raise DelaysynError(f"has shape {got}, expected {shp[0]} x {shp[1]}", file=cert.file,
                                    field=f"seg{i}_{name}")  # fmt: skip
