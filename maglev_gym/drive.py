"""PWM drive: duty command -> held coil voltage.

The action is the duty cycle ``w``; out-of-range values are clipped to ``[0, 1]`` (as
Pendulum clips its torque). With ``pwm_bits = b`` the duty is rounded to one of ``2^b``
levels ``k / (2^b - 1)``; with ``delay_steps = 1`` the command takes effect one control
period later (the previous command is applied now: a one-sample computation/actuation delay,
held in the member's ``w_pending``, by :func:`maglev_gym.envs.step.member_step`). The coil
sees ``u = E w`` held over the control period (the averaged PWM model of seed 000, eq. 1; at
kHz PWM rates the ripple is a few hundredths of an ampere, plant-data.md), a calibrated rig's
map ``E w + u_offset`` through its knee (:func:`maglev_gym.physics.model.coil_voltage`). A bipolar drive (``DriveConfig.bipolar``, Hafner's +-60 V rig)
takes ``w`` in ``[-1, 1]`` (an H-bridge in locked anti-phase at PWM duty ``(w + 1) / 2``).

:func:`command` is the env step's compiled drive stage; :class:`PWMDrive` holds the resolved
settings an env exposes as ``env.drive``.
"""

from __future__ import annotations

import math

from ._jit import jit
from .checks import check_bool, check_int

__all__ = ["PWMDrive", "command"]


@jit
def command(action, task):
    """The duty ``w`` in ``[0, 1]`` the drive makes of a (finite) action: clipped, then rounded
    to the PWM's levels (``task.pwm_levels = 2^bits - 1``; 0: continuous). A bipolar drive
    (``task.w_min = -1``) takes ``w`` in ``[-1, 1]``, its PWM duty ``(w + 1) / 2`` rounded."""
    if task.w_min == 0.0:
        w = min(max(action, 0.0), 1.0)
        if task.pwm_levels > 0.0:
            w = math.floor(w * task.pwm_levels + 0.5) / task.pwm_levels
        return w
    d = 0.5 * (min(max(action, -1.0), 1.0) + 1.0)
    if task.pwm_levels > 0.0:
        d = math.floor(d * task.pwm_levels + 0.5) / task.pwm_levels
    return 2.0 * d - 1.0


class PWMDrive:
    """The drive's resolved settings: ``pwm_bits`` (``None``: continuous) and ``delay_steps``
    (0 or 1); ``ideal=True`` is continuous and undelayed; ``bipolar`` takes duties in
    ``[-1, 1]`` (an H-bridge), else ``[0, 1]``."""

    def __init__(self, pwm_bits: int | None = 10, delay_steps: int = 0, ideal: bool = False, bipolar: bool = False) -> None:
        self.ideal = check_bool("drive.ideal", ideal)
        self.bipolar = check_bool("drive.bipolar", bipolar)
        pwm_bits = None if pwm_bits is None else check_int("drive.pwm_bits", pwm_bits, 1, 24)
        delay_steps = check_int("drive.delay_steps", delay_steps, 0, 1)
        #: the lowest duty: -1 for a bipolar drive, else 0
        self.w_min = -1.0 if bipolar else 0.0
        self.pwm_bits = None if ideal else pwm_bits
        self.delay_steps = 0 if ideal else int(delay_steps)
        #: ``2^pwm_bits - 1``, the highest PWM level (0: continuous)
        self.levels = 0.0 if self.pwm_bits is None else float(2**self.pwm_bits - 1)
