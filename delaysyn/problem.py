"""YAML problem files -> :class:`~delaysyn.model.Problem` (schema, sizes, defaults).

The format is described for users in ``docs/problem-format.md``.  In short::

    name: example            # optional, default: the file stem
    delay: {r1: 0.5, r2: 1}  # 0 <= r1 <= r2, r2 > 0
    system:                  # system (1); every key but A1 is optional
      A1: [[-1, 0], [0, -2]]
      A2: [["0.1*exp(tau)", 0], [0, "-0.2"]]     # or {near: ..., far: ...}
    supply: {type: l2_gain}  # or passivity, or general (32)
    controller: {K: [[0, 0]]}
    basis: {extra_f: ["exp(tau)"], degree: 1}
    synthesis: {method: direct, iterations: 50}   # checked: parse_synthesis
    sweep: {}                # kept as a plain mapping

Every problem with the input is raised as a :class:`~delaysyn.errors.DelaysynError`
whose ``str`` is one line, ``file: field: message``.  Only :func:`load_problem`
does I/O; the rest are pure functions of the parsed YAML data.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from delaysyn.checks import check_synthesis
from delaysyn.checks import describe_value as _describe
from delaysyn.checks import parse_number as _number
from delaysyn.checks import written as _fmt
from delaysyn.enclosure import Unbounded
from delaysyn.errors import DelaysynError
from delaysyn.expr import Const, Expr, const, parse
from delaysyn.model import (
    KERNEL_NAMES,
    BasisOptions,
    Kernel,
    PointDelay,
    Problem,
    Supply,
    check_delay_interval,
    fixed_breaks,
    segment_spans,
)
from delaysyn.resolution import partition_of

__all__ = ["load_problem", "load_problem_text", "MAX_FILE_BYTES", "MAX_YAML_DEPTH"]

#: Problem files larger than this are refused before they are parsed.
MAX_FILE_BYTES = 5 * 1024 * 1024
#: Deeper nesting of YAML lists/mappings than this is refused (a matrix needs 4).
MAX_YAML_DEPTH = 32
#: The largest ``basis.degree`` accepted (polynomial enrichment beyond this is ill-conditioned).
MAX_DEGREE = 20
#: Passivity's J1 = -epsilon I when ``epsilon`` is not given; (32) needs J1 < 0.
DEFAULT_PASSIVITY_EPSILON = 1e-6

TOP_KEYS = ("name", "delay", "system", "supply", "controller", "basis", "synthesis", "sweep")
DELAY_KEYS = ("r1", "r2", "breakpoints")
SYSTEM_KEYS = ("A1", "A2", "B1", "B2", "C1", "C2", "B4", "B5", "D1", "D2", "point_delays")
KERNEL_SPLIT_KEYS = ("near", "far", "pieces")
PIECE_KEYS = ("tau", "value")
POINT_KEYS = ("at", "A", "B", "C", "D")
#: Which dimensions (rows, cols) each point-delay matrix has.
POINT_DIMS = {"A": ("n", "n"), "B": ("n", "p"), "C": ("m", "n"), "D": ("m", "p")}
SUPPLY_TYPES = ("l2_gain", "passivity", "general")
SUPPLY_KEYS = {
    "l2_gain": ("type", "gamma"),
    "passivity": ("type", "epsilon"),
    "general": ("type", "J1", "Jt", "J2", "J3"),
}
CONTROLLER_KEYS = ("K",)
BASIS_KEYS = ("near", "far", "extra_f", "degree")
#: ``synthesis:`` keys -> the kind of value (delaysyn.synthesis.DEFAULTS has the defaults).
SYNTHESIS_KEYS = {
    "method": "method", "alpha": "alpha", "iterations": "count", "starts": "count1",
    "time_limit": "positive", "w_gamma": "positive", "max_gain": "positive",
    "rho1": "nonnegative", "rho2": "nonnegative", "epsilon": "nonnegative", "gamma_tol": "nonnegative",
}  # fmt: skip
SYNTHESIS_METHODS = ("direct", "algorithm1")
BASIS_SEGMENT_KEYS = ("f", "phi")
#: The paper's names of the far-segment coefficient matrices, which users may
#: mistake for kernel names; they get a hint instead of a plain "unknown key".
_FAR_COEFF_NAMES = {"A3": "A2", "B3": "B2", "C3": "C2", "B6": "B5"}

_SYMMETRY_RTOL = 1e-9
_DEFINITE_RTOL = 1e-12

Matrix = np.ndarray


# ---------------------------------------------------------------------------
# entry points


def load_problem(path: str | os.PathLike) -> Problem:
    """Read and validate a YAML problem file.

    Parameters
    ----------
    path
        The file to read.  Its name (as given) is used in error messages and
        its stem is the default problem name.

    Returns
    -------
    Problem
        The validated problem.

    Raises
    ------
    DelaysynError
        For a missing, unreadable, too large, non-UTF-8 or invalid file.
    """
    file = os.fspath(path)
    try:
        with open(file, "rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise DelaysynError(f"cannot read the file: {err.strerror or err}", file=file) from None
    if len(data) > MAX_FILE_BYTES:
        raise DelaysynError(_too_large_message(), file=file)
    return load_problem_text(_decode(data, file), file=file)


def load_problem_text(text: str, file: str = "<string>") -> Problem:
    """Validate a problem given as YAML text.

    Parameters
    ----------
    text
        The YAML document (``bytes`` are decoded as UTF-8).
    file
        The name to show in error messages.  A name in angle brackets (the
        default ``"<string>"``) is not a file: the problem then gets the name
        ``"problem"`` and ``Problem.file`` is None.

    Returns
    -------
    Problem
        The validated problem.

    Raises
    ------
    DelaysynError
        For invalid YAML or any violation of the format.
    """
    if isinstance(text, bytes | bytearray):
        text = _decode(bytes(text), file)
    if len(text) > MAX_FILE_BYTES or len(text.encode("utf-8", "surrogatepass")) > MAX_FILE_BYTES:
        raise DelaysynError(_too_large_message(), file=file)
    data = _safe_yaml(text, file)
    try:
        return build_problem(data, file)
    except DelaysynError as err:
        raise err.with_context(file=file) from None


def problem_from_matrices(
    name: str = "problem",
    *,
    r1: float,
    r2: float,
    supply: str | Mapping[str, Any] = "l2_gain",
    K: Any = None,
    breakpoints: Any = None,
    **matrices: Any,
) -> Problem:
    """A :class:`Problem` from matrices given in Python: numpy arrays, nested lists, numbers, and
    formula strings in ``tau`` for the kernels (e.g. ``A2=[["0.5*exp(tau)", 0], [0, -1]]``), or
    ``{near: ..., far: ...}`` for a split kernel.

    Parameters
    ----------
    name
        The problem's name (used in results and file names).
    r1, r2
        The delay bounds, ``0 <= r1 <= r2``, ``r2 > 0``.
    supply
        ``"l2_gain"`` (default), ``"passivity"``, or a mapping as in a problem file (32).
    K
        An optional gain (p x n).
    breakpoints
        Optional fixed points h in (0, r1] where the kernels may jump (``delay.breakpoints``).
    **matrices
        ``A1`` (required), ``A2, B1, B2, C1, C2, B4, B5, D1, D2`` as in system (1), and
        ``point_delays``: a list of ``{"at": h or "r", "A": ..., "B": ..., "C": ..., "D": ...}``
        (``system.point_delays``, docs/problem-format.md).

    Examples
    --------
    >>> import numpy as np, delaysyn
    >>> pb = delaysyn.Problem.from_matrices(A1=np.array([[-2.0]]), A2=[["0.5*exp(tau)"]],
    ...                                     D1=[[1]], C1=[[1]], r1=0.2, r2=0.6)
    >>> pb.n, pb.r2
    (1, 0.6)
    """
    data: dict[str, Any] = {"name": name, "delay": {"r1": r1, "r2": r2}, "system": dict(matrices)}
    if breakpoints is not None:
        data["delay"]["breakpoints"] = _as_list(breakpoints)
    data["supply"] = {"type": supply} if isinstance(supply, str) else dict(supply)
    if K is not None:
        data["controller"] = {"K": K}
    return build_problem(data, file=f"<{name}>")


def _as_list(value: Any) -> Any:
    """A tuple or numpy array from the Python API as the list a problem file has (anything else as is)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    return list(value) if isinstance(value, tuple) else value


