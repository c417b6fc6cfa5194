"""Tier II: train the DQN resource manager over the frozen Tier I workers.

One engine for every run: K >= 1 members (grid settings that differ only in w, costs and seed;
one setting is K = 1) trained as one RLlib DQN run (``ManagerDQN``). Each member is a module of
the run's ``MultiRLModule`` (one per unit with several managers, ``tier2.groups``) with its own
world settings, replay, exploration stream and seeds; ``ManagerEnvRunner`` samples the K x E
worlds, ``StackedDQNTorchLearner`` updates every member in one batched step. ``algo.train()``
runs until each member has played ``tier2.games`` games (``on_result`` gets every iteration's
per-member returns, for a Tune function trainable); then each member is saved as a manager
alone: its Q module under ``<out_k>/manager`` (``RLModule.from_checkpoint`` restores it; a
team's as a ``MultiRLModule`` keyed ``manager_<m>`` or ``shared``) and ``<out_k>/tier2.json``
(config, workers checkpoint, training curve). A member whose loss or weights go non-finite is
stopped and named (``<out_k>/failed.json`` instead) while the others finish.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pickle
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import ray
import torch
from ray.rllib.algorithms.dqn import DQNConfig
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModule, MultiRLModuleSpec
from ray.rllib.policy.policy import PolicySpec

from rayso.algorithms.dqn.dqn import ManagerDQN
from rayso.algorithms.dqn.members import PLAN_KEY, StackPlan
from rayso.algorithms.dqn.torch.set_q import POOL_KEY, WORKERS_KEY, SetDQNTorchRLModule
from rayso.algorithms.dqn.torch.stacked_dqn_torch_learner import (
    INIT_SEEDS,
    PRECISION,
    STACK_ORDER,
    StackedDQNTorchLearner,
)
from rayso.algorithms.dqn.torch.stacked_q import linears
from rayso.common.config import to_dict
from rayso.common.io import atomic_write, write_json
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
from rayso.tier2.runner import MODULE_RETURN_MEAN, ManagerEnvRunner
from rayso.tier2.teams import Team, module_ids

FAILED_FILE = "failed.json"  # in a stopped member's folder, instead of its manager
GAMES_PER_ITERATION = 200  # each member's games per RLlib iteration: a progress line every few seconds
# What members of one run may differ in: their setting and their seed. Anything else is the run's.
MEMBER_KEYS = {("env", "weight"), ("env", "vision_cost"), ("env", "comm_cost"), ("tier2", "seed")}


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
        "precision": cfg.dqn.resolved_precision()[0],  # the update's arithmetic, `auto` resolved
        "games_trained": games_trained,
        "wall_s": round(wall_s, 1),
        "timers": timers,  # seconds sampling (incl. replay inserts) and updating, number of updates
        "curve": curve,
        **extra,
    }


def q_model_config(cfg: Tier2Config) -> DefaultModelConfig:
    """The Q network of ``dqn.hiddens`` (over each worker with the set encoder), then
    ``dqn.head_hiddens``: ReLU layers, one linear output per option."""
    return DefaultModelConfig(
        fcnet_hiddens=list(cfg.dqn.hiddens), fcnet_activation="relu", head_fcnet_hiddens=list(cfg.dqn.head_hiddens)
    )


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


def check_members(cfgs: Sequence[Tier2Config]) -> None:
    """ValueError naming the first key (``section.key``) in which a member differs from the first
    other than its setting and seed."""
    if not cfgs:
        raise ValueError("a Tier II run needs at least one member")
    first = dataclasses.asdict(cfgs[0])
    for k, cfg in enumerate(cfgs[1:], start=1):
        for section, values in dataclasses.asdict(cfg).items():
            for key, value in values.items():
                if (section, key) not in MEMBER_KEYS and value != first[section][key]:
                    raise ValueError(
                        f"member {k} differs from member 0 in `{section}.{key}` ({value!r} vs "
                        f"{first[section][key]!r}): only w, costs and seed may differ"
                    )


def stack_plan(cfgs: Sequence[Tier2Config]) -> StackPlan:
    """The run's modules: per member ``m<k>_<manager id>`` (one per unit, or ``m<k>_shared``)."""
    cfg = cfgs[0]
    team = cfg.team
    names = list(dict.fromkeys(module_ids(team)))
    return StackPlan(
        module_ids=tuple(f"m{k}_{name}" for k in range(len(cfgs)) for name in names),
        members=len(cfgs),
        units=team.units,
        shared=team.sharing == "shared",
        seeds=tuple(int(c.tier2.seed) for c in cfgs),
        team_reward=team.reward == "team",
        reward_scale=1.0 / cfg.env.num_agents if cfg.dqn.reward_scale == "per_worker" else 1.0,
    )


