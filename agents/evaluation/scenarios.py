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
                   env with the preset's ranges: the defaults, +-15 % on m, R, E and the law,
                   or a preset file's ``env.randomization``): 100 episodes
``impulse``        nominal, a downward force pulse of half the ball's weight for 20 ms at
                   t = 0.5 s: 16 episodes (this and the next three start at rest at the
                   reference, 40 % up the range: no reference change, so the settling time
                   runs from t = 0: 0.5 s plus the recovery time here and in ``mass-change``)
``mass-change``    nominal, the mass jumps by +25 % at t = 0.5 s: 16 episodes
``noisy``          nominal, sensor noise x5 and current noise x3: 16 episodes
``delay``          nominal, one control period of actuation delay: 16 episodes
=================  ===========================================================================

Success band, settling bands: ``success_band = 0.025 z_max`` (0.5 mm on mls), settling band
``max(2 % of the step, 0.005 z_max)`` (0.1 mm on mls).

:func:`realistic_suite` is a second set that plays the effects a real rig has
(:mod:`maglev_gym.physics.effects`, docs/effects.md), each scenario with the effects it names:

=================  ===========================================================================
scenario           what
=================  ===========================================================================
``warm-coil``      ``thermal``, the winding at 60 C at the start (R + 16 %): ``hold``'s 16
                   episodes
``eddy-lag``       ``eddy`` (a 1 ms lag of half the force): ``steps``' 12 episodes
``saturation``     ``saturation``: ``steps``' 12 episodes; upward steps drive high currents
                   at small gaps, the downward ones end at the largest holding current
``sensor-light``   ``sensor_lag`` and ``ambient_light`` (lag, offset, drift, 100 Hz
                   flicker): ``hold``'s 16 episodes
``power-stage``    ``power_stage`` (2 A limit on mls, supply sag, freewheeling diode):
                   ``steps``' 12 episodes
``rig``            every effect, randomised (their parameters +-30 %, the ambient offset
                   U(0, 2 x 0.1 V) as randomize draws it, the winding 0-40 K
                   warm) on plants randomised +-25 % (m, R, E, the law), random references
                   (narrower, in steps of 5 %, on a plant the env refuses that range for)
                   and offsets: 100 episodes
``long-hold``      every effect, nominal, the winding 60 C warm, 60 s at 4 gaps: 4 episodes
=================  ===========================================================================
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from maglev_gym import physics
from maglev_gym.checks import check_choice, check_int, check_number, check_real_array
from maglev_gym.physics.effects import EFFECT_NAMES, PLANT_EFFECTS

__all__ = ["Scenario", "default_suite", "realistic_suite", "SUITES", "select", "operating_gaps", "SCENARIO_NAMES",
           "REALISTIC_NAMES", "SET_SCENARIOS", "ENV_IDS", "plant_of"]

