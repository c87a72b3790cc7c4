"""A calibrated rig as other tools use it: the plant, the drive map, the sensors.

:func:`load` reads a preset file written by ``python -m maglev_gym.calibrate`` (or by hand;
:mod:`maglev_gym.physics.preset_file`) and returns a :class:`Calibration`: the
:class:`~maglev_gym.physics.PlantParams` the env runs, and the :class:`DriveMap` that turns the
rig's command into coil volts, as a callable on arrays.

The drive map is the map of the rig's driver from the command ``c`` to coil volts, acting
``delay_samples`` samples late: the affine ``x = gain c + offset``, or with a knee width
``knee > 0`` its softplus ``u = knee ln(1 + exp(x / knee))``, which follows the line well above
zero and bends smoothly to 0 V below it. The env's action stays a duty ``w`` in ``[0, 1]``: the
command range ``[c_lo, c_hi]`` maps onto it, ``w = (c - c_lo) / (c_hi - c_lo)``, so the
plant's ``E = gain (c_hi - c_lo)``, ``u_offset = offset + gain c_lo`` and ``u_knee = knee``
give the same volts (:func:`maglev_gym.physics.model.coil_voltage`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..checks import check_real_array
from ..physics import PlantParams
from ..physics.params import drive_duty, drive_voltage, drive_voltage_slope
from ..physics.preset_file import DRIVE_KEYS, check_delay_samples, check_drive_map, read_preset_file

__all__ = ["DriveMap", "Calibration", "load"]


@dataclass(frozen=True)
class DriveMap:
    """The rig's command-to-volts map (module docstring).

    Attributes:
        gain: coil volts per unit of command [V / command unit], > 0.
        offset: the affine map's coil volts at command 0 [V].
        command_range: ``(c_lo, c_hi)``, the commands of duty 0 and duty 1.
        delay_samples: samples between a command and its effect (0: the next interval).
        sample_time: the rig's sample period [s] (the unit of the delay).
        knee: the knee width [V], >= 0 (0: the affine map).
    """

    gain: float
    offset: float
    command_range: tuple[float, float]
    delay_samples: int = 0
    sample_time: float = 0.0
    knee: float = 0.0

    def __post_init__(self) -> None:
        if not (isinstance(self.command_range, (tuple, list)) and len(self.command_range) == 2):
            raise ValueError(f"DriveMap.command_range must be a pair (lo, hi), got {self.command_range!r}")
        lo, hi = self.command_range
        for name, value in (("gain", self.gain), ("offset", self.offset), ("command_range", lo), ("command_range", hi),
                            ("sample_time", self.sample_time), ("knee", self.knee)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
                raise ValueError(f"DriveMap.{name} must be a finite number, got {value!r}")
        check_drive_map("DriveMap.", self.gain, (lo, hi), self.sample_time, self.knee)
        check_delay_samples(self.delay_samples, "DriveMap.delay_samples")
        object.__setattr__(self, "command_range", (float(lo), float(hi)))

    @property
    def span(self) -> float:
        """``c_hi - c_lo``: the commands from duty 0 to duty 1."""
        return self.command_range[1] - self.command_range[0]

    @property
    def E(self) -> float:  # noqa: N802 - the plant's name
        """The plant's supply gain ``E`` [V per unit duty]."""
        return self.gain * self.span

    @property
    def u_offset(self) -> float:
        """The plant's affine volts at duty 0 [V] (its coil voltage there without a knee)."""
        return self.offset + self.gain * self.command_range[0]

    def _clipped(self, command: Any) -> np.ndarray:
        """Commands within the command range: the drive's duty stops at 0 and 1 there."""
        lo, hi = self.command_range
        return np.clip(check_real_array("command", command), lo, hi)

    def __call__(self, command: Any) -> Any:
        """Coil volts for commands ``c`` (floats or arrays): ``gain c + offset`` through the
        knee (:func:`maglev_gym.physics.params.drive_voltage`, the plant's drive on arrays), a
        command outside the command range as its end (the duty saturates at 0 and 1)."""
        out = drive_voltage(self.gain, self.offset, self.knee, self._clipped(command))
        return float(out) if np.ndim(out) == 0 else out

    def slope(self, command: Any) -> Any:
        """``du/dc`` [V per command unit] at commands ``c`` (0 outside the command range)."""
        c = check_real_array("command", command)
        lo, hi = self.command_range
        out = np.where((c >= lo) & (c <= hi), drive_voltage_slope(self.gain, self.offset, self.knee, c), 0.0)
        return float(out) if np.ndim(out) == 0 else out

    def inverse(self, volts: Any) -> Any:
        """The commands whose coil volts are ``volts`` (``-inf`` below the knee's 0 V)."""
        out = drive_duty(self.gain, self.offset, self.knee, check_real_array("volts", volts))
        return float(out) if np.ndim(out) == 0 else out

    def duty(self, command: Any) -> Any:
        """The env's duty for commands ``c``: ``(c - c_lo) / (c_hi - c_lo)``, in [0, 1] (a command
        outside the range saturates)."""
        out = (self._clipped(command) - self.command_range[0]) / self.span
        return float(out) if np.ndim(out) == 0 else out

    def command(self, duty: Any) -> Any:
        """The rig's command for duties ``w`` in [0, 1] (the inverse of :meth:`duty`)."""
        w = check_real_array("duty", duty)
        if not np.all((w >= 0.0) & (w <= 1.0)):
            raise ValueError(f"DriveMap.command: duty must lie in [0, 1] (the env's action), got {duty!r}")
        out = self.command_range[0] + w * self.span
        return float(out) if np.ndim(out) == 0 else out

    def as_dict(self) -> dict[str, Any]:
        """The preset file's ``drive`` section (``knee`` only when there is one)."""
        out = {"gain": float(self.gain), "offset": float(self.offset), "command_range": list(self.command_range),
               "delay_samples": int(self.delay_samples), "sample_time": float(self.sample_time)}
        if self.knee:
            out["knee"] = float(self.knee)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "drive") -> DriveMap:
        """The map of a preset file's ``drive`` section (:meth:`as_dict`'s keys); a
        ``ValueError`` naming ``where`` for an unknown, missing or bad key."""
        allowed = set(DRIVE_KEYS)
        unknown = sorted(set(data) - allowed)
        missing = sorted({"gain", "offset", "command_range"} - set(data))
        if unknown or missing:
            raise ValueError(f"{where}: unknown key(s) {unknown} / missing key(s) {missing}; valid: {sorted(allowed)}")
        rng = data["command_range"]
        if not (isinstance(rng, (list, tuple)) and len(rng) == 2):
            raise ValueError(f"{where}: command_range must be [lo, hi], got {rng!r}")
        try:
            return cls(data["gain"], data["offset"], (rng[0], rng[1]), data.get("delay_samples", 0), data.get("sample_time", 0.0),
                       data.get("knee", 0.0))
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None


