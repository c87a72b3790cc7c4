"""LQR baseline: design properties, and it holds the nominal plant on every preset."""

import re

import numpy as np
import pytest
import scipy.signal

from agents.evaluation import Scenario, default_suite, run_scenario, select
from agents.lqr import LQRController, LQRWeights, ObserverNoise, design, reachable_gaps, zoh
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


def test_a_reset_mask_of_another_size_is_refused_naming_it():
    env = MagLevVectorEnv(num_envs=2)
    c = LQRController.from_env(env)
    obs, _ = env.reset(seed=0)
    c(obs)
    with pytest.raises(ValueError, match=r"mask must hold one bool per member \(2 here\), got shape \(3,\)"):
        c.reset(np.array([True, False, True]))
    c.reset(np.array([False, True]))
    assert c._fresh.tolist() == [False, True]
    env.close()


def test_state_observation_mode():
    sc = select(default_suite("mls"), ["hold"])[0].with_episodes(4)
    sc = Scenario("hold-state", 4, 1, {**sc.env_kwargs, "obs_mode": "state", "episode_seconds": 1.0},
                  sc.references, sc.initial_gaps, sc.success_band, sc.abs_band)
    assert run_scenario("lqr", sc).summary["success_rate"] == 1.0


# ---- input checks: refused at construction, naming the argument --------------------------
@pytest.mark.parametrize("kwargs, error, match", [
    ({"scheduled": "false"}, TypeError, "scheduled must be a bool"),
    ({"scheduled": 1}, TypeError, "scheduled must be a bool"),
    ({"delay_steps": -1}, ValueError, r"delay_steps must be an integer in \[0, 50\], got -1"),
    ({"delay_steps": 1.7}, TypeError, "delay_steps must be an integer"),
    ({"delay_steps": "1"}, TypeError, "delay_steps must be an integer"),
    ({"delay_steps": True}, TypeError, "delay_steps must be an integer"),
    ({"delay_steps": 51}, ValueError, r"delay_steps must be an integer in \[0, 50\], got 51"),
    ({"delay_steps": 10**6}, ValueError, r"delay_steps must be an integer in \[0, 50\], got 1000000"),
    ({"weights": LQRWeights(gap=0.0)}, ValueError, r"weights.gap must be a finite real number > 0.0, got 0.0"),
    ({"weights": LQRWeights(duty=float("nan"))}, ValueError, "weights.duty must be a finite"),
    ({"weights": {"gapp": 1e-3}}, ValueError, r"weights has unknown field\(s\) \['gapp'\]"),
    ({"weights": (1e-3,)}, TypeError, "weights must be a LQRWeights, a dict of its fields"),
    ({"noise": {"gap": -1.0}}, ValueError, "noise.gap must be a finite real number > 0.0"),
    ({"w_min": float("nan")}, ValueError, r"w_min must be a finite real number in \[-1.0, 0.0\], got nan"),
    ({"w_min": 0.5}, ValueError, "w_min must be"),
    ({"ref_bandwidth": float("nan")}, ValueError, "ref_bandwidth must be a finite real number > 0.0, got nan"),
    ({"ref_bandwidth": -20}, ValueError, "ref_bandwidth must be a finite real number > 0.0, got -20"),
    ({"ref_bandwidth": "20"}, TypeError, "ref_bandwidth must be a finite real number"),
    ({"scheduled": True, "grid": True}, TypeError, "grid must be an integer >= 2, got True"),
    ({"scheduled": True, "grid": 0}, ValueError, "grid must be an integer >= 2, got 0"),
    ({"grid": 1}, ValueError, "grid must be an integer >= 2, got 1"),
])
def test_bad_arguments_are_refused_at_construction(kwargs, error, match):
    env = MagLevEnv(randomize=False)
    with pytest.raises(error, match=match):
        LQRController.from_env(env, **kwargs)


def test_weights_and_noise_as_dicts_of_their_fields():
    env = MagLevEnv(randomize=False)
    c = LQRController.from_env(env, weights={"gap": 1e-3}, noise={"gap": 3e-5})
    assert c.weights == LQRWeights(gap=1e-3) and c.noise.gap == 3e-5 and c.noise.current == 6.5e-3
    obs, _ = env.reset(seed=0)
    assert np.isfinite(c(obs)).all()
    # the same design as the dataclass gives (and the cache keys on the converted, hashable value)
    d = LQRController.from_env(env, weights=LQRWeights(gap=1e-3), noise={"gap": 3e-5})
    np.testing.assert_array_equal(c.designs[0].K, d.designs[0].K)


