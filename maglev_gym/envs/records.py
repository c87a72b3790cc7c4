"""The named records the compiled env step reads and writes (numpy structured dtypes).

A batch is an array of :data:`MEMBER_DTYPE` records, one per member, beside an ``(N,
segments)`` array of the members' reference gaps (one per segment of the reference profile,
kept apart so that the record's layout does not depend on the episode length), and the env's
constants are one :data:`TASK_DTYPE` record. A member record holds

* what the step carries from one control period to the next (gap, velocity, current, the
  episode step, the integral, the duty commands, the last reading, the reference, the noise
  generator's state);
* ``plant``, the plant acting now (a :data:`~maglev_gym.physics.PLANT_DTYPE` record: the
  episode's plant with a mass disturbance applied);
* ``episode``, what a reset drew for the episode (:data:`EPISODE_DTYPE`): the sampled plant,
  the sensor's gain, offset and noise levels, the start state and duty, the seed of the
  member's noise generator and the RK4 sub-steps per period (the env's, the same in every
  episode: chosen for every plant the env can draw).

With effects (:mod:`maglev_gym.physics.effects`) or two windings the member also carries the
second winding's current and duties and the winding temperature; with the measurement effects
the detector's lagged output and the ambient light's drift.

Every field is read and written by name.
"""

from __future__ import annotations

import numpy as np

from ..physics import PLANT_DTYPE

__all__ = ["EPISODE_DTYPE", "MEMBER_DTYPE", "TASK_DTYPE", "DISTURBANCE_CODES", "OUTPUT_ROWS", "TWO_COIL_OUTPUT_ROWS",
           "THERMAL_OUTPUT_ROWS"]

EPISODE_DTYPE = np.dtype(
    [
        ("sensor_gain", "f8"),  # optical sensor gain [-] (nominal 1)
        ("sensor_offset", "f8"),  # optical sensor offset [V]
        ("noise_v", "f8"),  # sensor noise std [V]
        ("noise_i", "f8"),  # current sense noise std [A]
        ("start_offset", "f8"),  # start gap minus the reference, as drawn (before clipping) [m]
        ("z0", "f8"),  # start gap [m]
        ("v0", "f8"),  # start velocity [m/s]
        ("i0", "f8"),  # start current [A]
        ("w0", "f8"),  # duty that holds the start state, the "previous command" at reset
        ("seed", "u8"),  # start of the member's noise generator (maglev_gym.rng)
        ("substeps", "i8"),  # RK4 sub-steps per control period (the env's substeps, for every plant it can draw)
        ("i2_0", "f8"),  # start current of winding 2 [A] (two-coil plant; the eddy loop starts at 0)
        ("w2_0", "f8"),  # start duty of winding 2
        ("T0", "f8"),  # start winding temperature [C]
        ("lag_time", "f8"),  # photodetector time constant [s] (sensor_lag)
        ("ambient_offset", "f8"),  # ambient light's mean offset [V] (ambient_light)
        ("ambient_drift", "f8"),  # std of its slow drift [V]
        ("ambient_time", "f8"),  # correlation time of the drift [s]
        ("flicker", "f8"),  # amplitude of the mains flicker [V]
        ("flicker_phase", "f8"),  # its phase at the episode's start [rad]
        # last: the member step reads the fields above and only the plant's mass here
        ("plant", PLANT_DTYPE),
    ],
    align=True,
)

