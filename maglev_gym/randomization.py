"""Domain randomisation: per-episode, per-member sampling of plant, sensor, reference, start state.

One sampler serves both envs: :func:`sample_episodes` draws ``n`` episodes at once, always with
the same generator calls in the same order, as :data:`~maglev_gym.envs.records.EPISODE_DTYPE`
records and their reference segments. The envs do not call it per reset: an
:class:`EpisodePool` draws them a block at a time and hands them out in order, one per
single-env reset, ``k`` at a batched autoreset of ``k`` members. The generator is used for
nothing else (each episode's measurement noise comes from its own seed), so a batched env of
one member and the single env see the same episodes from the same seed;
``reset(seed=...)`` empties the pool.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._jit import records
from .checks import check_number
from .physics import PlantParams, model
from .physics.effects import EFFECT_BITS, PLANT_EFFECTS, EffectSpec
from .physics.params import drive_voltage, lowest_duty
from .sensors import MAX_SENSOR_VOLTS

__all__ = [
    "EFFECT_RANDOMIZED",
    "RandomizationConfig",
    "EpisodePool",
    "sample_episodes",
    "highest_references",
    "sampled_plants",
    "start_state",
    "corner_plants",
]

#: relative ranges: each multiplies its nominal value by U(1 - x, 1 + x)
RELATIVE_RANGES = ("mass", "resistance", "inductance", "supply", "sensor_gain", "effects")

#: The effect parameters ``RandomizationConfig.effects`` draws per episode, per effect (the
#: plant's :class:`~maglev_gym.physics.effects.EffectParams` and the sensor's
#: :class:`~maglev_gym.sensors.SensorEffects`; the ambient light's mean offset is drawn
#: ``U(0, 2 x nominal)`` and the flicker's phase ``U(0, 2 pi)`` besides).
EFFECT_RANDOMIZED = {
    "thermal": ("heat_capacity", "thermal_resistance"),
    "eddy": ("eddy_time", "eddy_fraction"),
    "saturation": ("saturation_flux",),
    "drag": ("drag_coefficient",),
    "power_stage": ("current_limit", "supply_resistance", "diode_drop"),
    "sensor_lag": ("lag_time",),
    "ambient_light": ("ambient_drift", "flicker"),
}
#: Effect parameters whose extremes can set the fastest mode or the reach of the drive: the
#: corners of their ranges join :func:`corner_plants`.
CORNER_FIELDS = ("eddy_time", "eddy_fraction", "saturation_flux", "supply_resistance", "current_limit")

#: The headroom every drawn reference keeps: a duty of at most this holds it at rest, and with a
#: power stage its currents stay within this fraction of the current limit (a controller has
#: room to push and to catch the ball).
HEADROOM = 0.9


def _check_range_pair(name: str, value: Any, unit: str) -> tuple[float, float]:
    """``value`` must be a pair ``(lo, hi)`` of finite reals with ``0 <= lo <= hi``: as floats."""
    if isinstance(value, np.ndarray) and value.shape == (2,):
        value = tuple(value.tolist())
    if not (isinstance(value, (tuple, list)) and len(value) == 2):
        raise TypeError(f"randomization.{name} must be a pair (lo, hi){unit}, got {value!r}")
    lo, hi = (check_number(f"randomization.{name}", v, 0.0) for v in value)
    if lo > hi:
        raise ValueError(f"randomization.{name} must be (lo, hi) with 0 <= lo <= hi, got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class RandomizationConfig:
    """Ranges of the per-episode randomisation (``randomize=True``).

    Relative ranges ``x`` multiply the nominal value by ``U(1 - x, 1 + x)``.

    Attributes:
        mass: ball mass ``m``.
        resistance: circuit resistance ``R`` (a two-coil plant: winding 1's; winding 2's ``R2`` stays nominal).
        inductance: every field of the magnetic law (e.g. ``L_inf, L0, a`` of mls;
            ``L, K`` of textbook), each with its own factor.
        supply: supply voltage ``E``.
        sensor_gain: optical sensor gain (nominal 1).
        sensor_offset: optical sensor offset ``U(-x, x)`` [V].
        noise_scale: noise standard deviations (sensor and current) times ``U(lo, hi)``.
        initial_offset: start gap = reference + ``U(-x, x)``; ``None``: 1 mm times
            ``z_max / 20 mm``.
        effects: the effects' parameters (:data:`EFFECT_RANDOMIZED`, of the effects switched
            on), each times its own ``U(1 - x, 1 + x)``.
        winding_warmup: with ``thermal``, the winding starts ``U(lo, hi)`` kelvin above its
            nominal start temperature (a coil that has been running).

    Ranges that let a sampled plant fail to hold the operating range are refused when the
    env is made (see ``maglev_gym.envs.config.make_config``).
    """

    mass: float = 0.15
    resistance: float = 0.15
    inductance: float = 0.15
    supply: float = 0.15
    sensor_gain: float = 0.05
    sensor_offset: float = 0.05
    noise_scale: tuple[float, float] = (0.5, 1.5)
    initial_offset: float | None = None
    effects: float = 0.2
    winding_warmup: tuple[float, float] = (0.0, 30.0)

    def __post_init__(self) -> None:
        # each value kept as the Python float it was checked as (a numpy one would not dump to YAML)
        for name in RELATIVE_RANGES:  # a relative range
            object.__setattr__(self, name, check_number(f"randomization.{name}", getattr(self, name), 0.0, 1.0, hi_open=True))
        object.__setattr__(self, "sensor_offset", check_number("randomization.sensor_offset", self.sensor_offset, 0.0,
                                                                  MAX_SENSOR_VOLTS))  # [V]
        object.__setattr__(self, "noise_scale", _check_range_pair("noise_scale", self.noise_scale, ""))
        if self.initial_offset is not None:  # [m]
            object.__setattr__(self, "initial_offset", check_number("randomization.initial_offset", self.initial_offset, 0.0))
        object.__setattr__(self, "winding_warmup", _check_range_pair("winding_warmup", self.winding_warmup, " of kelvin"))


def _law_names(p: PlantParams) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(p.magnetics))


def plant_effect_fields(names: Any) -> list[str]:
    """The :class:`~maglev_gym.physics.effects.EffectParams` fields randomised for the plant
    effects ``names``, in a fixed order."""
    return [f for name in PLANT_EFFECTS if name in names for f in EFFECT_RANDOMIZED[name]]


def sampled_plants(nominal: PlantParams, factors: np.ndarray, effect_factors: np.ndarray | None = None,
                   effect_fields: tuple[str, ...] | list[str] = ()) -> PlantParams:
    """The batch of plants ``nominal`` times ``factors`` (rows ``m, R, E`` and the law's
    fields) and, for ``effect_fields``, its effect parameters times ``effect_factors``."""
    names = _law_names(nominal)
    law = nominal.magnetics
    law_values = {name: getattr(law, name) * factors[3 + j] for j, name in enumerate(names)}
    changes: dict[str, Any] = {}
    if effect_fields:
        ep = nominal.effect_params
        values = {f: getattr(ep, f) * effect_factors[j] for j, f in enumerate(effect_fields)}
        if "eddy_fraction" in values:
            values["eddy_fraction"] = np.clip(values["eddy_fraction"], 1e-3, 0.99)
        changes["effect_params"] = ep.replace(**values)
    return dataclasses.replace(
        nominal, m=nominal.m * factors[0], R=nominal.R * factors[1], E=nominal.E * factors[2],
        magnetics=law.replace(**law_values), **changes,
    )


def corner_plants(nominal: PlantParams, cfg: RandomizationConfig, effects: Any = ()) -> PlantParams:
    """The plants at every corner of the randomisation box (and the nominal one), a batch;
    with the plant effects ``effects`` the ranges of their parameters that set the fastest
    mode or the drive's reach (:data:`CORNER_FIELDS`) join the box."""
    fields = [f for f in plant_effect_fields(effects) if f in CORNER_FIELDS]
    widths = [cfg.mass, cfg.resistance, cfg.supply] + [cfg.inductance] * len(_law_names(nominal)) + [cfg.effects] * len(fields)
    corners = np.array([np.ones(len(widths))] + [
        1.0 + np.array(signs) * widths for signs in itertools.product((-1.0, 1.0), repeat=len(widths))
    ]).T
    k = 3 + len(_law_names(nominal))
    return sampled_plants(nominal, corners[:k], corners[k:], fields)


