"""Trained models as harness policies: the run's wrapper chain rebuilt around an evaluation env.

:func:`load_model` reads a model file (and its run's ``args.yml`` and ``config.yml``) into a
:class:`TrainedModel`; ``TrainedModel.policy(env)`` gives a deterministic policy callable for
one batched env, ``obs (N, obs_dim) -> action (N, act_dim)`` with ``reset(mask)``.

The observation goes through the same wrappers as in training, built by the same function
(:func:`agents.wrappers.wrap`, in the order the run recorded in ``args.yml``) over an
:class:`ObservationFeed`: a VecEnv whose observations are the ones the caller passes in and
which keeps the action the chain hands down. So SB3's own ``VecNormalize.load`` applies the
saved statistics, SB3's ``VecFrameStack`` stacks the frames, a residual agent's correction is
added to the duty of a controller designed for ``env`` (:class:`agents.residual.VecResidualLQR`)
and ``[-1, 1]`` actions are mapped onto the duty (:class:`agents.wrappers.VecNormalizeActions`),
exactly as the model saw them in training.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from agents.algorithms import ALGOS, get_algo_class, model_file_algo
from agents.hyperparameters import Hyperparams
from agents.runs import (
    model_file,
    observation_format_error,
    read_run_file,
    run_file_paths,
    statistics_for,
)
from agents.wrappers import WRAPPERS, wrap, wrapper_order

__all__ = ["ModelPolicy", "ObservationFeed", "TrainedModel", "load_model"]


class ObservationFeed(VecEnv):
    """The innermost VecEnv of a rebuilt chain: :meth:`feed` sets the observations (and which
    members started a new episode with them) that the next ``reset`` or ``step_wait`` returns;
    ``step_async`` keeps the action that reached the env (:attr:`actions`).

    ``env`` is the batched env the policy acts in: it gives the number of members and the
    spaces, and a residual agent's controller is designed from it (``feed.venv``)."""

    def __init__(self, env: Any):
        self.venv = env
        n = int(env.num_envs)
        obs_space = getattr(env, "single_observation_space", None) or env.observation_space
        act_space = getattr(env, "single_action_space", None) or env.action_space
        super().__init__(n, obs_space, act_space)
        self._obs = np.zeros((n, *obs_space.shape), dtype=np.float32)
        self._last = self._obs
        self._ended = np.zeros(n, dtype=bool)
        self.actions: np.ndarray | None = None

    def feed(self, obs: np.ndarray, ended: np.ndarray | None = None) -> None:
        self._last, self._obs = self._obs, obs
        self._ended = np.zeros(self.num_envs, dtype=bool) if ended is None else ended

    def reset(self) -> np.ndarray:
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions)

    def step_wait(self):
        # a member's episode ended: its last observation is the one fed before (what the
        # wrappers put into terminal_observation; nothing here learns from it)
        infos = [{"terminal_observation": self._last[i]} if end else {} for i, end in enumerate(self._ended)]
        return self._obs, np.zeros(self.num_envs, dtype=np.float32), self._ended.copy(), infos

    def close(self) -> None:
        return None

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError(f"an ObservationFeed has no settable attribute {attr_name!r}")

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise AttributeError(f"an ObservationFeed has no method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


class ModelPolicy:
    """A model acting in one batched env through its run's wrapper chain (:class:`TrainedModel`).

    ``policy(obs)`` takes the env's observations ``(N, obs_dim)`` and returns the actions for
    the env, ``(N, act_dim)``; ``reset(mask)`` says which members start a new episode with the
    next observation (all, when ``mask`` is None). ``ValueError`` when the chain's observation
    is not the model's, or for observations of another shape."""

    def __init__(self, model: Any, feed: ObservationFeed, chain: VecEnv, name: str = "model",
                 wrappers: tuple[str, ...] = ()):
        self.model, self.feed, self.chain, self.name = model, feed, chain, name
        self.observation_space = feed.observation_space
        self.action_space = feed.action_space
        what = f"the env with the run's wrappers ({', '.join(wrappers) or 'none'})"
        for kind in ("observation", "action"):
            mine = tuple(getattr(model, f"{kind}_space").shape)
            theirs = tuple(getattr(chain, f"{kind}_space").shape)
            if mine != theirs:
                raise ValueError(f"model {name!r} {'observes' if kind == 'observation' else 'acts in'} shape "
                                 f"{mine}, {what} gives {theirs} (another obs_mode or env settings?)")
        self._shape = (feed.num_envs, *feed.observation_space.shape)
        self._fresh = True
        self._ended = np.zeros(feed.num_envs, dtype=bool)

    def __repr__(self) -> str:
        return f"ModelPolicy({self.name!r})"

    def __call__(self, obs: Any) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape != self._shape:
            raise ValueError(f"policy {self.name!r} expects observations of shape {self._shape}, got {obs.shape}")
        if self._fresh:
            self.feed.feed(obs)
            seen = self.chain.reset()
            self._fresh = False
        else:
            self.feed.feed(obs, self._ended)
            seen = self.chain.step_wait()[0]
        self._ended = np.zeros_like(self._ended)
        actions, _ = self.model.predict(seen, deterministic=True)
        self.chain.step_async(actions)
        return np.asarray(self.feed.actions, dtype=np.float32).reshape(self._shape[0], -1)

    def reset(self, mask: Any = None) -> None:
        if mask is None or np.all(mask):
            self._fresh = True
        else:
            self._ended |= np.asarray(mask, dtype=bool)


@dataclass
class TrainedModel:
    """A loaded model with what its run recorded (:func:`load_model`).

    Attributes:
        model: the SB3 model.
        algo: its algorithm.
        name: ``<algo>/<run folder>``.
        model_path: the model file.
        vecnormalize_path: the VecNormalize statistics applied (None: not normalised).
        hyperparams: the run's :class:`agents.hyperparameters.Hyperparams` (``config.yml``).
        wrappers: the run's wrapper chain, innermost first (``args.yml``).
    """

    model: Any
    algo: str
    name: str
    model_path: Path
    vecnormalize_path: Path | None
    hyperparams: Hyperparams
    wrappers: tuple[str, ...]

    @property
    def residual(self) -> Any:
        """The run's :class:`agents.residual.ResidualSpec` (None: the model's action is the duty)."""
        return self.hyperparams.residual

    def policy(self, env: Any) -> ModelPolicy:
        """The model acting in ``env`` (a batched env: Gymnasium ``VectorEnv`` or SB3 ``VecEnv``).

        ``TypeError`` for a single env (e.g. ``MagLevEnv``): the run's wrapper chain is a chain
        of SB3 VecEnvs, which needs the batch's ``num_envs``. ``ValueError`` for an env whose
        action is not the model's (a ``MagLevTwoCoil-v0`` model's two duties in ``MagLev-v0``)
        or whose observation the chain does not fit."""
        n = getattr(env, "num_envs", None)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
            raise TypeError(f"model {self.name!r} needs a batched env (a Gymnasium VectorEnv such as "
                            f"MagLevVectorEnv(num_envs=1), or an SB3 VecEnv), got {type(env).__name__}")
        feed = ObservationFeed(env)
        # every wrapper of the chain keeps the action's shape (a residual's correction is the
        # duty's): a model of the other env is named so here, not by the chain's later
        # complaint about the observation (VecNormalize's statistics, the frame stack's width)
        mine, theirs = tuple(self.model.action_space.shape), tuple(feed.action_space.shape)
        if mine != theirs:
            raise ValueError(f"model {self.name!r} acts on {_duties(mine)}, this env takes {_duties(theirs)}: "
                             "play it in the env it was trained in (the harness: "
                             f"compare_with_baselines(..., env_id={_ENV_OF_DUTIES.get(mine, '...')!r}))")
        try:
            chain = wrap(feed, self.hyperparams, self.wrappers, evaluation=True, vecnormalize_path=self.vecnormalize_path)
        except ValueError as exc:
            raise ValueError(f"model {self.name!r} does not fit this env: {exc}") from None
        return ModelPolicy(self.model, feed, chain, self.name, self.wrappers)


#: the env whose action has this shape: MagLev-v0's duty, MagLevTwoCoil-v0's two windings' duties
_ENV_OF_DUTIES = {(1,): "MagLev-v0", (2,): "MagLevTwoCoil-v0"}


def _duties(shape: tuple[int, ...]) -> str:
    """An action shape in words, with the env it belongs to where it is one of ours."""
    env = _ENV_OF_DUTIES.get(shape)
    return f"shape {shape}" + (f" ({env}'s {'duty' if shape == (1,) else 'two duties'})" if env else "")


def load_model(model_path: str | Path, vecnormalize_path: str | Path | None = None,
               device: str = "cpu") -> TrainedModel:
    """A saved SB3 model with its run's wrapper chain.

    The algorithm comes from the run's ``args.yml``, else from the file itself; the
    hyperparameters from ``config.yml`` (none: a bare model, no wrappers); the chain's order
    from ``args.yml``'s ``wrappers`` (runs from before it was recorded: the order train.py uses,
    :func:`agents.wrappers.wrapper_order`). ``vecnormalize_path`` defaults to the statistics saved
    with the model (:func:`agents.runs.statistics_for`); a bare model found next to statistics
    is normalised with them. ``ValueError`` for a missing or unreadable file (the model, or the
    run's ``args.yml`` or ``config.yml``), a run of another observation format (its ``args.yml``'s
    ``observation_format``, :func:`agents.runs.observation_format_error`), an ``args.yml`` naming unknown wrappers or
    a wrapper chain its ``config.yml``'s settings do not make, or a run trained with normalisation
    whose statistics are gone; ``TypeError`` when ``model_path`` or ``vecnormalize_path`` is not a path or
    ``device`` not a str.
    """
    for name, value in (("model_path", model_path), ("vecnormalize_path", vecnormalize_path)):
        if not isinstance(value, (str, os.PathLike)) and not (value is None and name == "vecnormalize_path"):
            raise TypeError(f"{name} must be a path (a str or a pathlib.Path), got {value!r}")
    if not isinstance(device, str):
        raise TypeError(f"device must be a str such as 'cpu', 'cuda' or 'auto', got {device!r}")
    path = Path(model_path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder; give the model file (e.g. {path}/<env_id>.zip)")
    found = model_file(path)  # the file, or SB3's convention: the path without .zip
    if found is None:
        raise ValueError(f"model file not found: {path}")
    path = found
    args = _read_run_file(path, "args.yml")
    mismatch = observation_format_error(path, args)
    if mismatch is not None:
        raise ValueError(mismatch)
    algo = args.get("algo") if args.get("algo") in ALGOS else model_file_algo(path)
    config = next((entry for entry in _read_run_file(path, "config.yml").values() if isinstance(entry, dict)), None)
    try:
        hp = Hyperparams.from_entry(algo, config) if config is not None else Hyperparams(algo=algo)
    except ValueError as exc:
        raise ValueError(f"the config.yml of {path}: {exc}") from None
    recorded = args.get("wrappers")
    order = tuple(recorded) if isinstance(recorded, list) else wrapper_order(hp)
    unknown = sorted(set(order) - set(WRAPPERS))
    if unknown:
        raise ValueError(f"the args.yml of {path} names unknown wrappers {unknown}; valid: {list(WRAPPERS)}")
    # a chain recorded by one run and settings of another (an edited or copied file): built from
    # both, a link without its setting takes the defaults (a residual's scale 0.3 for the run's
    # own) and a setting without its link is dropped, so the model would act otherwise unannounced
    # (not compared: the reward shift, which changes the training reward only, and a one-frame
    # stack, a zoo run's frame_stack: 1)
    unseen = {"reward_shift"} | (set() if hp.frame_stack > 1 else {"frame_stack"})
    if config is not None and isinstance(recorded, list) and set(order) - unseen != set(wrapper_order(hp)) - unseen:
        raise ValueError(f"the args.yml of {path} records the wrappers {list(order)}, but its config.yml's settings make "
                         f"{list(wrapper_order(hp))}: the two files are not one run's; put back the run's own files "
                         "(or retrain)")
    stats = Path(vecnormalize_path) if vecnormalize_path is not None else statistics_for(path)
    if config is None and stats is not None:  # a bare model saved with its statistics
        order += ("normalize",)
    if "normalize" not in order:
        stats = None
    elif stats is None:
        raise ValueError(f"{path} was trained with VecNormalize, but its statistics (vecnormalize.pkl) are not there")
    if not args and config is None and stats is None:
        # nothing tells a model trained under VecNormalize or observation wrappers from one trained
        # without: the file alone loads as the bare network
        warnings.warn(f"{path}: no run files beside it (args.yml, config.yml, vecnormalize.pkl): loaded as a bare model, "
                      "without wrappers or observation normalisation; one trained with them acts differently here "
                      "(give the model file in its run folder)", UserWarning, stacklevel=2)
    try:
        model = get_algo_class(algo).load(path, device=device)
    except Exception as exc:
        raise ValueError(f"cannot load {path} as a {algo} model: {type(exc).__name__}: {exc}") from None
    return TrainedModel(model, algo, f"{algo}/{_run_name(path)}", path, stats, hp, order)


def _run_name(path: Path) -> str:
    """The name of the run folder of the model file ``path`` (a checkpoint's: the folder above
    ``checkpoints``), by its absolute path: a model given relative to the current folder
    ("model.zip", "checkpoints/x.zip") has a parent "." whose name is "" (it was named "ppo/").
    A model in a filesystem root ("/model.zip", or a Windows drive's), whose folder has no name,
    is named by its file."""
    folder = Path(os.path.abspath(path)).parent
    run = folder.parent if folder.name == "checkpoints" else folder
    return run.name or path.stem


def _read_run_file(model_path: Path, name: str) -> dict:
    """The run file ``name`` that :func:`agents.runs.run_file_paths` finds first for
    ``model_path`` (next to the model, else one folder up, else a zoo run's folder of them), parsed: ``{}`` when there is none
    or it is empty (a bare model). ``ValueError`` when it exists but is not a YAML mapping, or,
    for ``config.yml``, holds no env entry (a mapping): loaded as a bare model instead, the
    model would run without its wrappers and with the default hyperparameters."""
    import yaml

    file = next(iter(run_file_paths(model_path, name)), None)
    if file is None:
        return {}
    try:
        table = read_run_file(file)  # a zoo run's too, in train.py's format
    except (yaml.YAMLError, UnicodeDecodeError, OSError) as exc:
        raise ValueError(f"the {name} of {model_path} ({file}) cannot be read: {type(exc).__name__}: {exc}") from None
    except ValueError as exc:
        raise ValueError(f"the {name} of {model_path} ({file}): {exc}") from None
    if table is None:
        return {}
    if not isinstance(table, dict):
        raise ValueError(f"the {name} of {model_path} ({file}) must be a YAML mapping, got {type(table).__name__} {table!r:.80}")
    if name == "config.yml" and table and not any(isinstance(v, dict) for v in table.values()):
        raise ValueError(f"the {name} of {model_path} ({file}) holds no env entry (e.g. 'MagLev-v0: {{...}}'), got {table!r:.80}")
    return table
