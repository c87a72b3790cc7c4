"""train.py: smoke runs of every algorithm, the run folder, resuming, Ctrl-C, every input
checked before an env or a model exists, and trained models loaded back through their chain."""

from __future__ import annotations

import json
import os
import pickle
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

import maglev_gym
import train
from agents.hyperparameters import Hyperparams
from agents.loading import load_model
from agents.runs import find_runs
from agents.vec_env import make_vec_env_for_sb3
from agents.wrappers import wrapper_order
from maglev_gym.envs import MagLevVectorEnv

ROOT = Path(__file__).resolve().parents[1]
ENV_KW = ["--env-kwargs", "episode_seconds:0.1"]  # 50-step episodes: several end in a smoke run
COMMON = ["--seed", "0", "--n-envs", "2", "--eval-freq", "200", "--eval-episodes", "2",
          "--n-eval-envs", "2", "--save-freq", "200", "--no-progress", "-v", "0", "--no-final-eval"]
FAST = {
    "sac": ["learning_starts:100", "batch_size:32", "buffer_size:2000", "gradient_steps:1"],
    "tqc": ["learning_starts:100", "batch_size:32", "buffer_size:2000", "gradient_steps:1",
            "policy_kwargs:dict(net_arch=[16], n_critics=2, n_quantiles=5)"],
    "td3": ["learning_starts:100", "batch_size:32", "buffer_size:2000", "gradient_steps:1"],
    "ddpg": ["learning_starts:100", "batch_size:32", "buffer_size:2000", "gradient_steps:1"],
    "ppo": ["n_steps:64", "batch_size:64", "n_epochs:2"],
    "a2c": ["n_steps:8"],
}


def _run(tmp_path, algo, *extra, steps=300, params=None):
    params = FAST[algo] if params is None else params
    if not any(p.startswith("policy_kwargs") for p in params):
        params = [*params, "policy_kwargs:dict(net_arch=[16])"]
    argv = ["--algo", algo, "-n", str(steps), "-f", str(tmp_path / "logs"), *COMMON, *ENV_KW,
            "-params", *params, *extra]
    assert train.main(argv) == 0
    runs = sorted((tmp_path / "logs" / algo).glob("MagLev-v0_*"), key=lambda p: int(p.name.split("_")[-1]))
    return runs[-1]


def test_provenance_records_the_versions_of_the_packages_that_compute_the_figures():
    # the same seed and commit on another numba, torch or SB3 need not give the same bits: a
    # run's training.json and a board's results.json (both provenance()) must say which ran
    import platform

    import numba
    import stable_baselines3
    import torch

    from agents.runs import PROVENANCE_PACKAGES, provenance

    packages = provenance()["packages"]
    assert set(packages) == {"python", *PROVENANCE_PACKAGES}
    assert packages["python"] == platform.python_version() and packages["numpy"] == np.__version__
    assert packages["numba"] == numba.__version__ and packages["torch"] == torch.__version__
    assert packages["stable-baselines3"] == stable_baselines3.__version__
    json.dumps(packages)  # strict JSON: strings or null


def _strict_json(path: Path):
    """The file parsed as strict JSON: a bare NaN or Infinity is an error."""
    def refuse(token):
        raise ValueError(f"{path.name} holds {token}, which is not JSON")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


@pytest.mark.parametrize("algo", ["sac", "td3", "ddpg", "tqc", "ppo", "a2c"])
def test_smoke_every_algorithm(tmp_path, algo):
    run = _run(tmp_path, algo)
    assert run.name == "MagLev-v0_1"
    for name in ("MagLev-v0.zip", "config.yml", "args.yml", "best_model.zip",
                 "progress.csv", "evaluations.csv", "training.json"):
        assert (run / name).is_file(), name
    normalized = bool(yaml.safe_load((run / "config.yml").read_text(encoding="utf-8"))["MagLev-v0"].get("normalize"))
    assert (run / "vecnormalize.pkl").is_file() == normalized
    assert (run / "best_vecnormalize.pkl").is_file() == normalized
    assert list((run / "checkpoints").glob("rl_model_*_steps.zip"))
    args = yaml.safe_load((run / "args.yml").read_text(encoding="utf-8"))
    assert args["algo"] == algo and args["seed"] == 0 and args["n_envs"] == 2
    assert args["wrappers"] == list(wrapper_order(Hyperparams.from_entry(
        algo, yaml.safe_load((run / "config.yml").read_text(encoding="utf-8"))["MagLev-v0"])))
    config = yaml.safe_load((run / "config.yml").read_text(encoding="utf-8"))["MagLev-v0"]
    assert config["n_timesteps"] == 300
    header = (run / "evaluations.csv").read_text(encoding="utf-8").splitlines()[0]
    assert "rms_gap_error_mm" in header and "success_rate" in header
    _strict_json(run / "training.json")
    code = json.loads((run / "training.json").read_text(encoding="utf-8"))["code"]  # what code made the run
    assert code["maglev_gym"] == maglev_gym.__version__ and (code["commit"] is None or len(code["commit"]) == 40)
    # and what else a rerun needs: the packages' versions and the device torch resolved "auto" to
    assert code["packages"]["torch"] and code["packages"]["numba"] == __import__("numba").__version__
    assert json.loads((run / "training.json").read_text(encoding="utf-8"))["device"] == "cpu"
    loaded = load_model(run / "MagLev-v0.zip")
    assert loaded.algo == algo and loaded.wrappers == tuple(args["wrappers"])
    if algo == "ppo":  # a checkpoint is named after its run, as the run's own models are
        assert load_model(next((run / "checkpoints").glob("rl_model_*_steps.zip"))).name == loaded.name == "ppo/MagLev-v0_1"
    env = MagLevVectorEnv(3)
    act = loaded.policy(env)(env.reset(seed=1)[0])
    assert act.shape == (3, 1) and np.all(np.isfinite(act)) and np.all((act >= 0) & (act <= 1))