def start_state(plants: np.ndarray, z_max: float, start_offset: np.ndarray, reference: np.ndarray,
                temperature: np.ndarray | None = None, margin: float = 0.05) -> tuple[np.ndarray, ...]:
    """Start ``(z0, v0, i0, w0)`` at ``reference + start_offset`` (within ``margin`` of the
    travel's ends, as fractions of it: a drawn offset does not start the ball at a stop), at
    rest, carrying the current that holds the ball there, and the duty of that current.
    Plants with effects or two windings (``temperature``: the winding's [C]) return
    ``(z0, v0, i0, w0, i2_0, w2_0)``, the rest state of the model with effects."""
    z0 = np.clip(np.asarray(reference, dtype=float) + start_offset, margin * z_max, (1.0 - margin) * z_max)
    if temperature is not None:
        i0, i2, w0, w2 = rest_states(plants, z0, temperature)
        return z0, np.zeros_like(z0), i0, w0, i2, w2
    i0 = model.holding_current_at(plants, np.ascontiguousarray(z0))
    # clipped to the drive's own range: a bipolar drive whose offset exceeds the hold's volts
    # holds the ball at a negative duty (the path with effects above clips the same way)
    w0 = np.clip(model.duties_at(plants, i0, np.zeros_like(i0), np.zeros_like(i0))[:, 0],
                 lowest_duty(plants["bipolar"]), 1.0)  # no thermal here
    return z0, np.zeros_like(z0), i0, w0


