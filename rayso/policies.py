"""Scripted worker policies: the reference (the ceiling to aim at) and the floor of Tier I reports.

Both act on FULL (unmasked) observations (B, N, D), batch-first, as ``SoSVectorEnv`` returns them
in ``info["full_obs"]`` / ``full_obs()``: a learned worker sees only its masked observation, so
``reference_actions`` is an omniscient, coordinated upper reference, not a fair opponent.

* ``reference_actions``: landmarks are shared out by an optimal assignment (minimum total
  distance, per world) and each agent steers to its landmark with a proportional-derivative law
  that brakes before it arrives. With N > L the agents left over head for their nearest landmark.
* ``random_actions``: uniform in [-1, 1]^2, the floor.
"""

from __future__ import annotations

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
    rel = full_obs[..., 4:4 + 2 * l].reshape(b, n, l, 2)  # (B, N, L, 2) landmark - own pos
    dist = np.sqrt((rel * rel).sum(axis=-1))  # (B, N, L)
    target = dist.argmin(axis=-1)  # agents left unassigned when N > L keep their nearest
    for w in range(b):  # scipy solves one world at a time
        rows, cols = linear_sum_assignment(dist[w])
        target[w, rows] = cols
    return target


def reference_actions(
    full_obs: np.ndarray, config: EnvConfig, k_p: float = K_P, k_d: float = K_D
) -> np.ndarray:
    """(B, N, 2) reference actions from full observations (B, N, D)."""
    b, n, _ = full_obs.shape
    l = config.num_landmarks
    target = assign_landmarks(full_obs, config)
    rel = full_obs[..., 4:4 + 2 * l].reshape(b, n, l, 2)
    to_target = np.take_along_axis(rel, target[:, :, None, None], axis=2)[:, :, 0]  # (B, N, 2)
    vel = full_obs[..., 0:2]
    return np.clip(k_p * to_target - k_d * vel, -1.0, 1.0)


def random_actions(rng: np.random.Generator, num_worlds: int, num_agents: int) -> np.ndarray:
    """(B, N, 2) actions uniform in [-1, 1]."""
    return rng.uniform(-1.0, 1.0, size=(num_worlds, num_agents, 2))
