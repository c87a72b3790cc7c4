"""Seed 001's whole analysis from the package: python-control interop, the modal form, the
closed-form step response, linear vs nonlinear responses, the energy books, seed 000's Jacobian."""

from __future__ import annotations

import doctest

import control
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from agents.lqr import zoh
from maglev_gym import physics
from maglev_gym.physics import analysis, energy, modal, responses

PRESET_NAMES = physics.preset_names()
#: the presets whose law has a magnetic co-energy (seed 000's Euler-Lagrange model; not seed 001's
#: textbook law), every one a new preset adds included
CO_ENERGY_PRESETS = [n for n in physics.preset_names() if not isinstance(physics.preset(n).magnetics, physics.TextbookMagnetics)]

# seed 001's constants and its state order (i, y, v): ours is (z, v, i) = (y, v, i)
SEED_R, SEED_L, SEED_M, SEED_K, SEED_G = 1.0, 0.01, 0.05, 1.0e-4, 9.81
TO_SEED = [2, 0, 1]  # seed index k is our index TO_SEED[k]


@pytest.fixture(scope="module")
def textbook():
    p = physics.preset("textbook")
    return p, physics.equilibrium(p, voltage=7.0)


def _nominal(name: str) -> tuple[physics.PlantParams, physics.Equilibrium]:
    p = physics.preset(name)
    return p, physics.equilibrium(p, gap=p.z_nominal)


def _seed_order(textbook):
    p, eq = textbook
    A, B, _, _ = physics.linearize(p, eq)
    return A[np.ix_(TO_SEED, TO_SEED)], B[TO_SEED]


# ---------------------------------------------------------------------------------------------
# python-control interop


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_linearisation_converts_to_a_named_control_statespace(name):
    p, eq = _nominal(name)
    ss = physics.linearize(p, eq)
    sys = ss.to_control(name=name)
    assert isinstance(sys, control.StateSpace) and sys.isctime()
    for ours, theirs in zip(ss, (sys.A, sys.B, sys.C, sys.D), strict=True):
        np.testing.assert_array_equal(ours, theirs)
    assert sys.state_labels == ["z", "v", "i"]
    assert sys.input_labels == ["u"]
    assert sys.output_labels == ["z"]  # C = [1, 0, 0] measures the gap
    np.testing.assert_allclose(np.sort_complex(sys.poles()), np.sort_complex(np.linalg.eigvals(ss.A)))
    duty = physics.linearize(p, eq, input="duty").to_control(inputs=["w"])
    assert duty.input_labels == ["w"]
    np.testing.assert_allclose(duty.B, ss.B * p.E)


def test_to_control_refuses_wrong_names(textbook):
    p, eq = textbook
    ss = physics.linearize(p, eq)
    with pytest.raises(ValueError, match="states must be a sequence of 3 names"):
        ss.to_control(states=["z", "v"])
    with pytest.raises(ValueError, match="inputs must be a sequence of 1 names"):
        ss.to_control(inputs="u")


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_transfer_function_is_python_controls_without_the_rounding_residue(name):
    p, eq = _nominal(name)
    ss = physics.linearize(p, eq)
    ours = physics.transfer_function(p, eq)
    theirs = control.ss2tf(ss.to_control())
    num, den = theirs.num[0][0], theirs.den[0][0]
    np.testing.assert_allclose(den, ours.den, rtol=1e-12)
    # python-control (scipy.signal.ss2tf) keeps leading coefficients that cancel to rounding
    significant = np.abs(num) > 1e-9 * np.max(np.abs(num))
    np.testing.assert_allclose(num[significant], ours.num, rtol=1e-9)
    assert np.all(np.abs(num[~significant]) < 1e-9 * np.max(np.abs(num)))
    tf = ours.to_control()
    assert tf.input_labels == ["u"] and tf.output_labels == ["z"]
    assert tf.zeros().size == 0  # the maglev plant's Z/U has no zeros
    np.testing.assert_allclose(np.sort_complex(tf.poles()), np.sort_complex(ours.poles), rtol=1e-9)


