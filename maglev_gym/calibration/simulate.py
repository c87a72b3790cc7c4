"""The calibration's compiled loops: the coil current over a log, and the law at points.

:func:`current_response` is the electrical fit's simulation. The current ODE of the plant,
``di/dt = (u - R i - dlambda/dz v) / (dlambda/di)`` (:mod:`maglev_gym.physics.model`), is
driven by the logged command, as the rig's drive turns it into coil volts
(:func:`~maglev_gym.physics.model.coil_voltage` on the duty ``w``: ``u = E w + u_offset``,
through the drive's knee where ``u_knee > 0``),
with the logged gap and its velocity imposed: the ball's motion is data here, not
simulated. Each sample interval takes ``substeps`` classical RK4 steps with the command held
(a zero-order hold, as the rig's controller applies it), the gap and the velocity
interpolated linearly between their samples at the RK4 stages. The rate of the current is
the ``i`` component of the model's own :func:`~maglev_gym.physics.model.derivatives`, so the
stops (no motional EMF with the ball held at the face) act exactly as in the env. The
current is never re-set from the log: one initial value, then a free run over the whole
recording.

The unipolar drive (a freewheeling diode: the current cannot reverse) is the model's rule
``i >= 0``, applied here at the end of each RK4 sub-step (``i = max(i, 0)``, the stages
evaluated on the plant without the clamp) rather than inside the stages as the model's
derivative does. Both give the same current to within one sub-step's error; this placement
keeps the simulated current a continuous function of the parameters, whereas a clamp in
the stages makes it jump whenever a stage crosses zero, which would break the fit's
finite-difference Jacobian.

:func:`law_at` evaluates the plant's law (:func:`~maglev_gym.physics.model.magnetics`) at
gaps: ``L = dlambda/di`` and the force per ampere squared ``F(z, 1)``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit
from ..physics import PlantParams, dynamics
from ..physics.model import PlantState, coil_voltage, derivatives, holding_current_at, magnetics

__all__ = ["current_response", "law_at", "held_current_of", "simulate_current", "current_substeps", "law_values", "held_current"]


@jit
def current_rate(p, z, v, i, u):
    """``di/dt`` [A/s] of the plant ``p`` at gap ``z``, velocity ``v``, current ``i`` and coil
    voltage ``u`` (the model's derivative, stops and clamp included)."""
    return derivatives(PlantState(z, v, i), u, p, 0.0).i


@jit
def current_response(p, t, z, v, duty, delay, i0, substeps, unipolar, out):
    """Free-run current ``out[k]`` [A] at the samples ``t`` (module docstring).

    ``p``: the plant record, its own clamp off (``p.unipolar`` False); ``unipolar``: clamp
    the current at zero after each sub-step. ``z``, ``v``: the logged gap [m] and its
    velocity [m/s]; ``duty``: the logged command as a duty; the command of sample
    ``k - delay`` acts over the interval ``[t_k, t_k+1)`` (the first samples repeat the first
    command). ``i0``: the current at ``t[0]``.
    """
    n = t.shape[0]
    i = i0
    out[0] = i
    for k in range(n - 1):
        u = coil_voltage(p, duty[max(k - delay, 0)])
        h = (t[k + 1] - t[k]) / substeps
        dz = z[k + 1] - z[k]
        dv = v[k + 1] - v[k]
        for s in range(substeps):
            f0 = s / substeps
            f1 = (s + 0.5) / substeps
            f2 = (s + 1.0) / substeps
            za, va = z[k] + f0 * dz, v[k] + f0 * dv
            zb, vb = z[k] + f1 * dz, v[k] + f1 * dv
            zc, vc = z[k] + f2 * dz, v[k] + f2 * dv
            k1 = current_rate(p, za, va, i, u)
            k2 = current_rate(p, zb, vb, i + 0.5 * h * k1, u)
            k3 = current_rate(p, zb, vb, i + 0.5 * h * k2, u)
            k4 = current_rate(p, zc, vc, i + h * k3, u)
            i = i + h * (k1 + 2.0 * (k2 + k3) + k4) / 6.0
            if unipolar and i < 0.0:
                i = 0.0
        out[k + 1] = i


@jit
def law_at(p, Z, L, F1):
    """``L[k] = dlambda/di`` [H] and ``F1[k] = F(Z[k], 1)`` [N/A^2] of the plant's law."""
    for k in range(Z.shape[0]):
        dlam_di, _, f = magnetics(p, Z[k], 1.0)
        L[k] = dlam_di
        F1[k] = f


@jit
def _fastest_current_rate(p, z_max, v_max):
    """An upper bound of ``|d(di/dt)/di|`` [1/s] over the travel at speeds up to ``v_max``:
    ``(R + max|dlambda/dz per A| v_max) / min dlambda/di`` (the laws' ``L`` falls with the gap,
    ``|L'|`` is largest at the face)."""
    L_min, _, _ = magnetics(p, z_max, 1.0)
    _, dlam_dz, _ = magnetics(p, 0.0, 1.0)
    return (p.R + abs(dlam_dz) * v_max) / L_min


def current_substeps(record: np.ndarray, z_max: float, v_max: float, dt: float) -> int:
    """RK4 sub-steps per sample interval ``dt`` that keep ``|lambda h| <= MAX_RATE_STEP`` for
    the current's fastest rate (:data:`maglev_gym.physics.dynamics.MAX_RATE_STEP`)."""
    rate = float(_fastest_current_rate(record, float(z_max), float(v_max)))
    return max(1, int(math.ceil(rate * dt / dynamics.MAX_RATE_STEP - 1e-9)))


def simulate_current(
    params: PlantParams,
    t: np.ndarray,
    gap: np.ndarray,
    velocity: np.ndarray,
    duty: np.ndarray,
    *,
    delay: int = 0,
    i0: float,
    substeps: int | None = None,
) -> np.ndarray:
    """The free-run current [A] of the scalar plant ``params`` over one log's samples (see
    :func:`current_response`); ``substeps`` ``None`` picks them with :func:`current_substeps`."""
    rec = params.records()
    rec["unipolar"] = False
    t, gap, velocity, duty = (np.ascontiguousarray(a, dtype=float) for a in (t, gap, velocity, duty))
    if substeps is None:
        substeps = current_substeps(rec[0], float(params.z_max), float(np.max(np.abs(velocity))), float(np.max(np.diff(t))))
    out = np.empty_like(t)
    current_response(rec[0], t, gap, velocity, duty, int(delay), float(i0), int(substeps), bool(params.unipolar), out)
    return out


def law_values(params: PlantParams, gaps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(L(z), F(z, 1))`` [H, N/A^2] of the scalar plant's law at ``gaps`` [m]."""
    z = np.ascontiguousarray(gaps, dtype=float)
    L, F1 = np.empty_like(z), np.empty_like(z)
    law_at(params.records()[0], z, L, F1)
    return L, F1


def held_current(params: PlantParams, gaps: np.ndarray) -> np.ndarray:
    """The holding current [A] of the scalar plant ``params`` at ``gaps`` [m]
    (:func:`~maglev_gym.physics.model.holding_current` at each)."""
    return held_current_of(params.records(), gaps)


def held_current_of(record: np.ndarray, gaps: np.ndarray) -> np.ndarray:
    """:func:`held_current` of a one-plant record array (the fits' residuals build one)."""
    z = np.ascontiguousarray(gaps, dtype=float)
    return holding_current_at(np.repeat(record, z.shape[0]), z)
