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
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from delaysyn.status import Status
from delaysyn.sweeps.tasks import Key, Task

#: CSV columns, in order, in every mode; the gain's cells ``K_i_j`` (:func:`gain_columns`) follow.
COLUMNS = (
    "problem",
    "r1",
    "r2",
    "status",
    "gamma",
    "gamma_lower",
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
_OPTIONAL = ("load_s", "pid", "bad_input")
_FLOATS = ("r1", "r2", "gamma", "gamma_lower", "solve_time_s", "total_time_s", "load_s")
_GAIN_CELL = re.compile(r"K_(\d+)_(\d+)")
_STRINGS = ("problem", "mode", "file", "problem_sha256", "message", "bad_input")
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
    gamma, gamma_lower, solve_time_s, total_time_s, n_vars, lmi_size, message
        The CSV fields (``gamma_lower``: the constant-delay lower bound, None when not computed).
    K
        The gain: synthesised, or analysed (None when not known); the CSV cells ``K_i_j``.
    attempts
        How many times the row was started (a dead worker's row is started again).
    result
        The full JSON of the analysis or the synthesis (None when not known).
    load_s, pid
        The time to parse the problem and the worker's process id (None: not known).
    bad_input
        The error of an option that is wrong for every row (the sweep stops; never written).
    """

    problem: str
    r1: float
    r2: float
    status: Status
    mode: str
    file: str
    problem_sha256: str
    gamma: float | None = None
    gamma_lower: float | None = None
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
    bad_input: str | None = None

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
        """The record: every field in the order of :data:`COLUMNS`, then ``K``, ``attempts``,
        ``result`` and the known ones of ``load_s``, ``pid``."""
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
        values["K"] = gain_from_cells(row)
        values["message"] = values.get("message") or ""
        return cls.from_dict(values)

    @property
    def key(self) -> Key:
        """The identity of the row (see :attr:`Task.key`)."""
        return (self.file, self.problem_sha256, self.mode, self.r1, self.r2)


_DICT_ORDER = (*COLUMNS, "K", "attempts", "result")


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
    if name in _STRINGS and not isinstance(value, str):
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


def gain_columns(p: int, n: int) -> tuple[str, ...]:
    """The CSV cells of a p x n gain, row by row: ``K_0_0, K_0_1, ...`` (as ``synthesise --log``)."""
    return tuple(f"K_{i}_{j}" for i in range(p) for j in range(n))


def columns_for(gains: Iterable[tuple[int, int]] = ()) -> tuple[str, ...]:
    """:data:`COLUMNS`, then the cells of the largest gain of the problems (``(p, n)`` each).

    The columns do not depend on the mode: an analysed row shows the gain it analysed, a
    synthesised row the gain found; a problem with a smaller gain leaves the other cells empty.
    """
    shapes = list(gains)
    p = max((s[0] for s in shapes), default=0)
    n = max((s[1] for s in shapes if s[0] > 0), default=0)
    return (*COLUMNS, *gain_columns(p, n))


def gain_from_cells(row: Mapping[str, str]) -> list[list[float]] | None:
    """The gain of a CSV row from its ``K_i_j`` cells (None when they are all empty).

    Raises a ``ValueError`` when the filled cells are not a full matrix of numbers.
    """
    cells: dict[tuple[int, int], str] = {}
    for name, value in row.items():
        m = _GAIN_CELL.fullmatch(name)
        if m and value not in ("", None):
            cells[(int(m[1]), int(m[2]))] = value
    if not cells:
        return None
    p, n = (max(ij[k] for ij in cells) + 1 for k in (0, 1))
    if len(cells) != p * n:
        raise ValueError(f"the gain cells are not a full {p} x {n} matrix")
    try:
        return [[float(cells[(i, j)]) for j in range(n)] for i in range(p)]
    except ValueError:
        raise ValueError("a gain cell K_i_j is not a number") from None


def _value(record: Mapping[str, Any], column: str) -> Any:
    """The value of one CSV column of a record (a ``K_i_j`` cell from the matrix ``K``)."""
    m = _GAIN_CELL.fullmatch(column)
    if m is None:
        return record.get(column)
    K, i, j = record.get("K"), int(m[1]), int(m[2])
    if not isinstance(K, list) or i >= len(K) or not isinstance(K[i], list) or j >= len(K[i]):
        return record.get(column)
    return K[i][j]


def cell(value: Any) -> str:
    """One CSV cell: '' for None, ``repr`` for floats (exact round trip), JSON for lists."""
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
    csv.writer(buf, lineterminator="\n").writerow([cell(_value(record, c)) for c in columns])
    return buf.getvalue()


def record_from_csv(row: Mapping[str, str]) -> dict[str, Any]:
    """A record from a CSV row of an earlier run: the row's own fields, then ``result`` (None).

    Raises a ``ValueError`` for a malformed row (see :meth:`SweepRow.from_csv`).
    """
    full = SweepRow.from_csv(row).to_dict()
    rec = {k: full[k] for k in row if k in full}
    rec["K"] = full["K"]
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
