"""agents.residual: an agent's correction on the LQR baseline, in training and in the harness."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import train
from agents.evaluation import default_suite, resolve, run_scenario
from agents.evaluation.policies import PolicyEntry
from agents.evaluation.scenarios import select
from agents.lqr import LQRController
from agents.residual import (
    ResidualSpec,
    VecResidualLQR,
    parse_residual,
    residual_duty,
)
from agents.vec_env import make_vec_env_for_sb3
from maglev_gym.envs.vector_env import MagLevVectorEnv


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (None, None),
        (False, None),
        (True, ResidualSpec("lqr", 0.3)),
        ("lqr-scheduled", ResidualSpec("lqr-scheduled", 0.3)),
        ({"scale": 0.5}, ResidualSpec("lqr", 0.5)),
        ("dict(base='lqr', scale=0.2)", ResidualSpec("lqr", 0.2)),
        ("{'scale': 1}", ResidualSpec("lqr", 1)),
        ("dict(observe='only')", ResidualSpec("lqr", 0.3, "only")),
        ("dict(penalty=0.02)", ResidualSpec("lqr", 0.3, False, 0.02)),
    ],
)
def test_parse_residual(value, expected):
    assert parse_residual(value) == expected


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("pid", "cannot read 'pid'"),
        ({"base": "pid"}, "base must be one of"),
        ({"scale": 0}, r"scale must be a number in \(0, 1\]"),
        ({"scale": 1.5}, "got 1.5"),
        ({"scale": True}, "got True"),
        ({"observe": 1}, "observe must be one of"),
        ({"observe": "all"}, "got 'all'"),
        ({"gain": 0.3}, r"unknown keys \['gain'\]"),
        ({"penalty": -0.1}, r"penalty must be a finite number >= 0.*got -0.1"),
        ({"penalty": float("nan")}, "got nan"),
        ("dict(scale=__import__('os'))", "cannot read"),
        (3, "expected true/false"),
    ],
)
def test_parse_residual_errors_name_the_value(value, message):
    with pytest.raises(ValueError, match=message):
        parse_residual(value)


def test_residual_duty_clips_the_action_and_the_duty():
    base = np.array([[0.4], [0.95], [0.05], [0.4]])
    a = np.array([[0.5], [1.0], [-1.0], [7.0]])
    np.testing.assert_allclose(residual_duty(base, a, 0.2), [[0.5], [1.0], [0.0], [0.6]], atol=1e-7)
    assert residual_duty(base, a, 0.2).dtype == np.float32
    with pytest.raises(ValueError, match="finite"):
        residual_duty(base, np.array([[np.nan], [0], [0], [0]]), 0.2)


def test_set_applied_checks_its_input_and_changes_the_prediction():
    env = MagLevVectorEnv(num_envs=2)
    obs, _ = env.reset(seed=0)
    a, b = LQRController.from_env(env), LQRController.from_env(env)
    with pytest.raises(RuntimeError, match="first call"):
        a.set_applied(np.zeros(2))
    a(obs), b(obs)
    with pytest.raises(ValueError, match="2 values"):
        a.set_applied(np.zeros(3))
    for bad in ([np.nan, 0.5], [0.5, 1.5], [-0.1, 0.5]):  # the observer would predict with it from then on
        with pytest.raises(ValueError, match=r"duty must lie in the drive's \[0, 1\]"):
            a.set_applied(np.array(bad))
    assert np.isfinite(a._u_prev).all()
    a.set_applied(np.ones(2))  # told that full duty went out instead of its own command
    obs2, *_ = env.step(b(obs))
    assert not np.allclose(a(obs2), b(obs2))
    # under a drive delay the applied duty replaces the command just queued, not the one going out
    delayed = MagLevVectorEnv(num_envs=2, drive={"delay_steps": 1})
    obs, _ = delayed.reset(seed=0)
    c = LQRController.from_env(delayed)
    assert c.delay == 1
    c(obs)
    out = c._u_prev.copy()
    c.set_applied(np.array([0.1, 0.9]))
    np.testing.assert_array_equal(c._queue[:, -1], [0.1, 0.9])
    np.testing.assert_array_equal(c._u_prev, out)


def _drive(venv, actions_fn, steps):
    """Step an SB3 VecEnv; the observations, rewards and dones of every step."""
    out = [venv.reset()]
    rewards, dones = [], []
    for _ in range(steps):
        venv.step_async(actions_fn())
        obs, r, d, _ = venv.step_wait()
        out.append(obs), rewards.append(r), dones.append(d)
    return np.array(out), np.array(rewards), np.array(dones)


@pytest.mark.parametrize("observe", [False, True, "only", "setpoint"])
def test_zero_correction_is_the_lqr_baseline_across_autoresets(observe):
    """The wrapper with a = 0 plays exactly the lqr controller on the same env, through episode
    ends (50-step episodes): the controller is re-initialised on the first observation of each.
    With ``observe`` the agent also sees that controller's features."""
    kw = {"episode_seconds": 0.1}
    wrapped = VecResidualLQR(make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=4, env_kwargs=kw),
                             ResidualSpec(observe=observe))
    assert (wrapped.action_space.low, wrapped.action_space.high, wrapped.action_space.shape) == (-1.0, 1.0, (1,))
    k = len(LQRController.FEATURES)
    assert wrapped.observation_space.shape == ({False: 8, True: 8 + k, "only": k, "setpoint": 2}[observe],)
    obs_r, rew_r, done_r = _drive(wrapped, lambda: np.zeros((3, 1), np.float32), 130)
    assert done_r.sum() >= 6  # two autoresets per member
    features = obs_r[:, :, -k:] if observe != "setpoint" else None

    plain = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=4, env_kwargs=kw)
    lqr = LQRController.from_env(plain.venv.venv)
    state = {"obs": None}

    def act():
        return lqr(state["obs"])

    obs = plain.reset()
    seen, rewards, dones, feats = [obs], [], [], []
    for _ in range(130):
        state["obs"] = obs
        plain.step_async(act())
        feats.append(lqr.features())
        obs, r, d, _ = plain.step_wait()
        lqr.reset(d)
        seen.append(obs), rewards.append(r), dones.append(d)
    if observe in (False, True):
        np.testing.assert_array_equal(obs_r[:, :, :8], np.array(seen))
    if observe == "setpoint":  # the lag and the reference columns
        np.testing.assert_allclose(obs_r[:-1], np.array(feats)[:, :, 6:8], rtol=1e-6, atol=1e-6)
    elif observe is not False:
        np.testing.assert_allclose(features[:-1], np.array(feats), rtol=1e-6, atol=1e-6)
        assert np.abs(features).max() <= 10.0 and np.isfinite(features).all()
    np.testing.assert_array_equal(rew_r, np.array(rewards))
    np.testing.assert_array_equal(done_r, np.array(dones))


