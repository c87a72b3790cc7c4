"""The plant's equations of motion, compiled: the one copy of the dynamics.

Every function here is numba-compiled scalar code for one member: ``x`` is a
:class:`PlantState`, ``p`` a plant record (:data:`~.params.PLANT_DTYPE`), ``u`` the coil
voltage [V] and ``force`` an external force on the ball [N], positive down. The single env,
the batched env (a loop over members), the physics API (a loop over points), the LQR design,
the analysis and the calibration's simulation all run these functions.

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

The coil voltage comes from the drive, ``u = E w + u_offset`` for duty ``w``, or with a knee
width ``u_knee > 0`` its softplus ``u_knee ln(1 + exp((E w + u_offset) / u_knee))``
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

from .._jit import jit, jit_on_arrays
from .effects import ALPHA_COPPER, EFFECT_BITS, T_REF
from .magnetics import LAW_CODES, TEXTBOOK_MIN_GAP

__all__ = [
    "PlantState",
    "FullState",
    "STATE_NAMES",
    "coil_voltage",
    "coil_voltage_slope",
    "duty_of",
    "drive_knee",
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
    "holding_point_at",
    "drive_knee_inverse",
    "drive_knee_slope",
    "advance",
    "rk4_slope",
    "magnetizing",
    "magnetizing_partials",
    "field_energy",
    "resistances",
    "winding_resistances",
    "resistances_at",
    "drive_voltages",
    "one_way",
    "bridge_voltage",
    "electrical",
    "full_derivatives",
    "full_advance",
    "full_rk4_slope",
    "full_stop_at_travel_ends",
    "full_substep",
    "full_rk4_step",
    "power_terms",
    "full_jacobian",
    "holding_magnetizing_current",
    "rest_currents",
    "rest_state",
    "full_derivatives_at",
    "full_rk4_at",
    "full_jacobian_at",
    "rest_state_at",
    "duties_at",
    "energy_books_at",
    "stored_energies_at",
    "drive_voltage_at",
    "drive_duty_at",
    "drive_voltage_slope_at",
    "full_rk4_stages",
]

#: The plant state, in the order of the physics API's state vectors.
PlantState = namedtuple("PlantState", ("z", "v", "i"))
#: Names of the state components, in order: gap [m], velocity [m/s], coil current [A] (the
#: python-control conversions name their states so: ``StateSpace.to_control``).
STATE_NAMES = PlantState._fields
#: The state of the model with effects and a second winding (:func:`full_derivatives`):
#: winding 2's current ``i2`` [A] (the eddy loop, or the two-coil plant's second winding)
#: and the winding temperature ``T`` [C].
FullState = namedtuple("FullState", ("z", "v", "i", "i2", "T"))

THERMAL = EFFECT_BITS["thermal"]
SATURATION = EFFECT_BITS["saturation"]
DRAG = EFFECT_BITS["drag"]
POWER_STAGE = EFFECT_BITS["power_stage"]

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
def drive_knee(s, x):
    """The drive's volts [V] for the affine map's volts ``x = E w + u_offset``: ``x`` itself
    (knee width ``s = u_knee = 0``, the affine drive), or the softplus ``s ln(1 + exp(x / s))``.
    The softplus follows the line where ``x >> s`` (it lies above it by
    ``s ln(1 + exp(-x/s))``), gives ``s ln 2`` at its zero crossing and falls towards 0 V
    like ``s exp(x / s)`` below: the smooth knee of a rig's PWM driver whose average voltage
    leaves the line at low duty, where the current falls smoothly to zero
    (docs/calibration.md)."""
    if s > 0.0:
        y = x / s
        return s * (max(y, 0.0) + math.log1p(math.exp(-abs(y))))
    return x


@jit
def drive_knee_inverse(s, u):
    """The affine volts ``x`` whose :func:`drive_knee` (knee width ``s``) is ``u``: ``u`` itself
    without a knee, else ``u + s ln(1 - exp(-u / s))`` (``-inf`` for ``u <= 0``, which the knee
    never gives)."""
    if s > 0.0:
        if u <= 0.0:
            return -math.inf
        return u + s * math.log(-math.expm1(-u / s))
    return u


@jit
def drive_knee_slope(s, x):
    """``d drive_knee / dx`` at the affine volts ``x``: 1 without a knee (``s = 0``), else the
    logistic ``1 / (1 + exp(-x / s))``."""
    if s > 0.0:
        y = x / s
        if y >= 0.0:
            return 1.0 / (1.0 + math.exp(-y))
        e = math.exp(y)
        return e / (1.0 + e)
    return 1.0


@jit
def coil_voltage(p, w):
    """The coil voltage [V] the drive applies at duty ``w``: ``E w + u_offset`` through the
    drive's knee (:func:`drive_knee`; none by default)."""
    return drive_knee(p.u_knee, p.E * w + p.u_offset)


@jit
def coil_voltage_slope(p, w):
    """``du/dw`` [V per unit duty] of :func:`coil_voltage` at duty ``w`` (``E`` without a
    knee)."""
    return p.E * drive_knee_slope(p.u_knee, p.E * w + p.u_offset)


# the drive map on arrays (its parameters as arrays too: calibration's DriveMap, a batch of
# plant records' fields), flat and of one length (physics.params broadcasts them): loops over
# the same scalar functions
@jit_on_arrays
def drive_voltage_at(E, u_offset, u_knee, duty):
    """:func:`coil_voltage` of each drive ``(E, u_offset, u_knee)[k]`` at ``duty[k]`` (n,)."""
    out = np.empty(duty.shape[0])
    for k in range(duty.shape[0]):
        out[k] = drive_knee(u_knee[k], E[k] * duty[k] + u_offset[k])
    return out


@jit_on_arrays
def drive_duty_at(E, u_offset, u_knee, voltage):
    """:func:`duty_of` for each drive: the duty whose coil voltage is ``voltage[k]`` (``-inf``
    where a knee never gives it)."""
    out = np.empty(voltage.shape[0])
    for k in range(voltage.shape[0]):
        out[k] = (drive_knee_inverse(u_knee[k], voltage[k]) - u_offset[k]) / E[k]
    return out


@jit_on_arrays
def drive_voltage_slope_at(E, u_offset, u_knee, duty):
    """:func:`coil_voltage_slope` of each drive: ``du/dw`` [V per unit duty] at ``duty[k]``."""
    out = np.empty(duty.shape[0])
    for k in range(duty.shape[0]):
        out[k] = E[k] * drive_knee_slope(u_knee[k], E[k] * duty[k] + u_offset[k])
    return out


@jit(inline="always")  # in every right-hand side: no call per RK4 stage
def _at_stops(x, p):
    """``(at_face, at_end)``: whether the ball at ``x`` rests on the magnet face or on the end
    of travel's holder, moving into it or not at all: the contact rule of the module docstring
    (there the velocity into the stop is zero, and so is an acceleration into it), one copy for
    both models (:class:`PlantState` or :class:`FullState`)."""
    return x.z <= 0.0 and x.v <= 0.0, x.z >= p.z_max and x.v >= 0.0


