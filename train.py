#!/usr/bin/env python
"""Train a Stable-Baselines3 agent on MagLev-v0 (rl-baselines3-zoo style command line).

    python train.py --algo sac                       # shipped hyperparameters, then compare with lqr
    python train.py --algo ppo -n 200000 --seed 1 --n-envs 8
    python train.py --algo sac --env-kwargs preset:"'textbook'" -params learning_rate:3e-4
    python train.py --algo sac --trained-agent logs/sac/MagLev-v0_1/MagLev-v0.zip -n 20000

Hyperparameters come from ``agents/hyperparams/<algo>.yml`` (keyed by env id, zoo format) or
``--hyperparams FILE``; ``-params k:v`` overrides single entries. Each run writes
``<log-folder>/<algo>/<env_id>_<n>/`` (see README "Training"); TensorBoard goes to
``<log-folder>/tensorboard/`` unless ``-tb`` says otherwise (``-tb ''`` turns it off).
"""

from __future__ import annotations

import argparse
import ast
import difflib
import inspect
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.residual import VecResidualLQR, parse_residual
from agents.sb3 import (
    ALGOS,
    OBSERVATION_ENV_KEYS,
    check_frame_stack_padding,
    ensure_registered,
    get_algo_class,
)

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "agents" / "hyperparams"

# zoo keys handled by train.py itself, not passed to the algorithm's constructor
_SPECIAL_KEYS = {"n_timesteps", "n_envs", "normalize", "normalize_kwargs", "policy", "env_kwargs", "eval_env_kwargs",
                 "noise_type", "noise_std", "frame_stack", "normalize_actions",
                 "frame_stack_padding", "residual", "reward_shift"}
_UNSUPPORTED_ZOO_KEYS = {"env_wrapper", "callback", "vec_env_wrapper", "n_eval_envs"}


