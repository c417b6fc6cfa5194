"""The stacked Tier II update: member k of a K = 4 stack takes the step that a one-member
``DQNStep`` on RLlib's own DQN Learner takes on the same batch, over 100 updates with target
copies, clipping and Adam state (parameters within 1e-5 relative)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.utils.metrics import NUM_AGENT_STEPS_SAMPLED_LIFETIME, NUM_ENV_STEPS_SAMPLED_LIFETIME
from torch import nn

from rayso.algorithms.dqn.torch.dqn_step import DQNStep
from rayso.algorithms.dqn.torch.stacked_dqn import StackedDQNStep, StackedQ
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import manager_spaces
from rayso.tier2.train import build_dqn_config

K, UPDATES, EVERY, TARGET_STEPS = 4, 100, 10, 100  # env steps per update; a target copy every 10 updates


def _cfg(grad_clip: float = 10.0) -> Tier2Config:
    dqn = {"target_update_steps": TARGET_STEPS, "hiddens": [64, 32], "grad_clip": grad_clip}
    return Tier2Config.load("quick", overrides={"dqn": dqn})


def _learner(cfg: Tier2Config, seed: int):
    """RLlib's DQN Learner of Tier II with weights drawn from ``seed`` (target = main)."""
    learner = build_dqn_config(cfg, "random_init").build_learner(spaces={DEFAULT_MODULE_ID: manager_spaces(cfg.env)})
    module = learner.module[DEFAULT_MODULE_ID]
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(0.2 * torch.randn(p.shape, generator=gen))
        for main, target in module.get_target_network_pairs():
            target.load_state_dict(main.state_dict())
    return learner


def _target_module(module) -> nn.Module:
    return nn.Sequential(*(target for _, target in module.get_target_network_pairs()))


def _batch(rng: np.random.Generator, n: int = 64) -> dict[str, np.ndarray]:
    return {
        "obs": rng.normal(size=(n, 42)).astype(np.float32),
        "new_obs": rng.normal(size=(n, 42)).astype(np.float32),
        "actions": rng.integers(0, 4, n),
        "rewards": rng.normal(size=n).astype(np.float32),
        "terminateds": rng.random(n) < 0.2,
        "n_step": rng.integers(1, 3, n).astype(np.float32),
        "weights": np.ones(n, np.float32),
    }


def _online(module) -> nn.Module:
    return nn.Sequential(*(main for main, _ in module.get_target_network_pairs()))


def _assert_member(q: StackedQ, k: int, module: nn.Module) -> None:
    for w, b, layer in zip(q.weights, q.biases, [m for m in module.modules() if isinstance(m, nn.Linear)]):
        torch.testing.assert_close(w[k].detach(), layer.weight.detach(), rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(b[k, 0].detach(), layer.bias.detach(), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("grad_clip", [10.0, 0.05])  # 10: Tier II's, rarely reached; 0.05: clips every step
def test_member_k_takes_the_one_member_step(grad_clip):
    cfg = _cfg(grad_clip)
    learners = [_learner(cfg, seed) for seed in range(K)]
    modules = [lrn.module[DEFAULT_MODULE_ID] for lrn in learners]
    singles = [DQNStep(lrn, DEFAULT_MODULE_ID) for lrn in learners]
    q = StackedQ.from_modules(modules)
    target = StackedQ.from_modules([_target_module(m) for m in modules])
    d = cfg.dqn
    stacked = StackedDQNStep(q, target, lr=d.lr, gamma=d.gamma, double_q=d.double_q, grad_clip=d.grad_clip,
                             target_update_steps=d.target_update_steps, tau=d.tau)  # fmt: skip
    rngs = [np.random.default_rng(1000 + k) for k in range(K)]
    clipped = 0
    for i in range(UPDATES):
        stamp = (i + 1) * EVERY
        batches = [_batch(rng) for rng in rngs]
        for single, batch in zip(singles, batches):
            single.step(batch, {NUM_ENV_STEPS_SAMPLED_LIFETIME: stamp, NUM_AGENT_STEPS_SAMPLED_LIFETIME: stamp})
        stacked.step({key: np.stack([b[key] for b in batches]) for key in batches[0]}, stamp)
        clipped += int((stacked.grad_norms > grad_clip).sum())
    assert (clipped == K * UPDATES) if grad_clip < 1 else (clipped < K * UPDATES)
    assert stacked.target_updates == UPDATES * EVERY // TARGET_STEPS
    for k, module in enumerate(modules):
        _assert_member(q, k, _online(module))
        _assert_member(target, k, _target_module(module))
    # The members really differ (a stack of copies would pass the checks above trivially).
    assert not torch.allclose(q.weights[0][0], q.weights[0][1])


def test_a_member_round_trips_through_an_rllib_module():
    cfg = _cfg()
    modules = [_learner(cfg, seed).module[DEFAULT_MODULE_ID] for seed in (3, 4)]
    q = StackedQ.from_modules(modules)
    obs = torch.randn(5, 42)
    with torch.no_grad():
        stacked = q(torch.stack([obs, obs]))
        for k, module in enumerate(modules):
            torch.testing.assert_close(stacked[k], module.compute_q_values({"obs": obs})["qf_preds"])
    q.store_member(1, modules[0])
    _assert_member(q, 1, _online(modules[0]))