def build_problem(data: Any, file: str = "<string>") -> Problem:
    """Validate already-parsed YAML data (plain dicts, lists, numbers, strings).

    Errors carry the field path but no file; :func:`load_problem_text` adds it.
    """
    if data is None:
        raise DelaysynError("the file is empty (a problem needs at least delay and system.A1)")
    if not isinstance(data, Mapping):
        raise DelaysynError(f"the file must be a YAML mapping (key: value lines), got {_describe(data)}")
    _check_keys(data, TOP_KEYS, "")
    is_file = not (file.startswith("<") and file.endswith(">"))
    name = _parse_name(data.get("name"), Path(file).stem if is_file else "problem")
    delay = _required(data, "delay", "", "write delay: {r1: <number>, r2: <number>}")
    r1, r2 = parse_delay(delay)
    breakpoints = parse_breakpoints(_mapping(delay, "delay").get("breakpoints"))
    system = parse_system(_required(data, "system", "", "write system: {A1: [[...], ...], ...}"))
    n, p, q, m = system["sizes"]
    points = parse_point_delays(system["point_delays"], system["sizes"])
    check_breaks(breakpoints, points, system["kernels"], r1, r2)
    check_kernels_finite(system["kernels"], r1, r2, breakpoints, points)
    supply = parse_supply(data.get("supply"), m, q)
    K, K_given = parse_controller(data.get("controller"), n, p, system["p_source"])
    basis = parse_basis(data.get("basis"))
    synthesis = parse_synthesis(check_synthesis(_plain_mapping(data.get("synthesis"), "synthesis")))
    sweep = _plain_mapping(data.get("sweep"), "sweep")
    return Problem(
        name=name,
        r1=r1,
        r2=r2,
        n=n,
        p=p,
        q=q,
        m=m,
        A1=system["A1"],
        B1=system["B1"],
        C1=system["C1"],
        B4=system["B4"],
        D1=system["D1"],
        D2=system["D2"],
        kernels=system["kernels"],
        supply=supply,
        K=K,
        K_given=K_given,
        basis=basis,
        synthesis=synthesis,
        sweep=sweep,
        file=file if is_file else None,
        point_delays=points,
        breakpoints=breakpoints,
    )


# ---------------------------------------------------------------------------
# text and YAML


def _too_large_message() -> str:
    mib = 1024 * 1024
    limit = f"{MAX_FILE_BYTES // mib} MB" if MAX_FILE_BYTES % mib == 0 else f"{MAX_FILE_BYTES} bytes"
    return f"the file is larger than the limit of {limit}"


