"""K DQN Q-networks of one architecture, updated as one: the Tier II population step.

At Tier II's sizes (batch 256, Q 256x128) one update is per-operation bound: eager PyTorch
pays its dispatch overhead on every small tensor. The members of a grid (11 weight ratios, or
11 cost pairs, of one seed) train the same network on the same frozen workers, so their
updates can share every operation (HFTA, Wang et al. 2021; PureJaxRL's vmapped seeds):

    weights (K, out, in) and biases (K, 1, out); each layer one ``torch.baddbmm``
    loss = sum_k dqn_loss_k                  (each member's gradient is its own loss's)
    per-member global-norm clipping          (RLlib's rule on the member's slice)
    non-finite gradients -> finite           (as RLlib's ``TorchLearner.apply_gradients``)
    one fused Adam over the stacked tensors  (Adam is elementwise: each member keeps its moments)
    target copies on RLlib's schedule        (``target_update_steps`` env steps apart)

Member k takes exactly the step that a one-member ``DQNStep`` on RLlib's Learner takes on its
batch (``tests/algorithms/test_stacked_dqn.py``). ``StackedQ`` reads and writes RLlib's
``DefaultDQNTorchRLModule`` weights, so each member's manager is saved as today's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from torch import nn

from rayso.algorithms.adam import adam
from rayso.algorithms.dqn.torch.dqn_step import dqn_losses

# Mirrors RLlib's compute_global_norm: norms are kept finite before they are combined.
_NORM_CAP = 10e8


def _linears(module: nn.Module) -> list[nn.Linear]:
    """The Linear layers of a Q network in forward order: of an RLlib DQN module's online
    networks (``encoder``, then the Q head ``af``; its target copies, if made, are left out), or
    of any other module. Refused unless it is a plain MLP with ReLU between layers (what Tier II
    configures: no dueling head)."""
    if getattr(module, "uses_dueling", False):
        raise ValueError("StackedQ covers DQN modules without a dueling head")
    nets = [module.encoder, module.af] if hasattr(module, "encoder") and hasattr(module, "af") else [module]
    layers = [m for net in nets for m in net.modules() if isinstance(m, nn.Linear)]
    activations = [m for net in nets for m in net.modules() if isinstance(m, nn.ReLU)]
    if not layers or len(activations) != len(layers) - 1:
        raise ValueError("StackedQ covers MLP Q modules with ReLU between their Linear layers")
    return layers


class StackedQ(nn.Module):
    """K MLP Q-networks ``obs (K, B, D) -> Q (K, B, A)`` with ReLU between layers."""

    def __init__(self, members: int, sizes: Sequence[int]):
        super().__init__()
        self.members, self.sizes = int(members), tuple(int(s) for s in sizes)
        self.weights = nn.ParameterList(
            # (K, out, in), nn.Linear's layout per member: the transposed view multiplies ~10%
            # faster on the CPU than (K, in, out) stored as such (bench/tier2_stacked.py)
            nn.Parameter(torch.zeros(self.members, o, i))
            for i, o in zip(self.sizes[:-1], self.sizes[1:])
        )
        self.biases = nn.ParameterList(nn.Parameter(torch.zeros(self.members, 1, o)) for o in self.sizes[1:])

    @classmethod
    def from_modules(cls, modules: Sequence[nn.Module]) -> StackedQ:
        """The stack of K RLlib DQN modules (their current weights). Their input widths may
        differ (managers of groups of different sizes): the stack takes the widest, and a
        narrower member's extra input weights are zeros. Fed zero-padded inputs they get zero
        gradients, and Adam leaves a weight with zero gradients and moments where it is, so such
        a member computes and learns exactly what its own network would."""
        first = _linears(modules[0])
        width = max(_linears(m)[0].in_features for m in modules)
        q = cls(len(modules), [width, *(layer.out_features for layer in first)])
        for k, module in enumerate(modules):
            q.load_member(k, module)
        return q

    def load_member(self, k: int, module: nn.Module) -> None:
        with torch.no_grad():
            for w, b, layer in zip(self.weights, self.biases, _linears(module)):
                w[k].zero_()
                w[k, :, : layer.in_features].copy_(layer.weight)
                b[k, 0].copy_(layer.bias)

    def store_member(self, k: int, module: nn.Module) -> None:
        """Write member k's weights into an RLlib DQN module of its shape (to save it)."""
        with torch.no_grad():
            for w, b, layer in zip(self.weights, self.biases, _linears(module)):
                layer.weight.copy_(w[k, :, : layer.in_features])
                layer.bias.copy_(b[k, 0])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs  # (K, B, D)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w.transpose(1, 2))  # (K, B, in) @ (K, in, out) + (K, 1, out) -> (K, B, out)
            if i < last:
                x = x.relu_()  # in place: baddbmm's backward needs its inputs, not its output
        return x


