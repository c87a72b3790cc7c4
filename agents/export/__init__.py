"""Trained controllers for a rig: ONNX and dependency-free C, checked against the Python policy.

``python -m agents.export RUN_OR_MODEL --onnx OUT.onnx --c OUTDIR`` (docs/export.md). The
target is a run folder (its ``best_model.zip`` when there is one, as train.py's final
evaluation chooses, else its final model), a model file, or the baseline ``lqr`` /
``lqr-scheduled``. The controller is read off the objects the Python policy runs
(:func:`.spec.controller_spec`: the VecNormalize statistics, the frame stack, the residual's
LQR design, the actor's layers, the action mapping), written by :func:`.graph.export_onnx`
and :func:`.c_source.write_c`, and both are replayed on a recorded closed-loop run of the
Python policy (:mod:`.reference`): :func:`export` returns the largest duty differences.

>>> from agents.export import TOLERANCE, export
>>> report = export("lqr", onnx="lqr.onnx", c="lqr_c")
>>> report["onnx_max_error"] <= TOLERANCE, report["c_max_error"] <= TOLERANCE   # largest duty differences
(True, True)
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from maglev_gym.outputs import folder_made, replaced_file

from .spec import ControllerSpec, controller_spec

__all__ = ["BASELINES", "ControllerSpec", "TOLERANCE", "controller_spec", "design_env_kwargs", "export", "load_target",
           "resolve_target"]

#: the built-in controllers that export (agents.lqr)
BASELINES = ("lqr", "lqr-scheduled")
#: the largest duty difference between an export and the Python policy that passes
TOLERANCE = 1e-5


def resolve_target(target: str | Path) -> tuple[str, Path | None]:
    """``(kind, model file)``: ``(name, None)`` for a baseline (``"lqr"``, ``"lqr-scheduled"``:
    :data:`BASELINES`), else ``("model", path)`` with a run folder's ``best_model.zip`` (else
    its ``<env_id>.zip``). ``ValueError`` naming the target when it is none of these."""
    text = str(target)
    if text in BASELINES:
        return text, None
    if not text.strip():  # Path("") is ".", which was taken for a run folder
        raise ValueError(f"expected {' or '.join(BASELINES)}, a run folder or an existing .zip model file, got {text!r}")
    path = Path(text)
    if path.is_dir():
        from agents.runs import run_model_file

        return "model", run_model_file(path)
    if path.suffix == ".zip" and path.is_file():
        from agents.algorithms import model_file_algo

        model_file_algo(path)  # a readable SB3 model file, or ValueError
        return "model", path
    raise ValueError(f"{text!r} is not {' or '.join(BASELINES)}, a run folder or an existing .zip model file")


def load_target(target: str | Path, env_kwargs: dict | None = None, num_envs: int = 1) -> tuple[Any, Any, dict, str, str]:
    """``(policy, env, env_kwargs, name, source)``: the Python policy of ``target`` acting in a
    ``MagLevVectorEnv(num_envs)`` built with the run's env keyword arguments (its ``args.yml``,
    what every env of the run got) under ``env_kwargs``."""
    from maglev_gym.envs import MagLevVectorEnv

    kind, path = resolve_target(target)
    kwargs, trained = design_env_kwargs(path, env_kwargs)
    env = MagLevVectorEnv(num_envs=num_envs, **kwargs)
    if trained is not None:
        _check_model_settings(path, trained, env)
    if kind in BASELINES:
        from agents.lqr import LQRController

        return LQRController.from_env(env, scheduled=kind == "lqr-scheduled"), env, kwargs, kind, f"agents.lqr ({kind})"
    from agents.loading import load_model

    model = load_model(path)
    return model.policy(env), env, kwargs, model.name, str(path)


def design_env_kwargs(path: Path | None, env_kwargs: dict | None = None) -> tuple[dict, dict | None]:
    """``(kwargs, trained)``: the env keyword arguments the controller of the model file ``path``
    (:func:`resolve_target`'s; None for a baseline) is designed for, its run's (``args.yml``:
    what every env of the run got) with ``env_kwargs`` over them, and the run's own (None
    without them). The command checks these, not ``env_kwargs`` alone: the run's preset sets
    the travel a reference must lie in."""
    kwargs: dict = {}
    trained: dict | None = None
    if path is not None:
        from agents.algorithms import model_file_action_shape
        from agents.runs import run_args

        args = run_args(path)
        env_id = args.get("env_id", "MagLev-v0")
        if env_id == "MagLev-v0" and model_file_action_shape(path) == (2,):  # a model away from its run folder
            env_id = "MagLevTwoCoil-v0 (two duties)"
        if env_id != "MagLev-v0":  # the exports build MagLev-v0's observation and one duty
            raise ValueError(f"{path}: a model of {env_id}; the exports are for MagLev-v0 (one coil: its observation "
                             "and one duty)")
        recorded = args.get("env_kwargs")
        if isinstance(recorded, dict):  # the run's args.yml says what it trained with
            trained, kwargs = dict(recorded), dict(recorded)
            _locate_trained_preset(path, args, trained, env_kwargs or {})  # kwargs: --env-kwargs' preset replaces it below
    kwargs.update(env_kwargs or {})
    return kwargs, trained


def _locate_trained_preset(path: Path, args: dict, trained: dict, env_kwargs: dict) -> None:
    """The preset file the run trained on, where it is now, in ``trained`` (the observation
    settings are compared against it): a run copied to another machine names a file that is no
    longer there, and ``--env-kwargs preset:FILE`` says where it is; a file edited since the run
    is refused (:func:`agents.runs.trained_preset_file`)."""
    from agents.runs import trained_preset_file

    located = trained_preset_file(path, args, env_kwargs.get("preset"))
    if located is not None:
        trained["preset"] = located


def _check_model_settings(path: Path, trained: dict, env: Any) -> None:
    """Refuse env keyword arguments that change what the model at ``path`` observes or how its
    action acts (:data:`agents.runs.OBSERVATION_ENV_KEYS` and the drive's polarity) from what
    its run ``trained`` with: its exported controller would run on an observation it never saw."""
    from agents.runs import OBSERVATION_ENV_KEYS
    from maglev_gym.envs.config import make_config

    def settings(config: Any) -> dict[str, Any]:
        return {**{k: getattr(config, k) for k in OBSERVATION_ENV_KEYS}, "drive bipolar": config.drive.bipolar}

    was, now = settings(make_config(**trained)), settings(env.config)
    changed = {k: (was[k], now[k]) for k in was if was[k] != now[k]}
    if changed:
        raise ValueError(f"{path} was trained with " + ", ".join(f"{k}={a!r}" for k, (a, _) in changed.items())
                         + "; --env-kwargs gives " + ", ".join(f"{k}={b!r}" for k, (_, b) in changed.items())
                         + ": the model acts on the observation and drive it learnt (give the same, or leave them out)")


def export(target: str | Path, *, onnx: str | Path | None = None, c: str | Path | None = None,
           env_kwargs: dict | None = None, check_steps: int = 600, check_envs: int = 4, seed: int = 0,
           check_c: bool = True) -> dict[str, Any]:
    """Export ``target`` to ONNX and/or C and check both against the Python policy on
    ``check_steps`` recorded closed-loop steps of ``check_envs`` members (seeded ``seed``).

    Returns ``{"name", "spec", "onnx", "c", "steps", "onnx_max_error", "c_max_error",
    "observation_max_error", "c_check"}`` (errors as the largest absolute duty difference; the C one on
    member 0's steps; None for what was not written or checked; ``c_check``: why the C export
    was written but not compiled and checked, no C compiler on PATH, else None). ``RuntimeError`` when a
    check exceeds :data:`TOLERANCE` (nothing is written then, and files already at ``onnx``
    and ``c`` stay as they were)."""
    from .reference import record

    policy, env, kwargs, name, source = load_target(target, env_kwargs, num_envs=check_envs)
    try:
        spec = controller_spec(policy, env, name=name, source=source, env_kwargs=kwargs)
        recording = record(policy, env, check_steps, seed=seed) if check_steps > 0 else None
    finally:
        env.close()
    report: dict[str, Any] = {"name": name, "spec": spec, "onnx": None, "c": None, "steps": check_steps,
                              "onnx_max_error": None, "c_max_error": None, "observation_max_error": None, "c_check": None}
    # Written and checked in a staging folder, then moved into place: an export that was not
    # checked to the end (an error, a failed check, Ctrl-C) never reaches a rig, and an earlier
    # export at the same paths stays as it was until a new one has passed.
    staging = Path(tempfile.mkdtemp(prefix="maglev-export-"))
    try:
        staged_onnx = None if onnx is None else staging / Path(onnx).name
        staged_c = None if c is None else staging / "c"
        _write_and_check(report, spec, recording, staged_onnx, staged_c, check_c)
        moves = ([(staged_onnx, Path(onnx))] if onnx is not None else []) + (
            [(path, Path(c) / path.name) for path in report["c"]] if c is not None else [])
        placed = _put_in_place(moves)
        if onnx is not None:
            report["onnx"] = placed[0]
        if c is not None:
            report["c"] = placed[1:] if onnx is not None else placed
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return report


def _put_in_place(moves: list[tuple[Path, Path]]) -> list[Path]:
    """Move the checked files to their destinations, all or none: each is first copied beside
    its destination under a temporary name (:func:`maglev_gym.outputs.replaced_file`; the copy
    is what can fail, a full SD card, on another file system than the staging folder's), and
    only when every copy is complete are they renamed into place (a rename within a folder does
    not copy). On a failure the copies (and the folders made for them) are removed and the
    files already at the destinations stay as they were."""
    with contextlib.ExitStack() as renames:  # each copy renamed into place when all are made
        for source, dest in moves:
            # a --c folder made here goes again with its copies (a Ctrl-C during them left it empty)
            renames.enter_context(folder_made(dest.parent))
            shutil.copyfile(source, renames.enter_context(replaced_file(dest)))
    return [dest for _, dest in moves]


def _write_and_check(report: dict[str, Any], spec: Any, recording: Any, onnx: str | Path | None, c: str | Path | None,
                     check_c: bool) -> None:
    """:func:`export`'s files and their replay checks, into ``report``; ``RuntimeError`` when a
    check exceeds :data:`TOLERANCE`."""
    from .c_source import write_c
    from .graph import export_onnx
    from .reference import compile_c, compiler, replay_c, replay_onnx

    name = report["name"]
    if onnx is not None:
        report["onnx"] = export_onnx(spec, onnx)
        if recording is not None:
            report["onnx_max_error"] = float(np.max(np.abs(replay_onnx(onnx, recording) - recording.duty)))
    if c is not None:
        report["c"] = write_c(spec, c)
        if recording is not None and check_c and compiler() is None:
            report["c_check"] = "no C compiler (cc, gcc or clang) on PATH: the C export was not compiled and checked"
        elif recording is not None and check_c:
            # the library stays loaded (ctypes never unloads it), and Windows cannot delete a
            # loaded DLL: its folder is left to the temporary folder's cleaning there
            with tempfile.TemporaryDirectory(prefix="maglev-c-", ignore_cleanup_errors=True) as tmp:
                lib = compile_c(c, Path(tmp) / "libmaglev_policy.so")
                duties, built = replay_c(lib, recording, spec.constants)
            report["c_max_error"] = float(np.max(np.abs(duties - recording.duty[:, 0])))
            report["observation_max_error"] = float(np.max(np.abs(built - recording.obs[:, 0])))
    for key in ("onnx_max_error", "c_max_error", "observation_max_error"):
        if report[key] is not None and not report[key] <= TOLERANCE:
            raise RuntimeError(f"{key.replace('_', ' ')} {report[key]:.3g} exceeds {TOLERANCE:g}: the export does not "
                               f"reproduce the Python policy of {name} (nothing written)")
