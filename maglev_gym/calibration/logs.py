"""Rig logs: the text format the calibration reads, and its loader.

A log is a text table, one sample per line: comma-, semicolon-, tab- or space-separated
numbers. Lines that start with the comment prefix (``#``) are skipped. The columns are named
by the user's mapping from the calibration's fields to the file's columns:

==============  ========  ============================================================
field           needed    meaning
==============  ========  ============================================================
``t``           yes       sample time, increasing
``gap``         yes       measured gap from the magnet face, positive down
``current``     yes       coil current
``command``     yes       the controller's command to the drive (any unit: the fit maps it
                          to coil volts)
``reference``   no        the controller's reference gap (plots; the env's reference range)
``true_gap``    no        a reference sensor's gap reading: the gap sensor's gain and
                          offset are fitted against it
==============  ========  ============================================================

A column is given by its name or by its 1-based position. Names come from a header: the
first non-comment line when it is not all numbers (a CSV header), or else the last comment
line with one word per column (a leading ``label:`` word is skipped, as in the UAQ files'
``# Columnas: t y y_obs dy_obs i u yd``). Units are converted to SI on loading: time
``s, ms, us``; gaps ``m, mm, um``; current ``A, mA``; the command keeps its unit. A file
whose name ends in ``.gz`` is read through gzip.

The shared UAQ recordings load with::

    read_log(path, columns={"t": "t", "gap": "y", "current": "i", "command": "u", "reference": "yd"},
             encoding="latin-1")

A file that lacks a mapped column, has a short row, a value that is not a number, a NaN or
inf, time that does not increase, or fewer than :data:`MIN_SAMPLES` samples is a
:class:`LogError` naming the file, the line and the column; so is one whose values no rig
logs (:data:`PLAUSIBLE`: read in the wrong unit or sign).
"""

from __future__ import annotations

import codecs
import gzip
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RigLog", "LogError", "read_log", "log_name", "parse_mapping", "FIELDS", "REQUIRED", "UNITS", "MIN_SAMPLES",
           "PLAUSIBLE"]

#: The fields a log can map, in order, and those it must.
FIELDS = ("t", "gap", "current", "command", "reference", "true_gap")
REQUIRED = ("t", "gap", "current", "command")

#: Unit names per kind and their factor to SI.
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6},
    "length": {"m": 1.0, "mm": 1e-3, "um": 1e-6},
    "current": {"A": 1.0, "mA": 1e-3},
}
FIELD_KIND = {"t": "time", "gap": "length", "reference": "length", "true_gap": "length", "current": "current"}

#: The fewest samples a log may hold (a fit needs a few time constants of data).
MIN_SAMPLES = 20

#: What a maglev rig's log can hold, in SI units: a sample interval from 1 us to 1 s, gaps
#: within 0.1 m (a ball held by one magnet: travels of a few cm) and no more than 1 mm above
#: the face (a sensor's offset), currents within 100 A. Outside them the file was read in
#: the wrong unit or sign (``units``), and a fit would run on nonsense.
PLAUSIBLE = {"sample_time": (1e-6, 1.0), "gap": (-1e-3, 0.1), "current": 100.0}

_SPLIT = re.compile(r"[,;\s]+")


class LogError(ValueError):
    """A log file that cannot be used, with the file, line and column named."""


