"""Gymnasium vector-env infos: one member's dict, and the values of the step just taken.

A Gymnasium ``VectorEnv`` returns one info dict of arrays (``info[key][i]`` is member ``i``'s,
valid where ``info["_" + key][i]``). Under SAME_STEP autoreset (``MagLevVectorEnv``) the step
that ends a member's episode already returns the next episode's first values, and the ending
step's own info is ``info["final_info"]``. These helpers are the one place that layout is read:
the SB3 adapter builds per-member dicts with :func:`member_info`, the training metrics and the
evaluation harness read the ending steps' values with :func:`step_values`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["masked_off", "member_info", "member_value", "step_values"]


def member_value(value: Any, i: int, n: int) -> Any:
    """Entry ``i`` of a batched info value (array of length n, nested dict, or a scalar)."""
    if isinstance(value, dict):
        return member_info(value, i, n)
    if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n:
        return value[i]
    if isinstance(value, (list, tuple)) and len(value) == n:
        return value[i]
    return value


def masked_off(info: dict, key: str, i: int, n: int) -> bool:
    """Whether ``info[key]`` has no value for member ``i`` (its ``_key`` mask is False there: a
    vector wrapper's ``episode`` of a member whose episode goes on holds zeros)."""
    mask = info.get("_" + key)
    return isinstance(mask, np.ndarray) and mask.shape == (n,) and not mask[i]


def member_info(info: dict, i: int, n: int, skip: tuple[str, ...] = ()) -> dict:
    """Member ``i`` of a vector info dict of ``n`` members (keys masked off by ``_key`` are
    left out), without the keys in ``skip``."""
    out = {}
    for key, value in info.items():
        if key.startswith("_") or key in skip or masked_off(info, key, i, n):
            continue
        out[key] = member_value(value, i, n)
    return out


def step_values(info: dict, keys: Sequence[str], done: np.ndarray) -> dict[str, np.ndarray] | None:
    """``{key: (N,) float array}`` of the step just taken: for the members in ``done`` the
    ending step's values (``info["final_info"]``), for the others the step's own. ``None``
    when a key is missing or not one value per member (not a MagLev env)."""
    done = np.asarray(done, dtype=bool)
    n = done.shape[0]
    final = info.get("final_info") if done.any() else None
    out = {}
    for key in keys:
        if key not in info:
            return None
        value = np.asarray(info[key], dtype=float)
        if value.shape not in ((n,), ()):
            return None
        value = np.broadcast_to(value, (n,)).copy()
        if isinstance(final, dict) and key in final:
            value[done] = np.broadcast_to(np.asarray(final[key], dtype=float), (n,))[done]
        out[key] = value
    return out
