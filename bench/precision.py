"""bf16 against fp32 for the two stacked updates, beside both matmul rates, in one run.

Each row is measured in this run, at 1 and at 2 torch threads:

    sgemm fp32       a 1024^3 fp32 product, GFLOP/s: the baseline every ratio below names
    gemm bf16        the same product in bf16: the rate a bf16 update could approach at best
    Tier I update    ``StackedDDPGTorchLearner.update`` (RLlib's Learner.update) of the paper's
                     networks: 3 workers, critics [512, 512, 256], actors [256, 128], batch 256
    Tier II update K ``StackedDQNTorchLearner.stacked_update`` of K members of ``--tier2-profile``
                     (default quick: Q [256, 128], batch 256)

An update row gives ms per update at fp32 and bf16 (``precision``, design.md §2.6), bf16's
speed-up over fp32, and its matmul GFLOP/s (torch's flop counter, forward and backward) as a
share of fp32 sgemm and of the bf16 rate at the same thread count. Times are the best of
``--repeats`` blocks of wall time, fp32's and bf16's blocks alternating: the machines are shared,
the best block is the one the least disturbed by other jobs, and alternation gives both
precisions the same load. The load average is printed beside the table. Writes ``--json``
(default ``bench/precision.json``).

    python bench/precision.py [--updates 20] [--repeats 5] [--members 1 8] [--tier2-profile quick]

``--tier2-profile`` names the Tier II rows' tier2.yaml profile (e.g. ``quick_n24_set``: the set
manager over 24 workers' views, random-init workers of that world).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.metrics import NUM_ENV_STEPS_SAMPLED_LIFETIME
from torch.utils.flop_counter import FlopCounterMode

from rayso.algorithms.ddpg import DDPGConfig
from rayso.common.io import write_json
from rayso.common.precision import native_bf16
from rayso.tier1.config import Tier1Config
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import RANDOM_INIT
from rayso.tier2.train import build_dqn_config

N, OBS, ACT, BATCH = 3, 14, 2, 256  # Tier I's paper world: 3 workers, 14 observations, 2 actions
PRECISIONS = ("fp32", "bf16")
THREADS = (1, 2)


def best_s(fns: dict, calls: int, repeats: int) -> dict[str, float]:
    """Seconds per call of each of ``fns``: the best of ``repeats`` blocks of ``calls`` calls,
    after one warm-up block; the functions' blocks alternate, so that each sees the same load."""
    for fn in fns.values():
        for _ in range(calls):
            fn()
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(calls):
                fn()
            best[name] = min(best[name], (time.perf_counter() - t0) / calls)
    return best


def gemm_gflops(repeats: int) -> dict[str, float]:
    """GFLOP/s of a 1024^3 product at fp32 (sgemm) and bf16."""
    a, b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    a16, b16 = a.bfloat16(), b.bfloat16()
    s = best_s({"fp32": lambda: torch.mm(a, b), "bf16": lambda: torch.mm(a16, b16)}, 5, repeats)
    return {p: 2 * 1024**3 / t / 1e9 for p, t in s.items()}


def matmul_flops(fn) -> int:
    """The matmul FLOPs of one call of ``fn`` (forward and backward), by torch's flop counter."""
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops()


def tier1_update(precision: str):
    """One Tier I update of the paper's networks at ``precision``, as a no-argument function."""
    d = Tier1Config.load("paper").ddpg
    obs, act = gym.spaces.Box(-np.inf, np.inf, (OBS,), np.float32), gym.spaces.Box(-1.0, 1.0, (ACT,), np.float32)
    mids = [f"worker_{i}" for i in range(N)]
    torch.manual_seed(0)
    learner = (
        DDPGConfig()
        .environment(observation_space=obs, action_space=act)
        .multi_agent(policies=mids, policy_mapping_fn=lambda aid, *a, **k: aid)
        .training(
            actor_hiddens=list(d.actor_hiddens),
            critic_hiddens=list(d.critic_hiddens),
            actor_lr=d.actor_lr,
            critic_lr=d.critic_lr,
            gamma=d.gamma,
            tau=d.tau,
            train_batch_size_per_learner=BATCH,
            flat_replay=True,
            stacked_update=True,
            precision=precision,
        )
        .build_learner(spaces={m: (obs, act) for m in mids})
    )
    rng = np.random.default_rng(0)
    cols = {
        m: SampleBatch(
            {
                Columns.OBS: rng.normal(size=(BATCH, OBS)).astype(np.float32),
                Columns.ACTIONS: rng.uniform(-1, 1, (BATCH, ACT)).astype(np.float32),
                Columns.REWARDS: rng.normal(size=BATCH).astype(np.float32),
                Columns.NEXT_OBS: rng.normal(size=(BATCH, OBS)).astype(np.float32),
                Columns.TERMINATEDS: rng.random(BATCH) < 0.02,
            }
        )
        for m in mids
    }
    batch = MultiAgentBatch(cols, env_steps=BATCH)
    timesteps = {NUM_ENV_STEPS_SAMPLED_LIFETIME: 10**6}
    return lambda: learner.update(batch=batch, timesteps=timesteps, _no_metrics_reduce=True)