@pytest.mark.parametrize("env", [None, "MagLev-v0", 3])
def test_from_env_refuses_what_is_not_an_env(env):
    with pytest.raises(TypeError, match="env must be a MagLev env, single or batched"):
        LQRController.from_env(env)


def test_direct_constructor_checks_params_dt_and_decode_obs():
    env = MagLevEnv(randomize=False)
    with pytest.raises(TypeError, match="params must be a maglev_gym.physics.PlantParams"):
        LQRController("mls", env.dt, env.sensor, env.decode_obs)
    with pytest.raises(ValueError, match="dt must be a finite real number > 0.0, got 0"):
        LQRController(env.params, 0, env.sensor, env.decode_obs)
    with pytest.raises(TypeError, match="decode_obs must be callable"):
        LQRController(env.params, env.dt, env.sensor, None)


@pytest.mark.parametrize("args, kwargs, error, match", [
    ((0.008, 0.0), {}, ValueError, "dt must be a finite real number > 0.0, got 0.0"),
    ((0.008, float("nan")), {}, ValueError, "dt must be a finite"),
    ((0.008, "0.002"), {}, TypeError, "dt must be a finite"),
    ((0.0, 0.002), {}, ValueError, r"gap must be a finite real number in \(0.0, 0.02\]"),
    ((0.03, 0.002), {}, ValueError, "gap must be"),
    ((0.008, 0.002), {"delay_steps": -1}, ValueError, r"delay_steps must be an integer in \[0, 50\], got -1"),
    ((0.008, 0.002), {"delay_steps": 200}, ValueError, r"delay_steps must be an integer in \[0, 50\], got 200"),
    ((0.008, 0.002), {"weights": LQRWeights(integral=0.0)}, ValueError, "weights.integral must be"),
])
def test_design_checks_its_arguments(args, kwargs, error, match):
    with pytest.raises(error, match=match):
        design(physics.preset("mls"), *args, **kwargs)
    with pytest.raises(TypeError, match="params must be"):
        design(None, 0.008, 0.002)


def test_reachable_gaps_checks_num():
    with pytest.raises(ValueError, match="num must be an integer >= 2, got 1"):
        reachable_gaps(physics.preset("mls"), 1)


@pytest.mark.parametrize("preset", ["textbook", "data/uaq-levitador/rig.yaml"])
def test_a_set_point_beyond_the_drives_reach_gets_full_duty_not_an_error(preset):
    """Where the equilibrium needs duty > 1 (a ball released low, the prefilter starting at it)
    the operating point stops at the last reachable gap: the command saturates at 1."""
    env = MagLevEnv(preset=preset, randomize=False)
    z_max = float(env.params.z_max)
    obs, _ = env.reset(seed=0, options={"reference": 0.5 * z_max, "start_gap": 0.99 * z_max})
    for scheduled in (False, True):
        controller = LQRController.from_env(env, scheduled=scheduled)
        assert controller(obs)[0] == 1.0
        top = controller.top_gap
        assert top < 0.99 * z_max
        assert physics.equilibrium(env.params, gap=top).duty == pytest.approx(1.0, abs=1e-9)
        with pytest.raises(ValueError, match="unreachable equilibrium"):
            physics.equilibrium(env.params, gap=top * (1 + 1e-9))


def test_the_nominal_design_holds_near_its_gap_and_the_scheduled_one_low_on_khalil():
    """As the module's docstring says: designed at 50 mm, the nominal loses the ball at 12 mm."""
    env = MagLevEnv(preset="khalil", randomize=False)
    for scheduled, falls in ((False, True), (True, False)):
        controller = LQRController.from_env(env, scheduled=scheduled)
        obs, _ = env.reset(seed=0, options={"reference": 0.012, "start_gap": 0.012})
        for _ in range(1000):
            obs, _, terminated, _, info = env.step(controller(obs))
            if terminated:
                break
        assert terminated == falls and (falls or abs(info["gap"] - 0.012) < 5e-4)