MEMBER_DTYPE = np.dtype(
    [
        ("z", "f8"),  # gap [m]
        ("v", "f8"),  # velocity [m/s]
        ("i", "f8"),  # coil current [A]
        ("t", "i8"),  # control periods since the episode started
        ("integral", "f8"),  # clipped integral of the sensor-space error (observation I)
        ("w_prev", "f8"),  # the previous duty command
        ("w_pending", "f8"),  # the command still in flight under a one-period drive delay
        ("w_applied", "f8"),  # the duty the drive applied over the last period
        ("V_prev", "f8"),  # the previous sensor reading [V]
        ("reference", "f8"),  # the reference gap of the current segment [m]
        ("reference_voltage", "f8"),  # its nominal sensor voltage [V]
        ("rng", "u8"),  # noise generator state
        ("plant", PLANT_DTYPE),  # the plant acting now
        ("episode", EPISODE_DTYPE),  # the episode's draw
        ("i2", "f8"),  # winding 2's current [A]: the eddy loop's, or the two-coil plant's second winding
        ("temperature", "f8"),  # winding temperature [C] (not "T": a numpy record's .T is its transpose)
        ("w2_prev", "f8"),  # winding 2's previous duty command, its pending and applied duty
        ("w2_pending", "f8"),
        ("w2_applied", "f8"),
        ("light", "f8"),  # the detector's lagged output (curve and ambient light) [V]
        ("ambient", "f8"),  # the ambient light's drift [V]
        ("starting", "b1"),  # its episode was started for this step (a NEXT_STEP autoreset): not stepped
    ],
    align=True,
)

TASK_DTYPE = np.dtype(
    [
        ("dt", "f8"),  # control period [s]
        ("max_steps", "i8"),  # episode length [periods]
        ("segment_steps", "i8"),  # periods per reference segment
        ("segments", "i8"),  # reference segments per episode
        ("state_obs", "b1"),  # obs_mode="state"
        ("z_max", "f8"),  # the preset's travel [m]
        ("error_weight", "f8"),
        ("error_scale", "f8"),  # [m]
        ("fine_weight", "f8"),
        ("fine_scale", "f8"),  # [m]
        ("chatter_weight", "f8"),
        ("curve_c", "f8"),  # nominal sensor curve c - A tanh((z - z0) / s): [V]
        ("curve_A", "f8"),  # [V]
        ("curve_z0", "f8"),  # [m]
        ("curve_s", "f8"),  # [m]
        ("v_range", "f8"),  # ADC input range [V]
        ("adc_quantum", "f8"),  # ADC step [V] (0: not quantised)
        ("i_range", "f8"),  # current sense range [A]
        ("pwm_levels", "f8"),  # 2^pwm_bits - 1 (0: continuous)
        ("delay_steps", "i8"),  # drive delay [periods], 0 or 1
        ("integral_k", "f8"),  # dt / (integral_time v_range) [1/V]
        ("integral_band", "f8"),  # integrate while |V - V_ref| < this [V] (inf: always)
        ("error_k", "f8"),  # sensor_error per volt [1/V]
        ("v_scale", "f8"),  # velocity scale of obs_mode="state" [m/s]
        ("inputs", "i8"),  # duty commands per member: 1, or 2 (two-coil plant)
        ("w_min", "f8"),  # lowest duty: 0, or -1 for a bipolar drive
        ("full_model", "b1"),  # the plant runs the model with effects or two windings
        ("lag_on", "b1"),  # sensor_lag
        ("ambient_on", "b1"),  # ambient_light
        ("thermal_on", "b1"),  # thermal: the step info carries the winding temperature (THERMAL_OUTPUT_ROWS)
        ("flicker_w", "f8"),  # flicker angular frequency: 2 pi 2 f_mains [rad/s]
        ("i2_range", "f8"),  # winding 2's current sense range [A]
        ("same_step_reset", "b1"),  # the batched step autoresets ended members in the same call (SAME_STEP)
    ],
    align=True,
)

#: Rows of the step's float output array: the reward, then the step ``info`` entries (the true
#: plant values the harness scores; ``power`` the driven windings' ohmic loss ``R(T) i^2`` [W]).
OUTPUT_ROWS = ("reward", "gap", "velocity", "current", "reference", "duty", "voltage", "power")
#: The two-coil plant's rows: winding 1's, then winding 2's current, duty and voltage.
TWO_COIL_OUTPUT_ROWS = OUTPUT_ROWS + ("current2", "duty2", "voltage2")
#: The row after those with the ``thermal`` effect on: the winding temperature [C] (a plant state
#: only then; without it the winding stays at its start temperature, and the row is left out).
THERMAL_OUTPUT_ROWS = ("temperature",)

#: Codes of the disturbance kinds in the step's ``(n, 4)`` table ``(kind, value, t_start, t_end)``.
DISTURBANCE_CODES = {"force": 0, "mass": 1}
