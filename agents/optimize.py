"""Hyperparameter optimisation on Optuna, rl-baselines3-zoo's way (``train.py -optimize``).

What lives here, each once:

* the search space (:func:`load_search_space`): ``agents/hyperparams/search_spaces.yml`` or
  ``--search-space FILE``, one entry per algorithm, each key a hyperparameter of the zoo entry
  with its distribution (:class:`Dimension`), checked before anything runs;
* the objective's measure (:func:`objective_suite`, :func:`score_model`): the harness's
  :func:`agents.evaluation.evaluate_entries` on a fixed, seeded set of episodes (the
  ``randomized`` scenario by default), scored by
  :func:`agents.evaluation.metrics.penalized_rms_mm` (mean RMS gap error in mm, a lost episode
  counted as half the travel, 10 mm on mls); lower is better;
* the points of a trial's training where the same measure is reported to the pruner
  (:func:`evaluation_points`; :class:`agents.callbacks.TrialEvaluation` measures and reports);
* storages (:func:`open_storage`): a SQLite file by default (``<study folder>/study.db``), any
  SQLAlchemy URL (``postgresql://user@host/db`` for many machines), or a JournalStorage file
  (a path ending in ``.log``), as the zoo reads ``--storage``;
* the samplers and pruners of the zoo's ``--sampler`` and ``--pruner``;
* the study's reports (:func:`write_reports`): the best trial as a ready zoo-format YAML
  (``best.yml``), ``best.json``, ``trials.csv`` and Optuna's own plots (optimisation history,
  parameter importances, parallel coordinates) as PNG.

Many workers (processes on one machine or many) run one study by giving the same
``--storage`` and ``--study-name``: each opens the study with ``load_if_exists``, the storage
hands every trial a unique number, and ``--max-total-trials`` caps the study's count over all
of them. The reports are written once, by the worker that finishes the study's last trial
(:func:`is_last_worker`); ``--n-trials 0`` writes them from the storage on any machine.

train.py owns the training itself: it gives :func:`run_study` the objective, which builds and
trains the trial's model with the same functions as a training run.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import socket
import sys
import tempfile
import time
import uuid
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.hyperparameters import HYPERPARAMS_DIR, Hyperparams, read_yaml_file
from maglev_gym.checks import unwritable_reason
from maglev_gym.outputs import replaced_file, write_text
from maglev_gym.yaml_io import yaml_number

__all__ = [
    "DEFAULT_SCENARIOS",
    "Dimension",
    "FORBIDDEN_KEYS",
    "PRUNERS",
    "SAMPLERS",
    "SEARCH_SPACES_FILE",
    "StudySettings",
    "check_search_space",
    "check_storage",
    "check_study_folder",
    "evaluation_points",
    "is_last_worker",
    "load_search_space",
    "make_pruner",
    "make_sampler",
    "objective_suite",
    "open_storage",
    "storage_file",
    "sqlite_url",
    "run_study",
    "score_model",
    "storage_label",
    "worker_id",
    "write_reports",
]

SEARCH_SPACES_FILE = HYPERPARAMS_DIR / "search_spaces.yml"
#: ``--sampler`` values (the zoo's names; ``qmc`` is Optuna's quasi-Monte Carlo sampler)
SAMPLERS = ("tpe", "random", "qmc")
#: ``--pruner`` values (the zoo's)
PRUNERS = ("median", "halving", "none")
#: the objective's scenarios when ``--objective-scenarios`` is not given
DEFAULT_SCENARIOS = "randomized"
#: zoo keys a search space may not sample: the budget comes from ``-n``, and the envs'
#: arguments define the task every trial is compared on
FORBIDDEN_KEYS = ("n_timesteps", "env_kwargs", "eval_env_kwargs", "policy")
_WORKER: dict[int, str] = {}
_KINDS = ("float", "int", "categorical")
#: the most grid points ``(high - low) / step`` a stepped dimension may have: finer grids are
#: below what doubles resolve, and Optuna's grid arithmetic (28-digit decimals) raises on them mid-study
MAX_GRID_POINTS = 1e15
_FINISHED = ("COMPLETE", "PRUNED", "FAIL")
_CAPPED = ("COMPLETE", "PRUNED")  # the finished trials --max-total-trials counts


def worker_id() -> str:
    """This process, as the trials it runs record it (their ``worker`` user attribute):
    ``host:pid:random``, made once per process (a forked worker gets its own)."""
    pid = os.getpid()
    if pid not in _WORKER:
        _WORKER[pid] = f"{socket.gethostname()}:{pid}:{uuid.uuid4().hex[:8]}"
    return _WORKER[pid]


# --------------------------------------------------------------------------------------
# the search space
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Dimension:
    """One hyperparameter's distribution.

    Attributes:
        name: the zoo key it sets.
        kind: ``float``, ``int`` or ``categorical``.
        low, high: the range (float, int).
        log: sample on a log scale (float, int).
        step: a grid step (float, int), or None.
        choices: the values (categorical).
        schedule: ``linear``: the value ``x`` becomes the zoo's schedule ``lin_<x>`` (float).
    """

    name: str
    kind: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: tuple = ()
    schedule: str | None = None

    def suggest(self, trial: Any) -> Any:
        """The trial's value, through Optuna's ``suggest_*`` (the zoo's value form)."""
        if self.kind == "categorical":
            return trial.suggest_categorical(self.name, list(self.choices))
        if self.kind == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high), step=int(self.step or 1), log=self.log)
        value = trial.suggest_float(self.name, self.low, self.high, step=self.step, log=self.log)
        return self.entry_value(value)

    def entry_value(self, value: Any) -> Any:
        """A sampled value as the zoo entry holds it (``lin_<x>`` for a linear schedule)."""
        return f"lin_{value:.6g}" if self.schedule == "linear" else value

    def extremes(self) -> list[Any]:
        """The values that bound the space (the range's ends, or every choice), as entry values."""
        if self.kind == "categorical":
            return list(self.choices)
        kind = int if self.kind == "int" else float
        return [self.entry_value(kind(self.low)), self.entry_value(kind(self.high))]


