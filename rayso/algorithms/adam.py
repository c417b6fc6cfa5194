"""Adam as one fused kernel per step, for every learner of rayso.

``torch.optim.Adam`` on the CPU defaults to a Python loop of ~10 tensor ops per parameter.
For Tier II's 256x128 Q network that loop was a quarter of a DQN update (1.1 of 5 ms, torch
profiler); ``fused=True`` does the same arithmetic (same moments, same bias correction, same
update, up to float rounding) in one kernel per step, about 0.3 ms. ``tests/test_adam.py``
checks the steps against the loop.
"""

from __future__ import annotations

from typing import Iterable

import torch


def adam(params: Iterable[torch.Tensor], **kwargs) -> torch.optim.Adam:
    """``torch.optim.Adam(params, fused=True, **kwargs)``; the loop where the fused kernel
    does not take the parameters (not float tensors on the CPU or CUDA)."""
    params = list(params)
    fusable = all(p.is_floating_point() and p.device.type in ("cpu", "cuda") for p in params)
    return torch.optim.Adam(params, fused=fusable or None, **kwargs)


def fused_adam_dqn_learner_class():
    """RLlib's ``DQNTorchLearner`` with a fused Adam (built lazily: importing rayso does not
    import Ray)."""
    from ray.rllib.algorithms.dqn.torch.dqn_torch_learner import DQNTorchLearner

    class FusedAdamDQNTorchLearner(DQNTorchLearner):
        """``TorchLearner.configure_optimizers_for_module`` with ``adam`` for the optimizer."""

        def configure_optimizers_for_module(self, module_id, config=None) -> None:
            params = self.get_parameters(self._module[module_id])
            self.register_optimizer(module_id=module_id, optimizer=adam(params), params=params,
                                    lr_or_lr_schedule=config.lr)

    return FusedAdamDQNTorchLearner
