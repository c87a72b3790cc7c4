"""Fit a plant to rig logs: the force law, the electrical side and the drive, with intervals.

:func:`calibrate` runs the stages in order:

1. **Gap sensor** (only when a log has a ``true_gap`` column, a reference sensor): its gain and
   offset, ``true_gap = gain gap + offset``, by least squares; the corrected gap (and
   reference) is used from then on. Without a reference sensor they are not identifiable: in the hyperbolic law
   an offset of the gap is the same as a change of ``a`` (``i_hold`` is proportional to
   ``a + z``), and a gain the same as a change of ``L0`` and ``a`` together.
2. **Force law** from the quasi-steady samples (:mod:`.signals`): the law's force parameters
   (``L0, a`` of the hyperbolic law) minimise the relative error of the holding current
   :func:`~maglev_gym.physics.model.holding_current` at the logged gap against the logged
   current, each recording weighted equally (a sum over recordings of the mean squared
   error). The user fixes the mass (the force's scale).
3. **Electrical side and drive** by a simulation-error fit over whole recordings: the free
   run of the coil current (:func:`.simulate.current_response`), driven by the logged command
   through the drive map (:attr:`FitOptions.drive`: the knee map, a softplus of the affine
   map ``gain c + offset`` with the knee width ``knee`` [V], or the affine map alone) with the
   logged gap and its velocity imposed, against the
   logged current; residuals divided by each recording's current standard deviation and the
   square root of its length, so the cost is the sum of the recordings' squared normalised
   RMS errors (``scipy.optimize.least_squares``), with a soft-L1 loss: errors beyond
   :data:`ROBUST_SCALE` standard deviations of the current count about linearly (the
   stretches a map cannot follow, such as the affine map's at low command, where the current
   falls smoothly to zero instead of at the line's zero crossing, do not pull it off where it
   holds). Free: the law's constant inductance term (``L1`` of the hyperbolic law), the
   resistance ``R`` and the map's ``gain``, ``offset`` and (knee map) ``knee``.
   The map's delay (whole samples, ``0 .. max_delay``) and the unipolar clamp are discrete
   choices (the knee map's volts are > 0, so its current never reverses and the clamp, set,
   is not a choice): each combination is fitted and the lowest cost wins; a choice that is not
   significantly better than the runner-up (its cost drop within the 95 % chi-square
   threshold of the correlated noise) is reported as not identified.
4. **Identifiability** (:mod:`.identify`): intervals from the Newey-West covariance, and the
   parameters the data does not pin down. With ``require_identifiable`` (the command
   line's default) a fit with such a parameter stops with :class:`NotIdentifiable`, naming
   the weak combination and asking for a value from another measurement (``fixed``), rather
   than returning an arbitrary point of the valley.

:func:`cross_validate` refits on all recordings but one and predicts the one left out.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import check_bool, check_number
from ..physics import GRAVITY, PlantParams
from ..physics.preset_file import LAW_CLASSES, write_preset_file
from . import identify
from .identify import Estimate, Problem, Solution
from .logs import RigLog
from .rig import DriveMap
from .signals import (
    QuasiSteady,
    gap_acceleration,
    gap_velocity,
    noise_std,
    quasi_steady,
    resolution,
)
from .simulate import (
    current_response,
    current_substeps,
    held_current,
    held_current_of,
    law_values,
    simulate_current,
)

__all__ = [
    "LAW_ROLES",
    "FitOptions",
    "LogFit",
    "CalibrationResult",
    "NotIdentifiable",
    "calibrate",
    "cross_validate",
    "log_metrics",
    "persistence_nrmse",
]


@dataclass(frozen=True)
class LawRoles:
    """Which field of a law does what: ``electrical`` only enters the flux (the constant
    inductance term, invisible to the force), ``amplitude`` scales the force, ``length`` sets
    its fall-off with the gap (``None`` for the textbook law)."""

    electrical: str
    amplitude: str
    length: str | None


LAW_ROLES: dict[str, LawRoles] = {
    "exponential": LawRoles("L_inf", "L0", "a"),
    "hyperbolic": LawRoles("L1", "L0", "a"),
    "offset_inverse": LawRoles("L_inf", "xi", "x_inf"),
    "textbook": LawRoles("L", "K", None),
}
LAW_UNITS = {"L_inf": "H", "L1": "H", "L": "H", "L0": "H", "a": "m", "xi": "H m", "x_inf": "m", "K": "N m/A^2"}
DRIVE_UNITS = {"R": "ohm", "gain": "V per command unit", "offset": "V", "knee": "V"}
#: The drive maps the fit knows, and the parameters each adds to ``R`` and the law's.
DRIVE_MAPS = {"affine": ("gain", "offset"), "knee": ("gain", "offset", "knee")}
#: The longest command-to-effect delay searched [samples]: a rig's driver acts within a few
#: samples, and each candidate is a whole electrical fit.
MAX_DELAY = 50

#: Scale of the electrical fit's robust loss, in standard deviations of the recording's current.
ROBUST_SCALE = 0.1
#: The knee map's start knee width, as a fraction of the start map's volts over the command range.
KNEE_START = 0.05


class NotIdentifiable(ValueError):
    """The logs do not identify some parameters; the message says which and what to fix."""


@dataclass(frozen=True)
class FitOptions:
    """What :func:`calibrate` fits and how.

    Attributes:
        law: the magnetic law (``hyperbolic``, ``exponential``, ``offset_inverse``, ``textbook``).
        mass: the ball's mass [kg], > 0 (fixed: the force's scale); it must be given (the
            default 0 is refused).
        fixed: parameters held at given values (law fields, ``R``, ``gain``, ``offset``, and
            ``knee`` with the knee map).
        start: start values of free parameters (default: from the data).
        delay: the drive's delay in samples, or ``None`` to choose it from ``0 .. max_delay``.
        max_delay: the longest delay tried.
        unipolar: the drive's unipolar clamp, or ``None`` to choose it (the knee map: set).
        drive: the drive map, ``"knee"`` (the affine map through a softplus knee, module
            docstring) or ``"affine"`` (:data:`DRIVE_MAPS`).
        command_range: the commands of duty 0 and 1 (default: the logged extremes).
        travel: the end of travel ``z_max`` [m] (default: the largest logged gap, corrected by
            the gap sensor's fit where a log has ``true_gap``).
        quasi_steady: the quasi-steady selection.
        velocity_window: Savitzky-Golay window of the imposed velocity [s].
        g: gravity [m/s^2].
        require_identifiable: stop with :class:`NotIdentifiable` rather than return a fit
            whose parameters the data does not pin down.
        profile: check the intervals against the cost's profile (:func:`.identify.solve`);
            cross-validation folds skip it.
        robust: the electrical fit's loss is soft-L1 (module docstring) rather than least
            squares.
        name: the preset's name.
    """

    law: str = "hyperbolic"
    mass: float = 0.0
    fixed: Mapping[str, float] = field(default_factory=dict)
    start: Mapping[str, float] = field(default_factory=dict)
    delay: int | None = None
    max_delay: int = 1
    unipolar: bool | None = None
    command_range: tuple[float, float] | None = None
    travel: float | None = None
    quasi_steady: QuasiSteady = field(default_factory=QuasiSteady)
    velocity_window: float = 0.02
    g: float = GRAVITY
    require_identifiable: bool = True
    profile: bool = True
    robust: bool = True
    drive: str = "knee"
    name: str = "rig"

    def __post_init__(self) -> None:
        for name in ("law", "drive", "name"):
            if not isinstance(getattr(self, name), str):
                raise TypeError(f"{name} must be a string, got {getattr(self, name)!r}")
        for name in ("fixed", "start"):
            if not isinstance(getattr(self, name), Mapping):
                raise TypeError(f"{name} must be a mapping {{parameter: value}}, got {getattr(self, name)!r}")
        if self.law not in LAW_ROLES:
            raise ValueError(f"unknown law {self.law!r}; valid: {list(LAW_ROLES)}")
        if self.drive not in DRIVE_MAPS:
            raise ValueError(f"unknown drive map {self.drive!r}; valid: {list(DRIVE_MAPS)}")
        if (isinstance(self.mass, bool) or not isinstance(self.mass, (int, float, np.integer, np.floating))
                or not (math.isfinite(self.mass) and self.mass > 0)):
            raise ValueError(f"mass must be a finite number > 0 kg (the ball's mass fixes the force's scale), got {self.mass!r}")
        valid = self.parameter_names
        for what, mapping in (("fixed", self.fixed), ("start", self.start)):
            unknown = sorted(set(mapping) - set(valid))
            if unknown:
                raise ValueError(f"{what}: unknown parameter(s) {unknown} of the {self.law} fit; valid: {list(valid)}")
            for k, v in mapping.items():
                if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                    raise ValueError(f"{what} {k} must be a finite number, got {v!r}")
                if k != "offset" and v <= 0:
                    raise ValueError(f"{what} {k} must be > 0, got {v!r}")
        if self.delay is not None and (isinstance(self.delay, bool) or not isinstance(self.delay, int)
                                       or not 0 <= self.delay <= MAX_DELAY):
            # max_delay's bound: a delay beyond it ran the whole fit, to say the logs identify nothing
            raise ValueError(f"delay must be an integer in [0, {MAX_DELAY}] samples or None (chosen), got {self.delay!r}")
        if isinstance(self.max_delay, bool) or not isinstance(self.max_delay, int) or not 0 <= self.max_delay <= MAX_DELAY:
            # each candidate delay is a whole electrical fit
            raise ValueError(f"max_delay must be an integer in [0, {MAX_DELAY}] samples, got {self.max_delay!r}")
        if self.unipolar is not None and not isinstance(self.unipolar, bool):
            raise ValueError(f"unipolar must be a bool or None (chosen), got {self.unipolar!r}")
        if self.command_range is not None:
            if not (isinstance(self.command_range, (tuple, list)) and len(self.command_range) == 2):
                raise ValueError(f"command_range must be a pair (lo, hi), got {self.command_range!r}")
            lo, hi = (check_number("command_range", c) for c in self.command_range)
            if not lo < hi:
                raise ValueError(f"command_range must be (lo, hi) with lo < hi, got {self.command_range!r}")
        if self.travel is not None:
            check_number("travel", self.travel, 0.0, lo_open=True)  # a gap [m]
        check_number("velocity_window", self.velocity_window, 0.0, lo_open=True)  # [s]
        check_number("g", self.g, 0.0, lo_open=True)
        for name in ("require_identifiable", "profile", "robust"):
            check_bool(name, getattr(self, name))
        if not isinstance(self.quasi_steady, QuasiSteady):
            raise TypeError(f"quasi_steady must be a QuasiSteady, got {self.quasi_steady!r}")
        both = sorted(set(self.fixed) & set(self.start))
        if both:
            raise ValueError(f"parameter(s) {both} are both fixed and given a start value; a fixed one is not fitted")

    @property
    def roles(self) -> LawRoles:
        """What each field of :attr:`law` does (:class:`LawRoles`)."""
        return LAW_ROLES[self.law]

    @property
    def force_names(self) -> tuple[str, ...]:
        """The law's fields the force fit estimates (amplitude, and length but for textbook's)."""
        r = self.roles
        return (r.amplitude,) if r.length is None else (r.amplitude, r.length)

    @property
    def electrical_names(self) -> tuple[str, ...]:
        """What the electrical fit estimates: the law's flux-only field, ``R`` and the drive map's."""
        return (self.roles.electrical, "R") + DRIVE_MAPS[self.drive]

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """:attr:`force_names` then :attr:`electrical_names`."""
        return self.force_names + self.electrical_names


@dataclass
class LogFit:
    """One recording as the fit used it, and how the fitted model does on it."""

    log: RigLog
    gap: np.ndarray  #: the gap used [m] (sensor-corrected, clipped to the travel)
    velocity: np.ndarray  #: the imposed velocity [m/s]
    duty: np.ndarray  #: the command as a duty
    quasi: np.ndarray  #: the quasi-steady mask
    acceleration: np.ndarray  #: the ball's acceleration [m/s^2] (the quasi-steady selection's estimate)
    simulated: np.ndarray | None = None  #: the free-run current of the fitted model [A]
    held: np.ndarray | None = None  #: the model's holding current at the quasi-steady gaps [A]
    metrics: dict[str, float] = field(default_factory=dict)
    #: the controller's reference as a gap [m], sensor-corrected as the gap (the rig's controller
    #: held its gap sensor's reading at it), or ``None`` (not logged)
    reference: np.ndarray | None = None

    def resting_current(self, g: float) -> np.ndarray:
        """At the quasi-steady samples, the current that would hold the ball at rest [A]: the
        logged one with the ball's acceleration taken out, ``i sqrt(g / (g - a))`` (the force
        balance ``m (g - a)``, the force going with ``i^2``; ``|a|`` is at most 5 % of ``g``
        there, but taking it as 0 biased the law by up to 2.5 % in the current)."""
        return self.log.current[self.quasi] / np.sqrt(1.0 - self.acceleration[self.quasi] / g)


@dataclass
class CalibrationResult:
    """What :func:`calibrate` found (the preset, the report and the tests read it)."""

    options: FitOptions
    params: PlantParams
    drive: DriveMap
    estimates: dict[str, Estimate]
    logs: list[LogFit]
    force: Solution
    electrical: Solution
    choices: list[dict[str, Any]]  #: every (delay, unipolar) fitted: its cost
    sensor: dict[str, Any]
    env: dict[str, Any]
    notes: list[str]
    weak: dict[str, Any]  #: the electrical fit's weakest direction
    freed: dict[str, Solution] = field(default_factory=dict)  #: each fixed parameter's stage refitted with it free

    def fit_record(self) -> dict[str, Any]:
        """The preset file's ``fit`` section."""
        return {
            "law": self.options.law,
            "logs": [lf.log.name for lf in self.logs],
            "parameters": {k: e.as_dict() for k, e in self.estimates.items()},
            "errors": {lf.log.name: {k: float(v) for k, v in lf.metrics.items()} for lf in self.logs},
            "notes": list(self.notes),
        }


