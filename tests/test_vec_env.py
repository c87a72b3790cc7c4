"""agents.vec_env.SB3VecEnvAdapter: SB3 VecEnv semantics over Gymnasium vector envs.

A toy native batched env with known trajectories pins the semantics exactly; Gymnasium's own
CartPole / Pendulum vector envs are compared step by step with SB3's DummyVecEnv of single envs;
MagLev-v0 is checked when it is installed.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from agents.vec_env import SB3VecEnvAdapter, make_vec_env_for_sb3


class CounterVectorEnv(gym.vector.VectorEnv):
    """obs = (t, episode, member); member k terminates at t == term_at[k] (if > 0) and is
    truncated at t == max_steps; SAME_STEP autoreset with ``final_obs`` / ``final_info``."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs=3, max_steps=5, term_at=(0, 3, 7)):
        self.num_envs = num_envs
        self.max_steps = max_steps
        self.term_at = np.asarray(term_at[:num_envs])
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        self.last_seed = "unset"
        self.t = np.zeros(num_envs, dtype=int)
        self.ep = np.zeros(num_envs, dtype=int)

    def _obs(self):
        return np.stack([self.t, self.ep, np.arange(self.num_envs)], axis=1).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        self.last_seed = seed
        self.t[:] = 0
        self.ep[:] = 0
        return self._obs(), {"start": np.full(self.num_envs, 7.0), "_start": np.ones(self.num_envs, bool)}

    def step(self, actions):
        assert np.shape(actions) == (self.num_envs, 1)
        self.t += 1
        terminated = (self.term_at > 0) & (self.t == self.term_at)
        truncated = (self.t >= self.max_steps) & ~terminated
        reward = self.t.astype(np.float64)
        info = {"value": self.t * 10.0, "_value": np.ones(self.num_envs, bool)}
        done = terminated | truncated
        if done.any():
            info["final_obs"] = self._obs()  # the whole batch; masked by _final_obs
            info["_final_obs"] = done.copy()
            info["final_info"] = {"value": self.t * 10.0, "_value": done.copy()}
            info["_final_info"] = done.copy()
            self.t[done] = 0
            self.ep[done] += 1
        return self._obs(), reward, terminated, truncated, info


def test_same_step_terminal_observation_and_truncation_flags():
    venv = CounterVectorEnv(3, max_steps=5, term_at=(0, 3, 7))
    env = SB3VecEnvAdapter(venv)
    obs = env.reset()
    assert obs.shape == (3, 3)
    assert env.reset_infos[0] == {"start": 7.0}
    seen = {0: [], 1: [], 2: []}
    for step in range(1, 11):
        obs, rew, dones, infos = env.step(np.zeros((3, 1), np.float32))
        assert rew.dtype == np.float32 and dones.dtype == bool
        assert len(infos) == 3
        for k in range(3):
            if dones[k]:
                term_obs = infos[k]["terminal_observation"]
                # the last observation of the episode that ended, not the reset one
                assert term_obs[1] == obs[k][1] - 1 and term_obs[0] > 0
                assert obs[k][0] == 0  # the returned observation is already the new episode's
                assert infos[k]["value"] == term_obs[0] * 10.0  # the final step's info
                # the new episode's reset info: the step's own keys, without final_obs/final_info
                assert env.reset_infos[k] == {"value": term_obs[0] * 10.0}
                seen[k].append((step, bool(infos[k]["TimeLimit.truncated"])))
            else:
                assert "terminal_observation" not in infos[k]
                assert "TimeLimit.truncated" not in infos[k]
                assert infos[k] == {}  # hot path: nothing copied by default
    # member 0: time limit only; member 1: terminates at 3; member 2: truncated at 5 before 7
    assert seen[0] == [(5, True), (10, True)]
    assert seen[1] == [(3, False), (6, False), (9, False)]
    assert seen[2] == [(5, True), (10, True)]


def test_info_keys_and_last_info():
    env = SB3VecEnvAdapter(CounterVectorEnv(3), info_keys=("value",))
    env.reset()
    _, _, _, infos = env.step(np.zeros((3, 1), np.float32))
    assert [d["value"] for d in infos] == [10.0, 10.0, 10.0]
    assert np.array_equal(env.last_info["value"], [10.0, 10.0, 10.0])
    env_all = SB3VecEnvAdapter(CounterVectorEnv(3), info_keys="all")
    env_all.reset()
    _, _, _, infos = env_all.step(np.zeros((3, 1), np.float32))
    assert infos[1] == {"value": 10.0}


def test_seed_applies_at_next_reset_only():
    venv = CounterVectorEnv(3)
    env = SB3VecEnvAdapter(venv)
    assert env.seed(42) == [42, 43, 44]
    env.reset()
    assert venv.last_seed == 42  # a native batched env gets one int
    env.reset()
    assert venv.last_seed is None  # seeds are used once, like DummyVecEnv


def test_attributes_and_methods_of_a_native_batched_env():
    venv = CounterVectorEnv(3)
    env = SB3VecEnvAdapter(venv)
    assert env.get_attr("max_steps") == [5, 5, 5]
    assert env.get_attr("max_steps", indices=[1]) == [5]
    env.set_attr("max_steps", 4)
    assert venv.max_steps == 4
    with pytest.raises(ValueError, match="all members"):
        env.set_attr("max_steps", 3, indices=[0])
    assert env.env_method("_obs", indices=[0, 2])[0].shape == (3, 3)
    assert env.env_is_wrapped(gym.Wrapper) == [False, False, False]
    assert env.render_mode is None


