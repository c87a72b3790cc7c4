"""Built-in policies and the registry that turns an entry (name, model file, callable) into one.

An *entry* is what the leaderboard ranks; :func:`resolve` accepts

* a built-in name: ``lqr``, ``lqr-scheduled`` (:mod:`agents.lqr`), ``constant`` (the nominal
  equilibrium duty at the preset's nominal gap, open loop), ``random`` (uniform duty,
  seeded by the scenario);
* a path to an SB3 model file (``.zip``), loaded with :func:`agents.loading.load_model`: for
  each env the run's wrapper chain is rebuilt around it (VecNormalize statistics, frame stack,
  a residual agent's LQR controller designed for that env);
* a callable ``obs (N, obs_dim) -> action (N, 1)`` (optionally with ``reset(mask)``);
* a :class:`PolicyEntry` (passed through).

``PolicyEntry.build(env, scenario)`` returns a fresh policy for the scenario's env (the LQR
entries are designed from the env's ``params``, ``dt``, ``sensor`` and ``config``).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.algorithms import model_file_algo
from maglev_gym import physics
from maglev_gym.checks import check_number

__all__ = [
    "BUILTINS",
    "PolicyEntry",
    "ConstantPolicy",
    "RandomPolicy",
    "resolve",
    "sb3_entry",
]


class ConstantPolicy:
    """Open loop: always the duty that holds the nominal plant at ``gap`` (default: nominal)."""

    name = "constant"

    def __init__(self, params: physics.PlantParams, gap: float | None = None) -> None:
        duty = physics.equilibrium(params, gap=params.z_nominal if gap is None else gap).duty
        #: the duty of each winding (one for the one-coil plant)
        self.duties = np.atleast_1d(np.asarray(duty, dtype=float))
        self.duty = float(self.duties[0])

    def __call__(self, obs: Any) -> np.ndarray:
        obs = np.asarray(obs)
        n = 1 if obs.ndim == 1 else obs.shape[0]
        out = np.broadcast_to(self.duties, (n, self.duties.size)).astype(np.float32)
        return out[0] if obs.ndim == 1 else out

    def reset(self, mask: Any = None) -> None:
        """Nothing to reset (no state), for the harness's ``reset(mask)`` call."""
        return None


class RandomPolicy:
    """Uniform random duty in the drive's ``[low, 1]`` (``low``: its lowest duty, 0; a bipolar
    drive's -1, so that the baseline spans both polarities) from its own seeded generator."""

    name = "random"

    def __init__(self, seed: int | None = 0, inputs: int = 1, low: float = 0.0) -> None:
        self.rng = np.random.default_rng(seed)
        self.inputs = int(inputs)
        self.low = check_number("low", low, -1.0, 0.0)

    def __call__(self, obs: Any) -> np.ndarray:
        obs = np.asarray(obs)
        n = 1 if obs.ndim == 1 else obs.shape[0]
        out = self.rng.uniform(self.low, 1.0, size=(n, self.inputs)).astype(np.float32)
        return out[0] if obs.ndim == 1 else out

    def reset(self, mask: Any = None) -> None:
        """Nothing to reset: the generator goes on (seeded once, at construction)."""
        return None


@dataclass
class PolicyEntry:
    """A named leaderboard entry: ``build(env, scenario) -> policy``.

    Attributes:
        name: shown on the leaderboard.
        kind: ``"builtin"``, ``"sb3"`` or ``"callable"``.
        source: where it comes from (a model path, ``"agents.lqr"``...).
        factory: ``(env, scenario) -> policy``.
        env_kwargs: env keyword arguments the policy needs in every env it runs in (a trained
            model's observation settings, :data:`agents.runs.OBSERVATION_ENV_KEYS` from its
            ``args.yml``); the harness builds each scenario's env with them.
    """

    name: str
    kind: str
    source: str
    factory: Callable[[Any, Any], Any] = field(repr=False)
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def build(self, env: Any, scenario: Any = None) -> Any:
        """A fresh policy for ``env`` (a scenario's batched env): ``factory(env, scenario)``."""
        return self.factory(env, scenario)


# The entries' factories are module-level functions (bound with functools.partial) or
# instances of module-level classes, not closures or lambdas: an entry then pickles, so that it
# can be handed to another process (concurrent.futures.ProcessPoolExecutor, multiprocessing's
# spawn and forkserver workers, Ray), which a local function cannot be.


def _build_lqr(scheduled: bool, env: Any, scenario: Any) -> Any:
    from agents.lqr import LQRController

    return LQRController.from_env(env, scheduled=scheduled)


def _lqr(scheduled: bool) -> Callable[[Any, Any], Any]:
    return functools.partial(_build_lqr, scheduled)


def _constant(env: Any, scenario: Any) -> ConstantPolicy:
    return ConstantPolicy(env.params)


def _random(env: Any, scenario: Any) -> RandomPolicy:
    inputs = int(getattr(env, "single_action_space", None).shape[0]) if hasattr(env, "single_action_space") else 1
    low = float(getattr(env, "unwrapped", env).drive.w_min)  # the drive's lowest duty (-1: bipolar)
    return RandomPolicy(None if scenario is None else int(scenario.seed), inputs, low)


