"""Sweeps over delay intervals: grids, the largest certified delay, executors and resumable output.

A sweep runs Theorem 1 (``analyse``) or Theorem 2 + Algorithm 1 (``synthesise``) on many
``(problem file, [r1, r2])`` pairs.  One idea per module, pure where possible:

* :mod:`~delaysyn.sweeps.grid` (pure): :func:`parse_values` (``"0.8:1.32:0.04"``,
  ``"0.8,1,1.2"``), :func:`parse_intervals` (``"0.98,1.25;1,1.23"``), :func:`grid`
  (``r2 = r1 + width`` or a full ``r1 x r2`` grid with ``r2 >= r1``) and
  :func:`section_options` (the problem file's ``sweep:``).
* :mod:`~delaysyn.sweeps.tasks`: a :class:`Task` carries the YAML text, the interval and the
  options; its :attr:`Task.key` is the row's identity.
* :mod:`~delaysyn.sweeps.rows`: the typed row :class:`SweepRow`, its dict (JSON) form and its
  CSV line (the same columns in every mode: ``gamma_lower`` and the gain's cells ``K_i_j``).
* :mod:`~delaysyn.sweeps.worker`: :func:`run_task` computes one row and never raises, with the
  parsed problems kept in the worker's own :class:`ProblemCache`.
* :mod:`~delaysyn.sweeps.executors`: :class:`InProcess`, :class:`LocalPool` (spawned processes,
  BLAS pinned to one thread, a dead worker retried once) and :class:`DaskExecutor`.
* :mod:`~delaysyn.sweeps.output`: :class:`SweepOutput` appends and fsyncs one CSV line (and one
  journal line) per finished row under a lock, recovers from a kill at any point and writes the
  JSON report; no output or side file may be an input, and a side file another output wrote is
  never replaced without ``overwrite``.
* :mod:`~delaysyn.sweeps.checkpoint`: reading an earlier run for ``--resume``: the settings and
  the key beside every CSV row, damaged lines skipped and reported.
* :mod:`~delaysyn.sweeps.summary` (pure): :func:`summarise`.
* :mod:`~delaysyn.sweeps.session`: :class:`SweepSession` runs tasks through an executor, skips
  finished rows and reports each new row to a progress callback; :func:`run_chained` passes the
  gain found at one r2 to the next.
* :mod:`~delaysyn.sweeps.search` (pure search, then its driver): :func:`search_largest`,
  bracketing then bisection (k-section with k workers) of a monotone predicate;
  :func:`run_search` uses it for the largest r2 or width.

See ``docs/sweep.md`` for the file formats and the command line.
"""

from __future__ import annotations

from delaysyn.sweeps.checkpoint import STAMP_COLUMNS, row_key, settings_text
from delaysyn.sweeps.executors import (
    BLAS_ENV,
    DaskExecutor,
    InProcess,
    LocalPool,
    blas_env,
    cap_workers,
    default_workers,
    make_executor,
)
from delaysyn.sweeps.grid import (
    DIGITS,
    MAX_INTERVALS,
    MODES,
    SECTION_KEYS,
    Interval,
    check_interval,
    grid,
    intervals_from,
    parse_intervals,
    parse_values,
    round_delay,
    section_options,
)
from delaysyn.sweeps.output import SIDE_SUFFIXES, SweepOutput
from delaysyn.sweeps.rows import (
    COLUMNS,
    SweepRow,
    base_record,
    cell,
    columns_for,
    csv_line,
    error_record,
    gain_columns,
    gain_from_cells,
    key_of,
    parse_csv_text,
    record_from_csv,
)
from delaysyn.sweeps.search import (
    MAX_SEARCH_DELAY,
    MIN_SEARCH_STEP,
    SEARCH_BOUNDS,
    SearchResult,
    SearchSpec,
    certified_within,
    run_search,
    search_largest,
)
from delaysyn.sweeps.session import Progress, SweepSession, run_chained
from delaysyn.sweeps.summary import summarise
from delaysyn.sweeps.tasks import Key, Task, make_tasks
from delaysyn.sweeps.worker import ProblemCache, Runner, is_bad_input, run_task, safe_run, without_status

__all__ = [
    "BLAS_ENV",
    "COLUMNS",
    "DIGITS",
    "MAX_INTERVALS",
    "MAX_SEARCH_DELAY",
    "MIN_SEARCH_STEP",
    "MODES",
    "SEARCH_BOUNDS",
    "SECTION_KEYS",
    "SIDE_SUFFIXES",
    "STAMP_COLUMNS",
    "DaskExecutor",
    "InProcess",
    "Interval",
    "Key",
    "LocalPool",
    "ProblemCache",
    "Progress",
    "Runner",
    "SearchResult",
    "SearchSpec",
    "SweepOutput",
    "SweepRow",
    "SweepSession",
    "Task",
    "base_record",
    "blas_env",
    "cap_workers",
    "cell",
    "certified_within",
    "check_interval",
    "columns_for",
    "csv_line",
    "default_workers",
    "error_record",
    "gain_columns",
    "gain_from_cells",
    "grid",
    "intervals_from",
    "is_bad_input",
    "key_of",
    "make_executor",
    "make_tasks",
    "parse_csv_text",
    "parse_intervals",
    "parse_values",
    "record_from_csv",
    "round_delay",
    "row_key",
    "run_chained",
    "run_search",
    "run_task",
    "safe_run",
    "search_largest",
    "section_options",
    "settings_text",
    "summarise",
    "without_status",
]