def _number(key: str, value: Any, integer: bool) -> float:
    """A bound written as a number, or as exponent text (``1e-5``: :func:`maglev_gym.yaml_io.yaml_number`)."""
    number = yaml_number(value)
    if not math.isfinite(number) or (integer and number != int(number)):
        raise ValueError(f"{key}: expected {'an integer' if integer else 'a finite number'}, got {value!r}")
    return int(number) if integer else number


def _dimension(key: str, name: str, spec: Any) -> Dimension:
    if not isinstance(spec, dict):
        raise ValueError(f"{key}: expected a mapping like {{type: float, low: ..., high: ...}}, got {spec!r}")
    kind = spec.get("type")
    if kind not in _KINDS:
        raise ValueError(f"{key}.type: expected one of {list(_KINDS)}, got {kind!r}")
    allowed = {"type", "choices"} if kind == "categorical" else {"type", "low", "high", "log", "step"} | (
        {"schedule"} if kind == "float" else set())
    unknown = sorted(set(spec) - allowed, key=str)  # key=str: YAML's keys may be numbers
    if unknown:
        raise ValueError(f"{key}: unknown fields {unknown} for type {kind} (allowed: {sorted(allowed)})")
    if kind == "categorical":
        choices = spec.get("choices")
        if not isinstance(choices, list) or not choices:
            raise ValueError(f"{key}.choices: expected a non-empty list, got {choices!r}")
        for c in choices:
            if not (c is None or isinstance(c, (bool, int, float, str))):
                raise ValueError(f"{key}.choices: {c!r} is not a number, text, true/false or null (Optuna's categories)")
            if isinstance(c, float) and not math.isfinite(c):
                raise ValueError(f"{key}.choices: {c!r} is not finite")
        if len(set(map(repr, choices))) != len(choices):
            raise ValueError(f"{key}.choices: {choices!r} repeats a value")
        return Dimension(name, kind, choices=tuple(choices))
    integer = kind == "int"
    for bound in ("low", "high"):
        if bound not in spec:
            raise ValueError(f"{key}: type {kind} needs {bound}")
    low, high = _number(f"{key}.low", spec["low"], integer), _number(f"{key}.high", spec["high"], integer)
    if not low < high:
        raise ValueError(f"{key}: expected low < high, got low {low!r}, high {high!r}")
    log = spec.get("log", False)
    if not isinstance(log, bool):
        raise ValueError(f"{key}.log: expected true or false, got {log!r}")
    if log and low <= 0:
        raise ValueError(f"{key}: a log scale needs low > 0, got {low!r}")
    step = spec.get("step")
    if step is not None:
        step = _number(f"{key}.step", step, integer)
        if step <= 0:
            raise ValueError(f"{key}.step: expected a number > 0, got {step!r}")
        if step > high - low:  # Optuna would narrow the range to low alone, with a warning
            raise ValueError(f"{key}.step: expected a step <= high - low = {high - low!r} (a larger one leaves low "
                             f"alone to sample), got {step!r}")
        if (high - low) / step > MAX_GRID_POINTS:
            raise ValueError(f"{key}.step: expected a step >= (high - low) / {MAX_GRID_POINTS:g} = "
                             f"{(high - low) / MAX_GRID_POINTS:g} (finer than a float resolves), got {step!r}")
        if log:
            raise ValueError(f"{key}: Optuna takes either step or log, not both")
    schedule = spec.get("schedule")
    if schedule not in (None, "linear"):
        raise ValueError(f"{key}.schedule: expected linear (the zoo's lin_<value>), got {schedule!r}")
    return Dimension(name, kind, low, high, log, step, schedule=schedule)


def load_search_space(algo: str, file: str | Path | None = None) -> dict[str, Dimension]:
    """The ``algo`` entry of the search-space file (default :data:`SEARCH_SPACES_FILE`), each
    key's distribution read and checked; ``ValueError`` naming the file, key and value."""
    path = Path(file) if file else SEARCH_SPACES_FILE
    try:
        table = read_yaml_file(path, "search-space file")
    except ValueError as exc:
        raise ValueError(f"--search-space: {exc}") from None
    if not isinstance(table, dict) or algo not in table:
        entries = ", ".join(map(str, table)) if isinstance(table, dict) and table else "none"
        raise ValueError(f"--search-space: no search space for {algo!r} in {path} (entries: {entries}); "
                         f"give --search-space FILE, a file with an entry for {algo!r} (docs/tuning.md)")
    entry = table[algo]
    if not isinstance(entry, dict) or not entry:
        raise ValueError(f"--search-space: the {algo!r} entry of {path} is not a mapping of hyperparameters")
    space = {}
    for name, spec in entry.items():
        key = f"{path.name} {algo}.{name}"
        if name in FORBIDDEN_KEYS:
            raise ValueError(f"--search-space: {key} cannot be sampled ({', '.join(FORBIDDEN_KEYS)} are fixed for "
                             "a study: the budget is -n, the envs define the task)")
        space[str(name)] = _dimension(key, str(name), spec)
    return space


def check_search_space(algo: str, space: dict[str, Dimension], entry: dict, file: str | Path | None = None) -> None:
    """Each bound of each dimension (both ends, every choice) on top of ``entry`` is a valid
    hyperparameter set (:meth:`agents.hyperparameters.Hyperparams.from_entry`); ``ValueError``
    naming the dimension and the value otherwise."""
    name = Path(file).name if file else SEARCH_SPACES_FILE.name
    for dim in space.values():
        for value in dim.extremes():
            try:
                Hyperparams.from_entry(algo, {**entry, dim.name: value})
            except ValueError as exc:
                raise ValueError(f"--search-space: {name} {algo}.{dim.name} = {value!r}: {exc}") from None


# --------------------------------------------------------------------------------------
# the objective's measure
# --------------------------------------------------------------------------------------