def tier2_update(precision: str, members: int, profile: str = "quick"):
    """One stacked Tier II update of ``members`` members of tier2.yaml's ``profile`` at ``precision``."""
    cfgs = [
        Tier2Config.load(profile, overrides={"dqn": {"precision": precision}, "w": 1.0 + k, "seed": k})
        for k in range(members)
    ]
    learner = build_dqn_config(cfgs, RANDOM_INIT).build_learner()
    K, B, D = members, cfgs[0].dqn.batch_size, cfgs[0].env.manager_obs_dim
    rng = np.random.default_rng(0)
    batch = {
        "obs": rng.normal(size=(K, B, D)).astype(np.float32),
        "new_obs": rng.normal(size=(K, B, D)).astype(np.float32),
        "actions": rng.integers(0, 4, (K, B)),
        "rewards": rng.normal(size=(K, B)).astype(np.float32),
        "terminateds": rng.random((K, B)) < 0.02,
        "n_step": np.ones((K, B), np.float32),
        "weights": np.ones((K, B), np.float32),
    }
    timesteps = {NUM_ENV_STEPS_SAMPLED_LIFETIME: 1}  # never a target copy: the update alone
    return lambda: learner.stacked_update(batch, timesteps)


DEFAULT_JSON = Path(__file__).with_name("precision.json")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=20, help="updates per timed block")
    parser.add_argument("--repeats", type=int, default=5, help="timed blocks; the best is kept")
    parser.add_argument("--members", type=int, nargs="+", default=[1, 8], help="Tier II stack sizes K")
    parser.add_argument(
        "--tier2-profile", default="quick", help="tier2.yaml profile of the Tier II rows (e.g. quick_n24_set)"
    )
    parser.add_argument("--json", type=Path, default=DEFAULT_JSON)
    args = parser.parse_args()
    if not native_bf16():
        # Emulated bf16 runs an update 20x slower or worse: time a little of it, and keep the
        # table of a native-bf16 machine (bench/precision.json) as it is.
        args.updates, args.repeats = min(args.updates, 2), min(args.repeats, 2)
        if args.json == DEFAULT_JSON:
            args.json = DEFAULT_JSON.with_name("precision_no_native_bf16.json")
        print(f"this CPU has no native bf16 matmul: bf16 is emulated; {args.updates} updates x {args.repeats} "
              f"blocks per row, written to {args.json}")  # fmt: skip

    updates = {"Tier I update": {p: tier1_update(p) for p in PRECISIONS}}
    for k in args.members:
        updates[f"Tier II update K={k}"] = {p: tier2_update(p, k, args.tier2_profile) for p in PRECISIONS}
    flops = {name: matmul_flops(fns["fp32"]) for name, fns in updates.items()}
    out = {"machine": platform.processor() or platform.machine(), "torch": torch.__version__, "threads": {}}
    out["tier2_profile"] = args.tier2_profile
    out["load_average_before"] = os.getloadavg()[0]  # other jobs on the cores: read the ratios with it
    for t in THREADS:
        torch.set_num_threads(t)
        rates = gemm_gflops(args.repeats)
        rows = {}
        for name, fns in updates.items():
            ms = {p: 1e3 * t for p, t in best_s(fns, args.updates, args.repeats).items()}
            rows[name] = {
                "ms": ms,
                "speedup": ms["fp32"] / ms["bf16"],
                "gflop": flops[name] / 1e9,
                # achieved matmul rate of each precision, as a share of each floor rate
                "share": {p: {floor: flops[name] / (ms[p] / 1e3) / 1e9 / rates[floor] for floor in rates} for p in ms},
            }
        out["threads"][t] = {"gemm_gflops": rates, "rows": rows}
        print(f"\n{t} torch thread{'s' if t > 1 else ''}: sgemm fp32 {rates['fp32']:.0f} GFLOP/s, gemm bf16 "
              f"{rates['bf16']:.0f} GFLOP/s (bf16 / fp32 = {rates['bf16'] / rates['fp32']:.2f}x)")  # fmt: skip
        print(f"  {'':<20}{'fp32 ms':>9}{'bf16 ms':>9}{'bf16 x':>8}   share of sgemm fp32 | of gemm bf16")
        for name, r in rows.items():
            s = r["share"]
            print(f"  {name:<20}{r['ms']['fp32']:>9.2f}{r['ms']['bf16']:>9.2f}{r['speedup']:>7.2f}x"
                  f"   fp32 {s['fp32']['fp32']:.0%} bf16 {s['bf16']['fp32']:.0%} | fp32 {s['fp32']['bf16']:.0%} "
                  f"bf16 {s['bf16']['bf16']:.0%}")  # fmt: skip
    torch.set_num_threads(1)
    out["load_average_after"] = os.getloadavg()[0]
    print(f"\nload average {out['load_average_before']:.1f} before, {out['load_average_after']:.1f} after")
    write_json(args.json, out)
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
