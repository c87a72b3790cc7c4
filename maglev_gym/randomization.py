"""Domain randomisation: per-episode, per-member sampling of plant, sensor, reference, start state.

One sampler serves both envs: :func:`sample_episodes` draws ``n`` episodes at once, always with
the same generator calls in the same order, as :data:`~maglev_gym.envs.records.EPISODE_DTYPE`
records and their reference segments. The envs do not call it per reset: an
:class:`EpisodePool` draws ``block`` episodes at a time and hands them out in order, one per
single-env reset, ``k`` at a batched autoreset of ``k`` members. The generator is used for
nothing else (each episode's measurement noise comes from its own seed), so a batched env of
one member and the single env see the same episodes from the same seed;
``reset(seed=...)`` empties the pool.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .physics import PlantParams, model

__all__ = [
    "RandomizationConfig",
    "EpisodePool",
    "sample_episodes",
    "sampled_plants",
    "start_state",
    "corner_plants",
]

#: relative ranges: each multiplies its nominal value by U(1 - x, 1 + x)
RELATIVE_RANGES = ("mass", "resistance", "inductance", "supply", "sensor_gain")


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    return float(value)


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

    def __post_init__(self) -> None:
        for name in RELATIVE_RANGES:
            x = _real(f"randomization.{name}", getattr(self, name))
            if not (math.isfinite(x) and 0.0 <= x < 1.0):
                raise ValueError(f"randomization.{name} must be a relative range in [0, 1), got {x!r}")
        x = _real("randomization.sensor_offset", self.sensor_offset)
        if not (math.isfinite(x) and x >= 0):
            raise ValueError(f"randomization.sensor_offset must be a finite voltage >= 0 V, got {x!r}")
        scale = self.noise_scale
        if not (isinstance(scale, (tuple, list)) and len(scale) == 2):
            raise TypeError(f"randomization.noise_scale must be a pair (lo, hi), got {scale!r}")
        lo, hi = (_real("randomization.noise_scale", v) for v in scale)
        if not (0.0 <= lo <= hi and math.isfinite(hi)):
            raise ValueError(f"randomization.noise_scale must be (lo, hi) with 0 <= lo <= hi, got {scale!r}")
        if self.initial_offset is not None:
            x = _real("randomization.initial_offset", self.initial_offset)
            if not (math.isfinite(x) and x >= 0):
                raise ValueError(f"randomization.initial_offset must be a finite gap >= 0 m, got {x!r}")


def _law_names(p: PlantParams) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(p.magnetics))


def sampled_plants(nominal: PlantParams, factors: np.ndarray) -> PlantParams:
    """The batch of plants ``nominal`` times ``factors`` (rows ``m, R, E`` and the law's fields)."""
    names = _law_names(nominal)
    law = nominal.magnetics
    law_values = {name: getattr(law, name) * factors[3 + j] for j, name in enumerate(names)}
    return dataclasses.replace(
        nominal, m=nominal.m * factors[0], R=nominal.R * factors[1], E=nominal.E * factors[2],
        magnetics=law.replace(**law_values),
    )


def corner_plants(nominal: PlantParams, cfg: RandomizationConfig) -> PlantParams:
    """The plants at every corner of the randomisation box (and the nominal one), a batch."""
    widths = [cfg.mass, cfg.resistance, cfg.supply] + [cfg.inductance] * len(_law_names(nominal))
    corners = [np.ones(len(widths))] + [
        1.0 + np.array(signs) * widths for signs in itertools.product((-1.0, 1.0), repeat=len(widths))
    ]
    return sampled_plants(nominal, np.array(corners).T)


def start_state(plants: np.ndarray, z_max: float, start_offset: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, ...]:
    """Start ``(z0, v0, i0, w0)`` at ``reference + start_offset`` (within 5-95 % of the travel),
    at rest, carrying the current that holds the ball there, and the duty of that current."""
    z0 = np.clip(np.asarray(reference, dtype=float) + start_offset, 0.05 * z_max, 0.95 * z_max)
    i0 = model.holding_current_at(plants, np.ascontiguousarray(z0))
    w0 = np.clip((i0 * plants["R"] - plants["u_offset"]) / plants["E"], 0.0, 1.0)
    return z0, np.zeros_like(z0), i0, w0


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
    substeps: int,
    episode_dtype: np.dtype,
) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``n`` episodes: ``(episodes, references)`` of shapes ``(n,)`` and ``(n, segments)``.

    References are uniform in ``reference_range`` but capped, per member, at the gap that duty
    0.9 holds on that member's plant (so every reference can be held with some headroom).
    With ``randomize=False`` the plant and sensor are nominal, the reference is
    ``reference_value`` (or the preset's nominal gap) unless there are several segments (the
    ``"steps"`` profile), and the ball starts at rest at the reference. The same generator
    calls are made either way. ``substeps`` is each episode's RK4 sub-steps per control period.
    """
    k = 3 + len(_law_names(nominal))
    u = rng.uniform(-1.0, 1.0, size=(k + 5 + segments, n))
    seeds = rng.integers(0, 2**64, size=n, dtype=np.uint64, endpoint=False)
    out = np.zeros(n, episode_dtype)
    if randomize:
        widths = np.array([cfg.mass, cfg.resistance, cfg.supply] + [cfg.inductance] * (k - 3))
        batch = sampled_plants(nominal, 1.0 + widths[:, None] * u[:k])
        lo, hi = cfg.noise_scale
        gain = 1.0 + cfg.sensor_gain * u[k]
        offset = cfg.sensor_offset * u[k + 1]
        nv = noise_v * (lo + (hi - lo) * 0.5 * (u[k + 2] + 1.0))
        ni = noise_i * (lo + (hi - lo) * 0.5 * (u[k + 3] + 1.0))
        start_offset = initial_offset * u[k + 4]
    else:
        batch = sampled_plants(nominal, np.ones((k, n)))
        gain, offset, nv, ni, start_offset = np.ones(n), np.zeros(n), np.full(n, noise_v), np.full(n, noise_i), np.zeros(n)
    if ideal_sensor:
        gain, offset, nv = np.ones(n), np.zeros(n), np.zeros(n)
    plants = batch.records()
    # the gap that duty 0.9 holds: k_f(z) = -m g / i^2 with i = (0.9 E + u_offset) / R
    lo, hi = reference_range
    i_cap = np.maximum(0.9 * plants["E"] + plants["u_offset"], 1e-12) / plants["R"]
    with np.errstate(all="ignore"):
        z_cap = np.asarray(batch.magnetics.gap_for_force_coefficient(-plants["m"] * plants["g"] / (i_cap * i_cap)), dtype=float)
    z_cap = np.where(np.isfinite(z_cap), z_cap, hi)
    hi_member = np.maximum(np.minimum(hi, z_cap), lo)
    refs = (lo + (hi_member - lo) * 0.5 * (u[k + 5 :] + 1.0)).T
    if segments == 1 and (reference_value is not None or not randomize):
        refs = np.full((n, 1), float(nominal.z_nominal if reference_value is None else reference_value))
    out["plant"] = plants
    out["sensor_gain"], out["sensor_offset"], out["noise_v"], out["noise_i"] = gain, offset, nv, ni
    out["start_offset"] = start_offset
    out["z0"], out["v0"], out["i0"], out["w0"] = start_state(plants, float(nominal.z_max), start_offset, refs[:, 0])
    out["seed"] = seeds
    out["substeps"] = substeps
    return out, np.ascontiguousarray(refs)


class EpisodePool:
    """Episodes drawn ``block`` at a time by ``draw(rng, block) -> (episodes, references)``,
    handed out in order.

    :meth:`take` gives the next ``k`` episodes (copies, for a reset); the batched env's
    autoreset reads :attr:`episodes` and :attr:`references` from :attr:`cursor` on, in the
    compiled step, after :meth:`reserve` made sure enough are left. Either way the pool
    refills with one ``draw`` call when it runs out (what is left comes first), so the single
    env and a batched env of one member make the same generator calls.
    :meth:`clear` (at ``reset(seed=...)``) drops what is left.
    """

    def __init__(self, draw: Any, block: int) -> None:
        self._draw = draw
        self.block = int(block)
        self.cursor = np.zeros(1, np.int64)  #: next episode's index (the compiled autoreset advances it)
        self.clear()

    def clear(self) -> None:
        self.episodes: np.ndarray | None = None
        self.references: np.ndarray | None = None
        self.cursor[0] = 0

    def left(self) -> int:
        return 0 if self.episodes is None else self.episodes.shape[0] - int(self.cursor[0])

    def reserve(self, rng: np.random.Generator, k: int) -> None:
        """Draw blocks until at least ``k`` episodes are left."""
        while self.left() < k:
            episodes, refs = self._draw(rng, self.block)
            j = int(self.cursor[0])
            if self.episodes is not None:
                episodes = np.concatenate([self.episodes[j:], episodes])
                refs = np.concatenate([self.references[j:], refs])
            self.episodes, self.references = episodes, np.ascontiguousarray(refs)
            self.cursor[0] = 0

    def take(self, rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``k`` episodes and their references (copies)."""
        self.reserve(rng, k)
        j = int(self.cursor[0])
        self.cursor[0] = j + k
        return self.episodes[j : j + k].copy(), self.references[j : j + k].copy()
