"""The physics API on arrays: checked entry points to the compiled model (:mod:`.model`).

State vectors put the state axis first: ``x`` has shape ``(3,)`` or ``(3, N)`` in the order
``(z, v, i)`` (:data:`~.model.STATE_NAMES`); the input ``u`` is the coil voltage [V], a scalar
or ``(N,)``. A :class:`~.params.PlantParams` whose fields are ``(N,)`` arrays is a batch of
plants, one per column. Each function checks its inputs, then runs the compiled scalar model
once per point: the numbers are those the envs compute.

Effects (:mod:`.effects`): every function takes ``effects=`` (``None``, ``"all"``, names or
``{name: {parameter: value}}``; the plant effects ``thermal``, ``eddy``, ``saturation``,
``drag``, ``power_stage``). The state then grows by the effects' states, in the order of
:func:`state_names`: ``(z, v, i)``, then ``i_e`` (eddy current, referred to the coil's turns)
or ``i2`` (a two-coil plant's second winding), then ``T`` (winding temperature [C]). A two-coil
plant (``params.second_winding``) takes two voltages, ``u`` of shape ``(2,)`` or ``(2, N)``.
With no effect and one winding the numbers are those of the three-state model.

Integration step size: explicit RK4 is accurate and stable when ``|lambda h| <= 0.2`` for the
plant's fastest eigenvalue ``lambda`` (local error ``~|lambda h|^5 / 120``, far inside the
stability region ``|lambda h| < 2.78``). :func:`fastest_rate` bounds ``|lambda|`` over the
operating range and :func:`substeps_for` picks the sub-steps of a control period from it, and
from :func:`transient_rate`, a full-duty transient's fastest mode, kept within
``|lambda h| <= 2`` (stable, if less accurate); an explicit ``substeps`` that breaks either
bound is refused.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from typing import Any

import numpy as np

from ..checks import check_number, check_real_array
from . import model
from .effects import (
    MEASUREMENT_EFFECTS,
    PLANT_EFFECTS,
    TEMPERATURE_RANGE,
    EffectSpec,
    plant_overrides,
    resolve_effects,
)
from .params import PlantParams, drive_voltage, lowest_duty

__all__ = [
    "MAX_CURRENT",
    "MAX_FORCE_WEIGHTS",
    "MAX_RATE_STEP",
    "MAX_TRANSIENT_RATE_STEP",
    "MAX_SPEED",
    "MAX_SUBSTEPS",
    "MANY_SUBSTEPS",
    "plant_effects",
    "state_names",
    "as_state",
    "check_finite",
    "derivatives",
    "fastest_rate",
    "transient_rate",
    "rk4_step",
    "check_substeps",
    "substeps_for",
]

#: The largest ``|lambda h|`` an RK4 sub-step may take (module docstring).
MAX_RATE_STEP = 0.2
#: The largest ``|lambda h|`` for the fastest mode of a transient, the plant at rest carrying the
#: drive's full-duty current anywhere in the travel, the face included (:func:`transient_rate`):
#: inside RK4's stability limit (2.78 on the real axis), where accuracy matters less than not
#: blowing up. Binding only for a plant whose full-duty current far exceeds its holding current
#: (the shipped presets' sub-steps follow from :data:`MAX_RATE_STEP`).
MAX_TRANSIENT_RATE_STEP = 2.0

#: The most RK4 sub-steps one interval may take: a plant or a step that needs more (an effect's
#: time constant of nanoseconds, a control period of minutes) is refused, not run for hours.
MAX_SUBSTEPS = 100_000
#: Sub-steps per control period from which the env warns (:func:`check_substeps`): a step then
#: costs a thousand default ones, as a time constant given in seconds for milliseconds does
#: (``eddy_time=1e-6``: 31 251 at 2 ms, 240x slower); a genuinely stiff plant may need them.
MANY_SUBSTEPS = 1_000

#: Gaps, as fractions of the travel, at which :func:`fastest_rate` looks for the fastest mode.
RATE_GAPS = np.linspace(0.05, 1.0, 20)
#: ... and :func:`transient_rate`: the face too.
TRANSIENT_GAPS = np.concatenate([[0.0], RATE_GAPS])

_RATE_CACHE: dict[bytes, np.ndarray] = {}  #: fastest_rate's and transient_rate's, by a digest of the plants' records


def check_finite(name: str, value: Any) -> np.ndarray:
    """``value`` as a float array, or a ``TypeError``/``ValueError`` naming it (not real
    numbers; NaN or inf)."""
    return check_real_array(name, value)


def as_state(x: Any) -> np.ndarray:
    """Check a state ``(z, v, i)`` of shape ``(3,)`` or ``(3, N)`` and return it as floats."""
    arr = check_finite("state x", x)
    if arr.ndim not in (1, 2) or arr.shape[0] != 3:
        raise ValueError(
            f"state x must have shape (3,) or (3, N) in the order (z, v, i), got shape {arr.shape}"
        )
    return arr


def plant_effects(params: PlantParams, effects: Any) -> tuple[PlantParams, tuple[str, ...]]:
    """``effects=`` resolved for the physics API: ``(params with the overrides applied, the
    plant effects switched on)``.

    Raises:
        TypeError, ValueError: from :func:`~.effects.resolve_effects` (measurement effects are
            the env's, so the API lists the plant effects as valid), or an effect the plant
            cannot have: ``eddy`` and ``saturation`` need a co-energy (not the textbook law),
            ``eddy`` needs winding 2 (not a two-coil plant).
    """
    if not isinstance(params, PlantParams):
        raise TypeError(f"params must be a PlantParams (e.g. physics.preset('mls')), got {params!r}")
    if effects is None or (isinstance(effects, tuple) and not effects):
        return params, ()  # the seed model: nothing to resolve
    if isinstance(effects, str) and effects == "all":  # every effect this plant's model carries
        spec = EffectSpec(carried_effects(params))
    else:
        spec = effects if isinstance(effects, EffectSpec) and not effects.measurement else resolve_effects(effects, PLANT_EFFECTS)
    names = spec.plant
    overrides = plant_overrides(spec)
    if overrides:
        params = params.replace(effect_params=params.effect_params.replace(**overrides))
    if names:
        check_effects_allowed(params, names)
    return params, names


def effects_not_carried(params: PlantParams) -> dict[str, str]:
    """The plant effects the model of ``params`` cannot carry, each with the reason."""
    from .magnetics import TextbookMagnetics

    out = {}
    if isinstance(params.magnetics, TextbookMagnetics):
        why = "need a magnetic co-energy, which the textbook law (seed 001: constant L, force K i^2 / z) does not have"
        out["eddy"] = out["saturation"] = why
    if params.second_winding is not None:
        out["eddy"] = ("needs the model's second winding for the eddy loop, which the two-coil plant's second driven "
                       "winding occupies")
    return out


def carried_effects(params: PlantParams) -> tuple[str, ...]:
    """The plant effects the model of ``params`` carries: what ``effects="all"`` switches on."""
    missing = effects_not_carried(params)
    return tuple(n for n in PLANT_EFFECTS if n not in missing)


def check_effects_allowed(params: PlantParams, names: tuple[str, ...]) -> None:
    """Refuse effects that the plant's model cannot carry (:func:`effects_not_carried`)."""
    missing = effects_not_carried(params)
    bad = [n for n in names if n in missing]
    if bad:
        raise ValueError(f"effect(s) {bad} {missing[bad[0]]}; plant effects allowed on preset {params.name!r}: "
                         f"{list(carried_effects(params))} (and in the envs the measurement effects {list(MEASUREMENT_EFFECTS)})")


def state_names(params: PlantParams, effects: Any = None) -> tuple[str, ...]:
    """Names of the state components the physics API uses for ``params`` with ``effects``."""
    _, names = plant_effects(params, effects)
    return _state_names(params, names)


def _state_names(params: PlantParams, names: tuple[str, ...]) -> tuple[str, ...]:
    out = ("z", "v", "i")
    if params.second_winding is not None:
        out += ("i2",)
    elif "eddy" in names:
        out += ("i_e",)
    if "thermal" in names:
        out += ("T",)
    return out


#: Where each API state component sits in the compiled model's :class:`~.model.FullState`.
_FULL_INDEX = {"z": 0, "v": 1, "i": 2, "i2": 3, "i_e": 3, "T": 4}


def _full(params: PlantParams, names: tuple[str, ...]) -> bool:
    """Whether the model with effects runs (an effect, or a second winding)."""
    return bool(names) or params.second_winding is not None


def _full_points(params: PlantParams, x: Any, u: Any, force: Any, names: tuple[str, ...]) -> tuple[Any, ...]:
    """:func:`_points` for the model with effects: plants (n,), X (n, 5), U (n, 2), F (n,),
    whether one state was given, and the API components' indices into ``X``'s columns."""
    comps = _state_names(params, names)
    index = np.array([_FULL_INDEX[c] for c in comps])
    arr = check_finite("state x", x)
    k = len(comps)
    if arr.ndim not in (1, 2) or arr.shape[0] != k:
        raise ValueError(f"state x must have shape ({k},) or ({k}, N) in the order {comps}, got shape {arr.shape}")
    two = params.second_winding is not None
    uarr = check_finite("voltage u", u)
    if two and (uarr.ndim == 0 or uarr.shape[0] != 2):
        raise ValueError(f"voltage u of a two-coil plant must have shape (2,) or (2, N) (one per winding), got shape {uarr.shape}")
    ucols = uarr.reshape(2, -1) if two else uarr.reshape(1, -1)
    f = np.zeros(()) if force is None else check_finite("force", force)
    shape = _batch_shape(arr.shape[1:], uarr.shape[1:] if two else uarr.shape, f.shape, params, f"state x ({k}, N)")
    if len(shape) > 1:
        raise ValueError(f"inputs must broadcast to one batch axis, got shape {shape}")
    n = shape[0] if shape else 1
    plants = params.records(n, names)
    if plants.shape[0] != n:
        raise ValueError(f"params hold {plants.shape[0]} members but the inputs {n}")
    X = np.zeros((n, 5))
    X[:, 4] = plants["T_amb"]  # the temperature the resistances hold without the thermal state
    X[:, index] = np.broadcast_to(arr.reshape(k, -1), (k, n)).T
    U = np.zeros((n, 2))
    U[:, : ucols.shape[0]] = np.broadcast_to(ucols, (ucols.shape[0], n)).T
    F = np.ascontiguousarray(np.broadcast_to(f.reshape(-1), (n,)))
    _check_ranges(plants, X[:, 0], U[:, : ucols.shape[0]])
    _check_motion(X[:, 1], X[:, 2:4])
    _check_force(plants, F)
    check_temperature("state T", X[:, 4])
    return plants, X, U, F, arr.ndim == 1 and shape == (), index


def check_temperature(name: str, T: np.ndarray) -> None:
    """Winding temperatures [C] within :data:`~.effects.TEMPERATURE_RANGE` (the env's range)."""
    lo, hi = TEMPERATURE_RANGE
    bad = (T < lo) | (T > hi)
    if np.any(bad):
        raise ValueError(f"{name} = {T[bad][:5].tolist()} C; allowed: {lo:g} to {hi:g} C")


#: The largest velocity [m/s] and current [A] the physics API takes: a ball in centimetres of
#: travel moves at well under 10 m/s and a bench coil carries tens of amps; beyond them a
#: state is a mistake (a value in the wrong unit), and the equations overflow to inf.
MAX_SPEED = 100.0
MAX_CURRENT = 1000.0
#: The largest external force on the ball [N] the physics API and the envs' force pulses take,
#: in the ball's weights (m g): a hundred weights launches the ball across its travel in
#: milliseconds; beyond, the sub-steps no longer resolve its motion and the states overflow.
MAX_FORCE_WEIGHTS = 100.0


def _check_motion(v: np.ndarray, currents: np.ndarray) -> None:
    """Velocities and currents within :data:`MAX_SPEED` and :data:`MAX_CURRENT`."""
    if np.any(np.abs(v) > MAX_SPEED):
        raise ValueError(f"state velocity v = {v[np.abs(v) > MAX_SPEED][:5].tolist()} m/s; allowed: |v| <= {MAX_SPEED:g} m/s")
    if np.any(np.abs(currents) > MAX_CURRENT):
        raise ValueError(f"state current = {currents[np.abs(currents) > MAX_CURRENT][:5].tolist()} A; "
                         f"allowed: |i| <= {MAX_CURRENT:g} A")


def _check_force(plants: np.ndarray, F: np.ndarray) -> None:
    """External forces within :data:`MAX_FORCE_WEIGHTS` times each ball's weight."""
    limit = MAX_FORCE_WEIGHTS * plants["m"] * plants["g"]
    bad = ~(np.abs(F) <= limit)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(f"force = {F[bad][:5].tolist()} N; allowed: |force| <= {MAX_FORCE_WEIGHTS:g} times the ball's "
                         f"weight m g ({limit[j]:g} N)")


def _check_ranges(plants: np.ndarray, z: np.ndarray, U: np.ndarray) -> None:
    z_max = plants["z_max"]
    bad = (z < 0.0) | (z > z_max)
    if bad.any():
        raise ValueError(f"state gap z = {z[bad][:5].tolist()} m is outside the travel [0, z_max = {z_max[bad][:5].tolist()}] m")
    w_min = lowest_duty(plants["bipolar"])
    lo, hi = (drive_voltage(plants["E"], plants["u_offset"], plants["u_knee"], w) for w in (w_min, 1.0))
    bad = (U < lo[:, None]) | (U > hi[:, None])
    if bad.any():
        rows = np.flatnonzero(bad.any(axis=1))
        raise ValueError(
            f"voltage u = {U[bad][:5].tolist()} V is outside the drive's range [u(w_min), u(1)] = "
            f"[{lo[rows[0]]:g}, {hi[rows[0]]:g}] V (duty w_min = {'-1' if plants['bipolar'][rows[0]] else '0'} to 1)"
        )


def _points(params: PlantParams, x: Any, u: Any, force: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """Checked inputs as one row per point: plants (n,), X (n, 3), U (n,), F (n,), and whether
    the caller gave one state (shape ``(3,)``)."""
    x = as_state(x)
    u = check_finite("voltage u", u)
    f = np.zeros(()) if force is None else check_finite("force", force)
    shape = _batch_shape(x.shape[1:], u.shape, f.shape, params, "state x (3, N)")
    if len(shape) > 1:
        raise ValueError(f"inputs must broadcast to one batch axis, got shape {shape}")
    n = shape[0] if shape else 1
    plants = params.records(n)
    if plants.shape[0] != n:
        raise ValueError(f"params hold {plants.shape[0]} members but the inputs {n}")
    X = np.ascontiguousarray(np.broadcast_to(x.reshape(3, -1), (3, n)).T)
    U = np.ascontiguousarray(np.broadcast_to(u.reshape(-1), (n,)))
    F = np.ascontiguousarray(np.broadcast_to(f.reshape(-1), (n,)))
    _check_ranges(plants, X[:, 0], U[:, None])
    _check_motion(X[:, 1], X[:, 2])
    _check_force(plants, F)
    return plants, X, U, F, x.ndim == 1 and shape == ()


def _batch_shape(x_batch: tuple[int, ...], u_shape: tuple[int, ...], f_shape: tuple[int, ...], params: PlantParams,
                 state_text: str) -> tuple[int, ...]:
    """The batch shape the state's batch axis, the voltage, the force and the params'
    members broadcast to, or a ``ValueError`` naming each shape."""
    members = (params.batch_size,) if params.batch_size else ()
    if 0 in x_batch + u_shape + f_shape:  # else it read as the params' fault ("params hold 1 members")
        raise ValueError(f"the inputs hold no points ({state_text}: batch {x_batch}, voltage u shape {u_shape}, force shape "
                         f"{f_shape}); allowed: at least one point")
    try:
        return np.broadcast_shapes(x_batch, u_shape, f_shape, members)
    except ValueError:
        raise ValueError(
            f"the inputs' batches do not broadcast to one of N points: {state_text} has N = {x_batch[0] if x_batch else 1}, voltage u "
            f"shape {u_shape}, force shape {f_shape}, params {members[0] if members else 1} member(s)"
        ) from None


def unsaturated(call: Any, *args: Any) -> Any:
    """``call(*args)`` (a compiled loop of the model with effects), with the one division
    the checks cannot foresee named: a core saturated to rounding has no incremental
    inductance left (the coil without leakage: ``dlambda/di = L sech^2`` is 0)."""
    try:
        return call(*args)
    except ZeroDivisionError:
        raise ValueError(
            "the windings' incremental inductance is 0 at a state the model reached: its flux linkage lies so far "
            "above the core's saturation flux (effects' saturation_flux) that tanh saturates to rounding; allowed: "
            "a saturation_flux of the flux linkages the currents drive, or smaller currents"
        ) from None


def _shaped(rows: np.ndarray, single: bool) -> np.ndarray:
    return rows[0] if single else np.ascontiguousarray(rows.T)


def derivatives(params: PlantParams, x: Any, u: Any, force: Any = None, *, effects: Any = None) -> np.ndarray:
    """``dx/dt = f(x, u)`` for one state ``(3,)`` or a batch ``(3, N)``, the stops included.

    Args:
        params: plant parameters; per-member arrays of shape ``(N,)`` broadcast over the batch.
        x: state ``(z, v, i)`` with the state axis first; the gap within ``[0, z_max]``
            (with effects or two coils: the components of :func:`state_names`).
        u: coil voltage [V] in the drive's range ``[u(w_min), u(1)]`` (``[0, E]`` for the
            presets' unipolar drives, ``[-E, E]`` bipolar), a scalar or shape ``(N,)`` (two
            coils: ``(2,)`` or ``(2, N)``).
        force: optional external force on the ball [N], positive downward.
        effects: plant effects (module docstring), ``None`` for none.

    Returns:
        ``dx/dt`` with the shape of ``x`` (``(3, N)`` when ``u`` or ``params`` are batched).
    """
    params, names = plant_effects(params, effects)
    if _full(params, names):
        plants, X, U, F, single, index = _full_points(params, x, u, force, names)
        return _shaped(unsaturated(model.full_derivatives_at, plants, X, U, F)[:, index], single)
    plants, X, U, F, single = _points(params, x, u, force)
    return _shaped(model.derivatives_at(plants, X, U, F), single)


def fastest_rate(params: PlantParams, effects: Any = None, temperature: Any = None) -> Any:
    """``max |lambda|`` [1/s] of the Jacobian over the operating range: at rest at
    :data:`RATE_GAPS` of the travel, carrying the current that holds the ball there (at most
    what the drive's highest voltage drives). A float, or ``(N,)`` for a batch. With effects,
    the winding at ``temperature`` [C] (``None``: the ambient temperature)."""
    params, names = plant_effects(params, effects)
    if temperature is not None:
        temperature = check_finite("temperature", temperature)
        check_temperature("temperature", temperature.reshape(-1))
        members = params.batch_size or 1
        if temperature.shape not in ((), (members,)):
            raise ValueError(f"temperature must be one value or {members} (one per member of params), got shape "
                             f"{temperature.shape}")
    plants = params.records(None, names)
    t_key = b"" if temperature is None else temperature.tobytes()
    key = _rate_key(b"rest", plants.tobytes() + t_key)
    rates = _RATE_CACHE.get(key)
    if rates is None:
        n, g = plants.shape[0], RATE_GAPS.size
        members = np.repeat(plants, g)
        z = (RATE_GAPS[None, :] * plants["z_max"][:, None]).reshape(-1)
        u_max = drive_voltage(members["E"], members["u_offset"], members["u_knee"], 1.0)
        if _full(params, names):
            T = np.repeat(np.broadcast_to(plants["T_amb"] if temperature is None else temperature, (n,)), g)
            rest = model.rest_state_at(members, z, np.ascontiguousarray(T), np.full(z.size, np.nan))
            # out of reach (or no holding current): the currents at full duty, in proportion
            scale = np.where(np.isfinite(rest[:, 2]) & (rest[:, 2] <= 1.0), 1.0,
                             1.0 / np.maximum(np.nan_to_num(rest[:, 2], nan=1e9, posinf=1e9), 1.0))
            i1 = np.nan_to_num(rest[:, 0], nan=0.0) * scale
            i2 = rest[:, 1] * scale
            X = np.stack([z, np.zeros_like(z), i1, i2, T], axis=1)
            w = np.clip(np.nan_to_num(rest[:, 2:4], nan=1.0, posinf=1.0), lowest_duty(members["bipolar"])[:, None], 1.0)
            U = drive_voltage(members["E"][:, None], members["u_offset"][:, None], members["u_knee"][:, None], w)
            A, _ = unsaturated(model.full_jacobian_at, members, X, U)
        else:
            i = np.minimum(model.holding_current_at(members, z), np.maximum(u_max, 0.0) / members["R"])
            X = np.stack([z, np.zeros_like(z), i], axis=1)
            u_min = drive_voltage(members["E"], members["u_offset"], members["u_knee"], 0.0)
            A, _ = model.jacobian_at(members, X, np.clip(members["R"] * i, u_min, u_max))
        rates = _cache_rates(key, _largest_rates(A, n, g))
    return rates if params.batch_size else float(rates[0])


def _largest_rates(A: np.ndarray, n: int, g: int) -> np.ndarray:
    """``max |lambda|`` of each of ``n`` plants' ``g`` Jacobians ``A`` (``(n g, k, k)``): inf
    where a Jacobian is not finite (a current ``u / R`` or a stiffness past the float range, a
    resistance of 1e-300 ohm), which :func:`_substeps_from` then refuses as too stiff, naming the
    mode (numpy's ``eigvals`` would raise "Array must not contain infs or NaNs")."""
    finite = np.isfinite(A).all(axis=(1, 2))
    largest = np.full(A.shape[0], np.inf)
    if finite.any():
        largest[finite] = np.abs(np.linalg.eigvals(A[finite])).max(axis=1)
    return largest.reshape(n, g).max(axis=1)


def _rate_key(kind: bytes, records: bytes) -> bytes:
    """The cache key of ``kind``'s rates (``b"rest"``, ``b"transient"``) of the plant records'
    bytes ``records``: a digest, not the bytes (a randomised env's corner plants, 2049 with
    every effect, would make a key of 0.5 MB, and the cache holds up to 1024)."""
    return hashlib.blake2b(records, digest_size=20, person=kind).digest()


def _cache_rates(key: bytes, rates: np.ndarray) -> np.ndarray:
    """Store ``rates`` under ``key`` (at most 1024 entries: a full cache is emptied)."""
    if len(_RATE_CACHE) > 1024:
        _RATE_CACHE.clear()
    _RATE_CACHE[key] = rates
    return rates


def transient_rate(params: PlantParams) -> Any:
    """``max |lambda|`` [1/s] of the three-state Jacobian at rest at :data:`TRANSIENT_GAPS` of
    the travel, carrying the current ``u / R`` that the drive's full-duty voltage holds (``u =
    u(1)``, or ``u(w_min)`` where that is larger in magnitude and the winding can carry a reverse
    current: a bipolar drive with a negative offset): the fastest mode a full-duty transient
    passes through (a float, or ``(N,)`` for a batch)."""
    plants = params.records(None, ())
    key = _rate_key(b"transient", plants.tobytes())
    rates = _RATE_CACHE.get(key)
    if rates is None:
        n, g = plants.shape[0], TRANSIENT_GAPS.size
        members = np.repeat(plants, g)
        z = (TRANSIENT_GAPS[None, :] * plants["z_max"][:, None]).reshape(-1)
        knobs = members["E"], members["u_offset"], members["u_knee"]
        u_max = drive_voltage(*knobs, 1.0)
        u_min = drive_voltage(*knobs, lowest_duty(members["bipolar"]))
        u = np.where(~members["unipolar"] & (np.abs(u_min) > np.abs(u_max)), u_min, u_max)
        X = np.stack([z, np.zeros_like(z), u / members["R"]], axis=1)  # the current that u holds
        A, _ = model.jacobian_at(members, X, u)
        rates = _cache_rates(key, _largest_rates(A, n, g))
    return rates if params.batch_size else float(rates[0])


def substeps_for(params: PlantParams, dt: float, effects: Any = None, temperature: Any = None) -> Any:
    """The fewest RK4 sub-steps of ``dt`` with ``|lambda| dt / substeps <= MAX_RATE_STEP``
    for the fastest mode at rest (:func:`fastest_rate`) and ``<= MAX_TRANSIENT_RATE_STEP`` for
    a full-duty transient's (:func:`transient_rate`) (an int, or ``(N,)`` integers for a batch);
    ``ValueError`` where that is more than :data:`MAX_SUBSTEPS`."""
    dt = check_number("dt", dt, 0.0, lo_open=True)
    return _substeps_from(*_mode_rates(params, effects, temperature), dt)


def _substeps_from(rest: np.ndarray, transient: np.ndarray, dt: float) -> Any:
    """:func:`substeps_for` from the modes' rates (:func:`_mode_rates`) and a checked ``dt``."""
    with np.errstate(over="ignore", invalid="ignore"):
        count = np.maximum.reduce([np.ones_like(rest), np.ceil(rest * dt / MAX_RATE_STEP - 1e-9),
                                   np.ceil(transient * dt / MAX_TRANSIENT_RATE_STEP - 1e-9)])
    if not np.all(count <= MAX_SUBSTEPS):  # NaN too
        mode, _, bound = _binding_mode(rest, transient)
        raise ValueError(
            f"{mode} needs more than {MAX_SUBSTEPS} RK4 sub-steps per {dt:g} s (|lambda h| <= {bound}): a shorter "
            "control period, or plant or effect parameters that make the plant less stiff (a heat capacity, an eddy "
            "time constant of a physical size, a full-duty current u(1) / R nearer the holding current)"
        )
    n = count.astype(np.int64)
    return int(n) if n.ndim == 0 else n


def _mode_rates(params: PlantParams, effects: Any, temperature: Any) -> tuple[np.ndarray, np.ndarray]:
    """:func:`fastest_rate` and :func:`transient_rate` of ``params`` as float arrays."""
    rest = np.asarray(fastest_rate(params, effects, temperature), dtype=float)
    return rest, np.asarray(transient_rate(plant_effects(params, effects)[0]), dtype=float)


def _binding_mode(rest: np.ndarray, transient: np.ndarray) -> tuple[str, float, float]:
    """The mode that asks for more sub-steps (the most demanding member's): its description
    with its rate, the rate [1/s] and its bound on ``|lambda h|``."""
    at_rest = float(np.max(np.nan_to_num(rest, nan=np.inf, posinf=np.inf)))
    in_transient = float(np.max(np.nan_to_num(transient, nan=np.inf, posinf=np.inf)))
    if at_rest / MAX_RATE_STEP >= in_transient / MAX_TRANSIENT_RATE_STEP:
        return f"the plant's fastest mode at rest ({at_rest:.4g} 1/s)", at_rest, MAX_RATE_STEP
    return (f"the plant's fastest mode in a full-duty transient ({in_transient:.4g} 1/s: at rest anywhere in the travel "
            "carrying the drive's full-duty current |u| / R)", in_transient, MAX_TRANSIENT_RATE_STEP)


def check_substeps(params: PlantParams, dt: float, substeps: Any, effects: Any = None, temperature: Any = None) -> int:
    """The RK4 sub-steps of ``dt`` for every plant of ``params``: ``substeps`` if it is an
    integer >= 1 that keeps ``|lambda h| <= MAX_RATE_STEP`` at rest and ``<= MAX_TRANSIENT_RATE_STEP``
    in a full-duty transient for each of them, else an error naming the fewest that do; ``None``
    gives that fewest number (:func:`substeps_for`)."""
    dt = check_number("dt", dt, 0.0, lo_open=True)
    rest, transient = _mode_rates(params, effects, temperature)
    needed = int(np.max(_substeps_from(rest, transient, dt)))
    if substeps is None:
        if needed > MANY_SUBSTEPS:
            mode, _, bound = _binding_mode(rest, transient)
            warnings.warn(
                f"{needed} RK4 sub-steps per {dt:g} s step for {mode} (|lambda h| <= {bound}): each step costs as much as "
                f"{needed} of a plant that needs one; a time constant or a parameter far from a rig's (a value in seconds "
                "given for milliseconds) is the usual cause", UserWarning, stacklevel=2)
        return needed
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
        raise TypeError(f"substeps must be an integer in [1, {MAX_SUBSTEPS}] or None (chosen from the plant), got {substeps!r}")
    if not 1 <= substeps <= MAX_SUBSTEPS:
        raise ValueError(f"substeps must be an integer in [1, {MAX_SUBSTEPS}] or None (chosen from the plant), got {substeps!r}")
    if substeps < needed:
        mode, rate, bound = _binding_mode(rest, transient)
        raise ValueError(
            f"substeps={substeps} gives RK4 steps of {dt / substeps:.3g} s, and {mode} then has |lambda h| = "
            f"{rate * dt / substeps:.3g} > {bound}; allowed: substeps >= {needed} at a step of {dt:g} s, or None to choose it"
        )
    return int(substeps)


#: The width [K] of the temperature bands whose sub-steps :func:`rk4_step` checks (:func:`temperature_band`).
TEMPERATURE_BAND = 25.0


def temperature_band(T: float) -> float:
    """The top [C] of the :data:`TEMPERATURE_BAND` band holding ``T``: the temperature at which
    :func:`rk4_step` checks a warm winding's sub-steps (so its rates are computed once per band,
    not at every step of a warming coil) and at which an env with ``thermal`` chooses them (the
    band of the hottest winding its episodes can reach), so the API takes the env's
    ``substeps`` at every state the env reaches."""
    return TEMPERATURE_BAND * math.ceil(T / TEMPERATURE_BAND)


def rk4_step(
    params: PlantParams, x: Any, u: Any, dt: float, substeps: int | None = None, force: Any = None,
    *, effects: Any = None,
) -> np.ndarray:
    """One zero-order-hold interval: ``x(t + dt)`` from ``x(t)`` with ``u`` held (RK4, stops).

    Args:
        params: plant parameters (scalars or per-member arrays).
        x: state ``(3,)`` or ``(3, N)``.
        u: coil voltage [V] in the drive's range ``[u(w_min), u(1)]`` (as :func:`derivatives`),
            scalar or ``(N,)``.
        dt: interval [s], > 0.
        substeps: RK4 steps inside the interval; ``None`` picks them from the plant's fastest
            mode (:func:`substeps_for`), a number that is too small is refused.
        force: optional external force on the ball [N], positive downward, held like ``u``.
        effects: plant effects (module docstring); the state then has :func:`state_names`'
            components and ``substeps`` follow the model with effects.
    """
    params, names = plant_effects(params, effects)
    dt = check_number("dt", dt, 0.0, lo_open=True)  # one interval for every point
    if _full(params, names):
        plants, X, U, F, single, index = _full_points(params, x, u, force, names)
        # the fastest mode at the hottest winding's temperature band (the rates computed once per band)
        T = temperature_band(X[:, 4].max()) if "thermal" in names else None
        steps = np.full(X.shape[0], check_substeps(params, dt, substeps, names, T), dtype=np.int64)
        if substeps is None:  # the start's own fastest mode too (given sub-steps are checked against the plant's)
            steps = np.maximum(steps, _start_substeps(unsaturated(model.full_jacobian_at, plants, X, U)[0], dt))
        out = unsaturated(model.full_rk4_at, plants, X, U, F, dt, steps)[:, index]
        return _shaped(_resolved(out, X[:, index], dt, steps), single)
    plants, X, U, F, single = _points(params, x, u, force)
    steps = np.full(X.shape[0], check_substeps(params, dt, substeps), dtype=np.int64)
    if substeps is None:
        steps = np.maximum(steps, _start_substeps(model.jacobian_at(plants, X, U)[0], dt))
    return _shaped(_resolved(model.rk4_at(plants, X, U, F, dt, steps), X, dt, steps), single)


def _start_substeps(A: np.ndarray, dt: float) -> np.ndarray:
    """The sub-steps of ``dt`` that keep ``|lambda h| <= MAX_RATE_STEP`` for the
    fastest mode of each start state's Jacobian ``A`` (n, k, k): the plant's own choice covers
    its operating range (at rest, and a full-duty transient), and a start far outside it (a
    current hundreds of times the full-duty one, which the API's state check takes) is faster:
    its sub-steps threw the ball meters past the face and the current to -9e4 A."""
    rate = _largest_rates(A, A.shape[0], 1)
    with np.errstate(over="ignore", invalid="ignore"):
        count = np.ceil(rate * dt / MAX_RATE_STEP - 1e-9)
    j = int(np.argmax(np.nan_to_num(count, nan=np.inf)))
    if not count[j] <= MAX_SUBSTEPS:
        raise ValueError(f"the start state's fastest mode ({rate[j]:.4g} 1/s) needs more than {MAX_SUBSTEPS} RK4 sub-steps "
                         f"per {dt:g} s (|lambda h| <= {MAX_RATE_STEP}); allowed: a shorter dt, or a state "
                         "nearer the drive's reach (a current nearer u(1) / R)")
    return np.maximum(count, 1).astype(np.int64)


def _resolved(out: np.ndarray, X: np.ndarray, dt: float, steps: np.ndarray) -> np.ndarray:
    """``out``, the states :func:`rk4_step` reached from the rows of ``X``, where they are finite;
    else a ``ValueError`` naming the start: the sub-steps resolve the plant's modes at rest and
    in a full-duty transient, and a state far beyond them (a current hundreds of times the
    drive's full-duty one, which the API's state check still takes) can diverge to NaN."""
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"rk4_step diverged (NaN or inf) from state x = {X[j].tolist()} with {int(steps[j])} RK4 sub-step(s) of "
            f"{dt / steps[j]:.3g} s: the sub-steps resolve the plant's modes at rest and in a full-duty transient, not "
            "this state's; allowed: more substeps, or a state nearer the drive's reach (a current nearer u(1) / R)")
    return out
