"""analysis.claims: planted claims that pass, fail or cannot be decided."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from scipy.stats import spearmanr
from support.synthetic import BOTH, NONE, VISION, W_GRID, make_games, make_steps, make_summary

from analysis.claims import check_claims, resource_values
from rayso.heuristics.static import shares_by_setting


def _statuses(tables) -> dict[int, str]:
    return {c.claim_id: c.status for c in check_claims(tables)}


def _claim(tables, claim_id):
    return next(c for c in check_claims(tables) if c.claim_id == claim_id)


def _cond(claim, name: str) -> dict:
    """One judged condition of a claim result (``details["conditions"]``)."""
    return claim.details["conditions"][name]


def _old_claim1(games):
    means = games.groupby("manager")["score"].mean()
    return means["learned"] < means[["always_none", "always_vision", "always_comm", "always_both", "random"]].min()


def _old_claim2(games):
    means = games.groupby("manager")[["regret", "cost"]].mean()
    return (
        means.loc["learned", "regret"] <= 1.15 * means.loc["always_both", "regret"]
        and means.loc["learned", "cost"] <= 0.6 * means.loc["always_both", "cost"]
    )


def _old_claim3(steps):
    early = steps[steps["t"] < 10]["option"].value_counts(normalize=True)
    late = steps[steps["t"] > 29]["option"].value_counts(normalize=True)
    share = lambda s, opts: sum(s.get(o, 0.0) for o in opts)  # noqa: E731
    return (
        share(early, ("vision", "both")) - share(late, ("vision", "both")) >= 0.05
        and share(late, ("none", "comm")) - share(early, ("none", "comm")) >= 0.05
    )


def _old_claim4(summary):
    table = shares_by_setting(summary)["weight_ratio"]
    rho = spearmanr(table["w"], 1 - table["share_none"]).statistic
    return rho <= -0.5 and table.loc[table["w"].idxmax(), "share_none"] >= 0.9


def _old_claim5(summary):
    rows = summary.groupby(["grid", "w", "vision_cost", "comm_cost", "manager"])["score"].mean().unstack()
    margin = lambda cv, cc: ((rows["random"] - rows["learned"]) / rows["random"]).loc[("costs", 1.0, cv, cc)]  # noqa: E731
    return bool(
        (rows["learned"] < rows["random"]).all() and min(margin(10.0, 0.1), margin(0.1, 10.0)) > margin(0.1, 0.1)
    )


def _old_claim6(summary):
    table = shares_by_setting(summary)["costs"]
    pick = lambda cv, cc, o: table[(table["vision_cost"] == cv) & (table["comm_cost"] == cc)][f"resource_{o}"].iloc[0]  # noqa: E731
    return pick(10.0, 0.1, "comm") >= 0.9 and pick(0.1, 10.0, "vision") >= 0.9


def test_claims_pass_on_data_built_to_pass():
    results = check_claims({"games": make_games(), "steps": make_steps(), "summary": make_summary()})
    assert [c.status for c in results] == ["pass"] * 7, [c.numbers for c in results]
    assert all(c.passed is True and c.numbers for c in results)
    assert "best (always_none" in results[0].numbers and "25% value(both)" in results[1].numbers
    assert "Spearman" in results[3].numbers and "22/22" in results[4].numbers
    # claim 7's table: value(vision) = 70 - 50 = 20 vs price 30, value(both) = 32 vs 50
    values = {r["option"]: r for r in resource_values(make_games())}
    assert values["vision"]["value"] == pytest.approx(20, abs=0.6) and values["vision"]["price"] == 30
    assert values["both"]["value"] == pytest.approx(32, abs=0.6) and values["comm"]["verdict"] == "shown"
    assert values["vision"]["value_ci_low"] < values["vision"]["value"] < values["vision"]["value_ci_high"]


def test_claim1_paired_ci_straddling_zero_is_not_decidable():
    games = make_games()
    none = games[games["manager"] == "always_none"].set_index("seed")["score"]
    learned = games["manager"] == "learned"
    wiggle = -0.1 + 3.0 * (-1) ** np.arange(learned.sum())  # mean -0.1, per-game sd 3
    games.loc[learned, "score"] = none.loc[games.loc[learned, "seed"]].to_numpy() + wiggle
    assert _old_claim1(games)  # the old strict comparison of means passed it
    c = _claim({"games": games}, 1)
    assert c.status == "not decidable" and "too wide" in c.numbers, c.numbers
    d = _cond(c, "claim1.learned_minus_best")
    assert "always_none" in d["label"] and d["verdict"] == "not decidable"
    assert d["ci_low"] < 0 < d["ci_high"] and d["mean"] == pytest.approx(-0.1)
    # beaten with a CI above 0: fail
    assert _statuses({"games": make_games(learned=(72.0, 10.0))})[1] == "fail"


def test_claim2_always_none_is_not_close_to_always_both_when_both_is_worth_something():
    # The resources matter little (both saves 2 of 40), and the learned manager is always-none in
    # all but name: the old 15%-of-regret tolerance passed it.
    games = make_games(learned=(40.0, 0.0), always_none=(40, 0), always_both=(38, 50))
    assert _old_claim2(games)
    c = _claim({"games": games}, 2)
    assert c.status == "fail", c.numbers
    assert _cond(c, "claim2.value_both")["ci_low"] > 0 and _cond(c, "claim2.regret_excess")["ci_low"] > 0


def test_claim2_is_not_decidable_while_value_both_contains_zero():
    games = make_games(always_none=(38, 0), always_both=(38, 50))  # both is worth nothing
    assert _old_claim2(games)
    c = _claim({"games": games}, 2)
    assert c.status == "not decidable" and c.passed is None, c.numbers
    value = _cond(c, "claim2.value_both")
    assert value["ci_low"] < 0 < value["ci_high"] and value["role"] == "premise" and "too wide" in c.numbers
    # both makes the workers worse: a manager that never grants it is "close", and proves nothing
    games = make_games(learned=(40.0, 0.0), always_none=(40, 0), always_both=(46, 50))
    assert _old_claim2(games)
    c = _claim({"games": games}, 2)
    assert c.status == "not decidable" and _cond(c, "claim2.value_both")["ci_high"] < 0, c.numbers
    assert _cond(c, "claim2.regret_excess")["verdict"] == "pass"  # the judged conditions hold
    assert "premise fails" in c.numbers
    # too expensive: fails on cost even where the regret is fine
    assert _statuses({"games": make_games(learned=(40.0, 31.0), w=0.5)})[2] == "fail"


def test_claim3_none_ninety_percent_throughout_fails():
    mostly_none = [0.9, 0.0, 0.0, 0.1], [0.9, 0.0, 0.1, 0.0]
    steps = make_steps(early=mostly_none[0], mid=mostly_none[0], late=mostly_none[1])
    assert _old_claim3(steps)
    c = _claim({"steps": steps}, 3)
    assert c.status == "fail", c.numbers
    assert _cond(c, "claim3.early_share")["mean"] == pytest.approx(0.1, abs=0.02)
    assert _cond(c, "claim3.early_share")["verdict"] == "fail"  # 0.1 < 0.2: not "favours vision and both"
    assert _statuses({"steps": make_steps(early=NONE, late=BOTH)})[3] == "fail"
    assert _statuses({"steps": make_steps(early=VISION, mid=VISION, late=VISION)})[3] == "fail"


def test_claim3_needs_the_phase_detector_to_agree():
    # both resources through step 24, none after: the share conditions hold (0.9 early vs 0.2
    # in steps 20-49), but the first phase ends at step 24, after step 20
    steps = make_steps(early=BOTH, mid=BOTH, late=NONE)
    assert _old_claim3(steps)
    c = _claim({"steps": steps}, 3)
    assert _cond(c, "claim3.early_share")["verdict"] == _cond(c, "claim3.early_vs_late")["verdict"] == "pass"
    assert c.status == "fail" and _cond(c, "claim3.first_phase_end")["mean"] == 24, c.numbers


def test_claim4_uses_the_cost_weighted_resource_use():
    # share(none) rises steadily with w (the old check: Spearman -1), but the manager moves from
    # communication (0.1) to both (0.3): the cost it spends does not fall (Spearman -0.45)
    shares = []
    for i in range(11):
        none = 0.1 + 0.085 * i
        shares.append([none, 0, 1 - none, 0] if i <= 5 else [none, 0, 0, 1 - none])
    summary = make_summary(w_shares=shares)
    assert _old_claim4(summary)
    c = _claim({"summary": summary}, 4)
    assert c.status == "fail" and _cond(c, "claim4.spearman")["mean"] == pytest.approx(-0.4545, abs=1e-3), c.numbers
    assert _statuses({"summary": make_summary(none_at_max=0.6)})[4] == "fail"


def test_claim5_an_errored_trial_fails_the_claim_and_is_named():
    summary = make_summary(seeds=1)
    w4 = W_GRID[4]
    trial = summary[(summary["grid"] == "weight_ratio") & np.isclose(summary["w"], w4)]["trial"].iloc[0]
    kept = summary[summary["trial"] != trial]
    trials = pd.DataFrame(
        [
            {
                "grid": "weight_ratio",
                "trial": trial,
                "w": w4,
                "vision_cost": 0.2,
                "comm_cost": 0.1,
                "seed": 0,
                "status": "errored",
                "error": "RuntimeError: boom",
            }
        ]
    )
    assert _old_claim5(kept)  # the old check dropped the errored setting silently
    c = _claim({"summary": kept, "trials": trials}, 5)
    assert c.status == "fail" and f"w={w4:.3g}: trial {trial} errored" in c.numbers, c.numbers
    # without trials.json the setting is still missing, and named
    c = _claim({"summary": kept}, 5)
    missing = _cond(c, f"claim5.weight_ratio.w={w4:.3g}")
    assert c.status == "fail" and missing["reason"] == "missing" and missing["verdict"] == "fail"
    # an errored trial off the study's grid is named too
    off = trials.assign(w=10.0, trial="weight_ratio_99")
    c = _claim({"summary": summary, "trials": off}, 5)
    assert c.status == "fail" and _cond(c, "claim5.weight_ratio.w=10")["reason"].startswith(
        "trial weight_ratio_99 errored"
    )
    assert "w=10: trial weight_ratio_99 errored" in c.numbers


def test_claim5_is_not_decidable_for_a_study_whose_grids_hold_fewer_settings():
    # The joint study's design (design.md §3.4): one setting, w = 1, learned better than random.
    summary = make_summary(seeds=1)
    keys = ["grid", "trial", "w", "vision_cost", "comm_cost", "seed"]
    one = summary[(summary["grid"] == "weight_ratio") & np.isclose(summary["w"], 1.0)]
    c = _claim({"summary": one, "trials": one[keys].drop_duplicates().assign(status="finished")}, 5)
    assert c.status == "not decidable", c.numbers
    assert _cond(c, f"claim5.weight_ratio.w={W_GRID[0]:.3g}")["reason"] == "not in the study's grids"
    assert _cond(c, "claim5.weight_ratio.w=1")["verdict"] == "pass"
    # the same setting missing from a study whose trials hold all 22 fails the claim
    planned = summary[keys].drop_duplicates().assign(status="finished")
    c = _claim({"summary": summary[summary["trial"] != one["trial"].iloc[0]], "trials": planned}, 5)
    assert c.status == "fail" and _cond(c, "claim5.weight_ratio.w=1")["reason"] == "missing", c.numbers


def test_claim5_looks_at_all_eleven_pairs_and_paired_cis():
    falls = make_summary(margin="falls in between")
    assert _old_claim5(falls)  # the extremes beat the balanced pair
    c = _claim({"summary": falls}, 5)
    assert c.status == "fail" and _cond(c, "claim5.margin_spearman")["mean"] < 0.6, c.numbers
    # one seed per setting and paired CIs of +-60 around a difference of -12 at the cost pairs
    wide = make_summary(seeds=1, diff_ci=60.0)
    assert _old_claim5(wide)
    c = _claim({"summary": wide}, 5)
    assert c.status == "not decidable" and "too wide" in c.numbers, c.numbers
    assert _statuses({"summary": make_summary(lose_at_w=4)})[5] == "fail"


def test_claim5_with_several_seeds_uses_the_t_ci_over_seeds():
    summary = make_summary(seeds=3)
    c = _claim({"summary": summary}, 5)
    setting = _cond(c, f"claim5.weight_ratio.w={W_GRID[0]:.3g}")
    diffs = summary[
        (summary["grid"] == "weight_ratio") & (summary["manager"] == "learned") & np.isclose(summary["w"], W_GRID[0])
    ]["diff_random"]
    half = stats.t.ppf(0.975, 2) * diffs.std(ddof=1) / np.sqrt(3)
    assert setting["n"] == 3 and "t CI over seeds" in setting["ci"]
    assert setting["ci_low"] == pytest.approx(diffs.mean() - half)
    assert setting["ci_high"] == pytest.approx(diffs.mean() + half)


def test_claim6_one_cheap_step_in_fifty_thousand_fails():
    summary = make_summary(resource_share=1 / 50_000, cheap_share=1.0)
    assert _old_claim6(summary)
    c = _claim({"summary": summary}, 6)
    used = _cond(c, "claim6.10,0.1.resource_share")
    assert c.status == "fail" and used["verdict"] == "fail" and used["mean"] == pytest.approx(2e-5), c.numbers
    assert _statuses({"summary": make_summary(cheap_share=0.8)})[6] == "fail"


def test_claim7_calibration_fails_when_vision_is_worth_less_than_half_its_price():
    # vision saves 5 regret for a price of 30; claims 1 and 2 are unaffected
    statuses = _statuses({"games": make_games(always_vision=(65, 30))})
    assert statuses == {**statuses, 1: "pass", 2: "pass", 7: "fail"}
    c = _claim({"games": make_games(always_vision=(65, 30))}, 7)
    assert "value(vision) vs price 30 = 5" in c.numbers and "must be >= 15" in c.numbers
    # worth exactly half its price: the CI contains the limit
    c = _claim({"games": make_games(always_vision=(55, 30))}, 7)
    assert c.status == "not decidable" and "too wide" in c.numbers, c.numbers


def test_claims_without_their_data_are_not_decidable():
    assert set(_statuses({}).values()) == {"not decidable"}
    assert all(c.passed is None for c in check_claims({}))
    games = make_games()
    statuses = _statuses({"games": games[games["manager"] != "always_comm"]})
    assert statuses[1] == statuses[7] == "not decidable" and statuses[2] == "pass"
    summary = make_summary()
    statuses = _statuses({"summary": summary[summary["grid"] == "weight_ratio"]})
    assert statuses[4] == "pass" and statuses[6] == "not decidable"
    assert statuses[5] == "fail"  # design.md §6: a missing setting fails claim 5


def _priced(summary: pd.DataFrame, scale: float) -> pd.DataFrame:
    return summary.assign(vision_cost=summary["vision_cost"] * scale, comm_cost=summary["comm_cost"] * scale)


@pytest.mark.parametrize("kind", ["pass", "fail"])
def test_claims_5_and_6_follow_a_study_priced_at_a_multiple_of_the_papers_costs(kind):
    summary = make_summary() if kind == "pass" else make_summary(margin="falls", cheap_share=0.8)
    at_paper = {i: _claim({"summary": summary}, i) for i in (5, 6)}
    doubled = {i: _claim({"summary": _priced(summary, 2.0)}, i) for i in (5, 6)}
    for i in (5, 6):
        assert doubled[i].status == at_paper[i].status == kind, doubled[i].numbers
        assert "2 x the paper's" in doubled[i].numbers
    labels = {d["label"] for d in doubled[5].details["conditions"].values() if d["name"] != "claim5.margin_spearman"}
    assert "(c_v=20, c_c=0.2)" in labels and "(c_v=10, c_c=0.1)" not in labels and len(labels) == 22


def test_claims_5_and_6_cannot_be_decided_on_costs_that_are_no_multiple_of_the_papers():
    summary = make_summary()
    w_grid = summary["grid"] == "weight_ratio"
    skewed = summary.assign(vision_cost=np.where(w_grid, 0.3, summary["vision_cost"]))  # (0.3, 0.1)
    statuses = _statuses({"summary": skewed})
    assert statuses[5] == statuses[6] == "not decidable"
    assert "no multiple of the paper's" in _claim({"summary": skewed}, 5).numbers
    # a costs grid priced at another scale than the w grid misses its 11 pairs: claim 5 fails
    mixed = summary.assign(
        vision_cost=np.where(w_grid, summary["vision_cost"], summary["vision_cost"] * 2),
        comm_cost=np.where(w_grid, summary["comm_cost"], summary["comm_cost"] * 2),
    )
    assert _claim({"summary": mixed}, 5).status == "fail" and "missing" in _claim({"summary": mixed}, 5).numbers
