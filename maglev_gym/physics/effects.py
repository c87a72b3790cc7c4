"""The neglected effects of seed 000 as switchable physics: names, parameters, sources.

Seed 000 lists what its model leaves out. Five of those effects act on the plant and are
written into the compiled model (:mod:`.model`, its ``full_*`` functions); two act on the
measurement and live in :mod:`maglev_gym.sensors`. Each is off unless named, and then the
plant is seed 000's (or seed 001's) exactly:

==================  =======================================================================
effect              what it adds (every term from one magnetic co-energy ``W'(z, i, i_2)``)
==================  =======================================================================
``thermal``         winding temperature ``T`` (neglected state 1):
                    ``C_th dT/dt = R(T) i^2 - (T - T_amb) / R_th``,
                    ``R(T) = R_20 (1 + 0.00393 (T - 20 C))``
``eddy``            eddy currents (neglected state 2): a shorted secondary winding on the
                    core (seed 000's coupled-coil Lagrangian with winding 2 closed on
                    ``R_e``): ``d/dt(lambda) = [u - R i, -R_e i_e]``
``saturation``      core saturation (nonlinearity 2): the magnetizing flux linkage
                    ``lambda_m = lambda_s tanh(L(z) i_m / lambda_s)``
``drag``            aerodynamic drag (nonlinearity 8): ``-1/2 rho C_d A v |v|``
``power_stage``     the drive (approximations 7, 8, nonlinearity 7): current limit, supply
                    sag ``E_eff = E - R_s i_s``, the freewheeling diode at zero duty
``sensor_lag``      the photodetector's bandwidth (approximation 5): a first-order lag
``ambient_light``   ambient light on the detector (approximation 6): an offset that drifts
                    slowly and flickers at twice the mains frequency
==================  =======================================================================

The magnetic circuit with effects is the T-equivalent of two windings on one core: winding 1
(the coil, current ``i``) and winding 2 (the eddy loop ``i_e``, or the second driven winding
of the two-coil plant) share a magnetizing branch that carries ``i_m = i + n i_2`` (``n``:
turns ratio of winding 2 to winding 1) and has the preset's inductance law ``L(z)``; each
winding adds a constant leakage ``L_l``. The co-energy

    W'(z, i, i_2) = 1/2 L_l1 i^2 + 1/2 L_l2 i_2^2 + W'_m(z, i_m)

with ``W'_m = 1/2 L(z) i_m^2`` (linear core) or ``(lambda_s^2 / L) ln cosh(L i_m / lambda_s)``
(saturating core) gives the flux linkages ``lambda_k = dW'/di_k``, the force ``F = dW'/dz`` and
the inductance matrix ``[[L_l1 + L, n L], [n L, L_l2 + n^2 L]]``: seed 000's
``T = 1/2 q'^T [[L1, M12], [M12, L2]] q'`` with ``L1 = L_l1 + L(z)``, ``L2 = L_l2 + n^2 L(z)``,
``M12 = n L(z)``. Without a second winding (``n = 0``) and without saturation this is seed
000's ``W' = 1/2 L(z) i^2``.

Parameters (:class:`EffectParams`) are per preset (:func:`default_effect_params`); docs/effects.md
tabulates them with their sources. Names are resolved by :func:`resolve_effects`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..checks import check_number, check_real_array

__all__ = [
    "EFFECT_NAMES",
    "PLANT_EFFECTS",
    "MEASUREMENT_EFFECTS",
    "EFFECT_BITS",
    "EFFECT_FIELDS",
    "ALPHA_COPPER",
    "MLS_RIG_EFFECTS",
    "T_REF",
    "STEEL_DENSITY",
    "EffectParams",
    "EffectSpec",
    "default_effect_params",
    "resolve_effects",
    "effect_mask",
    "plant_overrides",
    "measurement_overrides",
]

#: Effects that act on the plant (compiled into :mod:`.model`), in bit order.
PLANT_EFFECTS = ("thermal", "eddy", "saturation", "drag", "power_stage")
#: Effects that act on the measurement (:mod:`maglev_gym.sensors`).
MEASUREMENT_EFFECTS = ("sensor_lag", "ambient_light")
#: Every effect name, as ``effects=`` accepts them (``"all"`` is every one).
EFFECT_NAMES = PLANT_EFFECTS + MEASUREMENT_EFFECTS
#: The plant record's ``effects`` bit of each plant effect.
EFFECT_BITS = {name: 1 << k for k, name in enumerate(PLANT_EFFECTS)}

#: Temperature coefficient of copper's resistance at 20 C [1/K] (plant-data.md, "Drive and winding").
ALPHA_COPPER = 0.00393
#: Reference temperature of the presets' resistances [C].
T_REF = 20.0
#: Density of steel [kg/m^3], for ball sizes derived from the mass.
STEEL_DENSITY = 7850.0
#: Air at 20 C and 1 atm [kg/m^3].
AIR_DENSITY = 1.204
#: Drag coefficient of a smooth sphere, subcritical Reynolds numbers (about 1e3-2e5).
SPHERE_DRAG = 0.47

#: Each effect's parameters: a plant effect's fields of :class:`EffectParams`, a measurement
#: effect's of :class:`maglev_gym.sensors.SensorEffects`.
EFFECT_FIELDS = {
    "thermal": ("heat_capacity", "thermal_resistance", "ambient_temperature", "start_temperature"),
    "eddy": ("eddy_time", "eddy_fraction"),
    "saturation": ("saturation_flux",),
    "drag": ("ball_diameter", "drag_coefficient", "air_density"),
    "power_stage": ("current_limit", "supply_resistance", "diode_drop"),
    # the measurement effects' fields of maglev_gym.sensors.SensorEffects
    "sensor_lag": ("lag_time",),
    "ambient_light": ("ambient_offset", "ambient_drift", "ambient_time", "flicker", "mains_frequency"),
}


#: Upper ends of the effect parameters a user may set (``effects={name: {parameter: value}}``;
#: the episodes' draws scatter around them), and why: beyond them the model leaves what it
#: describes.
UPPER_BOUNDS = {
    "drag_coefficient": 2.0,  # C_d of bluff bodies: 0.4-1.3
    "air_density": 10.0,  # [kg/m^3] air up to about 8 bar
    "diode_drop": 5.0,  # [V] a few diodes in series
    "saturation_flux": 1e3,  # [Wb] a bench magnet's flux linkage is below 10 Wb
    "ball_diameter": 1.0,  # [m]
    "mains_frequency": 1e6,  # [Hz] mains 50/60 Hz, 400 Hz on aircraft, electronic ballasts tens of kHz
}
#: Lower ends, where a positive value can still break the model's arithmetic: a flux linkage
#: far below any iron core's underflows the saturation law's ratios.
LOWER_BOUNDS = {
    "saturation_flux": 1e-6,  # [Wb] a bench magnet's is tenths of a weber
}
#: The winding temperatures the thermal model takes [C].
TEMPERATURE_RANGE = (-100.0, 300.0)


@dataclass(frozen=True)
class EffectParams:
    """Parameters of the plant effects, SI units (temperatures in C). Floats, or arrays of
    one value per batch member.

    Attributes:
        heat_capacity: ``C_th`` of the winding [J/K], > 0.
        thermal_resistance: ``R_th`` from the winding to the air [K/W], > 0.
        ambient_temperature: ``T_amb`` [C].
        start_temperature: winding temperature at the start of an episode [C] (a coil that
            has been running starts warm); ``None``: ``T_amb``.
        eddy_time: ``tau_e`` [s], > 0: with the coil current held, the force-producing
            current follows a step of it with this time constant.
        eddy_fraction: ``k^2`` in (0, 1): the part of a coil current step whose force lags
            (the rest acts at once); the coupling of the coil and the eddy loop.
        saturation_flux: ``lambda_s`` [Wb], > 0: the flux linkage the core saturates at.
        ball_diameter: [m], > 0.
        drag_coefficient: ``C_d`` [-], >= 0.
        air_density: ``rho`` [kg/m^3], >= 0.
        current_limit: the drive's overcurrent limit [A], > 0.
        supply_resistance: ``R_s`` of the supply [ohm], >= 0.
        diode_drop: forward drop of the freewheeling diode [V], >= 0.
        source: where the values come from.
    """

    heat_capacity: Any
    thermal_resistance: Any
    eddy_time: Any
    eddy_fraction: Any
    saturation_flux: Any
    ball_diameter: Any
    current_limit: Any
    supply_resistance: Any
    diode_drop: Any
    ambient_temperature: Any = T_REF
    start_temperature: Any = None
    drag_coefficient: Any = SPHERE_DRAG
    air_density: Any = AIR_DENSITY
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name in ("source",) or (f.name == "start_temperature" and self.start_temperature is None):
                continue
            check_real_array(f"EffectParams.{f.name}", getattr(self, f.name))
        for name in ("heat_capacity", "thermal_resistance", "eddy_time", "saturation_flux", "ball_diameter",
                     "current_limit"):
            if not np.all(np.asarray(getattr(self, name)) > 0):
                raise ValueError(f"EffectParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("supply_resistance", "diode_drop", "drag_coefficient", "air_density"):
            if not np.all(np.asarray(getattr(self, name)) >= 0):
                raise ValueError(f"EffectParams.{name} must be >= 0, got {getattr(self, name)!r}")
        k2 = np.asarray(self.eddy_fraction)
        if not np.all((k2 > 0) & (k2 < 1)):
            raise ValueError(f"EffectParams.eddy_fraction must lie in (0, 1), got {self.eddy_fraction!r}")
        lo, hi = TEMPERATURE_RANGE
        for name in ("ambient_temperature", "start_temperature"):
            value = getattr(self, name)
            if value is not None and not np.all((np.asarray(value) >= lo) & (np.asarray(value) <= hi)):
                raise ValueError(f"EffectParams.{name} must lie in [{lo:g}, {hi:g}] C (where copper's linear R(T) "
                                 f"holds; below -234.5 C it would give R < 0), got {value!r}")

    def replace(self, **changes: Any) -> EffectParams:
        """A copy with some fields changed."""
        valid = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - valid, key=str)
        if unknown:
            raise ValueError(f"unknown effect parameter(s) {unknown}; valid: {sorted(valid - {'source'})}")
        return dataclasses.replace(self, **changes)

    @property
    def initial_temperature(self) -> Any:
        """The start temperature [C] (``T_amb`` where none is given)."""
        return self.ambient_temperature if self.start_temperature is None else self.start_temperature

    @property
    def drag_factor(self) -> Any:
        """``1/2 rho C_d A`` [kg/m]: the drag force is ``-drag_factor v |v|``."""
        return 0.5 * self.air_density * self.drag_coefficient * math.pi * 0.25 * np.asarray(self.ball_diameter) ** 2

    def as_dict(self) -> dict[str, Any]:
        """``{name: value}`` of every numeric parameter (the start temperature resolved)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "source"}
        out["start_temperature"] = self.initial_temperature
        return out


