"""The effects as switchable physics: off they are today's plant, on they act in the
documented direction, the power balance closes with every effect on, the thermal steady state,
the measurement effects, the effects= keyword's checks, and the envs with effects."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

from maglev_gym import physics
from maglev_gym.envs import MagLevEnv, MagLevVectorEnv
from maglev_gym.physics import energy, model
from maglev_gym.physics.effects import ALPHA_COPPER, EFFECT_NAMES, PLANT_EFFECTS, T_REF
from maglev_gym.sensors import lag_step

MLS = physics.preset("mls")
#: the presets whose law has a magnetic co-energy (seed 000's Euler-Lagrange model; not seed 001's
#: textbook law), every one a new preset adds included
CO_ENERGY_PRESETS = [n for n in physics.preset_names() if not isinstance(physics.preset(n).magnetics, physics.TextbookMagnetics)]
ALL = "all"


# -- off: today's plant ---------------------------------------------------------------------
@pytest.mark.parametrize("name", physics.preset_names())
def test_the_model_with_effects_off_is_the_seed_model(name: str) -> None:
    """The full model with no effect bit set, run through its own code, equals the
    three-state model to 1e-12: its derivatives, Jacobian and RK4 steps."""
    p = physics.preset(name)
    rng = np.random.default_rng(3)
    n = 40
    X = np.stack([rng.uniform(0.05, 0.95, n) * p.z_max, rng.uniform(-0.3, 0.3, n), rng.uniform(0.0, 1.2, n) * p.E / p.R], 1)
    U = rng.uniform(0.0, 1.0, n) * p.E
    rec = np.repeat(p.records(1), n)
    X5 = np.concatenate([X, np.zeros((n, 1)), np.full((n, 1), 20.0)], 1)
    U2 = np.stack([U, np.zeros(n)], 1)
    F = np.zeros(n)
    full = model.full_derivatives_at(rec, X5, U2, F)
    np.testing.assert_allclose(full[:, :3], model.derivatives_at(rec, X, U, F), rtol=1e-12, atol=1e-12)
    assert np.all(full[:, 3:] == 0.0)
    A5, B5 = model.full_jacobian_at(rec, X5, U2)
    A, B = model.jacobian_at(rec, X, U)
    np.testing.assert_allclose(A5[:, :3, :3], A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(B5[:, :3, 0], B, rtol=1e-12, atol=1e-12)
    steps = np.full(n, 3, np.int64)
    np.testing.assert_allclose(model.full_rk4_at(rec, X5, U2, F, 0.002, steps)[:, :3],
                               model.rk4_at(rec, X, U, F, 0.002, steps), rtol=1e-12, atol=1e-12)


def test_effects_off_keep_the_envs_and_the_api_as_they_were() -> None:
    a, b = MagLevVectorEnv(3), MagLevVectorEnv(3, effects=[])
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    assert not b._task[0]["full_model"] and b.substeps == a.substeps
    for k in range(50):
        act = np.full((3, 1), 0.3 + 0.001 * k)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb)
    x = [0.008, 0.01, 0.9]
    assert np.array_equal(physics.derivatives(MLS, x, 4.0), physics.derivatives(MLS, x, 4.0, effects="none"))


def test_saturation_reduces_to_the_seed_model_as_the_saturation_flux_grows() -> None:
    p = MLS.replace(effect_params=MLS.effect_params.replace(saturation_flux=1e4))
    x = np.array([0.009, 0.02, 1.3])
    np.testing.assert_allclose(physics.derivatives(p, x, 5.0, effects=["saturation"]), physics.derivatives(p, x, 5.0),
                               rtol=1e-8)


# -- on: the documented direction ---------------------------------------------------------
def _held_at_the_face(effects, x_extra, duty=1.0, seconds=0.3, params=MLS):
    """Hold the ball at the face at ``duty`` for ``seconds``: the state at the end."""
    x = np.array([0.0, 0.0, 0.5 * float(params.E / params.R)] + list(x_extra))
    for _ in range(int(seconds / 0.01)):
        x = physics.rk4_step(params, x, float(params.coil_voltage(duty)), 0.01, effects=effects)
    return x


def test_a_warm_coil_holds_less_current_at_full_duty() -> None:
    cold = _held_at_the_face(["thermal"], [20.0])
    warm = _held_at_the_face(["thermal"], [60.0])
    assert warm[2] < cold[2]
    R60 = float(MLS.R) * (1 + ALPHA_COPPER * (warm[3] - T_REF))
    assert warm[2] == pytest.approx(float(MLS.E) / R60, rel=1e-3)  # E / R(T)
    assert cold[2] == pytest.approx(float(MLS.E / MLS.R), rel=1e-3)


def test_eddy_currents_delay_the_force() -> None:
    """After a voltage step the eddy loop's current opposes the coil's change: the force-
    producing current ``i_m = i + i_e`` follows the coil current late, by ``k^2 tau_e`` once
    the loop has settled (``I_m / I = (1 + (1 - k^2) tau_e s) / (1 + tau_e s)``)."""
    eq = physics.equilibrium(MLS, gap=0.008, effects=["eddy"])
    ep = MLS.effect_params
    delay = ep.eddy_fraction * ep.eddy_time  # 0.5 ms
    x, u, h = eq.x.copy(), 1.3 * eq.voltage, 0.25 * delay
    i, im = [x[2]], [x[2] + x[3]]
    for _ in range(40):  # 5 ms
        x = physics.rk4_step(MLS, x, u, h, effects=["eddy"])
        i.append(x[2])
        im.append(x[2] + x[3])
    i, im = np.array(i), np.array(im)
    assert np.all(im[1:] < i[1:])  # the force lags the coil current
    late = slice(24, None)  # after 3 tau_e: i_m(t) = i(t - k^2 tau_e)
    np.testing.assert_allclose(im[late], i[20:-4], rtol=0, atol=0.05 * np.max(i[late] - im[late]))


def test_saturation_lowers_the_force_per_amp_at_high_current() -> None:
    def force_per_amp2(i, effects):
        accel = physics.derivatives(MLS, [0.008, 0.0, i], 0.0, effects=effects)[1]
        return (accel - MLS.g) * MLS.m / i**2

    lin_lo, lin_hi = force_per_amp2(0.2, None), force_per_amp2(2.4, None)
    sat_lo, sat_hi = force_per_amp2(0.2, ["saturation"]), force_per_amp2(2.4, ["saturation"])
    assert lin_lo == pytest.approx(lin_hi, rel=1e-12)
    assert sat_lo == pytest.approx(lin_lo, rel=2e-3)  # little saturation at 0.2 A
    assert abs(sat_hi) < 0.9 * abs(lin_hi)  # the pull per A^2 drops at 2.4 A


def test_drag_opposes_the_motion_and_grows_with_the_speed_squared() -> None:
    x = [0.008, 0.5, 0.8]
    a0 = physics.derivatives(MLS, x, 4.0)[1]
    a1 = physics.derivatives(MLS, x, 4.0, effects=["drag"])[1]
    x2 = [0.008, 1.0, 0.8]
    a2 = physics.derivatives(MLS, x2, 4.0, effects=["drag"])[1] - physics.derivatives(MLS, x2, 4.0)[1]
    assert a1 < a0 and a2 == pytest.approx(4 * (a1 - a0), rel=1e-9)
    d = MLS.effect_params.ball_diameter
    assert a0 - a1 == pytest.approx(0.5 * 1.204 * 0.47 * np.pi * d**2 / 4 * 0.25 / MLS.m, rel=1e-9)


def test_the_power_stage_limits_the_current_sags_and_freewheels() -> None:
    ep = MLS.effect_params
    limited = _held_at_the_face(["power_stage"], [])
    # 2 A, not E / R = 2.5 A (the RK4 step that crosses the limit overshoots it by h di/dt)
    assert ep.current_limit <= limited[2] < 1.005 * ep.current_limit
    assert _held_at_the_face(["power_stage"], [], seconds=0.6)[2] == limited[2]  # held there
    high = MLS.replace(effect_params=ep.replace(current_limit=10.0))
    sag = _held_at_the_face(["power_stage"], [], params=high)
    # at full duty (R - R_s) i = E - R_s i: the seed's E / R, whose R lumps the supply's R_s in
    assert sag[2] == pytest.approx(float(MLS.E) / float(MLS.R), rel=1e-4)
    # below it the supply carries the coil current only while the switch conducts (w^2 R_s) and
    # the diode drops V_d for the rest: (R - R_s + w^2 R_s) i = w E - (1 - w) V_d
    rs, vd, w = ep.supply_resistance, ep.diode_drop, 0.4
    rest = physics.model.rest_currents(MLS.records(1, ("power_stage",))[0], w, 0.0, 20.0)[0]
    assert rest == pytest.approx((w * float(MLS.E) - (1 - w) * vd) / (float(MLS.R) - rs + w * w * rs), rel=1e-12)
    # zero duty: the diode's drop drives the current to 0 faster than a shorted coil, and holds it there
    x = np.array([0.0, 0.0, 1.0])
    for _ in range(40):
        x = physics.rk4_step(MLS, x, 0.0, 0.002, effects=["power_stage"])
    assert x[2] == pytest.approx(0.0, abs=1e-12)
    assert physics.rk4_step(MLS, [0.0, 0.0, 1.0], 0.0, 0.01)[2] > 0.1  # the ideal drive's L/R decay


def test_a_supply_resistance_the_coils_r_cannot_lump_is_refused() -> None:
    """The coil keeps ``R - R_s``: an ``R_s`` at or above ``R`` is refused, in the physics API and
    at the env's make (the randomisation's corners too)."""
    big = MLS.replace(effect_params=MLS.effect_params.replace(supply_resistance=float(MLS.R)))
    with pytest.raises(ValueError, match="supply_resistance must be below the coil's resistance R"):
        physics.derivatives(big, [0.008, 0.0, 0.8], 4.0, effects=["power_stage"])
    physics.derivatives(big, [0.008, 0.0, 0.8], 4.0)  # without the power stage its R_s plays no part
    with pytest.raises(ValueError, match=r"a plant the episodes can draw \(randomization resistance=0.9"):
        MagLevEnv(effects=["power_stage"], randomization={"resistance": 0.9, "effects": 0.9})


# -- energy ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", physics.preset_names())
def test_every_effect_of_every_preset_runs_under_the_default_randomisation(name: str) -> None:
    """The per-preset power stage leaves every randomised plant holdable (a fixed 0.5 ohm supply
    sagged 3.5 V at textbook's 7 A hold, and the env refused ``effects="all"`` there)."""
    env = MagLevEnv(preset=name, effects="all")
    env.reset(seed=0)
    for _ in range(20):
        obs, reward, *_ = env.step(np.array([0.5]))
        assert np.isfinite(obs).all() and np.isfinite(reward)


@pytest.mark.parametrize(("preset", "knee"), [*((name, 0.0) for name in CO_ENERGY_PRESETS), ("two-coil", 0.0),
                                              ("two-coil", 0.8)])
def test_the_power_balance_closes_along_rk4_trajectories_with_every_effect_on(preset: str, knee: float) -> None:
    """On every preset with a co-energy (seed 001's textbook law has none: docs/effects.md),
    and on the two-coil plant with the drive's knee (the power stage's volts through it)."""
    two_coil = preset == "two-coil"
    p = physics.two_coil_preset() if two_coil else physics.preset(preset)
    if knee:
        p = p.replace(u_offset=-1.0, u_knee=knee)
    effects = physics.dynamics.carried_effects(p)  # every effect the plant's model carries (not eddy on two coils)
    eq = physics.equilibrium(p, gap=float(p.z_nominal), effects=effects, temperature=45.0)
    wave = 1.0 + 0.2 * np.sin(np.arange(40) * 0.5)
    u = np.stack([eq.voltage[0] * wave, np.full(40, eq.voltage[1])], 1) if two_coil else eq.voltage * wave
    books = energy.effect_books(p, eq.x, u, 0.002, effects=effects, force=0.05 * float(p.m * p.g))
    assert np.all((books.x[0] > 0) & (books.x[0] < p.z_max))  # no stop touched (it books no contact)
    assert abs(books.field_energy_change[-1]) > 1e-6 and books.mechanical_loss[-1] > 0
    assert books.relative_residual < 1e-6


def test_the_thermal_steady_state_is_t_amb_plus_r_th_r_i2() -> None:
    ep = MLS.effect_params.replace(heat_capacity=0.5)  # tau_th = 2.8 s: steady within a minute
    p = MLS.replace(effect_params=ep)
    x = _held_at_the_face(["thermal"], [20.0], seconds=60.0, params=p)
    R = float(p.R) * (1 + ALPHA_COPPER * (x[3] - T_REF))
    assert x[3] == pytest.approx(ep.ambient_temperature + ep.thermal_resistance * R * x[2] ** 2, rel=1e-6)
    # the equilibrium's closed form for a held ball agrees with the simulated rise
    eq = physics.equilibrium(p, gap=0.008, effects=["thermal"])
    T, i = eq.x[3], eq.x[2]
    assert T == pytest.approx(20.0 + ep.thermal_resistance * float(p.R) * (1 + ALPHA_COPPER * (T - 20)) * i**2, rel=1e-12)
    assert abs(physics.derivatives(p, eq.x, eq.voltage, effects=["thermal"])[3]) < 1e-12
    # with the power stage the coil that warms is R - R_s (the supply's share is not the winding's)
    both = ["thermal", "power_stage"]
    eq = physics.equilibrium(p, gap=0.008, effects=both)
    T, i, rc = eq.x[3], eq.x[2], float(p.R) - ep.supply_resistance
    assert T == pytest.approx(20.0 + ep.thermal_resistance * rc * (1 + ALPHA_COPPER * (T - 20)) * i**2, rel=1e-10)
    assert abs(physics.derivatives(p, eq.x, eq.voltage, effects=both)[3]) < 1e-10


@pytest.mark.parametrize("plant, hold, voltage_held", [(MLS, 1216.0, 1038.0), (physics.preset("hafner"), 1216.0, 1038.0),
                                                        (physics.two_coil_preset("mls"), 1251.0, 1014.0)])
def test_the_winding_warms_with_the_documented_time_constants(plant, hold, voltage_held) -> None:
    """docs/effects.md's thermal times: a held current warms the winding with ``tau_th / (1 -
    alpha R_th P_20)`` (1216 s; the two-coil plant's 4.75 W, 1251 s), and linearize's slow
    eigenvalue, the voltage held, is ``tau_th / (1 + alpha R_th P_20)`` (1038 s; 1014 s)."""
    eff = ["thermal"]
    eq = physics.equilibrium(plant, gap=float(plant.z_nominal), effects=eff)
    k = physics.state_names(plant, eff).index("T")
    dT = 1e-3
    hot = np.array(eq.x, float)
    hot[k] += dT  # the currents held, the winding a little warmer: the heat balance's rate
    rate = physics.derivatives(plant, hot, eq.voltage, effects=eff)[k] / dT
    assert -1.0 / rate == pytest.approx(hold, abs=1.0)
    slow = min(np.linalg.eigvals(physics.linearize(plant, eq, effects=eff).A), key=abs)
    assert -1.0 / slow.real == pytest.approx(voltage_held, abs=1.0)


# -- the API ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("plant", "u"), [(MLS, 0.6 * float(MLS.E)), (MLS.replace(u_offset=-1.0, u_knee=0.8), 1.5)])
def test_the_jacobian_with_every_effect_matches_finite_differences(plant: physics.PlantParams, u: float) -> None:
    """Also with the drive's knee (the power stage's volts through it, near its bend)."""
    MLS = plant  # noqa: N806 - the plant under test
    x = np.array([0.009, 0.05, 1.1, -0.2, 45.0])
    A, B = physics.jacobian(MLS, x, u, effects=ALL)
    An = np.zeros((5, 5))
    for j in range(5):
        h = 1e-6 * max(abs(x[j]), 1e-3)
        e = np.zeros(5)
        e[j] = h
        An[:, j] = (physics.derivatives(MLS, x + e, u, effects=ALL) - physics.derivatives(MLS, x - e, u, effects=ALL)) / (2 * h)
    np.testing.assert_allclose(A, An, rtol=2e-5, atol=1e-6 * np.abs(An).max())
    h = 1e-4
    Bn = (physics.derivatives(MLS, x, u + h, effects=ALL) - physics.derivatives(MLS, x, u - h, effects=ALL)) / (2 * h)
    np.testing.assert_allclose(B[:, 0], Bn, rtol=1e-6, atol=1e-9)
    assert physics.state_names(MLS, ALL) == ("z", "v", "i", "i_e", "T")


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda: physics.derivatives(MLS, [0.008, 0, 0.8], 4.0, effects="heat"), ValueError,
         rf"unknown effect 'heat'.*valid: {re.escape(str(list(PLANT_EFFECTS)))}"),
        (lambda: physics.derivatives(MLS, [0.008, 0, 0.8], 4.0, effects="sensor_lag"), ValueError, "unknown effect 'sensor_lag'"),
        (lambda: physics.derivatives(MLS, [0.008, 0, 0.8], 4.0, effects=True), TypeError, "effects must be None, 'none', 'all'"),
        (lambda: physics.derivatives(MLS, [0.008, 0, 0.8], 4.0, effects=["thermal"]), ValueError,
         r"state x must have shape \(4,\) .*\('z', 'v', 'i', 'T'\)"),
        (lambda: physics.derivatives(physics.preset("textbook"), [0.01, 0, 7.0], 7.0, effects=["eddy"]), ValueError,
         r"need a magnetic co-energy.*allowed on preset 'textbook'"),
        (lambda: physics.derivatives(MLS, [0.008, 0, 0.8], 4.0, effects={"thermal": {"heat": 1}}), ValueError,
         r"unknown parameter\(s\) \['heat'\] of effect 'thermal'"),
        (lambda: physics.derivatives(MLS, [0.008, 0, 0.8, 20], 4.0, effects={"thermal": {"heat_capacity": -1.0}}),
         ValueError, "EffectParams.heat_capacity must be > 0"),
        (lambda: MagLevEnv(effects=["all", "eddy"]), ValueError, "'all' cannot be combined"),
        (lambda: MagLevEnv(effects=["thermal", "drag", "thermal"]), ValueError, r"effects names \['thermal'\] more than once"),
        (lambda: MagLevEnv(preset=3), TypeError, r"preset must be a preset name \['mls'"),
        (lambda: MagLevEnv(effects={"sensor_lag": {"lag_time": 0.0}}), ValueError, r"sensor_lag.lag_time must be .*> 0"),
        (lambda: MagLevEnv(effects="nope"), ValueError, r"unknown effect 'nope'.*ambient_light"),
        (lambda: MagLevEnv(randomization={"winding_warmup": (5.0, 1.0)}), ValueError, "winding_warmup must be"),
        (lambda: MagLevEnv(drive={"bipolar": "yes"}), TypeError, "drive.bipolar must be a bool"),
        (lambda: MagLevEnv(preset="textbook", effects=["saturation"]), ValueError, "need a magnetic co-energy"),
    ],
)
def test_bad_effects_are_refused_naming_what_is_allowed(call, error, match) -> None:
    with pytest.raises(error, match=match):
        call()


