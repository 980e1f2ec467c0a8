"""Where the rows are computed: this process, local worker processes or a Dask cluster.

Every executor has ``run(tasks)``, yielding ``(index, record)`` as rows finish, and
``close()``.  :class:`InProcess` computes in this process, :class:`LocalPool` in spawned
processes (BLAS pinned to one thread; a worker that dies is retried once, then recorded) and
:class:`DaskExecutor` on an existing Dask distributed cluster.  Each worker owns its
:class:`~delaysyn.sweeps.worker.ProblemCache`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections import Counter, deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from delaysyn.errors import DelaysynError
from delaysyn.status import Status
from delaysyn.sweeps.rows import error_record
from delaysyn.sweeps.tasks import Task
from delaysyn.sweeps.worker import ProblemCache, Runner, run_task, safe_run

#: Environment variables that set the number of BLAS / OpenMP threads of a worker process.
BLAS_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def cap_workers(workers: int, *, oversubscribe: bool = False) -> tuple[int, str | None]:
    """``workers`` capped at :func:`default_workers` (unless ``oversubscribe``), and a note if capped.

    Examples
    --------
    >>> cap_workers(0)
    (0, None)
    """
    cores = default_workers()
    if oversubscribe or workers <= cores:
        return workers, None
    note = (
        f"note: --workers {workers} is more than the {cores} cores here: using {cores} "
        f"(--oversubscribe to keep {workers})"
    )
    return cores, note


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
        self.cache: ProblemCache | bool = ProblemCache() if reuse else False

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[int, dict[str, Any]]]:
        """Yield ``(index, record)`` for each task, in order."""
        for i, task in enumerate(tasks):
            yield i, safe_run(self.runner, task, self.cache)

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
    cache: ProblemCache | bool = ProblemCache() if reuse else False
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        _, task = msg
        rec = safe_run(runner, task, cache)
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
        died = f"the worker process died (exit code {code}) on each of {attempts[i]} attempts"
        rec = error_record(tasks[i], died, status=Status.SOLVER_ERROR)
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

        futures = [self.client.submit(_dask_run, self.runner, t, self.reuse, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                i = index[fut.key]
                try:
                    rec = fut.result()
                except Exception as exc:  # KilledWorker and the like
                    rec = error_record(tasks[i], exc, "the Dask task failed: ", Status.SOLVER_ERROR)
                yield i, rec
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        """Disconnect from the scheduler (the cluster keeps running)."""
        self.client.close()


def _dask_run(runner: Runner, task: Task, reuse: bool) -> dict[str, Any]:
    """``runner(task, cache)`` on a Dask worker, with the :class:`ProblemCache` that worker owns."""
    from distributed import get_worker

    cache: ProblemCache | bool = False
    if reuse:
        worker = get_worker()
        cache = getattr(worker, "_delaysyn_problems", None) or ProblemCache()
        worker._delaysyn_problems = cache  # type: ignore[attr-defined]
    return runner(task, cache)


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
