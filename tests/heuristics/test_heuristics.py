"""rayso.heuristics: planted phases, a planted rule and its tree, static shares."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pandas as pd
import pytest
import ruptures as rpt
from support.synthetic import (
    BOTH,
    NONE,
    PLANT,
    VISION,
    VISION_RANGE,
    W_GRID,
    L,
    N,
    T,
    make_observations,
    make_option_by_step,
    make_summary,
    planted_counts,
    planted_rule,
)

from rayso.common.io import json_text
from rayso.common.schema import OPTIONS
from rayso.heuristics import tree as tree_mod
from rayso.heuristics.phases import counts_from_option_by_step, phases_per_setting, segment_phases
from rayso.heuristics.static import shares_by_setting
from rayso.heuristics.tree import TreeManager, fit_rule_tree, state_features, tree_rules_text

# ---------------------------------------------------------------- phases


def test_planted_phases_are_recovered():
    split = segment_phases(planted_counts(PLANT))
    assert len(split.phases) == 3  # the criterion picks the planted number of phases
    for phase, (start, end, p) in zip(split.phases, PLANT):
        assert abs(phase.start - start) <= 1 and abs(phase.end - end) <= 1
        for o, share in zip(OPTIONS, p):
            assert abs(phase.shares[o] - share) <= 0.05
    assert [p.dominant[0] for p in split.phases] == ["both", "vision", "none"]
    assert split.phases[0].start == 0 and split.phases[-1].end == T - 1
    assert split.rule.startswith("steps 0–7: both resources (8")
    # options from DOMINANT_MIN_SHARE (15%) on are named; vision (3%) and both (3%) are not
    assert split.phases[2].rule == "steps 22–49: no resource (78%), communication only (16%)"
    assert split.phases[1].dominant == ("vision",)
    # C(K) falls steeply up to the planted K and is flat after it.
    costs = split.cost_by_phases
    assert costs[1] - costs[2] > 10 * split.penalty > 10 * (costs[2] - costs[3])


def test_split_is_the_penalised_l2_optimum_ruptures_finds():
    counts = planted_counts(PLANT, seed=3)
    split = segment_phases(counts)
    shares = counts / counts.sum(axis=1, keepdims=True)
    ends = rpt.Pelt(model="l2", min_size=1, jump=1).fit(shares).predict(pen=split.penalty)
    assert [p.end + 1 for p in split.phases] == ends


def test_single_phase_plant_gives_one_phase():
    for games in (1000, 50):
        split = segment_phases(planted_counts([(0, 49, VISION)], games=games, seed=games))
        assert len(split.phases) == 1, (games, split.rule)
        assert split.phases[0].dominant[0] == "vision"


def test_a_short_strong_phase_is_kept_and_a_small_drift_is_not():
    strong = planted_counts([(0, 2, BOTH), (3, 49, NONE)], seed=4)
    assert [(p.start, p.end) for p in segment_phases(strong).phases] == [(0, 2), (3, 49)]
    drift = [0.72, 0.08, 0.1, 0.1], [0.68, 0.12, 0.1, 0.1]  # 4 points move: below MIN_SHIFT
    assert len(segment_phases(planted_counts([(0, 24, drift[0]), (25, 49, drift[1])], seed=5)).phases) == 1


def test_phases_per_setting_from_option_by_step():
    rows = []
    for trial, (w, plant) in enumerate([(0.1, PLANT), (100.0, [(0, 49, NONE)])]):
        for seed in range(2):
            counts = planted_counts(plant, games=500, seed=10 * trial + seed)
            for t in range(T):
                for o, n in zip(OPTIONS, counts[t]):
                    rows.append(("weight_ratio", trial, w, 0.2, 0.1, seed, "learned", t, o, n))
    frame = pd.DataFrame(
        rows, columns=["grid", "trial", "w", "vision_cost", "comm_cost", "seed", "manager", "t", "option", "count"]
    )
    out = phases_per_setting(frame)
    assert [(s["w"], s["seeds"], len(s["split"].phases)) for s in out] == [(0.1, 2, 3), (100.0, 2, 1)]
    assert counts_from_option_by_step(frame[frame["w"] == 0.1]).to_numpy().sum() == 2 * 500 * T


# ---------------------------------------------------------------- tree


def test_state_features_by_hand():
    # agent 0 at (0, 0), agent 1 at (0.5, 0), one landmark at (0.7, 0); no velocity
    obs = np.array([[0, 0, 0, 0, 0.7, 0, 0.5, 0, 0, 0, 0.5, 0, 0.2, 0, -0.5, 0]])
    f = state_features(obs, 7, num_agents=2, num_landmarks=1, base_vision=0.6).iloc[0]
    assert (f["t"], f["seen_0"], f["seen_1"], f["blind_agents"], f["unseen_landmarks"]) == (7, 0, 1, 1, 0)
    assert f["nearest_0"] == pytest.approx(0.7) and f["nearest_max"] == pytest.approx(0.7)
    assert f["closest_pair"] == pytest.approx(0.5) and f["coverage"] == pytest.approx(0.2)
    assert f["comm_gain"] == 1  # agent 0 sees agent 1, which sees the landmark agent 0 misses
    f = state_features(obs, 7, num_agents=2, num_landmarks=1, base_vision=0.3).iloc[0]
    assert f["comm_gain"] == 0 and f["seen_1"] == 1  # agent 1 is now out of agent 0's range
    with pytest.raises(ValueError, match="full_obs"):
        state_features(obs[:, :-1], 7, num_agents=2, num_landmarks=1, base_vision=0.6)


def test_state_features_match_a_brute_force_count():
    obs, t, _ = make_observations(2, seed=0)
    f = state_features(obs, t, N, L, VISION_RANGE)
    blocks = obs.reshape(len(obs), N, -1)
    pos = blocks[:, :, 2:4]
    landmarks = blocks[:, :, 4 : 4 + 2 * L].reshape(len(obs), N, L, 2) + pos[:, :, None]
    for m in range(0, len(obs), 7):
        sees = [[np.linalg.norm(landmarks[m, i, k] - pos[m, i]) <= VISION_RANGE for k in range(L)] for i in range(N)]
        near = lambda i, j: i != j and np.linalg.norm(pos[m, i] - pos[m, j]) <= VISION_RANGE  # noqa: E731, B023
        gain = sum(
            not sees[i][k] and any(near(i, j) and sees[j][k] for j in range(N)) for i in range(N) for k in range(L)
        )
        pair = min(np.linalg.norm(pos[m, i] - pos[m, j]) for i in range(N) for j in range(i + 1, N))
        assert f["comm_gain"].iloc[m] == gain and f["closest_pair"].iloc[m] == pytest.approx(pair)
        assert f["seen_min"].iloc[m] == min(sum(s) for s in sees)


def test_tree_recovers_a_planted_rule_and_plays_it():
    obs, t, game = make_observations(120, seed=0)
    features = state_features(obs, t, N, L, VISION_RANGE)
    options = np.array(OPTIONS)[planted_rule(features)]  # option names, as in the CSVs
    fit = fit_rule_tree(features.assign(game=game), options, holdout_fraction=0.25, seed=0)
    assert fit.fidelity[fit.depth] >= 0.99
    assert fit.depth == 2  # two splits express the rule; deeper trees add < 1 point
    assert fit.fidelity[1] < 0.9 and fit.majority_fidelity < 0.7
    assert set(fit.holdout_games).isdisjoint(fit.train_games) and len(fit.holdout_games) == 30
    rules = tree_rules_text(fit.tree, fit.feature_names)
    # "some agent sees no landmark" is seen_min < 1, or equivalently nearest_max > base vision
    assert "t <= 7.5" in rules and "option: both" in rules
    assert "seen_min <= 0.5" in rules or "nearest_max <= 0.8" in rules

    manager = TreeManager.from_fit(fit, N, L, VISION_RANGE)
    restored = pickle.loads(pickle.dumps(manager))
    fresh, t_new, _ = make_observations(10, seed=1)
    actions = restored(fresh, t_new)
    assert actions.shape == (len(fresh),) and actions.dtype == np.int64
    assert np.array_equal(actions, manager(fresh, t_new))
    assert np.array_equal(actions, manager(fresh.reshape(len(fresh), N, -1), t_new))  # env's (B, N, D)
    expected = planted_rule(state_features(fresh, t_new, N, L, VISION_RANGE))
    assert np.mean(actions == expected) >= 0.98


def test_forest_ceiling_tells_state_driven_choice_from_noise():
    obs, t, game = make_observations(120, seed=0)
    features = state_features(obs, t, N, L, VISION_RANGE)
    raw = np.column_stack([obs.reshape(len(obs), -1), t])
    planted = np.array(OPTIONS)[planted_rule(features)]
    fit = fit_rule_tree(features.assign(game=game), planted, holdout_fraction=0.25, seed=0, raw_state=raw)
    assert fit.forest_fidelity >= 0.7 and fit.to_dict()["forest_fidelity"] == fit.forest_fidelity
    noise = np.array(OPTIONS)[np.random.default_rng(5).integers(0, 4, len(t))]  # unrelated to the state
    fit = fit_rule_tree(features.assign(game=game), noise, holdout_fraction=0.25, seed=0, raw_state=raw)
    assert fit.forest_fidelity < 0.35
    assert fit_rule_tree(features.assign(game=game), planted, seed=0).forest_fidelity is None


# ---------------------------------------------------------------- claims


# The earlier, weaker checks of analysis/claims.py, written out, so that each planted
# case below shows data the old check passed and the new one does not.


# ---------------------------------------------------------------- report


def test_static_shares_fall_back_to_option_by_step():
    summary = make_summary(seeds=2)
    obs = make_option_by_step(summary)
    from_counts = shares_by_setting(None, obs)["weight_ratio"]
    assert from_counts["source"].iloc[0] == "option_by_step.csv" and len(from_counts) == len(W_GRID)
    # w < 1 plants spend steps 22-49 on NONE: share of none ~ (28*0.8 + ...) / 50
    expected = (8 * BOTH[0] + 14 * VISION[0] + 28 * NONE[0]) / 50
    assert from_counts["share_none"].iloc[0] == pytest.approx(expected, abs=0.02)
    assert np.allclose(from_counts[["resource_vision", "resource_comm", "resource_both"]].sum(axis=1), 1)


# ---------------------------------------------------------------- rayso.common.stats


def test_the_tree_is_fitted_once_and_its_fit_is_read_back_only_for_its_own_decisions(tmp_path):
    """``distil`` fits the tree; ``save`` stamps tree.json with the decisions it was fitted to;
    ``load_section`` gives that fit back, and nothing once the decisions file has changed."""
    obs, t, game = make_observations(60, seed=0)
    option = planted_rule(state_features(obs, t, N, L, VISION_RANGE))
    decisions = {"full_obs": obs, "t": t, "option": option, "game": game,
                 "num_agents": N, "num_landmarks": L, "base_vision": VISION_RANGE}  # fmt: skip
    npz = tmp_path / "decisions.npz"
    np.savez(npz, **decisions)
    distilled = tree_mod.distil(decisions, seed=0)
    assert distilled.manager is not None and distilled.section["depth"] == 2
    assert tree_mod.save(tmp_path, distilled, npz) == tmp_path / "tree_manager.pkl"
    assert tree_mod.load_section(tmp_path, npz) == json.loads(json_text(distilled.section))  # as JSON keeps it
    restored = pickle.loads((tmp_path / "tree_manager.pkl").read_bytes())
    assert np.array_equal(restored(obs, t), distilled.manager(obs, t))
    np.savez(npz, **{**decisions, "option": np.zeros_like(option)})  # a later evaluation's decisions
    assert tree_mod.load_section(tmp_path, npz) is None
    assert tree_mod.distil(None, missing="no decisions here") == tree_mod.Distilled(
        None, {"skipped": "no decisions here"}
    )
