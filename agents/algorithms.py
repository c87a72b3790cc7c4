"""The RL algorithms train.py offers, and which one a saved model file holds.

Light on purpose: the names and the model-file check need neither torch nor SB3, so train.py
can refuse a wrong ``--trained-agent`` before it imports them.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

__all__ = ["ALGOS", "OFF_POLICY", "get_algo_class", "model_file_action_shape", "model_file_algo",
           "model_file_ent_coef", "model_file_observation_shape", "model_file_steps"]

#: algorithm names accepted by train.py (lower case, as in rl-baselines3-zoo)
ALGOS = ("a2c", "ddpg", "ppo", "sac", "td3", "tqc")
#: the ones with a replay buffer (SB3's ``OffPolicyAlgorithm``)
OFF_POLICY = ("ddpg", "sac", "td3", "tqc")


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


def _model_data(path: Path) -> dict:
    """The ``data`` entry of an SB3 model file, after checking every member's checksum."""
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
            if bad is not None:
                raise ValueError(f"member {bad!r} is corrupted")
            if "policy.pth" not in archive.namelist():
                raise ValueError("no policy.pth in it")
            data = json.loads(archive.read("data").decode())
    except (OSError, zipfile.BadZipFile, KeyError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as exc:
        raise ValueError(f"{path} is not a Stable-Baselines3 model file ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("policy_class"), dict):
        raise ValueError(f"{path} is not a Stable-Baselines3 model file (no policy class in its data)")
    return data


def model_file_algo(path: str | Path) -> str:
    """The algorithm of a saved model, read from the file's own data (its policy class).

    TD3 and DDPG share a policy class; a model whose policy is updated every step
    (``policy_delay`` 1) is called ``ddpg``. ``ValueError`` for a file that is not a readable
    SB3 model, or one of another algorithm than :data:`ALGOS` (DQN, CrossQ, TRPO, RecurrentPPO...),
    which none of their classes loads. A policy class from outside SB3 and sb3-contrib (a subclass
    of the user's) is told by the hyperparameters its algorithm saves."""
    data = _model_data(Path(path))
    module = str(data["policy_class"].get("__module__", ""))
    family = _family_of_module(module, data)
    if family is None and not module.startswith(("stable_baselines3.", "sb3_contrib.")):
        # a policy class of the user's own (a subclass): the algorithm told by the settings only
        # it saves (a subclass of sb3-contrib's MaskablePPO or RecurrentPPO policy reads as ppo)
        family = _family_of_settings(data)
    if family == "td3":
        return "ddpg" if data.get("policy_delay") == 1 else "td3"
    if family == "actor-critic":
        return "ppo" if "clip_range" in data else "a2c"
    if family is not None:
        return family
    raise ValueError(f"{path} holds a model of another algorithm than {', '.join(ALGOS)} (its policy class is from "
                     f"{module or 'an unnamed module'})")


def _family_of_module(module: str, data: dict) -> str | None:
    """``tqc``, ``sac``, ``td3`` (TD3 or DDPG) or ``actor-critic`` (PPO or A2C) from the module
    of SB3's or sb3-contrib's own policy class; None for another."""
    if module.startswith("sb3_contrib.tqc."):
        return "tqc"
    if module.startswith("stable_baselines3.sac."):
        return "sac"
    if module.startswith("stable_baselines3.td3."):
        return "td3"
    # PPO, A2C and sb3-contrib's TRPO share SB3's ActorCriticPolicy: told apart by what they save
    if module == "stable_baselines3.common.policies" and "cg_damping" not in data:
        return "actor-critic"
    return None


def _family_of_settings(data: dict) -> str | None:
    """:func:`_family_of_module`'s families from the hyperparameters only each algorithm saves."""
    if "top_quantiles_to_drop_per_net" in data:
        return "tqc"
    if "target_policy_noise" in data:
        return "td3"
    if "target_entropy" in data and "target_update_interval" in data:  # not CrossQ's
        return "sac"
    if "gae_lambda" in data and "cg_damping" not in data:
        return "actor-critic"
    return None


def model_file_action_shape(path: str | Path) -> tuple[int, ...] | None:
    """The action shape a saved model acts in (None when the file does not say): ``(1,)`` for
    MagLev-v0's duty, ``(2,)`` for the two-coil plant's two."""
    shape = _model_data(Path(path)).get("action_space", {}).get("_shape")
    return tuple(int(s) for s in shape) if isinstance(shape, list) else None


def model_file_observation_shape(path: str | Path) -> tuple[int, ...] | None:
    """The observation shape a saved model was trained on (None when the file does not say)."""
    shape = _model_data(Path(path)).get("observation_space", {}).get("_shape")
    return tuple(int(s) for s in shape) if isinstance(shape, list) else None


def model_file_ent_coef(path: str | Path) -> str | float | None:
    """The ``ent_coef`` a saved model was built with: SAC's and TQC's ``'auto'`` or ``'auto_<x>'``
    (learnt) or a number (fixed), PPO's and A2C's a number; None for a file without one (TD3, DDPG)."""
    value = _model_data(Path(path)).get("ent_coef")
    return value if isinstance(value, (str, int, float)) and not isinstance(value, bool) else None


def model_file_steps(path: str | Path) -> int:
    """The steps a saved model has trained (SB3's ``num_timesteps``; 0 for a file without it)."""
    value = _model_data(Path(path)).get("num_timesteps")
    return int(value) if isinstance(value, int) and not isinstance(value, bool) else 0
