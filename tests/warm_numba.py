"""Compile the package's numba functions on the signatures the suite uses (into ``NUMBA_CACHE_DIR``).

``tests/conftest.py`` runs this once, in a process of its own, before the pytest-xdist
workers start, and gives each worker a copy of the cache it wrote: the workers then load
the compiled step instead of each compiling it. What this leaves out, a worker compiles into
its own copy. Run by hand: ``NUMBA_CACHE_DIR=/tmp/cache python tests/warm_numba.py``. The
warm-up itself is the package's (``python -m maglev_gym.warm``, what an installed package's
user runs to fill the cache ahead of use).
"""

from __future__ import annotations

from maglev_gym.warm import warm

if __name__ == "__main__":
    warm()