# -- per-preset values ----------------------------------------------------------------------
#: Winding temperature rise [K] of a continuous hold at the nominal gap: the thermal
#: resistance of every preset is chosen so that it rises this much (docs/effects.md derives it for mls).
HOLD_RISE = 20.0
#: Thermal time constant ``R_th C_th`` of the winding [s] (docs/effects.md's estimate for mls).
THERMAL_TIME = 1120.0
#: The eddy model's time constant and lagging fraction (chosen, docs/effects.md).
EDDY_TIME = 1.0e-3
EDDY_FRACTION = 0.5
#: Saturation flux linkage over the flux linkage at full current at the nominal gap.
SATURATION_MARGIN = 1.5
#: Freewheeling diode drop [V] (chosen, docs/effects.md).
DIODE_DROP = 0.7
#: The supply's source resistance over the coil's (mls's share: 0.5 of 4.84 ohm).
SUPPLY_RESISTANCE_FRACTION = 0.1
#: The current limit over the full-duty current E / R, and at least this many times the
#: holding current at the nominal gap (mls: 2.3 times; a drive whose protection trips just
#: above the hold would not be fitted to the rig).
CURRENT_LIMIT_FRACTION = 0.8
CURRENT_LIMIT_HOLD_FACTOR = 1.5
#: What the built-in ``mls`` preset's rig has in place of the rule's values (its
#: ``PRESETS`` entry applies them; a preset file or any other plant, whatever its name, gets
#: the rule): the INTECO ball of Bocchio's parameters_common.m (61.25 mm, 60.54 g there; the
#: preset's mass is the manual's 57.1 g), a 2 A bridge channel and 0.5 ohm of supply and leads
#: out of the preset's R (chosen, docs/effects.md).
MLS_RIG_EFFECTS = {"ball_diameter": 61.25e-3, "current_limit": 2.0, "supply_resistance": 0.5}


