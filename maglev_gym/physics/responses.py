"""Open-loop responses: the linearisation and the nonlinear plant driven by the same input.

Seed 001 ends by comparing its closed-form linear step response with a simulation of the
nonlinear model. This module does that for any preset, operating point and input:

* :func:`linear_response`: the linearisation about an equilibrium
  (:func:`.analysis.linearize`), in absolute coordinates ``x = x_eq + dx``. A constant input
  (a step) uses seed 001's closed form (:func:`.modal.step_closed_form`), exact at every ``t``;
  a sampled input (held from one sample to the next) uses python-control
  (``control.sample_system`` with zero-order hold, then ``control.forced_response``), exact for
  that held input.
* :func:`nonlinear_response`: the same held input through :func:`.dynamics.rk4_step` (RK4
  with the contact model), so the ball stops at the magnet face and at the end of travel.
* :func:`compare_step`: both for a step from an equilibrium, and where they part
  (:func:`parting_times`) and when the ball reaches a stop (:func:`stop_time`).

Inputs are in the units of ``input``: coil voltage ``u`` [V] (``"voltage"``, as the seeds) or
duty ``w`` (``"duty"``, the env's action; the plant sees ``u = E w``). The state's first
component is the gap ``z`` [m] (positive downward).

>>> from maglev_gym import physics
>>> from maglev_gym.physics import responses
>>> p = physics.preset("textbook")
>>> eq = physics.equilibrium(p, voltage=7.0)
>>> cmp = responses.compare_step(p, eq, step=0.01)     # +0.01 V, until the ball hits a stop
>>> [round(t, 3) for t in cmp.parting_times]           # when the gaps differ by 1 %, 10 % [s]
[0.113, 0.178]
>>> cmp.stop, round(cmp.stop_time, 3)                  # which stop the ball reaches, and when [s]
('magnet face', 0.205)

Integration steps: the RK4 step is at most ``0.01 / |lambda_max|`` (``lambda_max`` the
fastest eigenvalue of the Jacobian at the initial state), so its error stays far below the
differences being measured; the default sample step is five such steps, on a 1-2-5 grid.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from .analysis import (
    Equilibrium,
    StateSpace,
    check_one_plant,
    check_operating_point,
    jacobian,
    linearize,
)
from .dynamics import MAX_SUBSTEPS, check_finite, rk4_step
from .modal import MAX_GROWTH, step_closed_form
from .params import PlantParams, lowest_duty

__all__ = [
    "Response",
    "StepComparison",
    "linear_response",
    "nonlinear_response",
    "compare_step",
    "parting_times",
    "stop_time",
    "default_steps",
]

#: RK4 step bound: ``h |lambda_max| <= RK4_STEP_FACTOR``.
RK4_STEP_FACTOR = 0.01
#: Default sample step: ``SAMPLE_STEP_FACTOR / |lambda_max|``, rounded down to 1, 2 or 5 x 10^k.
SAMPLE_STEP_FACTOR = 0.05
#: Most samples one response may hold (a guard against a duration/step that cannot finish).
MAX_SAMPLES = 1_000_000
#: Most RK4 steps (samples times sub-steps) one nonlinear response may take: MAX_SAMPLES's guard
#: for a coarse grid, whose samples each take many sub-steps (MAX_SAMPLES samples of
#: MAX_SUBSTEPS each would run for hours); a few seconds of integration.
MAX_RK4_STEPS = 100 * MAX_SAMPLES

_INPUTS = ("voltage", "duty")


class Response(NamedTuple):
    """A trajectory on a uniform time grid, in absolute coordinates."""

    t: np.ndarray  #: times [s], shape (T,), from 0
    x: np.ndarray  #: states, shape (n, T): gap [m], velocity [m/s], current [A], ...
    u: np.ndarray  #: inputs in ``input``'s units, shape (m, T): ``u[:, k]`` is held from t[k] to t[k+1]
    input: str  #: ``"voltage"`` (u [V]) or ``"duty"`` (w)


class StepComparison(NamedTuple):
    """A step from an equilibrium through the linearisation and the nonlinear plant."""

    linear: Response
    nonlinear: Response
    equilibrium: Equilibrium
    step: np.ndarray  #: the input step, shape (m,), in ``input``'s units
    thresholds: tuple[float, ...]  #: relative gap differences, e.g. (0.01, 0.1)
    parting_times: tuple[float | None, ...]  #: first time [s] each is exceeded (None: never)
    stop: str | None  #: "magnet face" or "end of travel" (None: no stop reached)
    stop_time: float | None  #: when the nonlinear ball reaches it [s]
    linear_stop_time: float | None  #: when the linear gap crosses a stop [s] (it has no contact)
    substeps: int  #: RK4 steps per sample of the nonlinear run


# ---------------------------------------------------------------------------------------------
# checks


def _check_input_kind(input: str) -> None:
    if input not in _INPUTS:
        raise ValueError(f"input must be 'voltage' or 'duty', got {input!r}")


def _operating_input(eq: Equilibrium, input: str) -> np.ndarray:
    value = eq.voltage if input == "voltage" else eq.duty
    return np.atleast_1d(np.asarray(value, dtype=float))


def _input_range(params: PlantParams, input: str) -> tuple[float, float]:
    """The drive's duties ``[w_min, 1]`` (``w_min = -1`` for a bipolar drive, else 0), or their
    volts ``[u(w_min), u(1)]``: the range :func:`.dynamics.derivatives` takes."""
    w_min = lowest_duty(params.bipolar)
    if input == "duty":
        return w_min, 1.0
    return float(params.coil_voltage(w_min)), float(params.coil_voltage(1.0))


def _check_input_values(params: PlantParams, u: np.ndarray, input: str) -> None:
    lo, hi = _input_range(params, input)
    bad = (u < lo) | (u > hi)
    if np.any(bad):
        unit = " V" if input == "voltage" else ""
        value = u[bad].flat[0]
        raise ValueError(
            f"{input} {value:.6g}{unit} is outside the drive's range [{lo:g}, {hi:g}]{unit}"
            + (f" (E = {float(params.E):g} V)" if input == "voltage" else "")
        )


def _check_grid(t: Any, *, uniform: bool) -> np.ndarray:
    t = check_finite("t", t)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be a 1-D time grid of at least 2 samples, got shape {t.shape}")
    if t.size > MAX_SAMPLES:
        raise ValueError(f"t has {t.size} samples; at most {MAX_SAMPLES} are allowed")
    if t[0] != 0.0:
        raise ValueError(f"t must start at 0 s, got t[0] = {t[0]!r}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        raise ValueError("t must be strictly increasing")
    if uniform and not np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        raise ValueError("t must be a uniform grid (a held input needs one sample step)")
    return t


def _check_state(x0: Any, n: int, name: str = "x0") -> np.ndarray:
    x0 = check_finite(name, x0)
    if x0.shape != (n,):
        raise ValueError(f"{name} must hold {n} values, one per state, got shape {x0.shape}")
    return x0


def _input_samples(u: Any, m: int, size: int) -> tuple[np.ndarray, bool]:
    """``(u (m, size), constant?)`` from a scalar or (m,) constant or an (m, size)/(size,) signal."""
    arr = check_finite("u", u)
    if arr.ndim == 0 or (arr.ndim == 1 and arr.size == m):
        return np.broadcast_to(arr.reshape(m, 1) if arr.ndim else arr, (m, size)).astype(float), True
    if arr.ndim == 1 and m == 1 and arr.size == size:
        return arr.reshape(1, size), False
    if arr.ndim == 2 and arr.shape == (m, size):
        return arr, False
    raise ValueError(
        f"u must be a constant (a scalar or {m} value(s)) or a signal of shape ({m}, {size}), "
        f"got shape {arr.shape}"
    )


def _plant_voltage(params: PlantParams, u: np.ndarray, input: str) -> Any:
    """The plant's input for one sample: the coil voltage, a float for one coil."""
    volts = u if input == "voltage" else params.coil_voltage(u)
    return float(volts[0]) if volts.size == 1 else volts


