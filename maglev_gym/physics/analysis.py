"""Model analysis on plain numpy: equilibria, Jacobians, linearisation, transfer function.

In the manner of python-control, everything takes a :class:`~.params.PlantParams` and returns
plain arrays or small named tuples:

>>> from maglev_gym import physics
>>> p = physics.preset("mls")
>>> eq = physics.equilibrium(p, gap=0.008)
>>> round(eq.current, 3), round(eq.duty, 2)       # [A], the PWM duty
(0.858, 0.34)
>>> A, B, C, D = physics.linearize(p, eq)         # x = (z, v, i), u = coil voltage
>>> tf = physics.transfer_function(p, eq)         # Z(s) / U(s)
>>> tf.poles.round(1)                             # one unstable pole near +sqrt(g/a) = 41 1/s
array([ 39.4 +0.j , -41.9+11.8j, -41.9-11.8j])
>>> sys = physics.linearize(p, eq).to_control()   # a named control.StateSpace (python-control)

Seed 001's modal analysis (eigenvectors, ``Q``, ``Q^-1``, ``J``, ``e^{At}``, the closed-form step
response) is in :mod:`.modal`; open-loop linear and nonlinear responses are in :mod:`.responses`.

The equilibrium follows seed 000 ("Looking for an equilibrium point"): ``v = 0``,
``k_f(z) i^2 / m + g = 0`` so ``i = sqrt(-m g / k_f(z))``, and ``u = R i``; the linearisation
is seed 000's ``A = J_x f``, ``B = J_u f``, evaluated exactly at any state (the seed's printed
``A[2, 0]`` has ``1/L`` and ``1/L^2`` swapped and leaves out ``(R i - u) L' / L^2``, which
vanishes at an equilibrium: docs/analysis.md, "Seed 000's Jacobian typo").
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..checks import check_int
from . import model
from .dynamics import (
    _full,
    _full_points,
    _points,
    _state_names,
    check_finite,
    check_temperature,
    derivatives,
    plant_effects,
    unsaturated,
)
from .effects import ALPHA_COPPER, T_REF, TEMPERATURE_RANGE
from .magnetics import TEXTBOOK_MIN_GAP, TextbookMagnetics
from .model import STATE_NAMES
from .params import PlantParams, drive_voltage, lowest_duty

__all__ = [
    "INPUT_NAMES",
    "STATE_NAMES",
    "Equilibrium",
    "StateSpace",
    "TransferFunction",
    "equilibrium",
    "holding_point",
    "jacobian",
    "linearize",
    "siso_transfer_function",
    "transfer_function",
]

#: Names of the input: coil voltage ``u`` [V] (seed 000 eq. 1) or duty ``w`` (``u = E w``).
INPUT_NAMES = {"voltage": "u", "duty": "w"}


class Equilibrium(NamedTuple):
    """An operating point: ``x = (gap, 0, current)`` held by the coil ``voltage`` the drive
    applies at ``duty`` (``u = coil_voltage(w)``: ``E w + u_offset`` through the drive's knee).

    With effects or two windings ``x`` has the components of :func:`~.dynamics.state_names`
    (the eddy current is 0 at rest; ``T`` the winding's temperature), and a two-coil plant's
    ``voltage``, ``duty`` and ``current`` have one entry per winding (shape ``(2,)``, or
    ``(2, N)``)."""

    x: np.ndarray  #: state (z, v, i), shape (3,) (or (3, N) for array gaps)
    voltage: Any  #: u [V]
    duty: Any  #: w, the duty whose coil voltage is ``voltage``
    gap: Any  #: z [m]
    current: Any  #: i [A]


class StateSpace(NamedTuple):
    """``dx = A x + B u, y = C x + D u`` (deviations from the equilibrium)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def to_control(
        self,
        *,
        states: Sequence[str] | None = None,
        inputs: Sequence[str] | None = None,
        outputs: Sequence[str] | None = None,
        name: str | None = None,
    ) -> Any:
        """This model as a named continuous-time ``control.StateSpace`` (python-control).

        Default names: the states are :data:`STATE_NAMES` and the input ``u``; a model of two
        inputs is the two-coil plant's, states ``z, v, i, i2`` (and ``T`` with the thermal
        effect), inputs ``u1, u2``; another size gets ``x[k]`` and ``u[j]`` (pass ``states=``,
        or ``inputs=["w"]`` for a duty model). An output that measures one state takes that
        state's name (``C = [1, 0, 0]``: ``z``), otherwise ``y[k]``.
        """
        import control  # imported on use: physics itself needs only numpy

        A, B, C, D = (np.atleast_2d(np.asarray(a, dtype=float)) for a in self)  # noqa: N806
        n, m, p = A.shape[0], B.shape[1], C.shape[0]
        states = _names("states", states, n, _default_state_names(n, m))
        inputs = _names("inputs", inputs, m, ["u"] if m == 1 else ["u1", "u2"] if m == 2 else [f"u[{j}]" for j in range(m)])
        outputs = _names("outputs", outputs, p, [_output_name(row, states, k) for k, row in enumerate(C)])
        return control.ss(A, B, C, D, states=states, inputs=inputs, outputs=outputs, name=name)


class TransferFunction(NamedTuple):
    """``Y(s)/U(s) = num(s) / den(s)``, coefficients highest power first, ``den`` monic."""

    num: np.ndarray
    den: np.ndarray
    poles: np.ndarray

    def to_control(self, *, input: str = "u", output: str = "z", name: str | None = None) -> Any:
        """This transfer function as a ``control.TransferFunction`` (python-control); name
        the input of a two-coil plant's second winding ``input="u2"``.

        The coefficients are handed over as they are (the cancellation residue already
        dropped, see :func:`siso_transfer_function`), so python-control's ``zeros()`` sees
        no spurious far-away zeros.
        """
        import control  # imported on use: physics itself needs only numpy

        return control.tf(self.num, self.den, inputs=[input], outputs=[output], name=name)


def _default_state_names(n: int, inputs: int) -> list[str]:
    if inputs == 1 and n == len(STATE_NAMES):
        return list(STATE_NAMES)
    if inputs == 2 and n in (4, 5):  # the two-coil plant (dynamics.state_names), with T last
        return ["z", "v", "i", "i2", "T"][:n]
    return [f"x[{k}]" for k in range(n)]


def _output_name(row: np.ndarray, states: Sequence[str], k: int) -> str:
    hits = np.flatnonzero(row)
    return states[hits[0]] if hits.size == 1 and row[hits[0]] == 1.0 else f"y[{k}]"


def _names(field: str, given: Sequence[str] | None, size: int, default: list[str]) -> list[str]:
    if given is None:
        return default
    if isinstance(given, str) or len(given) != size or not all(isinstance(g, str) for g in given):
        raise ValueError(f"{field} must be a sequence of {size} names (strings), got {given!r}")
    return list(given)


def _scalar_or_array(a: np.ndarray) -> Any:
    return float(a) if a.ndim == 0 else a


#: Fixed-point iterations of :func:`_thermal_steady_state` (each a rest-state solve; the map
#: contracts by ``R_th dH/dT``, far below 1 for any plant whose coil does not run away).
THERMAL_ITERATIONS = 1000


def _heat(plants: np.ndarray, rest: np.ndarray, T: np.ndarray) -> np.ndarray:
    """The windings' ohmic heat [W] at temperatures ``T`` (:func:`~.model.resistances`) carrying
    the rest currents ``rest`` (:func:`~.model.rest_state_at`'s first two columns; the eddy
    loop's not counted)."""
    R = model.resistances_at(plants, np.ascontiguousarray(np.broadcast_to(T, (plants.shape[0],)), dtype=float))
    return R[:, 0] * rest[:, 0] ** 2 + np.where(plants["driven2"], R[:, 1] * rest[:, 1] ** 2, 0.0)


def _thermal_steady_state(plants: np.ndarray, gaps: np.ndarray, duty2: np.ndarray, T: np.ndarray) -> np.ndarray:
    """The windings' steady temperature ``T = T_amb + R_th sum R_k(T) i_k^2`` at rest at
    ``gaps`` with winding 2 at ``duty2``, iterated from ``T`` (the closed form's value if the
    currents did not depend on R): winding 2's current ``u2 / R2(T)`` falls as it warms and
    winding 1's rises to hold the ball."""
    for _ in range(THERMAL_ITERATIONS):
        rest = model.rest_state_at(plants, gaps, np.ascontiguousarray(T), duty2)
        heat = _heat(plants, rest, T)
        T_next = plants["T_amb"] + plants["R_th"] * heat
        if np.all(np.abs(T_next - T) < 1e-10 * (1.0 + np.abs(T))):
            return T_next
        T = T_next
    raise ValueError("no thermal steady state with this duty2: the windings' temperature does not settle "
                     "(the heat outgrows the cooling)")


def _holding(p: PlantParams, gap: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`equilibrium`'s ``gap`` path on the model without effects: the gaps (broadcast over
    the batch), the currents that hold the ball there, their volts ``u = R i`` and duties, or a
    ``ValueError`` naming a gap outside the travel or out of the drive's reach."""
    z_max = np.asarray(p.z_max, dtype=float)
    z = _operating_value("gap", gap, p)
    if np.any((z <= 0) | (z > z_max)):
        raise ValueError(f"gap {gap!r} m is outside the gap range (0, z_max={p.z_max!r}] m")
    batch = (p.batch_size,) if p.batch_size else ()
    z = np.broadcast_to(z, np.broadcast_shapes(z.shape, batch))
    zs = np.ascontiguousarray(z.reshape(-1))
    held = model.holding_point_at(p.records(zs.size), zs)
    i, w = held[:, 0].reshape(z.shape), held[:, 1].reshape(z.shape)
    u = np.asarray(p.R, dtype=float) * i  # (the volts the compiled duty is of, for the messages)
    if np.any(w > 1.0):
        raise ValueError(
            f"unreachable equilibrium at gap {gap!r} m: it needs u = {_fmt(u)} V, duty "
            f"w = {_fmt(w)} > 1 (full duty drives u(1) = {_fmt(p.coil_voltage(1.0))} V)"
        )
    w_min = lowest_duty(p.bipolar)
    if np.any(w < w_min):  # a drive offset or knee whose lowest volts already exceed the hold
        raise ValueError(
            f"unreachable equilibrium at gap {gap!r} m: it needs u = {_fmt(u)} V, duty "
            f"w = {_fmt(w)} < {w_min:g} (the lowest duty drives u({w_min:g}) = {_fmt(p.coil_voltage(w_min))} V)"
        )
    return z, i, u, w


def holding_point(params: PlantParams, gap: Any) -> tuple[Any, Any]:
    """The current [A] and the duty that hold the ball at rest at ``gap`` [m] (in ``(0,
    z_max]``; one value or one per point), on the model without effects or a second winding:
    :func:`equilibrium`'s ``x[2]`` and ``duty`` to the bit, without the rest of the operating
    point or its check that the simulated model is at rest there (a controller's operating
    point, every period, at a fifth of the cost).

    Raises:
        ValueError: as :func:`equilibrium`: a gap outside its range or out of the drive's
            reach; also for a plant with a second winding (use :func:`equilibrium`).
    """
    params, _ = plant_effects(params, None)  # (the type check)
    if _full(params, ()):
        raise ValueError("holding_point is the one-winding model's; a two-coil plant's operating point: equilibrium()")
    z, i, _, w = _holding(params, gap)
    _check_outside_clamp(params, z)
    return _scalar_or_array(i), _scalar_or_array(w)


def equilibrium(
    params: PlantParams,
    *,
    gap: Any = None,
    voltage: Any = None,
    duty: Any = None,
    effects: Any = None,
    temperature: Any = None,
    duty2: Any = None,
) -> Equilibrium:
    """The equilibrium at a given gap, or the one a given voltage (or duty) holds.

    Give exactly one of ``gap`` [m] (in ``(0, z_max]``), ``voltage`` [V] or ``duty``: a duty
    in the drive's range (``[0, 1]``, a bipolar drive's ``[-1, 1]``) whose volts drive a
    current that holds the ball (not zero, and positive where a freewheeling diode blocks a
    negative one; the force goes with ``i^2``). Arrays give one equilibrium per entry.

    With ``effects`` (:mod:`.dynamics`) or a two-coil plant, give ``gap``: the currents that
    hold the ball there (the saturating force inverted), and the duties that drive them
    through the power stage. ``thermal``: the winding at its steady temperature
    ``T = T_amb + R_th R(T) i^2`` (``temperature=None``) or held at ``temperature`` [C] (then
    only the electromechanical state is at rest). A two-coil plant runs both windings at one
    duty, or winding 2 at ``duty2``.

    Raises:
        ValueError: naming the value, when it is outside its range, not finite, empty, or when
            the equilibrium is unreachable (needs ``w > 1`` or a duty below the drive's lowest,
            lies outside the gap range, or the law does not attract at that gap).
    """
    params, names = plant_effects(params, effects)
    if _full(params, names):
        return _full_equilibrium(params, names, gap, voltage, duty, temperature, duty2)
    if temperature is not None or duty2 is not None:
        raise ValueError("temperature= needs the thermal effect and duty2= a two-coil plant")
    given = [
        k for k, val in (("gap", gap), ("voltage", voltage), ("duty", duty)) if val is not None
    ]
    if len(given) != 1:
        raise ValueError(
            f"equilibrium needs exactly one of gap=, voltage=, duty=; got {given or 'none'}"
        )
    p = params
    m, g, R = (np.asarray(q, dtype=float) for q in (p.m, p.g, p.R))
    z_max = np.asarray(p.z_max, dtype=float)

    if gap is not None:
        z, i, u, w = _holding(p, gap)
    else:
        # the drive's reach: duty in [w_min, 1] (w_min = -1 for a bipolar drive), its volts
        # between u(w_min) and u(1); a current of either sign holds the ball (the force goes
        # with i^2) where the plant has no freewheeling diode, else only a positive one
        w_min = lowest_duty(p.bipolar)
        u_lo, u_hi = np.asarray(p.coil_voltage(w_min)), np.asarray(p.coil_voltage(1.0))
        u_floor = u_lo if not p.unipolar else np.maximum(u_lo, 0.0)
        if np.any(u_floor < 0):
            allowed = f"[{_fmt(u_floor)}, {_fmt(u_hi)}] V but 0"
        else:
            allowed = f"{'(' if np.any(u_floor == 0) else '['}{_fmt(u_floor)}, {_fmt(u_hi)}] V"
        if duty is not None:
            w = _operating_value("duty", duty, p)
            if np.any((w < w_min) | (w > 1)):
                raise ValueError(f"duty {duty!r} is outside the drive's [{w_min:g}, 1]")
            u = p.coil_voltage(w)
            if np.any((u == 0) | (u < u_floor)):
                raise ValueError(f"duty {duty!r} gives {_fmt(u)} V, a current that cannot hold the ball; allowed: the duties "
                                 f"whose volts lie in {allowed}" + (" (the freewheeling diode blocks a negative current)"
                                                                    if p.unipolar else ""))
        else:
            u = _operating_value("voltage", voltage, p)
            if np.any(u > u_hi):
                raise ValueError(f"voltage {voltage!r} V needs duty > 1; allowed: {allowed}")
            if np.any((u == 0) | (u < u_floor)):
                why = ("a current <= 0, which the freewheeling diode blocks" if p.unipolar and np.any(u <= 0)
                       else "no current" if np.any(u == 0) else f"less than the drive's least, {_fmt(u_lo)} V")
                raise ValueError(f"voltage {voltage!r} V gives {why}: it cannot hold the ball; allowed: {allowed}")
            w = p.duty_for(u)
        i = u / R
        with np.errstate(all="ignore"):
            z = np.asarray(p.magnetics.gap_for_force_coefficient(-m * g / (i * i)), dtype=float)
        if np.any(~np.isfinite(z) | (z <= 0) | (z > z_max)):
            raise ValueError(
                f"unreachable equilibrium: voltage {_fmt(u)} V would hold the ball at gap {_fmt(z)} m, "
                f"outside the gap range (0, z_max={p.z_max!r}] m"
            )
    z, i, u, w = np.broadcast_arrays(z, i, u, w)
    x = np.stack([z, np.zeros_like(z), i]).astype(float)
    _check_at_rest(p, x, u)
    return Equilibrium(
        x=x,
        voltage=_scalar_or_array(u),
        duty=_scalar_or_array(w),
        gap=_scalar_or_array(z),
        current=_scalar_or_array(i),
    )


def _given_values(name: str, value: Any) -> np.ndarray:
    """An operating value of :func:`equilibrium` as a finite, non-empty array, else an error
    naming it (an empty one: the check of the points inside named a state x and a voltage u the
    caller never gave)."""
    arr = check_finite(name, value)
    if arr.size == 0:
        raise ValueError(f"{name} holds no values (shape {arr.shape}); allowed: at least one value")
    return arr


def _operating_value(name: str, value: Any, p: PlantParams) -> np.ndarray:
    """:func:`equilibrium`'s ``gap``, ``voltage`` or ``duty`` as a finite array: one value, or
    ``(N,)`` (one per point; a batch's ``N`` members), else an error naming it
    (:func:`_given_values`)."""
    arr = _given_values(name, value)
    members = (p.batch_size,) if p.batch_size else ()
    try:
        np.broadcast_shapes(arr.shape, members)
        ok = arr.ndim <= 1
    except ValueError:
        ok = False
    if not ok:
        allowed = f"one value or {members[0]} (one per member)" if members else "one value or a 1-D array (one per point)"
        raise ValueError(f"{name} must be {allowed}, got shape {arr.shape}")
    return arr


def _full_equilibrium(p: PlantParams, names: tuple[str, ...], gap: Any, voltage: Any, duty: Any,
                      temperature: Any, duty2: Any) -> Equilibrium:
    """:func:`equilibrium` of the model with effects or two windings (at a given gap)."""
    if gap is None or voltage is not None or duty is not None:
        raise ValueError(
            "with effects or two windings give the equilibrium's gap= (the voltage or duty alone does not fix "
            "the split between windings or the temperature); got "
            f"{[k for k, v in (('gap', gap), ('voltage', voltage), ('duty', duty)) if v is not None] or 'none'}"
        )
    if temperature is not None and "thermal" not in names:
        raise ValueError("temperature= needs the thermal effect")
    if duty2 is not None and p.second_winding is None:
        raise ValueError("duty2= needs a two-coil plant")
    z = _operating_value("gap", gap, p)
    z_max = np.asarray(p.z_max, dtype=float)
    if np.any((z <= 0) | (z > z_max)):
        raise ValueError(f"gap {gap!r} m is outside the gap range (0, z_max={p.z_max!r}] m")
    _check_outside_clamp(p, z)
    batch = (p.batch_size,) if p.batch_size else ()
    d2 = None if duty2 is None else _given_values("duty2", duty2)
    if d2 is not None:
        w2_min = lowest_duty(p.bipolar)
        if np.any((d2 < w2_min) | (d2 > 1.0)):
            raise ValueError(f"duty2 {duty2!r} is outside winding 2's drive range [{w2_min:g}, 1]")
        try:
            shape = np.broadcast_shapes(z.shape, d2.shape, batch)
        except ValueError:
            raise ValueError(f"duty2 of shape {d2.shape} does not match the gaps' shape {z.shape}: give one duty2, "
                             "or one per gap") from None
        d2 = np.broadcast_to(d2, shape)
    else:
        shape = np.broadcast_shapes(z.shape, batch)
    z = np.broadcast_to(z, shape)
    zs = np.ascontiguousarray(z.reshape(-1), dtype=float)
    n = zs.size
    plants = p.records(n, names)
    d2 = np.full(n, np.nan) if d2 is None else np.ascontiguousarray(d2.reshape(-1), dtype=float)
    two = p.second_winding is not None
    T_amb = plants["T_amb"]
    if "thermal" in names and temperature is None:
        # currents at rest do not depend on R, so the heat is k(T) H20 with H20 at 20 C, and
        # T - T_amb = R_th H20 (1 + alpha (T - 20)) has the closed form below (with winding 2's
        # duty given, its current u2 / R2(T) does: from there, a fixed-point iteration)
        rest20 = model.rest_state_at(plants, zs, np.full(n, T_REF), d2)
        h20 = _heat(plants, rest20, np.full(n, T_REF))
        den = 1.0 - plants["R_th"] * h20 * ALPHA_COPPER
        closed = (T_amb + plants["R_th"] * h20 * (1.0 - T_REF * ALPHA_COPPER)) / np.where(den > 0, den, 1.0)
        if duty2 is not None:  # decided by the iteration: winding 2's heat u2^2 / R2(T) falls as it warms
            T = _thermal_steady_state(plants, zs, d2, np.where(den > 0, closed, T_amb))
        elif np.any(den <= 0):
            raise ValueError(f"no thermal steady state at gap {gap!r} m: the winding's heat outgrows its cooling "
                             f"(R_th H alpha >= 1, a thermal runaway)")
        else:
            T = closed
    elif temperature is not None:
        T = np.broadcast_to(check_finite("temperature", temperature), (n,)).astype(float)
        check_temperature("temperature", T)
    else:
        T = T_amb.astype(float)
    rest = model.rest_state_at(plants, zs, np.ascontiguousarray(T), d2)
    i1, i2, w1, w2 = rest.T
    if np.any(~np.isfinite(i1)):
        raise ValueError(f"unreachable equilibrium at gap {gap!r} m: the saturated core's force cannot hold the ball")
    w = np.stack([w1, w2]) if two else w1[None]
    w_min = lowest_duty(plants["bipolar"])
    if duty2 is not None and np.any(w1 <= w_min + 1e-12):  # the search for w1 ended at its lower bound
        raise ValueError(f"unreachable equilibrium at gap {gap!r} m with duty2 = {duty2!r}: winding 2 alone pulls harder "
                         f"than the ball's weight, so winding 1 would need a duty below {float(np.max(w_min)):g}; allowed: a smaller duty2")
    # the hold's duty below the drive's lowest (an offset or knee whose lowest volts pull harder than the
    # ball's weight): one winding's duty solved below it, or the two windings' search ended at its bound
    if np.any(w1 < w_min) or (two and np.any(w1 <= w_min + 1e-12)):
        raise ValueError(f"unreachable equilibrium at gap {gap!r} m: it needs a duty below the drive's lowest, "
                         f"{float(np.max(w_min)):g}, whose volts u(w_min) = {_fmt(p.coil_voltage(w_min))} V already "
                         f"drive a current that pulls harder than the ball's weight")
    if np.any(~np.isfinite(w)):
        raise ValueError(f"unreachable equilibrium at gap {gap!r} m: no duty in the drive's range holds the ball there "
                         f"(even full duty, u(1) = {_fmt(p.coil_voltage(1.0))} V" + (", with the supply's sag and the diode's drop"
                                                             if "power_stage" in names else "") + ", pulls too weakly)")
    if np.any(w > 1.0):
        raise ValueError(f"unreachable equilibrium at gap {gap!r} m: it needs duty w = {_fmt(w)} > 1 (full duty drives "
                         f"u(1) = {_fmt(p.coil_voltage(1.0))} V)")
    if "power_stage" in names and np.any(np.stack([i1, i2]) > plants["i_limit"] + 1e-12):
        raise ValueError(f"unreachable equilibrium at gap {gap!r} m: it needs a current {_fmt(np.maximum(i1, i2))} A above "
                         f"the drive's limit {_fmt(plants['i_limit'])} A")
    lo, hi = TEMPERATURE_RANGE
    if "thermal" in names and temperature is None and np.any((T < lo) | (T > hi)):
        # checked after the duty's reach (a hold no duty reaches says so first); else refused
        # below as a "state T" the caller never gave
        raise ValueError(f"no thermal steady state at gap {gap!r} m within the model's {lo:g} to {hi:g} C: the "
                         f"winding's heat at rest there settles it at {_fmt(T)} C; allowed: a smaller gap, or "
                         "the winding held at a given temperature=")
    u = drive_voltage(plants["E"], plants["u_offset"], plants["u_knee"], w)
    comps = _state_names(p, names)  # the API's state order, written once in .dynamics
    rows = {"z": zs, "v": np.zeros(n), "i": i1, "i2": i2, "i_e": np.zeros(n), "T": T}
    x = np.stack([rows[c] for c in comps]).reshape((len(comps),) + z.shape)
    shape = z.shape
    if two:
        volts, duties, cur = u.reshape((2,) + shape), w.reshape((2,) + shape), np.stack([i1, i2]).reshape((2,) + shape)
    else:
        volts, duties, cur = u[0].reshape(shape), w[0].reshape(shape), i1.reshape(shape)
    accel = derivatives(p, x, volts, effects=names)[1]
    if not np.max(np.abs(accel)) < 1e-9 * float(np.max(p.g)):
        raise ValueError(f"unreachable equilibrium: at gap {_fmt(zs)} m the ball is not at rest (dv/dt = {_fmt(accel)} m/s^2)")
    return Equilibrium(x=x, voltage=_scalar_or_array(np.asarray(volts)), duty=_scalar_or_array(np.asarray(duties)),
                       gap=_scalar_or_array(np.asarray(z, dtype=float)), current=_scalar_or_array(np.asarray(cur)))


def _check_outside_clamp(p: PlantParams, z: np.ndarray) -> None:
    """Refuse gaps on or inside the textbook law's force clamp: at the clamp's edge itself the
    compiled law (and its Jacobian) takes the clamped branch, and below it every gap holds
    with the same current."""
    if isinstance(p.magnetics, TextbookMagnetics) and np.any(z <= TEXTBOOK_MIN_GAP):
        raise ValueError(
            f"unreachable equilibrium: gap {_fmt(z)} m lies on or inside the textbook law's force clamp "
            f"(the force K i^2 / z is held at its value at {TEXTBOOK_MIN_GAP} m below it), where no "
            f"gap is an isolated equilibrium; allowed: gaps > {TEXTBOOK_MIN_GAP} m"
        )


def _check_at_rest(p: PlantParams, x: np.ndarray, u: np.ndarray) -> None:
    """Raise unless the compiled model's derivatives vanish at ``x`` under ``u`` (the law's
    analytic inverse and the simulated model agree), outside the textbook law's force clamp."""
    _check_outside_clamp(p, x[0])
    # u = R i by construction, so only the force balance is left to confirm; by the compiled
    # derivatives themselves: the state and volts are this module's own, in range (the public
    # derivatives() would check them again, twice the cost of the whole equilibrium)
    X = np.ascontiguousarray(x.reshape(3, -1).T)
    U = np.ascontiguousarray(np.broadcast_to(u, x.shape[1:]).reshape(-1))
    accel = model.derivatives_at(p.records(X.shape[0]), X, U, np.zeros(X.shape[0]))[:, 1]
    if not np.max(np.abs(accel)) < 1e-9 * float(np.max(p.g)):
        raise ValueError(
            f"unreachable equilibrium: at gap {_fmt(x[0])} m and {_fmt(u)} V the ball is not at rest "
            f"(dv/dt = {_fmt(accel)} m/s^2)"
        )


def _fmt(a: Any) -> str:
    a = np.asarray(a)
    if a.size == 1:  # one value however nested (a batch of one, a winding's row)
        return f"{float(a.reshape(())):.6g}"
    return np.array2string(a.squeeze(), precision=6)


def jacobian(params: PlantParams, x: Any, u: Any, *, effects: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B) = (df/dx, df/du)`` of the free motion (no stop) at any state, analytically
    (:func:`.model.jacobian`).

    ``A`` has shape ``(3, 3)`` and ``B`` ``(3, 1)`` for one state; a batch ``x`` of shape
    ``(3, N)`` gives ``(3, 3, N)`` and ``(3, 1, N)``. The gap must lie in ``[0, z_max]`` and
    ``u`` in the drive's range ``[u(w_min), u(1)]``. With effects or two windings (:func:`.model.full_jacobian`, without
    the drive's limits) the state has :func:`~.dynamics.state_names`' components and ``B``
    one column per driven winding.
    """
    params, names = plant_effects(params, effects)
    if _full(params, names):
        plants, X, U, _, single, index = _full_points(params, x, u, None, names)
        A, B = unsaturated(model.full_jacobian_at, plants, X, U)
        cols = [0, 1] if params.second_winding is not None else [0]
        A, B = A[:, index][:, :, index], B[:, index][:, :, cols]
        if single:
            return A[0], B[0]
        return np.moveaxis(A, 0, -1).copy(), np.moveaxis(B, 0, -1).copy()
    plants, X, U, _, single = _points(params, x, u)
    A, B = model.jacobian_at(plants, X, U)
    if single:
        return A[0], B[0][:, None]
    return np.moveaxis(A, 0, -1).copy(), np.moveaxis(B, 0, -1)[:, None, :].copy()


def check_one_plant(params: Any) -> None:
    """``params`` one plant (a :class:`PlantParams` of scalars), else an error naming it: the
    linear analysis and the responses are of one plant."""
    if not isinstance(params, PlantParams):
        raise TypeError(f"params must be a PlantParams (physics.preset(...)), got {params!r}")
    if params.batch_size is not None:
        raise ValueError(f"params must be one plant, got a batch of {params.batch_size}: take each member "
                         "(params.member(k)) on its own")


def check_operating_point(eq: Any) -> None:
    """``eq`` an :class:`Equilibrium` (or a point with its ``x``, ``voltage`` and ``duty``), else
    a ``TypeError`` naming it."""
    if not all(hasattr(eq, name) for name in ("x", "voltage", "duty")):
        raise TypeError(f"eq must be an Equilibrium (physics.equilibrium(...)) or a point with x, voltage and duty, got {eq!r}")
    if np.ndim(eq.x) != 1:
        raise ValueError(f"eq must be one operating point (the linear model of one plant at one point), got states of "
                         f"shape {np.shape(eq.x)}: linearize each point of a batch on its own")


def linearize(params: PlantParams, eq: Equilibrium, *, input: str = "voltage", effects: Any = None) -> StateSpace:
    """Linear model ``(A, B, C, D)`` about ``eq``; ``C`` measures the gap.

    Args:
        params: plant parameters (scalars).
        eq: an :class:`Equilibrium` from :func:`equilibrium` (or any ``(x, u)`` point's fields).
        input: ``"voltage"`` (u [V], as the seeds) or ``"duty"`` (w, the env's action:
            ``B`` scaled by the drive's ``du/dw`` at ``eq``'s duty, ``E`` for the affine drive).
        effects: the plant effects ``eq`` was found with (:func:`equilibrium`).
    """
    if input not in ("voltage", "duty"):
        raise ValueError(f"input must be 'voltage' or 'duty', got {input!r}")
    check_one_plant(params)
    check_operating_point(eq)
    A, B = jacobian(params, eq.x, eq.voltage, effects=effects)
    if input == "duty":
        B = B * params.coil_voltage_slope(eq.duty)  # du/dw: E for the affine drive
    C = np.zeros((1, A.shape[0]))
    C[0, 0] = 1.0
    D = np.zeros((1, B.shape[1]))
    return StateSpace(A, B, C, D)


def transfer_function(params: PlantParams, eq: Equilibrium, *, input: str = "voltage", winding: int = 0,
                      effects: Any = None) -> TransferFunction:
    """Gap over coil voltage, ``Z(s) / U(s)`` (``input="duty"``: over the duty, ``Z(s) / W(s)``),
    of the linearisation about ``eq`` (:func:`linearize`'s arguments); a two-coil plant's over
    winding ``winding``'s input (0 or 1)."""
    if isinstance(input, (int, np.integer)) and not isinstance(input, (bool, np.bool_)):
        raise TypeError(f"input is 'voltage' or 'duty' (linearize's), got {input!r}: a two-coil plant's winding is "
                        "winding=")
    ss = linearize(params, eq, input=input, effects=effects)
    return siso_transfer_function(ss, input=check_int("winding", winding, 0, params.windings - 1))


def siso_transfer_function(ss: StateSpace, output: int = 0, input: int = 0) -> TransferFunction:
    """The transfer function from input ``input`` to output ``output`` of a state-space model.

    Uses the SISO identity ``c adj(sI - A) b = det(sI - A + b c) - det(sI - A)``, plus
    ``d det(sI - A)``, so the numerator is exact up to rounding; leading coefficients that
    cancel (below 1e-9 of the largest) are dropped. This is the identity python-control's
    ``ss2tf`` uses without slycot (through ``scipy.signal.ss2tf``), which keeps that residue
    as leading coefficients and so shows spurious far-away zeros (docs/analysis.md).
    """
    A, B, C, D = (np.atleast_2d(np.asarray(a, dtype=float)) for a in ss)  # noqa: N806
    n = A.shape[0]
    # (a mismatch failed inside np.poly or numpy's broadcast, naming no matrix)
    for name, arr, want in (("A", A, (n, n)), ("B", B, (n, None)), ("C", C, (None, n)), ("D", D, (C.shape[0], B.shape[1]))):
        if arr.ndim != 2 or any(w is not None and g != w for g, w in zip(arr.shape, want, strict=True)) or arr.size == 0:
            shape = " x ".join("any" if w is None else str(w) for w in want)
            raise ValueError(f"{name} must be a non-empty {shape} array (A n x n, B n x m, C p x n, D p x m), got shape {arr.shape}")
    for name, value in (("output", output), ("input", input)):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise TypeError(f"{name} must be an integer channel index, got {value!r}")
    if not (0 <= output < C.shape[0] and 0 <= input < B.shape[1]):
        raise ValueError(
            f"channel (output {output!r}, input {input!r}) is outside the model's "
            f"{C.shape[0]} output(s) and {B.shape[1]} input(s)"
        )
    b, c, d = B[:, input : input + 1], C[output : output + 1, :], D[output, input]
    den = np.poly(A)
    num = np.poly(A - b @ c) - den + d * den
    scale = max(np.max(np.abs(num)), 1e-300)
    nz = np.flatnonzero(np.abs(num) > 1e-9 * scale)
    num = num[nz[0] :] if nz.size else np.zeros(1)
    return TransferFunction(num=num, den=den, poles=np.linalg.eigvals(A))
