"""Results and their views: one object per run, JSON and CSV are views of it.

Files are written by :mod:`delaysyn.outputs` (checked paths, atomic, the umask); JSON
never contains NaN or Infinity (they are not JSON): such numbers become ``null``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from delaysyn.lmi.names import LMI_35
from delaysyn.outputs import jsonable
from delaysyn.status import Status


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

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SolverReport:
        """The report of its JSON view (:meth:`to_dict`)."""
        names = {f.name for f in dataclasses.fields(cls)}
        values = {k: v for k, v in data.items() if k in names}
        values["tried"] = tuple(dict(row) for row in data.get("tried") or ())
        return cls(**values)


@dataclass(frozen=True, eq=False)
class Timing(_Record):
    """Seconds per phase of an analysis; a phase that did not run is absent from the JSON."""

    load: float | None = None  # reading the problem file (the CLI)
    scale: float | None = None  # the output scale (delaysyn.normalise)
    decompose: float | None = None  # Proposition 1
    build: float | None = None  # the conditions, over every solve
    solve: float | None = None
    verify: float | None = None  # the certificates
    proof: float | None = None  # the proof in ball arithmetic (delaysyn.proof)

    def to_dict(self) -> dict[str, float]:
        return {f.name: v for f in dataclasses.fields(self) if (v := getattr(self, f.name)) is not None}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Timing:
        """The timing of its JSON view (:meth:`to_dict`)."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: float(v) for k, v in data.items() if k in names and v is not None})


