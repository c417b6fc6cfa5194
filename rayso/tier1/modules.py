"""The workers' RLlib modules: module ids, the agent -> module mapping, one worker's spec."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from ray.rllib.core.rl_module.rl_module import RLModuleSpec

from rayso.algorithms.ddpg import DDPGConfig
from rayso.algorithms.ddpg.torch.default_ddpg_torch_rl_module import DefaultDDPGTorchRLModule
from rayso.env.config import EnvConfig


def module_ids(env: EnvConfig, shared: bool) -> list[str]:
    return ["worker"] if shared else [f"worker_{i}" for i in range(env.num_agents)]


def policy_mapping(env: EnvConfig, shared: bool) -> dict[str, str]:
    mids = module_ids(env, shared)
    return {f"agent_{i}": mids[0 if shared else i] for i in range(env.num_agents)}


def _map_agent_to_worker(agent_id: str, episode=None, **kwargs) -> str:
    return "worker_" + agent_id.rsplit("_", 1)[1]


def _map_all_to_worker(agent_id: str, episode=None, **kwargs) -> str:
    return "worker"


def worker_module_spec(
    env: EnvConfig,
    actor_hiddens=None,
    critic_hiddens=None,
    inference_only: bool = True,
    encoder: str = "mlp",
    entity_hiddens=None,
    entity_pool: str = "mean",
    entity_features: str = "position",
):
    """The RLModuleSpec of one worker: observation Box(D), action Box(-1, 1, (2,)); layer sizes
    not given, and the activation, are DDPG's own defaults (``DDPGConfig``, the paper's);
    ``encoder`` "set": the landmarks and agents in view as sets (``entity_net``), each pooled by
    ``entity_pool``, each entity carrying ``entity_features``."""
    ddpg = DDPGConfig()
    return RLModuleSpec(
        module_class=DefaultDDPGTorchRLModule,
        observation_space=gym.spaces.Box(-np.inf, np.inf, (env.obs_dim,), np.float32),
        action_space=gym.spaces.Box(-1.0, 1.0, (2,), np.float32),
        inference_only=inference_only,
        model_config={
            "actor_hiddens": list(ddpg.actor_hiddens if actor_hiddens is None else actor_hiddens),
            "critic_hiddens": list(ddpg.critic_hiddens if critic_hiddens is None else critic_hiddens),
            "activation": ddpg.activation,
            "encoder": encoder,
            "entity_hiddens": list(ddpg.entity_hiddens if entity_hiddens is None else entity_hiddens),
            "entity_pool": entity_pool,
            "entity_features": entity_features,
            "landmarks": env.num_landmarks,
        },
    )
