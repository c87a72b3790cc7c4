"""How the package compiles its plant and env step: numba's ``njit`` with an on-disk cache.

``@jit`` is ``numba.njit(cache=True)``: the first call in a fresh checkout compiles (seconds)
and writes machine code into ``__pycache__`` beside the sources; later processes load it.

numba checks a cached function against the stamp of its *own* source file only, so an edit
to a compiled function in another module (a sensor stage called by the env step, say) would
leave the caller's stale machine code in use. Hence, at import, :func:`invalidate_stale_cache`
hashes every source file of the package and, when the hash differs from the one stored
beside the cache, deletes the package's cache files before anything is loaded from them.
"""

from __future__ import annotations

import functools
import hashlib
import pathlib
from typing import Any

import numba

__all__ = ["jit", "invalidate_stale_cache"]

PACKAGE = pathlib.Path(__file__).resolve().parent
_STAMP = PACKAGE / "__pycache__" / "numba-sources.sha256"


def _sources_hash() -> str:
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def invalidate_stale_cache() -> None:
    """Delete the package's numba cache files if any source file changed since they were written."""
    current = _sources_hash()
    try:
        if _STAMP.read_text() == current:
            return
    except OSError:
        pass
    try:
        for path in PACKAGE.rglob("__pycache__/*.nb[ic]"):
            path.unlink(missing_ok=True)
        _STAMP.parent.mkdir(exist_ok=True)
        _STAMP.write_text(current)
    except OSError:  # a read-only install: numba then caches in its user-wide folder
        pass


invalidate_stale_cache()


def jit(fn: Any = None, **options: Any) -> Any:
    """``numba.njit(cache=True, **options)``, as ``@jit`` or ``@jit(parallel=True)``."""
    decorate = functools.partial(numba.njit, cache=True, **options)
    return decorate if fn is None else decorate(fn)
