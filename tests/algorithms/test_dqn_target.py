"""Tier II's target network is copied every `dqn.target_update_steps` sampled env steps counted
per gradient update, not once per sampling round (all updates of a round used to carry the same
env-step count, so RLlib's check passed at most once per round)."""

from __future__ import annotations

import pytest
import torch

from rayso.algorithms.dqn.dqn import update_stamp
from rayso.tier2.config import Tier2Config
from rayso.tier2.manager_env import RANDOM_INIT
from rayso.tier2.train import build_dqn_config

ROUNDS = 3
NUM_ENVS = 4  # a round samples 4 games x 50 steps = 200 env steps
BATCH, INTENSITY = 16, 1.6  # 1.6 x 200 / 16 = 20 gradient updates per round, stamped 10 steps apart
FREQ = 50  # a copy every 5 updates: 4 per round


def _expected_copies(rounds: int, sampled: int, updates: int, freq: int) -> int:
    """RLlib's DQNLearner rule (copy when stamp - last copy's stamp >= freq) over our stamps."""
    last = copies = 0
    for r in range(rounds):
        for k in range(updates):
            stamp = update_stamp((r + 1) * sampled, sampled, k, updates)
            if stamp - last >= freq:
                copies, last = copies + 1, stamp
    return copies


def test_update_stamps_spread_a_round_over_its_updates():
    assert [update_stamp(400, 200, k, 4) for k in range(4)] == [250, 300, 350, 400]
    assert [update_stamp(7, 7, k, 3) for k in range(3)] == [2, 4, 7]


def test_target_copies_follow_target_update_steps_per_gradient_update(ray_local):
    cfg = Tier2Config.load(
        "quick",
        overrides={
            "tier2": {"num_envs": NUM_ENVS},
            "dqn": {
                "hiddens": [16],
                "batch_size": BATCH,
                "training_intensity": INTENSITY,
                "learning_starts": 0,
                "target_update_steps": FREQ,
                "buffer_size": 1000,
            },
        },
    )
    algo = build_dqn_config(cfg, RANDOM_INIT).build_algo()
    try:
        learner = algo.learner
        mid = learner.mids[0]
        # The stamp each gradient update hands to RLlib's target rule, and whether it copied.
        updates, copies = [], []
        real_after = learner.after_gradient_based_update

        def recording_after(*, timesteps):
            before = learner.last_update_ts_by_mid[mid]
            updates.append(timesteps["num_env_steps_sampled_lifetime"])
            real_after(timesteps=timesteps)
            if learner.last_update_ts_by_mid[mid] != before:
                copies.append(updates[-1])
                for online, target in zip(learner.params, learner.targets):
                    assert torch.equal(online, target)  # tau = 1: a copy

        learner.after_gradient_based_update = recording_after
        for _ in range(ROUNDS):
            algo.training_step()
    finally:
        algo.stop()
    sampled = NUM_ENVS * cfg.env.max_steps
    per_round = int(INTENSITY * sampled / BATCH)
    assert len(updates) == ROUNDS * per_round == 60
    assert updates == [
        update_stamp((r + 1) * sampled, sampled, k, per_round) for r in range(ROUNDS) for k in range(per_round)
    ]
    want = _expected_copies(ROUNDS, sampled, per_round, FREQ)
    assert want == ROUNDS * per_round * (sampled // per_round) // FREQ == 12  # one copy per 5 updates
    assert len(copies) == want and cfg.dqn.tau == 1.0
    assert want > ROUNDS  # what one shared stamp per round could at most give


@pytest.mark.parametrize("freq, want", [(200, 3), (400, 1), (10, 60)])
def test_expected_copies_rule(freq, want):
    """The rule above: a period of a whole round copies once per round, two rounds every other
    round, one shorter than the spacing of the stamps at every update."""
    assert _expected_copies(ROUNDS, 200, 20, freq) == want
