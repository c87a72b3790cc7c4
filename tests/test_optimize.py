"""train.py -optimize: a small study on the default SQLite storage, the journal form, every
input checked up front, and two worker processes sharing one study on a throwaway PostgreSQL."""

from __future__ import annotations

import json
import multiprocessing
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import optuna
import pytest
import yaml
from postgres import Server  # tests/postgres.py

import train
from agents.evaluation.metrics import penalized_rms_mm
from agents.hyperparameters import Hyperparams, load_entry
from agents.optimize import _plots, _rdb_url

ROOT = Path(__file__).resolve().parents[1]
SPACE = """\
ppo:
  learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true, schedule: linear}
  n_epochs: {type: categorical, choices: [1, 2]}
  gamma: {type: categorical, choices: [0.95, 0.98]}
"""
# a residual PPO on lqr holds the ball from its first step, so that every trial has a finite,
# different score; 50-step episodes and 4 of them keep a trial near a second
TINY = ["--algo", "ppo", "-optimize", "-n", "256", "--n-envs", "8", "--n-evaluations", "2", "--eval-episodes", "4",
        "--env-kwargs", "episode_seconds:0.1", "--seed", "0", "--no-progress", "-v", "0",
        "-params", "n_steps:16", "batch_size:64", "frame_stack:2", "policy_kwargs:dict(net_arch=[16])",
        "residual:dict(base='lqr', scale=0.05)", "normalize_actions:false"]


@pytest.fixture(scope="module")
def space(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("space") / "space.yml"
    path.write_text(SPACE)
    return str(path)


def _trials(storage, name: str):
    return optuna.load_study(study_name=name, storage=storage).get_trials()


def test_penalized_rms_counts_lost_episodes_at_the_cap():
    assert penalized_rms_mm({"success_rate": 1.0, "rms_mm": 0.2}) == pytest.approx(0.2)
    assert penalized_rms_mm({"success_rate": 0.75, "rms_mm": 0.2}) == pytest.approx(0.75 * 0.2 + 0.25 * 10)
    assert penalized_rms_mm({"success_rate": 0.0, "rms_mm": 3.0}) == pytest.approx(10.0)
    assert penalized_rms_mm({"success_rate": 1.0, "rms_mm": 25.0}) == pytest.approx(10.0)


def test_six_trials_on_the_default_sqlite_storage(tmp_path, space):
    logs = tmp_path / "logs"
    argv = [*TINY, "--n-trials", "6", "--sampler", "tpe", "--pruner", "median", "--n-startup-trials", "2",
            "--search-space", space, "-f", str(logs)]
    assert train.main(argv) == 0
    folder = logs / "optuna" / "ppo-MagLev-v0"
    db = folder / "study.db"
    assert db.is_file()  # the embedded default: no server
    trials = _trials(f"sqlite:///{db}", "ppo-MagLev-v0")
    assert [t.number for t in trials] == list(range(6))
    assert {t.state.name for t in trials} <= {"COMPLETE", "PRUNED"}
    complete = [t for t in trials if t.state.name == "COMPLETE"]
    assert complete
    for t in complete:  # both evaluations reported, the last one is the objective
        assert sorted(t.intermediate_values) == [1, 2] and t.intermediate_values[2] == t.value
        assert 0 < t.value < 10
        summaries = t.user_attrs["summaries"]
        assert list(summaries) == ["randomized"] and summaries["randomized"]["episodes"] == 4
        assert t.value == pytest.approx(penalized_rms_mm(summaries["randomized"]))
    for t in trials:
        if t.state.name == "PRUNED":
            assert sorted(t.intermediate_values) == [1]
    best = min(complete, key=lambda t: t.value)
    # the best trial as a ready zoo entry: the study's base entry with the best values in place
    entry = load_entry("ppo", "MagLev-v0", folder / "best.yml")
    assert entry["learning_rate"] == f"lin_{best.params['learning_rate']:.6g}"
    assert entry["n_epochs"] == best.params["n_epochs"] and entry["gamma"] == best.params["gamma"]
    assert entry["n_timesteps"] == 256 and entry["n_envs"] == 8 and entry["frame_stack"] == 2
    Hyperparams.from_entry("ppo", entry)
    rows = (folder / "trials.csv").read_text(encoding="utf-8").splitlines()
    assert len(rows) == 7 and rows[0].startswith("number,state,value,worker,duration_s,last_step,steps_trained,")
    steps = {int(r.split(",")[0]): r.split(",")[6] for r in rows[1:]}
    assert all(steps[t.number] == str(t.user_attrs["steps_trained"]) for t in complete)  # a PPO rollout past -n shows
    for name in ("history.png", "importances.png", "parallel_coordinates.png"):
        assert (folder / name).stat().st_size > 1000


def test_the_default_sqlite_storage_is_the_study_folders_file_whatever_the_folder_is_named(tmp_path, space):
    """The default storage's URL names ``<log folder>/optuna/<study>/study.db``: SQLAlchemy
    percent-decodes a URL's database and ends it at a ``?``, so a log folder named
    ``runs q?1 50%41`` had the study written to the file ``runs q`` beside it."""
    from sqlalchemy.engine import make_url

    from agents.optimize import open_storage, storage_file

    logs = tmp_path / "runs q?1 50%41 #2"
    config = train.TrainConfig.from_cli([*TINY, "--n-trials", "1", "--search-space", space, "-f", str(logs)])
    db = logs / "optuna" / "ppo-MagLev-v0" / "study.db"
    assert make_url(config.study.storage).database == str(db)
    assert storage_file(config.study.storage) == db
    open_storage(config.study.storage)
    assert db.is_file() and sorted(p.name for p in tmp_path.iterdir()) == [logs.name]


def test_journal_storage_resumes_capped_and_reports_from_the_storage(tmp_path, space, capsys):
    journal = tmp_path / "study.log"
    common = [*TINY, "--search-space", space, "-f", str(tmp_path / "logs"), "--storage", str(journal),
              "--study-name", "journal", "--n-evaluations", "1", "--no-optim-plots", "--max-total-trials", "1"]
    assert train.main([*common, "--n-trials", "3"]) == 0  # the cap: one trial
    assert train.main([*common, "--n-trials", "3"]) == 0  # the same command resumes it: the cap is reached
    folder = tmp_path / "logs" / "optuna" / "journal"
    (folder / "best.yml").unlink()
    # no trial: the reports, from the storage alone; they describe what the trials ran with, not
    # this command's budget, seed or episodes
    assert train.main([*common, "--n-trials", "0", "-n", "999", "--seed", "5", "--eval-episodes", "7"]) == 0
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(journal)))
    [trial] = optuna.load_study(study_name="journal", storage=storage).get_trials()
    entry = yaml.safe_load((folder / "best.yml").read_text(encoding="utf-8"))["MagLev-v0"]
    assert entry["gamma"] == trial.params["gamma"]
    assert entry["n_timesteps"] == 256 and entry["n_envs"] == 8
    best = json.loads((folder / "best.json").read_text(encoding="utf-8"))
    assert best["seed"] == 0 and best["n_timesteps"] == 256 and "(4 episodes each" in best["objective"]
    assert not (folder / "study.db").exists()
    # the study's env keyword arguments travel with its best entry: --hyperparams best.yml trains on that env
    assert entry["env_kwargs"]["episode_seconds"] == 0.1 and entry["eval_env_kwargs"]["episode_seconds"] == 0.1
    assert best["env_kwargs"] == {"episode_seconds": 0.1}
    # a worker whose trials would not compare is refused before it runs one
    other_space = tmp_path / "other-space.yml"
    other_space.write_text(SPACE.replace("choices: [0.95, 0.98]", "choices: [0.9, 0.99]"))
    for other, what in ((["--eval-episodes", "3"], "(3 episodes each"), (["-n", "512"], "n_timesteps 256 (this run: 512)"),
                        (["--env-kwargs", "episode_seconds:0.2"], "env_kwargs"),
                        (["--n-envs", "4"], "n_envs 8 (this run: 4)"),
                        (["--n-evaluations", "2"], "n_evaluations 1 (this run: 2)"),  # the pruner's k-th reports
                        (["--search-space", str(other_space)], "search_space other in ['gamma']")):
        capsys.readouterr()
        with pytest.raises(SystemExit) as exit_info:
            train.main([*common, "--n-trials", "1", *other])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and "was run with" in err and what in err, err
    assert len(optuna.load_study(study_name="journal", storage=storage).get_trials()) == 1


