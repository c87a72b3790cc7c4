"""Domain randomisation: per-episode, per-member sampling of plant, sensor, reference, start state.

One sampler serves both envs: :func:`sample_episodes` draws ``n`` members at once, always with
the same generator calls in the same order (one ``uniform`` block of shape ``(rows, n)`` and one
``standard_normal`` block of shape ``(2, n)`` for the first observation's noise). The single env
calls it with ``n = 1``, the batched env with ``n = num_envs`` at reset and with the number of
finished members at an autoreset, so a batched env of one member and the single env draw the same
numbers from the same seed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from .physics import PlantParams

__all__ = ["RandomizationConfig", "EpisodeSample", "sample_episodes", "hold_state", "fast_params"]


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
    z0 = np.clip(np.asarray(reference, dtype=float) + s.start_offset, 0.05 * s.z_max, 0.95 * s.z_max)
    _, k_f, _ = s.law.coefficients(z0, np)
    i0 = np.sqrt(s.plant["m"] * s.g / -np.asarray(k_f))
    w0 = np.clip(i0 * s.plant["R"] / s.plant["E"], 0.0, 1.0)
    return z0, np.zeros_like(z0), i0, w0


def fast_law(template: Any, values: dict[str, Any]) -> Any:
    """The magnetic law ``template`` with fields from ``values``, without re-validation."""
    law = object.__new__(type(template))
    for f in dataclasses.fields(template):
        object.__setattr__(law, f.name, values.get(f.name, getattr(template, f.name)))
    return law


def fast_params(template: PlantParams, values: dict[str, Any]) -> PlantParams:
    """``template`` with numeric and law fields set from ``values``, without re-validation.

    For the batched env's inner loop (``PlantParams.replace`` validates every field, ~70 us at
    4096 members). Only for values that are valid by construction (positive factors of a valid
    nominal plant).
    """
    law = fast_law(template.magnetics, values)
    p = object.__new__(PlantParams)
    for f in dataclasses.fields(PlantParams):
        object.__setattr__(p, f.name, values.get(f.name, getattr(template, f.name)))
    object.__setattr__(p, "magnetics", law)
    return p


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
    law_names = [f.name for f in dataclasses.fields(law)]
    rows = 3 + len(law_names) + 5 + segments
    u = rng.uniform(-1.0, 1.0, size=(rows, n))
    obs_noise = rng.standard_normal((2, n))
    one = np.ones(n)
    k = 3 + len(law_names)
    nom = np.array([nominal.m, nominal.R, nominal.E] + [getattr(law, name) for name in law_names], dtype=float)
    j = k
    if randomize:
        # one fused op for every relative factor: rows m, R, E, law fields
        wid = np.array([cfg.mass, cfg.resistance, cfg.supply] + [cfg.inductance] * len(law_names))
        vals = nom[:, None] * (1.0 + wid[:, None] * u[:k])
        lo, hi = cfg.noise_scale
        gain = 1.0 + cfg.sensor_gain * u[j]
        offset = cfg.sensor_offset * u[j + 1]
        noise = np.array([[noise_v], [noise_i]]) * (lo + (hi - lo) * 0.5 * (u[j + 2 : j + 4] + 1.0))
        nv, ni = noise[0], noise[1]
        start_off = initial_offset * u[j + 4]
    else:
        vals = nom[:, None] * np.ones((k, n))
        gain, offset = one.copy(), 0.0 * one
        nv, ni = noise_v * one, noise_i * one
        start_off = 0.0 * one
    plant = dict(zip(["m", "R", "E", *law_names], vals, strict=True))
    if ideal_sensor:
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
