"""Seed 001's analysis of any preset, as a report: ``python -m maglev_gym.analysis``.

The report follows seed 001 from the equilibrium to the comparison with the nonlinear plant:

1. the equilibrium and the linearisation ``A, B, C, D`` (:func:`maglev_gym.physics.linearize`);
2. eigenvalues and eigenvectors, ``Q``, ``Q^-1``, ``J`` (:mod:`maglev_gym.physics.modal`);
3. the closed-form response to the input step (from the initial offset, if any);
4. each transfer function in expanded and factored form, and the poles and zeros of ``G(s)``
   and of the step's output ``G(s) / s`` (python-control);
5. where the linear and nonlinear responses part, and when the ball reaches a stop
   (:mod:`maglev_gym.physics.responses`);
6. the energy books of the nonlinear run (:mod:`maglev_gym.physics.energy`).

With ``--out DIR`` it also writes ``report.txt``, ``step_response.png`` (linear and nonlinear
responses overlaid, one panel per state), ``pole_zero.png`` (python-control's pole-zero map of
``G(s)`` and ``G(s)/s``) and ``responses.csv`` (both trajectories), all at once: a failed run
leaves no half-written folder.

Example (seed 001's operating point, a +0.01 V step)::

    python -m maglev_gym.analysis --preset textbook --voltage 7 --step 0.01 --out runs/textbook

and seed 001's own closed form (a 1 V step from a 10 mm gap offset)::

    python -m maglev_gym.analysis --preset textbook --voltage 7 --step 1 --dx0 0.01,0,0

``--plant two-coil`` analyses the coupled-coil plant of ``MagLevTwoCoil-v0``
(:func:`maglev_gym.physics.two_coil_preset`): state ``(z, v, i, i2)``, one input per winding
(``u1, u2``). Its operating point is set by ``--gap`` (both windings at one duty, or winding 2
held at ``--duty2``); ``--step`` takes one value per winding, and the report gives the transfer
function from each winding's input to the gap, says which input the step drives and, for a
step on both, the step's own output ``Z(s) = (s1 G_1(s) + s2 G_2(s)) / s``::

    python -m maglev_gym.analysis --plant two-coil --preset mls --step 0,0.02

The functions take plain data, so a notebook can use them too: :func:`analyse` returns an
:class:`Analysis`, :func:`format_report` its text and :func:`write_outputs` its files.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import control
import numpy as np

from maglev_gym import physics
from maglev_gym.checks import (
    ArgumentParser,
    finite_number,
    positive_number,
    unwritable_reason,
    user_path,
)
from maglev_gym.outputs import file_figure, is_terminal, write_folder
from maglev_gym.physics import energy, modal, preset_file, responses
from maglev_gym.physics.analysis import INPUT_NAMES, siso_transfer_function

__all__ = ["Analysis", "Channel", "analyse", "format_report", "write_outputs", "main"]

#: Plot labels of the named states: (quantity, unit, factor from SI).
_STATE_LABELS = {"z": ("gap", "mm", 1e3), "v": ("velocity", "m/s", 1.0), "i": ("current", "A", 1.0),
                 "i2": ("current i2", "A", 1.0)}
_STATE_UNITS = {"z": "m", "v": "m/s", "i": "A", "i2": "A"}
_INPUT_UNITS = {"voltage": "V", "duty": ""}

OUTPUT_FILES = ("report.txt", "step_response.png", "pole_zero.png", "responses.csv")

#: ``--plant`` choices: the one-coil plant of ``MagLev-v0`` (:func:`maglev_gym.physics.preset`)
#: and the coupled-coil plant of ``MagLevTwoCoil-v0`` (:func:`maglev_gym.physics.two_coil_preset`).
PLANTS = ("one-coil", "two-coil")


class Channel(NamedTuple):
    """One input-output pair's transfer function ``G(s)`` and the step's output ``G(s) / s``."""

    output: str
    input: str
    G: Any  #: control.TransferFunction
    G_step: Any  #: control.TransferFunction, G(s) / s


class Analysis(NamedTuple):
    """Everything the report prints and plots."""

    params: physics.PlantParams
    equilibrium: physics.Equilibrium
    input: str  #: "voltage" or "duty"
    model: physics.StateSpace  #: the linearisation
    system: Any  #: the linearisation as a named control.StateSpace
    modal: modal.Modal
    closed_form: modal.ClosedForm  #: the step's response in deviations (with the offset dx0)
    dx0: np.ndarray
    channels: list[Channel]  #: one per input (winding), to the gap
    step_output: Channel | None  #: the step's own output: its channel where one input is stepped,
    #: ``sum_j step_j G_j(s)`` (and over s) where several are; None for a zero step of several inputs
    comparison: responses.StepComparison
    energy: energy.EnergyBalance | None  #: None where the books do not apply
    energy_note: str  #: why energy is None, else ""


def analyse(
    params: physics.PlantParams,
    eq: physics.Equilibrium,
    *,
    step: Any,
    input: str = "voltage",
    dx0: Any = None,
    duration: float | None = None,
    dt: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Analysis:
    """The whole analysis of ``params`` about ``eq`` for an input ``step`` (see the module).

    Arguments as :func:`maglev_gym.physics.responses.compare_step`; ``progress(done, total)``
    is called as the nonlinear run advances.
    """
    comparison = responses.compare_step(
        params, eq, step, input=input, dx0=dx0, duration=duration, dt=dt, progress=progress
    )
    model = physics.linearize(params, eq, input=input)
    m = model.B.shape[1]
    system = model.to_control(states=list(physics.state_names(params)), inputs=_input_labels(input, m),
                              name=params.name)
    md = modal.modal(model.A)
    dx0_arr = comparison.nonlinear.x[:, 0] - np.asarray(eq.x, dtype=float)
    cf = modal.step_closed_form(model.A, model.B, comparison.step, dx0_arr, md=md)
    channels = [
        _channel(model, k, j, system.output_labels[k], system.input_labels[j])
        for k in range(model.C.shape[0])
        for j in range(m)
    ]
    step_output = _step_output(model, comparison.step, channels, system)
    try:
        books, note = energy.energy_balance(params, comparison.nonlinear), ""
    except ValueError as err:
        books, note = None, str(err)
    return Analysis(
        params=params,
        equilibrium=eq,
        input=input,
        model=model,
        system=system,
        modal=md,
        closed_form=cf,
        dx0=dx0_arr,
        channels=channels,
        step_output=step_output,
        comparison=comparison,
        energy=books,
        energy_note=note,
    )


def _input_labels(input: str, m: int) -> list[str]:
    """Names of the linear model's inputs: ``u`` (``w`` for duty) for one coil, ``u1, u2`` for
    the windings of the two-coil plant."""
    name = INPUT_NAMES[input]
    return [name] if m == 1 else [f"{name}{j + 1}" for j in range(m)]


def _channel(model: physics.StateSpace, k: int, j: int, output: str, input: str) -> Channel:
    tf = siso_transfer_function(model, output=k, input=j)
    G = tf.to_control(input=input, output=output)  # noqa: N806
    G_step = control.tf(tf.num, np.polymul(tf.den, [1.0, 0.0]), inputs=[input], outputs=[output])  # noqa: N806
    return Channel(output=output, input=input, G=G, G_step=G_step)


def _step_output(model: physics.StateSpace, step: np.ndarray, channels: list[Channel], system: Any) -> Channel | None:
    """The step's own output (see :attr:`Analysis.step_output`): for steps on several inputs,
    the channel of the input direction ``B step`` (its ``G`` is ``sum_j step_j G_j(s)``)."""
    stepped = np.flatnonzero(step)
    if model.B.shape[1] == 1:
        return channels[0]
    if stepped.size == 0:
        return None
    if stepped.size == 1:
        return channels[int(stepped[0])]
    combined = physics.StateSpace(model.A, model.B @ step[:, None], model.C, model.D @ step[:, None])
    return _channel(combined, 0, 0, system.output_labels[0], "step")


# ---------------------------------------------------------------------------------------------
# text


def _g(x: float, digits: int = 6) -> str:
    return f"{x + 0.0:.{digits}g}"  # (+ 0.0: no "-0")


def _c(x: complex, digits: int = 6) -> str:
    x = complex(x) + 0.0  # (+ 0.0: no "-0")
    if abs(x.imag) <= 1e-12 * abs(x):  # rounding left by a complex Q
        x = complex(x.real, 0.0)
    if x.imag == 0:
        return _g(x.real, digits)
    return f"{_g(x.real, digits)} {'+' if x.imag > 0 else '-'} {_g(abs(x.imag), digits)}j"


def _matrix(M: np.ndarray, indent: str = "    ") -> str:  # noqa: N803
    M = np.atleast_2d(M)  # noqa: N806
    cells = [[_c(v) for v in row] for row in M]
    width = max(len(c) for row in cells for c in row)
    return "\n".join(indent + "[ " + "  ".join(c.rjust(width) for c in row) + " ]" for row in cells)


def _poly(coeffs: np.ndarray, var: str = "s") -> str:
    """``c0 s^n + c1 s^(n-1) + ...`` with signs folded in."""
    coeffs = np.real_if_close(np.asarray(coeffs))
    deg = len(coeffs) - 1
    terms = []
    for p, c in enumerate(coeffs):
        c = float(np.real(c))
        if c == 0:
            continue
        power = deg - p
        mag = abs(c)
        body = "" if (mag == 1 and power > 0) else _g(mag)
        if power >= 1:
            body += (" " if body else "") + (var if power == 1 else f"{var}^{power}")
        terms.append(("-" if c < 0 else "+", body))
    if not terms:
        return "0"
    first_sign, first = terms[0]
    out = ("-" if first_sign == "-" else "") + first
    for sign, body in terms[1:]:
        out += f" {sign} {body}"
    return out


def _factors(roots: np.ndarray) -> list[str]:
    """``(s - r)`` for real roots, ``(s^2 + a s + b)`` for each complex-conjugate pair."""
    out = []
    for r in sorted(roots, key=lambda r: (r.real, r.imag)):
        if abs(r.imag) <= 1e-9 * max(abs(r), 1.0):
            re = float(r.real)
            out.append("s" if re == 0 else f"(s {'-' if re > 0 else '+'} {_g(abs(re))})")
        elif r.imag > 0:
            out.append(f"({_poly(np.array([1.0, -2 * r.real, abs(r) ** 2]))})")
    return out


def _factored(G: Any) -> str:  # noqa: N803
    num, den = np.asarray(G.num[0][0], dtype=float), np.asarray(G.den[0][0], dtype=float)
    gain = num[0] / den[0]
    zeros, poles = np.roots(num), np.roots(den)
    top = " ".join([_g(gain)] + _factors(zeros))
    bottom = " ".join(_factors(poles)) or "1"
    return f"{top} / ({bottom})" if len(_factors(poles)) > 1 else f"{top} / {bottom}"


def _roots_text(roots: np.ndarray) -> str:
    roots = sorted(np.atleast_1d(roots), key=lambda r: (r.real, r.imag))
    return ", ".join(_c(r) for r in roots) if len(roots) else "none"


def _tf_lines(ch: Channel, g: str) -> list[str]:
    """A channel's transfer function ``g(s)``, expanded and factored, and the poles and zeros
    of ``g(s)`` and of its step's output ``g(s) / s``."""
    pad = " " * (len(g) - 1)
    return [
        f"    expanded: ({_poly(ch.G.num[0][0])}) / ({_poly(ch.G.den[0][0])})",
        f"    factored: {_factored(ch.G)}",
        f"    poles of {g}(s):   {pad}{_roots_text(ch.G.poles())}",
        f"    zeros of {g}(s):   {pad}{_roots_text(ch.G.zeros())}",
        f"  step output Y(s) = {g}(s) / s",
        f"    poles of {g}(s)/s: {_roots_text(ch.G_step.poles())}",
        f"    zeros of {g}(s)/s: {_roots_text(ch.G_step.zeros())}",
    ]