def test_tensorboard_scalars_and_run_numbering(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    first = _run(tmp_path, "sac")
    second = _run(tmp_path, "sac")
    assert (first.name, second.name) == ("MagLev-v0_1", "MagLev-v0_2")
    tb = tmp_path / "logs" / "tensorboard" / "sac" / "MagLev-v0_1"
    acc = EventAccumulator(str(tb))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for tag in ("maglev/rms_gap_error_mm", "maglev/success_rate", "maglev/ep_length",
                "maglev/mean_duty", "eval/rms_gap_error_mm", "eval/success_rate"):
        assert tag in tags, tag
    lengths = [e.value for e in acc.Scalars("maglev/ep_length")]
    assert lengths and max(lengths) <= 50


def test_resume_restores_normalisation_and_counts(tmp_path):
    first = _run(tmp_path, "ppo", steps=256)
    second = _run(tmp_path, "ppo", "--trained-agent", str(first / "MagLev-v0.zip"), steps=256)
    model1, model2 = load_model(first / "MagLev-v0.zip"), load_model(second / "MagLev-v0.zip")
    assert model2.model.num_timesteps == model1.model.num_timesteps + 256
    info = json.loads((second / "training.json").read_text(encoding="utf-8"))  # its speed counts this run's steps
    assert info["steps"] == model2.model.num_timesteps and info["steps_trained"] == 256
    # the statistics continued from the first run's, not from scratch
    counts = [pickle.loads((run / "vecnormalize.pkl").read_bytes()).obs_rms.count for run in (first, second)]
    assert counts[1] > counts[0] + 200

    runs = find_runs(tmp_path / "logs")
    assert [r.name for r in runs] == ["ppo/MagLev-v0_1", "ppo/MagLev-v0_2"]
    r = runs[0]
    assert r.algo == "ppo" and r.env_id == "MagLev-v0" and r.run_id == 1
    assert Path(r.model_path) == first / "best_model.zip"  # the periodic evaluation's choice
    assert Path(r.vecnormalize_path) == first / "best_vecnormalize.pkl"
    assert Path(r.final_model_path) == first / "MagLev-v0.zip"
    assert Path(r.final_vecnormalize_path) == first / "vecnormalize.pkl"
    assert r["algo"] == "ppo" and r.as_dict()["name"] == r.name
    assert [x.seed for x in runs] == [0, 0]  # from args.yml
    from agents.leaderboard import discover_entries

    assert [e[0] for e in discover_entries(tmp_path / "logs", builtins=())] == [
        "ppo/MagLev-v0_1 (seed 0)", "ppo/MagLev-v0_2 (seed 0)"]
    assert find_runs(tmp_path / "nowhere") == []


def test_a_saved_replay_buffer_is_continued_and_its_envs_checked(tmp_path, capsys):
    """--save-replay-buffer writes replay_buffer.pkl beside the final model; --trained-agent
    loads it, and refuses one of another --n-envs in one line, before a run folder exists."""
    first = _run(tmp_path, "sac", "--save-replay-buffer", steps=300)
    assert (first / "replay_buffer.pkl").is_file()
    second = _run(tmp_path, "sac", "--trained-agent", str(first / "MagLev-v0.zip"), steps=200)
    assert load_model(second / "MagLev-v0.zip").model.num_timesteps == 500
    argv = ["--algo", "sac", "-n", "200", "-f", str(tmp_path / "logs"), *COMMON, "--n-envs", "3", *ENV_KW,
            "-params", *FAST["sac"], "policy_kwargs:dict(net_arch=[16])", "--trained-agent", str(first / "MagLev-v0.zip")]
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        train.main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1
    assert "its replay buffer (replay_buffer.pkl) holds 2 envs' transitions; this run has --n-envs 3 (give --n-envs 2)" in err
    assert sorted(p.name for p in (tmp_path / "logs" / "sac").iterdir()) == ["MagLev-v0_1", "MagLev-v0_2"]


def test_a_continued_replay_buffer_and_entropy_coefficient_are_the_models(tmp_path, capsys, monkeypatch):
    """The loaded replay buffer replaces the one buffer_size makes: another buffer_size (which
    config.yml would record and SB3 never use) is refused by name, as a learnt entropy
    coefficient given as a fixed one and the reverse are (SB3 failed inside its loading, with
    an AttributeError or a KeyError that named neither)."""
    first = _run(tmp_path / "a", "sac", "--save-replay-buffer", steps=200)  # buffer_size 2000, the file's ent_coef auto_0.05
    fixed = _run(tmp_path / "b", "sac", steps=200, params=[*FAST["sac"], "ent_coef:0.1"])
    base = ["--algo", "sac", "-n", "100", *COMMON, *ENV_KW, "-params", *FAST["sac"], "policy_kwargs:dict(net_arch=[16])"]
    err = _refused(tmp_path, capsys, monkeypatch, [*base, "buffer_size:5000", "--trained-agent", str(first / "MagLev-v0.zip")],
                   envs_made=True)
    assert ("its replay buffer (replay_buffer.pkl) holds up to 2000 transitions; this run gives buffer_size 5000 "
            "(give buffer_size 2000)") in err
    err = _refused(tmp_path, capsys, monkeypatch, [*base, "ent_coef:0.1", "--trained-agent", str(first / "MagLev-v0.zip")],
                   envs_made=True)
    assert "ent_coef: --trained-agent" in err and "was trained with ent_coef 'auto_0.05' (learnt); this run gives 0.1" in err
    err = _refused(tmp_path, capsys, monkeypatch, [*base, "ent_coef:'auto'", "--trained-agent", str(fixed / "MagLev-v0.zip")],
                   envs_made=True)
    assert "was trained with ent_coef 0.1 (fixed); this run gives 'auto'" in err and "give ent_coef as a number" in err
    # another fixed value is a hyperparameter like any other: taken
    assert train.main([*base, "ent_coef:0.2", "-f", str(tmp_path / "c"), "--trained-agent", str(fixed / "MagLev-v0.zip")]) == 0


@pytest.mark.parametrize("algo, first", [("td3", 5000), ("ddpg", 5000), ("tqc", 5000), ("sac", 1000)])
def test_an_off_policy_run_that_ends_before_learning_starts_is_refused(tmp_path, capsys, monkeypatch, algo, first):
    """SB3 updates an off-policy network only once the model's steps pass learning_starts: the
    shipped td3, ddpg and tqc entries' 5000 with -n 2000 saved, evaluated and ranked the network
    as built (td3 and ddpg the same one), without a word; refused by name before an env exists."""
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", algo, "-n", "1000"])  # the shipped entry, 4 envs
    assert (f"learning_starts {first}: the run ends at step 1000 (-n 1000), so {algo} never updates its network "
            f"(SB3 trains after step {first})") in err
    assert f"give -n above {first} or -params learning_starts:<smaller>" in err


def test_learning_starts_counts_a_continued_models_steps_and_whole_vector_steps(tmp_path, capsys, monkeypatch):
    """A continued model's steps count towards learning_starts (SB3 goes on from them); SB3 takes
    whole rounds of train_freq vector steps, so -n 1001 on 4 envs ends at step 1004."""
    first = _run(tmp_path / "a", "td3", steps=300)
    argv = ["--algo", "td3", "-n", "200", *COMMON, *ENV_KW, "-params", *FAST["td3"], "learning_starts:1000",
            "policy_kwargs:dict(net_arch=[16])", "--trained-agent", str(first / "MagLev-v0.zip")]
    err = _refused(tmp_path, capsys, monkeypatch, argv)
    assert "learning_starts 1000: the run ends at step 500 (the model's 300 steps plus -n 200)" in err
    assert "give -n above 700" in err
    hp = Hyperparams.from_entry("td3", {"learning_starts": 1000})
    train.check_learning_starts("td3", hp, 1001, 4, 0)  # ends at 1004: one update
    with pytest.raises(SystemExit):
        train.check_learning_starts("td3", hp, 1000, 4, 0)
    with pytest.raises(SystemExit):  # train_freq 2 on 4 envs: rounds of 8 steps, so -n 993 ends at step 1000
        train.check_learning_starts("td3", hp.replace(algo_kwargs={"learning_starts": 1000, "train_freq": 2}), 993, 4, 0)
    train.check_learning_starts("td3", hp.replace(algo_kwargs={"learning_starts": 1000, "train_freq": 2}), 1001, 4, 0)


def test_a_continued_run_records_the_network_it_continued(tmp_path, capsys):
    """-i keeps the saved network (policy_kwargs are not applied, which it says only when they
    differ): config.yml records the model's policy_kwargs, not the ignored ones, so that re-used
    as --hyperparams it builds the network the model has."""
    first = _run(tmp_path, "ppo", steps=128)  # net_arch [16]
    capsys.readouterr()
    def argv(model, *params):
        return ["--algo", "ppo", "-n", "128", "-f", str(tmp_path / "logs"), *COMMON, "-v", "1", *ENV_KW,
                "-params", *FAST["ppo"], *params, "--trained-agent", str(model)]

    assert train.main(argv(first / "MagLev-v0.zip")) == 0  # the shipped file's policy_kwargs
    assert "are not applied" in capsys.readouterr().out
    second = tmp_path / "logs" / "ppo" / "MagLev-v0_2"
    assert yaml.safe_load((second / "config.yml").read_text(encoding="utf-8"))["MagLev-v0"]["policy_kwargs"] == "dict(net_arch=[16])"
    assert train.main(argv(second / "MagLev-v0.zip", "policy_kwargs:dict(net_arch=[16])")) == 0
    assert "are not applied" not in capsys.readouterr().out  # the same network: nothing to say


def test_a_dummy_vec_env_run_trains_and_saves(tmp_path):
    """--vec-env dummy: a DummyVecEnv of single envs in place of the batched one (for comparison)."""
    run = _run(tmp_path, "ppo", "--vec-env", "dummy", "--log-interval", "1", steps=128)
    assert json.loads((run / "training.json").read_text(encoding="utf-8"))["steps_trained"] == 128
    assert yaml.safe_load((run / "args.yml").read_text(encoding="utf-8"))["vec_env"] == "dummy"


@pytest.mark.parametrize("vec_env", ["native", "dummy"])
def test_max_episode_steps_in_env_kwargs_sets_the_horizon_of_either_vec_env(vec_env):
    """--env-kwargs max_episode_steps is the env's own horizon through either --vec-env, as the
    env class takes it (over episode_seconds): through gymnasium.make the dummy path's envs got
    a TimeLimit of 8 steps above an env that still truncated at its 0.01 s (5 steps)."""
    env = train.make_train_env("MagLev-v0", 2, 0, {"episode_seconds": 0.01, "max_episode_steps": 8,
                                                   "reference": 0.008}, vec_env)
    env.reset()
    ended = []  # the steps that ended an episode (a free fall: no stop within 8 steps)
    for step in range(1, 9):
        _, _, dones, infos = env.step(np.zeros((2, 1), np.float32))
        ended += [step] * int(dones.sum())
    assert ended == [8, 8]
    assert [info["TimeLimit.truncated"] for info in infos] == [True, True]
    env.close()


def test_final_evaluation_compares_with_lqr_in_strict_json(tmp_path, capsys, monkeypatch):
    """train.py's final evaluation is compare_with_baselines (the README says so); its
    evaluation.json is strict JSON: a settling time that does not exist is null, not NaN."""
    import agents.evaluation

    calls = []
    original = agents.evaluation.compare_with_baselines
    monkeypatch.setattr(agents.evaluation, "compare_with_baselines",
                        lambda *a, **k: calls.append(k) or original(*a, **k))
    run = _run(tmp_path, "ppo", "--final-eval", "--eval-scenarios", "randomized,hold",
               "--final-eval-episodes", "3", "-v", "1", steps=256)
    out = capsys.readouterr().out
    assert calls and calls[0]["scenarios"] == "randomized,hold"
    result = _strict_json(run / "evaluation.json")
    assert set(result["scenarios"]) == {"randomized", "hold"}
    rows = result["scenarios"]["randomized"]
    assert set(rows) == {"ppo/MagLev-v0_1", "ppo/MagLev-v0_1 (final)", "lqr"}
    assert result["chosen"] == "best_model.zip" and result["env_id"] == "MagLev-v0"
    assert rows["lqr"]["episodes"] == 3
    assert isinstance(result["beats_lqr"], bool)
    low, high = result["score_difference_interval"]  # the verdict's numbers, as printed
    assert low <= result["score_difference"] <= high and result["text"] in out
    # a 256-step policy loses its balls: no settling time, written as null
    assert rows["ppo/MagLev-v0_1"]["settling_time_s"] is None
    assert "lqr on randomized" in out and "RMS mm" in out
    assert find_runs(tmp_path / "logs")[0].evaluation_path == str(run / "evaluation.json")


def test_a_residual_agent_on_another_base_is_measured_against_it(tmp_path, capsys):
    """Acting 0, a residual agent on lqr-scheduled is lqr-scheduled, which beats lqr: the verdict
    against lqr alone credited it with its base's margin."""
    run = _run(tmp_path, "ppo", "--final-eval", "--eval-scenarios", "randomized", "--final-eval-episodes", "2",
               "-v", "1", steps=128, params=[*FAST["ppo"], "normalize_actions:false",
                                              "residual:dict(base='lqr-scheduled', scale=0.15)"])
    result = _strict_json(run / "evaluation.json")
    assert set(result["scenarios"]["randomized"]) >= {"lqr", "lqr-scheduled"}
    against = result["against_base"]
    assert against["base"] == "lqr-scheduled" and isinstance(against["beats"], bool)
    low, high = against["score_difference_interval"]
    assert low <= against["score_difference"] <= high and against["outcome"] in ("beats", "ties with", "loses to")
    # the table gives a verdict against each baseline: lqr, and the base
    out = capsys.readouterr().out
    assert f"{result['name']}: {against['text']}" in out and f"{result['name']}: {result['text']}" in out


def test_the_training_quality_table_reads_the_runs_verdict(tmp_path):
    """benchmarks/train_quality.py judged "beats lqr" again by its own rule (a lower mean RMS at
    a success rate no lower, no uncertainty): it shows the verdict the run's evaluation.json gives."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("train_quality", Path(train.__file__).parent / "benchmarks" / "train_quality.py")
    quality = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(quality)
    run = _run(tmp_path, "ppo", "--final-eval", "--eval-scenarios", "randomized", "--final-eval-episodes", "2",
               "-v", "0", steps=128)
    result = _strict_json(run / "evaluation.json")
    [row] = quality.collect(tmp_path / "logs", ["ppo"], [0], "randomized", False)
    assert row["outcome"] == result["outcome"]
    table = quality.report([row, {**row, "seed": 1, "outcome": "beats"}], "randomized")
    assert f"| {result['outcome']} |" in table and "| beats |" in table
    assert table.rstrip().endswith(f"| {1 + (result['outcome'] == 'beats')}/2 |")


def test_the_training_quality_summary_counts_only_the_runs_it_has_a_verdict_for():
    """train.py gives its verdict on ``randomized`` only: a table on another scenario
    (``--scenario hold``) has none per run ("-"), and its summary said "0/2 runs beating lqr",
    a judgement nobody made. It counts the runs judged, and says "-" where none was."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("train_quality", Path(train.__file__).parent / "benchmarks" / "train_quality.py")
    quality = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(quality)
    row = {"algo": "ppo", "seed": 0, "steps": 128, "wall_s": 60.0, "success": 1.0, "rms_mm": 0.3, "rms_steady_mm": 0.2,
           "lqr_success": 1.0, "lqr_rms_mm": 0.3, "outcome": None}
    assert quality.report([row, {**row, "seed": 1}], "hold").rstrip().endswith("| - |")
    mixed = quality.report([row, {**row, "seed": 1, "outcome": "beats"}, {**row, "seed": 2, "outcome": "ties with"}], "hold")
    assert mixed.rstrip().endswith("| 1/2 |")


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    """A small PPO model on MagLev-v0, one on Pendulum-v1 (another observation), and a
    corrupted copy of the first (cut in half)."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    folder = tmp_path_factory.mktemp("models")
    env = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0)
    PPO("MlpPolicy", env, n_steps=8, batch_size=16, policy_kwargs={"net_arch": [8]}, device="cpu").save(folder / "ppo.zip")
    PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=16, batch_size=16, device="cpu").save(folder / "pendulum.zip")
    data = (folder / "ppo.zip").read_bytes()
    (folder / "corrupted.zip").write_bytes(data[: len(data) // 2])
    with zipfile.ZipFile(folder / "nodata.zip", "w") as z:
        z.writestr("other.txt", "not a model")
    return folder


def _refused(tmp_path, capsys, monkeypatch, argv, envs_made=False):
    """Run train.py with ``argv``; it must exit with status 2 and one line on stderr, leaving no
    run folder, and (unless ``envs_made``) before any env or model is made. Returns that line."""
    def no_env(*args, **kwargs):
        raise AssertionError("an env was made before the checks finished")

    with monkeypatch.context() as patch, pytest.raises(SystemExit) as exc:
        if not envs_made:
            patch.setattr(train, "make_train_env", no_env)
        train.main([*argv, "-f", str(tmp_path / "logs"), "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("train.py: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert not list((tmp_path / "logs").glob("*/*_*"))  # no run folder: nothing started
    return err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--algo", "dqn"], "invalid choice: 'dqn'"),
        (["--algo", "sac", "--env-kwargs", "preset:'textbook"], "malformed value for 'preset'"),
        (["--algo", "sac", "--env-kwargs", "preset"], "expected key:value pairs"),
        (["--algo", "sac", "--env-kwargs", "no_such_option:1"], "no_such_option"),
        (["--algo", "sac", "--env-kwargs", "preset:'nope'"], "nope"),
        (["--algo", "sac", "-params", "learning_rat:0.1"], "did you mean 'learning_rate'"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(net_arch=[16]"], "policy_kwargs"),
        (["--algo", "sac", "--env", "MagLev-v9"], "unknown env"),
        (["--algo", "sac", "--hyperparams", "/no/such.yml"], "not found"),
        (["--algo", "sac", "--trained-agent", "/no/such.zip"], "--trained-agent"),
        (["--algo", "sac", "-params", "reward_shift:'x'"], "reward_shift: expected a finite number"),
        # the inputs of issue 24, each found late or not at all before
        (["--algo", "sac", "--eval-scenarios", "nope"], "--eval-scenarios: unknown scenario(s) ['nope']"),
        (["--algo", "sac", "--eval-scenarios", "rig"], "--eval-scenarios: 'rig' is in the realistic set, not in the default set played here"),
        (["--algo", "sac", "--eval-scenarios", "hold,eddy-lag,nope"],
         "--eval-scenarios: unknown scenario(s) ['nope']; 'eddy-lag' is in the realistic set, not in the default set played here; valid: ['hold'"),
        (["--algo", "ppo", "-n", "0"], "-n/--n-timesteps: expected -1 (the hyperparameter file's value) or a positive integer, got 0"),
        (["--algo", "ppo", "-n", "-5"], "got -5"),
        (["--algo", "ppo", "--n-envs", "0"], "--n-envs: expected -1 (the hyperparameter file's value) or a positive integer, got 0"),
        (["--algo", "ppo", "--n-envs", "-3"], "got -3"),
        (["--algo", "sac", "--env-kwargs", "randomize:'false'"], "randomize: expected true or false, got 'false'"),
        (["--algo", "ppo", "-params", "n_steps:0"], "n_steps: expected an integer >= 1, got 0"),
        # text and floats were coerced for these two alone (a CLI user's pass, fourteenth session)
        (["--algo", "ppo", "-params", "n_envs:'4'"], "n_envs: expected an integer >= 1, got '4'"),
        (["--algo", "ppo", "-params", "noise_type:'normal'"], "noise_type: action noise is for the off-policy algorithms"),
        (["--algo", "ppo", "-params", "n_envs:4.0"], "n_envs: expected an integer >= 1, got 4.0"),
        (["--algo", "ppo", "-params", "n_timesteps:'512'"], "n_timesteps: expected an integer >= 1 (such as 100000, 1e5 or !!float 1e5), got '512'"),
        (["--algo", "sac", "--device", "nope"], "--device: expected auto, cpu, cuda or cuda:<n>, got 'nope'"),
        (["--algo", "sac", "--seed", "-5"], "--seed: expected -1 (a random seed) or an integer in [0, 2**31 - 1], got -5"),
        (["--algo", "sac", "--final-eval-episodes", "0"], "--final-eval-episodes: expected a positive integer, got 0"),
        (["--algo", "ppo", "-params", "gamma:2"], "gamma: expected a number in [0, 1], got 2"),
        (["--algo", "sac", "-params", "gamma:2"], "gamma: expected a number in [0, 1], got 2"),  # before its reward shift
        (["--algo", "ppo", "-params", "normalize_actions:'true'"], "normalize_actions: expected true or false, got 'true'"),
        (["--algo", "ppo", "-params", "learning_rate:-1"], "learning_rate: expected a number > 0 or lin_<number > 0>, got -1"),
        (["--algo", "ppo", "-params", "policy_kwargs:dict(net_arch=[0])"], "net_arch: expected lists of layer sizes >= 1"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(activation_fn=os.system)"], "only nn.<Name>"),
        # policy_kwargs SB3 failed on once the envs were built (a TypeError naming none of them) or took silently
        (["--algo", "sac", "-params", "policy_kwargs:dict(activation_fn='relu')"],
         "policy_kwargs activation_fn: expected a torch module class made without arguments, written nn.<Name> "
         "(nn.ReLU, nn.Tanh, nn.ELU), got 'relu' (did you mean nn.ReLU?)"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(activation_fn=nn.Linear)"], "got <class 'torch.nn.modules.linear.Linear'>"),
        (["--algo", "ppo", "-params", "policy_kwargs:dict(ortho_init='no')"], "policy_kwargs ortho_init: expected true or false, got 'no'"),
        (["--algo", "ppo", "-params", "policy_kwargs:dict(use_sde=True)"], "policy_kwargs use_sde: give use_sde as a hyperparameter"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(use_sde=True)"], "policy_kwargs use_sde: give use_sde as a hyperparameter"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(net_arch=dict(pi=[64], vf=[64]))"],
         "policy_kwargs net_arch: SACPolicy takes dict(pi=[...], qf=[...]), got {'pi': [64], 'vf': [64]}"),
        (["--algo", "ppo", "-params", "policy_kwargs:dict(net_arch=dict(pi=[64], qf=[64]))"], "ActorCriticPolicy takes dict(pi=[...], vf=[...])"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(net_arch=64)"], "policy_kwargs net_arch: expected lists of layer sizes >= 1"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(optimizer_class=nn.ReLU)"], "policy_kwargs optimizer_class: expected a torch optimizer class"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(optimizer_kwargs=dict(epz=1e-5))"],
         "policy_kwargs optimizer_kwargs: unknown arguments 'epz' (did you mean 'eps'?) of Adam"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(n_critics=0)"], "policy_kwargs n_critics: expected an integer >= 1, got 0"),
        (["--algo", "sac", "-params", "policy_kwargs:dict(features_extractor_class=nn.ReLU)"], "policy_kwargs features_extractor_class"),
        (["--algo", "sac", "--env-kwargs", "sensor:{'ideal': 'no'}"], "sensor.ideal: expected true or false, got 'no'"),
        (["--algo", "sac", "--env-kwargs", "sensor:dict(ideal=nope)"], "--env-kwargs sensor: cannot read"),
        (["--algo", "sac", "--no-final-eval", "--eval-scenarios", "hold,nope"], "--eval-scenarios: unknown scenario(s) ['nope']"),
        # found by a new user's tries (2026-12-23): each ran, or failed after the run folder existed
        (["--algo", "ppo", "--n-trials", "5", "--sampler", "random"], "--n-trials, --sampler: only with -optimize"),
        (["--algo", "ppo", "--device", "meta"], "--device: expected auto, cpu, cuda or cuda:<n>, got 'meta'"),
        (["--algo", "ppo", "-tb", "__FILE__/sub"], "--tensorboard-log: '__FILE__/sub' cannot be made: '__FILE__' is a file"),
        # the folder of the algorithm's runs a file (tb27): a traceback once the envs and the model were built
        (["--algo", "ppo", "-tb", "__DIR__"], "--tensorboard-log: expected a folder, got the file '__DIR__/ppo'"),
        # options that did nothing (2026-12-23, tenth session)
        (["--algo", "ppo", "--save-replay-buffer"], "--save-replay-buffer: ppo has no replay buffer"),
        (["--algo", "sac", "--no-final-eval", "--final-eval-episodes", "3"], "--final-eval-episodes: there is no final evaluation"),
        # a CLI pass (eleventh session): an error naming nothing, an empty value read as every scenario
        (["--algo", "ppo", "-params", "gamma:abc"], "gamma: expected a number in [0, 1], got 'abc'"),
        (["--algo", "ppo", "--eval-scenarios", ""], "--eval-scenarios: expected scenario names (comma-separated) or 'all'"),
        (["--algo", "ppo", "-optimize", "--objective-scenarios", " "], "--objective-scenarios: expected scenario names"),
        # a CLI fuzz pass (cli27): torch crashed (a segmentation fault) on a huge thread count; an
        # empty file name was read as none given, the shipped file trained without a word
        (["--algo", "ppo", "--num-threads", "100000"], "--num-threads: expected -1 (torch's default) or an integer in [1, "),
        (["--algo", "ppo", "--num-threads", "0"], "(this machine's CPUs), got 0"),
        (["--algo", "ppo", "--hyperparams", ""], "--hyperparams: expected a YAML file, got an empty string"),
        (["--algo", "ppo", "-optimize", "--search-space", " "], "--search-space: expected a YAML file, got an empty string"),
    ],
)
def test_bad_arguments_fail_before_training(tmp_path, capsys, monkeypatch, argv, message):
    afile = tmp_path / "afile"
    afile.write_text("")
    folder = tmp_path / "adir"  # a folder holding files named as the algorithms' run folders
    folder.mkdir()
    (folder / "ppo").write_text("")
    argv = [a.replace("__FILE__", str(afile)).replace("__DIR__", str(folder)) for a in argv]
    err = _refused(tmp_path, capsys, monkeypatch, argv)
    assert message.replace("__FILE__", str(afile)).replace("__DIR__", str(folder)) in err
    if "dqn" in argv:
        assert "sac" in err and "tqc" in err  # the valid algorithms are listed


def test_an_env_id_with_a_namespace_is_refused_before_training(tmp_path, capsys, monkeypatch):
    """The run folder and its model are named by the env id: ``myns/CartPole-v1`` (Gymnasium's
    namespace form, ``ALE/Pong-v5``) made ``<algo>/myns/CartPole-v1_1/``, trained, and then
    failed to save ``myns/CartPole-v1.zip`` in it (FileNotFoundError): the training was lost."""
    import gymnasium as gym

    env_id = "maglev-test-ns/CartPole-v1"
    gym.register(env_id, entry_point="gymnasium.envs.classic_control.cartpole:CartPoleEnv", max_episode_steps=50)
    try:
        hp = tmp_path / "hp.yml"
        hp.write_text(f"{env_id}:\n  policy: MlpPolicy\n  n_timesteps: 128\n")
        err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "ppo", "--env", env_id, "--hyperparams", str(hp)])
    finally:
        del gym.registry[env_id]
    assert f"--env: {env_id!r} has a namespace" in err
    assert not (tmp_path / "logs").exists() or not list((tmp_path / "logs").rglob("args.yml"))


def test_a_trained_agent_of_another_env_is_refused_naming_both(tmp_path, capsys, monkeypatch, model_files):
    """A MagLevTwoCoil-v0 run continued without ``--env`` (so on MagLev-v0) failed only when the
    chain was built, on the VecNormalize statistics' shapes ``(10,) != (8,)``."""
    run = tmp_path / "MagLevTwoCoil-v0_1"
    run.mkdir()
    shutil.copy(model_files / "ppo.zip", run / "MagLevTwoCoil-v0.zip")
    (run / "args.yml").write_text("algo: ppo\nenv_id: MagLevTwoCoil-v0\n")
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "ppo", "--trained-agent", str(run / "MagLevTwoCoil-v0.zip")])
    assert "was trained on MagLevTwoCoil-v0, not MagLev-v0 (continue it with --env MagLevTwoCoil-v0)" in err


