"""The joint run as one RLlib algorithm: DDPG for the workers, the manager's DQN beside it.

``JointDDPG`` is Tier I's DDPG (flat replay, the stacked update of all workers) over
``JointEnvRunner``, whose games the learning manager grants the resources of. The manager is
the Tier II manager: RLlib's DQN module, trained by Tier II's ``StackedDQNTorchLearner`` (one
member) on Tier II's flat replay and epsilon schedule. RLlib's Learner API holds one loss family
per learner, so the run has two learners, each updating its own modules, in one training loop:
every training step samples one round of games (both learn from the same games), makes the
workers' updates, then the manager's, and hands both sets of weights to the runner. Each
learner's updates per round follow the budget's schedule (``rayso.joint.budget``), so each makes
exactly its two-tier number of updates.

A checkpoint holds RLlib's (the workers' learner, the runner's state with the manager's
exploration stream) and, beside it, the manager's learner state, replay and counters.
"""

from __future__ import annotations

import dataclasses
import os
import pickle

import numpy as np
from ray.rllib.algorithms.dqn import DQNConfig
from ray.rllib.algorithms.dqn.dqn import calculate_rr_weights
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import NUM_AGENT_STEPS_SAMPLED_LIFETIME, NUM_ENV_STEPS_SAMPLED_LIFETIME

from rayso.algorithms.ddpg import DDPG, DDPGConfig
from rayso.algorithms.dqn.dqn import update_stamp
from rayso.algorithms.dqn.members import MemberReplays
from rayso.common.config import build
from rayso.common.io import atomic_write
from rayso.joint.budget import JointBudget
from rayso.joint.env_runner import manager_seed
from rayso.tier2.config import Tier2Config
from rayso.tier2.train import manager_module_spec, stack_plan, with_stacked_learner

MANAGER_ID = "manager"  # the manager's module id (the workers' are Tier I's: worker_<i> or shared)
MANAGER_FILE = "joint_manager.pkl"  # in each checkpoint: the manager's learner, replay, counters
CURVE_GAMES = 200  # games per row of the training curve (Tier II's games per iteration)


class JointConfig(DDPGConfig):
    """Tier I's ``DDPGConfig`` with the manager: ``joint_manager`` is its Tier II config and
    ``joint_budget`` the run's budget (``rayso.joint.budget.JointBudget``), both as dicts."""

    def __init__(self, algo_class=None):
        super().__init__(algo_class=algo_class or JointDDPG)
        self.joint_manager: dict | None = None
        self.joint_budget: dict | None = None

    def manager_config(self) -> Tier2Config:
        return build(Tier2Config, self.joint_manager)

    def budget(self) -> JointBudget:
        return JointBudget.from_dict(self.joint_budget)


def manager_learner(cfg: Tier2Config, seed: int):
    """The manager's learner: Tier II's stacked DQN learner of one member, the module
    ``MANAGER_ID`` initialised from ``seed``."""
    spec = manager_module_spec(cfg, inference_only=False)
    obs, act = spec.observation_space, spec.action_space
    config = with_stacked_learner(DQNConfig().framework("torch"), cfg, {MANAGER_ID: spec}, [[seed, [MANAGER_ID]]], 1)
    return config.build_learner(spaces={MANAGER_ID: (obs, act), "__env__": (obs, act)})


