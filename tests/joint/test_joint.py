"""The joint run (rayso.joint): a tiny run planted beside tiny runs of the two tiers it replaces.

Checked: both kinds of module (the workers' DDPG, the manager's DQN) receive gradient updates;
the manager's option of a step reaches the workers' observations of that same step; the joint
run's games and each learner's updates equal the two-tier study's, which the two engines'
own runs are counted against (``tier1_counts``, ``tier2_counts``). Budget: ~40 s on 2 cores.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from rayso.joint.algorithm import MANAGER_ID, JointDDPG
from rayso.joint.budget import Schedule, joint_configs, tier1_counts, tier2_counts
from rayso.joint.train import build_joint_config
from rayso.tier1.config import Tier1Config
from rayso.tier1.train import build_ddpg_config, run_counters
from rayso.tier2.config import Tier2Config
from rayso.tier2.train import read_run_info, train_members

T = 50


def tiny_configs() -> tuple[Tier1Config, Tier2Config]:
    t1 = Tier1Config.load("joint_quick")
    t1 = dataclasses.replace(
        t1,
        tier1=dataclasses.replace(t1.tier1, games=20, num_envs=2, torch_threads=1),
        ddpg=dataclasses.replace(
            t1.ddpg, actor_hiddens=(16,), critic_hiddens=(16,), batch_size=32, buffer_size=20_000,
            learning_starts=300, initial_random_steps=100, updates_per_step=0.05,
        ),
    )  # fmt: skip
    t2 = Tier2Config.load("quick")
    t2 = dataclasses.replace(
        t2,
        tier2=dataclasses.replace(t2.tier2, games=200, num_envs=16),
        dqn=dataclasses.replace(t2.dqn, hiddens=(32,), batch_size=32, buffer_size=5_000, learning_starts=1_000,
                                training_intensity=1.0, epsilon_games=100, target_update_steps=500),
    )  # fmt: skip
    return t1, t2


def train_to(algo, steps: int) -> dict:
    """``algo.train()`` until ``steps`` env steps are sampled (Tune's stop rule of Tier I)."""
    result = {}
    while run_counters(result)[1] < steps:
        result = algo.train()
    return result


def params(module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


@pytest.fixture(scope="module")
def joint_run(ray_local):
    t1, t2 = tiny_configs()
    j1, j2, budget = joint_configs(t1, t2)
    algo = build_joint_config(j1, j2, budget).build_algo()
    workers = algo.learner_group._learner.module
    before = {mid: params(workers[mid]) for mid in workers.keys()}
    before[MANAGER_ID] = params(algo.manager.module[MANAGER_ID])
    result = train_to(algo, j1.tier1.games * T)
    yield algo, budget, before, result
    algo.stop()


def test_budget_of_the_quick_study_spreads_each_learners_two_tier_updates():
    t1, t2 = Tier1Config.load("joint_quick"), Tier2Config.load("quick")
    j1, j2, b = joint_configs(t1, t2)
    assert (b.tier1.games, b.tier2.games) == (12_000, 3_072)  # what the two engines play
    assert b.games >= b.tier1.games + b.tier2.games and b.games % (10 * t1.tier1.num_envs) == 0
    assert j1.tier1.games == j2.tier2.games == b.games
    for schedule, counts in ((b.workers, b.tier1), (b.manager, b.tier2)):
        assert sum(schedule.at(r) for r in range(1, b.rounds + 1)) == counts.updates
    # Each schedule in steps is stretched by the run's length over its tier's.
    assert j1.ddpg.exploration_noise_steps == round(t1.ddpg.exploration_noise_steps * b.games / 12_000)
    assert j2.dqn.epsilon_games == round(t2.dqn.epsilon_games * b.games / 3_072)
    assert j2.dqn.target_update_steps == round(t2.dqn.target_update_steps * b.games / 3_072)
    assert j2.dqn.buffer_size == round(t2.dqn.buffer_size * b.games / 3_072)
    assert j1.ddpg.buffer_size == round(t1.ddpg.buffer_size * b.games / 12_000)


def test_schedule_spreads_evenly_and_only_over_its_rounds():
    s = Schedule(first=3, last=7, updates=12)
    per_round = [s.at(r) for r in range(1, 10)]
    assert per_round[:2] == [0, 0] and per_round[7:] == [0, 0]
    assert sum(per_round) == 12 and max(per_round) - min(per_round[2:7]) <= 1


def test_both_kinds_of_module_receive_gradient_updates(joint_run):
    algo, budget, before, _ = joint_run
    workers = algo.learner_group._learner.module
    for mid in workers.keys():
        changed = [not torch.equal(a, b) for a, b in zip(before[mid], params(workers[mid]))]
        assert all(changed), f"worker module {mid} kept some weights"
    manager = params(algo.manager.module[MANAGER_ID])
    assert all(not torch.equal(a, b) for a, b in zip(before[MANAGER_ID], manager))
    assert algo.updates_made > 0 and algo.counts["manager_updates"] > 0


def test_the_budget_counts_equal_the_two_tier_studys(joint_run, tmp_path):
    algo, budget, _, result = joint_run
    t1, t2 = tiny_configs()
    # The two tiers' own engines, at the same configs, count what tier1_counts/tier2_counts say.
    two_tier = dataclasses.replace(t1, tier1=dataclasses.replace(t1.tier1, mode="two_tier"))
    ddpg = build_ddpg_config(two_tier).build_algo()
    try:
        games1, _ = run_counters(train_to(ddpg, two_tier.tier1.games * T))
        assert (games1, ddpg.updates_made) == (tier1_counts(two_tier).games, tier1_counts(two_tier).updates)
    finally:
        ddpg.stop()
    train_members([t2], "random_init", [tmp_path / "manager"])
    info = read_run_info(tmp_path / "manager")
    assert (info["games_trained"], info["timers"]["updates"]) == (tier2_counts(t2).games, tier2_counts(t2).updates)
    # The joint run: the two tiers' games in one run, each learner's two-tier updates.
    games, _ = run_counters(result)
    assert games == budget.games >= games1 + info["games_trained"]
    assert algo.counts["rounds"] == budget.rounds
    assert algo.updates_made == ddpg.updates_made
    assert algo.counts["manager_updates"] == info["timers"]["updates"]


def test_the_managers_option_reaches_the_workers_observation_in_the_same_step(joint_run):
    algo = joint_run[0]
    runner = algo.env_runner_group.local_env_runner
    venv = runner._venv
    built, booked = [], []
    set_options, step = venv.set_options, venv.step

    def recording_set_options(options):
        obs = set_options(options)
        built.append((np.array(options), obs.copy()))
        return obs

    def recording_step(actions, options=None):
        booked.append(np.array(venv.next_options))
        return step(actions, options)

    venv.set_options, venv.step = recording_set_options, recording_step
    try:
        runner.take_rollouts()
        episodes = runner.sample(num_timesteps=runner.num_envs * T, explore=True)
    finally:
        venv.set_options, venv.step = set_options, step
    ((rollout, _),) = runner.take_rollouts()
    chosen = rollout.actions[:, :, 0]  # (T, B): the manager's option of each step
    assert len(built) == len(booked) == T
    for t in range(T):
        options, obs = built[t]
        # The step books the option the manager chose for it, under which the workers' obs was built.
        assert np.array_equal(options, chosen[t]) and np.array_equal(booked[t], chosen[t])
        for b, ep in enumerate(episodes):
            for i, agent in enumerate(venv.agents):
                assert np.allclose(ep.agent_episodes[agent].get_observations(t), obs[b, i])
    assert len(np.unique(chosen)) > 1  # the options vary: the check above could fail


def test_a_joint_checkpoint_restores_the_manager(joint_run, tmp_path):
    algo = joint_run[0]
    algo.save_to_path(str(tmp_path / "ckpt"))
    back = JointDDPG.from_checkpoint(str(tmp_path / "ckpt"))
    try:
        assert back.counts == algo.counts and back.curve == algo.curve
        for mine, theirs in zip(algo.manager_replay.replays, back.manager_replay.replays):
            assert theirs.size == mine.size > 0
            again = theirs.sample(64)
            for key, rows in mine.sample(64).items():  # the same rows and the same sampler
                np.testing.assert_array_equal(again[key], rows)
        for a, b in zip(params(algo.manager.module[MANAGER_ID]), params(back.manager.module[MANAGER_ID])):
            assert torch.equal(a, b)
    finally:
        back.stop()


def test_joint_mode_needs_the_fast_path():
    t1, _ = tiny_configs()
    with pytest.raises(ValueError, match="ddpg.fast_path"):
        dataclasses.replace(t1, ddpg=dataclasses.replace(t1.ddpg, fast_path=False))


def test_a_two_tier_profile_is_refused_as_a_joint_run():
    with pytest.raises(ValueError, match="tier1.mode"):
        joint_configs(Tier1Config.load("quick"), Tier2Config.load("quick"))
