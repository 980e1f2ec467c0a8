"""PNG figures (matplotlib, the optional extra ``delaysyn[plot]``).

* :func:`plot_trajectory`: a simulation like the paper's Figures 1-3 (x(t), u(t) = K x(t), z(t)),
  with r(t) and w(t) underneath;
* :func:`plot_verify`: spectral abscissa and H-infinity norm over the constant delays of a
  :class:`~delaysyn.verification.VerifyReport`, with the certified gamma drawn in;
* :func:`plot_sweep_gamma`: min gamma over delay intervals (Table 2 as a curve), one line per
  interval width ``r2 - r1``;
* :func:`plot_sweep_map`: certified / not certified over the ``(r1, r2)`` plane;
* :func:`plot_sweep`: both side by side, the gamma curves one per r1 on a grid (or one per
  width), the figure of ``delaysyn sweep --plot``.

The sweep plots take rows shaped like :meth:`delaysyn.results.AnalysisResult.csv_row`
(keys ``r1``, ``r2``, ``status``, ``gamma``).  matplotlib is imported inside each
function (no pyplot, no global state); without it a :class:`DelaysynError` says how to install it.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from delaysyn.errors import DelaysynError

INSTALL_HINT = "plotting needs matplotlib: pip install 'delaysyn[plot]'"


def _figure(rows: int, cols: int = 1, *, height: float = 2.6, width: float = 7.5) -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise DelaysynError(INSTALL_HINT, field="--plot") from None
    fig = Figure(figsize=(width, height * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes[:, 0] if cols == 1 else axes


def _save(fig: Any, path: str | os.PathLike) -> None:
    try:
        fig.savefig(path, dpi=120)
    except (OSError, ValueError) as err:
        raise DelaysynError(f"cannot write the figure ({err})", field="--plot") from None


def plot_trajectory(sim: Any, path: str | os.PathLike) -> None:
    """x(t), u(t), z(t) (the paper's Figures 1-3), then w(t) and r(t), of a simulation result."""
    panels = [
        ("x", sim.x, "state x(t)"),
        ("u", sim.u, "control u(t) = K x(t)"),
        ("z", sim.z, "output z(t)"),
        ("w", sim.w, "disturbance w(t)"),
    ]
    panels = [p for p in panels if p[1].shape[1] > 0]
    fig, axes = _figure(len(panels) + 1, height=2.2)
    for ax, (name, data, title) in zip(axes, panels, strict=False):
        for j in range(data.shape[1]):
            ax.plot(sim.t, data[:, j], lw=1, label=f"{name}{j + 1}")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    ax = axes[-1]
    ax.plot(sim.t, sim.r, lw=0.6, color="k")
    ax.set_title("delay r(t)")
    ax.grid(alpha=0.3)
    ax.set_xlabel("t")
    fig.suptitle(f"{sim.problem}: closed loop with u = K x")
    _save(fig, path)


def plot_verify(report: Any, path: str | os.PathLike) -> None:
    """Spectral abscissa and H-inf over r of a :class:`~delaysyn.verification.VerifyReport`, gamma in."""
    r = np.array([p.r for p in report.points])
    alpha = np.array([p.spectrum.abscissa for p in report.points])
    hinf = np.array([p.hinf.value if p.hinf.stable else np.nan for p in report.points])
    fig, axes = _figure(2)
    ax = axes[0]
    ax.plot(r, alpha, "o-", ms=3, label="spectral abscissa")
    ax.axhline(0, color="k", lw=0.8)
    iv = report.interval
    if iv is not None:
        for b, found in ((iv.lower, iv.lower_found), (iv.upper, iv.upper_found)):
            if b is not None and found:
                ax.axvline(b, color="tab:red", ls=":", lw=1)
                ax.annotate(
                    f"r = {b:.5g}", (b, 0), textcoords="offset points", xytext=(3, -12), fontsize="small"
                )
    for a in axes:
        a.axvspan(report.r1, report.r2, color="tab:blue", alpha=0.08)
    ax.set_ylabel("max Re s")
    ax.set_title("rightmost characteristic root (constant delay)")
    ax.grid(alpha=0.3)
    ax = axes[1]
    ax.plot(r, hinf, "o-", ms=3, label="||G_r||_inf")
    gamma = report.check.get("gamma")
    if gamma is not None and math.isfinite(gamma):
        ax.axhline(gamma, color="tab:green", ls="--", label=f"certified gamma = {gamma:.5g}")
    ax.set_xlabel("constant delay r")
    ax.set_ylabel("H-inf norm")
    ax.set_title(f"H-inf norm; check: {report.check['verdict']}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    fig.suptitle(f"{report.problem}: verify on [{report.r1:g}, {report.r2:g}]")
    _save(fig, path)


def require_matplotlib() -> None:
    """Raise the one-line :class:`DelaysynError` of :data:`INSTALL_HINT` when matplotlib is missing."""
    try:
        import matplotlib.figure  # noqa: F401
    except ImportError:
        raise DelaysynError(INSTALL_HINT, field="--plot") from None


def _rows(rows: Iterable[Mapping[str, Any]]) -> list[tuple[float, float, str, float | None]]:
    out = []
    for row in rows:
        g = row.get("gamma")
        g = None if g in (None, "") else float(g)
        out.append((float(row["r1"]), float(row["r2"]), str(row.get("status", "")), g))
    if not out:
        raise DelaysynError("no rows to plot", field="--plot")
    return out


def sweep_groups(
    rows: Iterable[Mapping[str, Any]],
) -> tuple[str, dict[float, list[tuple[float, float]]]]:
    """The curves of a gamma plot: ``(label, {value: [(r2, gamma), ...]})``.

    One curve per r1 when some r1 has several r2 (a grid, a search), else one per width
    ``r2 - r1`` (Table 2).  Only certified rows with a gamma are drawn; points sorted by r2.
    """
    data = _rows(rows)
    r1_counts = Counter(a for a, _, _, _ in data)
    by_r1 = any(c > 1 for c in r1_counts.values())
    label = "r1" if by_r1 else "r2 - r1"
    groups: dict[float, list[tuple[float, float]]] = {}
    for a, b, s, g in data:
        if s == "certified" and g is not None:
            groups.setdefault(round(a if by_r1 else b - a, 9), []).append((b, g))
    return label, {k: sorted(v) for k, v in sorted(groups.items())}


def _gamma_panel(ax: Any, rows: list[Mapping[str, Any]]) -> None:
    """Certified min gamma against r2, one curve per group of :func:`sweep_groups`."""
    label, groups = sweep_groups(rows)
    for value, pts in groups.items():
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=3, label=f"{label} = {value:g}")
    if groups:
        ax.set_yscale("log")
        ax.legend(fontsize="small")
    ax.set_xlabel("r2")
    ax.set_ylabel("certified min gamma")
    ax.grid(alpha=0.3, which="both")
    ax.set_title("min gamma over delay intervals [r1, r2]")


def _map_panel(fig: Any, ax: Any, rows: list[Mapping[str, Any]]) -> None:
    """Certified (coloured by gamma) and not certified (grey crosses) intervals over (r1, r2)."""
    data = _rows(rows)
    cert = [(a, b, g) for a, b, s, g in data if s == "certified" and g is not None]
    other = [(a, b) for a, b, s, g in data if not (s == "certified" and g is not None)]
    if cert:
        sc = ax.scatter(
            [c[0] for c in cert],
            [c[1] for c in cert],
            c=np.log10([max(c[2], 1e-300) for c in cert]),
            cmap="viridis",
            s=25,
            label="certified",
        )
        fig.colorbar(sc, ax=ax, label="log10 gamma")
    if other:
        ax.scatter(
            [o[0] for o in other], [o[1] for o in other], marker="x", color="0.5", s=20, label="not certified"
        )
    ax.set_xlabel("r1")
    ax.set_ylabel("r2")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title("Theorem 1 over (r1, r2)")


def plot_sweep_gamma(rows: Iterable[Mapping[str, Any]], path: str | os.PathLike) -> None:
    """Certified min gamma against the interval's r2, one curve per width r2 - r1 (Table 2 as a curve)."""
    data = _rows(rows)
    fig, axes = _figure(1, height=4.0)
    ax = axes[0]
    widths = sorted({round(b - a, 9) for a, b, _, _ in data})
    for wdt in widths:
        pts = sorted(
            (b, g) for a, b, s, g in data if round(b - a, 9) == wdt and s == "certified" and g is not None
        )
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=3, label=f"r2 - r1 = {wdt:g}")
    ax.set_yscale("log")
    ax.set_xlabel("r2")
    ax.set_ylabel("certified min gamma")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    ax.set_title("min gamma over delay intervals [r1, r2]")
    _save(fig, path)


def plot_sweep_map(rows: Iterable[Mapping[str, Any]], path: str | os.PathLike) -> None:
    """Certified (coloured by gamma) and not certified (grey crosses) intervals over the (r1, r2) plane."""
    rows = list(rows)
    fig, axes = _figure(1, height=5.0, width=6.0)
    _map_panel(fig, axes[0], rows)
    _save(fig, path)


def plot_sweep(rows: Iterable[Mapping[str, Any]], path: str | os.PathLike, title: str | None = None) -> None:
    """The figure of ``delaysyn sweep --plot``: gamma against r2 (left), the certified map (right).

    The curves are one per r1 on a grid or a search, one per width otherwise
    (:func:`sweep_groups`); the map shows every row over the (r1, r2) plane.
    """
    rows = list(rows)
    _rows(rows)
    fig, axes = _figure(1, 2, height=4.5, width=12.0)
    _gamma_panel(axes[0, 0], rows)
    _map_panel(fig, axes[0, 1], rows)
    names = sorted({str(r.get("problem")) for r in rows if r.get("problem")})
    fig.suptitle(title or f"sweep of {', '.join(names) or 'the rows'}: {len(rows)} intervals")
    _save(fig, path)
