"""rl-baselines3-zoo itself on MagLev-v0 (the optional ``zoo`` extra): a smoke run of its own
train.py with ``--gym-packages maglev_gym`` and the zoo-format file agents/hyperparams/zoo/ppo.yml,
when rl_zoo3 is installed (``pip install -e ".[zoo]"``)."""

from __future__ import annotations

import re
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


# ---- a run folder that rl_zoo3 wrote, read by the harness (no rl_zoo3 needed: its layout is faked) ----

def _as_zoo_run(ours: Path, logs: Path, entry: dict) -> Path:
    """train.py's run ``ours`` moved into rl_zoo3's layout, its YAML dumped as rl_zoo3's
    ExperimentManager dumps it: ``<env>_<n>/<env>.zip`` and ``<env>_<n>/<env>/`` holding
    ``config.yml`` (the flat entry, an OrderedDict), ``args.yml`` and ``vecnormalize.pkl``."""
    import shutil
    from collections import OrderedDict

    import yaml

    run = logs / "ppo" / "MagLev-v0_1"
    params = run / "MagLev-v0"
    params.mkdir(parents=True)
    shutil.copy(ours / "MagLev-v0.zip", run / "MagLev-v0.zip")
    shutil.copy(ours / "vecnormalize.pkl", params / "vecnormalize.pkl")
    (params / "config.yml").write_text(yaml.dump(OrderedDict(sorted(entry.items()))), encoding="utf-8")
    args = {"algo": "ppo", "env": "MagLev-v0", "env_kwargs": None, "seed": 0, "n_timesteps": 256, "trained_agent": "",
            "gym_packages": ["maglev_gym"], "hyperparams": OrderedDict(n_envs=4)}
    (params / "args.yml").write_text(yaml.dump(OrderedDict(sorted(args.items()))), encoding="utf-8")
    return run


def test_a_model_trained_by_rl_zoo3_loads_with_its_wrappers(tmp_path):
    """The zoo keeps a run's config.yml, args.yml and vecnormalize.pkl in ``<run>/<env_id>/``, as
    OrderedDicts, config.yml flat, and rebuilds zoo/ppo.yml's chain from env_wrapper
    (RescaleAction), normalize and frame_stack: such a run was loaded as a bare model (no
    VecNormalize, no frame stack: "observes shape (64,) ... gives (8,)"). It acts as the same
    network does in train.py's run with the same chain."""
    import yaml

    import train
    from agents.leaderboard import named_entry
    from agents.loading import load_model
    from agents.runs import find_runs
    from maglev_gym.envs import MagLevVectorEnv

    zoo_entry = yaml.safe_load((ROOT / "agents" / "hyperparams" / "zoo" / "ppo.yml").read_text(encoding="utf-8"))["MagLev-v0"]
    zoo_entry.update(n_envs=4, n_steps=64, batch_size=64, n_epochs=1)
    ours = {k: v for k, v in zoo_entry.items() if k != "env_wrapper"} | {"normalize_actions": True, "n_timesteps": 256}
    (tmp_path / "ours.yml").write_text(yaml.safe_dump({"MagLev-v0": ours}), encoding="utf-8")
    assert train.main(["--algo", "ppo", "--hyperparams", str(tmp_path / "ours.yml"), "-f", str(tmp_path / "ours"),
                       "--seed", "0", "--eval-freq", "-1", "--save-freq", "-1", "--no-final-eval", "--no-progress", "-v", "0"]) == 0
    run = _as_zoo_run(tmp_path / "ours" / "ppo" / "MagLev-v0_1", tmp_path / "zoo", zoo_entry)

    [found] = find_runs(tmp_path / "zoo")
    assert found.seed == 0 and found.vecnormalize_path == str(run / "MagLev-v0" / "vecnormalize.pkl")
    zoo = load_model(run / "MagLev-v0.zip")
    assert zoo.wrappers == ("normalize_actions", "normalize", "frame_stack")
    assert zoo.hyperparams.frame_stack == 8 and zoo.hyperparams.frame_stack_padding == "zero"
    reference = load_model(tmp_path / "ours" / "ppo" / "MagLev-v0_1" / "MagLev-v0.zip")
    env = MagLevVectorEnv(num_envs=3)
    obs, _ = env.reset(seed=1)
    a, b = zoo.policy(env), reference.policy(env)
    for _ in range(20):
        action = a(obs)
        np.testing.assert_allclose(action, b(obs))
        obs, *_ = env.step(action)
    assert named_entry(str(run), "mls")[0] == "ppo/MagLev-v0_1 (seed 0)"


def test_a_zoo_entry_is_translated_and_one_it_cannot_rebuild_is_refused(tmp_path):
    """zoo/sac.yml stacks per env (FrameStackObservation + FlattenObservation, gymnasium's reset
    padding) under VecNormalize; a wrapper with no equal here is a ValueError naming it, not a
    model played without it."""
    import yaml

    from agents.loading import load_model
    from agents.runs import zoo_entry

    sac = yaml.safe_load((ROOT / "agents" / "hyperparams" / "zoo" / "sac.yml").read_text(encoding="utf-8"))["MagLev-v0"]
    entry, order = zoo_entry(sac)
    assert order == ("frame_stack", "normalize") and "env_wrapper" not in entry
    assert (entry["frame_stack"], entry["frame_stack_padding"]) == (8, "reset")
    params = tmp_path / "sac" / "MagLev-v0_1" / "MagLev-v0"
    params.mkdir(parents=True)
    (params.parent / "MagLev-v0.zip").write_bytes(b"")  # refused before it is read
    (params / "args.yml").write_text(yaml.dump({"algo": "sac", "env": "MagLev-v0"}), encoding="utf-8")
    (params / "config.yml").write_text(yaml.dump({**sac, "env_wrapper": ["gymnasium.wrappers.TimeAwareObservation"]}),
                                       encoding="utf-8")
    with pytest.raises(ValueError, match=r"config.yml.*env_wrapper 'gymnasium.wrappers.TimeAwareObservation' with \{\} "
                                         r"cannot be rebuilt here; the ones that can: gymnasium.wrappers.RescaleAction"):
        load_model(params.parent / "MagLev-v0.zip")


