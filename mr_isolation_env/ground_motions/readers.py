"""Readers for ground-motion files: the benchmark's two-column text format,
PEER NGA ``.AT2`` files, plain CSV/whitespace tables and in-memory arrays.

Every reader converts to m/s² on load and fails on malformed input with a
:class:`~.record.RecordFormatError` (a ``ValueError``) whose message names
the file and the 1-based line number.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .catalog import BENCHMARK_DT, entry_for_file
from .record import GroundMotion, RecordFormatError, _check_positive_dt, unit_factor

__all__ = [
    "GroundMotionComponent",
    "read_benchmark_txt",
    "read_at2",
    "read_at2_pair",
    "read_csv",
    "from_array",
]

PathLike = str | os.PathLike


# -- low-level helpers --------------------------------------------------------
def _read_lines(path: PathLike) -> list[str]:
    """The file's lines (split on "\\n" only, so numbers match an editor's)."""
    data = Path(path).read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise RecordFormatError(f"not a text file (undecodable byte {data[exc.start]:#04x})",
                                path, line) from None
    return text.split("\n")


def _to_float(token: str, path: PathLike, line: int) -> float:
    try:
        value = float(token)
    except ValueError:
        raise RecordFormatError(f"not a number: {token[:40]!r}", path, line) from None
    if not math.isfinite(value):
        raise RecordFormatError(f"non-finite value {token[:40]!r}", path, line)
    return value


def _check_scaled(values: np.ndarray, lines: Sequence[int], path: PathLike) -> None:
    """Raise if unit conversion overflowed (names the row's line)."""
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise RecordFormatError("value overflows after unit conversion", path, lines[bad[0]])


def _dt_argument(dt: Any, path: PathLike) -> float:
    try:
        return _check_positive_dt(dt, "dt")
    except ValueError as exc:
        raise RecordFormatError(str(exc), path) from None


def _units_argument(units: str, path: PathLike) -> float:
    try:
        return unit_factor(units)
    except ValueError as exc:
        raise RecordFormatError(str(exc), path) from None


def _build(path: PathLike, last_line: int, **kwargs: Any) -> GroundMotion:
    """Construct a GroundMotion, turning validation errors into file errors."""
    try:
        return GroundMotion(**kwargs)
    except ValueError as exc:
        raise RecordFormatError(str(exc), path, last_line) from None


def _table(path: PathLike, comment: Sequence[str], delimiter: str | None,
           header: bool | None, ncols: int | None) -> tuple[np.ndarray, list[int], list[str]]:
    """Parse a numeric table; return (values (rows, cols), line numbers, comments).

    ``delimiter=None`` splits on whitespace, or on "," / ";" when the first
    data row contains one.  ``header=None`` skips a first row whose tokens
    are all non-numeric.  ``ncols=None``: all rows must have the first
    row's column count.
    """
    lines = _read_lines(path)
    rows: list[list[float]] = []
    numbers: list[int] = []
    comments: list[str] = []
    first = True
    for lineno, raw in enumerate(lines, start=1):
        text = raw.strip()
        if not text:
            continue
        if text[0] in comment:
            comments.append(text[1:].strip())
            continue
        for mark in comment:
            text = text.split(mark, 1)[0].strip()
        if not text:
            continue
        if first and delimiter is None:
            delimiter = "," if "," in text else ";" if ";" in text else ""
        parts = [p.strip() for p in text.split(delimiter)] if delimiter else text.split()
        if first:
            first = False
            if header or (header is None and not any(_is_number(p) for p in parts)):
                continue
        expected = ncols if ncols is not None else (len(rows[0]) if rows else len(parts))
        if len(parts) != expected:
            raise RecordFormatError(
                f"expected {expected} columns, found {len(parts)}", path, lineno)
        for p in parts:
            if not p:
                raise RecordFormatError("empty field", path, lineno)
        rows.append([_to_float(p, path, lineno) for p in parts])
        numbers.append(lineno)
    if not rows:
        if not any(s.strip() for s in lines):
            raise RecordFormatError("empty file", path, 1)
        last = max(i for i, s in enumerate(lines, start=1) if s.strip())
        raise RecordFormatError("no data rows (only comments or a header)", path, last)
    return np.asarray(rows, dtype=np.float64), numbers, comments


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


# -- the benchmark's two-column text format -----------------------------------
def read_benchmark_txt(
    path: PathLike,
    name: str | None = None,
    *,
    dt: float | None = None,
    units: str = "cm/s2",
    event: str | None = None,
    station: str | None = None,
    stand_in: bool = False,
    processing_differs: bool = False,
    footnote: str = "",
) -> GroundMotion:
    """Read a record in the benchmark's format: two whitespace/tab separated
    columns (column 1 -> ``fn``, column 2 -> ``fp``), lines starting with
    ``%`` are comments.

    Args:
        path: the file.  A benchmark file name (``newhall.txt`` ...
            ``erzikan.txt``) sets the thesis name, event, station and
            component names (see :mod:`.catalog`).
        name: record name (default: the thesis name, else the file stem).
        dt: sampling interval, s (default 0.005, the benchmark's).
        units: units of the file (default ``"cm/s2"``; converted to m/s²).
        event, station, stand_in, processing_differs, footnote: override
            the metadata (see :class:`GroundMotion`).

    Raises:
        RecordFormatError: malformed file, naming the file and line.
    """
    step = _dt_argument(BENCHMARK_DT if dt is None else dt, path)
    factor = _units_argument(units, path)
    values, lines, comments = _table(path, ("%",), None, False, 2)
    values = values * factor
    _check_scaled(values, lines, path)
    entry = entry_for_file(Path(path).name)
    metadata: dict[str, Any] = {"format": "benchmark-txt", "units": units,
                                "header": "\n".join(comments)}
    if entry is not None:
        metadata["benchmark_file"] = entry.filename
        if entry.note:
            metadata["note"] = entry.note
    return _build(
        path, lines[-1],
        name=name or (entry.name if entry else Path(path).stem),
        dt=step, fn=values[:, 0], fp=values[:, 1],
        station=station if station is not None else (entry.station if entry else ""),
        event=event if event is not None else (entry.event if entry else ""),
        source=str(path), stand_in=stand_in, processing_differs=processing_differs,
        footnote=footnote,
        component_names=entry.component_names if entry else ("column 1", "column 2"),
        metadata=metadata,
    )


# -- plain CSV / whitespace tables and arrays -----------------------------------
def read_csv(
    path: PathLike,
    dt: float,
    units: str = "m/s2",
    *,
    name: str | None = None,
    columns: tuple[int, int] = (0, 1),
    delimiter: str | None = None,
    header: bool | None = None,
    **meta: Any,
) -> GroundMotion:
    """Read a plain table of accelerations with an explicit ``dt`` and units.

    Args:
        path: the file.  Rows separated by newlines; fields by ``delimiter``
            (default: "," or ";" if the first row has one, else whitespace).
            Lines starting with ``#`` or ``%`` are comments.
        dt: sampling interval, s.
        units: ``"m/s2"``, ``"cm/s2"`` or ``"g"`` (aliases accepted).
        name: record name (default: the file stem).
        columns: the two 0-based columns used as (fn, fp), e.g. (1, 2) to
            skip a time column.
        header: skip the first data row (``None``: skip it only when none of
            its fields is a number).
        **meta: further :class:`GroundMotion` fields (station, event, ...).

    Raises:
        RecordFormatError: malformed file, naming the file and line.
    """
    step = _dt_argument(dt, path)
    factor = _units_argument(units, path)
    values, lines, _ = _table(path, ("#", "%"), delimiter, header, None)
    ncols = values.shape[1]
    if len(columns) != 2 or any(not 0 <= c < ncols for c in columns):
        raise RecordFormatError(
            f"columns {tuple(columns)!r} not available in a {ncols}-column table", path, lines[0])
    data = values[:, list(columns)] * factor
    _check_scaled(data, lines, path)
    meta.setdefault("metadata", {"format": "csv", "units": units, "columns": tuple(columns)})
    return _build(path, lines[-1], name=name or Path(path).stem, dt=step,
                  fn=data[:, 0], fp=data[:, 1], source=meta.pop("source", str(path)), **meta)


def from_array(
    fn: Any,
    fp: Any,
    dt: float,
    units: str = "m/s2",
    *,
    name: str = "array",
    source: str = "array",
    **meta: Any,
) -> GroundMotion:
    """Build a record from two 1-D arrays sampled at ``dt`` s, given in
    ``units`` (``"m/s2"``, ``"cm/s2"`` or ``"g"``).  ``**meta``: further
    :class:`GroundMotion` fields (station, event, stand_in, footnote, ...).

    Raises:
        ValueError: unknown units (listing the valid ones) or invalid data.
    """
    factor = unit_factor(units)
    a = np.asarray(fn, dtype=np.float64) * factor
    b = np.asarray(fp, dtype=np.float64) * factor
    meta.setdefault("metadata", {"format": "array", "units": units})
    return GroundMotion(name=name, dt=dt, fn=a, fp=b, source=source, **meta)


# -- PEER NGA .AT2 --------------------------------------------------------------
_NUM = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
_NGA_NPTS = re.compile(r"NPTS\s*=\s*(\d+)\s*,?\s*DT\s*=\s*" + _NUM, re.IGNORECASE)
_LEGACY_NPTS = re.compile(r"^\s*(\d+)\s+" + _NUM + r"\s+NPTS\s*,\s*DT", re.IGNORECASE)
_UNITS = re.compile(r"\bUNITS\s+OF\s+(\S+)", re.IGNORECASE)


@dataclass(frozen=True, eq=False)
class GroundMotionComponent:
    """One component read from a PEER ``.AT2`` file.

    Attributes:
        accel: acceleration, m/s² (read-only float64).
        dt: sampling interval, s.
        path: the file.
        event, date, station, component: parsed from header line 2
            (best effort; ``date`` may be empty).
        units: units as the header states them (line 3), e.g. "G".
        header_format: "NGA-West2" ("TIME SERIES", ``NPTS=…, DT=…``),
            "NGA-West1" ("TIME HISTORY", ``NPTS=…, DT=… SEC``) or
            "PEER-legacy" (``4000 0.0100 NPTS, DT``).
        header: the four header lines as read.
    """

    accel: np.ndarray = field(repr=False)
    dt: float
    path: str
    event: str = ""
    date: str = ""
    station: str = ""
    component: str = ""
    units: str = ""
    header_format: str = ""
    header: tuple[str, ...] = field(default=(), repr=False)

    @property
    def npts(self) -> int:
        """Number of samples."""
        return int(self.accel.size)

    @property
    def duration(self) -> float:
        """``npts * dt``, s."""
        return self.npts * self.dt


def _split_title(title: str) -> tuple[str, str, str, str]:
    """(event, date, station, component) from AT2 header line 2, best effort.

    NGA-West2: "Imperial Valley-02, 5/19/1940, El Centro Array #9, 180";
    NGA-West1: "IMPERIAL VALLEY 05/19/40 0439, EL CENTRO ARRAY #9, 180".
    """
    parts = [p.strip() for p in title.split(",")]
    if len(parts) < 3:
        return title.strip(), "", "", ""
    event, component = parts[0], parts[-1]
    middle = parts[1:-1]
    date = ""
    if middle and re.fullmatch(r"\d{1,2}/\d{1,2}/\d{2,4}", middle[0]):
        date = middle.pop(0)
    else:
        m = re.search(r"\s(\d{1,2}/\d{1,2}/\d{2,4})(\s+\d{3,4})?$", event)
        if m:
            date, event = m.group(1), event[: m.start()].strip()
    return event, date, ", ".join(middle), component


def read_at2(path: PathLike) -> GroundMotionComponent:
    """Read one component from a PEER NGA ``.AT2`` file.

    Header: line 1 title, line 2 "event, date, station, component", line 3
    "ACCELERATION TIME SERIES IN UNITS OF G" (units: G, CM/S/S, CM/S^2,
    GAL, M/S/S ...), line 4 one of ``NPTS=  4000, DT=   .0100 SEC``,
    ``NPTS=4000, DT=.01`` (NGA-West1/West2) or ``4000 0.0100 NPTS, DT``
    (legacy PEER).  Then NPTS values, any number per line.

    Raises:
        RecordFormatError: malformed file (missing header fields, bad token,
            NPTS mismatch, non-positive DT, ...), naming the file and line.
    """
    lines = _read_lines(path)
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise RecordFormatError("empty file", path, 1)
    if len(lines) < 4:
        raise RecordFormatError(
            f"file ends at line {len(lines)}, inside the 4-line PEER header", path, len(lines))
    header = tuple(s.rstrip("\r") for s in lines[:4])
    if "ACCEL" not in header[2].upper():
        raise RecordFormatError(
            f"header line 3 does not announce an acceleration time series: {header[2].strip()[:60]!r}",
            path, 3)
    m_units = _UNITS.search(header[2])
    if m_units is None:
        raise RecordFormatError("header line 3 has no 'UNITS OF ...' field", path, 3)
    units = m_units.group(1).rstrip(".,;")
    try:
        factor = unit_factor(units)
    except ValueError as exc:
        raise RecordFormatError(str(exc), path, 3) from None
    m = _NGA_NPTS.search(header[3])
    fmt = "NGA-West2" if "SERIES" in header[2].upper() else "NGA-West1"
    if m is None:
        m = _LEGACY_NPTS.search(header[3])
        fmt = "PEER-legacy"
    if m is None:
        raise RecordFormatError(
            f"header line 4 lacks the NPTS and DT fields: {header[3].strip()[:60]!r}", path, 4)
    try:
        npts, dt = int(m.group(1)), float(m.group(2))
    except ValueError:
        raise RecordFormatError("unreadable NPTS or DT", path, 4) from None
    try:
        _check_positive_dt(dt, "DT")
    except ValueError as exc:
        raise RecordFormatError(str(exc), path, 4) from None
    if npts < 1:
        raise RecordFormatError(f"NPTS must be >= 1, got {npts}", path, 4)
    values: list[float] = []
    last = 4
    for lineno in range(5, len(lines) + 1):
        tokens = lines[lineno - 1].split()
        if not tokens:
            continue
        if len(values) + len(tokens) > npts:
            raise RecordFormatError(
                f"more values than NPTS = {npts} (header line 4)", path, lineno)
        values.extend(_to_float(t, path, lineno) for t in tokens)
        last = lineno
    if len(values) != npts:
        raise RecordFormatError(
            f"NPTS = {npts} in header line 4 but the file holds {len(values)} values",
            path, last)
    accel = np.asarray(values, dtype=np.float64) * factor
    if not np.all(np.isfinite(accel)):
        raise RecordFormatError("value overflows after unit conversion", path, last)
    accel.flags.writeable = False
    event, date, station, component = _split_title(header[1])
    return GroundMotionComponent(accel=accel, dt=dt, path=str(path), event=event, date=date,
                                 station=station, component=component, units=units,
                                 header_format=fmt, header=header)


def read_at2_pair(
    fn_path: PathLike,
    fp_path: PathLike,
    name: str | None = None,
    **meta: Any,
) -> GroundMotion:
    """Combine two ``.AT2`` components (column 1 = ``fn_path``, column 2 =
    ``fp_path``) into one record.  Both must share DT; the shorter one is
    padded with zeros at the end (ground at rest after the record ends;
    noted in ``metadata["padded"]``).  ``**meta``: further
    :class:`GroundMotion` fields.

    Raises:
        RecordFormatError: a malformed file, or DTs that differ.
    """
    a, b = read_at2(fn_path), read_at2(fp_path)
    if not math.isclose(a.dt, b.dt, rel_tol=1e-9):
        raise RecordFormatError(f"DT {b.dt:g} s differs from {a.dt:g} s in {fn_path}", fp_path, 4)
    n = max(a.npts, b.npts)
    fn = np.zeros(n)
    fp = np.zeros(n)
    fn[: a.npts] = a.accel
    fp[: b.npts] = b.accel
    metadata = {"format": "AT2", "units": a.units, "npts": (a.npts, b.npts),
                "padded": {Path(p.path).name: n - p.npts for p in (a, b) if p.npts < n}}
    metadata.update(meta.pop("metadata", {}))
    meta.setdefault("event", a.event)
    meta.setdefault("station", a.station)
    meta.setdefault("component_names", (a.component, b.component))
    meta.setdefault("source", f"{fn_path} + {fp_path}")
    return _build(fn_path, 4, name=name or f"{a.event} / {a.station}", dt=a.dt,
                  fn=fn, fp=fp, metadata=metadata, **meta)
