"""A sweep row: the typed record :class:`SweepRow`, its dict (JSON) form and its CSV line.

Executors, the session and the output pass rows as dicts (:meth:`SweepRow.to_dict`, the form
that crosses process boundaries and goes into the JSON report); :meth:`SweepRow.from_dict`
and :meth:`SweepRow.from_csv` read them back and reject a malformed one with a ``ValueError``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from delaysyn.status import Status
from delaysyn.sweep.tasks import Key, Task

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
#: Fields written only when known (facts about the worker that computed the row).
_OPTIONAL = ("load_s", "pid")
_FLOATS = ("r1", "r2", "gamma", "solve_time_s", "total_time_s", "load_s")
_INTS = ("n_vars", "lmi_size", "attempts", "pid")


@dataclass(frozen=True)
class SweepRow:
    """One row of a sweep: the CSV fields, the worker's facts and the full result.

    Attributes
    ----------
    problem, r1, r2, mode, file, problem_sha256
        What was computed (``file`` and ``problem_sha256`` as in :class:`Task`).
    status
        The verdict (:class:`~delaysyn.status.Status`).
    gamma, solve_time_s, total_time_s, n_vars, lmi_size, K, message
        The CSV fields (``K`` for synthesised rows).
    attempts
        How many times the row was started (a dead worker's row is started again).
    result
        The full JSON of the analysis or the synthesis (None when not known).
    load_s, pid
        The time to parse the problem and the worker's process id (None: not known).
    """

    problem: str
    r1: float
    r2: float
    status: Status
    mode: str
    file: str
    problem_sha256: str
    gamma: float | None = None
    solve_time_s: float | None = None
    total_time_s: float | None = None
    n_vars: int | None = None
    lmi_size: int | None = None
    K: list[list[float]] | None = None
    message: str = ""
    attempts: int = 1
    result: dict[str, Any] | None = None
    load_s: float | None = None
    pid: int | None = None

    @classmethod
    def for_task(cls, task: Task, status: Status, message: str = "") -> SweepRow:
        """The row of ``task`` before anything is computed, with ``status`` and ``message``."""
        return cls(
            problem=task.name,
            r1=task.r1,
            r2=task.r2,
            status=Status(status),
            mode=task.mode,
            file=task.file,
            problem_sha256=task.sha256,
            message=message,
        )

    def to_dict(self) -> dict[str, Any]:
        """The record: every field in the order of :data:`COLUMNS` (``K`` after ``lmi_size``),
        then ``attempts``, ``result`` and the known ones of ``load_s``, ``pid``."""
        out = {k: getattr(self, k) for k in _DICT_ORDER}
        out.update({k: getattr(self, k) for k in _OPTIONAL if getattr(self, k) is not None})
        return out

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]) -> SweepRow:
        """The row of a record; a ``ValueError`` names the first missing or malformed field."""
        if not isinstance(record, Mapping):
            raise ValueError(f"a row must be a JSON object, not {type(record).__name__}")
        names = {f.name for f in fields(cls)}
        values = {k: v for k, v in record.items() if k in names}
        for k in ("problem", "r1", "r2", "status", "mode", "file", "problem_sha256"):
            if values.get(k) is None:
                raise ValueError(f"the field {k} is missing")
        return cls(**{k: _checked(k, v) for k, v in values.items()})

    @classmethod
    def from_csv(cls, row: Mapping[str, str]) -> SweepRow:
        """The row of a CSV line of an earlier run (``result`` None: the full JSON is in the journal)."""
        values: dict[str, Any] = {k: (v if v != "" else None) for k, v in row.items()}
        if values.get("K") is not None:
            try:
                values["K"] = json.loads(values["K"])
            except json.JSONDecodeError:
                raise ValueError("K is not a JSON matrix") from None
        values["message"] = values.get("message") or ""
        return cls.from_dict(values)

    @property
    def key(self) -> Key:
        """The identity of the row (see :attr:`Task.key`)."""
        return (self.file, self.problem_sha256, self.mode, self.r1, self.r2)


_DICT_ORDER = (*COLUMNS[:9], "K", *COLUMNS[9:], "attempts", "result")


def _checked(name: str, value: Any) -> Any:
    """``value`` converted to the type of field ``name``; a ``ValueError`` if it is not one."""
    if value is None:
        return None
    try:
        if name in _FLOATS:
            if isinstance(value, bool):
                raise ValueError
            return float(value)
        if name in _INTS:
            if isinstance(value, bool | float):
                raise ValueError
            return int(value)
        if name == "status":
            return Status(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not valid") from None
    if name == "K" and not _is_matrix(value):
        raise ValueError("K is not a matrix")
    if name == "result" and not isinstance(value, dict):
        raise ValueError("result is not a JSON object")
    if name in ("problem", "mode", "file", "problem_sha256", "message") and not isinstance(value, str):
        raise ValueError(f"{name} = {value!r} is not a string")
    return value


def _is_matrix(value: Any) -> bool:
    if not isinstance(value, list) or not all(isinstance(r, list) for r in value):
        return False
    return all(isinstance(x, int | float) and not isinstance(x, bool) for r in value for x in r)


def base_record(task: Task) -> dict[str, Any]:
    """The fields of a row known before it is computed (status ``error`` until a result sets it)."""
    return SweepRow.for_task(task, Status.ERROR).to_dict()


def error_record(
    task: Task, exc: BaseException | str, prefix: str = "", status: Status = Status.ERROR
) -> dict[str, Any]:
    """A row with the exception's message: ``error`` (a bug, or input that cannot be analysed),
    or ``status`` (``solver_error`` for a worker process that died)."""
    text = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
    return SweepRow.for_task(task, status, f"{prefix}{text}").to_dict()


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
    """A record from a CSV row of an earlier run: the row's own fields, then ``result`` (None).

    Raises a ``ValueError`` for a malformed row (see :meth:`SweepRow.from_csv`).
    """
    full = SweepRow.from_csv(row).to_dict()
    rec = {k: full[k] for k in row if k in full}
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