def test_a_journal_trial_without_a_heartbeat_is_failed_by_the_next_worker(tmp_path):
    """Optuna's journal storage has no heartbeat: a trial whose worker died would stay RUNNING
    (and the study's reports unwritten); a joining worker fails it after STALE_S silent seconds."""
    import time

    from agents.optimize import STALE_S, fail_stale_trials, open_storage

    storage = open_storage(str(tmp_path / "study.log"))
    study = optuna.create_study(storage=storage, study_name="s")
    dead, alive = study.ask(), study.ask()
    dead.set_user_attr("heartbeat", time.time() - STALE_S - 1)
    alive.set_user_attr("heartbeat", time.time())
    assert fail_stale_trials(study, storage) == [dead.number]
    states = {t.number: t.state.name for t in study.get_trials()}
    assert states == {dead.number: "FAIL", alive.number: "RUNNING"}


@pytest.mark.parametrize(("extra", "message"), [
    (["--sampler", "grid"], "argument --sampler: invalid choice"),
    (["--n-trials", "-1"], "--n-trials: expected an integer >= 0, got -1"),
    (["--n-jobs", "0"], "--n-jobs: expected a positive integer, got 0"),
    (["--n-evaluations", "40"], "--n-evaluations: 40 reports per trial need at least that many vector steps; -n 256 with 8 envs makes 32"),
    (["--storage", "logs/optuna.db"], "--storage: expected a database URL"),
    (["--storage", "nosuchdb://x/y"], "--storage: cannot read 'nosuchdb://x/y' as a database URL"),
    # a URL SQLAlchemy cannot read is named with its scheme (it was 'db:port/optuna'), never its password
    (["--storage", "postgresql://me:secret@db:port/optuna"], "--storage: cannot read 'postgresql://db:port/optuna' as"),
    (["--study-name", "a/b"], "--study-name: expected letters, digits"),
    (["--objective-scenarios", "windy"], "--objective-scenarios: unknown scenario(s) ['windy']"),
    (["-i", "nowhere.zip"], "--trained-agent"),
    (["--n-trials", "0", "--storage", "{tmp}/none.log"], "--n-trials 0: there is no study 'ppo-MagLev-v0'"),
    (["--n-trials", "0"], "--n-trials 0: there is no study 'ppo-MagLev-v0' in sqlite:///"),  # no study.db made
    # the study folder's name: longer than a file system takes, it ran the trials, then failed making the folder
    (["--study-name", "a" * 300], "--study-name: expected at most 255 bytes (it names the study folder), got 300"),
])
def test_bad_options_are_one_line_before_anything_runs(tmp_path, space, capsys, extra, message):
    with pytest.raises(SystemExit) as exit_info:
        train.main([*TINY, "--search-space", space, "-f", str(tmp_path / "logs"),
                    *(e.format(tmp=tmp_path) for e in extra)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []  # no run folder, no storage file (the journal's none.log either)


def test_a_search_space_whose_learning_starts_outlasts_the_budget_is_refused(tmp_path, capsys, monkeypatch):
    """A trial that never passes its learning_starts scores the network as built (SB3 never
    updates it): the shipped SAC space's 2000 with -n 1000 is refused by name, before any storage."""
    def no_env(*args, **kwargs):
        raise AssertionError("an env was made before the checks finished")

    monkeypatch.setattr(train, "make_train_env", no_env)
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--algo", "sac", "-optimize", "-n", "1000", "--n-envs", "4", "--n-trials", "1",
                    "-f", str(tmp_path / "logs"), "--no-progress", "-v", "0"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert ("--search-space search_spaces.yml sac.learning_starts up to 2000: the run ends at step 1000 (-n 1000), "
            "so sac never updates its network (SB3 trains after step 2000) and a trial would score") in err, err
    assert len(err.splitlines()) == 1 and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("text", "message"), [
    ("ppo:\n  gamma: {type: float, low: 0.9, high: 2.0}\n", "ppo.gamma = 2.0: gamma: expected a number in [0, 1]"),
    ("ppo:\n  n_stepz: {type: categorical, choices: [8, 16]}\n", "unknown ppo hyperparameters: 'n_stepz'"),
    ("ppo:\n  gamma: {type: float, low: 0.99, high: 0.9}\n", "expected low < high"),
    ("ppo:\n  learning_rate: {type: float, low: 0, high: 0.1, log: true}\n", "a log scale needs low > 0"),
    ("ppo:\n  n_timesteps: {type: int, low: 10, high: 20}\n", "n_timesteps cannot be sampled"),
    ("ppo:\n  gamma: {type: normal}\n", "gamma.type: expected one of ['float', 'int', 'categorical']"),
    ("sac:\n  gamma: {type: float, low: 0.9, high: 0.99}\n", "no search space for 'ppo'"),
    # a file without the algorithm's entry: the refusal says how to tune it
    ("sac:\n  gamma: {type: float, low: 0.9, high: 0.99}\n", "(entries: sac); give --search-space FILE, a file with an entry for 'ppo'"),
    # quoted bounds were read as numbers (a CLI user's pass, fourteenth session); 1e-5 stays one
    ("ppo:\n  gamma: {type: float, low: \"0.9\", high: 0.99}\n", "ppo.gamma.low: expected a finite number, got '0.9'"),
    ("ppo:\n  n_epochs: {type: int, low: \"1\", high: 5}\n", "ppo.n_epochs.low: expected an integer, got '1'"),
])
def test_bad_search_spaces_are_refused_naming_the_key(tmp_path, capsys, text, message):
    path = tmp_path / "space.yml"
    path.write_text(text)
    with pytest.raises(SystemExit):
        train.main([*TINY, "--search-space", str(path), "-f", str(tmp_path / "logs")])
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "logs").exists()


