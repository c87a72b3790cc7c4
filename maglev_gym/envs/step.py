"""One control period of one member, compiled, and the loops that run it over a batch.

The gymnax design: :func:`member_step` is a step of one member over named records (its
member record ``s``, which holds the plant acting now ``s.plant`` and its episode
``s.episode``, its reference segments ``refs`` and the env's ``task`` record), and a batch is
a loop over members. The single env
(:class:`~.maglev_env.MagLevEnv`) is the batch of one; :class:`~.vector_env.MagLevVectorEnv`
runs the same functions over ``N``. One period runs the stages in this order:

1. drive (:func:`maglev_gym.drive.command`): the action clipped and rounded to the PWM's
   levels; under a one-period delay the previous command is applied (a two-coil plant: one
   duty per winding, ``actions[inputs k + j]``);
2. plant (:func:`maglev_gym.physics.model.rk4_step`): RK4 sub-steps with the disturbance's
   force and mass at the start of the period, the stops inside the derivative; with a plant
   effect or two windings the model with effects (:func:`~maglev_gym.physics.model.full_rk4_step`);
3. reward (:func:`.task.reward`) on the gap error against the period's reference and the duty
   change, then the next reference segment (:func:`.task.next_reference`);
4. measurement (:func:`maglev_gym.sensors.read_gap`, :func:`~maglev_gym.sensors.read_current`)
   with two normals from the member's generator (:mod:`maglev_gym.rng`; a pair more for winding
   2's current, and for the ambient light's drift); the measurement effects read through
   :func:`~maglev_gym.sensors.read_gap_effects`;
5. integral (:func:`.task.integrate`), observation (:func:`.task.observe`), the step info
   (:func:`write_outputs`), episode end (:func:`.task.terminated`, the time limit).

:func:`start_member` begins an episode (a reset, or the batched env's autoreset) from an
episode record with the same measurement and observation stages.

The stages of effects and of a second winding sit behind ``extended``, an argument of every
loop here: ``None`` in an env with neither, ``True`` otherwise. numba drops a branch on
``extended is not None`` before typing where the argument is ``None``, so it compiles a default
env's step without those stages (a shorter cold start) and an extended env's with
them: one source, two machine codes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from .._jit import jit
from ..drive import command
from ..physics.model import (
    FullState,
    PlantState,
    coil_voltage,
    full_rk4_step,
    resistances,
    rk4_step,
)
from ..rng import normal_pair
from ..sensors import curve, read_current, read_first_gap, read_gap, read_gap_effects, start_light
from .task import (
    disturbance,
    integrate,
    next_reference,
    observe,
    reward,
    terminated,
)

__all__ = [
    "member_step",
    "step_one",
    "start_member",
    "start_outputs",
    "step_members",
    "step_members_parallel",
    "start_members",
    "restart_members",
]


@jit(inline="always")  # into each loop over members: no call per member, with its array arguments (docs/experiments.md)
def member_step(s, refs, actions, k, task, disturbances, obs, out, extended):
    """One control period of member ``s`` (the stages of the module docstring), its duty
    commands at ``actions[task.inputs * k]`` on: writes its observation row ``obs`` and its
    output column ``out`` (reward, then the step info: :data:`~.records.OUTPUT_ROWS`) and
    returns ``(terminated, truncated)``. ``extended``: the module docstring's (each branch on
    it tests ``extended is not None`` itself, as numba's pruning needs)."""
    p, e = s.plant, s.episode
    two = extended is not None and task.inputs == 2
    thermal = extended is not None and task.thermal_on
    # 1. drive
    w, w_applied, s.w_pending = drive(actions[task.inputs * k] if extended is not None else actions[k], s.w_pending, task)
    u = coil_voltage(p, w_applied)
    w2 = w2_applied = u2 = 0.0
    if two:
        w2, w2_applied, s.w2_pending = drive(actions[2 * k + 1], s.w2_pending, task)
        u2 = coil_voltage(p, w2_applied)
    # 2. plant
    force, mass_factor = disturbance(s.t * task.dt, task.dt, disturbances)
    p.m = e.plant.m * mass_factor  # from the episode's drawn mass every period: the factors never compound
    z_before = s.z
    if extended is not None and task.full_model:
        xf = full_rk4_step(FullState(s.z, s.v, s.i, s.i2, s.temperature), u, u2, p, force, task.dt, e.substeps)
        s.i2, s.temperature = xf.i2, xf.T
        x = PlantState(xf.z, xf.v, xf.i)
    else:
        x = rk4_step(PlantState(s.z, s.v, s.i), u, p, force, task.dt, e.substeps)
    s.z, s.v, s.i = x.z, x.v, x.i
    # 3. reward for this period's reference, then the next period's reference
    r_used = s.reference
    # the chatter per the duty's range (a bipolar drive's is 2), both windings' mean: |dw| <= 1
    span = 1.0 - task.w_min
    dw = abs(w - s.w_prev) / span
    if two:
        dw = 0.5 * (dw + abs(w2 - s.w2_prev) / span)
    out[0] = reward(x.z - r_used, dw, task)
    s.t += 1
    if task.segments > 1:
        next_reference(s, refs, task)
    # 4. measurement
    s.rng, n_gap, n_current = normal_pair(s.rng)
    if extended is not None and (task.lag_on or task.ambient_on):
        V = read_gap_effects(s, z_before, x.z, e, task, n_gap, s.t * task.dt)
    else:
        V = read_gap(x.z, e, task, n_gap)
    i_meas, i2_meas = read_currents(s, e, task, n_current, two)
    # 5. integral, observation, episode end
    s.integral = integrate(s.integral, V, task, s.reference_voltage)
    observe(s, task, V, i_meas, w, obs, i2_meas, w2, two)
    s.V_prev = V
    s.w_prev, s.w_applied = w, w_applied
    if two:
        s.w2_prev, s.w2_applied = w2, w2_applied
    write_outputs(s, r_used, two, thermal, out)
    return terminated(x.z, task), s.t >= task.max_steps


