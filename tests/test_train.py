"""train.py and agents.sb3 loading: smoke runs of every algorithm, run folder, save/load/predict,
VecNormalize statistics, resuming, Ctrl-C, bad arguments, find_runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import train
from agents.sb3 import find_runs, load_policy, make_vec_env_for_sb3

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


@pytest.mark.parametrize("algo", ["sac", "td3", "ddpg", "tqc", "ppo", "a2c"])
def test_smoke_every_algorithm(tmp_path, algo):
    run = _run(tmp_path, algo)
    assert run.name == "MagLev-v0_1"
    for name in ("MagLev-v0.zip", "config.yml", "args.yml", "best_model.zip",
                 "progress.csv", "evaluations.csv", "training.json"):
        assert (run / name).is_file(), name
    normalized = bool(yaml.safe_load((run / "config.yml").read_text())["MagLev-v0"].get("normalize"))
    assert (run / "vecnormalize.pkl").is_file() == normalized
    assert (run / "best_vecnormalize.pkl").is_file() == normalized
    assert list((run / "checkpoints").glob("rl_model_*_steps.zip"))
    args = yaml.safe_load((run / "args.yml").read_text())
    assert args["algo"] == algo and args["seed"] == 0 and args["n_envs"] == 2
    config = yaml.safe_load((run / "config.yml").read_text())["MagLev-v0"]
    assert config["n_timesteps"] == 300
    header = (run / "evaluations.csv").read_text().splitlines()[0]
    assert "rms_gap_error_mm" in header and "success_rate" in header
    policy = load_policy(run / "MagLev-v0.zip")
    env = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=1)
    act = policy(env.reset())
    assert act.shape == (3, 1) and np.all(np.isfinite(act))
    assert policy.algo == algo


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


def test_save_load_predict_same_actions(tmp_path):
    """A model and its VecNormalize saved, then load_policy: the same deterministic actions as
    the live model on normalised observations; statistics restored exactly."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecNormalize

    env = VecNormalize(make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0), norm_reward=False)
    model = SAC("MlpPolicy", env, learning_starts=50, batch_size=32, buffer_size=1000,
                policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    model.learn(200)
    model.save(tmp_path / "m.zip")
    env.save(str(tmp_path / "vecnormalize.pkl"))

    raw = make_vec_env_for_sb3("MagLev-v0", n_envs=5, seed=3).reset()
    expected, _ = model.predict(env.normalize_obs(raw), deterministic=True)
    policy = load_policy(tmp_path / "m.zip")
    np.testing.assert_allclose(policy(raw), expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(policy(raw[0]), expected[:1], rtol=1e-5, atol=1e-6)
    # statistics restored
    np.testing.assert_array_equal(policy.obs_rms.mean, env.obs_rms.mean)
    np.testing.assert_array_equal(policy.obs_rms.var, env.obs_rms.var)
    assert policy.clip_obs == env.clip_obs
    # SB3's own loading path agrees
    loaded = SAC.load(tmp_path / "m.zip", device="cpu")
    again, _ = loaded.predict(env.normalize_obs(raw), deterministic=True)
    np.testing.assert_allclose(again, expected, rtol=1e-5, atol=1e-6)


def test_load_policy_errors(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_policy(tmp_path / "missing.zip")
    (tmp_path / "bad.zip").write_text("not a zip")
    with pytest.raises(ValueError, match="not a Stable-Baselines3 model"):
        load_policy(tmp_path / "bad.zip")


def test_resume_restores_normalisation_and_counts(tmp_path):
    first = _run(tmp_path, "ppo", steps=256)
    policy1 = load_policy(first / "MagLev-v0.zip")
    second = _run(tmp_path, "ppo", "--trained-agent", str(first / "MagLev-v0.zip"), steps=256)
    policy2 = load_policy(second / "MagLev-v0.zip")
    assert policy2.model.num_timesteps == policy1.model.num_timesteps + 256
    # the statistics continued from the first run's, not from scratch
    from agents.sb3 import load_vecnormalize_stats

    c1 = load_vecnormalize_stats(first / "vecnormalize.pkl").obs_rms.count
    c2 = load_vecnormalize_stats(second / "vecnormalize.pkl").obs_rms.count
    assert c2 > c1 + 200
    # observation-shape checks against an env with another observation
    other = make_vec_env_for_sb3("MagLev-v0", n_envs=2, env_kwargs={"obs_mode": "state"}).reset()
    with pytest.raises(ValueError, match="shape"):
        policy2(other)
    from maglev_gym.envs import MagLevVectorEnv

    with pytest.raises(ValueError, match="shape"):
        policy2.check(MagLevVectorEnv(2, obs_mode="state"))
    policy2.check(MagLevVectorEnv(2))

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


def test_final_evaluation_compares_with_lqr(tmp_path, capsys):
    run = _run(tmp_path, "ppo", "--final-eval", "--eval-scenarios", "randomized,hold",
               "--final-eval-episodes", "3", "-v", "1", steps=256)
    out = capsys.readouterr().out
    result = json.loads((run / "evaluation.json").read_text())
    assert set(result["scenarios"]) == {"randomized", "hold"}
    rows = result["scenarios"]["randomized"]
    assert set(rows) == {"ppo/MagLev-v0_1", "ppo/MagLev-v0_1 (final)", "lqr"}
    assert result["chosen"] == "best_model.zip"
    assert rows["lqr"]["episodes"] == 3
    assert isinstance(result["beats_lqr"], bool)
    assert "lqr on randomized" in out and "RMS mm" in out
    assert find_runs(tmp_path / "logs")[0].evaluation_path == str(run / "evaluation.json")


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
    ],
)
def test_bad_arguments_fail_before_training(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        train.main([*argv, "-f", str(tmp_path / "logs"), "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    if "dqn" in argv:
        assert "sac" in err and "tqc" in err  # the valid algorithms are listed
    assert not list((tmp_path / "logs").glob("*/*_*"))  # no run folder: nothing started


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
    info = json.loads((run / "training.json").read_text())
    assert info["interrupted"] is True and 0 < info["steps"] < 10000000
    load_policy(run / "MagLev-v0.zip")


@pytest.mark.parametrize("padding", ["zero", "reset"])
def test_frame_stack_policy_matches_vecframestack(tmp_path, padding):
    """frame_stack (zoo key): load_policy keeps the stack itself (reset(mask) on episode ends)
    and gives the actions of the model on the training wrapper over VecNormalize(env): SB3's
    VecFrameStack (padding zero) or VecFrameStackReset (frame_stack_padding: reset)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.sb3 import frame_stack

    run = _run(tmp_path, "ppo", steps=128, params=[*FAST["ppo"], "frame_stack:3", "normalize_actions:False",
                                                   f"frame_stack_padding:{padding}"])
    policy = load_policy(run / "MagLev-v0.zip")
    assert policy.frame_stack == 3 and policy.observation_space.shape == (8,)
    assert policy.frame_stack_padding == padding
    base = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=4, env_kwargs={"max_episode_steps": 5})
    norm = VecNormalize.load(str(run / "vecnormalize.pkl"), base)
    norm.training = False
    stacked = frame_stack(norm, 3, padding)
    obs = stacked.reset()
    policy.reset(np.ones(3, dtype=bool))
    ends = 0
    for _ in range(12):
        expected, _ = policy.model.predict(obs, deterministic=True)
        got = policy(norm.get_original_obs())
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
        obs, _, dones, _ = stacked.step(got)
        policy.reset(dones)
        ends += int(dones.sum())
    assert ends >= 6


def test_off_policy_normalize_with_frame_stack_stacks_first(tmp_path):
    """SAC with normalize + frame_stack: train.py stacks, then normalises (the replay buffer
    stores VecNormalize's unnormalised observation, which must be the stacked one; the zoo's
    order fails at the first replay_buffer.add), and load_policy, seeing statistics of the
    stacked shape, gives the model's actions on that wrapper chain."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.sb3 import frame_stack

    assert train.resolve_hyperparams("sac", {})["stack_first"]  # the order is the algorithm's
    assert not train.resolve_hyperparams("ppo", {})["stack_first"]
    run = _run(tmp_path, "sac", steps=200, params=[*FAST["sac"], "frame_stack:3", "frame_stack_padding:reset",
                                                   "normalize:dict(norm_obs=True, norm_reward=False)"])
    policy = load_policy(run / "MagLev-v0.zip")
    assert policy.stacked_stats and policy.obs_rms.mean.shape == (24,)
    assert policy.observation_space.shape == (8,)
    base = make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=4, env_kwargs={"max_episode_steps": 5})
    stacked = frame_stack(base, 3, "reset")
    norm = VecNormalize.load(str(run / "vecnormalize.pkl"), stacked)
    norm.training = False
    obs = norm.reset()
    policy.reset(np.ones(3, dtype=bool))
    ends = 0
    for _ in range(12):
        expected, _ = policy.model.predict(obs, deterministic=True)
        got = policy(norm.get_original_obs()[:, -8:])  # the newest frame, unnormalised
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
        obs, _, dones, _ = norm.step(got)
        policy.reset(dones)
        ends += int(dones.sum())
    assert ends >= 6


def test_reset_padded_frame_stack_starts_with_copies_of_the_first_frame():
    """VecFrameStackReset: an episode's stack starts as copies of its first observation (reset
    and autoreset), later frames shift in newest-last, and terminal_observation is the stack of
    the episode's last frames, as SB3's VecFrameStack builds it."""
    from agents.sb3 import VecFrameStackReset

    env = VecFrameStackReset(make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=3, env_kwargs={"max_episode_steps": 4}), 3)
    d = 8
    obs = env.reset()
    assert obs.shape == (2, 3 * d)
    np.testing.assert_array_equal(obs[:, :d], obs[:, 2 * d:])
    np.testing.assert_array_equal(obs[:, d:2 * d], obs[:, 2 * d:])
    frames = [obs[:, 2 * d:]]
    action = np.full((2, 1), 0.37, dtype=np.float32)
    for k in range(4):
        obs, _, dones, infos = env.step(action)
        if k < 3:
            frames.append(obs[:, 2 * d:])
            assert not dones.any()
            np.testing.assert_array_equal(obs[:, d:2 * d], frames[-2])  # previous frame
    assert dones.all()
    # terminal stack: the frames of steps 2, 3, 4 (the last from the adapter's terminal_observation)
    for m in range(2):
        term = infos[m]["terminal_observation"]
        np.testing.assert_array_equal(term[:d], frames[2][m])
        np.testing.assert_array_equal(term[d:2 * d], frames[3][m])
    # the new episode's stack: copies of its reset frame
    np.testing.assert_array_equal(obs[:, :d], obs[:, 2 * d:])
    with pytest.raises(ValueError, match="frame_stack_padding"):
        from agents.sb3 import frame_stack

        frame_stack(env, 3, "edge")


def test_fixed_seed_evaluation_plays_the_same_episodes(tmp_path):
    """MagLevEvalCallback(eval_seed=...): every periodic evaluation re-seeds the evaluation
    env, so the same policy gets the same evaluation metrics each time."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList

    from agents.callbacks import MagLevEvalCallback

    env = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=0, env_kwargs={"max_episode_steps": 30})
    eval_env = make_vec_env_for_sb3("MagLev-v0", n_envs=2, seed=1, env_kwargs={"max_episode_steps": 30})
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, learning_rate=0.0, seed=0,
                policy_kwargs={"net_arch": [8]})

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


def test_normalize_actions_maps_onto_the_duty_range(tmp_path):
    """normalize_actions: SB3 acts in [-1, 1], the env gets w = (a + 1) / 2; load_policy maps
    the saved model's actions back onto [0, 1] exactly as the training wrapper did."""
    from stable_baselines3 import PPO

    from agents.sb3 import VecNormalizeActions

    wrapped = VecNormalizeActions(make_vec_env_for_sb3("MagLev-v0", n_envs=3, seed=0))
    assert (wrapped.action_space.low, wrapped.action_space.high) == (-1.0, 1.0)
    np.testing.assert_allclose(wrapped.to_env(np.array([[-1.0], [0.0], [1.0], [3.0]])),
                               [[0.0], [0.5], [1.0], [1.0]])
    run = _run(tmp_path, "ppo", params=[*FAST["ppo"], "normalize_actions:True", "frame_stack:1"])
    assert yaml.safe_load((run / "config.yml").read_text())["MagLev-v0"]["normalize_actions"] is True
    model = PPO.load(run / "MagLev-v0.zip", device="cpu")
    assert (model.action_space.low, model.action_space.high) == (-1.0, 1.0)
    policy = load_policy(run / "MagLev-v0.zip")
    raw = make_vec_env_for_sb3("MagLev-v0", n_envs=4, seed=2).reset()
    a, _ = model.predict(policy.normalize(raw).astype(np.float32), deterministic=True)
    np.testing.assert_allclose(policy(raw), (np.clip(a, -1, 1) + 1) / 2, rtol=1e-6, atol=1e-7)
    assert np.all((policy(raw) >= 0) & (policy(raw) <= 1))


def test_normalize_actions_must_be_a_bool(tmp_path, capsys):
    with pytest.raises(SystemExit):
        train.main(["--algo", "ppo", "-n", "10", "-f", str(tmp_path), "-params", "normalize_actions:3"])
    assert "normalize_actions" in capsys.readouterr().err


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
    env only (both as zoo-style dict strings); --env-kwargs goes to both."""
    hp = train.resolve_hyperparams("ppo", {"env_kwargs": "dict(reference=dict(profile='steps'))",
                                           "eval_env_kwargs": "dict(max_episode_steps=40)"})
    assert hp["env_kwargs"] == {"reference": {"profile": "steps"}}
    assert hp["eval_env_kwargs"] == {"max_episode_steps": 40}
    entry = {"env_kwargs": "dict(reference=dict(profile='steps', step_seconds=0.02))",
             "eval_env_kwargs": "dict(max_episode_steps=40)"}
    train_kw, eval_kw = _train_recording_envs(tmp_path, monkeypatch, entry, "--env-kwargs", "episode_seconds:0.2")
    assert train_kw == {"reference": {"profile": "steps", "step_seconds": 0.02}, "episode_seconds": 0.2}
    assert eval_kw == {"max_episode_steps": 40, "episode_seconds": 0.2}


def test_observation_keys_of_a_hyperparameter_file_reach_every_env(tmp_path, monkeypatch):
    """A key that shapes the observation (here integral_time) in the file's env_kwargs goes to the
    periodic evaluation too and into args.yml (the leaderboard rebuilds the run's env from it);
    training-only keys stay training-only."""
    entry = {"env_kwargs": "dict(integral_time=0.05, episode_seconds=0.2)"}
    train_kw, eval_kw = _train_recording_envs(tmp_path, monkeypatch, entry)
    assert train_kw == {"integral_time": 0.05, "episode_seconds": 0.2}
    assert eval_kw == {"integral_time": 0.05}
    (run,) = (tmp_path / "logs" / "ppo").iterdir()
    saved = yaml.safe_load((run / "args.yml").read_text())
    assert saved["env_kwargs"] == {"integral_time": 0.05}
    from agents.sb3 import observation_env_kwargs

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


def test_observation_key_in_eval_env_kwargs_alone_is_refused(tmp_path, capsys):
    file = tmp_path / "ppo.yml"
    file.write_text(yaml.safe_dump({"MagLev-v0": {"policy": "MlpPolicy",
                                                  "eval_env_kwargs": "dict(obs_mode='state')"}}))
    with pytest.raises(SystemExit) as exc:
        train.main(["--algo", "ppo", "-n", "64", "-f", str(tmp_path / "logs"), "--hyperparams", str(file), *COMMON])
    assert exc.value.code == 2
    assert "obs_mode" in capsys.readouterr().err
    assert not (tmp_path / "logs").exists()
