"""Tier II: train the DQN resource manager over the frozen Tier I workers.

config (tune_configs/tier2.yaml) -> RLlib ``DQNConfig`` on the single-agent EnvRunner, which
samples ``ManagerVectorEnv`` through gymnasium's ``vector_entry_point`` (64 worlds per call, one
batched worker forward per step) -> ``algo.train()`` until the game budget is spent (callable
from a Tune function trainable: ``on_result`` gets every iteration's metrics) -> the Q module
saved alone under ``<out>/manager`` (``RLModule.from_checkpoint`` restores it) and
``<out>/tier2.json`` (config, workers checkpoint, training curve).

On the single-agent runner RLlib names the module ``default_policy``; the saved folder is the
manager's name, ``manager``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from rayso.config import CONFIG_DIR, build, deep_merge, load_profile, require, to_dict
from rayso.env.config import EnvConfig
from rayso.manager_env import ENV_NAME, EVAL_SEED_BASE, RANDOM_INIT, SCRIPTED, register_manager_env, resolve_workers
from rayso.managers import MODULE_DIR

RUN_INFO = "tier2.json"
# Flat override shortcuts (what a sweep varies) -> their place in the config.
SHORTCUTS = {
    "w": ("env", "weight"), "weight": ("env", "weight"),
    "vision_cost": ("env", "vision_cost"), "comm_cost": ("env", "comm_cost"),
    "seed": ("tier2", "seed"), "games": ("tier2", "games"),
}


@dataclass(frozen=True)
class RunSettings:
    games: int = 30_000
    num_envs: int = 64
    seed: int = 0
    workers_seed: int = 0

    def __post_init__(self) -> None:
        require(self.games >= 1, "tier2.games", f"must be >= 1, got {self.games}")
        require(self.num_envs >= 1, "tier2.num_envs", f"must be >= 1, got {self.num_envs}")
        require(0 <= self.seed < EVAL_SEED_BASE, "tier2.seed", f"must lie in [0, {EVAL_SEED_BASE}), got {self.seed}")


@dataclass(frozen=True)
class DQNSettings:
    hiddens: tuple[int, ...] = (256, 128)
    lr: float = 1e-4
    gamma: float = 0.95
    epsilon_start: float = 1.0
    epsilon_floor: float = 0.02
    epsilon_games: int = 10_000
    target_update_steps: int = 2_000
    tau: float = 1.0
    buffer_size: int = 100_000
    batch_size: int = 256
    learning_starts: int = 3_200
    training_intensity: float = 8.0
    double_q: bool = True
    dueling: bool = False
    n_step: int = 1
    grad_clip: float = 10.0

    def __post_init__(self) -> None:
        require(len(self.hiddens) >= 1 and all(h >= 1 for h in self.hiddens), "dqn.hiddens",
                f"must be a non-empty list of positive sizes, got {list(self.hiddens)}")
        require(self.lr > 0, "dqn.lr", f"must be > 0, got {self.lr}")
        require(0 < self.gamma <= 1, "dqn.gamma", f"must lie in (0, 1], got {self.gamma}")
        for key in ("epsilon_start", "epsilon_floor"):
            v = getattr(self, key)
            require(0 <= v <= 1, f"dqn.{key}", f"must lie in [0, 1], got {v}")
        require(self.epsilon_floor <= self.epsilon_start, "dqn.epsilon_floor", "must be <= `dqn.epsilon_start`")
        require(self.epsilon_games >= 1, "dqn.epsilon_games", f"must be >= 1, got {self.epsilon_games}")
        require(self.target_update_steps >= 1, "dqn.target_update_steps", f"must be >= 1, got {self.target_update_steps}")
        require(0 < self.tau <= 1, "dqn.tau", f"must lie in (0, 1], got {self.tau}")
        require(self.batch_size >= 1, "dqn.batch_size", f"must be >= 1, got {self.batch_size}")
        require(self.buffer_size >= self.batch_size, "dqn.buffer_size", "must be >= `dqn.batch_size`")
        require(self.learning_starts >= 0, "dqn.learning_starts", f"must be >= 0, got {self.learning_starts}")
        require(self.training_intensity > 0, "dqn.training_intensity", f"must be > 0, got {self.training_intensity}")
        require(self.n_step >= 1, "dqn.n_step", f"must be >= 1, got {self.n_step}")
        require(self.grad_clip > 0, "dqn.grad_clip", f"must be > 0, got {self.grad_clip}")


@dataclass(frozen=True)
class EvalSettings:
    games: int = 1_000
    seed: int = EVAL_SEED_BASE

    def __post_init__(self) -> None:
        require(self.games >= 1, "eval.games", f"must be >= 1, got {self.games}")
        require(self.seed >= EVAL_SEED_BASE, "eval.seed",
                f"must be >= {EVAL_SEED_BASE} (training worlds use seeds below it), got {self.seed}")


@dataclass(frozen=True)
class Tier2Config:
    env: EnvConfig = field(default_factory=EnvConfig)
    tier2: RunSettings = field(default_factory=RunSettings)
    dqn: DQNSettings = field(default_factory=DQNSettings)
    eval: EvalSettings = field(default_factory=EvalSettings)

    @classmethod
    def load(cls, profile: str = "quick", path: str | Path | None = None,
             overrides: Mapping[str, Any] | None = None) -> "Tier2Config":
        """A profile of tier2.yaml with ``overrides`` merged over it.

        ``overrides`` is nested like the YAML (``{"env": {"weight": 10}}``) or uses the flat
        shortcuts ``w``, ``vision_cost``, ``comm_cost``, ``seed``, ``games``."""
        data = load_profile(path or CONFIG_DIR / "tier2.yaml", profile)
        return build(cls, deep_merge(data, expand_overrides(overrides)))

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    @property
    def env_steps(self) -> int:
        return self.tier2.games * self.env.max_steps


def expand_overrides(overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    nested: dict[str, Any] = {}
    for key, value in (overrides or {}).items():
        if key in SHORTCUTS:
            section, name = SHORTCUTS[key]
            nested = deep_merge(nested, {section: {name: value}})
        elif isinstance(value, Mapping):
            nested = deep_merge(nested, {key: dict(value)})
        else:
            raise ValueError(f"unknown override `{key}` (use a section mapping or one of "
                             f"{', '.join(SHORTCUTS)})")
    return nested


def default_paths(profile: str) -> tuple[Path, Path]:
    """(Tier I checkpoint, Tier II checkpoint) of a profile: checkpoints/<profile>/tier{1,2}."""
    root = Path("checkpoints") / profile
    return root / "tier1", root / "tier2"


def workers_spec(workers: str | os.PathLike) -> str:
    """A Tier I folder as an absolute path (env runners may run elsewhere), or a scripted name."""
    return str(workers) if str(workers) in (RANDOM_INIT, *SCRIPTED) else str(Path(workers).resolve())


def env_config(cfg: Tier2Config, workers: str | os.PathLike) -> dict[str, Any]:
    """The RLlib env_config of the manager env: the world, the costs and w, and the workers."""
    return {**to_dict(cfg.env), "workers": workers_spec(workers), "workers_seed": cfg.tier2.workers_seed}


def build_dqn_config(cfg: Tier2Config, workers_path: str | os.PathLike):
    """The DQNConfig of Tier II: single-agent runner over the native vector env."""
    from ray.rllib.algorithms.dqn import DQNConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    from rayso.algorithms.adam import fused_adam_dqn_learner_class

    register_manager_env()
    d, run, env = cfg.dqn, cfg.tier2, cfg.env
    # Only the capacity is read (by ManagerDQN's TransitionReplay); the type keeps DQN's
    # config validation happy.
    replay = {"type": "EpisodeReplayBuffer", "capacity": d.buffer_size}
    return (
        DQNConfig(algo_class=_manager_dqn_class())
        .environment(ENV_NAME, env_config=env_config(cfg, workers_path))
        .framework("torch")
        .env_runners(
            env_runner_cls=_manager_runner_class(),  # RLlib's runner, lean loop over the vector env
            num_env_runners=0,  # sample in the trainer's process: the vector env is the parallelism
            num_envs_per_env_runner=run.num_envs,
            gym_env_vectorize_mode="vector_entry_point",
            rollout_fragment_length=env.max_steps,  # whole games: n-step returns are never cut
        )
        .learners(num_learners=0, learner_class=fused_adam_dqn_learner_class())  # RLlib's DQN learner, fused Adam
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(d.hiddens), fcnet_activation="relu",
                                                   head_fcnet_hiddens=[]))
        .training(
            lr=d.lr,
            gamma=d.gamma,
            train_batch_size_per_learner=d.batch_size,
            replay_buffer_config=replay,
            epsilon=[(0, d.epsilon_start), (d.epsilon_games * env.max_steps, d.epsilon_floor)],
            target_network_update_freq=d.target_update_steps,
            tau=d.tau,
            num_steps_sampled_before_learning_starts=d.learning_starts,
            training_intensity=d.training_intensity,
            double_q=d.double_q,
            dueling=d.dueling,
            n_step=d.n_step,
            grad_clip=d.grad_clip,
        )
        # One iteration = 200 games: a progress line every few seconds.
        .reporting(min_time_s_per_iteration=0, min_sample_timesteps_per_iteration=200 * env.max_steps,
                   metrics_num_episodes_for_smoothing=200)
        .debugging(seed=run.seed, log_level="ERROR")
    )


def manager_module_spec(cfg: Tier2Config, inference_only: bool = True):
    """The RLModuleSpec of the manager's Q module (Box(N*D) -> 4 Q values), without an env."""
    from ray.rllib.core import DEFAULT_MODULE_ID

    from rayso.manager_env import manager_spaces

    spaces = manager_spaces(cfg.env)
    return build_dqn_config(cfg, RANDOM_INIT).get_rl_module_spec(
        spaces={DEFAULT_MODULE_ID: spaces, "__env_single__": spaces}, inference_only=inference_only)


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
            ret[valid] += self.gamma ** k * rewards[(idx + k)[valid]]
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
            self.add_chunk(np.asarray(ep.get_observations(), dtype=np.float32), actions,
                           np.asarray(ep.get_rewards(), dtype=np.float64), bool(ep.is_terminated))
            added += len(actions)
        return added

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        i = self.rng.integers(0, self.size, batch_size)
        return {"obs": self.obs[i], "new_obs": self.next_obs[i], "actions": self.actions[i],
                "rewards": self.rewards[i], "terminateds": self.terminateds[i],
                "n_step": self.steps[i], "weights": np.ones(batch_size, np.float32)}


