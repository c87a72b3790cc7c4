"""Keyword arguments of MagLev-v0 (single and batched): dataclasses, defaults, validation.

:func:`make_config` turns the keyword arguments into a resolved, frozen :class:`MagLevConfig`
(preset-dependent defaults filled in), raising on unknown names with the list of valid ones.
Sub-configs may be given as their dataclass or as a plain dict of its fields. ``preset`` is a
preset name or the path of a preset file (:mod:`maglev_gym.physics.preset_file`), whose
``env`` section gives this plant's defaults under the keyword arguments.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import physics
from ..checks import check_bool, check_choice, check_int, check_number
from ..physics import preset_file
from ..physics.dynamics import carried_effects, check_effects_allowed
from ..physics.effects import (
    PLANT_EFFECTS,
    TEMPERATURE_RANGE,
    EffectSpec,
    measurement_overrides,
    plant_overrides,
    resolve_effects,
)
from ..physics.two_coil import two_coil_preset
from ..randomization import (
    CORNER_FIELDS,
    RandomizationConfig,
    corner_plants,
    highest_references,
    plant_effect_fields,
    rest_duty,
)
from ..sensors import (
    CURRENT_NOISE,
    MAX_SENSOR_VOLTS,
    MLS_CURVE,
    NOISE_V,
    OpticalSensor,
    SensorEffects,
    full_duty_current_range,
)
from .disturbances import Disturbance, check_disturbances

__all__ = [
    "SensorConfig",
    "DriveConfig",
    "ReferenceConfig",
    "RewardConfig",
    "RandomizationConfig",
    "MagLevConfig",
    "make_config",
    "make_two_coil_config",
    "with_file_defaults",
    "config_plant",
    "OBS_MODES",
    "REFERENCE_PROFILES",
]

OBS_MODES = ("sensor", "state")
#: The longest episode [s] (a day) and episode length in periods.
MAX_EPISODE_SECONDS = 86400.0
MAX_EPISODE_STEPS = 10**12
#: The shortest control period [s]: a microsecond, far faster than any maglev rig's loop
#: (and an episode of MAX_EPISODE_SECONDS then stays within MAX_EPISODE_STEPS).
MIN_CONTROL_PERIOD = 1e-6
#: The most reference segments an episode of the ``"steps"`` profile may have (each member
#: keeps its episode's, and the episode pool holds thousands of episodes).
MAX_SEGMENTS = 10_000
REFERENCE_PROFILES = ("fixed", "steps")


@dataclass(frozen=True)
class SensorConfig:
    """Optical gap sensor and current measurement.

    Attributes:
        ideal: no noise, no ADC quantisation, gain 1 and offset 0 (the exact nominal curve).
        noise_v: sensor output noise std [V] (:data:`~maglev_gym.sensors.NOISE_V`: the measured
            position noise through the curve's slope).
        current_noise: current measurement noise std [A] (6.5 mA measured).
        adc_bits: ADC resolution over ``[-v_range, v_range]``, ``None`` for none.
        v_range: ADC input range [V].
        current_range: current sense range [A], at most 1000 A; ``None``: 1.5 u(1) / R of the nominal plant (1.5 E / R for an affine drive).
    """

    ideal: bool = False
    noise_v: float = NOISE_V
    current_noise: float = CURRENT_NOISE
    adc_bits: int | None = 12
    v_range: float = 10.0
    current_range: float | None = None


@dataclass(frozen=True)
class DriveConfig:
    """PWM drive: ``pwm_bits`` resolution (``None``: continuous), ``delay_steps`` 0 or 1,
    ``ideal=True``: continuous and undelayed; ``bipolar=True``: the duty (and the action)
    spans ``[-1, 1]``, ``u = E w`` of either polarity (Hafner's +-60 V rig)."""

    ideal: bool = False
    pwm_bits: int | None = 10
    delay_steps: int = 0
    bipolar: bool = False


@dataclass(frozen=True)
class ReferenceConfig:
    """Reference gap profile.

    Attributes:
        profile: ``"fixed"`` (one reference per episode) or ``"steps"`` (a new random
            reference from ``range`` every ``step_seconds``, with ``randomize=False`` too).
        value: the fixed profile's reference [m]; ``None``: drawn from ``range`` each episode (with
            ``randomize=False``: the preset's nominal gap).
        range: operating range [m]; ``None``: 5-12 mm times ``z_max / 20 mm``.
        step_seconds: period of the ``"steps"`` profile [s], rounded to whole control periods
            (:attr:`MagLevConfig.segment_steps`: 5 ms at 2 ms is two periods, a half to the even one).
    """

    profile: str = "fixed"
    value: float | None = None
    range: tuple[float, float] | None = None
    step_seconds: float = 0.5


@dataclass(frozen=True)
class RewardConfig:
    """``r = 1 - error_weight min((e/error_scale)^2, 1) - fine_weight (1 - exp(-(e/fine_scale)^2))
    - chatter_weight |w_k - w_(k-1)| / (1 - w_min)``, both windings' mean on the two-coil plant
    (``w_min = -1`` for a bipolar drive: ``|dw| <= 1``; ``w`` the commanded duty, PWM-rounded,
    which a one-period delay applies a period later); weights >= 0 summing to <= 1 keep
    ``r`` in ``[0, 1]``.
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
    substeps: int | None = None  #: None: the fewest for the plants the env can draw (resolved here)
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
    #: effects switched on (names, "all", or {name: {parameter: value}}; resolved to an
    #: :class:`~maglev_gym.physics.effects.EffectSpec`)
    effects: Any = None

    @property
    def episode_steps(self) -> int:
        """Episode length in control periods (``episode_seconds / control_period`` to the
        nearest integer, Python's ``round``: a half to the even one; at least one)."""
        if self.max_episode_steps is not None:
            return int(self.max_episode_steps)
        return max(1, int(round(self.episode_seconds / self.control_period)))

    @property
    def segment_steps(self) -> int:
        """Control periods per reference segment (the ``"steps"`` profile's ``step_seconds``,
        rounded as :attr:`episode_steps`, at least one; the fixed profile: longer than the episode)."""
        if self.reference.profile == "steps":
            return max(1, round(self.reference.step_seconds / self.control_period))
        return self.episode_steps + 1

    @property
    def segments(self) -> int:
        """Reference segments per episode: one for the fixed profile."""
        return -(-self.episode_steps // self.segment_steps)


_SUB = {
    "randomization": RandomizationConfig,
    "sensor": SensorConfig,
    "drive": DriveConfig,
    "reference": ReferenceConfig,
    "reward": RewardConfig,
}
VALID_KWARGS = tuple(f.name for f in dataclasses.fields(MagLevConfig))


def sub_config(name: str, value: Any) -> Any:
    """The sub-config ``name`` (``"drive"``, ``"sensor"``, ...) of a keyword's value: its
    dataclass, a dict of its fields or ``None`` (the default)."""
    cls = _SUB[name]
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if name == "reference" and isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        return ReferenceConfig(value=float(value))
    if isinstance(value, dict):
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(value) - set(valid), key=str)  # key=str: a key may be a number
        if unknown:
            raise TypeError(f"unknown {name} option(s) {unknown}; valid: {valid}")
        return cls(**value)
    gap = "a gap [m] (a real number), " if name == "reference" else ""  # the fixed profile's value, as above
    raise TypeError(f"{name} must be {gap}a {cls.__name__}, a dict of its fields or None, got {value!r}")


def _disturbances(value: Any) -> tuple[Disturbance, ...]:
    """The disturbance table: a list of :class:`Disturbance` objects or of dicts of their fields
    (as the env's spec writes them to JSON or YAML)."""
    if not isinstance(value, (list, tuple)):
        raise TypeError(f"disturbances must be a list of maglev_gym.envs.Disturbance objects or dicts of their fields, "
                        f"got {value!r}")
    valid = [f.name for f in dataclasses.fields(Disturbance)]
    table = []
    for x in value:
        if isinstance(x, dict):
            unknown = sorted(set(x) - set(valid), key=str)
            if unknown:
                raise TypeError(f"unknown disturbance field(s) {unknown} in {x!r}; valid: {valid}")
            x = Disturbance(**x)
        if not isinstance(x, Disturbance):
            raise TypeError(f"disturbances must be maglev_gym.envs.Disturbance objects or dicts of their fields, got {x!r}")
        table.append(x)
    return tuple(table)


def config_plant(cfg: MagLevConfig, two_coil: bool = False) -> physics.PlantParams:
    """The plant of a (validated) configuration: the preset (one- or two-coil), its drive's
    polarity and the effect parameters that ``effects`` overrides."""
    p = two_coil_preset(cfg.preset) if two_coil else physics.preset(cfg.preset)
    spec = cfg.effects if isinstance(cfg.effects, EffectSpec) else resolve_effects(cfg.effects)
    changes: dict[str, Any] = {}
    if cfg.drive.bipolar:
        p = p.with_bipolar_drive("drive bipolar=True", cfg.preset)
    over = plant_overrides(spec)
    if over:
        changes["effect_params"] = p.effect_params.replace(**over)
    return p.replace(**changes) if changes else p


def sensor_effects_of(spec: EffectSpec) -> SensorEffects:
    """The measurement effects' values: the nominal ones with ``spec``'s overrides."""
    return SensorEffects(**measurement_overrides(spec))


def make_two_coil_config(**kwargs: Any) -> MagLevConfig:
    """:func:`make_config` for ``MagLevTwoCoil-v0`` (presets of :mod:`maglev_gym.physics.two_coil`)."""
    return _make_config(kwargs, two_coil=True)


def make_config(**kwargs: Any) -> MagLevConfig:
    """Validate keyword arguments and fill the preset-dependent defaults.

    Every value is checked for its type (a bool is a ``bool``, an integer an ``int``, a number
    real) and its range before anything is built.

    Raises:
        TypeError: an unknown keyword (the message lists the valid ones), or a value of the
            wrong type.
        ValueError: a bad value (an unknown preset lists the presets), or randomisation
            ranges under which a sampled plant could not hold the operating range.
    """
    return _make_config(kwargs, two_coil=False)


def _make_config(kwargs: dict[str, Any], two_coil: bool) -> MagLevConfig:
    env_id = "MagLevTwoCoil-v0" if two_coil else "MagLev-v0"
    unknown = sorted(set(kwargs) - set(VALID_KWARGS))
    if unknown:
        # the native vector env's keyword, given to a sync or async vector env's members
        vector = (" (autoreset_mode is the vector env's: the native gymnasium.make_vec takes it as a keyword, its 'sync' "
                  "and 'async' modes as vector_kwargs={'autoreset_mode': ...})") if "autoreset_mode" in unknown else ""
        raise TypeError(f"unknown {env_id} keyword argument(s) {unknown}; valid: {[*VALID_KWARGS, 'render_mode']}{vector}")
    if preset_file.is_preset_path(kwargs.get("preset")):
        if two_coil:  # built-in presets only: the file's plant is refused, not its env section
            two_coil_preset(kwargs["preset"])
        path = os.fspath(kwargs["preset"])
        try:
            return _build_config(with_file_defaults(kwargs), two_coil)
        except (TypeError, ValueError) as err:
            if str(err).startswith(f"preset file {path!r}"):
                raise
            if set(kwargs) == {"preset"}:  # every value came from the file
                where = "its env section" if preset_file.read_preset_file(path).env else "its plant"
                raise type(err)(f"preset file {path!r}, {where}: {err}") from None
            # a value the keywords did not replace: the file's env section alone names its mistake
            try:
                _make_config({"preset": path}, two_coil)
            except UnholdableError:
                pass  # the file alone can be unholdable and the keywords' error another one
            raise
    return _build_config(kwargs, two_coil)


def default_reference_range(z_max: float) -> tuple[float, float]:
    """The reference range [m] of an env whose keywords and preset file give none: 5-12 mm on
    mls's 20 mm travel, scaled with the travel ``z_max``."""
    k = float(z_max) / MLS_CURVE["z_ref"]
    return 0.005 * k, 0.012 * k


def _build_config(kwargs: dict[str, Any], two_coil: bool) -> MagLevConfig:
    """:func:`_make_config` of keyword arguments (a preset file's env section merged in)."""
    for name in _SUB:
        kwargs[name] = sub_config(name, kwargs.get(name))
    cfg = MagLevConfig(**kwargs)
    spec = resolve_effects(cfg.effects)  # TypeError / ValueError naming the effect
    check_bool("drive.bipolar", cfg.drive.bipolar)
    cfg = dataclasses.replace(cfg, effects=spec)
    sensor_effects_of(spec)  # checks the measurement effects' overrides
    p = config_plant(cfg, two_coil)  # ValueError listing the presets; checks the plant effects' overrides
    if isinstance(kwargs.get("effects"), str) and kwargs["effects"] == "all":  # every effect this plant's model carries
        kept = carried_effects(p)
        spec = EffectSpec(tuple(n for n in spec.names if n in kept or n not in PLANT_EFFECTS), spec.overrides)
        cfg = dataclasses.replace(cfg, effects=spec)
    check_effects_allowed(p, spec.plant)
    z_max = float(p.z_max)
    k = z_max / MLS_CURVE["z_ref"]  # the defaults scale from mls's travel
    # every value is stored as the Python number or bool it was checked as (a numpy bool or
    # float32 given in a nested dict would otherwise stay one: the config must dump to YAML);
    # the upper ends are what a maglev rig's loop can be (a control period of a second is far
    # slower than the ball falls), an episode of a day (the winding's warm-up takes tens of minutes)
    dt = check_number("control_period", cfg.control_period, MIN_CONTROL_PERIOD, 1.0)
    scalars = dict(
        episode_seconds=check_number("episode_seconds", cfg.episode_seconds, 0.0, MAX_EPISODE_SECONDS, lo_open=True),
        integral_time=check_number("integral_time", cfg.integral_time, 1e-6, 1e6),
        integral_band=None if cfg.integral_band is None else check_number("integral_band", cfg.integral_band, 0.0, lo_open=True),
        max_episode_steps=None if cfg.max_episode_steps is None else check_int(
            "max_episode_steps", cfg.max_episode_steps, 1, MAX_EPISODE_STEPS),
    )
    check_bool("randomize", cfg.randomize)
    check_choice("obs_mode", cfg.obs_mode, OBS_MODES)

    s = cfg.sensor
    # a given range is bounded as the current itself (beyond it, a value in mA or a slip)
    i_range = (check_number("sensor.current_range", s.current_range, 0.0, physics.dynamics.MAX_CURRENT, lo_open=True)
               if s.current_range is not None else full_duty_current_range(p, p.R))
    s = dataclasses.replace(
        s, ideal=check_bool("sensor.ideal", s.ideal),
        adc_bits=None if s.adc_bits is None else check_int("sensor.adc_bits", s.adc_bits, 1, 24),
        v_range=check_number("sensor.v_range", s.v_range, 0.01, MAX_SENSOR_VOLTS),
        noise_v=check_number("sensor.noise_v", s.noise_v, 0.0, MAX_SENSOR_VOLTS),
        current_noise=check_number("sensor.current_noise", s.current_noise, 0.0, physics.dynamics.MAX_CURRENT),
        current_range=check_number("sensor.current_range", i_range, 0.0, lo_open=True),
    )

    d = cfg.drive
    d = dataclasses.replace(
        d, ideal=check_bool("drive.ideal", d.ideal), bipolar=bool(d.bipolar),
        pwm_bits=None if d.pwm_bits is None else check_int("drive.pwm_bits", d.pwm_bits, 1, 24),
        delay_steps=check_int("drive.delay_steps", d.delay_steps, 0, 1),
    )

    r = cfg.reference
    check_choice("reference profile", r.profile, REFERENCE_PROFILES)
    span = r.range if r.range is not None else default_reference_range(z_max)
    if isinstance(span, np.ndarray) and span.shape == (2,):
        span = tuple(span.tolist())
    if not (isinstance(span, (tuple, list)) and len(span) == 2):
        raise TypeError(f"reference.range must be a pair (lo, hi) of gaps [m], got {span!r}")
    lo, hi = (check_number("reference.range", x, 0.0, z_max, lo_open=True, hi_open=True) for x in span)
    if lo > hi:
        raise ValueError(f"reference.range must satisfy 0 < lo <= hi < z_max={z_max} m, got {span!r}")
    value = None if r.value is None else check_number("reference.value", r.value, 0.0, z_max, lo_open=True, hi_open=True)
    step_seconds = check_number("reference.step_seconds", r.step_seconds, 0.0, lo_open=True)
    r = dataclasses.replace(r, value=value, step_seconds=step_seconds, range=(lo, hi))
    if r.profile == "steps":  # each member keeps its episode's references
        if value is not None:
            raise ValueError(f"reference.value={value!r} fixes the reference (profile 'fixed'); the 'steps' profile draws a new "
                             f"one from reference.range every step_seconds: give value or profile='steps', not both")
        step_seconds = check_number("reference.step_seconds", step_seconds, 0.0, MAX_EPISODE_SECONDS, lo_open=True)
        if step_seconds < dt:  # a segment lasts whole control periods (rounded), at least one
            raise ValueError(f"reference.step_seconds must be at least one control period ({dt:g} s), got {r.step_seconds!r}")
        segments = dataclasses.replace(cfg, control_period=dt, reference=r, **scalars).segments
        if segments > MAX_SEGMENTS:
            raise ValueError(f"reference.step_seconds={r.step_seconds!r} gives {segments} reference segments in an episode "
                             f"of {cfg.episode_steps * dt:g} s ({cfg.episode_steps} steps); at most {MAX_SEGMENTS} (a longer step_seconds)")

    w = cfg.reward
    w = dataclasses.replace(
        w,
        error_scale=check_number("reward.error_scale", w.error_scale if w.error_scale is not None else 0.002 * k, 0.0, lo_open=True),
        fine_scale=check_number("reward.fine_scale", w.fine_scale if w.fine_scale is not None else 0.0005 * k, 0.0, lo_open=True),
    )
    names = ("error_weight", "fine_weight", "chatter_weight")
    weights = tuple(check_number(f"reward.{n}", getattr(w, n), 0.0) for n in names)
    if sum(weights) > 1.0 + 1e-12:
        given = ", ".join(f"{n}={x:g}" for n, x in zip(names, weights, strict=True))
        raise ValueError(f"reward weights {given} sum to {sum(weights):g}; allowed: each >= 0, summing to <= 1 "
                         "(so that 0 <= r <= 1)")
    w = dataclasses.replace(w, **dict(zip(names, weights, strict=True)))

    ro = cfg.randomization
    if ro.initial_offset is None:
        ro = dataclasses.replace(ro, initial_offset=0.001 * k)
    if cfg.randomize:  # the noise the episodes draw: the sensor's times the largest noise factor
        top = ro.noise_scale[1]
        for name, noise, limit, unit in (("sensor.noise_v", s.noise_v, MAX_SENSOR_VOLTS, "V"),
                                         ("sensor.current_noise", s.current_noise, physics.dynamics.MAX_CURRENT, "A")):
            if noise * top > limit:
                raise ValueError(f"{name} {noise:g} {unit} times randomization.noise_scale's upper end {top:g} draws "
                                 f"{noise * top:g} {unit}; allowed: at most {limit:g} {unit}")

    dist = _disturbances(cfg.disturbances)
    check_disturbances(dist, float(p.m) * float(p.g))
    cfg = dataclasses.replace(
        cfg, control_period=dt, randomize=bool(cfg.randomize), sensor=s, drive=d, reference=r, reward=w,
        randomization=ro, disturbances=dist, **scalars,
    )
    # the plants the episodes can draw: the nominal one, or every corner of the ranges
    plants = corner_plants(p, ro, spec.plant) if cfg.randomize else p
    if cfg.substeps is not None:
        cfg = dataclasses.replace(cfg, substeps=check_int("substeps", cfg.substeps, 1))
    hottest = None
    if "thermal" in spec.plant:
        start = float(np.max(p.effect_params.initial_temperature))
        hottest = start + (ro.winding_warmup[1] if cfg.randomize else 0.0)
        if hottest > TEMPERATURE_RANGE[1]:
            raise ValueError(
                f"the winding's hottest start temperature {hottest:g} C (start_temperature {start:g} C"
                + (f" + randomization.winding_warmup's upper end {ro.winding_warmup[1]:g} K" if cfg.randomize else "")
                + f") is outside the model's range; allowed: {TEMPERATURE_RANGE[0]:g} to {TEMPERATURE_RANGE[1]:g} C"
            )
    if "power_stage" in spec.plant:
        what = (f"a plant the episodes can draw (randomization resistance={ro.resistance:g}, effects={ro.effects:g}: "
                "narrower ranges keep R_s below R)") if cfg.randomize else "the plant"
        physics.params.check_supply_resistance(plants.records(plants.batch_size or 1), what)
    _check_holdable(p, plants, cfg, spec, hottest)
    _check_sensor_ranges(p, plants, cfg, spec)
    full = bool(spec.plant) or two_coil
    effects = spec.plant if full else None
    # at the top of the band of the hottest winding an episode reaches (from its hottest start),
    # where physics.rk4_step checks sub-steps: the coil warming over a long episode keeps
    # |lambda h| within the bounds, and the API takes env.substeps at every state the env reaches
    temperature = None
    if full and hottest is not None:
        reached = _hottest_winding(plants.records(plants.batch_size or 1, spec.plant), hottest,
                                  cfg.episode_steps * dt)
        temperature = physics.dynamics.temperature_band(min(reached, TEMPERATURE_RANGE[1]))
    return dataclasses.replace(cfg, substeps=physics.check_substeps(plants, dt, cfg.substeps, effects, temperature))


def _hottest_winding(plants: np.ndarray, start: float, seconds: float) -> float:
    """The hottest winding temperature [C] an episode of ``seconds`` can reach from the hottest
    start ``start`` [C], over the plant records ``plants`` (``thermal``'s ``C_th dT/dt = H -
    (T - T_amb) / R_th``). The driven windings' heat is at most what the drive's largest voltage
    drives through them, ``H <= S / k(T)`` with ``S = sum u_max^2 / R_20`` and ``k(T) = 1 +
    alpha (T - 20 C)``; so the winding stays below its steady state at that heat, ``(T - T_amb)
    k(T) = R_th S``, or its start, and warms by at most ``(S / k + (T_amb - T_start) / R_th) /
    C_th`` per second, ``k`` at the coolest it can be (the start or the ambient temperature) and
    the air's share only for a winding starting below it (a cold coil in a warm room)."""
    alpha, t_ref = physics.effects.ALPHA_COPPER, physics.effects.T_REF
    u_max = np.maximum(np.abs(physics.params.drive_voltage(plants["E"], plants["u_offset"], plants["u_knee"], 1.0)),
                       np.abs(physics.params.drive_voltage(plants["E"], plants["u_offset"], plants["u_knee"],
                                                           physics.params.lowest_duty(plants["bipolar"]))))
    R = physics.model.resistances_at(plants, np.full(plants.shape[0], t_ref))  # at 20 C: R_20 of each winding
    second = np.divide(1.0, R[:, 1], out=np.zeros(plants.shape[0]), where=plants["driven2"])  # the eddy loop's is not the winding's
    heat = u_max**2 * (1.0 / R[:, 0] + second)
    # the steady state: alpha y^2 + (1 - alpha a) y - (a + R_th S) = 0 in y = T - 20 C, a = T_amb - 20 C
    a = plants["T_amb"] - t_ref
    b = 1.0 - alpha * a
    steady = t_ref + 2.0 * (a + plants["R_th"] * heat) / (b + np.sqrt(b * b + 4.0 * alpha * (a + plants["R_th"] * heat)))
    k_low = 1.0 + alpha * (np.minimum(start, plants["T_amb"]) - t_ref)
    warmed = start + seconds * (heat / k_low + np.maximum(plants["T_amb"] - start, 0.0) / plants["R_th"]) / plants["C_th"]
    return float(np.max(np.minimum(warmed, np.maximum(start, steady))))


def with_file_defaults(kwargs: dict[str, Any], env: dict[str, Any] | None = None) -> dict[str, Any]:
    """The keyword arguments over the ``env`` section of their preset file: a keyword given
    wins; a sub-config given as a dict is merged over the file's dict of the same name.
    ``env``: that section as read before (a run's ``args.yml`` records it), instead of the
    file's now."""
    path = os.fspath(kwargs["preset"])
    defaults = preset_file.read_preset_file(path).env if env is None else env
    allowed = [k for k in VALID_KWARGS if k != "preset"]
    unknown = sorted(set(defaults) - set(allowed), key=str)
    if unknown:
        raise ValueError(f"preset file {path!r}: unknown env key(s) {unknown}; valid: {allowed}")
    out: dict[str, Any] = dict(defaults)
    for key, value in kwargs.items():
        if key in _SUB and isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    out["preset"] = path
    return out


class UnholdableError(ValueError):
    """A plant the episodes can draw cannot hold the lowest reference gap (:func:`_check_holdable`)."""


def _check_holdable(p: physics.PlantParams, plants: physics.PlantParams, cfg: MagLevConfig, spec: EffectSpec,
                    temperature: float | None) -> None:
    """Refuse a configuration in which a plant the episodes can draw cannot hold the lowest
    reference gap at rest within the supply (an unreachable equilibrium); with effects, the
    model with effects, the winding at its hottest start temperature."""
    r = cfg.reference
    fixed = r.profile == "fixed" and (r.value is not None or not cfg.randomize)  # as sample_episodes draws them
    gap = (r.value if r.value is not None else float(p.z_nominal)) if fixed else r.range[0]
    n = plants.batch_size or 1
    if spec.plant or p.second_winding is not None:
        recs = plants.records(n, spec.plant)
        T = np.full(n, recs["T_amb"][0] if temperature is None else temperature)
        duty = rest_duty(recs, np.full(n, gap), T)
    else:
        duty = physics.model.holding_point_at(plants.records(), np.full(n, gap))[:, 1]
    if not np.max(duty) <= 1.0:
        j = int(np.argmax(np.nan_to_num(duty, nan=np.inf)))
        worst = plants.member(j) if plants.batch_size else plants
        # the ranges that draw the plants refused: the corners' (with the effects' that join
        # them) and, with thermal, the warm-up that sets the winding's hottest start
        names = ["mass", "resistance", "inductance", "supply"]
        if any(f in CORNER_FIELDS for f in plant_effect_fields(spec.plant)):
            names.append("effects")
        if temperature is not None:
            names.append("winding_warmup")
        ranges = {n: getattr(cfg.randomization, n) for n in names}
        need = f"duty {np.max(duty):.3g} > 1" if np.isfinite(np.max(duty)) else "a duty that none in [0, 1] gives"
        if temperature is not None:  # R above is the winding's at 20 C; the hold is refused hot
            need += f" with the winding at {temperature:g} C (its hottest start temperature)"
        if "power_stage" in spec.plant:
            limit = float(np.min(np.asarray(p.effect_params.current_limit)))
            need += (f" (with the power stage: a hold whose currents stay within 90 % of its current limit {limit:g} A; "
                     "effects={'power_stage': {'current_limit': ...}} raises it)")
        # randomize=False draws the nominal plant alone: no range to narrow
        fixes = [f"randomization ranges {ranges} narrow enough"] if cfg.randomize else []
        if temperature is not None:
            fixes.append("a lower effects={'thermal': {'start_temperature': ...}}")
        raise UnholdableError(
            f"{'a plant the episodes can draw' if plants.batch_size else 'the plant'} (m={worst.m:.4g} kg, "
            f"R={worst.R:.4g} ohm, E={worst.E:.4g} V, {worst.magnetics}) needs "
            f"{need} to hold the reference gap {gap:g} m: an unreachable equilibrium. "
            # a smaller gap: every law's force falls with the gap, so a farther ball needs more current
            f"Allowed: {' or '.join([*fixes, 'a smaller reference gap'])}, "
            "so that every sampled plant holds it with duty <= 1"
        )


def _check_sensor_ranges(p: physics.PlantParams, plants: physics.PlantParams, cfg: MagLevConfig,
                         spec: EffectSpec) -> None:
    """Refuse a ``sensor.v_range`` or ``sensor.current_range`` at or below what the sensors
    read at rest on a reference the episodes can draw (the readings would sit at the clip,
    and a controller loses the ball): the largest sensor gain times the nominal curve plus
    the largest offset at the lowest and highest references (the curve is monotonic), and
    the largest holding current of the plants ``plants`` (the corners :func:`_check_holdable`
    checks), each at its highest reference (:func:`~maglev_gym.randomization.highest_references`,
    as sample_episodes draws them, the winding at its coolest start)."""
    r, s, ro = cfg.reference, cfg.sensor, cfg.randomization
    n = plants.batch_size or 1
    full = bool(spec.plant) or p.second_winding is not None
    recs = plants.records(n, spec.plant)
    coolest = float(np.min(p.effect_params.initial_temperature))
    if cfg.randomize and "thermal" in spec.plant:
        coolest += ro.winding_warmup[0]
    T = np.full(n, coolest) if full else None
    fixed = r.profile == "fixed" and (r.value is not None or not cfg.randomize)  # as sample_episodes draws them
    lowest = float(r.value if r.value is not None else p.z_nominal) if fixed else r.range[0]
    randomized = cfg.randomize and not s.ideal  # an ideal sensor reads with gain 1 and offset 0
    gain = 1.0 + ro.sensor_gain if randomized else 1.0
    offset = ro.sensor_offset if randomized else 0.0
    sensor = OpticalSensor(float(p.z_max))

    def largest_reading(refs: tuple[float, float]) -> tuple[float, int, list[float]]:
        volts = [abs(sensor.voltage(z)) for z in refs]
        j = int(np.argmax(volts))
        return gain * volts[j] + offset, j, volts

    # bounds first, which the defaults pass: the readings at the range's top (no plant's highest
    # reference lies above it) and a current the drive's largest voltage drives through the
    # coolest winding at rest (no held current exceeds it); the highest references are a root
    # search over every plant (90 ms with every effect on), done only where a bound fails
    u_max = np.maximum(np.abs(physics.params.drive_voltage(recs["E"], recs["u_offset"], recs["u_knee"], 1.0)),
                       np.abs(physics.params.drive_voltage(recs["E"], recs["u_offset"], recs["u_knee"],
                                                           physics.params.lowest_duty(recs["bipolar"]))))
    # (a power stage's supply sag only lowers the coil's voltage, and its limit caps the current)
    i_bound = u_max / physics.model.resistances_at(recs, np.full(n, coolest))[:, 0]
    if "power_stage" in spec.plant:
        i_bound = np.minimum(i_bound, recs["i_limit"])
    if (s.v_range > largest_reading((lowest, lowest if fixed else r.range[1]))[0]
            and s.current_range > float(np.max(i_bound))):
        return
    highest = np.full(n, lowest) if fixed else highest_references(plants, recs, T, r.range[0], r.range[1])
    refs = (lowest, float(np.max(highest)))
    reading, j, volts = largest_reading(refs)
    if not s.v_range > reading:
        raise ValueError(
            f"sensor.v_range={s.v_range:g} V is at or below {reading:.6g} V, the largest sensor reading at rest on a "
            f"reference the episodes can draw ({volts[j]:.6g} V of the curve at {refs[j]:g} m times the largest sensor "
            f"gain {gain:g}, plus the largest offset {offset:g} V): the reading would sit at the ADC's limit; "
            f"allowed: above {reading!r} V (or references nearer the curve's centre"
            # the ranges that set the gain and offset, where they are drawn: those a user widened
            + (f", or narrower randomization.sensor_gain={ro.sensor_gain:g} or sensor_offset={ro.sensor_offset:g} V"
               if randomized and (ro.sensor_gain > 0.0 or ro.sensor_offset > 0.0) else "") + ")")
    if full:
        held = physics.model.rest_state_at(recs, np.ascontiguousarray(highest, dtype=float), T, np.full(n, np.nan))[:, 0]
    else:
        held = physics.model.holding_current_at(recs, np.ascontiguousarray(highest, dtype=float))
    j = int(np.argmax(held))
    if not s.current_range > held[j]:
        raise ValueError(
            f"sensor.current_range={s.current_range:g} A is at or below {held[j]:.6g} A, the current that holds "
            f"{'a plant the episodes can draw' if plants.batch_size else 'the plant'} at rest at its highest "
            f"reference {highest[j]:g} m: the reading would sit at the sense range's limit; allowed: above {float(held[j])!r} A")
