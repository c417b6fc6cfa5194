"""A manager's Q network that reads its workers as a set: RLlib's DQN module with a pooled encoder.

The paper's manager is one MLP over the concatenation of the N workers' observations: its input
grows as N x D and its output depends on the order the workers are listed in. This module keeps
RLlib's DQN module (``DefaultDQNTorchRLModule``: its Q head ``af``, target networks, epsilon
exploration, checkpoints) and replaces its encoder by a deep set (Zaheer et al. 2017):

    obs (B, N * D) -> (B, N, D) -> phi, one MLP shared by the workers -> (B, N, h) -> mean -> (B, h)

then ``af`` (``dqn.head_hiddens``, then one output per option). The mean keeps the latent's scale
as N grows, and Q(s) is the same for every order of the workers. With ``dqn.pool`` "mean_max" the
latent is the mean beside the per-feature max over the workers, (B, 2h) (PointNet's pooling, as
the workers' entity sets have it): a mean over many workers dilutes the one that is short of
sight, a max keeps it. ``phi`` is an MLP with ReLU after
every layer, as RLlib's MLP encoder is, so the stacked Tier II update (``stacked_q``) runs it as
it runs the paper's manager, with one pooling step between the encoder's layers and the head's.
"""

from __future__ import annotations

import dataclasses

import torch
from ray.rllib.algorithms.dqn.torch.default_dqn_torch_rl_module import DefaultDQNTorchRLModule
from ray.rllib.core.columns import Columns
from ray.rllib.core.models.base import ENCODER_OUT
from ray.rllib.utils.annotations import override
from torch import nn

WORKERS_KEY = "workers"  # model_config: how many workers the flat observation holds
POOL_KEY = "worker_pool"  # model_config: how the workers' embeddings are pooled (POOLS)
POOLS = ("mean", "mean_max")


def pool_workers(x: torch.Tensor, pool: str) -> torch.Tensor:
    """(..., N, h) -> (..., h) the mean over the N workers, or (..., 2h) [mean, max] ("mean_max")."""
    if pool == "mean_max":
        return torch.cat([x.mean(dim=-2), x.amax(dim=-2)], dim=-1)
    return x.mean(dim=-2)


class WorkerSetEncoder(nn.Module):
    """(..., N * D) -> (..., h): ``phi`` over each worker's D values, pooled over the N workers
    (``pool``: the mean, or "mean_max": (..., 2h))."""

    def __init__(self, workers: int, width: int, hiddens: list[int], pool: str = "mean") -> None:
        super().__init__()
        layers: list[nn.Module] = []
        d = width
        for h in hiddens:
            layers += [nn.Linear(d, h), nn.ReLU(inplace=True)]  # on the Linear's fresh output: the same values
            d = h
        if pool not in POOLS:
            raise ValueError(f"`dqn.pool` must be one of {', '.join(POOLS)}, got {pool!r}")
        self.workers, self.width, self.pool = workers, width, pool
        self.phi = nn.Sequential(*layers)

    def forward(self, batch: dict) -> dict:
        x = batch[Columns.OBS]
        x = x.reshape(*x.shape[:-1], self.workers, self.width)
        return {ENCODER_OUT: pool_workers(self.phi(x), self.pool)}


class SetDQNTorchRLModule(DefaultDQNTorchRLModule):
    """RLlib's DQN module over a set of workers (``WorkerSetEncoder``; ``model_config['workers']``,
    and ``model_config['worker_pool']``, the mean when absent)."""

    @override(DefaultDQNTorchRLModule)
    def setup(self) -> None:
        super().setup()  # RLlib's heads and exploration; its MLP encoder is replaced
        workers = int(self.model_config[WORKERS_KEY])
        dim = int(self.observation_space.shape[-1])
        if workers < 1 or dim % workers:
            raise ValueError(f"an observation of {dim} values is not {workers} workers' observations")
        hiddens, pool = list(self.model_config["fcnet_hiddens"]), self.model_config.get(POOL_KEY, "mean")
        self.encoder = WorkerSetEncoder(workers, dim // workers, hiddens, pool)
        if pool == "mean_max":  # the head reads [mean, max]: twice the encoder's last width
            head = self.catalog.af_head_config
            self.af = dataclasses.replace(head, input_dims=[2 * hiddens[-1]]).build(framework=self.framework)


def set_pool(net: nn.Module) -> tuple[int, int, str] | None:
    """(N, the number of ``phi`` layers, the pool) when ``net`` (a DQN module, or its target
    pair) pools its workers after its encoder; None for an MLP."""
    encoder = getattr(net, "encoder", None)
    if encoder is None and isinstance(net, nn.Sequential) and len(net):
        encoder = net[0]  # the target networks, as (encoder, af)
    if not isinstance(encoder, WorkerSetEncoder):
        return None
    return encoder.workers, sum(isinstance(m, nn.Linear) for m in encoder.phi), encoder.pool


def pooled(x: torch.Tensor, workers: int, pool: str) -> torch.Tensor:
    """(K, B * N, h) -> (K, B, h), or (K, B, 2h) with "mean_max": each sample's N workers
    pooled (``stacked_q``)."""
    k, bn, h = x.shape
    return pool_workers(x.view(k, bn // workers, workers, h), pool)


__all__ = ["POOLS", "POOL_KEY", "WORKERS_KEY", "SetDQNTorchRLModule", "WorkerSetEncoder", "pooled", "set_pool"]
