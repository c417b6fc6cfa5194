"""The worker that reads what it sees as sets of entities (``ddpg.encoder: set``): its action does
not depend on the order of the landmarks or of the agents in its view; an entity out of view
changes nothing and gets no gradient; the stacked update is N separate DDPG updates of it; and it
round-trips through the inference-only workers' files. Each for both poolings of a set (its mean,
and its mean beside its max: ``ddpg.entity_pool``) and both kinds of entity features (positions,
and positions with their relations: ``ddpg.entity_features``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.metrics import NUM_ENV_STEPS_SAMPLED_LIFETIME

from rayso.algorithms.ddpg import DDPGConfig
from rayso.algorithms.ddpg.torch.entity_net import FEATURE_SETS, POOLS, EntityLayout, EntityNet
from rayso.common.config import build, config_path, deep_merge, load_profile
from rayso.env.config import EnvConfig
from rayso.tier1.actors import load_actors, save_actor
from rayso.tier1.config import Tier1Config
from rayso.tier1.modules import worker_module_spec

L, A = 3, 2  # landmarks and other agents in a worker's observation
LAYOUT = EntityLayout(L, A)
D = LAYOUT.obs_dim  # 4 + 2 (L + A) = 14
OBS_SPACE = gym.spaces.Box(-np.inf, np.inf, (D,), np.float32)
ACT_SPACE = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
MIDS = ["m0", "m1", "m2"]
# (entity_pool, entity_features): each pooling over positions, and relations over the mean
VARIANTS = [*((pool, "position") for pool in POOLS), *(("mean", f) for f in FEATURE_SETS if f != "position")]


def _obs(rng: np.random.Generator, n: int) -> np.ndarray:
    """Observations with about a third of the entities out of view (their pairs zeros)."""
    obs = rng.normal(size=(n, D)).astype(np.float32)
    absent = rng.random((n, L + A)) < 0.35
    obs[:, 4:].reshape(n, L + A, 2)[absent] = 0.0
    return obs


def _permute(obs: np.ndarray, landmarks, agents) -> np.ndarray:
    """The same view with the landmarks and the agents each listed in another order."""
    pairs = obs[:, 4:].reshape(len(obs), L + A, 2)
    order = list(landmarks) + [L + a for a in agents]
    return np.concatenate([obs[:, :4], pairs[:, order].reshape(len(obs), -1)], axis=1)


def _net(seed: int = 0, pool: str = "mean", features: str = "position", **kw) -> EntityNet:
    torch.manual_seed(seed)
    return EntityNet(EntityLayout(L, A, pool, features), [16, 8], [12], 2, torch.nn.ReLU, **kw)


@pytest.mark.parametrize(("pool", "features"), VARIANTS)
def test_the_action_does_not_depend_on_the_order_of_the_entities_in_view(pool, features):
    net, rng = _net(pool=pool, features=features), np.random.default_rng(0)
    obs = _obs(rng, 32)
    with torch.no_grad():
        out = net(torch.from_numpy(obs))
        for landmarks, agents in (([2, 0, 1], [1, 0]), ([1, 2, 0], [0, 1])):
            torch.testing.assert_close(net(torch.from_numpy(_permute(obs, landmarks, agents))), out)
        # A landmark listed as an agent is another view: the check can fail.
        swapped = obs.copy()
        swapped[:, [8, 9, 10, 11]] = obs[:, [10, 11, 8, 9]]  # landmark 2 <-> agent 0
        assert not torch.allclose(net(torch.from_numpy(swapped)), out)


@pytest.mark.parametrize(("pool", "features"), VARIANTS)
def test_an_entity_out_of_view_changes_nothing_and_gets_no_gradient(pool, features):
    net, rng = _net(1, pool, features), np.random.default_rng(1)
    obs = _obs(rng, 16)
    obs[:, 4:].reshape(16, L + A, 2)[:, 1] = 0.0  # landmark 1 out of view everywhere
    x = torch.from_numpy(obs).requires_grad_(True)
    net(x).sum().backward()
    assert torch.all(x.grad[:, 6:8] == 0)  # landmark 1's slots
    assert torch.any(x.grad[:, 4:6] != 0)  # landmark 0's, where it is in view
    # Nothing in view: the entity layers get no gradient at all; the rest of the network does.
    net.zero_grad()
    blind = torch.from_numpy(obs).clone()
    blind[:, 4:] = 0.0
    net(blind).sum().backward()
    assert all(torch.all(p.grad == 0) for p in net.phi.parameters())
    assert any(torch.any(p.grad != 0) for p in net.rho.parameters())


def _learner(stacked: bool, pool: str = "mean", features: str = "position"):
    config = (
        DDPGConfig()
        .environment(observation_space=OBS_SPACE, action_space=ACT_SPACE)
        .multi_agent(policies=set(MIDS), policy_mapping_fn=lambda aid, *a, **k: aid)
        .training(
            encoder="set",
            entity_hiddens=[8, 6],
            entity_pool=pool,
            entity_features=features,
            landmarks=L,
            actor_hiddens=[8],
            critic_hiddens=[9, 7],
            gamma=0.9,
            tau=0.2,
            actor_lr=1e-2,
            critic_lr=2e-2,
            stacked_update=stacked,
        )
    )
    return config.build_learner(spaces={m: (OBS_SPACE, ACT_SPACE) for m in MIDS})


def _batch(seed: int, n: int = 16) -> MultiAgentBatch:
    rng = np.random.default_rng(seed)
    cols = {
        m: SampleBatch(
            {
                Columns.OBS: _obs(rng, n),
                Columns.ACTIONS: rng.uniform(-1, 1, size=(n, 2)).astype(np.float32),
                Columns.REWARDS: rng.normal(size=n).astype(np.float32),
                Columns.NEXT_OBS: _obs(rng, n),
                Columns.TERMINATEDS: rng.random(n) < 0.3,
            }
        )
        for m in MIDS
    }
    return MultiAgentBatch(cols, env_steps=n)


@pytest.mark.parametrize(("pool", "features"), VARIANTS)
def test_the_stacked_update_is_n_separate_updates_of_set_workers(pool, features):
    torch.manual_seed(0)
    separate, stacked = _learner(False, pool, features), _learner(True, pool, features)
    assert isinstance(separate.module["m0"].unwrapped().pi, EntityNet)
    assert stacked._groups[0].entity == (EntityLayout(L, A, pool, features), 2)
    stacked.module.set_state(separate.module.get_state())
    start = {m: {k: v.clone() for k, v in separate.module[m].state_dict().items()} for m in MIDS}
    for step in range(5):
        b = _batch(step)
        separate.update(batch=b, timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**6 + step})
        stacked.update(batch=b, timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**6 + step})
    for m in MIDS:
        got, want = stacked.module[m].state_dict(), separate.module[m].state_dict()
        assert set(got) == set(want) and any(k.startswith("target_") for k in got)
        for k in want:
            assert not torch.equal(want[k], start[m][k]), f"{m}.{k} never moved"
            torch.testing.assert_close(got[k], want[k], rtol=1e-5, atol=1e-5, msg=f"{m}.{k}")


@pytest.mark.parametrize(("pool", "features"), VARIANTS)
def test_set_workers_round_trip_through_the_inference_files(tmp_path, pool, features):
    env = EnvConfig(num_agents=A + 1, num_landmarks=L)
    torch.manual_seed(3)
    kw = {"encoder": "set", "entity_hiddens": [16, 8], "entity_pool": pool, "entity_features": features}
    module = worker_module_spec(env, actor_hiddens=[12], **kw).build()
    entry = {**save_actor(module, tmp_path / "actors" / "worker.npz"), "file": "actors/worker.npz"}
    assert entry["encoder"] == "set" and entry["entity_hiddens"] == [16, 8] and entry["actor_hiddens"] == [12]
    assert entry["entity_pool"] == pool and entry["entity_features"] == features
    (loaded,) = load_actors(tmp_path, env, {"worker": entry}).values()
    obs = torch.from_numpy(_obs(np.random.default_rng(4), 8))
    with torch.no_grad():
        torch.testing.assert_close(loaded.actor(obs), module.actor(obs))


def test_a_set_pooled_by_its_max_keeps_the_entity_its_mean_dilutes():
    """mean_max: one entity far larger than the rest moves the max fully, the mean by a fraction;
    an empty set pools to zeros."""
    layout = EntityLayout(L, A, "mean_max")
    h = torch.zeros(1, L + A, 2)
    h[0, 0] = torch.tensor([9.0, -1.0])  # landmark 0
    mask = torch.tensor([[True, True, True, False, False]])  # three landmarks, no agent in view
    pooled = layout.pooled(h, mask)[0]
    assert layout.pooled_width(2) == 8  # [mean, max] of the landmarks, then of the agents (none: zeros)
    torch.testing.assert_close(pooled, torch.tensor([3.0, -1 / 3, 9.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="`entity_pool` must be one of mean, mean_max"):
        EntityLayout.of(D, L, "max")


def test_relational_features_are_each_entitys_distances_to_the_agent_and_the_nearest_of_the_other_kind():
    """Landmarks at (1, 0), (0, 2), out of view, (3, 0); agents at (1, 1), out of view: each
    landmark's nearest agent in view is agent 0, agent 0's nearest landmark is landmark 0; the
    agent out of view enters no minimum, and an entity out of view carries zeros."""
    layout = EntityLayout(L, A, "mean", "relational")
    obs = torch.zeros(1, D)
    obs[0, 4:].view(L + A, 2)[:] = torch.tensor([[1.0, 0.0], [0.0, 2.0], [0.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    _, entities, mask = layout.entities(obs)
    assert mask.tolist() == [[True, True, False, True, False]]
    want = torch.tensor(
        [  # |e|, nearest of the other kind in view, whether there is one
            [1.0, 1.0, 1.0],
            [2.0, 2**0.5, 1.0],
            [0.0, 0.0, 0.0],
            [2**0.5, 1.0, 1.0],
            [0.0, 0.0, 0.0],
        ]
    )
    torch.testing.assert_close(entities[0, :, 4:], want)
    # Without the agent in view, no landmark has a neighbour of the other kind.
    obs[0, 4 + 2 * L : 6 + 2 * L] = 0.0
    _, entities, _ = layout.entities(obs)
    assert torch.all(entities[0, :, 5:] == 0)
    with pytest.raises(ValueError, match="`entity_features` must be one of position, relational"):
        EntityLayout.of(D, L, "mean", "pairs")


def test_a_set_encoder_with_a_centralised_critic_is_refused_by_key():
    profile = load_profile(config_path("tier1.yaml"), "quick")
    bad = deep_merge(profile, {"ddpg": {"encoder": "set", "centralised_critic": True}})
    with pytest.raises(ValueError, match="`ddpg.encoder` = set is decentralised"):
        build(Tier1Config, bad)


def test_set_workers_train_with_rllib_and_export_as_one_shared_module(ray_local, tmp_path):
    """quick_n6_set at a tiny budget: one RLlib iteration of the shared set module over the
    batched runner, exported, restored alone with the learner's own actions for all six."""
    from support.tier1 import tiny_tier1

    from rayso.tier1.train import build_ddpg_config, export_workers
    from rayso.tier1.workers import load_workers

    cfg = tiny_tier1(Tier1Config.load("quick_n6_set"))
    algo = build_ddpg_config(cfg).build_algo()
    try:
        result = algo.train()
        assert result["learners"]["worker"]["num_module_steps_trained_lifetime"] > 0
        export_workers(algo, cfg, tmp_path)
        workers = load_workers(tmp_path)
        module = algo.learner_group._learner.module["worker"]
        assert isinstance(module.unwrapped().pi, EntityNet) and list(workers.modules) == ["worker"]
        obs = _obs_of(cfg.env, 32)
        got = workers(obs)
        with torch.no_grad():
            for i in range(cfg.env.num_agents):
                want = module.forward_inference({Columns.OBS: torch.from_numpy(obs[:, i])})[Columns.ACTIONS]
                np.testing.assert_allclose(got[:, i], want.numpy(), rtol=1e-6, atol=1e-7)
    finally:
        algo.stop()


