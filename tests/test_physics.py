"""The plant model and analysis API against the seed documents and plant-data.md."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from maglev_gym import physics

PRESET_NAMES = physics.preset_names()
#: the presets whose law has a magnetic co-energy (seed 000's Euler-Lagrange model; not seed 001's
#: textbook law), every one a new preset adds included
CO_ENERGY_PRESETS = [n for n in physics.preset_names() if not isinstance(physics.preset(n).magnetics, physics.TextbookMagnetics)]


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


# ---------------------------------------------------------------------------------------------
# seed 001: textbook model at u0 = 7 V


@pytest.fixture
def textbook_eq():
    p = physics.preset("textbook")
    return p, physics.equilibrium(p, voltage=7.0)


def printed(value: float, digits: str) -> float:
    """Half a unit in the last place of a number the seed prints as ``digits`` (``"-2.803"``:
    5e-4): the tolerance that holds a result to every digit the seed gives."""
    decimals = len(digits.split(".")[1]) if "." in digits else 0
    assert float(digits) == value
    return 0.5 * 10.0**-decimals


def test_textbook_equilibrium_gap_matches_seed_001(textbook_eq):
    p, eq = textbook_eq
    # seed 001: y0 = K u0^2 / (m g R^2) = 0.00998 m (it cuts 0.0099898 off after its digits)
    assert eq.gap == pytest.approx(1.0e-4 * 7.0**2 / (0.05 * 9.81 * 1.0**2), rel=1e-12)
    assert 0.00998 <= eq.gap < 0.00999
    assert eq.current == pytest.approx(7.0)  # x1 = u0 / R with R = 1 ohm
    assert eq.x[1] == 0.0
    assert eq.duty == pytest.approx(7.0 / p.E)
    np.testing.assert_allclose(physics.derivatives(p, eq.x, eq.voltage), 0.0, atol=1e-9)


def test_textbook_linearisation_matches_seed_001(textbook_eq):
    p, eq = textbook_eq
    A, B, C, D = physics.linearize(p, eq)
    # Seed 001 prints A and B in its state order (i, y, v); ours is (z, v, i) = (y, v, i).
    a_seed = np.array([[-100.0, 0.0, 0.0], [0.0, 0.0, 1.0], [-2.803, 982.0, 0.0]])
    b_seed = np.array([[100.0], [0.0], [0.0]])
    perm = [1, 2, 0]  # our index k is the seed's index perm[k]
    a_ours = a_seed[np.ix_(perm, perm)]
    b_ours = b_seed[perm]
    nz = a_ours != 0
    # to every digit the seed prints: a 0.1 % error in g, m or K, which a relative tolerance of
    # 1e-3 let through, moves -2.803 or 982 past their last digit
    for (row, col), digits in {(0, 1): "1", (1, 0): "982", (1, 2): "-2.803", (2, 2): "-100"}.items():
        assert A[row, col] == pytest.approx(a_ours[row, col], abs=printed(a_ours[row, col], digits))
    assert np.count_nonzero(nz) == 4
    # and the seed's closed forms: K i^2 / (m z^2) = g / y0, -2 K i / (m z) = -2 g / i0, -R / L
    assert A[1, 0] == pytest.approx(9.81 / eq.gap, rel=1e-12)
    assert A[1, 2] == pytest.approx(-2.0 * 9.81 / 7.0, rel=1e-12)
    assert A[2, 2] == pytest.approx(-1.0 / 0.01, rel=1e-12)
    assert np.all(A[~nz] == 0.0)
    np.testing.assert_allclose(B, b_ours, rtol=1e-12)
    np.testing.assert_array_equal(C, [[1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(D, [[0.0]])


def test_textbook_eigenvalues_and_transfer_function_match_seed_001(textbook_eq):
    p, eq = textbook_eq
    tf = physics.transfer_function(p, eq)
    poles = np.sort(tf.poles.real)
    # to every digit the seed prints: -100, +-31.3369; s^3 + 100 s^2 - 982 s - 98200; -280.3
    np.testing.assert_allclose(poles, [-100.0, -31.3369, 31.3369], rtol=0, atol=printed(31.3369, "31.3369"))
    assert np.all(np.abs(tf.poles.imag) < 1e-9)
    np.testing.assert_allclose(tf.den, [1.0, 100.0, -982.0, -98200.0], rtol=0, atol=printed(982.0, "982"))
    assert tf.num.shape == (1,)  # no zeros
    assert tf.num[0] == pytest.approx(-280.3, abs=printed(-280.3, "-280.3"))
    # the closed forms: poles -R/L and +-sqrt(g / y0); numerator (1/L) (-2 g / i0)
    np.testing.assert_allclose(poles, [-100.0, -math.sqrt(9.81 / eq.gap), math.sqrt(9.81 / eq.gap)], rtol=1e-12)
    assert tf.num[0] == pytest.approx(100.0 * -2.0 * 9.81 / 7.0, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# mls: plant-data.md entry 1


@pytest.mark.parametrize(("gap", "current"), [(0.008, 0.86), (0.016, 1.71)])
def test_mls_equilibrium_current(gap, current):
    eq = physics.equilibrium(physics.preset("mls"), gap=gap)
    # plant-data.md quotes these rounded (0.8576 A and 1.7046 A exactly; 1.71 = 0.86 x 1.988,
    # the ratio exp(8 mm / 2a) applied to the rounded 0.86): agree to the quoted rounding.
    assert eq.current == pytest.approx(current, rel=0.005)
    assert eq.voltage == pytest.approx(4.84 * eq.current)
    assert 0 < eq.duty < 1


def test_mls_unstable_pole_near_sqrt_g_over_a():
    p = physics.preset("mls")
    for gap in (0.004, 0.008, 0.016):
        poles = physics.transfer_function(p, physics.equilibrium(p, gap=gap)).poles
        unstable = poles[poles.real > 0]
        assert unstable.size == 1
        # back-EMF pulls the pole a little below sqrt(g / a) = 41.04 rad/s
        assert unstable[0].real == pytest.approx(math.sqrt(9.81 / 5.8231e-3), rel=0.1)


def test_mls_current_fed_pole_is_sqrt_g_over_a_at_every_gap():
    """plant-data.md entry 1 (derived): the exponential law's unstable pole is sqrt(g / a) =
    41 rad/s at every gap. That is the current-fed ball's: at the hold ``A[1, 0] = L'' i^2 / 2m
    = g / a`` exactly, since ``L'' = -L' / a`` and ``L' i^2 / 2 = -m g``."""
    p = physics.preset("mls")
    for gap in (0.002, 0.008, 0.016):
        A = physics.linearize(p, physics.equilibrium(p, gap=gap)).A
        assert A[1, 0] == pytest.approx(9.81 / 5.8231e-3, rel=1e-12)
    assert math.sqrt(9.81 / 5.8231e-3) == pytest.approx(41.0, abs=0.05)


@pytest.mark.parametrize("name", CO_ENERGY_PRESETS)
def test_equilibrium_is_seed_000s_closed_form(name):
    """Seed 000, "Looking for an equilibrium point": ``i = (-2 m g (dL/dz)^-1)^(1/2)``, ``u = R i``."""
    p = physics.preset(name)
    for gap in np.array([0.25, 0.5, 0.75]) * p.z_max:
        try:
            eq = physics.equilibrium(p, gap=gap)
        except ValueError:
            continue  # needs w > 1 at this gap
        i = math.sqrt(-2.0 * p.m * p.g / p.magnetics.dL(gap))
        assert eq.current == pytest.approx(i, rel=1e-12)
        assert eq.voltage == pytest.approx(p.R * i, rel=1e-12)
        np.testing.assert_array_equal(eq.x[1], 0.0)


def test_presets_hold_plant_data_values():
    """Each preset's numbers as plant-data.md gives them (entries 1-4; derived ones by its rule),
    so that a slip in params.py shows here rather than as a slightly different plant."""
    mls = physics.preset("mls")
    fem_p1, fem_p2, ki = 1.7521e-2, 5.8231e-3, 2.5165  # INTECO's force fit and current map
    assert (mls.m, mls.E, mls.b, mls.g) == (0.0571, 12.19, 0.0, 9.81)
    assert (mls.magnetics.L0, mls.magnetics.a) == (pytest.approx(2 * fem_p1, rel=1e-12), fem_p2)
    assert mls.R == pytest.approx(12.19 / ki, abs=0.005)  # R = E / ki = 4.84 ohm
    assert mls.magnetics.L_inf == 0.10
    # L / R 21-28 ms over the travel against the measured 25-30 ms; L(23 mm) near the measured 102.1 mH
    assert [round(mls.magnetics.L(z) / mls.R * 1e3) for z in (0.020, 0.0)] == [21, 28]
    assert mls.magnetics.L(0.023) == pytest.approx(0.1021, rel=0.02)
    # the force 1/2 L' i^2 is INTECO's -i^2 (FemP1 / FemP2) exp(-z / FemP2)
    for z in (0.0, 0.008, 0.016):
        assert 0.5 * mls.magnetics.dL(z) == pytest.approx(-fem_p1 / fem_p2 * math.exp(-z / fem_p2), rel=1e-12)
    khalil = physics.preset("khalil")
    assert (khalil.m, khalil.b, khalil.R, khalil.E) == (0.1, 0.001, 1.0, 15.0)
    assert (khalil.magnetics.L0, khalil.magnetics.L1, khalil.magnetics.a) == (0.01, 0.02, 0.05)
    hafner = physics.preset("hafner")
    assert (hafner.m, hafner.R, hafner.E, hafner.z_nominal) == (0.8, 11.68, 60.0, 0.0065)
    assert (hafner.magnetics.x_inf, hafner.magnetics.L_inf, hafner.magnetics.xi) == (0.007, 0.8052, 0.001599)
    textbook = physics.preset("textbook")
    assert (textbook.R, textbook.m, textbook.g) == (1.0, 0.05, 9.81)
    assert (textbook.magnetics.L, textbook.magnetics.K) == (0.01, 1.0e-4)


def _sources_table() -> dict[str, list[str]]:
    """docs/sources.md's "The presets against their sources": ``{preset: cells}``."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "sources.md").read_text(encoding="utf-8")
    section = doc[doc.index("## The presets against their sources"):]
    return {m[0]: [c.strip() for c in m[1].split(" | ")]
            for m in re.findall(r"^\| `([^`]+)` \| (.*) \|$", section, flags=re.M)}


