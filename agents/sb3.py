"""Stable-Baselines3 glue: a VecEnv over a native batched Gymnasium env, model loading, run discovery.

* :class:`SB3VecEnvAdapter` presents any ``gymnasium.vector.VectorEnv`` as an SB3 ``VecEnv``
  without splitting it into single envs. ``SAME_STEP`` autoreset (``MagLevVectorEnv``) maps
  directly onto SB3's semantics; ``NEXT_STEP`` and ``DISABLED`` envs are supported when they
  accept ``reset(options={"reset_mask": mask})`` (Gymnasium's ``SyncVectorEnv`` /
  ``AsyncVectorEnv``): the adapter resets the finished members itself on the step they end.
* :func:`make_vec_env_for_sb3` builds one (wrapped in ``VecMonitor`` for episode statistics).
* :func:`load_policy` turns a saved model (+ its ``vecnormalize.pkl``) into a deterministic
  policy callable ``obs (N, obs_dim) -> action (N, act_dim)`` for the evaluation harness.
* :func:`find_runs` lists the run folders ``train.py`` wrote (``logs/<algo>/<env_id>_<n>/``).
"""

from __future__ import annotations

import json
import pickle
import re
import zipfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecFrameStack, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn
from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

from agents.run_files import OBSERVATION_ENV_KEYS, observation_env_kwargs, run_files

__all__ = [
    "ALGOS",
    "OBSERVATION_ENV_KEYS",
    "Run",
    "SB3Policy",
    "SB3VecEnvAdapter",
    "VecFrameStackReset",
    "VecRewardShift",
    "check_reward_shift",
    "terminated_from_infos",
    "check_frame_stack_padding",
    "find_runs",
    "frame_stack",
    "get_algo_class",
    "load_policy",
    "make_vec_env_for_sb3",
    "observation_env_kwargs",
]

#: algorithm names accepted by train.py (lower case, as in rl-baselines3-zoo)
ALGOS = ("a2c", "ddpg", "ppo", "sac", "td3", "tqc")


def get_algo_class(algo: str):
    """The SB3 (or sb3-contrib) class of an algorithm name; ValueError listing the valid ones."""
    name = str(algo).lower()
    if name not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")
    if name == "tqc":
        from sb3_contrib import TQC

        return TQC
    import stable_baselines3 as sb3

    return getattr(sb3, name.upper())


def ensure_registered(env_id: str) -> None:
    """Import the project's env package so that MagLev ids are registered (no-op otherwise)."""
    if env_id in gym.registry:
        return
    if env_id.startswith("MagLev") or ":" not in env_id:
        try:
            import maglev_gym  # noqa: F401  (registers MagLev-v0 on import)
            import maglev_gym.envs  # noqa: F401
        except ImportError:
            pass


# --------------------------------------------------------------------------------------
# the adapter
# --------------------------------------------------------------------------------------


def _member(value: Any, i: int, n: int) -> Any:
    """Entry ``i`` of a batched info value (array of length n, nested dict, or a scalar)."""
    if isinstance(value, dict):
        return _unbatch(value, i, n)
    if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n:
        return value[i]
    if isinstance(value, (list, tuple)) and len(value) == n:
        return value[i]
    return value


def _unbatch(info: dict, i: int, n: int, skip: tuple[str, ...] = ()) -> dict:
    """Member ``i`` of a Gymnasium vector info dict (``key`` arrays masked by ``_key``), without
    the keys in ``skip``."""
    out = {}
    for key, value in info.items():
        if key.startswith("_") or key in skip:
            continue
        mask = info.get("_" + key)
        if mask is not None and isinstance(mask, np.ndarray) and mask.shape == (n,) and not mask[i]:
            continue
        out[key] = _member(value, i, n)
    return out


