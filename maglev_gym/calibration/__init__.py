"""Calibrate a plant from a real rig's logs (``python -m maglev_gym.calibrate``).

- :mod:`.logs`: the log format and its loader (:func:`read_log`, :class:`RigLog`);
- :mod:`.signals`: velocity, acceleration, the quasi-steady samples, sensor noise;
- :mod:`.simulate`: the compiled free-run current over a log and the law at points;
- :mod:`.identify`: named least squares, intervals, identifiability;
- :mod:`.fit`: the calibration itself (:func:`calibrate`) and its cross-validation;
- :mod:`.laws`: a law fitted to force and inductance tables;
- :mod:`.rig`: a calibrated rig for other tools (:func:`load`: the plant and the
  command-to-volts :class:`DriveMap`);
- :mod:`.report`: the report folder.
"""

from . import laws
from .fit import CalibrationResult, FitOptions, NotIdentifiable, calibrate, cross_validate
from .logs import LogError, RigLog, read_log
from .rig import Calibration, DriveMap, load

__all__ = [
    "Calibration",
    "CalibrationResult",
    "DriveMap",
    "FitOptions",
    "LogError",
    "NotIdentifiable",
    "RigLog",
    "calibrate",
    "cross_validate",
    "laws",
    "load",
    "read_log",
]
