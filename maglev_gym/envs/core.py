"""What the single and the batched MagLev env share: spaces, models, scalings, task functions.

The task functions (:func:`reward`, :func:`terminated`, :func:`integrate`) and the sensor and
drive models take an ``ops`` namespace (:data:`maglev_gym.sensors.SCALAR` for Python floats,
``ARRAY`` for numpy arrays), so the single env's float code and the batched env's array code
are the same lines.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from .. import physics
from ..drive import PWMDrive
from ..randomization import EpisodeSample, sample_episodes
from ..sensors import CurrentSensor, OpticalSensor
from .config import MagLevConfig, make_config

__all__ = ["MagLevCore", "reward", "terminated", "integrate", "SENSOR_OBS", "STATE_OBS"]

#: Observation components in ``obs_mode="sensor"`` (index order).
SENSOR_OBS = (
    "sensor_voltage",
    "prev_sensor_voltage",
    "current",
    "reference",
    "reference_voltage",
    "prev_duty",
    "error_integral",
)
#: Observation components in ``obs_mode="state"``.
STATE_OBS = ("gap", "velocity", "current", "reference")

#: Rows of pre-drawn standard normal noise per block (sensor and current channels).
NOISE_BLOCK = 1024


def reward(e: Any, dw: Any, w: tuple[float, float, float, float, float], ops: Any) -> Any:
    """Per-step reward in ``[0, 1]`` for tracking error ``e`` [m] and duty change ``dw``.

    ``w = (error_weight, 1/error_scale, fine_weight, 1/fine_scale, chatter_weight)``.
    """
    we, ies, wf, ifs, wc = w
    x = e * ies
    f = e * ifs
    r = 1.0 - we * ops.minimum(x * x, 1.0) - wf * (1.0 - ops.exp(-(f * f))) - wc * abs(dw)
    return ops.maximum(r, 0.0)  # only rounding (~1e-16) can take it below 0


def terminated(z: Any, z_max: float) -> Any:
    """Ball at the magnet face (contact) or at the end of travel (out of the sensor's range)."""
    return (z <= 0.0) | (z >= z_max)


def integrate(integral: Any, v_meas: Any, v_ref: Any, k: float, ops: Any) -> Any:
    """Clipped integral of the sensor-space tracking error, ``k = dt / (integral_time v_range)``."""
    return ops.clip(integral + (v_meas - v_ref) * k, -1.0, 1.0)


class MagLevCore:
    """Configuration, models, spaces and scalings common to both envs (no state)."""

    def _setup(self, kwargs: dict[str, Any]) -> None:
        cfg: MagLevConfig = make_config(**kwargs)
        self.config = cfg
        self.params: physics.PlantParams = physics.preset(cfg.preset)
        p = self.params
        self.dt = cfg.control_period
        self.substeps = cfg.substeps
        self.z_max = float(p.z_max)
        s = cfg.sensor
        self.sensor = OpticalSensor(self.z_max, s.v_range, s.adc_bits, s.noise_v, s.ideal)
        self.current_sensor = CurrentSensor(s.current_range, s.current_noise, s.ideal)
        d = cfg.drive
        self.drive = PWMDrive(d.pwm_bits, d.delay_steps, d.ideal)
        rw = cfg.reward
        self._reward_w = (rw.error_weight, 1.0 / rw.error_scale, rw.fine_weight, 1.0 / rw.fine_scale, rw.chatter_weight)
        self.max_steps = cfg.episode_steps
        ref = cfg.reference
        self._seg_steps = max(1, int(round(ref.step_seconds / self.dt))) if ref.profile == "steps" else self.max_steps + 1
        self._segments = 1 if ref.profile == "fixed" else -(-self.max_steps // self._seg_steps)
        # scalings (observation value = physical value * scale (+ shift))
        self._inv_vr = 1.0 / self.sensor.v_range
        self._inv_ir = 1.0 / self.current_sensor.i_range
        self._ref_k = 2.0 / self.z_max
        self._int_k = self.dt / (cfg.integral_time * self.sensor.v_range)
        self.v_scale = 5.0 * math.sqrt(2.0 * float(p.g) * self.z_max)
        self._inv_vs = 1.0 / self.v_scale
        self.obs_names = SENSOR_OBS if cfg.obs_mode == "sensor" else STATE_OBS
        n = len(self.obs_names)
        self.single_observation_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.single_action_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self._mass_dist = [x for x in cfg.disturbances if x.kind == "mass"]
        self._force_dist = [x for x in cfg.disturbances if x.kind == "force"]

    # -- sampling ---------------------------------------------------------------------------
    def _sample(self, rng: np.random.Generator, n: int) -> EpisodeSample:
        cfg = self.config
        return sample_episodes(
            rng,
            n,
            self.params,
            cfg.randomization,
            cfg.randomize,
            reference_range=cfg.reference.range,
            reference_value=cfg.reference.value,
            segments=self._segments,
            noise_v=self.sensor.noise_v,
            noise_i=self.current_sensor.noise_a,
            initial_offset=cfg.randomization.initial_offset,
            ideal_sensor=self.sensor.ideal,
        )

    def _force(self, t: Any) -> Any:
        """External force [N] at episode step(s) ``t`` (start of the interval), or ``None``."""
        if not self._force_dist:
            return None
        ts = t * self.dt
        f = 0.0
        for x in self._force_dist:
            f = f + x.value * ((ts >= x.t_start - 1e-12) & (ts < x.t_end - 1e-12))
        return f

    def _mass_factor(self, t: Any) -> Any:
        ts = t * self.dt
        f = 1.0
        for x in self._mass_dist:
            f = f * np.where(ts >= x.t_start - 1e-12, x.value, 1.0) if np.ndim(ts) else (
                f * (x.value if ts >= x.t_start - 1e-12 else 1.0)
            )
        return f

    # -- observation decoding ---------------------------------------------------------------
    def decode_obs(self, obs: Any) -> dict[str, Any]:
        """Physical quantities from an observation of shape ``(obs_dim,)`` or ``(N, obs_dim)``.

        Sensor mode: ``sensor_voltage``, ``prev_sensor_voltage``, ``reference_voltage`` [V],
        ``current`` [A] (measured), ``reference`` [m], ``prev_duty`` [-], ``error_integral``
        [-] and ``gap_measured`` [m] (the nominal sensor curve inverted). State mode:
        ``gap`` [m], ``velocity`` [m/s], ``current`` [A], ``reference`` [m].
        """
        o = np.asarray(obs, dtype=np.float64)
        if o.shape[-1] != len(self.obs_names):
            raise ValueError(f"observation must have last dimension {len(self.obs_names)}, got shape {o.shape}")
        c = {name: o[..., k] for k, name in enumerate(self.obs_names)}
        vr, ir = self.sensor.v_range, self.current_sensor.i_range
        out: dict[str, Any] = {"reference": (c["reference"] + 1.0) * 0.5 * self.z_max, "current": c["current"] * ir}
        if self.config.obs_mode == "sensor":
            out["sensor_voltage"] = c["sensor_voltage"] * vr
            out["prev_sensor_voltage"] = c["prev_sensor_voltage"] * vr
            out["reference_voltage"] = c["reference_voltage"] * vr
            out["prev_duty"] = (c["prev_duty"] + 1.0) * 0.5
            out["error_integral"] = c["error_integral"]
            out["gap_measured"] = self.sensor.invert(out["sensor_voltage"])
        else:
            out["gap"] = (c["gap"] + 1.0) * 0.5 * self.z_max
            out["velocity"] = c["velocity"] * self.v_scale
        if o.ndim == 1:
            out = {k: float(v) for k, v in out.items()}
        return out
