"""Plain data for the files runs and the leaderboard write: strict JSON (no NaN) and YAML.

:func:`plain` turns numpy values, tuples, paths and dataclasses into what JSON and YAML hold,
with a non-finite float as ``None`` (JSON's ``null``): strict readers refuse a bare ``NaN``.
Files are written whole or not at all (a temporary file, then a rename), so a crash leaves no
half-written file.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plain", "write_json", "write_yaml"]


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


def _write(path: Path, text: str) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_json(path: str | Path, obj: Any) -> None:
    """``obj`` as strict JSON (``allow_nan=False`` after :func:`plain`), indented."""
    _write(Path(path), json.dumps(plain(obj), indent=2, allow_nan=False) + "\n")


def write_yaml(path: str | Path, obj: Any) -> None:
    """``obj`` as YAML (keys sorted), through :func:`plain`."""
    import yaml

    _write(Path(path), yaml.safe_dump(plain(obj), sort_keys=True))