def test_the_applied_duty_is_the_lqr_command_plus_the_scaled_action():
    venv = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=1)
    wrapped = VecResidualLQR(venv, ResidualSpec(scale=0.25))
    obs = wrapped.reset()
    twin = LQRController.from_env(venv.venv.venv)
    for a in (0.4, -1.0, 1.0, 0.0):
        expected = np.clip(twin(obs) + 0.25 * a, 0.0, 1.0)
        twin.set_applied(expected)
        wrapped.step_async(np.full((2, 1), a, np.float32))
        obs, *_ = wrapped.step_wait()
        np.testing.assert_allclose(venv.venv.last_info["duty"], expected[:, 0], atol=1e-3)  # 10-bit PWM


def test_the_penalty_costs_the_training_reward_only():
    """penalty * |a| comes off the reward of the training wrapper (the action clipped to +-1 as
    the duty's correction is); an evaluation wrapper (penalty=False) passes the env's rewards."""
    spec = ResidualSpec(scale=0.25, penalty=0.05)
    train, plain = (VecResidualLQR(make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=3), spec, penalty=p)
                    for p in (True, False))
    train.reset(), plain.reset()
    for a in ([0.4, -0.2], [0.0, 0.0], [-3.0, 1.0]):
        act = np.array(a, np.float32).reshape(2, 1)
        train.step_async(act), plain.step_async(act)
        (_, r_train, *_), (_, r_plain, *_) = train.step_wait(), plain.step_wait()
        np.testing.assert_allclose(r_plain - r_train, 0.05 * np.minimum(np.abs(a), 1.0), rtol=1e-5, atol=1e-7)
        assert r_train.dtype == r_plain.dtype


