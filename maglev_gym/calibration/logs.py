"""Rig logs: the text format the calibration reads, and its loader.

A log is a text table, one sample per line: comma-, semicolon-, tab- or space-separated
numbers (quoted fields as a spreadsheet writes them; decimal commas, ``0,005``, in a
semicolon- or tab-separated file or between quotes; separators ending a row add no column, and a
column left empty, as LabVIEW's ``Comment``, is one where the rows' separators reach it). Lines
that start with the comment prefix (``#``) are skipped, and so are the first ``skip_lines``
lines (a logger's metadata before the header). The columns are named
by the user's mapping from the calibration's fields to the file's columns:

==============  ========  ============================================================
field           needed    meaning
==============  ========  ============================================================
``t``           yes       sample time, increasing (with ``sample_rate``: a sample number, or
                          left out for the row's)
``gap``         yes       measured gap from the magnet face, positive down
``current``     yes       coil current
``command``     yes       the controller's command to the drive (any unit: the fit maps it
                          to coil volts)
``reference``   no        the controller's reference gap, in the gap sensor's reading (corrected
                          as the gap; plots; the env's reference range)
``true_gap``    no        a reference sensor's gap reading: the gap sensor's gain and
                          offset are fitted against it
==============  ========  ============================================================

A column is given by its name or by its 1-based position. Names come from a header: the
first non-comment line when it is not all numbers (a CSV header), or else the last comment
line with one word per column (a leading ``label:`` word is skipped, as in the UAQ files'
``# Columnas: t y y_obs dy_obs i u yd``). Units are converted to SI on loading: time
``s, ms, us``; gaps ``m, mm, um``; current ``A, mA``; the command keeps its unit. A logger that
counts samples instead of time gives ``sample_rate`` [Hz]: the time is the ``t`` column, or
the data row's number from 0 when ``t`` is not mapped, over the rate. A file
whose name ends in ``.gz`` is read through gzip.

The shared UAQ recordings load with::

    read_log(path, columns={"t": "t", "gap": "y", "current": "i", "command": "u", "reference": "yd"},
             encoding="latin-1")

A file that lacks a mapped column, maps two fields to one column, has a short row, a value that is not a number, a NaN or
inf, time that does not increase, or fewer than :data:`MIN_SAMPLES` samples is a
:class:`LogError` naming the file, the line and the column; so is one whose values no rig
logs (:data:`PLAUSIBLE`: read in the wrong unit or sign).
"""

from __future__ import annotations

import codecs
import csv
import gzip
import math
import os
import re
import zlib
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

#: Unit names per kind and their factor to SI (micro written ``u``; the micro sign U+00B5 and the
#: Greek mu U+03BC, as a header copied from a logger holds them, read as ``u``).
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6},
    "length": {"m": 1.0, "mm": 1e-3, "um": 1e-6},
    "current": {"A": 1.0, "mA": 1e-3},
}
FIELD_KIND = {"t": "time", "gap": "length", "reference": "length", "true_gap": "length", "current": "current"}

#: The fewest samples a log may hold (a fit needs a few time constants of data).
MIN_SAMPLES = 20