SCENARIO_NAMES = ("hold", "steps", "tracking", "randomized", "impulse", "mass-change", "noisy", "delay")
REALISTIC_NAMES = ("warm-coil", "eddy-lag", "saturation", "sensor-light", "power-stage", "rig", "long-hold")
#: each scenario set's scenario names (those its preset's plant carries are played)
SET_SCENARIOS = {"default": SCENARIO_NAMES, "realistic": REALISTIC_NAMES}
#: The envs a scenario can run in (:func:`.harness.make_env` builds one of their batched envs).
ENV_IDS = ("MagLev-v0", "MagLevTwoCoil-v0")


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
        success_band: final-error band of a success [m]; ``None``: :func:`success_bands` of the
            travel of the plant the scenario runs (0.5 mm on mls), as the built-in suites'.
        abs_band: absolute part of the settling band [m]; ``None``: :func:`success_bands`' (0.1 mm on mls).
        description: one line for the leaderboard.
        env_id: the env it runs (``"MagLev-v0"`` or ``"MagLevTwoCoil-v0"``).
    """

    name: str
    episodes: int
    seed: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    references: tuple[float, ...] | None = None
    initial_gaps: tuple[float, ...] | None = None
    success_band: float | None = None
    abs_band: float | None = None
    description: str = ""
    env_id: str = "MagLev-v0"

    def __post_init__(self) -> None:
        # Checked here, not when the env is built: a bad scenario in a suite would otherwise
        # fail (or, for env_id, silently run MagLev-v0) after the scenarios before it ran.
        if not isinstance(self.name, str):
            raise TypeError(f"scenario name must be a str, got {self.name!r}")
        label = f"scenario {self.name!r}:"
        # frozen: the checked values (plain int and float) are set through object.__setattr__
        object.__setattr__(self, "episodes", check_int(f"{label} episodes", self.episodes, lo=1))
        object.__setattr__(self, "seed", check_int(f"{label} seed", self.seed, lo=0))
        if not isinstance(self.description, str):  # the leaderboard prints it as a line of text
            raise TypeError(f"{label} description must be a str (one line for the leaderboard), got {self.description!r}")
        if not isinstance(self.env_kwargs, dict):
            raise TypeError(f"{label} env_kwargs must be a dict of env keyword arguments, got {self.env_kwargs!r}")
        if self.success_band is not None:
            object.__setattr__(self, "success_band",
                               check_number(f"{label} success_band", self.success_band, lo=0.0, lo_open=True))
        if self.abs_band is not None:  # a zero abs_band is a pure relative settling band, which is well defined
            object.__setattr__(self, "abs_band", check_number(f"{label} abs_band", self.abs_band, lo=0.0))
        try:
            check_choice("env_id", self.env_id, ENV_IDS)
        except ValueError as exc:  # the message's own "unknown env_id" first, then which scenario
            raise ValueError(f"{label} {exc}") from None
        for key in ("references", "initial_gaps"):
            val = getattr(self, key)
            if val is None:
                continue
            gaps = check_real_array(f"{label} {key}", val)  # the travel's bound is the env's to check, per preset
            if gaps.ndim != 1 or gaps.size != self.episodes:
                raise ValueError(f"{label} {key} must hold one gap [m] per episode ({self.episodes}), got {val!r}")
            if np.any(gaps <= 0.0):
                raise ValueError(f"{label} {key} must be gaps > 0 m (inside the travel), got {val!r}")
            object.__setattr__(self, key, tuple(float(x) for x in gaps))

    def with_episodes(self, episodes: int) -> Scenario:
        """The same scenario with ``episodes`` members (fixed lists are tiled or cut; a cut one's
        description says so)."""
        episodes = check_int(f"scenario {self.name!r}: episodes", episodes, lo=1)  # before np.resize takes 2.5

        def fit(v: tuple[float, ...] | None) -> tuple[float, ...] | None:
            if v is None:
                return None
            return tuple(float(x) for x in np.resize(np.asarray(v), episodes))

        description = self.description
        fixed = self.references is not None or self.initial_gaps is not None
        if fixed and episodes < self.episodes and description:  # its list cut: not all it describes is played
            description += f" (its first {episodes} of {self.episodes} fixed episodes)"
        return dataclasses.replace(
            self, episodes=episodes, references=fit(self.references), initial_gaps=fit(self.initial_gaps),
            description=description,
        )

    def reset_options(self, params: physics.PlantParams) -> dict[str, Any]:
        """The ``options`` of the env's ``reset``: fixed references and start states."""
        opts: dict[str, Any] = {}
        if self.references is not None:
            opts["reference"] = np.asarray(self.references, dtype=float)
        if self.initial_gaps is not None:
            z0 = np.asarray(self.initial_gaps, dtype=float)
            if self.env_kwargs.get("effects"):
                opts["start_gap"] = z0  # at rest with the holding currents of the env's model with effects
            else:
                eq = physics.equilibrium(params, gap=z0)
                if params.second_winding is not None:
                    opts["state"] = np.asarray(eq.x, dtype=float).T  # a row (z, v, i1, i2) per member
                else:
                    opts["state"] = np.stack([z0, np.zeros_like(z0), np.asarray(eq.current, dtype=float)], axis=-1)
        return opts