# ---------------------------------------------------------------------------------------------
# steps


def _fastest_rate(params: PlantParams, x: np.ndarray, volts: Any) -> float:
    A, _ = jacobian(params, x, volts)  # noqa: N806
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _round_125(x: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``x``."""
    k = math.floor(math.log10(x))
    for mant in (5.0, 2.0, 1.0):
        if mant * 10.0**k <= x * (1 + 1e-12):
            return mant * 10.0**k
    return 10.0 ** (k - 1) * 5.0


def default_steps(params: PlantParams, x0: Any, u0: Any, input: str = "voltage") -> tuple[float, int]:
    """``(dt, substeps)``: the default sample step [s] and RK4 steps per sample at ``(x0, u0)``.

    ``dt = SAMPLE_STEP_FACTOR / |lambda_max|`` rounded down to 1-2-5, and enough sub-steps for
    ``h |lambda_max| <= RK4_STEP_FACTOR``; ``lambda_max`` is the fastest eigenvalue of the
    Jacobian at ``(x0, u0)``.
    """
    _check_input_kind(input)
    check_one_plant(params)
    x0 = _check_state(x0, _state_count(params))
    u0 = np.atleast_1d(check_finite("u0", u0))
    rate = max(_fastest_rate(params, x0, _plant_voltage(params, u0, input)), 1e-6)
    dt = _round_125(SAMPLE_STEP_FACTOR / rate)
    return dt, _substeps_for(dt, rate)


def _substeps_for(dt: float, rate: float) -> int:
    return max(1, math.ceil(dt * rate / RK4_STEP_FACTOR - 1e-9))


# ---------------------------------------------------------------------------------------------
# responses


def linear_response(
    params: PlantParams,
    eq: Equilibrium,
    t: Any,
    u: Any,
    *,
    x0: Any = None,
    input: str = "voltage",
) -> Response:
    """The linearisation about ``eq`` driven by ``u`` from ``x0``, in absolute coordinates.

    Args:
        params: plant parameters (one plant).
        eq: the operating point (:func:`.analysis.equilibrium`).
        t: time grid [s] from 0 (uniform for a sampled ``u``).
        u: the input in ``input``'s units (absolute, not a deviation): a constant (a scalar,
            or one value per input) is a step from ``eq``'s input at t = 0, evaluated in closed
            form; a signal of shape ``(m, T)`` (``(T,)`` for one input) is held from each
            sample to the next (zero-order hold, through python-control).
        x0: initial state (absolute); ``eq.x`` by default.
        input: ``"voltage"`` or ``"duty"``.
    """
    _check_input_kind(input)
    ss = _linearized(params, eq, input)
    n, m = ss.B.shape
    u_eq = _operating_input(eq, input)
    x_eq = np.asarray(eq.x, dtype=float)
    x0 = x_eq.copy() if x0 is None else _check_state(x0, n)
    t = check_finite("t", t)
    u_samples, constant = _input_samples(u, m, t.size if t.ndim == 1 else 0)
    t = _check_grid(t, uniform=not constant)
    _check_input_values(params, u_samples, input)
    _check_growth(ss.A, float(t[-1]))
    dx0 = x0 - x_eq
    if constant:
        dx = step_closed_form(ss.A, ss.B, u_samples[:, 0] - u_eq, dx0)(t)
    else:
        import control  # imported on use: physics itself needs only numpy

        sysd = control.sample_system(ss.to_control(), float(t[1] - t[0]), method="zoh")
        dx = control.forced_response(sysd, T=t, U=u_samples - u_eq[:, None], X0=dx0).states
    return Response(t=t, x=x_eq[:, None] + np.reshape(dx, (n, t.size)), u=u_samples, input=input)


def _check_growth(A: np.ndarray, span: float) -> None:  # noqa: N803
    """Refuse a span over which the unstable linear response would overflow a float."""
    rate = float(np.max(np.real(np.linalg.eigvals(A))))
    if rate * span > MAX_GROWTH:
        raise ValueError(
            f"a linear response over {span:g} s grows as e^({rate:.6g} t) and overflows past "
            f"{MAX_GROWTH / rate:.3g} s; simulate a shorter span"
        )


def nonlinear_response(
    params: PlantParams,
    t: Any,
    u: Any,
    x0: Any,
    *,
    input: str = "voltage",
    substeps: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Response:
    """The nonlinear plant (RK4 with contact) driven by ``u`` held per sample, from ``x0``.

    Args:
        params: plant parameters (one plant).
        t: uniform time grid [s] from 0.
        u: the input in ``input``'s units: a constant (scalar or one value per input) or a
            signal of shape ``(m, T)`` (``(T,)`` for one input), ``u[:, k]`` held over
            ``[t[k], t[k+1])``.
        x0: initial state (absolute).
        input: ``"voltage"`` or ``"duty"``.
        substeps: RK4 steps per sample; by default enough for ``h |lambda_max| <= 0.01``.
        progress: called as ``progress(done, total)`` samples about a hundred times along the way.
    """
    _check_input_kind(input)
    check_one_plant(params)
    x0 = _check_state(x0, _state_count(params))
    t = _check_grid(t, uniform=True)
    m = params.windings  # one input per driven winding
    u_samples, _ = _input_samples(u, m, t.size)
    _check_input_values(params, u_samples, input)
    dt = float(t[1] - t[0])
    substeps = _resolve_substeps(params, x0, u_samples[:, 0], input, dt, substeps, t.size)
    x = _integrate(params, x0, lambda k: u_samples[:, k], input, dt, substeps, t.size, progress=progress)
    return Response(t=t, x=x, u=u_samples, input=input)


def _state_count(params: PlantParams) -> int:
    """The plant's states without effects: ``(z, v, i)``, and ``i2`` for a two-coil plant."""
    return 2 + params.windings