#: What a maglev rig's log can hold, in SI units: a sample interval from 1 us to 0.1 s (a loop
#: slower than 10 Hz cannot hold the ball: its unstable pole is tens of rad/s), gaps
#: within 0.1 m (a ball held by one magnet: travels of a few cm) and no more than 1 mm above
#: the face (a sensor's offset), reaching at least 0.5 mm (a ball held by a magnet sits
#: millimetres below it: a largest gap of microns is millimetres read as microns), currents
#: within 100 A. Outside them the file was read in the wrong unit or sign (``units``), and a
#: fit would run on nonsense.
PLAUSIBLE = {"sample_time": (1e-6, 0.1), "gap": (-1e-3, 0.1), "largest_gap": 5e-4, "current": 100.0}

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
        k = first_dropout(self.t)
        if k is not None:
            raise LogError(f"log {self.name!r}: {dropout_text(self.t, k)}")
        self._check_plausible()

    def _check_plausible(self) -> None:
        """The values within :data:`PLAUSIBLE` (a log read in the wrong unit or sign fails here)."""
        lo, hi = PLAUSIBLE["sample_time"]
        if not lo <= self.sample_time <= hi:
            # time counting up by one is also a sample number (units t=ms would read it as 1 kHz)
            count = "; a sample number? its rate: sample_rate=HZ, --sample-rate HZ" if np.all(np.diff(self.t) == 1.0) else ""
            raise LogError(f"log {self.name!r}: the median sample interval is {self.sample_time:.4g} s; a rig's log samples "
                           f"every {lo:g}-{hi:g} s (is the time in ms or us? units t=ms{count})")
        lo, hi = PLAUSIBLE["gap"]
        for key in ("gap", "true_gap", "reference"):
            g = getattr(self, key)
            if g is not None and not (lo <= float(g.min()) and float(g.max()) <= hi):
                raise LogError(f"log {self.name!r}: {key} spans [{float(g.min()):.4g}, {float(g.max()):.4g}] m; a gap lies in "
                               f"[{lo:g}, {hi:g}] m, positive down from the magnet face (is it in mm, units {key}=mm, "
                               "or of the other sign?)")
            if g is not None and float(np.max(np.abs(g))) < PLAUSIBLE["largest_gap"]:
                raise LogError(f"log {self.name!r}: {key} reaches at most {float(np.max(np.abs(g))):.4g} m; a held ball sits "
                               f"millimetres below the magnet, at least {PLAUSIBLE['largest_gap']:g} m (is it read in a "
                               f"unit 1000 times too small, units {key}=um for mm or {key}=mm for m?)")
        if float(np.max(self.current)) <= 0.0:
            raise LogError(f"log {self.name!r}: the current is <= 0 throughout (down to {float(np.min(self.current)):.4g} A); "
                           "the coil holding the ball drives it positive (is the current read in the other sign?)")
        top = float(np.max(np.abs(self.current)))
        if top > PLAUSIBLE["current"]:
            raise LogError(f"log {self.name!r}: the current reaches {top:.4g} A; a rig's coil current stays within "
                           f"{PLAUSIBLE['current']:g} A (is it in mA? units current=mA)")

    @property
    def samples(self) -> int:
        """The number of samples ``n``."""
        return int(self.t.size)

    @property
    def sample_time(self) -> float:
        """The median sample interval [s]."""
        return float(np.median(np.diff(self.t)))


#: the longest sample interval, in median intervals: a longer one is a dropout (the electrical
#: fit's RK4 sub-steps follow the longest interval, and a log is one sample rate)
MAX_INTERVAL_RATIO = 1.5


def first_dropout(t: np.ndarray) -> int | None:
    """The first sample that follows the one before it by more than :data:`MAX_INTERVAL_RATIO`
    median intervals (samples lost), or ``None``."""
    dt = np.diff(t)
    if not dt.size:  # one sample: no interval (too few samples, said by the caller)
        return None
    bad = np.flatnonzero(dt > MAX_INTERVAL_RATIO * np.median(dt))
    return int(bad[0]) + 1 if bad.size else None


def dropout_text(t: np.ndarray, k: int) -> str:
    """What :func:`first_dropout`'s sample ``k`` is, for a message."""
    gap, median = float(t[k] - t[k - 1]), float(np.median(np.diff(t)))
    return (f"time jumps from {float(t[k - 1]):.10g} to {float(t[k]):.10g} s at sample {k}, {gap / median:.3g} sample "
            f"intervals of {median:.4g} s (samples lost, or a clock jittering by more than "
            f"{100 * (MAX_INTERVAL_RATIO - 1):.0f} %); a log is one sample rate: split it at the jump, or resample it")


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


def _delimiter(line: str) -> str | None:
    """The field separator of a data row: a semicolon, a tab or a comma when the row has one
    (in that order: a semicolon or tab file may write decimal commas), else runs of blanks
    (``None``). The header is split with the data's separator, so that a column name may hold
    blanks (``time (s)``) and a header of another width is seen."""
    line = line.strip()  # a blank-separated row's stray tab at its end separates nothing
    for sep in (";", "\t", ","):
        if sep in line:
            return sep
    return None


