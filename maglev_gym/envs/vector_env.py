"""MagLev-v0 as a native batched env: the compiled member step looped over ``N`` members."""

from __future__ import annotations

import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._jit import compiled_for, start_threads, threads_usable
from ..checks import check_action_array
from .core import MagLevCore, check_seed
from .step import restart_members, start_outputs, step_members, step_members_parallel

__all__ = ["MagLevVectorEnv", "PARALLEL_MIN_ENVS"]

#: From this many members on, the step's loop is shared among numba's threads (below it, the
#: threads' start-up costs about what they save; the measurements: docs/experiments.md).
PARALLEL_MIN_ENVS = 32
#: Every this many steps a threaded env times :data:`PROBE_STEPS` steps of each loop (the same
#: results; the first comparison at its first step) and runs the quicker until the next comparison.
#: Where other processes keep the cores busy, numba's OpenMP threads spin while the thread they
#: wait for is not scheduled, and a threaded step waits out a scheduler time slice (two orders of
#: magnitude slower than the serial loop: docs/experiments.md has the measurements).
PROBE_EVERY = 1000
PROBE_STEPS = 3
#: After a comparison the serial loop wins, the next one comes twice as many steps later, up to
#: this many: under a load that stays, each comparison's threaded step stalls (8 ms at 64
#: members, 320 serial steps), and one every 1000 steps doubled the time of a 64-member env.
PROBE_EVERY_MAX = 8 * PROBE_EVERY
#: A comparison's threaded step this many times slower than the serial step before it ends the
#: comparison for the serial loop (a stall is ~250x at 64 members; the threads' wake-up after a
#: stretch of serial steps, which the medians of a full comparison leave out, up to ~5x). Not in
#: the env's first comparison: its first threaded step can be the process's first parallel
#: loop, which starts OpenMP's threads (0.25-0.8 ms, 10-30x a 64-member serial step on 2-8
#: threads), a start-up its medians leave out too.
PROBE_STALL_FACTOR = 10
#: Between comparisons a threaded env adds up its steps' times; once they pass this many times
#: what as many serial steps took in the last comparison (their median), it runs the serial loop
#: until the next comparison: load that comes after a comparison found the threads quicker.
WATCH_MARGIN = 1.3



def _check_autoreset_mode(mode: Any) -> AutoresetMode:
    """``mode`` as an :class:`~gymnasium.vector.AutoresetMode` the native env runs: SAME_STEP
    or NEXT_STEP (or their values, ``"SameStep"``, ``"NextStep"``)."""
    allowed = (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP)
    try:
        checked = mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
    except (ValueError, TypeError):
        checked = None
    if checked not in allowed:
        raise ValueError(f"autoreset_mode must be one of {[m.value for m in allowed]} (AutoresetMode.SAME_STEP or "
                         f"NEXT_STEP), got {mode!r}")
    return checked