def test_bad_trained_agents_fail_before_training(tmp_path, capsys, monkeypatch, model_files):
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "sac", "--trained-agent", str(model_files / "ppo.zip")])
    assert "holds a ppo model, not sac (continue it with --algo ppo)" in err
    for name in ("corrupted.zip", "nodata.zip"):
        err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "ppo", "--trained-agent", str(model_files / name)])
        assert f"{name} is not a Stable-Baselines3 model file" in err
    # SB3's episodic training with several envs: refused with the other values, before any env is made
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "sac", "--n-envs", "2", "-params", "train_freq:[1,'episode']"])
    assert "train_freq (1, 'episode') counts episodes, which SB3 does with one env only" in err
    # the right algorithm, another observation: refused once the envs exist, before a model or run folder
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "ppo", "--trained-agent", str(model_files / "pendulum.zip"),
                                                   "-params", "normalize:False"], envs_made=True)
    assert "observes shape (3,), this run's env gives (64,)" in err
    # a normalised run without its statistics would start fresh ones under a model that learnt on others
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "ppo", "--trained-agent", str(model_files / "ppo.zip")])
    assert "no VecNormalize statistics (vecnormalize.pkl) lie beside the model" in err


def test_a_model_given_relative_or_without_zip_is_found_and_named_by_its_folder(tmp_path, monkeypatch, model_files):
    """A model given relative to the current folder was named ``ppo/`` (the name of the parent
    ``.``: in the leaderboard's messages and the exported C's header), and one given without
    ``.zip`` whose name holds a dot (``m v1.5``: SB3's convention) was not found (its ``.5``
    was taken for a suffix and replaced)."""
    import warnings

    from agents.evaluation import policies

    folder = tmp_path / "run #1 (copy)"
    (folder / "checkpoints").mkdir(parents=True)
    shutil.copy(model_files / "ppo.zip", folder / "m v1.5.zip")
    shutil.copy(model_files / "ppo.zip", folder / "checkpoints" / "rl_model_8_steps.zip")
    monkeypatch.chdir(folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # a bare model: no run files beside it
        for given in ("m v1.5.zip", "m v1.5", "./m v1.5", "checkpoints/rl_model_8_steps.zip"):
            loaded = load_model(given)
            assert loaded.name == "ppo/run #1 (copy)", given
        assert load_model("m v1.5").model_path.name == "m v1.5.zip"
    assert policies.resolve("m v1.5").source == "m v1.5.zip"


def test_a_model_in_a_filesystem_root_is_named_by_its_file():
    """A model in a filesystem root ("/model.zip", a container's mount) has a folder without a
    name: it was named "ppo/", as a model in the current folder was."""
    from agents.loading import _run_name

    assert _run_name(Path("/model.zip")) == "model"
    assert _run_name(Path("/checkpoints/rl_model_8_steps.zip")) == "rl_model_8_steps"
    assert _run_name(Path("/logs/ppo/MagLev-v0_1/checkpoints/rl_model_8_steps.zip")) == "MagLev-v0_1"


def test_a_model_of_another_algorithm_is_named_not_taken_for_a2c(tmp_path, capsys, monkeypatch):
    """A DQN or TRPO model file (TRPO shares SB3's ActorCriticPolicy with PPO and A2C) was read
    as a2c: train.py said to continue it with --algo a2c, whose load then failed with a TypeError."""
    import gymnasium as gym
    from sb3_contrib import TRPO
    from stable_baselines3 import DQN

    from agents.algorithms import model_file_algo

    DQN("MlpPolicy", gym.make("CartPole-v1"), learning_starts=0, buffer_size=100,
        policy_kwargs={"net_arch": [8]}, device="cpu").save(tmp_path / "dqn.zip")
    TRPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=16, batch_size=16, policy_kwargs={"net_arch": [8]},
         device="cpu").save(tmp_path / "trpo.zip")
    for name, module in (("dqn", "stable_baselines3.dqn.policies"), ("trpo", "stable_baselines3.common.policies")):
        with pytest.raises(ValueError, match=rf"holds a model of another algorithm than a2c, .* \(its policy class is from {module}\)"):
            model_file_algo(tmp_path / f"{name}.zip")
        err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "ppo", "--trained-agent", str(tmp_path / f"{name}.zip")])
        assert "another algorithm than a2c, ddpg, ppo, sac, td3, tqc" in err and "--algo a2c" not in err


