"""One DQN gradient step on the Learner's own module and optimizer, without the Learner's
per-update machinery.

``LearnerGroup.update`` wraps every gradient step in batch conversion (``MultiAgentBatch`` ->
tensors), the learner connector, metrics logging of per-sample TD errors and two reductions
of the metrics tree: about 60 % of Tier II's update time for a 256-row batch through a
256x128 Q network. ``DQNStep`` does the step RLlib's ``DQNTorchLearner`` does, on the same
objects:

    Q(s) with autograd, Q(s') and Q_target(s') without (RLlib's module, its own methods)
    loss = dqn_loss(...)                         (== DQNTorchLearner.compute_loss_for_module)
    zero_grad, backward, clip_gradients(global_norm), nan/inf -> 0, optimizer.step()
    learner.after_gradient_based_update(...)     (RLlib's target-network rule, lr logging)

``tests/tier2/test_tier2_fast.py`` checks the loss against RLlib's and the step against
``LearnerGroup.update`` on the same batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from ray.rllib.algorithms.dqn.dqn_learner import QF_LOSS_KEY
from ray.rllib.utils.torch_utils import clip_gradients
from torch import nn

# TransitionReplay.sample's keys -> RLlib's batch columns.
_COLUMNS = {
    "obs": "obs",
    "new_obs": "new_obs",
    "actions": "actions",
    "rewards": "rewards",
    "terminateds": "terminateds",
    "n_step": "n_step",
    "weights": "weights",
}


def dqn_losses(
    q: torch.Tensor,
    q_next: torch.Tensor | None,
    q_target_next: torch.Tensor,
    batch: Mapping[str, torch.Tensor],
    gamma: float,
    double_q: bool,
    huber: bool = True,
) -> torch.Tensor:
    """RLlib's (non-distributional) DQN loss per sample, ``w * L(Q(s, a), r + gamma^n (1 - d) Q'(s', a*))``
    with ``a* = argmax Q(s', .)`` (double Q) or ``argmax Q'(s', .)``; ``L`` Huber or squared. Any
    leading axes: Q (..., A), the batch columns (...)."""
    q_selected = torch.nan_to_num(q.gather(-1, batch["actions"].long()[..., None]), neginf=0.0).squeeze(-1)
    best = (q_next if double_q else q_target_next).argmax(dim=-1, keepdim=True)
    q_best = torch.nan_to_num(q_target_next.gather(-1, best), neginf=0.0).squeeze(-1)
    target = (batch["rewards"] + gamma ** batch["n_step"] * (1.0 - batch["terminateds"].float()) * q_best).detach()
    loss = (nn.functional.huber_loss if huber else nn.functional.mse_loss)(q_selected, target, reduction="none")
    return batch["weights"] * loss


def dqn_loss(
    q: torch.Tensor,
    q_next: torch.Tensor | None,
    q_target_next: torch.Tensor,
    batch: Mapping[str, torch.Tensor],
    gamma: float,
    double_q: bool,
    huber: bool = True,
) -> torch.Tensor:
    """RLlib's DQN loss: the mean of ``dqn_losses`` over the batch."""
    return torch.mean(dqn_losses(q, q_next, q_target_next, batch, gamma, double_q, huber))


class DQNStep:
    """``step(batch, timesteps)``: one gradient step of ``learner``'s module ``module_id``."""

    def __init__(self, learner, module_id: str):
        self.learner, self.module_id = learner, module_id
        self.module = learner.module[module_id]
        self.config = learner.config.get_config_for_module(module_id)
        require_plain(self.config)
        self.optimizers = [opt for _, opt in learner.get_optimizers_for_module(module_id)]
        self.params = [p for group in (o.param_groups for o in self.optimizers) for g in group for p in g["params"]]
        self._clip = clip_gradients
        self.losses: list[float] = []

    def tensors(self, batch: Mapping[str, np.ndarray]) -> dict[str, torch.Tensor]:
        return {_COLUMNS[k]: torch.from_numpy(np.asarray(v)) for k, v in batch.items() if k in _COLUMNS}

    def step(self, batch: Mapping[str, np.ndarray], timesteps: Mapping[str, Any]) -> torch.Tensor:
        c = self.config
        tb = self.tensors(batch)
        tb["rewards"] = tb["rewards"].float()
        # RLlib's forward_train runs Q on cat(s, s') with gradients; Q(s') only picks a* (an
        # argmax), so it gets no gradient: running it without autograd gives the same loss and
        # gradients and saves a third of the step's arithmetic.
        module = self.module
        q = module.compute_q_values({"obs": tb["obs"]})["qf_preds"]
        with torch.no_grad():
            q_next = module.compute_q_values({"obs": tb["new_obs"]})["qf_preds"] if c.double_q else None
            q_target_next = module.forward_target({"obs": tb["new_obs"]})["qf_preds"]
        loss = dqn_loss(q, q_next, q_target_next, tb, c.gamma, c.double_q, huber=c.td_error_loss_fn == "huber")
        for opt in self.optimizers:
            opt.zero_grad(set_to_none=True)
        loss.backward()
        grads = {i: p.grad for i, p in enumerate(self.params) if p.grad is not None}
        if c.grad_clip:
            self._clip(grads, grad_clip=c.grad_clip, grad_clip_by=c.grad_clip_by)
        for i, g in grads.items():  # as TorchLearner.apply_gradients: nan/inf gradients -> 0
            self.params[i].grad = g if bool(torch.isfinite(g).all()) else torch.nan_to_num(g)
        for opt in self.optimizers:
            opt.step()
        self.learner.after_gradient_based_update(timesteps=dict(timesteps))
        self.losses.append(loss.detach())
        return loss.detach()

    def results(self) -> dict:
        """The learner's metrics since the last call (target updates, lr) plus the mean loss."""
        if self.losses:
            self.learner.metrics.log_value(
                (self.module_id, QF_LOSS_KEY), float(torch.stack(self.losses).mean()), window=1
            )
            self.losses = []
        return self.learner.metrics.reduce()


def require_plain(config) -> None:
    """The step covers RLlib's expectation DQN only (what Tier II configures)."""
    if getattr(config, "num_atoms", 1) > 1:
        raise ValueError("DQNStep covers num_atoms == 1 (no distributional DQN)")
