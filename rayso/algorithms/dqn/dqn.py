"""The Tier II DQN: RLlib's DQN whose training step replays flat transitions."""

from __future__ import annotations

import time

from ray.rllib.algorithms.dqn import DQN
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.execution.rollout_ops import synchronous_parallel_sample
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import (
    ENV_RUNNER_RESULTS,
    LEARNER_RESULTS,
    NUM_AGENT_STEPS_SAMPLED_LIFETIME,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
)

from rayso.algorithms.dqn.replay import TransitionReplay
from rayso.algorithms.dqn.torch.dqn_step import DQNStep


def update_stamp(steps: int, sampled: int, k: int, updates: int) -> int:
    """The env-step stamp of update ``k`` (0-based) of ``updates`` made after a round that sampled
    ``sampled`` steps and brought the lifetime count to ``steps``: the round's steps spread evenly,
    the last update carrying ``steps``."""
    return steps - sampled + (k + 1) * sampled // updates


class ManagerDQN(DQN):
    """DQN whose training step replays flat transitions (``TransitionReplay``).

    Sampling, the Q module, the double-DQN loss, epsilon schedule and target updates are
    RLlib's own; only the replay path differs. ``training_intensity`` keeps its meaning:
    transitions replayed per transition sampled. Each update carries its own env-step stamp
    (``update_stamp``), so ``target_update_steps`` is the number of sampled env steps between
    target copies even when one round makes many updates."""

    @override(DQN)
    def setup(self, config) -> None:
        super().setup(config)
        K = self.env_runner.env.single_observation_space.shape[0]
        self.transitions = TransitionReplay(
            config.replay_buffer_config["capacity"], K, int(config.n_step), config.gamma, config.seed or 0
        )
        self._replay_credit = 0.0
        self._step = None  # DQNStep on the local learner, built on first use
        self.timers = {"sample_s": 0.0, "update_s": 0.0, "updates": 0}  # bench/tier2_throughput.py

    @override(DQN)
    def training_step(self) -> None:
        t0 = time.perf_counter()
        episodes, runner_metrics = synchronous_parallel_sample(
            worker_set=self.env_runner_group,
            concat=True,
            sample_timeout_s=self.config.sample_timeout_s,
            _uses_new_env_runners=True,
            _return_metrics=True,
        )
        self.metrics.aggregate(runner_metrics, key=ENV_RUNNER_RESULTS)
        sampled = self.transitions.add_episodes(episodes)
        self.timers["sample_s"] += time.perf_counter() - t0
        steps = self.metrics.peek((ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME), default=0)
        if steps < self.config.num_steps_sampled_before_learning_starts:
            return
        batch_size = self.config.total_train_batch_size
        self._replay_credit += self.config.training_intensity * sampled / batch_size
        updates, self._replay_credit = int(self._replay_credit), self._replay_credit % 1
        if self._step is None:
            self._step = DQNStep(self.learner_group._learner, DEFAULT_MODULE_ID)
        t0 = time.perf_counter()
        for k in range(updates):
            # Update k of this round is stamped with the env steps sampled "by then", the
            # round's steps spread evenly over its updates: RLlib copies the target once the
            # stamp is `target_network_update_freq` past the last copy, so the period holds
            # per gradient update (one shared stamp would copy once per round at most).
            stamp = update_stamp(steps, sampled, k, updates)
            timesteps = {NUM_ENV_STEPS_SAMPLED_LIFETIME: stamp, NUM_AGENT_STEPS_SAMPLED_LIFETIME: stamp}
            # RLlib's DQN step on the learner's module and optimizer (torch/dqn_step.py)
            self._step.step(self.transitions.sample(batch_size), timesteps)
        if updates:
            self.metrics.aggregate([self._step.results()], key=LEARNER_RESULTS)
            self.env_runner_group.sync_weights(
                from_worker_or_learner_group=self.learner_group, policies=[DEFAULT_MODULE_ID], inference_only=True
            )
        self.timers["update_s"] += time.perf_counter() - t0
        self.timers["updates"] += updates