def test_the_sources_table_is_what_each_preset_env_defaults_to():
    """docs/sources.md sets every preset's env defaults (period, travel, nominal gap, references,
    duty) beside its source's setup: hafner's 2 ms against Hafner's 4 ms, its 15 mm travel against
    the implementations' 13 mm and its one-way duty against their +-60 V were said only in a
    comment in params.py; the table has a row for every built-in preset and the rig file."""
    from maglev_gym.envs.config import make_config

    table = _sources_table()
    assert set(table) == {*PRESET_NAMES, "data/uaq-levitador/rig.yaml"}
    root = __import__("pathlib").Path(__file__).resolve().parents[1]

    def numbers(cell: str, unit: str) -> list[float]:
        assert cell.endswith(f" {unit}") or unit == "", cell
        return [float(x) for x in cell.removesuffix(f" {unit}").split("-")]

    for name, (period, travel, nominal, refs, duty, _) in table.items():
        preset = str(root / name) if name.endswith(".yaml") else name
        cfg, p = make_config(preset=preset, randomize=False), physics.preset(preset)  # the defaults alone (fast)
        assert numbers(period, "ms") == [pytest.approx(cfg.control_period * 1e3)], name
        assert numbers(travel, "mm") == [0.0, pytest.approx(p.z_max * 1e3)], name
        assert numbers(nominal, "mm") == [pytest.approx(p.z_nominal * 1e3, abs=0.005)], name
        assert numbers(refs, "mm") == [pytest.approx(x * 1e3) for x in cfg.reference.range], name
        assert numbers(duty, "") == [physics.params.lowest_duty(cfg.drive.bipolar), 1.0], name
    assert "4 ms" in table["hafner"][-1] and "13 mm" in table["hafner"][-1] and "[-60, 60] V" in table["hafner"][-1]
    for name in ("hafner", "khalil"):  # what the preset chose, as textbook's source says its E
        assert "chosen here" in physics.preset(name).source, name


