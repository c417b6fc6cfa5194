"""The Tier II DQN: RLlib's DQN over a run of K >= 1 members, all updated in one stacked step."""

from __future__ import annotations

import time

from ray.rllib.algorithms.dqn import DQN
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import (
    ENV_RUNNER_RESULTS,
    LEARNER_RESULTS,
    NUM_AGENT_STEPS_SAMPLED_LIFETIME,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
)

from rayso.algorithms.dqn.members import PLAN_KEY, MemberReplays, StackPlan


def update_stamp(steps: int, sampled: int, k: int, updates: int) -> int:
    """The env-step stamp of update ``k`` (0-based) of ``updates`` made after a round that sampled
    ``sampled`` steps and brought the lifetime count to ``steps``: the round's steps spread evenly,
    the last update carrying ``steps``."""
    return steps - sampled + (k + 1) * sampled // updates


class ManagerDQN(DQN):
    """RLlib's DQN whose modules are a run's K members (``members.StackPlan``), each with its own
    world settings, replay, exploration stream and seeds, updated together by the stacked
    Learner (``StackedDQNTorchLearner.stacked_update``).

    Sampling (the runner's whole games of every world), the Q modules, the double-DQN loss, the
    epsilon schedule and the target rule are RLlib's; the replay is flat (``TransitionReplay``
    per unit). Counts are per member: the runner samples K x E worlds, a member E of them, so a
    member's env steps are the run's divided by K, and every schedule (learning starts,
    ``training_intensity``: transitions replayed per transition sampled, epsilon, target copies)
    runs on them, as it would for the member alone. Each update carries its own env-step stamp
    (``update_stamp``), so ``target_network_update_freq`` is the number of a member's sampled env
    steps between target copies even when one round makes many updates."""

    @override(DQN)
    def setup(self, config) -> None:
        super().setup(config)
        self.plan = StackPlan.from_dict(config.env_config[PLAN_KEY])
        env = self.env_runner.env
        width = env.single_observation_space.shape[-1]
        self.replays = MemberReplays(  # the runner adds whole games: chunks of max_steps
            self.plan, config.replay_buffer_config["capacity"], width, int(config.n_step), config.gamma,
            env.config.max_steps,
        )  # fmt: skip
        self._replay_credit = 0.0
        self.member_steps = 0  # env steps sampled per member
        self.timers = {"sample_s": 0.0, "update_s": 0.0, "updates": 0}  # bench/tier2_throughput.py

    def run_state(self) -> dict:
        """All the run's next iteration depends on, between iterations: the replays (views of
        their rows: write the state out before the next iteration), the stacked learner, the
        runner (exploration streams, the worlds' games just begun) and the counts.
        ``load_run_state`` on a run built from the same config continues it exactly (the same
        updates, the same weights as a run never stopped; tests/tier2/test_train.py)."""
        return {
            "member_steps": self.member_steps,
            "replay_credit": self._replay_credit,
            "timers": dict(self.timers),
            "replays": [r.get_state(copy=False) for r in self.replays.replays],
            "learner": self.learner.run_state(),
            "runner": self.env_runner_group.local_env_runner.run_state(),
        }

    def load_run_state(self, state: dict) -> None:
        self.member_steps, self._replay_credit = int(state["member_steps"]), float(state["replay_credit"])
        self.timers = dict(state["timers"])
        for replay, saved in zip(self.replays.replays, state["replays"], strict=True):
            replay.set_state(saved)
        self.learner.load_run_state(state["learner"])
        self.env_runner_group.local_env_runner.load_run_state(state["runner"])
        self.env_runner_group.sync_weights(
            from_worker_or_learner_group=self.learner_group, policies=list(self.plan.module_ids), inference_only=True
        )

    @property
    def learner(self):
        """The local stacked Learner (Tier II runs its learner in the trainer's process)."""
        return self.learner_group._learner

    @override(DQN)
    def training_step(self) -> None:
        t0 = time.perf_counter()
        runner = self.env_runner_group.local_env_runner  # the vector env is the parallelism
        rollouts = runner.sample()
        self.metrics.aggregate([runner.get_metrics()], key=ENV_RUNNER_RESULTS)
        for rollout in rollouts:
            self.replays.add(rollout)
        sampled = sum(r.env_steps for r in rollouts) // self.plan.members  # per member
        self.member_steps += sampled
        self.timers["sample_s"] += time.perf_counter() - t0
        steps = self.member_steps
        if steps < self.config.num_steps_sampled_before_learning_starts:
            return
        batch_size = self.config.total_train_batch_size
        self._replay_credit += self.config.training_intensity * sampled / batch_size
        updates, self._replay_credit = int(self._replay_credit), self._replay_credit % 1
        t0 = time.perf_counter()
        learner = self.learner
        for k in range(updates):
            # Update k of this round is stamped with the env steps sampled "by then", the
            # round's steps spread evenly over its updates: RLlib copies the target once the
            # stamp is `target_network_update_freq` past the last copy, so the period holds
            # per gradient update (one shared stamp would copy once per round at most).
            stamp = update_stamp(steps, sampled, k, updates)
            timesteps = {NUM_ENV_STEPS_SAMPLED_LIFETIME: stamp, NUM_AGENT_STEPS_SAMPLED_LIFETIME: stamp}
            learner.stacked_update(self.replays.sample(batch_size), timesteps)
        if updates:
            self.metrics.aggregate([learner.results()], key=LEARNER_RESULTS)
            self.env_runner_group.sync_weights(
                from_worker_or_learner_group=self.learner_group,
                policies=list(self.plan.module_ids),
                inference_only=True,
            )
        self.timers["update_s"] += time.perf_counter() - t0
        self.timers["updates"] += updates
