"""DDPG (Lillicrap et al., 2016) on RLlib's new API stack, a sibling of SAC and TQC."""

from rayso.algorithms.ddpg.ddpg import DDPG, DDPGConfig

__all__ = ["DDPG", "DDPGConfig"]
