"""A manager's Q network that reads its workers as a set: RLlib's DQN module with a pooled encoder.

The paper's manager is one MLP over the concatenation of the N workers' observations: its input
grows as N x D and its output depends on the order the workers are listed in. This module keeps
RLlib's DQN module (``DefaultDQNTorchRLModule``: its Q head ``af``, target networks, epsilon
exploration, checkpoints) and replaces its encoder by a deep set (Zaheer et al. 2017):

    obs (B, N * D) -> (B, N, D) -> phi, one MLP shared by the workers -> (B, N, h) -> mean -> (B, h)

then ``af`` (``dqn.head_hiddens``, then one output per option). The mean keeps the latent's scale
as N grows, and Q(s) is the same for every order of the workers. ``phi`` is an MLP with ReLU after
every layer, as RLlib's MLP encoder is, so the stacked Tier II update (``stacked_q``) runs it as
it runs the paper's manager, with one pooling step between the encoder's layers and the head's.
"""

from __future__ import annotations

import torch
from ray.rllib.algorithms.dqn.torch.default_dqn_torch_rl_module import DefaultDQNTorchRLModule
from ray.rllib.core.columns import Columns
from ray.rllib.core.models.base import ENCODER_OUT
from ray.rllib.utils.annotations import override
from torch import nn

WORKERS_KEY = "workers"  # model_config: how many workers the flat observation holds


class WorkerSetEncoder(nn.Module):
    """(..., N * D) -> (..., h): ``phi`` over each worker's D values, the mean over the N workers."""

    def __init__(self, workers: int, width: int, hiddens: list[int]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        d = width
        for h in hiddens:
            layers += [nn.Linear(d, h), nn.ReLU(inplace=True)]  # on the Linear's fresh output: the same values
            d = h
        self.workers, self.width = workers, width
        self.phi = nn.Sequential(*layers)

    def forward(self, batch: dict) -> dict:
        x = batch[Columns.OBS]
        x = x.reshape(*x.shape[:-1], self.workers, self.width)
        return {ENCODER_OUT: self.phi(x).mean(dim=-2)}


class SetDQNTorchRLModule(DefaultDQNTorchRLModule):
    """RLlib's DQN module over a set of workers (``WorkerSetEncoder``; ``model_config['workers']``)."""

    @override(DefaultDQNTorchRLModule)
    def setup(self) -> None:
        super().setup()  # RLlib's heads and exploration; its MLP encoder is replaced
        workers = int(self.model_config[WORKERS_KEY])
        dim = int(self.observation_space.shape[-1])
        if workers < 1 or dim % workers:
            raise ValueError(f"an observation of {dim} values is not {workers} workers' observations")
        self.encoder = WorkerSetEncoder(workers, dim // workers, list(self.model_config["fcnet_hiddens"]))


def set_pool(net: nn.Module) -> tuple[int, int] | None:
    """(N, the number of ``phi`` layers) when ``net`` (a DQN module, or its target pair) pools
    its workers after its encoder; None for an MLP."""
    encoder = getattr(net, "encoder", None)
    if encoder is None and isinstance(net, nn.Sequential) and len(net):
        encoder = net[0]  # the target networks, as (encoder, af)
    if not isinstance(encoder, WorkerSetEncoder):
        return None
    return encoder.workers, sum(isinstance(m, nn.Linear) for m in encoder.phi)


def pooled(x: torch.Tensor, workers: int) -> torch.Tensor:
    """(K, B * N, h) -> (K, B, h): the mean over each sample's N workers (``stacked_q``)."""
    k, bn, h = x.shape
    return x.view(k, bn // workers, workers, h).mean(dim=2)


__all__ = ["WORKERS_KEY", "SetDQNTorchRLModule", "WorkerSetEncoder", "pooled", "set_pool"]