def objective_suite(preset: str, scenarios: str, episodes: int, env_id: str = "MagLev-v0") -> list:
    """The fixed, seeded episodes every trial is scored on: the harness's default suite for
    ``preset`` on ``env_id`` (its seeds; ``MagLevTwoCoil-v0``: the two-coil plant's), ``scenarios``
    of it, ``episodes`` each. ``ValueError`` for an unknown scenario name."""
    from agents.evaluation import default_suite, select

    return select(default_suite(preset, episodes=episodes, env_id=env_id), scenarios)


def score_model(model: Any, hyperparams: Hyperparams, wrappers: tuple[str, ...], suite: list,
                env_kwargs: dict, name: str = "trial") -> tuple[float, dict]:
    """The objective of a model in memory: :func:`agents.evaluation.evaluate_entries` on
    ``suite``, the model acting through its run's wrapper chain (:class:`agents.loading.TrainedModel`,
    with the training env's VecNormalize statistics as they are now), each scenario scored by
    :func:`~agents.evaluation.metrics.penalized_rms_mm`; returns the mean over the scenarios
    and ``{scenario: summary}``. ``RuntimeError`` when the evaluation failed."""
    from agents.evaluation import PolicyEntry, evaluate_entries
    from agents.evaluation.metrics import penalized_rms_mm
    from agents.loading import TrainedModel

    kw = {k: v for k, v in env_kwargs.items() if k != "preset"}
    with tempfile.TemporaryDirectory(prefix="maglev-trial-") as tmp:
        stats = None
        norm = model.get_vec_normalize_env()
        if norm is not None and "normalize" in wrappers:
            stats = Path(tmp) / "vecnormalize.pkl"
            norm.save(str(stats))
        trained = TrainedModel(model, hyperparams.algo, name, Path(tmp) / "model.zip", stats, hyperparams, wrappers)
        entry = PolicyEntry(name, "sb3", "the trial's model", lambda env, scenario: trained.policy(env))
        [result] = evaluate_entries([(name, entry)], suite, env_overrides=kw)
    if result.error:
        raise RuntimeError(f"the objective's evaluation failed: {result.error}")
    scores = [penalized_rms_mm(s) for s in result.summaries.values()]
    return float(np.mean(scores)), result.summaries


def evaluation_points(n_timesteps: int, n_evaluations: int) -> list[int]:
    """Step counts of the reports to the pruner: ``n_evaluations`` evenly spaced, the last at
    the end of training."""
    return [max(1, round(n_timesteps * k / n_evaluations)) for k in range(1, n_evaluations + 1)]


# --------------------------------------------------------------------------------------
# storage, sampler, pruner
# --------------------------------------------------------------------------------------


#: Windows: a symbolic link needs a privilege a student's account lacks (:func:`open_storage`)
_SYMLINKS_NEED_PRIVILEGE = sys.platform == "win32"


def _journal(url: str) -> bool:
    return url.endswith(".log") and "://" not in url


def sqlite_url(path: str | os.PathLike[str]) -> str:
    """The SQLite URL of the database file ``path``, as SQLAlchemy reads it back: the path's
    ``%`` and ``?`` escaped (SQLAlchemy percent-decodes a URL's database and ends it at a ``?``:
    ``sqlite:///runs q?1/study.db`` opened the file ``runs q``, ``50%25`` the folder ``50%``)."""
    from sqlalchemy.engine import URL

    return URL.create("sqlite", database=str(path)).render_as_string(hide_password=False)


def storage_file(url: str) -> Path | None:
    """The file a storage keeps the studies in: the journal file, or a SQLite URL's database
    (``sqlite:///FILE``, decoded as SQLAlchemy opens it); ``None`` for a server's database."""
    if _journal(url):
        return Path(url)
    if url.startswith("sqlite:///") and url[len("sqlite:///"):] not in ("", ":memory:"):
        from sqlalchemy.engine import make_url
        from sqlalchemy.exc import ArgumentError

        try:
            database = make_url(url).database
        except (ArgumentError, ValueError):  # check_storage says what is wrong with it
            database = url[len("sqlite:///"):]
        return Path(database) if database not in (None, "", ":memory:") else None
    return None


def _rdb_url(url: str) -> str:
    """``postgresql://`` (SQLAlchemy's psycopg2) as ``postgresql+psycopg://`` when only psycopg
    (version 3) is installed, the driver this package depends on."""
    for scheme in ("postgresql://", "postgres://"):
        if url.startswith(scheme):
            try:
                import psycopg2  # noqa: F401

                return url
            except ImportError:
                return "postgresql+psycopg://" + url[len(scheme):]
    return url


def storage_label(url: str) -> str:
    """``url`` without its password, for messages."""
    if _journal(url):
        return url
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # a URL SQLAlchemy cannot read (a port that is no number): its scheme kept, its user dropped
        scheme, sep, rest = url.partition("://")
        return f"{scheme}{sep}{rest.rsplit('@', 1)[-1]}" if sep else url.rsplit("@", 1)[-1]


def check_storage(url: str) -> None:
    """``--storage``: a JournalStorage path (``*.log``) under a writable folder, or a SQLAlchemy
    URL whose dialect and driver are installed. ``ValueError`` naming the value."""
    if _journal(url):
        reason = unwritable_reason(url, "file")
        if reason is not None:
            raise ValueError(f"--storage: the journal file: {reason}")
        return
    if "://" not in url:
        raise ValueError(f"--storage: expected a database URL (sqlite:///FILE.db, postgresql://USER@HOST:PORT/DB, "
                         f"mysql://...) or a journal file ending in .log, got {url!r}")
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    try:
        parsed = make_url(_rdb_url(url))
        parsed.get_dialect()
    except (ArgumentError, NoSuchModuleError, ValueError) as exc:
        raise ValueError(f"--storage: cannot read {storage_label(url)!r} as a database URL ({exc})") from None
    except ImportError as exc:
        raise ValueError(f"--storage: the database driver for {storage_label(url)!r} is not installed ({exc})") from None
    if parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:"):
        reason = unwritable_reason(parsed.database, "file")
        if reason is not None:
            raise ValueError(f"--storage: the SQLite file: {reason}")


