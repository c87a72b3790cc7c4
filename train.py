#!/usr/bin/env python
"""Train a Stable-Baselines3 agent on MagLev-v0 (rl-baselines3-zoo style command line).

    python train.py --algo sac                       # shipped hyperparameters, then compare with lqr
    python train.py --algo ppo -n 200000 --seed 1 --n-envs 8
    python train.py --algo sac --env-kwargs preset:"'textbook'" -params learning_rate:3e-4
    python train.py --algo sac --trained-agent logs/sac/MagLev-v0_1/MagLev-v0.zip -n 20000
    python train.py --algo ppo -optimize --n-trials 20 --storage sqlite:///logs/optuna.db --study-name ppo-maglev

Read top to bottom: the command line, :class:`TrainConfig` (the command line merged with the
hyperparameter file, every value checked before an env or a model exists), then :func:`main`:
build, learn, save, evaluate. Hyperparameters come from ``agents/hyperparams/<algo>.yml``
(keyed by env id, zoo format) or ``--hyperparams FILE``; ``-params k:v`` overrides single
entries. Each run writes ``<log-folder>/<algo>/<env_id>_<n>/`` (:mod:`agents.runs`);
TensorBoard goes to ``<log-folder>/tensorboard/`` unless ``-tb`` says otherwise (``-tb ''``
turns it off). ``-optimize`` runs an Optuna study instead of one run (:func:`optimize`, each
trial built and trained by the same functions; docs/tuning.md). Results and the history of the
shipped settings: docs/experiments.md.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import difflib
import functools
import inspect
import json
import shlex
import shutil
import sys
import time
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from agents.algorithms import (
    ALGOS,
    OFF_POLICY,
    model_file_algo,
    model_file_ent_coef,
    model_file_observation_shape,
    model_file_steps,
)
from agents.cli import (
    ArgumentParser,
    DefaultsHelpFormatter,
    integer,
    positive_integer,
    thread_count,
)
from agents.hyperparameters import Hyperparams, load_entry
from agents.literals import cli_value, dict_string
from agents.optimize import DEFAULT_SCENARIOS, PRUNERS, SAMPLERS, StudySettings
from agents.runs import (
    OBSERVATION_ENV_KEYS,
    next_run_folder,
    observation_format_error,
    provenance,
    replay_buffer_for,
    run_args,
    run_config,
    statistics_for,
    trained_preset_file,
)
from agents.serialization import write_json, write_yaml
from maglev_gym.checks import user_path
from maglev_gym.outputs import (
    is_disk_error,
    is_terminal,
    json_text,
    replaced_file,
    signals_deferred,
    sigterm_as_keyboard_interrupt,
)

if TYPE_CHECKING:  # SB3 is imported when a run starts: --help and the argument checks stay quick
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

PROG = "train.py"

#: env keyword arguments a hyperparameter file's ``env_kwargs`` give every env of the run (the
#: final harness evaluation's included): what the model observes, the drive it acts through and
#: the plant it is for
RUN_ENV_KEYS = (*OBSERVATION_ENV_KEYS, "drive", "preset")

#: the periodic evaluation's seed over the run's: its env and the episodes it re-seeds before each
#: evaluation (:class:`agents.callbacks.MagLevEvalCallback`'s ``eval_seed``) draw apart from training's
EVAL_SEED_OFFSET = 10_000


# --------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------


class StoreDict(argparse.Action):
    """``k:v`` pairs -> dict, each value through :func:`agents.literals.cli_value` (Python
    literals; ``true``/``false`` are bools); a pair without ``:`` is an error."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        out = {}
        for item in values:
            if ":" not in item:
                parser.error(f"argument {option_string}: expected key:value pairs, got {item!r}")
            key, raw = (part.strip() for part in item.split(":", 1))
            if not key.isidentifier():
                parser.error(f"argument {option_string}: {key!r} is not a valid name (in {item!r})")
            try:
                out[key] = cli_value(raw)
            except ValueError as exc:
                parser.error(f"argument {option_string}: malformed value for {key!r}: {raw!r} (expected {exc})")
        setattr(namespace, self.dest, out)


_FILE_OR_POSITIVE = integer("-1 (the hyperparameter file's value) or a positive integer", lambda n: n == -1 or n > 0)
_DEFAULT_OR_POSITIVE = integer("-1 (the default) or a positive integer", lambda n: n == -1 or n > 0)
_SEED = integer("-1 (a random seed) or an integer in [0, 2**31 - 1]", lambda n: -1 <= n < 2**31)
_COUNT0 = integer("an integer >= 0", lambda n: n >= 0)
_EVAL_FREQ = integer("-1 (n_timesteps / 40), 0 (never) or a positive integer", lambda n: n >= -1)


#: The options of the hyperparameter study (``-optimize``), by destination.
OPTIMIZE_ONLY = {
    "n_trials": "--n-trials", "max_total_trials": "--max-total-trials", "n_jobs": "--n-jobs", "sampler": "--sampler",
    "pruner": "--pruner", "n_startup_trials": "--n-startup-trials", "n_evaluations": "--n-evaluations",
    "storage": "--storage", "study_name": "--study-name", "search_space": "--search-space",
    "objective_scenarios": "--objective-scenarios", "optim_plots": "--no-optim-plots",
}


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Train an SB3 agent on MagLev-v0 (rl-baselines3-zoo style).",
                       formatter_class=DefaultsHelpFormatter)
    p.add_argument("--algo", type=str.lower, required=True, choices=ALGOS, help="RL algorithm")
    p.add_argument("--env", type=str, default="MagLev-v0", help="environment id")
    p.add_argument("-n", "--n-timesteps", type=_FILE_OR_POSITIVE, default=-1,
                   help="training steps (-1: the hyperparameter file's n_timesteps)")
    p.add_argument("--seed", type=_SEED, default=-1, help="random seed (-1: a random one, recorded)")
    p.add_argument("--n-envs", type=_FILE_OR_POSITIVE, default=-1,
                   help="members of the batched training env (-1: the file's n_envs)")
    p.add_argument("--env-kwargs", type=str, nargs="+", action=StoreDict, default={},
                   help="env keyword arguments, k:v (values are Python literals; true/false are bools)")
    p.add_argument("-params", "--hyperparams-override", dest="hyperparams_override", type=str,
                   nargs="+", action=StoreDict, default={},
                   help="override hyperparameters, k:v (e.g. learning_rate:3e-4 gamma:0.99)")
    p.add_argument("--hyperparams", "-conf", "--conf-file", dest="hyperparams_file", type=user_path,
                   default=None, help="YAML hyperparameter file (default agents/hyperparams/<algo>.yml)")
    p.add_argument("-tb", "--tensorboard-log", type=user_path, default=None,
                   help="TensorBoard folder (default <log-folder>/tensorboard; '' turns it off)")
    p.add_argument("-f", "--log-folder", type=user_path, default="logs", help="where run folders go")
    p.add_argument("--eval-freq", type=_EVAL_FREQ, default=-1,
                   help="evaluate every this many steps (all members together; -1: n_timesteps / 40, "
                        "at least 1000; 0: never)")
    p.add_argument("--eval-episodes", type=positive_integer, default=20,
                   help="episodes per evaluation (the same seeded episodes every time; with -optimize, "
                        "per scenario of the objective)")
    p.add_argument("--n-eval-envs", type=positive_integer, default=20, help="members of the evaluation env")
    p.add_argument("--save-freq", type=int, default=50000,
                   help="checkpoint every this many steps (<=0: no checkpoints)")
    p.add_argument("--save-replay-buffer", action="store_true",
                   help="also save the replay buffer (off-policy), for --trained-agent")
    p.add_argument("--device", type=str, default="auto", help="torch device (auto, cpu, cuda, cuda:<n>)")
    p.add_argument("--num-threads", type=thread_count("torch's default"), default=1,
                   help="torch CPU threads (-1: torch's default); small MLPs run best on 1")
    p.add_argument("-i", "--trained-agent", type=user_path, default="",
                   help="continue training this model (.zip of the same algorithm; its statistics are restored)")
    p.add_argument("-P", "--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: when stderr is a terminal)")
    p.add_argument("--vec-env", choices=("native", "dummy"), default="native",
                   help="native: the batched env through agents.vec_env's adapter; dummy: a "
                        "DummyVecEnv of single envs (for comparison)")
    p.add_argument("--final-eval", action=argparse.BooleanOptionalAction, default=True,
                   help="after training, evaluate with the harness and compare with lqr")
    p.add_argument("--final-eval-episodes", type=positive_integer, default=None,
                   help="episodes per scenario of the final evaluation (default: the harness's)")
    p.add_argument("--eval-scenarios", type=str, default="all",
                   help="harness scenarios of the final evaluation (comma-separated, or all)")
    p.add_argument("--log-interval", type=_DEFAULT_OR_POSITIVE, default=-1, help="SB3 log interval (-1: default)")
    p.add_argument("-v", "--verbose", type=int, choices=(0, 1, 2), default=1, help="0: quiet, 1: training logs")
    o = p.add_argument_group("hyperparameter optimisation (-optimize; docs/tuning.md)")
    o.add_argument("-optimize", "--optimize-hyperparameters", dest="optimize", action="store_true",
                   help="search the hyperparameters with Optuna instead of one training run")
    o.add_argument("--n-trials", type=_COUNT0, default=500,
                   help="trials this worker runs (0: none, write the study's reports from the storage)")
    o.add_argument("--max-total-trials", type=positive_integer, default=None,
                   help="trials of the study over all workers (pruned ones included); this worker stops there")
    o.add_argument("--n-jobs", type=positive_integer, default=1, help="trials run in parallel threads of this worker")
    o.add_argument("--sampler", type=str.lower, choices=SAMPLERS, default="tpe", help="Optuna sampler")
    o.add_argument("--pruner", type=str.lower, choices=PRUNERS, default="median", help="Optuna pruner")
    o.add_argument("--n-startup-trials", type=_COUNT0, default=10,
                   help="random trials before TPE samples, and trials before the median pruner prunes")
    o.add_argument("--n-evaluations", type=positive_integer, default=4,
                   help="objective evaluations per trial (evenly spaced, the last one at the end: its value)")
    o.add_argument("--storage", type=str, default=None,
                   help="study storage: a database URL (sqlite:///FILE.db, postgresql://USER@HOST/DB) or a "
                        "JournalStorage file ending in .log (default: sqlite in the study folder)")
    o.add_argument("--study-name", type=str, default=None, help="the study's name (default <algo>-<env>); "
                   "the same name and storage resume it, and share it between workers")
    o.add_argument("--search-space", type=user_path, default=None,
                   help="search-space file (default agents/hyperparams/search_spaces.yml)")
    o.add_argument("--objective-scenarios", type=str, default=DEFAULT_SCENARIOS,
                   help="harness scenarios the objective is measured on (comma-separated, or all); "
                        "--eval-episodes episodes each")
    o.add_argument("--no-optim-plots", dest="optim_plots", action="store_false",
                   help="do not write Optuna's plots")
    return p


