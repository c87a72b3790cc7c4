"""One numba cache per pytest-xdist worker, each started from one compiled copy.

The suite runs on both cores (``-n 2`` in ``pyproject.toml``). numba's on-disk cache is safe
to read from many processes, but two processes compiling new signatures of one function at
once can overwrite each other's files (numba#10128). So:

1. before the workers start, the controller runs ``tests/warm_numba.py`` in a process of its
   own, which compiles the env step and the physics loops into ``<base>/warm``;
2. each worker starts from a copy of that cache in ``<base>/<worker id>-<run>`` (its own
   ``NUMBA_CACHE_DIR``, set here before anything imports numba, removed when it exits) and
   compiles anything else into its own copy; the processes a test starts (``train.py``, the
   README's snippets) inherit it.

``<base>`` is ``<NUMBA_CACHE_DIR or the temporary folder's maglev-gym-numba-<uid>>/<checkout>``
(a hash of the checkout's path). ``maglev_gym._jit`` drops cache files written under older
sources in each of them. Without xdist (``-n 0``) none of this runs: the cache stays beside the
sources.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib.util
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _user() -> str:
    """Who runs the suite, to name its numba cache: the uid (POSIX), else the login name
    (Windows has no ``os.getuid``)."""
    if hasattr(os, "getuid"):
        return str(os.getuid())
    import getpass

    try:
        return getpass.getuser()  # Windows: %USERNAME%
    except Exception:
        return "user"


_CHECKOUT = hashlib.sha1(str(ROOT).encode()).hexdigest()[:12]
_BASE = pathlib.Path(os.environ.get("NUMBA_CACHE_DIR") or pathlib.Path(tempfile.gettempdir()) / f"maglev-gym-numba-{_user()}") / _CHECKOUT
_WARM = _BASE / "warm"
_WORKER = os.environ.get("PYTEST_XDIST_WORKER")

if _WORKER:
    # one folder per worker of this run (its parent is the run's controller), removed at its exit
    _mine = _BASE / f"{_WORKER}-{os.getppid()}"
    shutil.rmtree(_mine, ignore_errors=True)
    if _WARM.is_dir():
        shutil.copytree(_WARM, _mine)
    os.environ["NUMBA_CACHE_DIR"] = str(_mine)
    atexit.register(shutil.rmtree, _mine, ignore_errors=True)


def pytest_configure(config: pytest.Config) -> None:
    """In the controller of a parallel run: compile the shared part of the cache once."""
    if _WORKER or not getattr(config.option, "numprocesses", None):
        return
    print(f"\ncompiling the env step for the workers into {_WARM} (tests/warm_numba.py) ...", file=sys.stderr, flush=True)
    # the package the tests import (this checkout under `python -m pytest`, else the installed
    # one): numba's cache is per source path, so the warm-up must compile that one
    spec = importlib.util.find_spec("maglev_gym")
    root = str(pathlib.Path(spec.origin).parents[1]) if spec and spec.origin else ""
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    done = subprocess.run([sys.executable, str(pathlib.Path(__file__).with_name("warm_numba.py"))],
                          env={**os.environ, "NUMBA_CACHE_DIR": str(_WARM), "PYTHONPATH": path})
    if done.returncode != 0:  # the tests then show what is broken; the workers compile for themselves
        print(f"tests/warm_numba.py failed (exit status {done.returncode}); the workers compile on their own",
              file=sys.stderr, flush=True)


@pytest.fixture
def captured_figures(monkeypatch: pytest.MonkeyPatch):
    """``captured_figures(module)``: a list that fills with the figures ``module``'s writers make
    through its ``file_figure`` (``maglev_gym.outputs``' own or an import of it), for a test to
    read their labels and legends after the files are written."""

    def capture(module: object, attribute: str = "file_figure") -> list:
        make = getattr(module, attribute)
        figures = []

        def file_figure(*args, **kwargs):
            fig, axes = make(*args, **kwargs)
            figures.append(fig)
            return fig, axes

        monkeypatch.setattr(module, attribute, file_figure)
        return figures

    return capture


@pytest.fixture(autouse=True)
def _isolated_process_state(monkeypatch: pytest.MonkeyPatch):
    """Each test starts at the repository root (the tests name ``data/...`` relative to it, so
    ``python -m pytest /path/to/tests`` from another folder failed them) and leaves the process
    as it found it: ``train.main()`` called in-process sets torch's thread count
    (``--num-threads``, 1 by default) and, like the other commands' ``run_command``, turns
    SIGTERM into KeyboardInterrupt, for every later test of that worker."""
    monkeypatch.chdir(ROOT)
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    torch = sys.modules.get("torch")  # imported at collection by the modules that use it: not imported here
    threads = torch.get_num_threads() if torch is not None else None
    yield
    for s, handler in handlers.items():
        if handler is not None:
            signal.signal(s, handler)
    if threads is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