def test_set_attr_get_attr_and_env_method_reach_the_requested_sync_members_as_dummy_vec_env():
    """set_attr of an attribute the envs do not have yet creates it (it read every member's
    current value first, an AttributeError); get_attr and env_method with ``indices`` touch
    those members alone (env_method ran on every member, changing the others too); an async
    env, whose ``call`` reaches every member, refuses a subset for env_method."""
    sync = SB3VecEnvAdapter(gym.make_vec("CartPole-v1", num_envs=3, vectorization_mode="sync",
                                         vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}))
    dummy = make_vec_env("CartPole-v1", n_envs=3)
    for env in (sync, dummy):
        env.set_attr("tag", 3)
        env.set_attr("tag", 5, indices=[1])
        env.set_attr("own", 1, indices=[0])
        assert env.get_attr("tag") == [3, 5, 3] and env.get_attr("own", indices=[0]) == [1]
        env.seed(0)
        env.reset()
        before = env.get_attr("state", indices=[1, 2])
        env.env_method("reset", seed=9, indices=[0])
        assert all(np.array_equal(a, b) for a, b in zip(env.get_attr("state", indices=[1, 2]), before, strict=True))
        before = env.get_attr("state", indices=[0, 1])  # a member other than the first: that one alone
        assert len(env.env_method("reset", seed=10, indices=[2])) == 1
        assert all(np.array_equal(a, b) for a, b in zip(env.get_attr("state", indices=[0, 1]), before, strict=True))
    asyn = SB3VecEnvAdapter(gym.make_vec("CartPole-v1", num_envs=2, vectorization_mode="async",
                                         vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}))
    try:
        asyn.set_attr("tag", 3)
        assert asyn.get_attr("tag") == [3, 3]
        with pytest.raises(ValueError, match="indices must be None or all of them"):
            asyn.env_method("reset", indices=[0])
        assert asyn.env_method("get_wrapper_attr", "tag") == [3, 3]
    finally:
        asyn.close()


def test_attributes_and_methods_reach_the_env_under_gymnasium_vector_wrappers():
    """A Gymnasium ``VectorWrapper`` forwards no attribute of the env it wraps: get_attr and
    env_method raised AttributeError, and set_attr set the wrapper's own attribute, which the
    env never read."""
    venv = CounterVectorEnv(3)
    env = SB3VecEnvAdapter(gym.wrappers.vector.RecordEpisodeStatistics(venv))
    assert env.get_attr("max_steps") == [5, 5, 5]
    env.set_attr("max_steps", 4)
    assert venv.max_steps == 4
    assert env.env_method("_obs", indices=[0])[0].shape == (3, 3)
    assert env.get_attr("episode_count") == [0, 0, 0]  # the wrapper's own, outermost first
    sync = SB3VecEnvAdapter(gym.wrappers.vector.RecordEpisodeStatistics(gym.make_vec(
        "CartPole-v1", num_envs=2, vectorization_mode="sync", vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})))
    sync.set_attr("tag", 2)
    assert sync.get_attr("tag") == [2, 2] and len(sync.env_method("reset", indices=[1])) == 1


def test_rejects_non_vector_env_and_next_step_without_masked_reset():
    with pytest.raises(TypeError, match="VectorEnv"):
        SB3VecEnvAdapter(gym.make("CartPole-v1"))
    native = gym.make_vec("CartPole-v1", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnvAdapter(native)


def _rollout(env, actions):
    out = [env.reset()]
    for a in actions:
        obs, rew, dones, infos = env.step(a)
        out.append((obs.copy(), rew.copy(), dones.copy(),
                    [(i.get("terminal_observation"), i.get("TimeLimit.truncated")) for i in infos]))
    return out


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_cartpole_matches_dummy_vec_env(mode):
    """Same seeds, same actions: the adapter over Gymnasium's SyncVectorEnv (either autoreset
    mode) gives exactly DummyVecEnv's observations, rewards, dones and terminal observations."""
    n, steps = 4, 150
    actions = np.random.default_rng(0).integers(0, 2, size=(steps, n))
    venv = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode})
    ours = SB3VecEnvAdapter(venv)
    ours.seed(7)
    dummy = make_vec_env("CartPole-v1", n_envs=n, seed=7)
    a, b = _rollout(ours, actions), _rollout(dummy, actions)
    np.testing.assert_array_equal(a[0], b[0])
    episodes = 0
    for (oa, ra, da, ia), (ob, rb, db, ib) in zip(a[1:], b[1:], strict=True):
        np.testing.assert_allclose(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)
        for (ta, fa), (tb, fb) in zip(ia, ib, strict=True):
            if tb is None:
                assert ta is None
            else:
                episodes += 1
                np.testing.assert_allclose(ta, tb)
                assert fa == fb
    assert episodes > 10


def test_pendulum_truncates_on_time_limit_only():
    env = make_vec_env_for_sb3("Pendulum-v1", n_envs=3, seed=1)
    assert isinstance(env, VecMonitor)
    env.reset()
    for t in range(1, 201):
        obs, _, dones, infos = env.step(np.zeros((3, 1), np.float32))
        if t < 200:
            assert not dones.any()
    assert dones.all()
    for i in range(3):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["episode"]["l"] == 200  # VecMonitor's episode statistics
        assert not np.allclose(infos[i]["terminal_observation"], obs[i])


def test_vecnormalize_normalizes_terminal_observation():
    env = VecNormalize(make_vec_env_for_sb3("Pendulum-v1", n_envs=2, seed=0))
    env.reset()
    for _ in range(200):
        obs, _, dones, infos = env.step(np.zeros((2, 1), np.float32))
    assert dones.all()
    raw = env.get_original_obs()
    assert raw.shape == obs.shape
    assert np.all(np.abs(infos[0]["terminal_observation"]) <= env.clip_obs)


# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("info_keys, match", [
    ("value", "not the single str 'value'"),  # iterated, a str would be its characters: empty infos
    ({"value"}, "a sequence"),
    (("value", 3), "str keys"),
])
def test_info_keys_that_are_not_a_sequence_of_keys_are_refused(info_keys, match):
    with pytest.raises(TypeError, match=match):
        SB3VecEnvAdapter(CounterVectorEnv(3), info_keys=info_keys)
    env = SB3VecEnvAdapter(CounterVectorEnv(3), info_keys=["value"])  # a list is a sequence of keys
    env.reset()
    assert env.step(np.zeros((3, 1), np.float32))[3][0] == {"value": 10.0}


@pytest.mark.parametrize("kwargs, error, match", [
    ({"seed": "x"}, TypeError, "seed must be an integer >= 0, got 'x'"),
    ({"seed": True}, TypeError, "seed must be an integer >= 0, got True"),
    ({"seed": -1}, ValueError, "seed must be an integer >= 0, got -1"),
    ({"seed": 1.5}, TypeError, "seed must be an integer >= 0, got 1.5"),
    ({"env_id": None}, TypeError, "env_id must be a registered Gymnasium env id"),
    ({"env_id": 3}, TypeError, "env_id must be"),
    ({"monitor": "no"}, TypeError, "monitor must be a bool"),
    ({"n_envs": 0}, ValueError, "n_envs must be an integer >= 1, got 0"),
    ({"n_envs": 2.0}, TypeError, "n_envs must be an integer"),
    ({"env_kwargs": "episode_seconds:0.1"}, TypeError, "env_kwargs must be a dict"),
    ({"env_kwargs": {"autoreset_mode": "NextStep"}}, ValueError, "env_kwargs autoreset_mode='NextStep': SB3 follows"),
    ({"info_keys": "gap"}, TypeError, "info_keys must be 'all' or a sequence"),
])
def test_make_vec_env_for_sb3_refuses_bad_arguments_before_making_envs(monkeypatch, kwargs, error, match):
    import agents.vec_env

    def no_envs(*args, **kw):
        raise AssertionError("an env was made before the arguments were checked")

    monkeypatch.setattr(agents.vec_env.gym, "make_vec", no_envs)
    with pytest.raises(error, match=match):
        make_vec_env_for_sb3(**{"env_id": "Pendulum-v1", **kwargs})


def test_make_vec_env_for_sb3_takes_numpy_integer_seeds():
    env = make_vec_env_for_sb3("Pendulum-v1", n_envs=np.int64(2), seed=np.int64(5), monitor=False)
    assert env.num_envs == 2 and env.reset().shape == (2, 3)
    env.close()


# MagLev-v0 (when the env is installed)
# --------------------------------------------------------------------------------------


def _maglev_available() -> bool:
    try:
        import maglev_gym.envs  # noqa: F401
    except Exception:
        return False
    try:
        from agents.vec_env import ensure_registered

        ensure_registered("MagLev-v0")
        return "MagLev-v0" in gym.registry
    except Exception:
        return False


maglev = pytest.mark.skipif(not _maglev_available(), reason="maglev_gym.envs not available")


@maglev
def test_maglev_adapter_semantics():
    env = make_vec_env_for_sb3("MagLev-v0", n_envs=4, seed=3, env_kwargs={"episode_seconds": 0.1},
                               monitor=False)
    obs = env.reset()
    assert obs.shape == (4,) + env.observation_space.shape
    horizon = int(env.venv.config.episode_steps)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(3 * horizon):
        obs, _, dones, infos = env.step(rng.uniform(0, 1, (4, 1)).astype(np.float32))
        for k in np.flatnonzero(dones):
            ends += 1
            assert infos[k]["terminal_observation"].shape == obs[k].shape
            assert not np.allclose(infos[k]["terminal_observation"], obs[k])
            # a truncation flag exactly when the time limit ended the episode
            assert infos[k]["TimeLimit.truncated"] == bool(env.last_truncated[k] and not env.last_terminated[k])
    assert ends >= 4


@maglev
def test_maglev_set_attr_of_a_setting_is_refused_not_ignored():
    """A curriculum callback's ``set_attr("max_steps", ...)`` (or ``"config"``) on the native
    batched env, under ``VecMonitor`` and ``VecNormalize`` as train.py builds it, set the
    attribute (get_attr read it back) while the episodes kept their length: now it raises."""
    env = VecNormalize(make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0, env_kwargs={"episode_seconds": 0.02}))
    env.reset()
    for name, value in (("max_steps", 3), ("config", env.get_attr("config")[0])):
        with pytest.raises(AttributeError, match=f"MagLevVectorEnv.{name} is fixed when the env is made"):
            env.set_attr(name, value)
    assert env.get_attr("max_steps") == [10, 10]
    steps = 1
    while not env.step(np.full((2, 1), 0.34, np.float32))[2].any():
        steps += 1
    assert steps == 10
    env.close()



