"""One numba cache per pytest-xdist worker.

The suite runs on both cores (``-n 2`` in ``pyproject.toml``). numba's on-disk cache is safe
to read from many processes, but two processes compiling new signatures of one function at
once can overwrite each other's files (numba#10128). So each worker compiles into its own
cache: ``NUMBA_CACHE_DIR`` is set here, before anything imports numba, and the processes a
test starts (``train.py``, the README's snippets) inherit it. ``maglev_gym._jit`` drops a
worker's cache files when the package's sources change, as it does for the in-tree cache.
"""

from __future__ import annotations

import os
import pathlib
import tempfile

_worker = os.environ.get("PYTEST_XDIST_WORKER")
if _worker:
    _base = os.environ.get("NUMBA_CACHE_DIR") or str(pathlib.Path(tempfile.gettempdir()) / f"maglev-gym-numba-{os.getuid()}")
    os.environ["NUMBA_CACHE_DIR"] = str(pathlib.Path(_base) / _worker)
