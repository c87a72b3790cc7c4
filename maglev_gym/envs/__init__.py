"""Gymnasium environments: :class:`MagLevEnv` (single) and :class:`MagLevVectorEnv` (batched)."""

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
from .vector_env import MagLevVectorEnv

__all__ = [
    "Disturbance",
    "DriveConfig",
    "MagLevConfig",
    "MagLevEnv",
    "MagLevVectorEnv",
    "RandomizationConfig",
    "ReferenceConfig",
    "RewardConfig",
    "SensorConfig",
    "make_config",
]
