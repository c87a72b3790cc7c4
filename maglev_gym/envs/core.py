"""What the single and the batched MagLev env share: spaces, models, scalings, task functions.

The task functions (:func:`reward`, :func:`terminated`, :func:`integrate`) and the sensor and
drive models take an ``ops`` namespace (:data:`maglev_gym.sensors.SCALAR` for Python floats,
``ARRAY`` for numpy arrays), so the single env's float code and the batched env's array code
are the same lines.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from gymnasium import spaces

from .. import physics
from ..drive import PWMDrive
from ..physics.dynamics import derived_values
from ..randomization import EpisodePool, fast_law, fast_params, hold_start, sample_episodes
from ..sensors import ARRAY, CurrentSensor, OpticalSensor
from .config import MagLevConfig, make_config

__all__ = ["NoiseTable", "MagLevCore", "reward", "reward_constants", "terminated", "integrate", "SENSOR_OBS",
           "STATE_OBS"]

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

#: Gap error [m] (times ``z_max / 20 mm``) at which the ``sensor_error`` component saturates.
ERROR_OBS_RANGE = 1e-3
#: Smallest size of the Gaussian noise table (see :class:`NoiseTable`).
NOISE_TABLE = 65536
#: Step offsets into the noise table drawn per generator call.
NOISE_BLOCK = 1024


class NoiseTable:
    """Measurement noise for ``n`` members from a seeded table of standard normals.

    Drawing two fresh normals per member and step costs more than the whole physics step on a
    batch (about 40 ns a value here: 330 us per step at 4096 members), so, as in evolution
    strategies' shared noise tables, :meth:`refill` draws ``size = max(65536, 16 n)`` standard
    normals once (at a seeded reset), and each step reads two contiguous runs of ``n`` values
    (sensor channel, current channel) at a uniformly random offset, the offsets themselves
    drawn ``1024`` at a time. Every value is an exact standard normal and successive steps are
    independent draws from the table; a value recurs for the same member with probability
    ``1 / (size - 2n)`` per step pair. The single env is the ``n = 1`` case, making the same
    generator calls in the same order as a batched env of one member.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.size = max(NOISE_TABLE, 16 * n)
        self.table: np.ndarray | None = None
        self.offsets: list[int] = []  #: this block's step offsets
        self.j = NOISE_BLOCK  #: index of the next offset in the block

    def refill(self, rng: np.random.Generator) -> None:
        """A new table and offset block from ``rng`` (a seeded reset)."""
        self.table = rng.standard_normal(self.size)
        self.draw_offsets(rng)

    def draw_offsets(self, rng: np.random.Generator) -> None:
        """The next block of step offsets."""
        self.offsets = rng.integers(0, self.size - 2 * self.n + 1, NOISE_BLOCK).tolist()
        self.j = 0

    def offset(self, rng: np.random.Generator) -> int:
        """Start of this step's ``2 n`` values: ``[o, o + n)`` sensor, ``[o + n, o + 2n)`` current."""
        j = self.j
        if j == NOISE_BLOCK:
            self.draw_offsets(rng)
            j = 0
        self.j = j + 1
        return self.offsets[j]


#: Episodes per sampler call (the :class:`~maglev_gym.randomization.EpisodePool` block) for the
#: single env and batched envs of up to this many members; larger batches draw ``num_envs``.
EPISODE_BLOCK = 256


def reward_constants(error_weight: float, error_scale: float, fine_weight: float, fine_scale: float,
                     chatter_weight: float) -> tuple[float, float, float, float, float, float]:
    """The constants :func:`reward` takes: the reward's weights and scales, folded."""
    return (1.0 - fine_weight, error_weight / (error_scale * error_scale), error_weight, fine_weight,
            -1.0 / (fine_scale * fine_scale), chatter_weight)