def operating_gaps(params: physics.PlantParams, fractions: Any, max_duty: float = 0.85,
                   gap_range: tuple[float, float] | None = None) -> np.ndarray:
    """Gaps at ``fractions`` of the env's operating range ``gap_range`` (the env's reference
    range, :func:`env_defaults`; ``None``: the default one, 5-12 mm times ``z_max / 20 mm``),
    its top capped at the gap a duty of ``max_duty`` holds on the nominal plant."""
    if gap_range is None:
        from maglev_gym.envs.config import default_reference_range

        gap_range = default_reference_range(float(params.z_max))
    lo, hi = (float(z) for z in gap_range)
    cand = np.linspace(lo, hi, 57)
    ok = []
    for z in cand:
        try:
            if np.max(physics.equilibrium(params, gap=float(z)).duty) <= max_duty:
                ok.append(z)
        except ValueError:
            pass
    hi = max(ok) if ok else lo
    return lo + (hi - lo) * np.asarray(fractions, dtype=float)


def env_defaults(preset: str, env_id: str = "MagLev-v0") -> Any:
    """The env's configuration of ``preset`` with no other keyword argument (a preset file's
    ``env`` section applied: its reference range, its rig's sensor noise), which the suites'
    gaps and noise follow."""
    from maglev_gym.envs.config import make_config, make_two_coil_config

    check_choice("env_id", env_id, ENV_IDS)
    return (make_two_coil_config if env_id == "MagLevTwoCoil-v0" else make_config)(preset=preset)


def plant_of(preset: str, env_id: str = "MagLev-v0") -> physics.PlantParams:
    """The nominal plant of ``preset`` in the env ``env_id`` (one of :data:`ENV_IDS`)."""
    check_choice("env_id", env_id, ENV_IDS)
    if env_id == "MagLevTwoCoil-v0":
        from maglev_gym.physics.two_coil import two_coil_preset

        return two_coil_preset(preset)
    return physics.preset(preset)


def _suite_counts(episodes: Any, seed: Any) -> int | None:
    """A suite's ``episodes`` override (``None`` or an int >= 1) and base ``seed`` (an int
    >= 0, the reset seed numpy takes), checked before any plant is built; the override."""
    check_int("seed", seed, lo=0)
    return None if episodes is None else check_int("episodes", episodes, lo=1)


def success_bands(z_max: float) -> dict[str, float]:
    """The suites' success and settling bands on a travel of ``z_max`` [m]: 2.5 % and 0.5 % of
    it (0.5 mm and 0.1 mm on mls's 20 mm), so a preset of another size is judged alike."""
    return {"success_band": 0.025 * float(z_max), "abs_band": 0.005 * float(z_max)}


def plant_widths(d: float) -> dict[str, float]:
    """Randomisation ranges of +-``d`` on the plant: mass, resistance, inductance law, supply."""
    return {"mass": d, "resistance": d, "inductance": d, "supply": d}


def accepts_width(preset: str, width: float, env_id: str = "MagLev-v0", env_kwargs: dict[str, Any] | None = None,
                  extra: dict[str, Any] | None = None) -> bool:
    """Whether the env ``env_id`` accepts the plant randomised +-``width`` (:func:`plant_widths`,
    plus the randomisation entries ``extra``) for ``preset`` with ``env_kwargs``: wider ranges
    draw plants (heavy ball, weak magnet, low supply) that no duty <= 1 holds at the lowest
    reference, and the env refuses those (:func:`maglev_gym.envs.make_config`)."""
    from maglev_gym.envs.config import make_config, make_two_coil_config

    make = make_two_coil_config if env_id == "MagLevTwoCoil-v0" else make_config
    try:
        make(**{**(env_kwargs or {}), "preset": preset, "randomize": True,
                "randomization": {**plant_widths(width), **(extra or {})}})
    except ValueError:
        return False
    return True


def _plant_ranges(ro: Any) -> str:
    """The plant's randomisation ranges the env draws (a preset file's ``env`` section may set
    them: the calibration narrows the defaults where they draw plants it cannot hold), as the
    ``randomized`` scenario describes them: ``+-15 %`` when the four are equal."""
    widths = {name: getattr(ro, name) for name in ("mass", "resistance", "supply", "inductance")}
    if len(set(widths.values())) == 1:
        return f"+-{100 * widths['mass']:.3g} %"
    labels = {"mass": "m", "resistance": "R", "supply": "E", "inductance": "the law"}
    return ", ".join(f"{labels[name]} +-{100 * w:.3g} %" for name, w in widths.items())