def _decode(data: bytes, file: str) -> str:
    """Decode UTF-8 (with or without a byte-order mark) or raise a one-line error."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        bad = data[err.start : err.start + 1].hex()
        line = data.count(b"\n", 0, err.start) + 1
        column = err.start - data.rfind(b"\n", 0, err.start)
        raise DelaysynError(
            f"not UTF-8 text (byte 0x{bad} at line {line}, column {column})", file=file
        ) from None


def _mark_text(mark: Any) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}"


def _yaml_error(err: yaml.YAMLError, file: str) -> DelaysynError:
    """One line from a PyYAML error: what is wrong and where."""
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    problem, context = getattr(err, "problem", None), getattr(err, "context", None)
    if problem and context and str(problem).startswith("but "):
        what = f"{context}, {problem}"  # "expected a single document in the stream, but found another"
    else:
        what = problem or context or (str(err).splitlines() or [type(err).__name__])[0]
    what = " ".join(str(what).split())
    where = f" at {_mark_text(mark)}" if mark is not None else ""
    return DelaysynError(f"invalid YAML{where}: {what}", file=file)


def _safe_yaml(text: str, file: str) -> Any:
    """``yaml.safe_load`` after an event scan that refuses aliases, deep nesting and duplicate keys."""
    try:
        _check_events(text, file)
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise _yaml_error(err, file) from None
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise DelaysynError("invalid YAML: nested too deeply", file=file) from None


def _check_events(text: str, file: str) -> None:
    """Scan PyYAML's event stream (nothing is constructed) before loading.

    Refuses anchors and aliases (alias bombs expand exponentially), nesting
    deeper than :data:`MAX_YAML_DEPTH` (the composer is recursive), and a
    scalar key given twice in one mapping (YAML would keep the last silently).
    """
    # one entry per open collection: the keys seen so far in a mapping (and
    # whether the next node is a key), or None for a sequence
    stack: list[tuple[set[str], list[bool]] | None] = []
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            raise DelaysynError(
                "YAML anchors and aliases (&name, *name) are not supported "
                f"(at {_mark_text(event.start_mark)})",
                file=file,
            )
        if isinstance(event, yaml.CollectionEndEvent):
            stack.pop()
            continue
        if not isinstance(event, yaml.NodeEvent):
            continue
        top = stack[-1] if stack else None
        if top is not None:
            keys, expect_key = top
            if expect_key[0] and isinstance(event, yaml.ScalarEvent):
                if event.value in keys:
                    raise DelaysynError(
                        f"invalid YAML at {_mark_text(event.start_mark)}: duplicate key {event.value!r}",
                        file=file,
                    )
                keys.add(event.value)
            expect_key[0] = not expect_key[0]
        if isinstance(event, yaml.CollectionStartEvent):
            if len(stack) >= MAX_YAML_DEPTH:
                raise DelaysynError(
                    f"YAML nested more than {MAX_YAML_DEPTH} levels deep (at {_mark_text(event.start_mark)})",
                    file=file,
                )
            stack.append((set(), [True]) if isinstance(event, yaml.MappingStartEvent) else None)


# ---------------------------------------------------------------------------
# generic helpers


def _join(path: str, key: Any) -> str:
    return f"{path}.{key}" if path else str(key)


def _suggestion(key: Any, allowed: Sequence[str]) -> str | None:
    """The allowed key closest to ``key`` (case-insensitive first, then difflib)."""
    text = str(key)
    for candidate in allowed:
        if candidate.lower() == text.lower():
            return candidate
    lowered = {candidate.lower(): candidate for candidate in allowed}
    close = difflib.get_close_matches(text.lower(), list(lowered), n=1, cutoff=0.6)
    return lowered[close[0]] if close else None


def _check_keys(mapping: Mapping, allowed: Sequence[str], path: str) -> None:
    """Raise for the first key not in ``allowed``, suggesting the closest one."""
    for key in mapping:
        if isinstance(key, str) and key in allowed:
            continue
        field = _join(path, key if isinstance(key, str) and key.strip() else repr(key))
        if path == "system" and key in _FAR_COEFF_NAMES:
            kernel = _FAR_COEFF_NAMES[key]
            raise DelaysynError(
                f"unknown key (a kernel on [-r2, -r1] is written as {kernel}: {{near: ..., far: ...}})",
                field=field,
            )
        hint = _suggestion(key, allowed)
        if hint is not None:
            raise DelaysynError(f"unknown key (did you mean {hint!r}?)", field=field)
        raise DelaysynError(f"unknown key (expected one of: {', '.join(allowed)})", field=field)


def _required(mapping: Mapping, key: str, path: str, hint: str) -> Any:
    value = mapping.get(key)
    if value is None:
        raise DelaysynError(f"missing; {hint}", field=_join(path, key))
    return value


def _mapping(value: Any, field: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise DelaysynError(f"expected a mapping (key: value), got {_describe(value)}", field=field)
    return value


def _plain_mapping(value: Any, field: str) -> dict[str, Any]:
    """An optional section kept as a plain dict (``synthesis``, ``sweep``)."""
    if value is None:
        return {}
    return dict(_mapping(value, field))


def _positive(value: Any, field: str) -> float:
    result = _number(value, field)
    if result <= 0:
        raise DelaysynError(f"must be > 0, got {_fmt(result)}", field=field)
    return result


# ---------------------------------------------------------------------------
# name and delay


def parse_synthesis(value: Any) -> dict[str, Any]:
    """The ``synthesis`` section: known keys only (:data:`SYNTHESIS_KEYS`), each value checked."""
    section = _plain_mapping(value, "synthesis")
    _check_keys(section, tuple(SYNTHESIS_KEYS), "synthesis")
    out: dict[str, Any] = {}
    for key, val in section.items():
        field, kind = f"synthesis.{key}", SYNTHESIS_KEYS[key]
        if val is None:
            continue
        if kind == "method":
            if val not in SYNTHESIS_METHODS:
                names = ", ".join(SYNTHESIS_METHODS)
                raise DelaysynError(f"expected one of {names}, got {_describe(val)}", field=field)
            out[key] = val
        elif kind == "alpha":  # 1-based block index -> alpha_i >= 0 of (56)
            alpha = {}
            for i, a in _mapping(val, field).items():
                if isinstance(i, bool) or not isinstance(i, int) or i < 1:
                    raise DelaysynError(f"keys are block indices 1, 2, ..., got {_describe(i)}", field=field)
                alpha[i] = _at_least(a, f"{field}.{i}", 0.0)
            out[key] = alpha
        elif kind.startswith("count"):
            low = 1 if kind == "count1" else 0
            if isinstance(val, bool) or not isinstance(val, int) or val < low:
                raise DelaysynError(f"expected a whole number >= {low}, got {_describe(val)}", field=field)
            out[key] = val
        else:
            out[key] = _positive(val, field) if kind == "positive" else _at_least(val, field, 0.0)
    return out


def _at_least(value: Any, field: str, low: float) -> float:
    result = _number(value, field)
    if result < low:
        raise DelaysynError(f"must be >= {_fmt(low)}, got {_fmt(result)}", field=field)
    return result


def _parse_name(value: Any, default: str) -> str:
    if value is None:
        return default
    if not isinstance(value, str) or not value.strip():
        raise DelaysynError(f"expected a non-empty string, got {_describe(value)}", field="name")
    return value


def parse_delay(value: Any) -> tuple[float, float]:
    """The ``delay`` section -> (r1, r2) with 0 <= r1 <= r2 and r2 > 0."""
    section = _mapping(value, "delay")
    _check_keys(section, DELAY_KEYS, "delay")
    r1 = _number(_required(section, "r1", "delay", "write r1: <number> (0 for no lower bound)"), "delay.r1")
    r2 = _number(_required(section, "r2", "delay", "write r2: <number>"), "delay.r2")
    return check_delay_interval(r1, r2, field="delay", keys=True)


def parse_breakpoints(value: Any) -> tuple[float, ...]:
    """``delay.breakpoints``: fixed points h in (0, r1], strictly increasing (checked by check_breaks)."""
    if value is None:
        return ()
    field = "delay.breakpoints"
    value = _as_list(value)
    if isinstance(value, Mapping | set | frozenset):
        raise DelaysynError(f"expected a list of delays, e.g. [0.5], got {_describe(value)}", field=field)
    if not isinstance(value, list):
        value = [value]
    out = tuple(_number(v, f"{field}[{i}]") for i, v in enumerate(value))
    for i in range(1, len(out)):
        if not out[i] > out[i - 1]:
            raise DelaysynError(
                f"must be strictly increasing, but {_fmt(out[i])} follows {_fmt(out[i - 1])}",
                field=f"{field}[{i}]",
            )
    return out


def _point_entries(value: Any) -> list[dict[str, Any]]:
    """The raw ``system.point_delays`` list: each entry's ``at`` and its constant matrices."""
    if value is None:
        return []
    field = "system.point_delays"
    value = _as_list(value)
    if not isinstance(value, list):
        raise DelaysynError(
            f"expected a list of point delays, e.g. [{{at: 0.5, A: [[...]]}}], got {_describe(value)}",
            field=field,
        )
    out = []
    for k, item in enumerate(value):
        where = f"{field}[{k}]"
        part = _mapping(item, where)
        _check_keys(part, POINT_KEYS, where)
        at = _required(part, "at", where, "write at: <delay h> or at: r (for r(t))")
        if at == "r":
            h = None
        else:
            try:
                h = _number(at, f"{where}.at")
            except DelaysynError:
                if not isinstance(at, str):
                    raise
                raise DelaysynError(
                    f"expected a delay h (a number) or r (for r(t)), got '{at}'", field=f"{where}.at"
                ) from None
            if not h > 0:
                raise DelaysynError(f"must be > 0, got {_fmt(h)} (x(t) itself is A1)", field=f"{where}.at")
        mats = {
            key: parse_constant_matrix(part[key], f"{where}.{key}")
            for key in POINT_DIMS
            if part.get(key) is not None
        }
        if not mats:
            raise DelaysynError("has no matrix (give at least one of A, B, C, D)", field=where)
        out.append({"at": h, "mats": mats, "field": where})
    return out


