"""A training run's YAML files (``args.yml``, ``config.yml``) and the env settings they fix.

Light on purpose (PyYAML only, no torch or SB3): the evaluation registry reads a model's
observation settings when it makes the model's entry, before anything is loaded.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["OBSERVATION_ENV_KEYS", "observation_env_kwargs", "run_files"]

#: env keyword arguments that define what a model observes (the observation's layout, its time
#: step, the error integral's scale): train.py gives them to every env of a run, and a model's
#: evaluation entry carries them (:func:`observation_env_kwargs`), so the harness rebuilds the
#: env the model was trained on
OBSERVATION_ENV_KEYS = ("obs_mode", "control_period", "substeps", "integral_time", "integral_band")


def run_files(model_path: Path, name: str) -> Iterator[dict | None]:
    """The run's YAML file ``name`` (``args.yml``, ``config.yml``) next to the model and one
    folder up (a checkpoint's run), or in ``model_path`` itself when it is the run folder, parsed,
    for each that exists: ``None`` when unparsable."""
    import yaml

    folders = (model_path,) if model_path.is_dir() else (model_path.parent, model_path.parent.parent)
    for candidate in (folder / name for folder in folders):
        if candidate.is_file():
            try:
                yield yaml.safe_load(candidate.read_text()) or {}
            except yaml.YAMLError:
                yield None


def observation_env_kwargs(path: str | Path) -> dict[str, Any]:
    """The :data:`OBSERVATION_ENV_KEYS` a run was trained with, from its ``args.yml``.

    ``path``: the run folder, or a model file in it or in its ``checkpoints/`` folder. An env
    built with these gives the model the observation it was trained on
    (:func:`agents.evaluation.policies.sb3_entry` puts them on the model's entry). ``{}`` when
    ``path`` does not exist (a built-in policy's name), when there is no readable ``args.yml``
    or when it sets none of them.
    """
    path = Path(path)
    if not path.exists():
        return {}
    args = next(run_files(path, "args.yml"), None)
    kw = args.get("env_kwargs") if isinstance(args, dict) else None
    return {k: kw[k] for k in OBSERVATION_ENV_KEYS if k in kw} if isinstance(kw, dict) else {}
