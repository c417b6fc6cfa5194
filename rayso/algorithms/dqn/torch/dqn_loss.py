"""RLlib's (non-distributional) DQN loss per sample, as a plain function of Q values, over any leading axes.

``DQNTorchLearner.compute_loss_for_module`` computes it from one module's ``forward_train``
output; the stacked learner computes it for K members at once, Q values ``(K, B, A)``.
``tests/tier2/test_tier2_fast.py`` checks it against RLlib's own loss.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import nn


def dqn_losses(
    q: torch.Tensor,
    q_next: torch.Tensor | None,
    q_target_next: torch.Tensor,
    batch: Mapping[str, torch.Tensor],
    gamma: float,
    double_q: bool,
    huber: bool = True,
) -> torch.Tensor:
    """RLlib's DQN loss per sample, ``w * L(Q(s, a), r + gamma^n (1 - d) Q'(s', a*))`` with
    ``a* = argmax Q(s', .)`` (double Q) or ``argmax Q'(s', .)``; ``L`` Huber or squared. Any
    leading axes: Q (..., A), the batch columns (...)."""
    q_selected = torch.nan_to_num(q.gather(-1, batch["actions"].long()[..., None]), neginf=0.0).squeeze(-1)
    best = (q_next if double_q else q_target_next).argmax(dim=-1, keepdim=True)
    q_best = torch.nan_to_num(q_target_next.gather(-1, best), neginf=0.0).squeeze(-1)
    target = (batch["rewards"] + gamma ** batch["n_step"] * (1.0 - batch["terminateds"].float()) * q_best).detach()
    loss = (nn.functional.huber_loss if huber else nn.functional.mse_loss)(q_selected, target, reduction="none")
    return batch["weights"] * loss