def unit_widths(team: Team) -> list[int]:
    """Each network's input width: a unit's own view, or the padded view with its index when shared."""
    return [team.obs_dim] if team.sharing == "shared" else list(team.view_dims)


def build_dqn_config(cfgs: Tier2Config | Sequence[Tier2Config], workers_path: str | os.PathLike) -> DQNConfig:
    """The DQNConfig of a Tier II run of the members ``cfgs`` (one config: K = 1): ``ManagerDQN``
    over ``ManagerEnvRunner``'s K x E worlds, one module per member (and unit), the stacked Learner."""
    cfgs = [cfgs] if isinstance(cfgs, Tier2Config) else list(cfgs)
    check_members(cfgs)
    register_manager_env()
    cfg, K = cfgs[0], len(cfgs)
    d, run, env, team = cfg.dqn, cfg.tier2, cfg.env, cfg.team
    plan = stack_plan(cfgs)
    widths = unit_widths(team)
    specs = {
        mid: manager_module_spec(cfgs[i // plan.nets], inference_only=False, obs_dim=widths[i % plan.nets])
        for i, mid in enumerate(plan.module_ids)
    }
    members = [[c.env.weight, c.env.vision_cost, c.env.comm_cost, c.tier2.seed] for c in cfgs]
    team_keys = {k: getattr(run, k) for k in ("groups", "observe", "manager_reward", "manager_sharing")}
    env_cfg = {**env_config(cfg, workers_path), "members": members, "team": team_keys}
    env_cfg[PLAN_KEY] = dataclasses.asdict(plan)
    init_seeds = [[c.tier2.seed, list(plan.member_modules(k))] for k, c in enumerate(cfgs)]
    config = (
        DQNConfig(algo_class=ManagerDQN)
        .environment(ENV_NAME, env_config=env_cfg)
        .framework("torch")
        .env_runners(
            env_runner_cls=ManagerEnvRunner,
            num_env_runners=0,  # sample in the trainer's process: the vector env is the parallelism
            num_envs_per_env_runner=K * run.num_envs,
            rollout_fragment_length=env.max_steps,  # whole games: n-step returns are never cut
            # The runner reads the worlds' arrays itself (runner.py): no connector pipelines.
            add_default_connectors_to_env_to_module_pipeline=False,
            add_default_connectors_to_module_to_env_pipeline=False,
        )
        # One iteration = GAMES_PER_ITERATION games of each member (the runner counts all K x E worlds).
        .reporting(
            min_time_s_per_iteration=0,
            min_sample_timesteps_per_iteration=GAMES_PER_ITERATION * env.max_steps * K,
            metrics_num_episodes_for_smoothing=GAMES_PER_ITERATION,
        )
        # No RLlib seed: each member seeds all it draws itself (initial weights, worlds, exploration,
        # replay: its `tier2.seed`; tests/tier2/test_train.py and tests/common/test_seeding.py hold
        # runs reproducible), and RLlib's global seeding costs seconds per run (the first call of
        # `torch.use_deterministic_algorithms`), as long as a short run's updates.
        .debugging(log_level="ERROR")
    )
    return with_stacked_learner(config, cfg, specs, init_seeds, d.buffer_size)


def with_stacked_learner(
    config: DQNConfig, cfg: Tier2Config, specs: dict, init_seeds: list, capacity: int
) -> DQNConfig:
    """``config`` with Tier II's learner: ``StackedDQNTorchLearner`` over the modules ``specs``
    (module id -> RLModuleSpec, stacked in that order), each member's modules initialised from its
    seed (``init_seeds``: ``[[seed, [module ids]], ...]``), and DQN's training keys of ``cfg``.
    RLlib's multi-agent setup is used in its module sense: one module per member (and unit), each
    with its own spaces; the caller maps worlds to modules itself, so no agent is ever mapped."""
    return (
        config.learners(
            num_learners=0,
            learner_class=StackedDQNTorchLearner,
            learner_config_dict={
                STACK_ORDER: list(specs),
                INIT_SEEDS: init_seeds,
                PRECISION: cfg.dqn.resolved_precision()[0],
            },
        )
        .multi_agent(
            policies={
                mid: PolicySpec(observation_space=sp.observation_space, action_space=sp.action_space)
                for mid, sp in specs.items()
            },
            policy_mapping_fn=lambda agent_id, *args, **kwargs: agent_id,
        )
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs=dict(specs)))
        # Only the capacity is read (by the flat replays); the type keeps DQN's validation happy.
        .training(
            replay_buffer_config={"type": "MultiAgentEpisodeReplayBuffer", "capacity": capacity}, **dqn_training(cfg)
        )
    )


