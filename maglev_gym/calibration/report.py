"""The calibration report: tables (markdown, JSON) and plots, written as one folder.

:func:`write_report` renders ``report.md`` (fitted values with their 95 % intervals and
status, what the logs do not identify, the drive's discrete choices, the errors per
recording, the leave-one-out cross-validation against the targets), ``results.json`` (the
same numbers) and the plots:

- ``current_<log>.png``: measured and simulated coil current over time (the fit on every
  recording and, with cross-validation, the fit that did not see this one), the residuals,
  and the logged gap and reference;
- ``held_current.png``: the quasi-steady current (the logged one with the ball's acceleration
  taken out, as the fit takes it) against the gap, per recording, and the
  fitted law's holding current;
- ``drive_map.png``: the steady current each command would drive, estimated from the logs
  (the sampled first-order lag of the fitted ``L(z) / R`` inverted), against the fitted
  map (the knee map and its affine part, or the affine map with its clamp);
- ``profile.png``: the cost along the least-constrained parameter, for the fit and for each
  fixed parameter's check (its stage refitted with it free).

Everything goes into a temporary folder beside the target (inside it, hidden, when it exists)
first and is moved in at the end:
a run that fails leaves no half-written folder.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import outputs
from ..checks import unwritable_reason
from .fit import CalibrationResult, LogFit
from .simulate import law_values

__all__ = ["TARGETS", "write_report", "write_folder", "report_markdown", "results_json", "check_report_dir", "cv_table"]

#: The calibration's targets on recordings the fit has not seen (docs/calibration.md); the
#: held-current ones judge both measures, the force law's ``held_*`` and the simulation's ``held_sim_*``.
TARGETS = {"nrmse": 0.12, "held_median_error": 0.07, "held_bias": 0.05}
#: How the tables name the two held-current measures (:func:`~.fit.log_metrics`).
HELD_MEASURES = {"held": "held current, force law", "held_sim": "held current, simulated"}


def check_report_dir(out: str | os.PathLike[str]) -> Path:
    """``out`` as a path, or a ``ValueError`` if it cannot be written as a folder
    (:func:`maglev_gym.checks.unwritable_reason`)."""
    p = Path(out)
    if (reason := unwritable_reason(out, "folder")) is not None:
        raise ValueError(f"--report: {reason}")
    return p


def _fmt(x: float, digits: int = 4) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.{digits}g}"


def display(e: Any) -> str:
    """An estimate's value as the report shows it (the clamp as a bool, the delay as an int)."""
    if e.name == "unipolar":
        return str(bool(e.value))
    if e.name == "delay_samples":
        return str(int(e.value))
    return _fmt(e.value, 5)


def _held_cells(m: dict[str, Any], key: str) -> str:
    """``median / bias`` of one held-current measure, as percentages (the bias signed)."""
    med, bias = m[key + "_median_error"], m[key + "_bias"]
    if not (math.isfinite(med) and math.isfinite(bias)):
        return "-"
    return f"{100 * med:.1f} % / {100 * bias:+.1f} %"


