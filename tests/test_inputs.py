"""Inputs a new user tried (2026-12-23) that ran, hung or produced NaN, inf or an observation
outside the space, each now refused before any work with the field, the value and what is
allowed, or run within the rules."""

from __future__ import annotations

import dataclasses
import re

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym  # noqa: F401  (registers the envs)
from maglev_gym import physics
from maglev_gym.envs import Disturbance, MagLevEnv, MagLevVectorEnv
from maglev_gym.physics.effects import EFFECT_NAMES
from maglev_gym.sensors import OpticalSensor


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    # stiffness beyond what sub-steps can resolve: the count overflowed to a negative number
    ({"effects": {"thermal": {"heat_capacity": 1e-30}}}, ValueError, "needs more than 100000 RK4 sub-steps"),
    ({"effects": {"eddy": {"eddy_time": 1e-25}}}, ValueError, "needs more than 100000 RK4 sub-steps"),
    # cost without bound: hours a step, gigabytes of references
    ({"control_period": 1e6}, ValueError, "control_period must be a finite real number in [1e-06, 1.0]"),
    ({"substeps": 10**9}, ValueError, "substeps must be an integer in [1, 100000]"),
    ({"episode_seconds": 1e300}, ValueError, "episode_seconds must be a finite real number in (0.0, 86400.0]"),
    ({"episode_seconds": 600, "reference": {"profile": "steps", "step_seconds": 0.002}}, ValueError,
     "gives 300000 reference segments"),
    ({"integral_time": 1e-300}, ValueError, "integral_time must be a finite real number in [1e-06"),
    ({"sensor": {"v_range": 1e-300}}, ValueError, "sensor.v_range must be a finite real number in [0.01, 1000.0]"),
    # effect parameters outside what the models describe (NaN, a negative resistance)
    ({"effects": {"drag": {"drag_coefficient": 1e8}}}, ValueError, "effects['drag'].drag_coefficient must be"),
    ({"effects": {"power_stage": {"diode_drop": 1e6}}}, ValueError, "effects['power_stage'].diode_drop must be"),
    ({"effects": {"saturation": {"saturation_flux": 1e300}}}, ValueError, "saturation_flux must be a finite real number in [1e-06, 1000.0]"),
    ({"randomize": False, "effects": {"thermal": {"ambient_temperature": -250.0}}}, ValueError,
     "ambient_temperature must be a finite real number in [-100.0, 300.0]"),
    ({"effects": {"drag": {"ball_diameter": [0.01, 0.02]}}}, TypeError, "effects['drag'].ball_diameter must be"),
    # disturbances beyond what the sub-steps resolve: NaN at -3e5 N, a ZeroDivisionError at a mass factor of 1e-5
    ({"disturbances": [Disturbance("force", -1e6, 0.0, 1.0)]}, ValueError, "exceed 100 times the ball's weight"),
    ({"disturbances": [Disturbance("force", 40.0, 0.0, 0.1), Disturbance("force", -40.0, 0.2, 0.3)]}, ValueError,
     "force pulses of 80 N in all exceed"),
    ({"disturbances": [Disturbance("mass", 5.0), Disturbance("mass", 4.0, 1.0)]}, ValueError,
     "from t = 1 s the mass factors started by then multiply to 20; allowed: [0.1, 10]"),
    # a fuzzer's finds (eleventh session): an OverflowError for the episode's or a segment's
    # step count, NaN observations from an overflowing flicker, a ZeroDivisionError at rest
    ({"control_period": 1e-19}, ValueError, "control_period must be a finite real number in [1e-06, 1.0]"),
    ({"reference": {"profile": "steps", "step_seconds": 1e17}}, ValueError,
     "reference.step_seconds must be a finite real number in (0.0, 86400.0]"),
    ({"effects": {"ambient_light": {"mains_frequency": 2e307}}, "sensor": {"ideal": True}}, ValueError,
     "effects['ambient_light'].mains_frequency must be a finite real number <= 1000000.0"),
    ({"effects": {"saturation": {"saturation_flux": 1e-200}}}, ValueError,
     "effects['saturation'].saturation_flux must be a finite real number in [1e-06, 1000.0]"),
    # a steps profile of one segment held the fixed value unchecked: no duty held 19 mm
    ({"reference": {"profile": "steps", "value": 0.019, "step_seconds": 5.0}}, ValueError,
     "reference.value=0.019 fixes the reference (profile 'fixed'); the 'steps' profile draws"),
    # a gap given as a string or an array: the error left out that a gap is what it takes
    ({"reference": "0.009"}, TypeError, "reference must be a gap [m] (a real number), a ReferenceConfig, a dict of its"),
    # a fuzzer's finds (fourteenth session): 1e17 V of noise read as -v_range (the ADC's rounding
    # overflowed an int64), inf offsets in the reset info, a winding started at 330 C
    ({"sensor": {"noise_v": 1e17}}, ValueError, "sensor.noise_v must be a finite real number in [0.0, 1000.0]"),
    # a current sense range in mA (2000 for 2 A) read every current as about 0 of the observation
    ({"sensor": {"current_range": 2000.0}}, ValueError, "sensor.current_range must be a finite real number in (0.0, 1000.0]"),
    ({"sensor": {"current_noise": 1e300}}, ValueError, "sensor.current_noise must be a finite real number in [0.0, 1000.0]"),
    ({"effects": {"ambient_light": {"ambient_offset": 1e308}}}, ValueError,
     "ambient_light.ambient_offset must be a finite real number in [0.0, 1000.0]"),
    ({"randomization": {"sensor_offset": 1e4}}, ValueError, "randomization.sensor_offset must be a finite real number in [0.0, 1000.0]"),
    ({"randomization": {"noise_scale": (1e300, 1e300)}}, ValueError,
     "times randomization.noise_scale's upper end 1e+300 draws"),
    ({"effects": {"thermal": {"start_temperature": 300.0}}, "randomization": {"winding_warmup": (20.0, 30.0)}}, ValueError,
     "hottest start temperature 330 C (start_temperature 300 C + randomization.winding_warmup's upper end 30 K) is "
     "outside the model's range; allowed: -100 to 300 C"),
    # a bipolar drive on the calibrated rig's one-way map: full reverse gave +0.0003 V
    ({"preset": "data/uaq-levitador/rig.yaml", "drive": {"bipolar": True}}, ValueError,
     "drive bipolar=True: preset 'data/uaq-levitador/rig.yaml' has a one-way drive"),
])
def test_configurations_that_could_not_run_are_refused(kwargs, error, message):
    with pytest.raises(error) as exc:
        MagLevEnv(**kwargs)
    assert message in str(exc.value)


