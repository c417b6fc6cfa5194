"""The manager's env: gymnasium's checker, vector == B single envs, rewards, RLlib's vector path."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rayso.common.seeding import EVAL_SEED_BASE, TRAIN_SEED_LIMIT, spawn_generators
from rayso.env.config import EnvConfig
from rayso.tier1.workers import FrozenWorkers
from rayso.tier2.manager_env import (
    ManagerEnv,
    ManagerVectorEnv,
    make_manager_env,
    register_manager_env,
    resolve_workers,
)

CONFIG = {"workers": "random_init", "workers_seed": 3, "weight": 2.0, "vision_cost": 0.2, "comm_cost": 0.1}


@pytest.fixture(scope="module")
def workers():
    return FrozenWorkers.random_init(EnvConfig(), seed=3)


def test_check_env_passes(workers):
    env = ManagerEnv(CONFIG, workers=workers)
    assert env.observation_space.shape == (42,)
    assert env.action_space.n == 4
    check_env(env, skip_render_check=True)


def test_vector_env_plays_like_single_envs(workers):
    B, seed = 5, 11
    vec = ManagerVectorEnv(CONFIG, num_envs=B, workers=workers)
    singles = [ManagerEnv(CONFIG, workers=workers) for _ in range(B)]
    obs, _ = vec.reset(seed=[seed + i for i in range(B)])
    single_obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_array_equal(obs, single_obs)
    rng = np.random.default_rng(0)
    total = np.zeros(B)
    for t in range(50):
        actions = rng.integers(0, 4, B)
        obs, reward, term, trunc, _ = vec.step(actions)
        steps = [e.step(int(a)) for e, a in zip(singles, actions)]
        # The workers' forward runs on a batch of B vs 1 rows: equal up to float32 rounding.
        np.testing.assert_allclose(obs, np.stack([s[0] for s in steps]), atol=1e-5)
        np.testing.assert_allclose(reward, [s[1] for s in steps], atol=1e-5)
        assert not term.any()
        assert (trunc == (t == 49)).all() and all(s[3] == (t == 49) for s in steps)
        total += reward
    # Different seeds give different games (the comparison above is not vacuous).
    assert len(set(np.round(total, 6))) == B


def test_reward_is_minus_regret_plus_weighted_cost(workers):
    env = ManagerEnv(CONFIG, workers=workers)
    env.reset(seed=0)
    cost = EnvConfig().cost_table
    for option in (0, 1, 2, 3, 3, 1):
        _, reward, _, _, info = env.step(option)
        assert info["cost"] == pytest.approx(cost[option])
        assert reward == pytest.approx(-(info["regret"] + 2.0 * cost[option]))
        assert info["regret"] > 0


def test_option_changes_what_workers_see(workers):
    """A game played under `both` differs from the same game under `none` (the option acts)."""
    returns = {}
    for option in (0, 3):
        env = ManagerEnv(CONFIG, workers=workers)
        env.reset(seed=5)
        returns[option] = sum(env.step(option)[4]["regret"] for _ in range(50))
    assert returns[0] != pytest.approx(returns[3])


def test_next_step_autoreset_and_training_seeds(workers):
    vec = ManagerVectorEnv(CONFIG, num_envs=3, workers=workers)
    first, _ = vec.reset(seed=1)
    first_seeds = vec.world_seeds.copy()
    for _ in range(50):
        vec.step(np.zeros(3, dtype=np.int64))
    obs, reward, term, trunc, _ = vec.step(np.zeros(3, dtype=np.int64))  # the reset call
    assert (reward == 0).all() and not term.any() and not trunc.any()
    assert not np.allclose(obs, first)  # new games, new world seeds
    assert (vec.world_seeds != first_seeds).all()
    # Training worlds never reach the evaluation range.
    assert (np.concatenate([first_seeds, vec.world_seeds]) < EVAL_SEED_BASE).all()


def test_a_run_seed_gives_each_sub_env_its_own_stream(workers):
    """reset(seed=s): sub-env i draws its worlds from SeedSequence(s).spawn(B)[i] (not s + i, which
    made runs s and s + 1 share B - 1 streams); child i does not depend on B."""

    def world_seeds(seed, B, games=3):
        vec = ManagerVectorEnv(CONFIG, num_envs=B, workers=workers)
        vec.reset(seed=seed)
        out = [vec.world_seeds.copy()]
        for _ in range(games - 1):
            for _ in range(51):  # 50 steps, then the autoreset call
                vec.step(np.zeros(B, dtype=np.int64))
            out.append(vec.world_seeds.copy())
        return np.stack(out, axis=1)  # (B, games)

    streams = spawn_generators(7, 4)
    want = np.array([[g.integers(0, TRAIN_SEED_LIMIT) for _ in range(3)] for g in streams])
    np.testing.assert_array_equal(world_seeds(7, 4), want)
    np.testing.assert_array_equal(world_seeds(7, 2), want[:2])
    runs = [set(world_seeds(s, 4).ravel().tolist()) for s in (0, 1, 2)]
    assert all(len(r) == 12 for r in runs)
    assert not (runs[0] & runs[1] or runs[0] & runs[2] or runs[1] & runs[2])


def test_step_before_reset_and_after_end_refused(workers):
    env = ManagerEnv(CONFIG, workers=workers)
    with pytest.raises(ValueError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for _ in range(50):
        env.step(0)
    with pytest.raises(ValueError, match="reset"):
        env.step(0)
    with pytest.raises(ValueError, match="seed"):
        ManagerVectorEnv(CONFIG, num_envs=2, workers=workers).reset(seed=[1, 2, 3])


def test_workers_must_match_the_world(workers):
    with pytest.raises(ValueError, match="num_landmarks"):
        resolve_workers(workers, dataclasses.replace(EnvConfig(), num_landmarks=4))
    with pytest.raises(ValueError, match="workers.json"):
        ManagerEnv({**CONFIG, "workers": "/nonexistent/tier1"})


def test_rllib_single_agent_runner_uses_the_vector_env():
    """RLlib's EnvRunner builds ManagerVectorEnv through `vector_entry_point` (one object, B worlds)."""
    from ray.rllib.algorithms.dqn import DQNConfig
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

    register_manager_env()
    config = (
        DQNConfig()
        .environment("rayso_manager", env_config=CONFIG)
        .env_runners(num_envs_per_env_runner=8, gym_env_vectorize_mode="vector_entry_point", rollout_fragment_length=50)
    )
    runner = SingleAgentEnvRunner(config=config)
    assert isinstance(runner.env.unwrapped, ManagerVectorEnv)
    assert runner.env.unwrapped.num_envs == 8
    episodes = runner.sample(num_timesteps=400, random_actions=True)
    assert sum(len(e) for e in episodes) == 400
    assert all(e.is_truncated for e in episodes) and all(len(e) == 50 for e in episodes)
    runner.stop()


