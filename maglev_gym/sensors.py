"""Measurement models shared by the single and the batched env: optical gap sensor, current sense.

Every function here works on Python floats (pass ``ops=SCALAR``, the single env's fast path) and
on numpy arrays of shape ``(N,)`` (``ops=ARRAY``, the batched env), so both envs run the same
code. ``SCALAR`` and ``ARRAY`` are two tiny namespaces with the same operations.

Optical sensor (shared/reference/plant-data.md, "Optical position sensor"): a measured curve
of an INTECO-type rig fits ``V(z) = c - A tanh((z - z0) / s)`` with ``c = -0.002 V``,
``A = 9.94 V``, ``z0 = 10.25 mm``, ``s = 6.89 mm`` (0-23 mm). The ``mls`` preset keeps these
numbers; other presets scale ``z0`` and ``s`` by ``z_max / 20 mm`` (the mls travel) so that
the S-curve spans their gap range the same way. The measured output of one episode is

    V_meas = clip(Q(gain * V(z) + offset + noise), -v_range, v_range)

with a randomised gain and offset, Gaussian noise and ``Q`` the ADC quantiser (``adc_bits``
over ``[-v_range, v_range]``); the clip is the ADC's input range.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .physics.dynamics import fast_clip

__all__ = ["SCALAR", "ARRAY", "OpticalSensor", "CurrentSensor", "MLS_CURVE"]

#: Fit of the measured curve (plant-data.md): c [V], A [V], z0 [m], s [m], travel it was fit on.
MLS_CURVE = {"c": -0.002, "A": 9.94, "z0": 10.25e-3, "s": 6.89e-3, "z_ref": 0.020}


class _ScalarOps:
    """Python-float versions of the few array operations the env logic uses."""

    tanh = staticmethod(math.tanh)
    atanh = staticmethod(math.atanh)
    exp = staticmethod(math.exp)
    floor = staticmethod(math.floor)

    # min/max of two floats, as the builtins decide (the first unless the second is smaller /
    # larger: NaN handling included), without their argument parsing (~2x faster)
    @staticmethod
    def minimum(a: float, b: float) -> float:
        return b if b < a else a

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return b if b > a else a

    @staticmethod
    def clip(x: float, lo: float, hi: float) -> float:
        return lo if x < lo else (hi if x > hi else x)

    #: a model's constant as this namespace's operands take it best (a float)
    const = staticmethod(float)


_TANH_C = (np.array(-20.0), np.array(20.0), np.array(-2.0), np.array(1.0), np.array(2.0))


def _tanh_array(x: np.ndarray) -> np.ndarray:
    """``tanh x`` as ``2 / (1 + exp(-2 x)) - 1`` (absolute error below 4e-16 of numpy's tanh).

    On an AVX2-only CPU (2.0 GHz AMD EPYC, Zen 1; numpy 2.4, idle) ``np.tanh`` of 4096 float64
    values took 150 us, ``np.exp`` 35 us and this 50 us: the sensor read is one per batched
    step. The argument is clipped to +-20 first (``tanh 20`` is 1 in float64), so that ``exp``
    cannot overflow. A scalar argument takes ``np.tanh``.
    """
    lo, hi, m2, one, two = _TANH_C
    t = fast_clip(x, lo, hi)
    if not isinstance(t, np.ndarray):  # a scalar argument (no in-place operations on it)
        return np.tanh(x)
    t *= m2
    np.exp(t, out=t)
    t += one
    np.divide(two, t, out=t)
    t -= one
    return t


class _ArrayOps:
    """numpy versions (``clip`` as numpy's clip ufunc, cheaper than ``np.clip``:
    :data:`~maglev_gym.physics.dynamics.fast_clip`; ``tanh`` through ``exp``:
    :func:`_tanh_array`)."""

    tanh = staticmethod(_tanh_array)
    atanh = staticmethod(np.arctanh)
    exp = staticmethod(np.exp)
    floor = staticmethod(np.floor)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    clip = staticmethod(fast_clip)
    #: a model's constant as a 0-d array: a cheaper ufunc operand than a Python float
    const = staticmethod(np.array)


SCALAR = _ScalarOps()
ARRAY = _ArrayOps()


def _ops_for(x: Any) -> Any:
    return ARRAY if np.ndim(x) > 0 else SCALAR


class ClosureCache:
    """Base of the measurement and drive models: their per-ops closures (constants bound),
    built once per ``ops`` by :meth:`_closure` and kept in ``self._fns``, which pickling leaves
    out (closures do not pickle; rebuilt on first use)."""

    def _closure(self, ops: Any, build: Any) -> Any:
        """The cached ``build(ops)``."""
        fns = self.__dict__.setdefault("_fns", {})
        fn = fns.get(ops)
        if fn is None:
            fn = fns[ops] = build(ops)
        return fn

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_fns"}


class OpticalSensor(ClosureCache):
    """The S-shaped, saturating optical gap sensor (nominal curve + measurement chain).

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
        self._inv_q = 0.0 if self.quantum == 0.0 else 1.0 / self.quantum
        self._inv_s = 1.0 / self.s
        # invertible range of the curve over the travel [0, z_max], as tanh arguments
        self._x_lo = math.tanh(-self.z0 / self.s)
        self._x_hi = math.tanh((self.z_max - self.z0) / self.s)

    def voltage(self, z: Any) -> Any:
        """Nominal noiseless curve ``V(z)`` [V] (floats or arrays)."""
        ops = _ops_for(z)
        if ops is ARRAY:
            z = np.asarray(z, dtype=float)
        return self.c - self.A * ops.tanh((z - self.z0) * self._inv_s)

    def slope(self, z: Any) -> Any:
        """``dV/dz`` of the nominal curve [V/m] (negative)."""
        t = np.tanh((np.asarray(z, dtype=float) - self.z0) * self._inv_s)
        out = -self.A * self._inv_s * (1.0 - t * t)
        return float(out) if np.ndim(out) == 0 else out

    def invert(self, v: Any) -> Any:
        """Gap [m] whose nominal voltage is ``v``, clipped to the invertible range ``[0, z_max]``."""
        ops = _ops_for(v)
        if ops is ARRAY:
            v = np.asarray(v, dtype=float)
        x = ops.clip((self.c - v) / self.A, self._x_lo, self._x_hi)
        return self.z0 + self.s * ops.atanh(x)

    def measure(self, z: Any, gain: Any, offset: Any, noise: Any, ops: Any) -> Any:
        """Measured output [V]: ``clip(Q(gain V(z) + offset + noise), +-v_range)``.

        ``noise`` is the noise sample in volts (sigma times a standard normal draw). The envs
        call :meth:`read` with the episode's :meth:`chain` constants (the same arithmetic).
        """
        k0, k1, _ = self.chain(gain, offset, 0.0)
        return self.read(z, k0, k1, noise * self._inv_q if self._inv_q else noise, ops)

    def chain(self, gain: Any, offset: Any, sigma: Any) -> tuple[Any, Any, Any]:
        """Per-episode constants ``(k0, k1, ks)`` of the measurement chain for :meth:`read`.

        ``gain V(z) + offset = k0 + k1 tanh(...)`` with ``k0 = gain c + offset`` and
        ``k1 = -gain A`` (negative: the reading is then all in-place additions); with the ADC
        the chain is counted in quanta and the rounding's ``+ 0.5`` goes into ``k0``, so a
        reading costs five operations fewer than evaluating :meth:`measure`'s formula step by
        step. ``ks`` scales a standard normal draw to noise in the same unit (``sigma`` is in
        volts).
        """
        iq = self._inv_q
        if iq:
            return (gain * self.c + offset) * iq + 0.5, gain * (-self.A * iq), sigma * iq
        return gain * self.c + offset, gain * -self.A, sigma

    def read(self, z: Any, k0: Any, k1: Any, noise: Any, ops: Any) -> Any:
        """Measured output [V] from the :meth:`chain` constants and ``noise = ks * N(0, 1)``."""
        return self.read_fn(ops)(z, k0, k1, noise)

    def read_fn(self, ops: Any) -> Any:
        """:meth:`read` for ``ops`` with the sensor's constants bound (the envs' inner loop).

        Built once per ``ops`` and cached; the constants are ``ops.const`` values (0-d arrays
        for ``ARRAY``).
        """
        return self._closure(ops, self._build_read)

    def _build_read(self, ops: Any) -> Any:
        c = ops.const
        z0, inv_s, lo, hi = c(self.z0), c(self._inv_s), c(-self.v_range), c(self.v_range)
        q = c(self.quantum) if self._inv_q else None
        tanh, floor, clip = ops.tanh, ops.floor, ops.clip

        def read(z: Any, k0: Any, k1: Any, noise: Any) -> Any:
            # k0 + k1 tanh((z - z0) / s) + noise, the augmented assignments in place on arrays
            y = tanh((z - z0) * inv_s)
            y *= k1
            y += k0
            y += noise
            if q is not None:
                y = floor(y)
                y *= q
            return clip(y, lo, hi)

        return read


class CurrentSensor(ClosureCache):
    """Coil current measurement: ``clip(i + noise, -i_range, i_range)`` [A] (a sense amplifier)."""

    def __init__(self, i_range: float, noise_a: float = 6.5e-3, ideal: bool = False) -> None:
        self.i_range = float(i_range)
        self.noise_a = 0.0 if ideal else float(noise_a)
        self.ideal = bool(ideal)

    def measure(self, i: Any, noise: Any, ops: Any) -> Any:
        return self.measure_fn(ops)(i, noise)

    def measure_fn(self, ops: Any) -> Any:
        """:meth:`measure` for ``ops`` with the range bound (cached; see ``OpticalSensor.read_fn``)."""
        return self._closure(ops, self._build_measure)

    def _build_measure(self, ops: Any) -> Any:
        lo, hi, clip = ops.const(-self.i_range), ops.const(self.i_range), ops.clip

        def measure(i: Any, noise: Any) -> Any:
            return clip(i + noise, lo, hi)

        return measure
