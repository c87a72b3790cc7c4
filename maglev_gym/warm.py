"""Fill numba's cache ahead of use: ``python -m maglev_gym.warm``.

Compiles every numba function of the package on the types the package's own callers use:
both envs made through Gymnasium (``MagLev-v0`` plain and with ``effects="all"``,
``MagLevTwoCoil-v0``), single and batched (the serial and the threaded member loop, and the
NEXT_STEP autoreset), reset with and without options (the harness's scenarios pass references
and states), the physics API on every preset (the LQR design's linearisation and drive slope)
and the calibration's simulation. A process afterwards loads the machine code instead of
compiling it (seconds). The command names each stage on stderr as it starts (the first time
they take about a minute).

For a container image, run it at build time with the cache where the image's user will find
it, and the CPU fixed to one every node runs::

    NUMBA_CACHE_DIR=/opt/numba-cache NUMBA_CPU_NAME=generic python -m maglev_gym.warm

then run with the same ``NUMBA_CPU_NAME=generic`` (numba keys the cached code by CPU name and
features: code for the build machine's own CPU is compiled again on any other) and a
``NUMBA_CACHE_DIR`` the user can *write*: numba loads nothing from a folder it cannot write to
(it compiles again into the next place it can), so a read-only image copies the folder to a
writable one at start (``cp -r /opt/numba-cache /tmp/numba-cache``, ``NUMBA_CACHE_DIR=/tmp/numba-cache``).
numba names its cache folders by the sources' path, so the package must stay where it was
warmed. Exit status 1 where numba can cache nowhere (the warning says why).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence

import gymnasium as gym
import numba
import numpy as np
from gymnasium.vector import AutoresetMode
from numba.core.caching import NullCache

from . import _jit, physics
from .calibration.simulate import law_values, simulate_current
from .checks import ArgumentParser
from .envs.step import step_one
from .envs.vector_env import PARALLEL_MIN_ENVS

__all__ = ["warm", "main"]


def _play(env_id: str, steps: int = 3, **kwargs: object) -> physics.PlantParams:
    """A few steps of ``env_id`` alone and batched, after a plain reset and one with options;
    the single env's plant."""
    envs = [gym.make(env_id, **kwargs)]
    envs += [gym.make_vec(env_id, num_envs=n, **kwargs) for n in (2, PARALLEL_MIN_ENVS)]  # serial, threaded loop
    for env in envs:
        z_max = float(env.unwrapped.params.z_max if hasattr(env, "unwrapped") else env.params.z_max)
        for options in (None, {"reference": 0.4 * z_max}):  # options: another start routine
            env.reset(seed=0, options=options)
            for _ in range(steps):
                env.step(env.action_space.sample())
    # NEXT_STEP (Gymnasium's vector wrappers' mode): the step after an episode's end starts it
    # (step.start_outputs), so the episodes here last one step
    envs.append(gym.make_vec(env_id, num_envs=2, autoreset_mode=AutoresetMode.NEXT_STEP, **{**kwargs, "max_episode_steps": 1}))
    envs[-1].reset(seed=0)
    for _ in range(2):
        envs[-1].step(envs[-1].action_space.sample())
    params = envs[0].unwrapped.params
    for env in envs:
        env.close()
    return params


def _analyse(p: physics.PlantParams) -> None:
    """The physics API on plant ``p`` as the LQR design calls it (linearised in duty)."""
    eq = physics.equilibrium(p, gap=0.5 * float(p.z_max))
    physics.linearize(p, eq)
    physics.linearize(p, eq, input="duty")
    physics.rk4_step(p, eq.x, eq.voltage, dt=0.002)
    physics.derivatives(p, eq.x, eq.voltage)
    p.coil_voltage_slope(eq.duty)  # the design's input gain


def warm(say: Callable[[str], None] | None = None) -> None:
    """Compile (or load) everything :mod:`maglev_gym.warm` covers, in this process. ``say``:
    called with a line naming each stage as it starts, and one with the seconds it all took
    (compiling is about a minute the first time: the command line prints them on stderr)."""
    say = say or (lambda text: None)
    t0 = time.perf_counter()
    stages: list[tuple[str, Callable[[], object]]] = [
        ("MagLev-v0, single and batched", lambda: _play("MagLev-v0")),
        ("MagLev-v0 with effects='all'", lambda: _play("MagLev-v0", effects="all")),
        ("MagLevTwoCoil-v0 and its physics API", lambda: _analyse(_play("MagLevTwoCoil-v0"))),
        (f"the physics API on {', '.join(physics.preset_names())}", _analyse_presets),
        ("the calibration's simulation", _simulate_calibration),
    ]
    for k, (what, stage) in enumerate(stages, 1):
        say(f"[warm] {k}/{len(stages)} {what} ({time.perf_counter() - t0:.0f} s)")
        stage()
    say(f"[warm] done in {time.perf_counter() - t0:.0f} s")


def _analyse_presets() -> None:
    """:func:`_analyse` on every preset."""
    for name in physics.preset_names():
        _analyse(physics.preset(name))


def _simulate_calibration() -> None:
    """The calibration's current simulation and force law, on ``mls``."""
    p = physics.preset("mls")
    t = np.arange(50) * 0.01
    simulate_current(p, t, np.full(50, 0.01), np.zeros(50), np.full(50, 0.4), i0=0.5)
    law_values(p, np.linspace(0.001, 0.015, 5))


def _say(text: str) -> None:
    """One line on stderr, at once (the stages' progress)."""
    print(text, file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """:func:`warm`, each stage named on stderr as it starts, then say where numba cached;
    exit status 1 where it cached nothing. It takes no arguments: ``-h`` is the help, and any
    other is one line and exit status 2 (both warmed for a minute, the argument unread)."""
    ArgumentParser(prog="python -m maglev_gym.warm", description=__doc__.split("\n\n")[0],
                   epilog="NUMBA_CACHE_DIR names the cache's folder, NUMBA_CPU_NAME=generic makes its code fit every "
                          "CPU (a container image's: help(maglev_gym.warm)).").parse_args(argv)
    if numba.config.DISABLE_JIT:  # nothing to compile (and the envs as Python would take minutes)
        print("NUMBA_DISABLE_JIT is set: nothing to compile or cache", file=sys.stderr)
        return 1
    _jit._COMPILE_NOTICE.told = True  # the stages' lines say it
    warm(_say)
    cache = step_one._cache
    if isinstance(cache, NullCache):
        print("numba can write a cache nowhere: nothing was cached (see the warning above)", file=sys.stderr)
        return 1
    print(f"numba's cache for maglev_gym is under {cache._cache_path} (and its sibling folders)")
    return 0


if __name__ == "__main__":
    from .outputs import run_command

    # what was compiled before a Ctrl-C or kill stays cached (numba writes each function's files whole)
    run_command(main, "[warm]", "what it compiled stays cached; run it again for the rest")