def fail(message: str) -> NoReturn:
    """A check failed: one line on stderr, exit status 2 (as argparse's own errors)."""
    build_parser().fail(message)


# --------------------------------------------------------------------------------------
# the run's configuration, checked
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrainConfig:
    """A training run: the command line merged with the hyperparameter file, every value checked.

    Merge rules (:meth:`from_cli`):

    - ``-n`` and ``--n-envs`` replace the file's ``n_timesteps`` and ``n_envs`` (-1: keep them).
    - ``-params k:v`` replaces single entries of the file before anything is checked.
    - The file's ``env_kwargs`` go to the training env only, its ``eval_env_kwargs`` to the
      periodic evaluation's env only; ``--env-kwargs`` goes to all envs, the final harness
      evaluation's included, and wins a clash. Keys that shape what the model observes
      (:data:`agents.runs.OBSERVATION_ENV_KEYS`), the ``drive`` (what its action does) and the
      ``preset`` (the plant the run is for) in the file's ``env_kwargs`` go to all envs as well (:data:`RUN_ENV_KEYS`; and into
      ``args.yml``, from which the harness rebuilds the run's env and the leaderboard names its
      plant); in ``eval_env_kwargs`` alone they are refused.
    """

    algo: str
    env_id: str
    hyperparams: Hyperparams  # the file's entry with -params on top, checked
    entry: dict  # that entry as written (config.yml keeps it, re-usable as --hyperparams)
    n_timesteps: int
    n_envs: int
    seed: int
    env_kwargs: dict  # every env: the file's RUN_ENV_KEYS (observation keys, drive, preset), a continued run's, --env-kwargs
    train_env_kwargs: dict
    eval_env_kwargs: dict  # the periodic evaluation's env
    log_folder: Path
    tensorboard_folder: Path | None
    eval_freq: int  # steps over all members between periodic evaluations (0: none)
    eval_episodes: int
    n_eval_envs: int
    save_freq: int
    save_replay_buffer: bool
    device: str
    num_threads: int
    trained_agent: Path | None
    progress: bool
    vec_env: str
    final_eval: bool
    final_eval_episodes: int | None
    eval_scenarios: str
    log_interval: int
    verbose: int
    command_line: dict  # the parsed options, as args.yml records them
    study: StudySettings | None = None  # -optimize: the hyperparameter search instead of one run

    @property
    def wrappers(self) -> tuple[str, ...]:
        """The training env's wrapper chain, innermost first (:func:`agents.wrappers.wrapper_order`)."""
        from agents.wrappers import wrapper_order

        return wrapper_order(self.hyperparams)

    @classmethod
    def from_cli(cls, argv: list[str] | None = None) -> TrainConfig:
        """Parse and check; a bad value exits with one line and status 2 (:func:`fail`)."""
        parser = build_parser()
        args = parser.parse_args(argv)
        if not args.optimize:
            given = [flag for dest, flag in OPTIMIZE_ONLY.items() if getattr(args, dest) != parser.get_default(dest)]
            if given:
                fail(f"{', '.join(given)}: only with -optimize (a hyperparameter study); without it they would do nothing")
        for option, file in (("--hyperparams", args.hyperparams_file), ("--search-space", args.search_space)):
            if file is not None and not file.strip():  # else read as not given: the shipped file, without a word
                fail(f"{option}: expected a YAML file, got an empty string")
        env_id = args.env
        # agents.vec_env loads SB3 and torch: imported after the parse, so --help stays quick
        from agents.vec_env import ensure_registered

        ensure_registered(env_id)
        import gymnasium as gym

        if env_id not in gym.registry:
            close = difflib.get_close_matches(env_id, list(gym.registry), n=3)
            fail(f"--env: unknown env {env_id!r}" + (f"; did you mean {', '.join(close)}?" if close else ""))
        if "/" in env_id:
            # the run's folder and files are named by the id (<algo>/<env_id>_<n>/<env_id>.zip): a
            # namespace's "/" made a folder of its own, and the final model's save failed once the
            # whole training was done
            fail(f"--env: {env_id!r} has a namespace (namespace/Name-vN): the run folder and its model file are named "
                 "by the env id, which cannot hold '/'; register the env under an id without one")
        try:
            entry = {**load_entry(args.algo, env_id, args.hyperparams_file), **args.hyperparams_override}
            hp = Hyperparams.from_entry(args.algo, entry)
        except ValueError as exc:
            fail(str(exc))
        n_timesteps = args.n_timesteps if args.n_timesteps > 0 else hp.n_timesteps
        n_envs = args.n_envs if args.n_envs > 0 else hp.n_envs
        if args.algo == "ppo" and hp.algo_kwargs.get("n_steps", 2048) * n_envs < 2:
            fail(f"n_steps x n_envs: PPO needs at least 2 transitions per rollout, got "
                 f"{hp.algo_kwargs.get('n_steps')} x {n_envs}")

        try:
            env_kwargs = {k: dict_string(v, f"--env-kwargs {k}") if isinstance(v, str) and v.startswith("dict(") else v
                          for k, v in args.env_kwargs.items()}
        except ValueError as exc:
            fail(str(exc))
        env_kwargs = {**{k: v for k, v in hp.env_kwargs.items() if k in RUN_ENV_KEYS}, **env_kwargs}
        from maglev_gym.physics.preset_file import is_preset_path, preset_path

        if is_preset_path(env_kwargs.get("preset")):  # recorded absolute: the run's export and board find it anywhere
            env_kwargs["preset"] = str(preset_path(env_kwargs["preset"]).resolve())
        if args.trained_agent:
            env_kwargs = continued_env_kwargs(Path(args.trained_agent), env_kwargs, verbose=args.verbose > 0)
        clash = {k: v for k, v in hp.eval_env_kwargs.items()
                 if k in RUN_ENV_KEYS and env_kwargs.get(k, object()) != v}
        if clash:
            fail(f"eval_env_kwargs {clash} would give the periodic evaluation another observation, drive or plant than "
                 f"training; set {sorted(clash)} in env_kwargs (all envs) instead")
        train_env_kwargs = {**hp.env_kwargs, **env_kwargs}
        eval_env_kwargs = {**hp.eval_env_kwargs, **env_kwargs}
        for what, kw in (("env kwargs", train_env_kwargs), ("eval_env_kwargs", eval_env_kwargs)):
            check_env_kwargs(env_id, kw, what)
        if env_id.startswith("MagLev"):  # the final evaluation's scenarios, even when it is off
            check_scenarios("--eval-scenarios", args.eval_scenarios, env_kwargs.get("preset", "mls"))

        trained_agent = Path(args.trained_agent) if args.trained_agent else None
        if trained_agent is not None:
            check_trained_agent(trained_agent, args.algo, env_id)
            if hp.normalize is not None and statistics_for(trained_agent) is None:
                # fresh statistics would feed the model inputs on another scale than it learnt on
                fail(f"--trained-agent {trained_agent}: this run normalises observations (normalize in the "
                     "hyperparameters), but no VecNormalize statistics (vecnormalize.pkl) lie beside the model to go on "
                     "from: copy them with it, or give -params normalize:False for a model trained without")
        # options that would do nothing here are mistakes, as -optimize's options without it are
        if args.save_replay_buffer and args.algo not in OFF_POLICY:
            fail(f"--save-replay-buffer: {args.algo} has no replay buffer (off-policy algorithms: {', '.join(OFF_POLICY)})")
        if not args.final_eval and args.final_eval_episodes is not None:
            fail("--final-eval-episodes: there is no final evaluation (--no-final-eval)")
        check_device(args.device)
        tb_root = args.tensorboard_log if args.tensorboard_log is not None else str(Path(args.log_folder) / "tensorboard")
        check_folder("--log-folder", args.log_folder)
        if tb_root:
            check_folder("--tensorboard-log", tb_root)
        seed = args.seed if args.seed >= 0 else int(np.random.default_rng().integers(2**31 - 1))
        study = study_settings(args, env_id, entry, env_kwargs) if args.optimize else None
        if study is None:
            # the run's folders go one level down, <-f>/<algo>/ and <-tb>/<algo>/: a file of that
            # name there failed with a traceback once the envs and the model were built
            check_folder("--log-folder", str(Path(args.log_folder) / args.algo))
            if tb_root:
                check_folder("--tensorboard-log", str(Path(tb_root) / args.algo))
        if study is not None and study.n_evaluations > n_timesteps // n_envs:
            # each report is an evaluation after a vector step: more reports than steps repeat the same point
            fail(f"--n-evaluations: {study.n_evaluations} reports per trial need at least that many vector steps; "
                 f"-n {n_timesteps} with {n_envs} envs makes {n_timesteps // n_envs}")
        try:
            check_train_freq(hp.algo_kwargs, n_envs)
        except ValueError as exc:
            fail(str(exc))
        if args.algo in OFF_POLICY and not (study is not None and study.n_trials == 0):  # n_trials 0: reports only
            check_learning_starts(args.algo, hp, n_timesteps, n_envs,
                                  model_file_steps(trained_agent) if trained_agent is not None else 0, study)
        args.env_kwargs = env_kwargs  # args.yml records these: --env-kwargs with the file's and a continued run's keys
        return cls(
            algo=args.algo, env_id=env_id, hyperparams=hp, entry=entry, n_timesteps=n_timesteps, n_envs=n_envs,
            seed=seed, env_kwargs=env_kwargs, train_env_kwargs=train_env_kwargs, eval_env_kwargs=eval_env_kwargs,
            log_folder=Path(args.log_folder), tensorboard_folder=Path(tb_root) if tb_root else None,
            eval_freq=args.eval_freq if args.eval_freq >= 0 else max(n_timesteps // 40, 1000),
            eval_episodes=args.eval_episodes, n_eval_envs=args.n_eval_envs, save_freq=args.save_freq,
            save_replay_buffer=args.save_replay_buffer, device=args.device, num_threads=args.num_threads,
            trained_agent=trained_agent,
            progress=args.progress if args.progress is not None else is_terminal(sys.stderr),
            vec_env=args.vec_env, final_eval=args.final_eval, final_eval_episodes=args.final_eval_episodes,
            eval_scenarios=args.eval_scenarios, log_interval=args.log_interval, verbose=args.verbose,
            command_line=vars(args), study=study,
        )

    def args_record(self, run_dir: Path) -> dict:
        """``args.yml``: the command line, with the values actually used, the wrapper chain and
        the observation's format (:func:`agents.runs.observation_format_error`)."""
        from maglev_gym.envs.task import OBSERVATION_FORMAT
        from maglev_gym.outputs import plain
        from maglev_gym.physics.preset_file import preset_digest, read_preset_file

        # a preset file by its content too: the path alone re-reads an edited file as the run's plant
        digest = preset_digest(self.env_kwargs.get("preset"))
        # and its env section as the run's envs read it: the settings it gave them (a control
        # period) stay known where the file is gone (agents.runs.observation_env_kwargs)
        file_env = {"preset_env": plain(dict(read_preset_file(self.env_kwargs["preset"]).env))} if digest else {}
        return {**self.command_line, "seed": self.seed, "n_timesteps": self.n_timesteps, "n_envs": self.n_envs,
                "env_id": self.env_id, "run_folder": str(run_dir), "wrappers": list(self.wrappers),
                "observation_format": OBSERVATION_FORMAT, **({"preset_sha256": digest} if digest else {}), **file_env}

    def config_record(self) -> dict:
        """``config.yml``: the hyperparameter entry used, in the file's own format. A continued
        model keeps its network (:func:`build_model` applies no ``policy_kwargs``): its run's
        ``policy_kwargs`` are recorded (none there: SB3's network), so that the file re-used as
        ``--hyperparams`` builds that network; a model without a ``config.yml`` keeps this run's."""
        entry = dict(self.entry)
        saved = run_config(self.trained_agent) if self.trained_agent is not None else None
        if saved is not None:
            entry.pop("policy_kwargs", None)
            if "policy_kwargs" in saved:
                entry["policy_kwargs"] = saved["policy_kwargs"]
        return {self.env_id: {**entry, "n_timesteps": self.n_timesteps, "n_envs": self.n_envs}}


def study_settings(args: argparse.Namespace, env_id: str, entry: dict, env_kwargs: dict) -> StudySettings:
    """``-optimize``'s options, checked: the study's name and folder, the storage, the search
    space (each bound a valid hyperparameter on top of the entry) and the objective's scenarios."""
    from agents.optimize import (
        SEARCH_SPACES_FILE,
        check_search_space,
        check_storage,
        check_study_folder,
        load_search_space,
        sqlite_url,
        storage_file,
        storage_label,
    )
    from maglev_gym.checks import NAME_MAX

    if args.trained_agent:
        fail("-optimize: --trained-agent cannot be combined with it (every trial trains a new model)")
    name = args.study_name if args.study_name is not None else f"{args.algo}-{env_id}"
    if not name or not all(c.isalnum() or c in "._-" for c in name) or name.startswith("."):
        fail(f"--study-name: expected letters, digits, '.', '_' or '-' (it names the study folder), got {name!r}")
    if len(name.encode("utf-8")) > NAME_MAX:  # else the folder's mkdir failed after the trials ran
        fail(f"--study-name: expected at most {NAME_MAX} bytes (it names the study folder), got "
             f"{len(name.encode('utf-8'))}: {name[:40]!r}...")
    folder = Path(args.log_folder) / "optuna" / name
    check_folder("--log-folder", str(folder))
    storage = args.storage if args.storage is not None else sqlite_url(folder / "study.db")
    file = storage_file(storage)
    if args.n_trials == 0 and file is not None and not file.is_file():
        # checked before the storage is opened, which would create the file and its folders
        fail(f"--n-trials 0: there is no study {name!r} in {storage_label(storage)} to write the reports of (no such file)")
    try:
        check_storage(storage)
        space = load_search_space(args.algo, args.search_space)
        check_search_space(args.algo, space, entry, args.search_space)
    except ValueError as exc:
        fail(str(exc))
    if env_id.startswith("MagLev"):
        check_scenarios("--objective-scenarios", args.objective_scenarios, env_kwargs.get("preset", "mls"))
    else:
        fail(f"-optimize: the objective is the MagLev harness's score; {env_id} is not a MagLev env")
    settings = StudySettings(
        n_trials=args.n_trials, max_total_trials=args.max_total_trials, n_jobs=args.n_jobs, sampler=args.sampler,
        pruner=args.pruner, n_startup_trials=args.n_startup_trials, n_evaluations=args.n_evaluations,
        storage=storage, study_name=name, study_folder=folder, search_space=space,
        search_space_file=Path(args.search_space) if args.search_space else SEARCH_SPACES_FILE,
        scenarios=args.objective_scenarios, episodes=args.eval_episodes, plots=args.optim_plots)
    try:  # here, before the storage is opened: opening a file storage makes its file
        check_study_folder(settings)
    except ValueError as exc:
        fail(str(exc))
    return settings


def check_scenarios(option: str, names: str, preset: str) -> None:
    """``names`` name scenarios of the harness's default suite for ``preset`` (or ``all``);
    an empty value, which the harness's ``select`` reads as all, is refused: on the command
    line it is a slip (and a study would record no scenario)."""
    from agents.evaluation import default_suite, select

    if not names.strip():
        fail(f"{option}: expected scenario names (comma-separated) or 'all', got {names!r}")
    try:
        select(default_suite(preset), names)
    except ValueError as exc:
        fail(f"{option}: {exc}")


def check_env_kwargs(env_id: str, kwargs: dict, what: str) -> None:
    """MagLev ids: the env's own validation (``maglev_gym.envs.make_config``, or
    ``make_two_coil_config`` for ``MagLevTwoCoil-v0``: its presets and plants; neither builds an
    env) and the type of each value its config fields declare (a bool field takes a bool, not
    the text ``'false'``). Other ids are checked when their env is made."""
    if not env_id.startswith("MagLev"):
        return
    from maglev_gym.envs import MagLevConfig, make_config
    from maglev_gym.envs.config import make_two_coil_config

    mismatch = _type_mismatch(MagLevConfig, kwargs)
    if mismatch:
        fail(f"{what}: {mismatch}")
    make = make_two_coil_config if env_id == "MagLevTwoCoil-v0" else make_config
    try:
        make(**{k: dict(v) if isinstance(v, dict) else v for k, v in kwargs.items()})
    except (TypeError, ValueError) as exc:
        fail(f"{what} {kwargs}: {exc}")


_SIMPLE = {bool: "true or false", int: "an integer", float: "a number", str: "text", type(None): "null"}


def _type_mismatch(config_class: type, values: dict, prefix: str = "") -> str | None:
    """The first value of ``values`` whose type is not its field's in ``config_class``."""
    hints = typing.get_type_hints(config_class)
    for key, value in values.items():
        if key not in hints:
            continue  # an unknown name: the env's own check lists the valid ones
        options = typing.get_args(hints[key]) or (hints[key],)
        sub = next((t for t in options if dataclasses.is_dataclass(t)), None)
        if sub is not None and isinstance(value, dict):
            found = _type_mismatch(sub, value, f"{prefix}{key}.")
            if found:
                return found
            continue
        simple = [t for t in options if t in _SIMPLE]
        if simple and len(simple) == len(options) and not any(_has_type(value, t) for t in simple):
            return f"{prefix}{key}: expected {' or '.join(_SIMPLE[t] for t in simple)}, got {value!r}"
    return None


def _has_type(value: Any, kind: type) -> bool:
    """Whether ``value`` fits a config field of the simple type ``kind`` as the env reads it: a
    bool only a bool field (``True`` is an ``int`` to ``isinstance``), an int a float field too."""
    if kind is bool or isinstance(value, bool):
        return kind is bool and isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float))
    return isinstance(value, kind)