def _manager_runner_class():
    from rayso.manager_runner import ManagerEnvRunner

    return ManagerEnvRunner


def update_stamp(steps: int, sampled: int, k: int, updates: int) -> int:
    """The env-step stamp of update ``k`` (0-based) of ``updates`` made after a round that sampled
    ``sampled`` steps and brought the lifetime count to ``steps``: the round's steps spread evenly,
    the last update carrying ``steps``."""
    return steps - sampled + (k + 1) * sampled // updates


def _manager_dqn_class():
    """``ManagerDQN(DQN)``, built lazily so that importing this module does not import Ray."""
    from ray.rllib.algorithms.dqn import DQN
    from ray.rllib.core import DEFAULT_MODULE_ID
    from ray.rllib.execution.rollout_ops import synchronous_parallel_sample
    from ray.rllib.utils.annotations import override
    from ray.rllib.utils.metrics import (ENV_RUNNER_RESULTS, LEARNER_RESULTS,
                                         NUM_AGENT_STEPS_SAMPLED_LIFETIME,
                                         NUM_ENV_STEPS_SAMPLED_LIFETIME)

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
                config.replay_buffer_config["capacity"], K, int(config.n_step), config.gamma, config.seed or 0)
            self._replay_credit = 0.0
            self._step = None  # DQNStep on the local learner, built on first use
            self.timers = {"sample_s": 0.0, "update_s": 0.0, "updates": 0}  # bench/tier2_throughput.py

        @override(DQN)
        def training_step(self) -> None:
            t0 = time.perf_counter()
            episodes, runner_metrics = synchronous_parallel_sample(
                worker_set=self.env_runner_group, concat=True, sample_timeout_s=self.config.sample_timeout_s,
                _uses_new_env_runners=True, _return_metrics=True)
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
                from rayso.dqn_update import DQNStep

                self._step = DQNStep(self.learner_group._learner, DEFAULT_MODULE_ID)
            t0 = time.perf_counter()
            for k in range(updates):
                # Update k of this round is stamped with the env steps sampled "by then", the
                # round's steps spread evenly over its updates: RLlib copies the target once the
                # stamp is `target_network_update_freq` past the last copy, so the period holds
                # per gradient update (one shared stamp would copy once per round at most).
                stamp = update_stamp(steps, sampled, k, updates)
                timesteps = {NUM_ENV_STEPS_SAMPLED_LIFETIME: stamp, NUM_AGENT_STEPS_SAMPLED_LIFETIME: stamp}
                # RLlib's DQN step on the learner's module and optimizer (rayso.dqn_update)
                self._step.step(self.transitions.sample(batch_size), timesteps)
            if updates:
                self.metrics.aggregate([self._step.results()], key=LEARNER_RESULTS)
                self.env_runner_group.sync_weights(from_worker_or_learner_group=self.learner_group,
                                                   policies=[DEFAULT_MODULE_ID], inference_only=True)
            self.timers["update_s"] += time.perf_counter() - t0
            self.timers["updates"] += updates

    return ManagerDQN


