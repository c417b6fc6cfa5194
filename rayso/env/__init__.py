"""The SoS cooperative-navigation world (design.md §1).

Layers, as in MPE: ``config`` (the knobs), ``core`` (physics + scenario over a batch of worlds),
``vector`` (B lockstep worlds with resource options), ``pettingzoo_env`` (one world, PettingZoo's
parallel API).
"""

from rayso.common.schema import OPTIONS
from rayso.env.config import EnvConfig
from rayso.env.core import SoSCore, WorldState
from rayso.env.pettingzoo_env import SoSParallelEnv, parallel_env
from rayso.env.vector import SoSVectorEnv

__all__ = [
    "EnvConfig",
    "SoSCore",
    "WorldState",
    "SoSVectorEnv",
    "SoSParallelEnv",
    "parallel_env",
    "OPTIONS",
]
