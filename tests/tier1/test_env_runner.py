"""The batched Tier I EnvRunner: complete, replayable RLlib episodes, RLlib's counters."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns

from rayso.common.seeding import TIER1_EVAL_SEED_BASE as EVAL_SEED_BASE
from rayso.env.vector import SoSVectorEnv
from rayso.tier1.config import Tier1Config
from rayso.tier1.env_runner import SoSEnvRunner
from rayso.tier1.train import build_ddpg_config


@pytest.fixture(scope="module")
def runner():
    cfg = Tier1Config.load("quick")
    cfg = dataclasses.replace(
        cfg,
        tier1=dataclasses.replace(cfg.tier1, num_envs=4),
        ddpg=dataclasses.replace(cfg.ddpg, actor_hiddens=(16,), critic_hiddens=(16,), initial_random_steps=0),
    )
    config = build_ddpg_config(cfg)
    r = SoSEnvRunner(config=config, worker_index=0)
    yield cfg, r
    r.stop()


def test_runner_is_selected_by_default():
    assert build_ddpg_config(Tier1Config.load("quick")).env_runner_cls is SoSEnvRunner


def test_episodes_are_complete_games_that_replay_exactly(runner):
    cfg, r = runner
    episodes = r.sample(num_timesteps=300, explore=True)
    T = cfg.env.max_steps
    assert len(episodes) == 8  # ceil(300 / (4 worlds x 50 steps)) = 2 rounds of 4 games
    for ep in episodes:
        assert ep.is_done and ep.env_steps() == T
        # Time limit, not a terminal state: the critic bootstraps from the last observation.
        assert all(e.is_truncated and not e.is_terminated for e in ep.agent_episodes.values())
        assert sorted(ep.agent_episodes) == [f"agent_{i}" for i in range(cfg.env.num_agents)]
        assert {ep.module_for(a) for a in ep.agent_episodes} == {f"worker_{i}" for i in range(cfg.env.num_agents)}
    seeds = [ep.agent_episodes["agent_0"].infos[0]["seed"] for ep in episodes]
    assert len(set(seeds)) == len(seeds) and max(seeds) < EVAL_SEED_BASE
    # Replaying the recorded actions from the recorded seeds gives the recorded data.
    venv = SoSVectorEnv(cfg.train_env, num_worlds=len(episodes))
    obs, _ = venv.reset(seeds)
    agents = [f"agent_{i}" for i in range(cfg.env.num_agents)]
    sa = [[ep.agent_episodes[a] for a in agents] for ep in episodes]
    for t in range(T):
        want_obs = np.stack([[e.get_observations(t) for e in row] for row in sa])
        np.testing.assert_allclose(obs, want_obs, rtol=0, atol=1e-6)
        actions = np.stack([[e.get_actions(t) for e in row] for row in sa])
        assert np.abs(actions).max() <= 1.0
        obs, rewards, *_ = venv.step(actions)
        np.testing.assert_allclose(rewards, np.stack([[e.get_rewards(t) for e in row] for row in sa]), rtol=1e-6)


def test_greedy_sampling_uses_each_workers_actor(runner):
    cfg, r = runner
    ep = r.sample(num_episodes=1, explore=False)[0]
    for i in range(cfg.env.num_agents):
        e = ep.agent_episodes[f"agent_{i}"]
        obs = torch.as_tensor(np.stack([e.get_observations(t) for t in range(5)]), dtype=torch.float32)
        with torch.no_grad():
            want = r.module[f"worker_{i}"].forward_inference({Columns.OBS: obs})[Columns.ACTIONS].numpy()
        np.testing.assert_allclose(np.stack([e.get_actions(t) for t in range(5)]), want, rtol=1e-6)


def test_counters_match_rllibs(runner):
    cfg, r = runner
    r.get_metrics()  # drain
    episodes = r.sample(num_episodes=4, explore=True)
    metrics = r.get_metrics()
    steps = sum(e.env_steps() for e in episodes)
    assert metrics["num_env_steps_sampled"] == steps == 4 * cfg.env.max_steps
    assert metrics["num_module_steps_sampled"]["worker_1"] == steps
    assert metrics["num_episodes"] == 4
    np.testing.assert_allclose(
        float(np.asarray(metrics["episode_return_mean"])), np.mean([e.get_return() for e in episodes]), rtol=1e-6
    )
