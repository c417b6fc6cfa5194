"""Tier I learns: independent DDPG workers, trained through RLlib on the batched runner and the
fast path, exported and restored as the sweep restores them, beat random actions on held-out
games by a stated margin.

Budget: 240 games (3 iterations of 4,000 env steps in 8 lockstep worlds; actors 64x64, critics
128x128, batch 128, 0.4 updates per env step after 1,000 random steps: 4,400 updates per worker),
one torch thread: ~50 s of CPU for the training, ~65 s for the whole test on a free core (process
CPU time; 130-220 s wall on this machine under load 15-25).

Threshold: on 200 held-out games (seeds from 500,000,000) the learned workers' mean episode
regret under `both` is below 0.8 x random's (measured 0.69, 0.69 and 0.71 on runs of this size)
and below standing still's (all actions 0: 0.77 x random; untrained actors: ~0.90 x random).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rayso.tier1.config import Tier1Config
from rayso.tier1.resource_value import evaluate_workers
from rayso.tier1.train import build_ddpg_config, export_workers
from rayso.tier1.workers import load_workers

GAMES = 240
EVAL_GAMES, EVAL_SEED = 200, 500_000_000
MARGIN = 0.8  # learned regret < MARGIN x random regret


def budget_config() -> Tier1Config:
    cfg = Tier1Config.load("quick")
    return dataclasses.replace(
        cfg,
        tier1=dataclasses.replace(cfg.tier1, games=GAMES, num_envs=8, torch_threads=1),
        ddpg=dataclasses.replace(
            cfg.ddpg,
            actor_hiddens=(64, 64),
            critic_hiddens=(128, 128),
            batch_size=128,
            updates_per_step=0.4,
            learning_starts=1_000,
            initial_random_steps=1_000,
            actor_lr=1e-3,
            critic_lr=1e-3,
            exploration_noise=0.3,
            final_exploration_noise=0.1,
            exploration_noise_steps=GAMES * 50 // 2,
        ),
    )


@pytest.mark.learning
def test_tier1_workers_beat_random_by_a_margin(ray_local, tmp_path):
    cfg = budget_config()
    algo = build_ddpg_config(cfg).build_algo()
    try:
        steps = 0
        while steps < GAMES * cfg.env.max_steps:
            steps = algo.train()["env_runners"]["num_env_steps_sampled_lifetime"]
        export_workers(algo, cfg, tmp_path)
    finally:
        algo.stop()
    workers = load_workers(tmp_path)
    scores = evaluate_workers(workers, cfg.env, EVAL_GAMES, EVAL_SEED)
    still = evaluate_workers(lambda o: np.zeros((*o.shape[:2], 2), np.float32), cfg.env, EVAL_GAMES, EVAL_SEED)
    print(
        f"held-out regret after {steps} env steps: learned {scores['learned_both']:.1f}, "
        f"random {scores['random']:.1f}, standing still {still['learned_both']:.1f}"
    )
    assert scores["learned_both"] < MARGIN * scores["random"], scores
    assert scores["learned_both"] < still["learned_both"], (scores, still["learned_both"])