def _point_size(points: list[dict[str, Any]], dim: str) -> int:
    """The size ``dim`` (p or m) as the point delays fix it when no matrix of system (1) does."""
    for entry in points:
        for key, (rows, cols) in POINT_DIMS.items():
            if key in entry["mats"] and dim in (rows, cols):
                return entry["mats"][key].shape[0 if rows == dim else 1]
    return 0


def parse_point_delays(
    points: list[dict[str, Any]], sizes: tuple[int, int, int, int]
) -> tuple[PointDelay, ...]:
    """The checked point delays, each matrix of its size (absent ones zero)."""
    dims = dict(zip("npqm", sizes, strict=True))
    out = []
    for k, entry in enumerate(points):
        mats = {}
        for key, (rows, cols) in POINT_DIMS.items():
            if key in entry["mats"]:
                got = entry["mats"][key]
                for axis, what in enumerate(("row", "column")):
                    want = dims[(rows, cols)[axis]]
                    _check_dim(
                        got.shape[axis],
                        want,
                        what,
                        f"{entry['field']}.{key}",
                        _POINT_REASON[(rows, cols)[axis]],
                    )
                mats[key] = got
            else:
                mats[key] = np.zeros((dims[rows], dims[cols]))
        out.append(PointDelay(at=entry["at"], index=k, **mats))
    return tuple(out)


_POINT_REASON = {"n": "the size of A1", "p": "the number of inputs p", "m": "the number of outputs m"}


def check_breaks(
    breakpoints: Sequence[float],
    points: Sequence[PointDelay],
    kernels: Mapping[str, Kernel],
    r1: float,
    r2: float,
) -> None:
    """Every fixed point lies in (0, r1]; kernel pieces cover [-r2, 0] and do not end inside (-r2, -r1)."""
    for i, h in enumerate(breakpoints):
        if not 0 < h <= r1:
            raise DelaysynError(
                f"{_fmt(h)} is outside (0, r1] = (0, {_fmt(r1)}] "
                "(a fixed breakpoint cannot lie where r(t) moves)",
                field=f"delay.breakpoints[{i}]",
            )
    for pd in points:
        if pd.at is not None and not pd.at <= r1:
            raise DelaysynError(
                f"{_fmt(pd.at)} is above r1 = {_fmt(r1)} (a fixed point delay must be in (0, r1]; "
                "write at: r for the time-varying delay r(t))",
                field=f"system.point_delays[{pd.index}].at",
            )
    for kernel in kernels.values():
        for k, (lo, _, _) in enumerate(kernel.pieces):
            last = k == len(kernel.pieces) - 1
            if last and lo > -r2:
                raise DelaysynError(
                    f"the pieces end at tau = {_fmt(lo)} but the kernel is needed down to -r2 = {_fmt(-r2)}",
                    field=f"system.{kernel.name}.pieces[{k}].tau",
                )
            if not last and lo < -r2:
                raise DelaysynError(
                    f"a piece end at tau = {_fmt(lo)} lies below -r2 = {_fmt(-r2)}; only the last piece "
                    "may run below -r2 (the pieces after it are never used)",
                    field=f"system.{kernel.name}.pieces[{k}].tau",
                )
            if not last and not -r1 <= lo:
                raise DelaysynError(
                    f"a piece end at tau = {_fmt(lo)} lies below -r1 = {_fmt(-r1)}, where r(t) moves; "
                    "pieces may end only in [-r1, 0) (the last piece runs down to -r2 or beyond)",
                    field=f"system.{kernel.name}.pieces[{k}].tau",
                )