@jit(inline="always")
def drive(action, pending, task):
    """Stage 1 for one winding: ``(w, w_applied, pending)``, the commanded duty ``w``
    (:func:`maglev_gym.drive.command`), the duty applied over this period (``w`` itself, or
    under a one-period delay the ``pending`` one) and the duty pending for the next period."""
    w = command(action, task)
    if task.delay_steps == 1:
        return w, pending, w
    return w, w, pending


@jit(inline="always")
def read_currents(s, e, task, n_current, two):
    """Stage 4's current measurements of member ``s``: winding 1's with the normal
    ``n_current``, winding 2's (``two``) with a normal of the member generator's next pair
    (0.0 without)."""
    i_meas = read_current(s.i, e, task.i_range, n_current)
    i2_meas = 0.0
    if two:
        s.rng, n_current2, _ = normal_pair(s.rng)
        i2_meas = read_current(s.i2, e, task.i2_range, n_current2)
    return i_meas, i2_meas


@jit(inline="always")
def write_outputs(s, reference, two, thermal, out):
    """Member ``s``'s step info into its output column ``out`` (after the reward, row 0:
    :data:`~.records.OUTPUT_ROWS`): gap, velocity, current, the period's ``reference``, the
    applied duty and its coil voltage, the coil power; two windings: winding 2's current,
    duty and voltage; ``thermal``: then the winding temperature (:data:`~.records.THERMAL_OUTPUT_ROWS`)."""
    p = s.plant
    out[1], out[2], out[3], out[4] = s.z, s.v, s.i, reference
    out[5], out[6] = s.w_applied, coil_voltage(p, s.w_applied)
    out[7] = coil_power(s, two)
    if two:
        out[8], out[9], out[10] = s.i2, s.w2_applied, coil_voltage(p, s.w2_applied)
    if thermal:
        out[11 if two else 8] = s.temperature


