"""An SB3 ``VecEnv`` over a native batched Gymnasium env, and the factory train.py uses.

* :class:`SB3VecEnvAdapter` presents any ``gymnasium.vector.VectorEnv`` as an SB3 ``VecEnv``
  without splitting it into single envs. ``SAME_STEP`` autoreset (``MagLevVectorEnv``) maps
  directly onto SB3's semantics; ``NEXT_STEP`` and ``DISABLED`` envs are supported when they
  accept ``reset(options={"reset_mask": mask})`` (Gymnasium's ``SyncVectorEnv`` /
  ``AsyncVectorEnv``): the adapter resets the finished members itself on the step they end.
* :func:`make_vec_env_for_sb3` builds one (wrapped in ``VecMonitor`` for episode statistics).
* :func:`terminated_from_infos` reads SB3's per-member ``TimeLimit.truncated`` flags back.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from agents.final_info import masked_off, member_info, member_value
from maglev_gym.checks import check_bool, check_int

__all__ = ["SB3VecEnvAdapter", "ensure_registered", "make_vec_env_for_sb3", "sb3_can_follow", "terminated_from_infos"]


def ensure_registered(env_id: str) -> None:
    """Import the project's env package so that MagLev ids are registered (no-op otherwise)."""
    if not isinstance(env_id, str):
        raise TypeError(f"env_id must be a registered Gymnasium env id (a str such as 'MagLev-v0'), got {env_id!r}")
    if env_id in gym.registry:
        return
    if env_id.startswith("MagLev") or ":" not in env_id:
        try:
            import maglev_gym  # noqa: F401  (registers MagLev-v0 on import)
            import maglev_gym.envs  # noqa: F401
        except ImportError:
            pass