def _fields(line: str, sep: str | None) -> list[str]:
    """A row's fields, each stripped of blanks and of the quotes a spreadsheet puts around it
    (a separator inside quotes is part of the field, as the csv module reads it). Empty fields
    at its end are kept: :func:`_filled` drops them, :func:`_fits` counts them."""
    parts = next(csv.reader([line], delimiter=sep)) if sep is not None else line.split()
    return [part.strip().strip("\"'").strip() for part in parts]


def _filled(fields: list[str]) -> list[str]:
    """``fields`` up to the last one that is not empty: separators ending every row (as some
    loggers and spreadsheets print) add no column."""
    end = len(fields)
    while end and not fields[end - 1]:
        end -= 1
    return fields if end == len(fields) else fields[:end]


def _fits(fields: list[str], width: int) -> bool:
    """Whether a row of ``fields`` is one of a table ``width`` columns wide: its values fit in
    them, and its separators reach the last (a column left empty in every row, as LabVIEW's
    ``Comment``, is still a column of the header)."""
    return len(_filled(fields)) <= width <= len(fields)


#: a number written with a decimal comma (``0,005``, ``-1,5e-3``): a European spreadsheet's
_DECIMAL_COMMA = re.compile(r"^[+-]?\d*,\d+(?:[eE][+-]?\d+)?$")


#: a number written with a decimal point (``0.005``, ``1.5e-3``)
_DECIMAL_POINT = re.compile(r"^[+-]?\d*\.\d+(?:[eE][+-]?\d+)?$")


def _value(token: str) -> str:
    """A data field as Python reads a number: a decimal comma as a point (a field can hold a
    comma only between quotes or beside another separator, never as one)."""
    return token.replace(",", ".") if _DECIMAL_COMMA.match(token) else token


def _line_naming(lines: list[tuple[int, str]], name: str, within: int = 1000) -> int | None:
    """The number of the first of the first ``within`` ``lines`` (number, text) that has a
    field ``name``: a header below the lines a logger writes above it, or ``None``."""
    for number, line in lines[:within]:
        if name in _fields(line, _delimiter(line)):
            return number
    return None


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _check_mapping(columns: Mapping[str, Any], units: Mapping[str, str],
                   sample_rate: float | None = None) -> tuple[dict[str, Any], dict[str, float]]:
    if sample_rate is not None and (isinstance(sample_rate, bool) or not isinstance(sample_rate, (int, float, np.integer, np.floating))
                                    or not math.isfinite(sample_rate) or sample_rate <= 0):
        raise LogError(f"sample_rate must be a positive number of samples per second [Hz], got {sample_rate!r}")
    for what, value in (("columns", columns), ("units", units)):
        if not isinstance(value, Mapping):
            raise LogError(f"{what} must be a mapping {{field: ...}}, e.g. {{'t': 'ms'}}, got {value!r}"
                           + (" (on the command line it is t=ms,...; in Python a dict)" if isinstance(value, str) else ""))
    unknown = sorted(set(columns) - set(FIELDS))
    if unknown:
        raise LogError(f"unknown log field(s) {unknown} in the column mapping; valid: {list(FIELDS)}")
    required = [k for k in REQUIRED if k != "t"] if sample_rate is not None else list(REQUIRED)  # the rate times the rows
    missing = [k for k in required if k not in columns]
    if missing:
        raise LogError(f"the column mapping must name the column of {missing} (required: {required}"
                       + ("; t too, or a sample rate" if "t" in missing else "") + f"); got {dict(columns)}")
    if sample_rate is not None and "t" in units:
        raise LogError(f"units: t={units['t']} and a sample rate ({sample_rate!r} Hz) both give the time; with a sample rate "
                       "the t column counts samples: give one of them")
    factors: dict[str, float] = {}
    for key, unit in units.items():
        if key not in FIELD_KIND:
            raise LogError(f"units: no unit option for {key!r}; unit options exist for {list(FIELD_KIND)}"
                           + ("; the command is read in its own unit (volts, % duty, counts): the fit maps it to coil volts"
                              if key == "command" else ""))
        table = UNITS[FIELD_KIND[key]]
        name = unit.replace("\u00b5", "u").replace("\u03bc", "u") if isinstance(unit, str) else unit
        if name not in table:
            raise LogError(f"units: unknown unit {unit!r} for {key}; valid: {list(table)}")
        factors[key] = table[name]
    return dict(columns), factors