class StoreDict(argparse.Action):
    """``k:v`` pairs -> dict, values through ``ast.literal_eval`` (zoo style); a value that is
    not a Python literal stays a string, a pair without ``:`` is an error."""

    def __call__(self, parser, namespace, values, option_string=None):
        out = {}
        for item in values:
            if ":" not in item:
                parser.error(f"argument {option_string}: expected key:value pairs, got {item!r}")
            key, raw = item.split(":", 1)
            key = key.strip()
            if not key.isidentifier():
                parser.error(f"argument {option_string}: {key!r} is not a valid name (in {item!r})")
            try:
                value = ast.literal_eval(raw)
            except (ValueError, SyntaxError):
                if raw.startswith("dict(") and raw.endswith(")"):
                    out[key] = raw  # zoo-style kwargs string, e.g. policy_kwargs:"dict(net_arch=[64])"
                    continue
                if any(c in raw for c in "[]{}()'\",") or raw == "":
                    parser.error(
                        f"argument {option_string}: malformed value for {key!r}: {raw!r} (a Python "
                        "literal: 3, 0.5, True, 'text', [1, 2], {'a': 1}; quote strings for the "
                        "shell, e.g. preset:\"'textbook'\")"
                    )
                value = raw  # bare word: a string
            out[key] = value
        setattr(namespace, self.dest, out)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description="Train an SB3 agent on MagLev-v0 (rl-baselines3-zoo style).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--algo", type=str.lower, required=True, choices=ALGOS, help="RL algorithm")
    p.add_argument("--env", type=str, default="MagLev-v0", help="environment id")
    p.add_argument("-n", "--n-timesteps", type=int, default=-1,
                   help="training steps (-1: the hyperparameter file's n_timesteps)")
    p.add_argument("--seed", type=int, default=-1, help="random seed (-1: a random one)")
    p.add_argument("--n-envs", type=int, default=-1,
                   help="members of the batched training env (-1: the file's n_envs)")
    p.add_argument("--env-kwargs", type=str, nargs="+", action=StoreDict, default={},
                   help="env keyword arguments, k:v (values are Python literals)")
    p.add_argument("-params", "--hyperparams-override", dest="hyperparams_override", type=str,
                   nargs="+", action=StoreDict, default={},
                   help="override hyperparameters, k:v (e.g. learning_rate:3e-4 gamma:0.99)")
    p.add_argument("--hyperparams", "-conf", "--conf-file", dest="hyperparams_file", type=str,
                   default=None, help="YAML hyperparameter file (default agents/hyperparams/<algo>.yml)")
    p.add_argument("-tb", "--tensorboard-log", type=str, default=None,
                   help="TensorBoard folder (default <log-folder>/tensorboard; '' turns it off)")
    p.add_argument("-f", "--log-folder", type=str, default="logs", help="where run folders go")
    p.add_argument("--eval-freq", type=int, default=-1,
                   help="evaluate every this many steps (all members together; -1: n_timesteps / 40, "
                        "at least 1000; 0: never)")
    p.add_argument("--eval-episodes", type=int, default=20,
                   help="episodes per evaluation (the same seeded episodes every time)")
    p.add_argument("--n-eval-envs", type=int, default=20, help="members of the evaluation env")
    p.add_argument("--save-freq", type=int, default=50000,
                   help="checkpoint every this many steps (<=0: no checkpoints)")
    p.add_argument("--save-replay-buffer", action="store_true",
                   help="also save the replay buffer (off-policy), for --trained-agent")
    p.add_argument("--device", type=str, default="auto", help="torch device (auto, cpu, cuda)")
    p.add_argument("--num-threads", type=int, default=1,
                   help="torch CPU threads (-1: torch's default); small MLPs run best on 1")
    p.add_argument("-i", "--trained-agent", type=str, default="",
                   help="continue training this model (.zip; its vecnormalize.pkl is restored)")
    p.add_argument("-P", "--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: when stderr is a terminal)")
    p.add_argument("--vec-env", choices=("native", "dummy"), default="native",
                   help="native: the batched env through agents.sb3's adapter; dummy: a "
                        "DummyVecEnv of single envs (for comparison)")
    p.add_argument("--final-eval", action=argparse.BooleanOptionalAction, default=True,
                   help="after training, evaluate with the harness and compare with lqr")
    p.add_argument("--final-eval-episodes", type=int, default=None,
                   help="episodes per scenario of the final evaluation (default: the harness's)")
    p.add_argument("--eval-scenarios", type=str, default="all",
                   help="harness scenarios of the final evaluation (comma-separated, or all)")
    p.add_argument("--log-interval", type=int, default=-1, help="SB3 log interval (-1: default)")
    p.add_argument("-v", "--verbose", type=int, default=1, help="0: quiet, 1: training logs")
    return p


# --------------------------------------------------------------------------------------
# hyperparameters
# --------------------------------------------------------------------------------------


def _eval_kwargs_string(text: str, what: str) -> dict:
    """``"dict(net_arch=[256, 256])"`` -> dict (zoo style); torch.nn is available as nn."""
    import torch as th
    from torch import nn

    try:
        value = eval(text, {"__builtins__": {}}, {"dict": dict, "nn": nn, "th": th, "list": list,
                                                  "tuple": tuple, "True": True, "False": False,
                                                  "None": None})
    except Exception as exc:
        raise ValueError(f"{what}: cannot evaluate {text!r}: {exc}") from exc
    if not isinstance(value, dict):
        raise ValueError(f"{what}: {text!r} is not a dict")
    return value


def load_hyperparams(algo: str, env_id: str, file: str | None = None,
                     overrides: dict | None = None) -> dict[str, Any]:
    """The env's entry of the algorithm's YAML file, with ``overrides`` applied."""
    path = Path(file) if file else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"hyperparameter file not found: {path}")
    try:
        table = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{path} is not valid YAML: {exc}") from exc
    if env_id not in table:
        raise ValueError(
            f"no hyperparameters for {env_id!r} in {path} (entries: {', '.join(map(str, table)) or 'none'}); "
            "give them with --hyperparams FILE"
        )
    hp = dict(table[env_id] or {})
    hp.update(overrides or {})
    return hp