@jit
def derivatives(x, u, p, force):
    """``dx/dt`` at state ``x`` (module docstring), the stops included."""
    v = x.v
    at_face, at_end = _at_stops(x, p)
    if at_face or at_end:
        v = 0.0  # held against the stop: no motion into it
    # the field where the ball is: an RK4 stage of a fast approach can land past a stop, and the
    # laws are not defined there (the offset-inverse law's L(z) has its pole at z = -x_inf)
    dlam_di, dlam_dz, f_mag = magnetics(p, min(max(x.z, 0.0), p.z_max), x.i)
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
    force is ``i^2`` times ``F(z, 1)`` for every law here); inf where ``F(z, 1)`` underflows
    to 0 (a decay length far below the gap: no current in the float range holds the ball, and
    the callers refuse the hold as out of the drive's reach)."""
    _, _, f1 = magnetics(p, z, 1.0)
    if not f1 < 0.0:
        return math.inf
    return math.sqrt(-p.m * p.g / f1)


# -- the model with effects and a second winding ------------------------------------------
# The equations of :mod:`.effects`' docstring: the magnetizing branch carries i_m = i + n i2
# and stores W'_m(z, i_m); the windings add their leakage, resistance and drive. With no
# effect and no winding 2 (n = 0, its placeholder row L_leak2 = 1, R2 = 0) every function
# here gives the three-state model's numbers: the env and the API run that model then.
@jit
def _lncosh_th(th):
    """``ln cosh x`` from ``th = tanh x`` (``-1/2 ln(1 - th^2)``; accurate for small ``x``, to
    1e-13 relative up to ``x = 5``, the saturation a hold or a full-duty current meets)."""
    return -0.5 * math.log1p(-th * th)


@jit
def _g_sat_th(x, th):
    """``x tanh x - ln cosh x`` from ``x`` and ``th = tanh x``; beyond ``|x| = 5`` (a current far
    above the saturation flux's: the API takes up to 1000 A) from ``e^(-2|x|)``: there ``th``
    rounds to 1 (from ``|x|`` of about 19) and ``ln(1 - th^2)`` to ``-inf``, which would make
    the force infinite, not the ``ln 2`` it tends to."""
    a = abs(x)
    if a <= 5.0:
        return x * th - _lncosh_th(th)
    e = math.exp(-2.0 * a)
    # x tanh x = a (1 - e) / (1 + e) and ln cosh x = a + ln(1 + e) - ln 2
    return math.log(2.0) - math.log1p(e) - 2.0 * a * e / (1.0 + e)


@jit
def _g_sat(x):
    """``x tanh x - ln cosh x``: the saturating force's shape (increasing, to ``ln 2``)."""
    return _g_sat_th(x, math.tanh(x))


@jit
def magnetizing(p, z, im):
    """The magnetizing branch at gap ``z`` carrying ``im``: ``(lambda_m, dlambda_m/di_m,
    dlambda_m/dz, F)`` [Wb, H, Wb/m, N] from its co-energy ``W'_m(z, i_m)``: ``1/2 L(z) i_m^2``,
    or with ``saturation`` ``(lambda_s^2 / L) ln cosh(L i_m / lambda_s)``, so that
    ``lambda_m = lambda_s tanh(L i_m / lambda_s)`` and
    ``F = (lambda_s^2 L' / L^2) (x tanh x - ln cosh x)``, ``x = L i_m / lambda_s``.
    Textbook (seed 001): ``L`` constant, ``F = -K i_m^2 / z``, no motional term."""
    if p.law == TEXTBOOK:
        return p.L_inf * im, p.L_inf, 0.0, -p.K * im * im / max(z, TEXTBOOK_MIN_GAP)
    L, dL, _ = inductance(p, z)
    if p.effects & SATURATION:
        ls = p.flux_sat
        x = L * im / ls
        th = math.tanh(x)
        sech2 = (1.0 - th) * (1.0 + th)
        return ls * th, L * sech2, dL * im * sech2, ls * ls * dL / (L * L) * _g_sat_th(x, th)
    return L * im, L, dL * im, 0.5 * dL * im * im


@jit
def magnetizing_partials(p, z, im):
    """``(d2lambda_m/di_m^2, d2lambda_m/di_m dz, d2lambda_m/dz2, dF/dz, dF/di_m)`` of
    :func:`magnetizing` (``dF/di_m = dlambda_m/dz`` by Maxwell's reciprocity where a co-energy
    exists; not for the textbook law)."""
    if p.law == TEXTBOOK:
        zz = max(z, TEXTBOOK_MIN_GAP)
        return 0.0, 0.0, 0.0, (p.K * im * im / (zz * zz) if z > TEXTBOOK_MIN_GAP else 0.0), -2.0 * p.K * im / zz
    L, dL, d2L = inductance(p, z)
    if p.effects & SATURATION:
        ls = p.flux_sat
        x = L * im / ls
        th = math.tanh(x)
        sech2 = (1.0 - th) * (1.0 + th)
        g = _g_sat_th(x, th)
        lam_ii = -2.0 * L * L / ls * sech2 * th
        lam_iz = dL * sech2 * (1.0 - 2.0 * x * th)
        lam_zz = im * sech2 * (d2L - 2.0 * dL * dL * im * th / ls)
        F_z = ls * ls * (d2L / (L * L) - 2.0 * dL * dL / (L * L * L)) * g + ls * dL * dL * x * sech2 * im / (L * L)
        return lam_ii, lam_iz, lam_zz, F_z, dL * im * sech2
    return 0.0, dL, d2L * im, 0.5 * d2L * im * im, dL * im


@jit
def field_energy(p, z, i, i2):
    """The energy stored in the magnetic field [J]: ``lambda . i - W'`` (for a linear core
    ``1/2 i^T L(z) i``)."""
    im = i + p.n2 * i2
    leak = 0.5 * p.L_leak1 * i * i + 0.5 * p.L_leak2 * i2 * i2
    if p.law != TEXTBOOK and p.effects & SATURATION:
        L, _, _ = inductance(p, z)
        x = L * im / p.flux_sat
        return leak + p.flux_sat * p.flux_sat / L * _g_sat(x)
    lam, _, _, _ = magnetizing(p, z, im)
    return leak + 0.5 * lam * im


@jit
def resistances(p, T):
    """The windings' resistances ``(R1, R2)`` [ohm] at temperature ``T`` (``thermal``: copper's
    ``R_20 (1 + alpha (T - 20 C))`` for the driven windings; the eddy loop's stays). With
    ``power_stage`` the coil of a one-coil plant keeps ``R - R_s``: seed 000's ``R`` lumps the
    supply's source resistance in, which the power stage carries as the supply's own (its sag)
    (:func:`winding_resistances`)."""
    R1, R2 = winding_resistances(p)
    if p.effects & THERMAL:
        k = 1.0 + ALPHA_COPPER * (T - T_REF)
        R1 = R1 * k
        if p.driven2:
            R2 = R2 * k
    return R1, R2


@jit
def winding_resistances(p):
    """The windings' resistances ``(R1, R2)`` [ohm] at 20 C: ``R`` and ``R2``, the coil's ``R``
    less the supply's ``R_s`` under ``power_stage`` on a one-coil plant (:func:`resistances`; a
    two-coil plant's supply carries both windings' currents, which no one lumped ``R`` stands
    for: its windings keep theirs)."""
    R1 = p.R - p.R_supply if (p.effects & POWER_STAGE and not p.driven2) else p.R
    return R1, p.R2


@jit
def duty_of(p, u):
    """The duty whose ideal coil voltage is ``u`` (the inverse of :func:`coil_voltage`):
    ``(x - u_offset) / E`` with ``x`` the affine volts of ``u`` (:func:`drive_knee_inverse`;
    ``x = u`` without a knee)."""
    return (drive_knee_inverse(p.u_knee, u) - p.u_offset) / p.E


@jit
def drive_voltages(p, u1, u2, i1, i2):
    """The voltages at the windings' terminals [V] for the drive commands ``u1, u2`` (the
    ideal drive's :func:`coil_voltage`). With ``power_stage``: the supply sags to
    ``E_eff = E - R_s i_s`` under its current ``i_s = w1 i1 + w2 i2`` (a PWM bridge draws the
    coil current while its switch conducts) and, for a unipolar bridge, the freewheeling
    diode conducts for the rest of the period: ``u = w E_eff + u_offset - (1 - w) V_d``,
    through the drive's knee (:func:`drive_knee`) where it has one.
    The eddy loop (winding 2, not driven) is shorted: 0 V."""
    if not p.driven2:
        u2 = 0.0
    if not (p.effects & POWER_STAGE):
        return u1, u2
    w1 = duty_of(p, u1)
    w2 = duty_of(p, u2) if p.driven2 else 0.0
    e_eff = p.E - p.R_supply * (w1 * i1 + w2 * i2)
    vd = 0.0 if p.bipolar else p.V_diode
    u1t = drive_knee(p.u_knee, w1 * e_eff + p.u_offset - (1.0 - w1) * vd)
    u2t = drive_knee(p.u_knee, w2 * e_eff + p.u_offset - (1.0 - w2) * vd) if p.driven2 else 0.0
    return u1t, u2t


@jit
def bridge_voltage(p, winding, w, u1, u2, i1, i2):
    """Winding ``winding``'s (0 or 1) terminal voltage with its bridge held at duty ``w`` and
    the other's at its command (the power stage's supply sag and diode with the currents
    ``i1, i2``): what an overcurrent limit falls back to, the bridge switched off (its lowest
    duty) or, under a reversed current, full forward."""
    held = coil_voltage(p, w)
    if winding == 0:
        return drive_voltages(p, held, u2, i1, i2)[0]
    return drive_voltages(p, u1, held, i1, i2)[1]


@jit
def one_way(p):
    """Whether the drive lets no current reverse: a unipolar drive, or the freewheeling diode
    of ``power_stage`` on a unipolar bridge."""
    return p.unipolar or (p.effects & POWER_STAGE and not p.bipolar)


@jit
def _voltage_range(p, winding, u1, u2, i1, i2, u_t):
    """``(lo, hi)``: the terminal voltages the drive can give winding ``winding`` (0 or 1,
    commanded ``u1, u2``, terminal voltage ``u_t``). Free, only ``u_t``. At the current limit
    (``power_stage``) the protection may lower it as far as its bridge switched off; a bipolar
    bridge's reversed current at its limit may raise it as far as full forward; at zero
    current a unipolar drive's diode lets it float up (``inf``: whatever holds the current at 0)."""
    i = i1 if winding == 0 else i2
    if p.effects & POWER_STAGE and i >= p.i_limit:
        return min(bridge_voltage(p, winding, -1.0 if p.bipolar else 0.0, u1, u2, i1, i2), u_t), u_t
    if p.effects & POWER_STAGE and p.bipolar and i <= -p.i_limit:
        return u_t, max(bridge_voltage(p, winding, 1.0, u1, u2, i1, i2), u_t)
    if one_way(p) and i <= 0.0:
        return u_t, math.inf
    return u_t, u_t


@jit
def _limited_currents(J11, J12, J22, c1, c2, lo1, hi1, lo2, hi2):
    """``(di1, di2, u1, u2)`` of the windings ``J di = u - c`` (``J`` symmetric positive
    definite) with each voltage ``u_k`` in ``[lo_k, hi_k]``, where a voltage inside its range
    holds its current (``di_k = 0``: the drive's limit or diode acting), one at ``lo_k`` lets
    it rise only, one at ``hi_k`` lets it fall only. The solution is unique (``J`` positive
    definite); of the nine ways each voltage can sit (low, inside, high), the one that meets
    every condition is found by trying them (a held current's derivative is then exactly 0,
    and the other's follows from its own equation alone). Rounding can leave none exact: the
    least violation is taken."""
    det = J11 * J22 - J12 * J12
    best = math.inf
    out = (0.0, 0.0, lo1, lo2)
    for s1 in range(3):  # 0: at lo, 1: inside (held), 2: at hi
        if (s1 == 2 and (hi1 == lo1 or hi1 == math.inf)) or (s1 == 1 and hi1 == lo1):
            continue
        for s2 in range(3):
            if (s2 == 2 and (hi2 == lo2 or hi2 == math.inf)) or (s2 == 1 and hi2 == lo2):
                continue
            u1 = hi1 if s1 == 2 else lo1
            u2 = hi2 if s2 == 2 else lo2
            if s1 == 1 and s2 == 1:
                di1, di2, u1, u2 = 0.0, 0.0, c1, c2
            elif s1 == 1:
                di1, di2 = 0.0, (u2 - c2) / J22
                u1 = c1 + J12 * di2
            elif s2 == 1:
                di1, di2 = (u1 - c1) / J11, 0.0
                u2 = c2 + J12 * di1
            else:
                di1 = (J22 * (u1 - c1) - J12 * (u2 - c2)) / det
                di2 = (J11 * (u2 - c2) - J12 * (u1 - c1)) / det
            miss = _range_miss(s1, lo1, hi1, u1, J11 * di1) + _range_miss(s2, lo2, hi2, u2, J22 * di2)
            if miss < best:
                best = miss
                out = (di1, di2, u1, u2)
                if miss == 0.0:
                    return out
    return out


@jit
def _range_miss(side, lo, hi, u, j_di):
    """How far one winding's trial of :func:`_limited_currents` misses its conditions [V]."""
    if lo == hi:  # a fixed voltage: the current moves either way
        return 0.0
    if side == 0:
        return max(-j_di, 0.0)
    if side == 2:
        return max(j_di, 0.0)
    return max(lo - u, 0.0) + max(u - hi, 0.0)


@jit
def electrical(p, x, v, u1, u2):
    """The windings' equations ``J di/dt = u_t - R i - (dlambda/dz) v`` with ``J`` the
    incremental inductance matrix: ``(di1, di2, u1t, u2t, F)``, the terminal voltages
    actually applied and the magnetic force. The drive's limits act here: the overcurrent
    limit (``power_stage``) lowers a winding's voltage to hold its current at ``i_limit``,
    and a unipolar drive (``unipolar``, or the freewheeling diode of ``power_stage``) lets
    the voltage float so that the current cannot reverse (:func:`_limited_currents`: both
    windings' limits at once, each held current's voltage the one that holds it with the
    other winding as it is). The supply's sag follows the commanded duties, also where a limit
    lowers a winding's voltage (the protection's own duty is not modelled)."""
    im = x.i + p.n2 * x.i2
    _, lam_i, lam_z, F = magnetizing(p, x.z, im)
    R1, R2 = resistances(p, x.T)
    u1t, u2t = drive_voltages(p, u1, u2, x.i, x.i2)
    J11 = p.L_leak1 + lam_i
    J12 = p.n2 * lam_i
    J22 = p.L_leak2 + p.n2 * p.n2 * lam_i
    c1 = R1 * x.i + lam_z * v
    c2 = R2 * x.i2 + p.n2 * lam_z * v
    if p.unipolar or p.effects & POWER_STAGE:
        lo1, hi1 = _voltage_range(p, 0, u1, u2, x.i, x.i2, u1t)
        lo2, hi2 = _voltage_range(p, 1, u1, u2, x.i, x.i2, u2t) if p.driven2 else (u2t, u2t)  # the eddy loop: shorted
        # a range that is more than one voltage: a limit or the diode may hold that current (else,
        # the usual case, each voltage is the drive's terminal voltage and the equations are solved as they stand)
        if lo1 != hi1 or lo2 != hi2:
            di1, di2, u1t, u2t = _limited_currents(J11, J12, J22, c1, c2, lo1, hi1, lo2, hi2)
            return di1, di2, u1t, u2t, F
    det = J11 * J22 - J12 * J12
    return (J22 * (u1t - c1) - J12 * (u2t - c2)) / det, (J11 * (u2t - c2) - J12 * (u1t - c1)) / det, u1t, u2t, F


@jit
def full_derivatives(x, u1, u2, p, force):
    """``dx/dt`` of the model with effects (a :class:`FullState`), the stops included;
    ``u1, u2`` the drive commands of windings 1 and 2 [V] (``u2`` unused without a second
    driven winding)."""
    v = x.v
    at_face, at_end = _at_stops(x, p)
    if at_face or at_end:
        v = 0.0
    if x.z < 0.0 or x.z > p.z_max:  # a stage past a stop: the field where the ball is (:func:`derivatives`)
        x = FullState(min(max(x.z, 0.0), p.z_max), x.v, x.i, x.i2, x.T)
    di1, di2, _, _, f_mag = electrical(p, x, v, u1, u2)
    resist = p.b * v
    if p.effects & DRAG:
        resist += p.drag_k * v * abs(v)  # -1/2 rho C_d A v |v|
    accel = p.g + (f_mag + force - resist) / p.m
    if (at_face and accel < 0.0) or (at_end and accel > 0.0):
        accel = 0.0
    dT = 0.0
    if p.effects & THERMAL:
        R1, R2 = resistances(p, x.T)
        heat = R1 * x.i * x.i + (R2 * x.i2 * x.i2 if p.driven2 else 0.0)
        dT = (heat - (x.T - p.T_amb) / p.R_th) / p.C_th
    return FullState(v, accel, di1, di2, dT)


@jit
def full_advance(x, dx, h):
    """``x + h dx`` for :class:`FullState`."""
    return FullState(x.z + h * dx.z, x.v + h * dx.v, x.i + h * dx.i, x.i2 + h * dx.i2, x.T + h * dx.T)


@jit
def full_rk4_slope(k1, k2, k3, k4):
    """RK4's weighted slope for :class:`FullState`."""
    return FullState(
        (k1.z + 2.0 * (k2.z + k3.z) + k4.z) / 6.0,
        (k1.v + 2.0 * (k2.v + k3.v) + k4.v) / 6.0,
        (k1.i + 2.0 * (k2.i + k3.i) + k4.i) / 6.0,
        (k1.i2 + 2.0 * (k2.i2 + k3.i2) + k4.i2) / 6.0,
        (k1.T + 2.0 * (k2.T + k3.T) + k4.T) / 6.0,
    )


@jit
def _with_flux_kept(p, x, winding, current):
    """``(i1, i2)`` of ``x`` with winding ``winding``'s (0 or 1) current set to ``current`` and
    the other winding's flux linkage kept, to first order in the change (its voltage is
    finite, so its flux cannot jump: its current moves by ``J12 / J_other`` times the change)."""
    _, lam_i, _, _ = magnetizing(p, x.z, x.i + p.n2 * x.i2)
    if winding == 0:
        return current, x.i2 + p.n2 * lam_i / (p.L_leak2 + p.n2 * p.n2 * lam_i) * (x.i - current)
    return x.i + p.n2 * lam_i / (p.L_leak1 + lam_i) * (x.i2 - current), current


@jit
def full_stop_at_travel_ends(x, p):
    """:func:`stop_at_travel_ends` for :class:`FullState` (the freewheeling diode of
    ``power_stage`` blocks a reversed current as a unipolar drive's does)."""
    if one_way(p):
        neg1, neg2 = x.i < 0.0, p.driven2 and x.i2 < 0.0
        if neg1 or neg2:
            # the diode blocks the reversed current, the other winding's flux linkage kept: a
            # clamp that took no energy from nowhere, to first order in the sub-step's overshoot
            if neg1 and neg2:
                i1, i2 = 0.0, 0.0
            elif neg1:
                i1, i2 = _with_flux_kept(p, x, 0, 0.0)
                if p.driven2:
                    i2 = max(i2, 0.0)
            else:
                i1, i2 = _with_flux_kept(p, x, 1, 0.0)
                i1 = max(i1, 0.0)
            x = FullState(x.z, x.v, i1, i2, x.T)
    if x.z < 0.0:
        return FullState(0.0, max(x.v, 0.0), x.i, x.i2, x.T)
    if x.z > p.z_max:
        return FullState(p.z_max, min(x.v, 0.0), x.i, x.i2, x.T)
    return x


@jit
def full_rk4_stages(x, u1, u2, p, force, h):
    """One classical RK4 sub-step of ``h`` from ``x`` for the model with effects: the states
    its second, third and fourth slopes are taken at, and the sub-step's end before the
    stops (:func:`energy_books_at` books the powers at the same stages)."""
    k1 = full_derivatives(x, u1, u2, p, force)
    x2 = full_advance(x, k1, 0.5 * h)
    k2 = full_derivatives(x2, u1, u2, p, force)
    x3 = full_advance(x, k2, 0.5 * h)
    k3 = full_derivatives(x3, u1, u2, p, force)
    x4 = full_advance(x, k3, h)
    k4 = full_derivatives(x4, u1, u2, p, force)
    return x2, x3, x4, full_advance(x, full_rk4_slope(k1, k2, k3, k4), h)


#: How often :func:`full_substep` splits a sub-step at the drive's current limit.
LIMIT_SPLITS = 4


@jit
def _limit_crossing(x, x2, end, p):
    """``(fraction, winding)``: the fraction of a sub-step from ``x`` (its first stage's state
    ``x2 = x + k1 h / 2``, and its end ``end``) at which a driven winding's current first
    reaches the drive's limit (``power_stage``), and that winding (0 or 1); ``(1.0, -1)`` if
    none ends past it. From the free slope at ``x`` (the later stages feel the limit, so the
    end's chord put the crossing late), else the chord."""
    theta, winding = 1.0, -1
    if p.effects & POWER_STAGE:
        t = _winding_crossing(abs(x.i), abs(x2.i), abs(end.i), p.i_limit)
        if t < theta:
            theta, winding = t, 0
        if p.driven2:
            t = _winding_crossing(abs(x.i2), abs(x2.i2), abs(end.i2), p.i_limit)
            if t < theta:
                theta, winding = t, 1
    return theta, winding


@jit
def _onto_limit(x, winding, p):
    """``x`` with winding ``winding``'s current put on the drive's limit (its sign kept) and the
    other winding's flux linkage kept (not through a blocking diode): where a sub-step split
    at the limit's crossing lands, off it by the crossing's linear estimate (second order)."""
    i1, i2 = _with_flux_kept(p, x, winding, math.copysign(p.i_limit, x.i if winding == 0 else x.i2))
    if one_way(p):
        if winding == 0 and p.driven2 and x.i2 >= 0.0:
            i2 = max(i2, 0.0)
        elif winding == 1 and x.i >= 0.0:
            i1 = max(i1, 0.0)
    return FullState(x.z, x.v, i1, i2, x.T)


@jit
def _winding_crossing(start, half, end, limit):
    """:func:`_limit_crossing` of one winding's current magnitudes (start, first stage, end)."""
    if not (start < limit < end):
        return 1.0
    rate = 2.0 * (half - start)  # per sub-step, at the start
    if rate > limit - start:
        return (limit - start) / rate
    return (limit - start) / (end - start)


@jit
def _back_onto_limit(x, end, u1, u2, p):
    """``end``, the end of a sub-step piece from ``x`` (the stops applied), with each driven
    winding's current that the piece carried from the drive's limit or below it past the limit
    (``power_stage``) put back on it (:func:`_onto_limit`, the other winding's flux kept; both
    windings on their limits where that pushes the other past its own), where the drive holds it
    there: at the limit, with the ball as it is at ``end``, no limited current rises
    (:func:`electrical`). :func:`full_substep` splits a piece where a current first crosses the
    limit from below; a current that starts on the limit, dips below it and rises past it within
    the piece is not split: a ball that hits the face with the current at the limit (its back-EMF
    vanishes at the stop) would end the piece past the limit. A current that was past the limit at the piece's start, or that the drive cannot hold at the
    limit (the other winding's coupling, stronger than its bridge switched off: docs/effects.md),
    is left where the piece put it."""
    if not (p.effects & POWER_STAGE):
        return end
    lim = p.i_limit
    over1 = abs(x.i) <= lim < abs(end.i)
    over2 = p.driven2 and abs(x.i2) <= lim < abs(end.i2)
    if not (over1 or over2):
        return end
    if over1 and over2:
        held = FullState(end.z, end.v, math.copysign(lim, end.i), math.copysign(lim, end.i2), end.T)
    else:
        held = _onto_limit(end, 0 if over1 else 1, p)
        if over1 and p.driven2 and abs(end.i2) <= lim < abs(held.i2):
            over2 = True
            held = FullState(end.z, end.v, held.i, math.copysign(lim, held.i2), end.T)
        elif over2 and abs(end.i) <= lim < abs(held.i):
            over1 = True
            held = FullState(end.z, end.v, math.copysign(lim, held.i), held.i2, end.T)
    at_face, at_end = _at_stops(held, p)
    v = 0.0 if at_face or at_end else held.v
    di1, di2, _, _, _ = electrical(p, held, v, u1, u2)
    if (over1 and math.copysign(1.0, held.i) * di1 > 0.0) or (over2 and math.copysign(1.0, held.i2) * di2 > 0.0):
        return end
    return held


@jit
def _ended_piece(x, x2, x3, x4, free, u1, u2, p, force, h, books):
    """The end of an RK4 step of ``h`` from ``x`` (its stages ``x2, x3, x4`` and its end
    ``free``, :func:`full_rk4_stages`), with the energy booked into ``books`` unless ``None``."""
    end = _back_onto_limit(x, full_stop_at_travel_ends(free, p), u1, u2, p)
    if books is not None:
        p1 = power_terms(x, u1, u2, p, force)
        p2 = power_terms(x2, u1, u2, p, force)
        p3 = power_terms(x3, u1, u2, p, force)
        p4 = power_terms(x4, u1, u2, p, force)
        for j in range(4):
            books[j] += h * (p1[j] + 2.0 * (p2[j] + p3[j]) + p4[j]) / 6.0
        if end != free:  # a stop (or the diode's clamp) took the difference of stored energy
            books[4] += _stored(p, free) - _stored(p, end)
    return end


@jit
def _piece(x, u1, u2, p, force, h, books):
    """:func:`_ended_piece` of the RK4 step of ``h`` from ``x``."""
    x2, x3, x4, free = full_rk4_stages(x, u1, u2, p, force, h)
    return _ended_piece(x, x2, x3, x4, free, u1, u2, p, force, h, books)


@jit
def full_substep(x, u1, u2, p, force, h, books):
    """One RK4 sub-step of ``h`` from ``x`` for the model with effects, ended by
    :func:`full_stop_at_travel_ends`; ``books`` (5,) gets the energy integrals of
    :func:`energy_books_at` added (``None``: none are kept). A sub-step that carries a current
    past the drive's limit is split: up to the crossing (from the free slope), the current put
    on the limit there (:func:`_onto_limit`), and on from it held (again for another winding's
    crossing, at most :data:`LIMIT_SPLITS` times): across the limit's kink RK4's stages would
    overshoot it by ``h di/dt`` and the drive then hold that (most on the two-coil plant's fast
    differential mode; docs/experiments.md has the measurements)."""
    rest = h
    x2, x3, x4, free = full_rk4_stages(x, u1, u2, p, force, rest)
    for _ in range(LIMIT_SPLITS):
        theta, winding = _limit_crossing(x, x2, free, p)
        if winding < 0:
            break
        reached = _piece(x, u1, u2, p, force, theta * rest, books)
        x = _onto_limit(reached, winding, p)
        if books is not None:  # the landing's change of stored energy, booked as the drive's clamp
            books[4] += _stored(p, reached) - _stored(p, x)
        rest *= 1.0 - theta
        x2, x3, x4, free = full_rk4_stages(x, u1, u2, p, force, rest)
    return _ended_piece(x, x2, x3, x4, free, u1, u2, p, force, rest, books)


@jit
def full_rk4_step(x, u1, u2, p, force, dt, substeps):
    """:func:`rk4_step` for the model with effects (:func:`full_substep`)."""
    h = dt / substeps
    for _ in range(substeps):
        x = full_substep(x, u1, u2, p, force, h, None)
    return x


@jit
def power_terms(x, u1, u2, p, force):
    """The power books at ``x`` [W]: ``(electrical input sum u_t i, ohmic loss sum R i^2,
    mechanical loss b v^2 + drag |v|^3, external work force v)``; along the motion
    ``d/dt(field energy + 1/2 m v^2 - m g z) = input - ohmic - mechanical + external``."""
    at_face, at_end = _at_stops(x, p)
    v = 0.0 if at_face or at_end else x.v
    _, _, u1t, u2t, _ = electrical(p, x, v, u1, u2)
    R1, R2 = resistances(p, x.T)
    mech = p.b * v * v
    if p.effects & DRAG:
        mech += p.drag_k * v * v * abs(v)
    return u1t * x.i + u2t * x.i2, R1 * x.i * x.i + R2 * x.i2 * x.i2, mech, force * v


@jit
def full_jacobian(x, u1, u2, p, A, B):
    """Write ``A = df/dx`` (5, 5) and ``B = df/du`` (5, 2) of :func:`full_derivatives`' free
    motion (no stop, no drive limit) at ``x``, analytically."""
    v = x.v
    n = p.n2
    im = x.i + n * x.i2
    _, lam_i, lam_z, _ = magnetizing(p, x.z, im)
    lam_ii, lam_iz, lam_zz, F_z, F_i = magnetizing_partials(p, x.z, im)
    R1, R2 = resistances(p, x.T)
    R1_20, R2_20 = winding_resistances(p)
    dR1 = R1_20 * ALPHA_COPPER if p.effects & THERMAL else 0.0
    dR2 = R2_20 * ALPHA_COPPER if (p.effects & THERMAL and p.driven2) else 0.0
    u1t, u2t = drive_voltages(p, u1, u2, x.i, x.i2)
    # drive: d(u_t)/d(i) and d(u_t)/d(u)
    du11 = du12 = du21 = du22 = 0.0  # d u_kt / d i_j
    b11, b12, b21, b22 = 1.0, 0.0, 0.0, (1.0 if p.driven2 else 0.0)  # d u_kt / d u_j
    if p.effects & POWER_STAGE:
        w1 = duty_of(p, u1)
        w2 = duty_of(p, u2) if p.driven2 else 0.0
        rs = p.R_supply
        vd = 0.0 if p.bipolar else p.V_diode
        e_eff = p.E - rs * (w1 * x.i + w2 * x.i2)
        # the knee's slope at the terminal volts (k) and at the ideal ones (dw/du = 1 / (E k_ideal))
        k1 = drive_knee_slope(p.u_knee, w1 * e_eff + p.u_offset - (1.0 - w1) * vd)
        k2 = drive_knee_slope(p.u_knee, w2 * e_eff + p.u_offset - (1.0 - w2) * vd) if p.driven2 else 1.0
        s1 = coil_voltage_slope(p, w1)
        s2 = coil_voltage_slope(p, w2) if p.driven2 else p.E
        du11, du12 = -w1 * w1 * rs * k1, -w1 * w2 * rs * k1
        du21, du22 = -w2 * w1 * rs * k2, -w2 * w2 * rs * k2
        b11 = k1 * (e_eff - w1 * rs * x.i + vd) / s1
        b12 = k1 * -w1 * rs * x.i2 / s2  # through w2: dw2/du2 = 1 / s2
        b21 = k2 * -w2 * rs * x.i / s1 if p.driven2 else 0.0  # through w1: dw1/du1 = 1 / s1
        b22 = k2 * (e_eff - w2 * rs * x.i2 + vd) / s2 if p.driven2 else 0.0
    J11 = p.L_leak1 + lam_i
    J12 = n * lam_i
    J22 = p.L_leak2 + n * n * lam_i
    det = J11 * J22 - J12 * J12
    r1 = u1t - R1 * x.i - lam_z * v
    r2 = u2t - R2 * x.i2 - n * lam_z * v
    f1 = (J22 * r1 - J12 * r2) / det
    f2 = (J11 * r2 - J12 * r1) / det
    # dJ/dq = c_q N with N = [[1, n], [n, n^2]]; d(J^-1 r)/dq = J^-1 (dr/dq - dJ/dq f)
    Nf1 = f1 + n * f2
    Nf2 = n * f1 + n * n * f2
    for q in range(5):
        A[0, q] = 0.0
        A[4, q] = 0.0
    A[0, 1] = 1.0
    # d r / d q (q = z, v, i1, i2, T) and the J-derivative coefficient c_q
    for q in range(5):
        if q == 0:
            dr1, dr2, c = -lam_zz * v, -n * lam_zz * v, lam_iz
        elif q == 1:
            dr1, dr2, c = -lam_z, -n * lam_z, 0.0
        elif q == 2:
            dr1, dr2, c = du11 - R1 - lam_iz * v, du21 - n * lam_iz * v, lam_ii
        elif q == 3:
            dr1, dr2, c = du12 - n * lam_iz * v, du22 - R2 - n * n * lam_iz * v, lam_ii * n
        else:
            dr1, dr2, c = -dR1 * x.i, -dR2 * x.i2, 0.0
        g1 = dr1 - c * Nf1
        g2 = dr2 - c * Nf2
        A[2, q] = (J22 * g1 - J12 * g2) / det
        A[3, q] = (J11 * g2 - J12 * g1) / det
    drag_dv = 2.0 * p.drag_k * abs(v) if p.effects & DRAG else 0.0
    A[1, 0] = F_z / p.m
    A[1, 1] = -(p.b + drag_dv) / p.m
    A[1, 2] = F_i / p.m
    A[1, 3] = n * F_i / p.m
    A[1, 4] = 0.0
    if p.effects & THERMAL:
        heat2 = 1.0 if p.driven2 else 0.0
        A[4, 2] = 2.0 * R1 * x.i / p.C_th
        A[4, 3] = heat2 * 2.0 * R2 * x.i2 / p.C_th
        A[4, 4] = (dR1 * x.i * x.i + heat2 * dR2 * x.i2 * x.i2 - 1.0 / p.R_th) / p.C_th
    for j in range(2):
        bj1 = b11 if j == 0 else b12
        bj2 = b21 if j == 0 else b22
        B[0, j] = 0.0
        B[1, j] = 0.0
        B[2, j] = (J22 * bj1 - J12 * bj2) / det
        B[3, j] = (J11 * bj2 - J12 * bj1) / det
        B[4, j] = 0.0


@jit
def holding_magnetizing_current(p, z):
    """The magnetizing current whose force holds the ball at rest at gap ``z`` (NaN where no
    current does: a saturated core's force is bounded by ``lambda_s^2 |L'| ln 2 / L^2``, and
    a force per ampere or an ``L'`` that underflows to 0 at a gap far beyond the law's decay
    length holds nothing)."""
    if not (p.effects & SATURATION) or p.law == TEXTBOOK:
        _, _, _, f1 = magnetizing(p, z, 1.0)
        if not f1 < 0.0:
            return math.nan
        return math.sqrt(-p.m * p.g / f1)
    L, dL, _ = inductance(p, z)
    if not dL < 0.0:
        return math.nan
    target = -p.m * p.g * L * L / (p.flux_sat * p.flux_sat * dL)
    if not target < math.log(2.0):
        return math.nan
    # G(x) = x tanh x - ln cosh x grows from 0 to ln 2 with G' = x sech^2 x: Newton from the
    # small-x root sqrt(2 G), kept inside the bracket [lo, hi] that bisection would narrow
    lo, hi = 0.0, 1.0
    while _g_sat(hi) < target:
        hi *= 2.0
    x = min(math.sqrt(2.0 * target), hi)
    for _ in range(60):
        g = _g_sat(x) - target
        if g < 0.0:
            lo = x
        else:
            hi = x
        th = math.tanh(x)
        slope = x * (1.0 - th) * (1.0 + th)
        step = g / slope if slope > 0.0 else math.inf
        x_new = x - step
        if not (lo < x_new < hi):
            x_new = 0.5 * (lo + hi)
        if abs(x_new - x) <= 1e-15 * max(x, 1e-300):
            x = x_new
            break
        x = x_new
    return x * p.flux_sat / L


@jit
def rest_currents(p, w1, w2, T):
    """The winding currents ``(i1, i2)`` at rest (no motion) under duties ``w1, w2``:
    ``R_k i_k = u_kt`` for the driven windings (the eddy loop carries none)."""
    R1, R2 = resistances(p, T)
    u1 = coil_voltage(p, w1)
    u2 = coil_voltage(p, w2)
    if not (p.effects & POWER_STAGE):
        return u1 / R1, (u2 / R2 if p.driven2 else 0.0)
    rs = p.R_supply
    vd = 0.0 if p.bipolar else p.V_diode
    c1 = w1 * p.E + p.u_offset - (1.0 - w1) * vd
    c2 = w2 * p.E + p.u_offset - (1.0 - w2) * vd
    if p.u_knee > 0.0:
        # R_k i_k = knee(c_k - R_s w_k i_s): the supply current i_s = sum w_k i_k they give
        # falls as i_s grows, so the fixed point i_s is the root of a decreasing function
        lo, hi = 0.0, max(abs(w1) * drive_knee(p.u_knee, c1) / R1 + (abs(w2) * drive_knee(p.u_knee, c2) / R2 if p.driven2 else 0.0), 1e-300)
        for _ in range(100):
            i_s = 0.5 * (lo + hi)
            j1 = drive_knee(p.u_knee, c1 - rs * w1 * i_s) / R1
            j2 = drive_knee(p.u_knee, c2 - rs * w2 * i_s) / R2 if p.driven2 else 0.0
            if w1 * j1 + w2 * j2 > i_s:
                lo = i_s
            else:
                hi = i_s
        i_s = 0.5 * (lo + hi)
        return drive_knee(p.u_knee, c1 - rs * w1 * i_s) / R1, (drive_knee(p.u_knee, c2 - rs * w2 * i_s) / R2 if p.driven2 else 0.0)
    if not p.driven2:
        return c1 / (R1 + rs * w1 * w1), 0.0
    a11, a12, a22 = R1 + rs * w1 * w1, rs * w1 * w2, R2 + rs * w2 * w2
    det = a11 * a22 - a12 * a12
    return (a22 * c1 - a12 * c2) / det, (a11 * c2 - a12 * c1) / det


@jit
def rest_state(p, z, T, duty2):
    """The state at rest at gap ``z`` and temperature ``T``: ``(i1, i2, w1, w2)``, the
    currents that hold the ball and the duties that drive them (a duty may exceed 1: the
    hold is then out of reach; NaN where no current holds it). Two-coil plants: both
    windings at one duty, or winding 2 at ``duty2`` when that is not NaN."""
    im = holding_magnetizing_current(p, z)
    if math.isnan(im):
        return math.nan, 0.0, math.nan, 0.0
    if not p.driven2:
        R1, _ = resistances(p, T)
        if not (p.effects & POWER_STAGE):
            return im, 0.0, duty_of(p, R1 * im), 0.0
        # R_s i w^2 - (E + V_d) w + (x - u_offset + V_d) = 0 with x the affine volts of R1 i
        # (R1 i itself without a knee), the smaller root
        vd = 0.0 if p.bipolar else p.V_diode
        a, b, c = p.R_supply * im, p.E + vd, drive_knee_inverse(p.u_knee, R1 * im) - p.u_offset + vd
        disc = b * b - 4.0 * a * c
        if disc < 0.0:
            return im, 0.0, math.inf, 0.0
        return im, 0.0, 2.0 * c / (b + math.sqrt(disc)), 0.0
    fixed = not math.isnan(duty2)
    # the bisection's bracket on the duty: beyond full duty too (to 20, far above any hold the
    # randomisation draws), so that a hold out of reach returns its duty > 1 for the callers to refuse
    lo, hi = (-1.0 if p.bipolar else 0.0), 20.0
    if p.effects & POWER_STAGE:
        # the supply's sag makes the currents fall again beyond full duty (R_s w^2 grows), so
        # the search stays in the drive's range: a hold that full duty cannot reach is out of it
        hi = 1.0
        i1, i2 = rest_currents(p, 1.0, duty2 if fixed else 1.0, T)
        if i1 + p.n2 * i2 < im:
            return i1, i2, math.inf, (duty2 if fixed else math.inf)
    for _ in range(80):
        w = 0.5 * (lo + hi)
        i1, i2 = rest_currents(p, w, duty2 if fixed else w, T)
        if i1 + p.n2 * i2 < im:
            lo = w
        else:
            hi = w
    w = 0.5 * (lo + hi)
    w2 = duty2 if fixed else w
    i1, i2 = rest_currents(p, w, w2, T)
    return i1, i2, w, w2


# -- loops over points (the physics API) ------------------------------------------------
@jit_on_arrays
def derivatives_at(plants, X, U, F):
    """:func:`derivatives` at each row of ``X`` (n, 3) with ``U``, ``F`` (n,), plants (n,)."""
    out = np.empty_like(X)
    for k in range(X.shape[0]):
        dx = derivatives(PlantState(X[k, 0], X[k, 1], X[k, 2]), U[k], plants[k], F[k])
        out[k, 0], out[k, 1], out[k, 2] = dx.z, dx.v, dx.i
    return out


@jit_on_arrays
def rk4_at(plants, X, U, F, dt, substeps):
    """:func:`rk4_step` from each row of ``X`` (n, 3); ``substeps`` (n,) integers."""
    out = np.empty_like(X)
    for k in range(X.shape[0]):
        x = rk4_step(PlantState(X[k, 0], X[k, 1], X[k, 2]), U[k], plants[k], F[k], dt, substeps[k])
        out[k, 0], out[k, 1], out[k, 2] = x.z, x.v, x.i
    return out


@jit_on_arrays
def jacobian_at(plants, X, U):
    """:func:`jacobian` at each row of ``X`` (n, 3): ``A`` (n, 3, 3) and ``B`` (n, 3)."""
    n = X.shape[0]
    A = np.empty((n, 3, 3))
    B = np.empty((n, 3))
    for k in range(n):
        jacobian(PlantState(X[k, 0], X[k, 1], X[k, 2]), U[k], plants[k], A[k], B[k])
    return A, B


@jit_on_arrays
def holding_current_at(plants, Z):
    """:func:`holding_current` for each member and gap (n,)."""
    out = np.empty_like(Z)
    for k in range(Z.shape[0]):
        out[k] = holding_current(plants[k], Z[k])
    return out


@jit_on_arrays
def holding_point_at(plants, Z):
    """For each member and gap (n,): the holding current (:func:`holding_current`) and the
    duty whose volts drive it, ``u = R i`` (:func:`duty_of`), as ``(n, 2)``."""
    out = np.empty((Z.shape[0], 2))
    for k in range(Z.shape[0]):
        i = holding_current(plants[k], Z[k])
        out[k, 0], out[k, 1] = i, duty_of(plants[k], plants[k].R * i)
    return out


@jit_on_arrays
def full_derivatives_at(plants, X, U, F):
    """:func:`full_derivatives` at each row of ``X`` (n, 5) with ``U`` (n, 2), ``F`` (n,)."""
    out = np.empty_like(X)
    for k in range(X.shape[0]):
        dx = full_derivatives(FullState(X[k, 0], X[k, 1], X[k, 2], X[k, 3], X[k, 4]), U[k, 0], U[k, 1], plants[k], F[k])
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4] = dx.z, dx.v, dx.i, dx.i2, dx.T
    return out


