"""Tier I: train independent DDPG workers on the SoS world, then freeze them.

config (tune_configs/tier1.yaml) -> RLlib multi-agent DDPGConfig (one module per agent,
``agent_i -> worker_i``, each critic on its own observation and action: DTDE) -> Tune run
(progress table, TensorBoard logs, checkpoint) -> ``<out>/workers.json`` + one RLModule
checkpoint per worker -> a greedy evaluation against the random floor and the scripted
full-information reference, written to ``<out>/tier1_eval.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import ray
from ray import tune
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env as _register

from rayso.algorithms.ddpg import DDPG, DDPGConfig
from rayso.common.config import to_dict
from rayso.common.console import GamesProgress, rerun_config
from rayso.common.faults import kill_switch
from rayso.common.io import write_json
from rayso.env import parallel_env
from rayso.tier1.config import DDPGSettings, Tier1Config, record_differences, record_fingerprint
from rayso.tier1.env_runner import SoSEnvRunner
from rayso.tier1.modules import _map_agent_to_worker, _map_all_to_worker, module_ids, policy_mapping
from rayso.tier1.resource_value import TIER1_EVAL, evaluate_workers, format_table, progress_fraction, resource_table
from rayso.tier1.scripted import SCRIPTED, workers_name
from rayso.tier1.workers import load_workers, training_record, write_manifest

ENV_NAME = "rayso_sos"
ROUNDS_PER_ITERATION = 10  # sampling rounds (one game per env each) per training iteration


# -- the RLlib side -------------------------------------------------------------------------
def idle_cores(window_s: float = 1.0) -> float:
    """Cores idle now: the idle share of all CPU time over ``window_s`` (Linux /proc/stat)
    times the core count; elsewhere, cores minus the 1-minute load average. The load average
    lags by minutes: right after ``make install`` it says 1.5 busy cores of an idle machine."""
    cores = os.cpu_count() or 1

    def ticks() -> tuple[int, int]:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
        return fields[3] + fields[4], sum(fields[:8])  # idle + iowait, all (guest time is in user)

    try:
        idle0, total0 = ticks()
        time.sleep(window_s)
        idle1, total1 = ticks()
    except (OSError, ValueError, IndexError):
        return max(0.0, cores - os.getloadavg()[0])
    return cores * (idle1 - idle0) / max(total1 - total0, 1)


def torch_threads(setting: int) -> int:
    """``tier1.torch_threads``; 0 (auto): the cores idle at the start (both cores of an idle
    2-core machine, 1 on a busy one: two threads on shared cores spin against each other and
    run several times slower than one)."""
    if setting:
        return setting
    cores = os.cpu_count() or 1
    return max(1, min(cores, int(idle_cores() + 0.5)))


def _make_env(env_config: dict[str, Any]):
    return ParallelPettingZooEnv(parallel_env(**env_config))


def register_env() -> None:

    _register(ENV_NAME, _make_env)


def off_policy_training(d: DDPGSettings) -> dict[str, Any]:
    """The ``training()`` arguments that any of RLlib's off-policy actor-critics (DDPG, SAC) reads
    from ``ddpg:`` the same way: learning rates, discount, Polyak rate, batch, replay, warm-up."""
    return dict(
        actor_lr=d.actor_lr,
        critic_lr=d.critic_lr,
        gamma=d.gamma,
        tau=d.tau,
        train_batch_size_per_learner=d.batch_size,
        replay_buffer_config={"type": "MultiAgentEpisodeReplayBuffer", "capacity": d.buffer_size},
        num_steps_sampled_before_learning_starts=d.learning_starts,
    )


def build_ddpg_config(cfg: Tier1Config, base: DDPGConfig | None = None, runner: type | None = None):
    """The multi-agent DDPGConfig of Tier I: one DDPG module per worker, DTDE; ``base``: the
    config to set up (a subclass's, default a fresh ``DDPGConfig``), ``runner``: its EnvRunner
    class (default Tier I's batched one, or RLlib's with ``tier1.fast_runner`` false)."""
    register_env()
    env, run, d = cfg.train_env, cfg.tier1, cfg.ddpg
    threads = torch_threads(run.torch_threads)
    mids = module_ids(env, run.shared)
    return (
        (base or DDPGConfig())
        .environment(ENV_NAME, env_config=to_dict(env))
        .env_runners(
            num_env_runners=run.num_env_runners,
            num_envs_per_env_runner=run.num_envs,
            # One whole game per env per sampling round: episodes enter the buffer complete.
            rollout_fragment_length=env.max_steps,
            num_cpus_per_env_runner=1,
            # The batched SoS runner (rayso/tier1/env_runner.py) or RLlib's stock multi-agent one.
            env_runner_cls=runner or (SoSEnvRunner if run.fast_runner else None),
        )
        .multi_agent(
            # A list, never a set: RLlib builds the modules in this order, each drawing its initial
            # weights from the seeded torch stream, and a set's order changes with the hash seed
            # of the process (random in every Ray worker).
            policies=list(mids),
            policy_mapping_fn=_map_all_to_worker if run.shared else _map_agent_to_worker,
        )
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={mid: RLModuleSpec() for mid in mids}))
        .training(
            actor_hiddens=list(d.actor_hiddens),
            critic_hiddens=list(d.critic_hiddens),
            encoder=d.encoder,  # the observation as one vector (paper), or as sets of entities
            entity_hiddens=list(d.entity_hiddens),
            entity_pool=d.entity_pool,
            entity_features=d.entity_features,
            landmarks=env.num_landmarks,
            **off_policy_training(d),
            updates_per_step=d.updates_per_step,
            initial_random_steps=d.initial_random_steps,
            noise_type=d.noise_type,
            exploration_noise=d.exploration_noise,
            final_exploration_noise=d.final_exploration_noise,
            exploration_noise_steps=d.exploration_noise_steps,
            # Flat transition replay + one stacked update of all workers (false: RLlib's
            # episode replay, learner connectors and one update per worker).
            flat_replay=d.fast_path,
            stacked_update=d.fast_path,
            centralised_critic=d.centralised_critic,  # MADDPG's critic in training; actors stay local
            torch_threads=threads,
            # Resolved here, so the learner runs what the training record says (`auto` -> one).
            precision=d.resolved_precision()[0],
            bf16_validated=d.bf16_validated,
        )
        # The learner (and, with num_env_runners 0, the sampling) runs torch_threads threads.
        .resources(num_cpus_for_main_process=threads)
        .reporting(
            min_time_s_per_iteration=0,
            min_sample_timesteps_per_iteration=env.max_steps * run.num_envs * ROUNDS_PER_ITERATION,
        )
        # NaN/inf gradients cannot arise from these losses; skipping RLlib's per-tensor
        # finiteness scan saves ~10% of every update on the CPU.
        .framework("torch", torch_skip_nan_gradients=True)
        .debugging(seed=run.seed, log_level="ERROR")
    )


# -- export and evaluation -----------------------------------------------------------------
def export_workers(algo, cfg: Tier1Config, out: Path) -> Path:
    """Save the full algorithm checkpoint and the workers' manifest under ``out``."""
    out = Path(out)
    algo_dir = out / "algorithm"
    if algo_dir.exists():
        shutil.rmtree(algo_dir)
    algo.save_to_path(str(algo_dir.resolve()))
    module_root = algo_dir / "learner_group" / "learner" / "rl_module"
    mids = module_ids(cfg.env, cfg.tier1.shared)
    record = cfg.training_record()
    training = {"config": record, "fingerprint": record_fingerprint(record)}
    write_manifest(
        out, cfg.env, policy_mapping(cfg.env, cfg.tier1.shared), {m: module_root / m for m in mids}, training
    )
    return out


def run_counters(metrics: dict) -> tuple[int, int]:
    """(games, env steps) the run actually sampled, from RLlib's lifetime counters (a run stops
    after the iteration that crosses its budget, so it trains a little more than configured)."""
    runners = metrics.get("env_runners", {})
    steps = metrics.get("num_env_steps_sampled_lifetime", runners.get("num_env_steps_sampled_lifetime", 0))
    games = runners.get("num_episodes_lifetime", metrics.get("num_episodes_lifetime", 0))
    return int(games), int(steps)


# -- the run -------------------------------------------------------------------------------
def experiment_name(out: str | Path) -> str:
    """The Tune experiment of a Tier I run: one per ``out`` folder (the folder's names plus a
    hash of its absolute path), so two runs in one parent never share an experiment."""
    out = Path(out).resolve()
    digest = hashlib.sha1(str(out).encode()).hexdigest()[:8]
    return f"tier1_{out.parent.name}_{out.name}_{digest}"


def draws_experiment_name(outs: list[Path]) -> str:
    """The Tune experiment of several draws' Tier I runs: one per set of output folders."""
    digest = hashlib.sha1("\n".join(str(Path(o).resolve()) for o in outs).encode()).hexdigest()[:8]
    return f"tier1_{Path(outs[0]).parent.name}_{len(outs)}_draws_{digest}"


def iterations_per_checkpoint(cfg: Tier1Config) -> int:
    """Training iterations between Tune checkpoints (``tier1.checkpoint_games``)."""
    return max(1, round(cfg.tier1.checkpoint_games / (cfg.tier1.num_envs * ROUNDS_PER_ITERATION)))


def train(
    cfg: Tier1Config,
    out: str | Path,
    storage_path: str | Path | None = None,
    verbose: int = 1,
    callbacks: list | None = None,
) -> Path:
    """Train the workers through Tune (progress + TensorBoard), export them to ``out``;
    ``callbacks``: extra Tune callbacks (the sweep's progress line)."""
    return train_draws([cfg], [out], storage_path, verbose, callbacks)[0]


def check_draws(cfgs: list[Tier1Config]) -> None:
    """``ValueError`` naming the first key (``section.key``) in which a draw's config differs from
    the first draw's other than ``tier1.seed``: draws are one recipe at several seeds."""
    first = to_dict(cfgs[0])
    for k, cfg in enumerate(cfgs[1:], start=1):
        for section, values in to_dict(cfg).items():
            for key, value in values.items() if isinstance(values, dict) else ():
                if (section, key) != ("tier1", "seed") and value != first[section][key]:
                    raise ValueError(
                        f"Tier I draw {k} differs from draw 0 in `{section}.{key}` ({value!r} vs "
                        f"{first[section][key]!r}): draws differ only in `tier1.seed`"
                    )


@dataclasses.dataclass(frozen=True)
class RunKind:
    """What a Tier I Tune run trains: the algorithm, its RLlib config from a ``Tier1Config``, and
    what its export writes beside the workers (``extra(algo, cfg, out, metrics)``, with the
    trial's last Tune result, before the Tier I table).
    The default is Tier I's own; the joint run (``rayso.joint``) is the other kind."""

    algo: type = DDPG
    build: Any = build_ddpg_config
    extra: Any = None


class _ExportDraws(tune.Callback):
    """Exports each draw (``_export``) as soon as its trial completes, so that a study's finished
    draws can go on (their Tier II) while the others still train; and, after the experiment,
    any draw not exported yet (a trial finished before a resume) whose workers are missing or
    were trained with another config."""

    def __init__(self, cfgs: list[Tier1Config], outs: list[Path], threads: int, kind: RunKind) -> None:
        self.cfgs, self.outs, self.threads, self.kind = cfgs, outs, threads, kind
        self.seeds = [c.tier1.seed for c in cfgs]
        self.t0 = time.time()
        self.done: set[int] = set()

    def on_trial_complete(self, iteration, trials, trial, **info) -> None:
        if trial.checkpoint is not None:
            self.export(int(trial.config.get("seed", self.seeds[0])), trial.checkpoint.path, trial.last_result)

    def export(self, seed: int, checkpoint: str, metrics: dict) -> None:
        k = self.seeds.index(seed)
        if k not in self.done:
            _export(checkpoint, metrics, self.cfgs[k], self.outs[k], self.threads, time.time() - self.t0, self.kind)
            self.done.add(k)

    def finish(self, results: dict[int, Any]) -> None:
        for k, (cfg, out) in enumerate(zip(self.cfgs, self.outs)):
            if k in self.done:
                continue
            trained = (training_record(out) or {}).get("config")
            stale = trained is None or record_differences(trained, cfg.training_record())
            if stale or not (out / TIER1_EVAL).is_file():
                r = results[cfg.tier1.seed]
                self.export(cfg.tier1.seed, r.checkpoint.path, r.metrics)


def train_draws(
    cfgs: list[Tier1Config],
    outs: list[str | Path],
    storage_path: str | Path | None = None,
    verbose: int = 1,
    callbacks: list | None = None,
    name: str | None = None,
    kind: RunKind = RunKind(),
) -> list[Path]:
    """Train one set of workers per config (the draws of a study: the same recipe at several
    ``tier1.seed``) as the trials of one Tune experiment, as many at once as the cluster's CPUs
    hold (one torch thread each when several run and ``tier1.torch_threads`` is auto), on any node
    of the cluster; export draw k to ``outs[k]`` as soon as its trial completes. A cut-off
    experiment resumes: finished trials are kept, the others continue from their latest
    checkpoint. ``name``: the experiment's (default: one per set of output folders); a study
    names it by all its draws, so that a rerun after some draws were exported resumes it.
    ``kind``: what is trained (Tier I's workers, or the joint run's workers and manager)."""
    if len(cfgs) != len(outs) or not cfgs:
        raise ValueError(f"{len(cfgs)} Tier I configs for {len(outs)} output folders")
    check_draws(cfgs)
    outs = [Path(o).resolve() for o in outs]
    if cfgs[0].tier1.mode in SCRIPTED:  # nothing to train: each draw's folder names the script
        return [_export_scripted(c, o) for c, o in zip(cfgs, outs)]
    many = len(cfgs) > 1
    cfg = cfgs[0]
    if many and not cfg.tier1.torch_threads:
        # Concurrent draws: one thread each (two threads on shared cores spin against each other).
        cfg = dataclasses.replace(cfg, tier1=dataclasses.replace(cfg.tier1, torch_threads=1))
    config = kind.build(cfg)
    seeds = [c.tier1.seed for c in cfgs]
    if many:
        config.debugging(seed=tune.grid_search(seeds))  # one Tune trial per draw
    steps = cfg.tier1.games * cfg.env.max_steps
    storage = Path(storage_path or outs[0].parent / "tune").resolve()
    if not ray.is_initialized():
        ray.init(include_dashboard=False, log_to_driver=verbose > 1)
    # Never ask Tune for more CPUs than the cluster has (the trial would wait forever).
    cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
    config.resources(num_cpus_for_main_process=min(config.torch_threads, cpus))
    if not cfg.tier1.torch_threads:
        n = config.torch_threads
        print(f"Tier I: {n} torch thread{'s' if n > 1 else ''} (tier1.torch_threads 0: the cores idle now)", flush=True)
    print(f"Tier I: precision {cfg.ddpg.resolved_precision()[1]} (ddpg.precision {cfg.ddpg.precision})", flush=True)
    name = name or (experiment_name(outs[0]) if not many else draws_experiment_name(outs))
    path = storage / name
    exports = _ExportDraws(cfgs, outs, config.torch_threads, kind)
    callbacks = [*(callbacks or []), exports, *kill_switch(path)]
    if tune.Tuner.can_restore(path):
        # A cut-off run: continue each trial from its latest checkpoint (a finished one is kept).
        # The replay buffer is not checkpointed: it refills for `ddpg.learning_starts` steps.
        print(f"Tier I: resuming the Tune experiment {path} from its latest checkpoints", flush=True)
        tuner = tune.Tuner.restore(
            str(path), trainable=kind.algo, param_space=config, resume_unfinished=True, resume_errored=True
        )
        rerun_config(tuner, callbacks, verbose)
    else:
        tuner = tune.Tuner(
            kind.algo,
            param_space=config,
            run_config=tune.RunConfig(
                name=name,
                storage_path=str(storage),
                stop={"num_env_steps_sampled_lifetime": steps},
                checkpoint_config=tune.CheckpointConfig(
                    checkpoint_frequency=iterations_per_checkpoint(cfg), checkpoint_at_end=True, num_to_keep=2
                ),
                verbose=verbose,
                callbacks=callbacks,
            ),
        )
    results = {int(r.config.get("seed", seeds[0])): r for r in tuner.fit()}
    failed = [f"seed {s}: {r.error}" for s, r in results.items() if r.error]
    if failed:
        raise RuntimeError(f"Tier I training failed: {'; '.join(failed)}")
    exports.finish(results)
    return outs


def _export(
    checkpoint: str, metrics: dict, cfg: Tier1Config, out: Path, threads: int, wall: float, kind: RunKind = RunKind()
) -> Path:
    """Rebuild one draw's algorithm from Tune's final ``checkpoint``, export its worker modules
    (and what else ``kind`` saves) to ``out`` and evaluate them on the held-out games
    (``tier1_eval.json``, written last: the mark of a finished export)."""
    algo = kind.algo.from_checkpoint(checkpoint)
    export_workers(algo, cfg, out)
    if kind.extra is not None:
        kind.extra(algo, cfg, out, metrics)
    algo.stop()
    games_trained, env_steps = run_counters(metrics)
    run = {
        "games_trained": games_trained,
        "env_steps": env_steps,
        "wall_s": round(wall, 1),  # this invocation: training (or its resumed part), no export or evaluation
        # Tune's time_total_s: the trial's training time summed over every run that resumed it
        "train_s": round(float(metrics.get("time_total_s", float("nan"))), 1),
        # Threads of this invocation (auto picks them from the idle cores): a seed fixes a run
        # at one thread count only (design.md §8.1).
        "torch_threads": threads,
        # The update's arithmetic, `auto` resolved (also in the manifest's training record).
        "precision": cfg.ddpg.resolved_precision()[0],
    }
    return _evaluate_export(cfg, out, run, tune_checkpoint=checkpoint)


def _export_scripted(cfg: Tier1Config, out: Path) -> Path:
    """The folder of scripted workers (``tier1.mode`` names the script): ``workers.json`` naming
    it, with the training record a trained folder has, and its Tier I table. Nothing trains."""
    record = cfg.training_record()
    training = {"config": record, "fingerprint": record_fingerprint(record)}
    write_manifest(out, cfg.env, {}, {}, training, script=cfg.tier1.mode)
    return _evaluate_export(cfg, out, {"games_trained": 0, "env_steps": 0, "wall_s": 0.0, "train_s": 0.0})


def _evaluate_export(cfg: Tier1Config, out: Path, run: dict, **extra) -> Path:
    """Evaluate the workers exported to ``out`` on the held-out games and write ``tier1_eval.json``
    (``run``: how they were trained), the mark of a finished export."""
    workers = load_workers(out)
    scores = evaluate_workers(workers, cfg.env, cfg.eval.games, cfg.eval.seed)
    report = {
        "config": to_dict(cfg),
        **run,
        "eval_games": cfg.eval.games,
        "eval_seed": cfg.eval.seed,
        "mean_episode_regret": scores,
        "progress_random_to_reference": progress_fraction(scores),
        "resource_value": resource_table(workers, cfg.env, cfg.eval.games, cfg.eval.seed),
        **extra,
    }
    write_json(out / TIER1_EVAL, report)
    return out


def banner(profile: str, cfg: Tier1Config) -> str:
    """The run's first console line: what is trained, and how (shared or not, which critic)."""
    if cfg.tier1.mode in SCRIPTED:
        return f"Tier I ({profile}): {cfg.env.num_agents} scripted `{cfg.tier1.mode}` workers, nothing to train"
    critic = " with a centralised critic (MADDPG; execution decentralised)" if cfg.ddpg.centralised_critic else ""
    return (
        f"Tier I ({profile}): {cfg.env.num_agents} workers, {cfg.tier1.games} games x "
        f"{cfg.env.max_steps} steps, resources={cfg.tier1.resources}, "
        f"{'shared' if cfg.tier1.shared else 'independent'} DDPG{critic}"
    )


def main(args: argparse.Namespace) -> None:
    cfg = Tier1Config.load(args.profile, args.config)
    if cfg.tier1.mode == "joint":
        raise ValueError(
            f"profile `{args.profile}` has tier1.mode joint: its manager learns with the workers, "
            f"so it runs as a study (`rayso sweep --profile {args.profile}`)"
        )
    out = Path(args.out or Path("checkpoints") / args.profile / "tier1")
    print(banner(args.profile, cfg))

    verbose = args.verbose
    if not verbose:
        os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # Tune's legacy console: silent at 0
    train(cfg, out, verbose=1 if verbose else 0, callbacks=[GamesProgress(cfg.tier1.games, cfg.env.max_steps)])

    report = json.loads((out / TIER1_EVAL).read_text())
    s = report["mean_episode_regret"]
    print(
        f"held-out mean episode regret over {report['eval_games']} games: random {s['random']:.2f}, "
        f"learned (both) {s['learned_both']:.2f}, learned (none) {s['learned_none']:.2f}, "
        f"reference {s['reference']:.2f}; progress {report['progress_random_to_reference']:.0%}; "
        f"trained {report['games_trained']} games ({report['env_steps']} env steps) in {report['train_s']:.0f} s "
        f"of training ({report['wall_s']:.0f} s in this run)"
    )

    rv = report["resource_value"]
    print(
        f"resource value on {rv['games']} held-out games (seeds {rv['seed']}..): "
        f"value = regret(none) - regret(option), price = max_steps x cost"
        + (f"; 95% CI rows: {rv['ci']}, values paired per game" if rv.get("ci") else "")
    )
    print(format_table(rv, workers=workers_name(cfg.tier1.mode)))
    print(f"workers checkpoint: {out.resolve()}")
