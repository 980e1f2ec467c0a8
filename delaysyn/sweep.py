"""Sweeps over delay intervals: grids, the largest certified delay, executors and resumable output.

A sweep runs Theorem 1 (``analyse``) or Theorem 2 + Algorithm 1 (``synthesise``) on many
``(problem file, [r1, r2])`` pairs.  The module is split into layers, pure where possible:

* **Intervals** (pure): :func:`parse_values` (``"0.8:1.32:0.04"``, ``"0.8,1,1.2"``),
  :func:`parse_intervals` (``"0.98,1.25;1,1.23"``), :func:`grid` (``r2 = r1 + width`` or a full
  ``r1 x r2`` grid with ``r2 >= r1``) and :func:`section_options` (the problem file's ``sweep:``).
* **Tasks** (run in the workers): a :class:`Task` carries the YAML text, the interval and the
  options; :func:`run_task` parses the problem once per process (the reuse) and never raises:
  a failed solve is a ``solver_error`` record with the message.
* **Executors**: :class:`InProcess` (this process), :class:`LocalPool` (one spawned process per
  worker, BLAS pinned to one thread, a worker that dies is retried once, then recorded) and
  :class:`DaskExecutor` (an existing Dask distributed cluster).
* **Output**: :class:`SweepOutput` appends and fsyncs one CSV line (and one journal line) per
  finished row under a lock, recovers from a kill at any point and writes ``results.json``.
* **Search** (pure): :func:`search_largest`, bracketing then bisection (k-section with k
  workers) of a monotone predicate; :func:`search_max_r2` and :func:`search_max_width` use it.
* **Driver**: :class:`SweepSession` runs tasks through an executor, skips finished rows and
  reports each new row to a progress callback; :func:`summarise` makes the summary.

See ``docs/sweep.md`` for the file formats and the command line.
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import functools
import hashlib
import io
import json
import math
import os
import signal
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from delaysyn.errors import DelaysynError

#: The two kinds of row.
MODES = ("analyse", "synthesise")
#: The keys of a problem file's ``sweep:`` section.
SECTION_KEYS = ("intervals", "r1", "r2", "width", "mode")
#: Environment variables that set the number of BLAS / OpenMP threads of a worker process.
BLAS_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)
#: Delays are rounded to this many decimals so that grid points are exact (0.8 + 5 * 0.04 = 1.0).
DIGITS = 12
#: The largest number of intervals one sweep may generate.
MAX_INTERVALS = 100_000
#: CSV columns, in order; ``K`` is added after ``lmi_size`` when a row is synthesised.
COLUMNS = (
    "problem",
    "r1",
    "r2",
    "status",
    "gamma",
    "solve_time_s",
    "total_time_s",
    "n_vars",
    "lmi_size",
    "mode",
    "message",
    "file",
    "problem_sha256",
)

Interval = tuple[float, float]
Key = tuple[str, str, str, float, float]


# ---------------------------------------------------------------------------
# Intervals (pure)
# ---------------------------------------------------------------------------


def round_delay(x: float) -> float:
    """``x`` rounded to :data:`DIGITS` decimals (so that grid points are exact), without -0.0."""
    return round(float(x), DIGITS) + 0.0


_round = round_delay


def _number(value: Any, field: str) -> float:
    """A finite number from a YAML/CLI value (numbers, or strings such as ``1e-3``)."""
    if isinstance(value, bool) or value is None:
        raise DelaysynError(f"{value!r} is not a number", field=field)
    try:
        x = float(value.strip() if isinstance(value, str) else value)
    except (TypeError, ValueError):
        raise DelaysynError(f"{value!r} is not a number", field=field) from None
    if not math.isfinite(x):
        raise DelaysynError(f"{value!r} is not a finite number", field=field)
    return _round(x)


def parse_values(spec: Any, field: str) -> tuple[float, ...]:
    """A list of delays: a number, a list, ``"a,b,c"`` or ``"START:STOP:STEP"``.

    Parameters
    ----------
    spec
        ``"START:STOP:STEP"`` gives ``START, START + STEP, ...`` up to ``STOP`` included
        when it lies on the grid (to 1e-9 of a step); ``"a,b,c"``, a list or a single
        number give those values.
    field
        The option or field name used in error messages (``--r1``, ``sweep.r1``).

    Returns
    -------
    tuple of float
        The values, rounded to :data:`DIGITS` decimals, duplicates removed, in order.

    Examples
    --------
    >>> parse_values("0.8:1.32:0.04", "--r1")[:6]
    (0.8, 0.84, 0.88, 0.92, 0.96, 1.0)
    >>> parse_values("1, 1.02", "--r1")
    (1.0, 1.02)
    """
    if isinstance(spec, list | tuple):
        if not spec:
            raise DelaysynError("is an empty list", field=field)
        values = [_number(v, f"{field}[{i}]") for i, v in enumerate(spec)]
    elif isinstance(spec, str) and ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise DelaysynError(f"'{spec}' is not START:STOP:STEP", field=field)
        start, stop, step = (_number(p, field) for p in parts)
        if step <= 0:
            raise DelaysynError(f"the step must be > 0 (got {step:g})", field=field)
        if stop < start:
            raise DelaysynError(f"STOP = {stop:g} is below START = {start:g}", field=field)
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_INTERVALS:
            raise DelaysynError(f"gives {count} values (at most {MAX_INTERVALS})", field=field)
        values = [_round(start + k * step) for k in range(count)]
    elif isinstance(spec, str):
        if not spec.strip():
            raise DelaysynError("is empty", field=field)
        values = [_number(p, field) for p in spec.split(",")]
    else:
        values = [_number(spec, field)]
    return tuple(dict.fromkeys(values))


def check_interval(r1: float, r2: float, field: str) -> Interval:
    """``(r1, r2)`` if ``0 <= r1 <= r2`` and ``r2 > 0``, else a :class:`DelaysynError`."""
    if r1 < 0:
        raise DelaysynError(f"r1 = {r1:g} is negative (0 <= r1 <= r2)", field=field)
    if r2 <= 0:
        raise DelaysynError(f"r2 = {r2:g} must be > 0", field=field)
    if r1 > r2:
        raise DelaysynError(f"r1 = {r1:g} is larger than r2 = {r2:g}", field=field)
    return (_round(r1), _round(r2))


def parse_intervals(spec: Any, field: str) -> list[Interval]:
    """An explicit list of intervals: ``"0.98,1.25;1,1.23"`` or ``[[0.98, 1.25], [1, 1.23]]``."""
    if isinstance(spec, str):
        pairs: list[Any] = [p.split(",") for p in spec.split(";") if p.strip()]
    elif isinstance(spec, list | tuple):
        pairs = list(spec)
    else:
        raise DelaysynError("must be a list of [r1, r2] pairs, e.g. '0.98,1.25;1,1.23'", field=field)
    if not pairs:
        raise DelaysynError("is empty", field=field)
    out = []
    for i, pair in enumerate(pairs):
        where = f"{field}[{i}]"
        if not isinstance(pair, list | tuple) or len(pair) != 2:
            raise DelaysynError(f"{pair!r} is not a pair r1,r2", field=where)
        out.append(check_interval(_number(pair[0], where), _number(pair[1], where), where))
    return list(dict.fromkeys(out))


def grid(
    r1_values: Sequence[float], *, width: float | None = None, r2_values: Sequence[float] | None = None
) -> list[Interval]:
    """Intervals from r1 values: ``[r1, r1 + width]`` (Table 2), or every ``r2 >= r1`` (a full grid).

    Examples
    --------
    >>> grid([0.8, 1.0], width=0.27)
    [(0.8, 1.07), (1.0, 1.27)]
    >>> grid([0.0, 0.5], r2_values=[0.5, 1.0])
    [(0.0, 0.5), (0.0, 1.0), (0.5, 0.5), (0.5, 1.0)]
    """
    if (width is None) == (r2_values is None):
        raise DelaysynError("give exactly one of width and r2", field="intervals")
    if width is not None:
        if width < 0:
            raise DelaysynError(f"the width must be >= 0 (got {width:g})", field="width")
        out = [check_interval(r1, _round(r1 + width), "r1") for r1 in r1_values]
    else:
        out = [(r1, r2) for r1 in r1_values for r2 in r2_values or () if r2 >= r1 and r2 > 0]
        for r1, r2 in out:
            check_interval(r1, r2, "r1")
        if not out:
            raise DelaysynError("no interval with r2 >= r1 (and r2 > 0) in the grid", field="r2")
    if len(out) > MAX_INTERVALS:
        raise DelaysynError(f"gives {len(out)} intervals (at most {MAX_INTERVALS})", field="intervals")
    return list(dict.fromkeys(out))


def intervals_from(options: Mapping[str, Any], names: Mapping[str, str]) -> list[Interval] | None:
    """The intervals given by ``intervals``, or ``r1`` with ``width`` or ``r2``; None if none is given.

    Parameters
    ----------
    options
        Values (or None) under the keys ``intervals``, ``r1``, ``r2``, ``width``.
    names
        The user-facing name of each key for messages (``--r1`` or ``sweep.r1``).
    """
    given = {k for k in ("intervals", "r1", "r2", "width") if options.get(k) is not None}
    if not given:
        return None
    if "intervals" in given:
        if given != {"intervals"}:
            other = sorted(given - {"intervals"})[0]
            both = f"give either {names['intervals']} or {names['r1']}, not both"
            raise DelaysynError(both, field=names[other])
        return parse_intervals(options["intervals"], names["intervals"])
    if "r1" not in given:
        raise DelaysynError(f"needs {names['r1']}", field=names[sorted(given)[0]])
    if given == {"r1"}:
        raise DelaysynError(f"needs {names['width']} or {names['r2']}", field=names["r1"])
    if {"r2", "width"} <= given:
        raise DelaysynError(f"give either {names['width']} or {names['r2']}, not both", field=names["r2"])
    r1 = parse_values(options["r1"], names["r1"])
    try:
        if "width" in given:
            return grid(r1, width=_number(options["width"], names["width"]))
        return grid(r1, r2_values=parse_values(options["r2"], names["r2"]))
    except DelaysynError as err:
        raise DelaysynError(err.message, field=names.get(err.field or "", err.field)) from None


def section_options(section: Mapping[str, Any]) -> dict[str, Any]:
    """Check a problem file's ``sweep:`` section; return its values under :data:`SECTION_KEYS`.

    The keys are ``intervals`` (a list of ``[r1, r2]`` pairs), ``r1`` with ``width`` or ``r2``
    (each a number, a list of numbers or ``"START:STOP:STEP"``) and ``mode``
    (``analyse`` or ``synthesise``).  Unknown keys are errors (with a suggestion).
    """
    for key in section:
        if key not in SECTION_KEYS:
            close = difflib.get_close_matches(str(key), SECTION_KEYS, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else f" (one of {', '.join(SECTION_KEYS)})"
            raise DelaysynError(f"unknown key{hint}", field=f"sweep.{key}")
    mode = section.get("mode")
    if mode is not None and mode not in MODES:
        raise DelaysynError(f"'{mode}' is not one of {', '.join(MODES)}", field="sweep.mode")
    out = {k: section.get(k) for k in SECTION_KEYS}
    intervals_from(out, {k: f"sweep.{k}" for k in SECTION_KEYS})  # validate now
    return out


# ---------------------------------------------------------------------------
# Tasks and records (the worker side)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    """One row to compute: a problem (as YAML text), an interval, a mode and the solver options.

    The row's identity is :attr:`key`: ``(file, sha256 of the text, mode, r1, r2)``, so that an
    edited problem file is never matched with rows of its former version.
    """

    file: str
    text: str
    name: str
    r1: float
    r2: float
    mode: str = "analyse"
    options: Mapping[str, Any] = field(default_factory=dict)

    @functools.cached_property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode("utf-8", "surrogatepass")).hexdigest()[:16]

    @property
    def key(self) -> Key:
        return (self.file, self.sha256, self.mode, self.r1, self.r2)


def make_tasks(
    file: str, text: str, name: str, intervals: Sequence[Interval], mode: str, options: Mapping[str, Any]
) -> list[Task]:
    """The tasks of one problem file (``file`` is normalised with :func:`os.path.normpath`)."""
    if mode not in MODES:
        raise DelaysynError(f"'{mode}' is not one of {', '.join(MODES)}", field="--mode")
    path = os.path.normpath(file)
    return [Task(path, text, name, r1, r2, mode, dict(options)) for r1, r2 in intervals]


#: Problems parsed in this process, by (file, sha256): the reuse of :func:`run_task`.
_PROBLEMS: dict[tuple[str, str], Any] = {}


def _problem(task: Task, reuse: bool) -> Any:
    from delaysyn.problem import load_problem_text

    if not reuse:
        return load_problem_text(task.text, file=task.file)
    key = (task.file, task.sha256)
    if key not in _PROBLEMS:
        if len(_PROBLEMS) >= 64:
            _PROBLEMS.clear()
        _PROBLEMS[key] = load_problem_text(task.text, file=task.file)
    return _PROBLEMS[key]


def base_record(task: Task) -> dict[str, Any]:
    """The fields of a row known before it is computed (status ``solver_error`` until then)."""
    return {
        "problem": task.name,
        "r1": task.r1,
        "r2": task.r2,
        "status": "solver_error",
        "gamma": None,
        "solve_time_s": None,
        "total_time_s": None,
        "n_vars": None,
        "lmi_size": None,
        "K": None,
        "mode": task.mode,
        "message": "",
        "file": task.file,
        "problem_sha256": task.sha256,
        "attempts": 1,
        "result": None,
    }


def error_record(task: Task, exc: BaseException | str, prefix: str = "") -> dict[str, Any]:
    """A ``solver_error`` row with the exception's message."""
    rec = base_record(task)
    text = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
    rec["message"] = f"{prefix}{text}"
    return rec


