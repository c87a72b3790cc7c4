"""The plant's equations of motion, compiled: the one copy of the dynamics.

Every function here is numba-compiled scalar code for one member: ``x`` is a
:class:`PlantState`, ``p`` a plant record (:data:`~.params.PLANT_DTYPE`), ``u`` the coil
voltage [V] and ``force`` an external force on the ball [N], positive down. The single env,
the batched env (a loop over members), the physics API (a loop over points), the LQR design
and the analysis all run these functions.

State ``x = (z, v, i)``: gap [m] (positive downward from the magnet face), ball velocity
[m/s], coil current [A]. With the magnetic co-energy ``W'(z, i)``, the flux linkage
``lambda = dW'/di`` and the magnetic force ``F = dW'/dz`` (:func:`magnetics`), Lagrange's
equations with the winding's resistance as dissipation (seed 000 eqs. 17-22) give::

    dz/dt = v
    dv/dt = g + (F(z, i) + force - b v) / m
    di/dt = (u - R i - dlambda/dz v) / (dlambda/di)

For the inductance laws, ``W' = L(z) i^2 / 2``: ``dlambda/di = L``, ``dlambda/dz = L' i``,
``F = L' i^2 / 2`` (seed 000 eqs. 20-22), so the stored energy changes by exactly the
electrical input less the resistive and friction losses. Seed 001's textbook model has
constant ``L``, ``F = -K i^2 / max(z, 0.1 mm)`` and no back-EMF, and so no co-energy.

The coil voltage comes from the drive, ``u = E w + u_offset`` for duty ``w``
(:func:`coil_voltage`); with ``unipolar`` the drive cannot reverse the current (a freewheeling
diode holds ``i >= 0``).

Contact is part of the derivative: at the magnet face (``z <= 0``) the ball cannot move up and
at the end of travel (``z >= z_max``, the holder it rests on) it cannot move down, so there a
velocity into the stop is zero and so is an acceleration into it, in every RK4 stage. A ball
held at the face induces no back-EMF. A step that carries the ball past a stop within a
sub-step ends with :func:`stop_at_travel_ends` (a perfectly inelastic contact).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .._jit import jit
from .magnetics import LAW_CODES, TEXTBOOK_MIN_GAP

__all__ = [
    "PlantState",
    "STATE_NAMES",
    "coil_voltage",
    "inductance",
    "magnetics",
    "magnetics_partials",
    "derivatives",
    "rk4_step",
    "stop_at_travel_ends",
    "jacobian",
    "holding_current",
    "derivatives_at",
    "rk4_at",
    "jacobian_at",
    "holding_current_at",
]

#: The plant state, in the order of the physics API's state vectors.
PlantState = namedtuple("PlantState", ("z", "v", "i"))
STATE_NAMES = PlantState._fields

EXPONENTIAL = LAW_CODES["exponential"]
HYPERBOLIC = LAW_CODES["hyperbolic"]
OFFSET_INVERSE = LAW_CODES["offset_inverse"]
TEXTBOOK = LAW_CODES["textbook"]


# -- magnetics ----------------------------------------------------------------------------
@jit
def inductance(p, z):
    """``(L, dL/dz, d2L/dz2)`` of the member's inductance law at gap ``z`` [H, H/m, H/m^2]."""
    if p.law == EXPONENTIAL:  # L_inf + L0 exp(-z/a): INTECO MLS (plant-data.md entry 1)
        e = p.L0 * math.exp(-z / p.a)
        return p.L_inf + e, -e / p.a, e / (p.a * p.a)
    if p.law == HYPERBOLIC:  # L_inf + L0 a / (a + z): Khalil ex. 12.8 (plant-data.md entry 2)
        s = 1.0 / (p.a + z)
        q = p.L0 * p.a * s
        return p.L_inf + q, -q * s, 2.0 * q * s * s
    if p.law == OFFSET_INVERSE:  # L_inf + xi / (x_inf + z), xi = L0, x_inf = a: Hafner (entry 3)
        s = 1.0 / (p.a + z)
        q = p.L0 * s
        return p.L_inf + q, -q * s, 2.0 * q * s * s
    return p.L_inf, 0.0, 0.0  # textbook (seed 001): constant L


