"""Harness: deterministic, any policy plugs in, bad policies give clear errors."""

import doctest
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
    realistic_suite,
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
    # a realistic-set scenario is no typo: it was called unknown, as 'nope' is
    with pytest.raises(ValueError, match=r"^'rig' is in the realistic set, not in the default set played here; valid: \['hold'"):
        select(default_suite("mls"), "rig")
    with pytest.raises(ValueError, match=r"^'eddy-lag' is not played on preset 'textbook' \(its plant's model"):
        select(realistic_suite("textbook"), "eddy-lag")
    with pytest.raises(ValueError, match=r"^'eddy-lag' is not played on MagLevTwoCoil-v0's preset 'mls' \(its plant's"):
        select(realistic_suite("mls", env_id="MagLevTwoCoil-v0"), "eddy-lag")
    # a suite cut down (or mixing presets) lacks a scenario itself: not one its preset leaves out,
    # and a suite of no set's scenarios names no set ("not in the  set played here")
    with pytest.raises(ValueError, match=r"^'tracking' is not in this suite; valid: \['hold', 'steps'\]$"):
        select(select(default_suite("mls"), "hold,steps"), "tracking")
    with pytest.raises(ValueError, match=r"^'eddy-lag' is not in this suite; valid"):
        select(default_suite("mls") + realistic_suite("textbook"), "eddy-lag")
    with pytest.raises(ValueError, match=r"^'hold' is in the default set, not in this suite; valid: \['mine'\]$"):
        select([Scenario(name="mine", episodes=1, seed=0)], "hold")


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


def test_the_random_baseline_draws_a_bipolar_drives_whole_range():
    """The ``random`` entry drew duties in ``[0, 1]`` on a bipolar drive too: a "uniform duty"
    baseline that never used the H-bridge's negative half. It draws in ``[w_min, 1]`` now, and
    a one-way drive's draws are the same as before."""
    sc = select(default_suite("hafner", episodes=2), "hold")[0]
    duty = run_scenario("random", sc, env_overrides={"drive": {"bipolar": True, "pwm_bits": None}}).trajectories.duty
    assert duty.min() < -0.5 and duty.max() > 0.5
    one_way = run_scenario("random", sc, env_overrides={"drive": {"pwm_bits": None}}).trajectories
    first = one_way.duty[:, 0]
    np.testing.assert_allclose(first, np.random.default_rng(sc.seed).uniform(0.0, 1.0, size=(sc.episodes, 1))[:, 0],
                               atol=1e-7)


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


