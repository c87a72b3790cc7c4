"""Preset files: a plant parameter set in YAML, as :func:`~.params.preset` reads it.

A preset file is what ``python -m maglev_gym.calibrate`` writes (``rig.yaml``), and anyone can
write one by hand. ``physics.preset("rig.yaml")`` and ``gym.make("MagLev-v0",
preset="rig.yaml")`` accept its path wherever a preset name goes (a leading ``~`` is the home
folder, as in a shell: a path given from Python or in ``--env-kwargs`` meets no shell that
would expand it). Its top-level keys:

``maglev_gym_preset: 1``
    the format version (required).
``name``, ``source``
    a label and where the numbers come from (strings).
``plant`` (required)
    :class:`~.params.PlantParams`' fields in SI units: ``m, R, E, u_offset, u_knee, unipolar,
    b, g, z_max, z_nominal``, the law's name ``law`` (a key of
    :data:`~.magnetics.LAW_CODES`) and its fields under ``magnetics`` (``L1, L0, a`` for
    ``hyperbolic``). ``b``, ``g``, ``u_offset``, ``u_knee`` (the drive's knee width, 0: the
    affine drive; written only when > 0) and ``unipolar`` have the dataclass defaults.
``env``
    default keyword arguments of MagLev-v0 for this plant (``control_period``, ``reference``,
    ...); keyword arguments given to ``gym.make`` win (:func:`maglev_gym.envs.config.make_config`).
``drive``, ``sensor``, ``fit``
    what the calibration found: the rig's command-to-duty map, its sensors, the fit's values
    with their intervals (read by :func:`maglev_gym.calibration.load`; the plant does not
    depend on them).

The file is read as YAML (:func:`maglev_gym.yaml_io.safe_load`: ``5e-3`` is a number) and
checked before use: an unknown or missing key,
a value of the wrong type (``unipolar: "false"`` is a string, not a bool) or out of its range
is a ``ValueError`` naming the file, the key and what is allowed. Floats are written with
``repr`` precision, so :func:`write_preset_file` then :func:`read_preset_file` gives back an
equal :class:`~.params.PlantParams`.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..outputs import write_text
from ..yaml_io import safe_load
from .magnetics import (
    LAW_CODES,
    ExponentialInductance,
    HyperbolicInductance,
    MagneticLaw,
    OffsetInverseInductance,
    TextbookMagnetics,
)
from .params import GRAVITY, PlantParams

__all__ = [
    "same_preset",
    "preset_digest",
    "FORMAT_VERSION",
    "LAW_CLASSES",
    "SCALE_LIMITS",
    "PresetFile",
    "is_preset_path",
    "preset_path",
    "read_preset_file",
    "write_preset_file",
    "preset_file_text",
]

#: The ``maglev_gym_preset`` value this version reads and writes.
FORMAT_VERSION = 1

#: Law name (a key of ``LAW_CODES``) -> its class.
LAW_CLASSES: dict[str, type[MagneticLaw]] = {
    name: cls
    for cls in (ExponentialInductance, HyperbolicInductance, OffsetInverseInductance, TextbookMagnetics)
    for name, code in LAW_CODES.items()
    if cls.code == code
}

TOP_KEYS = ("maglev_gym_preset", "name", "source", "plant", "env", "drive", "sensor", "fit")
PLANT_NUMBERS = ("m", "R", "E", "u_offset", "u_knee", "b", "g", "z_max", "z_nominal")
PLANT_REQUIRED = ("m", "R", "E", "z_max", "z_nominal", "law", "magnetics")
PLANT_DEFAULTS = {"b": 0.0, "g": GRAVITY, "u_offset": 0.0, "u_knee": 0.0, "unipolar": False}
#: plant keys written only where they differ from their default (files of plants without them read the same)
PLANT_OPTIONAL = ("u_knee",)


@dataclass(frozen=True)
class PresetFile:
    """A read preset file: the plant and the file's other sections as plain data."""

    path: str
    params: PlantParams
    env: dict[str, Any] = field(default_factory=dict)
    drive: dict[str, Any] = field(default_factory=dict)
    sensor: dict[str, Any] = field(default_factory=dict)
    fit: dict[str, Any] = field(default_factory=dict)


def is_preset_path(name: Any) -> bool:
    """Whether :func:`~.params.preset` should read ``name`` as a file: a string or a
    ``PathLike`` ending in ``.yaml``/``.yml`` (a path is a file name as its string is: an
    env's spec keeps it as that string, which makes the same env)."""
    if isinstance(name, os.PathLike):
        name = os.fsdecode(name)
    return isinstance(name, str) and name.lower().endswith((".yaml", ".yml"))