def _linearized(params: PlantParams, eq: Equilibrium, input: str) -> StateSpace:
    """:func:`.analysis.linearize` of one plant about an operating point found without effects
    (the responses' models), else an error naming what is wrong."""
    check_one_plant(params)
    check_operating_point(eq)
    if np.size(eq.x) != _state_count(params):
        raise ValueError(f"eq holds {np.size(eq.x)} states, the plant without effects {_state_count(params)}: the "
                         "responses take an operating point found without effects (physics.linearize(params, eq, "
                         "effects=...) gives the linear model with them)")
    return linearize(params, eq, input=input)


def _resolve_substeps(
    params: PlantParams, x0: np.ndarray, u0: np.ndarray, input: str, dt: float, substeps: int | None,
    size: int | None = None,
) -> int:
    """RK4 steps per sample of ``dt`` (given, or :data:`RK4_STEP_FACTOR`'s from the fastest mode
    at ``(x0, u0)``), refused before any work where a sample would take more than
    :data:`MAX_SUBSTEPS` or ``size`` samples more than :data:`MAX_RK4_STEPS` in all."""
    if substeps is None:
        rate = _fastest_rate(params, x0, _plant_voltage(params, u0, input))
        substeps = _substeps_for(dt, rate)
        if substeps > MAX_SUBSTEPS:
            raise ValueError(
                f"t's step {dt:g} s needs {substeps} RK4 sub-steps per sample (h |lambda| <= {RK4_STEP_FACTOR:g} for the "
                f"plant's fastest mode at x0, {rate:.4g} 1/s); allowed: at most {MAX_SUBSTEPS}, a t step of at most "
                f"{MAX_SUBSTEPS * RK4_STEP_FACTOR / rate:.3g} s"
            )
    elif isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or not 1 <= substeps <= MAX_SUBSTEPS:
        raise ValueError(f"substeps must be an integer >= 1 and at most {MAX_SUBSTEPS}, or None, got {substeps!r}")
    if size is not None and (size - 1) * int(substeps) > MAX_RK4_STEPS:
        raise ValueError(
            f"{size} samples of {int(substeps)} RK4 sub-steps each ({(size - 1) * int(substeps):.3g} RK4 steps over "
            f"{(size - 1) * dt:g} s); allowed: at most {MAX_RK4_STEPS:.3g} in all: a shorter span or fewer sub-steps"
        )
    return int(substeps)