# -- measurement ----------------------------------------------------------------------------
def test_the_lag_step_is_exact_for_an_input_linear_in_time() -> None:
    tau, dt, y0, x0, x1 = 0.5e-3, 2e-3, 0.3, 1.0, -2.0
    t = np.linspace(0.0, dt, 20001)
    y = y0
    for k in range(t.size - 1):  # a fine RK4 of tau y' = x(t) - y
        h, a = t[k + 1] - t[k], t[k]
        f = lambda s, yy: (x0 + (x1 - x0) * s / dt - yy) / tau  # noqa: E731
        k1 = f(a, y)
        k2 = f(a + h / 2, y + h / 2 * k1)
        k3 = f(a + h / 2, y + h / 2 * k2)
        k4 = f(a + h, y + h * k3)
        y += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
    assert lag_step(y0, x0, x1, dt, tau) == pytest.approx(y, rel=1e-10)


def _lag_step_exact(y: float, x0: float, x1: float, dt: float, tau: float) -> float:
    """:func:`lag_step` in exact rationals of its series (``h = dt / tau`` small: to 1e-30)."""
    from fractions import Fraction as Fr

    h = Fr(dt) / Fr(tau)
    e = sum((-1) ** (k + 1) * h**k / Fr(__import__("math").factorial(k)) for k in range(1, 12))  # 1 - exp(-h)
    c = sum((-1) ** k * h ** (k - 1) / Fr(__import__("math").factorial(k)) for k in range(2, 13))  # 1 - e / h
    return float(Fr(y) + e * (Fr(x0) - Fr(y)) + c * (Fr(x1) - Fr(x0)))


