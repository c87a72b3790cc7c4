"""Calibrate a preset from a rig's logs: ``python -m maglev_gym.calibrate LOG... --out rig.yaml``.

    python -m maglev_gym.calibrate data/uaq-levitador/*.txt.gz \\
        --columns t=t,gap=y,current=i,command=u,reference=yd --encoding latin-1 \\
        --law hyperbolic --mass 0.018 --fix a=0.0052 \\
        --out rig.yaml --report calibration-report

It reads the logs (:mod:`maglev_gym.calibration.logs`), fits the law's force parameters to
the quasi-steady samples and the electrical side and drive map to the whole recordings
(:mod:`maglev_gym.calibration.fit`), cross-validates leaving one recording out (with two logs
or more; ``--no-cv`` skips it), writes the preset file ``--out``
(:mod:`maglev_gym.physics.preset_file`: ``gym.make("MagLev-v0", preset="rig.yaml")`` runs it)
and the report folder ``--report`` (:mod:`maglev_gym.calibration.report`).

The same tool fits a law to tables of the force per ampere squared and of the measured
inductance against the gap (``--force-table``, ``--inductance-table``), keeping the rest of a
``--base`` preset: :mod:`maglev_gym.calibration.laws`.

Every option is checked, and every log read, before any fitting: a bad value is an error
naming it (exit status 2). When the logs do not identify a parameter and nothing fixes it,
the command explains which and stops without writing anything (exit status 3).
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import physics
from .calibration import FitOptions, NotIdentifiable, calibrate, cross_validate, laws, read_log
from .calibration.fit import DRIVE_MAPS, LAW_ROLES
from .calibration.logs import FIELDS, UNITS, LogError, parse_mapping
from .calibration.report import check_report_dir, cv_table, display, write_report
from .calibration.signals import QuasiSteady
from .checks import ArgumentParser, finite_number, positive_number, unwritable_reason, user_path
from .physics.preset_file import is_preset_path, write_preset_file

__all__ = ["main", "parser"]


def _pairs(text: str) -> dict[str, float]:
    out = {}
    try:
        pairs = parse_mapping(text, "NAME=VALUE")
    except LogError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    for key, value in pairs.items():
        try:
            out[key] = finite_number(value)
        except argparse.ArgumentTypeError as err:
            raise argparse.ArgumentTypeError(f"{key}={value!r}: {err}") from None
    return out


def _merged(option: str, mappings: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``NAME=VALUE`` pairs of every use of ``option``; a name given twice is an error
    (argparse would keep the last use's silently: ``--units t=ms --units current=mA`` would read
    the time in seconds)."""
    out: dict[str, Any] = {}
    for d in mappings:
        for key, value in d.items():
            if key in out:
                show = [f"{v:g}" if isinstance(v, float) else repr(v) for v in (out[key], value)]
                raise ValueError(f"{option}: {key!r} is given twice ({show[0]} and {show[1]})")
            out[key] = value
    return out


def _mapping(text: str) -> dict[str, str]:
    try:
        return parse_mapping(text)
    except LogError as err:
        raise argparse.ArgumentTypeError(str(err)) from None



def _range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise argparse.ArgumentTypeError(f"expected finite LO,HI with LO < HI, got {text!r}")
    return lo, hi


def _count(text: str) -> int:
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return int(text)


def _auto_int(text: str) -> int | None:
    if text == "auto":
        return None
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected 'auto' or an integer >= 0, got {text!r}")
    return int(text)


def _auto_bool(text: str) -> bool | None:
    choices = {"auto": None, "yes": True, "no": False}
    if text not in choices:
        raise argparse.ArgumentTypeError(f"expected one of {list(choices)}, got {text!r}")
    return choices[text]


