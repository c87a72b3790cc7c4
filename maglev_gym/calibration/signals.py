"""What the fits derive from a log's samples: the ball's velocity and acceleration, the
quasi-steady samples, the sensors' resolution and noise.

Velocity and acceleration are Savitzky-Golay derivatives of the logged gap (a local
quadratic fit over a centred window; Savitzky & Golay 1964), which differentiate the
quantised gap signal without the noise of a plain finite difference.

**Quasi-steady samples** are those where the force balance ``m g + F(z, i) = m a`` holds with
``a`` close to zero, so that the logged current is the current that holds the ball at its
logged gap. A sample is quasi-steady when, over the centred window of ``window`` seconds
around it,

1. the ball is off both stops: every gap of the window lies in ``[margin, z_max - margin]``,
   and not on a plateau of the log's top reading (:func:`saturated_top`: a gap sensor that
   saturates reads its top value whatever the gap);
2. the drive is not saturated: every command of the window lies strictly inside the
   command range (a saturated loop is not holding the ball, it is catching it);
3. the current is positive throughout;
4. the ball's acceleration (Savitzky-Golay over ``accel_window``, 50 ms) stays at most
   ``max_accel`` in magnitude at every sample of the window (default 5 % of g: the force
   balance then gives the current to 2.5 %). A mean acceleration over the whole window
   would not do: a transient that swings the ball up and back within it averages out while
   the current is far from the holding current.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter1d
from scipy.signal import savgol_filter

from ..checks import check_number
from .logs import RigLog

__all__ = ["QuasiSteady", "window_samples", "gap_velocity", "gap_acceleration", "quasi_steady", "resolution", "noise_std"]


@dataclass(frozen=True)
class QuasiSteady:
    """Settings of the quasi-steady selection (module docstring).

    Attributes:
        window: window length [s].
        max_accel: largest acceleration magnitude [m/s^2] (``None``: 5 % of g).
        margin: distance from each stop [m] (``None``: 10 % of the travel).
        accel_window: Savitzky-Golay window of the acceleration [s].
    """

    window: float = 0.2
    max_accel: float | None = None
    margin: float | None = None
    accel_window: float = 0.05

    def __post_init__(self) -> None:
        check_number("QuasiSteady.window", self.window, 0.0, lo_open=True)
        check_number("QuasiSteady.accel_window", self.accel_window, 0.0, lo_open=True)
        if self.max_accel is not None:
            check_number("QuasiSteady.max_accel", self.max_accel, 0.0, lo_open=True)
        if self.margin is not None:
            check_number("QuasiSteady.margin", self.margin, 0.0)

    def stop_margin(self, z_max: float) -> float:
        """:attr:`margin`, or 10 % of the travel ``z_max``."""
        return 0.1 * z_max if self.margin is None else self.margin

    def acceleration_bound(self, g: float) -> float:
        """:attr:`max_accel`, or 5 % of gravity ``g``."""
        return 0.05 * g if self.max_accel is None else self.max_accel


def window_samples(seconds: float, dt: float, minimum: int = 5) -> int:
    """An odd number of samples spanning about ``seconds`` at the sample step ``dt`` (at least
    ``minimum``)."""
    n = max(minimum, int(round(seconds / dt)))
    return n if n % 2 else n + 1


#: Polynomial order of the velocity's Savitzky-Golay filter. A quadratic's slope is a straight
#: line's over the window: through a step's transient it lags and flattens the velocity, and
#: the back-EMF the electrical fit imposes with it biases L1, R and the gain together; a
#: quartic follows the transient (the measurements: docs/experiments.md).
VELOCITY_ORDER = 4


def gap_velocity(log: RigLog, window: float = 0.02) -> np.ndarray:
    """Ball velocity [m/s] at each sample: Savitzky-Golay first derivative (quartic,
    :data:`VELOCITY_ORDER`, over ``window`` seconds, at least 7 samples)."""
    # n >= 7 > VELOCITY_ORDER: a RigLog holds at least MIN_SAMPLES (20) samples
    n = min(window_samples(window, log.sample_time, minimum=VELOCITY_ORDER + 3), log.samples - (1 - log.samples % 2))
    return savgol_filter(log.gap, n, VELOCITY_ORDER, deriv=1, delta=log.sample_time, mode="interp")


def gap_acceleration(log: RigLog, window: float = 0.2) -> np.ndarray:
    """Ball acceleration [m/s^2]: Savitzky-Golay second derivative (quadratic, ``window`` s)."""
    n = min(window_samples(window, log.sample_time), log.samples - (1 - log.samples % 2))
    return savgol_filter(log.gap, n, 2, deriv=2, delta=log.sample_time, mode="interp")


def quasi_steady(
    log: RigLog, z_max: float, command_range: tuple[float, float], g: float, settings: QuasiSteady | None = None
) -> np.ndarray:
    """Boolean mask of the log's quasi-steady samples (module docstring)."""
    s = settings or QuasiSteady()
    margin, max_accel = s.stop_margin(z_max), s.acceleration_bound(g)
    lo, hi = command_range
    ok = ((log.gap >= margin) & (log.gap <= z_max - margin) & ~saturated_top(log.gap)
          & (log.command > lo) & (log.command < hi) & (log.current > 0))
    n = window_samples(s.window, log.sample_time)
    if n > log.samples:
        return np.zeros(log.samples, bool)
    ok &= np.abs(gap_acceleration(log, s.accel_window)) <= max_accel
    return minimum_filter1d(ok.astype(np.int8), n, mode="constant", cval=0) > 0


def saturated_top(gap: np.ndarray) -> np.ndarray:
    """The samples at the log's top reading where that reading stands apart, more than three
    quanta above every other (a plateau: a gap sensor saturated there, or the floor); a hold
    at the top code dithers into the codes below it and is kept, as is a log of one reading
    (a ball on a holder)."""
    top = float(gap.max())
    at_top = gap == top
    if at_top.all():
        return np.zeros(gap.shape, bool)
    below = float(gap[~at_top].max())
    return at_top if top - below > 3.0 * resolution(gap) else np.zeros(gap.shape, bool)


def resolution(values: np.ndarray) -> float:
    """The smallest step between distinct values (a quantised signal's quantum), 0 if none."""
    u = np.unique(values)
    if u.size < 2:
        return 0.0
    return float(np.min(np.diff(u)))


def noise_std(values: np.ndarray, mask: np.ndarray, dt: float, window: float = 0.05) -> float:
    """Standard deviation of ``values`` about their local quadratic trend (Savitzky-Golay over
    ``window`` seconds) at the ``mask`` samples: the sensor's noise, quantisation included."""
    if mask.sum() < 10:
        return float("nan")
    n = min(window_samples(window, dt), values.size - (1 - values.size % 2))
    trend = savgol_filter(values, n, 2, mode="interp")
    return float(np.std((values - trend)[mask]))
