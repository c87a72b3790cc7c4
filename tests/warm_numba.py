"""Compile the package's numba functions on the signatures the suite uses (into ``NUMBA_CACHE_DIR``).

``tests/conftest.py`` runs this once, in a process of its own, before the pytest-xdist
workers start, and gives each worker a copy of the cache it wrote: the workers then load
the compiled step instead of each compiling it. What this leaves out, a worker compiles into
its own copy. Run by hand: ``NUMBA_CACHE_DIR=/tmp/cache python tests/warm_numba.py``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import maglev_gym  # noqa: F401  (registers the envs)
from maglev_gym import physics
from maglev_gym.calibration.simulate import law_values, simulate_current
from maglev_gym.envs.vector_env import PARALLEL_MIN_ENVS


def _play(env_id: str, steps: int = 3, **kwargs: object) -> None:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    for _ in range(steps):
        env.step(env.action_space.sample())
    for n in (2, PARALLEL_MIN_ENVS):  # the serial and the threaded member loop
        venv = gym.make_vec(env_id, num_envs=n, **kwargs)
        venv.reset(seed=0)
        for _ in range(steps):
            venv.step(venv.action_space.sample())


def main() -> None:
    _play("MagLev-v0")
    _play("MagLev-v0", effects="all")
    _play("MagLevTwoCoil-v0")
    for name in physics.preset_names():
        p = physics.preset(name)
        eq = physics.equilibrium(p, gap=0.5 * float(p.z_max))
        physics.linearize(p, eq)
        physics.rk4_step(p, eq.x, eq.voltage, dt=0.002)
        physics.derivatives(p, eq.x, eq.voltage)
    p = physics.preset("mls")
    t = np.arange(50) * 0.01
    simulate_current(p, t, np.full(50, 0.01), np.zeros(50), np.full(50, 0.4), i0=0.5)
    law_values(p, np.linspace(0.001, 0.015, 5))


if __name__ == "__main__":
    main()
