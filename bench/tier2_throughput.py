"""Tier II throughput: the manager's sampling rate through RLlib, and 1,000-game evaluation time.

Baseline, measured in the same run and setting: RLlib's multi-agent EnvRunner over the same
world as a one-agent ``MultiAgentEnv`` (``{"manager": ...}``), vectorised by gymnasium's sync
mode. Candidate: the single-agent EnvRunner over ``ManagerVectorEnv`` (``vector_entry_point``:
B worlds per call, one batched worker forward per step). Both sample with the DQN module
exploring (epsilon-greedy forward per step), num_env_runners = 0, one torch thread.

    python bench/tier2_throughput.py [--workers checkpoints/quick/tier1] [--manager checkpoints/quick/tier2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from rayso.manager_env import RANDOM_INIT, ManagerEnv, single_thread_torch
from rayso.tier2 import Tier2Config, build_dqn_config

MA_ENV = "rayso_manager_ma"
NULL_ENV = "rayso_null_vector"


class NullVectorEnv:
    """Same spaces and 50-step games as the manager env, no physics and no workers: the rate
    RLlib's single-agent runner itself allows (the ceiling for the manager env)."""

    def __new__(cls, config):
        import gymnasium as gym

        from rayso.env.config import EnvConfig
        from rayso.manager_env import manager_spaces

        obs_space, act_space = manager_spaces(EnvConfig())
        n = int(config["num_envs"])

        class _Null(gym.vector.VectorEnv):
            metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

            def __init__(self):
                self.num_envs = n
                self.single_observation_space, self.single_action_space = obs_space, act_space
                self.observation_space = gym.vector.utils.batch_space(obs_space, n)
                self.action_space = gym.vector.utils.batch_space(act_space, n)
                self.t = 0

            def reset(self, *, seed=None, options=None):
                self.t = 0
                return np.zeros((n, obs_space.shape[0]), np.float32), {}

            def step(self, actions):
                if self.t >= 50:
                    return self.reset()[0], np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), {}
                self.t += 1
                return (np.zeros((n, obs_space.shape[0]), np.float32), np.zeros(n), np.zeros(n, bool),
                        np.full(n, self.t >= 50), {})

        return _Null()


def _ma_env_class():
    from ray.rllib.env.multi_agent_env import MultiAgentEnv

    class ManagerMultiAgentEnv(MultiAgentEnv):
        """The same world, as a one-agent MultiAgentEnv (the multi-agent runner's format)."""

        def __init__(self, config=None):
            super().__init__()
            self._env = ManagerEnv(dict(config or {}))
            self.agents = self.possible_agents = ["manager"]
            self.observation_spaces = {"manager": self._env.observation_space}
            self.action_spaces = {"manager": self._env.action_space}

        def reset(self, *, seed=None, options=None):
            obs, info = self._env.reset(seed=seed)
            return {"manager": obs}, {"manager": info}

        def step(self, actions):
            obs, r, term, trunc, info = self._env.step(actions["manager"])
            return ({"manager": obs}, {"manager": r}, {"manager": term, "__all__": term},
                    {"manager": trunc, "__all__": trunc}, {"manager": info})

    return ManagerMultiAgentEnv


def rate(runner, steps: int, repeats: int = 3) -> float:
    """Best-of-``repeats`` env steps per second of ``runner.sample(num_timesteps=steps)``."""
    runner.sample(num_timesteps=min(steps, 500), explore=True)  # warm-up: first reset, caches
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        episodes = runner.sample(num_timesteps=steps, explore=True)
        n = sum(len(e) for e in episodes)
        best = max(best, n / (time.perf_counter() - t0))
    return best


def single_agent_runner(cfg: Tier2Config, workers: str, num_envs: int):
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

    config = build_dqn_config(cfg, workers).env_runners(num_envs_per_env_runner=num_envs)
    return SingleAgentEnvRunner(config=config)