@maglev
def test_maglev_set_attr_of_a_keyword_under_a_vector_wrapper_is_refused():
    """``set_attr("randomization", ...)`` (a keyword the env holds no attribute of) on the native
    batched env under a Gymnasium vector wrapper landed on the wrapper, silently (get_attr read
    it back, the episodes drew from the ranges made): the env's ``set_wrapper_attr`` takes a
    setting's name, and refuses it. A name that is no setting still goes on the outermost layer."""
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    from maglev_gym.envs import MagLevVectorEnv

    wrapped = RecordEpisodeStatistics(MagLevVectorEnv(2, episode_seconds=0.02))
    env = SB3VecEnvAdapter(wrapped)
    for name, value in (("randomization", {"mass": 0.5}), ("episode_seconds", 1.0), ("max_steps", 3)):
        with pytest.raises(AttributeError, match=f"MagLevVectorEnv.{name} is fixed when the env is made"):
            env.set_attr(name, value)
    assert not hasattr(wrapped, "randomization") and not hasattr(wrapped.unwrapped, "randomization")
    env.set_attr("tag", 3)
    assert env.get_attr("tag") == [3, 3] and wrapped.tag == 3 and not hasattr(wrapped.unwrapped, "tag")
    env.close()


@maglev
def test_maglev_seeding_is_reproducible():
    def first_obs(seed):
        env = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=seed)
        obs = env.reset()
        env.close()
        return obs

    np.testing.assert_array_equal(first_obs(5), first_obs(5))
    assert not np.array_equal(first_obs(5), first_obs(6))


def test_an_id_whose_native_vector_env_sb3_cannot_follow_runs_as_single_envs():
    """train.py --env CartPole-v1: its native vector env autoresets a step late (NEXT_STEP, no
    reset mask), so the SB3 env is built from single envs, and steps as DummyVecEnv does."""
    venv = make_vec_env_for_sb3("CartPole-v1", n_envs=2, seed=7, monitor=False)
    assert isinstance(venv.venv, gym.vector.SyncVectorEnv)
    dummy = make_vec_env("CartPole-v1", n_envs=2, seed=7)
    actions = [np.array([k % 2, (k // 3) % 2]) for k in range(60)]
    for ours, theirs in zip(_rollout(venv, actions)[1:], _rollout(dummy, actions)[1:], strict=True):
        np.testing.assert_array_equal(ours[0], theirs[0])
        np.testing.assert_array_equal(ours[2], theirs[2])


def test_gymnasium_conventions_of_a_user_s_code():
    """Gymnasium's layout and types where a user's code relies on them: the ``_final_info``
    mask, numpy integer seeds (Gymnasium's reset took a Python int only), copies of an env
    that has rendered (a pygame module in its state), and ``render_fps`` the step rate, so that
    a video of rgb_array frames (one a step) plays in real time."""
    import copy

    from maglev_gym.envs import MagLevEnv, MagLevVectorEnv

    env = MagLevVectorEnv(2)
    env.reset(seed=np.int64(3))
    rng = np.random.default_rng(0)
    for _ in range(2000):
        *_, terminated, truncated, info = env.step(rng.uniform(0, 1, (2, 1)))
        if (terminated | truncated).any():
            break
    assert np.array_equal(info["_final_info"], terminated | truncated)
    # every entry's "_key" mask beside it, as the sync env gives them (reset info nested too)
    sync = gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode="sync")
    sync_reset, sync_step = sync.reset(seed=0)[1], sync.step(np.full((2, 1), 0.3))[4]
    native = MagLevVectorEnv(2)
    native_reset, native_step = native.reset(seed=0)[1], native.step(np.full((2, 1), 0.3))[4]
    assert set(native_step) == set(sync_step) and set(native_reset) == set(sync_reset)
    assert set(native_reset["params"]) == set(sync_reset["params"])
    assert native_step["_gap"].all() and native_reset["params"]["_R"].all()
    with pytest.raises(ValueError, match="read-only"):
        native_step["_gap"][0] = False  # the masks' one array: a user's write cannot change later steps'
    single = MagLevEnv(render_mode="rgb_array")
    single.reset(seed=np.int64(3))
    assert single.render().dtype == np.uint8
    twin = copy.deepcopy(single)
    assert np.array_equal(twin.step(np.array([0.3], np.float32))[0], single.step(np.array([0.3], np.float32))[0])
    assert single.metadata["render_fps"] == 500 and MagLevEnv(control_period=0.01).metadata["render_fps"] == 100
    from agents.vec_env import SB3VecEnvAdapter

    adapter = SB3VecEnvAdapter(MagLevVectorEnv(3, render_mode="rgb_array"))
    adapter.reset()
    frames = adapter.get_images()  # SB3 tiles one per member
    assert len(frames) == 3 and all(f.shape == (500, 400, 3) for f in frames)


def test_the_sb3_adapter_renders_the_env_once_a_frame():
    """``render()`` of several members drew every member twice (its own ``get_images``, then
    SB3's): VecVideoRecorder's frames cost two renders of the whole batch."""
    from maglev_gym.envs import MagLevVectorEnv

    venv = MagLevVectorEnv(3, render_mode="rgb_array")
    adapter = SB3VecEnvAdapter(venv)
    adapter.reset()
    calls = []
    draw = venv.render
    venv.render = lambda: calls.append(1) or draw()
    tiled = adapter.render()
    assert len(calls) == 1 and tiled.shape == (1000, 800, 3)  # SB3's 2 x 2 tiling of 3 frames
    one = SB3VecEnvAdapter(MagLevVectorEnv(1, render_mode="rgb_array"))
    one.reset()
    assert one.render().shape == (500, 400, 3)  # one member: its frame as it is
    assert np.array_equal(one.render(), one.get_images()[0])


def test_the_sb3_adapter_gives_no_mislabelled_reset_info_after_a_native_autoreset():
    """The ended step's info stood in ``reset_infos`` as if it were the new episode's."""
    from maglev_gym.envs import MagLevVectorEnv

    adapter = SB3VecEnvAdapter(MagLevVectorEnv(2))
    adapter.seed(0)
    adapter.reset()
    rng = np.random.default_rng(0)
    for _ in range(2000):
        adapter.step_async(rng.uniform(0, 1, (2, 1)))
        *_, dones, _ = adapter.step_wait()
        if dones.any():
            break
    assert all(adapter.reset_infos[i] == {} for i in np.flatnonzero(dones))


@maglev
@pytest.mark.parametrize("vectorization_mode", ["vector_entry_point", "sync"])
def test_info_keys_all_gives_an_ended_member_dummy_vec_env_s_info(vectorization_mode):
    """info_keys="all" is every key of DummyVecEnv's info: an ended member's dict held
    final_obs and final_info beside the ended step's info, and under a sync env the next
    episode's reset info (its params, sensor and start state, as if the ended episode's)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    kwargs = {"episode_seconds": 0.004}  # every second step ends both members' episodes
    venv = gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode=vectorization_mode, **kwargs,
                        **({"vector_kwargs": {"autoreset_mode": AutoresetMode.SAME_STEP}}
                           if vectorization_mode == "sync" else {}))
    ours = SB3VecEnvAdapter(venv, info_keys="all")
    dummy = DummyVecEnv([lambda: gym.make("MagLev-v0", **kwargs) for _ in range(2)])
    ours.seed(3)
    dummy.seed(3)
    ours.reset()
    dummy.reset()
    for step in range(1, 5):
        actions = np.full((2, 1), 0.4, np.float32)
        _, _, done, infos = ours.step(actions)
        _, _, dummy_done, dummy_infos = dummy.step(actions)
        assert np.array_equal(done, dummy_done) and done.all() == (step % 2 == 0)
        for info, dummy_info, ended in zip(infos, dummy_infos, done, strict=True):
            if not ended:  # DummyVecEnv's flag on every step; the adapter's where an episode ended
                del dummy_info["TimeLimit.truncated"]
            assert set(info) == set(dummy_info)
            if vectorization_mode == "sync":  # the same episodes (seed + k each): the same values
                for key in info:
                    np.testing.assert_array_equal(info[key], dummy_info[key])


@maglev
@pytest.mark.parametrize("info_keys", ["all", ("episode",)])
def test_an_ended_native_member_keeps_what_vector_wrappers_add_to_its_info(info_keys):
    """MagLevVectorEnv's step info at an autoreset is the ended step's own: a Gymnasium vector
    wrapper's entries there (RecordEpisodeStatistics' episode, the ended episode's, not in
    final_info) stay in the ended member's dict, as Monitor's in DummyVecEnv's (the dict was
    final_info's entries alone, even with info_keys naming episode)."""
    venv = gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode="vector_entry_point", episode_seconds=0.004)
    env = SB3VecEnvAdapter(gym.wrappers.vector.RecordEpisodeStatistics(venv), info_keys=info_keys)
    env.reset()
    for _ in range(2):  # the second step ends both members' episodes
        _, _, dones, infos = env.step(np.full((2, 1), 0.4, np.float32))
    assert dones.all()
    for info in infos:
        assert info["episode"]["l"] == 2 and "final_obs" not in info and "final_info" not in info
        assert "gap" in info and "terminal_observation" in info


@maglev
@pytest.mark.parametrize("info_keys", ["all", ("episode",)])
def test_a_member_whose_episode_goes_on_gets_no_masked_off_episode(info_keys):
    """Members ending on different steps: RecordEpisodeStatistics' episode holds zeros for the
    one whose episode goes on (its ``_episode`` mask False). info_keys naming episode copied them
    into its dict, which SB3 logs as a finished episode of length 0 ("all" left them out)."""
    venv = gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode="vector_entry_point", episode_seconds=1.0,
                        randomize=False)
    env = SB3VecEnvAdapter(gym.wrappers.vector.RecordEpisodeStatistics(venv), info_keys=info_keys)
    env.seed(0)
    env.reset()
    for _ in range(100):  # full duty pulls member 0's ball to the magnet; member 1's falls, slower
        _, _, dones, infos = env.step(np.array([[1.0], [0.0]], np.float32))
        if dones.any():
            break
    assert dones.tolist() == [True, False]
    assert infos[0]["episode"]["l"] > 1 and "episode" not in infos[1]


