"""The fixed, seeded scenario suite: what every entry of the leaderboard is evaluated on.

A :class:`Scenario` is plain frozen data: env keyword arguments (the contract's
``MagLevVectorEnv`` arguments), per-member reset options (fixed references and start states,
possibly ``None`` to let the env draw them), the number of episodes (one batched env member
each) and the reset seed. :func:`default_suite` builds the suite for a preset; the gaps are
chosen from the preset's travel, so every preset gets the same kind of test.

=================  ===========================================================================
scenario           what
=================  ===========================================================================
``hold``           nominal plant, hold at 4 gaps spanning the operating range (the env's
                   reference range, 5-12 mm on mls: 5, 7.3, 9.7, 12 mm), ball released at rest
                   0.5 or 1 mm (times z_max / 20 mm) above or below the reference: 16 episodes
``steps``          nominal plant, start at rest in equilibrium at one gap, reference at
                   another: every ordered pair of 3 gaps (5, 8.5, 12 mm on mls) twice: 12
                   episodes (steps of 3.5 and 7 mm)
``tracking``       nominal plant, the env's ``"steps"`` reference profile: a new random
                   reference in the operating range every 0.5 s: 16 episodes
``randomized``     ``randomize=True`` (plant, sensor, references, start offsets drawn by the
                   env with its default ranges, +-15 % on m, R, E and the law): 100 episodes
``impulse``        nominal, a downward force pulse of half the ball's weight for 20 ms at
                   t = 0.5 s: 16 episodes (this and the next three start at rest at the
                   reference, 40 % up the range: settling time = recovery time)
``mass-change``    nominal, the mass jumps by +25 % at t = 0.5 s: 16 episodes
``noisy``          nominal, sensor noise x5 and current noise x3: 16 episodes
``delay``          nominal, one control period of actuation delay: 16 episodes
=================  ===========================================================================

Success band, settling bands: ``success_band = 0.025 z_max`` (0.5 mm on mls), settling band
``max(2 % of the step, 0.005 z_max)`` (0.1 mm on mls).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from maglev_gym import physics

__all__ = ["Scenario", "default_suite", "select", "operating_gaps", "SCENARIO_NAMES"]

SCENARIO_NAMES = ("hold", "steps", "tracking", "randomized", "impulse", "mass-change", "noisy", "delay")


@dataclass(frozen=True)
class Scenario:
    """One seeded test.

    Attributes:
        name: unique name.
        episodes: number of episodes (= batched env members).
        seed: seed of the env's reset (and of any random policy).
        env_kwargs: keyword arguments of ``MagLevVectorEnv`` (besides ``num_envs``).
        references: ``(episodes,)`` fixed reference gaps [m], or ``None`` (the env draws them).
        initial_gaps: ``(episodes,)`` start gaps [m] (at rest, equilibrium current), or ``None``.
        success_band: final-error band of a success [m].
        abs_band: absolute part of the settling band [m].
        description: one line for the leaderboard.
    """

    name: str
    episodes: int
    seed: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    references: tuple[float, ...] | None = None
    initial_gaps: tuple[float, ...] | None = None
    success_band: float = 5e-4
    abs_band: float = 1e-4
    description: str = ""

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"scenario {self.name!r}: episodes must be >= 1, got {self.episodes}")
        for key in ("references", "initial_gaps"):
            val = getattr(self, key)
            if val is not None and len(val) != self.episodes:
                raise ValueError(f"scenario {self.name!r}: {key} has {len(val)} entries, needs {self.episodes}")

    def with_episodes(self, episodes: int) -> Scenario:
        """The same scenario with ``episodes`` members (fixed lists are tiled or cut)."""

        def fit(v: tuple[float, ...] | None) -> tuple[float, ...] | None:
            if v is None:
                return None
            return tuple(float(x) for x in np.resize(np.asarray(v), episodes))

        return dataclasses.replace(
            self, episodes=int(episodes), references=fit(self.references), initial_gaps=fit(self.initial_gaps)
        )

    def reset_options(self, params: physics.PlantParams) -> dict[str, Any]:
        """The ``options`` of the env's ``reset``: fixed references and start states."""
        opts: dict[str, Any] = {}
        if self.references is not None:
            opts["reference"] = np.asarray(self.references, dtype=float)
        if self.initial_gaps is not None:
            z0 = np.asarray(self.initial_gaps, dtype=float)
            eq = physics.equilibrium(params, gap=z0)
            opts["state"] = np.stack([z0, np.zeros_like(z0), np.asarray(eq.current, dtype=float)])
        return opts