# -------------------------------------------------------------------------- building plants
class _Plants:
    """Plant records and parameter sets from named values (the fit's parameters)."""

    def __init__(self, opts: FitOptions, drive_range: tuple[float, float], z_max: float, z_nominal: float) -> None:
        self.opts = opts
        self.cls = LAW_CLASSES[opts.law]
        self.law_fields = [f.name for f in dataclasses.fields(self.cls)]
        self.lo, self.hi = drive_range
        self.z_max, self.z_nominal = z_max, z_nominal
        self.template = PlantParams(
            name=opts.name, m=opts.mass, R=1.0, E=1.0, magnetics=self.cls(**{k: 1.0 for k in self.law_fields}),
            z_max=z_max, z_nominal=z_nominal, g=opts.g,
        )
        self.rec = self.template.records()

    def record(self, values: Mapping[str, float], unipolar: bool = False) -> np.ndarray:
        rec = self.rec
        for name in self.law_fields:
            if name in values:
                rec[self.cls.RECORD_FIELDS[name]] = values[name]
        if "R" in values:
            rec["R"] = values["R"]
        if "gain" in values:
            rec["E"] = values["gain"] * (self.hi - self.lo)
            rec["u_offset"] = values["offset"] + values["gain"] * self.lo
            rec["u_knee"] = values.get("knee", 0.0)
        rec["unipolar"] = unipolar
        return rec

    def params(self, values: Mapping[str, float], unipolar: bool, source: str = "") -> PlantParams:
        law = self.cls(**{k: float(values[k]) for k in self.law_fields})
        drive = DriveMap(float(values["gain"]), float(values["offset"]), (self.lo, self.hi), knee=float(values.get("knee", 0.0)))
        return PlantParams(
            name=self.opts.name, m=self.opts.mass, R=float(values["R"]), E=drive.E, u_offset=drive.u_offset, u_knee=drive.knee,
            unipolar=bool(unipolar), magnetics=law, z_max=self.z_max, z_nominal=self.z_nominal, g=self.opts.g, source=source,
        )


