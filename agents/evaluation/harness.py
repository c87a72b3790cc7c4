"""Run any policy through the batched env on a scenario and compute its metrics.

One scenario = one ``MagLevVectorEnv(num_envs=episodes, **scenario.env_kwargs)``, reset once
with the scenario's seed and options, stepped until every member has finished its first
episode (the env autoresets in the same step, SAME_STEP mode: data after a member's first
``terminated | truncated`` is ignored, and the values of the step that ended it come from
``info["final_info"]``). The metrics use the true gap, reference, duty and current of the step
infos, never the observation (:mod:`.metrics`).

A policy is a callable ``obs (N, obs_dim) -> action (N, inputs)`` with an optional
``reset(mask)``; :mod:`.policies` turns names, model files and callables into one. A callable
given as a policy serves every scenario, whose ``N`` differ: one that keeps state clears it in
``reset(mask)``, called with every member at each scenario's start and with the finished ones
after; a factory (``factory=True``, or ``module:factory`` on the leaderboard) makes one per
scenario instead.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.final_info import step_values
from maglev_gym.checks import check_action_array, check_bool
from maglev_gym.physics.preset_file import same_preset

from .metrics import Trajectories, episode_metrics, rms_cap_mm, summarize
from .policies import PolicyEntry, resolve
from .scenarios import Scenario, success_bands

__all__ = ["ScenarioResult", "run_scenario", "run_suite", "make_env", "env_kwargs_for", "PolicyError"]


class PolicyError(RuntimeError):
    """A policy misbehaved (actions that are not real numbers, of the wrong shape or
    non-finite; an exception inside its call or its ``reset``)."""


@dataclass
class ScenarioResult:
    """Per-episode metrics, the scenario summary and the recorded trajectories."""

    scenario: str
    summary: dict[str, float]
    per_episode: dict[str, np.ndarray]
    trajectories: Trajectories = field(repr=False)
    seconds: float = 0.0


def env_kwargs_for(scenario: Scenario, preset: str | None = None, env_overrides: dict | None = None,
                   required: dict | None = None, policy: str = "the policy") -> dict[str, Any]:
    """The keyword arguments of the scenario's env.

    ``env_overrides`` are extra arguments under the scenario's own (the scenario wins on a
    clash; a sub-config of :data:`MERGED_SUB_CONFIGS` field by field); ``preset`` is the plant of a scenario that names none (one built for a preset,
    as :func:`.scenarios.default_suite`'s, must be run on it). ``required`` are the arguments ``policy`` needs
    (:attr:`.policies.PolicyEntry.env_kwargs`, a model's observation settings): they are added,
    and a different value from the scenario or the overrides is a ``ValueError`` naming both,
    as the policy would otherwise see an observation it was not trained on.
    """
    kw = merged_env_kwargs(env_overrides or {}, scenario.env_kwargs)
    if preset is not None:
        own = scenario.env_kwargs.get("preset")
        # one preset file however its path is spelt (./rig.yaml, an absolute path) is the same plant
        if own is not None and not same_preset(str(own), str(preset)):
            # its references, success band, pushes and plant ranges are scaled to its own plant
            raise ValueError(f"scenario {scenario.name!r} was built for preset {own!r}; for {preset!r} build the "
                             f"scenarios for it (default_suite({str(preset)!r}))")
        kw["preset"] = preset
    for key, value in (required or {}).items():
        if key in MERGED_SUB_CONFIGS and kw.get(key) is not None:  # a sub-config: field by field
            value, kw[key] = _fields(value), _fields(kw[key])
            clash = {f: v for f, v in value.items() if f in kw[key] and kw[key][f] != v}
            if clash:
                raise ValueError(f"scenario {scenario.name!r} runs with {key}={kw[key]!r}, but {policy} "
                                 f"needs {key} {clash!r} (the observation and action it was trained on)")
            kw[key] = {**kw[key], **value}
            continue
        if key in kw and kw[key] != value:
            raise ValueError(f"scenario {scenario.name!r} runs with {key}={kw[key]!r}, but {policy} "
                             f"needs {key}={value!r} (the observation it was trained on)")
        kw[key] = value
    return kw


#: The sub-configs merged field by field (a dataclass or a dict of its fields on either side);
#: ``reference`` is left whole (its value and its profile exclude each other), as are
#: ``effects`` (a list or a dict of the same names means the same).
MERGED_SUB_CONFIGS = ("drive", "sensor", "randomization", "reward")


def merged_env_kwargs(under: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over``'s keyword arguments over ``under``'s; a sub-config of
    :data:`MERGED_SUB_CONFIGS` given on both sides merged field by field, ``over``'s field
    winning: a scenario's delayed drive keeps a run's bipolar one."""
    kw = {**under, **over}
    for key in MERGED_SUB_CONFIGS:
        if key in over and key in under and over[key] is not None and under[key] is not None:
            kw[key] = {**_fields(under[key]), **_fields(over[key])}
    return kw


def _fields(sub: Any) -> Any:
    """A sub-config's given fields: a dict as it is, a dataclass's every field."""
    return dataclasses.asdict(sub) if dataclasses.is_dataclass(sub) else sub


def make_env(scenario: Scenario, preset: str | None = None, env_overrides: dict | None = None,
             required: dict | None = None, policy: str = "the policy") -> Any:
    """The scenario's batched env (its ``env_id``), with :func:`env_kwargs_for`'s keyword arguments."""
    from maglev_gym.envs import MagLevTwoCoilVectorEnv, MagLevVectorEnv

    kw = env_kwargs_for(scenario, preset, env_overrides, required, policy)
    cls = MagLevTwoCoilVectorEnv if scenario.env_id == "MagLevTwoCoil-v0" else MagLevVectorEnv
    return cls(num_envs=scenario.episodes, **kw)


def run_scenario(
    policy_or_factory: Any,
    scenario: Scenario,
    *,
    preset: str | None = None,
    factory: bool | None = None,
    env_overrides: dict | None = None,
) -> ScenarioResult:
    """Evaluate one policy on one scenario.

    Args:
        policy_or_factory: a policy callable, an object with ``build(env, scenario) -> policy``
            (a :class:`.policies.PolicyEntry`), or (``factory=True``) a function ``env -> policy``:
            either builds a fresh policy for the scenario's env (LQR designs from the env's
            params, ``dt`` and sensor). A name or a model path is :func:`.policies.resolve`'d.
        scenario: the scenario.
        preset: the plant of a scenario that names none (a scenario built for a preset refuses
            another: build the suite for it, ``default_suite(preset)``).
        factory: ``True``: ``policy_or_factory`` is a function ``env -> policy``, called once per
            scenario (a bool; ``None`` or ``False``: it is the policy itself).
        env_overrides: extra env keyword arguments; the scenario's own arguments take
            precedence. A :class:`.policies.PolicyEntry` adds its ``env_kwargs`` itself (a
            trained model's observation settings, which neither may contradict).
    """
    t0 = time.perf_counter()
    _check_run_args(factory, env_overrides)
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {scenario!r}")
    if isinstance(policy_or_factory, (str, Path)):
        policy_or_factory = resolve(policy_or_factory)
    entry = policy_or_factory if isinstance(policy_or_factory, PolicyEntry) else None
    return _play(policy_or_factory, scenario, factory, entry, _reset_env(scenario, preset, env_overrides, entry), t0)


def _play(policy_or_factory: Any, scenario: Scenario, factory: bool | None, entry: PolicyEntry | None,
          started: tuple[Any, np.ndarray, dict], t0: float) -> ScenarioResult:
    """:func:`run_scenario`'s episodes, on the env :func:`_reset_env` built and reset for the
    scenario (``started``: the env, its first observation and reset info), which it closes;
    ``t0`` the run's start (:func:`time.perf_counter`)."""
    env, obs, reset_info = started
    try:
        n = scenario.episodes
        # a module:factory entry's factory is the user's code: what it raises is the entry's
        # error, said as such (a bare KeyError on the board named neither the factory nor the entry)
        user_factory = entry is not None and entry.kind == "callable"
        if user_factory:
            policy = _from_factory(lambda: entry.build(env, scenario), f"policy {entry.name}: its factory (called with the "
                                   f"env of scenario {scenario.name!r}, it returns a policy)")
        elif hasattr(policy_or_factory, "build"):
            policy = policy_or_factory.build(env, scenario)
        elif factory:  # a policy given as a factory reads the env as observations
            policy = _from_factory(lambda: policy_or_factory(env), f"the factory {_name(policy_or_factory)} (factory=True: "
                                   "called with the env, it returns a policy)")
        else:
            policy = policy_or_factory
        if not callable(policy):  # e.g. factory=True given a policy: it returned its actions
            raise TypeError(f"the policy must be a callable obs -> action, got {type(policy).__name__}"
                            + (" from the factory (factory=True: policy_or_factory(env) must return a policy)" if factory else "")
                            + (f" from the factory of policy {entry.name} (module:factory: factory(env) must return a policy)"
                               if user_factory else ""))
        # the entry's name where there is one (the board's row; a policy's own may be "<lambda>"),
        # and the scenario and step where it misbehaved
        label = entry.name if entry is not None else _name(policy)
        reset = getattr(policy, "reset", None)
        if callable(reset):
            _reset(label, reset, np.ones(n, dtype=bool), f"scenario {scenario.name!r}, start")
        T = int(env.config.episode_steps)
        inputs = int(env.single_action_space.shape[0])
        keys = ("gap", "reference", "duty", "current", "power") + (("duty2",) if inputs == 2 else ())
        rec = {k: np.zeros((n, T)) for k in keys}
        lengths = np.zeros(n, dtype=int)
        term_first = np.zeros(n, dtype=bool)
        finished = np.zeros(n, dtype=bool)
        initial_gap = _initial_gap(scenario, reset_info)
        for k in range(T + 1):
            action = _call(policy, obs, n, inputs, label, f"scenario {scenario.name!r}, step {k}")
            obs, _, term, trunc, info = env.step(action)
            term = np.asarray(term, dtype=bool)
            done = term | np.asarray(trunc, dtype=bool)
            active = ~finished
            if k < T:
                values = step_values(info, tuple(rec), done)
                if values is None:
                    raise ValueError(f"the env's step info lacks one of {list(rec)}: not a MagLev env?")
                for key in rec:
                    rec[key][active, k] = values[key][active]
                lengths[active] += 1
            term_first |= active & term
            finished |= done
            if done.any() and callable(reset):
                _reset(label, reset, done, f"scenario {scenario.name!r}, after step {k}")
            if finished.all():
                break
        tr = Trajectories(
            dt=float(env.dt),
            gap=rec["gap"],
            reference=rec["reference"],
            duty=rec["duty"],
            current=rec["current"],
            lengths=lengths,
            terminated=term_first | ~finished,
            initial_gap=initial_gap,
            power=rec["power"],
            duty2=rec.get("duty2"),
        )
        bands = success_bands(float(env.params.z_max))  # a band left None follows the plant's travel
        per = episode_metrics(tr, success_band=bands["success_band"] if scenario.success_band is None else scenario.success_band,
                              abs_band=bands["abs_band"] if scenario.abs_band is None else scenario.abs_band)
        summary = {**summarize(per), "rms_cap_mm": rms_cap_mm(float(env.params.z_max))}
    finally:
        env.close()
    return ScenarioResult(scenario.name, summary, per, tr, time.perf_counter() - t0)


def _reset_env(scenario: Scenario, preset: str | None, env_overrides: dict | None,
               entry: PolicyEntry | None) -> tuple[Any, np.ndarray, dict]:
    """The scenario's env (:func:`make_env`) reset with its seed and options: ``(env, obs,
    reset_info)``. What the env refuses (its keyword arguments, a reference outside the travel)
    is raised naming the scenario."""
    env = None
    try:
        env = make_env(scenario, preset, env_overrides, entry.env_kwargs if entry else None,
                       f"policy {entry.name!r}" if entry else "the policy")
        obs, reset_info = env.reset(seed=scenario.seed, options=scenario.reset_options(env.params) or None)
    except (TypeError, ValueError) as exc:
        if env is not None:
            env.close()
        label = f"scenario {scenario.name!r}"
        if str(exc).startswith(label) or type(exc) not in (TypeError, ValueError):  # named already, or a subclass's own
            raise
        raise type(exc)(f"{label}: {exc}") from exc
    return env, obs, reset_info


def _check_run_args(factory: Any, env_overrides: Any) -> None:
    """``factory`` (None or a bool: ``"no"`` would be truthy) and ``env_overrides`` (None or
    a dict), before any env is built."""
    if factory is not None:
        check_bool("factory", factory)
    if env_overrides is not None and not isinstance(env_overrides, dict):
        raise TypeError(f"env_overrides must be a dict of env keyword arguments or None, got {env_overrides!r}")


def _initial_gap(scenario: Scenario, reset_info: dict) -> np.ndarray:
    """The members' start gaps [m]: the scenario's, else the batched reset info's ``state`` rows."""
    if scenario.initial_gaps is not None:
        return np.asarray(scenario.initial_gaps, dtype=float)
    return np.asarray(reset_info["state"], dtype=float)[:, 0].copy()


def _call(policy: Callable, obs: np.ndarray, n: int, inputs: int = 1, label: str | None = None,
          where: str | None = None) -> np.ndarray:
    """``policy(obs)`` as a float32 ``(n, inputs)`` array; a policy error naming ``label`` (the
    entry's name; default the policy's own) and ``where`` (scenario and step) otherwise."""
    who = f"policy {label or _name(policy)}"
    at = f" ({where})" if where else ""
    try:
        a = policy(obs)
    except Exception as exc:  # surface as a policy error naming the policy
        raise PolicyError(f"{who} raised {type(exc).__name__}: {exc}{at}") from exc
    if not (type(a) is np.ndarray and a.dtype.kind == "f"):  # the usual, a float array, goes straight through
        try:
            # strings, dicts, objects, bools, complex or ragged lists: numpy would cast some
            # (complex to its real part, "0.5" to a duty) and fail on others with its own error
            a = check_action_array("actions", a, f"({n}, {inputs})")
        except Exception as exc:  # numpy's conversion of the policy's object (a torch tensor that requires grad: RuntimeError)
            raise PolicyError(f"{who} returned unusable actions: {type(exc).__name__}: {exc}{at}") from exc
    if a.shape == (n,) and inputs == 1:
        a = a[:, None]
    if a.shape != (n, inputs):
        raise PolicyError(f"{who} returned actions of shape {a.shape}, expected ({n}, {inputs}){at}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        raise PolicyError(f"{who} returned non-finite actions for members {bad[:8].tolist()}"
                          + (f" and {bad.size - 8} more" if bad.size > 8 else "") + at)
    # float32, the action space's: a finite duty beyond float32's range is clipped (the env clips
    # to the drive's range anyway), not turned into inf
    limit = np.finfo(np.float32).max
    return np.clip(a, -limit, limit).astype(np.float32)


def _from_factory(make: Callable[[], Any], what: str) -> Any:
    """``make()``, a factory's policy; what it raises surfaced as a policy error naming ``what``."""
    try:
        return make()
    except Exception as exc:
        raise PolicyError(f"{what} raised {type(exc).__name__}: {exc}") from exc


def _reset(label: str, reset: Callable, mask: np.ndarray, where: str | None = None) -> None:
    """``reset(mask)`` (a policy's), its exception surfaced as a policy error naming ``label``."""
    try:
        reset(mask)
    except Exception as exc:
        raise PolicyError(f"policy {label}'s reset raised {type(exc).__name__}: {exc}"
                          + (f" ({where})" if where else "")) from exc


def _name(policy: Any) -> str:
    return getattr(policy, "name", None) or getattr(policy, "__name__", None) or type(policy).__name__


def run_suite(
    policy_or_factory: Any,
    scenarios: list[Scenario],
    *,
    preset: str | None = None,
    factory: bool | None = None,
    env_overrides: dict | None = None,
    progress: bool | Callable[[Scenario], Any] = False,
) -> dict[str, ScenarioResult]:
    """:func:`run_scenario` on every scenario, in order; ``{name: result}``. Every scenario's
    env is built and reset first, so what one of them refuses is raised, naming it, before any
    episode runs. ``progress``: a progress bar (True), or a function called with each scenario
    once it has run."""
    scenarios = _check_scenarios(scenarios)
    _check_run_args(factory, env_overrides)
    if not callable(progress):
        check_bool("progress", progress)
    if isinstance(policy_or_factory, (str, Path)):
        policy_or_factory = resolve(policy_or_factory)
    # every scenario's env built and reset before any episode runs, and each then played: a bad
    # one late in the suite (an unknown effect, a reference outside the travel) fails before the
    # others have run
    entry = policy_or_factory if isinstance(policy_or_factory, PolicyEntry) else None
    started: list[tuple[Any, np.ndarray, dict]] = []
    build_seconds = []  # counted in each result's seconds, as run_scenario counts them
    bar = None
    try:
        for s in scenarios:
            t0 = time.perf_counter()
            started.append(_reset_env(s, preset, env_overrides, entry))
            build_seconds.append(time.perf_counter() - t0)
        if progress is True:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(scenarios), desc="scenarios", leave=False)
        results = {}
        for k, s in enumerate(scenarios):
            results[s.name] = _play(policy_or_factory, s, factory, entry, started[k], time.perf_counter() - build_seconds[k])
            if bar is not None:
                bar.update(1)
            elif callable(progress):
                progress(s)
    finally:
        for env, _, _ in started:  # those a failure left unplayed (closing a played env again is harmless)
            env.close()
        if bar is not None:
            bar.close()
    return results


def _check_scenarios(scenarios: Any) -> list[Scenario]:
    """``scenarios`` as a list if it is a list or tuple of :class:`Scenario` (a name such as
    ``"hold"`` is not: :func:`.scenarios.select` picks scenarios by name)."""
    if isinstance(scenarios, (str, bytes)) or not isinstance(scenarios, Sequence):
        raise TypeError(f"scenarios must be a list of Scenario (select(suite, names) picks them by name), "
                        f"got {scenarios!r}")
    for k, s in enumerate(scenarios):
        if not isinstance(s, Scenario):
            raise TypeError(f"scenarios[{k}] must be a Scenario, got {s!r}")
    names = [s.name for s in scenarios]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:  # the results are keyed by name: the later would replace the earlier
        raise ValueError(f"scenario names must be unique in a suite, got {twice} more than once")
    return list(scenarios)