def _binary_text(where: str) -> str:
    """The error for a file holding NUL bytes (no text table does)."""
    return (f"{where} holds NUL bytes, which no text table does: a spreadsheet's .xlsx, a MATLAB .mat, or UTF-16 "
            "text without its byte-order mark? Export it as CSV text, or give its encoding (encoding, --encoding: e.g. "
            "utf-16-le)")


def read_log(
    path: str | os.PathLike[str],
    columns: Mapping[str, Any],
    *,
    units: Mapping[str, str] | None = None,
    comments: str = "#",
    encoding: str = "utf-8",
    name: str | None = None,
    skip_lines: int = 0,
    sample_rate: float | None = None,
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
        skip_lines: lines at the top of the file to skip (a logger's metadata before the header).
        sample_rate: samples per second [Hz] of a logger that counts samples: the time is the
            ``t`` column over the rate, or the data row's number from 0 over it when ``t`` is not
            mapped (no ``t`` unit then).

    Raises:
        LogError: a bad mapping or unit, or a file that cannot be used (the message names the
            file, the line and the column).
    """
    columns, factors = _check_mapping(columns, units or {}, sample_rate)
    if isinstance(skip_lines, bool) or not isinstance(skip_lines, (int, np.integer)) or skip_lines < 0:
        raise LogError(f"skip_lines must be a whole number of lines >= 0, got {skip_lines!r}")
    try:
        codecs.lookup(encoding)
    except (LookupError, TypeError):
        raise LogError(f"encoding: unknown text encoding {encoding!r} (e.g. utf-8, latin-1, cp1252)") from None
    p = Path(path)
    where = f"log file {str(path)!r}"
    try:
        raw = p.read_bytes()
        if raw[:2] == b"\x1f\x8b":  # gzip by its magic bytes, whatever the name (a .csv.gz renamed .csv)
            raw = gzip.decompress(raw)
        if raw[:3] == codecs.BOM_UTF8:  # a spreadsheet's UTF-8 byte-order mark, whatever encoding is given
            raw = raw[3:]
        elif raw[:4] in (codecs.BOM_UTF32_LE, codecs.BOM_UTF32_BE):  # (its first two bytes are UTF-16 LE's mark)
            encoding = "utf-32"
        elif raw[:2] in (codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE):  # Excel's "Unicode text"
            encoding = "utf-16"
        text = raw.decode(encoding)
    except FileNotFoundError:
        raise LogError(f"{where} does not exist") from None
    except UnicodeDecodeError as err:
        if b"\x00" in raw:
            raise LogError(_binary_text(where)) from None
        raise LogError(f"{where} is not {encoding} text ({err.reason} at byte {err.start}); give its encoding "
                       "(encoding, --encoding: e.g. cp1252 for a Windows export, latin-1)") from None
    except (OSError, EOFError, zlib.error) as err:  # zlib: a damaged gzip stream
        raise LogError(f"{where} cannot be read{' as gzip' if isinstance(err, (EOFError, zlib.error)) else ''}: "
                       f"{getattr(err, 'strerror', None) or err}") from None

    if "\x00" in text:  # no text table holds a NUL
        raise LogError(_binary_text(where))
    comment_lines: list[str] = []
    lines: list[tuple[int, str]] = []  # (line number, text) of the rows that are not comments
    text_lines = text.splitlines()
    for number, raw in enumerate(text_lines, start=1):
        if number <= skip_lines:
            continue
        line = raw.strip()
        if not line.strip(",;\t \"'"):  # blank, or a spreadsheet's empty row of bare separators
            continue
        if comments and line.startswith(comments):
            if not lines:
                comment_lines.append(line[len(comments):].strip())
            continue
        lines.append((number, raw.lstrip().rstrip(" ")))  # a tab ending the row ends a field (LabVIEW's empty Comment)
    # the first row is the header when it is not all numbers; the data's separator splits both
    header_line = lines[0] if lines and not all(_is_number(_value(tok)) for tok in _filled(_fields(lines[0][1], _delimiter(lines[0][1])))) else None
    data = lines[1:] if header_line is not None else lines
    if not data:
        raise LogError(f"{where} holds no data rows" + (f" after its first {skip_lines} lines (skip_lines)" if skip_lines else ""))
    sep = _delimiter(data[0][1])
    split_rows = [_fields(line, sep) for _, line in data]
    raw_rows = [_filled(tokens) for tokens in split_rows]
    line_numbers = [number for number, _ in data]
    width = len(raw_rows[0])
    header: list[str] | None = None
    if header_line is not None:
        candidates = [_filled(_fields(header_line[1], sep))]
        if sep is not None:  # names separated by blanks over tab or comma data; a first name left empty (a pandas index)
            candidates += [_fields(header_line[1], None), _filled(_fields(text_lines[header_line[0] - 1].strip(" "), sep))]
        header = next((names for names in candidates if _fits(split_rows[0], len(names))), candidates[0])
        if not _fits(split_rows[0], len(header)):
            hint = ""
            if not all(_is_number(_value(tok)) for tok in raw_rows[0]):  # the line after the "header" is text too
                hint = (f"; text before the header (a logger's metadata)? skip its lines (skip_lines=N, --skip-lines N) "
                        f"or start them with the comment prefix {comments!r}")
            elif sep == "," and 1 < len(header) < width:
                hint = ("; decimal commas in a comma-separated file? a comma cannot be both: export with ';' "
                        "between the fields, or quote them")
            elif sep is None and len(header) > width:
                hint = (f"; names holding blanks cannot be told apart over blank-separated data: skip the header "
                        f"(skip_lines={header_line[0]}, --skip-lines {header_line[0]}) and give the columns' positions 1-{width}")
            raise LogError(
                f"{where} line {header_line[0]}: the header has {len(header)} names {header}, the data rows "
                f"{width} values (separated by {'blanks' if sep is None else repr(sep)}){hint}"
            )
        width = len(header)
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
                near = [h for h in header if h.casefold() == col.strip().casefold()]
                below = None if near else _line_naming(lines[1:], col)
                raise LogError(f"{where} has no column {col!r} (for {key!r}); its columns: {header}"
                               + (f" (did you mean {near[0]!r}? names match exactly, case and blanks included)" if near else "")
                               + (f"; line {below} names {col!r}: is the header there, below a logger's metadata? skip the "
                                  f"lines above it (skip_lines={below - 1}, --skip-lines {below - 1})" if below else ""))
            at = [j + 1 for j, h in enumerate(header) if h == col]
            if len(at) > 1:
                raise LogError(f"{where}: {col!r} (for {key!r}) names columns {', '.join(map(str, at[:-1]))} and {at[-1]} "
                               f"of the header; give its position instead ({' or '.join(f'{key}={j}' for j in at)})")
            index[key] = at[0] - 1
        else:
            raise LogError(f"column of {key!r} must be a name or a 1-based position, got {col!r}")
    read_by: dict[int, str] = {}
    for key, k in index.items():  # one column read as two fields is a slip of the mapping (gap and current alike)
        if k in read_by:
            named = f" ({header[k]!r})" if header is not None else ""
            raise LogError(f"{where}: {read_by[k]} and {key} both map column {k + 1}{named}; each field reads its own column")
        read_by[k] = key

    values = {key: np.empty(len(raw_rows)) for key in index}
    # a decimal comma beside decimal points in the mapped columns is a thousands separator (``1,350``)
    mapped = set(index.values())
    comma = next(((r, k) for r, tokens in enumerate(raw_rows) for k in mapped
                  if k < len(tokens) and _DECIMAL_COMMA.match(tokens[k])), None)
    if comma is not None and any(k < len(tokens) and _DECIMAL_POINT.match(tokens[k])
                                 for tokens in raw_rows for k in mapped):
        r, k = comma
        p_r, p_k = next((r, k) for r, tokens in enumerate(raw_rows) for k in sorted(mapped)
                        if k < len(tokens) and _DECIMAL_POINT.match(tokens[k]))
        raise LogError(f"{where} line {line_numbers[r]}: {next(f for f, j in index.items() if j == k)} (column {k + 1}) is "
                       f"{raw_rows[r][k]!r} where the other values have decimal points: a thousands separator? (or, with "
                       f"decimal commas, the point of {next(f for f, j in index.items() if j == p_k)}'s {raw_rows[p_r][p_k]!r} "
                       f"on line {line_numbers[p_r]} is one) Write the numbers without it (a decimal comma is read only in "
                       "a file without decimal points)")
    for r, (tokens, number) in enumerate(zip(raw_rows, line_numbers, strict=True)):
        if not _fits(split_rows[r], width):
            raise LogError(f"{where} line {number}: {len(tokens)} values, the first data row has {width}")
        if header is not None and r and tokens == header:
            raise LogError(f"{where} line {number}: the header repeats (two logs concatenated?); split the file there "
                           "into one log per recording")
        for key, k in index.items():
            token = _value(tokens[k]) if k < len(tokens) else ""  # a column empty to the row's end
            try:
                x = float(token)
            except ValueError:
                clock = key == "t" and re.search(r"\d[:T]\d|\d-\d\d-\d", token) is not None  # 12:00:01.5, 2025-12-17T20:56
                raise LogError(f"{where} line {number}: {key} (column {k + 1}) is {token!r}, not a number"
                               + ("; a clock time or date? At a steady rate time the rows by their number instead "
                                  "(sample_rate=HZ, --sample-rate HZ, with t not mapped)" if clock else "")) from None
            if not math.isfinite(x):
                raise LogError(f"{where} line {number}: {key} (column {k + 1}) is {token!r}; every value must be finite")
            values[key][r] = x
    if sample_rate is not None:  # a sample number, or the data row's when no column counts them
        t = (values["t"] if "t" in index else np.arange(len(raw_rows), dtype=float)) / float(sample_rate)
    else:
        t = values["t"] * factors.get("t", 1.0)
    k = first_non_increasing(t)
    if k is not None:  # named by its line here, before the log is built
        by_row = "time the rows by their number instead (sample_rate=HZ, --sample-rate HZ, with t not mapped)"
        split = ""
        if sep == "," and header is None and not any("." in tok for tok in raw_rows[0]):
            split = ("decimal commas in a comma-separated file, each number read as two columns? A comma cannot be both: "
                     "export with ';' between the fields. Else ")
        hint = split + (f"a repeated row, or a clock coarser than the samples? At a steady rate, {by_row}" if t[k] == t[k - 1] else
                f"two recordings in one file, or a counter that wraps? Split the file there into one log per recording, "
                f"or at a steady rate {by_row}")
        raise LogError(
            f"{where} line {line_numbers[k]}: time {float(t[k])!r} s does not increase (previous {float(t[k - 1])!r} s); "
            f"samples must be in time order without repeats ({hint})"
        )
    k = first_dropout(t)
    if k is not None:
        raise LogError(f"{where} line {line_numbers[k]}: {dropout_text(t, k)}")
    if sample_rate is not None and t.size > 1:
        # checked here, with the rate named: RigLog's hint for a time column (units t=ms) is refused beside a rate
        lo, hi = PLAUSIBLE["sample_time"]
        step = float(np.median(np.diff(t)))
        if not lo <= step <= hi:
            raise LogError(f"{where}: sample_rate={float(sample_rate):g} Hz gives a median sample interval of {step:.4g} s; "
                           f"a rig's log samples every {lo:g}-{hi:g} s, at {1 / hi:g}-{1 / lo:g} Hz (is the rate in kHz? "
                           "give it in Hz)")
    fields = {key: values[key] * factors.get(key, 1.0) for key in index if key != "t"}
    fields["t"] = t
    try:
        return RigLog(name=name or log_name(p), path=str(path), **fields)
    except LogError as err:
        raise LogError(f"{where}: {err}") from None
