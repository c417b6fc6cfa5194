"""DDPG's torch Learner: only the optimizers and the loss differ from SAC's.

    y            = r + gamma^n * (1 - terminated) * Q'(o', mu'(o'))      (no gradient)
    critic loss  = mean(w * (Q(o, a) - y)^2)                            (w: replay IS weights, 1 if uniform)
    actor loss   = -mean(Q(o, mu(o)))                                   (critic frozen)

Each loss is back-propagated into its own optimizer by SAC's `compute_gradients`; the
Polyak target update (tau) runs in `DQNLearner.after_gradient_based_update`.
"""

from __future__ import annotations

from typing import Any

import torch
from ray.rllib.algorithms.algorithm_config import AlgorithmConfig
from ray.rllib.algorithms.sac.torch.sac_torch_learner import SACTorchLearner
from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.learner import POLICY_LOSS_KEY
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import TD_ERROR_KEY
from ray.rllib.utils.typing import ModuleID, TensorType

from rayso.algorithms.ddpg.ddpg_learner import (
    Q_CURR,
    QF_LOSS_KEY,
    QF_MAX_KEY,
    QF_MEAN_KEY,
    QF_MIN_KEY,
    QF_PREDS,
    QF_TARGET_NEXT,
    TD_ERROR_MEAN_KEY,
)


def critic_target(rewards, terminateds, q_target_next, gamma: float, n_step) -> torch.Tensor:
    """The bootstrapped TD target r + gamma^n (1 - done) Q'(o', mu'(o'))."""
    return (rewards + (gamma**n_step) * (1.0 - terminateds.float()) * q_target_next).detach()


class DDPGTorchLearner(SACTorchLearner):
    @override(SACTorchLearner)
    def configure_optimizers_for_module(self, module_id: ModuleID, config: AlgorithmConfig = None) -> None:
        module = self._module[module_id]
        # Names matter: SAC's `compute_gradients` pairs optimizer "<name>" with "<name>_loss".
        for name, net, lr in (("qf", module.qf, config.critic_lr), ("policy", module.pi, config.actor_lr)):
            params = self.get_parameters(net)
            self.register_optimizer(
                module_id=module_id,
                optimizer_name=name,
                optimizer=torch.optim.Adam(params),
                params=params,
                lr_or_lr_schedule=lr,
            )

    @override(SACTorchLearner)
    def compute_loss_for_module(
        self,
        *,
        module_id: ModuleID,
        config: AlgorithmConfig,
        batch: dict[str, Any],
        fwd_out: dict[str, TensorType],
    ) -> TensorType:
        rewards = batch[Columns.REWARDS]
        n_step = batch.get("n_step", torch.ones_like(rewards))
        weights = batch.get("weights", torch.ones_like(rewards))

        q = fwd_out[QF_PREDS]
        y = critic_target(rewards, batch[Columns.TERMINATEDS], fwd_out[QF_TARGET_NEXT], config.gamma, n_step)
        td_error = torch.abs(q - y)
        critic_loss = torch.mean(weights * (q - y) ** 2)
        actor_loss = -torch.mean(fwd_out[Q_CURR])

        self.metrics.log_value(key=(module_id, TD_ERROR_KEY), value=td_error, reduce="item_series")
        self.metrics.log_dict(
            {
                POLICY_LOSS_KEY: actor_loss,
                QF_LOSS_KEY: critic_loss,
                QF_MEAN_KEY: torch.mean(q),
                QF_MAX_KEY: torch.max(q),
                QF_MIN_KEY: torch.min(q),
                TD_ERROR_MEAN_KEY: torch.mean(td_error),
            },
            key=module_id,
            window=1,
        )
        self._temp_losses[(module_id, POLICY_LOSS_KEY)] = actor_loss
        self._temp_losses[(module_id, QF_LOSS_KEY)] = critic_loss
        return critic_loss + actor_loss
