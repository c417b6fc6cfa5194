"""Several managers as the agents of one RLlib multi-agent env, trained by RLlib's own DQN.

``ManagerTeamEnv`` is one SoS world with the frozen workers inside, as an RLlib ``MultiAgentEnv``
whose agents are the team's managers (``manager_0`` .. ``manager_{M-1}``; ``rayso.tier2.teams``):
each observes its own view, picks an option for its own group, and is paid its own reward.
``team_dqn_config`` is RLlib's DQN over it, with one module per manager or one ``shared``
module and the policy mapping that goes with it; ``tune.bundle_size: 1`` trains a team this way
(``rayso.tier2.train``), where bundles take the stacked population loop (``rayso.tier2.bundle``).

RLlib's multi-agent sampling and episode replay cost far more per step than the population loop
(the stacked worlds, one worker forward, flat replays): this is the reference path, for small
budgets and for checking the fast one, not for a study's grids.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.algorithms.dqn import DQNConfig
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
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


def team_dqn_config(cfg: Tier2Config, workers: str) -> DQNConfig:
    """RLlib's DQN over ``ManagerTeamEnv``: the single manager's hyperparameters, one module per
    manager id (``module_ids``) and the policy mapping agent -> module."""
    register_team_env()
    team, d, run = cfg.team, cfg.dqn, cfg.tier2
    ids = dict(zip([unit_id(m) for m in range(team.units)], module_ids(team)))
    return (
        DQNConfig()
        .environment(TEAM_ENV_NAME, env_config={"tier2_config": cfg.to_dict(), "workers": workers})
        .framework("torch")
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length=cfg.env.max_steps)
        .multi_agent(policies=set(ids.values()), policy_mapping_fn=lambda agent_id, *args, **kwargs: ids[agent_id])
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=list(d.hiddens), fcnet_activation="relu", head_fcnet_hiddens=[]
            )
        )
        .training(
            lr=d.lr,
            gamma=d.gamma,
            train_batch_size_per_learner=d.batch_size,
            replay_buffer_config={"type": "MultiAgentEpisodeReplayBuffer", "capacity": d.buffer_size},
            epsilon=[(0, d.epsilon_start), (d.epsilon_games * cfg.env.max_steps, d.epsilon_floor)],
            target_network_update_freq=d.target_update_steps,
            tau=d.tau,
            num_steps_sampled_before_learning_starts=d.learning_starts,
            training_intensity=d.training_intensity,
            double_q=d.double_q,
            dueling=False,
            n_step=d.n_step,
            grad_clip=d.grad_clip,
        )
        .reporting(min_time_s_per_iteration=0, min_sample_timesteps_per_iteration=10 * cfg.env.max_steps)
        .debugging(seed=run.seed, log_level="ERROR")
    )
