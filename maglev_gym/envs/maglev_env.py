"""MagLev-v0: one steel ball under an electromagnet, driven by PWM, seen through an optical sensor."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from .._jit import compiled_for
from ..checks import check_action_array
from .core import HUMAN_FPS, MagLevCore, check_seed
from .records import OUTPUT_ROWS
from .step import step_one

__all__ = ["MagLevEnv"]


def _fields_view_dtype(member: np.dtype, episode_fields: tuple[str, ...], plant_fields: tuple[str, ...]) -> np.dtype:
    """A dtype of ``member``'s size holding only the named fields of its ``episode`` record and
    of that record's ``plant`` (in that order, at their offsets): a view of the member records
    with it reads just those fields."""
    episode_dtype, episode_at = member.fields["episode"][:2]
    plant_dtype, plant_at = episode_dtype.fields["plant"][:2]
    names, formats, offsets = [], [], []
    for prefix, dtype, base, fields in (("", episode_dtype, episode_at, episode_fields),
                                        ("plant.", plant_dtype, episode_at + plant_at, plant_fields)):
        for field in fields:
            field_dtype, at = dtype.fields[field][:2]
            names.append(prefix + field)
            formats.append(field_dtype)
            offsets.append(base + at)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": member.itemsize})


def check_action(action: Any, inputs: int) -> np.ndarray:
    """The duty commands of a single env's action of shape ``(inputs,)`` (one per driven
    winding) as floats, or a ``TypeError``/``ValueError`` naming it."""
    shape = (inputs,)
    arr = check_action_array("action", action, str(shape))
    if arr.shape != shape:
        what = "the PWM duty cycle" if inputs == 1 else "the two windings' PWM duties"
        raise ValueError(f"action must have shape {shape} ({what}), got shape {arr.shape}: {action!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action must be finite (no NaN or inf), got {action!r}")
    return arr


class MagLevEnv(MagLevCore, gym.Env):
    """A steel ball levitated under an electromagnet: hold it at a reference gap.

    ## Description

    The plant is :mod:`maglev_gym.physics` (seed 000's Euler-Lagrange model, or seed 001's
    textbook model for ``preset="textbook"``): gap ``z`` (positive down from the magnet face),
    velocity ``v``, coil current ``i``; coil voltage ``u = E w`` from the PWM duty ``w``. The
    open loop is unstable (one real pole, +39.4 1/s at 8 mm on ``mls``, 38-40 1/s over its 5-12 mm references, 36-41 over the travel).

    ## Action Space

    ``Box(0, 1, (1,), float32)``: the PWM duty cycle (a bipolar drive, ``drive={"bipolar":
    True}``: ``Box(-1, 1, (1,))``). Out-of-range values are clipped to the box (as Pendulum
    clips its torque); NaN, inf or another shape raise ``ValueError``. The drive rounds the
    duty to ``2^pwm_bits`` levels (10 bit by default) and can delay it by one control period
    (``drive={"delay_steps": 1}``); its voltage is held over the period: ``u = E w`` (seed 000),
    ``E w + u_offset`` through a calibrated rig's knee (``u_knee``, preset files).

    ## Observation Space

    ``obs_mode="sensor"`` (default), ``Box(-1, 1, (8,), float32)``, what the rig's controller
    sees: ``[V/v_range, V_prev/v_range, i_meas/i_range, 2 r/z_max - 1, V_nom(r)/v_range,
    2 w_prev - 1, I, e_V]``: the optical sensor's output ``V`` (S-shaped, saturating, noisy,
    quantised, clipped to the ADC range), the previous reading (a one-step history: the sensor
    gives position only; the difference of two readings is the velocity information any
    controller of this second-order unstable plant needs, and with it the observation is
    Markov up to noise and the randomised parameters), the measured current (noise, clipped to
    the sense range), the reference gap, the reference's nominal sensor voltage, the previous
    duty command (a bipolar drive's ``w_prev`` itself, in ``[-1, 1]`` already), and ``I``,
    the clipped integral of the sensor-space error
    ``(V - V_nom(r)) dt / (integral_time v_range)`` (what an integrator has: it removes the
    steady-state error that sensor gain/offset and plant randomisation cause), and ``e_V``, the
    sensor-space tracking error ``(V_nom(r) - V) s / (A 1 mm k)`` with ``k = z_max / 20 mm``,
    clipped to ``[-1, 1]``: about ``(z - r) / (1 mm k)`` (exact at the curve's centre, where
    ``|dV/dz| = A / s``). ``e_V`` is
    components 4 and 0 again, at a resolution a network can use: an error of 0.1 mm moves ``V
    / v_range`` by 0.014 but ``e_V`` by 0.1. Every component
    is clipped (or saturates physically) to ``[-1, 1]``, so the bounds are true bounds.
    ``obs_mode="state"``: ``Box(-1, 1, (4,))`` ``[2 z/z_max - 1, v/v_scale, i/i_range,
    2 r/z_max - 1]`` with ``v_scale = 5 sqrt(2 g z_max)`` (clipped), for ablations.
    :meth:`decode_obs` gives the physical values back.

    ## Rewards

    ``r = 1 - 0.5 min((e / 2 mm)^2, 1) - 0.4 (1 - exp(-(e / 0.5 mm)^2)) - 0.1 |w_k - w_(k-1)|``
    with ``e = z - r_ref`` after the step (scales times ``z_max / 20 mm`` for other presets;
    the duty change per the drive's range, halved for a bipolar drive's ``[-1, 1]``, of the
    commanded duties as the drive rounds them, the observation's ``prev_duty``: under
    ``drive={"delay_steps": 1}`` the step info's applied ``duty`` is the previous period's
    command, so ``w_k`` is the next step's ``info["duty"]``; weights and scales in ``reward``). Dense, in ``[0, 1]`` per step; the second term resolves
    sub-millimetre errors. As ``r >= 0`` and termination ends the episode, falling is never
    better than holding. ``r_ref`` is the period's reference, the step info's ``reference``;
    after the last period of a ``"steps"`` segment the observation already holds the next
    segment's, which the next period is rewarded against.

    ## Starting State

    The reference is drawn uniformly from the operating range (5-12 mm on ``mls``, times
    ``z_max / 20 mm`` on other presets; capped per episode at the gap duty 0.9 holds on the
    sampled plant); the ball starts at rest at the reference ``+- 1 mm`` (times ``z_max / 20
    mm``; kept 5 % of the travel off its ends), carrying the equilibrium current of its start
    gap, with the previous duty set to the duty that holds it (``randomize=False``: the fixed
    profile's reference, unless ``reference`` gives one, is the preset's nominal gap
    ``z_nominal``, and the ball starts at rest on the reference). ``reset(options={"reference": r, "state": (z, v, i)})``
    fixes either (a reference in ``(0, z_max)``, for every segment of a ``"steps"`` profile;
    a gap in ``[0, z_max]``, a velocity within
    ``+-5 sqrt(2 g z_max)`` and a current within the current sense range and 1.5 times the
    drive's full-duty current ``u(1) / R``), and
    ``options={"start_gap": z}`` a start at rest at ``z`` in ``(0, z_max)`` with the current that
    holds the ball there (not with ``state``); the batched env takes one value for every member
    or one per member (``state``: a row ``(z, v, i)`` per member).

    ## Episode End

    Terminated when the ball touches the magnet (``z <= 0``) or reaches the end of travel
    ``z >= z_max`` (beyond the sensor's useful range). Truncated after ``episode_seconds``
    (3 s = 1500 steps by default, or ``max_episode_steps``): the env truncates itself, so
    ``MagLev-v0`` is registered without a ``TimeLimit`` wrapper. ``gymnasium.make(...,
    max_episode_steps=n)`` keeps ``n`` for a ``TimeLimit`` it adds (the env never sees it), which
    can end episodes earlier but not lengthen them: through ``gymnasium.make`` (and
    ``gymnasium.make_vec``'s ``"sync"`` and ``"async"`` modes, which call it) set
    ``episode_seconds``; the native ``gymnasium.make_vec`` and the env classes take
    ``max_episode_steps``.

    ## Control period and integration

    ``control_period = 2 ms`` (500 Hz, the rig's rate). Each period is ``substeps`` classical
    RK4 steps with the duty held; by default (``substeps=None``) the env takes the fewest that
    keep ``|lambda h| <= 0.2`` for the fastest eigenvalue at rest over the travel of every plant
    the randomisation can draw (the corners of its ranges)
    (:func:`maglev_gym.physics.substeps_for`; with ``thermal``, the winding at the top of the
    25 C band, where ``physics.rk4_step`` checks them, of the hottest temperature an episode
    can reach from its hottest start: the steady state of the heat the drive's full duty drives,
    or the start plus that heat (and, below the ambient temperature, the air's) over the
    episode's length, whichever is less; at most 300 C): RK4's local error is then ``~|lambda h|^5 / 120
    < 3e-6`` per step, far inside its stability region, for any control period; and ``<= 2``
    (stable) for a full-duty transient's (:func:`maglev_gym.physics.dynamics.transient_rate`),
    which sets them only for a drive far stronger than the hold needs. At 2 ms every
    nominal preset needs one (the fastest mode is textbook's electrical pole ``R/L = 100
    1/s``). An explicit ``substeps`` too small for some plant the randomisation can draw is
    refused when the env is made, and so is a plant or a period that would need more than
    :data:`~maglev_gym.physics.MAX_SUBSTEPS` (an effect's time constant of nanoseconds); one that
    needs more than :data:`~maglev_gym.physics.MANY_SUBSTEPS` (1000) is made with a warning. The
    stops are part of the equations (a ball held at the
    face moves in no RK4 stage, so it induces no back-EMF).

    The step is one compiled function for one member (:mod:`maglev_gym.envs.step`), the same
    one :class:`~maglev_gym.envs.MagLevVectorEnv` loops over its members.

    ## Arguments

    ``preset`` (``"mls"``, ``"textbook"``, ``"khalil"``, ``"hafner"``, or a preset file's path,
    ``*.yaml``: :func:`maglev_gym.physics.preset`), ``control_period`` [s],
    ``substeps`` (``None``: chosen per plant), ``episode_seconds``, ``max_episode_steps``, ``randomize`` (bool) and
    ``randomization`` (:class:`~maglev_gym.randomization.RandomizationConfig` or dict: ``mass``,
    ``resistance``, ``inductance``, ``supply``, ``sensor_gain``, ``effects`` relative ranges,
    ``sensor_offset`` [V], ``noise_scale``, ``initial_offset`` [m], ``winding_warmup`` [K]),
    ``sensor`` (:class:`~.config.SensorConfig` or dict: ``ideal``, ``noise_v``,
    ``current_noise``, ``adc_bits``, ``v_range``, ``current_range``), ``drive``
    (``ideal``, ``pwm_bits``, ``delay_steps``, ``bipolar``: duties in [-1, 1]), ``reference`` (a gap [m] or
    :class:`~.config.ReferenceConfig`: ``profile`` ``"fixed"``/``"steps"``, ``value``,
    ``range``, ``step_seconds``), ``obs_mode``, ``reward`` (dict: ``error_weight``,
    ``error_scale``, ``fine_weight``, ``fine_scale``, ``chatter_weight``; see Rewards),
    ``disturbances`` (:class:`~.disturbances.Disturbance` list), ``integral_time`` [s],
    ``integral_band`` [m] (``None``: the integral ``I`` always integrates; a gap error: it holds
    while ``|V - V_nom(r)|`` reaches that error's voltage at the curve's centre, integral
    separation, so large reference steps do not wind it up), ``effects`` (seed 000's neglected
    physics, off by default: ``"all"``, names from ``thermal``, ``eddy``, ``saturation``,
    ``drag``, ``power_stage``, ``sensor_lag``, ``ambient_light``, or ``{name: {parameter:
    value}}``; docs/effects.md), ``render_mode``. Unknown names
    raise ``TypeError`` listing the valid ones; a value of the wrong type (the string
    ``"false"`` for a bool, ``True`` for an integer) raises ``TypeError`` and one out of its
    range ``ValueError``, each naming the field, the value and what is allowed. The ranges
    bound what a rig can be and what one step can cost: ``control_period`` in [1 us, 1 s],
    ``episode_seconds`` up to a day, at most 10 000 reference segments an episode,
    ``v_range`` and the sensor's noise, offsets and flicker up to 1000 V, ``current_range`` up
    to 1000 A (each above its reading at rest on every reference the episodes can draw), winding temperatures -100 to 300 C (the start temperature with its warm-up); an
    action holds real numbers (a string or a bool is a ``TypeError``). The settings are fixed
    once the env is made: assigning one (``max_steps``, ``config``, a keyword's name) raises
    ``AttributeError`` (:data:`~maglev_gym.envs.core.FIXED_AT_MAKE`); a curriculum makes a new
    env per stage (docs/training.md).

    ## Version History

    * v0: the first version (maglev-gym 0.1.0).
    """

    # render_fps: the default control period's step rate; each instance's is its own (1 / dt)
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 500}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        self._setup(kwargs, 1)
        self.observation_space = self.single_observation_space
        self.action_space = self.single_action_space
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self._renderer: Any = None
        self._frame_skip = max(1, round(1.0 / (self.dt * HUMAN_FPS)))
        self._action = np.zeros(self._inputs)
        self._out = np.zeros((len(self._output_rows), 1))  # the step's outputs (one column)
        self._literal_info = self._output_rows == OUTPUT_ROWS  # the step's info as a literal (:meth:`step`)
        episode_fields, plant_fields = self._info_fields()
        self._info_dtype = _fields_view_dtype(self._members.dtype, episode_fields, plant_fields)
        # one dict of both records' fields serves as both (no field is in both records)
        self._info_names = episode_fields + plant_fields
        assert len(set(self._info_names)) == len(self._info_names), self._info_names
        self._bind_views()
        self._obs_shape = self.observation_space.shape

    def _bind_views(self) -> None:
        """Views read back as Python values: the step's outputs (flat) and the fields of the
        member's episode that the reset info reads (one record of those fields alone)."""
        self._out_values = self._out.reshape(-1)
        self._info_values = self._members.view(self._info_dtype)

    def _run_step_one(self, obs: np.ndarray) -> tuple[bool, bool]:
        """:func:`~.step.step_one` of the member with ``self._action``: its observation into
        ``obs``, its outputs into ``self._out``; returns ``(terminated, truncated)``."""
        args = (self._members, self._refs, self._action, self._task, self._disturbances, obs, self._out, self._extended)
        if self._step_code is None:
            self._step_code = compiled_for(step_one, *args)
        return self._step_code(*args)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode: ``(obs, info)``.

        ``seed``: an int >= 0 reseeds the env's generator (``None``: it goes on). ``options``:
        ``reference`` [m], ``state`` ``(z, v, i)`` [m, m/s, A] (two coils: ``(z, v, i1, i2)``) or
        ``start_gap`` [m] (Starting State in the class docstring). ``info``: the sampled
        ``params`` (``PlantParams.as_dict``'s keys), ``sensor`` (gain, offset, noise levels),
        ``reference`` [m], ``state`` and, with effects, their drawn ``effects``.
        """
        seed = check_seed(seed)
        super().reset(seed=seed)
        obs = self._start_all(self.np_random, seed is not None or not self._started, options)
        # the fields the info reads as Python values (one conversion), by field name
        fields = dict(zip(self._info_names, self._info_values[0].item(), strict=True))
        info = self._info_from(fields, fields, self._refs[0, 0].item(), float)
        if self.render_mode == "human":
            self.render()
        return obs[0], info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One control period with the duty ``action`` (Action Space: shape ``(1,)``, two coils ``(2,)``):
        ``(obs, reward, terminated, truncated, info)``, ``info`` the true ``gap`` [m],
        ``velocity`` [m/s], ``current`` [A], the period's ``reference`` [m], the applied
        ``duty``, the drive's ``voltage`` [V] and the coil's ``power`` [W] (two coils:
        ``current2``, ``duty2``, ``voltage2``; ``thermal``: the winding's ``temperature`` [C])."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        k = self._inputs
        usual = type(action) is np.ndarray and action.shape == (k,) and action.dtype.kind == "f"  # a float array
        if usual and k == 1 and math.isfinite(a := action.item()):
            self._action[0] = a
        elif usual and k > 1 and np.isfinite(action).all():
            self._action[:] = action
        else:
            self._action[:] = check_action(action, k)
        obs = np.empty(self._obs_shape, np.float32)
        terminated, truncated = self._run_step_one(obs)
        values = self._out_values.tolist()
        if self.render_mode == "human" and self._members[0]["t"] % self._frame_skip == 0:
            self.render()
        if self._literal_info:  # the info as a literal, the single env's usual case (quicker than a dict of a zip)
            reward, gap, velocity, current, reference, duty, voltage, power = values
            return obs, reward, terminated, truncated, {"gap": gap, "velocity": velocity, "current": current,
                                                        "reference": reference, "duty": duty, "voltage": voltage,
                                                        "power": power}
        return obs, values[0], terminated, truncated, dict(zip(self._info_keys, values[1:], strict=True))

    def render(self) -> np.ndarray | None:
        """The frame in ``render_mode`` (``rgb_array``: the image, ``(500, 400, 3)`` uint8;
        ``human``: drawn in a window); a warning and ``None`` without a render mode."""
        return self._frame(0) if self._can_render() else None

    def close(self) -> None:
        self._close_renderer()