def test_a_model_with_a_policy_class_of_its_own_is_read_by_its_algorithm(tmp_path):
    """A PPO or SAC model built on the user's subclass of SB3's policy (its class from another
    module than SB3's) is its algorithm's: the harness and load_model read it so (it was
    refused as another algorithm's, PPO's once read right)."""
    import gymnasium as gym
    from stable_baselines3 import A2C, PPO, SAC, TD3
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy
    from stable_baselines3.td3.policies import TD3Policy

    from agents.algorithms import model_file_algo

    own = {base: type(f"Own{base.__name__}", (base,), {"__module__": "my_policies"})
           for base in (ActorCriticPolicy, SACPolicy, TD3Policy)}
    env = gym.make("Pendulum-v1")
    for cls, base, kwargs, algo in ((PPO, ActorCriticPolicy, {"n_steps": 16, "batch_size": 16}, "ppo"),
                                    (A2C, ActorCriticPolicy, {"n_steps": 16}, "a2c"),
                                    (SAC, SACPolicy, {"buffer_size": 100}, "sac"),
                                    (TD3, TD3Policy, {"buffer_size": 100}, "td3")):
        cls(own[base], env, policy_kwargs={"net_arch": [8]}, device="cpu", **kwargs).save(tmp_path / f"{algo}.zip")
        assert model_file_algo(tmp_path / f"{algo}.zip") == algo


def test_the_optimisation_only_options_are_the_parsers_optimisation_group():
    parser = train.build_parser()
    group = next(g for g in parser._action_groups if g.title.startswith("hyperparameter optimisation"))
    dests = [a.dest for a in group._group_actions if a.dest != "optimize"]
    assert dests == list(train.OPTIMIZE_ONLY)
    flags = {a.dest: a.option_strings[-1] for a in group._group_actions}
    assert all(train.OPTIMIZE_ONLY[d] == flags[d] for d in dests)


def test_a_step_budget_reads_as_the_zoo_writes_it():
    """rl-zoo's ``!!float 1e5`` and YAML's untagged ``1e5`` (text) are budgets; other text is not."""
    for value in (100000, 1e5, "1e5", "1E+5", "1.0e5"):
        assert Hyperparams.from_entry("ppo", {"n_timesteps": value}).n_timesteps == 100000
    for value in ("100000", "1e5 steps", True, 1e5 + 0.5):
        with pytest.raises(ValueError, match="n_timesteps: expected an integer >= 1"):
            Hyperparams.from_entry("ppo", {"n_timesteps": value})


@pytest.mark.parametrize(("entry", "message"), [
    # YAML keys that are numbers, bools (yes: under YAML 1.1) or null: difflib's and sorted()'s TypeErrors
    ({1: 2}, "unknown ppo hyperparameters: 1"),
    ({True: 2}, "unknown ppo hyperparameters: True"),
    ({None: 2, "gama": 0.9}, "unknown ppo hyperparameters: None, 'gama'"),
    ({"normalize": {1: 2, "norm_ob": True}}, r"normalize: unknown VecNormalize arguments 1, 'norm_ob'"),
    ({"policy_kwargs": {1: 2, "net_arc": [8]}}, r"policy_kwargs: unknown arguments 1, 'net_arc'"),
    ({"residual": {1: 2, "bse": "lqr"}}, r"residual: unknown keys \[1, 'bse'\]"),
    # a list or mapping where the policy's name goes: TypeError unhashable type
    ({"policy": ["MlpPolicy"]}, r"policy: expected one of \[.*\], got \['MlpPolicy'\]"),
])
def test_a_hyperparameter_entry_with_odd_yaml_keys_or_values_is_refused_naming_them(entry, message):
    with pytest.raises(ValueError, match=message):
        Hyperparams.from_entry("ppo", entry)


@pytest.mark.parametrize(("algo", "policy_kwargs", "message"), [
    # a hyperparameter file's mapping: YAML gives text where the zoo's dict(...) string gives a class
    ("sac", {"activation_fn": "nn.ReLU"}, r'a class is named inside a dict\(...\) string only: policy_kwargs: "dict\(activation_fn=nn.ReLU\)"'),
    ("ppo", {"optimizer_kwargs": {"lr": 1e-3}}, "policy_kwargs optimizer_kwargs: 'lr' is set by SB3 from the learning_rate hyperparameter"),
    ("sac", {"net_arch": {"pi": [64]}}, r"SACPolicy takes dict\(pi=\[...\], qf=\[...\]\)"),
    ("tqc", {"n_quantiles": 0}, "policy_kwargs n_quantiles: expected an integer >= 1, got 0"),
])
def test_bad_policy_kwargs_in_a_file_are_refused_naming_them(algo, policy_kwargs, message):
    with pytest.raises(ValueError, match=message):
        Hyperparams.from_entry(algo, {"policy_kwargs": policy_kwargs})


@pytest.mark.parametrize(("entry", "message"), [
    # SB3-contrib's 25 quantiles per critic, all dropped: an empty target, a NaN critic loss
    ({"top_quantiles_to_drop_per_net": 25}, "expected fewer than the 25 quantiles per critic (policy_kwargs n_quantiles), got 25"),
    # more than there are: the target silently keeps the others' quantiles from the end
    ({"top_quantiles_to_drop_per_net": 7, "policy_kwargs": "dict(n_quantiles=5)"}, "fewer than the 5 quantiles per critic"),
    # TQC's own 2 dropped of 2
    ({"policy_kwargs": "dict(n_quantiles=2)"}, "fewer than the 2 quantiles per critic (policy_kwargs n_quantiles), got 2"),
])
def test_tqc_dropping_every_quantile_is_refused(entry, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        Hyperparams.from_entry("tqc", entry)
    kept = {**entry, "top_quantiles_to_drop_per_net": 1, "policy_kwargs": "dict(n_quantiles=2)"}
    assert Hyperparams.from_entry("tqc", kept).algo_kwargs["top_quantiles_to_drop_per_net"] == 1


@pytest.mark.parametrize(("algo", "text"), [
    ("sac", "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"),
    ("sac", "dict(net_arch=dict(pi=[64], qf=[400, 300]), n_critics=2, optimizer_class=th.optim.RMSprop, optimizer_kwargs=dict(alpha=0.9))"),
    ("ppo", "dict(net_arch=[])"),  # SB3's linear policy
    ("ppo", "dict(net_arch=dict(pi=[64]), ortho_init=False, activation_fn=nn.Tanh, log_std_init=-0.5)"),  # vf: linear, as SB3 documents
    ("tqc", "dict(net_arch=[16], n_critics=2, n_quantiles=5, activation_fn=nn.LeakyReLU)"),
])
def test_the_zoos_policy_kwargs_spellings_pass(algo, text):
    assert Hyperparams.from_entry(algo, {"policy_kwargs": text}).algo_kwargs["policy_kwargs"]


def test_cuda_without_a_cuda_device_is_refused(tmp_path, capsys, monkeypatch):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "ppo", "--device", "cuda"])
    assert "--device: 'cuda', but torch sees no CUDA device here" in err


def test_continuing_inside_other_wrappers_is_refused(tmp_path, capsys, monkeypatch):
    first = _run(tmp_path / "a", "ppo", steps=128)
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "ppo", "-n", "64", *COMMON, *ENV_KW, "-params", *FAST["ppo"],
                                                   "normalize_actions:false", "--trained-agent", str(first / "MagLev-v0.zip")],
                   envs_made=True)
    assert "was trained inside the wrappers" in err and "'normalize_actions'" in err
    # the same chain with other settings: the saved statistics would not follow a new normalize
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "ppo", "-n", "64", *COMMON, *ENV_KW, "-params", *FAST["ppo"],
                                                   "normalize:dict(norm_obs=True, norm_reward=True)", "frame_stack:2",
                                                   "--trained-agent", str(first / "MagLev-v0.zip")], envs_made=True)
    assert ("was trained with frame_stack=8, normalize={'norm_obs': True, 'norm_reward': False, 'gamma': 0.98}; this run "
            "gives frame_stack=2, normalize={'norm_obs': True, 'norm_reward': True, 'gamma': 0.98}") in err
    # a default spelled out is the same setting (a reviewer's find): the run continues
    assert train.main(["--algo", "ppo", "-n", "64", "-f", str(tmp_path / "b"), *COMMON, *ENV_KW, "-params", *FAST["ppo"],
                       "normalize:dict(norm_obs=True, norm_reward=False, clip_obs=10.0)",
                       "--trained-agent", str(first / "MagLev-v0.zip")]) == 0


def test_continuing_with_another_residual_observation_is_refused_by_name(tmp_path, capsys, monkeypatch):
    # SAC normalises the stacked vector: another observe changes the shape VecNormalize's saved
    # statistics were made for, which failed as a shape mismatch before the settings were compared
    first = _run(tmp_path / "a", "sac", steps=200)
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "sac", "-n", "200", *COMMON, *ENV_KW, "-params", *FAST["sac"],
                                                   "residual:dict(base='lqr', scale=0.15, observe=True, penalty=0.02)",
                                                   "--trained-agent", str(first / "MagLev-v0.zip")], envs_made=True)
    assert "was trained with residual=ResidualSpec(base='lqr', scale=0.15, observe='only'" in err
    assert "observe=True" in err and "normalisation statistics" not in err


def test_a_hyperparameter_file_without_the_envs_entry_names_env(tmp_path, capsys, monkeypatch):
    """A study's best.yml for MagLevTwoCoil-v0 given without --env: the error said to give
    --hyperparams FILE, which was given."""
    (tmp_path / "best.yml").write_text("MagLevTwoCoil-v0:\n  n_timesteps: 300\n", encoding="utf-8")
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "sac", "--hyperparams", str(tmp_path / "best.yml")])
    assert "no hyperparameters for 'MagLev-v0'" in err and "(entries: MagLevTwoCoil-v0); --env names the entry" in err
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "td3", "--env", "MagLevTwoCoil-v0"])
    assert "(entries: MagLev-v0); give them with --hyperparams FILE" in err


@pytest.mark.parametrize("optimize", [False, True])
def test_two_coil_env_kwargs_are_checked_against_the_two_coil_plant(tmp_path, capsys, monkeypatch, optimize):
    """They were checked against MagLev-v0's: a one-coil preset passed, and the run failed once
    its env was built ("cannot build the run"), a study after its storage was made."""
    study = ["-optimize", "--n-trials", "1", "-n", "2100", "--study-name", "s"] if optimize else []
    err = _refused(tmp_path, capsys, monkeypatch, ["--algo", "sac", "--env", "MagLevTwoCoil-v0", *study,
                                                   "--env-kwargs", "preset:'hafner'"])
    assert "'preset': 'hafner'}: unknown two-coil preset 'hafner'; valid: ['mls']" in err and "cannot build" not in err
    assert not (tmp_path / "logs" / "optuna").exists()


def test_the_vecnormalize_defaults_compared_are_sb3s():
    import inspect

    from stable_baselines3.common.vec_env import VecNormalize

    defaults = {k: v.default for k, v in inspect.signature(VecNormalize.__init__).parameters.items()}
    assert all(defaults[k] == v for k, v in train.VECNORMALIZE_DEFAULTS.items())


