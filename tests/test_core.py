"""The compiled core: the model against the seed equations, contact, step size, input checks,
and the serial and threaded member loops."""

from __future__ import annotations

import numpy as np
import pytest

from maglev_gym import physics
from maglev_gym.envs import MagLevEnv, MagLevVectorEnv
from maglev_gym.envs.step import step_members, step_members_parallel

PRESETS = physics.preset_names()


def _seed_equations(p: physics.PlantParams, x: np.ndarray, u: float) -> np.ndarray:
    """dx/dt written out from the seeds (000 eqs. 20-22; 001 for textbook), no stop active."""
    z, v, i = x
    law = p.magnetics
    if isinstance(law, physics.TextbookMagnetics):
        force = -law.K * i**2 / max(z, physics.TEXTBOOK_MIN_GAP)
        return np.array([v, p.g + (force - p.b * v) / p.m, (u - p.R * i) / law.L])
    L, dL = law.L(z), law.dL(z)
    return np.array([v, p.g + (0.5 * dL * i**2 - p.b * v) / p.m, (u - p.R * i - dL * v * i) / L])


@pytest.mark.parametrize("name", PRESETS)
def test_compiled_model_equals_the_seed_equations_at_random_states(name: str) -> None:
    p = physics.preset(name)
    rng = np.random.default_rng(7)
    i_max = float(p.E / p.R)
    for _ in range(50):
        x = np.array([rng.uniform(0.01, 0.99) * p.z_max, rng.uniform(-0.5, 0.5), rng.uniform(0.0, 1.5) * i_max])
        u = rng.uniform(0.0, 1.0) * p.E
        np.testing.assert_allclose(physics.derivatives(p, x, u), _seed_equations(p, x, u), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", PRESETS)
def test_held_at_the_face_the_current_settles_at_supply_over_resistance(name: str) -> None:
    p = physics.preset(name)
    x = np.array([0.0, 0.0, 0.5 * p.E / p.R])  # enough current to hold the ball at the face
    tau = float(p.magnetics.coefficients(0.0)[0]) / p.R  # the winding's L / R at the face
    for _ in range(int(12 * tau / 0.002) + 1):
        x = physics.rk4_step(p, x, p.E, 0.002)
        assert x[0] == 0.0 and x[1] == 0.0  # held: no motion, so no back-EMF
    assert x[2] == pytest.approx(p.E / p.R, rel=1e-3)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("period", [0.001, 0.005, 0.02, 0.05])
def test_no_blow_up_at_any_control_period(name: str, period: float) -> None:
    venv = MagLevVectorEnv(8, preset=name, control_period=period)
    p = venv.params
    assert period / venv.substeps * float(np.max(physics.fastest_rate(p))) <= physics.MAX_RATE_STEP + 1e-12
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    i_bound = 3.0 * 1.15 * float(p.E) / (0.85 * float(p.R))
    for _ in range(60):
        obs, r, term, trunc, info = venv.step(rng.uniform(0.0, 1.0, (8, 1)))
        assert np.isfinite(obs).all() and np.isfinite(r).all()
        assert np.all(np.abs(info["current"]) < i_bound)


def test_a_full_duty_transient_far_faster_than_the_hold_gets_the_sub_steps_it_needs(tmp_path) -> None:
    """A preset file the sub-steps at rest did not cover (a NaN hunter's): a drive whose full-duty
    current u(1) / R is 3e5 times the holding current gave NaN at the first step; the
    transient's mode (at rest, carrying u(1) / R, anywhere in the travel) now sets the sub-steps
    too, so it runs finite, and one whose transient needs more than the most is refused."""
    from maglev_gym.physics import dynamics
    from maglev_gym.physics.preset_file import write_preset_file

    fast = physics.PlantParams(name="fast-drive", m=1.4154e-4, R=0.09954, E=2954.6, z_max=3.467e-3, z_nominal=1.759e-3,
                               magnetics=physics.ExponentialInductance(L_inf=0.03679, L0=0.03449, a=9.816e-3))
    assert dynamics.transient_rate(fast) * 0.002 > 100 * physics.MAX_RATE_STEP > dynamics.fastest_rate(fast) * 0.002
    with pytest.warns(UserWarning, match=r"\d+ RK4 sub-steps per 0.002 s step for the plant's fastest mode in a full-duty transient"):
        env = MagLevEnv(preset=str(write_preset_file(tmp_path / "fast.yaml", fast)), randomize=False)
    assert env.substeps * dynamics.MAX_TRANSIENT_RATE_STEP >= dynamics.transient_rate(fast) * 0.002
    env.reset(seed=0)
    for k in range(50):  # bang-bang
        obs, r, term, trunc, info = env.step(np.array([k % 2], np.float32))
        assert np.isfinite(obs).all() and np.isfinite(r) and abs(info["current"]) <= 1.001 * 2954.6 / 0.09954
        if term or trunc:
            env.reset()
    tiny_a = fast.replace(magnetics=physics.HyperbolicInductance(L1=1.27e-3, L0=1.098e-3, a=1.818e-5), R=1.022, E=2302.5)
    with pytest.raises(ValueError, match=r"full-duty transient .* needs more than 100000 RK4 sub-steps .*\|lambda h\| <= 2"):
        MagLevEnv(preset=str(write_preset_file(tmp_path / "tiny_a.yaml", tiny_a)), randomize=False)


def test_substeps_follow_the_fastest_mode_and_a_too_small_number_is_refused() -> None:
    env = MagLevEnv(control_period=0.02)
    assert env.substeps >= 2
    with pytest.raises(ValueError, match=r"substeps=1 .*\|lambda h\| = .* > 0.2.*allowed: substeps >= \d+"):
        MagLevEnv(control_period=0.02, substeps=1)
    assert MagLevEnv(substeps=3).substeps == 3  # more than needed is fine
    with pytest.raises(ValueError, match="substeps"):
        physics.rk4_step(physics.preset("mls"), [0.008, 0.0, 0.8], 4.0, 0.02, substeps=1)


def test_a_plant_that_needs_a_thousand_substeps_is_made_with_a_warning() -> None:
    """An eddy time constant in seconds given for milliseconds (1e-6) needs 31 251 sub-steps at
    2 ms, each step 240x slower than the default's: the env is made (a stiff plant is physical)
    and says so, naming the mode; the shipped presets need one and say nothing."""
    import warnings

    with pytest.warns(UserWarning, match=r"31251 RK4 sub-steps per 0.002 s step for the plant's fastest mode at rest"):
        env = MagLevEnv(effects={"eddy": {"eddy_time": 1e-6}})  # the shortest eddy time the ranges draw
    assert env.substeps == 31251 > physics.MANY_SUBSTEPS
    # the threshold is a thousand: 3126 sub-steps (1e-5 s) warn, 783 (4e-5 s) do not
    with pytest.warns(UserWarning, match=r"3126 RK4 sub-steps per 0.002 s step"):
        MagLevEnv(effects={"eddy": {"eddy_time": 1e-5}})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert MagLevEnv(effects={"eddy": {"eddy_time": 4e-5}}).substeps == 783 < physics.MANY_SUBSTEPS
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for preset in physics.preset_names():
            MagLevEnv(preset=preset, effects="all" if preset == "mls" else None)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"randomize": "false"}, TypeError, "randomize must be a bool.*'false'"),
        ({"randomize": "no"}, TypeError, "randomize must be a bool.*'no'"),
        ({"randomize": 1}, TypeError, "randomize must be a bool"),
        ({"sensor": {"ideal": "no"}}, TypeError, "sensor.ideal must be a bool.*'no'"),
        ({"drive": {"ideal": "yes"}}, TypeError, "drive.ideal must be a bool"),
        ({"sensor": {"adc_bits": True}}, TypeError, "sensor.adc_bits must be an integer"),
        ({"drive": {"pwm_bits": 10.0}}, TypeError, "drive.pwm_bits must be an integer"),
        ({"drive": {"delay_steps": True}}, TypeError, "drive.delay_steps must be an integer"),
        ({"substeps": True}, TypeError, "substeps must be an integer"),
        ({"max_episode_steps": 0}, ValueError, r"max_episode_steps must be an integer in \[1, 1000000000000\]"),
        ({"control_period": 2e-3 + 0j}, TypeError, "control_period must be a finite real number"),
        ({"control_period": -0.002}, ValueError, r"control_period must be a finite real number in \[1e-06, 1.0\]"),
        ({"episode_seconds": True}, TypeError, "episode_seconds"),
        ({"sensor": {"noise_v": "0.1"}}, TypeError, "sensor.noise_v"),
        ({"reference": True}, TypeError, "reference must be"),
        ({"reference": {"value": 0.5}}, ValueError, r"reference.value must be .* in \(0.0, 0.02\)"),
        ({"randomization": {"mass": "0.1"}}, TypeError, "randomization.mass must be a finite real number"),
        ({"randomization": {"mass": 1.0}}, ValueError, r"randomization.mass must be a finite real number in \[0.0, 1.0\), got 1.0"),
        ({"reward": {"fine_weight": 1j}}, TypeError, "reward.fine_weight"),
    ],
)
def test_bad_keyword_values_name_the_field_the_value_and_what_is_allowed(kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        MagLevEnv(**kwargs)
    with pytest.raises(error, match=match):
        MagLevVectorEnv(2, **kwargs)


@pytest.mark.parametrize(
    ("preset", "ranges"),
    [("hafner", {"mass": 0.5, "resistance": 0.5, "inductance": 0.5, "supply": 0.5}),
     ("mls", {"mass": 0.7, "resistance": 0.7, "inductance": 0.7, "supply": 0.7})],
)
def test_randomisation_that_makes_an_equilibrium_unreachable_is_refused(preset, ranges) -> None:
    with pytest.raises(ValueError, match=r"needs duty .* > 1 to hold the reference gap .*unreachable"):
        MagLevEnv(preset=preset, randomization=ranges)


@pytest.mark.parametrize("batched", [False, True])
@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"reference": 0.5}, r"reference 0.5 m must lie in \(0, z_max=0.02\)"),
        ({"reference": -0.001}, r"reference -0.001 m must lie in \(0, z_max=0.02\)"),
        ({"reference": "0.01"}, "reset option reference must be a real number"),
        ({"state": [0.5, 0.0, 0.8]}, r"gap 0.5 m must lie in \[0, 0.02\] m"),
        ({"state": [0.01, 0.0, 80.0]}, r"current 80.0 A must lie in \[-3.7\d*, 3.7\d*\] A"),
        ({"state": [0.01, 1e3, 0.8]}, r"velocity 1000.0 m/s must lie in \[-3.13\d*, 3.13\d*\] m/s"),
        ({"gap": 0.01}, r"unknown reset option"),
    ],
)
def test_bad_reset_options_are_refused(batched: bool, options: dict, match: str) -> None:
    env = MagLevVectorEnv(1) if batched else MagLevEnv()
    with pytest.raises((ValueError, TypeError), match=match):
        env.reset(seed=0, options=options)