def continued_env_kwargs(path: Path, env_kwargs: dict, verbose: bool = True) -> dict:
    """``env_kwargs`` of a run that continues the model at ``path`` (``--trained-agent``): the
    settings its run trained with that shape what it observes and the plant
    (:data:`RUN_ENV_KEYS`, from its ``args.yml``) carried over where this run gives none (said
    on stdout); another value for one of them is refused: the model would continue on another
    task without a word."""
    from maglev_gym.envs.config import MagLevConfig
    from maglev_gym.envs.config import sub_config as config_sub
    from maglev_gym.physics.preset_file import same_preset

    args = run_args(path)
    saved = {k: v for k, v in (args.get("env_kwargs") or {}).items() if k in RUN_ENV_KEYS}
    try:  # its preset file where it is now (given, where the recorded one is gone), with the content it trained on
        located = trained_preset_file(path, args, env_kwargs.get("preset"))
    except ValueError as exc:
        fail(f"--trained-agent: {exc}")
    if located is not None:
        saved["preset"] = located
    # what the run trained with: its args.yml's values, else the env's defaults
    defaults = {f.name: None if f.name == "drive" else f.default for f in dataclasses.fields(MagLevConfig)
                if f.name in RUN_ENV_KEYS}
    trained = {**defaults, **saved}

    def same(key: str, a: Any, b: Any) -> bool:
        if key == "drive":  # a dict of some fields, or the default: the settings they make
            try:
                return config_sub("drive", a) == config_sub("drive", b)
            except (TypeError, ValueError) as exc:
                fail(f"drive: {exc}")
        return same_preset(a, b) if key == "preset" else a == b

    changed = {k: (trained[k], env_kwargs[k]) for k in trained if k in env_kwargs and not same(k, trained[k], env_kwargs[k])}
    if changed:
        fail(f"--trained-agent {path} was trained with " + ", ".join(f"{k}={a!r}" for k, (a, _) in changed.items())
             + "; this run gives " + ", ".join(f"{k}={b!r}" for k, (_, b) in changed.items())
             + ": a model continues on the observation and plant it learnt (give the same, or leave them out)")
    carried = {k: v for k, v in saved.items() if k not in env_kwargs}
    if carried and verbose:
        print("[train.py] --trained-agent: its run's " + ", ".join(f"{k}={v!r}" for k, v in carried.items())
              + " carried over")
    return {**carried, **env_kwargs}


