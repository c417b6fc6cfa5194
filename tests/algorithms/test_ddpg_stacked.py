"""The fast DDPG path: the stacked learner updates N modules exactly as N separate DDPG
updates would, and the flat transition replay stores and samples what the episodes held."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.env.multi_agent_episode import MultiAgentEpisode
from ray.rllib.env.single_agent_episode import SingleAgentEpisode
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.metrics import NUM_ENV_STEPS_SAMPLED_LIFETIME

from rayso.algorithms.ddpg import DDPGConfig
from rayso.algorithms.ddpg.flat_replay import FlatTransitionReplay
from rayso.algorithms.ddpg.torch.stacked_ddpg_torch_learner import StackedDDPGTorchLearner

OBS_SPACE = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
ACT_SPACE = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
MIDS = ["m0", "m1", "m2"]


def make_learner(stacked: bool, central: bool = False):
    config = (
        DDPGConfig()
        .environment(observation_space=OBS_SPACE, action_space=ACT_SPACE)
        .multi_agent(policies=set(MIDS), policy_mapping_fn=lambda aid, *a, **k: aid)
        .training(
            actor_hiddens=[8, 6],
            critic_hiddens=[9, 7, 5],
            gamma=0.9,
            tau=0.2,
            actor_lr=1e-2,
            critic_lr=2e-2,
            stacked_update=stacked,
            flat_replay=central,
            centralised_critic=central,
        )
    )
    return config.build_learner(spaces={m: (OBS_SPACE, ACT_SPACE) for m in MIDS})


def batch(seed: int, n: int = 16) -> MultiAgentBatch:
    rng = np.random.default_rng(seed)
    cols = {}
    for m in MIDS:
        cols[m] = SampleBatch(
            {
                Columns.OBS: rng.normal(size=(n, 5)).astype(np.float32),
                Columns.ACTIONS: rng.uniform(-1, 1, size=(n, 2)).astype(np.float32),
                Columns.REWARDS: rng.normal(size=n).astype(np.float32),
                Columns.NEXT_OBS: rng.normal(size=(n, 5)).astype(np.float32),
                Columns.TERMINATEDS: rng.random(n) < 0.3,
            }
        )
    return MultiAgentBatch(cols, env_steps=n)


def test_stacked_update_equals_separate_updates():
    torch.manual_seed(0)
    separate = make_learner(False)
    stacked = make_learner(True)
    assert isinstance(stacked, StackedDDPGTorchLearner) and not isinstance(separate, StackedDDPGTorchLearner)
    # Same start: the stacked learner takes the separate one's weights through RLlib's set_state.
    stacked.module.set_state(separate.module.get_state())
    start = {m: {k: v.clone() for k, v in separate.module[m].state_dict().items()} for m in MIDS}
    for step in range(5):
        b = batch(step)
        separate.update(batch=b, timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**6 + step})
        stacked.update(batch=b, timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**6 + step})
    for m in MIDS:
        got, want = stacked.module[m].state_dict(), separate.module[m].state_dict()
        assert set(got) == set(want) and any(k.startswith("target_") for k in got)
        for k in want:
            assert not torch.equal(want[k], start[m][k]), f"{m}.{k} never moved"
            torch.testing.assert_close(got[k], want[k], rtol=1e-5, atol=1e-5, msg=f"{m}.{k}")
    # The modules stay independent: each has its own weights.
    assert not torch.allclose(
        stacked.module["m0"].state_dict()["pi.0.weight"], stacked.module["m1"].state_dict()["pi.0.weight"]
    )


def test_centralised_critic_losses_are_maddpgs():
    """With ``centralised_critic`` every critic reads all modules' (o, a) of the joint row:
    the stacked losses equal MADDPG's, computed module by module with the modules' own nets
    (critic: y_i = r_i + gamma (1 - d_i) Q'_i(o'_1..N, mu'_1(o'_1)..mu'_N(o'_N)); actor: Q_i with
    a_i = mu_i(o_i) and the other actions as replayed); the actors still read o_i only."""
    torch.manual_seed(2)
    learner = make_learner(True, central=True)
    for m in MIDS:
        mod = learner.module[m].unwrapped()
        assert mod.qf[0].in_features == 3 * (5 + 2) and mod.pi[0].in_features == 5
    cols = batch(3).policy_batches
    (group,) = learner._groups
    critic_loss, actor_loss, _ = learner._group_losses(group, [cols[m] for m in group.mids])
    t = {m: {k: torch.as_tensor(np.asarray(v)).float() for k, v in cols[m].items()} for m in group.mids}
    mods = [learner.module[m].unwrapped() for m in group.mids]
    obs = torch.cat([t[m][Columns.OBS] for m in group.mids], -1)
    nxt = torch.cat([t[m][Columns.NEXT_OBS] for m in group.mids], -1)
    acts = [t[m][Columns.ACTIONS] for m in group.mids]
    with torch.no_grad():
        mu_next = torch.cat([mod.actor(t[m][Columns.NEXT_OBS], target=True) for m, mod in zip(group.mids, mods)], -1)
        for i, (m, mod) in enumerate(zip(group.mids, mods)):
            y = t[m][Columns.REWARDS] + 0.9 * (1 - t[m][Columns.TERMINATEDS]) * mod.target_qf(
                torch.cat([nxt, mu_next], -1)
            ).squeeze(-1)
            q = mod.qf(torch.cat([obs, *acts], -1)).squeeze(-1)
            torch.testing.assert_close(critic_loss[i], torch.mean((q - y) ** 2), rtol=1e-5, atol=1e-6)
            own = [mod.actor(t[m][Columns.OBS]) if j == i else a for j, a in enumerate(acts)]
            q_mu = mod.qf(torch.cat([obs, *own], -1)).squeeze(-1)
            torch.testing.assert_close(actor_loss[i], -q_mu.mean(), rtol=1e-5, atol=1e-6)
    # And it learns: a few updates move every module's critic and actor.
    before = {m: {k: v.clone() for k, v in learner.module[m].state_dict().items()} for m in MIDS}
    for step in range(3):
        learner.update(batch=batch(10 + step), timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**6 + step})
    for m in MIDS:
        after = learner.module[m].state_dict()
        assert not torch.equal(after["qf.0.weight"], before[m]["qf.0.weight"])
        assert not torch.equal(after["pi.0.weight"], before[m]["pi.0.weight"])


def test_centralised_critic_needs_the_fast_path():
    config = (
        DDPGConfig()
        .environment(observation_space=OBS_SPACE, action_space=ACT_SPACE)
        .training(centralised_critic=True, stacked_update=True, flat_replay=False)
    )
    with pytest.raises(ValueError, match="centralised_critic.*flat_replay"):
        config.validate()


def test_joint_replay_rows_are_the_same_step_for_every_module():
    replay = FlatTransitionReplay(capacity=40, seed=0)
    for k in range(3):
        ma = MultiAgentEpisode(agent_to_module_mapping_fn=lambda aid, ep: aid.replace("a", "m"))
        rng = np.random.default_rng(k)
        ma.add_env_reset(observations={a: rng.normal(size=3).astype(np.float32) for a in ("a0", "a1")})
        for t in range(4):
            ma.add_env_step(
                observations={a: rng.normal(size=3).astype(np.float32) for a in ("a0", "a1")},
                actions={a: rng.uniform(-1, 1, 2).astype(np.float32) for a in ("a0", "a1")},
                rewards={"a0": float(100 * k + t), "a1": float(100 * k + t + 0.5)},
                truncateds={"__all__": t == 3, "a0": t == 3, "a1": t == 3},
            )
        replay.add_episodes([ma])
    joint = replay.sample(64, joint=True)
    np.testing.assert_array_equal(joint["m0"][Columns.REWARDS] + 0.5, joint["m1"][Columns.REWARDS])
    apart = replay.sample(64)
    assert not np.array_equal(apart["m0"][Columns.REWARDS] + 0.5, apart["m1"][Columns.REWARDS])


def test_stacked_learner_state_round_trips_with_adam_moments():
    torch.manual_seed(1)
    a = make_learner(True)
    a.update(batch=batch(0), timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 1})
    b = make_learner(True)
    b.set_state(a.get_state())
    for learner in (a, b):
        learner.update(batch=batch(1), timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 2})
    for m in MIDS:
        for k, v in a.module[m].state_dict().items():
            torch.testing.assert_close(b.module[m].state_dict()[k], v, rtol=0, atol=0)


def test_flat_replay_stores_transitions_and_bootstraps_truncations():
    eps = []
    for seed, terminated in ((0, False), (1, True)):
        rng = np.random.default_rng(seed)
        ep = SingleAgentEpisode(observations=[rng.normal(size=3).astype(np.float32)])
        for t in range(4):
            ep.add_env_step(
                rng.normal(size=3).astype(np.float32),
                rng.uniform(-1, 1, 2).astype(np.float32),
                float(t + 10 * seed),
                terminated=terminated and t == 3,
                truncated=not terminated and t == 3,
            )
        eps.append(ep)
    replay = FlatTransitionReplay(capacity=6, seed=0)
    assert replay.add_episodes(eps) == 8
    ring = replay.rings["default_policy"]
    assert ring.size == 6  # capacity 6: the two oldest transitions were overwritten
    obs0 = np.asarray(eps[1].get_observations())
    # The ring holds the newest 6: episode 0's last two steps, then episode 1's four.
    rows = [(ring.pos + j) % 6 for j in range(6)]
    np.testing.assert_array_equal(ring.rewards[rows], [2, 3, 10, 11, 12, 13])
    np.testing.assert_array_equal(ring.obs[rows[2:]], obs0[:4])
    np.testing.assert_array_equal(ring.next_obs[rows[2:]], obs0[1:])
    # Only the terminated episode's last step stops the bootstrap; the truncated one does not.
    np.testing.assert_array_equal(ring.terminateds[rows], [False, False, False, False, False, True])
    sample = replay.sample(64)["default_policy"]
    assert sample[Columns.OBS].shape == (64, 3) and sample[Columns.ACTIONS].shape == (64, 2)
    assert set(np.unique(sample[Columns.REWARDS])) <= {2, 3, 10, 11, 12, 13}


def _episodes(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    eps = []
    for _ in range(n):
        ep = SingleAgentEpisode(observations=[rng.normal(size=3).astype(np.float32)])
        for t in range(4):
            ep.add_env_step(
                rng.normal(size=3).astype(np.float32),
                rng.uniform(-1, 1, 2).astype(np.float32),
                float(rng.normal()),
                truncated=t == 3,
            )
        eps.append(ep)
    return eps


@pytest.mark.parametrize("episodes", [2, 5])  # part-filled, and wrapped around the ring
def test_flat_replay_saved_and_loaded_samples_what_the_original_samples(tmp_path, episodes):
    a = FlatTransitionReplay(capacity=10, seed=3)
    a.add_episodes(_episodes(episodes))
    a.sample(7)  # move the sampling stream
    a.save(tmp_path / "replay.npz")
    b = FlatTransitionReplay(capacity=10, seed=99)
    b.load(tmp_path / "replay.npz")
    assert b.sizes() == a.sizes() and b.rings["default_policy"].pos == a.rings["default_policy"].pos
    for _ in range(2):  # the same batches, and the same rows written next
        sa, sb = a.sample(16)["default_policy"], b.sample(16)["default_policy"]
        for col in sa:
            np.testing.assert_array_equal(sa[col], sb[col])
        more = _episodes(1, seed=7)
        a.add_episodes(more), b.add_episodes(more)
    with pytest.raises(ValueError, match="capacity 10, this run's is 11"):
        FlatTransitionReplay(capacity=11).load(tmp_path / "replay.npz")


def test_stacked_polyak_update_equals_hand_computed():
    learner = make_learner(True)
    tau = learner.config.tau
    for m in MIDS:
        module = learner.module[m].unwrapped()
        with torch.no_grad():  # move the main nets away from their targets (through the module's own params)
            for p in list(module.qf.parameters()) + list(module.pi.parameters()):
                p.add_(1.0 + MIDS.index(m))
    before = {m: {k: v.clone() for k, v in learner.module[m].state_dict().items()} for m in MIDS}
    learner.after_gradient_based_update(timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**9})
    for m in MIDS:
        sd = learner.module[m].state_dict()
        for net in ("pi", "qf"):
            for k in [k for k in sd if k.startswith(net + ".")]:
                t = f"target_{k}"
                torch.testing.assert_close(sd[t], tau * before[m][k] + (1 - tau) * before[m][t])
                assert not torch.allclose(sd[t], before[m][t])