def parser() -> argparse.ArgumentParser:
    """The command line's parser."""
    ap = ArgumentParser(
        prog="python -m maglev_gym.calibrate",
        description="Fit a plant preset to a rig's logs (or a law to force and inductance tables): "
        "writes the preset file and a report with intervals, errors, cross-validation and plots.",
    )
    ap.add_argument("logs", nargs="*", metavar="LOG", type=user_path, help="log files (text, .gz allowed), one recording each")
    lg = ap.add_argument_group("logs")
    lg.add_argument("--columns", type=_mapping, action="append", default=[], help=f"FIELD=COLUMN,... for the fields {list(FIELDS)} "
                    "(t, gap, current, command required; t optional with --sample-rate); a column is a header name or a 1-based position")
    lg.add_argument("--units", type=_mapping, action="append", default=[], help="FIELD=UNIT,... (t: "
                    f"{list(UNITS['time'])}; gap, reference, true_gap: {list(UNITS['length'])}; current: {list(UNITS['current'])}; "
                    "the command keeps its own); default SI")
    lg.add_argument("--sample-rate", type=positive_number, metavar="HZ",
                    help="samples per second of a logger that counts samples: the time is the t column (a sample "
                         "number) over HZ, or the row's number when --columns maps no t")
    lg.add_argument("--encoding", default="utf-8", help="text encoding of the logs (default utf-8)")
    lg.add_argument("--comments", default="#", help="prefix of comment lines (default #)")
    lg.add_argument("--skip-lines", type=_count, default=0, metavar="N",
                    help="lines to skip at the top of each log (a logger's metadata before the header; default 0)")
    ft = ap.add_argument_group("fit")
    ft.add_argument("--law", choices=list(LAW_ROLES), help="magnetic law (default: hyperbolic with logs; "
                    "the --base preset's own law with tables, the only law a law-table fit takes)")
    ft.add_argument("--mass", type=positive_number, help="ball mass [kg] (required with logs; fixed: it sets the force's scale)")
    ft.add_argument("--fix", type=_pairs, action="append", default=[], metavar="NAME=VALUE,...",
                    help="hold parameters at values from other measurements (law fields, R, gain, offset, knee)")
    ft.add_argument("--start", type=_pairs, action="append", default=[], metavar="NAME=VALUE,...",
                    help="start values of free parameters (default: from the data)")
    ft.add_argument("--drive", default="knee", choices=list(DRIVE_MAPS),
                    help="the drive map: knee (the affine map gain c + offset through a softplus knee of width "
                         "knee [V], default) or affine")
    ft.add_argument("--delay", type=_auto_int, default=None, metavar="auto|N",
                    help="drive delay in samples (default auto: the best of 0..--max-delay)")
    ft.add_argument("--max-delay", type=int, default=1,
                    help="longest delay tried by --delay auto (default 1: the env's drive delays at most one period)")
    ft.add_argument("--unipolar", type=_auto_bool, default=None, metavar="auto|yes|no",
                    help="the drive's unipolar clamp (default auto: chosen by the data; set with --drive knee)")
    ft.add_argument("--command-range", type=_range, metavar="LO,HI",
                    help="commands of duty 0 and 1 (default: the logged extremes)")
    ft.add_argument("--travel", type=positive_number, help="end of travel z_max [m] (default: the largest logged gap, corrected by the gap sensor's fit with a true_gap column)")
    ft.add_argument("--quasi-steady-window", type=positive_number, default=0.2, help="window of the quasi-steady test [s] (default 0.2)")
    ft.add_argument("--max-accel", type=positive_number, help="largest |acceleration| of a quasi-steady sample [m/s^2] (default 5 %% of g)")
    ft.add_argument("--stop-margin", type=positive_number, help="distance of quasi-steady samples from the stops [m] (default 10 %% of the travel)")
    ft.add_argument("--velocity-window", type=positive_number, default=FitOptions.velocity_window,
                    help=f"Savitzky-Golay window (quartic, at least 7 samples) of the ball's velocity the electrical fit "
                         f"imposes [s] (default {FitOptions.velocity_window:g}: smooths a quantised gap; a shorter one follows "
                         f"fast motion, at more noise)")
    ft.add_argument("--least-squares", action="store_true", help="plain least squares for the electrical fit (default: soft-L1 loss)")
    ft.add_argument("--no-cv", action="store_true", help="skip the leave-one-recording-out cross-validation")
    tb = ap.add_argument_group("law tables (no logs)")
    tb.add_argument("--base", help="preset whose other parameters the law-table fit keeps (a name or a .yaml)")
    tb.add_argument("--force-table", type=user_path, help="CSV of gap [m], force per ampere squared [N/A^2] (magnitude)")
    tb.add_argument("--inductance-table", type=user_path, help="CSV of gap [m], inductance [H]")
    tb.add_argument("--inductance-weight", type=positive_number, default=1.0,
                    help="weight of the inductance table against the force table (default 1)")
    out = ap.add_argument_group("output")
    out.add_argument("--name", help="the preset's name (default: the --out file's stem)")
    out.add_argument("--out", type=user_path, required=True, help="the preset file to write (*.yaml)")
    out.add_argument("--report", type=user_path, help="folder for report.md, results.json and the plots")
    return ap


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


#: options whose value may start with a minus sign (a bipolar drive's command range, -60,60)
SIGNED_VALUES = ("--command-range",)


