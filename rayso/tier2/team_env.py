"""Several managers as the agents of one RLlib multi-agent env, trained by RLlib's own DQN.

``ManagerTeamEnv`` is one SoS world with the frozen workers inside, as an RLlib ``MultiAgentEnv``
whose agents are the team's managers (``manager_0`` .. ``manager_{M-1}``; ``rayso.tier2.teams``):
each observes its own view, picks an option for its own group, and is paid its own reward.
``rayso.tier2.train.team_dqn_config`` is RLlib's DQN over it, with one module per manager or one
``shared`` module and the policy mapping that goes with it; ``tune.bundle_size: 1`` trains a team
this way, where bundles take the stacked population loop (``rayso.tier2.bundle``).

RLlib's multi-agent sampling and episode replay cost far more per step than the population loop
(the stacked worlds, one worker forward, flat replays): this is the reference path, for small
budgets and for checking the fast one, not for a study's grids.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.tune.registry import register_env

from rayso.common.config import build
from rayso.common.schema import OPTIONS
from rayso.common.seeding import TRAIN_SEED_LIMIT
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import ManagerWorlds, resolve_workers
from rayso.tier2.teams import Team

TEAM_ENV_NAME = "rayso_manager_team"
SHARED_ID = "shared"


def unit_id(m: int) -> str:
    """Manager m's agent id, and its module id when the managers do not share one."""
    return f"manager_{m}"


def module_ids(team: Team) -> list[str]:
    """Each manager's module id, in manager order (``shared`` for all with one network)."""
    return [SHARED_ID] * team.units if team.sharing == "shared" else [unit_id(m) for m in range(team.units)]


def unit_widths(team: Team) -> list[int]:
    """Each manager's input width: its own view, or the padded view with its index when shared."""
    return [team.obs_dim] * team.units if team.sharing == "shared" else list(team.view_dims)


class ManagerTeamEnv(MultiAgentEnv):
    """One world, M managers (agents ``manager_<m>``); an episode is one 50-step game."""

    def __init__(self, config: Mapping[str, Any] | None = None):
        super().__init__()
        data = dict(config or {})
        cfg = build(Tier2Config, data["tier2_config"])
        self.team = cfg.team
        self.workers = resolve_workers(data["workers"], cfg.env, cfg.tier2.workers_seed)
        self._worlds = ManagerWorlds(cfg.env, self.workers, 1, team=self.team)
        self.agents = self.possible_agents = [unit_id(m) for m in range(self.team.units)]
        self._widths = dict(zip(self.agents, unit_widths(self.team)))
        self.observation_spaces = {
            a: gym.spaces.Box(-np.inf, np.inf, (w,), np.float32) for a, w in self._widths.items()
        }
        self.action_spaces = {a: gym.spaces.Discrete(len(OPTIONS)) for a in self.agents}
        self._rng = np.random.default_rng()

    def _obs(self, views: np.ndarray) -> dict[str, np.ndarray]:
        return {a: views[0, m, : self._widths[a]] for m, a in enumerate(self.agents)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        views = self._worlds.reset(np.array([int(self._rng.integers(0, TRAIN_SEED_LIMIT))]))
        return self._obs(views), {}

    def step(self, action_dict: Mapping[str, int]):
        options = np.array([[int(action_dict[a]) for a in self.agents]])  # (1, M)
        views, reward, truncated, _, _ = self._worlds.step(options)
        done = bool(truncated[0])
        rewards = {a: float(reward[0, m]) for m, a in enumerate(self.agents)}
        flags = {a: False for a in self.agents} | {"__all__": False}
        truncs = {a: done for a in self.agents} | {"__all__": done}
        return self._obs(views), rewards, flags, truncs, {}


def register_team_env() -> None:
    register_env(TEAM_ENV_NAME, lambda config: ManagerTeamEnv(config))
