"""The manager that reads its workers as a set (``dqn.encoder: set``): its Q values do not depend
on the workers' order, in its own forward and in the stacked one; it round-trips through its
checkpoint as the manager the evaluation loads; what it cannot do is refused by key. (That its
stacked update is RLlib's own DQN update of the module: tests/algorithms/test_stacked_dqn.py.)"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rayso.algorithms.dqn.members import MemberReplays, Rollout
from rayso.algorithms.dqn.torch.set_q import SetDQNTorchRLModule
from rayso.algorithms.dqn.torch.stacked_q import stack_modules, stacked_q
from rayso.tier2.config import Tier2Config
from rayso.tier2.managers import load_learned
from rayso.tier2.train import manager_module_spec, stack_plan

N = 6  # workers


def _cfg(encoder: str = "set", **dqn) -> Tier2Config:
    env = {"num_agents": N, "num_landmarks": N}
    return Tier2Config.load("quick", overrides={"env": env, "dqn": {"encoder": encoder, "hiddens": [32, 16], **dqn}})


def _module(encoder: str = "set", seed: int = 0, **dqn):
    torch.manual_seed(seed)
    return manager_module_spec(_cfg(encoder, **dqn), inference_only=False).build()


def _permuted(obs: torch.Tensor, order) -> torch.Tensor:
    """(B, N * D) with the workers' blocks of D values in ``order``."""
    b, width = obs.shape
    return obs.view(b, N, width // N)[:, list(order)].reshape(b, width)


def _q(module, obs: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return module.compute_q_values({"obs": obs})["qf_preds"]


@pytest.mark.parametrize("pool", ["mean", "mean_max"])
def test_permuting_the_workers_leaves_the_q_values_unchanged(pool):
    module = _module(head_hiddens=[8], pool=pool)
    assert isinstance(module, SetDQNTorchRLModule) and module.encoder.pool == pool
    obs = torch.randn(64, module.observation_space.shape[0])
    q = _q(module, obs)
    for order in ([5, 4, 3, 2, 1, 0], [1, 2, 0, 3, 5, 4]):
        torch.testing.assert_close(_q(module, _permuted(obs, order)), q, rtol=1e-5, atol=1e-6)
    # The paper's MLP over the concatenation does depend on the order: the check can fail.
    mlp = _module("mlp")
    assert not torch.allclose(_q(mlp, _permuted(obs, [5, 4, 3, 2, 1, 0])), _q(mlp, obs), atol=1e-3)


@pytest.mark.parametrize("pool", ["mean", "mean_max"])
def test_the_stacked_forward_is_each_modules_forward_and_invariant_too(pool):
    """K = 3 set modules stacked: each member's slice of the stacked Q values is its own module's
    Q values, for any order of the workers."""
    modules = [_module(seed=k, head_hiddens=[8], pool=pool) for k in range(3)]
    stack = stack_modules(modules, trainable=False)
    assert stack.pool == (N, 2, pool)  # N workers, pooled after the encoder's two layers
    obs = torch.randn(3, 40, modules[0].observation_space.shape[0])
    q = stacked_q(stack, obs)
    for k, module in enumerate(modules):
        torch.testing.assert_close(q[k], _q(module, obs[k]), rtol=1e-5, atol=1e-6)
    shuffled = torch.stack([_permuted(o, [3, 0, 4, 1, 5, 2]) for o in obs])
    torch.testing.assert_close(stacked_q(stack, shuffled), q, rtol=1e-5, atol=1e-6)


def test_set_and_mlp_managers_are_not_stacked_together():
    with pytest.raises(ValueError, match="must pool the same workers"):
        stack_modules([_module(), _module("mlp", hiddens=[32, 16])], trainable=False)
    with pytest.raises(ValueError, match="must pool the same workers"):
        stack_modules([_module(), _module(pool="mean_max")], trainable=False)


def test_mean_max_pools_the_workers_mean_beside_their_max():
    """``dqn.pool: mean_max``: the latent is [mean, max] over the workers of ``phi``'s output,
    and the head reads its 2h values (the mean pool: h)."""
    flat = torch.randn(4, _module().observation_space.shape[0])
    for pool, width in (("mean", 16), ("mean_max", 32)):
        module = _module(pool=pool)
        x = module.encoder.phi(flat.view(4, N, -1))
        expected = x.mean(dim=-2) if pool == "mean" else torch.cat([x.mean(dim=-2), x.amax(dim=-2)], dim=-1)
        torch.testing.assert_close(module.encoder({"obs": flat})["encoder_out"], expected)
        assert expected.shape == (4, width) and _q(module, flat).shape == (4, 4)


@pytest.mark.parametrize("pool", ["mean", "mean_max"])
def test_the_module_round_trips_through_its_checkpoint(tmp_path, pool):
    module = _module(head_hiddens=[8], pool=pool)
    module.save_to_path(str(tmp_path / "manager"))
    learned = load_learned(tmp_path)
    assert isinstance(learned.module, SetDQNTorchRLModule)
    obs = np.random.default_rng(0).normal(size=(16, module.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_allclose(learned.q_values(obs), _q(module, torch.from_numpy(obs)).numpy(), rtol=1e-6)


def test_rewards_per_worker_are_stored_divided_by_n():
    """``dqn.reward_scale: per_worker``: the replay holds the reward over N (the learner's scale
    no longer grows with N); ``team`` keeps the paper's."""
    for scale, expected in (("team", 1.0), ("per_worker", 1.0 / N)):
        plan = stack_plan([_cfg(reward_scale=scale)])
        assert plan.reward_scale == pytest.approx(expected)
        replays = MemberReplays(plan, capacity=100, width=3, n_step=1, gamma=0.9)
        rewards = np.arange(1.0, 5.0).reshape(4, 1, 1)  # (T, K*E, M)
        replays.add(Rollout(np.zeros((5, 1, 1, 3), np.float32), np.zeros((4, 1, 1), np.int64), rewards))
        stored = np.unique(replays.replays[0].sample(64)["rewards"])
        np.testing.assert_allclose(stored, np.arange(1.0, 5.0) * expected, rtol=1e-6)  # 64 draws of 4 (seeded)


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        ({"dqn": {"encoder": "attention"}}, "`dqn.encoder` = 'attention' must be one of 'mlp', 'set'"),
        ({"dqn": {"encoder": "set"}, "tier2": {"groups": [[0, 1], [2]]}}, "`dqn.encoder` = set reads all the workers"),
        ({"dqn": {"reward_scale": "mean"}}, "`dqn.reward_scale` = 'mean' must be one of 'team', 'per_worker'"),
        ({"dqn": {"head_hiddens": [0]}}, "`dqn.head_hiddens` must be a list of positive sizes"),
        ({"dqn": {"pool": "mean_max"}}, "`dqn.pool` pools the workers of a set encoder"),
        ({"dqn": {"encoder": "set", "pool": "max"}}, "`dqn.pool` = 'max' must be one of 'mean', 'mean_max'"),
    ],
)
def test_what_the_set_manager_cannot_do_is_refused_by_key(overrides, needle):
    with pytest.raises(ValueError, match=needle.replace("(", r"\(")):
        Tier2Config.load("quick", overrides=overrides)


def test_a_tier2_run_trains_and_saves_a_set_manager(tmp_path):
    """End to end at a tiny budget (200 games on 8 worlds over scripted workers, N = 3): the run's
    sampling and update take the pooled path, and the saved manager is a set module that plays."""
    from rayso.common.seeding import EVAL_SEED_BASE
    from rayso.tier2.evaluate import evaluate
    from rayso.tier2.manager_env import resolve_workers
    from rayso.tier2.managers import make_manager
    from rayso.tier2.train import train_members

    dqn = {"encoder": "set", "hiddens": [16, 16], "learning_starts": 500, "batch_size": 32, "buffer_size": 5000,
           "training_intensity": 1.0, "epsilon_games": 30, "target_update_steps": 500}  # fmt: skip
    dqn["reward_scale"] = "per_worker"
    cfg = Tier2Config.load("quick", overrides={"tier2": {"games": 60, "num_envs": 8}, "dqn": dqn})
    outcome = train_members([cfg], "greedy", [tmp_path / "m0"])
    assert outcome.failed == {}
    learned = load_learned(outcome.trained[0])
    assert isinstance(learned.module, SetDQNTorchRLModule)
    manager = make_manager("learned", checkpoint=outcome.trained[0])
    games, _ = evaluate({"learned": manager}, resolve_workers("greedy", cfg.env), cfg.env, 8, EVAL_SEED_BASE)
    assert len(games) == 8 and np.isfinite(games["score"]).all()