def _signed_values(argv: Sequence[str]) -> list[str]:
    """``argv`` with ``--command-range -60,60`` written ``--command-range=-60,60``: argparse
    takes a value that starts with ``-`` (and is not one plain number) for an option, and
    stops with 'expected one argument'."""
    out: list[str] = []
    for a in argv:
        if out and out[-1] in SIGNED_VALUES and a[:1] == "-" and a[1:2] in set("0123456789."):
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    ap = parser()
    given = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(_signed_values(given))
    argv_text = "python -m maglev_gym.calibrate " + " ".join(shlex.quote(a) for a in given)
    try:
        fixed, start = _merged("--fix", args.fix), _merged("--start", args.start)
        columns, units = _merged("--columns", args.columns), _merged("--units", args.units)
        if not is_preset_path(args.out):
            raise ValueError(f"--out must name a preset file ending in .yaml or .yml, got {args.out!r}")
        out = Path(args.out)
        if (reason := unwritable_reason(out, "file")) is not None:
            raise ValueError(f"--out: {reason}")
        if args.report is not None:
            check_report_dir(args.report)
            if Path(args.report).resolve() == out.resolve():
                raise ValueError(f"--report and --out name the same path {args.out!r}: the report is a folder, the preset a file")
        name = args.name or out.stem
        if not args.logs:
            if args.force_table is None and args.inductance_table is None:
                raise ValueError("give LOG files, or --force-table/--inductance-table with --base")
            return _law_tables(args, fixed, name, argv_text)
        if args.force_table or args.inductance_table or args.base:
            raise ValueError("--base, --force-table and --inductance-table fit a law without logs; give either logs or tables")
        if not columns:
            raise ValueError("--columns is required with logs (e.g. --columns t=t,gap=y,current=i,command=u)")
        if args.mass is None:
            raise ValueError("--mass is required with logs: the ball's mass sets the force's scale")
        if args.max_delay < 0:
            raise ValueError(f"--max-delay must be >= 0, got {args.max_delay}")
        options = FitOptions(
            law=args.law or "hyperbolic", mass=args.mass, fixed=fixed, start=start, delay=args.delay, max_delay=args.max_delay,
            unipolar=args.unipolar, command_range=args.command_range, travel=args.travel,
            quasi_steady=QuasiSteady(args.quasi_steady_window, args.max_accel, args.stop_margin),
            velocity_window=args.velocity_window,
            robust=not args.least_squares, drive=args.drive, name=name,
        )
        logs = [read_log(p, columns, units=units, comments=args.comments, encoding=args.encoding, skip_lines=args.skip_lines,
                         sample_rate=args.sample_rate) for p in args.logs]
    except (ValueError, LogError) as err:
        ap.error(str(err))

    t0 = time.perf_counter()
    try:
        result = calibrate(logs, options, _say)
    except NotIdentifiable as err:
        print(f"calibrate: {err}\nnothing written.", file=sys.stderr)
        return 3
    except ValueError as err:
        ap.error(str(err))
    cv = None
    if len(logs) >= 2 and not args.no_cv:
        _say("cross-validation: leave one recording out")
        try:
            cv = cross_validate(logs, options, _say, command_range=result.drive.command_range, travel=float(result.params.z_max))
        except (NotIdentifiable, ValueError) as err:  # a fold's fit: the logs but one may not identify the law
            ap.error(f"cross-validation (fit on all logs but one): {err}; nothing written (--no-cv skips it)")
    fit_record = result.fit_record()
    if cv:
        fit_record["cross_validation"] = {f["log"]: {k: float(v) for k, v in f["metrics"].items()} for f in cv}
    fit_record["command"] = argv_text
    written = []
    if args.report is not None:
        written += write_report(result, cv, args.report, argv_text)
    write_preset_file(out, result.params, env=result.env, drive=result.drive.as_dict(), sensor=result.sensor, fit=fit_record)
    written.insert(0, out)
    _print_summary(result, cv, time.perf_counter() - t0)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _print_summary(result: Any, cv: Any, seconds: float) -> None:
    print(f"calibrated {result.params.name} ({result.options.law}) in {seconds:.1f} s")
    print("| parameter | value | 95 % interval | unit | status |")
    print("|---|---|---|---|---|")
    for e in result.estimates.values():
        interval = f"[{e.low:.4g}, {e.high:.4g}]" if math.isfinite(e.low) else "-"
        print(f"| {e.name} | {display(e)} | {interval} | {e.unit} | {e.status} |")
    for lf in result.logs:
        m = lf.metrics
        print(f"{lf.log.name}: current NRMSE {m['nrmse']:.3f} (persistence {m['persistence_nrmse']:.3f}), "
              f"held current, force law: median error {100 * m['held_median_error']:.1f} %, bias {100 * m['held_bias']:+.1f} %; "
              f"simulated: {100 * m['held_sim_median_error']:.1f} %, {100 * m['held_sim_bias']:+.1f} %")
    if cv:
        print("\n".join(cv_table(cv)))


def _law_tables(args: argparse.Namespace, fixed: dict[str, float], name: str, argv_text: str) -> int:
    base = physics.preset(args.base or "mls")
    base_law = laws.law_name(base)
    if args.law not in (None, base_law):  # fit_law starts from the base's law: one line in the command line's terms
        raise ValueError(f"--law {args.law}: a law-table fit keeps the --base preset's law, and {args.base or 'mls'!r} "
                         f"has {base_law!r}; give --law {base_law} or leave --law out")
    force = laws.read_table(args.force_table, "force") if args.force_table else None
    inductance = laws.read_table(args.inductance_table, "inductance") if args.inductance_table else None
    result = laws.fit_law(base, base_law, force=force, inductance=inductance, inductance_weight=args.inductance_weight,
                          fixed=fixed, name=name)
    if args.report is not None:
        laws.write_law_report(result, args.report, argv_text)
    write_preset_file(args.out, result.params, fit=result.fit_record(argv_text))
    print(laws.summary(result))
    print(f"wrote {args.out}" + (f", {args.report}" if args.report else ""))
    return 0


if __name__ == "__main__":
    from .outputs import run_command

    run_command(main, "calibrate:")  # files are written only at the end, the report folder all at once