# ------------------------------------------------------------------------------ the stages
def _resolve(logs: Sequence[RigLog], opts: FitOptions,
             correct: Callable[[np.ndarray], np.ndarray]) -> tuple[tuple[float, float], float]:
    """The command range and the travel: the options', else the logged extremes (the travel
    the largest gap as the fit uses it, ``correct``-ed: a gap sensor that reads less than the
    gap, a fitted gain above 1, tops out below the gaps the ball reached, which the fit would
    clip there, and an inverted one's largest reading is its smallest gap)."""
    if not logs:
        raise ValueError("calibrate needs at least one log")
    names = [lg.name for lg in logs]
    if len(set(names)) != len(names):
        twice = next(name for name in names if names.count(name) > 1)
        paths = [lg.path or "(in memory)" for lg in logs if lg.name == twice]
        raise ValueError(f"log names must be unique (they label the report): {twice!r} names {paths} (a log's name is "
                         "its file name without the suffixes: rename one, or give read_log(..., name=...))")
    for lg in logs:
        if float(lg.command.min()) == float(lg.command.max()):
            raise ValueError(f"log {lg.name!r}: the logged command is constant ({float(lg.command.min())!r}) over the whole "
                             "recording: no transient of the drive to fit; leave it out")
    dts = [lg.sample_time for lg in logs]
    if max(dts) > 1.01 * min(dts):  # the drive's delay is counted in samples of one rate
        raise ValueError("the logs must share one sample interval (within 1 %), got "
                         + ", ".join(f"{lg.name}: {dt:.4g} s" for lg, dt in zip(logs, dts, strict=True)))
    cmin = min(float(lg.command.min()) for lg in logs)
    cmax = max(float(lg.command.max()) for lg in logs)
    if opts.command_range is None:
        _check_command_glitches(logs)
    _check_gap_glitches(logs, opts.g)
    rng = opts.command_range or (cmin, cmax)
    if not rng[0] < rng[1]:
        raise ValueError(f"the logged command is constant ({cmin!r}); the drive map cannot be fitted")
    if cmin < rng[0] - 1e-12 or cmax > rng[1] + 1e-12:
        worst = max(logs, key=lambda lg: max(rng[0] - float(lg.command.min()), float(lg.command.max()) - rng[1]))
        raise ValueError(f"the logged command spans [{cmin!r}, {cmax!r}], outside the command range {rng!r} "
                         f"(log {worst.name!r}: [{float(worst.command.min())!r}, {float(worst.command.max())!r}])")
    travel = opts.travel if opts.travel is not None else max(float(np.max(correct(lg.gap))) for lg in logs)
    if not travel > 0:
        raise ValueError("the logged gap is never > 0 m: give the travel")
    return (float(rng[0]), float(rng[1])), float(travel)


def _check_command_glitches(logs: Sequence[RigLog]) -> None:
    """Refuse commands far outside the bulk of the logged ones, which would set the drive's
    command range (the duty's scale) by themselves: beyond the 0.5-99.5 % percentiles by more
    than ten times their span (a rig's command saturating now and then stays well within)."""
    lo, hi = np.percentile(np.concatenate([lg.command for lg in logs]), [0.5, 99.5])
    span = max(float(hi - lo), 1e-12)
    for lg in logs:
        bad = np.flatnonzero((lg.command < lo - 10.0 * span) | (lg.command > hi + 10.0 * span))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"log {lg.name!r}: the command at sample {k} (t = {lg.t[k]:g} s) is {float(lg.command[k])!r}, "
                             f"far outside the bulk of the logged commands [{lo:.6g}, {hi:.6g}] ({bad.size} such samples): "
                             "a glitch to remove from the log, or give --command-range if the drive's range is that wide")


#: How far above the reading's own sample-to-sample scatter (its quantum, the median jump) a
#: glitch lies: a fast log's noise alone may jump by more than a ball moves in one sample
GLITCH_SCATTER = 20.0


def _check_gap_glitches(logs: Sequence[RigLog], g: float) -> None:
    """Refuse a gap reading that jumps away and straight back (the two jumps of opposite sign)
    by more than a ball can move in one sample (twice what it covers falling the whole logged
    range, ``2 (v dt + g dt^2 / 2)`` with ``v = sqrt(2 g span)``) and more than
    :data:`GLITCH_SCATTER` times the reading's quantum and median jump: a glitch of the sensor
    or its logging (a 0xFFFF reading), which would set the travel and pass for a held gap."""
    lo, hi = np.percentile(np.concatenate([lg.gap for lg in logs]), [0.5, 99.5])
    span = max(float(hi - lo), 1e-6)
    for lg in logs:
        dt = lg.sample_time
        diff = np.diff(lg.gap)
        jump = np.abs(diff)
        scatter = GLITCH_SCATTER * max(resolution(lg.gap), float(np.median(jump)))
        step = max(2.0 * (math.sqrt(2.0 * g * span) * dt + 0.5 * g * dt * dt), scatter)
        bad = np.flatnonzero((jump[:-1] > step) & (jump[1:] > step) & (np.sign(diff[:-1]) != np.sign(diff[1:]))) + 1
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"log {lg.name!r}: the gap at sample {k} (t = {lg.t[k]:g} s) is {float(lg.gap[k])!r} m, between "
                             f"{float(lg.gap[k - 1])!r} and {float(lg.gap[k + 1])!r} m: a jump of more than {step:.3g} m in "
                             f"one sample and back, more than a ball moves ({bad.size} such samples): a glitch to remove "
                             "from the log")


def _sensor_fit(logs: Sequence[RigLog]) -> tuple[dict[str, Estimate], Callable[[np.ndarray], np.ndarray]]:
    """Gain and offset of the gap sensor against a reference sensor's ``true_gap``."""
    with_ref = [lg for lg in logs if lg.true_gap is not None]
    if not with_ref:
        note = "no reference sensor (true_gap) in the logs: the gap sensor's gain and offset are not identifiable"
        return ({"sensor_gain": Estimate("sensor_gain", 1.0, "", "not fitted", note=note),
                 "sensor_offset": Estimate("sensor_offset", 0.0, "m", "not fitted", note=note)}, lambda g: g)
    x = np.concatenate([lg.gap for lg in with_ref])
    y = np.concatenate([lg.true_gap for lg in with_ref])
    scale = float(np.std(y)) or 1e-3

    def residual(v: dict[str, float]) -> np.ndarray:
        return (v["sensor_gain"] * x + v["sensor_offset"] - y) / scale

    sol = identify.solve(Problem(
        names=("sensor_gain", "sensor_offset"), start={"sensor_gain": 1.0, "sensor_offset": 0.0}, fixed={},
        residual=residual, segments=lambda: [lg.samples for lg in with_ref],
        scale={"sensor_gain": 1.0, "sensor_offset": scale}, units={"sensor_gain": "", "sensor_offset": "m"},
        signed=("sensor_offset",),
    ))
    gain, offset = sol.values["sensor_gain"], sol.values["sensor_offset"]
    return sol.estimates, lambda g: gain * g + offset