def test_wrapper_needs_a_maglev_env_and_a_duty_action():
    from stable_baselines3.common.env_util import make_vec_env

    with pytest.raises(ValueError, match="Box action space of shape"):
        VecResidualLQR(make_vec_env("CartPole-v1", n_envs=1))
    with pytest.raises(ValueError, match="does not wrap a MagLev env"):
        VecResidualLQR(make_vec_env("Pendulum-v1", n_envs=1))


class _ZeroAgent:
    """A model that always corrects by a = 0 (what SB3's predict gives, for ModelPolicy)."""

    def __init__(self, observation_space):
        import gymnasium as gym

        self.observation_space = observation_space
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def predict(self, obs, deterministic=True):
        return np.zeros((len(obs), 1), np.float32), None


@pytest.mark.parametrize("name", ["randomized", "delay"])  # delay: the correction joins the queue
def test_a_zero_residual_agent_in_the_harness_scores_as_lqr(name):
    """The chain a loaded residual model acts through (agents.loading: the residual wrapper over
    the harness's observations) with a zero correction plays lqr exactly."""
    from agents.hyperparameters import Hyperparams
    from agents.loading import ModelPolicy, ObservationFeed
    from agents.wrappers import wrap

    scenario = select(default_suite(episodes=8), name)[0]

    def build(env, sc):
        feed = ObservationFeed(env)
        chain = wrap(feed, Hyperparams(algo="sac", residual=ResidualSpec()), ("residual",), evaluation=True)
        return ModelPolicy(_ZeroAgent(chain.observation_space), feed, chain, "zero+lqr")

    ours = run_scenario(PolicyEntry("zero+lqr", "callable", "", build), scenario)
    base = run_scenario(resolve("lqr"), scenario)
    np.testing.assert_array_equal(ours.trajectories.gap, base.trajectories.gap)
    assert ours.summary["rms_mm"] == base.summary["rms_mm"]


