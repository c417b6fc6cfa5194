"""Independent training runs, through RLlib's own EnvRunners: runs seeded 0, 1 and 2 share no
training world seed (Tier I's batched runner and Tier II's runner over the manager's vector env),
equal seeds give equal games and different seeds different games."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rayso.common.seeding import EVAL_SEED_BASE as TIER2_EVAL_BASE
from rayso.common.seeding import TIER1_EVAL_SEED_BASE as TIER1_EVAL_BASE
from rayso.tier2.manager_env import RANDOM_INIT

NUM_ENVS, ROUNDS = 4, 3  # worlds per runner, rounds of games sampled per run


# -- Tier I: the batched runner ---------------------------------------------------------------
def _tier1_runner(seed: int):
    from rayso.tier1.config import Tier1Config
    from rayso.tier1.env_runner import SoSEnvRunner
    from rayso.tier1.train import build_ddpg_config

    cfg = Tier1Config.load("quick")
    cfg = dataclasses.replace(
        cfg,
        tier1=dataclasses.replace(cfg.tier1, num_envs=NUM_ENVS, seed=seed),
        ddpg=dataclasses.replace(cfg.ddpg, actor_hiddens=(16,), critic_hiddens=(16,), initial_random_steps=0),
    )
    return SoSEnvRunner(config=build_ddpg_config(cfg), worker_index=0)


def _tier1_games(seed: int) -> tuple[list[int], np.ndarray]:
    """(world seeds, observations (games, T + 1, N, D)) of ROUNDS rounds of greedy games."""
    runner = _tier1_runner(seed)
    try:
        episodes = runner.sample(num_episodes=NUM_ENVS * ROUNDS, explore=False)
    finally:
        runner.stop()
    agents = sorted(episodes[0].agent_episodes)
    seeds = [ep.agent_episodes[agents[0]].infos[0]["seed"] for ep in episodes]
    obs = np.stack(
        [np.stack([np.asarray(ep.agent_episodes[a].get_observations()) for a in agents], axis=1) for ep in episodes]
    )
    return seeds, obs


@pytest.fixture(scope="module")
def tier1_runs():
    return {s: _tier1_games(s) for s in (0, 1, 2)} | {"0 again": _tier1_games(0)}


def test_tier1_runs_share_no_training_world_seed(tier1_runs):
    worlds = {s: set(tier1_runs[s][0]) for s in (0, 1, 2)}
    for s in (0, 1, 2):
        assert len(worlds[s]) == NUM_ENVS * ROUNDS  # no repeat within a run either
        assert max(worlds[s]) < TIER1_EVAL_BASE  # training stays below the held-out games
    assert not (worlds[0] & worlds[1] or worlds[0] & worlds[2] or worlds[1] & worlds[2])


def test_tier1_equal_seeds_equal_games_different_seeds_different_games(tier1_runs):
    (seeds0, obs0), (seeds0b, obs0b), (_, obs1) = tier1_runs[0], tier1_runs["0 again"], tier1_runs[1]
    assert seeds0 == seeds0b
    np.testing.assert_array_equal(obs0, obs0b)  # whole games, greedy actions included
    # Every game of run 1 starts from a world no game of run 0 starts from.
    first0 = {o.tobytes() for o in obs0[:, 0]}
    assert not any(o.tobytes() in first0 for o in obs1[:, 0])


# -- Tier II: the run's runner over the manager's vector env ---------------------------------
def _tier2_games(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(world seeds (ROUNDS, B), observations of the rounds' games (ROUNDS, B, T, K)) of a run."""
    from rayso.tier2.config import Tier2Config
    from rayso.tier2.runner import ManagerEnvRunner
    from rayso.tier2.train import build_dqn_config

    cfg = Tier2Config.load("quick", overrides={"seed": seed, "tier2": {"num_envs": NUM_ENVS}, "dqn": {"hiddens": [16]}})
    runner = ManagerEnvRunner(config=build_dqn_config(cfg, RANDOM_INIT))
    seeds, obs = [], []
    try:
        for _ in range(ROUNDS):
            (rollout,) = runner.sample(num_timesteps=NUM_ENVS * cfg.env.max_steps, explore=True)
            seeds.append(runner.env.world_seeds.copy())
            assert rollout.actions.shape[:2] == (cfg.env.max_steps, NUM_ENVS)
            obs.append(rollout.obs[:-1, :, 0].transpose(1, 0, 2))  # (T, B, K) -> (B, T, K)
    finally:
        runner.stop()
    return np.stack(seeds), np.stack(obs)


@pytest.fixture(scope="module")
def tier2_runs():
    return {s: _tier2_games(s) for s in (0, 1, 2)} | {"0 again": _tier2_games(0)}


def test_tier2_runs_share_no_training_world_seed(tier2_runs):
    worlds = {s: set(tier2_runs[s][0].ravel().tolist()) for s in (0, 1, 2)}
    for s in (0, 1, 2):
        assert len(worlds[s]) == NUM_ENVS * ROUNDS
        assert max(worlds[s]) < TIER2_EVAL_BASE
    assert not (worlds[0] & worlds[1] or worlds[0] & worlds[2] or worlds[1] & worlds[2])


def test_tier2_equal_seeds_equal_games_different_seeds_different_games(tier2_runs):
    (seeds0, obs0), (seeds0b, obs0b), (_, obs1) = tier2_runs[0], tier2_runs["0 again"], tier2_runs[1]
    np.testing.assert_array_equal(seeds0, seeds0b)
    np.testing.assert_array_equal(obs0, obs0b)
    first0 = {o.tobytes() for o in obs0[:, :, 0].reshape(-1, obs0.shape[-1])}
    assert not any(o.tobytes() in first0 for o in obs1[:, :, 0].reshape(-1, obs1.shape[-1]))