def test_every_algorithm_train_offers_has_a_shipped_search_space_that_fits_its_entry():
    """Each bound a valid hyperparameter on the shipped entry, and an off-policy space's largest
    learning_starts passed within the entry's own budget (train.py's default -n)."""
    from agents.algorithms import ALGOS, OFF_POLICY
    from agents.optimize import SEARCH_SPACES_FILE, check_search_space, load_search_space

    assert set(ALGOS) == {"a2c", "ddpg", "ppo", "sac", "td3", "tqc"}
    for algo in ALGOS:
        space = load_search_space(algo)
        entry = load_entry(algo, "MagLev-v0")
        check_search_space(algo, space, entry)
        assert len(space) >= 8
        if algo in OFF_POLICY:
            assert "learning_starts" in space
            study = SimpleNamespace(search_space=space, search_space_file=SEARCH_SPACES_FILE)
            train.check_learning_starts(algo, Hyperparams.from_entry(algo, entry), int(entry["n_timesteps"]),
                                        entry["n_envs"], 0, study)  # fail() would exit


# ddpg's space is td3's (both checked against their entries by the test above)
@pytest.mark.parametrize("algo", ["a2c", "td3", "tqc"])
def test_a_trial_of_each_newer_shipped_search_space_completes(tmp_path, algo):
    """One trial on the shipped space (its learning_starts cut to the tiny budget: the shipped
    ones need -n above 5000) trains, is scored, and its best.yml is a valid entry."""
    from agents.optimize import SEARCH_SPACES_FILE

    shipped = yaml.safe_load(SEARCH_SPACES_FILE.read_text())[algo]
    if "learning_starts" in shipped:
        shipped["learning_starts"] = {"type": "categorical", "choices": [50, 100]}
    path = tmp_path / "space.yml"
    path.write_text(yaml.safe_dump({algo: shipped}))
    logs = tmp_path / "logs"
    argv = ["--algo", algo, "-optimize", "-n", "256", "--n-envs", "4", "--n-evaluations", "2", "--eval-episodes", "2",
            "--env-kwargs", "episode_seconds:0.1", "--seed", "0", "--no-progress", "-v", "0", "--no-optim-plots",
            "--n-trials", "1", "--sampler", "random", "--search-space", str(path), "-f", str(logs)]
    assert train.main(argv) == 0
    folder = logs / "optuna" / f"{algo}-MagLev-v0"
    [trial] = _trials(f"sqlite:///{folder / 'study.db'}", f"{algo}-MagLev-v0")
    assert trial.state.name == "COMPLETE" and 0 < trial.value <= 10
    assert sorted(trial.intermediate_values) == [1, 2] and set(trial.params) == set(shipped)
    entry = load_entry(algo, "MagLev-v0", folder / "best.yml")
    hp = Hyperparams.from_entry(algo, entry)
    assert entry["frame_stack"] == trial.params["frame_stack"] == hp.frame_stack


