"""Hyperparameter files in rl-baselines3-zoo's format, read and checked before anything runs.

``agents/hyperparams/<algo>.yml`` holds one entry per env id. :func:`load_entry` reads an
entry; :meth:`Hyperparams.from_entry` splits it into what train.py handles itself (budget, env
counts, wrappers, env kwargs) and the algorithm's constructor arguments, and checks every value
against what the algorithm accepts: a ``ValueError`` names the key, the value and what is
allowed, so that a run never starts on a value SB3 would refuse later (``n_steps: 0``) or
accept silently (``gamma: 2``).
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.algorithms import OFF_POLICY, get_algo_class
from agents.literals import dict_string

__all__ = ["HYPERPARAMS_DIR", "Hyperparams", "load_entry", "read_yaml_file"]

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"

#: zoo keys handled by train.py itself, not passed to the algorithm's constructor
SPECIAL_KEYS = ("n_timesteps", "n_envs", "normalize", "normalize_kwargs", "policy", "env_kwargs",
                "eval_env_kwargs", "noise_type", "noise_std", "frame_stack", "normalize_actions",
                "frame_stack_padding", "residual", "reward_shift")
#: zoo keys this train.py does not implement
UNSUPPORTED_KEYS = ("env_wrapper", "callback", "vec_env_wrapper", "n_eval_envs")
#: constructor arguments set from the command line
RESERVED_KEYS = ("seed", "device", "tensorboard_log", "verbose")
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")


def read_yaml_file(path: Path, what: str = "hyperparameter file") -> Any:
    """The parsed YAML of ``path`` (``{}`` for an empty file); ``ValueError`` for a missing
    file (naming ``what``) or one that is not YAML."""
    import yaml

    from maglev_gym.yaml_io import safe_load

    if not path.is_file():
        raise ValueError(f"{what} not found: {path}")
    try:
        return safe_load(path.read_text(encoding="utf-8")) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{path} is not valid YAML: {' '.join(str(exc).split())}") from None


def load_entry(algo: str, env_id: str, file: str | Path | None = None) -> dict[str, Any]:
    """The ``env_id`` entry of ``file`` (default ``agents/hyperparams/<algo>.yml``)."""
    path = Path(file) if file else HYPERPARAMS_DIR / f"{algo}.yml"
    table = read_yaml_file(path)
    if not isinstance(table, dict) or env_id not in table:
        entries = ", ".join(map(str, table)) if isinstance(table, dict) and table else "none"
        # a file of one's own (a study's best.yml) holds the entries of the env it was made for
        hint = "--env names the entry" if file else "give them with --hyperparams FILE"
        raise ValueError(f"no hyperparameters for {env_id!r} in {path} (entries: {entries}); {hint}")
    entry = table[env_id] or {}
    if not isinstance(entry, dict):
        raise ValueError(f"the {env_id!r} entry of {path} is not a mapping of hyperparameters")
    return dict(entry)


# ---- value checks: (test, what is allowed) ----------------------------------------------------

def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _schedule_start(v: Any) -> float | None:
    """The start value of a ``lin_<x>`` schedule string, else None."""
    if isinstance(v, str) and v.startswith("lin_"):
        try:
            return float(v[4:])
        except ValueError:
            return None
    return None


def _positive_or_schedule(v: Any) -> bool:
    start = _schedule_start(v)
    return (_number(v) and v > 0) or (start is not None and math.isfinite(start) and start > 0)


def _ent_coef(v: Any) -> bool:
    if _number(v):
        return v >= 0
    if v == "auto":
        return True
    if isinstance(v, str) and v.startswith("auto_"):
        try:
            return 0 < float(v[5:]) < math.inf
        except ValueError:
            return False
    return False


def _train_freq(v: Any) -> bool:
    if _integer(v):
        return v >= 1
    return isinstance(v, (list, tuple)) and len(v) == 2 and _integer(v[0]) and v[0] >= 1 and v[1] in ("step", "episode")


_BOOL = (lambda v: isinstance(v, bool), "true or false")
_UNIT = (lambda v: _number(v) and 0 <= v <= 1, "a number in [0, 1]")
_POSITIVE = (lambda v: _number(v) and v > 0, "a finite number > 0")
_NON_NEGATIVE = (lambda v: _number(v) and v >= 0, "a finite number >= 0")
_COUNT = (lambda v: _integer(v) and v >= 1, "an integer >= 1")
_COUNT0 = (lambda v: _integer(v) and v >= 0, "an integer >= 0")

#: the constructor arguments SB3 would refuse or misuse out of range (the others go as given)
CHECKS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "learning_rate": (_positive_or_schedule, "a number > 0 or lin_<number > 0>"),
    "gamma": _UNIT,
    "gae_lambda": _UNIT,
    "tau": (lambda v: _number(v) and 0 < v <= 1, "a number in (0, 1]"),
    "n_steps": _COUNT,
    "batch_size": _COUNT,
    "n_epochs": _COUNT,
    "buffer_size": _COUNT,
    "learning_starts": _COUNT0,
    "gradient_steps": (lambda v: _integer(v) and (v >= 1 or v == -1), "an integer >= 1, or -1"),
    "train_freq": (_train_freq, "an integer >= 1 or [n >= 1, 'step' or 'episode']"),
    "policy_delay": _COUNT,
    "target_update_interval": _COUNT,
    "top_quantiles_to_drop_per_net": _COUNT0,
    "stats_window_size": _COUNT,
    "clip_range": (_positive_or_schedule, "a number > 0 or lin_<number > 0>"),
    "clip_range_vf": (lambda v: v is None or _positive_or_schedule(v), "null, a number > 0 or lin_<number > 0>"),
    "ent_coef": _NON_NEGATIVE,  # SAC and TQC also take "auto" (below)
    "vf_coef": _NON_NEGATIVE,
    "max_grad_norm": _POSITIVE,
    "target_kl": (lambda v: v is None or (_number(v) and v > 0), "null or a number > 0"),
    "target_policy_noise": _NON_NEGATIVE,
    "target_noise_clip": _NON_NEGATIVE,
    "target_entropy": (lambda v: v == "auto" or _number(v), "'auto' or a finite number"),
    "rms_prop_eps": _POSITIVE,
    "sde_sample_freq": (lambda v: _integer(v) and (v >= 1 or v == -1), "an integer >= 1, or -1"),
    "use_sde": _BOOL,
    "use_sde_at_warmup": _BOOL,
    "use_rms_prop": _BOOL,
    "normalize_advantage": _BOOL,
    "optimize_memory_usage": _BOOL,
}
_AUTO_ENT_COEF = (_ent_coef, "a number >= 0, 'auto' or 'auto_<number > 0>'")


def _check(key: str, value: Any, test: Callable[[Any], bool], allowed: str) -> None:
    if not test(value):
        raise ValueError(f"{key}: expected {allowed}, got {value!r}")


def _whole(key: str, value: Any) -> int:
    """A step budget: an integer >= 1 written as 100000, 1e5 (the zoo's ``!!float 1e5``) or
    the text ``1e5`` (:func:`maglev_gym.yaml_io.yaml_number`)."""
    from maglev_gym.yaml_io import (
        yaml_number,  # imported on use, as read_yaml_file's reader: this module stays light
    )

    number = yaml_number(value)
    if not (math.isfinite(number) and number >= 1 and number == int(number)):
        raise ValueError(f"{key}: expected an integer >= 1 (such as 100000, 1e5 or !!float 1e5), got {value!r}")
    return int(number)


def _count(key: str, value: Any) -> int:
    """An integer >= 1, as the other counts (``n_steps``, ``n_epochs``)."""
    _check(key, value, *_COUNT)
    return int(value)


def _kwargs(key: str, value: Any) -> dict:
    """A dict given as a dict, ``dict(...)`` text or nothing."""
    if value is None:
        return {}
    if isinstance(value, str):
        return dict_string(value, key)
    if not isinstance(value, dict):
        raise ValueError(f"{key}: expected a dict or 'dict(...)', got {value!r}")
    return dict(value)


def _closest(key: Any, valid: list[str]) -> str:
    close = difflib.get_close_matches(str(key), valid, n=1)  # a YAML key may be a number or null
    return f"{key!r}" + (f" (did you mean {close[0]!r}?)" if close else "")


@dataclass(frozen=True)
class Hyperparams:
    """One zoo entry, resolved and checked (:meth:`from_entry`).

    Attributes:
        algo: the algorithm (:data:`agents.algorithms.ALGOS`).
        n_timesteps: the training budget in env steps (all members together).
        n_envs: members of the batched training env.
        policy: SB3's policy name (``MlpPolicy``).
        normalize: ``VecNormalize``'s keyword arguments, or None for no normalisation.
        env_kwargs: the training env's keyword arguments (the file's ``env_kwargs``).
        eval_env_kwargs: the periodic evaluation env's (the file's ``eval_env_kwargs``).
        frame_stack: observations stacked (1: none).
        frame_stack_padding: ``zero`` (SB3's) or ``reset`` (:class:`agents.wrappers.VecFrameStackReset`).
        normalize_actions: the agent acts in ``[-1, 1]`` (:class:`agents.wrappers.VecNormalizeActions`).
        residual: a residual agent's :class:`agents.residual.ResidualSpec`, or None.
        reward_shift: :class:`agents.wrappers.VecRewardShift`'s shift, or None.
        gamma: the algorithm's discount (its default when the entry has none).
        noise: ``(type, std)`` of the action noise (TD3, DDPG), or None.
        algo_kwargs: the constructor's other arguments (schedules built, ``policy_kwargs`` read).
    """

    algo: str
    n_timesteps: int = 100_000
    n_envs: int = 1
    policy: str = "MlpPolicy"
    normalize: dict | None = None
    env_kwargs: dict = field(default_factory=dict)
    eval_env_kwargs: dict = field(default_factory=dict)
    frame_stack: int = 1
    frame_stack_padding: str = "zero"
    normalize_actions: bool = False
    residual: Any = None
    reward_shift: float | None = None
    gamma: float = 0.99
    noise: tuple[str, float] | None = None
    algo_kwargs: dict = field(default_factory=dict)

    @property
    def off_policy(self) -> bool:
        """A replay-buffer algorithm (its frame stack goes under ``VecNormalize``)."""
        return self.algo in OFF_POLICY

    @classmethod
    def from_entry(cls, algo: str, entry: dict[str, Any]) -> Hyperparams:
        """Split and check a zoo entry; ``ValueError`` naming the first bad key."""
        from agents.residual import parse_residual
        from agents.wrappers import check_frame_stack_padding, check_reward_shift

        algo_class = get_algo_class(algo)
        unsupported = sorted(set(entry) & set(UNSUPPORTED_KEYS))
        if unsupported:
            raise ValueError(f"hyperparameters {unsupported} are not supported by this train.py")
        signature = inspect.signature(algo_class.__init__).parameters
        gamma = entry.get("gamma", signature["gamma"].default)
        _check("gamma", gamma, *_UNIT)  # first: normalize and reward_shift below use it as a number
        policy = entry.get("policy", "MlpPolicy")
        if not isinstance(policy, str) or policy not in algo_class.policy_aliases:  # a list or mapping is unhashable
            raise ValueError(f"policy: expected one of {sorted(algo_class.policy_aliases)}, got {policy!r}")

        normalize = entry.get("normalize", False)
        if isinstance(normalize, str):
            normalize = dict_string(normalize, "normalize")
        if not isinstance(normalize, (bool, dict)) and normalize is not None:
            raise ValueError(f"normalize: expected true, false or a dict of VecNormalize arguments, got {normalize!r}")
        if normalize is True:
            normalize = {}
        if isinstance(normalize, dict):
            normalize = {**normalize, **_kwargs("normalize_kwargs", entry.get("normalize_kwargs"))}
            _check_normalize(normalize)
            if "gamma" in entry and "gamma" not in normalize:
                normalize["gamma"] = float(gamma)  # reward normalisation discounts like the agent
        else:
            normalize = None

        frames = entry.get("frame_stack", 1)
        frames = 1 if frames is None else frames
        _check("frame_stack", frames, *_COUNT)
        normalize_actions = entry.get("normalize_actions", False)
        _check("normalize_actions", normalize_actions, *_BOOL)
        residual = parse_residual(entry.get("residual"))
        if residual is not None and normalize_actions:
            raise ValueError("residual: the agent already acts in [-1, 1] (a duty correction); "
                             "drop normalize_actions")
        shift = entry.get("reward_shift")
        if shift is not None:
            check_reward_shift(shift, gamma)
        noise_type = entry.get("noise_type")
        noise_std = 0.1 if entry.get("noise_std") is None else entry["noise_std"]
        if noise_type is not None:
            if algo not in OFF_POLICY:  # SB3's on-policy algorithms explore by their policy's own noise
                raise ValueError(f"noise_type: action noise is for the off-policy algorithms {list(OFF_POLICY)}, "
                                 f"not {algo}; leave noise_type out")
            if noise_type not in NOISE_TYPES:
                raise ValueError(f"noise_type: expected one of {list(NOISE_TYPES)}, got {noise_type!r}")
            _check("noise_std", noise_std, *_NON_NEGATIVE)

        return cls(
            algo=algo,
            n_timesteps=_whole("n_timesteps", entry.get("n_timesteps", 100_000)),
            n_envs=_count("n_envs", entry.get("n_envs", 1)),
            policy=policy,
            normalize=normalize,
            env_kwargs=_kwargs("env_kwargs", entry.get("env_kwargs")),
            eval_env_kwargs=_kwargs("eval_env_kwargs", entry.get("eval_env_kwargs")),
            frame_stack=int(frames),
            frame_stack_padding=check_frame_stack_padding(entry.get("frame_stack_padding", "zero")),
            normalize_actions=normalize_actions,
            residual=residual,
            reward_shift=float(shift) if shift else None,
            gamma=float(gamma),
            noise=(noise_type, float(noise_std)) if noise_type else None,
            algo_kwargs=_algo_kwargs(algo, algo_class, {k: v for k, v in entry.items() if k not in SPECIAL_KEYS}),
        )

    def replace(self, **changes: Any) -> Hyperparams:
        return dataclasses.replace(self, **changes)


def _check_normalize(kwargs: dict) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    valid = sorted(set(inspect.signature(VecNormalize.__init__).parameters) - {"self", "venv"})
    unknown = sorted(set(kwargs) - set(valid), key=str)  # key=str: YAML's keys may be numbers or null
    if unknown:
        raise ValueError(f"normalize: unknown VecNormalize arguments {', '.join(_closest(k, valid) for k in unknown)}")
    for key in ("training", "norm_obs", "norm_reward"):
        if key in kwargs:
            _check(f"normalize {key}", kwargs[key], *_BOOL)
    for key in ("clip_obs", "clip_reward", "epsilon"):
        if key in kwargs:
            _check(f"normalize {key}", kwargs[key], *_POSITIVE)
    if "gamma" in kwargs:
        _check("normalize gamma", kwargs["gamma"], *_UNIT)


def _algo_kwargs(algo: str, algo_class: type, kwargs: dict[str, Any]) -> dict[str, Any]:
    """The constructor's arguments, checked: known names, ranges, schedules and policy_kwargs."""
    from stable_baselines3.common.utils import LinearSchedule

    valid = sorted(set(inspect.signature(algo_class.__init__).parameters) - {"self", "policy", "env"})
    unknown = sorted(set(kwargs) - set(valid), key=str)
    if unknown:
        raise ValueError(f"unknown {algo} hyperparameters: {', '.join(_closest(k, valid) for k in unknown)}")
    for reserved in RESERVED_KEYS:
        if reserved in kwargs:
            raise ValueError(f"{reserved!r} is set on the command line, not as a hyperparameter")
    out = dict(kwargs)
    for key in ("learning_rate", "clip_range", "clip_range_vf"):  # "3e-4" read as text by YAML
        if isinstance(out.get(key), str) and _schedule_start(out[key]) is None:
            try:
                out[key] = float(out[key])
            except ValueError:
                pass
    for key, value in out.items():
        test, allowed = _AUTO_ENT_COEF if (key == "ent_coef" and algo in ("sac", "tqc")) else CHECKS.get(key, (None, ""))
        if test is not None:
            _check(key, value, test, allowed)
    if algo == "ppo" and "batch_size" in out and out["batch_size"] < 2:
        raise ValueError(f"batch_size: expected an integer >= 2 for ppo, got {out['batch_size']!r}")
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        start = _schedule_start(out.get(key))
        if start is not None:
            out[key] = LinearSchedule(start, 0.0, 1.0)
    if isinstance(out.get("train_freq"), list):
        out["train_freq"] = tuple(out["train_freq"])
    if "policy_kwargs" in out:
        out["policy_kwargs"] = _policy_kwargs(algo_class, _kwargs("policy_kwargs", out["policy_kwargs"]))
    if algo == "tqc":  # TQC's target keeps n_quantiles - top_quantiles_to_drop_per_net per critic: none is a NaN loss
        dropped = out.get("top_quantiles_to_drop_per_net", _default(algo_class.__init__, "top_quantiles_to_drop_per_net"))
        quantiles = out.get("policy_kwargs", {}).get(
            "n_quantiles", _default(algo_class.policy_aliases["MlpPolicy"].__init__, "n_quantiles"))
        if dropped >= quantiles:
            raise ValueError(f"top_quantiles_to_drop_per_net: expected fewer than the {quantiles} quantiles per critic "
                             f"(policy_kwargs n_quantiles), got {dropped!r}")
    return out


def _default(function: Callable, name: str) -> Any:
    return inspect.signature(function).parameters[name].default


#: the policy_kwargs values SB3 would misuse out of range, as :data:`CHECKS` (a text "no" for a
#: flag would be truthy)
POLICY_CHECKS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "log_std_init": (lambda v: _number(v), "a finite number"),
    "clip_mean": _NON_NEGATIVE,
    **dict.fromkeys(("ortho_init", "share_features_extractor", "normalize_images", "full_std", "use_expln",
                     "squash_output"), _BOOL),
    **dict.fromkeys(("n_critics", "n_quantiles"), _COUNT),
}