def _prepare(logs: Sequence[RigLog], opts: FitOptions, rng: tuple[float, float], travel: float,
             correct: Callable[[np.ndarray], np.ndarray]) -> list[LogFit]:
    out = []
    for lg in logs:
        gap = np.clip(correct(lg.gap), 0.0, travel)
        used = dataclasses.replace(lg, gap=gap)
        out.append(LogFit(
            log=lg, gap=gap, velocity=gap_velocity(used, opts.velocity_window),
            duty=(lg.command - rng[0]) / (rng[1] - rng[0]),
            quasi=quasi_steady(used, travel, rng, opts.g, opts.quasi_steady),
            acceleration=gap_acceleration(used, opts.quasi_steady.accel_window),
            reference=None if lg.reference is None else correct(lg.reference),
        ))
    return out


def _force_start(opts: FitOptions, plants: _Plants, fits: Sequence[LogFit]) -> dict[str, float]:
    """Start values of the force parameters: the length at the median quasi-steady gap (or
    the user's), the amplitude that makes the force balance hold there."""
    z = np.concatenate([lf.gap[lf.quasi] for lf in fits])
    i = np.concatenate([lf.log.current[lf.quasi] for lf in fits])
    r = opts.roles
    start = {k: 1.0 for k in plants.law_fields}
    start.update({k: v for k, v in opts.start.items() if k in start})
    start.update({k: v for k, v in opts.fixed.items() if k in start})
    z_med, i_med = float(np.median(z)), float(np.median(i))
    if r.length is not None and r.length not in opts.start and r.length not in opts.fixed:
        start[r.length] = max(z_med, 1e-4)
    if r.amplitude not in opts.start and r.amplitude not in opts.fixed:
        unit = dict(start, **{r.amplitude: 1.0})
        i_unit = float(held_current(plants.params({**unit, "R": 1.0, "gain": 1.0, "offset": 0.0}, False), np.array([z_med]))[0])
        start[r.amplitude] = (i_unit / i_med) ** 2  # i_hold scales as 1 / sqrt(amplitude)
    return start


def _force_fit(opts: FitOptions, plants: _Plants, fits: Sequence[LogFit]) -> Solution:
    used = [lf for lf in fits if lf.quasi.sum() >= 1]
    if not used:
        z_max = float(plants.z_max)
        margin = opts.quasi_steady.stop_margin(z_max)
        near_end = all(np.all(lf.gap > z_max - margin) for lf in fits)
        travel = (f"; every sample lies within {margin:g} m of the end of travel z_max = {z_max:g} m"
                  + (" (the largest logged gap: --travel gives the rig's)" if opts.travel is None else "")) if near_end else ""
        raise ValueError(
            f"no quasi-steady samples in the logs {[lf.log.name for lf in fits]} (ball off the stops, drive not saturated, |acceleration| <= "
            f"{opts.quasi_steady.acceleration_bound(opts.g):g} m/s^2 over "
            f"{opts.quasi_steady.window:g} s){travel}: the force law cannot be fitted"
        )
    pooled, problem = _force_solve(opts, plants, used, profile=opts.profile)
    if len(used) < 2 or not pooled.free:
        return pooled
    # the recordings left out one at a time: a rig that drifted between them (the UAQ rig's held
    # current, 10 % apart at one gap) makes the pooled intervals, which see only the noise within
    # each, sure of a law no single recording gives (identify.widened_by_groups)
    left_out = [_force_solve(opts, plants, used[:k] + used[k + 1:], profile=False)[0].values for k in range(len(used))]
    return identify.widened_by_groups(pooled, problem, left_out)


def _force_solve(opts: FitOptions, plants: _Plants, used: Sequence[LogFit], profile: bool) -> tuple[Solution, Problem]:
    """The force law fitted to the quasi-steady samples of ``used`` (each with some), and the
    problem its intervals are of."""
    z = [np.ascontiguousarray(lf.gap[lf.quasi]) for lf in used]
    i = [lf.resting_current(opts.g) for lf in used]
    weights = [1.0 / math.sqrt(len(zz) * len(used)) for zz in z]
    start = _force_start(opts, plants, used)
    names = opts.force_names
    electrical = {k: start[k] for k in plants.law_fields if k not in names}

    def problem_at(law: Mapping[str, float]) -> Problem:
        # the relative error's denominator is the law's held current at ``law`` (the start, then
        # the first fit), not the logged one: noise e of the logged current in the denominator
        # biased the law, E[1 / (i + e)] = (1 + (e / i)^2) / i, by 2 (e / i)^2 in the current
        # (0.45 % at the UAQ rig's 19 mA around 0.45 A, L0 6 standard errors off; no 95 %
        # interval of 30 synthetic fits held it)
        rec0 = plants.record({**electrical, **law})
        held0 = [held_current_of(rec0, zz) for zz in z]

        def residual(v: dict[str, float]) -> np.ndarray:
            rec = plants.record({**electrical, **v})
            out = []
            for zz, ii, hh, w in zip(z, i, held0, weights, strict=True):
                out.append(w * (held_current_of(rec, zz) - ii) / hh)
            return np.concatenate(out)

        return Problem(
            names=names, start={k: law[k] for k in names}, fixed={k: opts.fixed[k] for k in names if k in opts.fixed},
            residual=residual, segments=lambda: [len(zz) for zz in z], scale={k: abs(start[k]) for k in names},
            lower={k: 1e-12 for k in names}, units={k: LAW_UNITS[k] for k in names},
        )

    first = identify.solve(problem_at(start))
    problem = problem_at({**start, **first.values})
    return identify.solve(problem, profile=profile), problem


def _electrical_start(opts: FitOptions, plants: _Plants, fits: Sequence[LogFit], law: dict[str, float]) -> dict[str, float]:
    """Start values from the equation error of the sampled current ODE (a linear regression,
    no simulation): ``i[n+1] = alpha i[n] + beta c[n] + gamma`` over samples with the current
    well above zero, the ball off the stops; then ``tau = -dt / ln alpha``, ``gain / R =
    beta / (1 - alpha)``, ``offset / R = gamma / (1 - alpha)``, and one scale from a fixed or
    started value (``R``, the constant inductance or the gain), else the constant inductance
    equal to the force law's part at the median gap."""
    rows, targets, zs = [], [], []
    for lf in fits:
        i, c = lf.log.current, lf.log.command
        thr = 0.05 * float(np.max(i))
        ok = (i[:-1] > thr) & (i[1:] > thr) & (lf.gap[:-1] > 0) & (lf.gap[:-1] < plants.z_max)
        rows.append(np.stack([i[:-1][ok], c[:-1][ok], np.ones(ok.sum())], axis=1))
        targets.append(i[1:][ok])
        zs.append(lf.gap[:-1][ok])
    X, y = np.concatenate(rows), np.concatenate(targets)
    if X.shape[0] < 10:
        raise ValueError("too few samples with the current above 5 % of its peak to start the electrical fit")
    alpha, beta, gamma = np.linalg.lstsq(X, y, rcond=None)[0]
    dt = float(np.median(np.concatenate([np.diff(lf.log.t) for lf in fits])))
    if not (0.0 < alpha < 1.0 and beta > 0):
        alpha, beta, gamma = math.exp(-dt / 0.02), 0.1 * (1 - math.exp(-dt / 0.02)), 0.0
    tau = -dt / math.log(alpha)
    e = opts.roles.electrical
    probe = plants.params({**law, e: 1e-9, "R": 1.0, "gain": 1.0, "offset": 0.0}, False)
    L_force = float(law_values(probe, np.array([float(np.median(np.concatenate(zs)))]))[0][0]) - 1e-9
    given = {**opts.start, **opts.fixed}
    if "R" in given:
        R = given["R"]
    elif e in given:
        R = (given[e] + L_force) / tau
    elif "gain" in given:
        R = given["gain"] * (1 - alpha) / beta
    else:
        R = max(2.0 * L_force, 1e-3) / tau
    start = {e: max(R * tau - L_force, 1e-6), "R": R, "gain": R * beta / (1 - alpha), "offset": R * gamma / (1 - alpha)}
    if "knee" in opts.electrical_names:  # a knee narrow against the volts' span: the affine start's shape
        start["knee"] = KNEE_START * start["gain"] * (plants.hi - plants.lo)
    start.update({k: v for k, v in opts.start.items() if k in start})
    return start