def _schedule(value: Any, key: str):
    if isinstance(value, str) and value.startswith("lin_"):
        from stable_baselines3.common.utils import LinearSchedule

        try:
            start = float(value[4:])
        except ValueError as exc:
            raise ValueError(f"{key}: bad linear schedule {value!r} (expected lin_<float>)") from exc
        return LinearSchedule(start, 0.0, 1.0)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError as exc:
            raise ValueError(f"{key}: expected a number or lin_<float>, got {value!r}") from exc
    return value


def resolve_hyperparams(algo: str, hp: dict[str, Any]) -> dict[str, Any]:
    """Split and check a zoo entry: returns a dict with ``n_timesteps``, ``n_envs``,
    ``normalize`` (kwargs dict or None), ``env_kwargs`` (training env only), ``eval_env_kwargs``
    (the periodic evaluation's env only), ``policy``,
    ``noise`` ((type, std) or None), ``stack_first`` (the wrapper order, :func:`wrap_env`) and
    ``algo_kwargs`` (checked against the constructor)."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    cls = get_algo_class(algo)
    bad = sorted(set(hp) & _UNSUPPORTED_ZOO_KEYS)
    if bad:
        raise ValueError(f"hyperparameters {bad} are not supported by this train.py")
    out: dict[str, Any] = {}
    out["n_timesteps"] = int(float(hp.get("n_timesteps", 100_000)))
    out["n_envs"] = int(hp.get("n_envs", 1))
    out["policy"] = hp.get("policy", "MlpPolicy")
    norm = hp.get("normalize", False)
    if isinstance(norm, str):
        norm = _eval_kwargs_string(norm, "normalize")
    if norm is True:
        norm = {}
    elif norm is False or norm is None:
        norm = None
    elif not isinstance(norm, dict):
        raise ValueError(f"normalize: expected true/false or a dict, got {norm!r}")
    if norm is not None and hp.get("normalize_kwargs"):
        norm = {**norm, **hp["normalize_kwargs"]}
    if norm is not None and "gamma" in hp and "gamma" not in norm:
        norm["gamma"] = float(hp["gamma"])  # reward normalisation discounts like the agent
    out["normalize"] = norm
    for key in ("env_kwargs", "eval_env_kwargs"):
        kw = hp.get(key, {}) or {}
        if isinstance(kw, str):
            kw = _eval_kwargs_string(kw, key)
        out[key] = dict(kw)
    noise_type, noise_std = hp.get("noise_type"), hp.get("noise_std")
    if noise_type is not None and noise_type not in ("normal", "ornstein-uhlenbeck"):
        raise ValueError(f"noise_type: {noise_type!r} (valid: normal, ornstein-uhlenbeck)")
    fs = hp.get("frame_stack")
    if fs is not None and (isinstance(fs, bool) or not isinstance(fs, int) or fs < 1):
        raise ValueError(f"frame_stack: expected an integer >= 1, got {fs!r}")
    out["frame_stack"] = int(fs) if fs else None
    out["frame_stack_padding"] = check_frame_stack_padding(hp.get("frame_stack_padding", "zero"))
    na = hp.get("normalize_actions", False)
    if not isinstance(na, bool):
        raise ValueError(f"normalize_actions: expected true or false, got {na!r}")
    out["normalize_actions"] = na
    out["residual"] = parse_residual(hp.get("residual"))
    if out["residual"] is not None and na:
        raise ValueError("residual: the agent already acts in [-1, 1] (a duty correction); "
                         "drop normalize_actions")
    shift, out["reward_shift"] = hp.get("reward_shift"), None  # else (shift, the agent's gamma)
    if shift is not None:
        from agents.sb3 import check_reward_shift

        gamma = hp.get("gamma", inspect.signature(cls.__init__).parameters["gamma"].default)
        check_reward_shift(shift, gamma)  # before any env exists
        if shift:
            out["reward_shift"] = (float(shift), float(gamma))
    # off-policy: stack, then normalise (their replay buffer stores the unnormalised stack)
    out["stack_first"] = issubclass(cls, OffPolicyAlgorithm)
    out["noise"] = (noise_type, float(noise_std if noise_std is not None else 0.1)) if noise_type else None

    kwargs = {k: v for k, v in hp.items() if k not in _SPECIAL_KEYS}
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = _eval_kwargs_string(kwargs["policy_kwargs"], "policy_kwargs")
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key], key)
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    valid = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    unknown = sorted(set(kwargs) - valid)
    if unknown:
        hints = []
        for k in unknown:
            close = difflib.get_close_matches(k, sorted(valid), n=1)
            hints.append(f"{k!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
        raise ValueError(f"unknown {algo} hyperparameters: {', '.join(hints)}")
    for reserved in ("seed", "device", "tensorboard_log", "verbose"):
        if reserved in kwargs:
            raise ValueError(f"{reserved!r} is set on the command line, not as a hyperparameter")
    out["algo_kwargs"] = kwargs
    return out


# --------------------------------------------------------------------------------------
# envs
# --------------------------------------------------------------------------------------


def make_train_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict, vec_env: str = "native"):
    """The training VecEnv: the native batched env through the adapter, or a DummyVecEnv."""
    from agents.sb3 import make_vec_env_for_sb3

    if vec_env == "native":
        return make_vec_env_for_sb3(env_id, n_envs, seed=seed, env_kwargs=env_kwargs)
    from stable_baselines3.common.env_util import make_vec_env

    ensure_registered(env_id)
    return make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)


def wrap_env(env, hp: dict[str, Any], *, evaluation: bool = False, vecnormalize_path: str | Path | None = None):
    """The hyperparameters' VecEnv wrappers: a residual on LQR (``residual``,
    :mod:`agents.residual`), a shift of the training rewards (``reward_shift``,
    :class:`agents.sb3.VecRewardShift`; not on an evaluation env), action normalisation
    (``normalize_actions``),
    ``VecNormalize`` (``normalize``; an evaluation env gets the observation normalisation only,
    frozen; ``vecnormalize_path`` resumes saved statistics) and frame stacking (``frame_stack``,
    ``frame_stack_padding``).

    The zoo's order normalises, then stacks. ``hp["stack_first"]`` (set by
    :func:`resolve_hyperparams` for the off-policy algorithms) stacks, then normalises
    (statistics per stacked component): their replay buffer stores
    ``VecNormalize.get_original_obs()``, which must have the model's (stacked) shape; under the
    zoo's order it is one frame and the first ``replay_buffer.add`` fails."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.sb3 import VecNormalizeActions, VecRewardShift, frame_stack

    stack = bool(hp["frame_stack"] and hp["frame_stack"] > 1)
    stack_first = hp["stack_first"]
    if hp.get("residual") is not None:  # first: the controller reads the env's own observation
        env = VecResidualLQR(env, hp["residual"], penalty=not evaluation)  # the periodic evaluation: env rewards
    if hp.get("reward_shift") is not None:  # training rewards only; the evaluation env's wrapper
        shift, gamma = hp["reward_shift"]    # passes them on (SB3 syncs VecNormalize along equal chains)
        env = VecRewardShift(env, 0.0 if evaluation else shift, gamma)
    if hp["normalize_actions"]:  # the agent acts in [-1, 1]
        env = VecNormalizeActions(env)
    if stack and stack_first:
        env = frame_stack(env, hp["frame_stack"], hp["frame_stack_padding"])
    norm = hp["normalize"]
    if norm is not None:
        if evaluation:
            env = VecNormalize(env, training=False, norm_reward=False,
                               **{k: v for k, v in norm.items() if k not in ("norm_reward", "training")})
        elif vecnormalize_path is not None:
            env = VecNormalize.load(str(vecnormalize_path), env)
            env.training = True
        else:
            env = VecNormalize(env, **norm)
    if stack and not stack_first:
        env = frame_stack(env, hp["frame_stack"], hp["frame_stack_padding"])
    return env