# the member steps of a 64-member env (the threaded loop's size), and the same in a child
_STEPS = """
import multiprocessing as mp, sys, threading
import numpy as np, gymnasium as gym, maglev_gym

def run():
    env = gym.make_vec("MagLev-v0", num_envs=64)
    env.reset(seed=0)
    return [env.step(np.full((64, 1), 0.34))[0].tobytes() for _ in range(20)]

def child(queue):
    queue.put(run())
"""

_THREADS_SCRIPT = _STEPS + """
if __name__ == "__main__":
    ref = run()
    ctx = mp.get_context("fork")  # Gymnasium's AsyncVectorEnv on Linux
    queue = ctx.Queue()
    proc = ctx.Process(target=child, args=(queue,))
    proc.start()
    proc.join(120)
    assert proc.exitcode == 0 and queue.get(timeout=10) == ref, proc.exitcode
    out = []
    threads = [threading.Thread(target=lambda: out.append(run())) for _ in range(3)]  # train.py --n-jobs
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert out == [ref] * 3
    print("ok")
"""

_TORCH_FORK_SCRIPT = """
import torch
x = torch.randn(1_000_000)
(x * 2).sin().sum()  # torch's OpenMP threads start: its libgomp.so.1 is the one numba's omp layer loads
""" + _STEPS + """
if __name__ == "__main__":
    ctx = mp.get_context("fork")  # a DataLoader's or AsyncVectorEnv's workers on Linux
    queue = ctx.Queue()
    proc = ctx.Process(target=child, args=(queue,))
    proc.start()
    proc.join(120)
    if proc.exitcode is None:
        proc.kill()
    assert proc.exitcode == 0 and queue.get(timeout=10) == run(), proc.exitcode
    print("ok")
"""