def _analysis_fields(res: Any) -> dict[str, Any]:
    solver = res.solver or {}
    note = "; ".join(str(s) for s in (solver.get("status"), solver.get("message"), solver.get("hint")) if s)
    return {
        "status": res.status,
        "gamma": res.gamma,
        "solve_time_s": res.timing.get("solve"),
        "n_vars": res.sdp.get("n_vars"),
        "lmi_size": res.sdp.get("lmi_sizes", {}).get("(35)"),
        "message": "" if res.certified else note,
        "result": res.to_dict(),
    }


def _synthesis_fields(res: Any) -> dict[str, Any]:
    final = res.final
    solve = sum(e.get("solve_time") or 0.0 for e in res.theorem2.get("tried", []))
    solve += sum(r.get("solve_time") or 0.0 for r in res.iterations)
    solve += final.timing.get("solve", 0.0) if final is not None else 0.0
    return {
        "status": res.status,
        "gamma": res.gamma,
        "K": None if res.K is None else res.K.tolist(),
        "solve_time_s": solve,
        "n_vars": final.sdp.get("n_vars") if final is not None else None,
        "lmi_size": final.sdp.get("lmi_sizes", {}).get("(35)") if final is not None else None,
        "message": "" if res.certified else res.stop,
        "result": res.to_dict(),
    }