def test_compare_with_baselines_plays_a_run_on_the_preset_it_trained_on(tmp_path):
    """A model whose run trained on rig.yaml was compared on mls's suite, with nothing said,
    unless the caller named the preset (train.py's final evaluation does): without one its
    run's preset is the suite's; a given one is kept, and a model without a run keeps mls."""
    import yaml

    from agents.evaluation import compare_with_baselines
    from maglev_gym.physics.preset_file import preset_digest

    rig = tmp_path / "rig.yaml"
    rig.write_bytes((Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml").read_bytes())
    runs = {}
    for n, kwargs in ((1, {"preset": str(rig)}), (2, {"preset": "textbook"})):
        run = tmp_path / "logs" / "sac" / f"MagLev-v0_{n}"
        run.mkdir(parents=True)
        (run / "MagLev-v0.zip").write_bytes(b"")  # not loadable: its entry's error, the suite is what is tested
        (run / "args.yml").write_text(yaml.safe_dump({"algo": "sac", "seed": 0, "env_kwargs": kwargs,
                                                      **({"preset_sha256": preset_digest(rig)} if n == 1 else {})}))
        runs[n] = run / "MagLev-v0.zip"
    loose = tmp_path / "model.zip"
    loose.write_bytes(b"")
    compare = {"n_episodes": 1, "scenarios": "hold", "verbose": 0, "baselines": ()}
    assert compare_with_baselines(str(runs[1]), **compare)["preset"] == str(rig)
    assert compare_with_baselines({"a": runs[1], "b": runs[1].parent}, **compare)["preset"] == str(rig)
    assert compare_with_baselines(str(runs[1]), env_kwargs={"preset": "mls"}, **compare)["preset"] == "mls"
    assert compare_with_baselines(str(loose), **compare)["preset"] == "mls"
    with pytest.raises(ValueError, match="different presets"):
        compare_with_baselines({"a": runs[1], "b": runs[2]}, **compare)
    # a copy of the file at another path is the same plant (by content, as the leaderboard compares)
    copy = tmp_path / "copy" / "rig.yaml"
    copy.parent.mkdir()
    copy.write_bytes(rig.read_bytes())
    run = tmp_path / "logs" / "sac" / "MagLev-v0_3"
    run.mkdir()
    (run / "MagLev-v0.zip").write_bytes(b"")
    (run / "args.yml").write_text(yaml.safe_dump({"algo": "sac", "seed": 0, "env_kwargs": {"preset": str(copy)},
                                                  "preset_sha256": preset_digest(copy)}))
    assert compare_with_baselines({"a": runs[1], "c": run / "MagLev-v0.zip"}, **compare)["preset"] == str(rig)


def test_compare_with_baselines_plays_a_run_in_the_env_it_trained_in(tmp_path):
    """A two-coil model compared without an env_id ran the one-coil suite and came back as an
    error row (its two duties); the run's env is the suite's, unless the caller names one."""
    import yaml

    from agents.evaluation import compare_with_baselines

    runs = {}
    for env_id in ("MagLevTwoCoil-v0", "MagLev-v0"):
        run = tmp_path / "logs" / "sac" / f"{env_id}_1"
        run.mkdir(parents=True)
        (run / f"{env_id}.zip").write_bytes(b"")  # not loadable: the suite's env is what is tested
        (run / "args.yml").write_text(yaml.safe_dump({"algo": "sac", "seed": 0, "env_id": env_id, "env_kwargs": {}}))
        runs[env_id] = run / f"{env_id}.zip"
    compare = {"n_episodes": 1, "scenarios": "hold", "verbose": 0, "baselines": ()}
    assert compare_with_baselines(str(runs["MagLevTwoCoil-v0"]), **compare)["env_id"] == "MagLevTwoCoil-v0"
    assert compare_with_baselines(str(runs["MagLev-v0"]), **compare)["env_id"] == "MagLev-v0"
    assert compare_with_baselines("constant", **compare)["env_id"] == "MagLev-v0"
    named = compare_with_baselines(str(runs["MagLevTwoCoil-v0"]), env_id="MagLev-v0", **compare)
    assert named["env_id"] == "MagLev-v0"
    with pytest.raises(ValueError, match="different envs"):
        compare_with_baselines({"a": runs["MagLevTwoCoil-v0"], "b": runs["MagLev-v0"]}, **compare)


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


def test_the_randomized_scenario_describes_the_ranges_its_preset_draws(tmp_path):
    """A preset file's env section may narrow the plant's randomisation (the calibration does
    where the defaults draw plants it cannot hold): the ``randomized`` scenario plays those
    ranges, and its description said "+-15 %" whatever they were."""
    rig_file = Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml"
    text = rig_file.read_text().replace("  control_period: 0.01\n", "  control_period: 0.01\n  randomization: "
                                        "{mass: 0.05, resistance: 0.1, inductance: 0.1, supply: 0.1}\n", 1)
    assert "randomization" in text
    (tmp_path / "rig.yaml").write_text(text)
    (tmp_path / "even.yaml").write_text(text.replace("mass: 0.05", "mass: 0.1"))
    rand = {s.name: s for s in default_suite(str(tmp_path / "rig.yaml"))}["randomized"]
    assert "(m +-5 %, R +-10 %, E +-10 %, the law +-10 %)" in rand.description
    even = {s.name: s for s in default_suite(str(tmp_path / "even.yaml"))}["randomized"]
    assert "(+-10 %)" in even.description
    assert "(+-15 %)" in {s.name: s for s in default_suite("mls")}["randomized"].description


def test_a_preset_files_env_section_sets_the_suites_gaps_and_noise():
    """The calibrated rig ran at 4-6 mm with its own sensor noise: the suites hold, step and
    add noise there (mls's 5-12 mm and noise would be 19 times the rig's gap noise)."""
    from agents.evaluation.scenarios import default_suite, env_defaults

    rig_file = str(Path(__file__).resolve().parents[1] / "data" / "uaq-levitador" / "rig.yaml")
    rig = env_defaults(rig_file)
    lo, hi = rig.reference.range
    suite = {s.name: s for s in default_suite(rig_file)}
    for name in ("hold", "steps"):
        refs = np.asarray(suite[name].references)
        assert lo - 1e-12 <= refs.min() and refs.max() <= hi + 1e-12 and refs.max() > refs.min()
    assert suite["noisy"].env_kwargs["sensor"] == {"noise_v": 5 * rig.sensor.noise_v,
                                                   "current_noise": 3 * rig.sensor.current_noise}
    assert {s.name: s for s in default_suite("mls")}["noisy"].env_kwargs["sensor"] == {"noise_v": 5 * 0.039,
                                                                                     "current_noise": 3 * 6.5e-3}


# --- bad input is refused before any work, naming the field ------------------------------------------

TINY = Scenario("a", 2, 0, {"randomize": False, "episode_seconds": 0.1})


def _duty(obs):
    return np.full((obs.shape[0], 1), 0.3)


@pytest.mark.parametrize("env_id", ["bogus", "maglev-v0", 0])
def test_compare_with_baselines_refuses_an_env_id_its_suites_do_not_run(env_id):
    from agents.evaluation import compare_with_baselines

    with pytest.raises(ValueError, match=rf"unknown env_id {env_id!r}.*MagLev-v0.*MagLevTwoCoil-v0"):
        compare_with_baselines("constant", env_id=env_id, n_episodes=1, scenarios="hold", verbose=0, baselines=())


def test_compare_with_baselines_runs_the_two_coil_suite_for_its_env_id():
    """A two-input policy fits the two-coil env only: it ran there, not on the one-coil suite."""
    from agents.evaluation import compare_with_baselines

    two = lambda obs: np.full((obs.shape[0], 2), 0.3)  # noqa: E731
    out = compare_with_baselines(two, env_id="MagLevTwoCoil-v0", n_episodes=1, scenarios="hold", verbose=0,
                                 baselines=())
    assert out["env_id"] == "MagLevTwoCoil-v0"
    assert out["entries"]["policy"]["error"] is None
    one = compare_with_baselines(two, n_episodes=1, scenarios="hold", verbose=0, baselines=())
    assert "expected (1, 1)" in one["entries"]["policy"]["error"]


def test_a_model_of_the_other_env_is_named_by_its_duties_and_env_id(tmp_path):
    """A MagLevTwoCoil-v0 model compared without ``env_id`` (the training docs' example) failed
    on its observation's width ("observes shape (10,) ... gives (8,)", or VecNormalize's
    statistics of a run), which named neither env; the reverse the same."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    from agents.evaluation import compare_with_baselines

    for env_id, other in (("MagLevTwoCoil-v0", "MagLev-v0"), ("MagLev-v0", "MagLevTwoCoil-v0")):
        path = tmp_path / f"{env_id}.zip"
        PPO("MlpPolicy", gym.make(env_id), n_steps=64, batch_size=32, device="cpu").save(path)
        with pytest.warns(UserWarning, match="bare model"):
            out = compare_with_baselines(str(path), env_id=other, n_episodes=1, scenarios="hold", verbose=0,
                                         baselines=())
        error = out["entries"][str(path)]["error"]
        mine, theirs = ("two duties", "duty") if env_id == "MagLevTwoCoil-v0" else ("duty", "two duties")
        assert f"acts on shape ({2 if mine == 'two duties' else 1},) ({env_id}'s {mine})" in error, error
        assert f"this env takes shape ({1 if mine == 'two duties' else 2},) ({other}'s {theirs})" in error, error
        assert f"env_id={env_id!r}" in error, error


@pytest.mark.parametrize(("kwargs", "exc", "match"), [
    ({"n_episodes": 0}, ValueError, r"n_episodes must be an integer >= 1, got 0"),
    ({"n_episodes": -2}, ValueError, r"n_episodes must be an integer >= 1, got -2"),
    ({"n_episodes": 1.9}, TypeError, r"n_episodes must be an integer >= 1, got 1\.9"),
    ({"n_episodes": True}, TypeError, r"n_episodes must be an integer >= 1, got True"),
    ({"seed": -5}, ValueError, r"seed must be an integer >= 0, got -5"),
    ({"seed": "x"}, TypeError, r"seed must be an integer >= 0, got 'x'"),
    ({"baselines": "lqr"}, TypeError, r"baselines must be a tuple of entry names.*got 'lqr'"),
    ({"baselines": ("lqr", 3)}, TypeError, r"baselines\[1\] must be an entry name"),
    ({"env_kwargs": ["preset"]}, TypeError, r"env_kwargs must be a dict"),
])
def test_compare_with_baselines_refuses_bad_arguments(kwargs, exc, match):
    from agents.evaluation import compare_with_baselines

    with pytest.raises(exc, match=match):
        compare_with_baselines("constant", **{"n_episodes": 1, "scenarios": "hold", "verbose": 0, **kwargs})


def test_a_scenario_refuses_an_env_id_it_cannot_run():
    with pytest.raises(ValueError, match=r"scenario 'a': unknown env_id 'x'; valid: \['MagLev-v0', 'MagLevTwoCoil-v0'\]"):
        Scenario("a", 2, 0, {}, env_id="x")
    assert Scenario("a", 2, 0, env_id="MagLevTwoCoil-v0").env_id == "MagLevTwoCoil-v0"


@pytest.mark.parametrize(("actions", "match"), [
    (lambda obs: [["0.3"]] * obs.shape[0], "real numbers.*<U3"),
    (lambda obs: {"duty": 0.3}, "real numbers.*object"),
    (lambda obs: object(), "real numbers.*object"),
    (lambda obs: [[0.3], [0.3, 0.3]], "number array of shape \\(2, 1\\)"),
    (lambda obs: np.full((obs.shape[0], 1), 0.3 + 0.1j), "real numbers.*complex"),
    (lambda obs: np.ones((obs.shape[0], 1), dtype=bool), "real numbers.*bool"),
])
def test_actions_that_are_not_real_numbers_are_a_policy_error(actions, match):
    with pytest.raises(PolicyError, match=match):
        run_scenario(actions, TINY)


def test_a_policy_whose_reset_raises_is_a_policy_error_naming_it():
    class Stubborn:
        name = "stubborn"

        def __call__(self, obs):
            return _duty(obs)

        def reset(self, mask):
            raise RuntimeError("cannot reset")

    with pytest.raises(PolicyError, match="policy stubborn's reset raised RuntimeError: cannot reset"):
        run_scenario(Stubborn(), TINY)


def test_reset_is_called_at_the_start_and_with_the_members_whose_episode_ended():
    """What the README promises a stateful policy: ``reset(mask)`` with every member before the
    first call, then, under the batched env's SAME_STEP autoreset, with the finished members
    right after the step that ended their episode (before the next call hands over their new
    episode's first observation)."""
    hold = float(physics.equilibrium(physics.preset("mls"), gap=0.008).duty)
    events = []

    class Stateful:
        def __call__(self, obs):
            events.append("call")
            return np.array([[0.0], [hold]])  # member 0 drops its ball, member 1 holds it to the end

        def reset(self, mask):
            events.append(tuple(bool(m) for m in mask))

    scenario = Scenario("a", 2, 0, {"randomize": False, "episode_seconds": 0.2}, references=(0.008, 0.008),
                        initial_gaps=(0.008, 0.008))
    r = run_scenario(Stateful(), scenario)
    dropped, held = (int(n) for n in r.trajectories.lengths)
    assert r.trajectories.terminated.tolist() == [True, False] and dropped < held == 100
    resets = [(k, e) for k, e in enumerate(events) if e != "call"]
    # event k is preceded by k - (resets before it) calls
    calls_before = [k - j for j, (k, _) in enumerate(resets)]
    assert [e for _, e in resets][:2] == [(True, True), (True, False)]
    assert calls_before[:2] == [0, dropped]
    assert resets[-1][1][1] and calls_before[-1] == held  # member 1's truncation, the scenario's last step


@pytest.mark.parametrize(("call", "exc", "match"), [
    (lambda: run_scenario(_duty, TINY, factory="no"), TypeError, "factory must be a bool.*'no'"),
    (lambda: run_scenario(_duty, TINY, env_overrides=[("preset", "mls")]), TypeError, "env_overrides must be a dict"),
    (lambda: run_scenario(_duty, "hold"), TypeError, "scenario must be a Scenario, got 'hold'"),
    (lambda: run_suite(_duty, "hold"), TypeError, "scenarios must be a list of Scenario.*got 'hold'"),
    (lambda: run_suite(_duty, [TINY, "hold"]), TypeError, r"scenarios\[1\] must be a Scenario"),
    (lambda: run_suite(_duty, [TINY, TINY]), ValueError, r"scenario names must be unique in a suite, got \['a'\]"),
    (lambda: run_suite(_duty, [TINY], factory=1), TypeError, "factory must be a bool"),
    (lambda: run_suite(_duty, [TINY], progress="yes"), TypeError, "progress must be a bool"),
])
def test_the_harness_refuses_bad_arguments(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


@pytest.mark.parametrize("suite", ["default", "realistic"])
@pytest.mark.parametrize(("kwargs", "exc", "match"), [
    ({"episodes": 0}, ValueError, "episodes must be an integer >= 1, got 0"),
    ({"episodes": -3}, ValueError, "episodes must be an integer >= 1, got -3"),
    ({"episodes": True}, TypeError, "episodes must be an integer >= 1, got True"),
    ({"episodes": 2.7}, TypeError, r"episodes must be an integer >= 1, got 2\.7"),
    ({"episodes": "3"}, TypeError, "episodes must be an integer >= 1, got '3'"),
    ({"seed": "x"}, TypeError, "seed must be an integer >= 0, got 'x'"),
    ({"seed": -1}, ValueError, "seed must be an integer >= 0, got -1"),
    ({"env_id": "x"}, ValueError, "unknown env_id 'x'"),
])
def test_the_suites_refuse_bad_counts(suite, kwargs, exc, match):
    from agents.evaluation import SUITES

    with pytest.raises(exc, match=match):
        SUITES[suite]("mls", **kwargs)


@pytest.mark.parametrize(("kwargs", "exc", "match"), [
    ({"episodes": 2.0}, TypeError, r"scenario 'a': episodes must be an integer >= 1, got 2\.0"),
    ({"episodes": True}, TypeError, "episodes must be an integer >= 1, got True"),
    ({"episodes": float("nan")}, TypeError, "episodes must be an integer >= 1, got nan"),
    ({"episodes": "2"}, TypeError, "episodes must be an integer >= 1, got '2'"),
    ({"episodes": 0}, ValueError, "episodes must be an integer >= 1, got 0"),
    ({"seed": 1.5}, TypeError, r"seed must be an integer >= 0, got 1\.5"),
    ({"seed": -1}, ValueError, "seed must be an integer >= 0, got -1"),
    ({"success_band": float("nan")}, ValueError, "success_band must be a finite real number > 0.0, got nan"),
    ({"success_band": -1.0}, ValueError, r"success_band must be a finite real number > 0.0, got -1\.0"),
    ({"success_band": "0.1"}, TypeError, "success_band must be a finite real number"),
    ({"abs_band": float("nan")}, ValueError, "abs_band must be a finite real number >= 0.0, got nan"),
    ({"abs_band": -1.0}, ValueError, r"abs_band must be a finite real number >= 0.0, got -1\.0"),
    ({"env_kwargs": None}, TypeError, "env_kwargs must be a dict.*got None"),
    ({"name": 3}, TypeError, "scenario name must be a str"),
])
def test_a_scenario_refuses_bad_fields(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        Scenario(**{"name": "a", "episodes": 2, "seed": 0, **kwargs})


@pytest.mark.parametrize(("episodes", "exc"), [(2.5, TypeError), (True, TypeError), (0, ValueError), ("4", TypeError)])
def test_with_episodes_refuses_a_count_that_is_not_a_positive_int(episodes, exc):
    with pytest.raises(exc, match=f"scenario 'a': episodes must be an integer >= 1, got {episodes!r}"):
        TINY.with_episodes(episodes)
    assert TINY.with_episodes(np.int64(3)).episodes == 3


def test_a_factory_that_is_a_policy_or_returns_no_policy_is_named():
    from agents.evaluation.harness import PolicyError

    scenario = Scenario("a", 2, 0, {"randomize": False, "episode_seconds": 0.1})

    def constant(obs):
        return np.full((obs.shape[0], 1), 0.3)

    with pytest.raises(PolicyError, match="the factory constant .* raised AttributeError"):
        run_scenario(constant, scenario, factory=True)
    with pytest.raises(TypeError, match="must be a callable obs -> action, got ndarray from the factory"):
        run_scenario(lambda env: np.zeros(3), scenario, factory=True)


def test_summaries_say_how_many_episodes_settled_and_tables_never_round_a_loss_away():
    """Settling time averaged the settled episodes alone, unsaid; 199 of 200 printed as 100 %."""
    from agents.evaluation.metrics import success_percent, summarize

    per = {"success": np.array([True, True, True, False]), "rms": np.full(4, 1e-4), "rms_steady": np.full(4, 1e-4),
           "settling_time": np.array([0.2, np.nan, 0.4, 0.1]), "overshoot": np.zeros(4), "chatter": np.zeros(4),
           "power": np.ones(4)}
    s = summarize(per)
    assert s["settling_time_s"] == pytest.approx(0.3) and s["settled_fraction"] == pytest.approx(2 / 3)
    assert [success_percent(x) for x in (1.0, 0.995, 0.9375, 0.0)] == ["100", "99.5", "93.7", "0"]


def test_scenarios_check_their_gaps_and_their_preset():
    """A scenario's references failed at run time with numpy's messages (after the scenarios
    before it had run); the preset override ran mls's references and bands on another plant."""
    with pytest.raises(ValueError, match="scenario 'x': references must hold one gap"):
        Scenario("x", 2, 0, {}, references=0.006)
    with pytest.raises(ValueError, match="scenario 'x': initial_gaps must be gaps > 0 m"):
        Scenario("x", 2, 0, {}, initial_gaps=(0.0, 0.006))
    with pytest.raises(TypeError, match="scenario names must be a comma-separated string"):
        select(default_suite("mls"), 5)
    assert len(select(default_suite("mls"), ["all"])) == len(default_suite("mls"))
    with pytest.raises(ValueError, match=r"scenario 'hold' was built for preset 'mls'; for 'hafner' build"):
        run_suite("lqr", select(default_suite("mls", episodes=2), "hold"), preset="hafner")
    assert "released 2.5-5 mm off" in default_suite("khalil")[0].description


@pytest.mark.parametrize(("env_kwargs", "references", "exc", "match"), [
    ({"effects": ["thermall"]}, None, ValueError, "scenario 'bad': unknown effect 'thermall'"),
    ({"randomize": "no"}, None, TypeError, "scenario 'bad': randomize must be a bool.*'no'"),
    ({"randomise": False}, None, TypeError, r"scenario 'bad': unknown MagLev-v0 keyword argument\(s\) \['randomise'\]"),
    ({"randomize": False}, (0.006, 0.05), ValueError, r"scenario 'bad': reset option reference .* must lie in \(0, z_max=0.02\)"),
])
def test_a_suite_refuses_a_bad_scenario_before_any_episode_runs(env_kwargs, references, exc, match):
    """The env checked a scenario's keyword arguments and references when its turn came: the
    scenarios before it had run, and the message named no scenario."""
    calls = []

    def duty(obs):
        calls.append(obs.shape[0])
        return np.full((obs.shape[0], 1), 0.5)

    good = Scenario("good", 1, 0, {"randomize": False, "episode_seconds": 0.1})
    with pytest.raises(exc, match=match):
        run_suite(duty, [good, Scenario("bad", 2, 0, env_kwargs, references)])
    assert calls == []


def test_a_preset_file_spelt_otherwise_is_the_scenarios_preset(monkeypatch):
    """The preset override compared the strings: a suite built for ``data/.../rig.yaml`` was
    refused as 'built for another preset' when run with the same file as ``./data/...`` or by
    its absolute path."""
    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(root)
    hold = select(default_suite("data/uaq-levitador/rig.yaml", episodes=1), "hold")
    for spelt in ("./data/uaq-levitador/rig.yaml", str(root / "data" / "uaq-levitador" / "rig.yaml")):
        assert run_suite("lqr", hold, preset=spelt)["hold"].summary["episodes"] == 1
    with pytest.raises(ValueError, match="was built for preset 'data/uaq-levitador/rig.yaml'; for 'mls' build"):
        run_suite("lqr", hold, preset="mls")


def test_a_policy_named_as_a_baseline_is_refused():
    """compare_with_baselines keyed the results by name: the baseline's row replaced the policy's."""
    from agents.evaluation import compare_with_baselines

    with pytest.raises(ValueError, match=r"policy name\(s\) \['lqr'\] are also baselines"):
        compare_with_baselines({"lqr": "constant"}, scenarios="hold", n_episodes=1, verbose=0)


def test_a_scenario_cut_to_fewer_episodes_says_so():
    """``--episodes 4`` plays ``hold``'s first 4 of its 16 fixed episodes (its first gap): the
    leaderboard still said "hold at 4 gaps"."""
    from agents.evaluation import default_suite, select

    [hold] = select(default_suite("mls"), "hold")
    assert hold.with_episodes(4).description.endswith("(its first 4 of 16 fixed episodes)")
    assert hold.with_episodes(40).description == hold.description  # tiled: every fixed episode plays


def test_a_scenario_at_its_own_episode_count_keeps_its_description_and_lists():
    """Playing exactly its 16 fixed episodes cuts nothing: the description gains no "first N"
    note and the fixed lists are unchanged; 20 tiles them from the start."""
    from agents.evaluation import default_suite, select

    [hold] = select(default_suite("mls"), "hold")
    same = hold.with_episodes(hold.episodes)
    assert same.description == hold.description
    assert same.initial_gaps == hold.initial_gaps and same.references == hold.references
    more = hold.with_episodes(hold.episodes + 4)
    fixed = hold.initial_gaps if hold.initial_gaps is not None else hold.references
    got = more.initial_gaps if hold.initial_gaps is not None else more.references
    assert got == tuple(fixed) + tuple(fixed[:4])


def test_select_keeps_the_suite_order_whatever_order_the_names_come_in():
    """Scenarios come back in suite order (the tables' rows), not in the order named."""
    from agents.evaluation import default_suite, select

    suite = default_suite("mls")
    first, last = suite[0].name, suite[-1].name
    assert [s.name for s in select(suite, f"{last},{first}")] == [first, last]
    assert [s.name for s in select(suite, [last, first])] == [first, last]


def test_episode_lengths_count_each_episodes_own_steps():
    """run_scenario's trajectories: an episode that ends early keeps its own length (the
    steps up to its termination), not the longest one's: one ball unpowered falls, one pulled
    up hits the face, at different steps."""
    sc = Scenario("drop", 2, 0, {"randomize": False, "episode_seconds": 0.1})
    res = run_scenario(lambda obs: np.array([[0.0], [1.0]], np.float32), sc)
    tr = res.trajectories
    assert tr.terminated.all()
    z_max = physics.preset("mls").z_max
    fell = int(np.argmax(tr.gap[0] >= z_max)) + 1  # the step that reached the bottom of the travel
    stuck = int(np.argmax(tr.gap[1] <= 0.0)) + 1  # the step that reached the magnet's face
    assert stuck < fell < tr.gap.shape[1]
    assert tr.lengths.tolist() == [fell, stuck]
    assert res.per_episode["length"].tolist() == [fell, stuck]


def test_two_coil_chatter_counts_both_windings():
    """The harness recorded winding 1's duty only, so a policy that switched winding 2 every
    step and held winding 1 scored no chatter; the two windings' changes add now."""
    [hold] = select(default_suite("mls", episodes=2, env_id="MagLevTwoCoil-v0"), "hold")

    def switching(obs):
        switching.k = getattr(switching, "k", 0) + 1
        return np.column_stack([np.full(obs.shape[0], 0.3), np.full(obs.shape[0], 0.2 * (switching.k % 2))])

    per = run_scenario(switching, hold).per_episode
    assert np.all(per["chatter"] > 0.15)  # |dw2| = 0.2 a step (a lost episode ends sooner)
    held = run_scenario(lambda obs: np.full((obs.shape[0], 2), 0.3), hold).per_episode
    assert np.allclose(held["chatter"], 0.0)


def test_the_package_docstrings_example_runs_as_a_doctest():
    """``agents.evaluation``'s example shows its output (it showed none: ``--doctest-modules`` failed it)."""
    import agents.evaluation

    result = doctest.testmod(agents.evaluation)
    assert result.attempted > 0 and result.failed == 0


def test_every_kind_of_entry_pickles_for_a_worker_process():
    """An entry handed to another process (a ProcessPoolExecutor, a spawn or forkserver worker)
    is pickled: the LQR built-ins, ``module:factory`` and callable entries were closures or
    lambdas ("Can't pickle local object '_lqr.<locals>.build'"). Each copy builds the same policy;
    a model entry's copy leaves its loaded model behind (it loads the file again)."""
    import pickle

    hold = default_suite("mls")[0].with_episodes(2)
    scenario = Scenario(hold.name, hold.episodes, hold.seed, {**hold.env_kwargs, "episode_seconds": 0.2},
                        hold.references, hold.initial_gaps, hold.success_band, hold.abs_band)
    entries = [BUILTINS[name] for name in sorted(BUILTINS)]
    entries += [resolve("agents.lqr:make_lqr"), resolve(ConstantPolicy(physics.preset("mls")), name="open-loop")]
    for entry in entries:
        copy = pickle.loads(pickle.dumps(entry))
        assert (copy.name, copy.kind, copy.source) == (entry.name, entry.kind, entry.source)
        a, b = run_scenario(entry, scenario), run_scenario(copy, scenario)
        np.testing.assert_array_equal(a.per_episode["rms"], b.per_episode["rms"])
    from agents.evaluation import sb3_entry

    model = sb3_entry("no-such-run/best_model.zip")
    model.factory._model = object()  # as after its first build
    assert pickle.loads(pickle.dumps(model)).factory._model is None


def test_a_scenario_without_bands_judges_by_its_plants_travel(monkeypatch):
    """A Scenario of one's own judged every preset by mls's 0.5 mm success band (its fixed
    default): on khalil's 100 mm travel five times stricter than the built-in suites. Left
    None, the bands are success_bands of the plant the scenario runs; given, they are kept."""
    import agents.evaluation.harness as harness
    from agents.evaluation.scenarios import success_bands

    used = []
    metrics = harness.episode_metrics

    def spy(tr, **bands):
        used.append(bands)
        return metrics(tr, **bands)

    monkeypatch.setattr(harness, "episode_metrics", spy)
    for preset in ("khalil", "mls"):
        run_scenario("lqr", Scenario("mine", 2, 0, {"preset": preset, "randomize": False, "episode_seconds": 0.1}))
        assert used[-1] == success_bands(float(physics.preset(preset).z_max))
    run_scenario("lqr", Scenario("mine", 2, 0, {"preset": "khalil", "randomize": False, "episode_seconds": 0.1},
                                 success_band=1e-3))
    assert used[-1] == {"success_band": 1e-3, "abs_band": success_bands(0.1)["abs_band"]}


def test_a_scenario_description_is_text():
    with pytest.raises(TypeError, match=r"scenario 'mine': description must be a str .* got 3"):
        Scenario("mine", 2, 0, description=3)
