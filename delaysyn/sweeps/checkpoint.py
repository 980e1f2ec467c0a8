"""What the files of an earlier run say: finished rows, damaged lines, settings and row keys.

Beside every CSV row the output writes two cells: ``settings``, the settings that change the
numbers (canonical JSON), and ``key``, a digest of the row's identity (file, problem hash,
mode, r1, r2) and of those settings.  Reading an earlier run (:func:`read_csv`,
:func:`read_journal`) keeps the rows that parse and whose key matches their fields; every other
line is *damaged*: it is reported and its row computed again.  A row written with other
settings is an error (:func:`check_settings`).
"""

from __future__ import annotations

import csv
import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from delaysyn.errors import DelaysynError
from delaysyn.results import jsonable
from delaysyn.sweeps.rows import SweepRow, record_from_csv
from delaysyn.sweeps.tasks import Key

#: The cells the output adds after a row's own columns.
STAMP_COLUMNS = ("settings", "key")


def settings_text(settings: Mapping[str, Any]) -> str:
    """The canonical JSON of the settings (sorted keys, no spaces)."""
    return json.dumps(jsonable(dict(settings)), sort_keys=True, separators=(",", ":"), allow_nan=False)


def row_key(record: Mapping[str, Any], settings: str) -> str:
    """The digest (16 hex digits) of a row's identity and of its ``settings`` text."""
    ident = [record["file"], record["problem_sha256"], record["mode"], repr(float(record["r1"]))]
    ident += [repr(float(record["r2"])), settings]
    return hashlib.sha256(json.dumps(ident).encode("utf-8", "surrogatepass")).hexdigest()[:16]


def stamped(record: Mapping[str, Any], settings: str) -> dict[str, Any]:
    """``record`` with its ``settings`` and ``key`` cells."""
    return {**record, "settings": settings, "key": row_key(record, settings)}


@dataclass
class EarlierRun:
    """The rows an earlier run left, by key, and the lines that could not be used."""

    rows: dict[Key, dict[str, Any]] = field(default_factory=dict)
    settings: dict[int, str] = field(default_factory=dict)
    damaged: list[str] = field(default_factory=list)


def _lines(data: bytes) -> list[tuple[int, str | None]]:
    """``(line number, text)`` of every complete line; text None for a line that is not UTF-8."""
    out: list[tuple[int, str | None]] = []
    for n, raw in enumerate(data.split(b"\n")[:-1], start=1):
        try:
            out.append((n, raw.decode("utf-8").rstrip("\r")))
        except UnicodeDecodeError:
            out.append((n, None))
    return out


def read_csv(data: bytes, name: str, columns: Sequence[str]) -> tuple[list[str] | None, EarlierRun]:
    """The header (None: no complete header line) and the usable rows of a sweep CSV."""
    run = EarlierRun()
    lines = _lines(data)
    if not lines:
        return None, run
    header = next(csv.reader([lines[0][1] or ""]), [])
    for n, text in lines[1:]:
        why = None if text is not None else "not UTF-8"
        if text is not None:
            cells = next(csv.reader([text]), [])
            why = f"{len(cells)} cells, not {len(header)}" if len(cells) != len(header) else None
        if why is None:
            why = _take_csv_row(dict(zip(header, cells, strict=True)), n, run)
        if why is not None:
            run.damaged.append(f"{name} line {n}: {why}")
    return header, run


def _take_csv_row(row: dict[str, str], n: int, run: EarlierRun) -> str | None:
    """Keep ``row`` in ``run``; the reason it is damaged, or None."""
    try:
        rec = record_from_csv({k: v for k, v in row.items() if k not in STAMP_COLUMNS})
    except ValueError as exc:
        return str(exc)
    text = row.get("settings") or ""
    if row.get("key") != row_key(rec, text):
        return "its key does not match its fields (edited?)"
    run.rows[SweepRow.from_dict(rec).key] = rec
    run.settings[n] = text
    return None


def read_journal(data: bytes, name: str) -> tuple[list[dict[str, Any]], dict[Key, dict[str, Any]], list[str]]:
    """The settings lines, the full records by key and the damaged lines of a journal."""
    settings: list[dict[str, Any]] = []
    rows: dict[Key, dict[str, Any]] = {}
    damaged: list[str] = []
    for n, text in _lines(data):
        why = "not UTF-8" if text is None else None
        item: Any = None
        if text is not None:
            try:
                item = json.loads(text)
            except json.JSONDecodeError:
                why = "not JSON"
        if why is None:
            why = _take_journal_item(item, settings, rows)
        if why is not None:
            damaged.append(f"{name} line {n}: {why}")
    return settings, rows, damaged


def _take_journal_item(
    item: Any, settings: list[dict[str, Any]], rows: dict[Key, dict[str, Any]]
) -> str | None:
    if not isinstance(item, dict) or item.get("kind") not in ("settings", "row"):
        return "not a settings or row line"
    if item["kind"] == "settings":
        settings.append(item)
        return None
    try:
        row = SweepRow.from_dict(item.get("row"))
    except ValueError as exc:
        return str(exc)
    rows[row.key] = item["row"]
    return None


def check_settings(saved: Mapping[str, Any], settings: Mapping[str, Any], where: str, file: str) -> None:
    """A :class:`DelaysynError` naming the first setting in which ``saved`` differs from ``settings``."""
    for k in sorted(set(saved) | set(settings)):
        if saved.get(k) != settings.get(k):
            raise DelaysynError(
                f"{where} written with {k} = {saved.get(k)!r}, this sweep has {settings.get(k)!r}: "
                "use the same options, another -o or --overwrite",
                file=file,
            )


def check_row_settings(run: EarlierRun, settings: Mapping[str, Any], file: str) -> None:
    """Every kept CSV row must carry ``settings`` (its own cell, checked by its key)."""
    want = settings_text(settings)
    for n, text in run.settings.items():
        if text != want:
            try:
                saved = json.loads(text) if text else {}
            except json.JSONDecodeError:  # pragma: no cover - the key covers the text
                saved = {}
            check_settings(saved if isinstance(saved, dict) else {}, settings, f"line {n} was", file)
