"""QICS (``qics``, open source, pure Python): ``min c'x`` with ``h - G x`` in a product of PSD cones,
``h = vec F0_b`` and ``G = -vec F_bk`` for each block.

Its own time limit (``max_time``), no output, the BLAS on one thread (QICS is numpy).  Its dual
``z`` gives the blocks ``Z_b`` (``c + G'z = 0`` is ``<F_bk, Z> = c_k``); on ``pinfeas`` they are
the claimed Farkas certificate.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from delaysyn.blas import single_thread_blas
from delaysyn.solvers.raw import REFUSALS, RawAnswer, RawBackend
from delaysyn.status import SolverStatus

#: QICS's ``sol_status`` words (and the ``exit_status`` ``max_time``) in the one vocabulary.
STATUS_MAP = {
    "optimal": SolverStatus.OPTIMAL,
    "near_optimal": SolverStatus.OPTIMAL_INACCURATE,
    "pinfeas": SolverStatus.INFEASIBLE_INACCURATE,  # claimed: re-checked (delaysyn.solvers.raw)
    "near_pinfeas": SolverStatus.INFEASIBLE_INACCURATE,
    "dinfeas": SolverStatus.UNBOUNDED,
    "near_dinfeas": SolverStatus.UNBOUNDED,
    "illposed": SolverStatus.SOLVER_ERROR,
    "unknown": SolverStatus.SOLVER_ERROR,
    "max_time": SolverStatus.USER_LIMIT,
    **REFUSALS,
}


def _model(qics: Any, c: np.ndarray, F0: list[np.ndarray], F: list[np.ndarray]) -> Any:
    N = len(c)
    G = np.vstack([-f.reshape(N, -1).T for f in F]) if F else np.zeros((0, N))
    h = np.concatenate([f0.ravel() for f0 in F0])[:, None]
    cones = [qics.cones.PosSemidefinite(f0.shape[0]) for f0 in F0]
    return qics.Model(c=np.asarray(c, dtype=float)[:, None], G=G, h=h, cones=cones)


@dataclass(frozen=True)
class QICSBackend(RawBackend):
    """QICS's interior-point conic solver (module docstring)."""

    name: ClassVar[str] = "QICS"
    package: ClassVar[str] = "qics"
    STATUS_MAP: ClassVar[dict[str, SolverStatus]] = STATUS_MAP

    def solve_raw(
        self, c: np.ndarray, F0: list[np.ndarray], F: list[np.ndarray], time_limit: float | None
    ) -> RawAnswer:
        qics = importlib.import_module("qics")
        limit = 3600.0 if time_limit is None else max(float(time_limit), 0.0)
        with single_thread_blas():
            info = qics.Solver(_model(qics, c, F0, F), max_time=limit, verbose=0).solve()
        word = "max_time" if info["exit_status"] == "max_time" else str(info["sol_status"])
        Z = [np.asarray(info["z_opt"].mats[i][0], dtype=float) for i in range(len(F0))]
        return RawAnswer(
            word, x=np.asarray(info["x_opt"], dtype=float).ravel(), Z=[(z + z.T) / 2 for z in Z],
            iterations=int(info["num_iter"]), solver_time=float(info["solve_time"]),
            message="" if info["exit_status"] == "solved" else f"QICS: {info['exit_status']}",
        )  # fmt: skip