@jit
def magnetics(p, z, i):
    """``(dlambda/di, dlambda/dz, F)`` at gap ``z`` and current ``i`` [H, Wb/m, N].

    From the co-energy ``W' = L(z) i^2 / 2``: ``lambda = L i``, ``F = dW'/dz = L' i^2 / 2``
    (seed 000 eqs. 17-19). Textbook (seed 001): ``L`` constant, ``F = -K i^2 / z`` with ``z``
    floored at ``TEXTBOOK_MIN_GAP``, no motional EMF.
    """
    if p.law == TEXTBOOK:
        return p.L_inf, 0.0, -p.K * i * i / max(z, TEXTBOOK_MIN_GAP)
    L, dL, _ = inductance(p, z)
    return L, dL * i, 0.5 * dL * i * i


@jit
def magnetics_partials(p, z, i):
    """Partial derivatives of :func:`magnetics`' three values, for the Jacobian:
    ``(d2lambda/didz, d2lambda/di2, d2lambda/dz2, d2lambda/dzdi, dF/dz, dF/di)``."""
    if p.law == TEXTBOOK:
        zz = max(z, TEXTBOOK_MIN_GAP)
        dF_dz = p.K * i * i / (zz * zz) if z > TEXTBOOK_MIN_GAP else 0.0
        return 0.0, 0.0, 0.0, 0.0, dF_dz, -2.0 * p.K * i / zz
    _, dL, d2L = inductance(p, z)
    return dL, 0.0, d2L * i, dL, 0.5 * d2L * i * i, dL * i


# -- drive and equations of motion ----------------------------------------------------------
@jit
def coil_voltage(p, w):
    """The coil voltage [V] the drive applies at duty ``w``: ``E w + u_offset``."""
    return p.E * w + p.u_offset



@jit
def derivatives(x, u, p, force):
    """``dx/dt`` at state ``x`` (module docstring), the stops included."""
    v = x.v
    at_face = x.z <= 0.0 and v <= 0.0
    at_end = x.z >= p.z_max and v >= 0.0
    if at_face or at_end:
        v = 0.0  # held against the stop: no motion into it
    dlam_di, dlam_dz, f_mag = magnetics(p, x.z, x.i)
    accel = p.g + (f_mag + force - p.b * v) / p.m
    if (at_face and accel < 0.0) or (at_end and accel > 0.0):
        accel = 0.0  # the stop's reaction balances the net force into it
    di = (u - p.R * x.i - dlam_dz * v) / dlam_di
    if p.unipolar and x.i <= 0.0 and di < 0.0:
        di = 0.0  # the freewheeling diode conducts: the current cannot reverse
    return PlantState(v, accel, di)


@jit
def advance(x, dx, h):
    """``x + h dx``, component by component."""
    return PlantState(x.z + h * dx.z, x.v + h * dx.v, x.i + h * dx.i)


@jit
def rk4_slope(k1, k2, k3, k4):
    """Classical RK4's weighted slope ``(k1 + 2 k2 + 2 k3 + k4) / 6``."""
    return PlantState(
        (k1.z + 2.0 * (k2.z + k3.z) + k4.z) / 6.0,
        (k1.v + 2.0 * (k2.v + k3.v) + k4.v) / 6.0,
        (k1.i + 2.0 * (k2.i + k3.i) + k4.i) / 6.0,
    )


@jit
def stop_at_travel_ends(x, p):
    """The constraints at the end of an RK4 sub-step: the gap in ``[0, z_max]`` (a ball that
    reached a stop rests on it, inelastic), and with ``p.unipolar`` a current ``>= 0`` (a
    sub-step can carry it past zero before the diode's clamp in the derivative acts)."""
    i = max(x.i, 0.0) if p.unipolar else x.i
    if x.z < 0.0:
        return PlantState(0.0, max(x.v, 0.0), i)
    if x.z > p.z_max:
        return PlantState(p.z_max, min(x.v, 0.0), i)
    return PlantState(x.z, x.v, i)