@jit(inline="always")
def coil_power(s, two):
    """The driven windings' ohmic loss [W] at member ``s``'s state: ``R1(T) i^2`` (and
    ``R2(T) i2^2`` for the two-coil plant's second winding; not the eddy loop's, a loss in the
    core), the resistances as the plant's (``physics.model.resistances``)."""
    R1, R2 = resistances(s.plant, s.temperature)
    return R1 * s.i * s.i + (R2 * s.i2 * s.i2 if two else 0.0)


@jit
def start_member(s, refs, task, obs, extended):
    """Start the episode ``s.episode``: the plant, the state, the first reading and the first
    observation (written into ``obs``)."""
    e = s.episode
    s.plant = e.plant
    s.z, s.v, s.i = e.z0, e.v0, e.i0
    s.t = 0
    s.integral = 0.0
    # the drive's level nearest the holding duty: what it applied before the start (a delay
    # applies it over the first period)
    s.w_prev = s.w_pending = s.w_applied = command(e.w0, task)
    s.rng = e.seed
    s.reference = refs[0]
    s.reference_voltage = curve(s.reference, task)
    s.rng, n_gap, n_current = normal_pair(s.rng)
    if extended is not None:
        s.i2, s.temperature = e.i2_0, e.T0
        s.w2_prev = s.w2_pending = s.w2_applied = command(e.w2_0, task)
    if extended is not None and (task.lag_on or task.ambient_on):
        start_light(s, s.z, e, task)
        V = read_first_gap(s, e, task, n_gap)
    else:
        V = read_gap(s.z, e, task, n_gap)
    s.V_prev = V  # no earlier reading: the first observation repeats it
    two = extended is not None and task.inputs == 2
    i_meas, i2_meas = read_currents(s, e, task, n_current, two)
    observe(s, task, V, i_meas, s.w_prev, obs, i2_meas, s.w2_prev, two)


@jit
def _first_bad_action(actions):
    """Index of the first action that is not finite, or -1 (a flat array: ``inputs`` per
    member)."""
    for k in range(actions.shape[0]):
        if not math.isfinite(actions[k]):
            return k
    return -1


@jit
def _autoreset(members, refs, tasks, flags, pool, pool_refs, cursor, obs, extended):
    """The batch loops' last stage: :func:`restart_members` for the members whose episode
    ended (SAME_STEP: ``task.same_step_reset``); returns how many ended."""
    n_done = _count_done(flags)
    if n_done and tasks[0].same_step_reset:
        restart_members(members, refs, tasks, flags, pool, pool_refs, cursor, obs, np.int64(0), extended)
    return n_done


@jit
def _count_done(flags):
    n = 0
    for k in range(flags.shape[1]):
        n += flags[0, k] or flags[1, k]
    return n


@jit(inline="always")
def _step_member(k, members, refs, actions, tasks, disturbances, obs, out, flags, final_obs, extended):
    """:func:`member_step` of member ``k`` into its rows of the batch outputs, its observation
    also into ``final_obs`` (the episode's last one, should the step end it); a member whose
    episode was started for this step (``starting``: a NEXT_STEP autoreset) is not stepped (its
    observation row is the start's already, its outputs :func:`start_outputs`' after the loop,
    which keeps this branch out of the SAME_STEP loop's way: docs/experiments.md)."""
    if members[k].starting:  # its outputs: start_outputs, after the loop
        flags[0, k], flags[1, k] = False, False
        return
    flags[0, k], flags[1, k] = member_step(members[k], refs[k], actions, k, tasks[0], disturbances, obs[k], out[:, k],
                                           extended)
    for j in range(obs.shape[1]):
        final_obs[k, j] = obs[k, j]


@jit
def start_outputs(members, tasks, out, extended):
    """The output columns of the members whose episode the step only started (``starting``,
    cleared here): reward 0, the step info entries at the start (gap, velocity, currents,
    reference, duties, voltages, coil power, temperature)."""
    two = extended is not None and tasks[0].inputs == 2
    thermal = extended is not None and tasks[0].thermal_on
    for k in range(members.shape[0]):
        s = members[k]
        if s.starting:
            s.starting = False
            out[0, k] = 0.0
            write_outputs(s, s.reference, two, thermal, out[:, k])