class SB3VecEnvAdapter(VecEnv):
    """An SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` (one batched env, no per-member copies).

    Semantics are those of SB3's ``DummyVecEnv``: ``reset()`` returns observations only and keeps
    the reset infos in ``reset_infos``; ``step_wait()`` returns ``(obs, rewards, dones, infos)``
    with ``dones = terminated | truncated``, and for each finished member the returned observation
    is already the first of its next episode, ``infos[i]["terminal_observation"]`` is the last
    observation of the one that ended and ``infos[i]["TimeLimit.truncated"]`` is ``truncated and
    not terminated``. Seeds given to :meth:`seed` are used at the next :meth:`reset` (member ``k``
    gets ``seed + k``, Gymnasium's convention for an int seed).

    The per-member info dicts are the hot path, so by default they hold only what SB3 needs: for
    a finished member, the last step's info (``final_info``) plus the two keys above; every other
    member gets an empty dict. ``info_keys`` copies named step-info keys into every member's dict
    (``"all"``: every key, like ``DummyVecEnv``). The raw batched info of the last step is always
    available as :attr:`last_info` (and the batched terminal flags as :attr:`last_terminated`,
    :attr:`last_truncated`), which is how ``agents.callbacks`` reads the metrics cheaply.
    """

    def __init__(self, venv: gym.vector.VectorEnv, info_keys: Sequence[str] | str = ()):
        if not isinstance(venv, gym.vector.VectorEnv):
            raise TypeError(
                f"SB3VecEnvAdapter needs a gymnasium.vector.VectorEnv, got {type(venv).__name__}"
            )
        self.venv = venv
        mode = venv.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self.autoreset_mode = mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
        self._masked_reset = self.autoreset_mode != AutoresetMode.SAME_STEP
        if self._masked_reset and not isinstance(
            venv.unwrapped, (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv)
        ) and not venv.metadata.get("reset_mask", False):
            raise ValueError(
                f"{type(venv.unwrapped).__name__} uses autoreset mode {self.autoreset_mode.value!r} "
                "and does not declare reset(options={'reset_mask': ...}) support; SB3 needs the "
                "next episode's first observation on the step an episode ends. Use an env with "
                "metadata['autoreset_mode'] = AutoresetMode.SAME_STEP, or a SyncVectorEnv "
                "(gymnasium.make_vec(..., vectorization_mode='sync', vector_kwargs="
                "{'autoreset_mode': AutoresetMode.SAME_STEP}))."
            )
        if info_keys == "all":
            self.info_keys: tuple[str, ...] | str = "all"
        else:
            self.info_keys = tuple(info_keys)
        self._actions: np.ndarray | None = None
        self.last_info: dict[str, Any] = {}
        self.last_terminated = np.zeros(venv.num_envs, dtype=bool)
        self.last_truncated = np.zeros(venv.num_envs, dtype=bool)
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self.metadata = dict(venv.metadata)

    # ---- core API ---------------------------------------------------------------------
    def reset(self):
        seeds = self._seeds
        if all(s is None for s in seeds):
            seed = None
        elif isinstance(self.venv.unwrapped, (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv)):
            seed = [None if s is None else int(s) for s in seeds]
        else:
            # a native batched env takes one int and derives the members' streams from it
            seed = int(next(s for s in seeds if s is not None))
        options = self._options[0] if self._options and self._options[0] else None
        obs, info = self.venv.reset(seed=seed, options=dict(options) if options else None)
        n = self.num_envs
        self.reset_infos = [_unbatch(info, i, n) for i in range(n)] if info else [{} for _ in range(n)]
        self.last_info = info
        self.last_terminated = np.zeros(n, dtype=bool)
        self.last_truncated = np.zeros(n, dtype=bool)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        n = self.num_envs
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        dones = terminated | truncated
        self.last_info = info
        self.last_terminated = terminated
        self.last_truncated = truncated
        keys = self.info_keys
        if keys == "all":
            infos = [_unbatch(info, i, n) for i in range(n)]
        elif keys:
            present = [k for k in keys if k in info]
            infos = [{k: _member(info[k], i, n) for k in present} for i in range(n)]
        else:
            infos = [{} for _ in range(n)]
        if dones.any():
            idx = np.flatnonzero(dones)
            if self._masked_reset:
                # NEXT_STEP / DISABLED: obs holds the final observations; reset the finished
                # members now so that SB3 sees the new episode's first observation.
                final_obs = np.array(obs, copy=True)
                step_info = info
                obs, rinfo = self.venv.reset(options={"reset_mask": dones.copy()})
                for i in idx:
                    infos[i].update(_unbatch(step_info, i, n))
                    infos[i]["terminal_observation"] = final_obs[i]
                    self.reset_infos[i] = _unbatch(rinfo, i, n) if rinfo else {}
            else:
                final_obs = info.get("final_obs")
                final_info = info.get("final_info")
                if final_obs is None:
                    raise RuntimeError(
                        "a SAME_STEP vector env ended an episode without info['final_obs']"
                    )
                for i in idx:
                    if final_info is not None:
                        infos[i].update(_unbatch(final_info, i, n))
                    infos[i]["terminal_observation"] = np.asarray(final_obs[i])
                    # (skipped before unbatching: final_info is the nested, costly part)
                    self.reset_infos[i] = _unbatch(info, i, n, skip=("final_obs", "final_info"))
            for i in idx:
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ---- attributes and methods -------------------------------------------------------
    def _is_sync(self) -> bool:
        return isinstance(self.venv.unwrapped, (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute per member. A native batched env holds one value for all members (its own
        attribute, repeated); a Sync/Async env asks its sub-envs."""
        idx = self._get_indices(indices)
        venv = self.venv
        if self._is_sync() and attr_name not in ("render_mode", "metadata"):
            values = venv.get_attr(attr_name)
            return [values[i] for i in idx]
        value = getattr(venv, attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        idx = list(self._get_indices(indices))
        if self._is_sync():
            values = list(self.venv.get_attr(attr_name))
            for i in idx:
                values[i] = value
            self.venv.set_attr(attr_name, values)
            return
        if sorted(idx) != list(range(self.num_envs)):
            raise ValueError(
                f"{type(self.venv).__name__} is one batched env: set_attr({attr_name!r}) applies to "
                "all members, so indices must be None or all of them"
            )
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method. Sync/Async: on each sub-env. Native batched env: once on the batch,
        its result repeated for each requested index."""
        idx = self._get_indices(indices)
        if self._is_sync():
            results = self.venv.call(method_name, *method_args, **method_kwargs)
            return [results[i] for i in idx]
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        idx = self._get_indices(indices)
        if self._is_sync() and hasattr(self.venv.unwrapped, "envs"):
            from stable_baselines3.common.env_util import is_wrapped

            envs = self.venv.unwrapped.envs
            return [is_wrapped(envs[i], wrapper_class) for i in idx]
        return [False for _ in idx]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        if frames is None:
            return [None for _ in range(self.num_envs)]
        if isinstance(frames, np.ndarray) and frames.ndim == 3:
            return [frames]
        return list(frames)

    def render(self, mode: str | None = None):
        frames = self.get_images()
        if len(frames) == 1:
            return frames[0]
        return super().render(mode=mode)


class VecNormalizeActions(VecEnvWrapper):
    """Show SB3 a ``Box(-1, 1)`` action space and map its actions affinely onto the env's
    ``[low, high]`` (``w = low + (a + 1) (high - low) / 2``, clipped to the box).

    SB3's advice for Box actions ("always normalise the action space to [-1, 1]"), and what
    decides PPO here: its unsquashed Gaussian starts at mean 0, which on MagLev's ``[0, 1]``
    duty is the lower bound, so every early action is clipped to ``w = 0``, the ball drops in
    30 steps whatever the policy does, and no gradient says which way to go (0 % success after
    1M steps); around ``a = 0`` -> ``w = 0.5`` the same PPO learns to hold the ball. SAC, TD3 and
    DDPG rescale to ``[-1, 1]`` internally already, so for them this is the identity map.
    """

    def __init__(self, venv: VecEnv):
        space = venv.action_space
        if not isinstance(space, gym.spaces.Box):
            raise ValueError(f"normalize_actions needs a Box action space, got {space}")
        self.low = space.low.astype(np.float64)
        self.high = space.high.astype(np.float64)
        super().__init__(venv, action_space=gym.spaces.Box(-1.0, 1.0, space.shape, np.float32))

    def to_env(self, actions: np.ndarray) -> np.ndarray:
        return unnormalize_actions(actions, self.low, self.high)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.to_env(actions).astype(np.float32))

    def reset(self):
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        return self.venv.step_wait()


def terminated_from_infos(dones: Sequence[bool], infos: Sequence[dict]) -> np.ndarray:
    """``(N,)`` bool: the members whose episode ended by termination, not by a time limit
    (SB3's ``infos[i]["TimeLimit.truncated"]``)."""
    return np.array([bool(d) and not info.get("TimeLimit.truncated", False) for d, info in zip(dones, infos, strict=True)],
                    dtype=bool)


def check_reward_shift(shift: Any, gamma: Any) -> None:
    """``ValueError`` naming the value unless ``shift`` is a finite number and ``gamma`` one in
    ``(0, 1)`` (what :class:`VecRewardShift` needs; train.py checks before any env exists)."""
    for name, value, allowed in (("reward_shift", shift, "a finite number (subtracted from each training reward)"),
                                 ("gamma", gamma, "a finite number in (0, 1)")):
        number = not isinstance(value, bool) and isinstance(value, (int, float))
        if not number or not np.isfinite(value) or (name == "gamma" and not 0.0 < value < 1.0):
            raise ValueError(f"{name}: expected {allowed}, got {value!r}")


class VecRewardShift(VecEnvWrapper):
    """Training rewards shifted by ``-shift``, with the same optimal policy: ``r - shift`` on
    every step, ``r - shift / (1 - gamma)`` on a terminating one (the ball lost; a time limit,
    ``TimeLimit.truncated``, is bootstrapped by SB3 and shifts like any other step), so every
    action value moves by the same ``-shift / (1 - gamma)``.

    Why: MagLev's reward is ~0.97 a step wherever the ball is held, so SAC's action values sit
    near ``0.97 / (1 - gamma)`` (~49 at gamma 0.98) and what separates a 0.11 mm from a 0.12 mm
    gap error is ~0.1 % of them, below what a critic resolves. Around a controller that holds
    every plant (a residual agent) the shifted values are the differences themselves. ``shift``
    a finite number, ``gamma`` in ``(0, 1)``; ``ValueError`` names a bad one.
    """

    def __init__(self, venv: VecEnv, shift: float, gamma: float):
        check_reward_shift(shift, gamma)
        self.shift = float(shift)
        self.terminal_shift = float(shift) / (1.0 - float(gamma))
        super().__init__(venv)

    def reset(self):
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        shifted = rewards - np.where(terminated_from_infos(dones, infos), self.terminal_shift, self.shift)
        return obs, shifted.astype(np.asarray(rewards).dtype, copy=False), dones, infos


class _ResetPaddedStack(StackedObservations):
    """SB3's ``StackedObservations`` for flat Box observations, padded with the episode's first
    observation instead of zeros (Gymnasium's ``FrameStackObservation(padding_type="reset")``)."""

    def reset(self, observation: np.ndarray) -> np.ndarray:
        self.stacked_obs[...] = np.tile(observation, (1, self.n_stack))
        return self.stacked_obs

    def update(self, observations: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]):
        stacked, infos = super().update(observations, dones, infos)  # terminal_observation: SB3's
        ended = np.flatnonzero(dones)
        if ended.size:
            stacked[ended] = np.tile(observations[ended], (1, self.n_stack))
        return stacked, infos