def check_trained_agent(path: Path, algo: str, env_id: str | None = None) -> None:
    """``--trained-agent``: an existing, readable SB3 model file of ``algo`` (TD3 and DDPG share one)
    trained on ``env_id`` where its run's ``args.yml`` says (a ``MagLevTwoCoil-v0`` model
    continued on the default ``MagLev-v0`` failed later on the observation's shapes alone)."""
    if path.suffix != ".zip" or not path.is_file():
        fail(f"--trained-agent: expected an existing .zip model file, got {str(path)!r}")
    recorded = run_args(path)
    mismatch = observation_format_error(path, recorded)
    if mismatch is not None:
        fail(f"--trained-agent: {mismatch}")
    trained_on = recorded.get("env_id")
    if env_id is not None and isinstance(trained_on, str) and trained_on != env_id:
        fail(f"--trained-agent: {path} was trained on {trained_on}, not {env_id} (continue it with --env {trained_on})")
    try:
        found = model_file_algo(path)
    except ValueError as exc:
        fail(f"--trained-agent: {exc}")
    family = {"ddpg": "td3"}
    if family.get(found, found) != family.get(algo, algo):
        fail(f"--trained-agent: {path} holds a {found} model, not {algo} (continue it with --algo {found})")


def check_learning_starts(algo: str, hp: Hyperparams, n_timesteps: int, n_envs: int, start_steps: int,
                          study: StudySettings | None = None) -> None:
    """An off-policy run passes ``learning_starts``: SB3 updates the network only once the
    model's step count (a continued model's included) exceeds it, and a run that ends before
    saves, evaluates and ranks the network it was built with (a study's trials all score their
    first network). With ``-optimize``, every ``learning_starts`` the search space can sample."""
    from agents.algorithms import get_algo_class

    default = inspect.signature(get_algo_class(algo).__init__).parameters["learning_starts"].default
    first, what, smaller = hp.algo_kwargs.get("learning_starts", default), "learning_starts", "-params learning_starts:<smaller>"
    dim = study.search_space.get("learning_starts") if study is not None else None
    if dim is not None:  # the sampled value replaces the entry's
        first = max(dim.extremes())
        what = f"--search-space {study.search_space_file.name} {algo}.learning_starts up to"
        smaller = "a search space with smaller learning_starts (--search-space FILE)"
    # SB3 collects train_freq vector steps (n_envs transitions each) between its checks, until -n is reached
    freq = hp.algo_kwargs.get("train_freq", 1)
    chunk = n_envs * (freq[0] if isinstance(freq, tuple) and freq[1] == "step" else freq if isinstance(freq, int) else 1)
    last = start_steps + -(-n_timesteps // chunk) * chunk
    if last <= first:
        ran = f"the model's {start_steps} steps plus -n {n_timesteps}" if start_steps else f"-n {n_timesteps}"
        outcome = "a trial would score" if study is not None else "the run would save"
        fail(f"{what} {first}: the run ends at step {last} ({ran}), so {algo} never updates its network (SB3 trains "
             f"after step {first}) and {outcome} the one it was built with; give -n above "
             f"{first - start_steps} or {smaller}")


def check_train_freq(algo_kwargs: dict, n_envs: int) -> None:
    """A ``train_freq`` in episodes, ``(n, "episode")``, with one env: SB3 counts episodes only
    there (with more it raised after the envs were built)."""
    train_freq = algo_kwargs.get("train_freq")
    if isinstance(train_freq, (tuple, list)) and len(train_freq) == 2 and train_freq[1] == "episode" and n_envs > 1:
        raise ValueError(f"train_freq {tuple(train_freq)} counts episodes, which SB3 does with one env only; "
                         f"got n_envs {n_envs} (give --n-envs 1, or train_freq in steps)")


def check_device(device: str) -> None:
    """``--device``: ``auto`` (CUDA where torch has it, else the CPU), ``cpu``, or a CUDA device
    that torch can see (SB3 would fall back to the CPU silently and the run record a device it
    did not use)."""
    if device == "auto":
        return
    import torch as th

    try:
        dev = th.device(device)
    except (RuntimeError, TypeError, ValueError):
        dev = None
    if dev is None or dev.type not in ("cpu", "cuda"):
        fail(f"--device: expected auto, cpu, cuda or cuda:<n>, got {device!r}")
    if dev.type == "cuda" and not th.cuda.is_available():
        fail(f"--device: {device!r}, but torch sees no CUDA device here (a CPU build, or no GPU); use auto or cpu")
    if dev.type == "cuda" and dev.index is not None and dev.index >= th.cuda.device_count():
        fail(f"--device: {device!r}, but torch sees {th.cuda.device_count()} CUDA device(s)")


def check_folder(option: str, folder: str) -> None:
    """A folder that is one, or can be made (:func:`maglev_gym.checks.unwritable_reason`)."""
    from maglev_gym.checks import unwritable_reason

    reason = unwritable_reason(folder, "folder")
    if reason is not None:
        fail(f"{option}: {reason}")


# --------------------------------------------------------------------------------------
# build: envs, model, logger, callbacks
# --------------------------------------------------------------------------------------


def make_train_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict, vec_env: str = "native") -> VecEnv:
    """A VecEnv: the native batched env through the adapter, or a DummyVecEnv of single envs."""
    if vec_env == "native":
        from agents.vec_env import make_vec_env_for_sb3

        return make_vec_env_for_sb3(env_id, n_envs, seed=seed, env_kwargs=env_kwargs)
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    spec = gym.spec(env_id)
    if "max_episode_steps" in env_kwargs and str(spec.entry_point).startswith("maglev_gym."):
        # the env's own horizon, as the native path's env class takes it: gymnasium.make would
        # keep it for a TimeLimit of its own, above an env that still truncates at its
        # episode_seconds (a longer limit trained 1500-step episodes, evaluated on longer ones)
        kwargs = {"render_mode": "rgb_array", **env_kwargs}  # SB3's default for an env id, as below
        spec = dataclasses.replace(spec, kwargs={**spec.kwargs, "max_episode_steps": kwargs.pop("max_episode_steps")})
        return make_vec_env(functools.partial(gym.make, spec), n_envs=n_envs, seed=seed, env_kwargs=kwargs)
    return make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)


