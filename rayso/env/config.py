"""The environment's config: the knobs of design.md §1, typed, frozen and range-checked.

The MPE physics constants (dt, damping, sizes, contact force) are not knobs: they are MPE's
(design.md §1.2) and live in ``rayso.env.core``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np

from rayso.common.config import build, require

Reward = Literal["nearest", "coverage"]
Resource = Literal["none", "vision", "comm", "both", "random"]


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """One SoS cooperative-navigation world.

    ``reward``: ``nearest`` (the paper's worker regret: distance to the agent's nearest landmark
    plus one per collision) or ``coverage`` (MPE simple_spread's shared term, the sum over
    landmarks of the nearest agent's distance, plus the agent's own collisions).

    ``resource``: the option the env applies when nobody sets one (see ``SoSVectorEnv``):
    a fixed option, or ``random`` for one option per world per step, drawn uniformly.
    """

    num_agents: int = 3
    num_landmarks: int = 3
    arena: float = 1.0  # half-width of the square the agents and landmarks start in (MPE: 1)
    max_steps: int = 50
    base_vision: float = 0.8
    boosted_vision: float = 1.2
    vision_cost: float = 0.2
    comm_cost: float = 0.1
    weight: float = 1.0
    reward: Reward = "nearest"
    resource: Resource = "both"

    def __post_init__(self) -> None:
        for key in ("num_agents", "num_landmarks", "max_steps"):
            value = getattr(self, key)
            require(
                isinstance(value, int) and not isinstance(value, bool),
                key,
                f"must be an integer, got {value!r}",
            )
            require(value >= 1, key, f"must be >= 1, got {value}")
        for key in ("arena", "base_vision", "boosted_vision", "vision_cost", "comm_cost", "weight"):
            value = getattr(self, key)
            require(
                isinstance(value, (int, float)) and not isinstance(value, bool),
                key,
                f"must be a number, got {value!r}",
            )
            require(bool(np.isfinite(value)), key, f"must be finite, got {value}")
            require(value >= 0, key, f"must be >= 0, got {value}")
        require(self.arena > 0, "arena", f"must be > 0, got {self.arena}")
        require(
            self.boosted_vision >= self.base_vision,
            "boosted_vision",
            f"must be >= `base_vision` ({self.base_vision}), got {self.boosted_vision}",
        )
        require(
            self.reward in ("nearest", "coverage"), "reward", f"must be 'nearest' or 'coverage', got {self.reward!r}"
        )
        require(
            self.resource in ("none", "vision", "comm", "both", "random"),
            "resource",
            f"must be one of 'none', 'vision', 'comm', 'both', 'random', got {self.resource!r}",
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, prefix: str = "") -> EnvConfig:
        """Build from a plain mapping; unknown keys and wrong types raise ``ValueError``."""
        if isinstance(data, cls):
            return data
        return build(cls, data, prefix=prefix)

    def world_differences(self, other: EnvConfig) -> list[str]:
        """The ``WORLD_KEYS`` in which ``other`` differs: workers trained in one world cannot act
        in another (the costs and w may differ: they are the manager's knobs)."""
        return [k for k in WORLD_KEYS if getattr(self, k) != getattr(other, k)]

    @property
    def obs_dim(self) -> int:
        """Worker observation: own vel (2), own pos (2), landmarks (2L), other agents (2(N-1))."""
        return 4 + 2 * self.num_landmarks + 2 * (self.num_agents - 1)

    @property
    def manager_obs_dim(self) -> int:
        """Manager observation: every worker's unmasked observation, concatenated."""
        return self.num_agents * self.obs_dim

    @property
    def cost_table(self) -> np.ndarray:
        """Resource cost per step, indexed by option id (``rayso.common.schema.OPTIONS``)."""
        c_v, c_c = self.vision_cost, self.comm_cost
        return np.array([0.0, c_v, c_c, c_v + c_c], dtype=np.float64)

    @property
    def vision_table(self) -> np.ndarray:
        """Vision range per option id: boosted while vision is granted (vision, both)."""
        lo, hi = self.base_vision, self.boosted_vision
        return np.array([lo, hi, lo, hi], dtype=np.float64)


# What a worker's world is: its observation layout, horizon, vision ranges and regret. A manager
# must run its workers in the world they were trained in.
WORLD_KEYS = ("num_agents", "num_landmarks", "arena", "max_steps", "base_vision", "boosted_vision", "reward")
