"""Property test: under random actions on every preset and option mix, no NaN/inf, obs in space."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from maglev_gym import physics
from maglev_gym.envs import MagLevEnv, MagLevVectorEnv

configs = st.fixed_dictionaries(
    {
        "preset": st.sampled_from(physics.preset_names()),
        "obs_mode": st.sampled_from(["sensor", "state"]),
        "randomize": st.booleans(),
        "drive": st.fixed_dictionaries({"pwm_bits": st.sampled_from([None, 4, 10]), "delay_steps": st.sampled_from([0, 1])}),
        "sensor": st.fixed_dictionaries({"adc_bits": st.sampled_from([None, 8, 12]), "ideal": st.booleans()}),
        "reference": st.fixed_dictionaries({"profile": st.sampled_from(["fixed", "steps"]), "step_seconds": st.just(0.05)}),
    }
)


@settings(max_examples=25, deadline=None)
@given(cfg=configs, seed=st.integers(0, 2**31 - 1), low=st.floats(-2.0, 0.6), span=st.floats(0.0, 3.0))
def test_random_actions_stay_finite_and_in_the_space(cfg: dict, seed: int, low: float, span: float) -> None:
    n, steps = 32, 100  # 3200 member-steps per example, across many autoresets
    venv = MagLevVectorEnv(n, **cfg)
    space = venv.single_observation_space
    obs, _ = venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        a = low + span * rng.random((n, 1))  # includes out-of-range actions (clipped)
        obs, r, term, trunc, info = venv.step(a)
        assert np.isfinite(obs).all() and np.isfinite(r).all()
        assert obs.dtype == np.float32
        assert np.all(obs >= space.low) and np.all(obs <= space.high)
        assert np.all((r >= 0) & (r <= 1))
        assert np.isfinite(info["current"]).all()
        if "final_obs" in info:
            f = info["final_obs"][info["_final_obs"]]
            assert np.all(f >= space.low) and np.all(f <= space.high)


@settings(max_examples=8, deadline=None)
@given(preset=st.sampled_from(physics.preset_names()), seed=st.integers(0, 2**31 - 1))
def test_single_env_observations_lie_in_the_space(preset: str, seed: int) -> None:
    env = MagLevEnv(preset=preset)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(300):
        assert env.observation_space.contains(obs)
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        assert np.isfinite(r)
        if term or trunc:
            obs, _ = env.reset()
