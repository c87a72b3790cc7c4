"""Residual policies: an agent that learns a correction to the LQR baseline's duty.

Residual reinforcement learning (Johannink et al., ICRA 2019; Silver et al., 2018) keeps a
model-based controller in the loop and trains the agent on what it leaves to improve: the duty
applied to the plant is

    w = clip(w_lqr + scale * a, w_min, 1),    a in [-1, 1]    (w_min: 0, a bipolar drive's -1)

where ``w_lqr`` is the ``lqr`` (or ``lqr-scheduled``) entry's command for the same observation
and ``a`` the agent's action. An agent acting ``a = 0`` is exactly the baseline, so training
starts from a controller that holds every randomised plant, and ``scale`` bounds how far the
agent may move the duty. The controller's observer is told the duty actually applied
(:meth:`LQRController.set_applied`), and its integral action still removes any steady offset,
including one the agent adds.

One wrapper, :class:`VecResidualLQR` (an SB3 ``VecEnvWrapper`` right above the batched env),
does the composition everywhere: ``train.py`` adds it for the ``residual`` hyperparameter to the
training and the evaluation env, and :mod:`agents.loading` puts it into the chain it rebuilds
around each evaluation env, with a fresh controller designed for that env. The agent sees the
env's observation (with ``observe``, the controller's state as well or instead) and acts in
``Box(-1, 1)``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from agents.literals import dict_string

__all__ = [
    "BASES",
    "OBSERVE",
    "SETPOINT_FEATURES",
    "ResidualSpec",
    "parse_residual",
    "residual_duty",
    "observation_space",
    "agent_observation",
    "VecResidualLQR",
]

#: the controllers a residual agent may correct (the leaderboard's built-in LQR entries)
BASES = ("lqr", "lqr-scheduled")
#: values of ``observe``: the env's observation, it and the controller's features, those alone,
#: the set-point features alone (the prefilter's lag and the reference: no measurement noise)
OBSERVE = (False, True, "only", "setpoint")
#: the columns of :meth:`agents.lqr.LQRController.features` that ``observe="setpoint"`` keeps
SETPOINT_FEATURES = ("setpoint_lag", "reference")


@dataclass(frozen=True)
class ResidualSpec:
    """What the ``residual`` hyperparameter sets.

    Attributes:
        base: the controller whose duty is corrected (:data:`BASES`).
        scale: the largest correction of the duty, in ``(0, 1]``.
        observe: what the agent sees (:data:`OBSERVE`): ``False``, the env's observation;
            ``True``, that with the controller's state appended
            (:meth:`agents.lqr.LQRController.features`: its observer's estimates, integral,
            command and set-point); ``"only"``, the controller's state alone (the Kalman
            observer's estimates in place of the noisy readings); ``"setpoint"``, the
            set-point features alone (:data:`SETPOINT_FEATURES`: the prefilter's lag behind the
            reference and the reference), which carry no measurement noise: the agent is then
            a learned feedforward. It cannot feed sensor noise back to the duty, so the
            steady state stays the baseline's (Kalman filter and LQR: the optimal linear
            answer to that noise); what it can change is how a reference change is followed.
        penalty: training only: the reward the agent gets is the env's minus ``penalty * |a|``
            (an L1 cost on the correction, >= 0). The integral action removes a steady offset
            the agent adds only slowly; the cost keeps the correction at zero where it does not
            pay (a steady bias of ``a`` costs ``penalty |a|`` every step) and leaves the
            transients, where it does.
            Evaluation envs (``train.py``'s periodic evaluation, the harness) never pay it.
    """

    base: str = "lqr"
    scale: float = 0.3
    observe: bool | str = False
    penalty: float = 0.0

    def __post_init__(self) -> None:
        if not (self.observe is False or self.observe is True or self.observe in ("only", "setpoint")):
            raise ValueError(f"residual observe must be one of {list(OBSERVE)}, got {self.observe!r}")
        if self.base not in BASES:
            raise ValueError(f"residual base must be one of {list(BASES)}, got {self.base!r}")
        s = self.scale
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (0.0 < float(s) <= 1.0):
            raise ValueError(f"residual scale must be a number in (0, 1] (a duty correction), got {s!r}")
        p = self.penalty
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not (0.0 <= float(p) < float("inf")):
            raise ValueError(f"residual penalty must be a finite number >= 0 (a reward per unit |a|), got {p!r}")

    def make_controller(self, env: Any):
        """A fresh base controller designed for ``env`` (single or batched)."""
        from agents.lqr import LQRController

        return LQRController.from_env(env, scheduled=self.base == "lqr-scheduled")


def parse_residual(value: Any) -> ResidualSpec | None:
    """The ``residual`` hyperparameter as a :class:`ResidualSpec`; ``None`` when off.

    Accepts ``None``/``False`` (off), ``True`` (the defaults), a base name (``"lqr"``), a dict
    (``{"base": "lqr", "scale": 0.3}``) or the zoo's string form ``"dict(base='lqr', scale=0.3)"``.
    ``ValueError`` names the value and what is allowed.
    """
    if value is None or value is False:
        return None
    if value is True:
        return ResidualSpec()
    if isinstance(value, str):
        text = value.strip()
        if text in BASES:
            return ResidualSpec(base=text)
        value = dict_string(text, "residual")
    if not isinstance(value, dict):
        raise ValueError(f"residual: expected true/false, a base name {list(BASES)} or a dict, got {value!r}")
    unknown = sorted(set(value) - {"base", "scale", "observe", "penalty"}, key=str)
    if unknown:
        raise ValueError(f"residual: unknown keys {unknown} (valid: base, scale, observe, penalty)")
    return ResidualSpec(**value)


def residual_duty(base_duty: np.ndarray, action: np.ndarray, scale: float, w_min: float = 0.0, inputs: int = 1) -> np.ndarray:
    """``clip(base_duty + scale * clip(action, -1, 1), w_min, 1)`` as float32, shape ``(N, inputs)``
    (``w_min``: the drive's lowest duty, -1 when bipolar; ``inputs``: duties per member, 2 for
    the two-coil plant's windings).

    ``ValueError`` for a non-finite action (naming it), as the env itself does."""
    a = np.asarray(action, dtype=np.float64).reshape(-1, inputs)
    if not np.isfinite(a).all():
        raise ValueError(f"residual action must be finite (no NaN or inf), got {action!r}")
    w = np.asarray(base_duty, dtype=np.float64).reshape(-1, inputs) + scale * np.clip(a, -1.0, 1.0)
    return np.clip(w, w_min, 1.0).astype(np.float32)


def _plant_env(venv: Any) -> Any:
    """The object below SB3's wrappers that has the plant's ``params``, ``dt``, ``sensor`` and
    ``decode_obs`` (the native batched env, or the first single env of a DummyVecEnv)."""
    def plant(obj: Any) -> Any:
        inner = getattr(obj, "unwrapped", obj)
        return inner if all(hasattr(inner, k) for k in ("params", "dt", "sensor", "decode_obs")) else None

    v = venv
    for _ in range(32):
        found = plant(v) or (plant(v.envs[0]) if getattr(v, "envs", None) else None)  # DummyVecEnv
        if found is not None:
            return found
        if not hasattr(v, "venv"):
            break
        v = v.venv
    raise ValueError(f"{type(venv).__name__} does not wrap a MagLev env: a residual on LQR needs one")


def _check_below(venv: Any) -> None:
    """Refuse a chain that changes the env's observation below the residual: its controller
    decodes the env's own readings, and a normalised one (VecNormalize) decodes to a wrong gap
    without any error (the ball falls at a = 0), a stacked one fails as an obscure shape error."""
    from agents.lqr import observation_changer

    v = observation_changer(venv)
    if v is not None:
        raise ValueError(f"a residual on LQR must wrap the batched env below {type(v).__name__} (its controller "
                         f"reads the env's own observation, which {type(v).__name__} changes): wrap the env in "
                         "VecResidualLQR first, then frame stacking and normalisation (agents.wrappers.wrap does)")


class VecResidualLQR(VecEnvWrapper):
    """SB3 ``VecEnv``: the agent's ``Box(-1, 1)`` action corrects the base controller's duty.

    Put it directly above the batched env (below frame stacking and normalisation): the
    controller reads the env's own observation. It runs once on each observation as it arrives
    (re-initialised first for the members whose episode ended: the observation returned for
    them is already the next episode's first), is told the duty applied, and with ``observe``
    its :meth:`~agents.lqr.LQRController.features` are appended to what the agent sees (or
    replace it, ``"only"``); a ``terminal_observation`` then gets the features a copy of the
    controller (:meth:`~agents.lqr.LQRController.lookahead`) computes on it, so that SB3's
    bootstrap at a time limit sees what the agent would.
    ``penalty=True`` (training) subtracts ``spec.penalty * |a|`` from the rewards; ``False`` (an
    evaluation env) passes the env's rewards on.
    """

    def __init__(self, venv: Any, spec: ResidualSpec | None = None, penalty: bool = True) -> None:
        if not isinstance(venv, VecEnv):  # (a Gymnasium env failed on a missing num_envs or its batched action space)
            raise TypeError(f"VecResidualLQR wraps an SB3 VecEnv (agents.vec_env.make_vec_env_for_sb3, or SB3VecEnvAdapter "
                            f"around a Gymnasium vector env), got {type(venv).__name__}")
        _check_below(venv)
        self.spec = spec or ResidualSpec()
        self._penalty = float(self.spec.penalty) if penalty else 0.0
        self._cost: np.ndarray | None = None
        space = venv.action_space
        if not isinstance(space, gym.spaces.Box) or space.shape not in ((1,), (2,)):
            raise ValueError(f"a residual on LQR needs the duties' Box action space of shape (1,) (MagLev-v0) or (2,) "
                             f"(MagLevTwoCoil-v0), got {space}")
        self.controller = self.spec.make_controller(_plant_env(venv))
        if self.controller.inputs != space.shape[0]:  # (the env below is the plant's: only a wrapper could differ)
            raise ValueError(f"a residual on LQR needs one duty per driven winding ({self.controller.inputs} here), got the "
                             f"action space {space}")
        self._base: np.ndarray | None = None
        super().__init__(venv, observation_space=observation_space(venv.observation_space, self.spec, self.controller.inputs),
                         action_space=gym.spaces.Box(-1.0, 1.0, space.shape, np.float32))

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        self._base = self.controller(obs)
        return agent_observation(obs, self.controller, self.spec)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.controller.reset()
        return self._observe(obs)

    def step_async(self, actions: np.ndarray) -> None:
        if self._base is None:
            raise RuntimeError("step_async() before reset()")
        inputs = self.controller.inputs
        duty = residual_duty(self._base, actions, float(self.spec.scale), self.controller.w_min, inputs)
        if self._penalty:  # |a| summed over the windings' corrections
            a = np.clip(np.asarray(actions, np.float64).reshape(-1, inputs), -1.0, 1.0)
            self._cost = self._penalty * np.abs(a).sum(axis=1)
        self.controller.set_applied(duty)
        self.venv.step_async(duty)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        if self._cost is not None:
            rewards = (rewards - self._cost).astype(np.asarray(rewards).dtype, copy=False)
            self._cost = None
        dones = np.asarray(dones, dtype=bool)
        if dones.any():
            if self.spec.observe is not False:
                idx = np.flatnonzero(dones)
                last = np.stack([infos[i]["terminal_observation"] for i in idx])
                # the ended episodes' controllers, one more step (theirs alone: the call costs
                # about as much as the live one's)
                ghost = self.controller.lookahead(idx)
                ghost(last)
                seen = agent_observation(last, ghost, self.spec)
                for row, i in enumerate(idx):
                    infos[i]["terminal_observation"] = seen[row]
            self.controller.reset(dones)
        return self._observe(obs), rewards, dones, infos


def observation_space(space: gym.spaces.Box, spec: ResidualSpec, inputs: int = 1) -> gym.spaces.Box:
    """The agent's observation space: the env's (``observe=False``), the env's followed by the
    controller's features (``True``; each in +-10; ``inputs``: the controller's driven windings,
    whose number sets the features', :attr:`agents.lqr.LQRController.feature_names`), the
    features alone (``"only"``) or the set-point features alone (``"setpoint"``)."""
    if spec.observe is False:
        return space
    from agents.lqr import LQRController

    k = len(SETPOINT_FEATURES) if spec.observe == "setpoint" else len(LQRController.feature_names_for(inputs))
    low, high = np.full(k, -10.0), np.full(k, 10.0)
    if spec.observe is True:
        low, high = np.concatenate([space.low.reshape(-1), low]), np.concatenate([space.high.reshape(-1), high])
    return gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


def agent_observation(obs: np.ndarray, controller: Any, spec: ResidualSpec) -> np.ndarray:
    """What the agent sees of ``obs (N, d)`` after the controller's call on it."""
    if spec.observe is False:
        return obs
    feats = controller.features().astype(np.float32)
    if spec.observe == "only":
        return feats
    if spec.observe == "setpoint":
        return feats[:, list(_setpoint_columns(controller.feature_names))]
    return np.concatenate([np.asarray(obs, dtype=np.float32), feats], axis=1)


@functools.cache
def _setpoint_columns(names: tuple[str, ...]) -> tuple[int, ...]:
    """The columns of :data:`SETPOINT_FEATURES` in features named ``names`` (looked up once, not
    per step)."""
    return tuple(names.index(name) for name in SETPOINT_FEATURES)