@dataclass(frozen=True)
class RigLog:
    """One recording in SI units (the command in its own unit).

    Attributes:
        name: a label (the file's stem).
        t: sample times [s], shape ``(n,)``, strictly increasing.
        gap: measured gap [m].
        current: coil current [A].
        command: the controller's command to the drive.
        reference: the controller's reference gap [m], or ``None``.
        true_gap: a reference sensor's gap [m], or ``None``.
        path: the file it was read from ('' when made in memory).
    """

    name: str
    t: np.ndarray
    gap: np.ndarray
    current: np.ndarray
    command: np.ndarray
    reference: np.ndarray | None = None
    true_gap: np.ndarray | None = None
    path: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise LogError(f"a log's name must be a non-empty string, got {self.name!r}")
        n = None
        for key in FIELDS:
            value = getattr(self, key)
            if value is None:
                if key in REQUIRED:
                    raise LogError(f"log {self.name!r}: the field {key!r} is required")
                continue
            raw = np.asarray(value)
            if raw.dtype.kind not in "iuf":  # numpy would read "0.5" and True as numbers, drop imaginary parts
                raise LogError(f"log {self.name!r}: {key} must hold real numbers (floats or integers), got {raw.dtype} values")
            arr = np.ascontiguousarray(raw, dtype=float)
            if arr.ndim != 1:
                raise LogError(f"log {self.name!r}: {key} must be one-dimensional, got shape {arr.shape}")
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise LogError(f"log {self.name!r}: {key} sample {bad[0]} is {float(arr[bad[0]])!r} (NaN or inf); every value must be finite")
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise LogError(f"log {self.name!r}: {key} has {arr.size} samples, t has {n}")
            object.__setattr__(self, key, arr)
        if n < MIN_SAMPLES:
            raise LogError(f"log {self.name!r} holds {n} samples; at least {MIN_SAMPLES} are needed")
        k = first_non_increasing(self.t)
        if k is not None:
            raise LogError(
                f"log {self.name!r}: time does not increase at sample {k} (t = {float(self.t[k - 1])!r} then {float(self.t[k])!r} s); "
                "samples must be in time order without repeats"
            )
        self._check_plausible()

    def _check_plausible(self) -> None:
        """The values within :data:`PLAUSIBLE` (a log read in the wrong unit or sign fails here)."""
        lo, hi = PLAUSIBLE["sample_time"]
        if not lo <= self.sample_time <= hi:
            raise LogError(f"log {self.name!r}: the median sample interval is {self.sample_time:.4g} s; a rig's log samples "
                           f"every {lo:g}-{hi:g} s (is the time in ms or us? units t=ms)")
        lo, hi = PLAUSIBLE["gap"]
        for key in ("gap", "true_gap", "reference"):
            g = getattr(self, key)
            if g is not None and not (lo <= float(g.min()) and float(g.max()) <= hi):
                raise LogError(f"log {self.name!r}: {key} spans [{float(g.min()):.4g}, {float(g.max()):.4g}] m; a gap lies in "
                               f"[{lo:g}, {hi:g}] m, positive down from the magnet face (is it in mm, units gap=mm, "
                               "or of the other sign?)")
        top = float(np.max(np.abs(self.current)))
        if top > PLAUSIBLE["current"]:
            raise LogError(f"log {self.name!r}: the current reaches {top:.4g} A; a rig's coil current stays within "
                           f"{PLAUSIBLE['current']:g} A (is it in mA? units current=mA)")

    @property
    def samples(self) -> int:
        return int(self.t.size)

    @property
    def sample_time(self) -> float:
        """The median sample interval [s]."""
        return float(np.median(np.diff(self.t)))

    def slice(self, start: int, stop: int) -> RigLog:
        """Samples ``start:stop`` as a log of their own."""
        take = {k: (None if getattr(self, k) is None else getattr(self, k)[start:stop]) for k in FIELDS}
        return RigLog(name=self.name, path=self.path, **take)


def first_non_increasing(t: np.ndarray) -> int | None:
    """The first sample whose time is not later than the one before it, or ``None``."""
    bad = np.flatnonzero(np.diff(t) <= 0)
    return int(bad[0]) + 1 if bad.size else None


def log_name(path: str | os.PathLike[str]) -> str:
    """A log's default name: its file name without ``.gz`` and the next suffix."""
    p = Path(path)
    if p.suffix == ".gz":
        p = Path(p.stem)
    return p.stem


def parse_mapping(text: str, what: str = "columns") -> dict[str, str]:
    """``"t=t,gap=y"`` -> ``{"t": "t", "gap": "y"}`` (the command line's form of a mapping)."""
    out: dict[str, str] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, sep, value = part.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise LogError(f"{what}: expected FIELD=VALUE pairs separated by commas, got {part!r} in {text!r}")
        if key.strip() in out:
            raise LogError(f"{what}: {key.strip()!r} is given twice in {text!r}")
        out[key.strip()] = value.strip()
    return out


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _check_mapping(columns: Mapping[str, Any], units: Mapping[str, str]) -> tuple[dict[str, Any], dict[str, float]]:
    for what, value in (("columns", columns), ("units", units)):
        if not isinstance(value, Mapping):
            raise LogError(f"{what} must be a mapping {{field: ...}}, e.g. {{'t': 'ms'}}, got {value!r}"
                           + (" (on the command line it is t=ms,...; in Python a dict)" if isinstance(value, str) else ""))
    unknown = sorted(set(columns) - set(FIELDS))
    if unknown:
        raise LogError(f"unknown log field(s) {unknown} in the column mapping; valid: {list(FIELDS)}")
    missing = [k for k in REQUIRED if k not in columns]
    if missing:
        raise LogError(f"the column mapping must name the column of {missing} (required: {list(REQUIRED)}); got {dict(columns)}")
    factors: dict[str, float] = {}
    for key, unit in units.items():
        if key not in FIELD_KIND:
            raise LogError(f"units: no unit option for {key!r}; unit options exist for {list(FIELD_KIND)}")
        table = UNITS[FIELD_KIND[key]]
        if unit not in table:
            raise LogError(f"units: unknown unit {unit!r} for {key}; valid: {list(table)}")
        factors[key] = table[unit]
    return dict(columns), factors


