"""PWM drive: duty command -> held coil voltage, shared by the single and the batched env.

The action is the duty cycle ``w``; out-of-range values are clipped to ``[0, 1]`` (as
Pendulum clips its torque). With ``pwm_bits = b`` the duty is rounded to one of ``2^b``
levels ``k / (2^b - 1)``; with ``delay_steps = 1`` the command takes effect one control
period later (the previous command is applied now: a one-sample computation/actuation delay).
The coil sees ``u = E w`` held over the control period (the averaged PWM model of seed 000,
eq. 1; at kHz PWM rates the ripple is a few hundredths of an ampere, plant-data.md).
"""

from __future__ import annotations

from typing import Any

from .sensors import ClosureCache

__all__ = ["PWMDrive"]


class PWMDrive(ClosureCache):
    """Duty quantisation and clipping (``ops`` is :data:`maglev_gym.sensors.SCALAR` or ``ARRAY``)."""

    def __init__(self, pwm_bits: int | None = 10, delay_steps: int = 0, ideal: bool = False) -> None:
        self.ideal = bool(ideal)
        self.pwm_bits = None if ideal else pwm_bits
        self.delay_steps = 0 if ideal else int(delay_steps)
        self.levels = 0.0 if self.pwm_bits is None else float(2**self.pwm_bits - 1)
        self._inv_levels = 0.0 if not self.levels else 1.0 / self.levels

    def command(self, action: Any, ops: Any) -> Any:
        """Clipped and quantised duty ``w`` in ``[0, 1]`` for a (finite) action."""
        return self.command_fn(ops)(action)

    def command_fn(self, ops: Any) -> Any:
        """:meth:`command` for ``ops`` with the drive's constants bound (the envs' inner loop).

        Built once per ``ops`` and cached; the constants are ``ops.const`` values (0-d arrays
        for ``ARRAY``: cheaper ufunc operands than Python floats).
        """
        return self._closure(ops, self._build_command)

    def _build_command(self, ops: Any) -> Any:
        c, clip, floor = ops.const, ops.clip, ops.floor
        zero, one, half = c(0.0), c(1.0), c(0.5)
        levels, inv_levels = (c(self.levels), c(self._inv_levels)) if self.levels else (None, None)

        def command(action: Any) -> Any:
            w = clip(action, zero, one)
            if levels is not None:
                w = floor(w * levels + half) * inv_levels
            return w

        return command