def test_terminal_observation_carries_the_features_of_the_last_observation():
    """observe=True: a member's terminal observation gets what its controller would have seen
    there (a copy of it, stepped once more), and the live controller is not advanced by that."""
    venv = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0, env_kwargs={"max_episode_steps": 5})
    wrapped = VecResidualLQR(venv, ResidualSpec(observe=True))
    wrapped.reset()
    twin = LQRController.from_env(venv.venv.venv)
    for _ in range(5):
        wrapped.step_async(np.zeros((2, 1), np.float32))
        obs, _, dones, infos = wrapped.step_wait()
    assert dones.all()
    for i in range(2):
        assert infos[i]["terminal_observation"].shape == (8 + len(LQRController.FEATURES),)
    # replay the raw observations through a twin: its features at the terminal observation
    raw = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0, env_kwargs={"max_episode_steps": 5})
    o = raw.reset()
    for _ in range(5):
        raw.step_async(twin(o))
        o, _, d, inf = raw.step_wait()
    last = np.stack([inf[i]["terminal_observation"] for i in range(2)])
    twin(last)
    for i in range(2):
        np.testing.assert_allclose(infos[i]["terminal_observation"][8:], twin.features()[i], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(obs[:, :8], o)  # the next episodes' first observations, as without


@pytest.mark.parametrize("observe", [False, True, "only", "setpoint"])
def test_train_a_residual_agent_and_evaluate_it_as_one(tmp_path, observe):
    """A smoke run with ``residual``: the config records it, the model acts in [-1, 1], and the
    harness entry (the run's chain rebuilt over the harness's observations, a fresh LQR for its
    env) applies the duties the training wrappers apply on a stepping env."""
    from agents.leaderboard import discover_entries
    from agents.loading import load_model
    from agents.runs import find_runs
    from agents.wrappers import wrap

    argv = ["--algo", "sac", "-n", "300", "-f", str(tmp_path / "logs"), "--seed", "0", "--n-envs", "2",
            "--eval-freq", "200", "--eval-episodes", "2", "--n-eval-envs", "2", "--no-progress", "-v", "0",
            "--no-final-eval", "--env-kwargs", "episode_seconds:0.1", "-params", "learning_starts:100",
            "batch_size:32", "buffer_size:2000", "gradient_steps:1", "policy_kwargs:dict(net_arch=[16])",
            f"residual:dict(scale=0.2, observe={observe!r})", "reward_shift:0.9"]
    assert train.main(argv) == 0
    run = tmp_path / "logs" / "sac" / "MagLev-v0_1"
    assert yaml.safe_load((run / "config.yml").read_text(encoding="utf-8"))["MagLev-v0"]["residual"] == \
        f"dict(scale=0.2, observe={observe!r})"
    loaded = load_model(run / "MagLev-v0.zip")
    assert loaded.residual == ResidualSpec("lqr", 0.2, observe)
    assert loaded.wrappers == ("residual", "reward_shift", "frame_stack", "normalize")
    [found] = find_runs(tmp_path / "logs")
    assert found.residual == "lqr"
    names = [name for name, *_ in discover_entries(tmp_path / "logs", builtins=())]
    assert names == ["sac/MagLev-v0_1 (seed 0, residual on lqr)"]
    assert (loaded.model.action_space.low, loaded.model.action_space.high) == (-1.0, 1.0)

    env = MagLevVectorEnv(num_envs=3)
    obs, _ = env.reset(seed=5)
    policy = resolve(run / "MagLev-v0.zip").build(env, None)
    policy.reset()
    stepping = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=5, monitor=False)
    chain = wrap(stepping, loaded.hyperparams, loaded.wrappers, evaluation=True,
                 vecnormalize_path=loaded.vecnormalize_path)
    seen = chain.reset()
    for _ in range(20):
        w = policy(obs)
        assert w.shape == (3, 1) and np.all((w >= 0) & (w <= 1))
        obs, _, _, _, info = env.step(w)
        action, _ = loaded.model.predict(seen, deterministic=True)
        seen, *_ = chain.step(action)
        np.testing.assert_allclose(info["duty"], stepping.last_info["duty"], atol=1e-6)
    other = MagLevVectorEnv(num_envs=1, obs_mode="state")  # 4 components
    if observe in ("only", "setpoint"):  # the agent sees the controller's features alone: any obs mode
        assert resolve(run / "MagLev-v0.zip").build(other, None)(other.reset(seed=0)[0]).shape == (1, 1)
    else:
        with pytest.raises(ValueError, match="shape"):
            resolve(run / "MagLev-v0.zip").build(other, None)


def test_residual_with_normalize_actions_is_refused_before_training(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        train.main(["--algo", "sac", "-n", "10", "-f", str(tmp_path / "logs"), "--no-progress",
                    "-params", "residual:True", "normalize_actions:True"])
    assert exc.value.code == 2
    assert "drop normalize_actions" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train.main(["--algo", "sac", "-n", "10", "-f", str(tmp_path / "logs"), "--no-progress",
                    "-params", "residual:dict(scale=2)"])
    assert "residual scale must be a number in (0, 1]" in capsys.readouterr().err
    assert not list((tmp_path / "logs").glob("*/*_*"))


def test_a_bipolar_drive_lets_the_correction_take_the_duty_below_zero():
    """With a bipolar drive (duties down to -1) the corrected duty is clipped at -1, not at 0:
    an agent can reverse the coil as the drive can."""
    venv = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=1, env_kwargs={"drive": {"bipolar": True}})
    wrapped = VecResidualLQR(venv, ResidualSpec(scale=1.0))
    assert wrapped.controller.w_min == -1.0
    wrapped.reset()
    wrapped.step_async(np.full((2, 1), -1.0, np.float32))
    wrapped.step_wait()
    duty = venv.venv.last_info["duty"]
    assert np.all(duty < -0.3) and np.all(duty >= -1.0)