def _substeps(plants: _Plants, fits: Sequence[LogFit], values: Mapping[str, float]) -> int:
    """RK4 sub-steps per sample for the plant of ``values`` over the logs (twice what
    :func:`~.simulate.current_substeps` asks, so that the fit can move towards faster
    plants; a fit holds them constant, which keeps its cost a smooth function of the
    parameters)."""
    v_max = max(float(np.max(np.abs(lf.velocity))) for lf in fits)
    dt_max = max(float(np.max(np.diff(lf.log.t))) for lf in fits)
    return 2 * current_substeps(plants.record(values)[0], plants.z_max, v_max, dt_max)


def _electrical_problem(opts: FitOptions, plants: _Plants, fits: Sequence[LogFit], law: dict[str, float],
                        start: dict[str, float], delay: int, unipolar: bool, fixed: Mapping[str, float],
                        n_sub: int) -> Problem:
    names = opts.electrical_names
    stds = [max(float(np.std(lf.log.current)), 1e-12) for lf in fits]
    weights = [1.0 / (s * math.sqrt(lf.log.samples * len(fits))) for s, lf in zip(stds, fits, strict=True)]
    force_law = {k: v for k, v in law.items() if k not in names}

    def residual(v: dict[str, float]) -> np.ndarray:
        rec = plants.record({**force_law, **v}, False)  # the clamp acts in the loop (.simulate)
        out = []
        for lf, w in zip(fits, weights, strict=True):
            sim = np.empty_like(lf.log.t)
            current_response(rec[0], lf.log.t, lf.gap, lf.velocity, lf.duty, delay, float(lf.log.current[0]), n_sub,
                             unipolar, sim)
            out.append(w * (sim - lf.log.current))
        return np.concatenate(out)

    span = plants.hi - plants.lo
    scale = {k: abs(start[k]) for k in names}
    scale["offset"] = max(abs(start["offset"]), 0.1 * abs(start["gain"]) * span, 1e-6)
    mean_samples = float(np.mean([lf.log.samples for lf in fits]))
    return Problem(
        names=names, start={k: start[k] for k in names}, fixed={k: fixed[k] for k in names if k in fixed},
        residual=residual, segments=lambda: [lf.log.samples for lf in fits], scale=scale,
        lower={opts.roles.electrical: 1e-9, "R": 1e-6, "gain": 1e-9, "knee": 1e-6}, units={**LAW_UNITS, **DRIVE_UNITS},
        signed=("offset",), loss="soft_l1" if opts.robust else "linear",
        f_scale=ROBUST_SCALE / math.sqrt(mean_samples * len(fits)),
    )


def _solve_electrical(opts: FitOptions, plants: _Plants, fits: Sequence[LogFit], law: dict[str, float],
                      start: dict[str, float], delay: int, unipolar: bool, fixed: Mapping[str, float],
                      profile: bool = False) -> Solution:
    """One electrical fit; refitted from its result with more sub-steps if it moved to a
    plant faster than its sub-steps were chosen for."""
    values = {**law, **start, **fixed}
    n_sub = _check_substeps(_substeps(plants, fits, values), values)
    for _ in range(3):
        sol = identify.solve(_electrical_problem(opts, plants, fits, law, start, delay, unipolar, fixed, n_sub),
                             profile=profile)
        need = _substeps(plants, fits, {**law, **sol.values}) // 2
        if need <= n_sub:
            return sol
        start, n_sub = {k: sol.values[k] for k in start}, _check_substeps(2 * need, {**law, **sol.values})
    return sol


#: The most RK4 sub-steps per logged sample the electrical fit simulates with: beyond it the
#: plant's current would settle hundreds of times within a sample (a time constant the logs
#: cannot show), a sign of a unit or a glitch in the logs, and each cost evaluation takes minutes.
MAX_FIT_SUBSTEPS = 1000


def _check_substeps(n_sub: int, values: Mapping[str, float]) -> int:
    if n_sub > MAX_FIT_SUBSTEPS:
        shown = ", ".join(f"{k} {v:.4g}" for k, v in values.items())
        raise ValueError(f"the electrical fit would need {n_sub} RK4 sub-steps per sample (at most {MAX_FIT_SUBSTEPS}) for "
                         f"the plant {shown}: a current time constant far below the sample interval; check the logs' "
                         "units (--units) and glitches in their command and current, and whether they move the current "
                         "at all (a fit the logs do not pin down can wander to such a plant: with fewer parameters "
                         "fixed the fit says which are not identifiable)")
    return n_sub


def _electrical_fit(opts: FitOptions, plants: _Plants, fits: Sequence[LogFit], law: dict[str, float],
                    progress: Callable[[str], None]) -> tuple[Solution, int, bool, list[dict[str, Any]], dict[str, Estimate]]:
    start = _electrical_start(opts, plants, fits, law)
    delays = [opts.delay] if opts.delay is not None else list(range(opts.max_delay + 1))
    clamps = [opts.unipolar] if opts.unipolar is not None else [True] if opts.drive == "knee" else [False, True]
    tried: list[dict[str, Any]] = []
    best: tuple[float, Solution, int, bool] | None = None
    for unipolar in clamps:
        for delay in delays:
            progress(f"  electrical fit: delay {delay} samples, unipolar {unipolar}")
            sol = _solve_electrical(opts, plants, fits, law, start, delay, unipolar, opts.fixed)
            tried.append({"delay_samples": delay, "unipolar": unipolar, "sse": sol.sse, "nrmse": _nrmse_of(sol, fits)})
            if best is None or sol.sse < best[0]:
                best = (sol.sse, sol, delay, unipolar)
    assert best is not None
    _, sol, delay, unipolar = best
    if opts.profile:
        progress(f"  profile of the best fit (delay {delay}, unipolar {unipolar})")
        sol = _solve_electrical(opts, plants, fits, law, {k: sol.values[k] for k in start}, delay, unipolar, opts.fixed,
                                profile=True)
    choices = _discrete_estimates(opts, sol, tried, delay, unipolar)
    return sol, delay, unipolar, tried, choices


