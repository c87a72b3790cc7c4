"""Plant parameter sets and the sourced presets.

:class:`PlantParams` is plain data: a frozen dataclass whose numeric fields are floats (one
plant) or numpy arrays of shape ``(N,)`` (a batch with one value per member). Every function in
:mod:`maglev_gym.physics` broadcasts over them, so a batch of randomised plants is simulated by
the same code as the nominal one.

Sources are ``shared/reference/plant-data.md`` (entries 1-4) and the two seed documents.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._jit import records
from ..checks import check_real_array
from . import model
from .effects import EFFECT_BITS, MLS_RIG_EFFECTS, EffectParams, default_effect_params, effect_mask
from .magnetics import (
    ExponentialInductance,
    HyperbolicInductance,
    MagneticLaw,
    OffsetInverseInductance,
    TextbookMagnetics,
)

__all__ = ["PlantParams", "SecondWinding", "PRESETS", "PLANT_DTYPE", "preset", "preset_names", "stack_params", "GRAVITY",
           "drive_voltage", "drive_duty", "drive_voltage_slope"]

#: Standard gravity used by every preset [m/s^2] (seed 001 uses 9.81).
GRAVITY = 9.81

_NUMERIC = ("m", "R", "E", "b", "g", "z_max", "z_nominal", "u_offset", "u_knee")
#: the numeric fields the compiled model reads (all but the nominal gap)
_RECORD_NUMERIC = ("m", "R", "E", "b", "g", "z_max", "u_offset", "u_knee")
#: A batch's repr shows this many members' values at each end of its arrays (all of them up to
#: twice as many members).
REPR_EDGE_MEMBERS = 3

#: One member's plant as the compiled model reads it (:mod:`.model`): the numeric fields of
#: :class:`PlantParams` (SI units; ``u_knee`` the drive's knee width, 0: the affine drive) and the magnetic law as its code (``LAW_CODES``) and the
#: fields ``L_inf, L0, a, K`` its ``RECORD_FIELDS`` map onto (those a law does not use are 0).
#: The rest describes the effects (:mod:`.effects`) and a second winding: ``effects`` holds
#: the bits of the plant effects switched on (0: seed 000's plant, run by the three-state
#: model); winding 2 is the eddy loop (``eddy``) or the two-coil plant's second driven
#: winding (``driven2``), coupled through the turns ratio ``n2`` (0: no winding 2) with the
#: leakages ``L_leak1``, ``L_leak2`` and resistance ``R2``; the other fields are
#: :class:`~.effects.EffectParams`' (``drag_k = 1/2 rho C_d A``).
PLANT_DTYPE = np.dtype(
    [("m", "f8"), ("R", "f8"), ("E", "f8"), ("b", "f8"), ("g", "f8"), ("z_max", "f8"),
     ("u_offset", "f8"), ("u_knee", "f8"), ("unipolar", "b1"),
     ("law", "i8"), ("L_inf", "f8"), ("L0", "f8"), ("a", "f8"), ("K", "f8"),
     ("effects", "i8"), ("bipolar", "b1"), ("driven2", "b1"),
     ("n2", "f8"), ("R2", "f8"), ("L_leak1", "f8"), ("L_leak2", "f8"),
     ("T_amb", "f8"), ("C_th", "f8"), ("R_th", "f8"),
     ("eddy_time", "f8"), ("eddy_fraction", "f8"), ("flux_sat", "f8"), ("drag_k", "f8"),
     ("i_limit", "f8"), ("R_supply", "f8"), ("V_diode", "f8")],
    align=True,
)
#: The :class:`~.effects.EffectParams` fields the plant record holds as they are, each with its
#: :data:`PLANT_DTYPE` field: the one map :meth:`PlantParams.records` writes and
#: :meth:`PlantParams.from_records` reads back (``drag_k`` is derived, ``EffectParams.drag_factor``,
#: and written by hand in both). An effect parameter the compiled model reads needs a field
#: there and an entry here (docs/architecture.md, "Adding an effect").
EFFECT_RECORD_FIELDS = {
    "ambient_temperature": "T_amb", "heat_capacity": "C_th", "thermal_resistance": "R_th",
    "eddy_time": "eddy_time", "eddy_fraction": "eddy_fraction", "saturation_flux": "flux_sat",
    "current_limit": "i_limit", "supply_resistance": "R_supply", "diode_drop": "V_diode",
}


@dataclass(frozen=True)
class SecondWinding:
    """The second driven winding of a two-coil plant (seed 000's coupled coils), on the same
    core as the first: the magnetizing current is ``i_m = i_1 + turns_ratio i_2``.

    Attributes:
        R: its circuit resistance [ohm], > 0.
        turns_ratio: ``n = N_2 / N_1`` [-], > 0.
        leakage1: winding 1's leakage inductance [H], >= 0.
        leakage2: winding 2's leakage inductance [H], > 0.
    """

    R: Any
    turns_ratio: Any
    leakage1: Any
    leakage2: Any

    def __post_init__(self) -> None:
        for name in ("R", "turns_ratio", "leakage1", "leakage2"):
            arr = check_real_array(f"SecondWinding.{name}", getattr(self, name))
            if not np.all(arr > 0 if name != "leakage1" else arr >= 0):
                raise ValueError(f"SecondWinding.{name} must be {'>= 0' if name == 'leakage1' else '> 0'}, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of one plant (or of a batch of plants), SI units.

    Attributes:
        name: preset name or a free label.
        m: ball mass [kg], > 0.
        R: total circuit resistance (winding, leads, bridge, supply) [ohm], > 0.
        E: supply voltage [V], > 0; the coil voltage is ``u = E w + u_offset`` with duty ``w``
            in [0, 1] (seed 000 eq. 1: ``u = E w``), through the knee ``u_knee`` if it has one.
        magnetics: the inductance/force law (:mod:`maglev_gym.physics.magnetics`).
        z_max: end of travel [m]: the gap range is ``[0, z_max]``.
        z_nominal: nominal operating gap [m], inside ``(0, z_max)``.
        b: viscous friction coefficient [N s/m], >= 0 (seed 000 neglects it: b = 0).
        g: gravity [m/s^2].
        u_offset: coil voltage at zero duty [V] (0 for an ideal drive; a rig's driver can map
            its command to volts with an offset, which calibration finds).
        u_knee: the drive's knee width [V], >= 0. 0 (the default): the affine drive ``u = E w +
            u_offset``, exactly. ``> 0``: the knee drive ``u = u_knee ln(1 + exp((E w + u_offset)
            / u_knee))``, a softplus of the affine map, which follows it where it is well above
            zero and bends smoothly towards 0 V instead of crossing it (a rig's PWM driver whose
            average voltage leaves the line at low duty; :func:`~.model.coil_voltage`). Its
            volts are > 0, so the current it drives never reverses.
        unipolar: the drive cannot reverse the current (a freewheeling diode across the coil
            holds it at ``i >= 0``); ``False`` is the seed model, whose ``u >= 0`` never
            drives the current below zero anyway.
        bipolar: the drive applies either polarity, duty ``w`` in ``[-1, 1]`` (an H-bridge
            in locked anti-phase, Hafner's +-60 V rig); ``False``: ``w`` in ``[0, 1]``.
        second_winding: a second driven winding on the core (:class:`SecondWinding`, the
            two-coil plant), or ``None``.
        effect_params: the parameters of the effects (:class:`~.effects.EffectParams`);
            ``None``: derived from this plant (:func:`~.effects.default_effect_params`). They
            act only where an effect is switched on. ``==`` leaves them out (as ``source``):
            two plants that differ only here compare equal, so compare ``effect_params``
            itself where the effects are on.
        source: where the numbers come from.
    """

    name: str
    m: Any
    R: Any
    E: Any
    magnetics: MagneticLaw
    z_max: Any
    z_nominal: Any
    b: Any = 0.0
    g: Any = GRAVITY
    u_offset: Any = 0.0
    u_knee: Any = 0.0
    unipolar: bool = False
    bipolar: bool = False
    second_winding: SecondWinding | None = None
    effect_params: EffectParams | None = field(default=None, compare=False)
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        for key in _NUMERIC:
            check_real_array(f"PlantParams.{key}", getattr(self, key))
        for key in ("m", "R", "E", "z_max", "g"):
            if not np.all(np.asarray(getattr(self, key)) > 0):
                raise ValueError(f"PlantParams.{key} must be > 0, got {getattr(self, key)!r}")
        for key in ("unipolar", "bipolar"):
            if not isinstance(getattr(self, key), (bool, np.bool_)):
                raise TypeError(f"PlantParams.{key} must be a bool, got {getattr(self, key)!r}")
        if self.second_winding is not None and not isinstance(self.second_winding, SecondWinding):
            raise TypeError(f"PlantParams.second_winding must be a SecondWinding or None, got {self.second_winding!r}")
        for key in ("b", "u_knee"):
            if not np.all(np.asarray(getattr(self, key)) >= 0):
                raise ValueError(f"PlantParams.{key} must be >= 0, got {getattr(self, key)!r}")
        zn, zm = np.asarray(self.z_nominal), np.asarray(self.z_max)
        if not np.all((zn > 0) & (zn < zm)):
            raise ValueError(
                f"PlantParams.z_nominal must lie in (0, z_max={self.z_max!r}), got {self.z_nominal!r}"
            )
        if not isinstance(self.magnetics, MagneticLaw):
            raise TypeError(
                f"PlantParams.magnetics must be a MagneticLaw (maglev_gym.physics.magnetics), got {self.magnetics!r}"
            )
        if self.effect_params is None:
            object.__setattr__(self, "effect_params", default_effect_params(self))
        elif not isinstance(self.effect_params, EffectParams):
            raise TypeError(f"PlantParams.effect_params must be EffectParams or None, got {self.effect_params!r}")

    @property
    def windings(self) -> int:
        """Driven windings: 1, or 2 for a two-coil plant."""
        return 1 if self.second_winding is None else 2

    @functools.cached_property
    def batch_size(self) -> int | None:
        """``N`` if any field holds per-member arrays, else ``None`` (fields are frozen: computed once)."""
        sizes = set()
        for v in _leaf_values(self):
            if isinstance(v, np.ndarray) and v.ndim > 0:
                sizes.add(v.size)
            elif isinstance(v, (list, tuple)) and np.ndim(v) > 0:
                sizes.add(np.size(v))
        if len(sizes) > 1:
            raise ValueError(f"batched PlantParams fields have different sizes {sorted(sizes)}")
        return sizes.pop() if sizes else None

    def __repr__(self) -> str:
        """The dataclass's repr, with each per-member array of a batch cut to its first and
        last :data:`REPR_EDGE_MEMBERS` values: a batch's two dozen arrays (a vector env's
        ``sampled_params``) were printed whole, some 190 kB for 1000 members."""
        with np.printoptions(threshold=2 * REPR_EDGE_MEMBERS, edgeitems=REPR_EDGE_MEMBERS):
            parts = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self) if f.repr)
        return f"{type(self).__name__}({parts})"

    def with_bipolar_drive(self, option: str = "bipolar", preset: str | None = None) -> PlantParams:
        """This plant driven by a bipolar drive (duty in ``[-1, 1]``, an H-bridge: Hafner's rig),
        its affine map ``E w + u_offset`` then reaching negative volts; ``ValueError``, naming
        ``option`` (the caller's name for the switch) and ``preset`` (as the caller spelt it;
        ``None``: this plant's name), for a one-way drive (``unipolar``, or a knee, whose volts
        never go negative: a calibrated rig's)."""
        if self.unipolar or np.any(np.asarray(self.u_knee) > 0):
            # which of the two it has: a knee alone is no unipolar drive
            raise ValueError(f"{option}: preset {preset or self.name!r} has a one-way drive ({'unipolar, ' if self.unipolar else ''}knee "
                             f"{float(np.max(self.u_knee)):.4g} V): its volts never go negative; allowed: a preset with an "
                             f"affine drive ({', '.join(preset_names())}), or no bipolar drive")
        return self.replace(bipolar=True)

    def replace(self, **changes: Any) -> PlantParams:
        """A copy with some fields changed; magnetics fields can be given as ``L0=...`` etc."""
        law_names = {f.name for f in dataclasses.fields(self.magnetics)}
        law_changes = {k: changes.pop(k) for k in list(changes) if k in law_names}
        own = {f.name for f in dataclasses.fields(self)}
        unknown = set(changes) - own
        if unknown:
            valid = sorted((own - {"magnetics"}) | law_names)
            raise ValueError(f"unknown plant parameter(s) {sorted(unknown)}; valid: {valid}")
        if law_changes:
            changes["magnetics"] = self.magnetics.replace(**law_changes)
        return dataclasses.replace(self, **changes)

    def member(self, k: int) -> PlantParams:
        """The ``k``-th member of a batch as a scalar parameter set."""

        def pick(v: Any) -> Any:
            return float(np.asarray(v)[k]) if np.ndim(v) > 0 else v

        law = self.magnetics
        law = law.replace(**{f.name: pick(getattr(law, f.name)) for f in dataclasses.fields(law)})
        own = {key: pick(getattr(self, key)) for key in _NUMERIC}
        ep = self.effect_params
        ep = ep.replace(**{f.name: pick(getattr(ep, f.name)) for f in dataclasses.fields(ep)
                           if f.name != "source" and getattr(ep, f.name) is not None})
        sw = self.second_winding
        if sw is not None:
            sw = dataclasses.replace(sw, **{f.name: pick(getattr(sw, f.name)) for f in dataclasses.fields(sw)})
        return dataclasses.replace(self, magnetics=law, effect_params=ep, second_winding=sw, **own)

    def records(self, n: int | None = None, effects: Any = ()) -> np.ndarray:
        """The plant as an array of :data:`PLANT_DTYPE` records, one per member (``n`` copies
        of a scalar parameter set, or the batch's ``N``; one when both are ``None``), with the
        plant effects ``effects`` (names, :data:`~.effects.PLANT_EFFECTS`) switched on."""
        size = self.batch_size or n or 1
        out = records(np.zeros(size, PLANT_DTYPE))
        for key in _RECORD_NUMERIC:
            out[key] = getattr(self, key)
        out["unipolar"] = self.unipolar
        out["bipolar"] = self.bipolar
        for key, value in self.magnetics.record_values().items():
            out[key] = value
        ep = self.effect_params
        mask = effect_mask(effects)
        out["effects"] = mask
        for own, rec in EFFECT_RECORD_FIELDS.items():
            out[rec] = getattr(ep, own)
        out["drag_k"] = ep.drag_factor
        sw = self.second_winding
        if sw is not None:
            if mask & EFFECT_BITS["eddy"]:
                raise ValueError(
                    "the eddy effect needs winding 2 of the model for the eddy loop, which the two-coil "
                    "plant's second driven winding occupies; allowed on a two-coil plant: "
                    f"{[k for k in EFFECT_BITS if k != 'eddy']}"
                )
            out["driven2"] = True
            out["n2"], out["R2"], out["L_leak1"], out["L_leak2"] = sw.turns_ratio, sw.R, sw.leakage1, sw.leakage2
        elif mask & EFFECT_BITS["eddy"]:
            # the eddy loop referred to the coil's turns (n = 1): with the coil current held,
            # the magnetizing current lags a step with tau_e = (L + L_le) / R_e, and k^2 =
            # L / (L + L_le) of the step lags (docs/effects.md), L at the nominal gap
            L_nom = np.asarray(self.magnetics.coefficients(np.asarray(self.z_nominal, dtype=float))[0])
            k2 = np.asarray(ep.eddy_fraction)
            out["n2"] = 1.0
            out["L_leak2"] = L_nom * (1.0 - k2) / k2
            out["R2"] = L_nom / (k2 * np.asarray(ep.eddy_time))
        else:
            out["L_leak2"] = 1.0  # no winding 2: i_2 = 0 stays 0 (a placeholder keeps its row regular)
        if mask & EFFECT_BITS["power_stage"]:
            check_supply_resistance(out)
        return out

    @classmethod
    def from_records(cls, template: PlantParams, records: np.ndarray) -> PlantParams:
        """A batch of ``template``'s kind (its name, law type, nominal gap) with the members'
        values from :data:`PLANT_DTYPE` records (the inverse of :meth:`records`)."""
        law = template.magnetics
        law_values = {own: records[rec].copy() for own, rec in law.RECORD_FIELDS.items()}
        own = {key: records[key].copy() for key in _RECORD_NUMERIC}
        ep = template.effect_params
        area = np.pi * 0.25 * np.asarray(ep.ball_diameter) ** 2
        ep = ep.replace(
            **{own: records[rec].copy() for own, rec in EFFECT_RECORD_FIELDS.items()},
            drag_coefficient=records["drag_k"] / (0.5 * np.asarray(ep.air_density) * area),
        )
        sw = template.second_winding
        if sw is not None:
            sw = SecondWinding(R=records["R2"].copy(), turns_ratio=records["n2"].copy(),
                               leakage1=records["L_leak1"].copy(), leakage2=records["L_leak2"].copy())
        return dataclasses.replace(template, magnetics=law.replace(**law_values), effect_params=ep, second_winding=sw, **own)

    def coil_voltage(self, duty: Any) -> Any:
        """The drive's coil voltage [V] for duty ``w`` (:func:`drive_voltage` on this plant's
        ``E``, ``u_offset`` and ``u_knee``)."""
        return drive_voltage(self.E, self.u_offset, self.u_knee, check_real_array("duty", duty))

    def duty_for(self, voltage: Any) -> Any:
        """The duty whose coil voltage is ``voltage`` (the inverse of :meth:`coil_voltage`;
        with a knee, ``-inf`` for ``u <= 0``, which no duty gives)."""
        return drive_duty(self.E, self.u_offset, self.u_knee, check_real_array("voltage", voltage))

    def coil_voltage_slope(self, duty: Any) -> Any:
        """``du/dw`` [V per unit duty] of :meth:`coil_voltage` at duty ``w`` (the input gain
        of the linearisation in duty)."""
        return drive_voltage_slope(self.E, self.u_offset, self.u_knee, check_real_array("duty", duty))

    def as_dict(self) -> dict[str, Any]:
        """Flat ``{name: value}`` of every numeric parameter, magnetics included."""
        out: dict[str, Any] = {key: getattr(self, key) for key in _NUMERIC}
        for f in dataclasses.fields(self.magnetics):
            out[f.name] = getattr(self.magnetics, f.name)
        if self.second_winding is not None:
            sw = self.second_winding
            out.update(R2=sw.R, turns_ratio=sw.turns_ratio, leakage1=sw.leakage1, leakage2=sw.leakage2)
        return out


