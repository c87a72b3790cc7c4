"""How the package compiles its plant and env step: numba's ``njit`` with an on-disk cache.

``@jit`` is ``numba.njit(cache=True)``: the first call in a fresh checkout compiles (seconds)
and writes machine code into ``__pycache__`` beside the sources (or under ``NUMBA_CACHE_DIR``,
when set); later processes load it.

numba checks a cached function against the stamp of its *own* source file only, so an edit
to a compiled function in another module (a sensor stage called by the env step, say) would
leave the caller's stale machine code in use. Hence, at import, :func:`invalidate_stale_cache`
hashes every source file of the package and, when the hash differs from the one stored
beside the cache, deletes the package's cache files before anything is loaded from them.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pathlib
from typing import Any

import numba
import numpy as np

__all__ = ["jit", "jit_on_arrays", "compiled_for", "invalidate_stale_cache"]

#: The package's folder as numba names it (the imported path, not resolved: numba's cache
#: locators hash the path they see in the functions' code objects).
PACKAGE = pathlib.Path(os.path.dirname(os.path.abspath(__file__)))


def _sources_hash() -> str:
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _cache_folders() -> tuple[list[pathlib.Path], pathlib.Path]:
    """The folders numba writes the package's cache files to, and the stamp file's path.

    By default a ``__pycache__`` beside each source folder; with ``NUMBA_CACHE_DIR`` set,
    numba's user-provided locator's folder per source folder (``<name>_<sha1 of its path>``
    in that directory, ``numba.core.caching._CacheLocator.get_suitable_cache_subpath``).
    """
    sources = sorted({path.parent for path in PACKAGE.rglob("*.py")})
    base = os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        return [folder / "__pycache__" for folder in sources], PACKAGE / "__pycache__" / "numba-sources.sha256"
    root = pathlib.Path(base)

    def located(folder: pathlib.Path) -> pathlib.Path:
        return root / f"{folder.name}_{hashlib.sha1(str(folder).encode()).hexdigest()}"

    return [located(folder) for folder in sources], located(PACKAGE) / "numba-sources.sha256"


def invalidate_stale_cache() -> None:
    """Delete the package's numba cache files if any source file changed since they were written."""
    current = _sources_hash()
    folders, stamp = _cache_folders()
    try:
        if stamp.read_text() == current:
            return
    except OSError:
        pass
    try:
        for folder in folders:
            for path in folder.glob("*.nb[ic]"):
                path.unlink(missing_ok=True)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(current)
    except OSError:  # a read-only install: numba then caches in its user-wide folder
        pass


invalidate_stale_cache()


def jit(fn: Any = None, **options: Any) -> Any:
    """``numba.njit(cache=True, **options)``, as ``@jit`` or ``@jit(parallel=True)``."""
    decorate = functools.partial(numba.njit, cache=True, **options)
    return decorate if fn is None else decorate(fn)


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


def compiled_for(dispatcher: Any, *args: Any) -> Any:
    """The machine code of the ``@jit`` function ``dispatcher`` for the types of ``args``
    (compiled or loaded from the cache now), callable without numba's dispatch.

    At every call numba's dispatcher works out each argument's type to choose the compiled
    version (record arrays cost the most; a single-env step is about 6 % shorter without it,
    docs/experiments.md). The
    envs' steps call one function with arrays whose types are fixed when the env is made (the
    env's own records and buffers, the action converted to one dtype and layout), so they
    look the version up once. The returned function checks nothing: each call must pass
    arguments of the same types (dtype, dimensions, layout) as ``args``.
    """
    signature = tuple(numba.typeof(a) for a in args)
    if signature not in dispatcher.overloads:
        dispatcher.compile(signature)
    return dispatcher.get_overload(signature)