def test_env_creator_picks_the_form():
    assert isinstance(make_manager_env(dict(CONFIG)), ManagerEnv)
    assert make_manager_env({**CONFIG, "num_envs": 4}).num_envs == 4


def test_stacked_workers_compute_the_frozen_actors(workers):
    from rayso.tier2.manager_env import StackedWorkers

    stacked = StackedWorkers.from_frozen(workers)
    assert isinstance(stacked, StackedWorkers)
    obs = np.random.default_rng(0).normal(size=(33, 3, 14)).astype(np.float32)
    out = stacked(obs)
    assert out.shape == (33, 3, 2) and np.abs(out).max() <= 1.0
    np.testing.assert_allclose(out, workers(obs), atol=1e-6)
    # Agents have their own actors: the same observation gives different actions per agent.
    same = np.repeat(obs[:, :1], 3, axis=1)
    assert not np.allclose(stacked(same)[:, 0], stacked(same)[:, 1])


def test_workers_over_more_views_than_one_forward_takes_give_each_view_its_action():
    import torch

    from rayso.tier1.workers import FORWARD_ROWS

    shared = FrozenWorkers.random_init(EnvConfig(), seed=5, shared=True)  # one module: B x N rows
    worlds = FORWARD_ROWS // 3 + 50  # 3 workers a world: the rows span two forwards
    obs = np.random.default_rng(1).normal(size=(worlds, 3, 14)).astype(np.float32)
    (module,) = shared.modules.values()
    with torch.no_grad():
        whole = module.actor(torch.from_numpy(obs.reshape(-1, 14))).numpy().reshape(worlds, 3, 2)
    # the same actions as one forward over every view (to the rounding of a matmul's batch size)
    np.testing.assert_allclose(shared(obs), whole, atol=1e-6)


def test_gymnasium_registry_makes_both_forms():
    register_manager_env()
    vec = gym.make_vec(
        "rayso/Manager-v0", num_envs=4, vectorization_mode="vector_entry_point", config={"workers": "random_init"}
    )
    assert isinstance(vec.unwrapped, ManagerVectorEnv) and vec.reset(seed=0)[0].shape == (4, 42)
    assert gym.make("rayso/Manager-v0", config={"workers": "random_init"}).reset(seed=0)[0].shape == (42,)


def test_worlds_of_several_settings_step_as_their_own_settings_would(workers):
    """A bundle's worlds: K settings x E worlds in one ManagerWorlds (per-world (w, c_v, c_c), one
    worker forward) give each world exactly the observations, rewards, costs and regrets that a
    ManagerWorlds of its own setting gives on the same seeds and options."""
    from rayso.tier2.manager_env import ManagerWorlds

    settings = [(1.0, 0.2, 0.1), (10.0, 0.5, 0.1), (0.01, 0.1, 10.0)]
    E, rng = 4, np.random.default_rng(5)
    seeds = np.arange(100, 100 + E)
    rows = np.repeat(np.array(settings), E, axis=0)  # (K*E, 3), member-major
    bundle = ManagerWorlds(EnvConfig(), workers, len(rows), settings=rows)
    alone = [ManagerWorlds(EnvConfig(weight=w, vision_cost=cv, comm_cost=cc), workers, E) for w, cv, cc in settings]
    got, want = bundle.reset(np.tile(seeds, len(settings))), np.concatenate([a.reset(seeds) for a in alone])
    np.testing.assert_array_equal(got, want)
    paid = set()
    for _ in range(EnvConfig().max_steps):
        options = rng.integers(0, 4, len(rows))
        got = bundle.step(options)  # obs, reward, truncated, regret, cost
        parts = [a.step(options[k * E : (k + 1) * E]) for k, a in enumerate(alone)]
        for i, name in enumerate(("obs", "reward", "truncated", "regret", "cost")):
            np.testing.assert_array_equal(got[i], np.concatenate([part[i] for part in parts]), err_msg=name)
        paid |= set(np.round(got[4], 6))
    assert {0.5, 10.0, 10.1} <= paid  # the settings' own costs were booked (c_v of 0.5, c_c of 10, both)
    assert not np.array_equal(*[rows[:E, 0], rows[E : 2 * E, 0]])  # and the worlds' weights differ


def test_worlds_refuse_settings_of_the_wrong_shape(workers):
    from rayso.tier2.manager_env import ManagerWorlds

    with pytest.raises(ValueError, match="settings"):
        ManagerWorlds(EnvConfig(), workers, 4, settings=np.ones((3, 3)))