def _nrmse_of(sol: Solution, fits: Sequence[LogFit]) -> list[float]:
    """Each recording's normalised RMS error from the fit's (unweighted) residual."""
    out, k = [], 0
    r = sol.raw_residual if sol.raw_residual is not None else sol.residual
    for lf in fits:
        n = lf.log.samples
        out.append(float(np.sqrt(np.sum(r[k:k + n] ** 2) * len(fits))))
        k += n
    return out


def _discrete_estimates(opts: FitOptions, sol: Solution, tried: list[dict[str, Any]], delay: int,
                        unipolar: bool) -> dict[str, Estimate]:
    """The delay and the clamp as estimates: ``chosen`` when the best option's cost is lower
    than every other option's (the other choice held at its best) by more than
    :attr:`~.identify.Solution.threshold`, else ``not identifiable``."""
    thr = sol.threshold
    out: dict[str, Estimate] = {}
    best = {"delay_samples": delay, "unipolar": unipolar}
    for name, fixed, unit in (("delay_samples", opts.delay, "samples"), ("unipolar", opts.unipolar, "")):
        value = best[name]
        if fixed is not None:
            out[name] = Estimate(name, float(value), unit, "fixed")
            continue
        if name == "unipolar" and opts.drive == "knee":
            out[name] = Estimate(name, float(value), unit, "not fitted",
                                 note="the knee map's volts are > 0, so the current it drives never reverses: the clamp is set and never acts")
            continue
        other = "unipolar" if name == "delay_samples" else "delay_samples"
        row = [t for t in tried if t[other] == best[other]]
        rivals = [t["sse"] for t in row if t[name] != value]
        margin = min(rivals) - sol.sse if rivals else float("inf")  # in twice-cost units, as the threshold
        costs = ", ".join(f"{t[name]}: {0.5 * t['sse']:.4g}" for t in row)
        detail = f"cost by option {costs}; 95 % threshold {0.5 * thr:.3g}"
        if margin > thr:
            out[name] = Estimate(name, float(value), unit, "chosen", note=f"the lowest cost ({detail})")
        elif name == "unipolar" and rivals and abs(margin) <= 1e-9 * sol.sse:
            # the same fit either way: the logged current never nears zero, where the clamp acts
            out[name] = Estimate(name, float(value), unit, "not fitted",
                                 note=f"the clamp never acts in these logs (the same cost either way: {detail}); "
                                      f"set to {bool(value)}, --unipolar chooses")
        else:
            out[name] = Estimate(name, float(value), unit, "not identifiable",
                                 note=f"the logs cannot tell the options apart ({detail})")
    return out


# ----------------------------------------------------------------------------- metrics
def persistence_nrmse(current: np.ndarray) -> float:
    """The normalised RMS error of the persistence forecast ``i[n] = i[n-1]``."""
    return float(np.sqrt(np.mean(np.diff(current) ** 2)) / np.std(current))


def log_metrics(params: PlantParams, lf: LogFit, delay: int) -> dict[str, float]:
    """Free-run current NRMSE, the held current on the quasi-steady samples measured two
    ways, and the persistence baseline. Also sets ``lf.simulated`` and ``lf.held``.

    - ``held_median_error``, ``held_bias`` (*held current, force law*): the law's holding
      current at the logged gap against the current that holds the ball at rest there, the
      logged one with the ball's acceleration taken out as the fit takes it
      (``i sqrt(g / (g - a))``): ``i_hold(z) / i_rest - 1``, the median of its magnitude and
      its median: the force law alone.
    - ``held_sim_median_error``, ``held_sim_bias`` (*held current, simulated*): the free-run
      simulated current at the same samples against the logged one, ``i_sim / i - 1``: the
      electrical side and drive, which drive the current the rig's controller held.
    """
    i = lf.log.current
    lf.simulated = simulate_current(params, lf.log.t, lf.gap, lf.velocity, lf.duty, delay=delay, i0=float(i[0]))
    out = {"nrmse": float(np.sqrt(np.mean((lf.simulated - i) ** 2)) / np.std(i)), "persistence_nrmse": persistence_nrmse(i)}
    n = int(lf.quasi.sum())
    out["quasi_steady_samples"] = float(n)
    if n:
        lf.held = held_current(params, lf.gap[lf.quasi])
        e = lf.held / lf.resting_current(float(params.g)) - 1.0  # the held current's relative error, the figure the README reports
        out["held_median_error"] = float(np.median(np.abs(e)))
        out["held_bias"] = float(np.median(e))
        e_sim = lf.simulated[lf.quasi] / i[lf.quasi] - 1.0
        out["held_sim_median_error"] = float(np.median(np.abs(e_sim)))
        out["held_sim_bias"] = float(np.median(e_sim))
    else:
        lf.held = np.zeros(0)
        out["held_median_error"] = out["held_bias"] = float("nan")
        out["held_sim_median_error"] = out["held_sim_bias"] = float("nan")
    return out


# ------------------------------------------------------------------------------ the entry
def check_inputs(logs: Any, options: Any) -> None:
    """``logs`` a sequence of :class:`RigLog` and ``options`` a :class:`FitOptions`, else a
    ``TypeError`` naming what was given."""
    if isinstance(logs, (RigLog, str)) or not isinstance(logs, Sequence) or not all(isinstance(lg, RigLog) for lg in logs):
        raise TypeError(f"logs must be a list of RigLog (calibration.read_log(...)), got {type(logs).__name__}")
    if not isinstance(options, FitOptions):
        raise TypeError(f"options must be a FitOptions, got {type(options).__name__}")


def _noop(_: str) -> None:
    pass