def default_effect_params(plant: Any) -> EffectParams:
    """The effect parameters of a scalar plant (:class:`~.params.PlantParams`), by one rule
    for every plant, its name aside (docs/effects.md has the derivation of each value; a
    built-in preset whose rig publishes some of them replaces those in its ``PRESETS`` entry,
    mls's :data:`MLS_RIG_EFFECTS`):

    * thermal: ``R_th = 20 K / P_hold`` with ``P_hold = R i_hold^2`` at the nominal gap (a
      continuous hold warms the winding by 20 K, the mls estimate), ``C_th = 1120 s / R_th``;
    * eddy: ``tau_e = 1 ms``, ``k^2 = 0.5``;
    * saturation: ``lambda_s = 1.5 L(z_nom) u(1) / R``, ``u(1)`` the drive's volts at full duty;
    * drag: a solid steel sphere of the mass;
    * power stage: a 0.7 V diode, ``R_s = 0.1 R`` and a current limit ``max(0.8 u(1) / R, 1.5 i_hold)``.
    """
    p = plant
    z_nom = np.asarray(p.z_nominal, dtype=float)
    L_nom, k_f, _ = p.magnetics.coefficients(z_nom)  # the linear law's L and force per A^2 there
    i_hold = np.sqrt(-np.asarray(p.m) * np.asarray(p.g) / k_f)
    r_th = HOLD_RISE / (np.asarray(p.R) * i_hold**2)
    i_full = np.maximum(np.asarray(p.coil_voltage(1.0)), 1e-9) / np.asarray(p.R)
    diameter = (6.0 * np.asarray(p.m, dtype=float) / (math.pi * STEEL_DENSITY)) ** (1.0 / 3.0)
    return EffectParams(
        heat_capacity=_plain(THERMAL_TIME / r_th),
        thermal_resistance=_plain(r_th),
        eddy_time=EDDY_TIME,
        eddy_fraction=EDDY_FRACTION,
        saturation_flux=_plain(SATURATION_MARGIN * np.asarray(L_nom) * i_full),
        ball_diameter=_plain(diameter),
        current_limit=_plain(np.maximum(CURRENT_LIMIT_FRACTION * i_full, CURRENT_LIMIT_HOLD_FACTOR * i_hold)),
        supply_resistance=_plain(SUPPLY_RESISTANCE_FRACTION * np.asarray(p.R)),
        diode_drop=DIODE_DROP,
        source="docs/effects.md (derived per preset by maglev_gym.physics.effects.default_effect_params)",
    )


