"""Discrete-time LQR baseline with integral action, a steady-state Kalman observer and gain scheduling.

Design (all from :mod:`maglev_gym.physics`, never a re-derived model):

1. **Linearisation.** ``physics.linearize(p, physics.equilibrium(p, gap=r), input="duty")``
   gives the continuous ``(A, B)`` in the state ``(z, v, i)`` about the equilibrium
   ``x_eq(r) = (r, 0, i_eq)`` held by the duty ``w_eq(r)``.
2. **Zero-order hold** with the env's control period ``dt``: ``expm`` of the augmented matrix
   ``[[A, B], [0, 0]] dt`` (exact ZOH).
3. **Augmented regulator state** ``s = (dz, dv, di, xi, w_{k-d}, ..., w_{k-1})``: the deviation
   from the equilibrium, the discrete integral of the gap error ``xi_{k+1} = xi_k + dt (z_k - r)``
   and, when the drive delays the action by ``d`` steps, the ``d`` commands still in flight
   (known exactly to the controller), so the delay is part of the design, not a surprise.
4. **Weights (Bryson's rule)**, ``Q = diag(1/dz_max^2, 1/dv_max^2, 1/di_max^2, 1/xi_max^2, 0...)``,
   ``R = 1/dw_max^2``; the defaults (:class:`LQRWeights`) are ``dz_max = 0.5 mm``,
   ``dv_max = 50 mm/s``, ``di_max = 0.2 i_eq``, ``xi_max = 0.5 mm * 25 ms``, ``dw_max = 0.2``:
   a gap error of half a millimetre costs as much as a fifth of the duty range.
   ``K`` from ``scipy.linalg.solve_discrete_are``.
5. **Control law** ``w = clip(w_eq(r) - K s, w_min, 1)`` with the equilibrium duty as
   feed-forward, the operating point's gap ``r`` clipped to the gaps whose equilibrium the
   drive reaches (:meth:`LQRController.top_gap`: a set-point beyond is held as near as the
   duty allows, the prefilter's start at a low-hanging ball, say);
   **anti-windup** by conditional integration: while the command is clipped, the integrator
   is frozen whenever integrating would push further into the limit.
6. **Observer.** Only what the env observes: the gap from the *nominal* sensor curve
   (``env.sensor.invert(V)``) and the measured current; a steady-state Kalman filter
   (predictor-corrector form) on the discretised model, augmented with a constant
   acceleration bias ``d`` (a disturbance state: a wrong mass or an external force), so the
   velocity estimate stays unbiased when the plant differs from the model. It predicts with
   the duty actually applied (the clipped command, ``d`` steps old under a delay). Noise
   defaults (:class:`ObserverNoise`): gap 27 um and current 6.5 mA (the measured noise of a
   real unit, plant-data.md), process noise 2 m/s^2 on the acceleration, 20 mA on the current
   per step and 5 m/s^2/sqrt(s) on the bias.
7. **Start at rest.** An episode starts with the ball at rest holding its own equilibrium
   current, so the first reading's current excess over the nominal holding current is the
   plant's, not a state error: the observer starts with the bias that explains it, the
   pending duties at the duty that holds it and the integrator at its steady state for it
   (the first command is that duty). Read as an error, the excess of a plant needing 17-34 %
   more current than the nominal's commanded duty 0 at the first step and lost the ball on
   the realistic suite's ``rig`` (the episodes lost, before and after: docs/experiments.md,
   "The LQR's start at rest"). Only
   an excess within :data:`REST_CURRENT_BAND` (50 %) of the holding current counts as the
   plant's: a start given as a ``state`` need not be at rest.

Two coils (``MagLevTwoCoil-v0``): the same design with the state ``(z, v, i1, i2)``, both
windings' duties as inputs (``K`` has one row per winding, ``R = I / dw_max^2``), each current's
weight ``0.2 i_eq,k`` and both currents measured; the operating point runs both windings at one
duty (:func:`maglev_gym.physics.equilibrium`).

Two entries: ``lqr`` (``scheduled=False``: gains and observer from the single linearisation at
the preset's nominal gap; the equilibrium ``x_eq(r), w_eq(r)`` still follows the reference, it
is exact and cheap) and ``lqr-scheduled`` (gains and observer re-designed on a grid of reference
gaps over the reachable range and picked per member, nearest grid point). The nominal design
holds only near its gap: on ``mls`` (designed at 8 mm) its loop on the plant linearised at ``r``
is unstable from about 16.2 mm on (the ball oscillates at 16.5 mm and falls at 17), while
``lqr-scheduled`` holds every reachable gap; on ``khalil`` (designed at 50 mm) it is unstable
below about 14 mm and lightly damped up to about 20 mm (from rest at the reference, the ball
falls at 18 mm and below, oscillates by millimetres at 20); on ``textbook`` and ``hafner`` the
nominal design is stable over the whole grid.

The controller is vectorised over ``N`` members: ``controller(obs)`` takes ``(N, obs_dim)``
(or one ``(obs_dim,)`` observation) and returns ``(N, inputs)`` (or ``(inputs,)``) float32 duties
(one per driven winding; in ``[w_min, 1]``, ``w_min = -1`` for a bipolar drive);
``reset(mask)`` re-initialises the members whose episode restarted, on their next observation:
under a SAME_STEP autoreset (``MagLevVectorEnv``'s default) the observation of the step that
ends an episode is already the next one's first, so ``reset(terminated | truncated)`` after
that step; under NEXT_STEP that observation is the old episode's last and the new first one
comes a step later, so the mask of the step before (:meth:`LQRController.reset`).
:meth:`LQRController.predict` is Stable-Baselines3's ``predict`` on the same law, its
``episode_start`` the mask, so that SB3's ``evaluate_policy`` runs the baseline on a ``VecEnv``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from maglev_gym import physics
from maglev_gym.checks import check_bool, check_int, check_number, check_real_array
from maglev_gym.sensors import CURRENT_NOISE

__all__ = [
    "LQRWeights",
    "ObserverNoise",
    "LQRDesign",
    "zoh",
    "design",
    "LQRController",
    "make_lqr",
    "MAX_DELAY_STEPS",
    "REST_CURRENT_BAND",
]


@dataclass(frozen=True)
class LQRWeights:
    """Bryson's-rule weights: the largest acceptable excursion of each regulated quantity.

    Attributes:
        gap: gap error [m] (0.5 mm).
        velocity: ball velocity [m/s] (50 mm/s).
        current_fraction: current deviation as a fraction of the equilibrium current (0.2).
        integral: integral of the gap error [m s] (0.5 mm over 25 ms).
        duty: duty deviation (0.2).
    """

    gap: float = 0.5e-3
    velocity: float = 0.05
    current_fraction: float = 0.2
    integral: float = 0.5e-3 * 0.025
    duty: float = 0.2


@dataclass(frozen=True)
class ObserverNoise:
    """Standard deviations for the steady-state Kalman filter.

    Attributes:
        gap: measurement noise of the inverted gap [m] (27 um, plant-data.md).
        current: measurement noise of the current [A] (6.5 mA, plant-data.md).
        accel: process noise on the acceleration [m/s^2] (model error per step).
        current_process: process noise on the current per step [A].
        bias_rate: random-walk rate of the acceleration bias [m/s^2 per sqrt(s)].
    """

    gap: float = 2.7e-5
    current: float = CURRENT_NOISE
    accel: float = 2.0
    current_process: float = 0.02
    bias_rate: float = 5.0


@dataclass(frozen=True)
class LQRDesign:
    """One operating point's regulator and observer (deviation coordinates).

    ``K`` has shape ``(1, 4 + delay)`` over ``(dz, dv, di, xi, pending duties...)``; the
    observer's state is ``(z, v, i, d)`` with ``Ao (4, 4)``, ``Bo (4, 1)`` and the
    corrector gain ``M (4, 2)`` on the measurement ``(z, i)``. Two coils: ``K (2, 5 + 2
    delay)`` over ``(dz, dv, di1, di2, xi, pending duties...)``, the observer on ``(z, v, i1,
    i2, d)`` with ``M (5, 3)`` on ``(z, i1, i2)``.

    ``rest_bias`` ``(currents,)`` and ``rest_duty`` ``(inputs, currents)`` are the model's
    steady state at rest, per ampere of current over the equilibrium's: the acceleration bias
    that holds the ball there with it (``-A[1, 2:]``) and the duties that hold that current
    (``-B[2:]^-1 A[2:, 2:]``); the controller starts an episode from them.
    """

    gap: float
    x_eq: np.ndarray
    w_eq: Any
    Ad: np.ndarray
    Bd: np.ndarray
    K: np.ndarray
    Ao: np.ndarray
    Bo: np.ndarray
    M: np.ndarray
    closed_loop_poles: np.ndarray
    rest_bias: np.ndarray
    rest_duty: np.ndarray


#: The longest drive delay the design takes [control periods]. Each period of delay adds a
#: state to the regulator's Riccati problem, and what the unstable pole does over the dead time
#: ``delay_steps * dt`` soon swamps it: at the presets' 2 ms period the ball is already lost
#: by 20 (mls, 40 ms) to 30 (khalil, 60 ms) periods, and from about 50 on the gain blows up
#: (mls: x3.5 at 50, x180 at 100, over its value up to 20) until the solver gives up (200) with
#: an error that blamed the period alone. A shorter period makes more periods useful, so the
#: cap is not lower: 50 covers every delay the rig calibration identifies
#: (``maglev_gym.calibration.fit.MAX_DELAY`` samples) and keeps a design within a second or two
#: (the scheduled controller makes up to ``grid`` of them; 3000 periods took over a minute).
MAX_DELAY_STEPS = 50

#: How far, as a fraction of the nominal holding current, an episode's first current reading
#: may lie from it and still be taken as the plant's own holding current (the start at rest,
#: :meth:`LQRController._start_at_rest`); beyond, the excess is clipped to this. The realistic
#: suite's ``rig`` plants hold with up to 34 % more; a start given as a ``state`` need not be at
#: rest: read whole, a coil at 0 A at the reference (or at 2 A where 1 A holds) dropped the
#: ball, clipped at 0.5 it is caught, as without the start at rest.
REST_CURRENT_BAND = 0.5


def _check_fields(name: str, value: Any, cls: type, defaults: Any = None) -> Any:
    """``value`` as a ``cls`` (:class:`LQRWeights` or :class:`ObserverNoise`) whose fields are
    all finite numbers > 0 (each is a scale or a standard deviation the design divides by or
    squares into a Riccati equation, where a 0 or a NaN fails far from its cause). ``None``
    gives the defaults (``defaults``, a ``cls``, or else ``cls()``); a dict sets some of the
    fields (the rest from the defaults). The result is hashable: the design cache keys on it."""
    fields = tuple(f.name for f in dataclasses.fields(cls))
    defaults = cls() if defaults is None else defaults
    if value is None:
        value = defaults
    elif isinstance(value, dict):
        unknown = [k for k in value if k not in fields]
        if unknown:
            raise ValueError(f"{name} has unknown field(s) {unknown}; valid: {list(fields)}")
        value = dataclasses.replace(defaults, **value)
    elif not isinstance(value, cls):
        raise TypeError(f"{name} must be a {cls.__name__}, a dict of its fields ({', '.join(fields)}) or None, got {value!r}")
    return cls(**{f: check_number(f"{name}.{f}", getattr(value, f), 0.0, lo_open=True) for f in fields})


def _check_params(params: Any) -> physics.PlantParams:
    """``params`` if it is one plant's :class:`~maglev_gym.physics.PlantParams` (the design
    linearises about one operating point, so a batch of plants is refused)."""
    if not isinstance(params, physics.PlantParams):
        raise TypeError(f"params must be a maglev_gym.physics.PlantParams (e.g. env.params), got {params!r}")
    if np.ndim(params.z_max) != 0:
        raise ValueError(f"params must be one plant's (scalar) parameters, got a batch of shape {np.shape(params.z_max)}")
    return params


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: ``expm([[A, B], [0, 0]] dt)`` (``A`` ``n x n``,
    ``B`` ``n x m``, the period ``dt`` > 0 s), as ``control.c2d(sys, dt, "zoh")``."""
    # checked here: a wrong shape failed inside numpy's broadcast, and a negative or bool dt
    # returned a discretisation of no period
    A, B = check_real_array("A", A), check_real_array("B", B)  # noqa: N806
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"A must be a square non-empty 2-D array, got shape {A.shape}")
    if B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise ValueError(f"B must be a 2-D array with A's {A.shape[0]} rows, got shape {B.shape}")
    dt = check_number("dt", dt, 0.0, lo_open=True)
    n, m = A.shape[0], B.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A
    big[:n, n:] = B
    e = scipy.linalg.expm(big * dt)
    return e[:n, :n], e[:n, n:]