def test_a_run_that_fails_leaves_no_run_folder(tmp_path, capsys, monkeypatch):
    logs, tb = tmp_path / "logs", tmp_path / "tb"
    # another log folder's run with the same number, sharing the TensorBoard folder: left alone
    (tb / "ppo" / "MagLev-v0_1").mkdir(parents=True)
    (tb / "ppo" / "MagLev-v0_1" / "events.out.tfevents.other").write_text("theirs")

    def failing_learn(self, *args, **kwargs):
        raise ValueError("found invalid values")  # as a diverged policy's distribution does

    from stable_baselines3 import PPO

    monkeypatch.setattr(PPO, "learn", failing_learn)
    with pytest.raises(ValueError, match="found invalid values"):
        train.main(["--algo", "ppo", "-n", "64", "--n-envs", "2", "-f", str(logs), "-tb", str(tb), "--seed", "0",
                    "--eval-freq", "0", "--save-freq", "0", "--no-progress", "-v", "0"])
    assert "the run failed after 0 steps; removed" in capsys.readouterr().err
    assert not list(logs.glob("ppo/MagLev-v0_*")) and [p.name for p in tb.glob("ppo/*")] == ["MagLev-v0_1"]
    assert (tb / "ppo" / "MagLev-v0_1" / "events.out.tfevents.other").read_text(encoding="utf-8") == "theirs"
    assert not (logs / "ppo").exists()  # no empty algorithm folder either


def test_ctrl_c_in_the_final_evaluation_keeps_the_run_without_evaluation(tmp_path, capsys, monkeypatch):
    logs = tmp_path / "my logs #1"  # the command the message gives is quoted: it runs as copied

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(train, "final_evaluation", interrupted)
    rc = train.main(["--algo", "ppo", "-n", "64", "--n-envs", "2", "-f", str(logs), "--seed", "0", "--eval-freq", "0",
                     "--save-freq", "0", "--no-progress", "-v", "0", "-params", "n_steps:32", "batch_size:32"])
    assert rc == 130
    err = capsys.readouterr().err
    assert "interrupted during the final evaluation: the run is saved, without evaluation.json" in err
    command = err.split("(python ", 1)[1].rsplit(" evaluates it)", 1)[0]
    assert shlex.split(command) == ["-m", "agents.leaderboard", "-f", str(logs)]
    run = logs / "ppo" / "MagLev-v0_1"
    assert (run / "MagLev-v0.zip").is_file() and not (run / "evaluation.json").exists()
    assert json.loads((run / "training.json").read_text(encoding="utf-8"))["interrupted"] is False


def test_progress_bar_is_drawn_on_stderr_not_into_stdout(tmp_path, capsys):
    # -P decides on stderr being a terminal, and the harness's bars are there: SB3's own bar
    # went to stdout, so `train.py > train.log` showed no bar while training and wrote it into the log
    rc = train.main(["--algo", "ppo", "-n", "64", "--n-envs", "2", "-f", str(tmp_path / "logs"), "--seed", "0",
                     "--eval-freq", "0", "--save-freq", "0", "--no-final-eval", "-P", "-v", "0",
                     "-params", "n_steps:32", "batch_size:32"])
    assert rc == 0
    out, err = capsys.readouterr()
    assert "64/64" not in out and "\u2501" not in out
    assert "100%" in err and "64/64" in err


def test_log_folder_that_is_a_file_is_refused(tmp_path, capsys, monkeypatch):
    (tmp_path / "afile").write_text("")
    with pytest.raises(SystemExit) as exc:
        train.main(["--algo", "sac", "-f", str(tmp_path / "afile"), "--no-progress"])
    assert exc.value.code == 2
    assert "--log-folder: expected a folder, got the file" in capsys.readouterr().err


def test_log_folder_holding_a_file_named_as_the_algorithm_is_refused_before_training(tmp_path, capsys, monkeypatch):
    """``<-f>/<algo>`` a file (tb27): the run folder's mkdir failed with a traceback (exit 1) once
    the envs and the model were built; now one line, before them."""
    (tmp_path / "sac").write_text("")
    monkeypatch.setattr(train, "make_train_env", lambda *a, **k: pytest.fail("an env was made before the checks"))
    with pytest.raises(SystemExit) as exc:
        train.main(["--algo", "sac", "-f", str(tmp_path), "--no-progress"])
    assert exc.value.code == 2
    assert f"--log-folder: expected a folder, got the file {str(tmp_path / 'sac')!r}" in capsys.readouterr().err


def test_ctrl_c_saves_the_model(tmp_path):
    logs = tmp_path / "logs"
    cmd = [sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "-n", "10000000", "-f", str(logs),
           "--seed", "0", "--n-envs", "2", "--eval-freq", "0", "--save-freq", "0", "--no-progress",
           "-v", "1", "-params", "n_steps:64", "batch_size:64", "n_epochs:1"]
    # started with SIGINT ignored, as a shell starts a background job (`train.py ... &`): train.py
    # must still stop on it
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        deadline = time.time() + 240
        for line in proc.stdout:
            if "total_timesteps" in line or time.time() > deadline:
                break
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=240)  # generous: a loaded 2-core CI box took > 60 s
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, out
    assert "interrupted: saving the model" in out
    run = logs / "ppo" / "MagLev-v0_1"
    assert (run / "MagLev-v0.zip").is_file() and (run / "vecnormalize.pkl").is_file()
    info = json.loads((run / "training.json").read_text(encoding="utf-8"))
    assert info["interrupted"] is True and 0 < info["steps"] < 10000000
    load_model(run / "MagLev-v0.zip")


def _same_actions(policy, model, chain, raw_obs, steps=12) -> int:
    """``policy``, fed the env's raw observations (``raw_obs()``), gives ``model``'s actions on
    SB3's wrapper ``chain`` at every step, through episode ends; the number of episode ends."""
    obs = chain.reset()
    policy.reset()
    ends = 0
    for _ in range(steps):
        expected, _ = model.predict(obs, deterministic=True)
        got = policy(raw_obs())
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
        obs, _, dones, _ = chain.step(got)
        policy.reset(dones)
        ends += int(dones.sum())
    return ends


@pytest.mark.parametrize("padding", ["zero", "reset"])
def test_frame_stack_policy_matches_vecframestack(tmp_path, padding):
    """frame_stack (zoo key) on PPO: the loaded policy gives the model's actions on SB3's own
    chain, VecNormalize (the saved statistics) then VecFrameStack (padding zero) or
    VecFrameStackReset (frame_stack_padding: reset), with reset(mask) at episode ends."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.wrappers import frame_stack

    run = _run(tmp_path, "ppo", steps=128, params=[*FAST["ppo"], "frame_stack:3", "normalize_actions:False",
                                                   f"frame_stack_padding:{padding}"])
    loaded = load_model(run / "MagLev-v0.zip")
    assert loaded.wrappers == ("normalize", "frame_stack") and loaded.hyperparams.frame_stack_padding == padding
    base = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=4, env_kwargs={"max_episode_steps": 5})
    policy = loaded.policy(base)
    assert policy.observation_space.shape == (8,)
    norm = VecNormalize.load(str(run / "vecnormalize.pkl"), base)
    norm.training = False
    stacked = frame_stack(norm, 3, padding)
    assert _same_actions(policy, loaded.model, stacked, norm.get_original_obs) >= 6


def test_off_policy_normalize_with_frame_stack_stacks_first(tmp_path):
    """SAC with normalize + frame_stack: train.py stacks, then normalises (the replay buffer
    stores VecNormalize's unnormalised observation, which must be the stacked one; the zoo's
    order fails at the first replay_buffer.add), records that order in args.yml, and the
    loaded policy follows it: the model's actions on that chain."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.wrappers import frame_stack

    run = _run(tmp_path, "sac", steps=200, params=[*FAST["sac"], "frame_stack:3", "frame_stack_padding:reset",
                                                   "normalize:dict(norm_obs=True, norm_reward=False)",
                                                   "residual:none", "reward_shift:none"])
    assert yaml.safe_load((run / "args.yml").read_text(encoding="utf-8"))["wrappers"] == ["frame_stack", "normalize"]
    loaded = load_model(run / "MagLev-v0.zip")
    base = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=4, env_kwargs={"max_episode_steps": 5})
    policy = loaded.policy(base)
    assert policy.chain.obs_rms.mean.shape == (24,)  # statistics of the stack
    stacked = frame_stack(base, 3, "reset")
    norm = VecNormalize.load(str(run / "vecnormalize.pkl"), stacked)
    norm.training = False
    newest_frame = lambda: norm.get_original_obs()[:, -8:]  # noqa: E731 - unnormalised
    assert _same_actions(policy, loaded.model, norm, newest_frame) >= 6


def test_normalize_actions_maps_the_loaded_models_actions_onto_the_duty_range(tmp_path):
    """normalize_actions: SB3 acts in [-1, 1], the env gets w = (a + 1) / 2, in training and in
    the loaded policy."""
    from stable_baselines3.common.vec_env import VecNormalize

    run = _run(tmp_path, "ppo", params=[*FAST["ppo"], "normalize_actions:True", "frame_stack:1"])
    assert yaml.safe_load((run / "config.yml").read_text(encoding="utf-8"))["MagLev-v0"]["normalize_actions"] is True
    loaded = load_model(run / "MagLev-v0.zip")
    assert (loaded.model.action_space.low, loaded.model.action_space.high) == (-1.0, 1.0)
    venv = make_vec_env_for_sb3("MagLev-v0", n_envs=4, seed=2)
    raw = venv.reset()
    norm = VecNormalize.load(str(run / "vecnormalize.pkl"), venv)
    a, _ = loaded.model.predict(norm.normalize_obs(raw), deterministic=True)
    w = loaded.policy(venv)(raw)
    np.testing.assert_allclose(w, (np.clip(a, -1, 1) + 1) / 2, rtol=1e-6, atol=1e-7)
    assert np.all((w >= 0) & (w <= 1))


def test_loaded_policy_refuses_another_observation(tmp_path):
    run = _run(tmp_path, "ppo", steps=128)
    loaded = load_model(run / "MagLev-v0.zip")
    with pytest.raises(ValueError, match=r"does not fit this env: .*shape: \(8,\) != \(4,\)"):
        loaded.policy(MagLevVectorEnv(2, obs_mode="state"))  # its statistics are of 8 components
    policy = loaded.policy(MagLevVectorEnv(2))
    with pytest.raises(ValueError, match=r"expects observations of shape \(2, 8\), got \(3, 8\)"):
        policy(np.zeros((3, 8), np.float32))
    (run / "vecnormalize.pkl").unlink()  # trained normalised, statistics gone
    (run / "best_vecnormalize.pkl").unlink(missing_ok=True)
    with pytest.raises(ValueError, match="statistics"):
        load_model(run / "MagLev-v0.zip")


def test_load_model_refuses_a_chain_its_settings_do_not_make(tmp_path):
    """args.yml's recorded wrappers and config.yml's settings of two runs (a file edited, or
    copied from another run or version): a residual recorded without its setting was built with
    the default spec (scale 0.3 for the run's own), a setting without its link dropped. Both
    are refused by name; the reward shift, which changes no action, is not compared."""
    run = _run(tmp_path, "ppo", steps=128, params=[*FAST["ppo"], "normalize_actions:False", "reward_shift:0.9",
                                                   "residual:dict(scale=0.2)"])
    args, config = run / "args.yml", run / "config.yml"
    chain = yaml.safe_load(args.read_text(encoding="utf-8"))["wrappers"]
    assert {"residual", "normalize", "reward_shift"} <= set(chain)
    saved = {args: args.read_text(encoding="utf-8"), config: config.read_text(encoding="utf-8")}
    assert load_model(run / "MagLev-v0.zip").residual.scale == 0.2

    def edited(file, change):
        data = yaml.safe_load(saved[file])
        change(data)
        file.write_text(yaml.safe_dump(data), encoding="utf-8")

    for file, change in ((config, lambda d: d["MagLev-v0"].pop("residual")),
                         (config, lambda d: d["MagLev-v0"].pop("normalize")),
                         (args, lambda d: d["wrappers"].remove("residual"))):
        edited(file, change)
        with pytest.raises(ValueError, match=r"args\.yml of .* records the wrappers .* config\.yml's settings make"):
            load_model(run / "MagLev-v0.zip")
        file.write_text(saved[file], encoding="utf-8")
    edited(config, lambda d: d["MagLev-v0"].pop("reward_shift"))
    assert load_model(run / "MagLev-v0.zip").residual.scale == 0.2


