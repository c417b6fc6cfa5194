"""Tier II bundles: K settings trained at once, each saved as a one-setting trial's manager.

Budget: a few seconds per bundle (200 games on 8 worlds, a 32x32 Q network, scripted workers)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from rayso.common.seeding import EVAL_SEED_BASE
from rayso.tier2.bundle import check_members, epsilon_at, train_bundle
from rayso.tier2.config import Tier2Config
from rayso.tier2.evaluate import evaluate, summarize
from rayso.tier2.manager_env import resolve_workers
from rayso.tier2.managers import load_learned, make_manager

TINY = {
    "tier2": {"games": 60, "num_envs": 8},
    "dqn": {"hiddens": [32, 32], "learning_starts": 500, "batch_size": 32, "buffer_size": 5000,
            "training_intensity": 1.0, "epsilon_games": 30, "target_update_steps": 500},
}  # fmt: skip


def _member(w: float, cv: float = 0.2, cc: float = 0.1, seed: int = 0, **extra) -> Tier2Config:
    return Tier2Config.load("quick", overrides={**TINY, "w": w, "vision_cost": cv, "comm_cost": cc, "seed": seed,
                                                **extra})  # fmt: skip


def test_members_may_differ_only_in_their_setting_and_seed():
    check_members([_member(1.0), _member(10.0, 0.5, 0.1, seed=3)])
    with pytest.raises(ValueError, match=r"member 1 differs .* `dqn.lr`"):
        check_members([_member(1.0), _member(1.0, dqn={**TINY["dqn"], "lr": 1e-3})])


def test_epsilon_follows_rllibs_linear_schedule():
    cfg = _member(1.0)
    end = cfg.dqn.epsilon_games * cfg.env.max_steps
    assert epsilon_at(cfg, 0) == cfg.dqn.epsilon_start
    assert epsilon_at(cfg, end // 2) == pytest.approx((cfg.dqn.epsilon_start + cfg.dqn.epsilon_floor) / 2)
    assert epsilon_at(cfg, 10 * end) == cfg.dqn.epsilon_floor


def test_a_bundle_trains_one_manager_per_member(tmp_path):
    members = [_member(1.0, seed=0), _member(10.0, 0.5, 0.1, seed=1)]
    rows = []
    outcome = train_bundle(members, "greedy", [tmp_path / "m0", tmp_path / "m1"], progress=rows.append)
    assert outcome.failed == {}
    outs = [outcome.trained[0], outcome.trained[1]]
    # 8 worlds: iterations of 25 rounds (200 games), the first past the 60-game budget
    assert [r["games"] for r in rows] == [200] and len(rows[0]["episode_return_mean"]) == 2
    for k, (cfg, out) in enumerate(zip(members, outs)):
        info = json.loads((out / "tier2.json").read_text())
        assert info["bundle"] == {"members": 2, "member": k} and info["games_trained"] == 200
        assert info["config"]["env"]["weight"] == cfg.env.weight and info["timers"]["updates"] > 0
    learned = [load_learned(out) for out in outs]  # restorable as a one-setting trial's manager
    obs = torch.randn(16, members[0].env.manager_obs_dim)
    with torch.no_grad():
        q0, q1 = (m.module.compute_q_values({"obs": obs})["qf_preds"] for m in learned)
    assert not torch.allclose(q0, q1)  # two members, two networks
    # Each evaluates like any manager, at its own setting: the w = 10 member's score weighs cost 10x.
    workers = resolve_workers("greedy", members[0].env)
    for cfg, out in zip(members, outs):
        managers = {"learned": make_manager("learned", checkpoint=out)}
        games, _ = evaluate(managers, workers, cfg.env, 20, EVAL_SEED_BASE)
        table = summarize(games)
        assert np.isclose(table.loc["learned", "score"], table.loc["learned", "regret"] + cfg.env.weight
                          * table.loc["learned", "cost"])  # fmt: skip


def test_a_bad_bundle_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(ValueError, match="out_dirs"):
        train_bundle([_member(1.0), _member(2.0)], "greedy", [tmp_path / "only_one"])
    assert not (tmp_path / "only_one").exists()


def test_a_member_that_goes_non_finite_is_stopped_and_named_and_the_others_finish(tmp_path):
    """Member 1's weight ratio makes its rewards overflow float32 (-inf TD targets): it is stopped
    at its first update and named, and member 0 trains to the weights it reaches alone."""
    good, bad = _member(1.0, seed=0), _member(1e300, 10.0, 10.0, seed=1)
    outcome = train_bundle([good, bad], "greedy", [tmp_path / "good", tmp_path / "bad"])
    assert list(outcome.trained) == [0] and list(outcome.failed) == [1]
    assert "not finite" in outcome.failed[1]
    record = json.loads((tmp_path / "bad" / "failed.json").read_text())
    assert record["w"] == 1e300 and record["seed"] == 1 and record["reason"] == outcome.failed[1]
    assert not (tmp_path / "bad" / "manager").exists()
    alone = train_bundle([good], "greedy", [tmp_path / "alone"])
    obs = torch.randn(16, good.env.manager_obs_dim)
    with torch.no_grad():
        q_bundle, q_alone = (load_learned(out).module.compute_q_values({"obs": obs})["qf_preds"]
                             for out in (outcome.trained[0], alone.trained[0]))  # fmt: skip
    torch.testing.assert_close(q_bundle, q_alone, rtol=1e-4, atol=1e-5)


@pytest.mark.learning
def test_bundled_managers_score_as_one_setting_trials_over_training_seeds(tmp_path):
    """Budget: 4 settings x 3 Tier II seeds, 1,000 training games each (quick profile, scripted
    greedy workers), once as one K = 4 bundle per seed and once as four RLlib one-setting trials;
    every manager plays the same 300 held-out games at its setting. Threshold: over the 12
    (setting, seed) training runs, the mean score difference bundle - trial has a 95% t-interval
    that holds 0 and is narrower than +-2.5 points (the scores are ~60; a bundle that trained
    worse, or not at all, lies outside it). The members' random streams are not RLlib's, so one
    run's per-game CI measures that run's luck, not the method: the unit here is a training run."""
    import ray
    import scipy.stats

    from rayso.common import stats
    from rayso.tier2 import train as tier2

    settings = ((1.0, 0.2, 0.1), (1.0, 0.5, 0.1), (1.0, 0.1, 0.5), (10.0, 0.2, 0.1))
    diffs = []
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        for seed in (1, 2, 3):
            cfgs = [Tier2Config.load("quick", overrides={"w": w, "vision_cost": cv, "comm_cost": cc, "seed": seed,
                                                         "games": 1000}) for w, cv, cc in settings]  # fmt: skip
            bundle = train_bundle(cfgs, "greedy", [tmp_path / f"b{seed}_{k}" for k in range(4)])
            assert not bundle.failed
            for k, cfg in enumerate(cfgs):
                trial = tier2.train(cfg, "greedy", tmp_path / f"t{seed}_{k}", progress=False)
                managers = {
                    "bundle": make_manager("learned", checkpoint=bundle.trained[k]),
                    "trial": make_manager("learned", checkpoint=trial),
                }
                games, _ = evaluate(managers, resolve_workers("greedy", cfg.env), cfg.env, 300, EVAL_SEED_BASE)
                diffs.append(stats.paired_diff(games, "bundle", "trial").mean)
    finally:
        ray.shutdown()
    d = np.array(diffs)
    half = scipy.stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d))
    assert abs(d.mean()) <= half, f"bundle - trial {d.mean():+.2f} +- {half:.2f} over {len(d)} runs: {d.round(2)}"
    assert half < 2.5, f"the interval (+-{half:.2f}) is too wide to decide anything: {d.round(2)}"
