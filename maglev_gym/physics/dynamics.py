"""Equations of motion, the RK4 integrator and the contact model: the one copy of the dynamics.

State ``x = (z, v, i)``: gap [m] (positive downward from the magnet face), ball velocity [m/s],
coil current [A]. Input ``u``: coil voltage [V] (``u = E w``, seed 000 eq. 1).

With the law's coefficients ``L_eff, k_f, k_e`` (:mod:`.magnetics`), seed 000 eqs. 20-22::

    dz/dt = v
    dv/dt = k_f(z) i^2 / m - (b / m) v + g          (k_f = L'/2: eq. 21)
    di/dt = (u - R i - k_e(z) v i) / L_eff(z)        (k_e = L', L_eff = L: eq. 22)

and seed 001 (constant L, ``k_f = -K / z``, ``k_e = 0``) is the same form.

Arrays put the state axis first: ``x`` has shape ``(3,)`` or ``(3, N, ...)``, so ``x[0]`` is the
gap of every member and each component is a contiguous vector. The kernels :func:`rhs` and
:func:`rk4` take the components separately and work on Python floats (``xp=math``: the single
env's fast path) as well as on arrays (``xp=numpy``: the batched env); :func:`derivatives` and
:func:`rk4_step` are the checked public wrappers.

Contact model (applied after every RK4 sub-step):

* magnet face ``z = 0``: the ball cannot enter the core; it stops there (``z = 0``, an upward
  velocity is zeroed: a perfectly inelastic contact) and leaves again once the net force
  points down;
* end of travel ``z = z_max`` (the holder the ball rests on): likewise, a downward velocity is
  zeroed;
* the textbook law's ``K i^2 / z`` is evaluated at ``max(z, 0.1 mm)``
  (:data:`.magnetics.TEXTBOOK_MIN_GAP`), so nothing is singular at contact.

The current is not clipped: with ``R > 0`` and a bounded ``u`` it stays bounded by itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .magnetics import FN_CACHE_PREFIX
from .params import PlantParams

_FN_MATH = FN_CACHE_PREFIX + "rhs_math"
_FN_NP = FN_CACHE_PREFIX + "rhs_numpy"

__all__ = ["rhs", "rhs_fn", "rk4", "derivatives", "rk4_step", "check_finite", "as_state"]


def rhs(
    p: PlantParams, z: Any, v: Any, i: Any, u: Any, xp: Any = np, force: Any = None
) -> tuple[Any, Any, Any]:
    """Time derivatives ``(dz/dt, dv/dt, di/dt)`` (seed 000 eqs. 20-22), floats or arrays.

    ``force`` is an optional external force on the ball [N], positive downward (a disturbance:
    a push, a tap); it enters eq. 21 as ``force / m``.
    """
    return rhs_fn(p, xp)(z, v, i, u, force)


def rhs_fn(p: PlantParams, xp: Any = np) -> Callable[..., tuple[Any, Any, Any]]:
    """:func:`rhs` with ``p``'s constants bound: ``f(z, v, i, u, force=None)``.

    Built once per parameter set and ``xp`` and cached on ``p`` (frozen: its values cannot
    change; code that writes into its field arrays in place builds a new ``PlantParams``).
    """
    key = _FN_MATH if xp is math else (_FN_NP if xp is np else None)
    if key is None:
        return _make_rhs(p, xp)
    fn = p.__dict__.get(key)
    if fn is None:
        fn = p.__dict__[key] = _make_rhs(p, xp)
    return fn


def _make_rhs(p: PlantParams, xp: Any) -> Callable[..., tuple[Any, Any, Any]]:
    coefficients = p.magnetics.coefficient_fn(xp)
    inv_m, g, R, b_over_m = p.inv_m, p.g, p.R, p.b_over_m  # noqa: N806

    # The equations (seed 000 eqs. 20-22), once for floats and arrays.
    def f(z: Any, v: Any, i: Any, u: Any, force: Any = None) -> tuple[Any, Any, Any]:
        L, k_f, k_e = coefficients(z)  # noqa: N806
        dv = k_f * (i * i) * inv_m + g
        if force is not None:
            dv = dv + force * inv_m
        if b_over_m is not None:  # seed 000 neglects friction (b = 0): skip the term then
            dv = dv - b_over_m * v
        di = (u - R * i - k_e * v * i) / L
        return v, dv, di

    return f


def _contact_float(z: float, v: float, z_max: float) -> tuple[float, float]:
    if z < 0.0:
        return 0.0, (v if v > 0.0 else 0.0)
    if z > z_max:
        return z_max, (v if v < 0.0 else 0.0)
    return z, v


def _contact_array(z: np.ndarray, v: np.ndarray, z_max: Any) -> tuple[np.ndarray, np.ndarray]:
    # Same rule as _contact_float, vectorised: zero the velocity that points into the stop.
    # (z - clipped z) has the sign of the stop's direction; most steps touch nothing.
    zc = np.minimum(np.maximum(z, 0.0), z_max)  # np.clip, without its wrapper's overhead
    over = z - zc
    if over.any():
        v = np.where(over * v > 0.0, 0.0, v)
    return zc, v


def rk4(
    p: PlantParams,
    z: Any,
    v: Any,
    i: Any,
    u: Any,
    dt: float,
    substeps: int = 1,
    xp: Any = np,
    force: Any = None,
) -> tuple[Any, Any, Any]:
    """Advance ``(z, v, i)`` by ``dt`` with ``substeps`` classical RK4 steps, ``u`` held.

    ``xp`` is :mod:`math` for Python floats, :mod:`numpy` for arrays; ``force`` an optional
    external force [N] (positive down) held over the interval, like ``u``. The contact model
    (module docstring) is applied after each sub-step. No input checks: this is the inner
    loop; :func:`rk4_step` is the checked entry point.
    """
    # rhs_fn(p, xp), its cache looked up here (saves a call on the single env's hot path)
    f = p.__dict__.get(_FN_MATH) if xp is math else (p.__dict__.get(_FN_NP) if xp is np else None)
    if f is None:
        f = rhs_fn(p, xp)
    h = dt / substeps
    h2 = 0.5 * h
    h6 = h / 6.0
    contact = _contact_array if xp is np else _contact_float
    z_max = p.z_max
    for _ in range(substeps):
        k1z, k1v, k1i = f(z, v, i, u, force)
        k2z, k2v, k2i = f(z + h2 * k1z, v + h2 * k1v, i + h2 * k1i, u, force)
        k3z, k3v, k3i = f(z + h2 * k2z, v + h2 * k2v, i + h2 * k2i, u, force)
        k4z, k4v, k4i = f(z + h * k3z, v + h * k3v, i + h * k3i, u, force)
        z = z + h6 * (k1z + 2.0 * (k2z + k3z) + k4z)
        v = v + h6 * (k1v + 2.0 * (k2v + k3v) + k4v)
        i = i + h6 * (k1i + 2.0 * (k2i + k3i) + k4i)
        z, v = contact(z, v, z_max)
    return z, v, i


def check_finite(name: str, value: Any) -> np.ndarray:
    """``value`` as a float array, or a ``ValueError`` naming it if any entry is NaN or inf."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf), got {value!r}")
    return arr