def _closed_form_lines(cf: modal.ClosedForm, names: Sequence[str], x_eq: np.ndarray) -> list[str]:
    lines = []
    lam = cf.eigenvalues
    for j, name in enumerate(names):
        offset = f" - {_g(x_eq[j])}" if x_eq[j] != 0 else ""
        scale = max(np.max(np.abs(cf.coefficients[j])), abs(cf.constant[j]), abs(cf.ramp[j]), 1e-300)
        terms = [_g(float(np.real(cf.constant[j])))] if abs(cf.constant[j]) > 1e-12 * scale else []
        if abs(cf.ramp[j]) > 1e-12 * scale:
            terms.append(f"{_g(float(np.real(cf.ramp[j])))} t")
        for k, a in enumerate(cf.coefficients[j]):
            if abs(a) <= 1e-12 * scale:
                continue
            if abs(lam[k].imag) == 0:
                c = float(np.real(a))
                factor = "" if c == 1 else "-" if c == -1 else f"{_g(c)} "
                terms.append(f"{factor}e^{{{_g(float(lam[k].real))} t}}")
            elif lam[k].imag > 0:  # a e^{lt} + conj(a) e^{conj(l) t}
                sigma, omega = float(lam[k].real), float(lam[k].imag)
                terms.append(
                    f"e^{{{_g(sigma)} t}} ({_g(2 * a.real)} cos({_g(omega)} t) "
                    f"{'-' if a.imag > 0 else '+'} {_g(abs(2 * a.imag))} sin({_g(omega)} t))"
                )
        body = " + ".join(terms).replace("+ -", "- ") or "0"
        lines.append(f"    {name}(t){offset} = {body}")
    return lines