def test_the_physics_api_checks_its_inputs() -> None:
    mls, textbook = physics.preset("mls"), physics.preset("textbook")
    with pytest.raises(ValueError, match=r"voltage u = \[1000000.0\] V is outside the drive's range \[u\(w_min\), u\(1\)\] = \[0, 12.19\] V"):
        physics.rk4_step(mls, [0.008, 0.0, 0.8], 1e6, dt=0.002)
    with pytest.raises(ValueError, match=r"gap z = \[-1.0\] m is outside the travel"):
        physics.jacobian(mls, [-1.0, 0.0, 1.0], 3.0)
    with pytest.raises(ValueError, match="force clamp"):
        physics.equilibrium(textbook, duty=0.01)
    with pytest.raises(TypeError, match="voltage u must be a real number"):
        physics.derivatives(mls, [0.008, 0.0, 0.8], "4")
    with pytest.raises(TypeError, match=r"params must be a PlantParams \(e.g. physics.preset\('mls'\)\), got 'mls'"):
        physics.jacobian("mls", [0.008, 0.0, 0.8], 4.0)
    with pytest.raises(ValueError, match=r"state T = \[-300.0\] C; allowed: -100 to 300 C"):
        physics.derivatives(mls, [0.008, 0.0, 0.8, -300.0], 4.0, effects=["thermal"])
    with pytest.raises(ValueError, match=r"temperature = \[1000000.0\] C; allowed: -100 to 300 C"):
        physics.equilibrium(mls, gap=0.008, effects="all", temperature=1e6)
    # a true equilibrium where one exists
    eq = physics.equilibrium(textbook, duty=0.5)
    np.testing.assert_allclose(physics.derivatives(textbook, eq.x, eq.voltage), 0.0, atol=1e-9)