@jit
def rk4_step(x, u, p, force, dt, substeps):
    """Advance ``x`` by ``dt`` with ``substeps`` classical RK4 steps, ``u`` and ``force`` held."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = derivatives(x, u, p, force)
        k2 = derivatives(advance(x, k1, 0.5 * h), u, p, force)
        k3 = derivatives(advance(x, k2, 0.5 * h), u, p, force)
        k4 = derivatives(advance(x, k3, h), u, p, force)
        x = stop_at_travel_ends(advance(x, rk4_slope(k1, k2, k3, k4), h), p)
    return x


@jit
def jacobian(x, u, p, A, B):
    """Write ``A = df/dx`` (3, 3) and ``B = df/du`` (3,) of the free motion (no stop) at ``x``."""
    dlam_di, dlam_dz, _ = magnetics(p, x.z, x.i)
    lam_iz, lam_ii, lam_zz, lam_zi, dF_dz, dF_di = magnetics_partials(p, x.z, x.i)
    di = (u - p.R * x.i - dlam_dz * x.v) / dlam_di
    A[0, 0], A[0, 1], A[0, 2] = 0.0, 1.0, 0.0
    A[1, 0], A[1, 1], A[1, 2] = dF_dz / p.m, -p.b / p.m, dF_di / p.m
    A[2, 0] = -(lam_zz * x.v + di * lam_iz) / dlam_di
    A[2, 1] = -dlam_dz / dlam_di
    A[2, 2] = -(p.R + lam_zi * x.v + di * lam_ii) / dlam_di
    B[0], B[1], B[2] = 0.0, 0.0, 1.0 / dlam_di


@jit
def holding_current(p, z):
    """The current whose force holds the ball at rest at gap ``z``: ``F(z, i) = -m g`` (the
    force is ``i^2`` times ``F(z, 1)`` for every law here)."""
    _, _, f1 = magnetics(p, z, 1.0)
    return math.sqrt(-p.m * p.g / f1)


# -- loops over points (the physics API) ------------------------------------------------
@jit
def derivatives_at(plants, X, U, F):
    """:func:`derivatives` at each row of ``X`` (n, 3) with ``U``, ``F`` (n,), plants (n,)."""
    out = np.empty_like(X)
    for k in range(X.shape[0]):
        dx = derivatives(PlantState(X[k, 0], X[k, 1], X[k, 2]), U[k], plants[k], F[k])
        out[k, 0], out[k, 1], out[k, 2] = dx.z, dx.v, dx.i
    return out


@jit
def rk4_at(plants, X, U, F, dt, substeps):
    """:func:`rk4_step` from each row of ``X`` (n, 3); ``substeps`` (n,) integers."""
    out = np.empty_like(X)
    for k in range(X.shape[0]):
        x = rk4_step(PlantState(X[k, 0], X[k, 1], X[k, 2]), U[k], plants[k], F[k], dt, substeps[k])
        out[k, 0], out[k, 1], out[k, 2] = x.z, x.v, x.i
    return out


@jit
def jacobian_at(plants, X, U):
    """:func:`jacobian` at each row of ``X`` (n, 3): ``A`` (n, 3, 3) and ``B`` (n, 3)."""
    n = X.shape[0]
    A = np.empty((n, 3, 3))
    B = np.empty((n, 3))
    for k in range(n):
        jacobian(PlantState(X[k, 0], X[k, 1], X[k, 2]), U[k], plants[k], A[k], B[k])
    return A, B


@jit
def holding_current_at(plants, Z):
    """:func:`holding_current` for each member and gap (n,)."""
    out = np.empty_like(Z)
    for k in range(Z.shape[0]):
        out[k] = holding_current(plants[k], Z[k])
    return out