# the package first imported in the forked child: the parent ran torch alone
_TORCH_FORK_LATE_IMPORT_SCRIPT = """
import multiprocessing as mp, sys
import numpy as np, torch
x = torch.randn(1_000_000)
(x * 2).sin().sum()  # torch's OpenMP threads start

def child(queue):
    import gymnasium as gym, maglev_gym  # noqa: F401  (an env factory's import, in the worker)
    env = gym.make_vec("MagLev-v0", num_envs=64)
    env.reset(seed=0)
    queue.put([env.step(np.full((64, 1), 0.34))[0].tobytes() for _ in range(3)])

if __name__ == "__main__":
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=child, args=(queue,))
    proc.start()
    proc.join(60)
    if proc.exitcode is None:
        proc.kill()
    assert proc.exitcode == 0 and len(queue.get(timeout=10)) == 3, proc.exitcode
    assert "maglev_gym" not in sys.modules
    print("ok")
"""


def _script_prints_ok(tmp_path, text, env_vars):
    """Run ``text`` as a script in a new process with ``env_vars`` set; it must print ``ok``."""
    import os
    import subprocess
    import sys

    script = tmp_path / "script.py"
    script.write_text(text, encoding="utf-8")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300,
                          env={**os.environ, **env_vars})
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]


@pytest.mark.parametrize("layer", ["default", "workqueue"])
def test_the_threaded_step_runs_in_forked_children_and_threads(tmp_path, layer):
    """numba's OpenMP layer aborted a child forked after the parent's threaded step, its
    workqueue layer the process when threads stepped at once: there the serial loop runs, with
    the same results."""
    _script_prints_ok(tmp_path, _THREADS_SCRIPT, {"NUMBA_THREADING_LAYER": layer} if layer != "default" else {})


def test_the_threaded_step_runs_in_a_child_forked_after_torch_used_openmp(tmp_path):
    """torch's CPU wheel ships GNU OpenMP under the soname numba's omp layer loads, so a child
    forked after torch's threads had started (a DataLoader worker, an AsyncVectorEnv worker)
    hung at its first threaded step: there the serial loop runs, with the same results."""
    pytest.importorskip("torch")
    # two threads each (one core would start no OpenMP pool); numba's omp layer, not TBB
    _script_prints_ok(tmp_path, _TORCH_FORK_SCRIPT, {"OMP_NUM_THREADS": "2", "NUMBA_NUM_THREADS": "2",
                                                     "NUMBA_THREADING_LAYER": "omp"})


def test_the_threaded_step_runs_in_a_forked_child_that_imports_the_package_first(tmp_path):
    """The fork hook that finds torch's OpenMP in the parent is registered at the package's
    import: a worker forked from a parent that had not imported it (an env factory importing
    ``maglev_gym`` in the worker) hung at its first threaded step. Its import checks now."""
    pytest.importorskip("torch")
    _script_prints_ok(tmp_path, _TORCH_FORK_LATE_IMPORT_SCRIPT, {"OMP_NUM_THREADS": "2", "NUMBA_NUM_THREADS": "2",
                                                                 "NUMBA_THREADING_LAYER": "omp"})


def test_only_a_forked_multiprocessing_child_counts_as_forked():
    """:func:`maglev_gym._jit._forked_by_multiprocessing`: not the main process, not a spawned
    child (whose threads start afresh)."""
    import multiprocessing as mp

    from maglev_gym import _jit

    assert not _jit._forked_by_multiprocessing()
    for method, forked in (("fork", True), ("spawn", False)):
        with mp.get_context(method).Pool(1) as pool:
            assert pool.apply(_jit._forked_by_multiprocessing) is forked, method


def test_a_generator_set_on_the_env_draws_every_later_episode():
    """Gymnasium's np_random setter: the episodes drawn ahead from the previous generator (a
    block of 256 at a reset) were handed out first, so a set generator went unused."""
    from maglev_gym.envs import MagLevEnv, MagLevVectorEnv

    for make in (MagLevEnv, lambda: MagLevVectorEnv(3)):
        fresh, used = make(), make()
        fresh.np_random = np.random.default_rng(1)
        used.reset(seed=0)
        used.np_random = np.random.default_rng(1)
        np.testing.assert_array_equal(used.reset()[1]["reference"], fresh.reset()[1]["reference"])
        assert used.np_random_seed == -1
    stepped, fresh = MagLevVectorEnv(3), MagLevVectorEnv(3)
    stepped.reset(seed=0)
    stepped.np_random = np.random.default_rng(1)  # the autoreset's next episodes come from it
    fresh.np_random = np.random.default_rng(1)
    fresh.reset()
    np.testing.assert_array_equal(stepped._pool.references, fresh._pool.references)


