"""DDPG's RLModule: a deterministic tanh actor and one Q critic, each with a target copy.

    [obs]           -> pi        -> tanh -> mu(o) in [-1, 1]^A       (inference: greedy)
    [obs, action]   -> qf        -> Q(o, a)
    [next_obs]      -> target_pi -> mu'(o') ; [next_obs, mu'(o')] -> target_qf -> Q'(o', mu'(o'))

Actions live in normalised units [-1, 1]; RLlib's `normalize_actions` connector maps them
onto the env's Box bounds, so the actor is bounded to the action space by construction.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.utils import make_target_network
from ray.rllib.core.rl_module.apis import InferenceOnlyAPI, QNetAPI, TargetNetworkAPI
from ray.rllib.core.rl_module.rl_module import RLModule
from ray.rllib.core.rl_module.torch.torch_rl_module import TorchRLModule
from ray.rllib.utils.annotations import override
from ray.rllib.utils.schedules.scheduler import Scheduler
from ray.rllib.utils.typing import NetworkType
from torch import nn
from torch.nn import functional as F

from rayso.algorithms.ddpg.ddpg_learner import Q_CURR, QF_PREDS, QF_TARGET_NEXT
from rayso.algorithms.ddpg.torch.entity_net import EntityLayout, EntityNet

# The hidden activations DDPG offers (``DDPGConfig.activation``), by name, as layers; each name
# is also its function in ``torch.nn.functional``, the form stacked (batched) nets run.
ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "silu": nn.SiLU}
# ReLU runs in place on its Linear's fresh output: the same values and gradients (its backward
# reads its output, the Linear's its input), without a second tensor of the layer's size. A set
# worker's entity layer has B x N x (L + N - 1) rows; at N = 24 the out-of-place ReLU there cost
# as much as the matmul before it.
ACTIVATION_FUNCTIONS = {name: getattr(F, name) for name in ACTIVATIONS} | {"relu": torch.relu_}


def activation_layer(name: str) -> nn.Module:
    """The hidden activation ``name`` as a layer (ReLU in place, as ``ACTIVATION_FUNCTIONS``)."""
    return nn.ReLU(inplace=True) if name == "relu" else ACTIVATIONS[name]()


def mlp(in_dim: int, hiddens: list[int], out_dim: int, activation: str) -> nn.Sequential:
    layers: list[nn.Module] = []
    for size in hiddens:
        layers += [nn.Linear(in_dim, size), activation_layer(activation)]
        in_dim = size
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class DefaultDDPGTorchRLModule(TorchRLModule, InferenceOnlyAPI, TargetNetworkAPI, QNetAPI):
    framework: str = "torch"

    @override(RLModule)
    def setup(self) -> None:
        cfg = self.model_config
        obs_dim = int(np.prod(self.observation_space.shape))
        self.action_dim = int(np.prod(self.action_space.shape))
        if cfg.get("encoder", "mlp") == "set":  # what it sees as sets of entities (entity_net)
            pool, features = cfg.get("entity_pool", "mean"), cfg.get("entity_features", "position")
            layout = EntityLayout.of(obs_dim, int(cfg["landmarks"]), pool, features)
            act, entity = functools.partial(activation_layer, cfg["activation"]), list(cfg["entity_hiddens"])
            self.pi = EntityNet(layout, entity, list(cfg["actor_hiddens"]), self.action_dim, act)
            if not self.inference_only:
                self.qf = EntityNet(layout, entity, list(cfg["critic_hiddens"]), 1, act, extra=self.action_dim)
        else:
            self.pi = mlp(obs_dim, list(cfg["actor_hiddens"]), self.action_dim, cfg["activation"])
            if not self.inference_only:
                # DDPG's critic reads (o, a); a centralised (MADDPG) critic the (o, a) of all
                # `critic_modules` modules, concatenated in the learner's module order.
                joint = int(cfg.get("critic_modules", 1))
                self.qf = mlp(joint * (obs_dim + self.action_dim), list(cfg["critic_hiddens"]), 1, cfg["activation"])

        self.noise_type = cfg.get("noise_type", "gaussian")
        self.noise_schedule = Scheduler(cfg.get("noise_schedule", 0.1), framework="torch")
        self.ou_theta = float(cfg.get("ou_theta", 0.15))
        self.initial_random_steps = int(cfg.get("initial_random_steps", 0))
        # OU state, one row per vectorised env slot; reset whenever the batch shape changes.
        self._ou_state: torch.Tensor | None = None

    # -- the networks ------------------------------------------------------------------
    def actor(self, obs: torch.Tensor, target: bool = False) -> torch.Tensor:
        """mu(o) (or mu'(o)) in [-1, 1]^A; obs (B, obs_dim) -> (B, A)."""
        net = self.target_pi if target else self.pi
        return torch.tanh(net(obs.reshape(obs.shape[0], -1)))

    def critic(self, obs: torch.Tensor, actions: torch.Tensor, target: bool = False) -> torch.Tensor:
        """Q(o, a) (or Q'(o, a)); (B, obs_dim), (B, A) -> (B,)."""
        net = self.target_qf if target else self.qf
        x = torch.cat([obs.reshape(obs.shape[0], -1), actions.reshape(actions.shape[0], -1)], dim=-1)
        return net(x).squeeze(-1)

    # -- forward passes ------------------------------------------------------------------
    @override(RLModule)
    def _forward_inference(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        return {Columns.ACTIONS: self.actor(batch[Columns.OBS])}

    @override(RLModule)
    def _forward_exploration(self, batch: dict[str, Any], t: int = 0, **kwargs) -> dict[str, Any]:
        mu = self.actor(batch[Columns.OBS])
        if t < self.initial_random_steps:
            return {Columns.ACTIONS: torch.rand_like(mu) * 2.0 - 1.0}
        self.noise_schedule.update(t)
        scale = self.noise_schedule.get_current_value()
        if self.noise_type == "ou":
            if self._ou_state is None or self._ou_state.shape != mu.shape:
                self._ou_state = torch.zeros_like(mu)
            # dx = -theta x dt + sigma dW, with dt = 1 env step.
            self._ou_state = self._ou_state * (1.0 - self.ou_theta) + scale * torch.randn_like(mu)
            noise = self._ou_state
        else:
            noise = scale * torch.randn_like(mu)
        return {Columns.ACTIONS: torch.clamp(mu + noise, -1.0, 1.0)}

    @override(RLModule)
    def _forward_train(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        obs, actions = batch[Columns.OBS], batch[Columns.ACTIONS]
        out = {QF_PREDS: self.critic(obs, actions)}
        with torch.no_grad():
            out[QF_TARGET_NEXT] = self.forward_target({Columns.OBS: batch[Columns.NEXT_OBS]})
        # The actor's objective Q(o, mu(o)): gradients flow into the actor through the
        # critic, but the critic's own parameters must not move with the actor's loss.
        for p in self.qf.parameters():
            p.requires_grad_(False)
        out[Q_CURR] = self.critic(obs, self.actor(obs))
        for p in self.qf.parameters():
            p.requires_grad_(True)
        return out

    # -- RLlib APIs ----------------------------------------------------------------------
    @override(TargetNetworkAPI)
    def make_target_networks(self) -> None:
        self.target_pi = make_target_network(self.pi)
        self.target_qf = make_target_network(self.qf)

    @override(TargetNetworkAPI)
    def get_target_network_pairs(self) -> list[tuple[NetworkType, NetworkType]]:
        return [(self.pi, self.target_pi), (self.qf, self.target_qf)]

    @override(TargetNetworkAPI)
    def forward_target(self, batch: dict[str, Any], **kwargs) -> torch.Tensor:
        """The bootstrap value Q'(o, mu'(o)) of each observation in `batch`; (B,)."""
        obs = batch[Columns.OBS]
        return self.critic(obs, self.actor(obs, target=True), target=True)

    @override(QNetAPI)
    def compute_q_values(self, batch: dict[str, Any]) -> torch.Tensor:
        return self.critic(batch[Columns.OBS], batch[Columns.ACTIONS])

    @override(InferenceOnlyAPI)
    def get_non_inference_attributes(self) -> list[str]:
        return ["qf", "target_qf", "target_pi"]

    @override(RLModule)
    def get_initial_state(self) -> dict:
        return {}
