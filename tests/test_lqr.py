"""LQR baseline: design properties, and it holds the nominal plant on every preset."""

import numpy as np
import pytest
import scipy.signal

from agents.evaluation import Scenario, default_suite, run_scenario, select
from agents.lqr import LQRController, design, reachable_gaps, zoh
from maglev_gym import physics
from maglev_gym.envs import MagLevEnv, MagLevVectorEnv

PRESETS = physics.preset_names()


def test_zoh_matches_scipy():
    p = physics.preset("mls")
    A, B, C, D = physics.linearize(p, physics.equilibrium(p, gap=0.008), input="duty")
    Ad, Bd = zoh(A, B, 0.002)
    Ad2, Bd2, *_ = scipy.signal.cont2discrete((A, B, C, D), 0.002, method="zoh")
    np.testing.assert_allclose(Ad, Ad2, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Bd, Bd2, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("delay", [0, 1])
def test_design_is_stable_on_the_whole_grid(name, delay):
    p = physics.preset(name)
    Co = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    for z in reachable_gaps(p, 9):
        d = design(p, float(z), 0.002, delay_steps=delay)
        assert np.max(np.abs(d.closed_loop_poles)) < 1.0
        # the open loop is unstable (the reason for all this)
        assert np.max(np.abs(np.linalg.eigvals(d.Ad))) > 1.0
        # predictor-corrector observer error dynamics: (I - M C) Ao
        err = (np.eye(4) - d.M @ Co) @ d.Ao
        assert np.max(np.abs(np.linalg.eigvals(err))) < 1.0
        assert d.K.shape == (1, 4 + delay)
        assert 0 < d.w_eq < 1


def test_lqr_holds_every_nominal_hold_and_step_episode_on_mls():
    suite = select(default_suite("mls"), ["hold", "steps", "tracking"])
    for sc in suite:
        r = run_scenario("lqr", sc)
        tr = r.trajectories
        assert r.summary["success_rate"] == 1.0, sc.name
        assert not tr.terminated.any()
        assert (tr.lengths == tr.gap.shape[1]).all()
        if sc.name != "tracking":  # (tracking's references keep stepping)
            assert r.summary["rms_steady_mm"] < 0.06, sc.name
        if sc.name == "steps":  # 3.5 and 7 mm steps both ways: the prefilter keeps overshoot small
            assert r.summary["overshoot_pct"] < 10


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("entry", ["lqr", "lqr-scheduled"])
def test_lqr_holds_every_preset(name, entry):
    sc = select(default_suite(name), ["hold"])[0].with_episodes(8)
    sc = Scenario(sc.name, sc.episodes, sc.seed, {**sc.env_kwargs, "episode_seconds": 1.5},
                  sc.references, sc.initial_gaps, sc.success_band, sc.abs_band)
    r = run_scenario(entry, sc)
    assert r.summary["success_rate"] == 1.0
    zmax = float(physics.preset(name).z_max)
    assert r.summary["rms_steady_mm"] < 0.01 * zmax * 1e3  # under 1 % of the travel


def test_delay_aware_design_is_used_when_the_drive_delays():
    env = MagLevVectorEnv(num_envs=2, randomize=False, drive={"delay_steps": 1})
    c = LQRController.from_env(env)
    assert c.delay == 1 and c.designs[0].K.shape == (1, 5)
    env.close()


def test_reset_mask_across_autoresets_and_single_env():
    # short episodes: members autoreset several times; the controller must re-initialise them
    env = MagLevVectorEnv(num_envs=6, randomize=True, episode_seconds=0.4)
    c = LQRController.from_env(env, scheduled=True)
    obs, _ = env.reset(seed=3)
    terms = 0
    for _ in range(int(1.3 / env.dt)):
        obs, _, term, trunc, _ = env.step(c(obs))
        terms += int(np.sum(term))
        c.reset(term | trunc)
    assert terms == 0
    env.close()
    # the single env: (obs_dim,) in, (1,) out
    env = MagLevEnv(randomize=False)
    c = LQRController.from_env(env)
    obs, _ = env.reset(seed=0)
    for _ in range(500):
        a = c(obs)
        assert a.shape == (1,)
        obs, _, term, trunc, info = env.step(a)
        assert not term
    assert abs(info["gap"] - info["reference"]) < 2e-4


def test_state_observation_mode():
    sc = select(default_suite("mls"), ["hold"])[0].with_episodes(4)
    sc = Scenario("hold-state", 4, 1, {**sc.env_kwargs, "obs_mode": "state", "episode_seconds": 1.0},
                  sc.references, sc.initial_gaps, sc.success_band, sc.abs_band)
    assert run_scenario("lqr", sc).summary["success_rate"] == 1.0
