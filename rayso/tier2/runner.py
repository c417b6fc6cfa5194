"""The manager's EnvRunner: RLlib's single-agent runner with a lean sampling loop for
``ManagerVectorEnv``.

RLlib's ``SingleAgentEnvRunner._sample`` spends ~80 % of Tier II's sampling time outside the env
(per-world episode bookkeeping, connector pipelines, an action distribution object per step):
~12,000 env steps/s at 64 worlds where the env and the Q forward allow ~50,000. This runner
keeps RLlib's runner (spaces, module, weight sync, metrics, ``sample()``) and replaces only
the loop of an exploring sample over the manager's vector env:

    obs (B, K) -> Q module's ``compute_q_values`` -> epsilon-greedy (the module's own epsilon
    schedule, at the same timestep RLlib's loop would use) -> ``env.step`` (B worlds)

and turns the arrays into ``SingleAgentEpisode`` chunks once per call (one per world). The
episodes, the epsilon at every step and the metrics are those of RLlib's loop; the env's
NEXT_STEP autoreset is used as RLlib uses it (the call after a game's last step starts new
games, counts no step). Anything else (inference, random actions, ``num_episodes``, another
env) falls back to RLlib's loop.
"""

from __future__ import annotations

import itertools
import time
import uuid

import numpy as np
import torch
from ray.rllib.algorithms.dqn.default_dqn_rl_module import QF_PREDS
from ray.rllib.core.columns import Columns
from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner
from ray.rllib.env.single_agent_episode import SingleAgentEpisode
from ray.rllib.utils.annotations import override

from rayso.tier2.manager_env import ManagerVectorEnv

# Episode ids: unique across processes (a prefix per process), cheap per game (a counter).
_PREFIX = uuid.uuid4().hex[:12]
_IDS = itertools.count()


def _new_ids(n: int) -> list[str]:
    return [f"{_PREFIX}-{next(_IDS)}" for _ in range(n)]


class ManagerEnvRunner(SingleAgentEnvRunner):
    """``SingleAgentEnvRunner`` whose exploring ``sample(num_timesteps=...)`` over
    ``ManagerVectorEnv`` runs the lean loop (see the module docstring)."""

    _lean_obs = None  # list of (B, K) since the chunk started; [0] is the chunk's first obs

    def _lean_applies(self, num_timesteps, num_episodes, explore, random_actions) -> bool:

        return (
            num_timesteps is not None
            and num_episodes is None
            and explore
            and not random_actions
            and self.module is not None
            and hasattr(self.module, "epsilon_schedule")
            and isinstance(self.env.unwrapped, ManagerVectorEnv)
        )

    @override(SingleAgentEnvRunner)
    def _sample(self, *, num_timesteps=None, num_episodes=None, explore, random_actions=False, force_reset=False):
        if not self._lean_applies(num_timesteps, num_episodes, explore, random_actions):
            if self._lean_obs is not None:  # RLlib's loop keeps its own episodes: start afresh
                self._lean_obs, self._needs_initial_reset = None, True
            return super()._sample(
                num_timesteps=num_timesteps,
                num_episodes=num_episodes,
                explore=explore,
                random_actions=random_actions,
                force_reset=force_reset,
            )
        return self._lean_sample(num_timesteps, force_reset)

    def _lean_start(self, obs: np.ndarray) -> None:
        self._lean_obs, self._lean_actions, self._lean_rewards = [obs], [], []
        self._lean_t0 = time.perf_counter()

    def _lean_sample(self, num_timesteps: int, force_reset: bool):
        env, B = self.env.unwrapped, self.num_envs
        if force_reset or self._needs_initial_reset or self._lean_obs is None:
            # As RLlib's runner: seed only the very first reset.
            obs, _ = env.reset(seed=self._seed if self._needs_initial_reset else None)
            self._needs_initial_reset = False
            self._ongoing_episodes_for_metrics.clear()
            self._lean_ids, self._lean_started = _new_ids(B), 0
            self._lean_over = False
            self._lean_start(np.asarray(obs, np.float32))
        runners = self.config.num_env_runners or 1
        schedule = self.module.epsilon_schedule
        done: list[SingleAgentEpisode] = []
        ts = 0
        while ts < num_timesteps:
            if self._lean_over:  # NEXT_STEP autoreset: this step starts new games, counts nothing
                obs = env.step(np.zeros(B, np.int64))[0]
                self._lean_ids, self._lean_started, self._lean_over = _new_ids(B), 0, False
                self._lean_start(np.asarray(obs, np.float32))
                continue
            # The timestep RLlib's loop passes to forward_exploration (epsilon schedule).
            schedule.update((self.num_env_steps_sampled_lifetime // runners + ts) * runners)
            epsilon = schedule.get_current_value()
            with torch.no_grad():
                q = self.module.compute_q_values({Columns.OBS: torch.from_numpy(self._lean_obs[-1])})[QF_PREDS]
                greedy = q.argmax(dim=-1)
                explore = torch.rand(B) < epsilon
                actions = torch.where(explore, torch.randint(0, q.shape[-1], (B,)), greedy).numpy()
            obs, rewards, terminated, truncated, _ = env.step(actions)
            ts += B
            self._lean_actions.append(actions)
            self._lean_rewards.append(np.asarray(rewards, np.float64))
            self._lean_obs.append(np.asarray(obs, np.float32))
            if bool(terminated[0]) or bool(truncated[0]):  # lockstep: all worlds end together
                done.extend(self._lean_chunks(bool(terminated[0]), bool(truncated[0])))
                self._lean_over = True
        ongoing = []
        if not self._lean_over and self._lean_actions:  # cut the running games, continue them next call
            ongoing = self._lean_chunks(False, False)
            for ep in ongoing:
                self._ongoing_episodes_for_metrics[ep.id_].append(ep)
            self._lean_started += len(self._lean_actions)
            self._lean_start(self._lean_obs[-1])
        self._done_episodes_for_metrics.extend(done)
        self._log_env_steps(metric=self._metrics_num_env_steps_sampled, num_steps=ts)
        self._increase_sampled_metrics(ts, len(done))
        return done + ongoing

    def _lean_chunks(self, terminated: bool, truncated: bool) -> list[SingleAgentEpisode]:
        """One ``SingleAgentEpisode`` per world from the arrays since the chunk started."""
        obs = np.stack(self._lean_obs)  # (T + 1, B, K)
        actions = np.stack(self._lean_actions)  # (T, B)
        rewards = np.stack(self._lean_rewards)  # (T, B)
        duration = time.perf_counter() - self._lean_t0
        spaces = dict(observation_space=self.env.single_observation_space, action_space=self.env.single_action_space)
        chunks = []
        for i, eid in enumerate(self._lean_ids):
            ep = SingleAgentEpisode(
                eid,
                observations=list(obs[:, i]),
                actions=list(actions[:, i]),
                rewards=list(rewards[:, i]),
                terminated=terminated,
                truncated=truncated,
                t_started=self._lean_started,
                len_lookback_buffer=0,
                **spaces,
            )
            ep._start_time, ep._last_step_time = self._lean_t0, self._lean_t0 + duration
            chunks.append(ep.to_numpy())
        return chunks
