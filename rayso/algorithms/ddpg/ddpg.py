"""DDPG: Deep Deterministic Policy Gradient (Lillicrap et al., 2016, arXiv:1509.02971).

DDPG extends SAC the way RLlib's own TQC does: it reuses SAC's (and DQN's) off-policy
machinery -- episode replay buffers, ``training_step``, the next-observation learner
connector, the Polyak target update in ``DQNLearner.after_gradient_based_update`` -- and
replaces only what differs:

- the RLModule: a deterministic tanh actor ``mu(o)`` and one Q critic ``Q(o, a)``, each with
  a target copy; exploration adds Gaussian (or Ornstein-Uhlenbeck) noise whose scale decays
  linearly with the env steps sampled; inference is greedy (``mu(o)``);
- the Learner: critic to ``r + gamma^n (1 - done) Q'(o', mu'(o'))`` (MSE), actor ascends
  ``Q(o, mu(o))``; no entropy term.

Two switches make the update path fast on a CPU without changing its maths:

- ``flat_replay``: the training step replays 1-step transitions from flat per-module NumPy
  ring buffers (``flat_replay.py``) and hands the learner a ready train batch, instead of
  RLlib's episode replay plus learner connectors;
- ``stacked_update``: all modules of one architecture update in one batched step
  (``StackedDDPGTorchLearner``: stacked weights, ``baddbmm``, one Adam step and one Polyak
  update for all), instead of one small update per module.

Example:
    >>> from rayso.algorithms.ddpg import DDPGConfig
    >>> config = DDPGConfig().environment("Pendulum-v1").training(actor_lr=1e-4)
    >>> algo = config.build()  # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import torch
from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.algorithms.algorithm_config import AlgorithmConfig, NotProvided
from ray.rllib.algorithms.dqn.dqn import calculate_rr_weights
from ray.rllib.algorithms.sac.sac import SAC, SACConfig
from ray.rllib.core.learner import Learner
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.execution.rollout_ops import synchronous_parallel_sample
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import (
    ENV_RUNNER_RESULTS,
    ENV_RUNNER_SAMPLING_TIMER,
    LEARNER_RESULTS,
    LEARNER_UPDATE_TIMER,
    NUM_AGENT_STEPS_SAMPLED_LIFETIME,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
    REPLAY_BUFFER_ADD_DATA_TIMER,
    REPLAY_BUFFER_SAMPLE_TIMER,
    SYNCH_WORKER_WEIGHTS_TIMER,
    TD_ERROR_KEY,
    TIMERS,
)
from ray.rllib.utils.typing import RLModuleSpecType

from rayso.algorithms.ddpg.flat_replay import FlatTransitionReplay
from rayso.algorithms.ddpg.torch.ddpg_torch_learner import DDPGTorchLearner
from rayso.algorithms.ddpg.torch.default_ddpg_torch_rl_module import (
    ACTIVATIONS,
    DefaultDDPGTorchRLModule,
)
from rayso.algorithms.ddpg.torch.entity_net import check_choices
from rayso.algorithms.ddpg.torch.stacked_ddpg_torch_learner import StackedDDPGTorchLearner
from rayso.common.precision import PRECISIONS

NOISE_TYPES = ("gaussian", "ou")


class DDPGConfig(SACConfig):
    """Configuration for :class:`DDPG`.

    Defaults follow Chen & Heydari (2022) for what the paper fixes (actor 256x128, critic
    512x512x256, Adam with actor lr 1e-4 and critic lr 1e-3) and MADDPG's MPE settings
    (Lowe et al., 2017) for what it leaves open (gamma 0.95, tau 0.01). They are the algorithm's
    defaults for standalone use; the study's values live in ``tune_configs/tier1.yaml`` (``ddpg:``),
    which Tier I sets key by key (``rayso.tier1.train.build_ddpg_config``).
    """

    def __init__(self, algo_class=None):
        super().__init__(algo_class=algo_class or DDPG)

        # Networks (paper): fully connected, ReLU; the actor ends in tanh so actions stay
        # in [-1, 1], which RLlib's action normalisation maps onto the env's Box bounds.
        self.actor_hiddens = [256, 128]
        self.critic_hiddens = [512, 512, 256]
        self.activation = "relu"
        # "mlp" (paper) over the observation vector, or "set": the agent's own state beside the
        # landmarks and agents it sees as two sets (``entity_net``), the first `landmarks` pairs
        # after the own state being landmarks; `entity_hiddens` the per-entity layers;
        # `entity_pool` how each set is pooled ("mean", or "mean_max": the mean beside the max);
        # `entity_features` what each entity carries ("position", or "relational": also its
        # distances to the agent and to the nearest entity in view of the other kind).
        self.encoder = "mlp"
        self.entity_hiddens = [64]
        self.entity_pool = "mean"
        self.entity_features = "position"
        self.landmarks = 0
        self.actor_lr = 1e-4
        self.critic_lr = 1e-3
        self.lr = None  # DDPG uses `actor_lr` / `critic_lr` only (SAC's rule).

        # Off-policy learning.
        self.gamma = 0.95
        self.tau = 0.01
        self.twin_q = False  # one critic: this is DDPG, not TD3
        self.train_batch_size_per_learner = 256
        self.replay_buffer_config = {"type": "EpisodeReplayBuffer", "capacity": int(1e6)}
        self.num_steps_sampled_before_learning_starts = 1000
        # Gradient updates per sampled env step; None keeps RLlib's native ratio (one update
        # per `training_step`). Translated into RLlib's `training_intensity`.
        self.updates_per_step: float | None = None

        # Exploration: std of the noise added to mu(o) in normalised action units, decayed
        # linearly from `exploration_noise` to `final_exploration_noise` over
        # `exploration_noise_steps` env steps; uniform random actions for the first
        # `initial_random_steps` env steps.
        self.noise_type = "gaussian"
        self.exploration_noise = 0.3
        self.final_exploration_noise = 0.05
        self.exploration_noise_steps = 100_000
        self.ou_theta = 0.15
        self.initial_random_steps = 1000

        # The fast update path (see the module docstring) and the torch intra-op threads of
        # the algorithm's process (None: leave torch's setting alone).
        self.flat_replay = False
        self.stacked_update = False
        self.torch_threads: int | None = None
        # MADDPG's critic (Lowe et al., 2017): each module's critic reads every module's
        # observation and action during training; the actors still read their own observation,
        # so execution stays decentralised. Needs the fast path (one group, joint replay rows).
        self.centralised_critic = False
        # The stacked update's arithmetic (rayso.common.precision): "bf16" runs the hidden
        # layers' matmuls in bfloat16, all else fp32; "auto" picks bf16 only on a CPU with
        # native bf16 matmul and with `bf16_validated` set (the recipe met design.md §2.6's
        # margins at bf16).
        self.precision = "fp32"
        self.bf16_validated = False

    @override(SACConfig)
    def training(
        self,
        *,
        actor_hiddens: Sequence[int] | None = NotProvided,
        critic_hiddens: Sequence[int] | None = NotProvided,
        activation: str | None = NotProvided,
        encoder: str | None = NotProvided,
        entity_hiddens: Sequence[int] | None = NotProvided,
        entity_pool: str | None = NotProvided,
        entity_features: str | None = NotProvided,
        landmarks: int | None = NotProvided,
        updates_per_step: float | None = NotProvided,
        noise_type: str | None = NotProvided,
        exploration_noise: float | None = NotProvided,
        final_exploration_noise: float | None = NotProvided,
        exploration_noise_steps: int | None = NotProvided,
        ou_theta: float | None = NotProvided,
        initial_random_steps: int | None = NotProvided,
        flat_replay: bool | None = NotProvided,
        stacked_update: bool | None = NotProvided,
        torch_threads: int | None = NotProvided,
        centralised_critic: bool | None = NotProvided,
        precision: str | None = NotProvided,
        bf16_validated: bool | None = NotProvided,
        **kwargs,
    ) -> DDPGConfig:
        """Sets the training-related configuration.

        Args:
            actor_hiddens: Hidden layer sizes of the actor mu(o).
            critic_hiddens: Hidden layer sizes of the critic Q(o, a).
            activation: Hidden activation, a name of ``ACTIVATIONS`` (``default_ddpg_torch_rl_module``).
            encoder: "mlp" (the observation as one vector) or "set" (own state beside the sets of
                landmarks and agents in view, ``entity_net``); "set" is decentralised only.
            entity_hiddens: Per-entity layer sizes of the "set" encoder.
            entity_pool: How the "set" encoder pools each set: "mean" or "mean_max".
            entity_features: What each entity carries in the "set" encoder: "position" or
                "relational".
            landmarks: How many entity pairs after the own state are landmarks ("set").
            updates_per_step: Gradient updates per sampled env step (e.g. 1.0: one update
                per step; 1/50: one update per 50-step game). None: RLlib's native ratio.
            noise_type: "gaussian" (independent per step) or "ou" (Ornstein-Uhlenbeck).
            exploration_noise: Initial noise std, in normalised action units.
            final_exploration_noise: Noise std after `exploration_noise_steps`.
            exploration_noise_steps: Env steps over which the std decays linearly.
            ou_theta: Mean-reversion rate of the OU process.
            initial_random_steps: Env steps of uniform random actions at the start.
            flat_replay: Replay flat 1-step transitions (no episode objects, no learner
                connectors at update time).
            stacked_update: Update all modules of one architecture in one batched step.
            torch_threads: torch intra-op threads of the algorithm's process (learner and
                local EnvRunner), or None.
            centralised_critic: Critics read all modules' observations and actions
                (MADDPG, training only); needs `flat_replay` and `stacked_update`.
            precision: "fp32", "bf16" (the hidden layers' matmuls in bfloat16) or "auto";
                bf16 needs `stacked_update`.
            bf16_validated: Whether bf16 has been validated for this recipe (read by "auto").
            **kwargs: Passed on to `SACConfig.training()` (gamma, tau, actor_lr, ...).
        """
        super().training(**kwargs)
        for name, value in (
            ("actor_hiddens", actor_hiddens),
            ("critic_hiddens", critic_hiddens),
            ("activation", activation),
            ("encoder", encoder),
            ("entity_hiddens", entity_hiddens),
            ("entity_pool", entity_pool),
            ("entity_features", entity_features),
            ("landmarks", landmarks),
            ("updates_per_step", updates_per_step),
            ("noise_type", noise_type),
            ("exploration_noise", exploration_noise),
            ("final_exploration_noise", final_exploration_noise),
            ("exploration_noise_steps", exploration_noise_steps),
            ("ou_theta", ou_theta),
            ("initial_random_steps", initial_random_steps),
            ("flat_replay", flat_replay),
            ("stacked_update", stacked_update),
            ("torch_threads", torch_threads),
            ("centralised_critic", centralised_critic),
            ("precision", precision),
            ("bf16_validated", bf16_validated),
        ):
            if value is not NotProvided:
                setattr(self, name, list(value) if name.endswith("hiddens") else value)
        return self

    @property
    def noise_schedule(self) -> list[list[float]]:
        """The noise std as an RLlib piecewise-linear schedule over env steps."""
        return [
            [0, self.exploration_noise],
            [max(int(self.exploration_noise_steps), 1), self.final_exploration_noise],
        ]

    @override(AlgorithmConfig)
    def validate(self) -> None:
        # RLlib's `training_intensity` is derived, so set it before the parent checks run.
        if self.updates_per_step is not None:
            if not self.updates_per_step > 0:
                raise ValueError(f"`updates_per_step` must be > 0, got {self.updates_per_step}")
            self.training_intensity = self.updates_per_step * self.total_train_batch_size
        super().validate()

        for name in ("actor_hiddens", "critic_hiddens"):
            sizes = getattr(self, name)
            if not sizes or any(not isinstance(s, int) or s < 1 for s in sizes):
                raise ValueError(f"`{name}` must be a non-empty list of positive ints, got {sizes}")
        if self.encoder not in ("mlp", "set"):
            raise ValueError(f"`encoder` must be mlp or set, got {self.encoder!r}")
        if self.encoder == "set":
            sizes = self.entity_hiddens
            if not sizes or any(not isinstance(s, int) or s < 1 for s in sizes):
                raise ValueError(f"`entity_hiddens` must be a non-empty list of positive ints, got {sizes}")
            if self.centralised_critic:
                raise ValueError("`encoder` = set is decentralised: drop `centralised_critic`")
            check_choices(self.entity_pool, self.entity_features)
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"`activation` must be one of {', '.join(ACTIVATIONS)}, got {self.activation!r}")
        for name in ("actor_lr", "critic_lr"):
            value = getattr(self, name)
            if not callable(value) and not isinstance(value, (list, tuple)) and not value > 0:
                raise ValueError(f"`{name}` must be > 0, got {value}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"`gamma` must be in [0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"`tau` must be in (0, 1], got {self.tau}")
        if self.twin_q:
            raise ValueError("`twin_q` must be False: DDPG has a single critic")
        if self.noise_type not in NOISE_TYPES:
            raise ValueError(f"`noise_type` must be one of {NOISE_TYPES}, got {self.noise_type!r}")
        for name in ("exploration_noise", "final_exploration_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"`{name}` must be >= 0, got {getattr(self, name)}")
        if self.exploration_noise_steps < 0:
            raise ValueError(f"`exploration_noise_steps` must be >= 0, got {self.exploration_noise_steps}")
        if not 0.0 < self.ou_theta <= 1.0:
            raise ValueError(f"`ou_theta` must be in (0, 1], got {self.ou_theta}")
        if self.initial_random_steps < 0:
            raise ValueError(f"`initial_random_steps` must be >= 0, got {self.initial_random_steps}")
        if self.torch_threads is not None and not (isinstance(self.torch_threads, int) and self.torch_threads >= 1):
            raise ValueError(f"`torch_threads` must be None or an int >= 1, got {self.torch_threads!r}")
        if self.centralised_critic and not (self.flat_replay and self.stacked_update):
            raise ValueError(
                "`centralised_critic` needs `flat_replay` and `stacked_update` (the fast path): "
                "the critic trains on joint rows of all modules"
            )
        if self.precision not in PRECISIONS:
            raise ValueError(f"`precision` must be one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        if self.precision == "bf16" and not self.stacked_update:
            raise ValueError("`precision` bf16 needs `stacked_update=True` (the stacked learner runs it)")
        if self.stacked_update and self.grad_clip is not None:
            raise ValueError("`grad_clip` is not supported with `stacked_update=True`")
        if self.train_batch_size_per_learner < 1:
            raise ValueError(f"`train_batch_size_per_learner` must be >= 1, got {self.train_batch_size_per_learner}")

    @override(SACConfig)
    def get_default_rl_module_spec(self) -> RLModuleSpecType:
        if self.framework_str != "torch":
            raise ValueError(f"`framework` {self.framework_str!r} is not supported; use torch")

        return RLModuleSpec(module_class=DefaultDDPGTorchRLModule)

    @override(SACConfig)
    def get_default_learner_class(self) -> type[Learner] | str:
        if self.framework_str != "torch":
            raise ValueError(f"`framework` {self.framework_str!r} is not supported; use torch")
        if self.stacked_update:
            return StackedDDPGTorchLearner

        return DDPGTorchLearner

    @property
    @override(SACConfig)
    def _model_config_auto_includes(self):
        return super()._model_config_auto_includes | {
            "actor_hiddens": list(self.actor_hiddens),
            "critic_hiddens": list(self.critic_hiddens),
            "activation": self.activation,
            "encoder": self.encoder,
            "entity_hiddens": list(self.entity_hiddens),
            "entity_pool": self.entity_pool,
            "entity_features": self.entity_features,
            "landmarks": self.landmarks,
            "noise_type": self.noise_type,
            "noise_schedule": self.noise_schedule,
            "ou_theta": self.ou_theta,
            "initial_random_steps": self.initial_random_steps,
            # How many modules' (obs, action) the critic reads: 1 (DDPG) or all (MADDPG).
            "critic_modules": len(self.policies) if self.centralised_critic else 1,
        }


class DDPG(SAC):
    """DDPG: SAC's training loop with a deterministic actor and a single critic."""

    @classmethod
    @override(Algorithm)
    def get_default_config(cls) -> DDPGConfig:
        return DDPGConfig()

    @override(SAC)
    def setup(self, config) -> None:
        if config.torch_threads:
            torch.set_num_threads(config.torch_threads)
        super().setup(config)
        self.updates_made = 0  # gradient updates of the flat path (each of every module)
        if config.flat_replay:
            self.transitions = FlatTransitionReplay(config.replay_buffer_config["capacity"], seed=config.seed)

    # The flat replay rides in the checkpoint (RLlib's own buffer is left out of it, as
    # `store_buffer_in_checkpoints` is off): a resumed run keeps its replay history instead of
    # refilling an empty buffer. A checkpoint from before this file existed restores without it.
    REPLAY_FILE = "flat_replay.npz"

    @override(Algorithm)
    def save_checkpoint(self, checkpoint_dir: str) -> None:
        super().save_checkpoint(checkpoint_dir)
        if self.config.flat_replay:
            self.transitions.save(os.path.join(checkpoint_dir, self.REPLAY_FILE))

    @override(Algorithm)
    def load_checkpoint(self, checkpoint_dir: str) -> None:
        super().load_checkpoint(checkpoint_dir)
        path = os.path.join(checkpoint_dir, self.REPLAY_FILE)
        if self.config.flat_replay and os.path.isfile(path):
            self.transitions.load(path)

    @override(SAC)
    def training_step(self) -> None:
        if not self.config.flat_replay:
            return super().training_step()
        return self._training_step_flat()

    def _updates_this_step(self, train_weight: int) -> int:
        """The gradient updates of a training step that learns: RLlib's ratio (``training_intensity``
        through ``calculate_rr_weights``). A subclass may count them otherwise."""
        return train_weight

    def _training_step_flat(self) -> None:
        """DQN's new-API training step (same update ratio, timers and metrics) over the flat
        transition replay: the learner gets a ready MultiAgentBatch, no episodes."""
        store_weight, train_weight = calculate_rr_weights(self.config)
        for _ in range(store_weight):
            with self.metrics.log_time((TIMERS, ENV_RUNNER_SAMPLING_TIMER)):
                episodes, runner_results = synchronous_parallel_sample(
                    worker_set=self.env_runner_group,
                    concat=True,
                    sample_timeout_s=self.config.sample_timeout_s,
                    _uses_new_env_runners=True,
                    _return_metrics=True,
                )
            self.metrics.aggregate(runner_results, key=ENV_RUNNER_RESULTS)
            with self.metrics.log_time((TIMERS, REPLAY_BUFFER_ADD_DATA_TIMER)):
                self.transitions.add_episodes(episodes)

        steps = self.metrics.peek((ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME), default=0)
        batch_size = self.config.total_train_batch_size
        # A run restored from a checkpoint without the replay (older than REPLAY_FILE) waits
        # until every module holds `num_steps_sampled_before_learning_starts` transitions again.
        starts = self.config.num_steps_sampled_before_learning_starts
        if steps < starts or not self.transitions.ready(max(batch_size, starts)):
            return
        train_weight = self._updates_this_step(train_weight)
        timesteps = {
            NUM_ENV_STEPS_SAMPLED_LIFETIME: steps,
            NUM_AGENT_STEPS_SAMPLED_LIFETIME: self.metrics.peek(
                (ENV_RUNNER_RESULTS, NUM_AGENT_STEPS_SAMPLED_LIFETIME), default={}
            ),
        }
        sampled = {}
        for k in range(train_weight):
            with self.metrics.log_time((TIMERS, REPLAY_BUFFER_SAMPLE_TIMER)):
                sampled = self.transitions.sample(batch_size, joint=self.config.centralised_critic)
                batch = MultiAgentBatch({mid: SampleBatch(cols) for mid, cols in sampled.items()}, env_steps=batch_size)
            with self.metrics.log_time((TIMERS, LEARNER_UPDATE_TIMER)):
                # The learner's metrics are reduced once per round, after its last update
                # (~10 ms per reduce at these sizes), not after every update.
                last = k == train_weight - 1
                results = self.learner_group.update(batch=batch, timesteps=timesteps, _no_metrics_reduce=not last)
                if last:
                    for res in results:  # per-sample TD errors feed priorities, which we do not keep
                        for module_results in res.values():
                            if isinstance(module_results, dict):
                                module_results.pop(TD_ERROR_KEY, None)
                    self.metrics.aggregate(results, key=LEARNER_RESULTS)
        self.updates_made += train_weight
        if not sampled:
            return
        with self.metrics.log_time((TIMERS, SYNCH_WORKER_WEIGHTS_TIMER)):
            self.env_runner_group.sync_weights(
                from_worker_or_learner_group=self.learner_group, policies=list(sampled), inference_only=True
            )
