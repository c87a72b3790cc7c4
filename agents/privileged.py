"""Asymmetric actor-critic for SAC: the critics also see simulator values the actor does not.

In simulation the value function may use the true state, since only the actor is deployed
(Pinto et al. 2017, "Asymmetric Actor Critic for Image-Based Robot Learning"; the "privileged
critic" of sim-to-real training under domain randomisation). The critics get
:data:`PRIVILEGED_DIMS` more inputs, appended after the (stacked) observation by
:class:`VecPrivilegedObs` from :meth:`MagLevVectorEnv.privileged_state
<maglev_gym.envs.vector_env.MagLevVectorEnv.privileged_state>`:

=====  ==========================================================================
index  value
=====  ==========================================================================
-4     true gap error ``(z - r) / 1 mm``
-3     true velocity ``v / (0.05 m/s)``
-2     the member's holding duty at the reference (its randomised plant)
-1     its sensor's calibration error (a noiseless ``sensor_error`` at ``z = r``)
=====  ==========================================================================

The actor's feature extractor (:class:`ActorInputs`) drops them, so its actions are a function
of the observation alone; :class:`agents.sb3.SB3Policy` feeds zeros there when the harness
runs a saved model. ``privileged_critic: true`` in a SAC hyperparameter entry turns it on
(``train.py``: the wrapper after the frame stack, before ``VecNormalize``, and
:class:`AsymmetricSACPolicy`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn
from stable_baselines3.sac.policies import Actor, SACPolicy

__all__ = ["PRIVILEGED_DIMS", "ActorInputs", "AsymmetricSACPolicy", "VecPrivilegedObs"]

#: number of critic-only inputs appended by :class:`VecPrivilegedObs`
PRIVILEGED_DIMS = 4
#: scales of the gap error [1/m] and velocity [s/m] inputs (VecNormalize rescales anyway; these
#: keep the raw values, which the replay buffer stores, near unit size)
_ERROR_SCALE, _VELOCITY_SCALE = 1e3, 20.0


def _adapter(venv: VecEnv) -> Any:
    """The :class:`agents.sb3.SB3VecEnvAdapter` under ``venv``'s wrappers."""
    from agents.sb3 import SB3VecEnvAdapter

    env = venv
    while not isinstance(env, SB3VecEnvAdapter):
        env = getattr(env, "venv", None)
        if env is None:
            raise ValueError(
                "privileged_critic needs the native batched env (train.py --vec-env native): "
                f"{type(venv).__name__} has no agents.sb3.SB3VecEnvAdapter under it"
            )
    if not hasattr(env.venv.unwrapped, "privileged_state"):
        raise ValueError(f"privileged_critic: {type(env.venv.unwrapped).__name__} has no privileged_state()")
    return env


class VecPrivilegedObs(VecEnvWrapper):
    """Append the :data:`PRIVILEGED_DIMS` critic inputs to each observation and terminal one.

    A terminal observation gets the ended episode's values: its last true gap and velocity
    (the step's ``final_info``) and the holding duty and calibration error it had (read
    before the step; the reset has replaced the member's plant and sensor since).
    """

    def __init__(self, venv: VecEnv) -> None:
        self.adapter = _adapter(venv)
        self.native = self.adapter.venv.unwrapped
        space = venv.observation_space
        if len(space.shape) != 1:
            raise ValueError(f"privileged_critic needs flat observations, got shape {space.shape}")
        k = PRIVILEGED_DIMS
        low = np.concatenate([space.low, np.full(k, -np.inf, np.float32)]).astype(np.float32)
        high = np.concatenate([space.high, np.full(k, np.inf, np.float32)]).astype(np.float32)
        super().__init__(venv, observation_space=spaces.Box(low, high, dtype=np.float32))
        self._episode: tuple[np.ndarray, np.ndarray] | None = None  # holding duty, calibration error

    @staticmethod
    def features(gap: np.ndarray, velocity: np.ndarray, reference: np.ndarray, holding_duty: np.ndarray,
                 calibration_error: np.ndarray) -> np.ndarray:
        """The ``(N, PRIVILEGED_DIMS)`` inputs from the :meth:`privileged_state` values."""
        return np.stack([(gap - reference) * _ERROR_SCALE, velocity * _VELOCITY_SCALE, holding_duty,
                         calibration_error], axis=1).astype(np.float32)

    def _now(self) -> np.ndarray:
        s = self.native.privileged_state()
        self._episode = (s["holding_duty"], s["calibration_error"])
        return self.features(s["gap"], s["velocity"], s["reference"], *self._episode)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        return np.concatenate([obs, self._now()], axis=1)

    def step_wait(self) -> VecEnvStepReturn:
        ended = self._episode
        obs, rewards, dones, infos = self.venv.step_wait()
        feats = self._now()
        if dones.any() and ended is not None:
            fi = self.adapter.last_info["final_info"]
            final = self.features(fi["gap"], fi["velocity"], fi["reference"], *ended)
            for i in np.flatnonzero(dones):
                t = infos[i].get("terminal_observation")
                if t is not None:
                    infos[i]["terminal_observation"] = np.concatenate([t, final[i]])
        return np.concatenate([obs, feats], axis=1), rewards, dones, infos


class ActorInputs(BaseFeaturesExtractor):
    """The flat observation without its last ``privileged_dims`` entries: the actor's input."""

    def __init__(self, observation_space: spaces.Box, privileged_dims: int = PRIVILEGED_DIMS) -> None:
        n = int(observation_space.shape[0]) - int(privileged_dims)
        if n < 1:
            raise ValueError(f"observation of shape {observation_space.shape} has no entries besides "
                             f"{privileged_dims} privileged ones")
        super().__init__(observation_space, n)
        self.n = n

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return observations[:, : self.n]


class AsymmetricSACPolicy(SACPolicy):
    """SAC's ``MlpPolicy`` whose actor ignores the last ``privileged_dims`` observation entries
    (the critics and their targets see all of them)."""

    def __init__(self, *args: Any, privileged_dims: int = PRIVILEGED_DIMS, **kwargs: Any) -> None:
        if kwargs.get("share_features_extractor"):
            raise ValueError("AsymmetricSACPolicy: share_features_extractor=True would give the critics "
                             "the actor's inputs, without the privileged ones")
        # before SACPolicy.__init__, which builds the actor through make_actor
        self.privileged_dims = int(privileged_dims)
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        extractor = ActorInputs(self.observation_space, self.privileged_dims)
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, extractor)
        return Actor(**actor_kwargs).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["privileged_dims"] = self.privileged_dims
        return data