def test_threaded_member_loop_equals_the_serial_one() -> None:
    venv = MagLevVectorEnv(64, reference={"profile": "steps", "step_seconds": 0.01},
                           drive={"delay_steps": 1})
    venv.reset(seed=3)
    members, refs = venv._members, venv._refs
    twin, twin_refs = members.copy(), refs.copy()
    venv._pool.reserve(venv.np_random, 64 * 30)  # episodes for every autoreset of the run
    pool, pool_refs = venv._pool.episodes, venv._pool.references
    cursors = {id(members): np.zeros(1, np.int64), id(twin): np.zeros(1, np.int64)}
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(30):
        a = rng.uniform(0.0, 1.0, 64)
        outs = []
        for m, r in ((members, refs), (twin, twin_refs)):
            obs, final_obs = np.empty((64, 8), np.float32), np.empty((64, 8), np.float32)
            out, flags = np.empty(venv._out_shape), np.empty((2, 64), np.bool_)
            fn = step_members if m is members else step_members_parallel
            n_done = fn(m, r, a, venv._task, venv._disturbances, obs, out, flags, pool, pool_refs, cursors[id(m)], final_obs,
                        venv._extended)
            outs.append((n_done, obs, final_obs, out, flags))
        for x, y in zip(outs[0], outs[1], strict=True):
            np.testing.assert_array_equal(x, y)
        ended += outs[0][0]
    assert ended > 0  # the autoreset ran, and took the same episodes in both loops
    assert cursors[id(members)][0] == cursors[id(twin)][0] == ended
    assert members.tolist() == twin.tolist()  # every field of every member


