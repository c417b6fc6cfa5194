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
from rayso.tier2.train import check_members, load_run_state, save_run_state, train_members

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


class _Stop(Exception):
    """Raised from ``on_result``: the run stops there, as a killed trial's would."""


def test_a_run_stopped_between_iterations_continues_from_its_state_as_if_never_stopped(tmp_path):
    """Two members, two iterations (400 games on 8 worlds each). Stopped after its first
    iteration, its state saved and read back, a new run continues it: every later iteration's
    returns, the update count and each member's final weights are those of the run never stopped
    (bit for bit: the same worlds, exploration draws, replay samples and Adam steps). A member
    stopped as non-finite stays stopped. A state of other members is refused."""
    members = [_member(1.0, seed=0, tier2={**TINY["tier2"], "games": 400}),
               _member(1e300, 10.0, 10.0, seed=1, tier2={**TINY["tier2"], "games": 400})]  # fmt: skip
    whole_rows = []
    whole = train_members(members, "greedy", [tmp_path / "whole0", tmp_path / "whole1"], on_result=whole_rows.append)
    assert [r["games"] for r in whole_rows] == [200, 400]

    def stop_after_first(row):
        save_run_state(tmp_path / "state.pkl", row["run_state"]())
        raise _Stop

    with pytest.raises(_Stop):
        train_members(members, "greedy", [tmp_path / "cut0", tmp_path / "cut1"], on_result=stop_after_first)
    state = load_run_state(tmp_path / "state.pkl")
    rows = []
    again = train_members(members, "greedy", [tmp_path / "again0", tmp_path / "again1"], on_result=rows.append,
                          resume=state)  # fmt: skip
    assert [r["iteration"] for r in rows] == [2] and [r["games"] for r in rows] == [400]
    for a, b in zip(rows, whole_rows[1:]):
        assert a["episode_return_mean"][0] == b["episode_return_mean"][0]
    assert list(again.trained) == list(whole.trained) == [0] and again.failed == whole.failed
    infos = [json.loads((out / "tier2.json").read_text()) for out in (again.trained[0], whole.trained[0])]
    assert infos[0]["timers"]["updates"] == infos[1]["timers"]["updates"]
    assert [r["games"] for r in infos[0]["curve"]] == [200, 400]
    a, b = (RLModule.from_checkpoint(str(out / "manager")).get_state() for out in (again.trained[0], whole.trained[0]))
    for key in a:
        assert torch.equal(torch.as_tensor(a[key]), torch.as_tensor(b[key])), key
    with pytest.raises(ValueError, match="`resume` is the state of a run of other members"):
        train_members(members[:1], "greedy", [tmp_path / "other"], resume=state)
