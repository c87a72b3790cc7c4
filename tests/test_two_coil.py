"""MagLevTwoCoil-v0: the coupled-coil model against seed 000's Lagrangian written out, its
analysis, Gymnasium's and SB3's env checks, single == batched, and the LQR holding it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym  # noqa: F401  (registers the envs)
from maglev_gym import physics
from maglev_gym.envs import MagLevTwoCoilEnv, MagLevTwoCoilVectorEnv

P2 = physics.two_coil_preset("mls")


def _lagrangian(p: physics.PlantParams, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """dx/dt from seed 000's coupled-coil Lagrangian: T = 1/2 q'^T L(z) q' + 1/2 m z'^2 with
    L(z) = [[L_l1 + L, n L], [n L, L_l2 + n^2 L]], dissipation 1/2 R_k q_k'^2."""
    z, v, i1, i2 = x
    sw, law = p.second_winding, p.magnetics
    n = sw.turns_ratio
    Lz, dLz = law.L(z), law.dL(z)
    Lmat = np.array([[sw.leakage1 + Lz, n * Lz], [n * Lz, sw.leakage2 + n * n * Lz]])
    dLmat = dLz * np.array([[1.0, n], [n, n * n]])
    i = np.array([i1, i2])
    di = np.linalg.solve(Lmat, u - np.array([p.R, sw.R]) * i - dLmat @ i * v)
    force = 0.5 * i @ dLmat @ i
    return np.array([v, p.g + force / p.m, di[0], di[1]])


def test_the_model_is_seed_000s_coupled_coil_lagrangian() -> None:
    rng = np.random.default_rng(2)
    for _ in range(30):
        x = np.array([rng.uniform(0.001, 0.019), rng.uniform(-0.3, 0.3), rng.uniform(0, 3), rng.uniform(0, 8)])
        u = rng.uniform(0.0, 1.0, 2) * P2.E
        np.testing.assert_allclose(physics.derivatives(P2, x, u), _lagrangian(P2, x, u), rtol=1e-10, atol=1e-10)


def test_equilibrium_jacobian_and_linearisation() -> None:
    eq = physics.equilibrium(P2, gap=0.008)
    assert eq.x.shape == (4,) and np.allclose(eq.duty[0], eq.duty[1])  # both windings at one duty
    np.testing.assert_allclose(physics.derivatives(P2, eq.x, eq.voltage), 0.0, atol=1e-9)
    fixed = physics.equilibrium(P2, gap=0.008, duty2=0.3)
    assert fixed.duty[1] == 0.3 and fixed.duty[0] < eq.duty[0]
    A, B = physics.jacobian(P2, eq.x, eq.voltage)
    assert A.shape == (4, 4) and B.shape == (4, 2)
    for j in range(4):
        h = 1e-7 * max(abs(eq.x[j]), 1e-3)
        e = np.zeros(4)
        e[j] = h
        fd = (physics.derivatives(P2, eq.x + e, eq.voltage) - physics.derivatives(P2, eq.x - e, eq.voltage)) / (2 * h)
        np.testing.assert_allclose(A[:, j], fd, rtol=1e-6, atol=1e-6 * np.abs(A).max())
    ss = physics.linearize(P2, eq, input="duty")
    poles = np.linalg.eigvals(ss.A)
    assert np.sum(poles.real > 0) == 1  # one unstable pole, as the one-coil plant
    assert ss.B.shape == (4, 2) and ss.C.shape == (1, 4)
    # python-control's names are the plant's (they were x[0]..x[3], u[0], u[1])
    sys = physics.linearize(P2, eq).to_control()
    assert sys.state_labels == ["z", "v", "i", "i2"] and sys.input_labels == ["u1", "u2"] and sys.output_labels == ["z"]
    hot = physics.linearize(P2, physics.equilibrium(P2, gap=0.008, effects="thermal"), effects="thermal").to_control()
    assert hot.state_labels == list(physics.state_names(P2, "thermal"))


