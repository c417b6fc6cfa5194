"""Scripted worker policies: the reference (the ceiling to aim at) and the floor of Tier I reports.

Both act on FULL (unmasked) observations (B, N, D), batch-first, as ``SoSVectorEnv`` returns them
in ``info["full_obs"]`` / ``full_obs()``: a learned worker sees only its masked observation, so
``reference_actions`` is an omniscient, coordinated upper reference, not a fair opponent.

* ``reference_actions``: landmarks are shared out by an optimal assignment (minimum total
  distance, per world) and each agent steers to its landmark with a proportional-derivative law
  that brakes before it arrives. With N > L the agents left over head for their nearest landmark.
* ``random_actions``: uniform in [-1, 1]^2, the floor.
* ``masked_coordination_actions`` (design.md §7) acts on the MASKED observation only: each agent
  solves the assignment among itself and the agents it sees over the landmarks it sees. It is the
  fair ceiling for learned workers and shows what each resource is worth to a worker that uses it.
"""

from __future__ import annotations

from itertools import permutations

import numpy as np
from scipy.optimize import linear_sum_assignment

from rayso.env.config import EnvConfig

# PD gains from a grid search on 500 N = L = 3 worlds (seeds 0..499), minimising the mean
# regret per agent-step over 50 steps: 0.12 at (4, 1), against 0.88 for random actions; the
# optimum is flat for k_p / k_d near 4. The velocity update is v' = 0.75 v + 0.5 a (force 5 a,
# dt 0.1, damping 0.25), so the derivative term only has to brake the last stretch. What regret
# remains at the end is mostly collisions between agents whose landmarks lie within 0.3.
K_P = 4.0
K_D = 1.0


def assign_landmarks(full_obs: np.ndarray, config: EnvConfig) -> np.ndarray:
    """(B, N) landmark index per agent: optimal assignment of min(N, L) pairs, rest nearest."""
    b, n, _ = full_obs.shape
    l = config.num_landmarks
    rel = full_obs[..., 4 : 4 + 2 * l].reshape(b, n, l, 2)  # (B, N, L, 2) landmark - own pos
    dist = np.sqrt((rel * rel).sum(axis=-1))  # (B, N, L)
    target = dist.argmin(axis=-1)  # agents left unassigned when N > L keep their nearest
    for w in range(b):  # scipy solves one world at a time
        rows, cols = linear_sum_assignment(dist[w])
        target[w, rows] = cols
    return target


def reference_actions(full_obs: np.ndarray, config: EnvConfig, k_p: float = K_P, k_d: float = K_D) -> np.ndarray:
    """(B, N, 2) reference actions from full observations (B, N, D)."""
    b, n, _ = full_obs.shape
    l = config.num_landmarks
    target = assign_landmarks(full_obs, config)
    rel = full_obs[..., 4 : 4 + 2 * l].reshape(b, n, l, 2)
    to_target = np.take_along_axis(rel, target[:, :, None, None], axis=2)[:, :, 0]  # (B, N, 2)
    vel = full_obs[..., 0:2]
    return np.clip(k_p * to_target - k_d * vel, -1.0, 1.0)


def random_actions(rng: np.random.Generator, num_worlds: int, num_agents: int) -> np.ndarray:
    """(B, N, 2) actions uniform in [-1, 1]."""
    return rng.uniform(-1.0, 1.0, size=(num_worlds, num_agents, 2))


# -- the masked coordinating worker (design.md §7) ------------------------------------------------
def _permutations(p: int) -> np.ndarray:
    """(p!, p) every permutation of range(p)."""
    return np.array(list(permutations(range(p))), dtype=np.intp)


_BIG = 1e6  # cost of pairing a seen agent with an unseen landmark (a padded column)


def masked_coordination_targets(obs: np.ndarray, config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per agent, from its MASKED observation (B, N, D) only: (B, N, 2) target relative to itself
    and (B, N) whether it has one.

    Agent i solves the landmark assignment (minimum total distance) among itself and the agents
    it sees, over the landmarks it sees, and takes its own landmark. If the agents it sees
    outnumber those landmarks and i is left out, it takes its nearest seen landmark; with no
    landmark seen it has no target (the caller heads for the centre). A masked entity is a zero
    relative position (``SoSCore.observe``). Brute force over permutations of P = max(N, L)
    padded slots (P! <= 720 for P <= 6), vectorised over worlds and agents; scipy beyond.
    """
    b, n, _ = obs.shape
    l = config.num_landmarks
    lm = obs[..., 4 : 4 + 2 * l].reshape(b, n, l, 2)  # (B, N, L, 2) landmark - own pos
    others = obs[..., 4 + 2 * l : 4 + 2 * (l + n - 1)].reshape(b, n, n - 1, 2)  # other - own pos
    lm_seen = (lm != 0).any(axis=-1)  # (B, N, L)
    ag_seen = (others != 0).any(axis=-1)  # (B, N, N-1)
    # Rows: self (at the origin of its own frame), then the others it may see.
    agents = np.concatenate([np.zeros((b, n, 1, 2)), others], axis=2)  # (B, N, N, 2)
    a_seen = np.concatenate([np.ones((b, n, 1), bool), ag_seen], axis=2)  # (B, N, N)
    cost = np.linalg.norm(agents[:, :, :, None, :] - lm[:, :, None, :, :], axis=-1)  # (B, N, N, L)
    cost = np.where(lm_seen[:, :, None, :], cost, _BIG)  # unseen landmark: avoided
    cost = np.where(a_seen[..., None], cost, 0.0)  # unseen agent: indifferent, takes what is left
    p = max(n, l)
    padded = np.zeros((b, n, p, p))
    padded[:, :, :n, :l] = cost
    # A seen agent left without a landmark (padded column) costs as much as an unseen one.
    padded[:, :, :n, l:] = np.where(a_seen[..., None], _BIG, 0.0)
    if p <= 6:
        perms = _permutations(p)  # (P!, P): row r -> column perms[:, r]
        total = padded[:, :, np.arange(p)[None, :], perms].sum(axis=-1)  # (B, N, P!)
        mine = perms[total.argmin(axis=-1), 0]  # (B, N): the column of row 0 (self)
    else:
        mine = np.empty((b, n), dtype=np.intp)
        for w in range(b):
            for i in range(n):
                rows, cols = linear_sum_assignment(padded[w, i])
                mine[w, i] = cols[rows == 0][0]
    dist = np.where(lm_seen, np.linalg.norm(lm, axis=-1), np.inf)  # (B, N, L)
    near = dist.argmin(axis=-1)
    col = np.minimum(mine, l - 1)
    own_ok = (mine < l) & np.take_along_axis(lm_seen, col[..., None], axis=2)[..., 0]
    target_idx = np.where(own_ok, col, near)
    target = np.take_along_axis(lm, target_idx[..., None, None], axis=2)[:, :, 0]  # (B, N, 2)
    return target, lm_seen.any(axis=-1)


def masked_coordination_actions(obs: np.ndarray, config: EnvConfig, k_p: float = K_P, k_d: float = K_D) -> np.ndarray:
    """(B, N, 2) actions of the masked coordinating worker from masked observations (B, N, D):
    the same PD law as ``reference_actions``; toward the centre while no landmark is seen."""
    target, has = masked_coordination_targets(obs, config)
    vel, pos = obs[..., 0:2], obs[..., 2:4]
    target = np.where(has[..., None], target, -pos)
    return np.clip(k_p * target - k_d * vel, -1.0, 1.0)