def _on_arrays(loop: Any, *values: Any) -> Any:
    """``loop`` (a compiled ``*_at`` loop of :mod:`.model`) on ``values`` broadcast together,
    in their broadcast shape (a number for numbers)."""
    arrays = [np.asarray(v, dtype=float) for v in values]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    out = loop(*(np.ascontiguousarray(np.broadcast_to(a, shape)).reshape(-1) for a in arrays))
    return out.reshape(shape) if shape else out[0]


def lowest_duty(bipolar: Any) -> Any:
    """The drive's lowest duty ``w_min``: -1 for a bipolar drive (an H-bridge reverses the coil
    voltage), else 0 (duty in ``[w_min, 1]``); a float for a flag, an array for an array of them."""
    out = np.where(bipolar, -1.0, 0.0)
    return float(out) if out.ndim == 0 else out


def drive_voltage(E: Any, u_offset: Any, u_knee: Any, duty: Any) -> Any:
    """The drive's coil voltage [V] at duty ``w``, on arrays (broadcast): the compiled
    :func:`~.model.coil_voltage`'s map ``x = E w + u_offset`` through the knee
    :func:`~.model.drive_knee` (``u_knee ln(1 + exp(x / u_knee))``; ``x`` where ``u_knee`` is 0)."""
    return _on_arrays(model.drive_voltage_at, E, u_offset, u_knee, duty)


