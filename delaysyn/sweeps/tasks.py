"""The unit of work of a sweep: one problem (as text), one interval, one mode and the options."""

from __future__ import annotations

import functools
import hashlib
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from delaysyn.errors import DelaysynError
from delaysyn.sweeps.grid import MODES, Interval

#: A row's identity: ``(file, problem_sha256, mode, r1, r2)``.
Key = tuple[str, str, str, float, float]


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