def _worker(argv: list[str], out: str) -> None:
    """One worker process (forked: the parent's imports are loaded already)."""
    with open(out, "w") as f:
        sys.stdout = sys.stderr = f
        code = train.main(argv)
        f.flush()
    sys.exit(code)


def test_two_workers_share_one_study_on_postgresql(tmp_path, space):
    """Two processes run one study on a throwaway PostgreSQL server: the trials are shared
    (each worker runs its 2), none is lost or duplicated, and the reports are written once."""
    try:
        server = Server().start()
    except RuntimeError as exc:  # PostgreSQL is part of what this suite tests: never a skip
        pytest.fail(f"cannot start the throwaway PostgreSQL server: {exc}")
    try:
        argv = [*TINY, "--search-space", space, "-f", str(tmp_path / "logs"), "--storage", server.url,
                "--study-name", "two-workers", "--n-trials", "2", "--max-total-trials", "4", "--sampler", "random",
                "--pruner", "none", "--no-optim-plots", "-v", "1"]
        ctx = multiprocessing.get_context("fork")
        outs = [tmp_path / f"worker{k}.txt" for k in range(2)]
        workers = [ctx.Process(target=_worker, args=(argv, str(out))) for out in outs]
        for w in workers:
            w.start()
        for w in workers:
            w.join(timeout=180)
        texts = [out.read_text(encoding="utf-8") for out in outs]
        assert [w.exitcode for w in workers] == [0, 0], texts
        trials = _trials(_rdb_url(server.url), "two-workers")
    finally:
        server.stop()
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]  # none lost, none twice
    assert all(t.state.name == "COMPLETE" for t in trials)
    by_worker = {}
    for t in trials:
        by_worker.setdefault(t.user_attrs["worker"], []).append(t.number)
    assert sorted(map(len, by_worker.values())) == [2, 2]  # shared: each worker ran its two
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 4  # different points
    assert sum("reports written" in text for text in texts) == 1, texts  # by the last worker only
    best = min(trials, key=lambda t: t.value)
    entry = yaml.safe_load((tmp_path / "logs" / "optuna" / "two-workers" / "best.yml").read_text(encoding="utf-8"))["MagLev-v0"]
    assert entry["gamma"] == best.params["gamma"] and entry["n_epochs"] == best.params["n_epochs"]
    assert np.isfinite(best.value)


def test_a_trial_stopped_by_ctrl_c_is_logged_in_one_line():
    import logging
    import sys

    from agents.optimize import InterruptWithoutTraceback

    def record_of(exc: BaseException) -> logging.LogRecord:
        try:
            raise exc
        except BaseException:
            return logging.LogRecord("optuna", logging.WARNING, __file__, 1, "Trial 3 failed", None, sys.exc_info())

    interrupted = record_of(KeyboardInterrupt())
    assert InterruptWithoutTraceback().filter(interrupted)
    assert logging.Formatter().format(interrupted) == "Trial 3 failed"  # no traceback
    other = record_of(ValueError("bad"))
    assert InterruptWithoutTraceback().filter(other) and "ValueError: bad" in logging.Formatter().format(other)