class VecFrameStackReset(VecFrameStack):
    """``VecFrameStack`` (newest frame last) whose stack starts an episode filled with copies of
    its first observation rather than zeros.

    Why: MagLev's reset state is at rest, so copies of the first frame are the true recent past
    (zero velocity); SB3's zero padding shows the policy a jump from 0 to the first sensor
    voltage in the first ``n_stack - 1`` steps, an impossible velocity, exactly when the ball is
    released off its reference. Flat Box observations only (what MagLev-v0 has)."""

    def __init__(self, venv: VecEnv, n_stack: int) -> None:
        space = venv.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"VecFrameStackReset needs a flat Box observation space, got {space}")
        super().__init__(venv, n_stack)
        self.stacked_obs = _ResetPaddedStack(venv.num_envs, n_stack, space)


#: values of the ``frame_stack_padding`` hyperparameter (zero: SB3's VecFrameStack)
FRAME_STACK_PADDINGS = ("zero", "reset")


def check_frame_stack_padding(padding: Any) -> str:
    """``padding`` if it is one of :data:`FRAME_STACK_PADDINGS`, else a ``ValueError`` naming it."""
    if padding not in FRAME_STACK_PADDINGS:
        raise ValueError(f"frame_stack_padding must be one of {list(FRAME_STACK_PADDINGS)}, got {padding!r}")
    return padding