@dataclass(frozen=True)
class Diagnosis:
    """The cause of a non-certified result and the next command to try (:mod:`delaysyn.diagnosis`).

    Attributes
    ----------
    kind
        ``unstable_delay``, ``unstable_switching``, ``basis``, ``solver``, ``unknown`` or ``none``
        (certified).
    message
        One line for a person.
    next
        The next command to run (empty when there is none).
    abscissae
        ``(r, spectral abscissa)`` for each constant delay checked.
    proof
        For ``unstable_switching``: the periodic ``r(t)`` that makes the loop grow (``period``,
        ``duty``, the monodromy spectral radii ``rho_h``, ``rho_h2`` and the step ``h``); else None.
    """

    kind: str
    message: str
    next: str = ""
    abscissae: tuple[tuple[float, float], ...] = field(default=())
    proof: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        out = {
            "kind": self.kind,
            "message": self.message,
            "next": self.next,
            "abscissae": [{"r": r, "abscissa": a} for r, a in self.abscissae],
        }
        if self.proof is not None:
            out["proof"] = dict(self.proof)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Diagnosis:
        """The diagnosis of its JSON view (:meth:`to_dict`)."""
        pairs = tuple((float(a["r"]), float(a["abscissa"])) for a in data.get("abscissae") or ())
        proof = data.get("proof")
        proof = None if proof is None else dict(proof)
        return cls(data["kind"], data["message"], data.get("next", ""), pairs, proof)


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
    # the proven lower bound on each condition's smallest eigenvalue (certificate.definiteness) and,
    # when one is not proven, the first such condition and why
    verified_lower: dict[str, float] = field(default_factory=dict)
    unproven: str = ""
    decomposition: dict[str, Any] | None = None  # panels, gram_error, reconstruction_error (Proposition 1)
    provenance: dict[str, Any] | None = None  # the problem's name, file and system hash (delaysyn.provenance)
    diagnosis: Diagnosis | None = None  # why it is not certified and what to run next
    # what an independent check of the certificate needs beyond ``values`` and K (``certificate_bytes``):
    # ``meta`` (a JSON-able dict: the delay interval, the supply, the segments' bases) and ``arrays``
    # (per segment ``seg{i}_S``, ``_T``, ``_M``, ``_f_a``, ``_f_b`` and the coefficient matrices, in the
    # problem's own units; ``mu`` for an L2 gain checked at a given level)
    certificate_data: dict[str, Any] | None = field(default=None, repr=False)
    # Theorem 1 proven in ball arithmetic from the certificate (delaysyn.proof.theorem.Proof.to_dict)
    proof: dict[str, Any] | None = None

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
        if self.unproven:
            lines.append(f"  certificate: {self.unproven}")
        if self.diagnosis is not None:
            lines.append(f"  diagnosis: {self.diagnosis.message}")
            if self.diagnosis.next:
                lines.append(f"  next: {self.diagnosis.next}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The JSON view (without the decision matrices; see :meth:`certificate_bytes`)."""
        extra: dict[str, Any] = {}
        if self.conservatism is not None:
            extra["conservatism"] = self.conservatism
        if self.refinement is not None:
            extra["refinement"] = {"steps": self.refinement, "stop": self.refinement_stop}
        if self.farkas is not None:
            extra["farkas"] = self.farkas
        if self.verified_lower:
            extra["verified_lower"] = self.verified_lower
        if self.unproven:
            extra["unproven"] = self.unproven
        if self.proof is not None:
            keys = ("proven", "reason", "lower", "orthonormality", "seconds")
            extra["proof"] = {k: self.proof[k] for k in keys if k in self.proof}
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

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> AnalysisResult:
        """The result of its JSON view (:meth:`to_dict`; ``delaysyn.load_result`` reads a file).

        Parameters
        ----------
        data
            The JSON object of an analysis (``delaysyn analyse -o``, :meth:`to_dict`).

        Returns
        -------
        AnalysisResult
            Equal to the analysis in every field of the JSON; the decision matrices
            (``values``) and the duals are not in the JSON and are empty.  Sections that the
            command line adds beside the result (``verify``, ``tv_lower``) are not read.

        Raises
        ------
        KeyError
            A field the JSON of every analysis has is missing.
        """
        delay = data["delay"]
        refinement = data.get("refinement")
        diagnosis = data.get("diagnosis")
        return cls(
            problem=data["problem"],
            status=Status(data["status"]),
            gamma=data["gamma"],
            r1=delay["r1"],
            r2=delay["r2"],
            K=np.asarray(data["K"], dtype=float),
            supply=data["supply"],
            case=delay["case"],
            basis=dict(data["basis"]),
            sdp=dict(data["sdp"]),
            margins=dict(data["margins"]),
            solver=SolverReport.from_dict(data["solver"]),
            timing=Timing.from_dict(data["timing"]),
            conservatism=data.get("conservatism"),
            refinement=None if refinement is None else list(refinement["steps"]),
            refinement_stop="" if refinement is None else refinement["stop"],
            farkas=data.get("farkas"),
            decomposition=data.get("decomposition"),
            provenance=data.get("provenance"),
            diagnosis=None if diagnosis is None else Diagnosis.from_dict(diagnosis),
            verified_lower={
                k: -math.inf if v is None else float(v) for k, v in (data.get("verified_lower") or {}).items()
            },  # fmt: skip
            unproven=data.get("unproven", ""),
            proof=data.get("proof"),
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

    def certificate_bytes(self) -> bytes:
        """The decision matrices (P, Q1, R1, Q2, R2, Y, mu) and K as the bytes of an .npz file.

        With :attr:`certificate_data` (an analysis's result), also ``meta`` (a 0-d string array
        holding JSON: ``format``, ``r1``, ``r2``, ``supply``, ``segments``, ``problem_hash``) and the
        per-segment arrays ``seg{i}_S``, ``seg{i}_T``, ``seg{i}_M``, ``seg{i}_f_a``, ``seg{i}_f_b``,
        ``seg{i}_A2``, ``seg{i}_B2``, ``seg{i}_C2``, ``seg{i}_B5`` that the conditions were built from.
        """
        arrays = {k: np.asarray(v) for k, v in self.values.items()}
        if self.certificate_data is not None:
            data = self.certificate_data
            extra = {k: np.asarray(v, dtype=float) for k, v in data["arrays"].items() if k not in arrays}
            arrays.update(extra)
            arrays["meta"] = np.array(json.dumps(data["meta"], sort_keys=True))
        buf = io.BytesIO()
        np.savez(buf, **arrays, K=self.K)
        return buf.getvalue()


def decomposition_dict(dec: Any) -> dict[str, Any]:
    """The JSON view of a Proposition 1 decomposition (``delaysyn decompose``)."""
    segs = []
    for seg in dec.segments:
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