@pytest.mark.parametrize("tau", [1.0, 1e3, 1e6, 1e9, 1e12, 1e13, 1e14, 1e16, 1e20])
def test_a_long_lag_holds_its_reading_to_the_last_digit(tau: float) -> None:
    """A lag far longer than the period barely moves: 1 - (tau / dt)(1 - exp(-dt / tau)) lost
    every digit near dt / tau = 1e-16 (a lag of 1e13 s at 2 ms stepped by a third of the input's
    change, one of 1e20 s tracked the input as no lag at all)."""
    dt, y, x0, x1 = 2e-3, 1.0, 2.0, 5.0
    assert lag_step(y, x0, x1, dt, tau) == pytest.approx(_lag_step_exact(y, x0, x1, dt, tau), rel=1e-12, abs=1e-15)


def test_a_lag_whose_ratio_to_the_period_overflows_reads_finite() -> None:
    """tau / dt past the float range (lag_time 1e305 s, a 1 us period) made inf * 0 = NaN readings."""
    assert lag_step(1.0, 2.0, 5.0, 1e-6, 1e305) == 1.0
    assert lag_step(1.0, 2.0, 5.0, 1e-6, 1e308) == 1.0
    assert lag_step(1.0, 2.0, 5.0, 1e-3, 1e-300) == 5.0  # a vanishing lag: the input
    env = MagLevEnv(effects={"sensor_lag": {"lag_time": 1e305}}, control_period=1e-6, randomize=False,
                    episode_seconds=1e-4, sensor={"ideal": True})
    obs, _ = env.reset(seed=0)
    first = obs[0]
    for _ in range(20):
        obs, r, *_ = env.step(np.ones(1, np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(r)
    assert obs[0] == pytest.approx(first, abs=1e-6)  # the reading held


def test_sensor_lag_delays_the_reading_and_ambient_light_offsets_and_flickers_it() -> None:
    kw = dict(randomize=False, sensor={"ideal": True}, drive={"ideal": True})
    base, lag = MagLevEnv(**kw), MagLevEnv(effects=["sensor_lag"], **kw)
    base.reset(seed=0)
    lag.reset(seed=0)
    for _ in range(20):  # duty 0: the ball falls, the gap grows, the reading drops
        ob, *_ = base.step(np.zeros(1, np.float32))
        ol, *_ = lag.step(np.zeros(1, np.float32))
    assert ol[0] > ob[0]  # the lagged reading is behind the falling one
    light = MagLevEnv(effects={"ambient_light": {"ambient_drift": 0.0}}, **kw)
    light.reset(seed=0)
    vs, diffs = [], []
    for _ in range(500):  # full duty holds the ball at the face: a constant gap
        o, _, _, _, info = light.step(np.ones(1, np.float32))
        vs.append(o[0] * light.sensor.v_range)
        diffs.append(vs[-1] - light.sensor.voltage(info["gap"]))
    diffs = np.array(diffs[100:])
    assert diffs.mean() == pytest.approx(light.sensor_effects.ambient_offset, abs=2e-3)
    spectrum = np.abs(np.fft.rfft(diffs - diffs.mean()))
    freqs = np.fft.rfftfreq(diffs.size, light.dt)
    assert freqs[np.argmax(spectrum)] == pytest.approx(100.0, abs=1.0)  # twice the mains frequency


# -- envs -----------------------------------------------------------------------------------
def test_single_and_batched_env_agree_with_every_effect_randomised() -> None:
    single, batched = MagLevEnv(effects=ALL), MagLevVectorEnv(1, effects=ALL)
    o1, i1 = single.reset(seed=11)
    o2, i2 = batched.reset(seed=11)
    assert np.array_equal(o1, o2[0]) and i1["effects"]["start_temperature"] == i2["effects"]["start_temperature"][0]
    assert 20.0 <= i1["effects"]["start_temperature"] <= 50.0
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.uniform(0.2, 0.5, 1).astype(np.float32)
        o1, r1, *_ = single.step(a)
        o2, r2, *_ = batched.step(a[None])
        assert np.array_equal(o1, o2[0]) and r1 == r2[0]
    assert single.substeps > 10  # the eddy loop's fast mode sets the sub-steps


def test_a_long_episode_shows_the_thermal_drift() -> None:
    """A minute-long episode with a fast-warming winding: holding the ball needs more duty as
    the winding warms and its resistance rises."""
    env = MagLevVectorEnv(1, randomize=False, obs_mode="state", episode_seconds=120.0, control_period=0.005,
                          sensor={"ideal": True}, drive={"ideal": True},
                          effects={"thermal": {"heat_capacity": 20.0}})
    assert env.max_steps == 24000
    obs, _ = env.reset(seed=0)
    r = float(env.params.z_nominal)
    eq = physics.equilibrium(env.params, gap=r)
    from agents.lqr import design

    K = design(env.params, r, env.dt).K[0, :3]
    duties = []
    for _ in range(12000):  # 60 s
        d = env.decode_obs(obs)
        x = np.array([d["gap"][0], d["velocity"][0], d["current"][0]])
        w = float(np.clip(eq.duty - K @ (x - eq.x), 0.0, 1.0))
        obs, _, term, trunc, info = env.step(np.array([[w]]))
        assert not term[0]
        duties.append(info["duty"][0])
    T = float(env._members[0]["temperature"])
    assert 25.0 < T < 45.0  # warming towards its steady state
    drift = np.mean(duties[-200:]) / np.mean(duties[:200])
    assert drift == pytest.approx((1 + ALPHA_COPPER * (T - 20)), rel=0.02)  # duty ~ R(T) i


def test_the_physics_api_steps_a_thermal_envs_states_at_the_envs_substeps() -> None:
    """A model-based controller reproduces the env's plant step with ``physics.rk4_step`` at
    ``env.substeps``: the API checks an explicit count at the winding's temperature rounded up
    to its 25 C band, so the env chooses its sub-steps for that band too. The textbook coil
    (``R / L = 100 1/s`` at 20 C, ``|lambda h| = 0.2`` at one sub-step of 2 ms) needed 2 once
    warmer than 20 C, and the API refused the env's one at its own start state."""
    env = MagLevEnv(preset="textbook", randomize=False, effects=["thermal"], sensor={"ideal": True})
    env.reset(seed=0)
    assert physics.substeps_for(env.params, env.dt, ["thermal"], 25.0) <= env.substeps
    names = physics.state_names(env.params, env.effects.plant)
    x = np.array([env.plant_state[k] for k in names])
    for w in (0.6, 0.4, 0.55):
        info = env.step(np.array([w], dtype=np.float32))[4]
        x = physics.rk4_step(env.params, x, env.params.coil_voltage(info["duty"]), env.dt, env.substeps,
                             effects=env.effects.plant)
        np.testing.assert_array_equal(x, [env.plant_state[k] for k in names])


def test_a_long_episode_keeps_the_sub_steps_of_the_winding_it_warms() -> None:
    """The env chooses its sub-steps for the hottest winding an episode can reach, not only its
    start: a coil warming past its start's 25 C band over a long episode keeps ``|lambda h|``
    within the bound, and ``physics.rk4_step`` takes ``env.substeps`` at the warm state. At 20 ms
    the env took 5 (the coil at 25 C) and the API refused them once the held coil passed 25 C
    (6 needed at its 50 C band)."""
    env = MagLevVectorEnv(1, randomize=False, obs_mode="state", episode_seconds=30.0, control_period=0.02,
                          sensor={"ideal": True}, drive={"ideal": True},
                          effects={"thermal": {"heat_capacity": 2.0}})  # tau_th about 12 s
    obs, _ = env.reset(seed=0)
    r = float(env.params.z_nominal)
    eq = physics.equilibrium(env.params, gap=r)
    from agents.lqr import design

    K = design(env.params, r, env.dt).K[0, :3]
    names = physics.state_names(env.params, env.effects.plant)
    for _ in range(750):  # 15 s: the winding near its steady state, 41.7 C
        d = env.decode_obs(obs)
        w = float(np.clip(eq.duty - K @ (np.array([d["gap"][0], d["velocity"][0], d["current"][0]]) - eq.x), 0.0, 1.0))
        x = np.array([env.plant_state[k][0] for k in names])
        obs, _, term, _, info = env.step(np.array([[w]]))
        assert not term[0]
    assert x[-1] > 35.0
    assert physics.substeps_for(env.params, env.dt, ["thermal"], physics.dynamics.temperature_band(x[-1])) <= env.substeps
    x1 = physics.rk4_step(env.params, x, env.params.coil_voltage(info["duty"][0]), env.dt, env.substeps,
                          effects=env.effects.plant)
    np.testing.assert_array_equal(x1, [env.plant_state[k][0] for k in names])


def test_a_cold_winding_in_a_warm_room_keeps_the_sub_steps_of_the_temperature_the_air_warms_it_to() -> None:
    """A winding starting below the ambient temperature is warmed by the air as well as by its
    heat: without any current (the least an episode warms it) it follows ``T_amb + (T_start -
    T_amb) exp(-t / tau_th)``, to 64 C after 120 s from -100 C in a 150 C room here. The env's
    sub-steps hold there and ``physics.rk4_step`` takes them; counted with the heat alone, the
    env took 6 at 10 ms where that winding needs 7, and the API refused them."""
    ep = physics.preset("textbook").effect_params
    thermal = {"heat_capacity": 0.1 * ep.heat_capacity, "start_temperature": -100.0, "ambient_temperature": 150.0}
    env = MagLevVectorEnv(1, preset="textbook", randomize=False, episode_seconds=120.0, control_period=0.01,
                          effects={"thermal": thermal})
    env.reset(seed=0)
    tau = thermal["heat_capacity"] * ep.thermal_resistance
    reached = 150.0 - 250.0 * np.exp(-120.0 / tau)
    assert reached > 60.0
    assert physics.substeps_for(env.params, env.dt, ["thermal"], physics.dynamics.temperature_band(reached)) <= env.substeps
    names = physics.state_names(env.params, env.effects.plant)
    x = np.array([env.plant_state[k][0] for k in names])
    x[-1] = reached
    assert np.isfinite(physics.rk4_step(env.params, x, 0.0, env.dt, env.substeps, effects=env.effects.plant)).all()


def test_hafners_bipolar_drive_spans_both_polarities() -> None:
    env = MagLevEnv(preset="hafner", drive={"bipolar": True, "pwm_bits": None}, randomize=False)
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([-1.0], np.float32))
    assert info["duty"] == -1.0 and info["voltage"] == pytest.approx(-60.0)
    assert env.decode_obs(env.step(np.array([-0.25], np.float32))[0])["prev_duty"] == pytest.approx(-0.25, abs=1e-6)
    p = env.params
    assert physics.derivatives(p, [0.0065, 0.0, 1.0], -30.0)[2] < 0  # a negative voltage is in its range
    with pytest.raises(ValueError, match="outside the drive's range"):
        physics.derivatives(physics.preset("hafner"), [0.0065, 0.0, 1.0], -30.0)


def test_a_blocking_diode_creates_no_energy():
    """At zero current the freewheeling diode blocks: winding 2 of the two-coil plant at duty 0
    opens once its current is gone, and winding 1 settles at its own R-L circuit's current
    (duty 0.1: (0.1 E - 0.9 V_d) / R1, within the supply's sag); the one-coil eddy loop decays
    to nothing with the coil's current blocked. (A held current crept off zero by rounding and
    the clamp kicked the coupled winding back each sub-step: +79 %, 0.14 W from nothing.)"""
    p2 = physics.two_coil_preset("mls")
    ep = p2.effect_params
    u = np.tile([float(p2.coil_voltage(0.1)), 0.0], (2500, 1))
    books = energy.effect_books(p2, np.array([0.02, 0.0, 0.3, 1.0]), u, 0.002, effects=["power_stage"])
    assert books.x[3, -1] == 0.0
    assert books.x[2, -1] == pytest.approx((0.1 * float(p2.E) - 0.9 * ep.diode_drop) / float(p2.R), rel=3e-3)
    assert books.relative_residual < 1e-5
    p = physics.preset("mls")
    books = energy.effect_books(p, np.array([0.02, 0.0, 1.0, 0.0]), np.zeros(5000), 0.002, effects=["eddy", "power_stage"])
    assert books.x[2, -1] == 0.0 and abs(books.x[3, -1]) < 1e-12 and books.relative_residual < 1e-6


def test_a_bipolar_drive_limits_the_currents_magnitude():
    p = physics.preset("hafner").replace(bipolar=True)
    limit = float(p.effect_params.current_limit)
    x = np.array([0.015, 0.0, 0.0])
    for _ in range(300):
        x = physics.rk4_step(p, x, float(p.coil_voltage(-1.0)), 0.01, effects=["power_stage"])
    assert -limit * 1.005 < x[2] < -limit * 0.995


@pytest.mark.parametrize("name", CO_ENERGY_PRESETS)
def test_the_books_count_the_impact_at_the_face(name):
    """Full duty pulls the ball to the face: the inelastic stop takes its kinetic energy, which
    the books keep as stop_loss, and the balance still closes."""
    p = physics.preset(name)
    eq = physics.equilibrium(p, gap=float(p.z_nominal), effects=["drag"])
    books = energy.effect_books(p, eq.x, np.full(60, float(p.coil_voltage(1.0))), 0.002, effects=["drag"], substeps=50)
    assert books.x[0, -1] == 0.0 and books.stop_loss[-1] > 1e-3
    assert books.relative_residual < 1e-6


def test_the_two_coil_core_saturates_at_the_coils_flux():
    """lambda_s is the iron's: referred to winding 1 (3/4 of the turns), 3/4 of the coil's."""
    one, two = physics.preset("mls"), physics.two_coil_preset("mls")
    assert two.effect_params.saturation_flux == pytest.approx(0.75 * one.effect_params.saturation_flux, rel=1e-12)


def test_the_books_close_with_one_winding_limited_and_the_other_blocked():
    """Winding 1 at its current limit while winding 2's diode holds it at 0: each held
    current's voltage is the one that holds it with the other held too, so the books close,
    and what winding 2 is commanded while it is blocked changes nothing."""
    p = physics.two_coil_preset("mls")
    runs = []
    for u2 in (0.0, 0.5):
        u = np.zeros((400, 2))
        u[:, 0], u[:, 1] = 12.0, u2
        runs.append(energy.effect_books(p, np.array([0.01, 0.0, 0.6, 0.0]), u, 1e-3,
                                        effects={"power_stage": {"current_limit": 1.5}}))
    for books in runs:
        assert books.x[3].min() == 0.0 and abs(books.x[2, -1] - 1.5) < 0.01
        assert np.max(np.abs(books.residual)) < 1e-5
    assert runs[0].electrical_input[-1] == pytest.approx(runs[1].electrical_input[-1], rel=1e-12)


def test_the_diodes_clamp_takes_energy_and_creates_none():
    """A unipolar two-coil plant switched 0/1 at random: the sub-step that carries a current
    past zero is clamped keeping the other winding's flux linkage, so the clamp takes a little
    energy (stop_loss >= 0) instead of creating it (it made -0.65 J against 0.6 J of net input at
    the env's 13 sub-steps), and the books close as the sub-steps shrink."""
    p = physics.two_coil_preset("mls").replace(unipolar=True)
    u = np.asarray(p.coil_voltage(np.random.default_rng(0).choice([0.0, 1.0], (1500, 2))), float)
    coarse = energy.effect_books(p, np.array([0.0, 0.0, 0.5, 0.0]), u, 0.002, force=-5.0, substeps=13)
    fine = energy.effect_books(p, np.array([0.0, 0.0, 0.5, 0.0]), u, 0.002, force=-5.0, substeps=52)
    assert coarse.x[2:4].min() == 0.0
    assert 0.0 <= fine.stop_loss[-1] <= coarse.stop_loss[-1] < 1e-3
    assert fine.relative_residual < 1e-4 < coarse.relative_residual < 3e-3


def test_both_windings_limits_act_together():
    """The drive's limits of the two windings solved together: with winding 2 held at its limit,
    winding 1 at full duty conducts (its diode had been left blocking, the ball falling with both
    windings at full duty), a current at its limit never rises past it (it did, +19 A/s, when the
    other winding's limit changed its equation), and the sub-step that crosses the limit lands on
    it (the two-coil plant's fast differential mode overshot a 2 A limit by 16-20 %, then held)."""
    env = gym.make("MagLevTwoCoil-v0", effects={"power_stage": {"current_limit": 3.0}}, randomize=False)
    env.reset(seed=0)
    for k in range(60):
        *_, terminated, _, info = env.step(np.array([0.0, 1.0] if k < 10 else [1.0, 1.0], np.float32))
        if terminated:
            break
    assert terminated and info["gap"] == 0.0 and info["current"] > 1.0  # pulled up to the face
    p2 = physics.two_coil_preset("mls")
    effects = {"power_stage": {"current_limit": 2.0}, "thermal": {}}
    d = physics.derivatives(p2, [0.0171, 0.100, 2.0, 2.0, 54.5], [10.40, 7.81], effects=effects)
    assert d[2] <= 0.0 and d[3] <= 0.0
    eq = physics.equilibrium(p2, gap=0.008, effects=["power_stage"])
    books = energy.effect_books(p2, eq.x, np.tile([0.0, float(p2.E)], (30, 1)), 0.002, effects=["power_stage"])
    assert 2.0 <= books.x[3].max() < 2.001 and books.relative_residual < 1e-6
    rng = np.random.default_rng(0)  # random commands, half of them full: 16-20 % over the limit unsplit
    for _ in range(5):
        u = rng.uniform(0.0, float(p2.E), (40, 2))
        u[rng.random(40) < 0.5] = float(p2.E)
        books = energy.effect_books(p2, eq.x, u, 0.002, effects=["power_stage"])
        assert np.abs(books.x[2:4]).max() < 2.0 * 1.005


def test_the_thermal_equilibrium_with_winding_2s_duty_given():
    """Winding 2 at a given duty carries u2 / R2(T): the closed form for currents that do not
    depend on R put the steady temperature 29 K too high (dT/dt -0.029 K/s there)."""
    p2 = physics.two_coil_preset("mls")
    eq = physics.equilibrium(p2, gap=0.008, effects=["thermal"], duty2=0.3)
    d = physics.derivatives(p2, eq.x, eq.voltage, effects=["thermal"])
    assert abs(d[4]) < 1e-9 and np.max(np.abs(d[:4])) < 1e-9
    assert eq.x[4] == pytest.approx(73.68, abs=0.01)


def test_the_step_info_power_is_the_windings_ohmic_loss_at_their_temperature():
    """The harness's power metric was R_20 i^2 of winding 1 from the reset info: 14 % low on the
    warm-coil scenario's 60 C coil, the coil's R - R_s ignored under power_stage, winding 2 of
    the two-coil plant left out. The step info's power is the plant's own loss."""
    from maglev_gym.envs import MagLevTwoCoilVectorEnv

    cold = MagLevEnv(randomize=False)
    cold.reset(seed=0)
    info = cold.step(np.array([0.34], np.float32))[4]
    assert info["power"] == pytest.approx(float(MLS.R) * info["current"] ** 2, rel=1e-12)
    warm = MagLevVectorEnv(2, randomize=False, effects={"thermal": {"start_temperature": 60.0}, "power_stage": {}})
    warm.reset(seed=0)
    for _ in range(3):
        info = warm.step(np.full((2, 1), 0.34))[4]
    T = warm._members["temperature"]
    R_coil = (float(MLS.R) - float(warm.params.effect_params.supply_resistance)) * (1 + ALPHA_COPPER * (T - T_REF))
    np.testing.assert_allclose(info["power"], R_coil * info["current"] ** 2, rtol=1e-12)
    assert np.all(T > 59.9)
    two = MagLevTwoCoilVectorEnv(2, randomize=False)
    two.reset(seed=0)
    info = two.step(np.full((2, 2), 0.2))[4]
    p2 = two.params
    np.testing.assert_allclose(info["power"], float(p2.R) * info["current"] ** 2
                               + float(p2.second_winding.R) * info["current2"] ** 2, rtol=1e-12)
    assert np.all(float(p2.second_winding.R) * info["current2"] ** 2 > 0.1 * info["power"])


#: the step info's keys without the thermal effect (and the default env's, in this order)
PLAIN_INFO = ("gap", "velocity", "current", "reference", "duty", "voltage", "power")


@pytest.mark.parametrize("effects, has_temperature", [(None, False), (["eddy", "drag"], False), (["sensor_lag"], False),
                                                      (["thermal"], True), (ALL, True)])
def test_the_step_info_has_the_winding_temperature_only_with_thermal_on(effects, has_temperature):
    """A long-horizon user sees the winding's drift in the step info: ``temperature`` [C], the
    plant state ``T``, in the single, the batched (and its NEXT_STEP start's) and the two-coil
    env; without ``thermal`` the info keeps its keys and their order."""
    from gymnasium.vector import AutoresetMode

    from maglev_gym.envs import MagLevTwoCoilEnv

    want = PLAIN_INFO + (("temperature",) if has_temperature else ())
    single = MagLevEnv(effects=effects)
    single.reset(seed=3)
    info = single.step(np.array([0.35], np.float32))[4]
    assert tuple(info) == want
    if has_temperature:
        assert info["temperature"] == single.plant_state["T"]
    batched = MagLevVectorEnv(2, effects=effects, autoreset_mode=AutoresetMode.NEXT_STEP)
    batched.reset(seed=3)
    info = batched.step(np.full((2, 1), 1.0))[4]  # full duty: each ball hits the magnet
    assert tuple(key for key in info if not key.startswith("_")) == want
    if has_temperature:
        np.testing.assert_array_equal(info["temperature"], batched.plant_state["T"])
        assert np.all(info["_temperature"])
        for _ in range(500):
            _, _, term, _, info = batched.step(np.full((2, 1), 1.0))
            if np.all(term):
                break
        assert np.all(term)
        info = batched.step(np.full((2, 1), 0.35))[4]  # the NEXT_STEP start: its info entries the start's
        np.testing.assert_array_equal(info["temperature"], batched._members["episode"]["T0"])
    if effects == ["eddy", "drag"]:
        return  # the two-coil plant's second winding is the eddy loop's place
    two = MagLevTwoCoilEnv(effects=effects, randomize=False)
    two.reset(seed=3)
    info = two.step(np.array([0.2, 0.2], np.float32))[4]
    assert tuple(info) == PLAIN_INFO + ("current2", "duty2", "voltage2") + (("temperature",) if has_temperature else ())
    if has_temperature:
        assert info["temperature"] == two.plant_state["T"]


def test_the_step_infos_temperature_rises_under_a_held_current_by_the_heat_balance():
    """docs/effects.md's ``C_th dT/dt = R(T) i^2 - (T - T_amb) / R_th``: a winding holding the
    ball (an LQR hold at the nominal gap, a fast-warming winding, tau_th about 12 s) warms every
    period by its ohmic loss (the info's ``power``) less what it gives the air, towards the
    steady state ``T_amb + R_th R(T) i^2`` and not past it; the single env's info is the
    batch of one's."""
    kw = dict(randomize=False, obs_mode="state", episode_seconds=10.0, control_period=0.02, sensor={"ideal": True},
              drive={"ideal": True}, effects={"thermal": {"heat_capacity": 2.0}})
    single, batched = MagLevEnv(**kw), MagLevVectorEnv(1, **kw)
    obs, _ = single.reset(seed=0)
    batched.reset(seed=0)
    ep = single.params.effect_params
    r = float(single.params.z_nominal)
    eq = physics.equilibrium(single.params, gap=r)
    from agents.lqr import design

    K = design(single.params, r, single.dt).K[0, :3]
    T, power = [float(single.plant_state["T"])], []
    for _ in range(150):  # 3 s
        d = single.decode_obs(obs)
        w = float(np.clip(eq.duty - K @ (np.array([d["gap"], d["velocity"], d["current"]]) - eq.x), 0.0, 1.0))
        obs, _, term, _, info = single.step(np.array([w], np.float32))
        batch_info = batched.step(np.array([[w]], np.float32))[4]
        assert not term
        assert {key: value[0] for key, value in batch_info.items() if not key.startswith("_")} == info
        T.append(info["temperature"])
        power.append(info["power"])
    T, power = np.array(T), np.array(power)
    assert np.all(np.diff(T) > 0.0) and T[-1] > T[0] + 4.0
    # the heat balance over each period, its loss at the period's mean (the current holds: the loss moves slowly)
    heat = 0.5 * (np.r_[power[0], power[:-1]] + power)
    rate = (heat - (0.5 * (T[1:] + T[:-1]) - ep.ambient_temperature) / ep.thermal_resistance) / ep.heat_capacity
    np.testing.assert_allclose(np.diff(T) / single.dt, rate, rtol=1e-3)  # without the air's share: 23 % off
    steady = physics.equilibrium(single.params, gap=r, effects=["thermal"])
    assert T[-1] < steady.x[3]


def test_the_step_info_power_leaves_out_the_eddy_loops_loss():
    """With eddy currents on, info["power"] is still the driven winding's R1 i^2: the eddy
    loop's loss is in the core, not in the coil the supply drives."""
    env = MagLevEnv(randomize=False, effects=["eddy"])
    env.reset(seed=0)
    for _ in range(3):
        info = env.step(np.array([0.9], np.float32))[4]
    assert info["power"] == pytest.approx(float(env.params.R) * info["current"] ** 2, rel=1e-12)


def test_the_flicker_through_the_sensor_lag_lags_in_phase():
    """The mains flicker reaches the reading through the detector's first-order lag: at
    w = 2 pi 100 Hz its amplitude is flicker / sqrt(1 + (w tau)^2) and its phase is behind by
    atan(w tau) (not ahead). A ball held at the face (a constant gap), ideal sensor, no drift."""
    env = MagLevEnv(randomize=False, sensor={"ideal": True}, drive={"ideal": True},
                    effects={"sensor_lag": {}, "ambient_light": {"ambient_drift": 0.0}})
    env.reset(seed=0)
    fx = env.sensor_effects
    diffs = []
    for _ in range(300):
        o, _, _, _, info = env.step(np.ones(1, np.float32))
        diffs.append(o[0] * env.sensor.v_range - env.sensor.voltage(info["gap"]))
    k = np.arange(1, 301)[100:]  # the reading after step k is at time k dt
    w = 2 * np.pi * 2 * fx.mains_frequency
    A = np.stack([np.sin(w * k * env.dt), np.cos(w * k * env.dt), np.ones(k.size)], 1)
    (a, b, c), *_ = np.linalg.lstsq(A, np.array(diffs[100:]), rcond=None)
    wt = w * fx.lag_time
    assert np.hypot(a, b) == pytest.approx(fx.flicker / np.sqrt(1 + wt * wt), rel=1e-3)
    assert np.arctan2(b, a) == pytest.approx(-np.arctan(wt), abs=1e-3)  # flicker phase 0 unrandomised


def test_the_ambient_drift_is_stationary_with_the_drift_as_its_std():
    """The ambient light's drift is an AR(1) process started from its stationary law: after
    many correlation times the spread of (reading - V(gap)) across members is still
    ambient_drift (its update keeps a^2 + (1 - a^2) = 1)."""
    n = 600
    env = MagLevVectorEnv(n, randomize=False, sensor={"ideal": True}, episode_seconds=1.0,
                          effects={"ambient_light": {"ambient_time": 0.01, "ambient_drift": 0.05, "flicker": 0.0}})
    env.reset(seed=0)
    for _ in range(40):
        obs, _, _, _, info = env.step(np.full((n, 1), 0.4, np.float32))
    diffs = obs[:, 0] * env.sensor.v_range - env.sensor.voltage(info["gap"])
    assert float(np.std(diffs)) == pytest.approx(0.05, rel=0.1)


def test_effect_parameters_refuse_the_edges_of_their_ranges() -> None:
    """The eddy model's lagging fraction lies strictly inside (0, 1) (at 1 no force would act
    at once), and the drive's current limit must be > 0: each edge is refused naming the field."""
    from maglev_gym.physics.effects import default_effect_params

    base = default_effect_params(MLS)
    assert base.replace(eddy_fraction=0.999).eddy_fraction == 0.999
    for value in (0.0, 1.0):
        with pytest.raises(ValueError, match=r"EffectParams.eddy_fraction must lie in \(0, 1\)"):
            base.replace(eddy_fraction=value)
    for value in (0.0, -1.0):
        with pytest.raises(ValueError, match="EffectParams.current_limit must be > 0"):
            base.replace(current_limit=value)


def test_default_effect_parameters_follow_the_documented_rule_per_preset() -> None:
    """docs/effects.md's rule, by hand for textbook (i_hold = 7 A at its nominal gap, R = 1 ohm,
    E = 12 V): R_th = 20 K / (R i_hold^2), C_th = 1120 s / R_th, R_s = 0.1 R and a current limit
    of max(0.8 E / R, 1.5 i_hold) = 10.5 A (the hold bound); hafner takes the 0.8 E / R bound;
    mls its tabulated 2 A and 0.5 ohm."""
    from maglev_gym.physics.effects import default_effect_params

    tb = default_effect_params(physics.preset("textbook"))
    assert tb.thermal_resistance == pytest.approx(20.0 / 49.0, rel=1e-6)
    assert tb.heat_capacity == pytest.approx(1120.0 * 49.0 / 20.0, rel=1e-6)
    assert tb.supply_resistance == pytest.approx(0.1)
    assert tb.current_limit == pytest.approx(10.5, rel=1e-6)
    hafner = default_effect_params(physics.preset("hafner"))
    assert hafner.current_limit == pytest.approx(0.8 * 60.0 / 11.68)
    assert hafner.supply_resistance == pytest.approx(1.168)
    assert (MLS.effect_params.current_limit, MLS.effect_params.supply_resistance,
            MLS.effect_params.ball_diameter) == (2.0, 0.5, 61.25e-3)


def test_a_plant_labelled_mls_gets_the_rule_not_the_mls_rigs_published_values(tmp_path) -> None:
    """The published ball, bridge and supply belong to the built-in ``mls`` preset, not to its
    name: a preset file called ``mls.yaml`` (its name is the file's stem) of another rig, or any
    plant labelled ``mls``, gets the documented rule (a steel sphere of its mass, ``R_s = 0.1 R``,
    ``max(0.8 u(1) / R, 1.5 i_hold)``). Looked up by name, a 0.4 ohm rig in ``mls.yaml`` had
    mls's 0.5 ohm supply, more than its whole R, and the power stage refused it."""
    from maglev_gym.physics.effects import default_effect_params
    from maglev_gym.physics.preset_file import write_preset_file

    other = physics.PlantParams(name="other", m=0.2, R=0.4, E=6.0, magnetics=MLS.magnetics, z_max=0.02, z_nominal=0.008)
    rule = other.effect_params
    assert rule.supply_resistance == pytest.approx(0.04) and rule.ball_diameter < 0.04
    for labelled in (other.replace(name="mls", effect_params=None),
                     physics.preset(write_preset_file(tmp_path / "mls.yaml", other.replace(name="mls")))):
        assert labelled.name == "mls"
        ep = labelled.effect_params
        assert (ep.supply_resistance, ep.current_limit, ep.ball_diameter) == (
            rule.supply_resistance, rule.current_limit, rule.ball_diameter)
        assert default_effect_params(labelled).current_limit == rule.current_limit
    gym.make("MagLev-v0", preset=str(tmp_path / "mls.yaml"), effects=["power_stage"]).reset(seed=0)


def test_the_parameter_table_of_docs_effects_is_what_the_code_derives() -> None:
    """docs/effects.md, "Parameters per preset": every number in the table is
    default_effect_params' value for that preset to the digits printed (half a unit in the last
    place), so that a changed rule or preset leaves no stale table behind."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "effects.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `(\w+)` \| (.*) \|$", text.split("## Parameters per preset")[1].split("\n## ")[0], flags=re.M)
    assert [name for name, _ in rows] == physics.preset_names()
    for name, cells in rows:
        p = physics.preset(name)
        ep = p.effect_params
        L_nom = float(p.magnetics.coefficients(p.z_nominal)[0])
        has_coenergy = name in CO_ENERGY_PRESETS
        code = [ep.heat_capacity, ep.thermal_resistance, ep.heat_capacity * ep.thermal_resistance / 60.0,
                ep.saturation_flux if has_coenergy else None, ep.saturation_flux / L_nom if has_coenergy else None,
                ep.ball_diameter * 1e3, ep.drag_factor, ep.current_limit, p.E / p.R]
        for doc, value in zip(cells.split(" | "), code, strict=True):
            number = doc.split(" ")[0]
            if value is None:
                assert number == "-", (name, doc)
                continue
            mantissa, _, exponent = number.partition("e")
            decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
            half_unit = 0.5 * 10.0 ** (int(exponent or 0) - decimals)
            assert abs(value - float(number)) <= half_unit * (1 + 1e-9), (name, doc, value)


def test_overrides_go_to_their_own_side_and_a_null_start_temperature_is_the_ambient() -> None:
    """A dict of effects splits its overrides: the plant effects' to the plant parameters, the
    measurement effects' to the sensor's; ``start_temperature: None`` is accepted (the winding
    starts at the ambient temperature), not refused as a non-number."""
    from maglev_gym.physics.effects import measurement_overrides, plant_overrides, resolve_effects

    spec = resolve_effects({"thermal": {"heat_capacity": 50.0}, "sensor_lag": {"lag_time": 1e-3}},
                           EFFECT_NAMES)
    assert plant_overrides(spec) == {"heat_capacity": 50.0}
    assert measurement_overrides(spec) == {"lag_time": 1e-3}
    null = resolve_effects({"thermal": {"start_temperature": None}})
    assert null.names == ("thermal",) and null.overrides == {"thermal": {"start_temperature": None}}


def test_the_effect_tables_agree_with_the_effect_names() -> None:
    """An effect and its parameters are named in several tables (docs/architecture.md, "Adding
    an effect"); each must name every effect, and every parameter once, so that a table left
    behind fails here: an effect missing from ``EFFECT_FIELDS`` would take any plant parameter
    as its override, one missing from the reset info's table would never be reported, a
    parameter missing from the record map would be read back nominal into ``sampled_params``."""
    import dataclasses

    from maglev_gym.envs.core import MagLevCore
    from maglev_gym.envs.records import EPISODE_DTYPE
    from maglev_gym.physics.effects import EFFECT_FIELDS, MEASUREMENT_EFFECTS, EffectParams
    from maglev_gym.physics.params import EFFECT_RECORD_FIELDS, PLANT_DTYPE
    from maglev_gym.randomization import EFFECT_RANDOMIZED
    from maglev_gym.sensors import SensorEffects

    assert list(EFFECT_FIELDS) == list(EFFECT_NAMES) and list(EFFECT_RANDOMIZED) == list(EFFECT_NAMES)
    for names, cls in ((PLANT_EFFECTS, EffectParams), (MEASUREMENT_EFFECTS, SensorEffects)):
        listed = [f for name in names for f in EFFECT_FIELDS[name]]
        assert sorted(listed) == sorted(f.name for f in dataclasses.fields(cls) if f.name != "source"), cls
        assert len(listed) == len(set(listed)), cls  # each parameter under one effect
    for name, fields in EFFECT_RANDOMIZED.items():
        assert set(fields) <= set(EFFECT_FIELDS[name]), name
    # the record map: EffectParams fields onto PLANT_DTYPE fields, one to one
    assert set(EFFECT_RECORD_FIELDS) <= {f for name in PLANT_EFFECTS for f in EFFECT_FIELDS[name]}
    assert set(EFFECT_RECORD_FIELDS.values()) <= set(PLANT_DTYPE.names)
    assert len(set(EFFECT_RECORD_FIELDS.values())) == len(EFFECT_RECORD_FIELDS)
    # the reset info: every effect, each randomised parameter under its own name (drag's as the
    # derived drag_factor), read from the record field that holds it
    info = MagLevCore._EFFECT_INFO
    assert {name for name, _, _ in info} == set(EFFECT_NAMES)
    for name, fields in EFFECT_RANDOMIZED.items():
        keys = {key for n, key, _ in info if n == name}
        assert {"drag_factor" if f == "drag_coefficient" else f for f in fields} <= keys, name
    for name, key, where in info:
        if where.startswith("plant."):
            assert where == "plant." + ("drag_k" if key == "drag_factor" else EFFECT_RECORD_FIELDS[key]), (name, key)
        else:
            assert where in EPISODE_DTYPE.names, (name, key)


def test_the_plant_record_carries_every_effect_parameter_there_and_back() -> None:
    """``PlantParams.from_records`` inverts ``records`` for every effect parameter the record
    holds (``env.sampled_params`` reads an episode's plant back so: a parameter written but not
    read gave the preset's value where the episode ran a drawn one); the start temperature
    lives in the episode record, the ball and the air in ``drag_k``."""
    import dataclasses

    from maglev_gym.physics.params import EFFECT_RECORD_FIELDS

    ep = MLS.effect_params
    changed = {f: getattr(ep, f) * (1.0 + 0.01 * (k + 1)) for k, f in enumerate([*EFFECT_RECORD_FIELDS, "drag_coefficient"])}
    p = MLS.replace(effect_params=ep.replace(**changed))
    back = physics.PlantParams.from_records(MLS, p.records(1)).effect_params
    for f, value in changed.items():
        assert float(np.asarray(getattr(back, f))[0]) == pytest.approx(value, rel=1e-12), f
    kept = {f.name for f in dataclasses.fields(ep)} - set(changed) - {"source"}
    assert kept == {"start_temperature", "ball_diameter", "air_density"}


def test_every_randomised_effect_parameter_is_drawn_per_member_within_its_range() -> None:
    """Issue 21's "randomised per episode when on, with ranges in RandomizationConfig"."""
    _, nominal = MagLevVectorEnv(1, effects="all", randomize=False).reset(seed=0)
    venv = MagLevVectorEnv(64, effects="all", randomization={"effects": 0.2, "winding_warmup": (0.0, 30.0)})
    _, info = venv.reset(seed=0)
    drawn = {k: np.asarray(v, float) for k, v in info["effects"].items() if not k.startswith("_")}
    nom = {k: float(np.asarray(nominal["effects"][k])[0]) for k in drawn}
    for k, v in drawn.items():
        assert np.unique(v).size > 32, k  # a draw per member
        if k == "start_temperature":  # T_amb + U(winding_warmup)
            assert np.all((v >= nom[k]) & (v <= nom[k] + 30.0)) and v.max() - v.min() > 15.0
        elif k == "ambient_offset":  # U(0, 2 A_0)
            assert np.all((v >= 0.0) & (v <= 2.0 * nom[k])) and v.max() > 1.5 * nom[k]
        else:  # +-RandomizationConfig.effects
            assert np.all(np.abs(v / nom[k] - 1.0) <= 0.2 + 1e-12), k
            assert np.ptp(v / nom[k]) > 0.25, k
    _, again = venv.reset()  # and a new draw per episode
    assert not np.array_equal(np.asarray(again["effects"]["heat_capacity"]), drawn["heat_capacity"])


def test_a_start_past_the_current_limit_starts_at_the_limit() -> None:
    """At 19.9 mm the hold needs 2.38 A, past mls's 2 A limit: the start carried 2.38 A, and the
    limit, which holds a current it finds above it, kept it there at full duty. The start now
    carries the limit (the ball then falls to the end of travel), and a reset state past the
    lowest limit the episodes can draw is refused."""
    env = gym.make("MagLev-v0", effects=["power_stage"], randomize=False)
    _, info = env.reset(seed=0, options={"start_gap": 0.0199})
    assert info["state"][2] == pytest.approx(2.0)
    for _ in range(5):
        _, _, terminated, _, info = env.step(np.array([1.0], np.float32))
        assert info["current"] <= 2.0 + 1e-9
    with pytest.raises(ValueError, match=r"current 2\.2 A must lie in \[0, 2\] A .*the drive's current limit"):
        env.reset(options={"state": [0.01, 0.0, 2.2]})
    two = gym.make("MagLevTwoCoil-v0", effects=["power_stage"], randomize=False)
    with pytest.raises(ValueError, match=r"current2 .* must lie in \[0, 2\] A"):
        two.reset(options={"state": [0.01, 0.0, 0.5, 2.2]})
    # randomised plants draw the limit down to (1 - 0.2) 2 A: a start above 1.6 A could begin past
    # an episode's limit, so the bound is the lowest limit the episodes can draw
    _, info = two.reset(seed=0, options={"start_gap": 0.015})  # winding 2's hold (3.13 A) starts on it too
    assert info["state"][3] == pytest.approx(2.0) and info["state"][2] < 2.0
    drawn = gym.make("MagLev-v0", effects=["power_stage"])
    with pytest.raises(ValueError, match=r"current 1\.9 A must lie in \[0, 1\.6\] A"):
        drawn.reset(seed=0, options={"state": [0.01, 0.0, 1.9]})


def test_a_current_past_the_limit_at_the_start_is_not_brought_down_to_it() -> None:
    """The power stage holds a current it finds above its limit, it does not bring it down: a
    step from 2.38 A (mls's limit 2 A) at full duty keeps it, and at half duty it decays by the
    winding's own equation (to 2.29 A in 2 ms), not put on the limit that only a current crossing
    it from below is held at."""
    p = physics.preset("mls")
    full = physics.rk4_step(p, np.array([0.0199, 0.0, 2.38]), float(p.coil_voltage(1.0)), 0.002, effects=["power_stage"])
    assert full[2] == pytest.approx(2.38, rel=1e-9)
    half = physics.rk4_step(p, np.array([0.0199, 0.0, 2.38]), float(p.coil_voltage(0.5)), 0.002, effects=["power_stage"])
    assert 2.2 < half[2] < 2.35
    p2 = physics.two_coil_preset("mls")  # winding 2's too (it was put on the limit, 2 A, pulling winding 1 up)
    two = physics.rk4_step(p2, np.array([0.01, 0.0, 0.5, 2.38]), np.array([0.5, 1.0]) * float(p2.E), 0.002,
                           effects=["power_stage"])
    assert two[3] == pytest.approx(2.38, rel=1e-9) and two[2] < 0.65


@pytest.mark.parametrize("control_period", [0.002, 0.005, 0.02])
def test_a_ball_that_hits_the_face_at_the_current_limit_stays_on_the_limit(control_period) -> None:
    """khalil's ball flying at the face with the current on its 12 A limit at full duty: the
    approach's back-EMF pulls the current below the limit, the stop takes it away and the
    current rises past the limit within the sub-step, a crossing the split at the limit did not
    see (it starts on the limit): 12.06 A at 2 ms, 12.15 A at 5 and 20 ms. It lands on the limit."""
    env = MagLevEnv(preset="khalil", randomize=False, effects=["power_stage"], control_period=control_period)
    env.reset(seed=0, options={"state": [0.0012, -1.75, 11.9996]})
    limit = float(env.params.effect_params.current_limit)
    _, _, terminated, _, info = env.step(np.array([1.0], np.float32))
    assert terminated and info["gap"] == 0.0
    assert limit - 1e-9 <= info["current"] <= limit


def test_a_one_way_drive_refuses_a_reversed_start_current() -> None:
    """A unipolar drive (the rig's) or power_stage's freewheeling diode carries no reversed
    current, but reset(options={"state": ...}) started one (-0.5 A), which the first sub-step's
    clamp then zeroed; it is refused. A bipolar drive and the seed's drive still take it."""
    for env, state in ((MagLevEnv(randomize=False, effects=["power_stage"]), [0.01, 0.0, -0.5]),
                       (MagLevEnv(randomize=False, preset="data/uaq-levitador/rig.yaml"), [0.01, 0.0, -0.3]),
                       (gym.make("MagLevTwoCoil-v0", randomize=False, effects=["power_stage"]), [0.01, 0.0, 0.5, -0.5])):
        with pytest.raises(ValueError, match=r"must lie in \[0, .*one-way"):
            env.reset(seed=0, options={"state": state})
    for env in (MagLevEnv(randomize=False), MagLevEnv(randomize=False, preset="hafner", effects=["power_stage"],
                                                      drive={"bipolar": True})):
        _, info = env.reset(seed=0, options={"state": [0.01, 0.0, -0.5]})
        assert info["state"][2] == -0.5


def test_a_start_at_a_stop_moving_into_it_is_refused() -> None:
    """reset(options={"state": (0, -3.1, i)}) started the ball at the face moving into it, and
    the step kept that velocity (info velocity -3.1 m/s at gap 0); at the end of travel too.
    Both are refused; a ball at a stop at rest or leaving it still starts."""
    env = MagLevEnv(randomize=False)
    for state in ([0.0, -0.1, 0.5], [0.02, 0.1, 0.5]):
        with pytest.raises(ValueError, match="points into the stop"):
            env.reset(seed=0, options={"state": state})
    for state in ([0.0, 0.0, 0.5], [0.0, 0.1, 0.5], [0.02, -0.1, 0.5]):
        env.reset(seed=0, options={"state": state})


def test_winding_2_s_start_current_is_bounded_by_its_own_range_and_the_limit() -> None:
    """Winding 2 (R2 = 1.21 ohm on mls) has a sense range of 15.1 A; with the power stage's
    limit raised to 10 A a reset state starting it at 8 A was refused by winding 1's
    full-duty range (5.04 A), which does not bound winding 2."""
    env = gym.make("MagLevTwoCoil-v0", effects={"power_stage": {"current_limit": 10.0}}, randomize=False)
    _, info = env.reset(seed=0, options={"state": [0.01, 0.0, 0.5, 8.0]})
    assert info["state"][3] == pytest.approx(8.0)
    with pytest.raises(ValueError, match=r"current2 .* must lie in \[-?0?\S*, 10\] A"):
        env.reset(options={"state": [0.01, 0.0, 0.5, 10.5]})


def test_the_books_take_the_sub_steps_rk4_step_takes_for_a_warm_winding() -> None:
    """The books chose their sub-steps at the start temperature itself, ``rk4_step`` and the
    envs at the top of its 25 C band (``dynamics.temperature_band``): on the two-coil mls plant
    at 1 C, 12 against 13 per 2 ms, so the books followed another trajectory than the API's."""
    p = physics.two_coil_preset("mls")
    x0 = np.array([0.008, 0.0, 0.5, 0.2, 1.0])
    u = np.tile(p.coil_voltage(np.array([0.6, 0.3])), (3, 1))
    books = energy.effect_books(p, x0, u, 0.002, effects=["thermal"])
    x = x0
    for k in range(3):
        x = physics.rk4_step(p, x, u[k], 0.002, effects=["thermal"])
        np.testing.assert_array_equal(books.x[:, k + 1], x)


def test_an_rk4_stage_past_the_face_sees_the_field_at_the_face():
    """A fast approach's RK4 stage can land past the magnet face (z < 0); the field was taken
    there, where the offset-inverse law has its pole (z = -x_inf): saturated to an incremental
    inductance of 0, the env's step raised ZeroDivisionError (hafner, saturation, a 50 ms
    control period and a strong upward pull). The ball is on the face: its field is the face's."""
    p = physics.preset("hafner")
    x = np.array(physics.equilibrium(p, gap=0.0065, effects=["saturation"]).x, float)
    x[0], x[1] = 0.004, -(0.004 + p.magnetics.x_inf) * 600  # the second stage (h/2 = 1/600 s) lands on the pole
    for effects in (None, ["saturation"]):
        out = physics.rk4_step(p, x if effects else x[:3], 0.0, 0.01, substeps=3, force=-392.4, effects=effects)
        assert np.all(np.isfinite(out)) and out[0] == 0.0 and out[1] == 0.0 and 0.0 < out[2] < 2.0