def preset_path(name: str | os.PathLike[str]) -> Path:
    """The file a preset path names: a leading ``~`` or ``~user`` is that home folder (as a
    shell reads it), else the path as given. ``gym.make(preset="~/rig.yaml")`` meets no shell;
    taken as typed, the path named a folder ``~`` in the current one."""
    return Path(name).expanduser()


def same_preset(a: Any, b: Any) -> bool:
    """Whether two preset arguments name one preset: the same name, or one preset file however
    its path is spelt (relative to the current folder, or absolute)."""
    if is_preset_path(a) and is_preset_path(b):
        return preset_path(a).resolve() == preset_path(b).resolve()
    return a == b


def preset_digest(name: Any) -> str:
    """What identifies a preset file's content: the first 12 hex digits of its bytes' SHA-256
    (``""`` for a preset name). Its path does not: two machines' ``rig.yaml`` may hold two rigs,
    and ``rig.yaml`` and ``./rig.yaml`` one; a leaderboard's shards compare this."""
    if not is_preset_path(name):
        return ""
    import hashlib

    try:
        return hashlib.sha256(preset_path(name).read_bytes()).hexdigest()[:12]
    except OSError as err:
        raise ValueError(f"preset file {os.fspath(name)!r} cannot be read: {err}") from None


def read_preset_file(path: str | os.PathLike[str]) -> PresetFile:
    """Read and check the preset file at ``path`` (module docstring).

    The parsed file is cached by its resolved path and its text, so an env made many times
    parses it once; an edited file is parsed again (a cache on size and modification time
    missed an edit of the same size within the file system's time resolution).
    """
    p = preset_path(path)
    if not p.exists():
        raise ValueError(f"preset file {str(path)!r} does not exist (a preset is a name or a path to a .yaml file)")
    if not p.is_file():
        raise ValueError(f"preset file {str(path)!r} is not a file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"preset file {str(path)!r} cannot be read as UTF-8 text: {err}") from None
    return _read_cached(str(p.resolve()), text)


@lru_cache(maxsize=64)
def _read_cached(path: str, text: str) -> PresetFile:
    import yaml

    try:
        data = safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"preset file {path!r} is not valid YAML: {err}") from None
    return _parse(path, data)


def _parse(path: str, data: Any) -> PresetFile:
    where = f"preset file {path!r}"
    if not isinstance(data, dict):
        raise ValueError(f"{where} must hold a mapping with the keys {list(TOP_KEYS)}, got {type(data).__name__}")
    unknown = sorted(set(data) - set(TOP_KEYS), key=str)  # key=str: YAML's keys may be numbers or null
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: {list(TOP_KEYS)}")
    version = data.get("maglev_gym_preset")
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise ValueError(f"{where}: maglev_gym_preset must be {FORMAT_VERSION} (the format version), got {version!r}")
    name = data.get("name", Path(path).stem)
    source = data.get("source", "")
    for key, value in (("name", name), ("source", source)):
        if not isinstance(value, str):
            raise ValueError(f"{where}: {key} must be a string, got {value!r}")
    sections = {}
    for key in ("env", "drive", "sensor", "fit"):
        value = data.get(key) or {}
        if not isinstance(value, dict):
            raise ValueError(f"{where}: {key} must be a mapping, got {value!r}")
        sections[key] = value
    params = _plant(where, data.get("plant"), name, source)
    if sections["drive"]:
        _check_drive_agrees(where, sections["drive"], params)
    _check_sensor(where, sections["sensor"])
    return PresetFile(path=path, params=params, **sections)


#: The drive section's keys (:class:`maglev_gym.calibration.DriveMap`'s fields)
DRIVE_KEYS = ("gain", "offset", "command_range", "delay_samples", "sample_time", "knee")
#: The sensor section's keys: the gap sensor's and the current sensor's, each with its own
SENSOR_KEYS = {"gap": ("gain", "offset", "quantum", "noise_std", "range"), "current": ("quantum", "noise_std")}