def open_storage(url: str) -> Any:
    """The Optuna storage of ``url``: a ``JournalStorage`` on a file for a path ending in
    ``.log``, else an ``RDBStorage`` (SQLite, PostgreSQL, MySQL) with a heartbeat, so that a
    trial whose worker died is marked failed rather than left running."""
    import optuna

    file = storage_file(url)
    if file is not None:
        file.resolve().parent.mkdir(parents=True, exist_ok=True)
    if _journal(url):
        from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock

        # Optuna's default lock is a symbolic link, which Windows lets only an administrator (or
        # developer mode) make ("A required privilege is not held by the client", optuna#4298);
        # the O_EXCL lock file takes the same name, so workers of either kind exclude each other
        lock = JournalFileOpenLock(url) if _SYMLINKS_NEED_PRIVILEGE else None
        return optuna.storages.JournalStorage(JournalFileBackend(url, lock_obj=lock))
    from sqlalchemy.exc import IntegrityError, ProgrammingError

    url = _rdb_url(url)
    engine_kwargs: dict[str, Any] = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {"pool_pre_ping": True}
    if url.startswith("postgresql"):  # a host that takes the connection and never answers: an error, not a hang
        engine_kwargs["connect_args"] = {"connect_timeout": CONNECT_TIMEOUT_S}
    for attempt in range(5):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)  # the heartbeat's
                return optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs, heartbeat_interval=60,
                                                  grace_period=180)
        except (IntegrityError, ProgrammingError):
            # workers that start together on an empty database race to create Optuna's tables:
            # the one that loses finds them made a moment later
            if attempt == 4:
                raise
            time.sleep(0.5 + attempt)
    raise AssertionError("unreachable")


#: seconds a PostgreSQL storage's server has to answer a connection
CONNECT_TIMEOUT_S = 20