def test_the_public_substep_count_refuses_what_it_cannot_count():
    p = physics.preset("mls")
    with pytest.raises(ValueError, match="dt must be a finite real number > 0.0, got nan"):
        physics.substeps_for(p, float("nan"))
    with pytest.raises(ValueError, match="needs more than 100000 RK4 sub-steps"):
        physics.check_substeps(p, 1e30, None)
    with pytest.raises(TypeError, match="substeps must be an integer"):
        physics.check_substeps(p, 0.002, 2.0)


def test_check_substeps_takes_exactly_the_fewest_that_resolve_the_fastest_mode():
    """check_substeps takes the fewest count substeps_for names and refuses one fewer: the count
    keeps |lambda| dt / substeps <= 0.2 and is the smallest that does."""
    p = physics.preset("mls")
    dt = 0.02
    needed = physics.substeps_for(p, dt)
    rate = physics.fastest_rate(p)
    assert needed == int(np.ceil(rate * dt / 0.2 - 1e-9)) and needed >= 2
    assert rate * dt / needed <= 0.2 < rate * dt / (needed - 1)
    assert physics.check_substeps(p, dt, needed) == needed
    assert physics.check_substeps(p, dt, None) == needed
    with pytest.raises(ValueError, match=f"allowed: substeps >= {needed}"):
        physics.check_substeps(p, dt, needed - 1)


def test_a_gap_past_the_end_of_travel_is_refused():
    """The physics API takes gaps on [0, z_max]: the end of travel itself is a state, a gap 1 %
    past it is refused (as is a negative one)."""
    p = physics.preset("mls")
    z_max = float(p.z_max)
    assert np.all(np.isfinite(physics.derivatives(p, [z_max, 0.0, 0.5], 3.0)))
    for z in (1.01 * z_max, -1e-4):
        with pytest.raises(ValueError, match="outside the travel"):
            physics.derivatives(p, [z, 0.0, 0.5], 3.0)


#: The smallest ADC range mls's default episodes allow: the largest sensor gain 1 + 0.05 times
#: the curve at the lowest reference (5 mm), plus the largest offset 0.05 V (about 6.75 V).
MLS_V_RANGE_FLOOR = (1.0 + 0.05) * OpticalSensor(0.02).voltage(0.005) + 0.05


@pytest.mark.parametrize(("kwargs", "field", "floor"), [
    # the curve's 5.45 V at 6 mm: saturated readings at rest (the LQR dropped the ball after 50 steps)
    ({"randomize": False, "reference": 0.006, "sensor": {"v_range": 5.0}}, "sensor.v_range", 5.4543),
    # 0.72 A holds the ball at 6 mm: a saturated current reading (dropped after 29 steps)
    ({"randomize": False, "reference": 0.006, "sensor": {"current_range": 0.5}}, "sensor.current_range", 0.72226),
    ({"sensor": {"v_range": 5.0}}, "sensor.v_range", MLS_V_RANGE_FLOOR),  # the drawn gain and offset at 5 mm
    # the highest reference the default episodes draw (12 mm, or a corner's duty-0.9 cap) on the heaviest corner
    ({"sensor": {"current_range": 1.5}}, "sensor.current_range", 1.5551),
])
def test_a_sensor_range_below_the_operating_point_is_refused(kwargs, field, floor):
    """A v_range or current_range at or below the reading at rest on a reference the episodes
    can draw was accepted: the reading sat at the clip and the controller lost the ball. The
    refusal names the field, the value and the bound, which is the smallest value refused."""
    with pytest.raises(ValueError, match=re.escape(f"{field}={next(iter(kwargs['sensor'].values())):g} ")) as exc:
        MagLevEnv(**kwargs)
    bound = float(re.search(r"allowed: above ([0-9.e+-]+) ", str(exc.value)).group(1))
    assert bound == pytest.approx(floor, rel=1e-4)
    key = field.split(".")[1]
    with pytest.raises(ValueError, match=re.escape(field)):
        MagLevEnv(**{**kwargs, "sensor": {key: bound}})
    MagLevEnv(**{**kwargs, "sensor": {key: float(np.nextafter(bound, np.inf))}})


def test_a_reading_over_the_range_from_the_drawn_gain_names_the_randomization():
    """randomization={"sensor_gain": 0.9} (or a large sensor_offset) puts the largest reading
    at rest above the default 10 V range: the refusal named sensor.v_range alone, which the
    user never set, and not the range that drew the reading."""
    with pytest.raises(ValueError, match=r"sensor.v_range=10 V .*narrower randomization.sensor_gain=0.9 or sensor_offset=0.05 V"):
        MagLevEnv(randomization={"sensor_gain": 0.9})
    with pytest.raises(ValueError, match=r"sensor_offset=5 V\)"):
        MagLevEnv(randomization={"sensor_offset": 5.0})
    with pytest.raises(ValueError, match=r"curve's centre\)$") as exc:  # nothing drawn: nothing to narrow
        MagLevEnv(randomize=False, reference=0.006, sensor={"v_range": 5.0})
    assert "randomization" not in str(exc.value)


@pytest.mark.parametrize("kwargs", [
    # just above the default episodes' largest reading at rest (the reading at a lower gap clips)
    {"sensor": {"v_range": MLS_V_RANGE_FLOOR * (1.0 + 1e-9)}},
    {"effects": {"drag": {"drag_coefficient": 2.0}}},
    {"effects": {"power_stage": {"diode_drop": 5.0}}},
    {"effects": {"thermal": {"start_temperature": 270.0}}},  # with the default warm-up, up to 300 C
    {"randomize": False, "effects": {"thermal": {"start_temperature": 300.0}}},
    {"sensor": {"noise_v": 600.0}},  # times the noise factor 1.5: 900 V, under the 1000 V bound
])
def test_accepted_extremes_stay_finite_and_inside_the_space(kwargs):
    env = gym.make("MagLev-v0", disable_env_checker=True, **kwargs)
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(200):
        assert env.observation_space.contains(obs)
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward) and all(np.isfinite(v) for v in info.values())
        if terminated or truncated:
            obs, _ = env.reset()


def test_reset_refuses_bools_and_options_that_are_not_a_dict():
    env, venv = MagLevEnv(), MagLevVectorEnv(2)
    for e in (env, venv):
        with pytest.raises(TypeError, match="seed must be an int >= 0 or None"):
            e.reset(seed=True)
        with pytest.raises(TypeError, match="reset options must be a dict, got \\[\\]"):
            e.reset(seed=0, options=[])
    with pytest.raises(TypeError, match="seed per member: gymnasium.make_vec.*vectorization_mode='sync'"):
        venv.reset(seed=[0, 1])  # Gymnasium's sync and async envs take a list; the native one draws all from one
    with pytest.raises(TypeError, match="reset option state must be a real number"):
        env.reset(seed=0, options={"state": (0.01, True, 0.5)})


