"""MagLev-v0 as a native batched env: one RK4 over arrays of ``N`` members."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..physics.dynamics import fast_clip, rk4, update_members
from ..randomization import fast_params
from ..sensors import ARRAY
from .core import MagLevCore, NoiseTable, integrate, reward, terminated

__all__ = ["MagLevVectorEnv"]

def _aligned(n: int) -> np.ndarray:
    """An uninitialised float64 array of ``n`` entries whose data is 64-byte aligned."""
    buf = np.empty(n + 8)
    k = (-buf.ctypes.data % 64) // 8
    return buf[k : k + n]


#: the observation dtype as a dtype object (numpy converts a type object on every call)
_F32 = np.dtype(np.float32)

#: final_info's mask entries ("_" + each step info key)
_MASK_KEYS = ("_gap", "_velocity", "_current", "_reference", "_duty", "_voltage")


class MagLevVectorEnv(MagLevCore, VectorEnv):
    """``num_envs`` independent MagLev-v0 members simulated together (see :class:`MagLevEnv`).

    Same keyword arguments, spaces (batched), reward, termination and randomisation as the
    single env; every member samples its own plant, sensor errors, reference and start state
    at each of its resets. ``metadata["autoreset_mode"] = AutoresetMode.SAME_STEP``: on the
    step a member's episode ends, the returned observation is already its reset one; the last
    one is in ``info["final_obs"]`` (an ``(N, obs_dim)`` array, valid where
    ``info["_final_obs"]``), and ``info["final_info"]`` holds that step's info entries. The
    step ``info`` entries (``gap``, ``velocity``, ``current``, ``reference``, ``duty``,
    ``voltage``: ``(N,)`` arrays) describe the state the step reached, before any reset.
    ``sampled_params`` is the current per-member :class:`~maglev_gym.physics.PlantParams`.

    Randomness: one generator (``reset(seed=...)``). Members' episodes come from the shared
    sampler through an episode pool (``max(256, N)`` episodes per sampler call, handed out in
    order: ``N`` at a reset, ``k`` at an autoreset of ``k`` members; ``reset(seed=...)``
    empties it) and sensor noise from a seeded table (:class:`~.core.NoiseTable`), so with
    ``num_envs=1`` the trajectory equals the single env's for the same seed and actions.
    ``actions`` may have shape ``(N, 1)`` or ``(N,)``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self._setup(kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.num_envs = n = int(num_envs)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._noise = NoiseTable(n)
        self._pool = self._pool_for(n)
        self._started = False
        self._delay = self.drive.delay_steps == 1
        self._renderer: Any = None
        # episode steps as (steps since reset()) - (that count at the member's episode start):
        # no per-member counter to advance each step
        self._steps = 0
        self._start = np.zeros(n, dtype=np.int64)
        self._uses_t = bool(self._force_dist or self._mass_dist or self._segments > 1)
        # Scratch for the step's array-array operands whose results are not returned, 64-byte
        # aligned: numpy's add/subtract/multiply of two arrays run about twice as fast into an
        # aligned output (its AVX-512 loops), and a fresh array is 16-byte aligned only.
        self._err, self._dw, self._noise_buf = _aligned(n), _aligned(n), _aligned(2 * n)
        self._bind()  # the models' inner-loop functions with their constants bound
        # the step's scalar constants as 0-d arrays: cheaper ufunc operands than Python floats
        self._c = SimpleNamespace(reward=tuple(np.array(x) for x in self._reward_c), int_k=np.array(self._int_k),
                                  inv_vr=np.array(self._inv_vr), inv_ir=np.array(self._inv_ir),
                                  two=np.array(2.0), one=np.array(1.0), neg_one=np.array(-1.0),
                                  err_k=np.array(self._err_k), z_max=np.array(self.z_max))

    # -- reset ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an int or None (one generator drives all members), got {seed!r}")
        super().reset(seed=seed)
        n = self.num_envs
        rng = self.np_random
        fresh = seed is not None or self._noise.table is None
        if fresh:
            self._pool.clear()
        T = self._pool.take(rng, n)
        if fresh:
            self._noise.refill(rng)
        if options:
            T = T.copy()
            self._apply_options(T, options)
        seg = self._segments
        # Per-member values that an autoreset writes row by row from the episode table (row
        # scatters cost less than 2-d ones): the plant (sampled_params's fields) and the member
        # rows of _layout (noise scales, k0, k1, reference voltage).
        self._plant = {name: T[k].copy() for k, name in enumerate(self._plant_names)}
        self._set_member_rows(T[self._member_rows_slice].copy())
        if seg > 1:
            self._refs = T[self._row_ref : self._row_ref + seg].copy()
            self._vrefs = T[self._row_vref : self._row_vref + seg].copy()
        self._r = T[self._row_ref].copy()
        self._z, self._v, self._i = T[self._row_z].copy(), T[self._row_v].copy(), T[self._row_i].copy()
        w0 = T[self._row_w]
        self._wprev, self._wpend, self._wapp = w0.copy(), w0.copy(), w0.copy()
        self._steps = 0
        self._start = np.zeros(n, dtype=np.int64)
        self._integ = np.zeros(n)
        self._mass_on = np.ones(n)
        self._V = T[self._row_meas_v].copy()  # state mode's previous reading (sensor mode: _carry)
        o = self._row_obs
        # sensor mode: the observation rows a step carries over (float32, as returned): the
        # previous reading and the episode's reference rows (constant between segment changes)
        self._carry = T[[o, o + 3, o + 4]].astype(np.float32) if self._sensor_obs else None
        self._rebuild_params()
        self._started = True
        obs = np.ascontiguousarray(T[o : self._row_derived].T, dtype=np.float32)
        info = {
            "params": {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.sampled_params.as_dict().items()},
            "sensor": {"gain": T[self._row_gain].copy(), "offset": T[self._row_offset].copy(),
                       "noise_v": T[self._row_sig_v].copy(), "noise_i": self._sig_i.copy()},
            "reference": self._r.copy(),
            "state": np.stack([self._z, self._v, self._i]),
        }
        return obs, info

    def _set_member_rows(self, member: np.ndarray) -> None:
        """The per-member rows (ks, sig_i, k0, k1, reference voltage) as views of one array."""
        self._noise_k = member[:2].reshape(-1)  # ks then sig_i: one multiply draws both channels
        self._ks, self._sig_i, self._k0, self._k1, self._vref = self._member_rows = list(member)

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        # pickling copies views as separate arrays: the member rows are one array's views again
        # (an autoreset writes them, the step's noise reads them through _noise_k), and the
        # scratch is aligned again
        if self._started:
            self._set_member_rows(np.stack(self._member_rows))
        n = self.num_envs
        self._err, self._dw, self._noise_buf = _aligned(n), _aligned(n), _aligned(2 * n)

    def _rebuild_params(self) -> None:
        values = dict(self._plant)
        if self._mass_dist:
            values["m"] = self._plant["m"] * self._mass_on
        self.sampled_params = fast_params(self.params, values)
        self._E = self._plant["E"]

    # -- step -------------------------------------------------------------------------------
    def _check_actions(self, actions: Any) -> np.ndarray:
        n = self.num_envs
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"actions must be a number array of shape ({n}, 1), got {actions!r}") from None
        if a.shape == (n, 1):
            a = a[:, 0]
        elif a.shape != (n,):
            raise ValueError(f"actions must have shape ({n}, 1) or ({n},), got shape {a.shape}")
        # a finite sum means finite entries (one pass, not two); an overflowing sum of finite
        # entries takes the exact test
        if not math.isfinite(np.add.reduce(a)) and not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a))
            raise ValueError(f"actions must be finite (no NaN or inf); members {bad[:10].tolist()} got {a[bad[:10]].tolist()}")
        return a

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        w = self._command(self._check_actions(actions))
        if self._delay:
            wa = self._wpend
            self._wpend = w
        else:
            wa = w
        t = self._steps - self._start if self._uses_t else None  # the members' episode steps
        force = self._force(t) if self._force_dist else None
        if self._mass_dist:
            f = self._mass_factor(t)
            if np.any(f != self._mass_on):
                self._mass_on = f
                self._rebuild_params()
        u = self._E * wa
        z, v, i = rk4(self.sampled_params, self._z, self._v, self._i, u, self.dt, self.substeps, np, force)
        n = self.num_envs
        o = self._noise.offset(self.np_random)
        tab = self._noise.table
        r_used = self._r
        c = self._c
        rew = reward(np.subtract(z, r_used, out=self._err), np.subtract(w, self._wprev, out=self._dw), c.reward, ARRAY)
        self._steps = steps = self._steps + 1
        if self._segments > 1:
            t = t + 1
            seg = t // self._seg_steps
            change = ((t % self._seg_steps == 0) & (seg < self._segments)).nonzero()[0]
            if change.size:
                self._r = self._r.copy()
                self._r[change] = self._refs[seg[change], change]
                self._vref[change] = self._vrefs[seg[change], change]
                if self._carry is not None:  # the reference rows of _obs_cols
                    self._carry[1, change] = self._r[change] * self._ref_k - 1.0
                    self._carry[2, change] = self._vref[change] * self._inv_vr
        noise = np.multiply(tab[o : o + 2 * n], self._noise_k, out=self._noise_buf)  # sensor, then current
        V = self._read_v(z, self._k0, self._k1, noise[:n])  # noqa: N806
        im = self._measure_i(i, noise[n:])
        integ = integrate(self._integ, V, self._vref, c.int_k, ARRAY, self._int_band)
        # built component-major (contiguous row writes), returned as its (N, obs_dim) transpose
        obs_t = np.empty((len(self.obs_names), n), _F32)
        carry = self._carry
        if carry is not None:
            # MagLevCore._obs_cols's sensor-mode rows, those that do not change from step to
            # step (previous reading, reference rows) copied from the carried float32 rows
            obs_t[0] = V * c.inv_vr
            obs_t[1] = carry[0]
            obs_t[2] = im * c.inv_ir
            obs_t[3:5] = carry[1:3]
            obs_t[5] = c.two * w - c.one
            obs_t[6] = integ
            e = np.subtract(self._vref, V, out=self._err)  # sensor_error, clipped to +-1
            e *= c.err_k
            obs_t[7] = fast_clip(e, c.neg_one, c.one, out=e)
        else:
            for k, col in enumerate(self._obs_cols(V, self._V, im, self._r, self._vref, w, integ, z, v, i, ARRAY)):
                obs_t[k] = col
            self._V = V
        obs = obs_t.T
        self._z, self._v, self._i = z, v, i
        self._integ, self._wprev, self._wapp = integ, w, wa
        term = terminated(z, c.z_max)
        trunc = self._start <= steps - self.max_steps  # episode step >= max_steps
        info: dict[str, Any] = {"gap": z, "velocity": v, "current": i, "reference": r_used, "duty": wa, "voltage": u}
        done = term | trunc
        idx = done.nonzero()[0]  # (np.flatnonzero's wrapper costs a microsecond more)
        if idx.size:
            final_info = dict(info)
            final_info.update(dict.fromkeys(_MASK_KEYS, done))
            info["final_obs"] = obs_t.copy().T  # the contiguous buffer's copy (a fast copy)
            info["_final_obs"] = done
            info["final_info"] = final_info
            self._autoreset(idx, obs_t)
        if carry is not None:  # the next step's previous reading (a reset member's first one)
            carry[0] = obs_t[0]
        return obs, rew, term, trunc, info

    def _autoreset(self, idx: np.ndarray, obs_t: np.ndarray) -> None:
        """Start new episodes for members ``idx`` (in place; ``obs_t``'s columns ``idx``, the
        component-major observation, become reset ones)."""
        T = self._pool.take(self.np_random, idx.size)
        for target, row in zip(self._plant.values(), T, strict=False):  # sampled_params's fields
            target[idx] = row
        if not self._mass_dist:  # (else sampled_params.m is plant m times the mass factor: rebuilt below)
            update_members(self.sampled_params, idx, (self._h2, self._derived_pos, T[self._row_derived :]))
        for target, row in zip(self._member_rows, T[self._member_rows_slice], strict=True):
            target[idx] = row
        seg = self._segments
        if seg > 1:
            self._refs[:, idx] = T[self._row_ref : self._row_ref + seg]
            self._vrefs[:, idx] = T[self._row_vref : self._row_vref + seg]
        # Arrays this step's info holds (gap, velocity, current, reference, duty) are copied
        # before the reset values go in; the step's fresh arrays that info does not hold (the
        # integral, the new command) and the member rows (_vref) are written in place.
        z, v, i, r = self._z.copy(), self._v.copy(), self._i.copy(), self._r.copy()
        z[idx] = T[self._row_z]
        v[idx] = T[self._row_v]
        i[idx] = T[self._row_i]
        r[idx] = T[self._row_ref]
        self._z, self._v, self._i, self._r = z, v, i, r
        w0 = T[self._row_w]
        if self._delay:  # the new command is _wprev and _wpend (not in info), _wapp is info's duty
            self._wprev[idx] = w0
            self._wapp = self._wapp.copy()
            self._wapp[idx] = w0
        else:  # one array, info's duty: _wprev and _wapp (_wpend is not used without the delay)
            self._wprev = self._wprev.copy()
            self._wprev[idx] = w0
            self._wapp = self._wprev
        self._start[idx] = self._steps
        self._integ[idx] = 0.0
        o = self._row_obs
        obs_t[:, idx] = T[o : self._row_derived]
        if self._carry is not None:  # reference rows: one copy costs less than two scatters
            self._carry[1:3] = obs_t[3:5]
        else:
            self._V[idx] = T[self._row_meas_v]
        if self._mass_dist:
            self._mass_on[idx] = 1.0
            self._rebuild_params()

    # -- rendering --------------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """An ``rgb_array`` frame of member 0."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; use render_mode='rgb_array'")
            return None
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before render()")
        from ..rendering import MagLevRenderer

        if self._renderer is None:
            self._renderer = MagLevRenderer(self.z_max, self.render_mode, self.metadata["render_fps"])
        return self._renderer.draw(gap=float(self._z[0]), reference=float(self._r[0]),
                                   current=float(self._i[0]) / self.current_sensor.i_range, duty=float(self._wapp[0]))

    def close(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close(**kwargs)
