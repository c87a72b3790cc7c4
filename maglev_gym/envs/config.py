"""Keyword arguments of MagLev-v0 (single and batched): dataclasses, defaults, validation.

:func:`make_config` turns the keyword arguments into a resolved, frozen :class:`MagLevConfig`
(preset-dependent defaults filled in), raising on unknown names with the list of valid ones.
Sub-configs may be given as their dataclass or as a plain dict of its fields.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from .. import physics
from ..randomization import RandomizationConfig
from .disturbances import Disturbance

__all__ = [
    "SensorConfig",
    "DriveConfig",
    "ReferenceConfig",
    "RewardConfig",
    "RandomizationConfig",
    "MagLevConfig",
    "make_config",
    "OBS_MODES",
    "REFERENCE_PROFILES",
]

OBS_MODES = ("sensor", "state")
REFERENCE_PROFILES = ("fixed", "steps")


@dataclass(frozen=True)
class SensorConfig:
    """Optical gap sensor and current measurement.

    Attributes:
        ideal: no noise, no ADC quantisation, gain 1 and offset 0 (the exact nominal curve).
        noise_v: sensor output noise std [V]; 0.039 V is the measured 2.7e-5 m position noise
            times the curve's slope at its centre (9.94 V / 6.89 mm).
        current_noise: current measurement noise std [A] (6.5e-3 A measured).
        adc_bits: ADC resolution over ``[-v_range, v_range]``, ``None`` for none.
        v_range: ADC input range [V].
        current_range: current sense range [A]; ``None``: 1.5 E / R of the nominal plant.
    """

    ideal: bool = False
    noise_v: float = 0.039
    current_noise: float = 6.5e-3
    adc_bits: int | None = 12
    v_range: float = 10.0
    current_range: float | None = None


@dataclass(frozen=True)
class DriveConfig:
    """PWM drive: ``pwm_bits`` resolution (``None``: continuous), ``delay_steps`` 0 or 1,
    ``ideal=True``: continuous and undelayed."""

    ideal: bool = False
    pwm_bits: int | None = 10
    delay_steps: int = 0


@dataclass(frozen=True)
class ReferenceConfig:
    """Reference gap profile.

    Attributes:
        profile: ``"fixed"`` (one reference per episode) or ``"steps"`` (a new random
            reference every ``step_seconds``).
        value: the fixed reference [m]; ``None``: drawn from ``range`` each episode (with
            ``randomize=False``: the preset's nominal gap).
        range: operating range [m]; ``None``: 5-12 mm times ``z_max / 20 mm``.
        step_seconds: period of the ``"steps"`` profile [s].
    """

    profile: str = "fixed"
    value: float | None = None
    range: tuple[float, float] | None = None
    step_seconds: float = 0.5


@dataclass(frozen=True)
class RewardConfig:
    """``r = 1 - error_weight min((e/error_scale)^2, 1) - fine_weight (1 - exp(-(e/fine_scale)^2))
    - chatter_weight |w_k - w_(k-1)|``; weights >= 0 summing to <= 1 keep ``r`` in ``[0, 1]``.
    Scales ``None``: 2 mm and 0.5 mm times ``z_max / 20 mm``."""

    error_weight: float = 0.5
    error_scale: float | None = None
    fine_weight: float = 0.4
    fine_scale: float | None = None
    chatter_weight: float = 0.1


@dataclass(frozen=True)
class MagLevConfig:
    """The resolved keyword arguments of MagLev-v0 (see :class:`maglev_gym.envs.MagLevEnv`)."""

    preset: str = "mls"
    control_period: float = 0.002
    substeps: int = 1
    episode_seconds: float = 3.0
    max_episode_steps: int | None = None
    randomize: bool = True
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    obs_mode: str = "sensor"
    reward: RewardConfig = field(default_factory=RewardConfig)
    disturbances: tuple[Disturbance, ...] = ()
    integral_time: float = 0.2
    integral_band: float | None = None

    @property
    def episode_steps(self) -> int:
        """Episode length in control periods."""
        if self.max_episode_steps is not None:
            return int(self.max_episode_steps)
        return max(1, int(round(self.episode_seconds / self.control_period)))


_SUB = {
    "randomization": RandomizationConfig,
    "sensor": SensorConfig,
    "drive": DriveConfig,
    "reference": ReferenceConfig,
    "reward": RewardConfig,
}
VALID_KWARGS = tuple(f.name for f in dataclasses.fields(MagLevConfig))


def _sub(name: str, value: Any) -> Any:
    cls = _SUB[name]
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if name == "reference" and isinstance(value, (int, float)):
        return ReferenceConfig(value=float(value))
    if isinstance(value, dict):
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(value) - set(valid))
        if unknown:
            raise TypeError(f"unknown {name} option(s) {unknown}; valid: {valid}")
        return cls(**value)
    raise TypeError(f"{name} must be a {cls.__name__}, a dict of its fields or None, got {value!r}")


def _positive(name: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {x!r}")
    return float(x)


def make_config(**kwargs: Any) -> MagLevConfig:
    """Validate keyword arguments and fill the preset-dependent defaults.

    Raises:
        TypeError: an unknown keyword (the message lists the valid ones).
        ValueError: a bad value (an unknown preset lists the presets).
    """
    unknown = sorted(set(kwargs) - set(VALID_KWARGS))
    if unknown:
        raise TypeError(f"unknown MagLev-v0 keyword argument(s) {unknown}; valid: {list(VALID_KWARGS)}")
    for name in _SUB:
        kwargs[name] = _sub(name, kwargs.get(name))
    cfg = MagLevConfig(**kwargs)
    p = physics.preset(cfg.preset)  # ValueError listing the presets
    k = float(p.z_max) / 0.020
    dt = _positive("control_period", cfg.control_period)
    if int(cfg.substeps) != cfg.substeps or cfg.substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {cfg.substeps!r}")
    _positive("episode_seconds", cfg.episode_seconds)
    _positive("integral_time", cfg.integral_time)
    if cfg.integral_band is not None:
        _positive("integral_band", cfg.integral_band)
    if cfg.max_episode_steps is not None and (int(cfg.max_episode_steps) != cfg.max_episode_steps or cfg.max_episode_steps < 1):
        raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got {cfg.max_episode_steps!r}")
    if cfg.obs_mode not in OBS_MODES:
        raise ValueError(f"unknown obs_mode {cfg.obs_mode!r}; valid: {list(OBS_MODES)}")

    s = cfg.sensor
    if s.adc_bits is not None and not (isinstance(s.adc_bits, int) and 1 <= s.adc_bits <= 24):
        raise ValueError(f"sensor.adc_bits must be an integer in [1, 24] or None, got {s.adc_bits!r}")
    _positive("sensor.v_range", s.v_range)
    for name in ("noise_v", "current_noise"):
        x = getattr(s, name)
        if not (math.isfinite(x) and x >= 0):
            raise ValueError(f"sensor.{name} must be >= 0, got {x!r}")
    i_range = s.current_range if s.current_range is not None else 1.5 * float(p.E) / float(p.R)
    s = dataclasses.replace(s, current_range=_positive("sensor.current_range", i_range))

    d = cfg.drive
    if d.pwm_bits is not None and not (isinstance(d.pwm_bits, int) and 1 <= d.pwm_bits <= 24):
        raise ValueError(f"drive.pwm_bits must be an integer in [1, 24] or None, got {d.pwm_bits!r}")
    if d.delay_steps not in (0, 1):
        raise ValueError(f"drive.delay_steps must be 0 or 1, got {d.delay_steps!r}")

    r = cfg.reference
    if r.profile not in REFERENCE_PROFILES:
        raise ValueError(f"unknown reference profile {r.profile!r}; valid: {list(REFERENCE_PROFILES)}")
    rng_ = r.range if r.range is not None else (0.005 * k, 0.012 * k)
    lo, hi = (float(x) for x in rng_)
    if not (0.0 < lo <= hi < float(p.z_max)):
        raise ValueError(f"reference.range must satisfy 0 < lo <= hi < z_max={p.z_max} m, got {rng_!r}")
    if r.value is not None and not (0.0 < r.value < float(p.z_max)):
        raise ValueError(f"reference.value must lie in (0, z_max={p.z_max}) m, got {r.value!r}")
    _positive("reference.step_seconds", r.step_seconds)
    r = dataclasses.replace(r, range=(lo, hi))

    w = cfg.reward
    w = dataclasses.replace(
        w,
        error_scale=_positive("reward.error_scale", w.error_scale if w.error_scale is not None else 0.002 * k),
        fine_scale=_positive("reward.fine_scale", w.fine_scale if w.fine_scale is not None else 0.0005 * k),
    )
    weights = (w.error_weight, w.fine_weight, w.chatter_weight)
    if not all(math.isfinite(x) and x >= 0 for x in weights) or sum(weights) > 1.0 + 1e-12:
        raise ValueError(f"reward weights must be >= 0 and sum to <= 1 (so that 0 <= r <= 1), got {weights}")

    ro = cfg.randomization
    if ro.initial_offset is None:
        ro = dataclasses.replace(ro, initial_offset=0.001 * k)

    dist = tuple(cfg.disturbances)
    for x in dist:
        if not isinstance(x, Disturbance):
            raise TypeError(f"disturbances must be maglev_gym.envs.Disturbance objects, got {x!r}")
    return dataclasses.replace(
        cfg,
        control_period=dt,
        substeps=int(cfg.substeps),
        randomize=bool(cfg.randomize),
        sensor=s,
        reference=r,
        reward=w,
        randomization=ro,
        disturbances=dist,
    )