def test_the_sources_hafner_recipe_gives_the_implementations_setup(tmp_path, monkeypatch):
    """docs/sources.md's preset file for Hafner's setup as the implementations run it: 13 mm of
    travel, their 4 ms step and the +-60 V drive, the env's defaults scaled to the travel."""
    from pathlib import Path

    from maglev_gym.envs.config import make_config

    doc = (Path(__file__).resolve().parents[1] / "docs" / "sources.md").read_text(encoding="utf-8")
    (code,) = re.findall(r"^```python\n(.*?)^```", doc[doc.index("## The presets against their sources"):], flags=re.M | re.S)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/sources.md", "exec"), {"__name__": "__main__"})
    cfg, p = make_config(preset="hafner13.yaml"), physics.preset("hafner13.yaml")
    assert (p.z_max, p.z_nominal, p.m, p.R, p.E) == (0.013, 0.0065, 0.8, 11.68, 60.0)
    assert (cfg.control_period, cfg.drive.bipolar) == (0.004, True)
    assert cfg.reference.range == (pytest.approx(0.00325), pytest.approx(0.0078))


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_every_preset_has_one_unstable_pole_at_its_nominal_gap(name):
    p = physics.preset(name)
    eq = physics.equilibrium(p, gap=p.z_nominal)
    assert 0 < eq.duty < 1
    poles = physics.transfer_function(p, eq).poles
    assert np.sum(poles.real > 0) == 1


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_equilibrium_by_voltage_inverts_equilibrium_by_gap(name):
    p = physics.preset(name)
    for gap in np.linspace(0.2, 0.9, 5) * p.z_max:
        try:
            eq = physics.equilibrium(p, gap=gap)
        except ValueError:
            continue  # needs w > 1 at this gap
        back = physics.equilibrium(p, voltage=eq.voltage)
        assert back.gap == pytest.approx(gap, rel=1e-9)
        by_duty = physics.equilibrium(p, duty=eq.duty)
        assert by_duty.gap == pytest.approx(gap, rel=1e-9)
        np.testing.assert_allclose(physics.derivatives(p, eq.x, eq.voltage), 0.0, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Jacobian against central finite differences


def _random_states(p: physics.PlantParams, rng: np.random.Generator, n: int) -> list[np.ndarray]:
    eq = physics.equilibrium(p, gap=p.z_nominal)
    out = []
    for _ in range(n):
        z = rng.uniform(0.2, 0.9) * p.z_max
        v = rng.choice([-1, 1]) * rng.uniform(0.02, 0.3)
        i = eq.current * rng.uniform(0.3, 1.5)
        out.append(np.array([z, v, i]))
    return out


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_jacobian_matches_central_differences(name):
    p = physics.preset(name)
    rng = np.random.default_rng(0)
    u_eq = physics.equilibrium(p, gap=p.z_nominal).voltage
    for x in _random_states(p, rng, 10):
        u = u_eq * rng.uniform(0.5, 1.5)
        A, B = physics.jacobian(p, x, u)
        A_fd = np.empty((3, 3))
        for k in range(3):
            h = 1e-5 * abs(x[k])
            dx = np.zeros(3)
            dx[k] = h
            A_fd[:, k] = (physics.derivatives(p, x + dx, u) - physics.derivatives(p, x - dx, u)) / (
                2 * h
            )
        hu = 1e-5 * u
        B_fd = (physics.derivatives(p, x, u + hu) - physics.derivatives(p, x, u - hu)) / (2 * hu)
        for row in range(3):
            scale = np.max(np.abs(A[row]))
            np.testing.assert_allclose(A[row], A_fd[row], rtol=1e-6, atol=1e-9 * scale)
        np.testing.assert_allclose(B[:, 0], B_fd, rtol=1e-6, atol=1e-12)


def test_jacobian_batched_matches_per_state():
    p = physics.preset("mls")
    rng = np.random.default_rng(1)
    xs = np.stack(_random_states(p, rng, 4), axis=1)  # (3, 4)
    u = np.array([3.0, 4.0, 5.0, 6.0])
    A, B = physics.jacobian(p, xs, u)
    assert A.shape == (3, 3, 4) and B.shape == (3, 1, 4)
    for k in range(4):
        Ak, Bk = physics.jacobian(p, xs[:, k], u[k])
        np.testing.assert_allclose(A[..., k], Ak, rtol=1e-14)
        np.testing.assert_allclose(B[..., k], Bk, rtol=1e-14)


@pytest.mark.parametrize(
    "law",
    [
        physics.ExponentialInductance(L_inf=0.1, L0=0.035, a=0.0058),
        physics.HyperbolicInductance(L1=0.02, L0=0.01, a=0.05),
        physics.OffsetInverseInductance(L_inf=0.8, xi=0.0016, x_inf=0.007),
    ],
)
def test_inductance_law_derivatives_match_finite_differences(law):
    z = np.linspace(0.001, 0.03, 7)
    h = 1e-7
    np.testing.assert_allclose(law.dL(z), (law.L(z + h) - law.L(z - h)) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose(law.d2L(z), (law.dL(z + h) - law.dL(z - h)) / (2 * h), rtol=1e-6)
    L, k_f, k_e = law.coefficients(z)
    np.testing.assert_allclose(L, law.L(z), rtol=1e-14)
    np.testing.assert_allclose(k_f, 0.5 * law.dL(z), rtol=1e-14)
    np.testing.assert_allclose(k_e, law.dL(z), rtol=1e-14)
    # the analytic inverse used by equilibrium(voltage=...)
    np.testing.assert_allclose(law.gap_for_force_coefficient(k_f), z, rtol=1e-10)


# ---------------------------------------------------------------------------------------------
# one implementation for floats, arrays and batches


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_one_state_equals_a_batch_of_states(name):
    p = physics.preset(name)
    rng = np.random.default_rng(2)
    states = _random_states(p, rng, 5)
    u = 0.5 * p.E
    batch = physics.rk4_step(p, np.stack(states, axis=1), u, 0.002, substeps=2)
    for k, x in enumerate(states):
        np.testing.assert_array_equal(physics.rk4_step(p, x, u, 0.002, substeps=2), batch[:, k])


def test_batched_parameters_match_member_by_member():
    base = physics.preset("mls")
    members = [
        base.replace(m=m, R=r, L0=l0)
        for m, r, l0 in [(0.05, 4.5, 0.03), (0.06, 5.0, 0.04), (0.0571, 4.84, 0.035042)]
    ]
    batch = physics.stack_params(members)
    assert batch.batch_size == 3
    rng = np.random.default_rng(3)
    xs = np.stack(_random_states(base, rng, 3), axis=1)
    u = np.array([3.0, 5.0, 7.0])
    dx = physics.derivatives(batch, xs, u)
    x1 = physics.rk4_step(batch, xs, u, 0.002, substeps=2)
    for k, p in enumerate(members):
        np.testing.assert_allclose(dx[:, k], physics.derivatives(p, xs[:, k], u[k]), rtol=1e-14)
        np.testing.assert_allclose(
            x1[:, k], physics.rk4_step(p, xs[:, k], u[k], 0.002, 2), rtol=1e-14
        )
        assert batch.member(k).as_dict() == pytest.approx(p.as_dict())


# ---------------------------------------------------------------------------------------------
# RK4 order and contact


def _simulate(p, x0, u, t_end, h):
    x = np.array(x0, dtype=float)
    for _ in range(round(t_end / h)):
        x = physics.rk4_step(p, x, u, h)
    return x


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_rk4_is_fourth_order(name):
    p = physics.preset(name)
    eq = physics.equilibrium(p, gap=p.z_nominal)
    # a smooth trajectory away from the stops: start slightly off equilibrium, short horizon
    x0 = eq.x + np.array([0.0, 0.0, 0.01 * eq.current])
    t_end = 0.04
    ref = _simulate(p, x0, eq.voltage, t_end, 0.0005 / 8)
    errs = [
        np.linalg.norm((_simulate(p, x0, eq.voltage, t_end, h) - ref) / np.abs(eq.x + 1e-3))
        for h in (0.002, 0.001)  # |lambda h| <= 0.2 on every preset: one RK4 step each
    ]
    ratio = errs[0] / errs[1]
    assert 12.0 < ratio < 20.0, (errs, ratio)


def test_open_loop_fall_stops_at_end_of_travel():
    p = physics.preset("mls")
    eq = physics.equilibrium(p, gap=p.z_nominal)
    x = eq.x.copy()
    for _ in range(1000):  # 2 s with the coil switched off
        x = physics.rk4_step(p, x, 0.0, 0.002)
        assert np.all(np.isfinite(x))
    assert x[0] == p.z_max
    assert x[1] == 0.0
    assert x[2] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_full_duty_pulls_ball_to_magnet_and_state_stays_finite(name):
    p = physics.preset(name)
    eq = physics.equilibrium(p, gap=p.z_nominal)
    x = eq.x.copy()
    touched = False
    for _ in range(2000):
        x = physics.rk4_step(p, x, p.E, 0.002)
        assert np.all(np.isfinite(x)), x
        assert 0.0 <= x[0] <= p.z_max
        touched |= x[0] == 0.0
    assert touched
    assert x[0] == 0.0 and x[1] == 0.0  # stuck at the face, not moving into the core


def test_rk4_step_chooses_substeps_for_a_start_far_outside_the_operating_range():
    """A state the API takes (|i| <= 1000 A) but hundreds of times the drive's full-duty
    current: the sub-steps, chosen for the plant's modes at rest and in a full-duty transient,
    diverged and rk4_step returned NaN (with effects too), then, with the stages' field at the
    stops, a current of -9e4 A. The start's own fastest mode sets them now (|lambda h| <= 0.2):
    the ball lands on the face with the current of a fine integration (the impact's sub-step
    converges at first order: within 5 %)."""
    p = physics.preset("mls")
    out = physics.rk4_step(p, [0.01, 1.0, 999.0], 6.095, 0.01)
    fine = physics.rk4_step(p, [0.01, 1.0, 999.0], 6.095, 0.01, substeps=30000)
    assert out[:2].tolist() == [0.0, 0.0] and out[2] == pytest.approx(fine[2], rel=0.05)
    hafner = physics.preset("hafner").replace(m=0.0008)
    out = physics.rk4_step(hafner, [0.015, 0.0, 999.0, 20.0], 0.0, 0.002, effects=["thermal"])
    fine = physics.rk4_step(hafner, [0.015, 0.0, 999.0, 20.0], 0.0, 0.002, substeps=30000, effects=["thermal"])
    assert np.all(np.isfinite(out)) and out[2] == pytest.approx(fine[2], rel=0.05)
    # at the plant's own operating states nothing changes: the seed model's step keeps its sub-step
    eq = physics.equilibrium(p, gap=0.008)
    assert np.array_equal(physics.rk4_step(p, eq.x, eq.voltage, 0.002),
                          physics.rk4_step(p, eq.x, eq.voltage, 0.002, substeps=physics.substeps_for(p, 0.002)))


def test_a_saturated_core_far_above_its_flux_keeps_a_finite_force():
    """``ln cosh x`` came from ``tanh x``, which rounds to 1 from x of about 19 (a current far
    above the saturation flux's: 999 A on the two-coil mls): ``ln(1 - 1) = -inf`` made the
    force, the acceleration and dF/dz infinite. The force tends to ``lambda_s^2 L' ln 2 / L^2``."""
    from maglev_gym.physics import model

    two = physics.two_coil_preset("mls")
    d = physics.derivatives(two, [0.01, 1.0, 999.0, 0.0], [0.0, 0.0], effects=["saturation"])
    A, _ = physics.jacobian(two, [0.02, -99.0, 999.0, 0.5], [0.0, 0.0], effects=["saturation"])
    assert np.all(np.isfinite(d)) and np.all(np.isfinite(A))
    x = np.array([0.5, 4.9, 5.0, 5.1, 19.0, 30.0, 1e3, 1e20])
    g = np.array([model._g_sat(v) for v in x])
    lncosh = np.log(np.cosh(np.minimum(x, 700)))  # exact in floats here
    np.testing.assert_allclose(g[:5], x[:5] * np.tanh(x[:5]) - lncosh[:5], rtol=1e-12)
    np.testing.assert_allclose(g[4:], math.log(2.0), rtol=1e-14)
    assert all(model._g_sat(-v) == model._g_sat(v) for v in x)


def test_textbook_force_is_finite_and_clamped_at_contact():
    p = physics.preset("textbook")
    # at the face, pulled up: held there (no motion, no acceleration), finite
    d = physics.derivatives(p, np.array([0.0, 0.0, 12.0]), 12.0)
    np.testing.assert_array_equal(d[:2], [0.0, 0.0])
    assert np.isfinite(d[2])
    # a current too weak to hold the ball: it leaves the face with the force of the clamp gap
    i = 0.5
    at_face = physics.derivatives(p, np.array([0.0, 0.0, i]), 0.5)
    at_clamp = physics.derivatives(p, np.array([physics.TEXTBOOK_MIN_GAP, 0.0, i]), 0.5)
    assert at_face[1] > 0.0
    np.testing.assert_allclose(at_face, at_clamp, rtol=1e-15)
    assert at_face[1] == pytest.approx(p.g - p.magnetics.K * i**2 / (p.m * physics.TEXTBOOK_MIN_GAP), rel=1e-12)


def test_external_force_enters_as_acceleration():
    p = physics.preset("mls")
    eq = physics.equilibrium(p, gap=p.z_nominal)
    free = physics.rk4_step(p, eq.x, eq.voltage, 0.002)
    pushed = physics.rk4_step(p, eq.x, eq.voltage, 0.002, force=0.1)
    # over 2 ms the pushed ball gains about F/m * dt of downward velocity
    assert pushed[1] - free[1] == pytest.approx(0.1 / p.m * 0.002, rel=0.05)


# ---------------------------------------------------------------------------------------------
# the drive map
def test_the_default_drive_is_the_affine_map_bit_for_bit():
    """``u_knee = 0`` (every preset): the compiled drive and its inverse are ``E w + u_offset``
    and ``(u - u_offset) / E`` exactly, and so are the array versions."""
    w = np.linspace(-0.3, 1.3, 41)
    for name in PRESET_NAMES:
        p = physics.preset(name).replace(u_offset=-0.37)
        rec = p.records()[0]
        assert p.u_knee == 0.0
        for x in w:
            u = p.E * x + p.u_offset
            assert physics.model.coil_voltage(rec, x) == u
            assert physics.model.duty_of(rec, u) == (u - p.u_offset) / p.E
            assert physics.model.coil_voltage_slope(rec, x) == p.E
        assert np.array_equal(p.coil_voltage(w), p.E * w + p.u_offset)
        assert np.array_equal(p.duty_for(w), (w - p.u_offset) / p.E)


def test_the_knee_drive_inverts_and_its_slope_matches_finite_differences():
    p = physics.preset("mls").replace(u_offset=-2.0, u_knee=0.8)
    rec = p.records()[0]
    w = np.linspace(-0.2, 1.0, 49)
    u = np.array([physics.model.coil_voltage(rec, x) for x in w])
    np.testing.assert_allclose(u, p.coil_voltage(w), rtol=1e-14)  # compiled and array versions agree
    assert np.all(u > 0) and np.all(np.diff(u) > 0)  # positive volts, monotone
    np.testing.assert_allclose([physics.model.duty_of(rec, v) for v in u], w, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(p.duty_for(u), w, rtol=1e-9, atol=1e-12)
    # the array versions are the compiled ones written out: equal to rounding
    np.testing.assert_allclose(p.duty_for(u), [physics.model.duty_of(rec, v) for v in u], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(p.coil_voltage_slope(w), [physics.model.coil_voltage_slope(rec, x) for x in w], rtol=1e-13)
    h = 1e-6
    fd = (p.coil_voltage(w + h) - p.coil_voltage(w - h)) / (2 * h)
    np.testing.assert_allclose([physics.model.coil_voltage_slope(rec, x) for x in w], fd, rtol=1e-7)
    np.testing.assert_allclose(p.coil_voltage_slope(w), fd, rtol=1e-7)
    # well above the knee it is the line, to s exp(-x/s); below it falls to 0 V, not below
    assert 0 < p.coil_voltage(1.0) - (p.E + p.u_offset) < 0.8 * math.exp(-(p.E - 2.0) / 0.8)
    assert p.duty_for(0.0) == -np.inf
    # the linearisation in duty scales B by du/dw at the equilibrium's duty
    eq = physics.equilibrium(p, gap=0.008)
    np.testing.assert_allclose(physics.linearize(p, eq, input="duty").B,
                               physics.linearize(p, eq).B * p.coil_voltage_slope(eq.duty), rtol=1e-14)
    assert physics.model.coil_voltage(rec, eq.duty) == pytest.approx(eq.voltage, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("m", 0.0, "m must be > 0"),
        ("m", -1.0, "m must be > 0"),
        ("R", 0.0, "R must be > 0"),
        ("E", float("nan"), "E must be finite"),
        ("z_nominal", 0.5, "z_nominal"),
        ("u_knee", -0.1, "u_knee must be >= 0"),
        ("u_knee", float("inf"), "u_knee must be finite"),
    ],
)
def test_bad_plant_parameters_raise(field, value, match):
    with pytest.raises(ValueError, match=match):
        physics.preset("mls").replace(**{field: value})


@pytest.mark.parametrize(("field", "value"), [("L0", 0.0), ("L_inf", -0.1), ("a", float("inf"))])
def test_bad_inductance_raises(field, value):
    with pytest.raises(ValueError, match=field):
        physics.preset("mls").replace(**{field: value})


def test_unknown_parameter_lists_valid_ones():
    with pytest.raises(ValueError, match="valid:.*'m'"):
        physics.preset("mls").replace(mass=1.0)


def test_unknown_preset_lists_valid_ones():
    with pytest.raises(ValueError, match=r"'nope'.*mls.*textbook.*khalil.*hafner"):
        physics.preset("nope")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gap": 0.0}, "outside the gap range"),
        ({"gap": 0.05}, "outside the gap range"),
        ({"gap": float("nan")}, "gap must be finite"),
        ({"voltage": -1.0}, "less than the drive's least, 0 V"),
        ({"voltage": 20.0}, "needs duty > 1"),
        ({"duty": 1.5}, "outside"),
        ({"voltage": 0.1}, "unreachable"),
        ({}, "exactly one"),
        ({"gap": 0.01, "voltage": 3.0}, "exactly one"),
    ],
)
def test_bad_equilibrium_requests_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        physics.equilibrium(physics.preset("mls"), **kwargs)


def test_a_bipolar_drive_holds_the_ball_with_a_negative_current():
    """The force goes with i^2: a drive reaching negative duties (no freewheeling diode) has
    the mirrored equilibrium (it was refused: 'a negative current cannot hold the ball')."""
    p = physics.preset("hafner").replace(bipolar=True)
    up, down = physics.equilibrium(p, duty=0.3), physics.equilibrium(p, duty=-0.3)
    assert down.current == pytest.approx(-up.current) and down.gap == pytest.approx(up.gap)
    assert np.max(np.abs(physics.derivatives(p, down.x, down.voltage))) < 1e-9
    assert physics.equilibrium(p, voltage=down.voltage).duty == pytest.approx(-0.3)
    with pytest.raises(ValueError, match=r"duty -0.3 is outside the drive's \[0, 1\]"):
        physics.equilibrium(physics.preset("hafner"), duty=-0.3)


def test_a_voltage_below_the_drive_s_least_names_the_drive_s_range():
    """A knee drive gives at least u(0) > 0: a voltage below it is refused with the drive's
    range, not as a gap outside the travel."""
    p = physics.preset("data/uaq-levitador/rig.yaml")
    lo = float(p.coil_voltage(0.0))
    with pytest.raises(ValueError, match=rf"less than the drive's least, {lo:.6g} V.*allowed: \[{lo:.6g}, "):
        physics.equilibrium(p, voltage=1e-3)


def test_equilibria_with_effects_check_the_textbook_clamp_and_duty2():
    """With effects the textbook law's clamp was not checked (a degenerate point inside it was
    returned), and duty2 went unchecked (a raw numpy TypeError for an array, another field
    named for a value outside [0, 1])."""
    with pytest.raises(ValueError, match="inside the textbook law's force clamp"):
        physics.equilibrium(physics.preset("textbook"), gap=5e-5, effects="drag")
    two = physics.two_coil_preset("mls")
    eq = physics.equilibrium(two, gap=[0.006, 0.008], duty2=[0.1, 0.2])
    assert np.asarray(eq.duty)[1].tolist() == pytest.approx([0.1, 0.2])
    for duty2 in (-0.1, 1.5):
        with pytest.raises(ValueError, match=rf"duty2 {duty2} is outside winding 2's drive range \[0, 1\]"):
            physics.equilibrium(two, gap=0.008, duty2=duty2)
    with pytest.raises(ValueError, match="no duty in the drive's range holds the ball there"):
        physics.equilibrium(physics.preset("mls"), gap=0.02, effects="all")


@pytest.mark.parametrize("name", [*PRESET_NAMES, "data/uaq-levitador/rig.yaml"])
def test_holding_point_is_the_equilibriums_current_and_duty_to_the_bit(name):
    """The LQR's per-period operating point: the compiled holding current and its duty, the
    same numbers equilibrium() gives (and the holding current and the drive's inverse give
    on their own), for one gap and for an array of them."""
    from pathlib import Path

    from maglev_gym.physics import model

    p = physics.preset(str(Path(__file__).parents[1] / name) if name.endswith(".yaml") else name)
    gaps = np.linspace(0.3, 0.6, 7) * float(p.z_max)
    i, w = physics.holding_point(p, gaps)
    eq = physics.equilibrium(p, gap=gaps)
    np.testing.assert_array_equal(i, eq.x[2])
    np.testing.assert_array_equal(w, eq.duty)
    i_alone = model.holding_current_at(p.records(gaps.size), gaps)
    np.testing.assert_array_equal(i, i_alone)
    np.testing.assert_array_equal(w, p.duty_for(np.asarray(p.R) * i_alone))
    one = physics.holding_point(p, float(gaps[3]))
    assert isinstance(one[0], float) and one == (i[3], w[3])


def test_holding_point_refuses_what_equilibrium_refuses():
    p = physics.preset("mls")
    with pytest.raises(ValueError, match="outside the gap range"):
        physics.holding_point(p, 0.05)
    with pytest.raises(ValueError, match=r"duty w = 1\.\d+ > 1"):
        physics.holding_point(p.replace(E=6.0), 0.016)
    with pytest.raises(ValueError, match="force clamp"):
        physics.holding_point(physics.preset("textbook"), physics.TEXTBOOK_MIN_GAP)
    with pytest.raises(ValueError, match="two-coil"):
        physics.holding_point(physics.two_coil.two_coil_preset("mls"), 0.008)


def test_equilibrium_needing_more_than_full_duty_raises():
    p = physics.preset("mls").replace(E=6.0)  # 16 mm needs 8.25 V
    with pytest.raises(ValueError, match=r"duty w = 1\.\d+ > 1"):
        physics.equilibrium(p, gap=0.016)


@pytest.mark.parametrize(
    ("x", "u", "match"),
    [
        ([0.008, np.nan, 0.8], 4.0, "state x must be finite"),
        ([0.008, 0.0, np.inf], 4.0, "state x must be finite"),
        ([0.008, 0.0, 0.8], np.nan, "voltage u must be finite"),
        ([0.008, 0.0], 4.0, r"shape \(3,\)"),
    ],
)
def test_bad_state_or_input_raises(x, u, match):
    p = physics.preset("mls")
    with pytest.raises(ValueError, match=match):
        physics.derivatives(p, x, u)
    with pytest.raises(ValueError, match=match):
        physics.rk4_step(p, x, u, 0.002)


@pytest.mark.parametrize(
    ("dt", "substeps", "error"), [(0.0, 1, ValueError), (float("nan"), 1, ValueError), (0.002, 0, ValueError),
                                  (0.002, 1.5, TypeError), (0.002, True, TypeError)]
)
def test_bad_integrator_settings_raise(dt, substeps, error):
    with pytest.raises(error):
        physics.rk4_step(physics.preset("mls"), [0.008, 0.0, 0.8], 4.0, dt, substeps)


def test_a_unipolar_drive_cannot_drive_the_current_below_zero():
    """unipolar (a freewheeling diode): at i = 0 a negative coil voltage gives di/dt = 0 (the
    diode blocks), while a positive current still decays under it; without the diode the same
    voltage drives the current negative. RK4 from a small current ends at i >= 0."""
    p = physics.preset("mls").replace(unipolar=True, u_offset=-2.0)
    u = float(p.coil_voltage(0.0))
    assert u < 0.0
    assert physics.derivatives(p, [0.01, 0.0, 0.0], u)[2] == 0.0
    assert physics.derivatives(p, [0.01, 0.0, 0.5], u)[2] < 0.0
    assert physics.derivatives(p.replace(unipolar=False), [0.01, 0.0, 0.0], u)[2] < 0.0
    x = np.array([0.01, 0.0, 0.05])
    for _ in range(10):
        x = physics.rk4_step(p, x, u, 0.002, substeps=2)
    assert x[2] >= 0.0


def test_the_rate_cache_keeps_small_keys_for_a_large_batch():
    # fastest_rate memoises per batch of plants: its key must not be the batch's records
    # (a randomised env with every effect checks 2049 corner plants, 0.5 MB a key, and the
    # cache keeps up to 1024 of them: 0.5 GB in a process that makes envs of many settings)
    from maglev_gym.physics import dynamics

    p = physics.preset("mls")
    batch = physics.stack_params([p.replace(m=p.m * (1.0 + 0.001 * k)) for k in range(500)])
    rates = physics.fastest_rate(batch)
    assert rates.shape == (500,)
    np.testing.assert_array_equal(physics.fastest_rate(batch), rates)  # the cached answer
    assert max(len(key) for key in dynamics._RATE_CACHE) <= 64


def test_the_transient_rate_carries_the_larger_full_duty_current_of_a_bipolar_drive():
    # a bipolar drive with a negative offset pushes more current at w = -1 than at w = 1
    # (|u(-1)| = 1.9 E against u(1) = 0.1 E here); its mirror image (offset +0.9 E) has the
    # same two currents the other way round, so the same fastest transient
    p = physics.preset("mls")
    E = float(p.E)
    low, high = (p.replace(bipolar=True, u_offset=sign * 0.9 * E) for sign in (-1.0, 1.0))
    from maglev_gym.physics import dynamics

    assert abs(float(low.coil_voltage(-1.0))) > 10 * abs(float(low.coil_voltage(1.0)))
    assert dynamics.transient_rate(low) == pytest.approx(dynamics.transient_rate(high), rel=1e-9)
    # a one-way winding (a freewheeling diode) carries no reverse current: u(1) alone counts
    one_way = p.replace(unipolar=True, u_offset=-0.9 * E)
    weak = p.replace(unipolar=True, E=0.1 * E)  # u(1) = 0.1 E too, u(0) = 0
    assert dynamics.transient_rate(one_way) == pytest.approx(dynamics.transient_rate(weak), rel=1e-9)


def test_the_transient_rate_is_cached_like_the_rate_at_rest(monkeypatch):
    # an env's sub-steps check every corner plant (2049 with every effect) each time one is made:
    # uncached, the transient's eigenvalues made an env with every effect ten times slower to make
    from maglev_gym.physics import dynamics, model

    p = physics.preset("mls")
    batch = physics.stack_params([p.replace(m=p.m * (1.0 + 0.01 * k)) for k in range(7)])
    first = dynamics.transient_rate(batch)

    def no_jacobian(*args):
        raise AssertionError("not served from the cache")

    monkeypatch.setattr(model, "jacobian_at", no_jacobian)
    np.testing.assert_array_equal(dynamics.transient_rate(batch), first)
    with pytest.raises(AssertionError, match="not served from the cache"):
        dynamics.transient_rate(p.replace(R=float(p.R) * 1.01))  # another plant is computed


def test_a_batch_repr_shows_the_ends_of_its_arrays_not_every_member():
    """A notebook showing a vector env's ``sampled_params`` of 1000 members got some 190 kB
    (every array whole); the repr cuts each array to its ends, a scalar plant's is the
    dataclass's, and a small batch's arrays stay whole."""
    p = physics.preset("mls")
    batch = physics.stack_params([p.replace(m=p.m * (1.0 + 0.001 * k)) for k in range(1000)])
    text = repr(batch)
    assert len(text) < 5000 and text.startswith("PlantParams(name='mls', m=array([0.0571")
    assert "..." in text and "shape=(1000,)" in text and "L0=array(" in text and "heat_capacity=array(" in text
    fields = ", ".join(f"{f.name}={getattr(p, f.name)!r}" for f in dataclasses.fields(p) if f.repr)
    assert repr(p) == f"PlantParams({fields})"
    assert "..." not in repr(physics.stack_params([p] * 6))
    assert np.get_printoptions()["threshold"] == 1000  # the caller's print options are left as they were


@pytest.mark.parametrize("effects", [None, "drag", "power_stage", "thermal"])
@pytest.mark.parametrize("two_coil", [False, True], ids=["one coil", "two coils"])
def test_an_equilibrium_below_the_drives_lowest_duty_is_refused_as_such(effects, two_coil):
    """A drive offset of 3 V holds the mls ball at 2 mm below duty 0 (it needs 2.48 V): the
    refusal says so. It named a voltage u the caller never gave as outside the drive's range
    (one coil) or a ball 'not at rest' (two coils, where the duty search stopped at its bound)."""
    p = (physics.two_coil_preset("mls") if two_coil else physics.preset("mls")).replace(u_offset=3.0)
    with pytest.raises(ValueError, match=r"unreachable equilibrium at gap 0\.002 m: it needs .*duty.* (< 0|below the drive's lowest, 0)"):
        physics.equilibrium(p, gap=0.002, effects=effects)
    # within the drive's reach it holds (two coils: from 14 mm, and their power stage's 2 A limit
    # stops them first), and a bipolar drive reaches the negative duty
    if not two_coil:
        assert physics.equilibrium(p, gap=0.008, effects=effects).x[0] == 0.008
        assert physics.equilibrium(p.replace(bipolar=True), gap=0.002, effects=effects).duty < 0
    elif effects != "power_stage":
        assert physics.equilibrium(p, gap=0.016, effects=effects).x[0] == 0.016


@pytest.mark.parametrize("call", ["derivatives", "rk4_step", "jacobian"])
def test_an_empty_batch_of_points_is_refused_as_the_inputs(call):
    """No states (shape (3, 0)) or no voltages read as the params' fault: "params hold 1
    members but the inputs 0"."""
    p = physics.preset("mls")
    fn = getattr(physics, call)
    extra = (0.002,) if call == "rk4_step" else ()
    with pytest.raises(ValueError, match=r"the inputs hold no points \(state x \(3, N\): batch \(0,\).*at least one point"):
        fn(p, np.zeros((3, 0)), 4.0, *extra)
    with pytest.raises(ValueError, match=r"no points .*voltage u shape \(0,\)"):
        fn(p, [0.01, 0.0, 1.0], np.zeros(0), *extra)
    with pytest.raises(ValueError, match=r"no points \(state x \(4, N\)"):
        fn(p, np.zeros((4, 0)), 4.0, *extra, effects=["thermal"])


@pytest.mark.parametrize("kwargs", [
    {"gap": []}, {"voltage": []}, {"duty": []}, {"gap": [], "effects": "thermal"}, {"gap": [], "two_coil": True},
    {"gap": 0.01, "duty2": [], "two_coil": True},
])
def test_an_equilibrium_of_no_points_is_refused_naming_what_was_given(kwargs):
    """An empty ``gap`` (``voltage``, ``duty``, ``duty2``) was refused by the points' check
    inside, as a state x (3, N) and a voltage u the caller never gave ("the inputs hold no
    points (state x (3, N) ...)"), and with ``thermal`` as numpy's broadcast error."""
    kwargs = dict(kwargs)
    p = physics.two_coil_preset("mls") if kwargs.pop("two_coil", False) else physics.preset("mls")
    name = next(k for k in ("duty2", "gap", "voltage", "duty") if isinstance(kwargs.get(k), list))
    with pytest.raises(ValueError, match=rf"^{name} holds no values \(shape \(0,\)\); allowed: at least one value$"):
        physics.equilibrium(p, **kwargs)
