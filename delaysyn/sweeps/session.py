"""The driver of a sweep: tasks through an executor, finished rows skipped, new rows written."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from delaysyn.errors import DelaysynError
from delaysyn.sweeps.output import SweepOutput
from delaysyn.sweeps.summary import summarise
from delaysyn.sweeps.tasks import Key, Task

#: ``progress(event, record, done, total)``: see :class:`SweepSession`.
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

        Raises
        ------
        DelaysynError
            When a row reports ``bad_input`` (an option wrong for every row); it is not recorded.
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
            if rec.get("bad_input"):  # an option wrong for every row: stop, record nothing
                raise DelaysynError(rec["bad_input"])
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
        """The JSON report (``NAME.json``) (without the rows): settings, timing and the summary."""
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
        """Write the final CSV and ``NAME.json`` (if there is an output); return the report."""
        report = self.report(settings, **extra)
        if self.output is not None:
            self.output.finish(self.records(), report)
        return report

    def close(self) -> None:
        """Release the output's lock (the executor belongs to the caller)."""
        if self.output is not None:
            self.output.close()


def run_chained(session: SweepSession, tasks: Sequence[Task]) -> list[dict[str, Any]]:
    """Synthesis rows in rounds, so that the gain found at one r2 is a start for the next.

    The rows of each chain (one file and r1) run by increasing r2, each synthesis given the
    certified gain of the row before it (``start_gains``); the chains run side by side, one row
    of each per round.  Analysis rows are unchanged.  Returns the records in the order of ``tasks``.
    """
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
