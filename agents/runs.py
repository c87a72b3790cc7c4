"""Run folders: ``<log_folder>/<algo>/<env_id>_<n>/``, what train.py writes and the leaderboard reads.

A run folder holds ``<env_id>.zip`` (the final model), ``best_model.zip`` (the periodic
evaluation's best), their ``vecnormalize.pkl`` / ``best_vecnormalize.pkl`` when normalised,
``checkpoints/``, ``args.yml`` (the command line with the seed used, the env kwargs every env
got and the wrapper chain, innermost first), ``config.yml`` (the resolved hyperparameters, zoo
format), ``progress.csv``, ``evaluations.csv``, ``training.json`` and ``evaluation.json``.

A run of rl-baselines3-zoo itself (``python -m rl_zoo3.train``) is read too: its folder holds the
models and keeps ``args.yml``, ``config.yml`` and ``vecnormalize.pkl`` one level down, in
``<env_id>_<n>/<env_id>/`` (:func:`zoo_params_folder`), its YAML written as ``OrderedDict`` objects and
``config.yml`` flat; :func:`read_run_file` gives them in this project's format (:func:`zoo_entry`).

Light on purpose (PyYAML only, no torch or SB3): the evaluation registry reads a model's
observation settings when it makes the model's entry, before anything is loaded.
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Hashable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from agents.algorithms import ALGOS

__all__ = [
    "OBSERVATION_ENV_KEYS",
    "PROVENANCE_PACKAGES",
    "Run",
    "find_runs",
    "next_run_folder",
    "observation_env_kwargs",
    "provenance",
    "replay_buffer_for",
    "run_args",
    "run_config",
    "run_files",
    "trained_preset_file",
    "run_at",
    "model_file",
    "read_run_file",
    "run_folder_of",
    "run_model_file",
    "statistics_for",
    "zoo_entry",
    "zoo_params_folder",
]

#: env keyword arguments that define what a model observes (the observation's layout, its time
#: step, the error integral's scale): train.py gives them to every env of a run, and a model's
#: evaluation entry carries them (:func:`observation_env_kwargs`), so the harness rebuilds the
#: env the model was trained on (a bipolar drive's polarity too: :func:`observation_env_kwargs`)
OBSERVATION_ENV_KEYS = ("obs_mode", "control_period", "substeps", "integral_time", "integral_band")


#: The distributions whose code computes a run's or a board's numbers besides maglev-gym's own
#: (the compiled step's numba and llvmlite, the LQR's scipy, the learner's torch and SB3): the
#: same seed and commit on other versions of these need not give the same bits.
PROVENANCE_PACKAGES = ("numpy", "numba", "llvmlite", "scipy", "gymnasium", "torch", "stable-baselines3", "sb3-contrib")


def _package_versions() -> dict[str, str | None]:
    """Python's and :data:`PROVENANCE_PACKAGES`' installed versions (``None`` for one not
    installed), read from their metadata: nothing is imported (this module stays light)."""
    import platform
    from importlib import metadata

    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in PROVENANCE_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def provenance() -> dict[str, Any]:
    """What code made a run: maglev-gym's version and, in a git checkout, its commit and
    whether the tree had changes (``None`` where git or the checkout is not there), and the
    versions of Python and of the packages that compute with it (``packages``:
    :data:`PROVENANCE_PACKAGES`), which a rerun needs as much as the commit."""
    import maglev_gym

    root = Path(maglev_gym.__file__).resolve().parents[1]
    out: dict[str, Any] = {"maglev_gym": maglev_gym.__version__, "commit": None, "uncommitted_changes": None,
                           "packages": _package_versions()}
    if not (root / ".git").exists():  # an installed copy: no checkout of its own (not an enclosing repository's)
        return out
    try:
        run = {"cwd": root, "capture_output": True, "text": True, "timeout": 10, "check": True}
        out["commit"] = subprocess.run(["git", "rev-parse", "HEAD"], **run).stdout.strip() or None
        out["uncommitted_changes"] = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], **run).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def run_file_paths(model_path: str | Path, name: str) -> list[Path]:
    """The run's files ``name`` (``args.yml``, ``config.yml``) that exist, nearest first: next to
    the model and one folder up (a checkpoint's run), or in ``model_path`` itself when it is the
    run folder; then in a zoo run's :func:`zoo_params_folder`."""
    model_path = Path(model_path)
    folders = (model_path,) if model_path.is_dir() else (model_path.parent, model_path.parent.parent)
    zoo = zoo_params_folder(model_path)
    return [folder / name for folder in (*folders, *([zoo] if zoo else [])) if (folder / name).is_file()]


def zoo_params_folder(path: str | Path) -> Path | None:
    """``<run>/<env_id>/``, where rl-baselines3-zoo keeps a run's ``args.yml``, ``config.yml`` and
    ``vecnormalize.pkl`` (its ``params_path``), for the run folder ``<run>`` = ``<env_id>_<n>`` or a
    model file in it; ``None`` where there is no such folder with a ``config.yml`` (train.py's runs)."""
    path = Path(path)
    run = path if path.is_dir() else path.parent
    m = re.match(r"^(.+)_(\d+)$", run.name)
    params = run / m.group(1) if m else None
    return params if params is not None and (params / "config.yml").is_file() else None


def _in_zoo_params_folder(file: Path) -> bool:
    return file.parent.name != "" and zoo_params_folder(file.parent.parent) == file.parent


def run_folder_of(file: str | Path) -> Path:
    """The run folder a run file (``args.yml``, ``config.yml``) belongs to: its own folder, or
    for a zoo run's, kept in its :func:`zoo_params_folder`, the one above."""
    file = Path(file)
    return file.parent.parent if _in_zoo_params_folder(file) else file.parent


#: what a run file may hold: train.py's and the zoo's are 1-2 kB of some 150 nodes, 6 levels deep.
#: A file from elsewhere past these is refused: its aliases can stand for 10^9 nodes in a kB
#: ("billion laughs"), which a repr or a copy of the value would expand, and deep nesting
#: overflows the parser's recursion
_RUN_FILE_MAX_BYTES = 256 * 1024
_RUN_FILE_MAX_NODES = 10_000  # with every alias followed
_RUN_FILE_MAX_DEPTH = 50


class _ZooLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that reads the ``OrderedDict`` the zoo dumps its ``config.yml`` and
    ``args.yml`` as (``!!python/object/apply:collections.OrderedDict``, a list of key-value
    pairs) as a dict; any other Python tag stays an error. A document past the run file limits
    (:data:`_RUN_FILE_MAX_NODES`, :data:`_RUN_FILE_MAX_DEPTH`) or one that contains itself is a
    ``yaml.YAMLError`` before anything is built."""

    _depth = 0

    def compose_node(self, parent, index):  # noqa: ANN001, ANN201 (PyYAML's signature)
        if self._depth >= _RUN_FILE_MAX_DEPTH:
            raise yaml.composer.ComposerError(None, None, f"nested deeper than {_RUN_FILE_MAX_DEPTH} levels (not a run file)",
                                              self.peek_event().start_mark)
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_document(self, node):  # noqa: ANN001, ANN201
        _check_expanded_size(node)
        return super().construct_document(node)


def _check_expanded_size(root: yaml.Node) -> None:
    """``yaml.YAMLError`` when the document ``root``, its aliases followed, has more than
    :data:`_RUN_FILE_MAX_NODES` nodes, is deeper than :data:`_RUN_FILE_MAX_DEPTH` or contains
    itself; counted once per node (an alias's node is counted where it is defined), so in time
    linear in the file."""
    size: dict[int, tuple[int, int]] = {}  # id(node) -> (nodes, levels) below and with it
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        children = ([] if isinstance(node, yaml.ScalarNode) else
                    node.value if isinstance(node, yaml.SequenceNode) else [n for pair in node.value for n in pair])
        if children_done:
            on_path.discard(id(node))
            below = [size[id(c)] for c in children]
            size[id(node)] = (1 + sum(n for n, _ in below), 1 + max((d for _, d in below), default=0))
            nodes, depth = size[id(node)]
            if nodes > _RUN_FILE_MAX_NODES or depth > _RUN_FILE_MAX_DEPTH:
                raise yaml.constructor.ConstructorError(
                    None, None, f"this node stands for {nodes} nodes, {depth} levels deep, with its aliases followed: "
                    f"more than a run file holds (at most {_RUN_FILE_MAX_NODES} nodes, {_RUN_FILE_MAX_DEPTH} levels)",
                    node.start_mark)
        elif id(node) in on_path:
            raise yaml.constructor.ConstructorError(None, None, "an alias of a node inside itself (a run file does not "
                                                    "contain itself)", node.start_mark)
        elif id(node) not in size:
            on_path.add(id(node))
            stack.append((node, True))
            stack.extend((c, False) for c in children)


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict:
    """The zoo's ``OrderedDict``: one argument, a list of ``[key, value]`` pairs (``[]``: empty)."""
    args = loader.construct_sequence(node, deep=True)  # a ConstructorError unless a list
    pairs = args[0] if len(args) == 1 else None
    if not args:
        return {}
    if not (isinstance(pairs, list) and all(isinstance(p, list) and len(p) == 2 and isinstance(p[0], Hashable)
                                            for p in pairs)):
        raise yaml.constructor.ConstructorError(
            None, None, f"an OrderedDict here must be one list of [key, value] pairs, got {args!r:.80}", node.start_mark)
    return {key: value for key, value in pairs}


_ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)


def _load_run_yaml(file: Path) -> Any:
    """``file`` parsed by :class:`_ZooLoader`, its errors' marks naming the file; ``yaml.YAMLError``
    for a file over :data:`_RUN_FILE_MAX_BYTES` too (parsing a MB takes many seconds)."""
    with open(file, encoding="utf-8") as stream:
        text = stream.read(_RUN_FILE_MAX_BYTES + 1)
    if len(text) > _RUN_FILE_MAX_BYTES:
        raise yaml.YAMLError(f"{file}: more than {_RUN_FILE_MAX_BYTES // 1024} kB (a run file has 1-2 kB)")
    loader = _ZooLoader(text)
    loader.name = str(file)  # (PyYAML names a string "<unicode string>")
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def read_run_file(file: str | Path) -> Any:
    """A run's ``args.yml`` or ``config.yml``, parsed (``{}`` when empty). A zoo run's (in its
    :func:`zoo_params_folder`) comes in train.py's format: ``config.yml`` as ``{env_id: entry}``
    with the entry translated (:func:`zoo_entry`), ``args.yml`` with train.py's ``env_id``,
    ``env_kwargs`` (the file's and the command line's) and ``wrappers``. ``yaml.YAMLError`` naming
    the file for text that is not YAML, a Python tag other than the zoo's ``OrderedDict`` or a
    file past a run file's limits (:class:`_ZooLoader`), ``ValueError`` for a zoo entry this
    project cannot rebuild."""
    file = Path(file)
    table = _load_run_yaml(file) or {}
    if not (_in_zoo_params_folder(file) and file.name in ("args.yml", "config.yml") and isinstance(table, dict)):
        return table
    env_id = file.parent.name
    config = _load_run_yaml(file.parent / "config.yml") or {}
    if not isinstance(config, dict):
        raise ValueError(f"{file.parent / 'config.yml'}: expected the zoo's mapping of hyperparameters, got {config!r:.80}")
    entry, wrappers = zoo_entry(config)
    if file.name == "config.yml":
        return {env_id: entry}
    given = table.get("env_kwargs")
    env_kwargs = {**(entry.get("env_kwargs") or {}), **(given if isinstance(given, dict) else {})}
    return {**table, "env_id": table.get("env", env_id), "env_kwargs": env_kwargs, "wrappers": list(wrappers)}


#: gymnasium's wrappers named by a zoo ``env_wrapper`` that this project's chain has an equal of
_ZOO_RESCALE, _ZOO_STACK, _ZOO_FLATTEN = ("gymnasium.wrappers.RescaleAction", "gymnasium.wrappers.FrameStackObservation",
                                          "gymnasium.wrappers.FlattenObservation")
#: zoo keys of its training alone (logging, callbacks): nothing the model sees or does
_ZOO_TRAINING_KEYS = ("callback", "monitor_kwargs")


def zoo_entry(config: dict) -> tuple[dict, tuple[str, ...]]:
    """A zoo run's ``config.yml`` (its flat entry) as a train.py entry and its wrapper chain
    (:data:`agents.wrappers.WRAPPERS`, innermost first), in the zoo's order: the ``env_wrapper`` entries
    per env, then ``VecNormalize``, then ``frame_stack`` (SB3's ``VecFrameStack``, zero padding).

    Of ``env_wrapper`` the ones ``agents/hyperparams/zoo/*.yml`` use are rebuilt:
    ``RescaleAction`` to ``[-1, 1]`` (``normalize_actions``) and ``FrameStackObservation`` followed
    by ``FlattenObservation`` (a ``frame_stack`` under ``VecNormalize``, padded as its
    ``padding_type`` says); ``ValueError`` naming any other (the model would see or do otherwise)."""
    entry = {k: v for k, v in config.items() if k not in _ZOO_TRAINING_KEYS}
    if entry.pop("vec_env_wrapper", None) is not None:
        raise ValueError(f"zoo config.yml: vec_env_wrapper {config['vec_env_wrapper']!r} cannot be rebuilt here")
    given = entry.pop("env_wrapper", None) or []
    items = []  # (name, kwargs): the zoo writes a wrapper as its name or as {name: kwargs}
    for item in given if isinstance(given, list) else [given]:
        if isinstance(item, dict) and len(item) == 1:
            [(name, kwargs)] = item.items()
            items.append((name, {} if kwargs is None else kwargs))
        else:
            items.append((item, {}))
    allowed = (f"{_ZOO_RESCALE} (min_action -1, max_action 1) and {_ZOO_STACK} (stack_size, padding_type "
               f"'reset' or 'zero') followed by {_ZOO_FLATTEN}, one frame stack in all")
    inner: list[str] = []
    i = 0
    while i < len(items):
        name, kwargs = items[i]
        if name == _ZOO_RESCALE and kwargs == {"min_action": -1.0, "max_action": 1.0}:
            entry["normalize_actions"] = True
            inner.append("normalize_actions")
        elif name == _ZOO_STACK and i + 1 < len(items) and items[i + 1][0] == _ZOO_FLATTEN \
                and set(kwargs) <= {"stack_size", "padding_type"} and kwargs.get("padding_type", "reset") in ("reset", "zero") \
                and "frame_stack" not in entry:  # (the zoo's own frame_stack, or a stack here already)
            entry["frame_stack"] = kwargs.get("stack_size")
            entry["frame_stack_padding"] = kwargs.get("padding_type", "reset")  # gymnasium's default: reset
            inner.append("frame_stack")
            i += 1
        else:
            raise ValueError(f"zoo config.yml: env_wrapper {name!r} with {kwargs!r} cannot be rebuilt here; "
                             f"the ones that can: {allowed}")
        i += 1
    outer = [name for name, on in (("normalize", entry.get("normalize") not in (None, False)),
                                   ("frame_stack", "frame_stack" in entry and "frame_stack" not in inner)) if on]
    return entry, tuple(inner + outer)


def run_files(model_path: str | Path, name: str) -> Iterator[dict | None]:
    """Each of :func:`run_file_paths`, parsed (:func:`read_run_file`): ``None`` when unparsable."""
    for candidate in run_file_paths(model_path, name):
        try:
            yield read_run_file(candidate)
        except (yaml.YAMLError, ValueError, OSError):  # (UnicodeDecodeError a ValueError)
            yield None


def run_args(model_path: str | Path) -> dict:
    """The run's ``args.yml`` (the nearest, :func:`run_file_paths`), parsed; ``{}`` without a
    readable one or when it is not a mapping."""
    args = next(run_files(model_path, "args.yml"), None)
    return args if isinstance(args, dict) else {}


def observation_format_error(model_path: str | Path, args: dict) -> str | None:
    """What is wrong with a run whose ``args.yml`` (``args``) records another observation
    format than this maglev_gym's (:data:`maglev_gym.envs.task.OBSERVATION_FORMAT`: its model
    would read the observation's slots or scales as another task's), or ``None``: the same
    format, or none recorded (a run from before it was)."""
    from maglev_gym.envs.task import OBSERVATION_FORMAT

    recorded = args.get("observation_format")
    if recorded is None or (type(recorded) is int and recorded == OBSERVATION_FORMAT):
        return None
    return (f"{model_path} was trained on observation format {recorded!r} (its args.yml), this maglev_gym observes in "
            f"format {OBSERVATION_FORMAT}: its slots or scales differ, so the model would play another task; retrain it, "
            "or play it with the maglev_gym that trained it (its training.json's code)")


def trained_preset_file(model_path: str | Path, args: dict, given: Any = None) -> str | None:
    """The preset file the run of ``model_path`` trained on, where it is now (``None``: its
    ``args`` (its ``args.yml``) record a preset name, or none). train.py records the file by its
    absolute path and its content's digest (``preset_sha256``): a run folder copied to another
    machine (or a repository moved) names a file that is no longer there, and ``given`` (a preset
    file's path) then says where it is; a file whose content is not the one the run trained on (an
    edited or recalibrated ``rig.yaml``) is another plant than the model learnt, and refused,
    unless ``given`` holds the content the run trained on (the old copy, kept elsewhere).

    Raises:
        ValueError: the recorded file is gone and ``given`` names no file, or neither the file
            nor ``given`` holds the run's content (a run recorded before the digest is not checked).
    """
    from maglev_gym.physics.preset_file import is_preset_path, preset_digest, preset_path

    recorded = (args.get("env_kwargs") or {}).get("preset") if isinstance(args.get("env_kwargs"), dict) else None
    # (as the env reads it: a "~/rig.yaml" that an rl_zoo3 run's args.yml keeps as typed is there)
    if recorded is None or not is_preset_path(recorded):
        return None
    located = str(recorded)
    if not preset_path(recorded).is_file():
        if given is None or not is_preset_path(given):  # a name (mls, ...) is not the file it trained on
            raise ValueError(f"{model_path} was trained on the preset file {located!r}, which does not exist here: "
                             "give it where it is now, --env-kwargs preset:\"'PATH/rig.yaml'\"")
        located = str(given)
    digest = args.get("preset_sha256")
    if isinstance(digest, str) and digest and preset_digest(located) != digest:
        if (located != str(given) and is_preset_path(given) and preset_path(given).is_file()
                and preset_digest(given) == digest):  # the file it trained on, kept elsewhere (a recalibration's old copy)
            return str(given)
        raise ValueError(f"{model_path} was trained on the preset file {str(recorded)!r} with content sha256 {digest} "
                         f"(its args.yml); {located!r} now holds {preset_digest(located)}: another plant than the model "
                         "learnt (an edited or recalibrated file). Put back the file it trained on (or give where it is, "
                         "--env-kwargs preset:\"'PATH/rig.yaml'\"), or train anew on this one")
    return located


def run_config(model_path: str | Path) -> dict | None:
    """The hyperparameters in the run's ``config.yml`` (its one env entry); ``None`` without one."""
    for table in run_files(model_path, "config.yml"):
        if isinstance(table, dict):
            for entry in table.values():
                if isinstance(entry, dict):
                    return entry
        return None
    return None


def observation_env_kwargs(path: str | Path) -> dict[str, Any]:
    """The :data:`OBSERVATION_ENV_KEYS` a run was trained with, from its ``args.yml`` (and the
    ``env`` section of the preset file it names, which the run's env read them from too).

    ``path``: the run folder, or a model file in it or in its ``checkpoints/`` folder. An env
    built with these gives the model the observation it was trained on
    (:func:`agents.evaluation.policies.sb3_entry` puts them on the model's entry). ``{}`` when
    ``path`` does not exist (a built-in policy's name), when there is no readable ``args.yml``
    or when it sets none of them.
    """
    path = Path(path)
    return _observation_keys(path, run_args(path)) if path.exists() else {}


def _observation_keys(model_path: str | Path, args: dict) -> dict[str, Any]:
    """The :data:`OBSERVATION_ENV_KEYS` the run's env got from its ``args`` (its ``args.yml``):
    its ``env_kwargs``' over its preset file's ``env`` section (as the env merged them: a
    ``rig.yaml``'s 10 ms ``control_period`` is the run's, though ``env_kwargs`` name only the
    file), and the drive's polarity (``drive={"bipolar": ...}``) of a run that gave its drive: a
    bipolar run's action is a duty in ``[-1, 1]`` and its observation encodes the previous one so
    (on a one-way drive the same model's actions would be clipped at 0). The drive's other
    settings are not the model's: a scenario may set them (``delay`` its delay)."""
    env_kwargs = args.get("env_kwargs")
    if not isinstance(env_kwargs, dict):
        return {}
    given = _with_preset_file_env(model_path, args, env_kwargs)
    keys = {k: given[k] for k in OBSERVATION_ENV_KEYS if k in given}
    drive = given.get("drive")
    if isinstance(drive, dict):  # a run that gave its drive: its polarity, one-way included
        keys["drive"] = {"bipolar": bool(drive.get("bipolar", False))}
    return keys


def _with_preset_file_env(model_path: str | Path, args: dict, env_kwargs: dict) -> dict[str, Any]:
    """The run's ``env_kwargs`` over the ``env`` section of the preset file it trained on, merged
    as the env merges them (:func:`maglev_gym.envs.config.with_file_defaults`): the section as
    the run read it (``args.yml``'s ``preset_env``), else (a run recorded before it) the file's
    where it is now; ``env_kwargs`` alone for a preset name, and for such an older run's file
    that is gone, unreadable or holds another content than the run's (:func:`trained_preset_file`):
    what its env got from it is not known (its name on the board says which file it trained on)."""
    from maglev_gym.envs.config import with_file_defaults

    recorded = env_kwargs.get("preset")
    if isinstance(args.get("preset_env"), dict) and recorded is not None:
        try:
            return with_file_defaults(env_kwargs, env=args["preset_env"])
        except (ValueError, TypeError):  # a hand-edited args.yml: the entry's env says what is wrong
            return env_kwargs
    try:
        located = trained_preset_file(model_path, args)
    except ValueError:
        return env_kwargs
    if located is None:
        return env_kwargs
    try:
        return with_file_defaults({**env_kwargs, "preset": located})
    except (OSError, ValueError, TypeError):  # unreadable: the entry's env says what is wrong with it
        return env_kwargs


def statistics_for(model_path: str | Path) -> Path | None:
    """The VecNormalize statistics saved with a model: ``best_vecnormalize.pkl`` for
    ``best_model.zip``, ``rl_model_vecnormalize_<k>_steps.pkl`` for a checkpoint
    ``rl_model_<k>_steps.zip``, else ``vecnormalize.pkl`` next to it or one folder up, or in a zoo
    run's :func:`zoo_params_folder`; ``None`` when there are none (the model was trained without normalisation)."""
    model_path = Path(model_path)
    folder = model_path.parent
    candidates = [folder / "best_vecnormalize.pkl"] if model_path.stem == "best_model" else []
    candidates += [*_checkpoint_file(model_path, "vecnormalize"), folder / "vecnormalize.pkl", folder.parent / "vecnormalize.pkl"]
    zoo = zoo_params_folder(model_path)
    if zoo is not None:  # the zoo keeps one, for every model of the run (its last save: the final model's)
        candidates.append(zoo / "vecnormalize.pkl")
    return next((c for c in candidates if c.is_file()), None)


def replay_buffer_for(model_path: str | Path) -> Path | None:
    """The replay buffer saved with a model (``--save-replay-buffer``):
    ``rl_model_replay_buffer_<k>_steps.pkl`` for a checkpoint ``rl_model_<k>_steps.zip``
    (SB3's ``CheckpointCallback``), else ``replay_buffer.pkl`` next to it; ``None`` when there
    is none."""
    model_path = Path(model_path)
    candidates = [*_checkpoint_file(model_path, "replay_buffer"), model_path.parent / "replay_buffer.pkl"]
    return next((c for c in candidates if c.is_file()), None)


def _checkpoint_file(model_path: Path, kind: str) -> list[Path]:
    """``[<prefix>_<kind>_<k>_steps.pkl]`` beside a checkpoint ``<prefix>_<k>_steps.zip`` (SB3's
    ``CheckpointCallback`` names what it saves with it so), ``[]`` for another model file."""
    m = re.match(r"^(.*)_(\d+)_steps$", model_path.stem)
    return [model_path.parent / f"{m.group(1)}_{kind}_{m.group(2)}_steps.pkl"] if m else []


def model_file(path: str | Path) -> Path | None:
    """The SB3 model file ``path`` names: the file itself, or by SB3's convention the path
    without ``.zip`` (``path`` + ``.zip``; not ``with_suffix``, which would cut a name's own dot:
    ``m v1.5``); ``None`` when neither is a file."""
    path = Path(path)
    return next((m for m in (path, path.with_name(path.name + ".zip")) if m.is_file()), None)


def run_model_file(folder: str | Path) -> Path:
    """The model a run folder stands for: its ``best_model.zip`` when there is one (train.py's
    final evaluation's choice), else its final ``<env_id>.zip`` (``env_id`` from its
    ``args.yml``, ``MagLev-v0`` without one); ``ValueError`` when it holds neither."""
    folder = Path(folder)
    # without args.yml, the env id its name gives (as find_runs reads it: a two-coil run's
    # MagLevTwoCoil-v0.zip), else MagLev-v0's
    recorded = run_args(folder).get("env_id")
    env_ids = [recorded] if recorded else list(dict.fromkeys(e for e in (_named_env_id(folder), "MagLev-v0") if e))
    for candidate in (folder / "best_model.zip", *(folder / f"{e}.zip" for e in env_ids)):
        if candidate.is_file():
            return candidate
    raise ValueError(f"{folder}: a folder without best_model.zip or {' or '.join(f'{e}.zip' for e in env_ids)} "
                     "(not a run folder)")


def _named_env_id(run_dir: Path) -> str | None:
    """The env id in a run folder's name, ``<env id>_<n>`` (train.py's and the zoo's); None for another name."""
    m = re.match(r"^(.+)_(\d+)$", run_dir.name)
    return m.group(1) if m else None


def next_run_folder(log_folder: str | Path, algo: str, env_id: str) -> Path:
    """Create and return ``<log_folder>/<algo>/<env_id>_<n>``, n one more than the largest there
    (the zoo's numbering); another train.py taking the same number at the same moment gets the
    next one."""
    base = Path(log_folder) / algo
    base.mkdir(parents=True, exist_ok=True)
    ids = [int(p.name[len(env_id) + 1:]) for p in base.glob(f"{env_id}_*") if p.name[len(env_id) + 1:].isdigit()]
    n = max(ids, default=0) + 1
    while True:
        folder = base / f"{env_id}_{n}"
        try:
            folder.mkdir(parents=True, exist_ok=False)
            return folder
        except FileExistsError:
            n += 1


@dataclass(frozen=True)
class Run:
    """One training run folder ``<log_folder>/<algo>/<env_id>_<n>/``."""

    name: str  # "<algo>/<env_id>_<n>", unique within a log folder
    algo: str
    env_id: str
    run_id: int
    path: str  # the run folder
    model_path: str  # the run's model: best_model.zip (periodic evaluation's choice), else <env_id>.zip
    vecnormalize_path: str | None  # statistics for model_path (None: not normalised)
    final_model_path: str | None  # <env_id>.zip, the last weights
    final_vecnormalize_path: str | None
    best_model_path: str | None
    evaluation_path: str | None  # evaluation.json written after training
    seed: int | None = None  # the run's seed (args.yml); run numbers follow start order, not seeds
    residual: str | None = None  # the base controller of a residual agent (config.yml), else None
    preset: str | None = None  # the preset it trained on (args.yml's env_kwargs), None: the env's default
    preset_sha256: str | None = None  # a preset file's content as it trained on it (args.yml), None: not recorded
    observation_env: dict = field(default_factory=dict)  # its observation_env_kwargs (args.yml's, its preset file's env)

    def as_dict(self) -> dict:
        return asdict(self)

    def __getitem__(self, key: str):  # dict-style access for callers that prefer it
        return getattr(self, key)


def find_runs(log_folder: str | Path = "logs") -> list[Run]:
    """Every run under ``log_folder`` with a model file, sorted by algo, env id and run number."""
    root = Path(log_folder)
    if not root.is_dir():
        return []
    runs = [run for algo_dir in sorted(p for p in root.iterdir() if p.is_dir() and p.name in ALGOS)
            for run in map(run_at, algo_dir.iterdir()) if run is not None]
    runs.sort(key=lambda r: (r.algo, r.env_id, r.run_id))
    return runs


def run_at(run_dir: str | Path) -> Run | None:
    """The run in the folder ``run_dir`` (``<log folder>/<algo>/<env id>_<n>``, as train.py
    makes it), or None where it is none: a folder of another name, or without a model file."""
    run_dir = Path(run_dir)
    env_id = _named_env_id(run_dir)
    if run_dir.parent.name not in ALGOS or not run_dir.is_dir() or env_id is None:
        return None
    run_id = int(run_dir.name[len(env_id) + 1:])
    final = run_dir / f"{env_id}.zip"
    best = run_dir / "best_model.zip"
    if not final.is_file() and not best.is_file():
        return None
    model = best if best.is_file() else final
    evaluation = run_dir / "evaluation.json"
    args = run_args(run_dir)
    seed = args.get("seed")
    env_kwargs = args.get("env_kwargs")
    preset = env_kwargs.get("preset") if isinstance(env_kwargs, dict) else None
    algo = run_dir.parent.name
    return Run(
        name=f"{algo}/{run_dir.name}",
        algo=algo,
        env_id=env_id,
        run_id=run_id,
        path=str(run_dir),
        model_path=str(model),
        vecnormalize_path=_str(statistics_for(model)),
        final_model_path=str(final) if final.is_file() else None,
        final_vecnormalize_path=_str(statistics_for(final)) if final.is_file() else None,
        best_model_path=str(best) if best.is_file() else None,
        evaluation_path=str(evaluation) if evaluation.is_file() else None,
        seed=seed if isinstance(seed, int) else None,
        residual=_residual_base(run_dir),
        preset=str(preset) if preset is not None else None,
        preset_sha256=args["preset_sha256"] if isinstance(args.get("preset_sha256"), str) else None,
        observation_env=_observation_keys(run_dir, args),
    )


def _str(path: Path | None) -> str | None:
    return None if path is None else str(path)


def _residual_base(run_dir: Path) -> str | None:
    """The base controller of a residual run (``residual`` in its ``config.yml``), else None;
    an unreadable entry is None too (loading the model says what is wrong with it)."""
    value = (run_config(run_dir) or {}).get("residual")
    if value is None or value is False:
        return None
    from agents.residual import parse_residual

    try:
        spec = parse_residual(value)
    except ValueError:
        return None
    return None if spec is None else spec.base
