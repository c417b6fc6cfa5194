"""The Tier II EnvRunner: RLlib's single-agent EnvRunner over a run's K x E worlds, holding the
run's ``MultiRLModule`` of member modules and playing them epsilon-greedy.

A Tier II run trains K members (grid settings: their own w, costs and seed), each a manager of
M units (``tier2.groups``; M = 1 is the paper's manager) with one Q module per unit, or one
``shared`` module per member. Their K x E worlds step together in one ``ManagerVectorEnv``
(member-major blocks of E, each world booked at its member's setting, one worker forward for
all), and one sample is whole games of every world:

    views (K*E, M, width) -> each module's Q values, all modules as one stacked forward
    (``stacked_q``: the runner's modules' parameters are views of its stack, so RLlib's weight
    sync writes into it) -> epsilon-greedy per unit (the module's own RLlib epsilon schedule at
    the member's env step, the unit's own random stream) -> ``env.step`` (K*E worlds)

RLlib's per-world episode objects and connector pipelines cost more than the env here
(~80 % of sampling time), so a sample is returned as arrays, one ``Rollout`` per round of games,
which ``ManagerDQN`` writes into its members' replays. Step counts and per-member returns are
logged under RLlib's metric names.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import EPISODE_LEN_MEAN, EPISODE_RETURN_MEAN

from rayso.algorithms.dqn.members import Rollout, StackPlan, unit_seed
from rayso.algorithms.dqn.torch.stacked_q import stack_modules, stacked_q
from rayso.tier2.manager_env import PLAN_KEY, ManagerVectorEnv

MODULE_RETURN_MEAN = "module_episode_return_mean"  # RLlib's per-module return metric


class ManagerEnvRunner(SingleAgentEnvRunner):
    """RLlib's EnvRunner over ``ManagerVectorEnv`` with the run's member modules (module docstring)."""

    @override(SingleAgentEnvRunner)
    def make_env(self) -> None:
        # The run's worlds as one vector env (no gymnasium wrappers: the loop below is the only caller).
        self.env = ManagerVectorEnv(dict(self.config.env_config), num_envs=self.config.num_envs_per_env_runner)
        self.num_envs = self.env.num_envs
        self._needs_initial_reset = True

    @override(SingleAgentEnvRunner)
    def make_module(self) -> None:
        self.plan = StackPlan.from_dict(self.config.env_config[PLAN_KEY])
        self.module = self.config.get_multi_rl_module_spec(inference_only=True).build()
        self._stack = stack_modules([self.module[mid] for mid in self.plan.module_ids], trainable=False)
        p = self.plan
        seeds = [unit_seed(s, m) for s in p.seeds for m in range(p.units)]  # (K * M,)
        self._explore = [torch.Generator().manual_seed(s) for s in seeds]
        self._member_steps = 0  # env steps each member has sampled (its epsilon's timestep)

    @override(SingleAgentEnvRunner)
    def _sample(self, *, num_timesteps=None, num_episodes=None, explore, random_actions=False, force_reset=False):
        if num_timesteps is None or num_episodes is not None or not explore or random_actions:
            raise ValueError("the Tier II runner samples exploring rounds of whole games (`num_timesteps` only)")
        env, B, T = self.env, self.num_envs, self.env.config.max_steps
        if self._needs_initial_reset:
            self._obs, _ = env.reset(seed=0)  # the members' own seed streams (ManagerVectorEnv's `members`)
            self._needs_initial_reset = False
        rounds = max(1, math.ceil(num_timesteps / (B * T)))
        out = [self._round() for _ in range(rounds)]
        steps = sum(r.env_steps for r in out)
        self._log_env_steps(metric=self._metrics_num_env_steps_sampled, num_steps=steps)
        self._increase_sampled_metrics(steps, rounds * B)
        return out

    def run_state(self) -> dict:
        """Between rounds: each unit's exploration stream, the members' env steps (their epsilon's
        timestep) and the worlds' games just begun (``ManagerVectorEnv.get_state``)."""
        if self._needs_initial_reset:
            raise ValueError("the runner's state is taken after its first round")
        return {
            "explore": [g.get_state() for g in self._explore],
            "member_steps": self._member_steps,
            "env": self.env.get_state(),
        }

    def load_run_state(self, state: dict) -> None:
        for g, saved in zip(self._explore, state["explore"], strict=True):
            g.set_state(saved)
        self._member_steps = int(state["member_steps"])
        self._obs = self.env.set_state(state["env"])
        self._needs_initial_reset = False

    def _q_values(self, obs: np.ndarray) -> torch.Tensor:
        """(K*E, M, width) views -> (K, E, M, A) Q values of every unit."""
        p = self.plan
        K, M = p.members, p.units
        x = torch.from_numpy(obs).view(K, -1, M, obs.shape[-1])  # (K, E, M, width)
        E = x.shape[1]
        if p.shared:
            return stacked_q(self._stack, x.reshape(K, E * M, -1)).view(K, E, M, -1)
        out = stacked_q(self._stack, x.transpose(1, 2).reshape(K * M, E, -1))  # (K*M, E, A)
        return out.view(K, M, E, -1).transpose(1, 2)

    def _round(self) -> Rollout:
        """One game in every world, epsilon-greedy; its per-member returns logged."""
        p, env = self.plan, self.env
        K, M, B, T = p.members, p.units, self.num_envs, env.config.max_steps
        E = B // K
        obs = [self._obs]  # (K*E, M, width)
        actions, rewards = [], []
        schedules = [self.module[p.member_modules(k)[0]].epsilon_schedule for k in range(K)]
        member_steps = self._member_steps  # each member's env steps before this round
        for t in range(T):
            # The timestep RLlib's loop passes to forward_exploration: the member's env steps so far.
            eps = []
            for schedule in schedules:
                schedule.update(member_steps + t * E)
                eps.append(schedule.get_current_value())
            epsilon = torch.tensor(eps, dtype=torch.float32).repeat_interleave(M).view(K, M, 1)  # (K, M, 1)
            with torch.no_grad():
                qs = self._q_values(obs[-1])  # (K, E, M, A)
            greedy = qs.argmax(-1)  # (K, E, M)
            draws = torch.stack([torch.rand(E, generator=g) for g in self._explore]).view(K, M, E)
            uniform = torch.stack([torch.randint(0, qs.shape[-1], (E,), generator=g) for g in self._explore])
            a = torch.where((draws < epsilon).transpose(1, 2), uniform.view(K, M, E).transpose(1, 2), greedy)
            a = a.reshape(B, M).numpy()
            o, r, _, _, _ = env.step(a)
            obs.append(o)
            actions.append(a)
            rewards.append(np.asarray(r, np.float64).reshape(B, M))
        # The games are over: the env's NEXT_STEP autoreset call starts the next round's.
        self._obs = env.step(np.zeros_like(a))[0]
        rollout = Rollout(np.stack(obs), np.stack(actions), np.stack(rewards))
        self._member_steps += T * E
        self._log_returns(rollout)
        return rollout

    def _log_returns(self, rollout: Rollout) -> None:
        """Each member's mean game return this round (the team's under the team reward, else the
        units' sum), windowed over an iteration's games (``metrics_num_episodes_for_smoothing``)."""
        p = self.plan
        rw = rollout.rewards  # (T, K*E, M)
        team = rw[..., 0] if p.team_reward else rw.sum(axis=-1)  # (T, K*E)
        per_member = team.sum(axis=0).reshape(p.members, -1).mean(axis=1)  # (K,)
        E = rw.shape[1] // p.members
        window = max(1, math.ceil(self.config.metrics_num_episodes_for_smoothing / E))  # rounds
        for k, ret in enumerate(per_member.tolist()):
            self.metrics.log_value((MODULE_RETURN_MEAN, p.member_modules(k)[0]), ret, window=window)
        self.metrics.log_value(EPISODE_RETURN_MEAN, float(per_member.mean()), window=window)
        self.metrics.log_value(EPISODE_LEN_MEAN, rw.shape[0], window=window)
