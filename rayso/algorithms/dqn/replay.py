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
    the chunk's last observation, so they stay correct, only shorter).

    Each observation is stored once: a chunk's T + 1 observations go into a ring of frames, and
    transition j keeps the frame of its observation (``frame_of``); its bootstrap observation is
    ``steps[j]`` frames on, in the same chunk. While j is among the last ``capacity``
    transitions, the frames written since its own are at most those of these transitions, its
    chunk's last frame, and one more per later chunk: with chunks of at least ``chunk_len`` steps
    (Tier II adds whole games) a ring of ``capacity + (capacity - 1) // chunk_len + 1`` frames
    never overwrites a live transition's, about half of an observation and a next observation
    per transition."""

    def __init__(self, capacity: int, obs_dim: int, n_step: int, gamma: float, seed: int, chunk_len: int = 1):
        if chunk_len < 1:
            raise ValueError(f"`chunk_len` = {chunk_len} must be >= 1")
        self.capacity, self.n_step, self.gamma, self.chunk_len = capacity, n_step, gamma, chunk_len
        self.frames = np.zeros((capacity + (capacity - 1) // chunk_len + 1, obs_dim), np.float32)
        self.frame_of = np.zeros(capacity, np.int64)  # the frame of each transition's observation
        self.actions = np.zeros(capacity, np.int64)
        self.rewards = np.zeros(capacity, np.float32)  # discounted n-step return
        self.terminateds = np.zeros(capacity, bool)
        self.steps = np.zeros(capacity, np.float32)  # n actually used (gamma ** n bootstraps)
        self.size = self.pos = 0
        self.frames_size = self.frame_pos = 0
        self.rng = np.random.default_rng(seed)

    @property
    def obs(self) -> np.ndarray:
        """(capacity, obs_dim): each transition's observation (a copy)."""
        return self.frames[self.frame_of]

    @property
    def next_obs(self) -> np.ndarray:
        """(capacity, obs_dim): each transition's bootstrap observation (a copy)."""
        return self.frames[(self.frame_of + self.steps.astype(np.int64)) % len(self.frames)]

    def add_chunk(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminated: bool) -> None:
        """One episode chunk: obs (T+1, K), actions (T,), rewards (T,), T >= ``chunk_len``."""
        T, n = len(actions), self.n_step
        if T == 0:
            return
        if T < self.chunk_len:
            raise ValueError(f"a chunk of {T} steps is shorter than this replay's `chunk_len` = {self.chunk_len}")
        idx = np.arange(T)
        end = np.minimum(idx + n, T)  # (T,) index of the bootstrap observation
        ret = np.zeros(T)
        for k in range(n):  # n-step discounted return, cut at the chunk's end
            valid = idx + k < T
            ret[valid] += self.gamma**k * rewards[(idx + k)[valid]]
        F = len(self.frames)
        first = max(0, T + 1 - F)  # a chunk longer than the ring keeps its last F frames
        frames = (self.frame_pos + np.arange(T + 1)) % F  # where each of the chunk's frames goes
        self.frames[frames[first:]] = obs[first : T + 1]
        self.frame_pos = (self.frame_pos + T + 1) % F
        self.frames_size = min(self.frames_size + T + 1, F)
        self._put(frames[:T], actions, ret, terminated & (end == T), end - idx)

    def _put(self, frame_of, actions, rewards, terminateds, steps) -> None:
        for lo in range(0, len(frame_of), self.capacity):  # chunks longer than the buffer wrap
            m = min(len(frame_of) - lo, self.capacity)
            where = (self.pos + np.arange(m)) % self.capacity
            sl = slice(lo, lo + m)
            self.frame_of[where], self.actions[where], self.rewards[where] = frame_of[sl], actions[sl], rewards[sl]
            self.terminateds[where], self.steps[where] = terminateds[sl], steps[sl]
            self.pos = (self.pos + m) % self.capacity
            self.size = min(self.size + m, self.capacity)

    ARRAYS = ("frame_of", "actions", "rewards", "terminateds", "steps")  # one row per transition

    def get_state(self, copy: bool = True) -> dict:
        """What a checkpoint needs: the filled rows only (until a ring wraps they are its rows
        0 .. size - 1), the frames, the rings' positions and the sampler's state. ``copy=False``:
        views of the buffer's rows, for a caller that writes them out before the buffer changes (a
        replay at N = 24 holds about half a gigabyte)."""
        rows = {k: getattr(self, k)[: self.size] for k in self.ARRAYS}
        rows["frames"] = self.frames[: self.frames_size]
        arrays = {k: v.copy() for k, v in rows.items()} if copy else rows
        return {
            "arrays": arrays,
            "size": self.size,
            "pos": self.pos,
            "frames_size": self.frames_size,
            "frame_pos": self.frame_pos,
            "rng": self.rng.bit_generator.state,
        }

    def set_state(self, state: dict) -> None:
        if "frames" not in state["arrays"] or len(state["arrays"]["frames"]) > len(self.frames):
            raise ValueError("the saved replay is not one of this replay's layout (frames of its capacity and chunks)")
        for k, rows in state["arrays"].items():
            getattr(self, k)[: len(rows)] = rows
        self.size, self.pos = int(state["size"]), int(state["pos"])
        self.frames_size, self.frame_pos = int(state["frames_size"]), int(state["frame_pos"])
        self.rng.bit_generator.state = state["rng"]

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        i = self.rng.integers(0, self.size, batch_size)
        frame, steps = self.frame_of[i], self.steps[i]
        return {
            "obs": self.frames[frame],
            "new_obs": self.frames[(frame + steps.astype(np.int64)) % len(self.frames)],
            "actions": self.actions[i],
            "rewards": self.rewards[i],
            "terminateds": self.terminateds[i],
            "n_step": steps,
            "weights": np.ones(batch_size, np.float32),
        }