def _riccati(F: np.ndarray, G: np.ndarray, Q: np.ndarray, R: np.ndarray, A: np.ndarray, dt: float,
             delay: int = 0) -> np.ndarray:
    """``scipy.linalg.solve_discrete_are``, or a ``ValueError`` naming the control period
    (and the ``delay`` in periods, when there is one) when the discrete problem is too
    ill-conditioned to solve (the unstable pole grows by ``exp(lambda dt)`` in a period: a
    period, or a dead time, far longer than the plant's time scale)."""
    try:
        return scipy.linalg.solve_discrete_are(F, G, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        raise ValueError(
            f"no LQR design for the control period dt = {dt:g} s{_with_delay(delay)}: {_pole_growth(A, dt, delay)}, beyond "
            f"what the Riccati solver resolves; allowed: a shorter period{' or fewer delay_steps' if delay else ''}"
        ) from None


def _with_delay(delay: int) -> str:
    return f" with delay_steps = {delay}" if delay else ""


def _pole_growth(A: np.ndarray, dt: float, delay: int = 0) -> str:
    """What the design's refusals say of a long period: how much the plant's unstable pole
    (``A``'s largest real part) grows in one period ``dt``, and over the dead time of ``delay``
    periods when there is one (the regulator's refusal at a short period can be the delay's)."""
    rate = float(np.max(np.linalg.eigvals(A).real))
    text = f"the plant's unstable pole ({rate:.4g} 1/s) grows by exp(lambda dt) = {math.exp(min(rate * dt, 700.0)):.3g} in one period"
    if delay:
        text += f" and by {math.exp(min(rate * dt * delay, 700.0)):.3g} over the {delay} periods of delay"
    return text


def design(
    params: physics.PlantParams,
    gap: float,
    dt: float,
    *,
    weights: LQRWeights | None = None,
    noise: ObserverNoise | None = None,
    delay_steps: int = 0,
) -> LQRDesign:
    """LQR gains and Kalman observer about the equilibrium at ``gap`` [m] (in ``(0, z_max]``)
    for the control period ``dt`` [s] (> 0) of one plant's ``params``; ``weights`` and
    ``noise`` as in :class:`LQRController`, ``delay_steps`` an integer in ``[0,
    MAX_DELAY_STEPS]`` (:data:`MAX_DELAY_STEPS`).

    Raises:
        ValueError: naming ``dt``, when the regulator or the observer it gives is not stable
            (a period far longer than the plant's time scale).
    """
    params = _check_params(params)
    gap = check_number("gap", gap, 0.0, float(params.z_max), lo_open=True)
    dt = check_number("dt", dt, 0.0, lo_open=True)  # a zero period has no discrete-time design
    w = _check_fields("weights", weights, LQRWeights)
    nz = _check_fields("noise", noise, ObserverNoise)
    d = check_int("delay_steps", delay_steps, 0, MAX_DELAY_STEPS)
    eq = physics.equilibrium(params, gap=gap)
    A, B, _, _ = physics.linearize(params, eq, input="duty")
    Ad, Bd = zoh(A, B, dt)
    nx, m = A.shape[0], B.shape[1]  # plant states (z, v, currents...) and duty inputs
    currents = np.atleast_1d(np.asarray(eq.current, dtype=float))

    # Regulator on s = (dz, dv, di..., xi, w_{k-d}, ..., w_{k-1}).
    n = nx + 1 + d * m
    F = np.zeros((n, n))
    G = np.zeros((n, m))
    F[:nx, :nx] = Ad
    F[nx, 0] = dt
    F[nx, nx] = 1.0
    if d == 0:
        G[:nx] = Bd
    else:
        F[:nx, nx + 1 : nx + 1 + m] = Bd  # the oldest pending commands are applied now
        for j in range(nx + 1, n - m):
            F[j, j + m] = 1.0  # shift the queue
        G[n - m :, :] = np.eye(m)  # the new commands enter at the back
    i_scales = [max(w.current_fraction * abs(float(c)), 1e-3) for c in currents]
    q = [1 / w.gap**2, 1 / w.velocity**2] + [1 / s**2 for s in i_scales] + [1 / w.integral**2] + [0.0] * (d * m)
    Q = np.diag(q)
    R = np.eye(m) / w.duty**2
    # Scale the state so that the Riccati solver sees O(1) numbers.
    S = np.diag(1.0 / np.sqrt(np.maximum(q, 1.0)))
    Si = np.linalg.inv(S)
    Fs, Gs, Qs = Si @ F @ S, Si @ G, S @ Q @ S
    P = _riccati(Fs, Gs, Qs, R, A, dt, d)
    Ks = np.linalg.solve(R + Gs.T @ P @ Gs, Gs.T @ P @ Fs)
    K = Ks @ Si
    poles = np.linalg.eigvals(F - G @ K)

    # Observer on (z, v, i..., bias): the bias is a constant acceleration entering dv/dt (the
    # module docstring's disturbance state; ``d`` here is the delay).
    no = nx + 1
    Ac = np.zeros((no, no))
    Ac[:nx, :nx] = A
    Ac[1, nx] = 1.0
    Bc = np.vstack([B, np.zeros((1, m))])
    Ao, Bo = zoh(Ac, Bc, dt)
    Co = np.zeros((nx - 1, no))  # measures the gap and every current
    Co[0, 0] = 1.0
    for j in range(nx - 2):
        Co[1 + j, 2 + j] = 1.0
    Qn = np.diag(
        [(0.5 * nz.accel * dt**2) ** 2, (nz.accel * dt) ** 2] + [nz.current_process**2] * (nx - 2) + [nz.bias_rate**2 * dt]
    )
    Rn = np.diag([nz.gap**2] + [nz.current**2] * (nx - 2))
    So = np.diag([1e-3, 1e-2] + [1.0] * (nx - 2) + [1.0])  # scaling for the solver
    Soi = np.linalg.inv(So)
    Aos = Soi @ Ao @ So
    Cos = Co @ So
    Qns = Soi @ Qn @ Soi.T
    Pp = _riccati(Aos.T, Cos.T, Qns, Rn, A, dt)
    Ms = Pp @ Cos.T @ np.linalg.inv(Cos @ Pp @ Cos.T + Rn)
    M = So @ Ms
    # The Riccati solver can return without error and still give a regulator or an observer
    # that diverges (mls at 0.4-0.5 s periods: the observer's error grows 49-9340 fold a
    # period): such a design is refused, not shipped.
    observer_poles = np.linalg.eigvals((np.eye(no) - M @ Co) @ Ao)
    # (the observer does not model the delay: its refusal is the period's alone)
    for what, radius, delay in (("regulator", np.max(np.abs(poles)), d), ("observer", np.max(np.abs(observer_poles)), 0)):
        if not (radius < 1.0):  # (a NaN too)
            raise ValueError(
                f"no stable LQR design for the control period dt = {dt:g} s{_with_delay(delay)} at the gap {gap:g} m: the "
                f"{what}'s largest pole has |z| = {radius:.4g} (a stable loop needs < 1); {_pole_growth(A, dt, delay)}; "
                f"allowed: a shorter period{' or fewer delay_steps' if delay else ''}"
            )
    return LQRDesign(
        gap=float(gap),
        x_eq=np.asarray(eq.x, dtype=float),
        w_eq=float(eq.duty) if np.ndim(eq.duty) == 0 else np.asarray(eq.duty, dtype=float),
        Ad=Ad,
        Bd=Bd,
        K=K,
        Ao=Ao,
        Bo=Bo,
        M=M,
        closed_loop_poles=poles,
        rest_bias=-A[1, 2:].copy(),
        rest_duty=-np.linalg.solve(B[2:, :], A[2:, 2:]),
    )


_DESIGN_CACHE: dict[tuple, LQRDesign] = {}


def _cached_design(params: physics.PlantParams, gap: float, dt: float, **kw: Any) -> LQRDesign:
    """:func:`design`, memoised on the (scalar) parameter values and the design arguments."""
    key = (
        params.name,
        type(params.magnetics).__name__,
        tuple(sorted((k, float(v)) for k, v in params.as_dict().items())),
        float(gap),
        float(dt),
        kw.get("weights"),
        kw.get("noise"),
        int(kw.get("delay_steps", 0)),
    )
    d = _DESIGN_CACHE.get(key)
    if d is None:
        if len(_DESIGN_CACHE) > 4096:
            _DESIGN_CACHE.clear()
        d = _DESIGN_CACHE[key] = design(params, gap, dt, **kw)
    return d


def reachable_gaps(params: physics.PlantParams, num: int = 81, max_duty: float = 0.95) -> np.ndarray:
    """A grid of gaps over ``[0.1, 0.95] z_max`` whose equilibrium needs at most ``max_duty``
    (``num`` >= 2 points before that selection: one point is no schedule)."""
    params = _check_params(params)
    num = check_int("num", num, 2)
    max_duty = check_number("max_duty", max_duty, 0.0, 1.0, lo_open=True)
    zmax = float(params.z_max)
    grid = np.linspace(0.1 * zmax, 0.95 * zmax, num)
    ok = [z for z in grid if _holding_duty(params, float(z)) <= max_duty]
    if not ok:
        raise ValueError(f"no reachable equilibrium gap for preset {params.name!r}")
    return np.asarray(ok)


def _holding_duty(params: physics.PlantParams, gap: float) -> float:
    """The (largest winding's) duty of the equilibrium at ``gap``, ``inf`` where there is none
    (beyond the drive's reach, or where the law does not attract)."""
    try:
        return float(np.max(physics.equilibrium(params, gap=gap).duty))
    except ValueError:
        return math.inf


def reachable_top(params: physics.PlantParams, low: float) -> float:
    """The largest gap in ``[low, z_max]`` whose equilibrium needs at most duty 1 (the
    holding duty grows with the gap), ``low`` a reachable one: ``z_max`` when it is
    reachable, else a bisection."""

    def reachable(z: float) -> bool:
        return _holding_duty(params, z) <= 1.0

    lo, hi = float(low), float(params.z_max)
    if reachable(hi):
        return hi
    if not reachable(lo):
        raise ValueError(f"no reachable equilibrium gap in [{lo!r}, {hi!r}] m for preset {params.name!r}")
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if reachable(mid) else (lo, mid)
    return lo


def _noise_from_env(env: Any) -> ObserverNoise:
    """Observer noise from the env's resolved sensors: the gap's = the voltage noise over the
    curve's slope at the nominal gap, the voltage noise floored at the ADC's quantum and at
    1 mV (an ideal sensor's zero would have the filter trust the inverted gap without bound);
    the current's = the current sensor's noise (0 for an ideal one, floored below)."""
    slope = abs(float(env.sensor.slope(float(env.params.z_nominal))))
    gap_std = max(float(env.sensor.noise_v), float(env.sensor.quantum or 0.0), 1e-3) / slope
    return dataclasses.replace(ObserverNoise(), gap=max(gap_std, 1e-6), current=max(float(env.current_sensor.noise_a), 1e-4))


def _check_wrappers(env: Any) -> None:
    """Refuse ``env`` when one of its Gymnasium wrappers changes what the controller reads or
    sends: it decodes the env's own observation (``decode_obs``) and commands the env's own
    duty, so a normalised, stacked or time-augmented observation decodes to a wrong gap, and a
    rescaled action drives a wrong duty, and the ball falls without any error. ``ClipAction``
    (the identity on the duty range the controller sends) and wrappers that keep both spaces and
    transform neither (``TimeLimit``, ``RecordEpisodeStatistics``, ``NormalizeReward``, ...) pass."""
    import gymnasium as gym
    from gymnasium.wrappers import ClipAction
    from gymnasium.wrappers.vector import ClipAction as VectorClipAction

    layer = env
    while isinstance(layer, (gym.Wrapper, gym.vector.VectorWrapper)):
        inner = layer.env
        changed = []
        if (isinstance(layer, (gym.ObservationWrapper, gym.vector.VectorObservationWrapper))
                or layer.observation_space != inner.observation_space):
            changed.append("observation")
        if not isinstance(layer, (ClipAction, VectorClipAction)) and (
                isinstance(layer, (gym.ActionWrapper, gym.vector.VectorActionWrapper))
                or layer.action_space != inner.action_space):
            changed.append("action")
        if changed:
            _refuse_wrapper(type(layer).__name__, changed, env)
        layer = inner


def _check_remote_wrappers(venv: Any, base: Any) -> None:
    """:func:`_check_wrappers` for an SB3 ``VecEnv`` whose first env lives in another process
    (``SubprocVecEnv``), through the VecEnv API: that env's outermost spaces against those of
    its unwrapped env ``base``, and whether a Gymnasium ``ObservationWrapper`` is in its chain."""
    import gymnasium as gym

    changed = []
    if (venv.get_attr("observation_space", [0])[0] != base.observation_space
            or venv.env_is_wrapped(gym.ObservationWrapper, [0])[0]):
        changed.append("observation")
    if venv.get_attr("action_space", [0])[0] != base.action_space:
        changed.append("action")
    if changed:
        _refuse_wrapper("a wrapper", changed, venv)


def _refuse_wrapper(wrapper: str, changed: list[str], env: Any) -> None:
    raise ValueError(f"env must not be wrapped in {wrapper}, which changes the env's "
                     f"{' and '.join(changed)}: the LQR controller decodes the env's own observation and "
                     f"commands its own duty; design it on the env below (env.unwrapped) and wrap the "
                     f"controller's inputs and outputs instead, got {env!r}")


def observation_changer(venv: Any) -> Any:
    """The first SB3 ``VecEnvWrapper`` of ``venv``'s chain that changes the env's observation
    (``VecFrameStack``; ``VecNormalize`` normalising observations), or ``None``: the controller
    decodes the env's own readings, and a normalised one decodes to a wrong gap without any
    error. (SB3 imported only for an SB3 chain.)"""
    from stable_baselines3.common.vec_env import VecEnvWrapper, VecFrameStack, VecNormalize

    v = venv
    while isinstance(v, VecEnvWrapper):
        if isinstance(v, VecFrameStack) or isinstance(v, VecNormalize) and v.norm_obs:
            return v
        v = v.venv
    return None


def _is_sb3_vec_env(env: Any) -> bool:
    # (duck-typed, so that agents.lqr imports no SB3 for the Gymnasium envs)
    return all(hasattr(env, a) for a in ("get_attr", "step_async", "step_wait", "env_method"))


class LQRController:
    """The vectorised LQR policy (see the module docstring for the design and weights).

    Args:
        params: nominal scalar plant parameters (``env.params``).
        dt: control period [s] (``env.dt``).
        sensor: nominal sensor with ``invert(V) -> gap``; ``None`` when the observation holds
            the gap itself (``obs_mode="state"``).
        decode_obs: the env's ``decode_obs``.
        scheduled: ``False`` for ``lqr``, ``True`` for ``lqr-scheduled`` (a bool).
        weights, noise: design weights and observer noise: an :class:`LQRWeights` /
            :class:`ObserverNoise`, a dict of some of its fields (the rest default) or
            ``None`` (the defaults); every field a finite number > 0.
        delay_steps: actuation delay of the drive in control periods (an integer in ``[0,
            MAX_DELAY_STEPS]``, :data:`MAX_DELAY_STEPS`).
        w_min: the drive's lowest duty, in ``[-1, 0]`` (0; -1 for a bipolar drive).
        grid: number of gaps on the scheduling grid (an integer >= 2; checked, but unused,
            when not scheduled).
        ref_bandwidth: natural frequency [rad/s] of the critically damped second-order
            reference prefilter, a finite number > 0 (``None``: track the raw reference). A
            reference step is followed smoothly from the measured gap at the start of an
            episode; the filtered gap and its rate are the set-points of the regulator.

    Raises:
        TypeError, ValueError: an argument of the wrong type or out of range, before any
            design is made.
    """

    def __init__(
        self,
        params: physics.PlantParams,
        dt: float,
        sensor: Any,
        decode_obs: Any,
        *,
        scheduled: bool = False,
        weights: LQRWeights | None = None,
        noise: ObserverNoise | None = None,
        delay_steps: int = 0,
        w_min: float = 0.0,
        grid: int = 81,
        ref_bandwidth: float | None = 20.0,
    ) -> None:
        # Everything is checked before the first design: a bad value would otherwise surface
        # as an IndexError, a LinAlgError or NaN duties far from its cause.
        self.params = _check_params(params)
        self.dt = check_number("dt", dt, 0.0, lo_open=True)
        if not callable(decode_obs):
            raise TypeError(f"decode_obs must be callable (the env's decode_obs), got {decode_obs!r}")
        if sensor is not None and not callable(getattr(sensor, "invert", None)):
            raise TypeError(f"sensor must have an invert(V) method (the env's nominal sensor) or be None, got {sensor!r}")
        self.sensor = sensor
        self.decode_obs = decode_obs
        self.scheduled = check_bool("scheduled", scheduled)
        #: the controller's name in the harness and the leaderboard
        self.name = "lqr-scheduled" if self.scheduled else "lqr"
        self.weights = _check_fields("weights", weights, LQRWeights)
        self.noise = _check_fields("noise", noise, ObserverNoise)
        self.delay = check_int("delay_steps", delay_steps, 0, MAX_DELAY_STEPS)
        self.w_min = check_number("w_min", w_min, -1.0, 0.0)
        grid = check_int("grid", grid, 2)
        if ref_bandwidth is not None:
            ref_bandwidth = check_number("ref_bandwidth", ref_bandwidth, 0.0, lo_open=True)
        #: duty inputs (driven windings) and plant states ``(z, v, currents...)``
        self.inputs = 1 if params.second_winding is None else 2
        self._nx = 2 + self.inputs
        self._design_kw = dict(weights=self.weights, noise=self.noise, delay_steps=self.delay)
        if self.scheduled:
            self.grid = reachable_gaps(params, grid)
        else:
            self.grid = np.array([float(params.z_nominal)])
        # Designs are made lazily, for the grid points the references actually visit.
        g, nu, nx = len(self.grid), self.inputs, self._nx
        self._have = np.zeros(g, dtype=bool)
        self._K = np.zeros((g, nu, nx + 1 + self.delay * nu))
        self._Ao = np.zeros((g, nx + 1, nx + 1))
        self._Bo = np.zeros((g, nx + 1, nu))
        self._M = np.zeros((g, nx + 1, nx - 1))
        self._rest_bias = np.zeros((g, nx - 2))
        self._rest_duty = np.zeros((g, nu, nx - 2))
        self.designs: dict[int, LQRDesign] = {}
        self._ensure(np.arange(1) if not self.scheduled else np.array([], dtype=int))
        self.ref_bandwidth = ref_bandwidth
        if ref_bandwidth:
            wn = float(ref_bandwidth)
            self._Af, self._Bf = zoh(
                np.array([[0.0, 1.0], [-(wn**2), -2.0 * wn]]), np.array([[0.0], [wn**2]]), self.dt
            )
        self._n = None  # number of members, set on the first call
        self._last_operating_point: tuple | None = None  # (set-point, its operating point)
        self._top_gap: float | None = None

    def __deepcopy__(self, memo: dict[int, Any]) -> LQRController:
        # The env's decode_obs is a bound method: copying it would copy the whole env, its
        # episode pool and buffers (about 1.2 ms). The copy decodes as the original does, so it shares
        # decode_obs and the nominal sensor, and copies everything else (the observer's state,
        # the designs).
        memo[id(self.decode_obs)] = self.decode_obs
        memo[id(self.sensor)] = self.sensor
        new = object.__new__(type(self))
        memo[id(self)] = new
        new.__dict__.update(copy.deepcopy(self.__dict__, memo))
        return new

    #: the per-member state a call reads and changes in place (:meth:`lookahead` copies it)
    _MEMBER_STATE = ("_xhat", "_xi", "_queue", "_fresh", "_u_prev", "_rf")

    def lookahead(self, members: Any = None) -> LQRController:
        """A copy for one more call that must leave this controller as it is (the residual
        wrapper's features at a ``terminal_observation``): its own per-member state (observer,
        integral, queue, prefilter) of the ``members`` given (indices or a mask; all when ``None``:
        the copy's batch is theirs, in that order), everything else shared. A deep copy would copy
        every design too: about 1 ms for ``lqr-scheduled`` once it has visited 70 gaps, and 0.1
        ms for ``lqr`` (the plant's parameters), at each step an episode ends. Designs the copy
        makes are the ones this controller would make for the same gap (the cache is shared)."""
        if self._n is None:
            raise RuntimeError("lookahead() before the controller's first call")
        rows = slice(None) if members is None else np.asarray(members).reshape(-1)
        if members is not None and rows.dtype == bool:  # a mask of members (not indices 0 and 1)
            rows = np.flatnonzero(rows)
        if members is not None and (rows.dtype.kind not in "iu" or rows.size == 0):
            # a batch of none would fail at the copy's call; a float index is no member
            raise ValueError(f"lookahead members must be member indices or a mask of at least one of the "
                             f"{self._n} members, got {members!r}")
        new = copy.copy(self)
        for name in self._MEMBER_STATE:
            setattr(new, name, getattr(self, name)[rows].copy())
        new._n = len(new._xhat)
        new._last_operating_point = None  # (this batch's; the copy's call finds its own)
        return new

    @property
    def low_gap(self) -> float:
        """The lowest gap [m] of the operating point: the grid's first when scheduled; else 1 um,
        or on ``textbook`` twice the force clamp's gap (at and inside it no gap is an isolated
        equilibrium: :data:`maglev_gym.physics.TEXTBOOK_MIN_GAP`)."""
        if self.scheduled:
            return float(self.grid[0])
        return 2.0 * physics.TEXTBOOK_MIN_GAP if isinstance(self.params.magnetics, physics.TextbookMagnetics) else 1e-6

    @property
    def top_gap(self) -> float:
        """The largest gap [m] of the operating point: ``z_max``, or the last gap whose
        equilibrium the drive reaches (duty <= 1) on the nominal plant (bisection, to
        ``z_max / 2^50``; found once)."""
        if self._top_gap is None:
            self._top_gap = reachable_top(self.params, float(self.grid[-1]))  # the grid's gaps are reachable
        return self._top_gap

    def _ensure(self, idx: np.ndarray) -> None:
        """Design the grid points in ``idx`` that are not designed yet."""
        for k in np.unique(idx[~self._have[idx]]) if idx.size else ():
            d = _cached_design(self.params, float(self.grid[k]), self.dt, **self._design_kw)
            self._K[k], self._Ao[k], self._Bo[k], self._M[k] = d.K, d.Ao, d.Bo, d.M
            self._rest_bias[k], self._rest_duty[k] = d.rest_bias, d.rest_duty
            self._have[k] = True
            self.designs[int(k)] = d

    def design_at(self, gap: float) -> LQRDesign:
        """The design used for a reference ``gap`` (nearest grid point when scheduled)."""
        k = int(np.abs(self.grid - gap).argmin()) if self.scheduled else 0
        self._ensure(np.array([k]))
        return self.designs[k]

    @property
    def prefilter(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The reference prefilter's discrete ``(Af (2, 2), Bf (2, 1))`` on (set-point, its
        rate), or None without one (``ref_bandwidth=None``)."""
        return (self._Af, self._Bf) if self.ref_bandwidth else None

    @classmethod
    def from_env(cls, env: Any, *, scheduled: bool = False, **kwargs: Any) -> LQRController:
        """Build from an env (single or batched, or an SB3 ``VecEnv`` of either: its first env's)
        through its public API only.

        ``kwargs`` as :class:`LQRController`'s, with the env's defaults: ``delay_steps`` and
        ``w_min`` the resolved drive's, ``noise`` from the env's sensors (the gap's noise over
        the nominal curve's slope, the current sensor's); a dict of ``noise`` fields sets those
        over the env's (``noise={"accel": 3.0}`` keeps the env's measurement noise); an explicit
        ``noise=None`` is :class:`ObserverNoise`'s defaults, not the env's.

        Raises:
            TypeError: ``env`` is not a MagLev env (it lacks ``params``, ``dt``, ``sensor`` or
                ``decode_obs``; an env id such as ``"MagLev-v0"`` is not an env, nor is a
                Gymnasium sync or async vector env of MagLev envs).
            ValueError: a Gymnasium wrapper of ``env`` changes its observation or action
                (``NormalizeObservation``, ``FrameStackObservation``, ``RescaleAction``, ...;
                ``ClipAction`` and wrappers that keep both, such as ``TimeLimit``, pass).
        """
        if _is_sb3_vec_env(env):  # its first env's design (every member's is the nominal plant's)
            changer = observation_changer(env)
            if changer is not None:
                raise ValueError(f"env must not be wrapped in {type(changer).__name__}, which changes the env's "
                                 "observation: the LQR controller decodes the env's own; design it on the VecEnv "
                                 f"below, got {env!r}")
            # its first env with its Gymnasium wrappers, for the check below (an unwrapped one
            # would pass a RescaleAction inside): a DummyVecEnv's member, the repo adapter's
            # Gymnasium vector env; a SubprocVecEnv's lives in another process (its unwrapped
            # env comes back, a copy, and its wrappers are checked through the VecEnv API)
            inner = env.unwrapped  # SB3's innermost VecEnv
            if getattr(inner, "envs", None):
                env = inner.envs[0]
            elif hasattr(getattr(inner, "venv", None), "single_observation_space"):
                env = inner.venv
            else:
                remote, env = env, env.get_attr("unwrapped", [0])[0]
                if hasattr(env, "decode_obs"):  # (not a MagLev env: the TypeError below)
                    _check_remote_wrappers(remote, env)
        base = getattr(env, "unwrapped", env)
        missing = [a for a in ("params", "dt", "sensor", "current_sensor", "drive", "decode_obs") if not hasattr(base, a)]
        if missing:
            # Gymnasium's SyncVectorEnv and AsyncVectorEnv hold single envs, and have none of these
            hint = ("; a Gymnasium sync or async vector env of MagLev envs is not one: make the native batched env "
                    "(gymnasium.make_vec's default vectorization_mode)") if hasattr(base, "single_action_space") else ""
            raise TypeError(f"env must be a MagLev env, single or batched (with params, dt, sensor, current_sensor, drive "
                            f"and decode_obs; "
                            f"this lacks {', '.join(missing)}){hint}, got {env!r}")
        _check_wrappers(env)
        check_bool("scheduled", scheduled)  # (checked here too: it is this method's own argument)
        if "delay_steps" not in kwargs:
            kwargs["delay_steps"] = base.drive.delay_steps  # the resolved drive's (an ideal drive has none)
        if "noise" not in kwargs:
            kwargs["noise"] = _noise_from_env(base)
        elif isinstance(kwargs["noise"], dict):  # some fields: the rest the env's, not the package's
            kwargs["noise"] = _check_fields("noise", kwargs["noise"], ObserverNoise, _noise_from_env(base))
        if "w_min" not in kwargs:
            kwargs["w_min"] = base.drive.w_min
        return cls(base.params, base.dt, base.sensor, base.decode_obs, scheduled=scheduled, **kwargs)

    # ----------------------------------------------------------------- state
    def _allocate(self, n: int) -> None:
        self._n = n
        self._xhat = np.zeros((n, self._nx + 1))  # absolute (z, v, currents) + acceleration bias
        self._xi = np.zeros(n)
        self._queue = np.zeros((n, self.delay * self.inputs))  # pending duties (absolute), oldest first
        self._fresh = np.ones(n, dtype=bool)  # the next observation starts an episode
        self._u_prev = np.zeros((n, self.inputs))  # duties applied during the last period (absolute)
        self._rf = np.zeros((n, 2))  # filtered reference and its rate

    def reset(self, mask: Any = None) -> None:
        """Re-initialise the members in ``mask`` (all when ``None``) on their next observation,
        which must be their new episode's first: with a SAME_STEP autoreset pass the step's
        ``terminated | truncated``; with NEXT_STEP (``autoreset_mode="NextStep"``) the previous
        step's (the step after an episode's end ignores the action and returns the new first
        observation). A mask one step early starts the observer from the old episode's last
        reading and loses the ball."""
        if self._n is None:
            return
        if mask is None:
            self._fresh[:] = True
        else:
            m = np.asarray(mask, dtype=bool)
            if m.size != self._n:  # (numpy's reshape error named neither the mask nor the batch)
                raise ValueError(f"mask must hold one bool per member ({self._n} here), got shape {np.shape(mask)}")
            self._fresh |= m.reshape(self._n)

    # ---------------------------------------------------------- operating point
    def _operating_point(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = np.clip(r, self.low_gap, self.top_gap)
        # the filtered set-point settles on the reference and then stays there: most periods
        # reuse the last operating point
        last = self._last_operating_point
        if last is not None and np.array_equal(last[0], r):
            return last[1]
        if self.inputs == 1:  # the holding current and duty alone (a fifth of equilibrium()'s cost, the same bits)
            i_eq, w_eq = (np.asarray(a, dtype=float).reshape(r.shape) for a in physics.holding_point(self.params, r))
            x_eq = np.stack([r, np.zeros_like(r), i_eq], axis=1)  # (N, nx)
            w_eq = w_eq[:, None]
        else:
            eq = physics.equilibrium(self.params, gap=r)
            x_eq = np.asarray(eq.x).T.reshape(-1, self._nx)  # (N, nx)
            w_eq = np.broadcast_to(np.asarray(eq.duty, dtype=float).reshape(self.inputs, -1).T, r.shape + (self.inputs,))
        if self.scheduled:
            idx = np.abs(self.grid[None, :] - r[:, None]).argmin(axis=1)
        else:
            idx = np.zeros(r.shape, dtype=int)
        self._last_operating_point = (r.copy(), (x_eq, w_eq, idx))
        return x_eq, w_eq, idx

    # ------------------------------------------------------------------ step
    def __call__(self, obs: Any) -> np.ndarray:
        obs = np.asarray(obs, dtype=float)
        # (a 3-D batch or an empty one failed deep inside, as a reshape or an equilibrium error)
        if obs.ndim not in (1, 2) or obs.ndim == 2 and obs.shape[0] == 0:
            raise ValueError(f"observation must have shape (obs_dim,) or (N, obs_dim) with N >= 1, got shape {obs.shape}")
        if not np.isfinite(obs).all():
            raise ValueError(f"observation must be finite (no NaN or inf), got {obs!r}")
        info = self.decode_obs(obs)  # (before the batch axis is added: its shape error names the caller's shape)
        single = obs.ndim == 1
        n = 1 if single else obs.shape[0]
        if self._n != n:
            self._allocate(n)
        r = np.asarray(info["reference"], dtype=float).reshape(n)
        nu, nx = self.inputs, self._nx
        cur = np.asarray(info["current"], dtype=float).reshape(n, 1)
        if nu == 2:
            cur = np.concatenate([cur, np.asarray(info["current2"], dtype=float).reshape(n, 1)], axis=1)
        if "sensor_voltage" in info:  # decode_obs inverted the nominal curve
            z_meas = np.asarray(info["gap_measured"], dtype=float).reshape(n)
        else:
            z_meas = np.asarray(info["gap"], dtype=float).reshape(n)
        fresh = self._fresh
        # Reference prefilter (set-points rf, rdf).
        if self.ref_bandwidth:
            if fresh.any():
                self._rf[fresh, 0] = z_meas[fresh]
                self._rf[fresh, 1] = 0.0
            self._rf = self._rf @ self._Af.T + r[:, None] * self._Bf[:, 0]
            rf, rdf = self._rf[:, 0], self._rf[:, 1]
        else:
            rf, rdf = r, np.zeros(n)
        x_eq, w_eq, idx = self._operating_point(rf)
        # the regulator's set-point moves at the prefilter's rate; the observer predicts about
        # the equilibrium itself (a point moving at rdf is none: its prediction would lose dt rdf
        # of gap a step, which the correction would put into the velocity estimate)
        x_set = x_eq.copy()
        x_set[:, 1] = rdf
        if self.scheduled:
            self._ensure(idx)
        K, Ao, Bo, M = self._K[idx], self._Ao[idx], self._Bo[idx], self._M[idx]

        # Observer: predict from the previous estimate, then correct with (z, i...).
        if fresh.any():
            k = int(fresh.sum())
            self._xhat[fresh] = np.concatenate([z_meas[fresh, None], np.zeros((k, 1)), cur[fresh], np.zeros((k, 1))], axis=1)
            self._start_at_rest(fresh, x_eq, w_eq, K, idx)  # the bias, the queue and the integrator
        old = ~fresh
        if old.any():
            # prediction (deviation coordinates of the current operating point)
            xe = np.concatenate([x_eq, np.zeros((n, 1))], axis=1)
            dx = self._xhat - xe
            du = self._u_prev - w_eq
            pred = xe + np.einsum("nij,nj->ni", Ao, dx) + (Bo[:, :, 0] * du if nu == 1 else np.einsum("nij,nj->ni", Bo, du))
            innov = np.concatenate([(z_meas - pred[:, 0])[:, None], cur - pred[:, 2:nx]], axis=1)
            post = pred + np.einsum("nij,nj->ni", M, innov)
            self._xhat[old] = post[old]
        self._fresh[:] = False

        # Regulator.
        dx = self._xhat[:, :nx] - x_set
        s = np.concatenate([dx, self._xi[:, None]] + ([self._queue - np.tile(w_eq, self.delay)] if self.delay else []), axis=1)
        if nu == 1:
            u_unc = (w_eq[:, 0] - np.einsum("nj,nj->n", K[:, 0], s))[:, None]
        else:
            u_unc = w_eq - np.einsum("nmj,nj->nm", K, s)
        u = np.clip(u_unc, self.w_min, 1.0)
        # for features(): references, no copies (the baseline's own step pays nothing for them);
        # they hold this call's values until the next call, which replaces them
        self._last = (dx, x_eq, self._xhat, self._xi, u, w_eq, rf, r)
        # Anti-windup: conditional integration (frozen while a clipped command would be
        # pushed further into its limit).
        e = self._xhat[:, 0] - rf
        du_int = -K[:, :, nx] * self.dt * e[:, None]
        freeze = (((u_unc > 1.0) & (du_int > 0)) | ((u_unc < self.w_min) & (du_int < 0))).any(axis=1)
        self._xi = np.where(freeze, self._xi, self._xi + self.dt * e)
        # Applied duty this period (delayed when the drive delays): the float32 command the env
        # gets, as set_applied() is told it (a residual chain's zero correction then plays this
        # controller exactly, also where a PWM level's rounding hinges on the last bits)
        out = u.astype(np.float32)
        applied = out.astype(np.float64)
        if self.delay:
            self._u_prev = self._queue[:, :nu].copy()
            self._queue = np.concatenate([self._queue[:, nu:], applied], axis=1)
        else:
            self._u_prev = applied
        return out[0] if single else out

    def _start_at_rest(self, fresh: np.ndarray, x_eq: np.ndarray, w_eq: np.ndarray, K: np.ndarray, idx: np.ndarray) -> None:
        """The bias, the pending duties and the integrator of the ``fresh`` members (their
        observer just set to the first reading, ``(z_meas, 0, currents)``) at the steady state
        the ball at rest implies: an episode starts at rest, holding its own equilibrium
        current, so the current's excess ``di`` over the nominal holding current is the
        plant's (a heavier ball, a weaker magnet), not a transient. The bias is the one that
        explains it (:attr:`LQRDesign.rest_bias`), the duties in flight the ones that hold it
        (:attr:`LQRDesign.rest_duty`), and the integrator the value whose command, at the
        operating point with that current, is that holding duty (least squares over two
        windings' commands). Read as a state error, the excess commanded duty 0 at the first
        step: the ball sank, and the plants needing 17-34 % more current were lost on ``rig``.
        Only an excess within :data:`REST_CURRENT_BAND` is the plant's (a start given as a
        ``state`` need not be at rest)."""
        nx, rows = self._nx, idx[fresh]
        di = self._xhat[fresh, 2:nx] - x_eq[fresh, 2:]
        band = REST_CURRENT_BAND * np.abs(x_eq[fresh, 2:])
        di = np.clip(di, -band, band)
        self._xhat[fresh, nx] = np.einsum("nj,nj->n", self._rest_bias[rows], di)
        dw = np.einsum("nij,nj->ni", self._rest_duty[rows], di)  # holding duty's excess over w_eq
        self._queue[fresh] = np.tile(w_eq[fresh] + dw, self.delay)  # (no column without a delay)
        # the regulator at the operating point (no gap or velocity error), integrator 0:
        # w_eq - K_i di - K_q dw; the integrator makes up what that lacks of w_eq + dw
        s = np.concatenate([np.zeros((len(di), 2)), di, np.zeros((len(di), 1)), np.tile(dw, self.delay)], axis=1)
        k = K[fresh]
        short = -np.einsum("nij,nj->ni", k, s) - dw  # u(xi = 0) - w_hold
        k_xi = k[:, :, nx]
        self._xi[fresh] = np.einsum("ni,ni->n", k_xi, short) / np.einsum("ni,ni->n", k_xi, k_xi)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """Stable-Baselines3's ``BasePolicy.predict``: ``(actions, None)`` for an ``(N, obs_dim)``
        batch (``(N, inputs)`` actions) or one ``(obs_dim,)`` observation (``(inputs,)``), float32
        duties in the action space's ``[w_min, 1]``, so that
        ``stable_baselines3.common.evaluation.evaluate_policy(controller, vec_env)`` runs it.

        ``episode_start`` (``(N,)`` bools, or ``None``) marks the members whose observation is
        their new episode's first (SB3's VecEnvs autoreset on the step an episode ends, and
        ``evaluate_policy`` passes that step's dones): their observer restarts, as
        :meth:`reset` does. The observer's state lives in the controller, so ``state`` is
        ignored and ``None`` returned (SB3's convention for a policy without a recurrent
        state); the law is deterministic, whatever ``deterministic`` says.
        """
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            # (SB3's own predict refuses this too: a Gymnasium reset's (obs, info))
            raise ValueError("observation must be an array, got a tuple (obs, info): pass reset()'s obs alone")
        check_bool("deterministic", deterministic)
        obs = np.asarray(observation, dtype=float)
        if episode_start is not None and obs.ndim in (1, 2):  # (another shape: the call names it)
            n = 1 if obs.ndim == 1 else obs.shape[0]
            starts = np.asarray(episode_start)
            if starts.dtype != bool or starts.size != n:
                raise ValueError(f"episode_start must hold one bool per observation ({n} here), got {episode_start!r}")
            if self._n == n:  # (a new batch size restarts every member anyway)
                self.reset(starts.reshape(n))
        return self(obs), None

    #: names of :meth:`features`' columns (one winding; a two-coil controller's: :attr:`feature_names`)
    FEATURES = ("gap_error", "velocity", "current", "bias", "integral", "duty", "setpoint_lag", "reference")
    #: a two-coil controller's columns: winding 2's current and duty after winding 1's
    FEATURES_TWO_COIL = ("gap_error", "velocity", "current", "current2", "bias", "integral", "duty", "duty2", "setpoint_lag",
                         "reference")

    @classmethod
    def feature_names_for(cls, inputs: int) -> tuple[str, ...]:
        """The names of :meth:`features`' columns of a controller of ``inputs`` driven windings:
        :data:`FEATURES`, or :data:`FEATURES_TWO_COIL` for two."""
        return cls.FEATURES if inputs == 1 else cls.FEATURES_TWO_COIL

    @property
    def feature_names(self) -> tuple[str, ...]:
        """The names of this controller's :meth:`features` columns (:meth:`feature_names_for`)."""
        return self.feature_names_for(self.inputs)

    def features(self) -> np.ndarray:
        """What the controller knew at its last call, ``(N, 8)`` (:attr:`feature_names`; two
        windings ``(N, 10)``), clipped to +-10: the estimated gap error from the (prefiltered)
        set-point, the velocity error, each current's deviation from its equilibrium current,
        the observer's acceleration bias, the error integral and each command's deviation from
        its equilibrium duty, each over its Bryson weight (:class:`LQRWeights`; the bias over
        1 m/s^2); the prefilter's lag behind the reference over the gap weight, and the
        reference as ``2 r / z_max - 1``. A residual agent can observe them
        (``agents.residual``, ``observe``) instead of re-estimating them from the noisy
        readings."""
        if self._n is None:
            raise RuntimeError("features() before the controller's first call")
        dx, x_eq, xhat, xi, u, w_eq, rf, r = self._last
        w = self.weights
        windings = range(self.inputs)
        currents = [dx[:, 2 + k] / (w.current_fraction * np.abs(x_eq[:, 2 + k]) + 1e-9) for k in windings]
        duties = [(u[:, k] - w_eq[:, k]) / w.duty for k in windings]
        cols = [dx[:, 0] / w.gap, dx[:, 1] / w.velocity, *currents, xhat[:, self._nx] / 1.0, xi / w.integral, *duties,
                (rf - r) / w.gap, 2.0 * r / float(self.params.z_max) - 1.0]
        return np.clip(np.stack(cols, axis=1), -10.0, 10.0)

    def set_applied(self, duty: Any) -> None:
        """Tell the observer the duty actually applied after the last call, when something
        changed the command (a residual policy, :mod:`agents.residual`): it predicts the next
        state with this duty, not with its own. ``duty``: ``(N,)`` or ``(N, inputs)`` in ``[w_min, 1]``.
        The integrator's anti-windup still judges the controller's own command."""
        if self._n is None:
            raise RuntimeError("set_applied() before the controller's first call")
        w = np.asarray(duty, dtype=float)
        if w.size != self._n * self.inputs:
            raise ValueError(f"duty must have {self._n * self.inputs} values ({self.inputs} per member), got shape {np.shape(duty)}")
        w = w.reshape(self._n, self.inputs)
        if not np.all((w >= self.w_min) & (w <= 1.0)):  # a NaN too: it would poison every later estimate
            raise ValueError(f"duty must lie in the drive's [{self.w_min:g}, 1] (the duty applied), got {duty!r}")
        if self.delay:  # the newest commands in flight are the ones just issued
            self._queue[:, -self.inputs :] = w
        else:
            self._u_prev = w


def make_lqr(env: Any, *, scheduled: bool = False, **kwargs: Any) -> LQRController:
    """``lqr`` (``scheduled=False``) or ``lqr-scheduled`` for ``env`` (single or batched)."""
    return LQRController.from_env(env, scheduled=scheduled, **kwargs)