def test_fixed_seed_evaluation_plays_the_same_episodes(tmp_path):
    """MagLevEvalCallback(eval_seed=...): every periodic evaluation re-seeds the evaluation
    env, so the same policy gets the same evaluation metrics each time."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.logger import Logger

    from agents.callbacks import MagLevEvalCallback

    env = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0, env_kwargs={"max_episode_steps": 30})
    eval_env = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=1, env_kwargs={"max_episode_steps": 30})
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, learning_rate=0.0, seed=0,
                policy_kwargs={"net_arch": [8]})
    model.set_logger(Logger(None, []))  # else each learn() makes an empty tempdir/SB3-<date-time>

    def evaluations(eval_seed):
        rows = []

        class Record(MagLevEvalCallback):
            def _on_step(self):
                cont = super()._on_step()
                if self.n_calls % self.eval_freq == 0:
                    rows.append(dict(self.last_metrics))
                return cont

        cb = Record(eval_env, n_eval_episodes=2, eval_freq=16, eval_seed=eval_seed, deterministic=True, verbose=0)
        model.learn(96, callback=CallbackList([cb]))  # learning_rate 0: the policy never changes
        assert len(rows) == 3
        return [(r["rms_gap_error_mm"], r["mean_reward"]) for r in rows]

    fixed = evaluations(123)
    assert fixed[1] == fixed[0] and fixed[2] == fixed[0]
    drifting = evaluations(None)  # SB3's behaviour: the next episodes of the stream each time
    assert len(set(drifting)) > 1


def test_training_metrics_count_success_in_the_harness_band_of_the_plant():
    """The callbacks' success is the harness's: the final |error| within 0.025 of the travel
    (scenarios.success_bands: 0.5 mm on mls, 2.5 mm on khalil), whichever the env's preset."""
    from agents.callbacks import MagLevMetricsCallback, success_band_of
    from agents.evaluation.scenarios import success_bands

    for preset, band in (("mls", 5e-4), ("khalil", 2.5e-3)):
        venv = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0, env_kwargs={"preset": preset})
        assert success_band_of(venv) == pytest.approx(band) == success_bands(venv.get_attr("params")[0].z_max)["success_band"]
    from types import SimpleNamespace

    callback = MagLevMetricsCallback()
    callback.model = SimpleNamespace(get_env=lambda: venv)  # what SB3's init_callback gives it
    callback._on_training_start()
    one_mm_off = callback.tracker.update(np.array([0.011, 0.011]), np.array([0.010, 0.010]), np.array([0.3, 0.3]),
                                         np.array([True, True]), np.array([False, True]))
    assert [ok for *_, ok in one_mm_off] == [True, False]  # 1 mm off on khalil's 25 mm travel: a success unless it fell


def _train_recording_envs(tmp_path, monkeypatch, entry: dict, *extra: str) -> list[dict]:
    """Train a tiny PPO from a hyperparameter file with ``entry`` on top; the env kwargs of every
    env train.py made (training, then periodic evaluation)."""
    made = []
    original = train.make_train_env

    def recording(env_id, n_envs, seed, env_kwargs, vec_env="native"):
        made.append(dict(env_kwargs))
        return original(env_id, n_envs, seed, env_kwargs, vec_env)

    monkeypatch.setattr(train, "make_train_env", recording)
    file = tmp_path / "ppo.yml"
    file.write_text(yaml.safe_dump({"MagLev-v0": {
        "policy": "MlpPolicy", "n_steps": 32, "batch_size": 32, "n_epochs": 1,
        "policy_kwargs": "dict(net_arch=[8])", **entry}}))
    argv = ["--algo", "ppo", "-n", "64", "-f", str(tmp_path / "logs"), "--hyperparams", str(file), *COMMON, *extra]
    assert train.main(argv) == 0
    return made


def test_env_kwargs_and_eval_env_kwargs_of_a_hyperparameter_file(tmp_path, monkeypatch):
    """env_kwargs apply to the training env only, eval_env_kwargs to the periodic evaluation's
    env only (both as zoo-style dict strings); --env-kwargs goes to both, and its ``false`` is
    the bool (the text 'false' would have left the env randomising)."""
    hp = Hyperparams.from_entry("ppo", {"env_kwargs": "dict(reference=dict(profile='steps'))",
                                        "eval_env_kwargs": "dict(max_episode_steps=40)"})
    assert hp.env_kwargs == {"reference": {"profile": "steps"}}
    assert hp.eval_env_kwargs == {"max_episode_steps": 40}
    entry = {"env_kwargs": "dict(reference=dict(profile='steps', step_seconds=0.02))",
             "eval_env_kwargs": "dict(max_episode_steps=40)"}
    train_kw, eval_kw = _train_recording_envs(tmp_path, monkeypatch, entry, "--env-kwargs", "episode_seconds:0.2",
                                              "randomize:false")
    assert train_kw == {"reference": {"profile": "steps", "step_seconds": 0.02}, "episode_seconds": 0.2,
                        "randomize": False}
    assert eval_kw == {"max_episode_steps": 40, "episode_seconds": 0.2, "randomize": False}
    assert train_kw["randomize"] is False


def test_observation_keys_of_a_hyperparameter_file_reach_every_env(tmp_path, monkeypatch):
    """A key that shapes the observation (here integral_time) in the file's env_kwargs goes to the
    periodic evaluation too and into args.yml (the leaderboard rebuilds the run's env from it);
    training-only keys stay training-only."""
    entry = {"env_kwargs": "dict(integral_time=0.05, episode_seconds=0.2)"}
    train_kw, eval_kw = _train_recording_envs(tmp_path, monkeypatch, entry)
    assert train_kw == {"integral_time": 0.05, "episode_seconds": 0.2}
    assert eval_kw == {"integral_time": 0.05}
    (run,) = (tmp_path / "logs" / "ppo").iterdir()
    saved = yaml.safe_load((run / "args.yml").read_text(encoding="utf-8"))
    assert saved["env_kwargs"] == {"integral_time": 0.05}
    from agents.runs import observation_env_kwargs

    # from the run folder, a model in it, a checkpoint in its checkpoints/ folder
    assert observation_env_kwargs(run) == {"integral_time": 0.05}
    assert observation_env_kwargs(run / "MagLev-v0.zip") == {"integral_time": 0.05}
    checkpoint = run / "checkpoints" / "rl_model_8_steps.zip"
    checkpoint.parent.mkdir(exist_ok=True)
    checkpoint.touch(exist_ok=True)
    assert observation_env_kwargs(checkpoint) == {"integral_time": 0.05}
    # a built-in policy's name, a folder without args.yml
    assert observation_env_kwargs("lqr") == {} and observation_env_kwargs(tmp_path) == {}
    # the model's evaluation entry carries them, so every harness caller builds the run's env
    from agents.evaluation import default_suite, select
    from agents.evaluation.harness import env_kwargs_for
    from agents.evaluation.policies import resolve, sb3_entry

    entry = sb3_entry(run / "MagLev-v0.zip")
    assert entry.env_kwargs == {"integral_time": 0.05}
    assert resolve(str(run / "MagLev-v0.zip")).env_kwargs == {"integral_time": 0.05}
    assert resolve("lqr").env_kwargs == {}
    hold = select(default_suite("mls"), "hold")[0]
    assert env_kwargs_for(hold, required=entry.env_kwargs)["integral_time"] == 0.05


def test_the_preset_of_a_hyperparameter_file_reaches_every_env(tmp_path, monkeypatch):
    """A study on another plant writes its preset into best.yml's env_kwargs: trained from it,
    the periodic evaluation, args.yml and the final evaluation are on that plant as well."""
    entry = {"env_kwargs": "dict(preset='textbook', episode_seconds=0.2)"}
    train_kw, eval_kw = _train_recording_envs(tmp_path, monkeypatch, entry)
    assert train_kw == {"preset": "textbook", "episode_seconds": 0.2} and eval_kw == {"preset": "textbook"}
    (run,) = (tmp_path / "logs" / "ppo").iterdir()
    assert yaml.safe_load((run / "args.yml").read_text(encoding="utf-8"))["env_kwargs"] == {"preset": "textbook"}


def test_a_preset_file_is_recorded_by_its_absolute_path(tmp_path, monkeypatch):
    """A run trained on preset:'rig.yaml' recorded the path as typed: its export and the
    leaderboard failed or mislabelled it from any other folder."""
    import shutil

    from agents.leaderboard import run_entry_name
    from agents.runs import find_runs, observation_env_kwargs

    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ROOT / "data" / "uaq-levitador" / "rig.yaml", work / "rig.yaml")
    monkeypatch.chdir(work)
    run = _run(tmp_path, "ppo", "--env-kwargs", "preset:'rig.yaml'", "episode_seconds:0.1", steps=64)
    args = yaml.safe_load((run / "args.yml").read_text(encoding="utf-8"))
    assert args["env_kwargs"]["preset"] == str(work / "rig.yaml")
    assert args["preset_env"]["control_period"] == pytest.approx(0.01)  # the file's env section as the run read it
    monkeypatch.chdir(tmp_path)  # elsewhere, the same file spelt another way is the board's preset
    (found,) = find_runs(tmp_path / "logs")
    assert "trained on" not in run_entry_name(found, "work/rig.yaml")
    assert "trained on" in run_entry_name(found, "mls")
    # the file gone (a run copied to another machine): its entry still plays at the period it trained at
    (work / "rig.yaml").unlink()
    assert observation_env_kwargs(run)["control_period"] == pytest.approx(0.01)


def test_a_run_keeps_its_preset_file_by_content_moved_or_edited(tmp_path, monkeypatch, capsys):
    """A run recorded its preset file by path alone: the file edited (recalibrated) after
    training was re-read as the run's plant by -i, the export and the leaderboard without a word, and the file
    moved left -i no way on (the recorded one gone, the one given where it is now refused as
    another preset)."""
    import shutil

    from agents.export import load_target
    from agents.leaderboard import run_entry_name
    from agents.runs import find_runs
    from maglev_gym.physics.preset_file import preset_digest

    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ROOT / "data" / "uaq-levitador" / "rig.yaml", work / "rig.yaml")
    monkeypatch.chdir(work)
    run = _run(tmp_path, "ppo", "--env-kwargs", "preset:'rig.yaml'", "episode_seconds:0.1", steps=64)
    digest = preset_digest(work / "rig.yaml")
    assert yaml.safe_load((run / "args.yml").read_text(encoding="utf-8"))["preset_sha256"] == digest
    model = run / "MagLev-v0.zip"
    (work / "rig.yaml").rename(work / "moved.yaml")  # moved: -i and the export take it where it is now
    assert train.continued_env_kwargs(model, {"preset": str(work / "moved.yaml")})["preset"] == str(work / "moved.yaml")
    with pytest.raises(SystemExit):
        train.continued_env_kwargs(model, {})
    assert "does not exist here: give it where it is now" in capsys.readouterr().err
    assert load_target(run, {"preset": "moved.yaml"})[2]["preset"] == "moved.yaml"
    (found,) = find_runs(tmp_path / "logs")
    assert "trained on" not in run_entry_name(found, "moved.yaml")  # the board's file: the same content
    text = (work / "moved.yaml").read_text(encoding="utf-8")
    (work / "rig.yaml").write_text(text.replace("  m: 0.018\n", "  m: 0.019\n"), encoding="utf-8")  # edited
    assert preset_digest(work / "rig.yaml") != digest
    with pytest.raises(SystemExit):
        train.continued_env_kwargs(model, {})
    assert f"content sha256 {digest}" in capsys.readouterr().err
    with pytest.raises(ValueError, match="another plant than the model learnt"):
        load_target(run)
    assert f"trained on {work / 'rig.yaml'} as it was, sha256 {digest}" in run_entry_name(found, "rig.yaml")
    (work / "rig.yaml").write_text(text, encoding="utf-8")  # put back: the run's plant again
    assert train.continued_env_kwargs(model, {})["preset"] == str(work / "rig.yaml")