def _policy_kwargs(algo_class: type, kwargs: dict) -> dict:
    """``policy_kwargs`` checked against the MLP policy's constructor: its argument names,
    ``net_arch`` (layer sizes, the heads the policy has), the classes it instantiates
    (``activation_fn``, ``optimizer_class``, ``features_extractor_class``) and the keyword
    arguments they take, flags and counts. SB3 would fail on these only once the env is built,
    with a ``TypeError`` naming none of them, or not at all (``ortho_init: 'no'``)."""
    import torch as th
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    policy_class = algo_class.policy_aliases["MlpPolicy"]
    valid = sorted(set(inspect.signature(policy_class.__init__).parameters)
                   - {"self", "observation_space", "action_space", "lr_schedule"})
    unknown = sorted(set(kwargs) - set(valid), key=str)
    if unknown:
        raise ValueError(f"policy_kwargs: unknown arguments {', '.join(_closest(k, valid) for k in unknown)} "
                         f"of {policy_class.__name__}")
    if "use_sde" in kwargs:  # SB3 passes the algorithm's: PPO fails on two values, SAC drops this one
        raise ValueError(f"policy_kwargs use_sde: give use_sde as a hyperparameter of its own (use_sde: true), "
                         f"not in policy_kwargs; got {kwargs['use_sde']!r}")
    heads = ("pi", "vf") if issubclass(policy_class, ActorCriticPolicy) else ("pi", "qf")
    arch = kwargs.get("net_arch")
    layers = list(arch.values()) if isinstance(arch, dict) else [arch] if arch is not None else []
    for sizes in layers:
        if not (isinstance(sizes, (list, tuple)) and all(_integer(s) and s >= 1 for s in sizes)):
            raise ValueError(f"policy_kwargs net_arch: expected lists of layer sizes >= 1 "
                             f"(or dict({heads[0]}=[...], {heads[1]}=[...])), got {arch!r}")
    # an on-policy head left out is linear (SB3's documented default); an off-policy one is required
    if isinstance(arch, dict) and (set(arch) - set(heads) or (heads[1] == "qf" and not set(heads) <= set(arch))):
        raise ValueError(f"policy_kwargs net_arch: {policy_class.__name__} takes dict({heads[0]}=[...], {heads[1]}=[...])"
                         f"{'' if heads[1] == 'qf' else ' (a head left out is linear)'}, got {arch!r}")
    for key, (test, allowed) in POLICY_CHECKS.items():
        if key in kwargs:
            _check(f"policy_kwargs {key}", kwargs[key], test, allowed)
    if "activation_fn" in kwargs:
        _check_activation(kwargs["activation_fn"])
    optimizer = kwargs.get("optimizer_class", th.optim.Adam)
    _check_class("optimizer_class", optimizer, th.optim.Optimizer, "a torch optimizer class such as th.optim.Adam")
    _check_class_kwargs("optimizer_kwargs", kwargs.get("optimizer_kwargs"), optimizer, {"self", "params"},
                        set_by_sb3={"lr": "learning_rate"})
    extractor = kwargs.get("features_extractor_class")
    if extractor is not None:
        _check_class("features_extractor_class", extractor, BaseFeaturesExtractor,
                     "a subclass of SB3's BaseFeaturesExtractor, such as FlattenExtractor")
        _check_class_kwargs("features_extractor_kwargs", kwargs.get("features_extractor_kwargs"), extractor,
                            {"self", "observation_space"})
    return kwargs