def default_suite(preset: str = "mls", *, episodes: int | None = None, seed: int = 2024,
                  env_id: str = "MagLev-v0") -> list[Scenario]:
    """The leaderboard's suite for ``preset``; ``episodes`` overrides every scenario's count
    (fixed references and start gaps are tiled or cut); ``env_id="MagLevTwoCoil-v0"``: the
    same scenarios on the two-coil plant."""
    episodes = _suite_counts(episodes, seed)
    p = plant_of(preset, env_id)
    zmax = float(p.z_max)
    base = {"preset": preset}
    nominal = {**base, "randomize": False}
    bands = success_bands(zmax)

    cfg = env_defaults(preset, env_id)
    h_ref, h_z0, s_ref, s_z0 = _hold_and_steps(p, cfg.reference.range)

    mid = float(operating_gaps(p, [0.4], gap_range=cfg.reference.range)[0])
    mid16 = (mid,) * 16
    z0_16 = mid16
    weight = float(p.m * p.g)

    from maglev_gym.envs import Disturbance
    suite = [
        Scenario("hold", 16, seed, nominal, tuple(h_ref), tuple(h_z0),
                 description=f"nominal plant, hold at 4 gaps, {_released(p)}", **bands),
        Scenario("steps", 12, seed + 1, nominal, tuple(s_ref), tuple(s_z0),
                 description="nominal plant, reference steps between 3 gaps (both ways)", **bands),
        Scenario("tracking", 16, seed + 7, {**nominal, "reference": {"profile": "steps"}},
                 description="nominal plant, a new random reference every 0.5 s", **bands),
        Scenario("randomized", 100, seed + 2, {**base, "randomize": True},
                 description=f"randomised plant/sensor ({_plant_ranges(cfg.randomization)}), random references and offsets",
                 **bands),
        Scenario("impulse", 16, seed + 3,
                 {**nominal, "disturbances": [Disturbance(kind="force", value=0.5 * weight, t_start=0.5, t_end=0.52)]},
                 mid16, z0_16, description="downward push of 0.5 m g for 20 ms at 0.5 s", **bands),
        Scenario("mass-change", 16, seed + 4,
                 {**nominal, "disturbances": [Disturbance(kind="mass", value=1.25, t_start=0.5)]},
                 mid16, z0_16, description="mass +25 % at 0.5 s", **bands),
        Scenario("noisy", 16, seed + 5,
                 {**nominal, "sensor": {"noise_v": 5 * cfg.sensor.noise_v, "current_noise": 3 * cfg.sensor.current_noise}},
                 mid16, z0_16, description="sensor noise x5, current noise x3", **bands),
        Scenario("delay", 16, seed + 6, {**nominal, "drive": {"delay_steps": 1}},
                 mid16, z0_16, description="one control period of actuation delay", **bands),
    ]
    if env_id != "MagLev-v0":
        suite = [dataclasses.replace(s, env_id=env_id) for s in suite]
    if episodes is not None:
        suite = [s.with_episodes(episodes) for s in suite]
    return suite


def _released(p: physics.PlantParams) -> str:
    """``hold``'s release offsets as its description gives them, in the plant's millimetres."""
    unit = float(p.z_max) / 0.020
    return f"released {0.5 * unit:.3g}-{unit:.3g} mm off"


def _hold_and_steps(p: physics.PlantParams, gap_range: tuple[float, float]) -> tuple[np.ndarray, ...]:
    """``hold``'s references and start gaps and ``steps``' (the default suite's layout) over the
    env's reference range ``gap_range``."""
    unit = float(p.z_max) / 0.020
    hold_gaps = operating_gaps(p, [0.0, 1 / 3, 2 / 3, 1.0], gap_range=gap_range)
    offsets = np.array([-1.0, -0.5, 0.5, 1.0]) * 1e-3 * unit
    h_ref = np.repeat(hold_gaps, len(offsets))
    h_z0 = h_ref + np.tile(offsets, len(hold_gaps))
    step_gaps = operating_gaps(p, [0.0, 0.5, 1.0], gap_range=gap_range)
    pairs = [(a, b) for a in step_gaps for b in step_gaps if a != b]
    s_z0 = np.array([a for a, _ in pairs] * 2)
    s_ref = np.array([b for _, b in pairs] * 2)
    return h_ref, h_z0, s_ref, s_z0


