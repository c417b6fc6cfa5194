"""Uniform replay of n-step transitions in flat NumPy ring buffers, for the Tier II DQN."""

from __future__ import annotations

import numpy as np


# -- the algorithm: RLlib's DQN with a flat transition replay -----------------------------------
class TransitionReplay:
    """Uniform replay of n-step transitions in flat NumPy arrays (a ring buffer).

    RLlib's ``EpisodeReplayBuffer`` samples one episode slice per transition and its learner
    connectors rebuild the batch from those episodes: ~0.5 ms per sampled transition here, 90 %
    of DQN's time. This buffer flattens each sampled episode chunk once, on insertion, and a
    batch is then a single fancy-index. n-step returns are cut at chunk ends (the bootstrap is
    the chunk's last observation, so they stay correct, only shorter)."""

    def __init__(self, capacity: int, obs_dim: int, n_step: int, gamma: float, seed: int):
        self.capacity, self.n_step, self.gamma = capacity, n_step, gamma
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)  # discounted n-step return
        self.terminateds = np.zeros(capacity, bool)
        self.steps = np.zeros(capacity, np.float32)  # n actually used (gamma ** n bootstraps)
        self.size = self.pos = 0
        self.rng = np.random.default_rng(seed)

    def add_chunk(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminated: bool) -> None:
        """One episode chunk: obs (T+1, K), actions (T,), rewards (T,)."""
        T, n = len(actions), self.n_step
        if T == 0:
            return
        idx = np.arange(T)
        end = np.minimum(idx + n, T)  # (T,) index of the bootstrap observation
        ret = np.zeros(T)
        for k in range(n):  # n-step discounted return, cut at the chunk's end
            valid = idx + k < T
            ret[valid] += self.gamma**k * rewards[(idx + k)[valid]]
        self._put(obs[:T], obs[end], actions, ret, terminated & (end == T), end - idx)

    def _put(self, obs, next_obs, actions, rewards, terminateds, steps) -> None:
        for lo in range(0, len(obs), self.capacity):  # chunks longer than the buffer wrap
            m = min(len(obs) - lo, self.capacity)
            where = (self.pos + np.arange(m)) % self.capacity
            sl = slice(lo, lo + m)
            self.obs[where], self.next_obs[where] = obs[sl], next_obs[sl]
            self.actions[where], self.rewards[where] = actions[sl], rewards[sl]
            self.terminateds[where], self.steps[where] = terminateds[sl], steps[sl]
            self.pos = (self.pos + m) % self.capacity
            self.size = min(self.size + m, self.capacity)

    def add_episodes(self, episodes) -> int:
        added = 0
        for ep in episodes:
            actions = np.asarray(ep.get_actions(), dtype=np.int64)
            self.add_chunk(
                np.asarray(ep.get_observations(), dtype=np.float32),
                actions,
                np.asarray(ep.get_rewards(), dtype=np.float64),
                bool(ep.is_terminated),
            )
            added += len(actions)
        return added

    ARRAYS = ("obs", "next_obs", "actions", "rewards", "terminateds", "steps")

    def get_state(self, copy: bool = True) -> dict:
        """What a checkpoint needs: the filled rows only (until the ring wraps they are rows
        0 .. size - 1), the ring's position and the sampler's state. ``copy=False``: views of
        the buffer's rows, for a caller that writes them out before the buffer changes (a
        replay at N = 24 holds about a gigabyte)."""
        rows = {k: getattr(self, k)[: self.size] for k in self.ARRAYS}
        arrays = {k: v.copy() for k, v in rows.items()} if copy else rows
        return {"arrays": arrays, "size": self.size, "pos": self.pos, "rng": self.rng.bit_generator.state}

    def set_state(self, state: dict) -> None:
        for k, rows in state["arrays"].items():
            getattr(self, k)[: len(rows)] = rows
        self.size, self.pos = int(state["size"]), int(state["pos"])
        self.rng.bit_generator.state = state["rng"]

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        i = self.rng.integers(0, self.size, batch_size)
        return {
            "obs": self.obs[i],
            "new_obs": self.next_obs[i],
            "actions": self.actions[i],
            "rewards": self.rewards[i],
            "terminateds": self.terminateds[i],
            "n_step": self.steps[i],
            "weights": np.ones(batch_size, np.float32),
        }
