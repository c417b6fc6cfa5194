"""The stacked Tier II Learner: member k of a K = 3 run takes the update that RLlib's own DQN
Learner (``DQNTorchLearner.update``, one module) takes on member k's batch, over 30 updates with
target copies, clipping and Adam state (parameters within 1e-5); and a member's update does not
depend on any other member's batch, even one that goes non-finite."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ray.rllib.algorithms.dqn import DQNConfig
from ray.rllib.algorithms.dqn.torch.dqn_torch_learner import DQNTorchLearner
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import NUM_ENV_STEPS_SAMPLED_LIFETIME

from rayso.algorithms.adam import adam
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import RANDOM_INIT, manager_spaces
from rayso.tier2.train import build_dqn_config, dqn_training, manager_module_spec

K, UPDATES, EVERY, TARGET_STEPS = 3, 30, 10, 100  # env steps per update; a target copy every 10 updates


def _cfgs(grad_clip: float = 10.0, encoder: str = "mlp", pool: str = "mean") -> list[Tier2Config]:
    dqn = {"target_update_steps": TARGET_STEPS, "hiddens": [64, 32], "grad_clip": grad_clip, "encoder": encoder}
    if encoder == "set":
        dqn.update(head_hiddens=[16], pool=pool)  # a layer after the pooling
    return [Tier2Config.load("quick", overrides={"dqn": dqn, "w": 1.0 + k, "seed": k}) for k in range(K)]


def _stacked(cfgs):
    return build_dqn_config(cfgs, RANDOM_INIT).build_learner()


class FusedAdamDQNTorchLearner(DQNTorchLearner):
    """RLlib's DQN Learner with the fused Adam kernel (``rayso.algorithms.adam``, the same
    arithmetic as torch's default loop): without it, rounding differences of ~1e-8 between the
    two Adam implementations are amplified by Adam itself on weights with near-zero moments."""

    @override(DQNTorchLearner)
    def configure_optimizers_for_module(self, module_id, config=None) -> None:
        params = self.get_parameters(self._module[module_id])
        self.register_optimizer(module_id=module_id, optimizer=adam(params), params=params, lr_or_lr_schedule=config.lr)


def _rllib(cfg: Tier2Config, state: dict):
    """RLlib's own DQN Learner of one module (DQNTorchLearner) in ``state``."""
    config = (
        DQNConfig()
        .framework("torch")
        .learners(learner_class=FusedAdamDQNTorchLearner)
        .rl_module(rl_module_spec=manager_module_spec(cfg, inference_only=False))
        .training(replay_buffer_config={"type": "EpisodeReplayBuffer", "capacity": 1000}, **dqn_training(cfg))
    )
    learner = config.build_learner(spaces={DEFAULT_MODULE_ID: manager_spaces(cfg.env)})
    learner.module[DEFAULT_MODULE_ID].set_state(state)
    return learner


def _batch(rng: np.random.Generator, n: int = 64, scale: float = 1.0) -> dict[str, np.ndarray]:
    return {
        "obs": rng.normal(size=(n, 42)).astype(np.float32),
        "new_obs": rng.normal(size=(n, 42)).astype(np.float32),
        "actions": rng.integers(0, 4, n),
        "rewards": (scale * rng.normal(size=n)).astype(np.float32),
        "terminateds": rng.random(n) < 0.2,
        "n_step": rng.integers(1, 3, n).astype(np.float32),
        "weights": np.ones(n, np.float32),
    }


def _stack(batches):
    return {key: np.stack([b[key] for b in batches]) for key in batches[0]}


def _params(module) -> dict[str, torch.Tensor]:
    return {name: p.detach().clone() for name, p in module.named_parameters()}