def _same_options(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two reset options dicts hold the same keys and values (arrays compared by value)."""
    if set(a) != set(b):
        return False
    try:
        return all(np.array_equal(np.asarray(a[k]), np.asarray(b[k])) for k in a)
    except (TypeError, ValueError):  # values numpy cannot compare: compared as objects
        return all(a[k] == b[k] for k in a)


class SB3VecEnvAdapter(VecEnv):
    """An SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` (one batched env, no per-member copies).

    Semantics are those of SB3's ``DummyVecEnv``: ``reset()`` returns observations only and keeps
    the reset infos in ``reset_infos``; ``step_wait()`` returns ``(obs, rewards, dones, infos)``
    with ``dones = terminated | truncated``, and for each finished member the returned observation
    is already the first of its next episode, ``infos[i]["terminal_observation"]`` is the last
    observation of the one that ended and ``infos[i]["TimeLimit.truncated"]`` is ``truncated and
    not terminated``. Seeds given to :meth:`seed` are used at the next :meth:`reset`: a
    Gymnasium sync vector env gets one per member (``seed + k`` for member ``k``, SB3's
    convention), a native batched env the first one alone (one generator draws every member's
    episodes, :class:`~maglev_gym.envs.MagLevVectorEnv`). Options given to :meth:`set_options`
    (one dict per member, SB3's convention) reach the next :meth:`reset` as one dict: the same
    for every member as it is, and for a native batched env members' own values of the same
    keys as its per-member arrays (a reference, a start gap or a state each); other differences
    (some members without an option, a sync vector env, which hands one dict to every member)
    are a ``ValueError``. After an autoreset, ``reset_infos[i]``
    is the new episode's reset info where the env's step info carries it (Gymnasium's convention),
    and empty for :class:`~maglev_gym.envs.MagLevVectorEnv` (its step info keeps the ended step's values).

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
        self.autoreset_mode = _autoreset_mode(venv)
        self._masked_reset = self.autoreset_mode != AutoresetMode.SAME_STEP
        self._ended_step_info = _keeps_ended_step_info(venv)  # its autoreset steps' info: no reset info
        if not sb3_can_follow(venv):
            raise ValueError(
                f"{type(venv.unwrapped).__name__} uses autoreset mode {self.autoreset_mode.value!r} "
                "and does not declare reset(options={'reset_mask': ...}) support; SB3 needs the "
                "next episode's first observation on the step an episode ends. Use an env with "
                "metadata['autoreset_mode'] = AutoresetMode.SAME_STEP, or a SyncVectorEnv "
                "(gymnasium.make_vec(..., vectorization_mode='sync', vector_kwargs="
                "{'autoreset_mode': AutoresetMode.SAME_STEP}))."
            )
        self.info_keys: tuple[str, ...] | str = _check_info_keys(info_keys)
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
        elif self._is_sync():
            seed = [None if s is None else int(s) for s in seeds]
        else:
            # a native batched env takes one int and derives the members' streams from it
            seed = int(next(s for s in seeds if s is not None))
        options = self._merged_options()
        obs, info = self.venv.reset(seed=seed, options=options)
        n = self.num_envs
        self.reset_infos = [member_info(info, i, n) for i in range(n)] if info else [{} for _ in range(n)]
        self.last_info = info
        self.last_terminated = np.zeros(n, dtype=bool)
        self.last_truncated = np.zeros(n, dtype=bool)
        self._reset_seeds()
        self._reset_options()
        return obs

    def _merged_options(self) -> dict[str, Any] | None:
        """The members' reset options (:meth:`set_options`) as the one dict the vector env takes."""
        # an option of None is one not given, as the env reads it
        given = [{k: v for k, v in o.items() if v is not None} if o else {} for o in (self._options or [])]
        if not any(given):
            return None
        if all(_same_options(o, given[0]) for o in given):
            return given[0]
        name = type(self.venv.unwrapped).__name__
        if not _is_maglev_vector_env(self.venv):
            raise ValueError(f"reset options differ between members ({given}): {name} takes one options dict for every "
                             "member (set_options(one dict))")
        keys = set(given[0])
        if not all(set(o) == keys for o in given):
            raise ValueError(f"reset options give members different keys ({given}): {name} takes each option for every "
                             "member or for none (a value per member)")
        return {key: np.stack([np.asarray(o[key], dtype=float) for o in given]) for key in sorted(keys)}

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
            infos = [member_info(info, i, n) for i in range(n)]
        elif keys:
            present = [k for k in keys if k in info]
            # masked off: no value for that member (not a zero episode for one whose episode goes on)
            infos = [{k: member_value(info[k], i, n) for k in present if not masked_off(info, k, i, n)}
                     for i in range(n)]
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
                    infos[i].update(member_info(step_info, i, n))
                    infos[i]["terminal_observation"] = final_obs[i]
                    self.reset_infos[i] = member_info(rinfo, i, n) if rinfo else {}
            else:
                final_obs = info.get("final_obs")
                final_info = info.get("final_info")
                if final_obs is None:
                    raise RuntimeError(
                        "a SAME_STEP vector env ended an episode without info['final_obs']"
                    )
                for i in idx:
                    if final_info is not None:
                        # the ended step's info, as DummyVecEnv's: info_keys' copies of the step
                        # info hold final_obs and final_info there, and a sync env's step info is
                        # the next episode's reset info (left out); MagLevVectorEnv's is the ended
                        # step's own, with what vector wrappers add (RecordEpisodeStatistics'
                        # episode, not in final_info): kept
                        kept = {k: v for k, v in infos[i].items() if k not in ("final_obs", "final_info")} \
                            if self._ended_step_info else {}
                        infos[i] = {**kept, **member_info(final_info, i, n)}
                    infos[i]["terminal_observation"] = np.asarray(final_obs[i])
                    # a SAME_STEP env's info at an autoreset is the new episode's reset info
                    # (Gymnasium's convention), but MagLevVectorEnv's keeps the ended step's values
                    # (its docs): no reset info to give (final_info skipped: the nested, costly part)
                    self.reset_infos[i] = {} if self._ended_step_info else member_info(info, i, n, skip=("final_obs", "final_info"))
            for i in idx:
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ---- attributes and methods -------------------------------------------------------
    def _is_sync(self) -> bool:
        return _is_sync(self.venv)

    def _every_member(self, idx: Any) -> bool:
        """Whether the indices ``idx`` name every member (each once)."""
        return sorted(idx) == list(range(self.num_envs))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute per member. A native batched env holds one value for all members (its own
        attribute, or its vector wrappers', repeated); a Sync env asks the requested sub-envs,
        an Async env all of them."""
        idx = self._get_indices(indices)
        if self._is_sync() and attr_name not in ("render_mode", "metadata"):
            base = self.venv.unwrapped  # a Gymnasium vector wrapper around it has no get_attr
            if isinstance(base, gym.vector.SyncVectorEnv):  # the requested members alone, as DummyVecEnv
                return [base.envs[i].get_wrapper_attr(attr_name) for i in idx]
            values = base.get_attr(attr_name)
            return [values[i] for i in idx]
        value = getattr(_holder(self.venv, attr_name), attr_name)
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute per member, as SB3's ``DummyVecEnv`` does: one the envs do not have yet
        is created. Sync/Async: on the requested sub-envs (an async env's subset of members keeps
        the others' current values, so there the attribute must exist). Native batched env: once,
        for all members, on the layer of its vector wrappers that has it, else the env where its
        ``set_wrapper_attr`` takes it (a setting's name, which it refuses), else the outermost
        (Gymnasium's ``set_wrapper_attr``)."""
        idx = list(self._get_indices(indices))
        if self._is_sync():
            base = self.venv.unwrapped  # a Gymnasium vector wrapper around it has no set_attr
            if isinstance(base, gym.vector.SyncVectorEnv):
                for i in idx:
                    base.envs[i].set_wrapper_attr(attr_name, value)
                return
            # Gymnasium's set_attr takes a value per member: the current ones where not asked for
            # (read only then: reading an attribute that does not exist yet raises)
            values = [value] * self.num_envs if self._every_member(idx) else list(base.get_attr(attr_name))
            for i in idx:
                values[i] = value
            base.set_attr(attr_name, values)
            return
        if not self._every_member(idx):
            raise ValueError(
                f"{type(self.venv).__name__} is one batched env: set_attr({attr_name!r}) applies to "
                "all members, so indices must be None or all of them"
            )
        layer = _holder(self.venv, attr_name)
        if not hasattr(layer, attr_name):  # no layer has it: the env's own set_wrapper_attr may take it
            claim = getattr(self.venv.unwrapped, "set_wrapper_attr", None)  # (MagLevCore's refuses a setting)
            if claim is not None and claim(attr_name, value, force=False):
                return
        setattr(layer, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method. Sync: on each requested sub-env, as ``DummyVecEnv``. Async: on every
        sub-env (Gymnasium's ``call`` reaches all of them), so ``indices`` must be None or all
        of them: a method called on members not asked for would change them too. Native
        batched env: once on the batch, its result repeated for each requested index."""
        idx = self._get_indices(indices)
        if self._is_sync():
            base = self.venv.unwrapped  # a Gymnasium vector wrapper around it has no call
            if isinstance(base, gym.vector.SyncVectorEnv):
                return [base.envs[i].get_wrapper_attr(method_name)(*method_args, **method_kwargs) for i in idx]
            if not self._every_member(idx):
                raise ValueError(f"{type(base).__name__} calls {method_name!r} on every member: indices must be None "
                                 f"or all of them, got {list(idx)}")
            results = base.call(method_name, *method_args, **method_kwargs)
            return [results[i] for i in idx]
        result = getattr(_holder(self.venv, method_name), method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        idx = self._get_indices(indices)
        if self._is_sync() and hasattr(self.venv.unwrapped, "envs"):
            from stable_baselines3.common.env_util import is_wrapped

            envs = self.venv.unwrapped.envs
            return [is_wrapped(envs[i], wrapper_class) for i in idx]
        return [False for _ in idx]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """The env's frames, one per member (a native batched env and Gymnasium's vector envs
        return them so). SB3's ``render`` tiles them (one member's frame as it is), one
        render of the env a call."""
        frames = self.venv.render()
        if frames is None:
            return [None for _ in range(self.num_envs)]
        return list(frames)


def _holder(venv: gym.vector.VectorEnv, name: str) -> gym.vector.VectorEnv:
    """The layer of ``venv``'s Gymnasium vector wrappers, outermost first, that has attribute
    ``name`` (Gymnasium's ``get_wrapper_attr`` order); the outermost where none has it. A
    ``VectorWrapper`` forwards no attribute of the env it wraps (``RecordEpisodeStatistics`` has
    no ``config``), and an attribute set on it would not reach the env."""
    layer = venv
    while not hasattr(layer, name) and isinstance(layer, gym.vector.VectorWrapper):
        layer = layer.env
    return layer if hasattr(layer, name) else venv


def _check_info_keys(info_keys: Any) -> tuple[str, ...] | str:
    """``"all"``, or ``info_keys`` as a tuple of str. Any other str is refused: iterated, it
    would be its characters, and the member infos would be silently empty."""
    if isinstance(info_keys, str):
        if info_keys == "all":
            return "all"
        raise TypeError(f"info_keys must be 'all' or a sequence of step-info keys (e.g. ({info_keys!r},)), "
                        f"not the single str {info_keys!r}")
    if isinstance(info_keys, (dict, set, frozenset)) or not isinstance(info_keys, Sequence):
        raise TypeError(f"info_keys must be 'all' or a sequence (list or tuple) of step-info keys, got {info_keys!r}")
    bad = [k for k in info_keys if not isinstance(k, str)]
    if bad:
        raise TypeError(f"info_keys must hold str keys, got {bad!r} in {info_keys!r}")
    return tuple(info_keys)


def terminated_from_infos(dones: Sequence[bool], infos: Sequence[dict]) -> np.ndarray:
    """``(N,)`` bool: the members whose episode ended by termination, not by a time limit
    (SB3's ``infos[i]["TimeLimit.truncated"]``)."""
    return np.array([bool(d) and not info.get("TimeLimit.truncated", False) for d, info in zip(dones, infos, strict=True)],
                    dtype=bool)


def _autoreset_mode(venv: gym.vector.VectorEnv) -> AutoresetMode:
    mode = venv.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    return mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)


def _keeps_ended_step_info(venv: gym.vector.VectorEnv) -> bool:
    """Whether ``venv``'s info on an autoreset step holds the ended step's values rather than the
    new episode's reset info (:class:`~maglev_gym.envs.MagLevVectorEnv`: building every
    restarted member's reset info would cost the step)."""
    return _is_maglev_vector_env(venv)


def _is_maglev_vector_env(venv: gym.vector.VectorEnv) -> bool:
    """Whether ``venv`` is the project's native batched env (:class:`~maglev_gym.envs.MagLevVectorEnv`)."""
    from maglev_gym.envs import MagLevVectorEnv

    return isinstance(venv.unwrapped, MagLevVectorEnv)


def _is_sync(venv: gym.vector.VectorEnv) -> bool:
    return isinstance(venv.unwrapped, (gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv))


def sb3_can_follow(venv: gym.vector.VectorEnv) -> bool:
    """Whether :class:`SB3VecEnvAdapter` can give SB3 the next episode's first observation on
    the step an episode ends: a SAME_STEP autoreset, or a NEXT_STEP env it can reset by mask
    (a Gymnasium sync/async env, or one declaring ``metadata["reset_mask"]``)."""
    return (_autoreset_mode(venv) == AutoresetMode.SAME_STEP or _is_sync(venv)
            or bool(venv.metadata.get("reset_mask", False)))


def make_vec_env_for_sb3(
    env_id: str = "MagLev-v0",
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict | None = None,
    monitor: bool = True,
    info_keys: Sequence[str] | str = (),
) -> VecEnv:
    """One batched env for SB3: the id's ``vector_entry_point`` when it has one that SB3 can
    follow (SAME_STEP autoreset or a reset mask: MagLev-v0), else a ``SyncVectorEnv`` of single
    envs with SAME_STEP autoreset (CartPole-v1, whose native one autoresets a step late); wrapped in ``VecMonitor`` (episode
    reward/length for SB3's logger) unless ``monitor=False``. ``seed`` (``None`` or an integer
    >= 0, Gymnasium's range) applies at the first reset.

    Raises:
        TypeError, ValueError: an argument of the wrong type or out of range (``env_id`` a str,
            ``n_envs`` an integer >= 1, ``env_kwargs`` a dict or ``None``, ``monitor`` a bool,
            ``info_keys`` as in :class:`SB3VecEnvAdapter`), before any env is made.
    """
    # Checked before any env is made: a bad seed would otherwise surface after the envs are
    # built, as a str concatenation error or Gymnasium's own error, and True would be seed 1.
    ensure_registered(env_id)
    n_envs = check_int("n_envs", n_envs, 1)
    if seed is not None:
        seed = check_int("seed", seed, 0)
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise TypeError(f"env_kwargs must be a dict of the env's keyword arguments or None, got {env_kwargs!r}")
    if env_kwargs and "autoreset_mode" in env_kwargs:
        raise ValueError(f"env_kwargs autoreset_mode={env_kwargs['autoreset_mode']!r}: SB3 follows episodes "
                         "through a SAME_STEP autoreset, which this adapter sets; allowed: leave it out")
    monitor = check_bool("monitor", monitor)
    _check_info_keys(info_keys)
    env_kwargs = dict(env_kwargs or {})
    spec = gym.spec(env_id)
    venv = None
    if spec.vector_entry_point is not None:
        venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        if not sb3_can_follow(venv):
            venv.close()  # a native vector env SB3 cannot follow (CartPole-v1's, NEXT_STEP): single envs instead
            venv = None
    if venv is None:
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