def manager_module_spec(cfg: Tier2Config, inference_only: bool = True, obs_dim: int | None = None):
    """The RLModuleSpec of the manager's Q module (Box(N*D) -> 4 Q values), RLlib's DQN module
    of ``dqn``; ``obs_dim``: another input width (a unit of several managers, ``rayso.tier2.teams``)."""
    spaces = manager_spaces(cfg.env)
    if obs_dim is not None:
        spaces = (gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32), spaces[1])
    config = DQNConfig().framework("torch").rl_module(model_config=q_model_config(cfg)).training(**dqn_training(cfg))
    spec = config.get_rl_module_spec(
        spaces={DEFAULT_MODULE_ID: spaces, "__env_single__": spaces}, inference_only=inference_only
    )
    if cfg.dqn.encoder == "set":  # the workers as a set (rayso.algorithms.dqn.torch.set_q)
        spec.module_class = SetDQNTorchRLModule
        spec.model_config = {**spec.model_config, WORKERS_KEY: cfg.env.num_agents, POOL_KEY: cfg.dqn.pool}
    return spec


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


@dataclasses.dataclass(frozen=True)
class TrainOutcome:
    """The members' folders: ``trained`` (member -> folder with its manager) and ``failed``
    (member -> why it was stopped: a loss or weights that went non-finite)."""

    trained: dict[int, Path]
    failed: dict[int, str]


def save_run_state(path: str | os.PathLike, state: Mapping[str, Any]) -> Path:
    """Write a run's state (``row["run_state"]()`` of ``train_members``) to ``path``, atomically."""

    def dump(tmp: str) -> None:
        with open(tmp, "wb") as f:
            pickle.dump(dict(state), f, protocol=pickle.HIGHEST_PROTOCOL)

    return atomic_write(path, dump)


def load_run_state(path: str | os.PathLike) -> dict[str, Any]:
    with open(path, "rb") as f:
        return pickle.load(f)


def _members_key(cfgs: Sequence[Tier2Config], workers_path: str | os.PathLike) -> list:
    """What a saved run state must have been trained on to be continued: the members' configs
    and the workers."""
    return [to_dict(c) for c in cfgs] + [str(workers_path)]


def state_fits(state: Mapping[str, Any], cfgs: Sequence[Tier2Config], workers_path: str | os.PathLike) -> bool:
    """Whether ``state`` is that of a run of these members over these workers."""
    return state.get("members") == _members_key(list(cfgs), workers_path)