def make_sampler(name: str, n_startup_trials: int, seed: int) -> Any:
    """The zoo's samplers: ``tpe`` (multivariate, ``n_startup_trials`` random ones first),
    ``random``, ``qmc``. ``seed`` is mixed with this worker's id, so that workers of one study
    draw different points."""
    import optuna

    sampler_seed = int(np.random.SeedSequence([seed, *map(ord, worker_id())]).generate_state(1)[0] % (2**31 - 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if name == "random":
            return optuna.samplers.RandomSampler(seed=sampler_seed)
        if name == "qmc":
            return optuna.samplers.QMCSampler(seed=sampler_seed, warn_independent_sampling=False)
        return optuna.samplers.TPESampler(n_startup_trials=n_startup_trials, seed=sampler_seed, multivariate=True)


def make_pruner(name: str, n_startup_trials: int, n_evaluations: int) -> Any:
    """The zoo's pruners: ``median`` (after ``n_startup_trials`` trials and a third of the
    evaluations), ``halving`` (successive halving), ``none``."""
    import optuna

    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=n_startup_trials, n_warmup_steps=n_evaluations // 3)
    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=1, reduction_factor=4, min_early_stopping_rate=0)
    return optuna.pruners.NopPruner()


# --------------------------------------------------------------------------------------
# the study
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudySettings:
    """What ``-optimize`` adds to a training run's configuration (checked by train.py).

    Attributes:
        n_trials: trials this worker runs (0: none, only the reports).
        max_total_trials: the study's trials over all workers (None: no cap).
        n_jobs: trials run in parallel threads of this worker.
        sampler, pruner: :data:`SAMPLERS`, :data:`PRUNERS`.
        n_startup_trials: random trials before TPE (and trials before the median pruner acts).
        n_evaluations: reports to the pruner per trial, the last one its result.
        storage: the storage URL or journal path (the default SQLite file filled in).
        study_name: the study's name in the storage.
        study_folder: where the reports go.
        search_space: ``{key: Dimension}``.
        search_space_file: the file it came from.
        scenarios: the objective's harness scenarios.
        episodes: episodes per scenario of the objective.
        plots: write Optuna's plots.
    """

    n_trials: int
    max_total_trials: int | None
    n_jobs: int
    sampler: str
    pruner: str
    n_startup_trials: int
    n_evaluations: int
    storage: str
    study_name: str
    study_folder: Path
    search_space: dict[str, Dimension] = field(repr=False)
    search_space_file: Path
    scenarios: str
    episodes: int
    plots: bool = True

    def sample(self, trial: Any) -> dict[str, Any]:
        """The trial's hyperparameters, ``{key: value}`` in the search space's order."""
        return {name: dim.suggest(trial) for name, dim in self.search_space.items()}


def _state(trial: Any) -> str:
    return trial.state.name


def is_last_worker(study: Any, total: int | None = None) -> bool:
    """Whether this worker writes the reports: no trial of the study is still running or
    waiting, ``total`` trials have completed or been pruned where the study has that cap
    (``--max-total-trials``, which counts those:
    between two trials of another worker none runs, and that worker's next would come after
    this one's reports), and the study's last finished trial (latest completion, then highest
    number) is one of this worker's. Every worker reads the same finished study, so with a
    cap exactly one is; without one a worker that ends while another is between trials writes
    the reports of that moment, and the last one writes them again."""
    trials = study.get_trials(deepcopy=False)
    if any(_state(t) in ("RUNNING", "WAITING") for t in trials):
        return False
    finished = [t for t in trials if _state(t) in _FINISHED and t.datetime_complete is not None]
    # the cap counts what Optuna's MaxTrialsCallback counts: a failed trial is run again
    if not finished or (total is not None and sum(_state(t) in _CAPPED for t in finished) < total):
        return False
    last = max(finished, key=lambda t: (t.datetime_complete, t.number))
    return last.user_attrs.get("worker") == worker_id()


class InterruptWithoutTraceback(logging.Filter):
    """Optuna logs a trial that Ctrl-C stopped as failed, with the interrupt's traceback: its
    one line says it, the traceback (of wherever training was) is dropped."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and isinstance(record.exc_info[1], KeyboardInterrupt):
            record.exc_info, record.exc_text = None, None
        return True


#: a journal storage's trial heartbeat (Optuna's JournalStorage has none): each running trial
#: records the time in its ``heartbeat`` attribute every HEARTBEAT_S seconds, and a worker
#: joining the study fails a running trial silent for STALE_S seconds (its worker died)
HEARTBEAT_S, STALE_S = 60.0, 180.0


def fail_stale_trials(study: Any, storage: Any, now: float | None = None) -> list[int]:
    """Mark failed (in ``storage``, the study's) the running trials of a journal-storage study
    whose ``heartbeat`` (or, before the first, start time) is more than :data:`STALE_S` seconds
    old; their numbers. (An SQL storage does this itself, with Optuna's heartbeat.)"""
    import optuna

    now = time.time() if now is None else now
    failed = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        beat = t.user_attrs.get("heartbeat", t.datetime_start.timestamp() if t.datetime_start else now)
        if now - float(beat) > STALE_S:
            try:
                storage.set_trial_state_values(t._trial_id, optuna.trial.TrialState.FAIL)
            except optuna.exceptions.UpdateFinishedTrialError:
                continue  # another worker joining at the same moment failed it first
            failed.append(t.number)
    return failed


def with_heartbeat(objective: Callable[[Any], float]) -> Callable[[Any], float]:
    """``objective`` with the journal storage's heartbeat (:data:`HEARTBEAT_S`) beating while it runs."""
    import threading

    def run(trial: Any) -> float:
        stop = threading.Event()

        def beat() -> None:
            while not stop.wait(HEARTBEAT_S):
                trial.set_user_attr("heartbeat", time.time())

        trial.set_user_attr("heartbeat", time.time())
        thread = threading.Thread(target=beat, name=f"heartbeat-{trial.number}", daemon=True)
        thread.start()
        try:
            return objective(trial)
        finally:
            stop.set()
            thread.join()

    return run


def _plain(mapping: dict) -> dict:
    """``mapping`` with sorted keys as JSON reads it back; where JSON cannot hold a value, every
    value as its repr (as the settings were recorded from the first)."""
    out = {k: mapping[k] for k in sorted(mapping)}
    try:
        return json.loads(json.dumps(out))
    except (TypeError, ValueError):
        return {k: repr(v) for k, v in out.items()}


def study_compare(settings: StudySettings, n_timesteps: int, env_kwargs: dict, *, algo: str | None = None,
                  n_envs: int | None = None, base_entry: dict | None = None) -> dict[str, Any]:
    """What every trial of a study must share for their values to compare: the objective (its
    scenarios and episodes), the training budget, the env keyword arguments, the algorithm, its
    search space, the hyperparameters it does not search (the base entry), the env count and the
    evaluations per trial (the pruner compares the k-th of each trial)."""
    out: dict[str, Any] = {
        "objective": f"mean RMS gap error [mm] on {settings.scenarios} ({settings.episodes} episodes each, the "
                     "harness's seeds), a lost episode counted as half the travel (10 mm on mls); lower is better",
        "n_timesteps": int(n_timesteps), "env_kwargs": _plain(env_kwargs)}
    if algo is not None:
        out["algo"] = algo
        out["search_space"] = _plain({name: dataclasses.asdict(dim) for name, dim in settings.search_space.items()})
        out["n_evaluations"] = int(settings.n_evaluations)
    if n_envs is not None:
        out["n_envs"] = int(n_envs)
    if base_entry is not None:
        out["base_entry"] = _plain({k: v for k, v in base_entry.items()
                                    if k not in settings.search_space and k not in ("n_timesteps", "n_envs")})
    return out


def _clash(recorded: dict, compare: dict, keys: Any) -> list[str]:
    """The settings of ``keys`` where the study's ``recorded`` ones differ from this run's, as
    text (for a mapping, the entries that differ)."""
    clash = []
    for key in keys:
        if key not in recorded or key not in compare or recorded[key] == compare[key]:
            continue
        old, new = recorded[key], compare[key]
        if isinstance(old, dict) and isinstance(new, dict) and key != "env_kwargs":
            differ = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            clash.append(f"{key} other in {differ}")
        else:
            clash.append(f"{key} {old!r} (this run: {new!r})")
    return clash


def run_study(settings: StudySettings, objective: Callable[[Any], float], *, seed: int, base_entry: dict,
              env_id: str, n_timesteps: int, n_envs: int, env_kwargs: dict | None = None, algo: str | None = None,
              progress: bool = False, verbose: int = 1) -> int:
    """Open (or create) the study, run this worker's trials and, when this worker finished the
    study, write its reports. Returns the exit status (0; 1 when every trial this worker ran
    failed; 130 after Ctrl-C). ``ValueError`` for ``--n-trials 0`` on a study the storage does
    not hold, for a study that does not minimise one value, for a study folder holding another
    study's reports, and for trials of settings other than the study's (:func:`study_compare`:
    their values would not compare; with ``--n-trials 0``, another algorithm or search space)."""
    import optuna

    storage = open_storage(settings.storage)
    if settings.n_trials == 0 and settings.study_name not in {s.study_name for s in optuna.get_all_study_summaries(storage)}:
        raise ValueError(f"--n-trials 0: there is no study {settings.study_name!r} in {storage_label(settings.storage)} "
                         "to write the reports of")
    check_study_folder(settings)
    study = optuna.create_study(storage=storage, study_name=settings.study_name, direction="minimize",
                                sampler=make_sampler(settings.sampler, settings.n_startup_trials, seed),
                                pruner=make_pruner(settings.pruner, settings.n_startup_trials, settings.n_evaluations),
                                load_if_exists=True)
    if study.directions != [optuna.study.StudyDirection.MINIMIZE]:
        raise ValueError(f"study {settings.study_name!r} in {storage_label(settings.storage)} has directions "
                         f"{[d.name.lower() for d in study.directions]}: -optimize minimises one value (the harness's "
                         "error); give another --study-name")
    # a trial whose worker died is failed before the cap counts it (Optuna's SQL storages fail
    # it only inside optimize(), which a capped study that counts it as running never reaches)
    journal = _journal(settings.storage)
    if journal:
        stale = fail_stale_trials(study, storage)
    else:
        failed = {t.number for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.FAIL,))}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)
        now_failed = {t.number for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.FAIL,))}
        stale = sorted(now_failed - failed)
    if stale and verbose:
        print(f"[optimize] trials {stale} had no heartbeat for {STALE_S:g} s (their worker died): marked failed")
    compare = study_compare(settings, n_timesteps, env_kwargs or {}, algo=algo, n_envs=n_envs, base_entry=base_entry)
    recorded = study.user_attrs.get("settings")
    if recorded is None and "objective" in study.user_attrs:  # a study from before settings were recorded
        recorded = {"objective": study.user_attrs["objective"]}
    if settings.n_trials == 0 and recorded is not None:  # the reports read the study's search space and algorithm
        clash = _clash(recorded, compare, ("algo", "search_space"))
        if clash:
            raise ValueError(f"study {settings.study_name!r} in {storage_label(settings.storage)} was run with "
                             f"{'; '.join(clash)}: its reports need the study's own; give its --algo and --search-space")
    if settings.n_trials > 0:
        clash = _clash(recorded, compare, compare) if recorded is not None else []
        if clash:
            raise ValueError(f"study {settings.study_name!r} in {storage_label(settings.storage)} was run with "
                             f"{'; '.join(clash)}: this run's trials would not compare with its trials; give the same "
                             "settings, or another --study-name")
        study.set_user_attr("settings", compare)
        study.set_user_attr("objective", compare["objective"])
    elif "objective" not in study.user_attrs:  # --n-trials 0 keeps the study's own
        study.set_user_attr("objective", compare["objective"])
    if journal:
        objective = with_heartbeat(objective)
    counted = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED, optuna.trial.TrialState.RUNNING)
    callbacks = []
    n_trials = settings.n_trials
    if settings.max_total_trials is not None:
        have = len(study.get_trials(deepcopy=False, states=counted))
        n_trials = min(n_trials, max(settings.max_total_trials - have, 0))
        callbacks.append(optuna.study.MaxTrialsCallback(settings.max_total_trials, states=counted))
        if n_trials == 0 and settings.n_trials > 0 and verbose:
            print(f"[optimize] study {settings.study_name!r} already has {have} of --max-total-trials "
                  f"{settings.max_total_trials} trials: none to run")
    if verbose:
        print(f"[optimize] study {settings.study_name!r} in {storage_label(settings.storage)}: this worker "
              f"({worker_id()}) runs up to {n_trials} trials, {settings.n_jobs} at a time; objective: "
              f"{study.user_attrs['objective']}")
    interrupted = False
    before = {t.number for t in study.get_trials(deepcopy=False)}
    if n_trials > 0:
        optuna.logging.set_verbosity(optuna.logging.INFO if verbose else optuna.logging.WARNING)
        quiet = InterruptWithoutTraceback()
        handlers = logging.getLogger("optuna").handlers
        for handler in handlers:
            handler.addFilter(quiet)
        try:
            study.optimize(objective, n_trials=n_trials, n_jobs=settings.n_jobs, callbacks=callbacks,
                           show_progress_bar=progress, catch=(RuntimeError, ValueError))
        except KeyboardInterrupt:
            interrupted = True
            print("\n[optimize] interrupted")
        finally:
            for handler in handlers:
                handler.removeFilter(quiet)
    mine = [t for t in study.get_trials(deepcopy=False) if t.number not in before and t.user_attrs.get("worker") == worker_id()]
    all_failed = bool(mine) and all(_state(t) == "FAIL" for t in mine) and not interrupted
    if all_failed:
        print(f"[optimize] every trial this worker ran failed ({len(mine)}; their errors above): exit status 1")
    if settings.n_trials == 0 or is_last_worker(study, settings.max_total_trials):
        from maglev_gym.outputs import signals_deferred

        try:
            with signals_deferred():  # a Ctrl-C meanwhile waits for whole reports
                paths = write_reports(study, settings, base_entry=base_entry, env_id=env_id, seed=seed,
                                      n_timesteps=n_timesteps, n_envs=n_envs, verbose=verbose)
        except KeyboardInterrupt:
            print(f"\n[optimize] interrupted: the reports in {settings.study_folder} were written first")
            return 130
        if verbose and paths:
            print(f"[optimize] reports written to {settings.study_folder}: {', '.join(p.name for p in paths)}")
    elif verbose:
        trials = study.get_trials(deepcopy=False)
        running = sum(_state(t) in ("RUNNING", "WAITING") for t in trials)
        finished = sum(_state(t) in _CAPPED for t in trials)
        cap = settings.max_total_trials
        if not running and cap is not None and finished < cap:
            print(f"[optimize] {finished} of the study's --max-total-trials {cap} trials have finished: the worker "
                  f"that finishes the last one writes the reports (or run again with --n-trials 0)")
        elif running:
            print(f"[optimize] {running} trials of the study are still running on other workers: the worker that "
                  f"finishes the last one writes the reports (or run again with --n-trials 0)")
        else:
            print("[optimize] the study's last trial was another worker's, which wrote the reports "
                  "(--n-trials 0 writes them here)")
    return 130 if interrupted else 1 if all_failed else 0


