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
import json
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import ray
from ray.rllib.algorithms.dqn import DQNConfig
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

from rayso.algorithms.dqn.dqn import ManagerDQN
from rayso.algorithms.dqn.torch.fused_adam_dqn_torch_learner import FusedAdamDQNTorchLearner
from rayso.common.config import to_dict
from rayso.common.io import write_json
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import (
    ENV_NAME,
    RANDOM_INIT,
    SCRIPTED,
    manager_spaces,
    register_manager_env,
    resolve_workers,
    single_thread_torch,
)
from rayso.tier2.managers import MODULE_DIR, RUN_INFO, load_learned
from rayso.tier2.runner import ManagerEnvRunner
from rayso.tier2.team_env import TEAM_ENV_NAME, module_ids, register_team_env, unit_id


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


def epsilon_schedule(cfg: Tier2Config) -> list[tuple[int, float]]:
    """RLlib's piecewise-linear epsilon endpoints: start at env step 0, the floor from
    ``epsilon_games`` games on."""
    d = cfg.dqn
    return [(0, d.epsilon_start), (d.epsilon_games * cfg.env.max_steps, d.epsilon_floor)]


def run_info(
    cfg: Tier2Config, workers_path, games_trained: int, wall_s: float, timers: dict, curve: list, **extra
) -> dict[str, Any]:
    """The contents of ``tier2.json``: what a Tier II checkpoint was trained on and how."""
    return {
        "config": cfg.to_dict(),
        "workers_checkpoint": workers_spec(workers_path),
        "module": MODULE_DIR,
        "rllib_module_id": "default_policy" if cfg.team.single else "per manager (tier2.groups)",
        "games_trained": games_trained,
        "wall_s": round(wall_s, 1),
        "timers": timers,  # seconds sampling (incl. replay inserts) and updating, number of updates
        "curve": curve,
        **extra,
    }


def q_model_config(cfg: Tier2Config) -> DefaultModelConfig:
    """The Q network of ``dqn.hiddens``: ReLU layers, one linear output per option."""
    return DefaultModelConfig(fcnet_hiddens=list(cfg.dqn.hiddens), fcnet_activation="relu", head_fcnet_hiddens=[])


def dqn_training(cfg: Tier2Config) -> dict[str, Any]:
    """``DQNConfig.training`` arguments of the ``dqn`` section (all but the replay buffer)."""
    d = cfg.dqn
    return dict(
        lr=d.lr,
        gamma=d.gamma,
        train_batch_size_per_learner=d.batch_size,
        epsilon=epsilon_schedule(cfg),
        target_network_update_freq=d.target_update_steps,
        tau=d.tau,
        num_steps_sampled_before_learning_starts=d.learning_starts,
        training_intensity=d.training_intensity,
        double_q=d.double_q,
        dueling=d.dueling,
        n_step=d.n_step,
        grad_clip=d.grad_clip,
    )


def team_dqn_config(cfg: Tier2Config, workers: str) -> DQNConfig:
    """RLlib's multi-agent DQN over ``ManagerTeamEnv`` (several managers): the single manager's
    hyperparameters, one module per manager id (``module_ids``) and the policy mapping."""
    register_team_env()
    team = cfg.team
    ids = dict(zip([unit_id(m) for m in range(team.units)], module_ids(team)))
    return (
        DQNConfig()
        .environment(TEAM_ENV_NAME, env_config={"tier2_config": cfg.to_dict(), "workers": workers})
        .framework("torch")
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length=cfg.env.max_steps)
        .multi_agent(policies=set(ids.values()), policy_mapping_fn=lambda agent_id, *args, **kwargs: ids[agent_id])
        .rl_module(model_config=q_model_config(cfg))
        .training(
            replay_buffer_config={"type": "MultiAgentEpisodeReplayBuffer", "capacity": cfg.dqn.buffer_size},
            **dqn_training(cfg),
        )
        .reporting(min_time_s_per_iteration=0, min_sample_timesteps_per_iteration=10 * cfg.env.max_steps)
        .debugging(seed=cfg.tier2.seed, log_level="ERROR")
    )


