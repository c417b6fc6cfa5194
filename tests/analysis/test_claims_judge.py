"""analysis.claims as data: every condition decided by the one judge, at its limit and across draws."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps
from support.synthetic import make_games, make_steps, make_summary

from analysis import claims
from rayso.common import stats

# Every claim passes on these planted tables (tests/analysis/test_claims.py).
PASSING = {"games": make_games(), "steps": make_steps(), "summary": make_summary()}


def _conditions() -> list[claims.Condition]:
    return [c for claim in claims.CLAIMS.values() for c in claim.conditions([PASSING])]


def _side(op: str, ci: stats.Interval, met: bool, eps: float) -> float:
    """A limit that the CI ``ci`` just meets (every value of it on the passing side, by ``eps``)
    or just misses (every value on the failing side, by ``eps``)."""
    below = op in ("<", "<=")  # the statistic must lie below the limit
    if met:
        return ci.high + eps if below else ci.low - eps
    return ci.low - eps if below else ci.high + eps


@pytest.mark.parametrize("met", [True, False], ids=["just met", "just missed"])
@pytest.mark.parametrize("condition", _conditions(), ids=lambda c: c.name)
def test_each_condition_is_decided_at_its_limit(condition, met):
    """Each condition of the seven claims, on its own statistic over the planted tables, with its
    limit moved to just beyond its CI: on the passing side it passes, on the other it fails."""
    ci = condition.statistic(PASSING).ci()
    eps = 1e-6 * max(1.0, abs(ci.mean))
    moved = dataclasses.replace(condition, limit=_side(condition.op, ci, met, eps))
    judged = claims.judge(moved, [PASSING])
    assert judged.verdict == ("pass" if met else "fail"), (condition.name, ci, moved.limit)
    # a limit inside the CI of a statistic with a CI cannot be decided
    if ci.low < ci.high:
        inside = dataclasses.replace(condition, limit=(ci.low + ci.high) / 2)
        assert claims.judge(inside, [PASSING]).verdict == "not decidable"


def test_the_judge_decides_a_point_at_an_equal_limit_by_its_comparison():
    at = claims.Estimate(0.2)
    for op, verdict in (("<", "fail"), ("<=", "pass"), (">", "fail"), (">=", "pass")):
        cond = claims.Condition("x", "x", lambda t: at, op, 0.2)
        assert claims.judge(cond, [{}]).verdict == verdict, op


def _draw(value: float) -> dict:
    return {"value": value}


def _point_condition(limit: float = 0.0) -> claims.Condition:
    return claims.Condition("x", "x", lambda t: claims.Estimate(t["value"]), ">=", limit)


def test_five_draws_four_passing_widely_and_one_failing():
    """Four draws at 1.0 and one at -1.0 against ">= 0". By hand: a resample of the five draws
    holds k copies of the failing one, k ~ Binomial(5, 0.2), and its mean is 1 - 0.4 k. P(k >= 3)
    = 0.058 and P(k >= 4) = 0.0067, so the 2.5% quantile is at k = 3 (mean -0.2) and the 97.5%
    quantile at k = 0 (mean 1.0): the CI is [-0.2, 1.0], which contains 0, so the across-draw
    verdict is not decidable although four of five draws pass; against ">= -0.5" it passes."""
    values = [1.0, 1.0, 1.0, -1.0, 1.0]
    draws = [_draw(v) for v in values]
    judged = claims.judge(_point_condition(), draws)
    assert judged.draw_verdicts == ("pass", "pass", "pass", "fail", "pass")
    assert judged.ci.mean == pytest.approx(0.6) and judged.iqm == pytest.approx(1.0)
    assert (judged.ci.low, judged.ci.high) == (pytest.approx(-0.2), pytest.approx(1.0))
    assert judged.verdict == "not decidable" and judged.ci.kind == stats.DRAWS_KIND
    assert claims.judge(_point_condition(-0.5), draws).verdict == "pass"
    # scipy's percentile bootstrap of the mean on the same values lands on the same lattice points
    ref = sps.bootstrap((np.array(values),), np.mean, method="percentile", n_resamples=9999,
                        random_state=np.random.default_rng(1)).confidence_interval  # fmt: skip
    assert (ref.low, ref.high) == (pytest.approx(-0.2), pytest.approx(1.0))


def test_across_draws_resamples_games_within_each_draw():
    """Three draws, each a mean over games: the CI over draws and games is wider than the CI over
    draws alone, and centred on the mean of the draws' means."""
    rng = np.random.default_rng(0)
    games = [rng.normal(1.0, 5.0, 200), rng.normal(1.2, 5.0, 200), rng.normal(0.9, 5.0, 200)]
    over_draws = stats.across_draws([g.mean() for g in games])
    with_games = stats.across_draws([g.mean() for g in games], games)
    assert with_games.mean == pytest.approx(over_draws.mean)
    assert (with_games.high - with_games.low) > (over_draws.high - over_draws.low)
    assert with_games.kind == stats.DRAWS_GAMES_KIND


