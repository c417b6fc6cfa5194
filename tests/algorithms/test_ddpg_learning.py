"""DDPG learns Pendulum-v1 through RLlib's own training loop, on the flat transition replay
that Tier I trains with (``ddpg.fast_path``). RLlib's episode replay took about 6x the wall time for the same
budget (548 vs 96 s on one loaded machine): it slices 128 episode objects per batch.

Budget: 5,000 env steps (25 episodes), one gradient update (batch 128) per env step after
1,000 random steps, done as 200 updates after each 200-step episode (TD3's schedule): 4,000
updates. Threshold: greedy mean return over 10 fresh episodes >= -400 (CleanRL's DDPG reaches
about -200 at convergence; a random policy scores about -1,200). About a minute on two cores.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns

from rayso.algorithms.ddpg import DDPGConfig

BUDGET_STEPS = 5_000
THRESHOLD = -400.0


def greedy_return(module, episodes: int = 10, seed: int = 10_000) -> float:
    env = gym.make("Pendulum-v1")
    high = env.action_space.high
    returns = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, done = 0.0, False
        while not done:
            with torch.no_grad():
                a = module.forward_inference({Columns.OBS: torch.as_tensor(obs[None], dtype=torch.float32)})[
                    Columns.ACTIONS
                ]
            obs, r, term, trunc, _ = env.step(a.numpy()[0] * high)  # actor is in [-1, 1]
            total += r
            done = term or trunc
        returns.append(total)
    return float(np.mean(returns))


@pytest.mark.learning
def test_ddpg_learns_pendulum(ray_local):
    config = (
        DDPGConfig()
        .environment("Pendulum-v1")
        .env_runners(num_env_runners=0, rollout_fragment_length=200)
        .training(
            actor_hiddens=[64, 64],
            critic_hiddens=[128, 128],
            actor_lr=1e-3,
            critic_lr=1e-3,
            gamma=0.99,
            tau=0.005,
            train_batch_size_per_learner=128,
            updates_per_step=1.0,
            num_steps_sampled_before_learning_starts=1_000,
            initial_random_steps=1_000,
            exploration_noise=0.1,
            final_exploration_noise=0.1,
            flat_replay=True,
        )
        .reporting(min_sample_timesteps_per_iteration=1_000, min_time_s_per_iteration=0)
        .debugging(seed=0)
    )
    algo = config.build_algo()
    try:
        steps = 0
        while steps < BUDGET_STEPS:
            steps = algo.train()["env_runners"]["num_env_steps_sampled_lifetime"]
        module = algo.get_module()
        score = greedy_return(module)
    finally:
        algo.stop()
    print(f"greedy return {score:.0f} after {steps} steps")
    assert score >= THRESHOLD, f"greedy return {score:.0f} after {steps} steps (threshold {THRESHOLD})"
