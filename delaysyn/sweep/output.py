"""The files of a sweep, written so that a kill at any point loses at most the row in progress."""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from delaysyn.errors import DelaysynError
from delaysyn.sweep.rows import csv_line, key_of, parse_csv_text, record_from_csv
from delaysyn.sweep.tasks import Key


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