def test_the_agents_observation_space_appends_the_features_within_ten():
    """observe=True: the env's bounds followed by one +-10 bound per controller feature;
    "setpoint": the two set-point features alone, within +-10; False: the env's space itself."""
    import gymnasium as gym

    from agents.residual import SETPOINT_FEATURES, observation_space

    env_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    both = observation_space(env_space, ResidualSpec(observe=True))
    k = len(LQRController.FEATURES)
    assert both.shape == (3 + k,)
    np.testing.assert_array_equal(both.low, [-1.0] * 3 + [-10.0] * k)
    np.testing.assert_array_equal(both.high, [1.0] * 3 + [10.0] * k)
    sp = observation_space(env_space, ResidualSpec(observe="setpoint"))
    np.testing.assert_array_equal(sp.high, [10.0] * len(SETPOINT_FEATURES))
    assert observation_space(env_space, ResidualSpec()) is env_space


def test_an_ended_episode_resets_only_its_own_members_controller():
    """When one member's episode ends (duty 0: the ball falls) and the other's goes on, only
    the ended member's controller starts afresh (the bias and integral of a start at rest from
    that first reading, as a restarted copy of it finds them); the other keeps its observer's
    bias and its integral."""
    venv = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=1)
    wrapped = VecResidualLQR(venv, ResidualSpec(scale=1.0, observe=True))
    wrapped.reset()
    bias, integral = (len(venv.observation_space.low) + LQRController.FEATURES.index(n) for n in ("bias", "integral"))
    for _ in range(200):
        wrapped.step_async(np.array([[-1.0], [0.0]], np.float32))
        obs, _, dones, _ = wrapped.step_wait()
        if dones.any():
            break
    assert dones.tolist() == [True, False]
    restarted = wrapped.controller.lookahead([0])
    restarted.reset()
    restarted(obs[:1, : len(venv.observation_space.low)])
    start = restarted.features()[0].astype(np.float32)
    assert obs[0, bias] == start[3] and obs[0, integral] == start[4]
    assert abs(obs[1, bias]) > 0.1 and abs(obs[1, integral]) > 0.1


def test_lookahead_steps_like_a_deep_copy_and_leaves_the_controller_alone():
    """lookahead() (the terminal observation's controller) answers one more call as a deep copy
    does, shares the designs instead of copying them, and the original's next call is the one
    it would have made without it (scheduled, with a drive delay: every piece of state)."""
    import copy

    env = MagLevVectorEnv(num_envs=3, drive={"delay_steps": 1})
    c = LQRController.from_env(env, scheduled=True)
    with pytest.raises(RuntimeError, match="first call"):
        c.lookahead()
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        c.set_applied(c(obs) + 0.01)
        obs, *_ = env.step(c._u_prev.astype(np.float32))
    c.reset(np.array([False, True, False]))  # one member starts afresh on the next call
    ahead, deep, untouched = c.lookahead(), copy.deepcopy(c), copy.deepcopy(c)
    assert ahead.designs is c.designs and ahead._K is c._K
    np.testing.assert_array_equal(ahead(obs), deep(obs))
    np.testing.assert_array_equal(ahead.features(), deep.features())
    np.testing.assert_array_equal(c(obs), untouched(obs))
    np.testing.assert_array_equal(c.features(), untouched.features())
    # the ended members alone (a batch of theirs), by indices or by mask
    for members in ([2, 1], np.array([False, True, True])):
        ahead, deep = untouched.lookahead(members), copy.deepcopy(untouched)
        rows = [2, 1] if isinstance(members, list) else [1, 2]
        np.testing.assert_allclose(ahead(obs[rows]), deep(obs)[rows], rtol=1e-12, atol=0)
        np.testing.assert_allclose(ahead.features(), deep.features()[rows], rtol=1e-12, atol=1e-15)
    # no member, or an index that is not an integer: named, not numpy's IndexError
    for members in ([], np.array([], int), np.zeros(3, bool), [0.5]):
        with pytest.raises(ValueError, match="lookahead members"):
            untouched.lookahead(members)


