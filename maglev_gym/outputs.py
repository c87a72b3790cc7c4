"""Output folders written all or nothing (the report, analysis and leaderboard folders), the
plain data their JSON holds, and the command lines' handling of an interruption.

:func:`write_folder` renders into a temporary folder beside the output (inside it when it
exists) and moves what it wrote in at the end, so an error or Ctrl-C part way leaves the
output folder as it was;
:func:`replaced_file` does the same for one file (:func:`write_text` for a text), and
:func:`folder_made` removes the folders it made for an output that was not written.
:func:`plain` turns numpy values, tuples, paths and dataclasses into what JSON and YAML hold,
a non-finite float as ``None`` (JSON's ``null``: strict readers refuse a bare ``NaN``);
:func:`json_text` is strict JSON of it. :func:`run_command` runs a command line's ``main`` so
that ``kill`` stops it as Ctrl-C does (the folder being written removed) and says so in one line;
:func:`signals_deferred` holds either back while a block writes files in place.
:func:`file_figure` makes the figure of a plot written to a file, :func:`markdown_cell` a
Markdown table's cell of a user's text, :func:`markdown_image` the image of a file beside it.
:func:`is_terminal` says whether a stream is a terminal (a progress bar's or a notice's test).
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import math
import os
import re
import secrets
import shutil
import signal
import sys
import urllib.parse
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .checks import unwritable_reason

__all__ = ["write_folder", "folder_made", "replaced_file", "write_text", "plain", "json_text", "sigterm_as_keyboard_interrupt",
           "signals_deferred", "run_command", "file_figure", "markdown_cell", "markdown_image", "is_terminal"]


def plain(obj: Any) -> Any:
    """``obj`` as dicts, lists, str, int, float, bool and None; NaN and inf become None,
    anything else unknown its ``repr``."""
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(float(obj)) else None
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return plain(dataclasses.asdict(obj))
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [plain(v) for v in obj]
    return repr(obj)


def json_text(obj: Any) -> str:
    """``obj`` as strict JSON (``allow_nan=False`` after :func:`plain`), indented, with a final newline."""
    return json.dumps(plain(obj), indent=2, allow_nan=False) + "\n"


@contextlib.contextmanager
def replaced_file(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside ``path`` to write the file into; ``path`` is replaced by it
    when the block ends without an error (an atomic rename), else it is removed and ``path``
    stays as it was. Its name is unique (two writers of one file at once each write their
    own) and keeps ``path``'s suffix (a plotting library picks the format by it)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{secrets.token_hex(8)}{path.suffix}")
    # made exclusively (another writer's name is never taken), with the mode a new file gets
    # (mkstemp's would be 0600); before the try: a name that was taken is not this writer's to remove
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) into the file ``path`` whole or not at all (:func:`replaced_file`)."""
    with replaced_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


@contextlib.contextmanager
def folder_made(folder: str | os.PathLike[str]) -> Iterator[Path]:
    """``folder``, made with its missing parents for the block; when the block raises (an error,
    Ctrl-C), the folders made here are removed again where they are still empty, so that an
    output that was not written leaves no new empty folders behind either."""
    folder = Path(folder)
    missing = [f for f in (folder, *folder.parents) if not f.exists()]  # innermost first
    folder.mkdir(parents=True, exist_ok=True)
    try:
        yield folder
    except BaseException:
        for made in missing:
            try:
                made.rmdir()  # only when empty: what another writer put there meanwhile stays
            except OSError:
                break
        raise


def write_folder(out: str | os.PathLike[str], render: Callable[[Path], None], option: str | None = None,
                 owned: Sequence[str] = ()) -> list[Path]:
    """Run ``render(folder)`` on a temporary folder beside ``out`` (inside it, hidden, when it
    exists), then move what it wrote into ``out`` (created if missing, with its parents): all
    or nothing. Returns the written paths, sorted by name. ``owned``: glob patterns of the files this kind of folder holds
    (``current_*.png``); an earlier run's files of those patterns that this run did not write
    are removed, so that the folder shows one run (other files are left alone).
    ``ValueError`` when ``out`` cannot be written as a folder
    (:func:`maglev_gym.checks.unwritable_reason`), its message led by ``option`` (the
    command-line option naming ``out``, e.g. ``"--out"``) when given."""
    out = Path(out)
    reason = unwritable_reason(out, "folder")
    if reason is not None:
        raise ValueError(reason if option is None else f"{option}: {reason}")
    if out.is_dir():
        # an existing folder stages inside itself: its files are then renamed within one file
        # system (beside it is another where ``out`` is a mount point, a container's bound
        # results folder: the moves failed with EXDEV after the whole render), and in a folder
        # the check above tried (beside ``.`` is its parent, which may be read-only: ``--out .``
        # in a home folder)
        tmp = out / f".staging.{secrets.token_hex(6)}"
    else:
        # a plain mkdir, not mkdtemp (mode 0700): the folder moved into place keeps the mode the
        # user's umask gives a new folder
        tmp = out.resolve().parent / f".{out.name}.{secrets.token_hex(6)}"
    with folder_made(tmp.parent):  # its missing parents: removed again if nothing is written
        tmp.mkdir()
        try:
            render(tmp)
            names = sorted(q.name for q in tmp.iterdir())
            if not out.exists():
                os.replace(tmp, out)
            else:
                for name in names:
                    os.replace(tmp / name, out / name)
                stale = {q for pattern in owned for q in out.glob(pattern) if q.is_file() and q.name not in names}
                for q in stale:
                    q.unlink()
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    return [out / n for n in names]


