"""The certificate file of ``delaysyn analyse --certificate CERT.npz``, read for the checker.

The file holds the decision matrices by name (``P``, ``Q1``, ``R1``, ``Q2``, ``R2``, ``Y``,
``Q1_j``, ``R1_j``, ``Z1``, ``Z1_j``, ``Z2``, ``U2``), ``mu`` (gamma^2 of an L2 gain), the gain
``K``, a ``meta`` JSON string (``format``, ``r1``, ``r2``, ``supply``, ``segments``,
``problem_hash``) and, per segment ``i`` of ``meta["segments"]`` (the fixed segments from
tau = 0 outwards, then the variable one), ``seg{i}_S``, ``seg{i}_T``, ``seg{i}_M``,
``seg{i}_f_a``, ``seg{i}_f_b`` and the coefficient matrices ``seg{i}_A2``, ``seg{i}_B2``,
``seg{i}_C2``, ``seg{i}_B5``. Every number is in the problem's own units.
"""

from __future__ import annotations

import json
import math
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from delaysyn.errors import DelaysynError
from delaysyn.expr import Expr, parse

#: The format string of ``meta`` that this reader accepts.
FORMAT = "delaysyn-certificate-2"
#: The per-segment arrays, with their number of dimensions.
SEGMENT_ARRAYS = {"S": 2, "T": 2, "M": 2, "f_a": 1, "f_b": 1, "A2": 2, "B2": 2, "C2": 2, "B5": 2}
#: The names of decision matrices a certificate may hold.
DECISION = re.compile(r"^(P|Q1|R1|Q2|R2|Y|Z1|Z2|U2|Q1_\d+|R1_\d+|Z1_\d+)$")
SUPPLY_KINDS = ("l2_gain", "passivity", "general")


@dataclass(frozen=True)
class CertSegment:
    """One segment of the certificate: [a, b], its basis as strings, and its arrays.

    ``kind`` is ``"fixed"`` or ``"variable"``; ``f``, ``phi`` the formulas as saved and
    ``f_exprs``, ``phi_exprs`` the same parsed (in tau, comparisons allowed); ``S`` (kappa x s),
    ``T`` (r x d), ``M`` (d x kappa), ``f_a``, ``f_b`` (d,) and ``coeffs`` {"A2", "B2", "C2", "B5"}
    (on the variable segment the paper's A3, B3, C3, B6).
    """

    kind: str
    a: float
    b: float
    f: tuple[str, ...]
    phi: tuple[str, ...]
    S: np.ndarray
    T: np.ndarray
    M: np.ndarray
    f_a: np.ndarray
    f_b: np.ndarray
    coeffs: dict[str, np.ndarray]
    f_exprs: tuple[Expr, ...] = ()
    phi_exprs: tuple[Expr, ...] = ()

    @property
    def d(self) -> int:
        return len(self.f)

    @property
    def delta(self) -> int:
        return len(self.phi)

    @property
    def kappa(self) -> int:
        return self.d + self.delta


@dataclass(frozen=True)
class Certificate:
    """A certificate file's content.

    Attributes
    ----------
    values : the decision matrices by name
    mu : gamma^2 of an L2 gain (None when the file has none)
    K : the gain (p x n)
    meta : the parsed ``meta`` JSON
    segments : the segments, fixed ones from tau = 0 outwards, then the variable one
    file : the path it was read from
    """

    values: dict[str, np.ndarray]
    mu: float | None
    K: np.ndarray
    meta: dict[str, Any]
    segments: tuple[CertSegment, ...]
    file: str = ""
    r1: float = field(init=False)
    r2: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "r1", float(self.meta["r1"]))
        object.__setattr__(self, "r2", float(self.meta["r2"]))

    @property
    def fixed(self) -> tuple[CertSegment, ...]:
        return tuple(s for s in self.segments if s.kind == "fixed")

    @property
    def variable(self) -> CertSegment | None:
        return next((s for s in self.segments if s.kind == "variable"), None)


def _error(file: str, key: str, what: str) -> DelaysynError:
    return DelaysynError(what, file=file, field=key)