def test_the_last_worker_of_a_capped_study_waits_for_the_cap():
    """With --max-total-trials a worker writes the reports once that many trials completed or
    were pruned (what the cap counts: a failed one is run again), no trial running, and the
    last one finished is its own."""
    import datetime
    from types import SimpleNamespace

    from agents.optimize import is_last_worker, worker_id

    def trial(state, minute, worker):
        return SimpleNamespace(state=optuna.trial.TrialState[state], user_attrs={"worker": worker},
                               datetime_complete=datetime.datetime(2026, 1, 1, 0, minute), number=minute)

    me, other = worker_id(), "elsewhere:1:abc"
    study = SimpleNamespace(trials=[])
    study.get_trials = lambda deepcopy=False: study.trials
    study.trials = [trial("COMPLETE", 0, other), trial("COMPLETE", 1, me), trial("FAIL", 2, other), trial("COMPLETE", 3, me)]
    assert not is_last_worker(study, total=4)  # the failed trial is run again: one to go
    assert is_last_worker(study)  # no cap: this worker finished the last trial
    study.trials.append(trial("COMPLETE", 4, me))
    assert is_last_worker(study, total=4)
    study.trials.append(SimpleNamespace(state=optuna.trial.TrialState.RUNNING, user_attrs={}, datetime_complete=None, number=5))
    assert not is_last_worker(study, total=4)


def _settings(tmp_path, **changes):
    from agents.optimize import StudySettings

    kw = dict(n_trials=2, max_total_trials=None, n_jobs=1, sampler="random", pruner="none", n_startup_trials=1,
              n_evaluations=1, storage=str(tmp_path / "study.log"), study_name="s", study_folder=tmp_path / "folder",
              search_space={}, search_space_file=tmp_path / "space.yml", scenarios="hold", episodes=1, plots=False)
    return StudySettings(**{**kw, **changes})


def _scored(value):
    from agents.optimize import worker_id

    def objective(trial):
        trial.set_user_attr("worker", worker_id())
        if value is None:
            raise ValueError("a trial's hyperparameters the algorithm refuses")
        return value

    return objective


def _run(settings, objective):
    from agents.optimize import run_study

    return run_study(settings, objective, seed=0, base_entry={}, env_id="MagLev-v0", n_timesteps=10, n_envs=1,
                     algo="ppo", verbose=0)


def test_a_worker_short_of_the_cap_says_who_writes_the_reports(tmp_path, capsys):
    """--n-trials below --max-total-trials, no other worker: no reports yet, and the worker
    says which run writes them; the next worker's last trial reaches the cap and writes them."""
    from agents.optimize import run_study

    settings = _settings(tmp_path, n_trials=1, max_total_trials=2)
    for k, value in enumerate((1.0, 0.5)):
        assert run_study(settings, _scored(value), seed=0, base_entry={}, env_id="MagLev-v0", n_timesteps=10, n_envs=1,
                         algo="ppo", verbose=1) == 0
        out = capsys.readouterr().out
        if k == 0:
            assert "1 of the study's --max-total-trials 2 trials have finished: the worker that finishes the last one " \
                   "writes the reports (or run again with --n-trials 0)" in out
            assert not (settings.study_folder / "best.json").exists()
        else:
            assert "reports written to" in out and (settings.study_folder / "best.json").is_file()


def test_a_study_that_does_not_minimise_one_value_is_refused(tmp_path):
    """A study made elsewhere to maximise was joined, and its worst trial exported as the best."""
    from agents.optimize import open_storage

    settings = _settings(tmp_path)
    optuna.create_study(storage=open_storage(settings.storage), study_name="s", direction="maximize")
    with pytest.raises(ValueError, match=r"has directions \['maximize'\]: -optimize minimises one value"):
        _run(settings, _scored(1.0))


def test_every_trial_failing_is_exit_status_1(tmp_path):
    """A cluster script could not tell a worker whose every trial failed from one that tuned."""
    assert _run(_settings(tmp_path), _scored(None)) == 1
    assert _run(_settings(tmp_path, study_name="fine"), _scored(0.5)) == 0


def test_a_study_folder_holding_another_studys_reports_is_refused(tmp_path, monkeypatch):
    """One --study-name in two storages shares ``<log folder>/optuna/<name>``: the second
    study's reports replaced the first's."""
    settings = _settings(tmp_path)
    assert _run(settings, _scored(0.5)) == 0  # writes best.json for the journal study
    elsewhere = _settings(tmp_path, storage=f"sqlite:///{tmp_path / 'other.db'}")
    with pytest.raises(ValueError, match=r"holds the reports of study 's' in .*study.log, not of 's' in sqlite:///"):
        _run(elsewhere, _scored(0.5))
    assert _run(settings, _scored(0.4)) == 0  # its own study goes on
    monkeypatch.chdir(tmp_path)  # the same file spelled relative: the same study
    assert _run(_settings(tmp_path, storage="study.log"), _scored(0.45)) == 0
    stale = settings.study_folder / "history.png"
    stale.write_bytes(b"an earlier write's plot")
    assert _run(settings, _scored(0.3)) == 0 and not stale.exists()  # plots=False: none written, none left stale