def test_a_run_on_a_recalibrated_file_takes_the_old_copy_given(tmp_path):
    """rig.yaml recalibrated in place, its old content kept as rig-old.yaml: giving the old copy
    (--env-kwargs preset:) was refused as "another plant" because the recorded path still
    exists; the copy holding the run's content is the file it trained on. Any other file given
    is still refused, naming the digest."""
    from agents.runs import trained_preset_file
    from maglev_gym.physics.preset_file import preset_digest

    text = (ROOT / "data" / "uaq-levitador" / "rig.yaml").read_text(encoding="utf-8")
    rig, old, other = tmp_path / "rig.yaml", tmp_path / "rig-old.yaml", tmp_path / "other.yaml"
    rig.write_text(text, encoding="utf-8")
    args = {"env_kwargs": {"preset": str(rig)}, "preset_sha256": preset_digest(rig)}
    assert trained_preset_file("m.zip", args, str(old)) == str(rig)  # unedited: the recorded file, whatever is given
    old.write_text(text, encoding="utf-8")
    rig.write_text(text.replace("  m: 0.018\n", "  m: 0.019\n"), encoding="utf-8")  # recalibrated in place
    other.write_text(text + "# another\n", encoding="utf-8")
    assert trained_preset_file("m.zip", args, str(old)) == str(old)
    for given in (None, "mls", str(other), str(tmp_path / "missing.yaml")):
        with pytest.raises(ValueError, match=f"content sha256 {args['preset_sha256']}"):
            trained_preset_file("m.zip", args, given)


def test_observation_key_in_eval_env_kwargs_alone_is_refused(tmp_path, capsys):
    file = tmp_path / "ppo.yml"
    file.write_text(yaml.safe_dump({"MagLev-v0": {"policy": "MlpPolicy",
                                                  "eval_env_kwargs": "dict(obs_mode='state')"}}))
    with pytest.raises(SystemExit) as exc:
        train.main(["--algo", "ppo", "-n", "64", "-f", str(tmp_path / "logs"), "--hyperparams", str(file), *COMMON])
    assert exc.value.code == 2
    assert "obs_mode" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


@pytest.mark.parametrize("name, text, match", [
    ("config.yml", "MagLev-v0: {policy: [", "config.yml of .* cannot be read: ParserError"),
    ("config.yml", "just a string", "config.yml of .* must be a YAML mapping, got str"),
    ("config.yml", "MagLev-v0: 3", "config.yml of .* holds no env entry"),
    ("args.yml", "algo: [ppo", "args.yml of .* cannot be read"),
])
def test_load_model_refuses_an_unreadable_run_file(tmp_path, model_files, name, text, match):
    """A corrupt run file used to be read as none, loading the model bare (no wrappers, the
    default hyperparameters) without a word."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "ppo.zip").write_bytes((model_files / "ppo.zip").read_bytes())
    with pytest.warns(UserWarning, match="no run files beside it .*loaded as a bare model, without wrappers or observation normalisation"):
        assert load_model(run / "ppo.zip").wrappers == ()  # no run files: a bare model
    (run / name).write_text(text)
    with pytest.raises(ValueError, match=match):
        load_model(run / "ppo.zip")
    (run / name).write_text("")  # an empty file is no file
    with pytest.warns(UserWarning, match="loaded as a bare model"):
        assert load_model(run / "ppo.zip").wrappers == ()


def test_load_model_checks_its_argument_types(model_files):
    with pytest.raises(TypeError, match="model_path must be a path .*got None"):
        load_model(None)
    with pytest.raises(TypeError, match="vecnormalize_path must be a path .*got 3"):
        load_model(model_files / "ppo.zip", vecnormalize_path=3)
    with pytest.raises(TypeError, match="device must be a str"):
        load_model(model_files / "ppo.zip", device=None)


def test_policy_of_a_single_env_asks_for_a_batched_one(model_files):
    from maglev_gym.envs import MagLevEnv

    with pytest.warns(UserWarning, match="loaded as a bare model"):
        loaded = load_model(model_files / "ppo.zip")
    with pytest.raises(TypeError, match="needs a batched env .*got MagLevEnv"):
        loaded.policy(MagLevEnv())
    policy = loaded.policy(MagLevVectorEnv(1))
    assert policy(np.zeros((1, 8), np.float32)).shape == (1, 1)


def test_a_run_shorter_than_the_checkpoint_interval_leaves_no_checkpoints_folder(tmp_path):
    """The folder comes with the first checkpoint (SB3's callback made it at the start, and a
    run that never reached --save-freq left it empty)."""
    run = _run(tmp_path, "ppo", "--save-freq", "100000", steps=128)
    assert (run / "MagLev-v0.zip").is_file() and not (run / "checkpoints").exists()


def test_a_checkpoint_continues_with_its_own_replay_buffer(tmp_path):
    from agents.runs import replay_buffer_for

    ckpt = tmp_path / "run" / "checkpoints"
    ckpt.mkdir(parents=True)
    for name in ("rl_model_400_steps.zip", "rl_model_replay_buffer_400_steps.pkl", "rl_model_800_steps.zip"):
        (ckpt / name).write_bytes(b"x")
    (tmp_path / "run" / "MagLev-v0.zip").write_bytes(b"x")
    (tmp_path / "run" / "replay_buffer.pkl").write_bytes(b"x")
    assert replay_buffer_for(ckpt / "rl_model_400_steps.zip") == ckpt / "rl_model_replay_buffer_400_steps.pkl"
    assert replay_buffer_for(ckpt / "rl_model_800_steps.zip") is None  # not the final model's buffer
    assert replay_buffer_for(tmp_path / "run" / "MagLev-v0.zip") == tmp_path / "run" / "replay_buffer.pkl"


@pytest.fixture
def ctrl_c_raises():
    """SIGINT raising KeyboardInterrupt, as in a terminal: a shell starts a background job (the
    suite run with ``&``, say) with SIGINT ignored, and a test of the handling would then see none."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_a_signal_while_files_are_written_waits_for_them(ctrl_c_raises):
    """Ctrl-C or kill inside signals_deferred: the block's files are written whole, then the
    interrupt is raised, and the handlers are the ones from before."""
    from maglev_gym.outputs import signals_deferred

    before = signal.getsignal(signal.SIGINT)
    written = []
    with pytest.raises(KeyboardInterrupt):
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGTERM)
            written.append("model")
    assert written == ["model"] and signal.getsignal(signal.SIGINT) is before
    with signals_deferred():  # nothing came: nothing raised
        written.append("again")
    assert written == ["model", "again"]
    # nested: the inner block's end delivers nothing, the outer block's writes go on
    with pytest.raises(KeyboardInterrupt):
        with signals_deferred():
            with signals_deferred():
                os.kill(os.getpid(), signal.SIGINT)
            written.append("statistics")
    assert written[-1] == "statistics"
    # a block that raises: its error, with the held signal delivered after it
    with pytest.raises(KeyboardInterrupt) as caught:
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            raise OSError("disk full")
    assert isinstance(caught.value.__context__, OSError)
    # a signal ignored before the block stays ignored
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, old)


def test_a_continued_model_keeps_its_observation_and_plant(tmp_path, capsys):
    """-i without the run's control_period or preset carries them over (said); another value is
    refused: the model would go on learning another task."""
    run = tmp_path / "ppo" / "MagLev-v0_1"
    run.mkdir(parents=True)
    (run / "MagLev-v0.zip").write_bytes(b"")
    (run / "args.yml").write_text(yaml.safe_dump({"env_kwargs": {"control_period": 0.004, "preset": "textbook",
                                                                 "episode_seconds": 0.5}}))
    model = run / "MagLev-v0.zip"
    assert train.continued_env_kwargs(model, {"randomize": False}) == {"control_period": 0.004, "preset": "textbook",
                                                                       "randomize": False}
    assert "control_period=0.004, preset='textbook' carried over" in capsys.readouterr().out
    assert train.continued_env_kwargs(model, {"control_period": 0.004}) == {"preset": "textbook", "control_period": 0.004}
    with pytest.raises(SystemExit):
        train.continued_env_kwargs(model, {"control_period": 0.002})
    assert "was trained with control_period=0.004; this run gives control_period=0.002" in capsys.readouterr().err
    # a setting args.yml leaves out is the env's default, which another value changes as well
    with pytest.raises(SystemExit):
        train.continued_env_kwargs(model, {"integral_time": 0.5})
    assert "was trained with integral_time=0.2; this run gives integral_time=0.5" in capsys.readouterr().err
    assert train.continued_env_kwargs(model, {"obs_mode": "sensor"})["obs_mode"] == "sensor"  # the default: the same


def test_a_bipolar_run_is_evaluated_continued_and_exported_on_its_drive(tmp_path, capsys, model_files):
    """A run trained on hafner's bipolar drive (its action a duty in [-1, 1]): its entry carries
    the drive's polarity, the harness merges it with a scenario's own drive settings (``delay``
    keeps it bipolar), a continued run carries its drive over, and an export that would change
    it is refused."""
    from agents.evaluation import default_suite
    from agents.evaluation.harness import env_kwargs_for
    from agents.export import load_target
    from agents.runs import observation_env_kwargs

    run = tmp_path / "ppo" / "MagLev-v0_1"
    run.mkdir(parents=True)
    (run / "MagLev-v0.zip").write_bytes((model_files / "ppo.zip").read_bytes())  # a model of one duty
    (run / "args.yml").write_text(yaml.safe_dump({"env_id": "MagLev-v0", "env_kwargs": {
        "preset": "hafner", "drive": {"bipolar": True, "pwm_bits": 8}}}))
    required = observation_env_kwargs(run)
    assert required == {"drive": {"bipolar": True}}  # the polarity, not the settings a scenario may vary
    delay = next(s for s in default_suite("hafner") if s.name == "delay")
    kw = env_kwargs_for(delay, "hafner", required=required)
    assert kw["drive"] == {**delay.env_kwargs["drive"], "bipolar": True}
    assert kw["drive"]["delay_steps"] == 1
    kw = env_kwargs_for(delay, "hafner", env_overrides={"drive": {"bipolar": True, "delay_steps": 0}})
    assert kw["drive"] == {"bipolar": True, "delay_steps": 1}  # the scenario's own field wins, the rest stays
    from maglev_gym.envs import DriveConfig

    kw = env_kwargs_for(delay, "hafner", env_overrides={"drive": DriveConfig(bipolar=True)}, required=required)
    assert kw["drive"]["bipolar"] is True and kw["drive"]["delay_steps"] == 1  # a config object merges as its fields
    tracking = next(s for s in default_suite("hafner") if s.name == "tracking")
    assert env_kwargs_for(tracking, "hafner", env_overrides={"reference": {"value": 0.004}})["reference"] == \
        tracking.env_kwargs["reference"]  # a reference is the scenario's whole (its value and profile exclude each other)
    one_way = run.parent / "MagLev-v0_2"
    one_way.mkdir()
    (one_way / "args.yml").write_text(yaml.safe_dump({"env_kwargs": {"drive": {"pwm_bits": 8}}}))
    assert observation_env_kwargs(one_way) == {"drive": {"bipolar": False}}  # a one-way run is pinned one-way
    model = run / "MagLev-v0.zip"
    assert train.continued_env_kwargs(model, {})["drive"] == {"bipolar": True, "pwm_bits": 8}
    assert "drive=" in capsys.readouterr().out
    assert train.continued_env_kwargs(model, {"drive": {"pwm_bits": 8, "bipolar": True, "delay_steps": 0}})  # the same drive
    with pytest.raises(SystemExit):
        train.continued_env_kwargs(model, {"drive": {"bipolar": False}})
    assert "was trained with drive=" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"trained with drive bipolar=True; --env-kwargs gives drive bipolar=False"):
        load_target(model, {"drive": {"bipolar": False}})
    # a model file without its run's args.yml: nothing says what it trained with, nothing refused
    with pytest.warns(UserWarning, match="no run files beside it"):
        assert load_target(model_files / "ppo.zip", {"control_period": 0.004})[2] == {"control_period": 0.004}


def _comparison(rms_mm: dict[str, list[float]], success: dict[str, list[bool]] | None = None) -> dict:
    """compare_with_baselines's result on ``randomized`` from each entry's per-episode RMS [mm]
    (and successes: all by default), ``lqr`` the baseline."""
    from agents.evaluation.metrics import summarize

    entries = {}
    for name, rms in rms_mm.items():
        ok = np.asarray((success or {}).get(name, [True] * len(rms)))
        per = {"success": ok, "rms": np.asarray(rms) * 1e-3,
               **{k: np.zeros(len(rms)) for k in ("rms_steady", "settling_time", "overshoot", "chatter", "power")}}
        entries[name] = {"score": None, "error": None, "scenarios": {"randomized": summarize(per)},
                         "per_episode": {"randomized": {"success": ok.tolist(), "rms_mm": list(rms)}}}
    return {"episodes": {"randomized": len(next(iter(rms_mm.values())))}, "baselines": ["lqr"], "entries": entries}