#: Two fixed points closer than this (relative to the larger delay) leave a segment whose Gram
#: matrix is singular to working precision (decomposition's own limit on a segment's length).
MIN_GAP = 1e-8


def _fixed_point_fields(problem: Problem) -> list[tuple[float, str]]:
    """Every named fixed point and the field that names it."""
    out = [(h, f"delay.breakpoints[{i}]") for i, h in enumerate(problem.breakpoints)]
    out += [
        (pd.at, f"system.point_delays[{pd.index}].at") for pd in problem.point_delays if pd.at is not None
    ]
    for kernel in problem.kernels.values():
        out += [
            (-lo, f"system.{kernel.name}.pieces[{k}].tau") for k, (lo, _, _) in enumerate(kernel.pieces[:-1])
        ]
    return out


def check_gaps(problem: Problem, r1: float) -> None:
    """Raise when two distinct fixed points (r1 counted) are closer than :data:`MIN_GAP` relative."""
    named = _fixed_point_fields(problem)
    points = sorted({0.0, float(r1), *(h for h, _ in named if 0 < h <= r1)})
    for lo, hi in zip(points, points[1:], strict=False):
        if hi - lo > MIN_GAP * max(1.0, hi) or {lo, hi} <= {0.0, float(r1)}:
            continue  # (a short [-r1, 0] of its own is decomposition's "too short" NumericalError)
        field = next((f for h, f in named if h == hi and hi != r1), None) or next(
            (f for h, f in named if h == lo), "delay.r1"
        )
        other = "r1" if r1 in (lo, hi) else ("tau = 0" if lo == 0 else "another fixed point")
        raise DelaysynError(
            f"{_fmt(hi if field != 'delay.r1' else lo)} is within {hi - lo:.3g} of {other} ({_fmt(lo)} and "
            f"{_fmt(hi)}): the segment between them is too short for its Gram matrix; "
            "write one point for both",
            field=field,
        )


# ---------------------------------------------------------------------------
# matrices


def _rows(value: Any, field: str) -> list[list[Any]]:
    """Check the shape of a nested-list matrix (a plain scalar is a 1 x 1 matrix; numpy arrays too)."""
    if isinstance(value, np.ndarray):
        value = value.tolist() if value.ndim else value.item()
    if not isinstance(value, list):
        if isinstance(value, Mapping):
            raise DelaysynError("expected a matrix (a list of rows), got a mapping", field=field)
        return [[value]]
    if not value:
        raise DelaysynError("is an empty list (leave the key out for a zero matrix)", field=field)
    if not any(isinstance(row, list) for row in value):
        raise DelaysynError(
            "is a flat list; write a matrix as a list of rows: [[1, 2]] for a row, [[1], [2]] for a column",
            field=field,
        )
    for i, row in enumerate(value):
        if not isinstance(row, list):
            raise DelaysynError(
                f"expected a list (a matrix row), got {_describe(row)}", field=f"{field}[{i}]"
            )
        if not row:
            raise DelaysynError("is an empty row", field=f"{field}[{i}]")
        if len(row) != len(value[0]):
            raise DelaysynError(
                f"row {i} has {_entries(len(row))} but row 0 has {len(value[0])} (rows must be equally long)",
                field=field,
            )
    return value


def parse_constant_matrix(value: Any, field: str) -> Matrix:
    """A constant matrix: a nested list of finite numbers -> float array (rows, cols)."""
    rows = _rows(value, field)
    out = np.empty((len(rows), len(rows[0])), dtype=float)
    for i, row in enumerate(rows):
        for j, entry in enumerate(row):
            entry_field = f"{field}[{i}][{j}]" if isinstance(value, list) else field
            out[i, j] = _number(entry, entry_field)
    return out


#: The zero entry of absent kernels (expressions are immutable, so one is shared).
_ZERO = const(0.0)


def _kernel_entry(entry: Any, field: str) -> Expr:
    """A kernel entry: a number (-> constant expression) or a formula in tau."""
    if isinstance(entry, str):
        try:
            return parse(entry, variables=("tau",), allow_comparisons=True)
        except DelaysynError as err:
            raise err.with_context(field=field) from None
    if isinstance(entry, bool) or not isinstance(entry, int | float):
        raise DelaysynError(f"expected a number or a formula in tau, got {_describe(entry)}", field=field)
    return const(_number(entry, field))


def _expr_matrix(value: Any, field: str) -> tuple[tuple[Expr, ...], ...]:
    rows = _rows(value, field)
    scalar = not isinstance(value, list)
    return tuple(
        tuple(_kernel_entry(entry, field if scalar else f"{field}[{i}][{j}]") for j, entry in enumerate(row))
        for i, row in enumerate(rows)
    )


def _shape(matrix: Matrix | tuple) -> tuple[int, int]:
    if isinstance(matrix, np.ndarray):
        return matrix.shape  # type: ignore[return-value]
    return len(matrix), len(matrix[0])


