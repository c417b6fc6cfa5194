"""RLlib's DQN torch Learner with a fused Adam (``rayso.algorithms.adam``)."""

from __future__ import annotations

from ray.rllib.algorithms.dqn.torch.dqn_torch_learner import DQNTorchLearner
from ray.rllib.utils.annotations import override

from rayso.algorithms.adam import adam


class FusedAdamDQNTorchLearner(DQNTorchLearner):
    """``TorchLearner.configure_optimizers_for_module`` with ``adam`` for the optimizer."""

    @override(DQNTorchLearner)
    def configure_optimizers_for_module(self, module_id, config=None) -> None:
        params = self.get_parameters(self._module[module_id])
        self.register_optimizer(module_id=module_id, optimizer=adam(params), params=params, lr_or_lr_schedule=config.lr)
