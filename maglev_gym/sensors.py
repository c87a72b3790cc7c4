"""Measurement models: the optical gap sensor and the coil-current sense.

Optical sensor (shared/reference/plant-data.md, "Optical position sensor"): a measured curve
of an INTECO-type rig fits ``V(z) = c - A tanh((z - z0) / s)`` with ``c = -0.002 V``,
``A = 9.94 V``, ``z0 = 10.25 mm``, ``s = 6.89 mm`` (0-23 mm). The ``mls`` preset keeps these
numbers; other presets scale ``z0`` and ``s`` by ``z_max / 20 mm`` (the mls travel) so that
the S-curve spans their gap range the same way. The measured output of one episode is

    V_meas = clip(Q(gain * V(z) + offset + noise), -v_range, v_range)

with a randomised gain and offset, Gaussian noise and ``Q`` the ADC quantiser (``adc_bits``
over ``[-v_range, v_range]``, rounding to the nearest level); the clip is the ADC's input
range. The current sense reads ``clip(i + noise, -i_range, i_range)``.

:func:`read_gap` and :func:`read_current` are the env step's compiled measurement stage (one
member; the curve's constants come from the env's task record, the episode's gain, offset and
noise levels from its episode record). :class:`OpticalSensor` is the nominal curve on arrays,
what a controller knows of the sensor (``voltage``, ``slope``, ``invert``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._jit import jit

__all__ = ["OpticalSensor", "CurrentSensor", "MLS_CURVE", "curve", "read_gap", "read_current"]

#: Fit of the measured curve (plant-data.md): c [V], A [V], z0 [m], s [m], travel it was fit on.
MLS_CURVE = {"c": -0.002, "A": 9.94, "z0": 10.25e-3, "s": 6.89e-3, "z_ref": 0.020}


@jit
def curve(z, task):
    """Nominal sensor voltage ``c - A tanh((z - z0) / s)`` [V] at gap ``z``."""
    return task.curve_c - task.curve_A * math.tanh((z - task.curve_z0) / task.curve_s)


@jit
def read_gap(z, episode, task, normal):
    """The measured sensor voltage [V] at gap ``z``, ``normal`` a standard normal draw."""
    y = episode.sensor_gain * curve(z, task) + episode.sensor_offset + episode.noise_v * normal
    if task.adc_quantum > 0.0:
        y = math.floor(y / task.adc_quantum + 0.5) * task.adc_quantum
    return min(max(y, -task.v_range), task.v_range)


@jit
def read_current(i, episode, task, normal):
    """The measured coil current [A], ``normal`` a standard normal draw."""
    return min(max(i + episode.noise_i * normal, -task.i_range), task.i_range)


class OpticalSensor:
    """The nominal S-shaped sensor curve of a preset, on floats or arrays.

    Args:
        z_max: travel of the preset [m]; the curve's ``z0`` and ``s`` scale by ``z_max / 20 mm``.
        v_range: ADC input range ``[-v_range, v_range]`` [V].
        adc_bits: ADC resolution, or ``None`` for no quantisation.
        noise_v: nominal output noise standard deviation [V].
        ideal: no noise, no quantisation (and the env uses gain 1, offset 0).
    """

    def __init__(
        self,
        z_max: float,
        v_range: float = 10.0,
        adc_bits: int | None = 12,
        noise_v: float = 0.039,
        ideal: bool = False,
    ) -> None:
        k = z_max / MLS_CURVE["z_ref"]
        self.c = MLS_CURVE["c"]
        self.A = MLS_CURVE["A"]
        self.z0 = MLS_CURVE["z0"] * k
        self.s = MLS_CURVE["s"] * k
        self.z_max = float(z_max)
        self.v_range = float(v_range)
        self.ideal = bool(ideal)
        self.adc_bits = None if ideal else adc_bits
        self.noise_v = 0.0 if ideal else float(noise_v)
        #: ADC quantum [V] (0 when not quantised)
        self.quantum = 0.0 if self.adc_bits is None else 2.0 * self.v_range / 2**self.adc_bits
        # the curve's values over the travel [0, z_max], as tanh arguments: its invertible range
        self._x_lo = math.tanh(-self.z0 / self.s)
        self._x_hi = math.tanh((self.z_max - self.z0) / self.s)

    @property
    def tanh_range(self) -> tuple[float, float]:
        """The range of ``(c - V) / A`` that :meth:`invert` maps onto ``[0, z_max]`` (the
        curve's tanh values at the two ends of the travel); :meth:`invert` clips to it."""
        return self._x_lo, self._x_hi

    def voltage(self, z: Any) -> Any:
        """Nominal noiseless curve ``V(z)`` [V] (floats or arrays)."""
        out = self.c - self.A * np.tanh((np.asarray(z, dtype=float) - self.z0) / self.s)
        return float(out) if np.ndim(out) == 0 else out

    def slope(self, z: Any) -> Any:
        """``dV/dz`` of the nominal curve [V/m] (negative)."""
        t = np.tanh((np.asarray(z, dtype=float) - self.z0) / self.s)
        out = -self.A / self.s * (1.0 - t * t)
        return float(out) if np.ndim(out) == 0 else out

    def invert(self, v: Any) -> Any:
        """Gap [m] whose nominal voltage is ``v``, clipped to the invertible range ``[0, z_max]``."""
        x = np.clip((self.c - np.asarray(v, dtype=float)) / self.A, self._x_lo, self._x_hi)
        out = self.z0 + self.s * np.arctanh(x)
        return float(out) if np.ndim(out) == 0 else out


class CurrentSensor:
    """Coil current measurement: ``clip(i + noise, -i_range, i_range)`` [A] (a sense amplifier)."""

    def __init__(self, i_range: float, noise_a: float = 6.5e-3, ideal: bool = False) -> None:
        self.i_range = float(i_range)
        self.noise_a = 0.0 if ideal else float(noise_a)
        self.ideal = bool(ideal)