def test_a_test_runs_at_the_repository_root_wherever_pytest_was_started():
    """Tests name the rig's files relative to the root (``data/uaq-levitador/rig.yaml``):
    ``python -m pytest /path/to/tests`` from another folder failed them (tests/conftest.py)."""
    from pathlib import Path

    assert Path.cwd() == Path(__file__).resolve().parents[1]


def test_unwritable_reason_names_what_blocks_a_path(tmp_path, monkeypatch):
    from maglev_gym.checks import unwritable_reason

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("")
    assert unwritable_reason("new/deeper", "folder") is None and unwritable_reason("new/x.yaml", "file") is None
    assert unwritable_reason("afile", "file") is None  # an existing file is overwritten
    assert unwritable_reason("afile", "folder") == "expected a folder, got the file 'afile'"
    assert unwritable_reason(".", "file") == "expected a file, got the folder '.'"
    assert unwritable_reason("afile/sub", "folder") == "'afile/sub' cannot be made: 'afile' is a file, not a folder"
    assert "no new entry can be made in '/proc'" in unwritable_reason("/proc/nope/x", "folder")
    # an empty argument (-f "") is a slip, not the current folder that Path("") means
    assert unwritable_reason("", "folder") == "expected a path to a folder, got an empty string"
    # a name longer than the file system takes (a long --study-name names a folder): a reason,
    # not an OSError from the check, whether its parent exists (stat raises) or not (mkdir would)
    long = "a" * 300
    for path in (long, f"new/{long}", f"afile/{long}"):
        assert "longer than the" in unwritable_reason(path, "folder"), path
    assert "longer than the" in unwritable_reason(f"{long}.yaml", "file")
    assert list(tmp_path.iterdir()) == [tmp_path / "afile"]  # the check leaves nothing behind


def test_each_randomisation_range_draws_its_own_parameter() -> None:
    """randomization={"resistance": 0, "supply": 0.15}: the members' coil resistances are all
    nominal and their supply voltages spread (not the other way round)."""
    env = MagLevVectorEnv(16, randomization={"resistance": 0.0, "supply": 0.15})
    _, info = env.reset(seed=0)
    R, E = info["params"]["R"], info["params"]["E"]
    assert float(np.ptp(R)) == 0.0
    assert float(np.ptp(E)) > 0.05 * float(np.mean(E))
    assert np.all(np.abs(E / physics.preset("mls").E - 1.0) <= 0.15 + 1e-12)


def test_drawn_references_stop_at_the_gap_that_duty_0_9_holds() -> None:
    """A reference range reaching past what the coil can hold with headroom (textbook, up to
    0.95 z_max): the drawn references stop at the gap the nominal plant holds at duty 0.9, and
    still fill the range up to it."""
    p = physics.preset("textbook")
    env = MagLevVectorEnv(64, preset="textbook", randomize=False,
                          reference={"profile": "steps", "step_seconds": 0.01, "range": [0.3 * p.z_max, 0.95 * p.z_max]})
    _, info = env.reset(seed=0)
    refs = [info["reference"]]
    for _ in range(30):
        refs.append(env.step(np.full((64, 1), 0.5, np.float32))[4]["reference"])
    refs = np.array(refs)
    cap = physics.equilibrium(p, duty=0.9).gap
    assert refs.max() <= cap * (1 + 1e-9)
    assert refs.max() > 0.98 * cap