def next_run_folder(log_folder: str | Path, algo: str, env_id: str) -> Path:
    """``<log_folder>/<algo>/<env_id>_<n>`` with n one more than the largest there (zoo)."""
    base = Path(log_folder) / algo
    base.mkdir(parents=True, exist_ok=True)
    ids = []
    for p in base.glob(f"{env_id}_*"):
        tail = p.name[len(env_id) + 1:]
        if tail.isdigit():
            ids.append(int(tail))
    n = max(ids, default=0) + 1
    while True:  # another train.py may take the same number at the same moment
        folder = base / f"{env_id}_{n}"
        try:
            folder.mkdir(parents=True, exist_ok=False)
            return folder
        except FileExistsError:
            n += 1


def _to_yaml(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _to_yaml(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_yaml(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return repr(obj)


# --------------------------------------------------------------------------------------
# after training
# --------------------------------------------------------------------------------------


def compare_with_lqr(model_path: str | Path, env_kwargs: dict | None = None,
                     scenarios: str | list[str] = "all", episodes: int | None = None,
                     name: str | None = None, baselines: tuple[str, ...] = ("lqr",)) -> dict:
    """Run the harness's suite (``scenarios``) on a saved model and on ``baselines``.

    Returns ``{"model": ..., "name": ..., "scenarios": {scenario: {policy: summary}}}``; the
    scenarios keep their own env settings, with ``env_kwargs`` (e.g. ``obs_mode``) on top.
    """
    import dataclasses

    from agents.evaluation import default_suite, run_scenario, select
    from agents.evaluation.policies import sb3_entry

    env_kwargs = dict(env_kwargs or {})
    preset = env_kwargs.pop("preset", "mls")
    suite = select(default_suite(preset, episodes=episodes), scenarios)
    name = name or str(model_path)
    entries = [(name, sb3_entry(model_path, name=name))] + [(b, b) for b in baselines]
    table: dict[str, dict[str, dict]] = {}
    for sc in suite:
        if env_kwargs:
            sc = dataclasses.replace(sc, env_kwargs={**sc.env_kwargs, **env_kwargs})
        table[sc.name] = {label: run_scenario(entry, sc).summary for label, entry in entries}
    return {"model": str(model_path), "name": name, "preset": preset, "scenarios": table}


def format_comparison(result: dict) -> str:
    """A text table of :func:`compare_with_lqr`'s result and the verdict on ``randomized``."""
    cols = [("success_rate", "success", "{:.0%}"), ("rms_mm", "RMS mm", "{:.3f}"),
            ("rms_steady_mm", "steady mm", "{:.3f}"), ("settling_time_s", "settle s", "{:.2f}"),
            ("chatter", "chatter", "{:.3f}")]
    width = max([len("policy")] + [len(p) for sc in result["scenarios"].values() for p in sc])
    lines = [f"{'scenario':<12} {'policy':<{width}} " + " ".join(f"{h:>9}" for _, h, _ in cols)]
    for sc_name, rows in result["scenarios"].items():
        for pol, summ in rows.items():
            vals = []
            for key, _, fmt in cols:
                v = summ.get(key, float("nan"))
                vals.append(f"{fmt.format(v):>9}" if np.isfinite(v) else f"{'-':>9}")
            lines.append(f"{sc_name:<12} {pol:<{width}} " + " ".join(vals))
    verdict = beats_lqr(result)
    if verdict is not None:
        lines.append(verdict["text"])
    return "\n".join(lines)


def beats_lqr(result: dict, scenario: str = "randomized") -> dict | None:
    """Success rate >= lqr's and a lower RMS gap error on ``scenario`` (None if not run)."""
    rows = result["scenarios"].get(scenario)
    if not rows or "lqr" not in rows:
        return None
    me, lqr = rows[result["name"]], rows["lqr"]
    ok = me["success_rate"] >= lqr["success_rate"] and me["rms_mm"] < lqr["rms_mm"]
    text = (f"{'BEATS' if ok else 'does not beat'} lqr on {scenario}: success "
            f"{me['success_rate']:.0%} vs {lqr['success_rate']:.0%}, RMS gap error "
            f"{me['rms_mm']:.3f} vs {lqr['rms_mm']:.3f} mm")
    return {"beats_lqr": bool(ok), "scenario": scenario, "text": text}


def final_evaluation(run_dir: Path, env_id: str, env_kwargs: dict, scenarios: str = "all",
                     episodes: int | None = None, verbose: int = 1) -> dict | None:
    """Evaluate the run's model with the harness next to ``lqr``, print the comparison, write
    ``evaluation.json`` in the run folder.

    The run's model is ``best_model.zip`` (the periodic evaluation's choice: off-policy agents
    wander late in training) when there is one, else the final model; the final model is
    evaluated too and shown as ``<run> (final)``. The verdict is the chosen model's."""
    if not env_id.startswith("MagLev"):
        if verbose:
            print(f"[train.py] {env_id} is not a MagLev env: no harness evaluation")
        return None
    final = run_dir / f"{env_id}.zip"
    best = run_dir / "best_model.zip"
    chosen = best if best.is_file() else final
    name = f"{run_dir.parent.name}/{run_dir.name}"
    t0 = time.perf_counter()
    result = compare_with_lqr(chosen, env_kwargs, scenarios, episodes, name=name)
    result["chosen"] = chosen.name
    if chosen != final and final.is_file():
        other = compare_with_lqr(final, env_kwargs, scenarios, episodes, name=f"{name} (final)", baselines=())
        for sc, rows in other["scenarios"].items():
            result["scenarios"][sc].update(rows)
        result["final_model"] = str(final)
    verdict = beats_lqr(result)
    result.update(verdict or {})
    result["seconds"] = time.perf_counter() - t0
    (run_dir / "evaluation.json").write_text(json.dumps(_to_yaml(result), indent=2))
    if verbose:
        print(f"\n[train.py] harness evaluation of {name} ({chosen.name}; {result['seconds']:.0f} s), "
              f"written to {run_dir / 'evaluation.json'}:")
        print(format_comparison(result))
    return result


# --------------------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)

    # ---- validate everything before creating an env or a model ----
    env_id = args.env
    ensure_registered(env_id)
    import gymnasium as gym

    if env_id not in gym.registry:
        close = difflib.get_close_matches(env_id, list(gym.registry), n=3)
        parser.error(f"unknown env {env_id!r}" + (f"; did you mean {', '.join(close)}?" if close else ""))
    try:
        hp_raw = load_hyperparams(args.algo, env_id, args.hyperparams_file, args.hyperparams_override)
        hp = resolve_hyperparams(args.algo, hp_raw)
    except ValueError as exc:
        parser.error(str(exc))
    if args.trained_agent:
        if not args.trained_agent.endswith(".zip") or not os.path.isfile(args.trained_agent):
            parser.error(f"--trained-agent must be an existing .zip model file, got {args.trained_agent!r}")
    n_timesteps = args.n_timesteps if args.n_timesteps > 0 else hp["n_timesteps"]
    n_envs = args.n_envs if args.n_envs > 0 else hp["n_envs"]
    if n_timesteps <= 0 or n_envs <= 0:
        parser.error("--n-timesteps and --n-envs must be positive")
    if args.eval_episodes <= 0 or args.n_eval_envs <= 0:
        parser.error("--eval-episodes and --n-eval-envs must be positive")
    seed = args.seed if args.seed >= 0 else int(np.random.default_rng().integers(2**31 - 1))
    # What the model observes must not differ between its envs: a key of OBSERVATION_ENV_KEYS
    # in the file's env_kwargs goes to all three (as --env-kwargs does) and into args.yml, from
    # which the leaderboard rebuilds the run's env; one in eval_env_kwargs alone is refused.
    obs_kw = {k: v for k, v in hp["env_kwargs"].items() if k in OBSERVATION_ENV_KEYS}
    args.env_kwargs = {**obs_kw, **args.env_kwargs}  # the command line still wins
    clash = {k: v for k, v in hp["eval_env_kwargs"].items()
             if k in OBSERVATION_ENV_KEYS and (k not in args.env_kwargs or args.env_kwargs[k] != v)}
    if clash:
        parser.error(f"eval_env_kwargs {clash} would give the periodic evaluation another observation than "
                     f"training; set {sorted(clash)} in env_kwargs (all envs) instead")
    eval_env_kwargs = dict(args.env_kwargs)  # the harness: the default env + the command line
    train_env_kwargs = {**hp["env_kwargs"], **args.env_kwargs}

    import torch as th
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import (
        CSVOutputFormat,
        HumanOutputFormat,
        Logger,
        TensorBoardOutputFormat,
    )
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
    from stable_baselines3.common.utils import set_random_seed

    from agents.callbacks import (
        MagLevEvalCallback,
        MagLevMetricsCallback,
        sigterm_as_keyboard_interrupt,
    )

    if args.num_threads > 0:
        th.set_num_threads(args.num_threads)
    set_random_seed(seed)

    # ---- envs (a bad --env-kwargs surfaces here, still before training) ----
    kw = train_env_kwargs  # the kwargs of the env being made, for the message
    try:
        env = make_train_env(env_id, n_envs, seed, kw, args.vec_env)
        kw = {**hp["eval_env_kwargs"], **args.env_kwargs}  # the periodic evaluation's
        eval_env = make_train_env(env_id, args.n_eval_envs, seed + 10_000, kw, "native")
    except Exception as exc:  # an env that rejects its keyword arguments
        parser.error(f"cannot create {env_id} with env kwargs {kw}: {type(exc).__name__}: {exc}")

    trained_dir = Path(args.trained_agent).parent if args.trained_agent else None
    vn_path = None
    if trained_dir is not None and hp["normalize"] is not None:
        vn_path = next((c for c in (trained_dir / "vecnormalize.pkl", trained_dir.parent / "vecnormalize.pkl")
                        if c.is_file()), None)
    env = wrap_env(env, hp, vecnormalize_path=vn_path)
    eval_env = wrap_env(eval_env, hp, evaluation=True)

    algo_kwargs = dict(hp["algo_kwargs"])
    if hp["noise"] is not None:
        n_actions = env.action_space.shape[0]
        kind, std = hp["noise"]
        noise_cls = NormalActionNoise if kind == "normal" else OrnsteinUhlenbeckActionNoise
        algo_kwargs["action_noise"] = noise_cls(np.zeros(n_actions), std * np.ones(n_actions))

    # ---- run folder ----
    run_dir = next_run_folder(args.log_folder, args.algo, env_id)
    tb_root = args.tensorboard_log if args.tensorboard_log is not None else str(Path(args.log_folder) / "tensorboard")
    saved_args = {**vars(args), "seed": seed, "n_timesteps": n_timesteps, "n_envs": n_envs,
                  "env_id": env_id, "run_folder": str(run_dir)}
    (run_dir / "args.yml").write_text(yaml.safe_dump(_to_yaml(saved_args), sort_keys=True))
    config = {**hp_raw, "n_timesteps": n_timesteps, "n_envs": n_envs}
    (run_dir / "config.yml").write_text(yaml.safe_dump({env_id: _to_yaml(config)}, sort_keys=True))

    cls = get_algo_class(args.algo)
    if args.trained_agent:
        load_kwargs = {k: v for k, v in algo_kwargs.items() if k not in ("policy_kwargs",)}
        model = cls.load(args.trained_agent, env=env, device=args.device, seed=seed, **load_kwargs)
        rb = Path(args.trained_agent).parent / "replay_buffer.pkl"
        if hasattr(model, "load_replay_buffer") and rb.is_file():
            model.load_replay_buffer(rb)
    else:
        model = cls(hp["policy"], env, seed=seed, device=args.device, verbose=args.verbose, **algo_kwargs)

    formats = []
    if args.verbose > 0:
        formats.append(HumanOutputFormat(sys.stdout))
    formats.append(CSVOutputFormat(str(run_dir / "progress.csv")))
    tb_dir = None
    if tb_root:
        tb_dir = Path(tb_root) / args.algo / run_dir.name
        formats.append(TensorBoardOutputFormat(str(tb_dir)))
    model.set_logger(Logger(str(run_dir), formats))

    callbacks = [MagLevMetricsCallback()]
    eval_freq = args.eval_freq if args.eval_freq >= 0 else max(n_timesteps // 40, 1000)
    if eval_freq > 0:
        callbacks.append(MagLevEvalCallback(
            eval_env,
            n_eval_episodes=args.eval_episodes,
            eval_freq=max(eval_freq // n_envs, 1),
            best_model_save_path=str(run_dir),
            log_path=str(run_dir),
            eval_seed=seed + 10_000,
            deterministic=True,
            verbose=args.verbose,
        ))
    if args.save_freq > 0:
        callbacks.append(CheckpointCallback(
            save_freq=max(args.save_freq // n_envs, 1),
            save_path=str(run_dir / "checkpoints"),
            name_prefix="rl_model",
            save_vecnormalize=True,
            save_replay_buffer=args.save_replay_buffer,
        ))

    progress = args.progress if args.progress is not None else sys.stderr.isatty()
    learn_kwargs: dict[str, Any] = {"callback": CallbackList(callbacks), "progress_bar": progress,
                                    "reset_num_timesteps": not args.trained_agent}
    if args.log_interval > 0:
        learn_kwargs["log_interval"] = args.log_interval
    if args.verbose > 0:
        print(f"[train.py] {args.algo} on {env_id}: {n_timesteps} steps, {n_envs} envs ({args.vec_env}), "
              f"seed {seed}, run folder {run_dir}" + (f", TensorBoard {tb_dir}" if tb_dir else ""))

    sigterm_as_keyboard_interrupt()
    interrupted = False
    t0 = time.perf_counter()
    try:
        model.learn(n_timesteps, **learn_kwargs)
    except KeyboardInterrupt:
        interrupted = True
        print("\n[train.py] interrupted: saving the model")
    finally:
        wall = time.perf_counter() - t0
        model.save(run_dir / f"{env_id}.zip")
        vn = model.get_vec_normalize_env()
        if vn is not None:
            vn.save(str(run_dir / "vecnormalize.pkl"))
        if args.save_replay_buffer and hasattr(model, "save_replay_buffer"):
            model.save_replay_buffer(run_dir / "replay_buffer.pkl")
        steps = int(model.num_timesteps)
        (run_dir / "training.json").write_text(json.dumps({
            "steps": steps, "wall_time_s": wall, "steps_per_s": steps / max(wall, 1e-9),
            "interrupted": interrupted, "seed": seed,
        }, indent=2))
        env.close()
        eval_env.close()
    if args.verbose > 0:
        print(f"[train.py] saved {run_dir / (env_id + '.zip')} after {steps} steps in {wall:.0f} s "
              f"({steps / max(wall, 1e-9):.0f} steps/s)")
    if interrupted:
        return 130
    if args.final_eval:
        final_evaluation(run_dir, env_id, eval_env_kwargs, args.eval_scenarios,
                         args.final_eval_episodes, args.verbose)
    return 0


if __name__ == "__main__":
    sys.exit(main())