def test_gymnasium_and_sb3_check_the_env(monkeypatch: pytest.MonkeyPatch) -> None:
    # check_env opens each declared render mode, "human" too: no display here (pygame < 2.4
    # bundles an SDL without the offscreen fallback), so SDL's dummy driver, as in test_env.py
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("MagLevTwoCoil-v0")
    assert env.action_space.shape == (2,) and env.observation_space.shape == (10,)
    check_env(env.unwrapped)
    sb3_check_env(MagLevTwoCoilEnv(), warn=False)
    venv = gym.make_vec("MagLevTwoCoil-v0", num_envs=3)
    assert isinstance(venv, MagLevTwoCoilVectorEnv)


def test_single_and_batched_env_agree_step_for_step() -> None:
    single, batched = MagLevTwoCoilEnv(), MagLevTwoCoilVectorEnv(1)
    o1, i1 = single.reset(seed=5)
    o2, i2 = batched.reset(seed=5)
    assert np.array_equal(o1, o2[0]) and i1["params"] == {k: v[0] for k, v in i2["params"].items() if not k.startswith("_")}
    rng = np.random.default_rng(1)
    for _ in range(40):
        a = rng.uniform(0.1, 0.3, 2).astype(np.float32)
        o1, r1, t1, u1, f1 = single.step(a)
        o2, r2, t2, u2, f2 = batched.step(a[None])
        assert np.array_equal(o1, o2[0]) and r1 == r2[0] and t1 == t2[0]
        assert f1["current2"] == f2["current2"][0] and f1["duty2"] == f2["duty2"][0]
    with pytest.raises(ValueError, match=r"action must have shape \(2,\)"):
        single.step(np.zeros(1, np.float32))
    with pytest.raises(ValueError, match=r"actions must have shape \(1, 2\)"):
        batched.step(np.zeros((1, 1)))


def test_lqr_holds_the_nominal_two_coil_plant() -> None:
    from agents.evaluation import default_suite, run_scenario, select

    (hold,) = select(default_suite("mls", episodes=8, env_id="MagLevTwoCoil-v0"), ["hold"])
    result = run_scenario("lqr", hold, env_overrides={"episode_seconds": 1.5})
    assert result.summary["success_rate"] == 1.0
    assert result.summary["rms_steady_mm"] < 0.1


def test_the_power_stage_jacobians_cross_inputs_go_through_the_other_windings_knee() -> None:
    """With a knee the two windings' duties have their own slopes ``du/dw``: the supply's sag
    couples winding 1's terminal volts to winding 2's command through ``dw2/du2 = 1 / s2`` (and
    back through ``1 / s1``); the analytic ``B`` divided each by its own winding's slope, off
    from the finite differences by 0.5 % here (found by a property test)."""
    p = P2.replace(u_knee=3.0)
    effects = ("power_stage",)
    x = np.array([0.01, 0.0, 1.0, 1.0])
    u = p.coil_voltage(np.array([0.9, 0.2]))
    _, B = physics.jacobian(p, x, u, effects=effects)
    h = 1e-5
    fd = np.stack([(physics.derivatives(p, x, u + h * e, effects=effects) - physics.derivatives(p, x, u - h * e, effects=effects))
                   / (2 * h) for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(B, fd, rtol=1e-7, atol=1e-7 * np.abs(fd).max())


def test_a_preset_file_for_the_two_coil_plant_says_files_are_one_coil_plants():
    """A user's rig.yaml given to MagLevTwoCoil-v0 was 'unknown two-coil preset', as a typo."""
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"unknown two-coil preset .*rig\.yaml.*a preset file describes a one-coil plant"):
        gym.make("MagLevTwoCoil-v0", preset="data/uaq-levitador/rig.yaml")


def test_a_preset_file_for_the_two_coil_plant_is_refused_for_its_plant():
    """The refusal said "preset file '...rig.yaml', its env section: unknown two-coil preset
    '...rig.yaml'": the file's env section was not the mistake, and the path came twice."""
    from maglev_gym.envs.config import make_two_coil_config

    with pytest.raises(ValueError) as exc:
        make_two_coil_config(preset="data/uaq-levitador/rig.yaml")
    assert str(exc.value).startswith("unknown two-coil preset 'data/uaq-levitador/rig.yaml' (a preset file describes")
    assert "env section" not in str(exc.value)