def _array(z: Any, file: str, key: str, ndim: int | None = None) -> np.ndarray:
    """The float array ``key`` of the archive: present, numeric, finite, of ``ndim`` dimensions."""
    if key not in z.files:
        raise _error(file, key, "missing")
    try:
        arr = np.asarray(z[key])
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise _error(file, key, f"cannot be read ({type(exc).__name__})") from None
    if arr.dtype.kind not in "fiu":
        raise _error(file, key, f"expected numbers, got dtype {arr.dtype}")
    arr = arr.astype(float)
    if ndim is not None and arr.ndim != ndim:
        raise _error(file, key, f"expected {ndim} dimensions, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise _error(file, key, "has entries that are not finite")
    return arr


def _meta(z: Any, file: str) -> dict[str, Any]:
    if "meta" not in z.files:
        raise _error(file, "meta", "missing (a certificate of an older delaysyn, or not a certificate)")
    try:
        raw = z["meta"]
        meta = json.loads(str(raw.item() if raw.ndim == 0 else raw))
    except (ValueError, TypeError, OSError, zipfile.BadZipFile, EOFError):
        raise _error(file, "meta", "is not a JSON string") from None
    if not isinstance(meta, dict):
        raise _error(file, "meta", "is not a JSON object")
    if meta.get("format") != FORMAT:
        raise _error(file, "meta.format", f"expected {FORMAT!r}, got {meta.get('format')!r}")
    for key in ("r1", "r2"):
        v = meta.get(key)
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
            raise _error(file, f"meta.{key}", f"expected a finite number >= 0, got {v!r}")
    if not meta["r1"] <= meta["r2"] or meta["r2"] <= 0:
        raise _error(file, "meta", f"needs 0 <= r1 <= r2, r2 > 0 (got r1 = {meta['r1']}, r2 = {meta['r2']})")
    if meta.get("supply") not in SUPPLY_KINDS:
        kinds = ", ".join(SUPPLY_KINDS)
        raise _error(file, "meta.supply", f"expected one of {kinds}, got {meta.get('supply')!r}")
    if not isinstance(meta.get("segments"), list):
        raise _error(file, "meta.segments", "expected a list")
    return meta


def _segment_meta(seg: Any, file: str, i: int) -> tuple[str, float, float, tuple[str, ...], tuple[str, ...]]:
    where = f"meta.segments[{i}]"
    if not isinstance(seg, dict):
        raise _error(file, where, "expected an object")
    kind = seg.get("kind")
    if kind not in ("fixed", "variable"):
        raise _error(file, f"{where}.kind", f"expected 'fixed' or 'variable', got {kind!r}")
    ends = []
    for key in ("a", "b"):
        v = seg.get(key)
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)):
            raise _error(file, f"{where}.{key}", f"expected a finite number, got {v!r}")
        ends.append(float(v))
    if not ends[0] < ends[1] <= 0:
        raise _error(file, where, f"needs a < b <= 0 (got a = {ends[0]}, b = {ends[1]})")
    names = []
    for key in ("f", "phi"):
        v = seg.get(key)
        if not (isinstance(v, list) and all(isinstance(e, str) for e in v)):
            raise _error(file, f"{where}.{key}", "expected a list of formula strings")
        names.append(tuple(v))
    return kind, ends[0], ends[1], names[0], names[1]


def _segment(z: Any, file: str, i: int, seg: Any) -> CertSegment:
    kind, a, b, f, phi = _segment_meta(seg, file, i)
    arr = {name: _array(z, file, f"seg{i}_{name}", nd) for name, nd in SEGMENT_ARRAYS.items()}
    d, kappa = len(f), len(f) + len(phi)
    shapes = {
        "S": (kappa, None), "T": (None, d), "M": (d, kappa), "f_a": (d,), "f_b": (d,),
    }  # fmt: skip
    for name, want in shapes.items():
        got = arr[name].shape
        if any(w is not None and w != g for w, g in zip(want, got, strict=True)):
            shown = " x ".join("*" if w is None else str(w) for w in want)
            what = f"has shape {got}, expected {shown} (d = {d}, kappa = {kappa})"
            raise _error(file, f"seg{i}_{name}", what)
    coeffs = {k: arr[k] for k in ("A2", "B2", "C2", "B5")}
    where = f"meta.segments[{i}]"
    exprs = {key: tuple(_formula(text, file, f"{where}.{key}[{j}]") for j, text in enumerate(texts))
             for key, texts in (("f", f), ("phi", phi))}  # fmt: skip
    return CertSegment(kind, a, b, f, phi, arr["S"], arr["T"], arr["M"], arr["f_a"], arr["f_b"], coeffs,
                       exprs["f"], exprs["phi"])  # fmt: skip