def run_task(task: Task, reuse: bool = True) -> dict[str, Any]:
    """Compute one row; never raises (an exception becomes a ``solver_error`` row).

    Parameters
    ----------
    task
        The row to compute.
    reuse
        Keep the parsed problem of this process for the next rows of the same file (the
        default); False parses the YAML again for every row.

    Returns
    -------
    dict
        The record: the CSV fields (:data:`COLUMNS` and ``K``), ``attempts``, ``load_s``,
        ``pid`` and ``result`` (the full JSON of the analysis or synthesis).
    """
    import numpy as np

    t0 = time.perf_counter()
    rec = base_record(task)
    load_s = None
    try:
        pb = _problem(task, reuse)
        load_s = time.perf_counter() - t0
        opts = dict(task.options)
        if task.mode == "analyse":
            from delaysyn.analysis import analyse

            res = analyse(
                pb,
                task.r1,
                task.r2,
                solver=opts.get("solver"),
                margin=opts.get("margin"),
                gamma=opts.get("gamma"),
                time_limit=opts.get("time_limit"),
                conservatism=opts.get("conservatism", True),
            )
            rec.update(_analysis_fields(res))
        else:
            from delaysyn.synthesis import synthesise

            res = synthesise(
                pb, task.r1, task.r2, solver=opts.get("solver"), margin=opts.get("margin"),
                method=opts.get("method"), alpha_search=bool(opts.get("alpha_search")),
                starts=opts.get("starts"), iterations=opts.get("iterations"),
                start_gains=[np.asarray(K, float) for K in opts.get("start_gains") or []],
                conservatism=opts.get("conservatism", True),
            )  # fmt: skip
            rec.update(_synthesis_fields(res))
    except Exception as exc:  # a failed solve is a row, and the sweep goes on
        rec.update(error_record(task, exc))
    rec["load_s"] = load_s
    rec["total_time_s"] = time.perf_counter() - t0
    rec["pid"] = os.getpid()
    return rec


Runner = Callable[[Task, bool], dict[str, Any]]


def _safe_run(runner: Runner, task: Task, reuse: bool) -> dict[str, Any]:
    try:
        return runner(task, reuse)
    except Exception as exc:
        return error_record(task, exc)


# ---------------------------------------------------------------------------
# Executors
# ---------------------------------------------------------------------------


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def blas_env(threads: int | None) -> Iterator[None]:
    """Set :data:`BLAS_ENV` to ``threads`` (None: leave the environment alone) while inside."""
    saved = {k: os.environ.get(k) for k in BLAS_ENV}
    try:
        if threads is not None:
            os.environ.update({k: str(int(threads)) for k in BLAS_ENV})
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class InProcess:
    """Run the tasks one by one in this process (no isolation; for tests and debugging)."""

    def __init__(self, runner: Runner = run_task, reuse: bool = True) -> None:
        self.runner, self.reuse, self.workers = runner, reuse, 1

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[int, dict[str, Any]]]:
        """Yield ``(index, record)`` for each task, in order."""
        for i, task in enumerate(tasks):
            yield i, _safe_run(self.runner, task, self.reuse)

    def close(self) -> None:
        """Nothing to release."""


def _watch_parent(parent: int) -> None:
    """Exit this worker when its parent has gone (a sweep killed with SIGKILL leaves no orphans)."""
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(3)


