"""A worker's network that reads what it sees as a set of entities (``ddpg.encoder: set``).

A worker's observation (design.md §1.3) is its own velocity and position (4 values), then each
landmark's and each other agent's position relative to it (2 values each), zeros where it does
not see that entity. The paper's actor and critic are MLPs over that vector: their input grows
with N and their output depends on the order the entities are listed in. ``EntityNet`` reads it
as the agent's own state beside two sets (Deep Sets, Zaheer et al. 2017):

    entity e -> (dx, dy, is_landmark, is_agent) -> phi, one MLP shared by the entities -> (h,)
    landmarks' mean and agents' mean over the entities in view (absent: zeros, masked out)
    [own (4), mean_landmarks (h), mean_agents (h), extra] -> rho, an MLP -> out

With ``pool`` "mean_max" each set also gives its per-feature max over the entities in view
beside its mean (PointNet's pooling, Qi et al. 2017), [mean, max] per set: a mean dilutes the
nearest entity among many, a max keeps it. Both are invariant to the order of the entities.

With ``features`` "relational" each entity in view also carries its distance to the agent and
its distance to the nearest entity in view of the other kind (for a landmark, the nearest other
agent; for an agent, the nearest landmark), with a flag saying whether there is one:

    entity e -> (dx, dy, is_landmark, is_agent, |e|, min_f |e - f|, any f in view)

Two separate means cannot tell which landmark another agent already covers; these can (a
landmark nearer to the agent than to any other agent in view is the agent's to take). They are
computed from the agent's own observation (execution stays decentralised), are invariant to the
order of the entities, and an entity out of view enters no other entity's minimum.

``extra`` is what follows the observation in the input (the action, in the critic). An entity
out of view is all zeros (the world writes it so) and is masked out of the means: it changes
nothing and gets no gradient. A set with no entity in view pools to zeros.

``stacked_entity_net`` runs N networks of one shape at once, as ``stacked_mlp`` does the MLPs:
the stacked DDPG update and the stacked worker forward of Tier II.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

OWN = 4  # own velocity and position
POOLS = ("mean", "mean_max")  # how each set of entities is pooled
FEATURE_SETS = {"position": 4, "relational": 7}  # per entity: dx, dy, is_landmark, is_agent [, 3 distances]


def check_choices(pool: str, features: str) -> None:
    """Raise a ValueError naming the key if ``pool`` or ``features`` is not one of its choices."""
    for key, got, choices in (("entity_pool", pool, POOLS), ("entity_features", features, FEATURE_SETS)):
        if got not in choices:
            raise ValueError(f"`{key}` must be one of {', '.join(choices)}, got {got!r}")


@dataclass(frozen=True)
class EntityLayout:
    """Where the entities lie in an observation: ``landmarks`` then ``agents`` pairs after OWN."""

    landmarks: int
    agents: int
    pool: str = "mean"  # POOLS
    features: str = "position"  # FEATURE_SETS

    @property
    def feature_width(self) -> int:
        return FEATURE_SETS[self.features]

    @property
    def obs_dim(self) -> int:
        return OWN + 2 * (self.landmarks + self.agents)

    def pooled_width(self, h: int) -> int:
        """The width of both sets' pooled features for entity features of width ``h``."""
        return 2 * h * (2 if self.pool == "mean_max" else 1)

    @classmethod
    def of(cls, obs_dim: int, landmarks: int, pool: str = "mean", features: str = "position") -> EntityLayout:
        agents, rest = divmod(obs_dim - OWN - 2 * landmarks, 2)
        if agents < 0 or rest:
            raise ValueError(f"an observation of {obs_dim} values does not hold {landmarks} landmarks' positions")
        check_choices(pool, features)
        return cls(landmarks, agents, pool, features)

    def entities(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """obs (..., D + extra) -> own (..., 4), entities (..., E, feature_width) with their type,
        mask (..., E)."""
        e = self.landmarks + self.agents
        pos = obs[..., OWN : self.obs_dim].reshape(*obs.shape[:-1], e, 2)
        mask = (pos != 0).any(dim=-1)
        kind = torch.zeros(e, 2, dtype=obs.dtype)
        kind[: self.landmarks, 0] = 1.0
        kind[self.landmarks :, 1] = 1.0
        parts = [pos, kind.expand(*pos.shape[:-1], 2)]
        if self.features == "relational":
            parts.append(self._relations(pos, mask))
        return obs[..., :OWN], torch.cat(parts, dim=-1), mask

    def _relations(self, pos: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(..., E, 2), (..., E) -> (..., E, 3): each entity's distance to the agent, to the
        nearest entity in view of the other kind, and whether there is one (else 0, 0)."""
        n_l = self.landmarks
        x, y = pos[..., 0], pos[..., 1]
        m_l, m_a = mask[..., :n_l], mask[..., n_l:]
        # Pairwise distances (..., L, A); a pair with an entity out of view is +inf, so it is never
        # a minimum and passes no gradient. The epsilon keeps the gradient of a zero distance finite.
        # Per coordinate, not a sum over a last axis of 2: the same features bit for bit (their
        # gradients to float rounding), ~2.7x faster on the CPU at N = 24, where these N x L x A
        # pairs per step were half of Tier II's worker forward.
        gx = x[..., :n_l].unsqueeze(-1) - x[..., n_l:].unsqueeze(-2)
        gy = y[..., :n_l].unsqueeze(-1) - y[..., n_l:].unsqueeze(-2)
        dist = torch.sqrt(gx * gx + gy * gy + 1e-12)
        pair = m_l.unsqueeze(-1) & m_a.unsqueeze(-2)
        dist = dist.masked_fill(~pair, float("inf"))
        nearest = torch.cat([dist.amin(dim=-1), dist.amin(dim=-2)], dim=-1)  # (..., E)
        found = torch.isfinite(nearest)
        nearest = torch.where(found, nearest, torch.zeros_like(nearest))
        own = torch.sqrt(x * x + y * y + 1e-12) * mask.to(pos.dtype)
        return torch.stack([own, nearest, found.to(pos.dtype)], dim=-1)

    def pooled(self, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """h (..., E, H), mask (..., E) -> (..., pooled_width(H)): the landmarks in view pooled,
        then the agents: each set's mean (and, with "mean_max", its max beside it; an empty set
        gives zeros, and an entity out of view never wins the max)."""
        m = mask.unsqueeze(-1)
        out = []
        for part in (slice(0, self.landmarks), slice(self.landmarks, None)):
            hp, mp = h[..., part, :], m[..., part, :]
            weight = mp.to(h.dtype)
            out.append((hp * weight).sum(dim=-2) / weight.sum(dim=-2).clamp(min=1.0))
            if self.pool == "mean_max":
                top = hp.masked_fill(~mp, float("-inf")).amax(dim=-2)
                out.append(torch.where(mp.any(dim=-2), top, torch.zeros_like(top)))
        return torch.cat(out, dim=-1)


def _mlp(in_dim: int, hiddens: list[int], out_dim: int | None, activation: Callable[[], nn.Module]) -> nn.Sequential:
    """Linear + ``activation()`` per hidden size, then a Linear to ``out_dim`` (None: no output layer)."""
    layers: list[nn.Module] = []
    for size in hiddens:
        layers += [nn.Linear(in_dim, size), activation()]
        in_dim = size
    if out_dim is not None:
        layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class EntityNet(nn.Module):
    """(..., D [+ extra]) -> (..., out): ``phi`` per entity, masked means, ``rho`` over [own, means, extra]."""

    def __init__(
        self,
        layout: EntityLayout,
        entity_hiddens: list[int],
        hiddens: list[int],
        out: int,
        activation: Callable[[], nn.Module],
        extra: int = 0,
    ) -> None:
        super().__init__()
        if not entity_hiddens:
            raise ValueError("a set encoder needs at least one entity layer (`ddpg.entity_hiddens`)")
        self.layout = layout
        self.phi = _mlp(layout.feature_width, list(entity_hiddens), None, activation)
        self.rho = _mlp(OWN + layout.pooled_width(entity_hiddens[-1]) + extra, list(hiddens), out, activation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        own, entities, mask = self.layout.entities(x)
        pooled = self.layout.pooled(self.phi(entities), mask)
        return self.rho(torch.cat([own, pooled, x[..., self.layout.obs_dim :]], dim=-1))


def stacked_entity_net(layout: EntityLayout, phi_layers: int, layers, x: torch.Tensor, run_mlp) -> torch.Tensor:
    """N ``EntityNet`` of one shape at once: x (N, B, D + extra) -> (N, B, out). ``layers``: the
    stacked (weight, bias) of each Linear, phi's first; ``run_mlp(layers, x, final)``: the
    stacked MLP, ``final`` whether its last layer is an output layer (no activation)."""
    n, b = x.shape[:2]
    own, entities, mask = layout.entities(x)
    e = entities.shape[2]
    h = run_mlp(layers[:phi_layers], entities.reshape(n, b * e, layout.feature_width), False).float()
    pooled = layout.pooled(h.reshape(n, b, e, -1), mask)
    return run_mlp(layers[phi_layers:], torch.cat([own, pooled, x[..., layout.obs_dim :]], dim=-1), True)


__all__ = ["FEATURE_SETS", "POOLS", "EntityLayout", "EntityNet", "check_choices", "stacked_entity_net"]
