"""RLlib's DQN torch Learner with every module updated in one stacked step: Tier II's learner.

A Tier II run trains K member modules of one architecture (grid settings trained together,
and the managers of a team): K small forward/backward passes, K Adam steps and K target copies
per update, each paying eager PyTorch's per-operation overhead. This Learner stacks, at build
time, the members' online and target networks (``stacked_q.stack_modules``: each module's
parameters become views of its slice, so RLlib's state, weight sync and checkpoints are
unchanged) and takes one update of all of them:

    Q(s) with autograd, Q(s') and Q_target(s') without   one ``baddbmm`` per layer over K
    loss_k = dqn_losses(...) of member k, batch mean     (== DQNTorchLearner's, dqn_loss.py)
    backward of sum_k loss_k                             (each member's gradient is its own loss's)
    RLlib's global-norm clipping per member              (on the member's slice)
    non-finite gradients -> finite                       (as ``TorchLearner.apply_gradients``)
    one fused Adam over the stacked tensors              (elementwise: each member keeps its moments)
    ``after_gradient_based_update``                      (RLlib's target rule, ``target_network_update_freq``)

Member k takes exactly the step a one-module RLlib DQN Learner takes on its batch
(``tests/algorithms/test_stacked_dqn.py``). Every member must be in every batch. A member
whose loss or weights go non-finite is stopped (its loss leaves the sum, its gradients are
zero, ``failed`` names it) while the others go on.

``stacked_update(batch, timesteps)`` is the Algorithm's entry (``ManagerDQN``): at these sizes
``LearnerGroup.update``'s batch conversion, connector and metrics reductions would cost more
than the update itself; it runs the same step as RLlib's ``Learner.update`` would, on the
Learner's own modules and optimizer.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from ray.rllib.algorithms.dqn.dqn_learner import QF_LOSS_KEY, DQNLearner
from ray.rllib.algorithms.dqn.torch.dqn_torch_learner import DQNTorchLearner
from ray.rllib.core import ALL_MODULES
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import LAST_TARGET_UPDATE_TS, NUM_ENV_STEPS_SAMPLED_LIFETIME, NUM_TARGET_UPDATES

from rayso.algorithms.adam import adam
from rayso.algorithms.dqn.torch.dqn_loss import dqn_losses
from rayso.algorithms.dqn.torch.stacked_q import stack_modules, stacked_q
from rayso.algorithms.precision import precision_dtype

# learner_config_dict keys: the stack's module order, and [seed, [module ids]] pairs: each
# member's modules are initialised, in order, from its own seed (so a member starts where it
# would start alone, whoever it trains with).
STACK_ORDER = "stack_order"
INIT_SEEDS = "init_seeds"
# learner_config_dict key: the update's precision, "fp32" or "bf16" (``rayso.common.precision``;
# Tier II resolves `auto` before it gets here).
PRECISION = "precision"
# Mirrors RLlib's compute_global_norm: norms are kept finite before they are combined.
_NORM_CAP = 10e8
_COLUMNS = ("obs", "new_obs", "actions", "rewards", "terminateds", "n_step", "weights")


class StackedDQNTorchLearner(DQNTorchLearner):
    @override(DQNTorchLearner)
    def _make_module(self):
        module = super()._make_module()
        for seed, mids in self.config.learner_config_dict.get(INIT_SEEDS, []):
            torch.manual_seed(int(seed))
            for mid in mids:
                m = module[mid]
                spec = RLModuleSpec(
                    module_class=type(m),
                    observation_space=m.observation_space,
                    action_space=m.action_space,
                    model_config=m.model_config,
                )
                m.load_state_dict(spec.build().state_dict())
        return module

    @override(DQNTorchLearner)
    def build(self) -> None:
        super().build()  # the modules, their target networks (DQNLearner)
        self._stack()

    @override(DQNTorchLearner)
    def configure_optimizers_for_module(self, module_id, config=None) -> None:
        # The stacked optimizer is registered in `_stack`, once the targets exist.
        pass

    def _stack(self) -> None:
        self.mids = list(self.config.learner_config_dict.get(STACK_ORDER) or self.module.keys())
        mods = [self.module[mid].unwrapped() for mid in self.mids]
        self.online = stack_modules(mods, trainable=True)
        targets = [torch.nn.Sequential(*(t for _, t in m.get_target_network_pairs())) for m in mods]
        self.target = stack_modules(targets, trainable=False)
        self.params = self.online.tensors()
        self.targets = self.target.tensors()
        self.cfg = self.config.get_config_for_module(self.mids[0])
        self.register_optimizer(
            optimizer_name="stacked", optimizer=adam(self.params), params=self.params, lr_or_lr_schedule=self.cfg.lr
        )
        self.optimizer = self.get_optimizer(module_id=ALL_MODULES, optimizer_name="stacked")
        # The one precision decision of the update: the hidden layers' matmuls. The stacked
        # tensors (master weights), their Adam moments and the targets stay fp32 (design.md §2.6).
        self.hidden = precision_dtype(self.config.learner_config_dict.get(PRECISION, "fp32"))
        K = len(self.mids)
        self.active = torch.ones(K, dtype=torch.bool)
        self.failed: dict[str, str] = {}  # module id -> why it was stopped
        self.updates = 0
        self.grad_norms: torch.Tensor | None = None  # (K,) of the last step, before clipping
        self._losses: list[torch.Tensor] = []

    # -- the update ------------------------------------------------------------------------
    def stacked_update(self, batch: Mapping[str, np.ndarray], timesteps: Mapping[str, Any]) -> torch.Tensor:
        """One gradient step of every member on its own slice of ``batch`` (the columns with a
        leading K axis in ``self.mids`` order: obs/new_obs (K, B, D), actions, rewards,
        terminateds, n_step, weights (K, B)), then RLlib's target rule; the (K,) losses."""
        losses = self.gradient_step({k: torch.from_numpy(np.asarray(batch[k])) for k in _COLUMNS})
        self.after_gradient_based_update(timesteps=dict(timesteps))
        return losses

    def gradient_step(self, tb: Mapping[str, torch.Tensor]) -> torch.Tensor:
        c = self.cfg
        self.updates += 1
        # RLlib's forward_train runs Q on cat(s, s') with gradients; Q(s') only picks a* (an
        # argmax), so it gets no gradient: running it without autograd gives the same loss and
        # gradients and saves a third of the step's arithmetic.
        h = self.hidden
        q = stacked_q(self.online, tb["obs"], h)  # (K, B, A)
        with torch.no_grad():
            q_next = stacked_q(self.online, tb["new_obs"], h) if c.double_q else None
            q_target_next = stacked_q(self.target, tb["new_obs"], h)
        # fp32 islands: the Q values above (stacked_q's output layer), the TD targets and the
        # losses: bootstrapped targets and TD errors are small differences of Q values.
        tb = {**tb, "rewards": tb["rewards"].float()}
        huber = c.td_error_loss_fn == "huber"
        losses = dqn_losses(q, q_next, q_target_next, tb, c.gamma, c.double_q, huber).mean(dim=1)  # (K,)
        self._stop_non_finite(torch.isfinite(losses.detach()), "its loss is not finite")
        self.optimizer.zero_grad(set_to_none=True)
        torch.where(self.active, losses, torch.zeros_like(losses)).sum().backward()
        clean = self._clip_and_clean()
        self.optimizer.step()
        # From finite weights, finite gradients keep Adam's step finite (its moments stay
        # finite or its denominator grows): the weights need a look only after a bad gradient.
        if not clean:
            self.check_weights()
        self._losses.append(losses.detach())
        return losses.detach()

    def _clip_and_clean(self) -> bool:
        """RLlib's global-norm clipping, per member, then non-finite gradients made finite (as
        ``TorchLearner.apply_gradients``); whether every gradient was finite. Every gradient is
        (K, ...): one norm per member and tensor, one coefficient per member for all tensors."""
        grads = [p.grad for p in self.params]
        raw = torch.stack([torch.linalg.vector_norm(g.reshape(g.shape[0], -1), dim=1) for g in grads])  # (T, K)
        capped = raw.nan_to_num(neginf=-_NORM_CAP, posinf=_NORM_CAP)
        norms = torch.linalg.vector_norm(capped, dim=0).nan_to_num(neginf=-_NORM_CAP, posinf=_NORM_CAP)  # (K,)
        self.grad_norms = norms
        clip = self.cfg.grad_clip
        if clip:
            coeff = torch.clamp(clip / torch.clamp(norms + 1e-6, min=clip), max=1.0)  # (K,)
            torch._foreach_mul_(grads, [coeff.view(-1, *([1] * (g.dim() - 1))) for g in grads])
        clean = bool(torch.isfinite(raw).all())
        if not clean:  # nan/inf -> finite (finite entries are unchanged)
            for g in grads:
                torch.nan_to_num_(g)
        return clean

    def check_weights(self) -> None:
        """Stop every active member with a non-finite weight (also called once a run ends)."""
        with torch.no_grad():
            finite = torch.stack([torch.isfinite(p.reshape(p.shape[0], -1)).all(dim=1) for p in self.params])
        self._stop_non_finite(finite.all(dim=0), "its weights are not finite")

    def _stop_non_finite(self, finite: torch.Tensor, reason: str) -> None:
        for k in torch.nonzero(self.active & ~finite).flatten().tolist():
            self.active[k] = False
            self.failed[self.mids[k]] = f"{reason} (update {self.updates})"

    # -- the targets -----------------------------------------------------------------------
    @override(DQNTorchLearner)
    def after_gradient_based_update(self, *, timesteps: dict[str, Any]) -> None:
        # Learning-rate schedules (Learner/TorchLearner); DQNLearner's per-module target loop is
        # replaced by one copy (or Polyak average) of the stacked targets, on its rule: once the
        # env-step stamp is `target_network_update_freq` past the last copy.
        super(DQNLearner, self).after_gradient_based_update(timesteps=timesteps)
        timestep = timesteps.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, 0)
        c = self.cfg
        if timestep - self.last_update_ts_by_mid[self.mids[0]] < c.target_network_update_freq:
            return
        # fp32 island: the targets copy or average the fp32 master weights.
        with torch.no_grad():
            if c.tau < 1.0:  # tau * main + (1 - tau) * target, RLlib's update_target_network
                torch._foreach_mul_(self.targets, 1.0 - c.tau)
                torch._foreach_add_(self.targets, self.params, alpha=c.tau)
            else:
                torch._foreach_copy_(self.targets, self.params)
        for mid in self.mids:
            self.metrics.log_value((mid, NUM_TARGET_UPDATES), 1, reduce="lifetime_sum")
            self.last_update_ts_by_mid[mid] = timestep
            self.metrics.log_value((mid, LAST_TARGET_UPDATE_TS), timestep, reduce="max")

    # -- a run stopped between iterations and resumed (ManagerDQN.run_state) --------------------
    def run_state(self) -> dict[str, Any]:
        """What the next update depends on: the stacked online and target tensors, Adam's moments,
        the members still active (and why the others stopped), the update count and the target
        copies' last stamps."""
        return {
            "params": [p.detach().clone() for p in self.params],
            "targets": [t.detach().clone() for t in self.targets],
            "optimizer": self.optimizer.state_dict(),
            "active": self.active.clone(),
            "failed": dict(self.failed),
            "updates": self.updates,
            "last_target_ts": {mid: self.last_update_ts_by_mid[mid] for mid in self.mids},
        }

    def load_run_state(self, state: Mapping[str, Any]) -> None:
        """Continue from ``run_state()``: written into the stack's own tensors, which every
        module's parameters view."""
        with torch.no_grad():
            torch._foreach_copy_(self.params, list(state["params"]))
            torch._foreach_copy_(self.targets, list(state["targets"]))
        self.optimizer.load_state_dict(state["optimizer"])
        self.active = state["active"].clone()
        self.failed = dict(state["failed"])
        self.updates = int(state["updates"])
        self.last_update_ts_by_mid.update(state["last_target_ts"])

    def results(self) -> dict:
        """The learner's metrics since the last call (target updates, lr) and each member's
        mean loss over its updates since then."""
        if self._losses:
            means = torch.stack(self._losses).mean(dim=0).tolist()
            for mid, loss in zip(self.mids, means):
                self.metrics.log_value((mid, QF_LOSS_KEY), float(loss), window=1)
            self._losses = []
        return self.metrics.reduce()