def parse_kernel(name: str, value: Any) -> tuple[Kernel, str]:
    """A kernel given as one matrix or as ``{near: ..., far: ...}``.

    Returns the kernel and the field path to use in size messages.
    """
    field = f"system.{name}"
    if isinstance(value, Mapping):
        _check_keys(value, KERNEL_SPLIT_KEYS, field)
        if "pieces" in value:
            if value.get("near") is not None or value.get("far") is not None:
                raise DelaysynError("gives pieces beside near/far (write one of the two forms)", field=field)
            return _parse_pieces(name, value["pieces"])
        if value.get("near") is None and value.get("far") is None:
            raise DelaysynError(
                "is a mapping without near and far (write one matrix, or {near: <matrix>, far: <matrix>})",
                field=field,
            )
        for key, other in (("near", "far"), ("far", "near")):
            if value.get(key) is None:
                raise DelaysynError(
                    f"{other!r} is given without {key!r} (a split kernel needs both, "
                    f"or write one matrix for all of [-r2, 0])",
                    field=field,
                )
        near = _expr_matrix(value["near"], f"{field}.near")
        far = _expr_matrix(value["far"], f"{field}.far")
        if _shape(near) != _shape(far):
            raise DelaysynError(
                "is {} x {}, but {}.near is {} x {} (near and far must have the same size)".format(
                    *_shape(far), field, *_shape(near)
                ),
                field=f"{field}.far",
            )
        return Kernel(name, near, far, True), f"{field}.near"
    matrix = _expr_matrix(value, field)
    return Kernel(name, matrix, matrix, False), field


def _parse_pieces(name: str, value: Any) -> tuple[Kernel, str]:
    """``{pieces: [{tau: [lo, hi], value: <matrix>}, ...]}``: contiguous pieces from tau = 0 outwards."""
    field = f"system.{name}.pieces"
    value = _as_list(value)
    if not isinstance(value, list) or not value:
        raise DelaysynError(
            "expected a non-empty list of pieces, e.g. [{tau: [-1, 0], value: [[...]]}, ...]", field=field
        )
    pieces = []
    for k, item in enumerate(value):
        where = f"{field}[{k}]"
        part = _mapping(item, where)
        _check_keys(part, PIECE_KEYS, where)
        ends = _as_list(_required(part, "tau", where, "write tau: [<lower end>, <upper end>]"))
        if not isinstance(ends, list) or len(ends) != 2:
            raise DelaysynError(f"expected [lower, upper], got {_describe(ends)}", field=f"{where}.tau")
        lo, hi = (_number(e, f"{where}.tau[{i}]") for i, e in enumerate(ends))
        if not lo < hi:
            raise DelaysynError(
                f"[{_fmt(lo)}, {_fmt(hi)}] is empty (the lower end comes first)", field=f"{where}.tau"
            )
        want = 0.0 if k == 0 else pieces[-1][0]
        if hi != want:
            said = "the first piece must end at tau = 0" if k == 0 else f"must start where piece {k - 1} ends"
            where_end = "" if k == 0 else f" (tau = {_fmt(want)})"
            raise DelaysynError(
                f"ends at tau = {_fmt(hi)}; {said}{where_end}, pieces run from 0 outwards",
                field=f"{where}.tau",
            )
        matrix = _expr_matrix(_required(part, "value", where, "write value: <matrix>"), f"{where}.value")
        if k and _shape(matrix) != _shape(pieces[0][2]):
            raise DelaysynError(
                "is {} x {}, but piece 0 is {} x {} (every piece must have the same size)".format(
                    *_shape(matrix), *_shape(pieces[0][2])
                ),
                field=f"{where}.value",
            )
        pieces.append((lo, hi, matrix))
    first = pieces[0][2]
    return Kernel(name, first, pieces[-1][2], True, pieces=tuple(pieces)), f"{field}[0].value"


def _zero_kernel(name: str, rows: int, cols: int) -> Kernel:
    matrix = tuple(tuple(_ZERO for _ in range(cols)) for _ in range(rows))
    return Kernel(name, matrix, matrix, False)


def _entries(count: int) -> str:
    return "1 entry" if count == 1 else f"{count} entries"


def _plural(count: int, word: str) -> str:
    """``1 row``, ``2 rows``."""
    return f"{count} {word}" if count == 1 else f"{count} {word}s"


def _check_dim(actual: int, expected: int, what: str, field: str, reason: str) -> None:
    """Raise ``has 3 rows, expected 2 (the size of A1)`` when the sizes differ."""
    if actual != expected:
        raise DelaysynError(f"has {_plural(actual, what)}, expected {expected} ({reason})", field=field)


# Which dimension each matrix of (1) fixes or must match: (rows, cols) in terms of n, p, q, m.
_DIMS = {
    "A1": ("n", "n"),
    "A2": ("n", "n"),
    "B1": ("n", "p"),
    "B2": ("n", "p"),
    "C1": ("m", "n"),
    "C2": ("m", "n"),
    "B4": ("m", "p"),
    "B5": ("m", "p"),
    "D1": ("n", "q"),
    "D2": ("m", "q"),
}
# The order in which the keys fix a size (the first given one wins).
_SIZE_SOURCES = {
    "p": ("B1", "B2", "B4", "B5"),
    "q": ("D1", "D2"),
    "m": ("C1", "C2", "B4", "B5", "D2"),
}


def _size_reason(dim: str, source: str | None) -> str:
    if dim == "n":
        return "the size of A1"
    if source is None:  # fixed by a point delay's matrix (or 0 when nothing fixes it)
        return f"{_POINT_REASON[dim]}, from system.point_delays"
    axis = "rows" if _DIMS[source][0] == dim else "columns"
    return f"the number of {axis} of {source}"