@jit_on_arrays
def full_rk4_at(plants, X, U, F, dt, substeps):
    """:func:`full_rk4_step` from each row of ``X`` (n, 5); ``substeps`` (n,) integers."""
    out = np.empty_like(X)
    for k in range(X.shape[0]):
        x = full_rk4_step(FullState(X[k, 0], X[k, 1], X[k, 2], X[k, 3], X[k, 4]), U[k, 0], U[k, 1], plants[k], F[k],
                          dt, substeps[k])
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4] = x.z, x.v, x.i, x.i2, x.T
    return out


@jit_on_arrays
def full_jacobian_at(plants, X, U):
    """:func:`full_jacobian` at each row of ``X`` (n, 5): ``A`` (n, 5, 5) and ``B`` (n, 5, 2)."""
    n = X.shape[0]
    A = np.empty((n, 5, 5))
    B = np.empty((n, 5, 2))
    for k in range(n):
        full_jacobian(FullState(X[k, 0], X[k, 1], X[k, 2], X[k, 3], X[k, 4]), U[k, 0], U[k, 1], plants[k], A[k], B[k])
    return A, B


@jit_on_arrays
def rest_state_at(plants, Z, T, duty2):
    """:func:`rest_state` for each member, gap, temperature and second duty (n,): an (n, 4)
    array of ``(i1, i2, w1, w2)``."""
    out = np.empty((Z.shape[0], 4))
    for k in range(Z.shape[0]):
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = rest_state(plants[k], Z[k], T[k], duty2[k])
    return out