def sigterm_as_keyboard_interrupt() -> None:
    """Turn SIGTERM into KeyboardInterrupt (so that ``kill PID`` stops a command as Ctrl-C does:
    train.py saves its model, a folder being written is removed), and make SIGINT raise it even
    where the process started with SIGINT ignored: a shell starts its background jobs (``cmd &``
    in a script) that way, Python then keeps SIGINT ignored, and ``kill -INT`` would not stop
    the run."""

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        signal.signal(signal.SIGTERM, handler)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # not the main thread
        pass


def is_disk_error(exc: BaseException) -> bool:
    """Whether ``exc`` is a write that failed for want of room (a full disk, a quota) or on a
    read-only file system: the disk's fault, said in one line, not the code's (a permission
    error names a path the checks before the work already test)."""
    return isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS)


def run_command(main: Callable[[], int], prefix: str, left: str = "nothing written") -> NoReturn:
    """Exit with a command line's ``main()``: SIGTERM stops it as Ctrl-C does
    (:func:`sigterm_as_keyboard_interrupt`: an output being written, by :func:`write_folder` or
    staged, is removed), and an interruption is one line led by ``prefix``, saying what it
    ``left``, and exit status 130, not a traceback. A write that failed for want of room or
    on a read-only disk (:func:`is_disk_error`) is one line too, and exit status 1."""
    sigterm_as_keyboard_interrupt()
    try:
        code = main()
    except KeyboardInterrupt:
        print(f"\n{prefix} interrupted: {left}", file=sys.stderr)
        raise SystemExit(130) from None
    except OSError as exc:
        if not is_disk_error(exc):
            raise
        print(f"{prefix} cannot write: {exc}; {left}", file=sys.stderr)
        raise SystemExit(1) from None
    raise SystemExit(code)


#: how many :func:`signals_deferred` blocks are open (an inner one leaves the holding to the outer)
_deferring = [0]


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back while the block runs (files it writes are whole), then
    deliver the first that came to the handler from before (Ctrl-C's ``KeyboardInterrupt``, or
    whatever that handler does: an ignored signal stays ignored), also when the block raised.
    A block inside another holds nothing itself: the outer one delivers at its end. Outside
    the main thread, where Python lets no handler be set, the block runs as it is."""
    if _deferring[0]:
        yield
        return
    caught: list[int] = []
    try:
        previous = {s: signal.signal(s, lambda signum, frame: caught.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        yield
        return
    _deferring[0] += 1
    try:
        yield
    finally:
        _deferring[0] -= 1
        for s, handler in previous.items():
            signal.signal(s, handler)
        if caught:
            signal.raise_signal(caught[0])


def file_figure(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float], dpi: float | None = None,
                **subplots: Any) -> tuple[Any, Any]:
    """A matplotlib figure for a plot saved to a file, and its axes (``nrows``, ``ncols`` and
    ``subplots`` as :meth:`matplotlib.figure.Figure.subplots`; ``dpi`` ``None``: matplotlib's).

    Made without pyplot: a notebook or script that calls the writers keeps its backend (an
    ``Agg`` switch turned a notebook's inline plots off for the rest of its kernel) and its own
    figures, and the figure joins no pyplot list, so one whose plot fails half way is freed
    with it instead of staying open.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    return fig, fig.subplots(nrows, ncols, **subplots)


#: the characters of Markdown's inline markup (and GFM's tables, strikethrough and GitHub's math)
#: that a user's name may hold: each is shown as itself when escaped with a backslash; a ``_``
#: between letters or digits is left as it is (it cannot start or end emphasis: ``MagLev-v0_1``)
_MARKDOWN_MARKUP = re.compile(r"[\\`*\[\]<>|&~$]|(?<![^\W_])_|_(?![^\W_])")


def markdown_cell(text: str) -> str:
    """``text`` as Markdown shows it, letter for letter, e.g. as one table cell: a name from the
    user (a leaderboard entry's run folder or ``module:factory``, a calibration recording's file
    name) with a ``|`` in it would split the row, ``*x*`` showed as an italic ``x``, ``a_b_`` or
    ``[1]`` as other markup; each such character is escaped."""
    return _MARKDOWN_MARKUP.sub(lambda m: "\\" + m.group(0), text)


def markdown_image(file_name: str) -> str:
    """The Markdown image of the file ``file_name`` beside the Markdown file: its link
    percent-encoded (a space ended the link, so that ``current_run 1.png`` showed as text, and
    a ``#`` started its fragment), its alt text :func:`markdown_cell`'s."""
    return f"![{markdown_cell(file_name)}]({urllib.parse.quote(file_name)})"


def is_terminal(stream: Any) -> bool:
    """Whether ``stream`` (``sys.stderr``, ``sys.stdout``) is a terminal: ``False`` for ``None``
    (a process without a console), a stream without ``isatty`` (a stand-in some tools install)
    or one whose ``isatty`` raises (a closed file's ``ValueError``, an ``OSError`` once its
    terminal is gone), so that the caller's output does not fail on the test itself."""
    isatty = getattr(stream, "isatty", None)
    if isatty is None:
        return False
    try:
        return bool(isatty())
    except (ValueError, OSError):
        return False
