"""Asymmetric actor-critic (agents.privileged): the env's privileged_state, the critic-input
wrapper (terminal observations included), the actor that cannot see them, train.py's key."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from test_train import COMMON, ENV_KW, FAST

import maglev_gym  # noqa: F401
import train
from agents.privileged import PRIVILEGED_DIMS, AsymmetricSACPolicy, VecPrivilegedObs
from agents.sb3 import load_policy, make_vec_env_for_sb3
from maglev_gym import physics


def test_privileged_state_is_each_members_equilibrium_and_sensor_error():
    env = gym.make_vec("MagLev-v0", num_envs=5).unwrapped
    env.reset(seed=3)
    s = env.privileged_state()
    assert set(s) == {"gap", "velocity", "current", "reference", "holding_duty", "calibration_error"}
    # the analysis module's equilibrium of each member's own plant (its arrays broadcast)
    eq = physics.equilibrium(env.sampled_params, gap=s["reference"])
    np.testing.assert_allclose(s["holding_duty"], eq.duty, rtol=1e-9)
    assert np.ptp(s["holding_duty"]) > 0.01
    # randomised sensors are off by up to ~0.25 mm; a nominal one only by the ADC's step
    assert np.all(np.abs(s["calibration_error"]) < 0.5) and np.ptp(s["calibration_error"]) > 0.01
    nominal = gym.make_vec("MagLev-v0", num_envs=2, randomize=False).unwrapped
    nominal.reset(seed=0)
    assert np.all(np.abs(nominal.privileged_state()["calibration_error"]) < 0.005)
    _, _, _, _, info = env.step(np.full(5, 0.3))
    s = env.privileged_state()
    np.testing.assert_array_equal(s["gap"], info["gap"])
    np.testing.assert_array_equal(s["velocity"], info["velocity"])


def test_privileged_state_before_reset_raises():
    env = gym.make_vec("MagLev-v0", num_envs=2).unwrapped
    with pytest.raises(gym.error.ResetNeeded):
        env.privileged_state()


def test_wrapper_appends_the_inputs_and_the_ended_episodes_terminal_ones():
    venv = VecPrivilegedObs(make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=0,
                                                 env_kwargs={"episode_seconds": 0.02}))
    assert venv.observation_space.shape == (8 + PRIVILEGED_DIMS,)
    native = venv.native
    obs = venv.reset()
    s = native.privileged_state()
    np.testing.assert_allclose(obs[:, 8:], VecPrivilegedObs.features(
        s["gap"], s["velocity"], s["reference"], s["holding_duty"], s["calibration_error"]), rtol=1e-6)
    ended = None
    for _ in range(20):
        before = native.privileged_state()
        obs, _, dones, infos = venv.step(np.full((3, 1), 0.2))
        if dones.any():
            ended = before
            break
    assert ended is not None  # 10-step episodes
    fi = venv.adapter.last_info["final_info"]
    now = native.privileged_state()
    for i in np.flatnonzero(dones):
        t = infos[i]["terminal_observation"]
        assert t.shape == (8 + PRIVILEGED_DIMS,)
        assert t[8] == pytest.approx((fi["gap"][i] - fi["reference"][i]) * 1e3, rel=1e-5)
        assert t[10] == pytest.approx(ended["holding_duty"][i], rel=1e-6)  # the ended plant's
        assert t[11] == pytest.approx(ended["calibration_error"][i], rel=1e-5, abs=1e-7)
        assert obs[i, 10] == pytest.approx(now["holding_duty"][i], rel=1e-6)  # the new one's


def test_wrapper_needs_the_native_env():
    from stable_baselines3.common.env_util import make_vec_env

    with pytest.raises(ValueError, match="native batched env"):
        VecPrivilegedObs(make_vec_env("MagLev-v0", n_envs=2))


def _model():
    from stable_baselines3 import SAC

    venv = VecPrivilegedObs(make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0))
    return SAC(AsymmetricSACPolicy, venv, policy_kwargs=dict(net_arch=[16]), seed=0)


def test_actor_ignores_the_privileged_inputs_and_the_critics_use_them(tmp_path):
    from stable_baselines3 import SAC

    model = _model()
    obs = np.random.default_rng(0).normal(size=(6, 8 + PRIVILEGED_DIMS)).astype(np.float32)
    other = obs.copy()
    other[:, 8:] = 5.0
    a, _ = model.predict(obs, deterministic=True)
    b, _ = model.predict(other, deterministic=True)
    np.testing.assert_array_equal(a, b)
    with th.no_grad():
        q1 = model.critic(th.as_tensor(obs), th.as_tensor(a))[0]
        q2 = model.critic(th.as_tensor(other), th.as_tensor(a))[0]
    assert not th.allclose(q1, q2)
    model.save(tmp_path / "m.zip")
    loaded = SAC.load(tmp_path / "m.zip")
    assert isinstance(loaded.policy, AsymmetricSACPolicy) and loaded.policy.privileged_dims == PRIVILEGED_DIMS
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], a)


def test_shared_features_extractor_is_refused():
    from stable_baselines3 import SAC

    venv = VecPrivilegedObs(make_vec_env_for_sb3("MagLev-v0", n_envs=1, seed=0))
    with pytest.raises(ValueError, match="share_features_extractor"):
        SAC(AsymmetricSACPolicy, venv, policy_kwargs=dict(share_features_extractor=True))


def test_train_privileged_critic_run_loads_as_a_policy_on_plain_observations(tmp_path):
    argv = ["--algo", "sac", "-n", "300", "-f", str(tmp_path / "logs"), *COMMON, *ENV_KW, "-params",
            *FAST["sac"], "policy_kwargs:dict(net_arch=[16])", "privileged_critic:True", "frame_stack:3",
            "frame_stack_padding:reset", "normalize:dict(norm_obs=True, norm_reward=False)"]
    assert train.main(argv) == 0
    run = tmp_path / "logs" / "sac" / "MagLev-v0_1"
    policy = load_policy(run / "MagLev-v0.zip")
    assert policy.privileged_dims == PRIVILEGED_DIMS and policy.observation_space.shape == (8,)
    assert policy.model.observation_space.shape == (3 * 8 + PRIVILEGED_DIMS,)
    env = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=1)
    obs = env.reset()
    act = policy(obs)
    assert act.shape == (3, 1) and np.all(np.isfinite(act))
    # by hand: three copies of the first frame, zeros for the critic inputs, the saved statistics
    x = np.concatenate([np.tile(obs, (1, 3)), np.zeros((3, PRIVILEGED_DIMS))], axis=1)
    x = np.clip((x - policy._mean) / policy._std, -policy.clip_obs, policy.clip_obs).astype(np.float32)
    np.testing.assert_allclose(act, policy.model.predict(x, deterministic=True)[0], rtol=1e-6)


@pytest.mark.parametrize("extra, message", [
    (["--algo", "ppo", "-params", "privileged_critic:True"], "sac only"),
    (["--algo", "sac", "-params", "privileged_critic:1"], "true or false"),
    (["--algo", "sac", "--vec-env", "dummy", "-params", "privileged_critic:True"], "native batched env"),
])
def test_privileged_critic_bad_settings_fail_before_training(tmp_path, capsys, extra, message):
    with pytest.raises(SystemExit):
        train.main([*extra, "-n", "100", "-f", str(tmp_path / "logs"), "--no-progress"])
    assert message in capsys.readouterr().err