def test_a_textbook_set_point_at_the_face_gets_a_duty_not_an_error():
    """A reading at the face inverts to a gap inside the textbook law's force clamp, where no
    equilibrium is isolated: the operating point stops above it (the C export did, the Python
    controller raised)."""
    env = MagLevEnv(preset="textbook", randomize=False)
    obs, _ = env.reset(seed=0, options={"reference": 0.01, "state": [0.0, 0.0, 0.0]})
    controller = LQRController.from_env(env)
    assert controller.low_gap == 2 * physics.TEXTBOOK_MIN_GAP
    assert 0.0 <= controller(obs)[0] <= 1.0


def test_the_design_takes_the_resolved_drive_delay():
    """An ideal drive has no delay whatever delay_steps says: the design read the raw config
    and planned for a period the env never waits."""
    assert LQRController.from_env(MagLevEnv(drive={"ideal": True, "delay_steps": 1})).delay == 0
    assert LQRController.from_env(MagLevEnv(drive={"delay_steps": 1})).delay == 1


def test_the_observer_tracks_the_velocity_through_reference_steps():
    """The observer predicts about the equilibrium, not about the prefiltered set-point's
    moving point: that prediction lost dt rdf of gap a step, and its velocity estimate was off
    by 23 mm/s through a step of the reference on an ideal sensor (now 2.8)."""
    from agents.lqr import make_lqr

    env = MagLevEnv(randomize=False, sensor={"ideal": True}, reference={"profile": "steps", "step_seconds": 0.5},
                    episode_seconds=2.0)
    controller = make_lqr(env)
    obs, _ = env.reset(seed=0)
    errors, references = [], set()
    for t in range(1000):
        obs, _, terminated, truncated, info = env.step(controller(obs))
        references.add(round(info["reference"], 5))
        if t > 5:
            errors.append(abs(controller._xhat[0, 1] - info["velocity"]))
        assert not terminated
    assert len(references) >= 3 and max(errors) < 5e-3


def test_the_integrator_is_frozen_while_the_command_is_clipped_at_zero():
    """Anti-windup: a start at 4 mm, far nearer the magnet than the 12 mm reference, clips the
    command at duty 0 and the error would push it further down; the controller's error
    integral (features() column 4) stays where the start put it meanwhile, rather than winding
    up."""
    env = MagLevEnv(randomize=False, reference=0.012)
    c = LQRController.from_env(env, ref_bandwidth=None)
    obs, _ = env.reset(seed=0, options={"state": [0.004, 0.0, 0.0]})
    start = None
    for _ in range(8):
        a = c(obs)
        assert float(a[0]) == 0.0
        start = c._xi.copy() if start is None else start
        assert c._xi.tolist() == start.tolist()
        obs = env.step(a)[0]
    c(obs)
    assert c._xi.tolist() == start.tolist()


def test_a_design_whose_observer_diverges_is_refused_naming_the_period():
    """On mls at a 0.5 s period the Riccati solver returned, the regulator's poles were inside
    the unit circle (0.39) and the design shipped, but the observer's error grew 9340-fold a
    period: a controller that loses the ball at once. It is refused, naming dt. At 0.4 s every
    scipy's solver returns such an observer (|z| 49 with scipy 1.17, 5.5 with 1.18); at 0.5 s
    scipy 1.18's refuses the problem itself (the message then names the solver), 1.17's
    returned the 9340-fold one."""
    p = physics.preset("mls")
    with pytest.raises(ValueError, match=r"dt = 0\.4 s at the gap 0\.008 m: the observer's largest pole has \|z\| = \d.*allowed: a shorter period"):
        design(p, 0.008, 0.4)
    with pytest.raises(ValueError, match=r"dt = 0\.5 s.*allowed: a shorter period"):
        design(p, 0.008, 0.5)
    with pytest.raises(ValueError, match=r"dt = 0\.4 s.*observer"):
        LQRController.from_env(MagLevEnv(randomize=False, control_period=0.4))


def test_a_regulator_refused_for_its_delay_names_the_delay_not_only_the_period():
    """At 10 ms mls has a design without delay (|z| 0.64); 50 periods of delay (0.5 s of dead
    time) gave none, and the refusal said 'allowed: a shorter period' alone."""
    p = physics.preset("mls")
    assert np.max(np.abs(design(p, 0.008, 0.01).closed_loop_poles)) < 1.0
    with pytest.raises(ValueError, match=r"dt = 0\.01 s with delay_steps = 50 at the gap 0\.008 m: the regulator's .*"
                                         r"over the 50 periods of delay; allowed: a shorter period or fewer delay_steps"):
        design(p, 0.008, 0.01, delay_steps=50)


