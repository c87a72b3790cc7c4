"""How the package compiles its plant and env step: numba's ``njit`` with an on-disk cache.

``@jit`` is ``numba.njit(cache=True)``: the first call in a fresh checkout compiles (seconds)
and writes machine code into ``__pycache__`` beside the sources (or under ``NUMBA_CACHE_DIR``,
when set; a read-only tree's go to numba's user-wide folder); later processes load it. Where
numba can write none of these, the functions compile in every process, with a warning. numba
reads a cache only where it could write one: a cache filled ahead (``python -m maglev_gym.warm``)
then made read-only is compiled again, with a warning (:func:`_warn_unread`). On a terminal,
a process's first compile of the package's functions says so on stderr (:class:`_CompileNotice`).

numba checks a cached function against the stamp of its *own* source file only, so an edit
to a compiled function in another module (a sensor stage called by the env step, say) would
leave the caller's stale machine code in use. Hence, at import, :func:`invalidate_stale_cache`
hashes every source file of the package and, when the hash differs from the one stored
beside the cache, deletes the package's cache files before anything is loaded from them.

``NUMBA_DISABLE_JIT=1`` (numba's switch for debugging) runs the same functions as Python, with
the same numbers (``tests/test_jit.py``): the record arrays they read become ``np.recarray``
views (:func:`records`), :func:`compiled_for` hands back the function itself and the noise
generator's wraparound stays silent (``jit(wraps_around=True)``).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pathlib
import sys
import tempfile
import threading
import warnings
from typing import Any

import numba
import numba.core.event
import numpy as np

from .outputs import is_terminal, write_text

__all__ = ["jit", "jit_on_arrays", "compiled_for", "records", "invalidate_stale_cache", "start_threads", "threads_usable"]

#: The package's folder as numba names it (the imported path, not resolved: numba's cache
#: locators hash the path they see in the functions' code objects).
PACKAGE = pathlib.Path(os.path.dirname(os.path.abspath(__file__)))


def _sources_hash() -> str:
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _cache_folders() -> list[tuple[list[pathlib.Path], pathlib.Path]]:
    """Where numba may write the package's cache files, each place as ``(folders, stamp
    file)``: numba takes the first of its locators that it can write to (the user-provided
    ``NUMBA_CACHE_DIR``, when set; a ``__pycache__`` beside each source folder; its user-wide
    folder, for a read-only tree), so a stale file can sit in any of them. In a cache
    directory each source folder has its own subfolder, ``<name>_<sha1 of its path>``
    (``numba.core.caching._CacheLocator.get_suitable_cache_subpath``)."""
    from numba.core.caching import _CacheLocator
    from numba.misc.appdirs import AppDirs

    sources = sorted({path.parent for path in PACKAGE.rglob("*.py")})

    def under(root: str) -> tuple[list[pathlib.Path], pathlib.Path]:
        def located(folder: pathlib.Path) -> pathlib.Path:
            return pathlib.Path(root) / _CacheLocator.get_suitable_cache_subpath(str(folder / "_.py"))

        return [located(folder) for folder in sources], located(PACKAGE) / "numba-sources.sha256"

    places = [under(numba.config.CACHE_DIR)] if numba.config.CACHE_DIR else []  # the variable or numba's config file
    places.append(([folder / "__pycache__" for folder in sources], PACKAGE / "__pycache__" / "numba-sources.sha256"))
    places.append(under(AppDirs(appname="numba", appauthor=False).user_cache_dir))
    return places


def invalidate_stale_cache() -> str:
    """Delete the package's numba cache files, wherever numba may have put them
    (:func:`_cache_folders`), if any source file changed since they were written; stamp the
    place numba will cache in, where it has not yet, with the current sources. Warn where a
    current cache goes unread (:func:`_warn_unread`)."""
    current = _sources_hash()
    used: list[pathlib.Path] | None = None  # the folders of the place numba caches in (stamped with the current sources)
    unread: list[pathlib.Path] | None = None  # a current cache before it that this process cannot write to
    for folders, stamp in _cache_folders():
        try:
            if stamp.read_text(encoding="utf-8") == current:
                # numba caches here if it can write here (a tree stamped once, then made
                # read-only, sends it to a later place, which must then be stamped)
                if used is None:
                    if _writable(stamp.parent):
                        used = folders
                    elif unread is None and _holds_code(folders):
                        unread = folders  # numba reads no folder it cannot write to
                continue
        except OSError:
            pass
        if not any(folder.is_dir() for folder in folders):
            # numba has not cached here. The first such place that takes a stamp is the one it
            # will cache in (it takes the first of its locators it can write to): stamped now,
            # else the next process would take the files numba writes for stale ones
            if used is None and _write_stamp(stamp, current):
                used = folders
            continue
        try:
            for folder in folders:
                for path in folder.glob("*.nb[ic]"):
                    path.unlink(missing_ok=True)
        except OSError:  # a place numba cannot write to either: it caches elsewhere
            continue
        if _write_stamp(stamp, current) and used is None:
            used = folders
    if unread is not None and not (used is not None and _holds_code(used)):
        _warn_unread(unread)
    return current


def _holds_code(folders: list[pathlib.Path]) -> bool:
    """Whether numba has cached functions in one of ``folders`` (an index file, ``.nbi``)."""
    return any(next(folder.glob("*.nbi"), None) is not None for folder in folders if folder.is_dir())


def _warn_unread(folders: list[pathlib.Path]) -> None:
    """Warn that the current cache files in ``folders``, a place this process cannot write to,
    go unread: numba loads only from a folder it could also write to (its locators test that
    first), so a cache warmed into an image and then run read-only, or as another user, is
    silently compiled again (seconds a process). Not where the place numba uses instead holds
    a cache already (a read-only install's user-wide one, filled by an earlier process).

    The way out depends on the place: a ``NUMBA_CACHE_DIR`` copied elsewhere still serves (its
    subfolders are named by the sources' path, not by its own), but the ``__pycache__`` folders
    beside the sources (a wheel installed and warmed as root, then run read-only) are no
    ``NUMBA_CACHE_DIR`` layout: copied, numba would find nothing in them."""
    if folders[0].name == "__pycache__":
        fix = "Warm a writable folder instead (NUMBA_CACHE_DIR=FOLDER python -m maglev_gym.warm) and run with that NUMBA_CACHE_DIR"
    else:
        fix = "Copy the folder to a writable one and point NUMBA_CACHE_DIR at the copy (python -m maglev_gym.warm)"
    warnings.warn(f"{__package__}'s numba cache in {folders[0].parent} holds code compiled from these sources, "
                  f"but numba reads only a cache it can write to and this process cannot write there: it compiles "
                  f"again. {fix}", RuntimeWarning, stacklevel=3)


def _writable(folder: pathlib.Path) -> bool:
    """Whether a file can be made in ``folder`` (numba's own test of a cache place)."""
    try:
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _write_stamp(stamp: pathlib.Path, current: str) -> bool:
    """Write the sources' hash ``current`` into ``stamp``; whether it could be written. Whole or
    not at all (:func:`maglev_gym.outputs.write_text`), so that a process starting meanwhile reads
    the old hash or the new one, never a part (which it would take for stale sources, deleting
    the cache)."""
    try:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        write_text(stamp, current)
    except OSError:
        return False
    return True

#: The sources' hash as this process imported them: what its compiled code is made from.
_IMPORTED_HASH = invalidate_stale_cache()


def _sources_state() -> tuple[tuple[int, int], ...]:
    """Each source file's ``(mtime_ns, size)`` (the files found at import), or ``(-1, -1)`` for
    one gone: whether a source changed under this process."""
    state = []
    for path in _SOURCES:
        try:
            st = os.stat(path)
            state.append((st.st_mtime_ns, st.st_size))
        except OSError:
            state.append((-1, -1))
    return tuple(state)


_SOURCES = sorted(PACKAGE.rglob("*.py"))
#: The source files' state at the import (or when last found to hold the imported sources).
_IMPORTED_SOURCES = _sources_state()


def _sources_changed() -> bool:
    """Whether the package's sources differ from those this process imported: a file's
    ``(mtime, size)`` moved and its contents hash differently (a ``touch``, or a checkout back
    to the same contents, is no change)."""
    global _IMPORTED_SOURCES
    state = _sources_state()
    if state == _IMPORTED_SOURCES:
        return False
    if _sources_hash() == _IMPORTED_HASH:
        _IMPORTED_SOURCES = state
        return False
    return True


class _NoStaleSaves(numba.core.event.Listener):
    """Keeps a process whose package sources were edited after its import from writing cache
    files. Its machine code is compiled from the sources it imported, while the stamp (which
    a later process may have renewed for the edited sources) would vouch for them: every
    process after it would load the old code. numba saves a function's cache files just after
    its ``numba:compile`` event ends; from a changed source on, that dispatcher saves nothing."""

    warned = False

    def on_start(self, event: numba.core.event.Event) -> None:
        pass

    def on_end(self, event: numba.core.event.Event) -> None:
        dispatcher = event.data["dispatcher"]
        if not getattr(dispatcher.py_func, "__module__", "").startswith(__package__ + "."):
            return
        if _sources_changed():
            from numba.core.caching import NullCache

            if not isinstance(dispatcher._cache, NullCache):
                dispatcher._cache = NullCache()
                if self.warned:  # once a process (numba's compiles reset the warnings' registry)
                    return
                self.warned = True
                warnings.warn(f"{__package__}'s sources changed since this process imported them: what it compiles from "
                              f"now on is not cached (a new process uses the edited sources)", RuntimeWarning, stacklevel=2)


_LISTENER = _NoStaleSaves()
numba.core.event.register("numba:compile", _LISTENER)


class _CompileNotice(numba.core.event.Listener):
    """Says on stderr, once a process and only on a terminal (as the commands' progress bars,
    above any drawn there), that the package's functions are being compiled: the first run
    after an install or an edit spends 10-60 s there before anything else prints. numba raises
    ``numba:compile`` only where it compiles, not where it loads a function from the cache, so
    a warm process says nothing. ``told`` set beforehand keeps it quiet (``python -m
    maglev_gym.warm`` names its own stages)."""

    told = False

    def on_start(self, event: numba.core.event.Event) -> None:
        if self.told:
            return
        dispatcher = event.data["dispatcher"]
        if not getattr(dispatcher.py_func, "__module__", "").startswith(__package__ + "."):
            return
        self.told = True
        # tqdm's write clears a progress bar drawn there (the harness's, say) and redraws it under the line
        from numba.core.caching import NullCache
        from tqdm import tqdm

        after = ("not cached: every process compiles (see the warning)" if isinstance(dispatcher._cache, NullCache)
                 else "later processes load numba's cache; python -m maglev_gym.warm compiles all of it ahead")
        try:  # a notice that cannot be written (its terminal gone meanwhile) must not fail the compile
            if is_terminal(sys.stderr):
                tqdm.write(f"{__package__}: compiling the plant and env step with numba (once after an install or an "
                           f"edit of the sources: 10-60 s; {after})", file=sys.stderr)
        except (ValueError, OSError):
            pass

    def on_end(self, event: numba.core.event.Event) -> None:
        pass


_COMPILE_NOTICE = _CompileNotice()
numba.core.event.register("numba:compile", _COMPILE_NOTICE)


class _InterruptKept(numba.core.event.Listener):
    """Keeps a Ctrl-C (or a ``kill``, which the commands turn into one) that comes while numba
    compiles. LLVM's code generation calls back into Python (llvmlite's object cache, through
    ctypes), and a ``KeyboardInterrupt`` raised in such a callback is not passed on: Python
    prints it as "Exception ignored on calling ctypes callback function" and the compile goes
    on, without the machine code the callback was to keep, so numba then failed with
    ``RuntimeError: no compiled object yet`` (a traceback and exit status 1 from every command
    interrupted during a first compile; an Optuna trial's error, which the study goes on
    from). While any function compiles, such an interrupt is caught here unprinted and raised
    as ``KeyboardInterrupt`` where the compile ends, before numba saves anything to its cache."""

    def __init__(self) -> None:
        self.depth = 0  # compiles open (a function's compile compiles its callees inside it)
        self.swallowed: list[BaseException] = []
        self.previous_hook: Any = None

    def _hook(self, unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            self.swallowed.append(unraisable.exc_value)
        else:
            self.previous_hook(unraisable)

    def on_start(self, event: numba.core.event.Event) -> None:
        if self.depth == 0:
            self.previous_hook, sys.unraisablehook = sys.unraisablehook, self._hook
        self.depth += 1

    def on_end(self, event: numba.core.event.Event) -> None:
        if self.depth == 0:  # a compile whose start this listener did not see (an earlier listener's error)
            return
        self.depth -= 1
        if self.depth:
            return
        sys.unraisablehook = self.previous_hook
        if self.swallowed:
            swallowed, self.swallowed = self.swallowed[0], []
            raise KeyboardInterrupt(*swallowed.args)


_INTERRUPT_KEPT = _InterruptKept()
numba.core.event.register("numba:compile", _INTERRUPT_KEPT)


def jit(fn: Any = None, *, wraps_around: bool = False, **options: Any) -> Any:
    """``numba.njit(cache=True, **options)``, as ``@jit`` or ``@jit(parallel=True)`` (uncached,
    with a warning, where numba can write a cache nowhere: :func:`_enable_caching`).

    ``wraps_around``: the function's unsigned integer arithmetic wraps around by design (the
    noise generator's, :mod:`maglev_gym.rng`). Compiled it does so silently; run as Python
    (``NUMBA_DISABLE_JIT=1``) numpy's scalars do too, with an overflow warning that is silenced
    here for that function alone.
    """

    def decorate(f: Any) -> Any:
        if numba.config.DISABLE_JIT and wraps_around:
            @functools.wraps(f)
            def modular(*args: Any) -> Any:
                with np.errstate(over="ignore"):
                    return f(*args)

            return modular
        dispatcher = numba.njit(**options)(f)
        if not numba.config.DISABLE_JIT:  # (then njit hands back f itself)
            _enable_caching(dispatcher)
        return dispatcher

    return decorate if fn is None else decorate(fn)


#: Whether this process was told that the package's compiled functions are not cached.
_uncached_warned = False


def _enable_caching(dispatcher: Any) -> None:
    """What ``cache=True`` does, except where numba finds no place it can write to (the
    package's folder read-only, as an installed wheel's for another user, and numba's user-wide
    folder too: a read-only home, a container's read-only file system): there ``cache=True``
    raises ``RuntimeError`` at the decoration, so ``import maglev_gym`` failed. The function then
    compiles in each process, with one warning a process saying how to give it a cache."""
    global _uncached_warned
    try:
        dispatcher.enable_caching()
    except RuntimeError as exc:  # numba: "cannot cache function ...: no locator available for file ..."
        if not _uncached_warned:
            _uncached_warned = True
            # a NUMBA_CACHE_DIR already set is the one to change: "set NUMBA_CACHE_DIR" alone read
            # as if the variable had not been seen
            fix = (f"NUMBA_CACHE_DIR={numba.config.CACHE_DIR!r} cannot be written either; set it to a writable folder"
                   if numba.config.CACHE_DIR else "set NUMBA_CACHE_DIR to a writable folder")
            warnings.warn(f"{__package__}'s compiled functions are not cached, so every process compiles them "
                          f"(seconds): numba can write a cache nowhere ({exc}); {fix}", RuntimeWarning, stacklevel=4)


def jit_on_arrays(fn: Any) -> Any:
    """``@jit`` for a loop that Python calls with arrays (the physics API's loops over points).

    Each array argument is made C-contiguous and writable first (``np.require``, a copy only
    when needed). numba compiles a function anew for every layout and write flag of its array
    arguments, so without this the loops would compile once per kind of caller's array (a
    field view of a record array, a broadcast or read-only array). The compiled loop is the
    wrapper's ``compiled`` attribute.
    """
    compiled = jit(fn)

    @functools.wraps(fn)
    def call(*args: Any) -> Any:
        return compiled(*(np.require(a, requirements="CW") if isinstance(a, np.ndarray) else a for a in args))

    call.compiled = compiled
    return call


def records(array: np.ndarray) -> np.ndarray:
    """``array``, a structured array that the compiled functions read as records, as they
    will read it: as it is, or run as Python (``NUMBA_DISABLE_JIT=1``) as an ``np.recarray``
    view, whose elements give their fields as attributes (``s.plant.m``), as numba's records
    do. Only then: a recarray's indexing is Python code, which slows the envs' own Python side."""
    return array.view(np.recarray) if numba.config.DISABLE_JIT else array


def compiled_for(dispatcher: Any, *args: Any) -> Any:
    """The machine code of the ``@jit`` function ``dispatcher`` for the types of ``args``
    (compiled or loaded from the cache now), callable without numba's dispatch.

    At every call numba's dispatcher works out each argument's type to choose the compiled
    version (record arrays cost the most; docs/experiments.md has the measurement). The
    envs' steps call one function with arrays whose types are fixed when the env is made (the
    env's own records and buffers, the action converted to one dtype and layout), so they
    look the version up once. The returned function checks nothing: each call must pass
    arguments of the same types (dtype, dimensions, layout) as ``args``.
    """
    if numba.config.DISABLE_JIT:
        return dispatcher
    signature = tuple(numba.typeof(a) for a in args)
    if signature not in dispatcher.overloads:
        dispatcher.compile(signature)
    return dispatcher.get_overload(signature)


# -- numba's threads ----------------------------------------------------------------------
# numba runs a ``parallel=True`` loop on the first threading layer it finds (TBB, OpenMP,
# else its own workqueue; numba's docs, "The Threading Layers"), and not every layer is safe
# everywhere: GNU OpenMP aborts in a child forked from a process that started it (Gymnasium's
# AsyncVectorEnv forks on Linux), workqueue aborts when two threads run parallel loops at once
# (``train.py -optimize --n-jobs``). There the serial loop runs instead: the same results.
# GNU OpenMP is one library a process: torch's CPU wheel ships it as ``libgomp.so.1``, the name
# numba's omp layer loads, so torch's threads started in a parent hang a forked child's first
# parallel loop on that layer (a DataLoader's workers).

#: The layer this process's threads run on, once started (:func:`start_threads`).
_layer: str | None = None
#: Whether this process was forked from one whose OpenMP threads had started.
_forked_from_omp = False
#: Whether this process was forked from one that had GNU OpenMP (``libgomp.so.1``) loaded:
#: whether another library's OpenMP threads had started there is not known, so none is assumed.
_forked_with_gomp = False


def start_threads() -> None:
    """Start numba's threads (once a process; what its first parallel loop would do) so that
    their layer is known to :func:`threads_usable`."""
    global _layer
    if _layer is None:
        from numba.np.ufunc.parallel import _launch_threads

        _launch_threads()
        _layer = numba.threading_layer()


def _gomp_loaded() -> bool:
    """Whether ``libgomp.so.1`` is loaded in this process (asked of the dynamic loader, which
    loads nothing with ``RTLD_NOLOAD``)."""
    import ctypes

    try:
        ctypes.CDLL("libgomp.so.1", mode=os.RTLD_NOLOAD)
    except (OSError, AttributeError):  # not loaded; no RTLD_NOLOAD (not POSIX)
        return False
    return True


def _after_fork_in_child() -> None:
    global _forked_from_omp, _forked_with_gomp
    from numba.np.ufunc import parallel

    # numba's own state: threads another parallel loop (the user's) started count too
    started = _layer or (numba.threading_layer() if parallel._is_initialized else None)
    _forked_from_omp = _forked_from_omp or started == "omp"
    _forked_with_gomp = _forked_with_gomp or _gomp_loaded()


if hasattr(os, "register_at_fork"):  # POSIX only: Windows has no fork (and no os.register_at_fork)
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _forked_by_multiprocessing() -> bool:
    """Whether this process is a child that ``multiprocessing`` started by forking (Gymnasium's
    AsyncVectorEnv, SB3's SubprocVecEnv, a Pool or DataLoader worker on Linux), the start
    method its ``Process`` was made with (a plain ``multiprocessing.Process``: the default one)."""
    import multiprocessing

    if multiprocessing.parent_process() is None:
        return False
    method = (getattr(multiprocessing.current_process(), "_start_method", None)
              or multiprocessing.get_start_method(allow_none=True)  # allow_none: fixing it here would refuse the user's later choice
              or multiprocessing.get_all_start_methods()[0])  # the platform's default comes first
    return method == "fork"


# A parent that had not imported the package ran no fork hook: a worker that imports it first
# (an env factory's lazy ``import maglev_gym``, a parent that ran only torch) checks the state it
# inherited now, else its first threaded step hung where the parent's OpenMP threads had started.
if _forked_by_multiprocessing():
    _after_fork_in_child()


def threads_usable() -> bool:
    """Whether a parallel loop may run here and now (after :func:`start_threads`): not in a
    child forked from a process with OpenMP threads (numba's, or GNU OpenMP's when the omp layer
    runs on it), not off the main thread on workqueue."""
    if _forked_from_omp or (_forked_with_gomp and _layer == "omp"):
        return False
    return _layer != "workqueue" or threading.get_ident() == threading.main_thread().ident
