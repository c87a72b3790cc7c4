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

_KERNELS_MATH = FN_CACHE_PREFIX + "kernels_math"
_KERNELS_NP = FN_CACHE_PREFIX + "kernels_numpy"

__all__ = [
    "rhs",
    "rhs_fn",
    "kernel",
    "Kernel",
    "update_members",
    "derived_values",
    "rk4",
    "derivatives",
    "rk4_step",
    "check_finite",
    "as_state",
    "fast_clip",
]


def _clip_ufunc() -> Any:
    """numpy's ``clip`` ufunc itself: one pass, without ``np.clip``'s Python wrapper.

    ``np.clip`` costs about 1.3 us more than the ufunc per call and ``minimum(maximum(...))``
    makes two passes (twice the ufunc's time at 4096 members). The ufunc has no public name,
    hence the lookup, with the two-pass form as the fallback; all three give the same values.
    """
    for module in ("numpy._core.umath", "numpy.core.umath"):  # numpy >= 2, numpy 1.x
        try:
            clip = __import__(module, fromlist=["clip"]).clip
        except (ImportError, AttributeError):
            continue
        if isinstance(clip, np.ufunc) and clip.nin == 3:
            return clip
    return lambda x, lo, hi: np.minimum(np.maximum(x, lo), hi)


