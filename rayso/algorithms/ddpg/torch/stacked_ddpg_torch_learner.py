"""DDPG's torch Learner with all modules of one architecture updated in one batched step.

N independent DDPG modules (Tier I: one per worker) cost N small forward/backward passes,
N x 2 Adam steps and N x 2 Polyak loops per update. This Learner stacks, at build time, every
parameter of the modules that share an architecture into one ``(N, ...)`` tensor per layer
(actor, critic and both targets), and points each module's own parameter at its slice of that
storage (``param.data = stacked[i]``). So

* the RLModules stay what they were: RLlib checkpoints, ``get_state``/``set_state``, weight
  sync to the EnvRunners and the exported per-worker modules read and write the same memory;
* one update runs each layer as one ``torch.baddbmm`` over the N modules, one Adam step per
  optimizer (actor, critic) over the stacked tensors, and one fused Polyak update.

The maths per module is exactly ``DDPGTorchLearner``'s (see there): each module has its own
parameters, Adam moments, targets and its own batch; the stacked losses are summed, and the
gradient of a sum of independent losses is each module's own gradient (DTDE unchanged).
Adam and Polyak are elementwise, so stacking does not change them. Every module of a group
must be in every batch (a module that skipped a batch would still see its Adam moments move).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from ray.rllib.algorithms.dqn.dqn_learner import DQNLearner
from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.learner import POLICY_LOSS_KEY
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import LAST_TARGET_UPDATE_TS, NUM_ENV_STEPS_SAMPLED_LIFETIME, NUM_TARGET_UPDATES
from torch import nn

from rayso.algorithms.adam import adam
from rayso.algorithms.ddpg.ddpg_learner import QF_LOSS_KEY, QF_MAX_KEY, QF_MEAN_KEY, QF_MIN_KEY, TD_ERROR_MEAN_KEY
from rayso.algorithms.ddpg.torch.ddpg_torch_learner import DDPGTorchLearner
from rayso.algorithms.ddpg.torch.default_ddpg_torch_rl_module import ACTIVATION_FUNCTIONS
from rayso.algorithms.ddpg.torch.entity_net import EntityLayout, EntityNet, stacked_entity_net
from rayso.algorithms.precision import precision_dtype

NETS = ("pi", "qf", "target_pi", "target_qf")


@dataclass
class _Group:
    """Modules of one architecture and their stacked layers: net name -> [(W, b), ...];
    ``entity``: (layout, phi layers) when the nets read sets of entities (``entity_net``)."""

    mids: list[str]
    layers: dict[str, list[tuple[torch.Tensor, torch.Tensor]]]
    act: Any
    entity: tuple[EntityLayout, int] | None = None

    def params(self, net: str) -> list[torch.Tensor]:
        return [t for layer in self.layers[net] for t in layer]

    def run(self, net: str, x: torch.Tensor, frozen: bool = False, hidden: torch.dtype = torch.float32):
        """The group's stacked ``net`` on x (N, B, in) -> (N, B, out), as ``stacked_mlp``."""
        if self.entity is None:
            return stacked_mlp(self.layers[net], x, self.act, frozen, hidden)
        layout, phi = self.entity

        def run_mlp(layers, y, final):
            return stacked_mlp(layers, y, self.act, frozen, hidden, final)

        return stacked_entity_net(layout, phi, self.layers[net], x, run_mlp)


def _linears(net: nn.Module) -> list[nn.Linear]:
    return [m for m in net.modules() if isinstance(m, nn.Linear)]


def _stack_net(nets: list[nn.Module], trainable: bool) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """One (N, out, in) weight and (N, out) bias per layer; the modules' params become views."""
    layers = []
    for lins in zip(*[_linears(n) for n in nets]):
        pair = []
        for name in ("weight", "bias"):
            stacked = torch.stack([getattr(lin, name).detach() for lin in lins]).contiguous()
            stacked.requires_grad_(trainable)
            for i, lin in enumerate(lins):
                getattr(lin, name).data = stacked.data[i]
            pair.append(stacked)
        layers.append(tuple(pair))
    return layers


def stacked_mlp(
    layers, x: torch.Tensor, act, frozen: bool = False, hidden: torch.dtype = torch.float32, final: bool = True
) -> torch.Tensor:
    """The N MLPs at once: x (N, B, in) -> (N, B, out) in fp32; `frozen` detaches the weights;
    `hidden`: the dtype of the hidden layers' matmuls (``precision_dtype``); `final`: whether
    the last layer is an output layer (False: every layer is a hidden one, as an encoder's)."""
    last = len(layers) - 1 if final else len(layers)
    for j, (w, b) in enumerate(layers):
        if frozen:
            w, b = w.detach(), b.detach()
        if j < last:
            # A hidden layer: its matmul in `hidden` (a cast of the fp32 master weights, so the
            # gradients reach them in fp32). No-op casts at fp32.
            x = act(torch.baddbmm(b.to(hidden).unsqueeze(1), x.to(hidden), w.to(hidden).transpose(1, 2)))
        else:
            # fp32 island: the output layer. A Q near -40 in bf16 (8-bit mantissa) is resolved
            # only to 0.25, coarser than the TD errors it learns from (design.md §2.6).
            x = torch.baddbmm(b.unsqueeze(1), x.float(), w.transpose(1, 2))
    return x