def _save_module(module, out: Path) -> Path:
    """Save the module alone under ``out/manager`` (replace atomically: write beside, swap)."""
    target = out / MODULE_DIR
    tmp = out / f".{MODULE_DIR}.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    module.save_to_path(str(tmp.resolve()))
    old = out / f".{MODULE_DIR}.old"
    if target.exists():
        if old.exists():
            shutil.rmtree(old)
        os.replace(target, old)
    os.replace(tmp, target)
    if old.exists():
        shutil.rmtree(old)
    return target


def train(cfg: Tier2Config, workers_path: str | os.PathLike, out_dir: str | os.PathLike,
          progress: bool = True, on_result: Callable[[dict], None] | None = None) -> Path:
    """Train the manager for ``cfg.tier2.games`` games; returns ``out_dir`` (a Tier II checkpoint
    that ``load_manager`` reads). Validates the workers before anything starts."""
    import ray

    from rayso.io import write_json
    from rayso.manager_env import single_thread_torch

    out = Path(out_dir)
    # Fail now, naming the checkpoint, not later inside RLlib.
    resolve_workers(workers_spec(workers_path), cfg.env, cfg.tier2.workers_seed)
    single_thread_torch()
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    algo = build_dqn_config(cfg, workers_path).build_algo()
    target, t0, curve = cfg.env_steps, time.time(), []
    try:
        steps = 0
        while steps < target:
            result = algo.train()
            runners = result.get("env_runners", {})
            steps = int(runners.get("num_env_steps_sampled_lifetime", 0))
            row = {
                "iteration": int(result.get("training_iteration", len(curve) + 1)),
                "games": steps // cfg.env.max_steps,
                "env_steps": steps,
                "episode_return_mean": float(runners.get("episode_return_mean", float("nan"))),
                "time_s": round(time.time() - t0, 2),
            }
            curve.append(row)
            if on_result is not None:
                on_result({**row, "training_iteration": row["iteration"]})
            if progress:
                print(f"  iter {row['iteration']:4d}  games {row['games']:7d}/{cfg.tier2.games}  "
                      f"return {row['episode_return_mean']:8.2f}  {row['time_s']:7.1f} s", flush=True)
        out.mkdir(parents=True, exist_ok=True)
        _save_module(algo.get_module(), out)
        timers = {k: round(v, 2) for k, v in algo.timers.items()}
    finally:
        algo.stop()
    write_json(out / RUN_INFO, {
        "config": cfg.to_dict(),
        "workers_checkpoint": workers_spec(workers_path),
        "module": MODULE_DIR,
        "rllib_module_id": "default_policy",
        "games_trained": curve[-1]["games"] if curve else 0,
        "wall_s": round(time.time() - t0, 1),
        "timers": timers,  # seconds sampling (incl. replay inserts) and updating, number of updates
        "curve": curve,
    })
    return out