def _plain(x: Any) -> Any:
    a = np.asarray(x, dtype=float)
    return float(a) if a.ndim == 0 else a


# -- names ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class EffectSpec:
    """Resolved ``effects=``: the names switched on, in :data:`EFFECT_NAMES` order, and
    parameter overrides ``{effect: {parameter: value}}``."""

    names: tuple[str, ...] = ()
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def plant(self) -> tuple[str, ...]:
        return tuple(n for n in self.names if n in PLANT_EFFECTS)

    @property
    def measurement(self) -> tuple[str, ...]:
        return tuple(n for n in self.names if n in MEASUREMENT_EFFECTS)

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def __bool__(self) -> bool:
        return bool(self.names)


def resolve_effects(spec: Any, allowed: tuple[str, ...] = EFFECT_NAMES, *, what: str = "effects") -> EffectSpec:
    """``effects=`` as an :class:`EffectSpec`.

    Accepted: ``None``, ``"none"`` or ``[]`` (every effect off), ``"all"`` (every one of
    ``allowed``), a name, a list or tuple of names, an :class:`EffectSpec`, or a dict
    ``{name: {parameter: value}}`` (those effects on, with parameters overridden; ``{name:
    {}}`` or ``{name: None}`` for the preset's values).

    An :class:`EffectSpec`'s fields as a dict, ``{"names": [...], "overrides": {...}}``, are
    that spec: ``dataclasses.asdict`` writes one so, and with it the JSON of the Gymnasium
    spec of an env made with ``effects=EffectSpec(...)`` (``env.spec.to_json()``).

    Raises:
        TypeError: a value of another type (a bool, a number), or overrides that are not a dict.
        ValueError: an unknown name, listing ``allowed``.
    """
    if isinstance(spec, dict) and set(spec) == {"names", "overrides"}:  # no effect has either name
        names, overrides = spec["names"], spec["overrides"]
        if not isinstance(names, (list, tuple)) or not isinstance(overrides, dict):
            raise TypeError(f"{what} as an EffectSpec's fields needs names a list of effect names and overrides a "
                            f"dict {{name: {{parameter: value}}}}, got {spec!r}")
        stray = sorted(set(overrides) - set(names), key=str)
        if stray:
            raise ValueError(f"{what} as an EffectSpec's fields overrides effect(s) {stray} that names {list(names)} "
                             "leaves off; an effect's overrides need its name in names")
        spec = {name: overrides.get(name) for name in names}  # the {name: {parameter: value}} form, checked below
    if isinstance(spec, EffectSpec):
        names, overrides = list(spec.names), dict(spec.overrides)
    elif spec is None or (isinstance(spec, str) and spec == "none"):
        names, overrides = [], {}
    elif isinstance(spec, str):
        names, overrides = (list(allowed) if spec == "all" else [spec]), {}
    elif isinstance(spec, dict):
        names, overrides = list(spec), {}
        for name, values in spec.items():
            if values is None:
                continue
            if not isinstance(values, dict):
                raise TypeError(f"{what}[{name!r}] must be a dict of parameter overrides or None, got {values!r}")
            if values:
                overrides[name] = dict(values)
    elif isinstance(spec, (list, tuple)):
        names, overrides = list(spec), {}
    else:
        raise TypeError(
            f"{what} must be None, 'none', 'all', an effect name, a list of names or a dict "
            f"{{name: {{parameter: value}}}}, got {spec!r}; valid names: {list(allowed)}"
        )
    for name in names:
        if not isinstance(name, str):
            raise TypeError(f"{what} names must be strings, got {name!r}; valid: {list(allowed)}")
        if name == "all":
            raise ValueError(f"'all' cannot be combined with other names in {what}; give 'all' alone")
        if name not in allowed:
            raise ValueError(f"unknown effect {name!r} in {what}; valid: {list(allowed)} (or 'all', 'none')")
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise ValueError(f"{what} names {twice} more than once; give each effect once")
    for name, values in overrides.items():
        valid = EFFECT_FIELDS.get(name)
        if valid is not None:
            unknown = sorted(set(values) - set(valid), key=str)
            if unknown:
                raise ValueError(f"unknown parameter(s) {unknown} of effect {name!r}; valid: {list(valid)}")
        for param, value in values.items():
            if value is None and param == "start_temperature":
                continue  # the ambient temperature
            lo, hi = TEMPERATURE_RANGE if param.endswith("_temperature") else (LOWER_BOUNDS.get(param), UPPER_BOUNDS.get(param))
            check_number(f"{what}[{name!r}].{param}", value, lo, hi)  # one real number (TypeError for a list)
    ordered = tuple(n for n in EFFECT_NAMES if n in set(names))
    return EffectSpec(ordered, overrides)


def effect_mask(names: Any) -> int:
    """The plant record's ``effects`` bits of the plant effects among ``names``."""
    mask = 0
    for name in names:
        mask |= EFFECT_BITS.get(name, 0)
    return mask


def plant_overrides(spec: EffectSpec) -> dict[str, Any]:
    """The :class:`EffectParams` fields the overrides of ``spec``'s plant effects set."""
    out: dict[str, Any] = {}
    for name, values in spec.overrides.items():
        if name in PLANT_EFFECTS:
            out.update(values)
    return out


def measurement_overrides(spec: EffectSpec) -> dict[str, Any]:
    """The :class:`maglev_gym.sensors.SensorEffects` fields the overrides of ``spec``'s
    measurement effects set."""
    out: dict[str, Any] = {}
    for name, values in spec.overrides.items():
        if name in MEASUREMENT_EFFECTS:
            out.update(values)
    return out