def parse_system(value: Any) -> dict[str, Any]:
    """The ``system`` section: constant matrices, kernels and the sizes n, p, q, m.

    Returns a dict with the constant arrays by name, ``kernels`` (all four),
    ``sizes`` = (n, p, q, m) and ``p_source`` (the key that fixed p, or None).
    """
    section = _mapping(value, "system")
    _check_keys(section, SYSTEM_KEYS, "system")
    given: dict[str, Any] = {}
    fields: dict[str, str] = {}
    for key in SYSTEM_KEYS:
        entry = section.get(key)
        if entry is None or key == "point_delays":
            continue
        if key in KERNEL_NAMES:
            given[key], fields[key] = parse_kernel(key, entry)
        else:
            given[key], fields[key] = parse_constant_matrix(entry, f"system.{key}"), f"system.{key}"
    if "A1" not in given:
        raise DelaysynError("missing; every system needs A1 (n x n)", field="system.A1")
    rows, cols = _shape(given["A1"])
    if rows != cols:
        raise DelaysynError(f"must be square, got {rows} x {cols}", field="system.A1")
    sizes: dict[str, int] = {"n": rows}
    sources: dict[str, str | None] = {"n": "A1"}
    points = _point_entries(section.get("point_delays"))
    for dim, keys in _SIZE_SOURCES.items():
        source = next((key for key in keys if key in given), None)
        sources[dim] = source
        if source is None:
            sizes[dim] = _point_size(points, dim)
        else:
            axis = 0 if _DIMS[source][0] == dim else 1
            sizes[dim] = _shape(_matrix_of(given[source]))[axis]
    for key in SYSTEM_KEYS:
        if key not in given:
            continue
        shape = _shape(_matrix_of(given[key]))
        for axis, what in enumerate(("row", "column")):
            dim = _DIMS[key][axis]
            _check_dim(shape[axis], sizes[dim], what, fields[key], _size_reason(dim, sources[dim]))
    n, p, q, m = sizes["n"], sizes["p"], sizes["q"], sizes["m"]
    out: dict[str, Any] = {"sizes": (n, p, q, m), "p_source": sources["p"]}
    out["point_delays"] = points
    for key in ("A1", "B1", "C1", "B4", "D1", "D2"):
        rows_dim, cols_dim = _DIMS[key]
        out[key] = given[key] if key in given else np.zeros((sizes[rows_dim], sizes[cols_dim]))
    kernels = {}
    for key in ("A2", "B2", "C2", "B5"):
        rows_dim, cols_dim = _DIMS[key]
        kernels[key] = given[key] if key in given else _zero_kernel(key, sizes[rows_dim], sizes[cols_dim])
    out["kernels"] = kernels
    return out


def _matrix_of(item: Matrix | Kernel) -> Matrix | tuple:
    return item.on(0, 0, False) if isinstance(item, Kernel) else item


#: Points per segment at which kernel entries are checked to be finite.


def _kernel_segments(
    kernel: Kernel, breaks: tuple[float, ...], r1: float, r2: float
) -> list[tuple[str, str, float, float, bool]]:
    """(segment, interval text, a, b, variable) for each non-empty segment the kernel's matrices cover.

    An unsplit kernel is checked on the same segments as a split one (the decomposition's
    own check of them is then a cached result), and named by its whole interval [-r2, 0].
    """
    out = []
    for name, a, b, variable in segment_spans(breaks, r1, r2):
        if kernel.pieces:
            text = f"[{_fmt(a)}, {_fmt(b)}]"
        elif kernel.split:
            text = "[-r2, -r1]" if variable else ("[-r1, 0]" if name == "near" else f"[{_fmt(a)}, {_fmt(b)}]")
        else:
            text = "[-r2, 0]"
        out.append((name, text, a, b, variable))
    return out


def check_kernels_finite(
    kernels: Mapping[str, Kernel],
    r1: float,
    r2: float,
    breakpoints: Sequence[float] = (),
    points: Sequence[PointDelay] = (),
) -> None:
    """Raise unless every kernel entry is provably bounded on its segment (e.g. not ``ln(tau + 0.5)``).

    The proof is by the entry's interval enclosures (:mod:`delaysyn.enclosure`), so
    a pole between any two sample points is found too.
    """
    named = {*breakpoints, *(pd.at for pd in points if pd.at is not None)}
    for kernel in kernels.values():
        named.update(kernel.piece_ends())
    breaks = fixed_breaks(named, r1)
    for kernel in kernels.values():
        for segment, interval, a, b, variable in _kernel_segments(kernel, breaks, r1, r2):
            matrix = kernel.on(a, b, variable)
            entries = [(i, j, e) for i, row in enumerate(matrix) for j, e in enumerate(row)]
            entries = [(i, j, e) for i, j, e in entries if not isinstance(e, Const)]
            try:  # one enclosure pass for the whole matrix
                partition_of(tuple(e for _, _, e in entries), a, b, tight=False)
            except Unbounded as exc:
                i, j, _ = entries[exc.index]
                raise DelaysynError(
                    f"unbounded near tau = {exc.where:.12g} (a pole, log of 0, sqrt of a negative "
                    f"number or an overflow; a kernel must be bounded on {interval})",
                    field=kernel.field(segment, i, j, (a, b)),
                ) from None


# ---------------------------------------------------------------------------
# supply rate (32)


def _sized_matrix(value: Any, field: str, rows: int, cols: int, rows_why: str, cols_why: str) -> Matrix:
    matrix = parse_constant_matrix(value, field)
    _check_dim(matrix.shape[0], rows, "row", field, rows_why)
    _check_dim(matrix.shape[1], cols, "column", field, cols_why)
    return matrix


def _check_symmetric(matrix: Matrix, field: str) -> None:
    gap = float(np.max(np.abs(matrix - matrix.T))) if matrix.size else 0.0
    if gap > _SYMMETRY_RTOL * max(1.0, float(np.max(np.abs(matrix)))):
        raise DelaysynError(f"must be symmetric (the largest |X - X'| entry is {gap:.3g})", field=field)