@dataclass(frozen=True)
class Calibration:
    """A calibrated rig (:func:`load`).

    Attributes:
        params: the plant, ready for ``physics`` and the env.
        drive: the command-to-volts map (``None`` in a preset file without a ``drive``).
        sensor: the sensors' section of the file (gain, offset, resolution, noise).
        env: the env defaults of the file.
        fit: the fit's record: each parameter's value, interval and status, the errors.
        path: the file.
    """

    params: PlantParams
    drive: DriveMap | None
    sensor: dict[str, Any] = field(default_factory=dict)
    env: dict[str, Any] = field(default_factory=dict)
    fit: dict[str, Any] = field(default_factory=dict)
    path: str = ""

    def command_to_volts(self, command: Any) -> Any:
        """The drive map on commands (floats or arrays)."""
        if self.drive is None:
            raise ValueError(f"preset file {self.path!r} has no drive section (no command-to-volts map)")
        return self.drive(command)


def load(path: str | os.PathLike[str]) -> Calibration:
    """The plant and the drive map of the preset file at ``path``.

    The env section is checked as ``gym.make`` reads it. The drive map must agree with the plant's drive (``E = gain span``, ``u_offset = offset +
    gain c_lo`` and ``u_knee = knee`` to 1e-9 relative): a file edited on one side only is
    refused (by :func:`~maglev_gym.physics.preset_file.read_preset_file`, for every reader).
    """
    f = read_preset_file(path)
    if f.env:  # checked as the env reads it (its errors name the file)
        from ..envs.config import make_config

        make_config(preset=os.fspath(path))
    drive = DriveMap.from_dict(f.drive, f"preset file {f.path!r}: drive") if f.drive else None
    p = f.params
    return Calibration(params=p, drive=drive, sensor=dict(f.sensor), env=dict(f.env), fit=dict(f.fit), path=f.path)