def realistic_suite(preset: str = "mls", *, episodes: int | None = None, seed: int = 3031,
                    env_id: str = "MagLev-v0") -> list[Scenario]:
    """The realistic set for ``preset`` (module docstring): the effects of a real rig, one
    scenario each, then all of them together; ``episodes`` as in :func:`default_suite`.
    A scenario of an effect the plant's model does not carry is left out (``eddy-lag`` on the
    two-coil plant, whose second winding is the control winding; ``eddy-lag`` and
    ``saturation`` on ``textbook``, whose constant inductance has no co-energy for them), and
    the scenarios of every effect take those it carries."""
    episodes = _suite_counts(episodes, seed)
    p = plant_of(preset, env_id)
    zmax = float(p.z_max)
    bands = success_bands(zmax)
    nominal = {"preset": preset, "randomize": False}
    gap_range = env_defaults(preset, env_id).reference.range
    h_ref, h_z0, s_ref, s_z0 = _hold_and_steps(p, gap_range)
    # the effects this plant's model carries (the two-coil plant's second winding is the control
    # winding: no eddy loop; textbook's constant-L law has no co-energy to saturate or couple)
    carried = physics.dynamics.carried_effects(p)
    every = [n for n in EFFECT_NAMES if n in carried or n not in PLANT_EFFECTS]
    if every == list(EFFECT_NAMES):
        every = "all"
    warm = {"start_temperature": 60.0}
    every_warm = {name: (warm if name == "thermal" else None) for name in
                  (every if isinstance(every, list) else EFFECT_NAMES)}
    long_gaps = operating_gaps(p, [0.0, 1 / 3, 2 / 3, 1.0], gap_range=gap_range)
    effect_ranges = {"effects": 0.3, "winding_warmup": (0.0, 40.0)}
    # +-25 % where the env accepts it (mls does), else the widest it accepts for this plant
    width = next((d for d in (0.25, 0.2, 0.15, 0.1, 0.05)
                  if accepts_width(preset, d, env_id, {"effects": every}, effect_ranges)), 0.0)
    wide = {**plant_widths(width), **effect_ranges}
    suite = [
        Scenario("warm-coil", 16, seed, {**nominal, "effects": {"thermal": warm}}, tuple(h_ref), tuple(h_z0),
                 description=f"winding at 60 C (R +16 %), hold at 4 gaps, {_released(p)}", **bands),
        Scenario("eddy-lag", 12, seed + 1, {**nominal, "effects": ["eddy"]}, tuple(s_ref), tuple(s_z0),
                 description="eddy currents (half the force lags 1 ms), reference steps between 3 gaps", **bands),
        Scenario("saturation", 12, seed + 2, {**nominal, "effects": ["saturation"]}, tuple(s_ref), tuple(s_z0),
                 description="core saturation, reference steps between 3 gaps", **bands),
        Scenario("sensor-light", 16, seed + 3, {**nominal, "effects": ["sensor_lag", "ambient_light"]},
                 tuple(h_ref), tuple(h_z0),
                 description="detector lag 0.5 ms, ambient light 0.1 V with drift and 100 Hz flicker, hold at 4 gaps", **bands),
        Scenario("power-stage", 12, seed + 4, {**nominal, "effects": ["power_stage"]}, tuple(s_ref), tuple(s_z0),
                 description="current limit, supply sag, freewheeling diode; reference steps between 3 gaps", **bands),
        Scenario("rig", 100, seed + 5, {"preset": preset, "randomize": True, "effects": every, "randomization": wide},
                 description=f"every effect, randomised (+-30 %, coil 0-40 K warm), plants +-{100 * width:.0f} %, random references",
                 **bands),
        Scenario("long-hold", 4, seed + 6, {**nominal, "effects": every_warm, "episode_seconds": 60.0},
                 tuple(long_gaps), tuple(long_gaps),
                 description="every effect, winding 60 C warm, hold for 60 s at 4 gaps", **bands),
    ]
    # a scenario of one effect the plant does not carry is left out
    suite = [sc for sc in suite if sc.name == "rig" or all(n in every_warm for n in _effect_names(sc.env_kwargs["effects"]))]
    if env_id != "MagLev-v0":
        suite = [dataclasses.replace(sc, env_id=env_id) for sc in suite]
    if episodes is not None:
        suite = [s.with_episodes(episodes) for s in suite]
    return suite


