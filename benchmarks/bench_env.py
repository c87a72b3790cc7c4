"""Throughput of MagLev-v0 against Gymnasium's Pendulum-v1 and CartPole-v1, measured in one run.

    python benchmarks/bench_env.py            # about a minute on 2 cores
    python benchmarks/bench_env.py --quick    # fewer steps and repeats
    python benchmarks/bench_env.py --sizes 4096 --no-single   # one batch size only
    python benchmarks/bench_env.py --startup  # first make + step in a new process, cache cold / warm
    python benchmarks/bench_env.py --effects all              # MagLev-v0 with every effect

Single env: ``gymnasium.make`` (default wrappers), random actions from the action space,
reset on episode end. Batched: ``gymnasium.make_vec`` with the native vector entry point, one
fixed random action batch per run (drawing actions is not the env's cost), at 1, 16, 256 and
4096 members. Figures are medians over repeats, in steps per second (member-steps for vectors);
the repeats of MagLev-v0 and of its reference alternate, so that a change in machine load
during the run affects both sides alike.

``--startup`` times a new Python process that imports the package, makes the single and the
batched env and steps each once: first with an empty numba cache (a fresh folder in
``NUMBA_CACHE_DIR``: everything compiles), then again with that cache (everything loads):
the time until the steps returned, and until the process ended.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time

import gymnasium as gym
import numpy as np

import maglev_gym  # noqa: F401  (registers MagLev-v0)
from agents.cli import ArgumentParser, DefaultsHelpFormatter, integer, line_buffered_stdout


def single_rate(env_id: str, steps: int, **kwargs) -> float:  # noqa: ANN003
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1000)]
    t0 = time.perf_counter()
    for k in range(steps):
        _, _, term, trunc, _ = env.step(actions[k % 1000])
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector_rate(env_id: str, n: int, steps: int, **kwargs) -> float:  # noqa: ANN003
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    if isinstance(env.single_action_space, gym.spaces.Discrete):
        actions = rng.integers(0, 2, n)
    else:
        actions = rng.uniform(0.0, 1.0, (n, 1)).astype(np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return n * steps / (time.perf_counter() - t0)


STARTUP = """
import gymnasium as gym, numpy as np
import maglev_gym
env = gym.make("MagLev-v0"); env.reset(seed=0); env.step(env.action_space.sample())
venv = gym.make_vec("MagLev-v0", num_envs=16); venv.reset(seed=0); venv.step(np.full((16, 1), 0.3))
"""


def startup_seconds(cache: str) -> tuple[float, float]:
    """Wall times of a new process running :data:`STARTUP` with numba's cache in ``cache``:
    until its steps returned, and until it ended (the interpreter's exit collects the objects
    numba made: a few tenths of a second more)."""
    command = [sys.executable, "-c", STARTUP + "print('stepped', flush=True)"]
    t0 = time.perf_counter()
    with subprocess.Popen(command, stdout=subprocess.PIPE, text=True, env={**os.environ, "NUMBA_CACHE_DIR": cache}) as child:
        assert child.stdout is not None
        stepped_line = child.stdout.readline()
        stepped = time.perf_counter() - t0
        child.stdout.read()
    ended = time.perf_counter() - t0
    if child.returncode or stepped_line.strip() != "stepped":
        raise subprocess.CalledProcessError(child.returncode, command)
    return stepped, ended


def paired_medians(f, g, repeats: int) -> tuple[float, float]:  # noqa: ANN001
    """Medians of ``f()`` and ``g()`` over ``repeats`` alternating calls."""
    a, b = [], []
    for _ in range(repeats):
        a.append(f())
        b.append(g())
    return statistics.median(a), statistics.median(b)


def main() -> None:
    line_buffered_stdout()  # each row as it is measured, through a pipe (| tee) too
    ap = ArgumentParser(description=__doc__.splitlines()[0], formatter_class=DefaultsHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="3 repeats of 10 000 steps (default 5 of 30 000), half the vector steps")
    ap.add_argument("--sizes", type=integer("a batch size >= 1", lambda n: n >= 1), nargs="+", default=[1, 16, 256, 4096], help="batch sizes of the vector rows")
    ap.add_argument("--no-single", action="store_true", help="skip the single-env row")
    ap.add_argument("--effects", default=None, help="MagLev-v0's effects= (e.g. all, or thermal,eddy)")
    ap.add_argument("--startup", action="store_true", help="only time a new process's first make + step, cache cold and warm")
    args = ap.parse_args()
    if args.startup:
        with tempfile.TemporaryDirectory() as cache:
            cold = startup_seconds(cache)
            warm = [startup_seconds(cache) for _ in range(3)]
        warm_stepped, warm_ended = (statistics.median(times) for times in zip(*warm, strict=True))
        print(f"first make + step in a new process: numba cache cold {cold[0]:.1f} s, warm {warm_stepped:.2f} s "
              f"(median of 3); the process with its exit {cold[1]:.1f} s / {warm_ended:.2f} s")
        return
    kw = {} if args.effects is None else {"effects": args.effects if args.effects in ("all", "none") else args.effects.split(",")}
    if kw:
        try:  # a wrong name is one line now, not a traceback after the single-env row
            gym.make("MagLev-v0", **kw).close()
        except (TypeError, ValueError) as exc:
            ap.error(f"--effects: {exc}")
    repeats = 3 if args.quick else 5
    steps = 10_000 if args.quick else 30_000
    print("steps/s (single env) and member-steps/s (vector env), medians; ratio = MagLev-v0 / reference")
    print(f"{'what':42s} {'MagLev-v0':>12s} {'reference':>12s} {'ratio':>7s}")
    if not args.no_single:
        m, p = paired_medians(lambda: single_rate("MagLev-v0", steps, **kw), lambda: single_rate("Pendulum-v1", steps), repeats)
        print(f"{'single env, gymnasium.make vs Pendulum-v1':42s} {m:12,.0f} {p:12,.0f} {m / p:7.2f}")
    for n in args.sizes:
        # >= 1500 steps (one default episode) so that periodic work (noise offsets every 1024
        # steps, episode-pool refills, autoresets) is inside every measurement
        vsteps = max(1500, min(3000, 200_000 // n)) // (2 if args.quick else 1)
        m, c = paired_medians(lambda n=n, s=vsteps: vector_rate("MagLev-v0", n, s, **kw),
                              lambda n=n, s=vsteps: vector_rate("CartPole-v1", n, s), repeats)
        print(f"{f'vector env, num_envs={n} vs CartPole-v1':42s} {m:12,.0f} {c:12,.0f} {m / c:7.2f}")


if __name__ == "__main__":
    main()
