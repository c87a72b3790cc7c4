"""The energy books of a trajectory: what the supply delivers, where it goes, what is missing.

For the one-coil plant ``x = (z, v, i)`` with a linear magnetic circuit, the stored energies
are seed 000's (its eqs. 2-3): the field's ``W_f = 1/2 L(z) i^2`` and the ball's mechanical
``E_m = 1/2 m v^2 - m g z`` (``z`` positive downward). Along a trajectory, from its start to the
first contact with a stop (an inelastic contact loses kinetic energy that no term books)::

    electrical input   E_in = int sum_k u_k i_k dt
    ohmic loss         E_R  = int sum_k R_k i_k^2 dt
    friction loss      E_b  = int b v^2 dt
    magnetic work      W    = int F v dt = dE_m + E_b
    residual           E_in - E_R - dW_f - W   (= E_in - E_R - E_b - dW_f - dE_m)

``W`` is the work of the magnet's force ``F``; the ball's equation ``m dv/dt = m g + F - b v``
turns ``int F v dt`` into ``dE_m + E_b`` exactly, which needs no quadrature of ``F`` (steep
near the magnet face for the textbook law).

A model derived from one magnetic co-energy (seed 000's Euler-Lagrange model: force
``L'(z) i^2 / 2`` and back-EMF ``L'(z) v i``) has a zero residual: the back-EMF takes from
the supply exactly the work the force does. Seed 001's textbook model (constant ``L``, force
``-K i^2 / z``, no back-EMF) does not: its electrical equation ``L di/dt = u - R i`` balances
on its own (``E_in - E_R = dW_f``), so the residual is ``-W``, the force's work, which comes
from nowhere. (A consistent version would need ``L(z) = L_0 - 2 K ln(z / z_0)`` and the
back-EMF ``-(2 K / z) v i``.)

The coupled-coil plant without effects (``x = (z, v, i, i2)``, :mod:`.two_coil`) keeps the
same books with a sum over its windings and the field's ``W_f = 1/2 i^T L(z) i``, ``L(z)`` the
windings' inductance matrix (seed 000's last equation).

``L(z)`` is read from the public Jacobian: ``B = df/du`` has ``L(z)^-1`` in the currents' rows
(``di/dt = L^-1 (u - R i - ...)``; ``1 / L(z)`` for one coil). The integrals use Simpson's
rule on the response's samples.

:func:`effect_books` keeps the books of the model with effects (:mod:`.effects`: the eddy
loop, saturation, the drive's terminal voltages, drag, the winding's temperature) or of the
two-coil plant: the compiled model integrates the power terms with the same RK4 stages as
the state, so that what it books is what it simulates::

    d/dt(W_field + 1/2 m v^2 - m g z) = sum_k u_k i_k - sum_k R_k i_k^2 - b v^2 - c v^2 |v| + f v

with ``W_field = lambda . i - W'`` the energy stored in the field (``1/2 i^T L(z) i`` for a
linear core), ``u_k`` the voltages at the windings' terminals (after the power stage's sag,
diode and limit) and ``R_k`` at the winding's temperature.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import scipy.integrate

from ..checks import check_number, check_real_array
from . import model
from .analysis import jacobian
from .dynamics import _check_ranges, _full_points, check_substeps, plant_effects, temperature_band
from .params import PlantParams
from .responses import Response

__all__ = ["EnergyBalance", "energy_balance", "EffectBooks", "effect_books"]


class EnergyBalance(NamedTuple):
    """The energy books [J] of a trajectory from t = 0 to ``t_end`` (see the module docstring)."""

    t_end: float  #: end of the booked span [s]: the last sample before the first contact
    electrical_input: float  #: E_in
    ohmic_loss: float  #: E_R
    friction_loss: float  #: E_b
    field_energy_change: float  #: dW_f
    mechanical_energy_change: float  #: dE_m
    magnetic_work: float  #: W = dE_m + E_b
    residual: float  #: E_in - E_R - dW_f - W (0 for an energy-consistent model)

    @property
    def relative_residual(self) -> float:
        """``|residual|`` over the energy the supply delivers beyond the ohmic loss, ``|E_in - E_R|``."""
        net = abs(self.electrical_input - self.ohmic_loss)
        return abs(self.residual) / net if net > 0 else 0.0


def energy_balance(params: PlantParams, response: Response) -> EnergyBalance:
    """The energy books of ``response`` (a :func:`.responses.nonlinear_response` of one plant).

    Raises:
        ValueError: for a state other than the one-coil ``(z, v, i)`` or the two-coil
            ``(z, v, i, i2)`` (the books are written for the plants without effects), or fewer
            than three samples before the first contact.
    """
    if not (hasattr(response, "x") and hasattr(response, "t")):
        raise TypeError(f"response must be a Response of physics.nonlinear_response(...), got {response!r}")
    x, t = response.x, response.t
    windings = params.windings
    if x.shape[0] != 2 + windings:
        raise ValueError(
            f"energy_balance is written for the plants without effects, x = (z, v, i) or (z, v, i, i2) "
            f"for two coils; got {x.shape[0]} states for a plant with {windings} winding(s)"
        )
    volts = response.u if response.input == "voltage" else params.coil_voltage(response.u)
    volts = np.asarray(volts, dtype=float).reshape(windings, -1)
    z_max = float(params.z_max)
    at_stop = np.flatnonzero((x[0] <= 0.0) | (x[0] >= z_max))
    end = int(at_stop[0]) if at_stop.size else t.size
    if end < 3:
        raise ValueError(f"energy_balance needs at least 3 samples before the first contact, got {end}")
    x, t, volts = x[:, :end], t[:end], volts[:, :end]
    z, v, currents = x[0], x[1], x[2:]
    m, g, b = (float(params.m), float(params.g), float(params.b))
    R = np.array([float(params.R)] + ([float(params.second_winding.R)] if windings == 2 else []))  # noqa: N806
    _, B = jacobian(params, x, volts[0] if windings == 1 else volts)  # noqa: N806
    inductance = np.linalg.inv(np.moveaxis(B[2:, :, :], -1, 0))  # (T, k, k): L(z) per sample
    field = 0.5 * np.einsum("it,tij,jt->t", currents, inductance, currents)
    mech = 0.5 * m * v * v - m * g * z

    def integral(power: np.ndarray) -> float:
        return float(scipy.integrate.simpson(power, x=t))

    e_in, e_r = integral(np.sum(volts * currents, axis=0)), integral(R @ (currents * currents))
    e_b = integral(b * v * v)
    d_field, d_mech = float(field[-1] - field[0]), float(mech[-1] - mech[0])
    work = d_mech + e_b
    return EnergyBalance(
        t_end=float(t[-1]),
        electrical_input=e_in,
        ohmic_loss=e_r,
        friction_loss=e_b,
        field_energy_change=d_field,
        mechanical_energy_change=d_mech,
        magnetic_work=work,
        residual=e_in - e_r - d_field - work,
    )


class EffectBooks(NamedTuple):
    """Energy books along a simulation of the model with effects (:func:`effect_books`),
    running sums from t = 0 at every control period [J] (arrays of shape ``(n + 1,)``)."""

    t: np.ndarray  #: times [s]
    x: np.ndarray  #: states (components of ``state_names``, then time)
    electrical_input: np.ndarray  #: int sum u_k i_k dt (terminal voltages)
    ohmic_loss: np.ndarray  #: int sum R_k i_k^2 dt
    mechanical_loss: np.ndarray  #: int (b v^2 + drag |v|^3) dt
    external_work: np.ndarray  #: int f v dt
    field_energy_change: np.ndarray  #: W_field(t) - W_field(0)
    mechanical_energy_change: np.ndarray  #: E_m(t) - E_m(0), E_m = 1/2 m v^2 - m g z
    #: the stored energy the inelastic stops take (the ball's kinetic energy at an impact) and
    #: the diode's clamp of a reversing current (the sub-step that crosses zero: O(h), the other
    #: winding's flux linkage kept, so that it takes energy and creates none, to first order)
    #: and the landing of a current on the drive's limit (a sub-step split at its crossing)
    stop_loss: np.ndarray
    residual: np.ndarray  #: input - losses + external work - the two changes (0 if consistent)

    @property
    def relative_residual(self) -> float:
        """``max |residual|`` over ``max |electrical input - ohmic loss|``."""
        net = float(np.max(np.abs(self.electrical_input - self.ohmic_loss)))
        return float(np.max(np.abs(self.residual))) / net if net > 0 else 0.0


def effect_books(params: PlantParams, x0: Any, u: Any, dt: float, *, effects: Any = None,
                 force: float = 0.0, substeps: int | None = None) -> EffectBooks:
    """Simulate one plant from ``x0`` under the voltages ``u`` (one per control period of
    ``dt``: shape ``(n,)``, or ``(n, 2)`` for two coils) and keep its energy books.

    Args:
        params: a scalar plant.
        x0: the start state (components of :func:`~.dynamics.state_names`).
        u: the drive's voltage commands per period [V].
        dt: control period [s], > 0.
        effects: plant effects (:mod:`.dynamics`).
        force: a constant external force on the ball [N], positive down.
        substeps: RK4 steps per period (``None``: the fewest for the plant's fastest mode).
    """
    params, names = plant_effects(params, effects)
    dt = check_number("dt", dt, 0.0, lo_open=True)
    force = check_number("force", force)
    U = check_real_array("voltages u", u)
    U = U.reshape(-1, 1) if U.ndim == 1 else U
    if U.ndim != 2 or U.shape[0] < 1 or U.shape[1] != params.windings:
        raise ValueError(f"voltages u must have shape (n,) or (n, {params.windings}), one row per control period, "
                         f"got shape {np.shape(u)}")
    plants, X, _, _, _, index = _full_points(params, x0, U[0].reshape(-1) if U.shape[1] > 1 else U[0, 0], force, names)
    _check_ranges(np.repeat(plants[:1], U.shape[0]), np.full(U.shape[0], X[0, 0]), U)  # every period's voltage
    U2 = np.zeros((U.shape[0], 2))
    U2[:, : U.shape[1]] = U
    # chosen (or checked) at the top of the start temperature's band, as rk4_step checks them, so
    # that the books follow the trajectory rk4_step gives (an env's substeps pass at every state it reaches)
    steps = check_substeps(params, dt, substeps, names, temperature_band(X[0, 4]) if "thermal" in names else None)
    states, acc = model.energy_books_at(plants[0], X[0], U2, float(force), float(dt), steps)
    stored = model.stored_energies_at(plants[0], states)
    d_field, d_mech = stored[:, 0] - stored[0, 0], stored[:, 1] - stored[0, 1]
    residual = acc[:, 0] - acc[:, 1] - acc[:, 2] + acc[:, 3] - acc[:, 4] - d_field - d_mech
    return EffectBooks(
        t=np.arange(states.shape[0]) * dt, x=states[:, index].T.copy(), electrical_input=acc[:, 0], ohmic_loss=acc[:, 1],
        mechanical_loss=acc[:, 2], external_work=acc[:, 3], field_energy_change=d_field,
        mechanical_energy_change=d_mech, stop_loss=acc[:, 4], residual=residual,
    )