# 10: Tier II's, not reached here (norms ~0.2-0.4); 0.25: some members clip, in the same steps as others do not
# mlp: the paper's manager; set: the workers as a set (set_q), pooled between the stacked layers (its
# gradient norms are smaller: 0.05 clips some of its steps; its mean beside its max, 0.1)
@pytest.mark.parametrize(
    ("grad_clip", "encoder", "pool"),
    [(10.0, "mlp", "mean"), (0.25, "mlp", "mean"), (0.05, "set", "mean"), (0.1, "set", "mean_max")],
)
def test_member_k_takes_rllibs_dqn_update(grad_clip, encoder, pool):
    cfgs = _cfgs(grad_clip, encoder, pool)
    stacked = _stacked(cfgs)
    mids = stacked.mids
    rllib = [_rllib(cfg, stacked.module[mid].get_state()) for cfg, mid in zip(cfgs, mids)]
    rngs = [np.random.default_rng(1000 + k) for k in range(K)]
    clipped = 0
    for i in range(UPDATES):
        timesteps = {NUM_ENV_STEPS_SAMPLED_LIFETIME: (i + 1) * EVERY}
        batches = [_batch(rng) for rng in rngs]
        for learner, batch in zip(rllib, batches):
            learner.update(batch=MultiAgentBatch({DEFAULT_MODULE_ID: SampleBatch(batch)}, env_steps=64),
                           timesteps=timesteps)  # fmt: skip
        losses = stacked.stacked_update(_stack(batches), timesteps)
        assert losses.shape == (K,) and bool((losses > 0).all())
        clipped += int((stacked.grad_norms > grad_clip).sum())
    assert (0 < clipped < K * UPDATES) if grad_clip < 1 else (clipped == 0), clipped
    for learner, mid in zip(rllib, mids):
        theirs, mine = _params(learner.module[DEFAULT_MODULE_ID]), _params(stacked.module[mid])
        assert theirs.keys() == mine.keys() and any("target" in name for name in mine)
        for name in theirs:
            torch.testing.assert_close(mine[name], theirs[name], rtol=1e-5, atol=1e-5, msg=f"{mid} {name}")
        # RLlib's target rule, on the same stamps: the last copy at update 30 (stamp 300)
        assert stacked.last_update_ts_by_mid[mid] == learner.last_update_ts_by_mid[DEFAULT_MODULE_ID] == 300
    # The members really differ (a stack of copies would pass the checks above trivially).
    a, b = (_params(stacked.module[mid]) for mid in mids[:2])
    assert not all(torch.equal(a[n], b[n]) for n in a)
    assert set(stacked.results()) >= set(mids)


def test_a_members_update_does_not_depend_on_another_members_batch():
    """Two learners from one state take one update: member 0 and 2 on the same batches, member 1
    on different ones (in the second, rewards that overflow: its loss is not finite). Members 0
    and 2 end bit for bit where they end in the other learner; member 1 differs, and is stopped
    and named only where its loss went non-finite."""
    cfgs = _cfgs()
    first, second = _stacked(cfgs), _stacked(cfgs)
    second.set_state(first.get_state())
    rng = np.random.default_rng(0)
    batches = [_batch(rng) for _ in range(K)]
    other = dict(_batch(rng), rewards=np.full(64, np.inf, np.float32))  # rewards that overflowed
    timesteps = {NUM_ENV_STEPS_SAMPLED_LIFETIME: 10}
    first.stacked_update(_stack(batches), timesteps)
    second.stacked_update(_stack([batches[0], other, batches[2]]), timesteps)
    for k, mid in enumerate(first.mids):
        a, b = _params(first.module[mid]), _params(second.module[mid])
        same = all(torch.equal(a[n], b[n]) for n in a)
        assert same == (k != 1), mid
    assert first.failed == {} and list(second.failed) == [second.mids[1]]
    assert "loss is not finite" in second.failed[second.mids[1]]
    assert all(torch.isfinite(p).all() for p in second.module[second.mids[0]].parameters())


def test_member_modules_are_views_of_the_stack():
    """RLlib's module state is the stack's: a step moves ``get_state``; ``set_state`` writes the stack."""
    cfgs = _cfgs()
    learner = _stacked(cfgs)
    mid = learner.mids[1]
    before = learner.module[mid].get_state()
    learner.stacked_update(_stack([_batch(np.random.default_rng(k)) for k in range(K)]), {})
    after = learner.module[mid].get_state()
    key = next(k for k in before if "target" not in k)
    assert not np.array_equal(np.asarray(before[key]), np.asarray(after[key]))
    learner.module[mid].set_state(before)
    weight = learner.online.layers[0][0]  # (K, out, in) of the first layer
    np.testing.assert_array_equal(weight[1].detach().numpy(), np.asarray(before["encoder.net.mlp.0.weight"]))
