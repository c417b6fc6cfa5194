"""Tier I: independent DDPG workers on the SoS world (placeholder; filled in below)."""

from __future__ import annotations

from rayso.env.config import EnvConfig

ACTOR_HIDDENS = [256, 128]
CRITIC_HIDDENS = [512, 512, 256]


def worker_module_spec(env: EnvConfig, actor_hiddens=ACTOR_HIDDENS, critic_hiddens=CRITIC_HIDDENS, inference_only: bool = True):
    """The RLModuleSpec of one worker: observation Box(D), action Box(-1, 1, (2,))."""
    import gymnasium as gym
    import numpy as np
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from rayso.algorithms.ddpg.torch.default_ddpg_torch_rl_module import DefaultDDPGTorchRLModule

    return RLModuleSpec(
        module_class=DefaultDDPGTorchRLModule,
        observation_space=gym.spaces.Box(-np.inf, np.inf, (env.obs_dim,), np.float32),
        action_space=gym.spaces.Box(-1.0, 1.0, (2,), np.float32),
        inference_only=inference_only,
        model_config={"actor_hiddens": list(actor_hiddens), "critic_hiddens": list(critic_hiddens), "activation": "relu"},
    )