def _with_masks(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """``info`` with Gymnasium's vector-info mask ``"_key"`` beside each entry (``mask``: every
    member has it), nested dicts masked likewise, as the sync and async vector envs give them."""
    masked: dict[str, Any] = {}
    for key, value in info.items():
        masked[key] = _with_masks(value, mask) if isinstance(value, dict) else value
        masked["_" + key] = mask
    return masked


class MagLevVectorEnv(MagLevCore, VectorEnv):
    """``num_envs`` independent MagLev-v0 members simulated together (see :class:`MagLevEnv`).

    Same keyword arguments, spaces (batched), reward, termination and randomisation as the
    single env; every member samples its own plant, sensor errors, reference and start state
    at each of its resets. ``metadata["autoreset_mode"] = AutoresetMode.SAME_STEP``: on the
    step a member's episode ends, the returned observation is already its reset one; the last
    one is in ``info["final_obs"]`` (an ``(N, obs_dim)`` array, valid where
    ``info["_final_obs"]``), and ``info["final_info"]`` holds that step's info entries (masked by
    ``info["_final_info"]``, the same mask). The
    step ``info`` entries (``gap``, ``velocity``, ``current``, ``reference``, ``duty``,
    ``voltage``, ``power``: ``(N,)`` arrays; the two-coil env adds winding 2's, the ``thermal``
    effect the winding ``temperature`` [C]) describe the
    state the step reached, before any reset; each has its Gymnasium mask ``"_key"`` (all
    ``True``: every member has every entry; one read-only array), as have the reset info's
    entries.
    ``autoreset_mode=AutoresetMode.NEXT_STEP`` (or ``"NextStep"``; Gymnasium's vector
    observation wrappers take no other): the step that ends an episode returns its last
    observation and no ``final_obs``; the member's next step ignores its action and starts
    the next episode (its reward 0, both flags ``False``, its info entries the start's).
    ``sampled_params`` is the current per-member :class:`~maglev_gym.physics.PlantParams`.

    Randomness: one generator (``reset(seed=...)``). Members' episodes come from the shared
    sampler through an episode pool (``max(256, N)`` episodes drawn after ``reset(seed=...)``
    empties it, twice the last block at each refill up to ``max(4096, N)``, fewer for a steps profile of more than 256
    segments: :data:`~maglev_gym.envs.core.BLOCK_REFERENCES`; handed out in order: ``N`` at a reset, ``k``
    at an autoreset of ``k`` members), each with the seed of its own noise generator (:mod:`maglev_gym.rng`), so
    with ``num_envs=1`` the trajectory equals the single env's for the same seed and actions.
    ``actions`` may have shape ``(N, 1)`` or ``(N,)``.

    The step runs :func:`maglev_gym.envs.step.member_step` over the members in one compiled
    loop (shared between threads from :data:`PARALLEL_MIN_ENVS` members on), and in the same
    compiled call the SAME_STEP autoreset starts the finished members' next episodes.
    """

    # render_fps: the default control period's step rate; each instance's is its own (1 / dt)
    metadata = {"render_modes": ["rgb_array"], "render_fps": 500, "autoreset_mode": AutoresetMode.SAME_STEP}
    BATCHED = True

    def __init__(self, num_envs: int = 1, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        mode = _check_autoreset_mode(autoreset_mode)
        self._setup(kwargs, num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self._same_step = mode == AutoresetMode.SAME_STEP
        self._task["same_step_reset"] = self._same_step
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.num_envs = n = int(num_envs)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._renderer: Any = None
        self._parallel = n >= PARALLEL_MIN_ENVS
        if self._parallel:
            start_threads()
        self._serial_code: Any = None  # the serial loop's, where the threads cannot run (:func:`threads_usable`) or are slower
        self._steps = 0  # steps since the make: the loop comparisons' clock (:meth:`_run_loop`)
        self._next_probe = 0  # the step the next comparison starts at
        self._probe_every = PROBE_EVERY  # steps from one comparison to the next (longer while the serial loop wins)
        self._probe_seconds: dict[bool, list[float]] = {True: [], False: []}  # threaded?: step times
        self._threaded = True  # the loop the last comparison chose (or the watch, the serial one)
        self._serial_seconds = 0.0  # the last comparison's median serial step
        self._watched = [0, 0.0]  # threaded steps since the last comparison, and their seconds
        self._info_rows = tuple(enumerate(self._info_keys, 1))  # (row of the step's outputs, info key)
        # every member has every info entry at every step: Gymnasium's "_key" masks, all True
        self._all_members = np.ones(n, np.bool_)
        self._all_members.flags.writeable = False  # one array shared by the masks of every step
        self._info_masks = dict.fromkeys(self._mask_keys, self._all_members)
        self._obs_shape = self.observation_space.shape
        self._out_shape = (len(self._output_rows), n)
        self._actions = np.zeros((n, self._inputs))  # the step's actions as the compiled step reads them
        # NEXT_STEP: the members whose episode ended at the last step (row 0; restart_members'
        # flags), started at the next one; SAME_STEP: none, ever
        self._pending = np.zeros((2, n), np.bool_)
        self._bind_views()

    def __getstate__(self) -> dict[str, Any]:
        return {**super().__getstate__(), "_serial_code": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        self._all_members.flags.writeable = False  # pickle does not keep the flag
        if self._parallel:
            start_threads()  # a copy unpickled in a fresh process

    def _bind_views(self) -> None:
        """The action buffer flat (``inputs`` per member), as the compiled step indexes it."""
        self._actions_flat = self._actions.reshape(-1)
        self._starting = self._pending[0]  # the members the step starts instead of stepping (NEXT_STEP)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start every member's episode: ``(obs, info)``, ``obs`` of shape ``(N, obs_dim)``.
        ``seed`` and ``options`` as :meth:`MagLevEnv.reset`'s, an option one value for every
        member or one per member (``state``: a row per member); ``info``'s entries a row per
        member, each with its ``"_key"`` mask."""
        seed = check_seed(seed)
        super().reset(seed=seed)
        obs = self._start_all(self.np_random, seed is not None or not self._started, options)
        self._pending[:] = False
        return obs, _with_masks(self._reset_info(), self._all_members)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One control period of every member, ``actions`` of shape ``(N, 1)`` or ``(N,)`` (two
        coils ``(N, 2)``): ``(obs, rewards, terminations, truncations, info)``, arrays of ``N``
        rows; ``info`` and the autoreset as the class docstring says."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        n, k = self.num_envs, self._inputs
        if type(actions) is not np.ndarray or actions.dtype.kind != "f":  # the usual is a float array
            actions = check_action_array("actions", actions, f"({n}, {k})")
        if actions.shape == (n, k):
            self._actions[...] = actions  # into the step's float64 buffer: one copy, no new array
        elif k == 1 and actions.shape == (n,):
            self._actions_flat[...] = actions
        else:
            raise ValueError(f"actions must have shape ({n}, {k})" + (f" or ({n},)" if k == 1 else "") + f", got shape {actions.shape}")
        obs, final_obs = np.empty(self._obs_shape, np.float32), np.empty(self._obs_shape, np.float32)
        out, flags = np.empty(self._out_shape), np.empty((2, n), np.bool_)
        pool = self._pool
        started = self._starting
        if not self._same_step and started.any():  # NEXT_STEP: last step's ended members start now, not stepped
            self._actions[started] = 0.0  # their actions are ignored, a NaN too (Gymnasium's sync env's reset step)
            if not np.isfinite(self._actions_flat).all():  # refused before any member starts
                self._refuse_action(int(np.flatnonzero(~np.isfinite(self._actions_flat))[0]))
            pool.reserve(self.np_random, int(started.sum()))
            restart_members(self._members, self._refs, self._task, self._pending, pool.episodes, pool.references,
                            pool.cursor, obs, 0, self._extended)
            self._members["starting"] = started
        taken = int(pool.cursor[0])
        args = (self._members, self._refs, self._actions_flat, self._task, self._disturbances, obs, out, flags, pool.episodes,
                pool.references, pool.cursor, final_obs, self._extended)
        if self._step_code is None:
            self._step_code = compiled_for(step_members_parallel if self._parallel else step_members, *args)
        n_done = self._run_loop(args) if self._parallel else self._step_code(*args)
        if n_done < 0:
            self._refuse_action(-1 - n_done)
        reward, terminated, truncated = out[0], flags[0], flags[1]
        info: dict[str, Any] = {key: out[row] for row, key in self._info_rows}
        info.update(self._info_masks)
        if not self._same_step:
            if started.any():
                start_outputs(self._members, self._task, out, self._extended)
            np.logical_or(terminated, truncated, out=started)
            return obs, reward, terminated, truncated, info
        if n_done:
            done = terminated | truncated
            restarted = int(pool.cursor[0]) - taken
            if restarted < n_done:  # the pool ran out: refill it, and the autoreset goes on
                pool.reserve(self.np_random, n_done - restarted)
                restart_members(self._members, self._refs, self._task, flags, pool.episodes, pool.references, pool.cursor,
                                obs, int(np.flatnonzero(done)[restarted]), self._extended)
            final_info = dict(info)
            final_info.update(dict.fromkeys(self._mask_keys, done))
            info["final_obs"] = final_obs
            info["_final_obs"] = done
            info["final_info"] = final_info
            info["_final_info"] = done
        return obs, reward, terminated, truncated, info

    def _run_loop(self, args: tuple) -> int:
        """The threaded or the serial member loop on ``args``: the serial one where the threads
        cannot run (:func:`~maglev_gym._jit.threads_usable`), else the one the last comparison
        found quicker. A comparison (from the first step, every :data:`PROBE_EVERY` steps, up to
        :data:`PROBE_EVERY_MAX` while the serial loop wins) alternates :data:`PROBE_STEPS` steps
        of each, serial first, timed, and picks the lower median; a threaded step
        :data:`PROBE_STALL_FACTOR` times slower than the serial one before ends it early (from the
        second comparison on). Between comparisons the threaded loop's steps are timed too
        (:data:`WATCH_MARGIN`)."""
        if self._serial_code is None:
            self._serial_code = compiled_for(step_members, *args)
        if not threads_usable():
            return self._serial_code(*args)
        step = self._steps
        self._steps += 1
        if step >= self._next_probe + 2 * PROBE_STEPS or step < self._next_probe:
            if not self._threaded:
                return self._serial_code(*args)
            started = time.perf_counter()
            n_done = self._step_code(*args)
            watched = self._watched
            watched[0] += 1
            watched[1] += time.perf_counter() - started
            if watched[1] > WATCH_MARGIN * watched[0] * self._serial_seconds:
                self._threaded = False  # stalled since the comparison: serial until the next one
            return n_done
        threaded = (step - self._next_probe) % 2 == 1
        started = time.perf_counter()
        n_done = (self._step_code if threaded else self._serial_code)(*args)
        times = self._probe_seconds
        times[threaded].append(time.perf_counter() - started)
        stalled = threaded and self._next_probe > 0 and times[True][-1] > PROBE_STALL_FACTOR * times[False][-1]
        if stalled or len(times[True]) == PROBE_STEPS:
            self._threaded = not stalled and statistics.median(times[True]) <= statistics.median(times[False])
            self._serial_seconds = statistics.median(times[False])
            self._watched = [0, 0.0]
            self._probe_every = PROBE_EVERY if self._threaded else min(2 * self._probe_every, PROBE_EVERY_MAX)
            self._next_probe += self._probe_every
            times[True].clear()
            times[False].clear()
        return n_done

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One frame per member in ``render_mode="rgb_array"`` (each ``(500, 400, 3)`` uint8,
        600 kB: a 256-member env draws 150 MB a call), as Gymnasium's vector envs return them
        (its vector ``HumanRendering`` and ``RecordVideo`` tile them); a warning and ``None``
        without a render mode."""
        return tuple(self._frame(k) for k in range(self.num_envs)) if self._can_render() else None

    def _refuse_action(self, flat_index: int) -> None:
        """Raise for the action at ``flat_index`` of the flat action buffer, not finite."""
        j = flat_index // self._inputs
        got = self._actions[j] if self._inputs > 1 else self._actions_flat[j]
        raise ValueError(f"actions must be finite (no NaN or inf); member {j} got {got!r}")

    def close(self, **kwargs: Any) -> None:
        self._close_renderer()
        super().close(**kwargs)
