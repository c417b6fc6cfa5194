"""A batched multi-agent EnvRunner for Tier I: all envs of the runner step as one SoSVectorEnv.

RLlib's ``MultiAgentEnvRunner`` steps each PettingZoo env on its own and runs the connector
pipelines per step, which caps sampling near 800 env steps/s here. The SoS world is one array
program over B worlds, and every worker is a deterministic actor plus noise, so this runner

* plays whole games in lockstep: ``SoSVectorEnv(B = num_envs_per_env_runner)``, one
  ``forward_exploration`` (or ``forward_inference``) per module per step over all B worlds
  (obs (B, k, D) -> (B*k, D) for the k agents a module drives);
* books the result into ordinary ``MultiAgentEpisode`` objects (``add_env_reset`` /
  ``add_env_step``, truncated after ``max_steps``), so the replay buffer, the learner
  connectors, the metrics and checkpoints are RLlib's own and unchanged.

Game seeds are drawn below the held-out range (``TIER1_EVAL_SEED_BASE``), so training never plays an
evaluation game; each world of the runner draws from its own stream of the run seed
(``rayso.common.seeding``). Everything else (weights, state, metrics) is inherited. Select it with
``config.env_runners(env_runner_cls=SoSEnvRunner)`` (``tier1.fast_runner: true``).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
from ray.rllib.env.multi_agent_episode import MultiAgentEpisode
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import (
    NUM_AGENT_STEPS_SAMPLED,
    NUM_AGENT_STEPS_SAMPLED_LIFETIME,
    NUM_ENV_STEPS_SAMPLED,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
    NUM_EPISODES,
    NUM_EPISODES_LIFETIME,
    NUM_MODULE_STEPS_SAMPLED,
    NUM_MODULE_STEPS_SAMPLED_LIFETIME,
    WEIGHTS_SEQ_NO,
)

from rayso.common.seeding import TIER1_EVAL_SEED_BASE, spawn_generators
from rayso.env.config import EnvConfig
from rayso.env.vector import SoSVectorEnv

WORLD_STREAMS = "rayso_world_streams"  # runner state key: the worlds' seed-stream states


class SoSEnvRunner(MultiAgentEnvRunner):
    @override(MultiAgentEnvRunner)
    def __init__(self, config, **kwargs):
        super().__init__(config=config, **kwargs)
        self._world = EnvConfig.from_dict(dict(config.env_config))
        self._venv = SoSVectorEnv(self._world, num_worlds=self.num_envs)
        self._agents = list(self._venv.agents)
        seed = 0 if config.seed is None else int(config.seed)
        # World b of this runner draws its games' seeds from its own stream (rayso.common.seeding):
        # child b of SeedSequence([seed, worker index]), so no two runs, runners or worlds share one.
        self._streams = spawn_generators([seed, int(self.worker_index or 0)], self.num_envs)
        # (module id, agent indices) for every module that drives at least one agent; the
        # policy mapping is fixed by the config, so this is computed once.
        by_module: dict[str, list[int]] = {}
        for i, agent in enumerate(self._agents):
            by_module.setdefault(config.policy_mapping_fn(agent, None), []).append(i)
        self._groups = list(by_module.items())

    # The worlds' seed streams ride in the runner's full state (checkpoints), so a resumed run
    # plays the games the killed one would have; a partial state (weight and connector syncs)
    # leaves them alone.
    @override(MultiAgentEnvRunner)
    def get_state(self, components=None, *, not_components=None, **kwargs):
        state = super().get_state(components, not_components=not_components, **kwargs)
        if components is None:
            state[WORLD_STREAMS] = [g.bit_generator.state for g in self._streams]
        return state

    @override(MultiAgentEnvRunner)
    def set_state(self, state) -> None:
        super().set_state(state)
        if WORLD_STREAMS in state and len(state[WORLD_STREAMS]) == len(self._streams):
            for g, s in zip(self._streams, state[WORLD_STREAMS]):
                g.bit_generator.state = s

    def _log_steps(self, n: int, groups, episodes_done: int) -> None:
        """The counters of ``_increase_sampled_metrics`` for n env steps at once."""
        m = self.metrics
        m.log_value(NUM_ENV_STEPS_SAMPLED, n, reduce="sum")
        m.log_value(NUM_ENV_STEPS_SAMPLED_LIFETIME, n, reduce="lifetime_sum", with_throughput=True)
        if episodes_done:
            m.log_value(NUM_EPISODES, episodes_done, reduce="sum")
            m.log_value(NUM_EPISODES_LIFETIME, episodes_done, reduce="lifetime_sum")
        for mid, idx in groups:
            for i in idx:
                m.log_value((NUM_AGENT_STEPS_SAMPLED, self._agents[i]), n, reduce="sum")
                m.log_value((NUM_AGENT_STEPS_SAMPLED_LIFETIME, self._agents[i]), n, reduce="lifetime_sum")
            m.log_value((NUM_MODULE_STEPS_SAMPLED, mid), n * len(idx), reduce="sum")
            m.log_value((NUM_MODULE_STEPS_SAMPLED_LIFETIME, mid), n * len(idx), reduce="lifetime_sum")

    @override(MultiAgentEnvRunner)
    def _sample(
        self,
        *,
        num_timesteps: int | None = None,
        num_episodes: int | None = None,
        explore: bool,
        random_actions: bool = False,
        force_reset: bool = False,
    ) -> list[MultiAgentEpisode]:
        B, T = self.num_envs, self._world.max_steps
        rounds = (
            math.ceil(num_episodes / B)
            if num_episodes is not None
            else max(1, math.ceil((num_timesteps or 0) / (B * T)))
        )
        episodes: list[MultiAgentEpisode] = []
        for _ in range(rounds):
            episodes += self._play(explore, random_actions)
        self._done_episodes_for_metrics.extend(episodes)
        return episodes

    # Two hooks for a runner in which something else decides each step's option (the joint run's
    # learning manager, rayso/joint/): by default the world's own `resource` decides, as in Tier I.
    def _observe(self, obs: np.ndarray, t: int) -> np.ndarray:
        """The workers' observation (B, N, D) for step ``t`` (``t`` = max_steps: the last step's
        next observation); ``obs`` was built under the world's own option."""
        return obs

    def _booked(self, t: int, info: dict) -> None:
        """Step ``t`` has been played and booked (``info``: the vector env's regret, cost, option)."""

    def _play(self, explore: bool, random_actions: bool) -> list[MultiAgentEpisode]:
        """B complete games in lockstep, returned as numpy'd MultiAgentEpisodes."""
        B, T, N = self.num_envs, self._world.max_steps, self._world.num_agents
        groups = self._groups
        agents = self._agents
        seeds = np.array([g.integers(0, TIER1_EVAL_SEED_BASE) for g in self._streams])  # (B,) below the held-out range
        obs, _ = self._venv.reset(seeds)
        obs = self._observe(obs, 0)
        episodes = []
        for b in range(B):
            self._new_episode(b)
            ep = self._ongoing_episodes[b]
            # The game's seed rides in the reset infos: any episode can be replayed exactly.
            ep.add_env_reset(
                observations={a: obs[b, i] for i, a in enumerate(agents)},
                infos={a: {"seed": int(seeds[b])} for a in agents},
            )
            episodes.append(ep)

        # RLlib's forward_exploration/forward_inference switch the module to eval() and back
        # to train() around every call: ~15 setattr per layer, a third of sampling here. The
        # modules go to eval() once per game instead, and the runner calls the same
        # _forward_exploration/_forward_inference under no_grad.
        modules = [self.module[mid] for mid, _ in groups]
        for module in modules:
            module.eval()
        actions = np.empty((B, N, 2), dtype=np.float32)
        not_done = {a: False for a in agents} | {"__all__": False}
        extra = {a: {WEIGHTS_SEQ_NO: self._weights_seq_no} for a in agents}  # weights fixed per game
        for t in range(T):
            steps_so_far = (self.num_env_steps_sampled_lifetime // (self.config.num_env_runners or 1) + t * B) * (
                self.config.num_env_runners or 1
            )
            if random_actions:
                actions[:] = np.random.uniform(-1.0, 1.0, size=actions.shape)
            else:
                x = torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32))
                with torch.no_grad():
                    for (_mid, idx), module in zip(groups, modules):
                        batch = {Columns.OBS: x[:, idx].reshape(B * len(idx), -1)}  # (B, k, D) -> (B*k, D)
                        out = (
                            module._forward_exploration(batch, t=steps_so_far)
                            if explore
                            else module._forward_inference(batch)
                        )
                        actions[:, idx] = out[Columns.ACTIONS].reshape(B, len(idx), -1).numpy()
            obs, rewards, _, _, info = self._venv.step(actions)
            self._booked(t, info)
            obs = self._observe(obs, t + 1)
            last = t == T - 1
            truncated = {a: last for a in agents} | {"__all__": last}
            for b, ep in enumerate(episodes):
                ep.add_env_step(
                    observations={a: obs[b, i] for i, a in enumerate(agents)},
                    actions={a: actions[b, i].copy() for i, a in enumerate(agents)},
                    rewards={a: float(rewards[b, i]) for i, a in enumerate(agents)},
                    infos={a: {} for a in agents},
                    terminateds=not_done,
                    truncateds=truncated,
                    extra_model_outputs=extra,
                )
        self._log_steps(B * T, groups, episodes_done=B)  # RLlib's counters, once per game
        for b, ep in enumerate(episodes):
            # RLlib's MultiAgentEpisode declares an episode (and every agent in it) terminated
            # once all agents are done, even when all were truncated. The SoS games end on a
            # time limit: undo that, so the replay buffer bootstraps Q at the last step.
            ep.is_terminated = False
            for e in ep.agent_episodes.values():
                e.is_terminated = False
            self._ongoing_episodes[b] = None
            if self.episodes_to_numpy:
                ep.to_numpy()
        return episodes