def _worker_main(conn: Any, runner: Runner, reuse: bool, one_shot: bool, parent: int) -> None:
    """A worker process: receive ``(index, task)``, send the record back; ``None`` stops it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    with contextlib.suppress(ImportError):  # import the solver stack now, not inside the first row
        import cvxpy  # noqa: F401

        import delaysyn.analysis  # noqa: F401
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        _, task = msg
        rec = _safe_run(runner, task, reuse)
        try:
            conn.send(rec)
        except (OSError, ValueError):
            return
        if one_shot:
            return


@dataclass
class _Slot:
    proc: Any
    conn: Any
    task: int | None = None


class LocalPool:
    """One spawned process per worker on this machine.

    Parameters
    ----------
    workers
        The number of worker processes (at most one per task is started).
    runner
        The function computed in the workers (default :func:`run_task`; tests plug in others).
    reuse
        True: the workers live for the whole sweep and keep each parsed problem.  False: a
        fresh process per row that parses the problem again (what a shell loop over
        ``delaysyn analyse`` does; for measurements).
    blas_threads
        BLAS / OpenMP threads per worker, set in the worker's environment before it imports
        numpy (default 1); None leaves the environment alone.
    retries
        How many times a task whose worker process died is run again before it is recorded
        as ``solver_error``.
    """

    def __init__(
        self,
        workers: int,
        *,
        runner: Runner = run_task,
        reuse: bool = True,
        blas_threads: int | None = 1,
        retries: int = 1,
    ) -> None:
        import multiprocessing

        if workers < 1:
            raise DelaysynError(f"must be >= 1 (got {workers})", field="--workers")
        self.workers, self.runner, self.reuse = int(workers), runner, reuse
        self.blas_threads, self.retries = blas_threads, int(retries)
        self._ctx = multiprocessing.get_context("spawn")  # a clean interpreter: env first, no inherited fds
        self._slots: list[_Slot] = []

    def _start(self) -> _Slot:
        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(
            target=_worker_main,
            args=(child, self.runner, self.reuse, not self.reuse, os.getpid()),
            daemon=True,
            name="delaysyn-sweep-worker",
        )
        with blas_env(self.blas_threads):
            proc.start()
        child.close()
        return _Slot(proc, parent)

    def _stop(self, slot: _Slot, *, kill: bool = False) -> None:
        with contextlib.suppress(OSError, ValueError):
            if not kill and slot.proc.is_alive():
                slot.conn.send(None)
        if kill and slot.proc.is_alive():
            slot.proc.kill()
        slot.proc.join(timeout=5)
        if slot.proc.is_alive():  # pragma: no cover - a worker stuck in a solve
            slot.proc.kill()
            slot.proc.join(timeout=5)
        slot.conn.close()

    def _receive(self, slot: _Slot) -> dict[str, Any] | None:
        """The record of a finished slot, or None if its process died without one."""
        try:
            return slot.conn.recv() if slot.conn.poll() else None
        except Exception:  # EOF, or a truncated message from a dying worker
            return None

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[int, dict[str, Any]]]:
        """Yield ``(index, record)`` as tasks finish (not in order)."""
        from multiprocessing.connection import wait

        queue = deque(range(len(tasks)))
        attempts: Counter[int] = Counter()
        try:
            while queue or any(s.task is not None for s in self._slots):
                self._dispatch(tasks, queue, want=min(self.workers, len(tasks)))
                busy = [s for s in self._slots if s.task is not None]
                ready = set(wait([s.conn for s in busy] + [s.proc.sentinel for s in busy]))
                for k, slot in enumerate(self._slots):
                    if slot.task is not None and {slot.conn, slot.proc.sentinel} & ready:
                        done = self._collect(k, tasks, queue, attempts)
                        if done is not None:
                            yield done
        finally:  # interrupted: a busy worker's answer is unwanted
            for slot in self._slots:
                if slot.task is not None:
                    self._stop(slot, kill=True)
            self._slots = [s for s in self._slots if s.task is None]

    def _dispatch(self, tasks: Sequence[Task], queue: deque[int], want: int) -> None:
        """Start workers up to ``want`` and give every idle one the next task."""
        while len(self._slots) < want:
            self._slots.append(self._start())
        for k, slot in enumerate(self._slots):
            if slot.task is not None or not queue:
                continue
            if not slot.proc.is_alive():  # a one-row worker that has finished, or one that died idle
                self._stop(slot)
                slot = self._slots[k] = self._start()
            i = queue.popleft()
            try:
                slot.conn.send((i, tasks[i]))
                slot.task = i
            except (OSError, ValueError):  # it died just now: try again with a new one
                queue.appendleft(i)
                self._stop(slot, kill=True)
                self._slots[k] = self._start()

    def _collect(
        self, k: int, tasks: Sequence[Task], queue: deque[int], attempts: Counter[int]
    ) -> tuple[int, dict[str, Any]] | None:
        """The finished task of slot ``k``; None when its worker died and the task goes back to the queue."""
        slot = self._slots[k]
        i, slot.task = slot.task, None
        attempts[i] += 1
        rec = self._receive(slot)
        if rec is not None:
            if not self.reuse:  # one row per process
                self._stop(slot)
            rec["attempts"] = attempts[i]
            return i, rec
        slot.proc.join(timeout=5)
        code = slot.proc.exitcode
        self._stop(slot, kill=True)  # the next dispatch starts a new worker in this slot
        if attempts[i] <= self.retries:
            queue.appendleft(i)
            return None
        rec = error_record(
            tasks[i], f"the worker process died (exit code {code}) on each of {attempts[i]} attempts"
        )
        rec["attempts"] = attempts[i]
        return i, rec

    def close(self) -> None:
        """Stop every worker."""
        for slot in self._slots:
            self._stop(slot)
        self._slots = []


class DaskExecutor:
    """Send the tasks to an existing Dask distributed cluster (``pip install 'delaysyn[distributed]'``).

    The workers need delaysyn installed.  Dask's nanny starts worker processes with one
    BLAS/OpenMP thread (its ``distributed.nanny.pre-spawn-environ``); a task whose worker dies
    is rescheduled by Dask (``distributed.scheduler.allowed-failures``), then recorded.
    ``timeout`` is the time allowed to connect to the scheduler, in seconds.
    """

    def __init__(
        self, address: str, *, runner: Runner = run_task, reuse: bool = True, timeout: float = 10.0
    ) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise DelaysynError(
                "needs Dask distributed: pip install 'delaysyn[distributed]'", field="--scheduler"
            ) from None
        try:
            self.client = Client(address, timeout=f"{timeout}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise DelaysynError(f"cannot connect to {address}: {exc}", field="--scheduler") from None
        self.runner, self.reuse = runner, reuse
        self.workers = max(1, sum(self.client.nthreads().values()))

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[int, dict[str, Any]]]:
        """Yield ``(index, record)`` as tasks finish."""
        from distributed import as_completed

        futures = [self.client.submit(self.runner, t, self.reuse, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                i = index[fut.key]
                try:
                    rec = fut.result()
                except Exception as exc:  # KilledWorker and the like
                    rec = error_record(tasks[i], exc, "the Dask task failed: ")
                yield i, rec
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        """Disconnect from the scheduler (the cluster keeps running)."""
        self.client.close()


def make_executor(
    workers: int | None = None, scheduler: str | None = None, *, reuse: bool = True, runner: Runner = run_task
) -> InProcess | LocalPool | DaskExecutor:
    """A Dask executor for a ``scheduler``, :class:`InProcess` for 0 workers, else a :class:`LocalPool`."""
    if scheduler:
        return DaskExecutor(scheduler, runner=runner, reuse=reuse)
    n = default_workers() if workers is None else int(workers)
    if n == 0:
        return InProcess(runner, reuse)
    return LocalPool(n, runner=runner, reuse=reuse)


# ---------------------------------------------------------------------------
# CSV lines (pure)
# ---------------------------------------------------------------------------


def columns_for(modes: Iterable[str]) -> tuple[str, ...]:
    """:data:`COLUMNS`, with ``K`` after ``lmi_size`` when any row synthesises."""
    if "synthesise" in set(modes):
        i = COLUMNS.index("lmi_size") + 1
        return (*COLUMNS[:i], "K", *COLUMNS[i:])
    return COLUMNS


def cell(value: Any) -> str:
    """One CSV cell: '' for None, ``repr`` for floats (exact round trip), JSON for matrices."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, list | tuple):
        return json.dumps(value)
    return " ".join(str(value).split())  # one line, always


