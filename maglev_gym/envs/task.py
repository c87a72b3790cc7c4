"""The task around the plant, compiled: disturbances, reference profile, reward, episode end,
integral and observation, each for one member (see :mod:`.step` for the order they run in).

``s`` is a member's :data:`~.records.MEMBER_DTYPE` record, ``task`` the env's
:data:`~.records.TASK_DTYPE` record.
"""

from __future__ import annotations

import math

from .._jit import jit
from ..sensors import curve
from .records import DISTURBANCE_CODES

__all__ = ["disturbance", "next_reference", "reward", "terminated", "integrate", "encode_duty", "observe",
           "OBSERVATION_FORMAT"]

FORCE = DISTURBANCE_CODES["force"]
MASS = DISTURBANCE_CODES["mass"]
#: a period's share of a disturbance window within this much of all or none of it counts as
#: all or none (a mass change starts this much early), so that a time given as a multiple of
#: the control period falls on the period it names despite rounding: ``_TIME_EPS`` [s], or
#: ``_TIME_RTOL`` of the time where that is more. The period's start ``t dt`` carries a rounding
#: error relative to the time (``0.0006 * 27307000`` is ``16384.199999999997``, not
#: ``16384.2``): past 2^13 s (2.3 h) one unit in the last place exceeds ``_TIME_EPS``, and a
#: window at 16384.2 s opened a period late; 1e-13 of the time is hundreds of units and, at the
#: longest episode's day, 9 ns, far below any control period.
_TIME_EPS = 1e-12
_TIME_RTOL = 1e-13


@jit
def disturbance(t, dt, disturbances):
    """``(external force [N], mass factor)`` over the control period ``[t, t + dt)`` of
    episode time [s] from the table's rows ``(kind, value, t_start, t_end)``: each force pulse
    adds its mean over the period (``value`` times the share of the period inside ``[t_start,
    t_end)``: the force is held over the period, so a pulse shorter than the period or off its
    boundaries keeps its impulse ``value (t_end - t_start)`` instead of acting over whole
    periods or, between two period starts, not at all); mass factors multiply from the first
    period starting at or after ``t_start``."""
    force = 0.0
    mass_factor = 1.0
    eps = max(_TIME_EPS, _TIME_RTOL * t)
    for j in range(disturbances.shape[0]):
        kind, value, t_start, t_end = disturbances[j, 0], disturbances[j, 1], disturbances[j, 2], disturbances[j, 3]
        if kind == FORCE:
            inside = min(t + dt, t_end) - max(t, t_start)
            if inside >= dt - eps:  # the whole period (exactly value: a window on period boundaries)
                force += value
            elif inside > eps:
                force += value * inside / dt
        elif kind == MASS and t >= t_start - eps:
            mass_factor *= value
    return force, mass_factor


@jit
def next_reference(s, refs, task):
    """Move to the next reference segment when the episode step ``s.t`` starts one."""
    segment = s.t // task.segment_steps
    if s.t % task.segment_steps == 0 and segment < task.segments:
        s.reference = refs[segment]
        s.reference_voltage = curve(s.reference, task)


@jit
def reward(error, duty_change, task):
    """``1 - we min((e/es)^2, 1) - wf (1 - exp(-(e/fs)^2)) - wc |dw|`` in ``[0, 1]`` for the gap
    error ``e`` [m] and the duty change ``dw`` per the duty's range, ``|dw| <= 1`` (weights and
    scales in the task record)."""
    coarse = min((error / task.error_scale) ** 2, 1.0)
    fine = 1.0 - math.exp(-((error / task.fine_scale) ** 2))
    r = 1.0 - task.error_weight * coarse - task.fine_weight * fine - task.chatter_weight * abs(duty_change)
    return max(r, 0.0)  # weights summing to <= 1 keep r >= 0; only rounding can go below


@jit
def terminated(z, task):
    """The ball touches the magnet (``z <= 0``) or reached the end of travel (``z >= z_max``)."""
    return z <= 0.0 or z >= task.z_max


@jit
def integrate(integral, V, task, V_ref):
    """The clipped integral of the sensor-space error, held while the error is outside the
    band (integral separation, an anti-windup: a large reference step does not wind it up)."""
    error = V - V_ref
    if abs(error) >= task.integral_band:
        error = 0.0
    return min(max(integral + task.integral_k * error, -1.0), 1.0)


@jit
def encode_duty(w, task):
    """A duty as the observation holds it: ``2 w - 1`` in ``[-1, 1]`` (a bipolar duty is in
    ``[-1, 1]`` already: itself)."""
    return 2.0 * w - 1.0 if task.w_min == 0.0 else w


#: The observation's format, raised with every change to what an observation holds or means (a
#: slot added or moved, a scale, a default that sets one such as ``current_range``): a run
#: records it (train.py's ``args.yml``) and a model of another format is refused where it is
#: loaded (``agents.loading.load_model``, ``train.py -i``), instead of playing another task
#: with nothing said. An observation's shape alone misses a changed scale.
OBSERVATION_FORMAT = 1


@jit
def observe(s, task, V, i_meas, w, out, i2_meas, w2, two):
    """Write the observation into ``out`` (one row): ``obs_mode="sensor"`` what the rig's
    controller sees (readings, reference, previous command, integral, sensor-space error),
    ``obs_mode="state"`` the true gap, velocity and current (see ``MagLevEnv``). With ``two``
    (the two-coil plant, ``MagLevTwoCoilEnv``) winding 2's current follows the first current
    and its command ``w2`` the first command."""
    shift = 1 if two else 0  # the slots after winding 2's current shift by one, after its command by two
    ref_obs = 2.0 * s.reference / task.z_max - 1.0
    if task.state_obs:
        out[0] = 2.0 * s.z / task.z_max - 1.0
        out[1] = min(max(s.v / task.v_scale, -1.0), 1.0)
        out[2] = min(max(s.i / task.i_range, -1.0), 1.0)
        if two:
            out[3] = min(max(s.i2 / task.i2_range, -1.0), 1.0)
        out[3 + shift] = ref_obs
        return
    out[0] = V / task.v_range
    out[1] = s.V_prev / task.v_range
    out[2] = i_meas / task.i_range
    if two:
        out[3] = i2_meas / task.i2_range
    out[3 + shift] = ref_obs
    out[4 + shift] = min(max(s.reference_voltage / task.v_range, -1.0), 1.0)  # the curve can leave a narrow ADC range
    out[5 + shift] = encode_duty(w, task)
    if two:
        out[7] = encode_duty(w2, task)
    out[6 + 2 * shift] = s.integral
    out[7 + 2 * shift] = min(max((s.reference_voltage - V) * task.error_k, -1.0), 1.0)
