"""Results and their views: one object per run, JSON and CSV are views of it.

JSON files are written atomically (temporary file + rename) and never contain
NaN or Infinity (they are not JSON): such numbers become ``null``.
"""

from __future__ import annotations

import csv
import dataclasses
import enum
import io
import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from delaysyn.lmi.names import LMI_35
from delaysyn.status import Status


def jsonable(x: Any) -> Any:
    """Convert numpy values to JSON types; NaN and infinities become None."""
    if isinstance(x, enum.Enum):
        return jsonable(x.value)
    if isinstance(x, _Record):
        return jsonable(x.to_dict())
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


class _Record(Mapping[str, Any]):
    """A frozen record that reads like the dict of its JSON view (``r["name"]``, ``r.get``, ``**r``)."""

    def to_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    def __getitem__(self, key: str) -> Any:
        return self.to_dict()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.to_dict())

    def __len__(self) -> int:
        return len(self.to_dict())


@dataclass(frozen=True, eq=False)
class SolverReport(_Record):
    """What the solver chain did for an analysis (the ``solver`` section of the JSON)."""

    name: str
    status: str  # the backend's answer (a SolverStatus)
    iterations: int | None = None
    solve_time: float = 0.0
    attempts: int = 1
    solver_time: float | None = None
    message: str = ""
    hint: str = ""  # what to try when the status is solver_error or unverified
    gap: float | None = None  # the solver's relative duality gap on its objective (IPM only)
    accept_gap: float | None = None  # the fast path's gamma must be proven to this
    fallback_used: bool = False
    tried: tuple[dict[str, Any], ...] = ()  # one row per solve (delaysyn.solvers.chain)

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["tried"] = [dict(row) for row in self.tried]
        return out


@dataclass(frozen=True, eq=False)
class Timing(_Record):
    """Seconds per phase of an analysis; a phase that did not run is absent from the JSON."""

    load: float | None = None  # reading the problem file (the CLI)
    scale: float | None = None  # the output scale (delaysyn.normalise)
    decompose: float | None = None  # Proposition 1
    build: float | None = None  # the conditions, over every solve
    solve: float | None = None
    verify: float | None = None  # the certificates

    def to_dict(self) -> dict[str, float]:
        return {f.name: v for f in dataclasses.fields(self) if (v := getattr(self, f.name)) is not None}