class StackedDQNStep:
    """``step(batch, stamp)``: one gradient step of every member of ``q``, each on its own slice
    of ``batch`` (arrays with a leading K axis: obs/new_obs (K, B, D), actions, rewards,
    terminateds, n_step, weights (K, B)), then RLlib's target rule at env-step ``stamp``."""

    def __init__(
        self,
        q: StackedQ,
        target: StackedQ,
        *,
        lr: float,
        gamma: float,
        double_q: bool = True,
        huber: bool = True,
        grad_clip: float | None = 10.0,
        target_update_steps: int = 2_000,
        tau: float = 1.0,
    ):
        self.q, self.target = q, target
        self.gamma, self.double_q, self.huber, self.grad_clip = gamma, double_q, huber, grad_clip
        self.target_update_steps, self.tau = target_update_steps, tau
        self.params = list(q.parameters())
        self.optimizer = adam(self.params, lr=lr)
        self.last_target_update = 0
        self.target_updates = 0
        self.grad_norms: torch.Tensor | None = None  # (K,) of the last step, before clipping
        # Members still learning: one whose loss or weights went non-finite is stopped (its
        # loss leaves the sum, its gradients are zero) while the others go on (``failed``).
        self.active = torch.ones(q.members, dtype=torch.bool)
        self.failed: dict[int, str] = {}
        self.updates = 0
        self.clean_grads = True  # whether the last step's gradients were all finite

    @staticmethod
    def tensors(batch: Mapping[str, np.ndarray]) -> dict[str, torch.Tensor]:
        return {k: torch.from_numpy(np.asarray(v)) for k, v in batch.items()}

    def losses(self, tb: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """(K,) each member's RLlib DQN loss: ``dqn_losses`` averaged over the member's batch."""
        q = self.q(tb["obs"])  # (K, B, A), with autograd
        with torch.no_grad():
            q_next = self.q(tb["new_obs"]) if self.double_q else None
            q_target_next = self.target(tb["new_obs"])
        tb = {**tb, "rewards": tb["rewards"].float()}
        return dqn_losses(q, q_next, q_target_next, tb, self.gamma, self.double_q, self.huber).mean(dim=1)

    def clip_and_clean(self) -> torch.Tensor:
        """RLlib's global-norm clipping, per member, then non-finite gradients made finite (as
        ``TorchLearner.apply_gradients``); returns the (K,) norms before clipping. Every gradient
        is (K, ...): one norm per member and tensor, one coefficient per member for all tensors."""
        grads = [p.grad for p in self.params]
        raw = torch.stack([torch.linalg.vector_norm(g.reshape(g.shape[0], -1), dim=1) for g in grads])  # (T, K)
        capped = raw.nan_to_num(neginf=-_NORM_CAP, posinf=_NORM_CAP)
        norms = torch.linalg.vector_norm(capped, dim=0).nan_to_num(neginf=-_NORM_CAP, posinf=_NORM_CAP)  # (K,)
        if self.grad_clip:
            coeff = torch.clamp(self.grad_clip / torch.clamp(norms + 1e-6, min=self.grad_clip), max=1.0)
            torch._foreach_mul_(grads, [coeff.view(-1, *([1] * (g.dim() - 1))) for g in grads])
        self.clean_grads = bool(torch.isfinite(raw).all())
        if not self.clean_grads:  # nan/inf -> finite (finite entries are unchanged)
            for g in grads:
                torch.nan_to_num_(g)
        return norms

    def step(self, batch: Mapping[str, np.ndarray], stamp: int) -> torch.Tensor:
        self.updates += 1
        losses = self.losses(self.tensors(batch))
        self._stop_non_finite(torch.isfinite(losses.detach()), "its loss is not finite")
        self.optimizer.zero_grad(set_to_none=True)
        torch.where(self.active, losses, torch.zeros_like(losses)).sum().backward()
        self.grad_norms = self.clip_and_clean()
        self.optimizer.step()
        self.after_update(stamp)
        # From finite weights, finite gradients keep Adam's step finite (its moments stay
        # finite or its denominator grows): the weights need a look only after a bad gradient.
        if not self.clean_grads:
            self.check_weights()
        return losses.detach()

    def check_weights(self) -> None:
        """Stop every active member with a non-finite weight (also called once a run ends)."""
        self._stop_non_finite(self.finite_members(), "its weights are not finite")

    def finite_members(self) -> torch.Tensor:
        """(K,) whether every weight of each member is finite."""
        with torch.no_grad():
            return torch.stack([torch.isfinite(p.reshape(p.shape[0], -1)).all(dim=1) for p in self.params]).all(dim=0)

    def _stop_non_finite(self, finite: torch.Tensor, reason: str) -> None:
        for k in torch.nonzero(self.active & ~finite).flatten().tolist():
            self.active[k] = False
            self.failed[k] = f"{reason} (update {self.updates})"

    def after_update(self, stamp: int) -> None:
        """RLlib's DQN target rule: copy (or Polyak-average) once ``stamp`` is
        ``target_update_steps`` past the last copy."""
        if stamp - self.last_target_update >= self.target_update_steps:
            with torch.no_grad():
                for t, p in zip(self.target.parameters(), self.q.parameters()):
                    t.mul_(1.0 - self.tau).add_(p, alpha=self.tau) if self.tau < 1 else t.copy_(p)
            self.last_target_update = stamp
            self.target_updates += 1
