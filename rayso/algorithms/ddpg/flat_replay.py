"""Uniform replay of 1-step transitions in flat NumPy ring buffers, one per RLModule.

RLlib's ``(MultiAgent)EpisodeReplayBuffer`` keeps episode objects and slices one out per
sampled transition, and the learner connectors then rebuild the train batch from those slices;
at DDPG's batch of 256 that is most of an update's wall time on the CPU, and eviction of full
episodes grows with the buffer. This buffer flattens every sampled episode (chunk) once, on
insertion, into per-module arrays ``obs, actions, rewards, new_obs, terminateds``; a train
batch is then one fancy-index per column: contiguous arrays, no episode objects at sample time.

Each module samples its own batch (independent indices), as independent learners would.
Transitions of a chunk's last step bootstrap from the chunk's last observation unless the
episode terminated there; truncated games (the SoS time limit) keep bootstrapping.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from typing import Any

import numpy as np
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.core.columns import Columns
from ray.rllib.env.multi_agent_episode import MultiAgentEpisode

from rayso.common.io import atomic_write

_COLUMNS = ("obs", "next_obs", "actions", "rewards", "terminateds")


class _Ring:
    """The transitions of one module: preallocated columns, written round-robin."""

    def __init__(self, capacity: int, obs_shape: tuple, act_shape: tuple, act_dtype):
        self.capacity = capacity
        self.obs = np.empty((capacity, *obs_shape), np.float32)
        self.next_obs = np.empty((capacity, *obs_shape), np.float32)
        self.actions = np.empty((capacity, *act_shape), act_dtype)
        self.rewards = np.empty(capacity, np.float32)
        self.terminateds = np.empty(capacity, np.bool_)
        self.size = self.pos = 0

    def put(self, obs, next_obs, actions, rewards, terminateds) -> None:
        n = len(obs)
        if n > self.capacity:  # keep only the newest `capacity`
            obs, next_obs, actions = obs[-self.capacity :], next_obs[-self.capacity :], actions[-self.capacity :]
            rewards, terminateds, n = rewards[-self.capacity :], terminateds[-self.capacity :], self.capacity
        first = min(n, self.capacity - self.pos)
        for src, dst in ((slice(0, first), slice(self.pos, self.pos + first)), (slice(first, n), slice(0, n - first))):
            if src.stop > src.start:
                self.obs[dst], self.next_obs[dst], self.actions[dst] = obs[src], next_obs[src], actions[src]
                self.rewards[dst], self.terminateds[dst] = rewards[src], terminateds[src]
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)


class FlatTransitionReplay:
    """``add_episodes(episodes)``, then ``sample(batch_size) -> {module_id: columns}``."""

    def __init__(self, capacity: int, seed: int | None = 0):
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.rings: dict[str, _Ring] = {}
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return sum(r.size for r in self.rings.values())

    def sizes(self) -> dict[str, int]:
        return {mid: r.size for mid, r in self.rings.items()}

    def _add_single(self, mid: str, sa) -> int:
        obs = np.asarray(sa.get_observations(), np.float32)
        actions = np.asarray(sa.get_actions())
        T = len(actions)
        if T == 0:
            return 0
        obs = obs.reshape(T + 1, -1) if obs.ndim == 1 else obs
        rewards = np.asarray(sa.get_rewards(), np.float32)
        terminateds = np.zeros(T, np.bool_)
        terminateds[-1] = bool(sa.is_terminated)
        ring = self.rings.get(mid)
        if ring is None:
            ring = self.rings[mid] = _Ring(self.capacity, obs.shape[1:], actions.shape[1:], actions.dtype)
        ring.put(obs[:T], obs[1:], actions, rewards, terminateds)
        return T

    def add_episodes(self, episodes: Iterable[Any]) -> int:
        """Flatten (Multi|Single)AgentEpisodes (chunks) in; returns the transitions added."""
        added = 0
        for ep in episodes:
            if isinstance(ep, MultiAgentEpisode):
                for aid, sa in ep.agent_episodes.items():
                    added += self._add_single(ep.module_for(aid), sa)
            else:
                added += self._add_single(DEFAULT_MODULE_ID, ep)
        return added

    def ready(self, batch_size: int) -> bool:
        """Every module holds at least one full batch."""
        return bool(self.rings) and all(r.size >= batch_size for r in self.rings.values())

    def sample(self, batch_size: int, joint: bool = False) -> dict[str, dict[str, np.ndarray]]:
        """A batch per module: independent rows, or with ``joint`` the same rows for every
        module, i.e. the same (game, step) for all agents (the rings fill in lockstep, since
        every agent acts at every step), as a centralised critic needs."""
        out = {}
        if joint:
            shapes = {(r.size, r.pos) for r in self.rings.values()}
            if len(shapes) != 1:
                raise ValueError(f"joint replay rows need rings filled in lockstep, got (size, pos) {sorted(shapes)}")
            rows = self.rng.integers(0, next(iter(self.rings.values())).size, batch_size)
        for mid, r in self.rings.items():
            i = rows if joint else self.rng.integers(0, r.size, batch_size)
            out[mid] = {
                Columns.OBS: r.obs[i],
                Columns.ACTIONS: r.actions[i],
                Columns.REWARDS: r.rewards[i],
                Columns.NEXT_OBS: r.next_obs[i],
                Columns.TERMINATEDS: r.terminateds[i],
            }
        return out

    # -- checkpoints -------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Every ring's filled rows, write position and the sampling stream, as one ``.npz``
        (so a resumed run replays what the killed one would have)."""
        meta = {
            "capacity": self.capacity,
            "rng": self.rng.bit_generator.state,
            "rings": [[mid, r.pos, r.size] for mid, r in self.rings.items()],
        }
        arrays = {
            f"r{k}_{col}": getattr(r, col)[: r.size] for k, r in enumerate(self.rings.values()) for col in _COLUMNS
        }
        atomic_write(path, lambda tmp: np.savez(tmp, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8), **arrays))

    def load(self, path: str | os.PathLike) -> None:
        """Replace the contents with a ``save``d buffer of the same capacity."""
        with np.load(path) as z:
            meta = json.loads(z["meta"].tobytes().decode())
            if meta["capacity"] != self.capacity:
                raise ValueError(
                    f"`{path}`: a replay of capacity {meta['capacity']}, this run's is {self.capacity} "
                    "(ddpg.buffer_size changed since the checkpoint)"
                )
            rings = {}
            for k, (mid, pos, size) in enumerate(meta["rings"]):
                cols = {col: z[f"r{k}_{col}"] for col in _COLUMNS}
                ring = _Ring(self.capacity, cols["obs"].shape[1:], cols["actions"].shape[1:], cols["actions"].dtype)
                for col in _COLUMNS:
                    getattr(ring, col)[:size] = cols[col]
                ring.pos, ring.size = pos, size
                rings[mid] = ring
        self.rings = rings
        self.rng.bit_generator.state = meta["rng"]
