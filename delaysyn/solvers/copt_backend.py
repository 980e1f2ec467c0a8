"""COPT (``coptpy``) through its LMI constraints: ``F0_b + sum_k x_k F_bk >= 0`` as an ``LmiExpr``.

One thread, COPT's own time limit, no log.  Without a licence file ``coptpy`` runs with a bundled
size-limited licence; a problem over its limits is refused at the solve (:data:`SIZE_LIMIT`), an
environment that cannot start at all is :data:`LICENCE_REFUSED`.  The banner COPT prints on
standard output when its environment starts is kept off delaysyn's output.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from delaysyn.solvers.raw import (
    LICENCE_REFUSED,
    REFUSALS,
    SIZE_LIMIT,
    RawAnswer,
    RawBackend,
    quiet_stdout,
    triu_pack,
)
from delaysyn.status import SolverStatus

#: COPT's status names (``coptpy.COPT.<NAME>``) in the one vocabulary.
STATUS_MAP = {
    "OPTIMAL": SolverStatus.OPTIMAL,
    "IMPRECISE": SolverStatus.OPTIMAL_INACCURATE,
    "INFEASIBLE": SolverStatus.INFEASIBLE_INACCURATE,  # claimed: re-checked (delaysyn.solvers.raw)
    "INF_OR_UNB": SolverStatus.INFEASIBLE_INACCURATE,
    "UNBOUNDED": SolverStatus.UNBOUNDED,
    "TIMEOUT": SolverStatus.USER_LIMIT,
    "NUMERICAL": SolverStatus.SOLVER_ERROR,
    "UNFINISHED": SolverStatus.SOLVER_ERROR,
    "INTERRUPTED": SolverStatus.SOLVER_ERROR,
    "UNSTARTED": SolverStatus.SOLVER_ERROR,
    **REFUSALS,
}
#: COPT's return code of a licence refusal (``COPT_RETCODE_LICENSE``).
RETCODE_LICENSE = 4

_ENV: dict[Any, Any] = {}  # one COPT environment per process and module (its start checks the licence)


def _environment(copt: Any) -> Any:
    if copt not in _ENV:
        config = copt.EnvrConfig()
        config.set("nobanner", "1")
        with quiet_stdout():
            _ENV[copt] = copt.Envr(config)
    return _ENV[copt]


def _status_word(copt: Any, code: int) -> str:
    words = {getattr(copt.COPT, w): w for w in STATUS_MAP if hasattr(copt.COPT, w)}
    return words.get(code, f"status {code}")


def _sym(model: Any, M: np.ndarray) -> Any:
    """A COPT symmetric matrix of the lower triangle of ``M`` (its nonzeros)."""
    j, i = triu_pack(M.shape[0])  # (i, j) with i >= j
    v = M[i, j]
    nz = v != 0
    nz[0] = True  # (COPT refuses a matrix without entries)
    return model.addSparseMat(M.shape[0], i[nz].tolist(), j[nz].tolist(), v[nz].tolist())


def _unpack(v: Any, k: int) -> np.ndarray:
    """A symmetric matrix from COPT's packed lower triangle (column by column)."""
    j, i = triu_pack(k)
    Z = np.zeros((k, k))
    Z[i, j] = np.asarray(v, dtype=float)
    return Z + np.tril(Z, -1).T


@dataclass(frozen=True)
class COPTBackend(RawBackend):
    """COPT's interior-point SDP solver (module docstring)."""

    name: ClassVar[str] = "COPT"
    package: ClassVar[str] = "coptpy"
    STATUS_MAP: ClassVar[dict[str, SolverStatus]] = STATUS_MAP

    def solve_raw(
        self, c: np.ndarray, F0: list[np.ndarray], F: list[np.ndarray], time_limit: float | None
    ) -> RawAnswer:
        copt = importlib.import_module("coptpy")
        try:
            env = _environment(copt)
        except copt.CoptError as exc:
            return RawAnswer(LICENCE_REFUSED, message=f"COPT: {exc.message}")
        model = env.createModel("delaysyn")
        model.setParam("Logging", 0)
        model.setParam("Threads", 1)
        if time_limit is not None:
            model.setParam("TimeLimit", max(float(time_limit), 0.0))
        x = _load(copt, model, c, F0, F)
        t = time.perf_counter()
        try:
            model.solve()
        except copt.CoptError as exc:
            word = SIZE_LIMIT if exc.retcode == RETCODE_LICENSE else "NUMERICAL"
            limit = " (the licence's size limit)" if word == SIZE_LIMIT else ""
            return RawAnswer(word, message=f"COPT: {exc.message}{limit}", solver_time=time.perf_counter() - t)
        return _answer(copt, model, x, F0, time.perf_counter() - t)


def _load(copt: Any, model: Any, c: np.ndarray, F0: list[np.ndarray], F: list[np.ndarray]) -> list[Any]:
    """Free variables, the objective, one LMI per block (a linear constraint for a 1 x 1 block:
    COPT has no 1 x 1 symmetric matrices); returns [variables, one constraint per block]."""
    inf = copt.COPT.INFINITY
    x = [model.addVar(lb=-inf, ub=inf) for _ in range(len(c))]
    cons = []
    for f0, f in zip(F0, F, strict=True):
        used = np.flatnonzero(np.any(f != 0, axis=(1, 2)))
        if f0.shape[0] == 1:
            row = copt.LinExpr([x[k] for k in used], f[used, 0, 0].tolist())
            cons.append(model.addConstr(row >= -float(f0[0, 0])))
            continue
        lmi = copt.LmiExpr(_sym(model, f0))
        for k in used:
            lmi.addTerm(x[k], _sym(model, f[k]))
        cons.append(model.addConstr(lmi))
    model.setObjective(copt.LinExpr(x, c.tolist()), copt.COPT.MINIMIZE)
    return [x, cons]


def _answer(copt: Any, model: Any, built: list[Any], F0: list[np.ndarray], own: float) -> RawAnswer:
    """x and the dual blocks of a solved model (whatever COPT has of them)."""
    word = _status_word(copt, model.status)
    ans = RawAnswer(word, iterations=int(model.getAttr("BarrierIter")), solver_time=own)
    try:
        ans.x = np.asarray(model.getValues(), dtype=float)
    except copt.CoptError:  # no primal values to read
        ans.x = None
    try:
        lmi = np.asarray(model.getLmiDuals(), dtype=float)
        linear = [float(con.pi) for con, f0 in zip(built[1], F0, strict=True) if f0.shape[0] == 1]
    except copt.CoptError:  # no dual values to read
        return ans
    big = [f0.shape[0] for f0 in F0 if f0.shape[0] > 1]
    if lmi.size != sum(k * (k + 1) // 2 for k in big):
        return ans
    parts = iter(np.split(lmi, np.cumsum([k * (k + 1) // 2 for k in big])[:-1]) if big else [])
    scalars = iter(linear)
    ans.Z = [
        np.array([[next(scalars)]]) if k == 1 else _unpack(next(parts), k) for k in (f.shape[0] for f in F0)
    ]
    return ans