#: ``fast_clip(x, lo, hi)``: ``np.clip`` for arrays, as numpy's clip ufunc (see :func:`_clip_ufunc`).
fast_clip = _clip_ufunc()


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

    The :func:`kernel` at time scale 1 with its inputs converted (``dz/dt = v``).
    """
    k = kernel(p, xp, 1.0)
    f, zeta, uk, inv_m = k.f, k.gap_coordinate, k.u_factor, p.inv_m

    def rhs(z: Any, v: Any, i: Any, u: Any, force: Any = None) -> tuple[Any, Any, Any]:
        dv, di = f(zeta(z), v, i, u * uk, None if force is None else force * inv_m)
        return v, dv, di

    return rhs


class Kernel:
    """The equations (seed 000 eqs. 21-22) with one parameter set's constants bound, scaled.

    ``f(zeta, v, i, uu, aa=None)`` returns ``(s dv/dt, s di/dt)`` for the time scale ``s``
    (:func:`rk4` uses ``h / 2``, so that its stage increments need no multiply). Its inputs
    are in the kernel's units: ``zeta = alpha z + beta`` the law's gap coordinate
    (:meth:`gap_coordinate`), ``uu = u * u_factor`` the coil voltage (``u_factor = s / lam``,
    ``lam`` the law's inductance unit) and ``aa = s force / m`` an external force; see
    :meth:`~.magnetics.MagneticLaw.kernel_constants`. With the law's scaled coefficients
    ``L_n = L_eff / lam``, ``lift = -s k_f / m``, ``e_n = s k_e / lam``::

        s dv/dt = s g - lift i^2 [+ aa] [- s (b / m) v]
        s di/dt = (uu - i (s R / lam + e_n v)) / L_n    (as (i (...) - uu) / (-L_n): in place)

    so that every constant factor is folded in once per parameter set (not per evaluation).
    ``zeta`` moves with the stage velocity at ``alpha h/2`` and ``alpha h`` per unit
    (``ah2``, ``ah``: the stage gaps cost no conversion). ``constants`` are the values the
    closure and :func:`rk4` bind; for numpy, those that are per-member arrays (indices
    ``positions``) are the rows of ``block``, which :func:`update_members` writes in place.
    ``h, h2, two, third`` are :func:`rk4`'s step constants (0-d arrays for numpy: cheaper
    ufunc operands than Python floats); ``rk4_constants`` bundles what :meth:`advance` reads.
    """

    __slots__ = ("scale", "f", "alpha", "beta", "ah2", "ah", "u_factor", "constants", "positions",
                 "block", "h", "h2", "two", "third", "m", "rk4_constants")

    def __init__(self, p: PlantParams, xp: Any, scale: float) -> None:
        K = list(_kernel_constants(p, scale))  # noqa: N806
        self.positions, self.block = (), None
        if xp is np:
            K = [np.array(k) if type(k) is float else k for k in K]  # noqa: N806
            self.positions = _member_positions(K)
            if self.positions:  # the per-member constants as rows of one array (one write each)
                self.block = np.stack([K[j] for j in self.positions])
                for row, j in enumerate(self.positions):
                    K[j] = self.block[row]
        self.scale = scale
        self.constants = K = tuple(K)  # noqa: N806
        nl = len(K) - 6
        coefficients = p.magnetics.kernel_fn(xp, (None, *K[:nl]))
        self.alpha, self.beta = K[0], K[1]
        Rk, self.u_factor, gk, bk, self.ah2, self.ah = K[nl:]  # noqa: N806
        num = np.array if xp is np else float
        self.h, self.h2 = num(2.0 * scale), num(scale)
        self.two, self.third = num(2.0), num(1.0 / 3.0)

        # Written with augmented assignments into the temporaries (the law's fresh e_n, the
        # products made here): for arrays they run in place, which costs about half as much as
        # a binary operation into a new array; for floats they are the same operations.
        def f_frictionless(zeta: Any, v: Any, i: Any, uu: Any, aa: Any = None) -> tuple[Any, Any]:
            neg_L_n, lift, e_n = coefficients(zeta)  # noqa: N806
            lift *= i  # the law's fresh arrays (kernel_fn): lift i^2 and e_n in place
            lift *= i
            dv = gk - lift
            if aa is not None:
                dv += aa
            e_n *= v  # e_n <- (i (s R / lam + e_n v) - uu) / (-L_n)
            e_n += Rk
            e_n *= i
            e_n -= uu
            e_n /= neg_L_n
            return dv, e_n

        def f(zeta: Any, v: Any, i: Any, uu: Any, aa: Any = None) -> tuple[Any, Any]:
            dv, di = f_frictionless(zeta, v, i, uu, aa)
            dv -= bk * v  # viscous friction (dv is f_frictionless's own temporary)
            return dv, di

        # seed 000 neglects friction (b = 0): the term is left out then
        self.f = f_frictionless if bk is None else f
        # what rk4 reads, in one attribute (the single env's hot path)
        self.m, z_max = p.m, p.z_max  # (field values: the arrays a batched env writes in place)
        self.rk4_constants = (self.f, self.h, self.h2, self.ah2, self.ah, self.two, self.third, self.alpha,
                              self.beta, self.u_factor, _contact_array if xp is np else _contact_float, z_max)

    def advance(self, z: Any, v: Any, i: Any, u: Any, substeps: int = 1, force: Any = None) -> tuple[Any, Any, Any]:
        """:func:`rk4` with this kernel (its time scale ``h / 2``): ``substeps`` RK4 steps of ``h``."""
        f, h, h2, ah2, ah, two, third, alpha, beta, uk, contact, z_max = self.rk4_constants
        # The kernel gives the stage slopes times h/2 (A = h/2 dv/dt, B = h/2 di/dt): the classical
        # stages y + h/2 k1, y + h/2 k2, y + h k3 and y + h/6 (k1 + 2 k2 + 2 k3 + k4) become
        # y + A1, y + A2, y + 2 A3 and y + (A1 + 2 (A2 + A3) + A4) / 3. dz/dt = v, so the stages'
        # z-slopes are the stage velocities v, v2 = v + A1, v3 = v + A2, v4 = v + 2 A3, and
        # h/6 (v + 2 v2 + 2 v3 + v4) = h (v + (A1 + A2 + A3) / 3): the z and v updates share
        # A2 + A3 and A1 + A2 + A3.
        uu = u * uk  # held: scaled once, not per evaluation
        aa = None if force is None else force * (h2 / self.m)
        # Augmented assignments write into this function's own temporaries (in place for arrays:
        # about half the cost of a binary operation into a new array; the same for floats), each
        # after its last other use; the sums are the ones above, in the same order.
        for _ in range(substeps):
            # Kernel.gap_coordinate, inlined; the stage gaps z + h/2 v... are zeta + alpha h/2 v...
            if alpha is None:
                zeta = z if beta is None else z + beta
            else:
                zeta = z * alpha
                if beta is not None:
                    zeta += beta
            A1, B1 = f(zeta, v, i, uu, aa)  # noqa: N806
            v2 = v + A1
            g = ah2 * v
            g += zeta
            A2, B2 = f(g, v2, i + B1, uu, aa)  # noqa: N806
            v3 = v + A2
            g = ah2 * v2
            g += zeta
            A3, B3 = f(g, v3, i + B2, uu, aa)  # noqa: N806
            v4 = two * A3
            v4 += v
            i4 = two * B3
            i4 += i
            g = ah * v3
            g += zeta
            A4, B4 = f(g, v4, i4, uu, aa)  # noqa: N806
            A2 += A3  # A2 + A3
            A1 += A2  # A1 + A2 + A3
            zn = third * A1  # z + h (v + (A1 + A2 + A3) / 3)
            zn += v
            zn *= h
            zn += z
            A1 += A2  # v + ((A1 + A2 + A3) + (A2 + A3) + A4) / 3
            A1 += A4
            A1 *= third
            A1 += v
            B2 += B3  # i + (B1 + 2 (B2 + B3) + B4) / 3
            B2 *= two
            B2 += B1
            B2 += B4
            B2 *= third
            B2 += i
            z, v = contact(zn, A1, z_max)
            i = B2
        return z, v, i

    def gap_coordinate(self, z: Any) -> Any:
        """``zeta = alpha z + beta``, the gap as the kernel takes it."""
        alpha, beta = self.alpha, self.beta
        zeta = z if alpha is None else z * alpha
        return zeta if beta is None else zeta + beta


def _kernel_constants(p: PlantParams, s: Any) -> tuple[Any, ...]:
    """The law's kernel constants without ``lam``, then ``(s R / lam, s / lam, s g,
    s b / m or None, alpha s, 2 alpha s)`` (``alpha`` ``None``: 1)."""
    lam, *law = p.magnetics.kernel_constants(s * p.inv_m, s)
    alpha = law[0]
    bm = p.b_over_m
    ah2 = s if alpha is None else alpha * s
    return (*law, (s * p.R) / lam, s / lam, s * p.g, None if bm is None else s * bm, ah2, 2.0 * ah2)


def kernel(p: PlantParams, xp: Any = np, scale: float = 1.0) -> Kernel:
    """The :class:`Kernel` of ``p`` for ``xp`` and time scale ``scale``.

    Built once per parameter set, ``xp`` and scale and cached on ``p`` (frozen: its values
    cannot change; code that writes into its field arrays in place builds a new
    ``PlantParams`` or calls :func:`update_members`).
    """
    key = _KERNELS_MATH if xp is math else (_KERNELS_NP if xp is np else None)
    if key is None:
        return Kernel(p, xp, scale)
    cache = p.__dict__.get(key)
    if cache is None:
        cache = p.__dict__[key] = {}
    k = cache.get(scale)
    if k is None:
        k = cache[scale] = Kernel(p, xp, scale)
    return k


def _member_positions(K: list[Any]) -> tuple[int, ...]:
    """Indices of the per-member arrays among kernel constants (all of one shape, or none)."""
    pos = tuple(j for j, k in enumerate(K) if isinstance(k, np.ndarray) and k.ndim)
    return pos if len({K[j].shape for j in pos}) <= 1 else ()


def derived_values(
    q: PlantParams, scale: float, out: np.ndarray | None = None
) -> tuple[float, tuple[int, ...], np.ndarray | None]:
    """``(scale, positions, block)``: the per-member constants of ``q``'s numpy :class:`Kernel`
    at time scale ``scale``, stacked (``None`` if there are none), for :func:`update_members`.

    Computed ahead for a whole block of members (the batched env's episode pool), so that an
    autoreset only copies them. ``out``: the array to stack them into (one row each).
    """
    K = list(_kernel_constants(q, scale))  # noqa: N806
    pos = _member_positions(K)
    if not pos:
        return scale, pos, None
    if out is None:
        return scale, pos, np.stack([K[j] for j in pos])
    for row, j in enumerate(pos):
        out[row] = K[j]
    return scale, pos, out


def update_members(p: PlantParams, idx: np.ndarray, derived: tuple[Any, ...] | None = None) -> None:
    """Bring ``p``'s cached derived values up to date after its per-member field arrays were
    written in place at members ``idx`` (by the caller).

    ``derived`` is :func:`derived_values` of the new members' values: a cached numpy kernel at
    that scale gets them written into its constants (one array operation). Other cached
    kernels, the law's plain coefficient closures and ``p.inv_m`` are dropped (rebuilt from
    the fields on use). For the batched env's autoresets: a new parameter set would rebuild
    every derived array (about ten operations over all members) at each step where some
    member restarts.
    """
    law = p.magnetics.__dict__
    for key in [k for k in law if k.startswith(FN_CACHE_PREFIX)]:
        del law[key]
    d = p.__dict__
    d.pop("inv_m", None)
    d.pop("b_over_m", None)  # (b / m may change between None and not where b is per-member)
    d.pop(_KERNELS_MATH, None)
    kernels = d.get(_KERNELS_NP)
    if not kernels:
        return
    b_fixed = not (isinstance(p.b, np.ndarray) and p.b.ndim)
    for scale, k in list(kernels.items()):
        if b_fixed and derived is not None and derived[0] == scale and derived[1] == k.positions:
            if k.block is not None:
                k.block[:, idx] = derived[2]
        else:
            del kernels[scale]


def _contact_float(z: float, v: float, z_max: float) -> tuple[float, float]:
    if z < 0.0:
        return 0.0, (v if v > 0.0 else 0.0)
    if z > z_max:
        return z_max, (v if v < 0.0 else 0.0)
    return z, v


def _contact_array(z: np.ndarray, v: np.ndarray, z_max: Any) -> tuple[np.ndarray, np.ndarray]:
    # Same rule as _contact_float, vectorised: zero the velocity that points into the stop;
    # (z - clipped z) has the sign of the stop's direction. Few members are at a stop, so the
    # rule runs on those only (found with one comparison), and v, rk4's own fresh array, is
    # changed in place.
    zc = fast_clip(z, 0.0, z_max)
    if type(v) is not np.ndarray or v.ndim == 0 or v.shape != zc.shape:  # one state (rk4_step), a v that broadcasts
        return zc, np.where((z - zc) * v > 0.0, 0.0, v)
    out = (z != zc).nonzero()
    if out[0].size:
        v[tuple(k[(z[out] - zc[out]) * v[out] > 0.0] for k in out)] = 0.0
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
    loop; :func:`rk4_step` is the checked entry point. Arrays among ``z, v, i`` share one
    shape, which the parameters, ``u`` and ``force`` broadcast to (the kernel writes into its
    temporaries in place); :func:`rk4_step` broadcasts its inputs so.
    """
    h2 = 0.5 * (dt / substeps)
    # kernel(p, xp, h2), its cache looked up here (saves a call on the single env's hot path)
    cache = p.__dict__.get(_KERNELS_MATH) if xp is math else (p.__dict__.get(_KERNELS_NP) if xp is np else None)
    k = None if cache is None else cache.get(h2)
    if k is None:
        k = kernel(p, xp, h2)
    return k.advance(z, v, i, u, substeps, force)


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
    x = _full_batch(params, x, u)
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
    x = _full_batch(params, x, u, force)
    z, v, i = rk4(params, x[0], x[1], x[2], u, float(dt), int(substeps), np, force)
    return np.stack(np.broadcast_arrays(z, v, i))


def _full_batch(params: PlantParams, x: np.ndarray, *others: Any) -> np.ndarray:
    """``x`` broadcast to the batch shape of ``x``, the parameters and ``others`` (rk4's and the
    kernel's in-place temporaries take that shape from the state)."""
    shapes = [np.shape(a) for a in (*params.as_dict().values(), *others) if a is not None]
    shape = np.broadcast_shapes(x.shape[1:], *shapes)
    return x if shape == x.shape[1:] else np.broadcast_to(x, (3, *shape))