def reward(e: Any, dw: Any, c: tuple[float, float, float, float, float, float], ops: Any) -> Any:
    """Per-step reward in ``[0, 1]`` for tracking error ``e`` [m] and duty change ``dw``:

    ``1 - we min((e / es)^2, 1) - wf (1 - exp(-(e / fs)^2)) - wc |dw|`` (weights ``we, wf, wc``,
    scales ``es, fs``), evaluated as ``(1 - wf) - min(e^2 we / es^2, we) + wf exp(-e^2 / fs^2)
    - wc |dw|`` with ``c`` = :func:`reward_constants`: ``e^2`` once and no constant arithmetic
    per call (four array operations fewer).
    """
    c0, ce, we, wf, cf, wc = c
    e2 = e * e
    # left to right as written in one expression; the augmented assignments run in place on
    # arrays (cheaper than new arrays) and are the same operations on floats
    r = c0 - ops.minimum(e2 * ce, we)
    r += wf * ops.exp(e2 * cf)
    r -= wc * abs(dw)
    return ops.maximum(r, 0.0)  # only rounding (~1e-16) can take it below 0


def terminated(z: Any, z_max: float) -> Any:
    """Ball at the magnet face (contact) or at the end of travel (out of the sensor's range)."""
    return (z <= 0.0) | (z >= z_max)


def integrate(integral: Any, v_meas: Any, v_ref: Any, k: float, ops: Any, band: float | None = None) -> Any:
    """Clipped integral of the sensor-space tracking error, ``k = dt / (integral_time v_range)``.

    ``band`` [V]: integrate only while ``|v_meas - v_ref| < band`` and hold the integral
    outside it (integral separation, a standard anti-windup: a large reference step no longer
    winds the integral up); ``None`` integrates always.
    """
    x = v_meas - v_ref
    if band is not None:
        x *= abs(x) < band  # (in place on arrays; a float times a bool on floats)
    x *= k  # (in place on arrays, as in reward)
    x += integral
    return ops.clip(x, -1.0, 1.0)


