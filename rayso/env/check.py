"""``rayso env-check``: build the env, play one game with random actions, print a summary."""

from __future__ import annotations

import argparse

import numpy as np

from rayso.env.config import EnvConfig
from rayso.env.pettingzoo_env import SoSParallelEnv
from rayso.env.policies import random_actions


def main(args: argparse.Namespace) -> None:
    config = EnvConfig.from_dict(
        {"num_agents": args.num_agents, "num_landmarks": args.num_landmarks, "resource": args.resource}
    )
    env = SoSParallelEnv(config)
    rng = np.random.default_rng(args.seed)
    obs, _ = env.reset(seed=args.seed)
    regret, cost, steps = 0.0, 0.0, 0
    while env.agents:
        actions = random_actions(rng, 1, config.num_agents)[0]  # (N, 2)
        obs, _, _, _, infos = env.step({a: actions[i] for i, a in enumerate(env.possible_agents)})
        regret += sum(info["regret"] for info in infos.values())
        cost += next(iter(infos.values()))["cost"]
        steps += 1
    print(f"agents {config.num_agents}, landmarks {config.num_landmarks}, resource {config.resource}, seed {args.seed}")
    print(f"obs dim {config.obs_dim} (manager {config.manager_obs_dim}), steps {steps}")
    print(f"mean regret per agent-step {regret / (steps * config.num_agents):.4f} (random actions)")
    print(f"total cost {cost:.4f} (unweighted; score = regret + {config.weight} * cost)")
