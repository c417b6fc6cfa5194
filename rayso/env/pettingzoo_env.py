"""The PettingZoo ParallelEnv of one SoS world: B = 1 of ``SoSVectorEnv``, the same code path."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from rayso.common.schema import OPTIONS
from rayso.env.config import EnvConfig
from rayso.env.vector import SoSVectorEnv


class SoSParallelEnv(ParallelEnv):
    """SoS cooperative navigation for PettingZoo's parallel API.

    Rewards are -regret. ``infos[agent]`` holds the step's ``regret`` (float), ``cost`` (the
    step's resource cost, shared by all agents), ``option`` (its name) and ``next_option``
    (the option the returned observation is built under). ``state()`` is the manager's
    omniscient view. A manager changes the coming step's option with ``set_option``.
    """

    metadata = {"name": "rayso_sos_v0", "render_modes": []}

    def __init__(self, config: EnvConfig | Mapping[str, Any] | None = None) -> None:
        self.config = config if isinstance(config, EnvConfig) else EnvConfig.from_dict(config)
        self.vector = SoSVectorEnv(self.config, num_worlds=1)
        self.possible_agents = list(self.vector.agents)
        self.agents: list[str] = []
        self.render_mode = None
        self._obs_space = spaces.Box(-np.inf, np.inf, (self.config.obs_dim,), np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.state_space = spaces.Box(-np.inf, np.inf, (self.config.manager_obs_dim,), np.float32)
        self._seed_rng = np.random.default_rng()

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space  # one object for every agent and call, as PettingZoo asks

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """``seed`` None draws the world's seed from the env's generator (which a seeded reset
        re-seeds, so reset(seed=s), reset(), reset() is reproducible). ``options`` may hold
        ``option`` (an id or a name) for the first step; other keys are ignored, as PettingZoo
        passes arbitrary ones."""
        if seed is None:
            seed = int(self._seed_rng.integers(2**63 - 1))
        else:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"`seed` must be a non-negative integer, got {seed!r}")
            # Seeds the NEXT unseeded resets; the world itself uses `seed`, as a vector env does.
            self._seed_rng = np.random.default_rng([int(seed), 0x5EED])
        self.vector.reset([int(seed)])
        self.agents = list(self.possible_agents)
        if options and "option" in options:
            self.set_option(options["option"])
        next_option = OPTIONS[int(self.vector.next_options[0])]
        infos = {a: {"next_option": next_option} for a in self.agents}
        return self._obs_dict(self.vector.obs), infos

    def step(self, actions: Mapping[str, Any]):
        if not self.agents:
            raise ValueError("the episode is over (or never started); call reset()")
        for agent in actions:
            if agent not in self.agents:
                raise ValueError(f"action for unknown or finished agent `{agent}`")
        stacked = np.empty((1, len(self.possible_agents), 2))
        for i, agent in enumerate(self.possible_agents):
            if agent not in actions:
                raise ValueError(f"action for `{agent}` is missing")
            action = np.asarray(actions[agent], dtype=np.float64)
            if action.shape != (2,):
                raise ValueError(f"action for `{agent}` must have shape (2,), got {action.shape}")
            stacked[0, i] = action
        obs, rewards, terminated, truncated, info = self.vector.step(stacked)
        option, next_option = OPTIONS[int(info["option"][0])], OPTIONS[int(info["next_option"][0])]
        cost = float(info["cost"][0])
        agents = self.agents
        rew = {a: float(rewards[0, i]) for i, a in enumerate(agents)}
        infos = {
            a: {"regret": float(info["regret"][0, i]), "cost": cost, "option": option, "next_option": next_option}
            for i, a in enumerate(agents)
        }
        terms = {a: bool(terminated[0]) for a in agents}
        truncs = {a: bool(truncated[0]) for a in agents}
        obs_dict = self._obs_dict(obs)
        if truncated[0] or terminated[0]:
            self.agents = []
        return obs_dict, rew, terms, truncs, infos

    def set_option(self, option: int | str) -> dict[str, np.ndarray]:
        """Use ``option`` (id or name) for the coming step; returns the rebuilt observations."""
        if isinstance(option, str):
            if option not in OPTIONS:
                raise ValueError(f"`option` must be one of {', '.join(OPTIONS)}, got {option!r}")
            option = OPTIONS.index(option)
        return self._obs_dict(self.vector.set_options([option]))

    def state(self) -> np.ndarray:
        """(N * D,) float32: the manager's view, every worker's unmasked observation."""
        return self.vector.manager_obs()[0].astype(np.float32)

    def render(self) -> None:
        return None

    def close(self) -> None:
        pass

    def _obs_dict(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        obs32 = obs[0].astype(np.float32)  # (N, D), one copy for all agents
        return {a: obs32[i] for i, a in enumerate(self.possible_agents)}


def parallel_env(**config: Any) -> SoSParallelEnv:
    """``SoSParallelEnv`` from keyword config keys (validated by ``EnvConfig``)."""
    return SoSParallelEnv(EnvConfig.from_dict(config))
