"""Batched RK4 step of the plant against Gymnasium's CartPole-v1 vector env, in one run.

    python benchmarks/bench_physics.py [--seconds 0.5] [--repeats 5]

Prints member-steps per second of ``physics.rk4_step`` (the checked array API: one control
period of 2 ms, one RK4 sub-step, randomised per-member ``mls`` parameters), of the compiled
loop under it (``physics.model.rk4_at``) and of the whole CartPole vector env step at the same
batch sizes, the median of several repeats, and their ratios. The plant's step does four
evaluations of a nonlinear model (an exponential per evaluation); CartPole's whole env step
is one Euler step of a polynomial model.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from agents.cli import ArgumentParser, DefaultsHelpFormatter, positive_integer
from maglev_gym import physics
from maglev_gym.checks import positive_number


def rate(fn: Callable[[], object], n: int, seconds: float) -> float:
    """Member-steps per second of ``fn`` (one call = one step of ``n`` members)."""
    fn()
    calls = 0
    t0 = time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < seconds:
        fn()
        calls += 1
    return calls * n / elapsed


def physics_steps(n: int) -> tuple[Callable[[], object], Callable[[], object]]:
    """The checked API's and the compiled loop's step of ``n`` randomised members."""
    rng = np.random.default_rng(0)
    base = physics.preset("mls")
    scale = lambda: rng.uniform(0.85, 1.15, n)  # noqa: E731
    law = base.magnetics
    p = base.replace(m=base.m * scale(), R=base.R * scale(), E=base.E * scale(), L0=law.L0 * scale(),
                     L_inf=law.L_inf * scale())
    eq = physics.equilibrium(base, gap=base.z_nominal)
    x = np.stack([np.full(n, eq.gap) + rng.normal(0, 1e-4, n), np.zeros(n), np.full(n, eq.current)])
    u = np.full(n, eq.voltage)
    plants, rows = p.records(n), np.ascontiguousarray(x.T)
    force, substeps = np.zeros(n), np.ones(n, dtype=np.int64)
    return (lambda: physics.rk4_step(p, x, u, 0.002, substeps=1),
            lambda: physics.model.rk4_at(plants, rows, u, force, 0.002, substeps))


def cartpole_step(n: int) -> Callable[[], object]:
    env = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    actions = np.ones(n, dtype=np.int64)
    return lambda: env.step(actions)


def main() -> None:
    ap = ArgumentParser(description=__doc__.splitlines()[0], formatter_class=DefaultsHelpFormatter)
    ap.add_argument("--seconds", type=positive_number, default=0.5, help="seconds each timing runs")
    ap.add_argument("--repeats", type=positive_integer, default=5, help="timings per figure, interleaved; the median is printed")
    args = ap.parse_args()
    print(f"{'N':>6} {'rk4_step':>14} {'rk4_at (compiled)':>18} {'CartPole vec':>14} {'API/CP':>7} {'loop/CP':>7}")
    for n in (1, 16, 256, 4096):
        api, loop, theirs = [], [], []
        f, h = physics_steps(n)
        g = cartpole_step(n)
        for _ in range(args.repeats):  # interleaved, so drift hits all alike
            api.append(rate(f, n, args.seconds))
            loop.append(rate(h, n, args.seconds))
            theirs.append(rate(g, n, args.seconds))
        a, c, b = statistics.median(api), statistics.median(loop), statistics.median(theirs)
        print(f"{n:>6} {a:>14,.0f} {c:>18,.0f} {b:>14,.0f} {a / b:>7.2f} {c / b:>7.2f}")


if __name__ == "__main__":
    main()
