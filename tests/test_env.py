"""MagLev-v0: API conformance, single/batched equivalence, open-loop physics, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym
from maglev_gym import physics
from maglev_gym.envs import (
    Disturbance,
    MagLevEnv,
    MagLevTwoCoilEnv,
    MagLevTwoCoilVectorEnv,
    MagLevVectorEnv,
)

NOMINAL = {"randomize": False, "sensor": {"ideal": True}, "drive": {"ideal": True}}


def test_registration_and_make_without_import() -> None:
    code = (
        "import gymnasium as gym; e = gym.make('maglev_gym:MagLev-v0'); o, _ = e.reset(seed=0);"
        "print(type(e.unwrapped).__name__, o.shape)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["MagLevEnv", "(8,)"]
    spec = gym.spec("MagLev-v0")
    assert spec.entry_point == "maglev_gym.envs:MagLevEnv"
    assert spec.vector_entry_point == "maglev_gym.envs:MagLevVectorEnv"


def test_make_vec_is_native_and_passes_kwargs() -> None:
    venv = gym.make_vec("MagLev-v0", num_envs=5, preset="textbook", max_episode_steps=7)
    assert isinstance(venv, MagLevVectorEnv)
    assert venv.num_envs == 5 and venv.config.preset == "textbook" and venv.max_steps == 7
    obs, info = venv.reset(seed=1)
    assert obs.shape == (5, 8) and obs.dtype == np.float32
    assert info["params"]["m"].shape == (5,)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP


def test_autoreset_mode_given_to_the_members_names_vector_kwargs() -> None:
    """``autoreset_mode`` is the native make_vec's keyword; the sync and async modes pass
    keywords to their members, and the refusal says where their vector env takes it."""
    with pytest.raises(TypeError, match=r"unknown MagLev-v0 keyword argument\(s\) \['autoreset_mode'\].*"
                                        r"vector_kwargs=\{'autoreset_mode': \.\.\.\}"):
        gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode="sync", autoreset_mode="NextStep")
    sync = gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode="sync", vector_kwargs={"autoreset_mode": "NextStep"})
    assert sync.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


def test_gymnasium_check_env() -> None:
    from gymnasium.utils.env_checker import check_env

    check_env(gym.make("MagLev-v0").unwrapped, skip_render_check=True)
    check_env(MagLevEnv(obs_mode="state"), skip_render_check=True)


def test_sb3_check_env() -> None:
    from stable_baselines3.common.env_checker import check_env

    check_env(MagLevEnv(), warn=True)


def _run_pair(seed: int, steps: int, single: type = MagLevEnv, batched: type = MagLevVectorEnv,
              duty: tuple[float, float] = (0.15, 0.65), **kw: object) -> int:
    """Step ``single(**kw)`` and ``batched(1, **kw)`` with the same seed and random duties
    (one per winding) through their autoresets; both must give the same numbers, bit for bit.
    Returns how many episodes ended."""
    env, venv = single(**kw), batched(1, **kw)
    o1, i1 = env.reset(seed=seed)
    o2, i2 = venv.reset(seed=seed)
    np.testing.assert_array_equal(o1, o2[0])
    assert i1["params"]["m"] == float(i2["params"]["m"][0])
    rng = np.random.default_rng(seed)
    episodes = 0
    for _ in range(steps):
        a = rng.uniform(*duty, size=env.action_space.shape).astype(np.float32)
        o1, r1, t1, tr1, inf1 = env.step(a)
        o2, r2, t2, tr2, inf2 = venv.step(a[None])
        assert (t1, tr1, r1, inf1["gap"]) == (bool(t2[0]), bool(tr2[0]), float(r2[0]), float(inf2["gap"][0]))
        if t1 or tr1:
            np.testing.assert_array_equal(o1, inf2["final_obs"][0])
            o1, _ = env.reset()
            episodes += 1
        np.testing.assert_array_equal(o1, o2[0])
    return episodes


@pytest.mark.parametrize(
    "kw",
    [{}, {"preset": "hafner", "drive": {"delay_steps": 1}}, {"reference": {"profile": "steps", "step_seconds": 0.02}},
     {"reference": {"profile": "steps", "step_seconds": 0.05}, "integral_band": 3e-4}],
)
def test_single_and_batched_env_give_the_same_trajectories(kw: dict) -> None:
    assert _run_pair(7, 1500, **kw) >= 3  # the comparison crossed several autoresets


@pytest.mark.parametrize(
    ("single", "batched", "duty", "kw"),
    [(MagLevEnv, MagLevVectorEnv, (0.15, 0.65), {"effects": "all"}),
     (MagLevTwoCoilEnv, MagLevTwoCoilVectorEnv, (0.0, 0.5), {}),
     (MagLevTwoCoilEnv, MagLevTwoCoilVectorEnv, (0.0, 0.5),
      {"effects": ["thermal", "saturation", "drag", "sensor_lag", "ambient_light"]})],
    ids=["one-coil-all-effects", "two-coil", "two-coil-effects"],
)
def test_single_and_batched_env_agree_through_autoresets_with_effects_and_two_coils(single, batched, duty, kw) -> None:
    """Issue 21's "single and batched forms agree step for step", with the effects' states and
    winding 2 carried through terminations and truncations."""
    assert _run_pair(3, 600, single, batched, duty, episode_seconds=0.2, **kw) >= 5


def test_seed_reproduces_and_seeds_differ() -> None:
    def episode(seed: int) -> tuple[list, dict]:
        env = MagLevEnv()
        obs, info = env.reset(seed=seed)
        out = [obs]
        for k in range(200):
            obs, r, term, trunc, _ = env.step(np.array([0.3 + 0.1 * np.sin(k / 9)], dtype=np.float32))
            out.append(obs)
            if term or trunc:
                break
        return out, info

    a, ia = episode(3)
    b, ib = episode(3)
    c, ic = episode(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True)) and len(a) == len(b)
    assert ia["params"] == ib["params"]
    assert ia["params"]["m"] != ic["params"]["m"] and ia["reference"] != ic["reference"]
    # batched members get different parameters
    _, info = MagLevVectorEnv(8).reset(seed=0)
    assert len(set(info["params"]["m"].tolist())) == 8
    assert len(set(info["sensor"]["gain"].tolist())) == 8


def test_randomize_false_gives_the_nominal_plant() -> None:
    env = MagLevEnv(randomize=False)
    _, info = env.reset(seed=0)
    assert info["params"] == physics.preset("mls").as_dict()
    assert info["reference"] == pytest.approx(0.008)
    assert info["state"][0] == pytest.approx(0.008)


def _hold(env: MagLevEnv, w: float, steps: int) -> tuple[int, dict, bool]:
    info: dict = {}
    for k in range(steps):
        _, _, term, trunc, info = env.step(np.array([w], dtype=np.float32))
        if term or trunc:
            return k + 1, info, term
    return steps, info, False


@pytest.mark.parametrize("preset", physics.preset_names())
def test_open_loop_physics(preset: str) -> None:
    p = physics.preset(preset)
    env = MagLevEnv(preset=preset, **NOMINAL)
    env.reset(seed=0)
    n, info, term = _hold(env, 0.0, 2000)
    assert term and info["gap"] == pytest.approx(p.z_max)  # fell to the end of travel
    env.reset(seed=0)
    n, info, term = _hold(env, 1.0, 2000)
    assert term and info["gap"] == 0.0  # pulled to the magnet
    env.reset(seed=0)
    eq = physics.equilibrium(p, gap=float(p.z_nominal))
    n, info, term = _hold(env, eq.duty, 100)
    assert not term and abs(info["gap"] - p.z_nominal) < 1e-4 * p.z_max / 0.02
    n, info, term = _hold(env, eq.duty, 3000)
    assert term  # the instability shows in the end


def test_bad_actions_raise_value_error_naming_the_value() -> None:
    env = MagLevEnv()
    env.reset(seed=0)
    for bad, text in [
        (np.array([np.nan], dtype=np.float32), "nan"),
        (np.array([np.inf]), "inf"),
        (np.array([0.1, 0.2]), "(2,)"),
        (np.zeros((1, 1)), "(1, 1)"),
        ([[0.1], [0.2, 0.3]], "[[0.1], [0.2, 0.3]]"),
    ]:
        with pytest.raises(ValueError, match="action") as exc:
            env.step(bad)
        assert text in str(exc.value)
    # what numpy would turn into a duty: a string, a bool, a complex number, an object
    two = gym.make("MagLevTwoCoil-v0").unwrapped
    two.reset(seed=0)
    for e, bad in [(env, "x"), (env, ["0.5"]), (env, [True]), (env, np.array([0.2 + 5j])), (env, None),
                   (two, ["0.5", "0.5"]), (two, [True, False])]:
        with pytest.raises(TypeError, match="action must hold real numbers"):
            e.step(bad)
    assert np.isfinite(env.step([1])[1])  # integers are real numbers
    venv = MagLevVectorEnv(3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="nan"):
        venv.step(np.array([[0.1], [np.nan], [0.2]]))
    with pytest.raises(ValueError, match=r"\(3, 1\)"):
        venv.step(np.zeros((2, 1)))
    for bad in (np.array(["0.5", "0.7", "0.1"]), [True, False, True]):
        with pytest.raises(TypeError, match="actions must hold real numbers"):
            venv.step(bad)
    # out-of-range values are clipped, like Pendulum
    _, _, _, _, info = env.step(np.array([7.0], dtype=np.float32))
    assert info["duty"] == 1.0


def test_unknown_keyword_preset_and_option_list_the_valid_ones() -> None:
    with pytest.raises(TypeError, match="valid:.*preset.*control_period"):
        MagLevEnv(presett="mls")
    with pytest.raises(ValueError, match="valid presets.*mls.*textbook"):
        MagLevEnv(preset="nope")
    with pytest.raises(TypeError, match="valid:.*adc_bits"):
        MagLevEnv(sensor={"bits": 3})
    with pytest.raises(ValueError, match="obs_mode"):
        gym.make_vec("MagLev-v0", num_envs=2, obs_mode="pixels")
    # each weight by its name (a preset file's env section can set the others)
    with pytest.raises(ValueError, match=r"reward weights error_weight=0.9, fine_weight=0.4, chatter_weight=0.1 sum to 1.4; "
                                         r"allowed: each >= 0, summing to <= 1"):
        MagLevEnv(reward={"error_weight": 0.9})
    with pytest.raises(ValueError, match="valid: \\['reference', 'state', 'start_gap'\\]"):
        MagLevEnv().reset(seed=0, options={"gap": 0.01})


def test_reset_options_fix_reference_and_state() -> None:
    env = MagLevEnv()
    obs, info = env.reset(seed=0, options={"reference": 0.011})
    assert info["reference"] == 0.011
    assert env.decode_obs(obs)["reference"] == pytest.approx(0.011, rel=1e-6)
    _, info = env.reset(seed=0, options={"reference": 0.009, "state": [0.0095, 0.0, 1.0]})
    assert info["state"].dtype == np.float64 and info["state"].tolist() == [0.0095, 0.0, 1.0]
    # the sync vector env stacks the single env's rows as the native env gives them: (N, 3)
    sync = gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode="sync")
    assert sync.reset(seed=0)[1]["state"].shape == (2, 3)
    native = gym.make_vec("MagLev-v0", num_envs=2)
    # member 0 of each: the same seed's first episode (the sync env seeds its member k with seed + k)
    np.testing.assert_array_equal(native.reset(seed=0)[1]["state"][0], sync.reset(seed=0)[1]["state"][0])
    venv = MagLevVectorEnv(3, obs_mode="state")
    x = np.array([[0.006, 0.0, 0.8], [0.007, 0.1, 0.9], [0.008, -0.1, 1.0]])  # a row (z, v, i) per member
    obs, info = venv.reset(seed=0, options={"reference": np.array([0.006, 0.007, 0.008]), "state": x})
    d = venv.decode_obs(obs)
    np.testing.assert_allclose(d["gap"], x[:, 0], rtol=1e-6)
    np.testing.assert_allclose(d["velocity"], x[:, 1], atol=1e-6)
    np.testing.assert_array_equal(info["state"], x)  # the reset info's rows are the members' too
    with pytest.raises(ValueError, match=r"reset option state must have shape \(3,\) or \(3, 3\) \(a row per member\)"):
        MagLevVectorEnv(3).reset(seed=0, options={"state": x[:2]})
    np.testing.assert_allclose(d["reference"], [0.006, 0.007, 0.008], rtol=1e-6)


def test_decode_obs_and_sensor_model() -> None:
    env = MagLevEnv(sensor={"ideal": True})
    obs, info = env.reset(seed=2)
    d = env.decode_obs(obs)
    assert d["gap_measured"] == pytest.approx(info["state"][0], rel=1e-5)
    assert d["reference"] == pytest.approx(info["reference"], rel=1e-6)
    assert d["current"] == pytest.approx(info["state"][2], rel=1e-5)
    s = env.sensor
    z = np.linspace(0.0, 0.02, 11)
    v = s.voltage(z)
    assert np.all(np.diff(v) < 0) and v[0] == pytest.approx(8.97, abs=0.01)
    np.testing.assert_allclose(s.invert(v), z, atol=1e-12)
    assert s.invert(20.0) == pytest.approx(0.0, abs=1e-12) and s.invert(-20.0) == pytest.approx(0.02)
    assert isinstance(s.voltage(0.01), float)


@pytest.mark.parametrize("batched", [False, True])
def test_sensor_error_component_is_the_gap_error_in_mm(batched: bool) -> None:
    """obs[7] (sensor_error): (V_nom(r) - V) s / (A 1 mm), clipped to +-1; near the curve's
    centre (10.25 mm on mls) about (z - r) / 1 mm; saturated for errors beyond ~1 mm."""
    r = 0.0102
    z = np.array([0.0102, 0.0104, 0.0098, 0.0125, 0.0080])
    env = MagLevVectorEnv(5, sensor={"ideal": True}) if batched else MagLevEnv(sensor={"ideal": True})
    got = []
    for zk in z:
        obs, _ = env.reset(seed=0, options={"reference": r, "state": [float(zk), 0.0, 0.8]})
        got.append(float(np.asarray(obs).reshape(-1, 8)[0, 7]))
    np.testing.assert_allclose(got[:3], (z[:3] - r) / 1e-3, atol=0.02)
    assert got[3] == 1.0 and got[4] == -1.0
    env.reset(seed=0, options={"reference": r, "state": [0.0102, 0.0, 0.8]})
    obs = env.step(np.full((5, 1) if batched else (1,), 0.5, dtype=np.float32))[0]
    d = env.decode_obs(obs)
    expected = np.clip((env.sensor.voltage(r) - d["sensor_voltage"]) * env.sensor.s / (env.sensor.A * 1e-3), -1, 1)
    np.testing.assert_allclose(d["sensor_error"], expected, atol=1e-6)


@pytest.mark.parametrize("batched", [False, True])
def test_integral_band_holds_the_integral_outside_the_band(batched: bool) -> None:
    """integral_band (a gap error [m]): obs[6] integrates the sensor-space error only while it is
    inside the band's voltage at the curve's centre, and holds outside it; None integrates always."""
    r = 0.0102
    z = [0.0102 + 1e-4, 0.0102 + 2e-3]  # 0.1 mm: inside a 0.3 mm band; 2 mm: outside

    def integral_after_one_step(**kw):
        out = []
        for zk in z:
            env = MagLevVectorEnv(1, sensor={"ideal": True}, **kw) if batched else MagLevEnv(sensor={"ideal": True}, **kw)
            env.reset(seed=0, options={"reference": r, "state": [zk, 0.0, 0.8]})
            obs = env.step(np.full((1, 1) if batched else (1,), 0.4, dtype=np.float32))[0]
            out.append(float(np.asarray(obs).reshape(-1, 8)[0, 6]))
        return out

    free = integral_after_one_step()
    banded = integral_after_one_step(integral_band=3e-4)
    assert free[1] < free[0] < 0.0  # gap above the reference: V < V_nom(r), the integral goes negative
    assert banded[0] == pytest.approx(free[0], rel=1e-12)  # inside: the same integral
    assert banded[1] == 0.0  # outside: held at its start value
    for bad in (0.0, -1e-4, float("nan")):
        with pytest.raises(ValueError, match="integral_band"):
            MagLevEnv(integral_band=bad)
    with pytest.raises(TypeError, match="integral_band.*'0.3 mm'"):
        MagLevEnv(integral_band="0.3 mm")


def test_reward_is_bounded_and_prefers_holding() -> None:
    venv = MagLevVectorEnv(64, preset="mls")
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        _, r, *_ = venv.step(rng.uniform(0, 1, (64, 1)))
        assert np.all((r >= 0.0) & (r <= 1.0))
    env = MagLevEnv(**NOMINAL)
    env.reset(seed=0)
    eq = physics.equilibrium(env.params, gap=0.008)
    _, r, *_ = env.step(np.array([eq.duty], dtype=np.float32))
    assert r == pytest.approx(1.0, abs=1e-6)


def test_same_step_autoreset_and_truncation() -> None:
    venv = MagLevVectorEnv(4, max_episode_steps=5)
    obs, _ = venv.reset(seed=0)
    for _ in range(5):
        obs, r, term, trunc, info = venv.step(np.full((4, 1), 0.35))
    assert trunc.all() and "final_obs" in info and info["_final_obs"].all()
    assert info["final_info"]["gap"].shape == (4,)
    assert not np.array_equal(obs, info["final_obs"])
    assert np.all(obs[:, 6] == 0.0)  # reset observation: integral restarted
    env = MagLevEnv(episode_seconds=0.01)
    env.reset(seed=0)
    eq = physics.equilibrium(env.params, gap=0.008).duty
    flags = [env.step(np.array([eq], dtype=np.float32))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def test_disturbances_and_reference_steps() -> None:
    base = MagLevEnv(**NOMINAL)
    push = MagLevEnv(**NOMINAL, disturbances=[Disturbance("force", 0.2, 0.0, 0.01)])
    heavy = MagLevEnv(**NOMINAL, disturbances=[Disturbance("mass", 1.5, 0.004)])
    eq = physics.equilibrium(base.params, gap=0.008).duty
    gaps = []
    for env in (base, push, heavy):
        env.reset(seed=0)
        gaps.append(_hold(env, eq, 10)[1]["gap"])
    assert gaps[1] > gaps[0] + 1e-6 and gaps[2] > gaps[0] + 1e-7
    with pytest.raises(ValueError, match="valid kinds"):
        Disturbance("wind", 1.0)
    env = MagLevEnv(reference={"profile": "steps", "step_seconds": 0.01})
    env.reset(seed=0)
    refs = {round(env.step(np.array([0.35], dtype=np.float32))[4]["reference"], 9) for _ in range(12)}
    assert len(refs) >= 2
    assert maglev_gym.envs.MagLevEnv is MagLevEnv


def test_effect_spec_from_the_spec_json() -> None:
    """An env made with ``effects=EffectSpec(...)`` (an env's resolved ``config.effects``) is
    rebuilt from its spec's JSON, which writes the spec as a dict of its fields."""
    from gymnasium.envs.registration import EnvSpec

    effects = MagLevEnv(effects={"thermal": {"start_temperature": 60.0}, "eddy": None}).config.effects
    made = gym.make("MagLev-v0", effects=effects)
    again = gym.make(EnvSpec.from_json(made.spec.to_json()))
    assert again.unwrapped.config.effects == effects
    steps = [[env.reset(seed=4)[0], env.step(np.array([0.4], dtype=np.float32))[0]] for env in (made, again)]
    np.testing.assert_array_equal(steps[0], steps[1])
    with pytest.raises(ValueError, match=r"overrides effect\(s\) \['thermal'\] that names \['eddy'\] leaves off"):
        MagLevEnv(effects={"names": ["eddy"], "overrides": {"thermal": {"start_temperature": 60.0}}})


def test_a_preset_file_given_as_a_path_is_rebuilt_from_the_spec_json() -> None:
    """``preset=pathlib.Path("rig.yaml")`` makes the env its string does, in both envs; the spec
    keeps the string, so that its JSON is written (a Path is no JSON) and makes the same env.
    A Path not ending in .yaml names no preset file, as its string does not."""
    from gymnasium.envs.registration import EnvSpec

    rig = Path(__file__).parents[1] / "data" / "uaq-levitador" / "rig.yaml"
    made = gym.make("MagLev-v0", preset=rig)
    assert made.spec.kwargs["preset"] == str(rig)
    again = gym.make(EnvSpec.from_json(made.spec.to_json()))
    np.testing.assert_array_equal(made.reset(seed=2)[0], again.reset(seed=2)[0])
    batched = gym.make_vec("MagLev-v0", num_envs=2, preset=rig)
    assert json.loads(batched.spec.to_json())["kwargs"]["preset"] == str(rig)
    with pytest.raises(ValueError, match=r"unknown preset PosixPath\('rig.txt'\)|unknown preset WindowsPath"):
        MagLevEnv(preset=Path("rig.txt"))


def test_disturbances_from_the_spec_json() -> None:
    """An env with disturbances is rebuilt from its spec's JSON (which writes them as dicts)."""
    from gymnasium.envs.registration import EnvSpec

    table = [Disturbance("force", 0.2, 0.0, 0.01), Disturbance("mass", 1.5, 0.004)]
    made = gym.make("MagLev-v0", **NOMINAL, disturbances=table)
    again = gym.make(EnvSpec.from_json(made.spec.to_json()))
    assert again.unwrapped.config.disturbances == tuple(table)
    eq = physics.equilibrium(made.unwrapped.params, gap=0.008).duty
    gaps = []
    for env in (made, again):
        env.reset(seed=0)
        gaps.append(_hold(env, eq, 10)[1]["gap"])
    assert gaps[0] == gaps[1]


def test_disturbances_of_numpy_scalars_are_rebuilt_from_the_spec_json() -> None:
    """A Disturbance of numpy scalars (``np.float32`` from an array) is accepted; it kept them,
    so the spec's JSON raised ``TypeError: Object of type float32 is not JSON serializable``. It
    keeps plain floats (the float32's value), and the env is rebuilt from its spec."""
    from gymnasium.envs.registration import EnvSpec

    d = Disturbance("force", np.float32(0.2), np.int64(0), np.float64(0.01))
    assert all(type(getattr(d, f)) is float for f in ("value", "t_start", "t_end")) and d.value == float(np.float32(0.2))
    assert type(Disturbance("mass", 1.5, 0.004, np.float64(np.inf)).t_end) is float
    made = gym.make("MagLev-v0", **NOMINAL, disturbances=[d])
    again = gym.make(EnvSpec.from_json(made.spec.to_json()))
    assert again.unwrapped.config.disturbances == (d,)


def test_rendering_rgb_array_and_human(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = MagLevEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (500, 400, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.step(np.array([1.0], dtype=np.float32))
    assert not np.array_equal(env.render(), frame)  # the duty bar moved
    env.close()
    slow = MagLevEnv(control_period=0.01)
    assert slow.metadata["render_fps"] == 100 and MagLevEnv.metadata["render_fps"] == 500  # the class's: the default's
    human = gym.make("MagLev-v0", render_mode="human")
    human.reset(seed=0)
    human.step(np.array([0.3], dtype=np.float32))
    human.close()
    venv = MagLevVectorEnv(2, render_mode="rgb_array", randomize=False, reference=0.008)
    venv.reset(seed=0, options={"state": [[0.006, 0.0, 1.0], [0.012, 0.0, 1.0]]})
    frames = venv.render()  # one per member, as Gymnasium's vector wrappers (HumanRendering, RecordVideo) take them
    assert isinstance(frames, tuple) and len(frames) == 2 and all(f.shape == (500, 400, 3) for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # each member's own ball
    # at the end of travel the ball rests on the stop inside the frame; two coils: a bar pair each
    env = MagLevEnv(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(100):
        if env.step(np.zeros(1, np.float32))[2]:
            break
    assert (env.render()[492:] == 245).all()  # the background below the stop: nothing cut off
    from maglev_gym.envs import MagLevTwoCoilEnv

    two = MagLevTwoCoilEnv(render_mode="rgb_array")
    two.reset(seed=0)
    low = two.render()
    two.step(np.array([0.0, 1.0], np.float32))
    high = two.render()
    assert not np.array_equal(low[:, 355:], high[:, 355:])  # the control winding's duty bar


def test_human_window_keeps_real_time_at_a_slow_control_period(monkeypatch: pytest.MonkeyPatch) -> None:
    """The window drew at HUMAN_FPS whatever the control period: at 50 ms (every step drawn)
    it ran 2.5 times faster than the simulated time, at 1 s fifty times."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    for period, fps in ((0.002, 50.0), (0.003, 1 / 0.021), (0.05, 20.0), (1.0, 1.0)):
        env = MagLevEnv(render_mode="human", control_period=period)
        env.reset(seed=0)
        # each drawn frame shows frame_skip steps: its wait is their simulated time
        assert env._renderer.fps == pytest.approx(fps) == pytest.approx(1 / (env._frame_skip * period))
        env.close()


def test_episode_pool_refills_alike_in_single_and_batched_env() -> None:
    # 2-step episodes: 300 resets cross the 256-episode pool block (and a noise block)
    kw = {"max_episode_steps": 2}
    env, venv = MagLevEnv(**kw), MagLevVectorEnv(1, **kw)
    o1, _ = env.reset(seed=11)
    o2, _ = venv.reset(seed=11)
    np.testing.assert_array_equal(o1, o2[0])
    params = set()
    for k in range(1100):
        a = np.array([0.2 + 0.3 * ((k * 7) % 10) / 10], dtype=np.float32)
        o1, r1, t1, tr1, i1 = env.step(a)
        o2, r2, t2, tr2, i2 = venv.step(a[None])
        assert i1["gap"] == pytest.approx(float(i2["gap"][0]), rel=1e-9, abs=1e-15)
        if t1 or tr1:
            o1, info = env.reset()
            params.add(info["params"]["m"])
        np.testing.assert_allclose(o1, o2[0], rtol=1e-6, atol=1e-6)
    assert len(params) > 500  # every episode its own plant, across pool refills


def test_seed_reproduces_after_the_pool_was_used() -> None:
    env = MagLevEnv()
    fresh = MagLevEnv().reset(seed=5)
    env.reset(seed=1)
    for _ in range(10):
        env.reset()
    again = env.reset(seed=5)
    np.testing.assert_array_equal(fresh[0], again[0])
    assert fresh[1]["params"] == again[1]["params"] and fresh[1]["sensor"] == again[1]["sensor"]
    venv = MagLevVectorEnv(300)  # above the 256 block: the pool draws num_envs per call
    o1, i1 = venv.reset(seed=2)
    for _ in range(60):
        venv.step(np.full((300, 1), 0.9))  # everyone hits the magnet and restarts
    o2, i2 = venv.reset(seed=2)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["params"]["m"], i2["params"]["m"])


def test_batched_reset_info_is_not_changed_by_autoresets() -> None:
    venv = MagLevVectorEnv(8, max_episode_steps=3)
    _, info = venv.reset(seed=0)
    m = info["params"]["m"].copy()
    gain = info["sensor"]["gain"].copy()
    for _ in range(7):
        venv.step(np.full((8, 1), 0.35))
    np.testing.assert_array_equal(info["params"]["m"], m)
    np.testing.assert_array_equal(info["sensor"]["gain"], gain)
    assert not np.array_equal(venv.sampled_params.m, m)  # the members did restart


def test_plant_params_pickle_after_simulation() -> None:
    import pickle

    for name in physics.preset_names():
        p = physics.preset(name)
        x = np.array([float(p.z_nominal), 0.0, 0.5])
        before = physics.rk4_step(p, x, 1.0, 0.002)
        q = pickle.loads(pickle.dumps(p))
        assert q == p
        np.testing.assert_array_equal(physics.rk4_step(q, x, 1.0, 0.002), before)


@pytest.mark.parametrize("batched", [False, True])
def test_env_pickles_mid_episode_and_continues_identically(batched: bool) -> None:
    """A pickled env (its member records, episode pool and generator) continues step for step."""
    import pickle

    env = MagLevVectorEnv(3) if batched else MagLevEnv()
    env.reset(seed=5)
    a = np.full((3, 1) if batched else (1,), 0.35, dtype=np.float32)
    for _ in range(10):
        env.step(a)
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = copy.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)


def test_autoreset_takes_every_episode_in_order_when_the_pool_runs_out() -> None:
    # a pool of 4 episodes a draw for 6 members, whose episodes all end together every 7 steps:
    # the compiled autoreset runs out part way, the env refills and the rest restart
    venv = MagLevVectorEnv(6, max_episode_steps=7)
    venv._pool.block = venv._pool.refill = 4
    drawn: list[int] = []
    draw = venv._pool._draw

    def logged(rng: np.random.Generator, n: int, into: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        episodes, refs = draw(rng, n, into=into)
        drawn.extend(episodes["seed"].tolist())
        return episodes, refs

    venv._pool._draw = logged
    venv.reset(seed=1)
    taken = venv._members["episode"]["seed"].tolist()
    rng = np.random.default_rng(0)
    for _ in range(60):
        obs, _, term, trunc, info = venv.step(rng.uniform(0.2, 0.6, (6, 1)))
        done = term | trunc
        taken += venv._members["episode"]["seed"][done].tolist()
        assert np.isfinite(obs).all()
        if done.any():
            assert np.isfinite(info["final_obs"]).all()
            assert np.all(obs[done, 6] == 0.0)  # every finished member restarted: its integral is 0
    assert len(taken) >= 6 + 6 * 8  # at least the time-limit resets, across many refills
    assert taken == drawn[: len(taken)]  # each drawn episode once, in draw and member order


def test_single_and_batched_env_agree_when_the_pool_runs_out() -> None:
    env, venv = MagLevEnv(max_episode_steps=6), MagLevVectorEnv(1, max_episode_steps=6)
    for pool in (env._pool, venv._pool):
        pool.block = pool.refill = 3  # a refill every third episode
    o1, _ = env.reset(seed=4)
    o2, _ = venv.reset(seed=4)
    rng = np.random.default_rng(2)
    for _ in range(40):
        a = rng.uniform(0.2, 0.6, size=(1,)).astype(np.float32)
        o1, r1, t1, tr1, _ = env.step(a)
        o2, r2, t2, tr2, _ = venv.step(a[None])
        assert (t1, tr1, r1) == (bool(t2[0]), bool(tr2[0]), float(r2[0]))
        if t1 or tr1:
            o1, _ = env.reset()
        np.testing.assert_array_equal(o1, o2[0])


def test_a_long_steps_profile_draws_its_episodes_in_smaller_blocks():
    """A block of episodes holds at most BLOCK_REFERENCES reference values: 4096 episodes of
    10 000 segments took 0.9 GB and 2.5 s a refill."""
    from maglev_gym.envs.core import BLOCK_REFERENCES

    env = MagLevEnv(episode_seconds=600, reference={"profile": "steps", "step_seconds": 0.06})
    assert env.segments == 10_000 and env._pool.refill * env.segments <= BLOCK_REFERENCES
    assert MagLevEnv()._pool.refill == 4096 and MagLevVectorEnv(3, reference={"profile": "steps"})._pool.block == 256


def test_the_first_period_under_a_delay_applies_a_pwm_level():
    """The start's duty is the PWM level nearest the holding duty: under a one-period delay
    it is what the first period applies (it was the exact holding duty, 348.33 of 1023 levels)."""
    env = MagLevEnv(randomize=False, drive={"delay_steps": 1})
    obs, _ = env.reset(seed=3)
    duty = env.step(np.array([0.3], np.float32))[4]["duty"]
    assert duty * 1023 == pytest.approx(round(duty * 1023), abs=1e-9)
    assert env.decode_obs(obs)["prev_duty"] == pytest.approx(duty, abs=1e-6)


def test_the_chatter_term_counts_duty_changes_per_the_drives_range():
    """A bipolar drive's duty spans 2: a full reversal costs the chatter weight once, as full
    duty to none on a unipolar drive (it cost twice and the reward clamped at 0 hid it)."""
    env = MagLevEnv(preset="hafner", randomize=False, drive={"bipolar": True})
    env.reset(seed=0, options={"reference": 0.006, "state": (0.0065, 0.0, 1.0)})
    es, fs = 0.002 * env.z_max / 0.020, 0.0005 * env.z_max / 0.020
    previous = env.step(np.array([1.0], np.float32))[4]["duty"]
    for action in (-1.0, 1.0, -1.0):
        _, reward, _, _, info = env.step(np.array([action], np.float32))
        e = info["gap"] - info["reference"]
        expected = 1 - 0.5 * min((e / es) ** 2, 1) - 0.4 * (1 - np.exp(-((e / fs) ** 2))) - 0.1 * abs(info["duty"] - previous) / 2
        assert reward == pytest.approx(expected, abs=1e-9) and expected > 0
        previous = info["duty"]


def test_under_a_delay_the_chatter_term_is_the_commands_the_next_steps_info_applies():
    """``drive={"delay_steps": 1}``: the reward's ``|w_k - w_(k-1)|`` is of the commanded
    (PWM-rounded) duties, the observation's ``prev_duty``, which the step info's applied
    ``duty`` reports a period later (as the Rewards section documents)."""
    env = MagLevEnv(randomize=False, drive={"delay_steps": 1})
    obs, _ = env.reset(seed=0)
    previous = env.decode_obs(obs)["prev_duty"]
    steps = [env.step(np.array([a], np.float32)) for a in (0.2, 0.5, 0.3, 0.4)]
    for k, (obs, reward, _, _, info) in enumerate(steps[:-1]):
        command = env.decode_obs(obs)["prev_duty"]
        assert steps[k + 1][4]["duty"] == pytest.approx(command, abs=1e-6)
        e = info["gap"] - info["reference"]
        expected = 1 - 0.5 * min((e / 0.002) ** 2, 1) - 0.4 * (1 - np.exp(-((e / 0.0005) ** 2))) - 0.1 * abs(command - previous)
        assert reward == pytest.approx(expected, abs=1e-6) and abs(command - previous) > 0.05
        previous = command


def test_plant_state_names_the_true_state_the_step_reached():
    """``plant_state``: the physics API's state names, the values the step info reports, with
    the effects' states (the winding temperature had no public reader)."""
    import gymnasium as gym
    import pytest

    from maglev_gym.envs import MagLevEnv, MagLevVectorEnv

    env = MagLevEnv(effects=["thermal", "eddy"])
    with pytest.raises(gym.error.ResetNeeded):
        _ = env.plant_state
    _, info = env.reset(seed=0)
    start = env.plant_state
    assert tuple(start) == ("z", "v", "i", "i_e", "T") and start["i_e"] == 0.0
    assert [start["z"], start["v"], start["i"]] == info["state"].tolist() and start["T"] == info["effects"]["start_temperature"]
    for _ in range(20):
        _, _, _, _, step_info = env.step(np.array([0.9], np.float32))
    now = env.plant_state
    assert (now["z"], now["v"], now["i"]) == (step_info["gap"], step_info["velocity"], step_info["current"])
    assert now["T"] > start["T"] and now["i_e"] != 0.0  # the winding warms, the eddy loop carries current
    default = MagLevEnv()
    default.reset(seed=0)
    assert tuple(default.plant_state) == ("z", "v", "i")
    batch = MagLevVectorEnv(3, effects=["thermal"])
    batch.reset(seed=0)
    assert {k: v.shape for k, v in batch.plant_state.items()} == {"z": (3,), "v": (3,), "i": (3,), "T": (3,)}
    two = gym.make("MagLevTwoCoil-v0").unwrapped
    two.reset(seed=0)
    assert tuple(two.plant_state) == ("z", "v", "i", "i2")


@pytest.mark.parametrize("kind, kwargs", [
    (MagLevEnv, {}),
    (MagLevEnv, {"effects": ["thermal", "eddy", "saturation", "drag"]}),
    (MagLevTwoCoilEnv, {}),
    (MagLevVectorEnv, {"effects": ["thermal", "power_stage"], "drive": {"delay_steps": 1}}),
])
def test_the_physics_api_reproduces_a_randomised_episode_from_sampled_params(kind, kwargs) -> None:
    """docs/architecture.md's recipe for a model-based learner: ``physics.rk4_step`` on the
    episode's plant ``env.sampled_params`` with the applied duty's volts and the env's
    sub-steps gives the next ``plant_state`` bit for bit, the plant randomised (the default)
    and its effects drawn. The recipe named ``env.params``, the nominal plant a randomised
    episode does not run (metres off within 20 steps), and the single env had no
    ``sampled_params`` to name instead."""
    env = kind(4, **kwargs) if kind is MagLevVectorEnv else kind(**kwargs)
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        _ = env.sampled_params
    env.reset(seed=3)
    p = env.sampled_params
    assert p.batch_size == (4 if kind is MagLevVectorEnv else None)
    assert not np.array_equal(p.m, env.params.m)  # randomised: not the nominal plant
    names = physics.state_names(env.params, env.effects.plant)
    x = np.array([env.plant_state[k] for k in names])
    for k in range(15):
        p = env.sampled_params
        info = env.step(np.full(env.action_space.shape, 0.3 + 0.01 * k, np.float32))[4]
        duties = [info["duty"], info["duty2"]] if kind is MagLevTwoCoilEnv else info["duty"]
        u = np.array([p.coil_voltage(w) for w in duties]) if kind is MagLevTwoCoilEnv else p.coil_voltage(duties)
        np.testing.assert_array_equal(u, [info["voltage"], info["voltage2"]] if kind is MagLevTwoCoilEnv else info["voltage"])
        x = physics.rk4_step(p, x, u, env.dt, env.substeps, effects=env.effects.plant)
        np.testing.assert_array_equal(x, [env.plant_state[k] for k in names])


def test_a_reference_segment_lasts_its_periods_and_info_names_the_rewarded_reference() -> None:
    """A "steps" profile of 10 ms segments at dt 2 ms: the first five periods are rewarded
    against the first reference and info["reference"] reports that one (not the next
    segment's, which the observation already shows at the fifth step); the sixth period is
    the first of the second segment."""
    env = MagLevEnv(reference={"profile": "steps", "step_seconds": 0.01}, randomize=False)
    obs, _ = env.reset(seed=0)
    assert env.dt == pytest.approx(0.002)
    r0 = env.decode_obs(obs)["reference"]
    refs, rewards, gaps = [], [], []
    for _ in range(8):
        obs, rew, _, _, info = env.step(np.array([0.35], np.float32))
        refs.append(info["reference"])
        rewards.append(rew)
        gaps.append(info["gap"])
    assert refs[0] == pytest.approx(r0, rel=1e-6)
    assert refs[:5] == [refs[0]] * 5 and refs[5] != refs[4]
    # the reward of the fifth period is the first reference's: rebuilding the env with that
    # reference held fixed gives the same reward
    fixed = MagLevEnv(reference=float(refs[0]), randomize=False)
    fixed.reset(seed=0)
    same = [fixed.step(np.array([0.35], np.float32))[1] for _ in range(5)]
    assert rewards[4] == pytest.approx(same[4], rel=1e-9, abs=1e-12)


def _push_gaps(windows, steps):
    """Gaps of a nominal env held at its 8 mm equilibrium duty, one run per force window."""
    kw = dict(randomize=False, reference=0.008)
    w = None
    out = []
    for win in windows:
        env = MagLevEnv(**kw, disturbances=[Disturbance("force", 0.2, *win)] if win else [])
        if w is None:
            w = np.array([physics.equilibrium(env.params, gap=0.008).duty], np.float32)
        env.reset(seed=0)
        out.append(np.array([env.step(w)[4]["gap"] for _ in range(steps)]))
    return out


def test_a_force_pulse_acts_over_exactly_the_periods_inside_its_window() -> None:
    """A force on [10 ms, 20 ms) at dt 2 ms pushes periods 5..9 (period k starts at k dt): the
    gap first departs from the unpushed run at step 5, and a pulse on [10 ms, 30 ms) first
    departs from it at step 10 (the shorter one has ended)."""
    base, short, long_ = _push_gaps([None, (0.01, 0.02), (0.01, 0.03)], 14)
    assert int(np.argmax(short != base)) == 5 and np.all(short[:5] == base[:5])
    assert int(np.argmax(long_ != short)) == 10 and np.all(long_[:10] == short[:10])


def test_a_disturbance_window_hours_into_an_episode_opens_on_the_period_it_names() -> None:
    """At a 0.6 ms period, period 27307000 starts at 16384.2 s, which its ``t dt`` rounds to
    16384.199999999997 (more than 1e-12 s below): a force pulse and a mass change from 16384.2 s
    act from that period on, not from the next, and the pulse ends on the period its end names."""
    from maglev_gym.envs.task import disturbance

    dt, k = 0.0006, 27307000
    assert k * dt < 16384.2 - 1e-12  # the rounding this is about
    pulse = np.array([[0.0, 0.1, 16384.2, 16384.8]])  # (kind, value, t_start, t_end): 1000 periods
    assert disturbance(k * dt, dt, pulse)[0] == 0.1 and disturbance((k - 1) * dt, dt, pulse)[0] == 0.0
    assert disturbance((k + 999) * dt, dt, pulse)[0] == 0.1 and disturbance((k + 1000) * dt, dt, pulse)[0] == 0.0
    mass = np.array([[1.0, 1.5, 16384.2, np.inf]])
    assert disturbance(k * dt, dt, mass)[1] == 1.5 and disturbance((k - 1) * dt, dt, mass)[1] == 1.0


def test_a_force_pulse_keeps_its_impulse_at_a_period_longer_than_it() -> None:
    """A 20 ms push on [10 ms, 30 ms) at a 30 ms or 40 ms period (no period starts inside it):
    the ball, falling with the coil off (no magnetic force, mls has no friction), gains the
    impulse over the mass, ``F 20 ms / m``, in velocity, as at 2 ms, instead of nothing."""
    from maglev_gym import physics
    from maglev_gym.envs import Disturbance

    p = physics.preset("mls")
    assert float(p.b) == 0.0
    push = 0.5 * float(p.m * p.g)
    for dt in (0.002, 0.03, 0.04):
        v = []
        for table in ([], [Disturbance(kind="force", value=push, t_start=0.01, t_end=0.03)]):
            env = MagLevEnv(control_period=dt, randomize=False, sensor={"ideal": True}, drive={"ideal": True},
                            disturbances=table)
            env.reset(seed=0, options={"state": [0.0005, 0.0, 0.0]})
            for _ in range(round(0.04 / dt) if dt < 0.03 else 1):  # past the push
                info = env.step(np.array([0.0], np.float32))[4]
            v.append(info["velocity"])
        assert v[1] - v[0] == pytest.approx(push * 0.02 / float(p.m), rel=1e-9), dt


def test_the_error_integral_saturates_at_one() -> None:
    """integral_time=1 ms and a sustained 2 mm error: the observation's integral slot stops
    at -1 and the observation stays inside observation_space."""
    env = MagLevEnv(randomize=False, reference=0.008, integral_time=0.001)
    env.reset(seed=0, options={"state": [0.010, 0.0, 0.8]})
    obs = [env.step(np.array([0.5], np.float32))[0] for _ in range(20)]
    ints = [env.decode_obs(o)["error_integral"] for o in obs]
    assert min(ints) == -1.0 and max(map(abs, ints)) <= 1.0
    assert all(env.observation_space.contains(o) for o in obs)


def test_one_step_of_the_integral_is_dt_over_integral_time_in_v_range_units() -> None:
    """From 0, one step adds ``dt / (integral_time v_range) (V - V_ref)`` to the integral slot
    (the documented scaling: a full-range error integrates to 1 in integral_time / 2)."""
    env = MagLevEnv(randomize=False, reference=0.008, sensor={"ideal": True})
    env.reset(seed=0, options={"state": [0.0082, 0.0, 0.8]})
    d = env.decode_obs(env.step(np.array([0.3], np.float32))[0])
    c = env.observation_constants()
    expected = env.dt / (env.config.integral_time * c["v_range"]) * (d["sensor_voltage"] - d["reference_voltage"])
    assert expected != 0.0
    assert d["error_integral"] == pytest.approx(expected, rel=1e-4)


def test_prev_sensor_voltage_is_the_last_steps_reading() -> None:
    """The observation's prev_sensor_voltage slot is the previous step's sensor_voltage (a
    noisy randomised env, where consecutive readings differ)."""
    env = MagLevEnv()
    env.reset(seed=0)
    d = [env.decode_obs(env.step(np.array([0.5], np.float32))[0]) for _ in range(4)]
    for a, b in zip(d[:-1], d[1:], strict=True):
        assert b["prev_sensor_voltage"] == a["sensor_voltage"]
        assert b["prev_sensor_voltage"] != b["sensor_voltage"]


def test_state_observation_clips_the_velocity_to_its_scale() -> None:
    """obs_mode="state": a ball falling at v_scale, unpowered, is faster than v_scale after a
    period; it observes velocity 1 (clipped), inside observation_space."""
    env = MagLevEnv(obs_mode="state", randomize=False)
    env.reset(seed=0, options={"state": [0.001, env.v_scale, 0.0]})
    obs, _, _, _, info = env.step(np.array([0.0], np.float32))
    assert info["velocity"] > env.v_scale
    assert obs[1] == 1.0 and env.observation_space.contains(obs)


def test_the_current_reading_is_clipped_to_the_sense_range() -> None:
    """A current at the top of the sense range plus measurement noise reads at most i_range:
    the current slot stays <= 1 and inside observation_space for every seed."""
    env = MagLevEnv()
    ir = env.current_sensor.i_range
    obs = [env.reset(seed=s, options={"state": [0.01, 0.0, ir]})[0] for s in range(8)]
    assert max(float(o[2]) for o in obs) == 1.0
    assert all(env.observation_space.contains(o) for o in obs)


def test_the_adc_rounds_to_the_nearest_quantum() -> None:
    """Without noise the gap reading is V(z) rounded to the nearest ADC level: off by at most
    half a quantum (a truncating ADC is off by up to a whole one)."""
    env = MagLevEnv(randomize=False, sensor={"noise_v": 0.0})
    q = env.sensor.quantum
    err = [env.decode_obs(env.reset(seed=0, options={"state": [z, 0.0, 0.8]})[0])["sensor_voltage"] - env.sensor.voltage(z)
           for z in np.linspace(0.004, 0.016, 41)]
    assert max(map(abs, err)) <= 0.5 * q * (1 + 1e-6)
    assert min(err) < 0.0 < max(err)  # rounded both ways


def test_a_reset_reference_keeps_the_episodes_start_offset() -> None:
    """reset(options={"reference": r}) on a randomised env starts the ball at r plus the
    episode's drawn start offset (not exactly at r): the start differs from r, and across seeds
    by different amounts."""
    env = MagLevEnv()
    offsets = [float(env.reset(seed=s, options={"reference": 0.008})[1]["state"][0]) - 0.008 for s in range(4)]
    assert all(abs(o) > 1e-6 for o in offsets)
    assert len({round(o, 9) for o in offsets}) == 4


def test_start_state_keeps_a_drawn_start_5_percent_off_both_stops():
    """A start offset that would put the ball past either stop starts it 5 % of the travel
    inside it instead, at rest, holding the current (and duty) that holds it there."""
    from maglev_gym.randomization import start_state

    p = physics.preset("mls")
    z_max = float(p.z_max)
    plants = p.records(3, ())
    z0, v0, i0, w0 = start_state(plants, z_max, np.array([-1.0, 0.0, 1.0]), np.full(3, 0.008))
    np.testing.assert_allclose(z0, [0.05 * z_max, 0.008, 0.95 * z_max], rtol=1e-12)
    assert np.all(v0 == 0.0)
    np.testing.assert_allclose(i0, [physics.equilibrium(p, gap=float(z)).current for z in z0], rtol=1e-9)
    assert np.all((0.0 <= w0) & (w0 <= 1.0))


def test_episode_pool_hands_out_each_drawn_episode_once_in_order():
    """take(k) gives the next k episodes and advances past them; when the pool runs short the
    ones left come first, then a refill block: no episode is repeated or skipped."""
    from maglev_gym.randomization import EpisodePool

    counter = iter(range(10_000))
    calls = []

    def draw(rng, n, into):
        calls.append(n)
        into["id"] = [next(counter) for _ in range(n)]
        return into, into["id"][:, None].astype(float) * 1e-3

    pool = EpisodePool(draw, np.dtype([("id", np.int64)]), block=5, refill=4)
    rng = np.random.default_rng(0)
    got, refs = [], []
    for k in (3, 3, 1, 4):
        ep, ref = pool.take(rng, k)
        assert ep.shape == (k,) and ref.shape == (k, 1)
        got += ep["id"].tolist()
        refs += ref[:, 0].tolist()
    assert got == list(range(11))
    np.testing.assert_allclose(refs, np.arange(11) * 1e-3)
    assert calls == [5, 4, 4] and pool.left() == 2


def test_episode_pool_blocks_double_up_to_the_refill_size_and_start_again_after_clear():
    """A short run draws few episodes it never plays; a long one draws ``refill`` at a time."""
    from maglev_gym.randomization import EpisodePool

    calls = []

    def draw(rng, n, into):
        calls.append(n)
        return into, np.zeros((n, 1))

    pool = EpisodePool(draw, np.dtype([("id", np.int64)]), block=2, refill=8)
    rng = np.random.default_rng(0)
    for _ in range(30):
        pool.take(rng, 1)
    assert calls == [2, 4, 8, 8, 8]
    pool.clear()
    pool.take(rng, 3)
    assert calls[5:] == [2, 4]


def test_closing_an_env_whose_init_raised_early_is_quiet() -> None:
    """Gymnasium < 1.3's ``VectorEnv.__del__`` calls ``close()`` on an env whose ``__init__``
    raised before any of its attributes were set (a bad keyword argument)."""
    env = MagLevVectorEnv.__new__(MagLevVectorEnv)
    env.close()  # no AttributeError for the renderer it never made
    with pytest.raises(ValueError, match="num_envs"):
        MagLevVectorEnv(0)


def test_a_dropped_env_is_freed_without_the_cyclic_collector() -> None:
    # an env must not be a reference cycle (its pool held its bound sampler): its arrays (a
    # pool of up to 4096 episodes, N x segments references) are freed when it is dropped,
    # not whenever the cyclic garbage collector next runs
    import gc
    import weakref

    for make in (lambda: MagLevEnv(), lambda: MagLevVectorEnv(3, effects=["thermal"])):
        env = make()
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()
        ref = weakref.ref(env)
        enabled = gc.isenabled()
        gc.disable()
        try:
            del env
            assert ref() is None
        finally:
            if enabled:
                gc.enable()


@pytest.mark.parametrize("kind, kw", [(MagLevEnv, {}), (MagLevEnv, {"preset": "hafner", "drive": {"bipolar": True}}),
                                      (MagLevTwoCoilEnv, {}), (MagLevTwoCoilEnv, {"drive": {"bipolar": True}})])
def test_the_prev_duty_components_are_2w_minus_1_or_a_bipolar_drives_duty(kind, kw) -> None:
    """The documented encoding of the previous duty command: ``2 w - 1`` on a one-way drive's
    ``[0, 1]``, the duty itself on a bipolar drive's ``[-1, 1]`` (where ``2 w - 1`` would reach
    -3); the duty the drive made of the action (PWM-rounded, here undelayed: info's "duty")."""
    env = kind(**kw)
    env.reset(seed=0)
    bipolar = env.drive.w_min < 0.0
    slots = (6, 7) if kind is MagLevTwoCoilEnv else (5,)
    keys = ("duty", "duty2")[:len(slots)]
    rng = np.random.default_rng(0)
    for _ in range(6):
        action = rng.uniform(env.drive.w_min, 1.0, len(slots)).astype(np.float32)
        obs, _, _, _, info = env.step(action)
        for slot, key in zip(slots, keys, strict=True):
            w = info[key]
            assert obs[slot] == pytest.approx(w if bipolar else 2.0 * w - 1.0, abs=1e-6)
            assert env.decode_obs(obs)["prev_" + key] == pytest.approx(w, abs=1e-6)
        assert env.observation_space.contains(obs)
    if bipolar:  # a negative duty seen as itself
        obs, _, _, _, info = env.step(np.full(len(slots), -0.75, np.float32))
        assert info["duty"] < 0.0 and obs[slots[0]] == pytest.approx(info["duty"], abs=1e-6)


def test_the_two_coil_reward_is_the_documented_formula_with_both_windings_mean_chatter() -> None:
    """MagLevTwoCoil-v0's reward by hand: MagLev-v0's terms on ``e = z - r`` after the step,
    the chatter ``0.1 (|dw1| + |dw2|) / 2`` of the commanded duties (PWM-rounded)."""
    env = MagLevTwoCoilEnv(randomize=False)
    env.reset(seed=0)
    es, fs = 0.002, 0.0005  # mls: z_max = 20 mm
    previous = np.array([env.decode_obs(env.step(np.array([0.2, 0.2], np.float32))[0])[k] for k in ("prev_duty", "prev_duty2")])
    for action in ([0.3, 0.1], [0.1, 0.25], [0.2, 0.2]):
        _, reward, terminated, _, info = env.step(np.array(action, np.float32))
        assert not terminated
        duties = np.array([info["duty"], info["duty2"]])
        e = info["gap"] - info["reference"]
        chatter = 0.5 * np.sum(np.abs(duties - previous))
        expected = 1 - 0.5 * min((e / es) ** 2, 1) - 0.4 * (1 - np.exp(-((e / fs) ** 2))) - 0.1 * chatter
        assert chatter > 0.0 and reward == pytest.approx(expected, abs=1e-9)
        previous = duties


@pytest.mark.parametrize("preset", physics.preset_names())
def test_the_drawn_reference_and_start_offset_scale_with_the_travel(preset: str) -> None:
    """The documented defaults: references drawn in 5-12 mm and starts within 1 mm of them,
    both times ``z_max / 20 mm`` (on mls exactly those millimetres); with ``randomize=False``
    the preset's nominal gap, the ball at rest on it."""
    venv = MagLevVectorEnv(256, preset=preset)
    _, info = venv.reset(seed=0)
    k = venv.z_max / 0.020
    r, z0 = info["reference"], info["state"][:, 0]
    assert np.all((r >= 0.005 * k) & (r <= 0.012 * k))
    assert np.max(r) > 0.011 * k  # the range's top (not the capped mls numbers on a longer travel)
    assert np.all(np.abs(z0 - r) <= 0.001 * k * (1 + 1e-9)) and np.max(np.abs(z0 - r)) > 0.0009 * k
    assert np.all(info["state"][:, 1] == 0.0)
    _, nominal = MagLevEnv(preset=preset, randomize=False).reset(seed=0)
    assert nominal["reference"] == float(venv.params.z_nominal) == nominal["state"][0] and nominal["state"][1] == 0.0


def test_an_unholdable_reference_advises_a_smaller_gap() -> None:
    """The error advised "a larger reference gap": every law's force falls with the gap, so a
    farther ball needs more duty, and a larger gap needs more than the one refused."""
    from maglev_gym.envs.config import UnholdableError

    with pytest.raises(UnholdableError, match="or a smaller reference gap") as err:
        gym.make("MagLev-v0", preset="mls", randomization={"mass": 0.6, "resistance": 0.6, "supply": 0.6})
    gap = float(str(err.value).split("reference gap ")[1].split(" m")[0])
    nominal = physics.preset("mls")
    assert physics.equilibrium(nominal, gap=0.5 * gap).duty < physics.equilibrium(nominal, gap=gap).duty


def test_a_force_that_underflows_is_refused_as_unholdable() -> None:
    """randomization={"inductance": 0.999999} draws mls laws with a decay length of 6 nm,
    whose force per ampere underflows to 0 at the references: the holding current's
    ``sqrt(-m g / F(z, 1))`` raised ZeroDivisionError from the compiled check (one winding,
    two coils and with saturation, whose ``L'`` underflows the same way)."""
    from maglev_gym.envs.config import UnholdableError

    for env_id, effects in (("MagLev-v0", None), ("MagLevTwoCoil-v0", None), ("MagLev-v0", ["saturation"])):
        with pytest.raises(UnholdableError, match="needs a duty that none in \\[0, 1\\] gives"):
            gym.make(env_id, randomization={"inductance": 0.999999}, effects=effects)
    tiny = physics.preset("mls").replace(magnetics=physics.ExponentialInductance(L_inf=0.1, L0=0.035, a=1e-6))
    with pytest.raises(ValueError, match="unreachable equilibrium at gap 0.01 m"):
        physics.equilibrium(tiny, gap=0.01)
    with pytest.raises(ValueError, match="unreachable equilibrium"):
        physics.equilibrium(tiny, gap=0.01, effects=["saturation"])


def test_an_unholdable_plant_names_the_ranges_that_drew_it() -> None:
    """The refusal listed the mass, resistance, inductance and supply ranges whatever drew
    the plant: a winding warmed by randomization.winding_warmup, or the effects' range that
    joins the corners (the saturation flux), went unnamed, and randomize=False advised
    narrowing "randomization ranges (randomize=False)", which draw nothing."""
    from maglev_gym.envs.config import UnholdableError

    with pytest.raises(UnholdableError, match=r"with the winding at 300 C .*'winding_warmup': \(0.0, 280.0\)") as err:
        MagLevEnv(preset="textbook", effects=["thermal"], randomization={"winding_warmup": (0.0, 280.0)})
    assert "start_temperature" in str(err.value)
    with pytest.raises(UnholdableError, match=r"'effects': 0.9\} narrow enough"):
        MagLevEnv(preset="mls", effects=["saturation"], randomization={"effects": 0.9})
    with pytest.raises(UnholdableError, match="with the winding at 290 C") as err:
        MagLevEnv(preset="textbook", randomize=False, effects={"thermal": {"start_temperature": 290.0}})
    assert "randomization ranges" not in str(err.value) and "a smaller reference gap" in str(err.value)


@pytest.mark.parametrize("batched", [False, True])
def test_a_setting_assigned_to_a_made_env_is_refused_not_ignored(batched: bool) -> None:
    """The step's task record and the episode pool's sampler take the settings when the env is
    made: ``env.max_steps = 10`` or ``env.config = ...`` changed nothing (episodes went on
    1500 steps, ranges as made) while the attribute said otherwise; now it raises, naming the
    attribute, the value and what to do. Other attributes stay settable, and a pickled copy
    refuses alike."""
    env = gym.make_vec("MagLev-v0", num_envs=2, episode_seconds=0.01) if batched else gym.make("MagLev-v0", episode_seconds=0.01)
    base = env.unwrapped
    base.reset(seed=0)
    cfg = base.config
    for name, value in (("max_steps", 10), ("config", cfg), ("randomization", {"mass": 0.05}), ("episode_seconds", 1.0)):
        with pytest.raises(AttributeError, match=rf"{type(base).__name__}\.{name} is fixed when the env is made.*"
                                                 rf"got {name} = .*allowed: make a new env"):
            setattr(base, name, value)
    assert base.max_steps == 5 and base.config is cfg and not hasattr(base, "randomization")
    base.tag = 1  # not a setting
    import pickle

    copy = pickle.loads(pickle.dumps(base))
    with pytest.raises(AttributeError, match="max_steps is fixed"):
        copy.max_steps = 10
    env.close()


def test_a_curriculum_of_new_envs_reproduces_and_a_batch_of_one_matches_the_single_env() -> None:
    """A curriculum (ranges widened, another episode length and reference profile per stage)
    is a new env per stage: the same seeds and stages give the same trajectories, each stage's
    draws lie in its own ranges, and ``MagLevVectorEnv(1)`` follows the single env through it."""
    stages = [dict(randomization=dict(mass=0.01, resistance=0.01), episode_seconds=0.04),
              dict(randomization=dict(mass=0.15, resistance=0.15), episode_seconds=0.06,
                   reference=dict(profile="steps", step_seconds=0.02))]
    duty = np.full(1, 0.34, np.float32)

    def play(batched: bool) -> tuple[np.ndarray, list[float]]:
        obs, masses = [], []
        for stage, kw in enumerate(stages):
            env = MagLevVectorEnv(1, **kw) if batched else MagLevEnv(**kw)
            o, info = env.reset(seed=10 + stage)
            obs.append(o.reshape(-1))
            masses.append(float(np.asarray(info["params"]["m"]).reshape(-1)[0]))
            for _ in range(70):  # past the first episode's end: an autoreset draws from the stage's ranges
                o, _, terminated, truncated, info = env.step(duty[None] if batched else duty)
                obs.append(o.reshape(-1))
                if np.any(terminated | truncated):
                    if not batched:
                        o, _ = env.reset()
                        obs[-1] = o
                    masses.append(float(np.asarray(env.sampled_params.m).reshape(-1)[0]))
            assert env.max_steps == round(kw["episode_seconds"] / env.dt)
            env.close()
        return np.array(obs), masses

    single, masses = play(False)
    again, _ = play(False)
    batch, batch_masses = play(True)
    assert np.array_equal(single, again) and np.array_equal(single, batch) and masses == batch_masses
    m = physics.preset("mls").m
    first = masses[:len(masses) // 2]
    assert all(abs(x / m - 1.0) <= 0.01 for x in first) and len(set(masses)) == len(masses)


def test_a_setting_set_through_gymnasiums_wrappers_is_refused_not_left_on_a_wrapper() -> None:
    """Gymnasium's ``set_wrapper_attr`` (and a sync vector env's ``set_attr``, a curriculum
    callback's) asks the env first, and where the env holds no such attribute sets it on the
    outermost wrapper: ``randomization`` or ``episode_seconds`` stayed there, read back as set,
    while the episodes went on as made. The env takes a setting's name, and refuses it; any other
    name still lands on the wrapper."""
    env = gym.make("MagLev-v0", episode_seconds=0.01)
    for name, value in (("episode_seconds", 1.0), ("randomization", {"mass": 0.5}), ("max_steps", 3)):
        with pytest.raises(AttributeError, match=rf"MagLevEnv\.{name} is fixed when the env is made"):
            env.set_wrapper_attr(name, value)
        with pytest.raises(AttributeError):
            env.get_wrapper_attr("randomization")  # left on no wrapper
    assert env.unwrapped.max_steps == 5
    assert env.set_wrapper_attr("tag", 1) and env.get_wrapper_attr("tag") == 1 and not hasattr(env.unwrapped, "tag")
    env.close()
    sync = gym.make_vec("MagLev-v0", num_envs=2, vectorization_mode="sync", episode_seconds=0.01)
    with pytest.raises(AttributeError, match="randomization is fixed when the env is made"):
        sync.set_attr("randomization", {"mass": 0.5})
    sync.close()