def _dlqr_gain(p, gap, dt, weights, delay):
    """python-control's gain on the design's model, built here from the public API: the
    linearisation in duty, ZOH at ``dt`` (``control.sample_system``), the integral of the gap
    error and ``delay`` periods of commands in flight, Bryson weights."""
    import control

    eq = physics.equilibrium(p, gap=gap)
    ss = physics.linearize(p, eq, input="duty")
    sysd = control.sample_system(control.ss(ss.A, ss.B, ss.C, ss.D), dt, method="zoh")
    Ad, Bd = sysd.A, sysd.B
    nx, m = Bd.shape
    n = nx + 1 + delay * m
    F, G = np.zeros((n, n)), np.zeros((n, m))
    F[:nx, :nx] = Ad
    F[nx, 0], F[nx, nx] = dt, 1.0  # xi_{k+1} = xi_k + dt (z_k - r)
    if delay:
        F[:nx, nx + 1 : nx + 1 + m] = Bd  # the oldest command in flight acts over this period
        F[nx + 1 : n - m, nx + 1 + m :] = np.eye((delay - 1) * m)
        G[n - m :] = np.eye(m)
    else:
        G[:nx] = Bd
    currents = np.atleast_1d(eq.current)
    q = ([weights.gap**-2, weights.velocity**-2] + [(weights.current_fraction * abs(i)) ** -2 for i in currents]
         + [weights.integral**-2] + [0.0] * (delay * m))
    K, _, _ = control.dlqr(F, G, np.diag(q), np.eye(m) / weights.duty**2)
    return K


@pytest.mark.parametrize("plant, dt, delay", [
    ("mls", 0.001, 1),          # a period of one's own, a one-period delay
    ("hafner", 0.002, 0),       # Hafner's bipolar rig
    ("two-coil", 0.002, 1),     # two windings, two inputs in flight
    ("data/uaq-levitador/rig.yaml", 0.01, 2),  # a preset file (a drive with a knee and an offset)
])
def test_the_gain_is_control_dlqrs_on_the_same_discretised_model(plant, dt, delay):
    """docs/analysis.md: a user's own weights, period and delay give python-control's gain."""
    p = physics.two_coil_preset("mls") if plant == "two-coil" else physics.preset(plant)
    weights = LQRWeights(gap=0.8e-3, velocity=0.08, current_fraction=0.3, integral=2e-5, duty=0.25)
    gap = float(p.z_nominal)
    K = design(p, gap, dt, weights=weights, delay_steps=delay).K
    np.testing.assert_allclose(K, _dlqr_gain(p, gap, dt, weights, delay), rtol=1e-10)


def test_a_few_noise_fields_keep_the_envs_measurement_noise():
    """from_env's observer noise comes from the env's sensors; a dict setting only the process
    noise replaced the rig's measured 19 mA current and 13 um gap noise with the package's
    6.5 mA and 27 um."""
    env = MagLevEnv(preset="data/uaq-levitador/rig.yaml", randomize=False)
    own = LQRController.from_env(env).noise
    tweaked = LQRController.from_env(env, noise={"accel": 3.0}).noise
    assert own.current == pytest.approx(0.019, rel=0.01)
    assert tweaked == ObserverNoise(gap=own.gap, current=own.current, accel=3.0,
                                    current_process=own.current_process, bias_rate=own.bias_rate)
    with pytest.raises(ValueError, match=r"noise has unknown field\(s\) \['acel'\]"):
        LQRController.from_env(env, noise={"acel": 3.0})
    with pytest.raises(ValueError, match="noise.accel must be a finite real number > 0.0, got 0"):
        LQRController.from_env(env, noise={"accel": 0})
    # an ObserverNoise or None is taken as it is (None: the package's defaults)
    assert LQRController.from_env(env, noise=None).noise == ObserverNoise()


