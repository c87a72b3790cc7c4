"""What the single and the batched MagLev env share: configuration, records, spaces, the
episode pool, episode starts, reset info and observation decoding.

Both envs hold their members in the same named records (:mod:`.records`) and run the same
compiled functions on them (:mod:`.step`); the single env is a batch of one.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import physics
from .._jit import compiled_for, records
from ..checks import check_real_array
from ..drive import PWMDrive
from ..randomization import EpisodePool, sample_episodes, start_state
from ..sensors import (
    CURRENT_RANGE_FACTOR,
    MLS_CURVE,
    CurrentSensor,
    OpticalSensor,
    full_duty_current_range,
)
from .config import MagLevConfig, config_plant, make_config, make_two_coil_config, sensor_effects_of
from .records import (
    DISTURBANCE_CODES,
    EPISODE_DTYPE,
    MEMBER_DTYPE,
    OUTPUT_ROWS,
    TASK_DTYPE,
    THERMAL_OUTPUT_ROWS,
    TWO_COIL_OUTPUT_ROWS,
)
from .step import restart_members, start_members

__all__ = ["MagLevCore", "SENSOR_OBS", "STATE_OBS", "ERROR_OBS_RANGE", "EPISODE_BLOCK", "REFILL_BLOCK"]

#: Observation components in ``obs_mode="sensor"`` (index order).
SENSOR_OBS = (
    "sensor_voltage",
    "prev_sensor_voltage",
    "current",
    "reference",
    "reference_voltage",
    "prev_duty",
    "error_integral",
    "sensor_error",
)
#: Observation components in ``obs_mode="state"``.
STATE_OBS = ("gap", "velocity", "current", "reference")
#: The two-coil plant's observation components (winding 2's current and command added).
TWO_COIL_SENSOR_OBS = (
    "sensor_voltage",
    "prev_sensor_voltage",
    "current",
    "current2",
    "reference",
    "reference_voltage",
    "prev_duty",
    "prev_duty2",
    "error_integral",
    "sensor_error",
)
TWO_COIL_STATE_OBS = ("gap", "velocity", "current", "current2", "reference")

#: Gap error [m] (times ``z_max / 20 mm``) at which the ``sensor_error`` component saturates.
ERROR_OBS_RANGE = 1e-3

#: Episodes per sampler call (the :class:`~maglev_gym.randomization.EpisodePool` block) at a
#: reset, for the single env and batched envs of up to this many members (larger batches draw
#: ``num_envs``), and at most per later call (:data:`REFILL_BLOCK`, or ``num_envs``; each refill
#: twice the last up to it): the sampler's fixed cost per call then spreads over more episodes
#: (docs/experiments.md).
#: Both within :data:`BLOCK_REFERENCES`.
EPISODE_BLOCK = 256
REFILL_BLOCK = 4096
#: At most this many reference values per block (episodes x segments): a steps profile of
#: thousands of segments draws fewer episodes a block, so that a refill's memory and time stay
#: bounded (docs/experiments.md).
BLOCK_REFERENCES = 2**20

#: The human-mode window's frame rate [1/s], about: it draws every ``round(1 / (HUMAN_FPS dt))``-th
#: step (at least every step) and shows each frame for those steps' simulated time, so that
#: the window keeps real time at any control period; ``metadata["render_fps"]`` is the step rate,
#: ``1 / control_period``, at which ``rgb_array`` frames come (one a step), so that a recorded
#: video plays in real time.
HUMAN_FPS = 50

#: The reset options' names (what each may hold: :meth:`MagLevCore._check_options`).
RESET_OPTIONS = ("reference", "state", "start_gap")


#: The names an env's settings go by once it is made: its attributes that hold them and its keyword
#: arguments. The compiled step's task record and the episode pool's sampler took their values when
#: the env was made, so a new value assigned to one would change nothing; assigning one raises
#: (:meth:`MagLevCore.__setattr__`) instead. Settings that differ (a curriculum's stages) are a new env's.
FIXED_AT_MAKE = frozenset({
    "config", "params", "effects", "sensor_effects", "dt", "substeps", "z_max", "sensor", "current_sensor",
    "drive", "max_steps", "segment_steps", "segments", "start_current_range", "start_current_limit",
    "one_way_drive", "v_scale", "obs_names", "current2_range",
    *(f.name for f in dataclasses.fields(MagLevConfig)),
})


#: The second winding's fields of ``PlantParams.as_dict`` and of the plant record.
_WINDING_FIELDS = {"turns_ratio": "n2", "leakage1": "L_leak1", "leakage2": "L_leak2"}


def check_seed(seed: Any) -> int | None:
    """A reset's ``seed``: ``None`` or an integer >= 0 (one generator drives every member), not
    a bool; returned as a Python int (Gymnasium's reset takes no numpy integer)."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        hint = ("; a seed per member: gymnasium.make_vec(..., vectorization_mode='sync')"
                if isinstance(seed, (list, tuple, np.ndarray)) else "")
        raise TypeError(f"seed must be an int >= 0 or None (one generator drives all members), got {seed!r}{hint}")
    if seed < 0:
        raise ValueError(f"seed must be an int >= 0 or None, got {seed!r}")
    return int(seed)