def drive_duty(E: Any, u_offset: Any, u_knee: Any, voltage: Any) -> Any:
    """The duty whose coil voltage is ``voltage`` (the inverse of :func:`drive_voltage`, the
    compiled :func:`~.model.duty_of`: ``-inf`` for ``u <= 0`` with a knee)."""
    return _on_arrays(model.drive_duty_at, E, u_offset, u_knee, voltage)


def drive_voltage_slope(E: Any, u_offset: Any, u_knee: Any, duty: Any) -> Any:
    """``du/dw`` [V per unit duty] of :func:`drive_voltage` (the compiled
    :func:`~.model.coil_voltage_slope`): ``E``, times the logistic ``1 / (1 + exp(-x / u_knee))``
    of the affine volts ``x`` with a knee."""
    return _on_arrays(model.drive_voltage_slope_at, E, u_offset, u_knee, duty)


def _leaf_values(p: PlantParams) -> list[Any]:
    values = [getattr(p, key) for key in _NUMERIC]
    values += [getattr(p.magnetics, f.name) for f in dataclasses.fields(p.magnetics)]
    for part in (p.effect_params, p.second_winding):
        if part is not None:
            values += [getattr(part, f.name) for f in dataclasses.fields(part)]
    return values


def stack_params(members: Sequence[PlantParams]) -> PlantParams:
    """Stack scalar parameter sets into a batch (arrays of shape ``(N,)``): one plant each, of
    one law type, drive kind (``unipolar``, ``bipolar``) and number of windings, which a batch
    holds once."""
    members = list(members)
    if not members:
        raise ValueError("stack_params needs at least one member")
    for k, p in enumerate(members):
        if not isinstance(p, PlantParams):
            raise TypeError(f"stack_params: member {k} must be a PlantParams, got {p!r}")
        if p.batch_size is not None:
            raise ValueError(f"stack_params: member {k} is a batch of {p.batch_size} plants; give scalar "
                             "plants (PlantParams.member(j) is one)")
    first = members[0]
    shared = {"magnetics law type": lambda p: type(p.magnetics).__name__, "unipolar setting": lambda p: p.unipolar,
              "bipolar setting": lambda p: p.bipolar, "number of windings": lambda p: p.windings}
    for what, value in shared.items():
        for k, p in enumerate(members):
            if value(p) != value(first):
                raise ValueError(f"stack_params: all members must share one {what}; member 0 has {value(first)!r}, "
                                 f"member {k} {value(p)!r}")
    law_fields = [f.name for f in dataclasses.fields(first.magnetics)]
    law = first.magnetics.replace(
        **{k: np.array([getattr(p.magnetics, k) for p in members], dtype=float) for k in law_fields}
    )
    own = {k: np.array([getattr(p, k) for p in members], dtype=float) for k in _NUMERIC}
    ep = first.effect_params
    ep = ep.replace(**{f.name: np.array([getattr(p.effect_params, f.name) if f.name != "start_temperature"
                                         else p.effect_params.initial_temperature for p in members], dtype=float)
                       for f in dataclasses.fields(ep) if f.name != "source"})
    sw = first.second_winding
    if sw is not None:
        sw = SecondWinding(**{f.name: np.array([getattr(p.second_winding, f.name) for p in members], dtype=float)
                              for f in dataclasses.fields(sw)})
    return dataclasses.replace(first, magnetics=law, effect_params=ep, second_winding=sw, **own)