@pytest.mark.parametrize("shape", [(1, 3, 8), (0, 8), (3,), ()])
def test_an_observation_of_the_wrong_shape_is_refused_naming_its_shape(shape):
    """A 3-D batch failed as 'cannot reshape array of size 3 into shape (1,)', an empty one as
    an equilibrium's 'gap holds no values', a short single one named the shape (1, 3)."""
    env = MagLevEnv(randomize=False)
    controller = LQRController.from_env(env)
    with pytest.raises(ValueError, match=r"observation must .*got shape " + re.escape(str(shape))):
        controller(np.zeros(shape, dtype=np.float32))


def test_the_documented_reset_masks_for_both_autoreset_modes():
    """reset(mask) must name the members whose next observation is a new episode's first: the
    ending step's mask under SAME_STEP, the step before's under NEXT_STEP (the same mask a
    step early started the observer from the old episode's last reading: every ball fell)."""
    def falls(mode, late):
        env = MagLevVectorEnv(num_envs=4, randomize=True, autoreset_mode=mode, episode_seconds=0.1)
        controller = LQRController.from_env(env)
        obs, _ = env.reset(seed=4)
        before = np.zeros(4, dtype=bool)
        terminations = 0
        for _ in range(250):  # two restarts each
            obs, _, terminated, truncated, _ = env.step(controller(obs))
            terminations += int(terminated.sum())
            ended = terminated | truncated
            controller.reset(before if late else ended)
            before = ended
        env.close()
        return terminations

    assert falls("SameStep", late=False) == 0
    assert falls("NextStep", late=True) == 0
    assert falls("NextStep", late=False) > 0


# ---- Stable-Baselines3's predict(): evaluate_policy runs the baseline ----------------------
def test_evaluate_policy_runs_the_lqr_on_the_native_batched_env_as_the_own_loop_does():
    """SB3's evaluate_policy needs predict(); on the repo's SB3 adapter of the batched env it
    gets the returns of the project's own loop (same env, same seed), every episode held to
    its end (three restarts each: episode_start restarts the observer, or the ball falls)."""
    from stable_baselines3.common.evaluation import evaluate_policy

    from agents.lqr import make_lqr
    from agents.vec_env import make_vec_env_for_sb3

    kw, n, seed, episodes = {"episode_seconds": 0.1}, 4, 7, 3
    vec_env = make_vec_env_for_sb3("MagLev-v0", n_envs=n, seed=seed, env_kwargs=kw)
    returns, lengths = evaluate_policy(make_lqr(MagLevVectorEnv(num_envs=n, **kw)), vec_env,
                                       n_eval_episodes=episodes * n, return_episode_rewards=True)
    assert lengths == [50] * (episodes * n)  # 0.1 s of 2 ms periods: none ended early
    env = MagLevVectorEnv(num_envs=n, **kw)
    controller = LQRController.from_env(env)
    obs, _ = env.reset(seed=seed)
    total, own = np.zeros(n), []
    for _ in range(episodes * 50):
        obs, reward, terminated, truncated, _ = env.step(controller(obs))
        total += reward
        ended = terminated | truncated
        own += list(total[ended])
        total[ended] = 0.0
        controller.reset(ended)
    np.testing.assert_allclose(returns, own, rtol=1e-5)  # (VecMonitor rounds to 6 digits)


def test_evaluate_policy_runs_the_lqr_on_a_dummy_vec_env_of_single_envs():
    """SB3's DummyVecEnv of single envs (member k seeded seed + k): the returns of a loop over
    the same single envs, every episode held to its end."""
    import gymnasium as gym
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from agents.lqr import make_lqr

    kw, n, seed = {"episode_seconds": 0.1}, 2, 3
    vec_env = VecMonitor(DummyVecEnv([lambda: gym.make("MagLev-v0", **kw) for _ in range(n)]))
    vec_env.seed(seed)
    returns, lengths = evaluate_policy(make_lqr(gym.make("MagLev-v0", **kw)), vec_env, n_eval_episodes=2 * n,
                                       return_episode_rewards=True)
    assert lengths == [50] * (2 * n)
    own = np.zeros((2, n))  # (episode, member): the order evaluate_policy collects them in
    for k in range(n):
        env = gym.make("MagLev-v0", **kw)
        controller = make_lqr(env)
        obs, _ = env.reset(seed=seed + k)
        for episode in range(2):
            done = False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(controller(obs))
                own[episode, k] += reward
                done = terminated or truncated
            obs, _ = env.reset()
            controller.reset()
    np.testing.assert_allclose(returns, own.ravel(), rtol=1e-5)


