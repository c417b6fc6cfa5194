"""Scripted workers: fixed policies on each worker's masked observation, obs (B, N, D) -> actions
(B, N, 2), used wherever frozen learned workers are (Tier II's worlds, the Tier I table).

A Tier I folder may name one instead of holding trained modules (``tier1.mode: coordinated`` or
``greedy``, design.md §7): its ``workers.json`` carries ``"script"`` and no modules, and
``load_workers`` returns the script. A study over it measures the manager alone, over workers
whose use of the resources is known.
"""

from __future__ import annotations

import numpy as np

from rayso.env.config import EnvConfig
from rayso.env.policies import masked_coordination_actions

GREEDY = "greedy"  # scripted masked-observation workers (resource-sensitive, no training needed)
COORDINATED = "coordinated"  # scripted masked coordinating workers (design.md §7; rayso/env/policies.py)
SCRIPTED = (GREEDY, COORDINATED)


def workers_name(mode: str) -> str:
    """How tables name the workers of a Tier I mode: ``learned``, or ``scripted (coordinated)``."""
    return f"scripted ({mode})" if mode in SCRIPTED else "learned"


class GreedyWorkers:
    """Scripted workers on their MASKED observation: each steers (PD law) to the nearest landmark
    it can see, or toward the centre while it sees none. Vision and communication change what
    they see, so unlike untrained actors they make the manager's choice matter; a stand-in for
    trained workers in tests and smoke runs."""

    K_P, K_D = 4.0, 1.0

    def __init__(self, env: EnvConfig):
        self.env = env

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        L = self.env.num_landmarks
        vel, pos = obs[..., 0:2], obs[..., 2:4]
        rel = obs[..., 4 : 4 + 2 * L].reshape(*obs.shape[:2], L, 2)  # (B, N, D) -> (B, N, L, 2)
        dist = np.linalg.norm(rel, axis=-1)
        dist[(rel == 0).all(axis=-1)] = np.inf  # masked landmark: zeros
        near = dist.argmin(axis=-1)  # (B, N)
        target = np.take_along_axis(rel, near[..., None, None], axis=2)[..., 0, :]
        seen = np.isfinite(dist.min(axis=-1))[..., None]
        target = np.where(seen, target, -pos)
        return np.clip(self.K_P * target - self.K_D * vel, -1.0, 1.0).astype(np.float32)


class CoordinatedWorkers:
    """Scripted workers on their MASKED observation that coordinate (design.md §7): each solves the
    landmark assignment among itself and the agents it sees over the landmarks it sees, and steers
    (PD law) to its own landmark, or toward the centre while it sees none. The fair ceiling of a
    learned worker: what vision and communication are worth to a worker that uses them."""

    def __init__(self, env: EnvConfig):
        self.env = env

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return masked_coordination_actions(obs, self.env).astype(np.float32)


def scripted_workers(name: str, env: EnvConfig) -> GreedyWorkers | CoordinatedWorkers:
    """The scripted workers called ``name`` (one of ``SCRIPTED``) in ``env``."""
    if name == GREEDY:
        return GreedyWorkers(env)
    if name == COORDINATED:
        return CoordinatedWorkers(env)
    raise ValueError(f"unknown scripted workers `{name}` (known: {', '.join(SCRIPTED)})")
