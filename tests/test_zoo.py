"""rl-baselines3-zoo itself on MagLev-v0 (the optional ``zoo`` extra): a smoke run of its own
train.py with ``--gym-packages maglev_gym`` and the zoo-format file agents/hyperparams/zoo/ppo.yml,
when rl_zoo3 is installed (``pip install -e ".[zoo]"``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_rl_zoo3_trains_maglev(tmp_path, monkeypatch):
    pytest.importorskip("rl_zoo3", reason="the optional zoo extra (pip install -e '.[zoo]') is not installed")
    from rl_zoo3.train import train as zoo_train
    from stable_baselines3 import PPO

    from maglev_gym.envs import MagLevVectorEnv

    monkeypatch.setattr(sys, "argv", [
        "rl_zoo3.train", "--algo", "ppo", "--env", "MagLev-v0", "--gym-packages", "maglev_gym", "-n", "256",
        "-conf", str(ROOT / "agents" / "hyperparams" / "zoo" / "ppo.yml"), "-f", str(tmp_path), "--seed", "0",
        "--eval-freq", "-1", "--save-freq", "-1", "-params", "n_envs:4", "n_steps:64", "batch_size:64", "n_epochs:1",
        "--verbose", "0"])
    zoo_train()
    [run] = (tmp_path / "ppo").glob("MagLev-v0_*")
    model = PPO.load(run / "MagLev-v0.zip", device="cpu")
    assert model.observation_space.shape == (64,)  # the zoo's frame stack: 8 frames of 8
    assert (run / "MagLev-v0" / "vecnormalize.pkl").is_file()
    env = MagLevVectorEnv(num_envs=2)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(np.tile(obs, (1, 8)), deterministic=True)
    assert action.shape == (2, 1) and np.all(np.abs(action) <= 1.0)  # RescaleAction: the agent acts in [-1, 1]


def test_rl_zoo3_enjoy_and_record_video_import():
    """The zoo's enjoy and record_video import ``requests`` (rl_zoo3.load_from_hub), which rl_zoo3
    does not declare and huggingface_hub >= 1.0 no longer brings: the zoo extra installs it."""
    pytest.importorskip("rl_zoo3", reason="the optional zoo extra (pip install -e '.[zoo]') is not installed")
    import rl_zoo3.enjoy  # noqa: F401
    import rl_zoo3.record_video  # noqa: F401


def test_rl_zoo3_trains_maglev_sac(tmp_path, monkeypatch):
    """agents/hyperparams/zoo/sac.yml trains in the zoo: SAC (off-policy) with VecNormalize and the
    zoo's own frame_stack fails (the replay buffer gets VecNormalize's unstacked observations,
    stable-baselines3#693), so the file stacks per env; the model observes 8 frames of 8."""
    pytest.importorskip("rl_zoo3", reason="the optional zoo extra (pip install -e '.[zoo]') is not installed")
    from rl_zoo3.train import train as zoo_train
    from stable_baselines3 import SAC

    monkeypatch.setattr(sys, "argv", [
        "rl_zoo3.train", "--algo", "sac", "--env", "MagLev-v0", "--gym-packages", "maglev_gym", "-n", "64",
        "-conf", str(ROOT / "agents" / "hyperparams" / "zoo" / "sac.yml"), "-f", str(tmp_path), "--seed", "0",
        "--eval-freq", "-1", "--save-freq", "-1", "-params", "n_envs:2", "learning_starts:16", "buffer_size:1000",
        "batch_size:16", "gradient_steps:1", "--verbose", "0"])
    zoo_train()
    [run] = (tmp_path / "sac").glob("MagLev-v0_*")
    model = SAC.load(run / "MagLev-v0.zip", device="cpu")
    assert model.observation_space.shape == (64,)
    assert model.replay_buffer is None or model.replay_buffer.observations.shape[-1] == 64
    assert (run / "MagLev-v0" / "vecnormalize.pkl").is_file()