def _same_storage(written: dict, url: str) -> bool:
    """Whether the reports' ``best.json`` (``written``) are of the storage ``url``: the same
    file for a file storage (however its path is spelled: relative or absolute), else the same
    URL."""
    ours = storage_file(url)
    if ours is None:
        return written.get("storage") == storage_label(url)
    if written.get("storage_file"):
        return Path(written["storage_file"]) == ours.resolve()
    theirs = storage_file(str(written.get("storage") or ""))  # reports from before the file was recorded
    return theirs is not None and (theirs.resolve() == ours.resolve() or theirs.name == ours.name)


def check_study_folder(settings: StudySettings) -> None:
    """Refuse a study folder whose reports are another study's (one name in two storages: the
    folder is ``<log folder>/optuna/<name>`` whatever the storage). train.py checks it before
    the storage is opened, which would make a file storage's file for nothing."""
    path = settings.study_folder / "best.json"
    try:
        written = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if not isinstance(written, dict):
        return
    own = (settings.study_name, storage_label(settings.storage))
    theirs = (written.get("study"), written.get("storage"))
    if theirs[0] != own[0] or not _same_storage(written, settings.storage):
        raise ValueError(f"{settings.study_folder} holds the reports of study {theirs[0]!r} in {theirs[1]}, not of "
                         f"{own[0]!r} in {own[1]}: give another --study-name (or --log-folder)")