def _formula(text: str, file: str, key: str) -> Expr:
    try:
        return parse(text, variables=("tau",), allow_comparisons=True)
    except DelaysynError as err:
        raise _error(file, key, err.message) from None


def _check_segments(segs: tuple[CertSegment, ...], meta: dict[str, Any], file: str) -> None:
    """Fixed segments contiguous from 0 to -r1, then the variable one [-r2, -r1] when r2 > r1."""
    r1, r2 = float(meta["r1"]), float(meta["r2"])
    fixed = [s for s in segs if s.kind == "fixed"]
    var = [s for s in segs if s.kind == "variable"]
    end = 0.0
    for j, s in enumerate(fixed):
        if segs[j] is not s or s.b != end:
            raise _error(file, f"meta.segments[{j}]", "the fixed segments must run from tau = 0 outwards")
        end = s.a
    if (r1 > 0 and end != -r1) or (r1 == 0 and fixed):
        raise _error(file, "meta.segments", f"the fixed segments end at {end}, expected -r1 = {-r1}")
    if len(var) != (1 if r2 > r1 else 0) or (var and (var[0].a != -r2 or var[0].b != -r1)):
        raise _error(file, "meta.segments", "expected one variable segment [-r2, -r1] exactly when r2 > r1")


def read_certificate(path: str | Path) -> Certificate:
    """The certificate file at ``path``.

    Raises
    ------
    DelaysynError
        One line naming the file, the key and what is wrong: a missing or unreadable file, a
        missing key, an array that is not finite or not of the expected shape, a ``meta`` that is
        not the JSON of :data:`FORMAT`.
    """
    file = str(path)
    try:
        z = np.load(file, allow_pickle=False)
    except FileNotFoundError:
        raise DelaysynError("no such file", file=file) from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise DelaysynError(f"is not a certificate (.npz) file ({type(exc).__name__})", file=file) from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise DelaysynError("is not a certificate (.npz) file (a single array)", file=file)
    with z:
        return _read(z, file)


def certificate_from_bytes(data: bytes, file: str = "<analysis>") -> Certificate:
    """The certificate in the bytes of an .npz file (``AnalysisResult.certificate_bytes``)."""
    import io

    try:
        z = np.load(io.BytesIO(data), allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise DelaysynError(f"is not a certificate (.npz) file ({type(exc).__name__})", file=file) from None
    with z:
        return _read(z, file)


def _read(z: Any, file: str) -> Certificate:
    meta = _meta(z, file)
    segs = tuple(_segment(z, file, i, seg) for i, seg in enumerate(meta["segments"]))
    _check_segments(segs, meta, file)
    values = {k: _array(z, file, k, 2) for k in z.files if DECISION.match(k)}
    if "P" not in values:
        raise _error(file, "P", "missing")
    for k, v in values.items():
        if v.shape[0] != v.shape[1]:
            raise _error(file, k, f"has shape {v.shape}, expected a square matrix")
    mu = float(_array(z, file, "mu", 0)) if "mu" in z.files else None
    K = _array(z, file, "K", 2)
    return Certificate(values=values, mu=mu, K=K, meta=meta, segments=segs, file=file)


def check_problem(cert: Certificate, problem: Any) -> None:
    """Refuse a certificate whose ``meta.problem_hash`` is not the system hash of ``problem``.

    Raises
    ------
    DelaysynError
        One line naming the file, ``meta.problem_hash``, both hashes and the problem's name.
    """
    from delaysyn.provenance import system_hash

    theirs, here = cert.meta.get("problem_hash"), system_hash(problem)
    if theirs != here:
        what = f"is {theirs!r}, but problem {problem.name!r} has system hash {here!r} (another system)"
        raise _error(cert.file, "meta.problem_hash", what)
