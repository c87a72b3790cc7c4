"""Batched RK4 step of the plant against Gymnasium's CartPole-v1 vector env, in one run.

    python benchmarks/bench_physics.py [--seconds 0.5] [--repeats 5]

Prints member-steps per second of ``physics.rk4`` (one control period of 2 ms, one RK4
sub-step, randomised per-member ``mls`` parameters) and of the whole CartPole vector env step
at the same batch sizes, the median of several repeats, and their ratio. The plant's step
does four evaluations of a nonlinear model (an exponential per evaluation); CartPole's whole
env step is one Euler step of a polynomial model.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from maglev_gym import physics


def rate(fn: Callable[[], object], n: int, seconds: float) -> float:
    """Member-steps per second of ``fn`` (one call = one step of ``n`` members)."""
    fn()
    calls = 0
    t0 = time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < seconds:
        fn()
        calls += 1
    return calls * n / elapsed


def physics_step(n: int) -> Callable[[], object]:
    rng = np.random.default_rng(0)
    base = physics.preset("mls")
    scale = lambda: rng.uniform(0.85, 1.15, n)  # noqa: E731
    if n == 1:  # the single env's path: Python floats
        eq = physics.equilibrium(base, gap=base.z_nominal)
        z, v, i = (float(c) for c in eq.x)
        return lambda: physics.rk4(base, z, v, i, eq.voltage, 0.002, 1, math)
    law = base.magnetics
    p = base.replace(
        m=base.m * scale(),
        R=base.R * scale(),
        E=base.E * scale(),
        L0=law.L0 * scale(),
        L_inf=law.L_inf * scale(),
    )
    eq = physics.equilibrium(base, gap=base.z_nominal)
    z = np.full(n, eq.gap) + rng.normal(0, 1e-4, n)
    v = np.zeros(n)
    i = np.full(n, eq.current)
    u = np.full(n, eq.voltage)
    return lambda: physics.rk4(p, z, v, i, u, 0.002, 1, np)


def cartpole_step(n: int) -> Callable[[], object]:
    env = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    actions = np.ones(n, dtype=np.int64)
    return lambda: env.step(actions)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"{'N':>6} {'rk4 member-steps/s':>20} {'CartPole vec steps/s':>22} {'ratio':>7}")
    for n in (1, 16, 256, 4096):
        ours, theirs = [], []
        f, g = physics_step(n), cartpole_step(n)
        for _ in range(args.repeats):  # interleaved, so drift hits both alike
            ours.append(rate(f, n, args.seconds))
            theirs.append(rate(g, n, args.seconds))
        a, b = statistics.median(ours), statistics.median(theirs)
        print(f"{n:>6} {a:>20,.0f} {b:>22,.0f} {a / b:>7.2f}")


if __name__ == "__main__":
    main()