# --------------------------------------------------------------------------------------
# reports
# --------------------------------------------------------------------------------------


def best_entry(base_entry: dict, params: dict, settings: StudySettings, n_timesteps: int, n_envs: int,
               env_kwargs: dict | None = None) -> dict:
    """The best trial as a zoo entry: the study's base entry with the trial's values in place
    (entry values: a linear schedule as ``lin_<x>``), the budget and env count it trained with,
    and the env keyword arguments of its command (``--env-kwargs``, over the entry's
    ``env_kwargs`` and ``eval_env_kwargs``), so that ``--hyperparams best.yml`` trains and
    evaluates on the same envs."""
    from agents.literals import dict_string

    entry = dict(base_entry)
    if env_kwargs:  # as the command's went: to every env, the training and the evaluation envs
        for key in ("env_kwargs", "eval_env_kwargs"):
            own = entry.get(key)
            own = dict_string(own, key) if isinstance(own, str) else dict(own or {})
            entry[key] = {**own, **env_kwargs}
    for name, value in params.items():
        dim = settings.search_space.get(name)
        entry[name] = dim.entry_value(value) if dim is not None and dim.kind == "float" else value
    entry["n_timesteps"] = int(n_timesteps)
    entry["n_envs"] = int(entry.get("n_envs", n_envs)) if "n_envs" in params else int(n_envs)
    return entry


def _csv_cell(value: Any) -> str:
    text = "" if value is None else str(value)
    return f'"{text.replace(chr(34), chr(34) * 2)}"' if any(c in text for c in ',"\n') else text


def write_reports(study: Any, settings: StudySettings, *, base_entry: dict, env_id: str, seed: int,
                  n_timesteps: int, n_envs: int, verbose: int = 1) -> list[Path]:
    """The study's reports in ``settings.study_folder`` (each file written whole, or not at
    all): ``best.yml`` (the best trial as a ready zoo entry, ``--hyperparams best.yml``),
    ``best.json``, ``trials.csv`` and, with ``settings.plots``, ``history.png``,
    ``importances.png`` and ``parallel_coordinates.png`` (Optuna's matplotlib plots; a plot
    that needs more finished trials is left out, saying why; an earlier write's file that this
    one leaves out is removed). Returns the files written."""
    folder = settings.study_folder
    folder.mkdir(parents=True, exist_ok=True)
    written = _write_reports(study, settings, folder, base_entry=base_entry, env_id=env_id, seed=seed,
                             n_timesteps=n_timesteps, n_envs=n_envs, verbose=verbose)
    for name in REPORT_FILES:  # an earlier write's file this one did not write (a plot left out) would be stale
        if folder / name not in written:
            (folder / name).unlink(missing_ok=True)
    return written


#: every file :func:`write_reports` may write
REPORT_FILES = ("trials.csv", "best.yml", "best.json", "history.png", "importances.png", "parallel_coordinates.png")