def calibrate(logs: Sequence[RigLog], options: FitOptions, progress: Callable[[str], None] | None = None,
              *, command_range: tuple[float, float] | None = None, travel: float | None = None) -> CalibrationResult:
    """Fit a plant to ``logs`` (:class:`RigLog` recordings, :func:`read_log`) as ``options``
    say (module docstring).

    ``progress`` is called with a line of text at each stage. ``command_range`` (the commands
    of duty 0 and 1) and ``travel`` [m] override the options' (cross-validation passes the
    full fit's, which are properties of the rig, not of the recordings left in).

    Raises:
        ValueError: logs that cannot be fitted (no quasi-steady samples, a constant command).
        NotIdentifiable: with ``options.require_identifiable``, parameters the logs do not pin
            down (the message names them and the weak combination).
    """
    check_inputs(logs, options)
    say = progress or _noop
    opts = options
    sensor_estimates, correct = _sensor_fit(logs)
    rng, z_max = _resolve(logs, dataclasses.replace(opts, command_range=command_range or opts.command_range,
                                                    travel=travel or opts.travel), correct)
    fits = _prepare(logs, opts, rng, z_max, correct)
    qs_gaps = np.concatenate([lf.gap[lf.quasi] for lf in fits])
    z_nominal = float(np.median(qs_gaps)) if qs_gaps.size else 0.5 * z_max
    plants = _Plants(opts, rng, z_max, z_nominal)

    say(f"force law ({opts.law}) from {qs_gaps.size} quasi-steady samples")
    force = _force_fit(opts, plants, fits)
    law = {**_force_start(opts, plants, fits), **force.values}
    say("electrical side and drive: simulation-error fit over whole recordings")
    elec, delay, unipolar, tried, choices = _electrical_fit(opts, plants, fits, law, say)
    values = {**law, **elec.values}
    source = f"python -m maglev_gym.calibrate: {opts.law} law fitted to {len(logs)} log(s) ({', '.join(lg.name for lg in logs)})"
    params = plants.params(values, unipolar, source)
    dt = float(np.median(np.concatenate([np.diff(lg.t) for lg in logs])))
    drive = DriveMap(values["gain"], values["offset"], rng, delay, round(dt, 9), values.get("knee", 0.0))

    estimates: dict[str, Estimate] = {"m": Estimate("m", opts.mass, "kg", "fixed")}
    estimates.update(force.estimates)
    estimates.update(elec.estimates)
    estimates.update(choices)
    estimates.update(sensor_estimates)

    weak = elec.weak
    notes = _notes(estimates, weak)
    if opts.require_identifiable:
        bad = [e for e in estimates.values() if e.status == "not identifiable"]
        if bad:
            raise NotIdentifiable(_not_identifiable_message(bad, weak, opts))

    freed = _freed(opts, plants, fits, law, delay, unipolar, say) if opts.profile else {}
    for name, sol in freed.items():
        found = [sol.estimates[k] for k in sol.free]
        ranges = "; ".join(f"{e.name} in [{e.low:.4g}, {e.high:.4g}] {e.unit}" for e in found)
        bad = [e.name for e in found if e.status == "not identifiable"]
        verdict = f"not identifiable ({', '.join(bad)})" if bad else "all identified: fixing it was not needed"
        notes.append(f"{name} fixed by the user; with it free the logs give {ranges}: {verdict}.")
    for lf in fits:
        lf.metrics = log_metrics(params, lf, delay)
    sensor = _sensor_section(fits, sensor_estimates)
    margin = opts.quasi_steady.stop_margin(float(params.z_max))
    env = holdable_env(params, _env_section(params, fits, delay, dt, sensor, margin))
    refs = [lf.reference for lf in fits if lf.reference is not None]
    if refs and "reference" in env:
        lo_ref, hi_ref = min(float(r.min()) for r in refs), max(float(r.max()) for r in refs)
        lo_env, hi_env = env["reference"]["range"]
        z_max = float(params.z_max)
        if lo_ref < margin or hi_ref > z_max - margin:
            # _env_section keeps the range off the stops only where some reference lies off them
            kept = margin <= lo_env and hi_env <= z_max - margin
            notes.append(f"the logged references span [{lo_ref:g}, {hi_ref:g}] m, within {margin:g} m of a stop (the travel "
                         f"z_max = {z_max:g} m); "
                         + (f"the env's reference range keeps off the stops by that margin: [{lo_env:g}, {hi_env:g}] m"
                            if kept else
                            f"none lies that margin off the stops, so the env's reference range is theirs, [{lo_env:g}, "
                            f"{hi_env:g}] m, where the env's ball can reach a stop and end the episode")
                         + (" (--travel gives the rig's travel)" if (travel or opts.travel) is None else "") + ".")
    if "randomization" in env:
        width = next(iter(env["randomization"].values()))
        notes.append(f"the env's default plant randomisation (+-15 % on m, R, the law and E) draws plants that cannot hold "
                     f"the lowest reference within full duty; the preset's env narrows it to +-{100 * width:.3g} %.")
    if delay > 1:
        notes.append(f"the drive's delay of {delay} samples is in the drive section; the env's drive delays at most one "
                     "control period, so the preset's env runs with one (drive.delay_steps 1).")
    if (travel or opts.travel) is None:
        corrected = "" if sensor_estimates["sensor_gain"].status == "not fitted" else " (corrected by the gap sensor's fit)"
        notes.append(f"the travel z_max = {z_max:g} m is the largest logged gap{corrected} (no --travel): the env's end of travel "
                     "and its stops are there; --travel gives the rig's.")
    if (command_range or opts.command_range) is None:
        notes.append(f"the commands of duty 0 and 1 are the logged extremes {rng[0]:g} and {rng[1]:g} (no "
                     "--command-range): the env's duty spans what was logged; --command-range gives the drive's.")
    return CalibrationResult(opts, params, drive, estimates, fits, force, elec, tried, sensor, env, notes, weak, freed)


def _freed(opts: FitOptions, plants: _Plants, fits: Sequence[LogFit], law: dict[str, float], delay: int, unipolar: bool,
           say: Callable[[str], None]) -> dict[str, Solution]:
    """For each parameter the user fixed (the mass aside): its stage refitted with it free
    (the evidence that fixing it was needed, or not)."""
    out: dict[str, Solution] = {}
    for name in opts.fixed:
        loose = dataclasses.replace(opts, fixed={k: v for k, v in opts.fixed.items() if k != name},
                                    start={**opts.start, name: opts.fixed[name]})
        say(f"  identifiability check: {name} free")
        if name in opts.force_names:
            sol = _force_fit(loose, plants, fits)
        else:
            e_start = _electrical_start(loose, plants, fits, law)
            e_start[name] = opts.fixed[name]
            sol = _solve_electrical(loose, plants, fits, law, e_start, delay, unipolar, loose.fixed, profile=True)
        out[name] = sol
    return out


def _direction_text(weak: Mapping[str, Any]) -> str:
    d = weak.get("direction", {})
    return ", ".join(f"{v:+.2f} {k}" for k, v in d.items())


def _notes(estimates: Mapping[str, Estimate], weak: Mapping[str, Any]) -> list[str]:
    notes = [
        "m: fixed by the user (it sets the force's scale: the held current alone gives L0 a / m).",
        "b (viscous friction): not fitted, 0: the ball's motion is imposed from the log, the fit sees no friction.",
    ]
    if weak:
        notes.append(f"electrical fit's least-constrained direction (relative changes): {_direction_text(weak)}.")
    seen = set()
    for est in estimates.values():
        if est.status in ("not identifiable", "not fitted") and est.note and est.note not in seen:
            seen.add(est.note)
            names = [e.name for e in estimates.values() if e.note == est.note]
            notes.append(f"{', '.join(names)}: {est.note}.")
    return notes


def _not_identifiable_message(bad: Sequence[Estimate], weak: Mapping[str, Any], opts: FitOptions) -> str:
    lines = ["the logs do not identify these parameters (95 % interval wider than +-50 % of the value):"]
    for e in bad:
        if np.isfinite(e.std):
            lines.append(f"  {e.name} = {e.value:.4g} {e.unit}, 95 % interval [{e.low:.4g}, {e.high:.4g}]")
        else:
            shown = bool(e.value) if e.name == "unipolar" else f"{e.value:g}"
            lines.append(f"  {e.name} = {shown}: {e.note}")
    if weak and any(e.name in weak["direction"] for e in bad):
        lines.append(f"they trade off along (relative changes) {_direction_text(weak)}: moving along it barely changes the fit.")
    force = [e.name for e in bad if e.name in opts.force_names]
    if force:
        lines.append("the force law's parameters trade off over the narrow range of held gaps; "
                     "fix one from another measurement (or log holds over a wider range of gaps).")
    # the knee alone loose (the weakest direction is mostly the knee): a drive without a knee, where a
    # constant fixes nothing; a knee loose with the electrical scale (the direction moves L1, R, gain,
    # offset and knee together, as on the UAQ rig's first 5 s) is that scale's, and fixing one of it is the advice
    direction = weak.get("direction", {}) if weak else {}
    knee_alone = any(e.name == "knee" for e in bad) and (
        not direction or max(direction, key=lambda k: abs(direction[k])) == "knee")
    if knee_alone:
        lines.append("knee: the logs show no knee in the drive (the steady current per command, the report's drive_map.png, "
                     "is a straight line over the logged commands): --drive affine fits the map without one.")
    if any(e.name != "knee" for e in bad) or not knee_alone:
        e = opts.roles.electrical
        lines.append(f"fix one parameter of each weak combination from another measurement (--fix NAME=VALUE), e.g. "
                     f"{e} (the winding's constant inductance, measured or published) or R (its resistance) for the "
                     f"electrical one, {opts.roles.length or opts.roles.amplitude} for the force law's, and --delay or "
                     "--unipolar for a discrete choice; the fit then identifies the rest.")
    return "\n".join(lines)