def _check_class(key: str, value: Any, base: type, allowed: str) -> None:
    if not (isinstance(value, type) and issubclass(value, base)):
        raise ValueError(f"policy_kwargs {key}: expected {allowed}, got {value!r}")


def _check_activation(value: Any) -> None:
    """A module class SB3 can make with no arguments (``activation_fn()``): ``nn.ReLU``, not
    ``nn.Linear`` or the text ``'relu'``."""
    import torch.nn.modules.activation as activations
    from torch import nn

    takes_none = isinstance(value, type) and issubclass(value, nn.Module) and all(
        p.default is not p.empty or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        for name, p in inspect.signature(value.__init__).parameters.items() if name != "self")
    if not takes_none:
        names = {name.lower(): name for name in activations.__all__}
        close = names.get(value.lower()) if isinstance(value, str) else None
        if isinstance(value, str) and value.split(".")[0] in ("nn", "th", "torch"):  # YAML's text, not a class
            hint = f' (a class is named inside a dict(...) string only: policy_kwargs: "dict(activation_fn={value})")'
        else:
            hint = f" (did you mean nn.{close}?)" if close else ""
        raise ValueError(f"policy_kwargs activation_fn: expected a torch module class made without arguments, "
                         f"written nn.<Name> (nn.ReLU, nn.Tanh, nn.ELU), got {value!r}{hint}")


def _check_class_kwargs(key: str, value: Any, cls: type, drop: set[str], set_by_sb3: dict[str, str] | None = None) -> None:
    """``value`` (None, or the keyword arguments of ``cls``): a dict of argument names ``cls`` takes."""
    if value is None:
        return
    if not isinstance(value, dict):
        raise ValueError(f"policy_kwargs {key}: expected a dict of {cls.__name__}'s arguments, got {value!r}")
    for name, hyperparameter in (set_by_sb3 or {}).items():
        if name in value:
            raise ValueError(f"policy_kwargs {key}: {name!r} is set by SB3 from the {hyperparameter} hyperparameter; "
                             f"give {hyperparameter} instead")
    parameters = inspect.signature(cls.__init__).parameters
    if any(p.kind is p.VAR_KEYWORD for p in parameters.values()):
        return  # a class that takes any keyword argument
    valid = sorted(set(parameters) - drop)
    unknown = sorted(set(value) - set(valid), key=str)
    if unknown:
        raise ValueError(f"policy_kwargs {key}: unknown arguments {', '.join(_closest(k, valid) for k in unknown)} "
                         f"of {cls.__name__}")
