"""Several managers over a partition of the workers: what each sees, grants, pays and is paid.

The paper's manager is one omniscient unit granting one option to the whole team. A ``Team``
splits the N workers into M groups (``tier2.groups``), one manager (a *unit*) per group
(design.md §3.2):

* **grant**: unit m's option goes to the workers of its group, so a step's options are one per
  worker, (B, N) (``worker_options``);
* **cost**: each worker pays 1/N of its option's price, so unit m pays ``c(o_m) * |g_m| / N``
  and one unit granting everyone one option pays exactly the paper's ``c(o)``;
* **view** (``tier2.observe``): ``group``, each worker of the group as it would see the world
  unmasked with only its group mates in it (own velocity and position, every landmark, the
  group mates); ``all``, that and the absolute positions of the workers outside the group;
* **reward** (``tier2.manager_reward``): ``team``, every unit gets the team's
  ``-(sum_i regret_i + w * cost)``; ``group``, ``-(sum_{i in g} regret_i + w * cost_g)``.

With one group of all workers every one of these is the single manager's, value for value:
the view is the full observation in its order, the cost share is 1.0 (``tests/tier2/test_teams.py``
holds the single manager's training to bit-identity with it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from rayso.env.config import EnvConfig

OBSERVE = ("group", "all")
MANAGER_REWARD = ("team", "group")
MANAGER_SHARING = ("independent", "shared")


def check_groups(groups: Sequence[Sequence[int]] | None, num_agents: int, key: str = "tier2.groups") -> None:
    """ValueError naming ``key`` unless ``groups`` partitions workers 0..N-1 (None: one group)."""
    if groups is None:
        return
    if len(groups) == 0:
        raise ValueError(f"`{key}` holds no group (leave it null for one manager of all workers)")
    owner: dict[int, int] = {}
    for m, group in enumerate(groups):
        if len(group) == 0:
            raise ValueError(f"`{key}[{m}]` is an empty group")
        for i in group:
            if not 0 <= i < num_agents:
                raise ValueError(
                    f"`{key}[{m}]` names worker {i}, but the world has {num_agents} workers (0..{num_agents - 1})"
                )
            if i in owner:
                where = f"groups {owner[i]} and {m}" if owner[i] != m else f"group {m} twice"
                raise ValueError(f"`{key}` puts worker {i} in {where}")
            owner[i] = m
    missing = [i for i in range(num_agents) if i not in owner]
    if missing:
        raise ValueError(f"`{key}` leaves worker {missing[0]} in no group")


@dataclasses.dataclass(frozen=True, eq=False)
class Team:
    """M units over a partition of the N workers of ``env`` (see the module docstring)."""

    env: EnvConfig
    groups: tuple[tuple[int, ...], ...]
    observe: str = "group"
    reward: str = "team"
    sharing: str = "independent"

    def __post_init__(self) -> None:
        check_groups(self.groups, self.env.num_agents)
        for key, value, known in (
            ("observe", self.observe, OBSERVE),
            ("manager_reward", self.reward, MANAGER_REWARD),
            ("manager_sharing", self.sharing, MANAGER_SHARING),
        ):
            if value not in known:
                raise ValueError(f"`tier2.{key}` = {value!r} must be one of {', '.join(map(repr, known))}")
        n = self.env.num_agents
        unit_of = np.empty(n, dtype=np.int64)
        for m, group in enumerate(self.groups):
            unit_of[list(group)] = m
        object.__setattr__(self, "unit_of", unit_of)  # (N,) each worker's unit
        share = np.array([len(g) / n for g in self.groups])
        object.__setattr__(self, "share", share)  # (M,) each unit's part of a step's price
        views = [self._view_columns(m) for m in range(self.units)]
        object.__setattr__(self, "views", views)  # per unit: columns of the (N * D) full view
        object.__setattr__(self, "view_dims", tuple(len(v) for v in views))

    @classmethod
    def of(cls, env: EnvConfig, run) -> Team:
        """The team of a config's ``tier2`` section (``Tier2RunSettings``)."""
        groups = run.groups if run.groups is not None else (tuple(range(env.num_agents)),)
        return cls(env, tuple(tuple(g) for g in groups), run.observe, run.manager_reward, run.manager_sharing)

    @property
    def units(self) -> int:
        return len(self.groups)

    @property
    def single(self) -> bool:
        """One unit of all workers: the paper's manager."""
        return self.units == 1

    @property
    def obs_dim(self) -> int:
        """The units' common input width: the widest view (narrower ones are zero-padded), plus
        the unit's one-hot index for a shared network."""
        return max(self.view_dims) + (self.units if self.sharing == "shared" else 0)

    def labels(self) -> list[str]:
        """Each unit's group as text, ``0+1``: the ``group`` column of the tidy CSVs."""
        return ["+".join(map(str, g)) for g in self.groups]

    def _view_columns(self, m: int) -> np.ndarray:
        """Columns of the full view (every worker's unmasked D-vector, concatenated) that unit m
        sees. Worker i's D-vector: vel (2), pos (2), L landmarks (2 each), the other workers in
        index order (2 each)."""
        env, group = self.env, self.groups[m]
        D, L = env.obs_dim, env.num_landmarks
        cols: list[int] = []
        for i in group:
            base = i * D
            cols.extend(range(base, base + 4 + 2 * L))  # own vel, pos, every landmark
            for j in group:  # the group mates, in index order
                if j != i:
                    slot = j if j < i else j - 1
                    cols.extend((base + 4 + 2 * L + 2 * slot, base + 4 + 2 * L + 2 * slot + 1))
        if self.observe == "all":  # and where everyone else is
            for j in range(env.num_agents):
                if j not in group:
                    cols.extend((j * D + 2, j * D + 3))
        return np.array(cols, dtype=np.intp)

    def unit_obs(self, full: np.ndarray) -> np.ndarray:
        """(B, N * D) full views -> (B, M, obs_dim) float32: each unit's view, zero-padded, with
        its one-hot index appended for a shared network."""
        B, M = full.shape[0], self.units
        out = np.zeros((B, M, self.obs_dim), dtype=np.float32)
        for m, cols in enumerate(self.views):
            out[:, m, : len(cols)] = full[:, cols]
        if self.sharing == "shared":
            out[:, np.arange(M), max(self.view_dims) + np.arange(M)] = 1.0
        return out

    def worker_options(self, options: np.ndarray) -> np.ndarray:
        """(B, M) unit options -> (B, N) worker options."""
        return np.asarray(options)[:, self.unit_of]

    def unit_costs(self, options: np.ndarray, cost_table: np.ndarray) -> np.ndarray:
        """(B, M) unit options -> (B, M) each unit's unweighted cost, ``c(o_m) * |g_m| / N``;
        ``cost_table`` is (4,), or (B, 4) for worlds priced apart (a bundle's members)."""
        options = np.asarray(options)
        if cost_table.ndim == 1:
            price = cost_table[options]
        else:
            price = np.take_along_axis(cost_table, options, axis=1)
        return price * self.share

    def unit_regret(self, regret: np.ndarray) -> np.ndarray:
        """(B, N) worker regret -> (B, M) each group's summed regret."""
        return np.stack([regret[:, list(g)].sum(axis=1) for g in self.groups], axis=1)

    def unit_rewards(self, regret: np.ndarray, costs: np.ndarray, weight: np.ndarray | float) -> np.ndarray:
        """(B, N) worker regret, (B, M) unit costs, w (B,) or scalar -> (B, M) each unit's reward."""
        w = np.asarray(weight, dtype=np.float64)
        w = w[:, None] if w.ndim == 1 else w
        if self.reward == "group":
            return -(self.unit_regret(regret) + w * costs)
        team = -(regret.sum(axis=1, keepdims=True) + w * costs.sum(axis=1, keepdims=True))
        return np.repeat(team, self.units, axis=1)


SHARED_ID = "shared"  # the module id of a team's one shared network


def unit_id(m: int) -> str:
    """Manager m's name, and its module id when the managers do not share one."""
    return f"manager_{m}"


def module_ids(team: Team) -> list[str]:
    """Each manager's module id in a saved team, in manager order (``shared`` for all with one
    network): the keys of the ``MultiRLModule`` a team's manager is saved as."""
    return [SHARED_ID] * team.units if team.sharing == "shared" else [unit_id(m) for m in range(team.units)]
