"""Tier II training: K >= 1 settings trained as one RLlib run, each saved as a manager alone.

Budget: a few seconds per run (200 games on 8 worlds, a 32x32 Q network, scripted workers)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from ray.rllib.core.rl_module.rl_module import RLModule

from rayso.common.seeding import EVAL_SEED_BASE
from rayso.tier2.config import Tier2Config
from rayso.tier2.evaluate import evaluate, summarize
from rayso.tier2.manager_env import resolve_workers
from rayso.tier2.managers import load_learned, make_manager
from rayso.tier2.train import check_members, train_members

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


def test_a_run_trains_one_manager_per_member(tmp_path):
    members = [_member(1.0, seed=0), _member(10.0, 0.5, 0.1, seed=1)]
    rows = []
    outcome = train_members(members, "greedy", [tmp_path / "m0", tmp_path / "m1"], on_result=rows.append)
    assert outcome.failed == {}
    outs = [outcome.trained[0], outcome.trained[1]]
    # 8 worlds: RLlib iterations of 25 rounds (200 games of each member), the first past the 60-game budget
    assert [r["games"] for r in rows] == [200] and len(rows[0]["episode_return_mean"]) == 2
    for k, (cfg, out) in enumerate(zip(members, outs)):
        info = json.loads((out / "tier2.json").read_text())
        assert info["members"] == {"members": 2, "member": k} and info["games_trained"] == 200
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


def test_a_bad_run_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(ValueError, match="out_dirs"):
        train_members([_member(1.0), _member(2.0)], "greedy", [tmp_path / "only_one"])
    assert not (tmp_path / "only_one").exists()


def test_a_member_that_goes_non_finite_is_stopped_and_named_and_the_others_finish(tmp_path):
    """Member 1's weight ratio makes its rewards overflow float32 (-inf TD targets): it is stopped
    at its first update and named, and member 0 trains to the weights it reaches alone."""
    good, bad = _member(1.0, seed=0), _member(1e300, 10.0, 10.0, seed=1)
    outcome = train_members([good, bad], "greedy", [tmp_path / "good", tmp_path / "bad"])
    assert list(outcome.trained) == [0] and list(outcome.failed) == [1]
    assert "not finite" in outcome.failed[1]
    record = json.loads((tmp_path / "bad" / "failed.json").read_text())
    assert record["w"] == 1e300 and record["seed"] == 1 and record["reason"] == outcome.failed[1]
    assert not (tmp_path / "bad" / "manager").exists()
    alone = train_members([good], "greedy", [tmp_path / "alone"])
    obs = torch.randn(16, good.env.manager_obs_dim)
    with torch.no_grad():
        q_bundle, q_alone = (load_learned(out).module.compute_q_values({"obs": obs})["qf_preds"]
                             for out in (outcome.trained[0], alone.trained[0]))  # fmt: skip
    torch.testing.assert_close(q_bundle, q_alone, rtol=1e-4, atol=1e-5)


def test_a_member_trains_as_it_trains_alone(tmp_path):
    """Member 1 of a K = 3 run (settings (1, 0.2, 0.1) seed 0, (10, 0.5, 0.1) seed 1, (3, 0.1, 0.5)
    seed 2) ends with the weights of the K = 1 run of its setting and seed: its worlds, initial
    weights, exploration, replay and updates are its own, whoever it trains with."""
    members = [_member(1.0, seed=0), _member(10.0, 0.5, 0.1, seed=1), _member(3.0, 0.1, 0.5, seed=2)]
    run = train_members(members, "greedy", [tmp_path / f"m{k}" for k in range(3)])
    alone = train_members(members[1:2], "greedy", [tmp_path / "alone"])
    a, b = (RLModule.from_checkpoint(str(out / "manager")).get_state() for out in (run.trained[1], alone.trained[0]))
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_allclose(np.asarray(a[key]), np.asarray(b[key]), rtol=1e-5, atol=1e-6, err_msg=key)
    c = RLModule.from_checkpoint(str(run.trained[0] / "manager")).get_state()
    assert not all(np.array_equal(np.asarray(a[k]), np.asarray(c[k])) for k in a)  # members differ