def _sensor_section(fits: Sequence[LogFit], estimates: Mapping[str, Estimate]) -> dict[str, Any]:
    gaps = np.concatenate([lf.log.gap for lf in fits])
    cur = np.concatenate([lf.log.current for lf in fits])
    g_noise = [noise_std(lf.log.gap, lf.quasi, lf.log.sample_time) for lf in fits if lf.quasi.sum() >= 10]
    i_noise = [noise_std(lf.log.current, lf.quasi, lf.log.sample_time) for lf in fits if lf.quasi.sum() >= 10]
    return {
        "gap": {
            "gain": {k: v for k, v in estimates["sensor_gain"].as_dict().items() if k != "unit"},
            "offset": estimates["sensor_offset"].as_dict(),
            "quantum": resolution(gaps),
            "noise_std": float(np.median(g_noise)) if g_noise else float("nan"),
            "range": [float(gaps.min()), float(gaps.max())],
        },
        "current": {
            "quantum": resolution(cur),
            "noise_std": float(np.median(i_noise)) if i_noise else float("nan"),
        },
    }


def _env_section(params: PlantParams, fits: Sequence[LogFit], delay: int, dt: float, sensor: Mapping[str, Any],
                 margin: float = 0.0) -> dict[str, Any]:
    """Env defaults for the calibrated plant: the rig's control period; as the reference
    range, the references the rig's controller ran at (the logs' ``reference``), else the
    gaps the force law was fitted over, kept ``margin`` off both stops (the quasi-steady
    test's stop margin: a reference at the end of travel, where the default travel, the
    largest logged gap, puts the rig's deepest reference, has the env's ball hit the stop
    and end the episode); the one-period delay when the fit found one; and
    the rig's measured noise (the gap noise, in metres of gap through the gap sensor's fitted
    gain, as volts of the env's sensor curve at the rig's operating gap)."""
    from ..sensors import OpticalSensor

    refs = [lf.reference for lf in fits if lf.reference is not None]
    gaps = np.concatenate(refs) if refs else np.concatenate([lf.gap[lf.quasi] for lf in fits])
    gaps = gaps[(gaps > 0) & (gaps < float(params.z_max))]
    inside = gaps[(gaps >= margin) & (gaps <= float(params.z_max) - margin)]
    if inside.size:
        gaps = inside
    env: dict[str, Any] = {"control_period": round(float(dt), 9)}
    if gaps.size:
        lo, hi = (float(x) for x in np.percentile(gaps, [0, 100] if refs else [2, 98]))
        # rounded to 0.1 mm inwards (within the logged gaps, inside the travel), unless nothing is left
        lo_r, hi_r = math.ceil(lo * 1e4) / 1e4, math.floor(hi * 1e4) / 1e4
        if lo_r < hi_r:
            lo, hi = lo_r, hi_r
        if lo < hi:
            env["reference"] = {"range": [lo, hi]}
    if delay >= 1:  # the env models one period of delay at most (notes say so for a longer one)
        env["drive"] = {"delay_steps": 1}
    sensor_env: dict[str, Any] = {}
    g_noise, i_noise = sensor["gap"]["noise_std"], sensor["current"]["noise_std"]
    if math.isfinite(g_noise):
        # volts at the rig's operating gap, where its gap noise was measured (the curve's
        # centre, 1.8x steeper on the UAQ rig, made the env's gap noise 1.8x the rig's there)
        # the logged gap's noise is its sensor's raw reading's: the gap's is |gain| times it
        g_noise *= abs(float(sensor["gap"]["gain"]["value"]))
        curve = OpticalSensor(float(params.z_max))
        sensor_env["noise_v"] = float(g_noise * abs(curve.slope(float(params.z_nominal))))
    if math.isfinite(i_noise):
        sensor_env["current_noise"] = float(i_noise)
    if sensor_env:
        env["sensor"] = sensor_env
    return env


#: the randomisation ranges :func:`holdable_env` narrows together
PLANT_RANGES = ("mass", "resistance", "inductance", "supply")


def holdable_env(params: PlantParams, env: dict[str, Any]) -> dict[str, Any]:
    """The env section ``env`` of a preset file for ``params``, with the env's default
    randomisation of the plant (:data:`PLANT_RANGES`) narrowed by one common factor, to two
    digits, where the defaults would let an episode draw a plant that cannot hold the lowest
    reference within full duty: ``gym.make("MagLev-v0", preset=...)`` then runs the file.
    The env's own check decides (:func:`maglev_gym.envs.config.make_config` on the file)."""
    import tempfile

    from ..envs.config import UnholdableError, make_config
    from ..randomization import RandomizationConfig

    default = RandomizationConfig()

    def narrowed(scale: float) -> dict[str, Any]:
        if scale >= 1.0:
            return env
        return {**env, "randomization": {name: round(getattr(default, name) * scale, 6) for name in PLANT_RANGES}}

    with tempfile.TemporaryDirectory(prefix="maglev-rig-") as tmp:
        path = Path(tmp) / "rig.yaml"

        def holds(scale: float) -> bool:
            write_preset_file(path, params, env=narrowed(scale))
            try:
                make_config(preset=str(path))
            except UnholdableError:
                return False
            return True

        if holds(1.0):
            return env
        lo, hi = 0.0, 1.0
        if not holds(lo):
            return env  # the nominal plant itself cannot hold the range: make_config says so when the env is made
        for _ in range(7):  # to 1/128 of the default ranges
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if holds(mid) else (lo, mid)
        return narrowed(math.floor(lo * 100) / 100)


def cross_validate(logs: Sequence[RigLog], options: FitOptions, progress: Callable[[str], None] | None = None,
                   *, command_range: tuple[float, float] | None = None, travel: float | None = None) -> list[dict[str, Any]]:
    """Leave one recording out: for each of ``logs`` (at least two), fit on the others (the
    arguments as :func:`calibrate`'s, identifiability not required) and the held-out log's
    metrics (:func:`log_metrics`) with the fold's fit: one dict per log, in order (``log``,
    ``train``: the names; ``metrics``, ``fit``: the held-out log's; ``values``: the fold's
    estimates)."""
    check_inputs(logs, options)
    say = progress or _noop
    if len(logs) < 2:
        raise ValueError("cross-validation needs at least two logs")
    opts = dataclasses.replace(options, require_identifiable=False, profile=False)
    out = []
    for k, held_out in enumerate(logs):
        train = [lg for j, lg in enumerate(logs) if j != k]
        say(f"cross-validation {k + 1}/{len(logs)}: fit on {', '.join(lg.name for lg in train)}, predict {held_out.name}")
        res = calibrate(train, opts, _indent(say), command_range=command_range, travel=travel)
        rng = res.drive.command_range
        gain, offset = res.estimates["sensor_gain"], res.estimates["sensor_offset"]
        correct = (lambda g: g) if gain.status == "not fitted" else (lambda g, a=gain.value, b=offset.value: a * g + b)
        test = _prepare([held_out], opts, rng, float(res.params.z_max), correct)[0]
        metrics = log_metrics(res.params, test, res.drive.delay_samples)
        out.append({"log": held_out.name, "train": [lg.name for lg in train], "metrics": metrics, "fit": test,
                    "values": {k2: e.value for k2, e in res.estimates.items()}})
    return out


def _indent(say: Callable[[str], None]) -> Callable[[str], None]:
    return lambda text: say("  " + text)