def read_run_info(path: str | os.PathLike) -> dict[str, Any]:
    """``<path>/tier2.json`` or a ``ValueError`` naming the checkpoint."""
    path = Path(path)
    info = path / RUN_INFO
    if not info.is_file():
        raise ValueError(f"Tier II checkpoint `{path}` has no {RUN_INFO} (missing or not a Tier II run)")
    try:
        data = json.loads(info.read_text())
        data["config"]["env"]
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"Tier II checkpoint `{path}` is corrupt: {type(err).__name__}: {err}") from None
    return data


def load_manager(path: str | os.PathLike):
    """A Tier II checkpoint -> the greedy manager ``(full_obs (B, N*D), t (B,)) -> (B,)``."""
    from rayso.managers import load_learned

    return load_learned(path)


def main(args: argparse.Namespace) -> Path:
    """``rayso train-manager``."""
    cfg = Tier2Config.load(args.profile, args.config)
    workers_default, out_default = default_paths(args.profile)
    workers = args.workers or str(workers_default)
    out = Path(args.out) if args.out else out_default
    print(f"Tier II ({args.profile}): DQN {list(cfg.dqn.hiddens)} over frozen workers `{workers}`, "
          f"{cfg.tier2.games} games x {cfg.env.max_steps} steps in {cfg.tier2.num_envs} worlds, "
          f"w = {cfg.env.weight}, c_v = {cfg.env.vision_cost}, c_c = {cfg.env.comm_cost}")
    train(cfg, workers, out, progress=True)
    print(f"manager checkpoint: {out.resolve()}")
    return out