def cv_table(cv: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown rows of the leave-one-out table with the targets (both held-current measures,
    :data:`HELD_MEASURES`)."""
    held = f"median (<= {100 * TARGETS['held_median_error']:.0f} %) / bias (abs <= {100 * TARGETS['held_bias']:.0f} %)"
    rows = [
        f"| held-out recording | current NRMSE (target <= {TARGETS['nrmse']}) | persistence NRMSE | "
        + " | ".join(f"{name}: {held}" for name in HELD_MEASURES.values()) + " | targets met |",
        "|---|---|---|---|---|---|",
    ]
    for fold in cv:
        m = fold["metrics"]
        met = ["NRMSE"] if m["nrmse"] <= TARGETS["nrmse"] else []
        for key, label in (("held", "force law"), ("held_sim", "simulated")):
            if m[key + "_median_error"] <= TARGETS["held_median_error"] and abs(m[key + "_bias"]) <= TARGETS["held_bias"]:
                met.append(f"held ({label})")
        rows.append(f"| {outputs.markdown_cell(fold['log'])} | {m['nrmse']:.3f} | {m['persistence_nrmse']:.3f} | "
                    f"{_held_cells(m, 'held')} | {_held_cells(m, 'held_sim')} | {', '.join(met) or 'none'} |")
    return rows


def report_markdown(result: CalibrationResult, cv: Sequence[dict[str, Any]] | None, command: str = "",
                    images: Sequence[str] = ()) -> str:
    """The text of ``report.md``."""
    o, p = result.options, result.params
    lines = [f"# Calibration report: {outputs.markdown_cell(p.name)}", ""]
    if command:
        lines += ["```", command, "```", ""]
    lines += [f"Law: `{o.law}`. Logs:", "", "| log | samples | duration [s] | sample time [s] | quasi-steady samples |",
              "|---|---|---|---|---|"]
    for lf in result.logs:
        lg = lf.log
        lines.append(f"| {outputs.markdown_cell(lg.name)} | {lg.samples} | {lg.t[-1] - lg.t[0]:.2f} | {lg.sample_time:.4g} | {int(lf.quasi.sum())} |")
    lines += ["", "## Fitted values", "",
              "95 % intervals: the Newey-West interval of the fit, widened to the cost's profile along the "
              "least-constrained parameter and, for the force law of several recordings, to the jackknife "
              "over the recordings left out one at a time (`maglev_gym.calibration.identify`)."
              + (" Folds: the range of each fitted value over the cross-validation's fits, each without one "
                 "recording (how far the recordings agree)." if cv else ""), "",
              "| parameter | value | 95 % interval | unit | status |" + (" folds |" if cv else ""),
              "|---|---|---|---|---|" + ("---|" if cv else "")]
    for e in result.estimates.values():
        interval = f"[{_fmt(e.low)}, {_fmt(e.high)}]" if math.isfinite(e.low) else "-"
        row = f"| {e.name} | {display(e)} | {interval} | {e.unit} | {e.status} |"
        if cv:
            folds = [float(f["values"][e.name]) for f in cv if e.name in f.get("values", {})]
            fitted = e.status in ("fitted", "not identifiable") and folds
            row += f" {_fmt(min(folds))} to {_fmt(max(folds))} |" if fitted else " - |"
        lines.append(row)
    d = result.drive
    knee = f"softplus with the knee width {d.knee:.4g} V of " if d.knee else ""
    lines += ["", f"Drive map: coil volts = {knee}{d.gain:.4g} x command {d.offset:+.4g} V, command range "
              f"[{d.command_range[0]:g}, {d.command_range[1]:g}] = duty [0, 1], delay {d.delay_samples} sample(s) of "
              f"{d.sample_time:g} s; the preset's E = {float(p.E):.4g} V, u_offset = {float(p.u_offset):+.4g} V, "
              f"u_knee = {float(p.u_knee):.4g} V, "
              f"unipolar = {p.unipolar}.", "", "## What the logs do not identify, and why values are fixed", ""]
    lines += [f"- {n}" for n in result.notes]
    lines += ["", "## Drive choices", "", "| delay [samples] | unipolar | cost | NRMSE per recording |", "|---|---|---|---|"]
    for t in result.choices:
        lines.append(f"| {t['delay_samples']} | {t['unipolar']} | {0.5 * t['sse']:.4g} | "
                     + ", ".join(f"{x:.3f}" for x in t["nrmse"]) + " |")
    lines += ["", "## Errors per recording (the fit on every recording)", "",
              "Current NRMSE: RMS error of the free-run current / standard deviation of the logged current. "
              "Held current on the quasi-steady samples, two measures: *force law*, the law's holding current at the "
              "logged gap against the current that holds the ball at rest there (the logged one with the ball's "
              "acceleration taken out, `i_rest = i sqrt(g / (g - a))`: `i_hold(z) / i_rest - 1`), and *simulated*, "
              "the free-run simulated "
              "current against the logged one (`i_sim / i - 1`); each the median of its magnitude / its median (the "
              "bias). Persistence: the forecast `i[n] = i[n-1]`, for scale.", "",
              "| recording | current NRMSE | persistence NRMSE | " + " | ".join(f"{n}: median / bias" for n in HELD_MEASURES.values())
              + " |", "|---|---|---|---|---|"]
    for lf in result.logs:
        m = lf.metrics
        lines.append(f"| {outputs.markdown_cell(lf.log.name)} | {m['nrmse']:.3f} | {m['persistence_nrmse']:.3f} | "
                     f"{_held_cells(m, 'held')} | {_held_cells(m, 'held_sim')} |")
    if cv:
        lines += ["", "## Cross-validation: leave one recording out", "",
                  "Each recording predicted by the fit on the others (same options).", ""]
        lines += cv_table(cv)
    if images:
        lines += ["", "## Plots", ""] + [outputs.markdown_image(name) for name in images]
    return "\n".join(lines) + "\n"


def results_json(result: CalibrationResult, cv: Sequence[dict[str, Any]] | None) -> dict[str, Any]:
    """The numbers of the report as plain data."""
    out = result.fit_record()
    out["drive"] = result.drive.as_dict()
    out["choices"] = [{k: v for k, v in t.items()} for t in result.choices]
    out["freed"] = {name: {k: sol.estimates[k].as_dict() for k in sol.free} for name, sol in result.freed.items()}
    if cv:
        out["cross_validation"] = [{"log": f["log"], "train": f["train"], "metrics": f["metrics"],
                                    "values": f["values"]} for f in cv]
    return out


def _plot_current(lf: LogFit, fold: dict[str, Any] | None, path: Path) -> None:
    t, i = lf.log.t, lf.log.current
    fig, (ax, ax2, ax3) = outputs.file_figure(3, 1, figsize=(11, 7.5), sharex=True, gridspec_kw={"height_ratios": [2, 1, 1]})
    ax3.plot(t, 1e3 * lf.gap, lw=0.7, color="k", label="gap (imposed)")
    if lf.reference is not None:
        ax3.plot(t, 1e3 * lf.reference, lw=0.7, color="tab:green", label="reference")
    ax3.set_ylabel("gap [mm]")
    # the legends right of the axes: inside, a recording's saturated or far-travelling stretch
    # runs under them
    beside = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0, "fontsize": 8}
    ax3.legend(**beside)
    ax.plot(t, i, lw=0.7, color="k", label="measured")
    ax.plot(t, lf.simulated, lw=0.7, color="tab:blue", label=f"simulated, fit on all\n(NRMSE {lf.metrics['nrmse']:.3f})")
    ax2.plot(t, lf.simulated - i, lw=0.6, color="tab:blue")
    if fold is not None:
        sim = fold["fit"].simulated
        ax.plot(t, sim, lw=0.7, color="tab:orange", label=f"simulated, fit without it\n(NRMSE {fold['metrics']['nrmse']:.3f})")
        ax2.plot(t, sim - i, lw=0.6, color="tab:orange")
    ax.set_ylabel("coil current [A]")
    ax.legend(**beside)
    ax.set_title(f"{lf.log.name}: free-run current, driven by the logged command, gap imposed")
    ax2.set_ylabel("simulated - measured [A]")
    ax3.set_xlabel("t [s]")
    for a in (ax, ax2, ax3):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _plot_held(result: CalibrationResult, path: Path) -> None:
    from .simulate import held_current

    fig, ax = outputs.file_figure(figsize=(7, 5))
    gaps = []
    for lf in result.logs:
        if lf.quasi.any():
            z = lf.gap[lf.quasi]
            gaps.append(z)
            ax.plot(1e3 * z, lf.resting_current(float(result.params.g)), ".", ms=2, alpha=0.4,
                    label=f"{lf.log.name} (median error {100 * lf.metrics['held_median_error']:.1f} %)")
    if gaps:
        zz = np.concatenate(gaps)
        grid = np.linspace(max(zz.min() - 1e-3, 1e-5), zz.max() + 1e-3, 100)
        ax.plot(1e3 * grid, held_current(result.params, grid), "k-", lw=1.5, label="fitted law: holding current")
    law = result.params.magnetics

    def shown(name: str) -> str:  # lengths in mm, as the axis
        e = result.estimates.get(name)
        value = float(getattr(law, name))
        return f"{name} = {1e3 * value:.3g} mm" if e is not None and e.unit == "m" else \
            f"{name} = {value:.4g} {e.unit if e is not None else ''}".rstrip()

    ax.set_title(f"held current vs gap, quasi-steady samples ({result.options.law} law: "
                 + ", ".join(shown(k) for k in result.options.force_names) + ")", fontsize=9)
    ax.set_xlabel("gap [mm]")
    ax.set_ylabel("current holding the ball at rest [A]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, markerscale=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def steady_current_estimate(result: CalibrationResult, lf: LogFit) -> tuple[np.ndarray, np.ndarray]:
    """``(command, i_ss)``: the steady current each logged command would drive, from the
    sampled first-order lag of the fitted plant, ``i[n+1] = alpha i[n] + (1 - alpha) i_ss``
    with ``alpha = exp(-dt R / L(z))``, at samples with the ball slow (``|v| < 10 mm/s``, so
    the motional EMF is negligible) and the current off zero."""
    p = result.params
    L, _ = law_values(p, lf.gap)
    dt = np.diff(lf.log.t)
    alpha = np.exp(-dt * float(p.R) / L[:-1])
    i = lf.log.current
    d = result.drive.delay_samples
    c = lf.log.command[: i.size - 1 - d] if d else lf.log.command[:-1]
    i0, i1, a = i[d:-1], i[d + 1:], alpha[d:]
    ok = (np.abs(lf.velocity[d:-1]) < 0.01) & (i0 > 0.02 * i.max())
    return c[ok], ((i1 - a * i0) / (1.0 - a))[ok]


def _plot_drive(result: CalibrationResult, path: Path) -> None:
    fig, ax = outputs.file_figure(figsize=(7, 5))
    for lf in result.logs:
        c, iss = steady_current_estimate(result, lf)
        ax.plot(c, iss, ".", ms=2, alpha=0.3, label=lf.log.name)
    d, p = result.drive, result.params
    cc = np.linspace(*d.command_range, 200)
    model = d(cc) / float(p.R)
    if p.unipolar:
        model = np.maximum(model, 0.0)
    if d.knee:
        label = f"fitted: softplus({d.gain:.3g} c {d.offset:+.3g} V; knee {d.knee:.3g} V) / R"
        ax.plot(cc, np.maximum(d.gain * cc + d.offset, 0.0) / float(p.R), "k:", lw=1, label="its affine part, clamped at 0")
    else:
        label = f"fitted: ({d.gain:.3g} c {d.offset:+.3g} V) / R" + (", clamped at 0" if p.unipolar else "")
    ax.plot(cc, model, "k-", lw=1.5, label=label)
    ax.set_xlabel("command c")
    ax.set_ylabel("steady coil current [A]")
    ax.set_title("drive map: steady current per command (estimated from the logs) vs the fitted map", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, markerscale=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _profiles(result: CalibrationResult) -> list[tuple[str, str, list[dict[str, Any]], float]]:
    out = []
    for label, sol in [("electrical fit", result.electrical), ("force-law fit", result.force)] + [
            (f"check: the fit with {name} free", sol) for name, sol in result.freed.items()]:
        path = sol.weak.get("profile")
        if path and len(path) > 1:
            out.append((label, sol.weak["profile_parameter"], path, sol.threshold))
    return out


def _axis_unit(name: str, unit: str) -> tuple[float, str]:
    """The plot's scale and axis label for a parameter: lengths in mm, others in their unit."""
    if unit == "m":
        return 1e3, f"{name} [mm]"
    return 1.0, f"{name} [{unit}]" if unit else name


def _plot_profiles(result: CalibrationResult, path: Path) -> bool:
    profiles = _profiles(result)
    if not profiles:
        return False
    fig, axes = outputs.file_figure(1, len(profiles), figsize=(4.5 * len(profiles), 3.8), squeeze=False)
    for ax, (label, name, pts, thr) in zip(axes[0], profiles, strict=True):
        scale, xlabel = _axis_unit(name, result.estimates[name].unit if name in result.estimates else "")
        x = [scale * pt["value"] for pt in pts]
        y = [pt["dsse"] / thr for pt in pts]
        ax.plot(x, y, "o-")
        ax.axhline(1.0, color="r", lw=0.8, ls="--", label="95 % threshold")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("cost rise / 95 % threshold")
        ax.set_title(f"profile of {name}, {label}", fontsize=9)
        ax.ticklabel_format(axis="x", style="plain", useOffset=False)
        ax.tick_params(axis="x", labelrotation=30)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return True


#: The files a report folder holds, of either kind (a calibration from logs, a law fitted to a
#: table): a report removes the other run's and kind's that it did not write, so that the
#: folder shows one run
REPORT_FILES = ("report.md", "results.json", "current_*.png", "held_current.png", "drive_map.png", "profile.png",
                "law_fit.png")


def write_folder(out: str | os.PathLike[str], render: Callable[[Path], None]) -> list[Path]:
    """:func:`maglev_gym.outputs.write_folder` into the report folder ``out`` (checked as
    ``--report``; the files of :data:`REPORT_FILES` it did not write removed)."""
    return outputs.write_folder(out, render, option="--report", owned=REPORT_FILES)


def write_report(result: CalibrationResult, cv: Sequence[dict[str, Any]] | None, out: str | os.PathLike[str],
                 command: str = "") -> list[Path]:
    """Write the report folder ``out`` (module docstring), all or nothing."""

    def render(tmp: Path) -> None:
        by_log = {f["log"]: f for f in (cv or [])}
        images = []
        for lf in result.logs:
            name = f"current_{lf.log.name}.png"
            _plot_current(lf, by_log.get(lf.log.name), tmp / name)
            images.append(name)
        _plot_held(result, tmp / "held_current.png")
        _plot_drive(result, tmp / "drive_map.png")
        images += ["held_current.png", "drive_map.png"]
        if _plot_profiles(result, tmp / "profile.png"):
            images.append("profile.png")
        (tmp / "report.md").write_text(report_markdown(result, cv, command, images), encoding="utf-8")
        (tmp / "results.json").write_text(outputs.json_text(results_json(result, cv)), encoding="utf-8")

    return write_folder(out, render)