def csv_line(columns: Sequence[str], record: Mapping[str, Any]) -> str:
    """The CSV line (with its newline) of a record."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([cell(record.get(c)) for c in columns])
    return buf.getvalue()


def record_from_csv(row: Mapping[str, str]) -> dict[str, Any]:
    """A record from a CSV row of an earlier run (``result`` is None: the full JSON is in the journal)."""
    rec: dict[str, Any] = {k: (v if v != "" else None) for k, v in row.items()}
    for k in ("r1", "r2", "gamma", "solve_time_s", "total_time_s"):
        if rec.get(k) is not None:
            rec[k] = float(rec[k])
    for k in ("n_vars", "lmi_size"):
        if rec.get(k) is not None:
            rec[k] = int(rec[k])
    if rec.get("K") is not None:
        rec["K"] = json.loads(rec["K"])
    rec["message"] = rec.get("message") or ""
    rec.setdefault("result", None)
    return rec


def key_of(rec: Mapping[str, Any]) -> Key:
    """The identity of a row (see :attr:`Task.key`)."""
    return (rec["file"], rec["problem_sha256"], rec["mode"], float(rec["r1"]), float(rec["r2"]))


def parse_csv_text(text: str) -> tuple[list[str], list[dict[str, str]]]:
    """Header and complete rows of a sweep CSV (a row with the wrong number of cells is dropped)."""
    reader = csv.reader(io.StringIO(text))
    header = next(reader, [])
    rows = [dict(zip(header, r, strict=True)) for r in reader if len(r) == len(header) and header]
    return header, rows


# ---------------------------------------------------------------------------
# Output: CSV + journal + results.json, under a lock
# ---------------------------------------------------------------------------


def _truncate_partial_line(path: Path) -> bytes:
    """Read ``path``; if its last line has no newline (a write cut by a kill), cut it off the file."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        end = data.rfind(b"\n") + 1
        with open(path, "r+b") as fh:
            fh.truncate(end)
            fh.flush()
            os.fsync(fh.fileno())
        data = data[:end]
    return data