def test_siso_transfer_function_of_a_mimo_model_matches_python_control():
    rng = np.random.default_rng(3)
    A, B, C, D = rng.normal(size=(4, 4)), rng.normal(size=(4, 2)), rng.normal(size=(2, 4)), rng.normal(size=(2, 2))
    ss = physics.StateSpace(A, B, C, D)
    for k in range(2):
        for j in range(2):
            ours = physics.siso_transfer_function(ss, output=k, input=j)
            theirs = control.ss2tf(control.ss(A, B[:, j : j + 1], C[k : k + 1], D[k : k + 1, j : j + 1]))
            np.testing.assert_allclose(ours.num, theirs.num[0][0], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(ours.den, theirs.den[0][0], rtol=1e-12)
    with pytest.raises(ValueError, match="outside the model's 2 output"):
        physics.siso_transfer_function(ss, output=2)


def test_lqr_zoh_is_python_controls_zoh():
    # docs/analysis.md: agents/lqr.py keeps its own zoh because it is python-control's, bit for bit
    for name in PRESET_NAMES:
        p, eq = _nominal(name)
        A, B, C, D = physics.linearize(p, eq, input="duty")
        Ad, Bd = zoh(A, B, 0.002)
        sysd = control.sample_system(control.ss(A, B, C, D), 0.002, method="zoh")
        np.testing.assert_array_equal(Ad, sysd.A)
        np.testing.assert_array_equal(Bd, sysd.B)


# ---------------------------------------------------------------------------------------------
# modal form: seed 001 "Jordan Decomposition", "Matrix Exponentiation"


def test_seed_001_eigenvectors_q_inverse_and_j(textbook):
    A, _ = _seed_order(textbook)
    md = modal.modal(A)
    # ours ascending (-100, -31.34, +31.34); the seed's order (-100, +31.34, -31.34)
    cols = [0, 2, 1]
    Q, Qi, lam = md.Q[:, cols], md.Q_inv[cols, :], md.eigenvalues[cols]
    np.testing.assert_allclose(lam, [-100.0, 31.3369, -31.3369], rtol=1e-5)
    np.testing.assert_allclose(md.J[np.ix_(cols, cols)], np.diag(lam), rtol=0, atol=0)
    q_seed = np.array(
        [[0.999517, 0.0, 0.0], [-3.1067e-4, 0.031895, 0.031895], [0.031067, 0.999491, -0.999491]]
    )
    qi_seed = np.array(
        [[1.00048, 0.0, 0.0], [-0.0106764, 15.6764, 0.500255], [0.0204215, 15.6764, -0.500255]]
    )
    for ours, seed in ((Q, q_seed), (Qi, qi_seed)):
        nz = seed != 0
        # 1e-4: the seed computed these from its A rounded to 4 digits (-2.803 for -2.80286),
        # which moves their fifth digit (-0.0106764 against the plant's -0.0106759)
        np.testing.assert_allclose(ours[nz], seed[nz], rtol=1e-4)
        np.testing.assert_allclose(ours[~nz], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(md.Q, axis=0), 1.0, rtol=1e-12)
    np.testing.assert_allclose(md.Q @ md.J @ md.Q_inv, A, atol=1e-9)


#: Seed 001's A and B as it prints them (order (i, y, v)): its A[2, 0] = -2.803 and A[2, 1] = 982
#: are the plant's -2.80286 and 982.001 rounded, and its later numbers are computed from these.
SEED_A = np.array([[-100.0, 0.0, 0.0], [0.0, 0.0, 1.0], [-2.803, 982.0, 0.0]])
SEED_B = np.array([[100.0], [0.0], [0.0]])


def test_seed_001_printed_numbers_follow_from_its_printed_a_to_their_last_digit():
    """Every number seed 001 prints after its A (eigenvalues, Q, Q^-1, the terms of e^{At}, the
    step response and the closed form) is modal.modal and modal.step_closed_form of its printed
    A to all of its digits, the terms held to half a unit in their last place; Q and Q^-1 to 1e-5
    relative, as two entries of Q^-1 are one unit off in their last digit (-0.0106765 and
    0.0204216 against the seed's -0.0106764 and 0.0204215). The plant's own A moves the fifth
    digit of several (test_seed_001_eigenvectors_q_inverse_and_j, docs/analysis.md)."""
    md = modal.modal(SEED_A)
    cols = [0, 2, 1]  # the seed's order (-100, +31.3369, -31.3369)
    lam, Q, Qi = md.eigenvalues[cols], md.Q[:, cols], md.Q_inv[cols, :]
    np.testing.assert_allclose(lam, [-100.0, 31.3369, -31.3369], rtol=0, atol=_half_unit("31.3369"))
    seed_q = [[0.999517, 0.0, 0.0], [-3.1067e-4, 0.031895, 0.031895], [0.031067, 0.999491, -0.999491]]
    seed_qi = [[1.00048, 0.0, 0.0], [-0.0106764, 15.6764, 0.500255], [0.0204215, 15.6764, -0.500255]]
    np.testing.assert_allclose(Q, seed_q, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(Qi, seed_qi, rtol=1e-5, atol=1e-12)
    # "Matrix Exponentiation": e^{At} = sum_k q_k (Q^-1)_k e^{lambda_k t}, term by term
    terms = [np.outer(Q[:, k], Qi[k, :]) for k in range(3)]  # lambda_1, lambda_2, lambda_3
    first_column = [[1.0, 0.0, 0.0], [-3.10823e-4, -3.40526e-4, 6.51349e-4], [0.0310823, -0.010671, -0.0204112]]
    np.testing.assert_allclose(np.stack([t[:, 0] for t in terms], 1), first_column, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose([terms[1][2, 1], terms[2][2, 1]], [15.6684, -15.6684], rtol=1e-5)
    np.testing.assert_allclose([terms[1][1, 2], terms[2][1, 2]], [0.0159556, -0.0159556], rtol=1e-5)
    for k in (1, 2):
        np.testing.assert_allclose([terms[k][1, 1], terms[k][2, 2]], [0.5, 0.5], rtol=1e-12)
    # "Step Response": the forced part, u(t) = 1 from x(0) = 0
    # (the seed writes the terms of e^{lambda_1 t}, e^{lambda_3 t}, e^{lambda_2 t}: ascending, as ours)
    forced = modal.step_closed_form(SEED_A, SEED_B, u=1.0)
    assert forced.constant[1] == pytest.approx(0.002854, abs=5e-7)
    for row, digits in ((1, ("3.1082e-4", "-0.002079", "-0.00109")), (2, ("-0.03108", "0.0651", "-0.03405"))):
        for k, printed in enumerate(digits):
            assert forced.coefficients[row, k] == pytest.approx(float(printed), abs=_half_unit(printed))
    # "Closed Form Solution" from x(0) = (0, .01, 0)
    cf = modal.step_closed_form(SEED_A, SEED_B, u=1.0, x0=[0.0, 0.01, 0.0])
    for row, digits in ((1, ("0.0029215", "0.0039133")), (2, ("-0.091549", "0.12263"))):
        for k, printed in enumerate(digits, start=1):
            assert cf.coefficients[row, k] == pytest.approx(float(printed), abs=_half_unit(printed))


def _half_unit(printed: str) -> float:
    """Half a unit in the last printed digit of ``printed`` (``"3.1082e-4"``: 5e-9)."""
    mantissa, _, exponent = printed.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals)


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_modal_matrix_exponential_matches_scipy(name):
    p, eq = _nominal(name)
    A = physics.linearize(p, eq).A
    md = modal.modal(A)
    times = np.array([0.0, 1e-3, 0.01, 0.05, 0.2])
    batch = md.expm(times)
    assert batch.shape == (5, 3, 3) and np.isrealobj(batch)
    for t, e in zip(times, batch, strict=True):
        ref = scipy.linalg.expm(A * t)
        np.testing.assert_allclose(e, ref, rtol=0, atol=1e-10 * np.max(np.abs(ref)))
        np.testing.assert_array_equal(md.expm(t), e)


def test_modal_form_of_larger_and_complex_models():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(6, 6))  # complex eigenpairs, 6 states
    md = modal.modal(A)
    assert np.iscomplexobj(md.Q)
    for t in (0.1, 0.7):
        ref = scipy.linalg.expm(A * t)
        np.testing.assert_allclose(md.expm(t), ref, atol=1e-10 * np.max(np.abs(ref)))
    # each eigenvector's first non-negligible entry is real and positive
    for j in range(6):
        q = md.Q[:, j]
        first = q[np.flatnonzero(np.abs(q) > 1e-9)[0]]
        assert first.real > 0 and first.imag == 0


def test_modal_form_of_real_eigenvalues_is_real_when_eig_answers_complex(textbook, monkeypatch):
    """numpy 2.5's ``eig`` returns complex eigenpairs for every real matrix (2.4 and before:
    real ones where the eigenvalues are real), so textbook's eigenvalues came back as
    ``-100+0j, ...`` and ``cf(0)`` as ``(0.01, -6.9e-18, 0)``: the module's doctests failed
    on Python 3.12/3.13, where pip resolves numpy 2.5. Taken here on any numpy."""
    real_eig = np.linalg.eig

    def complex_eig(a):
        lam, V = real_eig(a)  # noqa: N806
        return lam.astype(complex), V.astype(complex)

    A, B = _seed_order(textbook)
    want = modal.modal(A)
    monkeypatch.setattr(np.linalg, "eig", complex_eig)
    md = modal.modal(A)
    assert np.isrealobj(md.eigenvalues) and np.isrealobj(md.Q) and np.isrealobj(md.J)
    np.testing.assert_array_equal(md.eigenvalues, want.eigenvalues)
    np.testing.assert_array_equal(md.Q, want.Q)
    cf = modal.step_closed_form(A, B, u=1.0, x0=[0.0, 0.01, 0.0])
    assert np.isrealobj(cf.coefficients)
    np.testing.assert_array_equal(cf(0.0), modal.step_closed_form(A, B, u=1.0, x0=[0.0, 0.01, 0.0], md=want)(0.0))
    # a matrix with complex eigenvalues keeps its complex form
    assert np.iscomplexobj(modal.modal([[0.0, 1.0], [-1.0, 0.0]]).eigenvalues)


def test_modal_refuses_a_defective_matrix():
    with pytest.raises(ValueError, match="defective"):
        modal.modal([[1.0, 1.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="square"):
        modal.modal(np.ones((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        modal.modal([[np.nan, 0.0], [0.0, 1.0]])


# ---------------------------------------------------------------------------------------------
# closed form: seed 001 "Step Response", "Closed Form Solution"


def test_seed_001_closed_form_coefficients(textbook):
    A, B = _seed_order(textbook)
    # the seed's x(0) = (0, .01, 0) and u(t) = 1, both as deviations from the equilibrium
    cf = modal.step_closed_form(A, B, u=1.0, x0=[0.0, 0.01, 0.0])
    lam = cf.eigenvalues  # (-100, -31.3369, +31.3369)
    np.testing.assert_allclose(lam, [-100.0, -31.3369, 31.3369], rtol=1e-5)
    # x2(t) = .002854 + 3.1082e-4 e^{-100t} + .0029215 e^{-31.3369t} + .0039133 e^{31.3369t}
    assert cf.constant[1] == pytest.approx(0.002854, rel=1e-4)
    np.testing.assert_allclose(cf.coefficients[1], [3.1082e-4, 0.0029215, 0.0039133], rtol=1e-4)
    # x1(t) = 1 - e^{-100t}
    assert cf.constant[0] == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(cf.coefficients[0], [-1.0, 0.0, 0.0], atol=1e-12)
    # x3(t): the seed prints -.091549 e^{-31.3369t} + .12263 e^{31.3369t} and leaves out the
    # -0.03108 e^{-100t} term of its own step response, so its v(0) is 0.031 m/s, not 0
    np.testing.assert_allclose(cf.coefficients[2], [-0.03108, -0.091549, 0.12263], rtol=1e-4)
    assert cf.constant[2] == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(cf(0.0), [0.0, 0.01, 0.0], atol=1e-15)
    assert -0.091549 + 0.12263 == pytest.approx(0.031081, rel=1e-4)  # the seed's printed v(0)
    # the constant is the final value -A^-1 B u of the stable part
    np.testing.assert_allclose(cf.constant, -np.linalg.solve(A, B[:, 0]), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", PRESET_NAMES)
@pytest.mark.parametrize("input", ["voltage", "duty"])
def test_closed_form_matches_control_forced_response(name, input):
    p, eq = _nominal(name)
    ss = physics.linearize(p, eq, input=input)
    du = 0.02 * (eq.voltage if input == "voltage" else eq.duty)
    dx0 = np.array([1e-4, -2e-3, 0.01 * eq.current])
    t = np.linspace(0.0, 0.08, 801)
    ours = modal.step_closed_form(ss.A, ss.B, du, dx0)(t)
    ref = control.forced_response(ss.to_control(), T=t, U=np.full(t.shape, du), X0=dx0).states
    for j in range(3):
        np.testing.assert_allclose(ours[j], ref[j], rtol=0, atol=1e-7 * np.max(np.abs(ref[j])))
    # and through linear_response, in absolute coordinates
    u0 = eq.voltage if input == "voltage" else eq.duty
    resp = responses.linear_response(p, eq, t, u0 + du, x0=eq.x + dx0, input=input)
    for j in range(3):
        np.testing.assert_allclose(resp.x[j] - eq.x[j], ours[j], rtol=0, atol=1e-12 * np.max(np.abs(ours[j])))


def test_closed_form_of_a_mimo_model_with_a_zero_eigenvalue():
    # two inputs, an integrator (zero eigenvalue: a ramp term) and a complex pair
    A = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -5.0, -1.0, 0.3], [0.0, 0.0, 0.0, -2.0]])
    B = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.5, 1.0]])
    u, x0 = np.array([0.7, -0.2]), np.array([0.1, 0.0, -0.3, 0.2])
    cf = modal.step_closed_form(A, B, u, x0)
    assert np.any(cf.ramp != 0)
    t = np.linspace(0.0, 3.0, 301)
    sys = control.ss(A, B, np.eye(4), np.zeros((4, 2)))
    ref = control.forced_response(sys, T=t, U=np.repeat(u[:, None], t.size, axis=1), X0=x0).states
    np.testing.assert_allclose(cf(t), ref, rtol=0, atol=1e-8)
    with pytest.raises(ValueError, match="u must be 2 finite value"):
        modal.step_closed_form(A, B, 1.0)


# ---------------------------------------------------------------------------------------------
# linear vs nonlinear


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_linear_and_nonlinear_agree_for_a_microvolt_step(name):
    p, eq = _nominal(name) if name != "textbook" else (physics.preset(name), physics.equilibrium(physics.preset(name), voltage=7.0))
    cmp = responses.compare_step(p, eq, 1e-6, duration=0.05)
    assert cmp.nonlinear.t[-1] == pytest.approx(0.05)
    assert cmp.stop is None
    for j in range(3):
        excursion = np.max(np.abs(cmp.nonlinear.x[j] - eq.x[j]))
        assert excursion > 0
        diff = np.max(np.abs(cmp.linear.x[j] - cmp.nonlinear.x[j]))
        assert diff <= 1e-6 * excursion, (name, j, diff / excursion)


def test_held_signal_through_python_control_matches_the_plant(textbook):
    p, eq = textbook
    t = np.arange(201) * 5e-4
    rng = np.random.default_rng(0)
    u = eq.voltage + 1e-6 * np.repeat(rng.normal(size=21), 10)[: t.size]
    lin = responses.linear_response(p, eq, t, u)
    nl = responses.nonlinear_response(p, t, u, eq.x)
    for j in range(3):
        excursion = np.max(np.abs(nl.x[j] - eq.x[j]))
        assert np.max(np.abs(lin.x[j] - nl.x[j])) <= 1e-6 * excursion
    # a constant signal through the sampled (python-control) path equals the closed form
    held = responses.linear_response(p, eq, t, np.full(t.size, eq.voltage + 0.01))
    closed = responses.linear_response(p, eq, t, eq.voltage + 0.01)
    for j in range(3):
        scale = np.max(np.abs(closed.x[j] - eq.x[j]))
        np.testing.assert_allclose(held.x[j], closed.x[j], rtol=0, atol=1e-9 * scale)


def test_the_parting_table_of_docs_analysis_is_what_compare_step_gives():
    """docs/analysis.md, "Where linear and nonlinear part": each row's step (+1 % of the
    equilibrium voltage but textbook's), parting and stop times, to the digits printed (it gave
    khalil's step as +0.0627 V, 1 % of 6.26418 V being 0.0626 V)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "analysis.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `(\w+)` [\d.]+ (?:mm|V), \+([\d.]+) V \| ([\d.]+) s \| ([\d.]+) s \| ([\d.]+) s \| ([\d.]+) s \|$",
                      text, flags=re.M)
    assert [r[0] for r in rows] == ["textbook", "textbook", "mls", "khalil", "hafner"]
    for name, step, *times in rows:
        p = physics.preset(name)
        eq = physics.equilibrium(p, voltage=7.0) if name == "textbook" else physics.equilibrium(p, gap=p.z_nominal)
        if name != "textbook":
            assert f"{0.01 * eq.voltage:.3g}" == step, (name, step)
        cmp = responses.compare_step(p, eq, float(step) if name == "textbook" else 0.01 * eq.voltage)
        got = [*cmp.parting_times, cmp.stop_time, cmp.linear_stop_time]
        assert [f"{t:.4f}" for t in got] == times, name


def _seed_001_reference(u: float, t_end: float):
    """The seed's own equations, integrated by scipy, and its linearisation by expm.

    The force is evaluated at max(z, 0.1 mm), the package's documented regularisation, so the
    approach to the face stays integrable.
    """
    z0 = SEED_K * 7.0**2 / (SEED_M * SEED_G * SEED_R**2)

    def f(t, x):
        z, v, i = x
        return [v, SEED_G - SEED_K * i * i / (SEED_M * max(z, 1e-4)), (u - SEED_R * i) / SEED_L]

    def hit(t, x):
        return x[0]

    hit.terminal = True
    sol = scipy.integrate.solve_ivp(f, (0, t_end), [z0, 0.0, 7.0], events=hit, rtol=1e-11, atol=1e-14, dense_output=True)
    t_stop = float(sol.t_events[0][0])
    A = np.array([[0, 1, 0], [SEED_K * 49 / (SEED_M * z0**2), 0, -2 * SEED_K * 7 / (SEED_M * z0)], [0, 0, -SEED_R / SEED_L]])
    big = np.zeros((4, 4))
    big[:3, :3], big[2, 3] = A, 1 / SEED_L
    h = 1e-5
    t = np.arange(0.0, t_stop, h)
    step = scipy.linalg.expm(big * h)  # exact over h for the held input
    dx, dz_lin = np.zeros(3), np.empty(t.size)
    for k in range(t.size):
        dz_lin[k] = dx[0]
        dx = step[:3, :3] @ dx + step[:3, 3] * (u - 7.0)
    dz_nl = sol.sol(t)[0] - z0
    return t, dz_lin, dz_nl, t_stop


def test_textbook_step_parting_and_stop_times_match_an_independent_solution(textbook):
    p, eq = textbook
    cmp = responses.compare_step(p, eq, 0.01)
    t, dz_lin, dz_nl, t_stop = _seed_001_reference(7.01, 0.5)
    rel = np.abs(dz_lin - dz_nl) / np.maximum(np.maximum.accumulate(np.abs(dz_nl)), 1e-300)
    expected = [t[np.flatnonzero(rel > thr)[0]] for thr in (0.01, 0.1)]
    assert cmp.thresholds == (0.01, 0.1)
    np.testing.assert_allclose(cmp.parting_times, expected, atol=2e-5)  # the reference grid is 1e-5 s
    # the figures: more than 1 % after 0.11 s, 10 % after 0.18 s, contact at 0.205 s
    assert 0.110 < cmp.parting_times[0] < 0.115
    assert 0.175 < cmp.parting_times[1] < 0.180
    assert cmp.stop == "magnet face"
    assert cmp.stop_time == pytest.approx(t_stop, abs=1e-6)
    assert cmp.stop_time == pytest.approx(0.205, abs=1e-3)
    assert cmp.linear_stop_time is not None and cmp.linear_stop_time > cmp.stop_time
    # after contact the ball rests on the face
    after = cmp.nonlinear.t > cmp.stop_time + 1e-3
    assert np.all(cmp.nonlinear.x[0, after] == 0.0) and np.all(cmp.nonlinear.x[1, after] == 0.0)


def test_a_downward_step_ends_at_the_end_of_travel(textbook):
    p, eq = textbook
    cmp = responses.compare_step(p, eq, -0.5)
    assert cmp.stop == "end of travel"
    assert cmp.nonlinear.x[0, -1] == pytest.approx(p.z_max)
    assert all(t is not None and t < cmp.stop_time for t in cmp.parting_times)


def test_duty_step_equals_the_same_voltage_step():
    p, eq = _nominal("mls")
    by_voltage = responses.compare_step(p, eq, 0.05, duration=0.05)
    by_duty = responses.compare_step(p, eq, 0.05 / p.E, input="duty", duration=0.05)
    np.testing.assert_allclose(by_duty.nonlinear.x, by_voltage.nonlinear.x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(by_duty.linear.x, by_voltage.linear.x, rtol=1e-9, atol=1e-15)


def test_responses_take_a_bipolar_drives_negative_inputs():
    # a bipolar drive's duties span [-1, 1] (volts [-E, E]): the equilibrium a negative duty
    # holds (a negative current, the force goes with i^2) is the responses' operating point too
    p = physics.preset("hafner").replace(bipolar=True)
    eq = physics.equilibrium(p, duty=-0.3)
    assert eq.voltage == pytest.approx(-18.0)
    t = np.linspace(0.0, 0.01, 11)
    held = responses.linear_response(p, eq, t, eq.voltage)
    np.testing.assert_allclose(held.x, np.broadcast_to(eq.x[:, None], held.x.shape), rtol=0, atol=1e-12)
    by_voltage = responses.compare_step(p, eq, -0.18, duration=0.02)
    by_duty = responses.compare_step(p, eq, -0.003, input="duty", duration=0.02)
    np.testing.assert_allclose(by_duty.nonlinear.x, by_voltage.nonlinear.x, rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match=r"voltage -60\.5 V is outside the drive's range \[-60, 60\] V"):
        responses.compare_step(p, eq, -42.5)
    with pytest.raises(ValueError, match=r"duty -1\.1 is outside the drive's range \[-1, 1\]"):
        responses.compare_step(p, eq, -0.8, input="duty")


def test_responses_refuse_bad_input(textbook):
    p, eq = textbook
    with pytest.raises(ValueError, match=r"voltage 12\.5 V is outside the drive's range \[0, 12\] V"):
        responses.compare_step(p, eq, 5.5)
    with pytest.raises(ValueError, match=r"duty 1\.1 is outside the drive's range \[0, 1\]"):
        responses.compare_step(p, eq, 1.1 - eq.duty, input="duty")
    with pytest.raises(ValueError, match="step must be finite"):
        responses.compare_step(p, eq, float("nan"))
    with pytest.raises(ValueError, match="input must be 'voltage' or 'duty'"):
        responses.compare_step(p, eq, 0.01, input="current")
    with pytest.raises(ValueError, match="x0 must hold 3 values"):
        responses.compare_step(p, eq, 0.01, dx0=[0.0, 0.0])
    with pytest.raises(ValueError, match="outside the travel"):
        responses.compare_step(p, eq, 0.01, dx0=[0.05, 0.0, 0.0])
    with pytest.raises(ValueError, match="duration must be a finite time > 0 s"):
        responses.compare_step(p, eq, 0.01, duration=-1.0)
    with pytest.raises(ValueError, match="overflows past 22.3 s"):
        responses.compare_step(p, eq, 0.01, duration=30.0)
    with pytest.raises(ValueError, match="overflows"):
        responses.linear_response(p, eq, np.linspace(0.0, 30.0, 11), 7.01)
    with pytest.raises(ValueError, match="at most 1000000"):
        responses.compare_step(p, eq, 0.01, duration=100.0, dt=1e-5)
    with pytest.raises(ValueError, match="t must start at 0 s"):
        responses.linear_response(p, eq, [0.1, 0.2], 7.0)
    with pytest.raises(ValueError, match="uniform grid"):
        responses.nonlinear_response(p, [0.0, 0.1, 0.3], 7.0, eq.x)
    with pytest.raises(ValueError, match=r"signal of shape \(1, 3\)"):
        responses.linear_response(p, eq, [0.0, 0.1, 0.2], np.ones((2, 3)))
    with pytest.raises(ValueError, match="substeps must be an integer >= 1"):
        responses.nonlinear_response(p, [0.0, 0.1], 7.0, eq.x, substeps=True)


def test_nonlinear_response_refuses_work_it_cannot_finish_before_starting(monkeypatch):
    """A coarse grid's samples each take many RK4 sub-steps: a t step past MAX_SUBSTEPS names t's
    step (not a substeps the caller never gave), and samples times sub-steps past MAX_RK4_STEPS
    (10^6 samples of 10^4 sub-steps ran for hours) are refused before the first sample."""
    p, eq = _nominal("mls")
    calls = []
    monkeypatch.setattr(responses, "rk4_step", lambda *a, **k: calls.append(1) or np.asarray(a[1]))
    with pytest.raises(ValueError, match=r"t's step 30 s needs \d+ RK4 sub-steps per sample .* at most 100000, a t step of at most"):
        responses.nonlinear_response(p, np.arange(3) * 30.0, eq.voltage, eq.x)
    with pytest.raises(ValueError, match=r"1000000 samples of \d+ RK4 sub-steps each .* at most 1e\+08 in all"):
        responses.nonlinear_response(p, np.arange(10**6) * 1.0, eq.voltage, eq.x)
    with pytest.raises(ValueError, match=r"at most 1e\+08 in all"):
        responses.compare_step(p, eq, 0.01, duration=2.0, substeps=100_000)
    with pytest.raises(ValueError, match="substeps must be an integer >= 1 and at most 100000"):
        responses.nonlinear_response(p, [0.0, 0.1], 7.0, eq.x, substeps=100_001)
    assert not calls  # refused before any integration
    ok = responses.nonlinear_response(p, np.arange(3) * 1.0, eq.voltage, eq.x)  # 13 000 sub-steps a sample: fine
    assert ok.x.shape == (3, 3) and len(calls) == 2
    seen = []
    responses.nonlinear_response(p, np.arange(501) * 0.002, eq.voltage, eq.x, progress=lambda done, total: seen.append((done, total)))
    assert len(seen) == 100 and seen[-1] == (500, 501)  # long work shows progress


# ---------------------------------------------------------------------------------------------
# energy books


@pytest.mark.parametrize("name", CO_ENERGY_PRESETS)
def test_euler_lagrange_presets_conserve_energy(name):
    # seed 000's model: force L'(z) i^2 / 2 and back-EMF L'(z) v i from one co-energy
    p, eq = _nominal(name)
    cmp = responses.compare_step(p, eq, 0.02 * eq.voltage, dx0=[0.0, 0.0, 0.0], duration=0.06)
    books = energy.energy_balance(p, cmp.nonlinear)
    assert books.magnetic_work != 0 and books.field_energy_change != 0
    assert books.relative_residual < 1e-6


def test_textbook_model_does_not_conserve_energy(textbook):
    p, eq = textbook
    cmp = responses.compare_step(p, eq, 0.01, duration=0.06)
    books = energy.energy_balance(p, cmp.nonlinear)
    # the electrical side balances on its own (L di/dt = u - R i: no back-EMF) ...
    net = books.electrical_input - books.ohmic_loss
    assert net == pytest.approx(books.field_energy_change, rel=1e-6)
    # ... so the work of the force K i^2 / z is missing from the books: 3.2 % of the net input
    assert books.magnetic_work > 0
    assert books.residual == pytest.approx(-books.magnetic_work, rel=1e-4)
    assert books.relative_residual == pytest.approx(0.0324, abs=5e-4)
    # by contact the ball has gained many times the energy the supply put into the field
    full = energy.energy_balance(p, responses.compare_step(p, eq, 0.01).nonlinear)
    assert full.t_end < 0.205 and full.relative_residual > 20


# ---------------------------------------------------------------------------------------------
# seed 000's Jacobian entry A[2, 0]


def test_seed_000_printed_jacobian_entry_has_1_over_l_and_1_over_l2_swapped():
    p = physics.preset("mls")
    law = p.magnetics
    z, v, i, u = 0.009, -0.05, 0.9, 3.0  # moving, and u != R i: away from the equilibrium
    A, _ = physics.jacobian(p, [z, v, i], u)
    L, dL, d2L = law.L(z), law.dL(z), law.d2L(z)
    h = 1e-7
    fd = (physics.derivatives(p, [z + h, v, i], u)[2] - physics.derivatives(p, [z - h, v, i], u)[2]) / (2 * h)
    corrected = (dL**2 / L**2 - d2L / L) * v * i + (p.R * i - u) * dL / L**2
    printed = (dL**2 / L - d2L / L**2) * v * i  # seed 000: 1/L and 1/L^2 swapped, u-term missing
    assert A[2, 0] == pytest.approx(fd, rel=1e-6)
    assert A[2, 0] == pytest.approx(corrected, rel=1e-12)
    assert abs(printed - fd) > 0.5 * abs(fd)
    # even at u = R i (only the motional part left) the printed entry is wrong
    A_eq, _ = physics.jacobian(p, [z, v, i], p.R * i)
    assert A_eq[2, 0] == pytest.approx((dL**2 / L**2 - d2L / L) * v * i, rel=1e-12)
    assert abs(printed - A_eq[2, 0]) > 0.5 * abs(A_eq[2, 0])


# ---------------------------------------------------------------------------------------------
# default steps, the time grid, parting times (pinned by hand mutation)


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_default_steps_take_the_largest_1_2_5_step_under_the_fastest_mode(name):
    """dt is the largest 1, 2 or 5 x 10^k not above 0.05 / |lambda_max|, with enough RK4
    sub-steps for h |lambda_max| <= 0.01; the textbook plant's bound is exactly 5e-4 s."""
    p, eq = _nominal(name)
    A, _ = physics.jacobian(p, eq.x, eq.voltage)
    rate = float(np.max(np.abs(np.linalg.eigvals(A))))
    dt, substeps = responses.default_steps(p, eq.x, eq.voltage)
    bound = 0.05 / rate
    k = np.floor(np.log10(dt))
    assert round(dt / 10.0**k, 9) in (1.0, 2.0, 5.0)
    assert dt <= bound * (1 + 1e-9)
    nxt = {1: 2.0, 2: 2.5, 5: 2.0}[round(dt / 10.0**k)]  # the next 1-2-5 value is dt * nxt
    assert dt * nxt > bound
    assert substeps == max(1, int(np.ceil(dt * rate / 0.01 - 1e-9)))
    if name == "textbook":
        assert (dt, substeps) == (0.0005, 5)


def test_time_grid_with_a_repeated_sample_is_refused(textbook):
    """A grid must be strictly increasing: a repeated time (a zero step) is refused, also for
    the closed-form step, which otherwise takes any grid."""
    p, eq = textbook
    with pytest.raises(ValueError, match="strictly increasing"):
        responses.linear_response(p, eq, [0.0, 1e-3, 1e-3, 2e-3], 7.1)
    r = responses.linear_response(p, eq, [0.0, 1e-3, 3e-3], 7.1)  # non-uniform is fine for a step
    assert r.x.shape == (3, 3)


def test_parting_times_use_the_running_excursion_not_the_current_one():
    """The difference is relative to the largest excursion so far: a moment where the nonlinear
    gap passes back through the reference does not count as parting; crossings interpolate."""
    t = np.arange(4.0)
    u = np.zeros((1, 4))

    def resp(z):
        return responses.Response(t=t, x=np.vstack([z, np.zeros(4), np.zeros(4)]), u=u, input="voltage")

    nl = resp(np.array([0.0, 1.0, 0.0, 0.0]))
    lin = resp(np.array([0.0, 1.0, 0.005, 0.0]))  # 0.5 % of the running excursion 1.0
    assert responses.parting_times(lin, nl, 0.0, (0.01,)) == (None,)
    assert responses.parting_times(lin, nl, 0.0, (0.004,)) == (pytest.approx(1.0 + 0.004 / 0.005),)


def test_energy_balance_needs_three_samples_before_contact(textbook):
    """The books need at least 3 samples before the ball first touches a stop: a response that
    reaches the magnet face at its third sample is refused, one that reaches it at its fourth is
    taken."""
    p, eq = textbook
    t = np.arange(6) * 1e-4
    x = np.repeat(np.asarray(eq.x, dtype=float)[:, None], 6, axis=1)
    u = np.full((1, 6), float(eq.voltage))
    x2 = x.copy()
    x2[0, 2:] = 0.0
    with pytest.raises(ValueError, match="at least 3 samples before the first contact, got 2"):
        energy.energy_balance(p, responses.Response(t=t, x=x2, u=u, input="voltage"))
    x3 = x.copy()
    x3[0, 3:] = 0.0
    assert energy.energy_balance(p, responses.Response(t=t, x=x3, u=u, input="voltage")).t_end == pytest.approx(2e-4)


def test_an_unreachable_equilibrium_names_the_drives_full_duty_volts():
    """On a knee drive full duty drives u(1) = 2.92 V, not the E = 4.62 V the message named."""
    p = physics.preset("data/uaq-levitador/rig.yaml")
    with pytest.raises(ValueError, match=r"duty w = 1\.2\d+ > 1 \(full duty drives u\(1\) = 2\.9249\d* V\)"):
        physics.equilibrium(p, gap=0.02)


@pytest.mark.parametrize("module", [analysis, responses, modal], ids=lambda m: m.__name__)
def test_the_module_docstrings_examples_run_as_doctests(module):
    """The examples at the head of the analysis modules are doctests, outputs included (they
    showed none, so ``pytest --doctest-modules`` failed each of them)."""
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


# ---------------------------------------------------------------------------------------------
# bad inputs to the analysis API: named, before any work


def test_analysis_functions_refuse_bad_types_and_shapes_naming_the_field(textbook):
    """numpy's float cast took ``u="1"`` and ``u=True`` as the input 1 in ``step_closed_form``;
    ``zoh`` ran on a negative or bool period and failed inside numpy on a wrong shape; a string
    ``dt`` reached ``np.isfinite``; mismatched matrices failed inside ``np.poly``; ``dx0``'s
    error named ``x0``."""
    p, eq = textbook
    A, B, C, D = physics.linearize(p, eq)
    for u in ("1", True):
        with pytest.raises(TypeError, match="u must be a real number"):
            modal.step_closed_form(A, B, u=u)
    with pytest.raises(TypeError, match="x0 must be a real number"):
        modal.step_closed_form(A, B, u=1.0, x0=[0.0, True, 0.0])
    for dt, error in ((-0.002, ValueError), (True, TypeError), ("0.002", TypeError)):
        with pytest.raises(error, match=r"dt must be a finite real number > 0"):
            zoh(A, B, dt)
    with pytest.raises(ValueError, match=r"B must be a 2-D array with A's 3 rows, got shape \(2, 1\)"):
        zoh(A, B[:2], 0.002)
    with pytest.raises(ValueError, match=r"A must be a square non-empty 2-D array, got shape \(3, 2\)"):
        zoh(A[:, :2], B, 0.002)
    with pytest.raises(TypeError, match=r"dt must be a finite time > 0 s \(a real number\), got '0.001'"):
        responses.compare_step(p, eq, 0.01, dt="0.001")
    with pytest.raises(TypeError, match="duration must be a finite time > 0 s"):
        responses.compare_step(p, eq, 0.01, duration=True)
    with pytest.raises(ValueError, match=r"dx0 must hold 3 values, one per state, got shape \(1,\)"):
        responses.compare_step(p, eq, 0.01, dx0=[0.001])
    with pytest.raises(ValueError, match=r"B must be a non-empty 3 x any array .* got shape \(2, 1\)"):
        physics.siso_transfer_function(physics.StateSpace(A, B[:2], C, D))
    with pytest.raises(ValueError, match=r"D must be a non-empty 1 x 1 array .* got shape \(1, 2\)"):
        physics.siso_transfer_function(physics.StateSpace(A, B, C, np.zeros((1, 2))))


def test_a_thermal_steady_state_outside_the_models_range_names_the_gap():
    """The two-coil plant at 18 mm, both windings at one duty, settles at 377 C: refused as a
    ``state T = [376.7] C`` that the caller never gave, from the derivatives' own check."""
    two = physics.two_coil_preset("mls")
    with pytest.raises(ValueError, match=r"no thermal steady state at gap 0.018 m within the model's -100 to 300 C: .* 376.7\d* C"):
        physics.equilibrium(two, gap=0.018, effects=["thermal"])
    eq = physics.equilibrium(two, gap=0.018, effects=["thermal"], temperature=60.0)  # held: the gap is reachable
    assert eq.x[-1] == 60.0
