"""MagLev-v0: one steel ball under an electromagnet, driven by PWM, seen through an optical sensor."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from .. import physics
from ..physics.dynamics import kernel
from ..randomization import fast_params
from ..sensors import SCALAR
from .core import MagLevCore, NoiseTable, integrate, reward, terminated

__all__ = ["MagLevEnv"]

#: the observation dtype as a dtype object (np.array converts a type object on every call)
_F32 = np.dtype(np.float32)


def check_action_scalar(action: Any) -> float:
    """The duty command of a single-env action of shape ``(1,)``, or ``ValueError`` naming it."""
    if type(action) is np.ndarray and action.shape == (1,):
        a = action.item()
        if type(a) is not float:  # other dtypes: as float(action[0]) converts them
            a = float(action[0])
    else:
        try:
            arr = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be a number array of shape (1,), got {action!r}") from None
        if arr.shape != (1,):
            raise ValueError(f"action must have shape (1,) (the PWM duty cycle), got shape {arr.shape}: {action!r}")
        a = float(arr[0])
    if not math.isfinite(a):
        raise ValueError(f"action must be finite (no NaN or inf), got {action!r}")
    return a


class MagLevEnv(MagLevCore, gym.Env):
    """A steel ball levitated under an electromagnet: hold it at a reference gap.

    ## Description

    The plant is :mod:`maglev_gym.physics` (seed 000's Euler-Lagrange model, or seed 001's
    textbook model for ``preset="textbook"``): gap ``z`` (positive down from the magnet face),
    velocity ``v``, coil current ``i``; coil voltage ``u = E w`` from the PWM duty ``w``. The
    open loop is unstable (one real pole near +41 1/s on ``mls``).

    ## Action Space

    ``Box(0, 1, (1,), float32)``: the PWM duty cycle. Out-of-range values are clipped to
    ``[0, 1]`` (as Pendulum clips its torque); NaN, inf or another shape raise ``ValueError``.
    The drive rounds the duty to ``2^pwm_bits`` levels (10 bit by default) and can delay it
    by one control period (``drive={"delay_steps": 1}``); ``u = E w`` is held over the period.

    ## Observation Space

    ``obs_mode="sensor"`` (default), ``Box(-1, 1, (8,), float32)``, what the rig's controller
    sees: ``[V/v_range, V_prev/v_range, i_meas/i_range, 2 r/z_max - 1, V_nom(r)/v_range,
    2 w_prev - 1, I, e_V]``: the optical sensor's output ``V`` (S-shaped, saturating, noisy,
    quantised, clipped to the ADC range), the previous reading (a one-step history: the sensor
    gives position only; the difference of two readings is the velocity information any
    controller of this second-order unstable plant needs, and with it the observation is
    Markov up to noise and the randomised parameters), the measured current (noise, clipped to
    the sense range), the reference gap, the reference's nominal sensor voltage, the previous
    duty command, and ``I``, the clipped integral of the sensor-space error
    ``(V - V_nom(r)) dt / (integral_time v_range)`` (what an integrator has: it removes the
    steady-state error that sensor gain/offset and plant randomisation cause), and ``e_V``, the
    sensor-space tracking error ``(V_nom(r) - V) s / (A 1 mm)``, clipped to ``[-1, 1]``: about
    ``(z - r) / 1 mm`` (exact at the curve's centre, where ``|dV/dz| = A / s``). ``e_V`` is
    components 4 and 0 again, at a resolution a network can use: an error of 0.1 mm moves ``V
    / v_range`` by 0.014 but ``e_V`` by 0.1; without it PPO's gap error stayed at 0.2-0.3 mm
    (RMS, randomised plants), with it 0.11-0.13 mm (the ``lqr`` baseline's level). Every component
    is clipped (or saturates physically) to ``[-1, 1]``, so the bounds are true bounds.
    ``obs_mode="state"``: ``Box(-1, 1, (4,))`` ``[2 z/z_max - 1, v/v_scale, i/i_range,
    2 r/z_max - 1]`` with ``v_scale = 5 sqrt(2 g z_max)`` (clipped), for ablations.
    :meth:`decode_obs` gives the physical values back.

    ## Rewards

    ``r = 1 - 0.5 min((e / 2 mm)^2, 1) - 0.4 (1 - exp(-(e / 0.5 mm)^2)) - 0.1 |w_k - w_(k-1)|``
    with ``e = z - r_ref`` after the step (scales times ``z_max / 20 mm`` for other presets;
    weights and scales in ``reward``). Dense, in ``[0, 1]`` per step; the second term resolves
    sub-millimetre errors. As ``r >= 0`` and termination ends the episode, falling is never
    better than holding.

    ## Starting State

    The reference is drawn uniformly from the operating range (5-12 mm on ``mls``, capped per
    episode at the gap duty 0.9 holds on the sampled plant); the ball starts at rest at the
    reference ``+- 1 mm``, carrying the equilibrium current of its start gap, with the previous
    duty set to the duty that holds it. ``reset(options={"reference": r, "state": (z, v, i)})``
    fixes either.

    ## Episode End

    Terminated when the ball touches the magnet (``z <= 0``) or reaches the end of travel
    ``z >= z_max`` (beyond the sensor's useful range). Truncated after ``episode_seconds``
    (3 s = 1500 steps by default, or ``max_episode_steps``): the env truncates itself, so
    ``MagLev-v0`` is registered without a ``TimeLimit`` wrapper
    (``gymnasium.make(..., max_episode_steps=n)`` still adds one).

    ## Control period and integration

    ``control_period = 2 ms`` (500 Hz, the rig's rate) with ``substeps = 1`` RK4 step. The
    fastest plant eigenvalue over all presets, at their operating gaps, is ``|lambda| <= 100
    1/s`` (textbook's electrical pole, ``R/L``; ``mls`` ~45, ``hafner`` ~35, ``khalil`` ~42), so
    ``|lambda h| <= 0.2``: RK4's local error ``~|lambda h|^5 / 120 < 3e-6`` per step and far
    inside its stability region. The unstable pole (<= 41 1/s) is sampled 12 times per time
    constant. Change ``substeps`` for stiffer custom plants.

    ## Arguments

    ``preset`` (``"mls"``, ``"textbook"``, ``"khalil"``, ``"hafner"``), ``control_period`` [s],
    ``substeps``, ``episode_seconds``, ``max_episode_steps``, ``randomize`` (bool) and
    ``randomization`` (:class:`~maglev_gym.randomization.RandomizationConfig` or dict),
    ``sensor`` (:class:`~.config.SensorConfig` or dict: ``ideal``, ``noise_v``,
    ``current_noise``, ``adc_bits``, ``v_range``, ``current_range``), ``drive``
    (``ideal``, ``pwm_bits``, ``delay_steps``), ``reference`` (a gap [m] or
    :class:`~.config.ReferenceConfig`: ``profile`` ``"fixed"``/``"steps"``, ``value``,
    ``range``, ``step_seconds``), ``obs_mode``, ``reward`` (weights and scales),
    ``disturbances`` (:class:`~.disturbances.Disturbance` list), ``integral_time`` [s],
    ``integral_band`` [m] (``None``: the integral ``I`` always integrates; a gap error: it holds
    while ``|V - V_nom(r)|`` exceeds that error's voltage at the curve's centre, integral
    separation, so large reference steps do not wind it up), ``render_mode``. Unknown names
    raise ``TypeError`` listing the valid ones.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        self._setup(kwargs)
        self.observation_space = self.single_observation_space
        self.action_space = self.single_action_space
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self._human = render_mode == "human"
        self._renderer: Any = None
        self._frame_skip = max(1, int(round(1.0 / (self.dt * self.metadata["render_fps"]))))
        self._noise = NoiseTable(1)
        self._tab: list[float] | None = None  # the noise table as floats (float indexing is fast)
        self._p: physics.PlantParams | None = None
        self._pool = self._pool_for(1)
        self._delay = self.drive.delay_steps == 1
        self._has_dist = bool(self._force_dist or self._mass_dist)
        self._segmented = self._segments > 1
        self._bind()  # the shared models' inner-loop functions

    _model_ops = SCALAR

    def _bind(self) -> None:
        super()._bind()
        self._advance = None
        if self._p is not None:
            self._set_plant(self._p)

    def _set_plant(self, p: physics.PlantParams) -> None:
        """The plant the episode integrates (its mass disturbance included), and RK4 with its
        kernel."""
        self._p = p
        self._advance = kernel(p, math, self._h2).advance

    # -- reset ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        rng = self.np_random
        fresh = seed is not None or self._tab is None
        if fresh:
            self._pool.clear()
        if options:
            T = self._pool.take(rng, 1).copy()
            self._apply_options(T, options)
            e = T[:, 0].tolist()
        else:
            e = self._pool.take_one(rng)
        if fresh:
            self._noise.refill(rng)
            self._tab = self._noise.table.tolist()
        obs = self._start(e)
        params = self._params_template.copy()
        params.update(self._vals)
        info = {
            "params": params,
            "sensor": {"gain": self._gain, "offset": self._offset, "noise_v": self._sig_v, "noise_i": self._sig_i},
            "reference": self._r,
            "state": (self._z, self._v, self._i),
        }
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _start(self, e: list[float]) -> np.ndarray:
        """Set the episode from one episode-table column; return the first observation."""
        self._vals = dict(zip(self._plant_names, e, strict=False))
        self._p0 = fast_params(self.params, self._vals)
        self._set_plant(self._p0)
        self._mass_on = 1.0
        self._E = e[2]
        g = self._row_gain
        self._gain, self._offset, self._sig_v = e[g : g + 3]
        c = self._row_member
        self._ks, self._sig_i, self._k0, self._k1 = e[c : c + 4]  # k0, k1, ks: OpticalSensor.chain
        r = self._row_ref
        self._refs = e[r : r + self._segments]
        self._vrefs = e[self._row_vref : self._row_vref + self._segments]
        self._r = self._refs[0]
        self._vref = self._vrefs[0]
        z = self._row_z
        self._z, self._v, self._i, w0 = e[z : z + 4]
        self._wprev = self._wpend = self._wapp = w0
        self._t = 0
        self._integ = 0.0
        self._V = e[self._row_meas_v]
        first = e[self._row_obs : self._row_derived]
        if self._sensor_obs:  # observation components that the next step reuses
            self._obs_V, self._obs_ref, self._obs_vref = first[0], first[3], first[4]
        return np.array(first, _F32)

    # -- step -------------------------------------------------------------------------------
    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        p = self._p
        if p is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if type(action) is np.ndarray and action.shape == (1,) and type(a := action.item()) is float and a - a == 0.0:
            w = self._command(a)  # the usual action: a finite float array of shape (1,)
        else:
            w = self._command(check_action_scalar(action))
        if self._delay:
            wa = self._wpend
            self._wpend = w
        else:
            wa = w
        t = self._t
        force = None
        if self._has_dist:
            if self._force_dist:
                force = float(self._force(t))
            if self._mass_dist:
                f = self._mass_factor(t)
                if f != self._mass_on:
                    self._mass_on = f
                    self._set_plant(self._p0.replace(m=self._p0.m * f))
        u = self._E * wa
        z, v, i = self._advance(self._z, self._v, self._i, u, self.substeps, force)
        self._z, self._v, self._i = z, v, i
        o = self._noise.offset(self._np_random)
        tab = self._tab
        r_used = self._r
        rew = reward(z - r_used, w - self._wprev, self._reward_c, SCALAR)
        t += 1
        self._t = t
        if self._segmented and t % self._seg_steps == 0 and t // self._seg_steps < self._segments:
            self._r = self._refs[t // self._seg_steps]
            self._vref = self._vrefs[t // self._seg_steps]
            self._obs_ref, self._obs_vref = self._r * self._ref_k - 1.0, self._vref * self._inv_vr
        V = self._read_v(z, self._k0, self._k1, tab[o] * self._ks)  # noqa: N806
        im = self._measure_i(i, tab[o + 1] * self._sig_i)
        integ = self._integ = integrate(self._integ, V, self._vref, self._int_k, SCALAR, self._int_band)
        self._wprev = w
        self._wapp = wa
        if self._sensor_obs:  # the components of MagLevCore._obs_cols, the constant ones kept
            Vs = V * self._inv_vr  # noqa: N806
            e = (self._vref - V) * self._err_k
            obs = np.array((Vs, self._obs_V, im * self._inv_ir, self._obs_ref, self._obs_vref, 2.0 * w - 1.0, integ,
                            -1.0 if e < -1.0 else (1.0 if e > 1.0 else e)), _F32)
            self._obs_V = Vs
        else:
            obs = np.array(self._obs_cols(V, self._V, im, self._r, self._vref, w, integ, z, v, i, SCALAR),
                           dtype=np.float32)
        self._V = V
        info = {"gap": z, "velocity": v, "current": i, "reference": r_used, "duty": wa, "voltage": u}
        if self._human and t % self._frame_skip == 0:
            self.render()
        return obs, rew, terminated(z, self.z_max), t >= self.max_steps, info

    # -- rendering --------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; use render_mode='rgb_array' or 'human'")
            return None
        if self._p is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        from ..rendering import MagLevRenderer

        if self._renderer is None:
            self._renderer = MagLevRenderer(self.z_max, self.render_mode, self.metadata["render_fps"])
        return self._renderer.draw(
            gap=self._z, reference=self._r, current=self._i / self.current_sensor.i_range, duty=self._wapp
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