def test_per_member_reset_options_reach_a_native_env_through_the_sb3_adapter():
    """SB3's set_options takes a dict per member: the adapter handed every member member 0's."""
    venv = make_vec_env_for_sb3("MagLev-v0", n_envs=2, monitor=False)
    venv.set_options([{"reference": 0.006}, {"reference": 0.011}])
    venv.reset()
    assert [float(info["reference"]) for info in venv.reset_infos] == [0.006, 0.011]
    venv.set_options([{"state": [0.005, 0.0, 0.5]}, {"state": [0.006, 0.0, 0.6]}])
    venv.reset()
    assert [info["state"][0] for info in venv.reset_infos] == [0.005, 0.006]
    venv.set_options({"reference": 0.007})
    venv.reset()
    assert [float(info["reference"]) for info in venv.reset_infos] == [0.007, 0.007]
    venv.set_options([{"reference": 0.006, "start_gap": None}, {"reference": 0.008, "start_gap": None}])  # None: not given
    venv.reset()
    assert [float(info["reference"]) for info in venv.reset_infos] == [0.006, 0.008]
    venv.set_options([None, {"reference": 0.011}])
    with pytest.raises(ValueError, match="give members different keys"):
        venv.reset()
    sync = SB3VecEnvAdapter(gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode="sync",
                                         vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}))
    sync.set_options([{"reference": 0.006}, {"reference": 0.011}])
    with pytest.raises(ValueError, match="SyncVectorEnv takes one options dict for every member"):
        sync.reset()


def test_a_next_step_autoreset_starts_ended_members_one_step_later():
    """``autoreset_mode=NEXT_STEP`` (Gymnasium's vector observation wrappers take no other):
    the step that ends an episode returns its last observation, the next one starts the next
    episode without stepping it (reward 0, no flags, the start's info), as a single env reset
    on the next step; one member equals the single env so through its resets."""
    import gymnasium.wrappers.vector as vector_wrappers

    from maglev_gym.envs import MagLevEnv, MagLevVectorEnv

    one = MagLevVectorEnv(1, autoreset_mode="NextStep", episode_seconds=0.02)
    single = MagLevEnv(episode_seconds=0.02)
    assert one.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP and one.metadata["render_fps"] == 500
    one.reset(seed=0)
    single.reset(seed=0)
    rng = np.random.default_rng(0)
    ended, restarts = False, 0
    for _ in range(60):
        a = rng.uniform(0.0, 1.0, (1, 1))
        obs, reward, terminated, truncated, info = one.step(a)
        if ended:
            expected, restarts = (single.reset()[0], 0.0, False, False), restarts + 1
            assert info["gap"][0] == single.unwrapped._members[0]["z"] and "final_obs" not in info
        else:
            expected = single.step(a[0].astype(np.float32))[:4]
        np.testing.assert_array_equal(obs[0], expected[0])
        assert (reward[0], terminated[0], truncated[0]) == expected[1:]
        ended = bool(terminated[0] or truncated[0])
    assert restarts >= 4
    many = MagLevVectorEnv(3, autoreset_mode=AutoresetMode.NEXT_STEP, episode_seconds=0.01)
    many.reset(seed=1)
    for _ in range(5):  # 10 ms: five periods
        *_, terminated, truncated, _ = many.step(np.full((3, 1), 0.34))
    assert (terminated | truncated).all()
    # the starting members' actions are ignored, a NaN too (as Gymnasium's sync env's reset step)
    assert many.step(np.full((3, 1), np.nan))[1].tolist() == [0.0, 0.0, 0.0]
    # a stepping member's NaN is refused before any member starts: member 0 pulled to the face
    mixed = MagLevVectorEnv(3, autoreset_mode="NextStep", randomize=False)
    mixed.reset(seed=1)
    for _ in range(200):
        *_, terminated, truncated, _ = mixed.step(np.array([[1.0], [0.34], [0.34]]))
        if terminated[0]:
            break
    assert terminated.tolist() == [True, False, False]
    cursor = int(mixed._pool.cursor[0])
    with pytest.raises(ValueError, match="member 1 got"):
        mixed.step(np.array([[0.3], [np.nan], [0.3]]))
    assert int(mixed._pool.cursor[0]) == cursor
    reward = mixed.step(np.array([[np.nan], [0.34], [0.34]]))[1]
    assert reward[0] == 0.0 and (reward[1:] > 0).all() and int(mixed._pool.cursor[0]) == cursor + 1
    # the threaded loop (40 members) as the serial one, through restarts; two coils' start info
    threaded, serial = (MagLevVectorEnv(40, autoreset_mode="NextStep", episode_seconds=0.01) for _ in range(2))
    serial._parallel = False
    for env in (threaded, serial):
        env.reset(seed=2)
    for _ in range(12):
        a = rng.uniform(0.0, 1.0, (40, 1))
        for x, y in zip(threaded.step(a)[:4], serial.step(a)[:4], strict=True):
            np.testing.assert_array_equal(x, y)
    from maglev_gym.envs import MagLevTwoCoilVectorEnv

    two = MagLevTwoCoilVectorEnv(2, autoreset_mode="NextStep", episode_seconds=0.004)
    two.reset(seed=0)
    two.step(np.full((2, 2), 0.2))
    assert two.step(np.full((2, 2), 0.2))[3].all()
    info = two.step(np.full((2, 2), 0.2))[4]  # the restart step: the start's currents and duties
    np.testing.assert_array_equal(info["current2"], two._members["i2"])
    np.testing.assert_array_equal(info["duty2"], two._members["w2_applied"])
    normalized = vector_wrappers.NormalizeObservation(gym.make_vec("MagLev-v0", num_envs=2, autoreset_mode="NextStep"))
    normalized.reset(seed=0)
    assert normalized.step(np.full((2, 1), 0.34))[0].shape == (2, 8)
    with pytest.raises(ValueError, match=r"autoreset_mode must be one of \['SameStep', 'NextStep'\].*'Disabled'"):
        MagLevVectorEnv(2, autoreset_mode="Disabled")


def _slowed(code, seconds, calls=None):
    """``code`` (a compiled member loop) taking ``seconds`` longer a call, counted in ``calls``."""
    import time

    def slow(*args):
        if calls is not None:
            calls.append(1)
        time.sleep(seconds)
        return code(*args)

    return slow


