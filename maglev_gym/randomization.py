"""Domain randomisation: per-episode, per-member sampling of plant, sensor, reference, start state.

One sampler serves both envs: :func:`sample_episodes` draws ``n`` episodes at once, always with
the same generator calls in the same order (one ``uniform`` block of shape ``(rows, n)`` and one
``standard_normal`` block of shape ``(2, n)`` for the first observation's noise). The envs do not
call it per reset: an :class:`EpisodePool` draws ``block`` episodes at a time (256 for the
single env and a batched env of up to 256 members, ``num_envs`` above) and hands them out in
order, one per single-env reset, ``k`` at a batched autoreset of ``k`` members. Both envs refill
at the same moment (when a reset needs more than is left), so a batched env of one member and the
single env draw the same numbers from the same seed; ``reset(seed=...)`` empties the pool.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from .physics import PlantParams
from .physics.dynamics import fast_clip

__all__ = [
    "RandomizationConfig",
    "EpisodeSample",
    "EpisodePool",
    "sample_episodes",
    "hold_state",
    "hold_start",
    "fast_params",
]


@dataclass(frozen=True)
class RandomizationConfig:
    """Ranges of the per-episode randomisation (``randomize=True``).

    Relative ranges ``x`` multiply the nominal value by ``U(1 - x, 1 + x)``.

    Attributes:
        mass: ball mass ``m``.
        resistance: circuit resistance ``R``.
        inductance: every field of the magnetic law (e.g. ``L_inf, L0, a`` of mls;
            ``L, K`` of textbook), each with its own factor.
        supply: supply voltage ``E``.
        sensor_gain: optical sensor gain (nominal 1).
        sensor_offset: optical sensor offset ``U(-x, x)`` [V].
        noise_scale: noise standard deviations (sensor and current) times ``U(lo, hi)``.
        initial_offset: start gap = reference + ``U(-x, x)``; ``None``: 1 mm times
            ``z_max / 20 mm``.
    """

    mass: float = 0.15
    resistance: float = 0.15
    inductance: float = 0.15
    supply: float = 0.15
    sensor_gain: float = 0.05
    sensor_offset: float = 0.05
    noise_scale: tuple[float, float] = (0.5, 1.5)
    initial_offset: float | None = None

    def __post_init__(self) -> None:
        for name in ("mass", "resistance", "inductance", "supply", "sensor_gain"):
            x = getattr(self, name)
            if not (isinstance(x, (int, float)) and np.isfinite(x) and 0.0 <= x < 1.0):
                raise ValueError(f"randomization.{name} must be a relative range in [0, 1), got {x!r}")
        if not (np.isfinite(self.sensor_offset) and self.sensor_offset >= 0):
            raise ValueError(f"randomization.sensor_offset must be >= 0 V, got {self.sensor_offset!r}")
        lo, hi = self.noise_scale
        if not (0.0 <= lo <= hi and np.isfinite(hi)):
            raise ValueError(f"randomization.noise_scale must be (lo, hi) with 0 <= lo <= hi, got {self.noise_scale!r}")
        if self.initial_offset is not None and not (np.isfinite(self.initial_offset) and self.initial_offset >= 0):
            raise ValueError(f"randomization.initial_offset must be >= 0 m, got {self.initial_offset!r}")


@dataclass
class EpisodeSample:
    """What one reset draws for ``n`` members (arrays of shape ``(n,)`` unless noted)."""

    plant: dict[str, np.ndarray]  #: m, R, E and the law's fields
    sensor_gain: np.ndarray
    sensor_offset: np.ndarray  #: [V]
    noise_v: np.ndarray  #: sensor noise std [V]
    noise_i: np.ndarray  #: current noise std [A]
    references: np.ndarray  #: (segments, n) reference gaps [m]
    z0: np.ndarray
    v0: np.ndarray
    i0: np.ndarray
    w0: np.ndarray  #: duty that holds the start state (the "previous action" at reset)
    obs_noise: np.ndarray  #: (2, n) standard normal draws for the first observation
    start_offset: np.ndarray  #: start gap minus the first reference (before clipping) [m]
    law: Any = None  #: the sampled magnetic law (arrays)
    g: float = 9.81
    z_max: float = 0.02


def hold_state(s: EpisodeSample, reference: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Start state ``(z0, v0, i0, w0)`` at ``reference + start_offset``, at rest, with the current
    that holds the ball there (the equilibrium current of the start gap) and its duty."""
    return hold_start(s.law, s.plant["m"], s.plant["R"], s.plant["E"], s.g, s.z_max, s.start_offset, reference)