def _step_parts(a: Analysis) -> list[str]:
    """Each input's step as text (``u1 +0.02 V``; ``u2 held`` for a zero entry of several)."""
    unit = _INPUT_UNITS[a.input]
    labels = list(a.system.input_labels)
    return [f"{lab} held" if (s == 0 and len(labels) > 1) else f"{lab} {'+' if s >= 0 else ''}{_g(s)}{(' ' + unit) if unit else ''}"
            for lab, s in zip(labels, a.comparison.step, strict=True)]


def format_report(a: Analysis) -> str:
    """The seed-style report of :func:`analyse`'s result, as text."""
    p, eq, cmp = a.params, a.equilibrium, a.comparison
    names = list(a.system.state_labels)
    labels = list(a.system.input_labels)
    m = len(labels)
    unit_in = _INPUT_UNITS[a.input]
    u_name = INPUT_NAMES[a.input]
    x_eq = np.asarray(eq.x, dtype=float)
    L: list[str] = []
    L.append(f"maglev-gym analysis: preset {p.name!r}  ({p.source})" if p.source else f"maglev-gym analysis: preset {p.name!r}")
    if m > 1:
        sw = p.second_winding
        L.append(f"    plant: {m} coupled windings on one core (MagLevTwoCoil-v0), state ({', '.join(names)}), "
                 f"inputs {', '.join(labels)}; winding 1: R = {_g(float(p.R))} ohm, current i; winding 2: "
                 f"R = {_g(float(sw.R))} ohm, current i2, turns ratio n = {_g(float(sw.turns_ratio))}")
    L.append("")
    L.append("Equilibrium")
    states = ", ".join(f"{nm} = {_g(v)} {_STATE_UNITS.get(nm, '')}".rstrip() for nm, v in zip(names, x_eq, strict=True))
    L.append(f"    x0 = ({states})")
    if m == 1:
        L.append(f"    coil voltage u0 = {_g(float(np.max(eq.voltage)))} V, duty w0 = {_g(float(np.max(eq.duty)))}")
    else:
        volts, duties = np.atleast_1d(eq.voltage), np.atleast_1d(eq.duty)
        # the volts under the voltage inputs' names whatever --input is (``labels`` are w1, w2 under duty)
        L.append(f"    winding voltages ({', '.join(_input_labels('voltage', m))})0 = ({', '.join(_g(float(v)) for v in volts)}) V, "
                 f"duties ({', '.join(_input_labels('duty', m))})0 = ({', '.join(_g(float(w)) for w in duties)})")
    L.append("")
    L.append(f"Linearisation  dx/dt = A x + B {u_name},  y = C x + D {u_name}  (deviations from x0; "
             f"input {a.input}{' [' + unit_in + ']' if unit_in else ''})")
    L.append(f"    state x = ({', '.join(names)}), output y = ({', '.join(a.system.output_labels)})")
    for label, M in zip("ABCD", a.model, strict=True):
        L.append(f"  {label} =")
        L.append(_matrix(M))
    md = a.modal
    L.append("")
    L.append("Eigenvalues (ascending real part)")
    L.append("    " + ", ".join(f"lambda_{k + 1} = {_c(v)}" for k, v in enumerate(md.eigenvalues)))
    L.append("")
    L.append("Eigenvectors q_k, the columns of Q (unit length, first non-zero entry positive)")
    L.append("  Q =")
    L.append(_matrix(md.Q))
    L.append("  Q^-1 =")
    L.append(_matrix(md.Q_inv))
    L.append("  J = Q^-1 A Q =")
    L.append(_matrix(md.J))
    L.append("    e^{At} = Q e^{Jt} Q^-1")
    L.append("")
    offset_txt = "" if not np.any(a.dx0) else f", from x(0) - x0 = ({', '.join(_g(v) for v in a.dx0)})"
    if m == 1:
        step_txt = ", ".join(_g(s) for s in cmp.step)
        L.append(f"Closed-form linear response to the step {u_name} - {u_name}0 = {step_txt}{(' ' + unit_in) if unit_in else ''}{offset_txt}")
    else:
        stepped = [labels[j] for j in np.flatnonzero(cmp.step)]
        L.append(f"Input step at t = 0: {', '.join(_step_parts(a))} (stepped: {', '.join(stepped) or 'none'})")
        L.append(f"Closed-form linear response to that step{offset_txt}")
    L.extend(_closed_form_lines(a.closed_form, names, x_eq))
    for j, ch in enumerate(a.channels):
        L.append("")
        if m == 1:
            L.append(f"Transfer function G(s) = {ch.output.upper()}(s) / {ch.input.upper()}(s)")
        else:
            role = f"stepped, {_step_parts(a)[j]}" if cmp.step[j] != 0 else "not stepped"
            L.append(f"Transfer function G_{j + 1}(s) = {ch.output.upper()}(s) / {ch.input.upper()}(s)  "
                     f"(winding {j + 1}'s {a.input}; {role})")
        L.extend(_tf_lines(ch, f"G_{j + 1}" if m > 1 else "G"))
    if a.step_output is not None and a.step_output not in a.channels:
        ch = a.step_output
        terms = " + ".join(f"{_g(s)} G_{j + 1}(s)" for j, s in enumerate(cmp.step) if s != 0).replace("+ -", "- ")
        L.append("")
        L.append(f"The step's output: {ch.output.upper()}(s) = H(s) / s, H(s) = {terms}")
        L.extend(_tf_lines(ch, "H"))
    L.append("")
    nl = cmp.nonlinear
    dt = float(nl.t[1] - nl.t[0])
    L.append(f"Linear vs nonlinear (RK4 with contact, {cmp.substeps} steps per {_g(dt * 1e3)} ms sample, "
             f"{_g(float(nl.t[-1]))} s simulated)")
    for thr, t_part in zip(cmp.thresholds, cmp.parting_times, strict=True):
        when = f"from t = {t_part:.4f} s" if t_part is not None else "never in the simulated span"
        L.append(f"    gaps differ by more than {_g(100 * thr)} % of the excursion: {when}")
    if cmp.stop is not None:
        L.append(f"    the nonlinear ball reaches the {cmp.stop} at t = {cmp.stop_time:.4f} s")
    else:
        L.append("    the nonlinear ball reaches no stop in the simulated span")
    if cmp.linear_stop_time is not None:
        L.append(f"    the linear gap leaves the travel [0, {_g(float(p.z_max))}] m at t = {cmp.linear_stop_time:.4f} s "
                 "(the linear model has no contact)")
    L.append("")
    L.append("Energy books of the nonlinear run [J] (to the first contact)")
    if a.energy is None:
        L.append(f"    not available: {a.energy_note}")
    else:
        e = a.energy
        L.append(f"    span 0 - {e.t_end:.4f} s: electrical input {_g(e.electrical_input)}, ohmic loss {_g(e.ohmic_loss)}, "
                 f"friction loss {_g(e.friction_loss)}")
        L.append(f"    field energy change {_g(e.field_energy_change)}, mechanical energy change {_g(e.mechanical_energy_change)}, "
                 f"work of the magnet's force {_g(e.magnetic_work)}")
        rel = e.relative_residual
        share = f"{_g(100 * rel, 3)} % of" if rel < 1 else f"{_g(rel, 3)} times"
        L.append(f"    residual (input - losses - stored changes) {_g(e.residual)}: "
                 f"{share} the net electrical input (input - ohmic loss)")
        if isinstance(p.magnetics, physics.TextbookMagnetics):
            L.append("    expected of the textbook law (seed 001): its force -K i^2 / z comes from no co-energy, no "
                     "back-EMF pays for its work (docs/analysis.md, energy books)")
    return "\n".join(L) + "\n"