def build_envs(config: TrainConfig) -> tuple[VecEnv, VecEnv]:
    """The training env and the periodic evaluation's env, inside the run's wrappers; a resumed
    run goes on from its model's VecNormalize statistics."""
    from agents.wrappers import wrap

    hp, order = config.hyperparams, config.wrappers
    if config.trained_agent:  # before its saved statistics meet an observation of another shape (SB3's shape error)
        check_continued_wrappers(config)
    resume = statistics_for(config.trained_agent) if config.trained_agent and hp.normalize is not None else None
    env = make_train_env(config.env_id, config.n_envs, config.seed, config.train_env_kwargs, config.vec_env)
    env = wrap(env, hp, order, vecnormalize_path=resume)
    eval_env = make_train_env(config.env_id, config.n_eval_envs, config.seed + EVAL_SEED_OFFSET, config.eval_env_kwargs)
    return env, wrap(eval_env, hp, order, evaluation=True)


def build_model(config: TrainConfig, env: VecEnv) -> BaseAlgorithm:
    """A new model, or ``--trained-agent`` with its replay buffer when one was saved."""
    from agents.algorithms import get_algo_class

    cls, hp = get_algo_class(config.algo), config.hyperparams
    kwargs = dict(hp.algo_kwargs)
    if hp.noise is not None:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        kind, std = hp.noise
        n = env.action_space.shape[0]
        noise_class = NormalActionNoise if kind == "normal" else OrnsteinUhlenbeckActionNoise
        kwargs["action_noise"] = noise_class(np.zeros(n), std * np.ones(n))
    check_train_freq(kwargs, config.n_envs)  # a trial's sampled hyperparameters too
    if config.trained_agent is None:
        return cls(hp.policy, env, seed=config.seed, device=config.device, verbose=config.verbose, **kwargs)
    _check_entropy_coefficient(config.trained_agent, kwargs)
    if "policy_kwargs" in kwargs and config.verbose > 0 and kwargs["policy_kwargs"] != _saved_policy_kwargs(config):
        print(f"[train.py] --trained-agent: the saved network is continued; policy_kwargs {kwargs['policy_kwargs']} "
              "are not applied")
    shape = model_file_observation_shape(config.trained_agent)
    if shape is not None and shape != env.observation_space.shape:
        raise ValueError(f"--trained-agent {config.trained_agent} observes shape {shape}, this run's env gives "
                         f"{env.observation_space.shape} (other frame_stack, residual or obs_mode settings?)")
    kwargs.pop("policy_kwargs", None)  # the saved network's
    model = cls.load(config.trained_agent, env=env, device=config.device, seed=config.seed, **kwargs)
    buffer = replay_buffer_for(config.trained_agent)
    if hasattr(model, "load_replay_buffer") and buffer is not None:
        size = int(model.replay_buffer.buffer_size)  # per env, as this run's buffer_size makes it
        model.load_replay_buffer(buffer)
        saved = int(getattr(model.replay_buffer, "n_envs", config.n_envs))
        if saved != config.n_envs:
            raise ValueError(f"--trained-agent {config.trained_agent}: its replay buffer ({buffer.name}) holds {saved} envs' "
                             f"transitions; this run has --n-envs {config.n_envs} (give --n-envs {saved})")
        # the loaded buffer replaces the one this run's buffer_size made: another size would be
        # recorded in config.yml and never used
        held = int(model.replay_buffer.buffer_size)
        if held != size:
            raise ValueError(f"--trained-agent {config.trained_agent}: its replay buffer ({buffer.name}) holds up to "
                             f"{held * saved} transitions; this run gives buffer_size {kwargs.get('buffer_size')!r} "
                             f"(give buffer_size {held * saved})")
    return model


