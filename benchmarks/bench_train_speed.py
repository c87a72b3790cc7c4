"""PPO training speed: the native batched env through agents.vec_env's adapter vs a DummyVecEnv of
single envs, same n_envs, same hyperparameters (agents/hyperparams/ppo.yml), same run.

    python benchmarks/bench_train_speed.py                     # shipped ppo.yml (64 envs) + many-envs
    python benchmarks/bench_train_speed.py --configs shipped --n-envs 16 --repeats 3

Two configurations: ``shipped`` (agents/hyperparams/ppo.yml as is: 64 envs x 32 steps, 10
epochs of two 1024-sample minibatches)
and ``many-envs`` (256 envs x 32 steps, 5 epochs of 8192-sample minibatches: the
massively-parallel style of PPO, where the env is a large share of the time and the batched env
pays off most). The README's figure comes from ``--configs shipped``.

Both sides are measured alternately (``--repeats`` times each, after a warm-up) and the median
is reported, so that load from other processes hits both alike. Also reports raw env-stepping
throughput (random actions, no learning) through each VecEnv.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch as th  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

from agents.cli import ArgumentParser, line_buffered_stdout, positive_integer, thread_count  # noqa: E402
from agents.hyperparameters import Hyperparams, load_entry  # noqa: E402
from agents.vec_env import ensure_registered, make_vec_env_for_sb3  # noqa: E402
from agents.wrappers import wrap, wrapper_order  # noqa: E402


def make_env(kind: str, n_envs: int, seed: int, env_kwargs: dict | None = None):
    if kind == "native":
        return make_vec_env_for_sb3("MagLev-v0", n_envs, seed=seed, env_kwargs=env_kwargs)
    ensure_registered("MagLev-v0")
    return make_vec_env("MagLev-v0", n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)


def ppo_steps_per_second(kind: str, n_envs: int, rollouts: int, hp: Hyperparams, seed: int = 0) -> float:
    # the training pipeline of train.py: the training env's kwargs (ppo.yml's env_kwargs: 1 s
    # episodes, the steps profile), action normalisation, VecNormalize, frame stacking
    env = wrap(make_env(kind, n_envs, seed, hp.env_kwargs), hp, wrapper_order(hp))
    model = PPO(hp.policy, env, seed=seed, device="cpu", verbose=0, **hp.algo_kwargs)
    n_steps = hp.algo_kwargs["n_steps"]
    model.learn(n_steps * n_envs)  # warm-up: one rollout + update
    steps = rollouts * n_steps * n_envs
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def env_steps_per_second(kind: str, n_envs: int, steps: int = 2000, seed: int = 0) -> float:
    env = make_env(kind, n_envs, seed)
    env.reset()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(0.3, 0.4, size=(steps, n_envs, 1)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    dt = time.perf_counter() - t0
    env.close()
    return steps * n_envs / dt


MANY_ENVS = {"n_envs": 256, "n_steps": 32, "batch_size": 8192, "n_epochs": 5}


def measure(hp: Hyperparams, n_envs: int, rollouts: int, repeats: int, label: str) -> float:
    env_rates = {k: env_steps_per_second(k, n_envs) for k in ("native", "dummy")}
    rates: dict[str, list[float]] = {"native": [], "dummy": []}
    for _ in range(repeats):
        for kind in ("native", "dummy"):
            rates[kind].append(ppo_steps_per_second(kind, n_envs, rollouts, hp))
    med = {k: statistics.median(v) for k, v in rates.items()}
    a = hp.algo_kwargs
    print(f"\n[{label}] PPO n_steps {a['n_steps']}, batch {a['batch_size']}, {a['n_epochs']} epochs, "
          f"{n_envs} envs, {rollouts} rollouts x {repeats} repeats")
    print(f"{'vec env':<28} {'PPO train steps/s':>18} {'env steps/s (random)':>22}")
    for kind, label in (("native", "native batched (adapter)"), ("dummy", "DummyVecEnv of single envs")):
        runs = ", ".join(f"{r:.0f}" for r in rates[kind])
        print(f"{label:<28} {med[kind]:>18.0f} {env_rates[kind]:>22.0f}   (runs: {runs})")
    ratio = med["native"] / med["dummy"]
    print(f"ratio native / dummy: PPO training {ratio:.2f}x, env stepping "
          f"{env_rates['native'] / env_rates['dummy']:.1f}x")
    return ratio


def main(argv=None) -> int:
    line_buffered_stdout()  # each row as it is measured, through a pipe (| tee) too
    ap = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", nargs="+", default=["shipped", "many-envs"], choices=["shipped", "many-envs"],
                    help="PPO settings timed: the shipped ppo.yml, or many members (module docstring)")
    ap.add_argument("--n-envs", type=positive_integer, default=None, help="override the config's n_envs")
    ap.add_argument("--rollouts", type=positive_integer, default=3, help="PPO rollouts (+ updates) per measurement")
    ap.add_argument("--repeats", type=positive_integer, default=2, help="timings per config and env, alternated; the median is printed")
    ap.add_argument("--num-threads", type=thread_count(), default=1, help="torch threads")
    args = ap.parse_args(argv)
    th.set_num_threads(args.num_threads)
    print(f"torch threads {args.num_threads}; both VecEnvs under train.py's wrappers (normalize_actions, "
          "VecNormalize, frame stack) and Monitor / VecMonitor")
    for config in args.configs:
        entry = load_entry("ppo", "MagLev-v0")
        if config == "many-envs":
            entry.update(MANY_ENVS)
        hp = Hyperparams.from_entry("ppo", entry)
        n_envs = args.n_envs or hp.n_envs
        measure(hp, n_envs, args.rollouts, args.repeats, config)
    return 0


if __name__ == "__main__":
    sys.exit(main())