class MagLevCore:
    """Configuration, models, spaces and scalings common to both envs (no state)."""

    def _setup(self, kwargs: dict[str, Any]) -> None:
        cfg: MagLevConfig = make_config(**kwargs)
        self.config = cfg
        self.params: physics.PlantParams = physics.preset(cfg.preset)
        p = self.params
        self.dt = cfg.control_period
        self.substeps = cfg.substeps
        self.z_max = float(p.z_max)
        s = cfg.sensor
        self.sensor = OpticalSensor(self.z_max, s.v_range, s.adc_bits, s.noise_v, s.ideal)
        self.current_sensor = CurrentSensor(s.current_range, s.current_noise, s.ideal)
        d = cfg.drive
        self.drive = PWMDrive(d.pwm_bits, d.delay_steps, d.ideal)
        rw = cfg.reward
        self._reward_c = reward_constants(rw.error_weight, rw.error_scale, rw.fine_weight, rw.fine_scale,
                                          rw.chatter_weight)
        self.max_steps = cfg.episode_steps
        ref = cfg.reference
        self._seg_steps = max(1, int(round(ref.step_seconds / self.dt))) if ref.profile == "steps" else self.max_steps + 1
        self._segments = 1 if ref.profile == "fixed" else -(-self.max_steps // self._seg_steps)
        # scalings (observation value = physical value * scale (+ shift))
        self._inv_vr = 1.0 / self.sensor.v_range
        self._inv_ir = 1.0 / self.current_sensor.i_range
        self._ref_k = 2.0 / self.z_max
        self._int_k = self.dt / (cfg.integral_time * self.sensor.v_range)
        # integral_band is a gap error [m]; the integrator compares sensor voltages, and the
        # curve's slope at its centre (|dV/dz| = A / s) converts, as for sensor_error
        self._int_band = None if cfg.integral_band is None else cfg.integral_band * self.sensor.A / self.sensor.s
        # sensor-space error in units of ERROR_OBS_RANGE of gap at the curve's centre
        # (|dV/dz| = A / s there): 1 mm on mls -> 1.44 V
        self._err_k = self.sensor.s / (self.sensor.A * ERROR_OBS_RANGE * self.z_max / 0.020)
        self.v_scale = 5.0 * math.sqrt(2.0 * float(p.g) * self.z_max)
        self._inv_vs = 1.0 / self.v_scale
        self.obs_names = SENSOR_OBS if cfg.obs_mode == "sensor" else STATE_OBS
        self._sensor_obs = cfg.obs_mode == "sensor"
        n = len(self.obs_names)
        self.single_observation_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.single_action_space = spaces.Box(0.0, 1.0, (1,), np.float32)
        self._mass_dist = [x for x in cfg.disturbances if x.kind == "mass"]
        self._force_dist = [x for x in cfg.disturbances if x.kind == "force"]
        self._layout()

    # -- episode table ----------------------------------------------------------------------
    def _layout(self) -> None:
        """Rows of the episode table: one column per episode, everything a reset sets.

        Plant values (``m, R, E`` and the law's fields), sensor gain/offset/noise stds, the
        reference segments and their nominal sensor voltages, the start state and duty, the
        first measurements, the start offset and first-observation noise draws, the first
        observation itself (float64, cast when written), the sensor's measurement-chain
        constants (:meth:`~maglev_gym.sensors.OpticalSensor.chain`) and the plant's derived
        kernel constants (:func:`~maglev_gym.physics.dynamics.derived_values`, for the batched
        env's :func:`~maglev_gym.physics.dynamics.update_members`): the last two computed once per
        block of episodes, not per reset or step.
        """
        law_names = tuple(f.name for f in dataclasses.fields(self.params.magnetics))
        self._plant_names = ("m", "R", "E", *law_names)
        nom = self.params.as_dict()
        #: reset info "params" template (as_dict order); the sampled values overwrite the plant keys
        self._params_template = {k: (float(v) if np.ndim(v) == 0 else v) for k, v in nom.items()}
        k = len(self._plant_names)
        seg = self._segments
        self._row_gain, self._row_offset, self._row_sig_v = k, k + 1, k + 2
        # What the batched env keeps per member between resets, in the order of its own array
        # (one write per autoreset): the noise scales of both channels, the sensor chain's
        # k0, k1 (OpticalSensor.chain) and the first segment's reference voltage.
        self._row_member = k + 3
        self._member_rows_slice = slice(k + 3, k + 8)  # the five rows below
        self._row_ks, self._row_sig_i, self._row_k0, self._row_k1 = k + 3, k + 4, k + 5, k + 6
        self._row_vref = k + 7
        self._row_ref = self._row_vref + seg
        k = self._row_ref + seg
        self._row_z, self._row_v, self._row_i, self._row_w = k, k + 1, k + 2, k + 3
        self._row_meas_v, self._row_meas_i = k + 4, k + 5
        self._row_start_off, self._row_noise = k + 6, k + 7  # noise: 2 rows
        self._row_obs = k + 9
        self._row_derived = self._row_obs + len(self.obs_names)
        # The rk4 kernel's per-member constants (physics.dynamics.derived_values at rk4's time
        # scale h/2), as found on a 2-member plant: their positions and row count.
        self._h2 = 0.5 * (self.dt / self.substeps)
        two = {name: np.full(2, float(nom[name])) for name in self._plant_names}
        _, self._derived_pos, block = derived_values(fast_params(self.params, two), self._h2)
        self._table_rows = self._row_derived + (0 if block is None else len(block))

    #: the ops namespace of the env's inner loop (SCALAR for the single env, ARRAY batched)
    _model_ops: Any = ARRAY
    #: attributes holding closures (the models' bound inner-loop functions, the episode's RK4):
    #: not picklable, so pickling leaves them out and :meth:`_bind` rebuilds them
    _BOUND = ("_command", "_read_v", "_measure_i", "_advance")

    def _bind(self) -> None:
        """The models' inner-loop functions with their constants bound, for ``_model_ops``."""
        ops = self._model_ops
        self._command = self.drive.command_fn(ops)
        self._read_v = self.sensor.read_fn(ops)
        self._measure_i = self.current_sensor.measure_fn(ops)

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k not in self._BOUND}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    def _pool_for(self, num_envs: int) -> EpisodePool:
        return EpisodePool(self._draw_episodes, max(EPISODE_BLOCK, num_envs))

    def _draw_episodes(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` episodes from the shared sampler, as an episode table ``(rows, n)``."""
        cfg = self.config
        s = sample_episodes(
            rng,
            n,
            self.params,
            cfg.randomization,
            cfg.randomize,
            reference_range=cfg.reference.range,
            reference_value=cfg.reference.value,
            segments=self._segments,
            noise_v=self.sensor.noise_v,
            noise_i=self.current_sensor.noise_a,
            initial_offset=cfg.randomization.initial_offset,
            ideal_sensor=self.sensor.ideal,
        )
        T = np.empty((self._table_rows, n))
        for k, name in enumerate(self._plant_names):
            T[k] = s.plant[name]
        T[self._row_gain] = s.sensor_gain
        T[self._row_offset] = s.sensor_offset
        T[self._row_sig_v] = s.noise_v
        T[self._row_sig_i] = s.noise_i
        T[self._row_ref : self._row_ref + self._segments] = s.references
        T[self._row_z] = s.z0
        T[self._row_v] = s.v0
        T[self._row_i] = s.i0
        T[self._row_w] = s.w0
        T[self._row_start_off] = s.start_offset
        T[self._row_noise : self._row_noise + 2] = s.obs_noise
        if self._table_rows > self._row_derived:
            derived_values(fast_params(self.params, dict(zip(self._plant_names, T, strict=False))), self._h2,
                           out=T[self._row_derived :])
        self._finish_episodes(T)
        return T

    def _finish_episodes(self, T: np.ndarray) -> None:
        """Fill the derived rows (reference voltages, first measurements, first observation)."""
        seg = self._segments
        T[self._row_vref : self._row_vref + seg] = self.sensor.voltage(T[self._row_ref : self._row_ref + seg])
        z, i, ref = T[self._row_z], T[self._row_i], T[self._row_ref]
        T[self._row_k0], T[self._row_k1], T[self._row_ks] = self.sensor.chain(
            T[self._row_gain], T[self._row_offset], T[self._row_sig_v])
        V = self.sensor.read(z, T[self._row_k0], T[self._row_k1], T[self._row_noise] * T[self._row_ks], ARRAY)  # noqa: N806
        im = self.current_sensor.measure(i, T[self._row_noise + 1] * T[self._row_sig_i], ARRAY)
        T[self._row_meas_v] = V
        T[self._row_meas_i] = im
        cols = self._obs_cols(V, V, im, ref, T[self._row_vref], T[self._row_w], 0.0, z, T[self._row_v], i, ARRAY)
        for k, c in enumerate(cols):
            T[self._row_obs + k] = c

    def _obs_cols(self, V: Any, Vp: Any, im: Any, r: Any, vref: Any, wprev: Any, integ: Any,  # noqa: N803
                  z: Any, v: Any, i: Any, ops: Any) -> tuple[Any, ...]:
        """The observation's components (index order of :attr:`obs_names`)."""
        if self._sensor_obs:
            ivr = self._inv_vr
            return (V * ivr, Vp * ivr, im * self._inv_ir, r * self._ref_k - 1.0, vref * ivr,
                    2.0 * wprev - 1.0, integ, ops.clip((vref - V) * self._err_k, -1.0, 1.0))
        return (z * self._ref_k - 1.0, ops.clip(v * self._inv_vs, -1.0, 1.0),
                ops.clip(i * self._inv_ir, -1.0, 1.0), r * self._ref_k - 1.0)

    def _apply_options(self, T: np.ndarray, options: dict[str, Any] | None) -> None:
        """Apply ``reset`` options ``reference`` (scalar or ``(n,)``) and ``state``
        (``(3,)``/``(3, n)``) to an episode table of ``n`` columns."""
        if not options:
            return
        n = T.shape[1]
        unknown = sorted(set(options) - {"reference", "state"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: ['reference', 'state']")
        plant = {name: T[k] for k, name in enumerate(self._plant_names)}
        if options.get("reference") is not None:
            r = physics.check_finite("reset option reference", options["reference"])
            T[self._row_ref : self._row_ref + self._segments] = np.broadcast_to(r, (n,))
            if options.get("state") is None:
                law = fast_law(self.params.magnetics, plant)
                z0, v0, i0, w0 = hold_start(law, plant["m"], plant["R"], plant["E"], float(self.params.g),
                                            self.z_max, T[self._row_start_off], T[self._row_ref])
                T[self._row_z], T[self._row_v], T[self._row_i], T[self._row_w] = z0, v0, i0, w0
        if options.get("state") is not None:
            x = physics.as_state(options["state"])
            if x.shape not in ((3,), (3, n)):
                raise ValueError(f"reset option state must have shape (3,) or (3, {n}), got {x.shape}")
            x = np.broadcast_to(x.reshape(3, -1), (3, n))
            T[self._row_z], T[self._row_v], T[self._row_i] = x[0], x[1], x[2]
            T[self._row_w] = np.clip(T[self._row_i] * plant["R"] / plant["E"], 0.0, 1.0)
        self._finish_episodes(T)

    def _force(self, t: Any) -> Any:
        """External force [N] at episode step(s) ``t`` (start of the interval), or ``None``."""
        if not self._force_dist:
            return None
        ts = t * self.dt
        f = 0.0
        for x in self._force_dist:
            f = f + x.value * ((ts >= x.t_start - 1e-12) & (ts < x.t_end - 1e-12))
        return f

    def _mass_factor(self, t: Any) -> Any:
        ts = t * self.dt
        f = 1.0
        for x in self._mass_dist:
            f = f * np.where(ts >= x.t_start - 1e-12, x.value, 1.0) if np.ndim(ts) else (
                f * (x.value if ts >= x.t_start - 1e-12 else 1.0)
            )
        return f

    # -- observation decoding ---------------------------------------------------------------
    def decode_obs(self, obs: Any) -> dict[str, Any]:
        """Physical quantities from an observation of shape ``(obs_dim,)`` or ``(N, obs_dim)``.

        Sensor mode: ``sensor_voltage``, ``prev_sensor_voltage``, ``reference_voltage`` [V],
        ``current`` [A] (measured), ``reference`` [m], ``prev_duty`` [-], ``error_integral``
        [-], ``sensor_error`` [-] (about ``(z - r) / 1 mm``) and ``gap_measured`` [m] (the
        nominal sensor curve inverted). State mode:
        ``gap`` [m], ``velocity`` [m/s], ``current`` [A], ``reference`` [m].
        """
        o = np.asarray(obs, dtype=np.float64)
        if o.shape[-1] != len(self.obs_names):
            raise ValueError(f"observation must have last dimension {len(self.obs_names)}, got shape {o.shape}")
        c = {name: o[..., k] for k, name in enumerate(self.obs_names)}
        vr, ir = self.sensor.v_range, self.current_sensor.i_range
        out: dict[str, Any] = {"reference": (c["reference"] + 1.0) * 0.5 * self.z_max, "current": c["current"] * ir}
        if self.config.obs_mode == "sensor":
            out["sensor_voltage"] = c["sensor_voltage"] * vr
            out["prev_sensor_voltage"] = c["prev_sensor_voltage"] * vr
            out["reference_voltage"] = c["reference_voltage"] * vr
            out["prev_duty"] = (c["prev_duty"] + 1.0) * 0.5
            out["error_integral"] = c["error_integral"]
            out["sensor_error"] = c["sensor_error"]
            out["gap_measured"] = self.sensor.invert(out["sensor_voltage"])
        else:
            out["gap"] = (c["gap"] + 1.0) * 0.5 * self.z_max
            out["velocity"] = c["velocity"] * self.v_scale
        if o.ndim == 1:
            out = {k: float(v) for k, v in out.items()}
        return out
