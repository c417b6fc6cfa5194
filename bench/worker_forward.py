"""The frozen workers' forward, as Tier II runs it once a step on its 64 worlds: the published
relational set workers at N = 6, 12 and 24, ReLU in place (as shipped) against the same modules
with each ReLU out of place (the baseline, measured in the same run). The actions of both must be
equal to the bit; the ratio is baseline / shipped (> 1: in place is faster). One torch thread,
this process's CPU time, median over the rounds.

    python bench/worker_forward.py [--worlds 64] [--rounds 30]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from rayso.tier1.workers import load_workers

ROOT = Path(__file__).resolve().parent.parent
PUBLISHED = {
    6: "docs/results/quick_n6_relational_draws3/workers",
    12: "docs/results/quick_n12_relational/workers",
    24: "docs/results/quick_n24_relational/workers",
}


def _set_inplace(workers, inplace: bool) -> None:
    for module in workers.modules.values():
        for layer in module.modules():
            if isinstance(layer, torch.nn.ReLU):
                layer.inplace = inplace


def _median_ms(workers, obs: np.ndarray, rounds: int) -> tuple[float, np.ndarray]:
    actions = workers(obs)  # warm-up
    times = []
    for _ in range(rounds):
        start = time.process_time()
        actions = workers(obs)
        times.append(time.process_time() - start)
    return 1000 * float(np.median(times)), actions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=64, help="worlds a forward serves (tier2 num_envs)")
    parser.add_argument("--rounds", type=int, default=30, help="timed forwards per case")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"{'N':>3} {'shipped ms':>11} {'out-of-place ms':>16} {'ratio':>6}  same actions")
    for n, folder in PUBLISHED.items():
        workers = load_workers(ROOT / folder)
        env = workers.env
        rng = np.random.default_rng(0)
        obs = (0.5 * rng.normal(size=(args.worlds, env.num_agents, env.obs_dim))).astype(np.float32)
        shipped, a = _median_ms(workers, obs, args.rounds)
        _set_inplace(workers, False)
        baseline, b = _median_ms(workers, obs, args.rounds)
        print(f"{n:>3} {shipped:>11.1f} {baseline:>16.1f} {baseline / shipped:>6.2f}  {np.array_equal(a, b)}")


if __name__ == "__main__":
    main()