def _across_draws_by_definition(values, games, n_resamples=stats.N_RESAMPLES, seed=stats.BOOTSTRAP_SEED):
    """The stratified bootstrap as written out: one generator, the draws' slots, then each draw's games."""
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(values), size=(n_resamples, len(values)))
    means = np.stack([g[rng.integers(0, len(g), size=(n_resamples, len(g)))].mean(axis=1) for g in games])
    stat = means[picks, np.arange(n_resamples)[:, None]].mean(axis=1)
    alpha = (1 - stats.CONFIDENCE) / 2
    return tuple(np.quantile(stat, [alpha, 1 - alpha]))


def test_across_draws_is_its_definition_for_draws_of_any_sizes_asked_in_any_order():
    """Its resamples are drawn once per shape of draws; each shape gets its own (sizes in order)."""
    rng = np.random.default_rng(4)
    for sizes in ((200, 300, 400), (400, 300, 200), (200, 300, 400), (50, 50, 50, 50)):
        games = [rng.normal(0.0, 3.0, n) for n in sizes]
        got = stats.across_draws([g.mean() for g in games], games)
        assert (got.low, got.high) == _across_draws_by_definition([g.mean() for g in games], games), sizes


def test_one_claim_definition_serves_one_draw_and_many():
    """The same Claim judges one draw (its CI over games) and three copies of it (the CI over
    draws, degenerate when every draw is the same): the same verdict, the same mean."""
    one = claims.check_claims(PASSING)
    three = claims.judge_claims([PASSING] * 3)
    assert [c.status for c in one] == [c.status for c in three] == ["pass"] * 7
    for a, b in zip(one, three):
        for name, cond in a.details["conditions"].items():
            other = b.details["conditions"][name]
            assert other["mean"] == pytest.approx(cond["mean"]), name
            assert other["draw_verdicts"] == [cond["verdict"]] * 3, name


def test_fewer_draws_than_the_minimum_decide_nothing_across_draws():
    """Two draws that both pass widely: each draw's own verdict is pass, but two values give no
    across-draw CI, so the verdict is not decidable (``stats.MIN_DRAWS``)."""
    judged = claims.judge(_point_condition(), [_draw(1.0), _draw(2.0)])
    assert stats.MIN_DRAWS == 3 and judged.draw_verdicts == ("pass", "pass")
    assert judged.verdict == "not decidable" and not judged.ci.defined and judged.ci.mean == pytest.approx(1.5)


def _trial_games(summary, shift: float, games: int = 40, seed: int = 0):
    """Per-game rows of learned and random at every trial of ``summary``: learned's per-game
    scores are random's minus the summary's margin, moved by ``shift``, with noise."""
    rng = np.random.default_rng(seed)
    rows = []
    wide = summary.pivot_table(index=["grid", "trial"], columns="manager", values="score").reset_index()
    for r in wide.itertuples(index=False):
        base = rng.normal(r.random, 5.0, games)
        learned = base - (r.random - r.learned) + shift + rng.normal(0, 1.0, games)
        for m, score in (("learned", learned), ("random", base)):
            cols = {"grid": r.grid, "trial": r.trial, "manager": m, "game": np.arange(games)}
            cols.update(seed=10**9 + np.arange(games), regret=score, cost=0.0, score=score)
            rows.append(pd.DataFrame(cols))
    return pd.concat(rows, ignore_index=True)


def test_claim5_across_draws_resamples_the_games_of_learned_and_random():
    """With random's per-game rows kept (trial_games.csv), claim 5's settings are judged across
    draws by the bootstrap over draws and their games; without them, over draws alone."""
    summary = make_summary(seeds=1)
    draws = [{"summary": summary, "trial_games": _trial_games(summary, 0.0, seed=k)} for k in range(3)]
    judged = claims.judge_claims(draws, ids=(5,))[0]
    setting = judged.details["conditions"]["claim5.weight_ratio.w=0.01"]
    assert setting["ci"] == stats.DRAWS_GAMES_KIND and setting["verdict"] == "pass", setting
    bare = claims.judge_claims([{"summary": summary}] * 3, ids=(5,))[0]
    assert bare.details["conditions"]["claim5.weight_ratio.w=0.01"]["ci"] == stats.DRAWS_KIND
