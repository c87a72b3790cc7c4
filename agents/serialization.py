"""Plain data for the files runs and the leaderboard write: strict JSON (no NaN) and YAML.

:func:`plain` (:mod:`maglev_gym.outputs`'s) turns numpy values, tuples, paths and dataclasses
into what JSON and YAML hold, with a non-finite float as ``None`` (JSON's ``null``): strict
readers refuse a bare ``NaN``. Files are written whole or not at all (a temporary file, then a rename), so a crash leaves no
half-written file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from maglev_gym.outputs import json_text, plain, write_text

__all__ = ["plain", "write_json", "write_yaml"]


def write_json(path: str | Path, obj: Any) -> None:
    """``obj`` as strict JSON (``allow_nan=False`` after :func:`plain`), indented."""
    write_text(path, json_text(obj))


def write_yaml(path: str | Path, obj: Any) -> None:
    """``obj`` as YAML (keys sorted), through :func:`plain`."""
    import yaml

    write_text(path, yaml.safe_dump(plain(obj), sort_keys=True))