def test_a_verdict_on_a_few_episodes_says_so():
    """A final evaluation of 2 episodes cannot tell a trained agent from lqr (their margin is
    micrometres): the verdict's text says how many it had."""
    from agents.evaluation.compare import MIN_VERDICT_EPISODES, verdict

    def result(episodes: int) -> dict:
        lqr = list(0.11 + 0.01 * np.arange(episodes) / episodes)
        return _comparison({"sac": [x - 0.01 for x in lqr], "lqr": lqr})

    few, enough = verdict(result(2), "sac"), verdict(result(MIN_VERDICT_EPISODES), "sac")
    assert few["beats_lqr"] and "(2 episodes: too few to tell)" in few["text"] and few["episodes"] == 2
    assert enough["beats_lqr"] and "too few" not in enough["text"]


def test_the_verdict_follows_the_paired_interval_of_the_score_difference():
    """The verdict said BEATS on any lower mean RMS, with no uncertainty: a margin of micrometres
    over 100 episodes that vary by tens of them read as a win. It is the score difference with
    its paired 95 % bootstrap interval (the same seeded episodes for both): "beats" only where
    the interval lies above 0, "loses to" below, else a tie within noise; the same each time;
    zero-width against itself; and each baseline gets its line in the table."""
    from agents.evaluation import comparison_table, verdict

    rng = np.random.default_rng(0)
    lqr = 0.3 + 0.02 * rng.standard_normal(100)  # the episodes' difficulty: shared by every entry
    scatter = rng.standard_normal(100)
    result = _comparison({"better": lqr - 0.003 + 0.001 * rng.standard_normal(100),
                          "noisy": lqr - 0.003 + 0.04 * (scatter - scatter.mean()),
                          "worse": lqr + 0.003 + 0.001 * rng.standard_normal(100),
                          "lost": lqr, "lqr": lqr},
                         success={"lost": [k >= 5 for k in range(100)]})
    verdicts, outcomes = {}, {}
    for name in ("better", "noisy", "worse", "lost", "lqr"):
        verdicts[name] = v = verdict(result, name)
        low, high = v["score_difference_interval"]
        assert low <= v["score_difference"] <= high  # holds the observed difference
        assert f"score difference {v['score_difference']:+.4f} (95 % {low:+.4f} to {high:+.4f})" in v["text"]
        assert v["text"].startswith(f"{v['outcome']} lqr on randomized") and v["beats_lqr"] == (v["outcome"] == "beats")
        outcomes[name] = v["outcome"], low, high
    assert verdict(result, "noisy") == verdicts["noisy"]  # seeded: the same interval on every call
    assert outcomes["better"][0] == "beats" and outcomes["better"][1] > 0
    assert outcomes["worse"][0] == "loses to" and outcomes["worse"][2] < 0
    # the same mean margin as "better", but 40 micrometres of scatter: within noise
    assert outcomes["noisy"][0] == "ties with" and outcomes["noisy"][1] < 0 < outcomes["noisy"][2]
    assert "ties with lqr on randomized (within noise)" in verdicts["noisy"]["text"]
    assert outcomes["lost"][0] == "loses to"  # 5 balls lost of 100: 5 points
    assert outcomes["lqr"] == ("ties with", 0.0, 0.0)  # itself: every replicate's difference is 0
    # the difference is the scores' own: 100 x success - RMS [mm], the entry's minus the reference's
    lost, rows = verdicts["lost"], result["entries"]
    assert lost["score_difference"] == pytest.approx(-5.0 - rows["lost"]["scenarios"]["randomized"]["rms_mm"]
                                                     + rows["lqr"]["scenarios"]["randomized"]["rms_mm"])
    table = comparison_table({**result, "baselines": ["lqr", "better"],
                              "entries": {k: rows[k] for k in ("noisy", "better", "lqr")}})
    assert "noisy: ties with lqr on randomized" in table and "noisy: ties with better on randomized" in table
    assert "better: beats" not in table  # a baseline has none
    # without its per-episode results there is no interval: said, not guessed
    del rows["lqr"]["per_episode"]
    with pytest.raises(ValueError, match="entry 'lqr' of the result has no per-episode results on 'randomized'"):
        verdict(result, "better")


def test_a_td3_model_continues_as_ddpg_and_only_a_zip_file_is_a_model(tmp_path, capsys, monkeypatch):
    """TD3 and DDPG share a policy: either continues the other's model; another algorithm is
    refused naming the one the file holds, and a file not ending in .zip is no model file."""
    model = tmp_path / "model.zip"
    model.write_bytes(b"")
    monkeypatch.setattr(train, "model_file_algo", lambda path: "td3")
    train.check_trained_agent(model, "ddpg")
    train.check_trained_agent(model, "td3")
    with pytest.raises(SystemExit):
        train.check_trained_agent(model, "sac")
    assert "holds a td3 model, not sac" in capsys.readouterr().err
    other = tmp_path / "model.pt"
    other.write_bytes(b"")
    with pytest.raises(SystemExit):
        train.check_trained_agent(other, "td3")
    assert "expected an existing .zip model file, got" in capsys.readouterr().err


def test_env_kwargs_types_take_an_int_for_a_float_and_check_optional_fields(capsys):
    """A whole number is a valid float setting (episode_seconds: 1); an optional field
    (``int | None``) still refuses text, naming the field and its types."""
    train.check_env_kwargs("MagLev-v0", {"episode_seconds": 1, "max_episode_steps": None}, "--env-kwargs")
    with pytest.raises(SystemExit):
        train.check_env_kwargs("MagLev-v0", {"max_episode_steps": "100"}, "--env-kwargs")
    assert "max_episode_steps: expected an integer or null, got '100'" in capsys.readouterr().err


def test_ctrl_c_during_the_checks_is_one_line_and_exit_130(tmp_path, capsys, monkeypatch):
    """A Ctrl-C while the command line was checked (before any env) escaped main() as a
    traceback; it is one line, exit status 130 and no folder."""
    def interrupt(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(train, "check_device", interrupt)
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        rc = train.main(["--algo", "ppo", "-n", "64", "-f", str(tmp_path / "logs"), *COMMON])
    except KeyboardInterrupt:
        pytest.fail("Ctrl-C during the checks escaped train.main as a traceback")
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    assert rc == 130
    assert "interrupted while checking the command line: nothing written" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()


def test_a_full_disk_while_saving_leaves_no_truncated_model(tmp_path, capsys, monkeypatch):
    """The final model was written in place: a disk that filled up part way left a truncated
    MagLev-v0.zip in a run folder (found as a run by the leaderboard) and a traceback."""
    import errno

    from stable_baselines3 import PPO

    def full_disk_save(self, path, *args, **kwargs):
        Path(path).write_bytes(b"PK\x03\x04 half a model")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(PPO, "save", full_disk_save)
    logs = tmp_path / "logs"
    rc = train.main(["--algo", "ppo", "-n", "64", "--n-envs", "2", "-f", str(logs), "-tb", "", "--seed", "0",
                     "--eval-freq", "0", "--save-freq", "0", "--no-progress", "-v", "0", "--no-final-eval",
                     "-params", "n_steps:32", "batch_size:32"])
    assert rc == 1
    assert "cannot save the run: [Errno 28] No space left on device; removed" in capsys.readouterr().err
    assert not list(logs.rglob("*.zip")) and not list(logs.rglob(".*")) and find_runs(logs) == []


def test_a_save_that_fails_otherwise_leaves_no_truncated_model(tmp_path, monkeypatch):
    """A failure that is not the disk's (a model that cannot be pickled part way) propagates and
    the run folder stays for the traceback's reader; the model written part way is not there as
    its MagLev-v0.zip (staged beside it, removed): no run the leaderboard would take for one."""
    from stable_baselines3 import PPO

    def failing_save(self, path, *args, **kwargs):
        Path(path).write_bytes(b"PK\x03\x04 half a model")
        raise RuntimeError("cannot pickle the model")

    monkeypatch.setattr(PPO, "save", failing_save)
    logs = tmp_path / "logs"
    with pytest.raises(RuntimeError, match="cannot pickle the model"):
        train.main(["--algo", "ppo", "-n", "64", "--n-envs", "2", "-f", str(logs), "-tb", "", "--seed", "0",
                    "--eval-freq", "0", "--save-freq", "0", "--no-progress", "-v", "0", "--no-final-eval",
                    "-params", "n_steps:32", "batch_size:32"])
    assert not list(logs.rglob("*.zip")) and find_runs(logs) == []


def test_help_does_not_load_sb3_or_torch():
    """train.py's own comment: SB3 is imported when a run starts, so --help and a typo's error
    stay quick (agents.vec_env and agents.wrappers load SB3 and torch: 5.7 s for --help before)."""
    code = ("import sys, train\n"
            "assert not {'stable_baselines3', 'torch'} & set(sys.modules), sorted({'stable_baselines3', 'torch'} & set(sys.modules))\n"
            "try:\n    train.build_parser().parse_args(['--help'])\nexcept SystemExit:\n    pass\n"
            "assert 'torch' not in sys.modules")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]


@pytest.mark.parametrize("fails", [None, "learn", "save"], ids=["saved", "failed", "full-disk-at-save"])
def test_the_runs_progress_csv_is_closed_when_the_run_ends(tmp_path, monkeypatch, fails):
    """SB3 never closes the logger's files: progress.csv stayed open to the process's exit (a
    ResourceWarning), and in a failed run's folder while train.py removed it (on Windows an open
    file is not removed: the folder stayed). A full disk at the save removed the folder before
    the logger was closed."""
    import errno

    from stable_baselines3 import PPO
    from stable_baselines3.common import logger as sb3_logger

    opened, closed_at_discard = [], []
    init = sb3_logger.CSVOutputFormat.__init__

    def recording_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        opened.append(self)

    discard = train.discard_run

    def recording_discard(run_dir, tb_dir):
        closed_at_discard.append(all(f.file.closed for f in opened))
        discard(run_dir, tb_dir)

    monkeypatch.setattr(sb3_logger.CSVOutputFormat, "__init__", recording_init)
    monkeypatch.setattr(train, "discard_run", recording_discard)
    if fails == "learn":
        def failing_learn(self, *args, **kwargs):
            raise ValueError("found invalid values")

        monkeypatch.setattr(PPO, "learn", failing_learn)
    elif fails == "save":
        def full_disk_save(self, *args, **kwargs):
            raise OSError(errno.ENOSPC, "No space left on device")

        monkeypatch.setattr(PPO, "save", full_disk_save)
    argv = ["--algo", "ppo", "-n", "64", "--n-envs", "2", "-f", str(tmp_path / "logs"), "--seed", "0", "--eval-freq", "0",
            "--save-freq", "0", "--no-progress", "-v", "0", "--no-final-eval", "-params", "n_steps:32", "batch_size:32"]
    if fails == "learn":
        with pytest.raises(ValueError, match="found invalid values"):
            train.main(argv)
    else:
        assert train.main(argv) == (1 if fails else 0)
    assert len(opened) == 1 and opened[0].file.closed
    assert closed_at_discard == ([True] if fails else [])  # closed before its folder was removed


def test_a_model_of_another_observation_format_is_refused_where_it_is_loaded(tmp_path, capsys):
    """A run records the observation's format in args.yml; a model of another one (an older
    maglev_gym whose observation scaled a slot otherwise: same shape, another task) is refused
    by load_model (and so the harness and export) and by train.py -i, naming both formats.
    A run from before the format was recorded loads as before."""
    from maglev_gym.envs.task import OBSERVATION_FORMAT

    run = _run(tmp_path, "ppo", steps=128, params=FAST["ppo"])
    args = run / "args.yml"
    record = yaml.safe_load(args.read_text(encoding="utf-8"))
    assert record["observation_format"] == OBSERVATION_FORMAT
    load_model(run / "MagLev-v0.zip")
    for other in (OBSERVATION_FORMAT + 1, "1", True):
        args.write_text(yaml.safe_dump({**record, "observation_format": other}), encoding="utf-8")
        with pytest.raises(ValueError, match=rf"observation format {other!r} .* format {OBSERVATION_FORMAT}: .* retrain"):
            load_model(run / "MagLev-v0.zip")
    with pytest.raises(SystemExit) as exited:
        train.main(["--algo", "ppo", "-n", "64", "-i", str(run / "MagLev-v0.zip"), "-f", str(tmp_path / "more"), *COMMON])
    assert exited.value.code == 2 and "observation format True" in capsys.readouterr().err
    assert not (tmp_path / "more").exists()
    args.write_text(yaml.safe_dump({k: v for k, v in record.items() if k != "observation_format"}), encoding="utf-8")
    load_model(run / "MagLev-v0.zip")