def test_a_study_folder_of_another_storage_is_refused_before_the_storage_is_made(tmp_path, space, capsys):
    """docs/tuning.md's commands give one --study-name three storages: the refusal came after
    the storage was opened, which had made an empty journal file (or SQLite database) for nothing."""
    folder = tmp_path / "logs" / "optuna" / "ppo-MagLev-v0"
    folder.mkdir(parents=True)
    (folder / "best.json").write_text(json.dumps({"study": "ppo-MagLev-v0", "storage": "sqlite:///other.db",
                                                  "storage_file": str(tmp_path / "other.db")}))
    for storage in (tmp_path / "study.log", f"sqlite:///{tmp_path / 'study.db'}"):
        with pytest.raises(SystemExit) as exit_info:
            train.main([*TINY, "--search-space", space, "-f", str(tmp_path / "logs"), "--storage", str(storage)])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err.strip()
        assert "holds the reports of study 'ppo-MagLev-v0' in sqlite:///other.db" in err and len(err.splitlines()) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs"]  # neither storage file was made


def test_a_capped_sql_study_fails_a_dead_workers_trial_before_counting_it(tmp_path, monkeypatch):
    """A worker killed with SIGKILL left its trial RUNNING; the cap counted it, so no worker
    ran the replacement or wrote the reports (Optuna's SQL storage fails a stale trial only
    inside optimize(), which a capped study never reached)."""
    import time
    import warnings

    from agents import optimize

    url = f"sqlite:///{tmp_path / 'study.db'}"

    def quick_heartbeat(u):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.storages.RDBStorage(optimize._rdb_url(u), heartbeat_interval=1, grace_period=1)

    monkeypatch.setattr(optimize, "open_storage", quick_heartbeat)
    settings = _settings(tmp_path, storage=url, n_trials=1, max_total_trials=1)
    storage = quick_heartbeat(url)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Optuna's: a heartbeat storage's trial asked outside optimize()
        dead = optuna.create_study(storage=storage, study_name="s").ask()
    storage.record_heartbeat(dead._trial_id)
    time.sleep(2.5)  # past its grace period: the worker is gone
    assert _run(settings, _scored(0.5)) == 0
    states = sorted(t.state.name for t in _trials(storage, "s"))
    assert states == ["COMPLETE", "FAIL"] and (settings.study_folder / "best.json").exists()


def test_a_two_coil_study_is_scored_on_the_two_coil_suite():
    """Its trials' models see the two-coil observation: the objective's scenarios run
    MagLevTwoCoil-v0 (the one-coil suite failed every trial on the observation's shape)."""
    from agents.optimize import objective_suite

    suite = objective_suite("mls", "hold,steps", 2, env_id="MagLevTwoCoil-v0")
    assert [s.name for s in suite] == ["hold", "steps"] and {s.env_id for s in suite} == {"MagLevTwoCoil-v0"}
    assert {s.env_id for s in objective_suite("mls", "hold", 2)} == {"MagLev-v0"}


@pytest.mark.parametrize(("spec", "message"), [
    ("{type: float, low: 0.9, high: 0.99, step: 0}", "gamma.step: expected a number > 0, got 0"),
    ("{type: float, low: 0.9, high: 0.99, step: 0.01, log: true}", "Optuna takes either step or log, not both"),
    ("{type: categorical, choices: [0.95, 0.98, 0.95]}", "repeats a value"),
    ("{type: float, low: 0.9, high: 0.99, schedule: cosine}", "gamma.schedule: expected linear"),
    # a step past the range samples low alone; one below float resolution raised decimal.InvalidOperation in Optuna
    ("{type: float, low: 0.9, high: 0.99, step: 1.0}", r"gamma.step: expected a step <= high - low"),
    ("{type: float, low: 0.9, high: 0.99, step: 5e-324}", r"gamma.step: expected a step >= \(high - low\) / 1e\+15"),
    # a key YAML reads as a number: its message, not sorted()'s TypeError
    ("{type: float, low: 0.9, high: 0.99, 1: 2, lo: 3}", r"gamma: unknown fields \[1, 'lo'\] for type float"),
])
def test_a_search_space_dimension_optuna_cannot_sample_is_refused(tmp_path, spec, message):
    """A zero step, a step together with a log scale, a repeated choice and an unknown
    schedule are refused when the file is read, naming the key (Optuna would fail mid-study)."""
    from agents.optimize import load_search_space

    path = tmp_path / "space.yml"
    path.write_text(f"ppo:\n  gamma: {spec}\n")
    with pytest.raises(ValueError, match=message):
        load_search_space("ppo", path)


