"""Gymnasium environments: :class:`MagLevEnv` (single) and :class:`MagLevVectorEnv` (batched);
the two-coil plant's :class:`MagLevTwoCoilEnv` and :class:`MagLevTwoCoilVectorEnv`."""

from ..randomization import RandomizationConfig
from .config import (
    DriveConfig,
    MagLevConfig,
    ReferenceConfig,
    RewardConfig,
    SensorConfig,
    make_config,
)
from .disturbances import Disturbance
from .maglev_env import MagLevEnv
from .two_coil_env import MagLevTwoCoilEnv, MagLevTwoCoilVectorEnv
from .vector_env import MagLevVectorEnv

__all__ = [
    "Disturbance",
    "DriveConfig",
    "MagLevConfig",
    "MagLevEnv",
    "MagLevTwoCoilEnv",
    "MagLevTwoCoilVectorEnv",
    "MagLevVectorEnv",
    "RandomizationConfig",
    "ReferenceConfig",
    "RewardConfig",
    "SensorConfig",
    "make_config",
]