# ---------------------------------------------------------------------------------------------
# files


def _plot_responses(a: Analysis, path: Path) -> None:
    cmp = a.comparison
    names = list(a.system.state_labels)
    n = len(names)
    fig, axes = file_figure(n, 1, figsize=(7.0, 1.9 * n + 0.8), sharex=True, squeeze=False)
    t = cmp.nonlinear.t
    for j, (ax, name) in enumerate(zip(axes[:, 0], names, strict=True)):
        quantity, unit, factor = _STATE_LABELS.get(name, (name, "", 1.0))
        if name == "i" and "i2" in names:  # winding 1's current beside winding 2's
            quantity = "current i"
        y_nl, y_lin = cmp.nonlinear.x[j] * factor, cmp.linear.x[j] * factor
        ax.plot(t, y_nl, color="C0", lw=1.8, label="nonlinear (RK4, contact)")
        ax.plot(t, y_lin, color="C1", lw=1.4, ls="--", label="linear (closed form)")
        lo, hi = float(np.min(y_nl)), float(np.max(y_nl))
        pad = 0.15 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 1e-3
        ax.set_ylim(lo - pad, hi + pad)
        parted_label = "the gaps differ by (% of the excursion)" if j == 0 else None  # what the dotted lines' numbers are
        for thr, t_part in zip(cmp.thresholds, cmp.parting_times, strict=True):
            if t_part is not None:
                ax.axvline(t_part, color="0.5", ls=":", lw=1.0, label=parted_label)
                parted_label = None
                if j == 0:
                    ax.annotate(f"{_g(100 * thr)} %", (t_part, 1.0), xycoords=("data", "axes fraction"),
                                xytext=(2, -10), textcoords="offset points", fontsize=8, color="0.35")
        if cmp.stop_time is not None:
            ax.axvline(cmp.stop_time, color="C3", ls="-.", lw=1.0, label=f"reaches the {cmp.stop}" if j == 0 else None)
        ax.set_ylabel(f"{quantity} [{unit}]" if unit else quantity)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    title = f"{a.params.name}: open-loop step {', '.join(_step_parts(a))} from equilibrium;"
    fig.suptitle(f"{title}{chr(10) if len(title) > 70 else ' '}linear vs nonlinear", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def _plot_pole_zero(a: Analysis, path: Path) -> None:
    fig, ax = file_figure(figsize=(6.0, 4.6))
    # the step's output G(s)/s drawn larger, so that each G(s)'s poles show on top of it
    shown = [] if a.step_output is None else [a.step_output.G_step]
    if a.step_output is not None:
        ch = a.step_output
        what = "G(s)/s" if len(a.channels) == 1 else (f"G_{a.channels.index(ch) + 1}(s)/s" if ch in a.channels else "H(s)/s")
        control.pole_zero_plot(ch.G_step, ax=ax, color="C1", marker_size=13, legend_loc=False,
                               label=f"{what} (step output), {ch.output}/{ch.input}", title="")
    colours = ["C0", "C2", "C4"]
    for j, ch in enumerate(a.channels):
        what = "G(s)" if len(a.channels) == 1 else f"G_{j + 1}(s)"
        control.pole_zero_plot(ch.G, ax=ax, color=colours[j % len(colours)], marker_size=7 - 2 * j, legend_loc=False,
                               label=f"{what}, {ch.output}/{ch.input}", title="")
        shown.append(ch.G)
    ax.set_title(f"{a.params.name}: poles (x) and zeros (o), python-control", fontsize=10)
    points = np.concatenate([np.concatenate([G.poles(), G.zeros()]) for G in shown])
    re_span = max(float(np.max(np.abs(points.real))), 1.0) * 1.15
    im_span = max(float(np.max(np.abs(points.imag))) * 1.3, 0.3 * re_span)
    ax.set_xlim(-re_span, re_span)
    ax.set_ylim(-im_span, im_span)
    xlabel = "real part [rad/s]"
    mags = np.abs(points.real)[np.abs(points.real) > 1e-9]
    if mags.size and mags.max() > 20.0 * mags.min():
        # poles decades apart (the two-coil plant's -1200 beside its +39): a linear axis merges
        # the slow ones into one mark, a symmetric log one shows each
        ax.set_xscale("symlog", linthresh=0.5 * float(mags.min()))
        xlabel += " (symmetric log scale)"
        im = max(1.5 * float(np.max(np.abs(points.imag))), 1.0)  # the imaginary parts at their own scale
        ax.set_ylim(-im, im)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("imaginary part [rad/s]")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    ax.axvline(0.0, color="0.6", lw=0.8)
    ax.axhline(0.0, color="0.6", lw=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def _write_csv(a: Analysis, path: Path) -> None:
    cmp = a.comparison
    names = list(a.system.state_labels)
    cols = [cmp.nonlinear.t]
    header = ["t_s"]
    for j, name in enumerate(names):
        unit = _STATE_UNITS.get(name, "")
        cols += [cmp.linear.x[j], cmp.nonlinear.x[j]]
        header += [f"{name}_linear_{unit}".rstrip("_").replace("/", "per"), f"{name}_nonlinear_{unit}".rstrip("_").replace("/", "per")]
    for j, label in enumerate(a.system.input_labels):
        cols.append(cmp.nonlinear.u[j])
        header.append(f"{label}_{_INPUT_UNITS[a.input] or 'duty'}")
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(header), comments="", fmt="%.12g")


def _check_out_dir(out: str) -> None:
    """``--out`` a folder that is one or can be made (:func:`maglev_gym.checks.unwritable_reason`)."""
    reason = unwritable_reason(out, "folder")
    if reason is not None:
        raise ValueError(f"--out: {reason}")


def write_outputs(a: Analysis, out: str | os.PathLike[str], report: str | None = None) -> list[Path]:
    """Write :data:`OUTPUT_FILES` into ``out`` (created if missing), all or none.

    Everything is rendered into a temporary folder beside ``out`` (inside it, hidden, when it
    exists) first, then moved in, so an error leaves ``out`` as it was.
    """
    out = Path(out)

    def render(tmp: Path) -> None:
        (tmp / "report.txt").write_text(report if report is not None else format_report(a), encoding="utf-8")
        _plot_responses(a, tmp / "step_response.png")
        _plot_pole_zero(a, tmp / "pole_zero.png")
        _write_csv(a, tmp / "responses.csv")

    write_folder(out, render, option="--out")
    return [out / name for name in OUTPUT_FILES]


# ---------------------------------------------------------------------------------------------
# command line


def _negative_values_joined(argv: Sequence[str]) -> list[str]:
    """``--step -1e-3`` as ``--step=-1e-3``: argparse reads a token that starts with ``-``
    and is not a plain negative number (``-1e-3``, ``-0.001,0,0``) as an option, and this
    parser has no option that starts with a digit."""
    out: list[str] = []
    for token in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and len(token) > 1 and token[0] == "-" \
                and (token[1].isdigit() or token[1] == "."):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def _floats(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return values



def _parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(
        prog="python -m maglev_gym.analysis",
        description="Seed 001's analysis of a preset about an equilibrium: linearisation, modal form, "
        "closed-form step response, transfer functions, linear vs nonlinear open-loop step.",
    )
    ap.add_argument("--plant", default="one-coil", choices=PLANTS,
                    help="one-coil (MagLev-v0, default) or two-coil (MagLevTwoCoil-v0: two coupled windings)")
    names = list(dict.fromkeys(physics.preset_names() + physics.two_coil_preset_names()))
    two_coil = physics.two_coil_preset_names()
    two_coil_help = f"{two_coil[0]} alone" if len(two_coil) == 1 else f"{', '.join(two_coil)}, default {two_coil[0]}"
    ap.add_argument("--preset", type=_preset_name(names), metavar="{" + ",".join(names) + "} or FILE.yaml",
                    help=f"parameter set, or a preset file such as a calibrated rig.yaml (default textbook; "
                    f"--plant two-coil: {two_coil_help})")
    op = ap.add_mutually_exclusive_group()
    op.add_argument("--gap", type=positive_number, help="equilibrium gap [m] (default: the preset's nominal gap)")
    op.add_argument("--voltage", type=finite_number, help="equilibrium coil voltage [V] (one the drive gives)")
    op.add_argument("--duty", type=finite_number, help="equilibrium duty in [0, 1] ([-1, 1] with --bipolar)")
    ap.add_argument("--duty2", type=finite_number, help="two-coil plant: winding 2's duty held at this value "
                    "(winding 1's found for the gap); default both windings at one duty")
    ap.add_argument("--bipolar", action="store_true",
                    help="a bipolar drive (duty in [-1, 1], an H-bridge: Hafner's rig), as the env's drive={'bipolar': True}; "
                    "a preset with an affine drive")
    ap.add_argument("--input", default="voltage", choices=("voltage", "duty"),
                    help="input of the linear model and of the step (default voltage)")
    ap.add_argument("--step", type=_floats,
                    help="input step from the equilibrium, in the input's units (one value per input: "
                    "u1,u2 for the two-coil plant, 0 leaves that winding held; default 1 %% of the equilibrium input)")
    ap.add_argument("--dx0", type=_floats, help="initial deviation from the equilibrium, one value per state "
                    "(e.g. 0.01,0,0: 10 mm further down; two-coil z,v,i,i2); default none")
    ap.add_argument("--duration", type=positive_number, help="simulated time [s] (default: until 20 %% past the first "
                    "contact with a stop, at most 2 s)")
    ap.add_argument("--dt", type=positive_number, help="sample step [s] (default from the fastest eigenvalue)")
    ap.add_argument("--out", type=user_path, help="folder for report.txt, step_response.png, pole_zero.png, responses.csv")
    return ap


def _preset_name(names: list[str]) -> Any:
    """``--preset``'s type: a built-in name, or a preset file (``.yaml``/``.yml``) read and
    checked as :func:`maglev_gym.physics.preset` reads it."""

    def parse(text: str) -> str:
        if text in names:
            return text
        if preset_file.is_preset_path(text):
            try:
                physics.preset(text)
            except (OSError, TypeError, ValueError) as exc:
                raise argparse.ArgumentTypeError(str(exc)) from None
            return text
        raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(names)}, or a .yaml preset file)")

    return parse


