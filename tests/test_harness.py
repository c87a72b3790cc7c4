"""Harness: deterministic, any policy plugs in, bad policies give clear errors."""

from pathlib import Path

import numpy as np
import pytest

from agents.evaluation import (
    BUILTINS,
    ConstantPolicy,
    PolicyEntry,
    PolicyError,
    Scenario,
    default_suite,
    resolve,
    run_scenario,
    run_suite,
    select,
)
from maglev_gym import physics


def _small_suite():
    # every scenario, fewer and shorter episodes (the randomised one keeps its size)
    out = []
    for s in default_suite("mls"):
        s = s if s.name == "randomized" else s.with_episodes(4)
        out.append(Scenario(s.name, s.episodes, s.seed, {**s.env_kwargs, "episode_seconds": 1.0},
                            s.references, s.initial_gaps, s.success_band, s.abs_band))
    return out


def test_suite_shape():
    for name in physics.preset_names():
        suite = default_suite(name)
        names = [s.name for s in suite]
        assert names == ["hold", "steps", "tracking", "randomized", "impulse", "mass-change", "noisy", "delay"]
        rand = next(s for s in suite if s.name == "randomized")
        assert rand.episodes >= 100 and rand.env_kwargs["randomize"]
        assert len({s.seed for s in suite}) == len(suite)
        p = physics.preset(name)
        for s in suite:
            if s.references is not None:  # every fixed reference is reachable
                assert physics.equilibrium(p, gap=np.asarray(s.references)).duty.max() < 0.9
    with pytest.raises(ValueError, match="unknown scenario"):
        select(default_suite("mls"), "hold,nope")


def test_harness_is_deterministic():
    suite = select(_small_suite(), "hold,randomized,noisy")  # the random draws: plants, sensors, noise
    a = run_suite("lqr-scheduled", suite)
    b = run_suite("lqr-scheduled", suite)
    for name in a:
        np.testing.assert_equal(a[name].summary, b[name].summary)  # NaN == NaN here
        np.testing.assert_array_equal(a[name].trajectories.gap, b[name].trajectories.gap)
    r1 = run_scenario("random", suite[0])
    r2 = run_scenario("random", suite[0])
    np.testing.assert_equal(r1.summary, r2.summary)


def test_any_callable_plugs_in_and_matches_the_builtin():
    sc = select(_small_suite(), "hold")[0]
    duty = ConstantPolicy(physics.preset("mls")).duty
    calls = []

    def policy(obs):
        calls.append(obs.shape)
        return np.full((obs.shape[0], 1), duty)

    a = run_scenario(policy, sc)
    b = run_scenario("constant", sc)
    assert calls[0] == (4, 8)
    np.testing.assert_equal(a.summary, b.summary)
    assert a.summary["success_rate"] == 0.0  # open loop falls or sticks


def test_an_entry_brings_its_env_kwargs_to_every_scenario():
    """A PolicyEntry's env_kwargs (a model's observation settings) reach the env the harness
    builds without the caller passing them; a scenario or an override that contradicts them is
    an error naming both values, an equal value is accepted."""
    sc = select(_small_suite(), "hold")[0]
    seen = []
    duty = ConstantPolicy(physics.preset("mls")).duty

    def build(env, scenario):
        seen.append(env.config.integral_time)
        return lambda obs: np.full((obs.shape[0], 1), duty)

    entry = PolicyEntry("slow-integral", "callable", "test", build, {"integral_time": 0.05})
    run_scenario(entry, sc)
    run_scenario(entry, sc, env_overrides={"integral_time": 0.05})
    run_suite(entry, [sc])
    assert seen == [0.05, 0.05, 0.05]
    with pytest.raises(ValueError, match=r"integral_time=0\.2.*'slow-integral' needs integral_time=0\.05"):
        run_scenario(entry, sc, env_overrides={"integral_time": 0.2})
    clash = Scenario(sc.name, sc.episodes, sc.seed, {**sc.env_kwargs, "integral_time": 0.1})
    with pytest.raises(ValueError, match=r"scenario 'hold' runs with integral_time=0\.1"):
        run_scenario(entry, clash)
    assert seen == [0.05, 0.05, 0.05]  # refused before any policy was built
    # a plain callable has no requirements: the overrides apply as given
    run_scenario(lambda env: build(env, None), sc, factory=True, env_overrides={"integral_time": 0.1})
    assert seen[-1] == 0.1


def test_episode_boundaries_and_metrics_come_from_the_step_info():
    sc = select(_small_suite(), "hold")[0]
    r = run_scenario("constant", sc)
    tr = r.trajectories
    # the open-loop ball leaves: each member's first episode ends early by termination
    assert tr.terminated.all()
    assert (tr.lengths < tr.gap.shape[1]).all()
    rows = np.arange(tr.gap.shape[0])
    last = tr.gap[rows, tr.lengths - 1]
    zmax = physics.preset("mls").z_max
    assert np.all((last <= 0.0) | (last >= zmax))  # the final step's true gap (from final_info)
    np.testing.assert_allclose(tr.reference[:, 0], sc.references)


def test_bad_policies_give_clear_errors():
    sc = select(_small_suite(), "hold")[0]
    with pytest.raises(PolicyError, match=r"shape \(4, 2\)"):
        run_scenario(lambda obs: np.zeros((obs.shape[0], 2)), sc)
    with pytest.raises(PolicyError, match="non-finite"):
        run_scenario(lambda obs: np.full((obs.shape[0], 1), np.nan), sc)

    def boom(obs):
        raise RuntimeError("kaput")

    with pytest.raises(PolicyError, match="kaput"):
        run_scenario(boom, sc)
    with pytest.raises(ValueError, match="not a built-in"):
        resolve("no-such-policy")
    with pytest.raises(ValueError, match="model file not found"):
        resolve("missing/model.zip")
    assert set(BUILTINS) == {"lqr", "lqr-scheduled", "constant", "random"}


def test_compare_with_baselines_reports_each_entry():
    from agents.evaluation import compare_with_baselines

    out = compare_with_baselines("constant", env_kwargs={"preset": "mls"}, n_episodes=2, scenarios="hold,steps",
                                 verbose=0)
    assert set(out["entries"]) == {"constant", "lqr"}
    assert out["entries"]["lqr"]["score"] > 99 > out["entries"]["constant"]["score"]
    assert out["entries"]["lqr"]["scenarios"]["steps"]["success_rate"] == 1.0
    bad = compare_with_baselines("missing.zip", n_episodes=1, verbose=0, baselines=())
    assert "model file not found" in bad["entries"]["missing.zip"]["error"]


def test_the_rig_scenario_narrows_the_plant_ranges_to_what_the_env_accepts():
    import gymnasium as gym

    from agents.evaluation.scenarios import plant_widths, realistic_suite
    from maglev_gym.envs import make_config

    assert {s.name: s for s in realistic_suite("mls")}["rig"].env_kwargs["randomization"]["mass"] == 0.25
    # the calibrated UAQ rig: +-25 % draws plants that no duty <= 1 holds at 4 mm
    rig_file = str(Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml")
    rig = {s.name: s for s in realistic_suite(rig_file)}["rig"]
    width = rig.env_kwargs["randomization"]["mass"]
    assert 0.0 < width < 0.25 and f"plants +-{100 * width:.0f} %" in rig.description
    gym.make("MagLev-v0", **rig.env_kwargs).reset(seed=0)
    wider = {**rig.env_kwargs, "randomization": {**rig.env_kwargs["randomization"], **plant_widths(width + 0.05)}}
    with pytest.raises(ValueError, match="unreachable equilibrium"):
        make_config(**wider)