def build_dqn_config(cfg: Tier2Config, workers_path: str | os.PathLike):
    """The DQNConfig of Tier II: single-agent runner over the native vector env."""
    register_manager_env()
    d, run, env = cfg.dqn, cfg.tier2, cfg.env
    # Only the capacity is read (by ManagerDQN's TransitionReplay); the type keeps DQN's
    # config validation happy.
    replay = {"type": "EpisodeReplayBuffer", "capacity": d.buffer_size}
    return (
        DQNConfig(algo_class=ManagerDQN)
        .environment(ENV_NAME, env_config=env_config(cfg, workers_path))
        .framework("torch")
        .env_runners(
            env_runner_cls=ManagerEnvRunner,  # RLlib's runner, lean loop over the vector env
            num_env_runners=0,  # sample in the trainer's process: the vector env is the parallelism
            num_envs_per_env_runner=run.num_envs,
            gym_env_vectorize_mode="vector_entry_point",
            rollout_fragment_length=env.max_steps,  # whole games: n-step returns are never cut
        )
        .learners(num_learners=0, learner_class=FusedAdamDQNTorchLearner)  # RLlib's DQN learner, fused Adam
        .rl_module(model_config=q_model_config(cfg))
        .training(replay_buffer_config=replay, **dqn_training(cfg))
        # One iteration = 200 games: a progress line every few seconds.
        .reporting(
            min_time_s_per_iteration=0,
            min_sample_timesteps_per_iteration=200 * env.max_steps,
            metrics_num_episodes_for_smoothing=200,
        )
        .debugging(seed=run.seed, log_level="ERROR")
    )


def manager_module_spec(cfg: Tier2Config, inference_only: bool = True, obs_dim: int | None = None):
    """The RLModuleSpec of the manager's Q module (Box(N*D) -> 4 Q values), without an env;
    ``obs_dim``: another input width (a unit of several managers, ``rayso.tier2.teams``)."""
    spaces = manager_spaces(cfg.env)
    if obs_dim is not None:
        spaces = (gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32), spaces[1])
    return build_dqn_config(cfg, RANDOM_INIT).get_rl_module_spec(
        spaces={DEFAULT_MODULE_ID: spaces, "__env_single__": spaces}, inference_only=inference_only
    )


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


def train(
    cfg: Tier2Config,
    workers_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    progress: bool = True,
    on_result: Callable[[dict], None] | None = None,
) -> Path:
    """Train the manager for ``cfg.tier2.games`` games; returns ``out_dir`` (a Tier II checkpoint
    that ``load_manager`` reads). Validates the workers before anything starts."""

    out = Path(out_dir)
    # Fail now, naming the checkpoint, not later inside RLlib.
    resolve_workers(workers_spec(workers_path), cfg.env, cfg.tier2.workers_seed)
    single_thread_torch()
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    team = cfg.team
    # One manager: RLlib's DQN on the single-agent runner over the vector env. Several: RLlib's
    # DQN over the multi-agent env, one module per manager (or one shared), a policy mapping.
    config = build_dqn_config(cfg, workers_path) if team.single else team_dqn_config(cfg, workers_spec(workers_path))
    algo = config.build_algo()
    # A team's episode return sums its managers' rewards: M times the team's under the team reward.
    per_team = team.units if team.reward == "team" else 1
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
                "episode_return_mean": float(runners.get("episode_return_mean", float("nan"))) / per_team,
                "time_s": round(time.time() - t0, 2),
            }
            curve.append(row)
            if on_result is not None:
                on_result({**row, "training_iteration": row["iteration"]})
            if progress:
                print(
                    f"  iter {row['iteration']:4d}  games {row['games']:7d}/{cfg.tier2.games}  "
                    f"return {row['episode_return_mean']:8.2f}  {row['time_s']:7.1f} s",
                    flush=True,
                )
        out.mkdir(parents=True, exist_ok=True)
        _save_module(algo.get_module() if team.single else algo.env_runner.module, out)
        timers = {k: round(v, 2) for k, v in getattr(algo, "timers", {}).items()}
    finally:
        algo.stop()
    games = curve[-1]["games"] if curve else 0
    write_json(out / RUN_INFO, run_info(cfg, workers_path, games, time.time() - t0, timers, curve))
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
    return load_learned(path)


def main(args: argparse.Namespace) -> Path:
    """``rayso train-manager``."""
    cfg = Tier2Config.load(args.profile, args.config)
    workers_default, out_default = default_paths(args.profile)
    workers = args.workers or str(workers_default)
    out = Path(args.out) if args.out else out_default
    print(
        f"Tier II ({args.profile}): DQN {list(cfg.dqn.hiddens)} over frozen workers `{workers}`, "
        f"{cfg.tier2.games} games x {cfg.env.max_steps} steps in {cfg.tier2.num_envs} worlds, "
        f"w = {cfg.env.weight}, c_v = {cfg.env.vision_cost}, c_c = {cfg.env.comm_cost}"
    )
    train(cfg, workers, out, progress=True)
    print(f"manager checkpoint: {out.resolve()}")
    return out