def _check_entropy_coefficient(path: Path, kwargs: dict) -> None:
    """SAC and TQC: a model whose entropy coefficient is learnt (``ent_coef: auto...``) continues
    with a learnt one, a fixed one with a fixed one (its value may change); SB3 cannot load the
    one into the other (a ``KeyError`` or ``AttributeError`` from inside its loading)."""
    saved = model_file_ent_coef(path)
    if saved is None or "ent_coef" not in kwargs:  # none (TD3, DDPG), or SB3 takes the saved value
        return

    def learnt(value: Any) -> bool:
        return isinstance(value, str) and value.startswith("auto")

    given = kwargs["ent_coef"]
    if learnt(saved) != learnt(given):
        raise ValueError(f"ent_coef: --trained-agent {path} was trained with ent_coef {saved!r} "
                         f"({'learnt' if learnt(saved) else 'fixed'}); this run gives {given!r}: a "
                         + ("learnt coefficient continues learnt (give ent_coef 'auto': it goes on from its value)"
                            if learnt(saved) else "fixed coefficient continues fixed (give ent_coef as a number)"))


def _saved_policy_kwargs(config: TrainConfig) -> Any:
    """The ``policy_kwargs`` of the continued model's run (its ``config.yml``, read), ``{}`` for
    none there (SB3's network), None without a readable ``config.yml``."""
    saved = run_config(config.trained_agent)
    try:
        return Hyperparams.from_entry(config.algo, saved).algo_kwargs.get("policy_kwargs", {}) if saved is not None else None
    except ValueError:
        return None


#: VecNormalize's keyword defaults (SB3's), against which a run's ``normalize`` settings compare
VECNORMALIZE_DEFAULTS = {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0, "clip_reward": 10.0, "epsilon": 1e-8}

#: The settings of the wrappers a continued model acts and observes through (the chain's names
#: alone pass a residual of another scale, or VecNormalize settings its saved statistics ignore)
CONTINUED_WRAPPER_SETTINGS = ("residual", "normalize_actions", "frame_stack", "frame_stack_padding", "normalize")


def check_continued_wrappers(config: TrainConfig) -> None:
    """Refuse a continued run (``--trained-agent``) inside another wrapper chain than its model's,
    or the same chain with other settings (:func:`_check_same_wrapper_settings`)."""
    chain = run_args(config.trained_agent).get("wrappers")
    # the reward shift changes the training reward only, not what the model sees or does
    if isinstance(chain, list) and [w for w in chain if w != "reward_shift"] != [w for w in config.wrappers if w != "reward_shift"]:
        # VecNormalize's statistics come back with the spaces they were saved with, so SB3's
        # own space check would compare against those and pass
        raise ValueError(f"--trained-agent {config.trained_agent} was trained inside the wrappers {chain}; this run's "
                         f"are {list(config.wrappers)}: its actions and observations would mean other things "
                         "(give the run's residual, normalize_actions, frame_stack and normalize settings)")
    _check_same_wrapper_settings(config)


def _check_same_wrapper_settings(config: TrainConfig) -> None:
    """Refuse a continued run whose wrapper settings differ from its model's run (its ``config.yml``;
    a model without one, or with one of an older form, is continued as before)."""
    saved = run_config(config.trained_agent)
    try:
        before = Hyperparams.from_entry(config.algo, saved) if saved is not None else None
    except ValueError:
        before = None
    if before is None:
        return

    def setting(hp: Hyperparams, name: str) -> Any:
        value = getattr(hp, name)
        if name == "normalize" and value is not None:
            # as VecNormalize resolves it (a default spelled out is the same setting); VecNormalize.load
            # keeps the saved statistics' discount, so another gamma changes the agent only
            return {k: v for k, v in {**VECNORMALIZE_DEFAULTS, **value}.items() if k != "gamma"}
        if name == "residual" and value is not None:
            return dataclasses.replace(value, penalty=0.0)  # a training reward's cost: the actions mean the same
        return value

    changed = [name for name in CONTINUED_WRAPPER_SETTINGS if setting(before, name) != setting(config.hyperparams, name)]
    if changed:
        raise ValueError(
            f"--trained-agent {config.trained_agent} was trained with "
            + ", ".join(f"{name}={getattr(before, name)!r}" for name in changed)
            + "; this run gives " + ", ".join(f"{name}={getattr(config.hyperparams, name)!r}" for name in changed)
            + ": its actions and observations would mean other things (give the run's settings)"
        )


def tensorboard_run_folder(config: TrainConfig, run_dir: Path) -> Path | None:
    """The run's TensorBoard folder, made new: ``<-tb>/<algo>/<run folder's name>``, or with ``_2``,
    ``_3``... after it where that is taken (runs of other ``-f`` folders sharing one ``-tb``
    are numbered alike; SB3 numbers its own the same way); None without ``-tb``."""
    if config.tensorboard_folder is None:
        return None
    base = config.tensorboard_folder / config.algo / run_dir.name
    folder, k = base, 1
    while True:  # made here, exclusively: another run taking the same name at once gets the next
        try:
            folder.mkdir(parents=True, exist_ok=False)
            return folder
        except FileExistsError:
            k += 1
            folder = base.with_name(f"{base.name}_{k}")


def attach_logger(model: BaseAlgorithm, config: TrainConfig, run_dir: Path, tb_dir: Path | None) -> None:
    """stdout (verbose), ``progress.csv`` and TensorBoard (into ``tb_dir``, when given)."""
    from stable_baselines3.common.logger import (
        CSVOutputFormat,
        HumanOutputFormat,
        Logger,
        TensorBoardOutputFormat,
    )

    formats = [HumanOutputFormat(sys.stdout)] if config.verbose > 0 else []
    formats.append(CSVOutputFormat(str(run_dir / "progress.csv")))
    if tb_dir is not None:
        formats.append(TensorBoardOutputFormat(str(tb_dir)))
    model.set_logger(Logger(str(run_dir), formats))


def close_logger(model: BaseAlgorithm) -> None:
    """Close the run's logger (:func:`attach_logger`'s ``progress.csv`` and TensorBoard files)
    once the run ends: SB3 never closes them, so the CSV stayed open to the process's exit (a
    ``ResourceWarning``) and in a failed run's folder, which the run then removes."""
    logger = getattr(model, "_logger", None)  # SB3's, set by attach_logger or learn()
    if logger is not None:
        logger.close()