def as_state(x: Any) -> np.ndarray:
    """Check a state ``(z, v, i)`` of shape ``(3,)`` or ``(3, N, ...)`` and return it as floats."""
    arr = check_finite("state x", x)
    if arr.ndim == 0 or arr.shape[0] != 3:
        raise ValueError(
            f"state x must have shape (3,) or (3, N) in the order (z, v, i), got shape {arr.shape}"
        )
    return arr


def derivatives(params: PlantParams, x: Any, u: Any) -> np.ndarray:
    """``dx/dt = f(x, u)`` for one state ``(3,)`` or a batch ``(3, N)``.

    Args:
        params: plant parameters; per-member arrays of shape ``(N,)`` broadcast over the batch.
        x: state ``(z, v, i)`` with the state axis first.
        u: coil voltage [V], a scalar or shape ``(N,)``.

    Returns:
        ``dx/dt`` with the shape of ``x``.
    """
    x = as_state(x)
    u = check_finite("voltage u", u)
    return np.stack(np.broadcast_arrays(*rhs(params, x[0], x[1], x[2], u, np)))


def rk4_step(
    params: PlantParams, x: Any, u: Any, dt: float, substeps: int = 1, force: Any = None
) -> np.ndarray:
    """One zero-order-hold interval: ``x(t + dt)`` from ``x(t)`` with ``u`` held (RK4, contact).

    Args:
        params: plant parameters (scalars or per-member arrays).
        x: state ``(3,)`` or ``(3, N)``.
        u: coil voltage [V], scalar or ``(N,)``.
        dt: interval [s], > 0.
        substeps: RK4 steps inside the interval, >= 1.
        force: optional external force on the ball [N], positive downward.
    """
    x = as_state(x)
    u = check_finite("voltage u", u)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite time > 0 s, got {dt!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    if force is not None:
        force = check_finite("force", force)
    z, v, i = rk4(params, x[0], x[1], x[2], u, float(dt), int(substeps), np, force)
    return np.stack(np.broadcast_arrays(z, v, i))