def _integrate(
    params: PlantParams,
    x0: np.ndarray,
    u_at: Any,
    input: str,
    dt: float,
    substeps: int,
    size: int,
    *,
    until_stop: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> np.ndarray:
    """States at ``size`` samples (fewer with ``until_stop``: 20 % past the first stop).

    ``progress(done, size)`` is called about a hundred times along the way.
    """
    x = np.empty((x0.size, size))
    x[:, 0] = x0
    z_max = float(params.z_max)
    stopped_at = 0 if _at_stop(x0[0], z_max) else None
    every = max(1, size // 100)
    for k in range(size - 1):
        x[:, k + 1] = rk4_step(params, x[:, k], _plant_voltage(params, u_at(k), input), dt, substeps)
        if progress is not None and (k + 1) % every == 0:
            progress(k + 1, size)
        if until_stop:
            if stopped_at is None and _at_stop(x[0, k + 1], z_max):
                stopped_at = k + 1
            if stopped_at is not None and k + 1 >= max(1.2 * stopped_at, stopped_at + 10):
                return x[:, : k + 2]
    return x


def _at_stop(z: float, z_max: float) -> bool:
    return z <= 0.0 or z >= z_max


# ---------------------------------------------------------------------------------------------
# where they part


def parting_times(
    linear: Response, nonlinear: Response, reference: Any, thresholds: Any = (0.01, 0.1)
) -> tuple[float | None, ...]:
    """First times [s] at which the linear and nonlinear gaps differ by each threshold.

    The difference is relative to the nonlinear gap's excursion from ``reference`` (the
    equilibrium gap): ``|z_lin - z_nl| > thr * max_{s <= t} |z_nl(s) - reference|``. The running
    maximum keeps a moment where the excursion passes through zero from counting as parting.
    Crossings are interpolated linearly between samples; ``None`` where never exceeded.
    """
    if linear.t.shape != nonlinear.t.shape or not np.array_equal(linear.t, nonlinear.t):
        raise ValueError("linear and nonlinear responses must share one time grid")
    thresholds = check_finite("thresholds", thresholds).reshape(-1)
    if np.any(thresholds <= 0):
        raise ValueError(f"thresholds must be > 0, got {thresholds!r}")
    ref = float(check_finite("reference", reference))
    t = nonlinear.t
    excursion = np.maximum.accumulate(np.abs(nonlinear.x[0] - ref))
    diff = np.abs(linear.x[0] - nonlinear.x[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(excursion > 0, diff / np.where(excursion > 0, excursion, 1.0), np.where(diff > 0, np.inf, 0.0))
    out: list[float | None] = []
    for thr in thresholds:
        above = np.flatnonzero(rel > thr)
        if above.size == 0:
            out.append(None)
            continue
        k = int(above[0])
        if k == 0 or not np.isfinite(rel[k]):
            out.append(float(t[k]))
            continue
        frac = (thr - rel[k - 1]) / (rel[k] - rel[k - 1])
        out.append(float(t[k - 1] + frac * (t[k] - t[k - 1])))
    return tuple(out)


def stop_time(params: PlantParams, response: Response, *, substeps: int | None = None) -> tuple[str | None, float | None]:
    """``(stop, time)``: where and when the nonlinear ball first reaches a stop.

    ``stop`` is ``"magnet face"`` (``z = 0``) or ``"end of travel"`` (``z = z_max``); ``(None,
    None)`` if it never does. The time is refined inside the sample interval by bisection on
    the RK4 step length (to 1e-6 of the sample step).
    """
    z, z_max = response.x[0], float(params.z_max)
    hits = np.flatnonzero((z <= 0.0) | (z >= z_max))
    if hits.size == 0:
        return None, None
    k = int(hits[0])
    which = "magnet face" if z[k] <= 0.0 else "end of travel"
    if k == 0:
        return which, 0.0
    t, x_prev = response.t, response.x[:, k - 1]
    dt = float(t[k] - t[k - 1])
    volts = _plant_voltage(params, response.u[:, k - 1], response.input)
    rate = _fastest_rate(params, x_prev, volts)
    lo, hi = 0.0, dt
    while hi - lo > 1e-6 * dt:
        mid = 0.5 * (lo + hi)
        # the stop acts inside the RK4 stages (a stage past the face moves no further), so the
        # last RK4 step lands short of it by up to its own length: keep those steps short
        steps = max(substeps or _substeps_for(mid, rate), math.ceil(mid / (1e-4 * dt)))
        zm = rk4_step(params, x_prev, volts, mid, steps)[0]
        if _at_stop(float(zm), z_max):
            hi = mid
        else:
            lo = mid
    return which, float(t[k - 1] + hi)


def _linear_stop_time(params: PlantParams, linear: Response) -> float | None:
    z, t, z_max = linear.x[0], linear.t, float(params.z_max)
    outside = np.flatnonzero((z <= 0.0) | (z >= z_max))
    if outside.size == 0:
        return None
    k = int(outside[0])
    if k == 0:
        return 0.0
    bound = 0.0 if z[k] <= 0.0 else z_max
    frac = (bound - z[k - 1]) / (z[k] - z[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def compare_step(
    params: PlantParams,
    eq: Equilibrium,
    step: Any,
    *,
    input: str = "voltage",
    dx0: Any = None,
    duration: float | None = None,
    dt: float | None = None,
    substeps: int | None = None,
    thresholds: Any = (0.01, 0.1),
    max_duration: float = 2.0,
    progress: Callable[[int, int], None] | None = None,
) -> StepComparison:
    """A step of ``step`` from ``eq`` (plus an initial offset ``dx0``), linear vs nonlinear.

    Args:
        params: plant parameters (one plant).
        eq: the operating point; the input jumps from its value to ``eq's + step`` at t = 0.
        step: the input step in ``input``'s units, a scalar or one value per input.
        input: ``"voltage"`` or ``"duty"``.
        dx0: initial deviation from ``eq.x`` (one value per state); zero by default.
        duration: simulated time [s]; by default until 20 % past the moment the ball reaches a
            stop, at most ``max_duration``.
        dt: sample step [s]; by default :func:`default_steps`.
        substeps: RK4 steps per sample; by default ``h |lambda_max| <= 0.01``.
        thresholds: relative gap differences to time (:func:`parting_times`).
        max_duration: the cap [s] of the default duration.
        progress: called as ``progress(done, total)`` samples while the nonlinear run advances.

    Raises:
        ValueError: naming the value, for a non-finite or out-of-range step (the input must
            stay in the drive's range), a bad offset, duration, step or threshold.
    """
    _check_input_kind(input)
    ss = _linearized(params, eq, input)
    n, m = ss.B.shape
    u_eq = _operating_input(eq, input)
    step = check_finite("step", step).reshape(-1)
    if step.shape != (m,):
        raise ValueError(f"step must hold {m} value(s), one per input, got {step!r}")
    u = u_eq + step
    _check_input_values(params, u[:, None], input)
    x_eq = np.asarray(eq.x, dtype=float)
    x0 = x_eq + (np.zeros(n) if dx0 is None else _check_state(dx0, n, "dx0"))
    if not (0.0 <= x0[0] <= float(params.z_max)):
        raise ValueError(
            f"dx0 puts the gap at {x0[0]:.6g} m, outside the travel [0, z_max={float(params.z_max):g}] m"
        )
    for name, value in (("duration", duration), ("dt", dt), ("max_duration", max_duration)):
        if value is None:
            continue
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            # (a string reached np.isfinite, whose TypeError named neither the field nor the value)
            raise TypeError(f"{name} must be a finite time > 0 s (a real number), got {value!r}")
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be a finite time > 0 s, got {value!r}")
    dt_default, _ = default_steps(params, x0, u, input)
    if dt is not None and dt > dt_default / SAMPLE_STEP_FACTOR:
        # coarser than the fastest time constant: the samples would not see the response (the
        # times the plants part and reach a stop would read as the first sample's)
        raise ValueError(f"dt = {dt:g} s is longer than the plant's fastest time constant (about "
                         f"{dt_default / SAMPLE_STEP_FACTOR:.3g} s); at most that, by default {dt_default:g} s")
    dt = float(dt if dt is not None else dt_default)
    span = float(duration if duration is not None else max_duration)
    size = int(round(span / dt)) + 1
    if size > MAX_SAMPLES:
        raise ValueError(
            # :g past 10^12: a tiny dt's count ran to 300 digits
            f"duration {span:g} s at dt {dt:g} s needs {size if size < 10**12 else f'{float(size):.3g}'} samples; "
            f"at most {MAX_SAMPLES} are allowed"
        )
    if size < 2:
        raise ValueError(f"duration {span:g} s is shorter than one sample step dt = {dt:g} s")
    _check_growth(ss.A, span)
    substeps = _resolve_substeps(params, x0, u, input, dt, substeps, size)
    x_nl = _integrate(
        params, x0, lambda k: u, input, dt, substeps, size, until_stop=duration is None, progress=progress
    )
    t = np.arange(x_nl.shape[1]) * dt
    u_samples = np.repeat(u[:, None], t.size, axis=1)
    nonlinear = Response(t=t, x=x_nl, u=u_samples, input=input)
    linear = linear_response(params, eq, t, u, x0=x0, input=input)
    thresholds = tuple(float(v) for v in check_finite("thresholds", thresholds).reshape(-1))
    parts = parting_times(linear, nonlinear, x_eq[0], thresholds)
    stop, t_stop = stop_time(params, nonlinear)
    return StepComparison(
        linear=linear,
        nonlinear=nonlinear,
        equilibrium=eq,
        step=step,
        thresholds=thresholds,
        parting_times=parts,
        stop=stop,
        stop_time=t_stop,
        linear_stop_time=_linear_stop_time(params, linear),
        substeps=substeps,
    )