@jit
def step_one(members, refs, actions, tasks, disturbances, obs, out, extended):
    """:func:`member_step` of the batch of one (the single env, whose action is checked
    already): ``obs`` its observation (obs_dim,), ``out`` its output column (rows, 1); returns
    ``(terminated, truncated)``."""
    # member 0 as an int64 (a literal 0 would compile a member step of its own)
    return member_step(members[0], refs[0], actions, np.int64(0), tasks[0], disturbances, obs, out[:, 0], extended)


@jit
def step_members(members, refs, actions, tasks, disturbances, obs, out, flags, pool, pool_refs, cursor, final_obs, extended):
    """The batched env's step: :func:`member_step` for every member into the outputs ``obs``
    (n, obs_dim), ``out`` (rows, n) and ``flags`` (2, n: terminated, truncated), their
    observations also into ``final_obs`` (n, obs_dim). With ``task.same_step_reset`` (the
    SAME_STEP autoreset) the autoreset follows in the same call (:func:`restart_members`: each member
    whose episode ended starts the pool's next one, ``pool[cursor[0]]`` on, until the pool runs
    out), so ``final_obs`` keeps the ended episodes' last observations. Else (NEXT_STEP) the
    members started before the call are not stepped (:func:`_step_member`). Returns
    the number of members whose episode ended, or ``-1 - k`` (and steps nothing) if entry
    ``k`` of the flat ``actions`` (``inputs`` per member) is not finite. ``tasks`` is the
    one-element task record array."""
    bad = _first_bad_action(actions)
    if bad >= 0:
        return -1 - bad
    for k in range(members.shape[0]):
        _step_member(k, members, refs, actions, tasks, disturbances, obs, out, flags, final_obs, extended)
    return _autoreset(members, refs, tasks, flags, pool, pool_refs, cursor, obs, extended)


@jit(parallel=True)
def step_members_parallel(members, refs, actions, tasks, disturbances, obs, out, flags, pool, pool_refs, cursor, final_obs,
                          extended):
    """:func:`step_members` with the members' steps shared among threads (large batches); the
    autoreset takes the pool's episodes in member order, as the serial loop does."""
    bad = _first_bad_action(actions)
    if bad >= 0:
        return -1 - bad
    for k in prange(members.shape[0]):
        # prange's index is unsigned: as a signed one, the serial loop's compiled member step serves
        _step_member(np.int64(k), members, refs, actions, tasks, disturbances, obs, out, flags, final_obs, extended)
    return _autoreset(members, refs, tasks, flags, pool, pool_refs, cursor, obs, extended)


@jit
def start_members(members, refs, tasks, obs, extended):
    """:func:`start_member` for every member (their ``episode`` set) into ``obs``."""
    for k in range(members.shape[0]):
        start_member(members[k], refs[k], tasks[0], obs[k], extended)


@jit
def restart_members(members, refs, tasks, flags, pool, pool_refs, cursor, obs, first, extended):
    """The batched env's autoreset: from member ``first`` on, each member whose episode ended
    (``flags``) takes the next episode of the pool (``pool[cursor[0]]``, in member order) and
    starts it, its row of ``obs`` becoming the new episode's first observation; stops where the
    pool runs out (the env refills it and calls again from that member)."""
    for k in range(first, members.shape[0]):
        if flags[0, k] or flags[1, k]:
            j = cursor[0]
            if j == pool.shape[0]:
                return
            cursor[0] = j + 1
            members[k].episode = pool[j]
            for segment in range(refs.shape[1]):  # element by element: a slice copy compiles numba's
                refs[k, segment] = pool_refs[j, segment]  # shape-mismatch error formatting
            start_member(members[k], refs[k], tasks[0], obs[k], extended)