def check_delay_samples(value: Any, what: str) -> int:
    """A drive delay in samples: an integer >= 0 (numpy's too; not a bool), else ``ValueError``
    naming ``what``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{what} must be an integer >= 0, got {value!r}")
    return int(value)


def _check_sensor(where: str, sensor: Mapping[str, Any]) -> None:
    """The sensor section holds only :data:`SENSOR_KEYS` (a typo would pass unseen: nothing in
    the env reads it, the calibration's users do)."""
    unknown = sorted(set(sensor) - set(SENSOR_KEYS), key=str)
    if unknown:
        raise ValueError(f"{where}: unknown sensor key(s) {unknown}; valid: {list(SENSOR_KEYS)}")
    for name, keys in SENSOR_KEYS.items():
        part = sensor.get(name) or {}  # ``gap:`` with nothing under it: YAML's null
        if not isinstance(part, dict):
            raise ValueError(f"{where}: sensor.{name} must be a mapping, got {part!r}")
        unknown = sorted(set(part) - set(keys), key=str)
        if unknown:
            raise ValueError(f"{where}: unknown sensor.{name} key(s) {unknown}; valid: {list(keys)}")


def _check_drive_agrees(where: str, drive: Mapping[str, Any], p: PlantParams) -> None:
    """The drive section's keys (:data:`DRIVE_KEYS`), and its map must be the plant's drive
    (``E = gain (c_hi - c_lo)``, ``u_offset = offset + gain c_lo``, ``u_knee = knee``, to 1e-9
    relative): a file edited on one side only is refused, whoever reads it (the env runs the
    plant's drive, the calibration's users the map)."""
    unknown = sorted(set(drive) - set(DRIVE_KEYS), key=str)
    if unknown:
        raise ValueError(f"{where}: unknown drive key(s) {unknown}; valid: {list(DRIVE_KEYS)}")
    check_delay_samples(drive.get("delay_samples", 0), f"{where}: drive.delay_samples")
    rng = drive.get("command_range")
    if not (isinstance(rng, (list, tuple)) and len(rng) == 2):
        raise ValueError(f"{where}: drive.command_range must be [lo, hi], got {rng!r}")
    gain = _number(where, "drive.gain", drive.get("gain"))
    offset = _number(where, "drive.offset", drive.get("offset"))
    lo, hi = (_number(where, "drive.command_range", c) for c in rng)
    knee = _number(where, "drive.knee", drive.get("knee", 0.0))
    # the map's own rules, so that physics.preset and gym.make refuse what calibration.load does
    check_drive_map(f"{where}: drive.", gain, (lo, hi), _number(where, "drive.sample_time", drive.get("sample_time", 0.0)),
                    knee)
    for name, mine, plant in (("E", gain * (hi - lo), float(p.E)), ("u_offset", offset + gain * lo, float(p.u_offset)),
                              ("u_knee", knee, float(p.u_knee))):
        if not math.isclose(mine, plant, rel_tol=1e-9, abs_tol=1e-12):
            raise ValueError(
                f"{where}: the drive map gives {name} = {mine!r} but plant.{name} = {plant!r}; the plant's drive must "
                "be the drive map's (E = gain * span, u_offset = offset + gain * lo, u_knee = knee)"
            )


def check_drive_map(prefix: str, gain: float, command_range: tuple[float, float], sample_time: float,
                    knee: float) -> None:
    """A command-to-volts map's rules (finite numbers already): ``gain > 0``, ``sample_time >=
    0``, ``knee >= 0``, ``command_range`` ``(lo, hi)`` with ``lo < hi``. ``ValueError`` naming the
    field after ``prefix`` (``"DriveMap."``, ``"preset file 'rig.yaml': drive."``)."""
    if not gain > 0:
        raise ValueError(f"{prefix}gain must be > 0 V per command unit, got {gain!r}")
    if not sample_time >= 0:
        raise ValueError(f"{prefix}sample_time must be >= 0 s (0: not known), got {sample_time!r}")
    if not knee >= 0:
        raise ValueError(f"{prefix}knee must be >= 0 V (0: the affine map), got {knee!r}")
    if not command_range[0] < command_range[1]:
        raise ValueError(f"{prefix}command_range must be (lo, hi) with lo < hi, got {tuple(command_range)!r}")


def _number(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where}: {key} must be a finite number, got {value!r}")
    return float(value)


#: The largest value [SI unit] a preset file's plant key may hold: well above any bench rig's
#: (a ball of kilograms, a travel of centimetres, coils of henries), far below the same value
#: written in grams, millimetres or millihenries, the unit slips a hand-written file makes.
SCALE_LIMITS = {"m": ("kg", 10.0), "z_max": ("m", 1.0), "z_nominal": ("m", 1.0), "a": ("m", 1.0),
                "x_inf": ("m", 1.0), "L_inf": ("H", 10.0), "L1": ("H", 10.0), "L0": ("H", 10.0),
                "L": ("H", 10.0), "xi": ("H m", 10.0)}


def _plant(where: str, plant: Any, name: str, source: str) -> PlantParams:
    if not isinstance(plant, dict):
        raise ValueError(f"{where}: plant must be a mapping of the plant's parameters, got {plant!r}")
    allowed = (*PLANT_NUMBERS, "unipolar", "law", "magnetics")
    unknown = sorted(set(plant) - set(allowed), key=str)
    if unknown:
        raise ValueError(f"{where}: unknown plant key(s) {unknown}; valid: {list(allowed)}")
    missing = [k for k in PLANT_REQUIRED if k not in plant]
    if missing:
        raise ValueError(f"{where}: plant is missing {missing} (required: {list(PLANT_REQUIRED)})")
    law_name = plant["law"]
    if not isinstance(law_name, str) or law_name not in LAW_CLASSES:  # a list or mapping is unhashable
        raise ValueError(f"{where}: unknown plant law {law_name!r}; valid: {list(LAW_CLASSES)}")
    cls = LAW_CLASSES[law_name]
    law_fields = [f.name for f in dataclasses.fields(cls)]
    mag = plant["magnetics"]
    if not isinstance(mag, dict) or set(mag) != set(law_fields):
        raise ValueError(f"{where}: plant magnetics of the {law_name} law must give exactly {law_fields}, got {mag!r}")
    values = {**PLANT_DEFAULTS, **{k: v for k, v in plant.items() if k not in ("law", "magnetics")}}
    numbers = {k: _number(where, f"plant.{k}", values[k]) for k in PLANT_NUMBERS}
    unipolar = values["unipolar"]
    if not isinstance(unipolar, bool):
        raise ValueError(f"{where}: plant.unipolar must be a bool (true or false), got {unipolar!r}")
    law_values = {k: _number(where, f"plant.magnetics.{k}", mag[k]) for k in law_fields}
    for key, value in [*numbers.items(), *((f"magnetics.{k}", v) for k, v in law_values.items())]:
        unit, top = SCALE_LIMITS.get(key.removeprefix("magnetics."), (None, math.inf))
        if abs(value) > top:
            raise ValueError(f"{where}: plant.{key} = {value:g} {unit} is beyond any levitation rig's "
                             f"(allowed: |value| <= {top:g} {unit}); the file is in SI units (kg, m, H): a value "
                             "in grams, millimetres or millihenries?")
    try:
        law = cls(**law_values)
        return PlantParams(name=name, magnetics=law, unipolar=unipolar, source=source, **numbers)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: {err}") from None


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars and tuples turned into YAML's plain types."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        return value.item()
    return value


def preset_file_text(
    params: PlantParams,
    *,
    env: Mapping[str, Any] | None = None,
    drive: Mapping[str, Any] | None = None,
    sensor: Mapping[str, Any] | None = None,
    fit: Mapping[str, Any] | None = None,
) -> str:
    """The YAML text of a preset file for the scalar parameter set ``params``."""
    import yaml

    if params.batch_size:
        raise ValueError("a preset file holds one plant, not a batch")
    law_name = next(n for n, c in LAW_CLASSES.items() if isinstance(params.magnetics, c))
    plant: dict[str, Any] = {k: float(getattr(params, k)) for k in PLANT_NUMBERS
                             if k not in PLANT_OPTIONAL or float(getattr(params, k)) != PLANT_DEFAULTS[k]}
    plant["unipolar"] = bool(params.unipolar)
    plant["law"] = law_name
    plant["magnetics"] = {f.name: float(getattr(params.magnetics, f.name)) for f in dataclasses.fields(params.magnetics)}
    data: dict[str, Any] = {"maglev_gym_preset": FORMAT_VERSION, "name": params.name, "source": params.source, "plant": plant}
    for key, value in (("env", env), ("drive", drive), ("sensor", sensor), ("fit", fit)):
        if value:
            data[key] = _plain(value)
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    _parse("<text>", safe_load(text))  # refuse to write what could not be read back
    return text


def write_preset_file(path: str | os.PathLike[str], params: PlantParams, **sections: Any) -> Path:
    """Write ``params`` (and the optional ``env``, ``drive``, ``sensor``, ``fit`` sections) to
    ``path`` in one step: a temporary file beside it, then a rename, so a failed write leaves
    no half-written file."""
    out = Path(path)
    if not is_preset_path(str(out)):
        raise ValueError(f"a preset file name must end in .yaml or .yml, got {str(path)!r}")
    if out.exists() and out.is_dir():
        raise ValueError(f"{str(path)!r} is a directory, not a preset file")
    text = preset_file_text(params, **sections)
    out.parent.mkdir(parents=True, exist_ok=True)  # written only once the text is whole and checked
    write_text(out, text)
    return out