def hold_start(
    law: Any, m: Any, R: Any, E: Any, g: float, z_max: float, start_offset: Any, reference: Any  # noqa: N803
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`hold_state` from the plant values themselves (arrays of one shape)."""
    z0 = fast_clip(np.asarray(reference, dtype=float) + start_offset, 0.05 * z_max, 0.95 * z_max)
    _, k_f, _ = law.coefficients(z0, np)
    i0 = np.sqrt(m * g / -np.asarray(k_f))
    w0 = fast_clip(i0 * R / E, 0.0, 1.0)
    return z0, np.zeros_like(z0), i0, w0


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _field_names(cls: type) -> tuple[str, ...]:
    names = _FIELD_NAMES.get(cls)
    if names is None:
        names = _FIELD_NAMES[cls] = tuple(f.name for f in dataclasses.fields(cls))
    return names


def fast_law(template: Any, values: dict[str, Any]) -> Any:
    """The magnetic law ``template`` with fields from ``values``, without re-validation."""
    law = object.__new__(type(template))
    d, t = law.__dict__, template.__dict__
    for name in _field_names(type(template)):
        d[name] = values[name] if name in values else t[name]
    return law


def fast_params(template: PlantParams, values: dict[str, Any]) -> PlantParams:
    """``template`` with numeric and law fields set from ``values``, without re-validation.

    For the envs' inner loops (``PlantParams.replace`` validates every field, ~70 us at 4096
    members). Only for values that are valid by construction (positive factors of a valid
    nominal plant). A new object every call: cached derived values (``inv_m``, the kernels
    of :func:`~maglev_gym.physics.dynamics.kernel`) start fresh.
    """
    p = object.__new__(PlantParams)
    d, t = p.__dict__, template.__dict__
    for name in _field_names(PlantParams):
        d[name] = values[name] if name in values else t[name]
    d["magnetics"] = fast_law(template.magnetics, values)
    return p


class EpisodePool:
    """Episodes drawn ``block`` at a time by ``draw(rng, block)`` (a ``(rows, block)`` float
    array, one column per episode), handed out in order.

    :meth:`take` gives the next ``k`` columns (the batched env), :meth:`take_one` the next
    column as a list of floats (the single env); either refills with one ``draw`` call when
    the pool runs out, so both make the same generator calls at the same moments.
    :meth:`clear` (at ``reset(seed=...)``) drops what is left.
    """

    def __init__(self, draw: Any, block: int) -> None:
        self._draw = draw
        self.block = int(block)
        self.clear()

    def clear(self) -> None:
        self._buf: np.ndarray | None = None
        self._rows: list[list[float]] | None = None
        self._pos = self.block

    def _refill(self, rng: np.random.Generator) -> None:
        self._buf = np.asarray(self._draw(rng, self.block), dtype=float)
        self._buf.flags.writeable = False
        self._rows = None
        self._pos = 0

    def take(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """The next ``k`` episodes, ``(rows, k)``: a read-only view into the pool when they lie
        in one block (copy it before changing it)."""
        parts = []
        while k > 0:
            if self._pos == self.block:
                self._refill(rng)
            j = self._pos
            m = min(k, self.block - j)
            parts.append(self._buf[:, j : j + m])
            self._pos = j + m
            k -= m
        if len(parts) == 1:
            return parts[0]
        out = np.concatenate(parts, axis=1)
        out.flags.writeable = False
        return out

    def take_one(self, rng: np.random.Generator) -> list[float]:
        """The next episode as a list of floats (one per row)."""
        j = self._pos
        if j == self.block:
            self._refill(rng)
            j = 0
        rows = self._rows
        if rows is None:
            rows = self._rows = self._buf.T.tolist()
        self._pos = j + 1
        return rows[j]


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
    noise_v: float,
    noise_i: float,
    initial_offset: float,
    ideal_sensor: bool,
) -> EpisodeSample:
    """Draw ``n`` episodes' plants, sensor errors, references and start states.

    References are uniform in ``reference_range`` but capped, per member, at the gap that duty
    0.9 holds on that member's plant (so every reference can be held with some headroom).
    With ``randomize=False`` the plant and sensor are nominal, the reference is
    ``reference_value`` (or the preset's nominal gap) unless there are several segments (the
    ``"steps"`` profile), and the ball starts at rest at the reference. The same generator
    calls are made either way.
    """
    law = nominal.magnetics
    law_names = _field_names(type(law))
    rows = 3 + len(law_names) + 5 + segments
    u = rng.uniform(-1.0, 1.0, size=(rows, n))
    obs_noise = rng.standard_normal((2, n))
    k = 3 + len(law_names)
    nom = np.array([nominal.m, nominal.R, nominal.E] + [getattr(law, name) for name in law_names], dtype=float)
    j = k
    if randomize:
        # every relative factor in one buffer, rows m, R, E, law fields: nom (1 + wid u), in place
        wid = np.array([cfg.mass, cfg.resistance, cfg.supply] + [cfg.inductance] * len(law_names))
        vals = wid[:, None] * u[:k]
        vals += 1.0
        vals *= nom[:, None]
        lo, hi = cfg.noise_scale
        gain = 1.0 + cfg.sensor_gain * u[j]
        offset = cfg.sensor_offset * u[j + 1]
        noise = np.array([[noise_v], [noise_i]]) * (lo + (hi - lo) * 0.5 * (u[j + 2 : j + 4] + 1.0))
        nv, ni = noise[0], noise[1]
        start_off = initial_offset * u[j + 4]
    else:
        one = np.ones(n)
        vals = nom[:, None] * np.ones((k, n))
        gain, offset = one.copy(), 0.0 * one
        nv, ni = noise_v * one, noise_i * one
        start_off = 0.0 * one
    plant = dict(zip(["m", "R", "E", *law_names], vals, strict=True))
    if ideal_sensor:
        one = np.ones(n)
        gain, offset, nv = one.copy(), 0.0 * one, 0.0 * one
    j = rows - segments
    lo, hi = reference_range
    law_n = fast_law(law, plant)
    # gap that duty 0.9 holds: k_f(z) = -m g / i^2 with i = 0.9 E / R
    i_cap = 0.9 * plant["E"] / plant["R"]
    with np.errstate(all="ignore"):
        z_cap = np.asarray(law_n.gap_for_force_coefficient(-plant["m"] * nominal.g / (i_cap * i_cap)), dtype=float)
    z_cap = np.where(np.isfinite(z_cap), z_cap, hi)
    hi_n = np.maximum(np.minimum(hi, z_cap), lo)
    refs = lo + (hi_n - lo) * 0.5 * (u[j:] + 1.0)
    if segments == 1 and (reference_value is not None or not randomize):
        value = nominal.z_nominal if reference_value is None else reference_value
        refs = np.full((1, n), float(value))
    out = EpisodeSample(
        plant=plant,
        sensor_gain=gain,
        sensor_offset=offset,
        noise_v=nv,
        noise_i=ni,
        references=refs,
        z0=refs[0],
        v0=np.zeros(n),
        i0=refs[0],
        w0=refs[0],
        obs_noise=obs_noise,
        start_offset=start_off,
        law=law_n,
        g=float(nominal.g),
        z_max=float(nominal.z_max),
    )
    out.z0, out.v0, out.i0, out.w0 = hold_state(out, refs[0])
    return out