def make_callbacks(config: TrainConfig, eval_env: VecEnv, run_dir: Path) -> BaseCallback:
    """Control metrics, the periodic evaluation on fixed episodes (best model), checkpoints and
    (``-P``) the progress bar, on stderr (:class:`agents.callbacks.ProgressBarCallback`)."""
    from stable_baselines3.common.callbacks import CallbackList

    from agents.callbacks import (
        CheckpointCallback,
        MagLevEvalCallback,
        MagLevMetricsCallback,
        ProgressBarCallback,
    )

    callbacks = [MagLevMetricsCallback()]
    if config.eval_freq > 0:
        callbacks.append(MagLevEvalCallback(
            eval_env, n_eval_episodes=config.eval_episodes, eval_freq=max(config.eval_freq // config.n_envs, 1),
            best_model_save_path=str(run_dir), log_path=str(run_dir), eval_seed=config.seed + EVAL_SEED_OFFSET,
            deterministic=True, verbose=config.verbose))
    if config.save_freq > 0:
        callbacks.append(CheckpointCallback(
            save_freq=max(config.save_freq // config.n_envs, 1), save_path=str(run_dir / "checkpoints"),
            name_prefix="rl_model", save_vecnormalize=True, save_replay_buffer=config.save_replay_buffer))
    if config.progress:  # last, as SB3's learn(progress_bar=True) places its own
        callbacks.append(ProgressBarCallback())
    return CallbackList(callbacks)


# --------------------------------------------------------------------------------------
# save and evaluate
# --------------------------------------------------------------------------------------


def discard_run(run_dir: Path, tb_dir: Path | None) -> None:
    """Remove a failed run's folder and its TensorBoard folder, and their algorithm's folders
    when nothing else is left in them."""
    for folder in (run_dir, tb_dir):
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
            try:
                folder.parent.rmdir()  # only when empty: another run's folders stay
            except OSError:
                pass


def discard_failed_run(model: BaseAlgorithm, run_dir: Path, tb_dir: Path | None) -> None:
    """:func:`discard_run` of a run whose model's logger may still hold files in it: the logger
    closed first (Windows cannot remove a folder with an open ``progress.csv``)."""
    close_logger(model)
    discard_run(run_dir, tb_dir)


def save_run(model: BaseAlgorithm, config: TrainConfig, run_dir: Path, wall: float, interrupted: bool,
             start_steps: int) -> int:
    """The final model, its statistics (and replay buffer), ``training.json``; the steps this
    run trained (the model's count less ``start_steps``, a continued model's count at the start).
    A Ctrl-C or ``kill`` meanwhile waits until every file is written
    (:func:`maglev_gym.outputs.signals_deferred`), then raises ``KeyboardInterrupt``."""
    with signals_deferred():
        return _save_run(model, config, run_dir, wall, interrupted, start_steps)


def _save_run(model: BaseAlgorithm, config: TrainConfig, run_dir: Path, wall: float, interrupted: bool,
              start_steps: int) -> int:
    # all or none: each file is written beside its name and renamed in once every one is whole,
    # so a full disk (an OSError here) leaves no truncated model that looks like a run's
    with contextlib.ExitStack() as files:
        def staged(name: str) -> Path:
            return files.enter_context(replaced_file(run_dir / name))

        model.save(staged(f"{config.env_id}.zip"))
        norm = model.get_vec_normalize_env()
        if norm is not None:
            norm.save(str(staged("vecnormalize.pkl")))
        if config.save_replay_buffer and hasattr(model, "save_replay_buffer"):
            model.save_replay_buffer(staged("replay_buffer.pkl"))
        steps = int(model.num_timesteps)
        trained = steps - start_steps
        staged("training.json").write_text(json_text(
            {"steps": steps, "steps_trained": trained, "wall_time_s": wall, "steps_per_s": trained / max(wall, 1e-9),
             "interrupted": interrupted, "seed": config.seed,
             # the device torch trained on: args.yml's --device may say "auto", which another machine resolves otherwise
             "device": str(model.device), "code": provenance()}), encoding="utf-8")
    return trained


def final_evaluation(run_dir: Path, env_id: str, env_kwargs: dict, scenarios: str = "all",
                     episodes: int | None = None, verbose: int = 1, progress: bool = False,
                     residual_base: str | None = None) -> dict | None:
    """The harness's comparison of the run's model with ``lqr`` (:func:`agents.evaluation.compare_with_baselines`),
    printed and written to ``evaluation.json``.

    The run's model is ``best_model.zip`` (the periodic evaluation's choice: off-policy agents
    wander late in training) when there is one, else the final model; the final model is
    evaluated too and shown as ``<run> (final)``. The verdict (:func:`agents.evaluation.verdict`:
    the score difference on ``randomized`` with its paired 95 % interval) is the chosen model's. A
    residual agent on another base than ``lqr`` (``residual_base``) is measured against that base
    too (``against_base``): acting 0 it is the base, so only that verdict says what it learnt."""
    from agents.evaluation import compare_with_baselines, comparison_table, verdict

    if not env_id.startswith("MagLev"):
        if verbose:
            print(f"[train.py] {env_id} is not a MagLev env: no harness evaluation")
        return None
    final, best = run_dir / f"{env_id}.zip", run_dir / "best_model.zip"
    chosen = best if best.is_file() else final
    name = f"{run_dir.parent.name}/{run_dir.name}"
    models = {name: chosen, **({f"{name} (final)": final} if chosen != final and final.is_file() else {})}
    other_base = residual_base if residual_base not in (None, "lqr") else None
    comparison = compare_with_baselines(models, env_id=env_id, env_kwargs=env_kwargs, scenarios=scenarios,
                                        n_episodes=episodes, baselines=("lqr",) + ((other_base,) if other_base else ()),
                                        verbose=0, progress=progress)
    entries = comparison["entries"]
    result: dict[str, Any] = {
        "model": str(chosen), "name": name, "env_id": comparison["env_id"], "preset": comparison["preset"],
        "chosen": chosen.name,
        "scenarios": {sc: {e: row["scenarios"][sc] for e, row in entries.items() if sc in row["scenarios"]}
                      for sc in comparison["episodes"]},
    }
    if chosen != final and final.is_file():
        result["final_model"] = str(final)
    errors = {e: row["error"] for e, row in entries.items() if row["error"]}
    if errors:
        result["errors"] = errors
    result.update(verdict(comparison, name) or {})
    if other_base:
        against = verdict(comparison, name, reference=other_base)
        if against is not None:
            result["against_base"] = {"base": other_base, "beats": against["beats_lqr"],
                                      **{k: against[k] for k in ("outcome", "score_difference", "score_difference_interval",
                                                                 "text")}}
    result["seconds"] = comparison["seconds"]
    write_json(run_dir / "evaluation.json", result)
    if verbose:
        print(f"\n[train.py] harness evaluation of {name} ({chosen.name}; {result['seconds']:.0f} s), "
              f"written to {run_dir / 'evaluation.json'}:")
        print(comparison_table(comparison))  # its verdicts: against lqr, and against a residual's other base
    return result


# --------------------------------------------------------------------------------------
# optimise (-optimize): many trials, each built and trained as a run, scored by the harness
# --------------------------------------------------------------------------------------


def trial_objective(config: TrainConfig) -> Callable[[Any], float]:
    """The Optuna objective of ``config.study``: a trial samples the search space on top of
    the run's entry, builds the training env and model as a run does, trains for
    ``config.n_timesteps`` with :class:`agents.callbacks.TrialEvaluation` reporting the
    objective's measure to the pruner, and returns that measure of the trained model (the
    mean RMS gap error in mm on the objective's fixed episodes, lost episodes at half the travel: 10 mm on mls)."""
    import optuna
    from stable_baselines3.common.logger import Logger

    from agents.callbacks import TrialEvaluation
    from agents.optimize import evaluation_points, objective_suite, score_model, worker_id
    from agents.wrappers import wrap

    settings = config.study
    suite = objective_suite(config.env_kwargs.get("preset", "mls"), settings.scenarios, settings.episodes, config.env_id)
    points = evaluation_points(config.n_timesteps, settings.n_evaluations)

    def objective(trial) -> float:
        trial.set_user_attr("worker", worker_id())
        params = settings.sample(trial)
        entry = {**config.entry, **params}
        hp = Hyperparams.from_entry(config.algo, entry)  # each bound was checked; a ValueError fails the trial
        n_envs = hp.n_envs if "n_envs" in params else config.n_envs
        # what the trial ran with: the reports describe the best trial by it, whatever command writes them
        ran = {"base_entry": config.entry, "seed": config.seed, "n_timesteps": config.n_timesteps, "n_envs": n_envs}
        try:
            json.dumps(ran)  # a storage keeps JSON only
        except (TypeError, ValueError):
            del ran["base_entry"]
        trial.set_user_attr("run", ran)
        trial_config = dataclasses.replace(config, hyperparams=hp, entry=entry, n_envs=n_envs, verbose=0)
        env = wrap(make_train_env(config.env_id, n_envs, config.seed, config.train_env_kwargs, config.vec_env),
                   hp, trial_config.wrappers)
        try:
            model = build_model(trial_config, env)
            # a trial logs nothing (verbose 0); without a logger of its own SB3's learn() would
            # make an empty tempdir/SB3-<date-time> folder for every trial
            model.set_logger(Logger(None, []))

            def score(m):
                return score_model(m, hp, trial_config.wrappers, suite, config.env_kwargs, f"trial {trial.number}")

            evaluation = TrialEvaluation(trial, score, points, verbose=config.verbose, progress=config.progress)
            model.learn(config.n_timesteps, callback=evaluation)
            # PPO and A2C train whole rollouts (n_steps x n_envs): up to one past -n
            trial.set_user_attr("steps_trained", int(model.num_timesteps))
            if evaluation.pruned:
                raise optuna.TrialPruned(f"pruned after {evaluation.reports[-1][0]} steps: "
                                         f"{evaluation.reports[-1][1]:.4f} mm")
            value, summaries = evaluation.finish(model)
        finally:
            env.close()
        trial.set_user_attr("summaries", summaries)
        return value

    return objective


def optimize(config: TrainConfig) -> int:
    """``-optimize``: open the study's storage (one line and exit status 2 when it cannot be
    opened), then :func:`agents.optimize.run_study` with :func:`trial_objective`."""
    from agents.optimize import open_storage, run_study, storage_label

    settings = config.study
    sigterm_as_keyboard_interrupt()
    try:  # a Ctrl-C or kill outside a trial and the reports (which handle their own) is one line too
        try:
            open_storage(settings.storage)
        except Exception as exc:
            detail = " ".join(str(exc).split())[:300]
            fail(f"--storage: cannot open {storage_label(settings.storage)!r}: {type(exc).__name__}: {detail}")
        try:
            return run_study(settings, trial_objective(config), seed=config.seed, base_entry=config.entry,
                             env_id=config.env_id, n_timesteps=config.n_timesteps, n_envs=config.n_envs,
                             env_kwargs=config.env_kwargs, algo=config.algo, progress=config.progress, verbose=config.verbose)
        except ValueError as exc:
            fail(str(exc))
    except KeyboardInterrupt:
        print(f"\n[optimize] interrupted: the trials finished before stay in {storage_label(settings.storage)} "
              "(run again to go on)", file=sys.stderr)
        return 130


# --------------------------------------------------------------------------------------
# main: build, learn, save, evaluate
# --------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """Train (or, with ``-optimize``, tune) from the command line ``argv``; returns the exit status."""
    sigterm_as_keyboard_interrupt()  # the checks too: a Ctrl-C there is one line, not a traceback
    try:
        config = TrainConfig.from_cli(argv)  # every check, before an env or a model exists
    except KeyboardInterrupt:
        print("\n[train.py] interrupted while checking the command line: nothing written", file=sys.stderr)
        return 130
    import torch as th
    from stable_baselines3.common.utils import set_random_seed

    if config.num_threads > 0:
        th.set_num_threads(config.num_threads)
    set_random_seed(config.seed)
    if config.study is not None:
        return optimize(config)

    # ---- build (a failure is one line, and leaves no run folder) ----
    env = eval_env = None
    try:
        env, eval_env = build_envs(config)
        model = build_model(config, env)
    except KeyboardInterrupt:
        for e in (env, eval_env):
            if e is not None:
                e.close()
        print("\n[train.py] interrupted while building the run: nothing written", file=sys.stderr)
        return 130
    except Exception as exc:
        for e in (env, eval_env):
            if e is not None:
                e.close()
        fail(f"cannot build the run: {exc}" if isinstance(exc, ValueError) else
             f"cannot build the run: {type(exc).__name__}: {exc}")
    run_dir = next_run_folder(config.log_folder, config.algo, config.env_id)

    # ---- learn (Ctrl-C or SIGTERM stops it and the model is saved; an error removes the run) ----
    interrupted, t0 = False, time.perf_counter()
    start_steps = int(model.num_timesteps)  # a continued model's (-i) steps so far
    tb_dir = None
    try:
        tb_dir = tensorboard_run_folder(config, run_dir)
        write_yaml(run_dir / "args.yml", config.args_record(run_dir))
        write_yaml(run_dir / "config.yml", config.config_record())
        attach_logger(model, config, run_dir, tb_dir)
        learn_kwargs: dict[str, Any] = {"callback": make_callbacks(config, eval_env, run_dir),
                                        "reset_num_timesteps": config.trained_agent is None}
        if config.log_interval > 0:
            learn_kwargs["log_interval"] = config.log_interval
        if config.verbose > 0:
            print(f"[train.py] {config.algo} on {config.env_id}: {config.n_timesteps} steps, {config.n_envs} envs "
                  f"({config.vec_env}), seed {config.seed}, run folder {run_dir}" + (f", TensorBoard {tb_dir}" if tb_dir else ""))
        model.learn(config.n_timesteps, **learn_kwargs)
    except KeyboardInterrupt:
        interrupted = True
        print("\n[train.py] interrupted: saving the model")
    except BaseException as exc:
        # a run that failed is not a result (its model may hold NaN): leave no folder that looks like one
        env.close()
        eval_env.close()
        discard_failed_run(model, run_dir, tb_dir)  # this run's own: made new for it
        if is_disk_error(exc):
            print(f"[train.py] the run failed after {model.num_timesteps} steps: cannot write: {exc}; removed {run_dir}",
                  file=sys.stderr)
            return 1
        print(f"[train.py] the run failed after {model.num_timesteps} steps; removed {run_dir}", file=sys.stderr)
        raise

    # ---- save ----
    wall = time.perf_counter() - t0
    try:
        steps = save_run(model, config, run_dir, wall, interrupted, start_steps)
    except KeyboardInterrupt:  # came while saving: the files were written first
        print(f"\n[train.py] interrupted: saved {run_dir} first", file=sys.stderr)
        return 130
    except OSError as exc:
        if not is_disk_error(exc):
            raise
        discard_failed_run(model, run_dir, tb_dir)  # its final files were not written: no folder that looks like a run
        print(f"[train.py] cannot save the run: {exc}; removed {run_dir}", file=sys.stderr)
        return 1
    finally:
        env.close()
        eval_env.close()
        close_logger(model)
    if config.verbose > 0:
        more = f" ({int(model.num_timesteps)} in all)" if start_steps else ""
        print(f"[train.py] saved {run_dir / (config.env_id + '.zip')} after {steps} steps{more} in {wall:.0f} s "
              f"({steps / max(wall, 1e-9):.0f} steps/s)")
    if interrupted:
        return 130

    # ---- evaluate ----
    if config.final_eval:
        try:
            residual = config.hyperparams.residual
            final_evaluation(run_dir, config.env_id, config.env_kwargs, config.eval_scenarios,
                             config.final_eval_episodes, config.verbose, config.progress,
                             residual_base=residual.base if residual is not None else None)
        except KeyboardInterrupt:
            print(f"\n[train.py] interrupted during the final evaluation: the run is saved, without evaluation.json "
                  f"(python -m agents.leaderboard -f {shlex.quote(str(config.log_folder))} evaluates it)", file=sys.stderr)
            return 130
        except OSError as exc:
            if not is_disk_error(exc):
                raise
            print(f"[train.py] cannot write evaluation.json: {exc}; the run is saved without it "
                  f"(python -m agents.leaderboard -f {shlex.quote(str(config.log_folder))} evaluates it)", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