def read_log(
    path: str | os.PathLike[str],
    columns: Mapping[str, Any],
    *,
    units: Mapping[str, str] | None = None,
    comments: str = "#",
    encoding: str = "utf-8",
    name: str | None = None,
) -> RigLog:
    """Read one log file (module docstring).

    Args:
        path: the text file.
        columns: ``{field: column}``, a column being a header name or a 1-based position
            (an ``int`` or a string of digits).
        units: ``{field: unit}`` of the file's values (default SI: s, m, A).
        comments: the prefix of comment lines.
        encoding: the file's text encoding.
        name: the log's label (default the file's name without its suffixes: :func:`log_name`).

    Raises:
        LogError: a bad mapping or unit, or a file that cannot be used (the message names the
            file, the line and the column).
    """
    columns, factors = _check_mapping(columns, units or {})
    try:
        codecs.lookup(encoding)
    except (LookupError, TypeError):
        raise LogError(f"encoding: unknown text encoding {encoding!r} (e.g. utf-8, latin-1, cp1252)") from None
    p = Path(path)
    where = f"log file {str(path)!r}"
    try:
        raw = p.read_bytes()
        text = (gzip.decompress(raw) if p.suffix == ".gz" else raw).decode(encoding)
    except FileNotFoundError:
        raise LogError(f"{where} does not exist") from None
    except UnicodeDecodeError as err:
        raise LogError(f"{where} is not {encoding} text ({err.reason} at byte {err.start}); give its encoding") from None
    except (OSError, EOFError) as err:
        raise LogError(f"{where} cannot be read: {getattr(err, 'strerror', None) or err}") from None

    comment_lines: list[str] = []
    rows: list[list[str]] = []
    line_numbers: list[int] = []
    header: list[str] | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if comments and line.startswith(comments):
            if not rows and header is None:
                comment_lines.append(line[len(comments):].strip())
            continue
        tokens = [tok for tok in _SPLIT.split(line) if tok]
        if not rows and header is None and not all(_is_number(tok) for tok in tokens):
            header = tokens
            continue
        rows.append(tokens)
        line_numbers.append(number)
    if not rows:
        raise LogError(f"{where} holds no data rows")
    width = len(rows[0])
    if header is None:
        for line in reversed(comment_lines):
            words = line.split()
            if words and words[0].endswith(":"):
                words = words[1:]
            if len(words) == width:
                header = words
                break

    index: dict[str, int] = {}
    for key, col in columns.items():
        if (isinstance(col, (int, np.integer)) and not isinstance(col, bool)) or (isinstance(col, str) and col.isdigit()):
            k = int(col)
            if not 1 <= k <= width:
                raise LogError(f"{where}: column {k} for {key!r} does not exist: the file has {width} columns (positions 1-{width})")
            index[key] = k - 1
        elif isinstance(col, str):
            if header is None:
                raise LogError(f"{where}: no header names the columns, so {key}={col!r} cannot be found; give positions 1-{width}")
            if col not in header:
                raise LogError(f"{where} has no column {col!r} (for {key!r}); its columns: {header}")
            index[key] = header.index(col)
        else:
            raise LogError(f"column of {key!r} must be a name or a 1-based position, got {col!r}")

    values = {key: np.empty(len(rows)) for key in index}
    for r, (tokens, number) in enumerate(zip(rows, line_numbers, strict=True)):
        if len(tokens) != width:
            raise LogError(f"{where} line {number}: {len(tokens)} values, the first data row has {width}")
        for key, k in index.items():
            try:
                x = float(tokens[k])
            except ValueError:
                raise LogError(f"{where} line {number}: {key} (column {k + 1}) is {tokens[k]!r}, not a number") from None
            if not math.isfinite(x):
                raise LogError(f"{where} line {number}: {key} (column {k + 1}) is {tokens[k]!r}; every value must be finite")
            values[key][r] = x
    t = values["t"] * factors.get("t", 1.0)
    k = first_non_increasing(t)
    if k is not None:  # named by its line here, before the log is built
        raise LogError(
            f"{where} line {line_numbers[k]}: time {float(t[k])!r} s does not increase (previous {float(t[k - 1])!r} s); "
            "samples must be in time order without repeats"
        )
    fields = {key: values[key] * factors.get(key, 1.0) for key in index}
    try:
        return RigLog(name=name or log_name(p), path=str(path), **fields)
    except LogError as err:
        raise LogError(f"{where}: {err}") from None
