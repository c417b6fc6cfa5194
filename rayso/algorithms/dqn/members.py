"""How a Tier II run's modules map to its members and their units, and what a round of their
games hands the replays.

A run trains K members (grid settings); a member is a manager of M units (``tier2.groups``,
M = 1 the paper's manager) with one Q module per unit, or one ``shared`` module fed every
unit's view. The run's modules are listed member-major (``StackPlan.module_ids``): the runner
stacks them in that order for its forward, the learner for its update, and the replays
(one per unit, each with its own seed) feed them in that order.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rayso.algorithms.dqn.replay import TransitionReplay

PLAN_KEY = "tier2_plan"  # a run's StackPlan (as a dict) in its env config


def unit_seed(seed: int, m: int) -> int:
    """The exploration and replay seed of unit m of a member seeded ``seed``: the member's own
    for unit 0 (so a single manager draws what it always drew), a disjoint stream's for the others."""
    return int(seed) if m == 0 else int(np.random.SeedSequence([int(seed), m]).generate_state(1)[0])


@dataclasses.dataclass(frozen=True)
class StackPlan:
    """How a run's modules map to members and units: ``module_ids`` member-major (K * nets),
    ``units`` M per member, ``shared`` (one network per member fed all M views), ``seeds`` each
    member's ``tier2.seed``, ``team_reward`` (a unit's return is the team's, not summed),
    ``reward_scale`` what the replays store per unit of reward (``dqn.reward_scale``: 1 / N per
    worker; the returns reported stay in the score's units)."""

    module_ids: tuple[str, ...]
    members: int
    units: int
    shared: bool
    seeds: tuple[int, ...]
    team_reward: bool
    reward_scale: float = 1.0

    @classmethod
    def from_dict(cls, data) -> StackPlan:
        return cls(**{**data, "module_ids": tuple(data["module_ids"]), "seeds": tuple(data["seeds"])})

    @property
    def nets(self) -> int:
        return 1 if self.shared else self.units

    def member_modules(self, k: int) -> tuple[str, ...]:
        return self.module_ids[k * self.nets : (k + 1) * self.nets]


@dataclasses.dataclass
class Rollout:
    """A round of whole games of every world: obs (T+1, K*E, M, width), actions (T, K*E, M),
    rewards (T, K*E, M), worlds member-major."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray

    @property
    def env_steps(self) -> int:
        return self.actions.shape[0] * self.actions.shape[1]


class MemberReplays:
    """One ``TransitionReplay`` per unit (K * M, member-major), each seeded ``unit_seed`` and
    taking chunks of at least ``chunk_len`` steps (a round's whole games), and the stacked batch
    of a run's update: ``batch_size`` transitions per module from its unit's replay, or, for a
    shared network, drawn evenly from its member's M units' replays."""

    def __init__(self, plan: StackPlan, capacity: int, width: int, n_step: int, gamma: float, chunk_len: int = 1):
        self.plan = plan
        seeds = [unit_seed(s, m) for s in plan.seeds for m in range(plan.units)]  # (K * M,)
        self.replays = [TransitionReplay(capacity, width, n_step, gamma, s, chunk_len) for s in seeds]

    def add(self, rollout: Rollout) -> None:
        """Each world's games into its units' replays."""
        ob, ac, rw = rollout.obs, rollout.actions, rollout.rewards  # (T+1, K*E, M, width), (T, K*E, M) x2
        if self.plan.reward_scale != 1.0:
            rw = rw * self.plan.reward_scale
        M, E = self.plan.units, ac.shape[1] // self.plan.members
        for i in range(ac.shape[1]):
            for m in range(M):
                self.replays[(i // E) * M + m].add_chunk(ob[:, i, m], ac[:, i, m], rw[:, i, m], terminated=False)

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        """Columns with a leading module axis in ``plan.module_ids`` order: obs (K*nets, B, width), ..."""
        p = self.plan
        if p.shared:
            M = p.units
            shares = [batch_size // M + (m < batch_size % M) for m in range(M)]
            parts = [[self.replays[k * M + m].sample(shares[m]) for m in range(M)] for k in range(p.members)]
            batches = [{key: np.concatenate([b[key] for b in ps]) for key in ps[0]} for ps in parts]
        else:
            batches = [rp.sample(batch_size) for rp in self.replays]
        return {key: np.stack([b[key] for b in batches]) for key in batches[0]}
