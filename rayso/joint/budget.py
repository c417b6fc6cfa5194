"""The joint run's budget: the two-tier study's games and gradient updates, in one run.

A two-tier study trains its workers for G1 games (Tier I), then its manager for G2 games over
them frozen (Tier II); each engine counts its own games and updates in rounds of whole games
(``tier1_counts``, ``tier2_counts``: the engines' own rules, which the tests check against the
engines). The joint run plays G1 + G2 games (rounded up to whole Tier I iterations), in which
both learn, and gives each learner exactly its two-tier number of updates: spread evenly over
the joint rounds from its learning start on (``Schedule``). Every schedule counted in steps
(learning starts, warm-up, the exploration decay, the replay's capacity, the manager's target
copies) is its two-tier value stretched by the joint run's length over its tier's, so each
learner explores over the same fraction of its run, replays from the same fraction of it, and
copies its target after as many updates.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from rayso.tier1.config import Tier1Config
from rayso.tier1.train import ROUNDS_PER_ITERATION
from rayso.tier2.config import Tier2Config
from rayso.tier2.train import GAMES_PER_ITERATION


@dataclass(frozen=True)
class Counts:
    """Games played and gradient updates made by one engine's run."""

    games: int
    updates: int


def _rr_weights(updates_per_round: float) -> tuple[int, int]:
    """RLlib's ``calculate_rr_weights`` for one sampling round: (rounds sampled, updates) per
    training step."""
    if updates_per_round < 1:
        return int(round(1 / updates_per_round)), 1
    return 1, int(round(updates_per_round))


def tier1_counts(t1: Tier1Config) -> Counts:
    """Tier I's games and each worker's updates (``rayso.tier1.train``, ``DDPG``'s flat step): rounds
    of ``num_envs`` games, ``ROUNDS_PER_ITERATION`` per iteration until the budget is reached,
    RLlib's update ratio per training step once the replay holds ``max(batch, learning_starts)``."""
    r = t1.tier1.num_envs * t1.env.max_steps  # env steps per round
    store, train = _rr_weights(t1.ddpg.updates_per_step * r)
    per_iteration = math.ceil(ROUNDS_PER_ITERATION / store) * store
    rounds = math.ceil(t1.tier1.games * t1.env.max_steps / (per_iteration * r)) * per_iteration
    start = max(t1.ddpg.batch_size, t1.ddpg.learning_starts)
    learning = sum(1 for s in range(1, rounds // store + 1) if s * store * r >= start)
    return Counts(rounds * t1.tier1.num_envs, learning * train)


def tier2_counts(t2: Tier2Config) -> Counts:
    """Tier II's games and updates of one member (``ManagerDQN``): rounds of ``num_envs`` games,
    iterations of ``GAMES_PER_ITERATION`` games until the budget is reached, a running credit of
    ``training_intensity`` transitions per sampled one from ``learning_starts`` on."""
    d, e, T = t2.dqn, t2.tier2.num_envs, t2.env.max_steps
    r = e * T
    per_iteration = math.ceil(GAMES_PER_ITERATION * T / r)
    rounds = math.ceil(t2.tier2.games * T / (per_iteration * r)) * per_iteration
    credit, updates = 0.0, 0
    for s in range(1, rounds + 1):
        if s * r >= d.learning_starts:
            credit += d.training_intensity * r / d.batch_size
            n = int(credit)
            credit -= n
            updates += n
    return Counts(rounds * e, updates)


@dataclass(frozen=True)
class Schedule:
    """A learner's updates in the joint run: ``updates`` spread evenly over rounds ``first`` to
    ``last`` (1-based, inclusive)."""

    first: int
    last: int
    updates: int

    def at(self, round_: int) -> int:
        """The updates of round ``round_``."""
        if not self.first <= round_ <= self.last:
            return 0
        k, n = round_ - self.first + 1, self.last - self.first + 1
        return self.updates * k // n - self.updates * (k - 1) // n


@dataclass(frozen=True)
class JointBudget:
    """The joint run's games and rounds, each learner's schedule, and the two-tier counts."""

    games: int
    rounds: int
    workers: Schedule
    manager: Schedule
    tier1: Counts
    tier2: Counts

    def record(self) -> dict:
        """As the joint manager's ``tier2.json`` records it."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> JointBudget:
        return cls(
            data["games"], data["rounds"], Schedule(**data["workers"]), Schedule(**data["manager"]),
            Counts(**data["tier1"]), Counts(**data["tier2"]),
        )  # fmt: skip


def joint_configs(t1: Tier1Config, t2: Tier2Config) -> tuple[Tier1Config, Tier2Config, JointBudget]:
    """The joint run's Tier I and Tier II configs and its budget, from the two-tier study's
    ``t1`` (``tier1.mode: joint``) and ``t2`` (the manager's recipe and its setting: w, costs).
    The world is ``t1``'s with ``t2``'s costs and weight, which only the manager pays."""
    if t1.tier1.mode != "joint":
        raise ValueError(f"`tier1.mode` = {t1.tier1.mode!r}: a joint run needs tier1.mode joint")
    c1, c2 = tier1_counts(t1), tier2_counts(t2)
    b, T = t1.tier1.num_envs, t1.env.max_steps
    per_iteration = ROUNDS_PER_ITERATION * b  # games per Tier I iteration
    games = math.ceil((c1.games + c2.games) / per_iteration) * per_iteration
    rounds, r = games // b, b * T
    s1, s2 = games / c1.games, games / c2.games  # each tier's stretch
    d, q = t1.ddpg, t2.dqn
    starts1 = round(d.learning_starts * s1)
    starts2 = round(q.learning_starts * s2)
    workers = Schedule(math.ceil(max(d.batch_size, starts1) / r), rounds, c1.updates)
    manager = Schedule(max(1, math.ceil(starts2 / r)), rounds, c2.updates)
    # The workers' RLlib ratio only has to sample one round per training step (the schedule
    # counts the updates): about the schedule's mean updates per round.
    per_step = max(c1.updates / (workers.last - workers.first + 1), 1) / r
    ddpg = dataclasses.replace(
        d,
        updates_per_step=per_step,
        learning_starts=starts1,
        buffer_size=round(d.buffer_size * s1),
        initial_random_steps=round(d.initial_random_steps * s1),
        exploration_noise_steps=round(d.exploration_noise_steps * s1),
    )
    env = dataclasses.replace(t1.env, weight=t2.env.weight, vision_cost=t2.env.vision_cost, comm_cost=t2.env.comm_cost)
    j1 = dataclasses.replace(t1, env=env, ddpg=ddpg, tier1=dataclasses.replace(t1.tier1, games=games))
    dqn = dataclasses.replace(
        q,
        learning_starts=starts2,
        buffer_size=round(q.buffer_size * s2),
        epsilon_games=round(q.epsilon_games * s2),
        target_update_steps=round(q.target_update_steps * s2),  # the same updates between target copies
    )
    j2 = dataclasses.replace(t2, dqn=dqn, tier2=dataclasses.replace(t2.tier2, games=games, num_envs=b))
    return j1, j2, JointBudget(games, rounds, workers, manager, c1, c2)
