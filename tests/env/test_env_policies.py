"""The scripted reference and the random floor that Tier I reports compare against."""

from __future__ import annotations

import numpy as np
import pytest

from rayso.env import EnvConfig, SoSVectorEnv
from rayso.env.policies import assign_landmarks, random_actions, reference_actions


def mean_regret(config: EnvConfig, policy: str, worlds: int = 200) -> float:
    """Mean regret per agent-step over one 50-step game in each of ``worlds`` worlds."""
    env = SoSVectorEnv(config, num_worlds=worlds)
    _, info = env.reset(np.arange(10_000, 10_000 + worlds))  # not the tuning seeds 0..499
    rng = np.random.default_rng(0)
    total = 0.0
    for _ in range(config.max_steps):
        if policy == "reference":
            actions = reference_actions(info["full_obs"], config)
        else:
            actions = random_actions(rng, worlds, config.num_agents)
        _, _, _, _, info = env.step(actions)
        total += info["regret"].mean()
    return total / config.max_steps


def test_reference_is_far_below_random():
    config = EnvConfig()
    reference, floor = mean_regret(config, "reference"), mean_regret(config, "random")
    # Measured: reference ~0.12, random ~0.88 per agent-step on N = L = 3.
    assert reference < 0.16, reference
    assert floor > 0.7, floor


@pytest.mark.parametrize("n,l", [(2, 4), (4, 2), (3, 3)])
def test_assignment_covers_min_n_l_landmarks(n, l):
    config = EnvConfig(num_agents=n, num_landmarks=l)
    env = SoSVectorEnv(config, num_worlds=20)
    _, info = env.reset(np.arange(20))
    target = assign_landmarks(info["full_obs"], config)
    assert target.shape == (20, n) and target.min() >= 0 and target.max() < l
    for row in target:
        assert len(set(row.tolist())) == min(n, l)
    actions = reference_actions(info["full_obs"], config)
    assert actions.shape == (20, n, 2) and np.abs(actions).max() <= 1.0


def test_random_actions_fill_the_box():
    a = random_actions(np.random.default_rng(1), 100, 3)
    assert a.shape == (100, 3, 2) and a.min() >= -1 and a.max() <= 1
    assert a.min() < -0.95 and a.max() > 0.95