def _effect_names(effects: Any) -> list[str]:
    """The effect names of a scenario's ``effects`` keyword (a list, or a dict of overrides)."""
    return list(EFFECT_NAMES) if effects == "all" else list(effects)


#: The scenario sets, by name: ``{name: suite(preset, episodes=..., seed=..., env_id=...)}``.
SUITES = {"default": default_suite, "realistic": realistic_suite}


def select(suite: list[Scenario], names: Any) -> list[Scenario]:
    """The scenarios called ``names`` (a list or a comma-separated string), in suite order."""
    if names is None or names == "" or names == "all" or (isinstance(names, (list, tuple)) and list(names) == ["all"]):
        return list(suite)
    given = names
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    elif not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
        raise TypeError(f"scenario names must be a comma-separated string or a list of names (or 'all'), got {given!r}")
    known = {s.name: s for s in suite}
    if not names:
        raise ValueError(f"no scenario named in {given!r}; valid: {list(known)} (or 'all')")
    unknown = [n for n in names if n not in known]
    if unknown:
        played = [n for n, of_set in SET_SCENARIOS.items() if set(of_set) & set(known)]
        plants = {(s.env_kwargs.get("preset", "mls"), s.env_id) for s in suite}
        preset, env_id = plants.pop() if len(plants) == 1 else (None, None)
        # a played set's scenario is one its preset leaves out only where the set's own suite on
        # that plant lacks it: a suite cut down (select's own) or mixed lacks the others itself
        whole = {n: {s.name for s in SUITES[n](preset, episodes=1, env_id=env_id)} for n in played} if preset else {}
        left_out = [w for n, names_of in whole.items() for w in SET_SCENARIOS[n] if w not in names_of]
        where = (f"the {' and '.join(played)} set{'s' if len(played) > 1 else ''} played here" if played
                 else "this suite")
        raise ValueError(f"{missing_scenarios(unknown, played, preset, where=where, left_out=left_out, env_id=env_id)}; "
                         f"valid: {list(known)}")
    return [s for s in suite if s.name in set(names)]


def missing_scenarios(names: Sequence[str], played: Sequence[str], preset: Any, *, where: str,
                      left_out: Collection[str], env_id: str | None = "MagLev-v0") -> str:
    """One line on scenario ``names`` a choice of scenarios lacks: a typo is unknown, but a set's
    scenario is not; it is another set's (``played``: the sets the choice plays, ``where`` how
    the message names them), one its set leaves out on ``preset`` (``left_out``: eddy-lag and
    saturation on textbook, its plant's model has no co-energy for them) or one the choice
    itself leaves out (a suite already cut down by :func:`select`); ``env_id``: the env whose
    plant ``preset`` names (the two-coil plant's ``mls`` leaves out what ``MagLev-v0``'s plays)."""
    of_set = {w: n for n, of in SET_SCENARIOS.items() for w in names if w in of}
    plant = f"{env_id}'s preset {preset!r}" if env_id not in (None, "MagLev-v0") else f"preset {preset!r}"
    unknown = [w for w in names if w not in of_set]
    parts = [f"unknown scenario(s) {unknown}"] if unknown else []
    parts += [f"{w!r} is in the {n} set, not in {where}" if n not in played else
              f"{w!r} is not played on {plant} (its plant's model does not carry the effect)" if w in left_out
              else f"{w!r} is not in this suite" for w, n in of_set.items()]
    return "; ".join(parts)