class SweepOutput:
    """The files of a sweep: ``results.csv`` (the checkpoint), ``results.jsonl``, ``results.json``.

    Every finished row is appended as one line to the journal (``.jsonl``: the full record) and
    then to the CSV, each flushed and fsynced, so a kill at any point leaves at most one
    incomplete last line (cut off on ``--resume``).  A lock (``results.csv.lock``, ``flock``)
    makes a second sweep on the same output refuse.  :meth:`finish` rewrites the CSV in task
    order (atomically) and writes ``results.json`` (all records and a summary).

    Parameters
    ----------
    path
        The CSV file.
    columns
        The CSV header; a resumed CSV must have the same.
    settings
        The options that change the numbers (solver, margin, gamma); a resumed sweep must
        have the same.
    resume
        Keep the rows of an existing CSV and skip them.
    overwrite
        Start again even if the CSV exists (without ``resume`` or ``overwrite``, an existing
        non-empty CSV is an error, so that nothing is lost by mistake).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        columns: Sequence[str],
        settings: Mapping[str, Any],
        *,
        resume: bool = False,
        overwrite: bool = False,
    ) -> None:
        self.csv = Path(path)
        self.json = self.csv.with_suffix(".json")
        self.journal = self.csv.with_suffix(".jsonl")
        self.lockfile = self.csv.with_name(self.csv.name + ".lock")
        if self.csv.suffix in (".json", ".jsonl"):
            raise DelaysynError("must not end with .json or .jsonl (use e.g. results.csv)", field="--output")
        self.columns, self.settings = tuple(columns), dict(settings)
        self.resume, self.overwrite = resume, overwrite
        self._lock_fd: int | None = None
        self._csv_fd: int | None = None
        self._journal_fd: int | None = None

    # -- lock -------------------------------------------------------------------
    def _acquire(self) -> None:
        import fcntl

        self.csv.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.lockfile, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = os.read(fd, 64).decode(errors="replace").strip() or "?"
                os.close(fd)
                raise DelaysynError(
                    f"is in use by another sweep (pid {holder}; lock {self.lockfile.name}): "
                    "wait for it to finish or choose another -o",
                    file=str(self.csv),
                ) from None
            try:  # the previous holder may have removed the file between our open and our flock
                same = os.path.samestat(os.fstat(fd), os.stat(self.lockfile))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._lock_fd = fd

    def _release(self) -> None:
        if self._lock_fd is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.lockfile)
            os.close(self._lock_fd)
            self._lock_fd = None

    # -- open / append / finish ----------------------------------------------------
    def open(self) -> dict[Key, dict[str, Any]]:
        """Take the lock and prepare the files; return the finished rows of an earlier run (by key)."""
        self._acquire()
        try:
            done = self._prepare()
        except BaseException:
            self._release()
            raise
        flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT
        self._csv_fd = os.open(self.csv, flags, 0o644)
        self._journal_fd = os.open(self.journal, flags, 0o644)
        return done

    def _prepare(self) -> dict[Key, dict[str, Any]]:
        exists = self.csv.exists() and self.csv.stat().st_size > 0
        if exists and not self.resume and not self.overwrite:
            raise DelaysynError(
                "exists: use --resume to continue that sweep or --overwrite to start again",
                file=str(self.csv),
            )
        header_line = csv_line(self.columns, {c: c for c in self.columns})
        if not (exists and self.resume):  # in this order, so that a kill in between leaves an empty CSV
            self._write_fresh(self.csv, "")
            self.json.unlink(missing_ok=True)
            self._write_fresh(self.journal, json.dumps({"kind": "settings", **self.settings}) + "\n")
            self._write_fresh(self.csv, header_line)
            return {}
        header, rows = parse_csv_text(_truncate_partial_line(self.csv).decode("utf-8"))
        if not header:  # killed while writing the header
            self._write_fresh(self.csv, header_line)
        elif tuple(header) != self.columns:
            raise DelaysynError(
                f"has the columns {','.join(header)}, this sweep writes {','.join(self.columns)} "
                "(another --mode?): use another -o or --overwrite",
                file=str(self.csv),
            )
        records = self._read_journal()
        done = {}
        for row in rows:
            rec = record_from_csv(row)
            key = key_of(rec)
            done[key] = records.get(key, rec)
        return done

    def _read_journal(self) -> dict[Key, dict[str, Any]]:
        if not self.journal.exists():
            self._write_fresh(self.journal, json.dumps({"kind": "settings", **self.settings}) + "\n")
            return {}
        out: dict[Key, dict[str, Any]] = {}
        lines = _truncate_partial_line(self.journal).decode("utf-8").splitlines()
        for line in lines:
            try:
                item = json.loads(line)
            except json.JSONDecodeError:
                continue
            if item.get("kind") == "settings":
                saved = {k: v for k, v in item.items() if k != "kind"}
                for k in sorted(set(saved) | set(self.settings)):
                    if saved.get(k) != self.settings.get(k):
                        raise DelaysynError(
                            f"was written with {k} = {saved.get(k)!r}, this sweep has "
                            f"{self.settings.get(k)!r}: "
                            "use the same options, another -o or --overwrite",
                            file=str(self.csv),
                        )
            elif item.get("kind") == "row":
                rec = item["row"]
                out[key_of(rec)] = rec
        if not lines:
            self._write_fresh(self.journal, json.dumps({"kind": "settings", **self.settings}) + "\n")
        return out

    @staticmethod
    def _write_fresh(path: Path, text: str) -> None:
        with open(path, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())

    @staticmethod
    def _append(fd: int, text: str) -> None:
        data = text.encode("utf-8")
        while data:
            data = data[os.write(fd, data) :]
        os.fsync(fd)

    def append(self, record: Mapping[str, Any]) -> None:
        """Write one finished row: its journal line, then its CSV line (each fsynced)."""
        from delaysyn.results import jsonable

        if self._csv_fd is None or self._journal_fd is None:
            raise RuntimeError("SweepOutput.append before open")
        line = json.dumps({"kind": "row", "row": jsonable(dict(record))}, allow_nan=False)
        self._append(self._journal_fd, line + "\n")
        self._append(self._csv_fd, csv_line(self.columns, record))

    def finish(self, records: Sequence[Mapping[str, Any]], report: Mapping[str, Any]) -> None:
        """Rewrite the CSV with ``records`` (in this order, atomically) and write ``results.json``."""
        from delaysyn.results import write_json

        text = csv_line(self.columns, {c: c for c in self.columns})
        text += "".join(csv_line(self.columns, r) for r in records)
        tmp = self.csv.with_name(self.csv.name + ".tmp")
        self._write_fresh(tmp, text)
        os.replace(tmp, self.csv)
        write_json(self.json, {**report, "rows": list(records)})

    def close(self) -> None:
        """Close the files and release the lock."""
        for name in ("_csv_fd", "_journal_fd"):
            fd = getattr(self, name)
            if fd is not None:
                os.close(fd)
                setattr(self, name, None)
        self._release()

    def __enter__(self) -> SweepOutput:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------
# Summary (pure)
# ---------------------------------------------------------------------------


def _where(rec: Mapping[str, Any]) -> dict[str, Any]:
    return {"problem": rec["problem"], "r1": rec["r1"], "r2": rec["r2"]}


def _summary_of(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    cert = [r for r in records if r["status"] == "certified"]
    with_gamma = [r for r in cert if r.get("gamma") is not None]
    best = min(with_gamma, key=lambda r: r["gamma"], default=None)
    worst = max(with_gamma, key=lambda r: r["gamma"], default=None)
    widest = max(cert, key=lambda r: (r["r2"] - r["r1"], r["r2"]), default=None)
    return {
        "total": len(records),
        "certified": len(cert),
        "statuses": dict(Counter(r["status"] for r in records)),
        "best_gamma": None if best is None else {"gamma": best["gamma"], **_where(best)},
        "worst_gamma": None if worst is None else {"gamma": worst["gamma"], **_where(worst)},
        "largest_certified_interval": None
        if widest is None
        else {"width": _round(widest["r2"] - widest["r1"]), **_where(widest)},
    }


def summarise(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """certified/total, the best and worst certified gamma and the widest certified interval.

    Returns
    -------
    dict
        The overall summary, with ``problems``: the same per problem name.
    """
    by_problem: dict[str, list[Mapping[str, Any]]] = {}
    for r in records:
        by_problem.setdefault(r["problem"], []).append(r)
    return {**_summary_of(records), "problems": {k: _summary_of(v) for k, v in by_problem.items()}}


# ---------------------------------------------------------------------------
# The session: executor + output + finished rows + progress
# ---------------------------------------------------------------------------

Progress = Callable[[str, Mapping[str, Any] | None, int, int | None], None]


class SweepSession:
    """Run tasks through an executor, skipping finished rows and writing each new one as it finishes.

    Parameters
    ----------
    executor
        :class:`InProcess`, :class:`LocalPool` or :class:`DaskExecutor` (any object with
        ``run(tasks)`` yielding ``(index, record)``).
    output
        Where rows go (None: nowhere; the records are still returned).
    progress
        Called as ``progress(event, record, done, total)`` with event ``"start"`` (record None)
        and ``"row"``; ``total`` is None while a search does not know it.
    """

    def __init__(self, executor: Any, output: SweepOutput | None = None, progress: Progress | None = None):
        self.executor, self.output, self.progress = executor, output, progress
        self.done: dict[Key, dict[str, Any]] = output.open() if output is not None else {}
        self.resumed = len(self.done)
        self.order: dict[Key, None] = {}
        self.computed = 0
        self.started = time.perf_counter()

    def run(
        self, tasks: Sequence[Task], *, search: bool = False, of: int | None = None
    ) -> list[dict[str, Any]]:
        """The records of ``tasks`` in their order; only the rows not finished before are computed.

        With ``search`` (the points of a search, whose number is not known in advance) the
        progress callback gets ``total = None`` and counts every point evaluated so far.  With
        ``of`` (one round of a sweep of ``of`` rows, :func:`run_chained`) it counts every
        finished row of the session.
        """
        unique = list({t.key: t for t in tasks}.values())
        for t in unique:
            self.order[t.key] = None
        todo = [t for t in unique if t.key not in self.done]
        if search:
            total, count = None, len(self.order) - len(todo)
        elif of is not None:
            total, count = of, sum(k in self.done for k in self.order)
        else:
            total, count = len(unique), len(unique) - len(todo)
        if self.progress:
            self.progress("start", None, count, total)
        for i, rec in self.executor.run(todo):
            self.done[todo[i].key] = rec
            self.computed += 1
            count += 1
            if self.output is not None:
                self.output.append(rec)
            if self.progress:
                self.progress("row", rec, count, total)
        return [self.done[t.key] for t in tasks]

    def records(self) -> list[dict[str, Any]]:
        """Every finished record: this session's tasks in order, then rows of earlier runs not asked again."""
        keys = [k for k in self.order if k in self.done] + [k for k in self.done if k not in self.order]
        return [self.done[k] for k in keys]

    def report(self, settings: Mapping[str, Any], **extra: Any) -> dict[str, Any]:
        """The ``results.json`` content (without the rows): settings, timing and the summary."""
        from delaysyn import __version__

        wall = time.perf_counter() - self.started
        return {
            "delaysyn": __version__,
            "settings": dict(settings),
            "workers": getattr(self.executor, "workers", None),
            "rows_computed": self.computed,
            "rows_resumed": self.resumed,
            "wall_s": wall,
            "rows_per_s": self.computed / wall if wall > 0 else None,
            "summary": summarise(self.records()),
            **extra,
        }

    def finish(self, settings: Mapping[str, Any], **extra: Any) -> dict[str, Any]:
        """Write the final CSV and ``results.json`` (if there is an output); return the report."""
        report = self.report(settings, **extra)
        if self.output is not None:
            self.output.finish(self.records(), report)
        return report

    def close(self) -> None:
        """Release the output's lock (the executor belongs to the caller)."""
        if self.output is not None:
            self.output.close()


