"""Tier I training throughput: rayso's DDPG workers against stock RLlib SAC, same setting.

All run on the SoS world (N = L = 3, resources `both`), one module per agent, 8 envs per
runner, batch 256, the same update ratio, networks of the paper's critic size (SAC's stock
module has no separate actor/critic sizes, so both its nets are 512x512 + 256 heads: slightly
more work per update than DDPG's 256x128 actor). Rows: rayso's Tier I (DDPG + the batched
SoSEnvRunner), DDPG on RLlib's stock MultiAgentEnvRunner, and stock SAC on the stock runner
(the baseline). Torch runs one intra-op thread, as inside a 1-CPU Tune trial.

Printed, per algorithm, in one run:
  sampling   env steps/s of the runner alone (explore, 4,000 env steps after a warm-up)
  training   env steps/s of whole `train()` iterations at the configured update ratio
  updates    gradient updates/s (one update = one batch for every module)
and the ratios rayso / SAC. Usage: python bench/tier1_throughput.py [--steps 4000]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import ray


def measure(name: str, algo, steps: int, batch: int) -> dict[str, float]:
    runner = algo.env_runner
    runner.sample(num_timesteps=400, random_actions=False)  # warm-up
    t0 = time.perf_counter()
    sampled = 0
    while sampled < steps:
        eps = runner.sample(num_timesteps=steps - sampled, random_actions=False)
        sampled += sum(e.env_steps() for e in eps)
    sampling = sampled / (time.perf_counter() - t0)

    # Count and time the learner's updates inside two full training iterations.
    group, calls, spent = algo.learner_group, [0], [0.0]
    update = group.update

    def timed_update(*args, **kwargs):
        t = time.perf_counter()
        out = update(*args, **kwargs)
        spent[0] += time.perf_counter() - t
        calls[0] += 1
        return out

    group.update = timed_update
    algo.train()  # first iteration fills the buffer past learning_starts
    calls[0], spent[0] = 0, 0.0
    before = algo.metrics.peek(("env_runners", "num_env_steps_sampled_lifetime"), default=0)
    t0 = time.perf_counter()
    result = algo.train()
    wall = time.perf_counter() - t0
    env_steps = result["env_runners"]["num_env_steps_sampled_lifetime"] - before
    group.update = update
    row = {"sampling": sampling, "training": env_steps / wall, "updates": calls[0] / max(spent[0], 1e-9)}
    print(
        f"{name:<24} sampling {row['sampling']:8.0f} env steps/s | training {row['training']:7.0f} env steps/s "
        f"| {row['updates']:6.1f} updates/s ({calls[0]} updates of {batch} per module)",
        flush=True,
    )
    return row


def sac_config(ddpg_config, cfg):
    """Stock SAC in the same multi-agent setting as the DDPG config."""
    from ray.rllib.algorithms.sac import SACConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from rayso.tier1.modules import _map_agent_to_worker, module_ids
    from rayso.tier1.train import ENV_NAME, off_policy_training

    mids = module_ids(cfg.env, False)
    return (
        SACConfig()
        .environment(ENV_NAME, env_config=ddpg_config.env_config)
        .env_runners(
            num_env_runners=0, num_envs_per_env_runner=cfg.tier1.num_envs, rollout_fragment_length=cfg.env.max_steps
        )
        .multi_agent(policies=set(mids), policy_mapping_fn=_map_agent_to_worker)
        .rl_module(
            model_config={"fcnet_hiddens": [512, 512], "head_fcnet_hiddens": [256]},
            rl_module_spec=MultiRLModuleSpec(rl_module_specs={m: RLModuleSpec() for m in mids}),
        )
        .training(
            twin_q=False,
            **off_policy_training(cfg.ddpg),
            training_intensity=ddpg_config.training_intensity,
        )
        .reporting(
            min_time_s_per_iteration=0,
            min_sample_timesteps_per_iteration=ddpg_config.min_sample_timesteps_per_iteration,
        )
        .debugging(seed=0, log_level="ERROR")
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="env steps of the sampling measurement")
    args = parser.parse_args()

    from rayso.tier1.config import Tier1Config
    from rayso.tier1.train import build_ddpg_config

    cfg = Tier1Config.load("quick")
    # Learning starts after the first iteration's 2,000 steps; each iteration samples 2,000.
    cfg = dataclasses.replace(cfg, ddpg=dataclasses.replace(cfg.ddpg, learning_starts=1000, initial_random_steps=0))
    import torch

    torch.set_num_threads(1)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    ddpg = build_ddpg_config(cfg).reporting(min_sample_timesteps_per_iteration=2000)
    ddpg.validate()
    stock_runner = build_ddpg_config(dataclasses.replace(cfg, tier1=dataclasses.replace(cfg.tier1, fast_runner=False)))
    stock_runner = stock_runner.reporting(min_sample_timesteps_per_iteration=2000)
    print(
        f"Tier I throughput, N = L = 3, {cfg.tier1.num_envs} envs, batch {cfg.ddpg.batch_size}, "
        f"{cfg.ddpg.updates_per_step} updates per env step"
    )
    rows = {}
    for name, config in (
        ("rayso DDPG (Tier I)", ddpg),
        ("DDPG + stock runner", stock_runner),
        ("stock RLlib SAC", sac_config(ddpg, cfg)),
    ):
        algo = config.build_algo()
        rows[name] = measure(name, algo, args.steps, cfg.ddpg.batch_size)
        algo.stop()
    a, b, c = rows["rayso DDPG (Tier I)"], rows["stock RLlib SAC"], rows["DDPG + stock runner"]
    print(f"ratio batched / stock runner (both DDPG): sampling {a['sampling'] / c['sampling']:.2f}x")
    print(
        f"ratio rayso / SAC: sampling {a['sampling'] / b['sampling']:.2f}x, "
        f"training {a['training'] / b['training']:.2f}x, updates {a['updates'] / b['updates']:.2f}x; "
        f"sampling vs the 813 env steps/s reference: {a['sampling'] / 813:.2f}x"
    )


if __name__ == "__main__":
    main()
