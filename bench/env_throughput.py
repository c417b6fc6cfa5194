"""Env steps per second: mpe2 simple_spread (v4, or v3 on mpe2 1.1; the baseline) vs rayso's single and batched env.

One "world-step" is one step of one world: physics, the workers' observation under a resource
option, regret and cost. Every row draws random actions each step and resets when its episodes
end (mpe2 and rayso both run 50-step episodes here), so resets are in the rate.

    .venv/bin/python bench/env_throughput.py [--seconds 3] [--worlds 256]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rayso.env import EnvConfig, SoSCore, SoSParallelEnv, SoSVectorEnv


def rate(run_for: float, step) -> float:
    """World-steps per second of ``step()`` (which returns how many world-steps it made)."""
    step()  # warm-up
    done, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < run_for:
        done += step()
    return done / elapsed


def mpe2_parallel(run_for: float) -> float:
    try:  # mpe2 >= 1.2 names it simple_spread_v4 (same world), 1.1 simple_spread_v3
        from mpe2 import simple_spread_v4 as simple_spread
    except ImportError:
        from mpe2 import simple_spread_v3 as simple_spread

    env = simple_spread.parallel_env(N=3, continuous_actions=True, max_cycles=50)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def step() -> int:
        env.step({a: rng.uniform(0, 1, 5).astype(np.float32) for a in env.agents})
        if not env.agents:
            env.reset()
        return 1

    return rate(run_for, step)


def rayso_parallel(run_for: float, config: EnvConfig) -> float:
    env = SoSParallelEnv(config)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def step() -> int:
        env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
        if not env.agents:
            env.reset()
        return 1

    return rate(run_for, step)


def rayso_vector(run_for: float, config: EnvConfig, worlds: int) -> float:
    env = SoSVectorEnv(config, num_worlds=worlds)
    episode = [0]
    env.reset(np.arange(worlds))
    rng = np.random.default_rng(0)

    def step() -> int:
        env.step(rng.uniform(-1, 1, size=(worlds, config.num_agents, 2)))
        if env.done:
            episode[0] += 1
            env.reset(np.arange(worlds) + episode[0] * worlds)
        return worlds

    return rate(run_for, step)


def rayso_core(run_for: float, config: EnvConfig, worlds: int) -> float:
    """The bare core, no validation: step + observation under an option + regret + cost."""
    core = SoSCore(config)
    state = [core.reset(np.arange(worlds))]
    options = np.full(worlds, 3)  # both: the communication path is the dearest
    rng = np.random.default_rng(0)

    def step() -> int:
        s = core.step(state[0], rng.uniform(-1, 1, size=(worlds, config.num_agents, 2)))
        core.observe(s, options), core.regret(s), core.cost(options)
        state[0] = core.reset(np.arange(worlds)) if s.t[0] >= config.max_steps else s
        return worlds

    return rate(run_for, step)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per row")
    parser.add_argument("--worlds", type=int, default=256, help="B of the batched rows")
    args = parser.parse_args()
    config = EnvConfig(resource="both")
    b = args.worlds
    rows = [("mpe2 simple_spread parallel_env (N=3, continuous)", mpe2_parallel(args.seconds))]
    rows.append(("rayso SoSParallelEnv (B=1)", rayso_parallel(args.seconds, config)))
    rows.append((f"rayso SoSVectorEnv (B={b}, resource=both)", rayso_vector(args.seconds, config, b)))
    rows.append(
        (f"rayso SoSVectorEnv (B={b}, resource=random)", rayso_vector(args.seconds, EnvConfig(resource="random"), b))
    )
    rows.append((f"rayso SoSCore (B={b}, option=both, no validation)", rayso_core(args.seconds, config, b)))
    base = rows[0][1]
    print(f"{'env':<56} {'world-steps/s':>14} {'x mpe2':>8}")
    for name, r in rows:
        print(f"{name:<56} {r:>14,.0f} {r / base:>8.1f}")
    print("baseline: mpe2 (same run); target B=256 >= 100x")


if __name__ == "__main__":
    main()