def test_search_space_extremes_and_evaluation_points():
    """An int dimension's extremes are ints, a linear schedule's the zoo's ``lin_<x>`` with 6
    significant digits, a categorical's every choice; the pruner's reports are evenly spaced,
    the last at the end of training."""
    from agents.optimize import Dimension, evaluation_points

    assert Dimension("n_epochs", "int", 1, 5).extremes() == [1, 5]
    assert all(type(v) is int for v in Dimension("n_epochs", "int", 1, 5).extremes())
    lr = Dimension("learning_rate", "float", 1.2345678e-4, 3e-3, log=True, schedule="linear")
    assert lr.extremes() == ["lin_0.000123457", "lin_0.003"]
    assert Dimension("gamma", "categorical", choices=(0.95, 0.98)).extremes() == [0.95, 0.98]
    assert evaluation_points(1000, 4) == [250, 500, 750, 1000]
    assert evaluation_points(10, 3) == [3, 7, 10]


def test_study_settings_compare_the_unsearched_entry_and_name_the_keys_that_differ(tmp_path):
    """What trials of one study must share: the base entry without the searched keys (a
    trial's own value of those is no clash), and a clash in a mapping names the keys that
    differ, while the env keyword arguments are shown whole."""
    from agents.optimize import Dimension, StudySettings, _clash, study_compare

    settings = StudySettings(n_trials=1, max_total_trials=None, n_jobs=1, sampler="tpe", pruner="median",
                             n_startup_trials=1, n_evaluations=2, storage="sqlite:///x.db", study_name="s",
                             study_folder=tmp_path, search_space={"gamma": Dimension("gamma", "float", 0.9, 0.99)},
                             search_space_file="space.yml", scenarios="nominal", episodes=2, plots=False)
    out = study_compare(settings, 256, {"episode_seconds": 0.1}, algo="ppo", n_envs=8,
                        base_entry={"gamma": 0.95, "n_steps": 16, "n_timesteps": 256, "n_envs": 8})
    assert out["base_entry"] == {"n_steps": 16}
    assert out["n_envs"] == 8 and out["n_evaluations"] == 2 and out["algo"] == "ppo"
    clash = _clash({"base_entry": {"n_steps": 16, "ent_coef": 0.0}, "env_kwargs": {"episode_seconds": 0.1}},
                   {"base_entry": {"n_steps": 32, "ent_coef": 0.0}, "env_kwargs": {"episode_seconds": 0.2}},
                   ["base_entry", "env_kwargs"])
    assert clash == ["base_entry other in ['n_steps']",
                     "env_kwargs {'episode_seconds': 0.1} (this run: {'episode_seconds': 0.2})"]


def test_trials_leave_no_sb3_folders_in_the_temporary_folder(tmp_path, space, monkeypatch):
    # SB3's learn() without a logger of the caller's makes tempdir/SB3-<date-time> (empty with
    # verbose 0): one per trial, left behind
    import tempfile

    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temporary))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    assert train.main([*TINY, "--n-trials", "2", "--search-space", space, "-f", str(tmp_path / "logs")]) == 0
    assert [p.name for p in temporary.iterdir() if p.name.startswith("SB3-")] == []


