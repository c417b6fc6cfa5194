"""bf16 updates (design.md §2.6): only the hidden layers' matmuls run in bfloat16.

On a planted batch a bf16 update moves the same weights in the same direction as the fp32 one
(Adam's moves agree in sign on >= 98% of the entries whose fp32 gradient is above a twentieth of
its tensor's largest, and the gradients differ by <= 15% of the fp32 one's norm), without being
the fp32 update. The master weights, Adam's moments, the target networks, the
TD targets and the losses stay fp32. ``auto`` resolves to fp32 until the recipe's bf16 is
validated, and bad values are refused by key.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.metrics import NUM_ENV_STEPS_SAMPLED_LIFETIME

from rayso.algorithms.ddpg import DDPGConfig
from rayso.algorithms.ddpg.torch.stacked_ddpg_torch_learner import stacked_mlp
from rayso.algorithms.dqn.torch.stacked_q import stacked_q
from rayso.common import precision
from rayso.tier1.config import Tier1Config
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import RANDOM_INIT
from rayso.tier2.train import build_dqn_config

# Sign agreement of the moves that matter, and the gradients' relative difference (measured on
# these batches: >= 98.9%, <= 9.4%).
AGREE, CLOSE = 0.98, 0.15
OBS_SPACE = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
ACT_SPACE = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
MIDS = ["m0", "m1", "m2"]
DQN_OBS = 42  # the quick manager's observation width


def batch(seed: int, n: int) -> MultiAgentBatch:
    """A planted DDPG batch of every module."""
    rng = np.random.default_rng(seed)
    cols = {
        m: SampleBatch(
            {
                Columns.OBS: rng.normal(size=(n, 5)).astype(np.float32),
                Columns.ACTIONS: rng.uniform(-1, 1, size=(n, 2)).astype(np.float32),
                Columns.REWARDS: rng.normal(size=n).astype(np.float32),
                Columns.NEXT_OBS: rng.normal(size=(n, 5)).astype(np.float32),
                Columns.TERMINATEDS: rng.random(n) < 0.3,
            }
        )
        for m in MIDS
    }
    return MultiAgentBatch(cols, env_steps=n)


def dqn_batch(rng: np.random.Generator, K: int, n: int = 64) -> dict[str, np.ndarray]:
    """A planted stacked DQN batch: every column (K, n, ...)."""
    return {
        "obs": rng.normal(size=(K, n, DQN_OBS)).astype(np.float32),
        "new_obs": rng.normal(size=(K, n, DQN_OBS)).astype(np.float32),
        "actions": rng.integers(0, 4, (K, n)),
        "rewards": rng.normal(size=(K, n)).astype(np.float32),
        "terminateds": rng.random((K, n)) < 0.2,
        "n_step": np.ones((K, n), np.float32),
        "weights": np.ones((K, n), np.float32),
    }


def _ddpg(p: str):
    config = (
        DDPGConfig()
        .environment(observation_space=OBS_SPACE, action_space=ACT_SPACE)
        .multi_agent(policies=set(MIDS), policy_mapping_fn=lambda aid, *a, **k: aid)
        .training(
            actor_hiddens=[64, 32],
            critic_hiddens=[64, 64, 32],
            gamma=0.9,
            tau=0.2,
            actor_lr=1e-3,
            critic_lr=1e-3,
            stacked_update=True,
            precision=p,
        )
    )
    return config.build_learner(spaces={m: (OBS_SPACE, ACT_SPACE) for m in MIDS})


def _dqn(p: str):
    dqn = {"hiddens": [64, 32], "target_update_steps": 20, "precision": p}
    cfgs = [Tier2Config.load("quick", overrides={"dqn": dqn, "w": 1.0 + k, "seed": k}) for k in range(3)]
    return build_dqn_config(cfgs, RANDOM_INIT).build_learner()


def _same_direction(start: list, fp32: list, bf16: list) -> None:
    """One update from one state on one batch, per stacked tensor: where the fp32 gradient is
    above a twentieth of its tensor's largest, Adam's moves agree in sign; the gradients (the
    moves an SGD step would make) are close in norm; and the moves are not bit for bit equal."""
    for s, p32, p16 in zip(start, fp32, bf16):
        g32, g16 = p32.grad, p16.grad
        big = g32.abs() > 0.05 * g32.abs().max()
        d32, d16 = (p32 - s).detach(), (p16 - s).detach()
        agree = (torch.sign(d32[big]) == torch.sign(d16[big])).float().mean().item()
        rel = ((g16 - g32).norm() / g32.norm()).item()
        assert agree >= AGREE and rel <= CLOSE, (tuple(s.shape), agree, rel)
    assert any(not torch.equal(p32, p16) for p32, p16 in zip(fp32, bf16))  # bf16 really ran


def _trainable(learner) -> list[torch.Tensor]:
    return [t for net in ("pi", "qf") for t in learner._groups[0].params(net)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_bf16_ddpg_update_moves_the_weights_as_fp32_does(seed):
    torch.manual_seed(seed)
    fp32, bf16 = _ddpg("fp32"), _ddpg("bf16")
    assert fp32._hidden == torch.float32 and bf16._hidden == torch.bfloat16
    bf16.module.set_state(fp32.module.get_state())
    start = [t.detach().clone() for t in _trainable(fp32)]
    b = batch(seed, n=64)
    for learner in (fp32, bf16):
        learner.update(batch=b, timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**6})
    _same_direction(start, _trainable(fp32), _trainable(bf16))


def test_a_bf16_ddpg_update_keeps_weights_moments_targets_and_losses_fp32():
    torch.manual_seed(0)
    learner = _ddpg("bf16")
    learner.update(batch=batch(0, n=32), timesteps={NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**6})
    g = learner._groups[0]
    for net in ("pi", "qf", "target_pi", "target_qf"):
        assert all(t.dtype == torch.float32 for t in g.params(net)), net
    for m in MIDS:
        assert all(v.dtype == torch.float32 for v in learner.module[m].state_dict().values())
    states = [s for opt in learner._stacked_optimizers for s in opt.state.values()]
    assert states and all(s["exp_avg"].dtype == s["exp_avg_sq"].dtype == torch.float32 for s in states)
    critic, actor, stats = learner._group_losses(g, [batch(1, n=32)[m] for m in MIDS])
    assert critic.dtype == actor.dtype == torch.float32 and all(s.dtype == torch.float32 for s in stats)
    # The networks' outputs (Q, and so the TD target built from Q') are fp32; the hidden
    # activations bf16 (the only ones that are).
    x = torch.randn(len(MIDS), 8, 5 + 2)
    seen = []
    assert stacked_mlp(g.layers["target_qf"], x, torch.relu, hidden=torch.bfloat16).dtype == torch.float32
    stacked_mlp(g.layers["qf"], x, lambda t: seen.append(t.dtype) or t.relu(), hidden=torch.bfloat16)
    assert seen == [torch.bfloat16] * (len(g.layers["qf"]) - 1)


def test_a_bf16_dqn_update_moves_the_weights_as_fp32_does_and_keeps_its_state_fp32():
    fp32, bf16 = _dqn("fp32"), _dqn("bf16")
    assert fp32.hidden == torch.float32 and bf16.hidden == torch.bfloat16
    bf16.set_state(fp32.get_state())
    start = [t.detach().clone() for t in fp32.params]
    tb = dqn_batch(np.random.default_rng(0), len(fp32.mids))
    losses = [learner.stacked_update(tb, {NUM_ENV_STEPS_SAMPLED_LIFETIME: 10}) for learner in (fp32, bf16)]
    assert losses[1].dtype == torch.float32
    _same_direction(start, fp32.params, bf16.params)
    assert all(t.dtype == torch.float32 for t in bf16.params + bf16.targets)
    states = list(bf16.optimizer.state.values())
    assert states and all(s["exp_avg"].dtype == s["exp_avg_sq"].dtype == torch.float32 for s in states)
    assert stacked_q(bf16.target, torch.randn(3, 4, DQN_OBS), torch.bfloat16).dtype == torch.float32


def test_auto_is_fp32_until_bf16_is_validated(monkeypatch):
    monkeypatch.setattr(precision, "native_bf16", lambda: True)
    assert precision.resolve("auto", validated=False) == ("fp32", "fp32: bf16 not yet validated for this recipe")
    assert precision.resolve("auto", validated=True)[0] == "bf16"
    assert precision.resolve("bf16", validated=False)[0] == "bf16"  # asked for by name
    monkeypatch.setattr(precision, "native_bf16", lambda: False)
    resolved, why = precision.resolve("auto", validated=True)
    assert resolved == "fp32" and "no native bf16 matmul" in why
    resolved, why = precision.resolve("bf16", validated=False)  # asked for by name: run, and warned
    assert resolved == "bf16" and "emulated" in why


def test_every_profile_defaults_to_fp32():
    tier1, tier2 = Tier1Config.load("quick"), Tier2Config.load("quick")
    assert tier1.ddpg.precision == tier2.dqn.precision == "fp32"
    assert not tier1.ddpg.bf16_validated and not tier2.dqn.bf16_validated
    assert tier1.training_record()["ddpg"]["precision"] == "fp32"
    assert "bf16_validated" not in tier1.training_record()["ddpg"]  # it only steers `auto`


def test_bad_precisions_are_refused_by_key():
    with pytest.raises(ValueError, match="`precision` must be one of fp32, bf16, auto"):
        DDPGConfig().training(precision="fp16").validate()
    with pytest.raises(ValueError, match="`precision` bf16 needs `stacked_update=True`"):
        DDPGConfig().training(precision="bf16").validate()
    with pytest.raises(ValueError, match="dqn.precision"):
        Tier2Config.load("quick", overrides={"dqn": {"precision": "fp16"}})
