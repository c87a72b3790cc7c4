"""The training wrappers (SB3 ``VecEnvWrapper``\\ s) and the one function that chains them.

* :class:`VecNormalizeActions`: the agent acts in ``[-1, 1]``, mapped onto the env's box.
* :class:`VecRewardShift`: training rewards shifted by a constant, the optimal policy unchanged.
* :class:`VecFrameStackReset`: SB3's ``VecFrameStack`` padded with the episode's first frame.
* :func:`wrap` puts a run's wrappers around a VecEnv in the order :func:`wrapper_order` gives,
  which train.py records in the run's ``args.yml`` (``wrappers``) and
  :mod:`agents.loading` follows to rebuild the chain around an evaluation env.

The residual on LQR (:class:`agents.residual.VecResidualLQR`) and SB3's ``VecNormalize`` are
the chain's other links.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecFrameStack, VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn
from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

from agents.vec_env import terminated_from_infos

__all__ = [
    "FRAME_STACK_PADDINGS",
    "WRAPPERS",
    "VecFrameStackReset",
    "VecNormalizeActions",
    "VecRewardShift",
    "check_frame_stack_padding",
    "check_reward_shift",
    "frame_stack",
    "wrap",
    "wrapper_order",
]

#: the links a chain may have (:func:`wrapper_order` puts them in order, innermost first)
WRAPPERS = ("residual", "reward_shift", "normalize_actions", "frame_stack", "normalize")
#: values of the ``frame_stack_padding`` hyperparameter (zero: SB3's VecFrameStack)
FRAME_STACK_PADDINGS = ("zero", "reset")


class VecNormalizeActions(VecEnvWrapper):
    """Show SB3 a ``Box(-1, 1)`` action space and map its actions affinely onto the env's
    ``[low, high]`` (``w = low + (a + 1) (high - low) / 2``, clipped to the box).

    SB3's advice for Box actions ("always normalise the action space to [-1, 1]"). It decides
    whether PPO learns at all: its unsquashed Gaussian starts at mean 0, which on MagLev's
    ``[0, 1]`` duty is the lower bound, so every early action is clipped to ``w = 0``, the ball
    drops whatever the policy does, and no gradient says which way to go; around ``a = 0`` ->
    ``w = 0.5`` it holds the ball. SAC, TD3 and DDPG rescale to ``[-1, 1]`` internally already,
    so for them this is the identity map.
    """

    def __init__(self, venv: VecEnv):
        space = venv.action_space
        if not isinstance(space, gym.spaces.Box):
            raise ValueError(f"normalize_actions needs a Box action space, got {space}")
        self.low = space.low.astype(np.float64)
        self.high = space.high.astype(np.float64)
        super().__init__(venv, action_space=gym.spaces.Box(-1.0, 1.0, space.shape, np.float32))

    def to_env(self, actions: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        return self.low + (a + 1.0) * 0.5 * (self.high - self.low)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.to_env(actions).astype(np.float32))

    def reset(self):
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        return self.venv.step_wait()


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

    Why: where the ball is held MagLev's reward is close to 1 a step, so the action values sit
    near ``1 / (1 - gamma)`` and what separates a good controller from a slightly better one is
    a small fraction of them, near what a critic resolves. Around a controller that holds every
    plant (a residual agent) the shifted values are the differences themselves. ``shift`` a
    finite number, ``gamma`` in ``(0, 1)``; ``ValueError`` names a bad one.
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


def check_frame_stack_padding(padding: Any) -> str:
    """``padding`` if it is one of :data:`FRAME_STACK_PADDINGS`, else a ``ValueError`` naming it."""
    if padding not in FRAME_STACK_PADDINGS:
        raise ValueError(f"frame_stack_padding must be one of {list(FRAME_STACK_PADDINGS)}, got {padding!r}")
    return padding


def frame_stack(venv: VecEnv, n_stack: int, padding: str = "zero") -> VecEnv:
    """``venv`` with the last ``n_stack`` observations stacked, padded as ``padding`` says."""
    check_frame_stack_padding(padding)
    return VecFrameStackReset(venv, n_stack) if padding == "reset" else VecFrameStack(venv, n_stack)


def wrapper_order(hp: Any) -> tuple[str, ...]:
    """The links of :data:`WRAPPERS` that the hyperparameters ``hp``
    (:class:`agents.hyperparameters.Hyperparams`) ask for, innermost first.

    The residual comes first: its controller reads the env's own observation. Frame stacking
    and ``VecNormalize`` come last, in the zoo's order (normalise, then stack) for the on-policy
    algorithms and the other way round for the off-policy ones: their replay buffer stores
    ``VecNormalize.get_original_obs()``, which must have the model's stacked shape; under the
    zoo's order it is one frame and the first ``replay_buffer.add`` fails."""
    inner = [name for name, on in (("residual", hp.residual is not None),
                                   ("reward_shift", hp.reward_shift is not None),
                                   ("normalize_actions", hp.normalize_actions)) if on]
    outer = [name for name, on in (("normalize", hp.normalize is not None),
                                   ("frame_stack", hp.frame_stack > 1)) if on]
    return tuple(inner + (outer[::-1] if hp.off_policy else outer))


def wrap(venv: VecEnv, hp: Any, order: tuple[str, ...] | list[str], *, evaluation: bool = False,
         vecnormalize_path: str | Path | None = None) -> VecEnv:
    """``venv`` inside the links ``order`` names (innermost first), set by ``hp``.

    A training env (``evaluation=False``) gets the residual's correction cost, the reward shift
    and ``VecNormalize(**hp.normalize)``, or the statistics at ``vecnormalize_path`` to go on
    from. An evaluation env gets the env's rewards and ``VecNormalize`` frozen
    (``training=False``, no reward normalisation): fresh statistics that SB3's ``EvalCallback``
    copies from the training env, or the ones saved at ``vecnormalize_path`` (a loaded model)."""
    from agents.residual import VecResidualLQR

    for name in order:
        if name == "residual":
            venv = VecResidualLQR(venv, hp.residual, penalty=not evaluation)
        elif name == "reward_shift":  # an evaluation env passes the rewards on; SB3 syncs
            venv = VecRewardShift(venv, 0.0 if evaluation else hp.reward_shift, hp.gamma)  # equal chains
        elif name == "normalize_actions":
            venv = VecNormalizeActions(venv)
        elif name == "frame_stack":
            venv = frame_stack(venv, hp.frame_stack, hp.frame_stack_padding)
        elif name == "normalize":
            venv = _normalize(venv, hp.normalize or {}, evaluation, vecnormalize_path)
        else:
            raise ValueError(f"unknown wrapper {name!r}; valid: {list(WRAPPERS)}")
    return venv


def _normalize(venv: VecEnv, kwargs: dict, evaluation: bool, path: str | Path | None) -> VecNormalize:
    if path is None:
        if evaluation:
            kwargs = {k: v for k, v in kwargs.items() if k not in ("norm_reward", "training")}
            return VecNormalize(venv, training=False, norm_reward=False, **kwargs)
        return VecNormalize(venv, **kwargs)
    try:
        norm = VecNormalize.load(str(path), venv)
    except AssertionError as exc:  # SB3's check_shape_equal
        raise ValueError(f"normalisation statistics {path} do not fit the observation "
                         f"{venv.observation_space.shape} ({exc})") from None
    except Exception as exc:  # an unreadable pickle
        raise ValueError(f"cannot read normalisation statistics {path}: {type(exc).__name__}: {exc}") from None
    norm.training = not evaluation
    if evaluation:
        norm.norm_reward = False
    return norm
