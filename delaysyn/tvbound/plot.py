"""``delaysyn bound --plot``: the worst delay signal found and its response (matplotlib, optional)."""

from __future__ import annotations

import os

import numpy as np

from delaysyn.errors import DelaysynError
from delaysyn.plots import _figure, _save
from delaysyn.tvbound.result import BoundResult


def plot_bound(res: BoundResult, path: str | os.PathLike) -> None:
    """r(t), the worst w(t) and the output samples z(t) at the step ``h`` (three panels)."""
    if res.schedule is None or res.w is None or res.z is None:
        raise DelaysynError("no time-varying search was run (an unstable constant delay)", field="--plot")
    h = res.schedule.h
    t = h * np.arange(res.schedule.codes.size)
    fig, axes = _figure(3, height=2.2)
    axes[0].step(t, res.schedule.r, where="post", lw=0.8, color="k")
    axes[0].set_title(f"worst delay r(t) found ({res.schedule.kind})")
    for j in range(res.w.shape[1]):
        axes[1].plot(t, res.w[:, j] / np.sqrt(h), lw=0.8, label=f"w{j + 1}")
    axes[1].set_title("worst disturbance w(t) (unit L2 norm)")
    m = res.z.shape[1] // 2
    for j in range(m):
        axes[2].plot(t, res.z[:, j] * np.sqrt(2 / h), lw=0.8, label=f"z{j + 1}")
    axes[2].set_title(f"output z(t): ||z|| / ||w|| = {res.time_varying['value_h']:.6g} at h = {h:g}")
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax is not axes[0]:
            ax.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("t")
    fig.suptitle(f"{res.problem}: r(t) in [{res.r1:g}, {res.r2:g}]")
    _save(fig, path)