def _write_reports(study: Any, settings: StudySettings, folder: Path, *, base_entry: dict, env_id: str, seed: int,
                   n_timesteps: int, n_envs: int, verbose: int) -> list[Path]:
    from agents.serialization import write_json, write_yaml

    trials = study.get_trials(deepcopy=False)
    written: list[Path] = []
    rows = [["number", "state", "value", "worker", "duration_s", "last_step", "steps_trained", *settings.search_space]]
    for t in trials:
        duration = (t.datetime_complete - t.datetime_start).total_seconds() if t.datetime_complete and t.datetime_start else None
        last = max(t.intermediate_values) if t.intermediate_values else None
        rows.append([t.number, _state(t), t.value, t.user_attrs.get("worker"), duration, last,
                     t.user_attrs.get("steps_trained"), *(t.params.get(k) for k in settings.search_space)])
    write_text(folder / "trials.csv", "".join(",".join(_csv_cell(c) for c in r) + "\n" for r in rows))
    written.append(folder / "trials.csv")
    complete = [t for t in trials if _state(t) == "COMPLETE"]
    counts = {s: sum(_state(t) == s for t in trials) for s in ("COMPLETE", "PRUNED", "FAIL", "RUNNING")}
    if not complete:
        if verbose:
            print(f"[optimize] no complete trial in study {settings.study_name!r} ({counts}): no best.yml")
        return written
    best = study.best_trial
    ran = best.user_attrs.get("run", {})  # what the best trial ran with (this command's values for older studies)
    base_entry, seed = ran.get("base_entry", base_entry), ran.get("seed", seed)
    n_timesteps, n_envs = ran.get("n_timesteps", n_timesteps), ran.get("n_envs", n_envs)
    env_kwargs = study.user_attrs.get("settings", {}).get("env_kwargs", {})
    entry = best_entry(base_entry, best.params, settings, n_timesteps, n_envs, env_kwargs)
    write_yaml(folder / "best.yml", {env_id: entry})
    write_json(folder / "best.json", {
        "study": settings.study_name, "storage": storage_label(settings.storage),
        "storage_file": None if storage_file(settings.storage) is None else str(storage_file(settings.storage).resolve()),
        "trial": best.number,
        "value_mm": best.value, "objective": study.user_attrs.get("objective"), "params": best.params,
        "seed": seed, "n_timesteps": n_timesteps, "env_kwargs": env_kwargs, "summaries": best.user_attrs.get("summaries"),
        "trials": counts, "written_by": worker_id(), "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    })
    written += [folder / "best.yml", folder / "best.json"]
    if verbose:
        print(f"[optimize] best trial {best.number}: {best.value:.4f} mm ({counts['COMPLETE']} complete, "
              f"{counts['PRUNED']} pruned, {counts['FAIL']} failed); its hyperparameters: {folder / 'best.yml'}")
    if settings.plots:
        written += _plots(study, folder, verbose)
    return written


#: the objective as the plots name it (an axis of the parallel coordinates), and as the history's axis says it
OBJECTIVE_NAME = "mean RMS gap error [mm]"
OBJECTIVE_LABEL = f"{OBJECTIVE_NAME}, lower is better"
#: the longest parameter value a parallel-coordinate axis shows as it is; a longer one (a
#: ``policy_kwargs`` choice) is a key there, spelled out under the plot
LONGEST_TICK_LABEL = 24


def _plots(study: Any, folder: Path, verbose: int) -> list[Path]:
    """Optuna's optimisation history, parameter importances (PED-ANOVA: no scikit-learn
    needed) and parallel coordinates, as PNG. Optuna draws them with pyplot, on the backend in
    use (no ``Agg`` switch: a notebook's inline plots stay on), and only the figures drawn here
    are closed (a notebook's own stay open)."""
    import matplotlib.pyplot as plt
    import optuna
    from optuna.importance import PedAnovaImportanceEvaluator
    from optuna.visualization import matplotlib as ovm

    plots = {
        "history.png": lambda: ovm.plot_optimization_history(study),
        "importances.png": lambda: ovm.plot_param_importances(study, evaluator=PedAnovaImportanceEvaluator()),
        "parallel_coordinates.png": lambda: ovm.plot_parallel_coordinate(study, target_name=OBJECTIVE_NAME),
    }
    values = {t.value for t in study.get_trials(deepcopy=False) if _state(t) == "COMPLETE"}
    if len(values) == 1:  # every trial scored the same (lost every episode, say): no importance to tell
        del plots["importances.png"]
        if verbose:
            print(f"[optimize] importances.png left out: every complete trial scored {next(iter(values)):g}")
    written = []
    for name, plot in plots.items():
        before = set(plt.get_fignums())
        try:
            with warnings.catch_warnings():  # "optuna.visualization.matplotlib is experimental"; any other warning is shown
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                # (a parameter every trial drew alike: matplotlib widens its axis itself)
                warnings.filterwarnings("ignore", "Attempting to set identical low and high ylims", UserWarning)
                ax = plot()
            first = ax.flat[0] if isinstance(ax, np.ndarray) else ax
            fig = first.figure
            fig.set_size_inches(10, 6)
            rect = (0.0, 0.0, 1.0, 1.0)
            if name == "history.png":
                from matplotlib.ticker import MaxNLocator

                first.set_ylabel(f"objective: {OBJECTIVE_LABEL}")  # (target_name would be the legend's too)
                first.xaxis.set_major_locator(MaxNLocator(integer=True))  # trial numbers
            elif name == "parallel_coordinates.png":
                rect = _readable_parallel_coordinate(first)
            fig.tight_layout(rect=rect)
            with replaced_file(folder / name) as tmp:
                fig.savefig(tmp, dpi=100)
            plt.close(fig)
            written.append(folder / name)
        except (ValueError, RuntimeError, ZeroDivisionError, optuna.exceptions.OptunaError) as exc:
            for num in set(plt.get_fignums()) - before:
                plt.close(num)
            if verbose:
                print(f"[optimize] {name} left out: {' '.join(str(exc).split()) or type(exc).__name__}")
    return written


def _readable_parallel_coordinate(ax: Any) -> tuple[float, float, float, float]:
    """Optuna's parallel-coordinate plot ``ax`` made readable: the figure about an inch wide a
    parameter (its names overlapped at a fixed width), and each parameter value longer than
    :data:`LONGEST_TICK_LABEL` characters (a ``policy_kwargs`` choice: the plot shrank to a third
    of the figure beside it) shown as ``[k]`` on its axis, spelled out in a note under the plot.
    Returns the part of the figure the axes may fill (``tight_layout``'s ``rect``: the rest
    holds the note)."""
    fig = ax.figure
    names = [t.get_text() for t in ax.get_xticklabels()]  # the objective, then each parameter's axis
    notes = []
    for twin in fig.axes:  # a parameter's axis: a twin whose right spine stands at (k + 1) / n of the plot
        kind, where = twin.spines["right"].get_position() if twin is not ax else ("", 0.0)
        if kind != "axes" or len(names) < 2:
            continue
        labels = [t.get_text() for t in twin.get_yticklabels()]
        if not any(len(text) > LONGEST_TICK_LABEL for text in labels):
            continue
        param = names[round(where * (len(names) - 1))]
        keys = []
        for text in labels:
            if len(text) > LONGEST_TICK_LABEL:
                keys.append(f"[{len(notes) + 1}]")
                notes.append(f"{param} {keys[-1]}: {text}")
            else:
                keys.append(text)
        twin.set_yticks(twin.get_yticks(), keys)
    fig.set_size_inches(max(10.0, 1.0 * len(names) + 3.0), 6 + 0.15 * len(notes))
    if not notes:
        return (0.0, 0.0, 1.0, 1.0)
    fig.text(0.01, 0.01, "\n".join(notes), fontsize=8, va="bottom", ha="left", family="monospace")
    return (0.0, (0.15 * len(notes) + 0.2) / fig.get_figheight(), 1.0, 1.0)


if __name__ == "__main__":
    sys.exit("agents.optimize is the library behind train.py's tuning: run "
             "python train.py --algo ALGO -optimize (docs/tuning.md)")