def _own_input(obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """(N, B, D), (N, B, A) -> (N, B, D + A): module i's critic reads (o_i, a_i)."""
    return torch.cat([obs, actions], -1)


def _joint_input(obs: torch.Tensor, actions) -> torch.Tensor:
    """(N, B, D) and (N, B, A) [or (N, B, N, A): per-module joint actions] -> (N, B, N (D + A)):
    every module's critic reads all N observations, then all N actions, in module order."""
    N, B = obs.shape[:2]
    joint_obs = obs.permute(1, 0, 2).reshape(1, B, -1).expand(N, B, -1)
    if actions.dim() == 3:
        actions = actions.permute(1, 0, 2).reshape(1, B, -1).expand(N, B, -1)
    else:
        actions = actions.reshape(N, B, -1)
    return torch.cat([joint_obs, actions], -1)


def _own_slot(actions: torch.Tensor, own: torch.Tensor) -> torch.Tensor:
    """(N, B, A) replayed actions, (N, B, A) module outputs -> (N, B, N, A): row i holds the
    replayed actions with slot i replaced by module i's own output (MADDPG's actor update)."""
    N = actions.shape[0]
    eye = torch.eye(N, dtype=actions.dtype).view(N, 1, N, 1)
    return eye * own.unsqueeze(2) + (1.0 - eye) * actions.permute(1, 0, 2).unsqueeze(0)


class StackedDDPGTorchLearner(DDPGTorchLearner):
    @override(DDPGTorchLearner)
    def build(self) -> None:
        super().build()  # makes the modules, their target networks, the per-module optimizers
        self._stack_modules()

    @override(DDPGTorchLearner)
    def configure_optimizers_for_module(self, module_id, config=None) -> None:
        # The stacked optimizers are registered in `_stack_modules`, once targets exist.
        pass

    def _stack_modules(self) -> None:
        by_arch: dict[tuple, list[str]] = {}
        for mid in self.module.keys():
            m = self.module[mid].unwrapped()
            arch = (m.model_config.get("activation", "relu"),) + tuple(
                (net, tuple(tuple(p.shape) for p in getattr(m, net).parameters())) for net in NETS
            )
            by_arch.setdefault(arch, []).append(mid)
        self._groups: list[_Group] = []
        for k, (arch, mids) in enumerate(sorted(by_arch.items(), key=lambda kv: kv[1])):
            mods = [self.module[mid].unwrapped() for mid in mids]
            layers = {
                net: _stack_net([getattr(m, net) for m in mods], trainable=not net.startswith("target")) for net in NETS
            }
            pi = mods[0].pi
            entity = (pi.layout, len(_linears(pi.phi))) if isinstance(pi, EntityNet) else None
            group = _Group(mids, layers, ACTIVATION_FUNCTIONS[arch[0]], entity)
            self._groups.append(group)
            cfg = self.config.get_config_for_module(mids[0])
            for name, net, lr in (("qf", "qf", cfg.critic_lr), ("policy", "pi", cfg.actor_lr)):
                params = group.params(net)
                self.register_optimizer(
                    optimizer_name=f"stacked{k}_{name}", optimizer=adam(params), params=params, lr_or_lr_schedule=lr
                )
        self._stacked_optimizers = list(self._named_optimizers.values())
        first = self.config.get_config_for_module(next(iter(self.module.keys())))
        # The one precision decision of the update: the hidden layers' matmuls. Everything the
        # optimiser and the targets touch stays fp32 (the stacked tensors above, fp32 master
        # weights with fp32 Adam moments; design.md §2.6).
        self._hidden = precision_dtype(first.precision, first.bf16_validated)
        if first.centralised_critic and len(self._groups) != 1:
            raise ValueError(
                "`centralised_critic` needs every module in one stacked group (one architecture); "
                f"got {len(self._groups)} groups"
            )

    # -- the update ------------------------------------------------------------------------
    @override(DDPGTorchLearner)
    def _update(self, batch: dict[str, Any], **kwargs):
        losses, report = {}, []
        total = 0.0
        for g in self._groups:
            present = [mid for mid in g.mids if mid in batch]
            if not present:
                continue
            if len(present) != len(g.mids):
                raise ValueError(f"stacked DDPG update: the batch lacks modules {sorted(set(g.mids) - set(present))}")
            critic_loss, actor_loss, stats = self._group_losses(g, [batch[mid] for mid in g.mids])
            total = total + (critic_loss + actor_loss).sum()
            for i, mid in enumerate(g.mids):
                losses[mid] = critic_loss[i] + actor_loss[i]
            report.append((g.mids, torch.stack([actor_loss, critic_loss, *stats]).detach()))
        if not losses:
            return {}, {}, {}
        for opt in self._stacked_optimizers:
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in self._stacked_optimizers:
            opt.step()
        keys = (POLICY_LOSS_KEY, QF_LOSS_KEY, QF_MEAN_KEY, QF_MAX_KEY, QF_MIN_KEY, TD_ERROR_MEAN_KEY)
        for mids, values in report:
            for mid, row in zip(mids, values.T.tolist()):
                self.metrics.log_dict(dict(zip(keys, row)), key=mid, window=1)
        return {}, losses, {}

    def _group_losses(self, g: _Group, batches: list[dict[str, Any]]):
        """Critic and actor losses (N,) and Q statistics of one group; the maths of
        ``DDPGTorchLearner.compute_loss_for_module`` with the module's forward_train."""
        N = len(batches)

        def col(key, default=None):
            if default is not None and key not in batches[0]:
                return default
            return torch.stack([torch.as_tensor(b[key]) for b in batches])

        rewards = col(Columns.REWARDS).float()
        B = rewards.shape[1]
        obs = col(Columns.OBS).float().reshape(N, B, -1)
        actions = col(Columns.ACTIONS).float().reshape(N, B, -1)
        next_obs = col(Columns.NEXT_OBS).float().reshape(N, B, -1)
        done = col(Columns.TERMINATEDS).float()
        ones = torch.ones_like(rewards)
        n_step = col("n_step", ones).float()
        weights = col("weights", ones).float()
        cfg = self.config.get_config_for_module(g.mids[0])
        h = self._hidden
        central = cfg.centralised_critic
        # The critic's input: (o_i, a_i) (DDPG), or (o_1..o_N, a_1..a_N) of the same joint
        # replay row for every module (MADDPG), in the group's module order.
        critic_in = _joint_input if central else _own_input
        # fp32 islands: the networks' outputs (stacked_mlp's last layer), the TD target y and
        # the losses. The target's bootstrap and the squared TD error are differences of Q
        # values near each other, which bf16's 8-bit mantissa would blur (design.md §2.6).
        with torch.no_grad():
            mu_next = torch.tanh(g.run("target_pi", next_obs, hidden=h))
            q_next = g.run("target_qf", critic_in(next_obs, mu_next), hidden=h).squeeze(-1)
            y = rewards + (cfg.gamma**n_step) * (1.0 - done) * q_next
        q = g.run("qf", critic_in(obs, actions), hidden=h).squeeze(-1)
        mu = torch.tanh(g.run("pi", obs, hidden=h))
        # The actor's objective through a frozen critic: gradients reach the actor only. With a
        # centralised critic, module i's own action is mu_i(o_i), the others' the replayed ones.
        q_mu = g.run(
            "qf",
            _joint_input(obs, _own_slot(actions, mu)) if central else _own_input(obs, mu),
            frozen=True,
            hidden=h,
        ).squeeze(-1)
        critic_loss = torch.mean(weights * (q - y) ** 2, dim=1)
        actor_loss = -torch.mean(q_mu, dim=1)
        qd = q.detach()
        stats = (qd.mean(1), qd.amax(1), qd.amin(1), (qd - y).abs().mean(1))
        return critic_loss, actor_loss, stats

    # -- the targets -----------------------------------------------------------------------
    @override(DDPGTorchLearner)
    def after_gradient_based_update(self, *, timesteps: dict[str, Any]) -> None:
        # Learning-rate schedules (Learner/TorchLearner); DQNLearner's per-module Polyak
        # loop is replaced by one fused update per group.
        super(DQNLearner, self).after_gradient_based_update(timesteps=timesteps)
        timestep = timesteps.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, 0)
        for g in self._groups:
            cfg = self.config.get_config_for_module(g.mids[0])
            if timestep - self.last_update_ts_by_mid[g.mids[0]] < cfg.target_network_update_freq:
                continue
            tau = cfg.tau
            with torch.no_grad():
                for main, target in (("pi", "target_pi"), ("qf", "target_qf")):
                    # fp32 island: a bf16 weight moves in steps of ~1/256 of itself, coarser
                    # than tau = 0.01's pull on it: the targets average fp32 weights.
                    mains, targets = g.params(main), g.params(target)
                    # tau * main + (1 - tau) * target, RLlib's update_target_network.
                    torch._foreach_mul_(targets, 1.0 - tau)
                    torch._foreach_add_(targets, mains, alpha=tau)
            for mid in g.mids:
                self.metrics.log_value((mid, NUM_TARGET_UPDATES), 1, reduce="lifetime_sum")
                self.last_update_ts_by_mid[mid] = timestep
                self.metrics.log_value((mid, LAST_TARGET_UPDATE_TS), timestep, reduce="max")