def train_members(
    cfgs: Sequence[Tier2Config],
    workers_path: str | os.PathLike,
    out_dirs: Sequence[str | os.PathLike],
    progress: bool = False,
    on_result: Callable[[dict], None] | None = None,
    resume: Mapping[str, Any] | None = None,
) -> TrainOutcome:
    """Train one manager per member of ``cfgs`` (same world, workers and DQN settings; own w,
    costs and seed) as one RLlib run; write member k to ``out_dirs[k]``. ``on_result`` gets one
    row per iteration: games and env steps per member, each member's mean return (a list),
    ``manager(k)``, member k's manager as it stands, and ``run_state()``, the run's state as it
    stands (``save_run_state`` writes it; its replays are views, valid until the next iteration).
    ``resume``: such a state of a run of the same members over the same workers, from which
    this run continues as that run would have (its later iterations, weights and curve are the
    unstopped run's).
    Validates the members, the workers and ``resume`` before anything starts."""
    cfgs = list(cfgs)
    check_members(cfgs)
    if len(out_dirs) != len(cfgs):
        raise ValueError(f"`out_dirs` holds {len(out_dirs)} folders for {len(cfgs)} members")
    key = _members_key(cfgs, workers_path)
    if resume is not None and not state_fits(resume, cfgs, workers_path):
        raise ValueError("`resume` is the state of a run of other members or workers than these")
    # Fail now, naming the checkpoint, not later inside RLlib.
    resolve_workers(workers_spec(workers_path), cfgs[0].env, cfgs[0].tier2.workers_seed)
    single_thread_torch()
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    cfg, K = cfgs[0], len(cfgs)
    plan = stack_plan(cfgs)
    algo = build_dqn_config(cfgs, workers_path).build_algo()
    target, t0, curve = cfg.env_steps, time.time(), []
    if resume is not None:
        algo.load_run_state(resume["algo"])
        t0, curve = t0 - float(resume["elapsed_s"]), list(resume["curve"])
    try:
        while algo.member_steps < target:
            result = algo.train()
            per_module = result.get("env_runners", {}).get(MODULE_RETURN_MEAN, {})
            returns = [float(per_module.get(plan.member_modules(k)[0], float("nan"))) for k in range(K)]
            steps = algo.member_steps
            row = {
                "iteration": len(curve) + 1,
                "games": steps // cfg.env.max_steps,
                "env_steps": steps,
                "episode_return_mean": returns,
                "time_s": round(time.time() - t0, 2),
            }
            curve.append(row)
            if on_result is not None:
                # `manager(k)`: member k's manager as it stands (a fresh RLlib module, or a team's
                # MultiRLModule), for a caller that scores it mid-run (rayso.search).
                def manager(k: int):
                    return member_module(cfgs[k], [algo.learner.module[mid] for mid in plan.member_modules(k)])

                def run_state() -> dict[str, Any]:
                    return {"members": key, "algo": algo.run_state(), "curve": list(curve),
                            "elapsed_s": time.time() - t0}  # fmt: skip

                on_result({**row, "training_iteration": row["iteration"], "manager": manager, "run_state": run_state})
            if progress:
                print(
                    f"  iter {row['iteration']:4d}  games {row['games']:7d}/{cfg.tier2.games}  "
                    f"return {float(np.mean(returns)):8.2f}  {row['time_s']:7.1f} s",
                    flush=True,
                )
        learner = algo.learner
        learner.check_weights()
        timers = {k: round(v, 2) for k, v in algo.timers.items()}  # the run's, shared by its members
        trained, failed = {}, {}
        for k, (c, out) in enumerate(zip(cfgs, out_dirs)):
            out = Path(out)
            out.mkdir(parents=True, exist_ok=True)
            stopped = [learner.failed[mid] for mid in plan.member_modules(k) if mid in learner.failed]
            if stopped:  # stopped: named, no manager saved, the other members unaffected
                failed[k] = stopped[0]
                record = {"member": k, "members": K, "w": c.env.weight, "vision_cost": c.env.vision_cost,
                          "comm_cost": c.env.comm_cost, "seed": c.tier2.seed, "reason": stopped[0]}  # fmt: skip
                write_json(out / FAILED_FILE, record)
                continue
            _save_module(member_module(c, [learner.module[mid] for mid in plan.member_modules(k)]), out)
            member_curve = [{**row, "episode_return_mean": row["episode_return_mean"][k]} for row in curve]
            games = curve[-1]["games"] if curve else 0
            info = run_info(c, workers_path, games, time.time() - t0, timers, member_curve,
                            members={"members": K, "member": k},
                            rllib_module_ids=list(plan.member_modules(k)))  # fmt: skip
            write_json(out / RUN_INFO, info)
            trained[k] = out
    finally:
        algo.stop()
    return TrainOutcome(trained, failed)


def member_module(cfg: Tier2Config, trained: Sequence[Any]):
    """A member's trained networks as it is saved: its one RLlib DQN module (no target networks),
    or a team's ``MultiRLModule`` keyed as ``rayso.tier2.managers`` loads it (``manager_<m>`` per
    manager, or one ``shared``)."""
    team = cfg.team
    widths = unit_widths(team)
    specs = [
        manager_module_spec(cfg, inference_only=False, obs_dim=None if team.single else widths[i])
        for i in range(len(trained))
    ]
    modules = [spec.build() for spec in specs]
    with torch.no_grad():
        for fresh, learned in zip(modules, trained):
            for a, b in zip(linears(fresh), linears(learned)):
                a.weight.copy_(b.weight)
                a.bias.copy_(b.bias)
    if team.single:
        return modules[0]
    ids = list(dict.fromkeys(module_ids(team)))
    multi = MultiRLModule(rl_module_specs=dict(zip(ids, specs)))
    for i, module in zip(ids, modules):
        multi[i].set_state(module.get_state())
    return multi


def train(
    cfg: Tier2Config,
    workers_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    progress: bool = True,
    on_result: Callable[[dict], None] | None = None,
) -> Path:
    """``train_members`` of one setting: ``out_dir`` (a Tier II checkpoint that ``load_manager``
    reads), or a ValueError naming why the manager was stopped."""
    outcome = train_members([cfg], workers_path, [out_dir], progress=progress, on_result=on_result)
    if outcome.failed:
        raise ValueError(f"Tier II training at w = {cfg.env.weight} stopped: {outcome.failed[0]}")
    return outcome.trained[0]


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
    print(f"Tier II: precision {cfg.dqn.resolved_precision()[1]} (dqn.precision {cfg.dqn.precision})")
    train(cfg, workers, out, progress=True)
    print(f"manager checkpoint: {out.resolve()}")
    return out
