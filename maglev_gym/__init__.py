"""maglev-gym: a steel ball under an electromagnet, as Gymnasium environments.

``maglev_gym.physics`` holds the plant alone; importing the package also registers
``MagLev-v0`` (single env :class:`maglev_gym.envs.MagLevEnv`, native batched env
:class:`maglev_gym.envs.MagLevVectorEnv` for ``gymnasium.make_vec``) and ``MagLevTwoCoil-v0``
(two driven windings on one core, :class:`maglev_gym.envs.MagLevTwoCoilEnv` and
:class:`~maglev_gym.envs.MagLevTwoCoilVectorEnv`). The envs truncate themselves
(``episode_seconds``), so they are registered without ``max_episode_steps`` (no ``TimeLimit``).
"""

import importlib
from typing import Any

import gymnasium

from . import physics

__version__ = "0.1.0"
__all__ = ["physics", "__version__"]

#: Subpackages imported on first use, ``maglev_gym.envs`` after a bare ``import maglev_gym``
#: (PEP 562), so that importing the package stays as light as the physics and the registrations
_LAZY = ("envs", "calibration", "analysis")


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

if "MagLev-v0" not in gymnasium.registry:
    gymnasium.register(
        id="MagLev-v0",
        entry_point="maglev_gym.envs:MagLevEnv",
        vector_entry_point="maglev_gym.envs:MagLevVectorEnv",
    )
if "MagLevTwoCoil-v0" not in gymnasium.registry:
    gymnasium.register(
        id="MagLevTwoCoil-v0",
        entry_point="maglev_gym.envs:MagLevTwoCoilEnv",
        vector_entry_point="maglev_gym.envs:MagLevTwoCoilVectorEnv",
    )
