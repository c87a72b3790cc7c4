"""Input checks shared by the physics API and the envs: each names the field, the value and
what is allowed, and refuses look-alikes (a bool is not a number, the string ``"false"`` is
not a bool, ``True`` is not an integer, a complex number is not a real one).
"""

from __future__ import annotations

import argparse
import errno
import math
import os
import tempfile
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

__all__ = ["ArgumentParser", "check_bool", "check_int", "check_number", "check_choice", "check_real_array", "check_action_array", "positive_number",
           "user_path", "too_long_reason", "unwritable_reason"]


def check_bool(name: str, value: Any) -> bool:
    """``value`` if it is a bool (Python's or numpy's), else ``TypeError``."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool (True or False), got {value!r}")
    return bool(value)


def check_int(name: str, value: Any, lo: int | None = None, hi: int | None = None) -> int:
    """``value`` if it is an integer (not a bool) within ``[lo, hi]``."""
    allowed = _interval(lo, hi, "an integer")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be {allowed}, got {value!r}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return int(value)


def check_number(
    name: str, value: Any, lo: float | None = None, hi: float | None = None, *,
    lo_open: bool = False, hi_open: bool = False,
) -> float:
    """``value`` as a float if it is a finite real number (not a bool) within the interval
    from ``lo`` to ``hi`` (open ends where ``lo_open``/``hi_open``)."""
    allowed = _interval(lo, hi, "a finite real number", lo_open, hi_open)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be {allowed}, got {value!r}")
    x = float(value)
    if (
        not math.isfinite(x)
        or (lo is not None and (x <= lo if lo_open else x < lo))
        or (hi is not None and (x >= hi if hi_open else x > hi))
    ):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return x


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of the strings ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"unknown {name} {value!r}; valid: {list(choices)}")
    return value


def check_real_array(name: str, value: Any) -> np.ndarray:
    """``value`` as a float array if it holds finite real numbers (not bools, strings or complex)."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # a ragged sequence
        raise ValueError(f"{name} must be a real number or a regular array of them, got {value!r}") from None
    if arr.dtype.kind not in "iuf" or _holds_bool(value):
        raise TypeError(f"{name} must be a real number (or an array of them), got {value!r}")
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf), got {value!r}")
    return arr


def check_action_array(name: str, value: Any, shape_text: str) -> np.ndarray:
    """An env's action ``value`` as a float array if it holds real numbers (floats or integers):
    a bool, a string, a complex number or an object is a ``TypeError`` (numpy would turn
    ``"0.5"`` and ``True`` into duties), a ragged sequence a ``ValueError``. ``shape_text``
    names the shape the env takes, for the messages; the caller checks the shape."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number array of shape {shape_text}, got {value!r}") from None
    if arr.dtype.kind not in "fiu" or _holds_bool(value):
        raise TypeError(f"{name} must hold real numbers (floats or integers), got {arr.dtype} values: {value!r}")
    return arr.astype(np.float64, copy=False)


def _holds_bool(value: Any) -> bool:
    """A list or tuple with a bool among its (nested) items: numpy turns ``(0.01, True)`` into
    floats, so the bool is found before that."""
    if isinstance(value, (list, tuple)):
        return any(_holds_bool(v) for v in value)
    return isinstance(value, (bool, np.bool_))


def _interval(lo: Any, hi: Any, kind: str, lo_open: bool = False, hi_open: bool = False) -> str:
    if lo is None and hi is None:
        return kind
    if hi is None:
        return f"{kind} {'>' if lo_open else '>='} {lo}"
    if lo is None:
        return f"{kind} {'<' if hi_open else '<='} {hi}"
    return f"{kind} in {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line (no usage block) with exit status 2:
    ``<prog>: error: <what>``, naming the option, the value and what is allowed (every command
    line of the package and of ``agents``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())}\n")

    def fail(self, message: str) -> NoReturn:
        """A check after parsing failed: the same one line and exit status."""
        self.error(message)


def finite_number(text: str) -> float:
    """An ``argparse`` type: the finite number that ``text`` spells."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_number(text: str) -> float:
    """An ``argparse`` type: the finite number ``> 0`` that ``text`` spells."""
    value = finite_number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def user_path(text: str) -> str:
    """A command line's path option, its leading ``~`` or ``~user`` the home folder (argparse's
    ``type``). The shell expands ``--out ~/rig.yaml`` but not ``--out=~/rig.yaml``; taken as
    typed, that one wrote into a new folder named ``~`` in the current one (and a later
    ``rm -r ~`` of that folder removes the home folder). A path no file system takes
    (:func:`too_long_reason`) is refused here: pathlib's ``exists()`` and ``is_dir()`` raise
    on it, a traceback from the first check that looked at it."""
    path = os.path.expanduser(text)
    reason = too_long_reason(path)
    if reason is not None:
        raise argparse.ArgumentTypeError(reason)
    return path


#: the longest name (bytes) of one file or folder: ext4, XFS, APFS and NTFS all take 255
NAME_MAX = 255


def too_long_reason(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` can name nothing on this system, or ``None``: a part of it longer than
    :data:`NAME_MAX` bytes, or a whole path longer than the system takes (``ENAMETOOLONG``;
    4096 bytes on Linux)."""
    p = Path(path)
    shown = str(p) if len(str(p)) <= 80 else f"{str(p)[:60]}...({len(str(p))} characters)"
    longest = max((len(os.fsencode(part)) for part in p.parts), default=0)
    if longest > NAME_MAX:
        return f"{shown!r} cannot name a file or folder: a name in it is {longest} bytes, longer than the {NAME_MAX} a file system takes"
    try:
        os.stat(p)
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            return f"{shown!r} cannot name a file or folder: {exc.strerror}"
    return None


def unwritable_reason(path: str | os.PathLike[str], kind: str) -> str | None:
    """Why ``path`` cannot be written as a ``kind`` (``"folder"`` or ``"file"``), new or
    existing, or ``None`` if it can: a folder must not be a file, a file not a folder, and the
    nearest part of the path that exists must be a folder (a file there, as in ``a_file/sub``,
    cannot hold one) where a new entry can be made. That last part is tried, not inferred from
    permissions (root passes every permission check, and ``/proc`` refuses new entries
    anyway): a temporary folder is made there and removed at once."""
    if not str(os.fspath(path)).strip():  # Path("") is "."; an empty argument is a mistake, not the current folder
        return f"expected a path to a {kind}, got an empty string"
    p = Path(path)
    # checked first: stat raises on such a name (ENAMETOOLONG), and below a missing folder only
    # the mkdir after the check would (a long --study-name ran a trial, then lost its reports)
    reason = too_long_reason(p)
    if reason is not None:
        return reason
    try:
        if kind == "folder" and p.exists() and not p.is_dir():
            return f"expected a folder, got the file {str(p)!r}"
        if kind == "file" and p.is_dir():
            return f"expected a file, got the folder {str(p)!r}"
        if kind == "file" and p.is_file():
            return None if os.access(p, os.W_OK) else f"{str(p)!r} cannot be written (the file is read-only)"
        existing = next(q for q in (p, *p.parents) if q.exists())  # a relative path ends in ".", which exists
    except OSError as exc:  # a path longer than the system takes, a loop of links
        return f"{str(p)!r} cannot be used: {exc.strerror}"
    if not existing.is_dir():
        return f"{str(p)!r} cannot be made: {str(existing)!r} is a file, not a folder"
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".write-check-", dir=existing))
    except OSError as exc:
        return f"{str(p)!r} cannot be written (no new entry can be made in {str(existing)!r}: {exc.strerror})"
    return None