@pytest.mark.parametrize("where", ["checks", "storage"])
def test_ctrl_c_before_the_first_trial_is_one_line_and_exit_130(tmp_path, space, capsys, monkeypatch, where):
    """Ctrl-C while the command line was checked (the search space's bounds take seconds) or
    while the study's storage was opened escaped main() as a traceback of wherever it was."""
    import os
    import signal

    import agents.optimize

    def interrupt(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # as a Ctrl-C at the terminal

    if where == "checks":
        monkeypatch.setattr(train, "check_device", interrupt)
    else:
        monkeypatch.setattr(agents.optimize, "open_storage", interrupt)
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        rc = train.main([*TINY, "--n-trials", "1", "--search-space", space, "-f", str(tmp_path / "logs")])
    except KeyboardInterrupt:
        pytest.fail(f"Ctrl-C in the {where} escaped train.main as a traceback")
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    err = capsys.readouterr().err
    assert rc == 130 and "interrupted" in err and "Traceback" not in err
    assert not (tmp_path / "logs" / "optuna").exists() or not any((tmp_path / "logs" / "optuna").rglob("*.csv"))


def test_trial_lines_go_above_the_progress_bar(tmp_path, space, capsys):
    """-optimize -v 1 -P: the '[optimize] trial N: ...' lines were plain prints, drawn on the line
    of Optuna's bar (stderr) on a terminal; now tqdm.write clears the bar, writes, redraws it."""
    from tqdm.auto import tqdm

    from agents.callbacks import TrialEvaluation

    class Trial:
        number = 3

        def report(self, value, step):
            pass

    with tqdm(total=2, file=sys.stderr):  # Optuna's bar: on stderr, as a terminal shows both streams
        TrialEvaluation(Trial(), lambda m: (0.0, {}), [1, 2], verbose=1, progress=True)._report(1.5)
        out, err = capsys.readouterr()
    assert out == "[optimize] trial 3: 1.5000 mm after 0 steps\n"
    assert err.count("0/2") == 2 and "\r" + " " * 20 in err  # drawn, cleared for the line, redrawn under it
    # the whole command, the bar on and off: the lines are in stdout, the bar on stderr only
    for flag in ("-P", "--no-progress"):
        assert train.main([*TINY, "-v", "1", flag, "--n-trials", "1", "--search-space", space,
                           "-f", str(tmp_path / flag), "--no-optim-plots"]) == 0
        out, err = capsys.readouterr()
        assert "[optimize] trial 0: " in out and " mm after " in out
        assert ("1/1" in err) == (flag == "-P") and "1/1" not in out


def test_the_reports_plots_silence_only_optunas_experimental_notice(tmp_path, monkeypatch):
    """optuna.visualization.matplotlib is experimental, and that notice is silenced; any other
    warning of a plot (a deprecated argument, say) reaches the caller. All warnings were silenced."""
    import optuna.visualization.matplotlib as ovm

    history = ovm.plot_optimization_history

    def history_with_a_deprecated_argument(study):
        warnings.warn("an argument of plot_optimization_history is deprecated", DeprecationWarning, stacklevel=2)
        return history(study)

    monkeypatch.setattr(ovm, "plot_optimization_history", history_with_a_deprecated_argument)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    study.optimize(lambda t: t.suggest_float("x", 0.0, 1.0) + t.suggest_int("n", 1, 4), n_trials=6)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        written = _plots(study, tmp_path, verbose=0)
    assert [p.name for p in written] == ["history.png", "importances.png", "parallel_coordinates.png"]
    # a ResourceWarning is another test's psycopg connection collected meanwhile, not the plots'
    assert [(type(w.message), str(w.message)) for w in caught if not issubclass(w.category, ResourceWarning)] == [
        (DeprecationWarning, "an argument of plot_optimization_history is deprecated")]


def test_a_parameter_every_trial_drew_alike_plots_without_a_warning(tmp_path):
    """Two trials with one parameter at the same value (an enqueued or a narrow one): matplotlib
    warned of identical y limits in the parallel-coordinate plot (and widens the axis itself)."""
    study = optuna.create_study()
    for b in (1.0, 2.0):
        study.enqueue_trial({"a": 0.5, "b": b})
    study.optimize(lambda t: t.suggest_float("a", 0.0, 1.0) + t.suggest_float("b", 0.0, 3.0), n_trials=2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        written = _plots(study, tmp_path, verbose=0)
    assert "parallel_coordinates.png" in [p.name for p in written]
    # (a ResourceWarning of another test's connection collected meanwhile is not the plot's)
    assert [str(w.message) for w in caught if issubclass(w.category, UserWarning)] == []


def test_the_parallel_coordinate_plot_keys_long_values_and_labels_the_objective(tmp_path, monkeypatch):
    """The shipped PPO space's policy_kwargs choices (90-character strings) were the tick labels
    of their axis: the plot shrank to a third of the figure beside them, and its parameter
    names overlapped. Each long value is a key on its axis, spelled out under the plot; the
    figure is an inch wide a parameter; the objective is named with its unit."""
    import matplotlib.pyplot as plt

    choices = yaml.safe_load((ROOT / "agents" / "hyperparams" / "search_spaces.yml").read_text())["ppo"]["policy_kwargs"]["choices"]
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    study.optimize(lambda t: t.suggest_float("x", 0.0, 1.0) + len(t.suggest_categorical("policy_kwargs", choices)), n_trials=8)
    closed = []  # the figures _plots drew, in order
    close = plt.close

    def kept(fig=None):
        closed.append(fig)
        close(fig)

    monkeypatch.setattr(plt, "close", kept)
    written = _plots(study, tmp_path, verbose=0)
    assert [p.name for p in written][-1] == "parallel_coordinates.png"
    fig = closed[-1]
    ax = fig.axes[0]
    assert ax.get_title() == "Parallel Coordinate Plot"
    names = [t.get_text() for t in ax.get_xticklabels()]
    assert names == ["mean RMS gap error [mm]", "policy_kwargs", "x"]
    ticks = [t.get_text() for a in fig.axes for t in a.get_yticklabels()]
    assert ticks and max(len(t) for t in ticks) <= 24, ticks  # agents.optimize.LONGEST_TICK_LABEL
    note = "\n".join(t.get_text() for t in fig.texts)
    drawn = sorted({t.get_text() for a in fig.axes for t in a.get_yticklabels() if t.get_text().startswith("[")})
    assert drawn and all(f"policy_kwargs {k}: " in note for k in drawn)
    assert {line.split(": ", 1)[1] for line in note.splitlines()} <= set(choices)
    assert any(a.get_ylabel() == "mean RMS gap error [mm]" for a in fig.axes)  # the colour bar
    assert fig.get_figwidth() >= len(names) and fig.get_figwidth() >= 10