def test_a_threaded_env_runs_the_serial_loop_while_the_threads_are_slower(monkeypatch):
    """On a machine other processes keep busy numba's OpenMP threads stalled a step for a
    scheduler time slice (7.8 ms at 64 members, 0.06 ms serial): the env compares both loops
    from its first step, every PROBE_EVERY steps, and runs the quicker; a stalled threaded step
    ends a comparison after the first, and while the serial loop wins the comparisons come twice as late each
    time (under a load that stays, each one's stalled step cost as much as the 1000 serial
    steps between them at 64 members); the trajectory is the same either way."""
    from maglev_gym.envs import vector_env
    from maglev_gym.envs.vector_env import MagLevVectorEnv

    monkeypatch.setattr(vector_env, "PROBE_EVERY", 20)
    monkeypatch.setattr(vector_env, "PROBE_EVERY_MAX", 80)
    n = vector_env.PARALLEL_MIN_ENVS
    actions = np.random.default_rng(0).uniform(0.2, 0.6, (150, n, 1))
    twin = MagLevVectorEnv(n)
    twin.reset(seed=4)
    expected = [twin.step(a)[0] for a in actions]
    venv = MagLevVectorEnv(n)
    venv.reset(seed=4)
    got = [venv.step(actions[0])[0]]  # the first comparison's serial step; binds the threaded loop
    threaded, serial = venv._step_code, venv._serial_code
    calls: list[int] = []
    venv._step_code = _slowed(threaded, 0.05, calls)  # a time slice waited out, and more
    got += [venv.step(a)[0] for a in actions[1:40]]
    assert venv._threaded is False and len(calls) == 3  # the first comparison runs whole (its medians)
    got += [venv.step(a)[0] for a in actions[40:120]]
    assert len(calls) == 4 and venv._next_probe == 120  # the next at 40 (20 x 2), ended by step 41's stall; 80 on (the most)
    # a quick threaded loop's stand-in: the serial machine code (the same results, and no
    # OpenMP threads, which a loaded machine, two test workers say, would stall)
    venv._step_code = serial
    venv._serial_code = _slowed(serial, 0.02)  # now the serial loop is the slower: the comparison at 120 goes back
    got += [venv.step(a)[0] for a in actions[120:126]]
    assert venv._threaded is True and venv._next_probe == 140
    venv._serial_code = serial
    got += [venv.step(a)[0] for a in actions[126:]]
    for a, b in zip(got, expected, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_threads_start_up_in_the_first_comparison_is_no_stall(monkeypatch):
    """An env's first threaded step can be the process's first parallel loop, which starts
    OpenMP's threads (0.4 ms against a 0.03 ms serial step at 64 members, 2 threads): the first
    comparison is not ended by it (it chose the serial loop for 2 PROBE_EVERY steps), its
    medians decide."""
    import time

    from maglev_gym.envs import vector_env
    from maglev_gym.envs.vector_env import MagLevVectorEnv

    monkeypatch.setattr(vector_env, "PROBE_EVERY", 20)
    n = vector_env.PARALLEL_MIN_ENVS
    actions = np.random.default_rng(2).uniform(0.2, 0.6, (6, n, 1))
    venv = MagLevVectorEnv(n)
    venv.reset(seed=6)
    venv.step(actions[0])  # the first comparison's serial step; binds the threaded loop
    serial = venv._serial_code
    start_up = []

    def first_call_slow(*args):  # the start-up, 0.2 s: over PROBE_STALL_FACTOR serial steps of 0.01 s
        if not start_up:
            start_up.append(1)
            time.sleep(0.2)
        return serial(*args)  # then quick (the serial machine code: no threads a loaded machine stalls)

    venv._step_code = first_call_slow
    venv._serial_code = _slowed(serial, 0.01)  # the threads the quicker once started
    for a in actions[1:]:
        venv.step(a)
    assert venv._threaded is True and venv._next_probe == 20


def test_a_threaded_env_watches_the_threads_between_comparisons(monkeypatch):
    """Load that comes after a comparison found the threads quicker stalls every threaded step
    until the next one (1000 steps of 8 ms at 64 members, against 25 us serial): the env times
    its threaded steps and runs the serial loop once they took WATCH_MARGIN times what as many
    serial steps took in the comparison."""
    from maglev_gym.envs import vector_env
    from maglev_gym.envs.vector_env import MagLevVectorEnv

    monkeypatch.setattr(vector_env, "PROBE_EVERY", 100)
    n = vector_env.PARALLEL_MIN_ENVS
    actions = np.random.default_rng(1).uniform(0.2, 0.6, (20, n, 1))
    venv = MagLevVectorEnv(n)
    venv.reset(seed=5)
    venv.step(actions[0])  # binds both loops' machine code
    serial = venv._serial_code
    venv._step_code = serial  # a quick threaded loop's stand-in (no threads a loaded machine stalls)
    venv._next_probe = 1  # a comparison from step 1 (that at step 0 timed the serial loop unslowed)
    venv._serial_code = _slowed(serial, 0.02)  # the comparison (steps 1-6) finds the threads quicker
    for a in actions[1:7]:
        venv.step(a)
    assert venv._threaded is True and venv._serial_seconds >= 0.02
    venv._serial_code = serial
    for a in actions[7:10]:
        venv.step(a)
    assert venv._threaded is True  # quick threaded steps: the watch leaves them
    calls: list[int] = []
    venv._step_code = _slowed(serial, 0.2, calls)  # the load arrives (more than 1.3 x 4 steps of 0.02 s)
    for a in actions[10:]:
        venv.step(a)
    assert venv._threaded is False and len(calls) == 1  # one stalled step, then serial until step 100