# ---------------------------------------------------------------------------
# The largest certified r2 (or width): bracketing and bisection (pure)
# ---------------------------------------------------------------------------


@dataclass
class SearchResult:
    """The outcome of :func:`search_largest`.

    Attributes
    ----------
    best
        The largest parameter found certified (a point that was actually certified), or None.
    failed
        The smallest parameter above ``best`` found not certified; None when every point up
        to the limit was certified.  With a monotone predicate the answer lies in
        ``[best, failed)`` and ``failed - best <= tol``.
    solves, rounds
        The number of points evaluated, and of batches (rounds) they were evaluated in.
    points
        ``(parameter, certified)`` in the order they were evaluated.
    reason
        ``bracketed``, ``limit`` (certified up to the limit) or ``floor`` (not even the
        smallest parameter is certified).
    """

    best: float | None
    failed: float | None
    tol: float
    solves: int
    rounds: int
    points: list[tuple[float, bool]]
    reason: str


def search_largest(
    check: Callable[[list[float]], list[bool]],
    *,
    floor: float,
    start: float,
    step: float,
    limit: float,
    tol: float,
    batch: int = 1,
    max_rounds: int = 200,
) -> SearchResult:
    """The largest ``t`` in ``[floor, limit]`` with ``check(t)`` true, for a monotone ``check``.

    Bracketing: ``start, start + step, start + 3 step, ...`` (the step doubles) until a point
    fails or ``limit`` is reached; if ``start`` itself fails, ``floor`` is tried.  Then
    bisection of ``[last good, first bad]`` until it is at most ``tol`` wide.  With
    ``batch = k > 1`` each round evaluates ``k`` points at once (k-section), for ``k``
    workers.  Every reported ``best`` is a point where ``check`` returned True.

    Parameters
    ----------
    check
        Evaluates a list of parameters; returns one bool each.
    floor, start, step, limit, tol
        The smallest parameter, the first guess, the first bracketing step, the largest
        parameter and the final bracket width (all > 0 except ``floor``).
    batch
        Points per round.
    max_rounds
        A guard against a non-terminating search.

    Examples
    --------
    >>> r = search_largest(lambda ts: [t <= 1.2345 for t in ts], floor=0, start=0.5, step=0.1,
    ...                    limit=10, tol=1e-3)
    >>> r.best <= 1.2345 < r.failed, r.failed - r.best <= 1e-3
    (True, True)
    """
    if not (tol > 0 and step > 0 and batch >= 1 and floor <= start <= limit):
        raise DelaysynError(
            f"needs tol > 0, step > 0 and floor <= start <= limit (got tol {tol:g}, step {step:g}, "
            f"floor {floor:g}, start {start:g}, limit {limit:g})",
            field="search",
        )
    seen: dict[float, bool] = {}
    order: list[tuple[float, bool]] = []
    rounds = 0

    def evaluate(points: list[float]) -> None:
        nonlocal rounds
        new = [p for p in dict.fromkeys(_round(p) for p in points) if p not in seen]
        if not new:
            return
        if rounds >= max_rounds:
            raise DelaysynError(f"did not converge in {max_rounds} rounds", field="search")
        rounds += 1
        for p, ok in zip(new, check(new), strict=True):
            seen[p] = bool(ok)
            order.append((p, bool(ok)))

    def bracket() -> tuple[float | None, float | None]:
        bad = [p for p, ok in seen.items() if not ok]
        hi = min(bad) if bad else None
        good = [p for p, ok in seen.items() if ok and (hi is None or p < hi)]
        return (max(good) if good else None), hi

    def result(best: float | None, failed: float | None, reason: str) -> SearchResult:
        return SearchResult(best, failed, tol, len(order), rounds, order, reason)

    t, s = _round(start), step
    while True:  # bracketing upwards
        pts: list[float] = []
        while len(pts) < batch and t < limit:
            pts.append(t)
            t, s = _round(t + s), 2 * s
        if len(pts) < batch:
            pts.append(_round(limit))
        evaluate(pts)
        lo, hi = bracket()
        if hi is not None:
            break
        if max(seen) >= limit:
            return result(lo, None, "limit")
    if lo is None:
        evaluate([floor])
        if not seen[_round(floor)]:
            return result(None, _round(floor), "floor")
        lo = _round(floor)
    while hi - lo > tol:  # bisection (k-section)
        evaluate([lo + (hi - lo) * j / (batch + 1) for j in range(1, batch + 1)])
        inside = {p: ok for p, ok in seen.items() if lo < p < hi}
        bad = [p for p, ok in inside.items() if not ok]
        hi = min(bad, default=hi)
        lo = max((p for p, ok in inside.items() if ok and p < hi), default=lo)
        if not inside:  # the bracket cannot be split at this precision
            break
    return result(lo, hi, "bracketed")