class JointDDPG(DDPG):
    """DDPG's workers and the Tier II manager learning in one run (module docstring)."""

    @classmethod
    @override(DDPG)
    def get_default_config(cls) -> JointConfig:
        return JointConfig()

    @override(DDPG)
    def setup(self, config) -> None:
        super().setup(config)
        cfg = config.manager_config()
        self.manager_cfg = cfg
        seed = manager_seed(0 if config.seed is None else config.seed)
        self.manager = manager_learner(cfg, seed)
        width = int(np.prod(self.manager.module[MANAGER_ID].observation_space.shape))  # N * D
        if calculate_rr_weights(config)[0] != 1:
            raise ValueError("a joint run samples one round of games per training step: raise ddpg.updates_per_step")
        # Tier II's plan of one member (its reward scale), the manager's id and seed.
        plan = dataclasses.replace(stack_plan([cfg]), module_ids=(MANAGER_ID,), seeds=(seed,))
        self.manager_replay = MemberReplays(  # whole games: chunks of max_steps
            plan, cfg.dqn.buffer_size, width, cfg.dqn.n_step, cfg.dqn.gamma, cfg.env.max_steps
        )
        self.budget = config.budget()
        # Counters: rounds of games sampled, the manager's env steps and its updates.
        self.counts = {"rounds": 0, "manager_steps": 0, "manager_updates": 0}
        # The training curve: one row per CURVE_GAMES games, the mean game return of the manager
        # (minus its score) and of the workers (minus the team's regret) over them.
        self.curve: list[dict] = []
        self._window: list[np.ndarray] = []
        self._push_manager()

    @property
    def runner(self):
        return self.env_runner_group.local_env_runner

    def _push_manager(self) -> None:
        self.runner.set_manager_weights(self.manager.module[MANAGER_ID].get_state(inference_only=True))

    @override(DDPG)
    def _updates_this_step(self, train_weight: int) -> int:
        # The workers' updates of this round: the joint budget's schedule (RLlib's ratio would
        # round them to whole updates per round).
        return self.budget.workers.at(self.counts["rounds"])

    @override(DDPG)
    def training_step(self) -> None:
        self.counts["rounds"] += 1
        super().training_step()  # one round of games; the workers' updates
        taken = self.runner.take_rollouts()
        rollouts = [r for r, _ in taken]
        for rollout in rollouts:
            self.manager_replay.add(rollout)
        c, d = self.counts, self.manager_cfg.dqn
        sampled = sum(r.env_steps for r in rollouts)
        c["manager_steps"] += sampled
        self._log_curve(taken)
        steps = c["manager_steps"]
        updates = self.budget.manager.at(c["rounds"])
        for k in range(updates):
            stamp = update_stamp(steps, sampled, k, updates)  # Tier II's target-copy stamps
            timesteps = {NUM_ENV_STEPS_SAMPLED_LIFETIME: stamp, NUM_AGENT_STEPS_SAMPLED_LIFETIME: stamp}
            self.manager.stacked_update(self.manager_replay.sample(d.batch_size), timesteps)
        c["manager_updates"] += updates
        if updates:
            self._push_manager()

    def _log_curve(self, taken) -> None:
        """Each game's manager return and workers' return, into a curve row per CURVE_GAMES games."""
        T = self.manager_cfg.env.max_steps
        for rollout, workers in taken:
            manager = rollout.rewards[..., 0].sum(axis=0)  # (B,) minus each game's score
            self._window.append(np.stack([manager, workers], axis=1))
        games = self.counts["manager_steps"] // T
        if self._window and games - (self.curve[-1]["games"] if self.curve else 0) >= CURVE_GAMES:
            rows = np.concatenate(self._window)
            self.curve.append(
                {
                    "games": int(games),
                    "episode_return_mean": float(rows[:, 0].mean()),
                    "worker_return_mean": float(rows[:, 1].mean()),
                    "manager_updates": int(self.counts["manager_updates"]),
                    "worker_updates": int(self.updates_made),
                }
            )
            self._window = []

    # The manager rides beside RLlib's checkpoint, as the workers' flat replay does.
    # Both ways to a checkpoint pass here: Tune's (``save_checkpoint``) and ``save_to_path``.
    @override(DDPG)
    def save_to_path(self, path=None, *, state=None, **kwargs) -> str:
        path = super().save_to_path(path, state=state, **kwargs)
        if state is None:
            self._save_manager(os.path.join(str(path), MANAGER_FILE))
        return path

    def _save_manager(self, path: str) -> None:
        state = {
            "learner": self.manager.get_state(),
            "replays": [r.get_state() for r in self.manager_replay.replays],
            "counts": dict(self.counts),
            "curve": list(self.curve),
            "worker_updates": self.updates_made,
        }
        atomic_write(path, lambda tmp: _dump(state, tmp))

    # Both ways back from a checkpoint pass here: Tune's resume (``load_checkpoint``) and
    # ``JointDDPG.from_checkpoint`` (the export of a finished run).
    @override(DDPG)
    def restore_from_path(self, path, *args, **kwargs) -> None:
        super().restore_from_path(path, *args, **kwargs)
        if kwargs.get("component") is None and not args:
            self._load_manager(os.path.join(str(path), MANAGER_FILE))

    def _load_manager(self, path: str) -> None:
        if os.path.isfile(path):
            with open(path, "rb") as f:
                state = pickle.load(f)
            self.manager.set_state(state["learner"])
            for replay, saved in zip(self.manager_replay.replays, state["replays"]):
                replay.set_state(saved)
            self.counts = state["counts"]
            self.curve = state["curve"]
            self.updates_made = state["worker_updates"]
            self._push_manager()


def _dump(state: dict, tmp: str) -> None:
    with open(tmp, "wb") as f:
        pickle.dump(state, f, protocol=pickle.HIGHEST_PROTOCOL)