BUILTINS: dict[str, PolicyEntry] = {
    "lqr": PolicyEntry("lqr", "builtin", "agents.lqr (nominal-gap design)", _lqr(False)),
    "lqr-scheduled": PolicyEntry("lqr-scheduled", "builtin", "agents.lqr (gain-scheduled)", _lqr(True)),
    "constant": PolicyEntry("constant", "builtin", "nominal equilibrium duty, open loop", _constant),
    "random": PolicyEntry("random", "builtin", "uniform duty", _random),
}


def sb3_entry(
    model_path: str | Path,
    name: str | None = None,
    vecnormalize_path: str | Path | None = None,
) -> PolicyEntry:
    """An SB3 model file as an entry. The model is loaded (once) on the first ``build``; each
    ``build(env)`` rebuilds the run's wrappers around ``env`` (:meth:`agents.loading.TrainedModel.policy`),
    and a model that does not observe what they give is a ``ValueError`` naming both shapes.

    The entry's ``env_kwargs`` are the observation settings the run was trained with (its
    ``args.yml``, :func:`agents.runs.observation_env_kwargs`), so every caller of the
    harness gives the model the observation it knows.
    """
    from agents.runs import observation_env_kwargs  # PyYAML only: no torch before a build

    path = Path(model_path)
    build = _ModelPolicy(path, vecnormalize_path)
    return PolicyEntry(name or str(path), "sb3", str(path), build, observation_env_kwargs(path))


class _ModelPolicy:
    """An SB3 model file's factory ``(env, scenario) -> policy``: the model loaded on the first
    call, once. A pickled copy holds the paths, not the loaded model (torch's modules and
    optimizer), and loads it again at its own first call."""

    def __init__(self, path: Path, vecnormalize_path: str | Path | None) -> None:
        self.path = path
        self.vecnormalize_path = vecnormalize_path
        self._model: Any = None

    def __call__(self, env: Any, scenario: Any) -> Any:
        if self._model is None:
            from agents.loading import load_model  # lazy: torch and SB3 only for model entries

            self._model = load_model(self.path, self.vecnormalize_path)
        return self._model.policy(env)

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_model": None}


#: ``package.module:attribute``: a policy factory to import (:func:`imported_entry`)
_FACTORY_NAME = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*")


def imported_entry(spec: str, name: str | None = None) -> PolicyEntry:
    """The entry of ``"module:factory"``: ``factory`` imported from ``module`` (found on
    ``sys.path``, which holds the current folder for ``python -m``) and called with each
    scenario's env, ``factory(env) -> policy``, a policy made anew per scenario (a class whose
    ``__init__`` takes the env, say: ``env.decode_obs`` reads the observation). The policy is a
    callable ``obs (N, obs_dim) -> actions (N, 1)``, with ``reset(mask)`` if it keeps state."""
    import importlib

    module_name, attr = spec.split(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # the user's module: any error in it is theirs to see
        raise ValueError(f"policy {spec!r}: cannot import {module_name!r}: {type(exc).__name__}: {exc}") from exc
    if not hasattr(module, attr):
        raise ValueError(f"policy {spec!r}: {module_name!r} has no callable {attr!r} (a factory(env) -> policy)")
    factory = getattr(module, attr)
    if not callable(factory):  # it is there: saying it is missing sent the user looking for a typo
        raise ValueError(f"policy {spec!r}: {module_name}.{attr} is not callable ({type(factory).__name__} "
                         f"{factory!r:.60}); expected a factory(env) -> policy")
    return PolicyEntry(name or spec, "callable", spec, functools.partial(_call_factory, factory))


def _call_factory(factory: Callable[[Any], Any], env: Any, scenario: Any) -> Any:
    """An imported entry's factory ``(env, scenario) -> policy``: ``factory(env)``."""
    return factory(env)


def _given_policy(policy: Any, env: Any, scenario: Any) -> Any:
    """A callable entry's factory ``(env, scenario) -> policy``: the callable itself."""
    return policy


def resolve(entry: Any, name: str | None = None) -> PolicyEntry:
    """A :class:`PolicyEntry` from a built-in name, a model path (or a run folder: its
    ``best_model.zip``, else its final model), ``"module:factory"`` (:func:`imported_entry`), a
    callable or an entry.

    Raises:
        ValueError: an unknown name (listing the built-ins), a missing model file or one that
            is not a readable Stable-Baselines3 model, a factory that does not import.
    """
    if isinstance(entry, PolicyEntry):
        return entry
    if isinstance(entry, (str, Path)):
        s = str(entry)
        if s in BUILTINS:
            return BUILTINS[s]
        p = Path(s)
        from agents.runs import model_file, run_model_file

        if p.is_dir():  # a run folder: the model train.py's final evaluation chose
            p = run_model_file(p)
        found = model_file(p)
        if p.suffix == ".zip" or found is not None:
            if found is None:
                raise ValueError(f"model file not found: {p}")
            # SB3's convention, the path without .zip, named as the file itself: the run's files
            # beside it (args.yml: the env settings it was trained with) are found from that
            p = found
            model_file_algo(p)  # a readable SB3 model file (no torch)
            return sb3_entry(p, name)
        if _FACTORY_NAME.fullmatch(s):
            return imported_entry(s, name)
        raise ValueError(f"unknown policy {s!r}: not a built-in ({sorted(BUILTINS)}), a model file nor "
                         "module:factory")
    if callable(entry):
        label = name or getattr(entry, "name", None) or getattr(entry, "__name__", type(entry).__name__)
        return PolicyEntry(str(label), "callable", repr(entry), functools.partial(_given_policy, entry))
    raise ValueError(f"cannot make a policy from {entry!r}")