def certified_within(rec: Mapping[str, Any], gamma_max: float | None) -> bool:
    """True for a certified row (with ``gamma <= gamma_max`` when a bound is given)."""
    if rec["status"] != "certified":
        return False
    return gamma_max is None or (rec.get("gamma") is not None and rec["gamma"] <= gamma_max)


@dataclass(frozen=True)
class SearchSpec:
    """What to search: ``kind`` ``max_r2`` (r2 at fixed ``r1 = at``) or ``max_width`` (around ``at``)."""

    kind: str
    at: float
    tol: float = 1e-3
    step: float = 0.1
    start: float | None = None
    limit: float | None = None
    gamma_max: float | None = None

    def interval(self, t: float) -> Interval:
        """The delay interval of parameter ``t`` (r2, or the width)."""
        if self.kind == "max_r2":
            return (_round(self.at), _round(t))
        return (_round(max(self.at - t / 2, 0.0)), _round(self.at + t / 2))

    def bounds(self, r1: float, r2: float) -> tuple[float, float, float]:
        """``(floor, start, limit)`` given the problem's own delay [r1, r2]."""
        if self.kind == "max_r2":
            floor = self.at if self.at > 0 else min(self.tol, self.step)
            start = self.start if self.start is not None else (r2 if r2 > self.at else self.at + self.step)
            limit = self.limit if self.limit is not None else max(100.0, 2 * start)
        else:
            if self.at <= 0:
                raise DelaysynError(f"the centre must be > 0 (got {self.at:g})", field="--centre")
            floor, limit = 0.0, (self.limit if self.limit is not None else 2 * self.at)
            start = self.start if self.start is not None else min(self.step, limit)
            limit = min(limit, 2 * self.at)
        return _round(floor), _round(max(min(start, limit), floor)), _round(limit)


def run_search(
    session: SweepSession,
    spec: SearchSpec,
    make: Callable[[list[Interval]], list[Task]],
    delay: Interval,
    batch: int = 1,
) -> dict[str, Any]:
    """Search the largest certified r2 (or width) of one problem through ``session``.

    Parameters
    ----------
    session
        Runs the solves (finished rows of a resumed output are not solved again).
    spec
        The search.
    make
        Intervals -> tasks of the problem.
    delay
        The problem's own ``(r1, r2)`` (the default start).
    batch
        Points per round (the number of workers).

    Returns
    -------
    dict
        ``kind, at, best, best_interval, gamma, failed, failed_interval, tol, solves, rounds,
        reason, gamma_max, wall_s``, plus ``problem``.
    """
    t0 = time.perf_counter()
    by_t: dict[float, dict[str, Any]] = {}

    def check(ts: list[float]) -> list[bool]:
        tasks = [_with_start(t, by_t, spec) for t in make([spec.interval(t) for t in ts])]
        recs = session.run(tasks, search=True)
        by_t.update(zip(ts, recs, strict=True))
        return [certified_within(r, spec.gamma_max) for r in recs]

    floor, start, limit = spec.bounds(*delay)
    res = search_largest(
        check, floor=floor, start=start, step=spec.step, limit=limit, tol=spec.tol, batch=max(1, batch)
    )
    best = by_t.get(res.best) if res.best is not None else None
    return {
        "kind": spec.kind,
        "at": spec.at,
        "best": res.best,
        "best_interval": None if res.best is None else list(spec.interval(res.best)),
        "gamma": None if best is None else best.get("gamma"),
        "K": None if best is None else best.get("K"),
        "failed": res.failed,
        "failed_interval": None if res.failed is None else list(spec.interval(res.failed)),
        "tol": spec.tol,
        "solves": res.solves,
        "rounds": res.rounds,
        "reason": res.reason,
        "gamma_max": spec.gamma_max,
        "points": [{"t": t, "certified": ok} for t, ok in res.points],
        "wall_s": time.perf_counter() - t0,
    }


def _with_start(task: Task, by_t: Mapping[float, Mapping[str, Any]], spec: SearchSpec) -> Task:
    """A synthesis task with the certified gain of the largest certified parameter so far as a start.

    The gain found at one r2 (or width) is where the synthesis at the next one starts
    (``start_gains`` of :func:`delaysyn.synthesis.synthesise`); an analysis task is unchanged.
    """
    import dataclasses

    if task.mode != "synthesise":
        return task
    good = [t for t, r in by_t.items() if certified_within(r, spec.gamma_max) and r.get("K") is not None]
    if not good:
        return task
    K = by_t[max(good)]["K"]
    return dataclasses.replace(task, options={**task.options, "start_gains": [K]})


def run_chained(session: SweepSession, tasks: Sequence[Task]) -> list[dict[str, Any]]:
    """Synthesis rows in rounds, so that the gain found at one r2 is a start for the next.

    The rows of each chain (one file and r1) run by increasing r2, each synthesis given the
    certified gain of the row before it (``start_gains``); the chains run side by side, one row
    of each per round.  Analysis rows are unchanged.  Returns the records in the order of ``tasks``.
    """
    import dataclasses

    chains: dict[tuple[str, str, float], list[Task]] = {}
    for t in {t.key: t for t in tasks}.values():
        chains.setdefault((t.file, t.sha256, t.r1), []).append(t)
    for chain in chains.values():
        chain.sort(key=lambda t: t.r2)
    session.order.update(dict.fromkeys(t.key for t in tasks))  # the output keeps the sweep's order
    total = sum(len(c) for c in chains.values())
    gains: dict[tuple[str, str, float], Any] = {}
    for k in range(max((len(c) for c in chains.values()), default=0)):
        batch = []
        for name, chain in chains.items():
            if k < len(chain):
                t, K = chain[k], gains.get(name)
                use = K is not None and t.mode == "synthesise"
                batch.append(dataclasses.replace(t, options={**t.options, "start_gains": [K]}) if use else t)
        for t, rec in zip(batch, session.run(batch, of=total), strict=True):
            if rec["status"] == "certified" and rec.get("K") is not None:
                gains[(t.file, t.sha256, t.r1)] = rec["K"]
    return [session.done[t.key] for t in tasks]