def operating_gaps(params: physics.PlantParams, fractions: Any, max_duty: float = 0.85) -> np.ndarray:
    """Gaps at ``fractions`` of the env's operating range (its default reference range,
    5-12 mm times ``z_max / 20 mm``), its top capped at the gap a duty of ``max_duty`` holds
    on the nominal plant."""
    zmax = float(params.z_max)
    k = zmax / 0.020
    lo, hi = 0.005 * k, 0.012 * k
    cand = np.linspace(lo, hi, 57)
    ok = []
    for z in cand:
        try:
            if physics.equilibrium(params, gap=float(z)).duty <= max_duty:
                ok.append(z)
        except ValueError:
            pass
    hi = max(ok) if ok else lo
    return lo + (hi - lo) * np.asarray(fractions, dtype=float)


def default_suite(preset: str = "mls", *, episodes: int | None = None, seed: int = 2024) -> list[Scenario]:
    """The leaderboard's suite for ``preset``; ``episodes`` overrides every scenario's count
    (fixed references and start gaps are tiled or cut)."""
    p = physics.preset(preset)
    zmax = float(p.z_max)
    unit = zmax / 0.020  # mls millimetres scaled to the preset's travel
    base = {"preset": preset}
    nominal = {**base, "randomize": False}
    bands = {"success_band": 0.025 * zmax, "abs_band": 0.005 * zmax}

    hold_gaps = operating_gaps(p, [0.0, 1 / 3, 2 / 3, 1.0])
    offsets = np.array([-1.0, -0.5, 0.5, 1.0]) * 1e-3 * unit
    h_ref = np.repeat(hold_gaps, len(offsets))
    h_z0 = h_ref + np.tile(offsets, len(hold_gaps))

    step_gaps = operating_gaps(p, [0.0, 0.5, 1.0])
    pairs = [(a, b) for a in step_gaps for b in step_gaps if a != b]
    s_z0 = np.array([a for a, _ in pairs] * 2)
    s_ref = np.array([b for _, b in pairs] * 2)

    mid = float(operating_gaps(p, [0.4])[0])
    mid16 = (mid,) * 16
    z0_16 = mid16
    weight = float(p.m * p.g)

    Disturbance = _disturbance_class()
    suite = [
        Scenario("hold", 16, seed, nominal, tuple(h_ref), tuple(h_z0),
                 description="nominal plant, hold at 4 gaps, released 0.5-1 mm off", **bands),
        Scenario("steps", 12, seed + 1, nominal, tuple(s_ref), tuple(s_z0),
                 description="nominal plant, reference steps between 3 gaps (both ways)", **bands),
        Scenario("tracking", 16, seed + 7, {**nominal, "reference": {"profile": "steps"}},
                 description="nominal plant, a new random reference every 0.5 s", **bands),
        Scenario("randomized", 100, seed + 2, {**base, "randomize": True},
                 description="randomised plant/sensor (+-15 %), random references and offsets", **bands),
        Scenario("impulse", 16, seed + 3,
                 {**nominal, "disturbances": [Disturbance(kind="force", value=0.5 * weight, t_start=0.5, t_end=0.52)]},
                 mid16, z0_16, description="downward push of 0.5 m g for 20 ms at 0.5 s", **bands),
        Scenario("mass-change", 16, seed + 4,
                 {**nominal, "disturbances": [Disturbance(kind="mass", value=1.25, t_start=0.5)]},
                 mid16, z0_16, description="mass +25 % at 0.5 s", **bands),
        Scenario("noisy", 16, seed + 5, {**nominal, "sensor": {"noise_v": 5 * 0.039, "current_noise": 3 * 6.5e-3}},
                 mid16, z0_16, description="sensor noise x5, current noise x3", **bands),
        Scenario("delay", 16, seed + 6, {**nominal, "drive": {"delay_steps": 1}},
                 mid16, z0_16, description="one control period of actuation delay", **bands),
    ]
    if episodes is not None:
        suite = [s.with_episodes(max(int(episodes), 1)) for s in suite]
    return suite


def select(suite: list[Scenario], names: Any) -> list[Scenario]:
    """The scenarios called ``names`` (a list or a comma-separated string), in suite order."""
    if names is None or names == "" or names == "all":
        return list(suite)
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    known = {s.name: s for s in suite}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown scenario(s) {unknown}; valid: {list(known)}")
    return [s for s in suite if s.name in set(names)]


def _disturbance_class() -> Any:
    try:
        from maglev_gym.envs import Disturbance  # the env's own type (contract)
    except ImportError:  # env not importable: a stand-in with the same fields

        @dataclass(frozen=True)
        class Disturbance:  # type: ignore[no-redef]
            kind: str
            value: float
            t_start: float = 0.0
            t_end: float | None = None

    return Disturbance