def test_an_episode_end_copies_no_design(monkeypatch):
    """The terminal observation's features come from lookahead(), not a deep copy of the
    controller (which copied every design at each step an episode ended: 1 ms on lqr-scheduled)."""
    def refuse(self, memo):
        raise AssertionError("the controller was deep-copied")

    monkeypatch.setattr(LQRController, "__deepcopy__", refuse)
    venv = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0, env_kwargs={"max_episode_steps": 3})
    wrapped = VecResidualLQR(venv, ResidualSpec(base="lqr-scheduled", observe=True))
    wrapped.reset()
    for _ in range(3):
        wrapped.step_async(np.zeros((2, 1), np.float32))
        _, _, dones, infos = wrapped.step_wait()
    assert dones.all() and infos[0]["terminal_observation"].shape == wrapped.observation_space.shape


def test_wrapper_refuses_what_would_change_the_controllers_observation():
    """Below the residual, VecNormalize made the controller decode normalised readings (no error,
    the ball fell at a = 0) and a frame stack failed as a bare shape error; a Gymnasium env (not
    an SB3 VecEnv) failed on its action space's batch axis or a missing num_envs."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

    for below, name in ((lambda v: VecNormalize(v), "VecNormalize"), (lambda v: VecFrameStack(v, 2), "VecFrameStack")):
        with pytest.raises(ValueError, match=f"must wrap the batched env below {name}"):
            VecResidualLQR(below(make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0)))
    VecResidualLQR(VecNormalize(make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0), norm_obs=False))  # rewards only
    for env in (MagLevVectorEnv(num_envs=2), gym.make("MagLev-v0")):
        with pytest.raises(TypeError, match="wraps an SB3 VecEnv"):
            VecResidualLQR(env)


def test_a_two_coil_residual_corrects_both_windings_lqr_duties():
    """On MagLevTwoCoil-v0 the agent acts in Box(-1, 1, (2,)): each winding's duty is its lqr
    duty plus ``scale`` times its action, the penalty sums both corrections, and the agent sees
    the two-coil controller's ten features (winding 2's current and duty included)."""
    spec = ResidualSpec(scale=0.25, observe=True, penalty=0.05)
    venv = make_vec_env_for_sb3("MagLevTwoCoil-v0", n_envs=2, seed=1)
    wrapped = VecResidualLQR(venv, spec)
    assert (wrapped.action_space.shape, wrapped.action_space.low.min(), wrapped.action_space.high.max()) == ((2,), -1, 1)
    k = len(LQRController.FEATURES_TWO_COIL)
    assert wrapped.controller.feature_names == LQRController.FEATURES_TWO_COIL
    d = venv.observation_space.shape[0]  # the two-coil env's observation (winding 2's current and duty in it)
    obs = wrapped.reset()
    assert obs.shape == (2, d + k)  # the env's observation, then the features
    plain = VecResidualLQR(make_vec_env_for_sb3("MagLevTwoCoil-v0", n_envs=2, seed=1), spec, penalty=False)
    plain.reset()
    twin = LQRController.from_env(make_vec_env_for_sb3("MagLevTwoCoil-v0", n_envs=2, seed=1).venv.venv)
    base = twin(obs[:, :d])
    np.testing.assert_allclose(obs[:, d:], twin.features(), rtol=1e-5, atol=1e-5)
    for a in ([[0.4, -0.2], [1.0, 0.0]], [[-3.0, 0.5], [0.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]]):
        act = np.array(a, np.float32)
        expected = np.clip(base + 0.25 * np.clip(act, -1, 1), 0.0, 1.0)
        twin.set_applied(expected)
        wrapped.step_async(act), plain.step_async(act)
        (obs, r_train, *_), (_, r_plain, *_) = wrapped.step_wait(), plain.step_wait()
        info = venv.venv.last_info
        np.testing.assert_allclose(np.stack([info["duty"], info["duty2"]], axis=1), expected, atol=1e-3)  # 10-bit PWM
        np.testing.assert_allclose(r_plain - r_train, 0.05 * np.abs(np.clip(act, -1, 1)).sum(axis=1), rtol=1e-5, atol=1e-7)
        base = twin(obs[:, :d])
        feats = twin.features()
        np.testing.assert_allclose(obs[:, d:], feats, rtol=1e-5, atol=1e-5)  # the features of the observation seen
    assert np.isfinite(feats).all() and np.abs(feats).max() <= 10.0
    current2, duty2 = (LQRController.FEATURES_TWO_COIL.index(n) for n in ("current2", "duty2"))
    assert np.abs(feats[:, duty2]).max() > 0  # winding 2's correction shows in its duty's feature


def test_the_shipped_sac_entry_trains_a_residual_agent_on_the_two_coil_plant(tmp_path):
    """``train.py --algo sac --env MagLevTwoCoil-v0`` runs on the shipped sac.yml (a smoke run:
    its budget and buffer cut), and its model acts with two corrections in the harness."""
    from agents.loading import load_model
    from maglev_gym.envs import MagLevTwoCoilVectorEnv

    argv = ["--algo", "sac", "--env", "MagLevTwoCoil-v0", "-n", "200", "-f", str(tmp_path / "logs"), "--seed", "0",
            "--n-envs", "2", "--eval-freq", "-1", "--no-progress", "-v", "0", "--no-final-eval",
            "--env-kwargs", "episode_seconds:0.1", "-params", "learning_starts:100", "batch_size:32",
            "buffer_size:2000", "gradient_steps:1", "policy_kwargs:dict(net_arch=[16])"]
    assert train.main(argv) == 0
    run = tmp_path / "logs" / "sac" / "MagLevTwoCoil-v0_1"
    loaded = load_model(run / "MagLevTwoCoil-v0.zip")
    assert loaded.residual == ResidualSpec("lqr", 0.1, "only", 0.02)
    assert loaded.model.action_space.shape == (2,)
    env = MagLevTwoCoilVectorEnv(num_envs=3)
    obs, _ = env.reset(seed=2)
    policy = resolve(run / "MagLevTwoCoil-v0.zip").build(env, None)
    policy.reset()
    for _ in range(5):
        w = policy(obs)
        assert w.shape == (3, 2) and np.all((w >= 0) & (w <= 1))
        obs, *_ = env.step(w)


def test_the_shipped_ppo_entry_trains_on_the_two_coil_plant(tmp_path):
    """``train.py --algo ppo --env MagLevTwoCoil-v0`` was refused (ppo.yml had no entry for it);
    the one-coil settings now train a plain agent on both duties (a smoke run)."""
    from agents.hyperparameters import load_entry
    from agents.loading import load_model

    assert load_entry("ppo", "MagLevTwoCoil-v0") == load_entry("ppo", "MagLev-v0")
    argv = ["--algo", "ppo", "--env", "MagLevTwoCoil-v0", "-n", "64", "-f", str(tmp_path / "logs"), "--seed", "0",
            "--n-envs", "2", "--eval-freq", "-1", "--no-progress", "-v", "0", "--no-final-eval",
            "--env-kwargs", "episode_seconds:0.1", "-params", "n_steps:32", "batch_size:64"]
    assert train.main(argv) == 0
    loaded = load_model(tmp_path / "logs" / "ppo" / "MagLevTwoCoil-v0_1" / "MagLevTwoCoil-v0.zip")
    assert loaded.model.action_space.shape == (2,) and loaded.residual is None
