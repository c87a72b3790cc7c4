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

Two measurement effects (``effects=["sensor_lag", "ambient_light"]``, seed 000's
approximations 5 and 6) change the reading to

    tau_s dy/dt = gain V(z) + A_0 + d(t) - y          (the detector's first-order lag)
    V_meas = clip(Q(y + offset + A_f sin(2 pi 2 f_mains t + phi) / sqrt(1 + (w tau_s)^2)
                    [phase - atan(w tau_s)] + noise))

with ambient light ``A_0`` (a mean offset drawn per episode), ``d(t)`` a slow drift (an
Ornstein-Uhlenbeck process of std ``ambient_drift`` and correlation time ``ambient_time``) and
a flicker at twice the mains frequency (lamps on 50 Hz mains flicker at 100 Hz), which passes
the lag as its steady-state sinusoid. :func:`lag_step` integrates the lag exactly over a
control period for an input that moves linearly from one sample to the next.
:class:`SensorEffects` holds the nominal values (docs/effects.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._jit import jit
from .checks import check_bool, check_int, check_number
from .rng import normal_pair

__all__ = ["MAX_SENSOR_VOLTS", "NOISE_V", "CURRENT_NOISE", "CURRENT_RANGE_FACTOR", "full_duty_current_range", "OpticalSensor", "CurrentSensor", "SensorEffects", "MLS_CURVE", "curve", "read_gap",
           "read_current", "lag_step", "read_gap_effects", "start_light"]

#: The largest voltage [V] a sensor setting may hold (the ADC range ``sensor.v_range``, the
#: noise, offsets, drift and flicker): a bench ADC reads volts to tens of volts, so beyond it a
#: value is a mistake (a unit slip), and the readings' arithmetic would overflow.
MAX_SENSOR_VOLTS = 1000.0

#: Fit of the measured curve (plant-data.md, 34 points over 0-23.1 mm): c [V], A [V], z0 [m],
#: s [m], and the travel the curve is scaled from (mls's 20 mm: another preset's curve is
#: stretched by its ``z_max / z_ref``, so the same volts of noise are more metres of gap there).
MLS_CURVE = {"c": -0.002, "A": 9.94, "z0": 10.25e-3, "s": 6.89e-3, "z_ref": 0.020}
#: The sensor output's noise std [V]: the measured 2.7e-5 m position noise (plant-data.md)
#: times the curve's slope at its centre (9.94 V / 6.89 mm; the source does not say at which
#: gap it was measured: at mls's nominal 8 mm the slope is 10 % less).
NOISE_V = 0.039
#: The current measurement's noise std [A] (6.5 mA measured, plant-data.md).
CURRENT_NOISE = 6.5e-3
#: A current sense range is this many times the full-duty current ``u(1) / R`` (a sense
#: amplifier sized with headroom above what the drive can push through the coil at rest).
CURRENT_RANGE_FACTOR = 1.5


def full_duty_current_range(params: Any, resistance: Any) -> float:
    """:data:`CURRENT_RANGE_FACTOR` times the full-duty current ``|u(1)| / resistance`` [A] of a
    winding of ``resistance`` [ohm] on the scalar plant ``params`` (a
    :class:`~maglev_gym.physics.PlantParams`): the default current sense range."""
    return CURRENT_RANGE_FACTOR * abs(float(params.coil_voltage(1.0))) / float(resistance)


@jit
def curve(z, task):
    """Nominal sensor voltage ``c - A tanh((z - z0) / s)`` [V] at gap ``z``."""
    return task.curve_c - task.curve_A * math.tanh((z - task.curve_z0) / task.curve_s)


@jit
def _quantized(y, task):
    """The ADC's reading of ``y`` [V]: rounded to its quantum (none: continuous), clipped to
    its range."""
    # clipped first: the rounding's quotient stays small (math.floor returns an int64, which a
    # reading past 9e18 quanta would overflow), and np.floor keeps a NaN a NaN
    y = min(max(y, -task.v_range), task.v_range)
    if task.adc_quantum > 0.0:
        y = np.floor(y / task.adc_quantum + 0.5) * task.adc_quantum
    return min(max(y, -task.v_range), task.v_range)


@jit
def read_gap(z, episode, task, normal):
    """The measured sensor voltage [V] at gap ``z``, ``normal`` a standard normal draw."""
    return _quantized(episode.sensor_gain * curve(z, task) + episode.sensor_offset + episode.noise_v * normal, task)


@jit
def lag_step(y, x0, x1, dt, tau):
    """``y`` after ``dt`` of ``tau dy/dt = x - y`` with ``x`` moving linearly from ``x0`` to
    ``x1`` (exact; ``tau = 0``: ``x1``)."""
    if tau <= 0.0:
        return x1
    h = dt / tau
    # 1 - exp(-h) and 1 - (1 - exp(-h)) / h without cancellation (expm1, and the series where h
    # is tiny): written directly they lose every digit as h nears the rounding error, and
    # tau / dt overflows for a lag far longer than the step
    e = -math.expm1(-h)  # 1 - exp(-h)
    if h < 1e-4:
        c = h * (0.5 - h * (1.0 / 6.0 - h / 24.0))  # 1 - (1 - exp(-h)) / h, its series
    else:
        c = 1.0 - e / h
    return y + e * (x0 - y) + c * (x1 - x0)


@jit
def _flicker(t, episode, task):
    """The mains flicker at the detector's output at time ``t`` (through the lag)."""
    if not task.ambient_on or episode.flicker == 0.0:
        return 0.0
    w = task.flicker_w
    wt = w * episode.lag_time if task.lag_on else 0.0
    return episode.flicker / math.sqrt(1.0 + wt * wt) * math.sin(w * t + episode.flicker_phase - math.atan(wt))


@jit
def start_light(s, z, episode, task):
    """The measurement effects' states at an episode's start (the lag settled on the light
    at gap ``z``, the drift drawn from its stationary law)."""
    s.ambient = 0.0
    if task.ambient_on:
        s.rng, n_drift, _ = normal_pair(s.rng)
        s.ambient = episode.ambient_drift * n_drift
    s.light = episode.sensor_gain * curve(z, task) + (episode.ambient_offset + s.ambient if task.ambient_on else 0.0)


@jit
def read_gap_effects(s, z_before, z, episode, task, normal, t):
    """:func:`read_gap` with the measurement effects (module docstring): advances the
    member's drift ``s.ambient`` and lagged output ``s.light`` over the period that took
    the gap from ``z_before`` to ``z`` and returns the reading at time ``t``."""
    x0 = episode.sensor_gain * curve(z_before, task)
    x1 = episode.sensor_gain * curve(z, task)
    if task.ambient_on:
        x0 += episode.ambient_offset + s.ambient
        a = math.exp(-task.dt / episode.ambient_time)
        s.rng, n_drift, _ = normal_pair(s.rng)
        s.ambient = a * s.ambient + episode.ambient_drift * math.sqrt(1.0 - a * a) * n_drift
        x1 += episode.ambient_offset + s.ambient
    s.light = lag_step(s.light, x0, x1, task.dt, episode.lag_time) if task.lag_on else x1
    y = s.light + episode.sensor_offset + _flicker(t, episode, task) + episode.noise_v * normal
    return _quantized(y, task)


@jit
def read_first_gap(s, episode, task, normal):
    """The reading at an episode's start with the measurement effects."""
    y = s.light + episode.sensor_offset + _flicker(0.0, episode, task) + episode.noise_v * normal
    return _quantized(y, task)


@jit
def read_current(i, episode, i_range, normal):
    """The measured current [A] of a winding whose sense range is ``i_range`` [A] (the task
    record's ``i_range``, or winding 2's ``i2_range``), ``normal`` a standard normal draw."""
    return min(max(i + episode.noise_i * normal, -i_range), i_range)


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
        noise_v: float = NOISE_V,
        ideal: bool = False,
    ) -> None:
        z_max = check_number("z_max", z_max, 0.0, lo_open=True)
        v_range = check_number("sensor.v_range", v_range, 0.01, MAX_SENSOR_VOLTS)
        adc_bits = None if adc_bits is None else check_int("sensor.adc_bits", adc_bits, 1, 24)
        noise_v = check_number("sensor.noise_v", noise_v, 0.0, MAX_SENSOR_VOLTS)
        ideal = check_bool("sensor.ideal", ideal)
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

    def __init__(self, i_range: float, noise_a: float = CURRENT_NOISE, ideal: bool = False) -> None:
        self.i_range = check_number("sensor.current_range", i_range, 0.0, lo_open=True)
        self.ideal = check_bool("sensor.ideal", ideal)
        self.noise_a = 0.0 if ideal else check_number("sensor.current_noise", noise_a, 0.0)


@dataclass(frozen=True)
class SensorEffects:
    """Nominal values of the measurement effects (chosen, docs/effects.md); the lag, the
    ambient offset, drift and flicker are randomised per episode (``RandomizationConfig.effects``,
    ``maglev_gym.randomization.EFFECT_RANDOMIZED``), the drift's time and the mains frequency not.

    Attributes:
        lag_time: the photodetector's time constant ``tau_s`` [s] (``sensor_lag``).
        ambient_offset: mean ambient light at the detector's output [V]; an episode draws
            ``U(0, 2 ambient_offset)`` when randomised (``ambient_light``).
        ambient_drift: std of its slow drift [V].
        ambient_time: correlation time of the drift [s].
        flicker: amplitude of the flicker at twice the mains frequency [V].
        mains_frequency: [Hz] (50 or 60).
    """

    lag_time: float = 0.5e-3
    ambient_offset: float = 0.1
    ambient_drift: float = 0.05
    ambient_time: float = 20.0
    flicker: float = 0.05
    mains_frequency: float = 50.0

    def __post_init__(self) -> None:
        check_number("sensor_lag.lag_time", self.lag_time, 0.0, lo_open=True)
        check_number("ambient_light.ambient_offset", self.ambient_offset, 0.0, MAX_SENSOR_VOLTS)
        check_number("ambient_light.ambient_drift", self.ambient_drift, 0.0, MAX_SENSOR_VOLTS)
        check_number("ambient_light.ambient_time", self.ambient_time, 0.0, lo_open=True)
        check_number("ambient_light.flicker", self.flicker, 0.0, MAX_SENSOR_VOLTS)
        check_number("ambient_light.mains_frequency", self.mains_frequency, 0.0, lo_open=True)

