"""MOSEK (``mosek``, its Optimizer API): each block ``F0_b + sum_k x_k F_bk`` as an affine conic
constraint in the scaled-vectorised PSD cone (``appendsvecpsdconedomain``).

One thread, MOSEK's own time limit (``optimizer_max_time``), no log.  MOSEK needs a licence: a
missing or refused one (a ``mosek.Error`` whose response code names the licence) is
:data:`LICENCE_REFUSED`.  The dual of each constraint (``getaccdoty``) is the block ``Z_b``;
on a primal infeasibility certificate it is the claimed Farkas certificate.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from delaysyn.solvers.raw import LICENCE_REFUSED, REFUSALS, RawAnswer, RawBackend, triu_pack
from delaysyn.status import SolverStatus

#: MOSEK's words (its interior solution's ``solsta``, or ``trm_max_time``) in the one vocabulary.
STATUS_MAP = {
    "optimal": SolverStatus.OPTIMAL,
    "prim_and_dual_feas": SolverStatus.OPTIMAL_INACCURATE,
    "prim_feas": SolverStatus.OPTIMAL_INACCURATE,
    "prim_infeas_cer": SolverStatus.INFEASIBLE_INACCURATE,  # claimed: re-checked (delaysyn.solvers.raw)
    "dual_infeas_cer": SolverStatus.UNBOUNDED,
    "dual_feas": SolverStatus.SOLVER_ERROR,
    "unknown": SolverStatus.SOLVER_ERROR,
    "trm_max_time": SolverStatus.USER_LIMIT,
    "error": SolverStatus.SOLVER_ERROR,
    **REFUSALS,
}


def _word(code: Any) -> str:
    """``solsta.optimal`` -> ``optimal``."""
    return str(code).rsplit(".", 1)[-1]


def _svec(M: np.ndarray) -> np.ndarray:
    """MOSEK's svec: the lower triangle column by column, off-diagonal entries times sqrt 2."""
    r, cidx = triu_pack(M.shape[0])
    return M[r, cidx] * np.where(r == cidx, 1.0, np.sqrt(2.0))


def _smat(v: np.ndarray, k: int) -> np.ndarray:
    r, cidx = triu_pack(k)
    Z = np.zeros((k, k))
    Z[r, cidx] = np.asarray(v, dtype=float) / np.where(r == cidx, 1.0, np.sqrt(2.0))
    return Z + np.triu(Z, 1).T


def _load(mosek: Any, task: Any, c: np.ndarray, F0: list[np.ndarray], F: list[np.ndarray]) -> None:
    """Variables, objective and one affine conic constraint per block."""
    N = len(c)
    task.appendvars(N)
    task.putvarboundsliceconst(0, N, mosek.boundkey.fr, -np.inf, np.inf)
    task.putcslice(0, N, c.tolist())
    task.putobjsense(mosek.objsense.minimize)
    start = 0
    for f0, f in zip(F0, F, strict=True):
        d = f0.shape[0] * (f0.shape[0] + 1) // 2
        task.appendafes(d)
        A = np.array([_svec(fk) for fk in f]).reshape(N, d)  # (variable, row)
        var, row = np.nonzero(A)
        task.putafefentrylist((start + row).tolist(), var.tolist(), A[var, row].tolist())
        task.putafegslice(start, start + d, _svec(f0).tolist())
        task.appendacc(task.appendsvecpsdconedomain(d), list(range(start, start + d)), None)
        start += d


@dataclass(frozen=True)
class MOSEKBackend(RawBackend):
    """MOSEK's interior-point conic solver (module docstring)."""

    name: ClassVar[str] = "MOSEK"
    package: ClassVar[str] = "mosek"
    STATUS_MAP: ClassVar[dict[str, SolverStatus]] = STATUS_MAP

    def solve_raw(
        self, c: np.ndarray, F0: list[np.ndarray], F: list[np.ndarray], time_limit: float | None
    ) -> RawAnswer:
        mosek = importlib.import_module("mosek")
        with mosek.Env() as env, env.Task() as task:
            task.putintparam(mosek.iparam.num_threads, 1)
            if time_limit is not None:
                task.putdouparam(mosek.dparam.optimizer_max_time, max(float(time_limit), 0.0))
            _load(mosek, task, c, F0, F)
            t = time.perf_counter()
            try:
                trm = task.optimize()
            except mosek.Error as exc:
                word = LICENCE_REFUSED if "license" in _word(exc.errno) else "error"
                msg = str(getattr(exc, "msg", exc)).strip().splitlines()[0]
                return RawAnswer(word, message=f"MOSEK: {msg}", solver_time=time.perf_counter() - t)
            own = time.perf_counter() - t
            solsta = task.getsolsta(mosek.soltype.itr)
            word = "trm_max_time" if _word(trm) == "trm_max_time" else _word(solsta)
            Z = [_smat(task.getaccdoty(mosek.soltype.itr, i), f0.shape[0]) for i, f0 in enumerate(F0)]
            x = np.asarray(task.getxx(mosek.soltype.itr), dtype=float)
            its = task.getintinf(mosek.iinfitem.intpnt_iter)
            return RawAnswer(word, x=x, Z=Z, iterations=int(its), solver_time=own)