@dataclass
class AnalysisResult:
    """The outcome of Theorem 1 on one delay interval (see README, "Output")."""

    problem: str
    status: Status
    gamma: float | None
    r1: float
    r2: float
    K: np.ndarray
    supply: str
    case: str
    basis: dict[str, int]
    sdp: dict[str, Any]
    margins: dict[str, float]
    solver: SolverReport
    timing: Timing
    values: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    duals: dict[str, np.ndarray] = field(default_factory=dict, repr=False)  # condition -> dual Z (sdp)
    conservatism: dict[str, Any] | None = None  # gamma_lower (constant-delay H-inf) and the ratio
    refinement: list[dict[str, Any]] | None = None  # one row per degree tried (delaysyn.refine)
    refinement_stop: str = ""
    farkas: dict[str, Any] | None = None  # the re-checked infeasibility certificate (certificate.Farkas)
    decomposition: dict[str, Any] | None = None  # panels, gram_error, reconstruction_error (Proposition 1)
    provenance: dict[str, Any] | None = None  # the problem's name, file and system hash (delaysyn.provenance)
    # why it is not certified and what to run next: a delaysyn.diagnosis.Diagnosis (that module
    # imports this one's dependencies, so the type is not named here)
    diagnosis: Any = None

    @property
    def certified(self) -> bool:
        return self.status == Status.CERTIFIED

    def with_load_time(self, seconds: float) -> AnalysisResult:
        """A copy whose timing starts with the time spent reading the problem file."""
        return dataclasses.replace(self, timing=dataclasses.replace(self.timing, load=seconds))

    def __repr__(self) -> str:
        gamma = "None" if self.gamma is None else f"{self.gamma:.6g}"
        return (
            f"AnalysisResult(problem={self.problem!r}, status={str(self.status)!r}, gamma={gamma}, "
            f"delay=[{self.r1:g}, {self.r2:g}])"
        )

    def summary(self) -> str:
        """A few lines for a person: the verdict, gamma and its lower bound, the SDP, the solver."""
        lines = [f"{self.problem}: Theorem 1 on [{self.r1:g}, {self.r2:g}] ({self.case}): {self.status}"]
        if self.gamma is not None:
            lines.append(f"  gamma = {self.gamma:.6g} (certified L2 gain)")
        if self.conservatism and self.conservatism.get("gamma_lower") is not None:
            c = self.conservatism
            ratio = c.get("ratio") or 0.0
            lines.append(f"  constant-delay lower bound {c['gamma_lower']:.6g}, ratio {ratio:.4g}")
        lines.append(f"  SDP: {self.sdp.get('n_vars')} unknowns; solver {self.solver.get('name')}")
        if self.farkas:
            lines.append(f"  Farkas certificate verified: {self.farkas.get('verified')}")
        if self.diagnosis is not None:
            lines.append(f"  diagnosis: {self.diagnosis.message}")
            if self.diagnosis.next:
                lines.append(f"  next: {self.diagnosis.next}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The JSON view (without the decision matrices; see :meth:`save_certificate`)."""
        extra: dict[str, Any] = {}
        if self.conservatism is not None:
            extra["conservatism"] = self.conservatism
        if self.refinement is not None:
            extra["refinement"] = {"steps": self.refinement, "stop": self.refinement_stop}
        if self.farkas is not None:
            extra["farkas"] = self.farkas
        if self.decomposition is not None:
            extra["decomposition"] = self.decomposition
        if self.provenance is not None:
            extra["provenance"] = self.provenance
        if self.diagnosis is not None:
            extra["diagnosis"] = self.diagnosis.to_dict()
        return jsonable(
            {
                "problem": self.problem,
                "status": self.status,
                "gamma": self.gamma,
                "delay": {"r1": self.r1, "r2": self.r2, "case": self.case},
                "K": self.K,
                "supply": self.supply,
                "basis": self.basis,
                "sdp": self.sdp,
                "margins": self.margins,
                "solver": self.solver,
                "timing": self.timing,
                **extra,
            }
        )

    def csv_row(self) -> dict[str, Any]:
        """The CSV view: one flat row."""
        lmi = self.sdp.get("lmi_sizes", {})
        return jsonable(
            {
                "problem": self.problem,
                "r1": self.r1,
                "r2": self.r2,
                "status": self.status,
                "gamma": self.gamma,
                "solve_time_s": self.timing.get("solve"),
                "total_time_s": sum(self.timing.values()),
                "n_vars": self.sdp.get("n_vars"),
                "lmi_size": lmi.get(LMI_35),
                "gamma_lower": (self.conservatism or {}).get("gamma_lower"),
            }
        )

    def save_certificate(self, path: str | os.PathLike) -> None:
        """Save the decision matrices (P, Q1, R1, Q2, R2, Y, mu) as .npz, for anyone to re-check."""
        tmp = Path(str(path) + ".tmp.npz")
        np.savez(tmp, **{k: np.asarray(v) for k, v in self.values.items()}, K=self.K)
        os.replace(tmp, path)


def write_json(path: str | os.PathLike, data: Any) -> None:
    """Write ``data`` as JSON atomically: a temporary file in the same folder, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_csv(path: str | os.PathLike, rows: list[dict[str, Any]]) -> None:
    """Write rows (dicts with the same keys) as CSV, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0].keys()))
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
        fh.write(buf.getvalue())
    os.replace(tmp, path)


def decomposition_dict(dec: Any) -> dict[str, Any]:
    """The JSON view of a Proposition 1 decomposition (``delaysyn decompose``)."""
    segs = []
    for seg in (dec.near, dec.far):
        if seg is None:
            continue
        segs.append(
            {
                "name": seg.name,
                "a": seg.a,
                "b": seg.b,
                "d": seg.d,
                "delta": seg.delta,
                "kappa": seg.kappa,
                "f": [str(f) for f in seg.f],
                "phi": [str(p) for p in seg.phi],
                "M": seg.M,
                "coefficients": dict(seg.coeffs),
                "G": seg.G,
                "F": seg.F,
                "cond_G": float(np.linalg.cond(seg.G)) if seg.G.size else None,
                "cond_F": float(np.linalg.cond(seg.F)) if seg.F.size else None,
                "breakpoints": seg.breaks if seg.breaks is not None else [seg.a, seg.b],
                "gram_error": seg.gram_error,
                "reconstruction_error": seg.reconstruction_error,
            }
        )
    return jsonable(
        {
            "delay": {"r1": dec.r1, "r2": dec.r2},
            "sizes": {"n": dec.n, "p": dec.p, "q": dec.q, "m": dec.m},
            "segments": segs,
        }
    )