def rest_states(plants: np.ndarray, z: np.ndarray, temperature: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(i1, i2, w1, w2)`` at rest at gaps ``z`` for plant records with effects (two-coil:
    both windings at one duty), the duties clipped to the drive's range and a hold out of
    reach at full duty's currents."""
    n = plants.shape[0]
    rest = model.rest_state_at(plants, np.ascontiguousarray(np.broadcast_to(z, (n,)), dtype=float),
                               np.ascontiguousarray(np.broadcast_to(temperature, (n,)), dtype=float), np.full(n, np.nan))
    w_min = lowest_duty(plants["bipolar"])
    i1, i2 = np.nan_to_num(rest[:, 0], nan=0.0), rest[:, 1]
    # a hold that needs more than the drive's current limit (power_stage) starts at the limit,
    # not past it: the limit holds a current it finds above it, it does not bring it down
    cap = np.where((plants["effects"] & EFFECT_BITS["power_stage"]) != 0, plants["i_limit"], np.inf)
    i1, i2 = np.clip(i1, -cap, cap), np.clip(i2, -cap, cap)
    w1 = np.clip(np.nan_to_num(rest[:, 2], nan=1.0, posinf=1.0), w_min, 1.0)
    w2 = np.clip(np.nan_to_num(rest[:, 3], nan=1.0, posinf=1.0), w_min, 1.0) * plants["driven2"]
    return i1, i2, w1, w2


def rest_duty(plants: np.ndarray, z: np.ndarray, temperature: np.ndarray, margin: float = 1.0) -> np.ndarray:
    """The duty (winding 1's) that holds the ball at rest at ``z``, unclipped: inf where no
    duty does, or where (``power_stage``) a winding's current would exceed ``margin`` times
    the drive's current limit."""
    n = plants.shape[0]
    rest = model.rest_state_at(plants, np.ascontiguousarray(np.broadcast_to(z, (n,)), dtype=float),
                               np.ascontiguousarray(np.broadcast_to(temperature, (n,)), dtype=float), np.full(n, np.nan))
    reach = np.isfinite(rest[:, 0])
    limited = (plants["effects"] & EFFECT_BITS["power_stage"]) != 0
    reach &= ~limited | (np.maximum(rest[:, 0], rest[:, 1]) <= margin * plants["i_limit"])
    return np.where(reach, rest[:, 2], np.inf)


def gap_for_duty(plants: np.ndarray, duty: float, temperature: np.ndarray, lo: float, hi: float,
                 margin: float = 1.0) -> np.ndarray:
    """Per member, the largest gap in ``[lo, hi]`` that ``duty`` holds at rest with the
    currents within ``margin`` of the limit (bisection on :func:`rest_duty`, which grows
    with the gap); ``lo`` where even ``lo`` needs more."""
    n = plants.shape[0]
    a, b = np.full(n, float(lo)), np.full(n, float(hi))
    top_ok = rest_duty(plants, b, temperature, margin) <= duty
    for _ in range(40):
        mid = 0.5 * (a + b)
        ok = rest_duty(plants, mid, temperature, margin) <= duty
        a, b = np.where(ok, mid, a), np.where(ok, b, mid)
    return np.where(top_ok, hi, a)


def highest_references(batch: PlantParams, plants: np.ndarray, temperature: np.ndarray | None, lo: float,
                       hi: float) -> np.ndarray:
    """Per member, the highest reference [m] drawn from ``[lo, hi]``: ``hi`` capped at the gap
    that duty :data:`HEADROOM` holds at rest (with a power stage, also with the currents
    within that fraction of its limit), at least ``lo``. ``batch``: the plants
    (:class:`~maglev_gym.physics.PlantParams`), ``plants`` their records; ``temperature``
    [C]: the winding's, per member, for the model with effects (``None``: the plain model)."""
    if temperature is not None:  # the model with effects or two windings
        z_cap = gap_for_duty(plants, HEADROOM, temperature, lo, hi, margin=HEADROOM)
    else:
        # the gap that duty HEADROOM holds: k_f(z) = -m g / i^2 with i = u(HEADROOM) / R
        i_cap = np.maximum(drive_voltage(plants["E"], plants["u_offset"], plants["u_knee"], HEADROOM), 1e-12) / plants["R"]
        with np.errstate(all="ignore"):
            z_cap = np.asarray(batch.magnetics.gap_for_force_coefficient(-plants["m"] * plants["g"] / (i_cap * i_cap)), dtype=float)
        z_cap = np.where(np.isfinite(z_cap), z_cap, hi)
    return np.maximum(np.minimum(hi, z_cap), lo)


def sample_episodes(
    rng: np.random.Generator,
    n: int,
    nominal: PlantParams,
    cfg: RandomizationConfig,
    randomize: bool,
    *,
    reference_range: tuple[float, float],
    reference_value: float | None,
    segments: int,
    steps_profile: bool = False,
    noise_v: float,
    noise_i: float,
    initial_offset: float,
    ideal_sensor: bool,
    substeps: int,
    episode_dtype: np.dtype,
    effects: EffectSpec | None = None,
    sensor_effects: Any = None,
    into: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``n`` episodes: ``(episodes, references)`` of shapes ``(n,)`` and ``(n, segments)``.

    References are uniform in ``reference_range`` but capped, per member, at the gap that duty
    :data:`HEADROOM` (0.9) holds on that member's plant (so every reference can be held with
    some headroom; with a power stage, also with the currents at most 90 % of its limit).
    With ``randomize=False`` the plant and sensor are nominal, the fixed profile's reference is
    ``reference_value`` (or the preset's nominal gap; the ``steps_profile`` draws its
    ``segments`` references from the range either way, one segment too), and
    the ball starts at rest at the reference. The same generator
    calls are made either way. ``substeps`` is each episode's RK4 sub-steps per control period.

    ``effects`` (an :class:`~maglev_gym.physics.effects.EffectSpec`) switches effects on:
    their parameters are drawn (``cfg.effects``, ``cfg.winding_warmup``) with one more
    generator call after the others, ``sensor_effects``
    (:class:`~maglev_gym.sensors.SensorEffects`) holds the measurement effects' nominal
    values, and a plant with effects or two windings starts in the rest state of the model
    with effects.

    ``into``: ``n`` zeroed records of ``episode_dtype`` to fill (a view: the tail of an
    :class:`EpisodePool`'s buffer) instead of a new array; it is the returned episodes.
    """
    effects = effects or EffectSpec()
    k = 3 + len(_law_names(nominal))
    u = rng.uniform(-1.0, 1.0, size=(k + 5 + segments, n))
    seeds = rng.integers(0, 2**64, size=n, dtype=np.uint64, endpoint=False)
    fields = plant_effect_fields(effects.plant)
    full = bool(effects.plant) or nominal.second_winding is not None
    # the effects' rows: their plant fields, the warm-up, the lag, the ambient offset and drift,
    # the flicker and its phase, and one unused row that stays drawn (the generator's later
    # draws, and so every seeded run, depend on it)
    ue = rng.uniform(-1.0, 1.0, size=(len(fields) + 7, n)) if effects else None
    out = records(np.zeros(n, episode_dtype)) if into is None else into
    if randomize:
        widths = np.array([cfg.mass, cfg.resistance, cfg.supply] + [cfg.inductance] * (k - 3))
        batch = sampled_plants(nominal, 1.0 + widths[:, None] * u[:k], 1.0 + cfg.effects * ue[: len(fields)] if fields else None,
                               fields)
        lo, hi = cfg.noise_scale
        gain = 1.0 + cfg.sensor_gain * u[k]
        offset = cfg.sensor_offset * u[k + 1]
        nv = noise_v * (lo + (hi - lo) * 0.5 * (u[k + 2] + 1.0))
        ni = noise_i * (lo + (hi - lo) * 0.5 * (u[k + 3] + 1.0))
        start_offset = initial_offset * u[k + 4]
    else:
        batch = sampled_plants(nominal, np.ones((k, n)), np.ones((len(fields), n)) if fields else None, fields)
        gain, offset, nv, ni, start_offset = np.ones(n), np.zeros(n), np.full(n, noise_v), np.full(n, noise_i), np.zeros(n)
    if ideal_sensor:
        gain, offset, nv = np.ones(n), np.zeros(n), np.zeros(n)
    plants = batch.records(None if batch.batch_size else n, effects.plant)
    T0 = None
    if full:
        T0 = np.broadcast_to(np.asarray(nominal.effect_params.initial_temperature, dtype=float), (n,)).copy()
        if randomize and "thermal" in effects:
            w_lo, w_hi = cfg.winding_warmup
            T0 = T0 + w_lo + (w_hi - w_lo) * 0.5 * (ue[len(fields)] + 1.0)
    lo, hi = reference_range
    hi_member = highest_references(batch, plants, T0, lo, hi)
    refs = (lo + (hi_member - lo) * 0.5 * (u[k + 5 :] + 1.0)).T
    # a steps profile draws even one segment (a step_seconds at or past the episode's length):
    # a sweep of step_seconds at randomize=False would otherwise jump to the nominal gap there
    if not steps_profile and segments == 1 and (reference_value is not None or not randomize):
        refs = np.full((n, 1), float(nominal.z_nominal if reference_value is None else reference_value))
    _copy_records(out["plant"], plants)
    out["sensor_gain"], out["sensor_offset"], out["noise_v"], out["noise_i"] = gain, offset, nv, ni
    out["start_offset"] = start_offset
    if full:
        z0, v0, i0, w0, i2, w2 = start_state(plants, float(nominal.z_max), start_offset, refs[:, 0], T0)
        out["i2_0"], out["w2_0"], out["T0"] = i2, w2, T0
    else:
        z0, v0, i0, w0 = start_state(plants, float(nominal.z_max), start_offset, refs[:, 0])
        out["T0"] = nominal.effect_params.initial_temperature
    out["z0"], out["v0"], out["i0"], out["w0"] = z0, v0, i0, w0
    if sensor_effects is not None and effects.measurement:
        se = sensor_effects
        j = len(fields) + 1
        draw = (lambda row: 1.0 + cfg.effects * ue[row]) if randomize else (lambda row: np.ones(n))
        out["lag_time"] = se.lag_time * draw(j)
        out["ambient_offset"] = se.ambient_offset * ((ue[j + 1] + 1.0) if randomize else 1.0)
        out["ambient_drift"] = se.ambient_drift * draw(j + 2)
        out["ambient_time"] = se.ambient_time
        out["flicker"] = se.flicker * draw(j + 3)
        out["flicker_phase"] = np.pi * (ue[j + 4] + 1.0) if randomize else 0.0
    out["seed"] = seeds
    out["substeps"] = substeps
    return out, np.ascontiguousarray(refs)


def _copy_records(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[...] = src`` for record arrays of one dtype (``dst`` may be a field of a larger
    record, strided), copied as raw bytes (numpy copies structured records field by field)."""
    raw = np.dtype((np.void, src.dtype.itemsize))
    dst.view(raw)[...] = src.view(raw)


class EpisodePool:
    """Episodes drawn a block at a time by ``draw(rng, block, into=...) -> (episodes,
    references)`` (``into``: ``block`` zeroed records of ``dtype`` to fill, as
    :func:`sample_episodes` does), handed out in order.

    The first draw after :meth:`clear` draws ``block`` episodes, each later one twice the
    last, up to ``refill`` (default ``block``): a reset stays quick, a short run draws at most
    about twice the episodes it plays, and a long run spreads the
    sampler's fixed cost per call, whatever its size, over ``refill`` episodes.
    :meth:`take` gives the next ``k`` episodes (copies, for a reset); the batched env's
    autoreset reads :attr:`episodes` and :attr:`references` from :attr:`cursor` on, in the
    compiled step, until they run out; :meth:`reserve` then refills. Either way the pool
    refills with one ``draw`` call when it runs out (what is left comes first), so the single
    env and a batched env of one member make the same generator calls.
    :meth:`clear` (at ``reset(seed=...)``) drops what is left.
    """

    def __init__(self, draw: Any, dtype: np.dtype, block: int, refill: int | None = None) -> None:
        self._draw = draw
        self.dtype = np.dtype(dtype)
        self.block = int(block)
        self.refill = self.block if refill is None else int(refill)
        self.cursor = np.zeros(1, np.int64)  #: next episode's index (the compiled autoreset advances it)
        self.clear()

    def clear(self) -> None:
        """Empty the pool: the next :meth:`reserve` draws a new block (a reset with a seed)."""
        self.episodes: np.ndarray | None = None
        self.references: np.ndarray | None = None
        self.cursor[0] = 0
        self._next_block = self.block  # the next draw's size; doubles up to refill

    def left(self) -> int:
        """How many drawn episodes the pool still holds."""
        return 0 if self.episodes is None else self.episodes.shape[0] - int(self.cursor[0])

    def reserve(self, rng: np.random.Generator, k: int) -> None:
        """Draw blocks until at least ``k`` episodes are left."""
        while self.left() < k:
            left, j = self.left(), int(self.cursor[0])
            block = self._next_block
            self._next_block = min(2 * block, self.refill)  # (a refill below the block: the refill at once)
            # what is left first, the new block drawn straight into the buffer behind it; a
            # buffer used up is zeroed and drawn into again (a new one's pages fault on first
            # touch)
            if left == 0 and self.episodes is not None and self.episodes.shape[0] == block:
                episodes = self.episodes
                episodes.view(np.uint8)[...] = 0
            else:
                episodes = records(np.zeros(left + block, self.dtype))
            if left:
                _copy_records(episodes[:left], self.episodes[j:])
            _, refs = self._draw(rng, block, into=episodes[left:])
            if left:
                refs = np.concatenate([self.references[j:], refs])
            self.episodes, self.references = episodes, np.ascontiguousarray(refs)
            self.cursor[0] = 0

    def take(self, rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``k`` episodes and their references (copies)."""
        self.reserve(rng, k)
        j = int(self.cursor[0])
        self.cursor[0] = j + k
        return self.episodes[j : j + k].copy(), self.references[j : j + k].copy()