def test_a_hand_written_preset_file_may_write_exponents_without_a_dot(tmp_path):
    path = tmp_path / "rig.yaml"
    physics.preset_file.write_preset_file(path, physics.preset("mls"))
    text = path.read_text(encoding="utf-8")
    a = physics.preset("mls").magnetics.a
    path.write_text(text.replace(f"a: {a!r}", "a: 5.8231e-3"))  # YAML 1.1 reads this as a string
    assert physics.preset(str(path)).magnetics.a == 5.8231e-3
    path.write_text(text.replace(f"a: {a!r}", "a: five"))
    with pytest.raises(ValueError) as exc:
        physics.preset(str(path))
    assert str(exc.value) == f"preset file {str(path)!r}: plant.magnetics.a must be a finite number, got 'five'"


@pytest.mark.parametrize(("key", "si", "slip", "message"), [
    ("m: ", "0.0571", "57.1", "plant.m = 57.1 kg is beyond any levitation rig's (allowed: |value| <= 10 kg)"),
    ("z_max: ", "0.02", "20.0", "plant.z_max = 20 m is beyond any levitation rig's (allowed: |value| <= 1 m)"),
])
def test_a_preset_file_in_other_units_is_named_not_run(tmp_path, key, si, slip, message):
    """A mass in grams or a travel in millimetres passed the file and failed later as a plant
    no duty holds, naming neither the file nor the key (a rig owner's hand-written file)."""
    for name in physics.preset_names():  # every built-in reads back within the bounds
        physics.preset_file.write_preset_file(tmp_path / f"{name}.yaml", physics.preset(name))
        physics.preset(str(tmp_path / f"{name}.yaml"))
    path = tmp_path / "mls.yaml"
    text = path.read_text(encoding="utf-8")
    assert key + si in text
    path.write_text(text.replace(key + si, key + slip))
    with pytest.raises(ValueError, match=re.escape(message) + ".*a value in grams, millimetres or millihenries"):
        physics.preset(str(path))


def test_keyword_types_are_type_errors_and_numpy_numbers_are_numbers():
    for bad in (2.0, "4", True, None):
        with pytest.raises(TypeError, match="num_envs must be an integer >= 1"):
            MagLevVectorEnv(bad)
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1, got 0"):
        MagLevVectorEnv(0)
    for bad in (None, 5):
        with pytest.raises(TypeError, match="disturbances must be a list of maglev_gym.envs.Disturbance objects"):
            MagLevEnv(disturbances=bad)
    with pytest.raises(TypeError, match=r"unknown disturbance field\(s\) \['size'\]"):
        MagLevEnv(disturbances=[{"kind": "force", "value": 0.1, "size": 2}])
    with pytest.raises(ValueError, match="unknown disturbance kind 'push'"):
        MagLevEnv(disturbances=[{"kind": "push", "value": 0.1}])
    _, info = MagLevEnv(reference=np.float32(0.009), randomize=False).reset(seed=0)
    assert info["reference"] == pytest.approx(0.009)


def test_the_physics_api_names_what_it_cannot_take():
    from maglev_gym.physics import energy, responses

    p = physics.preset("mls")
    for x, message in (([0.01, 1e300, 0.5], "state velocity v = \\[1e\\+300\\] m/s; allowed: \\|v\\| <= 100"),
                       ([0.01, 0.0, 1e200], "state current = \\[1e\\+200\\] A; allowed: \\|i\\| <= 1000")):
        with pytest.raises(ValueError, match=message):
            physics.rk4_step(p, x, 4.15, 0.002)
    for call in (lambda: physics.linearize(p, None), lambda: responses.compare_step(p, None, step=0.01)):
        with pytest.raises(TypeError, match="eq must be an Equilibrium"):
            call()
    with pytest.raises(TypeError, match="response must be a Response"):
        energy.energy_balance(p, None)
    eq = physics.equilibrium(p, gap=0.008, effects="all")
    u = np.full(5, eq.voltage)
    for kwargs, error, message in (
        ({"dt": 0.0}, ValueError, "dt must be a finite real number > 0.0"),
        ({"force": float("nan")}, ValueError, "force must be a finite real number"),
        ({"u": 4.0}, ValueError, "voltages u must have shape \\(n,\\) or \\(n, 1\\)"),
        ({"u": np.full(3, 1e6)}, ValueError, "outside the drive's range"),
        ({"u": [True] * 3}, TypeError, "voltages u must be a real number"),
        ({"force": 1e20}, ValueError, "allowed: \\|force\\| <= 100 times the ball's weight"),
    ):
        args = {"x0": eq.x, "u": u, "dt": 0.002, **kwargs}
        with pytest.raises(error, match=message):
            energy.effect_books(p, args.pop("x0"), args.pop("u"), args.pop("dt"), effects="all", **args)
    books = energy.effect_books(p, eq.x, u, 0.002, effects="all")
    assert np.all(np.isfinite(books.x)) and abs(books.residual[-1]) < 1e-9
    # a fuzzer's finds (fourteenth session): inf out of a force of 1e300 N; a temperature of NaN
    # failed inside numpy's eigenvalues, one of 1e6 C or True was taken
    for call in (lambda: physics.rk4_step(p, [0.008, 0, 0.86], 4.0, 0.002, force=1e300),
                 lambda: physics.derivatives(p, eq.x, eq.voltage, force=-57.0, effects="all")):
        with pytest.raises(ValueError, match="allowed: \\|force\\| <= 100 times the ball's weight m g \\(56.0151 N\\)"):
            call()
    for temperature, error, message in ((float("nan"), ValueError, "temperature must be finite"),
                                        (1e6, ValueError, "temperature = \\[1000000.0\\] C; allowed: -100 to 300 C"),
                                        (True, TypeError, "temperature must be a real number")):
        with pytest.raises(error, match=message):
            physics.substeps_for(p, 0.002, "thermal", temperature)


def test_plant_params_name_a_field_of_the_wrong_type_as_a_type_error():
    """``PlantParams(magnetics=3)`` was a ValueError where its siblings' wrong types are TypeErrors."""
    p = physics.preset("mls")
    for change, message in (({"magnetics": 3}, "PlantParams.magnetics must be a MagneticLaw .*got 3"),
                            ({"unipolar": "false"}, "PlantParams.unipolar must be a bool, got 'false'"),
                            ({"second_winding": 1.0}, "PlantParams.second_winding must be a SecondWinding or None")):
        with pytest.raises(TypeError, match=message):
            dataclasses.replace(p, **change)


def test_all_is_every_effect_the_plant_carries():
    env = MagLevEnv(preset="textbook", effects="all", randomize=False)
    assert env.effects.names == tuple(n for n in EFFECT_NAMES if n not in ("eddy", "saturation"))  # textbook: no co-energy
    assert physics.state_names(physics.preset("textbook"), "all") == ("z", "v", "i", "T")
    with pytest.raises(ValueError, match=r"effect\(s\) \['eddy'\] need a magnetic co-energy"):
        MagLevEnv(preset="textbook", effects=["eddy"])  # named, it is still refused