def test_predict_follows_sb3s_contract():
    env = MagLevVectorEnv(num_envs=3, randomize=True)
    controller = LQRController.from_env(env)
    obs, _ = env.reset(seed=1)
    actions, state = controller.predict(obs, episode_start=np.ones(3, dtype=bool))
    assert state is None and actions.shape == (3, 1) and actions.dtype == np.float32
    assert ((actions >= 0.0) & (actions <= 1.0)).all()
    for _ in range(20):
        obs, *_ = env.step(actions)
        actions, _ = controller.predict(obs, episode_start=np.zeros(3, dtype=bool))
    # a started member's observer restarts from its observation: a fresh controller's duty;
    # the others keep theirs
    starts = np.array([False, True, False])
    fresh, _ = LQRController.from_env(env).predict(obs)
    kept, _ = controller.predict(obs, episode_start=starts)
    np.testing.assert_array_equal(kept[1], fresh[1])
    assert not np.array_equal(kept[[0, 2]], fresh[[0, 2]])
    # one observation: one action, shaped like the action space
    single = MagLevEnv(randomize=False)
    one = LQRController.from_env(single)
    o, _ = single.reset(seed=0)
    a, _ = one.predict(o, episode_start=np.array([True]), deterministic=False)
    assert a.shape == single.action_space.shape and a.dtype == np.float32
    with pytest.raises(ValueError, match=r"episode_start must hold one bool per observation \(3 here\)"):
        controller.predict(obs, episode_start=np.ones(2, dtype=bool))
    with pytest.raises(ValueError, match="episode_start must hold one bool"):
        controller.predict(obs, episode_start=np.ones(3))  # floats: not flags
    with pytest.raises(ValueError, match=r"a tuple \(obs, info\)"):
        controller.predict(env.reset(seed=1))
    with pytest.raises(TypeError, match="deterministic must be a bool"):
        controller.predict(obs, deterministic="yes")


def test_a_deep_copy_shares_the_env_and_continues_on_its_own_observer_state():
    """The residual wrapper's ghost (``copy.deepcopy``) must not copy the env with it (decode_obs
    is the env's bound method), and stepping the copy must leave the original's state alone."""
    import copy

    env = MagLevVectorEnv(3)
    obs, _ = env.reset(seed=1)
    ctl = LQRController.from_env(env)
    ctl(obs)
    ghost = copy.deepcopy(ctl)
    assert ghost.decode_obs.__self__ is env and ghost.sensor is ctl.sensor
    state = ctl._xhat.copy()
    assert ghost._xhat is not ctl._xhat
    duty = ghost(obs)
    np.testing.assert_array_equal(ctl._xhat, state)  # the original's observer did not move
    np.testing.assert_array_equal(duty, ctl(obs))  # the copy continued as the original does


# (gymnasium's RescaleAction builds its float64 bounds into the env's float32 box)
@pytest.mark.filterwarnings("ignore:.*precision lowered by casting to float32:UserWarning")
def test_make_lqr_takes_the_sb3_vec_env_it_is_evaluated_on_and_refuses_a_normalising_one():
    """``evaluate_policy(make_lqr(vec_env), vec_env)``: the design of the VecEnv's first env (the
    same gains as from the env itself), for the repo's adapter of the batched env and for a
    DummyVecEnv of single envs; a VecNormalize of the observation or a frame stack in the chain
    is refused (the controller would decode normalised readings: the ball falls, no error)."""
    import gymnasium as gym
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import (
        DummyVecEnv,
        VecFrameStack,
        VecMonitor,
        VecNormalize,
    )

    from agents.lqr import make_lqr
    from agents.vec_env import make_vec_env_for_sb3

    kw = {"episode_seconds": 0.1}
    reference = LQRController.from_env(MagLevEnv(**kw))
    adapter = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=1, env_kwargs=kw)
    dummy = VecMonitor(DummyVecEnv([lambda: gym.make("MagLev-v0", **kw)] * 2))
    for vec_env in (adapter, dummy):
        controller = make_lqr(vec_env)
        np.testing.assert_array_equal(controller.design_at(controller.grid[0]).K, reference.design_at(reference.grid[0]).K)
        _, lengths = evaluate_policy(controller, vec_env, n_eval_episodes=2 * vec_env.num_envs, return_episode_rewards=True)
        assert lengths == [50] * (2 * vec_env.num_envs)  # every episode held to its end
    with pytest.raises(ValueError, match="VecNormalize, which changes the env's observation"):
        make_lqr(VecNormalize(dummy))
    with pytest.raises(ValueError, match="VecFrameStack"):
        make_lqr(VecFrameStack(dummy, 2))
    assert make_lqr(VecNormalize(dummy, norm_obs=False)).params == reference.params  # rewards alone: fine
    rescaled = DummyVecEnv([lambda: gym.wrappers.RescaleAction(gym.make("MagLev-v0", **kw), -1.0, 1.0)])
    with pytest.raises(ValueError, match="RescaleAction, which changes the env's action"):
        make_lqr(rescaled)  # a member's own wrapper, inside the VecEnv