def frame_stack(venv: VecEnv, n_stack: int, padding: str = "zero") -> VecEnv:
    """``venv`` with the last ``n_stack`` observations stacked, padded as ``padding`` says."""
    check_frame_stack_padding(padding)
    return VecFrameStackReset(venv, n_stack) if padding == "reset" else VecFrameStack(venv, n_stack)


def unnormalize_actions(actions: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``[-1, 1]`` actions onto ``[low, high]`` (see :class:`VecNormalizeActions`)."""
    a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    return low + (a + 1.0) * 0.5 * (high - low)


def make_vec_env_for_sb3(
    env_id: str = "MagLev-v0",
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict | None = None,
    monitor: bool = True,
    info_keys: Sequence[str] | str = (),
) -> VecEnv:
    """One batched env for SB3: the id's ``vector_entry_point`` when it has one (MagLev-v0),
    else a ``SyncVectorEnv`` with SAME_STEP autoreset; wrapped in ``VecMonitor`` (episode
    reward/length for SB3's logger) unless ``monitor=False``. ``seed`` applies at the first reset."""
    ensure_registered(env_id)
    env_kwargs = dict(env_kwargs or {})
    spec = gym.spec(env_id)
    if spec.vector_entry_point is not None:
        venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
    else:
        venv = gym.make_vec(
            env_id,
            num_envs=n_envs,
            vectorization_mode="sync",
            vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
            **env_kwargs,
        )
    adapter = SB3VecEnvAdapter(venv, info_keys=info_keys)
    if seed is not None:
        adapter.seed(seed)
        adapter.action_space.seed(seed)
    return VecMonitor(adapter) if monitor else adapter


# --------------------------------------------------------------------------------------
# loading a trained policy
# --------------------------------------------------------------------------------------


def _algo_from_zip(model_path: Path) -> str:
    """Guess the algorithm of a saved model: the run's args.yml first, then the zip's data."""
    for args in run_files(model_path, "args.yml"):
        algo = args.get("algo") if isinstance(args, dict) else None
        if algo in ALGOS:
            return algo
    try:
        with zipfile.ZipFile(model_path) as archive:
            data = json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(f"{model_path} is not a Stable-Baselines3 model file ({exc})") from exc
    module = str(data.get("policy_class", {}).get("__module__", ""))
    if "sb3_contrib.tqc" in module:
        return "tqc"
    if ".sac." in module:
        return "sac"
    if ".td3." in module:
        return "ddpg" if data.get("policy_delay") == 1 else "td3"
    if "clip_range" in data:
        return "ppo"
    return "a2c"


class SB3Policy:
    """A trained SB3 model as a harness policy: ``policy(obs) -> action``, deterministic.

    ``obs`` is ``(N, obs_dim)`` (or ``(obs_dim,)``); the saved VecNormalize observation statistics
    are applied; the result is ``(N, act_dim)`` (``(N,)`` for a discrete action space). A wrong
    observation width raises ``ValueError``; :meth:`check` compares with an env up front.
    ``stacked_stats``: the statistics cover the stacked observation (train.py's order for the
    off-policy algorithms: stack, then normalise), so frames are stacked before normalising.
    """

    def __init__(self, model, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8,
                 name: str = "sb3", algo: str | None = None, model_path: str | None = None,
                 vecnormalize_path: str | None = None, frame_stack: int = 1,
                 action_bounds: tuple[np.ndarray, np.ndarray] | None = None,
                 frame_stack_padding: str = "zero", stacked_stats: bool = False,
                 residual: Any = None):
        self.model = model
        #: the run's :class:`agents.residual.ResidualSpec` (None: the model's action is the duty);
        #: the harness entry composes the model with the base controller for each env
        self.residual = residual
        self.stacked_stats = bool(stacked_stats)
        #: the env's (low, high) when the model acts in [-1, 1] (trained with normalize_actions)
        self.action_bounds = action_bounds
        self.policy = model.policy
        self.policy.set_training_mode(False)
        self.frame_stack = max(int(frame_stack or 1), 1)
        self.frame_stack_padding = check_frame_stack_padding(frame_stack_padding)
        space = model.observation_space
        if self.frame_stack > 1:  # the model sees VecFrameStack's stack; callers give one frame
            d = space.shape[-1] // self.frame_stack
            if space.shape[-1] != d * self.frame_stack:
                raise ValueError(f"model observation {space.shape} is not {self.frame_stack} stacked frames")
            space = gym.spaces.Box(space.low[..., -d:], space.high[..., -d:], dtype=space.dtype)
        self.observation_space = space
        self.action_space = model.action_space
        self._stack: np.ndarray | None = None
        self._fresh: np.ndarray | None = None
        self.obs_rms = obs_rms
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        self.name = name
        self.algo = algo
        self.model_path = model_path
        self.vecnormalize_path = vecnormalize_path
        self._obs_shape = tuple(self.observation_space.shape)
        if obs_rms is not None:
            self._mean = np.asarray(obs_rms.mean, dtype=np.float64)
            self._std = np.sqrt(np.asarray(obs_rms.var, dtype=np.float64) + self.epsilon)

    def __repr__(self) -> str:
        return f"SB3Policy({self.name!r}, algo={self.algo!r}, normalized={self.obs_rms is not None})"

    def check(self, env) -> None:
        """ValueError unless ``env`` (single or batched) has this policy's observation shape."""
        space = getattr(env, "single_observation_space", None) or getattr(env, "observation_space", None)
        if space is None:
            raise ValueError(f"{env!r} has no observation_space")
        if tuple(space.shape) != self._obs_shape:
            raise ValueError(
                f"policy {self.name!r} was trained on observations of shape {self._obs_shape}, "
                f"the env gives {tuple(space.shape)} (different obs_mode or env settings?)"
            )

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        return np.clip((obs - self._mean) / self._std, -self.clip_obs, self.clip_obs)

    def __call__(self, obs) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape == self._obs_shape:
            obs = obs[None]
        if obs.shape[1:] != self._obs_shape:
            raise ValueError(
                f"policy {self.name!r} expects observations of shape (N, {', '.join(map(str, self._obs_shape))}), "
                f"got {obs.shape}"
            )
        if self.stacked_stats:  # stack, then normalise
            obs = self.normalize(self._push(obs.astype(np.float32))).astype(np.float32)
        else:
            obs = self.normalize(obs).astype(np.float32)
            if self.frame_stack > 1:
                obs = self._push(obs)
        actions, _ = self.policy.predict(obs, deterministic=True)
        actions = np.asarray(actions)
        if isinstance(self.action_space, gym.spaces.Box):
            actions = actions.reshape(obs.shape[0], -1)
            if self.action_bounds is not None:
                actions = unnormalize_actions(actions, *self.action_bounds).astype(np.float32)
        return actions

    def _push(self, obs: np.ndarray) -> np.ndarray:
        """The training wrapper's semantics: newest frame last; before an episode's first frame
        zeros (VecFrameStack) or copies of it (``frame_stack_padding="reset"``)."""
        n, d = obs.shape[0], obs.shape[1]
        if self._stack is None or self._stack.shape[0] != n:
            self._stack = np.zeros((n, d * self.frame_stack), dtype=np.float32)
            self._fresh = np.ones(n, dtype=bool)
        self._stack[:, :-d] = self._stack[:, d:]
        self._stack[:, -d:] = obs
        if self._fresh.any():
            f = self._fresh
            self._stack[f] = np.tile(obs[f], (1, self.frame_stack)) if self.frame_stack_padding == "reset" else 0.0
            self._stack[f, -d:] = obs[f]
            self._fresh[:] = False
        return self._stack.copy()

    def reset(self, mask=None) -> None:
        """Forget the stacked frames of the members in ``mask`` (all when None)."""
        if self.frame_stack <= 1 or self._stack is None:
            return None
        if mask is None:
            self._stack = None
            return None
        mask = np.asarray(mask, dtype=bool)
        if mask.shape == self._fresh.shape:
            self._fresh |= mask
        else:
            self._stack = None
        return None


def _default_vecnormalize(model_path: Path) -> Path | None:
    stem = model_path.stem
    folder = model_path.parent
    candidates = []
    if stem == "best_model":
        candidates.append(folder / "best_vecnormalize.pkl")
    m = re.match(r"^(.*)_(\d+)_steps$", stem)  # CheckpointCallback: rl_model_1000_steps.zip
    if m:
        candidates.append(folder / f"{m.group(1)}_vecnormalize_{m.group(2)}_steps.pkl")
    candidates += [folder / "vecnormalize.pkl", folder.parent / "vecnormalize.pkl"]
    for c in candidates:
        if c.is_file():
            return c
    return None


def load_vecnormalize_stats(path: str | Path):
    """The pickled VecNormalize object (without its venv): ``obs_rms``, ``clip_obs``, ``epsilon``..."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"VecNormalize statistics not found: {path}")
    with open(path, "rb") as f:
        vn = pickle.load(f)
    if not hasattr(vn, "obs_rms"):
        raise ValueError(f"{path} does not hold VecNormalize statistics")
    return vn


def _config_entry(model_path: Path) -> dict:
    """The hyperparameters of the run's ``config.yml`` (next to the model or one folder up)."""
    for table in run_files(model_path, "config.yml"):
        if table is None:
            return {}
        for entry in table.values():
            if isinstance(entry, dict):
                return entry
    return {}


def _residual_of(model_path: Path):
    """The run's :class:`agents.residual.ResidualSpec` (``residual`` in its ``config.yml``), or None."""
    from agents.residual import parse_residual

    return parse_residual(_config_entry(model_path).get("residual"))


def _env_action_bounds(model_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The action bounds of the run's env (``args.yml``'s env id, default MagLev-v0)."""
    args = next(run_files(model_path, "args.yml"), None)
    env_id = args.get("env_id", "MagLev-v0") if isinstance(args, dict) else "MagLev-v0"
    ensure_registered(env_id)
    env = gym.make(env_id)
    space = env.action_space
    env.close()
    return space.low.astype(np.float64), space.high.astype(np.float64)


def load_policy(model_path: str | Path, vecnormalize_path: str | Path | None = None,
                device: str = "cpu", algo: str | None = None,
                frame_stack: int | None = None) -> SB3Policy:
    """A saved SB3 model as a deterministic policy callable ``obs (N, obs_dim) -> action (N, 1)``.

    ``vecnormalize_path`` defaults to the statistics saved next to the model (``best_vecnormalize.pkl``
    for ``best_model.zip``, else ``vecnormalize.pkl`` in the model's folder or the one above); none
    found means the model was trained without normalisation. The algorithm comes from the run's
    ``args.yml`` or the model file. A run trained as a residual on LQR (``residual`` in its
    ``config.yml``) gives the policy's ``residual`` spec: its action is then the correction, and
    :class:`agents.residual.ResidualPolicy` makes the duty. ``ValueError`` for a missing or
    unreadable file.
    """
    model_path = Path(model_path)
    if model_path.is_dir():
        raise ValueError(f"{model_path} is a folder; give the model file (e.g. {model_path}/<env_id>.zip)")
    if not model_path.is_file() and model_path.with_suffix(".zip").is_file():
        model_path = model_path.with_suffix(".zip")
    if not model_path.is_file():
        raise ValueError(f"model file not found: {model_path}")
    algo = algo or _algo_from_zip(model_path)
    cls = get_algo_class(algo)
    model = cls.load(model_path, device=device)
    if vecnormalize_path is None:
        vecnormalize_path = _default_vecnormalize(model_path)
    config = _config_entry(model_path)
    if frame_stack is None:
        frame_stack = int(config.get("frame_stack") or 1)
    padding = str(config.get("frame_stack_padding") or "zero")
    obs_rms, clip_obs, epsilon, stacked_stats = None, 10.0, 1e-8, False
    if vecnormalize_path is not None:
        vn = load_vecnormalize_stats(vecnormalize_path)
        if getattr(vn, "norm_obs", True):
            obs_rms = vn.obs_rms
            clip_obs, epsilon = vn.clip_obs, vn.epsilon
            shape = tuple(np.shape(obs_rms.mean))
            stacked = tuple(model.observation_space.shape)
            expected = stacked[:-1] + (stacked[-1] // frame_stack,) if frame_stack > 1 else stacked
            # per frame: normalised, then stacked (the zoo's order); the whole stack: stacked,
            # then normalised (train.py's order for the off-policy algorithms)
            stacked_stats = frame_stack > 1 and shape == stacked
            if shape != expected and not stacked_stats:
                raise ValueError(
                    f"normalisation statistics {vecnormalize_path} have shape {shape}, the model "
                    f"{model_path} observes {expected} per frame"
                )
    from agents.residual import parse_residual

    residual = parse_residual(config.get("residual"))  # the config.yml read above
    # trained with normalize_actions: the model acts in [-1, 1], mapped onto the env's bounds
    bounds = _env_action_bounds(model_path) if config.get("normalize_actions") else None
    run_name = model_path.parent.name
    return SB3Policy(model, obs_rms, clip_obs, epsilon, name=f"{algo}/{run_name}", algo=algo,
                     frame_stack=frame_stack, action_bounds=bounds, frame_stack_padding=padding,
                     stacked_stats=stacked_stats, residual=residual,
                     model_path=str(model_path),
                     vecnormalize_path=None if vecnormalize_path is None else str(vecnormalize_path))


# --------------------------------------------------------------------------------------
# run folders
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """One training run folder ``<log_folder>/<algo>/<env_id>_<n>/``."""

    name: str  # "<algo>/<env_id>_<n>", unique within a log folder
    algo: str
    env_id: str
    run_id: int
    path: str  # the run folder
    model_path: str  # the run's model: best_model.zip (periodic evaluation's choice), else <env_id>.zip
    vecnormalize_path: str | None  # statistics for model_path (None: not normalised)
    final_model_path: str | None  # <env_id>.zip, the last weights
    final_vecnormalize_path: str | None
    best_model_path: str | None
    evaluation_path: str | None  # evaluation.json written after training
    seed: int | None = None  # the run's seed (args.yml); run numbers follow start order, not seeds
    residual: str | None = None  # the base controller of a residual agent (config.yml), else None

    def as_dict(self) -> dict:
        return asdict(self)

    def __getitem__(self, key: str):  # dict-style access for callers that prefer it
        return getattr(self, key)


def find_runs(log_folder: str | Path = "logs") -> list[Run]:
    """Every run under ``log_folder`` with a model file, sorted by algo, env id and run number."""
    root = Path(log_folder)
    runs: list[Run] = []
    if not root.is_dir():
        return runs
    for algo_dir in sorted(p for p in root.iterdir() if p.is_dir() and p.name in ALGOS):
        for run_dir in algo_dir.iterdir():
            m = re.match(r"^(.+)_(\d+)$", run_dir.name)
            if not run_dir.is_dir() or not m:
                continue
            env_id, run_id = m.group(1), int(m.group(2))
            final = run_dir / f"{env_id}.zip"
            best = run_dir / "best_model.zip"
            if not final.is_file() and not best.is_file():
                continue
            model = best if best.is_file() else final
            vn = _default_vecnormalize(model)
            final_vn = _default_vecnormalize(final) if final.is_file() else None
            evaluation = run_dir / "evaluation.json"
            args = next(run_files(final if final.is_file() else best, "args.yml"), None)
            seed = args.get("seed") if isinstance(args, dict) else None
            try:
                spec = _residual_of(model)
            except ValueError:  # an unreadable entry: loading the model says so in full
                spec = None
            runs.append(Run(
                name=f"{algo_dir.name}/{run_dir.name}",
                algo=algo_dir.name,
                env_id=env_id,
                run_id=run_id,
                path=str(run_dir),
                model_path=str(model),
                vecnormalize_path=None if vn is None else str(vn),
                final_model_path=str(final) if final.is_file() else None,
                final_vecnormalize_path=None if final_vn is None else str(final_vn),
                best_model_path=str(best) if best.is_file() else None,
                evaluation_path=str(evaluation) if evaluation.is_file() else None,
                seed=seed if isinstance(seed, int) else None,
                residual=None if spec is None else spec.base,
            ))
    runs.sort(key=lambda r: (r.algo, r.env_id, r.run_id))
    return runs
