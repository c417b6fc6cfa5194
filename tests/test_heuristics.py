"""rayso.heuristics: planted phases, a planted rule, planted claims and the report's numbers."""

from __future__ import annotations

import argparse
import json
import pickle

import numpy as np
import pandas as pd
import pytest
import ruptures as rpt
from scipy import stats
from scipy.stats import spearmanr

from rayso.common.grids import paper_cost_pairs
from analysis.claims import check_claims
from rayso.heuristics.phases import counts_from_option_by_step, phases_per_setting, segment_phases
from rayso.heuristics.tree import fit_rule_tree, state_features, tree_rules_text, TreeManager
from analysis.report import main
from rayso.heuristics.static import shares_by_setting
from analysis.report import fmt
from rayso.common.io import write_csv
from rayso.common.schema import GAME_COLUMNS, OPTIONS, STEP_COLUMNS, SUMMARY_COLUMNS

T, GAMES = 50, 1000
# option probabilities (none, vision, comm, both) of each planted phase
BOTH, VISION, NONE = [0.06, 0.1, 0.04, 0.8], [0.1, 0.75, 0.1, 0.05], [0.78, 0.03, 0.16, 0.03]
PLANT = [(0, 7, BOTH), (8, 21, VISION), (22, 49, NONE)]


def _planted_counts(plant, games=GAMES, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([rng.multinomial(games, p) for start, end, p in plant for _ in range(start, end + 1)])


# ---------------------------------------------------------------- phases


def test_planted_phases_are_recovered():
    split = segment_phases(_planted_counts(PLANT))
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
    counts = _planted_counts(PLANT, seed=3)
    split = segment_phases(counts)
    shares = counts / counts.sum(axis=1, keepdims=True)
    ends = rpt.Pelt(model="l2", min_size=1, jump=1).fit(shares).predict(pen=split.penalty)
    assert [p.end + 1 for p in split.phases] == ends


def test_single_phase_plant_gives_one_phase():
    for games in (1000, 50):
        split = segment_phases(_planted_counts([(0, 49, VISION)], games=games, seed=games))
        assert len(split.phases) == 1, (games, split.rule)
        assert split.phases[0].dominant[0] == "vision"


def test_a_short_strong_phase_is_kept_and_a_small_drift_is_not():
    strong = _planted_counts([(0, 2, BOTH), (3, 49, NONE)], seed=4)
    assert [(p.start, p.end) for p in segment_phases(strong).phases] == [(0, 2), (3, 49)]
    drift = [0.72, 0.08, 0.1, 0.1], [0.68, 0.12, 0.1, 0.1]  # 4 points move: below MIN_SHIFT
    assert len(segment_phases(_planted_counts([(0, 24, drift[0]), (25, 49, drift[1])], seed=5)).phases) == 1


def test_phases_per_setting_from_option_by_step():
    rows = []
    for trial, (w, plant) in enumerate([(0.1, PLANT), (100.0, [(0, 49, NONE)])]):
        for seed in range(2):
            counts = _planted_counts(plant, games=500, seed=10 * trial + seed)
            for t in range(T):
                for o, n in zip(OPTIONS, counts[t]):
                    rows.append(("weight_ratio", trial, w, 0.2, 0.1, seed, "learned", t, o, n))
    frame = pd.DataFrame(rows, columns=["grid", "trial", "w", "vision_cost", "comm_cost", "seed",
                                        "manager", "t", "option", "count"])
    out = phases_per_setting(frame)
    assert [(s["w"], s["seeds"], len(s["split"].phases)) for s in out] == [(0.1, 2, 3), (100.0, 2, 1)]
    assert counts_from_option_by_step(frame[frame["w"] == 0.1]).to_numpy().sum() == 2 * 500 * T


# ---------------------------------------------------------------- tree

N, L, VISION_RANGE = 3, 3, 0.8


def _observations(games: int, seed: int):
    """Random worlds laid out as the manager sees them: (games*T, N*D), t, game."""
    rng = np.random.default_rng(seed)
    M = games * T
    pos = rng.uniform(-1, 1, (M, N, 2))
    vel = rng.normal(0, 0.3, (M, N, 2))
    landmarks = rng.uniform(-1, 1, (M, L, 2))
    blocks = []
    for i in range(N):
        others = [pos[:, j] - pos[:, i] for j in range(N) if j != i]
        blocks.append(np.concatenate([vel[:, i], pos[:, i], (landmarks - pos[:, i:i + 1]).reshape(M, -1),
                                      *others], axis=1))
    t = np.tile(np.arange(T), games)
    return np.concatenate(blocks, axis=1), t, np.repeat(np.arange(games), T)


def _planted_rule(features: pd.DataFrame) -> np.ndarray:
    # both early; then vision while some agent sees no landmark; else none
    return np.where(features["t"] < 8, 3, np.where(features["seen_min"] < 1, 1, 0))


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
    obs, t, _ = _observations(2, seed=0)
    f = state_features(obs, t, N, L, VISION_RANGE)
    blocks = obs.reshape(len(obs), N, -1)
    pos = blocks[:, :, 2:4]
    landmarks = blocks[:, :, 4:4 + 2 * L].reshape(len(obs), N, L, 2) + pos[:, :, None]
    for m in range(0, len(obs), 7):
        sees = [[np.linalg.norm(landmarks[m, i, k] - pos[m, i]) <= VISION_RANGE for k in range(L)]
                for i in range(N)]
        near = lambda i, j: i != j and np.linalg.norm(pos[m, i] - pos[m, j]) <= VISION_RANGE  # noqa: E731
        gain = sum(not sees[i][k] and any(near(i, j) and sees[j][k] for j in range(N))
                   for i in range(N) for k in range(L))
        pair = min(np.linalg.norm(pos[m, i] - pos[m, j]) for i in range(N) for j in range(i + 1, N))
        assert f["comm_gain"].iloc[m] == gain and f["closest_pair"].iloc[m] == pytest.approx(pair)
        assert f["seen_min"].iloc[m] == min(sum(s) for s in sees)


def test_tree_recovers_a_planted_rule_and_plays_it():
    obs, t, game = _observations(120, seed=0)
    features = state_features(obs, t, N, L, VISION_RANGE)
    options = np.array(OPTIONS)[_planted_rule(features)]  # option names, as in the CSVs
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
    fresh, t_new, _ = _observations(10, seed=1)
    actions = restored(fresh, t_new)
    assert actions.shape == (len(fresh),) and actions.dtype == np.int64
    assert np.array_equal(actions, manager(fresh, t_new))
    assert np.array_equal(actions, manager(fresh.reshape(len(fresh), N, -1), t_new))  # env's (B, N, D)
    expected = _planted_rule(state_features(fresh, t_new, N, L, VISION_RANGE))
    assert np.mean(actions == expected) >= 0.98


def test_forest_ceiling_tells_state_driven_choice_from_noise():
    obs, t, game = _observations(120, seed=0)
    features = state_features(obs, t, N, L, VISION_RANGE)
    raw = np.column_stack([obs.reshape(len(obs), -1), t])
    planted = np.array(OPTIONS)[_planted_rule(features)]
    fit = fit_rule_tree(features.assign(game=game), planted, holdout_fraction=0.25, seed=0, raw_state=raw)
    assert fit.forest_fidelity >= 0.7 and fit.to_dict()["forest_fidelity"] == fit.forest_fidelity
    noise = np.array(OPTIONS)[np.random.default_rng(5).integers(0, 4, len(t))]  # unrelated to the state
    fit = fit_rule_tree(features.assign(game=game), noise, holdout_fraction=0.25, seed=0, raw_state=raw)
    assert fit.forest_fidelity < 0.35
    assert fit_rule_tree(features.assign(game=game), planted, seed=0).forest_fidelity is None


# ---------------------------------------------------------------- claims

W_GRID = np.logspace(-2, 2, 11)
# (regret, cost) per game of each manager; always_o's cost is max_steps x c(o): its price.
MEANS = {"learned": (40.0, 10.0), "always_none": (70, 0), "always_vision": (50, 30),
         "always_comm": (60, 15), "always_both": (38, 50), "random": (55, 25)}


def _games(learned=(40.0, 10.0), w=1.0, games=50, seed=0, **means) -> pd.DataFrame:
    means = {**MEANS, "learned": learned, **means}
    rng = np.random.default_rng(seed)
    rows = []
    for m, (regret, cost) in means.items():
        r = regret + rng.normal(0, 1, games)
        c = np.full(games, float(cost))
        rows += [(m, g, 10_000 + g, r[g], c[g], r[g] + w * c[g]) for g in range(games)]
    return pd.DataFrame(rows, columns=GAME_COLUMNS)


def _steps(early=BOTH, late=NONE, mid=VISION, games=200, seed=0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for t in range(T):
        p = early if t < 10 else (mid if t < 25 else late)
        for g, o in enumerate(rng.choice(4, size=games, p=p)):
            rows.append(("learned", g, t, OPTIONS[o], 1.0, 0.1))
    return pd.DataFrame(rows, columns=STEP_COLUMNS)


def _margin(cv, cc, pattern="grows"):
    x = abs(np.log(cv / cc))
    if pattern == "grows":
        return 0.1 + 0.08 * x
    # the extremes beat the balanced pair (the old check), but the margin falls in between
    return 0.6 if x > 4 else (0.1 if x == 0 else 0.5 - 0.08 * x)


def _summary(none_at_max=0.95, lose_at_w=None, margin="grows", cheap_share=0.95, seeds=3, w_shares=None,
             resource_share=0.5, diff_ci=1.0) -> pd.DataFrame:
    """summary.csv of both grids: learned beats random everywhere by a margin, per-trial CIs
    of +-1 over games (``diff_ci`` for the paired difference)."""
    rows, trial = [], 0

    def add(grid, w, cv, cc, seed, learned, random, lshares):
        nonlocal trial
        for m, score, shares in (("learned", learned, lshares), ("random", random, [.25] * 4)):
            diff = learned - random if m == "learned" else np.nan
            rows.append((grid, f"{grid}_{trial:02d}", w, cv, cc, seed, m, score, 3.0, score - 1, score + 1,
                         diff, diff - diff_ci, diff + diff_ci, score - 5, 5.0, *shares, 100))
        trial += 1

    for i, w in enumerate(W_GRID):
        none = 0.1 + (none_at_max - 0.1) * i / (len(W_GRID) - 1)
        shares = w_shares[i] if w_shares is not None else [none, *[(1 - none) / 3] * 3]
        for seed in range(seeds):
            learned = 40 + 5 * i + seed
            add("weight_ratio", w, 0.2, 0.1, seed, learned, learned * (0.9 if i == lose_at_w else 1.3), shares)
    for cv, cc in paper_cost_pairs():
        extreme = max(cv, cc) / min(cv, cc) >= 100
        cheap = "comm" if cv > cc else "vision"
        shares = dict(none=0.5, vision=0.2, comm=0.2, both=0.1)
        if extreme:
            other = "vision" if cheap == "comm" else "comm"
            r = resource_share
            shares = {"none": 1 - r, cheap: r * cheap_share, other: r * (1 - cheap_share) / 2,
                      "both": r * (1 - cheap_share) / 2}
        for seed in range(seeds):
            learned = 50.0 + seed
            add("costs", 1.0, cv, cc, seed, learned, learned / (1 - _margin(cv, cc, margin)),
                [shares[o] for o in OPTIONS])
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def _statuses(tables) -> dict[int, str]:
    return {c.claim_id: c.status for c in check_claims(tables)}


def _claim(tables, claim_id):
    return next(c for c in check_claims(tables) if c.claim_id == claim_id)


# The earlier, weaker checks of analysis/claims.py, written out, so that each planted
# case below shows data the old check passed and the new one does not.

def _old_claim1(games):
    means = games.groupby("manager")["score"].mean()
    return means["learned"] < means[["always_none", "always_vision", "always_comm", "always_both", "random"]].min()


def _old_claim2(games):
    means = games.groupby("manager")[["regret", "cost"]].mean()
    return (means.loc["learned", "regret"] <= 1.15 * means.loc["always_both", "regret"]
            and means.loc["learned", "cost"] <= 0.6 * means.loc["always_both", "cost"])


def _old_claim3(steps):
    early = steps[steps["t"] < 10]["option"].value_counts(normalize=True)
    late = steps[steps["t"] > 29]["option"].value_counts(normalize=True)
    share = lambda s, opts: sum(s.get(o, 0.0) for o in opts)  # noqa: E731
    return (share(early, ("vision", "both")) - share(late, ("vision", "both")) >= 0.05
            and share(late, ("none", "comm")) - share(early, ("none", "comm")) >= 0.05)


def _old_claim4(summary):
    table = shares_by_setting(summary)["weight_ratio"]
    rho = spearmanr(table["w"], 1 - table["share_none"]).statistic
    return rho <= -0.5 and table.loc[table["w"].idxmax(), "share_none"] >= 0.9


def _old_claim5(summary):
    rows = summary.groupby(["grid", "w", "vision_cost", "comm_cost", "manager"])["score"].mean().unstack()
    margin = lambda cv, cc: ((rows["random"] - rows["learned"]) / rows["random"]).loc[("costs", 1.0, cv, cc)]  # noqa: E731
    return bool((rows["learned"] < rows["random"]).all()
                and min(margin(10.0, 0.1), margin(0.1, 10.0)) > margin(0.1, 0.1))


def _old_claim6(summary):
    table = shares_by_setting(summary)["costs"]
    pick = lambda cv, cc, o: table[(table["vision_cost"] == cv) & (table["comm_cost"] == cc)][f"resource_{o}"].iloc[0]  # noqa: E731
    return pick(10.0, 0.1, "comm") >= 0.9 and pick(0.1, 10.0, "vision") >= 0.9


def test_claims_pass_on_data_built_to_pass():
    results = check_claims({"games": _games(), "steps": _steps(), "summary": _summary()})
    assert [c.status for c in results] == ["pass"] * 7, [c.numbers for c in results]
    assert all(c.passed is True and c.numbers for c in results)
    assert "best (always_none" in results[0].numbers and "25% value(both)" in results[1].numbers
    assert "Spearman" in results[3].numbers and "22/22" in results[4].numbers
    # claim 7's table: value(vision) = 70 - 50 = 20 vs price 30, value(both) = 32 vs 50
    values = {r["option"]: r for r in results[6].details["values"]}
    assert values["vision"]["value"] == pytest.approx(20, abs=0.6) and values["vision"]["price"] == 30
    assert values["both"]["value"] == pytest.approx(32, abs=0.6) and values["comm"]["verdict"] == "shown"
    assert values["vision"]["value_ci_low"] < values["vision"]["value"] < values["vision"]["value_ci_high"]


def test_claim1_paired_ci_straddling_zero_is_not_decidable():
    games = _games()
    none = games[games["manager"] == "always_none"].set_index("seed")["score"]
    learned = games["manager"] == "learned"
    wiggle = -0.1 + 3.0 * (-1) ** np.arange(learned.sum())  # mean -0.1, per-game sd 3
    games.loc[learned, "score"] = none.loc[games.loc[learned, "seed"]].to_numpy() + wiggle
    assert _old_claim1(games)  # the old strict comparison of means passed it
    c = _claim({"games": games}, 1)
    assert c.status == "not decidable" and "too wide" in c.numbers, c.numbers
    d = c.details["diff"]["always_none"]
    assert d["ci_low"] < 0 < d["ci_high"] and d["mean"] == pytest.approx(-0.1)
    # beaten with a CI above 0: fail
    assert _statuses({"games": _games(learned=(72.0, 10.0))})[1] == "fail"


def test_claim2_always_none_is_not_close_to_always_both_when_both_is_worth_something():
    # The resources matter little (both saves 2 of 40), and the learned manager is always-none in
    # all but name: the old 15%-of-regret tolerance passed it.
    games = _games(learned=(40.0, 0.0), always_none=(40, 0), always_both=(38, 50))
    assert _old_claim2(games)
    c = _claim({"games": games}, 2)
    assert c.status == "fail", c.numbers
    assert c.details["value_both"]["ci_low"] > 0 and c.details["regret_excess"]["ci_low"] > 0


def test_claim2_is_not_decidable_while_value_both_contains_zero():
    games = _games(always_none=(38, 0), always_both=(38, 50))  # both is worth nothing
    assert _old_claim2(games)
    c = _claim({"games": games}, 2)
    assert c.status == "not decidable" and c.passed is None, c.numbers
    value = c.details["value_both"]
    assert value["ci_low"] < 0 < value["ci_high"] and "CI contains 0" in c.numbers
    # too expensive: fails on cost even where the regret is fine
    assert _statuses({"games": _games(learned=(40.0, 31.0), w=0.5)})[2] == "fail"


def test_claim3_none_ninety_percent_throughout_fails():
    mostly_none = [0.9, 0.0, 0.0, 0.1], [0.9, 0.0, 0.1, 0.0]
    steps = _steps(early=mostly_none[0], mid=mostly_none[0], late=mostly_none[1])
    assert _old_claim3(steps)
    c = _claim({"steps": steps}, 3)
    assert c.status == "fail", c.numbers
    assert c.details["early_share"] == pytest.approx(0.1, abs=0.02)
    assert not c.details["conditions"]["early_share"]  # 0.1 < 0.2: not "favours vision and both"
    assert _statuses({"steps": _steps(early=NONE, late=BOTH)})[3] == "fail"
    assert _statuses({"steps": _steps(early=VISION, mid=VISION, late=VISION)})[3] == "fail"


def test_claim3_needs_the_phase_detector_to_agree():
    # both resources through step 24, none after: the share conditions hold (0.9 early vs 0.2
    # in steps 20-49), but the first phase ends at step 24, after step 20
    steps = _steps(early=BOTH, mid=BOTH, late=NONE)
    assert _old_claim3(steps)
    c = _claim({"steps": steps}, 3)
    assert c.details["conditions"]["early_share"] and c.details["conditions"]["early_vs_late"]
    assert c.status == "fail" and c.details["first_phase_end"] == 24, c.numbers


def test_claim4_uses_the_cost_weighted_resource_use():
    # share(none) rises steadily with w (the old check: Spearman -1), but the manager moves from
    # communication (0.1) to both (0.3): the cost it spends does not fall (Spearman -0.45)
    shares = []
    for i in range(11):
        none = 0.1 + 0.085 * i
        shares.append([none, 0, 1 - none, 0] if i <= 5 else [none, 0, 0, 1 - none])
    summary = _summary(w_shares=shares)
    assert _old_claim4(summary)
    c = _claim({"summary": summary}, 4)
    assert c.status == "fail" and c.details["spearman"] == pytest.approx(-0.4545, abs=1e-3), c.numbers
    assert _statuses({"summary": _summary(none_at_max=0.6)})[4] == "fail"


def test_claim5_an_errored_trial_fails_the_claim_and_is_named():
    summary = _summary(seeds=1)
    w4 = W_GRID[4]
    trial = summary[(summary["grid"] == "weight_ratio") & np.isclose(summary["w"], w4)]["trial"].iloc[0]
    kept = summary[summary["trial"] != trial]
    trials = pd.DataFrame([{"grid": "weight_ratio", "trial": trial, "w": w4, "vision_cost": 0.2,
                            "comm_cost": 0.1, "seed": 0, "status": "errored", "error": "RuntimeError: boom"}])
    assert _old_claim5(kept)  # the old check dropped the errored setting silently
    c = _claim({"summary": kept, "trials": trials}, 5)
    assert c.status == "fail" and f"w={w4:.3g}: trial {trial} errored" in c.numbers, c.numbers
    # without trials.json the setting is still missing, and named
    c = _claim({"summary": kept}, 5)
    assert c.status == "fail" and c.details["missing"] == [f"w={w4:.3g}"]
    # an errored trial off the study's grid is named too
    off = trials.assign(w=10.0, trial="weight_ratio_99")
    c = _claim({"summary": summary, "trials": off}, 5)
    assert c.status == "fail" and c.details["errored"][0].startswith("w=10: trial weight_ratio_99 errored")


def test_claim5_looks_at_all_eleven_pairs_and_paired_cis():
    falls = _summary(margin="falls in between")
    assert _old_claim5(falls)  # the extremes beat the balanced pair
    c = _claim({"summary": falls}, 5)
    assert c.status == "fail" and c.details["margin_spearman"] < 0.6, c.numbers
    # one seed per setting and paired CIs of +-60 around a difference of -12 at the cost pairs
    wide = _summary(seeds=1, diff_ci=60.0)
    assert _old_claim5(wide)
    c = _claim({"summary": wide}, 5)
    assert c.status == "not decidable" and "too wide" in c.numbers, c.numbers
    assert _statuses({"summary": _summary(lose_at_w=4)})[5] == "fail"


def test_claim5_with_several_seeds_uses_the_t_ci_over_seeds():
    summary = _summary(seeds=3)
    c = _claim({"summary": summary}, 5)
    setting = c.details["settings"][0]
    diffs = summary[(summary["grid"] == "weight_ratio") & (summary["manager"] == "learned")
                    & np.isclose(summary["w"], W_GRID[0])]["diff_random"]
    half = stats.t.ppf(0.975, 2) * diffs.std(ddof=1) / np.sqrt(3)
    assert setting["seeds"] == 3 and "t CI over seeds" in setting["ci"]
    assert setting["ci_low"] == pytest.approx(diffs.mean() - half)
    assert setting["ci_high"] == pytest.approx(diffs.mean() + half)


def test_claim6_one_cheap_step_in_fifty_thousand_fails():
    summary = _summary(resource_share=1 / 50_000, cheap_share=1.0)
    assert _old_claim6(summary)
    c = _claim({"summary": summary}, 6)
    assert c.status == "fail" and "resource steps 0.0000" in c.numbers, c.numbers
    assert _statuses({"summary": _summary(cheap_share=0.8)})[6] == "fail"


def test_claim7_calibration_fails_when_vision_is_worth_less_than_half_its_price():
    # vision saves 5 regret for a price of 30; claims 1 and 2 are unaffected
    statuses = _statuses({"games": _games(always_vision=(65, 30))})
    assert statuses == {**statuses, 1: "pass", 2: "pass", 7: "fail"}
    c = _claim({"games": _games(always_vision=(65, 30))}, 7)
    assert "value(vision) = 5" in c.numbers and "must be >= 15" in c.numbers
    # worth exactly half its price: the CI contains the limit
    c = _claim({"games": _games(always_vision=(55, 30))}, 7)
    assert c.status == "not decidable" and "too wide" in c.numbers, c.numbers


def test_claims_without_their_data_are_not_decidable():
    assert set(_statuses({}).values()) == {"not decidable"}
    assert all(c.passed is None for c in check_claims({}))
    games = _games()
    statuses = _statuses({"games": games[games["manager"] != "always_comm"]})
    assert statuses[1] == statuses[7] == "not decidable" and statuses[2] == "pass"
    summary = _summary()
    statuses = _statuses({"summary": summary[summary["grid"] == "weight_ratio"]})
    assert statuses[4] == "pass" and statuses[6] == "not decidable"
    assert statuses[5] == "fail"  # design.md §6: a missing setting fails claim 5


# ---------------------------------------------------------------- report


def _option_by_step(summary: pd.DataFrame) -> pd.DataFrame:
    rows = []
    keys = summary[summary["manager"] == "learned"][["grid", "trial", "w", "vision_cost", "comm_cost", "seed"]]
    for k in keys.itertuples(index=False):
        plant = PLANT if k.w < 1 else [(0, 49, NONE)]
        counts = _planted_counts(plant, games=100, seed=int(k.trial.rsplit("_", 1)[1]))
        for t in range(T):
            rows += [(*k, "learned", t, o, n) for o, n in zip(OPTIONS, counts[t])]
    return pd.DataFrame(rows, columns=[*keys.columns, "manager", "t", "option", "count"])


def _write_results(folder, with_tree=True):
    games, steps, summary = _games(), _steps(games=60), _summary()
    summary = summary[summary["w"].isin(W_GRID[[0, 5, 10]]) | (summary["grid"] == "costs")]
    if with_tree:
        tree_games = games[games["manager"] == "learned"].assign(manager="tree", regret=45.0, score=55.0)
        games = pd.concat([games, tree_games])
    write_csv(folder / "games.csv", games)
    write_csv(folder / "steps.csv", steps)
    write_csv(folder / "summary.csv", summary)
    write_csv(folder / "option_by_step.csv", _option_by_step(summary))
    if with_tree:
        obs, t, game = _observations(40, seed=2)
        option = _planted_rule(state_features(obs, t, N, L, VISION_RANGE))
        np.savez(folder / "decisions.npz", full_obs=obs, t=t, option=option, game=game,
                 num_agents=N, num_landmarks=L, base_vision=VISION_RANGE)
    return games, steps, summary


def _md_row(md: str, first_cell: str) -> list[str]:
    line = next(x for x in md.splitlines() if x.startswith(f"| {first_cell} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_report_tables_agree_with_the_csvs(tmp_path, capsys):
    games, steps, summary = _write_results(tmp_path)
    report, data = main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    assert (report, data) == (tmp_path / "report.md", tmp_path / "heuristics.json")
    assert str(report) in capsys.readouterr().out
    md, content = report.read_text(), json.loads(data.read_text())

    means = games.groupby("manager")[["regret", "cost", "score"]].mean()
    managers = {r["manager"]: r for r in content["managers"]}
    assert list(managers) == ["learned", "always_none", "always_vision", "always_comm", "always_both",
                              "random", "tree"]
    for m, row in managers.items():
        assert row["score"] == pytest.approx(means.loc[m, "score"])
        assert row["regret"] == pytest.approx(means.loc[m, "regret"])
        cells = _md_row(md, m)
        assert cells[2] == fmt(means.loc[m, "regret"]) and cells[5] == fmt(means.loc[m, "score"])

    learned = summary[summary["manager"] == "learned"]
    for grid in ("weight_ratio", "costs"):
        table = content["static"][grid]
        expected = learned[learned["grid"] == grid].groupby(["w", "vision_cost", "comm_cost"])["share_none"].mean()
        assert len(table) == len(expected)
        for row in table:
            assert row["share_none"] == pytest.approx(expected.loc[(row["w"], row["vision_cost"], row["comm_cost"])])
    assert content["static"]["costs"][0]["vision_cost"] == 10.0  # the paper's order

    assert content["phases"]["main"]["phases"][0]["start"] == 0
    settings = content["phases"]["settings"]
    assert len(settings) == 3 + len(paper_cost_pairs())
    assert {len(s["phases"]) for s in settings if s["grid"] == "weight_ratio" and s["w"] < 1} == {3}
    assert settings[0]["rule"] in md

    expected_claims = {c.claim_id: c.status for c in check_claims(
        {"games": games, "steps": steps, "summary": summary})}
    assert {c["id"]: c["status"] for c in content["claims"]} == expected_claims
    for c in content["claims"]:
        assert _md_row(md, str(c["id"]))[1] == c["status"]
    assert len(expected_claims) == 7 and expected_claims[4] == "not decidable"  # 3 of the 11 w
    assert "w=0.0251" in _md_row(md, "4")[3]  # ... and the report names the missing settings

    # paired differences to the learned manager, from games.csv
    from rayso.common import stats as rstats
    diff = rstats.paired_diff(games, "always_none", "learned")
    assert managers["always_none"]["diff_learned"] == pytest.approx(diff.mean)
    assert _md_row(md, "always_none")[7] == f"{fmt(diff.mean)} [{fmt(diff.low)}, {fmt(diff.high)}]"
    # claim 7's value table: value(o) = regret(none) - regret(o), price = always_o's cost
    for row in content["resource_values"]:
        o = row["option"]
        regret = games[games["manager"] == "always_none"]["regret"].mean() - \
            games[games["manager"] == f"always_{o}"]["regret"].mean()
        assert row["value"] == pytest.approx(regret) and row["price"] == means.loc[f"always_{o}", "cost"]
        assert _md_row(md, o)[1].startswith(fmt(row["value"]) + " [") and _md_row(md, o)[5] == row["verdict"]
    # learned vs random per setting, with the t CI over the 3 seeds
    first = content["sweep_scores"]["costs"][0]
    pair = summary[(summary["grid"] == "costs") & (summary["vision_cost"] == 10.0) & (summary["manager"] == "learned")]
    assert first["seeds"] == 3 and first["ci"] == "95% t CI over seeds"
    assert first["diff_random"] == pytest.approx(pair["diff_random"].mean())
    assert first["diff_random_ci_low"] == pytest.approx(rstats.t_ci(pair["diff_random"]).low)
    # the report's line above that table names the CI of each column as aggregate_settings gave it
    line = [x for x in md.splitlines() if x.startswith("Scores per setting")][-1]  # the costs grid's
    assert first["random_ci_kind"] in line and first["ci"] in line

    tree = content["tree"]
    assert tree["depth"] <= 3 and tree["fidelity_by_depth"][str(tree["depth"])] >= 0.97
    assert tree["rules"].strip().splitlines()[0] in md and "held-out fidelity" in md
    manager = pickle.loads((tmp_path / "tree_manager.pkl").read_bytes())
    assert manager(*_observations(1, seed=9)[:2]).shape == (T,)

    for name in ("fig3_scores", "fig4_option_by_step", "fig8_shares_vs_costs"):
        assert f"](figures/{name}.png)" in md and (tmp_path / "figures" / f"{name}.png").is_file()
    assert content["figures"]["fig5_score_vs_w"] == "figures/fig5_score_vs_w.png"


def test_report_from_games_only(tmp_path):
    write_csv(tmp_path / "games.csv", _games())
    report, data = main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    content = json.loads(data.read_text())
    assert "skipped" in content["tree"] and "decisions.npz" in report.read_text()
    assert [c["status"] for c in content["claims"]] == ["pass", "pass"] + ["not decidable"] * 4 + ["pass"]
    assert "summary.csv absent" in _md_row(report.read_text(), "5")[3]


def test_report_shows_the_ci_too_wide_to_decide(tmp_path):
    games = _games(always_none=(38, 0), always_both=(38, 50))  # both is worth nothing
    write_csv(tmp_path / "games.csv", games)
    report, data = main(argparse.Namespace(profile="quick", results=str(tmp_path), ))
    md, content = report.read_text(), json.loads(data.read_text())
    claim2 = next(c for c in content["claims"] if c["id"] == 2)
    value = claim2["details"]["value_both"]
    assert claim2["status"] == "not decidable" and value["ci_low"] < 0 < value["ci_high"]
    cells = _md_row(md, "2")
    assert cells[1] == "not decidable" and "CI contains 0" in cells[3]
    ci = f"[{value['ci_low']:.4g}, {value['ci_high']:.4g}]"
    assert ci in cells[3]
    assert _md_row(md, "7")[1] == "fail"  # value(both) ~ 0 against a price of 50
    assert content["phases"]["main"] is None and content["static"]["by_manager"] is None
    assert "not drawn" in report.read_text() and not (tmp_path / "tree_manager.pkl").exists()


def test_report_refuses_an_empty_folder_and_a_bad_csv(tmp_path):
    with pytest.raises(ValueError, match="holds none of"):
        main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    _games().drop(columns=["cost"]).to_csv(tmp_path / "games.csv", index=False)
    with pytest.raises(ValueError, match=r"games\.csv.*`cost`"):
        main(argparse.Namespace(profile="quick", results=str(tmp_path)))
    assert not (tmp_path / "report.md").exists()


def test_static_shares_fall_back_to_option_by_step():
    summary = _summary(seeds=2)
    obs = _option_by_step(summary)
    from_counts = shares_by_setting(None, obs)["weight_ratio"]
    assert from_counts["source"].iloc[0] == "option_by_step.csv" and len(from_counts) == len(W_GRID)
    # w < 1 plants spend steps 22-49 on NONE: share of none ~ (28*0.8 + ...) / 50
    expected = (8 * BOTH[0] + 14 * VISION[0] + 28 * NONE[0]) / 50
    assert from_counts["share_none"].iloc[0] == pytest.approx(expected, abs=0.02)
    assert np.allclose(from_counts[["resource_vision", "resource_comm", "resource_both"]].sum(axis=1), 1)


# ---------------------------------------------------------------- rayso.stats


def test_stats_verdicts_never_read_undecided_as_pass():
    from rayso.common import stats as rstats

    ci = lambda lo, hi: rstats.Interval((lo + hi) / 2, lo, hi, 10, "test")  # noqa: E731
    assert rstats.below(ci(-3, -1)) == "pass" and rstats.below(ci(1, 3)) == "fail"
    assert rstats.below(ci(-1, 1)) == "not decidable" and rstats.above(ci(-1, 1), 0.5) == "not decidable"
    assert rstats.below(ci(float("nan"), float("nan"))) == "not decidable"
    assert rstats.above(ci(2, 3), 1) == "pass" and rstats.above(ci(2, 3), 4) == "fail"
    assert rstats.combine(["pass", "not decidable"]) == "not decidable"
    assert rstats.combine(["pass", "not decidable", "fail"]) == "fail"
    assert rstats.combine(["pass", "pass"]) == "pass" and rstats.combine([]) == "not decidable"


def test_stats_bootstrap_is_seeded_and_pairs_on_seed():
    from rayso.common import stats as rstats

    x = np.random.default_rng(1).exponential(5, 300)
    a, b = rstats.bootstrap_ci(x), rstats.bootstrap_ci(x)
    assert a == b and a.low < x.mean() < a.high  # reproducible: the report's numbers are stable
    assert rstats.bootstrap_ci(x, seed=1) != a
    # the 95% CI of a mean of 300 exponential(5) draws: about +-1.96 * 5 / sqrt(300) = +-0.57
    assert 0.9 < a.high - a.low < 1.4
    assert rstats.bootstrap_ci([4.0] * 5)[1:3] == (4.0, 4.0) and np.isnan(rstats.bootstrap_ci([4.0]).low)
    t = rstats.t_ci([1.0, 2.0, 6.0])
    assert t.high - t.mean == pytest.approx(stats.t.ppf(0.975, 2) * np.std([1, 2, 6], ddof=1) / np.sqrt(3))
    games = pd.DataFrame({"manager": ["a"] * 3 + ["b"] * 4, "seed": [1, 2, 3, 3, 2, 1, 9],
                          "score": [10.0, 20.0, 30.0, 31.0, 22.0, 13.0, 99.0]})
    wide = rstats.paired(games, ["a", "b"])
    assert list(wide.index) == [1, 2, 3] and list(wide["a"] - wide["b"]) == [-3.0, -2.0, -1.0]
    with pytest.raises(ValueError, match="share no"):
        rstats.paired(games.assign(seed=[1, 2, 3, 4, 5, 6, 7]), ["a", "b"])
