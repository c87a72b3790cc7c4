"""The physics API on arrays: checked entry points to the compiled model (:mod:`.model`).

State vectors put the state axis first: ``x`` has shape ``(3,)`` or ``(3, N)`` in the order
``(z, v, i)`` (:data:`~.model.STATE_NAMES`); the input ``u`` is the coil voltage [V], a scalar
or ``(N,)``. A :class:`~.params.PlantParams` whose fields are ``(N,)`` arrays is a batch of
plants, one per column. Each function checks its inputs, then runs the compiled scalar model
once per point: the numbers are those the envs compute.

Integration step size: explicit RK4 is accurate and stable when ``|lambda h| <= 0.2`` for the
plant's fastest eigenvalue ``lambda`` (local error ``~|lambda h|^5 / 120``, far inside the
stability region ``|lambda h| < 2.78``). :func:`fastest_rate` bounds ``|lambda|`` over the
operating range and :func:`substeps_for` picks the sub-steps of a control period from it;
an explicit ``substeps`` that breaks the bound is refused.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..checks import check_real_array
from . import model
from .params import PlantParams

__all__ = [
    "MAX_RATE_STEP",
    "as_state",
    "check_finite",
    "derivatives",
    "fastest_rate",
    "rk4_step",
    "substeps_for",
]

#: The largest ``|lambda h|`` an RK4 sub-step may take (module docstring).
MAX_RATE_STEP = 0.2

#: Gaps, as fractions of the travel, at which :func:`fastest_rate` looks for the fastest mode.
RATE_GAPS = np.linspace(0.05, 1.0, 20)

_RATE_CACHE: dict[bytes, np.ndarray] = {}


def check_finite(name: str, value: Any) -> np.ndarray:
    """``value`` as a float array, or a ``TypeError``/``ValueError`` naming it (not real
    numbers; NaN or inf)."""
    return check_real_array(name, value)


def as_state(x: Any) -> np.ndarray:
    """Check a state ``(z, v, i)`` of shape ``(3,)`` or ``(3, N)`` and return it as floats."""
    arr = check_finite("state x", x)
    if arr.ndim not in (1, 2) or arr.shape[0] != 3:
        raise ValueError(
            f"state x must have shape (3,) or (3, N) in the order (z, v, i), got shape {arr.shape}"
        )
    return arr


def _points(params: PlantParams, x: Any, u: Any, force: Any = None) -> tuple[np.ndarray, ...]:
    """Checked inputs as one row per point: plants (n,), X (n, 3), U (n,), F (n,), and whether
    the caller gave one state (shape ``(3,)``)."""
    x = as_state(x)
    u = check_finite("voltage u", u)
    f = np.zeros(()) if force is None else check_finite("force", force)
    shape = np.broadcast_shapes(x.shape[1:], u.shape, f.shape, (params.batch_size,) if params.batch_size else ())
    if len(shape) > 1:
        raise ValueError(f"inputs must broadcast to one batch axis, got shape {shape}")
    n = shape[0] if shape else 1
    plants = params.records(n)
    if plants.shape[0] != n:
        raise ValueError(f"params hold {plants.shape[0]} members but the inputs {n}")
    X = np.ascontiguousarray(np.broadcast_to(x.reshape(3, -1), (3, n)).T)
    U = np.ascontiguousarray(np.broadcast_to(u.reshape(-1), (n,)))
    F = np.ascontiguousarray(np.broadcast_to(f.reshape(-1), (n,)))
    z_max = plants["z_max"]
    bad = (X[:, 0] < 0.0) | (X[:, 0] > z_max)
    if bad.any():
        raise ValueError(f"state gap z = {X[bad, 0][:5].tolist()} m is outside the travel [0, z_max = {z_max[bad][:5].tolist()}] m")
    lo, hi = plants["u_offset"], plants["u_offset"] + plants["E"]
    bad = (U < lo) | (U > hi)
    if bad.any():
        raise ValueError(
            f"voltage u = {U[bad][:5].tolist()} V is outside the supply range [u_offset, E + u_offset] = "
            f"[{lo[bad][0]:g}, {hi[bad][0]:g}] V"
        )
    return plants, X, U, F, x.ndim == 1 and shape == ()


def _shaped(rows: np.ndarray, single: bool) -> np.ndarray:
    return rows[0] if single else np.ascontiguousarray(rows.T)


def derivatives(params: PlantParams, x: Any, u: Any, force: Any = None) -> np.ndarray:
    """``dx/dt = f(x, u)`` for one state ``(3,)`` or a batch ``(3, N)``, the stops included.

    Args:
        params: plant parameters; per-member arrays of shape ``(N,)`` broadcast over the batch.
        x: state ``(z, v, i)`` with the state axis first; the gap within ``[0, z_max]``.
        u: coil voltage [V] in the drive's range ``[u_offset, E + u_offset]`` (``[0, E]`` for
            the presets), a scalar or shape ``(N,)``.
        force: optional external force on the ball [N], positive downward.

    Returns:
        ``dx/dt`` with the shape of ``x`` (``(3, N)`` when ``u`` or ``params`` are batched).
    """
    plants, X, U, F, single = _points(params, x, u, force)
    return _shaped(model.derivatives_at(plants, X, U, F), single)


def fastest_rate(params: PlantParams) -> Any:
    """``max |lambda|`` [1/s] of the Jacobian over the operating range: at rest at
    :data:`RATE_GAPS` of the travel, carrying the current that holds the ball there (at most
    what the drive's highest voltage drives). A float, or ``(N,)`` for a batch."""
    plants = params.records()
    key = plants.tobytes()
    rates = _RATE_CACHE.get(key)
    if rates is None:
        n, g = plants.shape[0], RATE_GAPS.size
        members = np.repeat(plants, g)
        z = (RATE_GAPS[None, :] * plants["z_max"][:, None]).reshape(-1)
        u_max = members["E"] + members["u_offset"]
        i = np.minimum(model.holding_current_at(members, z), np.maximum(u_max, 0.0) / members["R"])
        X = np.stack([z, np.zeros_like(z), i], axis=1)
        A, _ = model.jacobian_at(members, X, np.clip(members["R"] * i, members["u_offset"], u_max))
        rates = np.abs(np.linalg.eigvals(A)).max(axis=1).reshape(n, g).max(axis=1)
        if len(_RATE_CACHE) > 1024:
            _RATE_CACHE.clear()
        _RATE_CACHE[key] = rates
    return rates if params.batch_size else float(rates[0])


def substeps_for(params: PlantParams, dt: float) -> Any:
    """The fewest RK4 sub-steps of ``dt`` with ``|lambda| dt / substeps <= MAX_RATE_STEP``
    (an int, or ``(N,)`` integers for a batch)."""
    n = np.maximum(1, np.ceil(np.asarray(fastest_rate(params)) * dt / MAX_RATE_STEP - 1e-9)).astype(np.int64)
    return int(n) if n.ndim == 0 else n


def check_substeps(params: PlantParams, dt: float, substeps: Any) -> int:
    """The RK4 sub-steps of ``dt`` for every plant of ``params``: ``substeps`` if it is an
    integer >= 1 that keeps ``|lambda h| <= MAX_RATE_STEP`` for each of them, else an error
    naming the fewest that do; ``None`` gives that fewest number (:func:`substeps_for`)."""
    needed = int(np.max(substeps_for(params, dt)))
    if substeps is None:
        return needed
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1 or None (chosen from the plant), got {substeps!r}")
    if substeps < needed:
        rate = float(np.max(fastest_rate(params)))
        raise ValueError(
            f"substeps={substeps} gives RK4 steps of {dt / substeps:.3g} s, and the plant's fastest mode "
            f"({rate:.4g} 1/s) then has |lambda h| = {rate * dt / substeps:.3g} > {MAX_RATE_STEP}; "
            f"allowed: substeps >= {needed} at a step of {dt:g} s, or None to choose it"
        )
    return int(substeps)


def rk4_step(
    params: PlantParams, x: Any, u: Any, dt: float, substeps: int | None = None, force: Any = None
) -> np.ndarray:
    """One zero-order-hold interval: ``x(t + dt)`` from ``x(t)`` with ``u`` held (RK4, stops).

    Args:
        params: plant parameters (scalars or per-member arrays).
        x: state ``(3,)`` or ``(3, N)``.
        u: coil voltage [V] in ``[0, E]``, scalar or ``(N,)``.
        dt: interval [s], > 0.
        substeps: RK4 steps inside the interval; ``None`` picks them from the plant's fastest
            mode (:func:`substeps_for`), a number that is too small is refused.
        force: optional external force on the ball [N], positive downward, held like ``u``.
    """
    plants, X, U, F, single = _points(params, x, u, force)
    dt = float(check_finite("dt", dt))
    if not dt > 0:
        raise ValueError(f"dt must be a finite time > 0 s, got {dt!r}")
    steps = np.full(X.shape[0], check_substeps(params, dt, substeps), dtype=np.int64)
    return _shaped(model.rk4_at(plants, X, U, F, dt, steps), single)