def test_a_power_stage_that_cannot_hold_names_its_current_limit():
    with pytest.raises(ValueError, match=r"within 90 % of its current limit 0.5 A; effects=\{'power_stage'"):
        MagLevEnv(effects={"power_stage": {"current_limit": 0.5}})


def test_the_two_coil_power_stage_finds_holds_within_full_duty():
    # the supply's sag made the rest search's currents fall beyond full duty: it ended at its
    # bound (duty 20) and refused plants that full duty holds
    env = gym.make("MagLevTwoCoil-v0", effects={"power_stage": {"current_limit": 3.0}}, disable_env_checker=True)
    obs, _ = env.reset(seed=0)
    for _ in range(100):
        obs, reward, terminated, truncated, _ = env.step(np.array([0.2, 0.2], np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated or truncated:
            obs, _ = env.reset()


def test_the_modal_form_refuses_what_would_overflow_or_is_not_a_number():
    from maglev_gym.physics import modal

    p = physics.preset("mls")
    md = modal.modal(physics.linearize(p, physics.equilibrium(p, gap=0.008)).A)
    assert np.all(np.isfinite(md.expm(np.linspace(0.0, 1.0, 5))))
    with pytest.raises(ValueError, match=r"e\^\(A t\) overflows at t = 1e\+06 s"):
        md.expm(1e6)
    with pytest.raises(TypeError, match="t must be a real number"):
        md.expm("a")
    with pytest.raises(TypeError, match="max_cond must be a finite real number > 1.0"):
        modal.modal(md.J.real, max_cond="x")


def test_calibration_inputs_in_python_are_checked():
    from maglev_gym import calibration
    from maglev_gym.calibration import FitOptions, LogError, RigLog
    from maglev_gym.calibration.signals import QuasiSteady

    n = 30
    t, gap, current, command = np.arange(n) * 0.01, np.full(n, 0.005), np.full(n, 0.4), np.full(n, 6.0)
    good = {"name": "x", "t": t, "gap": gap, "current": current, "command": command}
    for change, message in (({"t": [str(x) for x in t]}, "t must hold real numbers"), ({"gap": gap + 0j}, "gap must hold real"),
                            ({"current": np.ones(n, bool)}, "current must hold real"), ({"reference": np.full(n, 5.0)}, "reference spans"),
                            ({"name": None}, "a log's name must be a non-empty string")):
        with pytest.raises(LogError, match=message):
            RigLog(**{**good, **change})
    with pytest.raises(LogError, match="units must be a mapping"):
        calibration.read_log("any.txt", {"t": "t", "gap": "g", "current": "i", "command": "u"}, units="t=ms")
    drive = calibration.load("data/uaq-levitador/rig.yaml").drive
    assert np.all(np.isfinite(drive(np.array([1.0, 6.0]))))
    for bad, error in ((np.nan, ValueError), (None, TypeError), ("5", TypeError), (True, TypeError)):
        with pytest.raises(error, match="command must be"):
            drive(bad)
    with pytest.raises(ValueError, match="DriveMap.sample_time must be >= 0 s"):
        calibration.DriveMap(0.5, -1.0, (0.0, 10.0), 0, -1.0)
    for kwargs, error, message in (({"g": 0.0}, ValueError, "g must be"), ({"robust": "false"}, TypeError, "robust must be a bool"),
                                   ({"quasi_steady": None}, TypeError, "quasi_steady must be a QuasiSteady"),
                                   ({"fixed": {"R": 4.0}, "start": {"R": 3.0}}, ValueError, "both fixed and given a start")):
        with pytest.raises(error, match=message):
            FitOptions(mass=0.018, **kwargs)
    with pytest.raises(ValueError, match="QuasiSteady.window must be"):
        QuasiSteady(window=-1.0)
    assert FitOptions(mass=np.float32(0.018)).mass == pytest.approx(0.018)
    log = RigLog(**good)
    with pytest.raises(TypeError, match="logs must be a list of RigLog"):
        calibration.calibrate(log, FitOptions(mass=0.018))
    with pytest.raises(TypeError, match="options must be a FitOptions"):
        calibration.calibrate([log], {"mass": 0.018})


def test_closed_forms_split_windings_and_batched_points_are_checked():
    from maglev_gym.physics import modal, two_coil

    p = physics.preset("mls")
    ss = physics.linearize(p, physics.equilibrium(p, gap=0.008))
    step = modal.step_closed_form(ss.A, ss.B, [1.0])
    assert np.all(np.isfinite(step(0.1)))
    for t in (18.0, -17.0):
        with pytest.raises(ValueError, match="overflows"):
            step(t)
    for share, error in ((0.0, ValueError), (1.0, ValueError), (True, TypeError)):
        with pytest.raises(error, match="bias_share must be"):
            two_coil.split_winding(p, share)
    with pytest.raises(ValueError, match="eq must be one operating point"):
        physics.linearize(p, physics.equilibrium(p, gap=np.array([0.006, 0.008])))


def test_the_analysis_command_checks_its_output_and_sample_step(tmp_path, monkeypatch, capsys):
    from maglev_gym import analysis

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("")
    for argv, message in ((["--out", "afile/sub"], "--out: 'afile/sub' cannot be made: 'afile' is a file"),
                          (["--dt", "1"], "dt = 1 s is longer than the plant's fastest time constant")):
        with pytest.raises(SystemExit) as exc:
            analysis.main(argv)
        assert exc.value.code == 2 and message in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # no work written
    assert analysis.main(["--out", "runs/analysis"]) == 0  # a new nested folder is made
    assert (tmp_path / "runs" / "analysis" / "report.txt").is_file()


def test_a_preset_file_whose_drive_map_disagrees_with_its_plant_is_refused(tmp_path):
    import re

    text = open("data/uaq-levitador/rig.yaml").read()
    e = re.search(r"\n  E: ([0-9.]+)", text).group(0)
    (tmp_path / "bad.yaml").write_text(text.replace(e, "\n  E: 5.5"))
    with pytest.raises(ValueError, match="the drive map gives E = .* but plant.E = 5.5"):
        physics.preset(str(tmp_path / "bad.yaml"))
    with pytest.raises(ValueError, match="the drive map gives E"):
        MagLevEnv(preset=str(tmp_path / "bad.yaml"))


def test_the_calibration_checks_the_rest_of_its_options():
    """(Missing output folders are made: test_calibration's command-line test writes into them.)"""
    from maglev_gym.calibration import FitOptions

    assert FitOptions(mass=0.018, fixed={"a": np.float32(0.005)}).fixed["a"] == np.float32(0.005)
    for kwargs, error, message in (({"max_delay": 1000}, ValueError, r"max_delay must be an integer in \[0, 50\]"),
                                   ({"fixed": None}, TypeError, "fixed must be a mapping"),
                                   ({"law": ["hyperbolic"]}, TypeError, "law must be a string"),
                                   ({"command_range": (0.0, 5.0, 10.0)}, ValueError, "command_range must be a pair"),
                                   ({"command_range": (False, True)}, TypeError, "command_range must be a finite real"),
                                   ({"travel": "x"}, TypeError, "travel must be a finite real number")):
        with pytest.raises(error, match=message):
            FitOptions(mass=0.018, **kwargs)


def test_a_mass_factor_outside_its_range_is_refused_when_written():
    with pytest.raises(ValueError, match=r"Disturbance.value: a mass factor must lie in \[0.1, 10\], got 1e-05"):
        Disturbance("mass", 1e-5)


def test_a_disturbance_end_refused_names_inf_among_the_allowed():
    """t_end's default is inf (no end): the refusal of another value said "must be a finite
    real number" alone, which the default is not (a strict JSON file holds it as null)."""
    for bad, error in ((None, TypeError), (float("nan"), ValueError), (float("-inf"), ValueError)):
        with pytest.raises(error, match=r"Disturbance.t_end must be a finite real number >= t_start, or math.inf "
                                        r"\(no end, the default\), got"):
            Disturbance("force", 0.1, 0.0, bad)


def test_a_disturbance_before_the_episode_or_a_mass_change_with_an_end_is_refused():
    """Episode time starts at 0: a window from -0.1 s to 0.01 s acted for 10 ms only (a tenth of
    its impulse) and one ending before 0 not at all, both silently; a mass change's t_end was
    ignored (the change lasted the episode). Each is now a ValueError naming what is allowed."""
    for bad in (dict(kind="force", value=0.1, t_start=-0.1, t_end=0.01), dict(kind="mass", value=1.5, t_start=-1.0)):
        with pytest.raises(ValueError, match=r"Disturbance.t_start must be a finite real number >= 0.0, got -"):
            MagLevEnv(disturbances=[bad])
    with pytest.raises(ValueError, match=r"Disturbance.t_end: a mass change lasts from t_start to the episode's end; "
                                         r"allowed: math.inf \(the default\), got 0.7"):
        MagLevEnv(disturbances=[{"kind": "mass", "value": 1.25, "t_start": 0.5, "t_end": 0.7}])
    # a temporary mass change is two: the second undoes the first
    MagLevEnv(disturbances=[Disturbance("mass", 1.25, 0.5), Disturbance("mass", 0.8, 0.7)])


@pytest.mark.parametrize("preset", ["mls", "hafner"])
def test_disturbances_at_their_limits_stay_finite(preset):
    """The strongest force pulses and mass factors allowed, with every effect and the longest
    control period: finite observations inside the space."""
    p = physics.preset(preset)
    weight = float(p.m) * float(p.g)
    for mass in (0.1, 10.0):
        for sign in (-1.0, 1.0):
            env = MagLevVectorEnv(16, preset=preset, effects="all", control_period=0.05,
                                  disturbances=[Disturbance("force", sign * 100 * weight, 0.0, 0.5), Disturbance("mass", mass)])
            env.reset(seed=0)
            rng = np.random.default_rng(0)
            for _ in range(30):
                obs, reward, *_ , info = env.step(rng.uniform(0, 1, (16, 1)).astype(np.float32))
                assert env.observation_space.contains(obs) and np.isfinite(reward).all()
                assert np.isfinite(info["velocity"]).all() and np.isfinite(info["current"]).all()


@pytest.mark.parametrize("effects", [None, "all"])
def test_a_start_gap_is_where_the_ball_starts(effects):
    """reset(options={"start_gap": z}) starts the ball at z, near a stop too (a drawn start
    offset keeps 5 % of the travel from each; an asked-for gap is not moved)."""
    env = MagLevEnv(effects=effects)
    for z in (0.0005, 0.0195):
        _, info = env.reset(seed=0, options={"start_gap": z})
        assert info["state"][0] == z and info["state"][1] == 0.0


def test_numpy_values_in_nested_settings_are_stored_as_python_values():
    """A numpy bool, float32 or pair given in a nested dict is checked and kept as the Python
    value, so that the config dumps to YAML as the defaults do."""
    import dataclasses

    import yaml

    env = MagLevEnv(sensor={"ideal": np.True_}, reward={"error_weight": np.float32(0.3)},
                    randomization={"mass": np.float32(0.1), "noise_scale": np.array([0.5, 1.0])},
                    reference={"range": np.array([0.005, 0.01])}, drive={"pwm_bits": np.int64(8)},
                    episode_seconds=np.float32(2.0))
    cfg = env.config
    assert type(cfg.sensor.ideal) is bool and type(cfg.reward.error_weight) is float
    assert type(cfg.randomization.mass) is float and cfg.reference.range == (0.005, 0.01)
    assert yaml.safe_load(yaml.safe_dump(dataclasses.asdict(cfg)))["drive"]["pwm_bits"] == 8


def test_a_reference_step_shorter_than_a_control_period_is_refused():
    with pytest.raises(ValueError, match=r"reference.step_seconds must be at least one control period \(0.002 s\), got 1e-09"):
        MagLevEnv(reference={"profile": "steps", "step_seconds": 1e-9})


def test_the_analysis_command_takes_a_preset_file(capsys):
    from maglev_gym.analysis import main

    assert main(["--preset", "data/uaq-levitador/rig.yaml"]) == 0
    assert "maglev-gym analysis: preset 'uaq-levitador'" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        main(["--preset", "nope.yaml"])
    assert exit_info.value.code == 2
    assert "argument --preset: preset file 'nope.yaml' does not exist" in capsys.readouterr().err


def test_the_textbook_equilibrium_at_the_force_clamp_is_refused():
    """At the clamp's edge the compiled law takes its clamped branch (no stiffness): the
    linearisation there would be wrong, so the equilibrium is refused as inside it is."""
    p = physics.preset("textbook")
    with pytest.raises(ValueError, match="on or inside the textbook law's force clamp"):
        physics.equilibrium(p, gap=physics.TEXTBOOK_MIN_GAP)
    A = physics.linearize(p, physics.equilibrium(p, gap=1.0001 * physics.TEXTBOOK_MIN_GAP)).A
    assert A[1, 0] == pytest.approx(float(p.g) / 1.0001e-4, rel=1e-6)  # d(dv/dt)/dz = g / z for K i^2 / z


def test_the_physics_api_and_lqr_name_shapes_periods_and_observations_they_cannot_take():
    from agents.lqr import design, make_lqr

    p = physics.preset("mls")
    x = np.array([0.008, 0.0, 0.8])
    with pytest.raises(ValueError, match=r"do not broadcast to one of N points: state x \(3, N\) has N = 2, voltage u shape \(3,\)"):
        physics.derivatives(p, np.ones((3, 2)) * 0.008, np.ones(3))
    with pytest.raises(ValueError, match="state x must be a real number or a regular array of them"):
        physics.derivatives(p, [0.008, [0], 1], 1.0)
    with pytest.raises(TypeError, match="dt must be a finite real number > 0.0, got array"):
        physics.rk4_step(p, x, 1.0, np.array([0.002, 0.001]))
    with pytest.raises(ValueError, match=r"no LQR design for the control period dt = 10 s: the plant's unstable pole \(39.44 1/s\)"):
        design(p, 0.008, 10.0)
    with pytest.raises(ValueError, match="observation must be finite"):
        make_lqr(MagLevEnv())(np.full(8, np.nan))


def test_a_core_saturated_to_rounding_is_named_not_a_division_by_zero():
    p = physics.preset("mls")
    over = {"saturation": {"saturation_flux": 0.01}}
    for call in (lambda: physics.derivatives(p, [0.004, 0.0, 2.5], 6.0, effects=over),
                 lambda: physics.jacobian(p, [0.004, 0.0, 2.5], 6.0, effects=over)):
        with pytest.raises(ValueError, match="incremental inductance is 0"):
            call()


def test_sampled_params_before_a_reset_asks_for_one():
    env = MagLevVectorEnv(2)
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        _ = env.sampled_params
    env.reset(seed=0)
    assert env.sampled_params.batch_size == 2


def test_a_control_period_beyond_the_steps_profile_default_needs_no_step_seconds():
    """``reference.step_seconds`` (0.5 s by default) bounds the steps profile alone: a fixed
    reference ran at no control period above it (the error named a field not given)."""
    env = MagLevEnv(control_period=0.6, episode_seconds=3.0)
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.array([0.3], np.float32))
    assert env.segments == 1 and np.all(np.isfinite(obs))
    with pytest.raises(ValueError, match=r"reference.step_seconds must be at least one control period \(0.6 s\)"):
        MagLevEnv(control_period=0.6, reference={"profile": "steps"})


def test_a_one_segment_steps_profile_draws_its_reference_from_the_range():
    """A steps profile whose step_seconds reaches the episode's end (one segment) draws its
    reference from ``reference.range`` as a longer profile does, ``randomize=False`` too: it held
    the preset's nominal gap (8 mm on mls, outside the range here), so a sweep of step_seconds
    over a 3 s episode jumped from drawn references at 2.9 s to 8 mm at 3 s. The holdability
    check tests what the episodes draw: the range's low end."""
    kw = dict(randomize=False, episode_seconds=3.0)
    env = MagLevEnv(**kw, reference={"profile": "steps", "step_seconds": 3.0, "range": (0.010, 0.012)})
    _, info = env.reset(seed=0)
    assert env.segments == 1 and 0.010 <= info["reference"] <= 0.012
    two = MagLevEnv(**kw, reference={"profile": "steps", "step_seconds": 2.9, "range": (0.010, 0.012)})
    _, two_info = two.reset(seed=0)
    assert two.segments == 2 and two_info["reference"] == info["reference"]  # the same draw: the first segment's
    # textbook's 12 V holds up to 29.7 mm: refused as the two-segment profile is
    for step_seconds in (5.0, 1.0):
        with pytest.raises(ValueError, match="needs duty 1.01 > 1 to hold the reference gap 0.0298 m"):
            MagLevEnv(**kw, preset="textbook", reference={"profile": "steps", "step_seconds": step_seconds,
                                                          "range": (0.0298, 0.0299)})


def test_a_bipolar_drive_starts_a_negative_current_state_at_its_negative_duty():
    """The reset option state with a negative current on a bipolar drive clipped the start duty
    to 0 unless an effect was on (then -0.34): prev_duty and a delayed first duty were wrong."""
    env = MagLevEnv(preset="hafner", drive={"bipolar": True}, randomize=False)
    _, info = env.reset(seed=0)
    i0 = info["state"][2]
    with_drag = MagLevEnv(preset="hafner", drive={"bipolar": True}, randomize=False, effects=["drag"])
    obs, _ = env.reset(seed=0, options={"state": (0.008, 0.0, -i0)})
    obs_drag, _ = with_drag.reset(seed=0, options={"state": (0.008, 0.0, -i0)})
    assert env.decode_obs(obs)["prev_duty"] < -0.2
    assert env.decode_obs(obs)["prev_duty"] == pytest.approx(with_drag.decode_obs(obs_drag)["prev_duty"], abs=1e-6)


def test_a_bipolar_drive_whose_offset_exceeds_the_hold_starts_at_its_negative_hold_duty(tmp_path):
    """An affine bipolar drive with an offset above the hold's volts holds the ball at a negative
    duty; the plain reset (no effects) clipped that start duty to 0 (the drag-on path did not):
    prev_duty, and under a delay the first period's applied duty, were a volt-wrong 0."""
    from maglev_gym.physics.preset_file import write_preset_file

    p = physics.preset("hafner").replace(u_offset=20.0, name="hafner_offset")
    path = str(write_preset_file(tmp_path / "hafner_offset.yaml", p))
    hold = float(physics.equilibrium(p.replace(bipolar=True), gap=p.z_nominal).duty)  # (R i0 - 20 V) / E: about -0.07
    plain = MagLevEnv(preset=path, drive={"bipolar": True, "pwm_bits": None}, randomize=False)
    drag = MagLevEnv(preset=path, drive={"bipolar": True, "pwm_bits": None}, randomize=False, effects=["drag"])
    obs, _ = plain.reset(seed=0)
    obs_drag, _ = drag.reset(seed=0)
    assert hold < -0.05
    assert plain.decode_obs(obs)["prev_duty"] == pytest.approx(hold, abs=1e-6)
    assert plain.decode_obs(obs)["prev_duty"] == pytest.approx(drag.decode_obs(obs_drag)["prev_duty"], abs=1e-6)


def test_yaml_refuses_a_key_twice_and_keeps_merge_keys():
    """The project's YAML reader refuses a mapping with a key given twice (a hand edit would
    override the first silently) and still reads zoo-style merge keys (``<<: *defaults``),
    where a key after the merge overrides the merged one."""
    import yaml

    from maglev_gym.yaml_io import safe_load

    text = "base: &b {n_envs: 8, gamma: 0.99}\nppo:\n  <<: *b\n  gamma: 0.98\nsac:\n  <<: [*b]\n"
    assert safe_load(text) == {"base": {"n_envs": 8, "gamma": 0.99}, "ppo": {"n_envs": 8, "gamma": 0.98},
                               "sac": {"n_envs": 8, "gamma": 0.99}}
    with pytest.raises(yaml.YAMLError, match="found the key 'gamma' twice"):
        safe_load("ppo:\n  gamma: 0.99\n  gamma: 0.98\n")


def _physics_api_calls():
    """Calls of the physics API that a typing review found failing late (a numpy error far from
    the cause) or running wrong (a batch's first member's drive kind for all): (call, error,
    message)."""
    from maglev_gym.physics import responses

    p = physics.preset("mls")
    batch = physics.stack_params([p, p.replace(m=0.03)])
    eq = physics.equilibrium(p, gap=0.008)
    t = np.linspace(0.0, 0.1, 51)
    two = physics.two_coil_preset("mls")
    return [
        (lambda: physics.stack_params([p, p.replace(bipolar=True)]), ValueError,
         "all members must share one bipolar setting; member 0 has False, member 1 True"),
        (lambda: physics.stack_params([p, two]), ValueError, "one number of windings; member 0 has 1, member 1 2"),
        (lambda: physics.stack_params([1, 2]), TypeError, "member 0 must be a PlantParams, got 1"),
        (lambda: physics.stack_params([batch, p]), ValueError, "member 0 is a batch of 2 plants"),
        (lambda: physics.linearize(batch, eq), ValueError, "params must be one plant, got a batch of 2"),
        (lambda: physics.transfer_function(batch, eq), ValueError, "params must be one plant, got a batch of 2"),
        (lambda: physics.transfer_function(p, eq, winding=1), ValueError, r"winding must be an integer in \[0, 0\], got 1"),
        (lambda: physics.transfer_function(two, physics.equilibrium(two, gap=0.008), input=1), TypeError,
         "a two-coil plant's winding is winding="),
        (lambda: responses.nonlinear_response(batch, t, eq.voltage, eq.x), ValueError, "params must be one plant"),
        (lambda: responses.linear_response(batch, eq, t, eq.voltage), ValueError, "params must be one plant"),
        (lambda: responses.nonlinear_response(p, t, eq.voltage, np.tile(eq.x, (2, 1)).T), ValueError,
         r"x0 must hold 3 values, one per state, got shape \(3, 2\)"),
        (lambda: responses.linear_response(p, physics.equilibrium(p, gap=0.008, effects=["thermal"]), t, eq.voltage),
         ValueError, "eq holds 4 states, the plant without effects 3"),
        (lambda: physics.equilibrium(batch, gap=[0.005, 0.006, 0.007]), ValueError,
         r"gap must be one value or 2 \(one per member\), got shape \(3,\)"),
        (lambda: physics.equilibrium(p, gap=[[0.006, 0.008]]), ValueError, r"gap must be one value or a 1-D array"),
        (lambda: physics.fastest_rate(p, ["thermal"], [20.0, 50.0]), ValueError,
         r"temperature must be one value or 1 \(one per member of params\), got shape \(2,\)"),
        (lambda: p.coil_voltage("a"), TypeError, "duty must be a real number"),
        (lambda: p.duty_for(True), TypeError, "voltage must be a real number"),
        (lambda: responses.nonlinear_response(two, t, 1.0, [0.008, 0.0, 0.5]), ValueError, "x0 must hold 4 values"),
    ]


@pytest.mark.parametrize("index", range(18))
def test_the_physics_api_refuses_what_it_cannot_run(index):
    call, error, message = _physics_api_calls()[index]
    with pytest.raises(error, match=message):
        call()


def test_the_two_coil_responses_and_the_duty_transfer_function_run():
    """``nonlinear_response`` of a two-coil plant failed inside (a scalar voltage probed for its
    input count); ``transfer_function`` took ``input`` as a channel index, unlike ``linearize``."""
    from maglev_gym.physics import responses

    two = physics.two_coil_preset("mls")
    eq2 = physics.equilibrium(two, gap=0.008)
    t = np.linspace(0.0, 0.05, 26)
    held = responses.nonlinear_response(two, t, eq2.voltage, eq2.x)
    assert held.x.shape == (4, 26) and np.allclose(held.x[:, -1], eq2.x, atol=1e-9)
    p = physics.preset("mls")
    eq = physics.equilibrium(p, gap=0.008)
    volts, duty = physics.transfer_function(p, eq), physics.transfer_function(p, eq, input="duty")
    np.testing.assert_allclose(duty.num, volts.num * p.E, rtol=1e-12)  # du/dw = E for the affine drive
    winding_2 = physics.transfer_function(two, eq2, winding=1)
    assert winding_2.num.size >= 1 and np.all(np.isfinite(winding_2.num))


def test_the_modal_forms_refuse_a_wrong_type_as_a_type_error():
    """``modal("A")`` and a bool matrix raised ``ValueError``, where every other input check of
    the package raises ``TypeError`` for a wrong type; a wrong shape stays a ``ValueError``."""
    from maglev_gym.physics import modal

    with pytest.raises(TypeError, match="A must be a 2-D array of numbers, got 'A'"):
        modal.modal("A")
    with pytest.raises(TypeError, match="A must be a 2-D array of numbers"):
        modal.modal(np.eye(2, dtype=bool))
    with pytest.raises(ValueError, match=r"A must be a 2-D array of numbers, got shape \(3,\)"):
        modal.modal([1.0, 2.0, 3.0])


def test_the_drive_and_sensor_classes_check_what_they_are_given():
    """``PWMDrive``, ``OpticalSensor`` and ``CurrentSensor`` are public: made by hand, they
    refuse what the env's keywords refuse (the step runs delays of 0 or 1 only)."""
    from maglev_gym.drive import PWMDrive
    from maglev_gym.sensors import CurrentSensor, OpticalSensor

    with pytest.raises(ValueError, match=r"drive.delay_steps must be .*got 5"):
        PWMDrive(delay_steps=5)
    with pytest.raises(ValueError, match=r"drive.pwm_bits .*got -3"):
        PWMDrive(pwm_bits=-3)
    with pytest.raises(TypeError, match="drive.ideal must be a bool"):
        PWMDrive(ideal="false")
    with pytest.raises(ValueError, match="sensor.v_range"):
        OpticalSensor(0.02, v_range=0.0)
    with pytest.raises(ValueError, match="z_max"):
        OpticalSensor(-0.02)
    with pytest.raises(ValueError, match="sensor.current_noise"):
        CurrentSensor(3.0, noise_a=-1.0)
    assert PWMDrive(pwm_bits=None, delay_steps=1).levels == 0.0 and CurrentSensor(3.0, ideal=True).noise_a == 0.0


@pytest.mark.parametrize(("effects", "bound"), [(None, "3.77789"), ("all", "2")])
def test_a_reset_state_current_stays_within_what_the_drive_pushes(effects, bound):
    """A sensor.current_range far above the drive's full-duty current let reset(options=
    {"state": ...}) start the coil at 1000 A: NaN in the first observation (no effects) or a
    ZeroDivisionError of the saturated core (every effect). The start current is bounded by
    CURRENT_RANGE_FACTOR times u(1) / R as well (and by the 2 A limit of the power stage)."""
    env = MagLevEnv(randomize=False, effects=effects, sensor={"current_range": 1000.0})
    low = "0" if effects else f"-{bound}"  # every effect: power_stage's diode carries no reversed current
    with pytest.raises(ValueError, match=rf"reset option state: current 1000.0 A must lie in \[{low}, {bound}\] A"):
        env.reset(seed=0, options={"state": (0.008, 0.0, 1000.0)})
    for i in (0.999 * float(low), 0.999 * float(bound)):  # the edges of what is allowed stay finite
        obs, _ = env.reset(seed=0, options={"state": (0.008, 0.0, i)})
        for _ in range(20):
            obs, reward, *_ = env.step(np.array([1.0], np.float32))
            assert env.observation_space.contains(obs) and np.isfinite(reward)


def test_mass_factors_are_checked_as_they_start_not_only_together():
    """Mass factors 0.1 (at 0 s) and 10 (at an hour) multiply to 1, but until the second
    starts the ball has a hundred-thousandth of its mass (five of each): a ZeroDivisionError
    with every effect, NaN observations at ten. The product of those started by each time is
    checked too."""
    table = [Disturbance("mass", 0.1, 0.0)] * 5 + [Disturbance("mass", 10.0, 3600.0)] * 5
    with pytest.raises(ValueError, match=r"from t = 0 s the mass factors started by then multiply to 1e-05; allowed: \[0.1, 10\]"):
        MagLevEnv(effects="all", disturbances=table)
    MagLevEnv(disturbances=[Disturbance("mass", 10.0, 1.0), Disturbance("mass", 0.1, 1.0)])  # together: 1 at once
    MagLevEnv(disturbances=[Disturbance("mass", 0.5, 1.0), Disturbance("mass", 4.0, 2.0)])  # 0.5 then 2


RIG = "data/uaq-levitador/rig.yaml"


@pytest.mark.parametrize(("old", "new", "message"), [
    # YAML keys that are numbers (or bools, null) beside text ones: sorted() raised TypeError '<' not supported
    ("magnetics: {L1:", "magnetics: {1: 2, L1:", r"plant magnetics of the hyperbolic law must give exactly"),
    ("  m: 0.018\n", "  m: 0.018\n  1: 2\n  ma: 3\n", r"unknown plant key\(s\) \[1, 'ma'\]"),
    ("maglev_gym_preset: 1\n", "maglev_gym_preset: 1\n~: 1\nextra: 2\n", r"unknown key\(s\) \[None, 'extra'\]"),
    # a list or mapping where the law's name goes: TypeError unhashable type
    ("law: hyperbolic\n  magnetics", "law: [hyperbolic]\n  magnetics", r"unknown plant law \['hyperbolic'\]; valid"),
    # the drive map's own rules: calibration.load refused these, physics.preset and gym.make ran them
    ("sample_time: 0.01", "sample_time: -0.01", r"drive.sample_time must be >= 0 s \(0: not known\), got -0.01"),
    ("sample_time: 0.01", "sample_time: abc", r"drive.sample_time must be a finite number, got 'abc'"),
    ("  knee: 0.8043794409823748\nsensor", "  knee: -0.8043794409823748\nsensor", r"drive.knee must be >= 0 V \(0: the affine map\), got -0.804"),
    ("  gain: 0.46815429339598974\n", "  gain: -0.46815429339598974\n", r"drive.gain must be > 0 V per command unit, got -0.468"),
    ("command_range: [0.0, 9.86]", "command_range: [9.86, 0.0]", r"drive.command_range must be \(lo, hi\) with lo < hi, got \(9.86, 0.0\)"),
    # number keys beside text ones in the drive and sensor sections too
    ("drive:\n  gain:", "drive:\n  1: 2\n  zz: 3\n  gain:", r"unknown drive key\(s\) \[1, 'zz'\]"),
    ("sensor:\n  gap:\n", "sensor:\n  1: 2\n  zz: 3\n  gap:\n", r"unknown sensor key\(s\) \[1, 'zz'\]"),
    ("  gap:\n    gain:", "  gap:\n    1: 2\n    zz: 3\n    gain:", r"unknown sensor.gap key\(s\) \[1, 'zz'\]"),
    # a plant whose Jacobian overflows (u / R = inf): numpy's "Array must not contain infs or NaNs"
    ("  R: 3.7334121378665053", "  R: 1.0e-300", r"its env section: the plant's fastest mode .*\(inf 1/s.* needs more than 100000"),
])
def test_a_preset_file_with_odd_yaml_values_is_refused_naming_the_key(tmp_path, old, new, message):
    text = open(RIG).read()
    assert old in text
    path = tmp_path / "rig.yaml"
    path.write_text(text.replace(old, new, 1))
    readers = [lambda: gym.make("MagLev-v0", preset=str(path))]
    if "env section" not in message:  # physics.preset reads the plant alone
        readers.append(lambda: physics.preset(str(path)))
    for make in readers:
        with pytest.raises(ValueError, match=message):
            make()


def test_keyword_and_reset_option_dicts_with_number_keys_name_them():
    """Keys of other types beside text ones (a YAML env section's, a dict a script builds): the
    unknown keys named, not sorted()'s TypeError."""
    with pytest.raises(TypeError, match=r"unknown sensor option\(s\) \[1, 'nois_v'\]"):
        gym.make("MagLev-v0", sensor={1: 2, "nois_v": 0.01})
    env = gym.make("MagLev-v0")
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \[1, 'refrence'\]"):
        env.reset(options={1: 2, "refrence": 0.008})


@pytest.mark.parametrize(("command", "argv", "field"), [
    ("train", ["--algo", "sac", "--log-folder=~/runs"], "log_folder"),
    ("train", ["--algo", "sac", "--tensorboard-log=~/tb"], "tensorboard_log"),
    ("train", ["--algo", "sac", "--hyperparams=~/sac.yml"], "hyperparams_file"),
    ("train", ["--algo", "sac", "--trained-agent=~/run/best_model.zip"], "trained_agent"),
    ("leaderboard", ["--out=~/results"], "out"),
    ("leaderboard", ["--log-folder=~/runs"], "log_folder"),
    ("export", ["lqr", "--onnx=~/lqr.onnx"], "onnx"),
    ("export", ["lqr", "--c=~/c"], "c_folder"),
    ("analysis", ["--out=~/analysis"], "out"),
])
def test_path_options_expand_a_tilde_the_shell_leaves(monkeypatch, tmp_path, command: str, argv: list, field: str) -> None:
    """``--out=~/x`` reaches the tool as written (the shell expands a ``~`` only at a word's
    start): read as it is, a folder named ``~`` was made in the current one."""
    monkeypatch.setenv("HOME", str(tmp_path))
    if command == "train":
        import train

        parser = train.build_parser()
    elif command == "leaderboard":
        from agents.leaderboard import build_parser as parser_of
        parser = parser_of()
    elif command == "export":
        from agents.export.__main__ import build_parser as parser_of
        parser = parser_of()
    else:
        from maglev_gym.analysis import _parser
        parser = _parser()
    value = getattr(parser.parse_args(argv), field)
    assert value.startswith(str(tmp_path) + "/") and "~" not in value
