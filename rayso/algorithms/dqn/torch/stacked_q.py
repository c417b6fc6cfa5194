"""K RLlib DQN Q-networks of one architecture as stacked tensors, and their joint forward.

At Tier II's sizes (batch 256, Q 256x128) one forward is per-operation bound: eager PyTorch
pays its dispatch overhead on every small tensor. Members of one run (grid settings, or the
managers of a team) train networks of one shape, so their layers share every operation (HFTA,
Wang et al. 2021; PureJaxRL's vmapped seeds): layer j of the K networks is one ``(K, out, in)``
weight and one ``(K, 1, out)`` bias, and each layer one ``torch.baddbmm``.

``stack_modules`` points every module's own parameters at its slice of that storage
(``param.data = stacked[k]``), as Tier I's stacked DDPG learner does: RLlib's ``get_state``,
``set_state``, weight sync and checkpoints read and write the same memory. Input widths may
differ (managers of groups of different sizes): the stack takes the widest, and a narrower
module's extra input weights are zeros it never sees. Fed zero-padded inputs they get zero
gradients, and Adam leaves a weight with zero gradients and moments where it is, so such a
member computes and learns exactly what its own network would.

A manager that reads its workers as a set (``set_q``) stacks the same way: its encoder's layers
run on each worker's slice of the observation, ``(K, B * N, D)``, pooled to ``(K, B, h)`` before
the head's layers (``StackedQ.pool``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from rayso.algorithms.dqn.torch.set_q import pooled, set_pool

Layers = list[tuple[torch.Tensor, torch.Tensor]]  # per layer: weight (K, out, in), bias (K, 1, out)


@dataclass
class StackedQ:
    """The K networks' layers, stacked; ``pool``: (N workers, encoder layers, how) when each
    network pools its workers after that many layers (``set_q``), else None."""

    layers: Layers
    pool: tuple[int, int, str] | None = None

    def tensors(self) -> list[torch.Tensor]:
        return [t for layer in self.layers for t in layer]


def linears(net: nn.Module) -> list[nn.Linear]:
    """The Linear layers of a Q network in forward order: of an RLlib DQN module's online
    networks (``encoder``, then the Q head ``af``; its target copies are left out), or of any
    other module. Refused unless it is a plain MLP with ReLU between layers (what Tier II
    configures: no dueling head)."""
    if getattr(net, "uses_dueling", False):
        raise ValueError("the stacked Q networks cover DQN modules without a dueling head")
    nets = [net.encoder, net.af] if hasattr(net, "encoder") and hasattr(net, "af") else [net]
    layers = [m for n in nets for m in n.modules() if isinstance(m, nn.Linear)]
    activations = [m for n in nets for m in n.modules() if isinstance(m, nn.ReLU)]
    if not layers or len(activations) != len(layers) - 1:
        raise ValueError("the stacked Q networks cover MLP Q modules with ReLU between their Linear layers")
    return layers


def stack_modules(nets: Sequence[nn.Module], trainable: bool) -> StackedQ:
    """One weight (K, out, in_max) and bias (K, 1, out) per layer of the K networks; each
    network's parameters become views of its slice (the padding columns stay zero)."""
    per_net = [linears(n) for n in nets]
    shapes = {tuple(layer.out_features for layer in lins) for lins in per_net}
    if len(shapes) != 1:
        raise ValueError(f"the stacked Q networks must share their layer widths, got {sorted(shapes)}")
    pools = {set_pool(n) for n in nets}
    if len(pools) != 1:
        raise ValueError(f"the stacked Q networks must pool the same workers, got {sorted(map(str, pools))}")
    pool = pools.pop()
    if pool is not None and len({lins[0].in_features for lins in per_net}) != 1:
        raise ValueError("the stacked set Q networks must read workers of one width")
    layers: Layers = []
    for lins in zip(*per_net):
        width = max(lin.in_features for lin in lins)
        weight = torch.zeros(len(lins), lins[0].out_features, width)
        bias = torch.zeros(len(lins), 1, lins[0].out_features)
        for k, lin in enumerate(lins):
            weight[k, :, : lin.in_features] = lin.weight.detach()
            bias[k, 0] = lin.bias.detach()
            lin.weight.data = weight[k, :, : lin.in_features]
            lin.bias.data = bias[k, 0]
        layers.append((weight.requires_grad_(trainable), bias.requires_grad_(trainable)))
    return StackedQ(layers, pool)


def stacked_q(stack: StackedQ, obs: torch.Tensor, hidden: torch.dtype = torch.float32) -> torch.Tensor:
    """obs (K, B, in_max) -> Q (K, B, A) in fp32: the K networks at once, ReLU between layers
    (and a set network's pooling after its encoder); ``hidden``: the dtype of the hidden layers'
    matmuls (``rayso.algorithms.precision``)."""
    x, last, layers = obs, len(stack.layers) - 1, stack.layers
    workers, encoder_layers, pool = stack.pool or (1, -1, "mean")
    if stack.pool:
        k, batch, width = obs.shape
        x = obs.reshape(k, batch * workers, width // workers)  # each worker's slice, one row each
    for j, (w, b) in enumerate(layers):
        # (K, B, in) @ (K, in, out) + (K, 1, out) -> (K, B, out); (K, out, in) is nn.Linear's
        # layout, and its transposed view multiplies ~10% faster on the CPU than (K, in, out).
        if j < last:
            # A hidden layer, in `hidden`: a cast of the fp32 master weights, so their
            # gradients arrive in fp32 (no-op casts at fp32). In place: baddbmm's backward
            # needs its inputs, not its output.
            x = torch.baddbmm(b.to(hidden), x.to(hidden), w.to(hidden).transpose(1, 2)).relu_()
            if j == encoder_layers - 1:
                x = pooled(x.float(), workers, pool)  # over the workers, in fp32
        else:
            # fp32 island: the Q values. A Q near -40 in bf16 is resolved only to 0.25, coarser
            # than the TD errors and the gaps between options it ranks (design.md §2.6).
            x = torch.baddbmm(b, x.float(), w.transpose(1, 2))
    return x