def test_make_lqr_checks_the_wrappers_of_a_subproc_vec_env_member():
    """A SubprocVecEnv's members live in other processes: their wrappers are checked through
    the VecEnv API (a normalised observation or a rescaled action refused, a plain member's
    design the env's own)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from agents.lqr import make_lqr

    kw = {"episode_seconds": 0.1}
    members = {
        "plain": lambda: gym.make("MagLev-v0", **kw),
        "observation": lambda: gym.wrappers.NormalizeObservation(gym.make("MagLev-v0", **kw)),
        "action": lambda: gym.wrappers.RescaleAction(gym.make("MagLev-v0", **kw), -1.0, 1.0),
    }
    for changed, member in members.items():
        vec_env = SubprocVecEnv([member], start_method="fork")
        try:
            if changed == "plain":
                assert make_lqr(vec_env).params == MagLevEnv(**kw).params
            else:
                with pytest.raises(ValueError, match=f"a wrapper, which changes the env's {changed}"):
                    make_lqr(vec_env)
        finally:
            vec_env.close()


def test_a_plant_heavier_than_the_nominal_starts_at_its_own_holding_duty(tmp_path):
    """An episode starts at rest, the coil carrying the plant's own holding current: with a
    ball 60 % heavier than the nominal's (26 % more current at 10 mm) the nominal ``lqr`` read
    the excess as a state error, commanded duty 0 at the first step (the ball sank) and held
    with 0.20 mm RMS; on the realistic suite's ``rig`` such plants dropped the ball. The start
    at rest attributes the excess to the plant: the first command is the heavy plant's holding
    duty and the gap stays within a few hundredths of a millimetre."""
    import dataclasses

    from maglev_gym.physics.preset_file import write_preset_file

    nominal = physics.preset("mls")
    heavy = dataclasses.replace(nominal, m=1.6 * float(nominal.m))
    env = MagLevEnv(preset=str(write_preset_file(tmp_path / "heavy.yaml", heavy)), randomize=False, reference=0.010)
    c = LQRController(nominal, env.dt, env.sensor, env.decode_obs, delay_steps=env.drive.delay_steps)
    obs, _ = env.reset(seed=0, options={"start_gap": 0.010})
    w_hold = float(physics.holding_point(heavy, 0.010)[1])
    first = float(c(obs)[0])
    assert abs(first - w_hold) < 0.02, (first, w_hold)  # (it was 0.0; the nominal's own is 0.40)
    errors = []
    for _ in range(1500):
        obs, _, terminated, _, info = env.step(c(obs))
        assert not terminated
        errors.append(info["gap"] - 0.010)
    assert np.sqrt(np.mean(np.square(errors))) < 0.05e-3  # (0.20 mm before)


def test_a_start_far_from_rest_is_caught_as_before():
    """A ``state`` start need not be at rest: a coil at 0 A at the reference, or at twice the
    holding current, is an excess beyond REST_CURRENT_BAND; read whole as the plant's it
    dropped the ball, clipped the controller catches it as it did without the start at rest."""
    for z0, i0 in ((0.012, 0.0), (0.010, 2.0)):
        env = MagLevEnv(randomize=False, reference=z0)
        c = LQRController.from_env(env)
        obs, _ = env.reset(seed=0, options={"state": [z0, 0.0, i0]})
        for _ in range(750):
            obs, _, terminated, _, info = env.step(c(obs))
            assert not terminated, (z0, i0)
        assert abs(info["gap"] - z0) < 0.2e-3