def check_supply_resistance(records: np.ndarray, what: str = "the plant") -> None:
    """Refuse one-coil plant records (``power_stage`` on) whose supply resistance ``R_s`` is not
    below the coil's ``R``: ``R`` lumps ``R_s`` in (seed 000), and the coil keeps ``R - R_s``
    (:func:`~.model.winding_resistances`)."""
    bad = ~records["driven2"] & ~(records["R_supply"] < records["R"])
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"EffectParams.supply_resistance must be below the coil's resistance R (which lumps the supply's in, "
            f"seed 000; the power stage leaves the coil R - R_s): {what} has R_s = {records['R_supply'][j]:.4g} ohm "
            f"against R = {records['R'][j]:.4g} ohm")


def _with_rig_effects(p: PlantParams, **published: Any) -> PlantParams:
    """``p`` with the effect parameters its rig's sources give (``EffectParams`` fields) in
    place of :func:`~.effects.default_effect_params`' rule: a built-in preset's own, which no
    other plant of its name (a preset file ``mls.yaml``) takes."""
    ep = p.effect_params
    return dataclasses.replace(p, effect_params=ep.replace(
        **published, source=f"{ep.source}; {', '.join(published)}: the {p.name} rig's (its PRESETS entry)"))


PRESETS: dict[str, PlantParams] = {
    # plant-data.md entry 1: INTECO MLS, the rig seed 000 describes (E = 12.19 V from the seed).
    # L0 = 2 FemP1 = 0.035042 H, a = FemP2 = 5.8231e-3 m (force fit); R = E / ki = 4.84 ohm
    # from the manual's current model (its offset ci = 0.0243 A and lowest duty 0.00498 are
    # left out: the seed's u = E w; 2.7 % less current at the hold); L_inf = 0.10 H from the
    # measured L far from the magnet (102.1 mH at 23 mm; the preset's L / R is 21-28 ms
    # against the measured 25-30 ms). The INTECO sensor saturates near 20 mm, hence the
    # 0-20 mm travel; 8 mm is mid-range (equilibrium current 0.86 A, duty 0.34). Its ball,
    # bridge and supply are the rig's (effects.MLS_RIG_EFFECTS), the other effect values the rule's.
    "mls": _with_rig_effects(PlantParams(
        name="mls",
        m=0.0571,
        R=4.84,
        E=12.19,
        magnetics=ExponentialInductance(L_inf=0.10, L0=0.035042, a=5.8231e-3),
        z_max=0.020,
        z_nominal=0.008,
        b=0.0,
        source="INTECO MLS manual values (plant-data.md entry 1); seed 000 (E = 12.19 V)",
    ), **MLS_RIG_EFFECTS),
    # seed 001 / plant-data.md entry 4. The seed gives no supply: E = 12 V (the 12 V class of the
    # seed-000 rig) puts its sample equilibrium u0 = 7 V at duty 0.583, with headroom both ways.
    # The gap at full duty is K (E/R)^2 / (m g) = 29.4 mm, hence the 30 mm travel.
    "textbook": PlantParams(
        name="textbook",
        m=0.05,
        R=1.0,
        E=12.0,
        magnetics=TextbookMagnetics(L=0.01, K=1.0e-4),
        z_max=0.030,
        z_nominal=1.0e-4 * 7.0**2 / (0.05 * GRAVITY * 1.0**2),  # seed 001: y0 = K u0^2/(m g R^2)
        b=0.0,
        source="seed 001 (Prieur, ECES 511 analytic solution); E chosen here (12 V)",
    ),
    # plant-data.md entry 2: Khalil, Nonlinear Systems, exercise 12.8, u in [0, 15] V.
    # Equilibrium current (a + z) sqrt(2 m g / (L0 a)): 6.3 A at the 5 cm nominal gap. The
    # exercise gives no travel: 10 cm (twice the law's length a) and its middle are chosen here.
    "khalil": PlantParams(
        name="khalil",
        m=0.1,
        R=1.0,
        E=15.0,
        magnetics=HyperbolicInductance(L1=0.02, L0=0.01, a=0.05),
        z_max=0.10,
        z_nominal=0.05,
        b=0.001,
        source="Khalil, Nonlinear Systems, ex. 12.8 (plant-data.md entry 2); travel and nominal gap chosen here",
    ),
    # plant-data.md entry 3: Hafner & Riedmiller 2011, u in [-60, 60] V, setpoint about 6.5 mm,
    # a 4 ms control step (the env's default period stays 2 ms: control_period=0.004 is theirs).
    # The default drive is one-way (duty in [0, 1]), E = 60 V keeping the positive half; the
    # force depends on i^2, so the negative half only speeds up demagnetisation, and
    # drive={"bipolar": True} gives it (duty in [-1, 1]). The 15 mm travel is chosen here:
    # plant-data.md gives none, and the benchmark's implementations (SimionZoo's
    # magneticlevitation.cpp, GRL's maglev.cpp) keep the ball within 0-13 mm, the setpoint
    # mid-travel; a preset file gives theirs (docs/sources.md, "The presets against their sources").
    "hafner": PlantParams(
        name="hafner",
        m=0.8,
        R=11.68,
        E=60.0,
        magnetics=OffsetInverseInductance(L_inf=0.8052, xi=0.001599, x_inf=0.007),
        z_max=0.015,
        z_nominal=0.0065,
        b=0.0,
        source="Hafner & Riedmiller 2011, Machine Learning 84:137-169 (plant-data.md entry 3); the 15 mm travel "
               "chosen here (their implementations' 13 mm: docs/sources.md)",
    ),
}


def preset_names() -> list[str]:
    """Names accepted by :func:`preset`."""
    return list(PRESETS)


def preset(name: Any) -> PlantParams:
    """The frozen parameter set called ``name`` (``mls``, ``textbook``, ``khalil``, ``hafner``),
    or the plant of the preset file at the path ``name`` (``*.yaml``; :mod:`.preset_file`)."""
    from .preset_file import is_preset_path, read_preset_file

    if not isinstance(name, (str, os.PathLike)):
        raise TypeError(f"preset must be a preset name {preset_names()} or the path of a preset file (*.yaml), got {name!r}")
    if is_preset_path(name):
        return read_preset_file(name).params
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown preset {name!r}; valid presets: {preset_names()} or the path of a preset file (*.yaml)"
        ) from None
