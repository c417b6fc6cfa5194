"""Tier II's update, one setting at a time against K settings stacked: ms per setting-update.

Baselines, measured in the same run: RLlib's own DQN Learner update of one module
(``Learner.update`` on a ``MultiAgentBatch``, fused Adam), and the pure-torch floor of the same
maths on one ``nn.Sequential`` (``tier2_throughput.torch_floor``). Against them: the Tier II
Learner (``StackedDQNTorchLearner.stacked_update``) with K members (the grid's settings of one
seed) at K = 1, 4, 8, 11, per setting (its time / K). For each, the arithmetic rate
(``tier2_throughput.update_flops`` per setting-update) as a share of this core's sgemm rate (a
1024^3 matmul, same run). One torch thread, CPU time of this process.

    python bench/tier2_stacked.py [--profile paper] [--updates 200] [--json bench/tier2_stacked.json]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch
from ray.rllib.algorithms.dqn import DQNConfig
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from tier2_throughput import _batch, _ms_per_call, sgemm_gflops, torch_floor, update_flops

from rayso.common.io import write_json
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import RANDOM_INIT, manager_spaces
from rayso.tier2.train import build_dqn_config, dqn_training, q_model_config

SIZES = (1, 4, 8, 11)


def stacked_ms(cfg: Tier2Config, members: int, n: int) -> float:
    """ms per update of the Tier II Learner with K members (all members at once)."""
    cfgs = [dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, weight=float(k + 1))) for k in range(members)]
    learner = build_dqn_config(cfgs, RANDOM_INIT).build_learner()
    d, D = cfg.dqn, cfg.env.manager_obs_dim
    rng = np.random.default_rng(0)
    batches = []
    for _ in range(4):
        members_batches = [_batch(rng, d.batch_size, D) for _ in range(members)]
        batches.append({k: np.stack([b[k] for b in members_batches]) for k in members_batches[0]})
    ts = {"num_env_steps_sampled_lifetime": 10**6, "num_agent_steps_sampled_lifetime": 10**6}
    i = iter(range(10**9))
    return _ms_per_call(lambda: learner.stacked_update(batches[next(i) % 4], ts), n)


def rllib_update_ms(cfg: Tier2Config, n: int) -> float:
    """ms per update of RLlib's own path: ``Learner.update`` of a one-module DQN Learner."""
    config = (
        DQNConfig()
        .framework("torch")
        .rl_module(model_config=q_model_config(cfg))
        .training(replay_buffer_config={"type": "EpisodeReplayBuffer", "capacity": 1000}, **dqn_training(cfg))
    )
    learner = config.build_learner(spaces={DEFAULT_MODULE_ID: manager_spaces(cfg.env)})
    rng = np.random.default_rng(0)
    batches = [
        MultiAgentBatch({DEFAULT_MODULE_ID: SampleBatch(_batch(rng, cfg.dqn.batch_size, cfg.env.manager_obs_dim))},
                        env_steps=cfg.dqn.batch_size)
        for _ in range(4)
    ]  # fmt: skip
    ts = {"num_env_steps_sampled_lifetime": 10**6, "num_agent_steps_sampled_lifetime": 10**6}
    i = iter(range(10**9))
    return _ms_per_call(lambda: learner.update(batch=batches[next(i) % 4], timesteps=ts), n)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="paper", help="tier2.yaml profile (network and batch sizes)")
    parser.add_argument("--updates", type=int, default=200, help="updates per timing (best of 3)")
    parser.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = Tier2Config.load(args.profile)
    flops, peak = update_flops(cfg), sgemm_gflops()
    today = rllib_update_ms(cfg, args.updates)
    floor = torch_floor(cfg, 1, args.updates)
    rows = [("RLlib's Learner.update (baseline)", today), ("pure-torch floor, one setting", floor)]
    per_setting = {}
    for k in SIZES:
        ms = stacked_ms(cfg, k, max(20, args.updates // k))
        per_setting[k] = ms / k
        rows.append((f"stacked, K = {k} (per setting)", ms / k))
    print(f"Tier II update ({args.profile}: batch {cfg.dqn.batch_size}, Q {list(cfg.dqn.hiddens)}), one torch thread;"
          f" {flops / 1e6:.0f} MFLOP per setting-update; sgemm {peak:.0f} GFLOP/s (1024^3, this run)")  # fmt: skip
    print(f"{'path':<38} {'ms/setting':>10} {'x RLlib':>8} {'GFLOP/s':>8} {'% sgemm':>8}")
    for name, ms in rows:
        rate = flops / (ms / 1e3) / 1e9
        print(f"{name:<38} {ms:>10.2f} {today / ms:>8.2f} {rate:>8.1f} {rate / peak:>8.0%}")
    best = min(per_setting, key=per_setting.get)
    print(f"best K = {best}: {today / per_setting[best]:.2f}x RLlib's update per setting, "
          f"{flops / (per_setting[best] / 1e3) / 1e9 / peak:.0%} of sgemm")  # fmt: skip
    if args.json:
        stacked = {f"stacked_k{k}": v for k, v in per_setting.items()}
        write_json(
            Path(args.json),
            {
                "profile": args.profile,
                "mflop_per_update": flops / 1e6,
                "sgemm_gflops": peak,
                "ms_per_setting": {"rllib_update": today, "torch_floor": floor, **stacked},
            },
        )


if __name__ == "__main__":
    main()
