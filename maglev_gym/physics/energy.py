"""The energy books of a trajectory: what the supply delivers, where it goes, what is missing.

For the one-coil plant ``x = (z, v, i)`` with a linear magnetic circuit, the stored energies
are seed 000's (its eqs. 2-3): the field's ``W_f = 1/2 L(z) i^2`` and the ball's mechanical
``E_m = 1/2 m v^2 - m g z`` (``z`` positive downward). Along a trajectory, from its start to the
first contact with a stop (an inelastic contact loses kinetic energy that no term books)::

    electrical input   E_in = int u i dt
    ohmic loss         E_R  = int R i^2 dt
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

``L(z)`` is read from the public Jacobian: ``B = df/du`` has ``1 / L(z)`` in the current's
row (``di/dt = (u - R i - ...) / L``). The integrals use Simpson's rule on the response's
samples.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.integrate

from .analysis import jacobian
from .params import PlantParams
from .responses import Response

__all__ = ["EnergyBalance", "energy_balance"]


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
        ValueError: for a state other than the one-coil ``(z, v, i)`` (the books are written for
            it), or fewer than three samples before the first contact.
    """
    x, t = response.x, response.t
    if x.shape[0] != 3:
        raise ValueError(
            f"energy_balance is written for the one-coil plant x = (z, v, i); got {x.shape[0]} states"
        )
    volts = response.u[0] if response.input == "voltage" else params.coil_voltage(response.u[0])
    z_max = float(params.z_max)
    at_stop = np.flatnonzero((x[0] <= 0.0) | (x[0] >= z_max))
    end = int(at_stop[0]) if at_stop.size else t.size
    if end < 3:
        raise ValueError(f"energy_balance needs at least 3 samples before the first contact, got {end}")
    x, t, volts = x[:, :end], t[:end], volts[:end]
    z, v, i = x
    m, g, R, b = (float(params.m), float(params.g), float(params.R), float(params.b))  # noqa: N806
    _, B = jacobian(params, x, volts)  # noqa: N806
    inductance = 1.0 / B[2, 0]
    field = 0.5 * inductance * i * i
    mech = 0.5 * m * v * v - m * g * z

    def integral(power: np.ndarray) -> float:
        return float(scipy.integrate.simpson(power, x=t))

    e_in, e_r, e_b = integral(volts * i), integral(R * i * i), integral(b * v * v)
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