def parse_supply(value: Any, m: int, q: int) -> Supply:
    """The ``supply`` section (default ``l2_gain``) for m outputs and q disturbances."""
    if value is None:
        return Supply("l2_gain")
    section = _mapping(value, "supply")
    kind = section.get("type")
    if kind is None:
        raise DelaysynError(f"missing; one of {', '.join(SUPPLY_TYPES)}", field="supply.type")
    if kind not in SUPPLY_TYPES:
        hint = _suggestion(kind, SUPPLY_TYPES) if isinstance(kind, str) else None
        extra = f"; did you mean {hint!r}?" if hint else ""
        shown = repr(kind) if isinstance(kind, str) else _describe(kind)
        raise DelaysynError(
            f"unknown type {shown} (expected l2_gain, passivity or general{extra})",
            field="supply.type",
        )
    _check_keys(section, SUPPLY_KEYS[kind], "supply")
    if kind == "l2_gain":
        gamma = section.get("gamma")
        return Supply("l2_gain", gamma=None if gamma is None else _positive(gamma, "supply.gamma"))
    if kind == "passivity":
        if m != q or m == 0:
            raise DelaysynError(
                f"passivity needs as many outputs z as disturbances w (m = q >= 1), got m = {m}, q = {q}",
                field="supply",
            )
        epsilon = section.get("epsilon")
        eps = DEFAULT_PASSIVITY_EPSILON if epsilon is None else _positive(epsilon, "supply.epsilon")
        return Supply(
            "passivity", J1=-eps * np.eye(m), Jt=np.zeros((m, m)), J2=np.eye(m), J3=np.zeros((m, m))
        )
    return _general_supply(section, m, q)


def _general_supply(section: Mapping, m: int, q: int) -> Supply:
    """``type: general``: J1 (required), Jt, J2, J3 (zero when absent), checked against (32)."""
    if m == 0:
        raise DelaysynError("a general supply rate needs an output z (m >= 1), got m = 0", field="supply")
    why_m, why_q = "m, the number of outputs z", "q, the number of disturbances w"
    J1_value = _required(section, "J1", "supply", "write J1: <m x m negative definite matrix>")
    J1 = _sized_matrix(J1_value, "supply.J1", m, m, why_m, why_m)
    Jt = _optional_sized(section, "Jt", m, m, why_m, why_m)
    J2 = _optional_sized(section, "J2", m, q, why_m, why_q)
    J3 = _optional_sized(section, "J3", q, q, why_q, why_q)
    _check_symmetric(J1, "supply.J1")
    _check_symmetric(J3, "supply.J3")
    J1 = (J1 + J1.T) / 2
    J3 = (J3 + J3.T) / 2
    scale = max(1.0, float(np.max(np.abs(J1))))
    largest = float(np.max(np.linalg.eigvalsh(J1)))
    if largest >= -_DEFINITE_RTOL * scale:
        raise DelaysynError(
            f"must be negative definite, its largest eigenvalue is {largest:.6g}", field="supply.J1"
        )
    form = Jt.T @ np.linalg.solve(J1, Jt)
    form = (form + form.T) / 2
    top = float(np.max(np.linalg.eigvalsh(form)))
    if top > 1e-9 * max(1.0, float(np.max(np.abs(form)))):  # pragma: no cover - implied by J1 < 0
        raise DelaysynError(f"Jt' J1^-1 Jt must be <= 0, its largest eigenvalue is {top:.6g}", field="supply")
    return Supply("general", J1=J1, Jt=Jt, J2=J2, J3=J3)


def _optional_sized(section: Mapping, key: str, rows: int, cols: int, rows_why: str, cols_why: str) -> Matrix:
    value = section.get(key)
    if value is None:
        return np.zeros((rows, cols))
    return _sized_matrix(value, f"supply.{key}", rows, cols, rows_why, cols_why)


# ---------------------------------------------------------------------------
# controller and basis


def parse_controller(value: Any, n: int, p: int, p_source: str | None) -> tuple[Matrix, bool]:
    """The ``controller`` section -> (K, K_given); K is p x n, zero when absent."""
    if value is None:
        return np.zeros((p, n)), False
    section = _mapping(value, "controller")
    _check_keys(section, CONTROLLER_KEYS, "controller")
    if section.get("K") is None:
        return np.zeros((p, n)), False
    if p == 0:
        raise DelaysynError(
            "the system has no input u (p = 0: none of system.B1, B2, B4, B5 is given)", field="controller.K"
        )
    K = parse_constant_matrix(section["K"], "controller.K")
    _check_dim(K.shape[0], p, "row", "controller.K", _size_reason("p", p_source))
    _check_dim(K.shape[1], n, "column", "controller.K", "the size of A1")
    return K, True


def _formula_list(value: Any, field: str, *, non_empty: bool) -> tuple[Expr, ...]:
    if not isinstance(value, list):
        raise DelaysynError(f"expected a list of formulas in tau, got {_describe(value)}", field=field)
    if non_empty and not value:
        raise DelaysynError('must not be empty (f needs at least one function, e.g. ["1"])', field=field)
    return tuple(_kernel_entry(entry, f"{field}[{i}]") for i, entry in enumerate(value))


def parse_basis(value: Any) -> BasisOptions:
    """The ``basis`` section: per-segment f and phi, ``extra_f`` and ``degree``."""
    if value is None:
        return BasisOptions()
    section = _mapping(value, "basis")
    _check_keys(section, BASIS_KEYS, "basis")
    user: dict[str, dict[str, tuple[Expr, ...]]] = {}
    for segment in ("near", "far"):
        if section.get(segment) is None:
            continue
        field = f"basis.{segment}"
        part = _mapping(section[segment], field)
        _check_keys(part, BASIS_SEGMENT_KEYS, field)
        f_value = _required(part, "f", field, "write f: [<formula>, ...]")
        phi_value = part.get("phi")
        user[segment] = {
            "f": _formula_list(f_value, f"{field}.f", non_empty=True),
            "phi": () if phi_value is None else _formula_list(phi_value, f"{field}.phi", non_empty=False),
        }
    extra = section.get("extra_f")
    extra_f = () if extra is None else _formula_list(extra, "basis.extra_f", non_empty=False)
    degree = section.get("degree")
    if degree is None:
        degree = 0
    elif isinstance(degree, bool) or not isinstance(degree, int):
        raise DelaysynError(f"expected a whole number >= 0, got {_describe(degree)}", field="basis.degree")
    elif not 0 <= degree <= MAX_DEGREE:
        raise DelaysynError(f"must be between 0 and {MAX_DEGREE}, got {degree}", field="basis.degree")
    return BasisOptions(user=user or None, extra_f=extra_f, degree=degree)