def main(argv: Sequence[str] | None = None) -> int:
    """Run the report from the command line; returns the exit status."""
    ap = _parser()
    args = ap.parse_args(_negative_values_joined(sys.argv[1:] if argv is None else argv))
    two = args.plant == "two-coil"
    if two:
        if args.preset is not None and args.preset not in physics.two_coil_preset_names():
            ap.error(f"argument --preset: {args.preset!r} has no two-coil parameter set; "
                     f"with --plant two-coil choose from {physics.two_coil_preset_names()}")
        if args.voltage is not None or args.duty is not None:
            ap.error(f"argument --{'voltage' if args.voltage is not None else 'duty'}: the two-coil plant's operating point "
                     "is set by --gap (both windings at one duty, or winding 2 at --duty2)")
    elif args.duty2 is not None:
        ap.error("argument --duty2: only with --plant two-coil (winding 2's duty)")
    if two:
        p = physics.two_coil_preset(args.preset or physics.two_coil_preset_names()[0])
    else:
        p = physics.preset(args.preset or "textbook")
    try:
        if args.bipolar:
            p = p.with_bipolar_drive("--bipolar", args.preset)
        if args.out is not None:
            _check_out_dir(args.out)
        gap = p.z_nominal if args.gap is None else args.gap
        if two:
            eq = physics.equilibrium(p, gap=gap, duty2=args.duty2)
        elif args.voltage is not None:
            eq = physics.equilibrium(p, voltage=args.voltage)
        elif args.duty is not None:
            eq = physics.equilibrium(p, duty=args.duty)
        else:
            eq = physics.equilibrium(p, gap=gap)
        u0 = np.atleast_1d(eq.voltage if args.input == "voltage" else eq.duty)
        step = 0.01 * u0 if args.step is None else np.asarray(args.step)
        if not np.any(step) and args.dx0 is None:
            raise ValueError("--step: every input's step is 0 and no --dx0 is given: nothing would move "
                             "(the default steps each input by 1 % of its equilibrium value, an input at 0 not)")
        progress = _progress_bar()
        a = analyse(p, eq, step=step, input=args.input, dx0=args.dx0, duration=args.duration, dt=args.dt,
                    progress=progress)
        if progress is not None:
            progress.close()
    except ValueError as err:
        negative = any(v is not None and v < 0 for v in (args.duty, args.duty2))
        ap.error(str(err) + ("; --bipolar analyses a bipolar drive (duty in [-1, 1])" if negative and not args.bipolar else ""))
    except KeyboardInterrupt:
        sys.stderr.write("\ninterrupted: nothing written\n")
        return 130
    text = format_report(a)
    sys.stdout.write(text)
    if args.out is not None:
        paths = write_outputs(a, args.out, text)
        sys.stdout.write("\nwrote " + ", ".join(str(q) for q in paths) + "\n")
    return 0


class _Progress:
    """A tqdm bar on stderr for long nonlinear runs (shown only past 20 000 samples)."""

    def __init__(self) -> None:
        self.bar: Any = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            if total < 20_000:
                return
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc="nonlinear run", unit="sample", file=sys.stderr, leave=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _progress_bar() -> _Progress | None:
    """The bar, or None where stderr is no terminal: piped or in a log file, tqdm's
    ``\r``-redrawn lines are noise in the report's output."""
    return _Progress() if is_terminal(sys.stderr) else None


if __name__ == "__main__":
    from .outputs import run_command

    run_command(main, "analysis:")