def _obs_of(env: EnvConfig, n: int) -> np.ndarray:
    """(n, N, D) observations of ``env``'s layout, some entities out of view."""
    rng = np.random.default_rng(5)
    obs = rng.normal(size=(n, env.num_agents, env.obs_dim)).astype(np.float32)
    entities = (env.obs_dim - 4) // 2
    obs[..., 4:].reshape(n, env.num_agents, entities, 2)[rng.random((n, env.num_agents, entities)) < 0.4] = 0.0
    return obs


def test_the_set_worker_module_round_trips_through_its_rllib_checkpoint(tmp_path):
    from ray.rllib.core.rl_module.rl_module import RLModule

    env = EnvConfig(num_agents=A + 1, num_landmarks=L)
    torch.manual_seed(6)
    module = worker_module_spec(env, encoder="set", entity_hiddens=[16], inference_only=False).build()
    module.save_to_path(str(tmp_path / "worker"))
    restored = RLModule.from_checkpoint(str(tmp_path / "worker"))
    assert isinstance(restored.pi, EntityNet) and isinstance(restored.qf, EntityNet)
    obs, act = torch.from_numpy(_obs(np.random.default_rng(7), 8)), torch.rand(8, 2) * 2 - 1
    with torch.no_grad():
        torch.testing.assert_close(restored.actor(obs), module.actor(obs))
        torch.testing.assert_close(restored.critic(obs, act), module.critic(obs, act))