@jit_on_arrays
def resistances_at(plants, T):
    """:func:`resistances` of each member at its temperature ``T`` (n,): an (n, 2) array of
    ``(R1, R2)``."""
    out = np.empty((plants.shape[0], 2))
    for k in range(plants.shape[0]):
        out[k, 0], out[k, 1] = resistances(plants[k], T[k])
    return out


@jit_on_arrays
def duties_at(plants, I1, I2, T):
    """The duties whose ideal voltages drive the currents ``I1``, ``I2`` through the windings
    at temperatures ``T`` (n,) (:func:`resistances`, :func:`duty_of`): an (n, 2) array."""
    out = np.empty((I1.shape[0], 2))
    for k in range(I1.shape[0]):
        R1, R2 = resistances(plants[k], T[k])
        out[k, 0], out[k, 1] = duty_of(plants[k], R1 * I1[k]), duty_of(plants[k], R2 * I2[k])
    return out


@jit_on_arrays
def energy_books_at(plant, x0, U, force, dt, substeps):
    """Simulate one plant from ``x0`` (5,) over ``U.shape[0]`` periods of ``dt`` with the
    commands ``U`` (n, 2) held per period, and book its energy with the same RK4 stages
    (:func:`full_substep`):
    returns the states ``(n + 1, 5)`` and the running integrals ``(n + 1, 5)`` of
    :func:`power_terms` (input, ohmic, mechanical loss, external work) [J] and, fifth, the
    stored energy the stops, the diode's clamp and the landing on the current limit take
    (:func:`full_substep`: the ball's kinetic energy in an inelastic impact) [J]."""
    n = U.shape[0]
    states = np.empty((n + 1, 5))
    books = np.zeros((n + 1, 5))
    x = FullState(x0[0], x0[1], x0[2], x0[3], x0[4])
    states[0, 0], states[0, 1], states[0, 2], states[0, 3], states[0, 4] = x
    h = dt / substeps
    acc = np.zeros(5)
    for k in range(n):
        u1, u2 = U[k, 0], U[k, 1]
        for _ in range(substeps):
            x = full_substep(x, u1, u2, plant, force, h, acc)
        states[k + 1, 0], states[k + 1, 1], states[k + 1, 2], states[k + 1, 3], states[k + 1, 4] = x
        for j in range(5):
            books[k + 1, j] = acc[j]
    return states, books


@jit
def _mechanical_energy(plant, z, v):
    """``1/2 m v^2 - m g z`` [J] (``z`` positive down)."""
    return 0.5 * plant.m * v * v - plant.m * plant.g * z


@jit
def _stored(plant, x):
    """Field energy plus :func:`_mechanical_energy` at ``x`` [J]."""
    return field_energy(plant, x.z, x.i, x.i2) + _mechanical_energy(plant, x.z, x.v)


@jit_on_arrays
def stored_energies_at(plant, X):
    """``(field energy, 1/2 m v^2 - m g z)`` [J] at each row of ``X`` (n, 5): (n, 2)."""
    out = np.empty((X.shape[0], 2))
    for k in range(X.shape[0]):
        out[k, 0] = field_energy(plant, X[k, 0], X[k, 2], X[k, 3])
        out[k, 1] = _mechanical_energy(plant, X[k, 0], X[k, 1])
    return out