# ---- a run folder from elsewhere: its YAML is read before anything is loaded, and must not run or hang ----

_ORDERED_DICT = "!!python/object/apply:collections.OrderedDict"


def _zoo_run_with(logs: Path, args: str, config: str) -> Path:
    params = logs / "ppo" / "MagLev-v0_1" / "MagLev-v0"
    params.mkdir(parents=True)
    (params.parent / "MagLev-v0.zip").write_bytes(b"")
    (params / "args.yml").write_text(args, encoding="utf-8")
    (params / "config.yml").write_text(config, encoding="utf-8")
    return params


@pytest.mark.parametrize("text", [
    "!!python/object/apply:os.system ['touch {marker}']\n",
    "a: !!python/object/new:os.system ['touch {marker}']\n",
    "a: !!python/name:os.system\n",
    _ORDERED_DICT + "\n- - - a\n    - !!python/object/apply:os.system ['touch {marker}']\n",
], ids=["apply", "new", "name", "inside-an-ordered-dict"])
def test_a_run_file_python_tag_other_than_the_zoo_ordered_dict_is_refused_not_run(tmp_path, text):
    import yaml

    from agents.runs import read_run_file

    marker = tmp_path / "ran"
    file = _zoo_run_with(tmp_path / "logs", "algo: ppo\n", text.format(marker=marker)) / "config.yml"
    with pytest.raises(yaml.YAMLError, match=rf"could not determine a constructor(.|\n)*{re.escape(str(file))}"):
        read_run_file(file)
    assert not marker.exists()


@pytest.mark.parametrize("argument", ["[5]", "[[[a, 1]], [[b, 2]]]", "[[[a, 1, 2]]]", "[[a]]", "[[[[k], 1]]]"])
def test_a_malformed_zoo_ordered_dict_is_a_yaml_error_naming_the_file(tmp_path, argument):
    """Not a list of [key, value] pairs: a TypeError ("'int' object is not iterable", "unhashable
    type") escaped the run discovery and stopped the leaderboard, a ValueError said "too many
    values to unpack"."""
    import yaml

    from agents.runs import find_runs, read_run_file

    params = _zoo_run_with(tmp_path / "logs", "algo: ppo\nseed: 3\n", f"{_ORDERED_DICT} {argument}\n")
    for file in (params / "config.yml", params / "args.yml"):  # (a zoo args.yml is read with its config.yml)
        with pytest.raises(yaml.YAMLError, match=rf"one list of \[key, value\] pairs(.|\n)*{re.escape(str(params / 'config.yml'))}"):
            read_run_file(file)
    [run] = find_runs(tmp_path / "logs")  # found, its files unread: loading it says what is wrong
    assert run.seed is None


_LAUGHS = "a: &a [1,1,1,1,1,1,1,1,1,1]\n" + "".join(
    f"{b}: &{b} [{','.join(['*' + a] * 10)}]\n" for a, b in zip("abcdefgh", "bcdefghi", strict=True))  # *i: 10^9 ones


@pytest.mark.parametrize(("args", "config", "bad"), [
    (_LAUGHS + "env_kwargs: {preset: *i, control_period: *i}\n", "policy: MlpPolicy\n", "args.yml"),  # a run name's repr
    ("algo: ppo\n", _LAUGHS + "residual: *i\n", "config.yml"),
    ("algo: ppo\n", "- " + _LAUGHS.replace("\n", "\n- ", _LAUGHS.count("\n") - 1), "config.yml"),  # an error's repr
    ("algo: ppo\n", "a: " + "[" * 5000 + "]" * 5000 + "\n", "config.yml"),  # a RecursionError
    ("algo: ppo\n", "a: &r [*r]\n", "config.yml"),
    ("algo: ppo\n", "a: [" + "1," * 150_000 + "]\n", "config.yml"),  # (seconds to parse)
], ids=["aliases-in-args", "aliases-in-config", "aliases-as-a-list", "nested", "itself", "300-kB"])
def test_a_huge_or_deep_run_file_is_refused_before_it_is_built(tmp_path, args, config, bad):
    """Aliases that stand for 10^9 nodes in a kB of YAML hung the leaderboard's discovery (a
    preset's str, a run name's repr, an error message's repr expanded them); nesting past
    Python's recursion limit was a RecursionError. A run file has some 150 nodes, 6 levels deep."""
    import yaml

    from agents.leaderboard import discover_entries
    from agents.runs import read_run_file

    params = _zoo_run_with(tmp_path / "logs", args, config)
    with pytest.raises(yaml.YAMLError, match=re.escape(str(params / bad))):
        read_run_file(params / bad)
    assert [name for name, _ in discover_entries(tmp_path / "logs", ())] == ["ppo/MagLev-v0_1"]