def multi_agent_runner(cfg: Tier2Config, workers: str, num_envs: int):
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
    from ray.tune.registry import register_env

    cls = _ma_env_class()
    register_env(MA_ENV, lambda c: cls(c))
    config = (build_dqn_config(cfg, workers)
              .environment(MA_ENV)
              .env_runners(num_envs_per_env_runner=num_envs, gym_env_vectorize_mode="sync")
              .multi_agent(policies={"manager"}, policy_mapping_fn=lambda aid, *a, **k: "manager"))
    return MultiAgentEnvRunner(config=config)


def null_runner(cfg: Tier2Config, num_envs: int):
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner
    from ray.tune.registry import register_env

    register_env(NULL_ENV, lambda c: NullVectorEnv(c))
    config = build_dqn_config(cfg, RANDOM_INIT).environment(NULL_ENV).env_runners(num_envs_per_env_runner=num_envs)
    return SingleAgentEnvRunner(config=config)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", default=None, help="Tier I checkpoint (default: checkpoints/quick/tier1 if present, else random_init)")
    parser.add_argument("--manager", default=None, help="Tier II checkpoint for the evaluation timing")
    parser.add_argument("--steps", type=int, default=12_800, help="env steps per timed sample (64-world runs)")
    args = parser.parse_args()
    single_thread_torch()
    default = Path("checkpoints/quick/tier1")
    workers = args.workers or (str(default) if (default / "workers.json").is_file() else RANDOM_INIT)
    cfg = Tier2Config.load("quick")
    print(f"Tier II sampling throughput (env steps/s, exploring DQN module; workers: {workers})")
    print(f"{'worlds':>6}  {'multi-agent runner (baseline)':>30}  {'single-agent + vector env':>26}  {'ratio':>6}"
          f"  {'RLlib ceiling (null vector env)':>32}")
    for num_envs in (1, 64):
        steps = args.steps if num_envs > 1 else max(args.steps // 16, 500)
        ma = multi_agent_runner(cfg, workers, num_envs)
        ma_rate = rate(ma, steps)
        ma.stop()
        sa = single_agent_runner(cfg, workers, num_envs)
        sa_rate = rate(sa, steps)
        sa.stop()
        null = null_runner(cfg, num_envs)
        null_rate = rate(null, steps)
        null.stop()
        print(f"{num_envs:>6}  {ma_rate:>30,.0f}  {sa_rate:>26,.0f}  {sa_rate / ma_rate:>5.1f}x"
              f"  {null_rate:>32,.0f}", flush=True)
    import os

    print("target: >= 20,000 env steps/s at 64 worlds (single-agent + vector env); "
          f"load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    from rayso.evaluate import DEFAULT_MANAGERS, evaluate
    from rayso.manager_env import resolve_workers
    from rayso.managers import LearnedManager, make_manager
    from rayso.tier2 import manager_module_spec

    frozen = resolve_workers(workers, cfg.env)
    if args.manager:
        learned = make_manager("learned", checkpoint=args.manager)
    else:  # an untrained Q module costs the same forward pass as a trained one
        learned = LearnedManager(manager_module_spec(cfg).build())
    games, seed = cfg.eval.games, cfg.eval.seed
    evaluate({"learned": learned}, frozen, cfg.env, 10, seed)  # warm-up
    t0 = time.perf_counter()
    evaluate({"learned": learned}, frozen, cfg.env, games, seed)
    one = time.perf_counter() - t0
    managers = {n: (learned if n == "learned" else make_manager(n)) for n in DEFAULT_MANAGERS}
    t0 = time.perf_counter()
    evaluate(managers, frozen, cfg.env, games, seed)
    six = time.perf_counter() - t0
    print(f"evaluation, {games} games x {cfg.env.max_steps} steps in one batch: learned manager "
          f"{one:.2f} s (target <= 5 s); all {len(managers)} managers {six:.2f} s "
          f"({games * cfg.env.max_steps / one:,.0f} env steps/s)")


if __name__ == "__main__":
    main()
