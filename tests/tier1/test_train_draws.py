"""Tier I draws: several seeds of one recipe as the concurrent trials of one Tune experiment."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from ray import tune
from support.tier1 import tiny_tier1

from rayso.tier1.resource_value import TIER1_EVAL
from rayso.tier1.train import check_draws, train, train_draws
from rayso.tier1.workers import load_workers


def _actions(folder, cfg) -> np.ndarray:
    obs = np.random.default_rng(0).normal(size=(64, cfg.env.num_agents, cfg.env.obs_dim)).astype(np.float32)
    return load_workers(folder)(obs)


class _ExportedAtStart(tune.Callback):
    """Which draws' Tier I tables exist when each trial starts."""

    def __init__(self, outs) -> None:
        self.outs, self.seen = outs, []

    def on_trial_start(self, iteration, trials, trial, **info) -> None:
        self.seen.append(sorted(o.name for o in self.outs if (o / TIER1_EVAL).is_file()))


def test_draws_train_together_each_exported_as_it_completes_and_equal_to_its_seed_alone(ray_local, tmp_path):
    """Three tiny draws (seeds 3, 4, 5) in one experiment on two CPUs: each is exported with its
    own record, and the third trial starts only when one of the first two has completed, by
    which time that draw's workers are exported and evaluated; the draws differ, and draw 1
    acts exactly as seed 4 trained alone at one torch thread."""
    cfgs = [tiny_tier1(seed=s, torch_threads=1, eval_games=20) for s in (3, 4, 5)]
    folders = [tmp_path / f"d{k}" for k in range(3)]
    probe = _ExportedAtStart(folders)
    outs = train_draws(cfgs, folders, storage_path=tmp_path / "tune", verbose=0, callbacks=[probe])
    assert [o.name for o in outs] == ["d0", "d1", "d2"]
    # The first trial starts before any export and the third after one; when the second starts
    # depends on the machine's load (the first may already have finished), so it is not asserted.
    assert len(probe.seen) == 3 and probe.seen[0] == [] and probe.seen[2]
    records = [json.loads((o / TIER1_EVAL).read_text()) for o in outs]
    assert [r["config"]["tier1"]["seed"] for r in records] == [3, 4, 5] and all(
        r["games_trained"] >= 4 for r in records
    )
    a0, a1 = _actions(outs[0], cfgs[0]), _actions(outs[1], cfgs[1])
    assert not np.allclose(a0, a1)
    alone = train(cfgs[1], tmp_path / "alone", storage_path=tmp_path / "tune_alone", verbose=0)
    np.testing.assert_array_equal(_actions(alone, cfgs[1]), a1)


def test_draws_differ_only_in_their_seed():
    cfg = tiny_tier1()
    other = dataclasses.replace(cfg, ddpg=dataclasses.replace(cfg.ddpg, actor_lr=cfg.ddpg.actor_lr * 2))
    check_draws([cfg, dataclasses.replace(cfg, tier1=dataclasses.replace(cfg.tier1, seed=9))])
    with pytest.raises(ValueError, match=r"draw 1 differs from draw 0 in `ddpg.actor_lr`"):
        check_draws([cfg, other])