class MagLevCore:
    """Configuration, models, spaces, scalings and member records common to both envs."""

    #: the plant has two driven windings (``MagLevTwoCoil-v0``)
    TWO_COIL = False
    #: a batch of members (``MagLevVectorEnv``): its values are ``(N,)`` arrays, else numbers
    BATCHED = False

    @property
    def np_random(self) -> np.random.Generator:
        """The generator that draws the episodes (Gymnasium's ``np_random``). Episodes are drawn
        ahead, a block at a time: one set here draws every later episode (what was drawn ahead
        from the previous one is dropped, and one block drawn at once from this one, where the
        env has started, for the autoreset to read)."""
        return super().np_random  # type: ignore[misc]

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        super(MagLevCore, type(self)).np_random.fset(self, value)  # type: ignore[misc]
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.clear()
            if self._started:
                pool.reserve(value, 1)

    def __setattr__(self, name: str, value: Any) -> None:
        """Refuse a new value for one of the env's settings (:data:`FIXED_AT_MAKE`) once it is made:
        the compiled step and the episode pool would go on with the old one, silently."""
        if name in FIXED_AT_MAKE and self.__dict__.get("_made", False):
            raise AttributeError(
                f"{type(self).__name__}.{name} is fixed when the env is made (its step and episode sampler "
                f"hold it), got {name} = {value!r}; allowed: make a new env with the keyword arguments wanted "
                "(e.g. randomization=dict(mass=0.05), episode_seconds=1.0, reference=dict(profile='steps')), "
                "one per curriculum stage")
        if name == "spec" and value is not None and isinstance(value.kwargs.get("preset"), os.PathLike):
            # Gymnasium's make keeps the keyword arguments as given, and a Path is no JSON
            # (spec.to_json): the preset file's name as a string makes the same env
            value = dataclasses.replace(value, kwargs={**value.kwargs, "preset": os.fsdecode(value.kwargs["preset"])})
        super().__setattr__(name, value)

    def set_wrapper_attr(self, name: str, value: Any, *, force: bool = True) -> bool:
        """Gymnasium's ``set_wrapper_attr``: set ``name`` here where ``force``, where the env has
        it, or where it names a setting (:data:`FIXED_AT_MAKE`, refused once made); else ``False``.
        A wrapper (and a sync or async vector env's ``set_attr``) asks the env with ``force=False``
        and otherwise sets the attribute on itself, where the env would never read it: so a
        keyword's name the env holds no attribute of (``randomization``, ``episode_seconds``) is
        the env's to refuse."""
        if force or name in FIXED_AT_MAKE or hasattr(self, name):
            setattr(self, name, value)
            return True
        return False

    def _setup(self, kwargs: dict[str, Any], num_envs: int) -> None:
        cfg: MagLevConfig = make_two_coil_config(**kwargs) if self.TWO_COIL else make_config(**kwargs)
        self.config = cfg
        #: the effects switched on (:class:`~maglev_gym.physics.effects.EffectSpec`)
        self.effects = cfg.effects
        self.params: physics.PlantParams = config_plant(cfg, self.TWO_COIL)
        #: the measurement effects' nominal values (used where they are on)
        self.sensor_effects = sensor_effects_of(cfg.effects)
        self._inputs = 2 if self.TWO_COIL else 1
        self._full_model = bool(cfg.effects.plant) or self.TWO_COIL
        p = self.params
        self.dt = cfg.control_period
        self.substeps = cfg.substeps  #: RK4 sub-steps per control period (resolved by make_config)
        self.z_max = float(p.z_max)
        s = cfg.sensor
        self.sensor = OpticalSensor(self.z_max, s.v_range, s.adc_bits, s.noise_v, s.ideal)
        self.current_sensor = CurrentSensor(s.current_range, s.current_noise, s.ideal)
        d = cfg.drive
        self.drive = PWMDrive(d.pwm_bits, d.delay_steps, d.ideal, d.bipolar)
        self.max_steps = cfg.episode_steps
        self.segment_steps = cfg.segment_steps
        self.segments = cfg.segments
        #: the largest |current| [A] a reset option state may start winding 1 with:
        #: CURRENT_RANGE_FACTOR times the nominal drive's full-duty current (the default sense range)
        self.start_current_range = full_duty_current_range(p, p.R)
        #: the drive's current limit (power_stage), the lowest one the episodes can draw (inf
        #: without one): a reset option state above it would start a winding past the limit,
        #: which then holds it there; it bounds both windings, each beside its own sense range
        self.start_current_limit = (float(p.effect_params.current_limit)
                                    * ((1.0 - cfg.randomization.effects) if cfg.randomize else 1.0)
                                    if "power_stage" in cfg.effects.plant else math.inf)
        self.start_current_range = min(self.start_current_range, self.start_current_limit)
        #: a one-way drive (the model's physics.model.one_way: a unipolar one, or power_stage's
        #: freewheeling diode on a unipolar bridge) carries no reversed current: a reset option
        #: state with one would begin past the diode, which the first sub-step's clamp then zeroes
        self.one_way_drive = bool(physics.model.one_way(p.records(None, self.effects.plant)[0]))
        # the state observation's velocity scale: five times the speed of a fall through the whole travel
        self.v_scale = 5.0 * math.sqrt(2.0 * float(p.g) * self.z_max)
        if self.TWO_COIL:
            self.obs_names = TWO_COIL_SENSOR_OBS if cfg.obs_mode == "sensor" else TWO_COIL_STATE_OBS
            #: winding 2's current sense range [A] (CURRENT_RANGE_FACTOR times its full-duty current)
            self.current2_range = full_duty_current_range(p, p.second_winding.R)
        else:
            self.obs_names = SENSOR_OBS if cfg.obs_mode == "sensor" else STATE_OBS
        self._output_rows = ((TWO_COIL_OUTPUT_ROWS if self.TWO_COIL else OUTPUT_ROWS)
                             + (THERMAL_OUTPUT_ROWS if "thermal" in cfg.effects.plant else ()))
        self._info_keys = self._output_rows[1:]  #: the step info's keys
        self._mask_keys = tuple("_" + key for key in self._info_keys)  #: final_info's masks
        self.metadata = {**type(self).metadata, "render_fps": max(1, round(1.0 / self.dt))}
        self.single_observation_space = spaces.Box(-1.0, 1.0, (len(self.obs_names),), np.float32)
        self.single_action_space = spaces.Box(self.drive.w_min, 1.0, (self._inputs,), np.float32)
        self._task = self._task_record()
        #: the compiled loops' ``extended`` (:mod:`.step`): None without effects or a second winding
        self._extended = True if self.effects or self.TWO_COIL else None
        self._disturbances = np.array(
            [[DISTURBANCE_CODES[x.kind], x.value, x.t_start, x.t_end] for x in cfg.disturbances], dtype=float
        ).reshape(-1, 4)
        n = int(num_envs)
        self._members = records(np.zeros(n, MEMBER_DTYPE))
        self._refs = np.zeros((n, self.segments))
        most = max(1, BLOCK_REFERENCES // self.segments)
        # the pool draws through a partial of the sampler, not a bound method: a pool holding
        # its env would make every env a reference cycle, its arrays freed only when
        # the cyclic garbage collector next runs, not when the env is dropped
        self._pool = EpisodePool(self._sampler(), EPISODE_DTYPE, max(min(EPISODE_BLOCK, most), n),
                                 max(min(REFILL_BLOCK, most), n))
        self._every_member = np.ones((2, n), np.bool_)  # restart_members' flags at a reset
        law_fields = {**p.magnetics.RECORD_FIELDS, **_WINDING_FIELDS}
        plant_names = set(MEMBER_DTYPE["plant"].names)
        #: the reset info's plant entries: (key, the plant record's field, or None for a value
        #: not drawn, the nominal value)
        self._param_fields = tuple((key, law_fields.get(key, key) if key in law_fields or key in plant_names else None,
                                    float(nominal)) for key, nominal in p.as_dict().items())
        self._started = False
        #: the step's and a reset's restart's machine code for this env's arrays
        #: (:func:`~maglev_gym._jit.compiled_for`), bound at the first step and the first reset
        self._step_code: Any = None
        self._restart_code: Any = None
        self._made = True  # from here on the settings are fixed (:meth:`__setattr__`)

    def __getstate__(self) -> dict[str, Any]:
        # machine code is no Python object to pickle: the copy binds its own at its first step;
        # nor is a pygame window: the copy opens its own at its next render()
        return {**self.__dict__, "_step_code": None, "_restart_code": None, "_renderer": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind_views()  # a pickled view arrives as an array of its own

    def _bind_views(self) -> None:
        """Set the env's views of its own arrays (after ``__init__`` and unpickling)."""

    def _task_record(self) -> np.ndarray:
        """The env's constants as a one-element :data:`~.records.TASK_DTYPE` array."""
        cfg, sensor = self.config, self.sensor
        t = records(np.zeros(1, TASK_DTYPE))
        t["dt"] = self.dt
        t["max_steps"] = self.max_steps
        t["segment_steps"] = self.segment_steps
        t["segments"] = self.segments
        t["state_obs"] = cfg.obs_mode == "state"
        t["z_max"] = self.z_max
        for name in ("error_weight", "error_scale", "fine_weight", "fine_scale", "chatter_weight"):
            t[name] = getattr(cfg.reward, name)
        t["curve_c"], t["curve_A"], t["curve_z0"], t["curve_s"] = sensor.c, sensor.A, sensor.z0, sensor.s
        t["v_range"] = sensor.v_range
        t["adc_quantum"] = sensor.quantum
        t["i_range"] = self.current_sensor.i_range
        t["pwm_levels"] = self.drive.levels
        t["delay_steps"] = self.drive.delay_steps
        t["integral_k"] = self.dt / (cfg.integral_time * sensor.v_range)
        # integral_band is a gap error [m]; the integrator compares sensor voltages, and the
        # curve's slope at its centre (|dV/dz| = A / s) converts, as for sensor_error
        t["integral_band"] = math.inf if cfg.integral_band is None else cfg.integral_band * sensor.A / sensor.s
        # sensor-space error in units of ERROR_OBS_RANGE of gap at the curve's centre
        # (|dV/dz| = A / s there): 1 mm on mls -> 1.44 V
        t["error_k"] = sensor.s / (sensor.A * ERROR_OBS_RANGE * self.z_max / MLS_CURVE["z_ref"])
        t["v_scale"] = self.v_scale
        t["inputs"] = self._inputs
        t["w_min"] = self.drive.w_min
        t["full_model"] = self._full_model
        t["lag_on"] = "sensor_lag" in self.effects
        t["ambient_on"] = "ambient_light" in self.effects
        t["thermal_on"] = "thermal" in self.effects.plant
        t["flicker_w"] = 2.0 * math.pi * 2.0 * self.sensor_effects.mains_frequency
        t["i2_range"] = self.current2_range if self.TWO_COIL else 1.0
        return t

    # -- episodes ---------------------------------------------------------------------------
    def _sampler(self) -> Any:
        """The env's episode sampler, ``draw(rng, n, into=...)``: ``n`` episodes from the shared
        sampler into the zeroed records ``into`` (records and reference segments), holding the
        env's settings but not the env itself."""
        cfg = self.config
        return functools.partial(
            sample_episodes,
            nominal=self.params,
            cfg=cfg.randomization,
            randomize=cfg.randomize,
            reference_range=cfg.reference.range,
            reference_value=cfg.reference.value,
            segments=self.segments,
            steps_profile=cfg.reference.profile == "steps",
            noise_v=self.sensor.noise_v,
            noise_i=self.current_sensor.noise_a,
            initial_offset=cfg.randomization.initial_offset,
            ideal_sensor=self.sensor.ideal,
            substeps=self.substeps,
            episode_dtype=EPISODE_DTYPE,
            effects=self.effects,
            sensor_effects=self.sensor_effects,
        )

    def _start_all(self, rng: np.random.Generator, fresh: bool, options: dict[str, Any] | None) -> np.ndarray:
        """Start an episode in every member (a reset): the next episodes of the pool, with the
        reset ``options`` applied; returns the first observations ``(n, obs_dim)``."""
        if options is not None:
            self._check_options(options)
        if fresh:
            self._pool.clear()
        n = self._members.shape[0]
        obs = np.empty((n, len(self.obs_names)), np.float32)
        if options:
            episodes, refs = self._pool.take(rng, n)
            self._apply_options(episodes, refs, options)
            self._members["episode"] = episodes
            self._refs[:] = refs
            start_members(self._members, self._refs, self._task, obs, self._extended)
        else:  # every member takes the pool's next episode, as at an autoreset
            self._pool.reserve(rng, n)
            # the env's own arrays, the same types at every reset: the machine code directly
            args = (self._members, self._refs, self._task, self._every_member, self._pool.episodes,
                    self._pool.references, self._pool.cursor, obs, 0, self._extended)
            if self._restart_code is None:
                self._restart_code = compiled_for(restart_members, *args)
            self._restart_code(*args)
        self._started = True
        return obs

    def _check_options(self, options: dict[str, Any]) -> None:
        """Refuse unknown reset options and values outside what the keyword arguments allow:
        a reference in ``(0, z_max)``, a state with its gap in the travel, its velocity within
        the velocity scale and its current within the current sense range and
        :attr:`start_current_range`."""
        if not isinstance(options, dict):
            raise TypeError(f"reset options must be a dict, got {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTIONS), key=str)  # key=str: a key may be a number
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: {list(RESET_OPTIONS)}")
        n = self._members.shape[0]
        if options.get("state") is not None and options.get("start_gap") is not None:
            raise ValueError("give reset option state (z, v, i) or start_gap (at rest, with its holding current), not both")
        for key in ("reference", "start_gap"):
            if options.get(key) is not None:
                r = check_real_array(f"reset option {key}", options[key])
                if r.shape not in ((), (n,)):
                    raise ValueError(f"reset option {key} must be a gap or {n} gaps, got shape {r.shape}")
                if np.any((r <= 0.0) | (r >= self.z_max)):
                    raise ValueError(f"reset option {key} {options[key]!r} m must lie in (0, z_max={self.z_max}) m")
        if options.get("state") is not None:
            k = 4 if self.TWO_COIL else 3
            names = ("z", "v", "i1", "i2") if self.TWO_COIL else ("z", "v", "i")
            x = check_real_array("reset option state", options["state"])
            if x.shape not in ((k,), (n, k)):
                raise ValueError(f"reset option state must have shape ({k},) or ({n}, {k}) (a row per member) in the "
                                 f"order {names}, got {x.shape}")
            # the current sense range, and at most CURRENT_RANGE_FACTOR times the drive's full-duty
            # current (a sensor.current_range far above it would otherwise start the coil at
            # currents whose modes the sub-steps do not resolve: NaN, or a ZeroDivisionError of a
            # saturated core, at the first step)
            i_range = min(self.current_sensor.i_range, self.start_current_range)
            limited = "power_stage" in self.effects.plant
            one_way = self.one_way_drive
            checks = [("gap", x[..., 0], 0.0, self.z_max, "m"), ("velocity", x[..., 1], -self.v_scale, self.v_scale, "m/s"),
                      ("current", x[..., 2], 0.0 if one_way else -i_range, i_range, "A")]
            if self.TWO_COIL:
                # winding 2's own range and the drive's limit (not winding 1's full-duty range)
                i2_range = min(self.current2_range, self.start_current_limit)
                checks.append(("current2", x[..., 3], 0.0 if one_way else -i2_range, i2_range, "A"))
            into = ((x[..., 0] <= 0.0) & (x[..., 1] < 0.0)) | ((x[..., 0] >= self.z_max) & (x[..., 1] > 0.0))
            if np.any(into):
                raise ValueError(f"reset option state: velocity {x[..., 1][into].tolist()} m/s points into the stop the "
                                 f"ball rests on (gap {x[..., 0][into].tolist()} m): at the magnet face (0) it must be >= 0, "
                                 f"at the end of travel (z_max={self.z_max}) <= 0")
            for name, row, lo, hi, unit in checks:
                if np.any((row < lo) | (row > hi)):
                    why = (f" (the current sense range, at most {CURRENT_RANGE_FACTOR:g} times the drive's full-duty "
                           "current u(1) / R" + (", and the drive's current limit (power_stage), the lowest the episodes "
                                                  "can draw" if limited else "") + ")" if name == "current" else "")
                    if name.startswith("current") and one_way and np.any(row < 0.0):
                        why += " (the drive is one-way: its diode carries no reversed current)"
                    raise ValueError(f"reset option state: {name} {row.tolist()} {unit} must lie in [{lo:.6g}, {hi:.6g}] {unit}"
                                     + why)

    def _apply_options(self, episodes: np.ndarray, refs: np.ndarray, options: dict[str, Any]) -> None:
        """Apply checked reset options to episode records: ``reference`` sets every segment and
        (without ``state`` or ``start_gap``) a start at rest at it plus the episode's start
        offset; ``start_gap`` a start at rest there (the holding currents of the env's model); ``state`` sets ``(z, v, i)`` (two coils: ``(z, v, i1,
        i2)``) and the duty of that current."""
        n = episodes.shape[0]
        full = self._full_model
        if options.get("reference") is not None:
            refs[:] = np.broadcast_to(np.asarray(options["reference"], dtype=float).reshape(-1, 1), (n, refs.shape[1]))
        start_at = None
        if options.get("start_gap") is not None:  # where it is asked for (checked inside the travel)
            start_at, offset, margin = np.broadcast_to(np.asarray(options["start_gap"], dtype=float), (n,)), np.zeros(n), 0.0
        elif options.get("reference") is not None and options.get("state") is None:
            start_at, offset, margin = refs[:, 0], episodes["start_offset"], 0.05
        if start_at is not None:
            state = start_state(episodes["plant"], self.z_max, offset, start_at, episodes["T0"] if full else None, margin)
            episodes["z0"], episodes["v0"], episodes["i0"], episodes["w0"] = state[:4]
            if full:
                episodes["i2_0"], episodes["w2_0"] = state[4], state[5]
        if options.get("state") is not None:
            k = 4 if self.TWO_COIL else 3
            x = np.broadcast_to(np.asarray(options["state"], dtype=float).reshape(-1, k), (n, k)).T
            episodes["z0"], episodes["v0"], episodes["i0"] = x[0], x[1], x[2]
            i2 = x[3] if self.TWO_COIL else np.zeros(n)
            w = physics.model.duties_at(episodes["plant"], np.ascontiguousarray(x[2]), np.ascontiguousarray(i2),
                                        np.ascontiguousarray(episodes["T0"]))
            episodes["w0"] = np.clip(w[:, 0], self.drive.w_min, 1.0)
            if full:
                episodes["i2_0"] = i2
            if self.TWO_COIL:
                episodes["w2_0"] = np.clip(w[:, 1], self.drive.w_min, 1.0)

    def _reset_info(self) -> dict[str, Any]:
        """The reset ``info`` as ``(n,)`` arrays (:meth:`_info_from` of the members' episodes)."""
        e = self._members["episode"]
        plant = e["plant"]
        n = e.shape[0]
        return self._info_from({name: e[name].copy() for name in e.dtype.names if name != "plant"},
                               {name: plant[name].copy() for name in plant.dtype.names},
                               self._refs[:, 0].copy(), lambda x: np.full(n, x))

    def _info_from(self, episode: dict[str, Any], plant: dict[str, Any], reference: Any, full: Any) -> dict[str, Any]:
        """The reset ``info`` from one or ``n`` episodes' values (``episode`` and ``plant``:
        their records' fields): the sampled plant under ``PlantParams.as_dict``'s keys (the
        nominal gap, not drawn, as ``full(value)``), the sensor's gain, offset and noise
        levels, the reference, the start state (two coils: with winding 2's current) and, with
        effects on, their drawn parameters under ``"effects"``."""
        params = {key: full(nominal) if field is None else plant[field] for key, field, nominal in self._param_fields}
        info = {
            "params": params,
            "sensor": {key: episode[field] for key, field in self._SENSOR_INFO},
            "reference": reference,
            # (3,), two coils (4,); batched (N, 3) or (N, 4): a row per member, as every vector info entry
            "state": np.ascontiguousarray(np.array([episode[field] for field in self._STATE_INFO[self.TWO_COIL]]).T),
        }
        if self.effects:
            info["effects"] = {key: plant[where[6:]] if where.startswith("plant.") else episode[where]
                               for name, key, where in self._EFFECT_INFO if name in self.effects}
        return info

    def _info_fields(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """The episode record's fields and the plant record's fields that the reset info reads
        (:meth:`_info_from`)."""
        episode = [field for _, field in self._SENSOR_INFO] + list(self._STATE_INFO[self.TWO_COIL])
        plant = [field for _, field, _ in self._param_fields if field is not None]
        for name, _, where in self._EFFECT_INFO:
            if name in self.effects:
                (plant if where.startswith("plant.") else episode).append(where.removeprefix("plant."))
        return tuple(dict.fromkeys(episode)), tuple(dict.fromkeys(plant))

    #: reset info "state": the episode record's start-state fields, one coil and two coils
    _STATE_INFO = {False: ("z0", "v0", "i0"), True: ("z0", "v0", "i0", "i2_0")}
    #: reset info "sensor" entries: (key, episode record field)
    _SENSOR_INFO = (("gain", "sensor_gain"), ("offset", "sensor_offset"), ("noise_v", "noise_v"), ("noise_i", "noise_i"))

    #: reset info "effects" entries: (effect, key, episode or plant record field)
    _EFFECT_INFO = (
        ("thermal", "start_temperature", "T0"), ("thermal", "heat_capacity", "plant.C_th"),
        ("thermal", "thermal_resistance", "plant.R_th"), ("eddy", "eddy_time", "plant.eddy_time"),
        ("eddy", "eddy_fraction", "plant.eddy_fraction"), ("saturation", "saturation_flux", "plant.flux_sat"),
        ("drag", "drag_factor", "plant.drag_k"), ("power_stage", "current_limit", "plant.i_limit"),
        ("power_stage", "supply_resistance", "plant.R_supply"), ("power_stage", "diode_drop", "plant.V_diode"),
        ("sensor_lag", "lag_time", "lag_time"), ("ambient_light", "ambient_offset", "ambient_offset"),
        ("ambient_light", "ambient_drift", "ambient_drift"), ("ambient_light", "flicker", "flicker"),
    )

    # -- rendering --------------------------------------------------------------------------
    def _can_render(self) -> bool:
        """Whether ``render()`` draws: a warning without a render mode, ``ResetNeeded`` before
        the first reset."""
        if self.render_mode is None:
            modes = " or ".join(repr(mode) for mode in self.metadata["render_modes"])
            gym.logger.warn(f"render() called without a render_mode; use render_mode={modes}")
            return False
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before render()")
        return True

    def _frame(self, member: int) -> np.ndarray | None:
        """A frame of one member in ``render_mode`` (``rgb_array``: the image; ``human``: drawn
        in a window, ``None``)."""
        from ..rendering import MagLevRenderer

        if self._renderer is None:
            title = "MagLevTwoCoil-v0" if self.TWO_COIL else "MagLev-v0"
            # the window's pace: one frame per drawn step's simulated time (a slow control
            # period's window at HUMAN_FPS ran faster than real time: 2.5 times at 50 ms)
            fps = 1.0 / (self._frame_skip * self.dt) if self.render_mode == "human" else HUMAN_FPS
            self._renderer = MagLevRenderer(self.z_max, self.render_mode, fps, title)
        s = self._members[member]
        second = dict(current2=float(s["i2"]) / self.current2_range, duty2=float(s["w2_applied"])) if self.TWO_COIL else {}
        return self._renderer.draw(gap=float(s["z"]), reference=float(s["reference"]),
                                   current=float(s["i"]) / self.current_sensor.i_range, duty=float(s["w_applied"]), **second)

    def _close_renderer(self) -> None:
        # getattr: Gymnasium < 1.3's VectorEnv.__del__ closes an env whose __init__ raised early
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def plant_state(self) -> dict[str, Any]:
        """The plant's true state now, under the physics API's names
        (:func:`~maglev_gym.physics.state_names`): gap ``z`` [m], velocity ``v`` [m/s], current
        ``i`` [A], and where the env has them winding 2's current ``i2`` (the two-coil plant) or
        the eddy loop's ``i_e`` [A], and the winding temperature ``T`` [C] (``thermal``). Numbers
        for the single env, ``(N,)`` arrays for the batched one, whose members that a SAME_STEP
        autoreset restarted hold their new episode's start. ``gymnasium.error.ResetNeeded``
        before the first reset."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before plant_state: no episode has started")
        fields = {"z": "z", "v": "v", "i": "i", "i2": "i2", "i_e": "i2", "T": "temperature"}  # the member record's
        names = physics.state_names(self.params, self.effects.plant)
        if self.BATCHED:
            return {name: self._members[fields[name]].copy() for name in names}
        return {name: float(self._members[0][fields[name]]) for name in names}

    @property
    def sampled_params(self) -> physics.PlantParams:
        """The plant the episode runs now (the episode's draw, randomised or not; the effects'
        drawn parameters included): a :class:`~maglev_gym.physics.PlantParams`, a batch of the
        members' plants in the vector env. :attr:`params` is the preset's nominal plant, which a
        randomised episode does not run, so ``physics.rk4_step`` reproduces the env's step from
        this one (docs/architecture.md). ``gymnasium.error.ResetNeeded`` before the first reset:
        nothing is drawn yet."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before sampled_params: no episode is drawn yet")
        batch = physics.PlantParams.from_records(self.params, self._members["episode"]["plant"])
        return batch if self.BATCHED else batch.member(0)

    def observation_constants(self) -> dict[str, float]:
        """The constants the observation is built with (the task record's, SI units): what a
        controller outside Python (a rig's microcontroller, ``agents.export``) needs to build
        the same observation from its readings. ``v_range`` [V], ``i_range`` [A], ``z_max``
        [m], ``dt`` [s], ``integral_k`` [1/V], ``integral_band`` [V] (inf: always integrate),
        ``error_k`` [1/V], the nominal sensor curve ``curve_c``, ``curve_A`` [V], ``curve_z0``,
        ``curve_s`` [m], ``adc_quantum`` [V], ``pwm_levels`` (0: continuous) and ``w_min`` (the
        lowest duty: -1 for a bipolar drive, else 0)."""
        t = self._task[0]
        names = ("v_range", "i_range", "z_max", "dt", "integral_k", "integral_band", "error_k",
                 "curve_c", "curve_A", "curve_z0", "curve_s", "adc_quantum", "pwm_levels", "w_min")
        return {name: float(t[name]) for name in names}

    # -- observation decoding ---------------------------------------------------------------
    def decode_obs(self, obs: Any) -> dict[str, Any]:
        """Physical quantities from an observation of shape ``(obs_dim,)`` or ``(N, obs_dim)``.

        Sensor mode: ``sensor_voltage``, ``prev_sensor_voltage``, ``reference_voltage`` [V],
        ``current`` [A] (measured), ``reference`` [m], ``prev_duty`` [-], ``error_integral``
        [-], ``sensor_error`` [-] (about ``(z - r) / (z_max / 20)``: per mm on mls) and ``gap_measured`` [m] (the
        nominal sensor curve inverted). State mode:
        ``gap`` [m], ``velocity`` [m/s], ``current`` [A], ``reference`` [m].
        """
        o = np.asarray(obs, dtype=np.float64)
        if o.shape[-1] != len(self.obs_names):
            raise ValueError(f"observation must have last dimension {len(self.obs_names)}, got shape {o.shape}")
        c = {name: o[..., k] for k, name in enumerate(self.obs_names)}
        vr, ir = self.sensor.v_range, self.current_sensor.i_range
        out: dict[str, Any] = {"reference": (c["reference"] + 1.0) * 0.5 * self.z_max, "current": c["current"] * ir}
        if "current2" in c:
            out["current2"] = c["current2"] * self.current2_range
        if self.config.obs_mode == "sensor":
            out["sensor_voltage"] = c["sensor_voltage"] * vr
            out["prev_sensor_voltage"] = c["prev_sensor_voltage"] * vr
            out["reference_voltage"] = c["reference_voltage"] * vr
            bipolar = self.drive.w_min < 0.0
            out["prev_duty"] = c["prev_duty"] if bipolar else (c["prev_duty"] + 1.0) * 0.5
            if "prev_duty2" in c:
                out["prev_duty2"] = c["prev_duty2"] if bipolar else (c["prev_duty2"] + 1.0) * 0.5
            out["error_integral"] = c["error_integral"]
            out["sensor_error"] = c["sensor_error"]
            out["gap_measured"] = self.sensor.invert(out["sensor_voltage"])
        else:
            out["gap"] = (c["gap"] + 1.0) * 0.5 * self.z_max
            out["velocity"] = c["velocity"] * self.v_scale
        if o.ndim == 1:
            out = {k: float(v) for k, v in out.items()}
        return out
